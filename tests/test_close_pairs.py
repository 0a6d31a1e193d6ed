"""The grid pair search (satform.control.close_pairs) against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from satform.control.close_pairs import close_pairs, nearest_pair


def _brute_pairs(x: np.ndarray, r: float) -> set[tuple[int, int]]:
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    i, j = np.nonzero(np.triu(d <= r, k=1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("n, box, r", [(300, 10.0, 1.5), (500, 40.0, 1.5), (200, 2.0, 0.7), (50, 1e4, 3.0),
                                       (2, 1.0, 0.1), (400, 5.0, 10.0)])
def test_pairs_are_the_brute_force_pairs_in_lexicographic_order(n, box, r):
    x = np.random.default_rng(n).uniform(-box, box, (n, 3))
    i, j = close_pairs(x, r)
    assert i.dtype == np.int64 and np.all(i < j)
    assert set(zip(i.tolist(), j.tolist())) == _brute_pairs(x, r)
    order = np.lexsort((j, i))
    assert np.array_equal(order, np.arange(len(i)))


def test_lattice_points_on_cell_edges_and_coincident_points():
    """Points on the cell boundaries (a lattice of the cell edge) and duplicates."""
    g = np.arange(6, dtype=float)
    x = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3) * 1.5
    x = np.concatenate([x, x[:5]])  # five duplicates
    i, j = close_pairs(x, 1.5)
    assert set(zip(i.tolist(), j.tolist())) == _brute_pairs(x, 1.5)


def test_points_too_spread_for_a_grid_fall_back_to_a_tree():
    x = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1e12, 0.0, 0.0], [1e12, 0.3, 0.0]])
    i, j = close_pairs(x, 1.0)
    assert list(zip(i.tolist(), j.tolist())) == [(0, 1), (2, 3)]


def test_no_pairs_for_fewer_than_two_points():
    for x in (np.zeros((0, 3)), np.zeros((1, 3))):
        i, j = close_pairs(x, 1.0)
        assert len(i) == len(j) == 0


@pytest.mark.parametrize("n, box, r", [(400, 50.0, 1.5), (30, 1e3, 0.5), (2, 10.0, 100.0)])
def test_nearest_pair_is_the_brute_force_nearest(n, box, r):
    x = np.random.default_rng(7 + n).uniform(-box, box, (n, 3))
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    d[np.tril_indices(n)] = np.inf
    i, j = np.unravel_index(np.argmin(d), d.shape)
    dist, a, b = nearest_pair(x, r)
    assert (a, b) == (i, j) and dist == pytest.approx(d[i, j], rel=1e-15)


def test_nearest_pair_breaks_ties_lexicographically():
    x = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [10.0, 0.0, 0.0], [2.0, 0.0, 0.0], [12.0, 0.0, 0.0]])
    assert nearest_pair(x, 0.1)[1:] == (0, 3)  # (0, 3) and (2, 4) are both 2 m apart


def test_pairwise_min_distance_on_the_grid_is_the_dense_one():
    from satform.control.collision import pairwise_min_distance

    s = np.random.default_rng(11).uniform(-20.0, 20.0, (6, 150, 3))
    s[3, 7] = s[3, 90] + 1e-4  # one very close pair
    grid, dense = pairwise_min_distance(s, method="grid"), pairwise_min_distance(s, method="dense")
    np.testing.assert_allclose(grid[0], dense[0], rtol=1e-14)
    np.testing.assert_array_equal(grid[1], dense[1])


def _fresh_search(x: np.ndarray, r: float):
    """What collision avoidance's grid path gives without a Verlet list: pairs and nearest."""
    from satform.control.collision import _grid_pairs
    i, j, nearest = _grid_pairs(x[None], r)
    return i, j, nearest[0]


@pytest.mark.parametrize("step, skin", [(0.02, 0.5), (0.2, 0.5), (0.05, 0.1), (1.0, 1.0)])
def test_a_verlet_list_gives_the_fresh_search_at_every_step(step, skin):
    """Points random-walking (some steps larger than the skin): every call's pairs and nearest
    pair equal a new grid search's, to the bit; the list is reused while it may be."""
    from satform.control.close_pairs import NeighbourList

    rng = np.random.default_rng(int(step * 100) + int(skin * 10))
    x = rng.uniform(-6.0, 6.0, (300, 3))
    lists = NeighbourList(skin_fraction=skin)
    for _ in range(40):
        x = x + rng.normal(0.0, step, x.shape) * (rng.random((len(x), 1)) < 0.3)
        i, j, nearest = lists.pairs(x, 1.5)
        fi, fj, fresh_nearest = _fresh_search(x, 1.5)
        assert np.array_equal(i, fi) and np.array_equal(j, fj)
        assert nearest is None or nearest == fresh_nearest
    assert lists.calls == 40
    if (step, skin) == (0.02, 0.5):
        assert lists.rebuilds <= 10  # reused
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    assert np.array_equal(np.argwhere(np.triu(d <= 1.5, 1)), np.stack([i, j], axis=-1))


def test_a_verlet_list_certifies_the_nearest_pair_only_when_no_unlisted_pair_can_be_closer():
    """A sparse set (nearest 3 m, beyond r + skin = 2.25 m): no certificate, so collision
    avoidance falls back to the coarser grids; a set with its nearest pair listed gets it."""
    from satform.control.close_pairs import NeighbourList
    from satform.control.collision import _grid_pairs

    x = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 7.0, 0.0], [9.0, 9.0, 9.0]])
    lists = NeighbourList()
    assert lists.pairs(x, 1.5)[2] is None
    _, _, nearest = _grid_pairs(x[None], 1.5, lists={0: lists})
    assert nearest[0] == (3.0, 0, 1)
    y = x.copy()
    y[1, 0] = 2.0  # 2 m: no pair within 1.5 m, but listed (≤ 2.25 m)
    assert lists.pairs(y, 1.5)[2] == (2.0, 0, 1)


def test_a_verlet_list_is_rebuilt_for_a_new_radius_a_new_size_or_points_that_are_not_finite():
    from satform.control.close_pairs import NeighbourList

    x = np.random.default_rng(3).uniform(-3.0, 3.0, (50, 3))
    lists = NeighbourList()
    lists.pairs(x, 1.0)
    lists.pairs(x, 1.0)
    assert lists.rebuilds == 1
    lists.pairs(x, 1.2)
    assert lists.rebuilds == 2
    lists.pairs(x[:40], 1.2)
    assert lists.rebuilds == 3
    y = x[:40].copy()
    y[5] = np.nan
    assert lists._moved(y, 1.2) is None
