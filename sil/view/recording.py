"""The Rerun recording of a run (Rerun 0.41): blueprint, meshes, the 3D scene and the time series.

:class:`RrdWriter` streams one recording to its file sink as the run goes (one
:class:`RunLogger` per run, one ``send_columns`` per entity and chunk, explicit close);
:func:`write_rrd` writes one recording with one or several runs overlaid from columns in memory
or from chunks read back (docs/outputs.md lists the entities).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import uuid
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.wheels import WHEELS
from sil.safety import rundir, signals
from sil.data.derived import wheel_world_xy
from sil.data.recorder import STEER
from sil.scenario import Scenario
from sil.view import meshes
from sil.view.ground import grid_heights_at, in_view, log_ground, log_regions

__all__ = ["write_rrd", "RrdWriter", "RunLogger", "blueprint", "rover_meshes", "model_meshes", "model_terrain_grid", "eye_behind"]

# rerun and rerun.blueprint are imported by the functions that use them: a command that stops at
# bad input never pays for them (the meshes and the poses' quaternions are numpy: sil.view.meshes)
MAX_PATH_POINTS = 200_000  # per path strip (2000 s at 100 Hz); longer runs keep every 2nd, 4th, ... point


_COLORS = {
    "FL": (230, 25, 75), "FR": (60, 180, 75), "CL": (255, 180, 25), "CR": (0, 130, 200),
    "RL": (145, 30, 180), "RR": (70, 200, 200),
}
_VARIANT_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                   (140, 86, 75), (227, 119, 194), (127, 127, 127)]


def rover_meshes(params: Any) -> dict[str, Any]:
    """Simple visual meshes from the parameter set (:mod:`sil.view.meshes`): the body box and one wheel cylinder.

    The body spans the axles (−L0 − Rw .. L + Rw) and sits above the axle plane; the wheel
    cylinder has radius Rw and width ``wheel_width`` with its axis along the body y axis, and
    vertex colours in two halves so that its spin is visible.
    """
    g = params.geometry
    length = g.L + g.L0 + 2.0 * g.Rw
    width = 2.0 * g.c - g.wheel_width - 0.1
    body = meshes.box((length, width, 0.3))
    body.vertices = body.vertices + ((g.L - g.L0) / 2.0, 0.0, 0.15 + 0.5 * g.Rw)
    wheel = meshes.cylinder(g.Rw, g.wheel_width, sections=24).transformed(meshes.rotation_x(math.pi / 2.0))
    v = wheel.vertices
    colors = np.where((v[:, 0] >= 0)[:, None], np.array([[70, 70, 70, 255]]), np.array([[200, 200, 200, 255]]))
    return {"body": body, "wheel": wheel, "wheel_colors": colors.astype(np.uint8)}


def model_meshes(model: Any, bodies: Sequence[str]) -> dict[str, Any]:
    """Visual meshes (:class:`sil.view.meshes.Mesh`, body frame) of the named MuJoCo bodies, from their visual geoms.

    Visual geoms are those that collide with nothing (contype = conaffinity = 0); a body with
    none uses all its geoms. Boxes, cylinders, spheres, capsules and ellipsoids are rebuilt
    from ``geom_size``, placed by ``geom_pos`` / ``geom_quat``; vertex colours from
    ``geom_rgba``. Returns {body: Mesh} for the bodies found.
    """
    out: dict[str, Any] = {}
    for b in bodies:
        try:
            bid = model.body(b).id
        except KeyError:
            continue
        gids = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid]
        vis = [g for g in gids if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0] or gids
        parts = []
        for g in vis:
            typ, size = int(model.geom_type[g]), model.geom_size[g]
            if typ == 6:  # box: half extents
                m = meshes.box(2.0 * size)
            elif typ == 5:  # cylinder: radius, half length, axis z
                m = meshes.cylinder(size[0], 2.0 * size[1], sections=24)
            elif typ == 2:
                m = meshes.sphere(size[0])
            elif typ == 3:
                m = meshes.capsule(size[0], 2.0 * size[1])
            elif typ == 4:
                m = meshes.sphere(1.0)
                m.vertices = m.vertices * size  # the semi-axes
            else:
                continue
            T = meshes.quaternion_matrix(model.geom_quat[g])  # wxyz
            T[:3, 3] = model.geom_pos[g]
            m = m.transformed(T)
            v = m.vertices
            rgba = (np.clip(model.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
            shade = np.where((v[:, 0] - model.geom_pos[g][0] >= 0)[:, None], 0.6, 1.0) if typ == 5 else np.ones((len(v), 1))
            col = np.concatenate([(rgba[None, :3] * shade).astype(np.uint8), np.full((len(v), 1), 255, np.uint8)], axis=1)
            m.vertex_colors = col
            parts.append(m)
        if parts:
            out[b] = meshes.concatenate(parts)
    return out


def model_terrain_grid(model: Any) -> tuple[np.ndarray, float, float, tuple[float, float]] | None:
    """(heights (nrow, ncol) [m], x0, y0, (dx, dy) [m]) of the heightfield geom of a MuJoCo
    model's world body in the layout of :func:`sil.view.ground.ground_mesh` (MuJoCo's own:
    rows along y), or None if the ground is not a heightfield."""
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0 or int(model.geom_type[g]) != 1:
            continue
        h = int(model.geom_dataid[g])
        nr, nc = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        sx, sy, sz, _ = (float(x) for x in model.hfield_size[h])
        adr = int(model.hfield_adr[h]) if hasattr(model, "hfield_adr") else 0
        off = np.asarray(model.geom_pos[g], float)
        z = np.asarray(model.hfield_data[adr:adr + nr * nc], float).reshape(nr, nc) * sz + off[2]
        return z, off[0] - sx, off[1] - sy, (2.0 * sx / (nc - 1), 2.0 * sy / (nr - 1))
    return None


TERRAIN_MARGIN_M = 12.0  # [m] ground drawn around the runs' extent (the eye sees ~20 m ahead of the rover)
PLANE_CELL_M = 1.0  # [m] grid of a drawn plane (flat or incline), coarser beyond TERRAIN_MAX_CELLS cells a side
RELIEF_SLOPE = 1.0  # the ground's hill shading exaggerates its steepest slope to this (45°): colours only
RELIEF_MAX_EXAGGERATION = 100.0  # ... by at most this factor (geometry and normals stay true)
GRID_BELOW_M = 0.05  # [m] the viewer's line grid this far below the drawn ground's lowest point
TERRAIN_MAX_CELLS = 400  # cells per side of the drawn ground at most (a larger grid is drawn every k-th sample)


class _Ground:
    """The drawn ground: its height grid (:func:`sil.view.ground.ground_mesh` layout), the
    values its colours show (the heights; an incline's elevation once drawn tilted), their
    colour scale and a one-line description for the legend."""

    def __init__(self, heights: np.ndarray, x0: float, y0: float, cell: tuple[float, float], values: np.ndarray,
                 value_range: tuple[float, float], what: str, max_slope: float = 0.0) -> None:
        self.heights, self.x0, self.y0, self.cell = heights, x0, y0, cell
        self.values, self.value_range, self.what = values, value_range, what
        # hill-shading exaggeration: the steepest slope ``max_slope`` [-] shaded as RELIEF_SLOPE (None: level ground)
        self.relief = (float(min(RELIEF_MAX_EXAGGERATION, max(1.0, RELIEF_SLOPE / max_slope)))
                       if max_slope > 1e-9 else None)

    @property
    def lowest(self) -> float:
        """[m] the drawn ground's lowest point in the viewer's frame: its values are the heights, or an
        incline's elevation after the tilt."""
        return float(np.min(self.values))

    @property
    def grid(self) -> tuple[np.ndarray, float, float, tuple[float, float]]:
        return self.heights, self.x0, self.y0, self.cell


def _extent(bounds: Sequence[Sequence[float]], margin: float) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi) [m]: the runs' finite extent ``bounds`` grown by ``margin``
    (around the origin when no run has a finite pose)."""
    b = np.array([list(x) for x in bounds] or [[math.inf, -math.inf, math.inf, -math.inf]], float)
    lo_x, hi_x = (float(b[:, 0].min()), float(b[:, 1].max())) if np.isfinite(b[:, 0]).any() else (0.0, 0.0)
    lo_y, hi_y = (float(b[:, 2].min()), float(b[:, 3].max())) if np.isfinite(b[:, 2]).any() else (0.0, 0.0)
    return lo_x - margin, hi_x + margin, lo_y - margin, hi_y + margin


def _terrain_ground(scenario: Scenario, bounds: Sequence[Sequence[float]], plant: Any) -> _Ground:
    """The ground to draw: the twin's heightfield (the part within ``TERRAIN_MARGIN_M`` of the
    runs' extent ``bounds`` [(x_min, x_max, y_min, y_max) of the finite truth.base x, y per
    run]; colours scaled over the whole heightfield), else a plane through the wheels' contact
    height over the same extent, coloured by its elevation when drawn tilted by an incline."""
    lo_x, hi_x, lo_y, hi_y = _extent(bounds, TERRAIN_MARGIN_M)
    model = getattr(plant, "model", None)
    hf = model_terrain_grid(model) if model is not None else None
    if hf is not None:
        z, x0, y0, (dx, dy) = hf
        ny, nx = z.shape
        j0 = int(np.clip(math.floor((lo_x - x0) / dx), 0, nx - 2))
        j1 = int(np.clip(math.ceil((hi_x - x0) / dx), j0 + 1, nx - 1))
        i0 = int(np.clip(math.floor((lo_y - y0) / dy), 0, ny - 2))
        i1 = int(np.clip(math.ceil((hi_y - y0) / dy), i0 + 1, ny - 1))
        sub = z[i0:i1 + 1, j0:j1 + 1]
        rng = (float(z.min()), float(z.max()))
        slope = float(np.max(np.hypot(*np.gradient(z, dy, dx)))) if min(z.shape) >= 2 else 0.0
        return _Ground(sub, x0 + j0 * dx, y0 + i0 * dy, (dx, dy), sub, rng,
                       f"heightfield, {dx:g} m cells, heights {rng[0]:+.3f} .. {rng[1]:+.3f} m, steepest slope "
                       f"{math.degrees(math.atan(slope)):.1f}°", max_slope=slope)
    z = 0.0 if model is not None else -scenario.params.geometry.Rw  # the twin's plane is z = 0
    # both plants model an incline in slope coordinates (world x, y on the slope, gravity
    # rotated): the plane is z = const there, and write_rrd tilts all of /world by the incline
    cell = max(PLANE_CELL_M, max(hi_x - lo_x, hi_y - lo_y) / TERRAIN_MAX_CELLS)  # a long run: coarser, bounded
    nx = max(2, int(math.ceil((hi_x - lo_x) / cell)) + 1)
    ny = max(2, int(math.ceil((hi_y - lo_y) / cell)) + 1)
    h = np.full((ny, nx), z)
    q = _incline_quat_xyzw(scenario)
    if q is None:
        return _Ground(h, lo_x, lo_y, (cell, cell), h, (z, z), f"flat plane at z = {z:+.3f} m")
    X, Y = np.meshgrid(lo_x + cell * np.arange(nx), lo_y + cell * np.arange(ny))
    elev = meshes.quat_rotate_xyzw(np.asarray(q, float), np.stack([X.ravel(), Y.ravel(), h.ravel()], axis=1))[:, 2].reshape(ny, nx)
    t = scenario.spec.terrain
    return _Ground(h, lo_x, lo_y, (cell, cell), elev, (float(elev.min()), float(elev.max())),
                   f"incline {t.incline_deg:g}° (uphill heading {t.incline_heading_deg:g}°), coloured by elevation "
                   f"{float(elev.min()):+.2f} .. {float(elev.max()):+.2f} m")


def _quat_z(angle: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw quaternions of rotations about z."""
    h = 0.5 * np.asarray(angle, float)
    return np.stack([np.zeros_like(h), np.zeros_like(h), np.sin(h), np.cos(h)], axis=1)


def _quat_zy(yaw: np.ndarray, spin: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw of Rz(yaw) · Ry(spin)."""
    a, b = 0.5 * yaw, 0.5 * spin
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    # q = (0,0,sa,ca) ⊗ (0,sb,0,cb)
    x = -sa * sb
    y = ca * sb
    z = sa * cb
    w = ca * cb
    return np.stack([x, y, z, w], axis=1)


def _wheel_frames(cols: Mapping[str, np.ndarray], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """World heading (n, 6) of each wheel and its contact point (n, 6, 3)."""
    yaw = cols["truth.base.yaw"]
    steer = np.zeros((len(yaw), 6))
    steer[:, 0] = cols["meas.steer.FL"]
    steer[:, 1] = cols["meas.steer.FR"]
    heading = yaw[:, None] + steer
    p = wheel_world_xy(cols, scenario)
    z = cols["truth.base.z"][:, None] - scenario.params.geometry.Rw
    contact = np.concatenate([p, np.broadcast_to(z, p.shape[:2])[..., None]], axis=-1)
    return heading, contact


def _forces_world(f_long: np.ndarray, f_lat: np.ndarray, f_n: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(n, 6, 3) world force vectors from per-wheel [long, lat, normal] (flat-ground approximation)."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * f_long - s * f_lat, s * f_long + c * f_lat, f_n], axis=-1)


def _lambda_per_wheel(cols: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """Estimated (long, lat) per wheel (n, 6) from λ̂; an axle's lateral λ is split by n̂ between its wheels."""
    if "ctrl.lambda_hat.long_FL" not in cols:
        return None
    n = len(cols["t"])
    lon = np.stack([cols[f"ctrl.lambda_hat.long_{w}"] for w in WHEELS], axis=1)
    lat = np.zeros((n, 6))
    if "ctrl.n_hat.FL" in cols:
        nh = np.stack([cols[f"ctrl.n_hat.{w}"] for w in WHEELS], axis=1)
    else:
        nh = np.ones((n, 6))
    with np.errstate(invalid="ignore", divide="ignore"):
        for axle, (a, b) in (("front", (0, 1)), ("centre", (2, 3))):
            tot = cols[f"ctrl.lambda_hat.lat_{axle}"]
            share = nh[:, a] / (nh[:, a] + nh[:, b])
            share = np.where(np.isfinite(share), share, 0.5)
            lat[:, a] = tot * share
            lat[:, b] = tot * (1 - share)
    return lon, lat


def _time_index(cols: Mapping[str, np.ndarray], rows: np.ndarray, row0: int = 0) -> list[Any]:
    """``sim_time`` (ns durations) and ``step`` (the run's row index: ``row0`` + chunk row) of ``rows``."""
    import rerun as rr

    t_ns = np.round(cols["t"][rows] * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn("sim_time", duration=t_ns), rr.TimeColumn("step", sequence=(rows + row0).astype(np.int64))]


def _series_specs(prefix_variant: str | None) -> list[tuple[str, list[str], list[str]]]:
    """(entity, column names, series names) for the time-series plots."""
    sfx = f"/{prefix_variant}" if prefix_variant else ""
    tag = f"{prefix_variant} " if prefix_variant else ""
    specs: list[tuple[str, list[str], list[str]]] = []
    for w in WHEELS:
        specs.append((f"/plots/wheels/{w}/normal{sfx}", [f"ctrl.n_hat.{w}", f"truth.force.{w}.normal", f"truth.force_f.{w}.normal"],
                      [f"{tag}estimated", f"{tag}true", f"{tag}true filtered"]))
        specs.append((f"/plots/wheels/{w}/long{sfx}", [f"ctrl.lambda_hat.long_{w}", f"truth.force.{w}.long", f"truth.force_f.{w}.long"],
                      [f"{tag}estimated", f"{tag}true", f"{tag}true filtered"]))
        specs.append((f"/plots/wheels/{w}/lat{sfx}", [f"_lat_est_{w}", f"truth.force.{w}.lat", f"truth.force_f.{w}.lat"],
                      [f"{tag}estimated (axle λ̂ split by n̂)", f"{tag}true", f"{tag}true filtered"]))
        for axis in ("normal", "long", "lat"):
            specs.append((f"/plots/residual/{w}/{axis}{sfx}", [f"_res_{axis}_{w}"], [f"{tag}{w} {axis} est - true filtered"]))
    specs.append((f"/plots/axle_lat/front{sfx}", ["ctrl.lambda_hat.lat_front", "_lat_front_true"], [f"{tag}estimated", f"{tag}true (FL+FR)"]))
    specs.append((f"/plots/axle_lat/centre{sfx}", ["ctrl.lambda_hat.lat_centre", "_lat_centre_true"], [f"{tag}estimated", f"{tag}true (CL+CR)"]))
    specs.append((f"/plots/ratio/long{sfx}", [f"ratio.{w}.long" for w in WHEELS] + ["ratio_rms.long"], [f"{tag}{w}" for w in WHEELS] + [f"{tag}rms"]))
    specs.append((f"/plots/ratio/lat{sfx}", ["ratio.front.lat", "ratio.centre.lat", "ratio_rms.lat"],
                  [f"{tag}front axle", f"{tag}centre axle", f"{tag}rms"]))
    specs.append((f"/plots/utilization{sfx}", [f"util.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/slip/long{sfx}", [f"truth.slip.{w}.long" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/slip/lat{sfx}", [f"truth.slip.{w}.lat" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/torque/wheels{sfx}", [f"cmd.tau_wheels.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/torque/par{sfx}", [f"ctrl.tau_par.{w}" for w in WHEELS], [f"{tag}τ_par {w}" for w in WHEELS]))
    specs.append((f"/plots/torque/W_tau_a{sfx}", [f"ctrl.W_tau_a.{w}" for w in WHEELS], [f"{tag}Wτa {w}" for w in WHEELS]))
    specs.append((f"/plots/torque/steer{sfx}", ["cmd.tau_steer.FL", "cmd.tau_steer.FR"], [f"{tag}FL", f"{tag}FR"]))
    specs.append((f"/plots/error/output{sfx}", ["ctrl.e.x", "ctrl.e.y", "e_norm"], [f"{tag}e_x", f"{tag}e_y", f"{tag}|e|"]))
    specs.append((f"/plots/control/v{sfx}", ["ctrl.v_eq.x", "ctrl.v_eq.y", "ctrl.v_s.x", "ctrl.v_s.y"],
                  [f"{tag}v_eq x", f"{tag}v_eq y", f"{tag}v_s x", f"{tag}v_s y"]))
    specs.append((f"/plots/observer/d_hat{sfx}", ["ctrl.d_hat.x", "ctrl.d_hat.y"], [f"{tag}d̂ x", f"{tag}d̂ y"]))
    # on soil only (the columns exist there): sinkage and slip ratio per wheel
    specs.append((f"/plots/soil/sinkage{sfx}", [f"truth.sinkage.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/soil/rut_depth{sfx}", [f"truth.rut_depth.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/soil/slip{sfx}", [f"truth.soil_slip.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    return specs


# Roles of the per-wheel series, in the order of _series_specs: the estimate (the variant's
# colour, wide), the raw truth (hidden by default: it is noisy; tick it on in the view) and the
# filtered truth (a dark shade of the variant's colour, thin), which the estimate is judged by.
_WIDTH_EST, _WIDTH_TRUE = 2.5, 1.2


def _shade(c: Sequence[int], to: float, f: float) -> tuple[int, int, int]:
    return tuple(int(round(x + (to - x) * f)) for x in c)  # type: ignore[return-value]


def _robust_range(arrays: Sequence[np.ndarray], t: Sequence[np.ndarray], pad: float = 0.08) -> tuple[float, float] | None:
    """y range of a plot: 0.5-99.5 % quantiles of the samples after the first 2 % of the run (at
    most 0.5 s; the twin's contact forces build up from 0 N at t = 0), padded by ``pad``."""
    vals = []
    for y, tt in zip(arrays, t):
        if tt.size < 3:
            continue
        keep = (tt >= tt[0] + min(0.5, 0.02 * (tt[-1] - tt[0]))) & np.isfinite(y)
        vals.append(np.asarray(y, float)[keep])
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    v = np.concatenate(vals)
    lo, hi = (float(x) for x in np.quantile(v, [0.005, 0.995]))
    span = hi - lo if hi > lo else max(1.0, abs(hi)) * 0.2
    return lo - pad * span, hi + pad * span


EYE_BACK_M, EYE_SIDE_M, EYE_UP_M = 5.5, 3.5, 3.2  # [m] the eye's offset from the rover: behind, to starboard, up
EYE_MAX_PULLBACK = 8.0  # the eye backs away along its offset by at most this factor to see the patches
EYE_VIEW_MARGIN = 0.8  # ... until they are inside 0.8 of its half-angles (their labels too)


def eye_behind(pose: tuple[float, float, float], see: np.ndarray | None = None
               ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(eye position, look target) [m], world frame, behind the rover at ``pose`` = (x, y, yaw)
    and to its starboard, 3.2 m up, looking at a point 1 m ahead of it: where the viewer, which
    opens at the end of the timeline, starts the eye that then tracks the rover.

    ``see`` (k, 3) [m]: points the eye should show too (the friction patches' label points).
    When some are out of its view (:func:`sil.view.ground.in_view`, inside 0.8 of the viewer's
    default field of view), the eye backs away along the same offset, by the smallest factor in 1 .. 8 (steps
    of 0.25) that shows the most of them."""
    x0, y0, yaw0 = pose
    back = np.array([math.cos(yaw0), math.sin(yaw0)])
    side = np.array([-back[1], back[0]])
    target = (x0 + 1.0 * float(back[0]), y0 + 1.0 * float(back[1]), 0.3)
    offset = np.array([*(-EYE_BACK_M * back - EYE_SIDE_M * side), EYE_UP_M])

    def at(f: float) -> tuple[float, float, float]:
        return (float(x0 + f * offset[0]), float(y0 + f * offset[1]), float(f * offset[2]))

    best = 1.0
    if see is not None and len(see):
        pts = np.asarray(see, float).reshape(-1, 3)
        counts = [(int(in_view(at(f), target, pts, margin=EYE_VIEW_MARGIN).sum()), -f)
                  for f in np.arange(1.0, EYE_MAX_PULLBACK + 1e-9, 0.25)]
        best = -max(counts)[1]
    return at(best), target


def blueprint(variants: Sequence[str | None], *, t_end_s: float | None = None,
              y_ranges: Mapping[str, tuple[float, float]] | None = None, track: str | None = None,
              eye: tuple[Sequence[float], Sequence[float]] | None = None, grid_z: float | None = None,
              soil: bool = False) -> Any:
    """Default layout: the 3D scene (following the rover) above the slip-event log, beside tabs
    of time series; the time panel on ``sim_time``.

    Every time-series view shows the whole run (``t_end_s``) with its legend hidden: series are
    named (hover a line to see its name), estimates are wide lines in the variant's colour,
    truths thin dark lines of the same hue, slip starts crosses. ``y_ranges`` (view origin ->
    (lo, hi)) sets the y axis of a view (robust ranges, so the t = 0 sample does not squash
    it). ``track``: the entity the 3D eye follows; ``eye``: its start (position, look target).
    ``grid_z`` [m]: the height of the viewer's line grid (below the drawn ground, so that the
    ground hides it and it shows around it; None: the viewer's default, z = 0).
    """
    import rerun.blueprint as rrb

    y_ranges = y_ranges or {}
    tax = None
    if t_end_s is not None and t_end_s > 0:
        tax = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                                    end=rrb.TimeRangeBoundary.absolute(seconds=float(t_end_s))))

    def ts(origin: str, name: str) -> Any:
        rng = y_ranges.get(origin)
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(visible=False), axis_x=tax,
                                  axis_y=rrb.ScalarAxis(range=rng) if rng is not None else None)

    def grid(axis: str, root: str, label: str, tab: str) -> Any:
        return rrb.Grid(*[ts(f"{root}/{w}/{axis}", f"{w} {label}") for w in WHEELS], grid_columns=2, name=tab)

    tabs = []
    for axis, label in (("normal", "normal N [N]"), ("long", "longitudinal F [N]"), ("lat", "lateral F [N]")):
        tabs.append(grid(axis, "/plots/wheels", label, f"{axis} force per wheel"))
        tabs.append(grid(axis, "/plots/residual", f"{axis} est - true [N]", f"{axis} residual"))
    tabs.append(rrb.Vertical(ts("/plots/axle_lat/front", "front axle lateral λ [N]"),
                             ts("/plots/axle_lat/centre", "centre axle lateral λ [N]"), name="lateral per axle"))
    tabs.append(rrb.Vertical(ts("/plots/ratio/long", "tractive ratio long F/N"), ts("/plots/ratio/lat", "tractive ratio lat F/N"),
                             ts("/plots/utilization", "friction utilisation F/(μN)"), ts("/plots/slip/long", "slip long [m/s]"),
                             ts("/plots/slip/lat", "slip lat [m/s]"), name="traction"))
    tabs.append(rrb.Vertical(ts("/plots/error/output", "output error [m]"), ts("/plots/torque/wheels", "wheel torque τ [N m]"),
                             ts("/plots/torque/par", "τ_par [N m]"), ts("/plots/torque/W_tau_a", "Wτa [N m]"),
                             ts("/plots/torque/steer", "steering torque [N m]"), ts("/plots/control/v", "v_eq, v_s [m/s²]"),
                             ts("/plots/observer/d_hat", "observer d̂ [m/s²]"), name="control"))
    if soil:
        tabs.append(rrb.Vertical(ts("/plots/soil/sinkage", "sinkage below the undisturbed surface [m]"),
                                 ts("/plots/soil/rut_depth", "depth of the rut met [m]"),
                                 ts("/plots/soil/slip", "slip ratio [-]"), name="soil"))
    eye_kw: dict[str, Any] = {}
    if track is not None:
        eye_kw["tracking_entity"] = track
    if eye is not None:
        eye_kw.update(position=list(map(float, eye[0])), look_target=list(map(float, eye[1])), eye_up=[0.0, 0.0, 1.0])
    grid = None
    if grid_z is not None:
        import rerun as rr

        grid = rrb.LineGrid3D(visible=True, plane=rr.components.Plane3D((0.0, 0.0, 1.0), float(grid_z)))  # z = grid_z
    scene = rrb.Spatial3DView(origin="/", contents=["/world/**"], name="scene (follows the rover)",
                              eye_controls=rrb.EyeControls3D(**eye_kw) if eye_kw else None, line_grid=grid)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, rrb.Tabs(rrb.TextLogView(origin="/events", name="slip events"),
                                         rrb.TextDocumentView(origin="/legend/ground", name="ground legend")),
                         row_shares=[4, 1]),
            rrb.Tabs(*tabs),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),  # the play bar only: room for the data
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _incline_quat_xyzw(scenario: Scenario) -> tuple[float, float, float, float] | None:
    """The rotation that turns the twin's slope frame (world x, y on the slope, gravity rotated:
    sil/twin/build.py) so that gravity points down: the scene is drawn tilted by the incline."""
    t = scenario.spec.terrain
    if t.kind != "incline" or not t.incline_deg:
        return None
    a, h = math.radians(t.incline_deg), math.radians(t.incline_heading_deg)
    # gravity in slope coordinates is −g (sin a d + cos a z) with d = (cos h, sin h, 0) uphill;
    # the rotation by −a about u = z × d = (−sin h, cos h, 0) maps it onto −g z (and d onto
    # d cos a + z sin a: the uphill direction rises)
    ax = np.array([-math.sin(h), math.cos(h), 0.0])
    half = -0.5 * a
    return (ax[0] * math.sin(half), ax[1] * math.sin(half), 0.0, math.cos(half))


def _view_ranges(scenario: Scenario, runs: Sequence[tuple[str | None, Mapping[str, np.ndarray]]]) -> dict[str, tuple[float, float]]:
    """Robust y range per time-series view origin, over every run overlaid in it."""
    by_view: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for variant, cols in runs:
        if not len(cols.get("t", ())):
            continue
        extra = _extra_series(cols)
        sfx = f"/{variant}" if variant else ""
        for entity, names, _ in _series_specs(variant):
            origin = entity[: len(entity) - len(sfx)] if sfx else entity
            arrs, ts_ = by_view.setdefault(origin, ([], []))
            for k, c in enumerate(names):
                if origin.startswith("/plots/wheels/") and k == 1:
                    continue  # the raw truth is hidden by default: it does not set the range
                v = cols.get(c, extra.get(c))
                if v is not None and np.asarray(v).dtype != object:
                    arrs.append(np.asarray(v, float))
                    ts_.append(np.asarray(cols["t"], float))
    out = {}
    for origin, (arrs, ts_) in by_view.items():
        r = _robust_range(arrs, ts_)
        if r is not None:
            out[origin] = r
    return out


def write_rrd(path: str, scenario: Scenario, runs: Sequence[tuple[str | None, Mapping[str, np.ndarray]]],
              *, plant: Any = None, recording_id: str | None = None,
              events: Sequence[Sequence[Mapping[str, Any]]] | None = None,
              event_columns: Sequence[Mapping[str, np.ndarray] | None] | None = None) -> str:
    """Write one Rerun recording with one or several runs overlaid (``compare``: one per variant).

    ``runs`` pairs a variant name with its columns, or with an iterable of consecutive column
    chunks (e.g. :func:`sil.data.tables.iter_chunks`, so that no run is held in memory whole).
    ``events``: per run, its slip events (summary.json ``traction.slip_events``), shown as
    text-log entries, crosses on the wheel's plots and markers in the scene; ``event_columns``:
    per run, a column mapping to read them at (e.g. :class:`sil.data.tables.Timeseries`; by default
    the run's columns when they are one mapping).
    Returns the recording id. The stream is closed (footer written) in a ``finally``.
    """
    w = RrdWriter(path, scenario, [v for v, _ in runs], plant=plant, recording_id=recording_id)
    events = list(events) if events is not None else [[] for _ in runs]
    try:
        # the events first: a viewer shows what it has read, and a long recording takes minutes to
        # load in a browser without a GPU; the slip log should not wait for the whole file
        for k, (variant, data) in enumerate(runs):
            src = (event_columns[k] if event_columns is not None else data if isinstance(data, Mapping) else None)
            if src is not None and k < len(events):
                w.log_events(variant, src, events[k])
        for variant, data in runs:
            log = w.run(variant)
            chunks = [data] if isinstance(data, Mapping) else data
            row0, prev = 0, None
            for cols in chunks:
                if prev is not None:
                    log.send(prev, row0, last=False)
                    row0 += len(prev["t"])
                prev = cols
            if prev is not None:
                log.send(prev, row0, last=True)
    except BaseException:
        w.close(complete=False)
        raise
    w.close()
    return w.recording_id


class RrdWriter:
    """One Rerun recording streamed to its file sink as it is produced.

    Opened on ``path + ".partial"`` with the default blueprint; each run is a
    :class:`RunLogger` whose chunks go out with ``send_columns`` (and :meth:`flush` makes
    them readable on disk). :meth:`close` logs the static parts that need the whole run (the
    paths, the ground plane through its extent), closes the stream (footer) and renames the file
    to ``path``.
    """

    def __init__(self, path: str, scenario: Scenario, variants: Sequence[str | None], *, plant: Any = None,
                 recording_id: str | None = None, hold_signals: bool = True) -> None:
        import rerun as rr

        self.path, self.scenario, self.plant = path, scenario, plant
        self.partial = path + ".partial"
        self.variants = list(variants)
        self.recording_id = recording_id or str(uuid.uuid4())
        rundir.unlink_quiet(self.partial)
        os.close(rundir.create_exclusive(self.partial))  # a regular file of ours, not a planted link
        # a stream cut in half by a signal prints a traceback when it is collected (``hold_signals=False``
        # for a thread other than the main one, which Python's signals never interrupt)
        with signals.held() if hold_signals else contextlib.nullcontext():
            self.rec = rr.RecordingStream("rovertrac", recording_id=self.recording_id)
        v0 = self.variants[0] if self.variants else None
        self.soil = scenario.spec.terrain.soil.model == "bekker"
        self.rec.save(self.partial, default_blueprint=blueprint(self.variants, t_end_s=scenario.spec.sim.duration_s,
                                                                track=f"/world/{v0}/rover" if v0 else "/world/run/rover",
                                                                soil=self.soil))
        self.rec.send_recording_name(f"{scenario.name}" + (f" [{', '.join(v for v in self.variants if v)}]"
                                                           if any(self.variants) else ""))
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        q = _incline_quat_xyzw(scenario)
        if q is not None:  # the twin's incline is a rotated gravity: draw the scene tilted by it
            self.rec.log("/world", rr.Transform3D(quaternion=q), static=True)
        self.meshes = rover_meshes(scenario.params)
        model = getattr(plant, "model", None)
        if model is not None:
            self.meshes["model"] = model_meshes(model, ["chassis", *[f"{w}_wheel" for w in WHEELS]])
        self.loggers: list[RunLogger] = []
        self._closed = False

    def run(self, variant: str | None) -> "RunLogger":
        k = self.variants.index(variant) if variant in self.variants else len(self.loggers)
        log = RunLogger(self.rec, self.scenario, variant, self.meshes, _VARIANT_COLORS[k % len(_VARIANT_COLORS)])
        self.loggers.append(log)
        return log

    def flush(self) -> None:
        self.rec.flush()

    def log_events(self, variant: str | None, cols: Mapping[str, np.ndarray], events: Sequence[Mapping[str, Any]]) -> None:
        """One run's slip events (text log, plot crosses, scene markers), read at ``cols``."""
        k = self.variants.index(variant) if variant in self.variants else 0
        _log_events(self.rec, self.scenario, variant, cols, events, _VARIANT_COLORS[k % len(_VARIANT_COLORS)])

    def log_soil(self, t_s: float) -> None:
        """The soil surface with its ruts at sim time ``t_s`` (the plant's rut grid as it is now):
        ``/world/soil``, called each time the recording gets its rows (every few seconds)."""
        soil = getattr(self.plant, "soil", None)
        grid = getattr(soil, "grid", None)
        if grid is None:
            return
        g = soil_surface_grid(grid.zp, grid.x0, grid.y0, grid.cell)
        if g is None:
            return
        h, x0, y0, cell = g
        # drawn as the rigid ground is (sil.view.ground: vertex normals, viridis by height, hill shading):
        # the scale is fixed at ±SOIL_SCALE_M so that a colour keeps its depth from one update to the
        # next and undisturbed soil (z = 0) takes the flat ground's colour, the scale's middle
        slope = float(np.max(np.hypot(*np.gradient(h, cell)))) if min(h.shape) >= 2 else 0.0
        relief = float(min(RELIEF_MAX_EXAGGERATION, max(1.0, RELIEF_SLOPE / slope))) if slope > 1e-9 else None
        log_ground(self.rec, "/world/soil", h, x0, y0, cell, time_s=float(t_s), value_range=(-SOIL_SCALE_M, SOIL_SCALE_M),
                   max_cells=None, relief_shading=relief, z_offset=SOIL_LIFT_M)

    def log_fault_events(self, variant: str | None, adaptive: Mapping[str, Any] | None) -> None:
        """One run's wheel-motor faults and detector latches (summary ``adaptive``) as ERROR
        entries of the event log (``/events/faults``), at their times."""
        import rerun as rr

        if not adaptive:
            return
        tag = f"{variant}: " if variant else ""
        sfx = f"/{variant}" if variant else ""
        items = [(float(f["t_start"]), f"{tag}{f['wheel']} motor fault '{f['kind']}'"
                  + (f" ({f['value']:g} N m)" if f.get("value") is not None else "") + f" from {float(f['t_start']):.2f} s")
                 for f in adaptive.get("faults") or []]
        items += [(float(d["t_s"]), f"{tag}detector flags {d['wheel']} at {float(d['t_s']):.2f} s"
                   + (f" ({float(d['delay_s']):.3f} s after the fault)" if "delay_s" in d else " (false alarm)"))
                  for d in list(adaptive.get("detections") or []) + list(adaptive.get("false_alarms") or [])]
        st = adaptive.get("status") or {}
        for code, what in (("friction", "need a tractive ratio above 1 (friction)"), ("rank", "cannot be fixed in ker Br2 (rank)")):
            if st.get(f"{code}_first_t_s") is not None:
                items.append((float(st[f"{code}_first_t_s"]), f"{tag}the remaining wheels {what} from "
                              f"{float(st[f'{code}_first_t_s']):.2f} s, {st.get(f'{code}_steps')} control steps"))
        if not items:
            return
        items.sort()
        t_ns = np.round(np.array([a for a, _ in items]) * 1e9).astype(np.int64).astype("timedelta64[ns]")
        self.rec.send_columns(f"/events{sfx}/faults", indexes=[rr.TimeColumn("sim_time", duration=t_ns)],
                              columns=rr.TextLog.columns(text=[b for _, b in items], level=["ERROR"] * len(items)))

    def _send_ranged_blueprint(self, ground: "_Ground | None" = None) -> None:
        """The default blueprint again, now with robust y ranges (:func:`_robust_range`) from at
        most ``_RANGE_ROWS`` evenly spaced rows of each run (kept by its :class:`RunLogger` as the
        chunks went by), so the first samples do not squash a plot."""
        srcs = [(log.variant, log.sample.columns()) for log in self.loggers if log.sample.n]
        ranges = _view_ranges(self.scenario, srcs)
        v0 = self.variants[0] if self.variants else None
        pose = self.loggers[0].last_pose if self.loggers else None
        self.rec.send_blueprint(blueprint(self.variants, t_end_s=self.scenario.spec.sim.duration_s, y_ranges=ranges,
                                          track=f"/world/{v0}/rover" if v0 else "/world/run/rover",
                                          eye=None if pose is None else eye_behind(
                                              pose, see=None if ground is None else _patch_label_points(
                                                  self.scenario, ground, pose[:2])),
                                          grid_z=None if ground is None else ground.lowest - GRID_BELOW_M,
                                          soil=self.soil),
                                make_active=True, make_default=True)

    def close(self, complete: bool = True) -> None:
        """Static parts, footer, rename to ``path`` (also after a failure, with what was sent)."""
        import rerun as rr

        if self._closed:
            return
        self._closed = True
        try:
            for log in self.loggers:
                log.finish()
            ground = _terrain_ground(self.scenario, [log.bounds for log in self.loggers], self.plant)
            log_ground(self.rec, "/world/terrain", *ground.grid, values=ground.values, value_range=ground.value_range,
                       max_cells=TERRAIN_MAX_CELLS, relief_shading=ground.relief)
            pose = self.loggers[0].last_pose if self.loggers else None
            _log_patches(self.rec, self.scenario, ground, None if pose is None else pose[:2])
            self.rec.log("/legend/ground", rr.TextDocument(_legend_markdown(self.scenario, ground),
                                                          media_type=rr.MediaType.MARKDOWN), static=True)
            if any(log.sample.n for log in self.loggers):
                try:
                    self._send_ranged_blueprint(ground)
                except (ValueError, KeyError, TypeError) as e:  # the plots keep the viewer's own ranges
                    sys.stderr.write(f"recording: y ranges not set ({type(e).__name__}: {e})\n")
        finally:
            self.rec.flush()
            self.rec.disconnect()
        if complete:
            os.replace(self.partial, self.path)


SOIL_MESH_MAX_VERTICES = 60_000  # the soil surface drawn from blocks of cells (the deepest cell of each)
SOIL_SCALE_M = 0.05  # [m] the soil surface's colour scale runs over ±this around the undisturbed surface (z = 0)
SOIL_LIFT_M = 0.002  # [m] the soil surface is drawn this far above the ground plane it lies on (no z-fighting)


def soil_surface_grid(zp: np.ndarray, x0: float, y0: float, cell: float, max_vertices: int = SOIL_MESH_MAX_VERTICES
                      ) -> tuple[np.ndarray, float, float, float] | None:
    """(heights, x0, y0, cell) in :func:`sil.view.ground.ground_mesh`'s layout of the soil surface
    z = −z_p over the pressed part of the rut grid (its bounding box plus 0.3 m), from square
    blocks of cells (the deepest of each) so that at most ``max_vertices`` samples are drawn; None
    if nothing is pressed. The rut grid's cell (j, i) is centred at x0 + (i + ½) cell, y0 + (j + ½) cell."""
    # no temporary of the grid's size (it may be tens of MB): the pressed rows and columns by
    # reductions, the blocks' maxima accumulated from k² strided views into one small array
    rows, cols = np.flatnonzero(zp.any(axis=1)), np.flatnonzero(zp.any(axis=0))  # z_p >= 0: nonzero is pressed
    if rows.size == 0:
        return None
    m = int(round(0.3 / cell))
    j0, i0 = max(int(rows[0]) - m, 0), max(int(cols[0]) - m, 0)
    j1, i1 = min(int(rows[-1]) + m + 1, zp.shape[0]), min(int(cols[-1]) + m + 1, zp.shape[1])
    sub = zp[j0:j1, i0:i1]
    k = max(1, int(np.ceil(np.sqrt(sub.size / max_vertices))))
    ny, nx = sub.shape[0] // k, sub.shape[1] // k
    if ny < 2 or nx < 2:
        return None
    blk = np.zeros((ny, nx))
    for a in range(k):
        for b in range(k):
            np.maximum(blk, sub[a:ny * k:k, b:nx * k:k], out=blk)
    return -blk, x0 + (i0 + 0.5 * k) * cell, y0 + (j0 + 0.5 * k) * cell, k * cell


_RANGE_ROWS = 5_000  # rows per run the plots' y ranges are computed from (evenly spaced; the robust range is a percentile)
_RANGE_PREFIXES = ("truth.force_f.", "ctrl.lambda_hat.", "ctrl.n_hat.")  # inputs of _extra_series


class _RowSample:
    """The rows of a run that set its plots' y ranges, kept as the chunks go by: every row up to
    ``cap`` rows, beyond that every other kept row is dropped and the stride doubles (at most
    ``cap`` evenly spaced rows of a run of any length)."""

    def __init__(self, cap: int = _RANGE_ROWS) -> None:
        self.cap, self.stride, self.seen, self.n = cap, 1, 0, 0
        self.parts: list[dict[str, np.ndarray]] = []

    def add(self, cols: Mapping[str, np.ndarray], names: set[str]) -> None:
        """The rows of one chunk that fall on the stride, of the numeric columns in ``names``."""
        n = len(cols["t"])
        keep = np.flatnonzero(np.arange(self.seen, self.seen + n) % self.stride == 0)
        self.seen += n
        part = {}
        for c in cols:
            if c in names or c.startswith(_RANGE_PREFIXES):
                v = np.asarray(cols[c])
                if v.dtype != object:
                    part[c] = v[keep]
        self.parts.append(part)
        self.n += len(keep)
        while self.n > self.cap:  # (more than once for a chunk of many rows: the same rows as chunk by chunk)
            whole = self.columns()
            self.parts = [{c: v[::2] for c, v in whole.items()}]
            self.stride *= 2
            self.n = len(self.parts[0]["t"])

    def columns(self) -> dict[str, np.ndarray]:
        """The kept rows, one array per column (NaN where a column came later than its first rows)."""
        names = list(dict.fromkeys(c for p in self.parts for c in p))
        return {c: np.concatenate([p[c] if c in p else np.full(len(p["t"]), np.nan) for p in self.parts])
                for c in names}


class _Path:
    """Finite points of one path, at most ``cap``: beyond it every other point is dropped and the
    stride doubles (a run of up to ``cap`` control steps keeps every point)."""

    def __init__(self, cap: int = MAX_PATH_POINTS) -> None:
        self.cap, self.stride, self.seen = cap, 1, 0
        self.parts: list[np.ndarray] = []
        self.n = 0

    def add(self, pts: np.ndarray) -> None:
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        k = np.arange(self.seen, self.seen + len(pts))
        self.seen += len(pts)
        pts = pts[k % self.stride == 0]
        self.parts.append(pts)
        self.n += len(pts)
        if self.n > self.cap:
            allp = np.concatenate(self.parts)
            self.parts, self.stride = [allp[::2]], 2 * self.stride
            self.n = len(self.parts[0])

    def points(self) -> np.ndarray:
        return np.concatenate(self.parts) if self.parts else np.zeros((0, 3))


class RunLogger:
    """One run's entities, sent chunk by chunk (:meth:`send`); :meth:`finish` adds the static paths.

    The decimation keeps every ``output.decimation``-th control step of the whole run and its
    last one; the wheel spin angle (the trapezoid integral of the measured wheel rate) carries
    over from chunk to chunk, so the chunks together give what one pass over the run gives.
    """

    def __init__(self, rec: Any, scenario: Scenario, variant: str | None, meshes: Mapping[str, Any],
                 color: tuple[int, int, int]) -> None:
        self.rec, self.scenario, self.variant, self.meshes, self.color = rec, scenario, variant, meshes, color
        self.base = f"/world/{variant}" if variant else "/world/run"
        self.bounds = [math.inf, -math.inf, math.inf, -math.inf]  # finite truth.base x, y extent [m]
        self._static: set[str] = set()
        self._series: dict[str, list[str]] = {}
        self._spin: tuple[np.ndarray, float, np.ndarray] | None = None  # last (rate, t, angle) sent
        self._paths: dict[str, tuple[_Path, tuple[int, ...], float]] = {}
        self._tail: tuple[dict[str, np.ndarray], int, bool] | None = None  # last row, its index, sent?
        self.last_pose: tuple[float, float, float] | None = None  # the last finite truth (x, y [m], yaw [rad])
        self.sample = _RowSample()  # the rows the plots' y ranges come from
        self._series_names = {"t", *(c for _, names, _ in _series_specs(variant) for c in names)}

    def static_once(self, entity: str) -> bool:
        """True the first time ``entity`` is asked for (log its static components then)."""
        if entity in self._static:
            return False
        self._static.add(entity)
        return True

    def send(self, cols: Mapping[str, np.ndarray], row0: int, *, last: bool) -> None:
        """Rows ``row0 .. row0 + n - 1`` of the run; ``last`` for its final chunk."""
        n = len(cols["t"])
        if n == 0:
            if last and self._tail is not None and not self._tail[2]:
                self._send_rows(self._tail[0], np.array([0]), self._tail[1], spin_new=False)
            return
        dec = self.scenario.spec.output.decimation
        rows = np.arange((-row0) % dec, n, dec)
        if last and (not rows.size or rows[-1] != n - 1):
            rows = np.append(rows, n - 1)  # always keep the last step (divergence point)
        self._extent(cols)
        self._last_pose(cols)
        self.sample.add(cols, self._series_names)
        for cx, cy, lab, colr, radius in (("ctrl.y_d.x", "ctrl.y_d.y", "desired_output", (255, 255, 255), 0.03),
                                          ("ctrl.y.x", "ctrl.y.y", "output", self.color, 0.02),
                                          ("truth.base.x", "truth.base.y", "base_origin", _shade(self.color, 0.0, 0.45), 0.015)):
            if cx in cols:
                path = self._paths.setdefault(lab, (_Path(), colr, radius))[0]
                path.add(np.stack([cols[cx], cols[cy], np.zeros(n)], axis=1))
        self._send_rows(cols, rows, row0, spin_new=True)
        last = getattr(cols, "last_rows", None)  # sil.data.tables.ConcatChunks: without concatenating every column
        self._tail = (last() if last is not None else {k: v[n - 1:] for k, v in cols.items()}, row0 + n - 1,
                      bool(rows.size and rows[-1] == n - 1))

    def _last_pose(self, cols: Mapping[str, np.ndarray]) -> None:
        if "truth.base.yaw" not in cols:
            return
        ok = np.flatnonzero(np.isfinite(np.asarray(cols["truth.base.x"], float)))
        if ok.size:
            i = int(ok[-1])
            self.last_pose = tuple(float(np.nan_to_num(cols[f"truth.base.{a}"][i])) for a in ("x", "y", "yaw"))

    def _extent(self, cols: Mapping[str, np.ndarray]) -> None:
        for j, c in ((0, "truth.base.x"), (2, "truth.base.y")):
            v = np.asarray(cols[c], float)
            v = v[np.isfinite(v)]
            if v.size:
                self.bounds[j] = min(self.bounds[j], float(v.min()))
                self.bounds[j + 1] = max(self.bounds[j + 1], float(v.max()))

    def _send_rows(self, cols: Mapping[str, np.ndarray], rows: np.ndarray, row0: int, *, spin_new: bool) -> None:
        ang = self._spin_angles(cols) if spin_new else self._spin[2][None, :]
        if not rows.size:
            return
        idx = _time_index(cols, rows, row0)
        g = self.scenario.params.geometry
        model = self.meshes.get("model") or {}
        out = _ChunkBatch(self.rec, idx)  # every entity's columns of these rows, sent at the end as one batch
        if "vis.pos.chassis.x" in cols and "chassis" in model and all(f"{w}_wheel" in model for w in WHEELS):
            _log_model_rover(out, self.base, cols, rows, idx, model, self)
        else:
            _log_simple_rover(out, self.base, cols, rows, idx, self.meshes, self.color, g, _fin, ang, self)
        _log_rest(out, self.scenario, self.base, self.variant, cols, rows, idx, self.color, _fin, self)
        out.send()

    def _spin_angles(self, cols: Mapping[str, np.ndarray]) -> np.ndarray:
        """(n, 6) wheel spin angles [rad]: the trapezoid integral of the measured wheel rate from 0
        at the run's first step, continued from the previous chunk."""
        t = cols["t"]
        n = len(t)
        rate = np.stack([_fin(cols[f"meas.wheel_rate.{w}"]) for w in WHEELS], axis=1)
        if self._spin is None:
            inc = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)[:, None]
            ang = np.concatenate([np.zeros((1, 6)), np.cumsum(inc, axis=0)]) if n > 1 else np.zeros((1, 6))
        else:
            r0, t0, a0 = self._spin
            inc = 0.5 * (rate + np.vstack([r0, rate[:-1]])) * np.diff(np.concatenate([[t0], t]))[:, None]
            ang = np.cumsum(np.vstack([a0, inc]), axis=0)[1:]  # sequential: a0 + inc_1 + inc_2 ...
        self._spin = (rate[-1].copy(), float(t[-1]), ang[-1].copy())
        return ang

    def finish(self) -> None:
        """The static paths: desired output y_d, output y, base origin (named by entity, no labels
        in the scene)."""
        import rerun as rr

        for name, (path, colr, radius) in self._paths.items():
            pts = path.points()
            if len(pts) >= 2:
                pts = pts + np.array([0.0, 0.0, 0.01])
                self.rec.log(f"{self.base}/paths/{name}", rr.LineStrips3D([pts], colors=[colr], radii=radius), static=True)


class _RowsOf(Mapping):
    """The numeric columns of ``cols`` at ``rows``, each taken when first asked for."""

    def __init__(self, cols: Mapping[str, np.ndarray], rows: np.ndarray) -> None:
        self._cols, self._rows = cols, rows
        self._got: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        v = self._got.get(key)
        if v is None:
            c = np.asarray(self._cols[key])
            if c.dtype == object:
                raise KeyError(key)
            v = self._got[key] = c[self._rows]
        return v

    def __contains__(self, key: object) -> bool:
        return key in self._cols and np.asarray(self._cols[key]).dtype != object

    def __iter__(self) -> Any:
        return (k for k in self._cols if k in self)

    def __len__(self) -> int:
        return sum(1 for _ in self)


class _ChunkBatch:
    """The rows of one chunk for every entity, sent as one Arrow record batch.

    Stands in for the recording stream while a chunk is logged: ``send_columns`` with the
    chunk's time index collects the entity's component columns (Rerun's own serialisation,
    ``ComponentColumn.as_arrow_array``) and ``log`` (the static parts) goes straight to the
    stream. :meth:`send` hands them over in one ``send_record_batch``, which Rerun splits into one
    chunk per entity: the same chunks as one ``send_columns`` per entity, for one call.
    """

    def __init__(self, rec: Any, idx: Sequence[Any]) -> None:
        import pyarrow as pa

        self.rec, self.idx, self._pa = rec, idx, pa
        self.fields: list[Any] = []
        self.arrays: list[Any] = []
        for tc in idx:
            name = tc.timeline_name()
            arr = tc.as_arrow_array()
            self.fields.append(pa.field(name, arr.type, metadata={b"rerun:kind": b"index",
                                                                   b"rerun:index_name": name.encode()}))
            self.arrays.append(arr)
        self._n_index = len(self.fields)

    def log(self, *args: Any, **kw: Any) -> None:
        self.rec.log(*args, **kw)

    def send_columns(self, entity: str, *, indexes: Sequence[Any], columns: Any) -> None:
        if indexes is not self.idx:
            raise ValueError(f"{entity}: a chunk's entities share its time index")
        for c in columns:
            d = c.component_descriptor()
            self._add(entity, d.component, d.archetype, d.component_type, c.as_arrow_array())

    def scalars(self, entity: str, data: np.ndarray) -> None:
        """``Scalars`` of ``data`` (rows, k): k series of the entity, as ``rr.Scalars.columns(scalars=data)``."""
        pa = self._pa
        n, k = data.shape
        arr = pa.ListArray.from_arrays(pa.array(np.arange(0, (n + 1) * k, k, dtype=np.int32)),
                                       pa.array(np.ascontiguousarray(data, dtype=np.float64).ravel()))
        self._add(entity, "Scalars:scalars", "rerun.archetypes.Scalars", "rerun.components.Scalar", arr)

    def transforms(self, entity: str, translation: np.ndarray, quaternion_xyzw: np.ndarray) -> None:
        """One ``Transform3D`` (translation, quaternion xyzw) per row, as ``rr.Transform3D.columns``
        (float32, one instance per row)."""
        pa = self._pa
        for comp, ctype, v in (("Transform3D:translation", "rerun.components.Translation3D", translation),
                               ("Transform3D:quaternion", "rerun.components.RotationQuat", quaternion_xyzw)):
            v = np.ascontiguousarray(v, dtype=np.float32)
            n, k = v.shape
            inner = pa.FixedSizeListArray.from_arrays(pa.array(v.ravel()), type=pa.list_(pa.field("item", pa.float32(), nullable=False), k))
            arr = pa.ListArray.from_arrays(pa.array(np.arange(n + 1, dtype=np.int32)), inner)
            self._add(entity, comp, "rerun.archetypes.Transform3D", ctype, arr)

    def _add(self, entity: str, component: str, archetype: str | None, component_type: str | None, arr: Any) -> None:
        meta = {b"rerun:kind": b"data", b"rerun:entity_path": entity.encode(), b"rerun:component": component.encode()}
        if archetype:
            meta[b"rerun:archetype"] = archetype.encode()
        if component_type:
            meta[b"rerun:component_type"] = component_type.encode()
        self.fields.append(self._pa.field(f"{entity}:{component}", arr.type, metadata=meta))
        self.arrays.append(arr)

    def send(self) -> None:
        if len(self.fields) > self._n_index:
            pa = self._pa
            self.rec.send_record_batch(pa.RecordBatch.from_arrays(self.arrays, schema=pa.schema(self.fields)))


def _fin(a: np.ndarray) -> np.ndarray:
    """Finite copy for the scene (a diverged last row must not poison transforms)."""
    return np.nan_to_num(np.asarray(a, float), nan=0.0, posinf=0.0, neginf=0.0)


def patch_color(mu: float) -> tuple[int, int, int]:
    """RGB of a friction patch of longitudinal ``mu``: a pink-to-crimson ramp (a hue the ground's
    viridis never takes), lighter = less grip: μ ≤ 0.1 light pink, μ ≥ 1.2 dark crimson."""
    f = float(np.clip((mu - 0.1) / 1.1, 0.0, 1.0))
    lo, hi = np.array([255.0, 150.0, 230.0]), np.array([150.0, 0.0, 60.0])
    return tuple(int(round(x)) for x in lo + f * (hi - lo))  # type: ignore[return-value]


def _patch_rects(scenario: Scenario) -> list[tuple[tuple[float, float], tuple[float, float], str, tuple[int, int, int]]]:
    """((x_min, x_max), (y_min, y_max)) [m], label and colour of each friction patch."""
    out = []
    for pa in scenario.spec.terrain.patches:
        lat = pa.mu_long if pa.mu_lat is None else pa.mu_lat
        out.append(((float(pa.x_m[0]), float(pa.x_m[1])), (float(pa.y_m[0]), float(pa.y_m[1])),
                    f"μ {pa.mu_long:g} long / {lat:g} lat", patch_color(pa.mu_long)))
    return out


def _patch_label_points(scenario: Scenario, ground: _Ground, near: tuple[float, float] | None) -> np.ndarray:
    """(k, 3) [m] per patch the point where its label goes: its point nearest to ``near`` (the
    rover's last position, which the eye opens on), clamped to the drawn ground, on the ground."""
    rects = _patch_rects(scenario)
    h, x0, y0, (dx, dy) = ground.grid
    gx = (x0, x0 + dx * (h.shape[1] - 1))
    gy = (y0, y0 + dy * (h.shape[0] - 1))
    px, py = near if near is not None else (0.0, 0.0)
    pts = []
    for xr, yr, _, _ in rects:
        lx = float(np.clip(np.clip(px, *xr), *gx))
        ly = float(np.clip(np.clip(py, *yr), *gy))
        pts.append((lx, ly, float(grid_heights_at(*ground.grid, lx, ly))))
    return np.asarray(pts, float).reshape(-1, 3)


def _log_patches(rec: Any, scenario: Scenario, ground: _Ground, near: tuple[float, float] | None) -> None:
    """Friction patches on the ground (:func:`sil.view.ground.log_regions` at ``/world/patches``):
    each a draped outline, a translucent tint and a label ``μ <long> long / <lat> lat`` at its
    point nearest to ``near``, coloured by :func:`patch_color`."""
    rects = _patch_rects(scenario)
    if not rects:
        return
    at = _patch_label_points(scenario, ground, near)[:, :2]
    log_regions(rec, "/world/patches", [(xr, yr) for xr, yr, _, _ in rects], [c for *_, c in rects],
                [lab for _, _, lab, _ in rects], ground.grid, label_at=at)


def _legend_markdown(scenario: Scenario, ground: _Ground) -> str:
    """The ground's legend (``/legend/ground``, a TextDocument): what is drawn, its colour scale,
    the patches and their μ."""
    lo, hi = ground.value_range
    lines = [f"## Ground: {scenario.name}", "", f"- {ground.what}."]
    if hi > lo:
        what = "elevation" if scenario.spec.terrain.kind == "incline" else "height"
        lines.append(f"- Colour: {what} on the viridis scale, dark purple {lo:+.3f} m → blue → green → "
                     f"yellow {hi:+.3f} m (lighter = higher)"
                     + (f"; hill-shaded (sun from the north-west, slopes exaggerated ×{ground.relief:.3g} in the shading "
                        "only: the drawn surface is true)." if ground.relief else "."))
    else:
        lines.append("- Colour: one shade (the ground is level).")
    def per_wheel(mu: Sequence[float]) -> str:
        return f"{mu[0]:g}" if len(set(mu)) == 1 else ", ".join(f"{w} {x:g}" for w, x in zip(WHEELS, mu))

    mu_long, mu_lat = scenario.true_friction()
    lines.append(f"- Ground friction (true): μ long {per_wheel(mu_long)}; μ lat {per_wheel(mu_lat)}.")
    rects = _patch_rects(scenario)
    if rects:
        lines += ["", "Friction patches (outline and tint on the ground, pink = slippery → crimson = grippy):", ""]
        for (xr, yr, lab, c) in rects:
            lines.append(f"- x {xr[0]:g} .. {xr[1]:g} m, y {yr[0]:g} .. {yr[1]:g} m: {lab} "
                         f"(colour #{c[0]:02x}{c[1]:02x}{c[2]:02x})")
    return "\n".join(lines) + "\n"


def _log_events(rec: Any, scenario: Scenario, variant: str | None, cols: Mapping[str, np.ndarray],
                events: Sequence[Mapping[str, Any]], color: tuple[int, int, int]) -> None:
    """Slip events: one text-log entry each at its start (and the run's end state), a cross on
    the wheel's force, residual and ratio plots, a marker at the wheel in the scene."""
    import rerun as rr

    ev = sorted(events, key=lambda e: float(e["t_start_s"]))
    # without events only the end row's time is logged: read only "t" (a Timeseries reads whole
    # row groups of the columns asked for, about 1 s of the close for all ~300 of a long row group)
    got = _rows_at(cols, [float(e["t_start_s"]) for e in ev], columns=None if ev else ["t"])
    if got is None:
        return
    at, cols = got  # the rows at the event starts and the last row, and every column there
    t = np.asarray(cols["t"], float)
    tag = f"{variant}: " if variant else ""
    sfx = f"/{variant}" if variant else ""
    times = [float(e["t_start_s"]) for e in ev] + [float(t[-1])]
    texts = [f"{tag}{e['wheel']} slips ({e['axis']}) from {float(e['t_start_s']):.2f} to {float(e['t_end_s']):.2f} s"
             for e in ev] + [f"{tag}run ends at {float(t[-1]):.2f} s with {len(ev)} slip event(s)"]
    levels = ["WARN"] * len(ev) + ["INFO"]
    order = np.argsort(times, kind="stable")
    t_ns = (np.round(np.asarray(times)[order] * 1e9).astype(np.int64)).astype("timedelta64[ns]")
    rows = at[np.searchsorted(t, np.asarray(times)[order]).clip(0, t.size - 1)]
    rec.send_columns(f"/events{sfx}", indexes=[rr.TimeColumn("sim_time", duration=t_ns),
                                               rr.TimeColumn("step", sequence=rows.astype(np.int64))],
                     columns=rr.TextLog.columns(text=[texts[i] for i in order], level=[levels[i] for i in order]))
    if not ev:
        return
    extra = _extra_series(cols)
    marker = (230, 30, 30)
    by_wheel: dict[str, list[int]] = {}
    for e in ev:
        by_wheel.setdefault(str(e["wheel"]), []).append(int(min(np.searchsorted(t, float(e["t_start_s"])), t.size - 1)))
    for w, idx in by_wheel.items():
        idx_a = np.asarray(sorted(set(idx)), dtype=np.int64)  # positions in the rows read
        tcol = [rr.TimeColumn("sim_time", duration=np.round(t[idx_a] * 1e9).astype(np.int64).astype("timedelta64[ns]")),
                rr.TimeColumn("step", sequence=at[idx_a])]
        targets = [(f"/plots/wheels/{w}/{a}{sfx}/slip", est) for a, est in
                   (("normal", f"ctrl.n_hat.{w}"), ("long", f"ctrl.lambda_hat.long_{w}"), ("lat", f"_lat_est_{w}"))]
        targets += [(f"/plots/residual/{w}/{a}{sfx}/slip", f"_res_{a}_{w}") for a in ("normal", "long", "lat")]
        targets.append((f"/plots/ratio/long{sfx}/slip_{w}", f"ratio.{w}.long"))
        for entity, col in targets:
            y = cols.get(col, extra.get(col))
            if y is None:
                continue
            rec.log(entity, rr.SeriesPoints(colors=[marker], markers=["cross"], marker_sizes=[9.0],
                                            names=[f"{tag}{w} slip start"]), static=True)
            rec.send_columns(entity, indexes=tcol, columns=rr.Scalars.columns(scalars=np.nan_to_num(np.asarray(y, float)[idx_a])))
    # markers in the scene: the slipping wheel's position at each event start (static)
    p = wheel_world_xy(cols, scenario)
    pts = []
    for w, idx in by_wheel.items():
        j = WHEELS.index(w)
        for i in sorted(set(idx)):
            pts.append((float(p[i, j, 0]), float(p[i, j, 1]), 0.05))
    base = f"/world/{variant}" if variant else "/world/run"
    rec.log(f"{base}/slip_starts", rr.Points3D(np.nan_to_num(np.asarray(pts)), colors=[marker], radii=[0.12]), static=True)


def _rows_at(cols: Mapping[str, np.ndarray], times: Sequence[float],
             columns: Sequence[str] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """(rows, columns at them): the sorted row indices ``searchsorted(t, times)`` (clipped to the
    run) and the last row, and every column (or those of ``columns``) at those rows; of a
    :class:`sil.data.tables.Timeseries` only the row groups holding them are read (the events of
    a long run do not load its columns whole). None if the run has no rows."""
    if hasattr(cols, "take"):
        n = int(cols.num_rows)
        if not n or "t" not in cols:
            return None
        rows = np.unique(np.append(cols.searchsorted("t", times).clip(0, n - 1), n - 1))
        return rows, cols.take(rows, columns)
    t = np.asarray(cols.get("t", ()), float)
    if not t.size:
        return None
    rows = np.unique(np.append(np.searchsorted(t, np.asarray(times, float)).clip(0, t.size - 1), t.size - 1))
    return rows, {k: np.asarray(v)[rows] for k, v in cols.items() if columns is None or k in columns}


def _log_run(rec: Any, scenario: Scenario, variant: str | None, cols: Mapping[str, np.ndarray],
             meshes: Mapping[str, Any], color: tuple[int, int, int]) -> "RunLogger":
    """One whole run in one pass (the paths included)."""
    log = RunLogger(rec, scenario, variant, meshes, color)
    log.send(cols, 0, last=True)
    log.finish()
    return log


def _log_model_rover(rec: Any, base: str, cols: Mapping[str, np.ndarray], rows: np.ndarray, idx: list[Any],
                     model: Mapping[str, Any], log: "RunLogger") -> None:
    """Chassis and wheels from the twin's own visual geoms, posed by its ``visual_poses()``."""
    def pose(name: str) -> tuple[np.ndarray, np.ndarray]:
        p = np.stack([cols[f"vis.pos.{name}.{a}"][rows] for a in "xyz"], axis=1)
        q = np.stack([cols[f"vis.quat.{name}.{a}"][rows] for a in ("qx", "qy", "qz", "qw")], axis=1)  # xyzw
        bad = ~(np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5))
        p[bad] = 0.0
        q[bad] = (0.0, 0.0, 0.0, 1.0)
        return p, q

    pc, qc = pose("chassis")
    rec.transforms(f"{base}/rover", pc, qc)
    if log.static_once(f"{base}/rover/body"):
        _mesh(rec, f"{base}/rover/body", model["chassis"])
    # the six wheel poses in the chassis frame, all wheels' rows at once: p_rel = Rcᵀ (p_w - p_c), q_rel = qc⁻¹ qw
    m = len(rows)
    pw, qw = (np.concatenate(a) for a in zip(*(pose(w) for w in WHEELS)))
    rc_inv = meshes.quat_conj_xyzw(np.tile(qc, (len(WHEELS), 1)))
    rel_p = meshes.quat_rotate_xyzw(rc_inv, pw - np.tile(pc, (len(WHEELS), 1)))
    rel_q = meshes.quat_mul_xyzw(rc_inv, qw)
    for j, w in enumerate(WHEELS):
        rec.transforms(f"{base}/rover/{w}", rel_p[j * m:(j + 1) * m], rel_q[j * m:(j + 1) * m])
        if log.static_once(f"{base}/rover/{w}/tyre"):
            _mesh(rec, f"{base}/rover/{w}/tyre", model[f"{w}_wheel"])


def _mesh(rec: Any, entity: str, m: Any) -> None:
    import rerun as rr

    colors = m.vertex_colors
    rec.log(entity, rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.faces, vertex_normals=m.vertex_normals,
                              vertex_colors=None if colors is None else np.asarray(colors)[:, :4]), static=True)


def _log_simple_rover(rec: Any, base: str, cols: Mapping[str, np.ndarray], rows: np.ndarray, idx: list[Any],
                      meshes: Mapping[str, Any], color: tuple[int, int, int], g: Any, fin: Any, ang: np.ndarray,
                      log: "RunLogger") -> None:
    """Box body and cylinder wheels from the parameter set, posed by the planar truth; ``ang``
    (n, 6) the wheels' spin angles at the chunk's rows."""
    import rerun as rr

    body = meshes["body"]
    wheel = meshes["wheel"]
    if log.static_once(f"{base}/rover/body"):
        rec.log(f"{base}/rover/body", rr.Mesh3D(vertex_positions=body.vertices, triangle_indices=body.faces,
                                                vertex_normals=body.vertex_normals, albedo_factor=(*color, 255)), static=True)
    x, y, z, yaw = (fin(cols[f"truth.base.{a}"][rows]) for a in ("x", "y", "z", "yaw"))
    rec.transforms(f"{base}/rover", np.stack([x, y, z], axis=1), _quat_z(yaw))
    wxy = g.wheel_xy()
    for j, w in enumerate(WHEELS):
        steer = fin(cols[f"meas.steer.{w}"][rows]) if w in STEER else np.zeros(len(rows))
        if log.static_once(f"{base}/rover/{w}/tyre"):
            rec.log(f"{base}/rover/{w}/tyre", rr.Mesh3D(vertex_positions=wheel.vertices, triangle_indices=wheel.faces,
                                                        vertex_normals=wheel.vertex_normals,
                                                        vertex_colors=meshes["wheel_colors"]), static=True)
        tr = np.tile([wxy[j, 0], wxy[j, 1], 0.0], (len(rows), 1))
        rec.transforms(f"{base}/rover/{w}", tr, _quat_zy(steer, ang[rows, j]))


def _extra_series(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Series the plots need beyond the columns: the axle sums of the true lateral forces, the
    estimated lateral force per wheel (axle λ̂ split by n̂) and the residuals estimate − true
    filtered per wheel and axis (``_res_<axis>_<W>``)."""
    extra: dict[str, np.ndarray] = {}
    if "truth.force_f.FL.lat" in cols:
        extra["_lat_front_true"] = cols["truth.force_f.FL.lat"] + cols["truth.force_f.FR.lat"]
        extra["_lat_centre_true"] = cols["truth.force_f.CL.lat"] + cols["truth.force_f.CR.lat"]
    est = _lambda_per_wheel(cols)
    if est is not None:
        for j, w in enumerate(WHEELS[:4]):  # the rear wheels have no lateral constraint (no λ)
            extra[f"_lat_est_{w}"] = est[1][:, j]
    for w in WHEELS:
        for axis, e in (("normal", f"ctrl.n_hat.{w}"), ("long", f"ctrl.lambda_hat.long_{w}"), ("lat", f"_lat_est_{w}")):
            ev = cols.get(e, extra.get(e))
            tv = cols.get(f"truth.force_f.{w}.{axis}")
            if ev is not None and tv is not None and np.any(np.isfinite(tv)):
                extra[f"_res_{axis}_{w}"] = np.asarray(ev, float) - np.asarray(tv, float)
    return extra


# contact-force arrows [m per N]: the normal force as it is, the tractive part (horizontal)
# magnified so that tens of newtons show beside hundreds
ARROW_NORMAL_M_PER_N = 1.0 / 250.0
ARROW_TRACTIVE_M_PER_N = 1.0 / 50.0


def _log_rest(rec: Any, scenario: Scenario, base: str, variant: str | None, cols: Mapping[str, np.ndarray],
              rows: np.ndarray, idx: list[Any], color: tuple[int, int, int], fin: Any, log: "RunLogger") -> None:
    """Look-ahead points, force arrows and the time series at the chunk's ``rows``."""
    import rerun as rr

    # look-ahead points (actual, desired)
    if "ctrl.y.x" in cols and "ctrl.y_d.x" in cols:
        pts = np.stack([np.stack([fin(cols["ctrl.y.x"][rows]), fin(cols["ctrl.y.y"][rows]), np.zeros(len(rows))], axis=1),
                        np.stack([fin(cols["ctrl.y_d.x"][rows]), fin(cols["ctrl.y_d.y"][rows]), np.zeros(len(rows))], axis=1)],
                       axis=1).reshape(-1, 3)
        rec.send_columns(f"{base}/lookahead", indexes=idx,
                         columns=[*rr.Points3D.columns(positions=pts).partition(np.full(len(rows), 2)),
                                  *rr.Points3D.columns(colors=np.tile([[*color, 255], [255, 255, 255, 255]], (len(rows), 1)),
                                                       radii=np.full(2 * len(rows), 0.06)).partition(np.full(len(rows), 2))])
    # contact-force arrows at the contact points: true (red, wide) and estimated (cyan, thin, on top)
    sub = _RowsOf(cols, rows)
    heading, contact = _wheel_frames(sub, scenario)
    fl = np.stack([sub[f"truth.force_f.{w}.long"] for w in WHEELS], axis=1)
    ft = np.stack([sub[f"truth.force_f.{w}.lat"] for w in WHEELS], axis=1)
    fn = np.stack([sub[f"truth.force_f.{w}.normal"] for w in WHEELS], axis=1)
    true_rgba, est_rgba = (230, 40, 40, 255), (40, 210, 240, 255)
    zero = np.zeros_like(fn)
    _send_arrows(rec, f"{base}/forces/true", idx, fin(contact), fin(_forces_world(zero, zero, fn, heading)) * ARROW_NORMAL_M_PER_N,
                 true_rgba, 0.035, log)
    _send_arrows(rec, f"{base}/forces/true_tractive", idx, fin(contact),
                 fin(_forces_world(fl, ft, zero, heading)) * ARROW_TRACTIVE_M_PER_N, true_rgba, 0.035, log)
    est = _lambda_per_wheel(sub)
    if est is not None and "ctrl.n_hat.FL" in sub:
        nh = np.stack([sub[f"ctrl.n_hat.{w}"] for w in WHEELS], axis=1)
        _send_arrows(rec, f"{base}/forces/estimated", idx, fin(contact),
                     fin(_forces_world(zero, zero, nh, heading)) * ARROW_NORMAL_M_PER_N, est_rgba, 0.015, log)
        _send_arrows(rec, f"{base}/forces/estimated_tractive", idx, fin(contact),
                     fin(_forces_world(est[0], est[1], zero, heading)) * ARROW_TRACTIVE_M_PER_N, est_rgba, 0.015, log)
    # time series
    extra = {k: v[rows] for k, v in _extra_series(cols).items()}
    for entity, names, series in _series_specs(variant):
        have = [(c, s) for c, s in zip(names, series) if c in sub or c in extra]
        if not have:
            continue
        data = np.stack([sub[c] if c in sub else extra[c] for c, _ in have], axis=1)
        labels = [s for _, s in have]
        if log._series.get(entity) != labels:  # the series' names and styles once (again if the set changes)
            log._series[entity] = labels
            colors, widths, visible = _series_style(labels, color)
            rec.log(entity, rr.SeriesLines(names=labels, colors=colors, widths=widths, visible_series=visible), static=True)
        rec.scalars(entity, data)


def _series_style(labels: Sequence[str], color: tuple[int, int, int]) -> tuple[list[tuple[int, int, int]], list[float], list[bool]]:
    """(colours, widths, visible) per series. Estimate vs truth plots: the estimate wide in the
    variant's colour, the filtered truth thin and dark (same hue), the raw truth hidden (grey);
    other plots: :func:`_series_colors` at one width."""
    cols, widths, vis = [], [], []
    roles = ["est" if "estimated" in s else "truef" if "true filtered" in s else "true" if "true" in s else None
             for s in labels]
    if all(r is not None for r in roles):
        for r in roles:
            cols.append(color if r == "est" else _shade(color, 0.0, 0.62) if r == "truef" else (150, 150, 150))
            widths.append(_WIDTH_EST if r == "est" else _WIDTH_TRUE)
            vis.append(r != "true" or "truef" not in roles)
        return cols, widths, vis
    return _series_colors(labels, color), [1.6] * len(labels), [True] * len(labels)


def _series_colors(labels: Sequence[str], color: tuple[int, int, int]) -> list[tuple[int, int, int]]:
    """One hue per variant (its colour in the 3D scene), one shade per role: the estimate in the
    variant's colour, raw truth lighter, filtered truth darker; other groups a ramp of shades."""

    def mix(c: tuple[int, int, int], to: float, f: float) -> tuple[int, int, int]:
        return tuple(int(round(x + (to - x) * f)) for x in c)  # type: ignore[return-value]

    roles = []
    for s in labels:
        if "estimated" in s:
            roles.append(color)
        elif "true filtered" in s:
            roles.append(mix(color, 0.0, 0.45))
        elif s.endswith("true"):
            roles.append(mix(color, 255.0, 0.55))
        else:
            roles.append(None)
    if all(r is not None for r in roles):
        return roles  # type: ignore[return-value]
    k = len(labels)
    return [mix(color, 0.0, 0.5) if k == 1 else
            (mix(color, 0.0, 0.5 * (1 - 2 * i / (k - 1))) if i < (k - 1) / 2 else mix(color, 255.0, 0.6 * (2 * i / (k - 1) - 1)))
            for i in range(k)]


def _send_arrows(rec: Any, entity: str, idx: list[Any], origins: np.ndarray, vectors: np.ndarray,
                 color: tuple[int, int, int, int], radius: float = 0.015, log: "RunLogger | None" = None) -> None:
    import rerun as rr

    m = origins.shape[0]
    if log is None or log.static_once(entity):
        rec.log(entity, rr.Arrows3D.from_fields(colors=[color], radii=[radius]), static=True)
    rec.send_columns(entity, indexes=idx,
                     columns=rr.Arrows3D.columns(origins=origins.reshape(-1, 3), vectors=vectors.reshape(-1, 3)).partition(np.full(m, 6)))

