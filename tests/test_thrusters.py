"""SPHERES thrusters: layout data, allocation, saturation, pulse modulation (seed A §8).

Reference values: shared/reference/spheres.md (thruster table) and seed A Table 5.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest
import tomli_w

from satform.actuators.thrusters import (
    ThrusterSet,
    allocate,
    allocate_exact,
    allocate_general,
    cycle_impulse,
    load_thruster_set,
    load_vehicle,
    on_times,
    opposing_pairs,
    pulse_force_torque,
    wrench_groups,
)

ARM_M = 0.0965
# reference/spheres.md layout table: position (cm), force axis/sign, torque axis/sign.
REFERENCE_TABLE = [
    ((-5.16, 0, 9.65), "+x", "+y"),
    ((-5.16, 0, -9.65), "+x", "-y"),
    ((9.65, -5.16, 0), "+y", "+z"),
    ((-9.65, -5.16, 0), "+y", "-z"),
    ((0, 9.65, -5.16), "+z", "+x"),
    ((0, -9.65, -5.16), "+z", "-x"),
    ((5.16, 0, 9.65), "-x", "-y"),
    ((5.16, 0, -9.65), "-x", "+y"),
    ((9.65, 5.16, 0), "-y", "-z"),
    ((-9.65, 5.16, 0), "-y", "+z"),
    ((0, 9.65, 5.16), "-z", "-x"),
    ((0, -9.65, 5.16), "-z", "+x"),
]


def _axis(label: str) -> np.ndarray:
    v = np.zeros(3)
    v["xyz".index(label[1])] = 1.0 if label[0] == "+" else -1.0
    return v


@pytest.fixture(scope="module")
def spheres() -> ThrusterSet:
    return load_thruster_set("spheres")


def _random_feasible(T: ThrusterSet, rng, n: int, bound=None):
    """Commands produced by random admissible thrusts: the feasible set, exactly."""
    fmax = T.max_thrust_N if bound is None else bound
    f = rng.uniform(0, 1, (n, T.n_thrusters)) * fmax
    return f @ T.force_matrix.T, f @ T.torque_matrix.T, f


def _infeasible(rng, n: int):
    return rng.uniform(-2, 2, (n, 3)), rng.uniform(-0.1, 0.1, (n, 3))


# --------------------------------------------------------------------------- data
def test_vehicle_data_is_seed_table_5_and_reference():
    v = load_vehicle("spheres")
    assert v.mass_kg == 4.21 and v.diameter_m == 0.22
    J = np.array([[2.18e-2, 9.64e-5, -2.87e-4], [9.64e-5, 2.31e-2, -3.61e-5], [-2.87e-4, -3.61e-5, 2.13e-2]])
    np.testing.assert_array_equal(v.inertia_kg_m2, J)
    T = v.thrusters
    assert T.n_thrusters == 12
    np.testing.assert_array_equal(T.max_thrust_N, np.full(12, 0.1))
    assert (T.cycle_s, T.window_s, T.min_pulse_s) == (1.0, 0.2, 0.01)
    np.testing.assert_allclose(T.positions_m, [np.array(p) / 100 for p, _, _ in REFERENCE_TABLE], atol=1e-15)
    np.testing.assert_array_equal(T.directions, [_axis(d) for _, d, _ in REFERENCE_TABLE])


def test_load_by_path_equals_load_by_name():
    path = resources.files("satform").joinpath("data/spheres.toml")
    a, b = load_thruster_set(str(path)), load_thruster_set("spheres")
    np.testing.assert_array_equal(a.wrench_matrix, b.wrench_matrix)


def test_torque_signs_of_reference_table_follow_from_r_cross_F(spheres):
    for k, (pos_cm, force, torque) in enumerate(REFERENCE_TABLE):
        r, d = np.array(pos_cm) / 100, _axis(force)
        tau = np.cross(r, d)  # torque per newton, independent of the loaded data
        np.testing.assert_allclose(tau, ARM_M * _axis(torque), atol=1e-15, err_msg=f"thruster {k}")
        np.testing.assert_allclose(spheres.torque_matrix[:, k], tau, atol=1e-15)


def test_group_formulas_of_reference(spheres):
    f = np.random.default_rng(1).uniform(0, 0.1, 12)
    F, M = spheres.force_matrix @ f, spheres.torque_matrix @ f
    assert F[0] == pytest.approx(f[0] + f[1] - f[6] - f[7], abs=1e-15)
    assert M[1] == pytest.approx((f[0] - f[1] - f[6] + f[7]) * ARM_M, abs=1e-15)
    assert F[1] == pytest.approx(f[2] + f[3] - f[8] - f[9], abs=1e-15)
    assert M[2] == pytest.approx((f[2] - f[3] - f[8] + f[9]) * ARM_M, abs=1e-15)
    assert F[2] == pytest.approx(f[4] + f[5] - f[10] - f[11], abs=1e-15)
    assert M[0] == pytest.approx((f[4] - f[5] - f[10] + f[11]) * ARM_M, abs=1e-15)


def test_spheres_structure_detected(spheres):
    assert spheres.is_paired
    assert opposing_pairs(spheres).tolist() == [[0, 6], [1, 7], [2, 8], [3, 9], [4, 10], [5, 11]]
    groups = [(r.tolist(), t.tolist()) for r, t in wrench_groups(spheres)]
    assert groups == [([0, 4], [0, 1, 6, 7]), ([1, 5], [2, 3, 8, 9]), ([2, 3], [4, 5, 10, 11])]


# --------------------------------------------------------------------------- allocation
def test_exact_allocation_reproduces_feasible_commands(spheres):
    F, M, f_ref = _random_feasible(spheres, np.random.default_rng(2), 500)
    f = allocate(F, M, spheres)
    assert f.shape == (500, 12)
    assert np.all(f >= 0) and np.all(f <= spheres.max_thrust_N)
    np.testing.assert_allclose(f @ spheres.force_matrix.T, F, rtol=0, atol=1e-12)  # N
    np.testing.assert_allclose(f @ spheres.torque_matrix.T, M, rtol=0, atol=1e-12)  # N·m
    # minimum fuel: per group max(|F|, |M|/d); never more than the thrusts that made the command
    fuel = sum(np.maximum(np.abs(F[:, i]), np.abs(M[:, j]) / ARM_M) for i, j in [(0, 1), (1, 2), (2, 0)])
    np.testing.assert_allclose(f.sum(axis=-1), fuel, rtol=1e-12)
    assert np.all(f.sum(axis=-1) <= f_ref.sum(axis=-1) + 1e-12)
    # an opposing pair never fires both thrusters
    pairs = opposing_pairs(spheres)
    assert np.all(np.minimum(f[:, pairs[:, 0]], f[:, pairs[:, 1]]) == 0)


def test_exact_allocation_is_vectorized_over_leading_axes(spheres):
    rng = np.random.default_rng(3)
    F, M = rng.uniform(-0.3, 0.3, (4, 6, 3)), rng.uniform(-0.02, 0.02, (4, 6, 3))
    f = allocate(F, M, spheres)
    assert f.shape == (4, 6, 12)
    for a in range(4):
        for n in range(6):
            np.testing.assert_allclose(f[a, n], allocate(F[a, n], M[a, n], spheres), rtol=0, atol=1e-16)


def test_general_allocator_agrees_with_exact_on_feasible_commands(spheres):
    F, M, _ = _random_feasible(spheres, np.random.default_rng(4), 40)
    fe = allocate_exact(F, M, spheres)
    fg = allocate_general(F, M, spheres)
    assert np.all(fg >= 0) and np.all(fg <= spheres.max_thrust_N)
    np.testing.assert_allclose(fg @ spheres.force_matrix.T, fe @ spheres.force_matrix.T, atol=1e-12)
    np.testing.assert_allclose(fg @ spheres.torque_matrix.T, fe @ spheres.torque_matrix.T, atol=1e-12)
    np.testing.assert_allclose(fg, fe, atol=1e-9)  # the minimum-fuel split is unique here


def test_general_allocator_on_a_layout_without_pairs(spheres):
    # drop thruster 11 (-z, +M_x): no longer SPHERES-like, auto must take the LP path
    keep = np.arange(11)
    T = ThrusterSet(spheres.positions_m[keep], spheres.directions[keep], 0.1, 0.01, 0.2, 1.0)
    assert not T.is_paired
    with pytest.raises(ValueError, match="opposing pairs"):
        allocate_exact(np.zeros(3), np.zeros(3), T)
    F, M, _ = _random_feasible(T, np.random.default_rng(5), 20)
    f = allocate(F, M, T)
    assert f.shape == (20, 11) and np.all(f >= 0) and np.all(f <= 0.1)
    np.testing.assert_allclose(f @ T.force_matrix.T, F, atol=1e-12)
    np.testing.assert_allclose(f @ T.torque_matrix.T, M, atol=1e-12)


def _check_bounds_and_axes(f, T, bound=0.1):
    assert np.all(f >= 0) and np.all(f <= bound * (1 + 1e-12))
    F = f @ T.force_matrix.T
    assert np.all(np.abs(F) <= 2 * bound * (1 + 1e-12))  # ≤ 0.2 N per axis and direction


def test_uniform_saturation_preserves_direction(spheres):
    F, M = _infeasible(np.random.default_rng(6), 200)
    f = allocate(F, M, spheres, saturation="uniform")
    _check_bounds_and_axes(f, spheres)
    w_cmd = np.concatenate([F, M], axis=-1)
    w_out = np.concatenate([f @ spheres.force_matrix.T, f @ spheres.torque_matrix.T], axis=-1)
    s = np.sum(w_out * w_cmd, axis=-1) / np.sum(w_cmd**2, axis=-1)  # one factor per satellite
    assert np.all((s > 0) & (s < 1))
    np.testing.assert_allclose(w_out, s[:, None] * w_cmd, atol=1e-14)
    # the largest factor: some thruster is at its limit
    np.testing.assert_allclose(f.max(axis=-1), 0.1, rtol=1e-12)


def test_group_saturation_clips_each_group_and_matches_paper_per_axis_limit(spheres):
    F, M = _infeasible(np.random.default_rng(7), 200)
    f = allocate(F, M, spheres, saturation="group")
    _check_bounds_and_axes(f, spheres)
    Fo, Mo = f @ spheres.force_matrix.T, f @ spheres.torque_matrix.T
    for i, j in [(0, 1), (1, 2), (2, 0)]:  # (F_x, M_y), (F_y, M_z), (F_z, M_x)
        s = Fo[:, i] / F[:, i]
        assert np.all((s > 0) & (s <= 1 + 1e-12))
        np.testing.assert_allclose(Mo[:, j], s * M[:, j], atol=1e-14)
        # group feasible set |F| + |M|/d ≤ 2 f_max is reached when scaled
        edge = np.abs(Fo[:, i]) + np.abs(Mo[:, j]) / ARM_M
        np.testing.assert_allclose(edge[s < 1], 0.2, rtol=1e-12)
    # a pure force command saturates per axis at ±0.2 N (seed A §8, Fig. 9)
    f = allocate([1.0, -1.0, 0.05], np.zeros(3), spheres, saturation="group")
    np.testing.assert_allclose(f @ spheres.force_matrix.T, [0.2, -0.2, 0.05], atol=1e-15)


@pytest.mark.parametrize("saturation", ["uniform", "group"])
def test_general_allocator_saturates_like_exact(spheres, saturation):
    F, M = _infeasible(np.random.default_rng(8), 15)
    fe = allocate_exact(F, M, spheres, saturation=saturation)
    fg = allocate_general(F, M, spheres, saturation=saturation)
    assert np.all(fg >= 0) and np.all(fg <= 0.1)
    np.testing.assert_allclose(fg @ spheres.wrench_matrix.T, fe @ spheres.wrench_matrix.T, atol=1e-9)


def test_cycle_average_bound(spheres):
    F, M = _infeasible(np.random.default_rng(9), 50)
    bound = spheres.max_cycle_average_thrust_N
    np.testing.assert_allclose(bound, 0.02)
    f = allocate(F, M, spheres, max_thrust_N=bound)
    _check_bounds_and_axes(f, spheres, bound=0.02)
    t = on_times(f, spheres, quantize=False)
    assert np.all(t <= spheres.window_s * (1 + 1e-12))  # no window clipping needed


def test_allocation_bad_options(spheres):
    with pytest.raises(ValueError, match="saturation"):
        allocate(np.zeros(3), np.zeros(3), spheres, saturation="clip")
    with pytest.raises(ValueError, match="method"):
        allocate(np.zeros(3), np.zeros(3), spheres, method="fast")
    with pytest.raises(ValueError, match="max_thrust_N"):
        allocate(np.zeros(3), np.zeros(3), spheres, max_thrust_N=-1.0)


# --------------------------------------------------------------------------- pulses
def test_on_times_reproduce_commanded_impulse_within_quantization(spheres):
    rng = np.random.default_rng(10)
    f = rng.uniform(0, 1, (1000, 12)) * spheres.max_cycle_average_thrust_N
    t = on_times(f, spheres)  # impulse mode "cycle"
    fmax, pulse = 0.1, spheres.min_pulse_s
    err = t * fmax - f * spheres.cycle_s  # N·s
    assert np.abs(err).max() <= 0.5 * pulse * fmax + 1e-15
    assert np.abs(err).max() > 0.4 * pulse * fmax  # the quantization is really there
    n = t / pulse
    np.testing.assert_allclose(n, np.rint(n), atol=1e-9)  # multiples of the minimum pulse
    assert not np.any((t > 0) & (t < pulse * (1 - 1e-12)))  # no pulse shorter than min_pulse
    np.testing.assert_allclose(on_times(f, spheres, quantize=False) * fmax, f * spheres.cycle_s, rtol=1e-14)


def test_on_times_window_mode_and_clipping(spheres):
    # cycle mode: t_on = F·1 s / 0.1 N, rounded to 10 ms, clipped to the 0.2 s window
    f = np.array([0.0, 0.0004, 0.0006, 0.0123, 0.02, 0.05, 0.3, -0.1, 0.0, 0.0, 0.0, 0.0])
    t = on_times(f, spheres)
    np.testing.assert_allclose(t[:8], [0, 0, 0.01, 0.12, 0.2, 0.2, 0.2, 0], atol=1e-15)
    # window mode: t_on = F·0.2 s / 0.1 N
    tw = on_times(f, spheres, impulse_mode="window", quantize=False)
    np.testing.assert_allclose(tw[:8], [0, 0.0008, 0.0012, 0.0246, 0.04, 0.1, 0.2, 0], atol=1e-15)
    np.testing.assert_allclose(on_times(f, spheres, impulse_mode="window")[:6], [0, 0, 0, 0.02, 0.04, 0.1], atol=1e-15)
    with pytest.raises(ValueError, match="impulse_mode"):
        on_times(f, spheres, impulse_mode="average")
    with pytest.raises(ValueError, match=r"\(\.\.\., 12\)"):
        on_times(f[:5], spheres)


def _integrate_cycle(t_on, T, n_steps=100_000):
    """Midpoint rule over [0, cycle); on-times on the 10 ms grid never hit a midpoint."""
    dt = T.cycle_s / n_steps
    t = (np.arange(n_steps) + 0.5) * dt
    F, M = pulse_force_torque(t_on[None, :], t[:, None], T)  # (n_steps, 1, 3)
    return F.sum(axis=0)[0] * dt, M.sum(axis=0)[0] * dt


def test_pulse_force_torque_integrates_to_allocated_impulse(spheres):
    rng = np.random.default_rng(11)
    F_cmd, M_cmd, _ = _random_feasible(spheres, rng, 3, bound=spheres.max_cycle_average_thrust_N)
    for F, M in zip(F_cmd, M_cmd):
        f = allocate(F, M, spheres, max_thrust_N=spheres.max_cycle_average_thrust_N)
        t_on = on_times(f, spheres)
        J, H = _integrate_cycle(t_on, spheres)
        J_q, H_q = cycle_impulse(t_on, spheres)
        np.testing.assert_allclose(J, J_q, atol=1e-12)  # N·s
        np.testing.assert_allclose(H, H_q, atol=1e-12)  # N·m·s
        # and the commanded impulse, within the pulse quantization of each thruster
        e = 0.5 * spheres.min_pulse_s * 0.1
        assert np.all(np.abs(J - F * spheres.cycle_s) <= 4 * e + 1e-15)  # 4 thrusters per axis
        assert np.all(np.abs(H - M * spheres.cycle_s) <= 4 * e * ARM_M + 1e-15)
    # unquantized on-times reproduce the commanded impulse exactly (up to the step)
    f = allocate(F_cmd[0], M_cmd[0], spheres, max_thrust_N=spheres.max_cycle_average_thrust_N)
    t_on = on_times(f, spheres, quantize=False)
    J, H = _integrate_cycle(t_on, spheres, n_steps=200_000)
    np.testing.assert_allclose(J, F_cmd[0] * spheres.cycle_s, atol=2 * 0.1 * 5e-6)
    np.testing.assert_allclose(H, M_cmd[0] * spheres.cycle_s, atol=2 * 0.1 * ARM_M * 5e-6)


def test_pulse_force_torque_instantaneous_values(spheres):
    t_on = np.zeros((2, 12))
    t_on[0, 0] = 0.05  # thruster 0: +x force, +y torque
    t_on[1, [4, 11]] = 0.1  # +z/+M_x and −z/+M_x: pure torque about x
    F, M = pulse_force_torque(t_on, np.array([0.02, 0.02]), spheres)
    np.testing.assert_allclose(F, [[0.1, 0, 0], [0, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(M, [[0, 0.1 * ARM_M, 0], [0.2 * ARM_M, 0, 0]], atol=1e-15)
    F, M = pulse_force_torque(t_on, 0.05, spheres)  # thruster 0 just switched off
    np.testing.assert_allclose(F[0], 0, atol=0)
    F, M = pulse_force_torque(t_on, -0.01, spheres)  # before the window: nothing fires
    assert np.all(F == 0) and np.all(M == 0)


# --------------------------------------------------------------------------- validation
def _spheres_table() -> dict:
    return tomllib.loads(resources.files("satform").joinpath("data/spheres.toml").read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["thrusters"].update(window_s=1.5), r"thrusters\.window_s = 1\.5: must be <= thrusters\.cycle_s"),
        (lambda d: d["thrusters"].update(min_pulse_s=0.3), r"thrusters\.min_pulse_s = 0\.3: must be <= thrusters\.window_s"),
        (lambda d: d["thrusters"].update(max_thrust_N=-0.1), r"thrusters\.max_thrust_N .* must be > 0"),
        (lambda d: d["thrusters"].update(max_thrust_N=[0.1] * 11), r"thrusters\.max_thrust_N: must have shape \(12,\)"),
        (lambda d: d["thrusters"].update(cycle_s=0.0), r"thrusters\.cycle_s = 0\.0: must be > 0"),
        (lambda d: d["thrusters"]["directions"].__setitem__(3, [0.0, 1.1, 0.0]), r"thrusters\.directions\[3\] .* unit vector"),
        (lambda d: d["thrusters"]["positions_m"].pop(), r"thrusters\.directions: must have shape \(11, 3\)"),
        (lambda d: d["thrusters"].pop("cycle_s"), r"thrusters\.cycle_s: missing"),
        (lambda d: d["thrusters"].update(windw_s=0.2), r"unknown key thrusters\.windw_s"),
        (lambda d: d.update(mass_kg=-4.21), r"mass_kg = -4\.21: must be > 0"),
        (lambda d: d["inertia_kg_m2"][0].__setitem__(1, 1e-3), r"inertia_kg_m2: must be symmetric"),
        (lambda d: d.update(inertia_kg_m2=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), r"inertia_kg_m2: must be positive definite"),
        (lambda d: d.pop("diameter_m"), r"diameter_m: missing"),
    ],
)
def test_validation_errors_name_the_key(tmp_path, edit, message):
    table = _spheres_table()
    edit(table)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(table))
    with pytest.raises(ValueError, match=message) as info:
        load_vehicle(path)
    assert str(info.value).startswith(str(path))


def test_loader_errors_for_names_and_syntax(tmp_path):
    with pytest.raises(ValueError, match=r"unknown vehicle 'sphere' \(built-in: .*spheres"):
        load_vehicle("sphere")
    with pytest.raises(ValueError, match="not found"):
        load_vehicle(tmp_path / "missing.toml")
    bad = tmp_path / "syntax.toml"
    bad.write_text("mass_kg = = 1\n")
    with pytest.raises(ValueError, match="syntax.toml"):
        load_vehicle(bad)


def test_thruster_set_constructor_validates(spheres):
    args = dict(positions_m=spheres.positions_m, directions=spheres.directions, max_thrust_N=0.1)
    with pytest.raises(ValueError, match=r"^window_s = 2\.0: must be <= cycle_s"):
        ThrusterSet(**args, min_pulse_s=0.01, window_s=2.0, cycle_s=1.0)
    with pytest.raises(ValueError, match=r"^directions\[0\]"):
        ThrusterSet(spheres.positions_m, 2 * spheres.directions, 0.1, 0.01, 0.2, 1.0)
    T = ThrusterSet(**args, min_pulse_s=0.0, window_s=0.2, cycle_s=1.0)  # 0 disables quantization
    np.testing.assert_allclose(on_times(np.full(12, 0.0123), T), 0.123)
    with pytest.raises(ValueError):
        T.positions_m[0, 0] = 1.0  # read-only data


# ------------------------------------------------------------------ misaligned real thrusters
def test_misaligned_directions_are_unit_tilts_of_the_drawn_size(spheres):
    from satform.fsw.actuators import misaligned_directions

    d = misaligned_directions(spheres.directions, np.radians(1.0), 200, seed=3)
    assert d.shape == (200, 12, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-14)
    tilt = np.degrees(np.arccos(np.clip(np.sum(d * spheres.directions, axis=-1), -1.0, 1.0)))
    assert 0.85 < np.sqrt(np.mean(tilt**2)) < 1.15  # RMS tilt = σ (2400 draws)
    np.testing.assert_array_equal(d, misaligned_directions(spheres.directions, np.radians(1.0), 200, seed=3))
    assert not np.allclose(d, misaligned_directions(spheres.directions, np.radians(1.0), 200, seed=4))


def _spheres_run(misalignment: float, seed: int = 0):
    import satform
    over = [f"seed={seed}", "duration_s=20"]
    if misalignment:
        over.append(f"actuators.misalignment_deg={misalignment}")
    return satform.simulate(satform.load_scenario("spheres-reconfig", overrides=over))


def test_the_flight_software_allocates_nominally_and_the_truth_fires_misaligned():
    nominal, tilted = _spheres_run(0.0), _spheres_run(2.0)
    a, b = nominal.dataset, tilted.dataset
    # the first cycle: the same commands and on-times (the flight software keeps its nominal layout) ...
    first = a.time.values <= 0.15
    np.testing.assert_array_equal(a.thruster_on_time.values[first], b.thruster_on_time.values[first])
    np.testing.assert_array_equal(a.commanded_body_force.values[first], b.commanded_body_force.values[first])
    # ... but the real body force differs, by about the tilt, and so does the motion
    fa, fb = a.body_force.values[first], b.body_force.values[first]
    gap = np.linalg.norm(fb - fa, axis=-1)
    size = np.linalg.norm(fa, axis=-1)
    firing = size > 0
    assert np.all(gap[firing] > 0) and np.all(gap[firing] < 4 * np.radians(2.0) * size[firing] + 1e-12)
    assert np.abs(b.position.values[-1] - a.position.values[-1]).max() > 1e-4
    assert tilted.summary["metrics"]["delta_v_m_s"] != nominal.summary["metrics"]["delta_v_m_s"]


def test_misalignment_draws_do_not_depend_on_the_satellite_count(spheres):
    from satform.fsw.actuators import misaligned_directions

    three = misaligned_directions(spheres.directions, np.radians(1.0), 3, seed=7)
    six = misaligned_directions(spheres.directions, np.radians(1.0), 6, seed=7)
    np.testing.assert_array_equal(three, six[:3])


def test_the_real_thruster_directions_are_recorded():
    tilted = _spheres_run(1.0)
    d = tilted.dataset.thruster_direction.values  # (sat, thruster, axis)
    assert d.shape == (6, 12, 3)
    assert "thruster_direction" not in _spheres_run(0.0).dataset
