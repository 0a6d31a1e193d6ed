"""Compiled (numba) environment torques and the RK4 step that re-evaluates them at each stage.

The per-satellite pieces :mod:`satform.sim.kernels` lacks for a plant with environment torques:
the gravity-gradient torque about the circular reference orbit and the sum-of-sinusoids
disturbance (:class:`satform.dynamics.rotation.DisturbanceTorque`), for rigid bodies in an
*inertial* reference frame with free translation. They follow
:meth:`satform.dynamics.plant.Plant.environment_torque` formula by formula (a sum may associate
differently, numpy's vectorized sine may differ from libm's in the last bit), so a kernel built
on them agrees with the numpy path to round-off; the RK4 step is
:func:`satform.sim.kernels._rk4_step` with the environment torque re-evaluated at the stage
times t, t + h/2, t + h.

A kernel calling these functions from another module is cached by numba with them compiled in,
and numba checks only the kernel's own source file for changes:
:func:`satform.sim.jit.drop_stale_numba_cache` (run at import by each kernel module) removes a
module's cache index when a module it compiles in is newer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from . import kernels
from .jit import drop_stale_numba_cache, inner
from .kernels import _derivative, normalize_attitude

__all__ = ["drop_stale_numba_cache", "EnvironmentArrays", "environment_arrays", "quaternion_of",
           "stage_environment", "rk4_step_satellites"]


drop_stale_numba_cache(__file__, [kernels.__file__])


class EnvironmentArrays(NamedTuple):
    """A plant's environment torques as the kernels take them (B runs × N satellites).

    Attributes
    ----------
    gravity_gradient : bool
        Whether the gravity-gradient torque acts.
    mu : float
        Gravitational parameter, m³/s².
    radius_m, mean_motion, arg_latitude0 : float
        Circular reference orbit: radius (m), n (rad/s), argument of latitude at t = 0 (rad).
    plane : ndarray, shape (3, 3)
        Orbit-plane axes in the inertial frame (:meth:`CircularOrbit._plane_matrix`).
    constant : ndarray, shape (N, 3)
        Constant disturbance, body axes, N·m.
    amplitudes, frequencies, phases : ndarray, shape (B, N, 3, M)
        Sinusoid amplitudes (N·m), frequencies (rad/s) and phases (rad) of each run; M = 0 when
        the plant has no disturbance.
    """

    gravity_gradient: bool
    mu: float
    radius_m: float
    mean_motion: float
    arg_latitude0: float
    plane: np.ndarray
    constant: np.ndarray
    amplitudes: np.ndarray
    frequencies: np.ndarray
    phases: np.ndarray


def environment_arrays(n: int, batch: int, gravity_gradient=None, disturbance=None) -> EnvironmentArrays:
    """The :class:`EnvironmentArrays` of the torque models of a run of N satellites, for ``batch``
    runs: a :class:`~satform.dynamics.torques.GravityGradient` (its frame's orbit) and/or a
    :class:`~satform.dynamics.torques.Disturbance` component, or None for either."""
    if disturbance is None:
        constant, waves = np.zeros((n, 3)), [np.zeros((batch, n, 3, 0)) for _ in range(3)]
    else:
        d = disturbance.model
        constant = np.array(d.constant, dtype=float)
        waves = [np.array(np.broadcast_to(a, (batch,) + a.shape[-3:]), dtype=float)
                 for a in (d.amplitudes, d.frequencies, d.phases)]
    if gravity_gradient is not None:
        orbit = gravity_gradient.frame.orbit
        geometry = (float(gravity_gradient.mu), float(orbit.radius_m), orbit.mean_motion, float(orbit.arg_latitude0_rad),
                    np.array(orbit._plane_matrix(), dtype=float))
    else:
        geometry = (0.0, 0.0, 0.0, 0.0, np.eye(3))
    return EnvironmentArrays(gravity_gradient is not None, *geometry, constant, *waves)


# --------------------------------------------------------------------------- per-satellite pieces
# Performance notes (numba 0.6x): numba keeps atomic reference-count operations on array
# arguments and views around calls it cannot prove safe (a conditional call, a callee with a raise
# path), and they can cost more than all the arithmetic of a step. Hence error_model="numpy" (a
# division by zero gives inf/nan, as in the numpy path, instead of a raise path), switches (gravity
# gradient on/off) tested inside the helpers rather than around their calls, math.pow rather than
# ** (numba's float power can raise), and one call per step for all satellites of a run
# (:func:`rk4_step_satellites`) rather than one per satellite.
@inner(error_model="numpy")
def quaternion_of(y, ia, A):
    """The attitude of state ``y`` as a unit quaternion, a 4-tuple (scalar last): y[ia:ia+4], or
    ``[2σ, 1 − σ²]/(1 + σ²)`` of the MRP y[ia:ia+3]; mirrors PlantState.quaternion."""
    if A == 4:
        return y[ia], y[ia + 1], y[ia + 2], y[ia + 3]
    s0, s1, s2 = y[ia], y[ia + 1], y[ia + 2]
    n2 = s0 * s0 + s1 * s1 + s2 * s2
    d = 1.0 + n2
    return 2.0 * s0 / d, 2.0 * s1 / d, 2.0 * s2 / d, (1.0 - n2) / d


@njit(cache=True, error_model="numpy", inline="always")
def _reference_position(on, arg_latitude0, mean_motion, radius_m, plane, t, r0s, s):
    """r0s[s] = r0(t), the reference point's inertial position, m (when ``on``); mirrors
    CircularOrbit.inertial_state."""
    if not on:
        return
    u = arg_latitude0 + mean_motion * t
    x, y = radius_m * math.cos(u), radius_m * math.sin(u)
    for j in range(3):
        r0s[s, j] = x * plane[j, 0] + y * plane[j, 1]


@njit(cache=True, error_model="numpy", inline="always")
def _disturbance(constant, amplitudes, frequencies, phases, b, i, t, dist, s):
    """dist[i, s] = the disturbance on satellite i of run b at t, body axes, N·m; mirrors
    DisturbanceTorque.__call__ (constant + Σ_m a sin(ω t + φ))."""
    for j in range(3):
        total = 0.0
        for m in range(amplitudes.shape[3]):
            total += amplitudes[b, i, j, m] * math.sin(frequencies[b, i, j, m] * t + phases[b, i, j, m])
        dist[i, s, j] = constant[i, j] + total


@njit(cache=True, error_model="numpy", inline="always")  # one call site: no layer of its own
def stage_environment(env, gravity_gradient, b, t, h, t_end, r0s, dist):
    """What the environment torques of run b need at the RK4 stage times t, t + h/2, t + h.

    When ``t`` equals the previous step's last stage time ``t_end`` (bit for bit; usually, not
    always, as k·h + h and (k + 1)·h may round differently), that stage's values are reused for
    the first stage instead of evaluated again: a third fewer sines, the same numbers.

    Parameters
    ----------
    env : EnvironmentArrays
    gravity_gradient : bool
        ``env.gravity_gradient`` (a compile-time constant where the caller makes it one).
    b : int
        Run index.
    t, h : float
        Step start and length, s.
    t_end : float
        The previous call's t + h for this run (NaN: none).
    r0s : ndarray, shape (3, 3)
        In/out: r0 at each stage time (rows), inertial, m (left as is without gravity gradient).
    dist : ndarray, shape (N, 3, 3)
        In/out: the disturbance of each satellite (axis 0) at each stage time (axis 1), body
        axes, N·m.

    Returns
    -------
    float
        t + h, the ``t_end`` of the next call.
    """
    times = (t, t + 0.5 * h, t + h)
    constant, amplitudes, frequencies, phases = env.constant, env.amplitudes, env.frequencies, env.phases
    first = 0
    if t == t_end:  # element loops: a slice assignment compiles numba's generic setitem (seconds)
        for j in range(3):
            r0s[0, j] = r0s[2, j]
        for i in range(dist.shape[0]):
            for j in range(3):
                dist[i, 0, j] = dist[i, 2, j]
        first = 1
    for s in range(first, 3):
        _reference_position(gravity_gradient, env.arg_latitude0, env.mean_motion, env.radius_m, env.plane,
                            times[s], r0s, s)
        for i in range(dist.shape[0]):
            _disturbance(constant, amplitudes, frequencies, phases, b, i, times[s], dist, s)
    return times[2]


@njit(cache=True, error_model="numpy", inline="always")
def _gravity_gradient(on, y, ia, A, J, mu, r0s, s):
    """τ_gg = 3μ/|r_B|⁵ · r_B × J r_B, a 3-tuple, N·m, body axes, r_B = R(q)ᵀ (r + r0s[s]) the
    position from the Earth's centre in body axes (zeros unless ``on``); mirrors
    Plant.body_position_from_earth and rotation.gravity_gradient_torque."""
    if not on:
        return 0.0, 0.0, 0.0
    q0, q1, q2, w = quaternion_of(y, ia, A)
    v0, v1, v2 = y[0] + r0s[s, 0], y[1] + r0s[s, 1], y[2] + r0s[s, 2]
    p0, p1, p2 = -q0, -q1, -q2  # conj(q): inertial → body
    t0, t1, t2 = 2.0 * (p1 * v2 - p2 * v1), 2.0 * (p2 * v0 - p0 * v2), 2.0 * (p0 * v1 - p1 * v0)
    r_0 = v0 + w * t0 + (p1 * t2 - p2 * t1)
    r_1 = v1 + w * t1 + (p2 * t0 - p0 * t2)
    r_2 = v2 + w * t2 + (p0 * t1 - p1 * t0)
    rn = math.sqrt(r_0 * r_0 + r_1 * r_1 + r_2 * r_2)
    j0 = J[0, 0] * r_0 + J[0, 1] * r_1 + J[0, 2] * r_2
    j1 = J[1, 0] * r_0 + J[1, 1] * r_1 + J[1, 2] * r_2
    j2 = J[2, 0] * r_0 + J[2, 1] * r_1 + J[2, 2] * r_2
    k = 3.0 * mu / math.pow(rn, 5.0)  # not rn ** 5.0: numba's float power has a raise path
    return k * (r_1 * j2 - r_2 * j1), k * (r_2 * j0 - r_0 * j2), k * (r_0 * j1 - r_1 * j0)


@njit(cache=True, error_model="numpy", inline="always")
def _stage_torque(y, ia, A, J, u, gravity_gradient, mu, r0s, dist, s, tau):
    """tau = total body torque (3,), N·m, at stage time s (0: t, 1: t + h/2, 2: t + h): control
    ``u`` plus gravity gradient plus disturbance ``dist[s]``, summed as Plant.derivative does."""
    g0, g1, g2 = _gravity_gradient(gravity_gradient, y, ia, A, J, mu, r0s, s)
    tau[0] = u[0] + (g0 + dist[s, 0])
    tau[1] = u[1] + (g1 + dist[s, 1])
    tau[2] = u[2] + (g2 + dist[s, 2])


@njit(cache=True, error_model="numpy", inline="always")  # one call site: no layer of its own
def rk4_step_satellites(Y, h, ia, A, inertia, inertia_inv, U, gravity_gradient, mu, r0s, dist, ks, tmp, tau):
    """One classical RK4 step of every satellite of one run in place, control torques held,
    environment torques at each stage; mirrors engine._run_rk4 with Plant.derivative and
    Plant.normalize. The four stages are a loop, so that the stage torque (gravity gradient
    inlined) is compiled in once rather than four times (compile time, issue 15).

    Parameters
    ----------
    Y : ndarray, shape (N, 9 + A)
        States ``[r (3) m, v (3) m/s, attitude (A), ω (3) rad/s]``, inertial frame / body axes.
    h : float
        Step, s.
    ia, A : int
        Offset (6) and size (4 quaternion, 3 MRP) of the attitude.
    inertia, inertia_inv : ndarray, shape (N, 3, 3)
        J and J⁻¹, body axes, kg·m² and 1/(kg·m²).
    U : ndarray, shape (N, 3)
        Held control torques, body axes, N·m.
    gravity_gradient : bool
        Whether the gravity-gradient torque acts (a compile-time constant); mu : float, m³/s².
    r0s : ndarray, shape (3, 3)
        Reference position (inertial, m) at t, t + h/2, t + h (:func:`stage_environment`).
    dist : ndarray, shape (N, 3, 3)
        Each satellite's disturbance at those times (body axes, N·m).
    ks : ndarray, shape (4, 9 + A)
        Scratch: the stage derivatives k1…k4; tmp (9 + A,) and tau (3,) scratch.
    """
    half = 0.5 * h
    for i in range(Y.shape[0]):
        y, J, Jinv, u, d = Y[i], inertia[i], inertia_inv[i], U[i], dist[i]
        for stage in range(4):  # at t, t + h/2, t + h/2, t + h: stage times s = 0, 1, 1, 2
            x = y if stage == 0 else tmp
            _stage_torque(x, ia, A, J, u, gravity_gradient, mu, r0s, d, (stage + 1) // 2, tau)
            _derivative(x, ia, A, J, Jinv, tau, ks[stage])
            if stage < 3:  # the next stage's state y + c k, c = h/2, h/2, h
                c = h if stage == 2 else half
                for j in range(y.shape[0]):
                    tmp[j] = y[j] + c * ks[stage, j]
        c = h / 6.0
        for j in range(y.shape[0]):
            y[j] = y[j] + c * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
        normalize_attitude(y, ia, A)
