"""``DIR/report.html`` of a tune: the objective against the trials (best so far), the Pareto
front where there are two objectives, each searched value against the first objective, and
the table of the best trials. Self-contained and offline, like a run's report
(:mod:`satform.report.html`: plotly inlined once, every user string escaped)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd

from ..files import atomic_write_text
from ..report.html import _figure_html, _page, _section
from ..report.tables import _kv_table, _table
from .outputs import PARAM_PREFIX, pareto_front

__all__ = ["write_report", "objective_figure", "pareto_figure", "param_figures"]

_FEASIBLE, _INFEASIBLE, _BEST = "#1f77b4", "#bbbbbb", "#d62728"


def _layout(title: str, x: str, y: str, height: int = 420) -> dict:
    return {"title": {"text": title}, "height": height, "xaxis": {"title": {"text": x}},
            "yaxis": {"title": {"text": y}}, "margin": {"l": 70, "r": 20, "t": 50, "b": 50}}


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return np.where(np.isfinite(v), v, np.nan)


def objective_figure(table: pd.DataFrame, inputs, k: int = 0) -> dict:
    """Objective ``k`` of every trial that ran (feasible and infeasible) and the best feasible so far."""
    direction, expr = inputs.objectives[k]
    ran = table[table["state"] == "ran"]
    feasible = ran[ran["feasible"]]
    y = _finite(table[expr.text])
    sign = 1.0 if direction == "minimize" else -1.0
    best = np.where(table["feasible"], y * sign, np.nan)
    running = np.fmin.accumulate(np.where(np.isnan(best), np.inf, best)) * sign
    running = np.where(np.isfinite(running), running, np.nan)
    data = [
        {"type": "scatter", "mode": "markers", "name": "infeasible", "x": ran[~ran["feasible"]]["trial"].tolist(),
         "y": _finite(ran[~ran["feasible"]][expr.text]).tolist(), "marker": {"color": _INFEASIBLE, "symbol": "x"}},
        {"type": "scatter", "mode": "markers", "name": "feasible", "x": feasible["trial"].tolist(),
         "y": _finite(feasible[expr.text]).tolist(), "marker": {"color": _FEASIBLE}},
        {"type": "scatter", "mode": "lines", "name": "best feasible so far", "x": table["trial"].tolist(),
         "y": running.tolist(), "line": {"color": _BEST, "shape": "hv"}},
    ]
    return {"data": data, "layout": _layout(f"{expr.text} ({direction}) against the trials", "trial", expr.text)}


def pareto_figure(table: pd.DataFrame, inputs) -> dict:
    """The two objectives of every trial that ran, the feasible Pareto front joined."""
    (d0, e0), (d1, e1) = inputs.objectives
    ran = table[table["state"] == "ran"]
    front = pareto_front(table, inputs)
    data = [
        {"type": "scatter", "mode": "markers", "name": "infeasible",
         "x": _finite(ran[~ran["feasible"]][e0.text]).tolist(), "y": _finite(ran[~ran["feasible"]][e1.text]).tolist(),
         "marker": {"color": _INFEASIBLE, "symbol": "x"}},
        {"type": "scatter", "mode": "markers", "name": "feasible", "x": _finite(ran[ran["feasible"]][e0.text]).tolist(),
         "y": _finite(ran[ran["feasible"]][e1.text]).tolist(), "marker": {"color": _FEASIBLE}},
        {"type": "scatter", "mode": "lines+markers", "name": "Pareto front", "x": _finite(front[e0.text]).tolist(),
         "y": _finite(front[e1.text]).tolist(), "text": [f"trial {int(t)}" for t in front["trial"]],
         "line": {"color": _BEST, "shape": "hv"}, "marker": {"color": _BEST, "size": 9}},
    ]
    return {"data": data, "layout": _layout(f"Pareto front: {e0.text} ({d0}) and {e1.text} ({d1})", e0.text,
                                            e1.text, 480)}


def param_figures(table: pd.DataFrame, inputs) -> list[dict]:
    """Each searched value against the first objective (feasible trials coloured)."""
    _, expr = inputs.objectives[0]
    ran = table[table["state"] == "ran"]
    figs = []
    for p in inputs.params:
        col = PARAM_PREFIX + p.key
        data = [{"type": "scatter", "mode": "markers", "name": name, "x": part[col].tolist(),
                 "y": _finite(part[expr.text]).tolist(), "marker": {"color": color}}
                for name, part, color in (("infeasible", ran[~ran["feasible"]], _INFEASIBLE),
                                          ("feasible", ran[ran["feasible"]], _FEASIBLE))]
        layout = _layout(f"{expr.text} against {p.key}", p.key, expr.text, 340)
        if p.scale == "log":
            layout["xaxis"]["type"] = "log"
        figs.append({"data": data, "layout": layout})
    return figs


def _best_table(table: pd.DataFrame, inputs, n: int = 20) -> str:
    """The best feasible trials by the first objective (with two objectives: the Pareto front
    first, marked, then the rest); trials with a null objective are left out."""
    _, expr = inputs.objectives[0]
    ok = table[table["feasible"] & table[[e.text for _, e in inputs.objectives]].notna().all(axis=1)]
    if not len(ok):
        return "<p>No feasible trial has a finite objective.</p>"
    ascending = inputs.objectives[0][0] == "minimize"
    top = ok.sort_values(expr.text, ascending=ascending, kind="stable")
    cols = ["trial"] + [e.text for _, e in inputs.objectives] + [PARAM_PREFIX + p.key for p in inputs.params]
    if len(inputs.objectives) == 2:
        front = set(pareto_front(table, inputs)["trial"])
        top = top.assign(pareto=top["trial"].isin(front)).sort_values("pareto", ascending=False, kind="stable")
        cols = cols[:3] + ["pareto"] + cols[3:]
    top = top.head(n)
    return _table("best-trials", cols, [tuple(r) for r in top[cols].itertuples(index=False)])


def _refused(table: pd.DataFrame) -> str:
    bad = table[table["state"].isin(["refused", "failed"])]
    if not len(bad):
        return "<p>None.</p>"
    reasons = bad["reason"].astype(str).str.slice(0, 300).value_counts().head(10)
    return _table("refused-trials", ("reason", "trials"), [(r, int(n)) for r, n in reasons.items()])


def write_report(path: Path, table: pd.DataFrame, inputs, summary: dict) -> None:
    """Write the tune's ``report.html`` (atomically)."""
    figs = [objective_figure(table, inputs, k) for k in range(len(inputs.objectives))]
    if len(inputs.objectives) == 2:
        figs.append(pareto_figure(table, inputs))
    figs += param_figures(table, inputs)
    plots = "\n".join(_figure_html(f, f"tune-fig-{i}") for i, f in enumerate(figs))
    inputs_rows = [("scenario", inputs.scenario), ("searched", "; ".join(p.describe() for p in inputs.params)),
                   ("objectives", "; ".join(f"{d} {e.text}" for d, e in inputs.objectives)),
                   ("constraints", "; ".join(c.text for c in inputs.constraints) or "none"),
                   ("runs per trial", f"{inputs.seeds} ({inputs.statistic} over them)"),
                   ("--set", "; ".join(inputs.overrides) or None), ("--disperse", "; ".join(inputs.dispersions) or None),
                   ("sampler", f"{inputs.sampler}, seed {inputs.seed}"),
                   ("trials", f"{summary['trials']} ({', '.join(f'{k} {v}' for k, v in summary['trials_by_state'].items())}); "
                              f"{summary['trials_feasible']} feasible"),
                   ("wall time", None if summary["wall_time_s"] is None else f"{summary['wall_time_s']:.1f} s")]
    body = (f"<h1>Tune: {html.escape(inputs.scenario)}</h1>\n"
            + _section("Inputs", _kv_table("tune-inputs", inputs_rows))
            + _section("Best feasible trials", _best_table(table, inputs))
            + _section("Trials", plots)
            + _section("Refused and failed trials", _refused(table)))
    atomic_write_text(path, _page(f"satform tune: {inputs.scenario}", body))
