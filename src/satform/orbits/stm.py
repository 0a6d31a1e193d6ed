"""State-transition matrices of relative motion: Yamanaka–Ankersen about an ellipse, and the
mean relative orbit elements under J2, with the impulsive control matrix that goes with them.

**Yamanaka–Ankersen** (J. Guidance 25(1), 2002) solves the Tschauner–Hempel equations (the
linear relative motion about an elliptic Keplerian orbit) in closed form. Its LVLH frame is
satform's (DESIGN A.1: x along-track, y = −orbit normal, z = −radial), and the velocity is the
derivative in that rotating frame. With ρ = 1 + e cos f, k² = h/p² and the transformed
coordinates x̃ = ρ x, x̃' = −e sin f · x + ẋ/(k² ρ) (′ = d/df), the in-plane motion is

    x̃'' = 2 z̃',   z̃'' = 3 z̃/ρ − 2 x̃'            (Tschauner–Hempel)

whose fundamental matrix (columns: the four independent solutions; s = ρ sin f, c = ρ cos f,
s' = cos f + e cos 2f, c' = −(sin f + e sin 2f), J = k² (t − t₀) = ∫ df/ρ²) is

    x̃  = [1, −c(1 + 1/ρ),  s(1 + 1/ρ),  3ρ² J]
    z̃  = [0,  s,           c,           2 − 3 e s J]
    x̃' = [0,  2 s,         2 c − e,     3 (1 − 2 e s J)]
    z̃' = [0,  s',          c',          −3 e (s' J + s/ρ²)],

and the out-of-plane ỹ'' + ỹ = 0 turns by f − f₀. Φ(t, t₀) = T(t)⁻¹ Ψ(f) Ψ(f₀)⁻¹ T(t₀) with T the
change to transformed variables; Ψ(f₀) is inverted numerically (its determinant is 1 − e²).

**Mean ROE under J2** (quasi-nonsingular, D'Amico): the secular J2 theory moves the mean
elements a, e, i not at all and Ω, ω, M at the constant rates of
:func:`satform.orbits.design.j2_secular_rates`; :func:`roe_propagate` maps mean ROE through that
theory exactly (chief and deputy propagated, the ROE formed again), and :func:`roe_stm` is its
Jacobian (central differences of that analytic map; for e ≈ 0 it is Koenig, Guffanti and
D'Amico's (2017) J2 STM). :func:`roe_impulse_matrix` is Γ, the change of the ROE per
impulsive Δv (m/s, RTN axes) at the deputy's mean elements: the Gauss variational equations of the ROE
(:func:`satform.orbits.feedback.gauss_matrix`, regular at e = 0; for a near-circular chief
δa: 2Δv_T/(na), δλ: −2Δv_R/(na), δe: (sin u, −cos u)Δv_R/(na) + 2(cos u, sin u)Δv_T/(na),
δi: (cos u, sin u)Δv_N/(na)).
"""

from __future__ import annotations

import numpy as np

from ..frames import J2_EARTH, MU_EARTH, R_EARTH
from .design import j2_secular_rates
from .feedback import gauss_matrix
from .elements import Elements, _as_elements, mean_from_true, true_from_mean
from .relative import ROE, elements_from_roe, roe_from_elements

__all__ = ["yamanaka_ankersen_stm", "roe_propagate", "roe_stm", "roe_impulse_matrix", "lvlh_to_rtn", "rtn_to_lvlh"]

# satform's LVLH axes (x = T, y = −N, z = −R) from RTN ones: lvlh = RTN_TO_LVLH @ rtn
RTN_TO_LVLH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def lvlh_to_rtn(v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) from LVLH axes to RTN ones."""
    return np.asarray(v, dtype=float) @ RTN_TO_LVLH


def rtn_to_lvlh(v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) from RTN axes to LVLH ones."""
    return np.asarray(v, dtype=float) @ RTN_TO_LVLH.T


# ============================================================================ Yamanaka–Ankersen
def _fundamental(f: float, e: float, J: float) -> np.ndarray:
    """Ψ(f) (4, 4): the in-plane solutions [x̃, z̃, x̃', z̃'] (module docstring)."""
    rho = 1 + e * np.cos(f)
    s, c = rho * np.sin(f), rho * np.cos(f)
    ds, dc = np.cos(f) + e * np.cos(2 * f), -(np.sin(f) + e * np.sin(2 * f))
    return np.array([
        [1.0, -c * (1 + 1 / rho), s * (1 + 1 / rho), 3 * rho ** 2 * J],
        [0.0, s, c, 2 - 3 * e * s * J],
        [0.0, 2 * s, 2 * c - e, 3 * (1 - 2 * e * s * J)],
        [0.0, ds, dc, -3 * e * (ds * J + s / rho ** 2)],
    ])


def _to_transformed(f: float, e: float, k2: float) -> np.ndarray:
    """T (6, 6): [x, y, z, ẋ, ẏ, ż] → [x̃, ỹ, z̃, x̃', ỹ', z̃']."""
    rho = 1 + e * np.cos(f)
    T = np.zeros((6, 6))
    T[:3, :3] = rho * np.eye(3)
    T[3:, :3] = -e * np.sin(f) * np.eye(3)
    T[3:, 3:] = np.eye(3) / (k2 * rho)
    return T


def _unwrapped_true_anomaly(orbit, t_s: float) -> float:
    """f at t (rad), counting whole turns (continuous in t)."""
    e = float(orbit.eccentricity)
    M = float(mean_from_true(orbit.true_anomaly0_rad, e)) + orbit.mean_motion * float(t_s)
    turns = np.floor(M / (2 * np.pi))
    return float(np.mod(true_from_mean(M - 2 * np.pi * turns, e), 2 * np.pi) + 2 * np.pi * turns)


def yamanaka_ankersen_stm(orbit, t0_s: float, t_s: float) -> np.ndarray:
    """Φ(t, t₀) (6, 6) of the linear relative state [position (m), velocity (m/s)] in the LVLH
    frame of an elliptic Keplerian ``orbit`` (a :class:`~satform.orbits.reference.KeplerOrbit`,
    0 ≤ e < 1), from t₀ to t (s; either order)."""
    e = float(orbit.eccentricity)
    p = orbit.semi_major_axis_m * (1 - e ** 2)
    k2 = orbit.angular_momentum / p ** 2
    f0, f = _unwrapped_true_anomaly(orbit, t0_s), _unwrapped_true_anomaly(orbit, t_s)
    J = k2 * (t_s - t0_s)
    in_plane = _fundamental(f, e, J) @ np.linalg.inv(_fundamental(f0, e, 0.0))
    d = f - f0
    out = np.array([[np.cos(d), np.sin(d)], [-np.sin(d), np.cos(d)]])
    P = np.zeros((6, 6))  # in [x̃, ỹ, z̃, x̃', ỹ', z̃'] order
    ip, op = [0, 2, 3, 5], [1, 4]
    P[np.ix_(ip, ip)] = in_plane
    P[np.ix_(op, op)] = out
    return np.linalg.solve(_to_transformed(f, e, k2), P @ _to_transformed(f0, e, k2))


# ============================================================================ mean ROE under J2
def _secular(mean: Elements, dt_s: float, j2: float, r_e: float, mu: float) -> Elements:
    """Mean elements after dt under the secular J2 theory."""
    raan_dot, argp_dot, m_dot = j2_secular_rates(mean, j2, r_e, mu)
    M = mean_from_true(mean.nu, mean.e) + m_dot * dt_s
    return mean._replace(raan=mean.raan + raan_dot * dt_s, argp=mean.argp + argp_dot * dt_s,
                         nu=true_from_mean(M, mean.e))


def roe_propagate(chief_mean: Elements, roe: ROE, dt_s: float, *, j2: float = J2_EARTH, r_e: float = R_EARTH,
                  mu: float = MU_EARTH) -> tuple[Elements, ROE]:
    """The chief's mean elements and the mean ROE after dt (s) under secular J2 (exact for that
    theory: no linearisation)."""
    chief = _as_elements(chief_mean)
    deputy = elements_from_roe(chief, ROE(*roe))
    later = _secular(chief, dt_s, j2, r_e, mu)
    return later, roe_from_elements(later, _secular(deputy, dt_s, j2, r_e, mu))


def roe_stm(chief_mean: Elements, dt_s: float, *, roe: ROE | None = None, j2: float = J2_EARTH,
            r_e: float = R_EARTH, mu: float = MU_EARTH) -> np.ndarray:
    """Φ (6, 6) of mean ROE over dt (s) under secular J2, about the ROE ``roe`` (zero: the
    linear STM), by central differences of :func:`roe_propagate`."""
    base = np.zeros(6) if roe is None else np.asarray(roe, dtype=float)
    h = 1e-7
    phi = np.zeros((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        hi = np.array(roe_propagate(chief_mean, ROE(*(base + d)), dt_s, j2=j2, r_e=r_e, mu=mu)[1])
        lo = np.array(roe_propagate(chief_mean, ROE(*(base - d)), dt_s, j2=j2, r_e=r_e, mu=mu)[1])
        phi[:, k] = (hi - lo) / (2 * h)
    return phi


def roe_impulse_matrix(chief_mean: Elements, roe: ROE, mu: float = MU_EARTH) -> np.ndarray:
    """Γ (6, 3): the change of the mean ROE per impulsive Δv (m/s) in the deputy's RTN axes, at
    the deputy's mean elements (chief's mean elements + ``roe``)."""
    chief = _as_elements(chief_mean)
    return gauss_matrix(elements_from_roe(chief, ROE(*roe)), "roe", chief_mean=chief, mu=mu)
