"""Phasing a flock along its orbit by differential drag alone (``type = "drag_phasing"``).

Satellites released together drift apart only through their drag: one flying its high-drag
attitude loses semi-major axis faster and so gains mean motion, ṅ = −3 a_T / a for a
tangential acceleration a_T. The law spreads N satellites to equal spacing 360°/N in argument
of latitude, keeping their order at the first sample (slot k for the k-th from the back).

At each sample, for satellite i: its phase φ_i (argument of latitude, unwrapped relative to
the flock's mean), the phase error e_i = φ_i − φ_i* to its slot φ_i* (the flock's mean phase +
(k − (N − 1)/2) 360°/N) and its rate ė_i = n_i − n̄ (mean motions from the osculating a). With
α the phase acceleration one satellite's switch gives relative to the rest (half the difference
3 |a_high − a_low| / a the design model's drag gives between the two attitudes), the
time-optimal switching curve of the double integrator ë = ±α,

    s_i = e_i + ė_i |ė_i| / (2α),

selects the **high-drag** attitude where s_i < 0 (behind, or not closing fast enough) and the
**low-drag** one where s_i > 0. Sliding along s = 0 the flock converges (the law acts on errors
relative to the flock's mean, so a satellite that cannot brake by itself is caught by the others);
a satellite within a twentieth of ``tolerance_deg`` of its slot that drifts less than that in 100
days is *held*: it flies low drag and no longer switches. (Holding already within the whole
tolerance, with a rate it could stop within it, left a ±2° limit cycle: 5.4 % gap error.) The attitudes (``low_drag_attitude_quat``,
``high_drag_attitude_quat``) are relative to each satellite's own LVLH frame — a flock spread
around its orbit is not aligned with the reference's — and are held kinematically by the
``attitude_hold`` actuator; the drag of ``[[environment.forces]] type = "drag"`` with ``faces`` turns them into
areas. The design model must include the drag (``[design_model] perturbations = ["drag"]``).

Recorded: ``phase_error_deg`` and ``high_drag`` (1 where the high-drag attitude is flown).
Metrics: ``phasing_time_days`` (from when every |e_i| stays within the tolerance to the end;
None if never), ``spacing_error_max_pct`` (the largest deviation of a gap between neighbours
from 360°/N at the end, % of it), ``final_gaps_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from ...attitude import quat_conjugate, quat_from_matrix, quat_multiply, quat_rotate
from ...components.registry import FigureSpec, Var, register
from ...components.spec import Quat, Strict, unit_quaternion
from ...dynamics.plant import PlantState
from ...orbits.analysis import frame_to_inertial
from ...orbits.relative import _wrap, lvlh_matrix
from ..signals import Command, attitude_quaternion
from .base import Controller

__all__ = ["DragPhasingSpec", "DragPhasing"]

HOLD_S = 100 * 86400.0  # a held satellite drifts less than a twentieth of the tolerance in this time


class DragPhasingSpec(Strict):
    """See the module docstring."""

    type: Literal["drag_phasing"]
    low_drag_attitude_quat: Quat = [0.0, 0.0, 0.0, 1.0]
    high_drag_attitude_quat: Quat
    tolerance_deg: float = Field(1.0, gt=0, lt=90)

    @field_validator("low_drag_attitude_quat", "high_drag_attitude_quat")
    @classmethod
    def _unit(cls, q, info: ValidationInfo):
        return unit_quaternion(q, info.field_name)


@dataclass
class PhasingMemory:
    phase: np.ndarray | None = None  # (N,) unwrapped phases (rad), relative to satellite 1 at the start
    slot: np.ndarray | None = None  # (N,) each satellite's slot offset (rad)
    error: np.ndarray | None = None  # (N,) e_i (rad)
    high: np.ndarray | None = None  # (N,) bool


def orbit_phase(r: np.ndarray, v: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Argument of latitude (rad) and mean motion (rad/s) of inertial states (N, 3)."""
    h = np.cross(r, v)
    node = np.cross([0.0, 0.0, 1.0], h)
    node = node / np.linalg.norm(node, axis=-1, keepdims=True)
    h_hat = h / np.linalg.norm(h, axis=-1, keepdims=True)
    u = np.arctan2(np.einsum("ij,ij->i", h_hat, np.cross(node, r)), np.einsum("ij,ij->i", node, r))
    a = 1.0 / (2.0 / np.linalg.norm(r, axis=-1) - np.einsum("ij,ij->i", v, v) / mu)
    return u, np.sqrt(mu / a ** 3)


@register
class DragPhasing(Controller):
    """Differential-drag phasing of a flock (see the module docstring)."""

    type_name: ClassVar[str] = "drag_phasing"
    Spec: ClassVar[type] = DragPhasingSpec
    commands: ClassVar[tuple[str, ...]] = ("attitude",)
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity")
    continuous_ok: ClassVar[bool] = False
    records: ClassVar[dict[str, Var]] = {
        "phase_error_deg": Var(("sat",), "deg", "phase error to the satellite's slot in the flock"),
        "high_drag": Var(("sat",), "1", "1 where the high-drag attitude is flown"),
    }
    figures: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("drag_phasing.png", (("phase_error_deg", "high_drag"),),
                   "satform.plots.relative_orbits:_fig_drag_phasing"),
    )
    panels: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("drag-phasing", (("phase_error_deg", "high_drag"),), "satform.report.orbits:panel_drag_phasing"),
    )

    def __init__(self, spec: DragPhasingSpec, design, drag, mu: float):
        self.spec, self.design, self.drag, self.mu = spec, design, drag, mu
        self.low = np.array(spec.low_drag_attitude_quat, dtype=float)
        self.high = np.array(spec.high_drag_attitude_quat, dtype=float)
        self.low, self.high = self.low / np.linalg.norm(self.low), self.high / np.linalg.norm(self.high)
        self.tolerance = np.radians(spec.tolerance_deg)

    @classmethod
    def build(cls, spec: DragPhasingSpec, context) -> "DragPhasing":
        key = context.key
        if context.n < 2:
            raise ValueError(f"{key}: phasing needs at least two satellites")
        if not context.design.frame.has_earth:
            raise ValueError(f"{key}: the phases need the Earth's position: give an [orbit]")
        drag = [f for f in context.design.model.forces if type(f).type_name == "drag"]
        if not drag:
            raise ValueError(f"{key}: the law sizes its switching curve with the drag it models: give "
                             "[design_model] perturbations = [\"drag\"] (and a drag force)")
        if drag[0].face_normals is None:
            raise ValueError(f"{key}: the drag force has a fixed area_m2, which no attitude changes: give its faces")
        law = cls(spec, context.design, drag[0], context.mu)
        low, high = (law.ram_area_m2(q) for q in (law.low, law.high))
        if high <= low * (1 + 1e-9):
            raise ValueError(f"{key}.high_drag_attitude_quat: it presents {high:.4g} m² to the flow, the low-drag "
                             f"attitude {low:.4g} m²: the high-drag one must present more")
        return law

    def ram_area_m2(self, q: np.ndarray) -> float:
        """The area an attitude (relative to the satellite's LVLH frame) presents to a flow along
        its velocity (LVLH x), from the drag's faces (m²)."""
        flow_body = quat_rotate(quat_conjugate(q), np.array([1.0, 0.0, 0.0]))
        return float(np.sum(self.drag.face_areas * np.maximum(self.drag.face_normals @ flow_body, 0.0)))

    def initial_memory(self) -> PhasingMemory:
        return PhasingMemory()

    def _authority(self, t: float, nav, own: np.ndarray) -> float:
        """α (rad/s²): half the difference of phase acceleration between the two attitudes
        (``own``: each satellite's LVLH frame relative to the reference)."""
        zeros = np.zeros_like(nav.position)
        a = [self.drag.acceleration(t, PlantState(nav.position, nav.velocity, quat_multiply(own, q), zeros))
             for q in (self.low, self.high)]
        r, _ = frame_to_inertial(self.design.frame, t, nav.position, nav.velocity)
        return float(np.median(3 * np.linalg.norm(a[1] - a[0], axis=-1) / np.linalg.norm(r, axis=-1))) / 2

    def _phases(self, t: float, nav, memory: PhasingMemory) -> tuple[np.ndarray, np.ndarray]:
        r, v = frame_to_inertial(self.design.frame, t, nav.position, nav.velocity)
        u, n = orbit_phase(r, v, self.mu)
        if memory.phase is None:  # the release: order the flock, and give each its slot
            phase = _wrap(u - u[0])
            rank = np.argsort(np.argsort(phase))
            memory.slot = (rank - (len(u) - 1) / 2) * 2 * np.pi / len(u)
        else:  # continue each phase from the last sample (it moves far less than π between samples)
            phase = memory.phase + _wrap(u - u[0] - memory.phase)
        memory.phase = phase
        return phase, n

    def _own_lvlh(self, t: float, nav) -> np.ndarray:
        """(N, 4): each satellite's own LVLH frame relative to the reference frame."""
        r, v = frame_to_inertial(self.design.frame, t, nav.position, nav.velocity)
        return quat_from_matrix(self.design.frame.to_inertial_matrix(t).T @ lvlh_matrix(r, v))

    def command(self, t, nav, reference, memory: PhasingMemory, link, signals):
        if nav.position.ndim != 2:
            raise ValueError("drag_phasing runs one scenario at a time (no batch axis)")
        phase, n = self._phases(t, nav, memory)
        error = phase - phase.mean() - memory.slot
        rate = n - n.mean()
        own = self._own_lvlh(t, nav)
        alpha = self._authority(t, nav, own)
        s = error + rate * np.abs(rate) / (2 * alpha)
        band = self.tolerance / 20
        held = (np.abs(error) < band) & (np.abs(rate) * HOLD_S < band)
        memory.error, memory.high = error, (s < 0) & ~held
        q = quat_multiply(own, np.where(memory.high[:, None], self.high, self.low))
        return Command(None, None, attitude_quaternion(nav.attitude), extras={"attitude": q}), memory

    def record(self, t, truth, signals, memory: PhasingMemory, held) -> dict:
        n = truth.position.shape[-2]
        if memory is None or memory.error is None:
            return {"phase_error_deg": np.full(n, np.nan), "high_drag": np.zeros(n)}
        return {"phase_error_deg": np.degrees(memory.error), "high_drag": memory.high.astype(float)}

    def metrics(self, ds, memory: PhasingMemory | None) -> dict:
        if memory is None or "phase_error_deg" not in ds:
            return {}
        t = ds.time.values
        within = np.all(np.abs(ds["phase_error_deg"].values) <= self.spec.tolerance_deg, axis=-1)
        outside = np.flatnonzero(~within)
        phased = None if not within[-1] else float(t[outside[-1] + 1] if outside.size else t[0]) / 86400.0
        k = len(t) - 1
        r, v = frame_to_inertial(self.design.frame, float(t[k]), ds.position.values[k], ds.velocity.values[k])
        u = np.sort(np.mod(orbit_phase(r, v, self.mu)[0], 2 * np.pi))
        gaps = np.degrees(np.diff(np.r_[u, u[0] + 2 * np.pi]))
        spacing = 360.0 / len(u)
        return {"phasing_time_days": phased, "final_gaps_deg": [float(g) for g in gaps],
                "spacing_error_max_pct": float(np.abs(gaps - spacing).max() / spacing * 100)}
