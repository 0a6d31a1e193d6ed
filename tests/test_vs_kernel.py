"""Seed A's continuous pipeline compiled (satform.sim.vs_kernel) against the numpy pipeline: the
derivative, the batched Jacobian and the records to round-off, the built-in stages end to end, and
what the kernel refuses."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

import satform
from satform.scenario.build import build
from satform.scenario.loader import validate_scenario
from satform.sim.engine import _batched_fd_jacobian, run_model
from satform.sim.vs_kernel import VSPipeline

from test_compiled import BASES, EXAMPLES, _with

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _model(data: dict):
    return build(validate_scenario(data, "vs kernel test")).model


def _configurations():
    base = BASES["vs_continuous"]
    yield "lvlh-two-body", base
    yield "tracking-options", _with(base, "controller", EXAMPLES[("controller", "vs_tracking")])
    guidance = copy.deepcopy(EXAMPLES[("guidance", "virtual_structure")])
    guidance["gains"].update({"k_p": 1e-3, "k_a": 1e-2, "k_e": 1e-2})  # eq. 12's non-smooth terms
    yield "vs-options", _with(base, "guidance", guidance)
    deep = {k: v for k, v in copy.deepcopy(base).items() if k not in ("orbit", "environment")}
    yield "deep-space", {**deep, "reference_frame": "inertial"}
    cw = copy.deepcopy(base)
    cw["environment"]["forces"] = [{"type": "cw"}]
    yield "lvlh-cw-cancelled", _with(cw, "controller", EXAMPLES[("controller", "vs_tracking")])


CONFIGS = dict(_configurations())


def _moving_geometry(model) -> None:
    """Offsets that move in the VS frame (rates of FormationGeometry no scenario key sets)."""
    g = model.fsw.guidance
    n = g.geometry.n_satellites
    rng = np.random.default_rng(5)
    g.geometry = dataclasses.replace(g.geometry, offset_velocity=rng.normal(0, 0.05, (n, 3)),
                                     angular_velocity_offset=rng.normal(0, 0.01, (n, 3)))


def _states(model, count: int, seed: int = 0) -> np.ndarray:
    """States scattered around the initial one: positions, rates, attitudes and the VS (m, kg, s)."""
    rng = np.random.default_rng(seed)
    x0 = np.asarray(model.initial_state(), dtype=float)
    return x0 + rng.normal(0.0, 0.3, (count,) + x0.shape) * np.maximum(np.abs(x0), 1.0)


def _close(a: np.ndarray, b: np.ndarray, what: str, rel: float = 1e-12) -> None:
    """Round-off agreement: each entry within ``rel`` of the largest entry of its row."""
    scale = np.maximum(np.abs(b).max(axis=-1, keepdims=True), 1e-300)
    assert np.all(np.abs(a - b) <= rel * scale), f"{what}: largest difference {np.max(np.abs(a - b) / scale):.3g}"


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("moving_offsets", [False, True])
def test_derivative_matches_the_numpy_pipeline(name, moving_offsets):
    model = _model(CONFIGS[name])
    if moving_offsets:
        _moving_geometry(model)
    pipeline = VSPipeline(model)
    for y in _states(model, 20):
        fast = pipeline.derivative(12.5, y)
        slow = model.derivative(12.5, model.normalize(y), None)
        _close(fast[None], slow[None], name)


def test_derivative_of_a_batch_of_runs():
    model = _model(CONFIGS["lvlh-two-body"])
    pipeline = VSPipeline(model)
    ys = _states(model, 3, seed=1)  # (3, n): three runs side by side, as a batched solve lays them out
    fast = pipeline.derivative(0.0, ys.ravel()).reshape(ys.shape)
    _close(fast, model.derivative(0.0, model.normalize(ys), None), "batch")


@pytest.mark.parametrize("name", ["lvlh-two-body", "vs-options"])
def test_jacobian_matches_the_batched_finite_differences(name):
    model = _model(CONFIGS[name])
    pipeline = VSPipeline(model)
    y = _states(model, 1, seed=2)[0]
    fast = pipeline.jacobian(3.0, y)
    slow = _batched_fd_jacobian(model, 3.0, y, y.shape)
    assert fast.shape == (y.size, y.size)
    # forward differences over a step of √eps·|y|: a last-bit change in f moves an entry by
    # about eps·|f|/step, so compare to that scale
    step = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(y), 1.0)
    f = np.abs(model.derivative(3.0, model.normalize(y), None))
    bound = 1e-12 * (f.max() / step)[None, :] + 1e-9 * np.abs(slow)
    assert np.all(np.abs(fast - slow) <= bound)


@pytest.mark.parametrize("name", ["lvlh-two-body", "tracking-options", "deep-space"])
def test_records_match_the_model_record(name):
    model = _model(CONFIGS[name])
    pipeline = VSPipeline(model)
    times = np.array([0.0, 1.5, 7.0, 20.0])
    states = _states(model, len(times), seed=3)
    fast = pipeline.records(times, states)
    for k, (t, y) in enumerate(zip(times, states)):
        slow = model.record(float(t), model.normalize(y), None, None)
        assert set(fast) == set(slow)
        for key, value in slow.items():
            _close(np.atleast_1d(fast[key][k]).reshape(1, -1), np.atleast_1d(value).reshape(1, -1), key)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["vs-deep-space", "vs-orbit"])
def test_built_in_stages_run_compiled_and_agree(scenario):
    """Seed A stages 1 and 2 (the orbit's deep-space twin too) on the kernel: the numpy path's
    records to the solver's tolerance (in practice: to the bit, the paths take the same steps)."""
    runs = {}
    for compiled in ("true", "false"):
        result = satform.simulate(satform.load_scenario(scenario, overrides=["duration_s=150.0",
                                                                              f"integrator.compiled={compiled}"]))
        runs[compiled] = result
    fast, slow = runs["true"], runs["false"]
    assert fast.summary["integrator"]["kernel"] == "numba-pipeline"
    assert "vs_continuous" in fast.summary["integrator"]["compiled_path"]
    assert slow.summary["integrator"]["kernel"] == "numpy"
    assert set(fast.dataset.data_vars) == set(slow.dataset.data_vars)
    for key in slow.dataset.data_vars:
        a, b = fast.dataset[key].values, slow.dataset[key].values
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9 * max(np.abs(b).max(), 1e-300), err_msg=key)


def _refusal(data: dict) -> str:
    scenario = validate_scenario(data, "vs kernel refusal")
    b = build(scenario)
    traj = run_model(b.model, scenario.duration_s, integrator=b.integrator,
                     record_interval_s=scenario.record_interval_s)
    assert traj.stats["kernel"] == "numpy"
    return traj.stats["compiled_path"]


@pytest.mark.slow
def test_refusals_name_the_reason():
    base = copy.deepcopy(BASES["vs_continuous"])
    base["duration_s"] = 2.0
    j2 = copy.deepcopy(base)
    j2["environment"]["forces"].append({"type": "j2"})
    assert "j2" in _refusal(j2) and "no vs_continuous form" in _refusal(j2)
    clipped = {**base, "shapers": [{"type": "saturation", "force_N": 5.0}]}
    assert "vs_continuous" in _refusal(clipped)
    elliptic = {**base, "orbit": {"semi_major_axis_m": 7.5e6, "eccentricity": 0.05}}
    assert "elliptic" in _refusal(elliptic)
    off = {**base, "integrator": {**base["integrator"], "compiled": False}}
    assert "turned off" in _refusal(off)


def test_a_subclass_of_the_tracking_law_runs_on_numpy():
    """Deny by default: a user's subclass may compute something else, so it has no compiled form."""
    from satform.fsw.controllers.vs_tracking import VSTracking

    class Tweaked(VSTracking):
        pass

    model = _model(CONFIGS["lvlh-two-body"])
    model.fsw.controller.__class__ = Tweaked
    assert "no vs_continuous form" in VSPipeline.refuses(model)


@pytest.mark.parametrize("method", ["bdf", "radau"])
def test_every_stiff_method_runs_on_the_kernel(method):
    """Each of the schema's stiff methods reaches scipy by its own spelling and takes the kernel."""
    scenario = satform.load_scenario("vs-deep-space", [f"integrator.method='{method}'", "duration_s=30.0"])
    result = satform.simulate(scenario)
    assert result.summary["integrator"]["name"] == method
    assert result.summary["integrator"]["kernel"] == "numba-pipeline"


@pytest.mark.parametrize("nonsmooth", [False, True])
def test_the_compiled_vs_law_is_numpys_to_the_bit(nonsmooth):
    """vs_derivative_compiled (what a large swarm's sampled guidance runs) against
    virtual_structure.vs_derivative, over random states, formation errors and a batch; with the
    eq. 12 terms k_p, k_a, k_e on as well."""
    from satform.control.virtual_structure import vs_derivative
    from satform.sim.vs_kernel import vs_derivative_compiled, vs_law_arrays

    g = build(satform.load_scenario("vs-orbit")).model.fsw.guidance
    gains = dataclasses.replace(g.gains, k_p=0.3, k_a=0.2, k_e=0.1) if nonsmooth else g.gains
    law = vs_law_arrays(gains, g.goal)
    rng = np.random.default_rng(5)
    vs = g.goal.as_state() + rng.normal(0.0, 0.3, (4, 19))
    vs[:, 6:10] /= np.linalg.norm(vs[:, 6:10], axis=-1, keepdims=True)
    E = np.abs(rng.normal(0.0, 2.0, 4))
    for a, b in [(vs_derivative(vs, E, gains, g.goal), vs_derivative_compiled(vs, E, law)),
                 (vs_derivative(vs[1], E[1], gains, g.goal), vs_derivative_compiled(vs[1], E[1], law))]:
        assert np.array_equal(a[0], b[0])
        for x, y in zip(a[1], b[1]):
            assert x.shape == y.shape and np.array_equal(x, y)
