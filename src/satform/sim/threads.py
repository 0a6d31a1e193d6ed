"""Satellites shared among threads: the compiled per-satellite kernels of large swarms run on
every core the process may use.

The kernels (the plant's RK4 steps, the tracking law, the formation error's terms) treat each
satellite on its own, so they release the GIL (numba ``nogil``) and take a range of satellites;
:func:`over_satellites` splits the satellites into one contiguous range per thread. Each
satellite's arithmetic is the same on any thread, so the results do not depend on the thread
count (to the bit: ``tests/test_threads.py``).

Threads are used from :data:`PARALLEL_MIN_N` satellites (below it a hand-off to a thread costs
more than it saves). The count is every core of the process's CPU affinity, except:

- ``SATFORM_THREADS=K`` in the environment sets it (an integer ≥ 1);
- a process started by ``multiprocessing`` — a campaign's or a tune's worker, a Dask worker —
  uses one, since its siblings already occupy the other cores.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["PARALLEL_MIN_N", "over_satellites", "thread_count"]

#: Satellites from which a kernel's satellites are shared among threads.
PARALLEL_MIN_N = 2000

_pool: dict = {"executor": None, "size": 0}
_lock = threading.Lock()


def thread_count() -> int:
    """Threads for one kernel call (≥ 1); see the module docstring."""
    env = os.environ.get("SATFORM_THREADS")
    if env is not None and env.strip():
        try:
            count = int(env)
        except ValueError:
            count = 0
        if count < 1:
            raise ValueError(f"SATFORM_THREADS must be an integer ≥ 1, got {env!r}")
        return count
    import multiprocessing
    if multiprocessing.parent_process() is not None:
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _executor(size: int) -> ThreadPoolExecutor:
    with _lock:
        if _pool["size"] != size:
            if _pool["executor"] is not None:
                _pool["executor"].shutdown(wait=True)
            _pool["executor"], _pool["size"] = ThreadPoolExecutor(max_workers=size,
                                                                  thread_name_prefix="satform"), size
        return _pool["executor"]


def over_satellites(kernel, n: int, *args) -> None:
    """``kernel(*args, i0, i1)`` for contiguous ranges [i0, i1) covering 0 … n − 1: one range
    (this thread) below :data:`PARALLEL_MIN_N`, else one per thread, run at once. ``kernel``
    must release the GIL and write only its own satellites' results."""
    threads = min(thread_count(), max(1, n // (PARALLEL_MIN_N // 2))) if n >= PARALLEL_MIN_N else 1
    if threads == 1:
        kernel(*args, 0, n)
        return
    bounds = [n * k // threads for k in range(threads + 1)]
    pool = _executor(threads - 1)
    futures = [pool.submit(kernel, *args, bounds[k], bounds[k + 1]) for k in range(1, threads)]
    kernel(*args, bounds[0], bounds[1])  # the first range on this thread
    for f in futures:
        f.result()
