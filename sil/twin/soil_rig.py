"""The single-wheel terramechanics rig on the twin's soil (``scenarios/single-wheel-rig.yaml``).

One wheel of the rover (radius and width of the parameter set) hangs from a carriage that moves
forward at a constant speed (a slide joint whose velocity is held by a stiff velocity servo). The
wheel rides on a free vertical slide under the vertical load ``load_N`` (its own weight plus a
constant downward force), and spins on its axle either at the rate that holds the slip
``slip`` (a stiff velocity servo: ω = v / (r (1 − s))) or under the torque ``torque_Nm``.
The soil acts on it exactly as on the rover (:class:`sil.twin.soil.SoilContact`, the same wrench
through ``xfrc_applied``), with no rigid ground at all.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sil.twin.soil import SoilContact, SoilSettings

__all__ = ["SoilRig", "RIG_COLUMNS"]

# per-step columns of the rig (docs/outputs.md, "Single-wheel rig")
RIG_COLUMNS = ("t", "rig.slip", "rig.sinkage_m", "rig.drawbar_pull_N", "rig.torque_Nm", "rig.load_N", "rig.lateral_N",
               "rig.carriage_speed_mps", "rig.omega_radps", "rig.rut_depth_m")


class SoilRig:
    """Carriage + vertical slide + spinning wheel on soil; :meth:`run` gives the per-step columns."""

    def __init__(self, soil: SoilSettings, r: float, b: float, wheel_mass: float, gravity: float, speed_mps: float,
                 load_N: float, slip: float | None = None, torque_Nm: float | None = None, dt: float = 0.002,
                 spin_inertia: float = 1.0, backend: str = "auto") -> None:
        if (slip is None) == (torque_Nm is None):
            raise ValueError("rig: give exactly one of slip and torque_Nm")
        self.r, self.b, self.v = float(r), float(b), float(speed_mps)
        self.load, self.slip, self.torque = float(load_N), slip, torque_Nm
        z0 = r  # the wheel starts touching the undisturbed surface
        kv_c = 1e6  # [N s/m] carriage servo (stiff: the carriage speed is the rig's, whatever the pull)
        kv_w = 1e5  # [N m s/rad] spin servo in slip mode
        xml = f"""<mujoco><compiler angle="radian" autolimits="true"/>
<option timestep="{dt}" gravity="0 0 {-gravity}" integrator="implicitfast"/>
<worldbody>
<body name="carriage" pos="0 0 {z0}">
  <joint name="x" type="slide" axis="1 0 0"/>
  <inertial pos="0 0 0" mass="50" diaginertia="1 1 1"/>
  <body name="hub">
    <joint name="z" type="slide" axis="0 0 1"/>
    <inertial pos="0 0 0" mass="{wheel_mass / 2}" diaginertia="0.1 0.1 0.1"/>
    <body name="wheel">
      <joint name="spin" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{wheel_mass / 2}" diaginertia="{spin_inertia} {spin_inertia} {spin_inertia}"/>
      <geom type="cylinder" size="{r} {b / 2}" quat="{math.sqrt(0.5)} {math.sqrt(0.5)} 0 0" contype="0" conaffinity="0"/>
    </body>
  </body>
</body></worldbody>
<actuator><velocity name="carriage" joint="x" kv="{kv_c}"/>
<velocity name="spin_v" joint="spin" kv="{kv_w}"/><motor name="spin_t" joint="spin"/></actuator>
</mujoco>"""
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        m = self.m
        self._wheel = m.body("wheel").id
        self._hub = m.body("hub").id
        self.contact = SoilContact(soil, np.array([self._wheel]), -np.ones(m.ngeom, dtype=np.int64), r, b, gravity,
                                   int(m.body_rootid[self._wheel]), backend=backend)  # "python": the reference
        self._extra_load = self.load - wheel_mass * gravity  # [N] pushed down on the hub
        self.wheel_mass, self.g = wheel_mass, gravity

    def _ctrl(self, t: float, ramp_s: float) -> None:
        d = self.d
        v = self.v * min(1.0, t / ramp_s) if ramp_s > 0 else self.v
        d.ctrl[0] = v
        if self.slip is not None:
            d.ctrl[1] = v / (self.r * (1.0 - self.slip)) if self.slip < 1.0 else v / self.r + 1.0
            d.ctrl[2] = 0.0
        else:
            d.ctrl[1] = 0.0
            d.ctrl[2] = self.torque
        if self.slip is None:  # torque mode: no spin servo
            self.m.actuator_gainprm[1, 0] = 0.0
            self.m.actuator_biasprm[1, 2] = 0.0

    def run(self, duration_s: float, ramp_s: float = 1.0, settle_s: float = 1.0) -> dict[str, np.ndarray]:
        """Settle at rest for ``settle_s`` (memoryless soil, the wheel locked to the carriage
        speed 0), ramp the carriage to speed over ``ramp_s``, run to ``duration_s``; per step
        the columns of :data:`RIG_COLUMNS`."""
        m, d = self.m, self.d
        n = int(round(duration_s / m.opt.timestep))
        out = {k: np.zeros(n) for k in RIG_COLUMNS}
        c = self.contact
        c.reset()
        c.memory = False
        for _ in range(int(round(settle_s / m.opt.timestep))):
            d.ctrl[:] = 0.0
            self._step()
        c.memory = True
        d.time = 0.0
        for i in range(n):
            self._ctrl(float(d.time), ramp_s)
            out["t"][i] = d.time
            self._step()
            f, cols = c.force[0], c.cols[0]
            out["rig.slip"][i] = cols[2]
            out["rig.sinkage_m"][i] = cols[0]
            out["rig.rut_depth_m"][i] = cols[1]
            out["rig.drawbar_pull_N"][i] = f[0]
            out["rig.torque_Nm"][i] = cols[3]
            out["rig.load_N"][i] = f[2]
            out["rig.lateral_N"][i] = f[1]
            out["rig.carriage_speed_mps"][i] = d.qvel[0]
            out["rig.omega_radps"][i] = d.qvel[2]
        return out

    def _step(self) -> None:
        m, d = self.m, self.d
        mujoco.mj_step1(m, d)
        self.contact.apply(m, d, add=False)
        d.xfrc_applied[self._hub, 2] = -self._extra_load
        mujoco.mj_step2(m, d)
