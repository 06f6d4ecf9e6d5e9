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
