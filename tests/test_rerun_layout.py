"""The Rerun layout (sil/view/recording.py): whole-run time axes, hidden legends with named series,
robust y ranges, residual plots, slip events as text and markers, the scene tilted by the
incline and following the rover, force arrows at their documented scales."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402

from rovertrac.wheels import WHEELS  # noqa: E402
from sil.view import recording as rerun_log  # noqa: E402
from sil.run.loop import run  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402
from test_record import _chunks, _scalars  # noqa: E402

BASE = {"name": "layout-test", "plant": "mujoco",
        "sim": {"duration_s": 1.0, "dt_s": 0.002, "control_rate_hz": 100.0},
        "output": {"recording": True, "decimation": 1}}


def _views(bp):
    """Every view of a blueprint (walking containers)."""
    import rerun.blueprint as rrb

    out, todo = [], [bp.root_container]
    while todo:
        c = todo.pop()
        if isinstance(c, rrb.View):
            out.append(c)
        else:
            todo.extend(getattr(c, "contents", []) or [])
    return out


def test_every_time_series_view_shows_the_whole_run_without_a_legend():
    import rerun.blueprint as rrb

    bp = rerun_log.blueprint(["pinv", "optimal"], t_end_s=90.0, y_ranges={"/plots/wheels/FL/normal": (150.0, 250.0)})
    ts = [v for v in _views(bp) if isinstance(v, rrb.TimeSeriesView)]
    assert len(ts) >= 6 * 6 + 2  # forces and residuals per wheel and axis, and the rest
    for v in ts:
        props = {type(p).__name__: p for p in v.properties.values()} if isinstance(v.properties, dict) else {}
        legend, axis_x = props.get("PlotLegend"), props.get("TimeAxis")
        assert legend is not None and not legend.visible.as_arrow_array()[0].as_py(), v.name
        rng = axis_x.view_range.as_arrow_array()[0].as_py()
        assert rng == {"start": 0, "end": 90_000_000_000}, rng  # 0 .. 90 s [ns]
    origins = {str(v.origin) for v in ts}
    assert {f"/plots/residual/{w}/{a}" for w in WHEELS for a in ("normal", "long", "lat")} <= origins


def test_robust_range_ignores_the_start():
    t = np.linspace(0.0, 90.0, 9001)
    y = 200.0 + 20.0 * np.sin(t)
    y[0] = 0.0  # the twin's first contact force
    lo, hi = rerun_log._robust_range([y], [t])
    assert 170.0 < lo < 181.0 and 219.0 < hi < 230.0


def test_ranges_from_the_streamed_rows_equal_those_of_the_whole_run():
    """The y ranges come from the rows a RunLogger kept as the chunks went by: up to the cap
    every row (the same ranges as from the whole run's columns), beyond it every 2^k-th row."""
    rng = np.random.default_rng(3)
    n = 1234
    cols = {"t": np.arange(n) * 0.01, "ctrl.e.x": rng.normal(size=n), "ctrl.e.y": rng.normal(size=n),
            "truth.force_f.FL.normal": 200.0 + rng.normal(size=n), "ctrl.n_hat.FL": 190.0 + rng.normal(size=n),
            "alloc.mode": np.array(["curve"] * n, dtype=object)}
    cols["e_norm"] = np.hypot(cols["ctrl.e.x"], cols["ctrl.e.y"])
    names = {"t", *(c for _, ns, _ in rerun_log._series_specs(None) for c in ns)}
    for cap, stride in ((rerun_log._RANGE_ROWS, 1), (500, 4)):
        s = rerun_log._RowSample(cap)
        for r0 in range(0, n, 97):
            s.add({k: v[r0:r0 + 97] for k, v in cols.items()}, names)
        got = s.columns()
        assert "alloc.mode" not in got and set(got) == set(cols) - {"alloc.mode"}
        assert s.stride == stride and len(got["t"]) <= cap
        for k, v in got.items():
            assert np.array_equal(v, cols[k][::stride])
    s = rerun_log._RowSample(500)  # the whole run in one chunk: the same rows as chunk by chunk
    s.add(cols, names)
    assert s.stride == 4 and all(np.array_equal(v, cols[k][::4]) for k, v in s.columns().items())
    whole = rerun_log._view_ranges(None, [(None, cols)])
    s = rerun_log._RowSample()
    for r0 in range(0, n, 200):
        s.add({k: v[r0:r0 + 200] for k, v in cols.items()}, names)
    assert rerun_log._view_ranges(None, [(None, s.columns())]) == whole and "/plots/error/output" in whole


@pytest.mark.parametrize("deg, heading", [(5.0, 0.0), (10.0, 30.0), (20.0, -120.0)])
def test_the_scene_is_tilted_so_that_the_twins_gravity_points_down(deg, heading):
    from scipy.spatial.transform import Rotation as R

    sc = resolve(deep_merge(BASE, {"terrain": {"kind": "incline", "incline_deg": deg, "incline_heading_deg": heading}}))
    q = rerun_log._incline_quat_xyzw(sc)
    a, h = math.radians(deg), math.radians(heading)
    g_slope = -np.array([math.sin(a) * math.cos(h), math.sin(a) * math.sin(h), math.cos(a)])  # sil/twin/build.py
    np.testing.assert_allclose(R.from_quat(q).apply(g_slope), [0.0, 0.0, -1.0], atol=1e-12)
    assert rerun_log._incline_quat_xyzw(resolve(BASE)) is None


def _run(tmp_path, patch=None):
    sc = resolve(deep_merge(BASE, patch or {}))
    d = str(tmp_path / "run")
    res = run(sc, d, plant=LinePlant(sc.params, 0.002), controller=RampController(sc.params, jerk=0.5), progress=False)
    return sc, res, d


def test_residuals_events_and_arrows_read_back(tmp_path):
    sc, res, _ = _run(tmp_path)
    cols = res.columns
    events = [{"wheel": "FL", "axis": "long", "t_start_s": 0.5, "t_end_s": 0.7},
              {"wheel": "RR", "axis": "long", "t_start_s": 0.2, "t_end_s": 0.3}]
    path = str(tmp_path / "ev.rrd")
    rerun_log.write_rrd(path, sc, [(None, cols)], events=[events])
    chunks = _chunks(path)
    # residual = estimate − filtered truth, per wheel
    t, v = _scalars(chunks, "/plots/residual/FL/normal")
    np.testing.assert_allclose(t, cols["t"], atol=1e-9)
    np.testing.assert_allclose(v[:, 0], cols["ctrl.n_hat.FL"] - cols["truth.force_f.FL.normal"])
    # slip starts: a cross on the wheel's plots at the start time, on the estimate
    t, v = _scalars(chunks, "/plots/wheels/FL/normal/slip")
    assert t.tolist() == pytest.approx([0.5]) and v[0, 0] == pytest.approx(cols["ctrl.n_hat.FL"][50])
    # text log: one entry per event plus the end of the run, in time order
    texts = []
    for ch in chunks:
        if ch.entity_path == "/events":
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith("TextLog:text")][0]
            for x in rb.column(col).to_pylist():
                while isinstance(x, list) and x:
                    x = x[0]
                if x:
                    texts.append(x)
    assert len(texts) == 3 and texts[0].startswith("RR slips") and texts[1].startswith("FL slips") and "run ends" in texts[2]
    # arrows: normal force at ARROW_NORMAL_M_PER_N, vertical
    for ch in chunks:
        if ch.entity_path == "/world/run/forces/true" and not ch.is_static:
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith("vectors")][0]
            last = np.array(rb.column(col).to_pylist()[-1], float).reshape(6, 3)
            n_last = np.array([cols[f"truth.force_f.{w}.normal"][-1] for w in WHEELS])
            np.testing.assert_allclose(last[:, 2], n_last * rerun_log.ARROW_NORMAL_M_PER_N, rtol=1e-6)
            np.testing.assert_allclose(last[:, :2], 0.0, atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 1.2, -2.5])
def test_the_eye_starts_behind_the_rover_to_starboard(yaw):
    x0, y0 = 3.0, -1.0
    (px, py, pz), (tx, ty, tz) = rerun_log.eye_behind((x0, y0, yaw))
    fwd, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    d = np.array([px - x0, py - y0])
    assert d @ fwd == pytest.approx(-5.5) and d @ left == pytest.approx(-3.5) and pz == 3.2  # behind, starboard
    assert np.array([tx - x0, ty - y0]) @ fwd == pytest.approx(1.0) and tz == 0.3  # 1 m ahead of it


def test_the_streamed_recording_opens_its_eye_behind_the_last_pose(tmp_path, monkeypatch):
    """The run's recording is streamed, so its final blueprint (sent at close, with the y ranges)
    starts the eye behind the rover's last finite pose; the first one (sent at open) cannot."""
    seen = []
    real = rerun_log.blueprint
    monkeypatch.setattr(rerun_log, "blueprint", lambda *a, **kw: seen.append(kw) or real(*a, **kw))
    sc, res, _ = _run(tmp_path)
    cols = res.columns
    last = (float(cols["truth.base.x"][-1]), float(cols["truth.base.y"][-1]), float(cols["truth.base.yaw"][-1]))
    assert seen[0].get("eye") is None and seen[-1]["eye"] == rerun_log.eye_behind(last)
    assert seen[-1]["track"] == "/world/run/rover"
