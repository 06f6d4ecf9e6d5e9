"""Shared pieces of the sweep tests: a tiny campaign on the ideal plant and folder comparisons."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from typing import Callable

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ACCEL_RAMP = os.path.join(ROOT, "scenarios", "accel-ramp.yaml")
WALL_KEYS = ("wall_s", "realtime_factor")


def tiny_sweep(tmp_path, name="tiny.yaml", duration_s=1.0, samples=2, **extra) -> str:
    """2 variants x 2 friction values x ``samples`` noise draws on the ideal plant (8 runs by default)."""
    doc = {
        "name": "tiny",
        "scenario": ACCEL_RAMP,
        "variants": ["pinv", "optimal"],
        "grid": {"terrain.friction.mu_long": [0.4, 0.8]},
        "random": {"sensing.noise.wheel_rate_radps": {"dist": "uniform", "low": 0.0, "high": 0.02}},
        "samples": samples,
        "seed": 7,
        "set": {"plant": "ideal", "sim.duration_s": duration_s},
        "metrics": ["tracking.output_error_max_m", "traction.utilization_peak"],
    }
    doc.update(extra)
    path = os.path.join(str(tmp_path), name)
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    return path


def summary_without_wall(path: str) -> dict:
    with open(path, encoding="utf-8") as fh:
        d = json.load(fh)
    for k in WALL_KEYS:
        d["sim"].pop(k, None)
    return d


def summaries_bytes(out_dir: str) -> dict[str, bytes]:
    """run id -> summary.json re-dumped without the wall-time keys (sorted, byte-comparable)."""
    out = {}
    for rid in sorted(os.listdir(os.path.join(out_dir, "runs"))):
        p = os.path.join(out_dir, "runs", rid, "summary.json")
        out[rid] = json.dumps(summary_without_wall(p), sort_keys=True).encode()
    return out


def table_without_wall(out_dir: str):
    import pyarrow.parquet as pq

    from sil.campaign.report import WALL_COLUMNS

    t = pq.read_table(os.path.join(out_dir, "sweep.parquet"))
    return t.drop_columns([c for c in WALL_COLUMNS if c in t.column_names])


def tables_equal(a, b) -> bool:
    """Same schema (names, types, units, metadata) and the same values, NaN equal to NaN."""
    import math

    if not a.schema.equals(b.schema, check_metadata=True):
        return False

    def norm(col):
        return ["nan" if isinstance(v, float) and math.isnan(v) else v for v in col]

    return all(norm(a.column(c).to_pylist()) == norm(b.column(c).to_pylist()) for c in a.column_names)


def processes():
    """(pid, the fields of /proc/<pid>/stat after the command name: state, ppid, pgrp, session, ...)
    of every process that can be read."""
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    yield int(d), fh.read().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue


def spawned_workers(pid: int) -> list[int]:
    """The pids of the ``multiprocessing`` spawn workers (``spawn_main`` in their command line)
    among the children of ``pid``."""
    out = []
    for child, fields in processes():
        if int(fields[1]) == pid:
            try:
                with open(f"/proc/{child}/cmdline", "rb") as fh:
                    if b"spawn_main" in fh.read():
                        out.append(child)
            except OSError:
                continue
    return out


def kill_a_worker(proc: subprocess.Popen, find_worker: Callable[[], int | None], timeout_s: float = 120.0,
                  poll_s: float = 0.02) -> tuple[int | None, str, str]:
    """While the campaign ``proc`` runs (at most ``timeout_s``), poll ``find_worker()`` for the pid
    of a worker inside a run and SIGKILL the first one found; then wait for ``proc`` to finish.
    Returns (the killed pid or None, stdout, stderr); ``proc`` is killed if it is still running."""
    killed = None
    try:
        t0 = time.monotonic()
        while killed is None and proc.poll() is None and time.monotonic() - t0 < timeout_s:
            pid = find_worker()
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed = pid
            time.sleep(poll_s)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    return killed, out, err
