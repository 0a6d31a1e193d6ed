"""The flight software's design model: what it believes of the satellites and their dynamics.

DESIGN A.6: the flight software never reads the truth plant. It has its own model — masses,
inertias, the frame and the force models it knows of — which by default is the truth's gravity
and frame without the perturbations added to the truth (drag, J2, constant forces), so a
perturbation added to the truth is *not* cancelled for free by a feed-forward of the truth's
own acceleration. ``[design_model]`` in a scenario scales the masses and inertias (model error)
and names the perturbations the flight software models too.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from pydantic import Field

from ..attitude import quat_conjugate, quat_rotate
from ..components.spec import Strict
from ..dynamics.plant import Plant, PlantState

__all__ = ["DesignModelSpec", "DesignModel", "design_model"]


class DesignModelSpec(Strict):
    """The flight software's model of the satellites.

    ``mass_scale``, ``inertia_scale``: the design mass and inertia are the true ones times these
    (1: a perfect model). ``perturbations``: types of the ``[[environment.forces]]`` the flight
    software models besides central gravity (e.g. ``["j2"]``; each must be in the scenario)."""

    mass_scale: float = Field(1.0, gt=0)
    inertia_scale: float = Field(1.0, gt=0)
    perturbations: list[str] = Field(default_factory=list)


@dataclass(frozen=True)
class DesignModel:
    """Masses (N,) kg, inertias (N, 3, 3) kg·m² (body axes), the frame, and the force models
    the flight software uses in feed-forward terms (a :class:`~satform.dynamics.plant.Plant`
    of its own, with no torques and no devices)."""

    model: Plant

    @property
    def mass_kg(self) -> np.ndarray:
        return self.model.mass_kg

    @property
    def inertia(self) -> np.ndarray:
        return self.model.inertia

    @property
    def frame(self):
        return self.model.frame

    @property
    def frame_rate(self) -> np.ndarray | None:
        """ω of a constant-rate reference frame (or None); an elliptic orbit's: :meth:`frame_rate_at`."""
        return self.model.frame.rate

    def frame_rate_at(self, t: float) -> np.ndarray | None:
        """ω of the reference frame at t (its axes, rad/s), or None (inertial)."""
        return self.model.frame.rate_at(t)

    @property
    def n_satellites(self) -> int:
        return self.model.n_satellites

    @property
    def has_orbital_terms(self) -> bool:
        """Whether the model has any natural translational acceleration (forces or a rotating frame)."""
        return bool(self.model.forces) or self.model.frame.rotating

    def natural_acceleration(self, t: float, nav: PlantState) -> np.ndarray:
        """The acceleration the model predicts with no applied force (m/s², reference frame);
        compiled for a large swarm (:mod:`satform.control.swarm_laws`) where the model has a
        plant form (:class:`satform.sim.plant_kernel.PlantConstants`)."""
        constants = self._plant_constants
        if constants is not None:
            from ..control import swarm_laws
            from ..sim.plant_kernel import natural_accelerations
            if swarm_laws.use_compiled(nav.position.shape[-2], "design model's feed-forward", natural_accelerations):
                return constants.natural_acceleration(nav.position, nav.velocity)
        return self.model.natural_acceleration(t, nav)

    @cached_property
    def _plant_constants(self):
        """The model's frame and forces for the compiled feed-forward, or None where it has none."""
        from ..sim.plant_kernel import PlantConstants
        if type(self.model) is not Plant or PlantConstants.refuses(self.model) is not None:
            return None
        return PlantConstants.of(self.model)

    def relative_rate(self, nav: PlantState, q: np.ndarray, t: float | None = None) -> np.ndarray:
        """ω_BO at t, the body rate relative to the reference frame (body axes), from the inertial
        rate (``t`` may be left out where the frame's rate is constant)."""
        w_frame = self.frame_rate if t is None else self.frame_rate_at(t)
        if w_frame is None:
            return nav.angular_velocity
        return nav.angular_velocity - quat_rotate(quat_conjugate(q), np.broadcast_to(w_frame, nav.angular_velocity.shape))


def design_model(spec: DesignModelSpec, truth: Plant) -> DesignModel:
    """The design model of a truth plant: its frame and central gravity, the perturbations
    ``spec`` names, and its masses and inertias scaled."""
    known = {type(f).type_name for f in truth.forces}
    for name in spec.perturbations:
        if name not in known:
            raise ValueError(f"design_model.perturbations: {name!r} is not among the scenario's "
                             f"[[environment.forces]] ({sorted(known) or 'none'})")
    forces = tuple(f for f in truth.forces if not f.perturbation or type(f).type_name in spec.perturbations)
    mass = truth.mass_kg * spec.mass_scale if spec.mass_scale != 1.0 else truth.mass_kg
    inertia = truth.inertia * spec.inertia_scale if spec.inertia_scale != 1.0 else truth.inertia
    return DesignModel(Plant(mass, inertia, frame=_modelled_frame(truth.frame, forces), forces=forces,
                             attitude_parameters=truth.attitude_parameters))


def _modelled_frame(frame, forces):
    """The frame as the model sees it: a propagated chief's perturbations the model leaves out
    are not subtracted either (they would be an error of their full size, not their difference)."""
    chief = getattr(frame, "orbit", None)
    if not hasattr(chief, "modelled"):
        return frame
    return replace(frame, orbit=chief.modelled(type(f).type_name for f in forces if f.perturbation))
