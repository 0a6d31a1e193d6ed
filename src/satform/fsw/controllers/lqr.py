"""LQR formation keeping on the Clohessy–Wiltshire (Hill) model of the design model's orbit.

In the LVLH frame (x along track, y = −orbit normal, z nadir; DESIGN A.1) the linear relative
motion about a circular orbit of mean motion n is ``ẋ = A x + B a`` with ``x = [s, v]`` and

    A = [[0, I], [diag(0, −n², 3n²), C]],  C = [[0, 0, 2n], [0, 0, 0], [−2n, 0, 0]],  B = [[0], [I]]

(``Ẍ = 2nŻ, Ÿ = −n²Y, Z̈ = −2nẊ + 3n²Z``). The gain minimizes ∫ (xᵀQx + aᵀRa) dt with
``Q = diag(q_position I, q_velocity I)`` and ``R = r_acceleration I``:
``K = R⁻¹ Bᵀ P``, P from the continuous algebraic Riccati equation (``scipy.linalg.
solve_continuous_are``). The force is ``f = m (a^d − K [s − s^d; v − v^d])`` with the design mass,
tracking the guidance's desired states (``stations``: formation keeping and moves). The attitude
is not controlled (no torque).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ...components.registry import register
from ...components.spec import Strict
from ...frames import LVLHFrame
from ..signals import Command, attitude_quaternion
from .base import Controller

__all__ = ["LQRSpec", "LQRFormationKeeping", "cw_matrices", "cw_mean_motion", "lqr_gain"]


def cw_matrices(mean_motion_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A (6, 6) and B (6, 3) of the Clohessy–Wiltshire model in satform's LVLH axes (acceleration input)."""
    n = float(mean_motion_rad_s)
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 0:3] = np.diag([0.0, -n * n, 3.0 * n * n])
    A[3, 5], A[5, 3] = 2.0 * n, -2.0 * n
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    return A, B


def cw_mean_motion(context, who: str) -> float:
    """The mean motion (rad/s) of the circular orbit whose LVLH frame the design model flies in;
    a clear refusal (naming ``context.key`` and ``who``, e.g. "the LQR") for any other frame."""
    frame = context.design.frame
    if not isinstance(frame, LVLHFrame):
        raise ValueError(f"{context.key}: {who} uses the Clohessy–Wiltshire model of the LVLH frame; "
                         "use reference_frame = 'lvlh' (with an [orbit])")
    if not getattr(frame.orbit, "constant_rate", False):
        raise ValueError(f"{context.key}: {who} uses the Clohessy–Wiltshire model of a circular orbit; the "
                         "[orbit] is elliptic (eccentricity)")
    return float(frame.orbit.mean_motion)


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K = R⁻¹ Bᵀ P with P the stabilizing solution of AᵀP + PA − PBR⁻¹BᵀP + Q = 0."""
    from scipy.linalg import solve_continuous_are
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


class LQRSpec(Strict):
    """LQR weights: ``q_position`` (1/m²), ``q_velocity`` (s²/m²), ``r_acceleration`` (s⁴/m²).
    The closed loop's bandwidth is about (q_position/r_acceleration)^(1/4) rad/s."""

    type: Literal["lqr"]
    q_position: float = Field(1.0, gt=0)
    q_velocity: float = Field(100.0, ge=0)
    r_acceleration: float = Field(1e8, gt=0)


@register
class LQRFormationKeeping(Controller):
    """f = m (a^d − K [s − s^d; v − v^d]) from the CW/HCW LQR gain K (3, 6)."""

    type_name: ClassVar[str] = "lqr"
    Spec: ClassVar[type] = LQRSpec
    commands: ClassVar[tuple[str, ...]] = ("force",)
    needs: ClassVar[tuple[str, ...]] = ("position", "velocity")
    needs_guidance: ClassVar[tuple[str, ...]] = ("stations", "virtual_structure")
    continuous_ok: ClassVar[bool] = True
    batchable: ClassVar[bool] = True

    def __init__(self, design, K: np.ndarray, mean_motion: float):
        self.design, self.K, self.mean_motion = design, np.asarray(K, dtype=float), float(mean_motion)

    @classmethod
    def build(cls, spec: LQRSpec, context) -> "LQRFormationKeeping":
        n = cw_mean_motion(context, "the LQR")
        A, B = cw_matrices(n)
        Q = np.diag([spec.q_position] * 3 + [spec.q_velocity] * 3)
        R = spec.r_acceleration * np.eye(3)
        return cls(context.design, lqr_gain(A, B, Q, R), n)

    def command(self, t, nav, reference, memory, link, signals):
        d = reference.desired
        error = np.concatenate([nav.position - d.position, nav.velocity - d.velocity], axis=-1)
        a = reference.accelerations.acceleration - error @ self.K.T
        force = self.design.mass_kg[..., None] * a
        q = attitude_quaternion(nav.attitude) if nav.attitude is not None else None
        return Command(force, None, q), memory

    def attrs(self) -> dict:
        return {"lqr_gain": self.K.tolist()}
