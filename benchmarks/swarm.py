"""Time the ``swarm-reconfig`` scenario at several swarm sizes (the scaling goals: N = 1,000 at
≥ 50× real time, N = 10,000 runs, growth exponent between them ≤ 1.2, no contact at any N).

    python benchmarks/swarm.py                        # N = 1000, 3000, 10000; 600 s simulated
    python benchmarks/swarm.py --n 1000 10000 --duration 300 --set record_interval_s=30

Each size runs in a fresh Python process (so its peak resident memory is its own) and
prints: wall and CPU time of the simulation proper (``summary["wall_time_s"]``, the engine
loop, and the process CPU time over it), simulated time / wall time, wall time per step, the
time to build the scenario (starts, shell, assignment) and to finish (dataset, metrics), the
peak resident memory (``ru_maxrss``), the resident memory before building and the size of the
recorded arrays, the smallest
centre distance over every control cycle, the contact distance, whether they touched, and how
many satellites arrived. Then the growth exponents ``log(t_b / t_a) / log(N_b / N_a)`` between
consecutive sizes and between the smallest and the largest, from wall and from CPU time.
CPU time is shown beside wall time because on a shared machine the wall time also counts
other processes' use of the cores.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time


def _rss_mb() -> float:
    """Peak resident set size of this process so far (MB; Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_one(n: int, duration_s: float, overrides: list[str]) -> dict:
    """Build and simulate one swarm in this process; the measurements as a dict."""
    from satform import load_scenario
    from satform.scenario.build import build
    from satform.sim.engine import run_model
    from satform.simulate import simulate  # noqa: F401  (imported before the baseline is taken)

    rss_before = _rss_mb()
    scenario = load_scenario("swarm-reconfig", [f"n_satellites={n}", f"duration_s={duration_s}", *overrides])
    t0 = time.perf_counter()
    b = build(scenario)
    build_s = time.perf_counter() - t0
    cpu0 = time.process_time()
    traj = run_model(b.model, scenario.duration_s, integrator=b.integrator,
                     record_interval_s=scenario.record_interval_s)
    cpu_s = time.process_time() - cpu0
    t1 = time.perf_counter()
    metrics = _finish(scenario, b, traj)
    finish_s = time.perf_counter() - t1
    steps = traj.stats.get("n_steps", 0)
    return {"n": n, "duration_s": duration_s, "wall_s": traj.wall_time_s, "cpu_s": cpu_s,
            "speed_vs_real_time": duration_s / traj.wall_time_s, "ms_per_step": 1e3 * traj.wall_time_s / steps,
            "speed_vs_real_time_cpu": duration_s / cpu_s, "build_s": build_s, "finish_s": finish_s,
            "records": len(traj.times), "records_mb": sum(a.nbytes for a in traj.records.values()) / 2**20,
            "peak_rss_mb": _rss_mb(), "rss_before_mb": rss_before, **metrics}


def _finish(scenario, b, traj) -> dict:
    """The dataset and the metrics, as :func:`satform.simulate` computes them."""
    from satform.metrics import common_metrics
    from satform.sim.result import build_dataset
    from satform.simulate import component_metrics

    ds = build_dataset(traj.times, traj.records, b.static, dict(b.attrs), b.components)
    m = common_metrics(ds)
    m.update(component_metrics(b, ds, traj.final_memory))
    keep = ("min_pairwise_distance_all_cycles_m", "min_pairwise_distance_m", "contact_distance_m", "contact",
            "n_arrived", "final_position_error_m", "collision_margin_events")
    return {k: m.get(k) for k in keep}


def _exponent(a: dict, b: dict, key: str) -> float:
    return math.log(b[key] / a[key]) / math.log(b["n"] / a["n"])


def _print_row(r: dict) -> None:
    print(f"N = {r['n']:>6}: {r['wall_s']:7.2f} s wall ({r['cpu_s']:6.2f} s CPU) for {r['duration_s']:g} s "
          f"simulated = {r['speed_vs_real_time']:6.1f}× real time ({r['speed_vs_real_time_cpu']:.1f}× per CPU "
          f"second), {r['ms_per_step']:6.2f} ms/step; build {r['build_s']:.2f} s, finish {r['finish_s']:.2f} s; "
          f"peak RSS {r['peak_rss_mb']:.0f} MB (before build {r['rss_before_mb']:.0f} MB; {r['records']} records "
          f"hold {r['records_mb']:.0f} MB); min distance {r['min_pairwise_distance_all_cycles_m']:.3f} m "
          f"(contact at {r['contact_distance_m']} m: {'CONTACT' if r['contact'] else 'none'}); "
          f"arrived {r['n_arrived']}/{r['n']}, final error {r['final_position_error_m']:.2e} m", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[1000, 3000, 10000])
    parser.add_argument("--duration", type=float, default=600.0, help="simulated time (s)")
    parser.add_argument("--set", action="append", default=[], help="scenario override, e.g. record_interval_s=30")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child process: one size, JSON out
    args = parser.parse_args()
    if args.one is not None:
        print(json.dumps(run_one(args.one, args.duration, args.set)))
        return
    rows = []
    for n in args.n:
        cmd = [sys.executable, __file__, "--one", str(n), "--duration", str(args.duration)]
        cmd += [f"--set={s}" for s in args.set]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        _print_row(rows[-1])
    pairs = list(zip(rows[:-1], rows[1:])) + ([(rows[0], rows[-1])] if len(rows) > 2 else [])
    for a, b in pairs:
        print(f"growth exponent N = {a['n']} → {b['n']}: {_exponent(a, b, 'wall_s'):.3f} (wall), "
              f"{_exponent(a, b, 'cpu_s'):.3f} (CPU)")
    print("contact at any N:", any(r["contact"] for r in rows))


if __name__ == "__main__":
    main()
