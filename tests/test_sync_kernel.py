"""The compiled seed B path (satform.control.sync_kernel) against the plain-numpy path.

The kernel follows the seed B pipeline's sample (sensors → adaptive or PD law → saturation)
and the plant's derivative formula for formula and consumes the same sensor normals from the
same NoiseStreams, so the two paths agree to round-off; the tolerance 1e-9 relative (per
variable, to its largest magnitude) is the issue's. Measured over these tests' configurations
(400 steps; noise, gravity gradient, disturbance, saturation): ≤ 1e-14 on the rates, ≤ 3e-15 on
the attitudes, ≤ 3e-16 on k_ω and ≤ 2.2e-13 on the torque (a difference of terms up to k_q = 600
times the errors).
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np
import pytest

import satform
from satform.control import sync_kernel
from satform.control.attitude_sync import advance_k_omega, h_floor
from satform.frames import R_EARTH, CircularOrbit, LVLHFrame
from satform.fsw.controllers.attitude_sync import AdaptiveSync
from satform.fsw.sensors import NoiseStreams
from satform.scenario.build import build
from satform.scenario.loader import validate_scenario
from satform.scenario.schema import ScenarioWarning
from satform.sim import compiled
from satform.sim.engine import SimulationError, run_model

RTOL = 1e-9
SHORT = ["duration_s=20"]  # 400 steps of 0.05 s, 200 samples of the law


NO_ENVIRONMENT = "<no orbit, no environment torques>"


def _scenario(overrides, name="attitude-sync"):
    """The built-in ``name`` with ``overrides``; NO_ENVIRONMENT among them removes its [orbit] and
    torque models (which --set cannot: a table that nothing reads is refused)."""
    from satform.scenario.loader import scenario_data, scenario_text, validate_scenario
    overrides = list(overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        if NO_ENVIRONMENT not in overrides:
            return satform.load_scenario(name, overrides)
        data = scenario_data(scenario_text(name), name, [o for o in overrides if o != NO_ENVIRONMENT])
        del data["orbit"], data["environment"]
        return validate_scenario(data, name)


def _build(overrides, batch, name="attitude-sync"):
    """A fresh build (fresh noise streams) of ``name``, unbatched or with ``batch`` runs."""
    sc = _scenario(overrides, name)
    with warnings.catch_warnings():  # J1 of seed B is not a physical inertia
        warnings.simplefilter("ignore", ScenarioWarning)
        return sc, build(sc, batch_seeds=None if batch is None else [sc.seed + 11 * k for k in range(batch)])


def _both(overrides, batch, progress=None, name="attitude-sync"):
    """(compiled, numpy) trajectories of two identical builds."""
    out = []
    for on in (True, False):
        sc, b = _build(overrides, batch, name)
        out.append(run_model(b.model, sc.duration_s, integrator=b.integrator, record_interval_s=sc.record_interval_s,
                             compiled=on, progress=progress if on else None))
    return out


def _relative_gap(got, ref) -> float:
    return float(np.abs(got - ref).max() / max(np.abs(ref).max(), 1e-300))


def _memory_arrays(memory, stages) -> list[tuple[str, np.ndarray]]:
    """(name, array) of every array in the final memory of the given pipeline stages."""
    out = []
    for key in stages:
        slot = memory.stages[key]
        for field, value in ([] if slot is None else vars(slot).items()):
            if value is not None:
                out.append((f"{key}.{field}", np.asarray(value)))
    return out


def _assert_memory_agrees(fast, slow, stages) -> None:
    got, ref = _memory_arrays(fast.final_memory, stages), _memory_arrays(slow.final_memory, stages)
    assert [n for n, _ in got] == [n for n, _ in ref]
    for (name, g), (_, r) in zip(got, ref):
        assert g.shape == r.shape and _relative_gap(g, r) <= RTOL, (name, _relative_gap(g, r))


def _assert_agree(fast, slow) -> None:
    assert fast.stats["kernel"] == "numba" and slow.stats["kernel"] == "numpy"
    assert fast.stats["compiled_path"].startswith("numba kernel 'attitude_sync'"), fast.stats["compiled_path"]
    assert slow.stats["compiled_path"].startswith("numpy"), slow.stats["compiled_path"]
    assert set(fast.records) == set(slow.records)
    np.testing.assert_array_equal(fast.times, slow.times)
    for name, ref in slow.records.items():
        assert fast.records[name].shape == ref.shape, name
        assert _relative_gap(fast.records[name], ref) <= RTOL, (name, _relative_gap(fast.records[name], ref))
    # the final gains (next and used) and the last measurements
    _assert_memory_agrees(fast, slow, ("controller", "sensors.1"))


# --------------------------------------------------------------------------- kernel vs numpy
@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("law", ["adaptive", "pd"])
def test_compiled_agrees_with_numpy(law, batch):
    """Noise, gravity gradient, the per-run disturbance and the 5 N·m clip all act."""
    name = "attitude-sync-pd" if law == "pd" else "attitude-sync"  # PD: k_q = 600, k_omega = 50
    fast, slow = _both(SHORT, batch, name=name)
    _assert_agree(fast, slow)
    rec = fast.records
    assert np.abs(rec["torque"]).max() == pytest.approx(5.0)  # saturated at times
    assert np.abs(rec["measured_mrp"] - rec["mrp"]).max() > 1e-3  # noisy sensors
    k = rec["k_omega"]
    if law == "adaptive":
        assert np.all(np.diff(k, axis=0) <= 0) and np.any(np.diff(k, axis=0) < -1.0)  # the gain adapts
    else:
        assert np.all(k == k[0])
    if batch is not None:  # the runs differ (own noise and disturbance)
        assert np.abs(rec["angular_velocity"][:, 0] - rec["angular_velocity"][:, 1]).max() > 1e-6


def test_compiled_final_memory_holds_the_last_torque():
    """The actuators' final memory (the torque held at the end) is the same on both paths."""
    fast, slow = _both(SHORT, 2)
    _assert_memory_agrees(fast, slow, ("actuators",))


@pytest.mark.parametrize("overrides", [
    ["attitude_parameters='mrp'"],
    ["shapers.1.mode='scale'"],
    ["shapers.1.torque_Nm=1e9", "sensors=[{type = 'ideal'}]"],
    [NO_ENVIRONMENT],
], ids=["mrp", "scale", "unsaturated-perfect-sensors", "no-environment"])
def test_compiled_agrees_with_numpy_on_the_options(overrides):
    fast, slow = _both(SHORT + overrides, 2)
    _assert_agree(fast, slow)


def _simulate_both(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        on = satform.simulate(satform.load_scenario(name))
        off = satform.simulate(satform.load_scenario(name, ["integrator.compiled=false"]))
    assert on.summary["integrator"]["kernel"] == "numba"
    assert on.summary["integrator"]["compiled_path"].startswith("numba kernel 'attitude_sync'")
    assert off.summary["integrator"]["kernel"] == "numpy"
    assert off.summary["integrator"]["compiled_path"].startswith("numpy: the compiled path is turned off")
    assert on.summary["metrics"].keys() == off.summary["metrics"].keys()
    return on, off


FINAL_ERRORS = ("final_tracking_error_mrp", "tracking_error_norm_final", "sync_error_norm_final", "uub_bound",
                "tracking_error_norm_max_after_settling", "max_torque_per_axis_Nm")


@pytest.mark.slow
def test_full_scenario_metrics_agree_and_compiled_can_be_switched_off():
    """The shipped 150 s attitude-sync: the same summary metrics on either path (measured: the
    rates differ by ≤ 1e-14 relative over the whole run)."""
    on, off = _simulate_both("attitude-sync")
    a, b = on.summary["metrics"], off.summary["metrics"]
    assert a["settling_time_s"] == b["settling_time_s"] is not None
    for key in FINAL_ERRORS:
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-15), key
    np.testing.assert_allclose(a["k_omega_final"], b["k_omega_final"], rtol=1e-9)


@pytest.mark.slow
def test_pd_baseline_amplifies_round_off_alike_on_both_paths():
    """The saturated PD baseline (attitude-sync-pd) is sensitive to round-off: a gap of 1e-17
    grows about tenfold every 10 s (measured: 6e-15 at 20 s, 4e-10 at 80 s, 1e-5 at 150 s), so
    its full-run metrics agree only to ~1e-5; over the first 20 s the paths agree to 1e-12."""
    on, off = _simulate_both("attitude-sync-pd")
    early = on.dataset.time.values <= 20.0
    for name in ("angular_velocity", "attitude", "torque", "k_omega"):
        got, ref = on.dataset[name].values[early], off.dataset[name].values[early]
        assert _relative_gap(got, ref) <= 1e-12, name
    a, b = on.summary["metrics"], off.summary["metrics"]
    assert a["settling_time_s"] is None and b["settling_time_s"] is None
    for key in FINAL_ERRORS:
        assert a[key] == pytest.approx(b[key], rel=1e-3), key


# --------------------------------------------------------------------------- pieces
def test_noise_draw_many_is_the_same_stream_as_draw():
    a, b = NoiseStreams([3, 4], (2, 4, 3), block=5), NoiseStreams([3, 4], (2, 4, 3), block=5)
    one_by_one = np.stack([a.draw() for _ in range(13)])
    many = np.concatenate([b.draw_many(2), b.draw_many(0), b.draw_many(7), b.draw_many(4)])  # across blocks
    np.testing.assert_array_equal(many, one_by_one)
    assert many.shape == (13, 2, 2, 4, 3)
    np.testing.assert_array_equal(a.draw(), b.draw_many(1)[0])  # and they stay in step


def _gain_cases():
    """(k, n_q, n_w, λ, k_q λ_max(L), dt): away from the floor, landing on it, below it, r ≈ c
    (c = (k_q λ_max(L))², r = 9 at zero errors), c = 0."""
    rng = np.random.default_rng(8)
    eps = 0.16
    out = []
    for _ in range(40):
        n_q, n_w, lam = rng.uniform(0.01, 1.2), rng.uniform(0.0, 0.3), rng.uniform(60, 130)
        h = float(h_floor(n_q, eps, lam))
        out.append((h + rng.uniform(0.01, 200.0), n_q, n_w, lam, 50.0 * 4.0, rng.choice([1e-3, 0.1, 5.0])))
    out.append((float(h_floor(0.1, eps, 100.0)) - 1.0, 0.1, 0.01, 100.0, 200.0, 0.1))  # below the floor
    h0 = float(h_floor(0.0, eps, 100.0))
    out += [(h0 + 30.0, 0.0, 0.0, 100.0, 3.0 * np.sqrt(1 + 3e-6), 0.05),  # r ≈ c band
            (h0 + 30.0, 0.0, 0.0, 100.0, 0.0, 0.05)]  # no graph, c = 0
    return eps, out


def test_scalar_gain_step_matches_advance_k_omega():
    """The eq. 58 step, one satellite at a time, against the vectorized reference."""
    eps, cases = _gain_cases()
    landed = moved = 0
    for k, n_q, n_w, lam, k_q_lam_L, dt in cases:
        # advance_k_omega adds m_q, m_w to the error norms: give e_q, e_w of those norms and m = 0
        e_q, e_w = np.array([[n_q, 0.0, 0.0]]), np.array([[0.0, n_w, 0.0]])
        ref = advance_k_omega(np.array([k]), dt, e_q, e_w, eps, np.array([lam]), k_q_lam_L, 1.0)[0]
        c = float((np.asarray(k_q_lam_L, dtype=float) * 1.0) ** 2)  # as the reference forms c
        got = sync_kernel.advance_gain(k, dt, n_q, n_w, eps, lam, c)
        assert got == pytest.approx(ref, rel=1e-13, abs=0.0), (k, n_q, n_w, lam, c, dt)
        h = float(h_floor(n_q, eps, lam))
        landed += got == h
        moved += h < got < k
    assert landed >= 3 and moved >= 10  # both branches exercised


# --------------------------------------------------------------------------- which path runs
_EYE = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def _small_scenario(*, torques=(), **top):
    """Two unit-inertia satellites on a line graph under the adaptive law (k_q = 50,
    k_ω(0) = 20, ε = 0.1), ideal sensors, a 5 N·m clip, 10 Hz; ``top``: top-level keys."""
    data = {
        "name": "small-sync", "duration_s": 1.0, "record_interval_s": 0.1,
        "integrator": {"method": "rk4", "step_s": 0.05}, "flight_software": {"period_s": 0.1},
        "network": {"type": "graph", "topology": "line"}, "guidance": {"type": "attitude_targets"},
        "controller": {"type": "adaptive_sync", "k_q": 50.0, "k_omega0": 20.0, "epsilon": 0.1},
        "shapers": [{"type": "saturation", "torque_Nm": 5.0}],
        "satellite_defaults": {"mass_kg": 1.0, "inertia_kg_m2": _EYE, "desired_mrp": [0.0, 0.0, 0.0]},
        "satellites": [{"angular_velocity_rad_s": [0.01, 0.01, 0.01]}, {"angular_velocity_rad_s": [0.01, 0.01, 0.01]}],
        **top,
    }
    if torques:
        data["orbit"] = {"altitude_m": 400e3}
        data["environment"] = {"torques": list(torques)}
    return validate_scenario(data, "small-sync")


def _choose(scenario):
    b = build(scenario)
    return compiled.choose(b.model, round(scenario.flight_software.period_s / scenario.integrator.step_s))


class _CustomSync(AdaptiveSync):
    """A user's subclass of the adaptive law: it may compute anything, so no kernel of its parent."""


def test_unsupported_configurations_return_none():
    kernel, why = _choose(_small_scenario())
    assert kernel is compiled.KERNELS["attitude_sync"], why
    # the Earth-centred frame
    eci = _small_scenario(reference_frame="earth_centred_inertial")
    for sat in eci.satellites:  # positions from the Earth's centre: put them in orbit
        sat.position_m = [7.0e6, 0.0, 0.0]
    kernel, why = _choose(eci)
    assert kernel is None and why == "numpy: reference frame 'inertial' (origin at the Earth's centre) has no compiled form", why
    # a rotating frame (attitude targets refuse one in a scenario: put it in the plant)
    b = build(_small_scenario())
    b.model.plant = dataclasses.replace(b.model.plant, frame=LVLHFrame(CircularOrbit(R_EARTH + 400e3)))
    kernel, why = compiled.choose(b.model, 2)
    assert kernel is None and why == "numpy: reference frame 'lvlh' has no compiled form", why
    # a subclass of the controller
    b = build(_small_scenario())
    custom = object.__new__(_CustomSync)
    custom.__dict__.update(vars(b.model.fsw.controller))
    b.model.fsw.controller = custom
    kernel, why = compiled.choose(b.model, 2)
    assert kernel is None and why == "numpy: controller type 'adaptive_sync' has no compiled form", why


_USER_TORQUE = """
import numpy as np

from satform.dynamics.torques import GravityGradient


class GravityGradientAndStuckThruster(GravityGradient):
    \"\"\"The gravity gradient plus a constant body torque (a user's model).\"\"\"

    def torque(self, t, s):
        return super().torque(t, s) + np.array([0.0, 0.0, 0.1])
"""


def test_a_torque_model_subclass_runs_the_numpy_path_with_its_torque(tmp_path):
    """A user's class that inherits GravityGradient and adds a torque has no compiled form
    (deny by default): the run takes the numpy path, where its torque acts. (0.1 ran such a
    subclass in the kernel, silently without its extra torque.) The bodies are spheres at their
    targets and at rest, so the gravity gradient alone leaves them exactly at rest."""
    path = tmp_path / "user_torques.py"
    path.write_text(_USER_TORQUE)
    rest = {"satellites": [{}, {}]}
    plain = satform.simulate(_small_scenario(torques=[{"type": "gravity_gradient"}], **rest))
    assert plain.summary["integrator"]["kernel"] == "numba"
    assert plain.summary["integrator"]["compiled_path"].startswith("numba kernel 'attitude_sync'")
    assert np.all(plain.dataset.angular_velocity.values == 0.0)
    user = satform.simulate(_small_scenario(
        torques=[{"type": "python", "class": f"{path}:GravityGradientAndStuckThruster"}], **rest))
    assert user.summary["integrator"]["kernel"] == "numpy"
    why = user.summary["integrator"]["compiled_path"]
    assert why.startswith("numpy: environment.torques.1") and "has no compiled form" in why, why
    final_rate = np.linalg.norm(user.dataset.angular_velocity.values[-1], axis=-1)
    assert np.all(final_rate > 1e-4), final_rate  # rad/s: the extra torque turns them


def test_progress_reports_and_chunks_give_the_same_run(monkeypatch):
    """Progress cuts the run into kernel calls (and at most MAX_SAMPLES_PER_CALL samples each):
    the same records as one call."""
    calls = []
    run = ["duration_s=4"]  # 80 steps: 8 progress reports every 10 steps (each kernel call costs ~30 ms)
    monkeypatch.setattr(sync_kernel, "MAX_SAMPLES_PER_CALL", 3)  # 6 steps: each 10-step report cut in two
    chunked, _ = _both(run, 2, progress=lambda t, total: calls.append(t))
    monkeypatch.setattr(sync_kernel, "MAX_SAMPLES_PER_CALL", 10_000)
    sc, b = _build(run, 2)
    whole = run_model(b.model, sc.duration_s, integrator=b.integrator, record_interval_s=sc.record_interval_s)
    assert chunked.stats["kernel"] == whole.stats["kernel"] == "numba"
    assert len(calls) == 16 and calls[-1] == 4.0 and calls == sorted(calls)
    for name in whole.records:
        np.testing.assert_array_equal(chunked.records[name], whole.records[name])


def test_a_non_finite_state_is_reported():
    sc, b = _build(SHORT, 2)
    x0 = b.model._x0_plant.copy()
    s = b.model.plant.split(x0)
    s.angular_velocity[1] = 1e200  # run 2 spins up beyond float range
    b.model._x0_plant = b.model.plant.join(s)
    with pytest.raises(SimulationError, match="non-finite"):
        run_model(b.model, sc.duration_s, integrator=b.integrator, record_interval_s=sc.record_interval_s)


def test_warm_up_compiles_or_loads_the_kernel(monkeypatch):
    """warm_up runs a tiny scenario through the kernel (it raises unless the compiled path ran)."""
    import math

    import satform.sim.compiled
    seconds = sync_kernel.warm_up()
    assert math.isfinite(seconds) and seconds > 0.0
    assert sync_kernel.entry_point(True).signatures  # the warm-up scenario has the gravity gradient
    monkeypatch.setattr(satform.sim.compiled, "choose", lambda model, every: (None, "numpy: refused by the test"))
    with pytest.raises(RuntimeError, match="warm-up scenario of 'attitude_sync' did not take the compiled path"):
        sync_kernel.warm_up()


def test_stale_cache_index_is_dropped_when_a_dependency_is_newer(tmp_path):
    from satform.sim import jit
    from satform.sim.jit import drop_stale_numba_cache

    t = os.stat(jit.__file__).st_mtime  # the compile options' file is a dependency of every kernel
    module, dep, cache = tmp_path / "kern.py", tmp_path / "dep.py", tmp_path / "__pycache__"
    cache.mkdir()
    for p in (module, dep):
        p.write_text("")
    old, other = cache / "kern.f-10.py311.nbi", cache / "other.f-3.py311.nbi"
    for p in (old, other, cache / "kern.f-10.py311.1.nbc"):
        p.write_text("")
        os.utime(p, (t + 2.0, t + 2.0))
    os.utime(dep, (t + 1.0, t + 1.0))
    assert drop_stale_numba_cache(str(module), [str(dep)]) == 0 and old.exists()  # cache newer than dep
    os.utime(dep, (t + 3.0, t + 3.0))
    assert drop_stale_numba_cache(str(module), [str(dep)]) == 1
    assert not old.exists() and other.exists()  # only this module's index
