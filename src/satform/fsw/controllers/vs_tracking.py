"""Seed A's satellite tracking controller (eq. 13): force and torque that track the desired states.

``f = m [a^d − K_r (s − s^d) − K_v (v − v^d)]`` in the reference frame and the Wen–Kreutz-Delgado
torque in body axes (:func:`satform.control.tracking.tracking_torque`), from the navigation
state and the guidance's desired states. Options beyond the paper: cancel the natural
relative-orbit acceleration the *design model* predicts (feed-forward) and use inertial rates
in the attitude law; cap the position error the position gain sees (a cruise speed).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator

from ...attitude import cross, quat_conjugate, quat_rotate
from ...components.registry import register
from ...components.spec import Gain, Strict, as_matrix, check_gain
from ...control.tracking import tracking_force, tracking_torque
from ...control import swarm_laws
from ...control.tracking_kernel import per_satellite_matrix, rows, tracking_commands
from ...sim.threads import over_satellites
from ..signals import Command, attitude_quaternion
from .base import Controller

__all__ = ["VSTrackingSpec", "VSTracking"]


class VSTrackingSpec(Strict):
    """Seed A eq. 13 tracking gains (defaults: Table 3); a satellite may override any gain with
    its own ``K_r``, ``K_v``, ``K_omega``, ``k_q``.

    ``cancel_orbital_terms``: feed forward the design model's natural acceleration and track
    inertial rates (paper-literal: false). ``max_position_error_m``: |s − s^d| seen by the
    position gain is capped here, so a long move cruises at about K_r·cap/K_v (not in seed A)."""

    type: Literal["vs_tracking"]
    K_r: Gain = 0.81
    K_v: Gain = 1.27
    K_omega: Gain = 6.15
    k_q: float = Field(3.24, ge=0)
    cancel_orbital_terms: bool = False
    max_position_error_m: float | None = Field(None, gt=0)

    _g = field_validator("K_r", "K_v", "K_omega")(check_gain)


@register
class VSTracking(Controller):
    """Seed A eq. 13 (see the module docstring). Gains: K_r (1/s²), K_v (1/s) act on the
    reference-frame errors; K_omega (N·m·s), k_q (N·m) on the body-axes ones; each (3, 3) shared,
    or (N, 3, 3) / (N,) when satellites override them."""

    type_name: ClassVar[str] = "vs_tracking"
    Spec: ClassVar[type] = VSTrackingSpec
    satellite_keys: ClassVar[tuple[str, ...]] = ("K_r", "K_v", "K_omega", "k_q")
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity", "attitude", "angular_velocity")
    needs_guidance: ClassVar[tuple[str, ...]] = ("virtual_structure", "stations")
    continuous_ok: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"vs_continuous"})

    def __init__(self, design, K_r, K_v, K_omega, k_q, *, cancel_orbital_terms: bool = False,
                 max_position_error_m: float | None = None):
        self.design = design
        self.K_r, self.K_v, self.K_omega, self.k_q = K_r, K_v, K_omega, np.asarray(k_q, dtype=float)
        self.cancel_orbital_terms = cancel_orbital_terms
        self.max_position_error_m = max_position_error_m

    @classmethod
    def build(cls, spec: VSTrackingSpec, context) -> "VSTracking":
        gains = {}
        for name in ("K_r", "K_v", "K_omega"):
            own = context.per_satellite(name)
            gains[name] = np.stack([as_matrix(getattr(spec, name) if g is None else g, f"satellites.{i + 1}.{name}")
                                    for i, g in enumerate(own)])
        own_kq = context.per_satellite("k_q")
        k_q = np.array([spec.k_q if g is None else g for g in own_kq], dtype=float)
        return cls(context.design, gains["K_r"], gains["K_v"], gains["K_omega"], k_q,
                   cancel_orbital_terms=spec.cancel_orbital_terms, max_position_error_m=spec.max_position_error_m)

    def _tracked_position(self, position: np.ndarray, desired_position: np.ndarray) -> np.ndarray:
        """s^d as the position gain sees it: s + e·min(1, cap/|e|), e = s^d − s (m, reference frame)."""
        cap = self.max_position_error_m
        if cap is None:
            return desired_position
        e = desired_position - position
        norm = np.linalg.norm(e, axis=-1, keepdims=True)
        return position + e * np.minimum(1.0, cap / np.maximum(norm, cap))

    def command(self, t, nav, reference, memory, link, signals):
        desired, acc = reference.desired, reference.accelerations
        q = attitude_quaternion(nav.attitude)
        if swarm_laws.use_compiled(nav.position.shape[-2], "tracking law", tracking_commands):
            force, torque = self._swarm_command(t, nav, q, desired, acc)
            return Command(force, torque, q), memory
        force = tracking_force(self.design.mass_kg, acc.acceleration, nav.position, nav.velocity,
                               self._tracked_position(nav.position, desired.position), desired.velocity,
                               self.K_r, self.K_v)  # seed A eq. 13
        if self.cancel_orbital_terms and self.design.has_orbital_terms:
            force = force - self.design.mass_kg[..., None] * self.design.natural_acceleration(t, nav)
        torque = self._torque(t, nav, q, desired, acc)
        return Command(force, torque, q), memory

    def gain_arrays(self, n: int) -> tuple[np.ndarray, ...]:
        """What the compiled law takes (cached per n): design masses (n,) kg and inertias (n, 3, 3)
        kg·m², K_r, K_v, K_omega (n, 3, 3) and k_q (n,)."""
        cached = getattr(self, "_gain_arrays", None)
        if cached is None or cached[0] != n:
            cached = self._gain_arrays = (
                n, np.array(np.broadcast_to(self.design.mass_kg, (n,)), dtype=float),
                np.array(np.broadcast_to(self.design.inertia, (n, 3, 3)), dtype=float),
                per_satellite_matrix(self.K_r, n), per_satellite_matrix(self.K_v, n),
                per_satellite_matrix(self.K_omega, n), np.array(np.broadcast_to(self.k_q, (n,)), dtype=float))
        return cached[1:]

    def _swarm_command(self, t: float, nav, q: np.ndarray, desired, acc) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`command`'s force and torque from the compiled law (a large swarm), (…, N, 3)."""
        shape = nav.position.shape
        n = shape[-2]
        mass, J, K_r, K_v, K_omega, k_q = self.gain_arrays(n)
        cancel = self.cancel_orbital_terms and self.design.has_orbital_terms
        natural = self.design.natural_acceleration(t, nav) if cancel else 0.0
        w_frame = self.design.frame_rate_at(t)
        q_shape = shape[:-1] + (4,)
        force, torque = np.empty((int(np.prod(shape[:-1])), 3)), np.empty((int(np.prod(shape[:-1])), 3))
        cap = self.max_position_error_m
        over_satellites(tracking_commands, len(force), n, rows(nav.position, shape), rows(nav.velocity, shape),
                        rows(q, q_shape), rows(nav.angular_velocity, shape), rows(desired.position, shape),
                        rows(desired.velocity, shape), rows(desired.attitude, q_shape),
                        rows(desired.angular_velocity, shape), rows(acc.acceleration, shape),
                        rows(acc.angular_acceleration, shape), mass, J, K_r, K_v, K_omega, k_q,
                        math.inf if cap is None else float(cap), rows(natural, shape),
                        bool(self.cancel_orbital_terms), w_frame is not None,
                        np.zeros(3) if w_frame is None else np.asarray(w_frame, dtype=float), force, torque)
        return force.reshape(shape), torque.reshape(shape)

    def _torque(self, t: float, nav, q: np.ndarray, desired, acc) -> np.ndarray:
        """Seed A eq. 13 torque; with cancellation, on inertial rates with the frame's rate fed
        forward (ω^d_I = ω^d + R_DO ω_OI, its derivative −ω^d × R_DO ω_OI in D axes)."""
        J = self.design.inertia
        w_d, w_dot_d = desired.angular_velocity, acc.angular_acceleration
        w_frame = self.design.frame_rate_at(t)
        if self.cancel_orbital_terms and w_frame is not None:
            frame_in_D = quat_rotate(quat_conjugate(desired.attitude), np.broadcast_to(w_frame, w_d.shape))
            w_dot_d = w_dot_d - cross(w_d, frame_in_D)
            w_d = w_d + frame_in_D
            w = nav.angular_velocity
        else:
            w = self.design.relative_rate(nav, q, t)
        return tracking_torque(J, w_dot_d, w, w_d, q, desired.attitude, self.k_q, self.K_omega)
