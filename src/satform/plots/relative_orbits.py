"""The relative-orbit figure of a formation started from relative orbit elements: the relative
orbit in the along-track/radial and cross-track/radial planes (LVLH: along-track x, cross-track
−y, radial −z) and the mean relative eccentricity and inclination vectors over the run (a δe,
a δi, m), where E/I separation and J2 drift show; and, for impulsive ROE control, the formation
error over time and the Δv of each manoeuvre."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .common import _TIME_LABEL, _new_figure, _sat_colors, _time, _title

__all__ = ["_fig_relative_orbit", "_fig_relative_orbit_error", "_fig_delta_v_per_manoeuvre", "_fig_drag_phasing"]


def _fig_relative_orbit(ds: xr.Dataset) -> Figure:
    fig = _new_figure(11.0, 8.0)
    axes = fig.subplots(2, 2)
    p = ds["position"].values  # (T, N, 3)
    roe = ds["mean_roe"].values  # (T, N, 6), over the chief's a in metres
    names = [str(n) for n in ds["name"].values] if "name" in ds.coords else [str(s) for s in ds["sat"].values]
    for k in range(1, p.shape[1]):
        label = names[k]
        axes[0, 0].plot(p[:, k, 0], -p[:, k, 2], lw=0.8, label=label)
        axes[0, 1].plot(-p[:, k, 1], -p[:, k, 2], lw=0.8, label=label)
        axes[1, 0].plot(roe[:, k, 2], roe[:, k, 3], lw=0.8, label=label)
        axes[1, 0].plot(roe[0, k, 2], roe[0, k, 3], "o", ms=3, color=axes[1, 0].lines[-1].get_color())
        axes[1, 1].plot(roe[:, k, 4], roe[:, k, 5], lw=0.8, label=label)
        axes[1, 1].plot(roe[0, k, 4], roe[0, k, 5], "o", ms=3, color=axes[1, 1].lines[-1].get_color())
    for ax, (x, y) in zip(axes.flat, [("along-track x [m]", "radial −z [m]"), ("cross-track −y [m]", "radial −z [m]"),
                                     (r"$a\,\delta e_x$ [m]", r"$a\,\delta e_y$ [m]"),
                                     (r"$a\,\delta i_x$ [m]", r"$a\,\delta i_y$ [m]")]):
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best")
    axes[1, 0].set_title("mean relative eccentricity vector (dot: start)", fontsize=9)
    axes[1, 1].set_title("mean relative inclination vector (dot: start)", fontsize=9)
    _title(fig, ds, "Relative orbits about satellite 1")
    return fig


def _deputies(ds: xr.Dataset, var: str) -> list[int]:
    """Satellite indices with any finite value of ``var`` (the steered deputies)."""
    v = ds[var].values
    return [k for k in range(v.shape[1]) if np.isfinite(v[:, k]).any() and np.nanmax(np.abs(v[:, k])) > 0]


def _label_panels(top, bottom, top_label: str, bottom_label: str, legend_at: str) -> None:
    """Labels, grids and legends of a figure's two panels over time."""
    top.set_ylabel(top_label)
    bottom.set_ylabel(bottom_label)
    bottom.set_xlabel(_TIME_LABEL)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc=legend_at, fontsize=7)


def _fig_relative_orbit_error(ds: xr.Dataset) -> Figure:
    """|relative_orbit_error| per deputy (m, log scale) against time, with the LVLH components."""
    t = _time(ds)
    err = ds["relative_orbit_error"].values
    sats = _deputies(ds, "relative_orbit_error")
    fig = _new_figure(9.0, 6.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for k, color in zip(sats, _sat_colors(sats)):
        top.semilogy(t, np.linalg.norm(err[:, k], axis=-1), color=color, lw=0.8, label=f"sat {k + 1}")
        for axis, ls in zip(range(3), ("-", "--", ":")):
            bottom.plot(t, err[:, k, axis], color=color, ls=ls, lw=0.7,
                        label=f"sat {k + 1} {'xyz'[axis]}" if len(sats) < 4 else None)
    top.axhline(1.0, color="0.4", ls=":", lw=0.9, label="1 m")
    _label_panels(top, bottom, "|formation error| [m]", "LVLH components [m]", "upper right")
    _title(fig, ds, "Formation error: true position minus the target formation's (chief's LVLH axes)")
    return fig


def _fig_delta_v_per_manoeuvre(ds: xr.Dataset) -> Figure:
    """The Δv of each manoeuvre (the increase of ``commanded_delta_v`` between records) as
    stems per deputy, and the cumulative Δv."""
    t = _time(ds)
    dv = ds["commanded_delta_v"].values
    sats = [k for k in range(dv.shape[1]) if dv[-1, k] > 0] or [0]
    fig = _new_figure(9.0, 6.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for k, color in zip(sats, _sat_colors(sats)):
        step = np.diff(dv[:, k], prepend=0.0)
        burn = step > 0
        top.vlines(t[burn], 0.0, 1e3 * step[burn], color=color, lw=1.2,
                   label=f"sat {k + 1}: burns in {burn.sum()} record intervals")
        bottom.plot(t, 1e3 * dv[:, k], color=color, lw=1.0, label=f"sat {k + 1}")
    _label_panels(top, bottom, "Δv per record interval [mm/s]", "cumulative Δv [mm/s]", "upper left")
    _title(fig, ds, "Manoeuvres: Δv commanded per record interval")
    return fig


def _fig_drag_phasing(ds: xr.Dataset) -> Figure:
    """Each satellite's phase error to its slot (deg) over days, and the attitude it flies
    (a bar where it flies high drag)."""
    days = _time(ds) / 86400.0
    err = ds["phase_error_deg"].values
    high = ds["high_drag"].values > 0.5
    sats = list(range(err.shape[1]))
    fig = _new_figure(9.0, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1.0]})
    for k, color in zip(sats, _sat_colors(sats)):
        top.plot(days, err[:, k], color=color, lw=1.0, label=f"sat {k + 1}")
        bottom.fill_between(days, k + 0.6, k + 1.4, where=high[:, k], color=color, step="post", lw=0)
    top.axhline(0.0, color="0.4", lw=0.8)
    top.set_ylabel("phase error to the slot [deg]")
    bottom.set_ylabel("high drag (satellite)")
    bottom.set_xlabel("time [days]")
    bottom.set_yticks([k + 1 for k in sats])
    top.grid(True, alpha=0.3)
    top.legend(loc="upper right", fontsize=7, ncol=2)
    _title(fig, ds, "Differential-drag phasing")
    return fig
