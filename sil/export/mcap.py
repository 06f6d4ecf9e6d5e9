"""A run folder's ``timeseries.parquet`` as MCAP with Foxglove's well-known Protobuf schemas.

Written with ``mcap`` and ``mcap-protobuf-support`` (Foxglove's reference MCAP writer and its
Protobuf schema registration) and ``foxglove-schemas-protobuf`` (Foxglove's generated classes of
the well-known schemas): the small maintained pieces that write plain MCAP files from a loop of
our own, with no logging context or server (foxglove-sdk brings those) and no native build.

Streamed: the Parquet file is read in record batches of at most :data:`BATCH_ROWS` rows of the
columns in use (``pyarrow.parquet.ParquetFile.iter_batches``, row group by row group) and each
row's messages go to the MCAP writer, which compresses and writes a chunk at a time (zstd), so
memory does not grow with the run's length.

Topics (docs/outputs.md; a comparison folder gives each variant's under ``/<variant>``), each
message stamped (log and publish time) with the row's simulated time ``t`` in nanoseconds:

* ``/tf`` ``foxglove.FrameTransforms``, one per row: ``world`` → ``body`` and ``world`` →
  ``wheel_<W>`` for the six wheels (the recorded 3D poses ``vis.*`` where the run recorded them,
  else the true base pose and the steering angles, wheel centres at the base height);
* ``/rover`` ``foxglove.SceneUpdate``, once at the first row: the body box and the six wheel
  cylinders, locked to their frames (the sizes of the Rerun recording's meshes);
* ``/forces`` ``foxglove.SceneUpdate``, one per row: per wheel the true (red) and estimated
  (cyan) normal and tractive force arrows from the contact point, :data:`ARROW_M_PER_N` m per N;
* ``/wheels/<W>`` ``rovertrac.WheelState`` (a flat Protobuf message, plottable in Foxglove's
  Plot panel), one per row: the fields of :data:`WHEEL_FIELDS` from their Parquet columns
  (``sinkage_m`` only where the run has ``truth.sinkage.<W>``);
* ``/slip_events`` ``foxglove.Log`` (level WARNING), one per slip event of summary.json at its
  start time.
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping

import numpy as np

from rovertrac.wheels import WHEELS

__all__ = ["export_mcap", "ExportError", "WHEEL_FIELDS", "ARROW_M_PER_N", "BATCH_ROWS", "topics_of"]

BATCH_ROWS = 2000  # rows per Parquet record batch
ARROW_M_PER_N = 0.002  # [m/N] arrow length per newton (300 N -> 0.6 m)
# rovertrac.WheelState field -> Parquet column ({w}: the wheel); all doubles [SI]
WHEEL_FIELDS = (
    ("force_long_N", "truth.force.{w}.long"), ("force_lat_N", "truth.force.{w}.lat"),
    ("force_normal_N", "truth.force.{w}.normal"), ("force_normal_est_N", "ctrl.n_hat.{w}"),
    ("force_long_est_N", "ctrl.lambda_hat.long_{w}"), ("ratio_long", "ratio.{w}.long"), ("ratio_lat", "ratio.{w}.lat"),
    ("mu_long", "mu.{w}.long"), ("mu_lat", "mu.{w}.lat"), ("slip_long_mps", "truth.slip.{w}.long"),
    ("slip_lat_mps", "truth.slip.{w}.lat"), ("in_contact", "truth.contact.{w}"), ("torque_Nm", "cmd.tau_wheels.{w}"),
    ("sinkage_m", "truth.sinkage.{w}"),
)
_TRUE_RGBA = (0.9, 0.15, 0.15, 1.0)
_EST_RGBA = (0.1, 0.85, 0.9, 1.0)


class ExportError(ValueError):
    """A folder that cannot be exported, or an output that may not be written: one line."""


def _wheel_state_class() -> Any:
    """rovertrac.WheelState, built from a descriptor (proto2: a field the run lacks stays unset)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fd = descriptor_pb2.FileDescriptorProto(name="rovertrac/wheel_state.proto", package="rovertrac", syntax="proto2")
    msg = fd.message_type.add(name="WheelState")
    msg.field.add(name="t_s", number=1, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                  label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
    for i, (name, _) in enumerate(WHEEL_FIELDS, start=2):
        msg.field.add(name=name, number=i, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                      label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("rovertrac.WheelState"))


def _runs_of(folder: str) -> list[tuple[str | None, str]]:
    """[(variant or None, run folder)] of a complete run or comparison folder, else ExportError."""
    from sil.run.recover import incomplete_message, state

    kind, summary, seconds = state(folder)
    if kind == "complete":
        return [(None, folder)]
    if kind == "comparison":
        out = []
        for v in summary.get("variants", []):
            sub = os.path.join(folder, v)
            if state(sub)[0] != "complete":
                raise ExportError(f"{sub}: the comparison's variant {v!r} is not a complete run folder")
            out.append((v, sub))
        return out
    if kind == "incomplete":
        raise ExportError(incomplete_message(folder, seconds))
    raise ExportError(f"{folder}: not a run folder (no summary.json, manifest.json or time series)")


def topics_of(variant: str | None = None) -> list[str]:
    """The topics an export writes for one run (a comparison's variant: under ``/<variant>``)."""
    p = f"/{variant}" if variant else ""
    return [f"{p}/tf", f"{p}/rover", f"{p}/forces", *[f"{p}/wheels/{w}" for w in WHEELS], f"{p}/slip_events"]


def export_mcap(folder: str, out: str | None = None, *, force: bool = False) -> tuple[str, dict[str, int]]:
    """Write ``folder`` (a complete run or comparison folder) as MCAP; returns (path, messages per topic).

    ``out`` defaults to ``<folder>.mcap`` beside the folder; an existing file is replaced only
    with ``force`` (written to a temporary name and renamed, so a failed export leaves no half file).
    """
    folder = os.path.normpath(folder)
    runs = _runs_of(folder)
    out = out or folder + ".mcap"
    if os.path.isdir(out):
        raise ExportError(f"{out}: is a folder, not an output file")
    if os.path.exists(out) and not force:
        raise ExportError(f"{out}: exists (use --force to replace it)")
    try:
        from mcap_protobuf.writer import Writer
    except ImportError:
        raise ExportError("--format mcap needs the mcap extra: pip install 'rovertrac[mcap]'") from None
    tmp = os.path.join(os.path.dirname(os.path.abspath(out)), f".{os.path.basename(out)}.tmp")
    counts: dict[str, int] = {}
    try:
        with open(tmp, "wb") as fh:
            writer = Writer(fh)
            for variant, run_dir in runs:
                _write_run(writer, run_dir, variant, counts)
            writer.finish()
        os.replace(tmp, out)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return out, counts


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _put(writer: Any, counts: dict[str, int], topic: str, msg: Any, t: float) -> None:
    ns = _ns(t)
    writer.write_message(topic, msg, log_time=ns, publish_time=ns)
    counts[topic] = counts.get(topic, 0) + 1


def _write_run(writer: Any, run_dir: str, variant: str | None, counts: dict[str, int]) -> None:
    import json

    import pyarrow.parquet as pq

    from sil.run.recover import scenario_of
    from sil.safety import rundir

    with open(os.path.join(run_dir, rundir.MANIFEST), encoding="utf-8") as fh:
        scenario = scenario_of(json.load(fh))
    with open(os.path.join(run_dir, rundir.SUMMARY), encoding="utf-8") as fh:
        summary = json.load(fh)
    pf = pq.ParquetFile(os.path.join(run_dir, rundir.TIMESERIES))
    names = set(pf.schema_arrow.names)
    topics = topics_of(variant)
    tf, rover, forces, wheels, slips = topics[0], topics[1], topics[2], topics[3:9], topics[9]
    WheelState = _wheel_state_class()
    fields = [(f, [c.format(w=w) for w in WHEELS]) for f, c in WHEEL_FIELDS]
    fields = [(f, cs) for f, cs in fields if all(c in names for c in cs)]
    vis = all(f"vis.pos.{b}.x" in names and f"vis.quat.{b}.qw" in names for b in ("chassis", *WHEELS))
    need = {"t", "truth.base.x", "truth.base.y", "truth.base.z", "truth.base.yaw", "meas.steer.FL", "meas.steer.FR",
            *[c for _, cs in fields for c in cs],
            *[f"truth.force.{w}.{a}" for w in WHEELS for a in ("long", "lat", "normal")],
            *[c for c in names if c.startswith(("ctrl.lambda_hat.", "ctrl.n_hat.", "vis."))]}
    cols_in = sorted(need & names)
    first = True
    for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=cols_in):
        cols = {c: batch.column(c).to_numpy(zero_copy_only=False).astype(float) for c in batch.schema.names}
        t = cols["t"]
        if first:
            _put(writer, counts, rover, _rover_scene(scenario, t[0]), float(t[0]))
            first = False
        poses = _poses(cols, scenario, vis)
        arrows = _arrow_rows(cols, scenario)
        for i in range(len(t)):
            ti = float(t[i])
            _put(writer, counts, tf, _transforms(poses, i, ti), ti)
            _put(writer, counts, forces, _force_scene(arrows, i, ti), ti)
            for k, w in enumerate(WHEELS):
                m = WheelState(t_s=ti)
                for f, cs in fields:
                    setattr(m, f, float(cols[cs[k]][i]))
                _put(writer, counts, wheels[k], m, ti)
    from foxglove_schemas_protobuf.Log_pb2 import Log

    events = ((summary.get("traction") or {}).get("slip_events")) or []
    for ev in sorted(events, key=lambda e: (e["t_start_s"], e["wheel"], e["axis"])):
        log = Log(level=Log.Level.WARNING, name="rovertrac.slip",
                  message=f"{ev['wheel']} {ev['axis']} slip {ev['t_start_s']:.3f}-{ev['t_end_s']:.3f} s")
        _stamp(log.timestamp, ev["t_start_s"])
        _put(writer, counts, slips, log, float(ev["t_start_s"]))
    counts.setdefault(slips, 0)


def _stamp(ts: Any, t: float) -> None:
    ns = _ns(t)
    ts.seconds, ts.nanos = ns // 1_000_000_000, ns % 1_000_000_000


def _quat_z(a: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw about z."""
    return np.stack([np.zeros_like(a), np.zeros_like(a), np.sin(0.5 * a), np.cos(0.5 * a)], axis=1)


def _poses(cols: Mapping[str, np.ndarray], scenario: Any, vis: bool) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """[(frame, positions (n, 3), quaternions xyzw (n, 4))] of the body and the six wheels in the world."""
    if vis:
        out = []
        for frame, b in (("body", "chassis"), *[(f"wheel_{w}", w) for w in WHEELS]):
            pos = np.stack([cols[f"vis.pos.{b}.{a}"] for a in "xyz"], axis=1)
            q = np.stack([cols[f"vis.quat.{b}.q{a}"] for a in "xyzw"], axis=1)
            out.append((frame, pos, q))
        return out
    from sil.data.derived import wheel_world_xy

    yaw, z = cols["truth.base.yaw"], cols["truth.base.z"]
    out = [("body", np.stack([cols["truth.base.x"], cols["truth.base.y"], z], axis=1), _quat_z(yaw))]
    xy = wheel_world_xy(cols, scenario)
    for k, w in enumerate(WHEELS):
        steer = cols[f"meas.steer.{w}"] if w in ("FL", "FR") else 0.0
        out.append((f"wheel_{w}", np.concatenate([xy[:, k], z[:, None]], axis=1), _quat_z(yaw + steer)))
    return out


def _transforms(poses: list[tuple[str, np.ndarray, np.ndarray]], i: int, t: float) -> Any:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    msg = FrameTransforms()
    for frame, pos, q in poses:
        tr = msg.transforms.add(parent_frame_id="world", child_frame_id=frame)
        _stamp(tr.timestamp, t)
        tr.translation.x, tr.translation.y, tr.translation.z = (float(v) for v in pos[i])
        tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = (float(v) for v in q[i])
    return msg


def _rover_scene(scenario: Any, t: float) -> Any:
    """The body box and the wheel cylinders (the recording's mesh sizes), each locked to its frame."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    g = scenario.params.geometry
    msg = SceneUpdate()
    body = msg.entities.add(frame_id="body", id="body", frame_locked=True)
    _stamp(body.timestamp, t)
    cube = body.cubes.add()
    cube.pose.position.x, cube.pose.position.z = (g.L - g.L0) / 2.0, 0.15 + 0.5 * g.Rw
    cube.pose.orientation.w = 1.0
    cube.size.x, cube.size.y, cube.size.z = g.L + g.L0 + 2.0 * g.Rw, 2.0 * g.c - g.wheel_width - 0.1, 0.3
    cube.color.r, cube.color.g, cube.color.b, cube.color.a = 0.75, 0.75, 0.72, 1.0
    s = math.sqrt(0.5)
    for w in WHEELS:
        ent = msg.entities.add(frame_id=f"wheel_{w}", id=f"wheel_{w}", frame_locked=True)
        _stamp(ent.timestamp, t)
        cyl = ent.cylinders.add()  # Foxglove's cylinder axis is z: turned onto the wheel's axle (y)
        cyl.pose.orientation.x, cyl.pose.orientation.w = s, s
        cyl.size.x = cyl.size.y = 2.0 * g.Rw
        cyl.size.z = g.wheel_width
        cyl.bottom_scale = cyl.top_scale = 1.0
        cyl.color.r, cyl.color.g, cyl.color.b, cyl.color.a = 0.3, 0.3, 0.3, 1.0
    return msg


def _arrow_rows(cols: Mapping[str, np.ndarray], scenario: Any) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """[(origins (n, 6, 3), vectors (n, 6, 3) [N], rgba)]: true and estimated normal and tractive forces."""
    from sil.view.recording import _forces_world, _lambda_per_wheel, _wheel_frames

    heading, contact = _wheel_frames(cols, scenario)
    f = {a: np.stack([cols[f"truth.force.{w}.{a}"] for w in WHEELS], axis=1) for a in ("long", "lat", "normal")}
    zero = np.zeros_like(f["long"])
    out = [(contact, _forces_world(zero, zero, f["normal"], heading), _TRUE_RGBA),
           (contact, _forces_world(f["long"], f["lat"], zero, heading), _TRUE_RGBA)]
    est = _lambda_per_wheel(cols)
    if est is not None and "ctrl.n_hat.FL" in cols:
        nh = np.stack([cols[f"ctrl.n_hat.{w}"] for w in WHEELS], axis=1)
        out += [(contact, _forces_world(zero, zero, nh, heading), _EST_RGBA),
                (contact, _forces_world(est[0], est[1], zero, heading), _EST_RGBA)]
    return out


def _arrow_quat(v: np.ndarray) -> tuple[float, float, float, float]:
    """xyzw turning +x (the arrow's axis) onto ``v``."""
    n = float(np.linalg.norm(v))
    if not n > 0.0 or not math.isfinite(n):
        return 0.0, 0.0, 0.0, 1.0
    dx, dy, dz = (float(c) / n for c in v)
    if dx < -1.0 + 1e-12:
        return 0.0, 0.0, 1.0, 0.0
    q = np.array([0.0, -dz, dy, 1.0 + dx])
    q /= np.linalg.norm(q)
    return tuple(float(c) for c in q)


def _force_scene(arrows: list[tuple[np.ndarray, np.ndarray, tuple]], i: int, t: float) -> Any:
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate()
    ent = msg.entities.add(frame_id="world", id="forces")
    _stamp(ent.timestamp, t)
    for origin, vec, rgba in arrows:
        for k in range(6):
            v = vec[i, k]
            length = float(np.linalg.norm(v)) * ARROW_M_PER_N
            if not (length > 1e-4 and math.isfinite(length)):
                continue
            a = ent.arrows.add(shaft_length=0.8 * length, head_length=0.2 * length, shaft_diameter=0.02,
                               head_diameter=0.05)
            a.pose.position.x, a.pose.position.y, a.pose.position.z = (float(c) for c in origin[i, k])
            a.pose.orientation.x, a.pose.orientation.y, a.pose.orientation.z, a.pose.orientation.w = _arrow_quat(v)
            a.color.r, a.color.g, a.color.b, a.color.a = rgba
    return msg
