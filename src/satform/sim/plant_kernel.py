"""The compiled plant: rigid-body dynamics between flight-software events in numba, the flight
software in Python (the ``plant`` compiled form).

Sampled flight software holds its actuators' output over a cycle, and that output changes only
where the actuators switch (a thruster pulse ends) or where a component has a breakpoint (a fault
window opens): between those times the plant is an ODE with constant inputs. This kernel
integrates it there — the engine's fixed-step RK4, steps cut at the switch times exactly as
:func:`satform.sim.engine._run_rk4` cuts them — while sensors, estimators, guidance, controllers,
shapers and the actuators' own logic run in Python at each sample, whatever they are (a user's
class included). Unlike the whole-run kernels (:mod:`satform.sim.kernels`), it assumes nothing of
the flight software beyond the sample/hold protocol.

Deny by default (DESIGN part C): the plant path runs when the frame, every force model and torque
model (none, here) and every device (none) declare the ``plant`` form, and so do the actuators and
every fault (declaring it says their held output is constant between the switch times and the
breakpoints, and is a force and torque — no device input, no held attitude).

The derivative mirrors :meth:`satform.dynamics.plant.Plant.derivative` operation for operation
(frame terms, forces, Euler's equation, kinematics) so the two paths agree to round-off
(``tests/test_plant_kernel.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import kernels
from .jit import drop_stale_numba_cache, inner, kernel_array, outer
from .kernels import attitude_kinematics, normalize_attitude
from .threads import over_satellites

__all__ = ["KERNEL", "PlantStepper", "advance_pieces"]

drop_stale_numba_cache(__file__, [kernels.__file__])  # numba checks only this file's own source

KERNEL = "plant"

FORCE_TWO_BODY = 1  # g(r) − g(r₀), or g(r) where the frame's origin is the Earth's centre
FORCE_CW = 2  # −n² (s − 3 (s·r̂₀) r̂₀)


# --------------------------------------------------------------------------- scalar pieces
# Vectors are passed and returned as scalars (tuples), not written into scratch arrays: less
# for numba to compile, and nothing for LLVM to keep in memory.
@njit(cache=True, inline="always")
def _gravity(v0, v1, v2, mu):
    """``−μ v / |v|³`` (3 scalars); mirrors frames.two_body_acceleration."""
    rn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    c = rn * rn * rn  # as frames.two_body_acceleration: the same bits on every CPU
    return -mu * v0 / c, -mu * v1 / c, -mu * v2 / c


@inner
def origin_gravities(origin, has_origin, kinds, mus):
    """Two-body gravity at the frame's origin for each force model (F, 3), m/s² (zeros where
    there is no origin, or for a CW model): computed once per call of a kernel, not per step."""
    g0s = np.empty((kinds.shape[0], 3))  # np.empty as the kernels' scratch: one allocator to compile
    for f in range(kinds.shape[0]):
        if kinds[f] == FORCE_TWO_BODY and has_origin:
            g0s[f, 0], g0s[f, 1], g0s[f, 2] = _gravity(origin[0], origin[1], origin[2], mus[f])
        else:
            g0s[f, 0], g0s[f, 1], g0s[f, 2] = 0.0, 0.0, 0.0
    return g0s


@inner
def _specific(p0, p1, p2, origin, has_origin, kinds, mus, g0s):
    """Sum of the force models at the position p (m/s², frame axes): (a0, a1, a2, False when
    there are none); g0s (F, 3) from :func:`origin_gravities`. Mirrors
    Plant.specific_acceleration with TwoBodyGravity and LinearizedGravity."""
    any_force = False
    s0, s1, s2 = 0.0, 0.0, 0.0
    for f in range(kinds.shape[0]):
        mu = mus[f]
        if kinds[f] == FORCE_TWO_BODY:
            a0, a1, a2 = _gravity(p0 + origin[0], p1 + origin[1], p2 + origin[2], mu)
            if has_origin:
                a0, a1, a2 = a0 - g0s[f, 0], a1 - g0s[f, 1], a2 - g0s[f, 2]
        else:  # FORCE_CW about the origin
            r0n = math.sqrt(origin[0] * origin[0] + origin[1] * origin[1] + origin[2] * origin[2])
            n2 = mu / math.pow(r0n, 3.0)
            u0, u1, u2 = origin[0] / r0n, origin[1] / r0n, origin[2] / r0n
            radial = p0 * u0 + p1 * u1 + p2 * u2
            a0 = -n2 * (p0 - 3.0 * radial * u0)
            a1 = -n2 * (p1 - 3.0 * radial * u1)
            a2 = -n2 * (p2 - 3.0 * radial * u2)
        if any_force:
            s0, s1, s2 = s0 + a0, s1 + a1, s2 + a2
        else:
            s0, s1, s2 = a0, a1, a2
            any_force = True
    return s0, s1, s2, any_force


@njit(cache=True, inline="always")
def _rotate(q0, q1, q2, qw, v0, v1, v2):
    """``R(q) v`` (3 scalars); mirrors attitude.quat_rotate."""
    t0 = 2.0 * (q1 * v2 - q2 * v1)
    t1 = 2.0 * (q2 * v0 - q0 * v2)
    t2 = 2.0 * (q0 * v1 - q1 * v0)
    return v0 + qw * t0 + (q1 * t2 - q2 * t1), v1 + qw * t1 + (q2 * t0 - q0 * t2), v2 + qw * t2 + (q0 * t1 - q1 * t0)


@njit(cache=True, inline="always")
def _natural(p0, p1, p2, v0, v1, v2, rotating, w_frame, origin, has_origin, kinds, mus, g0s):
    """The acceleration with no applied force (3 scalars, m/s², frame axes) and whether there
    is any: the force models, and a constant-rate frame's apparent terms (LVLHFrame.kinematic_
    acceleration: specific − 2 ω × ṡ − ω × (ω × s))."""
    a0, a1, a2, any_acc = _specific(p0, p1, p2, origin, has_origin, kinds, mus, g0s)
    if rotating:
        w0, w1, w2 = w_frame[0], w_frame[1], w_frame[2]
        c0, c1, c2 = 2.0 * (w1 * v2 - w2 * v1), 2.0 * (w2 * v0 - w0 * v2), 2.0 * (w0 * v1 - w1 * v0)
        x0, x1, x2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
        e0, e1, e2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0
        if any_acc:
            a0, a1, a2 = a0 - c0 - e0, a1 - c1 - e1, a2 - c2 - e2
        else:
            a0, a1, a2 = -c0 - e0, -c1 - e1, -c2 - e2
            any_acc = True
    return a0, a1, a2, any_acc


def _derivative_source(y, A, mass, J, Jinv, rotating, w_frame, origin, has_origin, kinds, mus, g0s,
                       force, force_is_body, tau, dy):
    """dy/dt of one satellite's state y = [r (3), v (3), attitude (A), ω (3)] with a held force
    (frame axes, or body axes when ``force_is_body``) and body torque; mirrors Plant.derivative
    in an inertial frame or a constant-rate one (a circular orbit's LVLH)."""
    ia, iw = 6, 6 + A
    v0, v1, v2 = y[3], y[4], y[5]
    a0, a1, a2, has_acc = _natural(y[0], y[1], y[2], v0, v1, v2, rotating, w_frame, origin, has_origin, kinds,
                                   mus, g0s)
    if A == 4:
        q0, q1, q2, q3 = y[ia], y[ia + 1], y[ia + 2], y[ia + 3]
    else:  # quat_from_mrp
        s0, s1, s2 = y[ia], y[ia + 1], y[ia + 2]
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        d = 1.0 + n2
        q0, q1, q2, q3 = 2.0 * s0 / d, 2.0 * s1 / d, 2.0 * s2 / d, (1.0 - n2) / d
    if force_is_body:  # FlightSoftware._commands: thrust is fixed in the body
        f0, f1, f2 = _rotate(q0, q1, q2, q3, force[0], force[1], force[2])
    else:
        f0, f1, f2 = force[0], force[1], force[2]
    dy[0], dy[1], dy[2] = v0, v1, v2
    if has_acc:
        dy[3], dy[4], dy[5] = a0 + f0 / mass, a1 + f1 / mass, a2 + f2 / mass
    else:
        dy[3], dy[4], dy[5] = f0 / mass, f1 / mass, f2 / mass
    # Euler's equation (rotation.euler_rate)
    o0, o1, o2 = y[iw], y[iw + 1], y[iw + 2]
    h0 = o0 * J[0, 0] + o1 * J[0, 1] + o2 * J[0, 2]
    h1 = o0 * J[1, 0] + o1 * J[1, 1] + o2 * J[1, 2]
    h2 = o0 * J[2, 0] + o1 * J[2, 1] + o2 * J[2, 2]
    r0 = tau[0] - (o1 * h2 - o2 * h1)
    r1 = tau[1] - (o2 * h0 - o0 * h2)
    r2 = tau[2] - (o0 * h1 - o1 * h0)
    dy[iw] = r0 * Jinv[0, 0] + r1 * Jinv[0, 1] + r2 * Jinv[0, 2]
    dy[iw + 1] = r0 * Jinv[1, 0] + r1 * Jinv[1, 1] + r2 * Jinv[1, 2]
    dy[iw + 2] = r0 * Jinv[2, 0] + r1 * Jinv[2, 1] + r2 * Jinv[2, 2]
    # the body rate relative to the frame (rotation.relative_body_rate), then the kinematics
    if rotating:
        b0, b1, b2 = _rotate(-q0, -q1, -q2, q3, w_frame[0], w_frame[1], w_frame[2])
        b0, b1, b2 = o0 - b0, o1 - b1, o2 - b2
    else:
        b0, b1, b2 = o0, o1, o2
    attitude_kinematics(y, ia, A, b0, b1, b2, dy)


#: The derivative as a call (the VS pipeline's, compiled once), and inlined into the one call site
#: of :func:`advance_pieces`' stage loop (about a fifth faster there; compiled inside it).
_derivative = inner(_derivative_source)
_derivative_inlined = njit(cache=True, inline="always")(_derivative_source)


@outer(nogil=True)
def advance_pieces(x, N, A, mass, J, Jinv, rotating, w_frame, origin, has_origin, kinds, mus,
                   piece_h, piece_out, forces, force_is_body, torques, i0, i1):
    """Advance satellites i0 … i1 − 1 of every run of x (B, n) in place over the pieces (P,) —
    RK4 steps of length ``piece_h[p]`` (s) with the held output ``piece_out[p]`` of the tables
    ``forces`` (M, B, N, 3) (N; body axes where ``force_is_body[m]``, else frame axes) and
    ``torques`` (M, B, N, 3) (N·m, body axes) — normalizing after each, as engine._run_rk4 does.
    A: the attitude size (4 quaternions, 3 MRPs, a run-time value: a constant would let LLVM unroll the
    loops over the state, 8 % faster but 1.3 s more to compile, measured); mass (N,), J, Jinv (N, 3, 3).
    Releases the GIL: threads may advance other satellites."""
    m = 9 + A
    y = np.empty(m)
    tmp = np.empty(m)
    ks = np.empty((4, m))
    g0s = origin_gravities(origin, has_origin, kinds, mus)
    for b in range(x.shape[0]):
        for i in range(i0, i1):
            blocks = (3 * i, 3 * N + 3 * i, 6 * N + A * i, (6 + A) * N + 3 * i)
            for j in range(3):
                y[j] = x[b, blocks[0] + j]
                y[3 + j] = x[b, blocks[1] + j]
                y[6 + A + j] = x[b, blocks[3] + j]
            for j in range(A):
                y[6 + j] = x[b, blocks[2] + j]
            for p in range(piece_h.shape[0]):
                h = piece_h[p]
                o = piece_out[p]
                f, body, tau = forces[o, b, i], force_is_body[o], torques[o, b, i]
                for j in range(m):
                    tmp[j] = y[j]
                for s in range(4):  # the classical stages
                    _derivative_inlined(tmp, A, mass[i], J[i], Jinv[i], rotating, w_frame, origin, has_origin,
                                        kinds, mus, g0s, f, body, tau, ks[s])
                    if s < 3:
                        c = h if s == 2 else 0.5 * h
                        for j in range(m):
                            tmp[j] = y[j] + c * ks[s, j]
                c = h / 6.0
                for j in range(m):
                    y[j] = y[j] + c * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
                normalize_attitude(y, 6, A)
            for j in range(3):
                x[b, blocks[0] + j] = y[j]
                x[b, blocks[1] + j] = y[3 + j]
                x[b, blocks[3] + j] = y[6 + A + j]
            for j in range(A):
                x[b, blocks[2] + j] = y[6 + j]


@outer(nogil=True)
def natural_accelerations(position, velocity, rotating, w_frame, origin, has_origin, kinds, mus, out, r0, r1):
    """The acceleration with no applied force (m/s², frame axes) of rows r0 … r1 − 1 of
    position, velocity (R, 3) into out (R, 3): the force models plus a constant-rate frame's
    apparent terms; mirrors Plant.natural_acceleration as :func:`_derivative` does. No GIL."""
    g0s = origin_gravities(origin, has_origin, kinds, mus)
    for r in range(r0, r1):
        a0, a1, a2, any_acc = _natural(position[r, 0], position[r, 1], position[r, 2], velocity[r, 0],
                                       velocity[r, 1], velocity[r, 2], rotating, w_frame, origin, has_origin, kinds,
                                       mus, g0s)
        if any_acc:
            out[r, 0], out[r, 1], out[r, 2] = a0, a1, a2
        else:
            out[r, 0], out[r, 1], out[r, 2] = 0.0, 0.0, 0.0


@dataclass(frozen=True)
class PlantConstants:
    """What the compiled plant functions take of a plant's frame and force models."""

    rotating: bool
    w_frame: np.ndarray  # (3,) rad/s, frame axes (zeros when not rotating)
    origin: np.ndarray  # (3,) m, the frame's origin from the Earth's centre (zeros when none)
    has_origin: bool
    kinds: np.ndarray  # (F,) FORCE_TWO_BODY or FORCE_CW
    mus: np.ndarray  # (F,) m³/s²

    @classmethod
    def of(cls, plant) -> PlantConstants:
        from ..frames import LVLHFrame

        frame = plant.frame
        rotating = isinstance(frame, LVLHFrame)
        origin = frame.origin_from_earth(0.0) if frame.has_earth else None
        return cls(rotating, np.array(frame.rate, dtype=float) if rotating else np.zeros(3),
                   np.zeros(3) if origin is None else np.array(origin, dtype=float), origin is not None,
                   np.array([FORCE_TWO_BODY if f.type_name == "two_body" else FORCE_CW for f in plant.forces],
                            dtype=np.int64),
                   np.array([f.mu for f in plant.forces], dtype=float))

    @staticmethod
    def refuses(plant) -> str | None:
        """Why the compiled functions cannot stand for this plant's frame and forces (or None)."""
        from ..components.registry import compiled_forms

        if KERNEL not in frame_plant_forms(plant.frame):
            return f"reference frame {plant.frame.name!r} {_frame_refusal(plant.frame)}"
        for c in plant.forces:
            if KERNEL not in compiled_forms(c):
                return f"{c.describe() if hasattr(c, 'describe') else type(c).__name__} has no plant form"
        return None

    def natural_acceleration(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """:func:`natural_accelerations` of (…, 3) arrays, threads sharing the rows."""
        p = np.ascontiguousarray(position, dtype=float).reshape(-1, 3)
        v = np.ascontiguousarray(velocity, dtype=float).reshape(-1, 3)
        out = np.empty_like(p)
        over_satellites(natural_accelerations, len(p), p, v, self.rotating, self.w_frame, self.origin,
                        self.has_origin, self.kinds, self.mus, out)
        return out.reshape(np.shape(position))


# --------------------------------------------------------------------------- the Python side
@dataclass
class _Cycle:
    """One flight-software cycle's schedule: the pieces of its steps and the outputs they hold."""

    t_sample: float
    first_piece: np.ndarray  # (steps + 1,) index of each step's first piece
    piece_h: np.ndarray  # (P,) s
    piece_out: np.ndarray  # (P,) index into the tables
    forces: np.ndarray  # (M, B, N, 3)
    force_is_body: np.ndarray  # (M,) bool
    torques: np.ndarray  # (M, B, N, 3)
    step_out: np.ndarray  # (steps,) the output each step starts with
    outputs: list  # the held outputs (Output), as the flight software gave them


class PlantStepper:
    """Advances a :class:`~satform.sim.model.FormationModel`'s plant between the engine's events
    (samples, records, the end) in the compiled kernel; see the module docstring.

    The engine builds one for a run where :meth:`refuses` finds no reason not to.
    """

    def __init__(self, model, step_s: float, sample_every: int):

        plant = model.plant
        self.model, self.h, self.sample_every = model, float(step_s), int(sample_every)
        self.N, self.A = plant.n_satellites, plant.attitude_size
        self.mass = np.ascontiguousarray(plant.mass_kg, dtype=float)
        self.J = kernel_array(np.broadcast_to(plant.inertia, (self.N, 3, 3)))
        self.Jinv = kernel_array(np.broadcast_to(plant._inertia_inv, (self.N, 3, 3)))
        c = PlantConstants.of(plant)
        self.rotating, self.w_frame, self.origin, self.has_origin = c.rotating, c.w_frame, c.origin, c.has_origin
        self.kinds, self.mus = c.kinds, c.mus
        self.breakpoints = sorted(set(model.fsw.breakpoints()))
        self._cycle: _Cycle | None = None
        self._announced = False

    @classmethod
    def refuses(cls, model) -> str | None:
        """Why the plant path cannot run ``model`` (None when it can)."""
        from ..components.registry import compiled_forms
        from ..dynamics.plant import Plant

        plant, fsw = model.plant, model.fsw
        if fsw.period_s is None:
            return "the flight software is continuous (evaluated inside the derivative)"
        if type(plant) is not Plant:
            return f"the plant {type(plant).__name__} is not satform's Plant"
        if plant.torques or plant.devices:
            return "environment torques and devices (reaction wheels) have no plant form"
        refusal = PlantConstants.refuses(plant)
        if refusal is not None:
            return refusal
        for c in (fsw.actuator, *fsw.faults):
            if KERNEL not in compiled_forms(c):
                return f"{c.describe() if hasattr(c, 'describe') else type(c).__name__} has no plant form"
        return None

    # ------------------------------------------------------------------ the engine's call
    def advance(self, x: np.ndarray, k0: int, k1: int, memory) -> np.ndarray:
        """The state after steps k0 … k1 − 1 (all in one cycle, which started at the last sample)."""
        cycle = self._schedule(memory)
        j0 = k0 - int(round(cycle.t_sample / self.h))
        a, b = cycle.first_piece[j0], cycle.first_piece[j0 + (k1 - k0)]
        flat = np.array(x.reshape(-1, x.shape[-1]), dtype=float)  # a copy: the kernel works in place
        compiling = False
        if not self._announced:
            self._announced = True
            from .compiled import dispatcher_will_compile, log
            compiling = dispatcher_will_compile(advance_pieces)
            if compiling:
                log.info("compiling the numba plant kernel (the first run on this machine does it once; later runs "
                         "load it)…")
                start = time.perf_counter()
        over_satellites(advance_pieces, self.N, flat, self.N, self.A, self.mass, self.J, self.Jinv, self.rotating,
                        self.w_frame, self.origin, self.has_origin, self.kinds, self.mus, cycle.piece_h[a:b],
                        cycle.piece_out[a:b], cycle.forces, cycle.force_is_body, cycle.torques)
        if compiling:
            log.info("compiled the numba plant kernel in %.1f s", time.perf_counter() - start)
        return flat.reshape(x.shape)

    def held_at(self, k: int, memory):
        """The output held at the start of step k of the current cycle (what ``model.hold``
        gives there), from the cycle's schedule."""
        cycle = self._schedule(memory)
        j = k - int(round(cycle.t_sample / self.h))
        if 0 <= j < len(cycle.step_out):
            return cycle.outputs[cycle.step_out[j]]
        return self.model.hold(k * self.h, memory)

    def pieces_between(self, k0: int, k1: int, memory) -> int:
        """How many RK4 pieces steps k0 … k1 − 1 take (a cut step takes more than one)."""
        cycle = self._schedule(memory)
        j0 = k0 - int(round(cycle.t_sample / self.h))
        return int(cycle.first_piece[j0 + (k1 - k0)] - cycle.first_piece[j0])

    # ------------------------------------------------------------------ one cycle's schedule
    def _schedule(self, memory) -> _Cycle:
        """The pieces of every step of the cycle that started at the last sample: each step
        whole, or cut at the switch times strictly inside it (more than 1e-9 of a step from its
        ends), as engine._run_rk4 cuts them; and the output each piece holds — at the step's
        start for a whole step, at a piece's middle for a cut one."""
        if self._cycle is not None and self._cycle.t_sample == memory.t_sample:
            return self._cycle
        h = self.h
        k_start = int(round(memory.t_sample / h))
        switches = np.sort(self.model.fsw.switch_times_absolute(memory))
        t = (k_start + np.arange(self.sample_every)) * h  # as engine._run_rk4 computes them
        t1 = t + h
        tol = 1e-9 * (t1 - t)
        lo = np.searchsorted(switches, t + tol, side="right")
        hi = np.searchsorted(switches, t1 - tol, side="left")
        held = _HeldOutputs(self.model, memory, switches, self.breakpoints, h)
        whole = held.indices(t)
        cut = hi > lo
        first = np.concatenate([[0], np.cumsum(np.where(cut, hi - lo + 1, 1))])
        hs = np.full(first[-1], h)
        outs = np.empty(first[-1], dtype=np.int64)
        outs[first[:-1][~cut]] = whole[~cut]
        for j in np.flatnonzero(cut):
            cuts = [float(c) for c in switches[lo[j]:hi[j]]]
            for n, (a, b) in enumerate(zip([float(t[j])] + cuts, cuts + [float(t1[j])])):
                hs[first[j] + n] = b - a
                outs[first[j] + n] = held.index(0.5 * (a + b))
        forces, is_body, torques = self._tables(held.outputs)
        self._cycle = _Cycle(float(memory.t_sample), first, hs, outs, forces, is_body, torques, whole, held.outputs)
        return self._cycle

    def _tables(self, outputs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, B, N, 3) forces and torques and the (M,) body-axes flags of the held outputs
        (each output broadcast into its slot: one write per table)."""
        lead = self.model._x0_plant.shape[:-1]
        shape = (len(outputs), lead[0] if lead else 1, self.N, 3)
        forces, torques = np.empty(shape), np.empty(shape)
        is_body = np.empty(len(outputs), dtype=np.bool_)
        for m, out in enumerate(outputs):
            if out.device_inputs or out.attitude is not None:
                raise RuntimeError("the plant path holds forces and torques only")  # refuses() prevents it
            is_body[m] = out.force_ref is None and out.force_body is not None
            f = out.force_body if is_body[m] else out.force_ref
            forces[m] = 0.0 if f is None else f
            torques[m] = 0.0 if out.torque is None else out.torque
        return forces, is_body, torques


class _HeldOutputs:
    """The held outputs of one cycle, asked of the flight software once per interval between
    its switch times and breakpoints (where the output is constant, by the ``plant`` form's
    promise); a time within 1e-9 of a step of an edge is asked directly, as the numpy path
    asks it (rounding may put it either side)."""

    def __init__(self, model, memory, switches: np.ndarray, breakpoints: list[float], h: float):
        self.model, self.memory = model, memory
        self.edges = np.array(sorted(set(switches.tolist()) | set(breakpoints) | {float(memory.t_sample)}))
        self.near = 1e-9 * h
        self.outputs: list = []
        self._by_interval: dict[int, int] = {}
        self._by_time: dict[float, int] = {}

    def _ask(self, table: dict, key, t: float) -> int:
        if key not in table:
            table[key] = len(self.outputs)
            self.outputs.append(self.model.hold(t, self.memory))
        return table[key]

    def indices(self, times: np.ndarray) -> np.ndarray:
        """The output index held at each of ``times`` (int64)."""
        e = self.edges
        i = np.searchsorted(e, times, side="right")
        below = np.abs(times - e[np.maximum(i - 1, 0)])
        above = np.abs(times - e[np.minimum(i, len(e) - 1)])
        near = np.minimum(below, above) <= self.near
        out = np.empty(len(times), dtype=np.int64)
        for j in np.flatnonzero(near):
            out[j] = self._ask(self._by_time, float(times[j]), float(times[j]))
        far = np.flatnonzero(~near)
        if far.size:
            keys, at = np.unique(i[far], return_index=True)
            found = np.array([self._ask(self._by_interval, int(k), float(times[far[a]])) for k, a in zip(keys, at)])
            out[far] = found[np.searchsorted(keys, i[far])]
        return out

    def index(self, t: float) -> int:
        return self.indices(np.array([t]))[0]


def _frame_refusal(frame, form: str = KERNEL) -> str:
    from ..frames import LVLHFrame

    if isinstance(frame, LVLHFrame):
        return f"has no {form} form: its reference orbit is elliptic or propagated (its rate varies)"
    return f"has no {form} form: non-rotating axes that move with the reference orbit (the plant kernel has " \
        "inertial axes fixed in deep space or at the Earth's centre, and a circular orbit's LVLH)"


def frame_plant_forms(frame) -> frozenset[str]:
    """``{"plant"}`` for the frames the plant kernel implements: inertial axes fixed at a point
    in deep space or at the Earth's centre, and a circular orbit's LVLH frame (constant rate)."""
    from ..frames import CircularOrbit, InertialFrame, LVLHFrame

    if type(frame) is LVLHFrame and type(frame.orbit) is CircularOrbit:
        return frozenset({KERNEL})
    if type(frame) is InertialFrame and (frame.origin == "earth" or frame.orbit is None):
        return frozenset({KERNEL})
    return frozenset()
