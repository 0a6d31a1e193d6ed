"""Summary metrics (DESIGN A.4), computed from the recorded true states."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .attitude import quat_angle, quat_error
from .control.collision import pairwise_min_distance

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["common_metrics", "pairwise_min_distance", "delta_v", "final_errors", "max_abs_per_axis",
           "position_settling_time", "POSITION_SETTLING_M"]


def delta_v(time: np.ndarray, force: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Per satellite ∫|f|/m dt (m/s) by the trapezoidal rule on the recorded samples."""
    accel = np.linalg.norm(force, axis=-1) / mass[None, :]
    return np.trapezoid(accel, time, axis=0) if len(time) > 1 else np.zeros(force.shape[1])


def max_abs_per_axis(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if values.size else 0.0


#: ``position_settling_time_s``: every satellite within this distance of its target from then on (m)
POSITION_SETTLING_M = 0.02


def position_settling_time(time: np.ndarray, position: np.ndarray, target: np.ndarray,
                           threshold_m: float = POSITION_SETTLING_M) -> float | None:
    """The first recorded time from which every satellite stays within ``threshold_m`` of its
    target (s); None when the last record is still outside. ``position`` (T, N, 3), ``target`` (N, 3)."""
    outside = np.linalg.norm(position - target[None], axis=-1).max(axis=-1) > threshold_m
    if outside[-1]:
        return None
    last_out = np.flatnonzero(outside)
    return float(time[last_out[-1] + 1]) if last_out.size else float(time[0])


def final_errors(ds: xr.Dataset) -> dict:
    """``final_position_error_m``, ``final_attitude_error_rad`` and ``position_settling_time_s``
    (every satellite within :data:`POSITION_SETTLING_M` of its target from then on) against the targets."""
    out = {"final_position_error_m": None, "final_attitude_error_rad": None, "position_settling_time_s": None}
    if "target_position" in ds:
        err = np.linalg.norm(ds.position.values[-1] - ds.target_position.values, axis=-1)
        out["final_position_error_m"] = float(err.max())
        out["position_settling_time_s"] = position_settling_time(ds.time.values, ds.position.values,
                                                                 ds.target_position.values)
    if "target_attitude" in ds and "attitude" in ds:
        ang = quat_angle(quat_error(ds.attitude.values[-1], ds.target_attitude.values))
        out["final_attitude_error_rad"] = float(ang.max())
    return out


# DESIGN A.4: every metric is present in the summary, null where it does not apply; the
# attitude ones are filled in by the attitude guidance and seed B's controllers.
ATTITUDE_SYNC_METRICS = ("settling_time_s", "final_tracking_error_mrp", "tracking_error_norm_final",
                         "uub_bound", "sync_error_norm_final", "sync_uub_bound")


def common_metrics(ds: xr.Dataset) -> dict:
    """Metrics that apply to every scenario (plus the A.4 keys that do not apply, as None)."""
    t = ds.time.values
    dist, pair = pairwise_min_distance(ds.position.values)  # inf and (−1, −1) when N < 2
    m = final_errors(ds)
    if not np.any(np.isfinite(dist)):
        m.update(min_pairwise_distance_m=None, min_pair=None, min_pair_time_s=None)
    else:
        k = int(np.argmin(dist))
        m.update(min_pairwise_distance_m=float(dist[k]), min_pair=[int(pair[k, 0]) + 1, int(pair[k, 1]) + 1],
                 min_pair_time_s=float(t[k]))
    # a scenario may record fewer variables ([recording] variables): what is absent gives None
    force = ds["body_force"] if "body_force" in ds else ds.get("force")
    m["max_force_per_axis_N"] = max_abs_per_axis(force.values) if force is not None else None
    m["max_torque_per_axis_Nm"] = max_abs_per_axis(ds.torque.values) if "torque" in ds else None
    m["delta_v_m_s"] = None
    if "mass" in ds and "force" in ds:
        m["delta_v_m_s"] = [float(x) for x in delta_v(t, ds.force.values, ds.mass.values)]
    m.update({k: None for k in ATTITUDE_SYNC_METRICS})
    return m
