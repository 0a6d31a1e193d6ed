"""Random dense swaps of 20 SPHERES: rotated-LOS collision avoidance alone, and followed by the
CBF safety filter (shaper ``safety_filter``).

    python benchmarks/cbf_dense_swaps.py --runs 10            # a check
    python benchmarks/cbf_dense_swaps.py                      # 200 cases, 2 workers

Each case (seeded: case k uses ``numpy.random.default_rng([seed, k])``) draws 20 start places in
a 4 m cube of the LVLH frame with at least ``--min-separation`` between centres, and sends every
SPHERE to another one's start (a random permutation: a satellite may keep its place). The rest is ``spheres-reconfig``: ISS orbit, two-body relative motion, 12 on/off
thrusters with 1 s cycles and 0.2 s windows, the virtual structure held still, ``vs_tracking``,
the rotated-LOS ``collision_avoidance`` shaper (seed A eqs. 45–48). Each case runs (a) as is and
(b) with ``safety_filter`` after the LOS shaper. Positions are recorded every 0.1 s; a *contact*
is a recorded centre distance below the contact distance (0.22 m), a *keep-out violation* one
below contact + ``--margin``. Printed: per variant, the cases with a contact and with a keep-out
violation, the smallest distance over all cases, the filter's infeasible samples, QP solves and
solve times (ms, p50/p99 over all solves), and the wall time of the whole campaign.
"""

from __future__ import annotations

import argparse
import time
import tomllib
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

CONTACT_M = 0.22  # m: two 0.22 m SPHERES touch


def start_places(rng: np.random.Generator, n: int, box_m: float, separation_m: float) -> np.ndarray:
    """n points (n, 3) m, uniform in a cube of edge box_m centred on the origin, pairwise at least
    separation_m apart (rejection sampling, point by point)."""
    places: list[np.ndarray] = []
    while len(places) < n:
        x = rng.uniform(-box_m / 2, box_m / 2, size=3)
        if all(np.linalg.norm(x - y) >= separation_m for y in places):
            places.append(x)
    return np.array(places)


def case_data(k: int, args, safety_filter: bool) -> dict:
    """The scenario of case k (a dict, spheres-reconfig with 20 swapping SPHERES)."""
    from satform.scenario.loader import scenario_text
    rng = np.random.default_rng([args.seed, k])
    start = start_places(rng, args.n, args.box, args.min_separation)
    goal = start[rng.permutation(args.n)]
    data = tomllib.loads(scenario_text("spheres-reconfig"))
    data.update(name=f"dense-swap-{k}", duration_s=args.duration, record_interval_s=0.1)
    data["satellites"] = [{"initial_offset_m": s.tolist(), "offset_m": g.tolist()} for s, g in zip(start, goal)]
    data["recording"] = {"variables": ["position"]}
    if safety_filter:
        sf = {"type": "safety_filter", "margin_m": args.margin}
        if args.max_relative_speed is not None:
            sf["max_relative_speed_m_s"] = args.max_relative_speed
        data["shapers"] = data["shapers"] + [sf]
    return data


def run_case(job: tuple) -> dict:
    """One case and variant: smallest centre distance (m) and the filter's metrics."""
    import satform
    from satform.scenario.loader import validate_scenario
    k, args, safety_filter = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = satform.simulate(validate_scenario(case_data(k, args, safety_filter)))
    pos = r.dataset.position.values  # (T, N, 3) m
    i, j = np.triu_indices(pos.shape[1], 1)
    dist = np.linalg.norm(pos[:, i] - pos[:, j], axis=-1).min()
    solves = [c for c in r.extras["components"] if getattr(c, "type_name", "") == "safety_filter"]
    m = r.summary["metrics"]
    out = {"case": k, "filter": safety_filter, "min_distance_m": float(dist),
           "infeasible_steps": int(m.get("safety_filter_infeasible_steps", 0)),
           "max_slack": float(m.get("safety_filter_max_slack", 0.0)),
           "final_error_m": float(m.get("final_position_error_m", np.nan))}
    if solves:
        out["p50"], out["p99"] = m.get("safety_filter_solve_ms_p50"), m.get("safety_filter_solve_ms_p99")
        out["solves"] = m.get("safety_filter_qp_solves", 0)
    return out


def table(rows: list[dict], margin: float) -> str:
    """The summary table of both variants."""
    lines = [(f"{'variant':<24}{'cases':>6}{'contact':>9}{'keep-out':>10}{'min d (m)':>11}{'infeas.':>9}"
              f"{'solves':>8}{'p50 ms':>8}{'p99* ms':>8}{'final err (m)':>14}")]
    for flag, name in ((False, "rotated LOS"), (True, "rotated LOS + CBF")):
        rs = [r for r in rows if r["filter"] == flag]
        if not rs:
            continue
        d = np.array([r["min_distance_m"] for r in rs])
        p50 = np.median([r["p50"] for r in rs if r.get("p50") is not None] or [np.nan])
        p99 = np.max([r["p99"] for r in rs if r.get("p99") is not None] or [np.nan])
        lines.append(f"{name:<24}{len(rs):>6}{int(np.sum(d < CONTACT_M)):>9}{int(np.sum(d < CONTACT_M + margin)):>10}"
                     f"{d.min():>11.3f}{sum(r['infeasible_steps'] for r in rs):>9}"
                     f"{sum(r.get('solves', 0) for r in rs):>8}{p50:>8.2f}{p99:>8.2f}"
                     f"{np.median([r['final_error_m'] for r in rs]):>14.3f}")
    lines.append("(p50: median of the runs' medians; p99*: the largest of the runs' 99th percentiles)")
    return "\n".join(lines)


def paired(rows: list[dict], margin: float) -> str:
    """Among the cases where LOS alone touched: how many the filter kept outside keep-out."""
    by = {(r["case"], r["filter"]): r for r in rows}
    touched = [k for (k, f) in by if not f and by[(k, f)]["min_distance_m"] < CONTACT_M]
    kept = [k for k in touched if by[(k, True)]["min_distance_m"] >= CONTACT_M + margin]
    return (f"LOS alone touched in {len(touched)} cases; with the filter {len(kept)} of them stayed outside the "
            f"keep-out radius ({CONTACT_M + margin:.2f} m)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--duration", type=float, default=150.0, help="s per case")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n", type=int, default=20, help="SPHERES per case")
    p.add_argument("--box", type=float, default=4.0, help="edge of the start cube (m)")
    p.add_argument("--min-separation", type=float, default=0.6, help="between start centres (m)")
    p.add_argument("--margin", type=float, default=0.05, help="safety_filter margin_m (m)")
    p.add_argument("--max-relative-speed", type=float, default=None, help="safety_filter max_relative_speed_m_s")
    p.add_argument("--filter-only", action="store_true", help="run only the variant with the safety filter")
    args = p.parse_args()
    variants = (True,) if args.filter_only else (False, True)
    jobs = [(k, args, f) for k in range(args.runs) for f in variants]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run_case, jobs, chunksize=2))
    wall = time.perf_counter() - start
    print(table(rows, args.margin))
    if not args.filter_only:
        print(paired(rows, args.margin))
    inside = [(r["case"], round(r["min_distance_m"], 4)) for r in rows if r["filter"]
              and r["min_distance_m"] < CONTACT_M + args.margin]
    print(f"cases inside the keep-out radius with the filter (case, closest m): {inside or 'none'}")
    print(f"wall time {wall:.1f} s for {args.runs} cases × {len(variants)} variant(s) on {args.workers} workers "
          f"({args.duration:g} s each)")


if __name__ == "__main__":
    main()
