"""Short campaigns: the local pool's workers start, and import what a run needs, before the first
task (issue 22; ``sil.campaign.sweep.local_pool``, ``WorkerPool.start``), so that their start-up
overlaps the head's planning instead of delaying the first runs."""

from __future__ import annotations

import pytest

from sil.campaign.sweep import local_pool
from sil.campaign.workers import WorkerPool

import pool_tasks


def test_start_spawns_every_worker_before_any_task():
    with WorkerPool(2) as pool:
        pool.start()
        assert len(pool._idle) == 2 and pool.busy == 0
        pool.start()  # no more than the pool's size
        assert len(pool._idle) == 2
        pids = {p.proc.pid for p in pool._idle}
        assert set(pool.map(pool_tasks.getpid, [0, 1])) <= pids  # the tasks ran on the started workers


def test_local_pool_workers_are_warm_before_their_first_task():
    heavy = ["sil.run.loop", "mujoco", "pyarrow", "sil.twin"]  # not Rerun: a campaign run records nothing by default
    with local_pool(1) as pool:
        assert pool.map(pool_tasks.loaded_modules, [heavy]) == [[True] * len(heavy)]


def test_an_abandoned_pool_is_killed_at_once():
    """A campaign refused while its workers are still starting does not wait for them."""
    with pytest.raises(ValueError):
        with local_pool(2) as pool:
            procs = [w.proc for w in pool._idle]
            raise ValueError("refused")
    assert all(not p.is_alive() for p in procs)


def test_a_sweep_refused_at_planning_is_one_line_with_the_pool_started(tmp_path):
    """Without --dry-run the workers start before the plan; a bad value still ends the command
    with one line, exit 2, and leaves no worker behind."""
    import os
    import subprocess
    import sys

    import yaml

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"scenario": os.path.join(root, "scenarios", "accel-ramp.yaml"), "variants": ["pinv"],
                                   "grid": {"terrain.friction.mu_long": [0.5, -1.0]}}))
    r = subprocess.run([sys.executable, "-m", "sil.cli", "sweep", str(bad), "--workers", "2", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, cwd=root, timeout=600)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("grid.terrain.friction.mu_long[1]: run 1 (pinv): ") and r.stderr.count("\n") == 1


def test_a_worker_resolves_without_building_the_trajectory_again(monkeypatch):
    """``resolve(..., trajectory=False)`` (a worker's: its head checked the trajectory) gives the
    same scenario as the full resolve, and builds no trajectory."""
    import os

    from sil.scenario import load as L
    from sil.scenario import load_raw, resolve

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(root, "scenarios", "thesis-ch5-case1.yaml")
    raw = load_raw(path)
    full = resolve(raw, "optimal", ["sim.duration_s=8", "sim.seed=3"], source=path)
    built = []
    real = L._check_trajectory
    monkeypatch.setattr(L, "_check_trajectory", lambda *a: built.append(1) or real(*a))
    worker = resolve(raw, "optimal", ["sim.duration_s=8", "sim.seed=3"], source=path, trajectory=False)
    assert not built
    assert worker.spec == full.spec and worker.params == full.params and worker.name == full.name
