"""Seed A's SPHERES reconfiguration (built-in ``spheres-reconfig``) flown by three controllers.

    python benchmarks/controllers_spheres.py --out /tmp/controllers-spheres
    python benchmarks/controllers_spheres.py --duration 400 --mpc-mode distributed

Same start, Table 6 targets, 12 on/off thrusters and orbit for every row:

* ``vs_tracking + rotated LOS``: the built-in as it is (seed A eq. 13 + eqs. 47–48 avoidance);
* ``vs_tracking + safety filter``: eq. 13 with the CBF safety-filter shaper
  (``[[shapers]] type = "safety_filter"``) instead of the avoidance force — skipped, with a
  message, where no such shaper is registered;
* ``mpc``: the CW model-predictive controller (``[controller] type = "mpc"``) with keep-out rows,
  no shaper, the built-in's attitude gains.

Columns: closest approach (m, metric ``min_pairwise_distance_m``); settling time (s): from when
every satellite stays within ``--settle-m`` (2 cm) of its target (from the Dataset's ``position``
and ``target_position``; "—" if it never does); Δv per satellite (metric ``delta_v_m_s``, m/s: max
and total over the six); wall time (s, ``summary["wall_time_s"]``); the MPC's solve time p50/p99
(ms). One figure (``controllers_spheres.png`` in ``--out``): the closest pairwise distance and the
largest distance to target over time, a line per controller. The table is also written as JSON.
"""

from __future__ import annotations

import argparse
import json
import tomllib
import warnings
from pathlib import Path

import numpy as np

import satform
from satform.components.registry import type_names
from satform.metrics import position_settling_time
from satform.scenario.loader import scenario_text, validate_scenario

CONTACT_M = 0.22  # two SPHERES (0.22 m diameter) touch at this centre distance


def base_data(duration_s: float | None) -> dict:
    data = tomllib.loads(scenario_text("spheres-reconfig"))
    if duration_s is not None:
        data["duration_s"] = duration_s
    return data


def variants(duration_s: float | None, mpc_mode: str) -> dict[str, dict | str]:
    """Scenario data per row (a str: why the row is skipped)."""
    rows: dict[str, dict | str] = {"vs_tracking + rotated LOS": base_data(duration_s)}
    if "safety_filter" in type_names("shaper"):
        d = base_data(duration_s)
        d["shapers"] = [{"type": "safety_filter"}]
        rows["vs_tracking + safety filter"] = d
    else:
        rows["vs_tracking + safety filter"] = "skipped: no shaper of type 'safety_filter' is registered yet"
    d = base_data(duration_s)
    attitude = {k: d["controller"][k] for k in ("k_q", "K_omega")}
    d["controller"] = {"type": "mpc", "mode": mpc_mode, **attitude}
    d["shapers"] = []
    rows[f"mpc ({mpc_mode})"] = d
    return rows


def closest_distance(ds) -> np.ndarray:
    """(T,) the smallest centre distance over all pairs (m)."""
    p = ds.position.values
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    i, j = np.triu_indices(p.shape[1], 1)
    return d[:, i, j].min(axis=-1)


def run_row(data: dict, tol_m: float) -> tuple[dict, object]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        res = satform.simulate(validate_scenario(data, "controllers_spheres"))
    m = res.summary["metrics"]
    dv = np.asarray(m["delta_v_m_s"], dtype=float)
    ds = res.dataset
    settling = position_settling_time(ds.time.values, ds.position.values, ds.target_position.values, tol_m)
    row = {"closest_m": m["min_pairwise_distance_m"], "settling_s": settling,
           "dv_max_m_s": float(dv.max()), "dv_total_m_s": float(dv.sum()), "wall_s": res.summary["wall_time_s"],
           "final_error_m": m["final_position_error_m"],
           "solve_p50_ms": m.get("mpc_solve_time_p50_ms"), "solve_p99_ms": m.get("mpc_solve_time_p99_ms"),
           "mpc_infeasible_samples": m.get("mpc_infeasible_samples")}
    return row, res.dataset


def _fmt(v, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def print_table(rows: dict) -> None:
    head = (f"{'controller':<30} {'closest m':>9} {'settle s':>8} {'Δv max':>7} {'Δv tot':>7} {'wall s':>7} "
            f"{'solve p50 ms':>12} {'p99 ms':>7}")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        if isinstance(r, str):
            print(f"{name:<30} {r}")
            continue
        print(f"{name:<30} {_fmt(r['closest_m'], '9.3f')} {_fmt(r['settling_s'], '8.1f')} "
              f"{r['dv_max_m_s']:7.3f} {r['dv_total_m_s']:7.3f} {r['wall_s']:7.1f} "
              f"{_fmt(r['solve_p50_ms'], '12.2f')} {_fmt(r['solve_p99_ms'], '7.1f')}")


def plot(datasets: dict, out: Path, tol_m: float) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for name, ds in datasets.items():
        t = ds.time.values
        top.plot(t, closest_distance(ds), label=name)
        err = np.linalg.norm(ds.position.values - ds.target_position.values[None], axis=-1).max(axis=-1)
        bottom.semilogy(t, err, label=name)
    top.axhline(CONTACT_M, color="r", ls="--", lw=1, label=f"contact ({CONTACT_M} m)")
    top.set_ylabel("closest pairwise distance (m)")
    bottom.axhline(tol_m, color="k", ls=":", lw=1, label=f"settling band ({tol_m * 100:g} cm)")
    bottom.set_ylabel("largest distance to target (m)")
    bottom.set_xlabel("time (s)")
    top.legend(fontsize=8), bottom.legend(fontsize=8)
    top.set_title("spheres-reconfig: six SPHERES, 12 on/off thrusters each")
    fig.tight_layout()
    path = out / "controllers_spheres.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("controllers-spheres"), help="folder for the figure and JSON")
    ap.add_argument("--duration", type=float, default=None, help="duration_s (default: the built-in's 400 s)")
    ap.add_argument("--mpc-mode", choices=("joint", "distributed"), default="joint")
    ap.add_argument("--settle-m", type=float, default=0.02, help="settling band (m)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows, datasets = {}, {}
    for name, data in variants(args.duration, args.mpc_mode).items():
        if isinstance(data, str):
            print(f"{name}: {data}")
            rows[name] = data
            continue
        rows[name], datasets[name] = run_row(data, args.settle_m)
    print_table(rows)
    print(f"figure: {plot(datasets, args.out, args.settle_m)}")
    (args.out / "controllers_spheres.json").write_text(json.dumps(rows, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
