"""Virtual structure (VS) with formation feedback (seed A §4, after Ren & Beard 2004).

The VS is a virtual rigid body that can also stretch along its own axes.  Its state
``X_F`` has 19 numbers, stored as ``(..., 19)`` arrays in this order::

    [s_F (3), v_F (3), q_F (4, scalar-last), ω_F (3), ξ (3), ξ̇ (3)]

Frames and units (DESIGN A.1; seed A §2)
----------------------------------------
* ``s_F`` (m), ``v_F`` (m/s): VS centre relative to the reference frame O, O axes.
* ``q_F``: attitude of the VS frame F relative to O, so ``T = [T]^{OF} = R(q_F)`` maps
  F coordinates to O coordinates.
* ``ω_F`` (rad/s): angular velocity of F relative to O, **in F axes**, the body-axes
  convention of ``q̇_F = ½ q_F ⊗ [ω_F, 0]`` (seed A eq. 8).  Wherever it meets a vector
  in O it is first rotated, ``ω_F^O = T ω_F``; likewise ``ω̇_F^O = T ω̇_F`` (a frame's own
  rate has the same derivative in F and in O).
* ``ξ`` (1), ``ξ̇`` (1/s): expansion ratios along the three F axes, ``Ξ = diag(ξ)``.
* Satellite i's desired offset ``s^d_{BiF}`` (m), ``v^d_{BiF}`` (m/s) are F
  coordinates; ``q^d_{BiF}`` is the attitude of the desired body frame D_i relative to F;
  ``ω^d_{BiF}`` (rad/s) is the rate of D_i relative to F in D_i axes.
* Desired satellite states (seed A eq. 6 of the problem section): position, velocity
  and acceleration in O axes; attitude ``q^d_i = q_F ⊗ q^d_{BiF}`` relative to O; angular
  velocity of D_i relative to O **in D_i axes**,
  ``ω^d_i = R(q^d_{BiF})ᵀ ω_F + ω^d_{BiF}`` (the spec's ``ω_F + ω^d_{BiF}`` when the
  attitude offsets are the identity); this is the rate that makes
  ``q̇^d_i = ½ q^d_i ⊗ [ω^d_i, 0]`` hold exactly.

Stiffness (seed A §4.4)
-----------------------
With the tables' gains ``K_Fv E²`` reaches ~3e7 1/s.  :func:`vs_damping_rates` exposes
the linear damping part of the VS dynamics and ``vs_derivative(..., damping=False)``
returns the rest, so that an integrator can treat the damping exactly
(exponential / implicit step) instead of clipping the gains.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from satform.attitude import cross, quat_kinematics, quat_multiply, quat_normalize, quat_to_matrix
from satform.control.tracking import align_quaternion_sign, error_quaternion

__all__ = [
    "VS_STATE_SIZE",
    "VS_SLICES",
    "VSState",
    "VSGains",
    "VSGoal",
    "FormationGeometry",
    "DesiredStates",
    "DesiredAccelerations",
    "FormationFeedback",
    "DampingRates",
    "formation_feedback",
    "vs_damping_rates",
    "vs_derivative",
    "desired_states",
    "desired_accelerations",
    "formation_error",
    "target_states",
]

VS_STATE_SIZE = 19
#: Where each part of the VS state lies in the 19-number layout.
VS_SLICES = {
    "position": slice(0, 3),
    "velocity": slice(3, 6),
    "attitude": slice(6, 10),
    "angular_velocity": slice(10, 13),
    "expansion": slice(13, 16),
    "expansion_rate": slice(16, 19),
}
_TINY = np.finfo(float).tiny


# --------------------------------------------------------------------------- containers
class VSState(NamedTuple):
    """The VS state split into its parts (each with the leading batch axes of the array).

    Attributes
    ----------
    position : (..., 3) ``s_F`` (m), O axes.
    velocity : (..., 3) ``v_F`` (m/s), O axes.
    attitude : (..., 4) ``q_F``, F relative to O, scalar-last.
    angular_velocity : (..., 3) ``ω_F`` (rad/s), F relative to O, F axes.
    expansion : (..., 3) ``ξ`` (1).
    expansion_rate : (..., 3) ``ξ̇`` (1/s).
    """

    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    angular_velocity: np.ndarray
    expansion: np.ndarray
    expansion_rate: np.ndarray

    def pack(self) -> np.ndarray:
        """Join the parts into a ``(..., 19)`` array (parts broadcast against each other)."""
        parts = [np.asarray(p, dtype=float) for p in self]
        lead = np.broadcast_shapes(*(p.shape[:-1] for p in parts))
        return np.concatenate([np.broadcast_to(p, lead + p.shape[-1:]) for p in parts], axis=-1)

    @classmethod
    def unpack(cls, x: np.ndarray) -> "VSState":
        """Split a ``(..., 19)`` VS state array into its parts (views, no copy)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != VS_STATE_SIZE:
            raise ValueError(f"VS state must have {VS_STATE_SIZE} components, got shape {x.shape}")
        return cls(*(x[..., s] for s in VS_SLICES.values()))


def _as_matrix(value, name: str) -> np.ndarray:
    """A 3×3 gain from a scalar, a diagonal (3,) or a (3, 3) matrix."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return a * np.eye(3)
    if a.shape == (3,):
        return np.diag(a)
    if a.shape == (3, 3):
        return a
    raise ValueError(f"{name} must be a scalar, a diagonal (3,) or a (3, 3) matrix, got shape {a.shape}")


def _as_vector(value, size: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {a.shape}")
    return a


@dataclass(frozen=True)
class VSGains:
    """Gains of the VS control law with formation feedback (seed A eq. 12, Table 4).

    Matrix gains accept a scalar (times I₃), a diagonal ``(3,)`` or a ``(3, 3)`` matrix
    and are stored as ``(3, 3)``.  All are dimensionally per unit VS mass / inertia.

    Attributes
    ----------
    K_r : position stiffness (1/s²).
    K_v : base velocity damping (1/s).
    K_Fv : velocity formation-feedback gain (1/s per unit E²).
    K_omega : base angular-rate damping (N·m·s, virtual).
    K_Fomega : angular-rate formation-feedback gain.
    K_xi : expansion stiffness (1/s²).
    K_xidot : base expansion-rate damping (1/s).
    K_Fxi : expansion-rate formation-feedback gain.
    k_q : attitude stiffness (N·m, virtual).
    k_p, k_a, k_e : gains of the non-smooth terms ``k ‖error‖² rate / ‖rate‖²``
        (0 in seed A's tables).
    m_F : virtual mass (1 in Table 4).
    J_F : virtual inertia (3, 3) (I₃ in Table 4).
    """

    K_r: np.ndarray
    K_v: np.ndarray
    K_Fv: np.ndarray
    K_omega: np.ndarray
    K_Fomega: np.ndarray
    K_xi: np.ndarray
    K_xidot: np.ndarray
    K_Fxi: np.ndarray
    k_q: float
    k_p: float = 0.0
    k_a: float = 0.0
    k_e: float = 0.0
    m_F: float = 1.0
    J_F: np.ndarray = field(default_factory=lambda: np.eye(3))
    J_F_inv: np.ndarray = field(init=False, repr=False, compare=False)  # ω̇_F = J_F⁻¹ (torque), eq. 12

    def __post_init__(self):
        for name in ("K_r", "K_v", "K_Fv", "K_omega", "K_Fomega", "K_xi", "K_xidot", "K_Fxi", "J_F"):
            object.__setattr__(self, name, _as_matrix(getattr(self, name), name))
        for name in ("k_q", "k_p", "k_a", "k_e", "m_F"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.m_F <= 0:
            raise ValueError(f"m_F must be positive, got {self.m_F}")
        object.__setattr__(self, "J_F_inv", np.linalg.inv(self.J_F))


@dataclass(frozen=True)
class VSGoal:
    """Desired VS state ``X_F^d`` (seed A Table 2), unbatched.

    Attributes
    ----------
    position : (3,) ``s_F^d`` (m), O axes.
    velocity : (3,) ``v_F^d`` (m/s), O axes (0 in the tables).
    attitude : (4,) ``q_F^d``, F^d relative to O, scalar-last.
    angular_velocity : (3,) ``ω_F^d`` (rad/s), F axes (0 in the tables).
    expansion : (3,) ``ξ^d`` (1).
    expansion_rate : (3,) ``ξ̇^d`` (1/s) (0 in the tables).
    """

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attitude: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    expansion: np.ndarray = field(default_factory=lambda: np.ones(3))
    expansion_rate: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for name, size in (("position", 3), ("velocity", 3), ("attitude", 4),
                           ("angular_velocity", 3), ("expansion", 3), ("expansion_rate", 3)):
            object.__setattr__(self, name, _as_vector(getattr(self, name), size, name))

    def as_state(self) -> np.ndarray:
        """The goal as a ``(19,)`` VS state array."""
        return VSState(self.position, self.velocity, self.attitude, self.angular_velocity,
                       self.expansion, self.expansion_rate).pack()


@dataclass(frozen=True)
class FormationGeometry:
    """Desired place and attitude of every satellite in the VS frame (seed A Table 2).

    Attributes
    ----------
    offset : (N, 3) ``s^d_{BiF}`` (m), F axes.
    offset_velocity : (N, 3) ``v^d_{BiF}`` (m/s), F axes; the rate of ``offset``
        (default 0, as in every seed-A scenario).
    attitude_offset : (N, 4) ``q^d_{BiF}``, D_i relative to F (default identity).
    angular_velocity_offset : (N, 3) ``ω^d_{BiF}`` (rad/s), D_i relative to F, D_i axes
        (default 0).

    Notes
    -----
    :func:`desired_accelerations` assumes the offsets move as
    :meth:`advanced` says (constant ``v^d_{BiF}`` and ``ω^d_{BiF}``).
    """

    offset: np.ndarray
    offset_velocity: np.ndarray | None = None
    attitude_offset: np.ndarray | None = None
    angular_velocity_offset: np.ndarray | None = None

    def __post_init__(self):
        s = np.asarray(self.offset, dtype=float)
        if s.ndim != 2 or s.shape[1] != 3:
            raise ValueError(f"offset must have shape (N, 3), got {s.shape}")
        n = s.shape[0]
        defaults = {
            "offset_velocity": np.zeros((n, 3)),
            "attitude_offset": np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
            "angular_velocity_offset": np.zeros((n, 3)),
        }
        object.__setattr__(self, "offset", s)
        for name, default in defaults.items():
            v = getattr(self, name)
            v = default if v is None else np.asarray(v, dtype=float)
            if v.shape != default.shape:
                raise ValueError(f"{name} must have shape {default.shape}, got {v.shape}")
            object.__setattr__(self, name, v)

    @property
    def n_satellites(self) -> int:
        """Number of satellites N."""
        return self.offset.shape[0]

    def advanced(self, dt: float) -> "FormationGeometry":
        """The geometry ``dt`` seconds later, offsets moving at their constant rates.

        ``s^d_{BiF} + v^d_{BiF} dt`` and ``q^d_{BiF} ⊗ exp(½ ω^d_{BiF} dt)`` (exact for a
        constant D-axes rate).
        """
        w = self.angular_velocity_offset
        rate = np.linalg.norm(w, axis=-1, keepdims=True)
        half = 0.5 * rate * dt
        axis = np.divide(w, rate, out=np.zeros_like(w), where=rate > 0)
        step = np.concatenate([np.sin(half) * axis, np.cos(half)], axis=-1)
        return FormationGeometry(
            offset=self.offset + self.offset_velocity * dt,
            offset_velocity=self.offset_velocity,
            attitude_offset=quat_multiply(self.attitude_offset, step),
            angular_velocity_offset=w,
        )


class DesiredStates(NamedTuple):
    """Desired satellite states (seed A eq. 6).

    Attributes
    ----------
    position : (..., N, 3) ``s^d_i`` (m), O axes.
    velocity : (..., N, 3) ``v^d_i`` (m/s), O axes.
    attitude : (..., N, 4) ``q^d_i``, D_i relative to O.
    angular_velocity : (..., N, 3) ``ω^d_i`` (rad/s), D_i relative to O, D_i axes.
    """

    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    angular_velocity: np.ndarray


class DesiredAccelerations(NamedTuple):
    """Time derivatives of the desired states (seed A eq. 7).

    Attributes
    ----------
    acceleration : (..., N, 3) ``a^d_i = v̇^d_i`` (m/s²), O axes.
    angular_acceleration : (..., N, 3) ``ω̇^d_i`` (rad/s²): derivative of the D_i-axes
        components of ``ω^d_i``.
    """

    acceleration: np.ndarray
    angular_acceleration: np.ndarray


class FormationFeedback(NamedTuple):
    """Formation-feedback damping gains ``Γ = K + K_F E²`` (seed A eqs. 12, 15–17), (..., 3, 3)."""

    gamma_v: np.ndarray
    gamma_omega: np.ndarray
    gamma_xi: np.ndarray


class DampingRates(NamedTuple):
    """Linear damping of the VS rates, (..., 3, 3), 1/s: ``ẋ ∋ −A (x − x^d)``.

    Attributes
    ----------
    velocity : ``Γ_v / m_F``, acting on ``v_F − v_F^d``.
    angular_velocity : ``J_F⁻¹ Γ_ω``, acting on ``ω_F − ω_F^d``.
    expansion_rate : ``Γ_ξ``, acting on ``ξ̇ − ξ̇^d``.
    """

    velocity: np.ndarray
    angular_velocity: np.ndarray
    expansion_rate: np.ndarray


# --------------------------------------------------------------------------- helpers
def _mv(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` for (..., 3, 3) and (..., 3), broadcasting."""
    return (M @ x[..., None])[..., 0]


def _mtv(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``Mᵀ x`` for (..., 3, 3) and (..., 3), broadcasting."""
    return (np.swapaxes(M, -1, -2) @ x[..., None])[..., 0]


def _sq(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=-1)


def _nonsmooth_term(k: float, error_sq: np.ndarray, rate_error: np.ndarray) -> np.ndarray:
    """``k ‖e‖² r / ‖r‖²`` (seed A eq. 12), defined as 0 where ``‖r‖² = 0``.

    The term has no limit as ``r → 0`` (its size grows like ``‖e‖²/‖r‖``); the value
    chosen there is 0, i.e. the term switches off when the rate error vanishes.
    Denominators below the smallest normal float count as zero so that no overflow
    or NaN can arise.  ``k = 0`` gives exactly 0.
    """
    if k == 0.0:
        return np.zeros_like(rate_error)
    den = _sq(rate_error)[..., None]
    ratio = np.divide(rate_error, den, out=np.zeros_like(rate_error), where=den > _TINY)
    return k * error_sq[..., None] * ratio


def _expanded_offsets(T: np.ndarray, xi: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``T diag(ξ) v`` for every satellite: T (..., 3, 3), ξ (..., 3), v (N, 3) -> (..., N, 3)."""
    return _mv(T[..., None, :, :], xi[..., None, :] * vectors)


# --------------------------------------------------------------------------- VS dynamics
def formation_feedback(E, gains: VSGains) -> FormationFeedback:
    """Formation-feedback gains ``Γ = K + K_F E²`` (seed A eqs. 12, 15–17).

    Parameters
    ----------
    E : float or array_like, shape (...)
        Formation error (see :func:`formation_error`).
    gains : VSGains

    Returns
    -------
    FormationFeedback
        ``Γ_v``, ``Γ_ω``, ``Γ_ξ``, each (..., 3, 3).
    """
    E2 = np.square(np.asarray(E, dtype=float))[..., None, None]
    return FormationFeedback(
        gains.K_v + gains.K_Fv * E2,
        gains.K_omega + gains.K_Fomega * E2,
        gains.K_xidot + gains.K_Fxi * E2,
    )


def vs_damping_rates(E, gains: VSGains) -> DampingRates:
    """Linear damping part of the VS dynamics, for exact (exponential/implicit) integration.

    With ``A`` these matrices, the rate equations of :func:`vs_derivative` split as::

        v̇_F = N_v − A_v (v_F − v_F^d),   ω̇_F = N_ω − A_ω (ω_F − ω_F^d),
        ξ̈   = N_ξ − A_ξ (ξ̇ − ξ̇^d)

    where ``N`` is ``vs_derivative(..., damping=False)`` in the same slots.  Holding E
    (hence A) over a step, the damping can be integrated exactly, e.g.
    ``Δx = expm(−A h)`` applied to the rate error, which removes the ~3e7 1/s stiffness
    of seed A §4.4.  ``A`` is symmetric positive definite when the K's are (for
    ``A_ω = J_F⁻¹ Γ_ω`` it is similar to one).

    Parameters
    ----------
    E : float or array_like, shape (...)
        Formation error.
    gains : VSGains

    Returns
    -------
    DampingRates
        ``A_v = Γ_v/m_F``, ``A_ω = J_F⁻¹ Γ_ω``, ``A_ξ = Γ_ξ``, each (..., 3, 3), 1/s.
    """
    fb = formation_feedback(E, gains)
    return DampingRates(
        fb.gamma_v / gains.m_F,
        np.linalg.solve(gains.J_F, fb.gamma_omega),
        fb.gamma_xi,
    )


def vs_derivative(vs, E, gains: VSGains, goal: VSGoal, *, damping: bool = True):
    """Time derivative of the VS state under its control law (seed A eqs. 8 and 12).

    Laws (errors ``e_x = x − x^d``; rates compared with the goal's rates, which the
    tables set to 0, giving eq. 12 exactly as printed)::

        m_F v̇_F = −K_r e_s − Γ_v e_v − k_p ‖e_s‖² e_v/‖e_v‖²
        J_F ω̇_F = −ω_F × J_F ω_F + k_q q⃗_eF − Γ_ω e_ω − k_a ‖q_F − q_F^d‖² e_ω/‖e_ω‖²
        ξ̈       = −K_ξ e_ξ − Γ_ξ e_ξ̇ − k_e ‖e_ξ‖² e_ξ̇/‖e_ξ̇‖²

    * ``q_eF = q_F* ⊗ q_F^d`` with its scalar part ≥ 0 (shortest rotation), and
      ``‖q_F − q_F^d‖²`` with q_F^d's sign chosen so that ``q_F · q_F^d ≥ 0``: the two
      rules pick the same sign, and the result does not depend on the sign of either
      quaternion.  ``q⃗_eF`` is in F axes, like ``ω_F`` and the torque.
    * ``m_F`` divides the whole right-hand side (the law is read as the virtual force,
      by symmetry with ``J_F``); with Table 4's ``m_F = 1`` it is eq. 12 as printed.
    * The ξ̈ law uses ``‖ξ̇‖²`` in the denominator (adopted reading; the paper prints ‖ξ‖²).
    * Zero denominators: each ``k ‖e‖² r/‖r‖²`` term is 0 where ``r = 0`` (no NaN).
    * Kinematics ``q̇_F = ½ q_F ⊗ [ω_F, 0]`` (the norm is not re-imposed).

    Parameters
    ----------
    vs : array_like, shape (..., 19)
        VS state (layout in the module docstring).
    E : float or array_like, shape (...)
        Formation error (seed A eqs. 15–17).
    gains : VSGains
    goal : VSGoal
    damping : bool, optional
        If False, leave out the linear damping terms ``−A (rate − rate^d)`` of
        :func:`vs_damping_rates` (for split / exponential integrators).

    Returns
    -------
    vs_dot : numpy.ndarray, shape (..., 19)
        ``[v_F, v̇_F, q̇_F, ω̇_F, ξ̇, ξ̈]`` (SI units per second).
    feedback : FormationFeedback
        ``Γ_v, Γ_ω, Γ_ξ`` (..., 3, 3) used (also when ``damping`` is False).
    """
    x = VSState.unpack(vs)
    fb = formation_feedback(E, gains)
    scale = 1.0 if damping else 0.0

    # seed A eq. 12, translation
    e_s, e_v = x.position - goal.position, x.velocity - goal.velocity
    force = -_mv(gains.K_r, e_s) - scale * _mv(fb.gamma_v, e_v) - _nonsmooth_term(gains.k_p, _sq(e_s), e_v)
    v_dot = force / gains.m_F

    # seed A eq. 12, rotation (eq. 14 error quaternion, shortest rotation)
    q_e = error_quaternion(x.attitude, goal.attitude)
    e_q2 = _sq(x.attitude - align_quaternion_sign(x.attitude, goal.attitude))
    w = x.angular_velocity
    e_w = w - goal.angular_velocity
    torque = (-cross(w, _mv(gains.J_F, w)) + gains.k_q * q_e[..., :3]
              - scale * _mv(fb.gamma_omega, e_w) - _nonsmooth_term(gains.k_a, e_q2, e_w))
    w_dot = _mv(gains.J_F_inv, torque)

    # seed A eq. 12, expansion (‖ξ̇‖² denominator, adopted reading)
    e_xi, e_xid = x.expansion - goal.expansion, x.expansion_rate - goal.expansion_rate
    xi_ddot = (-_mv(gains.K_xi, e_xi) - scale * _mv(fb.gamma_xi, e_xid)
               - _nonsmooth_term(gains.k_e, _sq(e_xi), e_xid))

    q_dot = quat_kinematics(x.attitude, w)  # seed A eq. 8
    parts = VSState(x.velocity, v_dot, q_dot, w_dot, x.expansion_rate, xi_ddot)
    return parts.pack(), fb


# --------------------------------------------------------------------------- desired states
def desired_states(vs, geometry: FormationGeometry) -> DesiredStates:
    """Desired state of every satellite from the VS state (seed A eq. 6, problem section).

    With ``T = R(q_F)`` and ``p_i = T Ξ s^d_{BiF}`` (O axes)::

        s^d_i = s_F + p_i
        v^d_i = v_F + (T ω_F) × p_i + T Ξ̇ s^d_{BiF} + T Ξ v^d_{BiF}
        q^d_i = q_F ⊗ q^d_{BiF}
        ω^d_i = R(q^d_{BiF})ᵀ ω_F + ω^d_{BiF}            (D_i axes)

    ``q_F`` is normalized before use, so an integrator's drift of its norm neither
    scales nor shears the formation.

    Parameters
    ----------
    vs : array_like, shape (..., 19)
        VS state.
    geometry : FormationGeometry
        N satellites.

    Returns
    -------
    DesiredStates
        Arrays (..., N, 3) / (..., N, 4); frames as in :class:`DesiredStates`.
    """
    x = VSState.unpack(vs)
    g = geometry
    q_F = quat_normalize(x.attitude)  # robust to an integrator's norm drift
    T = quat_to_matrix(q_F)
    w_O = _mv(T, x.angular_velocity)[..., None, :]
    p = _expanded_offsets(T, x.expansion, g.offset)
    velocity = (x.velocity[..., None, :] + cross(w_O, p)
                + _expanded_offsets(T, x.expansion_rate, g.offset)
                + _expanded_offsets(T, x.expansion, g.offset_velocity))
    attitude = quat_multiply(q_F[..., None, :], g.attitude_offset)
    R_DF = quat_to_matrix(g.attitude_offset)
    omega = _mtv(R_DF, x.angular_velocity[..., None, :]) + g.angular_velocity_offset
    return DesiredStates(x.position[..., None, :] + p, velocity, attitude, omega)


def desired_accelerations(vs, vs_dot, geometry: FormationGeometry, centripetal: bool = True):
    """Exact time derivatives of :func:`desired_states` (seed A eq. 7, corrected).

    With ``w = T ω_F``, ``ẇ = T ω̇_F`` (O axes), ``p = T Ξ s``, ``s = s^d_{BiF}``,
    ``v = v^d_{BiF}`` (constant rates, see :meth:`FormationGeometry.advanced`)::

        a^d = v̇_F + ẇ × p + w × (w × p) + 2 w × (T Ξ̇ s) + T Ξ̈ s
              + 2 w × (T Ξ v) + 2 T Ξ̇ v
        ω̇^d = R(q^d_{BiF})ᵀ ω̇_F − ω^d_{BiF} × (R(q^d_{BiF})ᵀ ω_F)

    which reduce to the paper's eq. 7 (with its missing centripetal term) for
    ``v = 0``, ``ω^d_{BiF} = 0``.  ``q_F`` is normalized before use, as in
    :func:`desired_states`.

    Parameters
    ----------
    vs : array_like, shape (..., 19)
        VS state.
    vs_dot : array_like, shape (..., 19)
        Its time derivative (from :func:`vs_derivative`, or prescribed).
    geometry : FormationGeometry
    centripetal : bool, optional
        True (adopted): the exact derivative.  False: the paper-literal eq. 7 that omits
        ``w × (w × p)`` (only that term).

    Returns
    -------
    DesiredAccelerations
        ``a^d`` (..., N, 3) m/s² in O axes; ``ω̇^d`` (..., N, 3) rad/s² in D_i axes.
    """
    x, xd = VSState.unpack(vs), VSState.unpack(vs_dot)
    g = geometry
    T = quat_to_matrix(quat_normalize(x.attitude))
    w = _mv(T, x.angular_velocity)[..., None, :]
    w_dot = _mv(T, xd.angular_velocity)[..., None, :]
    p = _expanded_offsets(T, x.expansion, g.offset)
    stretch = _expanded_offsets(T, x.expansion_rate, g.offset)
    drift = _expanded_offsets(T, x.expansion, g.offset_velocity)
    acc = (xd.velocity[..., None, :] + cross(w_dot, p) + 2.0 * cross(w, stretch)
           + _expanded_offsets(T, xd.expansion_rate, g.offset)  # T Ξ̈ s
           + 2.0 * cross(w, drift) + 2.0 * _expanded_offsets(T, x.expansion_rate, g.offset_velocity))
    if centripetal:
        acc = acc + cross(w, cross(w, p))  # missing from the paper's eq. 7
    R_DF = quat_to_matrix(g.attitude_offset)
    w_F_in_D = _mtv(R_DF, x.angular_velocity[..., None, :])
    w_dot_d = _mtv(R_DF, xd.angular_velocity[..., None, :]) - cross(g.angular_velocity_offset, w_F_in_D)
    return DesiredAccelerations(acc, w_dot_d)


def formation_error(sat_position, sat_velocity, sat_attitude, sat_angular_velocity,
                    desired: DesiredStates) -> np.ndarray:
    """Formation error ``E = ‖X − X^d‖²`` over all satellites (seed A eqs. 15–17).

    ``E = Σ_i ‖s_i − s^d_i‖² + ‖v_i − v^d_i‖² + ‖q_i − q^d_i‖² + ‖ω_i − ω^d_i‖²`` with
    q^d_i's sign chosen so that ``q_i · q^d_i ≥ 0`` (so E does not depend on the sign of
    either quaternion).  Units are mixed (m², m²/s², 1, rad²/s²), as in the paper.

    The angular velocities are compared component by component as given: pass the
    satellite rate and ``desired.angular_velocity`` in the same axes.  satform's guidance
    passes the body rate (body axes) and ``R(q_e) ω^d_i``, the desired rate rotated into body
    axes as the torque law of eq. 13 does (adopted reading, spec/seed-a §4.3); eqs. 15–17 as
    printed compare the body rate with ``ω^d_i`` in D_i axes, which agree only at the desired
    attitude.

    Parameters
    ----------
    sat_position, sat_velocity : array_like, shape (..., N, 3)
        Satellite positions (m) and velocities (m/s) relative to O, O axes.
    sat_attitude : array_like, shape (..., N, 4)
        Satellite attitudes relative to O, scalar-last.
    sat_angular_velocity : array_like, shape (..., N, 3)
        Satellite angular velocities (rad/s) to compare with ``desired.angular_velocity``.
    desired : DesiredStates

    Returns
    -------
    numpy.ndarray, shape (...)
        E.
    """
    q = np.asarray(sat_attitude, dtype=float)
    q_d = align_quaternion_sign(q, desired.attitude)
    terms = (
        _sq(np.asarray(sat_position, dtype=float) - desired.position)
        + _sq(np.asarray(sat_velocity, dtype=float) - desired.velocity)
        + _sq(q - q_d)
        + _sq(np.asarray(sat_angular_velocity, dtype=float) - desired.angular_velocity)
    )
    return np.sum(terms, axis=-1)


def target_states(goal: VSGoal, geometry: FormationGeometry) -> DesiredStates:
    """Where the formation puts every satellite once the VS has reached its goal.

    ``s_F^d + R(q_F^d) Ξ^d s^d_{BiF}`` and ``q_F^d ⊗ q^d_{BiF}`` (and the matching
    rates): :func:`desired_states` of the goal state.  These are the ``target_i`` of the
    summary metrics (DESIGN A.4).

    Parameters
    ----------
    goal : VSGoal
    geometry : FormationGeometry

    Returns
    -------
    DesiredStates
        Arrays (N, 3) / (N, 4).
    """
    return desired_states(goal.as_state(), geometry)
