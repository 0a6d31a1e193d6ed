"""Impulsive formation keeping and reconfiguration in mean ROE (``type = "roe_impulsive"``).

Each deputy flies the formations of its satellite key ``target_formations``, in sequence: a list
of relative orbits (as ``relative_orbit``: ``roe`` or a ``geometry`` with its sizes, and
``j2_invariant``), each with the time it starts (``start_s``). The chief (``chief``, a satellite
number) is not commanded.

From ``navigation_settle_s`` on (the navigation filter's first estimates are not acted on), at
every flight-software sample the law takes the navigation states, turns them into mean ROE
relative to the chief (Brouwer–Lyddane with J2), and

* when a deputy's formation changes, plans the reconfiguration to it over
  ``reconfiguration_orbits``;
* with no plan under way, plans a correction over ``horizon_orbits`` once the weighted error
  ‖W a (δα − δα*)‖ exceeds ``deadband_m`` (W = (3π, 1, 2, 2, 1, 1): roughly the position error
  each ROE makes within an orbit — δa's through the along-track drift it causes);
* before each burn, re-plans over what is left of the plan when the plan's predicted final
  error exceeds ``replan_tolerance_m`` (navigation errors, thruster quantisation, drag).

A plan is :func:`satform.orbits.impulsive.plan_impulses` (minimum Σ‖Δv‖₁) with burns every
1/``burns_per_orbit`` of an orbit (on the sample grid), each RTN component within what the
actuators deliver in one period (their per-axis capacity × period / mass; ``max_dv_m_s`` caps
it further). A burn is commanded as the force m Δv / period for one period.

Recorded: ``relative_orbit_error`` — the true deputy position relative to the true chief minus the
target formation's (the chief's mean elements + δα*, mapped to osculating ones and to
Cartesian), in the chief's own LVLH axes (m); ``roe_error`` — a (δα − δα*) of the navigation
(m); ``commanded_delta_v`` — the Δv commanded so far (m/s). Metrics: per formation k (from 1),
``formationK_error_rms_m`` and ``formationK_error_p95_m`` of |relative_orbit_error| from the end of
its reconfiguration (start + ``reconfiguration_orbits``) to the next formation's start,
``formationK_delta_v_m_s`` commanded from its start to the next one's, ``manoeuvres`` (the
number of burns commanded; the thrusters drop one shorter than half their minimum pulse) and
``plans_unreached`` (plans whose target the burn bound put out of reach by their end: then the
best bounded plan is flown, and the bound or the horizon is too small).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field

from ...components.registry import FigureSpec, Var, register
from ...components.spec import Strict
from ...frames import J2_EARTH, R_EARTH
from ...orbits.analysis import frame_to_inertial
from ...orbits.design import relative_orbit_roe
from ...orbits.elements import Elements, cartesian_to_elements, elements_to_cartesian, mean_motion
from ...orbits.feedback import rtn_axes
from ...orbits.impulsive import ImpulsePlan, plan_impulses, predicted_roe
from ...orbits.mean_elements import osculating_from_mean, osculating_to_mean
from ...orbits.relative import ROE, elements_from_roe, lvlh_matrix, roe_from_elements
from ..signals import Command, attitude_quaternion
from .base import Controller

if TYPE_CHECKING:  # the schema imports the registry, which imports this module
    from ...scenario.schema import FormationTarget

__all__ = ["ROEImpulsiveSpec", "ROEImpulsive"]

#: weights of the ROE error (δa, δλ, δe_x, δe_y, δi_x, δi_y): the position error each makes
ERROR_WEIGHTS = np.array([3 * np.pi, 1.0, 2.0, 2.0, 1.0, 1.0])


class ROEImpulsiveSpec(Strict):
    """See the module docstring: ``chief`` (numbered from 1), ``burns_per_orbit``,
    ``horizon_orbits``, ``reconfiguration_orbits``, ``deadband_m``, ``replan_tolerance_m``, an
    optional per-burn ``max_dv_m_s``, and ``navigation_settle_s``: no plan before this time (s),
    while the navigation filter's first estimates settle."""

    type: Literal["roe_impulsive"]
    chief: int = Field(1, ge=1)
    burns_per_orbit: int = Field(8, ge=1, le=360)
    horizon_orbits: float = Field(1.0, gt=0)
    reconfiguration_orbits: float = Field(2.0, gt=0)
    deadband_m: float = Field(0.5, gt=0)
    replan_tolerance_m: float = Field(0.25, gt=0)
    max_dv_m_s: float | None = Field(None, gt=0)
    navigation_settle_s: float = Field(600.0, ge=0)


@dataclass
class Plan:
    """A plan under way: the burns (absolute times, s), Δv (K, 3) RTN, the next burn, t_f."""

    impulses: ImpulsePlan
    t0: float
    next: int = 0

    @property
    def times(self) -> np.ndarray:
        return self.t0 + self.impulses.times_s

    @property
    def t_final(self) -> float:
        return self.t0 + self.impulses.t_final_s

    def done(self, t: float, tol: float) -> bool:
        return self.next >= len(self.impulses.times_s) and t >= self.t_final - tol


@dataclass
class ROEMemory:
    formation: np.ndarray  # (N,) index of the formation in force (−1: none yet)
    plans: list
    delta_v_m_s: np.ndarray  # (N,) commanded so far
    burns: np.ndarray  # (N,) burns commanded
    formation_delta_v_m_s: np.ndarray  # (N, F) commanded in each formation
    unreached: np.ndarray  # (N,) plans whose target the burn bounds put out of reach
    roe_error: np.ndarray | None = field(default=None)


_FIGURES = "satform.plots.relative_orbits"


@register
class ROEImpulsive(Controller):
    """Impulsive ROE formation keeping and reconfiguration (see the module docstring)."""

    type_name: ClassVar[str] = "roe_impulsive"
    Spec: ClassVar[type] = ROEImpulsiveSpec
    commands: ClassVar[tuple[str, ...]] = ("force",)
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity")
    continuous_ok: ClassVar[bool] = False
    satellite_keys: ClassVar[tuple[str, ...]] = ("target_formations",)
    records: ClassVar[dict[str, Var]] = {
        "relative_orbit_error": Var(("sat", "axis"), "m",
                                    "true position minus the target formation's, chief's LVLH axes"),
        "roe_error": Var(("sat", "roe"), "m", "a × (navigated mean ROE − target ROE)"),
        "commanded_delta_v": Var(("sat",), "m/s", "Δv the burns commanded so far"),
    }
    figures: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("relative_orbit_error.png", (("relative_orbit_error", "commanded_delta_v"),),
                   f"{_FIGURES}:_fig_relative_orbit_error"),
        FigureSpec("delta_v_per_manoeuvre.png", (("commanded_delta_v",),), f"{_FIGURES}:_fig_delta_v_per_manoeuvre"),
    )
    panels: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("roe-control", (("relative_orbit_error", "commanded_delta_v"),),
                   "satform.report.orbits:panel_roe_control"),
    )

    def __init__(self, spec: ROEImpulsiveSpec, design, schedules, mu: float, period_s: float, orbit_s: float,
                 capacity, j2: float, truth_j2: float):
        self.spec, self.design, self.mu, self.period_s = spec, design, mu, period_s
        self.j2, self.truth_j2 = j2, truth_j2  # the flight software's J2 (its design model's), the world's
        self.chief = spec.chief - 1
        self.schedules = schedules  # per satellite: None or (starts (F,), targets (F, 6))
        self.orbit_s = orbit_s
        self.spacing_s = max(1, round(orbit_s / spec.burns_per_orbit / period_s)) * period_s
        self._capacity = capacity  # () -> per-axis force (N) or None, once the actuators are built

    @classmethod
    def build(cls, spec: ROEImpulsiveSpec, context) -> "ROEImpulsive":
        key = context.key
        if spec.chief > context.n:
            raise ValueError(f"{key}.chief: satellite {spec.chief} is not among the satellites 1..{context.n}")
        if not context.design.frame.has_earth or context.orbit is None:
            raise ValueError(f"{key}: mean ROE need the Earth's position: give an [orbit] with reference_frame = 'lvlh'")
        chief_satellite = context.scenario.orbit.chief_satellite
        if chief_satellite is not None and chief_satellite != spec.chief:
            raise ValueError(f"{key}.chief: satellite {spec.chief}, but the frame follows orbit.chief_satellite = "
                             f"{chief_satellite} unthrusted: the two must be the same satellite")
        j2 = J2_EARTH if "j2" in {type(f).type_name for f in context.design.model.forces} else 0.0
        truth_j2 = J2_EARTH if any(getattr(f, "type", None) == "j2" for f in context.scenario.environment.forces) \
            else 0.0
        r_c, v_c = context.orbit.inertial_state(0.0)
        chief = osculating_to_mean(cartesian_to_elements(r_c, v_c, context.mu), j2, R_EARTH)
        schedules = [cls._schedule(raw, i, chief, context, j2) for i, raw in
                     enumerate(context.per_satellite("target_formations"))]
        if schedules[spec.chief - 1] is not None:
            raise ValueError(f"satellites.{spec.chief}.target_formations: satellite {spec.chief} is the chief "
                             f"({key}.chief), which the law does not steer")
        if all(s is None for s in schedules):
            raise ValueError(f"{key}: no satellite gives target_formations (the formations to fly)")
        orbit_s = 2 * np.pi / float(mean_motion(chief.a_m, context.mu))
        return cls(spec, context.design, schedules, context.mu, context.period_s, orbit_s, context.force_capacity_N,
                   j2, truth_j2)

    @staticmethod
    def _schedule(formations: list[FormationTarget] | None, i: int, chief: Elements, context, j2: float):
        if formations is None:
            return None
        key = f"satellites.{i + 1}.target_formations"
        if not formations:
            raise ValueError(f"{key}: give at least one formation")
        starts = np.array([f.start_s for f in formations])
        if starts[0] != 0.0 or np.any(np.diff(starts) <= 0):
            raise ValueError(f"{key}: start_s must begin at 0 and increase (formations fly in sequence)")
        if starts[-1] >= context.duration_s:
            raise ValueError(f"{key}.{len(starts)}.start_s: {starts[-1]:g} s is not before the end of the run")
        for k, f in enumerate(formations):
            if f.j2_invariant and j2 == 0.0:
                raise ValueError(f"{key}.{k + 1}.j2_invariant: the flight software models no J2 to be invariant to "
                                 "([design_model] perturbations = [\"j2\"], with a j2 force)")
        try:
            targets = np.array([relative_orbit_roe(f, chief, mean=True, j2=j2, mu=context.mu) for f in formations])
        except ValueError as err:
            raise ValueError(f"{key}: {err}") from None
        on_chief = [k + 1 for k, roe in enumerate(targets) if np.all(np.abs(roe[1:]) * chief.a_m < 1e-3)]
        if on_chief:
            raise ValueError(f"{key}.{on_chief[0]}: this formation puts the deputy on the chief (every ROE but δa "
                             "is zero)")
        return starts, targets

    # ------------------------------------------------------------------ the law
    def initial_memory(self) -> ROEMemory:
        n = self.design.n_satellites
        n_formations = max(len(s[0]) for s in self.schedules if s is not None)
        return ROEMemory(np.full(n, -1), [None] * n, np.zeros(n), np.zeros(n, dtype=int), np.zeros((n, n_formations)),
                         np.zeros(n, dtype=int))

    def _max_dv(self, i: int) -> float:
        capacity = self._capacity()
        bound = np.inf if capacity is None else capacity * self.period_s / float(self.design.mass_kg[i])
        return min(bound, self.spec.max_dv_m_s or np.inf)

    def _plan(self, t: float, chief: Elements, roe: np.ndarray, target: np.ndarray, horizon_s: float, i: int) -> Plan:
        horizon_s = max(self.spacing_s, np.floor(horizon_s / self.period_s + 1e-9) * self.period_s)
        times = np.arange(0.0, horizon_s - 0.5 * self.period_s, self.spacing_s)
        plan = plan_impulses(chief, roe, target, times, horizon_s, max_dv_m_s=self._max_dv(i), j2=self.j2, mu=self.mu)
        return Plan(plan, t)

    def _formation_at(self, i: int, t: float) -> int:
        """The index of deputy i's formation in force at t."""
        return int(np.searchsorted(self.schedules[i][0], t + 1e-9, side="right") - 1)

    def _error_m(self, chief: Elements, d_roe: np.ndarray) -> float:
        return float(np.linalg.norm(ERROR_WEIGHTS * d_roe) * chief.a_m)

    def _steer(self, t: float, i: int, chief: Elements, roe: np.ndarray, memory: ROEMemory) -> np.ndarray | None:
        """The Δv (RTN, m/s) deputy i burns at t, planning or re-planning first where due."""
        if t < self.spec.navigation_settle_s - 1e-9:
            return None
        k = self._formation_at(i, t)
        target, plan, tol = self.schedules[i][1][k], memory.plans[i], 1e-6 * self.period_s
        if k != memory.formation[i]:
            memory.formation[i] = k
            plan = self._plan(t, chief, roe, target, self.spec.reconfiguration_orbits * self.orbit_s, i)
        elif plan is None or plan.done(t, tol):
            plan = None
            if self._error_m(chief, roe - target) > self.spec.deadband_m:
                plan = self._plan(t, chief, roe, target, self.spec.horizon_orbits * self.orbit_s, i)
        elif plan.next < len(plan.times) and plan.times[plan.next] <= t + tol:
            left = plan.times[plan.next:] - t
            final = predicted_roe(chief, roe, left, plan.impulses.dv_rtn_m_s[plan.next:], plan.t_final - t, j2=self.j2,
                                  mu=self.mu)
            if self._error_m(chief, final - target) > self.spec.replan_tolerance_m:
                plan = self._plan(t, chief, roe, target, max(plan.t_final - t, self.spacing_s), i)
        if plan is not None and plan is not memory.plans[i] and not plan.impulses.reached:
            memory.unreached[i] += 1
        memory.plans[i] = plan
        if plan is None or plan.next >= len(plan.times) or plan.times[plan.next] > t + tol:
            return None
        dv = plan.impulses.dv_rtn_m_s[plan.next]
        plan.next += 1
        return dv

    def command(self, t, nav, reference, memory: ROEMemory, link, signals):
        if nav.position.ndim != 2:
            raise ValueError("roe_impulsive runs one scenario at a time (no batch axis)")
        r, v = frame_to_inertial(self.design.frame, t, nav.position, nav.velocity)
        mean = osculating_to_mean(cartesian_to_elements(r, v, self.mu), self.j2, R_EARTH)
        c = self.chief
        chief = Elements(*(x[c] for x in mean))
        T = self.design.frame.to_inertial_matrix(t)
        force = np.zeros_like(nav.position)
        error = np.full((len(r), 6), np.nan)
        for i, schedule in enumerate(self.schedules):
            if schedule is None:
                continue
            roe = np.array(roe_from_elements(chief, Elements(*(x[i] for x in mean))))
            dv = self._steer(t, i, chief, roe, memory)
            error[i] = float(chief.a_m) * (roe - schedule[1][self._formation_at(i, t)])
            if dv is None or not np.any(dv):
                continue
            memory.delta_v_m_s[i] += float(np.linalg.norm(dv))
            memory.burns[i] += 1
            memory.formation_delta_v_m_s[i, memory.formation[i]] += float(np.linalg.norm(dv))
            dv_frame = (rtn_axes(r[i], v[i]).T @ dv) @ T  # RTN → inertial → frame axes
            force[i] = self.design.mass_kg[i] * dv_frame / self.period_s
        memory.roe_error = error
        q = attitude_quaternion(nav.attitude) if nav.attitude is not None else None
        return Command(force, None, q), memory

    # ------------------------------------------------------------------ records and metrics
    def target_position(self, t: float, truth, i: int, k: int) -> np.ndarray:
        """The true deputy i's position error from formation k (m), in the true chief's LVLH axes."""
        r, v = frame_to_inertial(self.design.frame, t, truth.position, truth.velocity)
        c = self.chief
        chief_mean = osculating_to_mean(cartesian_to_elements(r[c], v[c], self.mu), self.truth_j2, R_EARTH)
        target = osculating_from_mean(elements_from_roe(chief_mean, ROE(*self.schedules[i][1][k])), self.truth_j2,
                                      R_EARTH)
        r_t, _ = elements_to_cartesian(target, self.mu)
        return lvlh_matrix(r[c], v[c]).T @ (r[i] - r_t)

    def record(self, t, truth, signals, memory: ROEMemory, held) -> dict:
        n = truth.position.shape[-2]
        error = np.full((n, 3), np.nan)
        if memory is not None:
            for i, schedule in enumerate(self.schedules):
                if schedule is not None:
                    error[i] = self.target_position(t, truth, i, self._formation_at(i, t))
        roe_error = np.full((n, 6), np.nan) if memory is None or memory.roe_error is None else memory.roe_error
        dv = np.zeros(n) if memory is None else memory.delta_v_m_s
        return {"relative_orbit_error": error, "roe_error": np.array(roe_error, dtype=float),
                "commanded_delta_v": np.array(dv, dtype=float)}

    def metrics(self, ds, memory: ROEMemory | None) -> dict:
        if memory is None or "relative_orbit_error" not in ds:
            return {}
        t = ds.time.values
        err = np.linalg.norm(ds["relative_orbit_error"].values, axis=-1)  # (T, N)
        settle = self.spec.reconfiguration_orbits * self.orbit_s
        out: dict = {"manoeuvres": [int(b) for b in memory.burns],
                     "plans_unreached": [int(u) for u in memory.unreached]}
        for k in range(memory.formation_delta_v_m_s.shape[1]):
            rms, p95, spent = [], [], []
            for i, schedule in enumerate(self.schedules):
                if schedule is None or k >= len(schedule[0]):
                    rms.append(None), p95.append(None), spent.append(None)
                    continue
                start = schedule[0][k]
                end = schedule[0][k + 1] if k + 1 < len(schedule[0]) else np.inf
                hold = (t >= start + settle) & (t < end) & np.isfinite(err[:, i])
                e = err[hold, i]
                rms.append(float(np.sqrt(np.mean(e ** 2))) if e.size else None)
                p95.append(float(np.percentile(e, 95)) if e.size else None)
                spent.append(float(memory.formation_delta_v_m_s[i, k]))
            out[f"formation{k + 1}_error_rms_m"] = rms
            out[f"formation{k + 1}_error_p95_m"] = p95
            out[f"formation{k + 1}_delta_v_m_s"] = spent
        return out
