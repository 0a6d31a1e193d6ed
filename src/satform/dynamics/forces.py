"""Force models: specific forces (m/s²) on every satellite, in the reference frame's axes.

Each model is a component (``[[environment.forces]]`` in a scenario) with
``acceleration(t, state) -> (..., N, 3)``: what it adds to each satellite's acceleration
*relative to the frame's origin* — the origin of an orbiting frame falls freely on its
Keplerian orbit, so point-mass gravity enters as the difference ``g(r) − g(r₀)``, while a
perturbation of the satellites only (J2, drag) enters whole (the reference point stays
Keplerian). The frame adds its own apparent accelerations (:mod:`satform.frames`); the plant
sums the models in the order given (:class:`satform.dynamics.plant.Plant`).

``perturbation`` says whether a model is part of the flight software's design model by
default (central gravity is; J2, drag and disturbances are not, DESIGN A.6).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..components.registry import Component, register
from ..components.spec import Strict, Vec3
from ..frames import MU_EARTH, j2_acceleration, two_body_acceleration

__all__ = ["ForceModel", "TwoBodyGravity", "LinearizedGravity", "J2Gravity", "ConstantAcceleration"]


class ForceModel(Component):
    """Base of the force models: ``acceleration(t, state)`` in m/s², frame axes (..., N, 3)."""

    role: ClassVar[str] = "force"
    perturbation: ClassVar[bool] = True

    def acceleration(self, t: float, s) -> np.ndarray:
        raise NotImplementedError


def _need_earth(frame, what: str) -> None:
    if not frame.has_earth:
        raise ValueError(f"{what}: needs the Earth's position in the reference frame: give an [orbit] "
                         "table (or reference_frame = 'earth_centred_inertial')")


class TwoBodySpec(Strict):
    """Exact point-mass gravity of the Earth (``mu_m3_s2``), relative to the frame's origin."""

    type: Literal["two_body"]
    mu_m3_s2: float = Field(MU_EARTH, gt=0)


@register
class TwoBodyGravity(ForceModel):
    """Point-mass gravity ``g(r) = −μ r/|r|³``, exact (seed A §6 adopted exact form).

    In a frame whose origin is the reference point, the difference ``g(r₀ + s) − g(r₀)``; with
    the LVLH frame's apparent terms it is the exact nonlinear relative motion (seed A eqs.
    25–31 as adopted). In the Earth-centred frame, ``g(r)`` itself.
    """

    type_name: ClassVar[str] = "two_body"
    needs_earth: ClassVar[bool] = True
    Spec: ClassVar[type] = TwoBodySpec
    perturbation: ClassVar[bool] = False
    compiled: ClassVar[frozenset[str]] = frozenset({"plant", "vs_continuous"})

    def __init__(self, frame, mu: float = MU_EARTH):
        _need_earth(frame, "environment.forces: two_body")
        self.frame, self.mu = frame, float(mu)

    @classmethod
    def build(cls, spec: TwoBodySpec, context) -> "TwoBodyGravity":
        return cls(context.frame, spec.mu_m3_s2)

    def acceleration(self, t: float, s) -> np.ndarray:
        r = self.frame.earth_position(t, s.position)
        r0 = self.frame.origin_from_earth(t)
        if r0 is None:
            return two_body_acceleration(r, self.mu)
        return two_body_acceleration(r, self.mu) - two_body_acceleration(r0, self.mu)


class LinearizedGravitySpec(Strict):
    """Point-mass gravity linearized about the frame's origin (the Clohessy–Wiltshire model)."""

    type: Literal["cw"]
    mu_m3_s2: float = Field(MU_EARTH, gt=0)


@register
class LinearizedGravity(ForceModel):
    """``g(r₀ + s) − g(r₀) ≈ −n² (s − 3 (s·r̂₀) r̂₀)``, n² = μ/|r₀|³: the gravity-gradient term of
    the Clohessy–Wiltshire equations. With the LVLH frame's Coriolis and centripetal terms it
    gives ``Ẍ = 2nŻ, Ÿ = −n²Y, Z̈ = −2nẊ + 3n²Z`` (X along track, Z nadir)."""

    type_name: ClassVar[str] = "cw"
    needs_earth: ClassVar[bool] = True
    Spec: ClassVar[type] = LinearizedGravitySpec
    perturbation: ClassVar[bool] = False
    compiled: ClassVar[frozenset[str]] = frozenset({"plant", "vs_continuous"})

    def __init__(self, frame, mu: float = MU_EARTH):
        _need_earth(frame, "environment.forces: cw")
        if frame.origin_from_earth(0.0) is None:
            raise ValueError("environment.forces: cw linearizes gravity about the frame's origin; the "
                             "Earth-centred frame has its origin at the Earth's centre (use two_body)")
        self.frame, self.mu = frame, float(mu)

    @classmethod
    def build(cls, spec: LinearizedGravitySpec, context) -> "LinearizedGravity":
        return cls(context.frame, spec.mu_m3_s2)

    def acceleration(self, t: float, s) -> np.ndarray:
        r0 = self.frame.origin_from_earth(t)
        r0_norm = float(np.linalg.norm(r0))
        n2 = self.mu / r0_norm**3
        u = r0 / r0_norm
        radial = np.sum(s.position * u, axis=-1, keepdims=True)
        return -n2 * (s.position - 3.0 * radial * u)


class J2Spec(Strict):
    """The Earth's J2 on every satellite (the reference point stays on its Keplerian orbit)."""

    type: Literal["j2"]


@register
class J2Gravity(ForceModel):
    """J2 perturbing acceleration of each satellite, computed in inertial axes (pole along axis 3)
    and expressed in the frame's axes."""

    type_name: ClassVar[str] = "j2"
    needs_earth: ClassVar[bool] = True
    Spec: ClassVar[type] = J2Spec

    def __init__(self, frame, mu: float = MU_EARTH):
        _need_earth(frame, "environment.forces: j2")
        self.frame, self.mu = frame, float(mu)

    @classmethod
    def build(cls, spec: J2Spec, context) -> "J2Gravity":
        return cls(context.frame, context.mu)

    def acceleration(self, t: float, s) -> np.ndarray:
        r = self.frame.earth_position(t, s.position)
        if not self.frame.rotating:  # inertial axes already
            return j2_acceleration(r, self.mu)
        T = self.frame.to_inertial_matrix(t)  # frame → I
        return j2_acceleration(r @ T.T, self.mu) @ T


class ConstantAccelerationSpec(Strict):
    """A constant specific force (m/s², frame axes) on the satellites listed (numbered from 1;
    all when ``satellites`` is not given), e.g. an unmodelled thrust or a radial disturbance."""

    type: Literal["constant"]
    acceleration_m_s2: Vec3
    satellites: list[int] | None = None

    @model_validator(mode="after")
    def _numbers(self):
        if self.satellites is not None and (not self.satellites or min(self.satellites) < 1):
            raise ValueError("satellites: a non-empty list of satellite numbers (from 1)")
        return self


@register
class ConstantAcceleration(ForceModel):
    """A constant acceleration (m/s², frame axes) on chosen satellites."""

    type_name: ClassVar[str] = "constant"
    Spec: ClassVar[type] = ConstantAccelerationSpec
    compiled: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, acceleration_m_s2: np.ndarray):
        self.value = np.asarray(acceleration_m_s2, dtype=float)  # (N, 3)

    @classmethod
    def build(cls, spec: ConstantAccelerationSpec, context) -> "ConstantAcceleration":
        n = context.n
        value = np.zeros((n, 3))
        chosen = range(1, n + 1) if spec.satellites is None else spec.satellites
        for k in chosen:
            if k > n:
                raise ValueError(f"{context.key}.satellites: satellite {k} does not exist (N = {n})")
            value[k - 1] = spec.acceleration_m_s2
        return cls(value)

    def acceleration(self, t: float, s) -> np.ndarray:
        return np.broadcast_to(self.value, s.position.shape)
