"""Cold and warm start of every numba kernel: compiling it (an empty numba cache, as in a fresh
virtual environment) and loading it (every later process).

    python benchmarks/cold_start.py
    python benchmarks/cold_start.py --only plant

For each kernel, the cache files of its modules are deleted, then a short built-in scenario that
takes the kernel runs in a fresh process twice: "cold" (it compiles and stores the kernel) and
"warm" (it loads it). Each process times its first ``satform.simulate`` and a second one with
everything loaded; first − second is what the start cost the run (compiling, or loading, plus
the modules imported on first use, the same in both; ``--preload`` imports the result modules —
xarray, pandas, dask, most of those — beforehand, leaving the kernel's own start and numba's
one-time set-up of its compiler context).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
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
walls = []
for _ in range(2):
    start = time.perf_counter()
    result = satform.simulate(satform.load_scenario(name, overrides=over))
    walls.append(time.perf_counter() - start)
print(json.dumps({"walls": walls, "kernel": result.summary["integrator"]["kernel"]}))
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


def first_and_again(name: str, overrides: list[str], preload: bool = False) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, name, "1" if preload else "0", *overrides],
                         capture_output=True, text=True)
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
    args = parser.parse_args(argv)
    print(f"{'kernel':14s} {'scenario':18s} {'cold start s':>12s} {'warm start s':>12s} {'files':>6s} {'path':>12s}")
    for kernel in args.only:
        modules, name, overrides = KERNELS[kernel]
        removed = clear_cache(modules)
        cold = first_and_again(name, overrides, args.preload)
        warm = first_and_again(name, overrides, args.preload)
        cost = [r["walls"][0] - r["walls"][1] for r in (cold, warm)]
        print(f"{kernel:14s} {name:18s} {cost[0]:12.2f} {cost[1]:12.2f} {removed:6d} {warm['kernel']:>12s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
