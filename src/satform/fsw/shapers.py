"""Command shapers: stages between the controller and the actuators that change the command.

* ``collision_avoidance`` — seed A eqs. 42–48: the collision-avoidance force added to the
  command (``combine = "sum"``, as printed), or served first from the actuators' per-axis
  capacity with the command getting what is left (``"priority"``).
* ``saturation`` — the per-axis limit of the force (body axes) and/or the torque: clipped per
  axis, or scaled keeping the direction (:func:`satform.actuators.saturation.saturate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..actuators.saturation import saturate
from ..attitude import quat_conjugate, quat_from_axis_angle, quat_rotate, quat_to_matrix
from ..components.registry import Component, Var, register
from ..components.spec import Strict, Vec3
from ..control.collision import CollisionAvoidance, collision_forces

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["CollisionAvoidanceSpec", "CollisionAvoidanceShaper", "SaturationSpec", "Saturation", "CAMemory"]


class Shaper(Component):
    """Base of the shapers: ``shape(t, nav, command, memory, signals) -> (command, memory)``."""

    role: ClassVar[str] = "shaper"

    def initial_memory(self):
        return None


# =============================================================================== collision avoidance
class CollisionAvoidanceSpec(Strict):
    """Seed A eqs. 42–48 (see :mod:`satform.control.collision`): ``gain`` K_CA (N·s for eq. 47),
    ``d_margin_m``, ``variant`` (rotated LOS, plain LOS, eq. 42), ``speed`` (relative or closing),
    ``c_ca`` (eq. 42), ``activation_radius_m`` (pairs farther apart ignored), ``max_force_N`` per
    pair, ``combine`` (sum, or priority over the command), and an axis–angle rotation in place
    of seed A's R1(90°)R2(90°) (``rotation_axis``, ``rotation_angle_deg``)."""

    type: Literal["collision_avoidance"]
    gain: float = Field(15.0, ge=0)
    d_margin_m: float = Field(0.5, gt=0)
    variant: Literal["rotated", "los", "eq42"] = "rotated"
    speed: Literal["relative", "closing"] = "relative"
    c_ca: float = Field(0.0, ge=0)
    activation_radius_m: float | None = Field(None, gt=0)
    max_force_N: float = Field(1.0, gt=0)
    combine: Literal["sum", "priority"] = "sum"
    rotation_axis: Vec3 | None = None
    rotation_angle_deg: float | None = Field(None, ge=-180, le=180)
    fault_response: Literal["none", "partners_avoid"] = "none"

    @model_validator(mode="after")
    def _rotation_pair(self):
        if (self.rotation_axis is None) != (self.rotation_angle_deg is None):
            raise ValueError("rotation_axis and rotation_angle_deg go together")
        if self.rotation_axis is not None and math.sqrt(sum(c * c for c in self.rotation_axis)) < 1e-12:
            raise ValueError("rotation_axis: must be non-zero")
        return self


@dataclass
class CAMemory:
    """Over every sample: pairs found inside the margin, the smallest centre distance seen (m),
    its pair (0-based) and time (s); and the pair search's Verlet lists, kept from one sample
    to the next (a cache: the same pairs as a new search)."""

    ca_events: int = 0
    min_distance_m: np.ndarray | float = np.inf
    min_pair: np.ndarray | None = None
    min_distance_time_s: np.ndarray | float = np.nan
    neighbour_lists: dict = field(default_factory=dict)


@register
class CollisionAvoidanceShaper(Shaper):
    """Adds the collision-avoidance force (reference frame) to the command, from the navigation
    positions, velocities and attitudes of all satellites."""

    type_name: ClassVar[str] = "collision_avoidance"
    Spec: ClassVar[type] = CollisionAvoidanceSpec
    continuous_ok: ClassVar[bool] = True
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity", "attitude")
    records: ClassVar[dict[str, Var]] = {
        "collision_force": Var(("sat", "axis"), "N", "collision-avoidance force, reference frame"),
        "collision_pairs_inside_margin": Var((), "1", "pairs closer than D_margin"),
    }

    def __init__(self, params: CollisionAvoidance, *, priority: bool = False, capacity_N: float | None = None,
                 partners_avoid: bool = False):
        self.params, self.priority, self.capacity_N = params, priority, capacity_N
        self.partners_avoid = partners_avoid

    @classmethod
    def build(cls, spec: CollisionAvoidanceSpec, context) -> "CollisionAvoidanceShaper":
        extra = {}
        if spec.rotation_axis is not None:  # an axis–angle R instead of seed A's R1(90°)R2(90°)
            q = quat_from_axis_angle(np.array(spec.rotation_axis), np.radians(spec.rotation_angle_deg))
            extra["rotation"] = quat_to_matrix(q)
        params = CollisionAvoidance(gain=spec.gain, d_margin_m=spec.d_margin_m, variant=spec.variant, speed=spec.speed,
                                    activation_radius_m=spec.activation_radius_m, c_ca=spec.c_ca,
                                    max_force_N=spec.max_force_N, **extra)
        capacity = context.force_capacity_N()
        if spec.combine == "priority" and capacity is None:
            raise ValueError(f"{context.key}.combine = 'priority' needs a per-axis force capacity: thrusters, or a "
                             "saturation shaper with force_N")
        partners_avoid = spec.fault_response == "partners_avoid"
        if partners_avoid and not getattr(context.actuator, "reports_health", False):
            raise ValueError(f"{context.key}.fault_response = 'partners_avoid': needs actuators that detect their "
                             "faults (actuators type 'thrusters' with fault_detection = true)")
        return cls(params, priority=spec.combine == "priority", capacity_N=capacity, partners_avoid=partners_avoid)

    def initial_memory(self) -> CAMemory:
        return CAMemory()

    def shape(self, t, nav, command, memory: CAMemory | None, signals):
        q = command.attitude
        degraded = signals.degraded if self.partners_avoid else None
        lists = None if memory is None else memory.neighbour_lists
        ca = collision_forces(nav.position, nav.velocity, q, self.params, degraded=degraded,
                              neighbour_lists=lists)  # seed A eqs. 42–48
        signals.values[self.key] = ca
        track = command.reference_force()
        force = self._combine(q, np.zeros_like(ca.force) if track is None else track, ca.force)
        if memory is not None:
            memory.ca_events += int(np.sum(ca.n_inside_margin))
            self._track_min_distance(t, ca, memory)
        return command.with_reference_force(force), memory

    @staticmethod
    def _track_min_distance(t: float, ca, memory: CAMemory) -> None:
        """Keep the smallest centre distance seen by collision avoidance at any sample."""
        closer = ca.min_distance < memory.min_distance_m
        memory.min_distance_m = np.where(closer, ca.min_distance, memory.min_distance_m)
        memory.min_distance_time_s = np.where(closer, t, memory.min_distance_time_s)
        old_pair = ca.min_pair if memory.min_pair is None else memory.min_pair
        memory.min_pair = np.where(closer[..., None], ca.min_pair, old_pair)

    def _combine(self, q: np.ndarray, track: np.ndarray, ca: np.ndarray) -> np.ndarray:
        """Command + CA force (reference frame).

        With priority (in body axes, per-axis capacity c): the CA force is clipped to ±c and
        served first; the command keeps only what does not oppose it (its component against the
        CA direction is removed, a task-priority split) and is scaled by the largest λ ∈ [0, 1]
        that keeps every component within ±c.
        """
        cap = self.capacity_N
        if not self.priority:
            return track + ca
        to_body = quat_conjugate(q)
        c = np.clip(quat_rotate(to_body, ca), -cap, cap)
        t = quat_rotate(to_body, track)
        norm = np.linalg.norm(c, axis=-1, keepdims=True)
        u = np.divide(c, norm, out=np.zeros_like(c), where=norm > 0)
        t = t - np.minimum(np.sum(t * u, axis=-1, keepdims=True), 0.0) * u
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(t > 0, (cap - c) / t, np.where(t < 0, (-cap - c) / t, np.inf))
        lam = np.clip(np.min(room, axis=-1, keepdims=True), 0.0, 1.0)
        return quat_rotate(q, c + lam * t)

    def record(self, t, truth, signals, memory, held) -> dict:
        ca = signals.values[self.key]
        return {"collision_force": np.array(ca.force, dtype=float),
                "collision_pairs_inside_margin": np.array(ca.n_inside_margin, dtype=float)}

    def attrs(self) -> dict:
        return {"d_margin_m": self.params.d_margin_m}

    def metrics(self, ds: xr.Dataset, memory: CAMemory | None) -> dict:
        m = {}
        if "collision_pairs_inside_margin" in ds:
            m["collision_margin_violations_recorded"] = int(ds.collision_pairs_inside_margin.values.sum())
        if memory is not None:
            m["collision_margin_events"] = int(memory.ca_events)
        return m


# =============================================================================== saturation
class SaturationSpec(Strict):
    """Per-axis limits: ``force_N`` (body axes) and/or ``torque_Nm``; ``mode`` "clip" (per axis)
    or "scale" (the whole vector scaled until its largest component meets the limit)."""

    type: Literal["saturation"]
    force_N: float | None = Field(None, gt=0)
    torque_Nm: float | None = Field(None, gt=0)
    mode: Literal["clip", "scale"] = "clip"

    @model_validator(mode="after")
    def _something(self):
        if self.force_N is None and self.torque_Nm is None:
            raise ValueError("give force_N and/or torque_Nm (a saturation that limits nothing does nothing)")
        return self


@register
class Saturation(Shaper):
    """Limits the command's body-axes force and torque per axis (clip or direction-keeping scale)."""

    type_name: ClassVar[str] = "saturation"
    Spec: ClassVar[type] = SaturationSpec
    batchable: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"rigid_bodies", "attitude_sync"})
    continuous_ok: ClassVar[bool] = True

    def __init__(self, force_N: float | None, torque_Nm: float | None, mode: str = "clip"):
        self.force_N, self.torque_Nm, self.mode = force_N, torque_Nm, mode

    @classmethod
    def build(cls, spec: SaturationSpec, context) -> "Saturation":
        return cls(spec.force_N, spec.torque_Nm, spec.mode)

    def shape(self, t, nav, command, memory, signals):
        if self.force_N is not None and command.has_force:
            command = command.with_body_force(saturate(command.body_force(), self.force_N, self.mode))
        if self.torque_Nm is not None and command.torque is not None:
            command = command.with_torque(saturate(command.torque, self.torque_Nm, self.mode))
        return command, memory

    def attrs(self) -> dict:
        out = {"saturation_mode": self.mode}
        if self.torque_Nm is not None:
            out["torque_limit_Nm"] = self.torque_Nm
        if self.force_N is not None:
            out["force_limit_N"] = self.force_N
        return out
