"""Flight software as a pipeline of stages (DESIGN part C, B.1).

    sensors → estimator → guidance → controller (↔ network) → command shapers → actuators (→ faults)

Every stage is a component vectorised over (batch, satellites): each satellite runs the same
stages on its own data and no per-satellite Python object is in the loop. Only the sensors see
the truth plant; every later stage sees the navigation state the estimator makes of their
measurements, the messages the network delivers and the flight software's own design model
(:class:`satform.fsw.design.DesignModel`).

The pipeline speaks the engine's sample/hold protocol (:mod:`satform.sim.engine`):

* *continuous* (``period_s`` None, the papers' idealized case): the whole pipeline is evaluated
  inside the derivative; a guidance with a continuous state (the virtual structure) integrates
  it with the plant;
* *sampled* at ``period_s``: :meth:`FlightSoftware.sample` runs the pipeline at each period and
  the actuators hold their output (zero-order hold, or thruster pulses within the cycle);
  the guidance then advances its own state over the period.

What is recorded at a time is what acted at that time: the signals of the last sample (or of
the evaluation at that instant in continuous mode), each component's own variables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..dynamics.plant import PlantState
from .signals import Command, Output, Reference, Signals

__all__ = ["FlightSoftware", "PipelineMemory", "NetworkLink", "Commands"]


@dataclass
class Commands:
    """What the plant is given at an instant: force (..., N, 3) in the reference frame (N),
    torque (..., N, 3) in body axes (N·m), the derivative of the flight software's continuous
    states (..., k), and device inputs (block → array)."""

    force_N: np.ndarray
    torque_Nm: np.ndarray
    extra_dot: np.ndarray
    device_inputs: dict | None = None
    attitude: np.ndarray | None = None  # held kinematically (quaternion relative to the frame)


@dataclass
class PipelineMemory:
    """Sampled flight-software memory: the time of the last sample, each component's memory (by
    its scenario key), the guidance state the next sample uses, and the last sample's signals."""

    t_sample: float = 0.0
    stages: dict[str, Any] = field(default_factory=dict)
    guidance_state: np.ndarray | None = None
    signals: Signals | None = None


class NetworkLink:
    """A controller's access to the network at one evaluation: ``share(values)`` sends each
    satellite's message to its neighbours and returns the inbox (see :mod:`satform.fsw.network`)."""

    def __init__(self, network, t: float, memory: PipelineMemory | None, positions: np.ndarray | None = None):
        self.network, self.t, self.memory = network, t, memory
        self.positions = positions  # true positions (..., N, 3): a link's range is physics, not navigation

    def share(self, values: np.ndarray):
        if self.network is None:
            raise ValueError("the controller shares messages but the scenario has no [network]")
        slot = None if self.memory is None else self.memory.stages.get(self.network.key)
        if getattr(self.network, "uses_positions", False):
            inbox, slot = self.network.exchange(self.t, values, slot, positions=self.positions)
        else:
            inbox, slot = self.network.exchange(self.t, values, slot)
        if self.memory is not None:
            self.memory.stages[self.network.key] = slot
        return inbox


class FlightSoftware:
    """The pipeline of one scenario (see the module docstring).

    Parameters
    ----------
    sensors : sequence of sensor components (each ``measure(t, truth, memory)``).
    estimator : the estimator (``estimate(t, measurements, memory)`` → navigation state).
    guidance : the guidance, or None (``reference(t, nav, state)``, ``advance``).
    controller : the controller (``command(t, nav, reference, memory, link)``).
    shapers : command shapers applied in order (``shape(t, nav, command, memory)``).
    actuator : the actuators (``actuate``/``output`` sampled, ``apply`` continuous).
    faults : wrappers of the actuators' output (``modify(t, output)``).
    network : the network between satellites, or None.
    period_s : None (continuous) or the sampling period (s).
    """

    def __init__(self, *, sensors: Sequence, estimator, guidance, controller, shapers: Sequence, actuator,
                 faults: Sequence = (), network=None, period_s: float | None = None):
        self.sensors, self.estimator, self.guidance = tuple(sensors), estimator, guidance
        self.controller, self.shapers, self.actuator = controller, tuple(shapers), actuator
        self.faults, self.network, self.period_s = tuple(faults), network, period_s
        self._switches = (None, None, np.zeros(0))  # the memory, sample time and switch times last seen
        self.extra_size = guidance.continuous_size if (guidance is not None and period_s is None) else 0
        if period_s is None:
            for c in self.components:
                if not getattr(c, "continuous_ok", True):
                    raise ValueError(f"{c.describe()}: works only in sampled flight software "
                                     "(set flight_software.period_s)")

    @property
    def components(self) -> tuple:
        """Every stage, in pipeline order."""
        parts = [*self.sensors, self.estimator, self.network, self.guidance, self.controller, *self.shapers,
                 self.actuator, *self.faults]
        return tuple(c for c in parts if c is not None)

    # ------------------------------------------------------------------ the pipeline
    def evaluate(self, t: float, truth: PlantState, state, memory: PipelineMemory | None) -> Signals:
        """Run sensors → … → shapers at t; ``state`` is the guidance's state, ``memory`` the
        sampled memory (None in continuous mode). Returns the signals (the command after the
        shapers in ``command``)."""
        stages = None if memory is None else memory.stages
        measurements: dict = {}
        for sensor in self.sensors:
            channels, slot = sensor.measure(t, truth, _slot(stages, sensor))
            _store(stages, sensor, slot)
            for fault in self.faults:
                if getattr(fault, "sensor_key", None) == sensor.key:
                    channels, fslot = fault.corrupt(t, channels, _slot(stages, fault))
                    _store(stages, fault, fslot)
            measurements.update(channels)
        if getattr(self.estimator, "uses_command", False):  # it propagates with the last sample's command
            last = None if memory is None else memory.signals
            nav, slot = self.estimator.estimate(t, measurements, _slot(stages, self.estimator), previous=last)
        else:
            nav, slot = self.estimator.estimate(t, measurements, _slot(stages, self.estimator))
        _store(stages, self.estimator, slot)
        signals = Signals(t, nav, Reference(), None, measurements)
        if memory is not None:  # what the fault detection has declared, for the stages that respond to it
            signals.degraded = self.actuator.declared_failed(t, nav, _slot(stages, self.actuator))
        if self.guidance is not None:
            signals.reference = self.guidance.reference(t, nav, state)
        link = NetworkLink(self.network, t, memory, truth.position)
        command, slot = self.controller.command(t, nav, signals.reference, _slot(stages, self.controller), link,
                                                signals)
        _store(stages, self.controller, slot)
        _check_command(self.controller, command, truth.angular_velocity.shape)
        for shaper in self.shapers:
            command, slot = shaper.shape(t, nav, command, _slot(stages, shaper), signals)
            _store(stages, shaper, slot)
        signals.command = command
        return signals

    def _fault_scales(self, t: float, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The fractions (force (N,), torque (N,)) of their output the actuators deliver at t."""
        if not self.faults:
            return None
        force, torque = np.ones(n), np.ones(n)
        for fault in self.faults:
            f, tq = fault.scales(t)
            force, torque = force * f, torque * tq
        return force, torque

    def _faulted(self, t: float, out: Output) -> Output:
        for fault in self.faults:
            out = fault.modify(t, out)
        return out

    # ------------------------------------------------------------------ continuous states
    def initial_extra(self) -> np.ndarray:
        return self.guidance.initial_state() if self.extra_size else np.zeros(0)

    def normalize_extra(self, extra: np.ndarray) -> np.ndarray:
        return self.guidance.normalize_state(extra) if self.extra_size else extra

    # ------------------------------------------------------------------ sampled mode
    def initial_memory(self) -> PipelineMemory | None:
        if self.period_s is None:
            return None
        memory = PipelineMemory()
        for c in self.components:
            memory.stages[c.key] = c.initial_memory() if hasattr(c, "initial_memory") else None
        if self.guidance is not None and hasattr(self.guidance, "initial_state"):
            memory.guidance_state = self.guidance.initial_state()
        return memory

    def sample(self, t: float, s: PlantState, extra: np.ndarray, memory: PipelineMemory) -> PipelineMemory:
        signals = self.evaluate(t, s, memory.guidance_state, memory)
        memory.t_sample = t
        signals.fault_scales = self._fault_scales(t, s.position.shape[-2])
        slot = self.actuator.actuate(t, signals.nav, signals.command, memory.stages.get(self.actuator.key), signals)
        memory.stages[self.actuator.key] = slot
        memory.signals = signals
        if self.guidance is not None and memory.guidance_state is not None:
            memory.guidance_state = self.guidance.advance(memory.guidance_state, signals.reference, self.period_s)
        return memory

    def hold(self, t_step: float, memory: PipelineMemory | None) -> Output | None:
        if memory is None:
            return None
        out = self.actuator.output(t_step - memory.t_sample, memory.stages.get(self.actuator.key))
        return self._faulted(t_step, out)

    def switch_times(self, t0: float, t1: float, memory: PipelineMemory | None) -> list[float]:
        """The actuator's switch times strictly inside (t0, t1) (s), a step's cuts; a switch within
        1e-9 of the step of its ends is at the end."""
        if memory is None or self.period_s is None:
            return []
        times = self.switch_times_absolute(memory)
        if not times.size:
            return []
        tol = 1e-9 * (t1 - t0)
        return sorted(float(x) for x in times if t0 + tol < x < t1 - tol)

    def switch_times_absolute(self, memory: PipelineMemory) -> np.ndarray:
        """The times (s, from the run's start) where the actuator's held output switches in the
        cycle that started at the last sample, sorted (computed once per sample)."""
        cached_memory, cached_t, times = self._switches
        if cached_memory is not memory or cached_t != memory.t_sample:
            times = memory.t_sample + self.actuator.switch_times(memory.stages.get(self.actuator.key))
            self._switches = (memory, memory.t_sample, times)
        return times

    def commands(self, t: float, s: PlantState, extra: np.ndarray, held: Output | None) -> Commands:
        """Force (reference frame) and torque applied at t, and the continuous states' derivative."""
        if self.period_s is None:
            signals = self.evaluate(t, s, extra, None)
            out = self._faulted(t, self.actuator.apply(t, signals.nav, signals.command, signals))
            state_dot = signals.reference.state_dot if self.extra_size else np.zeros(extra.shape)
        else:
            out, state_dot = held, np.zeros(extra.shape)
        return self._commands(s, out, state_dot)

    @staticmethod
    def _commands(s: PlantState, out: Output, state_dot: np.ndarray) -> Commands:
        if out.force_ref is not None:
            force = out.force_ref
        elif out.force_body is not None:
            from ..attitude import quat_rotate
            force = quat_rotate(s.quaternion(), out.force_body)  # thrust is fixed in the body
        else:
            force = np.zeros_like(s.velocity)
        torque = out.torque if out.torque is not None else np.zeros_like(s.angular_velocity)
        return Commands(force, torque, state_dot, out.device_inputs, out.attitude)

    def breakpoints(self) -> list[float]:
        return sorted({t for c in self.components for t in c.breakpoints()})

    # ------------------------------------------------------------------ recording
    def outputs(self, t: float, s: PlantState, extra: np.ndarray, memory: PipelineMemory | None,
                held: Any) -> dict:
        """Every component's recorded variables at t (what acted at t)."""
        if self.period_s is None:
            signals = self.evaluate(t, s, extra, None)
            stages = {}
        else:
            signals, stages = memory.signals, memory.stages
        row: dict = {}
        for c in self.components:
            rec = getattr(c, "record", None)
            if rec is not None:
                row.update(rec(t, s, signals, stages.get(c.key), held))
        return row

    def truth_outputs(self, s: PlantState) -> dict:
        """The recorded variables that are functions of the true state only (valid on states
        stacked over time (T, ..., N, ·)), for the compiled path."""
        row: dict = {}
        for c in self.components:
            rec = getattr(c, "truth_record", None)
            if rec is not None:
                row.update(rec(s))
        return row


def _slot(stages: dict | None, component) -> Any:
    return None if stages is None else stages.get(component.key)


def _store(stages: dict | None, component, slot) -> None:
    if stages is not None:
        stages[component.key] = slot


__all__ += ["Command"]


def _check_command(controller, command, shape: tuple[int, ...]) -> None:
    """A controller's force and torque must be (..., N, 3) arrays: a wrong shape from a user's
    controller is named here, not left to fail (or broadcast silently) in the actuators."""
    for name in ("force_ref", "force_body", "torque"):
        value = getattr(command, name, None)
        if value is None:
            continue
        got = np.shape(value)
        try:
            fits = len(got) >= 2 and got[-2:] == shape[-2:] and np.broadcast_shapes(got, shape) == shape
        except ValueError:
            fits = False
        if not fits:
            from ..sim.engine import SimulationError  # here: the engine imports the flight software
            label = "torque" if name == "torque" else "force"
            raise SimulationError(f"{controller.describe()}: its command's {label} has shape {got}; expected {shape} "
                             f"(…, satellites, 3) — one 3-vector per satellite")

