"""Triangle meshes of the simple solids the recording draws (box, cylinder, sphere, capsule),
in numpy: vertices, outward-wound faces, area-weighted vertex normals and vertex colours.

The recording needs nothing more, and a mesh library's import (trimesh with SciPy's spatial
module: about 1 s of CPU) would be most of a run's start-up. Checked by tests/test_meshes.py:
closed surfaces (each edge in two faces, in opposite directions), outward faces (the
divergence-theorem volume is positive and converges to the solid's), the extents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Mesh", "box", "cylinder", "sphere", "capsule", "concatenate", "rotation_x", "quaternion_matrix",
           "quat_mul_xyzw", "quat_conj_xyzw", "quat_rotate_xyzw"]


@dataclass
class Mesh:
    """``vertices`` (n, 3) [m], ``faces`` (m, 3) vertex indices counter-clockwise seen from
    outside, ``vertex_colors`` (n, 4) uint8 RGBA or None."""
    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray | None = None

    @property
    def vertex_normals(self) -> np.ndarray:
        """Unit normal per vertex: the sum of its faces' normals weighted by their areas."""
        v, f = self.vertices, self.faces
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |fn| = 2 x area
        n = np.zeros_like(v)
        for k in range(3):
            np.add.at(n, f[:, k], fn)
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(norm > 0, norm, 1.0)

    @property
    def volume(self) -> float:
        """Enclosed volume [m³] by the divergence theorem (positive for outward faces)."""
        v, f = self.vertices, self.faces
        return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)

    def transformed(self, T: np.ndarray) -> "Mesh":
        """The mesh moved by the homogeneous transform ``T`` (4, 4)."""
        T = np.asarray(T, float)
        return Mesh(self.vertices @ T[:3, :3].T + T[:3, 3], self.faces, self.vertex_colors)


def box(extents) -> Mesh:
    """Axis-aligned box of full ``extents`` (x, y, z) centred at the origin: 8 vertices, 12 faces."""
    h = 0.5 * np.asarray(extents, float)
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
    # vertex index = 4 ix + 2 iy + iz; two triangles per side, wound outwards
    quads = [(0, 1, 3, 2), (4, 6, 7, 5),  # x = -h, x = +h
             (0, 4, 5, 1), (2, 3, 7, 6),  # y = -h, y = +h
             (0, 2, 6, 4), (1, 5, 7, 3)]  # z = -h, z = +h
    f = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)
    return Mesh(v, f)


def _revolve(profile: np.ndarray, sections: int) -> Mesh:
    """The surface swept by the (r, z) ``profile`` (from the bottom pole or rim upwards, r >= 0)
    around the z axis; a point with r = 0 is one vertex (a pole)."""
    ang = 2.0 * math.pi * np.arange(sections) / sections
    c, s = np.cos(ang), np.sin(ang)
    verts, rings = [], []
    for r, z in profile:
        if r == 0.0:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
        else:
            rings.append(list(range(len(verts), len(verts) + sections)))
            verts.extend(zip(r * c, r * s, np.full(sections, z)))
    faces = []
    for lo, hi in zip(rings[:-1], rings[1:]):
        for k in range(sections):
            k1 = (k + 1) % sections
            if len(lo) == 1:
                faces.append((lo[0], hi[k1], hi[k]))
            elif len(hi) == 1:
                faces.append((lo[k], lo[k1], hi[0]))
            else:
                faces += [(lo[k], lo[k1], hi[k1]), (lo[k], hi[k1], hi[k])]
    return Mesh(np.array(verts, float), np.array(faces, np.int64))


def cylinder(radius: float, height: float, sections: int = 24) -> Mesh:
    """Closed cylinder along z, centred at the origin, with flat caps."""
    h = 0.5 * height
    return _revolve(np.array([(0.0, -h), (radius, -h), (radius, h), (0.0, h)]), sections)


def sphere(radius: float, sections: int = 24, stacks: int = 12) -> Mesh:
    """UV sphere centred at the origin."""
    phi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, stacks + 1)
    prof = np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1)
    prof[0, 0] = prof[-1, 0] = 0.0
    return _revolve(prof, sections)


def capsule(radius: float, height: float, sections: int = 24, stacks: int = 6) -> Mesh:
    """A cylinder of ``height`` (between the centres of its two hemispherical ends) along z."""
    h = 0.5 * height
    phi = np.linspace(0.0, 0.5 * math.pi, stacks + 1)
    lower = [(radius * math.cos(p), -h - radius * math.sin(p)) for p in phi[::-1]]
    upper = [(radius * math.cos(p), h + radius * math.sin(p)) for p in phi]
    prof = np.array(lower + upper)
    prof[0, 0] = prof[-1, 0] = 0.0
    return _revolve(prof, sections)


def concatenate(meshes: list[Mesh]) -> Mesh:
    """One mesh of several (faces re-indexed; colours kept if every part has them)."""
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    colors = [m.vertex_colors for m in meshes]
    return Mesh(np.concatenate([m.vertices for m in meshes]), np.concatenate([m.faces + o for m, o in zip(meshes, offs)]),
                None if any(c is None for c in colors) else np.concatenate(colors))


def rotation_x(angle: float) -> np.ndarray:
    """Homogeneous rotation (4, 4) by ``angle`` [rad] about x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], float)


def quaternion_matrix(wxyz) -> np.ndarray:
    """Homogeneous rotation (4, 4) of the quaternion (w, x, y, z) (normalised first: MuJoCo's order)."""
    w, x, y, z = np.asarray(wxyz, float) / np.linalg.norm(wxyz)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return T


# ---- rows of quaternions (x, y, z, w: Rerun's and SciPy's order), for the recording's poses ----
# (SciPy's Rotation did this; its spatial module costs about 1 s of CPU to import: issue 22)

def _unit_rows(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_conj_xyzw(q: np.ndarray) -> np.ndarray:
    """(n, 4) the inverse rotations of the rows of ``q`` (normalised first)."""
    q = _unit_rows(q).copy()
    q[..., :3] *= -1.0
    return q


def quat_mul_xyzw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 4) the Hamilton products a ⊗ b row by row (normalised first): rotate by b, then by a."""
    a, b = _unit_rows(a), _unit_rows(b)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_rotate_xyzw(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3) the vectors ``v`` rotated by the rows of ``q`` (normalised first; one q for all rows
    if ``q`` is (4,)): v + 2 w (u × v) + 2 u × (u × v), u = q's vector part."""
    q = _unit_rows(q)
    u, w = q[..., :3], q[..., 3:4]
    v = np.asarray(v, float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
