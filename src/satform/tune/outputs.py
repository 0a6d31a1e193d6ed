"""What ``satform tune`` writes: ``trials.csv``, ``best.toml`` (and ``pareto/`` for two
objectives), ``tune.json`` and a self-contained ``report.html``.

Every file is written atomically; ``trials.csv`` and ``tune.json`` are rewritten after every
trial (``"complete": false`` until the search has finished), so a killed tune leaves a table of
what it had done.
"""

from __future__ import annotations

import copy
import math
import shlex
from pathlib import Path

import numpy as np
import pandas as pd
import tomli_w

from ..files import atomic_write, atomic_write_text, strict_json
from ..scenario.loader import apply_overrides, scenario_folder

__all__ = ["trials_table", "feasible_best", "pareto_front", "write_outputs"]

PARAM_PREFIX = "param."
#: the metrics' means over a trial's runs (the objective columns hold the --statistic's value)
MEAN_PREFIX = "mean."


def _state(trial) -> str:
    if trial.user_attrs.get("interrupted"):
        return "interrupted"
    if trial.state.name == "FAIL":
        return "failed"
    if trial.state.name != "COMPLETE":
        return trial.state.name.lower()
    return "ran" if trial.user_attrs.get("simulated") else "refused"


def trials_table(study, inputs) -> pd.DataFrame:
    """One row per trial: number, state, feasible, objective values, constraint violations,
    searched values (``param.KEY``), runs, wall time, reason and the metrics' means over the runs
    (``mean.METRIC``)."""
    rows = []
    names = [expr.text for _, expr in inputs.objectives]
    for t in study.get_trials(deepcopy=False):
        violations = t.user_attrs.get("violations", [])
        state = _state(t)
        row = {"trial": t.number, "state": state,
               "feasible": state == "ran" and all(v <= 0 for v in violations)}
        for name, value in zip(names, t.values or [None] * len(names)):
            row[name] = value if value is not None and math.isfinite(value) else None
        for c, v in zip(inputs.constraints, violations):
            row[f"violation: {c.text}"] = v if v < 1e299 else None
        for p in inputs.params:
            row[PARAM_PREFIX + p.key] = t.params.get(p.key)
        row.update(runs=t.user_attrs.get("runs", 0), runs_failed=t.user_attrs.get("runs_failed", 0),
                   run_seeds=" ".join(str(s) for s in t.user_attrs.get("run_seeds", [])),
                   wall_s=t.user_attrs.get("wall_s"), reason=t.user_attrs.get("reason", ""),
                   warnings=" | ".join(t.user_attrs.get("warnings", [])))
        row.update({MEAN_PREFIX + k: v for k, v in t.user_attrs.get("metrics", {}).items()})
        rows.append(row)
    return pd.DataFrame(rows)


def _signed(table: pd.DataFrame, inputs) -> np.ndarray:
    """The feasible trials' objectives as values to minimise (maximised ones negated), (n, k)."""
    cols = [expr.text for _, expr in inputs.objectives]
    sign = np.array([1.0 if d == "minimize" else -1.0 for d, _ in inputs.objectives])
    signed = table[cols].to_numpy(dtype=float) * sign
    return np.where(np.isnan(signed), np.inf, signed)  # null (e.g. never settled) is the worst


def feasible_best(table: pd.DataFrame, inputs) -> pd.Series | None:
    """The feasible trial with the best finite first objective (ties: the earlier trial); None if
    none (e.g. no feasible trial settled)."""
    ok = table[table["feasible"]] if len(table) else table
    if not len(ok):
        return None
    values = _signed(ok, inputs)[:, 0]
    if not np.isfinite(values).any():
        return None
    return ok.iloc[int(np.argmin(values))]


def pareto_front(table: pd.DataFrame, inputs) -> pd.DataFrame:
    """The feasible trials with finite objectives that no other such trial dominates (all
    objectives at least as good, one better), sorted by the first objective."""
    ok = table[table["feasible"]] if len(table) else table
    if len(ok):
        ok = ok[np.isfinite(_signed(ok, inputs)).all(axis=1)]
    if not len(ok):
        return ok
    v = _signed(ok, inputs)
    keep = [i for i in range(len(v)) if not np.any(np.all(v <= v[i], axis=1) & np.any(v < v[i], axis=1))]
    front = ok.iloc[keep]
    return front.iloc[np.argsort(_signed(front, inputs)[:, 0], kind="stable")]


def _scenario_toml(base: dict, inputs, trial: pd.Series) -> str:
    """The scenario with the trial's values, as a TOML file a user runs (relative ``class`` files
    of Python components made absolute). Without dispersions its ``seed`` is the trial's first
    run's, so that ``satform run`` reproduces that run; with them it keeps the scenario's seed, so
    that ``satform campaign FILE --runs K --disperse ...`` (the tune's) reproduces the trial's runs."""
    sets = [f"{p.key}={_toml(trial[PARAM_PREFIX + p.key])}" for p in inputs.params]
    data = _absolute_classes(apply_overrides(copy.deepcopy(base), sets), scenario_folder(inputs.scenario))
    seeds = str(trial.get("run_seeds", "") or "").split()
    if seeds and not inputs.dispersions:
        data["seed"] = int(seeds[0])
        again = "`satform run` of this file reproduces the first"
    else:
        again = (f"`satform campaign` of this file with --runs {inputs.seeds} "
                 + " ".join(f"--disperse {shlex.quote(d)}" for d in inputs.dispersions) + " reproduces them")
    values = ", ".join(f"{expr.text} = {trial[expr.text]:.6g}" for _, expr in inputs.objectives)
    head = (f"# satform tune: trial {int(trial['trial'])} of {inputs.scenario} ({values}, "
            f"{inputs.statistic} over {inputs.seeds} run(s), seeds {' '.join(seeds)}; {again})\n"
            + "".join(f"#   {s}\n" for s in sets))
    return head + tomli_w.dumps(data)


def _absolute_classes(node, folder: Path | None):
    """``class = "FILE.py:Name"`` of Python components with FILE relative to the scenario's folder
    made absolute (the tune's files live elsewhere)."""
    if isinstance(node, list):
        return [_absolute_classes(v, folder) for v in node]
    if not isinstance(node, dict):
        return node
    out = {k: _absolute_classes(v, folder) for k, v in node.items()}
    ref = out.get("class")
    if out.get("type") == "python" and isinstance(ref, str) and folder is not None:
        file, colon, name = ref.rpartition(":")
        if colon and file.endswith(".py") and not Path(file).is_absolute():
            out["class"] = f"{(folder / file).resolve()}:{name}"
    return out


def _toml(value) -> str:
    from .space import toml_value
    if isinstance(value, (np.integer,)):
        value = int(value)
    elif isinstance(value, (np.floating,)):
        value = float(value)
    return toml_value(value)


def write_outputs(out: Path, study, inputs, base: dict, *, partial: bool, wall_s: float | None = None,
                  run_now: int = 0, resumed: int = 0) -> tuple[pd.DataFrame, dict | None, list[Path]]:
    """Write the table and summary (and, when the search has finished, the best scenario(s) and
    the report); return (table, best trial as a dict or None, files written)."""
    table = trials_table(study, inputs)
    atomic_write(out / "trials.csv", lambda p: table.to_csv(p, index=False))
    files = [out / "trials.csv"]
    best = feasible_best(table, inputs)
    summary = _summary(table, inputs, best, complete=not partial, wall_s=wall_s, run_now=run_now, resumed=resumed)
    if not partial:
        files += _write_best(out, base, inputs, table, best)
        summary["pareto_trials"] = ([int(t) for t in pareto_front(table, inputs)["trial"]]
                                    if len(inputs.objectives) == 2 else None)
        from .report import write_report
        write_report(out / "report.html", table, inputs, summary)
        files.append(out / "report.html")
    atomic_write_text(out / "tune.json", strict_json(summary))
    files.append(out / "tune.json")
    return table, (None if best is None else _jsonable(best)), files


def _write_best(out: Path, base: dict, inputs, table: pd.DataFrame, best) -> list[Path]:
    written = []
    if best is not None:
        atomic_write_text(out / "best.toml", _scenario_toml(base, inputs, best))
        written.append(out / "best.toml")
    if len(inputs.objectives) == 2:
        front = pareto_front(table, inputs)
        keep = {f"trial-{int(t):04d}.toml" for t in front["trial"]}
        for stale in (out / "pareto").glob("trial-*.toml"):  # off the front since an earlier invocation
            if stale.name not in keep:
                stale.unlink()
        for _, trial in front.iterrows():
            path = out / "pareto" / f"trial-{int(trial['trial']):04d}.toml"
            path.parent.mkdir(exist_ok=True)
            atomic_write_text(path, _scenario_toml(base, inputs, trial))
            written.append(path)
    return written


def _jsonable(row: pd.Series) -> dict:
    out = {}
    for k, v in row.items():
        if isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = None if not math.isfinite(v) else float(v)
        elif isinstance(v, np.bool_):
            v = bool(v)
        elif isinstance(v, float) and not math.isfinite(v):
            v = None
        out[str(k)] = v
    return out


def _summary(table: pd.DataFrame, inputs, best, *, complete: bool, wall_s, run_now: int, resumed: int) -> dict:
    states = table["state"].value_counts().to_dict() if len(table) else {}
    return {
        "complete": complete,
        "scenario": inputs.scenario,
        "objectives": [{"direction": d, "expression": e.text} for d, e in inputs.objectives],
        "constraints": [c.text for c in inputs.constraints],
        "params": [p.describe() for p in inputs.params],
        "seeds": inputs.seeds, "statistic": inputs.statistic, "sampler": inputs.sampler,
        "trials": int(len(table)), "trials_by_state": {str(k): int(v) for k, v in states.items()},
        "trials_feasible": int(table["feasible"].sum()) if len(table) else 0,
        "trials_run_now": run_now, "trials_resumed": resumed,
        "wall_time_s": wall_s,
        "best": None if best is None else _jsonable(best),
    }


def describe_best(best: dict | None, inputs) -> str:
    """One line for the console: the best trial's objective(s) and values."""
    if best is None:
        return "no feasible trial with a finite objective"
    values = ", ".join(f"{e.text} = {_fmt(best[e.text])}" for _, e in inputs.objectives)
    params = ", ".join(f"{p.key} = {_fmt(best[PARAM_PREFIX + p.key])}" for p in inputs.params)
    return f"best: trial {best['trial']}: {values} ({params})"


def _fmt(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else repr(value)
