"""sil.campaign.workers.WorkerPool: a worker that dies loses only its own task and never stalls the pool.

The campaign test in test_sweep.py kills one worker of a real sweep; these tests kill workers
at every stage of a task (running, sending a large result, idle) many times over, with a
deadline on every wait, so a pool that could hang fails here instead of timing out in CI."""

from __future__ import annotations

import os
import signal
import time

import pytest

from sil.campaign.workers import WorkerDied, WorkerPool
from tests import pool_tasks as pt


def _collect(pool: WorkerPool, n: int, deadline_s: float = 60.0) -> list:
    out, end = [], time.monotonic() + deadline_s
    while len(out) < n:
        assert time.monotonic() < end, f"the pool stalled: {len(out)} of {n} results"
        out += pool.wait(1.0)
    return out


def test_results_exceptions_and_order():
    with WorkerPool(2) as pool:
        assert pool.map(pt.square, [1, 2, 3, 4, 5]) == [1, 4, 9, 16, 25]
        with pytest.raises(ValueError, match="bad 3"):
            pool.map(pt.fail_on_three, [1, 3, 2])
        assert pool.map(pt.square, [7]) == [49]  # a task's exception leaves its worker usable
        assert pool.busy == 0 and pool.free == 2


def test_submit_refuses_more_than_the_workers():
    with WorkerPool(1) as pool:
        pool.submit(pt.sleep_then, (0.2, 1))
        with pytest.raises(RuntimeError, match="no free worker"):
            pool.submit(pt.square, 2)
        assert [r[1:] for r in _collect(pool, 1)] == [(True, 1)]


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="workers must be >= 1"):
        WorkerPool(0)


@pytest.mark.parametrize("stage", ["running", "sending"])
def test_a_killed_worker_loses_only_its_task(stage):
    """Two workers; the one running task "victim" is SIGKILLed while it computes or while it
    writes a 64 MB result into its pipe (larger than any pipe buffer). The other task completes,
    the victim comes back as WorkerDied(-9), and a replacement worker serves the next task."""
    fn = pt.sleep_then if stage == "running" else pt.big_result_slowly
    with WorkerPool(2) as pool:
        pool.submit(pt.sleep_then, (1.0, "other"), tag="other")
        pool.submit(fn, (30.0, "victim"), tag="victim")
        victim = pool.pids()[1]
        time.sleep(0.5 if stage == "running" else 0.0)
        if stage == "sending":  # wait until the worker is writing its result
            end = time.monotonic() + 30
            while not os.path.exists(pt.marker(victim)):
                assert time.monotonic() < end
                time.sleep(0.01)
        os.kill(victim, signal.SIGKILL)
        if stage == "sending":
            os.remove(pt.marker(victim))
        res = {tag: (ok, v) for tag, ok, v in _collect(pool, 2)}
        assert res["other"] == (True, "other")
        ok, err = res["victim"]
        assert not ok and isinstance(err, WorkerDied) and err.exitcode == -signal.SIGKILL
        assert pool.map(pt.square, [3, 4]) == [9, 16]
        assert victim not in pool.pids()


def test_an_idle_worker_that_died_is_replaced_on_submit():
    with WorkerPool(1) as pool:
        assert pool.map(pt.getpid, [0]) == [pid := pool.map(pt.getpid, [0])[0]]
        os.kill(pid, signal.SIGKILL)
        time.sleep(0.2)
        new = pool.map(pt.getpid, [0])[0]
        assert new != pid


def test_many_kills_never_stall_the_pool():
    """40 short tasks on 2 workers; a killer SIGKILLs a busy worker every few tasks. Every task
    ends as a result or WorkerDied within the deadline, and the results are the right ones."""
    with WorkerPool(2) as pool:
        todo = list(range(40))
        seen: dict[int, tuple[bool, object]] = {}
        kills, step = 0, 0
        end = time.monotonic() + 120
        while todo or pool.busy:
            assert time.monotonic() < end, "the pool stalled"
            while todo and pool.free:
                i = todo.pop(0)
                pool.submit(pt.sleep_then, (0.05, i), tag=i)
            step += 1
            if step % 3 == 0 and pool.pids():
                os.kill(pool.pids()[step % len(pool.pids())], signal.SIGKILL)
                kills += 1
            for tag, ok, v in pool.wait(0.02):
                seen[tag] = (ok, v)
        assert sorted(seen) == list(range(40))
        died = [t for t, (ok, v) in seen.items() if not ok]
        assert all(isinstance(seen[t][1], WorkerDied) for t in died)
        assert all(seen[t] == (True, t) for t in seen if t not in died)
        assert kills >= 5 and 1 <= len(died) <= kills


def test_close_kills_busy_workers_and_stops_idle_ones():
    busy_s = 60.0
    pool = WorkerPool(2)
    pool.submit(pt.sleep_then, (busy_s, 0))
    pool.submit(pt.square, 2)
    time.sleep(0.3)
    _ = pool.wait(5.0)  # the square is back; its worker is idle
    busy = pool.pids()
    t0 = time.monotonic()
    pool.close()
    assert time.monotonic() - t0 < busy_s / 2  # killed, not waited for (a hang guard, no speed figure)
    for pid in busy:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
