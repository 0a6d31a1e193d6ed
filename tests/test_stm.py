"""State-transition matrices (satform.orbits.stm): Yamanaka–Ankersen against the exact relative
motion of two inertial Kepler solutions, against Clohessy–Wiltshire at e = 0, and as a flow;
the mean-ROE J2 propagation against a numerical J2 propagation through Brouwer mean elements;
the impulse matrix against finite differences of the mean ROE."""

from __future__ import annotations

import numpy as np
import pytest
from orbit_propagation import j2_propagate, mean_roe_of_pair

from satform.frames import R_EARTH
from satform.orbits import (ROE, Elements, cartesian_to_elements, elements_to_cartesian, inertial_to_lvlh,
                            lvlh_to_inertial, propagate_kepler)
from satform.orbits.design import deputy_state
from satform.orbits.feedback import rtn_axes
from satform.orbits.reference import KeplerOrbit
from satform.orbits.stm import (lvlh_to_rtn, roe_impulse_matrix, roe_propagate, roe_stm, rtn_to_lvlh,
                                yamanaka_ankersen_stm)


def _exact_relative(orbit: KeplerOrbit, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """LVLH positions (T, 3) of a deputy started at x0 (LVLH) by two inertial Kepler solutions."""
    r_c, v_c = orbit.inertial_state(0.0)
    deputy = cartesian_to_elements(*lvlh_to_inertial(r_c, v_c, x0[:3], x0[3:]))
    r_c, v_c = orbit.inertial_state(t)
    r_d, v_d = elements_to_cartesian(propagate_kepler(Elements(*(np.broadcast_to(x, t.shape) for x in deputy)), t))
    return inertial_to_lvlh(r_c, v_c, r_d, v_d)[0]


@pytest.mark.parametrize("a_m, e", [(8000e3, 0.1), (25000e3, 0.7)])
def test_yamanaka_ankersen_differs_from_the_exact_motion_as_the_square_of_the_separation(a_m, e):
    """One orbit: the STM's prediction against the nonlinear motion at 1 m and 10 m; the
    difference grows ×100 (the STM is exact to first order)."""
    orbit = KeplerOrbit(a_m, e, np.radians(30), np.radians(23), np.radians(40), np.radians(10))
    t = np.linspace(0.0, orbit.period_s, 13)
    errors = []
    for sep in (1.0, 10.0):
        x0 = sep * np.array([-1.0, 0.3, 0.2, 0.0, 1e-4, 3e-4])
        predicted = np.array([yamanaka_ankersen_stm(orbit, 0.0, tk) @ x0 for tk in t])[:, :3]
        errors.append(np.abs(predicted - _exact_relative(orbit, x0, t)).max())
    assert errors[0] < 2e-3 * 1.0  # ≪ the 1 m separation
    assert 95.0 < errors[1] / errors[0] < 105.0, errors


def test_yamanaka_ankersen_is_clohessy_wiltshire_on_a_circle():
    """e = 0: the closed-form CW solution (x along-track, z = −radial)."""
    orbit = KeplerOrbit(7000e3, 0.0, 0.5, 0.2, 0.0, 0.3)
    n, t = orbit.mean_motion, 2345.0
    x0 = np.array([3.0, -2.0, 1.5, 0.01, -0.002, 0.004])
    phi = yamanaka_ankersen_stm(orbit, 0.0, t)
    # CW in radial (R = −z), along-track (T = x), normal (N = −y)
    R0, T0, N0, dR0, dT0, dN0 = -x0[2], x0[0], -x0[1], -x0[5], x0[3], -x0[4]
    s, c = np.sin(n * t), np.cos(n * t)
    R = (4 - 3 * c) * R0 + s / n * dR0 + 2 / n * (1 - c) * dT0
    T = 6 * (s - n * t) * R0 + T0 - 2 / n * (1 - c) * dR0 + (4 * s - 3 * n * t) / n * dT0
    N = c * N0 + s / n * dN0
    np.testing.assert_allclose((phi @ x0)[:3], [T, -N, -R], rtol=1e-10, atol=1e-10)


def test_yamanaka_ankersen_is_a_flow():
    """Φ(t2, t0) = Φ(t2, t1) Φ(t1, t0) across several turns, and Φ(t0, t) Φ(t, t0) = I."""
    orbit = KeplerOrbit(12000e3, 0.4, 0.7, 0.1, 0.9, 2.5)
    t1, t2 = 1.3 * orbit.period_s, 3.7 * orbit.period_s
    np.testing.assert_allclose(yamanaka_ankersen_stm(orbit, 0.0, t2),
                               yamanaka_ankersen_stm(orbit, t1, t2) @ yamanaka_ankersen_stm(orbit, 0.0, t1),
                               rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(yamanaka_ankersen_stm(orbit, t2, 0.0) @ yamanaka_ankersen_stm(orbit, 0.0, t2),
                               np.eye(6), atol=1e-8)


A = R_EARTH + 650e3
CHIEF = Elements(np.float64(A), np.float64(0.001), np.radians(97.99), np.float64(0.3), np.float64(0.5),
                 np.float64(0.1))


def test_the_mean_roe_under_j2_match_a_numerical_j2_propagation_over_a_day():
    """A 100 m projected circular orbit with a 200 m along-track offset on CanX-4/5's orbit: one
    day of inertial J2 motion (DOP853), mean ROE through Brouwer; the secular theory predicts
    each ROE to ≤ 5 mm (× a), where J2 moved δe by 2.8 m — and the linear STM as well."""
    roe = ROE(0.0, 200 / A, 50 / A, 0.0, 0.0, 100 / A)
    r_c, v_c = elements_to_cartesian(CHIEF)
    r_d, v_d, _ = deputy_state(CHIEF, roe, j2_invariant=False)
    y = j2_propagate(np.array([np.r_[r_c, v_c], np.r_[r_d, v_d]]), np.array([0.0, 86400.0]))
    chief0, roe0 = mean_roe_of_pair(y[0])
    _, roe1 = mean_roe_of_pair(y[1])
    _, predicted = roe_propagate(chief0, ROE(*roe0), 86400.0)
    assert np.abs(roe1 - roe0).max() * A > 2.5  # J2 did move them
    assert np.abs(np.array(predicted) - roe1).max() * A < 5e-3
    assert np.abs(roe_stm(chief0, 86400.0) @ roe0 - roe1).max() * A < 5e-3


def test_the_linear_roe_stm_converges_as_the_square_of_the_roe():
    """Φ δα against the exact secular map at 100 m and 1 km: the difference grows ×100."""
    phi = roe_stm(CHIEF, 3 * 86400.0)
    direction = np.array([1e-6, 2e-5, 1e-5, -5e-6, 4e-6, 1.2e-5])
    diffs = [np.abs(phi @ (k * direction) - np.array(roe_propagate(CHIEF, ROE(*(k * direction)), 3 * 86400.0)[1])).max()
             for k in (1.0, 10.0)]
    assert 90 < diffs[1] / diffs[0] < 110, diffs


def test_the_impulse_matrix_is_the_change_of_the_mean_roe_per_delta_v():
    """A 1 mm/s impulse along R, T and N on a deputy 100 m away: the mean ROE change (Brouwer of
    the osculating states before and after) against Γ Δv, to 0.5 % of the change."""
    roe = ROE(0.0, 100 / A, 50 / A, 0.0, 0.0, 100 / A)
    r_c, v_c = elements_to_cartesian(CHIEF)
    r_d, v_d, _ = deputy_state(CHIEF, roe, j2_invariant=False)
    chief_mean, before = mean_roe_of_pair(np.array([np.r_[r_c, v_c], np.r_[r_d, v_d]]))
    gamma = roe_impulse_matrix(chief_mean, ROE(*before))
    axes = rtn_axes(r_d, v_d)
    for k in range(3):
        dv = np.zeros(3)
        dv[k] = 1e-3
        _, after = mean_roe_of_pair(np.array([np.r_[r_c, v_c], np.r_[r_d, v_d + axes.T @ dv]]))
        change = after - before
        np.testing.assert_allclose(change, gamma @ dv, atol=5e-3 * np.abs(change).max())


def test_lvlh_and_rtn_axes_are_reordered_with_signs():
    v = np.array([1.0, 2.0, 3.0])  # LVLH: T = 1, −N = 2, −R = 3
    np.testing.assert_array_equal(lvlh_to_rtn(v), [-3.0, 1.0, -2.0])
    np.testing.assert_array_equal(rtn_to_lvlh(lvlh_to_rtn(v)), v)
