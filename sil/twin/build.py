"""Compile the twin's MuJoCo model for one scenario: generated MJCF + MjSpec edits."""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from rovertrac.params import ParameterError, RoverParams
from sil.twin import mjcf
from sil.twin.settings import MIN_CELL_CYLINDER_M, TwinSettings, heightfield_shape, load_heightfield_npy

__all__ = ["build_spec", "build_model", "export_xml", "terrain_heights"]


def terrain_heights(settings: TwinSettings) -> np.ndarray | None:
    """(nrow, ncol) [m] heights of an NPY or procedural heightfield (None for flat, incline, PNG)."""
    t = settings.terrain
    if t.kind != "heightfield":
        return None
    if t.hfield_path is None:
        n = int(round(t.size_m / t.cell_m)) + 1
        return mjcf.procedural_heights(t.seed, n, t.cell_m, t.amplitude_m, t.flat_radius_m)
    if t.hfield_path.lower().endswith(".npy"):
        return load_heightfield_npy(t.hfield_path)  # checked header, allow_pickle=False
    return None


def build_spec(params: RoverParams, settings: TwinSettings) -> mujoco.MjSpec:
    """MjSpec of the rover for these settings (terrain, cone, time step, actuation, zcm)."""
    if settings.zcm is not None:
        params = params.with_overrides({"geometry": {"zcm": settings.zcm}})
    spec = mujoco.MjSpec.from_string(mjcf.rover_xml(params))
    spec.option.timestep = settings.dt_s
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL if settings.cone == "pyramidal" else mujoco.mjtCone.mjCONE_ELLIPTIC
    if settings.cone != "box":  # one contact per wheel: geom B only feeds the box construction
        for w in mjcf.WHEELS:
            g = spec.geom(f"{w}_collision_b")
            g.contype = 0
            g.conaffinity = 0
    if settings.steer_actuation == "port":
        spec.delete(spec.actuator("steer_FR"))
    t = settings.terrain
    if t.wheel_collision == "capsule":
        for w in mjcf.WHEELS:
            for ab in "ab":
                g = spec.geom(f"{w}_collision_{ab}")
                g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
                g.size = [params.geometry.Rw, 0.5 * params.geometry.wheel_width, 0.0]
    world = spec.worldbody
    kw = dict(contype=1, conaffinity=2, condim=3, group=0)
    if t.kind in ("flat", "incline"):
        world.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **kw)
        if t.kind == "incline":
            a, h = math.radians(t.incline_deg), math.radians(t.incline_heading_deg)
            g = params.inertia.gu
            # gravity in slope coordinates: downhill component g sin a, normal component g cos a
            spec.option.gravity = [-g * math.sin(a) * math.cos(h), -g * math.sin(a) * math.sin(h), -g * math.cos(a)]
    else:
        hf = spec.add_hfield(name="terrain")
        half = 0.5 * t.size_m
        if t.hfield_path is not None and t.hfield_path.lower().endswith(".png"):
            nrow, ncol = heightfield_shape(t.hfield_path)  # regular file, bounded size, intact PNG
            cell = t.size_m / (max(nrow, ncol) - 1)
            hf.file = os.path.abspath(t.hfield_path)
            hf.size = [half, half, max(t.amplitude_m, 1e-6), 0.5]
            zmin = 0.0
        else:
            h = terrain_heights(settings)
            nrow, ncol = h.shape
            cell = t.size_m / (max(nrow, ncol) - 1)
            zmin, zmax = float(h.min()), float(h.max())
            span = max(zmax - zmin, 1e-6)
            hf.nrow, hf.ncol = nrow, ncol
            hf.size = [half, half, span, 0.5]
            hf.userdata = ((h - zmin) / span).astype(np.float32).ravel().tolist()
        if t.wheel_collision == "cylinder" and cell < MIN_CELL_CYLINDER_M - 1e-12:
            raise ParameterError(f"terrain.hfield_path: cell {cell:.3f} m < {MIN_CELL_CYLINDER_M} m with cylinder wheels "
                                 "(mujoco.md: multi-contact load ripple); use wheel_collision='capsule'")
        world.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=[0, 0, zmin], **kw)
    return spec


def build_model(params: RoverParams, settings: TwinSettings) -> tuple[mujoco.MjSpec, mujoco.MjModel]:
    spec = build_spec(params, settings)
    return spec, spec.compile()


def export_xml(params: RoverParams, settings: TwinSettings | None = None, path: str | None = None) -> str:
    """MJCF text of the compiled scenario model (rover + terrain + edits); written to ``path`` if given."""
    spec, _ = build_model(params, settings or TwinSettings())
    text = spec.to_xml()
    if path is not None:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    return text
