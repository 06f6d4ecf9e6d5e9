"""The ground as a person sees it: a shaded, height-coloured mesh of a height grid, and the
regions (friction or soil patches) drawn on it.

:func:`ground_mesh` is pure numpy: a regular grid of heights becomes vertices, two triangles per
cell, vertex normals from the grid's finite differences and vertex colours from a perceptual
colormap of the height (viridis by default: its lightness rises monotonically, so light means
high in every part of the scale, and it reads in grey and for colour-blind eyes).
:func:`log_ground` sends it to a Rerun stream, static (rigid ground: once) or at a ``sim_time``
(a soil surface that changes: call it again every few seconds with the new grid and the same
``value_range``, so that a colour keeps its height). :func:`log_regions` draws rectangles on
the ground as draped outlines, a translucent tint and a label each.

Grid layout (MuJoCo's heightfield layout): ``heights[i, j]`` is the height [m] at
x = x0 + j·dx, y = y0 + i·dy (rows along y, columns along x).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import numpy as np

__all__ = ["GroundMesh", "ground_mesh", "height_colors", "log_ground", "grid_heights_at", "log_regions",
           "in_view", "hillshade", "grid_normals", "DEFAULT_COLORMAP", "VIEWER_FOV_Y_DEG"]

DEFAULT_COLORMAP = "viridis"  # matplotlib's perceptually uniform map, lightness monotone in the value
VIEWER_FOV_Y_DEG = 55.0  # the Rerun 3D view's default vertical field of view (re_viewer Eye::DEFAULT_FOV_Y)


class GroundMesh(NamedTuple):
    vertices: np.ndarray  # (ny·nx, 3) float32 [m]
    triangles: np.ndarray  # (2·(ny−1)·(nx−1), 3) uint32, counter-clockwise seen from above (+z)
    vertex_normals: np.ndarray  # (ny·nx, 3) float32, unit, z > 0
    vertex_colors: np.ndarray  # (ny·nx, 4) uint8 RGBA


def _cells(cell_m: float | Sequence[float]) -> tuple[float, float]:
    """(dx, dy) [m] from one cell size or a (dx, dy) pair."""
    if np.ndim(cell_m) == 0:
        dx = dy = float(cell_m)  # type: ignore[arg-type]
    else:
        dx, dy = (float(c) for c in cell_m)  # type: ignore[union-attr]
    if not (dx > 0 and dy > 0 and math.isfinite(dx) and math.isfinite(dy)):
        raise ValueError(f"cell_m must be finite and > 0, got {cell_m!r}")
    return dx, dy


# viridis (matplotlib's default map, CC0) at 17 evenly spaced points, 8-bit sRGB: the default map
# without importing matplotlib into a recorded run (a run imports only what it uses,
# tests/test_startup_imports.py); linear interpolation between them keeps the lightness monotone
_VIRIDIS_17 = ((68, 1, 84), (72, 24, 106), (71, 45, 123), (66, 64, 134), (59, 82, 139), (51, 99, 141),
               (44, 114, 142), (38, 130, 142), (33, 145, 140), (31, 160, 136), (40, 174, 128), (63, 188, 115),
               (94, 201, 98), (132, 212, 75), (173, 220, 48), (216, 226, 25), (253, 231, 37))


def _lut(colormap: str) -> np.ndarray:
    """(256, 3) uint8: the colormap sampled at 256 points (viridis from its anchors; any other
    name through matplotlib)."""
    x = np.linspace(0.0, 1.0, 256)
    if colormap == "viridis":
        a = np.asarray(_VIRIDIS_17, float)
        xa = np.linspace(0.0, 1.0, len(a))
        return (np.stack([np.interp(x, xa, a[:, k]) for k in range(3)], axis=1) + 0.5).astype(np.uint8)
    from matplotlib import colormaps

    return (np.asarray(colormaps[colormap](x))[:, :3] * 255.0 + 0.5).astype(np.uint8)


def height_colors(values: np.ndarray, value_range: tuple[float, float] | None = None,
                  colormap: str = DEFAULT_COLORMAP, alpha: int = 255) -> np.ndarray:
    """(…, 4) uint8 RGBA of ``values`` through ``colormap`` (a matplotlib colormap name), the
    scale running from ``value_range`` = (lo, hi) (default: the finite values' min and max).
    Values outside the range take the end colours; a range of zero width (flat ground) gives
    the colour of the scale's middle; NaN gives the low end."""
    v = np.asarray(values, float)
    if value_range is None:
        fin = v[np.isfinite(v)]
        value_range = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 0.0)
    lo, hi = (float(x) for x in value_range)
    if hi > lo:
        s = np.clip((v - lo) / (hi - lo), 0.0, 1.0)
    else:
        s = np.full(v.shape, 0.5)
    s = np.nan_to_num(s, nan=0.0)
    lut = _lut(colormap)
    rgb = lut[np.rint(s * 255.0).astype(np.intp)]
    return np.concatenate([rgb, np.full(v.shape + (1,), alpha, np.uint8)], axis=-1)


def grid_normals(heights: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """(ny, nx, 3) unit normals (−∂h/∂x, −∂h/∂y, 1)/‖·‖ of the surface z = h(x, y), the slopes by
    second-order finite differences (central inside, one-sided second order at the edges; a grid
    of 2 samples along an axis has the one first-order difference)."""
    h = np.asarray(heights, float)
    ny, nx = h.shape
    hx = np.gradient(h, dx, axis=1, edge_order=2 if nx >= 3 else 1) if nx >= 2 else np.zeros_like(h)
    hy = np.gradient(h, dy, axis=0, edge_order=2 if ny >= 3 else 1) if ny >= 2 else np.zeros_like(h)
    n = np.stack([-hx, -hy, np.ones_like(h)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _triangles(ny: int, nx: int) -> np.ndarray:
    idx = np.arange(ny * nx, dtype=np.uint32).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    # a (x, y), b (x + dx, y), c (x + dx, y + dy), d (x, y + dy): a-b-c and a-c-d turn counter-clockwise from +z
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.uint32)


SUN_AZIMUTH_DEG, SUN_ELEVATION_DEG = 315.0, 45.0  # the hill-shading sun: from the north-west, 45° up (cartography's convention)


def hillshade(heights: np.ndarray, dx: float, dy: float, exaggeration: float) -> np.ndarray:
    """(ny, nx) brightness factors of a cartographic hill shading: 0.5 + 0.5 (n·s)/(ẑ·s) with n
    the unit normal of the surface with its slopes exaggerated ``exaggeration`` times and s the
    sun (:data:`SUN_AZIMUTH_DEG`, :data:`SUN_ELEVATION_DEG`), clipped to 0.35 .. 1.35: 1 on level
    ground, brighter on slopes facing the sun, darker on those facing away. It shows relief of
    a few centimetres that the viewer's own lighting of the true normals leaves invisible."""
    n = grid_normals(np.asarray(heights, float) * float(exaggeration), dx, dy)
    az, el = math.radians(SUN_AZIMUTH_DEG), math.radians(SUN_ELEVATION_DEG)
    # azimuth clockwise from north (+y) towards east (+x), the sun's direction from the ground
    sun = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    return np.clip(0.5 + 0.5 * (n @ sun) / sun[2], 0.35, 1.35)


def ground_mesh(heights: np.ndarray, x0: float, y0: float, cell_m: float | Sequence[float], *,
                values: np.ndarray | None = None, value_range: tuple[float, float] | None = None,
                colormap: str = DEFAULT_COLORMAP, z_offset: float = 0.0, alpha: int = 255,
                relief_shading: float | None = None) -> GroundMesh:
    """The mesh of a height grid: vertices, triangles, vertex normals, vertex colours.

    ``heights`` (ny, nx) [m] (ny, nx ≥ 2), ``heights[i, j]`` at (x0 + j·dx, y0 + i·dy) with
    ``cell_m`` = d or (dx, dy) [m]. Normals: :func:`grid_normals`. Colours: :func:`height_colors`
    of ``values`` (ny, nx) (default: the heights themselves; e.g. an incline drawn tilted passes
    its elevation), scale ``value_range`` (default: their min .. max). ``z_offset`` [m] raises
    every vertex (an overlay drawn just above the ground). ``relief_shading``: the colours are
    multiplied by the :func:`hillshade` with this slope exaggeration (the vertices and normals
    stay true; None: the colormap's colours as they are). One vertex per grid sample.
    """
    h = np.asarray(heights, float)
    if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
        raise ValueError(f"heights must be a 2-D grid of at least 2 x 2 samples, got shape {h.shape}")
    if not np.all(np.isfinite(h)):
        raise ValueError("heights must be finite")
    dx, dy = _cells(cell_m)
    ny, nx = h.shape
    X, Y = np.meshgrid(float(x0) + dx * np.arange(nx), float(y0) + dy * np.arange(ny))
    v = np.stack([X.ravel(), Y.ravel(), h.ravel() + z_offset], axis=1).astype(np.float32)
    n = grid_normals(h, dx, dy).reshape(-1, 3).astype(np.float32)
    vals = h if values is None else np.asarray(values, float)
    if vals.shape != h.shape:
        raise ValueError(f"values must have the heights' shape {h.shape}, got {vals.shape}")
    c = height_colors(vals, value_range, colormap, alpha)
    if relief_shading is not None:
        f = hillshade(h, dx, dy, relief_shading)[..., None]
        c[..., :3] = np.clip(np.rint(c[..., :3] * f), 0, 255).astype(np.uint8)
    return GroundMesh(v, _triangles(ny, nx), n, c.reshape(-1, 4))


def _subsample(heights: np.ndarray, max_cells: int | None) -> tuple[np.ndarray, int, int]:
    """(every ky-th row and kx-th column of the grid, kx, ky): the smallest strides with at most
    ``max_cells`` cells along each axis (the grid's far edges are then drawn up to k − 1 cells
    short)."""
    h = np.asarray(heights)
    if max_cells is None:
        return h, 1, 1
    ky, kx = (max(1, int(math.ceil((n - 1) / max_cells))) for n in h.shape)
    return h[::ky, ::kx], kx, ky


def log_ground(rec: Any, entity: str, heights: np.ndarray, x0: float, y0: float, cell_m: float | Sequence[float], *,
               time_s: float | None = None, values: np.ndarray | None = None,
               value_range: tuple[float, float] | None = None, colormap: str = DEFAULT_COLORMAP,
               max_cells: int | None = 400, alpha: int = 255, relief_shading: float | None = None,
               z_offset: float = 0.0) -> GroundMesh:
    """Log the grid's :func:`ground_mesh` as one ``rr.Mesh3D`` at ``entity`` of the recording
    stream ``rec``; returns the mesh logged.

    ``time_s`` None: static (rigid ground, once per recording). ``time_s`` [s]: one row on the
    ``sim_time`` timeline (``send_columns``, so the stream's time cursor is left alone); a viewer
    shows the latest grid at or before its time cursor (a soil surface every few seconds: pass
    a fixed ``value_range`` so that colours keep their heights between updates).
    ``relief_shading``: :func:`ground_mesh`'s hill shading (None: none); ``z_offset`` [m]: its
    vertices raised (a surface drawn just above another, e.g. the soil on the ground plane).
    ``max_cells``: a grid larger than this per side is drawn every k-th sample (size and
    the viewer's frame rate; None keeps every sample). A grid where ``dx = dy`` is not the
    case passes ``cell_m=(dx, dy)``.
    """
    import rerun as rr

    h, kx, ky = _subsample(heights, max_cells)
    vals = None if values is None else _subsample(values, max_cells)[0]
    dx, dy = _cells(cell_m)
    m = ground_mesh(h, x0, y0, (kx * dx, ky * dy), values=vals, value_range=value_range, colormap=colormap, alpha=alpha,
                    relief_shading=relief_shading, z_offset=z_offset)
    if time_s is None:
        rec.log(entity, rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.triangles,
                                  vertex_normals=m.vertex_normals, vertex_colors=m.vertex_colors), static=True)
    else:
        t = np.array([int(round(float(time_s) * 1e9))], np.int64).astype("timedelta64[ns]")
        nv, nt = len(m.vertices), len(m.triangles)
        cols = [*rr.Mesh3D.columns(vertex_positions=m.vertices, vertex_normals=m.vertex_normals,
                                   vertex_colors=m.vertex_colors).partition([nv]),
                *rr.Mesh3D.columns(triangle_indices=m.triangles).partition([nt])]
        rec.send_columns(entity, indexes=[rr.TimeColumn("sim_time", duration=t)], columns=cols)
    return m


def grid_heights_at(heights: np.ndarray, x0: float, y0: float, cell_m: float | Sequence[float],
                    x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """[m] bilinear heights of the grid at points (x, y) (clamped to the grid's extent)."""
    h = np.asarray(heights, float)
    dx, dy = _cells(cell_m)
    ny, nx = h.shape
    u = np.clip((np.asarray(x, float) - x0) / dx, 0.0, nx - 1.0)
    w = np.clip((np.asarray(y, float) - y0) / dy, 0.0, ny - 1.0)
    j = np.minimum(np.floor(u).astype(np.intp), max(nx - 2, 0))
    i = np.minimum(np.floor(w).astype(np.intp), max(ny - 2, 0))
    fu, fw = u - j, w - i
    j1, i1 = np.minimum(j + 1, nx - 1), np.minimum(i + 1, ny - 1)
    return ((1 - fw) * ((1 - fu) * h[i, j] + fu * h[i, j1]) + fw * ((1 - fu) * h[i1, j] + fu * h[i1, j1]))


def _rect_loop(xr: Sequence[float], yr: Sequence[float], step: float) -> np.ndarray:
    """(k, 2) points around the rectangle xr × yr, counter-clockwise, at most ``step`` apart, closed."""
    (xa, xb), (ya, yb) = xr, yr
    pts = []
    for (p0, p1) in (((xa, ya), (xb, ya)), ((xb, ya), (xb, yb)), ((xb, yb), (xa, yb)), ((xa, yb), (xa, ya))):
        n = max(1, int(math.ceil(math.hypot(p1[0] - p0[0], p1[1] - p0[1]) / step)))
        s = np.arange(n) / n
        pts.append(np.stack([p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1])], axis=1))
    pts.append(np.array([[xa, ya]]))
    return np.concatenate(pts)


def log_regions(rec: Any, entity: str, rects: Sequence[tuple[Sequence[float], Sequence[float]]],
                colors: Sequence[Sequence[int]], labels: Sequence[str], ground: tuple[np.ndarray, float, float, Any],
                *, label_at: Sequence[Sequence[float]] | None = None, lift_m: float = 0.02,
                line_radius_m: float = 0.04, tint_alpha: int = 90, time_s: float | None = None) -> None:
    """Rectangles on the ground (friction or soil patches), each drawn three ways, all ``lift_m``
    above the ground: its outline draped on the ground (``{entity}/outline``, width
    2·``line_radius_m``), a translucent tint of the ground inside it (``{entity}/tint/{k}``: the
    ground grid's samples in the rectangle, with ``tint_alpha``) and a label
    (``{entity}/labels``: at ``label_at[k]``, (x, y) [m] clamped into the rectangle, e.g. its
    point nearest to the rover; default its centre). ``rects``: ((x_min, x_max), (y_min, y_max))
    [m]; ``colors``: RGB per rectangle; ``ground``: (heights, x0, y0, cell_m) of the ground's grid.
    Static unless ``time_s`` is given (then the outline and labels at that ``sim_time``)."""
    import rerun as rr

    if not rects:
        return
    h, gx0, gy0, cell = ground
    dx, dy = _cells(cell)
    h = np.asarray(h, float)
    ny, nx = h.shape
    strips, label_pts = [], []
    step = 0.5 * min(dx, dy)
    for k, (xr, yr) in enumerate(rects):
        loop = _rect_loop(xr, yr, step)
        z = grid_heights_at(h, gx0, gy0, cell, loop[:, 0], loop[:, 1]) + lift_m
        strips.append(np.concatenate([loop, z[:, None]], axis=1))
        lx, ly = (label_at[k] if label_at is not None else (0.5 * (xr[0] + xr[1]), 0.5 * (yr[0] + yr[1])))
        lx, ly = float(np.clip(lx, xr[0], xr[1])), float(np.clip(ly, yr[0], yr[1]))
        label_pts.append((lx, ly, float(grid_heights_at(h, gx0, gy0, cell, lx, ly)) + 0.3))
        # the tint: the ground's grid samples inside the rectangle (at least one cell), raised
        j0 = int(np.clip(math.floor((xr[0] - gx0) / dx), 0, nx - 2))
        j1 = int(np.clip(math.ceil((xr[1] - gx0) / dx), j0 + 1, nx - 1))
        i0 = int(np.clip(math.floor((yr[0] - gy0) / dy), 0, ny - 2))
        i1 = int(np.clip(math.ceil((yr[1] - gy0) / dy), i0 + 1, ny - 1))
        sub = h[i0:i1 + 1, j0:j1 + 1]
        sub, kx, ky = _subsample(h[i0:i1 + 1, j0:j1 + 1], 200)
        m = ground_mesh(sub, gx0 + j0 * dx, gy0 + i0 * dy, (kx * dx, ky * dy), z_offset=0.5 * lift_m)
        # clamp the tint's outer vertices onto the rectangle (the grid's cells need not meet its edges)
        m.vertices[:, 0] = np.clip(m.vertices[:, 0], xr[0], xr[1])
        m.vertices[:, 1] = np.clip(m.vertices[:, 1], yr[0], yr[1])
        rgba = np.array([*colors[k][:3], tint_alpha], np.uint8)
        tint = rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.triangles, vertex_normals=m.vertex_normals,
                         albedo_factor=rgba)
        rec.log(f"{entity}/tint/{k}", tint, static=True) if time_s is None else _log_at(rec, f"{entity}/tint/{k}", tint, time_s)
    rgb = [tuple(int(x) for x in c[:3]) for c in colors]
    outline = rr.LineStrips3D(strips, colors=rgb, radii=[line_radius_m] * len(strips))
    light = [tuple(int(round(x + 0.5 * (255 - x))) for x in c) for c in rgb]  # the label text takes this colour: readable on dark
    names = rr.Points3D(label_pts, colors=light, radii=[0.06] * len(label_pts), labels=list(labels), show_labels=True)
    for ent, arch in ((f"{entity}/outline", outline), (f"{entity}/labels", names)):
        rec.log(ent, arch, static=True) if time_s is None else _log_at(rec, ent, arch, time_s)


def _log_at(rec: Any, entity: str, archetype: Any, time_s: float) -> None:
    """``archetype`` at ``sim_time`` = ``time_s`` [s], the stream's time cursor restored after."""
    rec.set_time("sim_time", duration=float(time_s))
    try:
        rec.log(entity, archetype)
    finally:
        rec.reset_time()


def in_view(eye: Sequence[float], target: Sequence[float], points: np.ndarray, *, fov_y_deg: float = VIEWER_FOV_Y_DEG,
            aspect: float = 1.0, margin: float = 0.9) -> np.ndarray:
    """(k,) bool: which ``points`` (k, 3) [m] a pinhole eye at ``eye`` looking at ``target`` with
    z up sees: in front of it and inside ``margin`` × its half-angles (vertical ``fov_y_deg``,
    horizontal from ``aspect`` = width / height of the view)."""
    e, t = np.asarray(eye, float), np.asarray(target, float)
    f = t - e
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.atleast_2d(np.asarray(points, float)) - e
    depth = d @ f
    ty = math.tan(math.radians(0.5 * fov_y_deg)) * margin
    tx = ty * aspect
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = (depth > 0.1) & (np.abs(d @ r) <= tx * depth) & (np.abs(d @ u) <= ty * depth)
    return ok
