"""Writing a run directory: ``result.nc``, ``summary.json``, ``scenario.toml``, ``figures/`` and
``report.html`` (DESIGN A.3–A.5), so that a user's files are never lost or mistaken:

* :func:`check_out_dir` says before any simulation whether ``--out`` can take a run: not a file,
  under a writable folder, and either new, empty, or a run directory satform wrote (it holds
  the manifest ``.satform-run.json``) — never a folder of someone else's files;
* :func:`write_outputs` writes everything into ``.NAME.incomplete-PID`` beside it and moves it
  into place at the end (an earlier run there is replaced whole, so no stale figure of it is
  left): an interrupted write leaves the old directory, or the clearly marked incomplete one
  (deleted by the next whole write there, once the process that left it has ended). An empty
  ``--out`` that cannot be renamed (a mount point) or has no writable parent is written inside,
  in ``.incomplete-PID``, and filled at the end, the manifest last;
* :func:`check_run_dir` says whether ``satform report DIR`` can rebuild a run's figures.

Every file is written atomically with the permissions of a normal file (0644 under umask 022).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["OutputError", "MANIFEST", "add_to_manifest", "check_out_dir", "check_run_dir", "write_outputs",
           "build_figures_and_report", "rebuild_report"]

MANIFEST = ".satform-run.json"


class OutputError(ValueError):
    """An output or run directory that cannot be used; the message names the path and why."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(path: Path | str, marker: str = MANIFEST,
                  reuse: str = "one of satform's run directories to replace") -> Path:
    """Refuse an output directory that cannot take a run (see the module docstring); ``marker``
    is the file that shows satform wrote a directory, ``reuse`` what such a directory is for."""
    if str(path).strip() == "":
        raise OutputError("--out: an empty path; give a directory")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {str(path)!r}: is a file, not a directory")
    base = _nearest_existing(path.parent if not path.exists() else path)
    if not base.is_dir():
        raise OutputError(f"--out {str(path)!r}: {str(base)!r} is a file, so no directory can be made under it")
    empty = _empty_dir(path)
    if empty:  # written into, or (where it can be) replaced whole: it must take files itself
        _probe_writable(path, path)
    else:
        _probe_writable(path, path.parent if path.exists() else base)
    if path.is_dir() and not empty and not (path / marker).is_file():
        for other, what in ((MANIFEST, "a satform run directory"), ("campaign.toml", "a satform campaign directory")):
            if other != marker and (path / other).is_file():
                raise OutputError(f"--out {str(path)!r}: is {what}, not {reuse}; give a new or empty directory")
        raise OutputError(f"--out {str(path)!r}: holds files satform did not write (no {marker}); give a new or "
                          f"empty directory, or {reuse}")
    if marker == MANIFEST and (path / MANIFEST).is_file():
        _check_only_ours(path)
    return path


def _manifest_files(path: Path) -> set[str]:
    """The files a run directory's manifest says satform wrote (the manifest included)."""
    try:
        files = json.loads((path / MANIFEST).read_text(encoding="utf-8"))["files"]
        return {str(f) for f in files} | {MANIFEST}
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise OutputError(f"--out {str(path)!r}: its {MANIFEST} is damaged, so satform cannot tell its files from "
                          "yours; give a new directory") from None


def _check_only_ours(path: Path) -> None:
    """A run directory is replaced whole: refuse it when files were added to it since (a user's
    notes or analysis), naming them, so that nothing of theirs is deleted."""
    ours = _manifest_files(path)
    added = [f for f in _files(path) if f not in ours and not _abandoned_in_place(path / Path(f).parts[0])]
    if added:
        shown = ", ".join(added[:3]) + (f" and {len(added) - 3} more" if len(added) > 3 else "")
        raise OutputError(f"--out {str(path)!r}: a satform run directory, but it now also holds files satform did not "
                          f"write ({shown}); replacing the run would delete them: move them, or give another directory")


def _empty_dir(path: Path) -> bool:
    """An existing directory holding nothing, or only what an ended write into it left
    (``.incomplete-PID``)."""
    return path.is_dir() and all(_abandoned_in_place(p) for p in path.iterdir())


def _abandoned_in_place(entry: Path) -> bool:
    return _left_by_ended_write(entry.name, (".incomplete",))


def _left_by_ended_write(label: str, kinds: tuple[str, ...]) -> bool:
    """Whether ``label`` is ``KIND-PID`` with KIND one of ``kinds`` and PID a process that has ended."""
    kind, _, pid = label.rpartition("-")
    return kind in kinds and pid.isdigit() and not _process_alive(int(pid))


def _probe_writable(path: Path, parent: Path) -> None:
    """Make and remove a directory in ``parent``: permission bits say too little (root, read-only
    mounts, ACLs), and the run is written there as ``.NAME.incomplete-PID``."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".satform-probe-", dir=parent))
    except OSError as err:
        raise OutputError(f"--out {str(path)!r}: cannot write in {str(parent)!r} "
                          f"({err.strerror or type(err).__name__})") from None


def check_run_dir(path: Path | str) -> Path:
    """Refuse a run directory whose ``result.nc`` or ``summary.json`` cannot be read."""
    import xarray as xr

    path = Path(path)
    if not path.is_dir():
        raise OutputError(f"{str(path)!r}: no such directory" if not path.exists() else
                          f"{str(path)!r}: a file, not a run directory")
    nc, summary = path / "result.nc", path / "summary.json"
    if not nc.is_file():
        raise OutputError(f"{str(path)!r}: no result.nc in this directory")
    try:
        with xr.open_dataset(nc, engine="h5netcdf") as ds:
            missing = [v for v in ("position", "attitude") if v not in ds] + [c for c in ("time", "sat") if c not in ds.coords]
    except Exception as err:  # noqa: BLE001  (h5py/h5netcdf raise many kinds for a damaged file)
        raise OutputError(f"{str(nc)!r}: not a readable netCDF file ({type(err).__name__}: {err})") from None
    if missing:
        raise OutputError(f"{str(nc)!r}: not a satform result (no {', '.join(missing)})")
    if not summary.is_file():
        raise OutputError(f"{str(path)!r}: no summary.json (the run directory is incomplete)")
    try:
        json.loads(summary.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        raise OutputError(f"{str(summary)!r}: not valid JSON ({err})") from None
    return path


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def write_outputs(result, out_dir: Path, *, report: bool = True, components=()) -> None:
    """result.nc, summary.json, scenario.toml, figures/ and (optionally) report.html, written
    into a marked temporary directory and moved into place at the end.

    ``components``: the run's components, whose own figures are drawn too (a user's component
    declares its figures on its class)."""
    from .files import atomic_write_text
    from .simulate import scenario_toml

    out_dir = check_out_dir(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = _staging_dir(out_dir)
    if tmp.exists():
        shutil.rmtree(tmp)
    result.save(tmp)
    atomic_write_text(tmp / "scenario.toml", scenario_toml(result.scenario))
    build_figures_and_report(tmp, report=report, dataset=result.dataset, components=components)
    _write_manifest(tmp, [f for f in _files(tmp) if f != MANIFEST])
    _swap_in(tmp, out_dir)


def _staging_dir(out_dir: Path) -> Path:
    """Where a run is written before it is moved into place: ``.NAME.incomplete-PID`` beside
    ``out_dir``; inside it (``.incomplete-PID``) when it is an empty directory or a run directory
    that cannot be renamed or has no writable parent — a mount point (a container's volume), or a
    user's folder under a root-owned one."""
    name = f"incomplete-{os.getpid()}"
    if _empty_dir(out_dir) or (out_dir / MANIFEST).is_file():
        try:
            _probe_writable(out_dir, out_dir.parent)
        except OutputError:
            return out_dir / f".{name}"
        if os.path.ismount(out_dir):
            return out_dir / f".{name}"
    return out_dir.parent / f".{out_dir.name}.{name}"


def _swap_in(tmp: Path, out_dir: Path) -> None:
    """Put the finished directory ``tmp`` at ``out_dir`` (replacing an earlier run there)."""
    if tmp.parent == out_dir:
        _move_into(tmp, out_dir)
        return
    old = None
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.replaced-{os.getpid()}"
        try:
            os.replace(out_dir, old)
        except OSError:  # a directory that cannot be renamed (busy): fill it instead
            _move_into(tmp, out_dir)
            _remove_abandoned(out_dir)
            return
    os.replace(tmp, out_dir)
    os.chmod(out_dir, 0o777 & ~_umask())
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    _remove_abandoned(out_dir)


def _move_into(tmp: Path, out_dir: Path) -> None:
    """Move the finished run in ``tmp`` into ``out_dir`` — empty, or an earlier run whose files
    (only satform's, as check_out_dir made sure) are removed first — its manifest last: until
    then the directory is no whole run of satform's. Then remove ``tmp`` and what ended writes
    left inside ``out_dir``."""
    if (out_dir / MANIFEST).is_file():
        for name in sorted(_manifest_files(out_dir) - {MANIFEST}):
            (out_dir / name).unlink(missing_ok=True)
        for folder in sorted((p for p in out_dir.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
            if folder != tmp and tmp not in folder.parents and not any(folder.iterdir()):
                folder.rmdir()  # figures/ of the earlier run, now empty
    for name in sorted(_files(tmp), key=lambda f: f == MANIFEST):
        (out_dir / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(tmp / name), str(out_dir / name))  # a rename where it can be, else a copy
    shutil.rmtree(tmp)
    for entry in out_dir.iterdir():
        if _abandoned_in_place(entry):
            shutil.rmtree(entry, ignore_errors=True)


def _remove_abandoned(out_dir: Path) -> None:
    """Delete what interrupted writes into ``out_dir`` left beside it (``.NAME.incomplete-PID``,
    ``.NAME.replaced-PID``) once their process has ended: a whole run is now in place. A live
    process's (another satform writing here now) is left alone."""
    for path in out_dir.parent.glob(f".{out_dir.name}.*-*"):
        if _left_by_ended_write(path.name[len(out_dir.name) + 2:], ("incomplete", "replaced")):
            shutil.rmtree(path, ignore_errors=True)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # none with that PID
        return False
    except PermissionError:  # another user's
        return True
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def rebuild_report(run_dir: Path) -> None:
    """``satform report``: redraw a run directory's figures and report.html from its result.nc and
    add what was written to its manifest (a later run into the directory may then replace them)."""
    run_dir = Path(run_dir)
    manifest = run_dir / MANIFEST
    if not manifest.is_file():
        build_figures_and_report(run_dir)
        return
    theirs = set(_files(run_dir)) - _manifest_files(run_dir)
    build_figures_and_report(run_dir)
    _write_manifest(run_dir, [f for f in _files(run_dir) if f not in theirs and f != MANIFEST])


def add_to_manifest(run_dir: Path, files: list[str]) -> None:
    """Record ``files`` (relative names) as satform's in ``run_dir``'s manifest, with those it
    lists already (``Result.save`` into a folder: ``satform run --out`` may then replace it)."""
    run_dir = Path(run_dir)
    try:
        known = _manifest_files(run_dir) - {MANIFEST} if (run_dir / MANIFEST).is_file() else set()
    except OutputError:  # damaged: what is known now is the files just written
        known = set()
    _write_manifest(run_dir, sorted(known | set(files)))


def _write_manifest(run_dir: Path, files: list[str]) -> None:
    from . import __version__
    from .files import atomic_write_text
    atomic_write_text(run_dir / MANIFEST, json.dumps({"written_by": f"satform {__version__}", "files": files},
                                                     indent=2))


def build_figures_and_report(out_dir: Path, *, report: bool = True, dataset=None, components=()) -> None:
    """The figures (and report.html) of a run directory, from its dataset or its result.nc."""
    import xarray as xr

    from .plots import write_figures

    out_dir = Path(out_dir)
    ds = dataset if dataset is not None else xr.load_dataset(out_dir / "result.nc", engine="h5netcdf")
    write_figures(ds, out_dir / "figures", components=components)
    if report:
        from .report.html import write_report
        write_report(out_dir, components=components)
