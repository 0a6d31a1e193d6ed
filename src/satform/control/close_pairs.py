"""Close pairs of points on a uniform grid (cell lists), compiled: the pair search of collision
avoidance in large swarms.

Points are binned into cubic cells of edge ``r``; every pair closer than ``r`` then lies in the
same cell or in two neighbouring ones, so each point is compared only with the points of its own
cell and of the 13 neighbouring cells "ahead" of it (each neighbouring pair of cells once). The
cost is O(N) for a swarm of bounded density, against the O(N log N) of a k-d tree's build and
query (``scipy.spatial.cKDTree``), and no tree is built at every control cycle.

The method is the cell list of molecular dynamics (Allen & Tildesley 1987, §5.3.2; see
docs/references.md). The pairs come back in lexicographic order (i < j, sorted by i then j), the order in which the
collision-avoidance forces are summed, so the forces do not depend on the search structure.

From one control cycle to the next the satellites move a few centimetres, so the grid need not be
rebuilt at every cycle: :class:`NeighbourList` keeps the pairs within r + skin (a Verlet list,
Allen & Tildesley §5.3.1) and filters them at each call until some point has moved skin/2 — the
same pairs, and the same nearest pair, as a new grid search would give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..sim.jit import drop_stale_numba_cache, inner, outer

__all__ = ["NeighbourList", "close_pairs", "nearest_pair"]

drop_stale_numba_cache(__file__)  # compiled with sim.jit's options: dropped when they change

#: Cells per axis beyond which the flat cell index could overflow int64 (the caller falls back).
_MAX_CELLS = 2 ** 20

#: Cells a point up to which the grid keeps a table of every cell (no hashing).
DENSE_CELLS_PER_POINT = 16


@outer
def _cells(x, r, origin, n_cells):
    """The flat cell index (N,) of every point x (N, 3), cells of edge r from ``origin``."""
    key = np.empty(x.shape[0], dtype=np.int64)
    for p in range(x.shape[0]):
        cx = math.floor((x[p, 0] - origin[0]) / r)  # an int64 in numba
        cy = math.floor((x[p, 1] - origin[1]) / r)  # an int64 in numba
        cz = math.floor((x[p, 2] - origin[2]) / r)  # an int64 in numba
        key[p] = (cx * n_cells[1] + cy) * n_cells[2] + cz
    return key


def _sorted_cells(x: np.ndarray, r: float, origin: np.ndarray, n_cells: np.ndarray):
    """The points of x (N, 3) sorted by cell (edge r from ``origin``): (their cell keys in
    order, the order (N,), the cell table: keys (empty for a table of every cell), and each
    cell's run [start, stop) in the order). A counting sort into a table of every cell where the
    grid has at most ``DENSE_CELLS_PER_POINT`` cells a point; else numpy's sort and a hash table
    of the occupied cells."""
    key = _cells(x, r, origin, n_cells)
    cells = int(np.prod(n_cells))
    if cells <= DENSE_CELLS_PER_POINT * len(x) + 64:
        order, start, stop = _counting_sort(key, cells)
        return key[order], order, np.empty(0, dtype=np.int64), start, stop
    order = np.argsort(key)
    sorted_keys = key[order]
    return (sorted_keys, order, *_cell_table(sorted_keys))


@outer
def _find_pairs(x, r, sk, order, table_key, table_start, table_stop, n_cells, first, second):
    """Pairs (i, j), i < j, with |x_i − x_j| ≤ r into ``first``, ``second`` (int64, in the
    order found); returns how many there are (more than the arrays hold: call again, larger).
    The points sorted by cell as :func:`_sorted_cells` gives them; each cell is compared with
    itself and the 13 neighbouring cells ahead of it in flat-index order (each neighbouring pair
    of cells once)."""
    n = x.shape[0]
    dense = table_key.shape[0] == 0
    mask = table_key.shape[0] - 1
    ny, nz = n_cells[1], n_cells[2]
    r2 = r * r
    ahead = _cells_ahead()
    count = 0
    start = 0
    while start < n:  # one cell: points order[start:stop]
        k = sk[start]
        stop = start
        while stop < n and sk[stop] == k:
            stop += 1
        cz = k % nz
        cy = (k // nz) % ny
        cx = k // (nz * ny)
        for neighbour in range(14):  # the cell itself, then the 13 ahead of it
            if neighbour == 0:
                c0, c1 = start, stop
            else:
                ax, ay, az = cx + ahead[neighbour - 1, 0], cy + ahead[neighbour - 1, 1], cz + ahead[neighbour - 1, 2]
                if ay < 0 or az < 0 or ax >= n_cells[0] or ay >= ny or az >= nz:
                    continue
                slot = (ax * ny + ay) * nz + az
                if not dense:
                    slot = _lookup(table_key, mask, slot)
                if slot < 0 or table_start[slot] == table_stop[slot]:
                    continue
                c0, c1 = table_start[slot], table_stop[slot]
            for a in range(start, stop):  # each point of the cell against the other cell's (later ones in its own)
                pa = order[a]
                for c in range(a + 1 if neighbour == 0 else c0, c1):
                    pc = order[c]
                    d0 = x[pa, 0] - x[pc, 0]
                    d1 = x[pa, 1] - x[pc, 1]
                    d2 = x[pa, 2] - x[pc, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                        if count < first.shape[0]:
                            first[count], second[count] = (pc, pa) if pc < pa else (pa, pc)
                        count += 1
        start = stop
    return count


@outer
def _counting_sort(key, cells):
    """The points in cell order (stable) and each cell's run [start, stop) in it, (cells,)."""
    start = np.empty(cells + 1, dtype=np.int64)  # np.empty as in _cells: one allocator to compile
    start[:] = 0
    for p in range(key.shape[0]):
        start[key[p] + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    fill = start[:cells].copy()
    order = np.empty(key.shape[0], dtype=np.int64)
    for p in range(key.shape[0]):
        order[fill[key[p]]] = p
        fill[key[p]] += 1
    return order, start[:cells], start[1:]


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _cells_ahead():
    """The 13 neighbouring cell offsets (13, 3) "ahead" of a cell in flat-index order: with the
    13 behind, each neighbouring pair of cells is visited once."""
    ahead = np.empty((13, 3), dtype=np.int64)
    m = 0
    for dx in range(2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                if dx == 0 and (dy < 0 or (dy == 0 and dz <= 0)):
                    continue
                ahead[m, 0], ahead[m, 1], ahead[m, 2] = dx, dy, dz
                m += 1
    return ahead


@inner
def _slot_of(k, mask):
    """The first hash-table slot of cell key k (Fibonacci hashing)."""
    return np.int64((np.uint64(k) * np.uint64(11400714819323198485)) >> np.uint64(32)) & mask


@outer
def _cell_table(sorted_keys):
    """An open-addressing hash table of the occupied cells: key (−1: empty), and the run
    [start, stop) of each in the sorted points; a power-of-two size ≥ twice the cells."""
    n = sorted_keys.shape[0]
    cells = 0
    for p in range(n):
        if p == 0 or sorted_keys[p] != sorted_keys[p - 1]:
            cells += 1
    size = 16
    while size < 2 * cells:
        size *= 2
    table_key = np.full(size, -1, dtype=np.int64)
    table_start, table_stop = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64)
    mask = size - 1
    p = 0
    while p < n:
        q = p
        while q < n and sorted_keys[q] == sorted_keys[p]:
            q += 1
        slot = _slot_of(sorted_keys[p], mask)
        while table_key[slot] != -1:
            slot = (slot + 1) & mask
        table_key[slot], table_start[slot], table_stop[slot] = sorted_keys[p], p, q
        p = q
    return table_key, table_start, table_stop


@njit(cache=True, inline="always")  # one call site: no layer of its own
def _lookup(table_key, mask, k):
    """The slot of cell k in the table, or −1 where the cell is empty."""
    slot = _slot_of(k, mask)
    while table_key[slot] != -1:
        if table_key[slot] == k:
            return slot
        slot = (slot + 1) & mask
    return -1


def _grid(x: np.ndarray, r: float):
    """(origin (3,), cells per axis (3,)) of the grid of edge r over x, or None where the flat
    cell index could overflow (points spread over more than 2²⁰ cells on an axis)."""
    if not np.isfinite(x).all():
        return None
    lo, hi = x.min(axis=0), x.max(axis=0)  # numpy: exact, and one kernel less to compile
    n_cells = np.floor((hi - lo) / r).astype(np.int64) + 1
    if np.any(n_cells > _MAX_CELLS):
        return None
    return lo, n_cells


def _lexicographic(first: np.ndarray, second: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The pairs sorted by first index, then second (each key first·n + second is unique)."""
    order = np.argsort(first * n + second)
    return first[order], second[order]


def close_pairs(x: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of points x (N, 3) at most ``r`` apart (m): (i, j) int64 arrays, i < j, in
    lexicographic order."""
    x = np.ascontiguousarray(x, dtype=float)
    grid = _grid(x, r) if len(x) > 1 else None
    if grid is None:
        return _tree_pairs(x, r)
    origin, n_cells = grid
    cells = _sorted_cells(x, float(r), origin, n_cells)
    size = 8 * len(x)
    while True:
        first, second = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64)
        count = _find_pairs(x, float(r), *cells, n_cells, first, second)
        if count <= size:
            break
        size = count
    return _lexicographic(first[:count], second[:count], len(x))


def _tree_pairs(x: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """close_pairs by a k-d tree (points spread too far for a grid, or fewer than two)."""
    if len(x) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    from scipy.spatial import cKDTree
    pairs = np.sort(cKDTree(x).query_pairs(r, output_type="ndarray"), axis=1).astype(np.int64)
    lex = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[lex, 0], pairs[lex, 1]


def nearest_pair(x: np.ndarray, r: float) -> tuple[float, int, int]:
    """The closest two of the points x (N ≥ 2, 3): (distance (m), i, j), i < j, the first in
    lexicographic order on a tie. The pairs within r, then 2r, 4r, … are searched until some are
    found: the closest pair is among the first pairs found."""
    x = np.ascontiguousarray(x, dtype=float)
    if len(x) < 2:
        raise ValueError("the nearest pair needs two points at least")
    span = float(np.max(x.max(axis=0) - x.min(axis=0)))
    radius = float(r) if r > 0 else max(span, 1.0) / 64.0
    while True:
        i, j = close_pairs(x, radius)
        if len(i) or radius > 2.0 * span:
            break
        radius *= 2.0
    if not len(i):  # every point at one place, or an empty span (r was 0)
        i, j = np.array([0]), np.array([1])
    dist = np.linalg.norm(x[i] - x[j], axis=-1)
    k = int(np.flatnonzero(dist == dist.min())[0])  # the pairs are in lexicographic order
    return float(dist[k]), int(i[k]), int(j[k])


# --------------------------------------------------------------------------- Verlet lists
@outer
def _max_displacement(x, anchor):
    """The largest |x_p − anchor_p| over the points (m); NaN where a point is not finite."""
    worst = 0.0
    for p in range(x.shape[0]):
        d0, d1, d2 = x[p, 0] - anchor[p, 0], x[p, 1] - anchor[p, 1], x[p, 2] - anchor[p, 2]
        d2s = d0 * d0 + d1 * d1 + d2 * d2
        if not d2s <= worst:  # larger, or NaN (which then stays)
            worst = d2s
            if math.isnan(d2s):
                return math.nan
    return math.sqrt(worst)


@outer
def _filter_pairs(x, first, second, r2):
    """The candidate pairs (lexicographic) within √r2 as a boolean mask, and the index of the
    closest candidate (the first on a tie; −1 when there are none) with its distance (m),
    computed as numpy's ``linalg.norm`` computes it."""
    keep = np.empty(first.shape[0], dtype=np.bool_)
    best, best_d = -1, np.inf
    for k in range(first.shape[0]):
        a, b = first[k], second[k]
        d0, d1, d2 = x[a, 0] - x[b, 0], x[a, 1] - x[b, 1], x[a, 2] - x[b, 2]
        d2s = d0 * d0 + d1 * d1 + d2 * d2
        keep[k] = d2s <= r2
        d = math.sqrt(d2s)
        if d < best_d:
            best, best_d = k, d
    return keep, best, best_d


@dataclass
class NeighbourList:
    """A Verlet list of one set of moving points: the pairs within ``r + skin`` of the points
    where it was built, reused while every point stays within ``skin / 2`` of its place then.

    A pair now within r was then within r + 2·(largest displacement) < r + skin, so it is in
    the list: :meth:`pairs` gives exactly the pairs :func:`close_pairs` would (lexicographic),
    and the nearest pair whenever the closest listed pair is closer than
    r + skin − 2·(largest displacement) (no unlisted pair can be). The list is rebuilt — one
    :func:`close_pairs` at r + skin — when a point has moved too far, the radius or the number
    of points changed, or the nearest pair cannot be certified. ``skin_fraction``: skin / r.
    """

    skin_fraction: float = 1.0
    radius: float = math.nan
    anchor: np.ndarray | None = None
    first: np.ndarray | None = None
    second: np.ndarray | None = None
    rebuilds: int = 0
    calls: int = 0

    def pairs(self, x: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, tuple[float, int, int] | None]:
        """Pairs of x (N, 3) (finite) within r (m), lexicographic, and the nearest pair
        (distance, i, j) — None where no listed pair is certainly the nearest."""
        self.calls += 1
        skin = self.skin_fraction * r
        moved = self._moved(x, r)
        if moved is None or 2.0 * moved >= skin * (1.0 - 1e-9):
            self._build(x, r, skin)
            moved = 0.0
        i, j, nearest = self._listed(x, r, r + skin - 2.0 * moved)
        if nearest is None and moved > 0.0:  # a list built here certifies more
            self._build(x, r, skin)
            i, j, nearest = self._listed(x, r, r + skin)
        return i, j, nearest

    def _listed(self, x: np.ndarray, r: float, certified: float):
        """The listed pairs within r, and the closest listed pair where it is closer than
        ``certified`` (m: no unlisted pair is) or some pair lies within r."""
        keep, best, best_d = _filter_pairs(x, self.first, self.second, r * r)
        i, j = self.first[keep], self.second[keep]
        if best >= 0 and (len(i) > 0 or best_d < certified * (1.0 - 1e-9)):
            return i, j, (float(best_d), int(self.first[best]), int(self.second[best]))
        return i, j, None

    def _moved(self, x: np.ndarray, r: float) -> float | None:
        """The largest displacement since the build (m), or None where the list does not apply."""
        if self.anchor is None or self.anchor.shape != x.shape or r != self.radius:
            return None
        moved = _max_displacement(x, self.anchor)
        return moved if math.isfinite(moved) else None

    def _build(self, x: np.ndarray, r: float, skin: float) -> None:
        self.first, self.second = close_pairs(x, r + skin)
        self.anchor, self.radius = np.array(x, dtype=float), float(r)
        self.rebuilds += 1
