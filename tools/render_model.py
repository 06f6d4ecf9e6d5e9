#!/usr/bin/env python3
"""Render the lunar-rover model (``models/lunar_rover/scene.xml``, ``home`` keyframe) to a PNG
with MuJoCo's offscreen renderer.

``MUJOCO_GL=egl python tools/render_model.py [--out models/lunar_rover/lunar_rover.png]``
(headless: EGL, or ``MUJOCO_GL=osmesa`` with an OSMesa library; on a desktop the default GLFW).
"""

from __future__ import annotations

import argparse
import os

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL = os.path.join(HERE, "models", "lunar_rover", "scene.xml")


def render(path: str = MODEL, width: int = 800, height: int = 500) -> np.ndarray:
    """(height, width, 3) uint8 image of the model at its ``home`` keyframe, seen from the front left."""
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 640), max(height, 480)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.1, 0.0, 0.3)
    cam.distance, cam.azimuth, cam.elevation = 3.6, 215.0, -30.0  # front left, looking back and down
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0  # no IMU site marker
    with mujoco.Renderer(m, height, width) as r:
        r.update_scene(d, camera=cam, scene_option=opt)
        return r.render()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(HERE, "models", "lunar_rover", "lunar_rover.png"))
    args = ap.parse_args(argv)
    import matplotlib.image as mpimg

    mpimg.imsave(args.out, render())
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
