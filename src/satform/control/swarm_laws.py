"""Whether a large swarm's flight-software stages run their compiled laws, and which ran.

From :data:`SWARM_MIN_N` satellites on, the tracking law (seed A eq. 13), the formation error
(eqs. 15–17) and collision avoidance's pair search use compiled twins of their numpy code
(:mod:`satform.control.tracking_kernel`, :mod:`satform.control.close_pairs`): the same numbers
to round-off (the pair search to the bit), without numpy's per-call cost on (N, 3) arrays.
Smaller formations — the papers' — keep the numpy laws they were validated with.

The engine turns them off with the rest of the compiled path (``integrator.compiled = false``,
``run_model(..., compiled=False)``: :func:`enabled`), and records which ran in the run's
``compiled_path`` (:func:`used`).
"""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["SWARM_MIN_N", "use_compiled", "enabled", "used"]

#: Satellites from which the compiled laws run: "above 64", as collision avoidance's
#: ``DENSE_MAX_N`` (the dense pair search up to 64).
SWARM_MIN_N = 65

_state = {"on": True, "used": set(), "announced": set()}


def use_compiled(n_satellites: int, law: str, kernel=None) -> bool:
    """Whether the stage of ``law`` (its name in words) runs its compiled twin for a swarm of
    ``n_satellites``; notes that it did, and says once per process when ``kernel`` (its numba
    function) compiles first."""
    if not (_state["on"] and n_satellites >= SWARM_MIN_N):
        return False
    _state["used"].add(law)
    if kernel is not None and law not in _state["announced"]:
        _state["announced"].add(law)
        from ..sim.compiled import dispatcher_will_compile, log
        if dispatcher_will_compile(kernel):
            log.info("compiling the numba %s of large swarms (the first run on this machine does it once)…", law)
    return True


@contextmanager
def enabled(on: bool):
    """Run the block with the compiled laws on or off; :func:`used` then names those that ran."""
    saved = _state["on"]
    _state["on"], _state["used"] = bool(on), set()
    try:
        yield
    finally:
        _state["on"] = saved


def used() -> list[str]:
    """The compiled laws that ran in the last :func:`enabled` block, sorted."""
    return sorted(_state["used"])
