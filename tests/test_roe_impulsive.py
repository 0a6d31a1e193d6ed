"""Impulsive ROE control: the minimum-fuel plan flown through an independent J2 propagation,
its bounds; a propagated chief with its own drag; thruster pulses that end inside an
integrator step; the canx45-formations built-in against CanX-4/5's bar."""

from __future__ import annotations

import textwrap
import warnings

import numpy as np
import pytest
from orbit_propagation import j2_propagate, mean_roe_of_pair

import satform
from satform.frames import R_EARTH
from satform.orbits import ROE, Elements, elements_to_cartesian, mean_motion, osculating_to_mean
from satform.orbits.design import deputy_state
from satform.orbits.feedback import rtn_axes
from satform.orbits.impulsive import plan_impulses
from satform.scenario.schema import ScenarioWarning

A = R_EARTH + 650e3
CHIEF = Elements(np.float64(A), np.float64(0.001), np.radians(97.99), np.float64(0.3), np.float64(0.5),
                 np.float64(0.1))
ORBIT_S = 2 * np.pi / float(mean_motion(A))


def test_a_reconfiguration_plan_flown_through_a_j2_propagation_lands_on_its_target():
    """1000 m along-track orbit → 100 m projected circular orbit in two orbits, 16 burn slots,
    each ≤ 5 cm/s per axis: the impulses applied to a DOP853 J2 propagation; the mean ROE
    at the end are within 1 m (× a) of the target — 0.1 % of the change — and lifting the
    bound never costs fuel (Σ|Δv|: the plan is the L1 optimum)."""
    roe0 = np.array([0.0, -1000 / A, 0.0, 0.0, 0.0, 0.0])
    target = np.array([0.0, 0.0, 50 / A, 0.0, 0.0, 100 / A])
    chief_mean = osculating_to_mean(CHIEF)
    times = np.linspace(0.0, 2 * ORBIT_S, 17)[:-1]
    plan = plan_impulses(chief_mean, roe0, target, times, 2 * ORBIT_S, max_dv_m_s=0.05)
    assert plan.reached and np.abs(plan.dv_rtn_m_s).max() <= 0.05 + 1e-12
    r_c, v_c = elements_to_cartesian(CHIEF)
    r_d, v_d, _ = deputy_state(CHIEF, ROE(*roe0), j2_invariant=False)
    y, t = np.array([np.r_[r_c, v_c], np.r_[r_d, v_d]]), 0.0
    for tk, dv in zip(plan.times_s, plan.dv_rtn_m_s):
        if tk > t:
            y, t = j2_propagate(y, np.array([0.0, tk - t]))[-1], tk
        y[1, 3:] += rtn_axes(y[1, :3], y[1, 3:]).T @ dv
    y = j2_propagate(y, np.array([0.0, 2 * ORBIT_S - t]))[-1]
    assert np.abs(mean_roe_of_pair(y)[1] - target).max() * A < 1.0
    unbounded = plan_impulses(chief_mean, roe0, target, times, 2 * ORBIT_S)  # the bound only costs fuel
    assert unbounded.reached and np.abs(unbounded.dv_rtn_m_s).sum() <= np.abs(plan.dv_rtn_m_s).sum() + 1e-12


def test_an_unreachable_target_gives_the_bounded_least_squares_plan():
    """A 1 km along-track change in half an orbit with 0.1 mm/s burns cannot be made: the plan
    says so, keeps within the bound and still moves toward the target."""
    roe0, target = np.zeros(6), np.array([0.0, 1000 / A, 0.0, 0.0, 0.0, 0.0])
    plan = plan_impulses(osculating_to_mean(CHIEF), roe0, target, np.linspace(0, ORBIT_S / 2, 4), ORBIT_S / 2,
                         max_dv_m_s=1e-4)
    assert not plan.reached
    assert np.abs(plan.dv_rtn_m_s).max() <= 1e-4 * (1 + 1e-9)
    assert np.abs(plan.predicted_final - target)[1] < np.abs(roe0 - target)[1]


def _j2_invariant(*extra: str, duration_s: float = 5880.0):
    base = [f"duration_s={duration_s}", "record_interval_s=1470.0",
            "environment={forces=[{type='two_body'}, {type='j2'}, {type='drag', area_m2=0.04}]}"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        return satform.simulate(satform.load_scenario("j2-invariant", base + list(extra))).dataset


def test_a_propagated_chief_with_its_own_drag_keeps_its_satellite_at_the_origin():
    """One orbit at 650 km with drag: with ``chief_satellite = 1`` satellite 1 stays at the
    frame's origin (the chief feels its drag); without, the J2-only reference leaves it behind."""
    with_drag = np.abs(_j2_invariant("orbit.chief_satellite=1").position.values[:, 0]).max()
    without = np.abs(_j2_invariant().position.values[:, 0]).max()
    assert with_drag < 1e-4, with_drag
    assert without > 0.3, without


@pytest.mark.parametrize("overrides, message", [
    (["orbit.propagated=false", "orbit.chief_satellite=1"], "orbit.chief_satellite: read only with propagated"),
    (["orbit.chief_satellite=1", "environment={forces=[{type='two_body'}, {type='j2'}]}"], "has none"),
    (["orbit.chief_satellite=4"], "not among the satellites"),
    (["orbit.chief_satellite=1", "environment={forces=[{type='two_body'}, {type='j2'}, {type='drag', "
      "faces=[{normal=[1.0, 0.0, 0.0], area_m2=0.04}]}]}"], "needs a fixed area"),
])
def test_chief_satellite_errors_name_the_key(overrides, message):
    with pytest.raises(ValueError, match=message):
        satform.simulate(satform.load_scenario("j2-invariant", ["duration_s=3600.0", "record_interval_s=1800.0"]
                                               + overrides))


def test_a_thruster_pulse_that_ends_inside_an_integrator_step_is_integrated_exactly(tmp_path):
    """A 0.12 s pulse of one 10 mN nozzle in a 10 s RK4 step (deep space, no forces): the
    velocity gained is the pulse's impulse over the mass to round-off — the step is cut where
    the pulse ends (uncut, the whole step would see the thrust or none of it)."""
    (tmp_path / "push.py").write_text(textwrap.dedent('''
        import numpy as np
        from satform.components import Strict
        from satform.fsw.controllers.base import Controller
        from satform.fsw.signals import Command, attitude_quaternion

        class Push(Controller):
            needs = ("attitude",)
            commands = ("force",)
            class Params(Strict):
                pass
            @classmethod
            def build(cls, params, context):
                return cls()
            def command(self, t, nav, reference, memory, link, signals):
                force = np.zeros_like(nav.angular_velocity)
                if t == 0.0:
                    force[..., 0] = 1.2e-4  # N over the 10 s cycle: a 0.12 s pulse at 10 mN
                return Command(force, None, attitude_quaternion(nav.attitude)), memory
    '''))
    (tmp_path / "scenario.toml").write_text(textwrap.dedent('''
        name = "pulse"
        duration_s = 30.0
        record_interval_s = 10.0
        [integrator]
        method = "rk4"
        step_s = 10.0
        [flight_software]
        period_s = 10.0
        [[sensors]]
        type = "ideal"
        [controller]
        type = "python"
        class = "push.py:Push"
        [actuators]
        type = "thrusters"
        layout = "canx45"
        [[satellites]]
        mass_kg = 6.5
        inertia_kg_m2 = [[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.05]]
        position_m = [0.0, 0.0, 0.0]
    '''))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        result = satform.simulate(satform.load_scenario(tmp_path / "scenario.toml"))
    v = result.dataset.velocity.values[-1, 0]
    np.testing.assert_allclose(v, [0.01 * 0.12 / 6.5, 0.0, 0.0], rtol=1e-12, atol=1e-18)
    assert result.summary["metrics"]["delta_v_m_s"][0] == pytest.approx(0.01 * 0.12 / 6.5, rel=1e-12)


def test_a_short_formation_keeping_run_reports_its_error_and_manoeuvres(tmp_path):
    """An hour of the 1000 m along-track formation: the records, the per-formation metrics, the
    report panels and both figures."""
    from satform.plots.relative_orbits import _fig_delta_v_per_manoeuvre, _fig_relative_orbit_error
    from satform.report.timeseries import timeseries_figures
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        result = satform.simulate(satform.load_scenario("canx45-formations", [
            "duration_s=3600.0", "satellites.2.target_formations=[{start_s=0.0, geometry='along_track', "
            "separation_m=-1000.0, j2_invariant=true}]"]))
    ds, m = result.dataset, result.summary["metrics"]
    assert ds["relative_orbit_error"].shape == (len(ds.time), 2, 3)
    assert np.isnan(ds["relative_orbit_error"].values[:, 0]).all()  # the chief
    assert np.linalg.norm(ds["relative_orbit_error"].values[:, 1], axis=-1).max() < 5.0
    assert m["manoeuvres"][1] >= 1 and m["formation1_delta_v_m_s"][1] > 0.0
    assert m["formation1_error_rms_m"] == [None, None]  # an hour is inside the 2-orbit reconfiguration
    names = [n for n, _ in timeseries_figures(ds, result.summary)]
    assert {"relative-orbit-error", "commanded-delta-v", "mean-roe-e", "mean-roe-i"} <= set(names)
    for draw in (_fig_relative_orbit_error, _fig_delta_v_per_manoeuvre):
        draw(ds).savefig(tmp_path / "f.png")


@pytest.mark.slow
def test_canx45_formations_meets_canx45s_bar():
    """The built-in: four formations in sequence on a relative-GNSS EKF with J2 and differential
    drag; in every formation the control error (RMS and p95, after its reconfiguration) is under
    CanX-4/5's 1 m and the navigation under its 10 cm, with a few tens of cm/s of Δv in all."""
    result = satform.simulate(satform.load_scenario("canx45-formations"))
    m = result.summary["metrics"]
    for k in range(1, 5):
        assert m[f"formation{k}_error_rms_m"][1] < 1.0, (k, m[f"formation{k}_error_rms_m"])
        assert m[f"formation{k}_error_p95_m"][1] < 1.0, (k, m[f"formation{k}_error_p95_m"])
        assert 0.0 < m[f"formation{k}_delta_v_m_s"][1] < 0.5
    assert m["position_estimation_error_rms_m"] < 0.1
    assert m["formation1_error_rms_m"][0] is None  # the chief is not steered
    ds = result.dataset
    assert np.abs(ds.position.values[:, 0]).max() < 1e-3  # CanX-4 stays at the origin of its own frame
    assert m["thruster_pulses"][0] == 0 and m["thruster_pulses"][1] > 50
    commanded = sum(m[f"formation{k}_delta_v_m_s"][1] for k in range(1, 5))
    assert m["delta_v_m_s"][1] == pytest.approx(commanded, rel=0.05)  # flown vs commanded: min-pulse rounding


KEPLER_PAIR = ["orbit={altitude_m=650e3, inclination_deg=97.99}", "environment.forces=[{type='two_body'}]",
               "design_model.perturbations=[]",
               "satellites.2.relative_orbit={geometry='along_track', separation_m=-1000.0}"]


def test_without_j2_a_deputy_on_its_keplerian_target_spends_nothing():
    """Two-body only (no J2 anywhere): a deputy 1000 m behind on the chief's orbit is on its
    target, and the law — planning without J2, as its design model says — leaves it there
    (before, it planned with the Earth's J2 and spent 54 mm/s in three orbits)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        result = satform.simulate(satform.load_scenario("canx45-formations", KEPLER_PAIR + [
            "duration_s=11760.0", "satellites.2.target_formations=[{start_s=0.0, geometry='along_track', "
            "separation_m=-1000.0}]"]))
    error = np.linalg.norm(result.dataset["relative_orbit_error"].values[:, 1], axis=-1)
    assert error.max() < 0.2, error.max()  # navigation noise only
    assert result.summary["metrics"]["delta_v_m_s"][1] < 1e-3


@pytest.mark.parametrize("overrides, message", [
    (["controller.chief=2"], "orbit.chief_satellite = 1"),
    (["satellites.2.target_formations=[{start_s=0.0, geometry='along_track', separation_m=0.0}]"],
     "puts the deputy on the chief"),
    (KEPLER_PAIR + ["satellites.2.target_formations=[{start_s=0.0, geometry='along_track', separation_m=-1000.0, "
                    "j2_invariant=true}]"], "models no J2"),
    (["satellites.2.target_formations=[{start_s=0.0, roe=[0.0, -1000.0, 0.0, 0.0, 0.0, 0.0]}]"], "dimensionless"),
    (["orbit.chief_satellite=2"], "starts at the frame's origin"),
])
def test_roe_impulsive_refusals_name_the_key(overrides, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        with pytest.raises(ValueError, match=message):
            satform.simulate(satform.load_scenario("canx45-formations", ["duration_s=600.0"] + overrides))
