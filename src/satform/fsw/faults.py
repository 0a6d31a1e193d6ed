"""Fault components: wrappers of what the actuators deliver, declared with start and end times.

``sensor_fault`` — sensor ``sensor`` (its ``[[sensors]]`` entry) of one satellite jumps by a
``bias``, freezes or drops its output over a window; the estimator and the laws get what the
faulty sensor gives.

``satellite_loss`` — a satellite dead from ``start_s``: no actuation, and over a ``links``
network no messages either way.

``thruster_stuck`` — between ``start_s`` and ``end_s`` (default: the end of the run) thruster
``thruster`` (numbered from 1, as the ``thruster`` coordinate) of satellite ``satellite`` is
stuck ``off`` (it never fires) or ``open`` (it fires at full thrust all the time). It acts
through the ``thrusters`` actuator, cycle by cycle: the fault holds in every control cycle that
starts inside its window. The flight software does not know of it unless the thrusters'
``fault_detection`` finds it (:mod:`satform.fsw.thruster_fdir`).

``actuator_outage`` — between ``start_s`` and ``end_s`` satellite ``satellite``'s actuators
deliver only ``force_scale`` of their force and ``torque_scale`` of their torque (0: dead, the
default for the force; a reaction wheel's motor torque scales with ``torque_scale``). It wraps
whatever actuators the scenario has (ideal, thrusters, wheels), continuous or sampled, so a
fault applies to every scenario alike; the stiff integrators restart at its switching times.
"""

from __future__ import annotations

import warnings
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..components.registry import Component, register
from ..components.spec import ScenarioWarning, Strict
from .signals import Output

__all__ = ["ActuatorOutageSpec", "ActuatorOutage", "ThrusterStuckSpec", "ThrusterStuck", "SensorFaultSpec",
           "SensorFault", "SatelliteLossSpec", "SatelliteLoss"]


class FaultWindowSpec(Strict):
    """Satellite ``satellite`` (numbered from 1), over [start_s, end_s) (end_s omitted: to the end
    of the run)."""

    satellite: int = Field(ge=1)
    start_s: float = Field(ge=0)
    end_s: float | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _order(self):
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s = {self.end_s:g} must be after start_s = {self.start_s:g}")
        return self


PLANT = frozenset({"plant"})


class WindowFault(Component):
    """A fault of one satellite over a window: ``active(t)``, its breakpoints, and (unless it
    scales the actuators) no scaling of their output."""

    role: ClassVar[str] = "fault"

    def __init__(self, n: int, satellite: int, start_s: float, end_s: float):
        self.n, self.index = n, satellite - 1
        self.start_s, self.end_s = float(start_s), float(end_s)

    @staticmethod
    def window(spec: FaultWindowSpec, context) -> dict:
        """The checked (n, satellite, start_s, end_s) of a spec; a start after the end of a
        (shortened) run is said, not refused: campaigns and tests shorten runs with faults."""
        if spec.satellite > context.n:
            raise ValueError(f"{context.key}.satellite: satellite {spec.satellite} does not exist (N = {context.n})")
        if spec.start_s >= context.duration_s:
            warnings.warn(f"{context.key}: starts at {spec.start_s:g} s, after the end of the run (duration_s = "
                          f"{context.duration_s:g} s): it does not happen", ScenarioWarning)
        end = np.inf if spec.end_s is None else spec.end_s  # omitted: for ever (the final record included)
        return {"n": context.n, "satellite": spec.satellite, "start_s": spec.start_s, "end_s": max(end, spec.start_s)}

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s

    def scales(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(self.n), np.ones(self.n)

    def modify(self, t: float, out: Output) -> Output:
        return out

    def breakpoints(self) -> list[float]:
        return [t for t in (self.start_s, self.end_s) if np.isfinite(t)]


class ActuatorOutageSpec(FaultWindowSpec):
    """Satellite ``satellite`` (numbered from 1) delivers ``force_scale`` / ``torque_scale`` of its
    actuators' output over [start_s, end_s)."""

    type: Literal["actuator_outage"]
    end_s: float = Field(gt=0)  # type: ignore[assignment]  (required here, as in 0.1)
    force_scale: float = Field(0.0, ge=0, le=1)
    torque_scale: float = Field(1.0, ge=0, le=1)


@register
class ActuatorOutage(WindowFault):
    """Scales one satellite's delivered force and torque during a window."""

    type_name: ClassVar[str] = "actuator_outage"
    compiled: ClassVar[frozenset[str]] = PLANT  # its effect is constant between its breakpoints
    Spec: ClassVar[type] = ActuatorOutageSpec
    continuous_ok: ClassVar[bool] = True
    batchable: ClassVar[bool] = True

    def __init__(self, n: int, satellite: int, start_s: float, end_s: float, force_scale: float, torque_scale: float):
        super().__init__(n, satellite, start_s, end_s)
        self.force_scale, self.torque_scale = float(force_scale), float(torque_scale)

    @classmethod
    def build(cls, spec: ActuatorOutageSpec, context) -> "ActuatorOutage":
        window = cls.window(spec, context)
        if spec.force_scale == 1.0 and spec.torque_scale == 1.0:
            raise ValueError(f"{context.key}: force_scale = torque_scale = 1 leaves the actuators whole: this fault "
                             "changes nothing (give a scale below 1)")
        return cls(**window, force_scale=spec.force_scale, torque_scale=spec.torque_scale)

    def scales(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The fractions (force (N,), torque (N,)) this fault leaves of each satellite's output at t."""
        force, torque = np.ones(self.n), np.ones(self.n)
        if self.active(t):
            force[self.index], torque[self.index] = self.force_scale, self.torque_scale
        return force, torque

    def _scale(self, value: np.ndarray | None, factor: float) -> np.ndarray | None:
        if value is None or factor == 1.0:
            return value
        scale = np.ones(self.n)
        scale[self.index] = factor
        return value * scale[:, None]

    def modify(self, t: float, out: Output) -> Output:
        if not self.active(t):
            return out
        inputs = out.device_inputs
        if inputs:
            inputs = {k: self._scale(v, self.torque_scale) for k, v in inputs.items()}
        return Output(force_body=self._scale(out.force_body, self.force_scale),
                      force_ref=self._scale(out.force_ref, self.force_scale),
                      torque=self._scale(out.torque, self.torque_scale), device_inputs=inputs,
                      attitude=out.attitude)  # a held attitude stays held


class ThrusterStuckSpec(FaultWindowSpec):
    """Thruster ``thruster`` of satellite ``satellite`` (both from 1) stuck ``off`` or ``open``
    over [start_s, end_s) (end_s omitted: to the end of the run)."""

    type: Literal["thruster_stuck"]
    thruster: int = Field(ge=1)
    mode: Literal["off", "open"]


@register
class ThrusterStuck(WindowFault):
    """One thruster stuck off or open during a window (applied by the thrusters actuator)."""

    type_name: ClassVar[str] = "thruster_stuck"
    compiled: ClassVar[frozenset[str]] = PLANT  # its effect is constant between its breakpoints
    Spec: ClassVar[type] = ThrusterStuckSpec
    continuous_ok: ClassVar[bool] = False

    def __init__(self, n: int, n_thrusters: int, satellite: int, thruster: int, mode: str, start_s: float,
                 end_s: float):
        super().__init__(n, satellite, start_s, end_s)
        self.k, self.thruster, self.mode = n_thrusters, thruster - 1, mode

    @classmethod
    def build(cls, spec: ThrusterStuckSpec, context) -> "ThrusterStuck":
        from .actuators import Thrusters
        actuator = context.actuator
        if not isinstance(actuator, Thrusters):
            raise ValueError(f"{context.key}: the scenario's actuators are type {actuator.type_name!r}, which has no "
                             "thrusters (a thruster_stuck fault needs [actuators] type = \"thrusters\")")
        k = actuator.thrusters.n_thrusters
        if spec.thruster > k:
            raise ValueError(f"{context.key}.thruster: thruster {spec.thruster} does not exist (the layout has {k}, "
                             "numbered from 1)")
        return cls(n_thrusters=k, thruster=spec.thruster, mode=spec.mode, **cls.window(spec, context))

    def thruster_masks(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(stuck off, stuck open), each (N, K) booleans, in the cycle starting at t."""
        off, stuck_open = np.zeros((self.n, self.k), bool), np.zeros((self.n, self.k), bool)
        if self.active(t):
            (off if self.mode == "off" else stuck_open)[self.index, self.thruster] = True
        return off, stuck_open  # it acts through the thrusters, not by scaling their output


# ------------------------------------------------------------------ sensor faults
class SensorFaultSpec(FaultWindowSpec):
    """Sensor ``sensor`` (its entry in ``[[sensors]]``, from 1) of satellite ``satellite`` goes
    wrong over [start_s, end_s): ``bias_jump`` adds ``bias`` to its output (rad/s for a rate,
    a rotation vector in rad for an attitude), ``frozen`` repeats the output it had at start_s,
    ``dropped`` gives nothing new (the last output held, marked not valid)."""

    type: Literal["sensor_fault"]
    sensor: int = Field(ge=1)
    mode: Literal["bias_jump", "frozen", "dropped"]
    bias: list[float] | None = None

    @model_validator(mode="after")
    def _consistent(self):
        if (self.mode == "bias_jump") != (self.bias is not None):
            raise ValueError("bias: give it with mode = \"bias_jump\" (and only then)")
        if self.bias is not None and (len(self.bias) != 3 or not any(self.bias)):
            raise ValueError("bias: three components, not all zero (a zero jump changes nothing)")
        return self


@register
class SensorFault(WindowFault):
    """A bias jump, a frozen output or a dropped output of one satellite's sensor."""

    type_name: ClassVar[str] = "sensor_fault"
    compiled: ClassVar[frozenset[str]] = PLANT  # its effect is constant between its breakpoints
    Spec: ClassVar[type] = SensorFaultSpec
    continuous_ok: ClassVar[bool] = False

    def __init__(self, n: int, sensor_key: str, satellite: int, mode: str, start_s: float, end_s: float, bias):
        super().__init__(n, satellite, start_s, end_s)
        self.sensor_key, self.mode = sensor_key, mode
        self.bias = None if bias is None else np.asarray(bias, dtype=float)

    @classmethod
    def build(cls, spec: SensorFaultSpec, context) -> "SensorFault":
        if spec.sensor > len(context.sensors):
            raise ValueError(f"{context.key}.sensor: sensor {spec.sensor} does not exist (the scenario has "
                             f"{len(context.sensors)} [[sensors]], numbered from 1)")
        window = cls.window(spec, context)
        sensor = context.sensors[spec.sensor - 1]
        if sensor.type_name == "ideal":
            raise ValueError(f"{context.key}.sensor: sensors.{spec.sensor} is the ideal sensor (the papers' exact "
                             "states); fault a sensor model (gyro, star_tracker, attitude_rate)")
        every = getattr(sensor, "every", 1) * context.period_s  # the sensor's sample period (s)
        first = np.ceil(window["start_s"] / every - 1e-9) * every
        if first >= min(window["end_s"], context.duration_s) - 1e-9 and window["start_s"] < context.duration_s:
            raise ValueError(f"{context.key}: no sample of sensors.{spec.sensor} (every {every:g} s) falls in "
                             f"[{window['start_s']:g}, {window['end_s']:g}) s: the fault would change nothing")
        return cls(sensor_key=f"sensors.{spec.sensor}", mode=spec.mode, bias=spec.bias, **window)

    def initial_memory(self):
        return None  # the output held at the fault's start (frozen) or the last one (dropped)

    def corrupt(self, t: float, channels: dict, held: dict | None) -> tuple[dict, dict | None]:
        """The sensor's channels at t as the faulty sensor gives them; ``held``: the outputs kept."""
        out = dict(channels)
        if not self.active(t):
            return out, None if self.mode == "frozen" else _values(channels)
        if self.mode == "bias_jump":
            for name, value in channels.items():
                if not name.endswith("_valid"):
                    out[name] = self._biased(name, value)
            return out, None
        keep = held if held is not None else _values(channels)
        for name, value in channels.items():
            if name.endswith("_valid"):
                if self.mode == "dropped":
                    out[name] = _at(value, self.index, False)
            else:
                out[name] = _at(value, self.index, keep[name][..., self.index, :])
        return out, keep if self.mode == "frozen" else _values(out)

    def _biased(self, name: str, value: np.ndarray) -> np.ndarray:
        if value.shape[-1] == 4:  # an attitude quaternion: rotated by the bias (body axes)
            from ..attitude import quat_multiply, quat_normalize
            from .attitude_sensing import rotation_vector_quat
            turned = quat_normalize(quat_multiply(value[..., self.index, :], rotation_vector_quat(self.bias)))
            return _at(value, self.index, turned)
        return _at(value, self.index, value[..., self.index, :] + self.bias)

def _values(channels: dict) -> dict:
    return {k: np.array(v, copy=True) for k, v in channels.items() if not k.endswith("_valid")}


def _at(array: np.ndarray, index: int, value) -> np.ndarray:
    """A copy of ``array`` with satellite ``index`` set to ``value``: a vector channel
    (..., N, k) or a per-satellite flag (..., N)."""
    out = np.array(array, copy=True)
    if np.ndim(value):
        out[..., index, :] = value
    else:
        out[..., index] = value
    return out


def check_fault_conflicts(faults: list) -> None:
    """Two faults on the same thruster, or on the same sensor of the same satellite, whose windows
    overlap: which one acts would be an accident of their order, so it is refused."""
    def target(f):
        if isinstance(f, ThrusterStuck):
            return ("thruster", f.index, f.thruster)
        if isinstance(f, SensorFault):
            return ("sensor", f.index, f.sensor_key)
        return None
    for i, a in enumerate(faults):
        for b in faults[i + 1:]:
            if target(a) is not None and target(a) == target(b) and a.start_s < b.end_s and b.start_s < a.end_s:
                raise ValueError(f"{b.key}: acts on what {a.key} acts on ({target(a)[0]} of satellite {a.index + 1}) "
                                 f"over an overlapping window ([{a.start_s:g}, {a.end_s:g}) and [{b.start_s:g}, "
                                 f"{b.end_s:g}) s); give them windows that do not overlap")



# ------------------------------------------------------------------ satellite loss
class SatelliteLossSpec(FaultWindowSpec):
    """Satellite ``satellite`` is lost from ``start_s`` (to ``end_s``, default the end of the
    run): its actuators deliver nothing and, over a ``links`` network, it sends and receives
    nothing; it stays in space, where the others' collision avoidance still sees it."""

    type: Literal["satellite_loss"]


@register
class SatelliteLoss(ActuatorOutage):
    """A satellite dead over a window: its actuators deliver nothing (an outage at scale 0),
    and it sends and receives no messages."""

    type_name: ClassVar[str] = "satellite_loss"
    compiled: ClassVar[frozenset[str]] = PLANT  # its effect is constant between its breakpoints
    Spec: ClassVar[type] = SatelliteLossSpec

    def __init__(self, n: int, satellite: int, start_s: float, end_s: float):
        super().__init__(n, satellite, start_s, end_s, force_scale=0.0, torque_scale=0.0)

    @classmethod
    def build(cls, spec: SatelliteLossSpec, context) -> "SatelliteLoss":
        network = context.network
        if network is not None and not hasattr(network, "attach_faults"):
            raise ValueError(f"{context.key}: the scenario's [network] is type {network.type_name!r}, whose links are "
                             "ideal and cannot fall silent; a lost satellite needs [network] type = \"links\"")
        return cls(**cls.window(spec, context))

    def silent(self, t: float) -> np.ndarray:
        """(N,) the satellites this fault silences at t."""
        out = np.zeros(self.n, bool)
        out[self.index] = self.active(t)
        return out
