"""Campaign outputs: per-run rows, the merged table, aggregate statistics, histograms, report.

A row holds ``run``, ``seed``, the dispersed values (``dispersed.<key>``), the swept values
(``swept.<key>``, :mod:`satform.campaign_sweep`), every metric and ``error`` (empty when the run
succeeded). Lists are expanded into one column per element,
numbered from 1 (``k_omega_final.3``, ``dispersed.satellites.2.inertia_kg_m2.1.1``: the
numbering of ``--set`` keys); anything that is not a number becomes JSON text.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from .campaign_sweep import SWEPT_PREFIX, sweep_statistics, write_sweep_figures
from .files import atomic_write, atomic_write_text

__all__ = ["make_row", "flatten", "chunk_path", "write_chunk", "read_chunk", "merge_chunks",
           "aggregate_statistics", "histogram_columns", "write_histograms", "write_report",
           "DISPERSED_PREFIX", "ID_COLUMNS"]

DISPERSED_PREFIX = "dispersed."
ID_COLUMNS = ("run", "seed", "error")


# ------------------------------------------------------------------ rows
def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) or value is None


def _numeric_tree(value) -> bool:
    """True for a number, or a non-empty (nested) list of numbers of regular shape."""
    if not isinstance(value, (list, tuple)):
        return _is_number(value)
    if not value:
        return False
    shapes = {np.shape(v) if isinstance(v, (list, tuple)) else () for v in value}
    return len(shapes) == 1 and all(_numeric_tree(v) for v in value)


def _scalar(value):
    """A table cell: numbers (bools included) as float, None as NaN, strings kept."""
    if value is None:
        return math.nan
    if isinstance(value, (bool, np.bool_, int, float, np.integer, np.floating)):
        return float(value)
    return value if isinstance(value, str) else json.dumps(value)


def flatten(name: str, value) -> dict:
    """``{name: value}`` with lists of numbers expanded to ``name.1``, ``name.2``, … (nested
    lists to ``name.1.1``…); other lists become one JSON-text column."""
    if not isinstance(value, (list, tuple)):
        return {name: _scalar(value)}
    if not _numeric_tree(value):
        return {name: json.dumps(value)}
    out = {}
    for i, v in enumerate(value, start=1):
        out.update(flatten(f"{name}.{i}", v))
    return out


def make_row(run: int, seed: int, dispersed: dict, metrics: dict | None, error: str = "",
             swept: dict | None = None) -> dict:
    """One table row: identifiers, swept and dispersed values, metrics (None when the run failed), error."""
    row = {"run": int(run), "seed": int(seed)}
    for key, value in (swept or {}).items():
        row[SWEPT_PREFIX + key] = value
    for key, value in dispersed.items():
        row.update(flatten(DISPERSED_PREFIX + key, value))
    for key, value in (metrics or {}).items():
        row.update(flatten(key, value))
    row["error"] = error
    return row


# ------------------------------------------------------------------ chunk files
def chunk_path(out_dir: Path, index: int) -> Path:
    """``DIR/runs/chunk-XXXXX.parquet`` of chunk ``index``."""
    return Path(out_dir) / "runs" / f"chunk-{index:05d}.parquet"


def _frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    df["run"] = df["run"].astype("int64")
    df["seed"] = df["seed"].astype("int64")
    df["error"] = df["error"].astype(str)
    return df


def write_chunk(out_dir: Path, index: int, rows: list[dict]) -> Path:
    """Write one chunk's rows atomically (temporary file, then rename); returns the path."""
    path = chunk_path(out_dir, index)
    atomic_write(path, lambda p: _frame(rows).to_parquet(p, engine="pyarrow", index=False))
    return path


def read_chunk(out_dir: Path, index: int) -> pd.DataFrame:
    return pd.read_parquet(chunk_path(out_dir, index), engine="pyarrow")


def merge_chunks(out_dir: Path, n_chunks: int, runs: int) -> pd.DataFrame:
    """All chunk files as one table sorted by run; every run 0..runs-1 exactly once.

    Raises
    ------
    ValueError
        When a run is missing or duplicated.
    """
    table = pd.concat([read_chunk(out_dir, c) for c in range(n_chunks)], ignore_index=True)
    table = table.sort_values("run", kind="stable").reset_index(drop=True)
    found = table["run"].to_numpy()
    if len(found) != runs or not np.array_equal(found, np.arange(runs)):
        dup = sorted(set(found[pd.Series(found).duplicated().to_numpy()].tolist()))
        missing = sorted(set(range(runs)) - set(found.tolist()))
        raise ValueError(f"campaign table: runs missing {missing[:10]} or duplicated {dup[:10]}")
    return table


# ------------------------------------------------------------------ statistics
#: Metrics that number satellites (the closest pair, the satellite farthest off): no statistics
#: or histograms of them — a median of satellite numbers means nothing.
SATELLITE_NUMBERS = ("min_pair", "max_deviation_sat")


def _stat_columns(table: pd.DataFrame) -> list[str]:
    return [c for c in table.columns if c not in ID_COLUMNS and pd.api.types.is_numeric_dtype(table[c])
            and not pd.api.types.is_bool_dtype(table[c]) and not c.startswith(SWEPT_PREFIX)
            and c.split(".")[0] not in SATELLITE_NUMBERS]


def _stats(values: np.ndarray) -> dict:
    finite = values[np.isfinite(values)]
    out = {"n": int(finite.size), "n_missing": int(values.size - finite.size)}
    if finite.size == 0:
        return out | {k: None for k in ("median", "p5", "p95", "mean", "min", "max")}
    p5, med, p95 = np.percentile(finite, [5.0, 50.0, 95.0])
    return out | {"median": float(med), "p5": float(p5), "p95": float(p95), "mean": float(finite.mean()),
                  "min": float(finite.min()), "max": float(finite.max())}


def aggregate_statistics(table: pd.DataFrame) -> dict:
    """Per numeric column (run, seed excluded): n, n_missing, median, p5, p95, mean, min, max.

    Percentiles are numpy's linear interpolation over the runs that have a finite value;
    ``n_missing`` counts the others (a failed run, or a metric that does not apply, e.g. a
    settling time when the run never settled).
    """
    failed = int((table["error"] != "").sum()) if "error" in table else 0
    out = {"runs": int(len(table)), "runs_failed": failed,
           "metrics": {c: _stats(table[c].to_numpy(dtype=float)) for c in _stat_columns(table)}}
    cells = sweep_statistics(table, _stats, _stat_columns(table))
    if cells:
        out["sweep"] = cells
    return out


# ------------------------------------------------------------------ figures
#: A per-satellite metric (columns ``name.1`` … ``name.K``) with more elements than this gets one
#: figure of its elements pooled, not one per satellite (a swarm's Δv: thousands of figures).
MAX_ELEMENT_FIGURES = 12


def _varies(table: pd.DataFrame, columns: list[str]) -> bool:
    v = table[columns].to_numpy(dtype=float).ravel()
    v = v[np.isfinite(v)]
    return bool(v.size and v.max() > v.min())


def pooled_groups(table: pd.DataFrame) -> dict[str, list[str]]:
    """Per-satellite metrics of more than :data:`MAX_ELEMENT_FIGURES` elements: base name →
    its element columns (numeric, in order)."""
    groups: dict[str, list[str]] = {}
    for c in _stat_columns(table):
        base, _, last = c.rpartition(".")
        if base and last.isdigit():
            groups.setdefault(base, []).append(c)
    return {b: cols for b, cols in groups.items() if len(cols) > MAX_ELEMENT_FIGURES}


def histogram_columns(table: pd.DataFrame) -> list[str]:
    """Numeric columns with at least two distinct finite values (constants get no figure),
    leaving out the elements of :func:`pooled_groups` (they get one figure each group)."""
    pooled = {c for cols in pooled_groups(table).values() for c in cols}
    return [c for c in _stat_columns(table) if c not in pooled and _varies(table, [c])]


def _figure_name(column: str) -> str:
    return "hist_" + re.sub(r"[^A-Za-z0-9_.-]", "_", column) + ".png"


_UNITS = (("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_Nm", "N·m"), ("_N", "N"), ("_rad", "rad"), ("_m", "m"),
          ("_s", "s"), ("_mrp", "1"))


def metric_unit(column: str) -> str:
    """The unit of a metric (or a list element of one, ``delta_v_m_s.2``) from its name's suffix."""
    base = column.split(".")[0] if column.split(".")[-1].isdigit() else column
    base = base.removeprefix("dispersed.")
    for suffix, unit in _UNITS:
        if base.endswith(suffix):
            return unit
    return "1"


def _histogram(values: np.ndarray, column: str, stats: dict, pooled: int | None = None):
    """A histogram of one metric over the runs, or (``pooled``: its number of elements) of a
    per-satellite metric's elements over runs and satellites together."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0, 3.2), dpi=90)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    finite = values[np.isfinite(values)]
    ax.hist(finite, bins=int(np.clip(round(math.sqrt(finite.size)), 5, 40)), color="#4c72b0", alpha=0.85)
    for key, style in (("p5", ":"), ("median", "-"), ("p95", ":")):
        ax.axvline(stats[key], color="#c44e52", linestyle=style, linewidth=1.2, label=f"{key} {stats[key]:.4g}")
    what = "runs" if pooled is None else "values"
    missing = f" ({stats['n_missing']} {what} without a value)" if stats["n_missing"] else ""
    title = column if pooled is None else f"{column}: all {pooled} elements of every run"
    ax.set_title(title + missing, fontsize=9)
    ax.set_ylabel("runs" if pooled is None else "runs × elements")
    ax.set_xlabel(f"{column} [{metric_unit(column)}]")
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_histograms(table: pd.DataFrame, aggregate: dict, figures_dir: Path) -> list[Path]:
    """``figures_dir/hist_<column>.png`` for each column of :func:`histogram_columns`; for a
    sweep, ``sweep_<column>.png`` (the metric against the swept values) instead."""
    if "sweep" in aggregate:
        columns = [c for c in histogram_columns(table) if not c.startswith(DISPERSED_PREFIX)]
        return write_sweep_figures(aggregate["sweep"], columns, figures_dir, metric_unit)
    figures = [(c, table[c].to_numpy(dtype=float), aggregate["metrics"][c], None) for c in histogram_columns(table)]
    for base, cols in pooled_groups(table).items():
        if _varies(table, cols):
            values = table[cols].to_numpy(dtype=float).ravel()
            figures.append((base, values, _stats(values), len(cols)))
    paths = []
    for column, values, stats, pooled in figures:
        fig = _histogram(values, column, stats, pooled)
        path = Path(figures_dir) / _figure_name(column if pooled is None else column + ".all")
        atomic_write(path, lambda p, fig=fig: fig.savefig(p, format="png"))
        paths.append(path)
    return paths


# ------------------------------------------------------------------ report
_CSS = ("body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;"
        "margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
        "th:first-child,td:first-child{text-align:left}img{margin:4px;border:1px solid #eee}"
        "code{background:#f4f4f4;padding:1px 3px}")


def _num(value) -> str:
    return "—" if value is None else f"{value:.6g}"


def _inputs_html(inputs: dict) -> str:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td><code>{html.escape(json.dumps(v))}</code></td></tr>"
                   for k, v in inputs.items())
    return f"<table>{rows}</table>"


def _aggregate_html(aggregate: dict) -> str:
    keys = ("n", "n_missing", "median", "p5", "p95", "mean", "min", "max")
    head = "<tr><th>column</th>" + "".join(f"<th>{k}</th>" for k in keys) + "</tr>"
    body = "".join("<tr><td>" + html.escape(name) + "</td>" + "".join(
        f"<td>{s[k] if k.startswith('n') else _num(s[k])}</td>" for k in keys) + "</tr>"
        for name, s in aggregate["metrics"].items())
    return f"<table>{head}{body}</table>"


def _figures_html(figures: list[Path]) -> str:
    def img(p: Path) -> str:
        data = base64.b64encode(Path(p).read_bytes()).decode("ascii")
        return f'<img alt="{html.escape(p.name)}" src="data:image/png;base64,{data}">'
    return "".join(img(p) for p in figures)


def _varying(cells: list[dict]) -> list[str]:
    """The metrics whose median changes most across the grid (relative to its size), those
    defined at only some grid points first: what the sweep is about, not the constants."""
    def spread(name: str) -> float:
        medians = [c["metrics"][name]["median"] for c in cells]
        known = [m for m in medians if m is not None]
        if not known:
            return -1.0
        if len(known) < len(medians) or any(c["metrics"][name]["n_missing"] for c in cells):
            return np.inf
        lo, hi = min(known), max(known)
        return (hi - lo) / max(abs(hi), abs(lo), 1e-300)
    names = list(cells[0]["metrics"])
    ranked = sorted(names, key=spread, reverse=True)
    return [m for m in ranked if spread(m) > 0]


def _sweep_html(aggregate: dict) -> str:
    """One row per grid point: its values, runs, failures, and the median [p5, p95] of each metric
    (with the runs that have no value, e.g. did not settle)."""
    cells = aggregate.get("sweep")
    if not cells:
        return ""
    keys = list(cells[0]["values"])
    metrics = _varying(cells)[:8]
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys) + "<th>runs</th><th>failed</th>" + "".join(
        f"<th>{html.escape(m)}</th>" for m in metrics)

    def cell(s: dict) -> str:
        value = "—" if s["median"] is None else f"{_num(s['median'])} [{_num(s['p5'])}, {_num(s['p95'])}]"
        return value + (f" ({s['n_missing']} without)" if s["n_missing"] else "")
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(str(c['values'][k]))}</td>" for k in keys)
                   + f"<td>{c['runs']}</td><td>{c['runs_failed']}</td>"
                   + "".join(f"<td>{cell(c['metrics'][m])}</td>" for m in metrics) + "</tr>" for c in cells)
    return (f"<h2>Sweep ({len(cells)} grid points)</h2><p>median [p5, p95] over the runs of each grid point; "
            f"every metric's figures are below.</p><table><tr>{head}</tr>{rows}</table>")


def _errors_html(table: pd.DataFrame) -> str:
    failed = table[table["error"] != ""]
    if failed.empty:
        return "<p>All runs succeeded.</p>"
    rows = "".join(f"<tr><td>{int(r.run)}</td><td>{html.escape(str(r.error))}</td></tr>"
                   for r in failed.head(50).itertuples())
    return f"<p>{len(failed)} runs failed (first 50):</p><table><tr><th>run</th><th>error</th></tr>{rows}</table>"


def write_report(path: Path, *, title: str, inputs: dict, aggregate: dict, table: pd.DataFrame,
                 figures: list[Path], notes: list[str] = ()) -> None:
    """A self-contained ``report.html``: inputs, aggregate table, failures, histograms (base64)."""
    note_html = "".join(f"<p>{html.escape(n)}</p>" for n in notes)
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>{note_html}"
            f"<h2>Inputs</h2>{_inputs_html(inputs)}"
            f"<h2>Aggregate statistics ({aggregate['runs']} runs)</h2>{_aggregate_html(aggregate)}"
            f"{_sweep_html(aggregate)}"
            f"<h2>Failures</h2>{_errors_html(table)}"
            f"<h2>{'Sweep figures' if 'sweep' in aggregate else 'Histograms'}</h2>{_figures_html(figures)}"
            "</body></html>")
    atomic_write_text(path, page)
