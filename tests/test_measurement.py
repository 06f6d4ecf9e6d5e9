"""``Measurement.of_arrays``, the twin's per-step constructor: the same Measurement as the
dataclass constructor, bit for bit and read-only, and the constructor's errors for bad parts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rovertrac.measurement import Measurement

SIZES = {"base_xy": 2, "base_vel_xy": 2, "wheel_angle": 6, "wheel_rate": 6, "steer_angle": 2, "steer_rate": 2,
         "gyro": 3, "accel": 3, "roll_pitch": 2, "suspension": 6, "suspension_rate": 6, "wheel_torque": 6}


def _parts(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    kw = {k: rng.normal(size=n) for k, n in SIZES.items()}
    kw["roll_pitch"] = tuple(kw["roll_pitch"].tolist())  # the twin gives a tuple
    kw["wheel_rate"] = kw["wheel_rate"].astype(np.float32)  # cast to float64 as the constructor does
    return kw


@pytest.mark.parametrize("seed", range(5))
def test_of_arrays_is_the_constructor_bit_for_bit(seed):
    kw = _parts(seed)
    a = Measurement(t=1.5, yaw=-0.3, yaw_rate=np.float64(0.01), **kw)
    b = Measurement.of_arrays(1.5, -0.3, np.float64(0.01), **kw)
    for f in dataclasses.fields(Measurement):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert y.shape == x.shape and y.dtype == x.dtype == np.float64, f.name
            assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), f.name
            assert not y.flags.writeable, f.name
            with pytest.raises(ValueError):
                y[0] = 1.0
        else:
            assert type(y) is type(x) is float and y == x, f.name
    assert repr(a) == repr(b)
    kw["base_xy"][0] += 1.0  # the measurement holds its own copy
    assert b.base_xy[0] == a.base_xy[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.yaw = 0.0  # type: ignore[misc]


def test_bad_parts_get_the_constructor_and_its_errors():
    kw = _parts(9)
    kw["base_xy"], kw["base_vel_xy"] = np.zeros(3), np.zeros(1)  # the total is right, the parts are not
    with pytest.raises(ValueError):
        Measurement.of_arrays(0.0, 0.0, 0.0, **kw)
    kw = _parts(9)
    kw["accel"] = np.zeros((1, 3))  # one row of three: the constructor reshapes it, so does this
    m = Measurement.of_arrays(0.0, 0.0, 0.0, **kw)
    assert m.accel.shape == (3,)
    kw["gyro"] = 1.0  # not an array at all
    with pytest.raises((TypeError, ValueError)):
        Measurement.of_arrays(0.0, 0.0, 0.0, **kw)
