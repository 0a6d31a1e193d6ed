"""What the numba kernels share to compile less: helpers compiled for compiled callers only, and
the one array type the kernels take.

A cold start is numba's typing and lowering in Python (docs/architecture.md, "Cold start"), so it
grows with every specialisation and every function compiled as its own entry point:

* :func:`outer` compiles a kernel that Python calls (compiled code may call it too): numba
  builds its CPython wrapper but not the C-callable one that nothing in satform takes (10–20 ms
  of compiling each, measured).
* :func:`inner` compiles a helper that only other compiled functions call. numba builds no
  CPython or C-callable wrapper for it (``no_cpython_wrapper``, ``no_cfunc_wrapper``; about a
  tenth of a second of compiling each, measured), and a call from Python is refused with a
  ``TypeError`` instead of reaching a function that has no Python entry point.
* Both compile with ``error_model="numpy"`` unless told otherwise: a division by zero gives
  inf/nan, as in the numpy path the kernels mirror (the engines refuse a non-finite state),
  instead of a raise path. A raise path costs at run time: numba keeps reference counting on
  the array arguments around the call of a helper that can raise (the rigid-body kernel ran at
  half speed for two such MRP helpers, measured). A helper that leaves its error model unset
  takes its first caller's, so the code cached on a machine would depend on which kernel
  compiled it first.
* :func:`drop_stale_numba_cache`: numba checks only a kernel's own source file for changes, so
  each kernel module drops its cache when a module it compiles in (or this one) is newer (numba's
  default cache location, ``__pycache__`` beside the source; with ``NUMBA_CACHE_DIR`` set, clear
  that directory after editing these files).
* :func:`kernel_array` gives the arrays a kernel takes one type: numba compiles a read-only or a
  non-contiguous array as another type, so a kernel fed a frozen model's read-only inertia and a
  controller's writable copy would compile everything it calls twice.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
from numba import njit
from numba.core.registry import CPUDispatcher

__all__ = ["inner", "outer", "kernel_array", "InnerFunction", "drop_stale_numba_cache"]


def _with_error_model(options: dict) -> dict:
    """``options`` with numba's ``error_model`` set: "numpy" unless the caller chose one."""
    return {"error_model": "numpy", **options}


class InnerFunction(CPUDispatcher):
    """A numba function compiled for compiled callers only (see :func:`inner`): calling it from
    Python raises ``TypeError``."""

    def __call__(self, *args, **kwargs):
        twin = re.search(r"[Mm]irrors ([\w.]*\w)", " ".join((self.py_func.__doc__ or "").split()))
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is compiled for satform's "
                        "numba kernels only (it has no Python entry point); call the numpy function it mirrors"
                        + (f" ({twin.group(1)})" if twin else ""))


def inner(fn=None, *, cache: bool = True, **options):
    """Decorate ``fn`` as :func:`numba.njit` does (``nopython``, ``cache``, ``error_model``…),
    for compiled callers only: no wrappers to build, a Python call refused (:class:`InnerFunction`),
    ``error_model="numpy"`` unless given."""
    def wrap(f):
        dispatcher = InnerFunction(f, targetoptions={"nopython": True, "no_cpython_wrapper": True,
                                                     "no_cfunc_wrapper": True, **_with_error_model(options)})
        if cache:
            dispatcher.enable_caching()
        return dispatcher

    return wrap if fn is None else wrap(fn)


def outer(fn=None, *, cache: bool = True, **options):
    """Decorate ``fn`` as :func:`numba.njit` does (``cache``, ``nogil``, ``error_model``…), for
    Python callers: without the C-callable wrapper (``no_cfunc_wrapper``), ``error_model="numpy"``
    unless given."""
    def wrap(f):
        return njit(cache=cache, no_cfunc_wrapper=True, **_with_error_model(options))(f)

    return wrap if fn is None else wrap(fn)


def kernel_array(a, dtype=float) -> np.ndarray:
    """``a`` as a C-contiguous, writable array of ``dtype`` (itself where it already is, else a
    copy): the one array type the kernels compile for."""
    return np.require(a, dtype=dtype, requirements=["C_CONTIGUOUS", "WRITEABLE"])


def drop_stale_numba_cache(module_file: str, dependencies: list[str] = ()) -> int:
    """Remove ``module_file``'s numba cache index files that are older than any of the
    ``dependencies`` (source files whose njit functions it compiles in) or than this module (whose
    decorators set the compile options), so that numba compiles it again instead of loading
    machine code built from their old versions.

    Only numba's default cache location is handled (``__pycache__`` beside ``module_file``);
    a dependency dated in the future (clock skew) is ignored rather than recompiling every time.
    Returns the number of index files removed.
    """
    source = Path(module_file)
    newest = max(Path(d).stat().st_mtime for d in [__file__, *dependencies])
    if newest > time.time():
        return 0
    removed = 0
    for index in (source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"):
        try:
            if index.stat().st_mtime < newest:
                index.unlink()
                removed += 1
        except OSError:  # gone already (another process), or a read-only install
            pass
    return removed
