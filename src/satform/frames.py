"""Reference frames: inertial (Earth-centred), the LVLH frame of a circular orbit, Earth-fixed.

LVLH (DESIGN A.1, seed A §2 "O" frame, CCSDS): axis 1 along the orbital velocity, axis 3
toward the Earth's centre (nadir), axis 2 = −orbit normal. It rotates relative to inertial
space at ``[0, −n, 0]`` in its own axes (seed A eqs. 19–23; eq. 36 prints +n, a typo).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attitude import cross, rotation_about_axis

MU_EARTH = 3.986004418e14  # m³/s², seed A §6
R_EARTH = 6378.137e3  # m, WGS-84 equatorial radius
J2_EARTH = 1.08262668e-3
OMEGA_EARTH = 7.2921159e-5  # rad/s, Earth rotation rate (seed A rounds to 7.27e-5)

__all__ = [
    "MU_EARTH",
    "R_EARTH",
    "J2_EARTH",
    "OMEGA_EARTH",
    "CircularOrbit",
    "orbit_from_launch_site",
    "earth_fixed_matrix",
    "inertial_to_earth_fixed",
    "earth_fixed_to_inertial",
    "rotating_two_body_acceleration",
    "two_body_acceleration",
    "j2_acceleration",
    "InertialFrame",
    "LVLHFrame",
    "Frame",
]


@dataclass(frozen=True)
class CircularOrbit:
    """A circular Keplerian reference orbit.

    Parameters
    ----------
    radius_m : orbit radius (m), from the Earth's centre.
    inclination_rad, raan_rad : orientation of the orbit plane (rad).
    arg_latitude0_rad : argument of latitude of the reference point at t = 0 (rad).
    mu : gravitational parameter (m³/s²).
    """

    radius_m: float
    inclination_rad: float = 0.0
    raan_rad: float = 0.0
    arg_latitude0_rad: float = 0.0
    mu: float = MU_EARTH

    @property
    def mean_motion(self) -> float:
        """n = √(μ/r³) (rad/s)."""
        return float(np.sqrt(self.mu / self.radius_m**3))

    @property
    def speed(self) -> float:
        """√(μ/r) (m/s)."""
        return float(np.sqrt(self.mu / self.radius_m))

    @property
    def period_s(self) -> float:
        return 2.0 * np.pi / self.mean_motion

    @property
    def lvlh_rate(self) -> np.ndarray:
        """ω_OI in LVLH axes, ``[0, −n, 0]`` (rad/s)."""
        return np.array([0.0, -self.mean_motion, 0.0])

    # the reference-orbit protocol the frames use (shared with satform.orbits.KeplerOrbit)
    constant_rate = True  # (a class attribute, not a field)

    def radius_at(self, t_s) -> float:
        return self.radius_m

    def lvlh_rate_at(self, t_s) -> np.ndarray:
        return self.lvlh_rate

    def lvlh_rate_dot_at(self, t_s) -> np.ndarray:
        return np.zeros(3)

    def origin_velocity_lvlh(self, t_s) -> np.ndarray:
        """Inertial velocity of the reference point in LVLH axes, ``[v, 0, 0]`` (m/s)."""
        return np.array([self.speed, 0.0, 0.0])

    def _plane_matrix(self) -> np.ndarray:
        """Perifocal-like (node line, in-plane normal, orbit normal) axes in I."""
        return rotation_about_axis(3, self.raan_rad) @ rotation_about_axis(1, self.inclination_rad)

    def inertial_state(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) of the reference point in I, shapes (..., 3)."""
        u = self.arg_latitude0_rad + self.mean_motion * np.asarray(t_s, dtype=float)
        in_plane_r = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], axis=-1)
        in_plane_v = np.stack([-np.sin(u), np.cos(u), np.zeros_like(u)], axis=-1)
        P = self._plane_matrix()
        return self.radius_m * in_plane_r @ P.T, self.speed * in_plane_v @ P.T

    def lvlh_matrix(self, t_s: np.ndarray | float) -> np.ndarray:
        """``[T]^{IO}`` (..., 3, 3): maps LVLH coordinates to inertial ones (columns = O axes in I)."""
        r, v = self.inertial_state(t_s)
        e1 = v / np.linalg.norm(v, axis=-1, keepdims=True)
        e3 = -r / np.linalg.norm(r, axis=-1, keepdims=True)
        e2 = cross(e3, e1)
        return np.stack([e1, e2, e3], axis=-1)

    def lvlh_to_inertial(
        self, t_s: float, position_m: np.ndarray, velocity_m_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Relative LVLH state (..., 3) of a satellite → its absolute inertial state."""
        T = self.lvlh_matrix(t_s)
        r0, v0 = self.inertial_state(t_s)
        w = self.lvlh_rate
        r = r0 + position_m @ T.T
        v = v0 + (velocity_m_s + cross(w, position_m)) @ T.T
        return r, v

    def inertial_to_lvlh(
        self, t_s: float, r_m: np.ndarray, v_m_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Absolute inertial state (..., 3) → relative state in LVLH axes."""
        T = self.lvlh_matrix(t_s)
        r0, v0 = self.inertial_state(t_s)
        s = (np.asarray(r_m) - r0) @ T
        sdot = (np.asarray(v_m_s) - v0) @ T - cross(self.lvlh_rate, s)
        return s, sdot


def orbit_from_launch_site(
    radius_m: float,
    inclination_rad: float,
    latitude_rad: float,
    longitude_rad: float,
    greenwich_angle0_rad: float = 0.0,
    ascending: bool = True,
) -> CircularOrbit:
    """The circular orbit whose reference point starts above a launch latitude/longitude.

    Seed A §6 (eq. 38): the initial point is ``r [cos λ cos l, cos λ sin l, sin λ]`` in the
    Earth-fixed frame E, which is rotated from I by the Greenwich angle ``l_G0`` at t = 0.
    Requires ``|λ| ≤ min(i, 180° − i)`` (an orbit of inclination i reaches latitudes up to i,
    a retrograde one up to 180° − i).
    """
    max_latitude = min(inclination_rad, np.pi - inclination_rad)
    if abs(latitude_rad) > max_latitude + 1e-12 and not (
        inclination_rad == 0.0 and latitude_rad == 0.0
    ):
        raise ValueError(
            f"launch latitude {np.degrees(latitude_rad):.3f}° exceeds the inclination "
            f"{np.degrees(inclination_rad):.3f}° (highest latitude reached "
            f"{np.degrees(max_latitude):.3f}°): no such orbit passes over the site"
        )
    right_ascension = longitude_rad + greenwich_angle0_rad
    if inclination_rad == 0.0:
        return CircularOrbit(radius_m, 0.0, 0.0, right_ascension)
    u = np.arcsin(np.clip(np.sin(latitude_rad) / np.sin(inclination_rad), -1.0, 1.0))
    if not ascending:
        u = np.pi - u
    raan = right_ascension - np.arctan2(np.cos(inclination_rad) * np.sin(u), np.cos(u))
    return CircularOrbit(radius_m, inclination_rad, float(raan), float(u))


def earth_fixed_matrix(t_s: float, greenwich_angle0_rad: float = 0.0, omega_earth: float = OMEGA_EARTH) -> np.ndarray:
    """``[T]^{IE}`` (3, 3): Earth-fixed coordinates → inertial, Greenwich angle l_G0 + ω_e t (eq. 18)."""
    return rotation_about_axis(3, greenwich_angle0_rad + omega_earth * t_s)


def inertial_to_earth_fixed(
    t_s: float, r_m: np.ndarray, v_m_s: np.ndarray, greenwich_angle0_rad: float = 0.0,
    omega_earth: float = OMEGA_EARTH,
) -> tuple[np.ndarray, np.ndarray]:
    """Inertial state → Earth-fixed position and velocity seen in E (seed A eqs. 39–41)."""
    T = earth_fixed_matrix(t_s, greenwich_angle0_rad, omega_earth)
    r_e = np.asarray(r_m) @ T
    w = np.array([0.0, 0.0, omega_earth])
    v_e = np.asarray(v_m_s) @ T - cross(w, r_e)
    return r_e, v_e


def earth_fixed_to_inertial(
    t_s: float, r_e: np.ndarray, v_e: np.ndarray, greenwich_angle0_rad: float = 0.0,
    omega_earth: float = OMEGA_EARTH,
) -> tuple[np.ndarray, np.ndarray]:
    """Earth-fixed state → inertial state."""
    T = earth_fixed_matrix(t_s, greenwich_angle0_rad, omega_earth)
    w = np.array([0.0, 0.0, omega_earth])
    return np.asarray(r_e) @ T.T, (np.asarray(v_e) + cross(w, r_e)) @ T.T


def two_body_acceleration(r_m: np.ndarray, mu: float = MU_EARTH) -> np.ndarray:
    """Point-mass gravity ``g(r) = −μ r / |r|³`` (..., 3), m/s²."""
    r = np.asarray(r_m, dtype=float)
    rn = np.linalg.norm(r, axis=-1, keepdims=True)
    # |r|³ as products, not rn**3: numpy's array power is SIMD-dispatched (AVX-512's differs from
    # libm in the last bit on some inputs), products round the same on every CPU and in numba.
    return -mu * r / (rn * rn * rn)


def j2_acceleration(r_inertial_m: np.ndarray, mu: float = MU_EARTH, j2: float = J2_EARTH,
                    r_eq: float = R_EARTH) -> np.ndarray:
    """J2 perturbing acceleration (..., 3) in inertial axes (Earth's pole along axis 3), m/s²."""
    r = np.asarray(r_inertial_m, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn2 = x * x + y * y + z * z
    rn = np.sqrt(rn2)
    k = -1.5 * j2 * mu * r_eq**2 / rn**5
    zr2 = 5.0 * z * z / rn2
    return np.stack([k * x * (1 - zr2), k * y * (1 - zr2), k * z * (3 - zr2)], axis=-1)


def rotating_two_body_acceleration(
    r_e: np.ndarray, v_e: np.ndarray, mu: float = MU_EARTH, omega_earth: float = OMEGA_EARTH
) -> np.ndarray:
    """Two-body motion seen in the Earth-fixed frame (seed A eq. 35, adopted exact form):
    ``r̈ = −μ r/|r|³ − 2 ω_e × ṙ − ω_e × (ω_e × r)``."""
    w = np.array([0.0, 0.0, omega_earth])
    return two_body_acceleration(r_e, mu) - 2.0 * cross(w, v_e) - cross(w, cross(w, r_e))


# --------------------------------------------------------------------------- frames as objects
@dataclass(frozen=True)
class InertialFrame:
    """Non-rotating axes (the inertial axes), in which the satellites' states are kept.

    Parameters
    ----------
    orbit : the reference orbit, or None (deep space: no Earth anywhere).
    origin : "reference" — the origin is the reference point of ``orbit`` (positions are
        relative to it; with no orbit, a fixed point in deep space); "earth" — the Earth's
        centre (Earth-centred inertial: positions are absolute, and the translation needs a
        gravity force component to orbit at all).

    The frame does not rotate: its rate is None and it adds no apparent acceleration.
    """

    orbit: CircularOrbit | None = None
    origin: str = "reference"
    name: str = "inertial"

    def __post_init__(self) -> None:
        if self.origin not in ("reference", "earth"):
            raise ValueError(f"origin must be 'reference' or 'earth', got {self.origin!r}")

    @property
    def rate(self) -> None:
        """ω of the frame relative to inertial space, its own axes: None (it does not rotate)."""
        return None

    rotating = False

    def rate_at(self, t_s: float) -> None:
        return None

    @property
    def has_earth(self) -> bool:
        """Whether the Earth's position in this frame is known (an orbit, or the Earth at the origin)."""
        return self.orbit is not None or self.origin == "earth"

    def origin_from_earth(self, t_s: float) -> np.ndarray | None:
        """Position (m) of the origin from the Earth's centre, frame axes (3,); None when the
        origin is the Earth's centre."""
        if self.origin == "earth":
            return None
        self._need_orbit("the Earth's position")
        return self.orbit.inertial_state(t_s)[0]

    def earth_position(self, t_s: float, position_m: np.ndarray) -> np.ndarray:
        """Position (m) of each satellite from the Earth's centre, frame axes (..., N, 3)."""
        if self.origin == "earth":
            return np.asarray(position_m, dtype=float)
        return position_m + self.origin_from_earth(t_s)

    def origin_velocity(self, t_s: float) -> np.ndarray | None:
        """Inertial velocity (m/s) of the origin, frame axes (3,); None for the Earth's centre."""
        if self.origin == "earth":
            return None
        self._need_orbit("the origin's velocity")
        return self.orbit.inertial_state(t_s)[1]

    def to_inertial_matrix(self, t_s: float) -> np.ndarray:
        """``[T]^{IF}`` (3, 3): frame coordinates → inertial ones (the identity here)."""
        return np.eye(3)

    def kinematic_acceleration(self, specific: np.ndarray | None, position_m: np.ndarray,
                               velocity_m_s: np.ndarray, t_s: float = 0.0) -> np.ndarray | None:
        """The acceleration seen in the frame from the specific forces on the satellites
        (already relative to the origin's own acceleration): unchanged in non-rotating axes."""
        return specific

    def _need_orbit(self, what: str) -> None:
        if self.orbit is None:
            raise ValueError(f"orbit: {what} needs a reference orbit ([orbit] table)")


@dataclass(frozen=True)
class LVLHFrame:
    """The LVLH frame of a reference orbit (DESIGN A.1, seed A's O frame): circular
    (:class:`CircularOrbit`) or elliptic (:class:`satform.orbits.KeplerOrbit`).

    Axis 3 toward the Earth's centre (nadir), axis 2 = −orbit normal, axis 1 = axis 2 × axis 3
    (along the velocity on a circular orbit); origin at the reference point. It rotates at
    ω = ``[0, −ḟ, 0]`` in its own axes (``[0, −n, 0]`` on a circular orbit, seed A eqs. 19–23), so
    an observer in it sees the Coriolis, centripetal and (on an ellipse, where ω̇ ≠ 0) Euler
    accelerations.
    """

    orbit: object
    name: str = "lvlh"

    rotating = True

    @property
    def rate(self) -> np.ndarray:
        """ω_OI in LVLH axes (rad/s) of a constant-rate (circular) frame; see :meth:`rate_at`."""
        if not getattr(self.orbit, "constant_rate", False):
            raise ValueError("the LVLH frame of an elliptic orbit turns at a varying rate: use rate_at(t)")
        return self.orbit.lvlh_rate

    def rate_at(self, t_s: float) -> np.ndarray:
        """ω_OI in LVLH axes at t (rad/s)."""
        return self.orbit.lvlh_rate_at(t_s)

    @property
    def has_earth(self) -> bool:
        return True

    def origin_from_earth(self, t_s: float) -> np.ndarray:
        """The reference point from the Earth's centre in LVLH axes: ``[0, 0, −r(t)]`` (m)."""
        return np.array([0.0, 0.0, -float(self.orbit.radius_at(t_s))])

    def earth_position(self, t_s: float, position_m: np.ndarray) -> np.ndarray:
        """Position (m) of each satellite from the Earth's centre, LVLH axes (..., N, 3)."""
        r = np.array(position_m, dtype=float)
        r[..., 2] -= float(self.orbit.radius_at(t_s))
        return r

    def origin_velocity(self, t_s: float) -> np.ndarray:
        """Inertial velocity of the reference point in LVLH axes (m/s): ``[v, 0, 0]`` on a
        circular orbit, ``[h/r, 0, −ṙ]`` on an ellipse."""
        return self.orbit.origin_velocity_lvlh(t_s)

    def to_inertial_matrix(self, t_s: float) -> np.ndarray:
        """``[T]^{IO}`` (3, 3): LVLH coordinates → inertial ones."""
        return self.orbit.lvlh_matrix(t_s)

    def kinematic_acceleration(self, specific: np.ndarray | None, position_m: np.ndarray,
                               velocity_m_s: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """``specific − 2 ω × ṡ − ω × (ω × s) − ω̇ × s``: the relative acceleration seen in the
        rotating frame (seed A §6) from the specific forces relative to the reference point's own."""
        w = self.orbit.lvlh_rate_at(t_s)
        coriolis = 2.0 * cross(w, velocity_m_s)
        centripetal = cross(w, cross(w, position_m))
        acc = -coriolis - centripetal if specific is None else specific - coriolis - centripetal  # the order of 0.1
        if not getattr(self.orbit, "constant_rate", False):
            acc = acc - cross(self.orbit.lvlh_rate_dot_at(t_s), position_m)
        origin = getattr(self.orbit, "origin_perturbation_lvlh", None)  # a propagated chief's own J2
        if origin is not None:
            acc = acc - origin(t_s)
        return acc


Frame = InertialFrame | LVLHFrame
