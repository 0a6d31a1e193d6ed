"""Compiled (numba) fixed-step run of the seed B attitude-synchronization flight software.

The kernel behind :meth:`satform.control.sync_fsw.AttitudeSyncFlightSoftware.compiled_run`:
B runs × N satellites, rigid bodies in an inertial frame with free translation, gravity gradient
and the sum-of-sinusoids disturbance (:mod:`satform.sim.environment_kernels`), quaternion or MRP
attitude. Each run goes through its whole step range in turn; within a run, the satellites are
coupled only at the samples (step 3 of :mod:`satform.control.sync_fsw`: the neighbours' attitude
errors), so every step samples the law for all N (when due), records, then advances each
satellite by one RK4 step with its torque held.

It follows the numpy path formula for formula — :meth:`AttitudeSyncFlightSoftware.sample`
(sensors, tracking errors eqs. 8–9, the law eqs. 19–21 or the §8 PD baseline, saturation, the
floor-respecting k_ω step of eq. 58 with Note 1 ported from
:func:`satform.control.attitude_sync.advance_k_omega`) and :func:`satform.sim.engine._run_rk4` —
and consumes the SAME standard normals from the flight software's
:class:`~satform.control.sync_fsw.NoiseStreams`, drawn per call of the kernel
(:meth:`NoiseStreams.draw_many`), so the two paths agree to round-off (tests/test_sync_kernel.py).
One intended difference: the Newton iteration of the k_ω step stops per satellite when its own
step is negligible (the numpy version iterates until every element of the batch has), a
difference of order 1e-14 relative.

Compiled with ``cache=True`` (see :mod:`satform.sim.kernels`): about 8 s the first time on a
machine on two shared cores (once per setting of the gravity-gradient switch, which is compiled
in as a constant; ``benchmarks/cold_start.py``), then loaded from ``__pycache__``; the cache is
dropped when ``sim/kernels.py``
or ``sim/environment_kernels.py`` is newer (:func:`~satform.sim.environment_kernels.drop_stale_numba_cache`).
"""

from __future__ import annotations

import inspect
import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..attitude import quat_from_mrp
from ..sim import environment_kernels as envk
from ..sim import kernels
from ..sim.jit import drop_stale_numba_cache, inner, kernel_array, outer
from ..sim.kernels import (
    _chunks,
    _is_finite,
    _mrp_error,
    _mrp_from_quat_into,
    _n_records,
)
from . import attitude_sync
from .attitude_sync import _NEAR, advance_k_omega

# _NEAR is compiled in as a constant: a change in attitude_sync.py must drop the cache too
drop_stale_numba_cache(__file__, [kernels.__file__, envk.__file__, attitude_sync.__file__])

__all__ = ["LAW_ADAPTIVE", "LAW_PD", "SATURATION", "SyncLawArrays", "advance_gain", "sample_law",
           "attitude_sync_rk4", "entry_point", "run_attitude_sync", "warm_up"]

LAW_ADAPTIVE = 0  # seed B eqs. 19–21 with the eq. 58 gain
LAW_PD = 1  # seed B §8 baseline, fixed gains
SATURATION = {None: 0, "clip": 1, "scale": 2}
MAX_SAMPLES_PER_CALL = 256  # noise pre-drawn per kernel call: 256 × B × 2N × 3 doubles
_MAX_ITER = inspect.signature(advance_k_omega).parameters["max_iter"].default  # Newton cap, as the reference


class SyncLawArrays(NamedTuple):
    """Parameters of the seed B flight software for the kernel (N satellites).

    Attributes
    ----------
    law : int
        LAW_ADAPTIVE or LAW_PD.
    desired_quat : ndarray, shape (N, 4)
        q(σ^d) of each desired attitude, relative to the (inertial) reference frame.
    adjacency : ndarray, shape (N, N)
        a_ij of the communication graph; degrees : ndarray, shape (N,), d_i = Σ_j a_ij.
    k_q, eps : float
        Attitude gain (N·m) and ε of Theorem 1.
    lam_J : ndarray, shape (N,)
        λ_max(J_i), kg·m².
    c : float
        ``(k_q λ_max(L))²`` of eq. 58, N²·m².
    m_q, m_w : float
        Measurement bounds of Note 1 (1, rad/s).
    period_s : float
        Sampling period (the k_ω step), s.
    sensors : bool
        Noisy measurements (False: the true state).
    sigma_q, sigma_w : float
        Sensor 1σ (MRP 1, rad/s).
    saturation : int
        0 none, 1 per-axis clip, 2 direction-keeping scale (SATURATION).
    torque_limit : float
        Per-axis limit, N·m.
    k0_margin : float
        The default k_ω(0): at the first sample, the eq. 50 floor at the measured error plus this
        margin (N·m·s); negative: k_ω(0) is given (the memory's).
    """

    law: int
    desired_quat: np.ndarray
    adjacency: np.ndarray
    degrees: np.ndarray
    k_q: float
    eps: float
    lam_J: np.ndarray
    c: float
    m_q: float
    m_w: float
    period_s: float
    sensors: bool
    sigma_q: float
    sigma_w: float
    saturation: int
    torque_limit: float
    k0_margin: float


# --------------------------------------------------------------------------- the k_ω step (eq. 58)
@inner(error_model="numpy")
def _floor_integral_closed(delta, r, c):
    """∫_0^δ s²/((2rs + c)(2s + 1)) ds in closed form; mirrors attitude_sync._floor_integral_closed."""
    big = (c / r) * (c / r) * math.log1p(2.0 * r * delta / c) if c > 0 else 0.0
    return delta / (4.0 * r) + (big - math.log1p(2.0 * delta)) / (8.0 * (r - c))


@inner(error_model="numpy")
def _time_to_floor(delta, r, c, eps):
    """τ(δ) = 64 ε ∫_0^δ …, s, interpolated in r across r = c; mirrors attitude_sync._time_to_floor."""
    if abs(r - c) <= _NEAR * max(r, c):
        r_lo, r_hi = c * (1.0 - 2.0 * _NEAR), c * (1.0 + 2.0 * _NEAR)
        lo = _floor_integral_closed(delta, r_lo, c)
        slope = (_floor_integral_closed(delta, r_hi, c) - lo) / (r_hi - r_lo)
        return 64.0 * eps * (lo + slope * (r - r_lo))
    return 64.0 * eps * _floor_integral_closed(delta, r, c)


@inner(error_model="numpy")
def _floor(n_q, eps, lam):
    """h = 1.5 + (ε λ/4)(3 + 4 n_q + 3 n_q²) (seed B eq. 50); mirrors attitude_sync.h_floor."""
    return 1.5 + 0.25 * eps * lam * (3.0 + 4.0 * n_q + 3.0 * (n_q * n_q))


@outer(error_model="numpy")
def advance_gain(k, dt, n_q, n_w, eps, lam, c):
    """One satellite's k_ω over one flight-software step (seed B eq. 58 with Note 1).

    The scalar form of :func:`satform.control.attitude_sync.advance_k_omega`: exact solution of
    the frozen eq. 58, ``τ(δ₁) = τ(δ₀) − dt`` solved by Newton's method from δ₀, or the floor
    h (eq. 50) when it is reached within the step; a gain at or below h is left unchanged.

    Parameters
    ----------
    k : float
        Gain at the start of the step, N·m·s.
    dt : float
        Step, s.
    n_q, n_w : float
        ``‖e_q^m‖ + m_q`` (1) and ``‖e_ω^m‖ + m_ω`` (rad/s), Note 1.
    eps : float
        ε of Theorem 1.
    lam : float
        λ_max(J_i), kg·m².
    c : float
        ``(k_q λ_max(L))²``.

    Returns
    -------
    float
        Gain at the end of the step, N·m·s.
    """
    h = _floor(n_q, eps, lam)  # eq. 50
    a = eps * lam * n_w + (3.0 + 2.0 * n_q + 3.0 * (n_q * n_q))
    r = a * a  # eq. 57
    if not k > h:
        return k
    delta0 = k - h
    target = _time_to_floor(delta0, r, c, eps) - dt
    if not target > 0:
        return h  # lands on the floor within the step
    delta, tol = delta0, 1e-15 * (target + dt)
    for _ in range(_MAX_ITER):
        excess = _time_to_floor(delta, r, c, eps) - target
        den = (2.0 * r * delta + c) * (2.0 * delta + 1.0)
        slope = 64.0 * eps * (delta * delta) / (den if den > 0 else 1.0)  # τ'(δ)
        step = excess / slope if (excess > tol and slope > 0) else 0.0
        delta = min(max(delta - step, 0.0), delta)
        if not step > 1e-14 * delta:
            break
    return h + delta


# --------------------------------------------------------------------------- the sampled law
@inner(error_model="numpy")
def _measure(y, ia, A, law, noise, i, mrp_m, w_m):
    """Satellite i's sensors (seed B §4): σ^m = shadow(σ + σ_q n_q), ω^m = ω + σ_ω n_ω, with
    ``noise`` (2, N, 3) this sample's standard normals of its run; the true values without sensors."""
    if A == 3 and not law.sensors:  # an ideal sensor of an MRP plant: its MRPs as they are
        for j in range(3):
            mrp_m[j] = y[ia + j]
    else:  # the noisy sensor measures the quaternion's MRP (as the numpy path does)
        q0, q1, q2, q3 = envk.quaternion_of(y, ia, A)
        _mrp_from_quat_into(q0, q1, q2, q3, mrp_m)
    for j in range(3):
        w_m[j] = y[ia + A + j]
    if law.sensors:
        for j in range(3):
            mrp_m[j] = mrp_m[j] + noise[0, i, j] * law.sigma_q
            w_m[j] = w_m[j] + noise[1, i, j] * law.sigma_w
        n2 = mrp_m[0] * mrp_m[0] + mrp_m[1] * mrp_m[1] + mrp_m[2] * mrp_m[2]
        if n2 > 1.0:  # the shadow set, |σ^m| ≤ 1 (normalize_attitude's MRP branch, not another specialisation of it)
            for j in range(3):
                mrp_m[j] = -mrp_m[j] / n2  # numpy's floor of 1e-300 on n2 cannot act here


@inner(error_model="numpy")
def _torque(i, e_q, e_w, k_w, law, u):
    """u_i = −k_ωi e_ωi − k_q (e_qi + Σ_j a_ij (e_qi − e_qj)) (seed B eqs. 19–21; §8 with e_ω = ω^m),
    then the saturation; mirrors attitude_sync.sync_torque and saturate."""
    A = law.adjacency
    for j in range(3):
        neighbours = 0.0
        for l in range(e_q.shape[0]):
            neighbours += A[i, l] * e_q[l, j]
        coupling = law.degrees[i] * e_q[i, j] - neighbours
        u[j] = -k_w * e_w[i, j] - law.k_q * (e_q[i, j] + coupling)
    limit = law.torque_limit
    if law.saturation == 1:
        for j in range(3):
            u[j] = min(max(u[j], -limit), limit)
    elif law.saturation == 2:
        ratio = max(abs(u[0]) / limit, abs(u[1]) / limit, abs(u[2]) / limit)
        for j in range(3):
            u[j] = u[j] / max(ratio, 1.0)


@inner(error_model="numpy")
def _norm3(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@njit(cache=True, error_model="numpy", inline="always")  # one call site: no layer of its own
def sample_law(Y, ia, A, law, noise, first, k_w, k_used, u, mrp_m, w_m, e_q, e_w):
    """One sample of every satellite of one run, in place (AttitudeSyncFlightSoftware.sample).

    Parameters
    ----------
    Y : ndarray, shape (N, 9 + A)
        The run's satellite states (see :func:`satform.sim.environment_kernels.rk4_step_satellites`).
    ia, A : int
        Attitude offset and size.
    law : SyncLawArrays
    noise : ndarray, shape (2, N, 3)
        This sample's standard normals (attitude, rate) of the run; unused without sensors.
    first : bool
        The run's first sample (where the default k_ω(0) is set, see ``law.k0_margin``).
    k_w : ndarray, shape (N,)
        Gains k_ω, N·m·s: in, the current ones; out, the next step's (eq. 58).
    k_used : ndarray, shape (N,)
        Out: the gains this sample's torque used (what is recorded).
    u : ndarray, shape (N, 3)
        Out: the torque to hold, body axes, N·m.
    mrp_m, w_m : ndarray, shape (N, 3)
        Out: the measurements (1, rad/s).
    e_q, e_w : ndarray, shape (N, 3)
        Scratch: the measured errors (eqs. 8–9, ω^d = 0).
    """
    N = Y.shape[0]
    for i in range(N):
        _measure(Y[i], ia, A, law, noise, i, mrp_m[i], w_m[i])
        _mrp_error(mrp_m[i], law.desired_quat[i], e_q[i])  # eq. 8, e_q = σ^m ⊖ σ^d
        for j in range(3):
            e_w[i, j] = w_m[i, j]  # eq. 9, ω^d = 0
    if first and law.k0_margin >= 0:  # the eq. 50 floor at the first measured error (Note 1)
        for i in range(N):
            k_w[i] = _floor(_norm3(e_q[i]) + law.m_q, law.eps, law.lam_J[i]) + law.k0_margin
    for i in range(N):
        k_used[i] = k_w[i]
        _torque(i, e_q, e_w, k_w[i], law, u[i])
    if law.law == LAW_ADAPTIVE:
        for i in range(N):
            k_w[i] = advance_gain(k_w[i], law.period_s, _norm3(e_q[i]) + law.m_q, _norm3(e_w[i]) + law.m_w,
                                  law.eps, law.lam_J[i], law.c)


# --------------------------------------------------------------------------- the kernel
@inner(error_model="numpy")
def _record(Y, k_w, u, mrp_m, w_m, r, b, rec_y, rec_u, rec_mrp, rec_w, rec_k):
    for i in range(Y.shape[0]):
        for j in range(Y.shape[1]):
            rec_y[r, b, i, j] = Y[i, j]
        for j in range(3):
            rec_u[r, b, i, j], rec_mrp[r, b, i, j], rec_w[r, b, i, j] = u[i, j], mrp_m[i, j], w_m[i, j]
        rec_k[r, b, i] = k_w[i]


@inner(error_model="numpy")
def _all_finite(Y):
    for i in range(Y.shape[0]):
        if not _is_finite(Y[i]):
            return False
    return True


@njit(cache=True, error_model="numpy", inline="always")  # into its two entry points: compiled once, in one
def _advance_runs(state, law, env, gravity_gradient, inertia, inertia_inv, k_w, u, mrp_m, w_m, k_used, normals,
                  h, n_steps, k_begin, k_end, record_every, sample_every,
                  rec_y, rec_u, rec_mrp, rec_w, rec_k, bad_step):
    """Advance every run over steps ``k_begin ≤ k < k_end`` (and sample/record at ``k = n_steps``
    when ``k_end > n_steps``), in place.

    Parameters
    ----------
    state : ndarray, shape (B, N, 9 + A)
        Per satellite ``[r (m), v (m/s), attitude (A = 4 quaternion | 3 MRP), ω (rad/s)]``,
        inertial frame, ω in body axes; updated in place.
    law : SyncLawArrays
    env : satform.sim.environment_kernels.EnvironmentArrays
    gravity_gradient : Literal[bool]
        ``env.gravity_gradient``, a constant of the entry point that calls this (numba prunes the
        branch it rules out): a switch tested at run time around the stage-torque calls costs
        more than the torque.
    inertia, inertia_inv : ndarray, shape (N, 3, 3)
        J (kg·m²) and J⁻¹, body axes.
    k_w : ndarray, shape (B, N)
        Gains k_ω (N·m·s), the flight software's memory; updated at each sample.
    k_used : ndarray, shape (B, N)
        The gains the held torque used (recorded); updated at each sample.
    u, mrp_m, w_m : ndarray, shape (B, N, 3)
        Held torque (N·m, body axes) and the last measurements (1, rad/s); updated at each sample.
    normals : ndarray, shape (S, B, 2, N, 3)
        Standard normals of the S samples of this step range (attitude, rate); without
        sensors, any S ≥ 1 (unused).
    h : float
        Step, s.
    n_steps, k_begin, k_end, record_every, sample_every : int
        Total steps, this call's step range, record and sample periods in steps (≥ 1).
    rec_y : ndarray, shape (T, B, N, 9 + A)
        State records; rec_u, rec_mrp, rec_w (T, B, N, 3) and rec_k (T, B, N) the memory's.
    bad_step : ndarray, shape (B,), int64
        Set to the step after which a run's state was non-finite (−1: never); that run stops.
    """
    B, N, m = state.shape
    ia, A = 6, m - 9
    ks, tmp, tau = np.empty((4, m)), np.empty(m), np.empty(3)
    r0s, dist = np.zeros((3, 3)), np.empty((N, 3, 3))
    e_q, e_w = np.empty((N, 3)), np.empty((N, 3))
    s_first = (k_begin + sample_every - 1) // sample_every
    last = min(k_end, n_steps + 1)
    for b in range(B):
        if bad_step[b] >= 0:
            continue
        Y = state[b]  # the run's states (N, 9 + A), advanced in place
        r = (k_begin + record_every - 1) // record_every
        t_end = math.nan
        for k in range(k_begin, last):
            if k % sample_every == 0:
                noise = normals[k // sample_every - s_first if law.sensors else 0, b]
                sample_law(Y, ia, A, law, noise, k == 0, k_w[b], k_used[b], u[b], mrp_m[b], w_m[b], e_q, e_w)
            if k % record_every == 0 or k == n_steps:
                _record(Y, k_used[b], u[b], mrp_m[b], w_m[b], r, b, rec_y, rec_u, rec_mrp, rec_w, rec_k)
                r += 1
            if k == n_steps:
                break
            t_end = envk.stage_environment(env, gravity_gradient, b, k * h, h, t_end, r0s, dist)
            envk.rk4_step_satellites(Y, h, ia, A, inertia, inertia_inv, u[b], gravity_gradient, env.mu, r0s, dist, ks,
                                     tmp, tau)
            if (k % 64 == 0 or k == n_steps - 1) and not _all_finite(Y):
                bad_step[b] = k + 1
                break


# The two entry points, one per value of env.gravity_gradient, each compiled only where it runs.
# (numba.literally in one entry point retyped it up to the literal on every call: ~0.1 s a call.)
@outer(error_model="numpy")
def _with_gravity_gradient(state, law, env, inertia, inertia_inv, k_w, u, mrp_m, w_m, k_used, normals, h, n_steps,
                           k_begin, k_end, record_every, sample_every, rec_y, rec_u, rec_mrp, rec_w, rec_k, bad_step):
    _advance_runs(state, law, env, True, inertia, inertia_inv, k_w, u, mrp_m, w_m, k_used, normals, h, n_steps,
                  k_begin, k_end, record_every, sample_every, rec_y, rec_u, rec_mrp, rec_w, rec_k, bad_step)


@outer(error_model="numpy")
def _without_gravity_gradient(state, law, env, inertia, inertia_inv, k_w, u, mrp_m, w_m, k_used, normals, h,
                              n_steps, k_begin, k_end, record_every, sample_every, rec_y, rec_u, rec_mrp, rec_w, rec_k,
                              bad_step):
    _advance_runs(state, law, env, False, inertia, inertia_inv, k_w, u, mrp_m, w_m, k_used, normals, h, n_steps,
                  k_begin, k_end, record_every, sample_every, rec_y, rec_u, rec_mrp, rec_w, rec_k, bad_step)


def entry_point(gravity_gradient: bool):
    """The compiled kernel for runs with (True) or without the gravity-gradient torque."""
    return _with_gravity_gradient if gravity_gradient else _without_gravity_gradient


def attitude_sync_rk4(state, law, env, gravity_gradient: bool, *args) -> None:
    """Advance every run over a range of steps in place (:func:`_advance_runs` documents the
    arguments), through the entry point compiled for ``gravity_gradient`` (``env.gravity_gradient``)."""
    entry_point(bool(gravity_gradient))(state, law, env, *args)


# --------------------------------------------------------------------------- driver
def _step_ranges(n_steps: int, record_every: int, sample_every: int, progress, n_bodies: int = 1
                 ) -> list[tuple[int, int]]:
    """The kernel calls: :func:`satform.sim.kernels._chunks` (bounded work, progress reports), each
    cut so that it holds at most MAX_SAMPLES_PER_CALL samples (the noise drawn for one call)."""
    cap = MAX_SAMPLES_PER_CALL * sample_every
    return [(a, min(a + cap, end)) for start, end in _chunks(n_steps, record_every, progress, n_bodies)
            for a in range(start, end, cap)]


def _normals(noise, first: int, stop: int, sample_every: int, batch: int, n: int) -> np.ndarray:
    """Standard normals (S, B, 2, N, 3) of the samples at steps first ≤ k < stop, from the flight
    software's streams (one zero sample when it has no sensors)."""
    if noise is None:
        return np.zeros((1, batch, 2, n, 3))
    count = -(-stop // sample_every) - -(-first // sample_every)
    return noise.draw_many(count) if count else np.zeros((1, batch, 2, n, 3))


def _records(rec_y: np.ndarray, A: int) -> dict[str, np.ndarray]:
    """The plant's records (T, B, N, ·) from the kernel's stacked states."""
    att = rec_y[..., 6:6 + A]
    return {"position": np.ascontiguousarray(rec_y[..., 0:3]), "velocity": np.ascontiguousarray(rec_y[..., 3:6]),
            "attitude": quat_from_mrp(att) if A == 3 else np.ascontiguousarray(att),
            "angular_velocity": np.ascontiguousarray(rec_y[..., 6 + A:]), "force": np.zeros(rec_y.shape[:-1] + (3,))}


def run_attitude_sync(plant, env, x0: np.ndarray, duration_s: float, step_s: float, record_every: int,
                      sample_every: int, law: SyncLawArrays, memory: tuple, noise=None, progress=None):
    """Run the kernel on a plant's flat initial state; return what the engine records.

    Parameters
    ----------
    plant : satform.dynamics.plant.Plant
        Rigid bodies in an inertial frame, no forces (see :mod:`satform.sim.compiled`).
    env : satform.sim.environment_kernels.EnvironmentArrays
        Its torque models as the kernel takes them.
    x0 : ndarray, shape (n,) or (B, n)
        Normalized initial plant state (flat layout of :class:`~satform.dynamics.plant.Plant`).
    duration_s, step_s : float
        Run length and RK4 step, s (a whole number of steps).
    record_every, sample_every : int
        Record and sample periods in steps (≥ 1).
    law : SyncLawArrays
        The flight software's parameters (:func:`satform.sim.compiled.sync_law_arrays`).
    memory : tuple of ndarray
        Initial ``(k_omega ([B,] N) N·m·s, torque, measured_mrp, measured_rate ([B,] N, 3),
        k_used ([B,] N))``.
    noise : satform.control.sync_fsw.NoiseStreams, optional
        The flight software's noise streams (B runs), consumed as the numpy path does; None
        without sensors.
    progress : callable, optional
        ``progress(t_s, duration_s)``, called between kernel calls.

    Returns
    -------
    times : ndarray, shape (T,)
        Record times, s.
    records : dict of ndarray
        ``position``, ``velocity``, ``force`` (T, [B,] N, 3) inertial; ``attitude`` (T, [B,] N, 4)
        quaternion; ``angular_velocity``, ``torque`` (T, [B,] N, 3) body axes; ``measured_mrp``,
        ``measured_angular_velocity`` (T, [B,] N, 3); ``k_omega`` (T, [B,] N).
    memory : tuple of ndarray
        The final ``(k_omega, torque, measured_mrp, measured_rate, k_used)``, shapes as given.
    """
    from ..sim.engine import SimulationError

    batched = x0.ndim == 2
    state, mem = _kernel_state(plant, x0, memory)
    B, N, m = state.shape
    n_steps = int(round(duration_s / step_s))
    T = _n_records(n_steps, record_every)
    rec = (np.empty((T, B, N, m)),) + tuple(np.empty((T, B, N, 3)) for _ in range(3)) + (np.empty((T, B, N)),)
    bad = np.full(B, -1, dtype=np.int64)
    J, Jinv = kernel_array(plant.inertia), kernel_array(plant._inertia_inv)
    for k0, k1 in _step_ranges(n_steps, record_every, sample_every, progress, B * N):
        normals = _normals(noise, k0, min(k1, n_steps + 1), sample_every, B, N)
        attitude_sync_rk4(state, law, env, env.gravity_gradient, J, Jinv, *mem, normals, float(step_s), n_steps,
                          k0, k1, record_every, sample_every, *rec, bad)
        if np.any(bad >= 0):
            raise SimulationError(f"the state became non-finite at t = {bad[bad >= 0].min() * step_s:.6g} s")
        if progress is not None:
            progress(min(k1, n_steps) * step_s, duration_s)
    records = _records(rec[0], m - 9)
    records.update(zip(("torque", "measured_mrp", "measured_angular_velocity", "k_omega"), rec[1:]))
    if not batched:
        records, mem = {k: v[:, 0] for k, v in records.items()}, tuple(a[0] for a in mem)
    return np.minimum(np.arange(T) * record_every, n_steps) * step_s, records, mem


def _kernel_state(plant, x0: np.ndarray, memory: tuple) -> tuple[np.ndarray, tuple]:
    """The kernel's per-satellite states (B, N, 9 + A) from a flat x0 ((n,) or (B, n)), and
    writable copies of the memory ``(k_omega (B, N), torque, measured_mrp, measured_rate (B, N, 3),
    k_used (B, N))``."""
    s = plant.split(np.atleast_2d(np.asarray(x0, dtype=float)))
    state = np.ascontiguousarray(np.concatenate(s.core(), axis=-1))
    lead = (state.shape[0],)
    skip = 1 if np.ndim(x0) == 2 else 0
    return state, tuple(np.array(np.broadcast_to(a, lead + np.shape(a)[skip:]), dtype=float) for a in memory)


def warm_up() -> float:
    """Compile (or load from the cache) the kernel on a tiny problem; returns the seconds taken."""
    from ..sim.compiled import warm_up_scenario
    return warm_up_scenario("attitude_sync")
