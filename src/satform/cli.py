"""The ``satform`` command line (DESIGN A.3): list, show, run, report, campaign, tune."""

from __future__ import annotations

import json
import logging
import os
import re
import shlex
import sys
import warnings
from datetime import datetime
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from . import __version__
from .campaign import DISPERSION_SYNTAX, MAX_BATCH
from .scenario.loader import ScenarioError, builtin_description, builtin_names, load_scenario, scenario_text
from .outputs import write_outputs
from .scenario.schema import ScenarioWarning

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Simulate and control satellite formations.")


def _print_version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True, metavar="",
                                       help="print the satform version and exit")) -> None:
    """Simulate and control satellite formations."""
    from .sim.threads import configured_threads
    try:
        configured_threads()
    except ValueError as exc:  # before any command reads or writes anything
        Console(stderr=True).print(f"error: {exc}", highlight=False, markup=False)
        raise typer.Exit(2) from None


console = Console(stderr=True)
out = Console()


class _ConsoleLog(logging.Handler):
    """satform's log messages (the kernels' first compilation) on the terminal's error stream."""

    def emit(self, record: logging.LogRecord) -> None:
        console.print(escape(record.getMessage()), highlight=False, style="dim")


_log = logging.getLogger("satform")
_log.setLevel(logging.INFO)
_log.addHandler(_ConsoleLog())


def _fail(message: str) -> None:
    console.print(f"[bold red]error:[/] {escape(str(message))}", highlight=False, markup=True, soft_wrap=True)
    raise typer.Exit(2)


def _show_warnings(caught: list) -> None:
    for w in caught:
        console.print(f"[yellow]warning:[/] {escape(str(w.message))}", highlight=False)


@app.command("list")
def list_cmd() -> None:
    """List the built-in scenarios: the name, then a one-line description."""
    names = builtin_names()
    width = max(len(n) for n in names)
    for name in names:
        typer.echo(f"{name.ljust(width)}  {builtin_description(name)}")


@app.command()
def show(name: str = typer.Argument(..., metavar="NAME_OR_FILE", help="built-in scenario name or TOML file")) -> None:
    """Print a scenario as a TOML file that can be copied and edited (a satform 0.1 file in the
    0.2 layout); an invalid file is refused as `run` would refuse it."""
    import tomllib

    from .scenario.legacy import is_legacy
    from .scenario.loader import scenario_data
    try:
        text = scenario_text(name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ScenarioWarning)
            data = scenario_data(text, name)
            scenario = _load(name, [], None, quiet=True)
        if is_legacy(tomllib.loads(text)):
            from .simulate import scenario_toml
            text = f"# {name}, a satform 0.1 scenario, in the 0.2 layout of components\n" + scenario_toml(scenario)
        del data
    except (ScenarioError, ValueError) as err:
        _fail(str(err))
    typer.echo(text, nl=False)


def _default_out(name: str) -> Path:
    return Path("runs") / f"{name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _summary_table(summary: dict, dataset=None) -> Table:
    n = summary["n_satellites"]
    table = Table(title=f"{summary['scenario']} — {n} satellite{'' if n == 1 else 's'}, "
                        f"{summary['duration_s']:g} s simulated in {summary['wall_time_s']:.2f} s")
    table.add_column("metric")
    table.add_column("value", justify="right")
    still = (dataset is not None and "position" in dataset
             and float(np.ptp(dataset["position"].values, axis=0).max()) == 0.0)
    hidden = set(_TRANSLATION) if still else set()
    for key, value in summary["metrics"].items():
        if value is not None and key not in hidden:  # what applies to this scenario (summary.json has all)
            table.add_row(key, _fmt(value))
    return table


#: hidden from the tables of an attitude-only run (no satellite moves: they say nothing of it)
_TRANSLATION = ("min_pairwise_distance_m", "min_pair", "min_pair_time_s", "max_force_per_axis_N", "delta_v_m_s")


def _fmt(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value[:8]) + (", …" if len(value) > 8 else "") + "]"
    return str(value)


def _load(name: str, overrides: list[str], seed: int | None, quiet: bool = False):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            scenario = load_scenario(name, overrides, seed)
        except ScenarioError as err:
            _fail(str(err))
    if not quiet:
        _show_warnings([w for w in caught if issubclass(w.category, ScenarioWarning)])
    return scenario


@app.command()
def run(
    name: str = typer.Argument(..., metavar="NAME_OR_FILE", help="built-in scenario name or TOML file"),
    out_dir: Optional[str] = typer.Option(None, "--out", metavar="DIR", help="output directory (default runs/<name>-<time>)"),
    set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="override a scenario key, e.g. duration_s=100 (repeatable)"),
    seed: Optional[int] = typer.Option(None, "--seed", metavar="N", help="the scenario seed (≥ 0)"),
    no_report: bool = typer.Option(False, "--no-report", metavar="", help="skip report.html"),
    allow_large: bool = typer.Option(False, "--allow-large", metavar="",
                                     help="run even a run beyond 1e9 satellite-steps (hours of compute) or 1e7 satellite-records (GBs of memory)"),
) -> None:
    """Simulate a scenario, print a summary table and write its outputs."""
    from .outputs import OutputError, check_out_dir
    from .scenario.build import build
    from .simulate import check_run_size, result_from_trajectory

    scenario = _load(name, set_, seed)
    try:
        check_run_size(scenario, allow_large)
    except ValueError as err:
        _fail(str(err))
    out_dir = Path(out_dir) if out_dir else _default_out(scenario.name) if out_dir is None else out_dir
    try:
        out_dir = check_out_dir(out_dir)  # before any compute: a run is never lost to an unusable --out
    except OutputError as err:
        _fail(str(err))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            b = build(scenario, scenario_dir=scenario.folder)
        except (ScenarioError, ValueError) as err:
            _fail(f"invalid scenario ({name}): {err}")
        _show_warnings([w for w in caught if issubclass(w.category, ScenarioWarning)])
        traj = _simulate(scenario, b)
        result = result_from_trajectory(scenario, b, traj)
    path = str(traj.stats.get("compiled_path", ""))
    asked = "compiled" in getattr(scenario.integrator, "model_fields_set", ()) and getattr(
        scenario.integrator, "compiled", False)
    if asked and path.startswith("numpy"):
        why = path.split(":", 1)[1].strip() if ":" in path else path
        console.print(f"[yellow]warning:[/] integrator.compiled = true, but this run took the numpy path "
                      f"({escape(why)})", highlight=False)
    elif asked and "no whole-run kernel:" in path:
        why = path.split("no whole-run kernel:", 1)[1].strip()
        console.print(f"integrator.compiled = true: the plant ran compiled, the flight software in Python "
                      f"(no whole-run kernel: {escape(why)})", highlight=False)
    try:
        write_outputs(result, out_dir, report=not no_report, components=b.components)
    except KeyboardInterrupt:
        console.print(f"interrupted while writing: {out_dir} is as it was; the part written is in "
                      f".{out_dir.name}.incomplete-{os.getpid()} beside it", markup=False, highlight=False)
        raise typer.Exit(130)
    out.print(_summary_table(result.summary, result.dataset))
    out.print(f"wrote {out_dir}/", highlight=False)


def _simulate(scenario, b):
    """The engine's run of a built scenario under a progress bar; a failed run exits 1, Ctrl-C 130."""
    import time
    import traceback

    from .sim.engine import SimulationError, run_model

    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        TextColumn("t = {task.completed:.1f} / {task.total:.0f} s"),
                        TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), console=console,
                        transient=False, disable=not console.is_terminal)
    with progress:
        task = progress.add_task(scenario.name, total=scenario.duration_s, rate="")
        started = [None]

        def on_progress(t: float, total: float) -> None:
            now = time.perf_counter()
            started[0] = started[0] or now
            rate = t / (now - started[0]) if now > started[0] else 0.0
            progress.update(task, completed=t, rate=f"{rate:,.0f}× real time" if rate else "")

        try:
            return run_model(b.model, scenario.duration_s, integrator=b.integrator,
                             record_interval_s=scenario.record_interval_s, progress=on_progress)
        except SimulationError as err:
            console.print(f"[bold red]simulation failed:[/] {escape(str(err))}", highlight=False)
            raise typer.Exit(1)
        except KeyboardInterrupt:
            progress.stop()
            console.print("interrupted: nothing was written", highlight=False)
            raise typer.Exit(130)
        except Exception as err:  # noqa: BLE001  (a component's or satform's code failed: show where, exit 1)
            console.print(traceback.format_exc(), markup=False, highlight=False)
            console.print(f"[bold red]simulation failed:[/] {escape(f'{type(err).__name__}: {err}')} (the "
                          "traceback above says where: a component's code or satform's)", highlight=False)
            raise typer.Exit(1)


@app.command()
def report(run_dir: Path = typer.Argument(..., metavar="DIR", help="a run directory holding result.nc")) -> None:
    """Rebuild the figures and report.html of a run directory from its result.nc."""
    from .outputs import OutputError, check_run_dir, rebuild_report
    try:
        check_run_dir(run_dir)
        rebuild_report(run_dir)
    except OutputError as err:
        _fail(str(err))
    out.print(f"wrote {run_dir}/figures/ and {run_dir}/report.html", highlight=False)


# ------------------------------------------------------------------ campaign
def _progress_bar(console, what: str = "campaign", unit: str = "runs"):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    return Progress(TextColumn(f"[bold]{what}"), BarColumn(), MofNCompleteColumn(), TextColumn(unit),
                    TimeElapsedColumn(), console=console, disable=not console.is_terminal)


def _aggregate_table(result: CampaignResult):
    from rich.table import Table
    points = len(result.aggregate.get("sweep", ()))
    table = Table(title=f"{result.aggregate['runs']} runs ({result.aggregate['runs_failed']} failed) "
                        f"in {result.wall_time_s:.1f} s"
                        + (f", all {points} grid points pooled (each point: report.html, aggregate.json "
                           "'sweep')" if points else ""))
    for col in ("metric", "median", "p5", "p95", "missing"):
        table.add_column(col, justify="left" if col == "metric" else "right")
    stats = result.aggregate["metrics"]
    distance = stats.get("min_pairwise_distance_m") or {}
    moved = any((v.get("max") or 0) > 0 for k, v in stats.items() if k.startswith("delta_v_m_s")) or \
        distance.get("min") != distance.get("max")
    for name, s in stats.items():
        if name.startswith("dispersed.") or re.search(r"\.\d+$", name) or s["median"] is None:
            continue
        if not moved and name.split(".")[0] in _TRANSLATION:  # an attitude-only campaign
            continue
        table.add_row(name, f"{s['median']:.6g}", f"{s['p5']:.6g}", f"{s['p95']:.6g}", str(s["n_missing"]))
    return table


def campaign_command(
    name: str = typer.Argument(..., metavar="NAME_OR_FILE", help="built-in scenario name or TOML file"),
    runs: int = typer.Option(..., "--runs", min=1, metavar="R", help="number of runs (at each grid point of a --sweep)"),
    out_dir: str = typer.Option(..., "--out", metavar="DIR", help="output directory; the same command again resumes it"),
    set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="override a scenario key, e.g. duration_s=100 (repeatable)"),
    disperse: List[str] = typer.Option([], "--disperse", metavar="KEY=DIST", help=f"disperse a key: KEY=DIST, DIST one of {DISPERSION_SYNTAX}"),
    sweep: List[str] = typer.Option([], "--sweep", metavar="KEY=GRID",
                                    help="sweep a key over start:step:stop or [v1, v2, ...] (repeatable; the grids "
                                         "multiply): --runs runs at each grid point"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, metavar="W", help="local worker processes (default: CPUs)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786"),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", min=1, metavar="B",
                                             help=f"runs per chunk (default: runs/4, at most {MAX_BATCH})"),
    allow_large: bool = typer.Option(False, "--allow-large", metavar="",
                                     help="accept runs beyond 1e9 satellite-steps or 1e7 satellite-records each"),
) -> None:
    """Run many dispersed runs of a scenario in parallel; per-run table, statistics, report."""
    from .campaign import CampaignError, run_campaign
    bar = _progress_bar(console)
    with bar:
        task = bar.add_task("runs", total=None)
        try:
            result = run_campaign(name, runs, overrides=set_, dispersions=disperse, workers=workers,
                                  scheduler=scheduler, out_dir=out_dir, batch_size=batch_size,
                                  progress=lambda done, total: bar.update(task, completed=done, total=total),
                                  allow_large=allow_large, sweeps=sweep)
        except (CampaignError, ScenarioError) as err:
            _fail(str(err))
        except KeyboardInterrupt:
            bar.stop()
            again = shlex.join(sys.argv[1:]) or f"campaign {name} --runs {runs} --out {out_dir}"
            kept = (f"the finished chunks are kept in {out_dir}/runs" if any(Path(out_dir, "runs").glob("chunk-*.parquet"))
                    else "no chunk had finished yet")
            console.print(f"interrupted: {kept}; run `satform {again}` again to resume", markup=False,
                          highlight=False, soft_wrap=True)
            raise typer.Exit(130)
    for message in result.warnings:
        console.print(f"[yellow]warning:[/] {escape(message)}", highlight=False)
    if result.chunks_resumed:
        console.print(f"resumed: {result.chunks_resumed} chunks were already done, "
                      f"{result.chunks_computed} computed now", highlight=False)
    if result.aggregate["runs_failed"]:
        console.print(f"[yellow]warning:[/] {result.aggregate['runs_failed']} runs failed "
                      "(the error column of campaign.parquet)", highlight=False)
    out.print(_aggregate_table(result))
    out.print(f"wrote {out_dir}/ (campaign.parquet, aggregate.json, figures/, report.html)", highlight=False)


app.command("campaign")(campaign_command)

from .cli_tune import tune_command  # noqa: E402  (its own module; it imports this one's helpers lazily)

app.command("tune")(tune_command)


@app.command()
def version() -> None:
    """Print the satform version."""
    typer.echo(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
