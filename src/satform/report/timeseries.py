"""Time-series figures of the report (container id ``timeseries``, plots ``ts-<name>``).

Which plots a run gets depends on what its Dataset holds: an attitude run gets
:data:`_ATTITUDE_PANELS`, any other :data:`_FORMATION_PANELS`; a panel returns zero or more
``(name, figure)`` pairs and skips the variables the dataset lacks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import xarray as xr

from satform.attitude import quat_angle, quat_error
from satform.control.collision import pairwise_min_distance

from .common import MAX_SERIES_POINTS, _PALETTE, _arr, _sample_indices, _template

__all__ = [
    "timeseries_figures",
    "MAX_SERIES_POINTS",
    "MAX_SERIES_SATS",
    "MAX_DISTANCE_WORK",
    "SETTLING_THRESHOLD_MRP",
]

#: At most this many satellites get their own line in a time-series plot.
MAX_SERIES_SATS = 24
#: Budget (satellites × samples) of the minimum-distance curve's k-d tree queries.
MAX_DISTANCE_WORK = 2_000_000
#: Settling threshold on max_i |σ_i ⊖ σ_i^d| (DESIGN A.4, ``settling_time_s``).
SETTLING_THRESHOLD_MRP = 0.01

Panel = Callable[[xr.Dataset, Mapping[str, Any]], list[tuple[str, dict]]]


def timeseries_figures(dataset: xr.Dataset, summary: Mapping[str, Any], components=()) -> list[tuple[str, dict]]:
    """Time-series figures chosen by what the Dataset holds.

    An attitude run (attitude tracking errors or an adaptive gain recorded) gets the attitude
    panels, any other run the formation panels; each panel is drawn when its variables are there
    (the virtual structure's formation error and feedback gains, the thrusters' on-times, …).
    Then the ``panels`` every registered component class (and each of ``components``, the run's
    own) offers, drawn when the Dataset holds their variables (the reaction wheels', a user's).

    Parameters
    ----------
    dataset : xarray.Dataset
        Run result (DESIGN A.5 and the scenario-specific variables of
        ``docs/architecture.md``); plots whose variables are missing are skipped.
    summary : mapping
        Run summary (DESIGN A.4); its metrics give the UUB lines of attitude sync.

    Returns
    -------
    list of (str, dict)
        Short name (the element id is ``ts-<name>``) and plotly figure dict, in display
        order. At most :data:`MAX_SERIES_SATS` satellites and :data:`MAX_SERIES_POINTS`
        evenly spaced samples are drawn.
    """
    attitude_run = "tracking_error_mrp" in dataset or "k_omega" in dataset
    panels = _ATTITUDE_PANELS if attitude_run else _FORMATION_PANELS
    built_in = [item for panel in panels for item in panel(dataset, summary)]
    if "mean_roe" in dataset:  # a formation started from relative orbit elements
        from .orbits import panel_mean_roe
        built_in += panel_mean_roe(dataset, summary)
    return built_in + _component_panels(dataset, summary, components)


def _component_panels(ds: xr.Dataset, summary: Mapping[str, Any], components=()) -> list[tuple[str, dict]]:
    """The report panels components offer (a :class:`~satform.components.registry.FigureSpec`
    whose ``draw(ds, summary)`` returns ``(name, figure)`` pairs), once per panel, when the
    Dataset holds one of its ``requires`` alternatives."""
    from satform.components.registry import registered

    classes = list(registered()) + [type(c) for c in components]
    seen, out = set(), []
    for cls in classes:
        for spec in getattr(cls, "panels", ()):
            if spec.draw in seen or not any(all(v in ds for v in need) for need in spec.requires):
                continue
            seen.add(spec.draw)
            out += spec.function()(ds, summary)
    return out


def _panel_position(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Position components per satellite."""
    return [("position", _components_figure(ds, "position", "position (reference frame)", "m"))]


def _panel_force(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Applied force components (reference frame)."""
    return (
        [("force", _components_figure(ds, "force", "applied force (reference frame)", "N"))]
        if "force" in ds
        else []
    )


def _panel_torque(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Applied torque components (body axes)."""
    return (
        [("torque", _components_figure(ds, "torque", "applied torque (body axes)", "N·m"))]
        if "torque" in ds
        else []
    )


def _panel_mrp(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Attitude MRP components per satellite."""
    return [("mrp", _components_figure(ds, "mrp", "attitude (MRP σ)", "1"))] if "mrp" in ds else []


def _panel_formation_error(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Formation error E (seed A eq. 15–17), log scale."""
    if "formation_error" not in ds:
        return []
    idx = _series_indices(ds)
    trace = _series(ds, idx, ds["formation_error"].values[idx], "E")
    return [
        (
            "formation-error",
            _series_figure("formation error E (seed A eq. 15–17)", "mixed", [trace], log=True),
        )
    ]


def _panel_tracking(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Position and attitude tracking errors per satellite, log scale."""
    out = []
    if "desired_position" in ds:
        err = np.linalg.norm(_drawn(ds, "position") - _drawn(ds, "desired_position"), axis=-1)
        out.append(
            (
                "tracking-position",
                _per_sat_figure(ds, err, "position tracking error |r − r_d|", "m", log=True),
            )
        )
    if "desired_attitude" in ds and "attitude" in ds:
        err = quat_angle(quat_error(_drawn(ds, "attitude"), _drawn(ds, "desired_attitude")))
        out.append(
            ("tracking-attitude", _per_sat_figure(ds, err, "attitude tracking error angle", "rad", log=True))
        )
    return out


def _panel_min_distance(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Smallest distance between any two satellites over time, and the metric's minimum.

    The curve is evaluated at sampled times (a k-d tree each, at most
    :data:`MAX_DISTANCE_WORK` satellite-samples in all); the exact minimum of the run,
    ``min_pairwise_distance_m`` at ``min_pair_time_s`` (DESIGN A.4), is marked on it.
    """
    n_sat = ds.sizes.get("sat", 0)
    if n_sat < 2:
        return []
    idx = _sample_indices(ds.sizes["time"], min(MAX_SERIES_POINTS, max(100, MAX_DISTANCE_WORK // n_sat)))
    dmin = np.array([_nearest_pair_distance(p) for p in ds["position"].values[idx]])
    traces = [_series(ds, idx, dmin, "min |r_i − r_j|")]
    traces += _minimum_marker(summary.get("metrics") or {})
    return [("min-distance", _series_figure("minimum pairwise distance", "m", traces))]


def _nearest_pair_distance(points: np.ndarray) -> float:
    """Smallest distance between two of the finite points (N, 3), m; NaN with fewer than two."""
    points = points[np.isfinite(points).all(axis=-1)]
    if len(points) < 2:
        return math.nan
    return float(pairwise_min_distance(points[None])[0][0])


def _minimum_marker(metrics: Mapping[str, Any]) -> list[dict]:
    """A marker at (``min_pair_time_s``, ``min_pairwise_distance_m``) when both are numbers."""
    t, d = metrics.get("min_pair_time_s"), metrics.get("min_pairwise_distance_m")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (t, d)):
        return []
    pair = metrics.get("min_pair")
    label = (
        f"closest approach, sats {pair[0]}–{pair[1]}"
        if isinstance(pair, list) and len(pair) == 2
        else "closest approach"
    )
    return [
        {
            "type": "scatter",
            "mode": "markers",
            "name": label,
            "x": [float(t)],
            "y": [float(d)],
            "marker": {"color": "#d62728", "size": 9, "symbol": "x"},
        }
    ]


def _panel_thrusters(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Thruster on-times of satellite 4 (the last one if fewer), one line per thruster."""
    if "thruster_on_time" not in ds:
        return []
    sats = [int(s) for s in ds["sat"].values]
    sat = 4 if 4 in sats else sats[-1]
    on = ds["thruster_on_time"].sel(sat=sat).values
    idx = _series_indices(ds)
    traces = [
        _series(ds, idx, on[idx, k], f"thruster {k + 1}", shape="hv", width=1) for k in range(on.shape[-1])
    ]
    return [("thrusters", _series_figure(f"thruster on-times, satellite {sat}", "s", traces))]


def _panel_vs_gains(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Formation-feedback damping gains γ_v, γ_ω, γ_ξ."""
    names = [n for n in ("gamma_v", "gamma_omega", "gamma_xi") if n in ds]
    if not names:
        return []
    idx = _series_indices(ds)
    traces = [_series(ds, idx, ds[n].values[idx], n) for n in names]
    return [("vs-gains", _series_figure("formation-feedback damping", "1/s", traces))]


def _panel_attitude_tracking(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """|σ_i ⊖ σ_i^d| per satellite with the settling threshold, log scale."""
    if "tracking_error_mrp" not in ds:
        return []
    err = np.linalg.norm(_drawn(ds, "tracking_error_mrp"), axis=-1)
    fig = _per_sat_figure(ds, err, "attitude tracking error |σ ⊖ σ_d|", "1", log=True)
    fig["data"].append(_level(ds, SETTLING_THRESHOLD_MRP, "settling threshold 0.01", "#555555"))
    return [("tracking-mrp", fig)]


def _panel_error_norms(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """‖E‖ (stacked e_q, e_ω) and ‖(L⊗I) e_q‖ with their UUB bounds (seed B eqs. 61, 63)."""
    metrics = summary.get("metrics") or {}
    idx = _series_indices(ds)
    out = []
    if "tracking_error_mrp" in ds and "tracking_error_rate" in ds:
        sq = (ds["tracking_error_mrp"].values[idx] ** 2 + ds["tracking_error_rate"].values[idx] ** 2).sum(
            axis=(1, 2)
        )
        fig = _norm_figure(ds, np.sqrt(sq), "tracking error ‖E‖", "‖E‖", metrics.get("uub_bound"), "eq. 61")
        out.append(("tracking-norm", fig))
    if "sync_error" in ds:
        norm = np.sqrt((ds["sync_error"].values[idx] ** 2).sum(axis=(1, 2)))
        fig = _norm_figure(
            ds,
            norm,
            "synchronization error ‖(L⊗I) e_q‖",
            "‖(L⊗I) e_q‖",
            metrics.get("sync_uub_bound"),
            "eq. 63",
        )
        out.append(("sync-norm", fig))
    return out


def _panel_k_omega(ds: xr.Dataset, summary: Mapping[str, Any]) -> list:
    """Adaptive damping gain k_ω per satellite."""
    if "k_omega" not in ds:
        return []
    return [("k-omega", _per_sat_figure(ds, _drawn(ds, "k_omega"), "adaptive damping gain k_ω", "N·m·s"))]


_FORMATION_PANELS: tuple[Panel, ...] = (
    _panel_position,
    _panel_formation_error,
    _panel_tracking,
    _panel_min_distance,
    _panel_vs_gains,
    _panel_thrusters,
    _panel_force,
    _panel_torque,
)
_ATTITUDE_PANELS: tuple[Panel, ...] = (
    _panel_mrp,
    _panel_attitude_tracking,
    _panel_error_norms,
    _panel_k_omega,
    _panel_torque,
)


def _components_figure(ds: xr.Dataset, name: str, title: str, unit: str, labels=("x", "y", "z")) -> dict:
    """Three stacked plots (``labels``: x, y, z) of a (time, sat, axis) variable, a line per satellite."""
    idx = _series_indices(ds)
    values = _drawn(ds, name)
    traces = [
        _series(
            ds,
            idx,
            values[:, j, row],
            f"sat {sat}",
            colour=_PALETTE[j % len(_PALETTE)],
            axes=("x", "y" if row == 0 else f"y{row + 1}"),
            legendgroup=str(sat),
            showlegend=row == 0,
        )
        for j, sat in _series_sats(ds)
        for row in range(3)
    ]
    layout = _series_layout(_title(title, ds), height=520)
    for row, comp in enumerate(labels):
        top = 1.0 - row / 3.0
        key = "yaxis" if row == 0 else f"yaxis{row + 1}"
        layout[key] = {
            "title": {"text": f"{comp} [{unit}]"},
            "domain": [top - 1 / 3 + 0.03, top],
            "anchor": "x",
            "exponentformat": "power",
        }
    layout["xaxis"]["anchor"] = "y3"
    return {"data": traces, "layout": layout}


def _per_sat_figure(ds: xr.Dataset, values: np.ndarray, title: str, unit: str, *, log: bool = False) -> dict:
    """One plot of a (time, sat) quantity given at the drawn times and satellites, a line per satellite."""
    idx = _series_indices(ds)
    traces = [
        _series(ds, idx, values[:, j], f"sat {sat}", colour=_PALETTE[j % len(_PALETTE)])
        for j, sat in _series_sats(ds)
    ]
    return _series_figure(_title(title, ds), unit, traces, log=log)


def _norm_figure(ds: xr.Dataset, norm: np.ndarray, title: str, label: str, bound: Any, eq: str) -> dict:
    """A norm at the drawn times, log scale, with its ultimate bound as a dashed level line."""
    idx = _series_indices(ds)
    traces = [_series(ds, idx, norm, label)]
    if isinstance(bound, (int, float)) and not isinstance(bound, bool) and math.isfinite(bound) and bound > 0:
        traces.append(_level(ds, float(bound), f"UUB bound (seed B {eq}) = {bound:.3g}", "#d62728"))
    return _series_figure(title, "1", traces, log=True)


def _series(
    ds: xr.Dataset,
    idx: np.ndarray,
    y: np.ndarray,
    name: str,
    *,
    colour: str | None = None,
    shape: str = "linear",
    width: float = 1.5,
    axes: tuple[str, str] = ("x", "y"),
    **extra: Any,
) -> dict:
    """A time-series line trace (float32: its error is far below the spacing of ≤ 2000 samples)."""
    line = {"width": width, "shape": shape, **({"color": colour} if colour else {})}
    return {
        "type": "scatter",
        "mode": "lines",
        "name": name,
        "x": _arr(ds["time"].values[idx]),
        "y": _arr(y),
        "line": line,
        "xaxis": axes[0],
        "yaxis": axes[1],
        **extra,
    }


def _level(ds: xr.Dataset, value: float, name: str, colour: str) -> dict:
    """A horizontal dashed line across the run (a trace, so it is exact on log axes)."""
    t = ds["time"].values
    return {
        "type": "scatter",
        "mode": "lines",
        "name": name,
        "x": [float(t[0]), float(t[-1])],
        "y": [value, value],
        "line": {"color": colour, "dash": "dash", "width": 1.5},
        "hoverinfo": "name",
    }


def _series_figure(title: str, unit: str, traces: list[dict], *, log: bool = False) -> dict:
    """A single-axes time-series figure."""
    layout = _series_layout(title, height=340)
    layout["yaxis"] = {
        "title": {"text": f"[{unit}]"},
        "type": "log" if log else "linear",
        "exponentformat": "power",
    }
    return {"data": traces, "layout": layout}


def _series_layout(title: str, *, height: int) -> dict:
    """Layout shared by the time-series figures."""
    return {
        "template": _template(),
        "height": height,
        "title": {"text": title, "x": 0.01},
        "margin": {"l": 70, "r": 20, "t": 50, "b": 40},
        "hovermode": "x unified",
        "xaxis": {"title": {"text": "time [s]"}},
    }


def _title(title: str, ds: xr.Dataset) -> str:
    """Title with a note when only the first satellites are drawn."""
    n = ds.sizes.get("sat", 0)
    return title if n <= MAX_SERIES_SATS else f"{title} (first {MAX_SERIES_SATS} of {n} satellites)"


def _series_sats(ds: xr.Dataset) -> list[tuple[int, int]]:
    """(array index, satellite number) of the satellites drawn in time series."""
    return list(enumerate(int(s) for s in ds["sat"].values[:MAX_SERIES_SATS]))


def _drawn(ds: xr.Dataset, name: str) -> np.ndarray:
    """A (time, sat, ...) variable at the drawn times and satellites (sliced before copying)."""
    return ds[name].values[:, :MAX_SERIES_SATS][_series_indices(ds)]


def _series_indices(ds: xr.Dataset) -> np.ndarray:
    """Time indices drawn in time series."""
    return _sample_indices(ds.sizes["time"], MAX_SERIES_POINTS)
