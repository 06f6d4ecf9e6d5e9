"""Recorder outputs: Parquet rows and columns, the Rerun recording read back with rerun.chunk."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402

from rovertrac.wheels import WHEELS  # noqa: E402
from sil.run.loop import run  # noqa: E402
from sil.data.tables import read_parquet  # noqa: E402
from sil.view.recording import _quat_zy, write_rrd  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402

BASE = {"name": "record-test", "plant": "mujoco",
        "sim": {"duration_s": 1.0, "dt_s": 0.002, "control_rate_hz": 100.0},
        "output": {"recording": True, "decimation": 3}}


def _run(tmp_path, patch=None, name="run"):
    sc = resolve(deep_merge(BASE, patch or {}))
    d = str(tmp_path / name)
    res = run(sc, d, plant=LinePlant(sc.params, 0.002), controller=RampController(sc.params, jerk=0.5), progress=False)
    return sc, res, d


def _chunks(path):
    from rerun.chunk import RrdReader

    return list(RrdReader(path).stream())


def _scalars(chunks, entity):
    """(sim_time [s], values (n, k)) of a Scalars entity, from the recording."""
    ts, vals = [], []
    for ch in chunks:
        if ch.entity_path != entity:
            continue
        rb = ch.to_record_batch()
        names = rb.schema.names
        sc = [n for n in names if n.endswith("Scalars:scalars")]
        if not sc:
            continue
        col = rb.column(names.index(sc[0])).to_pylist()
        tt = rb.column(names.index("sim_time")).to_pylist()
        for a, b in zip(tt, col):
            if b is not None:
                ts.append(a.total_seconds() if hasattr(a, "total_seconds") else a / 1e9)
                vals.append(b)
    order = np.argsort(ts)
    return np.asarray(ts)[order], np.asarray(vals, float)[order]


def test_parquet_one_row_per_control_step(tmp_path):
    sc, res, d = _run(tmp_path)
    cols = read_parquet(os.path.join(d, "timeseries.parquet"))
    n = sc.spec.sim.control_steps + 1
    assert all(len(v) == n for v in cols.values())
    np.testing.assert_allclose(cols["t"], np.arange(n) / 100.0, atol=1e-12)
    for w in WHEELS:
        for k in (f"truth.force.{w}.normal", f"truth.force_f.{w}.long", f"truth.slip.{w}.long",
                  f"cmd.tau_wheels.{w}", f"ratio.{w}.long", f"util.{w}", f"ctrl.n_hat.{w}"):
            assert k in cols, k
    for k in ("ctrl.e.x", "ctrl.y_d.y", "ctrl.v_eq.x", "ctrl.v_s.y", "ctrl.d_hat.x", "ratio_rms.long", "e_norm"):
        assert k in cols, k
    assert set(cols["ctrl.alloc_mode"]) == {"pinv"}  # text columns survive
    np.testing.assert_array_equal(cols["cmd.tau_wheels.FL"], res.columns["cmd.tau_wheels.FL"])


def test_recording_reads_back_with_the_expected_entities(tmp_path):
    sc, res, d = _run(tmp_path)
    chunks = _chunks(os.path.join(d, "recording.rrd"))
    ents = {c.entity_path for c in chunks}
    expect = {"/world/terrain", "/world/run/rover", "/world/run/rover/body", "/world/run/paths/desired_output",
              "/world/run/paths/output", "/world/run/paths/base_origin",
              "/world/run/lookahead", "/world/run/forces/true", "/world/run/forces/estimated",
              "/plots/ratio/long", "/plots/ratio/lat", "/plots/utilization", "/plots/torque/wheels",
              "/plots/error/output", "/plots/slip/long"}
    expect |= {f"/world/run/rover/{w}" for w in WHEELS} | {f"/world/run/rover/{w}/tyre" for w in WHEELS}
    expect |= {f"/plots/wheels/{w}/{a}" for w in WHEELS for a in ("normal", "long", "lat")}
    assert expect <= ents, sorted(expect - ents)
    # a time series: every 3rd control step plus the last one, with its logged values
    t, v = _scalars(chunks, "/plots/wheels/FL/normal")
    rows = np.append(np.arange(0, len(res.columns["t"]), 3), len(res.columns["t"]) - 1)
    rows = np.unique(rows)
    np.testing.assert_allclose(t, res.columns["t"][rows], atol=1e-9)
    np.testing.assert_allclose(v[:, 0], res.columns["ctrl.n_hat.FL"][rows])  # estimated
    np.testing.assert_allclose(v[:, 1], res.columns["truth.force.FL.normal"][rows])  # true


def test_recording_written_when_the_run_diverges(tmp_path):
    sc, res, d = _run(tmp_path, {"sim": {"inject_nan_at_s": 0.5}})
    assert res.status == "diverged"
    t, v = _scalars(_chunks(os.path.join(d, "recording.rrd")), "/plots/torque/wheels")
    assert t[-1] == pytest.approx(0.5)
    assert np.isnan(v[-1, 0])


def test_compare_overlays_variants_in_one_recording(tmp_path):
    sc, ra, _ = _run(tmp_path, name="a")
    _, rb, _ = _run(tmp_path, {"sim": {"duration_s": 0.5}}, name="b")
    path = str(tmp_path / "cmp.rrd")
    rid = write_rrd(path, sc, [("slow", ra.columns), ("fast", rb.columns)])
    chunks = _chunks(path)
    ents = {c.entity_path for c in chunks}
    for v in ("slow", "fast"):
        assert f"/world/{v}/rover" in ents and f"/plots/error/output/{v}" in ents
    assert "/plots/error/output" not in ents  # overlaid below one view origin
    assert isinstance(rid, str) and len(rid) >= 32
    t_fast, _ = _scalars(chunks, "/plots/error/output/fast")
    assert t_fast[-1] == pytest.approx(0.5)


def test_compare_recording_sends_the_slip_log_before_the_series(tmp_path):
    """A viewer shows what it has read so far (minutes for a long recording in a browser without
    a GPU): the events of every variant are at the head of the file, before any time series."""
    sc, ra, _ = _run(tmp_path, name="a")
    _, rb, _ = _run(tmp_path, name="b")
    events = [[{"wheel": "FL", "axis": "long", "t_start_s": 0.4, "t_end_s": 0.5}], []]
    path = str(tmp_path / "cmp.rrd")
    write_rrd(path, sc, [("a", ra.columns), ("b", rb.columns)], events=events)
    order = [c.entity_path for c in _chunks(path)]
    first_series = min(i for i, e in enumerate(order) if e.startswith("/plots/error/output/"))
    for v in ("a", "b"):
        assert order.index(f"/events/{v}") < first_series, v
    assert order.index("/plots/wheels/FL/normal/a/slip") < first_series  # the crosses too


def test_each_recording_has_its_own_id(tmp_path):
    from rerun.chunk import RrdReader

    _, _, d1 = _run(tmp_path, name="r1")
    _, _, d2 = _run(tmp_path, name="r2")
    ids = []
    for d in (d1, d2):
        recs = RrdReader(os.path.join(d, "recording.rrd")).recordings()
        assert len(recs) == 1 and recs[0].application_id == "rovertrac"
        ids.append(recs[0].recording_id)
    assert ids[0] != ids[1]


def test_wheel_quaternion_is_steer_then_spin():
    from scipy.spatial.transform import Rotation as R

    yaw, spin = np.array([0.3, -1.2]), np.array([2.0, 0.4])
    q = _quat_zy(yaw, spin)  # xyzw
    for k in range(2):
        ref = R.from_euler("z", yaw[k]) * R.from_euler("y", spin[k])
        assert np.allclose(R.from_quat(q[k]).as_matrix(), ref.as_matrix(), atol=1e-12)


def test_twin_recording_uses_the_model_meshes_and_poses(tmp_path):
    """On the twin the chassis and wheel meshes come from its visual geoms and the wheels sit
    at their model positions relative to the chassis (within the suspension travel)."""
    pytest.importorskip("sil.twin")
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenarios", "thesis-ch5-case1.yaml")
    from sil.scenario import load_scenario

    sc = load_scenario(path, variant="pinv", sets=["sim.duration_s=0.2", "output.decimation=1"])
    d = str(tmp_path / "twin")
    res = run(sc, d, progress=False)
    assert res.status == "ok"
    chunks = _chunks(os.path.join(d, "recording.rrd"))
    from sil.view.recording import model_meshes

    mesh = model_meshes(res.plant.model, ["chassis"])["chassis"]
    for ch in chunks:
        if ch.entity_path == "/world/run/rover/body":
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith("vertex_positions")][0]
            assert len(rb.column(col).to_pylist()[0]) == len(mesh.vertices)
        if ch.entity_path == "/world/run/rover/CR" and not ch.is_static:
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith("translation")][0]
            tr = np.array(rb.column(col).to_pylist()[-1]).reshape(-1)
            xy = sc.params.geometry.wheel_xy()[3]
            assert np.allclose(tr[:2], xy, atol=0.02) and abs(tr[2]) < 0.1
