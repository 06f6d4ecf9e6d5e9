"""Fixtures shared by the test files: the SIL harness on the test doubles of tests/sil_fakes.py."""

from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def fakes(monkeypatch):
    """``sil.scenario.adapters`` builds the straight-line test plant and the ramp controller (jerk 0.2
    m/s³) for every scenario: the CLI runs in this process without MuJoCo or the real controller."""
    from sil.scenario import adapters
    from sil_fakes import LinePlant, RampController

    monkeypatch.setattr(adapters, "build_plant", lambda sc: LinePlant(sc.params, sc.spec.sim.dt_s))
    monkeypatch.setattr(adapters, "build_controller", lambda sc, traj=None: RampController(sc.params, jerk=0.2))


# Fixtures of module or session scope that each worker may build for itself (cheap, or meant to
# be measured where the test runs); every other one is an expensive shared run.
PER_WORKER_FIXTURES = {"good_validate_cpu_s"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist loadgroup``, pyproject.toml) the tests that share a module- or
    session-scoped fixture run on one worker, so that its run is made once, not once per worker:
    each such test gets ``xdist_group("<module>::<fixture>")`` (the first such fixture by name)
    unless it names a group itself."""
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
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
