"""Atmospheric drag: an exponential atmosphere and a drag area that may depend on attitude.

``a = −½ ρ(h) (C_D A / m) |v_r| v_r`` with ``v_r`` the velocity relative to the atmosphere
(co-rotating with the Earth by default) and ``ρ(h) = ρ₀ exp(−(h − h₀)/H)`` (h the height above
a spherical Earth of radius ``R_EARTH``). Each satellite feels its own drag (the reference
point stays Keplerian), so two satellites with different ballistic coefficients — a different
mass, area or attitude — drift apart: differential drag.

The area is ``area_m2`` (one number, or one per satellite), or, with ``faces``, a flat-plate
model: the projected area ``Σ_f A_f max(0, n̂_f · v̂_r)`` of body-fixed plates with outward
normals n̂_f (body axes), which changes with the attitude, so that a satellite can phase
against another by turning (differential-drag formation keeping).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..attitude import cross, quat_conjugate, quat_rotate
from ..components.registry import register
from ..components.spec import Strict, Vec3
from ..frames import OMEGA_EARTH, R_EARTH
from .forces import ForceModel, _need_earth

__all__ = ["DragSpec", "Drag", "exponential_density", "inertial_drag"]

# Vallado, Fundamentals of Astrodynamics, Table 8-4 (exponential model), the 400–450 km band
DEFAULT_DENSITY_KG_M3 = 3.725e-12
DEFAULT_REFERENCE_HEIGHT_M = 400e3
DEFAULT_SCALE_HEIGHT_M = 58.515e3


def exponential_density(height_m: np.ndarray, rho0_kg_m3: float, h0_m: float, scale_height_m: float) -> np.ndarray:
    """``ρ(h) = ρ₀ exp(−(h − h₀)/H)`` (kg/m³)."""
    return rho0_kg_m3 * np.exp(-(np.asarray(height_m, dtype=float) - h0_m) / scale_height_m)


class FaceSpec(Strict):
    """A body-fixed flat plate: outward normal (body axes, need not be unit) and area (m²)."""

    normal: Vec3
    area_m2: float = Field(gt=0)

    @model_validator(mode="after")
    def _non_zero(self):
        if float(np.linalg.norm(self.normal)) < 1e-12:
            raise ValueError("normal: must be non-zero")
        return self


class DragSpec(Strict):
    """Drag of an exponential atmosphere on every satellite (see :mod:`satform.dynamics.drag`).

    ``area_m2``: one area or one per satellite (m²), facing the flow whatever the attitude;
    ``faces``: body-fixed plates instead (the projected area depends on the attitude).
    ``drag_coefficient``: C_D, one or one per satellite. ``co_rotating``: the atmosphere turns
    with the Earth (``OMEGA_EARTH`` about the inertial axis 3)."""

    type: Literal["drag"]
    drag_coefficient: float | list[float] = 2.2
    area_m2: float | list[float] | None = None
    faces: list[FaceSpec] | None = None
    density_kg_m3: float = Field(DEFAULT_DENSITY_KG_M3, gt=0)
    reference_height_m: float = DEFAULT_REFERENCE_HEIGHT_M
    scale_height_m: float = Field(DEFAULT_SCALE_HEIGHT_M, gt=0)
    co_rotating: bool = True

    @model_validator(mode="after")
    def _one_area(self):
        if (self.area_m2 is None) == (self.faces is None):
            raise ValueError("give exactly one of area_m2 (fixed) or faces (flat plates, body axes)")
        return self


def _per_satellite(value, n: int, key: str, positive: bool = True) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{key}: one number or one per satellite ({n}), got {a.shape[0]} numbers")
    if positive and np.any(a <= 0):
        raise ValueError(f"{key}: must be positive")
    return a


@register
class Drag(ForceModel):
    """Atmospheric drag (see the module docstring)."""

    type_name: ClassVar[str] = "drag"
    needs_earth: ClassVar[bool] = True
    Spec: ClassVar[type] = DragSpec

    def __init__(self, frame, mass_kg: np.ndarray, drag_coefficient: np.ndarray, *, area_m2: np.ndarray | None = None,
                 face_normals: np.ndarray | None = None, face_areas_m2: np.ndarray | None = None,
                 density_kg_m3: float = DEFAULT_DENSITY_KG_M3, reference_height_m: float = DEFAULT_REFERENCE_HEIGHT_M,
                 scale_height_m: float = DEFAULT_SCALE_HEIGHT_M, co_rotating: bool = True):
        _need_earth(frame, "environment.forces: drag")
        self.frame = frame
        self.mass_kg = np.asarray(mass_kg, dtype=float)
        self.cd = np.asarray(drag_coefficient, dtype=float)
        self.area_m2 = None if area_m2 is None else np.asarray(area_m2, dtype=float)
        if face_normals is not None:
            face_normals = np.asarray(face_normals, dtype=float)
            face_normals = face_normals / np.linalg.norm(face_normals, axis=-1, keepdims=True)
        self.face_normals, self.face_areas = face_normals, face_areas_m2
        self.rho0, self.h0, self.H = float(density_kg_m3), float(reference_height_m), float(scale_height_m)
        self.co_rotating = bool(co_rotating)

    @classmethod
    def build(cls, spec: DragSpec, context) -> "Drag":
        n = context.n
        cd = _per_satellite(spec.drag_coefficient, n, f"{context.key}.drag_coefficient")
        kw = {}
        if spec.area_m2 is not None:
            kw["area_m2"] = _per_satellite(spec.area_m2, n, f"{context.key}.area_m2")
        else:
            kw["face_normals"] = np.array([f.normal for f in spec.faces], dtype=float)
            kw["face_areas_m2"] = np.array([f.area_m2 for f in spec.faces], dtype=float)
        return cls(context.frame, context.masses, cd, density_kg_m3=spec.density_kg_m3,
                   reference_height_m=spec.reference_height_m, scale_height_m=spec.scale_height_m,
                   co_rotating=spec.co_rotating, **kw)

    # ------------------------------------------------------------------ pieces
    def air_velocity(self, t: float, s) -> tuple[np.ndarray, np.ndarray]:
        """Position from the Earth's centre (m) and velocity relative to the atmosphere (m/s),
        frame axes, each (..., N, 3)."""
        r = self.frame.earth_position(t, s.position)
        v = s.velocity
        w = self.frame.rate_at(t)
        if w is not None:
            v = v + cross(np.broadcast_to(w, v.shape), s.position)
        v0 = self.frame.origin_velocity(t)
        if v0 is not None:
            v = v + v0
        if self.co_rotating:
            earth_rate = np.array([0.0, 0.0, OMEGA_EARTH]) @ self.frame.to_inertial_matrix(t)  # in frame axes
            v = v - cross(np.broadcast_to(earth_rate, r.shape), r)
        return r, v

    def area(self, s, v_rel: np.ndarray) -> np.ndarray:
        """Area facing the flow (m²), (..., N)."""
        if self.area_m2 is not None:
            return np.broadcast_to(self.area_m2, v_rel.shape[:-1])
        speed = np.linalg.norm(v_rel, axis=-1, keepdims=True)
        flow_body = quat_rotate(quat_conjugate(s.quaternion()), v_rel / np.maximum(speed, 1e-300))
        cosines = np.einsum("...k,fk->...f", flow_body, self.face_normals)
        return np.sum(self.face_areas * np.maximum(cosines, 0.0), axis=-1)

    def acceleration(self, t: float, s) -> np.ndarray:
        r, v_rel = self.air_velocity(t, s)
        height = np.linalg.norm(r, axis=-1) - R_EARTH
        rho = exponential_density(height, self.rho0, self.h0, self.H)
        speed = np.linalg.norm(v_rel, axis=-1)
        k = 0.5 * rho * self.cd * self.area(s, v_rel) / self.mass_kg * speed  # 1/s
        return -k[..., None] * v_rel


def inertial_drag(spec: DragSpec, ballistic_m2_kg: float):
    """``a(r, v)`` (m/s², inertial axes) of one body of ballistic coefficient C_D A / m
    (m²/kg) in the atmosphere of ``spec``, from its inertial position and velocity (m, m/s):
    the drag a propagated chief feels."""
    earth_rate = np.array([0.0, 0.0, OMEGA_EARTH if spec.co_rotating else 0.0])

    def acceleration(r: np.ndarray, v: np.ndarray) -> np.ndarray:
        v_rel = v - np.cross(earth_rate, r)
        rho = exponential_density(np.linalg.norm(r) - R_EARTH, spec.density_kg_m3, spec.reference_height_m,
                                  spec.scale_height_m)
        return -0.5 * rho * ballistic_m2_kg * np.linalg.norm(v_rel) * v_rel
    return acceleration
