"""``satform campaign``: determinism over workers and executors, batching, resumption after
a real kill, dispersions, aggregate statistics, outputs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import satform
from satform import campaign
from satform.campaign import CampaignError, parse_dispersion, plan_campaign, run_campaign, run_chunk, run_seed
from satform.campaign_outputs import aggregate_statistics, chunk_path, make_row
from satform.cli import app

pytestmark = pytest.mark.filterwarnings("ignore::satform.scenario.schema.ScenarioWarning")

SHORT = ["duration_s=5"]
TINY = ["duration_s=1"]


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    """6 short attitude-sync runs in 3 chunks, one worker (in this process)."""
    out = tmp_path_factory.mktemp("one-worker")
    result = run_campaign("attitude-sync", 6, overrides=SHORT, workers=1, batch_size=2, out_dir=out)
    return result, pd.read_parquet(out / "campaign.parquet")


@pytest.mark.slow
def test_one_and_two_workers_give_identical_tables(one_worker, tmp_path):
    result1, table1 = one_worker
    result2 = run_campaign("attitude-sync", 6, overrides=SHORT, workers=2, batch_size=2, out_dir=tmp_path)
    table2 = pd.read_parquet(tmp_path / "campaign.parquet")
    pd.testing.assert_frame_equal(table1, table2, check_exact=True)
    assert list(table1["run"]) == list(range(6))
    assert list(table1["seed"]) == [run_seed(1, k) for k in range(6)]
    assert (table1["error"] == "").all()
    # the runs differ (their noise does), so equal tables are not a coincidence
    assert table1["tracking_error_norm_final"].nunique() == 6
    assert result1.chunks_computed == result2.chunks_computed == 3


@pytest.mark.slow
def test_dask_cluster_gives_the_same_table(one_worker, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        run_campaign("attitude-sync", 6, overrides=SHORT, batch_size=2, out_dir=tmp_path,
                     scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(one_worker[1], pd.read_parquet(tmp_path / "campaign.parquet"),
                                  check_exact=True)


def _numeric(row: dict) -> dict:
    return {k: v for k, v in row.items() if isinstance(v, float)}


def test_batched_run_equals_each_run_alone():
    """Three seeds as ONE batched model vs satform.simulate of each run's scenario: the same
    metrics to round-off (noise streams and disturbance realizations are per run)."""
    plan = plan_campaign("attitude-sync", 3, overrides=["duration_s=20"])
    assert len(campaign._groups(plan.specs)) == 1  # really one batch
    batched = run_chunk(plan.specs)
    for spec, row in zip(plan.specs, batched):
        alone = make_row(spec.run, spec.seed, {}, satform.simulate(spec.scenario).summary["metrics"])
        assert row.keys() == alone.keys()
        for key, value in _numeric(alone).items():
            np.testing.assert_allclose(row[key], value, rtol=1e-10, atol=1e-13, err_msg=key)
    assert len({r["tracking_error_norm_final"] for r in batched}) == 3


def test_batch_with_a_diverging_run_falls_back_to_single_runs(monkeypatch):
    """A failure of the batched model reruns the group one by one (only the bad run fails)."""
    from satform.sim.engine import SimulationError

    def boom(group):
        raise SimulationError("non-finite")

    monkeypatch.setattr(campaign, "_run_batched", boom)
    plan = plan_campaign("attitude-sync", 2, overrides=TINY)
    rows = run_chunk(plan.specs)
    assert [r["error"] for r in rows] == ["", ""]
    assert all(np.isfinite(r["final_tracking_error_mrp"]) for r in rows)


def _stat(path):
    st = os.stat(path)
    return st.st_ino, st.st_mtime_ns, st.st_size


def _command(out):
    return [sys.executable, "-m", "satform.cli", "campaign", "attitude-sync", "--runs", "24",
            "--batch-size", "1", "--workers", "2", "--set", "duration_s=5", "--out", str(out)]


def _wait_for_chunks(out, proc, n, timeout_s=180.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if len(list((out / "runs").glob("chunk-*.parquet"))) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError("no chunk files appeared")


def _group_gone(pgid, timeout_s=30.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_killed_campaign_resumes_without_recomputing(tmp_path):
    out = tmp_path / "camp"
    proc = subprocess.Popen(_command(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        _wait_for_chunks(out, proc, 3)
        os.kill(proc.pid, signal.SIGKILL)  # the campaign process only; its workers must follow
        proc.wait(timeout=30)
        assert proc.returncode == -signal.SIGKILL
        assert _group_gone(proc.pid), "worker processes outlived the killed campaign"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()
    before = {p.name: _stat(p) for p in (out / "runs").glob("chunk-*.parquet")}
    assert 3 <= len(before) < 24
    assert not (out / "campaign.parquet").exists()

    done = subprocess.run(_command(out), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resumed: {len(before)} chunks" in done.stderr
    for name, stat in before.items():  # finished chunks untouched
        assert _stat(out / "runs" / name) == stat
    table = pd.read_parquet(out / "campaign.parquet")
    assert sorted(table["run"]) == list(range(24)) and table["run"].is_unique
    assert (table["error"] == "").all()
    assert len(list((out / "runs").glob("chunk-*.parquet"))) == 24
    assert not list((out / "runs").glob(".*.tmp"))


@pytest.mark.slow
def test_a_different_command_on_the_same_directory_is_refused(tmp_path):
    run_campaign("attitude-sync", 2, overrides=TINY, workers=1, out_dir=tmp_path)
    stats = _stat(chunk_path(tmp_path, 0))
    with pytest.raises(CampaignError, match="runs: 2 → 3"):
        run_campaign("attitude-sync", 3, overrides=TINY, workers=1, out_dir=tmp_path)
    with pytest.raises(CampaignError, match="set"):
        run_campaign("attitude-sync", 2, overrides=["duration_s=2"], workers=1, out_dir=tmp_path)
    again = run_campaign("attitude-sync", 2, overrides=TINY, workers=1, out_dir=tmp_path)  # same: fine
    assert again.chunks_computed == 0 and _stat(chunk_path(tmp_path, 0)) == stats


@pytest.mark.parametrize("item, key", [
    ("controller.k_q=gauss(50,1)", "controller.k_q"),
    ("controller.k_q=normal(50)", "controller.k_q"),
    ("controller.k_q=uniform(60,40)", "controller.k_q"),
    ("controller.k_q=normal(50,abc)", "controller.k_q"),
    ("satellites.2.inertia_kg_m2=scale_normal(-0.1)", "satellites.2.inertia_kg_m2"),
    ("satellites.2.inertia_kg_m2=0.1", "satellites.2.inertia_kg_m2"),
    ("satellites.9.mass_kg=normal(100,1)", "satellites.9.mass_kg"),
    ("controller.epsilon=scale_normal(0.1)", "controller.epsilon"),  # unset: nothing to scale
    ("satellites.2.name=scale_normal(0.1)", "satellites.2.name"),
    ("seed=normal(1,2)", "seed"),
    ("controller.k_q", "controller.k_q"),
    ("shapers.2.torque_Nm=normal(5,1)", "shapers.2.torque_Nm"),  # one shaper: entries from 1
    ("shapers.0.torque_Nm=normal(5,1)", "shapers.0.torque_Nm"),
])
def test_dispersion_errors_name_the_key(item, key):
    with pytest.raises(CampaignError, match=f"--disperse '?{key}"):
        plan_campaign("attitude-sync", 2, overrides=TINY + ['satellites.2.name="two"'], dispersions=[item])


def test_invalid_dispersed_scenario_exits_2_naming_the_key(cli, tmp_path):
    res = cli("campaign", "attitude-sync", "--runs", "3", "--set", "duration_s=1",
              "--disperse", "satellites.2.mass_kg=normal(-100,1)", "--out", tmp_path)
    assert res.exit_code == 2
    assert "satellites.2.mass_kg" in res.text and "run 0" in res.text
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("item, key", [
    ("controller.k_omega=normal(20,1)", "controller.k_omega"),  # not a key of adaptive_sync
    ("satellites.2.offset_m=normal(0,1)", "satellites.2.offset_m"),  # not a vector
    pytest.param("satellites.2.offset_m=choice([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])", "satellites.2.offset_m",
                 marks=[pytest.mark.slow], id="read-by-no-component"),
])
def test_dispersing_a_key_nothing_reads_exits_2(item, key, cli, tmp_path):
    res = cli("campaign", "attitude-sync", "--runs", "2", "--set", "duration_s=1", "--disperse", item,
              "--out", tmp_path)
    assert res.exit_code == 2, res.text
    assert key in res.text
    assert not (tmp_path / "runs").exists()


#: The law is the controller's type: a choice of the whole [controller] table (the two laws have
#: different keys), then its k_q dispersed (dispersions apply in the order given).
LAWS = ('controller=choice({type = "adaptive_sync", epsilon_fraction = 0.95}, '
        '{type = "pd_consensus", k_omega = 50.0})')


def test_dispersions_depend_only_on_run_number():
    disperse = ["satellites.2.inertia_kg_m2=scale_normal(0.05)", LAWS, "controller.k_q=uniform(45,55)",
                "satellites.3.attitude_mrp=offset_normal(0.02)"]
    small = plan_campaign("attitude-sync", 3, overrides=TINY, dispersions=disperse)
    large = plan_campaign("attitude-sync", 40, overrides=TINY, dispersions=disperse)
    nominal = np.array([[90.0, 10.0, 0.0], [10.0, 80.0, 0.0], [0.0, 0.0, 70.0]])
    for a, b in zip(small.specs, large.specs):
        assert a.dispersed == b.dispersed and a.seed == b.seed
    J = np.array([s.scenario.satellites[1].inertia_kg_m2 for s in large.specs])
    np.testing.assert_array_equal(J, np.swapaxes(J, 1, 2))  # symmetric
    assert np.all(J[:, 0, 2] == 0.0) and not np.any(J[:, 0, 0] == nominal[0, 0])
    assert 0.01 < np.std(J[:, 0, 0] / nominal[0, 0]) < 0.1
    k_q = [s.scenario.controller.k_q for s in large.specs]
    assert 45 <= min(k_q) and max(k_q) <= 55
    assert {s.scenario.controller.type for s in large.specs} == {"adaptive_sync", "pd_consensus"}
    for s in large.specs:  # each law keeps its own keys
        assert (s.scenario.controller.epsilon_fraction == 0.95 if s.scenario.controller.type == "adaptive_sync"
                else s.scenario.controller.k_omega == 50.0)
    assert len(campaign._groups(large.specs)) == 40  # no batching across dispersed runs


@pytest.mark.slow
def test_dispersed_values_are_table_columns(tmp_path):
    result = run_campaign("attitude-sync", 2, overrides=TINY + ['name="<script>x</script>"'],
                          dispersions=["satellites.2.inertia_kg_m2=scale_normal(0.05)",
                                       "controller.k_q=normal(50,2)"], workers=1, out_dir=tmp_path)
    t = result.table
    assert "dispersed.satellites.2.inertia_kg_m2.1.2" in t and "dispersed.controller.k_q" in t
    spec = plan_campaign("attitude-sync", 2, overrides=TINY + ['name="<script>x</script>"'],
                         dispersions=["satellites.2.inertia_kg_m2=scale_normal(0.05)",
                                      "controller.k_q=normal(50,2)"]).specs[1]
    assert t.loc[1, "dispersed.controller.k_q"] == spec.scenario.controller.k_q
    page = (tmp_path / "report.html").read_text()
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert page.count("data:image/png;base64,") == len(result.figures) > 0
    agg = json.loads((tmp_path / "aggregate.json").read_text())
    assert agg["runs"] == 2 and "dispersed.controller.k_q" in agg["metrics"]


def test_aggregate_statistics_of_a_known_table():
    x = np.arange(1.0, 101.0)
    y = np.where(x > 90, np.nan, x)  # 10 runs without a value (e.g. never settled)
    table = pd.DataFrame({"run": range(100), "seed": range(100), "x": x, "y": y,
                          "error": ["boom" if i == 3 else "" for i in range(100)]})
    agg = aggregate_statistics(table)
    assert agg["runs"] == 100 and agg["runs_failed"] == 1
    assert set(agg["metrics"]) == {"x", "y"}
    sx = agg["metrics"]["x"]
    assert sx == {"n": 100, "n_missing": 0, "median": 50.5, "p5": pytest.approx(5.95),
                  "p95": pytest.approx(95.05), "mean": 50.5, "min": 1.0, "max": 100.0}
    sy = agg["metrics"]["y"]
    assert sy["n"] == 90 and sy["n_missing"] == 10 and sy["median"] == 45.5 and sy["max"] == 90.0
    assert sy["p95"] == pytest.approx(1 + 0.95 * 89)


def test_row_flattening():
    row = make_row(3, 7, {"satellites.1.inertia_kg_m2": [[1.0, 0.0], [0.0, 2.0]], "controller.type": "pd_consensus"},
                   {"k": [1.5, 2.5], "s": None, "flag": True, "pairs": [[1, 2], [3]]})
    assert row == {"run": 3, "seed": 7, "dispersed.satellites.1.inertia_kg_m2.1.1": 1.0,
                   "dispersed.satellites.1.inertia_kg_m2.1.2": 0.0, "dispersed.satellites.1.inertia_kg_m2.2.1": 0.0,
                   "dispersed.satellites.1.inertia_kg_m2.2.2": 2.0, "dispersed.controller.type": "pd_consensus",
                   "k.1": 1.5, "k.2": 2.5, "s": row["s"], "flag": 1.0, "pairs": "[[1, 2], [3]]", "error": ""}
    assert np.isnan(row["s"])


def test_parse_dispersion_forms():
    assert parse_dispersion("a.b=normal(1, 0.5)").args == (1, 0.5)
    assert parse_dispersion("a=choice([1,0,0], [0,1,0])").args == ([1, 0, 0], [0, 1, 0])
    assert parse_dispersion('a=choice("x", "y")').args == ("x", "y")
    assert parse_dispersion("a=choice(x, y)").args == ("x", "y")
    assert parse_dispersion("a = scale_normal(0.05)").dist == "scale_normal"


def test_cli_campaign_writes_all_outputs(cli, tmp_path):
    assert sum(c.name == "campaign" for c in app.registered_commands) == 1  # the CLI has it once
    res = cli("campaign", "attitude-sync", "--runs", "2", "--set", "duration_s=1", "--workers", "1", "--out", tmp_path)
    assert res.exit_code == 0, res.text
    for name in ("campaign.parquet", "aggregate.json", "campaign.toml", "report.html"):
        assert (tmp_path / name).is_file(), name
    assert list((tmp_path / "figures").glob("hist_*.png"))
    assert "tracking_error_norm_final" in res.text


def test_a_per_satellite_metric_of_a_swarm_gets_one_pooled_histogram(tmp_path):
    """Δv of 40 satellites (columns delta_v_m_s.1 … .40): one figure of all elements, not 40;
    a 3-element metric keeps one figure per element."""
    import pandas as pd

    from satform.campaign_outputs import MAX_ELEMENT_FIGURES, aggregate_statistics, histogram_columns, \
        pooled_groups, write_histograms

    rng = np.random.default_rng(0)
    table = pd.DataFrame({"run": np.arange(6), "seed": np.arange(6), "error": [None] * 6,
                          **{f"delta_v_m_s.{k}": rng.random(6) for k in range(1, 41)},
                          **{f"final_error_m.{k}": rng.random(6) for k in range(1, 4)}})
    assert 40 > MAX_ELEMENT_FIGURES
    assert list(pooled_groups(table)) == ["delta_v_m_s"]
    assert histogram_columns(table) == ["final_error_m.1", "final_error_m.2", "final_error_m.3"]
    names = sorted(p.name for p in write_histograms(table, aggregate_statistics(table), tmp_path))
    assert names == ["hist_delta_v_m_s.all.png", "hist_final_error_m.1.png", "hist_final_error_m.2.png",
                     "hist_final_error_m.3.png"]


def test_satellite_numbers_get_no_statistics():
    """The closest pair's and the farthest satellite's numbers are identifiers: aggregate.json has
    no median of them (nor a histogram); the distance beside them keeps its statistics."""
    import pandas as pd

    from satform.campaign_outputs import aggregate_statistics, histogram_columns
    table = pd.DataFrame({"run": [0, 1, 2], "seed": [5, 6, 7], "error": ["", "", ""],
                          "min_pair.1": [1, 2, 1], "min_pair.2": [3, 3, 2], "max_deviation_sat": [2, 1, 3],
                          "min_pairwise_distance_m": [0.5, 0.7, 0.6]})
    metrics = aggregate_statistics(table)["metrics"]
    assert set(metrics) == {"min_pairwise_distance_m"} and metrics["min_pairwise_distance_m"]["median"] == 0.6
    assert histogram_columns(table) == ["min_pairwise_distance_m"]

