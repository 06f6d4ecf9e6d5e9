"""The trajectories ``sil.scenario.adapters.build_trajectory`` keeps by their inputs: a campaign's
runs in one worker share one, which changes no output bit; other inputs get their own."""

from __future__ import annotations

import os

import numpy as np
import pytest

from sil.run import loop
from sil.scenario import adapters, load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE1 = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")


def _sc(*sets: str):
    return load_scenario(CASE1, variant="optimal", sets=["sim.duration_s=1.5", *sets])


def test_the_same_inputs_give_the_same_trajectory_and_other_inputs_their_own():
    adapters._trajectory_memo.clear()
    a = adapters.build_trajectory(_sc().spec, _sc().params)
    assert adapters.build_trajectory(_sc("sim.seed=7").spec, _sc().params) is a  # the seed is no input of it
    b = adapters.build_trajectory(_sc("sim.duration_s=1.6").spec, _sc().params)
    c = adapters.build_trajectory(_sc("trajectory.v0_mps=0.01").spec, _sc().params)
    assert b is not a and c is not a and b.t_end == 1.6
    assert len(adapters._trajectory_memo) == adapters.TRAJECTORY_MEMO_SIZE  # the oldest (a) is gone
    assert adapters.build_trajectory(_sc().spec, _sc().params) is not a
    assert adapters.build_trajectory(_sc().spec, _sc().params, check_only=True) is None


def test_a_run_on_a_kept_trajectory_is_bit_identical_to_one_on_a_fresh_one():
    adapters._trajectory_memo.clear()
    fresh = loop.run(_sc(), None, recording=False, progress=False)
    assert len(adapters._trajectory_memo) == 1
    kept = loop.run(_sc(), None, recording=False, progress=False)  # the memo's trajectory, its blocks built
    assert fresh.status == kept.status == "ok"
    assert fresh.columns.keys() == kept.columns.keys()
    for k, v in fresh.columns.items():
        w = kept.columns[k]
        if v.dtype.kind == "f":
            assert np.array_equal(v.view(np.uint64), w.view(np.uint64)), k
        else:
            assert np.array_equal(v, w), k


def test_an_invalid_trajectory_is_refused_every_time_and_not_kept():
    adapters._trajectory_memo.clear()
    sc = _sc()  # validation refuses a backward speed: make one past it
    tr = sc.spec.trajectory
    seg = tr.speed_segments[0].model_copy(update={"gain_mps_per_s": -1.0})
    spec = sc.spec.model_copy(update={"trajectory": tr.model_copy(update={"speed_segments": [seg, *tr.speed_segments[1:]]})})
    for _ in range(2):
        with pytest.raises(adapters.TrajectoryBuildError, match="speed_segments"):
            adapters.build_trajectory(spec, sc.params)
    assert not adapters._trajectory_memo
