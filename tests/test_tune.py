"""``satform tune``: expressions, search space, the search, its outputs, resuming and refusals."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from satform import simulate
from satform.cli import app
from satform.metrics import position_settling_time
from satform.scenario.loader import load_scenario
from satform.tune import TuneError, run_tune
from satform.tune.expressions import (
    ExpressionError,
    parse_constraint,
    parse_objective,
    unflatten,
)
from satform.tune.space import ParamError, parse_param

# A cheap scenario: seed B's four satellites over 20 s (the compiled attitude kernel).
SCENARIO = "attitude-sync"
SHORT = ["duration_s=20"]
KQ = "controller.k_q=10:200:log"
ERROR = "final_attitude_error_rad"


def _keys(values: dict):
    def lookup(name):
        if name not in values:
            raise KeyError(name)
        return values[name]
    return lookup


# ------------------------------------------------------------------ expressions
def test_objective_reads_metrics_keys_and_list_metrics():
    direction, expr = parse_objective("max(delta_v_m_s) + 2 * controller.k_q - sqrt(4)")
    assert direction == "minimize"
    metrics = unflatten({"delta_v_m_s.1": 0.5, "delta_v_m_s.2": 1.5, "seed": 3})
    assert expr.value(metrics, _keys({"controller.k_q": 10.0})) == pytest.approx(1.5 + 20.0 - 2.0)
    assert parse_objective("max:sum(delta_v_m_s)")[0] == "maximize"
    assert parse_objective("max:sum(delta_v_m_s)")[1].value(metrics, _keys({})) == pytest.approx(2.0)
    assert parse_objective("1e-3 * x")[1].value({"x": 2.0}, _keys({})) == pytest.approx(2e-3)


def test_a_null_metric_makes_the_expression_null():
    _, expr = parse_objective("settling_time_s / 2")
    assert expr.value({"settling_time_s": None}, _keys({})) is None
    assert unflatten({"d.1": 1.0, "d.2": None})["d"] is None


def test_constraint_violation_sign():
    c = parse_constraint("min_pairwise_distance_m >= 0.6")
    assert c.violation({"min_pairwise_distance_m": 0.5}, _keys({})) == pytest.approx(0.1)
    assert c.violation({"min_pairwise_distance_m": 0.7}, _keys({})) == pytest.approx(-0.1)
    c = parse_constraint("controller.k_q > (2 + e**2) / (2*e)")
    assert c.violation({}, _keys({"controller.k_q": 3.0, "e": 1.0})) == pytest.approx(1.5 - 3.0)
    assert c.violation({}, _keys({"controller.k_q": 1.0, "e": 1.0})) > 0


@pytest.mark.parametrize("text, rule", [
    ("__import__('os')", "can be called"),
    ("x.__class__()", "can be called"),
    ("'a' < 1", "not a number"),
    ("a < b < c", "one comparison"),
    ("a == b", "only <=, <, >= and >"),
    ("a +", "not an expression"),
    ("a", "one comparison"),
    ("", "empty"),
])
def test_bad_constraints_are_refused(text, rule):
    with pytest.raises(ExpressionError, match=rule):
        parse_constraint(text)


def test_shape_and_arity_are_checked_even_when_a_metric_is_null():
    _, expr = parse_objective("settling_time_s + k_omega_final")
    with pytest.raises(ExpressionError, match="4 values"):
        expr.value(unflatten({"settling_time_s": None, **{f"k_omega_final.{i}": 1.0 for i in range(1, 5)}}),
                   _keys({}))
    with pytest.raises(ExpressionError, match="sqrt takes one argument"):
        parse_objective("sqrt(final_attitude_error_rad, 2)")
    with pytest.raises(ExpressionError, match="one direction"):
        parse_objective("min:max:final_attitude_error_rad")
    assert parse_objective("log(x - 1)")[1].value({"x": 0.5}, _keys({})) is None  # not finite: null


def test_bad_objectives_are_refused():
    with pytest.raises(ExpressionError, match="comparison"):
        parse_objective("settling_time_s < 3")
    with pytest.raises(ExpressionError, match="lambda|Lambda"):
        parse_objective("(lambda: 1)()")
    _, expr = parse_objective("delta_v_m_s")
    with pytest.raises(ExpressionError, match="2 values"):
        expr.value(unflatten({"delta_v_m_s.1": 1.0, "delta_v_m_s.2": 2.0}), _keys({}))
    _, expr = parse_objective("nonsense_metric")
    with pytest.raises(ExpressionError, match="neither a metric.*settling_time_s"):
        expr.value({"settling_time_s": 3.0}, _keys({}))


# ------------------------------------------------------------------ search space
def test_param_syntax():
    p = parse_param("controller.k_q=10:200:log")
    assert (p.key, p.low, p.high, p.scale) == ("controller.k_q", 10.0, 200.0, "log")
    assert parse_param("a.b=1:5:int").distribution().high == 5
    assert parse_param("a=0.1:0.9").scale == "linear"
    assert parse_param("a=['x', 'y']").choices == ("x", "y")
    for bad, rule in [("a", "expected"), ("a=5:1", "LOW must be < HIGH"), ("a=0:1:log", "LOW > 0"),
                      ("a=0.5:3:int", "whole"), ("a=1:2:cube", "'cube'"), ("a=[1]", "two choices"),
                      ("a=x:2", "not a number"), ("=1:2", "empty"), ("a=1:inf", "not a finite number"),
                      ("a=[5, 5]", "more than once")]:
        with pytest.raises(ParamError, match=rule):
            parse_param(bad)


def test_position_settling_time():
    t = np.arange(5.0)
    target = np.zeros((2, 3))
    pos = np.zeros((5, 2, 3))
    pos[:, 1, 0] = [1.0, 0.5, 0.01, 0.03, 0.0]  # leaves the 2 cm ball again at t = 3
    assert position_settling_time(t, pos, target) == 4.0
    pos[3, 1, 0] = 0.0
    assert position_settling_time(t, pos, target) == 2.0
    pos[-1, 1, 0] = 0.05
    assert position_settling_time(t, pos, target) is None


# ------------------------------------------------------------------ the search
@pytest.fixture(scope="module")
def small_tune(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "t"
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], constraints=[f"{ERROR} <= 10"], budget=3,
                      out_dir=out, overrides=SHORT, workers=1)
    return out, result


@pytest.mark.slow
def test_tune_writes_its_outputs_and_the_best_scenario_reproduces_its_value(small_tune):
    out, result = small_tune
    for name in ("tune.toml", "tune.db", "trials.csv", "best.toml", "tune.json", "report.html"):
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "trials.csv")
    assert list(table["state"]) == ["ran"] * 3 and table["feasible"].all()
    best = table.loc[table[ERROR].idxmin()]
    assert result.best["trial"] == best["trial"]
    summary = json.loads((out / "tune.json").read_text())
    assert summary["complete"] and summary["trials_run_now"] == 3 and summary["best"]["trial"] == best["trial"]
    again = simulate(load_scenario(out / "best.toml")).summary["metrics"][ERROR]
    assert again == pytest.approx(best[ERROR], rel=1e-12)
    assert load_scenario(out / "best.toml").controller.k_q == pytest.approx(best["param.controller.k_q"])
    page = (out / "report.html").read_text()
    assert "best-trials" in page and "against the trials" in page


@pytest.mark.slow
def test_resume_runs_only_the_missing_trials(small_tune, tmp_path):
    out, first = small_tune
    before = pd.read_csv(out / "trials.csv")
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], constraints=[f"{ERROR} <= 10"], budget=5,
                      out_dir=out, overrides=SHORT, workers=1)
    assert (result.trials_resumed, result.trials_run) == (3, 2)
    after = pd.read_csv(out / "trials.csv")
    pd.testing.assert_frame_equal(after.iloc[:3][before.columns].drop(columns="wall_s"), before.drop(columns="wall_s"))
    assert after["param.controller.k_q"].nunique() == 5  # the resumed sampler does not replay the first trials
    with pytest.raises(TuneError, match="different tune.*budget|different tune.*param"):
        run_tune(SCENARIO, params=["controller.k_q=10:100:log"], objectives=[ERROR], budget=5, out_dir=out,
                 overrides=SHORT, workers=1)


def test_key_constraints_refuse_trials_before_they_run(tmp_path):
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], constraints=["controller.k_q >= 100"], budget=2,
                      out_dir=tmp_path / "t", overrides=SHORT, workers=1)
    table = result.table
    ran, refused = table[table.state == "ran"], table[table.state == "refused"]
    assert len(ran) == 2 and (ran["param.controller.k_q"] >= 100).all() and ran["feasible"].all()
    assert (refused["runs"] == 0).all() and (refused["param.controller.k_q"] < 100).all()
    assert refused["reason"].str.contains("before running").all()


def test_metric_constraints_mark_trials_infeasible(tmp_path):
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], constraints=[f"{ERROR} <= -1"], budget=2,
                      out_dir=tmp_path / "t", overrides=SHORT, workers=1)
    assert (result.table.state == "ran").all() and not result.table["feasible"].any()
    assert result.best is None and not (tmp_path / "t" / "best.toml").exists()


@pytest.mark.slow
def test_the_objective_is_the_statistic_over_the_runs(tmp_path):
    """--seeds 3 --statistic max: the table's objective is the largest of the three runs' values
    (each rerun alone here), not their mean."""
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], budget=2, out_dir=tmp_path / "t", seeds=3,
                      statistic="max", overrides=SHORT, workers=1)
    row = result.table.iloc[0]
    alone = [simulate(load_scenario(SCENARIO, SHORT + [f"controller.k_q={float(row['param.controller.k_q'])!r}",
                                                       f"seed={seed}"])).summary["metrics"][ERROR]
             for seed in map(int, row["run_seeds"].split())]
    assert row[ERROR] == pytest.approx(max(alone), rel=1e-12)
    assert row["mean." + ERROR] == pytest.approx(np.mean(alone), rel=1e-12)
    assert max(alone) > np.mean(alone)


@pytest.mark.slow
def test_two_objectives_give_a_pareto_front(tmp_path):
    out = tmp_path / "t"
    result = run_tune(SCENARIO, params=[KQ, "controller.epsilon_fraction=0.3:0.95"],
                      objectives=[ERROR, "max:min_pairwise_distance_m - controller.k_q"], budget=8, out_dir=out,
                      overrides=SHORT, workers=1)
    summary = json.loads((out / "tune.json").read_text())
    front = result.table[result.table.trial.isin(summary["pareto_trials"])]
    assert len(front) >= 1 and len(list((out / "pareto").glob("trial-*.toml"))) == len(front)
    ran = result.table[result.table.feasible]
    a, b = ran[ERROR].to_numpy(), -ran["max:min_pairwise_distance_m - controller.k_q".removeprefix("max:")].to_numpy()
    for _, row in front.iterrows():  # no feasible trial dominates a member of the front
        fa, fb = row[ERROR], -row["min_pairwise_distance_m - controller.k_q"]
        assert not np.any((a <= fa) & (b <= fb) & ((a < fa) | (b < fb)))


def test_bad_inputs_are_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "t"
    cases = [
        (dict(params=["controller.kq=1:2"]), "controller.kq.*unknown key"),
        (dict(params=["controller.k_q=-1:2"]), "refuses controller.k_q = -1"),
        (dict(params=[KQ, KQ]), "more than once"),
        (dict(objectives=[]), "one or two objectives"),
        (dict(objectives=["a", "b", "c"]), "one or two objectives"),
        (dict(statistic="p200"), "--statistic"),
        (dict(statistic="max"), "with --seeds 1"),
        (dict(sampler="grid"), "--sampler"),
        (dict(budget=0), "--budget"),
        (dict(overrides=SHORT + ["controller.k_q=5"]), "also given with --set"),
        (dict(dispersions=["controller.k_q=normal(100, 1)"]), "also given with --disperse"),
    ]
    for change, rule in cases:
        kwargs = dict(params=[KQ], objectives=[ERROR], budget=1, out_dir=out, overrides=SHORT, workers=1) | change
        with pytest.raises(TuneError, match=rule):
            run_tune(SCENARIO, **kwargs)
        assert not out.exists()


def test_an_unknown_metric_is_named_after_the_first_trial(tmp_path):
    out = tmp_path / "t"
    with pytest.raises(ExpressionError, match="--objective 'settling_tme_s'.*neither a metric.*did you mean "
                                              "'settling_time_s'"):
        run_tune(SCENARIO, params=[KQ], objectives=["settling_tme_s"], budget=4, out_dir=out, overrides=SHORT,
                 workers=1)
    assert not out.exists()  # nothing left behind: the corrected command can use the same --out
    result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], budget=1, out_dir=out, overrides=SHORT, workers=1)
    assert result.trials_run == 1


def test_cli_tune_and_its_errors(tmp_path):
    runner = CliRunner()
    out = tmp_path / "t"
    res = runner.invoke(app, ["tune", SCENARIO, "--param", KQ, "--objective", ERROR, "--budget", "2", "--out",
                              str(out), "--set", "duration_s=20", "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "best: trial" in res.output and (out / "best.toml").is_file()
    res = runner.invoke(app, ["tune", SCENARIO, "--param", "controller.k_q=1", "--objective", ERROR, "--budget", "2",
                              "--out", str(tmp_path / "u")])
    assert res.exit_code == 2 and "KEY=LOW:HIGH" in res.output


@pytest.mark.slow
def test_a_trial_killed_after_its_run_but_before_its_result_is_not_counted():
    """SIGKILL between a trial's "simulated" mark and its tell leaves it running: on resume it is
    marked interrupted, asked again, and not counted towards the budget (that race made the
    resumed tune below end one completed trial short)."""
    import optuna

    from satform.tune.runner import _requeue_interrupted, simulated_trials
    study = optuna.create_study()
    done = study.ask({"x": optuna.distributions.FloatDistribution(0.0, 1.0)})
    done.set_user_attr("simulated", True)
    study.tell(done, 1.0)
    killed = study.ask({"x": optuna.distributions.FloatDistribution(0.0, 1.0)})
    killed.set_user_attr("simulated", True)  # the process dies here
    assert simulated_trials(study) == 2
    assert _requeue_interrupted(study) == 1 and simulated_trials(study) == 1
    assert study.get_trials(deepcopy=False)[-1].state.name == "WAITING"  # asked again, same values


def test_a_killed_tune_resumes_without_rerunning_completed_trials(tmp_path):
    """A tune killed with SIGKILL mid-search: the same command again keeps every completed trial
    (same values, same objective) and runs only up to the budget."""
    out = tmp_path / "t"
    cmd = [sys.executable, "-m", "satform.cli", "tune", SCENARIO, "--param", KQ, "--objective", ERROR,
           "--budget", "8", "--out", str(out), "--set", "duration_s=60", "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    done = pd.DataFrame()
    while time.time() < deadline:
        time.sleep(0.2)
        if (out / "trials.csv").is_file():
            done = pd.read_csv(out / "trials.csv")
            if (done.state == "ran").sum() >= 2:
                break
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = pd.read_csv(out / "trials.csv")
    ran_before = done[done.state == "ran"]
    assert 2 <= len(ran_before) < 8
    assert not json.loads((out / "tune.json").read_text())["complete"]
    finished = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    summary = json.loads((out / "tune.json").read_text())
    after = pd.read_csv(out / "trials.csv")
    assert summary["complete"] and (after.state == "ran").sum() == 8
    assert summary["trials_resumed"] + summary["trials_run_now"] == 8
    assert summary["trials_resumed"] >= len(ran_before)
    kept = after.set_index("trial").loc[ran_before.trial]
    np.testing.assert_array_equal(kept["param.controller.k_q"], ran_before["param.controller.k_q"])
    np.testing.assert_array_equal(kept[ERROR], ran_before[ERROR])
    assert math.isfinite(after[ERROR].min())


@pytest.mark.slow
def test_tune_on_a_dask_cluster(tmp_path):
    """Trials run on the cluster's workers; each trial's value is the one its scenario gives alone."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        result = run_tune(SCENARIO, params=[KQ], objectives=[ERROR], budget=3, out_dir=tmp_path / "t",
                          overrides=SHORT, scheduler=cluster.scheduler_address)
    assert (result.table.state == "ran").sum() == 3
    row = result.table.iloc[-1]
    scenario = load_scenario(SCENARIO, SHORT + [f"controller.k_q={float(row['param.controller.k_q'])!r}",
                                                f"seed={int(row['run_seeds'])}"])
    assert simulate(scenario).summary["metrics"][ERROR] == pytest.approx(row[ERROR], rel=1e-12)
