"""On/off thrusters: vehicle data, force/torque allocation and pulse modulation.

Seed A §8 flies the formation controller on MIT SPHERES with 12 on/off cold-gas thrusters of
at most 0.1 N each, two per body axis and direction; the layout, the 1 s control cycle, the
0.2 s thrusting window and the 10 ms minimum pulse come from ``shared/reference/spheres.md``.
The vehicle is data (``satform/data/spheres.toml``), read by :func:`load_vehicle`.

Flight-software chain, one control cycle (all functions vectorized over leading axes, e.g. N
satellites ``(N, 3) -> (N, K)``):

1. :func:`allocate` — commanded body force ``F`` (N) and torque ``M`` (N·m) -> thrust per
   thruster ``0 <= f_k <= f_max,k`` (N), with ``force_matrix @ f = F``,
   ``torque_matrix @ f = M`` whenever the command is feasible.
2. :func:`on_times` — thrusts -> on-time of each thruster in the cycle (s), quantized to the
   minimum pulse.
3. :func:`pulse_force_torque` — force and torque the firing thrusters actually produce at a
   time inside the cycle (for the plant).

Allocation
----------
Let ``B = [D; R×D]`` (6, K) map thrusts to the body wrench ``w = [F; M]``.

*Exact path* (SPHERES-like layouts). The 12 SPHERES thrusters form 6 *opposing pairs*:
thrusters whose wrench columns are exact negatives, e.g. 0 (+x, +M_y) and 6 (−x, −M_y),
1 (+x, −M_y) and 7 (−x, +M_y). A pair is one bidirectional actuator of signed thrust
``u_p = f_k − f_l``. When the layout is made of 6 pairs with independent columns ``A`` (6, 6),
``u = A⁻¹ w`` is unique and the split ``f_k = max(u_p, 0)``, ``f_l = max(−u_p, 0)`` is the
unique minimum-fuel (and minimum-norm) non-negative allocation. For SPHERES, ``A⁻¹`` is the
closed form of the reference file solved per group: ``u_(0,6) = (F_x + M_y/d)/2``,
``u_(1,7) = (F_x − M_y/d)/2`` (d = 0.0965 m), and cyclically for (F_y, M_z), (F_z, M_x).
Fuel per group ``= max(|F|, |M|/d)``. Fully vectorized.

*General path* (any layout): a linear programme per command row (scipy HiGHS): minimum fuel
``Σ f_k`` subject to ``B f = w`` and ``0 <= f <= f_max``; the solution is then polished by a
least-squares solve on the thrusters not at a bound, so feasible commands are reproduced to
rounding error. This path loops over the rows in Python (a few ms each); it is meant for
layouts without the pair structure, and as an independent check of the exact path.

Saturation (infeasible commands)
--------------------------------
The command is scaled down, never clipped per thruster, so its direction is kept:

* ``saturation="uniform"`` (default): one factor ``s ∈ (0, 1]`` for the whole wrench of a
  satellite, the largest for which ``s·w`` is feasible. The directions of F and of M and their
  ratio are all preserved, so saturation injects no cross-axis coupling into the tracking loop.
* ``saturation="group"``: one factor per decoupled thruster group (a connected block of B; for
  SPHERES the three groups (F_x, M_y), (F_y, M_z), (F_z, M_x)). Each group's (force, torque)
  pair keeps its direction; for pure force commands this is the per-axis ±0.2 N saturation of
  seed A §8 (Fig. 9), but the direction of the total force vector is not kept.

When no multiple of the wrench can be made at all (a layout that lost a thruster: SPHERES
without any one of its 12 thrusters cannot push along that thruster's direction without a
torque), the general allocator gives the thrusts whose wrench is nearest to the command (least
absolute error, each row of B normalised, torque errors weighted by ``TORQUE_WEIGHT``: force
first) instead of nothing.

For SPHERES a group's feasible set is ``|F| + |M|/d <= 2 f_max``, so after either rule
``|F_axis| <= 2 f_max = 0.2 N`` per axis and direction. The part of a command outside the range
of ``B`` (a layout that cannot produce some component) is dropped first (least squares).

Pulse modulation
----------------
By default (``impulse_mode="cycle"``) a commanded thrust ``F`` is the controller's zero-order
hold: a force meant to act for the whole cycle, i.e. an impulse ``F·cycle_s``. It is delivered
inside the window by ``t_on = F·cycle_s / f_max``, clipped to the window, so the momentum change
per cycle matches the sampled-data design. The most a thruster can then deliver on average is
``f_max·window_s/cycle_s`` (0.02 N for SPHERES, 0.04 N per axis and direction); allocate with
``max_thrust_N=thrusters.max_cycle_average_thrust_N`` to saturate by scaling rather than by the
window clip. ``impulse_mode="window"`` reads ``F`` as the thrust level during the window,
``t_on = window_s·F/f_max`` (impulse ``F·window_s``), which scales the loop gain by the duty
cycle. On-times are rounded to the nearest multiple of ``min_pulse_s``: a request shorter than
half a minimum pulse is dropped, so no pulse is ever shorter than ``min_pulse_s`` and the impulse
error per thruster is at most ``½·min_pulse_s·f_max``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import Literal

import numpy as np

__all__ = [
    "ThrusterSet",
    "Vehicle",
    "load_vehicle",
    "load_thruster_set",
    "opposing_pairs",
    "wrench_groups",
    "allocate",
    "allocate_exact",
    "allocate_general",
    "on_times",
    "pulse_force_torque",
    "cycle_impulse",
]

Saturation = Literal["uniform", "group"]
_UNIT_TOL = 1e-6  # allowed | |d| − 1 | for a thruster direction in the data
_THRUSTER_KEYS = ("positions_m", "directions", "max_thrust_N", "min_pulse_s", "window_s", "cycle_s")
_VEHICLE_KEYS = ("name", "description", "mass_kg", "inertia_kg_m2", "diameter_m", "thrusters")
_OPTIONAL_KEYS = ("description", "thrusters")


# --------------------------------------------------------------------------- validation
def _array(raw: dict, key: str, prefix: str, shape: tuple) -> np.ndarray:
    """Float array ``raw[key]`` of the given shape (None = any length), finite."""
    try:
        a = np.array(raw[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{prefix}{key}: must be numbers, not {raw[key]!r}") from exc
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("K" if s is None else str(s) for s in shape) + "," * (len(shape) == 1) + ")"
        raise ValueError(f"{prefix}{key}: must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{prefix}{key}: must be finite")
    return a


def _positive(raw: dict, key: str, prefix: str, *, allow_zero: bool = False) -> float:
    """Scalar ``raw[key]`` that is > 0 (or >= 0)."""
    v = float(_array(raw, key, prefix, ()))
    if v < 0 or (v == 0 and not allow_zero):
        rule = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{prefix}{key} = {v}: must be {rule}")
    return v


def _validated_thrusters(raw: dict, prefix: str = "") -> dict:
    """Check and normalize the fields of a thruster set; messages name ``prefix + key``."""
    pos = _array(raw, "positions_m", prefix, (None, 3))
    k = pos.shape[0]
    dirs = _array(raw, "directions", prefix, (k, 3))
    norms = np.linalg.norm(dirs, axis=-1)
    for i in np.flatnonzero(np.abs(norms - 1.0) > _UNIT_TOL):
        raise ValueError(
            f"{prefix}directions[{i}] = {dirs[i].tolist()}: must be a unit vector "
            f"(|d| = {norms[i]:.6g}, allowed |d| − 1 within {_UNIT_TOL:g})"
        )
    fmax = _array(raw, "max_thrust_N", prefix, (k,) if np.ndim(raw["max_thrust_N"]) else ())
    fmax = np.full(k, fmax) if fmax.ndim == 0 else fmax
    if np.any(fmax <= 0):
        raise ValueError(f"{prefix}max_thrust_N = {fmax.tolist()}: every thrust must be > 0")
    cycle = _positive(raw, "cycle_s", prefix)
    window = _positive(raw, "window_s", prefix)
    pulse = _positive(raw, "min_pulse_s", prefix, allow_zero=True)
    if window > cycle:
        raise ValueError(
            f"{prefix}window_s = {window}: must be <= {prefix}cycle_s = {cycle} "
            "(thrusters fire inside the control cycle)"
        )
    if pulse > window:
        raise ValueError(
            f"{prefix}min_pulse_s = {pulse}: must be <= {prefix}window_s = {window} "
            "(a pulse must fit in the thrusting window)"
        )
    out = dict(positions_m=pos, directions=dirs / norms[:, None], max_thrust_N=fmax)
    for a in out.values():
        a.setflags(write=False)
    return out | dict(min_pulse_s=pulse, window_s=window, cycle_s=cycle)


# --------------------------------------------------------------------------- data classes
@dataclass(frozen=True, eq=False)
class ThrusterSet:
    """Layout and timing of a vehicle's on/off thrusters (body frame, SI units).

    Parameters
    ----------
    positions_m : array_like, (K, 3)
        Thruster positions relative to the centre of mass, body axes, m.
    directions : array_like, (K, 3)
        Unit direction of the force each thruster exerts on the vehicle, body axes.
    max_thrust_N : float or array_like, (K,)
        Thrust of a firing thruster, N (> 0).
    min_pulse_s : float
        Minimum pulse; on-times are multiples of it (0 disables quantization), s.
    window_s : float
        Thrusting window at the start of each control cycle (``<= cycle_s``), s.
    cycle_s : float
        Control cycle, s.

    Raises
    ------
    ValueError
        Naming the field and the rule it breaks (unit directions, positive thrust,
        ``window_s <= cycle_s``, ``min_pulse_s <= window_s``, shapes).
    """

    positions_m: np.ndarray
    directions: np.ndarray
    max_thrust_N: np.ndarray
    min_pulse_s: float
    window_s: float
    cycle_s: float

    def __post_init__(self) -> None:
        raw = {key: getattr(self, key) for key in _THRUSTER_KEYS}
        for key, value in _validated_thrusters(raw).items():
            object.__setattr__(self, key, value)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters K."""
        return self.positions_m.shape[0]

    @property
    def force_matrix(self) -> np.ndarray:
        """(3, K): body force (N) per unit thrust, ``F = force_matrix @ f``."""
        return self.directions.T

    @cached_property
    def torque_matrix(self) -> np.ndarray:
        """(3, K): body torque (N·m) per unit thrust, columns ``r_k × d_k`` (read-only: kept, as
        the plant asks for it at every derivative)."""
        m = np.cross(self.positions_m, self.directions).T
        m.setflags(write=False)
        return m

    @property
    def wrench_matrix(self) -> np.ndarray:
        """(6, K): ``[force_matrix; torque_matrix]``, the map thrusts -> ``[F; M]``."""
        return np.vstack([self.force_matrix, self.torque_matrix])

    @property
    def max_cycle_average_thrust_N(self) -> np.ndarray:
        """(K,): largest cycle-average thrust, ``f_max·window_s/cycle_s`` (N)."""
        return self.max_thrust_N * (self.window_s / self.cycle_s)

    @property
    def is_paired(self) -> bool:
        """True when the layout is SPHERES-like (6 independent opposing pairs): exact path."""
        return self._pair_structure is not None

    @cached_property
    def _pair_structure(self) -> _PairStructure | None:
        return _make_pair_structure(self)


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A satellite model read from data: rigid body plus thrusters.

    Attributes
    ----------
    name, description : str
    mass_kg : float
    inertia_kg_m2 : ndarray, (3, 3)
        Symmetric, positive-definite inertia tensor about the centre of mass, body axes.
    diameter_m : float
        Envelope diameter (collision margins, plots).
    thrusters : ThrusterSet or None
        None for a vehicle file without a ``[thrusters]`` table.
    """

    name: str
    description: str
    mass_kg: float
    inertia_kg_m2: np.ndarray
    diameter_m: float
    thrusters: ThrusterSet | None


# --------------------------------------------------------------------------- loading
def _resolve(name_or_path: str | PathLike) -> tuple[str, str]:
    """(source label, TOML text) of a packaged vehicle name or a file path."""
    text_path = str(name_or_path)
    if isinstance(name_or_path, PathLike) or text_path.endswith(".toml") or "/" in text_path:
        path = Path(name_or_path)
        if not path.is_file():
            raise ValueError(f"vehicle file {text_path!r} not found")
        return str(path), path.read_text(encoding="utf-8")
    data = resources.files("satform").joinpath("data")
    entry = data.joinpath(f"{text_path}.toml")
    if not entry.is_file():
        known = sorted(p.name[:-5] for p in data.iterdir() if p.name.endswith(".toml"))
        raise ValueError(f"unknown vehicle {text_path!r} (built-in: {', '.join(known)})")
    return f"{text_path}.toml", entry.read_text(encoding="utf-8")


def _check_keys(table: dict, allowed: tuple, prefix: str) -> None:
    """Reject unknown and missing keys of one TOML table."""
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ValueError(f"unknown key {prefix}{unknown[0]} (allowed: {', '.join(allowed)})")
    for key in allowed:
        if key not in table and key not in _OPTIONAL_KEYS:
            raise ValueError(f"{prefix}{key}: missing (required)")


def _thruster_set(table: object) -> ThrusterSet:
    if not isinstance(table, dict):
        raise ValueError("thrusters: must be a table")
    _check_keys(table, _THRUSTER_KEYS, "thrusters.")
    return ThrusterSet(**_validated_thrusters(table, "thrusters."))


def _inertia(table: dict) -> np.ndarray:
    J = _array(table, "inertia_kg_m2", "", (3, 3))
    if not np.allclose(J, J.T, rtol=0, atol=1e-12 * np.abs(J).max()):
        raise ValueError("inertia_kg_m2: must be symmetric")
    if np.linalg.eigvalsh(J).min() <= 0:
        raise ValueError("inertia_kg_m2: must be positive definite")
    J.setflags(write=False)
    return J


def load_vehicle(name_or_path: str | PathLike) -> Vehicle:
    """Read a vehicle TOML (a built-in name such as ``"spheres"``, or a file path).

    Parameters
    ----------
    name_or_path : str or path-like
        Name of a file in ``satform/data`` without ``.toml``, or a path to a TOML file.

    Returns
    -------
    Vehicle

    Raises
    ------
    ValueError
        Unknown name, unreadable TOML, or a key that breaks a rule; the message starts with
        the source and names the key (e.g. ``thrusters.window_s``).
    """
    source, text = _resolve(name_or_path)
    try:
        table = tomllib.loads(text)
        _check_keys(table, _VEHICLE_KEYS, "")
        return Vehicle(
            name=str(table["name"]),
            description=str(table.get("description", "")),
            mass_kg=_positive(table, "mass_kg", ""),
            inertia_kg_m2=_inertia(table),
            diameter_m=_positive(table, "diameter_m", ""),
            thrusters=_thruster_set(table["thrusters"]) if "thrusters" in table else None,
        )
    except ValueError as exc:  # tomllib.TOMLDecodeError is a ValueError too
        raise ValueError(f"{source}: {exc}") from exc


def load_thruster_set(name_or_path: str | PathLike) -> ThrusterSet:
    """The thrusters of a vehicle file.

    Parameters
    ----------
    name_or_path : str or path-like
        As for :func:`load_vehicle`.

    Returns
    -------
    ThrusterSet
    """
    vehicle = load_vehicle(name_or_path)
    if vehicle.thrusters is None:
        raise ValueError(f"vehicle {str(name_or_path)!r} has no [thrusters] table")
    return vehicle.thrusters


# --------------------------------------------------------------------------- structure
def opposing_pairs(thrusters: ThrusterSet, *, rtol: float = 1e-9) -> np.ndarray | None:
    """Pair every thruster with one whose wrench column is its exact negative.

    Parameters
    ----------
    thrusters : ThrusterSet
    rtol : float
        Tolerance relative to the largest entry of the wrench matrix.

    Returns
    -------
    ndarray of int, (K/2, 2) or None
        Rows ``(k, l)`` with ``B[:, l] = −B[:, k]``; None if some thruster has no partner.
    """
    B = thrusters.wrench_matrix
    tol = rtol * np.abs(B).max()
    free = list(range(B.shape[1]))
    pairs = []
    while free:
        k = free.pop(0)
        match = [l for l in free if np.all(np.abs(B[:, l] + B[:, k]) <= tol)]
        if not match:
            return None
        free.remove(match[0])
        pairs.append((k, match[0]))
    return np.array(pairs, dtype=int)


def wrench_groups(thrusters: ThrusterSet) -> list[tuple[np.ndarray, np.ndarray]]:
    """Decoupled blocks of the wrench matrix (connected components rows <-> thrusters).

    Returns
    -------
    list of (rows, thruster_indices)
        ``rows`` index ``[F_x, F_y, F_z, M_x, M_y, M_z]``. For SPHERES:
        ``([0, 4], [0, 1, 6, 7])``, ``([1, 5], [2, 3, 8, 9])``, ``([2, 3], [4, 5, 10, 11])``.
        Wrench components no thruster reaches belong to no group.
    """
    B = thrusters.wrench_matrix
    links = np.abs(B) > 1e-12 * np.abs(B).max()
    n = 6 + B.shape[1]
    adj = np.zeros((n, n), dtype=bool)
    adj[:6, 6:] = links
    from scipy.sparse.csgraph import connected_components
    _, label = connected_components(adj, directed=False)
    groups = []
    for g in np.unique(label[6:]):
        groups.append((np.flatnonzero(label[:6] == g), np.flatnonzero(label[6:] == g)))
    return groups


@dataclass(frozen=True, eq=False)
class _PairStructure:
    pairs: np.ndarray  # (6, 2) thruster indices (k pushes +column, l pushes −column)
    inverse: np.ndarray  # (6, 6) maps wrench -> signed pair thrust u
    group: np.ndarray  # (6,) wrench-group label of each pair


def _make_pair_structure(thrusters: ThrusterSet) -> _PairStructure | None:
    pairs = opposing_pairs(thrusters)
    if pairs is None or len(pairs) != 6:
        return None
    A = thrusters.wrench_matrix[:, pairs[:, 0]]
    if np.linalg.cond(A) > 1e8:
        return None
    label = np.empty(thrusters.n_thrusters, dtype=int)
    for g, (_, idx) in enumerate(wrench_groups(thrusters)):
        label[idx] = g
    return _PairStructure(pairs, np.linalg.inv(A), label[pairs[:, 0]])


# --------------------------------------------------------------------------- allocation
def _wrench(force_N: np.ndarray, torque_Nm: np.ndarray) -> np.ndarray:
    F, M = np.broadcast_arrays(np.asarray(force_N, float), np.asarray(torque_Nm, float))
    if F.shape[-1:] != (3,):
        raise ValueError(f"force and torque must have shape (..., 3), got {F.shape}")
    return np.concatenate([F, M], axis=-1)


def _bounds(thrusters: ThrusterSet, max_thrust_N: float | np.ndarray | None) -> np.ndarray:
    if max_thrust_N is None:
        return thrusters.max_thrust_N
    fmax = np.broadcast_to(np.asarray(max_thrust_N, dtype=float), (thrusters.n_thrusters,))
    if np.any(fmax <= 0):
        raise ValueError(f"max_thrust_N = {fmax.tolist()}: every bound must be > 0")
    return fmax


def _check_saturation(saturation: str) -> None:
    if saturation not in ("uniform", "group"):
        raise ValueError(f"saturation = {saturation!r}: must be 'uniform' or 'group'")


def _pair_scale(ratio: np.ndarray, group: np.ndarray, saturation: Saturation) -> np.ndarray:
    """Per-pair factor (..., 6) that brings every ``ratio = |u|/cap`` to <= 1."""
    if saturation == "uniform":
        return np.broadcast_to(1.0 / np.maximum(1.0, ratio.max(axis=-1, keepdims=True)), ratio.shape)
    scale = np.ones_like(ratio)
    for g in np.unique(group):
        sel = group == g
        scale[..., sel] = 1.0 / np.maximum(1.0, ratio[..., sel].max(axis=-1, keepdims=True))
    return scale


def allocate_exact(
    force_N: np.ndarray,
    torque_Nm: np.ndarray,
    thrusters: ThrusterSet,
    *,
    saturation: Saturation = "uniform",
    max_thrust_N: float | np.ndarray | None = None,
) -> np.ndarray:
    """Closed-form minimum-fuel allocation for layouts of 6 opposing pairs (SPHERES).

    Parameters
    ----------
    force_N : array_like, (..., 3)
        Commanded force, body axes, N.
    torque_Nm : array_like, (..., 3)
        Commanded torque about the centre of mass, body axes, N·m.
    thrusters : ThrusterSet
        Must satisfy ``thrusters.is_paired``.
    saturation : {"uniform", "group"}
        Scaling rule for infeasible commands (module docstring).
    max_thrust_N : float or array_like (K,), optional
        Bound used instead of ``thrusters.max_thrust_N`` (e.g. the cycle average), N.

    Returns
    -------
    ndarray, (..., K)
        Thrust per thruster in ``[0, bound]``, N.
    """
    _check_saturation(saturation)
    st = thrusters._pair_structure
    if st is None:
        raise ValueError("thruster layout is not 6 independent opposing pairs: use allocate_general")
    fmax = _bounds(thrusters, max_thrust_N)
    k, l = st.pairs[:, 0], st.pairs[:, 1]
    u = _wrench(force_N, torque_Nm) @ st.inverse.T  # signed pair thrusts (..., 6)
    cap = np.where(u >= 0, fmax[k], fmax[l])
    u = u * _pair_scale(np.abs(u) / cap, st.group, saturation)
    f = np.zeros(u.shape[:-1] + (thrusters.n_thrusters,))
    f[..., k] = np.minimum(np.maximum(u, 0.0), fmax[k])
    f[..., l] = np.minimum(np.maximum(-u, 0.0), fmax[l])
    return f


def _lp(B: np.ndarray, w: np.ndarray, scaled: bool) -> np.ndarray | None:
    """Minimum fuel ``Σf`` with ``B f = w`` (scaled=False) or max ``s`` with ``B f = s w``."""
    K = B.shape[1]
    if scaled:
        c = np.r_[np.zeros(K), -1.0]
        A_eq, bounds = np.hstack([B, -w[:, None]]), [(0, 1)] * K + [(0, 1)]
    else:
        c, A_eq, bounds = np.ones(K), B, [(0, 1)] * K
    b_eq = np.zeros(len(w)) if scaled else w
    from scipy.optimize import linprog
    res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    return res.x if res.status == 0 else None


def _polish(B: np.ndarray, w: np.ndarray, x: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Re-solve the thrusters strictly inside their bounds so that ``B x = w`` to rounding."""
    x = np.clip(x, 0.0, 1.0)
    free = (x > tol) & (x < 1 - tol)
    fixed = np.where(x >= 1 - tol, 1.0, 0.0) * ~free
    if free.any():
        sol, *_ = np.linalg.lstsq(B[:, free], w - B @ fixed, rcond=None)
        if np.all((sol > -tol) & (sol < 1 + tol)):
            x = fixed.copy()
            x[free] = np.clip(sol, 0.0, 1.0)
    return x


def _allocate_row(B: np.ndarray, w: np.ndarray, fmax: np.ndarray) -> np.ndarray:
    """One command row: scaled, min-fuel LP in units of f_max, then polished."""
    Bs = B * fmax  # thrust in units of f_max: 0 <= x <= 1
    norm = np.abs(Bs).max(axis=1)
    live = norm > 0.0  # a wrench component no thruster makes (nozzles through the centre of mass: no torque)
    Bs, w = Bs[live] / norm[live, None], w[live] / norm[live]
    w = Bs @ np.linalg.lstsq(Bs, w, rcond=None)[0]  # drop what B cannot produce
    if np.abs(w).max(initial=0.0) < 1e-15:
        return np.zeros_like(fmax)
    x = _lp(Bs, w, scaled=False)
    if x is None:  # infeasible: largest feasible s, then minimum fuel at that s
        s = _lp(Bs, w, scaled=True)[-1]
        if s < NO_SCALE:  # no multiple of w can be made (a layout that lost a thruster): the nearest wrench
            return _lp_nearest(Bs, w) * fmax
        s *= 1 - 1e-9
        w = s * w
        x = _lp(Bs, w, scaled=False)
        if x is None:
            x = _lp(Bs, w / (1 - 1e-9), scaled=True)[:-1]
    return _polish(Bs, w, x) * fmax


#: below this scale factor a command's direction counts as out of reach of the layout
NO_SCALE = 1e-6


#: in the nearest-wrench fallback a torque error weighs this fraction of a force error (per
#: normalised row): the position (and the collision avoidance in the force) comes first and the
#: attitude gives way — spheres-thruster-fault: SPHERE 2 ends 5 mm from its place (spinning at 0.88 rad/s
#: about body x: every net −z body force of its short group comes with an x torque), where
#: keeping the attitude first (weight 10) left it drifting off at 0.04 m/s (weight 1: 12 m off)
TORQUE_WEIGHT = 0.1


def _lp_nearest(B: np.ndarray, w: np.ndarray) -> np.ndarray:
    """min ``Σ c_i |B x − w|_i`` (then fuel) over 0 ≤ x ≤ 1, c = 1 on force rows and
    :data:`TORQUE_WEIGHT` on torque rows: for a command whose direction the layout cannot
    produce at all (each row of B already normalised to its largest entry)."""
    from scipy.optimize import linprog
    m, K = B.shape
    weight = np.where(np.arange(m) < 3, 1.0, TORQUE_WEIGHT) if m == 6 else np.ones(m)
    c = np.r_[1e-6 * np.ones(K), weight, weight]  # fuel only breaks ties
    A_eq = np.hstack([B, -np.eye(m), np.eye(m)])  # B x − e⁺ + e⁻ = w
    res = linprog(c, A_eq=A_eq, b_eq=w, bounds=[(0, 1)] * K + [(0, None)] * (2 * m), method="highs")
    return res.x[:K] if res.status == 0 else np.zeros(K)


def allocate_general(
    force_N: np.ndarray,
    torque_Nm: np.ndarray,
    thrusters: ThrusterSet,
    *,
    saturation: Saturation = "uniform",
    max_thrust_N: float | np.ndarray | None = None,
) -> np.ndarray:
    """Minimum-fuel allocation for any layout by linear programming (one row at a time).

    Each row of the command is solved separately (``scipy.optimize.linprog``, HiGHS) — a
    Python loop over the leading axes, a few ms per row; for ``saturation="group"`` one LP per
    wrench group. Feasible: min ``Σf`` with ``B f = w``. Infeasible: the largest ``s`` with
    ``B f = s·w`` feasible, then min fuel at that ``s``. Thrusters strictly inside their bounds
    are then re-solved by least squares, so feasible commands are met to rounding error.

    Parameters
    ----------
    force_N : array_like, (..., 3)
        Commanded force, body axes, N.
    torque_Nm : array_like, (..., 3)
        Commanded torque about the centre of mass, body axes, N·m.
    thrusters : ThrusterSet
        Any layout.
    saturation : {"uniform", "group"}
        Scaling rule for infeasible commands (module docstring).
    max_thrust_N : float or array_like (K,), optional
        Bound used instead of ``thrusters.max_thrust_N``, N.

    Returns
    -------
    ndarray, (..., K)
        Thrust per thruster in ``[0, bound]``, N.
    """
    _check_saturation(saturation)
    fmax = _bounds(thrusters, max_thrust_N)
    B = thrusters.wrench_matrix
    w = _wrench(force_N, torque_Nm)
    blocks = wrench_groups(thrusters) if saturation == "group" else [(np.arange(6), np.arange(B.shape[1]))]
    flat = w.reshape(-1, 6)
    f = np.zeros((flat.shape[0], thrusters.n_thrusters))
    for i, row in enumerate(flat):
        for rows, idx in blocks:
            f[i, idx] = _allocate_row(B[np.ix_(rows, idx)], row[rows], fmax[idx])
    return f.reshape(w.shape[:-1] + (thrusters.n_thrusters,))


def allocate(
    force_N: np.ndarray,
    torque_Nm: np.ndarray,
    thrusters: ThrusterSet,
    *,
    method: Literal["auto", "exact", "general"] = "auto",
    saturation: Saturation = "uniform",
    max_thrust_N: float | np.ndarray | None = None,
) -> np.ndarray:
    """Thrust per thruster for a commanded body force and torque (seed A §8).

    Parameters
    ----------
    force_N : array_like, (..., 3)
        Commanded force, body axes, N (e.g. ``(N, 3)`` for N satellites).
    torque_Nm : array_like, (..., 3)
        Commanded torque about the centre of mass, body axes, N·m.
    thrusters : ThrusterSet
    method : {"auto", "exact", "general"}
        ``"auto"``: :func:`allocate_exact` when ``thrusters.is_paired`` (SPHERES), else
        :func:`allocate_general`.
    saturation : {"uniform", "group"}
        Scaling rule for infeasible commands (module docstring).
    max_thrust_N : float or array_like (K,), optional
        Bound used instead of ``thrusters.max_thrust_N``, N; pass
        ``thrusters.max_cycle_average_thrust_N`` with the default pulse modulation.

    Returns
    -------
    ndarray, (..., K)
        Thrust per thruster in ``[0, bound]``, N.
    """
    if method not in ("auto", "exact", "general"):
        raise ValueError(f"method = {method!r}: must be 'auto', 'exact' or 'general'")
    exact = method == "exact" or (method == "auto" and thrusters.is_paired)
    fn = allocate_exact if exact else allocate_general
    return fn(force_N, torque_Nm, thrusters, saturation=saturation, max_thrust_N=max_thrust_N)


# --------------------------------------------------------------------------- pulses
def on_times(
    thrust_N: np.ndarray,
    thrusters: ThrusterSet,
    *,
    impulse_mode: Literal["cycle", "window"] = "cycle",
    quantize: bool = True,
) -> np.ndarray:
    """On-time of each thruster in one control cycle (s), from its commanded thrust.

    Parameters
    ----------
    thrust_N : array_like, (..., K)
        Commanded thrust per thruster, N (negative values count as 0).
    thrusters : ThrusterSet
    impulse_mode : {"cycle", "window"}
        ``"cycle"`` (default): the thrust is held over the whole cycle, impulse
        ``F·cycle_s``, ``t_on = F·cycle_s/f_max``. ``"window"``: the thrust acts during the
        window, ``t_on = F·window_s/f_max``. See the module docstring.
    quantize : bool
        Round to the nearest multiple of ``min_pulse_s`` (default); False keeps exact times.

    Returns
    -------
    ndarray, (..., K)
        On-times in ``[0, window_s]``, s, counted from the start of the window.
    """
    f = np.maximum(np.asarray(thrust_N, dtype=float), 0.0)
    if f.shape[-1:] != (thrusters.n_thrusters,):
        raise ValueError(f"thrust must have shape (..., {thrusters.n_thrusters}), got {f.shape}")
    if impulse_mode not in ("cycle", "window"):
        raise ValueError(f"impulse_mode = {impulse_mode!r}: must be 'cycle' or 'window'")
    hold = thrusters.cycle_s if impulse_mode == "cycle" else thrusters.window_s
    t = np.minimum(f * (hold / thrusters.max_thrust_N), thrusters.window_s)
    pulse = thrusters.min_pulse_s
    if quantize and pulse > 0:
        n_max = np.floor(thrusters.window_s / pulse + 1e-9)
        t = np.minimum(np.rint(t / pulse), n_max) * pulse
    return t


def pulse_force_torque(
    on_times_s: np.ndarray, t_in_cycle_s: float | np.ndarray, thrusters: ThrusterSet
) -> tuple[np.ndarray, np.ndarray]:
    """Body force and torque the thrusters produce at a time inside the cycle.

    Thruster k fires at full thrust while ``0 <= t_in_cycle_s < on_times_s[..., k]``; all
    start together at the start of the window (t = 0). Torque is ``Σ r_k × F_k``.

    Parameters
    ----------
    on_times_s : array_like, (..., K)
        On-times of the current cycle, s.
    t_in_cycle_s : float or array_like, broadcastable to (...)
        Time since the start of the cycle, s.
    thrusters : ThrusterSet

    Returns
    -------
    force_N : ndarray, (..., 3)
        Body axes, N.
    torque_Nm : ndarray, (..., 3)
        About the centre of mass, body axes, N·m.
    """
    t_on = np.asarray(on_times_s, dtype=float)
    t = np.asarray(t_in_cycle_s, dtype=float)[..., None]
    thrust = np.where((t >= 0) & (t < t_on), thrusters.max_thrust_N, 0.0)
    return thrust @ thrusters.force_matrix.T, thrust @ thrusters.torque_matrix.T


def cycle_impulse(on_times_s: np.ndarray, thrusters: ThrusterSet) -> tuple[np.ndarray, np.ndarray]:
    """Impulse and angular impulse that the on-times deliver over one cycle.

    Parameters
    ----------
    on_times_s : array_like, (..., K)
        On-times of the cycle, s.
    thrusters : ThrusterSet

    Returns
    -------
    impulse_Ns : ndarray, (..., 3)
        Body axes, N·s; divide by ``cycle_s`` for the cycle-average force.
    angular_impulse_Nms : ndarray, (..., 3)
        About the centre of mass, body axes, N·m·s.
    """
    impulse = np.asarray(on_times_s, dtype=float) * thrusters.max_thrust_N
    return impulse @ thrusters.force_matrix.T, impulse @ thrusters.torque_matrix.T
