"""The compiled plant (satform.sim.plant_kernel): the plant between flight-software events in
numba, the flight software in Python. Its runs equal the numpy path's to round-off, over the
frames, forces, attitude parameters, actuators and batches it implements; everything else is
refused with a reason and runs on numpy."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import satform
from satform.dynamics.forces import ForceModel
from satform.scenario.build import build
from satform.scenario.loader import validate_scenario
from satform.sim.engine import run_model

SPHERES = {
    "name": "plant-kernel", "duration_s": 6.0, "record_interval_s": 0.1, "reference_frame": "lvlh", "seed": 4,
    "integrator": {"method": "rk4", "step_s": 0.01}, "flight_software": {"period_s": 1.0},
    "orbit": {"altitude_m": 400e3, "inclination_deg": 51.6},
    "environment": {"forces": [{"type": "two_body"}]},
    "sensors": [{"type": "ideal", "channels": ["position", "velocity"]},
                {"type": "attitude_rate", "attitude_sigma_mrp": 1e-3, "rate_sigma_deg_s": 0.01}],
    "actuators": {"type": "thrusters", "layout": "spheres", "min_pulse_s": 0.007},  # pulse ends inside steps
    "guidance": {"type": "virtual_structure", "initial": {"position_m": [0.0, 0.0, 0.0]},
                 "goal": {"position_m": [0.4, -0.3, 0.2]}},  # the virtual structure moves
    "controller": {"type": "vs_tracking", "K_r": 0.03, "K_v": 0.35, "k_q": 0.0072, "K_omega": 0.0135},
    "shapers": [{"type": "collision_avoidance", "gain": 0.2, "d_margin_m": 0.3, "variant": "rotated"}],
    "satellite_defaults": {"vehicle": "spheres"},
    "satellites": [{"initial_offset_m": [-0.8, 0.0, 0.0], "offset_m": [0.0, 0.0, 0.6],
                    "angular_velocity_rad_s": [0.01, -0.02, 0.015], "attitude_mrp": [0.1, -0.2, 0.05]},
                   {"initial_offset_m": [0.0, 0.1, 0.0], "offset_m": [0.0, 0.6, 0.0]},
                   {"initial_offset_m": [0.8, 0.0, 0.1], "offset_m": [0.6, 0.0, 0.0]}],
}


def _both(data: dict, batch_seeds=None):
    """(compiled, numpy) trajectories of one scenario."""
    scenario = validate_scenario(data, "plant kernel test")
    out = []
    for compiled in (True, False):
        b = build(scenario, batch_seeds=batch_seeds)
        out.append(run_model(b.model, scenario.duration_s, integrator=b.integrator,
                             record_interval_s=scenario.record_interval_s, compiled=compiled))
    return out


def _assert_equal_to_round_off(fast, slow):
    assert fast.stats["kernel"] == "numba-plant", fast.stats["compiled_path"]
    assert slow.stats["kernel"] == "numpy"
    assert fast.stats["n_derivative_evaluations"] == slow.stats["n_derivative_evaluations"]
    np.testing.assert_array_equal(fast.times, slow.times)
    assert set(fast.records) == set(slow.records)
    for name, a in slow.records.items():
        scale = max(float(np.abs(a).max()), 1e-300)
        np.testing.assert_allclose(fast.records[name], a, rtol=1e-11, atol=1e-12 * scale, err_msg=name)


def _variant(name: str) -> dict:
    d = copy.deepcopy(SPHERES)
    if name == "mrp":
        d["attitude_parameters"] = "mrp"
    elif name == "cw":
        d["environment"]["forces"] = [{"type": "cw"}]
    elif name == "deep_space":  # inertial axes at a point in deep space, no gravity
        d["reference_frame"] = "inertial"
        d.pop("orbit")
        d.pop("environment")
    elif name == "ideal_actuator":
        d["actuators"] = {"type": "ideal"}
    elif name == "misaligned_thrusters":
        d["actuators"]["misalignment_deg"] = 1.5
    elif name == "outage_inside_a_cycle":  # a breakpoint that is not a sample time
        d["faults"] = [{"type": "actuator_outage", "satellite": 2, "start_s": 2.105, "end_s": 4.333,
                        "force_scale": 0.25}]
    return d


@pytest.mark.parametrize("name", ["lvlh_two_body", "mrp", "cw", "deep_space", "ideal_actuator",
                                  "misaligned_thrusters", "outage_inside_a_cycle"])
def test_plant_kernel_equals_the_numpy_path(name):
    fast, slow = _both(_variant(name))
    _assert_equal_to_round_off(fast, slow)
    assert np.abs(slow.records["velocity"]).max() > 1e-3  # the satellites do move


def test_plant_kernel_runs_batches_in_the_earth_centred_frame():
    """A batch of runs (noise drawn per run) of an attitude regulator on free orbits: absolute
    point-mass gravity, the frame's origin at the Earth's centre."""
    d = {"name": "eci", "duration_s": 300.0, "record_interval_s": 10.0, "reference_frame": "earth_centred_inertial",
         "integrator": {"method": "rk4", "step_s": 0.5}, "flight_software": {"period_s": 1.0},
         "environment": {"forces": [{"type": "two_body"}]},
         "sensors": [{"type": "attitude_rate", "attitude_sigma_mrp": 1e-3, "rate_sigma_deg_s": 0.01}],
         "guidance": {"type": "attitude_targets"}, "controller": {"type": "mrp_feedback", "K": 0.05, "P": 0.5},
         "satellites": [{"mass_kg": 10.0, "inertia_kg_m2": [[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]],
                         "position_m": [7.0e6, 1e3 * i, 0.0], "velocity_m_s": [0.0, 7546.0, 10.0 * i],
                         "attitude_mrp": [0.2, -0.1 * i, 0.05], "desired_mrp": [0.0, 0.1, -0.1 * i],
                         "angular_velocity_rad_s": [0.01, 0.02, -0.01]} for i in range(2)]}
    fast, slow = _both(d, batch_seeds=[1, 2, 3])
    _assert_equal_to_round_off(fast, slow)
    att = slow.records["attitude"]  # (T, B, N, 4): the noise differs between the runs
    assert att.ndim == 4 and not np.allclose(att[:, 0], att[:, 1])
    p = slow.records["position"][:, 0, 0]
    assert np.linalg.norm(p[-1] - p[0]) > 2e6  # 2,260 km along the orbit in 300 s
    assert np.abs(np.linalg.norm(p, axis=-1) - 7.0e6).max() < 1e4  # on the orbit: a straight line is 360 km out


def test_spheres_reconfig_cycle_by_cycle():
    """The built-in main job's first minute: every record and every thruster on-time, cycle by
    cycle, as on the numpy path."""
    scenario = satform.load_scenario("spheres-reconfig", overrides=["duration_s=60"])
    out = []
    for compiled in (True, False):
        b = build(scenario)
        out.append(run_model(b.model, scenario.duration_s, integrator=b.integrator,
                             record_interval_s=scenario.record_interval_s, compiled=compiled))
    fast, slow = out
    np.testing.assert_array_equal(fast.records["thruster_on_time"], slow.records["thruster_on_time"])
    _assert_equal_to_round_off(fast, slow)


@pytest.mark.parametrize("change, why", [
    ({"flight_software": {}, "actuators": {"type": "ideal"}, "sensors": [{"type": "ideal"}]},
     "the flight software is continuous"),
    ({"environment": {"forces": [{"type": "two_body"}, {"type": "j2"}]}}, "environment.forces.2 type 'j2'"),
    ({"environment": {"forces": [{"type": "two_body"}], "torques": [{"type": "gravity_gradient"}]}},
     "environment torques"),
    ({"orbit": {"semi_major_axis_m": 7.2e6, "eccentricity": 0.05, "inclination_deg": 51.6}},
     "reference frame 'lvlh' has no plant form: its reference orbit is elliptic"),
])
def test_what_the_plant_kernel_does_not_implement_runs_on_numpy(change, why):
    d = copy.deepcopy(SPHERES)
    d.update(change)
    d["duration_s"] = 2.0
    scenario = validate_scenario(d, "plant kernel refusal")
    b = build(scenario)
    traj = run_model(b.model, scenario.duration_s, integrator=b.integrator, record_interval_s=0.1)
    assert traj.stats["kernel"] == "numpy"
    assert why in traj.stats["compiled_path"], traj.stats["compiled_path"]


def test_a_users_force_runs_on_numpy():
    """Deny by default: a force in the user's own file has no plant form."""
    d = copy.deepcopy(SPHERES)
    d["duration_s"] = 2.0
    d["environment"]["forces"].append({"type": "python", "class": f"{Path(__file__).resolve()}:Push"})
    scenario = validate_scenario(d, "user force")
    b = build(scenario)
    traj = run_model(b.model, scenario.duration_s, integrator=b.integrator, record_interval_s=0.1)
    assert traj.stats["kernel"] == "numpy"
    assert "environment.forces.2" in traj.stats["compiled_path"] and "has no plant form" in traj.stats["compiled_path"]


class Push(ForceModel):
    """A user's force: 1e-4 m/s² along every axis."""

    def acceleration(self, t, s):
        return np.full(s.position.shape, 1e-4)


def test_the_compiled_feed_forward_is_the_design_models_numpy_one_to_the_bit():
    """PlantConstants.natural_acceleration (a large swarm's design-model feed-forward) against
    Plant.natural_acceleration, batched, on an orbit's LVLH frame; a frame without a plant form
    (non-rotating axes moving with the orbit) keeps numpy."""
    from satform import load_scenario
    from satform.dynamics.plant import PlantState
    from satform.scenario.build import build
    from satform.sim.plant_kernel import PlantConstants

    design = build(load_scenario("swarm-reconfig", ["n_satellites=80"])).model.fsw.controller.design
    assert PlantConstants.refuses(design.model) is None and design._plant_constants is not None
    rng = np.random.default_rng(2)
    shape = (3, 80, 3)
    nav = PlantState(rng.normal(0.0, 30.0, shape), rng.normal(0.0, 0.1, shape),
                     np.broadcast_to([0.0, 0.0, 0.0, 1.0], (3, 80, 4)), np.zeros(shape))
    from satform.control import swarm_laws
    expected = design.model.natural_acceleration(0.0, nav)
    with swarm_laws.enabled(True):
        got = design.natural_acceleration(0.0, nav)  # 80 > 64: the compiled law
        assert "design model's feed-forward" in swarm_laws.used()
    assert got.shape == expected.shape and np.array_equal(got, expected)
    inertial = build(load_scenario("swarm-reconfig", ["n_satellites=80", "reference_frame=inertial"]))
    assert inertial.model.fsw.controller.design._plant_constants is None

