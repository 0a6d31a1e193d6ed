"""Results: the recorded trajectory as an xarray Dataset (DESIGN A.5) and atomic file writing."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from ..files import atomic_write, atomic_write_text, strict_json  # noqa: F401  (re-exported: the one atomic writer)

__all__ = ["Result", "PLANT_VARIABLES", "known_variables", "known_static", "build_dataset", "atomic_write",
           "atomic_write_text"]

#: The plant's variables (DESIGN A.5): name -> (dims after time, units, description).
PLANT_VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "position": (("sat", "axis"), "m", "position in the reference frame"),
    "velocity": (("sat", "axis"), "m/s", "velocity in the reference frame"),
    "attitude": (("sat", "quat"), "1", "attitude of the body relative to the reference frame"),
    "angular_velocity": (("sat", "axis"), "rad/s", "body rate relative to inertial space, body axes"),
    "force": (("sat", "axis"), "N", "applied force, reference frame"),
    "torque": (("sat", "axis"), "N m", "applied control torque, body axes"),
}
PLANT_STATIC: dict[str, tuple[tuple[str, ...], str, str]] = {
    "mass": (("sat",), "kg", "mass"),
    "inertia": (("sat", "axis", "axis2"), "kg m2", "inertia tensor, body axes"),
}
#: Coordinates of the extra dims components use (besides sat, axis, quat).
_DIM_COORDS = {"thruster": lambda k: np.arange(1, k + 1), "wheel": lambda k: np.arange(1, k + 1),
               "axis2": lambda k: ["x", "y", "z"]}


def _as_row(var) -> tuple[tuple[str, ...], str, str]:
    return (tuple(var.dims), var.units, var.description) if hasattr(var, "dims") else var


def known_variables(components=()) -> dict[str, tuple[tuple[str, ...], str, str]]:
    """Every time-dependent variable a run may record: the plant's, and those of every
    registered component (and of ``components``, e.g. a user's), name -> (dims, units, meaning)."""
    from ..components.registry import registered
    from ..dynamics.wheels import ReactionWheels
    out = dict(PLANT_VARIABLES)
    for source in (*registered(), ReactionWheels, *components):
        out.update({k: _as_row(v) for k, v in getattr(source, "records", {}).items()})
    return out


def known_static(components=()) -> dict[str, tuple[tuple[str, ...], str, str]]:
    """Every static variable: the plant's and the components' ``static_records``."""
    from ..components.registry import registered
    out = dict(PLANT_STATIC)
    for source in (*registered(), *components):
        out.update({k: _as_row(v) for k, v in getattr(source, "static_records", {}).items()})
    return out


def _coords(n_sat: int, times: np.ndarray, extra: dict) -> dict:
    coords = {
        "time": ("time", times, {"units": "s"}),
        "sat": ("sat", np.arange(1, n_sat + 1)),
        "axis": ("axis", ["x", "y", "z"]),
        "quat": ("quat", ["x", "y", "z", "w"]),
    }
    coords.update(extra)
    return coords


def build_dataset(times: np.ndarray, records: dict[str, np.ndarray], static: dict[str, np.ndarray],
                  attrs: dict, components=()) -> xr.Dataset:
    """Dataset of layout DESIGN A.5 from engine records (T, ...) and static arrays; dims, units
    and meanings from the components that declared them (:func:`known_variables`)."""
    variables, statics = known_variables(components), known_static(components)
    n_sat = records["position"].shape[1]
    data_vars = {}
    extra_coords = {}
    for name, values in records.items():
        dims, units, desc = variables.get(name, (None, "", ""))
        if dims is None:
            dims = tuple(f"{name}_dim{i}" for i in range(values.ndim - 1))
        data_vars[name] = (("time",) + dims, values, {"units": units, "long_name": desc})
        _add_coords(extra_coords, dims, values.shape[1:])
    for name, values in static.items():
        dims, units, desc = statics[name]
        data_vars[name] = (dims, values, {"units": units, "long_name": desc})
        _add_coords(extra_coords, dims, np.shape(values))
    clean_attrs = {k: (json.dumps(v) if isinstance(v, (dict, list, tuple, bool)) or v is None else v)
                   for k, v in attrs.items()}
    return xr.Dataset(data_vars, coords=_coords(n_sat, times, extra_coords), attrs=clean_attrs)


def _add_coords(coords: dict, dims: tuple[str, ...], shape: tuple[int, ...]) -> None:
    for dim, size in zip(dims, shape):
        if dim in _DIM_COORDS and dim not in coords:
            coords[dim] = (dim, _DIM_COORDS[dim](size))


@dataclass
class Result:
    """The outcome of :func:`satform.simulate`: the dataset (A.5) and the summary (A.4)."""

    dataset: xr.Dataset
    summary: dict
    scenario: object = None
    extras: dict = field(default_factory=dict)

    def save(self, directory: Path) -> None:
        """Write ``result.nc`` and ``summary.json`` into ``directory`` atomically, and name them
        in its manifest as satform's (so that ``satform run --out`` may replace them)."""
        from ..outputs import add_to_manifest
        directory = Path(directory)
        atomic_write(directory / "result.nc", lambda p: self.dataset.to_netcdf(p, engine="h5netcdf"))
        atomic_write_text(directory / "summary.json", strict_json(self.summary))
        add_to_manifest(directory, ["result.nc", "summary.json"])
