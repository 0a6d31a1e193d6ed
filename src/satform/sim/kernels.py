"""Compiled fast path: the whole fixed-step RK4 run of independent rigid bodies in numba.

Scope: rigid bodies in an inertial reference frame with free translation and no environment
torque (no gravity gradient, no disturbance), quaternion or MRP attitude, under a
*decentralized* sampled torque law held by zero-order hold: no control, or the MRP feedback
regulator of :mod:`satform.control.mrp_feedback`. Such satellites do not interact, so the
kernel runs each satellite's whole trajectory in turn (time innermost, the state in a
13-number local array) instead of stepping all satellites together through numpy: no Python
per step, no temporaries.

It reproduces the numpy path operation for operation — the same RK4 stage formulas
(:func:`satform.sim.engine._run_rk4`), the same derivative (:meth:`satform.dynamics.plant.Plant.derivative`),
the same normalization after each step and the same sample/record order — so the two agree to
round-off (tests/test_kernels.py). Records are taken at step k when ``k % record_every == 0``
and at the last step; the law is sampled when ``k % sample_every == 0``, before recording.

Compiled with ``cache=True``: the first run on a machine compiles (a few seconds) and stores
the machine code beside this file; later processes load it (tens of ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..attitude import quat_from_mrp
from .jit import drop_stale_numba_cache, inner, kernel_array, outer

__all__ = ["LAW_NONE", "LAW_MRP_FEEDBACK", "MRPFeedbackLaw", "run_rigid_bodies",
           "rigid_body_rk4", "warm_up"]

drop_stale_numba_cache(__file__)  # compiled with sim.jit's options: dropped when they change

LAW_NONE = 0  # zero force and torque
LAW_MRP_FEEDBACK = 1  # satform.control.mrp_feedback.mrp_feedback_torque


@dataclass(frozen=True)
class MRPFeedbackLaw:
    """Parameters of the MRP feedback law for the kernel: σ_RN (N, 3), K (N,) N·m,
    P (N,) N·m·s, per-axis torque limit (N·m, None for none)."""

    desired_mrp: np.ndarray
    K: np.ndarray
    P: np.ndarray
    torque_limit_Nm: float | None = None


# --------------------------------------------------------------------------- per-satellite pieces
@inner
def _derivative(y, ia, A, J, Jinv, tau, dy):
    """dy/dt of one satellite's state y = [r (3), v (3), attitude (A), ω (3)], free translation
    with no force, Euler's equation with body torque ``tau``; mirrors Plant.derivative."""
    iw = ia + A
    w0, w1, w2 = y[iw], y[iw + 1], y[iw + 2]
    dy[0], dy[1], dy[2] = y[3], y[4], y[5]
    dy[3] = dy[4] = dy[5] = 0.0
    h0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    h1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    h2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    r0 = tau[0] - (w1 * h2 - w2 * h1)
    r1 = tau[1] - (w2 * h0 - w0 * h2)
    r2 = tau[2] - (w0 * h1 - w1 * h0)
    dy[iw] = Jinv[0, 0] * r0 + Jinv[0, 1] * r1 + Jinv[0, 2] * r2
    dy[iw + 1] = Jinv[1, 0] * r0 + Jinv[1, 1] * r1 + Jinv[1, 2] * r2
    dy[iw + 2] = Jinv[2, 0] * r0 + Jinv[2, 1] * r1 + Jinv[2, 2] * r2
    attitude_kinematics(y, ia, A, w0, w1, w2, dy)


@njit(cache=True, inline="always")
def attitude_kinematics(y, ia, A, w0, w1, w2, dy):
    """The attitude y[ia:ia+A]'s rate into dy for the body rate ω (relative to the frame, body
    axes); mirrors attitude.quat_kinematics (A = 4) and attitude.mrp_kinematics (A = 3)."""
    a0, a1, a2 = y[ia], y[ia + 1], y[ia + 2]
    c0, c1, c2 = a1 * w2 - a2 * w1, a2 * w0 - a0 * w2, a0 * w1 - a1 * w0
    if A == 4:  # q̇ = ½ q ⊗ [ω, 0]
        qw = y[ia + 3]
        dy[ia] = 0.5 * (qw * w0 + c0)
        dy[ia + 1] = 0.5 * (qw * w1 + c1)
        dy[ia + 2] = 0.5 * (qw * w2 + c2)
        dy[ia + 3] = -0.5 * (a0 * w0 + a1 * w1 + a2 * w2)
    else:  # σ̇ = ¼[(1 − σ²) ω + 2 σ × ω + 2 (σ·ω) σ]
        n2 = a0 * a0 + a1 * a1 + a2 * a2
        sw = a0 * w0 + a1 * w1 + a2 * w2
        dy[ia] = 0.25 * ((1.0 - n2) * w0 + 2.0 * c0 + 2.0 * sw * a0)
        dy[ia + 1] = 0.25 * ((1.0 - n2) * w1 + 2.0 * c1 + 2.0 * sw * a1)
        dy[ia + 2] = 0.25 * ((1.0 - n2) * w2 + 2.0 * c2 + 2.0 * sw * a2)


@inner
def normalize_attitude(y, ia, A):
    """Unit quaternion, or the MRP shadow set (|σ| ≤ 1), in place; mirrors Plant.normalize."""
    if A == 4:
        n = math.sqrt(y[ia] * y[ia] + y[ia + 1] * y[ia + 1] + y[ia + 2] * y[ia + 2] + y[ia + 3] * y[ia + 3])
        for j in range(4):
            y[ia + j] = y[ia + j] / n
    else:
        n2 = y[ia] * y[ia] + y[ia + 1] * y[ia + 1] + y[ia + 2] * y[ia + 2]
        if n2 > 1.0:  # (numpy's floor of 1e-300 on n2, there for its discarded branch, cannot act here)
            for j in range(3):
                y[ia + j] = -y[ia + j] / n2


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _rk4_step(y, h, ia, A, J, Jinv, tau, k1, k2, k3, k4, tmp):
    """One classical RK4 step of length h in place, torque held; mirrors engine._run_rk4."""
    m = y.shape[0]
    _derivative(y, ia, A, J, Jinv, tau, k1)
    for j in range(m):
        tmp[j] = y[j] + 0.5 * h * k1[j]
    _derivative(tmp, ia, A, J, Jinv, tau, k2)
    for j in range(m):
        tmp[j] = y[j] + 0.5 * h * k2[j]
    _derivative(tmp, ia, A, J, Jinv, tau, k3)
    for j in range(m):
        tmp[j] = y[j] + h * k3[j]
    _derivative(tmp, ia, A, J, Jinv, tau, k4)
    c = h / 6.0
    for j in range(m):
        y[j] = y[j] + c * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    normalize_attitude(y, ia, A)


@inner
def _mrp_from_quat_into(q0, q1, q2, q3, out):
    """MRP (|σ| ≤ 1) of a unit quaternion; mirrors attitude.mrp_from_quat."""
    if q3 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    d = 1.0 + q3
    out[0], out[1], out[2] = q0 / d, q1 / d, q2 / d


@inner
def _mrp_error(s, qr, out):
    """σ_BR = σ_BN ⊖ σ_RN through quaternions, qr = q(σ_RN); mirrors attitude.mrp_subtract."""
    n2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
    d = 1.0 + n2
    b0, b1, b2, b3 = 2.0 * s[0] / d, 2.0 * s[1] / d, 2.0 * s[2] / d, (1.0 - n2) / d
    p0, p1, p2, p3 = -qr[0], -qr[1], -qr[2], qr[3]  # conj(q_RN) ⊗ q_BN
    e0 = p3 * b0 + b3 * p0 + (p1 * b2 - p2 * b1)
    e1 = p3 * b1 + b3 * p1 + (p2 * b0 - p0 * b2)
    e2 = p3 * b2 + b3 * p2 + (p0 * b1 - p1 * b0)
    e3 = p3 * b3 - (p0 * b0 + p1 * b1 + p2 * b2)
    _mrp_from_quat_into(e0, e1, e2, e3, out)


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _mrp_feedback(y, ia, A, J, qr, K, P, tau_max, sig, err, tau):
    """L = −K σ_BR − P ω + ω × Jω, clipped per axis; mirrors control.mrp_feedback."""
    iw = ia + A
    if A == 4:
        _mrp_from_quat_into(y[ia], y[ia + 1], y[ia + 2], y[ia + 3], sig)
    else:
        sig[0], sig[1], sig[2] = y[ia], y[ia + 1], y[ia + 2]
    _mrp_error(sig, qr, err)
    w0, w1, w2 = y[iw], y[iw + 1], y[iw + 2]
    h0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    h1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    h2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    tau[0] = -K * err[0] - P * w0 + (w1 * h2 - w2 * h1)
    tau[1] = -K * err[1] - P * w1 + (w2 * h0 - w0 * h2)
    tau[2] = -K * err[2] - P * w2 + (w0 * h1 - w1 * h0)
    if tau_max < math.inf:
        for j in range(3):
            tau[j] = min(max(tau[j], -tau_max), tau_max)


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _record(y, ia, A, tau, r, b, i, rec_pos, rec_vel, rec_att, rec_w, rec_tau):
    for j in range(3):
        rec_pos[r, b, i, j] = y[j]
        rec_vel[r, b, i, j] = y[3 + j]
        rec_w[r, b, i, j] = y[ia + A + j]
        rec_tau[r, b, i, j] = tau[j]
    for j in range(A):
        rec_att[r, b, i, j] = y[ia + j]


@inner
def _is_finite(y):
    for j in range(y.shape[0]):
        if not math.isfinite(y[j]):
            return False
    return True


# --------------------------------------------------------------------------- the kernel
@outer
def rigid_body_rk4(pos, vel, att, omega, tau, inertia, inertia_inv, law, desired_quat, K, P, tau_max,
                   h, n_steps, k_begin, k_end, record_every, sample_every,
                   rec_pos, rec_vel, rec_att, rec_omega, rec_tau, bad_step):
    """Advance every satellite over steps ``k_begin ≤ k < k_end`` (and sample/record at
    ``k = n_steps`` when ``k_end > n_steps``), in place.

    Parameters
    ----------
    pos, vel : ndarray, shape (B, N, 3)
        Position (m) and velocity (m/s), reference frame; updated in place.
    att : ndarray, shape (B, N, A)
        Attitude, unit quaternion (A = 4, scalar last) or MRP (A = 3); updated in place.
    omega : ndarray, shape (B, N, 3)
        Inertial body rate, body axes (rad/s); updated in place.
    tau : ndarray, shape (B, N, 3)
        Held control torque, body axes (N·m); updated in place at each sample.
    inertia, inertia_inv : ndarray, shape (N, 3, 3)
        J and J⁻¹, body axes (kg·m², 1/(kg·m²)).
    law : int
        LAW_NONE or LAW_MRP_FEEDBACK.
    desired_quat : ndarray, shape (N, 4)
        q(σ_RN) of the reference attitudes (MRP feedback).
    K, P : ndarray, shape (N,)
        Gains, N·m and N·m·s (MRP feedback).
    tau_max : float
        Per-axis torque limit, N·m (inf for none).
    h : float
        Step, s.
    n_steps, k_begin, k_end, record_every, sample_every : int
        Total steps of the run, this chunk's step range, and the record and sample periods in
        steps (sample_every = 0: never sample).
    rec_pos, rec_vel, rec_omega, rec_tau : ndarray, shape (T, B, N, 3)
        Records, written at record steps (index = number of earlier record steps).
    rec_att : ndarray, shape (T, B, N, A)
        Attitude records, as the plant keeps it.
    bad_step : ndarray, shape (B, N), int64
        Set to the step after which a satellite's state was found non-finite (−1: never);
        that satellite then stops.
    """
    B, N, A = att.shape
    ia = 6
    m = 9 + A
    y = np.empty(m)
    k1, k2, k3, k4, tmp = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    sig, err, u = np.empty(3), np.empty(3), np.empty(3)
    last = min(k_end, n_steps + 1)
    for b in range(B):
        for i in range(N):
            if bad_step[b, i] >= 0:
                continue
            for j in range(3):
                y[j], y[3 + j], y[ia + A + j], u[j] = pos[b, i, j], vel[b, i, j], omega[b, i, j], tau[b, i, j]
            for j in range(A):
                y[ia + j] = att[b, i, j]
            J, Jinv, qr = inertia[i], inertia_inv[i], desired_quat[i]
            r = (k_begin + record_every - 1) // record_every
            for k in range(k_begin, last):
                if law == LAW_MRP_FEEDBACK and sample_every > 0 and k % sample_every == 0:
                    _mrp_feedback(y, ia, A, J, qr, K[i], P[i], tau_max, sig, err, u)
                if k % record_every == 0 or k == n_steps:
                    _record(y, ia, A, u, r, b, i, rec_pos, rec_vel, rec_att, rec_omega, rec_tau)
                    r += 1
                if k == n_steps:
                    break
                _rk4_step(y, h, ia, A, J, Jinv, u, k1, k2, k3, k4, tmp)
                if (k % 64 == 0 or k == n_steps - 1) and not _is_finite(y):
                    bad_step[b, i] = k + 1
                    break
            for j in range(3):
                pos[b, i, j], vel[b, i, j], omega[b, i, j], tau[b, i, j] = y[j], y[3 + j], y[ia + A + j], u[j]
            for j in range(A):
                att[b, i, j] = y[ia + j]


# --------------------------------------------------------------------------- driver
def _n_records(n_steps: int, record_every: int) -> int:
    return n_steps // record_every + 1 + (1 if n_steps % record_every else 0)


def _law_arrays(law, n: int):
    if law is None:
        return LAW_NONE, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), np.zeros(n), np.zeros(n), math.inf
    limit = math.inf if law.torque_limit_Nm is None else float(law.torque_limit_Nm)
    return (LAW_MRP_FEEDBACK, np.ascontiguousarray(quat_from_mrp(law.desired_mrp)),
            np.ascontiguousarray(law.K, dtype=float), np.ascontiguousarray(law.P, dtype=float), limit)


#: Satellite-steps per kernel call (about 0.5 s of work): the engine returns to Python between calls, so
#: Ctrl-C stops a compiled run within a call's time and a progress bar moves.
CHUNK_SATELLITE_STEPS = 2_000_000


def _chunks(n_steps: int, record_every: int, progress, n_bodies: int = 1) -> list[tuple[int, int]]:
    """Step ranges of the kernel calls: at most CHUNK_SATELLITE_STEPS satellite-steps each (and 50
    or more when a progress bar listens); the last range includes the final sample/record at
    k = n_steps. The ranges are whole numbers of records where a record interval fits in that
    bound (few calls: each costs a dispatch), else they end between records: the kernels count
    records and samples from ``k_begin`` and hold the torque across calls, so a long record
    interval does not make a long, uninterruptible call."""
    cap = max(1, CHUNK_SATELLITE_STEPS // max(n_bodies, 1))
    size = cap if progress is None else max(1, min(cap, -(-n_steps // 50)))
    if record_every <= cap:
        size = max(record_every, (size // record_every) * record_every)
    bounds = list(range(0, n_steps, size)) + [n_steps + 1]
    return list(zip(bounds[:-1], bounds[1:]))


def run_rigid_bodies(plant, x0: np.ndarray, duration_s: float, step_s: float, record_every: int,
                     sample_every: int, law: MRPFeedbackLaw | None = None, progress=None):
    """Run the kernel on a plant's flat initial state and return what the engine records.

    Parameters
    ----------
    plant : satform.dynamics.plant.Plant
        Rigid bodies in an inertial frame with no forces or torques (see :mod:`satform.sim.compiled`).
    x0 : ndarray, shape (n,) or (B, n)
        Normalized initial plant state (flat layout of :class:`~satform.dynamics.plant.Plant`).
    duration_s, step_s : float
        Run length and RK4 step, s (a whole number of steps).
    record_every, sample_every : int
        Record and sample periods in steps (sample_every = 0: the law is never sampled).
    law : MRPFeedbackLaw, optional
        The sampled law; None for no control.
    progress : callable, optional
        ``progress(t_s, duration_s)``, called between chunks of the run.

    Returns
    -------
    times : ndarray, shape (T,)
        Record times, s.
    records : dict of ndarray
        ``position``, ``velocity``, ``force`` (T, [B,] N, 3) in the reference frame,
        ``attitude`` (T, [B,] N, 4) quaternion, ``angular_velocity`` and ``torque`` (T, [B,] N, 3)
        in body axes.
    torque : ndarray, shape ([B,] N, 3)
        The torque held at the end (N·m, body axes).
    """
    from .engine import SimulationError

    batched = x0.ndim == 2
    s = plant.split(np.atleast_2d(np.asarray(x0, dtype=float)))
    pos, vel, att, w = (np.ascontiguousarray(a, dtype=float) for a in s.core())
    B, N, A = att.shape
    n_steps = int(round(duration_s / step_s))
    T = _n_records(n_steps, record_every)
    rec = {k: np.empty((T, B, N, 3)) for k in ("position", "velocity", "angular_velocity", "torque")}
    rec_att = np.empty((T, B, N, A))
    tau = np.zeros((B, N, 3))
    bad = np.full((B, N), -1, dtype=np.int64)
    code, qr, K, P, limit = _law_arrays(law, N)
    J, Jinv = kernel_array(plant.inertia), kernel_array(plant._inertia_inv)
    for k0, k1 in _chunks(n_steps, record_every, progress, B * N):
        rigid_body_rk4(pos, vel, att, w, tau, J, Jinv, code, qr, K, P, limit, float(step_s), n_steps, k0, k1,
                       record_every, sample_every, rec["position"], rec["velocity"], rec_att,
                       rec["angular_velocity"], rec["torque"], bad)
        if np.any(bad >= 0):
            raise SimulationError(f"the state became non-finite at t = {bad[bad >= 0].min() * step_s:.6g} s")
        if progress is not None:
            progress(min(k1, n_steps) * step_s, duration_s)
    rec["attitude"] = quat_from_mrp(rec_att) if A == 3 else rec_att
    rec["force"] = np.zeros_like(rec["position"])
    k_rec = np.minimum(np.arange(T) * record_every, n_steps)
    if not batched:
        rec = {k: v[:, 0] for k, v in rec.items()}
        tau = tau[0]
    return k_rec * step_s, rec, tau


def warm_up() -> float:
    """Compile (or load from the cache) the kernel on a tiny problem; returns the seconds taken."""
    from .compiled import warm_up_scenario
    return warm_up_scenario("rigid_bodies")
