"""The compiled tracking law and formation error of large swarms (satform.control.tracking_kernel)
against their numpy twins, through the stages that use them."""

from __future__ import annotations

import numpy as np
import pytest

import satform
from satform.control.virtual_structure import desired_accelerations, desired_states
from satform.dynamics.plant import PlantState
from satform.control import swarm_laws
from satform.scenario.build import build
from satform.fsw.signals import Reference

N = 70  # above swarm_laws.SWARM_MIN_N


def _fsw(overrides: list[str]):
    scenario = satform.load_scenario("swarm-reconfig", [f"n_satellites={N}", *overrides])
    return build(scenario).model.fsw


def _nav(batch: tuple[int, ...], seed: int) -> PlantState:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=batch + (N, 4))
    return PlantState(rng.normal(0, 5.0, batch + (N, 3)), rng.normal(0, 0.1, batch + (N, 3)),
                      q / np.linalg.norm(q, axis=-1, keepdims=True), rng.normal(0, 0.05, batch + (N, 3)))


def _moving_vs(fsw, seed: int) -> np.ndarray:
    """A VS state that moves, turns and stretches (19,)."""
    rng = np.random.default_rng(seed)
    vs = fsw.guidance.initial_state() + rng.normal(0, 0.05, 19)
    vs[6:10] /= np.linalg.norm(vs[6:10])
    return vs


@pytest.mark.parametrize("overrides", [[], ["controller.cancel_orbital_terms=false"],
                                       ["controller.max_position_error_m=0.5", "controller.K_r=[0.01, 0.02, 0.03]"],
                                       ["reference_frame='inertial'"]])
@pytest.mark.parametrize("batch", [(), (2,)])
def test_swarm_command_matches_the_numpy_law(overrides, batch):
    fsw = _fsw(overrides)
    controller, guidance = fsw.controller, fsw.guidance
    nav = _nav(batch, seed=len(overrides))
    vs = _moving_vs(fsw, seed=1)
    desired = desired_states(vs, guidance.geometry)
    acc = desired_accelerations(vs, np.random.default_rng(2).normal(0, 1e-3, 19), guidance.geometry)
    reference = Reference(desired, acc)
    fast = controller.command(3.0, nav, reference, None, None, None)[0]
    with swarm_laws.enabled(False):  # the numpy law
        slow = controller.command(3.0, nav, reference, None, None, None)[0]
    for name in ("force_ref", "torque"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape == batch + (N, 3)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15 * np.abs(b).max(), err_msg=name)


@pytest.mark.parametrize("frame", ["lvlh", "inertial"])
@pytest.mark.parametrize("batch", [(), (3,)])
def test_swarm_formation_error_matches_the_numpy_error(frame, batch):
    overrides = [] if frame == "lvlh" else ["reference_frame='inertial'"]
    guidance = _fsw(overrides).guidance
    nav = _nav(batch, seed=4)
    vs = np.broadcast_to(_moving_vs(_fsw(overrides), seed=5), batch + (19,))  # one VS per formation
    fast = guidance.reference(2.0, nav, vs)
    guidance._cache.clear()
    with swarm_laws.enabled(False):
        slow = guidance.reference(2.0, nav, vs)
    assert np.shape(fast.extras["E"]) == np.shape(slow.extras["E"]) == batch
    np.testing.assert_allclose(fast.extras["E"], slow.extras["E"], rtol=1e-13)
    np.testing.assert_allclose(fast.state_dot, slow.state_dot, rtol=1e-12, atol=1e-18)


def test_compiled_false_runs_the_numpy_laws_and_the_path_names_them():
    """integrator.compiled = false turns the swarm's compiled laws off with the rest; with it on,
    compiled_path names the laws that ran, and both runs give the same records to round-off."""
    runs = {}
    for compiled in ("true", "false"):
        scenario = satform.load_scenario("swarm-reconfig", [f"n_satellites={N}", "duration_s=20.0",
                                                            "record_interval_s=5.0", f"integrator.compiled={compiled}"])
        runs[compiled] = satform.simulate(scenario)
    on, off = (runs[k].summary["integrator"]["compiled_path"] for k in ("true", "false"))
    for law in ("tracking law", "formation error", "grid pair search"):
        assert law in on and law not in off
    for key in ("position", "velocity", "attitude", "force", "torque"):
        a, b = runs["true"].dataset[key].values, runs["false"].dataset[key].values
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max(), err_msg=key)
