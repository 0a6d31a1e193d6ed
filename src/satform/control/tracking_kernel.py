"""Seed A's satellite tracking laws compiled (numba), per satellite, with the quaternion algebra
they need: the twins of :mod:`satform.control.tracking` (eqs. 13–14) that the compiled pipelines
use — the continuous one (:mod:`satform.sim.vs_kernel`) and the sampled controller
(:class:`satform.fsw.controllers.vs_tracking.VSTracking`) for large swarms
(:mod:`satform.control.swarm_laws`).

Each mirrors its numpy twin operation for operation (``tests/test_tracking_kernel.py``); vectors
are (3,) arrays written into ``out``, quaternions scalar-last (DESIGN A.2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sim import plant_kernel
from ..sim.environment_kernels import drop_stale_numba_cache
from ..sim.jit import inner
from ..sim.plant_kernel import _rotate

drop_stale_numba_cache(__file__, [plant_kernel.__file__])  # numba checks only this file's own source

@inner
def quat_matrix(x, y, z, w, R):
    """R(q) into R (3, 3); mirrors attitude.quat_to_matrix."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)


@inner
def mv(M, v, out):
    """M v into out (3,)."""
    for r in range(3):
        out[r] = M[r, 0] * v[0] + M[r, 1] * v[1] + M[r, 2] * v[2]


@inner
def mtv(M, v, out):
    """Mᵀ v into out (3,)."""
    for r in range(3):
        out[r] = M[0, r] * v[0] + M[1, r] * v[1] + M[2, r] * v[2]


@njit(cache=True, nogil=True)
def rotate_in_body_rows(force, attitude, rotation, out, r0, r1):
    """f ↦ R(q) M R(q)ᵀ f (a frame-axes vector turned by M (3, 3) in body axes: seed A eqs.
    45–46) for rows r0 … r1 − 1 of force (R, 3) and attitude (R, 4) into out (R, 3); mirrors
    collision._rotate_in_body. No GIL."""
    R, body, turned = np.empty((3, 3)), np.empty(3), np.empty(3)
    for r in range(r0, r1):
        q = attitude[r]
        quat_matrix(q[0], q[1], q[2], q[3], R)
        mtv(R, force[r], body)
        mv(rotation, body, turned)
        mv(R, turned, out[r])


@inner
def cross3(a, b, out):
    """a × b into out (3,); mirrors attitude.cross."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@inner
def quat_product(p, q, out):
    """p ⊗ q into out (4,) (Hamilton, scalar-last); mirrors attitude.quat_multiply."""
    c0 = p[1] * q[2] - p[2] * q[1]
    c1 = p[2] * q[0] - p[0] * q[2]
    c2 = p[0] * q[1] - p[1] * q[0]
    out[0] = p[3] * q[0] + q[3] * p[0] + c0
    out[1] = p[3] * q[1] + q[3] * p[1] + c1
    out[2] = p[3] * q[2] + q[3] * p[2] + c2
    out[3] = p[3] * q[3] - (p[0] * q[0] + p[1] * q[1] + p[2] * q[2])


@inner
def error_quaternion(q, qd, out):
    """q* ⊗ q^d with its scalar part ≥ 0 into out (4,) (seed A eq. 14); mirrors
    control.tracking.error_quaternion."""
    p0, p1, p2, p3 = -q[0], -q[1], -q[2], q[3]  # q*, then quat_product's arithmetic (no scratch)
    c0 = p1 * qd[2] - p2 * qd[1]
    c1 = p2 * qd[0] - p0 * qd[2]
    c2 = p0 * qd[1] - p1 * qd[0]
    out[0] = p3 * qd[0] + qd[3] * p0 + c0
    out[1] = p3 * qd[1] + qd[3] * p1 + c1
    out[2] = p3 * qd[2] + qd[3] * p2 + c2
    out[3] = p3 * qd[3] - (p0 * qd[0] + p1 * qd[1] + p2 * qd[2])
    if out[3] < 0.0:
        for j in range(4):
            out[j] = -out[j]


@inner
def rotate_conj(q, v, out):
    """R(q)ᵀ v into out (3,): attitude.quat_rotate of q's conjugate."""
    out[0], out[1], out[2] = _rotate(-q[0], -q[1], -q[2], q[3], v[0], v[1], v[2])


@njit(cache=True, nogil=True)
def rotate_conj_rows(attitude, v, out, r0, r1):
    """R(q)ᵀ v for rows r0 … r1 − 1 of attitude (R, 4) and v (R, 3) into out (R, 3): a
    frame-axes vector in body axes (attitude.quat_rotate of the conjugate, to the bit). No GIL."""
    for r in range(r0, r1):
        rotate_conj(attitude[r], v[r], out[r])


@inner
def relative_rate(q, w, rotating, w_frame, out):
    """ω_BO = ω − R(q)ᵀ ω_frame (body axes) into out; mirrors DesignModel.relative_rate."""
    if rotating:
        rotate_conj(q, w_frame, out)
        out[0], out[1], out[2] = w[0] - out[0], w[1] - out[1], w[2] - out[2]
    else:
        out[0], out[1], out[2] = w[0], w[1], w[2]


@njit(cache=True, inline="always")
def tracking_force(s, v, s_d, v_d, a_d, m, K_r, K_v, cap, e, t1, t2, out):
    """f = m [a^d − K_r (s − s^d) − K_v (v − v^d)] (seed A eq. 13), the position error seen by
    K_r capped at ``cap`` (m; inf: none), into out (N, reference frame); e, t1, t2 are (3,)
    scratch. Mirrors control.tracking.tracking_force and VSTracking._tracked_position."""
    if math.isinf(cap):
        for j in range(3):
            e[j] = s[j] - s_d[j]
    else:
        g0, g1, g2 = s_d[0] - s[0], s_d[1] - s[1], s_d[2] - s[2]
        norm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        scale = min(1.0, cap / max(norm, cap))
        e[0], e[1], e[2] = s[0] - (s[0] + g0 * scale), s[1] - (s[1] + g1 * scale), s[2] - (s[2] + g2 * scale)
    mv(K_r, e, t1)
    for j in range(3):
        e[j] = v[j] - v_d[j]
    mv(K_v, e, t2)
    for j in range(3):
        out[j] = m * (a_d[j] - t1[j] - t2[j])


@njit(cache=True, inline="always")
def tracking_torque(J, w_dot_d, w, w_d, q, q_d, k_q, K_omega, qe, R_e, w_dB, wd_B, h, t1, t2, out):
    """τ = J R_e ω̇^d + ½ ω × J (ω + R_e ω^d) + k_q q⃗_e − K_ω (ω − R_e ω^d) (seed A eqs. 13–14)
    into out (body axes); mirrors control.tracking.tracking_torque."""
    error_quaternion(q, q_d, qe)
    quat_matrix(qe[0], qe[1], qe[2], qe[3], R_e)
    mv(R_e, w_d, w_dB)
    mv(R_e, w_dot_d, wd_B)
    mv(J, wd_B, t1)
    for j in range(3):
        h[j] = w[j] + w_dB[j]
    mv(J, h, t2)
    cross3(w, t2, h)
    for j in range(3):
        t2[j] = w[j] - w_dB[j]
    mv(K_omega, t2, w_dB)
    for j in range(3):
        out[j] = (t1[j] + 0.5 * h[j]) + k_q * qe[j] - w_dB[j]


# --------------------------------------------------------------------------- whole swarms
@njit(cache=True, nogil=True)
def tracking_commands(n, position, velocity, attitude, angular_velocity, desired_position, desired_velocity,
                      desired_attitude, desired_rate, acceleration, rate_dot, mass, J, K_r, K_v, K_omega, k_q, cap,
                      natural, cancel_rates, rotating, w_frame, force, torque, r0, r1):
    """Seed A eq. 13 for R = M·n satellites at once (rows of (R, ·) arrays, satellite r % n):
    VSTracking.command's force (N, reference frame; minus m times the design model's
    ``natural`` acceleration (R, 3), zeros when it is not cancelled) and torque (N·m, body axes)
    into ``force``, ``torque`` (R, 3). The torque acts on rates relative to the frame, or with
    ``cancel_rates`` on inertial rates with the frame's rate fed forward. mass (n,), J, K_r,
    K_v, K_omega (n, 3, 3), k_q (n,), cap (m; inf: none); w_frame (3,) where ``rotating``. Rows
    r0 … r1 − 1 only, without the GIL (:func:`satform.sim.threads.over_satellites`)."""
    e, t1, t2, f = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    qe, R_e, w_dB, wd_B, h = np.empty(4), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
    w, w_d, w_dot_d, frame_D, tau = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for r in range(r0, r1):
        i = r % n
        tracking_force(position[r], velocity[r], desired_position[r], desired_velocity[r], acceleration[r], mass[i],
                       K_r[i], K_v[i], cap, e, t1, t2, f)
        for j in range(3):
            force[r, j] = f[j] - mass[i] * natural[r, j]
            w_d[j], w_dot_d[j] = desired_rate[r, j], rate_dot[r, j]
        q = attitude[r]
        if cancel_rates and rotating:  # ω^d_I = ω^d + R_DO ω_OI, its derivative −ω^d × R_DO ω_OI
            rotate_conj(desired_attitude[r], w_frame, frame_D)
            cross3(w_d, frame_D, t1)
            for j in range(3):
                w_dot_d[j] = w_dot_d[j] - t1[j]
                w_d[j] = w_d[j] + frame_D[j]
                w[j] = angular_velocity[r, j]
        else:
            relative_rate(q, angular_velocity[r], rotating, w_frame, w)
        tracking_torque(J[i], w_dot_d, w, w_d, q, desired_attitude[r], k_q[i], K_omega[i], qe, R_e, w_dB, wd_B, h,
                        t1, t2, tau)
        for j in range(3):
            torque[r, j] = tau[j]


@inner
def formation_errors(n, position, velocity, attitude, angular_velocity, desired_position, desired_velocity,
                     desired_attitude, desired_rate, rotating, w_frame, E):
    """The formation error E of seed A eqs. 15–17 of each of M formations into E (M,), the rows
    (M·n, ·) as in :func:`tracking_commands`: Σ_i ‖s_i − s^d_i‖² + ‖v_i − v^d_i‖² + ‖q_i − q^d_i‖²
    (q^d_i's sign aligned) + ‖ω_BO,i − R(q_e) ω^d_i‖² (the desired rate in body axes, as the
    guidance compares them); mirrors virtual_structure.formation_error with
    guidance.desired_rate_in_body."""
    terms = np.empty(position.shape[0])
    formation_error_terms(position, velocity, attitude, angular_velocity, desired_position, desired_velocity,
                          desired_attitude, desired_rate, rotating, w_frame, terms, 0, position.shape[0])
    sum_formations(n, terms, E)


@njit(cache=True)
def sum_formations(n, terms, E):
    """E[m] = Σ of the terms (M·n,) of formation m, in row order."""
    for m in range(E.shape[0]):
        total = 0.0
        for r in range(m * n, (m + 1) * n):
            total += terms[r]
        E[m] = total


@njit(cache=True, nogil=True)
def formation_error_terms(position, velocity, attitude, angular_velocity, desired_position, desired_velocity,
                          desired_attitude, desired_rate, rotating, w_frame, terms, r0, r1):
    """Each row's term of :func:`formation_errors` into ``terms`` (rows r0 … r1 − 1; no GIL)."""
    qe, R_e, w_rel, w_dB = np.empty(4), np.empty((3, 3)), np.empty(3), np.empty(3)
    for r in range(r0, r1):
        q, q_d = attitude[r], desired_attitude[r]
        relative_rate(q, angular_velocity[r], rotating, w_frame, w_rel)
        error_quaternion(q, q_d, qe)
        quat_matrix(qe[0], qe[1], qe[2], qe[3], R_e)
        mv(R_e, desired_rate[r], w_dB)
        dot = q[0] * q_d[0] + q[1] * q_d[1] + q[2] * q_d[2] + q[3] * q_d[3]
        sign = -1.0 if dot < 0.0 else 1.0
        eq = 0.0
        for j in range(4):
            d = q[j] - sign * q_d[j]
            eq += d * d
        terms[r] = sq_distance(position[r], desired_position[r]) + sq_distance(velocity[r], desired_velocity[r]) + \
            eq + sq_distance(w_rel, w_dB)


@inner
def sq_distance(a, b):
    """‖a − b‖² of two 3-vectors."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return d0 * d0 + d1 * d1 + d2 * d2


def per_satellite_matrix(K, n: int) -> np.ndarray:
    """A tracking gain as (n, 3, 3): a scalar (× I), per-satellite scalars (n,), a matrix, or
    per-satellite matrices (control.tracking.apply_gain's readings)."""
    K = np.asarray(K, dtype=float)
    if K.ndim >= 2 and K.shape[-2:] == (3, 3):
        return np.array(np.broadcast_to(K, (n, 3, 3)), order="C")  # writable: one array type to compile for
    return np.ascontiguousarray(np.broadcast_to(K, (n,))[:, None, None] * np.eye(3))


def rows(a, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape`` (…, n, k) and laid out as contiguous, writable rows (M·n, k)
    (a view where it already is; writable, so the kernels see one array type and compile once)."""
    b = np.asarray(a, dtype=float)
    if b.shape != tuple(shape) or not (b.flags.c_contiguous and b.flags.writeable):
        b = np.array(np.broadcast_to(b, shape), dtype=float, order="C")
    return b.reshape(-1, shape[-1])
