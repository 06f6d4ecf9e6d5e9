"""models/lunar_rover in the MuJoCo Menagerie way (LICENSE, scene.xml, a picture, actuator
limits), and the twin's motor limit: MuJoCo's ctrlrange and the twin's clip are one limit."""

from __future__ import annotations

import os

import numpy as np

from sil.twin import Twin, TwinSettings
from sil.twin.mjcf import MOTOR_PEAK_TORQUE_NM

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL_DIR = os.path.join(ROOT, "models", "lunar_rover")


def test_folder_layout():
    for f in ("LICENSE", "README.md", "rover.xml", "scene.xml", "scene_terrain.xml", "lunar_rover.png"):
        assert os.path.isfile(os.path.join(MODEL_DIR, f)), f
    readme = open(os.path.join(MODEL_DIR, "README.md"), encoding="utf-8").read()
    assert "](lunar_rover.png)" in readme and "](LICENSE)" in readme and "`scene.xml`" in readme
    with open(os.path.join(MODEL_DIR, "lunar_rover.png"), "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def _run(tw: Twin, tau: float, steps: int = 300) -> np.ndarray:
    tw.reset()
    for _ in range(steps):
        tw.step(np.full(6, tau), np.zeros(2))
    return np.concatenate([tw.data.qpos, tw.data.qvel])


def test_motor_limit_is_the_models_ctrlrange_and_saturates_exactly():
    lim = 20.0
    limited = Twin(settings=TwinSettings(wheel_torque_limit_Nm=lim))
    m = limited.model
    drives = [m.actuator(f"drive_{w}").id for w in ("FL", "FR", "CL", "CR", "RL", "RR")]
    assert m.actuator_ctrllimited[drives].all()
    np.testing.assert_array_equal(m.actuator_ctrlrange[drives], np.tile([-lim, lim], (6, 1)))
    free = Twin(settings=TwinSettings())
    assert not free.model.actuator_ctrllimited[drives].any()  # no limit in the scenario: none on the drives
    # a demand beyond the limit drives the rover exactly as the limit itself; below it nothing changes
    np.testing.assert_array_equal(_run(limited, 3 * lim), _run(free, lim))
    np.testing.assert_array_equal(_run(limited, 0.5 * lim), _run(free, 0.5 * lim))
    assert not np.array_equal(_run(free, 3 * lim), _run(free, lim))  # the limit binds at 3x
    assert MOTOR_PEAK_TORQUE_NM > 0
