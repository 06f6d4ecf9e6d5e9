"""The recording's solids (sil.view.meshes): closed, outward, of the right size, converging to
the solid they stand for; and the model's visual meshes placed where the model says."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from sil.view import meshes as M


def _edges_closed(m: M.Mesh) -> bool:
    """Every directed edge appears once and its reverse once: a closed, consistently wound surface."""
    e = Counter((int(a), int(b)) for f in m.faces for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])))
    return all(c == 1 and e.get((b, a)) == 1 for (a, b), c in e.items())


SOLIDS = {
    "box": (lambda n: M.box((1.0, 2.0, 3.0)), 6.0),
    "cylinder": (lambda n: M.cylinder(0.2, 0.15, sections=n), math.pi * 0.2 ** 2 * 0.15),
    "sphere": (lambda n: M.sphere(0.7, sections=n, stacks=n // 2), 4.0 / 3.0 * math.pi * 0.7 ** 3),
    "capsule": (lambda n: M.capsule(0.5, 1.0, sections=n, stacks=n // 4),
                math.pi * 0.25 * 1.0 + 4.0 / 3.0 * math.pi * 0.125),
}


@pytest.mark.parametrize("name", sorted(SOLIDS))
def test_solids_are_closed_outward_and_converge_to_their_volume(name):
    make, exact = SOLIDS[name]
    errs = []
    for n in (12, 24, 48, 96):
        m = make(n)
        assert _edges_closed(m)
        assert m.faces.min() == 0 and m.faces.max() == len(m.vertices) - 1
        # outward: the divergence-theorem volume is positive; inscribed polyhedra: below the solid
        assert 0.0 < m.volume <= exact + 1e-12
        errs.append(exact - m.volume)
        # normals point away from the centre (every solid here is star-shaped about the origin)
        assert np.all(np.einsum("ij,ij->i", m.vertex_normals, m.vertices) > 0)
        assert np.allclose(np.linalg.norm(m.vertex_normals, axis=1), 1.0)
    if name == "box":
        assert errs[-1] == 0.0
    else:  # second order in the angular step: each halving of it cuts the error about 4x
        assert all(3.0 < a / b < 5.0 for a, b in zip(errs, errs[1:])), errs


def test_extents_and_transforms():
    c = M.cylinder(0.2, 0.15)
    assert np.allclose(c.vertices.min(0), (-0.2, -0.2, -0.075)) and np.allclose(c.vertices.max(0), (0.2, 0.2, 0.075))
    r = c.transformed(M.rotation_x(math.pi / 2))  # axis z -> -y
    assert np.allclose(r.vertices.min(0), (-0.2, -0.075, -0.2)) and np.isclose(r.volume, c.volume)
    q = M.quaternion_matrix((math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0))  # the same, as MuJoCo writes it
    assert np.allclose(q, M.rotation_x(math.pi / 2))
    both = M.concatenate([M.box((1, 1, 1)), c])
    assert np.isclose(both.volume, 1.0 + c.volume) and _edges_closed(both)


def test_model_meshes_follow_the_model_geoms():
    pytest.importorskip("mujoco")
    import os

    from sil.scenario import adapters, load_scenario
    from sil.view.recording import model_meshes

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sc = load_scenario(os.path.join(root, "scenarios", "thesis-ch5-case1.yaml"), variant="pinv")
    model = adapters.build_plant(sc).model
    got = model_meshes(model, ["chassis", "FL_wheel"])
    g = model.geom("chassis_visual")
    ch = got["chassis"]
    assert np.allclose(ch.vertices.min(0), g.pos - g.size) and np.allclose(ch.vertices.max(0), g.pos + g.size)
    w = model.geom("FL_visual")  # a cylinder turned to the wheel's axis (y)
    fl = got["FL_wheel"]
    assert np.allclose(fl.vertices.max(0) - fl.vertices.min(0), (2 * w.size[0], 2 * w.size[1], 2 * w.size[0]))
    assert ch.vertex_colors.shape == (len(ch.vertices), 4) and ch.vertex_colors.dtype == np.uint8


def test_quaternion_rows_match_scipys_rotation():
    """The recording's pose algebra (sil.view.meshes.quat_*) against SciPy's Rotation, which it
    replaced: products, inverses and rotated vectors of random, unnormalised quaternions."""
    from scipy.spatial.transform import Rotation as R

    from sil.view import meshes as ms

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(50, 4)), rng.normal(size=(50, 4))
    v = rng.normal(size=(50, 3))
    ra, rb = R.from_quat(a), R.from_quat(b)

    def same_rotation(q, ref):  # q and -q are one rotation
        ref = ref.as_quat()
        sign = np.sign(np.sum(q * ref, axis=1, keepdims=True))
        return np.abs(q * sign - ref).max()

    assert same_rotation(ms.quat_mul_xyzw(a, b), ra * rb) < 1e-14
    assert same_rotation(ms.quat_conj_xyzw(a), ra.inv()) < 1e-14
    assert np.abs(ms.quat_rotate_xyzw(a, v) - ra.apply(v)).max() < 1e-14 * 10
    assert np.abs(ms.quat_rotate_xyzw(a[0], v) - ra[0].apply(v)).max() < 1e-13
    # the chassis-relative pose the recording logs: inv(qc) applied to the offset, inv(qc) ⊗ qw
    rel = ms.quat_rotate_xyzw(ms.quat_conj_xyzw(a), v)
    assert np.abs(rel - ra.inv().apply(v)).max() < 1e-13
