"""Seed A's built-in scenarios, this tree against a baseline release, side by side, interleaved.

    python benchmarks/seed_a.py --baseline-python ../venv-0.1/bin/python
    python benchmarks/seed_a.py --baseline-python ../venv-0.1/bin/python --only spheres-reconfig --rounds 5
    python benchmarks/seed_a.py                       # this tree only: the compiled path against numpy

Each timing is ``satform.simulate(satform.load_scenario(NAME))`` in a fresh process, run once
in that process ("first": the numba cache loaded and any module imported on first use, as a
user's ``satform run`` pays them; "process": the same with ``import satform`` before it) and
again ("again", with everything loaded); the
rounds alternate baseline / this tree / this tree on numpy (``integrator.compiled = false``) so
that all three see the same load of a shared machine. Prints the medians and the ratios.

The baseline is any checkout of an earlier release with a virtual environment where it is
installed (``git worktree add ../satform-0.1 f6206c2 && python -m venv ../venv-0.1 &&
../venv-0.1/bin/pip install ../satform-0.1``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

SCENARIOS = ("spheres-reconfig", "vs-deep-space", "vs-orbit")

_CHILD = r"""
import json, sys, time
process_start = time.perf_counter()
import satform
name, numpy_path = sys.argv[1], sys.argv[2] == "1"
over = ["integrator.compiled=false"] if numpy_path else []
walls, stats = [], None
for _ in range(2):
    scenario = satform.load_scenario(name, overrides=over) if over else satform.load_scenario(name)
    start = time.perf_counter()
    result = satform.simulate(scenario)
    walls.append(time.perf_counter() - start)
    if len(walls) == 1:
        process = time.perf_counter() - process_start
    stats = result.summary.get("integrator", {})
print(json.dumps({"walls": walls, "process": process, "kernel": stats.get("kernel"),
                  "evaluations": stats.get("n_derivative_evaluations"),
                  "jacobians": stats.get("n_jacobian_evaluations")}))
"""


def timed(python: str, name: str, numpy_path: bool = False) -> dict:
    """One fresh process's two timings of a built-in scenario."""
    out = subprocess.run([python, "-c", _CHILD, name, "1" if numpy_path else "0"], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{python} on {name} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline-python", help="the Python of a virtual environment with the baseline installed")
    parser.add_argument("--only", nargs="+", choices=SCENARIOS, default=list(SCENARIOS))
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    runs: dict[tuple[str, str], list[dict]] = {}
    for name in args.only:
        for _ in range(args.rounds):
            if args.baseline_python:
                runs.setdefault((name, "baseline"), []).append(timed(args.baseline_python, name))
            runs.setdefault((name, "this tree"), []).append(timed(sys.executable, name))
            runs.setdefault((name, "this tree, numpy"), []).append(timed(sys.executable, name, numpy_path=True))
    print(f"{'scenario':18s} {'run':18s} {'process s':>9s} {'first s':>9s} {'again s':>9s} {'kernel':>12s} "
          f"{'evaluations':>12s} {'jacobians':>10s}")
    medians = {}
    for (name, who), rows in runs.items():
        first = statistics.median(r["walls"][0] for r in rows)
        again = statistics.median(r["walls"][1] for r in rows)
        process = statistics.median(r["process"] for r in rows)
        medians[name, who] = (first, again, process)
        last = rows[-1]
        print(f"{name:18s} {who:18s} {process:9.3f} {first:9.3f} {again:9.3f} {str(last['kernel']):>12s} "
              f"{str(last['evaluations']):>12s} {str(last['jacobians']):>10s}")
    print()
    for name in args.only:
        first, again, process = medians[name, "this tree"]
        numpy_first, numpy_again, numpy_process = medians[name, "this tree, numpy"]
        line = f"{name:18s} speed-up over this tree's numpy path: process {numpy_process / process:5.1f}×, " \
               f"first {numpy_first / first:5.1f}×, again {numpy_again / again:5.1f}×"
        if (name, "baseline") in medians:
            base_first, base_again, base_process = medians[name, "baseline"]
            line += f"; over the baseline: process {base_process / process:5.1f}×, first {base_first / first:5.1f}×, " \
                    f"again {base_again / again:5.1f}×"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
