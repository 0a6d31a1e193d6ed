"""Seed A's continuous formation pipeline compiled: the ``vs_continuous`` compiled form.

In the papers' idealized case (continuous flight software, seed A §4–§6) the whole pipeline is
evaluated inside the derivative: the virtual structure (VS) with formation feedback, the
satellites' tracking laws and the plant. The stiff solver (LSODA; the damping K_Fv E² reaches
~3e7 1/s, seed A §4.4) calls that derivative ~10⁴ times and its batched finite-difference
Jacobian ~10³ times, and the records evaluate it again at every recording time. This kernel
evaluates the pipeline for a batch of states at their own times in one numba call, so all three
— the right-hand side, the Jacobian's n + 1 perturbed states and the T recording times — cost
one call each:

* guidance ``virtual_structure``: desired states (seed A eq. 6), the formation error E with the
  desired rates in body axes (eqs. 15–17), the VS law with formation feedback (eqs. 8, 12) and
  the desired accelerations (eq. 7, with the centripetal term or as printed);
* controller ``vs_tracking`` (eq. 13): the PD force with feed-forward, the Wen–Kreutz-Delgado
  torque; its options (the cap of the position error, the cancellation of the design model's
  orbital terms with inertial rates);
* sensors ``ideal``, estimator ``direct``, actuators ``ideal``;
* the plant (:func:`satform.sim.plant_kernel._derivative`): inertial axes fixed in deep space or
  at the Earth's centre, or a circular orbit's LVLH, with ``two_body`` / ``cw`` gravity, quaternions.

Deny by default (DESIGN part C): the kernel runs when the frame and every component declare the
form and :meth:`VSPipeline.refuses` finds nothing outside it; otherwise the numpy path runs and the
reason is recorded. Each function mirrors its numpy twin operation for operation, so the two derivatives agree
to round-off (``tests/test_vs_kernel.py``); a variable-step solver then takes the same steps but
for the rare step whose error estimate lies within round-off of its tolerance.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from ..control import tracking_kernel
from ..control.tracking_kernel import (
    at3,
    at4,
    cross3,
    error_quaternion,
    formation_errors,
    inertial_rate_feed_forward,
    mv,
    quat4,
    quat_matrix,
    quat_product,
    relative_rate,
    rmtv,
    rmv,
    tracking_force,
    tracking_torque,
    vec3,
)
from . import kernels, plant_kernel
from .jit import drop_stale_numba_cache, inner, kernel_array, outer
from .kernels import normalize_attitude
from .plant_kernel import PlantConstants, origin_gravities
from .plant_kernel import _derivative as _plant_derivative

__all__ = ["KERNEL", "VSPipeline", "evaluate_pipeline"]

KERNEL = "vs_continuous"

# numba checks only this file's own source: drop the cache when a module compiled in is newer
drop_stale_numba_cache(__file__, [kernels.__file__, plant_kernel.__file__, tracking_kernel.__file__])

# indices of the 19-number VS state (satform.control.virtual_structure.VS_SLICES)
_S, _V, _Q, _W, _XI, _XID = 0, 3, 6, 10, 13, 16
# gains, stacked (8, 3, 3) in this order
K_R, K_V, K_FV, K_OMEGA, K_FOMEGA, K_XI, K_XIDOT, K_FXI = range(8)
_TINY = np.finfo(float).tiny


# --------------------------------------------------------------------------- small pieces
# 3-vectors and quaternions are tuples (tracking_kernel's algebra), the state and the outputs
# arrays.
@inner
def _nonsmooth(k, error_sq, rate):
    """``k ‖e‖² r / ‖r‖²`` (3-tuple), 0 where ‖r‖² is below the smallest normal float (seed A
    eq. 12); mirrors control.virtual_structure._nonsmooth_term."""
    if k == 0.0:
        return 0.0, 0.0, 0.0
    den = rate[0] * rate[0] + rate[1] * rate[1] + rate[2] * rate[2]
    s = k * error_sq
    if den > _TINY:
        return s * (rate[0] / den), s * (rate[1] / den), s * (rate[2] / den)
    return s * 0.0, s * 0.0, s * 0.0


@njit(cache=True, inline="always")
def _scaled(vs, at, row):
    """The VS state's 3-vector at ``at`` times ``row`` element by element (Ξ s: a 3-tuple)."""
    return vs[at] * row[0], vs[at + 1] * row[1], vs[at + 2] * row[2]


@njit(cache=True, inline="always")
def _store3(out, i, v):
    """out[i] = the 3-tuple v (out (N, 3))."""
    out[i, 0], out[i, 1], out[i, 2] = v[0], v[1], v[2]


# --------------------------------------------------------------------------- the VS (seed A)
@inner
def _spring_law(value, goal, rate, goal_rate, K, gamma, k):
    """−K e − Γ ė − k ‖e‖² ė/‖ė‖² (3-tuple), e = value − goal and ė = rate − goal_rate
    (3-tuples of the VS state; seed A eq. 12: translation with K_r, Γ_v, k_p; expansion with
    K_ξ, Γ_ξ, k_e)."""
    e = (value[0] - goal[0], value[1] - goal[1], value[2] - goal[2])
    ed = (rate[0] - goal_rate[0], rate[1] - goal_rate[1], rate[2] - goal_rate[2])
    t1 = mv(K, e)
    t2 = mv(gamma, ed)
    ns = _nonsmooth(k, e[0] * e[0] + e[1] * e[1] + e[2] * e[2], ed)
    return -t1[0] - t2[0] - ns[0], -t1[1] - t2[1] - ns[1], -t1[2] - t2[2] - ns[2]


@outer
def _vs_derivative(vs, E, gains, k_q, k_p, k_a, k_e, m_F, J_F, J_F_inv, goal, out, gamma):
    """The VS state's derivative (19,) into out and Γ_v, Γ_ω, Γ_ξ (3, 3, 3) into gamma (seed A
    eqs. 8, 12, formation feedback Γ = K + K_F E²); mirrors virtual_structure.vs_derivative."""
    E2 = E * E
    for r in range(3):
        for c in range(3):
            gamma[0, r, c] = gains[K_V, r, c] + gains[K_FV, r, c] * E2
            gamma[1, r, c] = gains[K_OMEGA, r, c] + gains[K_FOMEGA, r, c] * E2
            gamma[2, r, c] = gains[K_XIDOT, r, c] + gains[K_FXI, r, c] * E2
    # seed A eq. 12, translation
    acc = _spring_law(at3(vs, _S), at3(goal, _S), at3(vs, _V), at3(goal, _V), gains[K_R], gamma[0], k_p)
    for j in range(3):
        out[_V + j] = acc[j] / m_F
        out[_S + j] = vs[_V + j]
    # rotation: q_eF = q_F* ⊗ q_F^d (shortest), ‖q_F − q_F^d‖² with q_F^d's sign aligned
    q = at4(vs, _Q)
    q_e = error_quaternion(q, at4(goal, _Q))
    dot = q[0] * goal[_Q] + q[1] * goal[_Q + 1] + q[2] * goal[_Q + 2] + q[3] * goal[_Q + 3]
    sign = -1.0 if dot < 0.0 else 1.0
    e_q2 = 0.0
    for j in range(4):
        d = vs[_Q + j] - sign * goal[_Q + j]
        e_q2 += d * d
    w = at3(vs, _W)
    e_w = (w[0] - goal[_W], w[1] - goal[_W + 1], w[2] - goal[_W + 2])
    wh = cross3(w, mv(J_F, w))
    t2 = mv(gamma[1], e_w)
    ns = _nonsmooth(k_a, e_q2, e_w)
    t1 = mv(J_F_inv, (-wh[0] + k_q * q_e[0] - t2[0] - ns[0], -wh[1] + k_q * q_e[1] - t2[1] - ns[1],
                      -wh[2] + k_q * q_e[2] - t2[2] - ns[2]))
    for j in range(3):
        out[_W + j] = t1[j]
    # expansion (‖ξ̇‖² denominator, the adopted reading)
    acc = _spring_law(at3(vs, _XI), at3(goal, _XI), at3(vs, _XID), at3(goal, _XID), gains[K_XI], gamma[2], k_e)
    for j in range(3):
        out[_XID + j] = acc[j]
        out[_XI + j] = vs[_XID + j]
    # q̇_F = ½ q_F ⊗ [ω_F, 0] (seed A eq. 8), quat_kinematics
    c0, c1, c2 = q[1] * w[2] - q[2] * w[1], q[2] * w[0] - q[0] * w[2], q[0] * w[1] - q[1] * w[0]
    out[_Q] = 0.5 * (q[3] * w[0] + c0)
    out[_Q + 1] = 0.5 * (q[3] * w[1] + c1)
    out[_Q + 2] = 0.5 * (q[3] * w[2] + c2)
    out[_Q + 3] = -0.5 * (q[0] * w[0] + q[1] * w[1] + q[2] * w[2])


@inner
def _unit_vs_attitude(vs):
    """The VS attitude normalized (4-tuple) and T = R(q_F) (9-tuple), as desired_states and
    desired_accelerations take them (robust to an integrator's norm drift)."""
    q = at4(vs, _Q)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qn = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    return qn, quat_matrix(qn[0], qn[1], qn[2], qn[3])


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _desired_states(vs, offset, offset_velocity, attitude_offset, rate_offset, pos, vel, att, rate):
    """Every satellite's desired position, velocity (O axes), attitude (relative to O) and rate
    (D_i axes) into the (N, ·) arrays (seed A eq. 6); mirrors virtual_structure.desired_states."""
    qn, T = _unit_vs_attitude(vs)
    w_F = at3(vs, _W)
    w_O = rmv(T, w_F)
    for i in range(offset.shape[0]):
        p = rmv(T, _scaled(vs, _XI, offset[i]))
        wp = cross3(w_O, p)
        a = rmv(T, _scaled(vs, _XID, offset[i]))
        b = rmv(T, _scaled(vs, _XI, offset_velocity[i]))
        for j in range(3):
            pos[i, j] = vs[_S + j] + p[j]
            vel[i, j] = vs[_V + j] + wp[j] + a[j] + b[j]
        g = quat4(attitude_offset[i])
        att[i, 0], att[i, 1], att[i, 2], att[i, 3] = quat_product(qn, g)
        a = rmtv(quat_matrix(g[0], g[1], g[2], g[3]), w_F)
        for j in range(3):
            rate[i, j] = a[j] + rate_offset[i, j]


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _desired_accelerations(vs, vs_dot, offset, offset_velocity, attitude_offset, rate_offset, centripetal,
                           acc, rate_dot):
    """The desired accelerations (O axes) and rate derivatives (D_i axes) into the (N, 3) arrays
    (seed A eq. 7, corrected; without the centripetal term as printed where ``centripetal`` is
    False); mirrors virtual_structure.desired_accelerations."""
    qn, T = _unit_vs_attitude(vs)
    w = rmv(T, at3(vs, _W))
    wd = rmv(T, at3(vs_dot, _W))
    for i in range(offset.shape[0]):
        p = rmv(T, _scaled(vs, _XI, offset[i]))
        st = rmv(T, _scaled(vs, _XID, offset[i]))
        dr = rmv(T, _scaled(vs, _XI, offset_velocity[i]))
        v = rmv(T, _scaled(vs_dot, _XID, offset[i]))  # T Ξ̈ s
        e = rmv(T, _scaled(vs, _XID, offset_velocity[i]))  # T Ξ̇ v
        c1, c2, c3 = cross3(wd, p), cross3(w, st), cross3(w, dr)
        a = (vs_dot[_V] + c1[0] + 2.0 * c2[0] + v[0] + 2.0 * c3[0] + 2.0 * e[0],
             vs_dot[_V + 1] + c1[1] + 2.0 * c2[1] + v[1] + 2.0 * c3[1] + 2.0 * e[1],
             vs_dot[_V + 2] + c1[2] + 2.0 * c2[2] + v[2] + 2.0 * c3[2] + 2.0 * e[2])
        if centripetal:
            c4 = cross3(w, cross3(w, p))
            a = (a[0] + c4[0], a[1] + c4[1], a[2] + c4[2])
        _store3(acc, i, a)
        g = attitude_offset[i]
        R_DF = quat_matrix(g[0], g[1], g[2], g[3])
        u = rmtv(R_DF, at3(vs, _W))  # ω_F in D axes
        v = rmtv(R_DF, at3(vs_dot, _W))
        c1 = cross3(vec3(rate_offset[i]), u)
        _store3(rate_dot, i, (v[0] - c1[0], v[1] - c1[1], v[2] - c1[2]))


# --------------------------------------------------------------------------- the whole pipeline
@outer
def evaluate_pipeline(X, N, vs_at, offset, offset_velocity, attitude_offset, rate_offset, gains, k_qF, k_p, k_a,
                      k_e, m_F, J_F, J_F_inv, goal, centripetal,
                      mass_d, J_d, K_r, K_v, K_omega, k_q, cap, cancel,
                      mass, J, Jinv, rotating, w_frame, origin, has_origin, kinds, mus,
                      dX, force_out, torque_out, dpos_out, dvel_out, datt_out, E_out, gamma_out):
    """The continuous pipeline at each state X[b] (B, n), normalized here in place, flat as
    FormationModel lays it out: [positions (3N), velocities (3N), quaternions (4N), rates (3N), VS (19)], the VS at
    ``vs_at`` = 13 N. Writes dX (B, n) and what the records need: the applied force (B, N, 3; N,
    frame axes) and torque (B, N, 3; N·m, body axes), the desired positions, velocities,
    attitudes (B, N, ·), E (B,) and Γ_v, Γ_ω, Γ_ξ (B, 3, 3, 3).

    VS: geometry (N, ·), gains (8, 3, 3) in the order K_R … K_FXI, scalars, J_F and its inverse,
    goal (19,). Tracking (eq. 13): design masses (N,) and inertias (N, 3, 3), gains K_r, K_v,
    K_omega (N, 3, 3), k_q (N,), the position-error cap (m, inf: none), ``cancel`` the orbital
    terms. Plant: as plant_kernel._derivative (the frame rate w_frame, gravity ``kinds``/``mus``).
    """
    pos_d, vel_d, att_d, rate_d = np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 4)), np.empty((N, 3))
    acc_d, rate_dot_d = np.empty((N, 3)), np.empty((N, 3))
    vs_dot, gamma = np.empty(19), np.empty((3, 3, 3))
    y, dy, zero, fi, taui = np.empty(13), np.empty(13), np.zeros(3), np.empty(3), np.empty(3)
    E_one = np.empty(1)
    A = att_d.shape[1]  # 4 (quaternions), as a run-time integer: the plant kernel's compiled derivative serves
    g0s = origin_gravities(origin, has_origin, kinds, mus)
    for b in range(X.shape[0]):
        x = X[b]
        for i in range(N):  # FormationModel.normalize: unit quaternions, the plant's and the VS's
            normalize_attitude(x, 6 * N + 4 * i, A)
        normalize_attitude(x, vs_at + _Q, A)
        vs = x[vs_at:vs_at + 19]
        _desired_states(vs, offset, offset_velocity, attitude_offset, rate_offset, pos_d, vel_d, att_d, rate_d)
        # the formation error E (seed A eqs. 15–17), rates compared in body axes
        formation_errors(N, x[0:3 * N].reshape((N, 3)), x[3 * N:6 * N].reshape((N, 3)),
                         x[6 * N:10 * N].reshape((N, 4)), x[10 * N:13 * N].reshape((N, 3)), pos_d, vel_d, att_d,
                         rate_d, rotating, w_frame, E_one)
        E = E_one[0]
        _vs_derivative(vs, E, gains, k_qF, k_p, k_a, k_e, m_F, J_F, J_F_inv, goal, vs_dot, gamma)
        _desired_accelerations(vs, vs_dot, offset, offset_velocity, attitude_offset, rate_offset, centripetal,
                               acc_d, rate_dot_d)
        for i in range(N):
            for j in range(3):
                y[j] = x[3 * i + j]
                y[3 + j] = x[3 * N + 3 * i + j]
                y[10 + j] = x[10 * N + 3 * i + j]
            for j in range(4):
                y[6 + j] = x[6 * N + 4 * i + j]
            q, w = at4(y, 6), at3(y, 10)
            f = tracking_force(at3(y, 0), at3(y, 3), pos_d[i], vel_d[i], acc_d[i], mass_d[i], K_r[i], K_v[i], cap)
            if cancel:  # the design model's natural acceleration (no force, no torque) fed back
                _plant_derivative(y, A, mass_d[i], J_d[i], J_d[i], rotating, w_frame, origin, has_origin, kinds,
                                  mus, g0s, zero, False, zero, dy)
                f = (f[0] - mass_d[i] * dy[3], f[1] - mass_d[i] * dy[4], f[2] - mass_d[i] * dy[5])
            # the torque of seed A eq. 13, on rates relative to the frame, or on inertial rates with
            # the frame's rate fed forward
            q_d, w_d, w_dot_d = quat4(att_d[i]), vec3(rate_d[i]), vec3(rate_dot_d[i])
            if cancel and rotating:
                w_d, w_dot_d = inertial_rate_feed_forward(w_d, w_dot_d, q_d, w_frame)
                w_rel = w
            else:
                w_rel = relative_rate(q, w, rotating, w_frame)
            tau = tracking_torque(J_d[i], w_dot_d, w_rel, w_d, q, q_d, k_q[i], K_omega[i])
            fi[0], fi[1], fi[2] = f[0], f[1], f[2]
            taui[0], taui[1], taui[2] = tau[0], tau[1], tau[2]
            _plant_derivative(y, A, mass[i], J[i], Jinv[i], rotating, w_frame, origin, has_origin, kinds, mus,
                              g0s, fi, False, taui, dy)
            for j in range(3):
                dX[b, 3 * i + j] = dy[j]
                dX[b, 3 * N + 3 * i + j] = dy[3 + j]
                dX[b, 10 * N + 3 * i + j] = dy[10 + j]
                force_out[b, i, j] = fi[j]
                torque_out[b, i, j] = taui[j]
                dpos_out[b, i, j] = pos_d[i, j]
                dvel_out[b, i, j] = vel_d[i, j]
            for j in range(4):
                dX[b, 6 * N + 4 * i + j] = dy[6 + j]
                datt_out[b, i, j] = att_d[i, j]
        for j in range(19):
            dX[b, vs_at + j] = vs_dot[j]
        E_out[b] = E
        for k in range(3):
            for r in range(3):
                for c in range(3):
                    gamma_out[b, k, r, c] = gamma[k, r, c]


# --------------------------------------------------------------------------- the Python side
def vs_law_arrays(gains, goal) -> tuple:
    """What :func:`_vs_derivative` takes after the state and E, from :class:`VSGains` and the
    goal: the gains (8, 3, 3) in the order K_R … K_FXI, k_q, k_p, k_a, k_e, m_F, J_F, J_F⁻¹ and
    the goal state (19,)."""
    return (np.stack([gains.K_r, gains.K_v, gains.K_Fv, gains.K_omega, gains.K_Fomega, gains.K_xi,
                      gains.K_xidot, gains.K_Fxi]).astype(float),
            float(gains.k_q), float(gains.k_p), float(gains.k_a), float(gains.k_e), float(gains.m_F),
            np.ascontiguousarray(gains.J_F, dtype=float), np.ascontiguousarray(gains.J_F_inv),
            np.ascontiguousarray(goal.as_state(), dtype=float))


def vs_derivative_compiled(vs: np.ndarray, E: np.ndarray, law: tuple):
    """virtual_structure.vs_derivative (seed A eqs. 8, 12) by the compiled law, for VS states
    (…, 19) and E (…); ``law`` from :func:`vs_law_arrays`. Returns (vs_dot (…, 19), the
    FormationFeedback (…, 3, 3))."""
    from ..control.virtual_structure import FormationFeedback
    rows_vs = np.ascontiguousarray(vs, dtype=float).reshape(-1, 19)
    rows_E = np.broadcast_to(np.asarray(E, dtype=float), np.shape(vs)[:-1]).reshape(-1)
    out, gamma = np.empty_like(rows_vs), np.empty((len(rows_vs), 3, 3, 3))
    for b in range(len(rows_vs)):
        _vs_derivative(rows_vs[b], float(rows_E[b]), *law, out[b], gamma[b])
    lead = np.shape(vs)[:-1]
    return out.reshape(np.shape(vs)), FormationFeedback(*(gamma[:, k].reshape(lead + (3, 3)) for k in range(3)))


class VSPipeline:
    """The compiled continuous pipeline of one :class:`~satform.sim.model.FormationModel`:
    ``derivative(t, y)`` and ``jacobian(t, y)`` for the stiff solver and ``records(times,
    states)`` for the recorder (see the module docstring). Build it where :meth:`refuses` finds
    no reason not to."""

    def __init__(self, model):
        plant, fsw = model.plant, model.fsw
        self.model = model
        N = self.N = plant.n_satellites
        self.vs_at = plant.state_size
        self.n_state = plant.state_size + 19  # one run's flat state
        self.batch = tuple(model.initial_state().shape[:-1])  # () or (B,)
        g, c = fsw.guidance, fsw.controller
        geo = g.geometry
        self._vs = (np.ascontiguousarray(geo.offset, dtype=float), np.ascontiguousarray(geo.offset_velocity),
                    np.ascontiguousarray(geo.attitude_offset), np.ascontiguousarray(geo.angular_velocity_offset),
                    *vs_law_arrays(g.gains, g.goal), bool(g.centripetal))
        design = c.design
        cap = c.max_position_error_m
        self._tracking = (*c.gain_arrays(N), math.inf if cap is None else float(cap),
                          bool(c.cancel_orbital_terms and design.has_orbital_terms))
        k = PlantConstants.of(plant)
        self._plant = (np.ascontiguousarray(plant.mass_kg, dtype=float),
                       kernel_array(np.broadcast_to(plant.inertia, (N, 3, 3))),
                       kernel_array(np.broadcast_to(plant._inertia_inv, (N, 3, 3))),
                       k.rotating, k.w_frame, k.origin, k.has_origin, k.kinds, k.mus)
        self._compile_announced()

    def _compile_announced(self) -> None:
        """Compile (or load) the kernel on the initial state, saying so where it compiles."""
        from .compiled import dispatcher_will_compile, log

        compiling = dispatcher_will_compile(evaluate_pipeline)
        if compiling:
            log.info("compiling the numba kernel 'vs_continuous' (the first run on this machine does it once; "
                     "later runs load it)…")
        start = time.perf_counter()
        self._evaluate(self._rows(np.asarray(self.model.initial_state(), dtype=float)))
        if compiling:
            log.info("compiled the numba kernel 'vs_continuous' in %.1f s", time.perf_counter() - start)

    @classmethod
    def refuses(cls, model) -> str | None:
        """Why the kernel cannot run ``model`` (None when it can)."""
        from ..components.registry import compiled_forms
        from ..dynamics.plant import Plant
        from .plant_kernel import _frame_refusal, frame_plant_forms

        plant, fsw = getattr(model, "plant", None), getattr(model, "fsw", None)
        if plant is None or fsw is None:
            return "the model is not a plant with flight software"
        if fsw.period_s is not None:
            return "the flight software is sampled (the plant kernel's case)"
        if type(plant) is not Plant:
            return f"the plant {type(plant).__name__} is not satform's Plant"
        if plant.torques or plant.devices:
            return "environment torques and devices have no vs_continuous form"
        if plant.attitude_parameters != "quaternion":
            return "MRP attitude (the stiff solver needs quaternions)"
        if "plant" not in frame_plant_forms(plant.frame):
            return f"reference frame {plant.frame.name!r} {_frame_refusal(plant.frame, KERNEL)}"
        for c in (*plant.forces, *fsw.components):
            if KERNEL not in compiled_forms(c):
                return f"{c.describe() if hasattr(c, 'describe') else type(c).__name__} has no vs_continuous form"
        if fsw.shapers or fsw.faults or fsw.network is not None:
            return "command shapers, faults and networks have no vs_continuous form"
        if fsw.guidance is None or getattr(fsw.guidance, "continuous_size", 0) != 19:
            return "the guidance is not the continuous virtual structure"
        return None

    def _evaluate(self, X: np.ndarray):
        """The pipeline at each row of X (B, n), already normalized; see evaluate_pipeline."""
        B, N = X.shape[0], self.N
        dX = np.empty_like(X)
        out = (np.empty((B, N, 3)), np.empty((B, N, 3)), np.empty((B, N, 3)), np.empty((B, N, 3)),
               np.empty((B, N, 4)), np.empty(B), np.empty((B, 3, 3, 3)))
        evaluate_pipeline(X, N, self.vs_at, *self._vs, *self._tracking, *self._plant, dX, *out)
        return dX, out

    def _rows(self, y: np.ndarray) -> np.ndarray:
        """A copy of y as rows (…, n₁) of one run's flat state each (the kernel normalizes them)."""
        return np.array(y.reshape(-1, self.n_state), dtype=float, order="C")

    def derivative(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt of the flat state y (B·n₁,) of B runs at t, as
        ``FormationModel.derivative(t, normalize(y), None)`` gives it (the accepted pipelines do
        not depend on t: the frames' rates are constant)."""
        return self._evaluate(self._rows(y))[0].reshape(y.shape)

    def jacobian(self, t: float, y: np.ndarray) -> np.ndarray:
        """The forward-difference Jacobian (n, n) of engine._batched_fd_jacobian, its n + 1
        states in one call."""
        n = y.size
        step = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(y), 1.0)
        stacked = np.concatenate([y[None, :], y[None, :] + np.diag(step)])
        f = self._evaluate(self._rows(stacked))[0].reshape(n + 1, n)
        return ((f[1:] - f[0]) / step[:, None]).T

    def records(self, times: np.ndarray, states: np.ndarray) -> dict[str, np.ndarray]:
        """What FormationModel.record gives at each of ``times`` (T,) for the flat states
        (T, B·n₁), stacked (T, [B,] ...), from one call."""
        from ..control.virtual_structure import VSState

        model = self.model
        lead = (len(times),) + self.batch
        x = self._rows(states)
        _, outputs = self._evaluate(x)  # x normalized in place
        force, torque, dpos, dvel, datt, E, gamma = (a.reshape(lead + a.shape[1:]) for a in outputs)
        s, extra = model.split(x.reshape(lead + (self.n_state,)))
        vs = VSState.unpack(extra)
        row = {"position": s.position.copy(), "velocity": s.velocity.copy(), "attitude": s.quaternion().copy(),
               "angular_velocity": s.angular_velocity.copy(), "force": force, "torque": torque,
               "desired_position": dpos, "desired_velocity": dvel, "desired_attitude": datt,
               "vs_position": vs.position.copy(), "vs_velocity": vs.velocity.copy(), "vs_attitude": vs.attitude.copy(),
               "vs_angular_velocity": vs.angular_velocity.copy(), "vs_expansion": vs.expansion.copy(),
               "vs_expansion_rate": vs.expansion_rate.copy(), "formation_error": E,
               "gamma_v": gamma[..., 0, 0, 0].copy(), "gamma_omega": gamma[..., 1, 0, 0].copy(),
               "gamma_xi": gamma[..., 2, 0, 0].copy()}
        return model._selected(row)
