"""Model-predictive formation control (``[controller] type = "mpc"``, satform.fsw.controllers.mpc):
the unconstrained first move is the discrete LQR's, the box and keep-out rows hold on the plans,
a head-on swap of two SPHERES keeps clear of contact, formation keeping converges on a circular
orbit, bad keys are refused by name, and the joint and distributed QPs both fly."""

from __future__ import annotations

import tomllib
import warnings

import numpy as np
import pytest

import satform
from satform.dynamics.plant import PlantState
from satform.fsw.controllers.mpc import discrete_cw, discrete_lqr_gain
from satform.fsw.signals import Reference
from satform.control.virtual_structure import DesiredAccelerations, DesiredStates
from satform.scenario.build import build
from satform.scenario.loader import validate_scenario

CONTACT_M = 0.22  # two SPHERES (0.22 m diameter) touch at this centre distance
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


LVLH = ('reference_frame = "lvlh"\n[orbit]\naltitude_m = 400e3\ninclination_deg = 51.6\n'
        '[[environment.forces]]\ntype = "two_body"')


def _scenario(controller: str, satellites: str, *, duration_s: float = 20.0, actuators: str = "",
              vehicle: str = 'mass_kg = 4.0\ninertia_kg_m2 = [[0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]]',
              frame: str = LVLH,
              guidance: str = '[guidance]\ntype = "stations"') -> dict:
    text = f"""
name = "mpc-test"
duration_s = {duration_s}
record_interval_s = 1.0
{frame}
[integrator]
step_s = 0.05
[flight_software]
period_s = 1.0
{guidance}
[controller]
{controller}
{actuators}
[satellite_defaults]
{vehicle}
{satellites}
"""
    return tomllib.loads(text)


def _run(data: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        return satform.simulate(validate_scenario(data, "test"))


def _controller(data: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        return build(validate_scenario(data, "test")).model.fsw.controller


def _nav(position, velocity) -> PlantState:
    p, v = np.atleast_2d(np.asarray(position, dtype=float)), np.atleast_2d(np.asarray(velocity, dtype=float))
    n = len(p)
    return PlantState(p, v, np.tile(IDENTITY, (n, 1)), np.zeros((n, 3)))


def _reference(position) -> Reference:
    p = np.atleast_2d(np.asarray(position, dtype=float))
    n = len(p)
    z = np.zeros((n, 3))
    return Reference(DesiredStates(p, z, np.tile(IDENTITY, (n, 1)), z), DesiredAccelerations(z, z))


ONE = '[[satellites]]\nposition_m = [0.0, 0.0, 0.0]'


# ============================================================================ (1) LQR limit
@pytest.mark.parametrize("horizon", [1, 40])
def test_unconstrained_first_move_is_the_discrete_lqr(horizon):
    """No limit and no pair: the first move is −K x of the discrete LQR with the same weights
    (closed form, scipy's DARE), for a short and a long horizon (the terminal weight is P)."""
    c = _controller(_scenario(f'type = "mpc"\nhorizon = {horizon}\ntolerance = 1e-8\nr_acceleration = 1e3', ONE))
    K = discrete_lqr_gain(c.Ad, c.Bd, c.Q, c.R)
    x0 = np.array([0.3, -0.2, 0.1, 0.01, 0.0, -0.005])
    memory = c.initial_memory()
    command, memory = c.command(0.0, _nav(x0[:3], x0[3:]), _reference([0.0, 0.0, 0.0]), memory, None, None)
    a = memory.last["accel"][0]
    expected = -K @ x0
    np.testing.assert_allclose(a, expected, rtol=1e-4, atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(command.force_ref[0], 4.0 * a)  # f = m a, design mass 4 kg
    assert memory.infeasible == 0 and memory.last["slack_m"] == 0.0


def test_discretisation_is_exact_for_the_free_motion():
    """A_d is the CW state-transition matrix: a 100 s free step from a stationary radial offset
    matches ten 10 s steps, and B_d the ZOH integral (its velocity part is ∫e^{Aτ}dτ B ≈ Δt I)."""
    Ad10, Bd10 = discrete_cw(1.13e-3, 10.0)
    Ad100, _ = discrete_cw(1.13e-3, 100.0)
    np.testing.assert_allclose(np.linalg.matrix_power(Ad10, 10), Ad100, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd10[3:], 10.0 * np.eye(3), atol=0.12)  # Coriolis: 2n·Δt²/2 = 0.11 s
    np.testing.assert_allclose(Bd10[:3], 50.0 * np.eye(3), atol=0.4)


# ============================================================================ (2) box limits
def test_planned_accelerations_respect_the_box():
    """A 5 m step with a_max = 2 mm/s²: the whole plan meets the per-axis box (to the solver's
    tolerance), the first move exactly (clipped), and it is at the limit on the long axis."""
    a_max = 2e-3
    c = _controller(_scenario(f'type = "mpc"\nmax_acceleration_m_s2 = {a_max}', ONE))
    memory = c.initial_memory()
    _, memory = c.command(0.0, _nav([5.0, -3.0, 1.0], [0.0, 0.0, 0.0]), _reference([0.0, 0.0, 0.0]), memory,
                          None, None)
    plan = memory.last["accel_plan"]
    assert np.abs(plan).max() <= a_max * (1 + 1e-3)
    assert np.abs(memory.last["accel"]).max() <= a_max
    assert memory.last["accel"][0, 0] == pytest.approx(-a_max, rel=1e-3)  # saturated toward the target


def test_thruster_capacity_sets_the_box():
    """SPHERES thrusters: 0.04 N per axis averaged over the 1 s cycle (0.1 N × 0.2 s window × 2
    thrusters), × capacity_fraction, / 4.21 kg."""
    data = _scenario('type = "mpc"\ncapacity_fraction = 0.5', ONE, actuators='[actuators]\ntype = "thrusters"',
                     vehicle='vehicle = "spheres"')
    c = _controller(data)
    np.testing.assert_allclose(c.acceleration_limit(), 0.5 * 0.04 / 4.21)


# ============================================================================ (3) keep-out
TWO_HEAD_ON = """
[[satellites]]
position_m = [-1.0, 0.0, 0.0]
station_m = [1.0, 0.0, 0.0]
[[satellites]]
position_m = [1.0, 0.0, 0.0]
station_m = [-1.0, 0.0, 0.0]
"""


@pytest.mark.parametrize("mode", ["joint", "distributed"])
def test_keep_out_rows_hold_on_the_predicted_steps(mode):
    """Two satellites swapping places head-on, flown on the MPC's own model: at every sample the
    plans keep the pair ≥ r_keep apart at every predicted step (the half-space rows are inside
    the ball's exterior), with no slack used, and the swap gets round (tilted normals)."""
    c = _controller(_scenario(f'type = "mpc"\nmode = "{mode}"\nmax_acceleration_m_s2 = 0.01\nhorizon = 15',
                              TWO_HEAD_ON, vehicle='vehicle = "spheres"'))
    r_keep = CONTACT_M + 0.08
    x = np.array([[-1.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]])
    memory, closest = c.initial_memory(), np.inf
    for k in range(60):
        _, memory = c.command(float(k), _nav(x[:, :3], x[:, 3:]), _reference([[1.0, 0, 0], [-1.0, 0, 0]]),
                              memory, None, None)
        plans = memory.last["plans"]
        d = np.linalg.norm(plans[0, 1:, :3] - plans[1, 1:, :3], axis=-1)
        assert d.min() >= r_keep - 2e-3, (k, d.min())
        x = x @ c.Ad.T + memory.last["accel"] @ c.Bd.T
        closest = min(closest, np.linalg.norm(x[0, :3] - x[1, :3]))
    assert closest >= r_keep - 2e-3
    # distributed: at the encounter's first sample each satellite plans against the other's old
    # plan, and a row may need slack there (the combined plans still keep r_keep, checked above)
    assert memory.infeasible == 0 and memory.violated <= (0 if mode == "joint" else 1)
    assert x[0, 0] > 0.0 > x[1, 0]  # they have passed each other


@pytest.mark.slow  # ≈ 1.7 s: two 25 s runs with thruster pulses
def test_head_on_swap_of_two_spheres_stays_clear_of_contact():
    """The same swap simulated with SPHERES thrusters (pulses, attitude loop, exact orbit): the
    closest approach stays above contact (0.22 m), and without keep-out it does not."""
    common = dict(duration_s=25.0, actuators='[actuators]\ntype = "thrusters"', vehicle='vehicle = "spheres"')
    att = 'k_q = 0.0072\nK_omega = 0.0135\nhorizon = 12'
    safe = _run(_scenario(f'type = "mpc"\n{att}', TWO_HEAD_ON, **common)).summary["metrics"]
    blind = _run(_scenario(f'type = "mpc"\n{att}\nkeep_out = false', TWO_HEAD_ON, **common)).summary["metrics"]
    assert safe["min_pairwise_distance_m"] > CONTACT_M + 0.03
    assert blind["min_pairwise_distance_m"] < CONTACT_M
    assert safe["mpc_infeasible_samples"] == 0


# ============================================================================ (4) formation keeping
def test_formation_keeping_converges_on_a_circular_orbit():
    """A deputy 1.5 m off a station 10 m along track and 3 m radial (not a natural relative orbit:
    it needs the CW feed-forward) converges there on the exact nonlinear plant."""
    sats = """
[[satellites]]
position_m = [0.0, 0.0, 0.0]
[[satellites]]
position_m = [9.0, 0.5, 4.0]
station_m = [10.0, 0.0, 3.0]
"""
    res = _run(_scenario('type = "mpc"\nq_position = 1.0\nr_acceleration = 100.0', sats, duration_s=120.0))
    ds = res.dataset
    err = np.linalg.norm(ds.position.values[:, 1] - [10.0, 0.0, 3.0], axis=-1)
    assert err[0] > 1.0
    assert err[-1] < 5e-3  # m
    assert np.linalg.norm(ds.position.values[-1, 0]) < 1e-3  # the chief stays on its station
    m = res.summary["metrics"]
    assert m["mpc_samples"] == 121 and m["mpc_infeasible_samples"] == 0


# ============================================================================ (5) refusals
@pytest.mark.parametrize("controller, frame, key", [
    ('type = "mpc"\nhorizon = 0', None, "controller.horizon"),
    ('type = "mpc"\ncapacity_fraction = 1.5', None, "controller.capacity_fraction"),
    ('type = "mpc"\nmode = "central"', None, "controller.mode"),
    ('type = "mpc"\nmax_neighbours = 3', None, "max_neighbours"),
    ('type = "mpc"\nkeep_out_margin_m = -0.1', None, "controller.keep_out_margin_m"),
    ('type = "mpc"\ndesired = "ramp"', None, "controller.desired"),
    ('type = "mpc"', 'reference_frame = "inertial"', "lvlh"),
    ('type = "mpc"', 'reference_frame = "lvlh"\n[orbit]\nsemi_major_axis_m = 7.2e6\neccentricity = 0.05\n'
                     'inclination_deg = 51.6\n[[environment.forces]]\ntype = "two_body"', "circular orbit"),
])
def test_bad_settings_are_refused_by_name(controller, frame, key):
    kw = {} if frame is None else {"frame": frame}
    with pytest.raises(Exception, match=key):
        _controller(_scenario(controller, ONE, **kw))


@pytest.mark.parametrize("key, value", [("activation_radius_m", 2.0), ("keep_out_margin_m", 0.1),
                                        ("keep_out_tilt_deg", 5.0), ("slack_weight", 1.0)])
def test_keep_out_keys_without_keep_out_are_refused(key, value):
    with pytest.raises(Exception, match=key):
        validate_scenario(_scenario(f'type = "mpc"\nkeep_out = false\n{key} = {value}', ONE), "test")


# ============================================================================ (6) joint and distributed
def test_joint_and_distributed_agree_without_pairs_and_both_record():
    """Far apart (no pair within reach) the two modes solve the same problems: the same moves;
    and the recorded solve statistics are there for both."""
    sats = "".join(f"\n[[satellites]]\nposition_m = [{5.0 * i}, 0.0, 0.0]\nstation_m = [{5.0 * i + 0.5}, 0.2, 0.0]"
                   for i in range(3))
    moves = {}
    for mode in ("joint", "distributed"):
        c = _controller(_scenario(f'type = "mpc"\nmode = "{mode}"\ntolerance = 1e-8', sats))
        memory = c.initial_memory()
        pos = np.array([[5.0 * i, 0.0, 0.0] for i in range(3)])
        _, memory = c.command(0.0, _nav(pos, np.zeros((3, 3))), _reference(pos + [0.5, 0.2, 0.0]), memory, None,
                              None)
        moves[mode] = memory.last["accel"]
        assert len(memory.qps) == (1 if mode == "joint" else 3)
    np.testing.assert_allclose(moves["joint"], moves["distributed"], rtol=1e-4, atol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["joint", "distributed"])
def test_spheres_reconfiguration_with_mpc(mode):
    """Seed A stage 4 (six SPHERES, Table 6) flown by the MPC instead of eq. 13 + avoidance: no
    contact, every SPHERE within 2 cm of its place at the end, thrust within the SPHERES limits."""
    from satform.scenario.loader import scenario_text
    data = tomllib.loads(scenario_text("spheres-reconfig"))
    data["controller"] = {"type": "mpc", "mode": mode, "k_q": 0.0072, "K_omega": 0.0135}
    data["shapers"] = []
    data["duration_s"] = 300.0
    m = _run(data).summary["metrics"]
    assert m["min_pairwise_distance_m"] > CONTACT_M + 0.03
    assert m["final_position_error_m"] < 0.02
    assert m["max_force_per_axis_N"] <= 0.2 + 1e-12
    assert m["mpc_infeasible_samples"] <= 3


def test_a_batch_of_runs_gets_each_run_its_own_plan():
    """Two runs in one batched model (leading axis 2), each with its own state and an encounter:
    the batched command equals each run's command from an unbatched controller."""
    sats = ("\n[[satellites]]\nposition_m = [0.0, 0.0, 0.0]\nstation_m = [1.0, 0.0, 0.0]"
            "\n[[satellites]]\nposition_m = [1.0, 0.0, 0.0]\nstation_m = [0.0, 0.0, 0.0]")
    data = _scenario('type = "mpc"\ntolerance = 1e-8', sats)
    pos = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [[0.1, 0.05, 0.0], [0.8, 0.0, 0.02]]])
    vel = np.array([[[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]], [[0.0, 0.01, 0.0], [-0.03, 0.0, 0.0]]])
    goal = pos[:, ::-1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", satform.scenario.ScenarioWarning)
        batched = build(validate_scenario(data, "test"), batch_seeds=[1, 2]).model.fsw.controller
    nav = PlantState(pos, vel, np.tile(IDENTITY, (2, 2, 1)), np.zeros((2, 2, 3)))
    z = np.zeros((2, 2, 3))
    ref = Reference(DesiredStates(goal, z, np.tile(IDENTITY, (2, 2, 1)), z), DesiredAccelerations(z, z))
    command, _ = batched.command(0.0, nav, ref, batched.initial_memory(), None, None)
    for b in range(2):
        alone = _controller(data)
        single, _ = alone.command(0.0, _nav(pos[b], vel[b]), _reference(goal[b]), alone.initial_memory(), None, None)
        np.testing.assert_allclose(command.force_ref[b], single.force_ref, rtol=1e-6, atol=1e-9)
    assert not np.allclose(command.force_ref[0], command.force_ref[1])
