"""MJCF text of the lunar-rover twin as a pure function of the parameter set.

Used by ``tools/generate_model.py`` (writes ``models/lunar_rover/*.xml``) and by
:mod:`sil.twin.build` (compiles per-scenario models). Same parameters, identical bytes.

Layout follows MuJoCo Menagerie: ``<compiler angle="radian" autolimits="true"/>``, nested
default classes, visual geoms in group 2 and collision geoms in group 3, a ``home`` keyframe.
Every modelling choice is listed in ``models/lunar_rover/README.md``.

Body tree (body frame = middle of the centre axle at axle height, REP-103)::

    chassis (free joint; mass mr, yaw inertia Jr at (xcm, ycm, zcm))
      <W>_wheel  mass mw, inertia (Jwz, Jwy, Jwz), three joints applied in order:
                 susp_<W>  slide along chassis z (spring k, damper c)
                 steer_<W> hinge about z (front wheels only)
                 spin_<W>  hinge about the (steered) wheel y axis

MuJoCo rejects massless intermediate bodies, and the thesis puts all of a wheel's mass and
inertia in one rigid wheel (Appendix A), so the joints share the wheel body. MuJoCo applies
the joints of one body in order, each axis turned by the previous ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rovertrac.model.full import ackermann
from rovertrac.params import RoverParams
from rovertrac.wheels import WHEELS

# Modelling choices not in the thesis (all listed in the README with their effect).
CHASSIS_BOX = (1.9, 0.9, 0.3)  # [m] visual/collision box of the chassis (length, width, height)
CHASSIS_CLEARANCE = 0.05  # [m] chassis box bottom above the axle plane
SUSPENSION_TRAVEL = 0.1  # [m] slide-joint range +/- (bump stops)
CONTACT_SOLREF = (0.02, 1.0)  # MuJoCo default, written down
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo default, written down
ACKERMANN_SOLREF = (0.002, 1.0)  # stiff coupling (2 dt at 1 ms)
ACKERMANN_FIT_RANGE = 0.6  # [rad] range of the quartic written to the XML (refit at run time)
IMPRATIO = 10.0  # elliptic cone: friction regulariser R_t = R_n / impratio (mujoco.md: creep)
TERRAIN_SEED = 0  # procedural terrain of scene_terrain.xml
TERRAIN_SIZE_M = 16.0  # [m] side of the square heightfield
TERRAIN_CELL_M = 0.25  # [m] cell size (>= 0.2 m for cylinder wheels, mujoco.md)
TERRAIN_AMPLITUDE_M = 0.05  # [m] peak-to-peak height of the procedural terrain
TERRAIN_FLAT_RADIUS_M = 2.0  # [m] flat disc around the start pose
# [N m] peak torque of each wheel motor in the committed model files (ctrlrange/forcerange of the
# drive motors). The thesis gives no motor; this is the limit of the shipped scenario
# thesis-ch5-case2 (above the 86 N m a wheel transmits at mu 0.9 on its static load). A
# scenario's own controller.torque_limit_Nm replaces it in the twin it builds; without one the
# twin's motors are unlimited.
MOTOR_PEAK_TORQUE_NM = 100.0
# [N m] peak torque of each steering motor (ctrlrange/forcerange of steer_FL, steer_FR), in every
# model. The thesis gives no steering motor; 50 N m is above the 21.4 N m at which the rim
# contacts' steering breaks away (models/lunar_rover/README.md) and 39x the largest steering torque
# of the shipped scenarios (1.27 N m, thesis-ch5-case1 over its 90 s), so it binds in none of them
# and their outputs are unchanged; it bounds the steering action of the Gymnasium env (sil.gym).
STEER_PEAK_TORQUE_NM = 50.0


def fmt(x: float) -> str:
    """Shortest round-trip text of a float (deterministic), ``-0`` written as ``0``."""
    x = float(x)
    if x == 0.0:
        return "0"
    r = repr(x)
    if r.endswith(".0"):
        r = r[:-2]
    return r


def vec(*xs: float) -> str:
    return " ".join(fmt(x) for x in xs)


@dataclass(frozen=True)
class StaticState:
    """Quasi-static rest state of the sprung chassis (rigid chassis on six linear springs)."""

    sag_m: float  # [m] uniform spring compression from the chassis weight
    pitch_rad: float  # [rad] chassis pitch (positive nose down, rotation about +y)
    roll_rad: float  # [rad] chassis roll (rotation about +x)
    spring_force_N: np.ndarray  # (6,) [N] spring force per wheel, FL..RR
    normal_force_N: np.ndarray  # (6,) [N] ground normal force per wheel (spring + wheel weight)
    qsusp_m: np.ndarray  # (6,) [m] slide-joint positions at rest (springref = -sag)


def static_state(p: RoverParams) -> StaticState:
    """Rest state of a rigid chassis on the six springs with equal free lengths.

    Unknowns: heave u, pitch b, roll r; spring i compresses by ``u + x_i b - y_i r`` and pushes
    with ``k_i`` times that. Force and moment balance of the chassis weight ``mr gu`` at
    (xcm, ycm) gives three linear equations. This is the same rigid-body statics as (5.64)-(5.69)
    with τ = 0 and λ = 0.
    """
    g = p.geometry
    k = p.suspension.stiffness6()
    xy = g.wheel_xy()
    x, y = xy[:, 0], xy[:, 1]
    W = p.inertia.mr * p.inertia.gu
    # F_i = k_i (u + x_i b - y_i r); sum F = W; sum F x = W xcm; sum F y = W ycm.
    A = np.array([[k.sum(), (k * x).sum(), -(k * y).sum()],
                  [(k * x).sum(), (k * x * x).sum(), -(k * x * y).sum()],
                  [(k * y).sum(), (k * x * y).sum(), -(k * y * y).sum()]])
    u, b, r = np.linalg.solve(A, np.array([W, W * g.xcm, W * g.ycm]))
    F = k * (u + x * b - y * r)
    return StaticState(sag_m=float(u), pitch_rad=float(math.atan(b)), roll_rad=float(math.atan(r)),
                       spring_force_N=F, normal_force_N=F + p.inertia.ww, qsusp_m=F / k - u)


def damping6(p: RoverParams) -> np.ndarray:
    """[N s/m] damper per wheel, FL..RR: the thesis' validation dampers (§5.5)."""
    return p.suspension.damping6()


def ackermann_polycoef(p: RoverParams, center: float = 0.0, half_width: float = ACKERMANN_FIT_RANGE) -> np.ndarray:
    """Quartic [a0..a4] with δs ≈ Σ a_k δp^k fitted to fA (3.34) on [center ± half_width] (least squares)."""
    xs = np.linspace(center - half_width, center + half_width, 41)
    ys = np.array([ackermann(p, float(v))[0] for v in xs])
    # fit on the window mapped to [-1, 1] (well conditioned far from 0), then expand to powers of δp
    return np.polynomial.Polynomial.fit(xs, ys, 4).convert().coef


def procedural_heights(seed: int, n: int, cell_m: float, amplitude_m: float, flat_radius_m: float) -> np.ndarray:
    """(n, n) [m] seeded smooth random terrain, zero-mean-ish, flat (0) inside ``flat_radius_m``.

    Sum of 24 random Gaussian bumps and pits (widths 0.6-2 m) on the grid, scaled to the
    peak-to-peak ``amplitude_m``, blended to 0 around the origin with a smooth step.
    """
    rng = np.random.default_rng(seed)
    half = 0.5 * (n - 1) * cell_m
    c = np.linspace(-half, half, n)
    X, Y = np.meshgrid(c, c)  # row = y, col = x (MuJoCo hfield layout)
    h = np.zeros_like(X)
    for _ in range(24):
        cx, cy = rng.uniform(-half, half, 2)
        w = rng.uniform(0.6, 2.0)
        a = rng.uniform(-1.0, 1.0)
        h += a * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * w * w))
    r = np.hypot(X, Y)
    s = np.clip((r - flat_radius_m) / 1.5, 0.0, 1.0)
    h *= s * s * (3 - 2 * s)
    span = h.max() - h.min()
    if span > 0:
        h = (h - h.min()) / span * amplitude_m
    # shift so the flat start disc is at height 0
    h0 = h[n // 2, n // 2]
    return h - h0


def rover_xml(p: RoverParams, wheel_torque_limit_Nm: float | None = None) -> str:
    """The robot (``rover.xml``). ``wheel_torque_limit_Nm``: the drive motors' ``ctrlrange`` and
    ``forcerange`` ± this [N m] (None: unlimited). The steering motors are limited to
    ± :data:`STEER_PEAK_TORQUE_NM`."""
    g, m, s = p.geometry, p.inertia, p.suspension
    st = static_state(p)
    k6 = s.stiffness6()
    c6 = damping6(p)
    xy = g.wheel_xy()
    Rw, hw = g.Rw, 0.5 * g.wheel_width
    # chassis roll/pitch inertia: the thesis gives only the yaw inertia Jr. Split like a box of
    # CHASSIS_BOX scaled to Jr (keeps the triangle inequality Ixx + Iyy >= Izz).
    lx, ly, lz = CHASSIS_BOX
    scale = m.Jr / (lx * lx + ly * ly)
    Ixx, Iyy = scale * (ly * ly + lz * lz), scale * (lx * lx + lz * lz)
    poly = ackermann_polycoef(p)
    cq = math.sqrt(0.5)
    out: list[str] = []
    w = out.append
    w(f'<mujoco model="lunar_rover">')
    w(f'  <!-- Generated by tools/generate_model.py from parameter set "{p.name}". Do not edit by hand. -->')
    w('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>')
    w(f'  <option timestep="0.001" gravity="0 0 {fmt(-m.gu)}" integrator="Euler" cone="elliptic" '
      f'impratio="{fmt(IMPRATIO)}" solver="Newton" iterations="100" tolerance="1e-10"/>')
    w('  <default>')
    w('    <default class="rover">')
    w('      <joint armature="0" frictionloss="0" damping="0"/>')
    w('      <motor ctrllimited="false" gear="1"/>')
    w('      <default class="visual">')
    w('        <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.75 0.75 0.72 1"/>')
    w('      </default>')
    w('      <default class="collision">')
    w(f'        <geom group="3" contype="2" conaffinity="1" condim="3" friction="{fmt(p.friction.mu_long[0])} 0.005 0.0001" '
      f'solref="{vec(*CONTACT_SOLREF)}" solimp="{vec(*CONTACT_SOLIMP)}" margin="0" gap="0"/>')
    w('        <default class="wheel_collision">')
    w(f'          <geom type="cylinder" size="{vec(Rw, hw)}" quat="{vec(cq, cq, 0, 0)}"/>')
    w('        </default>')
    w('      </default>')
    for axle, idx in (("front", 0), ("centre", 2), ("rear", 4)):
        w(f'      <default class="suspension_{axle}">')
        w(f'        <joint type="slide" axis="0 0 1" stiffness="{fmt(k6[idx])}" damping="{fmt(c6[idx])}" '
          f'springref="{fmt(-st.sag_m)}" range="{vec(-SUSPENSION_TRAVEL, SUSPENSION_TRAVEL)}"/>')
        w('      </default>')
    w('      <default class="steer">')
    w('        <joint type="hinge" axis="0 0 1"/>')
    w('      </default>')
    w('      <default class="spin">')
    w('        <joint type="hinge" axis="0 1 0"/>')
    w('      </default>')
    w('    </default>')
    w('  </default>')
    w('  <worldbody>')
    w(f'    <body name="chassis" pos="{vec(0, 0, Rw)}" childclass="rover">')
    w('      <freejoint name="base"/>')
    w(f'      <inertial pos="{vec(g.xcm, g.ycm, g.zcm)}" mass="{fmt(m.mr)}" diaginertia="{vec(Ixx, Iyy, m.Jr)}"/>')
    w('      <site name="imu" pos="0 0 0" size="0.02"/>')
    zc = CHASSIS_CLEARANCE + 0.5 * lz
    xc = 0.5 * (g.L - g.L0)
    w(f'      <geom name="chassis_visual" class="visual" type="box" size="{vec(0.5 * lx, 0.5 * ly, 0.5 * lz)}" pos="{vec(xc, 0, zc)}"/>')
    w(f'      <geom name="chassis_collision" class="collision" type="box" size="{vec(0.5 * lx, 0.5 * ly, 0.5 * lz)}" pos="{vec(xc, 0, zc)}"/>')
    axles = {"F": "front", "C": "centre", "R": "rear"}
    for i, name in enumerate(WHEELS):
        x, y = xy[i]
        w(f'      <body name="{name}_wheel" pos="{vec(x, y, 0)}">')
        w(f'        <joint name="susp_{name}" class="suspension_{axles[name[0]]}"/>')
        if name[0] == "F":
            w(f'        <joint name="steer_{name}" class="steer"/>')
        w(f'        <joint name="spin_{name}" class="spin"/>')
        w(f'        <inertial pos="0 0 0" mass="{fmt(m.mw)}" diaginertia="{vec(m.Jwz, m.Jwy, m.Jwz)}"/>')
        w(f'        <geom name="{name}_visual" class="visual" type="cylinder" size="{vec(Rw, hw)}" quat="{vec(cq, cq, 0, 0)}" rgba="0.3 0.3 0.3 1"/>')
        w(f'        <geom name="{name}_collision_a" class="wheel_collision"/>')
        w(f'        <geom name="{name}_collision_b" class="wheel_collision"/>')
        w('      </body>')
    w('    </body>')
    w('  </worldbody>')
    w('  <equality>')
    w(f'    <joint name="ackermann" joint1="steer_FR" joint2="steer_FL" polycoef="{vec(*poly)}" solref="{vec(*ACKERMANN_SOLREF)}"/>')
    w('  </equality>')
    w('  <actuator>')
    lim = ""
    if wheel_torque_limit_Nm is not None:
        r = vec(-wheel_torque_limit_Nm, wheel_torque_limit_Nm)
        lim = f' ctrllimited="true" ctrlrange="{r}" forcelimited="true" forcerange="{r}"'
    for name in WHEELS:
        w(f'    <motor name="drive_{name}" class="rover" joint="spin_{name}"{lim}/>')
    rs = vec(-STEER_PEAK_TORQUE_NM, STEER_PEAK_TORQUE_NM)
    for name in ("FL", "FR"):
        w(f'    <motor name="steer_{name}" class="rover" joint="steer_{name}" ctrllimited="true" ctrlrange="{rs}" '
          f'forcelimited="true" forcerange="{rs}"/>')
    w('  </actuator>')
    w('  <sensor>')
    w('    <gyro name="imu_gyro" site="imu"/>')
    w('    <accelerometer name="imu_accel" site="imu"/>')
    for name in WHEELS:
        w(f'    <contact name="contact_{name}" body2="{name}_wheel" data="found force pos" reduce="netforce"/>')
    w('  </sensor>')
    # home: chassis at axle height Rw, pitched/rolled to the spring equilibrium, wheels on z = 0.
    b, r = st.pitch_rad, st.roll_rad
    qb = quat_mul((math.cos(b / 2), 0.0, math.sin(b / 2), 0.0), (math.cos(r / 2), math.sin(r / 2), 0.0, 0.0))
    qpos = [0.0, 0.0, Rw, *qb]
    for i, name in enumerate(WHEELS):
        qpos.append(home_slide(p, st, i))
        if name[0] == "F":
            qpos.append(0.0)
        qpos.append(0.0)
    w('  <keyframe>')
    w(f'    <key name="home" qpos="{vec(*qpos)}"/>')
    w('  </keyframe>')
    w('</mujoco>')
    return "\n".join(out) + "\n"


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def home_slide(p: RoverParams, st: StaticState, i: int) -> float:
    """Slide position that puts wheel i's centre at z = Rw with the chassis at z = Rw, pitched and rolled."""
    x, y = p.geometry.wheel_xy()[i]
    b, r = st.pitch_rad, st.roll_rad
    # chassis rotation R = Ry(b) Rx(r); wheel mount at R (x, y, 0) + q R e_z; solve z = 0 offset
    Rz_row = (-math.sin(b), math.cos(b) * math.sin(r), math.cos(b) * math.cos(r))
    z_mount = Rz_row[0] * x + Rz_row[1] * y
    return -z_mount / Rz_row[2]


def scene_xml(p: RoverParams) -> str:
    """The flat scene (``scene.xml``, the Menagerie name): the rover on a plane."""
    return _scene(p, "lunar_rover flat", [
        '    <geom name="terrain" type="plane" size="0 0 0.05" material="ground" contype="1" conaffinity="2" condim="3" group="0"/>'],
        [])


def scene_terrain_xml(p: RoverParams) -> str:
    n = int(round(TERRAIN_SIZE_M / TERRAIN_CELL_M)) + 1
    h = procedural_heights(TERRAIN_SEED, n, TERRAIN_CELL_M, TERRAIN_AMPLITUDE_M, TERRAIN_FLAT_RADIUS_M)
    hmin, hmax = float(h.min()), float(h.max())
    elev = (h - hmin) / (hmax - hmin)
    half = 0.5 * TERRAIN_SIZE_M
    rows = [" ".join(f"{v:.6f}" for v in row) for row in elev]
    asset = [f'    <hfield name="terrain" nrow="{n}" ncol="{n}" size="{vec(half, half, hmax - hmin, 0.5)}"',
             '      elevation="' + "\n        ".join(rows) + '"/>']
    body = [f'    <geom name="terrain" type="hfield" hfield="terrain" pos="{vec(0, 0, hmin)}" material="ground" '
            'contype="1" conaffinity="2" condim="3" group="0"/>']
    return _scene(p, "lunar_rover terrain", body, asset,
                  comment=f"procedural heightfield: seed {TERRAIN_SEED}, {TERRAIN_SIZE_M} m square, cell {TERRAIN_CELL_M} m, "
                          f"amplitude {TERRAIN_AMPLITUDE_M} m, flat radius {TERRAIN_FLAT_RADIUS_M} m")


def _scene(p: RoverParams, model: str, body: list[str], asset: list[str], comment: str = "") -> str:
    out = [f'<mujoco model="{model}">',
           f'  <!-- Generated by tools/generate_model.py from parameter set "{p.name}". Do not edit by hand. -->']
    if comment:
        out.append(f"  <!-- {comment} -->")
    out += ['  <include file="rover.xml"/>',
            '  <visual>',
            '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
            '    <global azimuth="120" elevation="-20"/>',
            '  </visual>',
            '  <asset>',
            '    <texture name="grid" type="2d" builtin="checker" rgb1="0.45 0.45 0.45" rgb2="0.55 0.55 0.55" width="300" height="300" mark="edge" markrgb="0.3 0.3 0.3"/>',
            '    <material name="ground" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>',
            *asset,
            '  </asset>',
            '  <worldbody>',
            '    <light pos="0 0 10" dir="0 0 -1" directional="true"/>',
            *body,
            '  </worldbody>',
            '</mujoco>']
    return "\n".join(out) + "\n"


def generate(p: RoverParams) -> dict[str, str]:
    """File name -> text of every generated model file."""
    return {"rover.xml": rover_xml(p, MOTOR_PEAK_TORQUE_NM), "scene.xml": scene_xml(p), "scene_terrain.xml": scene_terrain_xml(p)}
