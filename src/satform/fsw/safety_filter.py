"""Control-barrier-function (CBF) safety filter: a command shaper that keeps every pair of
satellites outside a keep-out radius with the smallest change to the nominal force.

Frames and units: positions (m), velocities (m/s) and forces (N) in the reference frame O (LVLH
in the SPHERES scenarios), attitudes ``att(B_i/O)`` as scalar-last quaternions, per-axis force
limits in body axes. Arrays are over (..., N, 3): leading batch axes, N satellites.

Barrier with braking distance (derivation)
------------------------------------------
For a pair (i, j) let p = p_i − p_j, v = v_i − v_j, d = |p|, n = p/d, ḋ = n·v, and the
keep-out radius r = (D_i + D_j)/2 + margin (D: the vehicles' diameters). The distance
h = d − r has relative degree 2 in the forces and the actuators are weak, so a barrier on h
alone acts too late. A pair closing at speed c = max(0, −ḋ) needs c²/(2 a_b) to stop when it can
decelerate relative to each other by a_b; the safe set is "the gap exceeds the braking
distance". The flight software holds its command for one period T (zero-order hold), during
which the gap closes by about c·T, and by up to (w_i + w_j)·T² more: the held command may change
the relative speed by (w_i + w_j)·T (w_k = cap/m_k, the per-axis authority), and on/off thrusters
deliver that early in the cycle, so it acts for most of T. The gap is tightened to
g = d − r − c·T − (w_i + w_j)·T² and

    h_b = 2 a_b g − c²                      (m²/s²; h_b ≥ 0 ⇔ c ≤ √(2 a_b g))

the squared form of √(2 a_b g) + ḋ ≥ 0 (same zero set for ḋ < 0), chosen because it has no
1/√g singularity at the keep-out boundary. While closing, ċ = −d̈ and

    ḣ_b = 2 a_b ḋ + (2 c + 2 a_b T) d̈,
    d̈   = n·(a_i − a_j) + (|v|² − ḋ²)/d,     a_k = F_k/m_k + a_nat,k,

with a_nat the design model's natural acceleration (gravity and the LVLH apparent terms; zero
in an inertial frame without forces). The CBF condition ḣ_b ≥ −α h_b (Ames et al. 2017, 2019;
α a class-K gain, 1/s) is then linear in the commanded forces:

    n·(F_i/m_i − F_j/m_j) ≥ (2 a_b c − α h_b)/(2 c + 2 a_b T) − n·(a_nat,i − a_nat,j) − (|v|² − ḋ²)/d.

At the boundary (h_b = 0) it asks for a relative deceleration 2 a_b c/(2c + 2 a_b T) ≤ a_b. The
row is used for separating pairs too (c = 0: d̈ ≥ −α g/T, a bound on how hard they may turn
back), which keeps it continuous at ḋ = 0; in continuous flight software (T = 0) a separating
pair gets no row. The guaranteed deceleration is a fraction of the average authority,
a_b = braking_fraction · cap · (1/m_i + 1/m_j), cap the actuators' per-axis capacity (a box
±cap in body axes contains the ball of radius cap, so cap/m_k is available along any n). The
rest of the authority covers what the barrier leaves out: a satellite braking in several pairs
at once, the torque's share of the thrusters, pulse quantisation and the natural-acceleration
model error. This is the "braking" or backup-manoeuvre idea (Squires et al. 2018; Gurriet et
al. 2018) in closed form for a constant-deceleration backup.

Quadratic programme (one per flight-software sample and batch element)
----------------------------------------------------------------------
Pairs closer than the activation distance are active (:func:`satform.control.close_pairs.close_pairs`,
O(N) for a bounded density). By default that distance is r + v̄T + v̄²/(2 a_b) with v̄ twice the
largest speed of the sample (a bound on every closing speed), so a pair left out has h_b > 0; a
fixed one (``activation_distance_m``, or ``max_relative_speed_m_s`` for v̄) trades that guarantee
for smaller QPs in fast, large swarms. The k satellites they involve are the decision variables, every
other satellite keeps its nominal command unchanged (bit for bit). With z_k = F_k/cap (scaled
force, reference frame) and one slack s_p ≥ 0 per pair:

    minimise   ½ Σ_k |z_k − z_nom,k|² + Σ_p (½ ρ s_p² + ρ₁ s_p)
    subject to (w_i n·z_i − w_j n·z_j)/(w_i + w_j) + s_p ≥ b_p/(w_i + w_j)    (CBF, w_k = cap/m_k)
               −1 ≤ M_kᵀ z_k ≤ 1                                            (body-axes box)
               s_p ≥ 0

M_k = R(q_k) the body-to-reference rotation of the commanded attitude: the body components of
the force are linear rows of Mᵀ, so the box is exact and stays linear. The slacks keep the QP
feasible; a sample where one exceeds ``INFEASIBLE_TOL`` (scaled acceleration units) is counted
as infeasible. When the nominal command already meets every row, the QP is skipped. OSQP
(Stellato et al. 2020) solves it; the constraint matrix has a fixed sparsity pattern for a
given active-pair structure, so a solver is set up once per structure and updated
(``update(q, l, u, Ax)``) and warm-started while the structure lasts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
import scipy.sparse as sp
from pydantic import Field

from ..attitude import quat_to_matrix
from ..components.registry import Var, register
from ..components.spec import Strict
from ..control.close_pairs import close_pairs
from .shapers import Shaper

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["SafetyFilterSpec", "SafetyFilter", "SafetyFilterMemory", "PairRows", "cbf_rows", "activation_distance",
           "INFEASIBLE_TOL"]

#: A slack above this (scaled acceleration, 1) marks the sample infeasible.
INFEASIBLE_TOL = 1e-4
#: Slack penalties ρ (quadratic) and ρ₁ (linear, exact-penalty) of the QP.
SLACK_QUADRATIC, SLACK_LINEAR = 1e3, 1e3
#: Default activation distance as a multiple of the largest keep-out radius (at least).
ACTIVATION_RADII = 3.0
_INFINITY = 1e30
_OSQP_SETTINGS = {"verbose": False, "warm_starting": True, "polishing": True, "eps_abs": 1e-7, "eps_rel": 1e-7,
                  "max_iter": 20000}


# ======================================================================= spec
class SafetyFilterSpec(Strict):
    """``margin_m`` above contact (m), ``alpha`` (class-K gain, 1/s), ``braking_fraction`` of the
    per-axis capacity guaranteed for braking, and the activation distance (m) — given, or derived
    from ``max_relative_speed_m_s`` (keep-out + one period + braking distance at that speed), or
    by default at each sample from twice the largest speed (no pair left out can be unsafe).
    ``contact_distance_m`` replaces the vehicles' diameters (required where they give none)."""

    type: Literal["safety_filter"]
    margin_m: float = Field(0.05, ge=0)
    alpha: float = Field(0.5, gt=0)
    braking_fraction: float = Field(0.5, gt=0, le=1)
    activation_distance_m: float | None = Field(None, gt=0)
    max_relative_speed_m_s: float | None = Field(None, gt=0)
    contact_distance_m: float | None = Field(None, gt=0)


# ======================================================================= barrier rows
@dataclass(frozen=True)
class PairRows:
    """The CBF rows of P pairs: unit LOS ``n`` (P, 3) from j to i, acceleration weights
    ``w_i``, ``w_j`` = cap/m (P,) (m/s² per unit scaled force), lower bounds ``b`` (P,) on
    n·(w_i z_i − w_j z_j) (m/s²; −inf: no row), and the barrier ``h`` (P,) (m²/s²)."""

    n: np.ndarray
    w_i: np.ndarray
    w_j: np.ndarray
    b: np.ndarray
    h: np.ndarray


def cbf_rows(p: np.ndarray, v: np.ndarray, a_nat: np.ndarray | None, i: np.ndarray, j: np.ndarray,
             w: np.ndarray, keep_out_m: np.ndarray, braking: float, alpha: float, period_s: float,
             quantum: np.ndarray | None = None) -> PairRows:
    """The linear CBF condition of each pair (module docstring).

    Parameters
    ----------
    p, v : ndarray (N, 3)
        Positions (m) and velocities (m/s), reference frame.
    a_nat : ndarray (N, 3) or None
        Natural acceleration (m/s², reference frame); None: zero.
    i, j : ndarray (P,) int
        The pairs.
    w : ndarray (N,)
        cap/m of each satellite (m/s² per unit scaled force).
    keep_out_m : ndarray (P,)
        Keep-out radius of each pair (m).
    braking : float
        braking_fraction: a_b = braking · (w_i + w_j) (m/s²).
    alpha : float
        Class-K gain (1/s).
    period_s : float
        Zero-order-hold period T (s); 0 for continuous flight software.
    quantum : ndarray (N,) or None
        Largest acceleration error of each satellite's pulse rounding (m/s²), added to the
        bound of its pairs (robustness to the actuators' impulse quantum).
    """
    dp, dv = p[i] - p[j], v[i] - v[j]
    d = np.linalg.norm(dp, axis=-1)
    n = np.where(d[:, None] > 1e-9, dp / np.maximum(d, 1e-9)[:, None], np.array([1.0, 0.0, 0.0]))
    d = np.maximum(d, 1e-9)
    d_dot = np.sum(n * dv, axis=-1)
    c = np.maximum(0.0, -d_dot)  # closing speed (m/s)
    a_b = braking * (w[i] + w[j])
    # gap tightened by one period of closing at the present speed, and by what one held command can
    # add to it: a relative Δv of up to (w_i + w_j)·T delivered early in the cycle, coasting ≈ T
    g = d - keep_out_m - c * period_s - (w[i] + w[j]) * period_s ** 2
    h = 2.0 * a_b * g - c * c
    drift = (np.sum(dv * dv, axis=-1) - d_dot ** 2) / d  # tangential (centripetal) part of d̈
    if a_nat is not None:
        drift = drift + np.sum(n * (a_nat[i] - a_nat[j]), axis=-1)
    denominator = 2.0 * c + 2.0 * a_b * period_s
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(denominator > 0, (2.0 * a_b * c - alpha * h) / denominator, -np.inf)
    b = need - drift if quantum is None else need - drift + quantum[i] + quantum[j]
    return PairRows(n, w[i], w[j], b, h)


# ======================================================================= QP
class _PairQP:
    """One OSQP problem for a fixed active-pair structure (local pairs li, lj over k satellites).

    Variables x = [z (3k), s (P)]; rows: P CBF rows, 3k box rows, P slack rows. The triplets of
    A are produced in a fixed order and permuted once into CSC order, so every later sample is an
    ``update(Ax=...)`` of the same pattern."""

    def __init__(self, li: np.ndarray, lj: np.ndarray, k: int):
        import osqp
        self.li, self.lj, self.k, self.P = li, lj, k, len(li)
        self.rows, self.cols = self._pattern()
        self.order = np.lexsort((self.rows, self.cols))
        self.indices = self.rows[self.order]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(self.cols, minlength=self.nx))])
        self.solver, self._osqp = None, osqp

    @property
    def nx(self) -> int:
        return 3 * self.k + self.P

    def _pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of every triplet, in the order :meth:`values` produces them."""
        P, k, ax = self.P, self.k, np.arange(3)
        pr = np.repeat(np.arange(P), 7)
        pc = np.column_stack([3 * self.li[:, None] + ax, 3 * self.lj[:, None] + ax, 3 * k + np.arange(P)]).ravel()
        sat, a, b = np.meshgrid(np.arange(k), ax, ax, indexing="ij")  # entry M[a, b] of satellite sat
        br, bc = (P + 3 * sat + b).ravel(), (3 * sat + a).ravel()
        sr, sc = P + 3 * k + np.arange(P), 3 * k + np.arange(P)
        return np.concatenate([pr, br, sr]), np.concatenate([pc, bc, sc])

    def values(self, rows: PairRows, M: np.ndarray) -> np.ndarray:
        """Triplet values: CBF rows scaled by 1/(w_i + w_j), the rotations M (k, 3, 3), ones."""
        scale = (rows.w_i + rows.w_j)[:, None]
        cbf = np.column_stack([rows.n * (rows.w_i[:, None] / scale), -rows.n * (rows.w_j[:, None] / scale),
                               np.ones(self.P)])
        return np.concatenate([cbf.ravel(), M.ravel(), np.ones(self.P)])

    def solve(self, z_nom: np.ndarray, rows: PairRows, M: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Scaled forces z (k, 3), slacks s (P,), OSQP iterations."""
        q = np.concatenate([-z_nom.ravel(), np.full(self.P, SLACK_LINEAR)])
        lb = np.concatenate([rows.b / (rows.w_i + rows.w_j), -np.ones(3 * self.k), np.zeros(self.P)])
        ub = np.concatenate([np.full(self.P, _INFINITY), np.ones(3 * self.k), np.full(self.P, _INFINITY)])
        lb = np.maximum(lb, -_INFINITY)  # OSQP's infinity for the rows of separating pairs (T = 0)
        ax = self.values(rows, M)[self.order]
        if self.solver is None:
            self._setup(q, ax, lb, ub, z_nom)
        else:
            self.solver.update(q=q, l=lb, u=ub, Ax=ax)
        res = self.solver.solve(raise_error=False)
        x = res.x
        if x is None or not np.all(np.isfinite(x)):  # not solved: the nominal clipped, slack the shortfall
            x = np.concatenate([np.clip(z_nom.ravel(), -1, 1), np.full(self.P, np.inf)])
        return x[:3 * self.k].reshape(self.k, 3), x[3 * self.k:], int(res.info.iter)

    def _setup(self, q, ax, lb, ub, z_nom) -> None:
        diag = np.concatenate([np.ones(3 * self.k), np.full(self.P, SLACK_QUADRATIC)])
        A = sp.csc_matrix((ax, self.indices, self.indptr), shape=(2 * self.P + 3 * self.k, self.nx))
        self.solver = self._osqp.OSQP()
        self.solver.setup(sp.diags(diag, format="csc"), q, A, lb, ub, **_OSQP_SETTINGS)
        self.solver.warm_start(x=np.concatenate([np.clip(z_nom.ravel(), -1, 1), np.zeros(self.P)]))


# ======================================================================= memory
@dataclass
class SafetyFilterMemory:
    """Over every sample (summed over a batch): samples with a slack above tolerance, the largest
    slack, QP solve times (ms) and iterations, and the QP of each batch element."""

    infeasible_steps: int = 0
    max_slack: float = 0.0
    solve_ms: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    qps: dict = field(default_factory=dict)  # batch index → (structure key, _PairQP)


@dataclass
class _Sample:
    """What one sample computed, for the records: correction (..., N, 3) N, active pairs and
    infeasible pairs (...)."""

    correction: np.ndarray
    active: np.ndarray
    infeasible: np.ndarray


# ======================================================================= the shaper
@register
class SafetyFilter(Shaper):
    """The minimum change (least squares, scaled force) to the reference-frame force command
    that meets the braking CBF of every active pair and the body-axes box (module docstring)."""

    type_name: ClassVar[str] = "safety_filter"
    Spec: ClassVar[type] = SafetyFilterSpec
    continuous_ok: ClassVar[bool] = True
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity", "attitude")
    records: ClassVar[dict[str, Var]] = {
        "safety_filter_correction": Var(("sat", "axis"), "N", "safety-filter change to the force, reference frame"),
        "safety_filter_active_pairs": Var((), "1", "pairs inside the safety filter's activation distance"),
        "safety_filter_infeasible": Var((), "1", "pairs whose barrier condition needed a slack"),
    }

    def __init__(self, *, mass_kg: np.ndarray, capacity_N: float, diameters_m: np.ndarray, margin_m: float,
                 alpha: float, braking_fraction: float, activation_m: float | None, period_s: float, design=None,
                 quantum_m_s2: np.ndarray | None = None):
        self.w = capacity_N / np.asarray(mass_kg, dtype=float)  # (N,) m/s² per unit scaled force
        self.capacity_N, self.diameters, self.margin = capacity_N, np.asarray(diameters_m, dtype=float), margin_m
        self.alpha, self.braking, self.activation_m, self.period_s = alpha, braking_fraction, activation_m, period_s
        self.design, self.quantum = design, quantum_m_s2
        self._fallback = SafetyFilterMemory()  # continuous flight software has no memory

    @property
    def keep_out_max_m(self) -> float:
        return float(self.diameters.max() + self.margin)

    @classmethod
    def build(cls, spec: SafetyFilterSpec, context) -> "SafetyFilter":
        capacity = context.force_capacity_N()
        if capacity is None:
            raise ValueError(f"{context.key}: needs a per-axis force capacity for its braking authority and box "
                             "(actuators type 'thrusters', or a saturation shaper with force_N)")
        diameters = _diameters(spec, context)
        design = context.design
        mass = design.mass_kg if design is not None else context.masses
        period = context.period_s or 0.0
        keep_out = float(diameters.max() + spec.margin_m)
        a_brake = spec.braking_fraction * 2.0 * capacity / float(np.max(mass))
        hold = 2.0 * capacity / float(np.min(mass)) * period ** 2  # the largest (w_i + w_j)·T²
        activation = _activation(spec, context.key, keep_out, period, a_brake, hold)
        return cls(mass_kg=np.broadcast_to(mass, (context.n,)), capacity_N=float(capacity), diameters_m=diameters,
                   margin_m=spec.margin_m, alpha=spec.alpha, braking_fraction=spec.braking_fraction,
                   activation_m=activation, period_s=period,
                   design=design if design is not None and design.has_orbital_terms else None,
                   quantum_m_s2=_pulse_quantum(context.actuator, np.broadcast_to(mass, (context.n,))))

    def initial_memory(self) -> SafetyFilterMemory:
        return SafetyFilterMemory()

    def shape(self, t, nav, command, memory: SafetyFilterMemory | None, signals):
        store = self._fallback if memory is None else memory
        nominal = command.reference_force()
        f_nom = np.zeros(np.shape(nav.position)) if nominal is None else np.broadcast_to(nominal, np.shape(nav.position))
        a_nat = None if self.design is None else np.broadcast_to(self.design.natural_acceleration(t, nav), f_nom.shape)
        q = np.broadcast_to(command.attitude, f_nom.shape[:-1] + (4,))
        lead = f_nom.shape[:-2]
        out, active, infeasible = f_nom.copy(), np.zeros(lead), np.zeros(lead)
        for idx in np.ndindex(*lead):
            out[idx], active[idx], infeasible[idx] = self._one(
                idx, nav.position[idx], nav.velocity[idx], None if a_nat is None else a_nat[idx], q[idx],
                f_nom[idx], store)
        signals.values[self.key] = _Sample(out - f_nom, active, infeasible)
        if not np.any(active) or np.array_equal(out, f_nom):
            return command, memory  # nothing near, or nothing to change: the command as it came
        return command.with_reference_force(out), memory

    def _one(self, idx, p, v, a_nat, q, f_nom, store: SafetyFilterMemory) -> tuple[np.ndarray, int, int]:
        """One batch element: the filtered force (N, 3), active pairs, infeasible pairs."""
        i, j = close_pairs(p, self._activation_now(v))
        if not len(i):
            return f_nom, 0, 0
        keep_out = 0.5 * (self.diameters[i] + self.diameters[j]) + self.margin
        rows = cbf_rows(p, v, a_nat, i, j, self.w, keep_out, self.braking, self.alpha, self.period_s, self.quantum)
        sats, inverse = np.unique(np.concatenate([i, j]), return_inverse=True)
        li, lj = inverse[:len(i)], inverse[len(i):]
        z_nom = f_nom[sats] / self.capacity_N
        M = quat_to_matrix(q[sats])
        if _meets(z_nom, rows, li, lj, M):
            return f_nom, len(i), 0
        qp = self._qp(idx, li, lj, len(sats), store)
        start = time.perf_counter()
        z, s, iterations = qp.solve(z_nom, rows, M)
        store.solve_ms.append(1e3 * (time.perf_counter() - start))
        store.iterations.append(iterations)
        bad = int(np.sum(s > INFEASIBLE_TOL))
        store.infeasible_steps += int(bad > 0)
        store.max_slack = max(store.max_slack, float(np.max(s, initial=0.0)))
        out = f_nom.copy()
        out[sats] = z * self.capacity_N
        return out, len(i), bad

    def _activation_now(self, v: np.ndarray) -> float:
        """The activation distance (m): fixed, or the braking distance (plus keep-out and one
        period) at twice the largest speed of this sample (v (N, 3) m/s), a bound on every
        pair's closing speed, so that no pair left out has h_b < 0."""
        if self.activation_m is not None:
            return self.activation_m
        return activation_distance(self.keep_out_max_m, 2.0 * float(np.max(np.linalg.norm(v, axis=-1))),
                                   self.period_s, self.braking * 2.0 * float(np.min(self.w)),
                                   2.0 * float(np.max(self.w)) * self.period_s ** 2)

    @staticmethod
    def _qp(idx, li, lj, k, store: SafetyFilterMemory) -> _PairQP:
        """The QP of batch element ``idx`` for this structure: the last one if unchanged, else new."""
        key = (k, li.tobytes(), lj.tobytes())
        held = store.qps.get(idx)
        if held is None or held[0] != key:
            held = (key, _PairQP(li, lj, k))
            store.qps[idx] = held
        return held[1]

    # ------------------------------------------------------------------ telemetry
    def record(self, t, truth, signals, memory, held) -> dict:
        sample = signals.values.get(self.key)
        if sample is None:
            shape = np.shape(truth.position)
            return {"safety_filter_correction": np.zeros(shape), "safety_filter_active_pairs": np.zeros(shape[:-2]),
                    "safety_filter_infeasible": np.zeros(shape[:-2])}
        return {"safety_filter_correction": np.array(sample.correction, dtype=float),
                "safety_filter_active_pairs": np.array(sample.active, dtype=float),
                "safety_filter_infeasible": np.array(sample.infeasible, dtype=float)}

    def attrs(self) -> dict:
        out = {"safety_filter_margin_m": self.margin, "safety_filter_keep_out_m": self.keep_out_max_m}
        if self.activation_m is not None:
            out["safety_filter_activation_m"] = self.activation_m
        else:
            out["safety_filter_activation"] = "braking distance at twice the largest speed, each sample"
        return out

    def metrics(self, ds: xr.Dataset, memory: SafetyFilterMemory | None) -> dict:
        m: dict = {}
        if "safety_filter_infeasible" in ds:  # recorded samples (a run split from a batch has no memory)
            m["safety_filter_infeasible_records"] = int((ds.safety_filter_infeasible.values > 0).sum())
        if memory is None:
            return m
        times, iters = np.array(memory.solve_ms), np.array(memory.iterations)
        m.update(safety_filter_infeasible_steps=int(memory.infeasible_steps),
                 safety_filter_max_slack=float(memory.max_slack), safety_filter_qp_solves=len(times))
        if len(times):
            m.update(safety_filter_solve_ms_p50=float(np.percentile(times, 50)),
                     safety_filter_solve_ms_p99=float(np.percentile(times, 99)),
                     safety_filter_iterations_p50=float(np.percentile(iters, 50)),
                     safety_filter_iterations_max=int(iters.max()))
        return m


# ======================================================================= helpers
def _meets(z: np.ndarray, rows: PairRows, li: np.ndarray, lj: np.ndarray, M: np.ndarray) -> bool:
    """Whether the scaled command z (k, 3) already meets every CBF row and the body box."""
    lhs = rows.w_i * np.sum(rows.n * z[li], axis=-1) - rows.w_j * np.sum(rows.n * z[lj], axis=-1)
    body = np.einsum("kab,ka->kb", M, z)
    return bool(np.all(lhs >= rows.b) and np.all(np.abs(body) <= 1.0))


def _diameters(spec: SafetyFilterSpec, context) -> np.ndarray:
    """Each satellite's diameter (N,) m: its vehicle's, or ``contact_distance_m`` — required where
    a satellite has no vehicle, and refused below the vehicles' own (they would touch inside the
    keep-out radius)."""
    vehicles = _vehicle_diameters(context)
    if spec.contact_distance_m is None:
        if vehicles is None:
            raise ValueError(f"{context.key}.contact_distance_m: needed — a satellite has no vehicle, so no diameter "
                             "to take the contact distance from")
        return vehicles
    if vehicles is not None and spec.contact_distance_m < float(vehicles.max()):
        raise ValueError(f"{context.key}.contact_distance_m = {spec.contact_distance_m:g} m: below the vehicles' own "
                         f"diameter ({float(vehicles.max()):g} m), so they could touch outside the keep-out radius; "
                         "leave it out, or widen the radius with margin_m")
    return np.full(context.n, spec.contact_distance_m)


def _vehicle_diameters(context) -> np.ndarray | None:
    """The diameters (N,) m of the satellites' vehicle files; None if a satellite has no vehicle."""
    from ..actuators.thrusters import load_vehicle
    scenario = context.scenario
    if scenario.swarm is not None:
        if scenario.swarm.contact_distance_m is not None:
            return np.full(context.n, scenario.swarm.contact_distance_m)
        names = [scenario.satellite_defaults.get("vehicle")] * context.n
    else:
        names = [s.vehicle for s in scenario.satellites]
    if any(name is None for name in names):
        return None
    return np.array([load_vehicle(name).diameter_m for name in names], dtype=float)


def _pulse_quantum(actuator, mass_kg: np.ndarray) -> np.ndarray | None:
    """Per satellite (N,), the largest acceleration error (m/s²) of on/off thrusters' pulse
    rounding: each thruster's cycle-average force is off by at most ½ f_max τ_min / T_cycle, and
    of each opposing pair one fires, so body axis a is off by ½ Σ_k |D_ak| of that; the norm over
    the axes bounds the error along any line of sight. None for other actuators."""
    th = getattr(actuator, "thrusters", None)
    if th is None or not hasattr(th, "min_pulse_s"):
        return None
    per_thruster = 0.5 * th.min_pulse_s * np.broadcast_to(th.max_thrust_N, (th.n_thrusters,)) / th.cycle_s
    per_axis = 0.5 * np.abs(th.force_matrix) @ per_thruster
    return float(np.linalg.norm(per_axis)) / mass_kg


def activation_distance(keep_out_m: float, speed_m_s: float, period_s: float, a_brake_m_s2: float,
                        hold_m: float = 0.0) -> float:
    """keep-out + v T + ``hold_m`` + v²/(2 a_b) (m), ``hold_m`` the largest (w_i + w_j)·T² of the
    gap's tightening: beyond it a pair closing at v has h_b > 0 (at least ``ACTIVATION_RADII``
    keep-out radii)."""
    braking = keep_out_m + speed_m_s * period_s + hold_m + speed_m_s ** 2 / (2.0 * a_brake_m_s2)
    return float(max(ACTIVATION_RADII * keep_out_m, braking))


def _activation(spec: SafetyFilterSpec, key: str, keep_out_m: float, period_s: float,
                a_brake: float, hold_m: float) -> float | None:
    """The activation distance (m): given, or :func:`activation_distance` at
    ``max_relative_speed_m_s``; None (adaptive, each sample) when neither is given."""
    if spec.activation_distance_m is not None:
        if spec.max_relative_speed_m_s is not None:
            raise ValueError(f"{key}.max_relative_speed_m_s: sets the activation distance, which "
                             "activation_distance_m gives already; give one of them")
        if spec.activation_distance_m <= keep_out_m:
            raise ValueError(f"{key}.activation_distance_m = {spec.activation_distance_m}: must exceed the keep-out "
                             f"radius {keep_out_m:.3g} m (contact distance + margin_m)")
        return float(spec.activation_distance_m)
    if spec.max_relative_speed_m_s is None:
        return None
    return activation_distance(keep_out_m, spec.max_relative_speed_m_s, period_s, a_brake, hold_m)

