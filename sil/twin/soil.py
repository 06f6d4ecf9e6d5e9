"""Bekker–Wong soil under the twin's wheels: the rut grid and the per-wheel soil wrench.

The law is :mod:`rovertrac.terramechanics` (Wong–Reece per wheel). This module gives it a
memory and a place in the override step (mujoco.md): after ``mj_step1`` every wheel that stands
on soil has its rigid contacts excluded (``d.contact.exclude = 1``: not instantiated by
``mj_makeConstraint``), and the soil's force and resisting torque act on the wheel body through
``d.xfrc_applied`` before ``mj_step2`` (explicit in the state the step starts from).

Per wheel, at the state the step starts from (ground plane z = 0, normal n = +z):

* wheel frame: long = axle × n / |axle × n|, lat = n × long (as the rigid truth, sil/twin/twin.py);
* sinkage below the undisturbed surface z = r − z_centre (clipped at 0); the column
  ``truth.sinkage`` is z, ``truth.rut_depth`` the z_p of the rut it meets (read ahead of its entry point);
* v_x, v_y: the wheel centre's velocity along long, lat; ω: the wheel's angular velocity about
  its axle; slip s and the direction of travel κ (``terramechanics.slip_ratio``), tan β = v_y / max(|v_x|, V_EPS);
* ruts: the plastic sinkage z_p (:class:`SoilGrid`) read at each quadrature node's position
  x = ±r sin θ ahead of the bottom point (the sign of the wheel centre's v_x once |v_x| > V_EPS,
  else that of r ω + v_x); a node on undisturbed soil carries the Wong–Reece stress, a node in a
  rut SCM's elastic–plastic stress at the rim's own depth (``terramechanics.wheel_forces``);
* force on the wheel: κ DP long + F_y lat + N n with N = W − R v_n b r sin θ1 (SCM damping R over
  the contact's projected area), couple −κ T about the axle (Wong–Reece's T is the moment of the
  shear about the axle; σ acts through it). All act at the wheel centre.

The grid is a fixed region (``SoilSettings.grid``): bounded memory whatever the run length
(float32, 4 bytes a cell); outside it the soil is undisturbed. A wheel on soil presses the rut
it leaves whenever it has moved a quarter cell or sunk ``PRESS_DZ`` deeper since its last press:
a cell from 1.5 cells to r sin θ1 behind its bottom point (in its direction of motion, so that its
own nodes, which read ahead, never see it) and within b/2 of its mid-plane keeps
max(z_p, d − σ_B(d)/K_e), d = z − (r − √(r² − x²)) (SCM's plastic branch). A following wheel's
nodes meet that rut and answer with SCM's elastic–plastic step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sil.plants.truth import SOIL_COLUMNS
from rovertrac.terramechanics import PRESETS, V_EPS, SoilParams, node_angles, plastic_depth, slip_ratio, wheel_forces

__all__ = ["SoilPatch", "SoilSettings", "SoilGrid", "SoilContact", "SOIL_COLUMNS"]

PRESS_BEHIND_CELLS = 1.5  # a wheel presses the cells this many cells and more behind its bottom point
PRESS_DZ = 1e-4  # [m] a wheel presses its footprint again once it sank this much deeper (or moved cell/4)


@dataclass(frozen=True)
class SoilPatch:
    """Axis-aligned rectangle (world x, y [m]) with its own soil, or rigid ground (``soil=None``)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    soil: SoilParams | None


@dataclass(frozen=True)
class SoilSettings:
    """``model="bekker"``: soil (``soil``) everywhere, or rigid ground with soil patches only
    (``everywhere=False``); later patches win. ``grid``: (x_min, x_max, y_min, y_max) [m] of the
    rut grid, ``cell_m`` its cell. ``settle_s``: before t = 0 the rover is set down on
    memoryless soil for this long (zero torques) and the ruts of its resting wheels are pressed."""

    model: str = "rigid"
    soil: SoilParams = field(default_factory=lambda: PRESETS["lunar-nominal"])
    everywhere: bool = True
    patches: tuple[SoilPatch, ...] = ()
    grid: tuple[float, float, float, float] = (-6.0, 40.0, -3.0, 3.0)
    cell_m: float = 0.01
    settle_s: float = 5.0

    @property
    def on(self) -> bool:
        return self.model == "bekker"


class SoilGrid:
    """Plastic sinkage z_p [m] (below the undisturbed surface) on cells of a fixed region."""

    def __init__(self, x_min: float, x_max: float, y_min: float, y_max: float, cell: float) -> None:
        self.x0, self.y0, self.cell = float(x_min), float(y_min), float(cell)
        self.nx = max(int(math.ceil((x_max - x_min) / cell)), 2)
        self.ny = max(int(math.ceil((y_max - y_min) / cell)), 2)
        self.zp = np.zeros((self.ny, self.nx), dtype=np.float32)

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear z_p at world points (cell centres carry the values); 0 outside the grid."""
        fx = (x - self.x0) / self.cell - 0.5
        fy = (y - self.y0) / self.cell - 0.5
        inside = (fx >= 0) & (fx <= self.nx - 1) & (fy >= 0) & (fy <= self.ny - 1)
        fx = np.clip(fx, 0, self.nx - 1.000001)
        fy = np.clip(fy, 0, self.ny - 1.000001)
        i = fx.astype(np.int64)
        j = fy.astype(np.int64)
        a, b = fx - i, fy - j
        z = self.zp
        v = ((1 - a) * (1 - b) * z[j, i] + a * (1 - b) * z[j, i + 1] + (1 - a) * b * z[j + 1, i] + a * b * z[j + 1, i + 1])
        return np.where(inside, v, 0.0)

    def press(self, bottom: np.ndarray, lon: np.ndarray, z: np.ndarray, x1: np.ndarray, r: float, b: float,
              soils: list[SoilParams]) -> None:
        """Press the ruts of k wheels: bottom points (k, 2), directions of motion (k, 2) (the rut is
        pressed behind), sinkages z (k,), half lengths x1 = r sin θ1 (k,), one soil per wheel."""
        c = self.cell
        for w in range(len(z)):
            if z[w] <= 0.0:
                continue
            reach = math.hypot(x1[w], 0.5 * b) + c
            i0 = max(int((bottom[w, 0] - reach - self.x0) / c), 0)
            i1 = min(int((bottom[w, 0] + reach - self.x0) / c) + 1, self.nx)
            j0 = max(int((bottom[w, 1] - reach - self.y0) / c), 0)
            j1 = min(int((bottom[w, 1] + reach - self.y0) / c) + 1, self.ny)
            if i0 >= i1 or j0 >= j1:
                continue
            xc = self.x0 + (np.arange(i0, i1) + 0.5) * c
            yc = self.y0 + (np.arange(j0, j1) + 0.5) * c
            dx = xc[None, :] - bottom[w, 0]
            dy = yc[:, None] - bottom[w, 1]
            u = dx * lon[w, 0] + dy * lon[w, 1]  # along the rolling direction
            v = -dx * lon[w, 1] + dy * lon[w, 0]  # along the axle
            # the rut it leaves: behind its bottom point (beyond the bilinear reach of its own nodes, which
            # read ahead of it), where the rim rises out of the soil
            on = (u <= -PRESS_BEHIND_CELLS * c) & (u > -x1[w]) & (np.abs(v) <= 0.5 * b)
            if not on.any():
                continue
            d = z[w] - (r - np.sqrt(np.maximum(r * r - u * u, 0.0)))  # depth of the rim below the surface
            zp = plastic_depth(np.where(on, d, 0.0), soils[w], b)  # SCM plastic branch
            blk = self.zp[j0:j1, i0:i1]
            np.maximum(blk, np.where(on, zp, 0.0).astype(np.float32), out=blk)


class SoilContact:
    """The soil of one twin: which wheels stand on soil, their wrench, truth and the rut grid."""

    def __init__(self, settings: SoilSettings, wheel_body: np.ndarray, geom_wheel: np.ndarray, r: float, b: float,
                 gravity: float, root: int, backend: str = "auto") -> None:
        self.settings = settings
        self.wheel_body = np.asarray(wheel_body, dtype=np.int64)
        self.geom_wheel = np.asarray(geom_wheel, dtype=np.int64)
        self.r, self.b, self.g = float(r), float(b), float(gravity)
        self._root = int(root)
        self.grid = SoilGrid(*settings.grid, settings.cell_m)
        self._pressed = np.full((len(self.wheel_body), 3), np.inf)  # (x, y, z) of each wheel's last press
        self._pressed[:, 2] = -np.inf
        nw = len(self.wheel_body)
        self.on_soil = np.zeros(nw, dtype=bool)
        self.force = np.zeros((nw, 3))  # [N] soil force on each wheel in wheel axes [long, lat, normal]
        self.slip_vel = np.zeros((nw, 2))  # [m/s] contact-point velocity [long, lat]
        self.axes = np.zeros((nw, 3, 3))
        self.cols = np.zeros((nw, len(SOIL_COLUMNS)))  # sinkage, rut depth, slip, torque, motion resistance
        self.wrench = np.zeros((nw, 6))  # world [force, torque] applied through xfrc_applied
        if backend not in ("auto", "c", "python"):
            raise ValueError(f"backend must be auto, c or python, got {backend!r}")
        self.c = None  # the C step (sil.twin.cstep.CSoil) on these same arrays, or None: this module's numpy
        if backend != "python":
            from sil.twin import cstep

            lib = cstep.load()
            if lib is None and backend == "c":
                raise RuntimeError("backend 'c': the C soil step is not available: " + (cstep.unavailable_reason() or "?"))
            if lib is not None:
                self.c = cstep.CSoil(lib, self, PRESS_BEHIND_CELLS, PRESS_DZ)
        self.backend = "c" if self.c is not None else "python"
        self._memory = True
        self._add = False

    @property
    def memory(self) -> bool:
        """Press ruts and reload in them (off while the rover is set down and in a readout)."""
        return self._memory

    @memory.setter
    def memory(self, on: bool) -> None:
        self._memory = bool(on)
        if self.c is not None:
            self.c.struct.memory = int(self._memory)

    @property
    def add(self) -> bool:
        """The C step adds the wrench to ``xfrc_applied`` (external forces are set there) instead of setting it."""
        return self._add

    @add.setter
    def add(self, on: bool) -> None:
        self._add = bool(on)
        if self.c is not None:
            self.c.struct.add = int(self._add)

    def reset(self) -> None:
        """Undisturbed soil: no ruts, no press remembered."""
        self.grid.zp[:] = 0.0
        self._pressed[:, :2] = np.inf
        self._pressed[:, 2] = -np.inf
        self.memory = True

    def save(self, path: str) -> None:
        """The rut grid as ``.npz``: ``zp`` (ny, nx) float32 [m] plastic sinkage below the undisturbed
        surface, ``x0``, ``y0`` [m] the grid's corner, ``cell`` [m] (cell (j, i) centred at
        x0 + (i + ½) cell, y0 + (j + ½) cell)."""
        g = self.grid
        with open(path, "wb") as fh:
            np.savez_compressed(fh, zp=g.zp, x0=g.x0, y0=g.y0, cell=g.cell)

    def soil_at(self, x: np.ndarray, y: np.ndarray) -> list[SoilParams | None]:
        """The soil (None: rigid) at each point: the base ground, then the patches, later winning."""
        s = self.settings
        out: list[SoilParams | None] = [s.soil if s.everywhere else None] * len(x)
        for p in s.patches:
            for k in range(len(x)):
                if p.x_min <= x[k] <= p.x_max and p.y_min <= y[k] <= p.y_max:
                    out[k] = p.soil
        return out

    def compute(self, d) -> None:
        """The soil state and wrench of every wheel at the state of ``d`` (after mj_step1 / kinematics)."""
        if self.c is not None:
            self.c.compute(d)
            return
        r, b = self.r, self.b
        wb = self.wheel_body
        pc = d.xpos[wb]  # wheel centres (world)
        axle = d.xmat[wb][:, [1, 4, 7]]
        nrm = np.array([0.0, 0.0, 1.0])
        lon = np.stack([axle[:, 1], -axle[:, 0], np.zeros(len(wb))], axis=1)  # axle × ẑ
        lon /= np.maximum(np.linalg.norm(lon, axis=1), 1e-12)[:, None]
        lat = np.stack([-lon[:, 1], lon[:, 0], np.zeros(len(wb))], axis=1)  # ẑ × long
        self.axes[:, 0], self.axes[:, 1], self.axes[:, 2] = lon, lat, nrm
        # velocities: cvel = [ω, v] about the root subtree's CoM
        root_com = d.subtree_com[int(self._root)]
        cv = d.cvel[wb]
        om = cv[:, :3]
        v = cv[:, 3:] + np.cross(om, pc - root_com)
        vx = np.einsum("ij,ij->i", v, lon)
        vy = np.einsum("ij,ij->i", v, lat)
        vn = v[:, 2]
        r_om = r * np.einsum("ij,ij->i", om, axle)
        z = np.maximum(r - pc[:, 2], 0.0)
        soils = self.soil_at(pc[:, 0], pc[:, 1])
        self.on_soil[:] = [s is not None for s in soils]
        self.force[:] = 0.0
        self.cols[:] = 0.0
        self.wrench[:] = 0.0
        self.slip_vel[:, 0] = vx - r_om
        self.slip_vel[:, 1] = vy
        idx = np.flatnonzero(self.on_soil & (z > 0.0))
        if idx.size == 0:
            return
        s, kap = slip_ratio(vx[idx], r_om[idx])
        sgn = np.where(r_om[idx] + vx[idx] >= 0.0, 1.0, -1.0)  # the frame of the law (slip_ratio)
        # where the rim meets the soil the rut is read: ahead of the wheel centre's motion once it
        # moves (a wheel spinning forward while it slides back meets undisturbed soil behind it),
        # else in the frame of the law
        ori = np.where(np.abs(vx[idx]) > V_EPS, np.sign(vx[idx]), sgn)
        tanb = vy[idx] / np.maximum(np.abs(vx[idx]), V_EPS)
        zi = z[idx]
        sub = [soils[k] for k in idx]
        # one call of the law per distinct soil (usually one)
        W = np.zeros(idx.size); DP = np.zeros(idx.size); T = np.zeros(idx.size)  # noqa: E702
        Fy = np.zeros(idx.size); Rc = np.zeros(idx.size); t1 = np.zeros(idx.size)  # noqa: E702
        rut = np.zeros(idx.size)
        for soil in {id(x): x for x in sub}.values():
            m = np.array([x is soil for x in sub])
            theta1 = np.arccos(np.clip(1.0 - zi[m] / r, 0.0, 1.0))
            theta_m = np.clip(soil.c1 + soil.c2 * s[m], 0.0, 1.0) * theta1
            th, _, _ = node_angles(theta1, theta_m)
            ahead = (ori[m][:, None] * r * np.sin(th))  # node offsets ahead of the bottom point
            lx, ly = lon[idx[m], 0][:, None], lon[idx[m], 1][:, None]
            px, py = pc[idx[m], 0][:, None] + ahead * lx, pc[idx[m], 1][:, None] + ahead * ly
            # the rut the wheel meets: z_p just ahead of its entry point, beyond the reach of its own
            # footprint and of the bilinear read (1.5 cells), read before this step presses
            reach = ori[m] * (r * np.sin(theta1) + 1.5 * self.grid.cell)
            ex = pc[idx[m], 0] + reach * lon[idx[m], 0]
            ey = pc[idx[m], 1] + reach * lon[idx[m], 1]
            both = self.grid.sample(np.concatenate([px, ex[:, None]], axis=1), np.concatenate([py, ey[:, None]], axis=1))
            zp = both[:, :-1] if self.memory else None
            rut[m] = both[:, -1]
            f = wheel_forces(zi[m], s[m], r, b, soil, tan_beta=tanb[m], zp=zp, gravity=self.g)
            W[m], DP[m], T[m], Fy[m], Rc[m], t1[m] = f.W, f.DP, f.T, f.Fy, f.Rc, f.theta1
        damp = np.array([x.damping for x in sub])
        N = np.maximum(W - damp * vn[idx] * b * r * np.sin(t1), 0.0)  # SCM damping −R v_n on the projected area
        F_long = kap * DP
        self.force[idx, 0] = F_long
        self.force[idx, 1] = Fy
        self.force[idx, 2] = N
        self.cols[idx, 0] = zi
        self.cols[idx, 1] = rut
        self.cols[idx, 2] = s * sgn
        self.cols[idx, 3] = kap * T
        self.cols[idx, 4] = np.abs(kap) * Rc
        fw = F_long[:, None] * lon[idx] + Fy[:, None] * lat[idx] + N[:, None] * nrm
        self.wrench[idx, :3] = fw
        self.wrench[idx, 3:] = -(kap * T)[:, None] * axle[idx]
        if self.memory:  # press where the wheel moved a quarter cell or sank 0.1 mm since its last press
            moved = np.hypot(pc[idx, 0] - self._pressed[idx, 0], pc[idx, 1] - self._pressed[idx, 1])
            due = (moved >= 0.25 * self.grid.cell) | (zi >= self._pressed[idx, 2] + PRESS_DZ)
            if due.any():
                k = idx[due]
                self.grid.press(pc[k, :2], ori[due, None] * lon[k, :2], zi[due], r * np.sin(t1[due]), r, b,
                                [sub[i] for i in np.flatnonzero(due)])
                self._pressed[k, :2] = pc[k, :2]
                self._pressed[k, 2] = zi[due]

    def apply(self, m, d, add: bool) -> int:
        """Exclude the rigid contacts of wheels on soil and put the soil wrench into xfrc_applied
        (added to what is there when ``add``); returns the number of excluded contacts."""
        if self.c is not None:
            self.add = add
            return self.c.apply(d)
        self.compute(d)
        wb = self.wheel_body
        if add:
            d.xfrc_applied[wb] += self.wrench
        else:
            d.xfrc_applied[wb] = self.wrench
        n = d.ncon
        if n == 0 or not self.on_soil.any():
            return 0
        con = d.contact
        gw = self.geom_wheel[con.geom]  # (n, 2)
        w = np.where(gw[:, 1] >= 0, gw[:, 1], gw[:, 0])
        hit = (w >= 0) & self.on_soil[np.maximum(w, 0)]
        if hit.any():
            con.exclude[hit] = 1
        return int(hit.sum())
