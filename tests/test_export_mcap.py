"""rovertrac export RUN_DIR --format mcap: read back with the mcap reader (every topic, count, time
range, values equal to the Parquet columns); errors; the Rerun CLI converts the file."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("mcap_protobuf")

from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from rovertrac.wheels import WHEELS  # noqa: E402
from sil.cli import main  # noqa: E402
from sil.export import mcap as mx  # noqa: E402

CASE1 = "scenarios/thesis-ch5-case1.yaml"


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    """The Quick start's compare, 1 s, without recording (no vis.* columns: frames from the truth)."""
    out = str(tmp_path_factory.mktemp("mcap") / "case1-compare")
    assert main(["compare", CASE1, "--set", "sim.duration_s=1", "--no-recording", "--no-figures", "--quiet",
                 "--workers", "1", "--out", out]) == 0
    return out


@pytest.fixture(scope="module")
def visual_run(tmp_path_factory):
    """One run with the recorded 3D poses (vis.* columns)."""
    from sil.run import loop
    from sil.scenario import load_scenario

    out = str(tmp_path_factory.mktemp("mcapv") / "run")
    sc = load_scenario(CASE1, variant="pinv", sets=["sim.duration_s=0.3"])
    loop.run(sc, out, recording=False, visual=True, progress=False)
    return out


def _read(path):
    out = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((schema.name, message.log_time, message.publish_time, decoded))
    return out, summary


def _cols(run_dir):
    t = pq.read_table(os.path.join(run_dir, "timeseries.parquet"))
    return {c: t[c].to_numpy(zero_copy_only=False) for c in t.column_names}


def _rot(q, v):
    """Rotate v by the xyzw quaternion q."""
    x, y, z, w = q
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def test_compare_reads_back_with_every_topic_and_the_parquet_values(compare_dir, tmp_path):
    out = str(tmp_path / "c.mcap")
    assert main(["export", compare_dir, "--format", "mcap", "--out", out]) == 0
    msgs, summary = _read(out)
    variants = json.load(open(os.path.join(compare_dir, "comparison.json")))["variants"]
    assert variants == ["pinv", "optimal"]
    assert set(msgs) == {tp for v in variants for tp in mx.topics_of(v)} - {f"/{v}/slip_events" for v in variants}
    from sil.run.recover import scenario_of
    from sil.data.derived import wheel_world_xy

    for v in variants:
        run = os.path.join(compare_dir, v)
        c = _cols(run)
        t_ns = [int(round(x * 1e9)) for x in c["t"]]
        n = len(t_ns)
        for topic, schema in ((f"/{v}/tf", "foxglove.FrameTransforms"), (f"/{v}/forces", "foxglove.SceneUpdate"),
                              *[(f"/{v}/wheels/{w}", "rovertrac.WheelState") for w in WHEELS]):
            got = msgs[topic]
            assert len(got) == n and {s for s, *_ in got} == {schema}, topic
            assert [lt for _, lt, _, _ in got] == t_ns and [pt for _, _, pt, _ in got] == t_ns, topic
        rover = msgs[f"/{v}/rover"]
        assert len(rover) == 1 and rover[0][0] == "foxglove.SceneUpdate" and rover[0][1] == t_ns[0]
        ents = {e.id: e for e in rover[0][3].entities}
        assert set(ents) == {"body", *[f"wheel_{w}" for w in WHEELS]} and len(ents["body"].cubes) == 1
        assert all(len(ents[f"wheel_{w}"].cylinders) == 1 and ents[f"wheel_{w}"].frame_locked for w in WHEELS)
        # per-wheel values: exactly the Parquet columns
        for k, w in enumerate(WHEELS):
            ms = [d for *_, d in msgs[f"/{v}/wheels/{w}"]]
            for field, col in mx.WHEEL_FIELDS:
                col = col.format(w=w)
                if col not in c:
                    assert not any(m.HasField(field) for m in ms), field  # e.g. sinkage on a run without it
                    continue
                assert np.array_equal(np.array([getattr(m, field) for m in ms]), c[col].astype(float)), (w, field)
        # frames: the body at the true base pose, the wheels at their centres
        sc = scenario_of(json.load(open(os.path.join(run, "manifest.json"))))
        xy = wheel_world_xy(c, sc)
        for i, (*_, m) in enumerate(msgs[f"/{v}/tf"]):
            tr = {x.child_frame_id: x for x in m.transforms}
            assert set(tr) == {"body", *[f"wheel_{w}" for w in WHEELS]}
            b = tr["body"]
            assert (b.translation.x, b.translation.y, b.translation.z) == (c["truth.base.x"][i], c["truth.base.y"][i],
                                                                          c["truth.base.z"][i])
            assert math.isclose(2 * math.atan2(b.rotation.z, b.rotation.w), c["truth.base.yaw"][i], abs_tol=1e-12)
            assert all((tr[f"wheel_{w}"].translation.x, tr[f"wheel_{w}"].translation.y) == tuple(xy[i, k])
                       for k, w in enumerate(WHEELS))
        # force arrows: length |F| * ARROW_M_PER_N along the force (true normal of FL, last row)
        ent = msgs[f"/{v}/forces"][-1][3].entities[0]
        fn = c["truth.force.FL.normal"][-1]
        arrows = [a for a in ent.arrows if abs(a.shaft_length + a.head_length - fn * mx.ARROW_M_PER_N) < 1e-12]
        assert arrows, "no arrow of the FL normal force"
        q = arrows[0].pose.orientation
        assert np.allclose(_rot((q.x, q.y, q.z, q.w), np.array([1.0, 0, 0])), [0, 0, 1], atol=1e-12)
    st = summary.statistics
    assert st.message_start_time == 0 and st.message_end_time == t_ns[-1]
    assert st.message_count == sum(len(x) for x in msgs.values())


def test_recorded_poses_and_slip_events(visual_run, tmp_path):
    """With vis.* columns the frames are the recorded poses; slip events of summary.json become Log messages."""
    run = str(tmp_path / "run")
    shutil.copytree(visual_run, run)
    s = json.load(open(os.path.join(run, "summary.json")))
    events = [{"wheel": "FL", "axis": "long", "t_start_s": 0.1, "t_end_s": 0.2},
              {"wheel": "RR", "axis": "lat", "t_start_s": 0.05, "t_end_s": 0.25}]
    s["traction"]["slip_events"] = events  # (the run itself has none: a 0.3 s start)
    json.dump(s, open(os.path.join(run, "summary.json"), "w"))
    out = str(tmp_path / "v.mcap")
    assert main(["export", run, "--out", out]) == 0
    msgs, _ = _read(out)
    c = _cols(run)
    for i, (*_, m) in enumerate(msgs["/tf"]):
        tr = {x.child_frame_id: x for x in m.transforms}
        for frame, b in (("body", "chassis"), *[(f"wheel_{w}", w) for w in WHEELS]):
            x = tr[frame]
            assert (x.translation.x, x.translation.y, x.translation.z) == tuple(c[f"vis.pos.{b}.{a}"][i] for a in "xyz")
            assert (x.rotation.x, x.rotation.y, x.rotation.z, x.rotation.w) == tuple(c[f"vis.quat.{b}.q{a}"][i]
                                                                                   for a in "xyzw")
    logs = msgs["/slip_events"]
    assert [(s, lt) for s, lt, _, _ in logs] == [("foxglove.Log", 50_000_000), ("foxglove.Log", 100_000_000)]
    assert [d.message for *_, d in logs] == ["RR lat slip 0.050-0.250 s", "FL long slip 0.100-0.200 s"]
    assert all(d.level == d.Level.WARNING for *_, d in logs)


def test_streamed_batches_give_the_same_file(visual_run, tmp_path, monkeypatch):
    """The export reads the Parquet file in record batches: a batch of 7 rows writes the same bytes."""
    a, b = str(tmp_path / "a.mcap"), str(tmp_path / "b.mcap")
    mx.export_mcap(visual_run, a)
    monkeypatch.setattr(mx, "BATCH_ROWS", 7)
    mx.export_mcap(visual_run, b)
    assert open(a, "rb").read() == open(b, "rb").read()


def test_bad_folders_and_existing_outputs_are_one_line_exit_2(visual_run, tmp_path, capsys):
    assert main(["export", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip().endswith("not a run folder (no summary.json, manifest.json or time series)")
    inc = str(tmp_path / "inc")
    shutil.copytree(visual_run, inc)
    os.unlink(os.path.join(inc, "summary.json"))
    assert main(["export", inc]) == 2
    err = capsys.readouterr().err
    assert "incomplete run" in err and err.count("\n") == 1
    out = str(tmp_path / "x.mcap")
    open(out, "w").write("keep")
    assert main(["export", visual_run, "--out", out]) == 2
    assert "exists (use --force" in capsys.readouterr().err and open(out).read() == "keep"
    assert main(["export", visual_run, "--out", out, "--force"]) == 0
    assert open(out, "rb").read(8) == b"\x89MCAP0\r\n"
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]


def test_rerun_converts_the_export(visual_run, tmp_path):
    """Rerun reads Foxglove Protobuf MCAP: `rerun mcap convert` makes an .rrd with every topic's entity."""
    out = str(tmp_path / "v.mcap")
    mx.export_mcap(visual_run, out)
    rrd = str(tmp_path / "v.rrd")
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    r = subprocess.run([sys.executable, "-m", "rerun", "mcap", "convert", out, "-o", rrd], capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "rerun", "rrd", "stats", rrd], capture_output=True, text=True,
                       timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    for topic in ("/tf", "/rover", "/forces", *[f"/wheels/{w}" for w in WHEELS]):
        assert topic in r.stdout, topic
