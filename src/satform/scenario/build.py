"""Turning a validated :class:`Scenario` into the model the engine runs, from its components.

Order (each step sees what the earlier ones made, through a :class:`BuildContext`):

1. the satellites: masses, inertias and initial states, from ``[[satellites]]`` (with vehicle
   files) or a generator (``[swarm]``), and the per-satellite values components read;
2. the reference frame (with its orbit) and the plant: force models, torque models, devices;
3. the flight software's design model (:mod:`satform.fsw.design`);
4. the flight-software stages in pipeline order: sensors, estimator, network, guidance,
   controller, shapers, actuators, faults;
5. the checks that nothing is left unread (a satellite key no component read) and that every
   stage gets the channels it needs;
6. the integrator and the :class:`Build` (static arrays, attributes, metrics, post-processing).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..actuators.thrusters import load_vehicle
from ..attitude import mrp_from_quat, quat_conjugate, quat_from_mrp, quat_rotate
from ..components.plugins import PythonSpec, build_python_component
from ..components.registry import Component, lookup
from ..dynamics.forces import ForceModel
from ..dynamics.plant import Plant, PlantState
from ..dynamics.torques import TorqueModel
from ..frames import MU_EARTH, R_EARTH, CircularOrbit, InertialFrame, LVLHFrame, orbit_from_launch_site
from ..fsw.actuators import Actuator
from ..fsw.controllers.base import Controller
from ..fsw.design import design_model
from ..fsw.faults import check_fault_conflicts
from ..fsw.guidance import Guidance, VirtualStructureGuidance
from ..fsw.pipeline import FlightSoftware
from ..fsw.sensors import Sensor
from ..fsw.shapers import CollisionAvoidanceShaper, Shaper
from ..sim.integrators import RK4, Stiff
from ..sim.model import FormationModel
from .schema import PLANT_SATELLITE_KEYS, SatelliteSpec, Scenario, ScenarioWarning, check_inertia

__all__ = ["Build", "BuildContext", "build", "make_orbit", "make_frame", "make_integrator", "deep_space_twin"]

_BASES = {"force": ForceModel, "torque": TorqueModel, "sensor": Sensor, "estimator": Component,
          "network": Component, "guidance": Guidance, "controller": Controller, "shaper": Shaper,
          "actuator": Actuator, "fault": Component}


@dataclass
class Build:
    """What :func:`build` makes of a scenario: the model, the integrator, the components (in
    data-flow order), static Dataset arrays and attributes, and the post-processing."""

    model: FormationModel
    integrator: RK4 | Stiff
    components: list = field(default_factory=list)
    static: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)
    postprocess: Callable | None = None  # (dataset) -> (dataset, extra metrics)
    metric_memory: dict = field(default_factory=dict)  # component key → key of the memory its metrics read
    names: list = field(default_factory=list)  # each satellite's name ("" where it has none)


@dataclass
class BuildContext:
    """What a component's ``build(spec, context)`` may use (arrays over N satellites)."""

    scenario: Scenario
    n: int
    masses: np.ndarray
    inertias: np.ndarray
    initial: PlantState
    frame: object
    orbit: CircularOrbit | None
    seed: int
    batch_seeds: list[int] | None
    period_s: float | None
    duration_s: float
    scenario_dir: Path | None
    values: dict[str, list]
    mu: float = MU_EARTH
    key: str = ""
    read: set = field(default_factory=set)
    design: object = None
    sensors: list = field(default_factory=list)
    network: object = None
    guidance: object = None
    actuator: object = None
    measurement_bounds: tuple[float, float] = (0.0, 0.0)
    _force_capacity: Callable | None = None
    _devices: dict = field(default_factory=dict)

    def per_satellite(self, name: str, *, default=None, required: bool = False, why: str = "") -> list:
        """The value of satellite key ``name`` for every satellite (``default`` where not given);
        records that the key is read. ``required``: every satellite must give it."""
        self.read.add(name)
        values = self.values.get(name, [None] * self.n)
        if required:
            for i, v in enumerate(values):
                if v is None:
                    raise ValueError(f"satellites.{i + 1}.{name}: missing ({why or 'required by ' + self.key})")
        return [default if v is None else v for v in values]

    @property
    def batched(self) -> bool:
        """Whether the build is of a batch of runs (seeds on a leading axis)."""
        return self.batch_seeds is not None

    @property
    def run_seeds(self) -> list[int]:
        """The scenario seed of each run: the batch's, or the one run's."""
        return self.batch_seeds if self.batch_seeds is not None else [self.seed]

    def force_capacity_N(self) -> float | None:
        """Per-axis force the actuators (or a saturation shaper) can hold (N), or None."""
        return None if self._force_capacity is None else self._force_capacity()

    def device_for(self, spec):
        """The plant device an actuator spec made (reaction wheels)."""
        return self._devices[id(spec)]


# ------------------------------------------------------------------ orbit and frame
def make_orbit(scenario: Scenario) -> CircularOrbit | None:
    o = scenario.orbit
    if o is None:
        return None
    if o.elliptic:
        from ..orbits.reference import KeplerOrbit
        return KeplerOrbit(o.semi_major_axis_m, o.eccentricity, np.radians(o.inclination_deg), np.radians(o.raan_deg),
                           np.radians(o.arg_perigee_deg), np.radians(o.true_anomaly_deg))
    radius = o.radius_m if o.radius_m is not None else R_EARTH + o.altitude_m
    inc = np.radians(o.inclination_deg)
    if o.launch_latitude_deg is not None:
        return orbit_from_launch_site(radius, inc, np.radians(o.launch_latitude_deg),
                                      np.radians(o.launch_longitude_deg), np.radians(o.greenwich_angle_deg))
    return CircularOrbit(radius, inc, np.radians(o.raan_deg), np.radians(o.arg_latitude_deg))


def _propagated(scenario: Scenario, orbit, masses: np.ndarray):
    """The chief of ``[orbit] propagated = true`` (under the scenario's j2, and its drag with
    ``chief_satellite``), or ``orbit``."""
    if scenario.orbit is not None and scenario.orbit.chief_satellite is not None and not scenario.orbit.propagated:
        raise ValueError("orbit.chief_satellite: read only with propagated = true (the chief the frame follows)")
    if scenario.orbit is None or not scenario.orbit.propagated:
        return orbit
    if scenario.reference_frame != "lvlh":
        raise ValueError("orbit.propagated: read with reference_frame = 'lvlh' (the frame that follows the chief)")
    if not any(getattr(f, "type", None) == "j2" for f in scenario.environment.forces):
        raise ValueError("orbit.propagated: the chief moves under the scenario's j2, and [[environment.forces]] "
                         "has none (without it the chief is the Keplerian reference point)")
    from ..frames import J2_EARTH
    from ..orbits.reference import PropagatedChief
    return PropagatedChief(orbit, scenario.duration_s, j2=J2_EARTH, r_e=R_EARTH,
                           drag=_chief_drag(scenario, masses))


def _chief_drag(scenario: Scenario, masses: np.ndarray):
    """The drag the propagated chief feels (satellite ``chief_satellite``'s), or None."""
    k = scenario.orbit.chief_satellite
    if k is None:
        return None
    if k > len(masses):
        raise ValueError(f"orbit.chief_satellite: satellite {k} is not among the satellites 1..{len(masses)}")
    drag = [f for f in scenario.environment.forces if getattr(f, "type", None) == "drag"]
    if not drag:
        raise ValueError("orbit.chief_satellite: the chief then feels the scenario's drag, and [[environment.forces]] "
                         "has none")
    from ..dynamics.drag import inertial_drag
    spec = drag[0]
    if spec.area_m2 is None:
        raise ValueError("orbit.chief_satellite: the chief's drag needs a fixed area (environment.forces drag "
                         "area_m2); with faces it depends on an attitude the chief's propagation does not have")
    pick = lambda v: float(np.broadcast_to(np.asarray(v, dtype=float), (len(masses),))[k - 1])  # noqa: E731
    return inertial_drag(spec, pick(spec.drag_coefficient) * pick(spec.area_m2) / float(masses[k - 1]))


def make_frame(scenario: Scenario, orbit: CircularOrbit | None, masses: np.ndarray | None = None):
    orbit = _propagated(scenario, orbit, np.zeros(0) if masses is None else masses)
    if scenario.reference_frame == "lvlh":
        return LVLHFrame(orbit)
    if scenario.reference_frame == "earth_centred_inertial":
        return InertialFrame(orbit, origin="earth")
    return InertialFrame(orbit)


# ------------------------------------------------------------------ satellites
def _mass_inertia(i: int, sat: SatelliteSpec, where: str) -> tuple[float, np.ndarray, float | None]:
    mass, inertia, diameter = sat.mass_kg, sat.inertia_kg_m2, None
    if sat.vehicle is not None:
        try:
            v = load_vehicle(sat.vehicle)
        except ValueError as err:
            raise ValueError(f"{where}.vehicle: {err}") from None
        mass = mass if mass is not None else v.mass_kg
        inertia = inertia if inertia is not None else v.inertia_kg_m2
        diameter = v.diameter_m
    if mass is None:
        raise ValueError(f"{where}.mass_kg: missing (give mass_kg or a vehicle)")
    if inertia is None:
        raise ValueError(f"{where}.inertia_kg_m2: missing (give inertia_kg_m2 or a vehicle)")
    # an inertia from the scenario was checked (and warned about) when it was validated; a vehicle file's not
    J = check_inertia(np.asarray(inertia, dtype=float), f"{where}.inertia_kg_m2", sat.allow_nonphysical_inertia,
                      warn=sat.inertia_kg_m2 is None)
    return float(mass), J, diameter


def _initial_quat(s: SatelliteSpec) -> np.ndarray:
    if s.attitude_mrp is not None:
        return quat_from_mrp(np.asarray(s.attitude_mrp))
    if s.attitude_quat is not None:
        return np.asarray(s.attitude_quat, dtype=float)
    return np.array([0.0, 0.0, 0.0, 1.0])


@dataclass
class _Satellites:
    masses: np.ndarray
    inertias: np.ndarray
    initial: PlantState  # quaternion attitude; ω relative to the reference frame
    values: dict[str, list]  # component keys given, per satellite
    given: list[set]  # per satellite, the component keys it sets
    diameters: list
    generator: object = None


_COMPONENT_KEYS = [k for k in SatelliteSpec.model_fields if k not in PLANT_SATELLITE_KEYS]


def _listed_satellites(scenario: Scenario) -> _Satellites:
    sats = scenario.satellites
    rows = [_mass_inertia(i, s, f"satellites.{i + 1}") for i, s in enumerate(sats)]
    masses, inertias, diameters = zip(*rows)
    pos = np.array([s.position_m if s.position_m is not None else [0.0, 0.0, 0.0] for s in sats], dtype=float)
    vel = np.array([s.velocity_m_s for s in sats], dtype=float)
    quat = np.array([_initial_quat(s) for s in sats])
    omega = np.array([s.angular_velocity_rad_s for s in sats], dtype=float)
    given = [s.model_fields_set & set(_COMPONENT_KEYS) for s in sats]
    values = {k: [getattr(s, k) if k in g else None for s, g in zip(sats, given)] for k in _COMPONENT_KEYS}
    return _Satellites(np.array(masses), np.array(inertias), PlantState(pos, vel, quat, omega), values, given,
                       list(diameters))


def _generated_satellites(scenario: Scenario) -> _Satellites:
    from pydantic import ValidationError

    from ..generators import SwarmGenerator
    try:
        sat = SatelliteSpec.model_validate(scenario.satellite_defaults)
    except ValidationError as err:
        e = err.errors()[0]
        where = ".".join(str(x) for x in e["loc"])
        raise ValueError(f"satellite_defaults.{where}: {e['msg'].removeprefix('Value error, ')}") from None
    for message in sat._warnings:
        warnings.warn(f"satellite_defaults: {message}", ScenarioWarning)
    n = scenario.n
    mass, J, diameter = _mass_inertia(0, sat, "satellite_defaults")
    gen = SwarmGenerator.generate(scenario.swarm, n, scenario.seed, diameter)
    gen.key = "swarm"
    generated = gen.satellite_values()
    quat = _initial_quat(sat)
    tile = lambda v: np.tile(np.asarray(v, dtype=float), (n, 1))  # noqa: E731
    initial = PlantState(generated["position_m"].copy(), tile(sat.velocity_m_s), tile(quat),
                         tile(sat.angular_velocity_rad_s))
    given_keys = sat.model_fields_set & set(_COMPONENT_KEYS)
    values = {k: [getattr(sat, k)] * n if k in given_keys else [None] * n for k in _COMPONENT_KEYS}
    values["offset_m"] = list(generated["offset_m"])
    return _Satellites(np.full(n, mass), np.broadcast_to(J, (n, 3, 3)).copy(), initial, values,
                       [given_keys] * n, [diameter] * n, gen)


def _check_start(scenario: Scenario, sats: _Satellites, frame) -> None:
    """Starts that cannot be right: inside the Earth (Earth-centred frame), or two satellites closer
    than their contact distance (a warning naming the pair)."""
    pos = sats.initial.position
    if frame.has_earth:
        r = np.linalg.norm(frame.earth_position(0.0, pos), axis=-1)
        for i in np.flatnonzero(r <= R_EARTH):
            raise ValueError(f"satellites.{i + 1}.position_m: {r[i] / 1e3:.1f} km from the Earth's centre, inside the "
                             f"Earth ({_POSITIONS_FROM[_frame_name(frame)]})")
    diameters = sats.diameters
    if sats.generator is not None or len(pos) < 2 or not all(d is not None for d in diameters):
        return  # a generator keeps its own spacing; no contact distance without the vehicles' sizes
    from ..control.collision import pairwise_min_distance
    d, pair = pairwise_min_distance(pos[None])
    i, j = (int(k) for k in pair[0])
    contact = 0.5 * (diameters[i] + diameters[j])
    if d[0] < contact:
        label = lambda k: _label(scenario, k)  # noqa: E731
        warnings.warn(f"{label(i)} and {label(j)} start {d[0]:.3g} m apart, closer than their contact distance "
                      f"({contact:.3g} m)", ScenarioWarning)


_POSITIONS_FROM = {
    "earth_centred_inertial": "in the earth_centred_inertial frame positions are from the Earth's centre",
    "lvlh": "in the lvlh frame positions are from the reference point, axis 3 toward the Earth's centre",
    "inertial": "in the inertial frame positions are from the reference point of the orbit",
}


def _frame_name(frame) -> str:
    if getattr(frame, "origin", None) == "earth":
        return "earth_centred_inertial"
    return "lvlh" if frame.rotating else "inertial"


def _check_motion(scenario: Scenario, sats: _Satellites, plant: Plant, fsw: FlightSoftware) -> None:
    """What makes a translation meaningless: a rotating or Earth-centred frame with no central
    gravity (refused), and two satellites starting at one point when anything moves them (warned)."""
    controller = fsw.controller
    moved = (bool(plant.forces) or bool(np.any(sats.initial.velocity != 0.0))
             or ("force" in getattr(controller, "commands", ()) and "force" in getattr(fsw.actuator, "delivers", ())))
    if not moved:
        return  # an attitude-only run: where the satellites sit does not matter
    central = [f for f in plant.forces if not getattr(f, "perturbation", True)]
    name = _frame_name(plant.frame)
    if name in ("lvlh", "earth_centred_inertial") and not central:
        given = ", ".join(repr(getattr(f, "type_name", type(f).__name__)) for f in plant.forces) or "none"
        raise ValueError(f"environment.forces: the {name} frame needs central gravity, a 'two_body' or 'cw' force "
                         f"(given: {given}); without it the satellites "
                         + ("feel only the frame's apparent forces (Coriolis, centrifugal) and drift off"
                            if name == "lvlh" else "feel no force and fly in straight lines")
                         + "; 'j2', 'drag' and 'constant' are perturbations added to it (a Python force model "
                           "that is central gravity says so with perturbation = False)")
    if sats.generator is not None or len(sats.initial.position) < 2:
        return
    from ..control.collision import pairwise_min_distance
    d, pair = pairwise_min_distance(sats.initial.position[None])
    if d[0] == 0.0:
        i, j = (int(k) for k in pair[0])
        warnings.warn(f"{_label(scenario, i)} and {_label(scenario, j)} start at the same position "
                      f"{sats.initial.position[i].tolist()} m (a copied line?)", ScenarioWarning)


def _label(scenario: Scenario, i: int) -> str:
    return scenario.satellites[i].label(i) if i < len(scenario.satellites) else f"satellite {i + 1}"


# ------------------------------------------------------------------ components
def _build_component(spec, role: str, context: BuildContext, key: str):
    context.key = key
    if isinstance(spec, PythonSpec):
        component = build_python_component(spec, role, _BASES[role], context, key)
    else:
        cls = lookup(role, spec.type)
        if context.period_s is None and not getattr(cls, "continuous_ok", True):
            raise ValueError(f"flight_software.period_s: missing, and {key} type {spec.type!r} runs in sampled "
                             "flight software only (set a period)")
        if role == "controller":  # before building: a controller reads its guidance as it is built
            _check_guidance(cls, context.guidance, f"controller type {spec.type!r}")
        component = cls.build(spec, context)
    component.key = key
    return component


def _build_list(specs: list, role: str, context: BuildContext, key: str) -> list:
    return [_build_component(s, role, context, f"{key}.{i + 1}") for i, s in enumerate(specs)]


def _wheel_devices(scenario: Scenario, context: BuildContext) -> list:
    spec = scenario.actuators
    if getattr(spec, "type", None) != "reaction_wheels":
        return []
    from ..fsw.actuators import ReactionWheelActuator
    device = ReactionWheelActuator.make_device(spec, context.n)
    context._devices[id(spec)] = device
    return [device]


def _check_read(sats: _Satellites, context: BuildContext, components: list) -> None:
    """Refuse a satellite key that no component of the scenario read."""
    readers: dict[str, list[str]] = {}
    from ..components.registry import registered
    for cls in registered():
        for k in cls.satellite_keys:
            readers.setdefault(k, []).append(f"{cls.role} {cls.type_name!r}")
    for i, keys in enumerate(sats.given):
        for k in sorted(keys - context.read):
            who = ", ".join(readers.get(k, [])) or "no component"
            where = "satellite_defaults" if sats.generator is not None else f"satellites.{i + 1}"
            raise ValueError(f"{where}.{k}: not read by any component of this scenario (it is read by {who})")


def _check_tables_read(scenario: Scenario, plant: Plant, fsw: FlightSoftware) -> None:
    """Refuse ``[orbit]``, ``flight_software.period_s`` and ``[design_model]`` where nothing reads them."""
    from ..fsw.controllers.base import NoControl
    from ..fsw.sensors import IdealSensor
    if scenario.orbit is not None:
        if scenario.reference_frame == "earth_centred_inertial":
            raise ValueError("orbit: not read by the earth_centred_inertial frame (positions are from the Earth's "
                             "centre and nothing follows a reference orbit); remove [orbit]")
        users = [c for c in plant.components if getattr(c, "needs_earth", False) or getattr(c, "user_module", False)]
        if scenario.reference_frame == "inertial" and not users:
            raise ValueError("orbit: not read by any component of this scenario (no force or torque model uses the "
                             "Earth's position); remove [orbit] or add the model that needs it")
    inert = (type(fsw.controller) is NoControl and fsw.guidance is None and not fsw.shapers and not fsw.faults
             and all(type(s) is IdealSensor for s in fsw.sensors))
    if inert and scenario.flight_software.period_s is not None:
        raise ValueError("flight_software.period_s: not read: this scenario's flight software does nothing "
                         "(controller type 'none', ideal sensors); remove it")
    if inert and scenario.design_model.model_fields_set:
        raise ValueError("design_model: not read: no component of the flight software uses a model "
                         "(controller type 'none'); remove [design_model]")


def _check_channels(fsw: FlightSoftware, estimator) -> None:
    have = getattr(estimator, "available", None)
    if have is None:
        return
    for c in fsw.components:
        for channel in getattr(c, "needs", ()):
            if channel not in have:
                raise ValueError(f"{c.describe()}: needs the navigation channel {channel!r}, which no sensor "
                                 f"measures (sensors give {sorted(have) or 'nothing'})")


def _check_guidance(controller, guidance, who: str | None = None) -> None:
    """``controller``: a controller or its class (then ``who`` names it)."""
    wanted = getattr(controller, "needs_guidance", ())
    if not wanted:
        return
    have = None if guidance is None else guidance.type_name
    if have not in wanted:
        given = "has no [guidance] table" if have is None else f"has [guidance] type {have!r}"
        raise ValueError(f"{who or controller.describe()}: follows a guidance of type "
                         f"{' or '.join(map(repr, wanted))}; the scenario {given}")


def _flight_software(scenario: Scenario, context: BuildContext) -> FlightSoftware:
    sensors = _build_list(scenario.sensors, "sensor", context, "sensors")
    context.sensors = sensors
    context.measurement_bounds = tuple(max(s.bounds[k] for s in sensors) for k in (0, 1))
    estimator = _build_component(scenario.estimator, "estimator", context, "estimator")
    if scenario.network is not None:
        context.network = _build_component(scenario.network, "network", context, "network")
    if scenario.guidance is not None:
        context.guidance = _build_component(scenario.guidance, "guidance", context, "guidance")
    controller = _build_component(scenario.controller, "controller", context, "controller")
    # the actuators first (collision-avoidance priority asks for their capacity), then the shapers
    actuator = _build_component(scenario.actuators, "actuator", context, "actuators")
    saturation = [s for s in scenario.shapers if getattr(s, "type", None) == "saturation" and s.force_N]
    context._force_capacity = lambda: actuator.force_capacity_N() or (saturation[0].force_N if saturation else None)
    context.actuator = actuator
    shapers = _build_list(scenario.shapers, "shaper", context, "shapers")
    faults = _build_list(scenario.faults, "fault", context, "faults")
    check_fault_conflicts(faults)
    for stage in (actuator, context.network):
        if hasattr(stage, "attach_faults"):
            stage.attach_faults(faults)
    fsw = FlightSoftware(sensors=sensors, estimator=estimator, guidance=context.guidance, controller=controller,
                         shapers=shapers, actuator=actuator, faults=faults, network=context.network,
                         period_s=scenario.flight_software.period_s)
    _check_channels(fsw, estimator)
    _check_guidance(controller, context.guidance)
    lost = [c for c in getattr(controller, "commands", ()) if c not in getattr(actuator, "delivers", ("force", "torque"))]
    if lost:
        raise ValueError(f"actuators type {actuator.type_name!r}: delivers no {' or '.join(lost)}, which "
                         f"{controller.describe()} commands (it would be dropped); give actuators that deliver it")
    if "attitude" in getattr(actuator, "delivers", ()) and "attitude" not in getattr(controller, "commands", ()):
        raise ValueError(f"actuators type {actuator.type_name!r}: holds the attitude a controller commands, and "
                         f"{controller.describe()} commands none")
    if context.network is not None and not getattr(controller, "uses_network", False):
        raise ValueError(f"network: not read by {controller.describe()} (no component of this scenario shares "
                         "messages over it)")
    return fsw


def make_integrator(scenario: Scenario) -> RK4 | Stiff:
    spec = scenario.integrator
    if spec.method == "rk4":
        return RK4(step_s=spec.step_s, compiled=spec.compiled)
    return Stiff(method=_SCIPY_METHOD[spec.method], rtol=spec.rtol, atol=spec.atol,
                 max_step_s=spec.max_step_s or float("inf"), compiled=spec.compiled)


#: scipy.integrate.solve_ivp's spelling of each stiff method of the scenario schema
_SCIPY_METHOD = {"lsoda": "LSODA", "bdf": "BDF", "radau": "Radau"}


def _attitude_parameters(scenario: Scenario) -> str:
    if scenario.attitude_parameters == "mrp" and scenario.integrator.method != "rk4":
        warnings.warn("attitude_parameters: a stiff integrator keeps quaternions (an MRP shadow "
                      "switch is a jump it cannot step over); using quaternions", ScenarioWarning)
        return "quaternion"
    return scenario.attitude_parameters


def inertial_body_rate(frame_rate: np.ndarray | None, initial: PlantState) -> np.ndarray:
    """Scenario files give ω relative to the reference frame; the state keeps ω_BI (body axes):
    ``ω_BI = ω_BO + [T]^{BO} ω_OI``."""
    if frame_rate is None:
        return initial.angular_velocity
    q = initial.attitude
    return initial.angular_velocity + quat_rotate(quat_conjugate(q), np.broadcast_to(frame_rate, initial.angular_velocity.shape))


def _initial_positions(scenario: Scenario, sats: _Satellites, context: BuildContext) -> None:
    """Satellites that give ``initial_offset_m`` start at that place in the initial virtual structure."""
    offsets = sats.values.get("initial_offset_m", [])
    if not any(o is not None for o in offsets) or getattr(scenario.guidance, "type", None) != "virtual_structure":
        return
    context.read.add("initial_offset_m")
    for i, (s, o) in enumerate(zip(scenario.satellites, offsets)):
        if o is not None and s.position_m is not None:
            raise ValueError(f"satellites.{i + 1}: give position_m or initial_offset_m, not both")
    for i, p in enumerate(VirtualStructureGuidance.initial_positions(scenario.guidance, offsets)):
        if p is not None:
            sats.initial.position[i] = p


def _relative_orbit_starts(scenario: Scenario, sats: _Satellites, frame) -> None:
    """Satellites that give ``relative_orbit`` start on that orbit relative to the reference
    (its osculating state at t = 0), in the LVLH frame."""
    listed = scenario.satellites if scenario.swarm is None else []
    wanted = [(i, s) for i, s in enumerate(listed) if s.relative_orbit is not None]
    if not wanted:
        return
    if scenario.reference_frame != "lvlh" or scenario.orbit is None:
        raise ValueError(f"satellites.{wanted[0][0] + 1}.relative_orbit: read with reference_frame = 'lvlh' and an "
                         "[orbit] (the orbit it is relative to)")
    from ..orbits import ROE, cartesian_to_elements, deputy_state, elements_from_roe, elements_to_cartesian
    from ..orbits import osculating_to_mean
    from ..orbits.design import relative_orbit_roe
    from ..orbits.analysis import inertial_to_frame
    start = getattr(frame.orbit, "start", frame.orbit)  # a propagated chief starts on its [orbit]
    r_c, v_c = start.inertial_state(0.0)
    chief = cartesian_to_elements(r_c, v_c, frame.orbit.mu)
    has_j2 = any(getattr(f, "type", None) == "j2" for f in scenario.environment.forces)
    for i, s in wanted:
        key, ro = f"satellites.{i + 1}", s.relative_orbit
        clash = sorted(s.model_fields_set & {"position_m", "velocity_m_s"})
        if clash:
            raise ValueError(f"{key}.{clash[0]}: give it or relative_orbit, not both")
        if ro.j2_invariant and not has_j2:
            raise ValueError(f"{key}.relative_orbit.j2_invariant: the scenario has no j2 force to be invariant to")
        # j2-invariant: mean ROE, so sized over the chief's mean a (as a controller's targets are)
        roe = ROE(*relative_orbit_roe(ro, osculating_to_mean(chief) if ro.j2_invariant else chief))
        try:
            if ro.j2_invariant:  # mean ROE, through the mean elements
                r, v, _ = deputy_state(chief, roe, mu=frame.orbit.mu)
            else:  # osculating ROE, the exact map
                r, v = elements_to_cartesian(elements_from_roe(chief, roe), frame.orbit.mu)
        except ValueError as err:
            raise ValueError(f"{key}.relative_orbit: {err}") from None
        sats.initial.position[i], sats.initial.velocity[i] = inertial_to_frame(frame, 0.0, r, v)


def _check_chief_start(scenario: Scenario, sats: _Satellites) -> None:
    """The propagated chief's satellite (``orbit.chief_satellite``) starts where the frame does."""
    k = None if scenario.orbit is None else scenario.orbit.chief_satellite
    if k is None or k > len(sats.masses):
        return
    p, v = sats.initial.position[..., k - 1, :], sats.initial.velocity[..., k - 1, :]
    if np.abs(p).max() > 1e-9 or np.abs(v).max() > 1e-12:
        raise ValueError(f"orbit.chief_satellite: satellite {k} is the chief the frame follows, so it starts at the "
                         f"frame's origin at rest; it starts at {np.round(p, 6).tolist()} m, "
                         f"{np.round(v, 9).tolist()} m/s")


def build(scenario: Scenario, batch_seeds: list[int] | None = None, scenario_dir: Path | None = None) -> Build:
    """Build the model of a scenario from its components.

    ``batch_seeds``: one scenario seed per run of a batch (each run then has the noise and
    disturbances it has when run alone; every component must be batchable);
    ``scenario_dir``: the folder a user's ``FILE.py`` classes are found relative to.
    """
    sats = _generated_satellites(scenario) if scenario.swarm is not None else _listed_satellites(scenario)
    orbit = make_orbit(scenario)
    frame = make_frame(scenario, orbit, sats.masses)
    n = len(sats.masses)
    context = BuildContext(scenario=scenario, n=n, masses=sats.masses, inertias=sats.inertias, initial=sats.initial,
                           frame=frame, orbit=orbit, seed=scenario.seed, batch_seeds=batch_seeds,
                           period_s=scenario.flight_software.period_s, duration_s=scenario.duration_s,
                           scenario_dir=scenario_dir, values=sats.values,
                           mu=orbit.mu if orbit is not None else MU_EARTH)
    _initial_positions(scenario, sats, context)
    _relative_orbit_starts(scenario, sats, frame)
    _check_chief_start(scenario, sats)
    _check_start(scenario, sats, frame)
    if scenario.swarm is not None:
        context.read.update({"offset_m"})
    forces = _build_list(scenario.environment.forces, "force", context, "environment.forces")
    torques = _build_list(scenario.environment.torques, "torque", context, "environment.torques")
    devices = _wheel_devices(scenario, context)
    body_inertia = sats.inertias - sum(d.spin_inertia_matrix() for d in devices) if devices else sats.inertias
    plant = Plant(sats.masses, body_inertia, frame=frame, forces=forces, torques=torques, devices=devices,
                  attitude_parameters=_attitude_parameters(scenario))
    truth_for_design = Plant(sats.masses, sats.inertias, frame=frame, forces=forces)
    context.design = design_model(scenario.design_model, truth_for_design)
    fsw = _flight_software(scenario, context)
    if "attitude" in getattr(fsw.actuator, "delivers", ()) and (torques or devices):
        raise ValueError("environment.torques: not read with actuators type 'attitude_hold' (the attitude is held "
                         "kinematically, not integrated: no torque turns it)")
    _check_read(sats, context, fsw.components)
    _check_tables_read(scenario, plant, fsw)
    _check_motion(scenario, sats, plant, fsw)
    initial = _plant_initial_state(plant, sats.initial, devices, batch_seeds)
    model = FormationModel(plant, fsw, initial, record_variables=scenario.recording.variables)
    components = ([sats.generator] if sats.generator is not None else []) + list(plant.components) + list(fsw.components)
    b = Build(model, make_integrator(scenario), components)
    b.names = [s.name or "" for s in scenario.satellites] if scenario.satellites else [""] * n
    _describe(b, scenario, sats, fsw)
    return b


def _plant_initial_state(plant: Plant, initial: PlantState, devices: list, batch_seeds) -> PlantState:
    w = inertial_body_rate(plant.frame_rate_at(0.0), initial)
    state = initial._replace(angular_velocity=w)
    if devices:
        state = state._replace(devices={d.block: d.initial_momentum(w) for d in devices})
    if plant.attitude_parameters == "mrp":
        state = state._replace(attitude=mrp_from_quat(state.attitude))
    if batch_seeds is not None:
        B = len(batch_seeds)
        grow = lambda v: np.broadcast_to(v, (B,) + v.shape).copy()  # noqa: E731
        state = PlantState(*(grow(v) for v in state.core()), {k: grow(v) for k, v in state.devices.items()})
    return state


def _describe(b: Build, scenario: Scenario, sats: _Satellites, fsw: FlightSoftware) -> None:
    """Static arrays, attributes and post-processing from the components."""
    b.static = {"mass": sats.masses, "inertia": sats.inertias}
    attrs: dict = {"control_period_s": scenario.flight_software.period_s or 0.0}
    for c in b.components:
        b.static.update(c.static() if hasattr(c, "static") else {})
        attrs.update(c.attrs() if hasattr(c, "attrs") else {})
    attrs["components"] = {c.key or c.role: getattr(c, "user_class", None) or c.type_name for c in b.components}
    if all(d is not None for d in sats.diameters) and "contact_distance_m" not in attrs:
        attrs["contact_distance_m"] = float(max(sats.diameters))
    rows = []
    for c in b.components:
        rows += c.paper_rows(scenario, fsw) if hasattr(c, "paper_rows") else []
    if rows:
        attrs["paper_comparison"] = rows
    b.attrs = attrs
    ca = [c for c in fsw.shapers if isinstance(c, CollisionAvoidanceShaper)]
    if sats.generator is not None:
        b.metric_memory[sats.generator.key] = ca[0].key if ca else None
    guidance = fsw.guidance
    if isinstance(guidance, VirtualStructureGuidance) and guidance.compare_deep_space and scenario.reference_frame == "lvlh":
        b.postprocess = lambda ds: add_deep_space_twin(scenario, ds)
    if scenario.swarm is None and any(s.relative_orbit is not None for s in scenario.satellites):
        b.postprocess = _relative_orbit_postprocess(scenario, b.model.plant.frame, b.postprocess)


def _relative_orbit_postprocess(scenario: Scenario, frame, before):
    """A formation started from relative orbit elements reports its mean along-track drift."""
    from ..orbits.analysis import relative_orbit_metrics
    j2_on = any(getattr(f, "type", None) == "j2" for f in scenario.environment.forces)

    def post(ds):
        ds, extra = before(ds) if before is not None else (ds, {})
        ds, metrics = relative_orbit_metrics(ds, frame, j2_on=j2_on, mu=frame.orbit.mu)
        return ds, {**extra, **metrics}
    return post


# ------------------------------------------------------------------ seed A's deep-space twin
def deep_space_twin(scenario: Scenario) -> Scenario:
    """The same mission with a fixed reference and no gravity (seed A stage 1)."""
    guidance = scenario.guidance.model_copy(update={"compare_deep_space": False})
    return scenario.model_copy(update={"reference_frame": "inertial", "orbit": None, "guidance": guidance,
                                       "environment": scenario.environment.model_copy(update={"forces": [],
                                                                                              "torques": []})})


def add_deep_space_twin(scenario: Scenario, ds):
    """Fly the deep-space twin, store its paths beside this run's and measure the difference."""
    from ..simulate import simulate

    twin = simulate(deep_space_twin(scenario)).dataset
    ds = ds.copy()
    ds["deep_space_position"] = twin.position.assign_attrs(long_name="position in the deep-space twin run")
    ds["deep_space_attitude"] = twin.attitude.assign_attrs(long_name="attitude in the deep-space twin run")
    dev = np.linalg.norm(ds.position.values - twin.position.values, axis=-1)
    k = np.unravel_index(np.argmax(dev), dev.shape)
    return ds, {"max_deviation_from_deep_space_m": float(dev.max()),
                "max_deviation_time_s": float(ds.time.values[k[0]]), "max_deviation_sat": int(k[1]) + 1}
