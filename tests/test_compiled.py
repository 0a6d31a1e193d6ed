"""The compiled path: every compiled form checked against its array twin (parametrised over the
registry), and deny by default."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from satform.components.registry import compiled_forms, registered
from satform.scenario.build import build
from satform.scenario.loader import validate_scenario
from satform.scenario.schema import COMPONENT_TABLES
from satform.sim.compiled import KERNELS, choose
from satform.sim.engine import run_model
from satform.simulate import result_from_trajectory

_J = [[[20.0, 0.5, 0.0], [0.5, 25.0, 0.3], [0.0, 0.3, 30.0]],
      [[30.0, 0.0, -1.0], [0.0, 22.0, 0.0], [-1.0, 0.0, 18.0]],
      [[15.0, 0.2, 0.1], [0.2, 16.0, 0.0], [0.1, 0.0, 25.0]]]
_SATS = [{"mass_kg": 50.0, "inertia_kg_m2": J, "position_m": [10.0 * i, 0.0, 0.0],
          "attitude_mrp": [0.3 - 0.2 * i, 0.1 * i, -0.2], "angular_velocity_rad_s": [0.02, -0.01 * i, 0.03],
          "desired_mrp": [0.1 * i, -0.2, 0.05]} for i, J in enumerate(_J)]

_VS_GUIDANCE = {"type": "virtual_structure",
                "initial": {"position_m": [1.0, -2.0, 0.5], "velocity_m_s": [0.01, 0.0, -0.02],
                            "angular_velocity_rad_s": [0.0, 0.004, 0.002], "expansion": [1.0, 1.2, 0.9]},
                "goal": {"position_m": [20.0, 10.0, -5.0], "attitude_quat": [0.0, 0.0, 0.3826834323650898,
                                                                            0.9238795325112867],
                         "expansion": [1.3, 1.0, 1.1]},
                "gains": {"K_Fv": 0.05, "K_Fomega": 0.01, "K_Fxi": 0.005, "k_q": 0.05, "K_omega": 0.05}}

#: A small scenario each kernel runs: every component of it has that kernel's compiled form.
BASES = {
    "rigid_bodies": {
        "name": "rigid", "duration_s": 4.0, "record_interval_s": 0.5, "attitude_parameters": "mrp",
        "integrator": {"method": "rk4", "step_s": 0.05}, "flight_software": {"period_s": 0.1},
        "guidance": {"type": "attitude_targets"}, "controller": {"type": "mrp_feedback", "K": 3.0, "P": 20.0},
        "shapers": [{"type": "saturation", "torque_Nm": 0.05}], "satellites": _SATS},
    "attitude_sync": {
        "name": "sync", "duration_s": 4.0, "record_interval_s": 0.5, "seed": 3,
        "integrator": {"method": "rk4", "step_s": 0.05}, "flight_software": {"period_s": 0.1},
        "orbit": {"altitude_m": 500e3, "inclination_deg": 40.0},
        "environment": {"torques": [{"type": "gravity_gradient"},
                                    {"type": "disturbance", "random_bound_Nm": 1e-3, "constant_Nm": [1e-4, 0.0, 0.0]}]},
        "sensors": [{"type": "attitude_rate", "attitude_sigma_mrp": 0.005, "rate_sigma_deg_s": 0.1}],
        "network": {"type": "graph", "topology": "line"}, "guidance": {"type": "attitude_targets"},
        "controller": {"type": "adaptive_sync", "k_q": 50.0, "epsilon_fraction": 0.9},
        "shapers": [{"type": "saturation", "torque_Nm": 2.0, "mode": "scale"}],
        "satellites": [{k: v for k, v in s.items()} for s in _SATS]},
    "plant": {  # three SPHERES moving with a moving virtual structure, thrusters cut RK4 steps
        "name": "plant", "duration_s": 4.0, "record_interval_s": 0.1, "reference_frame": "lvlh",
        "integrator": {"method": "rk4", "step_s": 0.01}, "flight_software": {"period_s": 1.0},
        "orbit": {"altitude_m": 400e3, "inclination_deg": 51.6},
        "environment": {"forces": [{"type": "two_body"}]},
        "sensors": [{"type": "ideal", "channels": ["position", "velocity"]},
                    {"type": "attitude_rate", "attitude_sigma_mrp": 1e-3, "rate_sigma_deg_s": 0.01}],
        "actuators": {"type": "thrusters", "layout": "spheres"},
        "guidance": {"type": "virtual_structure", "initial": {"position_m": [0.0, 0.0, 0.0]},
                     "goal": {"position_m": [0.5, -0.3, 0.2]}},
        "controller": {"type": "vs_tracking", "K_r": 0.03, "K_v": 0.35, "k_q": 0.0072, "K_omega": 0.0135},
        "shapers": [{"type": "collision_avoidance", "gain": 0.2, "d_margin_m": 0.3, "variant": "rotated"}],
        "satellite_defaults": {"vehicle": "spheres"},
        "satellites": [{"initial_offset_m": [-0.8, 0.0, 0.0], "offset_m": [0.0, 0.0, 0.6],
                        "angular_velocity_rad_s": [0.01, -0.02, 0.015]},
                       {"initial_offset_m": [0.0, 0.1, 0.0], "offset_m": [0.0, 0.6, 0.0]},
                       {"initial_offset_m": [0.8, 0.0, 0.1], "offset_m": [0.6, 0.0, 0.0]}]},
    "vs_continuous": {  # seed A's continuous pipeline on a circular orbit, the VS turning and stretching
        "name": "vs", "duration_s": 40.0, "record_interval_s": 2.0, "reference_frame": "lvlh",
        "integrator": {"method": "lsoda", "rtol": 1e-8, "atol": 1e-8},
        "orbit": {"altitude_m": 700e3, "inclination_deg": 30.0},
        "environment": {"forces": [{"type": "two_body"}]},
        "guidance": _VS_GUIDANCE,
        "controller": {"type": "vs_tracking", "K_r": 0.5, "K_v": 1.1, "K_omega": 4.0, "k_q": 2.0},
        "satellite_defaults": {"mass_kg": 40.0},
        "satellites": [{"inertia_kg_m2": J, "position_m": [10.0 * i - 8.0, 3.0 - 2.0 * i, 1.0 + i],
                        "velocity_m_s": [0.01 * i, -0.02, 0.0], "angular_velocity_rad_s": [0.002, -0.001 * i, 0.003],
                        "attitude_quat": list(np.array([0.1 * i, -0.05, 0.02, 1.0]) / np.linalg.norm([0.1 * i, -0.05, 0.02, 1.0])), "offset_m": [12.0 - 9.0 * i, 4.0 * i, 2.0 - i],
                        "offset_attitude_quat": [0.0, np.sin(0.05 * i), 0.0, np.cos(0.05 * i)]} for i, J in enumerate(_J)]},
}
#: What the engine's statistics name each kernel.
KERNEL_STAT = {"rigid_bodies": "numba", "attitude_sync": "numba", "plant": "numba-plant",
               "vs_continuous": "numba-pipeline"}

#: (rtol, atol as a fraction of each record's largest value) of the comparison with numpy. A
#: fixed-step kernel agrees to round-off. The stiff solver's derivative and Jacobian agree to
#: round-off (tests/test_vs_kernel.py), but a last-bit change of one error estimate can change a
#: step of the variable-step solver: its runs agree to its own tolerance (rtol = atol = 1e-8 here).
TOLERANCE = {"vs_continuous": (1e-6, 1e-6)}

#: The example table of every component with a compiled form (a new compiled component needs one).
EXAMPLES = {
    ("torque", "gravity_gradient"): {"type": "gravity_gradient"},
    ("torque", "disturbance"): {"type": "disturbance", "random_bound_Nm": 5e-3, "max_frequency_hz": 0.2},
    ("sensor", "ideal"): {"type": "ideal"},
    ("sensor", "attitude_rate"): {"type": "attitude_rate", "attitude_sigma_mrp": 0.01, "rate_sigma_deg_s": 0.3},
    ("estimator", "direct"): {"type": "direct"},
    ("network", "graph"): {"type": "graph", "topology": "complete"},
    ("guidance", "attitude_targets"): {"type": "attitude_targets"},
    ("controller", "none"): {"type": "none"},
    ("controller", "mrp_feedback"): {"type": "mrp_feedback", "K": 1.0, "P": 10.0},
    ("controller", "adaptive_sync"): {"type": "adaptive_sync", "k_q": 60.0, "k_omega0": 40.0},
    ("controller", "pd_consensus"): {"type": "pd_consensus", "k_q": 30.0, "k_omega": 20.0},
    ("shaper", "saturation"): {"type": "saturation", "torque_Nm": 0.02},
    ("actuator", "ideal"): {"type": "ideal"},
    ("actuator", "thrusters"): {"type": "thrusters", "layout": "spheres", "min_pulse_s": 0.007},  # cuts steps
    ("force", "two_body"): {"type": "two_body"},
    ("force", "cw"): {"type": "cw"},
    ("guidance", "virtual_structure"): {**_VS_GUIDANCE, "centripetal_feedforward": False,
                                        "gains": {"K_Fv": 0.1, "k_q": 0.08, "mass": 2.0, "inertia": [1.0, 1.5, 2.0]}},
    ("controller", "vs_tracking"): {"type": "vs_tracking", "K_r": [0.4, 0.5, 0.6], "K_v": 1.0, "K_omega": 4.0,
                                    "k_q": 2.0, "cancel_orbital_terms": True, "max_position_error_m": 3.0},
    ("fault", "actuator_outage"): {"type": "actuator_outage", "satellite": 1, "start_s": 1.25, "end_s": 2.55,
                                   "force_scale": 0.3, "torque_scale": 0.5},
    ("fault", "thruster_stuck"): {"type": "thruster_stuck", "satellite": 2, "thruster": 3, "mode": "open",
                                  "start_s": 1.0, "end_s": 3.0},
    ("fault", "sensor_fault"): {"type": "sensor_fault", "sensor": 2, "satellite": 3, "mode": "bias_jump",
                                "bias": [1e-3, 0.0, 0.0], "start_s": 1.5},
    ("fault", "satellite_loss"): {"type": "satellite_loss", "satellite": 2, "start_s": 1.4},
}
_KEY_OF_ROLE = {role: key for key, (role, _) in COMPONENT_TABLES.items()}


def _with(base: dict, role: str, example: dict) -> dict:
    d = copy.deepcopy(base)
    key = _KEY_OF_ROLE[role]
    many = COMPONENT_TABLES[key][1]
    if key.startswith("environment."):
        table = d.setdefault("environment", {}).setdefault(key.split(".")[1], [])
        table[:] = [t for t in table if t["type"] != example["type"]] + [example]
    elif key == "sensors":  # one sensor per channel with the direct estimator
        d[key] = [example]
    elif many:
        d[key] = [t for t in d.get(key, []) if t["type"] != example["type"]] + [example]
    else:
        d[key] = example
    if role == "controller" and example["type"] == "none":
        d.pop("shapers", None)
        d.pop("network", None)
    return d


def _cases():
    for cls in registered():
        for kernel in sorted(cls.__dict__.get("compiled", ())):
            yield pytest.param(cls, kernel, id=f"{cls.role}-{cls.type_name}-{kernel}")


def test_every_compiled_component_has_an_example():
    missing = [(c.role, c.type_name) for c in registered() if c.__dict__.get("compiled") and (c.role, c.type_name)
               not in EXAMPLES]
    assert not missing, f"add an example table for {missing}"


def _run(data: dict, compiled: bool):
    scenario = validate_scenario(data, "compiled test")
    b = build(scenario)
    traj = run_model(b.model, scenario.duration_s, integrator=b.integrator,
                     record_interval_s=scenario.record_interval_s, compiled=compiled)
    return result_from_trajectory(scenario, b, traj), traj


@pytest.mark.parametrize("cls, kernel", list(_cases()))
def test_compiled_form_matches_its_array_twin(cls, kernel):
    """The component in the kernel's base scenario: the kernel runs it, and its records (and the
    metrics) equal the numpy path's to round-off."""
    data = _with(BASES[kernel], cls.role, EXAMPLES[(cls.role, cls.type_name)])
    fast, traj_fast = _run(data, compiled=True)
    slow, traj_slow = _run(data, compiled=False)
    assert traj_fast.stats["kernel"] == KERNEL_STAT[kernel] and kernel in traj_fast.stats["compiled_path"]
    assert traj_slow.stats["kernel"] == "numpy"
    assert set(traj_fast.records) == set(traj_slow.records)
    np.testing.assert_array_equal(traj_fast.times, traj_slow.times)
    rtol, atol = TOLERANCE.get(kernel, (1e-10, 1e-12))
    for name, a in traj_slow.records.items():
        b = traj_fast.records[name]
        scale = max(float(np.abs(a).max()), 1e-300)
        np.testing.assert_allclose(b, a, rtol=rtol, atol=atol * scale, err_msg=name)
    for name, value in slow.summary["metrics"].items():
        other = fast.summary["metrics"][name]
        if isinstance(value, float):
            assert other == pytest.approx(value, rel=10 * rtol, abs=atol), name
        elif isinstance(value, list) and value and isinstance(value[0], float):
            np.testing.assert_allclose(other, value, rtol=10 * rtol, atol=atol, err_msg=name)
        else:
            assert other == value, name


def test_a_subclass_inherits_no_compiled_form():
    """Deny by default: compiled_forms counts only what a class declares itself."""
    from satform.dynamics.torques import GravityGradient

    class Tweaked(GravityGradient):
        pass

    assert "attitude_sync" in compiled_forms(GravityGradient.__new__(GravityGradient))
    assert compiled_forms(Tweaked.__new__(Tweaked)) == frozenset()


@pytest.mark.parametrize("change, reason, path", [
    ({"reference_frame": "lvlh", "orbit": {"altitude_m": 500e3}, "guidance": None, "controller": {"type": "none"},
      "shapers": [], "flight_software": {}}, "reference frame 'lvlh' has no compiled form", "numpy"),
    ({"environment": {"forces": [{"type": "constant", "acceleration_m_s2": [0.0, 0.0, 1e-3]}]}},
     "environment.forces.1 type 'constant' has no compiled form", "numpy"),
    # no whole-run kernel has the outage, the plant kernel has
    ({"faults": [{"type": "actuator_outage", "satellite": 1, "start_s": 1.0, "end_s": 2.0}]},
     "faults.1 type 'actuator_outage' has no compiled form", "numba-plant"),
])
def test_a_component_without_compiled_form_sends_the_run_to_numpy(change, reason, path):
    data = copy.deepcopy(BASES["rigid_bodies"])
    data.update(change)
    if data.get("guidance") is None:
        data.pop("guidance")
        for sat in data["satellites"]:
            sat.pop("desired_mrp")
    res, traj = _run(data, compiled=True)
    assert traj.stats["kernel"] == path
    assert reason in res.summary["integrator"]["compiled_path"]


def test_kernel_refuses_what_it_cannot_do():
    """A force saturation is not in the rigid-body kernel: numpy, with the kernel's reason."""
    data = _with(BASES["rigid_bodies"], "shaper", {"type": "saturation", "torque_Nm": 0.05, "mode": "scale"})
    b = build(validate_scenario(data, "t"))
    kernel, reason = choose(b.model, sample_every=2)
    assert kernel is None and "rigid_bodies: one torque clip at most" in reason


def test_kernels_listed():
    assert set(KERNELS) == {"rigid_bodies", "attitude_sync"}
