"""The desired trajectory's C integration (``rc_traj_block`` and ``rc_traj_check`` of
rovertrac/_ccontrol.c) against the Python reference in rovertrac/trajectory.py.

The C core is a transcription of the reference in the same order of operations (built without
fused multiply-add, numpy's 2x2 products rounded as this numpy rounds them), so every array,
every interval's record and every sample must be the same to the bit (no tolerance), on
random profiles of every segment kind, over several blocks and in any order of access; a
profile the reference refuses must give the same error with the same message."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rovertrac.trajectory as tj
from rovertrac import ccontrol
from rovertrac.params import builtin

ARRAYS = ("q", "eta", "speed", "y_d", "yd_dot", "yd_ddot", "qhat", "theta", "delta_s")


def _core_or_skip():
    core = tj._c_core()
    if core is None:
        pytest.skip(f"no C integration here: {ccontrol.unavailable_reason() or 'numpy matmul rounds neither known way'}")
    return core


def _random_profile(rng):
    """(speed segments, steer segments, t_end, dt, v0): every speed kind, trapezoids of both signs,
    corners off the grid, long enough for three blocks at dt = 0.01."""
    v0 = float(rng.uniform(0.2, 0.6))
    speed = [{"kind": "const_accel", "duration_s": float(rng.uniform(1, 6)), "accel_mps2": float(rng.uniform(0.0, 0.2))},
             {"kind": "sin_growing", "duration_s": float(rng.uniform(2, 6)), "gain_mps2_per_s": float(rng.uniform(0.001, 0.01)),
              "period_s": float(rng.uniform(1.5, 4))},
             {"kind": "hold", "duration_s": float(rng.uniform(0.5, 3))},
             {"kind": "sin2_speed", "duration_s": float(rng.uniform(2, 6)), "gain_mps_per_s": float(rng.uniform(0.01, 0.05)),
              "period_s": float(rng.uniform(2, 8))},
             {"kind": "const_accel", "duration_s": float(rng.uniform(1, 3)), "accel_mps2": float(rng.uniform(-0.05, 0.0))}]
    steer, t = [], float(rng.uniform(0.3, 3))
    for _ in range(3):
        seg = {"kind": "trapezoid", "t_start_s": t, "rise_s": float(rng.uniform(0.2, 2)), "hold_s": float(rng.uniform(0, 3)),
               "fall_s": float(rng.uniform(0.2, 2))}
        angle = float(rng.uniform(0.05, 0.25)) * (-1.0) ** len(steer)  # alternating: |δp| stays below 0.25 rad
        if rng.random() < 0.5:
            seg["angle_rad"] = angle
        else:
            seg["rate_rad_s"] = angle / (seg["hold_s"] + 0.5 * (seg["rise_s"] + seg["fall_s"]))
        steer.append(seg)
        t += seg["rise_s"] + seg["hold_s"] + seg["fall_s"] + float(rng.uniform(0, 3))
    return speed, steer, float(rng.uniform(12, 18)), float(rng.choice([0.01, 0.0125, 0.02 / 3])), v0


@pytest.mark.parametrize("seed", range(6))
def test_the_c_integration_is_the_reference_bit_for_bit(seed, monkeypatch):
    _core_or_skip()
    monkeypatch.setattr(tj, "BLOCK_SEGMENTS", 300)  # several blocks, and their checkpoints, on a short grid
    rng = np.random.default_rng(seed)
    params = builtin(("thesis-ch4", "thesis-ch5", "thesis-ch5-case2")[seed % 3])
    speed, steer, t_end, dt, v0 = _random_profile(rng)
    kw = dict(t_end_s=t_end, dt_s=dt, v0_mps=v0)
    c = tj.build_trajectory(params, speed, steer, **kw)
    py = tj.build_trajectory(params, speed, steer, compiled=False, **kw)
    assert c._core is not None and py._core is None
    assert c._nb >= 4  # several blocks: the checkpoints between them are the C core's too
    # samples first, the latest block first (the blocks before it come from the checkpoint pass),
    # then jumps (blocks dropped from the cache and built again), then the grid in order
    ts = np.concatenate((rng.uniform(0.95 * t_end, t_end, 20), rng.uniform(0.0, t_end, 20), c.t[::7]))
    for t in ts:
        assert c.sample_scalars(t) == py.sample_scalars(t), t
    for j in range(c._nb):
        bc, bp = c._block(j), py._block(j)
        assert bc.nodes == bp.nodes
        assert bc.coef == bp.coef  # every interval's 32 numbers
        for name in ("Q", "eta", "speed", "y", "yd", "ydd"):
            assert np.array_equal(getattr(bc, name), getattr(bp, name)), (j, name)
    for name in ARRAYS:
        assert np.array_equal(getattr(c, name), getattr(py, name)), name


def _error(compiled, params, speed, steer, **kw):
    with pytest.raises(tj.TrajectoryError) as e:
        tj.build_trajectory(params, speed, steer, compiled=compiled, **kw)
    return str(e.value)


@pytest.mark.parametrize("case", ["backward", "steering", "oscillation"])
def test_a_refused_profile_gives_the_reference_error(case):
    _core_or_skip()
    params = builtin("thesis-ch5")
    steer = []
    if case == "backward":  # negative speed late in the grid (past the first block)
        speed = [{"kind": "const_accel", "duration_s": 15.0, "accel_mps2": 0.05},
                 {"kind": "const_accel", "duration_s": 10.0, "accel_mps2": -0.2}]
    elif case == "steering":  # |δp| beyond π/2 on the second trapezoid
        speed = [{"kind": "hold", "duration_s": 20.0}]
        steer = [{"kind": "trapezoid", "t_start_s": 2.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": 0.5},
                 {"kind": "trapezoid", "t_start_s": 12.0, "rise_s": 1.0, "hold_s": 2.0, "fall_s": 1.0, "angle_rad": 1.5}]
    else:  # a growing oscillation whose speed dips below zero
        speed = [{"kind": "sin_growing", "duration_s": 20.0, "gain_mps2_per_s": 0.2, "period_s": 4.0}]
    kw = dict(t_end_s=25.0, dt_s=0.01, v0_mps=0.3)
    msg = _error(True, params, speed, steer, **kw)
    assert msg == _error(False, params, speed, steer, **kw)
    with pytest.raises(tj.TrajectoryError) as e:
        tj.check_trajectory(params, speed, steer, **kw)
    assert str(e.value) == msg


class _Refusing:
    """The C library with ``rc_traj_block`` / ``rc_traj_check`` answering "the reference decides"."""

    def __init__(self, lib):
        self._lib = lib

    def rc_traj_block(self, *a):
        return 1

    def rc_traj_check(self, *a):
        return 1

    def __getattr__(self, name):
        return getattr(self._lib, name)


def test_where_the_core_refuses_the_reference_runs(monkeypatch):
    lib, fma = _core_or_skip()
    monkeypatch.setattr(tj, "_c_core", lambda: (_Refusing(lib), fma))
    rng = np.random.default_rng(11)
    params = builtin("thesis-ch5")
    speed, steer, t_end, dt, v0 = _random_profile(rng)
    a = tj.build_trajectory(params, speed, steer, t_end_s=t_end, dt_s=dt, v0_mps=v0)
    monkeypatch.undo()
    b = tj.build_trajectory(params, speed, steer, t_end_s=t_end, dt_s=dt, v0_mps=v0, compiled=False)
    assert isinstance(a._core[0], _Refusing)
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_no_c_switch_and_the_matmul_probe(monkeypatch):
    lib, fma = _core_or_skip()
    F = np.array([[1.0 + 2.0 ** -30, 3.0 - 2.0 ** -29], [-0.7, 1e-3]])
    e = np.array([0.1 + 2.0 ** -40, 7.0 / 3.0])
    o = np.empty(2)
    lib.rc_matvec2(fma, F.ctypes.data, e.ctypes.data, o.ctypes.data)
    assert np.array_equal(o, F @ e)  # the probed rounding is numpy's on a product it did not see
    assert tj.compiled_reason() is None
    monkeypatch.setenv("ROVERTRAC_NO_C", "1")
    assert tj._c_core() is None and tj.compiled_reason() == "ROVERTRAC_NO_C is set"
    tr = tj.build_trajectory(builtin("thesis-ch5"), [{"kind": "hold", "duration_s": 2.0}], [], t_end_s=2.0, v0_mps=0.2)
    assert tr._core is None and math.isfinite(tr.sample_scalars(1.0)[0])


def test_a_pickled_trajectory_finds_its_own_core():
    import pickle

    _core_or_skip()
    tr = tj.build_trajectory(builtin("thesis-ch5"), [{"kind": "const_accel", "duration_s": 12.0, "accel_mps2": 0.05}], [],
                             t_end_s=12.0, v0_mps=0.1)
    copy = pickle.loads(pickle.dumps(tr))
    assert copy._core is not None and copy.sample_scalars(11.5) == tr.sample_scalars(11.5)  # its second block
    off = pickle.loads(pickle.dumps(tj.build_trajectory(builtin("thesis-ch5"), [], [], t_end_s=1.0, compiled=False)))
    assert off._core is None


class _OtherRounding:
    """The C library with ``rc_matvec2`` one unit in the last place off: a numpy whose 2x2 products
    round neither way the C core knows."""

    def __init__(self, lib):
        import ctypes

        self._lib, self._ctypes = lib, ctypes

        def matvec(mode, F, e, o):
            lib.rc_matvec2(mode, F, e, o)
            out = np.ctypeslib.as_array((ctypes.c_double * 2).from_address(o))
            out[:] = np.nextafter(out, np.inf)

        self.rc_matvec2 = matvec

    def __getattr__(self, name):
        return getattr(self._lib, name)


def test_a_numpy_that_rounds_neither_way_runs_the_reference(monkeypatch):
    lib, _ = _core_or_skip()
    odd = _OtherRounding(lib)
    monkeypatch.setattr(ccontrol, "load", lambda: (odd, None))
    assert tj._matmul_rounding(odd) is None and tj._c_core() is None
    assert tj.compiled_reason() == "numpy's 2x2 products round neither way the C core knows"  # rovertrac --version
    tr = tj.build_trajectory(builtin("thesis-ch5"), [{"kind": "hold", "duration_s": 2.0}], [], t_end_s=2.0, v0_mps=0.2)
    assert tr._core is None
