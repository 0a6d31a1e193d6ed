"""Model-predictive formation control on the Clohessy–Wiltshire model (``type = "mpc"``).

Prediction model
----------------
The CW (Hill) equations of :func:`satform.fsw.controllers.lqr.cw_matrices` in satform's LVLH axes
(x along track, y = −orbit normal, z nadir; DESIGN A.1), state ``x = [s, v]`` (m, m/s), input the
acceleration ``a`` (m/s², reference frame), discretised exactly with a zero-order hold at the
flight-software period Δt: ``[[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] Δt)`` (:func:`discrete_cw`).

Optimal control problem (one per flight-software sample, solved with OSQP)
-------------------------------------------------------------------------
Over the horizon k = 0 … H−1 (``horizon`` samples), with x_0 the navigation state::

    min  Σ_{k=1}^{H−1} (x_k − x_k^d)ᵀ Q (x_k − x_k^d) + (x_H − x_H^d)ᵀ P (x_H − x_H^d)
         + Σ_{k=0}^{H−1} (a_k − a_k^d)ᵀ R (a_k − a_k^d) + w Σ (σ + σ²)
    s.t. x_{k+1} = A_d x_k + B_d a_k,
         |(R_BOᵀ a_k)_j| ≤ a_max                         (per body axis j),
         n_ijᵀ (s_i,k − s_j,k) + σ_ij,k ≥ r_keep,  σ ≥ 0  (pairs within reach, k = 1 … H)

with ``Q = diag(q_position I, q_velocity I)``, ``R = r_acceleration I`` and P the discrete
Riccati solution (``scipy.linalg.solve_discrete_are``), so that with no constraint active the
first move is the discrete LQR's ``a_0 = a_0^d − K (x_0 − x_0^d)`` for any horizon.

* **Desired states** x_k^d from the guidance's reference at the sample: ``desired = "hold"``
  keeps the desired state of the sample over the horizon; ``"propagate"`` extrapolates it with
  the reference's acceleration (``s^d + v^d τ + ½ a^d τ²``, ``v^d + a^d τ``, τ = kΔt). The input
  reference ``a_k^d = a^d − (A x_k^d)_v`` is the acceleration that keeps the CW model on the
  desired states (``a^d`` the guidance's feed-forward; ``(A x)_v`` the natural CW acceleration),
  so an offset that is no natural relative orbit (a radial one) is held without bias.
* **Acceleration limits.** The actuators' per-axis capacity (``context.force_capacity_N()``,
  N) × ``capacity_fraction`` / design mass, or ``max_acceleration_m_s2`` (the smaller of the
  two when both exist). For SPHERES' on/off thrusters
  (:mod:`satform.actuators.thrusters`, ``impulse_mode = "cycle"``) a commanded body force F is a
  zero-order hold over the 1 s cycle: each thruster fires ``t_on = F·cycle_s / f_max`` in the
  0.2 s window at the cycle's start (10 ms quanta), so the impulse over a cycle is F·cycle_s
  up to the cycle average ``f_max·window_s/cycle_s`` per thruster = 0.02 N, 0.04 N per body axis
  and direction (two thrusters) — the capacity the actuators report. The momentum per cycle is
  then the ZOH model's; the impulse lands in the first 0.2 s rather than spread over the cycle
  (a position error of ≈ 0.4 s × Δv per cycle, left to the feedback). The thrusters also make
  the attitude torque out of the same capacity (|F| + |M|/d ≤ 0.04 N per group, scaled down
  uniformly beyond it): ``capacity_fraction`` (default 0.9) leaves room for it. The limit is
  on body axes: the rows are ``R_BOᵀ a_k`` with R_BO the navigation attitude of the sample
  (held over the horizon; the attitude loop keeps the body near its target).
* **Keep-out** (``keep_out``, default true): r_keep = the contact distance (the sum of the
  two vehicles' radii from their vehicle files, e.g. 0.22 m for two SPHERES; 0 without a
  vehicle) + the margin. The unit normal n_ij,k is the direction s_i − s_j of the previous
  sample's predicted plans at the same instant (at the first sample: the free-drift prediction
  from the navigation state), turned by ``keep_out_tilt_deg`` about the orbit normal
  (n ← cos β n + sin β (ŷ × n)/|ŷ × n|), which breaks the stall of a head-on swap and keeps the
  half-space inside |s_i − s_j| ≥ r_keep (any unit n). A pair is within reach when the previous
  plans come within ``activation_radius_m`` at some step (candidates from
  :func:`satform.control.close_pairs.close_pairs`, O(N)). Slack σ (m) with weight
  ``slack_weight`` keeps the QP feasible; a sample whose slack exceeds 1 mm counts in
  ``mpc_keep_out_violated_samples``.
* ``mode = "joint"``: one QP for all N satellites (a row for every pair and step, inactive rows
  unbounded: fixed sparsity; refused for N > 40). ``mode = "distributed"``: one QP per satellite,
  with ``max_neighbours`` keep-out slots. The plans of the previous sample (shifted one step)
  are held fixed: satellite i keeps ``n_ijᵀ (s_i,k − m_ij,k) ≥ r_keep/2`` with m_ij,k the midpoint
  of i's and j's previous plans; j keeps the mirror row (n_ji = −n_ij, the same m), so when both
  rows hold the pair is r_keep apart at every step (each satellite takes half). Any N.
* A sample's QPs are solved about the previous plans; when the new plans bring a pair within
  reach whose rows were not active, they are solved again about the new plans (at most three
  passes; in distributed mode a second exchange of plans within the sample).

Every QP is set up once (its sparsity fixed) and then updated (``q``, ``l``, ``u``, ``Ax``) and
warm-started from the previous solution shifted by one step. The decision variables are
[x_1 … x_H, ã_0 … ã_{H−1}] per satellite (ã = a / a_max, so the box is ±1) and the slacks. A
sample OSQP does not solve (status other than solved) counts as infeasible; its command is the
returned iterate where finite, else the previous plan's next move. Commands are clipped to the
box.

Attitude: a torque (body axes) on the error quaternion, seed A eq. 13's rotational part
(:func:`satform.control.tracking.tracking_torque`, gains ``k_q`` N·m and ``K_omega`` N·m·s),
when ``k_q`` or ``K_omega`` is non-zero (else no torque).

Recorded: ``mpc_solve_time_s`` (OSQP run time summed over the QPs of the sample), ``mpc_iterations``
(the largest), ``mpc_slack`` (largest slack, m), ``mpc_planned_acceleration`` (the first move,
m/s², reference frame). Metrics: ``mpc_solve_time_p50_ms`` / ``_p99_ms``, ``mpc_iterations_p50``
/ ``_max``, ``mpc_infeasible_samples``, ``mpc_keep_out_violated_samples``, ``mpc_samples``.
The sample's QP data stay in the memory (``last``) for inspection.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
import scipy.sparse as sp
from pydantic import Field, field_validator, model_validator

from ...components.registry import Var, register
from ...components.spec import Gain, Strict, as_matrix, check_gain
from ...control.close_pairs import close_pairs
from ...control.tracking import tracking_torque
from ..signals import Command, attitude_quaternion
from .base import Controller
from .lqr import cw_matrices, cw_mean_motion

__all__ = ["MPCSpec", "MPCFormation", "discrete_cw", "riccati_terminal", "discrete_lqr_gain"]

#: the largest N of a joint QP (a keep-out row per pair and step)
MAX_JOINT_N = 40
#: slack (m) above which a sample counts as a keep-out violation of its plan
SLACK_TOLERANCE_M = 1e-3
#: the most solves of a sample's QPs (re-linearised about the new plans on a new encounter)
MAX_PASSES = 3
_ORBIT_NORMAL = np.array([0.0, 1.0, 0.0])  # −ĥ in LVLH: the tilt axis of the keep-out normals


# ============================================================================ model and weights
def discrete_cw(mean_motion_rad_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d (6, 6), B_d (6, 3)) of the CW model with a zero-order-hold acceleration over dt_s."""
    from scipy.linalg import expm
    A, B = cw_matrices(mean_motion_rad_s)
    M = np.zeros((9, 9))
    M[:6, :6], M[:6, 6:] = A, B
    E = expm(M * float(dt_s))
    return E[:6, :6], E[:6, 6:]


def riccati_terminal(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P (6, 6) of the discrete algebraic Riccati equation (the infinite-horizon cost-to-go)."""
    from scipy.linalg import solve_discrete_are
    return solve_discrete_are(Ad, Bd, Q, R)


def discrete_lqr_gain(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K (3, 6) = (R + B_dᵀPB_d)⁻¹ B_dᵀ P A_d: the discrete LQR's a = −K x."""
    P = riccati_terminal(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


# ============================================================================ the scenario table
class MPCSpec(Strict):
    """See the module docstring. Weights: ``q_position`` (1/m²), ``q_velocity`` (s²/m²),
    ``r_acceleration`` (s⁴/m²); ``horizon`` (samples); limits ``capacity_fraction`` and
    ``max_acceleration_m_s2``; keep-out ``keep_out``, ``keep_out_margin_m`` (m),
    ``activation_radius_m``, ``keep_out_tilt_deg``, ``slack_weight`` (1/m); ``mode``,
    ``max_neighbours`` (distributed only); OSQP ``tolerance`` (absolute and relative, in the
    scaled variables) and ``max_iterations``; attitude ``k_q`` (N·m), ``K_omega`` (N·m·s)."""

    type: Literal["mpc"]
    mode: Literal["joint", "distributed"] = "joint"
    horizon: int = Field(20, ge=1, le=500)
    desired: Literal["hold", "propagate"] = "propagate"
    q_position: float = Field(1.0, gt=0)
    q_velocity: float = Field(10.0, ge=0)
    r_acceleration: float = Field(1e3, gt=0)
    capacity_fraction: float = Field(0.9, gt=0, le=1)
    max_acceleration_m_s2: float | None = Field(None, gt=0)
    keep_out: bool = True
    keep_out_margin_m: float = Field(0.08, ge=0)
    activation_radius_m: float = Field(1.0, gt=0)
    keep_out_tilt_deg: float = Field(10.0, ge=0, lt=90)
    slack_weight: float = Field(1e4, gt=0)
    max_neighbours: int = Field(6, ge=1)
    tolerance: float = Field(1e-4, gt=0, lt=1)
    max_iterations: int = Field(4000, ge=10)
    k_q: float = Field(0.0, ge=0)
    K_omega: Gain = 0.0

    _g = field_validator("K_omega")(check_gain)

    @model_validator(mode="after")
    def _read_keys(self):
        if "max_neighbours" in self.model_fields_set and self.mode != "distributed":
            raise ValueError("max_neighbours: read only with mode = 'distributed'")
        keys = {"keep_out_margin_m", "activation_radius_m", "keep_out_tilt_deg", "slack_weight"} & self.model_fields_set
        if keys and not self.keep_out:
            raise ValueError(f"{', '.join(sorted(keys))}: read only with keep_out = true")
        if "max_neighbours" in self.model_fields_set and not self.keep_out:
            raise ValueError("max_neighbours: read only with keep_out = true")
        return self


# ============================================================================ one QP's layout
@dataclass
class _QP:
    """One OSQP problem of ``blocks`` satellites (indices into N) and ``slots`` keep-out slots,
    with its fixed sparsity: ``A_data`` (nnz,) is the matrix's data in OSQP's (CSC) order and the
    ``*_pos`` arrays are where the changing entries sit in it."""

    blocks: np.ndarray  # (b,) satellites of this QP
    n_slots: int
    H: int
    solver: object = None
    A_data: np.ndarray = None
    rot_pos: np.ndarray = None  # (b, H, 3, 3) data positions of the box rows' R_BOᵀ
    ko_pos_i: np.ndarray = None  # (slots, H, 3) data positions of n in the keep-out rows (own s)
    ko_pos_j: np.ndarray = None  # (slots, H, 3) of −n (the other satellite's s; joint only)
    rows: dict = field(default_factory=dict)  # name → first row
    n_var: int = 0
    n_con: int = 0
    pairs: np.ndarray = None  # (slots, 2) the satellite pair (indices into N) of each slot; joint: fixed
    z: np.ndarray | None = None  # the last solution

    def x_index(self, b: int, k: int) -> int:
        """First variable of x_k (k = 1 … H) of block b."""
        return b * 9 * self.H + 6 * (k - 1)

    def u_index(self, b: int, k: int) -> int:
        """First variable of ã_k (k = 0 … H−1) of block b."""
        return b * 9 * self.H + 6 * self.H + 3 * k

    def s_index(self, slot: int, k: int) -> int:
        """The slack of slot ``slot`` at step k (1 … H)."""
        return len(self.blocks) * 9 * self.H + slot * self.H + (k - 1)


class _Entries:
    """Triplets (row, col, value) of a sparse matrix, kept in insertion order with their ids."""

    def __init__(self):
        self.r, self.c, self.v = [], [], []

    def add(self, rows, cols, values) -> np.ndarray:
        rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        values = np.broadcast_to(np.asarray(values, dtype=float), rows.shape)
        start = sum(len(a) for a in self.r)
        self.r.append(rows.ravel()), self.c.append(cols.ravel()), self.v.append(values.ravel())
        return start + np.arange(rows.size).reshape(rows.shape)

    def csc(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
        """The CSC matrix with every entry kept (zeros too: fixed sparsity) and where each
        inserted entry sits in its ``data``."""
        r, c, v = (np.concatenate(a) for a in (self.r, self.c, self.v))
        order = np.lexsort((r, c))
        where = np.empty_like(order)
        where[order] = np.arange(order.size)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=shape[1]))])
        return sp.csc_matrix((v[order], r[order], indptr), shape=shape), where


# ============================================================================ memory
@dataclass
class MPCMemory:
    """Per run (one per batch element): the QPs, the predicted plans (N, H+1, 6) of the last
    sample (None before the first), and the per-sample statistics."""

    qps: list
    plans: np.ndarray | None = None
    solve_time_s: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    slack_m: list = field(default_factory=list)
    known: np.ndarray | None = None  # (N, N) the pairs whose rows were held at the last sample
    infeasible: int = 0
    violated: int = 0
    last: dict = field(default_factory=dict)


# ============================================================================ the controller
@register
class MPCFormation(Controller):
    """CW model-predictive formation control with keep-out rows (see the module docstring)."""

    type_name: ClassVar[str] = "mpc"
    Spec: ClassVar[type] = MPCSpec
    commands: ClassVar[tuple[str, ...]] = ("force", "torque")
    needs_guidance: ClassVar[tuple[str, ...]] = ("virtual_structure", "stations")
    continuous_ok: ClassVar[bool] = False
    batchable: ClassVar[bool] = True
    records: ClassVar[dict[str, Var]] = {
        "mpc_solve_time_s": Var((), "s", "OSQP run time of the sample (all its QPs)"),
        "mpc_iterations": Var((), "1", "largest OSQP iteration count of the sample's QPs"),
        "mpc_slack": Var((), "m", "largest keep-out slack of the sample's plans"),
        "mpc_planned_acceleration": Var(("sat", "axis"), "m/s^2", "first planned move, reference frame"),
    }

    def __init__(self, spec: MPCSpec, design, mean_motion: float, period_s: float, capacity, contact_m: np.ndarray,
                 K_omega: np.ndarray, lead: tuple[int, ...]):
        self.spec, self.design, self.period_s, self.lead = spec, design, float(period_s), lead
        self.Ad, self.Bd = discrete_cw(mean_motion, period_s)
        self.A_cont = cw_matrices(mean_motion)[0]
        self.Q = np.diag([spec.q_position] * 3 + [spec.q_velocity] * 3)
        self.R = spec.r_acceleration * np.eye(3)
        self.P = riccati_terminal(self.Ad, self.Bd, self.Q, self.R)
        self._capacity = capacity  # () -> per-axis force (N) or None, once the actuators are built
        self.contact_m = contact_m  # (N, N) contact distance of each pair (m)
        self.K_omega = K_omega
        self.attitude_control = spec.k_q > 0 or bool(np.any(K_omega))
        self.needs = ("position", "velocity") + (("attitude", "angular_velocity") if self.attitude_control else ())
        self._a_max: np.ndarray | None = None

    @classmethod
    def build(cls, spec: MPCSpec, context) -> "MPCFormation":
        key = context.key
        mean_motion = cw_mean_motion(context, "the MPC's prediction")
        if context.period_s is None:
            raise ValueError(f"{key}: the MPC is a sampled controller; give flight_software.period_s")
        if spec.mode == "joint" and context.n > MAX_JOINT_N:
            raise ValueError(f"{key}.mode: a joint QP holds at most {MAX_JOINT_N} satellites ({context.n} given); "
                             "use mode = 'distributed'")
        lead = () if context.batch_seeds is None else (len(context.batch_seeds),)
        return cls(spec, context.design, mean_motion, context.period_s, context.force_capacity_N,
                   _contact_distances(context), as_matrix(spec.K_omega, f"{key}.K_omega"), lead)

    # ------------------------------------------------------------------ limits and layout
    def acceleration_limit(self) -> np.ndarray:
        """a_max (N,) per body axis (m/s²; inf: none): capacity × fraction / mass, or the key."""
        if self._a_max is None:
            capacity = self._capacity()
            mass = np.broadcast_to(np.asarray(self.design.mass_kg, dtype=float), (self.design.n_satellites,))
            a = np.full(mass.shape, np.inf) if capacity is None else self.spec.capacity_fraction * capacity / mass
            if self.spec.max_acceleration_m_s2 is not None:
                a = np.minimum(a, self.spec.max_acceleration_m_s2)
            self._a_max = a
        return self._a_max

    def _scale(self) -> np.ndarray:
        """The acceleration unit of each satellite's ã (m/s²): a_max, or 1e-3 without a limit."""
        a = self.acceleration_limit()
        return np.where(np.isfinite(a), a, 1e-3)

    def initial_memory(self) -> MPCMemory | list:
        n = self.design.n_satellites
        if self.lead:
            return [self._new_memory(n) for _ in range(self.lead[0])]
        return self._new_memory(n)

    def _new_memory(self, n: int) -> MPCMemory:
        keep_out = self.spec.keep_out and n > 1
        if self.spec.mode == "joint":
            pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n)], dtype=int).reshape(-1, 2)
            qps = [self._layout(np.arange(n), pairs if keep_out else pairs[:0])]
        else:
            slots = min(self.spec.max_neighbours, n - 1) if keep_out else 0
            qps = [self._layout(np.array([i]), np.zeros((slots, 2), dtype=int)) for i in range(n)]
        return MPCMemory(qps)

    def _layout(self, blocks: np.ndarray, pairs: np.ndarray) -> _QP:
        """The QP's fixed structure: cost P (upper triangle), constraint entries and bounds rows."""
        H, nb = self.spec.horizon, len(blocks)
        qp = _QP(blocks, len(pairs), H, pairs=pairs)
        qp.n_var = nb * 9 * H + qp.n_slots * H
        e = _Entries()
        row = 0
        qp.rows["dyn"] = row
        scale = self._scale()[blocks]
        for b in range(nb):
            for k in range(H):
                r = row + np.arange(6)
                e.add(r, qp.x_index(b, k + 1) + np.arange(6), 1.0)
                if k > 0:
                    e.add(r[:, None], qp.x_index(b, k) + np.arange(6)[None, :], -self.Ad)
                e.add(r[:, None], qp.u_index(b, k) + np.arange(3)[None, :], -self.Bd * scale[b])
                row += 6
        qp.rows["box"] = row
        qp.rot_pos = np.empty((nb, H, 3, 3), dtype=int)
        for b in range(nb):
            for k in range(H):
                qp.rot_pos[b, k] = e.add((row + np.arange(3))[:, None], qp.u_index(b, k) + np.arange(3)[None, :],
                                         np.eye(3))
                row += 3
        qp.rows["keep_out"] = row
        qp.ko_pos_i = np.empty((qp.n_slots, H, 3), dtype=int)
        qp.ko_pos_j = np.empty((qp.n_slots, H, 3), dtype=int) if nb > 1 else None
        for s, (i, j) in enumerate(pairs):
            for k in range(1, H + 1):
                bi = 0 if nb == 1 else i
                qp.ko_pos_i[s, k - 1] = e.add(row, qp.x_index(bi, k) + np.arange(3), 0.0)
                if nb > 1:
                    qp.ko_pos_j[s, k - 1] = e.add(row, qp.x_index(j, k) + np.arange(3), 0.0)
                e.add(row, qp.s_index(s, k), 1.0)
                row += 1
        qp.rows["slack"] = row
        n_slack = qp.n_slots * H
        e.add(row + np.arange(n_slack), nb * 9 * H + np.arange(n_slack), 1.0)
        row += n_slack
        qp.n_con = row
        A, where = e.csc((row, qp.n_var))
        qp.A_data = A.data.copy()
        qp.rot_pos, qp.ko_pos_i = where[qp.rot_pos], where[qp.ko_pos_i]
        if qp.ko_pos_j is not None:
            qp.ko_pos_j = where[qp.ko_pos_j]
        qp.solver = self._setup(qp, A, scale)
        return qp

    def _cost_matrix(self, qp: _QP, scale: np.ndarray) -> sp.csc_matrix:
        """OSQP's P (upper triangle) of ½ zᵀ P z: 2Q, 2P_H, 2 a_max² R and the slacks' 2w."""
        H = qp.H
        parts = []
        for b in range(len(qp.blocks)):
            parts += [2.0 * self.Q] * (H - 1) + [2.0 * self.P] + [2.0 * scale[b] ** 2 * self.R] * H
        parts.append(2.0 * self.spec.slack_weight * sp.eye(qp.n_slots * H))
        return sp.triu(sp.block_diag(parts, format="csc"), format="csc")

    def _setup(self, qp: _QP, A: sp.csc_matrix, scale: np.ndarray):
        import osqp
        solver = osqp.OSQP()
        inf = np.full(qp.n_con, np.inf)
        solver.setup(self._cost_matrix(qp, scale), np.zeros(qp.n_var), A, -inf, inf, verbose=False,
                     warm_starting=True, eps_abs=self.spec.tolerance, eps_rel=self.spec.tolerance,
                     max_iter=self.spec.max_iterations, polishing=True, check_termination=10)
        return solver

    # ------------------------------------------------------------------ the sample
    def command(self, t, nav, reference, memory, link, signals):
        q = attitude_quaternion(nav.attitude) if nav.attitude is not None else None
        if self.lead:
            accel = np.stack([self._plan(t, _take(nav, b), _take_reference(reference, b), q[b] if q is not None
                                         else None, memory[b]) for b in range(self.lead[0])])
        else:
            accel = self._plan(t, nav, reference, q, memory)
        force = np.asarray(self.design.mass_kg, dtype=float)[..., None] * accel
        torque = self._torque(t, nav, q, reference) if self.attitude_control else None
        return Command(force, torque, q if q is not None else _identity(nav.position)), memory

    def _plan(self, t: float, nav, reference, q: np.ndarray | None, memory: MPCMemory) -> np.ndarray:
        """The first move a_0 (N, 3), m/s², reference frame, of one run; updates its memory.

        The QPs are solved once about the previous plans; where the new plans bring a pair
        within reach that the rows did not hold, they are solved again about the new plans (at
        most ``MAX_PASSES`` passes: a sequential convexification that sees a new encounter at once)."""
        x0 = np.concatenate([nav.position, nav.velocity], axis=-1)  # (N, 6)
        xd, ud = self._desired(reference, x0.shape[0])
        guess = self._guess(x0, memory.plans)  # (N, H+1, 6) the previous plans shifted, or free drift
        to_body = np.broadcast_to(np.eye(3), (x0.shape[0], 3, 3)) if q is None else _body_from_reference(q)
        stats = np.zeros(4)  # time, largest iterations, largest slack, unsolved QPs
        for _ in range(MAX_PASSES):
            plans, accel_plan, held, pass_stats = self._pass(memory, x0, xd, ud, guess, to_body)
            stats[0] += pass_stats[0]
            stats[1:] = np.maximum(stats[1:], pass_stats[1:])
            if not self._new_encounters(plans, held):
                break
            guess = plans
        accel = np.empty((x0.shape[0], 3))
        for qp in memory.qps:
            accel[qp.blocks] = self._first_move(accel_plan[qp.blocks, 0], to_body[qp.blocks], qp.blocks)
        memory.plans, memory.known = plans, held
        memory.solve_time_s.append(stats[0]), memory.iterations.append(int(stats[1])), memory.slack_m.append(stats[2])
        memory.infeasible += int(stats[3] > 0)
        memory.violated += int(stats[2] > SLACK_TOLERANCE_M)
        memory.last = {"t": t, "accel": accel, "accel_plan": accel_plan, "plans": plans, "desired": xd,
                       "r_keep": self._r_keep(), "slack_m": stats[2]}
        return accel

    def _pass(self, memory: MPCMemory, x0, xd, ud, guess, to_body):
        """Update and solve every QP about ``guess``: plans (N, H+1, 6), planned accelerations
        (N, H, 3), the pairs the rows held (N, N) bool, and (time s, iterations, slack m, unsolved)."""
        n, H = x0.shape[0], self.spec.horizon
        plans, accel_plan = np.empty((n, H + 1, 6)), np.empty((n, H, 3))
        held = np.zeros((n, n), dtype=bool)
        stats = np.zeros(4)
        known = memory.known if memory.known is not None else held
        for qp in memory.qps:
            pairs = self._update(qp, x0, xd, ud, guess, to_body, known)
            held[pairs[:, 0], pairs[:, 1]] = held[pairs[:, 1], pairs[:, 0]] = True
            x_plan, a_plan, info = self._solve(qp, guess)
            plans[qp.blocks], accel_plan[qp.blocks] = x_plan, a_plan
            stats[0] += info[0]
            stats[1:] = np.maximum(stats[1:], info[1:])
        return plans, accel_plan, held, stats

    def _new_encounters(self, plans: np.ndarray, held: np.ndarray) -> bool:
        """Whether the plans bring within reach a pair whose keep-out rows were not held."""
        if not self.spec.keep_out or plans.shape[0] < 2:
            return False
        first, second = self._candidates(plans)
        if first.size == 0:
            return False
        near = self._active(np.stack([first, second], axis=1), plans)
        return bool(np.any(near & ~held[first, second]))

    def _candidates(self, plans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (i < j) that may come within reach over the horizon: close now by the activation
        radius plus twice the farthest any plan travels (cell lists, O(N))."""
        pos = plans[:, 0, :3]
        travel = np.linalg.norm(plans[:, :, :3] - pos[:, None], axis=-1).max()
        return close_pairs(np.ascontiguousarray(pos), self.spec.activation_radius_m + 2.0 * travel)

    def _r_keep(self) -> np.ndarray:
        """r_keep (N, N) per pair (m)."""
        return self.contact_m + self.spec.keep_out_margin_m

    def _desired(self, reference, n: int) -> tuple[np.ndarray, np.ndarray]:
        """x^d (N, H+1, 6) over the horizon and the input reference a^d_k (N, H, 3), m/s²."""
        d, acc = reference.desired, reference.accelerations
        H, dt = self.spec.horizon, self.period_s
        a = np.zeros((n, 3)) if acc is None else np.broadcast_to(acc.acceleration, (n, 3))
        tau = np.arange(H + 1)[None, :, None] * dt
        p = np.broadcast_to(d.position, (n, 3))[:, None, :]
        v = np.broadcast_to(d.velocity, (n, 3))[:, None, :]
        if self.spec.desired == "propagate":
            xd = np.concatenate([p + v * tau + 0.5 * a[:, None, :] * tau ** 2, v + a[:, None, :] * tau], axis=-1)
            ff = a[:, None, :]
        else:
            xd = np.broadcast_to(np.concatenate([p, v], axis=-1), (n, H + 1, 6))
            ff = np.zeros((n, 1, 3))
        ud = ff - (xd[:, :H] @ self.A_cont.T)[..., 3:]
        return xd, ud

    def _guess(self, x0: np.ndarray, plans: np.ndarray | None) -> np.ndarray:
        """The predicted states (N, H+1, 6) the keep-out rows linearise about: the last plans
        shifted one step (the last state propagated freely), or the free drift from x0."""
        H = self.spec.horizon
        if plans is None:
            out = np.empty((x0.shape[0], H + 1, 6))
            out[:, 0] = x0
            for k in range(H):
                out[:, k + 1] = out[:, k] @ self.Ad.T
            return out
        out = np.concatenate([plans[:, 1:], (plans[:, -1] @ self.Ad.T)[:, None]], axis=1)
        out[:, 0] = x0
        return out

    # ------------------------------------------------------------------ the QP's data
    def _update(self, qp: _QP, x0, xd, ud, guess, to_body, known) -> np.ndarray:
        """Set q, l, u and A's changing entries for this sample; returns the pairs (p, 2) whose
        keep-out rows are active."""
        H, blocks = qp.H, qp.blocks
        scale = self._scale()[blocks]
        q = np.zeros(qp.n_var)
        l, u = np.full(qp.n_con, -np.inf), np.full(qp.n_con, np.inf)
        for b, i in enumerate(blocks):
            W = [self.Q] * (H - 1) + [self.P]
            for k in range(1, H + 1):
                q[qp.x_index(b, k) + np.arange(6)] = -2.0 * W[k - 1] @ xd[i, k]
                q[qp.u_index(b, k - 1) + np.arange(3)] = -2.0 * scale[b] * self.R @ ud[i, k - 1]
            r = qp.rows["dyn"] + 6 * H * b
            l[r:r + 6 * H] = 0.0
            l[r:r + 6] = self.Ad @ x0[i]
            u[r:r + 6 * H] = l[r:r + 6 * H]
            a_max = self.acceleration_limit()[i]
            rb = qp.rows["box"] + 3 * H * b
            l[rb:rb + 3 * H], u[rb:rb + 3 * H] = (-1.0, 1.0) if np.isfinite(a_max) else (-np.inf, np.inf)
            qp.A_data[qp.rot_pos[b]] = to_body[i][None]  # R_BOᵀ ã_k per step
        q[len(blocks) * 9 * H:] = self.spec.slack_weight
        rs = qp.rows["slack"]
        l[rs:] = 0.0
        pairs = self._keep_out_rows(qp, guess, l, known)
        qp.solver.update(q=q, l=l, u=u, Ax=qp.A_data)
        return pairs

    def _keep_out_rows(self, qp: _QP, guess: np.ndarray, l: np.ndarray, known: np.ndarray) -> np.ndarray:
        """The keep-out rows' normals (in ``qp.A_data``) and lower bounds (in ``l``); a slot whose
        pair is out of reach keeps l = −inf (inactive). A pair whose rows were held at the last
        sample (``known`` (N, N)) takes its normals from the plans at each step; a new one from its
        current separation at every step. Returns the active pairs (p, 2)."""
        if qp.n_slots == 0:
            return np.zeros((0, 2), dtype=int)
        H, r0 = qp.H, qp.rows["keep_out"]
        if len(qp.blocks) == 1:
            qp.pairs = self._neighbours(int(qp.blocks[0]), guess, qp.n_slots)
        active = self._active(qp.pairs, guess)
        i, j = qp.pairs[:, 0], qp.pairs[:, 1]
        d = guess[i, 1:, :3] - guess[j, 1:, :3]  # (slots, H, 3)
        d = np.where(known[i, j][:, None, None], d, (guess[i, :1, :3] - guess[j, :1, :3]))
        n = np.where(active[:, None, None], self._normals(d), 0.0)
        qp.A_data[qp.ko_pos_i] = n
        rhs = self._r_keep()[i, j][:, None] * np.ones((1, H))
        if qp.ko_pos_j is not None:
            qp.A_data[qp.ko_pos_j] = -n
        else:  # the plans are held fixed: nᵀ (s_i − m) ≥ r_keep/2, m the midpoint of the two
            rhs = 0.5 * rhs + np.einsum("skc,skc->sk", n, 0.5 * (guess[i, 1:, :3] + guess[j, 1:, :3]))
        l[r0:r0 + qp.n_slots * H] = np.where(active[:, None], rhs, -np.inf).ravel()
        return qp.pairs[active]

    def _normals(self, d: np.ndarray) -> np.ndarray:
        """Unit normals (..., 3) from the separations d (..., 3), tilted about the orbit normal."""
        norm = np.linalg.norm(d, axis=-1, keepdims=True)
        n = np.where(norm > 1e-9, d / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
        beta = np.radians(self.spec.keep_out_tilt_deg)
        if beta == 0.0:
            return n
        side = np.cross(_ORBIT_NORMAL, n)
        s = np.linalg.norm(side, axis=-1, keepdims=True)
        side = np.where(s > 1e-9, side / np.maximum(s, 1e-300), np.cross(np.array([0.0, 0.0, 1.0]), n))
        return np.cos(beta) * n + np.sin(beta) * side

    def _active(self, pairs: np.ndarray, guess: np.ndarray) -> np.ndarray:
        """(slots,) whether each pair's predicted plans come within the activation radius."""
        if len(pairs) == 0:
            return np.zeros(0, dtype=bool)
        sep = np.linalg.norm(guess[pairs[:, 0], :, :3] - guess[pairs[:, 1], :, :3], axis=-1).min(axis=-1)
        return (sep <= self.spec.activation_radius_m) & (pairs[:, 0] != pairs[:, 1])

    def _neighbours(self, i: int, guess: np.ndarray, slots: int) -> np.ndarray:
        """(slots, 2) pairs (i, j) with the nearest neighbours j over the horizon (j = i: empty slot)."""
        first, second = self._candidates(guess)
        others = np.concatenate([second[first == i], first[second == i]])
        if others.size:
            sep = np.linalg.norm(guess[others, :, :3] - guess[i, None, :, :3], axis=-1).min(axis=-1)
            others = others[np.argsort(sep, kind="stable")[:slots]]
        out = np.full((slots, 2), i, dtype=int)
        out[:others.size, 1] = others
        return out

    def _solve(self, qp: _QP, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple]:
        """Warm-start, solve; the plans (b, H+1, 6), planned accelerations (b, H, 3) m/s²
        (reference frame) and (run time s, iterations, largest slack m, unsolved 0/1)."""
        import osqp
        H, nb = qp.H, len(qp.blocks)
        if qp.z is not None:
            qp.solver.warm_start(x=self._shifted(qp))
        res = qp.solver.solve(raise_error=False)
        solved = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        z = res.x if res.x is not None and np.all(np.isfinite(res.x)) else None
        if z is None:
            z = self._shifted(qp) if qp.z is not None else np.zeros(qp.n_var)
        qp.z = z
        scale = self._scale()[qp.blocks]
        states = z[:nb * 9 * H].reshape(nb, 9 * H)
        x = np.concatenate([guess[qp.blocks, :1], states[:, :6 * H].reshape(nb, H, 6)], axis=1)
        a = states[:, 6 * H:].reshape(nb, H, 3) * scale[:, None, None]
        slack = float(z[nb * 9 * H:].max(initial=0.0))
        return x, a, (float(res.info.run_time), int(res.info.iter), slack, int(not solved))

    def _first_move(self, a: np.ndarray, to_body: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        """The planned first moves (b, 3) m/s², reference frame, clipped to the box in body axes."""
        a_max = self.acceleration_limit()[blocks][:, None]
        body = np.clip(np.einsum("bij,bj->bi", to_body, a), -a_max, a_max)
        return np.einsum("bji,bj->bi", to_body, body)

    def _shifted(self, qp: _QP) -> np.ndarray:
        """The last solution one step on (the warm start)."""
        H, nb, z = qp.H, len(qp.blocks), qp.z.copy()
        for b in range(nb):
            xs = slice(qp.x_index(b, 1), qp.x_index(b, 1) + 6 * H)
            us = slice(qp.u_index(b, 0), qp.u_index(b, 0) + 3 * H)
            x, u = z[xs].reshape(H, 6), z[us].reshape(H, 3)
            z[xs] = np.concatenate([x[1:], x[-1:] @ self.Ad.T]).ravel()
            z[us] = np.concatenate([u[1:], u[-1:]]).ravel()
        s = z[nb * 9 * H:].reshape(qp.n_slots, H)
        z[nb * 9 * H:] = np.concatenate([s[:, 1:], s[:, -1:]], axis=1).ravel() if qp.n_slots else s.ravel()
        return z

    # ------------------------------------------------------------------ attitude
    def _torque(self, t: float, nav, q: np.ndarray, reference) -> np.ndarray:
        """Seed A eq. 13's rotational part on the error quaternion (body axes, N·m)."""
        d, acc = reference.desired, reference.accelerations
        w = self.design.relative_rate(nav, q, t)
        w_dot_d = np.zeros_like(w) if acc is None else acc.angular_acceleration
        return tracking_torque(self.design.inertia, w_dot_d, w, d.angular_velocity, q, d.attitude, self.spec.k_q,
                               self.K_omega)

    # ------------------------------------------------------------------ telemetry
    def record(self, t, truth, signals, memory, held) -> dict:
        runs = memory if isinstance(memory, list) else [memory]
        if memory is None or not runs[0].solve_time_s:
            n = truth.position.shape[-2]
            zeros = np.zeros(self.lead)
            return {"mpc_solve_time_s": zeros, "mpc_iterations": zeros, "mpc_slack": zeros,
                    "mpc_planned_acceleration": np.zeros(self.lead + (n, 3))}
        pick = lambda f: np.array([f(m) for m in runs]).reshape(self.lead + np.shape(f(runs[0])))  # noqa: E731
        return {"mpc_solve_time_s": pick(lambda m: float(m.solve_time_s[-1])),
                "mpc_iterations": pick(lambda m: float(m.iterations[-1])),
                "mpc_slack": pick(lambda m: float(m.slack_m[-1])),
                "mpc_planned_acceleration": pick(lambda m: m.last["accel"])}

    def metrics(self, ds, memory) -> dict:
        if memory is None:
            return {}
        runs = memory if isinstance(memory, list) else [memory]
        times = np.concatenate([m.solve_time_s for m in runs]) * 1e3
        iters = np.concatenate([m.iterations for m in runs])
        if times.size == 0:
            return {}
        return {"mpc_solve_time_p50_ms": float(np.percentile(times, 50)),
                "mpc_solve_time_p99_ms": float(np.percentile(times, 99)),
                "mpc_iterations_p50": float(np.percentile(iters, 50)), "mpc_iterations_max": int(iters.max()),
                "mpc_infeasible_samples": int(sum(m.infeasible for m in runs)),
                "mpc_keep_out_violated_samples": int(sum(m.violated for m in runs)),
                "mpc_samples": int(sum(len(m.solve_time_s) for m in runs))}

    def attrs(self) -> dict:
        return {"mpc_horizon": self.spec.horizon, "mpc_mode": self.spec.mode,
                "mpc_lqr_gain": discrete_lqr_gain(self.Ad, self.Bd, self.Q, self.R).tolist()}


# ============================================================================ helpers
def _contact_distances(context) -> np.ndarray:
    """(N, N) contact distance of each pair (m): the sum of the radii from the vehicle files (0
    where a satellite names no vehicle)."""
    from ...actuators.thrusters import load_vehicle
    sc = context.scenario
    if sc.satellites:
        names = [s.vehicle for s in sc.satellites]
    else:
        names = [sc.satellite_defaults.get("vehicle")] * context.n
    radius = np.array([0.0 if v is None else 0.5 * load_vehicle(v).diameter_m for v in names])
    contact = radius[:, None] + radius[None, :]
    np.fill_diagonal(contact, 0.0)
    return contact


def _body_from_reference(q: np.ndarray) -> np.ndarray:
    """R_BOᵀ (N, 3, 3): reference-frame vectors → body axes, from the attitudes q (N, 4)."""
    from scipy.spatial.transform import Rotation
    return np.transpose(Rotation.from_quat(q).as_matrix(), (0, 2, 1))


def _identity(position: np.ndarray) -> np.ndarray:
    q = np.zeros(position.shape[:-1] + (4,))
    q[..., 3] = 1.0
    return q


def _take(nav, b: int):
    """The navigation state (a PlantState) of run b of a batch."""
    return nav._replace(**{k: getattr(nav, k)[b] for k in ("position", "velocity", "attitude", "angular_velocity")
                           if getattr(nav, k) is not None})


def _take_reference(reference, b: int):
    """The guidance's reference of run b of a batch (desired states and accelerations)."""
    from copy import copy

    def cut(obj):
        if obj is None:
            return None
        return obj._replace(**{k: (v[b] if isinstance(v, np.ndarray) and v.ndim >= 3 else v)
                               for k, v in obj._asdict().items()})

    out = copy(reference)
    out.desired, out.accelerations = cut(reference.desired), cut(reference.accelerations)
    return out
