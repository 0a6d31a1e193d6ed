"""``satform campaign``: many runs of one scenario, dispersed, in parallel, resumable (DESIGN A.3).

Run ``k`` of a campaign is fully determined by (scenario, k):

* its scenario seed is :func:`run_seed` ``(seed, k)``, ``seed`` the scenario's own seed after
  ``--set`` (the *campaign seed*);
* its dispersions are drawn, in the order given, from ``numpy.random.default_rng([seed, k])``
  and applied to the raw TOML data (dotted keys, list entries numbered from 1, as ``--set``).

The runs are cut into chunks of ``batch_size`` consecutive runs; a chunk depends only on the
run count and the batch size (never on the worker count) and is computed by one call of
:func:`run_chunk`: runs of a chunk whose scenarios differ only in their seed are simulated
as ONE batched model where the kind allows it (``attitude_sync``: a leading batch axis with
per-run noise streams and disturbances); all others, e.g. runs with dispersed inertias,
initial states or gains, are simulated one at a time. Chunks go to local worker processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or to a Dask cluster (``scheduler``);
the main process writes each finished chunk atomically to ``DIR/runs/chunk-XXXXX.parquet``.
A restart with the same inputs skips the chunks on disk; different inputs are refused.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import re
import signal
import sys
import time
import tomllib
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import closing
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
import tomli_w

from . import __version__
from .scenario.loader import ScenarioError, scenario_data, scenario_folder, scenario_text, validate_scenario
from .scenario.schema import Scenario, ScenarioWarning
from .files import atomic_write, atomic_write_text, strict_json

__all__ = ["CampaignError", "Dispersion", "parse_dispersion", "run_seed", "RunSpec", "CampaignPlan",
           "plan_campaign", "default_batch_size", "run_chunk", "CampaignResult", "run_campaign", "DISPERSION_SYNTAX",
           "MAX_BATCH"]

MAX_BATCH = 250  # runs per batched model call (benchmarks/campaign.py; memory ~0.4 MB per run)
_IDENTITY_KEYS = ("scenario_sha256", "runs", "batch_size", "seed", "set", "disperse", "sweep")


def _outputs():
    """:mod:`satform.campaign_outputs` (pandas, pyarrow, matplotlib), imported when first needed."""
    from . import campaign_outputs
    return campaign_outputs


class CampaignError(ValueError):
    """Invalid campaign input, or an output directory that holds another campaign."""


# ------------------------------------------------------------------ dispersions
_DIST_RE = re.compile(r"^([A-Za-z_]+)\s*\((.*)\)$", re.S)
_ARITY = {"normal": 2, "uniform": 2, "scale_normal": 1, "offset_normal": 1, "choice": None}
DISPERSION_SYNTAX = "normal(mu,sigma), uniform(a,b), choice(a,b,...), scale_normal(sigma) or offset_normal(sigma)"


@dataclass(frozen=True)
class Dispersion:
    """One ``--disperse KEY=DIST``.

    ``normal``/``uniform`` draw the value itself, ``choice`` picks one of the options,
    ``scale_normal(σ)`` multiplies by ``1 + σ·n`` and ``offset_normal(σ)`` adds ``σ·n``
    (n standard normal). A key holding a list perturbs every component independently; a
    symmetric matrix (an inertia) keeps its symmetry (element ij and ji get one draw).
    """

    key: str
    dist: str
    args: tuple
    text: str

    @property
    def path(self) -> list[str]:
        return self.key.split(".")

    def draw(self, rng: np.random.Generator, current):
        """The dispersed value given the key's ``current`` value (None: not set)."""
        if self.dist == "choice":
            return _draw_choice(self.args, rng, current)
        if self.dist in ("scale_normal", "offset_normal"):
            base = _numeric_array(current, self)
            n = _symmetric_like(rng.standard_normal(base.shape), base)
            new = base * (1.0 + self.args[0] * n) if self.dist == "scale_normal" else base + self.args[0] * n
            return new.tolist()
        shape = np.shape(current) if _is_numeric(current) else ()
        draw = rng.normal(*self.args, size=shape) if self.dist == "normal" else rng.uniform(*self.args, size=shape)
        return _symmetric_like(np.asarray(draw, dtype=float), np.asarray(current if shape else 0.0)).tolist()


def _is_numeric(value) -> bool:
    try:
        a = np.asarray(value)
    except ValueError:
        return False
    return value is not None and a.dtype.kind in "iuf"


def _numeric_array(current, disp: Dispersion) -> np.ndarray:
    if current is None:
        raise CampaignError(f"--disperse {disp.key}: {disp.dist} perturbs the key's value, but the scenario "
                            "gives it none; give one with --set")
    if not _is_numeric(current):
        raise CampaignError(f"--disperse {disp.key}: {disp.dist} needs a number or numbers there, "
                            f"found {current!r}")
    return np.asarray(current, dtype=float)


def _symmetric_like(draw: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``draw`` made symmetric (upper triangle mirrored) when ``like`` is a symmetric matrix."""
    if like.ndim == 2 and like.shape[0] == like.shape[1] and np.array_equal(like, like.T):
        return np.triu(draw) + np.triu(draw, 1).T
    return draw


def _draw_choice(options: tuple, rng: np.random.Generator, current):
    scalars = all(not isinstance(o, (list, dict)) for o in options)
    if scalars and _is_numeric(current) and np.ndim(current) > 0:
        picks = rng.integers(len(options), size=np.shape(current))
        return np.asarray(options, dtype=object)[picks].tolist()
    return copy.deepcopy(options[int(rng.integers(len(options)))])


def _parse_args(raw: str, where: str, name: str) -> tuple:
    try:
        return tuple(tomllib.loads(f"v = [{raw}]")["v"])
    except tomllib.TOMLDecodeError:
        if name != "choice":
            raise CampaignError(f"{where}: cannot read the arguments ({raw}) of {name}: give numbers") from None
    out = []  # choice of bare words: choice(adaptive, pd)
    for part in raw.split(","):
        try:
            out.append(tomllib.loads(f"v = {part.strip()}")["v"])
        except tomllib.TOMLDecodeError:
            out.append(part.strip())
    return tuple(out)


def _check_args(where: str, name: str, args: tuple) -> None:
    arity = _ARITY[name]
    if arity is None:
        if not args:
            raise CampaignError(f"{where}: choice needs at least one option")
        return
    if len(args) != arity:
        raise CampaignError(f"{where}: {name} takes {arity} argument{'s' * (arity > 1)}, got {len(args)}")
    if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
        raise CampaignError(f"{where}: the arguments of {name} must be numbers, got {list(args)}")
    if name != "uniform" and args[-1] < 0:
        raise CampaignError(f"{where}: {name}: sigma must be ≥ 0, got {args[-1]}")
    if name == "uniform" and args[0] > args[1]:
        raise CampaignError(f"{where}: uniform(a, b) needs a ≤ b, got a = {args[0]}, b = {args[1]}")


def parse_dispersion(item: str) -> Dispersion:
    """``"KEY=DIST"`` → :class:`Dispersion`; a :class:`CampaignError` names the key otherwise."""
    if "=" not in item:
        raise CampaignError(f"--disperse {item!r}: expected KEY=DIST, e.g. "
                            "satellites.2.inertia_kg_m2=scale_normal(0.05)")
    key, text = (s.strip() for s in item.split("=", 1))
    if not key or not all(key.split(".")):
        raise CampaignError(f"--disperse {item!r}: empty key")
    where = f"--disperse {key}"
    if key == "seed":
        raise CampaignError(f"{where}: the campaign gives every run its own seed; set the campaign "
                            "seed with --set seed=N")
    m = _DIST_RE.match(text)
    if m is None:
        raise CampaignError(f"{where}: {text!r} is not a distribution; use {DISPERSION_SYNTAX}")
    name, raw = m.group(1), m.group(2)
    if name not in _ARITY:
        raise CampaignError(f"{where}: unknown distribution {name!r}; use {DISPERSION_SYNTAX}")
    args = _parse_args(raw, where, name)
    _check_args(where, name, args)
    return Dispersion(key, name, args, text)


def _lookup(node, disp: Dispersion) -> tuple[bool, object]:
    """(found, value) at the dispersion's key; bad entry numbers are errors."""
    for i, part in enumerate(disp.path):
        here = ".".join(disp.path[:i]) or "the scenario"
        if isinstance(node, list):
            if not (part.isdigit() and 1 <= int(part) <= len(node)):
                raise CampaignError(f"--disperse {disp.key}: {part!r} is not an entry number 1..{len(node)} of {here}")
            node = node[int(part) - 1]
        elif isinstance(node, dict):
            if part not in node:
                return False, None
            node = node[part]
        else:
            raise CampaignError(f"--disperse {disp.key}: {here} is a value, not a table")
    return True, node


def _current(data: dict, defaults: dict, disp: Dispersion):
    """The key's value in the raw data, else in the validated scenario (defaults filled in)."""
    found, value = _lookup(data, disp)
    return value if found else _lookup(defaults, disp)[1]


def _assign(data: dict, path: list[str], value) -> None:
    """Set the raw data's value at a dotted key's ``path`` (list entries numbered from 1)."""
    node = data
    for part in path[:-1]:
        node = node[int(part) - 1] if isinstance(node, list) else node.setdefault(part, {})
    last = path[-1]
    if isinstance(node, list):
        node[int(last) - 1] = value
    else:
        node[last] = value


# ------------------------------------------------------------------ the plan
def run_seed(seed: int, k: int) -> int:
    """Scenario seed of run ``k`` of a campaign with seed ``seed`` (31-bit, non-negative)."""
    return int(np.random.SeedSequence([seed, k, 0x5EED]).generate_state(1)[0] >> 1)


def default_batch_size(runs: int) -> int:
    """Runs per chunk: at most :data:`MAX_BATCH`, at least 4 chunks when there are ≥ 4 runs.

    A function of the run count only, so that the chunks, hence the results, never depend on
    the worker count.
    """
    return max(1, min(MAX_BATCH, -(-runs // 4)))


@dataclass(frozen=True)
class RunSpec:
    """One run: its number, scenario seed, validated scenario and dispersed raw values."""

    run: int
    seed: int
    scenario: Scenario
    dispersed: dict = field(default_factory=dict)
    swept: dict = field(default_factory=dict)

    def row(self, metrics: dict | None, error: str = "") -> dict:
        """This run's table row (:func:`satform.campaign_outputs.make_row`)."""
        return _outputs().make_row(self.run, self.seed, self.dispersed, metrics, error, swept=self.swept)


@dataclass(frozen=True)
class CampaignPlan:
    """The inputs of a campaign and every run's validated scenario."""

    scenario: str
    scenario_sha256: str
    runs: int
    batch_size: int
    seed: int
    overrides: tuple[str, ...]
    dispersions: tuple[str, ...]
    specs: tuple[RunSpec, ...]
    warnings: tuple[str, ...] = ()
    sweeps: tuple[str, ...] = ()
    grid_size: int = 1

    @property
    def total_runs(self) -> int:
        """``runs`` at each of the ``grid_size`` points of the sweeps."""
        return self.runs * self.grid_size

    @property
    def n_chunks(self) -> int:
        return -(-self.total_runs // self.batch_size)

    def chunk(self, index: int) -> list[RunSpec]:
        return list(self.specs[index * self.batch_size:(index + 1) * self.batch_size])

    def identity(self) -> dict:
        """What ``DIR/campaign.toml`` records (a restart must match it)."""
        return {"scenario": self.scenario, "scenario_sha256": self.scenario_sha256, "runs": self.runs,
                "batch_size": self.batch_size, "seed": self.seed, "set": list(self.overrides),
                "disperse": list(self.dispersions), "sweep": list(self.sweeps)}


def _dispersed_spec(k: int, replicate: int, seed: int, data: dict, defaults: dict, parsed: list[Dispersion],
                    folder: Path | None, swept: dict) -> RunSpec:
    """Run ``k``: replicate ``replicate`` (its seed and draws) at the grid point ``swept``."""
    rng = np.random.default_rng([seed, replicate])
    d = copy.deepcopy(data)
    for key, value in swept.items():
        _assign(d, key.split("."), value)
    values = {}
    for disp in parsed:
        values[disp.key] = disp.draw(rng, _current(d, defaults, disp))
        _assign(d, disp.path, values[disp.key])
    d["seed"] = run_seed(seed, replicate)
    try:
        scenario = validate_scenario(d, f"campaign run {k}")
        scenario.folder = folder
    except ScenarioError as err:
        keys = ", ".join([f"--disperse {p.key}" for p in parsed] + [f"--sweep {key}" for key in swept])
        raise CampaignError(f"{keys}: run {k} is not a valid scenario ({values | swept}):\n{err}") from None
    return RunSpec(k, d["seed"], scenario, values, swept)


def _reseeded(base: Scenario, seed: int) -> Scenario:
    scenario = base.model_copy(update={"seed": seed})
    scenario.folder = base.folder
    return scenario


def _check_builds(scenario: Scenario, origin: str) -> None:
    from .scenario.build import build
    try:
        build(scenario, scenario_dir=scenario.folder)
    except ValueError as err:
        raise CampaignError(f"{origin}: {err}") from None


def _unique_messages(caught: list) -> tuple[str, ...]:
    messages = list(dict.fromkeys(str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)))
    return tuple(messages[:10]) + ((f"… and {len(messages) - 10} more warnings",) if len(messages) > 10 else ())


def _parse_all(dispersions: Sequence[str]) -> list[Dispersion]:
    parsed = [parse_dispersion(d) for d in dispersions]
    keys = [p.key for p in parsed]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise CampaignError(f"--disperse {dup[0]}: given more than once")
    return parsed


def _parse_sweeps(sweeps: Sequence[str], parsed: list[Dispersion], overrides: Sequence[str]) -> list:
    from .campaign_sweep import parse_sweep
    try:
        out = [parse_sweep(item) for item in sweeps]
    except ValueError as err:
        raise CampaignError(str(err)) from None
    keys = [s.key for s in out]
    set_keys = {o.split("=", 1)[0].strip() for o in overrides}
    for key in keys:
        if key in set_keys:
            raise CampaignError(f"--sweep {key}: also given with --set {key}=...; a swept key takes its values from "
                                "the grid (remove one)")
        if keys.count(key) > 1:
            raise CampaignError(f"--sweep {key}: given more than once")
        if key in {p.key for p in parsed}:
            raise CampaignError(f"--sweep {key}: also dispersed (--disperse {key}); a key is swept or dispersed")
    return out


def plan_campaign(scenario: str | Path, runs: int, *, overrides: Sequence[str] = (),
                  dispersions: Sequence[str] = (), batch_size: int | None = None,
                  allow_large: bool = False, sweeps: Sequence[str] = ()) -> CampaignPlan:
    """Validate the inputs and every run's scenario (a :class:`CampaignError` or
    :class:`~satform.scenario.loader.ScenarioError` names the offending key).

    ``sweeps``: ``--sweep KEY=GRID`` items (:mod:`satform.campaign_sweep`): ``runs`` runs at
    every grid point, run ``g·runs + r`` being replicate r at grid point g."""
    if runs < 1:
        raise CampaignError(f"--runs: a campaign needs at least 1 run, got {runs}")
    if batch_size is not None and batch_size < 1:
        raise CampaignError(f"--batch-size: must be ≥ 1, got {batch_size}")
    text = scenario_text(scenario)
    parsed = _parse_all(dispersions)
    from .campaign_sweep import grid_points
    swept = _parse_sweeps(sweeps, parsed, overrides)
    try:
        grid = grid_points(swept)
    except ValueError as err:
        raise CampaignError(str(err)) from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        data = scenario_data(text, str(scenario), list(overrides))
        base = validate_scenario(copy.deepcopy(data), str(scenario))
        base.folder = scenario_folder(scenario)
        from .simulate import check_run_size
        try:
            check_run_size(base, allow_large)
        except ValueError as err:
            raise CampaignError(f"{scenario}: {err}") from None
        if base.seed < 0:
            raise CampaignError(f"seed: the campaign seed must be ≥ 0, got {base.seed}")
        _check_builds(base, str(scenario))
        defaults = base.model_dump(mode="json")
        specs = tuple(_dispersed_spec(g * runs + r, r, base.seed, data, defaults, parsed, base.folder, point)
                      if parsed or point else RunSpec(r, run_seed(base.seed, r), _reseeded(base, run_seed(base.seed, r)))
                      for g, point in enumerate(grid) for r in range(runs))
        _check_specs_build(specs, parsed, runs)
    total = runs * len(grid)
    return CampaignPlan(str(scenario), hashlib.sha256(text.encode()).hexdigest(), runs,
                        batch_size or default_batch_size(total), base.seed, tuple(overrides), tuple(dispersions),
                        specs, _unique_messages(caught), tuple(sweeps), len(grid))


def _check_specs_build(specs: Sequence[RunSpec], parsed: list[Dispersion], runs: int) -> None:
    """A dispersed or swept value may be valid as a value and still make a run that cannot be
    built: build every dispersed run, and the first run of every grid point."""
    for spec in specs:
        if parsed or (spec.swept and spec.run % runs == 0):
            keys = [f"--disperse {p.key}" for p in parsed] + [f"--sweep {k}" for k in spec.swept]
            _check_builds(spec.scenario, f"{', '.join(keys)}: run {spec.run}")


# ------------------------------------------------------------------ running a chunk
def _batchable(scenario: Scenario) -> bool:
    """Whether runs of this scenario that differ only in seed can share one batched model: every
    component of it is batchable (seeded components then draw each run's own streams)."""
    from .components.registry import lookup
    from .scenario.schema import component_specs
    if scenario.swarm is not None:
        return False
    for role, spec in component_specs(scenario):
        if spec.type == "python" or not lookup(role, spec.type).batchable:
            return False
        if spec.type == "attitude_rate" and spec.attitude_sigma_deg is not None:
            return False  # σ converted from an Euler accuracy with the run's own seed
    return True


def _groups(specs: Sequence[RunSpec]) -> list[list[RunSpec]]:
    groups: dict[tuple, list[RunSpec]] = {}
    batchable: dict[str, bool] = {}
    for s in specs:
        shape = s.scenario.model_dump_json(exclude={"seed"})
        if shape not in batchable:
            batchable[shape] = _batchable(s.scenario)
        key = ("batch", shape) if batchable[shape] else ("one", s.run)
        groups.setdefault(key, []).append(s)
    return list(groups.values())


def _member(traj, i: int):
    """Run ``i`` of a batched trajectory (records (T, B, ...) → (T, ...))."""
    from .sim.engine import Trajectory
    records = {k: np.ascontiguousarray(v[:, i]) for k, v in traj.records.items()}
    return Trajectory(traj.times, records, traj.integrator, traj.stats, traj.wall_time_s)


def _run_batched(group: list[RunSpec]) -> dict[int, dict]:
    from .scenario.build import build
    from .sim.engine import run_model
    from .simulate import result_from_trajectory

    first = group[0].scenario
    b = build(first, batch_seeds=[s.seed for s in group], scenario_dir=first.folder)
    traj = run_model(b.model, first.duration_s, integrator=b.integrator, record_interval_s=first.record_interval_s)
    return {s.run: s.row(result_from_trajectory(s.scenario, b, _member(traj, i)).summary["metrics"])
            for i, s in enumerate(group)}


def _run_one(spec: RunSpec) -> dict:
    from .sim.engine import SimulationError
    from .simulate import simulate
    try:
        metrics = simulate(spec.scenario).summary["metrics"]
    except (SimulationError, ValueError) as err:
        return spec.row(None, f"{type(err).__name__}: {err}")
    return spec.row(metrics)


def _run_group(group: list[RunSpec]) -> dict[int, dict]:
    from .sim.engine import SimulationError
    if len(group) > 1:
        try:
            return _run_batched(group)
        except (SimulationError, ValueError):
            pass  # one member failed the whole batch: run each alone so that only it fails
    return {s.run: _run_one(s) for s in group}


def run_chunk(specs: Sequence[RunSpec], batch: bool = True) -> list[dict]:
    """Simulate the runs of one chunk and return their table rows, in the order given.

    Parameters
    ----------
    specs : sequence of RunSpec
        The runs.
    batch : bool
        Simulate runs that differ only in seed as one batched model where the kind allows it;
        False runs every run alone (the reference the batched path is tested against).

    Returns
    -------
    list of dict
        One row per run (:func:`satform.campaign_outputs.make_row`); a failed run has its
        ``error`` set and no metrics.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)  # shown once by the planner
        rows: dict[int, dict] = {}
        for group in (_groups(specs) if batch else [[s] for s in specs]):
            rows.update(_run_group(group))
    return [rows[s.run] for s in specs]


# ------------------------------------------------------------------ executors
def _worker_init() -> None:
    """Worker processes die with the campaign process (Linux) and leave Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def _serial(chunks: dict[int, list[RunSpec]]) -> Iterator[tuple[int, list[dict]]]:
    for index, specs in chunks.items():
        yield index, run_chunk(specs)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the chunks not started and end the workers now (a chunk in flight is redone
    on restart)."""
    kill = getattr(pool, "kill_workers", None)  # Python ≥ 3.14
    if kill is not None:
        kill()
    else:
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)


def _processes(chunks: dict[int, list[RunSpec]], workers: int) -> Iterator[tuple[int, list[dict]]]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_worker_init)
    finished = False
    try:
        futures = {pool.submit(run_chunk, specs): index for index, specs in chunks.items()}
        for future in as_completed(futures):
            yield futures[future], future.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _dask(chunks: dict[int, list[RunSpec]], address: str) -> Iterator[tuple[int, list[dict]]]:
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError) as err:
        raise CampaignError(f"--scheduler {address}: cannot connect to the Dask scheduler ({err})") from None
    with client:
        futures = {client.submit(run_chunk, specs, pure=False): index for index, specs in chunks.items()}
        for future in dask_completed(list(futures)):
            yield futures[future], future.result()


def _execute(chunks: dict[int, list[RunSpec]], workers: int, scheduler: str | None):
    if scheduler:
        return _dask(chunks, scheduler)
    if min(workers, len(chunks)) > 1:
        return _processes(chunks, min(workers, len(chunks)))
    return _serial(chunks)


# ------------------------------------------------------------------ the campaign directory
def check_campaign_dir(out: Path | str) -> Path:
    """Refuse a campaign directory that cannot take the campaign: an empty path, a file, a path
    under a file, an unwritable place, or a folder of other files (not a campaign's)."""
    from .outputs import OutputError, check_out_dir
    try:
        out = check_out_dir(out, "campaign.toml", "a campaign's directory to resume")
    except OutputError as err:
        raise CampaignError(str(err)) from None
    if not os.access(out if out.exists() else out.parent, os.W_OK):
        raise CampaignError(f"--out {str(out)!r}: not writable")
    return out


def _claim(out: Path, plan: CampaignPlan) -> None:
    """Record the inputs in ``campaign.toml``, or check that they are the recorded ones."""
    path = out / "campaign.toml"
    mine = plan.identity()
    if path.is_file():
        old = tomllib.loads(path.read_text(encoding="utf-8"))
        diffs = [f"{k}: {old.get(k, [] if k == 'sweep' else None)!r} → {mine[k]!r}" for k in _IDENTITY_KEYS
                 if old.get(k, [] if k == "sweep" else None) != mine[k]]
        if diffs:
            raise CampaignError(f"{out} holds a different campaign ({'; '.join(diffs)}): restart it with the "
                                "command that began it, or give another --out")
    elif any((out / "runs").glob("chunk-*.parquet")):
        raise CampaignError(f"{out}: chunk files but no campaign.toml; give another --out")
    else:
        atomic_write_text(path, tomli_w.dumps({**mine, "satform_version": __version__}))
    for stale in (out / "runs").glob(".chunk-*.tmp"):  # left by a killed write
        stale.unlink(missing_ok=True)


@dataclass
class CampaignResult:
    """What :func:`run_campaign` produced (all of it is also on disk under ``out_dir``)."""

    out_dir: Path
    table: object  # pandas.DataFrame, one row per run, sorted by run
    aggregate: dict
    figures: list[Path]
    chunks_computed: int
    chunks_resumed: int
    wall_time_s: float
    warnings: tuple[str, ...] = ()


def _default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _write_outputs(out: Path, plan: CampaignPlan, table, notes: list[str]) -> tuple[dict, list[Path]]:
    atomic_write(out / "campaign.parquet", lambda p: table.to_parquet(p, engine="pyarrow", index=False))
    aggregate = _outputs().aggregate_statistics(table)
    atomic_write_text(out / "aggregate.json", strict_json(aggregate))
    figures = _outputs().write_histograms(table, aggregate, out / "figures")
    runs = f"{plan.total_runs} runs" + (f" ({plan.runs} at each of {plan.grid_size} grid points)"
                                        if plan.sweeps else "")
    _outputs().write_report(out / "report.html", title=f"Campaign: {plan.scenario}, {runs}",
                 inputs=plan.identity(), aggregate=aggregate, table=table, figures=figures, notes=notes)
    return aggregate, figures


def _check_dask(scheduler: str) -> None:
    """A cluster run needs dask.distributed here (an optional extra): say so before anything is written."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError as err:
        raise CampaignError(f"--scheduler {scheduler!r}: running on a Dask cluster needs dask.distributed, which "
                            f"is not installed ({err}); install it with: pip install 'satform[dask]'") from None


def _check_threads() -> None:
    """A bad SATFORM_THREADS, refused before any run (each would fail on it, recorded as done)."""
    from .sim.threads import configured_threads
    try:
        configured_threads()
    except ValueError as exc:
        raise CampaignError(str(exc)) from None


def run_campaign(scenario_name_or_path: str | Path, runs: int, *, overrides: Sequence[str] = (),
                 dispersions: Sequence[str] = (), workers: int | None = None, scheduler: str | None = None,
                 out_dir: str | Path, batch_size: int | None = None,
                 progress: Callable[[int, int], None] | None = None, allow_large: bool = False,
                 sweeps: Sequence[str] = ()) -> CampaignResult:
    """Run (or resume) a campaign and write its outputs under ``out_dir``.

    Parameters
    ----------
    scenario_name_or_path : str or Path
        A built-in scenario name or a TOML file.
    runs : int
        Number of runs (numbered 0 … runs − 1), at each grid point of the sweeps.
    overrides : sequence of str
        ``--set KEY=VALUE`` items, applied before the dispersions.
    dispersions : sequence of str
        ``--disperse KEY=DIST`` items (see :class:`Dispersion`).
    workers : int, optional
        Local worker processes (default: the CPUs available); 1 runs in this process.
    scheduler : str, optional
        A Dask distributed scheduler address: run the chunks on that cluster instead.
    out_dir : str or Path
        Output directory; a restart with the same inputs resumes it.
    batch_size : int, optional
        Runs per chunk (default :func:`default_batch_size`); part of the campaign's inputs.
    progress : callable, optional
        ``progress(runs_done, total_runs)`` after each chunk.
    sweeps : sequence of str
        ``--sweep KEY=GRID`` items (:mod:`satform.campaign_sweep`): ``runs`` runs at every grid point.
    allow_large : bool
        Accept runs beyond :data:`satform.simulate.MAX_SATELLITE_STEPS` or
        :data:`~satform.simulate.MAX_SATELLITE_RECORDS` each.

    Returns
    -------
    CampaignResult

    Raises
    ------
    CampaignError, ScenarioError
        Invalid inputs (the message names the key), or ``out_dir`` holds another campaign.
    """
    start = time.perf_counter()
    workers = _default_workers() if workers is None else workers
    if workers < 1:
        raise CampaignError(f"--workers: must be ≥ 1, got {workers}")
    _check_threads()
    if scheduler is not None:
        _check_dask(scheduler)
    out = check_campaign_dir(out_dir)  # before planning (which builds every dispersed run)
    plan = plan_campaign(scenario_name_or_path, runs, overrides=overrides, dispersions=dispersions,
                         batch_size=batch_size, allow_large=allow_large, sweeps=sweeps)
    _claim(out, plan)
    pending = {c: plan.chunk(c) for c in range(plan.n_chunks) if not _outputs().chunk_path(out, c).is_file()}
    total = plan.total_runs
    done = total - sum(len(s) for s in pending.values())
    if progress is not None:
        progress(done, total)
    with closing(_execute(pending, workers, scheduler)) as results:
        for index, rows in results:
            _outputs().write_chunk(out, index, rows)
            done += len(rows)
            if progress is not None:
                progress(done, total)
    table = _outputs().merge_chunks(out, plan.n_chunks, total)
    wall = time.perf_counter() - start
    notes = [f"{len(pending)} of {plan.n_chunks} chunks computed in this invocation "
             f"({plan.n_chunks - len(pending)} resumed from {out / 'runs'}), {wall:.1f} s wall, "
             + (f"Dask scheduler {scheduler}" if scheduler else f"{workers} local workers") + "."]
    aggregate, figures = _write_outputs(out, plan, table, notes)
    return CampaignResult(out, table, aggregate, figures, len(pending), plan.n_chunks - len(pending),
                          time.perf_counter() - start, plan.warnings)
