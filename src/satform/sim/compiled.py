"""The compiled path: which numba kernel runs a model, and the adapters that feed it.

Deny by default (DESIGN part C): a run takes a compiled kernel only when *every* component of it
— the plant's frame, force and torque models and devices, and every flight-software stage —
declares that kernel among its compiled forms (:func:`satform.components.registry.compiled_forms`,
which counts only what a class declares itself, so a subclass or a user's class never inherits
one), and the kernel accepts the configuration. Otherwise the numpy path runs, and the reason is
recorded (``summary["integrator"]["compiled_path"]``).

Kernels:

* ``rigid_bodies`` (:mod:`satform.sim.kernels`) — independent rigid bodies in an inertial frame,
  no forces or torques, with no control or the MRP feedback regulator, a torque clip;
* ``attitude_sync`` (:mod:`satform.control.sync_kernel`) — seed B's flight software (noisy or
  ideal sensors, graph network, adaptive or PD law, saturation) with gravity gradient and the
  bounded disturbance, B runs × N satellites.

Two more kernels run under the engine rather than instead of it: the plant between flight-software
samples (:mod:`satform.sim.plant_kernel`, form ``plant``) and seed A's continuous pipeline for the
stiff solver (:mod:`satform.sim.vs_kernel`, form ``vs_continuous``).

Each kernel reproduces the numpy path's records to round-off (``tests/test_compiled.py``, a test
parametrised over the registry, checks every compiled form against its array twin).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np

from ..components.registry import compiled_forms
from ..dynamics.plant import Plant, PlantState
from ..frames import CircularOrbit, InertialFrame

__all__ = ["KERNELS", "choose", "frame_forms", "warm_up_scenario", "sync_law_arrays", "will_compile", "run_kernel"]

log = logging.getLogger("satform")


def _dispatcher(kernel, model):
    if kernel.name == "rigid_bodies":
        from . import kernels
        return kernels.rigid_body_rk4
    from ..control import sync_kernel
    from ..dynamics.torques import GravityGradient
    return sync_kernel.entry_point(_one(model.plant.torques, GravityGradient) is not None)


def will_compile(kernel, model) -> bool:
    """Whether running ``kernel`` on ``model`` compiles it (not in this process yet, nor in
    numba's cache)."""
    return dispatcher_will_compile(_dispatcher(kernel, model))


def dispatcher_will_compile(fn) -> bool:
    """Whether calling the numba function ``fn`` compiles it: not in this process yet, nor in
    numba's cache for its current source (wherever numba keeps it: beside the source, or in
    ``NUMBA_CACHE_DIR``)."""
    if fn.signatures:
        return False
    try:  # numba's own index of the cache: empty when missing or stale (the source changed)
        return not fn._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 (a private numba API: fall back to the files beside the source)
        pass
    source = Path(fn.py_func.__code__.co_filename)
    cached = (source.parent / "__pycache__").glob(f"{source.stem}.{fn.py_func.__name__}-*.nbi")
    return not any(True for _ in cached)


def run_kernel(kernel, model, *args):
    """``kernel.run(model, *args)``, saying (log level INFO, logger "satform") when it compiles the
    kernel first — once per machine — and how long that took."""
    compiling = will_compile(kernel, model)
    if compiling:
        log.info("compiling the numba kernel %r (the first run on this machine does it once; later runs load it)…",
                 kernel.name)
    start = time.perf_counter()
    out = kernel.run(model, *args)
    if compiling:
        log.info("compiled the numba kernel %r in %.1f s (the run included)", kernel.name, time.perf_counter() - start)
    return out


def frame_forms(frame) -> frozenset[str]:
    """The kernels that implement a frame: the inertial frame whose origin follows the reference
    orbit (or is fixed in deep space), the orbit circular; not the rotating LVLH or the
    Earth-centred frame."""
    circular = frame.orbit is None or isinstance(frame.orbit, CircularOrbit)
    if type(frame) is InertialFrame and frame.origin == "reference" and circular:
        return frozenset(KERNELS)
    return frozenset()


def _forms_of_run(model) -> list[tuple[str, frozenset[str]]]:
    """(description, kernels) of the frame, the plant and every component of a model."""
    plant = model.plant
    frame = plant.frame
    origin = " (origin at the Earth's centre)" if getattr(frame, "origin", None) == "earth" else ""
    rows = [(f"reference frame {frame.name!r}{origin}", frame_forms(frame)),
            ("plant", frozenset(KERNELS) if type(plant) is Plant else frozenset())]
    for c in model.components:
        rows.append((c.describe() if hasattr(c, "describe") else type(c).__name__, compiled_forms(c)))
    return rows


def choose(model, sample_every: int):
    """The kernel that runs ``model``, or None; and the reason, in words."""
    common = frozenset(KERNELS)
    for what, forms in _forms_of_run(model):
        forms = forms & frozenset(KERNELS)  # the whole-run kernels (the plant kernel is the engine's)
        if not forms:
            return None, f"numpy: {what} has no compiled form"
        common &= forms
    if not common:
        return None, "numpy: no compiled kernel implements every component together"
    refusals = []
    for name in KERNELS:
        if name not in common:
            continue
        kernel = KERNELS[name]
        why = kernel.refuses(model, sample_every)
        if why is None:
            return kernel, f"numba kernel {name!r}: every component has its compiled form"
        refusals.append(f"{name}: {why}")
    return None, "numpy: " + "; ".join(refusals)


def _one(components, cls):
    found = [c for c in components if type(c) is cls]
    return found[0] if found else None


class _RigidBodies:
    """Adapter of :func:`satform.sim.kernels.run_rigid_bodies`."""

    name = "rigid_bodies"

    @staticmethod
    def refuses(model, sample_every: int) -> str | None:
        from ..fsw.controllers.mrp_feedback import MRPFeedback
        from ..fsw.shapers import Saturation
        fsw = model.fsw
        sats = [s for s in fsw.shapers if isinstance(s, Saturation)]
        if len(sats) > 1 or any(s.mode != "clip" or s.force_N is not None for s in sats):
            return "one torque clip at most"
        if isinstance(fsw.controller, MRPFeedback) and not sample_every:
            return "the MRP feedback regulator is sampled"
        if model.fsw.extra_size:
            return "continuous flight-software states"
        return None

    @staticmethod
    def run(model, x0, duration_s, step_s, record_every, sample_every, progress):
        from ..fsw.controllers.mrp_feedback import MRPFeedback
        from ..fsw.shapers import Saturation
        from . import kernels
        fsw = model.fsw
        law = None
        if isinstance(fsw.controller, MRPFeedback):
            sat = _one(fsw.shapers, Saturation)
            law = kernels.MRPFeedbackLaw(fsw.guidance.desired_mrp, fsw.controller.K, fsw.controller.P,
                                         None if sat is None else sat.torque_Nm)
        times, rec, torque = kernels.run_rigid_bodies(model.plant, x0, duration_s, step_s, record_every,
                                                      sample_every if law is not None else 0, law, progress)
        s = PlantState(rec["position"], rec["velocity"], rec["attitude"], rec["angular_velocity"])
        rec.update(fsw.truth_outputs(s))
        return times, rec, _held_torque_memory(fsw, torque, _last_sample_time(duration_s, step_s, sample_every))


class _AttitudeSync:
    """Adapter of :func:`satform.control.sync_kernel.run_attitude_sync`."""

    name = "attitude_sync"

    @staticmethod
    def refuses(model, sample_every: int) -> str | None:
        from ..dynamics.torques import Disturbance, GravityGradient
        from ..fsw.shapers import Saturation
        fsw = model.fsw
        if not sample_every:
            return "seed B's flight software is sampled"
        if len([s for s in fsw.shapers if isinstance(s, Saturation)]) > 1:
            return "one saturation at most"
        if any(s.force_N is not None for s in fsw.shapers if isinstance(s, Saturation)):
            return "no force saturation (no force)"
        for cls in (GravityGradient, Disturbance):
            if len([t for t in model.plant.torques if type(t) is cls]) > 1:
                return f"one {cls.type_name} torque at most"
        if len(fsw.sensors) != 1:
            return "one sensor"
        return None

    @staticmethod
    def run(model, x0, duration_s, step_s, record_every, sample_every, progress):
        from ..control import sync_kernel
        from ..dynamics.torques import Disturbance, GravityGradient
        from ..fsw.sensors import AttitudeRateSensor
        from . import environment_kernels as envk
        fsw, plant = model.fsw, model.plant
        batch = x0.shape[0] if x0.ndim == 2 else 1
        env = envk.environment_arrays(plant.n_satellites, batch, _one(plant.torques, GravityGradient),
                                      _one(plant.torques, Disturbance))
        law = sync_law_arrays(fsw)
        memory = fsw.initial_memory()
        ctrl = memory.stages[fsw.controller.key]
        lead = (batch,) if x0.ndim == 2 else ()
        n = plant.n_satellites
        k0 = ctrl.k_omega if ctrl.k_omega is not None else np.zeros(lead + (n,))
        z = np.zeros(lead + (n, 3))
        sensor = fsw.sensors[0]
        noise = sensor.noise if isinstance(sensor, AttitudeRateSensor) else None
        times, rec, final = sync_kernel.run_attitude_sync(plant, env, x0, duration_s, step_s, record_every,
                                                          sample_every, law, (k0, z, z.copy(), z.copy(), k0.copy()),
                                                          noise, progress)
        s = PlantState(rec["position"], rec["velocity"], rec["attitude"], rec["angular_velocity"])
        if noise is None:  # an ideal sensor records nothing
            rec.pop("measured_mrp"), rec.pop("measured_angular_velocity")
        rec.update(fsw.truth_outputs(s))
        return times, rec, _final_memory(fsw, memory, final, _last_sample_time(duration_s, step_s, sample_every))


def _last_sample_time(duration_s: float, step_s: float, sample_every: int) -> float:
    """Time (s) of the last sample of a run (the one whose command is held at the end)."""
    if not sample_every:
        return 0.0
    n_steps = int(round(duration_s / step_s))
    return (n_steps // sample_every) * sample_every * step_s


def _held_torque_memory(fsw, torque: np.ndarray, t_sample: float, memory=None):
    """The flight software's final memory after a compiled run: the held torque in the ideal
    actuator's memory, the time of the last sample (what the numpy path would hold)."""
    from ..fsw.actuators import HeldCommand
    memory = memory if memory is not None else fsw.initial_memory()
    if memory is None:
        return None
    memory.stages[fsw.actuator.key] = HeldCommand(None, torque, None)
    memory.t_sample = t_sample
    return memory


def _final_memory(fsw, memory, final, t_sample: float):
    from ..fsw.controllers.attitude_sync import SyncMemory
    from ..fsw.sensors import MeasuredAttitude
    k_omega, torque, mrp, rate, k_used = final
    memory.stages[fsw.controller.key] = SyncMemory(k_omega, k_used)
    if isinstance(memory.stages.get(fsw.sensors[0].key), MeasuredAttitude):
        memory.stages[fsw.sensors[0].key] = MeasuredAttitude(mrp, rate)
    return _held_torque_memory(fsw, torque, t_sample, memory)


def sync_law_arrays(fsw):
    """The :class:`~satform.control.sync_kernel.SyncLawArrays` of a seed B pipeline."""
    from ..control import sync_kernel
    from ..fsw.controllers.attitude_sync import K_OMEGA0_MARGIN, AdaptiveSync
    from ..fsw.sensors import AttitudeRateSensor
    from ..fsw.shapers import Saturation
    ctrl, graph, sensor = fsw.controller, fsw.network.graph, fsw.sensors[0]
    adjacency = np.asarray(graph.adjacency.toarray() if hasattr(graph.adjacency, "toarray") else graph.adjacency,
                           dtype=float)
    sat = _one(fsw.shapers, Saturation)
    limit = None if sat is None or sat.torque_Nm is None else sat.torque_Nm
    noisy = isinstance(sensor, AttitudeRateSensor)
    adaptive = isinstance(ctrl, AdaptiveSync)
    return sync_kernel.SyncLawArrays(
        sync_kernel.LAW_ADAPTIVE if adaptive else sync_kernel.LAW_PD,
        np.array(fsw.guidance.desired_quat, dtype=float), np.array(adjacency), np.array(adjacency.sum(axis=1)),
        float(ctrl.k_q), float(ctrl.eps), np.array(ctrl.lam_J, dtype=float),
        float((np.asarray(ctrl.k_q, dtype=float) * graph.lambda_max) ** 2), float(ctrl.m_q), float(ctrl.m_w),
        float(ctrl.period_s), noisy, float(sensor.sigma_mrp) if noisy else 0.0,
        float(sensor.sigma_rate) if noisy else 0.0,
        sync_kernel.SATURATION[None if limit is None else sat.mode], math.inf if limit is None else float(limit),
        K_OMEGA0_MARGIN if adaptive and ctrl.k_omega0 is None else -1.0)


KERNELS = {"rigid_bodies": _RigidBodies, "attitude_sync": _AttitudeSync}

_WARM_UP = {
    "rigid_bodies": """name = "warm-up"
duration_s = 0.2
record_interval_s = 0.1
attitude_parameters = "mrp"
[integrator]
step_s = 0.1
[flight_software]
period_s = 0.1
[guidance]
type = "attitude_targets"
[controller]
type = "mrp_feedback"
[[satellites]]
mass_kg = 1.0
inertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
desired_mrp = [0.0, 0.0, 0.0]
""",
    "attitude_sync": """name = "warm-up"
duration_s = 0.2
record_interval_s = 0.1
attitude_parameters = "mrp"
[integrator]
step_s = 0.1
[flight_software]
period_s = 0.1
[orbit]
altitude_m = 400e3
[[environment.torques]]
type = "gravity_gradient"
[[sensors]]
type = "attitude_rate"
attitude_sigma_mrp = 0.005
[network]
type = "graph"
topology = "line"
[guidance]
type = "attitude_targets"
[controller]
type = "adaptive_sync"
[[shapers]]
type = "saturation"
torque_Nm = 5.0
[satellite_defaults]
mass_kg = 1.0
inertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
desired_mrp = [0.0, 0.0, 0.0]
[[satellites]]
[[satellites]]
""",
}


def warm_up_scenario(kernel: str) -> float:
    """Compile (or load from the cache) a kernel by running a tiny scenario through it; returns
    the seconds taken."""
    import time
    import tomllib

    from ..scenario.loader import validate_scenario
    from ..simulate import simulate
    start = time.perf_counter()
    result = simulate(validate_scenario(tomllib.loads(_WARM_UP[kernel]), f"warm-up of {kernel}"))
    used = result.summary["integrator"].get("kernel")
    if used != "numba":
        raise RuntimeError(f"the warm-up scenario of {kernel!r} did not take the compiled path: "
                           f"{result.summary['integrator'].get('compiled_path')}")
    return time.perf_counter() - start
