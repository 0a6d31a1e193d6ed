"""Integrator options: immutable objects passed to :func:`satform.sim.engine.run_model`."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["RK4", "Stiff"]


@dataclass(frozen=True)
class RK4:
    """Classical fixed-step Runge–Kutta of order 4.

    The flight software's sampling period and the recording interval must be whole
    multiples of ``step_s``: sampled commands are held constant over each step (zero-order
    hold evaluated at the step start), which makes on/off thruster pulses on the step grid exact.
    ``compiled=False`` keeps the plain-numpy path even where the model offers a compiled kernel
    (see :func:`satform.sim.engine.run_model`).
    """

    step_s: float
    compiled: bool = True  # use the model's compiled kernel when it has one (same results)
    name: str = field(default="rk4", init=False)

    def describe(self) -> dict:
        return {"name": self.name, "step_s": self.step_s}


@dataclass(frozen=True)
class Stiff:
    """A stiff-capable variable-step integrator from ``scipy.integrate.solve_ivp``.

    ``method`` is "LSODA" (switches between Adams and BDF automatically), "BDF" or "Radau".
    Only for continuous flight software (laws evaluated inside the derivative): seed A §4.4
    showed that an explicit adaptive Runge–Kutta stalls on the formation-feedback gains.
    ``compiled=False`` keeps the plain-numpy derivative even where the model has a compiled one
    (seed A's continuous pipeline, :mod:`satform.sim.vs_kernel`).
    """

    method: str = "LSODA"
    rtol: float = 1e-9
    atol: float = 1e-9
    max_step_s: float = float("inf")
    compiled: bool = True  # use the model's compiled derivative when it has one (same to round-off)
    name: str = field(default="stiff", init=False)

    def describe(self) -> dict:
        return {"name": self.method.lower(), "rtol": self.rtol, "atol": self.atol,
                "max_step_s": self.max_step_s}
