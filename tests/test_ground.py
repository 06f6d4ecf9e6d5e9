"""The ground as drawn (sil/view/ground.py and its use in sil/view/recording.py): vertex normals
against the analytic normals of known surfaces, colours monotone in height, one vertex per
grid sample, the recording's /world/terrain read back with its normals and colours, friction
patches on the ground and in the eye's view."""

from __future__ import annotations

import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402

from sil.run.loop import run  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402
from sil.view import ground as gr  # noqa: E402
from sil.view import recording as rec_mod  # noqa: E402
from test_rerun_layout import _views  # noqa: E402

BASE = {"name": "ground-test", "plant": "mujoco",
        "sim": {"duration_s": 0.5, "dt_s": 0.002, "control_rate_hz": 100.0},
        "output": {"recording": True, "decimation": 5}}
PATCH = {"x_m": [2.0, 4.0], "y_m": [-3.0, 3.0], "mu_long": 0.2, "mu_lat": 0.25}


def _grid(nx, ny, dx, dy, x0=-1.0, y0=2.0):
    X, Y = np.meshgrid(x0 + dx * np.arange(nx), y0 + dy * np.arange(ny))
    return X, Y


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _luminance(rgb):
    """Relative luminance of sRGB colours (IEC 61966-2-1 linearisation, Rec. 709 weights)."""
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin @ np.array([0.2126, 0.7152, 0.0722])


# --- the mesh -------------------------------------------------------------------------------

@pytest.mark.parametrize("a, b", [(0.0, 0.0), (0.2, -0.1), (-0.6, 0.35)])
def test_the_normals_of_a_plane_are_its_analytic_normal_everywhere(a, b):
    """h = a x + b y: every finite difference of a linear function is exact, edges included."""
    X, Y = _grid(7, 5, 0.3, 0.45)
    m = gr.ground_mesh(a * X + b * Y, -1.0, 2.0, (0.3, 0.45))
    np.testing.assert_allclose(m.vertex_normals, np.tile(_unit([-a, -b, 1.0]), (35, 1)), atol=1e-6)


def test_the_normals_of_a_sinusoid_converge_to_the_analytic_ones_at_second_order():
    """h = A sin(kx x) cos(ky y), n ∝ (−∂h/∂x, −∂h/∂y, 1): the error of the central (inside) and
    second-order one-sided (edges) differences falls ~4x per halving of the cell."""
    A, kx, ky = 0.08, 2 * math.pi / 1.5, 2 * math.pi / 2.2
    L = 3.0
    errs = []
    for n in (31, 61, 121):
        d = L / (n - 1)
        X, Y = _grid(n, n, d, d, 0.0, 0.0)
        h = A * np.sin(kx * X) * np.cos(ky * Y)
        exact = _unit(np.stack([-A * kx * np.cos(kx * X) * np.cos(ky * Y), A * ky * np.sin(kx * X) * np.sin(ky * Y),
                                np.ones_like(X)], axis=-1)).reshape(-1, 3)
        m = gr.ground_mesh(h, 0.0, 0.0, d)
        errs.append(float(np.max(np.linalg.norm(m.vertex_normals - exact, axis=1))))
    # the slope error of a central difference is A k (k d)^2 / 6 at most: at d = 0.1 m, k ≈ 4.2/m,
    # that is 0.0103 rad; the one-sided edges are twice that; float32 storage adds ~1e-7
    assert errs[0] < 2 * A * kx * (kx * L / 30) ** 2 / 6 + 1e-6, errs
    assert errs[0] / errs[1] > 3.5 and errs[1] / errs[2] > 3.5, errs


def test_one_vertex_per_sample_two_triangles_per_cell_facing_up():
    ny, nx, dx, dy = 4, 6, 0.25, 0.5
    X, Y = _grid(nx, ny, dx, dy)
    h = 0.03 * np.sin(X) + 0.02 * Y
    m = gr.ground_mesh(h, -1.0, 2.0, (dx, dy))
    assert m.vertices.shape == (ny * nx, 3) and m.vertex_normals.shape == (ny * nx, 3)
    assert m.vertex_colors.shape == (ny * nx, 4) and m.vertex_colors.dtype == np.uint8
    assert m.triangles.shape == (2 * (ny - 1) * (nx - 1), 3) and m.triangles.dtype == np.uint32
    assert m.triangles.max() == ny * nx - 1 and len(np.unique(m.triangles)) == ny * nx
    np.testing.assert_allclose(m.vertices, np.stack([X.ravel(), Y.ravel(), h.ravel()], 1), atol=1e-6)
    v = m.vertices.astype(float)
    t = m.triangles
    face_n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    assert np.all(face_n[:, 2] > 0)  # counter-clockwise from above: the lit side is up
    # each face's normal agrees with its vertices' normals (the same surface, not flipped)
    assert np.all(np.einsum("ij,ij->i", _unit(face_n), m.vertex_normals[t[:, 0]]) > 0.99)
    np.testing.assert_allclose(np.linalg.norm(m.vertex_normals, axis=1), 1.0, atol=1e-6)


def test_bad_grids_are_refused():
    with pytest.raises(ValueError, match="2 x 2"):
        gr.ground_mesh(np.zeros((1, 5)), 0, 0, 0.1)
    with pytest.raises(ValueError, match="finite"):
        gr.ground_mesh(np.array([[0.0, np.nan], [0.0, 0.0]]), 0, 0, 0.1)
    with pytest.raises(ValueError, match="cell_m"):
        gr.ground_mesh(np.zeros((2, 2)), 0, 0, 0.0)


# --- the colours ----------------------------------------------------------------------------

def test_colours_are_monotone_in_height_from_the_scales_low_end_to_its_high_end():
    """Viridis' lightness rises with the value: sorted by height, the colours' luminance never
    falls (by more than the uint8 rounding), and the extremes are the map's ends."""
    from matplotlib import colormaps

    rng = np.random.default_rng(7)
    h = rng.uniform(-0.04, 0.04, size=(40, 50))
    m = gr.ground_mesh(h, 0.0, 0.0, 0.25)
    order = np.argsort(h.ravel(), kind="stable")
    lum = _luminance(m.vertex_colors[order, :3])
    assert np.all(np.diff(lum) >= -2e-3), np.diff(lum).min()
    assert lum[-1] - lum[0] > 0.7  # the whole scale is used: dark purple (0.02) .. yellow (0.78)
    ends = (np.asarray(colormaps["viridis"]([0.0, 1.0]))[:, :3] * 255).round()
    np.testing.assert_allclose(m.vertex_colors[order[[0, -1]], :3], ends, atol=1)
    assert np.all(m.vertex_colors[:, 3] == 255)


def test_the_colour_scale_is_the_given_range_clamped_and_level_ground_takes_its_middle():
    h = np.array([[-1.0, 0.0], [0.5, 2.0]])
    c = gr.ground_mesh(h, 0, 0, 1.0, value_range=(0.0, 1.0)).vertex_colors.reshape(2, 2, 4)
    assert np.array_equal(c[0, 0], c[0, 1]) and np.array_equal(c[1, 1], gr.height_colors(np.array(7.0), (0.0, 1.0)))
    flat = gr.ground_mesh(np.full((3, 3), 0.4), 0, 0, 1.0).vertex_colors
    assert np.all(flat == flat[0]) and np.array_equal(flat[0], gr.height_colors(np.array(0.5), (0.0, 1.0)))
    # colours follow the values passed, not the heights (an incline coloured by elevation)
    vals = np.array([[0.0, 1.0], [0.0, 1.0]])
    c2 = gr.ground_mesh(np.zeros((2, 2)), 0, 0, 1.0, values=vals).vertex_colors.reshape(2, 2, 4)
    assert _luminance(c2[0, 1, :3]) > _luminance(c2[0, 0, :3]) + 0.5


def test_hill_shading_brightens_slopes_facing_the_sun_and_leaves_level_ground():
    X, Y = _grid(5, 5, 0.5, 0.5, 0.0, 0.0)
    sun_h = (math.sin(math.radians(gr.SUN_AZIMUTH_DEG)), math.cos(math.radians(gr.SUN_AZIMUTH_DEG)))
    toward = -0.02 * (sun_h[0] * X + sun_h[1] * Y)  # falls away from the sun: faces it
    away = -toward
    f_to, f_away = gr.hillshade(toward, 0.5, 0.5, 10.0), gr.hillshade(away, 0.5, 0.5, 10.0)
    assert np.all(f_to > 1.0) and np.all(f_away < 1.0)
    np.testing.assert_allclose(gr.hillshade(np.zeros((3, 3)), 1.0, 1.0, 50.0), 1.0, atol=1e-12)
    plain = gr.ground_mesh(np.zeros((3, 3)), 0, 0, 1.0, value_range=(-1, 1))
    shaded = gr.ground_mesh(np.zeros((3, 3)), 0, 0, 1.0, value_range=(-1, 1), relief_shading=50.0)
    assert np.array_equal(plain.vertex_colors, shaded.vertex_colors)


def test_bilinear_heights_are_exact_on_a_plane_and_clamped_outside():
    X, Y = _grid(6, 4, 0.2, 0.3)
    h = 0.5 * X - 0.25 * Y + 0.1
    x, y = np.array([-0.93, -0.1, -0.02]), np.array([2.05, 2.61, 2.3])
    np.testing.assert_allclose(gr.grid_heights_at(h, -1.0, 2.0, (0.2, 0.3), x, y), 0.5 * x - 0.25 * y + 0.1, atol=1e-12)
    assert gr.grid_heights_at(h, -1.0, 2.0, (0.2, 0.3), -50.0, 2.0) == pytest.approx(h[0, 0])


# --- the eye --------------------------------------------------------------------------------

def test_in_view_is_the_pinhole_frustum():
    eye, target = (0.0, 0.0, 1.0), (10.0, 0.0, 1.0)
    half = math.tan(math.radians(gr.VIEWER_FOV_Y_DEG / 2))
    pts = np.array([[5.0, 0.0, 1.0], [-5.0, 0.0, 1.0], [5.0, 5.0 * half * 0.8, 1.0], [5.0, 5.0 * half * 1.1, 1.0],
                    [5.0, 0.0, 1.0 + 5.0 * half * 1.1]])
    assert gr.in_view(eye, target, pts).tolist() == [True, False, True, False, False]


def test_the_eye_backs_away_until_it_sees_a_patch_behind_the_rover():
    pose = (30.0, 0.0, 0.0)
    patch = np.array([[14.0, 0.0, 0.0]])  # 16 m behind the rover
    near, target = rec_mod.eye_behind(pose)
    assert not gr.in_view(near, target, patch, margin=rec_mod.EYE_VIEW_MARGIN)[0]
    far, target2 = rec_mod.eye_behind(pose, see=patch)
    assert target2 == target and gr.in_view(far, target, patch, margin=rec_mod.EYE_VIEW_MARGIN)[0]
    # along the same offset, by the smallest factor (steps 0.25) that shows it
    f = (far[2]) / rec_mod.EYE_UP_M
    assert f > 1.0 and (f - 1.0) % 0.25 == pytest.approx(0.0, abs=1e-9)
    offset = (np.asarray(far) - [pose[0], pose[1], 0.0]) / f
    assert not gr.in_view(np.array([pose[0], pose[1], 0.0]) + (f - 0.25) * offset, target, patch, margin=rec_mod.EYE_VIEW_MARGIN)[0]
    # a patch in view already leaves the eye where it was
    assert rec_mod.eye_behind(pose, see=np.array([[33.0, 0.0, 0.0]])) == (near, target)


# --- in the recording -----------------------------------------------------------------------

def _mesh_of(path, entity):
    """{component: value} of the static Mesh3D at ``entity`` (the first row)."""
    from rerun.chunk import RrdReader

    out = {}
    for ch in RrdReader(path).stream():
        if ch.entity_path == entity:
            rb = ch.to_record_batch()
            for name in rb.schema.names:
                if name.startswith("Mesh3D:"):
                    out[name.split(":")[1]] = rb.column(name).to_pylist()[0]
    return out


def _rgba(packed):
    c = np.asarray(packed, np.uint64)
    return np.stack([(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255, c & 255], axis=1).astype(np.uint8)


def _hfield_model():
    """A MuJoCo model whose world holds a 9 x 7 heightfield (rows along y) with one bump."""
    import mujoco

    nr, nc = 7, 9
    data = np.zeros((nr, nc))
    data[3, 4], data[3, 5] = 1.0, 0.5
    xml = f"""<mujoco><asset><hfield name="hf" nrow="{nr}" ncol="{nc}" size="4 3 0.08 0.1"
               elevation="{' '.join(f'{x:g}' for x in data.ravel())}"/></asset>
               <worldbody><geom name="terrain" type="hfield" hfield="hf" pos="1 0 -0.02"/></worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml), data


@pytest.fixture(scope="module")
def line_run(tmp_path_factory):
    """A 0.5 s run of the line plant on a plane with one friction patch, and its columns."""
    d = str(tmp_path_factory.mktemp("ground") / "run")
    sc = resolve(deep_merge(BASE, {"terrain": {"patches": [PATCH]}}))
    res = run(sc, d, plant=LinePlant(sc.params, 0.002), controller=RampController(sc.params, jerk=0.5), progress=False)
    return sc, res.columns, d


def test_the_recordings_heightfield_has_normals_colours_and_one_vertex_per_sample(line_run, tmp_path):
    sc, cols, _ = line_run
    model, data = _hfield_model()
    path = str(tmp_path / "hf.rrd")
    rec_mod.write_rrd(path, sc, [(None, cols)], plant=SimpleNamespace(model=model))
    m = _mesh_of(path, "/world/terrain")
    v = np.asarray(m["vertex_positions"], float)
    n = np.asarray(m["vertex_normals"], float)
    c = _rgba(m["vertex_colors"])
    assert len(v) == len(n) == len(c) == data.size  # the run's extent + margin covers the whole 8 m x 6 m field
    np.testing.assert_allclose(v[:, 2], (data * 0.08 - 0.02).ravel(), atol=1e-6)  # MuJoCo: pos z + data * size z
    np.testing.assert_allclose([v[:, 0].min(), v[:, 0].max(), v[:, 1].min(), v[:, 1].max()], [-3, 5, -3, 3], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    top = int(np.argmax(v[:, 2]))
    # 1 m cells, central differences: west of the bump (0.08 - 0) / 2 m, on its top (0.04 - 0) / 2 m,
    # both rising eastwards: the normals lean west
    np.testing.assert_allclose(n[3 * 9 + 3], _unit([-0.04, 0.0, 1.0]), atol=1e-6)
    np.testing.assert_allclose(n[top], _unit([-0.02, 0.0, 1.0]), atol=1e-6)
    assert _luminance(c[top, :3]) > _luminance(c[0, :3]) + 0.3  # the bump is lighter than the base


def test_the_plane_and_its_patch_are_drawn_on_the_ground(line_run):
    sc, cols, d = line_run
    path = os.path.join(d, "recording.rrd")
    m = _mesh_of(path, "/world/terrain")
    v = np.asarray(m["vertex_positions"], float)
    np.testing.assert_allclose(np.asarray(m["vertex_normals"], float), np.tile([0, 0, 1.0], (len(v), 1)), atol=1e-6)
    assert len(np.unique(_rgba(m["vertex_colors"]), axis=0)) == 1  # level: one colour
    x = cols["truth.base.x"]
    assert v[:, 0].min() <= x.min() - rec_mod.TERRAIN_MARGIN_M + 1e-6 and v[:, 0].max() >= x.max() + rec_mod.TERRAIN_MARGIN_M - 1e-6
    from rerun.chunk import RrdReader

    got = {}
    for ch in RrdReader(path).stream():
        if ch.entity_path.startswith(("/world/patches", "/legend/ground")):
            rb = ch.to_record_batch()
            got[ch.entity_path] = {n.split(":")[-1]: rb.column(n).to_pylist()[0] for n in rb.schema.names if ":" in n}
    z_ground = float(v[0, 2])
    strip = np.asarray(got["/world/patches/outline"]["strips"][0], float)
    assert strip[:, 0].min() == pytest.approx(2.0) and strip[:, 1].max() == pytest.approx(3.0)
    np.testing.assert_allclose(strip[:, 2], z_ground + 0.02, atol=1e-6)  # draped just above the ground
    assert got["/world/patches/labels"]["labels"] == ["μ 0.2 long / 0.25 lat"]
    lab = np.asarray(got["/world/patches/labels"]["positions"], float)[0]
    assert lab[0] == pytest.approx(2.0)  # the patch's point nearest to the rover (which stays short of it)
    tint = np.asarray(got["/world/patches/tint/0"]["vertex_positions"], float)
    assert tint[:, 0].min() == pytest.approx(2.0) and tint[:, 0].max() == pytest.approx(4.0)
    legend = got["/legend/ground"]["text"][0]
    assert "flat plane" in legend and "μ 0.2 long / 0.25 lat" in legend and "x 2 .. 4 m" in legend


def test_the_eye_the_recording_opens_with_sees_the_patch(line_run, monkeypatch, tmp_path):
    sc, cols, _ = line_run
    far = resolve(deep_merge(BASE, {"terrain": {"patches": [{**PATCH, "x_m": [-14.0, -12.0]}]}}))  # 12+ m behind
    seen = []
    real = rec_mod.blueprint
    monkeypatch.setattr(rec_mod, "blueprint", lambda *a, **kw: seen.append(kw) or real(*a, **kw))
    for sc_ in (sc, far):
        rec_mod.write_rrd(str(tmp_path / f"{len(seen)}.rrd"), sc_, [(None, cols)])
        eye, target = seen[-1]["eye"]
        pose = (float(cols["truth.base.x"][-1]), float(cols["truth.base.y"][-1]))
        pa = sc_.spec.terrain.patches[0]
        nearest = (min(max(pose[0], pa.x_m[0]), pa.x_m[1]), min(max(pose[1], pa.y_m[0]), pa.y_m[1]), -sc.params.geometry.Rw)
        assert gr.in_view(eye, target, np.array([nearest]))[0], (sc_.spec.terrain.patches, eye)
    assert seen[-1]["eye"][0][2] > seen[1]["eye"][0][2]  # the far patch made the eye back away
    # the viewer's line grid just below the ground (the line plant's plane at z = -Rw), hidden by it
    assert seen[-1]["grid_z"] == pytest.approx(-sc.params.geometry.Rw - rec_mod.GRID_BELOW_M)
    import rerun.blueprint as rrb

    bp = real([None], grid_z=-0.3)
    scene = [v for v in _views(bp) if isinstance(v, rrb.Spatial3DView)][0]
    plane = [p for p in scene.properties.values() if type(p).__name__ == "LineGrid3D"][0].plane
    assert plane.as_arrow_array()[0].as_py() == pytest.approx([0.0, 0.0, 1.0, -0.3])  # dot(n, P) - d = 0: z = -0.3


def test_a_timed_ground_reads_back_on_sim_time(tmp_path):
    """The soil surface's use: the same entity again at later times (sim_time rows, not static)."""
    import rerun as rr
    from rerun.chunk import RrdReader

    path = str(tmp_path / "soil.rrd")
    rec = rr.RecordingStream("ground-test", recording_id="ground-test")
    rec.save(path)
    h = np.zeros((5, 8))
    for k, t in enumerate((0.0, 2.5)):
        h[2, 3 + k] = -0.03  # a rut deepens
        gr.log_ground(rec, "/world/soil", h, 0.0, -0.5, 0.02, time_s=t, value_range=(-0.05, 0.0))
    rec.disconnect()
    rows = []
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/world/soil":
            assert not ch.is_static
            rb = ch.to_record_batch()
            for tt, pos, nrm in zip(rb.column("sim_time").to_pylist(), rb.column("Mesh3D:vertex_positions").to_pylist(),
                                    rb.column("Mesh3D:vertex_normals").to_pylist()):
                rows.append((tt.total_seconds() if hasattr(tt, "total_seconds") else tt / 1e9, pos, nrm))
    rows.sort(key=lambda r: r[0])
    assert [r[0] for r in rows] == pytest.approx([0.0, 2.5])
    assert [len(r[1]) for r in rows] == [40, 40] and all(len(r[2]) == 40 for r in rows)
    assert rows[1][1][2 * 8 + 4][2] == pytest.approx(-0.03) and rows[0][1][2 * 8 + 4][2] == pytest.approx(0.0)


def test_timed_regions_read_back_on_sim_time_and_leave_the_time_cursor(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    path = str(tmp_path / "regions.rrd")
    rec = rr.RecordingStream("ground-test", recording_id="regions-test")
    rec.save(path)
    ground = (np.zeros((4, 6)), 0.0, 0.0, 0.5)
    gr.log_regions(rec, "/world/soil_patches", [((0.5, 1.5), (0.2, 1.0))], [(200, 120, 40)], ["soft"], ground, time_s=3.0)
    rec.log("/after", rr.TextDocument("static"), static=True)
    rec.log("/after_timeless", rr.Points3D([[0.0, 0.0, 0.0]]))  # no time set: on no timeline
    rec.disconnect()
    kinds = {}
    for ch in RrdReader(path).stream():
        names = ch.to_record_batch().schema.names
        kinds[ch.entity_path] = (ch.is_static, "sim_time" in names)
        if ch.entity_path == "/world/soil_patches/labels":
            rb = ch.to_record_batch()
            t = rb.column("sim_time").to_pylist()[0]
            assert (t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9) == pytest.approx(3.0)
    assert kinds["/world/soil_patches/outline"] == (False, True) and kinds["/world/soil_patches/tint/0"] == (False, True)
    assert kinds["/after_timeless"] == (False, False)  # the cursor was reset after the timed regions


def test_the_drawn_plane_stays_bounded_on_a_long_run():
    sc = resolve(BASE)
    g = rec_mod._terrain_ground(sc, [(0.0, 10_000.0, -50.0, 3_000.0)], None)  # a 10 km drive
    assert max(g.heights.shape) <= rec_mod.TERRAIN_MAX_CELLS + 1
    assert g.x0 + g.cell[0] * (g.heights.shape[1] - 1) >= 10_000.0 + rec_mod.TERRAIN_MARGIN_M  # still all of it


def test_the_incline_is_coloured_by_its_elevation_uphill():
    sc = resolve(deep_merge(BASE, {"terrain": {"kind": "incline", "incline_deg": 10.0, "incline_heading_deg": 0.0}}))
    g = rec_mod._terrain_ground(sc, [(0.0, 5.0, -1.0, 1.0)], None)
    assert np.all(g.heights == g.heights[0, 0])  # the slope frame's plane
    np.testing.assert_allclose(np.diff(g.values, axis=1), rec_mod.PLANE_CELL_M * math.sin(math.radians(10.0)), atol=1e-9)
    np.testing.assert_allclose(np.diff(g.values, axis=0), 0.0, atol=1e-9)  # level across the slope
    m = gr.ground_mesh(g.heights, g.x0, g.y0, g.cell, values=g.values, value_range=g.value_range)
    lum = _luminance(m.vertex_colors.reshape(*g.heights.shape, 4)[0, :, :3])
    assert np.all(np.diff(lum) > -2e-3) and lum[-1] > lum[0] + 0.5


def test_the_builtin_viridis_is_matplotlibs():
    """The default map is drawn without matplotlib (sil.view.ground._lut) and equals matplotlib's
    viridis within 6/255 per channel (17 anchors, linear between them: measured 5/255 where the
    map bends most, below what a viewer can tell apart)."""
    from matplotlib import colormaps

    from sil.view.ground import _lut

    ref = (np.asarray(colormaps["viridis"](np.linspace(0.0, 1.0, 256)))[:, :3] * 255.0 + 0.5).astype(int)
    assert np.abs(_lut("viridis").astype(int) - ref).max() <= 6


def test_the_soil_surface_is_drawn_as_the_ground_is(tmp_path):
    """RrdWriter.log_soil draws the rut grid through log_ground: vertex normals, viridis colours on a
    fixed ±SOIL_SCALE_M scale whose middle (undisturbed soil, z = 0) is the level ground's colour,
    a rut darker (lower on the scale) and its normals tilted on the rut's walls."""
    import rerun as rr
    from rerun.chunk import RrdReader

    from sil.twin.soil import SoilGrid

    g = SoilGrid(-1.0, 1.0, -0.5, 0.5, 0.01)
    g.zp[40:55, 80:150] = 0.03  # a rut 3 cm deep, 0.7 m long
    path = str(tmp_path / "soil.rrd")
    rec = rr.RecordingStream("soil-test", recording_id="soil-test")
    rec.save(path)
    writer = SimpleNamespace(plant=SimpleNamespace(soil=SimpleNamespace(grid=g)), rec=rec)
    rec_mod.RrdWriter.log_soil(writer, 4.0)
    rec.disconnect()
    got = [ch.to_record_batch() for ch in RrdReader(path).stream() if ch.entity_path == "/world/soil"]
    assert len(got) == 1
    rb = got[0]
    pos = np.array(rb.column("Mesh3D:vertex_positions").to_pylist()[0])
    nrm = np.array(rb.column("Mesh3D:vertex_normals").to_pylist()[0])
    col = np.array(rb.column("Mesh3D:vertex_colors").to_pylist()[0], dtype=np.uint32)
    rgba = np.stack([(col >> 24) & 255, (col >> 16) & 255, (col >> 8) & 255, col & 255], axis=1)
    z = pos[:, 2] - rec_mod.SOIL_LIFT_M
    level = gr.height_colors(np.zeros(1), (0.0, 0.0))[0]  # the flat plane's one shade (the scale's middle)
    far = np.abs(z) < 1e-9
    flat = far & (np.abs(nrm[:, 2] - 1.0) < 1e-6)
    assert flat.any() and np.all(rgba[flat] == level)  # undisturbed, level soil: the level ground's colour
    deep = np.abs(z + 0.03) < 1e-6
    assert deep.any() and np.all(rgba[deep, :3].sum(axis=1) < level[:3].sum())  # the rut: darker on viridis
    assert np.min(nrm[:, 2]) < 0.9  # the rut's walls tilt the normals (shaded, not a flat sheet)
