"""Scenario validation (DESIGN A.3, B.3 "every validation rule has a test that shows the
message"), ``--set`` overrides, the built-in scenarios, and the Result layout (A.4, A.5).
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
import typing
import warnings

import numpy as np
import pytest
import xarray as xr
from pydantic import BaseModel

import satform
from satform.attitude import mrp_to_matrix
from satform.components.registry import registered
from satform.scenario import ScenarioWarning, builtin_names, scenario_text
from satform.scenario.build import build
from satform.scenario.loader import ScenarioError, apply_overrides, load_scenario, validate_scenario
from satform.scenario.schema import COMPONENT_TABLES
from satform.sim.result import atomic_write

SEED_B_J1 = [[60.0, 0.0, -8.0], [0.0, 60.0, 0.0], [-8.0, 0.0, 120.0]]  # kg·m², seed B eq. 64


def refused(data: dict) -> str:
    """The message of the ScenarioError that validating ``data`` raises."""
    with pytest.raises(ScenarioError) as info:
        validate_scenario(data, "test")
    return str(info.value)


def refused_by_build(data: dict) -> str:
    """The message of the ValueError that building ``data`` raises (it validates: the rule is one
    that needs the components, e.g. a force model that needs the Earth's position)."""
    scenario = validate_scenario(data, "test")
    with pytest.raises(ValueError) as info:
        build(scenario)
    return str(info.value)


def test_base_is_valid(scenario_data):
    sc = validate_scenario(scenario_data())
    assert sc.duration_s == 10.0 and len(sc.satellites) == 2
    build(sc)  # and nothing in it is left unread


# --------------------------------------------------------------------------- each rule
@pytest.mark.parametrize("path,key", [
    ("foo", "foo"),  # top level
    ("orbit.altitud_m", "orbit.altitud_m"),  # nested table
    ("integrator.stepsize", "integrator.stepsize"),
    ("satellites.2.mas_kg", "satellites.2.mas_kg"),  # list entry, numbered from 1
])
def test_unknown_key_refused_by_name(path, key, scenario_data):
    d = scenario_data({path: 1.0})
    if path.startswith("orbit"):
        d["orbit"]["altitude_m"] = 400e3
    msg = refused(d)
    assert f"{key}: unknown key" in msg


@pytest.mark.parametrize("path", ["duration_s", "satellites.1.mass_kg", "satellites.2.position_m",
                                  "satellites.1.inertia_kg_m2"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_number_refused(path, bad, scenario_data):
    value = bad
    if path.endswith("position_m"):
        value = [0.0, bad, 0.0]
    elif path.endswith("inertia_kg_m2"):
        value = [[1.0, 0, 0], [0, bad, 0], [0, 0, 1.0]]
    msg = refused(scenario_data({path: value}))
    assert path in msg
    assert "finite" in msg


@pytest.mark.parametrize("mass", [0.0, -1.0])
def test_mass_must_be_positive(mass, scenario_data):
    msg = refused(scenario_data({"satellites.2.mass_kg": mass}))
    assert "satellites.2.mass_kg" in msg and "greater than 0" in msg


def test_inertia_not_symmetric(scenario_data):
    msg = refused(scenario_data({"satellites.1.inertia_kg_m2": [[1.0, 0.1, 0], [0, 2.0, 0], [0, 0, 2.5]]}))
    assert "satellites.1" in msg and "inertia_kg_m2" in msg and "symmetric" in msg


def test_inertia_not_positive_definite(scenario_data):
    msg = refused(scenario_data({"satellites.2.inertia_kg_m2": [[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]}))
    assert "satellites.2" in msg and "inertia_kg_m2" in msg and "positive definite" in msg


def test_inertia_wrong_shape(scenario_data):
    msg = refused(scenario_data({"satellites.1.inertia_kg_m2": [[1.0, 0], [0, 1.0]]}))
    assert "inertia_kg_m2" in msg and "3×3" in msg


def test_inertia_triangle_inequality(scenario_data):
    """Seed B's J1 (principal moments 58.95, 60, 121.05): no rigid body has it."""
    msg = refused(scenario_data({"satellites.1.inertia_kg_m2": SEED_B_J1}))
    assert "satellites.1" in msg and "inertia_kg_m2" in msg
    assert "triangle" in msg and "allow_nonphysical_inertia" in msg


def test_nonphysical_inertia_opt_out_warns_and_accepts(scenario_data):
    d = scenario_data({"satellites.1.inertia_kg_m2": SEED_B_J1})
    d["satellites"][0]["allow_nonphysical_inertia"] = True
    with pytest.warns(ScenarioWarning, match="triangle"):
        sc = validate_scenario(d)
    assert sc.satellites[0].inertia_kg_m2 == SEED_B_J1
    # and it builds and runs (the warning is repeated when the plant is built)
    d["duration_s"] = 1.0
    with pytest.warns(ScenarioWarning, match="triangle"):
        ds = satform.simulate(validate_scenario(d)).dataset
    np.testing.assert_allclose(ds.inertia.values[0], SEED_B_J1)


def test_non_unit_quaternion_normalized_with_warning(scenario_data):
    with pytest.warns(ScenarioWarning, match="attitude_quat") as rec:
        sc = validate_scenario(scenario_data({"satellites.2.attitude_quat": [0.0, 0.0, 1.0, 1.0]}))
    assert any("normalized" in str(w.message) for w in rec)
    np.testing.assert_allclose(sc.satellites[1].attitude_quat, [0, 0, 1 / math.sqrt(2), 1 / math.sqrt(2)])


def test_unit_quaternion_accepted_silently(scenario_data):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate_scenario(scenario_data({"satellites.2.attitude_quat": [0.0, 0.6, 0.0, 0.8]}))


def test_zero_quaternion_refused(scenario_data):
    msg = refused(scenario_data({"satellites.1.attitude_quat": [0.0, 0.0, 0.0, 0.0]}))
    assert "satellites.1.attitude_quat" in msg and "non-zero" in msg


def test_mrp_outside_unit_ball_switched_to_shadow_set(scenario_data):
    """Seed B's first initial MRP has |σ| = 1.06; its shadow set −σ/|σ|² is the same attitude."""
    s = [0.6, 0.63, -0.6]
    with pytest.warns(ScenarioWarning, match="attitude_mrp.*shadow"):
        sc = validate_scenario(scenario_data({"satellites.1.attitude_mrp": s}))
    got = np.array(sc.satellites[0].attitude_mrp)
    np.testing.assert_allclose(got, -np.array(s) / np.dot(s, s), rtol=1e-15)
    assert np.linalg.norm(got) < 1
    np.testing.assert_allclose(mrp_to_matrix(got), mrp_to_matrix(np.array(s)), atol=1e-14)


def test_quaternion_and_mrp_together_refused(scenario_data):
    d = scenario_data({"satellites.1.attitude_mrp": [0.1, 0, 0]})
    d["satellites"][0]["attitude_quat"] = [0, 0, 0, 1.0]
    assert "not both" in refused(d)


@pytest.mark.parametrize("key,value", [
    ("record_interval_s", 3.0),
    ("flight_software.period_s", 3.0),
    ("integrator.step_s", 0.3),
])
def test_periods_must_divide_the_duration(key, value, scenario_data):
    msg = refused(scenario_data({key: value}))
    assert f"{key} = {value:g} s must divide duration_s" in msg


def test_record_interval_must_be_a_multiple_of_the_step(scenario_data):
    d = scenario_data({"record_interval_s": 0.5})
    d["integrator"] = {"step_s": 0.2}
    d["duration_s"] = 2.0
    assert "integrator.step_s = 0.2 s must divide record_interval_s" in refused(d)


def test_sampled_flight_software_with_stiff_integrator_refused(scenario_data):
    d = scenario_data({"flight_software.period_s": 1.0})
    d["integrator"] = {"method": "lsoda"}
    msg = refused(d)
    assert "integrator.method" in msg and "flight_software.period_s" in msg and "rk4" in msg
    # continuous flight software with a stiff integrator is fine
    d.pop("flight_software")
    validate_scenario(d)


def test_lvlh_frame_needs_an_orbit_table(scenario_data):
    d = scenario_data({"reference_frame": "lvlh"})
    msg = refused(d)
    assert "orbit" in msg and "[orbit]" in msg
    d["orbit"] = {"altitude_m": 400e3}
    build(validate_scenario(d))


@pytest.mark.parametrize("table, entry", [
    ("environment.forces", {"type": "cw"}),
    ("environment.forces", {"type": "two_body"}),
    ("environment.forces", {"type": "j2"}),
    ("environment.torques", {"type": "gravity_gradient"}),
])
def test_earth_models_need_an_orbit_table(table, entry, scenario_data):
    """A force or torque model of the Earth needs the Earth's position: an [orbit] table (the rule
    is the component's, so it is checked when the scenario is built)."""
    d = scenario_data({table: [entry]})
    msg = refused_by_build(d)
    assert table in msg and entry["type"] in msg and "[orbit]" in msg
    d["orbit"] = {"altitude_m": 400e3}
    build(validate_scenario(d))


def test_legacy_cw_translation_needs_an_orbit_table(scenario_data):
    """A 0.1 file with translation = "cw" is refused as 0.1 refused it, naming [orbit]."""
    d = scenario_data({"translation": "cw"})
    with pytest.warns(ScenarioWarning, match="0.1 scenario"):
        msg = refused_by_build(d)
    assert "orbit" in msg and "[orbit]" in msg
    d["orbit"] = {"altitude_m": 400e3}
    d["reference_frame"] = "lvlh"
    with pytest.warns(ScenarioWarning, match="0.1 scenario"):
        build(validate_scenario(d))


def test_orbit_size_exactly_one(scenario_data):
    assert "exactly one of altitude_m or radius_m" in refused(scenario_data({"orbit.inclination_deg": 10.0}))
    d = scenario_data({"orbit.altitude_m": 400e3})
    d["orbit"]["radius_m"] = 7e6
    assert "exactly one" in refused(d)


def test_literal_choices_name_the_key(scenario_data):
    msg = refused(scenario_data({"integrator.method": "euler"}))
    assert "integrator.method" in msg and "rk4" in msg


def test_missing_required_key(scenario_data):
    d = scenario_data()
    del d["duration_s"]
    assert "duration_s: missing (required)" in refused(d)


def test_no_satellites_refused(scenario_data):
    d = scenario_data()
    d["satellites"] = []
    assert "satellites" in refused(d)


def test_satellite_defaults_apply_under_each_entry(scenario_data):
    d = scenario_data()
    d["satellite_defaults"] = {"velocity_m_s": [0.0, 0.1, 0.0]}
    d["satellites"][1]["velocity_m_s"] = [1.0, 0.0, 0.0]
    sc = validate_scenario(d)
    assert sc.satellites[0].velocity_m_s == [0.0, 0.1, 0.0]
    assert sc.satellites[1].velocity_m_s == [1.0, 0.0, 0.0]


# --------------------------------------------------------------------------- --set overrides
def test_overrides_change_values():
    sc = load_scenario("drift-pair", overrides=[
        "duration_s=100", "satellites.2.mass_kg=10", "orbit.inclination_deg=30",
        "attitude_parameters=mrp", 'environment.torques=[{type = "gravity_gradient"}]',
        "satellites.1.velocity_m_s=[0.0, 0.1, 0.0]"])
    assert sc.duration_s == 100.0
    assert [s.mass_kg for s in sc.satellites] == [150.0, 10.0]  # numbered from 1; default kept for 1
    assert sc.orbit.inclination_deg == 30.0
    assert sc.attitude_parameters == "mrp"  # a bare word is read as a string
    assert [t.type for t in sc.environment.torques] == ["gravity_gradient"]
    assert [f.type for f in sc.environment.forces] == ["two_body"]  # the file's list is kept
    assert sc.satellites[0].velocity_m_s == [0.0, 0.1, 0.0]


def test_overrides_reach_component_tables_and_list_entries():
    sc = load_scenario("spheres-reconfig", overrides=[
        "controller.k_q=0.01", "shapers.1.gain=0.5", "guidance.goal.position_m=[1.0, 2.0, 3.0]",
        "environment.forces.1.mu_m3_s2=3.9e14", "actuators.thrust_N=0.2", "integrator.step_s=0.02"])
    assert sc.controller.type == "vs_tracking" and sc.controller.k_q == 0.01
    assert sc.shapers[0].type == "collision_avoidance" and sc.shapers[0].gain == 0.5
    assert sc.guidance.goal.position_m == [1.0, 2.0, 3.0]
    assert sc.environment.forces[0].mu_m3_s2 == 3.9e14
    assert sc.actuators.type == "thrusters" and sc.actuators.thrust_N == 0.2
    assert sc.integrator.step_s == 0.02
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)  # seed B's J1 opt-out
        sc = load_scenario("attitude-sync", overrides=["sensors.1.rate_sigma_deg_s=0.2",
                                                       "environment.torques.2.random_bound_Nm=1e-4"])
    assert sc.sensors[0].rate_sigma_deg_s == 0.2 and sc.environment.torques[1].random_bound_Nm == 1e-4


@pytest.mark.parametrize("item, needle", [
    ("shapers.2.gain=0.5", "--set shapers.2"),  # spheres-reconfig has one shaper
    ("shapers.0.gain=0.5", "--set shapers.0"),  # numbered from 1
    ("controller.k_qq=1", "controller.k_qq: unknown key"),
    ("controller.k_q=abc", "controller.k_q"),
    ("controller.type=lqr", "controller.K_r"),  # the file's vs_tracking keys are not lqr's
    ("tracking.K_r=1", "tracking: unknown key"),  # a 0.1 table in a 0.2 file
])
def test_invalid_component_overrides_refused_naming_the_key(item, needle):
    with pytest.raises(ScenarioError) as info:
        load_scenario("spheres-reconfig", overrides=[item])
    assert needle in str(info.value)


def test_apply_overrides_on_raw_data(scenario_data):
    data = apply_overrides(copy.deepcopy(scenario_data()), ["satellites.1.mass_kg=5", "orbit.altitude_m=4e5"])
    assert data["satellites"][0]["mass_kg"] == 5
    assert data["orbit"] == {"altitude_m": 4e5}  # missing tables are created


@pytest.mark.parametrize("item,needle", [
    ("duration_s=-1", "duration_s: must be greater than 0"),
    ("duration_s=nan", "duration_s: must be a finite number"),
    ("orbit.altitud_m=1", "orbit.altitud_m: unknown key"),
    ("orbit.altitude_m=abc", "orbit.altitude_m: must be a valid number (got the string 'abc')"),
    ("satellite_defaults.mas_kg=3", "satellite_defaults.mas_kg: unknown key of [satellite_defaults]; did you "
                                    "mean 'mass_kg'?"),
    ("satellites.3.mass_kg=1", "--set satellites.3"),  # only two satellites
    ("satellites.0.mass_kg=1", "--set satellites.0"),  # numbered from 1
    ("satellites.x.mass_kg=1", "--set satellites.x"),
    ("satellites.2.mass_kg=0", "satellites.2.mass_kg: must be greater than 0"),
    ("duration_s.x=1", "--set duration_s.x"),  # inside a value
    ("duration_s", "expected KEY=VALUE"),
    ("=5", "empty key"),
    ("record_interval_s=7", "record_interval_s = 7 s must divide duration_s"),
])
def test_invalid_overrides_refused_naming_the_key(item, needle):
    with pytest.raises(ScenarioError) as info:
        load_scenario("drift-pair", overrides=[item])
    assert needle in str(info.value)


def test_seed_argument_overrides_the_file():
    assert load_scenario("drift-pair", seed=123).seed == 123


def test_wrong_builtin_name_suggests_the_closest():
    with pytest.raises(ScenarioError) as info:
        load_scenario("drift-piar")
    assert "did you mean 'drift-pair'?" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        load_scenario("tumblng")
    assert "did you mean 'tumbling'?" in str(info.value)
    with pytest.raises(ScenarioError) as info:  # the start of a name
        load_scenario("swarm")
    assert "did you mean 'swarm-reconfig'?" in str(info.value)
    with pytest.raises(ScenarioError) as info:  # nothing like any built-in: no guess
        load_scenario("no-such-scenario")
    assert "did you mean" not in str(info.value) and "built-in: attitude-feedback" in str(info.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\nduration_s = = 3\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)


def test_load_scenario_from_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(scenario_text("drift-pair").replace("duration_s = 5550.0", "duration_s = 110.0"))
    assert load_scenario(p).duration_s == 110.0
    assert load_scenario(str(p), overrides=["duration_s=20"]).duration_s == 20.0


# --------------------------------------------------------------------------- built-in scenarios
def _raw(name: str) -> dict:
    return tomllib.loads(scenario_text(name))


def _uncontrolled(raw: dict) -> bool:
    """A scenario with no guidance, controller or command shaper (0.1's kind = "free")."""
    return (raw.get("controller", {}).get("type", "none") == "none" and "guidance" not in raw
            and not raw.get("shapers") and "swarm" not in raw)


BUILTINS = builtin_names()
FREE_BUILTINS = [n for n in BUILTINS if _uncontrolled(_raw(n))]


def test_builtin_list_has_the_free_scenarios():
    assert {"drift-pair", "tumbling"} <= set(FREE_BUILTINS)
    assert not {"vs-deep-space", "spheres-reconfig", "attitude-sync", "attitude-feedback"} & set(FREE_BUILTINS)


def test_builtins_are_in_the_0_2_layout():
    for name in BUILTINS:
        raw = _raw(name)
        assert "kind" not in raw and "translation" not in raw, name
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ScenarioWarning)
            load_scenario(name)
        assert not [w for w in caught if "0.1 scenario" in str(w.message)], name  # not read as a 0.1 file


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_scenario_validates(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)  # e.g. seed B's J1 opt-out
        sc = load_scenario(name)
    raw = _raw(name)
    assert sc.name == name
    assert "duration_s" in raw and "seed" in raw  # DESIGN A.3
    assert raw.get("description", "").strip()


def _short_duration(sc) -> float:
    """A few recording intervals, at most ~2000 integration steps, never past the original."""
    interval = sc.record_interval_s
    if sc.integrator.method == "rk4":
        per = max(1, round(interval / sc.integrator.step_s))
        m = max(1, min(10, 2000 // per))
    else:
        m = 10
    return min(sc.duration_s, m * interval)


A4_KEYS = {"scenario", "satform_version", "n_satellites", "duration_s", "wall_time_s", "metrics"}
A4_METRICS = {"final_position_error_m", "final_attitude_error_rad", "min_pairwise_distance_m", "min_pair",
              "min_pair_time_s", "max_force_per_axis_N", "max_torque_per_axis_Nm", "delta_v_m_s",
              "settling_time_s", "final_tracking_error_mrp", "tracking_error_norm_final", "uub_bound",
              "sync_error_norm_final", "sync_uub_bound"}
A5_VARIABLES = {"position": (("time", "sat", "axis"), "m"), "velocity": (("time", "sat", "axis"), "m/s"),
                "attitude": (("time", "sat", "quat"), "1"),
                "angular_velocity": (("time", "sat", "axis"), "rad/s"),
                "force": (("time", "sat", "axis"), "N"), "torque": (("time", "sat", "axis"), "N m")}


@pytest.mark.parametrize("name", FREE_BUILTINS)
def test_free_builtin_runs_end_to_end(name, tmp_path):
    full = load_scenario(name)
    duration = _short_duration(full)
    sc = load_scenario(name, overrides=[f"duration_s={duration!r}"])
    calls = []
    result = satform.simulate(sc, progress=lambda t, total: calls.append(t))
    ds, summary = result.dataset, result.summary
    n = len(sc.satellites)

    # DESIGN A.5 layout
    assert list(ds.sat.values) == list(range(1, n + 1))
    assert list(ds.axis.values) == ["x", "y", "z"]
    assert list(ds.quat.values) == ["x", "y", "z", "w"]
    assert ds.time.attrs["units"] == "s"
    np.testing.assert_allclose(ds.time.values[[0, -1]], [0.0, duration])
    assert ds.sizes["time"] == round(duration / sc.record_interval_s) + 1
    for var, (dims, units) in A5_VARIABLES.items():
        assert ds[var].dims == dims, var
        assert ds[var].attrs["units"] == units, var
        assert np.all(np.isfinite(ds[var].values)), var
    for var in ds.data_vars:
        assert "units" in ds[var].attrs, var
    assert ds.attrs["reference_frame"] == sc.reference_frame
    assert ds.attrs["scenario"] == name
    np.testing.assert_allclose(np.linalg.norm(ds.attitude.values, axis=-1), 1.0, atol=1e-12)
    # uncontrolled: no applied force or torque
    assert np.all(ds.force.values == 0) and np.all(ds.torque.values == 0)
    assert calls and calls[-1] == pytest.approx(duration)

    # DESIGN A.4 summary
    assert A4_KEYS <= set(summary)
    assert summary["scenario"] == name and summary["n_satellites"] == n
    assert summary["duration_s"] == duration and summary["wall_time_s"] > 0
    assert summary["satform_version"] == satform.__version__
    m = summary["metrics"]
    assert A4_METRICS <= set(m)
    assert m["max_force_per_axis_N"] == 0.0 and m["max_torque_per_axis_Nm"] == 0.0
    assert m["delta_v_m_s"] == [0.0] * n
    assert m["settling_time_s"] is None  # not an attitude-synchronization scenario
    if n >= 2:
        assert m["min_pairwise_distance_m"] > 0
        assert 1 <= m["min_pair"][0] < m["min_pair"][1] <= n
    json.dumps(summary)  # plain JSON types
    components = json.loads(ds.attrs["components"])
    assert components["controller"] == "none" and components["actuators"] == "ideal"

    # Result.save: result.nc and summary.json, atomically (no temporary files left), named in the manifest
    out = tmp_path / "run"
    result.save(out)
    assert sorted(p.name for p in out.iterdir()) == [".satform-run.json", "result.nc", "summary.json"]
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary))
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as back:
        np.testing.assert_array_equal(back.position.values, ds.position.values)
        assert back.attrs["reference_frame"] == sc.reference_frame
        assert back.attitude.attrs["units"] == "1"
    result.save(out)  # overwriting is fine too
    assert sorted(p.name for p in out.iterdir()) == [".satform-run.json", "result.nc", "summary.json"]


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old")

    def failing(p):
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, failing)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


# --------------------------------------------------------------------------- the component schema (0.2)
# Every registered component's table: an unknown key, a wrong type for each of its keys and an
# unknown ``type`` are refused by `satform run FILE` with exit status 2 and a message naming the
# key. These are schema errors: nothing is built or simulated.
TABLE_OF_ROLE = {role: (key, many) for key, (role, many) in COMPONENT_TABLES.items()} | {"generator": ("swarm", False)}
#: The keys a component table cannot do without, per (role, type).
REQUIRED_KEYS = {
    ("force", "constant"): {"acceleration_m_s2": [0.0, 0.0, 1e-6]},
    ("force", "drag"): {"area_m2": 0.1},  # or faces: one of them
    ("sensor", "attitude_rate"): {"attitude_sigma_mrp": 0.005},  # or attitude_sigma_deg: one of them
    ("network", "graph"): {"topology": "line"},  # or edges or adjacency: one of them
    ("network", "links"): {"topology": "line"},
    ("shaper", "saturation"): {"torque_Nm": 1.0},  # and/or force_N: it must limit something
    ("guidance", "stations"): {"moves": []},
    ("fault", "actuator_outage"): {"satellite": 1, "start_s": 0.0, "end_s": 1.0},
    ("fault", "thruster_stuck"): {"satellite": 1, "thruster": 1, "mode": "off", "start_s": 0.0},
    ("fault", "sensor_fault"): {"sensor": 1, "satellite": 1, "mode": "frozen", "start_s": 0.0},
    ("fault", "satellite_loss"): {"satellite": 1, "start_s": 0.0},
    ("sensor", "gyro"): {"arw_rad_sqrt_s": 1e-5},
    ("sensor", "relative_gnss"): {"position_sigma_m": 0.01, "velocity_sigma_m_s": 1e-4},
    ("sensor", "range_bearing"): {"range_sigma_m": 0.05, "angle_sigma_rad": 1e-4},
    ("sensor", "star_tracker"): {"cross_boresight_sigma_rad": 1e-5, "roll_sigma_rad": 1e-4},
    ("controller", "mean_element_feedback"): {"gains": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]},
    ("controller", "drag_phasing"): {"high_drag_attitude_quat": [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]},
}
COMPONENTS = list(registered())


def _component_id(cls) -> str:
    return f"{cls.role}-{cls.type_name}"


def _component_table(cls, **keys) -> dict:
    return {"type": cls.type_name, **REQUIRED_KEYS.get((cls.role, cls.type_name), {}), **keys}


def _scenario_with(scenario_data, cls, table: dict) -> tuple[dict, str]:
    """The minimal scenario with ``table`` as the table of ``cls``'s role, and the table's key
    (``controller``, ``shapers.1``, ...)."""
    key, many = TABLE_OF_ROLE[cls.role]
    d = scenario_data()
    if cls.role == "generator":  # [swarm] generates the satellites
        d.pop("satellites")
        d["n_satellites"] = 2
        d["satellite_defaults"] = {"mass_kg": 1.0, "inertia_kg_m2": [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]}
    node = d
    *head, last = key.split(".")
    for part in head:
        node = node.setdefault(part, {})
    node[last] = [table] if many else table
    return d, f"{key}.1" if many else key


def _has_model(annotation) -> bool:
    """Whether a field's annotation is (or may be) a nested table (a pydantic model)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return True
    return any(_has_model(a) for a in typing.get_args(annotation) if typing.get_origin(annotation) is not list)


def _wrong_value(field) -> object:
    """A value of the wrong type for a field: a string where a table goes, else a table."""
    return "not a table" if _has_model(field.annotation) else {"wrong": "type"}


WRONG_TYPE_CASES = [pytest.param(cls, name, id=f"{_component_id(cls)}-{name}")
                    for cls in COMPONENTS for name in cls.Spec.model_fields if name != "type"]


def _refused_by_cli(cli, write_scenario, data: dict, key: str) -> str:
    """`satform run FILE` exits 2 naming ``key``; returns its output (whitespace collapsed)."""
    path = write_scenario(data)
    result = cli("run", path, "--no-report", "--out", path.parent / "run")
    assert result.exit_code == 2, result.text
    assert re.search(rf"(^|[\s(]){re.escape(key)}(:| type )", result.text), result.text
    assert not (path.parent / "run").exists()  # refused before anything was written
    return result.text


def test_every_role_has_a_component_table():
    assert {cls.role for cls in COMPONENTS} <= set(TABLE_OF_ROLE)
    for cls in COMPONENTS:
        required = {k for k, f in cls.Spec.model_fields.items() if f.is_required() and k != "type"}
        assert required <= set(REQUIRED_KEYS.get((cls.role, cls.type_name), {})), _component_id(cls)
        cls.Spec.model_validate(_component_table(cls))  # the minimal table is valid


@pytest.mark.parametrize("cls", COMPONENTS, ids=_component_id)
def test_unknown_key_of_a_component_exits_2(cls, cli, write_scenario, scenario_data):
    data, key = _scenario_with(scenario_data, cls, _component_table(cls, no_such_key=1.0))
    text = _refused_by_cli(cli, write_scenario, data, f"{key}.no_such_key")
    assert f"{key}.no_such_key: unknown key" in text


@pytest.mark.parametrize("cls", COMPONENTS, ids=_component_id)
def test_unknown_type_of_a_component_exits_2(cls, cli, write_scenario, scenario_data):
    bad = f"{cls.type_name}_typo"
    data, key = _scenario_with(scenario_data, cls, _component_table(cls, type=bad))
    text = _refused_by_cli(cli, write_scenario, data, f"{key}.type")
    if cls.role != "generator":  # [swarm] has one type, which the message gives instead
        assert bad in text


@pytest.mark.parametrize("cls, name", WRONG_TYPE_CASES)
def test_wrong_type_for_a_component_key_exits_2(cls, name, cli, write_scenario, scenario_data):
    field = cls.Spec.model_fields[name]
    data, key = _scenario_with(scenario_data, cls, _component_table(cls, **{name: _wrong_value(field)}))
    _refused_by_cli(cli, write_scenario, data, f"{key}.{name}")


#: A satellite key that each component reads, with a valid value.
SATELLITE_KEY_VALUES = {"offset_m": [1.0, 0.0, 0.0], "initial_offset_m": [0.0, 0.0, 0.0],
                        "offset_attitude_quat": [0.0, 0.0, 0.0, 1.0], "desired_mrp": [0.1, 0.0, 0.0],
                        "station_m": [0.0, 0.0, 10.0], "target_elements": [0.0] * 6, "K_r": 1.0, "K_v": 1.0,
                        "K_omega": 1.0, "k_q": 1.0,
                        "target_formations": [{"start_s": 0.0, "geometry": "along_track", "separation_m": 100.0}]}
SATELLITE_KEYS = sorted({(k, f"{c.role} {c.type_name!r}") for c in COMPONENTS for k in c.satellite_keys})


def test_every_satellite_key_of_a_component_is_covered():
    assert {k for k, _ in SATELLITE_KEYS} == set(SATELLITE_KEY_VALUES)


@pytest.mark.parametrize("key, reader", SATELLITE_KEYS, ids=[f"{k}-{r.split()[1]}" for k, r in SATELLITE_KEYS])
def test_satellite_key_no_component_reads_exits_2(key, reader, cli, write_scenario, scenario_data):
    """E.g. satellites.1.offset_m with no virtual_structure guidance: refused, naming the key and
    the component that would read it."""
    data = scenario_data({f"satellites.1.{key}": SATELLITE_KEY_VALUES[key]})
    text = _refused_by_cli(cli, write_scenario, data, f"satellites.1.{key}")
    assert "not read by any component" in text and reader in text


@pytest.mark.parametrize("changes, key, needles", [
    ({"tracking": {"K_r": 1.0}}, "tracking", ["unknown key", "vs_tracking"]),  # a 0.1 table in a 0.2 file
    ({"virtual_structure": {"centripetal_feedforward": True}}, "virtual_structure", ["unknown key"]),
    ({"attitude_sync": {"k_q": 50.0}}, "attitude_sync", ["unknown key"]),
    ({"environment.gravity_gradient": True}, "environment.gravity_gradient", ["unknown key"]),
    ({"network": {"type": "graph", "topology": "line"}}, "network", ["not read by controller type 'none'"]),
    ({"integrator": {"method": "rk4", "rtol": 1e-6}}, "integrator", ["rtol", "rk4"]),
    ({"integrator": {"method": "lsoda", "step_s": 0.1}}, "integrator", ["step_s", "lsoda"]),
    ({"controller": {"type": "adaptive_sync", "k_omega": 20.0}}, "controller.k_omega", ["unknown key", "k_omega0"]),
    ({"controller": {"type": "vs_tracking"}}, "controller", ["virtual_structure"]),  # follows no guidance
    ({"guidance": {"type": "attitude_targets"}}, "satellites.1.desired_mrp", ["missing"]),
    ({"shapers": [{"type": "saturation"}]}, "shapers.1", ["force_N", "torque_Nm"]),  # limits nothing
    ({"network": {"type": "graph"}}, "network", ["topology"]),  # says nothing
])
def test_tables_no_component_reads_exit_2(changes, key, needles, cli, write_scenario, scenario_data):
    text = _refused_by_cli(cli, write_scenario, scenario_data(changes), key)
    for needle in needles:
        assert needle in text


@pytest.mark.parametrize("controller", ["adaptive_sync", "pd_consensus"])
def test_seed_b_controllers_without_a_period_are_refused_by_name(controller, cli, write_scenario, scenario_data):
    """Seed B's sensors and law are sampled: continuous flight software is refused naming the
    key (0.1 did so: "flight_software.period_s: seed B's sensors and law are sampled; set a period")."""
    data = scenario_data({"duration_s": 1.0, "network": {"type": "graph", "topology": "line"},
                          "guidance": {"type": "attitude_targets"}, "controller": {"type": controller},
                          "satellites.1.desired_mrp": [0.0, 0.0, 0.0], "satellites.2.desired_mrp": [0.1, 0.0, 0.0]})
    _refused_by_cli(cli, write_scenario, data, "flight_software.period_s")


def test_collision_avoidance_without_a_controller_runs_or_is_refused_by_name(cli, write_scenario, scenario_data,
                                                                             tmp_path):
    data = scenario_data({"duration_s": 1.0, "shapers": [{"type": "collision_avoidance"}]})
    result = cli("run", write_scenario(data), "--no-report", "--out", tmp_path / "run")
    assert result.exit_code == 0 or (result.exit_code == 2 and "shapers.1" in result.text), result.text


def test_thrusters_without_a_controller_run_or_are_refused_by_name(cli, write_scenario, scenario_data, tmp_path):
    data = scenario_data({"duration_s": 2.0, "flight_software.period_s": 1.0, "actuators": {"type": "thrusters"}})
    result = cli("run", write_scenario(data), "--no-report", "--out", tmp_path / "run")
    assert result.exit_code == 0 or (result.exit_code == 2 and re.search(r"\b(actuators|controller)\b", result.text)), \
        result.text


# --------------------------------------------------------------------------- 0.1 scenario files


def test_a_0_1_file_still_runs_with_a_warning(cli, write_scenario, legacy_drift_pair, tmp_path):
    path = write_scenario(legacy_drift_pair, "old.toml")
    result = cli("run", path, "--no-report", "--out", tmp_path / "old")
    assert result.exit_code == 0, result.text
    assert "warning:" in result.text and "satform 0.1 scenario (kind = 'free')" in result.text
    # read in the 0.2 layout, it is the 0.2 built-in: the same run
    old = xr.load_dataset(tmp_path / "old" / "result.nc", engine="h5netcdf")
    new = satform.simulate(load_scenario("drift-pair", overrides=["duration_s=100"])).dataset
    for name in ("position", "velocity", "attitude", "angular_velocity"):
        np.testing.assert_array_equal(old[name].values, new[name].values, err_msg=name)
    assert json.loads(old.attrs["components"])["environment.forces.1"] == "two_body"


ATTITUDE_SYNC_SATELLITES = [
    {"mass_kg": 100.0, "inertia_kg_m2": [[90.0, 0, 0], [0, 80.0, 0], [0, 0, 70.0]], "desired_mrp": [0.0, 0.0, 0.0]},
    {"mass_kg": 100.0, "inertia_kg_m2": [[90.0, 0, 0], [0, 80.0, 0], [0, 0, 70.0]], "desired_mrp": [0.1, 0.0, 0.0]},
    {"mass_kg": 100.0, "inertia_kg_m2": [[90.0, 0, 0], [0, 80.0, 0], [0, 0, 70.0]], "desired_mrp": [0.0, 0.1, 0.0]},
]


@pytest.mark.parametrize("changes, key, needle", [
    ({"kind": "attitude_sync", "satellites": ATTITUDE_SYNC_SATELLITES,
      "attitude_sync": {"law": "adaptive", "k_q": 50.0, "k_omega": 20.0}},
     "attitude_sync.k_omega", "not read by the adaptive law"),
    ({"kind": "attitude_sync", "satellites": ATTITUDE_SYNC_SATELLITES,
      "attitude_sync": {"law": "pd", "k_q": 600.0, "epsilon": 0.1}},
     "attitude_sync.epsilon", "not read by the PD law"),
    ({"kind": "free", "tracking": {"K_r": 0.81}}, "tracking", "not read by a 'free' scenario"),
    ({"kind": "free", "collision_avoidance": {"enabled": True}}, "collision_avoidance",
     "not read by a 'free' scenario"),
])
def test_a_0_1_file_with_a_key_0_1_ignored_exits_2(changes, key, needle, cli, write_scenario, scenario_data):
    """0.1 accepted these keys and ignored them; read through the legacy layer they are refused."""
    data = scenario_data()
    data.update(changes)
    text = _refused_by_cli(cli, write_scenario, data, key)
    assert needle in text


def test_a_0_1_file_with_the_same_keys_read_runs(write_scenario, scenario_data):
    """The control case of the test above: without the ignored key the 0.1 file runs."""
    data = scenario_data({"duration_s": 1.0, "flight_software.period_s": 0.1})
    data.update({"kind": "attitude_sync", "satellites": ATTITUDE_SYNC_SATELLITES,
                 "attitude_sync": {"law": "adaptive", "k_q": 50.0}})
    with pytest.warns(ScenarioWarning, match=r"satform 0\.1 scenario \(kind = 'attitude_sync'\)"):
        sc = load_scenario(write_scenario(data))
    assert sc.controller.type == "adaptive_sync" and sc.network.topology == "ring"
    ds = satform.simulate(sc).dataset
    assert ds.sizes["time"] == 2 and np.all(np.isfinite(ds.k_omega.values))
