"""The swarm generator: generated geometry, the built-in ``swarm-reconfig`` scenario, the random swap.

Physical claims tested: starts respect the box and the minimum separation, the shell lattice
keeps its neighbours ≥ spacing apart, a swarm reaches its shell without contact, the k-d tree
pair search gives the dense forces for the swarm's configuration, and 20 SPHERES exchanging
places in a 3 m box (seed A stage 3's random-swap test) do so without contact.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest
from scipy.spatial.distance import pdist
from typer.testing import CliRunner

from satform import simulate
from satform.cli import app
from satform.control.collision import collision_forces, default_ca_rotation, pairwise_min_distance
from satform.dynamics.rotation import euler_rate
from satform.fsw.shapers import CollisionAvoidanceShaper
from satform.generators import SwarmSpec, box_edge, swarm_layout
from satform.scenario.build import build
from satform.scenario.loader import ScenarioError, apply_overrides, load_scenario, scenario_text, validate_scenario
from satform.sim.engine import run_model
from satform.swarm import (
    assign_targets,
    fibonacci_sphere,
    jittered_grid,
    random_derangement,
    random_starts,
    shell_targets,
)

SPHERES_CONTACT_M = 0.22  # two 0.22 m SPHERES touch at one diameter between centres
ARRIVAL_M = 0.01  # the swarm runs below must end within 1 cm of every target


# --------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("n, box, d", [(20, 3.0, 0.6), (500, 20.0, 1.0), (2000, 30.0, 1.0), (27, 3.0, 1.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_starts_lie_in_the_box_and_keep_the_minimum_separation(n, box, d, seed):
    s = random_starts(n, box, d, np.random.default_rng(seed))
    assert s.shape == (n, 3)
    assert np.all(np.abs(s) <= box / 2 + 1e-12)  # m
    assert pdist(s).min() >= d - 1e-12  # m, brute force (independent of the k-d tree)


@pytest.mark.parametrize("n, box, d", [(27, 3.0, 1.0), (300, 12.0, 1.0)])
def test_jittered_grid_fallback_keeps_the_separation(n, box, d):
    s = jittered_grid(n, box, d, np.random.default_rng(0))
    assert np.all(np.abs(s) <= box / 2 + 1e-12) and pdist(s).min() >= d - 1e-12


def test_starts_are_random_not_a_grid():
    s = random_starts(500, 20.0, 1.0, np.random.default_rng(0))
    gaps = pdist(s)
    assert np.unique(np.round(gaps, 6)).size > 0.9 * gaps.size  # a lattice would repeat distances


def test_too_small_box_is_refused_by_name():
    with pytest.raises(ValueError, match="swarm.box_m"):
        random_starts(28, 3.0, 1.0, np.random.default_rng(0))  # 3 m holds 3³ = 27 cells of 1 m


@pytest.mark.parametrize("n", [12, 100, 1000, 3000])
def test_shell_targets_on_the_sphere_with_neighbours_at_least_spacing_apart(n):
    spacing = 2.0
    t, radius = shell_targets(n, spacing)
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), radius, rtol=1e-12)
    closest = pdist(t).min()
    assert closest >= spacing * (1 - 1e-12)
    assert closest <= spacing * (1 + 1e-9)  # the radius is the smallest that allows the spacing
    assert radius == pytest.approx(spacing * np.sqrt(n) / 3.09, rel=0.03)  # ≈ 0.32 · spacing · √N


def test_given_shell_radius_too_small_is_refused():
    with pytest.raises(ValueError, match="swarm.shell_radius_m"):
        shell_targets(1000, 2.0, radius_m=10.0)  # needs ≈ 20.5 m


def test_fibonacci_points_spread_evenly():
    u = fibonacci_sphere(2000)
    assert np.allclose(np.linalg.norm(u, axis=-1), 1.0)
    assert np.linalg.norm(u.mean(axis=0)) < 1e-3  # no hemisphere favoured


@pytest.mark.parametrize("method", ["optimal", "banded"])
def test_assignment_is_a_permutation_shorter_than_random(method):
    rng = np.random.default_rng(3)
    starts = random_starts(600, 25.0, 1.0, rng)
    shell, _ = shell_targets(600, 2.0)
    p = assign_targets(starts, shell, method)
    assert np.array_equal(np.sort(p), np.arange(600))
    cost = np.sum((starts - shell[p]) ** 2)
    assert cost < 0.5 * np.sum((starts - shell[rng.permutation(600)]) ** 2)
    if method == "banded":
        assert cost >= np.sum((starts - shell[assign_targets(starts, shell, "optimal")]) ** 2) - 1e-6


def test_derangement_moves_everyone():
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = random_derangement(20, rng)
        assert np.array_equal(np.sort(p), np.arange(20)) and np.all(p != np.arange(20))


def test_box_grows_like_cube_root_of_n():
    spec = SwarmSpec(box_m=14.0, box_reference_n=100)
    assert box_edge(spec, 100) == pytest.approx(14.0)
    assert box_edge(spec, 100_000) == pytest.approx(140.0)
    assert box_edge(SwarmSpec(box_m=14.0), 100_000) == 14.0


def test_layout_is_reproducible_from_the_seed():
    spec = SwarmSpec(box_m=14.0, box_reference_n=100)
    a, b, c = swarm_layout(spec, 150, 7), swarm_layout(spec, 150, 7), swarm_layout(spec, 150, 8)
    assert np.array_equal(a.starts, b.starts) and np.array_equal(a.targets, b.targets)
    assert not np.array_equal(a.starts, c.starts)


# --------------------------------------------------------------------------- scenario
def _scenario(overrides=(), **top):
    data = apply_overrides(tomllib.loads(scenario_text("swarm-reconfig")), list(overrides))
    data.update(top)
    return validate_scenario(data)


def _ca_shaper(fsw) -> CollisionAvoidanceShaper:
    """The flight software's (one) collision-avoidance shaper."""
    (ca,) = [s for s in fsw.shapers if isinstance(s, CollisionAvoidanceShaper)]
    return ca


def _ca_table(data: dict) -> dict:
    """The ``[[shapers]]`` table of type collision_avoidance in raw scenario data."""
    (ca,) = [s for s in data["shapers"] if s["type"] == "collision_avoidance"]
    return ca


def test_n_satellites_override_through_the_loader():
    sc = load_scenario("swarm-reconfig", ["n_satellites=37"])
    model = build(sc).model
    assert sc.n_satellites == 37 and model.plant.n_satellites == 37


@pytest.mark.slow  # the CLI draws the run's figures (matplotlib): ~4 s; the loader test above is the fast one
def test_n_satellites_override_through_the_cli(tmp_path):
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", "swarm-reconfig", "--set", "n_satellites=30", "--set", "duration_s=60",
                                   "--out", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_satellites"] == 30


def test_bad_swarm_input_names_the_key():
    with pytest.raises(ScenarioError, match="recording.variables"):
        _scenario(["recording.variables=['position', 'no_such_thing']"])
    with pytest.raises(ScenarioError, match="rotation_axis and rotation_angle_deg"):
        _scenario(shapers=[{"type": "collision_avoidance", "rotation_axis": [1.0, 0.0, 0.0]}])
    with pytest.raises(ValueError, match="satellite_defaults"):
        build(_scenario(satellite_defaults={"mass_kg": 4.0}))
    with pytest.raises(ValueError, match="satellite_defaults.mass_kg"):
        build(_scenario(satellite_defaults={"vehicle": "spheres", "mass_kg": -1.0}))
    with pytest.raises(ValueError, match="swarm.box_m"):
        build(_scenario(["swarm.box_m=2.0", "swarm.box_reference_n=100"]))  # 100 sats 1 m apart in 2 m
    with pytest.raises(ValueError, match="n_satellites"):
        _scenario(n_satellites=None)


@pytest.fixture(scope="module")
def swarm_run():
    """The built-in scenario at its default N = 100, shortened to 300 s (it arrives by ~100 s)."""
    return simulate(_scenario(["duration_s=300"]))


def test_swarm_reaches_the_shell_without_contact(swarm_run):
    m = swarm_run.summary["metrics"]
    assert m["contact_distance_m"] == SPHERES_CONTACT_M
    assert m["contact"] is False
    assert m["min_pairwise_distance_all_cycles_m"] > SPHERES_CONTACT_M
    assert m["min_pairwise_distance_m"] >= m["min_pairwise_distance_all_cycles_m"] - 1e-12
    assert m["n_arrived"] == 100 and m["fraction_arrived"] == 1.0
    assert m["final_position_error_m"] < ARRIVAL_M


def test_swarm_records_only_the_chosen_variables(swarm_run):
    ds = swarm_run.dataset
    assert set(ds.data_vars) >= {"position", "velocity", "attitude", "angular_velocity", "force", "torque"}  # A.5
    assert "desired_position" not in ds and "collision_force" not in ds
    assert ds.sizes["time"] == 31  # every 10 s over 300 s


def test_swarm_vs_stays_at_rest_without_integration():
    b = build(_scenario(["duration_s=20", "n_satellites=80"]))
    run_model(b.model, 20.0, integrator=b.integrator, record_interval_s=10.0)
    assert b.model.fsw.guidance.n_vs_evaluations == 0  # the VS at its goal is an equilibrium


def test_running_minimum_equals_the_minimum_over_every_step():
    """Recording every step, the flight software's running minimum is the recorded one."""
    r = simulate(_scenario(["duration_s=120", "n_satellites=80", "record_interval_s=1.0"]))
    d, _ = pairwise_min_distance(r.dataset.position.values, method="dense")
    assert r.summary["metrics"]["min_pairwise_distance_all_cycles_m"] == pytest.approx(d.min(), abs=1e-12)


def test_same_seed_same_run_other_seed_other_run():
    a = simulate(_scenario(["duration_s=40", "n_satellites=70"]))
    b = simulate(_scenario(["duration_s=40", "n_satellites=70"]))
    c = simulate(_scenario(["duration_s=40", "n_satellites=70", "seed=1"]))
    assert np.array_equal(a.dataset.position.values, b.dataset.position.values)
    assert not np.allclose(a.dataset.position.values[0], c.dataset.position.values[0])


@pytest.mark.slow
def test_two_thousand_satellites_reach_the_shell_without_contact():
    r = simulate(_scenario(["n_satellites=2000", "duration_s=600"]))
    m = r.summary["metrics"]
    assert m["contact"] is False and m["min_pairwise_distance_all_cycles_m"] > SPHERES_CONTACT_M
    assert m["n_arrived"] == 2000 and m["final_position_error_m"] < ARRIVAL_M


@pytest.mark.parametrize("speed", ["closing", "relative"])
def test_grid_and_kdtree_give_the_dense_forces_for_the_swarm_configuration(speed):
    """States of a 200-satellite swarm during its reconfiguration, the built-in CA parameters."""
    sc = _scenario(["duration_s=20", "n_satellites=200", "record_interval_s=2", "swarm.box_m=10.0",
                    "recording.variables=['velocity', 'attitude']", "swarm.min_start_separation_m=0.6"])
    ca = dataclasses.replace(_ca_shaper(build(sc).model.fsw).params, speed=speed)
    ds = simulate(sc).dataset
    active = 0
    for k in range(ds.sizes["time"]):
        s, v, q = ds.position.values[k], ds.velocity.values[k], ds.attitude.values[k]
        dense = collision_forces(s, v, q, ca, method="dense")
        tree = collision_forces(s, v, q, ca, method="kdtree")
        grid = collision_forces(s, v, q, ca, method="grid")
        for field in ("force", "min_distance", "min_pair", "n_inside_margin"):  # the same sums, the same order
            np.testing.assert_array_equal(getattr(grid, field), getattr(tree, field), err_msg=field)
        active += int(np.abs(dense.force).max() > 0)
        np.testing.assert_allclose(tree.force, dense.force, rtol=1e-12, atol=1e-15)  # N
        assert tree.min_distance == pytest.approx(dense.min_distance, abs=1e-12)  # m
        assert np.array_equal(tree.min_pair, dense.min_pair)
        assert tree.n_inside_margin == dense.n_inside_margin
    assert active >= 4  # pairs within the activation radius push during the first seconds


def test_deflected_ca_force_keeps_a_repulsive_component():
    """The built-in's R (30° about the body diagonal) keeps u·f ≥ cos 30° |f| for every line of
    sight; seed A's R1(90°)R2(90°) (120° about the same axis) pulls some approaching pairs together."""
    ca = _ca_shaper(build(_scenario(["n_satellites=2"])).model.fsw).params
    rng = np.random.default_rng(1)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    s = np.stack([0.5 * u, -0.5 * u], axis=1)  # (500 batch, 2 satellites, 3), 1 m apart
    v = np.stack([-0.05 * u, 0.05 * u], axis=1)  # closing at 0.1 m/s
    q = np.broadcast_to([0.0, 0.0, 0.0, 1.0], (500, 2, 4))
    for params, lowest in ((ca, np.cos(np.radians(30.0))), (dataclasses.replace(ca, rotation=default_ca_rotation()), None)):
        f = collision_forces(s, v, q, params, method="dense").force[:, 0]
        along = np.sum(f * u, axis=-1) / np.linalg.norm(f, axis=-1)
        if lowest is not None:
            assert along.min() >= lowest - 1e-12
        else:
            assert along.min() < -0.4  # the paper's R: u·Ru = −½ + 3/2 (u·n)², attractive off-diagonal


def test_position_error_cap_bounds_the_cruise_speed(swarm_run):
    """K_r = 0.01, K_v = 0.2, cap 2.5 m: cruise at most K_r·cap/K_v = 0.125 m/s (+ a few %)."""
    speed = np.linalg.norm(swarm_run.dataset.velocity.values, axis=-1)
    assert speed.max() <= 0.125 * 1.05  # m/s
    assert speed.max() >= 0.125 * 0.6  # the long moves do reach cruise


def test_shared_inertia_euler_rate_equals_the_per_satellite_one():
    rng = np.random.default_rng(0)
    J = np.array([[2.18e-2, 9.64e-5, -2.87e-4], [9.64e-5, 2.31e-2, -3.61e-5], [-2.87e-4, -3.61e-5, 2.13e-2]])
    w, tau = rng.normal(size=(2, 50, 3)), rng.normal(size=(2, 50, 3)) * 1e-3
    Jn = np.broadcast_to(J, (50, 3, 3))
    np.testing.assert_allclose(euler_rate(w, J, np.linalg.inv(J), tau),
                               euler_rate(w, Jn, np.linalg.inv(Jn), tau), rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------- random swap (seed A stage 3)
def _swap(seed: int, collision: bool = True, duration_s: float = 900.0, record_interval_s: float = 10.0):
    """20 SPHERES at random in a 3 m box, each flying to another's start (a derangement)."""
    data = tomllib.loads(scenario_text("swarm-reconfig"))
    data.update(n_satellites=20, seed=seed, duration_s=duration_s, record_interval_s=record_interval_s,
                recording={})
    data["swarm"] = {"box_m": 3.0, "min_start_separation_m": 0.6, "targets": "swap"}
    # D_margin 0.35 m: contact 0.22 m + 0.13 m (the neighbours' targets are only ≥ 0.6 m apart)
    _ca_table(data).update(d_margin_m=0.35)
    if not collision:  # 0.1's collision_avoidance.enabled = false: no collision-avoidance shaper
        data["shapers"] = [s for s in data["shapers"] if s["type"] != "collision_avoidance"]
    return simulate(validate_scenario(data))


def _check_swap(r):
    m = r.summary["metrics"]
    start, target = r.dataset.position.values[0], r.dataset.target_position.values
    # every target is another satellite's start
    match = np.argmin(np.linalg.norm(target[:, None] - start[None], axis=-1), axis=1)
    assert np.allclose(target, start[match]) and np.all(match != np.arange(20))
    assert np.all(np.abs(start) <= 1.5)  # m, the 3 m box
    assert m["min_pairwise_distance_all_cycles_m"] >= SPHERES_CONTACT_M and m["contact"] is False
    assert m["n_arrived"] == 20 and m["final_position_error_m"] < ARRIVAL_M


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_swap_20_spheres_no_contact_all_arrive(seed):
    _check_swap(_swap(seed))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3, 12))
def test_random_swap_more_seeds(seed):
    _check_swap(_swap(seed))


def test_random_swap_without_collision_avoidance_touches():
    """The swap is a real test: with collision avoidance off, some of these runs touch."""
    runs = [_swap(seed, collision=False, duration_s=300.0, record_interval_s=1.0) for seed in (2, 3, 5)]
    mins = [r.summary["metrics"]["min_pairwise_distance_m"] for r in runs]  # every step recorded
    assert min(mins) < SPHERES_CONTACT_M
