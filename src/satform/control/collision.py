"""Collision-avoidance (CA) forces between satellites (seed A §7, eqs. 42–48).

For every ordered pair (i, j), j ≠ i, satellite i receives a force along the line of sight

    u_LOS = (s_i − s_j) / |s_i − s_j|                      (seed A eq. 43, pushes i away from j)
    f_CA  = |f_CA| u_LOS                                   (seed A eq. 44)

with one of the magnitudes

    |f_CA| = K_CA v_rel / (s_rel − D_margin)               (seed A eqs. 47–48, adopted)
    |f_CA| = K_CA / s_rel + C_CA v_rel                     (seed A eq. 42, first proposal)

where s_rel = |s_i − s_j| and v_rel is either the relative speed |v_i − v_j| (paper-literal) or
the closing speed max(0, −(s_i − s_j)·(v_i − v_j)/s_rel) (no push while separating). The
force on i is the sum over j ≠ i. The "rotated" variant (seed A eqs. 45–46) expresses that sum
in the body frame of i, rotates it by ``R = R_1(90°) R_2(90°)`` and returns it to the reference
frame:

    f_RCA,O = R_BO R R_BOᵀ f_CA,O.

Because R is linear and the attitude belongs to satellite i, rotating the sum equals rotating
each pair term; this module rotates the per-satellite sum (one 3×3 product per satellite).

A satellite that cannot be relied on to manoeuvre (its flight software has declared an actuator
failure, ``degraded``) is avoided by its partners: a healthy satellite paired with it applies
twice its pair force, the whole of the avoidance the reciprocal law splits between the two. This
is satform's, not the paper's.

Bounded near contact
--------------------
Each pair magnitude is capped at ``max_force_N``; a pair with s_rel ≤ D_margin gets exactly the
cap, still along u_LOS (away from the other satellite), so the force never changes sign or
becomes NaN when s_rel crosses D_margin. Such pairs are counted in ``n_inside_margin`` so the
engine can report the event. Coincident centres (s_rel < 1e-9 m) use a deterministic fallback
direction ±x̂ of the reference frame (satellite with the larger index pushed along +x̂), which
keeps the pair forces equal and opposite.

Pair search
-----------
Without an activation radius every pair interacts: the dense path evaluates all pairs in blocks
of rows (vectorized, memory bounded). With ``activation_radius_m`` set, pairs farther apart than
the radius contribute nothing; for many satellites the pairs are then found with
``scipy.spatial.cKDTree.query_pairs`` per batch element and accumulated with ``np.bincount``
(cost ~ N log N + number of close pairs). The radius is a modelling choice, not part of the
paper: the eq. 47 force decays only like v_rel/s, so cutting it off changes the dynamics of
far-apart, fast-moving pairs. Both paths give the same result for the same radius.

Caveats (measured while writing this module)
--------------------------------------------
* ``R_1(90°) R_2(90°)`` is the cyclic permutation (x, y, z) ↦ (z, x, y), a 120° rotation
  about the body diagonal n = (1, 1, 1)/√3. An approach along ±n is not deflected at all (the
  rotated force equals the LOS force and a head-on pair stalls as with the LOS force); along a
  LOS u the rotated force has the LOS component u·Ru = −½ + (3/2)(u·n)², negative (toward the
  other satellite) for directions more than 54.7° from n. Head-on along a body axis it is
  purely lateral.
* With ``speed="relative"`` a separating pair is pushed apart as hard as an approaching one, a
  positive feedback that can throw satellites past their starting points; ``"closing"`` avoids it.
* For small v_rel the magnitude jumps from K_CA v_rel/(s_rel − D_margin) to the cap when s_rel
  reaches D_margin: discontinuous, but always repulsive along u_LOS.

Frames and units: positions (m) and velocities (m/s) in the reference frame O, attitudes
``att(B_i/O)`` as scalar-last quaternions (DESIGN A.1), forces in N in the reference frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from satform.attitude import quat_to_matrix, rotation_about_axis

__all__ = [
    "CollisionAvoidance",
    "CollisionForces",
    "collision_forces",
    "default_ca_rotation",
    "pairwise_min_distance",
]

_VARIANTS = ("rotated", "los", "eq42")
_SPEEDS = ("relative", "closing")
_METHODS = ("auto", "dense", "kdtree", "grid")
#: Centres closer than this (m) are treated as coincident (fallback direction).
COINCIDENT_M = 1e-9
#: Above this many satellites ``method="auto"`` uses the grid of cells (when a radius is set).
DENSE_MAX_N = 64
#: Target number of pair elements per dense block (bounds memory to a few tens of MB).
_BLOCK_ELEMENTS = 1_000_000
_FALLBACK_DIRECTION = np.array([1.0, 0.0, 0.0])


def default_ca_rotation() -> np.ndarray:
    """``R = R_1(90°) R_2(90°)`` of seed A eq. 46, an active rotation in body axes (3, 3)."""
    return rotation_about_axis(1, np.pi / 2) @ rotation_about_axis(2, np.pi / 2)


def _as_tuple_matrix(m: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in np.asarray(m, dtype=float))


def _require(ok: bool, name: str, why: str, value: object) -> None:
    if not ok:
        raise ValueError(f"CollisionAvoidance.{name} {why}, got {value!r}")


def _finite_number(x: object) -> bool:
    number = isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool)
    return number and bool(np.isfinite(x))


@dataclass(frozen=True)
class CollisionAvoidance:
    """Parameters of the collision-avoidance force (seed A §7).

    Parameters
    ----------
    gain : float
        K_CA ≥ 0. For eqs. 47–48 in N·s (force = K_CA · speed / distance); for eq. 42 in N·m
        (the K_CA / s_rel term).
    d_margin_m : float
        D_margin ≥ 0 (m), a little more than twice the circumscribed radius.
    variant : {"rotated", "los", "eq42"}
        "rotated": eq. 47/48 magnitude, force rotated in the body frame (eqs. 45–46);
        "los": eq. 47/48 magnitude along the line of sight (eq. 44);
        "eq42": the first proposal K_CA/s_rel + C_CA v_rel along the line of sight.
    speed : {"relative", "closing"}
        v_rel = |v_i − v_j| (paper) or the closing speed, zero while the pair separates.
    activation_radius_m : float or None
        Pairs farther apart than this (m) contribute nothing; must exceed ``d_margin_m``.
        None: every pair interacts.
    c_ca : float
        C_CA ≥ 0 (N·s/m), the speed term of eq. 42; unused by the other variants.
    max_force_N : float
        Cap (N, > 0) on each pair's magnitude; the magnitude used for s_rel ≤ D_margin.
    rotation : array_like (3, 3)
        Proper rotation R applied in the body frame by the "rotated" variant; default
        ``R_1(90°) R_2(90°)``. Stored as a tuple (hashable); see :attr:`rotation_matrix`.
    """

    gain: float
    d_margin_m: float
    variant: str = "rotated"
    speed: str = "relative"
    activation_radius_m: float | None = None
    c_ca: float = 0.0
    max_force_N: float = 1.0
    rotation: tuple[tuple[float, ...], ...] = field(
        default_factory=lambda: _as_tuple_matrix(default_ca_rotation())
    )

    def __post_init__(self) -> None:
        self._check_number("gain", 0.0, strict=False, unit="")
        self._check_number("d_margin_m", 0.0, strict=False, unit=" (m)")
        self._check_number("c_ca", 0.0, strict=False, unit="")
        self._check_number("max_force_N", 0.0, strict=True, unit=" (N)")
        _require(self.variant in _VARIANTS, "variant", f"must be one of {_VARIANTS}", self.variant)
        _require(self.speed in _SPEEDS, "speed", f"must be one of {_SPEEDS}", self.speed)
        if self.activation_radius_m is not None:
            radius_unit = " = d_margin_m (m), or None"
            lower = self.d_margin_m
            self._check_number("activation_radius_m", lower, strict=True, unit=radius_unit)
        object.__setattr__(self, "rotation", _validated_rotation(self.rotation))

    def _check_number(self, name: str, lower: float, *, strict: bool, unit: str) -> None:
        x = getattr(self, name)
        ok = _finite_number(x) and (x > lower if strict else x >= lower)
        bound = f"{'>' if strict else '≥'} {lower:g}"
        _require(ok, name, f"must be a finite number {bound}{unit}", x)

    @property
    def rotation_matrix(self) -> np.ndarray:
        """The body-frame rotation R (3, 3) as an array."""
        return np.array(self.rotation, dtype=float)


def _validated_rotation(m: object) -> tuple[tuple[float, ...], ...]:
    try:
        arr = np.asarray(m, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    ok = arr.shape == (3, 3) and bool(np.all(np.isfinite(arr)))
    ok = ok and np.allclose(arr @ arr.T, np.eye(3), atol=1e-9) and np.linalg.det(arr) > 0
    _require(ok, "rotation", "must be a proper 3×3 rotation matrix (orthonormal, det +1)", m)
    return _as_tuple_matrix(arr)


class CollisionForces(NamedTuple):
    """Output of :func:`collision_forces`.

    Attributes
    ----------
    force : ndarray (..., N, 3)
        Total CA force on each satellite (N), reference frame (rotated for "rotated").
    min_distance : ndarray (...)
        Smallest centre distance over all pairs (m); inf for N < 2.
    min_pair : ndarray (..., 2) of int
        The pair (i, j), i < j, 0-based, that attains ``min_distance``; (−1, −1) for N < 2.
    n_inside_margin : ndarray (...) of int
        Number of unordered pairs with s_rel ≤ D_margin (their force was set to the cap).
    """

    force: np.ndarray
    min_distance: np.ndarray
    min_pair: np.ndarray
    n_inside_margin: np.ndarray


# --------------------------------------------------------------------------- pair physics
def _pair_speed(d: np.ndarray, dist: np.ndarray, dv: np.ndarray, speed: str) -> np.ndarray:
    """v_rel of pairs: |dv| or the closing speed max(0, −d·dv/s_rel) (m/s), shape of ``dist``."""
    if speed == "relative":
        return np.linalg.norm(dv, axis=-1)
    closing = -np.sum(d * dv, axis=-1) / np.maximum(dist, COINCIDENT_M)
    return np.maximum(closing, 0.0)


def _pair_magnitude(dist: np.ndarray, v_rel: np.ndarray, p: CollisionAvoidance) -> np.ndarray:
    """Capped |f_CA| (N) of pairs (seed A eq. 42 or 47/48); the cap for s_rel ≤ D_margin."""
    inside = dist <= p.d_margin_m
    if p.variant == "eq42":
        raw = p.gain / np.where(inside, 1.0, dist) + p.c_ca * v_rel  # seed A eq. 42
    else:
        raw = p.gain * v_rel / np.where(inside, 1.0, dist - p.d_margin_m)  # seed A eq. 47/48
    return np.where(inside, p.max_force_N, np.minimum(raw, p.max_force_N))


def _unit_los(d: np.ndarray, dist: np.ndarray, sign_if_coincident: np.ndarray) -> np.ndarray:
    """u_LOS = d / |d| (seed A eq. 43); ``sign · x̂`` where the centres coincide."""
    coincident = dist < COINCIDENT_M
    u = d / np.where(coincident, 1.0, dist)[..., None]
    fallback = sign_if_coincident[..., None] * _FALLBACK_DIRECTION
    return np.where(coincident[..., None], fallback, u)


def _pair_forces(d, dist, dv, sign_if_coincident, p: CollisionAvoidance) -> np.ndarray:
    """LOS force of each pair on its first member (N), seed A eq. 44."""
    mag = _pair_magnitude(dist, _pair_speed(d, dist, dv, p.speed), p)
    return mag[..., None] * _unit_los(d, dist, sign_if_coincident)


# --------------------------------------------------------------------------- dense path
def _row_blocks(n_rows: int, per_row: int):
    """Slices of rows so that each block holds about ``_BLOCK_ELEMENTS`` pair elements."""
    step = max(1, _BLOCK_ELEMENTS // max(per_row, 1))
    for start in range(0, n_rows, step):
        yield slice(start, min(start + step, n_rows))


def _block_distances(s: np.ndarray, rows: slice):
    """Differences d_ij = s_i − s_j (M, B, N, 3) and distances (M, B, N), self pairs = inf."""
    d = s[:, rows, None, :] - s[:, None, :, :]
    dist = np.linalg.norm(d, axis=-1)
    i = np.arange(s.shape[1])[rows]
    self_pair = i[:, None] == np.arange(s.shape[1])[None, :]
    return d, np.where(self_pair, np.inf, dist), i


def _update_min(best, dist_block: np.ndarray, i_rows: np.ndarray):
    """Fold a block's smallest distance (per batch element) into ``best = (dist, i, j)``."""
    m, b, n = dist_block.shape
    flat = dist_block.reshape(m, b * n)
    k = np.argmin(flat, axis=1)
    dmin = flat[np.arange(m), k]
    better = dmin < best[0]
    return (
        np.where(better, dmin, best[0]),
        np.where(better, i_rows[k // n], best[1]),
        np.where(better, k % n, best[2]),
    )


def _pair_share(degraded_i: np.ndarray, degraded_j: np.ndarray) -> np.ndarray:
    """How much of its pair force i applies: 2 when j is degraded and i is not (i makes the
    whole avoidance the reciprocal law splits in two), else 1."""
    return 1.0 + degraded_j * (1.0 - degraded_i)


def _dense(s, v, p: CollisionAvoidance, degraded: np.ndarray):
    """All pairs, vectorized per block of rows. Arrays (M, N, 3), degraded (M, N) of 0/1 →
    (force, dmin, pair, count)."""
    m, n, _ = s.shape
    force = np.zeros_like(s)
    best = (np.full(m, np.inf), np.full(m, -1), np.full(m, -1))
    inside = np.zeros(m, dtype=np.int64)
    for rows in _row_blocks(n, m * n):
        d, dist, i = _block_distances(s, rows)
        dv = v[:, rows, None, :] - v[:, None, :, :]
        sign = np.sign(i[:, None] - np.arange(n)[None, :]).astype(float)
        f = _pair_forces(d, dist, dv, np.broadcast_to(sign, dist.shape), p)
        f = f * _pair_share(degraded[:, rows, None], degraded[:, None, :])[..., None]
        active = np.isfinite(dist)
        if p.activation_radius_m is not None:
            active &= dist <= p.activation_radius_m
        force[:, rows] = np.sum(np.where(active[..., None], f, 0.0), axis=2)
        inside += np.sum(dist <= p.d_margin_m, axis=(1, 2))
        best = _update_min(best, dist, i)
    return force, best, inside // 2


# --------------------------------------------------------------------------- KD-tree path
def _nearest_pair(tree, x: np.ndarray) -> tuple[float, int, int]:
    """Smallest centre distance of points (N, 3) in ``tree`` and its pair (i < j)."""
    dist, idx = tree.query(x, k=2)
    own = np.arange(len(x))
    first_is_self = idx[:, 0] == own
    nb = np.where(first_is_self, idx[:, 1], idx[:, 0])  # a duplicate point may come first
    nd = np.where(first_is_self, dist[:, 1], dist[:, 0])
    i = int(np.argmin(nd))
    a, b = sorted((i, int(nb[i])))
    return float(nd[i]), a, b


def _nearest_of_pairs(x: np.ndarray, pairs: np.ndarray) -> tuple[float, int, int]:
    """Closest of the pairs (K, 2), i < j, of points (N, 3): the first (i, j) in lexicographic
    order on a tie, as the dense search picks it."""
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(x[i] - x[j], axis=-1)
    best = np.flatnonzero(dist == dist.min())
    k = best[np.lexsort((j[best], i[best]))[0]]
    return float(dist[k]), int(i[k]), int(j[k])


def _kdtree_pairs(s: np.ndarray, radius: float):
    """Close pairs of every batch element by a k-d tree, with flat indices into (M·N) in
    lexicographic order within each element; plus nearest pairs.

    When some pair lies within the radius the nearest pair is among them (no extra query).
    """
    m, n, _ = s.shape
    from scipy.spatial import cKDTree
    firsts, seconds, nearest = [], [], []
    for b in range(m):
        tree = cKDTree(s[b])
        pairs = np.sort(tree.query_pairs(radius, output_type="ndarray"), axis=1)
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # the grid's order: the same sums
        firsts.append(pairs[:, 0] + b * n)
        seconds.append(pairs[:, 1] + b * n)
        nearest.append(_nearest_of_pairs(s[b], pairs) if len(pairs) else _nearest_pair(tree, s[b]))
    return np.concatenate(firsts), np.concatenate(seconds), nearest


def _grid_pairs(s: np.ndarray, radius: float, lists: dict | None = None):
    """:func:`_kdtree_pairs` from a grid of cells (:mod:`satform.control.close_pairs`), or from
    the Verlet lists in ``lists`` (batch element → NeighbourList, filled here) where given."""
    from .close_pairs import NeighbourList, close_pairs, nearest_pair
    m, n, _ = s.shape
    firsts, seconds, nearest = [], [], []
    for b in range(m):
        if lists is not None and np.isfinite(s[b]).all():
            if b not in lists:
                lists[b] = NeighbourList()
            i, j, best = lists[b].pairs(s[b], radius)
        else:
            i, j = close_pairs(s[b], radius)
            best = _nearest_of_pairs(s[b], np.stack([i, j], axis=-1)) if len(i) else None
        firsts.append(i + b * n)
        seconds.append(j + b * n)
        nearest.append(best if best is not None
                       else nearest_pair(s[b], 2.0 * radius))  # none within the radius: search from twice it
    return np.concatenate(firsts), np.concatenate(seconds), nearest


def _accumulate(i: np.ndarray, j: np.ndarray, f_ij: np.ndarray, size: int,
                share_i: np.ndarray, share_j: np.ndarray) -> np.ndarray:
    """Σ over pairs: +share_i f_ij on i and −share_j f_ij on j, shape (size, 3)."""
    idx = np.concatenate([i, j])
    w = np.concatenate([share_i[:, None] * f_ij, -share_j[:, None] * f_ij])
    return np.stack([np.bincount(idx, weights=w[:, c], minlength=size) for c in range(3)], axis=-1)


def _sparse(s, v, p: CollisionAvoidance, degraded: np.ndarray, pair_search=_grid_pairs):
    """Pairs within the activation radius from ``pair_search`` (the grid, or a KD-tree).
    Arrays as :func:`_dense`."""
    m, n, _ = s.shape
    i, j, nearest = pair_search(s, p.activation_radius_m)
    sf, vf = s.reshape(m * n, 3), v.reshape(m * n, 3)
    d = sf[i] - sf[j]
    dist = np.linalg.norm(d, axis=-1)
    f_ij = _pair_forces(d, dist, vf[i] - vf[j], -np.ones(len(i)), p)  # i < j: i gets −x̂
    dg = degraded.reshape(m * n)
    force = _accumulate(i, j, f_ij, m * n, _pair_share(dg[i], dg[j]), _pair_share(dg[j], dg[i])).reshape(m, n, 3)
    inside = np.bincount(i[dist <= p.d_margin_m] // n, minlength=m)
    best = tuple(np.array(col) for col in zip(*nearest))
    return force, best, inside


# --------------------------------------------------------------------------- public API
def _rotate_in_body(force: np.ndarray, attitudes: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """f_O ↦ R_BO R R_BOᵀ f_O per satellite (seed A eqs. 45–46), (..., N, 3)."""
    r_bo = quat_to_matrix(attitudes)
    f_body = np.einsum("...ji,...j->...i", r_bo, force)
    f_rot = np.einsum("ij,...j->...i", rotation, f_body)
    return np.einsum("...ij,...j->...i", r_bo, f_rot)


def _rotated_in_body(force: np.ndarray, attitudes: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """:func:`_rotate_in_body`; by compiled rows in a large swarm (:mod:`satform.control.swarm_laws`:
    to round-off, as numpy's einsum orders its sums by the arrays' sizes), whatever the pair
    search. On this thread: 10,000 rows take about 40 µs, less than a hand-off to another."""
    from .swarm_laws import use_compiled
    from .tracking_kernel import rotate_in_body_rows, rows
    if force.shape[-2] <= DENSE_MAX_N or not use_compiled(force.shape[-2], "rotated-LOS turn", rotate_in_body_rows):
        return _rotate_in_body(force, attitudes, rotation)
    f, q = rows(force, force.shape), rows(attitudes, attitudes.shape)
    out = np.empty_like(f)
    rotate_in_body_rows(f, q, np.ascontiguousarray(rotation, dtype=float), out, 0, len(f))
    return out.reshape(force.shape)


def _choose_method(method: str, n: int, p: CollisionAvoidance) -> str:
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if method in ("kdtree", "grid") and p.activation_radius_m is None:
        raise ValueError(f"method={method!r} needs CollisionAvoidance.activation_radius_m to be set")
    if method == "auto":
        if p.activation_radius_m is None or n <= DENSE_MAX_N:
            return "dense"
        from .close_pairs import _find_pairs as grid_kernel
        from .swarm_laws import use_compiled
        return "grid" if use_compiled(n, "grid pair search", grid_kernel) else "kdtree"
    return method


def _check_vectors(name: str, a: np.ndarray) -> None:
    if a.ndim < 2 or a.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., N, 3), got {a.shape}")


def _checked_attitudes(attitudes, shape: tuple[int, ...], variant: str) -> np.ndarray | None:
    """The attitudes as an array (..., N, 4) when the variant needs them, else None."""
    if variant != "rotated":
        return None
    if attitudes is None:
        raise ValueError("attitudes (..., N, 4) are required by variant='rotated'")
    q = np.asarray(attitudes, dtype=float)
    if q.shape != shape[:-1] + (4,):
        raise ValueError(f"attitudes must have shape {shape[:-1] + (4,)}, got {q.shape}")
    return q


def collision_forces(
    positions: np.ndarray,
    velocities: np.ndarray,
    attitudes: np.ndarray | None,
    params: CollisionAvoidance,
    *,
    method: str = "auto",
    degraded: np.ndarray | None = None,
    neighbour_lists: dict | None = None,
) -> CollisionForces:
    """Collision-avoidance force on every satellite (seed A eqs. 42–48).

    Parameters
    ----------
    positions : array_like (..., N, 3)
        Centres s_i in the reference frame O (m).
    velocities : array_like (..., N, 3)
        Velocities v_i relative to O, in O (m/s).
    attitudes : array_like (..., N, 4) or None
        att(B_i/O), scalar-last unit quaternions; needed only by the "rotated" variant.
    params : CollisionAvoidance
        Gains, margin, variant, speed definition, activation radius and cap.
    method : {"auto", "dense", "grid", "kdtree"}
        Pair search. "dense": all pairs in vectorized blocks; "grid": the pairs within
        ``activation_radius_m`` (required) from a grid of cells of that edge
        (:mod:`satform.control.close_pairs`, O(N)); "kdtree": the same pairs from scipy's
        cKDTree; "auto": the grid when a radius is set and N > ``DENSE_MAX_N`` (the k-d tree
        where the compiled path is off, :mod:`satform.control.swarm_laws`), else dense.
        All give the same forces (the grid and the tree to the bit, dense to round-off).
    degraded : array_like (..., N) of bool, optional
        Satellites that cannot be relied on to manoeuvre (a declared actuator failure): a
        healthy satellite paired with one applies twice its pair force (the whole avoidance the
        reciprocal law splits between the two); the degraded one still applies its own.
    neighbour_lists : dict, optional
        The grid's Verlet lists (:class:`satform.control.close_pairs.NeighbourList`, one per
        batch element, created here) kept by the caller from one call to the next, so the grid
        is rebuilt only when a satellite has moved far enough; the same pairs and forces.

    Returns
    -------
    CollisionForces
        ``force`` (..., N, 3) in O (N), ``min_distance`` (...) (m), ``min_pair`` (..., 2)
        (0-based, i < j), ``n_inside_margin`` (...) pairs with s_rel ≤ D_margin.
    """
    s = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    _check_vectors("positions", s)
    if v.shape != s.shape:
        raise ValueError(f"velocities must have the shape of positions {s.shape}, got {v.shape}")
    q = _checked_attitudes(attitudes, s.shape, params.variant)
    lead, n = s.shape[:-2], s.shape[-2]
    s3, v3 = s.reshape(-1, n, 3), v.reshape(-1, n, 3)
    dg = np.zeros(s3.shape[:2]) if degraded is None else \
        np.broadcast_to(np.asarray(degraded, dtype=float), s.shape[:-1]).reshape(-1, n)
    chosen = _choose_method(method, n, params) if n > 1 else "dense"
    if chosen == "dense":
        force, (dmin, pi, pj), inside = _dense(s3, v3, params, dg)
    else:
        search = _kdtree_pairs if chosen == "kdtree" else functools.partial(_grid_pairs, lists=neighbour_lists)
        force, (dmin, pi, pj), inside = _sparse(s3, v3, params, dg, search)
    force = force.reshape(s.shape)
    if q is not None:
        force = _rotated_in_body(force, q, params.rotation_matrix)
    pair = np.sort(np.stack([pi, pj], axis=-1).astype(np.int64), axis=-1)
    return CollisionForces(
        force, dmin.reshape(lead), pair.reshape(lead + (2,)), inside.reshape(lead)
    )


def pairwise_min_distance(
    positions: np.ndarray, *, method: str = "auto"
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest centre distance at each time and the pair attaining it.

    Parameters
    ----------
    positions : array_like (T, N, 3)
        Trajectories of the centres in any one frame (m).
    method : {"auto", "dense", "kdtree", "grid"}
        "dense": blocks of the distance matrix (memory bounded, cost N²); "kdtree": a
        nearest-neighbour query per time (cost ~ N log N); "grid": grids of cells, finer to
        coarser, until one holds a pair (:func:`satform.control.close_pairs.nearest_pair`);
        "auto": KD-tree for N > ``DENSE_MAX_N``.

    Returns
    -------
    min_distance : ndarray (T,)
        Smallest |s_i − s_j| over pairs (m); inf when N < 2.
    pair : ndarray (T, 2) of int
        0-based indices (i < j) of that pair; (−1, −1) when N < 2.
    """
    s = np.asarray(positions, dtype=float)
    if s.ndim != 3 or s.shape[-1] != 3:
        raise ValueError(f"positions must have shape (T, N, 3), got {s.shape}")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    t, n, _ = s.shape
    if n < 2:
        return np.full(t, np.inf), np.full((t, 2), -1, dtype=np.int64)
    if method == "grid":  # cells of about the mean spacing first
        from .close_pairs import nearest_pair
        rows = [nearest_pair(x, max(float(np.ptp(x, axis=0).max()), 1e-9) / n ** (1 / 3)) for x in s]
        return np.array([r[0] for r in rows]), np.array([r[1:] for r in rows], dtype=np.int64)
    if method == "kdtree" or (method == "auto" and n > DENSE_MAX_N):
        from scipy.spatial import cKDTree
        rows = [_nearest_pair(cKDTree(x), x) for x in s]
        dmin = np.array([r[0] for r in rows])
        pair = np.array([r[1:] for r in rows], dtype=np.int64)
        return dmin, pair
    return _dense_min(s)


def _dense_min(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-time minimum distance by blocks of times (T, N, 3) → ((T,), (T, 2))."""
    t, n, _ = s.shape
    dmin, pair = np.empty(t), np.empty((t, 2), dtype=np.int64)
    for times in _row_blocks(t, n * n):
        sub = s[times]
        best = (np.full(len(sub), np.inf), np.full(len(sub), -1), np.full(len(sub), -1))
        _, dist, i = _block_distances(sub, slice(0, n))
        best = _update_min(best, dist, i)
        dmin[times] = best[0]
        pair[times] = np.sort(np.stack(best[1:], axis=-1), axis=-1)
    return dmin, pair
