"""The three components that prove the composable model's seams (drag, reaction wheels, LQR),
the design model, a user's own component, and the compiled path's deny-by-default rule."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import satform
from satform.attitude import quat_from_axis_angle, quat_to_matrix
from satform.dynamics.wheels import pyramid_axes
from satform.frames import MU_EARTH, R_EARTH
from satform.scenario.loader import validate_scenario

ROOT = Path(__file__).resolve().parents[1]
RIGID = 'inertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]'


def _run(text: str, **overrides):
    data = tomllib.loads(text)
    data.update(overrides)
    return satform.simulate(validate_scenario(data, "test"))


# ============================================================================ drag
def _drag_orbit(duration_s: float, rho: float, extra: str = "") -> str:
    r = R_EARTH + 400e3
    v = math.sqrt(MU_EARTH / r)
    return f"""
name = "drag"
duration_s = {duration_s}
record_interval_s = 20.0
reference_frame = "earth_centred_inertial"
[integrator]
step_s = 2.0
[[environment.forces]]
type = "two_body"
[[environment.forces]]
type = "drag"
area_m2 = 1.0
drag_coefficient = 2.2
density_kg_m3 = {rho}
co_rotating = false
{extra}
[[satellites]]
mass_kg = 10.0
{RIGID}
position_m = [{r!r}, 0.0, 0.0]
velocity_m_s = [0.0, {v!r}, 0.0]
"""


def test_drag_decays_a_circular_orbit_at_the_analytic_rate():
    """da/dt = −ρ (C_D A/m) √(μ a) for a circular orbit in a still atmosphere."""
    rho = 1e-11  # kg/m³ at 400 km: a fast decay, measurable over a third of an orbit
    res = _run(_drag_orbit(1840.0, rho))
    ds = res.dataset
    x, v, t = ds.position.values[:, 0], ds.velocity.values[:, 0], ds.time.values
    a = -MU_EARTH / (2.0 * (np.sum(v * v, axis=-1) / 2.0 - MU_EARTH / np.linalg.norm(x, axis=-1)))
    rate = np.polyfit(t, a, 1)[0]  # m/s
    analytic = -rho * 2.2 * 1.0 / 10.0 * math.sqrt(MU_EARTH * a[0])
    assert rate == pytest.approx(analytic, rel=2e-3)
    assert a[-1] < a[0] - 0.2  # m: it decayed


def test_drag_off_keeps_the_orbit():
    """The same orbit without drag keeps its semi-major axis (the decay is the drag's)."""
    text = _drag_orbit(920.0, 1e-11).replace('type = "drag"', 'type = "constant"\nacceleration_m_s2 = [0.0, 0.0, 0.0]')
    text = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("area_m2", "drag_coefficient", "density_kg_m3", "co_rotating")))
    ds = _run(text).dataset
    x, v = ds.position.values[:, 0], ds.velocity.values[:, 0]
    a = -MU_EARTH / (2.0 * (np.sum(v * v, axis=-1) / 2.0 - MU_EARTH / np.linalg.norm(x, axis=-1)))
    assert np.ptp(a) < 1e-3  # m


def test_flat_plate_area_follows_the_attitude():
    """The projected area of body-fixed plates is Σ A_f max(0, n̂_f·v̂): a plate facing the flow
    gives its whole area, turned by θ it gives cos θ, edge-on nothing."""
    from satform.dynamics.drag import Drag
    from satform.dynamics.plant import PlantState
    from satform.frames import InertialFrame

    drag = Drag(InertialFrame(origin="earth"), np.ones(3), np.full(3, 2.2), face_normals=[[1.0, 0.0, 0.0]],
                face_areas_m2=np.array([0.5]))
    turn = [quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(a)) for a in (0.0, 60.0, 90.0)]
    s = PlantState(np.zeros((3, 3)), np.zeros((3, 3)), np.array(turn), np.zeros((3, 3)))
    flow = np.tile([1.0, 0.0, 0.0], (3, 1))  # the air comes at the body along inertial x
    area = drag.area(s, flow)
    np.testing.assert_allclose(area, [0.5, 0.25, 0.0], atol=1e-15)


def test_differential_drag_separates_two_satellites_in_lvlh():
    """Two satellites side by side, one with ten times the area: the draggier one sinks, so it
    moves ahead along track (LVLH +x) and below (+z, nadir) of the other."""
    text = f"""
name = "differential-drag"
duration_s = 3000.0
record_interval_s = 100.0
reference_frame = "lvlh"
[integrator]
step_s = 5.0
[orbit]
altitude_m = 400e3
inclination_deg = 51.6
[[environment.forces]]
type = "two_body"
[[environment.forces]]
type = "drag"
area_m2 = [0.1, 1.0]
density_kg_m3 = 1e-11
[satellite_defaults]
mass_kg = 10.0
{RIGID}
[[satellites]]
position_m = [0.0, 0.0, 0.0]
[[satellites]]
position_m = [0.0, 0.0, 0.0]
"""
    ds = _run(text).dataset
    rel = ds.position.values[-1, 1] - ds.position.values[-1, 0]
    assert rel[2] > 0.1 and rel[0] > 1.0  # m: lower, and ahead


# ============================================================================ reaction wheels
_WHEELS = f"""
name = "wheels"
duration_s = 20.0
record_interval_s = 0.5
[integrator]
step_s = 0.01
[flight_software]
period_s = 0.1
[guidance]
type = "attitude_targets"
[controller]
type = "mrp_feedback"
K = 5.0
P = 20.0
[actuators]
type = "reaction_wheels"
layout = "pyramid"
spin_inertia_kg_m2 = 0.02
max_torque_Nm = 0.2
max_speed_rpm = 6000.0
initial_speed_rpm = [100.0, -200.0, 300.0, 50.0]
[[satellites]]
mass_kg = 100.0
inertia_kg_m2 = [[20.0, 0.5, 0.0], [0.5, 25.0, 0.3], [0.0, 0.3, 30.0]]
attitude_mrp = [0.3, -0.2, 0.1]
angular_velocity_rad_s = [0.02, -0.01, 0.03]
desired_mrp = [0.0, 0.0, 0.0]
"""


def _inertial_momentum(ds, spin_inertia: float) -> np.ndarray:
    """H = R(q) (J_B ω + G h), J_B = J − J_s G Gᵀ (body + wheels), inertial axes, (T, 3)."""
    G = pyramid_axes()
    J_B = ds.inertia.values[0] - spin_inertia * G @ G.T
    w, h, q = ds.angular_velocity.values[:, 0], ds.wheel_momentum.values[:, 0], ds.attitude.values[:, 0]
    return np.einsum("tij,tj->ti", quat_to_matrix(q), w @ J_B.T + h @ G.T)


def test_wheels_conserve_total_angular_momentum():
    """No external torque: the body and its wheels exchange momentum, the total is conserved."""
    res = _run(_WHEELS)
    ds = res.dataset
    H = _inertial_momentum(ds, 0.02)
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])
    assert np.abs(ds.wheel_momentum.values[-1] - ds.wheel_momentum.values[0]).max() > 0.05  # it did exchange
    assert res.summary["metrics"]["final_tracking_error_mrp"] < 0.5 * np.linalg.norm([0.3, -0.2, 0.1])
    assert res.summary["integrator"]["kernel"] == "numpy"


def test_wheel_speed_limit_shows_in_the_torque():
    """A wheel at its speed limit gives no more torque in that direction: the recorded body
    torque is −G u with that wheel's u = 0, and the wheels' momentum stops growing past it."""
    text = _WHEELS.replace("max_speed_rpm = 6000.0", "max_speed_rpm = 400.0").replace(
        "initial_speed_rpm = [100.0, -200.0, 300.0, 50.0]", "initial_speed_rpm = [390.0, -390.0, 390.0, -390.0]")
    ds = _run(text).dataset
    speed = ds.wheel_speed.values[:, 0]  # (T, 4) rad/s
    limit = 400.0 * np.pi / 30.0
    u = ds.wheel_torque.values[:, 0]
    at_limit = (np.abs(speed) >= limit) & (u != 0.0)
    assert not np.any(at_limit & (u * speed > 0))  # never pushed beyond the limit
    saturated = np.abs(speed) >= limit * (1 - 1e-9)
    assert saturated.any()  # the limit was reached
    G = pyramid_axes()
    np.testing.assert_allclose(ds.torque.values[:, 0], -u @ G.T, atol=1e-15)
    # the motor stops at the limit; the speed relative to the body still moves a little with the
    # body's rate, and by at most one step of motor acceleration (0.2 N·m / 0.02 kg·m² × 0.01 s)
    assert np.abs(speed).max() <= limit + 0.2 / 0.02 * 0.01 + 0.01


def test_wheels_have_a_figure_and_a_report_panel(tmp_path):
    """The reaction-wheel actuator offers a PNG and a report panel: drawn for a wheel run, with a
    line per wheel, and not for a run without wheels."""
    import base64

    from satform.outputs import write_outputs
    from satform.report.timeseries import timeseries_figures

    res = _run(_WHEELS)
    write_outputs(res, tmp_path / "run")
    assert (tmp_path / "run" / "figures" / "wheels.png").stat().st_size > 10_000
    assert 'id="ts-wheels"' in (tmp_path / "run" / "report.html").read_text(encoding="utf-8")
    panels = dict(timeseries_figures(res.dataset, res.summary))
    traces = panels["wheels"]["data"]
    assert len(traces) == 2 * 4  # speed and torque of 4 wheels of 1 satellite
    first = np.frombuffer(base64.b64decode(traces[0]["y"]["bdata"]), dtype="<f4")
    assert first[0] == pytest.approx(100.0, rel=1e-6)  # wheel 1 starts at 100 rpm, as configured
    assert traces[0]["line"]["dash"] != traces[1]["line"]["dash"]  # a dash pattern per wheel
    plain = satform.simulate(satform.load_scenario("tumbling", ["duration_s=1"]))
    assert "wheels" not in dict(timeseries_figures(plain.dataset, plain.summary))


def test_wheel_torque_limit():
    ds = _run(_WHEELS.replace("max_torque_Nm = 0.2", "max_torque_Nm = 0.01")).dataset
    assert np.abs(ds.wheel_torque.values).max() == pytest.approx(0.01)


# ============================================================================ LQR
def _lqr(duration_s: float, move_s: float, controller: str = 'type = "lqr"', step: float = 1.0) -> str:
    return f"""
name = "lqr-keeping"
duration_s = {duration_s}
record_interval_s = 10.0
reference_frame = "lvlh"
[integrator]
step_s = {step}
[flight_software]
period_s = {step}
[orbit]
altitude_m = 400e3
inclination_deg = 51.6
[[environment.forces]]
type = "two_body"
[[environment.forces]]
type = "constant"
acceleration_m_s2 = [0.0, 0.0, -1e-6]
satellites = [2]
[guidance]
type = "stations"
moves = [{{time_s = {move_s}, satellite = 2, station_m = [-200.0, 0.0, 0.0]}}]
[controller]
{controller}
[satellite_defaults]
mass_kg = 150.0
inertia_kg_m2 = [[25.0, 0.0, 0.0], [0.0, 25.0, 0.0], [0.0, 0.0, 25.0]]
[[satellites]]
position_m = [0.0, 0.0, 0.0]
[[satellites]]
position_m = [-100.0, 0.0, 0.0]
"""


def test_lqr_gain_stabilizes_the_cw_model():
    from satform.fsw.controllers.lqr import cw_matrices, lqr_gain
    n = 1.13e-3
    A, B = cw_matrices(n)
    K = lqr_gain(A, B, np.eye(6), 1e8 * np.eye(3))
    assert np.linalg.eigvals(A - B @ K).real.max() < 0
    # the CW matrices are the equations of satform's LVLH axes: Ẍ = 2nŻ, Ÿ = −n²Y, Z̈ = −2nẊ + 3n²Z
    x = np.array([1.0, 2.0, 3.0, 0.4, 0.5, 0.6])
    np.testing.assert_allclose((A @ x)[3:], [2 * n * 0.6, -n * n * 2.0, -2 * n * 0.4 + 3 * n * n * 3.0])


def test_lqr_holds_the_station_against_a_radial_disturbance():
    """Without control the 1e-6 m/s² radial push drifts the deputy away; with the LQR it stays
    within 0.5 m of its 100 m along-track station (exact nonlinear plant)."""
    free = _run(_lqr(2000.0, 2000.0, 'type = "none"', step=2.0)).dataset
    drift = np.linalg.norm(free.position.values[-1, 1] - [-100.0, 0.0, 0.0])
    held = _run(_lqr(2000.0, 2000.0, step=2.0))
    err = np.linalg.norm(held.dataset.position.values[:, 1] - [-100.0, 0.0, 0.0], axis=-1)
    assert drift > 1.0  # m
    assert err.max() < 0.5  # m


@pytest.mark.slow
def test_lqr_holds_then_moves_to_200_m():
    """Hold at 100 m for an orbit, then move to 200 m and hold there (error ≤ 0.5 m once settled);
    the Δv is reported."""
    res = _run(_lqr(11100.0, 5550.0))
    ds, t = res.dataset, res.dataset.time.values
    err = np.linalg.norm(ds.position.values[:, 1] - ds.desired_position.values[:, 1], axis=-1)
    assert err[(t < 5550.0)].max() < 0.5
    assert err[t > 7500.0].max() < 0.5
    assert ds.position.values[-1, 1, 0] == pytest.approx(-200.0, abs=0.5)
    dv = res.summary["metrics"]["delta_v_m_s"]
    print(f"LQR keeping + 100 m move: Δv = {dv[1]:.4f} m/s (deputy), max force {res.summary['metrics']['max_force_per_axis_N']:.3f} N")
    assert dv[0] < 1e-6 and 0.0 < dv[1] < 2.0


# ============================================================================ design model
def _keeping(extra: str) -> str:
    return f"""
name = "keeping"
duration_s = 600.0
record_interval_s = 10.0
reference_frame = "lvlh"
[integrator]
step_s = 1.0
[flight_software]
period_s = 1.0
[orbit]
altitude_m = 400e3
inclination_deg = 51.6
[[environment.forces]]
type = "two_body"
[[environment.forces]]
type = "j2"
{extra}
[guidance]
type = "stations"
[controller]
type = "python"
class = "{ROOT / 'examples' / 'user-controller' / 'controller.py'}:FeedForwardPD"
k_p = 1e-3
k_d = 6e-2
[[satellites]]
mass_kg = 100.0
{RIGID}
position_m = [0.0, 0.0, 100.0]
"""


def test_a_perturbation_of_the_truth_is_not_cancelled_for_free():
    """The flight software feeds forward its design model's acceleration: by default central
    gravity and the frame only, so J2 added to the truth leaves a tracking error; modelled
    (design_model.perturbations = ["j2"]) it is cancelled."""
    unmodelled = _run(_keeping(""))
    modelled = _run(_keeping('[design_model]\nperturbations = ["j2"]'))
    err = [np.abs(r.dataset.position.values[-30:, 0] - [0.0, 0.0, 100.0]).max() for r in (unmodelled, modelled)]
    assert err[0] > 1e-3  # m: the J2 differential acceleration is felt
    assert err[1] < 1e-2 * err[0]


def test_design_model_refuses_a_perturbation_the_truth_lacks():
    with pytest.raises(ValueError, match=r"design_model.perturbations: 'drag'"):
        _run(_keeping('[design_model]\nperturbations = ["drag"]'))


def test_design_mass_error_changes_the_run():
    a = _run(_keeping(""))
    b = _run(_keeping("[design_model]\nmass_scale = 1.2"))
    assert not np.array_equal(a.dataset.force.values, b.dataset.force.values)


# ============================================================================ a user's component
def test_user_controller_example_runs_from_the_cli(tmp_path):
    from typer.testing import CliRunner

    from satform.cli import app
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(ROOT / "examples/user-controller/scenario.toml"), "--out", str(out),
                                      "--no-report", "--set", "duration_s=100"])
    assert result.exit_code == 0, result.output
    assert (out / "result.nc").is_file()
    import json
    summary = json.loads((out / "summary.json").read_text())
    # no whole-run kernel knows the user's controller; the plant kernel runs under it, in Python
    assert summary["integrator"]["kernel"] == "numba-plant"
    assert "no compiled form" in summary["integrator"]["compiled_path"]
    assert "flight software in Python" in summary["integrator"]["compiled_path"]


def test_a_user_controller_with_a_wrong_shaped_force_is_named(tmp_path):
    """A user's command of the wrong shape is a message naming the controller and the shapes it
    should have, not a broadcast deep in the actuators."""
    import shutil

    from typer.testing import CliRunner

    from satform.cli import app
    for name in ("controller.py", "scenario.toml"):
        shutil.copy(ROOT / "examples/user-controller" / name, tmp_path / name)
    code = (tmp_path / "controller.py").read_text()
    assert "return Command(force, None," in code
    (tmp_path / "controller.py").write_text(code.replace("return Command(force, None,",
                                                         "return Command(force[..., 0, :], None,"))
    result = CliRunner().invoke(app, ["run", str(tmp_path / "scenario.toml"), "--out", str(tmp_path / "run"),
                                      "--no-report", "--set", "duration_s=10"])
    assert result.exit_code == 1, result.output
    text = " ".join(result.output.split())
    assert "controller type 'python:FeedForwardPD': its command's force has shape (3,); expected (2, 3)" in text
    assert "Traceback" not in result.output and not (tmp_path / "run").exists()


@pytest.mark.parametrize("key, value, message", [
    ("controller.k_pp", "1e-4", r"controller\.k_pp: unknown key"),
    ("controller.k_p", "-1", r"controller\.k_p: .*greater than 0"),
    ("controller.class", '"nofile.py:X"', r"controller\.class: no Python file"),
    ("controller.class", '"controller.py:Missing"', r"controller\.class: .* has no class 'Missing'"),
])
def test_user_controller_bad_input_exits_2(key, value, message):
    from typer.testing import CliRunner

    from satform.cli import app
    result = CliRunner().invoke(app, ["run", str(ROOT / "examples/user-controller/scenario.toml"), "--no-report",
                                      "--set", f"{key}={value}", "--set", "duration_s=10"])
    assert result.exit_code == 2, result.output
    import re
    assert re.search(message, " ".join(result.output.split())), result.output


def test_user_component_without_compiled_form_takes_the_numpy_path():
    """Deny by default: an attitude scenario the rigid-body kernel runs goes to numpy as soon as
    a user's torque model joins it, and the summary says why."""
    base = """
name = "tumble"
duration_s = 2.0
record_interval_s = 1.0
[integrator]
step_s = 0.1
[[satellites]]
mass_kg = 1.0
inertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]
angular_velocity_rad_s = [0.1, 0.2, 0.3]
"""
    assert _run(base).summary["integrator"]["kernel"] == "numba"
    user = base + f"""
[[environment.torques]]
type = "python"
class = "{Path(__file__).resolve()}:ConstantSpinUp"
"""
    res = _run(user)
    assert res.summary["integrator"]["kernel"] == "numpy"
    assert "environment.torques.1" in res.summary["integrator"]["compiled_path"]
    w = res.dataset.angular_velocity.values
    assert w[-1, 0, 2] > w[0, 0, 2] + 0.1  # the user's torque acted (0.2 N·m about z on J_z = 3 for 2 s)


from satform.dynamics.torques import TorqueModel  # noqa: E402


class ConstantSpinUp(TorqueModel):
    """A user's torque model: 0.2 N·m about body z on every satellite."""

    def torque(self, t, s):
        tau = np.zeros_like(s.angular_velocity)
        tau[..., 2] = 0.2
        return tau


def _module_level_imports(module: str) -> set[str]:
    """The satform modules that ``module`` imports when it is first imported (static: its
    top-level ``import`` statements, those under ``if TYPE_CHECKING`` left out)."""
    import ast
    import importlib.util

    spec = importlib.util.find_spec(module)
    tree = ast.parse(Path(spec.origin).read_text())
    package = module if spec.submodule_search_locations else module.rpartition(".")[0]
    found = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) \
                if node.level else node.module
            names = [f"{base}.{alias.name}" for alias in node.names]
            found |= {n for n in [base, *names] if importlib.util.find_spec(n.rpartition(".")[0] or n)
                      and n.startswith("satform") and _is_module(n)}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("satform")}
    return found


def _is_module(name: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def test_built_in_components_do_not_import_the_schema_at_import_time():
    """The schema builds its component unions from the registry, which imports every built-in
    component module: one of them importing the schema back is a circular import, which some
    pydantic versions (2.13) turn into an ImportError when ``satform`` is imported."""
    importer = {"satform.components.builtin": None}
    todo = ["satform.components.builtin"]
    while todo:
        module = todo.pop()
        # the top-level package is being imported already when the registry loads the built-ins
        for imported in _module_level_imports(module) - set(importer) - {"satform"}:
            importer[imported] = module
            todo.append(imported)
    schema_side = {"satform.scenario", "satform.scenario.schema", "satform.scenario.loader"}
    chains = []
    for module in sorted(schema_side & set(importer)):
        chain = [module]
        while importer[chain[-1]] is not None:
            chain.append(importer[chain[-1]])
        chains.append(" <- ".join(chain))
    assert not chains, chains
