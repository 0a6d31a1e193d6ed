"""Report panels of the relative-orbit runs: impulsive ROE control (offered by the
``roe_impulsive`` controller), the mean ROE of a formation started from relative orbit
elements, and differential-drag phasing (offered by ``drag_phasing``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from .timeseries import _components_figure, _drawn, _per_sat_figure

__all__ = ["panel_roe_control", "panel_mean_roe", "panel_drag_phasing"]


def panel_roe_control(ds: xr.Dataset, summary: Mapping[str, Any]) -> list[tuple[str, dict]]:
    """|relative_orbit_error| per satellite (log) and the Δv commanded so far (mm/s)."""
    error = np.linalg.norm(_drawn(ds, "relative_orbit_error"), axis=-1)
    return [("relative-orbit-error", _per_sat_figure(ds, error, "formation error (true − target formation)", "m",
                                                    log=True)),
            ("commanded-delta-v", _per_sat_figure(ds, 1e3 * _drawn(ds, "commanded_delta_v"),
                                                  "Δv commanded so far (the steps are the manoeuvres)", "mm/s"))]


def panel_mean_roe(ds: xr.Dataset, summary: Mapping[str, Any]) -> list[tuple[str, dict]]:
    """a δe and a δi over time (m): their x and y components and δλ."""
    out = []
    for name, cols, labels in (("mean-roe-e", (2, 3, 1), ("a δe_x", "a δe_y", "a δλ")),
                               ("mean-roe-i", (4, 5, 0), ("a δi_x", "a δi_y", "a δa"))):
        part = ds["mean_roe"].isel(roe=list(cols)).rename({"roe": "axis"})
        out.append((name, _components_figure(ds.assign(_roe_part=part), "_roe_part",
                                             "mean relative orbit elements relative to satellite 1", "m", labels)))
    return out


def panel_drag_phasing(ds: xr.Dataset, summary: Mapping[str, Any]) -> list[tuple[str, dict]]:
    """Phase error to each satellite's slot (deg) and the attitude flown (1: high drag)."""
    return [("phase-error", _per_sat_figure(ds, _drawn(ds, "phase_error_deg"), "phase error to the slot", "deg")),
            ("high-drag", _per_sat_figure(ds, _drawn(ds, "high_drag"), "high-drag attitude flown", "1"))]
