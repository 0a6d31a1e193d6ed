"""The CBF safety filter (shaper ``safety_filter``, :mod:`satform.fsw.safety_filter`): it keeps
SPHERES apart where the nominal controller would make them collide, changes nothing where no pair
is near, solves its QP to the CBF rows and the body-axes box, refuses bad keys, and batches."""

from __future__ import annotations

import tomllib
import warnings
from typing import NamedTuple

import numpy as np
import pytest

import satform
from satform.attitude import quat_from_axis_angle, quat_to_matrix
from satform.fsw.safety_filter import SafetyFilter, cbf_rows
from satform.fsw.signals import Command, Reference, Signals
from satform.scenario.build import build
from satform.scenario.loader import ScenarioError, scenario_text, validate_scenario

CONTACT_M = 0.22  # two 0.22 m SPHERES touch at this centre distance
MARGIN_M = 0.05
KEEP_OUT_M = CONTACT_M + MARGIN_M
MASS_KG = 4.21  # SPHERES
CAP_N = 0.04  # SPHERES per-axis capacity over a 1 s cycle (0.2 N × 20 %)


class Nav(NamedTuple):
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray


def head_on_data(shapers: list[dict], duration_s: float = 60.0) -> dict:
    """Two SPHERES sent through each other's places along x, in deep space (nothing but the
    shapers can stop them), tracking pull capped at 0.5 m of position error."""
    data = tomllib.loads(scenario_text("spheres-reconfig"))
    data.update(name="head-on", duration_s=duration_s, record_interval_s=0.1, reference_frame="inertial")
    data.pop("orbit")
    data.pop("environment")
    data["controller"]["max_position_error_m"] = 0.5
    data["satellites"] = [{"initial_offset_m": [-1.0, 0.0, 0.0], "offset_m": [1.0, 0.0, 0.0]},
                          {"initial_offset_m": [1.0, 0.0, 0.0], "offset_m": [-1.0, 0.0, 0.0]}]
    data["shapers"] = shapers
    return data


def run(data: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        return satform.simulate(validate_scenario(data))


def min_distance(result) -> float:
    pos = result.dataset.position.values  # (T, 2, 3) m, every 0.1 s
    return float(np.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1).min())


def make_filter(**kw) -> SafetyFilter:
    args = dict(mass_kg=np.full(kw.pop("n", 2), MASS_KG), capacity_N=CAP_N, diameters_m=None, margin_m=MARGIN_M,
                alpha=0.5, braking_fraction=0.5, activation_m=1.0, period_s=1.0)
    args.update(kw)
    if args["diameters_m"] is None:
        args["diameters_m"] = np.full(len(args["mass_kg"]), CONTACT_M)
    f = SafetyFilter(**args)
    f.key = "shapers.1"
    return f


def shape(f: SafetyFilter, nav: Nav, force: np.ndarray):
    command = Command(force, None, nav.attitude)
    signals = Signals(0.0, nav, Reference(), command)
    out, _ = f.shape(0.0, nav, command, f.initial_memory(), signals)
    return command, out, signals


def closing_pair(speed_m_s: float = 0.08, gap_m: float = 0.6, seed: int = 1) -> tuple[Nav, np.ndarray]:
    """Two SPHERES closing head-on at ``speed_m_s``, rotated bodies, commands pushing them together."""
    rng = np.random.default_rng(seed)
    p = np.array([[-gap_m / 2, 0.0, 0.0], [gap_m / 2, 0.05, 0.0]])
    v = np.array([[speed_m_s / 2, 0.0, 0.0], [-speed_m_s / 2, 0.0, 0.0]])
    axes = rng.normal(size=(2, 3))
    q = np.stack([quat_from_axis_angle(a / np.linalg.norm(a), ang) for a, ang in zip(axes, (0.6, -1.1))])
    force = np.array([[0.03, 0.01, 0.0], [-0.03, 0.0, 0.01]])
    return Nav(p, v, q), force


# ------------------------------------------------------------------ (1) head-on in a simulation
def test_head_on_without_filter_touches_with_filter_stays_outside_keep_out():
    without = run(head_on_data([]))
    assert min_distance(without) < CONTACT_M  # they fly through each other
    sf = run(head_on_data([{"type": "safety_filter", "margin_m": MARGIN_M}]))
    assert min_distance(sf) >= KEEP_OUT_M
    m = sf.summary["metrics"]
    assert m["safety_filter_infeasible_steps"] == 0
    assert m["safety_filter_qp_solves"] > 0
    assert sf.dataset.attrs["safety_filter_keep_out_m"] == pytest.approx(KEEP_OUT_M)
    assert np.abs(sf.dataset.safety_filter_correction.values).max() > 0.01  # N: it did act


def test_filter_after_rotated_los_collision_avoidance_keeps_keep_out():
    ca = tomllib.loads(scenario_text("spheres-reconfig"))["shapers"][0]
    r = run(head_on_data([ca, {"type": "safety_filter", "margin_m": 0.1}]))
    assert min_distance(r) >= CONTACT_M + 0.1


# ------------------------------------------------------------------ (2) nothing near: untouched
def test_no_pair_near_leaves_the_command_bit_for_bit():
    f = make_filter(n=3, activation_m=1.0)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    nav = Nav(np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 3.0, 0]]), np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0, 0]]), q)
    force = np.array([[0.5, -0.3, 0.1], [-0.5, 0.0, 0.2], [1e-17, 3.0, -2.0]])  # even outside the box
    command, out, signals = shape(f, nav, force)
    assert out is command
    assert np.array_equal(out.reference_force(), force)
    assert not np.any(signals.values[f.key].correction)


def test_satellite_outside_every_active_pair_keeps_its_command_exactly():
    f = make_filter(n=3)
    nav, force = closing_pair()
    nav = Nav(np.vstack([nav.position, [[5.0, 5.0, 5.0]]]), np.vstack([nav.velocity, [[0.0, 0.0, 0.1]]]),
              np.vstack([nav.attitude, [[0.0, 0.0, 0.0, 1.0]]]))
    third = np.array([0.012345678901234567, -0.03, 0.02])
    _, out, _ = shape(f, nav, np.vstack([force, third]))
    assert np.array_equal(out.reference_force()[2], third)
    assert not np.allclose(out.reference_force()[:2], force)  # the closing pair was changed


# ------------------------------------------------------------------ (3) the QP's solution
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_solution_meets_the_cbf_rows_and_the_body_box(seed):
    f = make_filter()
    nav, force = closing_pair(seed=seed)
    _, out, _ = shape(f, nav, force)
    F = out.reference_force()
    rows = cbf_rows(nav.position, nav.velocity, None, np.array([0]), np.array([1]), f.w, np.array([KEEP_OUT_M]),
                    0.5, 0.5, 1.0, f.quantum)
    lhs = np.sum(rows.n * (F[0] / MASS_KG - F[1] / MASS_KG), axis=-1)  # m/s²
    assert np.all(rows.b > -np.inf) and rows.b[0] > np.sum(rows.n * (force[0] - force[1]) / MASS_KG)  # it bound
    assert np.all(lhs >= rows.b - 1e-7)  # m/s²
    body = np.einsum("kab,ka->kb", quat_to_matrix(nav.attitude), F)  # M^T F: body axes
    assert np.all(np.abs(body) <= CAP_N * (1 + 1e-6))  # N
    # minimal change: the constraint is active (a larger push than needed would be a larger change)
    assert lhs[0] == pytest.approx(rows.b[0], abs=1e-6)


def test_hand_value_of_the_cbf_bound():
    """Two satellites 0.6 m apart closing at 0.08 m/s, no tangential motion: the bound is
    (2 a_b c − α h)/(2c + 2 a_b T) with h = 2 a_b (d − r − cT − (w_i + w_j)T²) − c²."""
    p = np.array([[0.0, 0, 0], [0.6, 0, 0]])
    v = np.array([[0.04, 0, 0], [-0.04, 0, 0]])
    w = np.full(2, CAP_N / MASS_KG)
    rows = cbf_rows(p, v, None, np.array([0]), np.array([1]), w, np.array([KEEP_OUT_M]), 0.5, 0.5, 1.0)
    a_b, c = 0.5 * 2 * CAP_N / MASS_KG, 0.08
    h = 2 * a_b * (0.6 - KEEP_OUT_M - c - 2 * CAP_N / MASS_KG) - c * c
    assert rows.h[0] == pytest.approx(h, rel=1e-12)
    assert rows.b[0] == pytest.approx((2 * a_b * c - 0.5 * h) / (2 * c + 2 * a_b), rel=1e-12)
    np.testing.assert_allclose(rows.n[0], [-1.0, 0.0, 0.0])


def test_each_parameter_changes_the_command():
    nav, force = closing_pair()
    base = shape(make_filter(), nav, force)[1].reference_force()
    for kw in ({"margin_m": 0.1}, {"alpha": 0.2}, {"braking_fraction": 0.8}, {"period_s": 0.5}):
        assert not np.allclose(shape(make_filter(**kw), nav, force)[1].reference_force(), base), kw
    assert np.array_equal(shape(make_filter(activation_m=0.5), nav, force)[1].reference_force(), force)


# ------------------------------------------------------------------ (4) refusals
def sf_data(**keys) -> dict:
    return head_on_data([{"type": "safety_filter", **keys}], duration_s=10.0)


def build_error(data: dict) -> str:
    with pytest.raises((ScenarioError, ValueError)) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        build(validate_scenario(data, "test"))
    return str(info.value)


@pytest.mark.parametrize("key, value", [("margin_m", -0.1), ("alpha", 0.0), ("braking_fraction", 1.5),
                                        ("braking_fraction", 0.0), ("activation_distance_m", -1.0),
                                        ("max_relative_speed_m_s", 0.0), ("contact_distance_m", 0.0),
                                        ("alpha", "fast"), ("gain", 1.0)])
def test_bad_values_refused_by_name(key, value):
    assert key in build_error(sf_data(**{key: value}))


def test_activation_inside_keep_out_refused():
    message = build_error(sf_data(activation_distance_m=0.25))
    assert "activation_distance_m" in message and "keep-out" in message


def test_activation_and_speed_together_refused():
    assert "max_relative_speed_m_s" in build_error(sf_data(activation_distance_m=1.0, max_relative_speed_m_s=0.1))


def test_no_force_capacity_refused():
    data = sf_data()
    data["actuators"] = {"type": "ideal"}
    assert "force capacity" in build_error(data)


def test_no_diameter_needs_contact_distance():
    data = sf_data()
    data["satellite_defaults"] = {"mass_kg": MASS_KG, "inertia_kg_m2": [[0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]]}
    assert "contact_distance_m" in build_error(data)
    data["shapers"][0]["contact_distance_m"] = 0.3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        b = build(validate_scenario(data, "test"))
    assert b.attrs["safety_filter_keep_out_m"] == pytest.approx(0.3 + MARGIN_M)


def test_speed_sets_the_activation_distance():
    def activation(**keys):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
            return build(validate_scenario(sf_data(**keys), "test")).attrs["safety_filter_activation_m"]
    assert activation(max_relative_speed_m_s=0.3) > activation(max_relative_speed_m_s=0.1)
    assert activation(activation_distance_m=2.5) == 2.5


# ------------------------------------------------------------------ (5) batched == unbatched
def test_batched_equals_unbatched():
    f = make_filter(n=4, activation_m=1.2)
    rng = np.random.default_rng(7)
    batch = []
    for b in range(3):
        p = rng.uniform(-0.5, 0.5, size=(4, 3))
        v = rng.normal(scale=0.05, size=(4, 3))
        q = np.stack([quat_from_axis_angle(a / np.linalg.norm(a), 0.5) for a in rng.normal(size=(4, 3))])
        batch.append((Nav(p, v, q), rng.normal(scale=0.03, size=(4, 3))))
    nav = Nav(*(np.stack([n[k] for n, _ in batch]) for k in range(3)))
    force = np.stack([fo for _, fo in batch])
    _, out, signals = shape(f, nav, force)
    for b, (nav_b, force_b) in enumerate(batch):
        _, one, _ = shape(make_filter(n=4, activation_m=1.2), nav_b, force_b)
        np.testing.assert_allclose(out.reference_force()[b], one.reference_force(), atol=1e-12)  # N
    assert signals.values[f.key].active.shape == (3,)


def test_contact_distance_below_the_vehicles_diameter_is_refused():
    """SPHERES are 0.22 m across: a smaller contact distance would let them touch unseen."""
    assert "below the vehicles' own diameter" in build_error(sf_data(contact_distance_m=0.01))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        b = build(validate_scenario(sf_data(contact_distance_m=0.3), "test"))
    assert b.attrs["safety_filter_keep_out_m"] == pytest.approx(0.3 + MARGIN_M)
