"""Satellites shared among threads (satform.sim.threads): the same numbers on any thread count."""

from __future__ import annotations

import itertools
import multiprocessing

import numpy as np
import pytest

from satform.sim import threads
from satform.sim.threads import PARALLEL_MIN_N, over_satellites, thread_count


def test_the_ranges_cover_every_satellite_once(monkeypatch):
    monkeypatch.setenv("SATFORM_THREADS", "3")
    seen = []

    def kernel(tag, i0, i1):
        seen.append((tag, i0, i1))

    over_satellites(kernel, 3 * PARALLEL_MIN_N + 7, "x")
    ranges = sorted((i0, i1) for _, i0, i1 in seen)
    assert len(ranges) == 3 and ranges[0][0] == 0 and ranges[-1][1] == 3 * PARALLEL_MIN_N + 7
    assert all(a[1] == b[0] for a, b in itertools.pairwise(ranges))
    seen.clear()
    over_satellites(kernel, PARALLEL_MIN_N - 1, "y")
    assert seen == [("y", 0, PARALLEL_MIN_N - 1)]  # a small swarm stays on this thread


def test_the_thread_count_setting_is_checked(monkeypatch):
    monkeypatch.setenv("SATFORM_THREADS", "2")
    assert thread_count() == 2
    for bad in ("0", "-1", "two", "1.5", "+2", "1_0", "٣"):
        monkeypatch.setenv("SATFORM_THREADS", bad)
        with pytest.raises(ValueError, match="SATFORM_THREADS must be a whole number ≥ 1"):
            thread_count()
    monkeypatch.setenv("SATFORM_THREADS", " 3 ")
    assert thread_count() == 3
    monkeypatch.setenv("SATFORM_THREADS", "  ")
    assert thread_count() >= 1  # blank: unset
    monkeypatch.delenv("SATFORM_THREADS")
    assert thread_count() >= 1


def _count_in_child(queue):
    queue.put(threads.thread_count())


def test_a_worker_process_uses_one_thread(monkeypatch):
    monkeypatch.delenv("SATFORM_THREADS", raising=False)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    p = ctx.Process(target=_count_in_child, args=(queue,))
    p.start()
    p.join(60)
    assert queue.get(timeout=5) == 1


def _plant_inputs(n: int):
    rng = np.random.default_rng(1)
    x = np.zeros((1, 13 * n))
    x[0, :3 * n] = rng.normal(0.0, 30.0, 3 * n)
    x[0, 3 * n:6 * n] = rng.normal(0.0, 0.1, 3 * n)
    q = rng.normal(size=(n, 4))
    x[0, 6 * n:10 * n] = (q / np.linalg.norm(q, axis=1)[:, None]).ravel()
    x[0, 10 * n:] = rng.normal(0.0, 1e-3, 3 * n)
    J = np.broadcast_to(np.diag([0.02, 0.02, 0.023]), (n, 3, 3)).copy()
    forces, torques = rng.normal(0.0, 0.05, (2, 1, n, 3)), rng.normal(0.0, 1e-3, (2, 1, n, 3))
    return (x, n, 4, np.full(n, 4.2), J, np.linalg.inv(J), True, np.array([0.0, -1.13e-3, 0.0]),
            np.array([0.0, 0.0, 6.778e6]), True, np.array([1]), np.array([3.986e14]), np.array([0.4, 0.6]),
            np.array([0, 1]), forces, np.array([True, False]), torques)


@pytest.mark.parametrize("count", ["2", "3", "5"])
def test_the_plant_kernel_gives_the_same_bits_on_any_thread_count(monkeypatch, count):
    from satform.sim.plant_kernel import advance_pieces

    n = 3 * PARALLEL_MIN_N + 501
    one = _plant_inputs(n)
    monkeypatch.setenv("SATFORM_THREADS", "1")
    over_satellites(advance_pieces, n, *one)
    many = _plant_inputs(n)
    monkeypatch.setenv("SATFORM_THREADS", count)
    over_satellites(advance_pieces, n, *many)
    assert np.array_equal(one[0], many[0]) and not np.array_equal(one[0], _plant_inputs(n)[0])


def test_a_swarm_on_threads_is_the_swarm_on_one(monkeypatch):
    """The whole sampled pipeline of a 2,100-satellite swarm (plant, tracking law, formation
    error, rotated LOS, feed-forward): every recorded value equal on 1 and 2 threads."""
    from satform import load_scenario, simulate

    sc = load_scenario("swarm-reconfig", [f"n_satellites={PARALLEL_MIN_N + 100}", "duration_s=6",
                                          "record_interval_s=2"])
    monkeypatch.setenv("SATFORM_THREADS", "1")
    a = simulate(sc)
    monkeypatch.setenv("SATFORM_THREADS", "2")
    b = simulate(sc)
    for name in ("position", "velocity", "attitude", "angular_velocity", "force", "torque"):
        assert np.array_equal(a.dataset[name].values, b.dataset[name].values), name
    assert not np.array_equal(a.dataset.position.values[0], a.dataset.position.values[-1])


def test_an_error_on_a_helper_thread_reaches_the_caller(monkeypatch):
    monkeypatch.setenv("SATFORM_THREADS", "2")

    def kernel(i0, i1):
        if i0 > 0:
            raise RuntimeError(f"range {i0}")

    with pytest.raises(RuntimeError, match="range"):
        over_satellites(kernel, 2 * PARALLEL_MIN_N)
    over_satellites(lambda i0, i1: None, 2 * PARALLEL_MIN_N)  # the helper still serves


def test_calls_from_two_threads_at_once_each_finish_their_own_work(monkeypatch):
    """Two simulations on threads of one process (a threaded Dask worker): each call returns
    only when all of its satellites are done."""
    import threading
    import time

    monkeypatch.setenv("SATFORM_THREADS", "2")
    n = 2 * PARALLEL_MIN_N
    failures = []

    def caller(tag):
        for round_ in range(30):
            out = np.zeros(n)

            def kernel(i0, i1, out=out):
                time.sleep(0.0005)
                out[i0:i1] = round_ + 1

            over_satellites(kernel, n)
            if not np.all(out == round_ + 1):
                failures.append((tag, round_))

    threads_ = [threading.Thread(target=caller, args=(t,)) for t in range(2)]
    for t in threads_:
        t.start()
    for t in threads_:
        t.join()
    assert failures == []


def test_a_bad_setting_is_refused_before_a_run_a_campaign_or_the_cli_starts(monkeypatch, tmp_path):
    """Even a small swarm (never threaded) and before anything is written."""
    from typer.testing import CliRunner

    from satform import load_scenario, simulate
    from satform.campaign import CampaignError, run_campaign
    from satform.cli import app

    monkeypatch.setenv("SATFORM_THREADS", "abc")
    with pytest.raises(ValueError, match="SATFORM_THREADS"):
        simulate(load_scenario("attitude-feedback", ["duration_s=1"]))
    with pytest.raises(CampaignError, match="SATFORM_THREADS"):
        run_campaign("attitude-feedback", 2, overrides=["duration_s=1"], workers=1, out_dir=tmp_path / "c")
    assert not (tmp_path / "c").exists()
    res = CliRunner().invoke(app, ["run", "attitude-feedback", "--set", "duration_s=1", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "SATFORM_THREADS must be a whole number" in res.output
    assert not (tmp_path / "r").exists()
