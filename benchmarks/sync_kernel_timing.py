"""Start-up cost of the compiled seed B kernel (satform.control.sync_kernel): cold and warm.

    python benchmarks/sync_kernel_timing.py            # warm: load from the numba cache
    python benchmarks/sync_kernel_timing.py --cold     # delete the cache first: compile

Each measurement is a fresh Python process that imports satform and calls
``sync_kernel.warm_up()`` (a 2-satellite, 2-step run with gravity gradient, the specialization
the seed B scenarios use); the import time is reported apart. "cold" deletes the numba cache
files of ``control/sync_kernel.py`` and ``sim/environment_kernels.py`` beforehand, so it
measures compiling them (the cache is then written again, so the next run is warm).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

PROBE = """
import json, time
t0 = time.perf_counter()
from satform.control import sync_kernel
t1 = time.perf_counter()
seconds = sync_kernel.warm_up()
hits = sum(sum(sync_kernel.entry_point(g).stats.cache_hits.values()) for g in (True, False))
print(json.dumps({"import_s": t1 - t0, "kernel_s": seconds, "cache_hits": hits}))
"""


def clear_sync_kernel_cache() -> int:
    """Delete the numba cache files of the seed B kernel and the environment pieces; how many."""
    import satform

    root = Path(satform.__file__).parent
    files = [p for folder, stem in ((root / "control", "sync_kernel"), (root / "sim", "environment_kernels"))
             for pattern in (f"{stem}.*.nbi", f"{stem}.*.nbc") for p in (folder / "__pycache__").glob(pattern)]
    for p in files:
        p.unlink()
    return len(files)


def probe() -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true", help="delete the kernel's numba cache first")
    parser.add_argument("--repeats", type=int, default=3, help="warm measurements")
    args = parser.parse_args()
    if args.cold:
        removed = clear_sync_kernel_cache()
        r = probe()
        print(f"cold (compiled; {removed} cache files removed): kernel {r['kernel_s']:.2f} s, "
              f"import {r['import_s']:.2f} s", flush=True)
    for _ in range(args.repeats):
        r = probe()
        how = "warm (loaded from the cache)" if r["cache_hits"] else "cold (compiled)"
        print(f"{how}: kernel {r['kernel_s']:.2f} s, import {r['import_s']:.2f} s", flush=True)


if __name__ == "__main__":
    main()
