"""Actuator components: turn the shaped command into what acts on the plant.

* ``ideal`` (the default) — the command itself: held over the period in body axes (the force is
  fixed in the body, so it turns with the satellite), or applied as computed in the continuous
  case;
* ``thrusters`` — on/off thrusters (seed A §8, SPHERES): the body force and torque are
  allocated to the thrusters, pulse-width modulated within the cycle's thrusting window;
* ``reaction_wheels`` — 3 or more wheels with any layout (:mod:`satform.dynamics.wheels`): the
  torque command is allocated to wheel motor torques (minimum norm), which the wheels deliver
  within their torque and speed limits; the wheel momenta are plant states.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..actuators.thrusters import ThrusterSet, allocate, load_thruster_set, on_times, pulse_force_torque
from ..components.registry import Component, FigureSpec, Var, register
from ..components.spec import Strict
from ..dynamics.wheels import ReactionWheels as WheelDevice
from ..dynamics.wheels import WheelLayoutSpec, wheel_axes
from .signals import Output, attitude_quaternion
from .thruster_fdir import FDIR, FDIRMemory

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["Actuator", "IdealActuator", "Thrusters", "ReactionWheelActuator", "AttitudeHold"]

_BODY_FORCE = {
    "body_force": Var(("sat", "axis"), "N", "applied force, body axes"),
    "commanded_body_force": Var(("sat", "axis"), "N", "commanded force before allocation, body axes"),
}


class Actuator(Component):
    """Base of the actuators: sampled ``actuate(t, nav, command, memory, signals) -> memory`` and
    ``output(t_in_cycle, memory) -> Output``; continuous ``apply(t, nav, command, signals)``."""

    role: ClassVar[str] = "actuator"
    #: what it can deliver: "force" and/or "torque"
    delivers: ClassVar[tuple[str, ...]] = ("force", "torque")

    def initial_memory(self):
        return None

    def device(self):
        """The plant device this actuator drives (None: it acts on the rigid bodies directly)."""
        return None

    def force_capacity_N(self) -> float | None:
        """The per-axis body force it can hold (N), or None (unlimited)."""
        return None

    def switch_times(self, memory) -> np.ndarray:
        """Times within the current period (s from its sample) at which :meth:`output` changes:
        where a fixed-step integrator must cut its step (none: the output is held)."""
        return np.zeros(0)

    #: True when :meth:`declared_failed` can report anything (its fault detection is on)
    reports_health: ClassVar[bool] = False

    def declared_failed(self, t: float, nav, memory) -> np.ndarray | None:
        """Satellites (..., N) of bool whose actuators the flight software has declared failed
        by the sample at t, or None when it has no fault detection."""
        return None


@dataclass
class HeldCommand:
    """The command held over the period: body force (or None), torque (or None), and the
    commanded body force before any allocation."""

    force_body: np.ndarray | None
    torque: np.ndarray | None
    commanded_force_body: np.ndarray | None


class IdealSpec(Strict):
    """The command as it is (held over the flight-software period)."""

    type: Literal["ideal"]


@register
class IdealActuator(Actuator):
    """Delivers the command exactly."""

    type_name: ClassVar[str] = "ideal"
    Spec: ClassVar[type] = IdealSpec
    batchable: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"rigid_bodies", "attitude_sync", "plant", "vs_continuous"})
    continuous_ok: ClassVar[bool] = True
    records: ClassVar[dict[str, Var]] = _BODY_FORCE

    @classmethod
    def build(cls, spec, context) -> "IdealActuator":
        return cls()

    def initial_memory(self) -> HeldCommand:
        return HeldCommand(None, None, None)

    def actuate(self, t, nav, command, memory, signals) -> HeldCommand:
        f = command.body_force() if command.has_force else None
        return HeldCommand(f, command.torque, f)

    def output(self, t_in_cycle: float, memory: HeldCommand) -> Output:
        return Output(force_body=memory.force_body, torque=memory.torque)

    def apply(self, t, nav, command, signals) -> Output:
        return Output(force_ref=command.reference_force() if command.has_force else None, torque=command.torque)

    def record(self, t, truth, signals, memory: HeldCommand | None, held) -> dict:
        if memory is None or memory.force_body is None:
            return {}
        return {"body_force": np.array(held.force_body, dtype=float),
                "commanded_body_force": np.array(memory.commanded_force_body, dtype=float)}


# =============================================================================== thrusters
class ThrustersSpec(Strict):
    """On/off thrusters; the layout from a vehicle file (``layout``, e.g. "spheres"), with
    optional overrides of the thrust (N, every thruster), cycle, window and minimum pulse (s).
    The flight-software period must equal the cycle. ``fault_detection``: find a thruster stuck
    off or open from the motion and re-plan the allocation without it
    (:mod:`satform.fsw.thruster_fdir`; ``detection_threshold`` in smallest-pulse impulses,
    ``detection_cycles`` consecutive cycles). ``misalignment_deg``: σ of each real thruster's
    tilt from its nominal direction (deg; a signed normal angle about a random perpendicular
    axis), drawn once per run and satellite from the run's seed; the thrusters fire along the
    tilted directions (recorded as ``thruster_direction``), the flight software allocates with
    the nominal layout."""

    type: Literal["thrusters"]
    layout: str = "spheres"
    thrust_N: float | None = Field(None, gt=0)
    cycle_s: float | None = Field(None, gt=0)
    window_s: float | None = Field(None, gt=0)
    min_pulse_s: float | None = Field(None, gt=0)
    fault_detection: bool = False
    detection_threshold: float = Field(0.5, gt=0)
    detection_cycles: int = Field(2, ge=1)
    misalignment_deg: float = Field(0.0, ge=0, le=30)

    @model_validator(mode="after")
    def _detection_keys(self):
        changed = {k for k in ("detection_threshold", "detection_cycles") if k in self.model_fields_set}
        if changed and not self.fault_detection:
            raise ValueError(f"{', '.join(sorted(changed))}: read only with fault_detection = true")
        return self


@dataclass
class ThrusterMemory:
    """The current cycle's on-times (..., N, K) and the run's totals (..., N): Δv (m/s), pulses,
    on-time (s); the peak |component| of the body force over every pulse (N)."""

    on_time_s: np.ndarray | None
    commanded_force_body: np.ndarray | None
    delta_v_m_s: np.ndarray
    pulses: np.ndarray
    on_time_total_s: np.ndarray
    peak_force_per_axis_N: float = 0.0
    fdir: FDIRMemory | None = None
    commanded_on_time_s: np.ndarray | None = None


_SPHERES = "satform.plots.spheres"


@register
class Thrusters(Actuator):
    """Allocation to on/off thrusters and pulse-width modulation in the thrusting window."""

    type_name: ClassVar[str] = "thrusters"
    Spec: ClassVar[type] = ThrustersSpec
    continuous_ok: ClassVar[bool] = False
    compiled: ClassVar[frozenset[str]] = frozenset({"plant"})  # pulses: constant between their ends
    records: ClassVar[dict[str, Var]] = {
        **_BODY_FORCE, "thruster_on_time": Var(("sat", "thruster"), "s", "on-time of each thruster in the current cycle"),
        "commanded_thruster_on_time": Var(("sat", "thruster"), "s", "on-time the allocation gave (before any stuck thruster)"),
        "thruster_declared_failed": Var(("sat", "thruster"), "1", "1 where fault detection has declared a thruster failed")}
    static_records: ClassVar[dict[str, Var]] = {
        "thruster_direction": Var(("sat", "thruster", "axis"), "1",
                                  "real thrust direction of each thruster, body axes (misalignment_deg)")}
    figures: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("fig7_positions.png", (("position", "thruster_on_time"),), f"{_SPHERES}:_fig7_positions"),
        FigureSpec("fig8_pairwise_distances.png", (("position", "thruster_on_time"),),
                   f"{_SPHERES}:_fig8_pairwise_distances"),
        FigureSpec("fig9_body_force_sat4.png", (("body_force", "thruster_on_time"),),
                   f"{_SPHERES}:_fig9_body_force_sat4"),
        FigureSpec("fig10_thrusters_sat4.png", (("thruster_on_time",),), f"{_SPHERES}:_fig10_thrusters_sat4"),
        FigureSpec("fig11_formation_3d.png", (("position", "thruster_on_time"),), f"{_SPHERES}:_fig11_formation_3d"),
    )

    def __init__(self, thrusters: ThrusterSet, mass_kg: np.ndarray, lead: tuple[int, ...] = (),
                 duration_s: float = np.inf, fdir: FDIR | None = None, true_directions: np.ndarray | None = None):
        self.thrusters, self.mass_kg, self.lead = thrusters, np.asarray(mass_kg, dtype=float), lead
        self.duration_s = float(duration_s)
        self.fdir = fdir
        self.stuck = ()  # the thruster_stuck faults (attach_faults)
        # the real thrusters' directions (..., N, K, 3), body axes, and torque arms r_k × d_k; None: nominal
        self.true_directions = true_directions
        self._true_torques = None if true_directions is None else np.cross(thrusters.positions_m, true_directions)

    def attach_faults(self, faults) -> None:
        """Take the faults that act on single thrusters (``thruster_masks``)."""
        self.stuck = tuple(f for f in faults if hasattr(f, "thruster_masks"))

    @classmethod
    def build(cls, spec: ThrustersSpec, context) -> "Thrusters":
        th = load_thruster_set(spec.layout)
        changes = {k: v for k, v in {"max_thrust_N": spec.thrust_N, "cycle_s": spec.cycle_s,
                                     "window_s": spec.window_s, "min_pulse_s": spec.min_pulse_s}.items()
                   if v is not None}
        if "max_thrust_N" in changes:
            changes["max_thrust_N"] = np.full(th.n_thrusters, changes["max_thrust_N"])
        th = dataclasses.replace(th, **changes) if changes else th
        period = context.period_s
        if period is None or abs(period - th.cycle_s) > 1e-12:
            raise ValueError(f"flight_software.period_s must equal the thruster cycle ({th.cycle_s:g} s)")
        lead = () if context.batch_seeds is None else (len(context.batch_seeds),)
        fdir = FDIR(th, context.design, spec.detection_threshold, spec.detection_cycles) if spec.fault_detection \
            else None
        true_directions = None
        if spec.misalignment_deg > 0:
            true_directions = np.stack([misaligned_directions(th.directions, np.radians(spec.misalignment_deg),
                                                              context.n, seed) for seed in context.run_seeds])
            true_directions = true_directions if context.batched else true_directions[0]
        return cls(th, context.masses, lead, context.duration_s, fdir, true_directions)

    def static(self) -> dict:
        """The real thrusters' directions, where they differ from the nominal layout."""
        return {} if self.true_directions is None else {"thruster_direction": self.true_directions}

    def _pulse(self, on_time_s: np.ndarray, t_in_cycle) -> tuple[np.ndarray, np.ndarray]:
        """Body force (N) and torque (N·m) of the real thrusters at ``t_in_cycle`` (s, broadcast
        against the on-times' leading axes): the nominal layout's, or the misaligned one's."""
        if self.true_directions is None:
            return pulse_force_torque(on_time_s, t_in_cycle, self.thrusters)
        t = np.asarray(t_in_cycle, dtype=float)[..., None]
        thrust = np.where((t >= 0) & (t < on_time_s), self.thrusters.max_thrust_N, 0.0)  # (..., N, K)
        dirs, arms = self.true_directions, self._true_torques
        if thrust.ndim > dirs.ndim - 1:  # several instants at once (..., N, M, K): one per stretch
            dirs, arms = dirs[..., None, :, :], arms[..., None, :, :]
        return np.einsum("...k,...kj->...j", thrust, dirs), np.einsum("...k,...kj->...j", thrust, arms)

    @property
    def reports_health(self) -> bool:
        return self.fdir is not None

    def declared_failed(self, t: float, nav, memory: ThrusterMemory) -> np.ndarray | None:
        """Satellites (N,) with a thruster declared failed, the cycle that ended at t included."""
        if self.fdir is None:
            return None
        self._observe(t, nav, memory)
        return (memory.fdir.failed_off | memory.fdir.failed_open).any(axis=-1)

    def _observe(self, t: float, nav, memory: ThrusterMemory) -> None:
        """Fold the cycle that ended at t into the fault detection (once per sample)."""
        if memory.fdir.t is None or memory.fdir.t < t:
            nav = nav._replace(attitude=attitude_quaternion(nav.attitude))  # a PlantState
            memory.fdir = self.fdir.observe(memory.fdir, t, nav)

    def force_capacity_N(self) -> float:
        """Per-axis force the thrusters can hold on average over a cycle (N)."""
        th = self.thrusters
        push = np.maximum(th.force_matrix, 0.0) * th.max_cycle_average_thrust_N
        return float(push.sum(axis=1).min())

    def initial_memory(self) -> ThrusterMemory:
        zeros = np.zeros(self.lead + (len(self.mass_kg),))
        fdir = None if self.fdir is None else self.fdir.initial(len(self.mass_kg))
        return ThrusterMemory(None, None, zeros.copy(), np.zeros(zeros.shape, dtype=int), zeros.copy(), fdir=fdir)

    def actuate(self, t, nav, command, memory: ThrusterMemory, signals) -> ThrusterMemory:
        """Allocate to thrusters, pulse-width modulate, and account the Δv, pulses and on-time
        that are flown: a cycle that starts at the end of the run is not, and a satellite whose
        thrusters a fault scales (``signals.fault_scales``) delivers that fraction."""
        th = self.thrusters
        f_body = command.body_force()
        if f_body is None:  # a controller that commands no force: the thrusters may still turn the body
            f_body = np.zeros(self.lead + (len(self.mass_kg), 3))
        torque = command.torque if command.torque is not None else np.zeros_like(f_body)
        bound = th.max_cycle_average_thrust_N
        if self.fdir is None:
            thrust = allocate(f_body, torque, th, max_thrust_N=bound)
        else:
            self._observe(t, nav, memory)
            thrust = self.fdir.allocate(f_body, torque, memory.fdir, bound)
        commanded = on_times(thrust, th)
        t_on = self._stuck(t, commanded)
        if memory.fdir is not None:  # what the flight software expects to fire (a known stuck-open one does)
            memory.fdir.on_time_s = np.where(memory.fdir.failed_open, th.cycle_s, commanded)
        memory.on_time_s, memory.commanded_on_time_s = t_on, commanded
        memory.commanded_force_body = f_body
        if t < self.duration_s * (1.0 - 1e-12):
            self._account(memory, t_on, signals.fault_scales[0] if signals.fault_scales is not None else None)
        return memory

    def _stuck(self, t: float, on_time: np.ndarray) -> np.ndarray:
        """The on-times that fire in the cycle starting at t: a thruster stuck off never fires,
        one stuck open fires the whole cycle."""
        for fault in self.stuck:
            off, stuck_open = fault.thruster_masks(t)
            on_time = np.where(off, 0.0, np.where(stuck_open, self.thrusters.cycle_s, on_time))
        return on_time

    def _account(self, memory: ThrusterMemory, t_on: np.ndarray, force_scale: np.ndarray | None) -> None:
        flown = t_on if force_scale is None else np.where(force_scale[..., None] > 0.0, t_on, 0.0)
        memory.pulses = memory.pulses + np.count_nonzero(flown > 0, axis=-1)
        memory.on_time_total_s = memory.on_time_total_s + flown.sum(axis=-1)
        integral, peak = _cycle_force_profile(t_on, self._pulse)
        if force_scale is not None:
            integral, peak = integral * force_scale, peak * force_scale
        memory.delta_v_m_s = memory.delta_v_m_s + integral / self.mass_kg
        memory.peak_force_per_axis_N = max(memory.peak_force_per_axis_N, float(peak.max(initial=0.0)))

    def switch_times(self, memory: ThrusterMemory) -> np.ndarray:
        """The pulses' ends (s from the cycle's start): each thruster fires from 0 to its on-time."""
        if memory is None or memory.on_time_s is None:
            return np.zeros(0)
        t_on = np.asarray(memory.on_time_s, dtype=float)
        return np.unique(t_on[t_on > 0.0])

    def output(self, t_in_cycle: float, memory: ThrusterMemory) -> Output:
        force, torque = self._pulse(memory.on_time_s, t_in_cycle)
        return Output(force_body=force, torque=torque)

    def record(self, t, truth, signals, memory: ThrusterMemory, held) -> dict:
        row = {"body_force": np.array(held.force_body, dtype=float),
               "commanded_body_force": np.array(memory.commanded_force_body, dtype=float),
               "thruster_on_time": np.array(memory.on_time_s, dtype=float)}
        if self.stuck or memory.fdir is not None:  # what fired differs from what was commanded
            row["commanded_thruster_on_time"] = np.array(memory.commanded_on_time_s, dtype=float)
        if memory.fdir is not None:
            row["thruster_declared_failed"] = (memory.fdir.failed_off | memory.fdir.failed_open).astype(float)
        return row

    def metrics(self, ds: xr.Dataset, memory: ThrusterMemory | None) -> dict:
        if memory is None:
            return {}
        detected = {} if memory.fdir is None else {
            "thruster_fault_detected_s": [None if np.isnan(x) else float(x) for x in memory.fdir.detected_s]}
        return {**detected, "delta_v_m_s": [float(x) for x in memory.delta_v_m_s],  # exact, from the pulses
                "thruster_on_time_total_s": [float(x) for x in memory.on_time_total_s],
                "thruster_pulses": [int(x) for x in memory.pulses],
                "max_force_per_axis_N": memory.peak_force_per_axis_N}  # exact, over every pulse


def misaligned_directions(directions: np.ndarray, sigma_rad: float, n: int, seed: int) -> np.ndarray:
    """Thrust directions (n, K, 3) of n satellites' real thrusters: each nominal direction
    (K, 3) turned by a signed angle drawn from N(0, σ²) (rad) about a uniformly random axis
    perpendicular to it (so the tilt's size is half-normal: mean 0.80 σ, RMS σ). Satellite i's
    draws come from ``default_rng([seed, 0x7468, i])``: they do not depend on how many satellites
    the scenario has."""
    out = np.empty((n,) + directions.shape)
    for i in range(n):
        rng = np.random.default_rng([seed, 0x7468, i])
        axis = np.cross(directions, rng.standard_normal(directions.shape))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = sigma_rad * rng.standard_normal(directions.shape[:-1])[..., None]
        tilted = directions * np.cos(angle) + np.cross(axis, directions) * np.sin(angle)  # Rodrigues, axis ⊥ d
        out[i] = tilted / np.linalg.norm(tilted, axis=-1, keepdims=True)
    return out


def _cycle_force_profile(t_on: np.ndarray, pulse) -> tuple[np.ndarray, np.ndarray]:
    """∫|f(t)| dt over one cycle (N·s) and the peak |component| of f (N), body axes, for
    pulses that all start at the window's start.

    Between consecutive switch-off times the set of firing thrusters is constant, so both
    are exact: Σ_k (τ_k − τ_{k−1}) |Σ_{j on after τ_{k−1}} F_j| and the max over those sets.
    ``pulse(on_times, t)`` gives the body force and torque of the thrusters at t.
    """
    order = np.sort(t_on, axis=-1)
    prev = np.concatenate([np.zeros(order.shape[:-1] + (1,)), order[..., :-1]], axis=-1)
    mid = 0.5 * (prev + order)  # (..., K): one instant inside each constant stretch
    force, _ = pulse(t_on[..., None, :], mid)  # (..., K, 3)
    terms = (order - prev) * np.linalg.norm(force, axis=-1)
    total = np.cumsum(terms, axis=-1)[..., -1] if terms.shape[-1] else np.zeros(t_on.shape[:-1])  # in order
    peak = np.max(np.where(order > prev, np.abs(force).max(axis=-1), 0.0), axis=-1, initial=0.0)
    return total, peak


# =============================================================================== attitude hold
class AttitudeHoldSpec(Strict):
    """An attitude held kinematically: each satellite's body takes, at each sample, the attitude
    the controller asks for (relative to the reference frame) and turns with the frame until
    the next; its rotation is not integrated (no torque, no slew). For studies where the
    attitude only selects a configuration (a drag area), over times far longer than a slew."""

    type: Literal["attitude_hold"]


@register
class AttitudeHold(Actuator):
    """Holds the commanded attitude (``Command.extras["attitude"]``, quaternion relative to the
    frame, (..., N, 4)); before the first command, the satellites' initial attitudes."""

    type_name: ClassVar[str] = "attitude_hold"
    Spec: ClassVar[type] = AttitudeHoldSpec
    delivers: ClassVar[tuple[str, ...]] = ("attitude",)
    continuous_ok: ClassVar[bool] = False

    def __init__(self, initial: np.ndarray):
        self.initial = initial

    @classmethod
    def build(cls, spec, context) -> "AttitudeHold":
        return cls(attitude_quaternion(context.initial.attitude))

    def initial_memory(self) -> np.ndarray:
        return self.initial

    def actuate(self, t, nav, command, memory, signals) -> np.ndarray:
        q = command.extras.get("attitude")
        return memory if q is None else np.array(q, dtype=float)

    def output(self, t_in_cycle: float, memory: np.ndarray) -> Output:
        return Output(attitude=memory)


# =============================================================================== reaction wheels
class ReactionWheelsSpec(WheelLayoutSpec):
    """Reaction wheels (see :mod:`satform.dynamics.wheels`) commanded with the body torque:
    motor torques u = −G⁺ τ (minimum norm), then the per-wheel limits."""

    type: Literal["reaction_wheels"]


@register
class ReactionWheelActuator(Actuator):
    """Allocates the commanded body torque to wheel motor torques; the wheels (a plant device)
    deliver them within their torque and speed limits. Forces are not produced."""

    type_name: ClassVar[str] = "reaction_wheels"
    Spec: ClassVar[type] = ReactionWheelsSpec
    delivers: ClassVar[tuple[str, ...]] = ("torque",)
    continuous_ok: ClassVar[bool] = True
    batchable: ClassVar[bool] = True
    figures: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("wheels.png", (("wheel_speed", "wheel_torque"),), "satform.plots.wheels:_fig_wheels"),)
    panels: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("wheels", (("wheel_speed", "wheel_torque"),), "satform.report.wheels:panel_wheels"),)

    def __init__(self, wheels: WheelDevice):
        self.wheels = wheels
        self._allocation = -np.linalg.pinv(wheels.axes)  # (n_w, 3): u = −G⁺ τ

    @classmethod
    def build(cls, spec: ReactionWheelsSpec, context) -> "ReactionWheelActuator":
        return cls(context.device_for(spec))

    @staticmethod
    def make_device(spec: ReactionWheelsSpec, n: int) -> WheelDevice:
        return WheelDevice(wheel_axes(spec), spin_inertia_kg_m2=spec.spin_inertia_kg_m2,
                           max_torque_Nm=spec.max_torque_Nm, max_speed_rad_s=spec.max_speed_rpm * np.pi / 30.0,
                           initial_speed_rad_s=np.array(spec.initial_speed_rpm) * np.pi / 30.0)

    def device(self) -> WheelDevice:
        return self.wheels

    def _motor_torques(self, command) -> np.ndarray:
        torque = command.torque
        if torque is None:
            return None
        return torque @ self._allocation.T

    def initial_memory(self):
        return None

    def actuate(self, t, nav, command, memory, signals):
        return self._motor_torques(command)

    def output(self, t_in_cycle: float, memory) -> Output:
        return Output(device_inputs=None if memory is None else {self.wheels.block: memory})

    def apply(self, t, nav, command, signals) -> Output:
        u = self._motor_torques(command)
        return Output(device_inputs=None if u is None else {self.wheels.block: u})

    def attrs(self) -> dict:
        return {"wheel_axes": self.wheels.axes.tolist(), "wheel_max_torque_Nm": self.wheels.max_torque_Nm,
                "wheel_max_speed_rad_s": self.wheels.max_speed_rad_s}
