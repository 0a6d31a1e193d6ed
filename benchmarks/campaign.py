"""Time a Monte Carlo campaign: ``attitude-sync`` (the performance goal: 1,000 full-length runs
in ≤ 60 s wall on 2 cores), or seed A's main job dispersed (``--spheres``: 1,000 runs of
``spheres-reconfig`` in ≤ 30 minutes on 2 cores).

    python benchmarks/campaign.py                       # 1000 runs, 2 workers, default batch
    python benchmarks/campaign.py --runs 200 --batch-size 50 100 --workers 2
    python benchmarks/campaign.py --spheres --runs 100  # the CI-sized form of the 1,000-run goal

``--spheres``: each run's six start positions dispersed by 5 cm (1σ per axis) and its real
thrusters tilted by 1° (1σ, ``actuators.misalignment_deg``; the flight software keeps the
nominal layout), the full 400 s.

Each (batch size) is a fresh campaign in a temporary directory; the wall time includes
planning, worker start-up, the runs, merging and the outputs (table, statistics, figures,
report). The CPU time (this process and its workers) shows what the machine gave: on a
shared machine, wall ≈ CPU / workers only when the cores are free.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from satform.campaign import default_batch_size, run_campaign


def _cpu_s() -> np.ndarray:
    """CPU seconds used so far by this process and by its finished worker processes."""
    return np.array([r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                       resource.getrusage(resource.RUSAGE_CHILDREN))])


SPHERES_DISPERSIONS = [f"satellites.{k}.initial_offset_m=offset_normal(0.05)" for k in range(1, 7)]


def time_campaign(runs: int, workers: int, batch_size: int | None, overrides: list[str],
                  scenario: str = "attitude-sync", dispersions: list[str] = ()) -> tuple[float, np.ndarray, object]:
    """Wall time (s), CPU time (s: campaign process, workers) of one fresh campaign, and its result."""
    with tempfile.TemporaryDirectory(prefix="satform-campaign-") as tmp:
        start, cpu = time.perf_counter(), _cpu_s()
        result = run_campaign(scenario, runs, overrides=overrides, dispersions=dispersions, workers=workers,
                              batch_size=batch_size, out_dir=Path(tmp))
        return time.perf_counter() - start, _cpu_s() - cpu, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batch-size", type=int, nargs="*", default=[None],
                        help="one or more batch sizes to compare (default: the campaign's default)")
    parser.add_argument("--set", action="append", default=[], help="scenario override, e.g. duration_s=30")
    parser.add_argument("--spheres", action="store_true", help="spheres-reconfig, dispersed (see above)")
    args = parser.parse_args()
    name = "spheres-reconfig" if args.spheres else "attitude-sync"
    dispersions = SPHERES_DISPERSIONS if args.spheres else []
    overrides = (["actuators.misalignment_deg=1.0"] if args.spheres else []) + args.set
    for batch in args.batch_size:
        wall, cpu, result = time_campaign(args.runs, args.workers, batch, overrides, name, dispersions)
        used = batch or default_batch_size(args.runs)
        failed = result.aggregate["runs_failed"]
        if args.spheres:
            print(f"  per run: {wall / args.runs * args.workers:.2f} s of a worker; 1,000 runs would take "
                  f"{wall / args.runs * 1000 / 60:.1f} min on {args.workers} workers at this rate")
        print(f"{name} × {args.runs} runs, {args.workers} workers, batch {used}: "
              f"{wall:.1f} s wall, {args.runs / wall:.1f} runs/s ({failed} failed); CPU {cpu[0]:.1f} s "
              f"in the campaign process + {cpu[1]:.1f} s in the workers, i.e. about "
              f"{cpu[0] + cpu[1] / args.workers:.0f} s wall on {args.workers} free cores", flush=True)


if __name__ == "__main__":
    main()
