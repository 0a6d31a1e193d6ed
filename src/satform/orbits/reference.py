"""Reference orbits other than a circle: an elliptic Keplerian one, and a propagated chief.

:class:`KeplerOrbit` speaks the same protocol as :class:`satform.frames.CircularOrbit` (the
frames use either): the reference point's inertial state, the LVLH matrix and, as functions of
time, the LVLH frame's rate and its derivative (DESIGN A.1: ω = [0, −ḟ, 0], ω̇ = [0, −f̈, 0],
ḟ = h/r², f̈ = −2 ḟ ṙ / r), the point's distance from the Earth's centre and its velocity in LVLH
axes ([h/r, 0, −ṙ]: along-track and radial).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..frames import MU_EARTH
from .elements import Elements, elements_to_cartesian, mean_motion, propagate_kepler
from .relative import lvlh_matrix

__all__ = ["KeplerOrbit", "PropagatedChief", "ModelledChief"]


@dataclass(frozen=True)
class KeplerOrbit:
    """An elliptic reference orbit: semi-major axis (m), eccentricity (0 ≤ e < 1), inclination,
    RAAN, argument of perigee and the true anomaly at t = 0 (rad)."""

    semi_major_axis_m: float
    eccentricity: float
    inclination_rad: float = 0.0
    raan_rad: float = 0.0
    arg_perigee_rad: float = 0.0
    true_anomaly0_rad: float = 0.0
    mu: float = MU_EARTH

    constant_rate = False  # (a class attribute: the frame's rate varies along the ellipse)

    def __post_init__(self) -> None:
        if not 0.0 <= self.eccentricity < 1.0:
            raise ValueError(f"orbit.eccentricity: must be in [0, 1) for a reference orbit, got {self.eccentricity}")
        perigee = self.semi_major_axis_m * (1 - self.eccentricity)
        if perigee <= 0:
            raise ValueError("orbit.semi_major_axis_m: must be > 0")

    # ------------------------------------------------------------------ the reference point
    @property
    def elements(self) -> Elements:
        return Elements(self.semi_major_axis_m, self.eccentricity, self.inclination_rad, self.raan_rad,
                        self.arg_perigee_rad, self.true_anomaly0_rad)

    @property
    def mean_motion(self) -> float:
        return float(mean_motion(self.semi_major_axis_m, self.mu))

    @property
    def period_s(self) -> float:
        return 2.0 * np.pi / self.mean_motion

    @property
    def angular_momentum(self) -> float:
        """|h| = √(μ p) (m²/s)."""
        return float(np.sqrt(self.mu * self.semi_major_axis_m * (1 - self.eccentricity ** 2)))

    def true_anomaly(self, t_s) -> np.ndarray:
        if np.ndim(t_s) == 0:  # the frames ask for one instant several times per evaluation
            return _true_anomaly(self.elements, self.mu, float(t_s))
        return propagate_kepler(self.elements, t_s, self.mu).nu

    def inertial_state(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) of the reference point in I, (..., 3)."""
        return elements_to_cartesian(self.elements._replace(nu=self.true_anomaly(t_s)), self.mu)

    def lvlh_matrix(self, t_s) -> np.ndarray:
        """``[T]^{IO}`` (..., 3, 3): LVLH coordinates → inertial ones."""
        return lvlh_matrix(*self.inertial_state(t_s))

    def radius_at(self, t_s) -> np.ndarray:
        """r (m) of the reference point from the Earth's centre."""
        f = self.true_anomaly(t_s)
        p = self.semi_major_axis_m * (1 - self.eccentricity ** 2)
        return p / (1 + self.eccentricity * np.cos(f))

    def _rates(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r (m), ṙ (m/s), ḟ (rad/s) at t."""
        f = self.true_anomaly(t_s)
        h, e = self.angular_momentum, self.eccentricity
        r = h ** 2 / self.mu / (1 + e * np.cos(f))
        return r, self.mu * e * np.sin(f) / h, h / r ** 2

    def lvlh_rate_at(self, t_s: float) -> np.ndarray:
        """ω_OI in LVLH axes, [0, −ḟ, 0] (rad/s)."""
        _, _, fdot = self._rates(t_s)
        return np.array([0.0, -float(fdot), 0.0])

    def lvlh_rate_dot_at(self, t_s: float) -> np.ndarray:
        """ω̇_OI in LVLH axes, [0, −f̈, 0] (rad/s²), f̈ = −2 ḟ ṙ / r."""
        r, rdot, fdot = self._rates(t_s)
        return np.array([0.0, float(2 * fdot * rdot / r), 0.0])

    def origin_velocity_lvlh(self, t_s: float) -> np.ndarray:
        """Inertial velocity of the reference point in LVLH axes, [h/r, 0, −ṙ] (m/s)."""
        r, rdot, _ = self._rates(t_s)
        return np.array([float(self.angular_momentum / r), 0.0, float(-rdot)])


@lru_cache(maxsize=16)
def _true_anomaly(elements: Elements, mu: float, t_s: float) -> float:
    return float(propagate_kepler(elements, t_s, mu).nu)


class PropagatedChief:
    """A real chief as the reference: its inertial state propagated once, before the run, under
    two-body gravity, J2 and optionally drag (scipy's DOP853 at rtol 1e-12, dense output), and
    the LVLH frame following it (DESIGN A.1): ω = [0, −|h|/r², −r a_N/|h|] with a_N its
    perturbing acceleration along the orbit normal, ω̇ by central differences of ω, and that
    perturbing acceleration — which the frame subtracts from the satellites', as their motion is
    relative to it.

    Parameters
    ----------
    start : CircularOrbit or KeplerOrbit
        The chief's orbit at t = 0 (its osculating state then).
    duration_s : float
        The propagation covers [0, duration_s] (and a margin past it).
    j2, r_e, mu : the perturbation's constants.
    drag : callable ``(r, v) -> a`` (inertial, m/s²), optional
        The chief's drag, added to its perturbation (and so subtracted from the satellites').
    """

    constant_rate = False
    _DT_RATE_S = 0.5  # central-difference step of ω̇ (s)

    def __init__(self, start, duration_s: float, *, j2: float, r_e: float, mu: float = MU_EARTH, drag=None):
        from scipy.integrate import solve_ivp

        from ..frames import j2_acceleration
        self.start, self.mu, self.j2, self.r_e = start, float(mu), float(j2), float(r_e)
        self._j2 = lambda r: j2_acceleration(r, self.mu, self.j2, self.r_e)
        self._drag = drag
        r0, v0 = start.inertial_state(0.0)
        end = float(duration_s) + max(60.0, 0.01 * float(duration_s))

        def rhs(t, y):
            r = y[:3]
            return np.r_[y[3:], -self.mu * r / np.linalg.norm(r) ** 3 + self._perturbing(r, y[3:])]
        forward = solve_ivp(rhs, (0.0, end), np.r_[r0, v0], method="DOP853", rtol=1e-12, atol=1e-7, dense_output=True)
        if forward.status != 0:
            raise ValueError(f"orbit.propagated: the chief's propagation failed ({forward.message})")
        self._sol, self.duration_s = forward.sol, end
        self.mean_motion = float(np.sqrt(self.mu / np.linalg.norm(r0) ** 3))
        self.period_s = 2 * np.pi / self.mean_motion

    @lru_cache(maxsize=64)
    def _state(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        y = self._sol(t_s)
        return y[:3], y[3:]

    def inertial_state(self, t_s):
        t = np.asarray(t_s, dtype=float)
        if t.ndim == 0:
            return self._state(float(t))
        y = self._sol(t.ravel()).T
        return y[:, :3].reshape(t.shape + (3,)), y[:, 3:].reshape(t.shape + (3,))

    def lvlh_matrix(self, t_s) -> np.ndarray:
        return lvlh_matrix(*self.inertial_state(t_s))

    def radius_at(self, t_s) -> float:
        return float(np.linalg.norm(self._state(float(t_s))[0]))

    def _perturbing(self, r: np.ndarray, v: np.ndarray, kinds=("j2", "drag")) -> np.ndarray:
        a = self._j2(r) if "j2" in kinds else np.zeros(3)
        return a + self._drag(r, v) if self._drag is not None and "drag" in kinds else a

    def perturbation(self, t_s: float, kinds=("j2", "drag")) -> np.ndarray:
        """The chief's perturbing acceleration (of ``kinds``: J2, and drag where it has one),
        inertial axes (m/s²)."""
        return self._perturbing(*self._state(float(t_s)), kinds)

    def lvlh_rate_at(self, t_s: float) -> np.ndarray:
        """[0, −|h|/r², −r a_N/|h|] (rad/s), LVLH axes (read-only: kept for the instant's
        other calls — a filter's Jacobian asks for one instant a dozen times)."""
        return self._rate(float(t_s))

    @lru_cache(maxsize=64)
    def _rate(self, t_s: float) -> np.ndarray:
        r, v = self._state(t_s)
        h = np.cross(r, v)
        hn, rn = np.linalg.norm(h), np.linalg.norm(r)
        a_n = float(self.perturbation(t_s) @ h) / hn
        return _read_only(np.array([0.0, -hn / rn ** 2, -rn * a_n / hn]))

    def lvlh_rate_dot_at(self, t_s: float) -> np.ndarray:
        return self._rate_dot(float(t_s))

    @lru_cache(maxsize=64)
    def _rate_dot(self, t_s: float) -> np.ndarray:
        d = self._DT_RATE_S
        return _read_only((self._rate(t_s + d) - self._rate(t_s - d)) / (2 * d))

    def origin_velocity_lvlh(self, t_s: float) -> np.ndarray:
        r, v = self._state(float(t_s))
        return lvlh_matrix(r, v).T @ v

    def origin_perturbation_lvlh(self, t_s: float, kinds=("j2", "drag")) -> np.ndarray:
        """The chief's perturbing acceleration (of ``kinds``) in LVLH axes (m/s²): what the
        satellites' own perturbations are measured against (read-only, kept per instant)."""
        return self._origin_perturbation(float(t_s), tuple(kinds))

    @lru_cache(maxsize=64)
    def _origin_perturbation(self, t_s: float, kinds: tuple[str, ...]) -> np.ndarray:
        r, v = self._state(t_s)
        return _read_only(lvlh_matrix(r, v).T @ self.perturbation(t_s, kinds))

    def modelled(self, kinds) -> "ModelledChief":
        """This chief as a model that knows only the perturbations ``kinds`` sees it: the same
        motion and frame, but only those of its accelerations subtracted from the satellites'
        (a flight software that models J2 and not drag expects the chief's J2 and not its drag)."""
        return ModelledChief(self, tuple(kinds))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class ModelledChief:
    """A :class:`PropagatedChief` seen through a model of some of its perturbations (see
    :meth:`PropagatedChief.modelled`): everything delegated but the subtracted perturbation."""

    def __init__(self, chief: PropagatedChief, kinds: tuple[str, ...]):
        self._chief, self.kinds = chief, kinds

    def __getattr__(self, name):
        return getattr(self._chief, name)

    def origin_perturbation_lvlh(self, t_s: float) -> np.ndarray:
        return self._chief.origin_perturbation_lvlh(t_s, self.kinds)
