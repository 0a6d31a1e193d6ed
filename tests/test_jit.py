"""satform.sim.jit: helpers compiled for compiled callers only, and the kernels' one array type."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from satform.sim.jit import InnerFunction, inner, kernel_array, outer


@inner
def _twice_plus(x, out):
    out[0] = 2.0 * x + out[0]


@njit
def _caller(x):
    out = np.ones(1)
    _twice_plus(x, out)
    return out[0]


def test_an_inner_function_runs_inside_compiled_code():
    assert _caller(3.0) == 7.0


def test_an_inner_function_refuses_a_python_call_by_name():
    with pytest.raises(TypeError, match=r"_twice_plus is compiled for satform's numba kernels only"):
        _twice_plus(3.0, np.ones(1))


def test_inner_builds_no_wrappers_and_keeps_njit_options():
    disp = inner(error_model="numpy")(lambda x: x)
    assert isinstance(disp, InnerFunction)
    assert disp.targetoptions["no_cpython_wrapper"] and disp.targetoptions["no_cfunc_wrapper"]
    assert disp.targetoptions["error_model"] == "numpy" and disp.targetoptions["nopython"]


def test_the_kernels_inner_helpers_refuse_python_calls():
    from satform.control import tracking_kernel
    from satform.sim import plant_kernel
    for helper in (tracking_kernel.quat_product, tracking_kernel.rmv, plant_kernel._derivative):
        assert isinstance(helper, InnerFunction)
    with pytest.raises(TypeError, match=r"no Python entry point.*mirrors \(attitude\.quat_multiply\)"):
        tracking_kernel.quat_product((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))


def test_outer_runs_from_python_and_from_compiled_code_without_a_c_wrapper():
    twice = outer(nogil=True)(lambda x: 2.0 * x)
    assert twice.targetoptions["no_cfunc_wrapper"] and twice.targetoptions["nogil"]
    assert twice(3.0) == 6.0 and njit(lambda x: twice(x) + 1.0)(3.0) == 7.0


def test_every_kernel_entry_point_is_outer_or_inner():
    """No numba function of satform builds the C wrapper that nothing takes (each is ``outer``,
    ``inner``, or inlined into its callers), and each states its error model (numpy's): one left
    unset would take its first caller's, and the code cached would depend on the order."""
    import importlib

    from numba.core.registry import CPUDispatcher
    for name in ("sim.kernels", "sim.plant_kernel", "sim.vs_kernel", "sim.environment_kernels", "control.sync_kernel",
                 "control.tracking_kernel", "control.close_pairs"):
        module = importlib.import_module(f"satform.{name}")
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                options = value.targetoptions
                assert options.get("no_cfunc_wrapper") or options.get("inline") == "always", f"{name}.{attr}"
                if options.get("inline") != "always":  # an inlined helper is compiled with its caller's options
                    assert options.get("error_model") == "numpy", f"{name}.{attr}"


def test_outer_and_inner_compile_with_numpys_error_model_unless_told_otherwise():
    """A division by zero gives inf (as numpy does), with no raise path; a chosen model is kept."""
    @inner
    def _ratio(a, b, out):
        out[0] = a / b

    @outer
    def _kernel(a, b):
        out = np.empty(1)
        _ratio(a, b, out)
        return out[0]

    assert _kernel(1.0, 0.0) == np.inf and _ratio.targetoptions["error_model"] == "numpy"
    with pytest.raises(ZeroDivisionError):
        outer(error_model="python")(lambda a, b: a / b)(1.0, 0.0)


def test_a_kernel_cache_older_than_the_compile_options_is_dropped(tmp_path):
    """sim/jit.py sets every kernel's compile options: a cache index older than it goes, with no
    other dependency named; a newer one stays."""
    import os

    from satform.sim import jit
    module = tmp_path / "kernel_module.py"
    module.write_text("")
    (tmp_path / "__pycache__").mkdir()
    old = tmp_path / "__pycache__" / "kernel_module.f-1.py311.nbi"
    new = tmp_path / "__pycache__" / "kernel_module.g-2.py311.nbi"
    old.write_text(""), new.write_text("")
    options_time = os.stat(jit.__file__).st_mtime
    os.utime(old, (options_time - 60.0, options_time - 60.0))
    assert jit.drop_stale_numba_cache(str(module)) == 1
    assert not old.exists() and new.exists()


@pytest.mark.parametrize("make", [
    lambda: np.broadcast_to(np.eye(3), (4, 3, 3)),  # read-only view
    lambda: np.eye(3)[:, ::2],  # not contiguous
    lambda: np.arange(6).reshape(2, 3),  # integers
])
def test_kernel_array_is_a_contiguous_writable_float_copy_where_needed(make):
    a = make()
    b = kernel_array(a)
    assert b.flags.c_contiguous and b.flags.writeable and b.dtype == np.float64
    np.testing.assert_array_equal(b, a)


def test_kernel_array_keeps_an_array_that_already_fits():
    a = np.zeros((3, 3))
    assert kernel_array(a) is a
