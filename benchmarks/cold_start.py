"""Cold and warm start of every numba kernel: compiling it (an empty numba cache, as in a fresh
virtual environment) and loading it (every later process).

    python benchmarks/cold_start.py
    python benchmarks/cold_start.py --only plant

For each kernel, the cache files of its modules are deleted, then a short built-in scenario that
takes the kernel runs in a fresh process twice: "cold" (it compiles and stores the kernel) and
"warm" (it loads it). Each process times its first ``satform.simulate`` and a second one with
everything loaded; first − second is what the start cost the run (compiling, or loading, plus
the modules imported on first use, the same in both; ``--preload`` imports the result modules —
xarray, pandas, dask.array (which xarray imports at its first Dataset) — beforehand, leaving the
kernel's own start and numba's one-time set-up of its compiler context).

    python benchmarks/cold_start.py --empty-cache [--baseline-src ../satform-0.1/src] [--rounds 2]

``--empty-cache`` times each scenario as a fresh install would run it: every numba cache empty
(``NUMBA_CACHE_DIR`` pointed at a new directory), so whatever the scenario needs compiles, not one
kernel's modules only; then warm (the same directory, now filled). With ``--baseline-src`` the
same is run for another source tree (``PYTHONPATH``) in the same session, interleaved, for a
ratio. Wall and CPU seconds of first − second are both printed (CPU is steadier on a shared
machine).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import satform

SRC = Path(satform.__file__).resolve().parent

#: kernel → (the modules whose numba caches hold it, a built-in scenario and overrides that take it)
KERNELS = {
    "rigid_bodies": (["sim/kernels.py"], "attitude-feedback", ["duration_s=2"]),
    "attitude_sync": (["control/sync_kernel.py", "sim/environment_kernels.py"], "attitude-sync", ["duration_s=2"]),
    "plant": (["sim/plant_kernel.py"], "spheres-reconfig", ["duration_s=2"]),
    "vs_continuous": (["sim/vs_kernel.py", "control/tracking_kernel.py"], "vs-deep-space", ["duration_s=20"]),
    "swarm laws": (["control/close_pairs.py", "control/tracking_kernel.py"], "swarm-reconfig", ["duration_s=10"]),
}

_CHILD = r"""
import json, sys, time
import satform
name, preload, over = sys.argv[1], sys.argv[2] == "1", sys.argv[3:]
if preload:  # the run's lazily imported result/xarray stack, so that first - second is the kernel's own start
    import satform.sim.result  # noqa: F401
    try:  # xarray imports dask.array at its first Dataset when dask is installed (~0.4 s)
        import dask.array  # noqa: F401
    except ImportError:
        pass
walls, cpus = [], []
for _ in range(2):
    start, cpu = time.perf_counter(), time.process_time()
    result = satform.simulate(satform.load_scenario(name, overrides=over))
    walls.append(time.perf_counter() - start)
    cpus.append(time.process_time() - cpu)
print(json.dumps({"walls": walls, "cpus": cpus, "kernel": result.summary["integrator"]["kernel"]}))
"""


def clear_cache(modules: list[str]) -> int:
    """Delete the numba cache files of the given source files; returns how many."""
    count = 0
    for module in modules:
        source = SRC / module
        for path in (source.parent / "__pycache__").glob(f"{source.stem}.*.nb[ic]"):
            path.unlink()
            count += 1
    return count


def first_and_again(name: str, overrides: list[str], preload: bool = False, env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, name, "1" if preload else "0", *overrides],
                         capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", choices=list(KERNELS), default=list(KERNELS),
                        help="kernels to time (quote 'swarm laws': the grid pair search and the compiled tracking law)")
    parser.add_argument("--preload", action="store_true",
                        help="import the result modules (xarray, pandas, dask) before timing, so that the numbers "
                             "are the kernel's compile/load alone, not the first run's other imports")
    parser.add_argument("--empty-cache", action="store_true",
                        help="every numba cache empty (a new NUMBA_CACHE_DIR per scenario), as a fresh install")
    parser.add_argument("--baseline-src", help="with --empty-cache: also time this source tree (PYTHONPATH)")
    parser.add_argument("--rounds", type=int, default=1, help="with --empty-cache: repetitions (medians)")
    args = parser.parse_args(argv)
    if args.empty_cache:
        return _empty_cache(args)
    print(f"{'kernel':14s} {'scenario':18s} {'cold start s':>12s} {'warm start s':>12s} {'files':>6s} {'path':>12s}")
    for kernel in args.only:
        modules, name, overrides = KERNELS[kernel]
        removed = clear_cache(modules)
        cold = first_and_again(name, overrides, args.preload)
        warm = first_and_again(name, overrides, args.preload)
        cost = [r["walls"][0] - r["walls"][1] for r in (cold, warm)]
        print(f"{kernel:14s} {name:18s} {cost[0]:12.2f} {cost[1]:12.2f} {removed:6d} {warm['kernel']:>12s}")
    return 0


def _cold_and_warm(name: str, overrides: list[str], src: str | None, preload: bool) -> tuple[float, ...]:
    """(cold wall, cold CPU, warm wall, warm CPU) s: first − second simulate, a new cache."""
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        if src is not None:
            env["PYTHONPATH"] = str(Path(src).resolve())
        cold = first_and_again(name, overrides, preload, env)
        warm = first_and_again(name, overrides, preload, env)
    return tuple(r[k][0] - r[k][1] for r in (cold, warm) for k in ("walls", "cpus"))


def _empty_cache(args) -> int:
    trees = [("this tree", None)] + ([("baseline", args.baseline_src)] if args.baseline_src else [])
    print(f"{'scenario':18s} {'tree':10s} {'cold wall s':>11s} {'cold CPU s':>10s} {'warm wall s':>11s} "
          f"{'warm CPU s':>10s}")
    for kernel in args.only:
        _, name, overrides = KERNELS[kernel]
        results = {label: [] for label, _ in trees}
        for _ in range(args.rounds):
            for label, src in trees:  # interleaved
                results[label].append(_cold_and_warm(name, overrides, src, args.preload))
        for label, rows in results.items():
            med = [statistics.median(col) for col in zip(*rows)]
            print(f"{name:18s} {label:10s} {med[0]:11.2f} {med[1]:10.2f} {med[2]:11.2f} {med[3]:10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
