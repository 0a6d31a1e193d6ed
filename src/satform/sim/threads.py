"""Satellites shared among threads: the compiled per-satellite kernels of large swarms run on
every core the process may use.

The kernels (the plant's RK4 steps, the tracking law, the formation error's terms) treat each
satellite on its own, so they release the GIL (numba ``nogil``) and take a range of satellites;
:func:`over_satellites` splits the satellites into one contiguous range per thread. Each
satellite's arithmetic is the same on any thread, so the results do not depend on the thread
count (to the bit: ``tests/test_threads.py``).

Threads are used from :data:`PARALLEL_MIN_N` satellites (below it a hand-off to a thread costs
more than it saves). The count is every core of the process's CPU affinity, except:

- ``SATFORM_THREADS=K`` in the environment sets it (a whole number ≥ 1), in every process —
  workers included: with W workers a campaign then uses W·K threads;
- else a process started by ``multiprocessing`` — a campaign's or a tune's worker, a Dask
  worker — uses one, since its siblings already occupy the other cores.

A kernel call shares its satellites among at most one thread per 1,000 satellites.
The setting is checked before a run, a campaign or a tune starts (:func:`configured_threads`).
"""

from __future__ import annotations

import os
import queue
import threading

__all__ = ["PARALLEL_MIN_N", "configured_threads", "over_satellites", "thread_count"]

#: Satellites from which a kernel's satellites are shared among threads.
PARALLEL_MIN_N = 2000

_workers: list = []  # (jobs, results) queues of the helper threads, started on first use
_lock = threading.Lock()
_dispatch = threading.Lock()  # one call at a time shares the helpers; a concurrent one runs alone


def configured_threads() -> int | None:
    """``SATFORM_THREADS`` as a count (None where it is unset or blank); a ValueError naming the
    variable and the rule where it is anything but a whole number ≥ 1 in decimal digits."""
    env = os.environ.get("SATFORM_THREADS")
    if env is None or not env.strip():
        return None
    text = env.strip()
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        raise ValueError(f"SATFORM_THREADS must be a whole number ≥ 1 (threads per simulation; unset: every core, "
                         f"one in a campaign's or tune's worker), got {env!r}")
    return int(text)


def thread_count() -> int:
    """Threads for one kernel call (≥ 1); see the module docstring."""
    count = configured_threads()
    if count is not None:
        return count
    import multiprocessing
    if multiprocessing.parent_process() is not None:
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _serve(jobs: queue.SimpleQueue, results: queue.SimpleQueue) -> None:
    """A helper thread: run each (kernel, args) it is given; put None, or the exception."""
    while True:
        kernel, args = jobs.get()
        try:
            kernel(*args)
            results.put(None)
        except BaseException as exc:  # handed back to the caller
            results.put(exc)


def _helpers(count: int) -> list:
    """At least ``count`` helper threads (daemons, kept for the process: a hand-off to a waiting
    thread costs tens of µs, a new thread more)."""
    with _lock:
        while len(_workers) < count:
            pair = (queue.SimpleQueue(), queue.SimpleQueue())
            threading.Thread(target=_serve, args=pair, daemon=True, name=f"satform-{len(_workers) + 1}").start()
            _workers.append(pair)
        return _workers[:count]


def over_satellites(kernel, n: int, *args) -> None:
    """``kernel(*args, i0, i1)`` for contiguous ranges [i0, i1) covering 0 … n − 1: one range
    (this thread) below :data:`PARALLEL_MIN_N`, else one per thread, run at once (and on this
    thread alone while another thread's call holds the helpers). ``kernel`` must release the GIL
    and write only its own satellites' results."""
    threads = min(thread_count(), max(1, n // (PARALLEL_MIN_N // 2))) if n >= PARALLEL_MIN_N else 1
    if threads == 1 or not _dispatch.acquire(blocking=False):
        kernel(*args, 0, n)
        return
    try:
        _share(kernel, n, threads, args)
    finally:
        _dispatch.release()


def _share(kernel, n: int, threads: int, args: tuple) -> None:
    """:func:`over_satellites` on ``threads`` threads (this one and helpers)."""
    bounds = [n * k // threads for k in range(threads + 1)]
    helpers = _helpers(threads - 1)
    for k, (jobs, _) in enumerate(helpers, start=1):
        jobs.put((kernel, (*args, bounds[k], bounds[k + 1])))
    failure = None
    try:
        kernel(*args, bounds[0], bounds[1])  # the first range on this thread
    except BaseException as exc:
        failure = exc
    for _, results in helpers:  # wait for every helper, even after a failure here
        exc = results.get()
        failure = failure or exc
    if failure is not None:
        raise failure
