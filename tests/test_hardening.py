"""Never lose a user's run: checks before simulating, strict outputs, interruption, physical
sanity at load, and the messages a new user reads."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import satform
import satform.sim.engine
from satform.files import strict_json
from satform.outputs import MANIFEST
from satform.scenario.loader import ScenarioError, load_scenario


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if the engine runs (a refusal must come before any simulation)."""
    def refuse(*args, **kwargs):
        raise AssertionError("the engine ran although the input was refused")
    monkeypatch.setattr(satform.sim.engine, "run_model", refuse)


# ----------------------------------------------------------------------------- output paths
@pytest.mark.parametrize("make, reason", [
    (lambda d: (d / "f").write_text("x") and d / "f", "is a file, not a directory"),
    (lambda d: (d / "f").write_text("x") and d / "f" / "sub", "is a file, so no directory can be made under it"),
    (lambda d: "", "an empty path"),
    (lambda d: ((d / "theirs").mkdir(), (d / "theirs" / "notes.txt").write_text("mine")) and d / "theirs",
     "holds files satform did not write"),
])
def test_unusable_out_is_refused_before_simulating(make, reason, cli, tmp_path, no_compute):
    out = make(tmp_path)
    res = cli("run", "tumbling", "--set", "duration_s=1", "--out", out)
    assert res.exit_code == 2 and reason in res.text, res.text
    assert "Traceback" not in res.text
    if out and Path(out).name == "theirs":
        assert [p.name for p in Path(out).iterdir()] == ["notes.txt"]  # nothing written


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_read_only_out_is_refused(cli, tmp_path, no_compute):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    res = cli("run", "tumbling", "--out", locked / "run")
    assert res.exit_code == 2 and "cannot write in" in res.text and "Permission denied" in res.text


@pytest.mark.parametrize("command", [("run", "tumbling"), ("campaign", "attitude-sync", "--runs", "2")])
def test_a_place_where_nothing_can_be_made_is_refused_before_simulating(command, cli, tmp_path, monkeypatch,
                                                                        no_compute):
    """Even for root (or on a read-only mount, where permission bits say nothing) the run's folder
    is tried before the simulation: the failure of that trial is the message."""
    import tempfile

    def read_only_mount(*args, **kwargs):
        raise OSError(30, "Read-only file system")
    monkeypatch.setattr(tempfile, "mkdtemp", read_only_mount)
    res = cli(*command, "--out", tmp_path / "run")
    assert res.exit_code == 2, res.text
    assert f"cannot write in {str(tmp_path)!r} (Read-only file system)" in res.text.replace("\n", "")
    assert "Traceback" not in res.text and not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_reused_run_directory_is_replaced_whole(cli, tmp_path):
    """A run directory satform wrote (its manifest) is replaced: no stale file of the earlier run."""
    out = tmp_path / "run"
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out).exit_code == 0
    assert (out / "report.html").is_file()
    first = json.loads((out / "summary.json").read_text())
    assert cli("run", "tumbling", "--set", "duration_s=2", "--out", out, "--no-report").exit_code == 0
    assert not (out / "report.html").exists()  # the first run's report does not pass for the second's
    assert json.loads((out / "summary.json").read_text())["duration_s"] == 2.0 != first["duration_s"]
    manifest = json.loads((out / ".satform-run.json").read_text())
    assert "summary.json" in manifest["files"] and "result.nc" in manifest["files"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary directory left


def test_a_run_directory_holding_a_users_files_is_not_replaced(cli, tmp_path, no_compute):
    """Replacing a run directory deletes it whole: a file the user put there since is named and kept."""
    out = tmp_path / "run"
    out.mkdir()
    (out / MANIFEST).write_text(json.dumps({"files": ["summary.json"]}))
    (out / "summary.json").write_text("{}")
    (out / "notes.txt").write_text("my analysis")
    res = cli("run", "tumbling", "--out", out)
    assert res.exit_code == 2, res.text
    text = res.text.replace("\n", "")
    assert "a satform run directory" in text and "notes.txt" in text and "would delete them" in text
    assert (out / "notes.txt").read_text() == "my analysis"
    (out / MANIFEST).write_text("{not json")
    res = cli("run", "tumbling", "--out", out)
    assert res.exit_code == 2 and "is damaged" in res.text.replace("\n", "")


@pytest.mark.slow
def test_satform_report_adds_what_it_writes_to_the_manifest(cli, tmp_path):
    """A report drawn later by `satform report` is the run's: a later run into the directory replaces
    it, while a file of the user's still stops that run."""
    out = tmp_path / "run"
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    (out / "notes.txt").write_text("mine")
    assert cli("report", out).exit_code == 0 and (out / "report.html").is_file()
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert "report.html" in files and "notes.txt" not in files
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out).exit_code == 2
    (out / "notes.txt").unlink()
    assert cli("run", "tumbling", "--set", "duration_s=2", "--out", out, "--no-report").exit_code == 0
    assert not (out / "report.html").exists()


def test_outputs_are_readable_by_others(cli, tmp_path):
    out = tmp_path / "run"
    old = os.umask(0o022)
    try:
        assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out).exit_code == 0
    finally:
        os.umask(old)
    for p in [out, *out.rglob("*")]:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode == (0o755 if p.is_dir() else 0o644), (p, oct(mode))


def test_an_interrupted_write_leaves_the_old_run_and_a_marked_incomplete_one(cli, tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    before = (out / "summary.json").read_bytes()
    import satform.outputs

    def broken(*args, **kwargs):
        raise KeyboardInterrupt  # e.g. Ctrl-C while the figures are drawn
    monkeypatch.setattr(satform.outputs, "build_figures_and_report", broken)
    res = cli("run", "tumbling", "--set", "duration_s=2", "--out", out, "--no-report")
    assert res.exit_code == 130 and "interrupted while writing" in res.text, res.text
    assert (out / "summary.json").read_bytes() == before  # the old run, whole
    assert [p.name.split("-")[0] for p in tmp_path.glob(".run.incomplete-*")] == [".run.incomplete"]


def test_a_whole_write_removes_what_ended_processes_left(cli, tmp_path):
    """The incomplete and replaced directories of a process that has ended go at the next whole
    write into the same directory; a live process's, and other names', stay."""
    import subprocess
    import sys

    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead, alive = int(ended.stdout), os.getppid()
    left = [tmp_path / f".run.incomplete-{dead}", tmp_path / f".run.replaced-{dead}"]
    kept = [tmp_path / f".run.incomplete-{alive}", tmp_path / f".other.incomplete-{dead}", tmp_path / ".run.notes-1"]
    for path in left + kept:
        path.mkdir()
        (path / "summary.json").write_text("{}")
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", tmp_path / "run", "--no-report").exit_code == 0
    assert not any(p.exists() for p in left) and all(p.is_dir() for p in kept)


def _written_run(out: Path) -> list[str]:
    """The files of a whole run directory, checked against its manifest."""
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert set(files) == set(json.loads((out / MANIFEST).read_text())["files"]) | {MANIFEST}, files
    return files


def test_an_empty_mount_point_is_written_inside_not_renamed(cli, tmp_path, monkeypatch):
    """A mount point (a container's volume) cannot be renamed: the run is written inside it, in
    .incomplete-PID, and moved up at the end, the manifest last; nothing is left beside it."""
    import satform.outputs
    out = tmp_path / "volume"
    out.mkdir()
    real_ismount = os.path.ismount
    monkeypatch.setattr(satform.outputs.os.path, "ismount", lambda p: Path(p) == out or real_ismount(p))
    staged = []
    real_save = satform.Result.save

    def save(self, path):
        staged.append(Path(path))
        return real_save(self, path)
    monkeypatch.setattr(satform.Result, "save", save)
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out).exit_code == 0
    assert staged[0].parent == out and staged[0].name.startswith(".incomplete-")
    assert "report.html" in _written_run(out) and sorted(p.name for p in tmp_path.iterdir()) == ["volume"]
    # a run there is replaced in place: the earlier run's files go (no report now), none of it is left
    assert cli("run", "tumbling", "--set", "duration_s=2", "--out", out, "--no-report").exit_code == 0
    assert staged[1].parent == out and "report.html" not in _written_run(out)
    assert "duration_s = 2" in (out / "scenario.toml").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["volume"]


def test_an_empty_directory_that_refuses_a_rename_is_filled(cli, tmp_path, monkeypatch):
    """os.replace of the empty target fails (busy, as a bind mount): the finished run is moved
    into it instead, and what the write staged beside it goes."""
    import errno

    import satform.outputs
    out = tmp_path / "busy"
    out.mkdir()
    real_replace = os.replace

    def replace(src, dst):
        if Path(src) == out:
            raise OSError(errno.EBUSY, "Device or resource busy")
        return real_replace(src, dst)
    monkeypatch.setattr(satform.outputs.os, "replace", replace)
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    assert "result.nc" in _written_run(out) and sorted(p.name for p in tmp_path.iterdir()) == ["busy"]


def test_an_empty_directory_holding_only_an_ended_writes_leftover_is_taken(cli, tmp_path):
    """.incomplete-PID of a process that has ended (an interrupted write inside) does not make the
    directory someone else's; it goes once the run is whole. A live process's is refused."""
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    out = tmp_path / "out"
    (out / f".incomplete-{int(ended.stdout)}").mkdir(parents=True)
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    assert not any(p.name.startswith(".incomplete-") for p in out.iterdir())
    busy = tmp_path / "busy"
    (busy / f".incomplete-{os.getppid()}").mkdir(parents=True)
    res = cli("run", "tumbling", "--set", "duration_s=1", "--out", busy, "--no-report")
    assert res.exit_code == 2 and "holds files satform did not write" in res.text, res.text


def test_a_folder_written_by_result_save_may_be_replaced_by_a_run(cli, tmp_path):
    """Result.save names its files in the manifest: the folder is satform's, and a run replaces it;
    a user's file added beside them still stops the replacement."""
    out = tmp_path / "saved"
    satform.simulate(load_scenario("tumbling", ["duration_s=1"])).save(out)
    assert _written_run(out) == [MANIFEST, "result.nc", "summary.json"]
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    assert "scenario.toml" in _written_run(out)
    (out / "notes.txt").write_text("mine")
    satform.simulate(load_scenario("tumbling", ["duration_s=1"])).save(out)  # into the run: its files stay listed
    assert "scenario.toml" in json.loads((out / MANIFEST).read_text())["files"]
    res = cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report")
    assert res.exit_code == 2 and "notes.txt" in res.text, res.text


# ----------------------------------------------------------------------------- input files
@pytest.mark.parametrize("content, reason", [
    (bytes(range(256)), "a binary file"),
    ("name = 'café'\n".encode("latin-1"), "not UTF-8 text"),
    (b"\x89PNG\r\n\x1a\n" + b"\x00" * 40, "a binary file"),
])
def test_a_file_that_is_not_toml_text_is_refused_by_name(content, reason, cli, tmp_path, no_compute):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    for command in (("run", path), ("show", path), ("campaign", path, "--runs", "1", "--out", tmp_path / "c")):
        res = cli(*command)
        assert res.exit_code == 2 and reason in res.text and "bad.toml" in res.text, res.text


def test_a_utf8_file_with_a_byte_order_mark_is_read(write_scenario, scenario_data):
    path = write_scenario(scenario_data())
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert load_scenario(path).name == "t"


@pytest.mark.parametrize("damage, reason", [
    (lambda d: (d / "result.nc").write_bytes(b"not netcdf"), "not a readable netCDF file"),
    (lambda d: (d / "result.nc").write_bytes((d / "result.nc").read_bytes()[:2000]), "not a readable netCDF file"),
    (lambda d: (d / "summary.json").unlink(), "no summary.json"),
    (lambda d: (d / "summary.json").write_text("{oops"), "not valid JSON"),
    (lambda d: xr.Dataset({"x": ("t", [1.0])}).to_netcdf(d / "result.nc", engine="h5netcdf"), "not a satform result"),
])
def test_report_refuses_a_damaged_run_directory_without_writing(damage, reason, cli, tmp_path):
    out = tmp_path / "run"
    assert cli("run", "tumbling", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    damage(out)
    before = sorted(p.name for p in out.rglob("*"))
    res = cli("report", out)
    assert res.exit_code == 2 and reason in res.text, res.text
    assert sorted(p.name for p in out.rglob("*")) == before


# ----------------------------------------------------------------------------- strict outputs
def test_summary_json_is_strict():
    text = strict_json({"a": float("nan"), "b": [1.0, float("inf")], "c": np.float64(2.5), "d": np.arange(2)})
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data == {"a": None, "b": [1.0, None], "c": 2.5, "d": [0, 1]}


@pytest.mark.slow
def test_a_run_summary_parses_as_strict_json(cli, tmp_path):
    out = tmp_path / "run"
    assert cli("run", "attitude-sync", "--set", "duration_s=1", "--out", out, "--no-report").exit_code == 0
    json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(c))


@pytest.mark.slow
def test_the_written_scenario_runs_again_and_gives_the_same_run(cli, tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    assert cli("run", "spheres-reconfig", "--set", "duration_s=2", "--out", first, "--no-report").exit_code == 0
    assert cli("run", first / "scenario.toml", "--out", second, "--no-report").exit_code == 0
    a, b = (xr.load_dataset(d / "result.nc", engine="h5netcdf") for d in (first, second))
    np.testing.assert_array_equal(a.position.values, b.position.values)


# ----------------------------------------------------------------------------- huge runs, Ctrl-C
def test_a_huge_run_is_refused_with_its_estimate(cli, no_compute):
    res = cli("run", "swarm-reconfig", "--set", "n_satellites=10000", "--set", "duration_s=200000")
    assert res.exit_code == 2
    assert "2e+09 satellite-steps" in res.text and "--allow-large" in res.text


def test_a_run_that_would_fill_the_memory_with_records_is_refused(cli, no_compute):
    """3 satellites for 4·10⁶ s recorded every second: 1.2e7 steps is a short compute, but 1.2e7
    satellite-records are GBs; refused by the record interval, with the estimate."""
    res = cli("run", "tumbling", "--set", "duration_s=4e6", "--set", "record_interval_s=1.0",
              "--set", "integrator.step_s=1.0")
    assert res.exit_code == 2, res.text
    assert "record_interval_s: this run keeps 3 satellites × 4,000,001 records = 1.2e+07 satellite-records" in res.text
    assert "--allow-large" in res.text


def test_allow_large_lets_a_large_record_count_run(monkeypatch):
    sim = sys.modules["satform.simulate"]  # the module (satform.simulate is also the function)
    monkeypatch.setattr(sim, "MAX_SATELLITE_RECORDS", 10)
    scenario = load_scenario("tumbling", ["duration_s=5"])
    with pytest.raises(ValueError, match="satellite-records"):
        sim.simulate(scenario)
    assert sim.simulate(scenario, allow_large=True).dataset.sizes["time"] == 6


@pytest.mark.slow
def test_ctrl_c_stops_a_compiled_run_fast_and_writes_nothing(tmp_path):
    """SIGINT during a long compiled run (5·10⁶ steps between records): exit 130 within two seconds,
    one line, nothing written."""
    sats = "".join(f"\n[[satellites]]\nmass_kg = 1.0\ninertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]"
                   f"\nposition_m = [{i}.0, 0.0, 0.0]\nangular_velocity_rad_s = [0.1, 0.2, 0.3]\n" for i in range(40))
    path = tmp_path / "long.toml"
    path.write_text('name = "long"\nduration_s = 100000.0\nrecord_interval_s = 50000.0\n[integrator]\nstep_s = 0.01\n'
                    + sats, encoding="utf-8")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "satform.cli", "run", str(path), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # imported, compiled or loaded, and inside the kernel
    assert proc.poll() is None, proc.communicate()
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    elapsed = time.perf_counter() - sent
    assert proc.returncode == 130, (stdout, stderr)
    assert elapsed < 2.5, elapsed
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def test_the_first_compilation_is_announced(monkeypatch, caplog):
    import logging

    import satform.sim.compiled as compiled
    monkeypatch.setattr(compiled, "will_compile", lambda kernel, model: True)
    with caplog.at_level(logging.INFO, logger="satform"):
        satform.simulate(load_scenario("tumbling", ["duration_s=1"]))
    messages = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("compiling the numba kernel 'rigid_bodies'") for m in messages), messages
    assert any(m.startswith("compiled the numba kernel 'rigid_bodies' in") for m in messages), messages


def test_campaign_interruption_says_how_to_resume(cli, tmp_path, monkeypatch):
    import satform.campaign

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(satform.campaign, "run_campaign", interrupted)
    res = cli("campaign", "attitude-sync", "--runs", "2", "--out", tmp_path / "c")
    assert res.exit_code == 130 and "again to resume" in res.text


# ----------------------------------------------------------------------------- physical sanity
@pytest.mark.parametrize("orbit, message", [
    ({"altitude_m": 0.0}, "must be greater than 0"),
    ({"radius_m": 6000e3}, "at or below the Earth's surface"),
    ({"altitude_m": 80e3}, "below 100 km"),
])
def test_orbits_that_cannot_be_are_refused(orbit, message, scenario_data):
    data = scenario_data({"orbit": orbit, "environment": {"torques": [{"type": "gravity_gradient"}]}})
    from satform.scenario.loader import validate_scenario
    with pytest.raises(ScenarioError, match=message):
        validate_scenario(data)


def test_a_low_orbit_can_be_flown_on_purpose_with_a_warning(scenario_data):
    from satform.components.spec import ScenarioWarning
    from satform.scenario.loader import validate_scenario
    data = scenario_data({"orbit": {"altitude_m": 80e3, "allow_low_altitude": True}})
    with pytest.warns(ScenarioWarning, match="allowed by allow_low_altitude"):
        validate_scenario(data)


def test_duplicate_names_are_refused(scenario_data):
    from satform.scenario.loader import validate_scenario
    with pytest.raises(ScenarioError, match="the name 'a' is given to more than one satellite"):
        validate_scenario(scenario_data({"satellites.1.name": "a", "satellites.2.name": "a"}))


def test_names_are_in_the_outputs_and_the_warnings(scenario_data):
    from satform.components.spec import ScenarioWarning
    from satform.scenario.loader import validate_scenario
    data = scenario_data({"satellites.1.name": "leader", "satellites.2.name": "follower",
                          "satellites.2.attitude_quat": [0.0, 0.0, 0.0, 2.0]})
    with pytest.warns(ScenarioWarning, match=r"satellite 2 'follower' \(satellites.2\): attitude_quat"):
        scenario = validate_scenario(data)
    ds = satform.simulate(scenario).dataset
    assert list(ds["name"].values) == ["leader", "follower"] and ds["name"].dims == ("sat",)


@pytest.mark.slow
def test_satellites_starting_in_contact_are_named(cli, tmp_path):
    res = cli("run", "spheres-reconfig", "--set", "duration_s=1", "--set", "satellites.2.initial_offset_m=[-4.9, 0.0, 0.0]",
              "--no-report", "--out", tmp_path / "r")
    assert "satellite 1 and satellite 2 start 0.1 m apart, closer than their contact distance (0.22 m)" in res.text


def test_a_satellite_inside_the_earth_is_refused(scenario_data, no_compute):
    from satform.scenario.build import build
    from satform.scenario.loader import validate_scenario
    data = scenario_data({"reference_frame": "earth_centred_inertial",
                          "environment": {"forces": [{"type": "two_body"}]}})
    with pytest.raises(ValueError, match=r"satellites.1.position_m: 0.0 km from the Earth's centre, inside the Earth"):
        build(validate_scenario(data))


def test_a_satellite_inside_the_earth_is_refused_in_the_lvlh_frame_too(cli, no_compute):
    """Axis 3 of LVLH points to the Earth's centre: 6,700 km down from a 400 km orbit is inside."""
    res = cli("run", "drift-pair", "--set", "satellites.2.position_m=[0.0, 0.0, 6.7e6]")
    assert res.exit_code == 2, res.text
    assert "satellites.2.position_m: 78.1 km from the Earth's centre, inside the Earth" in res.text
    assert "axis 3 toward the Earth's centre" in res.text


@pytest.mark.parametrize("forces", [[], [{"type": "j2"}], [{"type": "drag", "area_m2": 1.0}]])
def test_a_moving_formation_in_lvlh_without_central_gravity_is_refused(forces, cli, tmp_path, write_scenario,
                                                                       no_compute):
    import tomllib

    from satform.scenario.loader import scenario_text
    data = tomllib.loads(scenario_text("drift-pair"))
    data["environment"]["forces"] = forces
    res = cli("run", write_scenario(data))
    assert res.exit_code == 2, res.text
    assert "environment.forces: the lvlh frame needs central gravity, a 'two_body' or 'cw' force" in res.text
    assert "'j2', 'drag' and 'constant' are perturbations" in res.text


def test_an_attitude_run_in_lvlh_needs_no_gravity_force(scenario_data):
    """Nothing moves the satellites (no force, no force command, at rest): no central gravity asked."""
    from satform.scenario.build import build
    from satform.scenario.loader import validate_scenario
    data = scenario_data({"reference_frame": "lvlh", "orbit": {"altitude_m": 500e3},
                          "environment": {"torques": [{"type": "gravity_gradient"}]}})
    build(validate_scenario(data))


def test_two_satellites_at_one_point_are_warned_when_they_move(cli, tmp_path):
    res = cli("run", "drift-pair", "--set", "satellites.2.position_m=[0.0, 0.0, 0.0]", "--set", "duration_s=20",
              "--no-report", "--out", tmp_path / "r")
    assert res.exit_code == 0, res.text
    assert "satellite 1 'leader' and satellite 2 'follower' start at the same position [0.0, 0.0, 0.0] m" in res.text


# ----------------------------------------------------------------------------- messages
def test_negative_seed_says_which_key_in_every_scenario(cli):
    from satform.scenario.loader import builtin_names
    for name in builtin_names():
        res = cli("run", name, "--seed", "-1")
        assert res.exit_code == 2 and "seed: must be greater than or equal to 0" in res.text, (name, res.text)


def test_version_and_flags_without_types(cli):
    assert cli("--version").stdout.strip() == satform.__version__
    for command in ((), ("run",), ("campaign",)):
        text = cli(*command, "--help").stdout
        assert "<bool>" not in text and "--help" in text


def test_plural_in_the_summary_table(cli, tmp_path, scenario_data, write_scenario):
    data = scenario_data()
    data["satellites"] = data["satellites"][:1]
    res = cli("run", write_scenario(data), "--out", tmp_path / "r", "--no-report")
    assert "1 satellite," in res.stdout and "1 satellites" not in res.stdout


def test_summary_table_shows_the_metrics_that_apply(cli, tmp_path):
    moving = cli("run", "drift-pair", "--set", "duration_s=100", "--out", tmp_path / "d", "--no-report")
    assert "min_pairwise_distance_m" in moving.stdout and "uub_bound" not in moving.stdout
    still = cli("run", "tumbling", "--set", "duration_s=1", "--out", tmp_path / "r", "--no-report")
    assert "min_pairwise_distance_m" not in still.stdout and "delta_v" not in still.stdout  # attitude only
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["metrics"]["uub_bound"] is None  # DESIGN A.4: summary.json keeps them all
    assert summary["metrics"]["min_pairwise_distance_m"] == 10.0


# ----------------------------------------------------------------------------- consistency
def test_a_satellite_has_one_colour_in_figures_and_report():
    from satform.plots.common import _sat_colors
    from satform.report.common import _PALETTE
    sats = np.array([1, 2, 3, 11, 12])
    assert _sat_colors(sats) == [_PALETTE[(s - 1) % len(_PALETTE)] for s in sats]


def test_thrusters_are_numbered_from_1():
    ds = satform.simulate(load_scenario("spheres-reconfig", ["duration_s=1"])).dataset
    assert list(ds["thruster"].values) == list(range(1, 13))


def test_histograms_have_a_labelled_axis():
    from satform.campaign_outputs import metric_unit
    assert [metric_unit(c) for c in ("settling_time_s", "delta_v_m_s.2", "max_torque_per_axis_Nm",
                                     "final_tracking_error_mrp", "dispersed.satellites.2.mass_kg")] == \
        ["s", "m/s", "N·m", "1", "1"]


@pytest.mark.parametrize("name", ["attitude-feedback", "attitude-sync"])
def test_kernel_calls_cut_between_records_give_the_same_run(name, monkeypatch):
    """A run in kernel calls of 7 satellite-steps (cut anywhere between records and samples) is
    bit-identical to one call: so a long record interval cannot make a call Ctrl-C must wait for."""
    import satform.sim.kernels as kernels

    scenario = load_scenario(name, ["duration_s=3"])
    whole = satform.simulate(scenario).dataset
    monkeypatch.setattr(kernels, "CHUNK_SATELLITE_STEPS", 7)
    run = satform.simulate(scenario)
    assert run.summary["integrator"]["kernel"] == "numba", run.summary["integrator"]
    cut = run.dataset
    for var in ("attitude", "angular_velocity", "torque"):
        np.testing.assert_array_equal(cut[var].values, whole[var].values, err_msg=var)


def test_a_controller_without_its_guidance_is_refused_before_it_is_built(cli, tmp_path):
    """Found by the input fuzzer: the adaptive law with its [guidance] table deleted crashed while
    being built (AttributeError); it is a message naming what is missing."""
    shown = cli("show", "attitude-sync")
    text = shown.stdout.split("[guidance]")
    rest = text[1].split("\n[", 1)
    path = tmp_path / "no-guidance.toml"
    path.write_text(text[0] + ("[" + rest[1] if len(rest) > 1 else ""))
    res = cli("run", path, "--out", tmp_path / "run")
    assert res.exit_code == 2, res.text
    assert "controller type 'adaptive_sync': follows a guidance of type 'attitude_targets'; the scenario has no " \
           "[guidance] table" in res.text.replace("\n", " ").replace("  ", " ")


def test_a_cluster_campaign_without_dask_says_what_to_install(cli, tmp_path, monkeypatch):
    """--scheduler needs dask.distributed (an optional extra): refused before anything is written."""
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import raises ImportError
    out = tmp_path / "campaign"
    res = cli("campaign", "tumbling", "--runs", "2", "--scheduler", "tcp://localhost:8786", "--out", out)
    assert res.exit_code == 2, res.text
    assert "pip install 'satform[dask]'" in res.text.replace("\n", "") and not out.exists()


@pytest.mark.parametrize("setting, message", [
    ("satellite_defaults.mass_kg=0", "satellite_defaults.mass_kg: must be greater than 0"),
    ("satelites.2.mass_kg=3", "no 'satelites' list to take entry 2 from (did you mean 'satellites'?)"),
    ("integrator.step_s=1e-9", "duration_s / integrator.step_s: this run is 4 satellites ×"),
])
def test_messages_name_the_key_the_user_wrote(setting, message, cli, no_compute):
    """A default's error is reported once under [satellite_defaults] (not once per satellite), a
    misspelled list gets the close match, and a tiny step is named with the duration."""
    res = cli("run", "attitude-sync", "--set", setting)
    assert res.exit_code == 2, res.text
    text = " ".join(res.text.split())
    assert message in text and text.count("mass_kg: must be") <= 1
