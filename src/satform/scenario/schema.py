"""Scenario files: TOML validated into typed pydantic models (DESIGN A.3, A.6).

A scenario is a composition of components, each chosen by ``type`` in its own table:

======================================  ==========================================================
table                                   role (registered types: ``satform.components.type_names``)
======================================  ==========================================================
``[[environment.forces]]``              force models (``two_body``, ``cw``, ``j2``, ``drag``, …)
``[[environment.torques]]``             torque models (``gravity_gradient``, ``disturbance``)
``[[sensors]]``                         sensors (default ``ideal``)
``[estimator]``                         estimator (default ``direct``)
``[network]``                           network between satellites (``graph``)
``[guidance]``                          guidance (``virtual_structure``, ``attitude_targets``, …)
``[controller]``                        controller (default ``none``)
``[[shapers]]``                         command shapers (``collision_avoidance``, ``saturation``)
``[actuators]``                         actuators (default ``ideal``; ``thrusters``, ``reaction_wheels``)
``[[faults]]``                          faults (``actuator_outage``)
``[swarm]``                             a generator of the satellites (instead of ``[[satellites]]``)
======================================  ==========================================================

Each table is a discriminated union on ``type`` over the registered components of its role, so
an unknown type, an unknown key of the chosen type or a wrong value is refused by name; any
table may be the user's own class (``type = "python"``). Every other rule has a clear message
that names the key (see :mod:`satform.components.spec` for the shared field rules): sampling
periods whole divisors of the duration and whole multiples of the integration step, and more.
"""

from __future__ import annotations

from pathlib import Path
import warnings
from typing import Annotated, Literal, Union

from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from ..components.plugins import PythonSpec
from ..components.registry import lookup, type_names
from ..components.spec import (
    Gain,
    Quat,
    ScenarioWarning,
    Strict,
    Vec3,
    as_matrix,
    check_gain,
    check_inertia,
    mrp_in_unit_ball,
    unit_quaternion,
)
from ..fsw.design import DesignModelSpec
from ..generators import SwarmSpec

__all__ = [
    "ScenarioWarning", "Strict", "IntegratorSpec", "OrbitSpec", "EnvironmentSpec", "SatelliteSpec",
    "RecordingSpec", "FlightSoftwareSpec", "Scenario", "SwarmSpec", "DesignModelSpec", "check_inertia",
    "as_matrix", "COMPONENT_TABLES", "REFERENCE_FRAMES",
]

#: Scenario key → (role, many): where each role's components go in a scenario file.
COMPONENT_TABLES: dict[str, tuple[str, bool]] = {
    "environment.forces": ("force", True),
    "environment.torques": ("torque", True),
    "sensors": ("sensor", True),
    "estimator": ("estimator", False),
    "network": ("network", False),
    "guidance": ("guidance", False),
    "controller": ("controller", False),
    "shapers": ("shaper", True),
    "actuators": ("actuator", False),
    "faults": ("fault", True),
}
REFERENCE_FRAMES = ("inertial", "lvlh", "earth_centred_inertial")
MIN_ALTITUDE_M = 100e3  # below it an orbit decays within hours


def component_union(role: str):
    """The discriminated union (on ``type``) of the registered specs of ``role`` and the user's
    ``python`` class."""
    specs = tuple(lookup(role, name).Spec for name in type_names(role)) + (PythonSpec,)
    return Annotated[Union[specs], Field(discriminator="type")]  # noqa: UP007


class IntegratorSpec(Strict):
    """``method``: rk4 (fixed step) or a stiff-capable scipy solver (lsoda, bdf, radau).
    ``compiled``: run a compiled (numba) kernel where every component of the scenario has a
    compiled form (with rk4 the same results to round-off; with a stiff solver the same derivative
    and Jacobian to round-off); false keeps the plain-numpy path."""

    method: Literal["rk4", "lsoda", "bdf", "radau"] = "rk4"
    step_s: float = Field(0.1, gt=0)
    rtol: float = Field(1e-9, gt=0)
    atol: float = Field(1e-9, gt=0)
    max_step_s: float | None = Field(None, gt=0)
    compiled: bool = True

    @model_validator(mode="after")
    def _keys_of_the_method(self):
        given = self.model_fields_set
        if self.method == "rk4":
            unread = sorted(given & {"rtol", "atol", "max_step_s"})
            if unread:
                raise ValueError(f"{', '.join(unread)}: not read by method = 'rk4' (a fixed-step integrator; "
                                 "set step_s)")
        elif "step_s" in given:
            raise ValueError(f"step_s: not read by the variable-step method {self.method!r} "
                             "(set rtol, atol, max_step_s)")
        return self


class OrbitSpec(Strict):
    """The reference orbit. Circular: give ``altitude_m`` or ``radius_m``; its orientation by
    inclination, RAAN and the argument of latitude at t = 0, or by a launch site (seed A eq. 38).
    Elliptic: ``semi_major_axis_m`` and ``eccentricity`` (0 ≤ e < 1), with inclination, RAAN,
    ``arg_perigee_deg`` and the ``true_anomaly_deg`` at t = 0. ``propagated``: the reference is a
    real chief starting on that orbit and moving under the scenario's J2 (the LVLH frame follows
    it), not a Keplerian point; ``chief_satellite``: that chief is satellite K — it also feels
    the scenario's drag with K's ballistic coefficient, so that K stays at the frame's origin."""

    altitude_m: float | None = Field(None, gt=0)
    radius_m: float | None = Field(None, gt=0)
    semi_major_axis_m: float | None = Field(None, gt=0)
    eccentricity: float | None = Field(None, ge=0, lt=1)
    arg_perigee_deg: float = 0.0
    true_anomaly_deg: float = 0.0
    propagated: bool = False
    chief_satellite: int | None = Field(None, ge=1)
    inclination_deg: float = Field(0.0, ge=0, le=180)
    raan_deg: float = 0.0
    arg_latitude_deg: float = 0.0
    launch_latitude_deg: float | None = Field(None, ge=-90, le=90)
    launch_longitude_deg: float | None = None
    greenwich_angle_deg: float = 0.0

    allow_low_altitude: bool = False

    @property
    def elliptic(self) -> bool:
        return self.eccentricity is not None

    def _check_shape_keys(self) -> None:
        """Each size and angle key belongs to one kind of orbit: refused with the other."""
        given = self.model_fields_set
        if self.elliptic:
            if self.semi_major_axis_m is None:
                raise ValueError("orbit.eccentricity: give semi_major_axis_m with it (an elliptic orbit's size)")
            wrong = sorted(given & {"altitude_m", "radius_m", "arg_latitude_deg", "launch_latitude_deg",
                                    "launch_longitude_deg", "greenwich_angle_deg"})
            if wrong:
                raise ValueError(f"orbit.{wrong[0]}: read only for a circular orbit; an elliptic one (eccentricity) is "
                                 "placed by semi_major_axis_m, arg_perigee_deg and true_anomaly_deg")
        else:
            wrong = sorted(given & {"semi_major_axis_m", "arg_perigee_deg", "true_anomaly_deg"})
            if wrong:
                raise ValueError(f"orbit.{wrong[0]}: read only for an elliptic orbit (give eccentricity); a circular "
                                 "one is placed by altitude_m or radius_m and arg_latitude_deg")

    @model_validator(mode="after")
    def _one_size(self):
        self._check_shape_keys()
        from ..frames import R_EARTH
        if self.elliptic:
            altitude = self.semi_major_axis_m * (1 - self.eccentricity) - R_EARTH
            key = "semi_major_axis_m"
        elif (self.altitude_m is None) == (self.radius_m is None):
            raise ValueError("orbit: give exactly one of altitude_m or radius_m (or semi_major_axis_m with "
                             "eccentricity)")
        else:
            altitude = self.altitude_m if self.altitude_m is not None else self.radius_m - R_EARTH
            key = "altitude_m" if self.altitude_m is not None else "radius_m"
        if altitude <= 0:
            what = "perigee altitude" if self.elliptic else "altitude"
            raise ValueError(f"{key}: the orbit is at or below the Earth's surface ({what} {altitude / 1e3:.1f} km; "
                             f"{key} is from the Earth's centre, R = {R_EARTH / 1e3:.3f} km)")
        if altitude < MIN_ALTITUDE_M:
            message = (f"{key}: {'a perigee' if self.elliptic else 'an'} altitude of {altitude / 1e3:.1f} km is below {MIN_ALTITUDE_M / 1e3:.0f} km, "
                       "where no satellite stays in orbit")
            if not self.allow_low_altitude:
                raise ValueError(message + "; set allow_low_altitude = true to fly it anyway")
            warnings.warn(message + " (allowed by allow_low_altitude)", ScenarioWarning, stacklevel=2)
        if (self.launch_latitude_deg is None) != (self.launch_longitude_deg is None):
            raise ValueError("orbit: launch_latitude_deg and launch_longitude_deg go together")
        return self


class EnvironmentSpec(Strict):
    """The truth's force and torque models, summed in the order given."""

    forces: list[component_union("force")] = Field(default_factory=list)
    torques: list[component_union("torque")] = Field(default_factory=list)


#: the keys each relative-orbit geometry reads (satform.orbits.design)
#: the largest |ROE| a relative orbit may have (a formation, not another orbit)
MAX_ROE = 0.1

RELATIVE_GEOMETRY_KEYS = {
    "along_track": {"separation_m"},
    "projected_circular": {"radius_m", "phase_deg"},
    "ei_separated": {"radial_m", "cross_track_m", "phase_deg", "along_track_m"},
}


class RelativeOrbitSpec(Strict):
    """A satellite's start given as an orbit relative to the reference (LVLH, with an [orbit]):
    ``roe`` (the six quasi-nonsingular relative orbit elements, dimensionless) or a ``geometry``
    by name with its sizes; ``j2_invariant``: the ROE are mean ones and δa is set so that J2
    leaves no mean along-track drift (else they are osculating, through the exact map)."""

    roe: list[float] | None = Field(None, min_length=6, max_length=6)
    geometry: Literal["along_track", "projected_circular", "ei_separated"] | None = None
    separation_m: float | None = None
    radius_m: float | None = Field(None, gt=0)
    radial_m: float | None = Field(None, ge=0)
    cross_track_m: float | None = Field(None, ge=0)
    along_track_m: float | None = None
    phase_deg: float | None = None
    j2_invariant: bool = False

    @model_validator(mode="after")
    def _one_form(self):
        if (self.roe is None) == (self.geometry is None):
            raise ValueError("give roe (six numbers) or a geometry by name, not both" if self.roe is not None else
                             "give roe (six numbers) or a geometry by name")
        if self.roe is not None and max(abs(x) for x in self.roe) > MAX_ROE:
            raise ValueError(f"roe: relative orbit elements are dimensionless (metres over a): each within ±{MAX_ROE} "
                             f"(0.1 a is some 700 km in LEO), got {self.roe}")
        sizes = {k for k in self.model_fields_set if k not in ("roe", "geometry", "j2_invariant", "start_s")}
        allowed = set() if self.geometry is None else RELATIVE_GEOMETRY_KEYS[self.geometry]
        extra = sorted(sizes - allowed)
        if extra:
            what = f"geometry {self.geometry!r}" if self.geometry else "roe"
            raise ValueError(f"{extra[0]}: not read with {what}" + (f" (it reads {sorted(allowed)})" if allowed else ""))
        needed = {"along_track": {"separation_m"}, "projected_circular": {"radius_m"},
                  "ei_separated": {"radial_m", "cross_track_m"}}.get(self.geometry, set())
        missing = sorted(needed - sizes)
        if missing:
            raise ValueError(f"{missing[0]}: needed by geometry {self.geometry!r}")
        return self


class FormationTarget(RelativeOrbitSpec):
    """One formation of ``target_formations``: a relative orbit (the keys of ``relative_orbit``)
    and the time it starts (s)."""

    start_s: float = Field(ge=0)


class SatelliteSpec(Strict):
    """One satellite. Positions/velocities in the reference frame; attitude relative to it;
    angular velocity relative to the reference frame, body axes. The keys after the rigid body
    are read by components (``offset_m`` by the virtual structure, ``desired_mrp`` by attitude
    targets, …): a key that no component of the scenario reads is refused."""

    name: str | None = None
    vehicle: str | None = None  # e.g. "spheres": mass, inertia and diameter from the vehicle file
    mass_kg: float | None = Field(None, gt=0)
    inertia_kg_m2: list[list[float]] | None = None
    allow_nonphysical_inertia: bool = False
    position_m: Vec3 | None = None
    velocity_m_s: Vec3 = [0.0, 0.0, 0.0]
    relative_orbit: RelativeOrbitSpec | None = None
    attitude_quat: Quat | None = None
    attitude_mrp: Vec3 | None = None
    angular_velocity_rad_s: Vec3 = [0.0, 0.0, 0.0]
    # read by components
    offset_m: Vec3 | None = None
    initial_offset_m: Vec3 | None = None
    offset_attitude_quat: Quat = [0.0, 0.0, 0.0, 1.0]
    desired_mrp: Vec3 | None = None
    station_m: Vec3 | None = None
    target_elements: list[float] | None = Field(None, min_length=6, max_length=6)
    target_formations: list[FormationTarget] | None = None
    K_r: Gain | None = None
    K_v: Gain | None = None
    K_omega: Gain | None = None
    k_q: float | None = Field(None, ge=0)

    @field_validator("attitude_quat", "offset_attitude_quat")
    @classmethod
    def _unit(cls, q, info: ValidationInfo):
        return None if q is None else unit_quaternion(q, info.field_name)

    @field_validator("attitude_mrp", "desired_mrp")
    @classmethod
    def _ball(cls, s, info: ValidationInfo):
        return None if s is None else mrp_in_unit_ball(s, info.field_name)

    @field_validator("K_r", "K_v", "K_omega")
    @classmethod
    def _gain(cls, v, info: ValidationInfo):
        return None if v is None else check_gain(v, info)

    @model_validator(mode="after")
    def _inertia_and_attitude(self):
        import numpy as np
        if self.inertia_kg_m2 is not None:
            check_inertia(np.asarray(self.inertia_kg_m2), "inertia_kg_m2", self.allow_nonphysical_inertia)
        if self.attitude_quat is not None and self.attitude_mrp is not None:
            raise ValueError("give attitude_quat or attitude_mrp, not both")
        return self

    # last in the class, so that it wraps every validator above
    _warnings: list = PrivateAttr(default_factory=list)

    @model_validator(mode="wrap")
    @classmethod
    def _collect_warnings(cls, data, handler):
        """Keep the warnings of this entry's validation, for the scenario to give them with the
        satellite's number and name (a satellite validated alone gives them as they are)."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ScenarioWarning)
            model = handler(data)
        model._warnings = [str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)]
        return model

    def label(self, i: int) -> str:
        """``satellite 2 'follower'`` (numbered from 1; the name if it has one)."""
        return f"satellite {i + 1}" + (f" {self.name!r}" if self.name else "")


#: The satellite keys the plant itself reads (every other key must be read by a component).
PLANT_SATELLITE_KEYS = frozenset({"name", "vehicle", "mass_kg", "inertia_kg_m2", "allow_nonphysical_inertia",
                                  "position_m", "velocity_m_s", "relative_orbit", "attitude_quat", "attitude_mrp",
                                  "angular_velocity_rad_s"})


class RecordingSpec(Strict):
    """What the engine records. ``variables`` None: everything; a list: only these
    (``position`` is always kept). For large N each (N, 3) variable costs 24·N bytes per record."""

    variables: list[str] | None = None

    @field_validator("variables")
    @classmethod
    def _known(cls, names):
        if names is None:
            return None
        from ..sim.result import known_variables
        known = known_variables()
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"unknown variable(s) {unknown}; known: {sorted(known)}")
        return names


class FlightSoftwareSpec(Strict):
    """``period_s`` unset: laws evaluated continuously inside the derivative (the papers'
    idealized case); set: sampled with zero-order hold at that period."""

    period_s: float | None = Field(None, gt=0)


def _ideal_sensors() -> list:
    return [lookup("sensor", "ideal").Spec(type="ideal")]


class Scenario(Strict):
    """A whole scenario file (see the module docstring for its component tables)."""

    name: str
    description: str = ""
    duration_s: float = Field(gt=0)
    seed: int = Field(0, ge=0, lt=2**63)
    n_satellites: int | None = Field(None, ge=1)
    record_interval_s: float = Field(1.0, gt=0)
    reference_frame: Literal["inertial", "lvlh", "earth_centred_inertial"] = "inertial"
    attitude_parameters: Literal["quaternion", "mrp"] = "quaternion"
    integrator: IntegratorSpec = IntegratorSpec()
    flight_software: FlightSoftwareSpec = FlightSoftwareSpec()
    orbit: OrbitSpec | None = None
    environment: EnvironmentSpec = EnvironmentSpec()
    design_model: DesignModelSpec = DesignModelSpec()
    sensors: list[component_union("sensor")] = Field(default_factory=_ideal_sensors)
    estimator: component_union("estimator") = Field(default_factory=lambda: lookup("estimator", "direct").Spec(
        type="direct"))
    network: component_union("network") | None = None
    guidance: component_union("guidance") | None = None
    controller: component_union("controller") = Field(default_factory=lambda: lookup("controller", "none").Spec(
        type="none"))
    shapers: list[component_union("shaper")] = Field(default_factory=list)
    actuators: component_union("actuator") = Field(default_factory=lambda: lookup("actuator", "ideal").Spec(
        type="ideal"))
    faults: list[component_union("fault")] = Field(default_factory=list)
    swarm: SwarmSpec | None = None
    satellite_defaults: dict = Field(default_factory=dict)
    satellites: list[SatelliteSpec] = Field(default_factory=list)
    recording: RecordingSpec = RecordingSpec()
    _folder: Path | None = PrivateAttr(default=None)

    @property
    def folder(self) -> Path | None:
        """The folder of the scenario file (where its ``FILE.py`` classes are); None for a built-in."""
        return self._folder

    @folder.setter
    def folder(self, value: Path | None) -> None:
        self._folder = value

    @model_validator(mode="before")
    @classmethod
    def _merge_defaults(cls, data):
        """Apply ``[satellite_defaults]`` under each ``[[satellites]]`` entry."""
        if isinstance(data, dict) and isinstance(data.get("satellite_defaults"), dict):
            defaults = data["satellite_defaults"]
            sats = data.get("satellites", [])
            if isinstance(sats, list):
                data = dict(data)
                data["satellites"] = [{**defaults, **s} if isinstance(s, dict) else s for s in sats]
        return data

    @model_validator(mode="after")
    def _satellite_warnings(self):
        for i, sat in enumerate(self.satellites):
            for message in sat._warnings:
                warnings.warn(f"{sat.label(i)} (satellites.{i + 1}): {message}", ScenarioWarning, stacklevel=2)
            sat._warnings = []
        names = [s.name for s in self.satellites if s.name]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"satellites: the name {dup[0]!r} is given to more than one satellite (names must be "
                             "unique: they name the satellites in outputs and messages)")
        return self

    @model_validator(mode="after")
    def _consistency(self):
        generated = self.swarm is not None
        if generated and self.satellites:
            raise ValueError("satellites: [swarm] generates the satellites; use [satellite_defaults], not "
                             "[[satellites]]")
        if not generated and not self.satellites:
            raise ValueError("satellites: at least one [[satellites]] entry is needed (or a [swarm] generator)")
        if not generated and self.n_satellites is not None and self.n_satellites != len(self.satellites):
            raise ValueError(f"n_satellites = {self.n_satellites} but {len(self.satellites)} "
                             "[[satellites]] entries are given")
        if generated and self.n_satellites is None:
            raise ValueError("n_satellites: the swarm generator needs a number of satellites")
        if self.reference_frame == "lvlh" and self.orbit is None:
            raise ValueError("orbit: an lvlh reference frame needs an [orbit] table")
        self._check_periods()
        return self

    @property
    def n(self) -> int:
        """The number of satellites."""
        return int(self.n_satellites) if self.swarm is not None else len(self.satellites)

    def _check_periods(self) -> None:
        step = self.integrator.step_s if self.integrator.method == "rk4" else None
        _divides(self.duration_s, self.record_interval_s, "record_interval_s", "duration_s")
        if step is not None:
            _divides(self.duration_s, step, "integrator.step_s", "duration_s")
            _divides(self.record_interval_s, step, "integrator.step_s", "record_interval_s")
        period = self.flight_software.period_s
        if period is not None:
            _divides(self.duration_s, period, "flight_software.period_s", "duration_s")
            if step is not None:
                _divides(period, step, "integrator.step_s", "flight_software.period_s")
            else:
                raise ValueError(f"integrator.method = {self.integrator.method!r}: sampled flight "
                                 "software (flight_software.period_s) needs method = 'rk4'")


def component_specs(scenario: Scenario):
    """(role, spec) of every component table of a scenario, in data-flow order."""
    yield from (("force", s) for s in scenario.environment.forces)
    yield from (("torque", s) for s in scenario.environment.torques)
    yield from (("sensor", s) for s in scenario.sensors)
    yield "estimator", scenario.estimator
    for role, spec in (("network", scenario.network), ("guidance", scenario.guidance)):
        if spec is not None:
            yield role, spec
    yield "controller", scenario.controller
    yield from (("shaper", s) for s in scenario.shapers)
    yield "actuator", scenario.actuators
    yield from (("fault", s) for s in scenario.faults)


def _divides(total: float, part: float, part_key: str, total_key: str) -> None:
    k = total / part
    if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
        raise ValueError(f"{part_key} = {part:g} s must divide {total_key} = {total:g} s into a "
                         f"whole number of intervals (got {k:.6g})")
