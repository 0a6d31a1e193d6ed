"""What the flight-software stages pass to each other (arrays over (batch, satellites))."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..attitude import quat_conjugate, quat_rotate

__all__ = ["Reference", "Command", "Output", "Signals", "attitude_quaternion"]


def attitude_quaternion(attitude: np.ndarray) -> np.ndarray:
    """A unit quaternion (..., N, 4) from an attitude kept as a quaternion or an MRP (..., N, 3)."""
    from ..attitude import quat_from_mrp
    return quat_from_mrp(attitude) if attitude.shape[-1] == 3 else attitude


@dataclass
class Reference:
    """The guidance's output at one instant.

    Attributes
    ----------
    desired : DesiredStates or None
        Desired position, velocity (m, m/s, reference frame), attitude (quaternion relative to the
        reference frame) and rate (rad/s, desired axes) of every satellite (..., N, ·).
    accelerations : DesiredAccelerations or None
        Their derivatives (m/s², reference frame; rad/s², desired axes).
    desired_mrp : ndarray or None
        σ^d (..., N, 3) for fixed attitude targets (ω^d = 0).
    state_dot : ndarray or None
        Derivative of the guidance's continuous state (continuous mode), (..., k).
    extras : dict
        What the guidance computed on the way (formation error, feedback gains, its state).
    """

    desired: Any = None
    accelerations: Any = None
    desired_mrp: np.ndarray | None = None
    state_dot: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


@dataclass
class Command:
    """A command on its way to the actuators: force (N) and torque (N·m, body axes).

    The force is kept in the axes it was last computed in — the reference frame (``force_ref``)
    or the body (``force_body``) — and converted only when a stage needs the other, with the
    attitude the flight software believes (``attitude``, the navigation quaternion).
    """

    force_ref: np.ndarray | None
    torque: np.ndarray | None
    attitude: np.ndarray
    force_body: np.ndarray | None = None
    extras: dict = field(default_factory=dict)

    @property
    def has_force(self) -> bool:
        return self.force_ref is not None or self.force_body is not None

    def body_force(self) -> np.ndarray | None:
        """The force in body axes (N)."""
        if self.force_body is None and self.force_ref is not None:
            self.force_body = _in_body_axes(self.attitude, self.force_ref)
        return self.force_body

    def reference_force(self) -> np.ndarray | None:
        """The force in the reference frame (N)."""
        if self.force_ref is None and self.force_body is not None:
            self.force_ref = quat_rotate(self.attitude, self.force_body)
        return self.force_ref

    def with_body_force(self, force_body: np.ndarray) -> "Command":
        """This command with a new body-axes force (the reference-frame one forgotten)."""
        return Command(None, self.torque, self.attitude, force_body, self.extras)

    def with_reference_force(self, force_ref: np.ndarray) -> "Command":
        return Command(force_ref, self.torque, self.attitude, None, self.extras)

    def with_torque(self, torque: np.ndarray) -> "Command":
        return Command(self.force_ref, torque, self.attitude, self.force_body, self.extras)


def _in_body_axes(q: np.ndarray, force: np.ndarray) -> np.ndarray:
    """R(q)ᵀ f (…, N, 3): compiled for a large swarm (:mod:`satform.control.swarm_laws`), the
    same numbers (on this thread: too little work to hand to another)."""
    from ..control import swarm_laws
    from ..control.tracking_kernel import rotate_conj_rows, rows
    force = np.asarray(force, dtype=float)
    if force.ndim < 2 or not swarm_laws.use_compiled(force.shape[-2], "body-axes rotation", rotate_conj_rows):
        return quat_rotate(quat_conjugate(q), force)
    f, out = rows(force, force.shape), np.empty(force.shape)
    rotate_conj_rows(rows(q, force.shape[:-1] + (4,)), f, out.reshape(-1, 3), 0, len(f))
    return out


@dataclass
class Output:
    """What the actuators deliver over an integration step.

    ``force_body`` (N, body axes, turned into the reference frame with the true attitude by the
    model) or ``force_ref`` (N, reference frame: the idealized continuous case), ``torque``
    (N·m, body axes), ``device_inputs`` (block name → input, e.g. wheel motor torques), and
    ``attitude``: an attitude held kinematically (quaternion of the body relative to the
    reference frame, (..., N, 4)) — the plant's attitude is then this one, not integrated.
    """

    force_body: np.ndarray | None = None
    force_ref: np.ndarray | None = None
    torque: np.ndarray | None = None
    device_inputs: dict | None = None
    attitude: np.ndarray | None = None


@dataclass
class Signals:
    """Everything the pipeline computed at one evaluation (for commands and for recording)."""

    t: float
    nav: Any
    reference: Reference
    command: Command | None
    measurements: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)  # component key → what it computed (for its records)
    fault_scales: tuple | None = None  # (force (N,), torque (N,)) the faults leave of the actuators at t
    degraded: np.ndarray | None = None  # (..., N) bool: actuators the flight software has declared failed
