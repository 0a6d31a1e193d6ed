"""Formation design: J2 secular rates, J2-invariant initial conditions, passive-safety E/I
separation and the relative-orbit geometries by name, in quasi-nonsingular ROE.

**Secular J2 rates** of mean elements (p = a(1 − e²), η = √(1 − e²), n = √(μ/a³),
k = (3/2) J₂ (R_e/p)² n): Ω̇ = −k cos i, ω̇ = (k/2)(5 cos² i − 1), Ṁ = n + (k/2) η (3 cos² i − 1).

**J2-invariant along-track condition** (after Schaub & Alfriend 2001): the deputy's mean
semi-major axis is chosen so that its mean δλ does not drift, u̇_d + Ω̇_d cos i_c = u̇_c + Ω̇_c cos i_c
(u = ω + M), given its mean e and i; ``match = "latitude"`` matches u̇ alone (Schaub and Alfriend's
argument-of-latitude rate). For a 100 m formation the δa this gives is of the size of the
osculating–mean difference, so it is solved on mean elements and mapped to osculating ones
(Brouwer–Lyddane) before the deputy's state is made.

**Geometries** (ROE over the chief's a): an along-track orbit (δλ = d/a, the rest zero); a
projected circular orbit of radius ρ (circular in the along-track/cross-track plane: |δe| = ρ/(2a),
|δi| = ρ/a, δi ⊥ δe); and an E/I-separated orbit (δe ∥ δi: the radial and cross-track motions are
never zero together, the passive safety of PRISMA and TanDEM-X).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.optimize import brentq

from ..frames import J2_EARTH, MU_EARTH, R_EARTH
from .elements import Elements, _as_elements, elements_to_cartesian, mean_motion
from .mean_elements import osculating_from_mean, osculating_to_mean
from .relative import ROE, elements_from_roe

__all__ = ["j2_secular_rates", "j2_invariant_deputy", "along_track_orbit", "projected_circular_orbit",
           "ei_separated_orbit", "deputy_state", "relative_orbit_roe"]


def j2_secular_rates(mean: Elements, j2: float = J2_EARTH, r_e: float = R_EARTH,
                     mu: float = MU_EARTH) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ω̇, ω̇, Ṁ) in rad/s of mean elements (module docstring)."""
    oe = _as_elements(mean)
    if np.any((oe.e < 0) | (oe.e >= 1)) or np.any(oe.a_m <= 0):
        raise ValueError("mean: J2 secular rates are for ellipses (a_m > 0, 0 ≤ e < 1)")
    eta2 = 1.0 - oe.e ** 2
    p = oe.a_m * eta2
    n = mean_motion(oe.a_m, mu)
    k = 1.5 * j2 * (r_e / p) ** 2 * n
    c2 = np.cos(oe.i) ** 2
    return -k * np.cos(oe.i), 0.5 * k * (5 * c2 - 1), n + 0.5 * k * np.sqrt(eta2) * (3 * c2 - 1)


def _drift_rate(chief: Elements, deputy: Elements, match: str, **kw) -> float:
    """The mean δλ rate (rad/s) of the deputy relative to the chief (or the δu rate)."""
    Oc, wc, Mc = j2_secular_rates(chief, **kw)
    Od, wd, Md = j2_secular_rates(deputy, **kw)
    node = (Od - Oc) * np.cos(chief.i) if match == "along_track" else 0.0
    return float((Md + wd) - (Mc + wc) + node)


def j2_invariant_deputy(chief_mean: Elements, roe: ROE, *, match: Literal["along_track", "latitude"] = "along_track",
                        j2: float = J2_EARTH, r_e: float = R_EARTH, mu: float = MU_EARTH) -> Elements:
    """The deputy's mean elements for the mean ROE ``roe`` about the chief's mean elements, its
    δa replaced by the one that stops the mean along-track drift under J2 (module docstring)."""
    chief = _as_elements(chief_mean)
    deputy = elements_from_roe(chief, roe)
    kw = {"j2": j2, "r_e": r_e, "mu": mu}

    def rate(a_m: float) -> float:
        return _drift_rate(chief, deputy._replace(a_m=np.float64(a_m)), match, **kw)
    a_c = float(chief.a_m)
    lo, hi = a_c * (1 - 1e-3), a_c * (1 + 1e-3)
    if rate(lo) * rate(hi) > 0:
        raise ValueError("roe: no semi-major axis within 0.1 % of the chief's stops this deputy's drift "
                         "(its e or i differ too much from the chief's)")
    a_d = brentq(rate, lo, hi, xtol=1e-9, rtol=1e-15)
    return deputy._replace(a_m=np.float64(a_d))


def along_track_orbit(chief: Elements, separation_m: float) -> ROE:
    """ROE of a deputy ``separation_m`` ahead of the chief (negative: behind) on the same orbit."""
    dl = np.asarray(separation_m, dtype=float) / np.asarray(chief.a_m, dtype=float)
    z = np.zeros_like(dl)
    return ROE(z, dl, z, z, z, z)


def projected_circular_orbit(chief: Elements, radius_m: float, phase_rad: float = 0.0) -> ROE:
    """ROE of a projected circular orbit (radius ``radius_m`` in the along-track/cross-track
    plane), δe at angle ``phase_rad`` and δi a quarter turn ahead of it."""
    a = np.asarray(chief.a_m, dtype=float)
    de, di = radius_m / (2 * a), radius_m / a
    z = np.zeros_like(de)
    return ROE(z, z, de * np.cos(phase_rad), de * np.sin(phase_rad),
               di * np.cos(phase_rad + np.pi / 2), di * np.sin(phase_rad + np.pi / 2))


def ei_separated_orbit(chief: Elements, radial_m: float, cross_track_m: float, phase_rad: float = np.pi / 2,
                       along_track_m: float = 0.0) -> ROE:
    """ROE with parallel relative eccentricity and inclination vectors (E/I separation): radial
    amplitude ``radial_m`` (a|δe|), cross-track ``cross_track_m`` (a|δi|), the vectors along
    ``phase_rad``; an along-track offset."""
    a = np.asarray(chief.a_m, dtype=float)
    c, s = np.cos(phase_rad), np.sin(phase_rad)
    return ROE(np.zeros_like(a), along_track_m / a, radial_m / a * c, radial_m / a * s,
               cross_track_m / a * c, cross_track_m / a * s)


def deputy_state(chief_osculating: Elements, roe: ROE, *, j2_invariant: bool = True,
                 j2: float = J2_EARTH, r_e: float = R_EARTH, mu: float = MU_EARTH):
    """The deputy's inertial state (m, m/s) for mean ROE ``roe`` about the chief's osculating
    elements: through the chief's mean elements, the deputy's mean ones (J2-invariant δa when
    ``j2_invariant``), then the deputy's osculating ones (the chief's osculating → mean map
    inverted, so that both satellites' mean elements come from one map). Returns (r, v) and its osculating elements."""
    chief_mean = osculating_to_mean(chief_osculating, j2, r_e)
    if j2_invariant:
        deputy_mean = j2_invariant_deputy(chief_mean, roe, j2=j2, r_e=r_e, mu=mu)
    else:
        deputy_mean = elements_from_roe(chief_mean, roe)
    deputy = osculating_from_mean(deputy_mean, j2, r_e)  # the chief's map inverted exactly
    r, v = elements_to_cartesian(deputy, mu)
    return r, v, deputy



def relative_orbit_roe(spec, chief: Elements, *, mean: bool = False, j2: float = J2_EARTH,
                       mu: float = MU_EARTH) -> np.ndarray:
    """The ROE (6,) a relative-orbit spec gives (``roe``, or a ``geometry`` with its sizes, the
    keys of ``satellites.N.relative_orbit``) about the chief's elements. With ``mean`` (the chief's
    mean elements) and the spec's ``j2_invariant``, δa is the J2-invariant one."""
    phase = np.radians(spec.phase_deg or 0.0)
    if spec.roe is not None:
        roe = ROE(*spec.roe)
    elif spec.geometry == "along_track":
        roe = along_track_orbit(chief, spec.separation_m)
    elif spec.geometry == "projected_circular":
        roe = projected_circular_orbit(chief, spec.radius_m, phase)
    else:
        roe = ei_separated_orbit(chief, spec.radial_m, spec.cross_track_m,
                                 np.radians(90.0 if spec.phase_deg is None else spec.phase_deg),
                                 spec.along_track_m or 0.0)
    roe = np.array(roe, dtype=float)
    if mean and spec.j2_invariant:
        deputy = j2_invariant_deputy(chief, ROE(*roe), j2=j2, mu=mu)
        roe[0] = float(deputy.a_m / chief.a_m - 1.0)
    return roe
