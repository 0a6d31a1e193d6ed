"""The simulation engine: advances a model (plant + flight software) and records it.

A *model* (see :class:`satform.sim.model.Model`) exposes

* ``initial_state()`` — the continuous state, ``(n,)`` or ``(B, n)`` for a batch;
* ``derivative(t, x, held)`` — ``dx/dt``; ``held`` is the zero-order-hold output of the
  sampled flight software (``None`` for continuous flight software);
* ``fsw_period_s`` — the flight software's sampling period, ``None`` when continuous;
* ``initial_memory()``, ``sample(t, x, memory)`` and ``hold(t_step, memory)`` — the sampled
  flight software: ``sample`` runs at each period, ``hold`` gives what the actuators apply
  over the integration step that starts at ``t_step``;
* ``normalize(x)`` — projections applied after each step (quaternion norm, MRP shadow set);
* ``record(t, x, memory, held)`` — a dict of arrays to store at a recording time;
* optionally ``compiled_run(duration_s, step_s, record_every, sample_every, progress)`` — the
  whole fixed-step RK4 run in a compiled kernel, returning ``(times, records, final memory)``
  with the records :meth:`record` would give, or None where the model has no kernel. RK4 uses
  it unless ``run_model(..., compiled=False)`` or ``RK4(compiled=False)``; ``stats["kernel"]``
  says which path ran ("numba", "numba-plant", "numba-pipeline" or "numpy") and
  ``stats["compiled_path"]`` why.

Without a whole-run kernel, a sampled model whose plant has the ``plant`` compiled form
(:mod:`satform.sim.plant_kernel`) runs this module's RK4 loop with the steps between events
(samples, records, the end) in that kernel, the flight software in Python ("numba-plant"). A
continuous model whose pipeline has the ``vs_continuous`` form (:mod:`satform.sim.vs_kernel`)
gives the stiff solver a compiled derivative, Jacobian and records ("numba-pipeline").

The engine knows nothing of any paper.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .integrators import RK4, Stiff

__all__ = ["Trajectory", "run_model", "SimulationError"]

ProgressCallback = Callable[[float, float], None]


class SimulationError(RuntimeError):
    """The integration failed (a solver error or a non-finite state)."""


@dataclass
class Trajectory:
    """What the engine recorded: times (T,), a dict of stacked arrays (T, ...), statistics."""

    times: np.ndarray
    records: dict[str, np.ndarray]
    integrator: dict
    stats: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    final_memory: object = None  # the sampled flight software's memory at the end


def _whole_multiple(value: float, step: float, what: str) -> int:
    k = value / step
    n = int(round(k))
    if n < 1 or abs(k - n) > 1e-9 * max(1.0, k):
        raise ValueError(f"{what} = {value} s must be a whole multiple of the step {step} s")
    return n


class _Recorder:
    def __init__(self) -> None:
        self.times: list[float] = []
        self.rows: list[dict[str, np.ndarray]] = []
        self.columns: dict[str, np.ndarray] | None = None  # records made stacked (T, ...) at once

    def set_columns(self, times, columns: dict[str, np.ndarray]) -> None:
        self.times, self.columns = [float(t) for t in times], columns

    def add(self, t: float, row: dict[str, np.ndarray]) -> None:
        self.times.append(t)
        self.rows.append(row)

    def stack(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Stacked (T, ...) arrays; each variable's rows are released as it is stacked, so the
        peak memory is the records plus one variable, not twice the records."""
        if self.columns is not None:
            return np.asarray(self.times), self.columns
        keys = list(self.rows[0].keys()) if self.rows else []
        return np.asarray(self.times), {k: np.stack([r.pop(k) for r in self.rows]) for k in keys}


def _check_finite(x: np.ndarray, t: float) -> None:
    if not np.all(np.isfinite(x)):
        raise SimulationError(f"the state became non-finite at t = {t:.6g} s")


def _rk4_step(model, t: float, x: np.ndarray, h: float, held) -> np.ndarray:
    """One classical RK4 step of length h from (t, x) with the actuator output ``held``."""
    k1 = model.derivative(t, x, held)
    k2 = model.derivative(t + 0.5 * h, x + 0.5 * h * k1, held)
    k3 = model.derivative(t + 0.5 * h, x + 0.5 * h * k2, held)
    k4 = model.derivative(t + h, x + h * k3, held)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _run_rk4(model, duration_s: float, integ: RK4, record_interval_s: float,
             progress: ProgressCallback | None, stepper=None) -> tuple[_Recorder, dict]:
    """The fixed-step RK4 run; with a ``stepper`` (:class:`satform.sim.plant_kernel.PlantStepper`)
    the steps between events (samples, records, the end) run in its compiled kernel, the same
    steps cut at the same switch times."""
    h = integ.step_s
    n_steps = _whole_multiple(duration_s, h, "duration_s")
    rec_every = _whole_multiple(record_interval_s, h, "record_interval_s")
    period = model.fsw_period_s
    sample_every = _whole_multiple(period, h, "the flight-software period") if period else 0
    x = model.normalize(np.array(model.initial_state(), dtype=float))
    memory = model.initial_memory()
    recorder = _Recorder()
    n_eval = 0
    k = 0
    while True:
        t = k * h
        if sample_every and k % sample_every == 0:
            memory = model.sample(t, x, memory)
        recording = k % rec_every == 0 or k == n_steps  # the final state is always recorded
        if stepper is None:
            held = model.hold(t, memory)
        elif recording:  # the compiled path needs the held output only to record it
            held = stepper.held_at(k, memory)
        if recording:
            recorder.add(t, model.record(t, x, memory, held))
            if progress is not None:
                progress(t, duration_s)
        if k == n_steps:
            break
        if stepper is not None:  # to the next event: a sample, a record or the end
            k_next = min(n_steps, (k // rec_every + 1) * rec_every, (k // sample_every + 1) * sample_every)
            n_eval += 4 * stepper.pieces_between(k, k_next, memory)
            x = stepper.advance(x, k, k_next, memory)
            k = k_next
            _check_finite(x, k * h)
            continue
        cuts = model.switch_times(t, t + h, memory) if sample_every else []
        if not cuts:
            x = model.normalize(_rk4_step(model, t, x, h, held))
        else:  # a thruster pulse ends inside the step: integrate each piece with its own output,
            # the one held inside it (at its middle: at a cut itself rounding may fall either side)
            for a, b in zip([t] + cuts, cuts + [t + h]):
                x = model.normalize(_rk4_step(model, a, x, b - a, model.hold(0.5 * (a + b), memory)))
            n_eval += 4 * len(cuts)
        n_eval += 4
        if k % 64 == 0:
            _check_finite(x, t + h)
        k += 1
    _check_finite(x, duration_s)
    return recorder, {"n_steps": n_steps, "n_derivative_evaluations": n_eval}, memory


def _run_compiled(model, duration_s: float, integ: RK4, record_interval_s: float,
                  progress: ProgressCallback | None):
    """The model's compiled RK4 run, or None when it has none (same checks as _run_rk4)."""
    run = getattr(model, "compiled_run", None)
    if run is None:
        return None
    h = integ.step_s
    n_steps = _whole_multiple(duration_s, h, "duration_s")
    rec_every = _whole_multiple(record_interval_s, h, "record_interval_s")
    period = model.fsw_period_s
    sample_every = _whole_multiple(period, h, "the flight-software period") if period else 0
    out = run(duration_s, h, rec_every, sample_every, progress)
    if out is None:
        return None
    times, records, memory = out
    stats = {"n_steps": n_steps, "n_derivative_evaluations": 4 * n_steps, "kernel": "numba"}
    return times, records, stats, memory


def _run_stiff(model, duration_s: float, integ: Stiff, record_interval_s: float,
               progress: ProgressCallback | None, pipeline=None) -> tuple[_Recorder, dict]:
    """The variable-step run; with a ``pipeline`` (:class:`satform.sim.vs_kernel.VSPipeline`) the
    derivative, the Jacobian and the records come from its compiled kernel."""
    if model.fsw_period_s is not None:
        raise ValueError(
            "integrator.method: a stiff integrator needs continuous flight software "
            "(flight_software.period_s unset); use rk4 for sampled flight software"
        )
    if not getattr(model, "normalize_is_continuous", True):
        raise ValueError(
            "attitude_parameters: a stiff integrator needs quaternion attitude (an MRP shadow "
            "switch is a jump it cannot step over); use rk4 or attitude_parameters = 'quaternion'"
        )
    from scipy.integrate import solve_ivp

    x0 = model.normalize(np.array(model.initial_state(), dtype=float))
    shape = x0.shape
    n_rec = int(math.floor(duration_s / record_interval_s + 1e-9))
    t_eval = np.arange(n_rec + 1) * record_interval_s
    if t_eval[-1] < duration_s - 1e-9:
        t_eval = np.append(t_eval, duration_s)
    last_report = [-np.inf]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        if progress is not None and t - last_report[0] >= record_interval_s:
            last_report[0] = t
            progress(min(t, duration_s), duration_s)
        if pipeline is not None:
            return pipeline.derivative(t, y)
        return model.derivative(t, model.normalize(y.reshape(shape)), None).ravel()

    def jac(t: float, y: np.ndarray) -> np.ndarray:
        if pipeline is not None:
            return pipeline.jacobian(t, y)
        return _batched_fd_jacobian(model, t, y, shape)

    # A variable-step solver can step over a discontinuity of the derivative (an actuator
    # outage switching on or off) without noticing: integrate piecewise between the
    # model's breakpoints, restarting the solver at each.
    edges = [0.0] + [b for b in getattr(model, "breakpoints", lambda: [])() if 0.0 < b < duration_s] + [duration_s]
    times, states, totals = [], [], {"nfev": 0, "njev": 0, "nlu": 0}
    y0 = x0.ravel()
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        last = k == len(edges) - 2
        inside = t_eval[(t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))]
        sol = solve_ivp(rhs, (a, b), y0, method=integ.method, t_eval=np.append(inside, b) if not last else inside,
                        rtol=integ.rtol, atol=integ.atol, max_step=integ.max_step_s, jac=jac)
        if not sol.success:
            raise SimulationError(f"{integ.method} failed: {sol.message}")
        for key in totals:
            totals[key] += int(getattr(sol, key))
        keep = sol.t if last else sol.t[:-1]
        times.extend(keep)
        states.extend(sol.y[:, i] for i in range(len(keep)))
        y0 = model.normalize(sol.y[:, -1].reshape(shape)).ravel()
    stats = {"n_derivative_evaluations": totals["nfev"], "n_jacobian_evaluations": totals["njev"],
             "n_lu_decompositions": totals["nlu"], "n_segments": len(edges) - 1, "message": str(sol.message)}
    memory = model.initial_memory()
    recorder = _Recorder()
    if pipeline is not None:  # every record from one call of the kernel
        recorder.set_columns(times, pipeline.records(np.asarray(times, dtype=float), np.stack(states)))
    else:
        for t, y in zip(times, states):
            x = model.normalize(y.reshape(shape))
            recorder.add(float(t), model.record(float(t), x, memory, None))
    if progress is not None:
        progress(duration_s, duration_s)
    return recorder, stats, memory


def _batched_fd_jacobian(model, t: float, y: np.ndarray, shape: tuple) -> np.ndarray:
    """Forward-difference Jacobian of the flat derivative in ONE batched model call.

    Models are vectorized over leading axes, so the n perturbed states are stacked on a new
    leading axis and evaluated together: the cost of a Jacobian is that of about two
    derivative calls instead of n + 1 (what a stiff solver's own finite differences cost).
    """
    n = y.size
    step = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(y), 1.0)
    perturbed = y[None, :] + np.diag(step)
    stacked = np.concatenate([y[None, :], perturbed]).reshape((n + 1,) + shape)
    f = model.derivative(t, model.normalize(stacked), None).reshape(n + 1, n)
    return ((f[1:] - f[0]) / step[:, None]).T


def _plant_stepper(model, integ: RK4):
    """The compiled plant's stepper for ``model`` (or None) and the reason, in words."""
    from .plant_kernel import PlantStepper

    if not hasattr(model, "plant"):
        return None, "the model has no plant"
    why = PlantStepper.refuses(model)
    if why is not None:
        return None, why
    sample_every = _whole_multiple(model.fsw_period_s, integ.step_s, "the flight-software period")
    return PlantStepper(model, integ.step_s, sample_every), \
        "numba plant kernel: the plant between samples compiled, the flight software in Python"


def _vs_pipeline(model, reason: str):
    """The compiled continuous pipeline of ``model`` (or None) and the compiled path's reason."""
    from .vs_kernel import VSPipeline

    why = VSPipeline.refuses(model)
    if why is not None:
        return None, f"{reason}; vs_continuous kernel: {why}"
    return VSPipeline(model), "numba vs_continuous kernel: the continuous pipeline's derivative, Jacobian and " \
        "records compiled, the stiff solver in scipy"


def run_model(model, duration_s: float, *, integrator: RK4 | Stiff, record_interval_s: float,
              progress: ProgressCallback | None = None, compiled: bool = True) -> Trajectory:
    """Advance ``model`` from t = 0 to ``duration_s`` and record it every ``record_interval_s``.

    With RK4, the model's compiled kernel (``model.compiled_run``) runs when it has one, unless
    ``compiled`` is False or the integrator says ``compiled=False``; it gives the numpy path's
    results to round-off. Returns a :class:`Trajectory` whose ``integrator`` field says which
    integrator ran with which settings and whose ``stats`` count the work done (steps,
    derivative evaluations) and name the path that ran (``stats["kernel"]``: "numba", "numba-plant",
    "numba-pipeline" or "numpy").
    """
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must be a positive finite number, got {duration_s}")
    from ..control import swarm_laws
    from .threads import configured_threads
    configured_threads()  # a bad SATFORM_THREADS is refused before the run, not at its first large kernel

    with swarm_laws.enabled(compiled and integrator.compiled):
        trajectory = _run(model, duration_s, integrator, record_interval_s, progress, compiled)
    laws = swarm_laws.used()
    if laws:
        trajectory.stats["compiled_path"] += f"; compiled swarm laws (N ≥ {swarm_laws.SWARM_MIN_N}): {', '.join(laws)}"
    return trajectory


def _run(model, duration_s: float, integrator, record_interval_s: float, progress, compiled: bool) -> Trajectory:
    start = _time.perf_counter()
    out = None
    if isinstance(integrator, RK4) and compiled and integrator.compiled:
        out = _run_compiled(model, duration_s, integrator, record_interval_s, progress)
        reason = getattr(model, "compiled_reason", "numpy: the model has no compiled form")
    elif not (compiled and integrator.compiled):
        reason = "numpy: the compiled path is turned off (integrator.compiled = false)"
    else:
        reason = f"numpy: the variable-step {integrator.describe()['name']} integrator has no whole-run kernel"
    if out is not None:
        times, records, stats, memory = out
    else:
        stepper = None
        if isinstance(integrator, RK4) and compiled and integrator.compiled:
            stepper, plant_reason = _plant_stepper(model, integrator)
            reason = f"{plant_reason}; no whole-run kernel: {reason.removeprefix('numpy: ')}" if stepper is not None \
                else f"{reason}; plant kernel: {plant_reason}"
        pipeline = None
        if isinstance(integrator, Stiff) and compiled and integrator.compiled:
            pipeline, reason = _vs_pipeline(model, reason)
        if isinstance(integrator, RK4):
            recorder, stats, memory = _run_rk4(model, duration_s, integrator, record_interval_s, progress, stepper)
        elif isinstance(integrator, Stiff):
            recorder, stats, memory = _run_stiff(model, duration_s, integrator, record_interval_s, progress,
                                                 pipeline)
        else:
            raise TypeError(f"unknown integrator {integrator!r}")
        times, records = recorder.stack()
        stats["kernel"] = "numba-plant" if stepper is not None else "numba-pipeline" if pipeline is not None \
            else "numpy"
    stats["compiled_path"] = reason
    wall = _time.perf_counter() - start
    return Trajectory(times, records, integrator.describe(), stats, wall, memory)
