"""Attitude navigation: the gyro and star-tracker error models against their statistics, and the
MEKF's consistency (NEES inside its 95 % χ² band over a 50-run batch, computed here from the
recorded truth, not by the filter)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import chi2

import satform
from satform.attitude import quat_conjugate, quat_multiply
from satform.dynamics.plant import PlantState
from satform.fsw.attitude_sensing import Gyro, GyroSpec, StarTracker, StarTrackerSpec
from satform.scenario.build import build
from satform.scenario.loader import ScenarioError
from satform.scenario.schema import ScenarioWarning
from satform.sim.engine import run_model

SENSORS = [
    'sensors=[{type="gyro", arw_rad_sqrt_s=1e-5, rrw_rad_s_sqrt_s=1e-7, bias_sigma_rad_s=1e-4}, '
    '{type="star_tracker", cross_boresight_sigma_rad=2.5e-5, roll_sigma_rad=2e-4, period_s=0.5}]',
    'estimator={type="mekf"}', "integrator.compiled=false",
]


def _truth(n, rate=None):
    rate = np.zeros((n, 3)) if rate is None else rate
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return PlantState(np.zeros((n, 3)), np.zeros((n, 3)), q, rate)


def test_a_still_gyro_gives_its_noise_and_bias_random_walk():
    """Zero rate: the output is the bias plus white noise of variance σ_v²/Δt + σ_u²Δt/12, and
    the bias wanders with variance σ_u² t (20,000 satellites, one sample each way)."""
    n, dt, steps = 20_000, 0.1, 50
    spec = GyroSpec(type="gyro", arw_rad_sqrt_s=1e-4, rrw_rad_s_sqrt_s=1e-5)
    gyro, truth = Gyro(spec, n, [5], batched=False), _truth(n)
    memory = gyro.initial_memory()
    outputs, biases = [], []
    for k in range(steps + 1):
        channels, memory = gyro.measure(k * dt, truth, memory)
        outputs.append(channels["angular_velocity"])
        biases.append(memory.bias)
    noise = outputs[-1] - 0.5 * (biases[-1] + biases[-2])
    expected = spec.arw_rad_sqrt_s ** 2 / dt + spec.rrw_rad_s_sqrt_s ** 2 * dt / 12
    assert noise.var() == pytest.approx(expected, rel=0.03)  # 60,000 draws: 1σ of the estimate 0.6 %
    assert biases[-1].var() == pytest.approx(spec.rrw_rad_s_sqrt_s ** 2 * steps * dt, rel=0.03)


def test_the_star_tracker_noise_is_its_covariance_about_the_boresight():
    """Roll noise about the boresight (here body x), cross-boresight noise about the others."""
    n = 40_000
    spec = StarTrackerSpec(type="star_tracker", cross_boresight_sigma_rad=1e-4, roll_sigma_rad=1e-3,
                           boresight=[1.0, 0.0, 0.0])
    tracker = StarTracker(spec, n, 1, [3], batched=False)
    channels, _ = tracker.measure(0.0, _truth(n), tracker.initial_memory())
    angles = 2.0 * channels["attitude"][:, :3]  # small rotations from the identity, body axes
    cov = np.cov(angles.T)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), [1e-3, 1e-4, 1e-4], rtol=0.02)
    np.testing.assert_allclose(tracker.covariance, np.diag([1e-6, 1e-8, 1e-8]), atol=1e-20)


def test_the_star_tracker_samples_at_its_period_and_drops_samples():
    spec = StarTrackerSpec(type="star_tracker", cross_boresight_sigma_rad=1e-4, roll_sigma_rad=1e-3,
                           dropout_probability=0.3)
    tracker, truth = StarTracker(spec, 2000, 5, [1], batched=False), _truth(2000)
    memory, valid = tracker.initial_memory(), []
    for k in range(50):
        channels, memory = tracker.measure(0.1 * k, truth, memory)
        valid.append(channels["attitude_valid"])
    valid = np.array(valid)  # (50, 2000)
    assert valid[0].all()  # the first sample is always delivered
    assert not valid[[k for k in range(50) if k % 5]].any()
    fresh = valid[[k for k in range(5, 50, 5)]]
    assert fresh.mean() == pytest.approx(0.7, abs=0.02)


def _batched_run(runs: int, overrides: list[str]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        sc = satform.load_scenario("attitude-feedback", [*SENSORS, *overrides])
        b = build(sc, batch_seeds=[1000 + k for k in range(runs)])
    traj = run_model(b.model, sc.duration_s, integrator=b.integrator, record_interval_s=sc.record_interval_s,
                     compiled=False)
    return traj.records


def test_the_mekf_is_consistent_over_a_50_run_batch():
    """NEES of [δθ, δb] (6 states) averaged over 50 runs × 4 satellites = 200 filters, at every
    record (each second of a 300 s slew and hold): inside the 95 % χ² band at ≥ 90 % of them."""
    runs = 50
    rec = _batched_run(runs, ["duration_s=300"])
    q_true, q_est = rec["attitude"], rec["estimated_attitude"]  # (T, B, N, 4)
    dq = quat_multiply(quat_conjugate(q_est), q_true)
    dq = np.where(dq[..., 3:] < 0, -dq, dq)
    err = np.concatenate([2.0 * dq[..., :3], rec["gyro_bias"] - rec["estimated_gyro_bias"]], axis=-1)
    P = rec["estimation_covariance"]
    nees = np.einsum("...i,...i->...", err, np.linalg.solve(P, err[..., None])[..., 0])  # (T, B, N)
    filters = nees.shape[1] * nees.shape[2]
    mean = nees.reshape(nees.shape[0], -1).mean(axis=1)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * filters) / filters
    inside = (mean >= lo) & (mean <= hi)
    assert inside.mean() >= 0.90, (inside.mean(), mean.min(), mean.max(), lo, hi)
    assert 5.0 < mean.mean() < 7.0


def test_the_filter_beats_the_raw_sensors_and_finds_the_bias():
    rec = _batched_run(4, ["duration_s=200"])
    err = rec["attitude_estimation_error_rad"][-50:]
    raw = quat_multiply(quat_conjugate(rec["star_tracker_attitude"][-50:]), rec["attitude"][-50:])
    raw_angle = 2.0 * np.arcsin(np.clip(np.linalg.norm(raw[..., :3], axis=-1), 0, 1))
    assert np.sqrt(np.mean(err ** 2)) < 0.6 * np.sqrt(np.mean(raw_angle ** 2))
    bias_err = rec["gyro_bias"][-1] - rec["estimated_gyro_bias"][-1]
    assert np.abs(bias_err).max() < 5e-6 < 1e-4  # from a 1e-4 rad/s prior to a few µrad/s


def test_the_controller_acts_on_the_estimate():
    """Seed B's adaptive law flown on the MEKF's estimate still synchronizes the four satellites."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        r = satform.simulate(satform.load_scenario("attitude-sync", [*SENSORS[:2]]))
    m = r.summary["metrics"]
    assert m["attitude_estimation_error_rms_rad"] < 1e-3
    assert m["settling_time_s"] is not None and m["sync_error_norm_final"] < 0.05


@pytest.mark.parametrize("settings, message", [
    (['sensors=[{type="gyro", arw_rad_sqrt_s=1e-5}]', 'estimator={type="mekf"}'],
     "exactly one [[sensors]] of type 'star_tracker'"),
    (['sensors=[{type="star_tracker", cross_boresight_sigma_rad=1e-5, roll_sigma_rad=1e-4, period_s=0.25}, '
      '{type="gyro", arw_rad_sqrt_s=1e-5}]', 'estimator={type="mekf"}'], "not a whole multiple"),
    (['sensors=[{type="star_tracker", cross_boresight_sigma_rad=1e-5, roll_sigma_rad=1e-4, boresight=[0, 0, 0]}, '
      '{type="gyro", arw_rad_sqrt_s=1e-5}]', 'estimator={type="mekf"}'], "zero vector"),
    (['sensors=[{type="gyro", arw=1e-5}]'], "did you mean 'arw_rad_sqrt_s'"),
    (['sensors=[{type="gyro", arw_rad_sqrt_s=1e-5, bias_rad_s=[1e-4, 0]}]'], "three components"),
    (['sensors=[{type="gyro", arw_rad_sqrt_s=1e-5}, {type="ideal"}]', 'estimator={type="mekf"}'],
     "star_tracker"),
])
def test_navigation_settings_are_checked_by_name(settings, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        with pytest.raises((ScenarioError, ValueError)) as err:
            build(satform.load_scenario("attitude-feedback", [*settings, "integrator.compiled=false"]))
    assert message in str(err.value), str(err.value)


# ----------------------------------------------------------------------------- sensor faults
def _single(overrides: list[str]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        sc = satform.load_scenario("attitude-feedback", [*SENSORS, "duration_s=120", *overrides])
        b = build(sc)
    return run_model(b.model, sc.duration_s, integrator=b.integrator, record_interval_s=sc.record_interval_s,
                     compiled=False).records


@pytest.fixture(scope="module")
def nominal():
    return _single([])


@pytest.mark.parametrize("fault", [
    '{type="sensor_fault", sensor=1, satellite=2, mode="bias_jump", bias=[1e-3, 0.0, 0.0], start_s=30.0}',
    '{type="sensor_fault", sensor=2, satellite=2, mode="bias_jump", bias=[0.0, 0.0, 1e-3], start_s=30.0}',
    '{type="sensor_fault", sensor=2, satellite=2, mode="frozen", start_s=30.0, end_s=60.0}',
    '{type="sensor_fault", sensor=2, satellite=2, mode="dropped", start_s=30.0, end_s=60.0}',
])
def test_every_sensor_fault_changes_only_its_satellite_from_its_start(fault, nominal):
    rec = _single([f"faults=[{fault}]"])
    t = np.arange(rec["estimated_attitude"].shape[0]) * 1.0
    est, ref = rec["estimated_attitude"], nominal["estimated_attitude"]
    np.testing.assert_array_equal(est[t < 30], ref[t < 30])
    np.testing.assert_array_equal(est[:, [0, 2, 3]], ref[:, [0, 2, 3]])
    assert np.abs(est[t >= 31, 1] - ref[t >= 31, 1]).max() > 1e-7


def test_a_dropped_star_tracker_leaves_the_filter_on_the_gyro_and_its_covariance_grows(nominal):
    rec = _single(['faults=[{type="sensor_fault", sensor=2, satellite=2, mode="dropped", start_s=30.0, '
                   'end_s=60.0}]'])
    var = np.trace(rec["estimation_covariance"][:, 1, :3, :3], axis1=-2, axis2=-1)  # rad², per record (1 s)
    window = var[31:60]
    assert np.all(np.diff(window) > 0) and window[-1] > 5 * var[29]
    assert var[70] < 2 * nominal["estimation_covariance"][70, 1, :3, :3].trace()  # back after the window


def test_a_frozen_star_tracker_misleads_the_filter(nominal):
    """Frozen outputs still look valid: the estimate is pulled to the frozen attitude while the
    satellite moves (the error grows past the nominal's); after the window the filter, made
    overconfident (and its bias estimate wrong), recovers slowly (as measured: 1.2 rad at 59 s,
    0.09 rad at 70 s, 2e-3 rad at 120 s)."""
    rec = _single(['faults=[{type="sensor_fault", sensor=2, satellite=2, mode="frozen", start_s=30.0, '
                   'end_s=60.0}]'])
    err, ref = rec["attitude_estimation_error_rad"][:, 1], nominal["attitude_estimation_error_rad"][:, 1]
    assert err[55:60].mean() > 10 * ref[55:60].mean()
    assert err[119] < 0.5 * err[60:65].max()


@pytest.mark.parametrize("fault, message", [
    ('{type="sensor_fault", sensor=3, satellite=1, mode="frozen", start_s=1.0}', "sensor 3 does not exist"),
    ('{type="sensor_fault", sensor=1, satellite=1, mode="bias_jump", start_s=1.0}', "bias: give it with"),
    ('{type="sensor_fault", sensor=1, satellite=1, mode="frozen", bias=[1, 0, 0], start_s=1.0}', "bias: give it with"),
    ('{type="sensor_fault", sensor=1, satellite=1, mode="bias_jump", bias=[0, 0, 0], start_s=1.0}', "not all zero"),
    ('{type="sensor_fault", sensor=1, satellite=7, mode="frozen", start_s=1.0}', "satellite 7 does not exist"),
])
def test_sensor_fault_settings_are_checked_by_name(fault, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        with pytest.raises((ScenarioError, ValueError)) as err:
            build(satform.load_scenario("attitude-feedback", [*SENSORS, f"faults=[{fault}]"]))
    assert message in str(err.value), str(err.value)


@pytest.mark.parametrize("faults, message", [
    ('[{type="sensor_fault", sensor=2, satellite=1, mode="frozen", start_s=1.1, end_s=1.4}]', "no sample of sensors.2"),
    ('[{type="sensor_fault", sensor=2, satellite=1, mode="frozen", start_s=1.0, end_s=5.0}, '
     '{type="sensor_fault", sensor=2, satellite=1, mode="dropped", start_s=2.0, end_s=6.0}]',
     "faults.2: acts on what faults.1"),
])
def test_sensor_faults_that_change_nothing_or_collide_are_refused(faults, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        with pytest.raises((ScenarioError, ValueError)) as err:
            build(satform.load_scenario("attitude-feedback", [*SENSORS, f"faults={faults}"]))
    assert message in str(err.value), str(err.value)


def test_an_explicit_compiled_path_that_cannot_run_is_said(cli, tmp_path):
    """attitude-feedback writes integrator.compiled = true; with a gyro no whole-run kernel runs
    it, the plant kernel does under the flight software in Python: said. With a torque model
    that has no plant form either, it runs on numpy: said as a warning."""
    res = cli("run", "attitude-feedback", "--set", "duration_s=2", "--set", SENSORS[0], "--set", SENSORS[1],
              "--out", tmp_path / "run", "--no-report")
    assert res.exit_code == 0, res.text
    assert "integrator.compiled = true: the plant ran compiled, the flight software in Python (no whole-run " \
           "kernel: sensors.1 type 'gyro' has no compiled form)" in " ".join(res.text.split())
    res = cli("run", "attitude-feedback", "--set", "duration_s=2", "--set", SENSORS[0], "--set", SENSORS[1],
              "--set", 'environment.torques=[{type="disturbance", random_bound_Nm=1e-4}]',
              "--out", tmp_path / "run2", "--no-report")
    assert res.exit_code == 0, res.text
    text = " ".join(res.text.split())
    assert "integrator.compiled = true, but this run took the numpy path (sensors.1 type 'gyro' has no compiled " \
           "form; plant kernel: environment torques and devices (reaction wheels) have no plant form)" in text


def test_the_sensor_records_show_what_the_estimator_received(nominal):
    """A bias jump of 1e-3 rad/s on satellite 2's gyro from 30 s: its recorded gyro_rate carries it
    (the estimator's input) on top of the change of the true rate it causes (the controller flies
    on the biased estimate); the other satellites' records and the earlier ones do not change."""
    rec = _single(['faults=[{type="sensor_fault", sensor=1, satellite=2, mode="bias_jump", bias=[1e-3, 0.0, 0.0], '
                   'start_s=30.0}]'])
    t = np.arange(rec["gyro_rate"].shape[0]) * 1.0
    jump = (rec["gyro_rate"][:, 1] - nominal["gyro_rate"][:, 1]) \
        - (rec["angular_velocity"][:, 1] - nominal["angular_velocity"][:, 1])
    np.testing.assert_array_equal(jump[t < 30], 0.0)
    np.testing.assert_allclose(jump[t >= 31], np.broadcast_to([1e-3, 0.0, 0.0], jump[t >= 31].shape), atol=2e-5)
    np.testing.assert_array_equal(rec["gyro_rate"][:, [0, 2, 3]], nominal["gyro_rate"][:, [0, 2, 3]])
