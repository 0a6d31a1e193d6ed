"""Differential-drag phasing: the kinematic attitude hold, the drag it selects, the law's
phases, its refusals, and the drag-phasing built-in against its goal (≤ 5 % spacing error)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import satform
from satform.attitude import quat_conjugate, quat_rotate
from satform.fsw.controllers.drag_phasing import orbit_phase
from satform.orbits import Elements, cartesian_to_elements, elements_to_cartesian
from satform.orbits.analysis import frame_to_inertial
from satform.orbits.relative import lvlh_matrix
from satform.scenario.build import make_frame, make_orbit
from satform.scenario.schema import ScenarioWarning

def _run(*overrides: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        return satform.simulate(satform.load_scenario("drag-phasing", list(overrides)))


@pytest.fixture(scope="module")
def two_days():
    return _run("duration_s=172800.0", "record_interval_s=21600.0")


def test_the_held_attitude_points_the_chosen_face_into_the_flow_and_turns_with_the_frame(two_days):
    """Recorded attitudes: the low-drag one points body x, the high-drag one body z, along each
    satellite's own velocity (to 1e-12; its own LVLH frame, not the reference's), and the body
    rate is the LVLH frame's (n about −y) in body axes: held, not integrated."""
    ds = two_days.dataset
    q, high = ds.attitude.values, ds.high_drag.values > 0.5
    assert high.any() and (~high).any()
    scenario = satform.load_scenario("drag-phasing")
    frame = make_frame(scenario, make_orbit(scenario))
    for k in range(1, len(ds.time)):  # from the first command on
        t = float(ds.time.values[k])
        r, v = frame_to_inertial(frame, t, ds.position.values[k], ds.velocity.values[k])
        along = lvlh_matrix(r, v)[..., :, 0] @ frame.to_inertial_matrix(t)  # own x axis, reference axes
        axis = np.where(high[k, :, None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
        np.testing.assert_allclose(quat_rotate(q[k], axis), along, atol=1e-12)
    n = np.sqrt(satform.frames.MU_EARTH / (satform.frames.R_EARTH + 475e3) ** 3)
    w = ds.angular_velocity.values[-1]
    np.testing.assert_allclose(w, quat_rotate(quat_conjugate(q[-1]), np.broadcast_to([0.0, -n, 0.0], w.shape)),
                               atol=1e-15)


FACES = ("[{normal=[1.0, 0.0, 0.0], area_m2=0.01}, {normal=[-1.0, 0.0, 0.0], area_m2=0.01}, "
         "{normal=[0.0, 1.0, 0.0], area_m2=0.03}, {normal=[0.0, -1.0, 0.0], area_m2=0.03}, "
         "{normal=[0.0, 0.0, 1.0], area_m2=0.1}, {normal=[0.0, 0.0, -1.0], area_m2=0.1}]")


def test_the_high_drag_attitude_loses_semi_major_axis_ten_times_faster():
    """A day in an atmosphere at rest (the flow then meets one face square on): the satellites
    flying a panel into the flow (0.1 m²) lose semi-major axis 10× faster than those flying an
    end (0.01 m²), to 1 %. (Co-rotating, the cross-track wind also meets a side: ≈ 9×.)"""
    ds = _run("duration_s=86400.0", "record_interval_s=21600.0",
              f"environment.forces=[{{type='two_body'}}, {{type='drag', co_rotating=false, faces={FACES}}}]").dataset
    scenario = satform.load_scenario("drag-phasing")
    frame = make_frame(scenario, make_orbit(scenario))
    high = ds.high_drag.values[1]
    a = []
    for k in (0, -1):
        r, v = frame_to_inertial(frame, float(ds.time.values[k]), ds.position.values[k], ds.velocity.values[k])
        a.append(cartesian_to_elements(r, v).a_m)
    decay = a[0] - a[1]
    assert np.all(decay > 0)
    ratio = decay[high > 0.5].mean() / decay[high < 0.5].mean()
    assert ratio == pytest.approx(10.0, rel=0.01), ratio


def test_orbit_phase_is_the_argument_of_latitude_and_the_mean_motion():
    oe = Elements(np.array([7000e3, 7100e3]), np.array([0.0, 0.01]), np.radians([97.0, 51.6]),
                  np.array([0.3, 2.0]), np.array([0.0, 1.0]), np.array([1.2, -2.5]))
    r, v = elements_to_cartesian(oe)
    u, n = orbit_phase(r, v, satform.frames.MU_EARTH)
    np.testing.assert_allclose(np.angle(np.exp(1j * (u - (oe.argp + oe.nu)))), 0.0, atol=1e-12)
    np.testing.assert_allclose(n, np.sqrt(satform.frames.MU_EARTH / oe.a_m ** 3), rtol=1e-12)


@pytest.mark.parametrize("overrides, message", [
    (["design_model.perturbations=[]"], "perturbations = \\[\"drag\"\\]"),
    (["environment.forces=[{type='two_body'}, {type='drag', area_m2=0.05}]"], "give its faces"),
    (["actuators={type='ideal'}"], "delivers no attitude"),
    (["controller.tolerance_deg=0.0"], "tolerance_deg"),
    (["controller.high_drag_attitude_quat=[0.0, 0.0, 0.0, 1.0]"], "must present more"),
    (["controller.high_drag_attitude_quat=[0.0, 0.0, 0.0, 0.0]"], "non-zero"),
    (["controller={type='none'}"], "commands none"),
    (["environment.torques=[{type='gravity_gradient'}]"], "held kinematically"),
])
def test_refusals_name_the_key(overrides, message):
    with pytest.raises(ValueError, match=message):
        _run("duration_s=3600.0", "record_interval_s=1800.0", *overrides)


@pytest.mark.slow
def test_drag_phasing_spreads_the_flock_to_equal_spacing():
    """150 days: every satellite reaches its slot (45° apart) and stays there; the largest gap
    error at the end is within the 5 % goal; the satellites fly both attitudes."""
    result = _run()
    m = result.summary["metrics"]
    assert m["phasing_time_days"] is not None and m["phasing_time_days"] < 150.0
    assert m["spacing_error_max_pct"] <= 5.0
    assert len(m["final_gaps_deg"]) == 8 and sum(m["final_gaps_deg"]) == pytest.approx(360.0)
    assert (result.dataset.high_drag.values > 0.5).any(axis=0).all()  # every one has switched


def test_the_report_and_the_figure_show_the_phasing(two_days, tmp_path):
    """The report gets the phase-error and attitude panels; the figure is drawn."""
    from satform.plots.relative_orbits import _fig_drag_phasing
    from satform.report.timeseries import timeseries_figures
    names = [n for n, _ in timeseries_figures(two_days.dataset, two_days.summary)]
    assert "phase-error" in names and "high-drag" in names
    _fig_drag_phasing(two_days.dataset).savefig(tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000
