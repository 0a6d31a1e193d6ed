"""``satform tune``: the command-line face of :func:`satform.tune.run_tune`."""

from __future__ import annotations

import shlex
import signal
import sys
from pathlib import Path
from typing import List, Optional

import typer

from .campaign import DISPERSION_SYNTAX
from .tune.runner import STATISTICS
from .tune.space import PARAM_SYNTAX


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def tune_command(
    name: str = typer.Argument(..., metavar="NAME_OR_FILE", help="built-in scenario name or TOML file"),
    param: List[str] = typer.Option(..., "--param", metavar="KEY=RANGE",
                                    help=f"a scenario key to search: {PARAM_SYNTAX} (repeatable)"),
    objective: List[str] = typer.Option(..., "--objective", metavar="[min:|max:]EXPR",
                                        help="what to minimise (or max:EXPR to maximise), an expression over the "
                                             "metrics and keys, e.g. settling_time_s or max(delta_v_m_s); give two "
                                             "for a Pareto front"),
    constraint: List[str] = typer.Option([], "--constraint", metavar="EXPR",
                                         help="A <= B (or <, >=, >) over metrics and keys, holding in every run, "
                                              "e.g. 'min_pairwise_distance_m >= 0.6' (repeatable)"),
    budget: int = typer.Option(..., "--budget", min=1, metavar="N", help="trials to run in all (a resumed tune "
                                                                          "counts those already run)"),
    out_dir: str = typer.Option(..., "--out", metavar="DIR", help="output directory; the same command again resumes it"),
    seeds: int = typer.Option(1, "--seeds", min=1, metavar="K", help="runs per trial (with --disperse: robust tuning)"),
    statistic: str = typer.Option("mean", "--statistic", metavar="STAT",
                                  help=f"each objective over a trial's runs: {STATISTICS}"),
    set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="override a scenario key (repeatable)"),
    disperse: List[str] = typer.Option([], "--disperse", metavar="KEY=DIST",
                                       help=f"disperse a key over a trial's runs: {DISPERSION_SYNTAX}"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, metavar="W",
                                          help="trials in flight on local processes (default: CPUs)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS",
                                            help="Dask scheduler address: run the trials on that cluster"),
    sampler: Optional[str] = typer.Option(None, "--sampler", metavar="NAME",
                                          help="tpe (default, one objective), nsga2 (default, two) or random"),
    seed: int = typer.Option(0, "--seed", metavar="S", help="the sampler's seed"),
) -> None:
    """Search scenario gains for the best objective under constraints (optuna); resumable."""
    from .campaign import CampaignError
    from .cli import _fail, _progress_bar, console, out
    from .scenario.loader import ScenarioError
    from .tune import TuneError, run_tune
    from .tune.expressions import ExpressionError
    from .tune.outputs import describe_best
    signal.signal(signal.SIGTERM, _interrupt)  # a `kill` ends it like Ctrl-C: workers stopped, resume hint
    bar = _progress_bar(console, "tune", "trials")
    with bar:
        task = bar.add_task("trials", total=budget)
        try:
            result = run_tune(name, params=param, objectives=objective, constraints=constraint, budget=budget,
                              out_dir=out_dir, seeds=seeds, statistic=statistic, overrides=set_,
                              dispersions=disperse, workers=workers, scheduler=scheduler, sampler=sampler, seed=seed,
                              progress=lambda done, total: bar.update(task, completed=done, total=total))
        except (TuneError, CampaignError, ScenarioError, ExpressionError) as err:
            _fail(str(err))
        except KeyboardInterrupt:
            bar.stop()
            console.print(f"interrupted: the finished trials are kept in {out_dir}/tune.db; run this again to resume:",
                          markup=False, highlight=False)
            console.print(shlex.join(["satform", *sys.argv[1:]]), markup=False, highlight=False, soft_wrap=True)
            raise typer.Exit(130)
    inputs = result.inputs
    if result.trials_resumed:
        console.print(f"resumed: {result.trials_resumed} trials were already done, {result.trials_run} run now"
                      + (f" ({result.interrupted_requeued} interrupted ones asked again)"
                         if result.interrupted_requeued else ""), highlight=False)
    table = result.table
    states = table["state"].value_counts().to_dict()
    feasible = table[table["feasible"]]
    finite = int(feasible[[e.text for _, e in inputs.objectives]].notna().all(axis=1).sum())
    out.print(f"{len(table)} trials ({', '.join(f'{k} {v}' for k, v in states.items())}), {len(feasible)} feasible "
              f"({finite} with a finite objective), in {result.wall_time_s:.1f} s", highlight=False)
    out.print(describe_best(result.best, inputs), highlight=False, markup=False)
    wrote = ", ".join(sorted({p.relative_to(Path(out_dir)).parts[0] for p in result.files}))
    out.print(f"wrote {out_dir}/ ({wrote})", highlight=False, markup=False)
