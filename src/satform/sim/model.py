"""A formation model: the plant plus flight software, as the engine sees it.

The flight software (:class:`satform.fsw.pipeline.FlightSoftware`) may own *continuous* states
(``extra_size`` numbers integrated with the plant, e.g. a virtual structure's 19-number state)
and *sampled* memory (held commands, adaptive gains, sensor samples). Its ``period_s`` is None
for laws evaluated inside the derivative (the papers' idealized case) or the sampling period of
a zero-order-hold implementation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..attitude import mrp_from_quat, quat_conjugate, quat_rotate
from ..dynamics.plant import Plant, PlantState

__all__ = ["FormationModel"]


class FormationModel:
    """Plant + flight software, stacked over satellites (and a leading batch axis).

    ``initial`` is the plant's initial :class:`PlantState`, arrays (N, ·) or (B, N, ·).
    ``record_variables``: names to record (``position`` always kept), or None for all.
    """

    def __init__(self, plant: Plant, fsw, initial: PlantState, record_variables=None):
        self.plant = plant
        self.fsw = fsw
        self._x0_plant = plant.join(initial)
        self.fsw_period_s = fsw.period_s
        self._holds_attitude = "attitude" in getattr(getattr(fsw, "actuator", None), "delivers", ())
        self.record_variables = None if record_variables is None else frozenset(record_variables) | {"position"}

    @property
    def components(self) -> tuple:
        """Every component of the run: the plant's (forces, torques, devices) and the flight software's."""
        return tuple(self.plant.components) + tuple(self.fsw.components)

    # ------------------------------------------------------------ engine interface
    def initial_state(self) -> np.ndarray:
        extra = self.fsw.initial_extra()
        lead = self._x0_plant.shape[:-1]
        extra = np.broadcast_to(extra, lead + extra.shape[-1:])
        return np.concatenate([self._x0_plant, extra], axis=-1)

    def split(self, x: np.ndarray) -> tuple[PlantState, np.ndarray]:
        n = self.plant.state_size
        return self.plant.split(x[..., :n]), x[..., n:]

    def initial_memory(self) -> Any:
        return self.fsw.initial_memory()

    def sample(self, t: float, x: np.ndarray, memory: Any) -> Any:
        s, extra = self.split(x)
        held = self.hold(t, memory) if self._holds_attitude and memory is not None else None
        if held is not None and held.attitude is not None:  # the attitude held over the last period
            s = self._held_attitude(t, s, held.attitude)
        return self.fsw.sample(t, s, extra, memory)

    def hold(self, t_step: float, memory: Any) -> Any:
        return self.fsw.hold(t_step, memory)

    def switch_times(self, t0: float, t1: float, memory: Any) -> list[float]:
        """Where the held actuator output changes inside the step (t0, t1) (s)."""
        return self.fsw.switch_times(t0, t1, memory)

    def derivative(self, t: float, x: np.ndarray, held: Any) -> np.ndarray:
        s, extra = self.split(x)
        cmd = self.fsw.commands(t, s, extra, held)
        if cmd.attitude is None:
            ds = self.plant.derivative(t, s, cmd.force_N, cmd.torque_Nm, cmd.device_inputs)
        else:  # attitude held kinematically: the state's attitude blocks stand still, unused
            ds = self.plant.derivative(t, self._held_attitude(t, s, cmd.attitude), cmd.force_N, cmd.torque_Nm,
                                       cmd.device_inputs)
            ds = ds._replace(attitude=np.zeros_like(ds.attitude), angular_velocity=np.zeros_like(ds.angular_velocity))
        ds = self.plant.join(ds)
        return np.concatenate([ds, cmd.extra_dot], axis=-1) if self.fsw.extra_size else ds

    def _held_attitude(self, t: float, s: PlantState, q: np.ndarray) -> PlantState:
        """The state with the attitude an actuator holds kinematically (quaternion relative to
        the frame) and the body turning with the frame (ω = the frame's rate, body axes)."""
        q = np.broadcast_to(q, s.position.shape[:-1] + (4,))
        rate = self.plant.frame.rate_at(t)
        w = np.zeros(s.position.shape) if rate is None else \
            quat_rotate(quat_conjugate(q), np.broadcast_to(rate, s.position.shape))
        attitude = q if self.plant.attitude_parameters == "quaternion" else mrp_from_quat(q)
        return s._replace(attitude=np.array(attitude, dtype=float), angular_velocity=w)

    def breakpoints(self) -> list[float]:
        return sorted(set(self.fsw.breakpoints()))

    @property
    def normalize_is_continuous(self) -> bool:
        """False when :meth:`normalize` can jump (an MRP shadow switch), which a variable-step
        solver cannot step over; a quaternion renormalization is a smooth projection."""
        return self.plant.attitude_parameters != "mrp"

    def normalize(self, x: np.ndarray) -> np.ndarray:
        s, extra = self.split(x)
        s = self.plant.join(self.plant.normalize(s))
        if not self.fsw.extra_size:
            return s
        return np.concatenate([s, self.fsw.normalize_extra(extra)], axis=-1)

    def compiled_run(self, duration_s: float, step_s: float, record_every: int, sample_every: int,
                     progress=None):
        """The whole fixed-step RK4 run in a compiled kernel, when every component has one.

        Returns
        -------
        tuple or None
            ``(times (T,), records {name: (T, ...)}, final memory)`` with the same records as
            :meth:`record` at the same steps, or None (the engine then runs the numpy path);
            :attr:`compiled_reason` says why.
        """
        from . import compiled

        kernel, self.compiled_reason = compiled.choose(self, sample_every)
        if kernel is None:
            return None
        x0 = self.normalize(np.array(self.initial_state(), dtype=float))
        times, records, memory = compiled.run_kernel(kernel, self, x0, duration_s, step_s, record_every, sample_every,
                                                     progress)
        return times, self._selected(records), memory

    compiled_reason: str = "not asked (numpy path)"

    def _selected(self, row: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The recorded variables among ``row`` (all when ``record_variables`` is None)."""
        if self.record_variables is None:
            return row
        return {k: v for k, v in row.items() if k in self.record_variables}

    def record(self, t: float, x: np.ndarray, memory: Any, held: Any) -> dict[str, np.ndarray]:
        s, extra = self.split(x)
        cmd = self.fsw.commands(t, s, extra, held)
        if cmd.attitude is not None:
            s = self._held_attitude(t, s, cmd.attitude)
        torque = np.broadcast_to(cmd.torque_Nm, s.angular_velocity.shape)
        row = {
            "position": s.position.copy(),
            "velocity": s.velocity.copy(),
            "attitude": s.quaternion().copy(),
            "angular_velocity": s.angular_velocity.copy(),
            "force": np.broadcast_to(cmd.force_N, s.position.shape).copy(),
        }
        for d in self.plant.devices:
            u = None if cmd.device_inputs is None else cmd.device_inputs.get(d.block)
            torque = torque + d.control_torque(s, u)
            row.update(d.record(s, u))
        row["torque"] = np.array(torque, dtype=float)
        row.update(self.fsw.outputs(t, s, extra, memory, held))
        return self._selected(row)
