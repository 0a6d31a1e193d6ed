"""Seed A's satellite tracking laws compiled (numba), per satellite, with the quaternion algebra
they need: the twins of :mod:`satform.control.tracking` (eqs. 13–14) that the compiled pipelines
use — the continuous one (:mod:`satform.sim.vs_kernel`) and the sampled controller
(:class:`satform.fsw.controllers.vs_tracking.VSTracking`) for large swarms
(:mod:`satform.control.swarm_laws`).

Each mirrors its numpy twin operation for operation (``tests/test_tracking_kernel.py``); vectors
are tuples (3 floats; quaternions 4, scalar-last, DESIGN A.2) within the kernels, (R, ·) arrays
of rows at their entry points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sim import plant_kernel
from ..sim.jit import drop_stale_numba_cache, inner, outer
from ..sim.plant_kernel import _rotate

drop_stale_numba_cache(__file__, [plant_kernel.__file__])  # numba checks only this file's own source


# --------------------------------------------------------------------------- the algebra
# Vectors are tuples (3 floats; quaternions 4, scalar-last; a rotation matrix 9, row-major), not
# scratch arrays: numba compiles tuple arithmetic in about half the time (measured), and the
# arithmetic is the same, operation for operation.
@njit(cache=True, inline="always")
def at3(a, i):
    """a[i], a[i + 1], a[i + 2] as a tuple."""
    return a[i], a[i + 1], a[i + 2]


@njit(cache=True, inline="always")
def at4(a, i):
    """a[i] … a[i + 3] as a tuple."""
    return a[i], a[i + 1], a[i + 2], a[i + 3]


@njit(cache=True, inline="always")
def vec3(a):
    """a[0], a[1], a[2] (an array row or a tuple) as a tuple."""
    return a[0], a[1], a[2]


@njit(cache=True, inline="always")
def quat4(a):
    """a[0] … a[3] (an array row or a tuple) as a tuple."""
    return a[0], a[1], a[2], a[3]


@inner
def quat_matrix(x, y, z, w):
    """R(q) (9-tuple, row-major); mirrors attitude.quat_to_matrix."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy))


@inner
def mv(M, v):
    """M v for M a (3, 3) array and v a 3-tuple."""
    return (M[0, 0] * v[0] + M[0, 1] * v[1] + M[0, 2] * v[2],
            M[1, 0] * v[0] + M[1, 1] * v[1] + M[1, 2] * v[2],
            M[2, 0] * v[0] + M[2, 1] * v[1] + M[2, 2] * v[2])


@inner
def rmv(R, v):
    """R v for R a 9-tuple (:func:`quat_matrix`) and v a 3-tuple."""
    return (R[0] * v[0] + R[1] * v[1] + R[2] * v[2],
            R[3] * v[0] + R[4] * v[1] + R[5] * v[2],
            R[6] * v[0] + R[7] * v[1] + R[8] * v[2])


@inner
def rmtv(R, v):
    """Rᵀ v for R a 9-tuple (:func:`quat_matrix`) and v a 3-tuple."""
    return (R[0] * v[0] + R[3] * v[1] + R[6] * v[2],
            R[1] * v[0] + R[4] * v[1] + R[7] * v[2],
            R[2] * v[0] + R[5] * v[1] + R[8] * v[2])


@inner
def cross3(a, b):
    """a × b of two 3-tuples; mirrors attitude.cross."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@inner
def quat_product(p, q):
    """p ⊗ q of two 4-tuples (Hamilton, scalar-last); mirrors attitude.quat_multiply."""
    c0 = p[1] * q[2] - p[2] * q[1]
    c1 = p[2] * q[0] - p[0] * q[2]
    c2 = p[0] * q[1] - p[1] * q[0]
    return (p[3] * q[0] + q[3] * p[0] + c0, p[3] * q[1] + q[3] * p[1] + c1, p[3] * q[2] + q[3] * p[2] + c2,
            p[3] * q[3] - (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]))


@inner
def error_quaternion(q, qd):
    """q* ⊗ q^d with its scalar part ≥ 0 (4-tuples; seed A eq. 14); mirrors
    control.tracking.error_quaternion."""
    e = quat_product((-q[0], -q[1], -q[2], q[3]), qd)
    if e[3] < 0.0:
        return -e[0], -e[1], -e[2], -e[3]
    return e


@inner
def rotate_conj(q, v):
    """R(q)ᵀ v (4-tuple q, 3-tuple v): attitude.quat_rotate of q's conjugate."""
    return _rotate(-q[0], -q[1], -q[2], q[3], v[0], v[1], v[2])


@inner
def relative_rate(q, w, rotating, w_frame):
    """ω_BO = ω − R(q)ᵀ ω_frame (body axes; 4-tuple q, 3-tuple w, w_frame (3,)); mirrors
    DesignModel.relative_rate."""
    if rotating:
        b = rotate_conj(q, vec3(w_frame))
        return w[0] - b[0], w[1] - b[1], w[2] - b[2]
    return w


@inner
def sq_distance(a, b):
    """‖a − b‖² of two 3-tuples."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return d0 * d0 + d1 * d1 + d2 * d2


# --------------------------------------------------------------------------- rows
@outer(nogil=True)
def rotate_in_body_rows(force, attitude, rotation, out, r0, r1):
    """f ↦ R(q) M R(q)ᵀ f (a frame-axes vector turned by M (3, 3) in body axes: seed A eqs.
    45–46) for rows r0 … r1 − 1 of force (R, 3) and attitude (R, 4) into out (R, 3); mirrors
    collision._rotate_in_body. No GIL."""
    for r in range(r0, r1):
        q = attitude[r]
        R = quat_matrix(q[0], q[1], q[2], q[3])
        out[r, 0], out[r, 1], out[r, 2] = rmv(R, mv(rotation, rmtv(R, vec3(force[r]))))


@outer(nogil=True)
def rotate_conj_rows(attitude, v, out, r0, r1):
    """R(q)ᵀ v for rows r0 … r1 − 1 of attitude (R, 4) and v (R, 3) into out (R, 3): a
    frame-axes vector in body axes (attitude.quat_rotate of the conjugate, to the bit). No GIL."""
    for r in range(r0, r1):
        out[r, 0], out[r, 1], out[r, 2] = rotate_conj(quat4(attitude[r]), vec3(v[r]))


# --------------------------------------------------------------------------- the laws (eq. 13)
@njit(cache=True, inline="always")
def tracking_force(s, v, s_d, v_d, a_d, m, K_r, K_v, cap):
    """f = m [a^d − K_r (s − s^d) − K_v (v − v^d)] (seed A eq. 13; N, reference frame; a
    3-tuple), the position error seen by K_r capped at ``cap`` (m; inf: none); the vectors are
    array rows or tuples. Mirrors control.tracking.tracking_force and VSTracking._tracked_position."""
    if math.isinf(cap):
        e = (s[0] - s_d[0], s[1] - s_d[1], s[2] - s_d[2])
    else:
        g0, g1, g2 = s_d[0] - s[0], s_d[1] - s[1], s_d[2] - s[2]
        norm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        longer = cap if cap > norm else norm  # max(norm, cap), min(1, ·): Python's, without their overloads
        ratio = cap / longer
        scale = ratio if ratio < 1.0 else 1.0
        e = (s[0] - (s[0] + g0 * scale), s[1] - (s[1] + g1 * scale), s[2] - (s[2] + g2 * scale))
    t1 = mv(K_r, e)
    t2 = mv(K_v, (v[0] - v_d[0], v[1] - v_d[1], v[2] - v_d[2]))
    return m * (a_d[0] - t1[0] - t2[0]), m * (a_d[1] - t1[1] - t2[1]), m * (a_d[2] - t1[2] - t2[2])


@njit(cache=True, inline="always")
def tracking_torque(J, w_dot_d, w, w_d, q, q_d, k_q, K_omega):
    """τ = J R_e ω̇^d + ½ ω × J (ω + R_e ω^d) + k_q q⃗_e − K_ω (ω − R_e ω^d) (seed A eqs. 13–14;
    N·m, body axes; a 3-tuple) for 3-tuples w_dot_d, w, w_d and 4-tuples q, q_d; mirrors
    control.tracking.tracking_torque."""
    qe = error_quaternion(q, q_d)
    R_e = quat_matrix(qe[0], qe[1], qe[2], qe[3])
    w_dB = rmv(R_e, w_d)
    t1 = mv(J, rmv(R_e, w_dot_d))
    h = cross3(w, mv(J, (w[0] + w_dB[0], w[1] + w_dB[1], w[2] + w_dB[2])))
    k = mv(K_omega, (w[0] - w_dB[0], w[1] - w_dB[1], w[2] - w_dB[2]))
    return ((t1[0] + 0.5 * h[0]) + k_q * qe[0] - k[0], (t1[1] + 0.5 * h[1]) + k_q * qe[1] - k[1],
            (t1[2] + 0.5 * h[2]) + k_q * qe[2] - k[2])


@njit(cache=True, inline="always")
def inertial_rate_feed_forward(w_d, w_dot_d, q_d, w_frame):
    """ω^d_I = ω^d + R_DO ω_OI and its derivative ω̇^d − ω^d × R_DO ω_OI (3-tuples, D axes): the
    desired rate fed forward on inertial rates (q_d the desired attitude, w_frame (3,))."""
    frame_D = rotate_conj(q_d, vec3(w_frame))
    t1 = cross3(w_d, frame_D)
    return ((w_d[0] + frame_D[0], w_d[1] + frame_D[1], w_d[2] + frame_D[2]),
            (w_dot_d[0] - t1[0], w_dot_d[1] - t1[1], w_dot_d[2] - t1[2]))


# --------------------------------------------------------------------------- whole swarms
@outer(nogil=True)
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
    for r in range(r0, r1):
        i = r % n
        f = tracking_force(position[r], velocity[r], desired_position[r], desired_velocity[r], acceleration[r],
                           mass[i], K_r[i], K_v[i], cap)
        force[r, 0] = f[0] - mass[i] * natural[r, 0]
        force[r, 1] = f[1] - mass[i] * natural[r, 1]
        force[r, 2] = f[2] - mass[i] * natural[r, 2]
        q, q_d = quat4(attitude[r]), quat4(desired_attitude[r])
        w_d, w_dot_d = vec3(desired_rate[r]), vec3(rate_dot[r])
        if cancel_rates and rotating:
            w_d, w_dot_d = inertial_rate_feed_forward(w_d, w_dot_d, q_d, w_frame)
            w = vec3(angular_velocity[r])
        else:
            w = relative_rate(q, vec3(angular_velocity[r]), rotating, w_frame)
        torque[r, 0], torque[r, 1], torque[r, 2] = tracking_torque(J[i], w_dot_d, w, w_d, q, q_d, k_q[i],
                                                                   K_omega[i])


@njit(cache=True, inline="always")  # one call site: no layer of its own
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


@outer
def sum_formations(n, terms, E):
    """E[m] = Σ of the terms (M·n,) of formation m, in row order."""
    for m in range(E.shape[0]):
        total = 0.0
        for r in range(m * n, (m + 1) * n):
            total += terms[r]
        E[m] = total


@outer(nogil=True)
def formation_error_terms(position, velocity, attitude, angular_velocity, desired_position, desired_velocity,
                          desired_attitude, desired_rate, rotating, w_frame, terms, r0, r1):
    """Each row's term of :func:`formation_errors` into ``terms`` (rows r0 … r1 − 1; no GIL)."""
    for r in range(r0, r1):
        q, q_d = quat4(attitude[r]), quat4(desired_attitude[r])
        w_rel = relative_rate(q, vec3(angular_velocity[r]), rotating, w_frame)
        qe = error_quaternion(q, q_d)
        w_dB = rmv(quat_matrix(qe[0], qe[1], qe[2], qe[3]), vec3(desired_rate[r]))
        dot = q[0] * q_d[0] + q[1] * q_d[1] + q[2] * q_d[2] + q[3] * q_d[3]
        sign = -1.0 if dot < 0.0 else 1.0
        eq = 0.0
        for j in range(4):
            d = attitude[r, j] - sign * desired_attitude[r, j]
            eq += d * d
        terms[r] = sq_distance(vec3(position[r]), vec3(desired_position[r])) + \
            sq_distance(vec3(velocity[r]), vec3(desired_velocity[r])) + eq + sq_distance(w_rel, w_dB)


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
