"""``satform tune``: gains chosen by a search over campaigns, under constraints.

Each *trial* is one point of the search space (:mod:`satform.tune.space`): the scenario with
the trial's values set (as ``--set``), run ``seeds`` times (a small campaign with the same
``--disperse`` draws in every trial: common random numbers, so that trials compare on the same
dispersions). Its objective is a statistic over those runs of an expression of their metrics
(:mod:`satform.tune.expressions`), its constraints hold in every run (the worst violation is
kept). The search is optuna's (TPE for one objective, NSGA-II for two; both take the
constraints), in asynchronous form: ``workers`` trials are in flight at once, on local
processes or a Dask cluster, and a new one is asked for whenever one finishes.

Trials that cannot run cost no simulation and do not count towards the budget: a trial whose
constraints over scenario keys alone are violated (checked before it runs), and a trial whose
scenario is refused (e.g. gains outside a controller's theorem). Both are told to the sampler as
infeasible, so that it learns the region.

Resuming: the study is stored in ``DIR/tune.db`` (SQLite) and ``DIR/tune.toml`` records the
inputs; the same command again continues it. Trials that were in flight when the process died
are marked interrupted and asked again with the same values; completed trials are never rerun.
"""

from __future__ import annotations

import logging
import math
import time
import tomllib
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..campaign import (
    CampaignError,
    _check_dask,
    _stop_pool,
    _worker_init,
    plan_campaign,
    run_chunk,
)
from ..files import atomic_write_text
from ..scenario.loader import ScenarioError, scenario_text
from .expressions import (
    Constraint,
    Expression,
    ExpressionError,
    parse_constraint,
    parse_objective,
    unflatten,
)
from .space import Param, ParamError, parse_param, toml_value

__all__ = ["TuneError", "TuneResult", "run_tune", "STATISTICS"]

log = logging.getLogger("satform.tune")

STUDY = "satform-tune"
STATISTICS = "mean, median, min, max or pNN (a percentile, e.g. p90)"
#: the most trials asked for per simulated trial (those refused before running cost nothing)
MAX_ASKS_PER_TRIAL = 20


class TuneError(ValueError):
    """Bad inputs of a tune (the message names the option or key), or a directory of another tune."""


# ------------------------------------------------------------------ inputs
@dataclass(frozen=True)
class TuneInputs:
    """What a tune searches and how; :meth:`identity` is recorded in ``tune.toml``."""

    scenario: str
    scenario_sha256: str
    params: tuple[Param, ...]
    objectives: tuple[tuple[str, Expression], ...]  # (direction, expression)
    constraints: tuple[Constraint, ...]
    seeds: int
    statistic: str
    overrides: tuple[str, ...]
    dispersions: tuple[str, ...]
    sampler: str
    seed: int
    raw: dict = field(default_factory=dict)

    def identity(self) -> dict:
        return {k: self.raw[k] for k in ("scenario", "scenario_sha256", "param", "objective", "constraint", "seeds",
                                         "statistic", "set", "disperse", "sampler", "seed")}


def _parse_statistic(text: str) -> Callable[[np.ndarray], float]:
    named = {"mean": np.mean, "median": np.median, "min": np.min, "max": np.max}
    if text in named:
        return lambda v: float(named[text](v))
    if text.startswith("p") and text[1:].replace(".", "", 1).isdigit() and 0 <= float(text[1:]) <= 100:
        q = float(text[1:])
        return lambda v: float(np.percentile(v, q, method="higher"))  # an observed value: inf stays inf
    raise TuneError(f"--statistic {text!r}: use {STATISTICS}")


def make_inputs(scenario: str | Path, params: Sequence[str], objectives: Sequence[str],
                constraints: Sequence[str], *, seeds: int, statistic: str, overrides: Sequence[str],
                dispersions: Sequence[str], sampler: str | None, seed: int) -> TuneInputs:
    """Parse and check the options (before anything runs or is written)."""
    import hashlib
    try:
        parsed = tuple(parse_param(p) for p in params)
        objs = tuple(parse_objective(o) for o in objectives)
        cons = tuple(parse_constraint(c) for c in constraints)
    except (ParamError, ExpressionError) as err:
        raise TuneError(str(err)) from None
    if not parsed:
        raise TuneError("--param: give at least one KEY=LOW:HIGH to search")
    keys = [p.key for p in parsed]
    dispersed = {d.split("=", 1)[0].strip() for d in dispersions}
    for key in keys:
        if keys.count(key) > 1:
            raise TuneError(f"--param {key}: given more than once")
        if key in {o.split("=", 1)[0].strip() for o in overrides}:
            raise TuneError(f"--param {key}: also given with --set; a searched key takes the trial's value")
        if key in dispersed:
            raise TuneError(f"--param {key}: also given with --disperse; a searched key takes the trial's value")
    if not 1 <= len(objs) <= 2:
        raise TuneError(f"--objective: give one or two objectives, got {len(objs)}")
    if seeds < 1:
        raise TuneError(f"--seeds: at least 1 run per trial, got {seeds}")
    _parse_statistic(statistic)
    if seeds == 1 and statistic != "mean":
        raise TuneError(f"--statistic {statistic}: with --seeds 1 a trial has one run, whose value every statistic "
                        "is; give --seeds K > 1")
    sampler = sampler or ("tpe" if len(objs) == 1 else "nsga2")
    if sampler not in ("tpe", "nsga2", "random"):
        raise TuneError(f"--sampler {sampler!r}: use tpe, nsga2 or random")
    text = scenario_text(scenario)
    raw = {"scenario": str(scenario), "scenario_sha256": hashlib.sha256(text.encode()).hexdigest(),
           "param": list(params), "objective": list(objectives), "constraint": list(constraints), "seeds": seeds,
           "statistic": statistic, "set": list(overrides), "disperse": list(dispersions), "sampler": sampler,
           "seed": seed}
    return TuneInputs(str(scenario), raw["scenario_sha256"], parsed, objs, cons, seeds, statistic, tuple(overrides),
                      tuple(dispersions), sampler, seed, raw)


def _key_lookup(dump: dict) -> Callable[[str], object]:
    """``lookup("controller.k_q")`` in a validated scenario's dump (list entries from 1, as
    ``--set``); KeyError if absent."""
    from types import SimpleNamespace

    from ..campaign import _lookup

    def lookup(dotted: str):
        try:
            found, node = _lookup(dump, SimpleNamespace(path=dotted.split("."), key=dotted))
        except CampaignError:
            found = False  # an entry number out of range, or a value where a table is named
        if not found:
            raise KeyError(dotted)
        if node is None:
            raise ExpressionError(f"{dotted!r}: the scenario leaves this key unset (it is computed when the run is "
                                  "built); set it, or write the constraint over the keys it is computed from")
        return node
    return lookup


# ------------------------------------------------------------------ one trial
@dataclass
class Prepared:
    """A trial ready to run (``specs``) or already decided (``infeasible`` with its reason)."""

    trial: object
    overrides: list[str]
    specs: list = field(default_factory=list)
    keys: Callable[[str], object] | None = None
    infeasible: str = ""
    violations: list[float] = field(default_factory=list)
    started: float = 0.0


def _is_key_only(constraint: Constraint, keys: Callable[[str], object]) -> bool:
    for name in constraint.names:
        try:
            keys(name)
        except KeyError:
            return False
    return True


def prepare(inputs: TuneInputs, trial) -> Prepared:
    """The trial's runs, or why it cannot run (its scenario is refused, a key constraint fails)."""
    overrides = list(inputs.overrides) + [f"{p.key}={toml_value(trial.params[p.key])}" for p in inputs.params]
    prepared = Prepared(trial, overrides)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = plan_campaign(inputs.scenario, inputs.seeds, overrides=overrides, dispersions=inputs.dispersions)
    except (CampaignError, ScenarioError) as err:
        prepared.infeasible = f"refused: {err}"
        prepared.violations = [math.inf] * len(inputs.constraints)
        return prepared
    prepared.specs = list(plan.specs)
    prepared.keys = _key_lookup(plan.specs[0].scenario.model_dump(mode="json"))
    before = {c.text: _or(c.violation({}, prepared.keys), math.inf)  # non-finite: violated
              for c in inputs.constraints if _is_key_only(c, prepared.keys)}
    broken = [text for text, v in before.items() if v > 0]
    if broken:
        prepared.infeasible = "constraint violated before running: " + "; ".join(broken)
        prepared.violations = [before.get(c.text, math.inf) for c in inputs.constraints]
    return prepared


def evaluate(inputs: TuneInputs, prepared: Prepared, rows: list[dict]) -> dict:
    """Objective values (statistic over the runs), worst constraint violations, metric means."""
    failed = [r["error"] for r in rows if r.get("error")]
    out = {"runs": len(rows), "runs_failed": len(failed), "error": failed[0] if failed else ""}
    if failed:
        return out
    per_run = [unflatten(r) for r in rows]
    stat = _parse_statistic(inputs.statistic)
    values = []
    for direction, expr in inputs.objectives:
        worst = math.inf if direction == "minimize" else -math.inf
        vals = np.array([_or(expr.value(m, prepared.keys), worst) for m in per_run])
        values.append(stat(vals))
    out["values"] = values
    out["violations"] = [max(_or(c.violation(m, prepared.keys), math.inf) for m in per_run)
                         for c in inputs.constraints]
    out["metrics"] = _metric_means(rows)
    return out


def _or(value, default):
    return default if value is None or not math.isfinite(value) else value


def _metric_means(rows: list[dict]) -> dict:
    """Mean over the runs of every scalar numeric metric column (the trials table shows them)."""
    means = {}
    for key in rows[0]:
        if key in ("run", "seed", "error") or key.startswith(("dispersed.", "swept.")):
            continue
        vals = [r.get(key) for r in rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None for v in vals):
            means[key] = float(np.mean(vals))
    return means


# ------------------------------------------------------------------ executors
def run_trial(specs) -> tuple[list[dict], list[str]]:
    """A trial's runs (:func:`satform.campaign.run_chunk`) and the distinct warnings they raised
    (kept with the trial instead of printed by every worker)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows = run_chunk(specs)
    return rows, list(dict.fromkeys(str(w.message) for w in caught))[:5]


class _InProcess:
    slots = 1

    def submit(self, specs) -> Future:
        future: Future = Future()
        future.set_result(run_trial(specs))
        return future

    def wait_any(self, futures):
        return list(futures)

    def close(self, finished: bool) -> None:
        pass


class _Processes:
    def __init__(self, workers: int):
        self.slots = workers
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                        initializer=_worker_init)

    def submit(self, specs) -> Future:
        return self.pool.submit(run_trial, specs)

    def wait_any(self, futures):
        return wait(list(futures), return_when=FIRST_COMPLETED).done

    def close(self, finished: bool) -> None:
        if finished:
            self.pool.shutdown(wait=True)
        else:
            _stop_pool(self.pool)


class _Dask:
    def __init__(self, address: str):
        from dask.distributed import Client
        try:
            self.client = Client(address, timeout="30s")
        except (OSError, TimeoutError) as err:
            raise TuneError(f"--scheduler {address}: cannot connect to the Dask scheduler ({err})") from None
        self.slots = max(1, sum(self.client.nthreads().values()))

    def submit(self, specs):
        return self.client.submit(run_trial, specs, pure=False)

    def wait_any(self, futures):
        from dask.distributed import wait as dask_wait
        return dask_wait(list(futures), return_when="FIRST_COMPLETED").done

    def close(self, finished: bool) -> None:
        self.client.close()


def _executor(workers: int, scheduler: str | None):
    if scheduler:
        _check_dask(scheduler)
        return _Dask(scheduler)
    return _Processes(workers) if workers > 1 else _InProcess()


# ------------------------------------------------------------------ the study
def _sampler(inputs: TuneInputs, concurrent: bool, trials_before: int):
    """TPE, NSGA-II or random; the first two read each trial's constraint values
    (``Trial.set_constraint``, feasible where all are ≤ 0). A resumed study seeds its sampler
    with ``seed + trials_before``: the same seed would replay the first random trials."""
    import optuna
    seed = inputs.seed + trials_before
    if inputs.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if inputs.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=concurrent)


def _set_violations(trial, violations: Sequence[float]) -> None:
    """The violations as the trial's user attribute (the table) and optuna constraints (the sampler);
    an unknown one (a null metric, a refused scenario) is a large violation."""
    finite = [float(v) if math.isfinite(v) else 1e300 for v in violations]
    trial.set_user_attr("violations", finite)
    for i, v in enumerate(finite):
        trial.set_constraint(f"c{i}", v)


def check_tune_dir(out: Path | str) -> Path:
    """Refuse a directory that cannot take the tune (a file, another tool's files, unwritable)."""
    from ..outputs import OutputError, check_out_dir
    try:
        return check_out_dir(out, "tune.toml", "a tune's directory to resume")
    except OutputError as err:
        raise TuneError(str(err)) from None


def _claim(out: Path, inputs: TuneInputs) -> None:
    path = out / "tune.toml"
    mine = inputs.identity()
    if path.is_file():
        old = tomllib.loads(path.read_text(encoding="utf-8"))
        diffs = [f"{k}: {old.get(k)!r} → {v!r}" for k, v in mine.items() if old.get(k) != v]
        if diffs:
            raise TuneError(f"{out} holds a different tune ({'; '.join(diffs)}): resume it with the command that "
                            "began it, or give another --out")
    elif (out / "tune.db").exists():
        raise TuneError(f"{out}: tune.db but no tune.toml; give another --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, tomli_w.dumps({**mine, "satform_version": __version__}))


def _open_study(out: Path, inputs: TuneInputs, concurrent: bool):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{out / 'tune.db'}",
                                         engine_kwargs={"connect_args": {"timeout": 60}})
    directions = [d for d, _ in inputs.objectives]
    study = optuna.create_study(study_name=STUDY, storage=storage, load_if_exists=True, directions=directions,
                                sampler=optuna.samplers.RandomSampler())
    study.sampler = _sampler(inputs, concurrent, len(study.get_trials(deepcopy=False)))
    return study


def _requeue_interrupted(study) -> int:
    """Trials left running by a killed process: marked failed (interrupted) and asked again."""
    from optuna.trial import TrialState
    stale = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.RUNNING]
    for t in stale:
        study._storage.set_trial_user_attr(t._trial_id, "interrupted", True)
        study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        study.enqueue_trial(t.params, skip_if_exists=False)
    return len(stale)


def simulated_trials(study) -> int:
    """Trials that ran (completed or failed in a run): what the budget counts. Not an interrupted
    one (a kill can land after its run, before its result is told): it is asked again."""
    return sum(1 for t in study.get_trials(deepcopy=False)
               if t.user_attrs.get("simulated") and not t.user_attrs.get("interrupted"))


def _tell_prepared_infeasible(study, inputs: TuneInputs, prepared: Prepared) -> None:
    t = prepared.trial
    t.set_user_attr("simulated", False)
    t.set_user_attr("reason", prepared.infeasible)
    _set_violations(t, prepared.violations)
    worst = [math.inf if d == "minimize" else -math.inf for d, _ in inputs.objectives]
    study.tell(t, worst)


def _tell_result(study, inputs: TuneInputs, prepared: Prepared, result: dict) -> None:
    from optuna.trial import TrialState
    t = prepared.trial
    t.set_user_attr("simulated", True)
    t.set_user_attr("runs", result["runs"])
    t.set_user_attr("runs_failed", result["runs_failed"])
    t.set_user_attr("run_seeds", [int(spec.seed) for spec in prepared.specs])
    t.set_user_attr("wall_s", time.perf_counter() - prepared.started)
    if result["error"]:
        t.set_user_attr("reason", result["error"])
        _set_violations(t, [math.inf] * len(inputs.constraints))
        study.tell(t, state=TrialState.FAIL)
        return
    _set_violations(t, result["violations"])
    t.set_user_attr("metrics", result["metrics"])
    study.tell(t, result["values"])


def _check_names(inputs: TuneInputs, prepared: Prepared, rows: list[dict]) -> None:
    """After the first run: every name of the objectives and constraints is a metric or a key."""
    if rows and not rows[0].get("error"):
        metrics = unflatten(rows[0])
        for _, expr in inputs.objectives:
            expr.value(metrics, prepared.keys)
        for c in inputs.constraints:
            c.violation(metrics, prepared.keys)


@dataclass
class TuneResult:
    """What :func:`run_tune` produced (all of it is also under ``out_dir``)."""

    out_dir: Path
    table: object  # pandas.DataFrame, one row per trial
    best: dict | None
    trials_run: int
    trials_resumed: int
    interrupted_requeued: int
    wall_time_s: float
    files: list[Path] = field(default_factory=list)
    inputs: TuneInputs | None = None  # the parsed options (for describing the result)


def _search(study, inputs: TuneInputs, budget: int, pool, progress, on_trial) -> int:
    """Ask, run and tell trials until ``budget`` trials have run; the number run now."""
    distributions = {p.key: p.distribution() for p in inputs.params}
    in_flight: dict = {}
    run_now, asks, names_checked = 0, 0, simulated_trials(study) > 0
    done = simulated_trials(study)
    max_asks = MAX_ASKS_PER_TRIAL * budget + 100
    while True:
        limit = pool.slots if names_checked else 1
        while len(in_flight) < limit and done + len(in_flight) < budget and asks < max_asks:
            asks += 1
            prepared = prepare(inputs, study.ask(distributions))
            if prepared.infeasible:
                _tell_prepared_infeasible(study, inputs, prepared)
                on_trial()
                continue
            prepared.started = time.perf_counter()
            in_flight[pool.submit(prepared.specs)] = prepared
        if not in_flight:
            if asks >= max_asks and done < budget:
                log.warning("stopped after %d trials were asked for: only %d could run (the constraints or the "
                            "scenario refuse most of the space)", asks, done)
            return run_now
        for future in pool.wait_any(in_flight):
            prepared = in_flight.pop(future)
            rows, caught = future.result()
            if caught:
                prepared.trial.set_user_attr("warnings", caught)
            if not names_checked:
                _check_names(inputs, prepared, rows)
                names_checked = not rows[0].get("error")
            _tell_result(study, inputs, prepared, evaluate(inputs, prepared, rows))
            done += 1
            run_now += 1
            on_trial()
            if progress is not None:
                progress(done, budget)


def run_tune(scenario: str | Path, *, params: Sequence[str], objectives: Sequence[str],
             constraints: Sequence[str] = (), budget: int, out_dir: str | Path, seeds: int = 1,
             statistic: str = "mean", overrides: Sequence[str] = (), dispersions: Sequence[str] = (),
             workers: int | None = None, scheduler: str | None = None, sampler: str | None = None,
             seed: int = 0, progress: Callable[[int, int], None] | None = None) -> TuneResult:
    """Search the ``params`` for the best ``objectives`` under the ``constraints`` (or resume).

    Parameters
    ----------
    scenario : str or Path
        A built-in scenario name or a TOML file.
    params : sequence of str
        ``KEY=LOW:HIGH[:log|:int]`` or ``KEY=[A, B, ...]`` (:func:`satform.tune.space.parse_param`).
    objectives : sequence of str
        One or two ``[min:|max:]EXPR`` over the metrics (:mod:`satform.tune.expressions`).
    constraints : sequence of str
        ``A <= B`` (or <, >=, >) over metrics and keys; a trial is feasible where all hold in every run.
    budget : int
        Trials to run in all (a resumed tune counts the ones already run).
    out_dir : str or Path
        Output directory (``tune.toml``, ``tune.db``, ``trials.csv``, ``best.toml``, ``tune.json``,
        ``report.html``); the same inputs again resume it.
    seeds : int
        Runs per trial (robust tuning with ``dispersions``); ``statistic`` aggregates each objective
        over them (mean, median, min, max, pNN).
    workers, scheduler
        Trials in flight at once on local processes (default: the CPUs), or on a Dask cluster.
    sampler : {"tpe", "nsga2", "random"}, optional
        Default: TPE for one objective, NSGA-II for two.
    seed : int
        The sampler's seed.

    Raises
    ------
    TuneError, CampaignError, ScenarioError
        Invalid inputs (the message names the option or key), or ``out_dir`` holds another tune.
    """
    from .outputs import write_outputs
    start = time.perf_counter()
    if budget < 1:
        raise TuneError(f"--budget: at least 1 trial, got {budget}")
    from ..campaign import _check_threads, _default_workers
    workers = _default_workers() if workers is None else workers
    if workers < 1:
        raise TuneError(f"--workers: must be ≥ 1, got {workers}")
    _check_threads()
    inputs = make_inputs(scenario, params, objectives, constraints, seeds=seeds, statistic=statistic,
                         overrides=overrides, dispersions=dispersions, sampler=sampler, seed=seed)
    out = check_tune_dir(out_dir)
    base = prepare_base(inputs)
    fresh = not (out / "tune.toml").is_file()
    _claim(out, inputs)
    study = _open_study(out, inputs, concurrent=workers > 1 or scheduler is not None)
    requeued = _requeue_interrupted(study)
    resumed = simulated_trials(study)
    if resumed >= budget:
        log.warning("%s already holds %d trials that ran (--budget %d): nothing to run; give a larger --budget to "
                    "search on", out, resumed, budget)
    pool = _executor(workers, scheduler)
    finished = False
    try:
        run_now = _search(study, inputs, budget, pool, progress, lambda: write_outputs(out, study, inputs, base,
                                                                                       partial=True))
        finished = True
    except ExpressionError:
        if fresh and simulated_trials(study) == 0:
            _forget(out)  # a name no run has: nothing was found, so leave no tune to resume
        raise
    finally:
        pool.close(finished)
    table, best, files = write_outputs(out, study, inputs, base, partial=False,
                                       wall_s=time.perf_counter() - start, run_now=run_now, resumed=resumed)
    return TuneResult(out, table, best, run_now, resumed, requeued, time.perf_counter() - start, files, inputs)


def _forget(out: Path) -> None:
    """Remove what this invocation wrote in a new tune directory (a bad objective or constraint,
    found at the first run), so that the corrected command can use the same ``--out``."""
    for name in ("tune.toml", "tune.db", "trials.csv", "tune.json"):
        (out / name).unlink(missing_ok=True)
    try:
        out.rmdir()
    except OSError:
        pass  # not empty: it held something before


def prepare_base(inputs: TuneInputs) -> dict:
    """Check the inputs against the scenario before anything runs or is written, and return its
    raw TOML data with the ``--set`` overrides (``best.toml`` is written from it): the scenario
    with the overrides and dispersions must plan as a campaign, and every searched key must take
    both ends of its range (or every choice), as the schema checks them."""
    import copy

    from ..scenario.loader import apply_overrides, scenario_data, validate_scenario
    data = scenario_data(scenario_text(inputs.scenario), inputs.scenario, list(inputs.overrides))
    for p in inputs.params:
        for value in p.choices or ((int(p.low), int(p.high)) if p.scale == "int" else (p.low, p.high)):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    validate_scenario(apply_overrides(copy.deepcopy(data), [f"{p.key}={toml_value(value)}"]),
                                      f"--param {p.key}={value!r}")
            except ScenarioError as err:
                raise TuneError(f"--param {p.key}: the scenario refuses {p.key} = {value!r}:\n{err}") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan_campaign(inputs.scenario, 1, overrides=list(inputs.overrides), dispersions=inputs.dispersions)
    return data
