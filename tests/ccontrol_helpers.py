"""Helpers of the C-core tests (tests/test_ccontrol*.py, tests/test_controller_core_setting.py): the
shared case-1 setup, random controller inputs, an entry-by-entry comparison, and Parquet tables
compared bit for bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rovertrac.control_law import LawState
from rovertrac.controller import ControllerState
from rovertrac.measurement import Measurement
from rovertrac.observer import ObserverState
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionState
from rovertrac.trajectory import build_trajectory, thesis_qhat0


def case_setup():
    """(params, trajectory): the thesis-ch5 rover on a 21 s constant-acceleration drive with a 0.2 rad
    steering trapezoid at 0.1 s (straight and turning states both)."""
    p = builtin("thesis-ch5")
    traj = build_trajectory(p, [{"kind": "const_accel", "duration_s": 21.0, "accel_mps2": 0.3}],
                            [{"kind": "trapezoid", "t_start_s": 0.1, "rise_s": 0.1, "hold_s": 0.2, "fall_s": 0.1,
                              "angle_rad": 0.2}], t_end_s=21.0, qhat0=thesis_qhat0(p), dt_s=0.01)
    return p, traj


def assert_tables_bit_identical(a, b) -> None:
    """Two pyarrow tables with the same columns: float columns equal as bit patterns (NaN included),
    the others equal."""
    assert a.column_names == b.column_names and a.num_rows == b.num_rows
    for name in a.column_names:
        x, y = a[name].to_numpy(zero_copy_only=False), b[name].to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), name  # bit patterns, NaN included
        else:
            assert np.array_equal(x, y), name


def random_input(rng: np.random.Generator, straight: bool = False) -> tuple[ControllerState, Measurement]:
    """A controller state and a measurement drawn over the operating range (SI units): yaw in
    ±π, δp in ±0.5 rad (exactly 0, or inside the straight threshold, with ``straight``), wheel
    rates ±4 rad/s, roll/pitch ±0.25 rad, law integrals ±0.5, an observer started or not."""
    dp = 0.0 if straight and rng.random() < 0.5 else (rng.uniform(-5e-4, 5e-4) if straight else rng.uniform(-0.5, 0.5))
    meas = Measurement(t=rng.uniform(0.0, 20.0), base_xy=rng.uniform(-5.0, 5.0, 2), yaw=rng.uniform(-math.pi, math.pi),
                       base_vel_xy=rng.uniform(-1.0, 1.0, 2), yaw_rate=rng.uniform(-0.5, 0.5),
                       wheel_angle=rng.uniform(-50.0, 50.0, 6), wheel_rate=rng.uniform(-4.0, 4.0, 6),
                       steer_angle=np.array([dp, rng.uniform(-0.5, 0.5)]), steer_rate=rng.uniform(-0.5, 0.5, 2),
                       roll_pitch=rng.uniform(-0.25, 0.25, 2))
    law = LawState(tuple(rng.uniform(-0.5, 0.5, 2).tolist()), tuple(rng.uniform(-0.5, 0.5, 2).tolist()))
    started = bool(rng.random() < 0.7)
    obs = ObserverState(tuple(rng.uniform(-1.0, 1.0, 2).tolist()), started, tuple(rng.uniform(-1.0, 1.0, 2).tolist()))
    ts = TractionState(obs, tuple(rng.uniform(-0.1, 0.1, 2).tolist()), float(rng.uniform(-10.0, 10.0)),
                       int(rng.integers(0, 1000)))
    return ControllerState(law=law, traction=ts, k=int(rng.integers(0, 1000))), meas


def assert_same(a, b, rtol: float, path: str = "") -> int:
    """a equals b entry by entry: the same types, keys, shapes, read-only flags and text;
    floats and arrays within ``rtol`` relative to max(1, |b|) of the entry. Returns the number
    of float values that differ at all (0: bit for bit)."""
    assert type(a) is type(b), f"{path}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(b, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, path
        assert a.flags.writeable == b.flags.writeable, path
        if a.dtype != object and a.tobytes() == b.tobytes():  # the same bits, NaN too: within any tolerance,
            return 0  # no value differs (the check below would pass; it costs ~0.1 ms an entry)
        scale = max(1.0, float(np.max(np.abs(b)))) if b.size and np.all(np.isfinite(b)) else 1.0
        np.testing.assert_allclose(a, b, rtol=0.0, atol=rtol * scale, err_msg=path)
        return int(np.count_nonzero((a != b) & ~(np.isnan(a) & np.isnan(b))))  # NaN where both are: the same (σ of a model estimate)
    if isinstance(b, dict):
        assert list(a) == list(b), f"{path}: keys {list(a)} vs {list(b)}"
        return sum(assert_same(a[k], b[k], rtol, f"{path}.{k}") for k in b)
    if dataclasses.is_dataclass(b):
        return sum(assert_same(getattr(a, f.name), getattr(b, f.name), rtol, f"{path}.{f.name}")
                   for f in dataclasses.fields(b))
    if isinstance(b, (tuple, list)):
        assert len(a) == len(b), path
        return sum(assert_same(x, y, rtol, f"{path}[{i}]") for i, (x, y) in enumerate(zip(a, b)))
    if isinstance(b, float):
        if math.isnan(b):
            assert math.isnan(a), path
            return 0
        assert abs(a - b) <= rtol * max(1.0, abs(b)), f"{path}: {a!r} vs {b!r}"
        return int(a != b)
    assert a == b, f"{path}: {a!r} vs {b!r}"
    return 0
