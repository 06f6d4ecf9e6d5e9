"""A one-wheel test rig for the friction override (breakaway and skid checks).

A wheel-shaped body (two coincident cylinder collision geoms, axle along its y axis, as on the
rover) on a plane. It can translate (slide x, y, z) but not rotate, so a push measures the
friction region of the contact, not rolling. Used by ``tests/test_twin_friction.py``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sil.twin.override import ContactOverride, rebuild_constraints

__all__ = ["WheelRig", "cone_limit"]


def cone_limit(cone: str, mu_long: float, mu_lat: float, normal: float, push_angle_rad: float) -> float:
    """[N] breakaway force magnitude along a push at ``push_angle_rad`` from the wheel's long axis.

    box: min(mu_long N / |cos|, mu_lat N / |sin|); elliptic: N / hypot(cos/mu_long, sin/mu_lat);
    pyramidal (diamond): N / (|cos|/mu_long + |sin|/mu_lat).
    """
    c, s = abs(math.cos(push_angle_rad)), abs(math.sin(push_angle_rad))
    c = 0.0 if c < 1e-12 else c
    s = 0.0 if s < 1e-12 else s
    if cone == "box":
        lim = [mu_long * normal / c if c > 0 else math.inf, mu_lat * normal / s if s > 0 else math.inf]
        return min(lim)
    if cone == "elliptic":
        return normal / math.hypot(c / mu_long, s / mu_lat) if mu_lat > 0 or s == 0 else 0.0
    if cone == "pyramidal":
        return normal / (c / mu_long + (s / mu_lat if s > 0 else 0.0))
    raise ValueError(cone)


class WheelRig:
    """One non-rotating wheel of radius ``Rw`` and mass ``mass`` at yaw ``heading_rad`` on a plane."""

    def __init__(self, cone: str, mu_long: float, mu_lat: float, heading_rad: float, mass: float = 40.0,
                 Rw: float = 0.2, width: float = 0.15, gravity: float = 1.632, dt: float = 0.001,
                 tread_slices: int = 0, roll_rad: float = 0.0) -> None:
        c, s = math.cos(heading_rad / 2), math.sin(heading_rad / 2)
        cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)  # a fixed roll about the wheel's long axis
        cq = math.sqrt(0.5)
        cone_opt = "pyramidal" if cone == "pyramidal" else "elliptic"
        geom_b = '' if cone != "box" else f'<geom name="b" type="cylinder" size="{Rw} {width / 2}" quat="{cq} {cq} 0 0" condim="3"/>'
        xml = f"""<mujoco><compiler angle="radian" autolimits="true"/>
<option timestep="{dt}" gravity="0 0 {-gravity}" cone="{cone_opt}" impratio="10" integrator="Euler"/>
<worldbody><geom name="floor" type="plane" size="0 0 1" condim="3"/>
<body name="wheel" pos="0 0 {Rw}" quat="{c * cr} {c * sr} {s * sr} {s * cr}">
<joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/><joint name="z" type="slide" axis="0 0 1"/>
<inertial pos="0 0 0" mass="{mass}" diaginertia="1 1 1"/>
<geom name="a" type="cylinder" size="{Rw} {width / 2}" quat="{cq} {cq} 0 0" condim="3"/>{geom_b}
</body></worldbody>
<sensor><contact name="f" body2="wheel" data="found force" reduce="netforce"/></sensor></mujoco>"""
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        gw = -np.ones(self.m.ngeom, dtype=np.int64)
        gs = np.zeros(self.m.ngeom)
        gw[self.m.geom("a").id], gs[self.m.geom("a").id] = 0, 1.0
        if cone == "box":
            gw[self.m.geom("b").id], gs[self.m.geom("b").id] = 0, -1.0
        self.override = ContactOverride(gw, gs, [self.m.body("wheel").id], [mu_long], [mu_lat], cone, np.zeros((0, 6)),
                                        tread_slices=tread_slices, wheel_radius=Rw, wheel_half_width=width / 2)
        self.heading = heading_rad
        self.normal = mass * gravity

    def step(self) -> None:
        m, d = self.m, self.d
        mujoco.mj_step1(m, d)
        if self.override.apply(m, d):
            rebuild_constraints(m, d)
        mujoco.mj_step2(m, d)

    def push(self, push_angle_rad: float, force: float, settle_s: float = 0.3, push_s: float = 0.5) -> tuple[float, np.ndarray]:
        """Settle, then push with a constant force at ``push_angle_rad`` in wheel axes.

        Returns (final planar speed [m/s], mean contact force (3,) in wheel axes over the last 0.1 s).
        """
        m, d = self.m, self.d
        mujoco.mj_resetData(m, d)
        for _ in range(int(settle_s / m.opt.timestep)):
            self.step()
        # the slide axes turn with the body: joints x, y are the wheel's long and lat axes
        d.qfrc_applied[:2] = force * math.cos(push_angle_rad), force * math.sin(push_angle_rad)
        n = int(push_s / m.opt.timestep)
        acc = []
        ch, sh = math.cos(self.heading), math.sin(self.heading)
        for k in range(n):
            self.step()
            if k >= n - 100:
                f = d.sensordata[1:4]
                acc.append([ch * f[0] + sh * f[1], -sh * f[0] + ch * f[1], f[2]])
        d.qfrc_applied[:] = 0
        return float(np.hypot(d.qvel[0], d.qvel[1])), np.mean(acc, axis=0)
