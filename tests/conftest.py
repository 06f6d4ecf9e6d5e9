"""Fixtures shared by the test files: the SIL harness on the test doubles of tests/sil_fakes.py."""

from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pytest_configure(config):
    """Once, in the process that starts the session (not in an xdist worker): the project's
    bytecode compiled into its ``__pycache__`` folders, where every later process reads it. With
    ``PYTHONDONTWRITEBYTECODE`` set (this sandbox and many CI images set it) no process writes it,
    so each of the suite's CLI processes, pool workers and xdist workers compiled rovertrac/, sil/
    and tools/ from source again (0.2-0.4 s of CPU each, measured). compileall writes the files
    whatever that variable says; the bytecode is what any import would have compiled."""
    if hasattr(config, "workerinput") or not sys.dont_write_bytecode:
        return
    import compileall

    for name in ("rovertrac", "sil", "tools"):
        compileall.compile_dir(os.path.join(ROOT, name), quiet=1, workers=1)


@pytest.fixture
def fakes(monkeypatch):
    """``sil.scenario.adapters`` builds the straight-line test plant and the ramp controller (jerk 0.2
    m/s³) for every scenario: the CLI runs in this process without MuJoCo or the real controller."""
    from sil.scenario import adapters
    from sil_fakes import LinePlant, RampController

    monkeypatch.setattr(adapters, "build_plant", lambda sc: LinePlant(sc.params, sc.spec.sim.dt_s))
    monkeypatch.setattr(adapters, "build_controller", lambda sc, traj=None: RampController(sc.params, jerk=0.2))


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """The tiny sweep (tests/sweep_helpers.py: 8 runs of 1 s on the ideal plant) run with 1 worker
    and with 2 workers (each folder used read-only afterwards): tests/test_sweep.py compares the
    two, tests/test_sweep_ray.py compares the Ray engine with the 2-worker one."""
    from sil.campaign.report import build_report
    from sil.campaign.spec import load_sweep, plan
    from sil.campaign.sweep import run_campaign
    from sweep_helpers import tiny_sweep

    d = tmp_path_factory.mktemp("tiny")
    path = tiny_sweep(d)
    spec, scen = load_sweep(path)
    pl = plan(spec, scen)
    out1, out2 = str(d / "w1"), str(d / "w2")
    r1 = run_campaign(pl, out1, workers=1, progress=False)
    r2 = run_campaign(pl, out2, workers=2, progress=False)
    build_report(out1, figures=False)
    build_report(out2, figures=True)
    return {"plan": pl, "path": path, "out1": out1, "out2": out2, "r1": r1, "r2": r2}


@pytest.fixture(scope="session")
def killable_runs(tmp_path_factory):
    """4 runs of 3 s on the ideal plant (the tiny sweep, one sample; about a second each: long
    enough to kill a worker inside one), run on the local pool with 2 workers (read-only
    afterwards): the reference of the killed-worker tests of tests/test_sweep.py (pool) and
    tests/test_sweep_ray.py (Ray), whose retried run must be the same run."""
    from sil.campaign.report import build_report
    from sil.campaign.spec import load_sweep, plan
    from sil.campaign.sweep import run_campaign
    from sweep_helpers import tiny_sweep

    d = tmp_path_factory.mktemp("killable")
    path = tiny_sweep(d, duration_s=3.0, samples=1)
    spec, scen = load_sweep(path)
    pl = plan(spec, scen)
    ref = str(d / "ref")
    res = run_campaign(pl, ref, workers=2, progress=False)
    build_report(ref, figures=False)
    return {"plan": pl, "path": path, "ref": ref, "res": res}


# Fixtures of module or session scope that each worker may build for itself (cheap, or meant to
# be measured where the test runs); every other one is an expensive shared run.
PER_WORKER_FIXTURES = {"good_validate_cpu_s"}
# Session fixtures shared by tests of several modules, and the xdist group of all their tests (the
# group of the Ray tests, which use them too: one group per fixture would put them on two workers
# and build them twice).
SHARED_FIXTURE_GROUPS = {"tiny_runs": "ray", "killable_runs": "ray"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist loadgroup``, pyproject.toml) the tests that share a module- or
    session-scoped fixture run on one worker, so that its run is made once, not once per worker:
    each such test gets ``xdist_group("<module>::<fixture>")`` (the first such fixture by name)
    unless it names a group itself, or the group of SHARED_FIXTURE_GROUPS if it uses one of those."""
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        across = sorted(SHARED_FIXTURE_GROUPS[name] for name in info.name2fixturedefs if name in SHARED_FIXTURE_GROUPS)
        if across:
            item.add_marker(pytest.mark.xdist_group(across[0]))
            continue
        shared = sorted(name for name, defs in info.name2fixturedefs.items()
                        if defs and defs[-1].scope in ("module", "session") and name not in PER_WORKER_FIXTURES
                        and defs[-1].baseid)  # baseid "": pytest's and plugins' own fixtures
        if shared:
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}::{shared[0]}"))
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the long tests first
        # loadgroup hands out the groups (largest first), then single tests in collection order,
        # one at a time as a worker frees up; a long test dealt last leaves the other worker idle
        # to the end, so the tests marked slow come first (stable: the order is the same on both
        # workers, as xdist requires). Without xdist the order is pytest's own.
        items.sort(key=lambda it: it.get_closest_marker("slow") is None)
