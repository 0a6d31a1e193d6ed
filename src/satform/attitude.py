"""Attitude algebra: quaternions, rotation matrices, MRPs, Euler angles, kinematics.

Conventions (DESIGN A.1)
------------------------
* Quaternions are scalar-last ``[x, y, z, w]`` with the Hamilton product, as scipy.
* The attitude of frame B relative to frame A takes A's axes onto B's; its rotation
  matrix maps B coordinates to A coordinates, ``v_A = R v_B``; this is exactly
  ``scipy.spatial.transform.Rotation.from_quat(q).as_matrix()``.
* Composition: ``att(B/N) = att(R/N) ⊗ att(B/R)``.
* Kinematics: ``q̇ = ½ q ⊗ [ω_B, 0]`` with ω in body axes; ``σ̇ = G(σ) ω``.
* MRPs ``σ = tan(θ/4) n̂ = q_xyz / (1 + q_w)``, kept in the set ``|σ| ≤ 1``.

Every function is vectorized over leading axes: vectors are ``(..., 3)``,
quaternions ``(..., 4)``, matrices ``(..., 3, 3)``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "cross",
    "skew",
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_to_matrix",
    "quat_from_matrix",
    "quat_rotate",
    "quat_angle",
    "quat_error",
    "quat_kinematics",
    "quat_from_axis_angle",
    "mrp_from_quat",
    "quat_from_mrp",
    "mrp_to_matrix",
    "mrp_shadow",
    "mrp_add",
    "mrp_subtract",
    "mrp_rate_matrix",
    "mrp_kinematics",
    "mrp_angle",
    "euler321_to_quat",
    "quat_to_euler321",
    "euler321_to_mrp",
    "mrp_to_euler321",
    "rotation_about_axis",
]

_EPS = 1e-300


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` over the last axis (..., 3); a lighter-weight ``np.cross`` for small arrays."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v×]`` of ``v`` (..., 3) -> (..., 3, 3), ``[v×] u = v × u``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [
            np.stack([z, -w, y], axis=-1),
            np.stack([w, z, -x], axis=-1),
            np.stack([-y, x, z], axis=-1),
        ],
        axis=-2,
    )


# --------------------------------------------------------------------------- quaternions
def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of scalar-last quaternions (..., 4)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pv, pw = p[..., :3], p[..., 3:4]
    qv, qw = q[..., :3], q[..., 3:4]
    vec = pw * qv + qw * pv + cross(pv, qv)
    scal = pw * qw - (pv * qv).sum(axis=-1, keepdims=True)
    return np.concatenate([vec, scal], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``[−x, −y, −z, w]`` (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:4]], axis=-1)


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with the direction of ``q`` (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.sqrt((q * q).sum(axis=-1, keepdims=True))  # = np.linalg.norm, less overhead


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of a unit quaternion: ``v_A = R v_B`` for q = att(B/A)."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return np.stack(
        [
            np.stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)], axis=-1),
            np.stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)], axis=-1),
            np.stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)], axis=-1),
        ],
        axis=-2,
    )


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar part ≥ 0) of a rotation matrix (..., 3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    d = np.stack([R[..., 0, 0], R[..., 1, 1], R[..., 2, 2], tr], axis=-1)
    k = np.argmax(d, axis=-1)
    # Four candidate solutions; pick the numerically best one per element.
    c0 = np.stack(
        [1 + 2 * R[..., 0, 0] - tr, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 2, 1] - R[..., 1, 2]],
        axis=-1,
    )
    c1 = np.stack(
        [R[..., 0, 1] + R[..., 1, 0], 1 + 2 * R[..., 1, 1] - tr, R[..., 1, 2] + R[..., 2, 1], R[..., 0, 2] - R[..., 2, 0]],
        axis=-1,
    )
    c2 = np.stack(
        [R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 + 2 * R[..., 2, 2] - tr, R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    c3 = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1], 1 + tr], axis=-1)
    cands = np.stack([c0, c1, c2, c3], axis=-2)
    idx = np.broadcast_to(k[..., None, None], k.shape + (1, 4))
    q = np.take_along_axis(cands, idx, axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return np.where(q[..., 3:4] < 0, -q, q)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v``: express a B-frame vector (..., 3) in A for q = att(B/A)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    qv, qw = q[..., :3], q[..., 3:4]
    t = 2.0 * cross(qv, v)
    return v + qw * t + cross(qv, t)


def quat_angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, π] (rad) of a unit quaternion (..., 4) -> (...)."""
    q = np.asarray(q, dtype=float)
    vn = np.linalg.norm(q[..., :3], axis=-1)
    return 2.0 * np.arctan2(vn, np.abs(q[..., 3]))


def quat_error(q: np.ndarray, q_desired: np.ndarray) -> np.ndarray:
    """Error quaternion ``q* ⊗ q^d`` (seed A eq. 14): attitude of the desired frame in body."""
    return quat_multiply(quat_conjugate(q), q_desired)


def quat_kinematics(q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``q̇ = ½ q ⊗ [ω, 0]`` with ω (..., 3) in body axes (rad/s); returns (..., 4) in 1/s."""
    q = np.asarray(q, dtype=float)
    omega = np.asarray(omega, dtype=float)
    qv, qw = q[..., :3], q[..., 3:4]
    vec = 0.5 * (qw * omega + cross(qv, omega))
    scal = -0.5 * (qv * omega).sum(axis=-1, keepdims=True)
    return np.concatenate([vec, scal], axis=-1)


def quat_from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle_rad`` (...) about the unit ``axis`` (..., 3)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=-1)


def rotation_about_axis(axis_index: int, angle_rad: float) -> np.ndarray:
    """Active rotation matrix (3, 3) by ``angle_rad`` about body axis 1, 2 or 3."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    if axis_index == 1:
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis_index == 2:
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    if axis_index == 3:
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    raise ValueError(f"axis_index must be 1, 2 or 3, got {axis_index}")


# --------------------------------------------------------------------------- MRPs
def mrp_shadow(s: np.ndarray) -> np.ndarray:
    """The MRP set of the same rotation with ``|σ| ≤ 1`` (shadow switch ``σ → −σ/|σ|²``)."""
    s = np.asarray(s, dtype=float)
    n2 = (s * s).sum(axis=-1, keepdims=True)
    return np.where(n2 > 1.0, -s / np.maximum(n2, _EPS), s)


def mrp_from_quat(q: np.ndarray) -> np.ndarray:
    """MRP ``q_xyz / (1 + q_w)`` of a unit quaternion, in the set ``|σ| ≤ 1``."""
    q = np.asarray(q, dtype=float)
    # Choose the sign with q_w ≥ 0: this lands directly in |σ| ≤ 1.
    q = np.where(q[..., 3:4] < 0, -q, q)
    return q[..., :3] / (1.0 + q[..., 3:4])


def quat_from_mrp(s: np.ndarray) -> np.ndarray:
    """Unit quaternion of an MRP (..., 3): ``[2σ, 1 − σ²] / (1 + σ²)``."""
    s = np.asarray(s, dtype=float)
    n2 = (s * s).sum(axis=-1, keepdims=True)
    return np.concatenate([2.0 * s, 1.0 - n2], axis=-1) / (1.0 + n2)


def mrp_to_matrix(s: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of an MRP, same convention as :func:`quat_to_matrix`."""
    s = np.asarray(s, dtype=float)
    n2 = np.sum(s * s, axis=-1)[..., None, None]
    S = skew(s)
    eye = np.eye(3)
    # v_A = R v_B: the transpose of Schaub's [BN] = I + (8 S² − 4(1−σ²) S)/(1+σ²)².
    return eye + (8.0 * S @ S + 4.0 * (1.0 - n2) * S) / (1.0 + n2) ** 2


def mrp_add(s_RN: np.ndarray, s_BR: np.ndarray) -> np.ndarray:
    """σ_BN of the attitude B/N reached by R/N then B/R, in the set ``|σ| ≤ 1``."""
    q = quat_multiply(quat_from_mrp(s_RN), quat_from_mrp(s_BR))
    return mrp_from_quat(q)


def mrp_subtract(s_BN: np.ndarray, s_RN: np.ndarray) -> np.ndarray:
    """σ_BR, the attitude of B relative to R (the tracking error ``σ ⊖ σ^d``), ``|σ| ≤ 1``."""
    q = quat_multiply(quat_conjugate(quat_from_mrp(s_RN)), quat_from_mrp(s_BN))
    return mrp_from_quat(q)


def mrp_rate_matrix(s: np.ndarray) -> np.ndarray:
    """``G(σ) = ¼[(1 − σᵀσ) I + 2[σ×] + 2σσᵀ]`` (..., 3, 3), with ``σ̇ = G(σ) ω``."""
    s = np.asarray(s, dtype=float)
    n2 = np.sum(s * s, axis=-1)[..., None, None]
    return 0.25 * ((1.0 - n2) * np.eye(3) + 2.0 * skew(s) + 2.0 * s[..., :, None] * s[..., None, :])


def mrp_kinematics(s: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``σ̇ = G(σ) ω`` (..., 3) with ω in body axes (rad/s), without forming G."""
    s = np.asarray(s, dtype=float)
    omega = np.asarray(omega, dtype=float)
    n2 = (s * s).sum(axis=-1, keepdims=True)
    sw = (s * omega).sum(axis=-1, keepdims=True)
    return 0.25 * ((1.0 - n2) * omega + 2.0 * cross(s, omega) + 2.0 * sw * s)


def mrp_angle(s: np.ndarray) -> np.ndarray:
    """Principal rotation angle in [0, π] (rad) of an MRP (..., 3) -> (...)."""
    n = np.linalg.norm(mrp_shadow(s), axis=-1)
    return 4.0 * np.arctan(n)


# --------------------------------------------------------------------------- Euler angles
def euler321_to_quat(yaw_pitch_roll_rad: np.ndarray) -> np.ndarray:
    """Quaternion of the 3-2-1 sequence ``[ψ, θ, φ]`` (..., 3): yaw about 3, pitch about the
    new 2, roll about the newest 1 (intrinsic z-y'-x''). The matrix is ``R3(ψ) R2(θ) R1(φ)``.
    """
    a = np.asarray(yaw_pitch_roll_rad, dtype=float)
    z = np.zeros(a.shape[:-1])
    one = np.ones_like(z)
    qz = quat_from_axis_angle(np.stack([z, z, one], -1), a[..., 0])
    qy = quat_from_axis_angle(np.stack([z, one, z], -1), a[..., 1])
    qx = quat_from_axis_angle(np.stack([one, z, z], -1), a[..., 2])
    return quat_multiply(quat_multiply(qz, qy), qx)


def quat_to_euler321(q: np.ndarray) -> np.ndarray:
    """3-2-1 angles ``[ψ, θ, φ]`` (rad) of a unit quaternion; θ ∈ [−π/2, π/2]."""
    R = quat_to_matrix(q)
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([yaw, pitch, roll], axis=-1)


def euler321_to_mrp(yaw_pitch_roll_rad: np.ndarray) -> np.ndarray:
    """MRP (|σ| ≤ 1) of a 3-2-1 Euler sequence (rad)."""
    return mrp_from_quat(euler321_to_quat(yaw_pitch_roll_rad))


def mrp_to_euler321(s: np.ndarray) -> np.ndarray:
    """3-2-1 Euler angles (rad) of an MRP."""
    return quat_to_euler321(quat_from_mrp(s))
