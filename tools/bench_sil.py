#!/usr/bin/env python3
"""SIL harness benchmark (merged by tools/bench.py): ``thesis-ch5-case1``, variant ``optimal``.

``run(quick)`` returns::

    {"sil_realtime_factor": {"with_recording": x, "without_recording": x},
     "sil_step_us": {"physics": us per physics step, "controller": us per control step,
                     "logging": us per control step (buffer append + files, amortised),
                     "flush": us per control step of the chunk flushes alone (parts + recording),
                     "writing": us per control step of the final files and the metrics},
     "sil_logging_fraction": logging time / loop wall time,
     "sil_peak_rss_mb": {"60": MB, "600": MB[, "3600": MB]}}

``sil_peak_rss_mb``: peak resident memory of the ``rovertrac run`` process as a user runs it
(``python -m sil.cli run`` case 1 ``--variant optimal``, recording and figures on, into a
temporary folder; the maximum RSS of the whole process, ``/usr/bin/time``-style:
``getrusage(RUSAGE_CHILDREN)`` in a fresh parent) of 60, 600 and (with ``--rss-3600``, it takes
minutes) 3600 simulated seconds; not with ``quick``. The 3600 s run is opt-in: ``--rss-3600``
or ``ROVERTRAC_BENCH_RSS_3600=1`` (also through ``tools/bench.py``).
Aims: 600 s <= 1.2 x 60 s (issue 10), 3600 s <= 1.2 x 60 s (issue 22). ``--rss-only`` measures just this key.
``sil_trajectory_rss_mb`` {60, 600[, 3600]}: the part of it that is the desired trajectory alone:
growth of the peak RSS of building it and sampling it at every control step, in order, as the
loop does, in a fresh interpreter (``rovertrac.trajectory`` integrates its grid block by block
as it is sampled and keeps a few blocks: about 1 MB whatever the length).

Real-time factor = simulated time / wall time of the loop plus the output files (the plant
and controller construction and the imports are outside). Medians of 3 repetitions (1 with
``quick``). Pin to one core for comparable numbers: ``taskset -c 0 python tools/bench_sil.py``.
Aims (issue 13): >= 20x real time with recording (stretch 30x), logging <= 5 % of the loop, where
``sil_logging_fraction`` = (per-step appends + chunk flushes + final files + metrics) / (loop + final files).

``--breakdown``: where that logging time goes, on one 20 s run after a warm-up: the wall time
[ms] inside each of the functions in ``BREAKDOWN`` (wrapped with a timer for the run; nested
entries are marked "of which"). Not a key of ``tools/bench.py``.

``--floors``: the least the libraries need to write that run's outputs (the Parquet file, the
part files, the metrics' read-back, the Rerun SDK's share), beside the time the 5 % aim leaves
(:func:`floors`). Not a key of ``tools/bench.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Sequence

# the tree measured: this checkout, or ROVERTRAC_BENCH_TREE (another checkout, e.g. the parent
# commit's, for tools/bench_ratios.py --tree; its sil/ may predate the sub-packages: layout())
ROOT = os.environ.get("ROVERTRAC_BENCH_TREE") or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

SCENARIO = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")


def layout():
    """The modules the SIL benchmarks use, in the measured tree's layout: ``(loop, metrics,
    tables, recorder, load_scenario, adapters)`` from ``sil``'s sub-packages, or from the flat
    ``sil/`` of a tree before them."""
    try:
        from sil.data import recorder, tables
        from sil.run import loop, metrics
        from sil.scenario import adapters, load_scenario
    except ImportError:  # the flat layout (before issue 22)
        from sil import adapters, loop, metrics, recorder
        from sil import outputs as tables
        from sil.scenario import load_scenario
    return loop, metrics, tables, recorder, load_scenario, adapters


def fresh_run() -> None:
    """Forget the trajectories ``build_trajectory`` keeps by their inputs (where the tree has that
    memo), so that every benchmark run integrates its own, as a user's single run does."""
    getattr(layout()[5], "_trajectory_memo", {}).clear()


def _once(duration_s: float, recording: bool) -> dict[str, float]:
    loop, _, _, _, load_scenario, _ = layout()

    sc = load_scenario(SCENARIO, variant="optimal", sets=[f"sim.duration_s={duration_s}"])
    timers: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        fresh_run()
        t0 = time.perf_counter()
        res = loop.run(sc, d, recording=recording, progress=False, timers=timers)
        total = time.perf_counter() - t0
    if res.status != "ok":
        raise RuntimeError(f"benchmark run ended {res.status}: {res.reason}")
    sim_t = res.summary["sim"]["duration_s"]
    loop_wall = timers["wall"] + timers["writing"]
    return {"rtf": sim_t / loop_wall, "total_s": total,
            "physics_us": 1e6 * timers["physics"] / max(timers["physics_steps"], 1),
            "controller_us": 1e6 * timers["controller"] / max(timers["control_steps"], 1),
            "logging_us": 1e6 * (timers["logging"] + timers["writing"]) / max(timers["control_steps"], 1),
            "flush_us": 1e6 * timers["flush"] / max(timers["control_steps"], 1),
            "writing_us": 1e6 * timers["writing"] / max(timers["control_steps"], 1),
            "logging_fraction": (timers["logging"] + timers["writing"]) / loop_wall}


_RSS_CODE = r"""
import json, resource, subprocess, sys
# a fresh parent per measurement: its only child is the CLI, so RUSAGE_CHILDREN's ru_maxrss is
# that process's peak (what /usr/bin/time reports as its maximum resident set size)
res = subprocess.run(sys.argv[1:], capture_output=True, text=True)
print(json.dumps({"returncode": res.returncode, "stderr": res.stderr[-400:],
                  "rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0}))
"""


def peak_rss_mb(duration_s: float) -> float:
    """Peak RSS [MB] of the ``rovertrac run`` process as a user runs it (case 1, optimum, recording
    and figures on, into a temporary folder) for ``duration_s`` simulated seconds."""
    with tempfile.TemporaryDirectory() as d:
        cli = [sys.executable, "-m", "sil.cli", "run", SCENARIO, "--variant", "optimal", "--set",
               f"sim.duration_s={duration_s}", "--out", os.path.join(d, "run"), "--quiet"]
        res = subprocess.run([sys.executable, "-c", _RSS_CODE, *cli], capture_output=True, text=True, check=False,
                             cwd=ROOT)
    if res.returncode != 0:
        raise RuntimeError(f"peak-RSS run of {duration_s} s failed: {res.stderr.strip().splitlines()[-1:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if out["returncode"] != 0:
        raise RuntimeError(f"peak-RSS run of {duration_s} s exited {out['returncode']}: {out['stderr'].strip()}")
    return float(out["rss_mb"])


_TRAJ_CODE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from sil.scenario import adapters
from sil.scenario import load_scenario
def peak():
    with open("/proc/self/status") as fh:
        return next(int(l.split()[1]) for l in fh if l.startswith("VmHWM")) / 1024.0
sc = load_scenario(sys.argv[2], variant="optimal", sets=[f"sim.duration_s={sys.argv[3]}"])
r0 = peak()
tr = adapters.build_trajectory(sc.spec, sc.params)
rate = sc.spec.sim.control_rate_hz
for i in range(sc.spec.sim.control_steps + 1):
    tr.sample_scalars(i / rate)
print(json.dumps({"mb": peak() - r0}))
"""


def trajectory_rss_mb(duration_s: float) -> float:
    res = subprocess.run([sys.executable, "-c", _TRAJ_CODE, ROOT, SCENARIO, str(duration_s)], capture_output=True,
                         text=True, check=True)
    return float(json.loads(res.stdout.strip().splitlines()[-1])["mb"])


def rss(long: bool | None = None) -> dict:
    if long is None:
        long = "--rss-3600" in sys.argv or os.environ.get("ROVERTRAC_BENCH_RSS_3600") == "1"
    durations = (60, 600, 3600) if long else (60, 600)
    return {"sil_peak_rss_mb": {str(d): peak_rss_mb(d) for d in durations},
            "sil_trajectory_rss_mb": {str(d): trajectory_rss_mb(d) for d in durations}}


def run(quick: bool = False) -> dict:
    """Benchmark the SIL loop on thesis-ch5-case1 (optimum); see the module docstring."""
    duration = 5.0 if quick else 20.0
    reps = 1 if quick else 3
    _once(0.2, True)  # warm up: imports (rerun, trimesh, mujoco) and the C override build
    with_rec = [_once(duration, True) for _ in range(reps)]
    without = [_once(duration, False) for _ in range(reps)]

    def med(rows: list[dict], k: str) -> float:
        return float(statistics.median(r[k] for r in rows))

    return {
        "sil_realtime_factor": {"with_recording": med(with_rec, "rtf"), "without_recording": med(without, "rtf")},
        "sil_step_us": {"physics": med(with_rec, "physics_us"), "controller": med(with_rec, "controller_us"),
                        "logging": med(with_rec, "logging_us"), "flush": med(with_rec, "flush_us"),
                        "writing": med(with_rec, "writing_us")},
        "sil_logging_fraction": med(with_rec, "logging_fraction"),
        **({} if quick else rss()),
    }


# (label, module, attribute path) of the functions the logging time is spent in
BREAKDOWN = (
    ("per-step appends (Recorder.append)", "sil.data.recorder", "Recorder.append"),
    ("chunk columns (Recorder.columns)", "sil.data.recorder", "Recorder.columns"),
    ("chunk copies at a flush (Recorder.take)", "sil.data.recorder", "Recorder.take"),
    ("chunk columns on the writer thread (Chunk.columns)", "sil.data.recorder", "Chunk.columns"),
    ("part files, per flush (PartWriter.write)", "sil.data.tables", "PartWriter.write"),
    ("recording sends (RunLogger.send)", "sil.view.recording", "RunLogger.send"),
    ("Parquet merge (merge_parts)", "sil.run.outputs", "merge_parts"),
    ("metrics (summarize)", "sil.run.metrics", "summarize"),
    ("  of which the null-space residual check", "sil.run.metrics", "nullspace_residual"),
    ("recording close (RrdWriter.close)", "sil.view.recording", "RrdWriter.close"),
    ("  of which the blueprint with y ranges", "sil.view.recording", "RrdWriter._send_ranged_blueprint"),
    ("manifest and summary JSON (dump_json)", "sil.run.loop", "dump_json"),
)


@contextlib.contextmanager
def timed_calls(targets: Sequence[tuple[str, Any, str]], spent: dict[str, float]):
    """While the block runs, each ``(key, owner, name)`` of ``targets`` has ``owner.name`` wrapped
    to add its wall time to ``spent[key]``; the originals are put back afterwards."""
    import functools

    undo = []
    try:
        for key, owner, name in targets:
            f = getattr(owner, name)

            def timed(*a, _f=f, _key=key, **kw):
                t0 = time.perf_counter()
                try:
                    return _f(*a, **kw)
                finally:
                    spent[_key] = spent.get(_key, 0.0) + time.perf_counter() - t0

            setattr(owner, name, functools.wraps(f)(timed))
            undo.append((owner, name, f))
        yield spent
    finally:
        for owner, name, f in reversed(undo):
            setattr(owner, name, f)


def breakdown(duration_s: float = 20.0) -> dict:
    """``--breakdown`` (module docstring)."""
    from sil.data import recorder, tables
    from sil.run import loop, metrics, outputs
    from sil.view import recording

    modules = {"sil.run.loop": loop, "sil.run.metrics": metrics, "sil.run.outputs": outputs, "sil.data.recorder": recorder,
               "sil.data.tables": tables, "sil.view.recording": recording}
    spent = {label: 0.0 for label, _, _ in BREAKDOWN}
    targets = []
    _once(0.2, True)
    for label, mod, attr in BREAKDOWN:
        owner = modules[mod]
        *path, name = attr.split(".")
        for part in path:
            owner = getattr(owner, part, None)
        if getattr(owner, name, None) is None:  # not in the measured tree (e.g. Recorder.take before issue 22's chunks)
            spent.pop(label)
            continue
        targets.append((label, owner, name))
    with timed_calls(targets, spent):
        one = _once(duration_s, True)
    return {"sil_logging_breakdown_ms": {k: round(1e3 * v, 1) for k, v in spent.items()},
            "sil_logging_fraction": one["logging_fraction"], "duration_s": duration_s}


# the calls into the Rerun SDK a run's recording makes (timed by ``--floors``); of them, those
# that carry the time series to the file: the record batches and the final flush and close
SDK_CALLS = ("save", "send_recording_name", "log", "send_record_batch", "send_blueprint", "flush", "disconnect")
SDK_DATA_CALLS = ("send_record_batch", "flush", "disconnect")


def floors(duration_s: float = 20.0, reps: int = 5, keep: list | None = None,
           between: Callable[[], None] | None = None) -> dict:
    """``--floors``: what the outputs of one 20 s case-1 run (optimum, with recording) cost at
    least in the libraries that write them, beside the budget the 5 % aim leaves.

    Budget: ``sil_logging_fraction`` <= 0.05 means logging <= 0.05 / 0.95 of the rest of the loop
    (physics, truth, controller and the loop itself); the median of 3 runs. Floors, each the
    median of ``reps`` repetitions on the first run's own ``timeseries.parquet`` (303 columns):

    * ``parquet_write``: the final file written once by ``pyarrow.parquet.write_table`` with
      the project's options (zstd, no dictionary, no statistics), into memory;
    * ``part_files``: the Arrow IPC part files of the run's flushes (``FLUSH_S`` each), into memory;
    * ``rerun_data``: the time spent inside the Rerun SDK's calls that carry the time series
      to the file (``SDK_DATA_CALLS``: the record batches, one per send, and the final flush
      and close, which wait for the SDK's encoder thread), from the first control step on (the
      file sink and the static scene are opened in a thread beside the first steps,
      ``sil.run.outputs``; their ``save`` and static ``log`` calls are not in the floor).
      ``rerun_sdk_by_call_ms`` lists every SDK call's time; the blueprint and the static
      ``log`` calls are choices of content and are not in the floor.

    ``keep``, if given, receives the ``timers`` of :func:`sil.run.loop.run` of each of the 3 runs;
    ``between`` is called after each run (tools/bench_ratios.py measures the bare twin there).

    Their sum leaves out all of the project's own work (the per-step row copy, building the
    columns and the batches, the metrics, the JSON), so it is a lower bound of the logging time
    for these outputs. ``metrics_read_ms`` (reading back the columns ``summarize`` needs,
    ``sil.run.metrics._needed``) is reported beside it, not in the sum: a design that computed the
    metrics from the chunks in memory would not pay it.
    """
    import functools
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq
    import rerun as rr

    loop, metrics, tables, recorder, load_scenario, _ = layout()

    def med(f) -> float:
        xs = []
        for _ in range(reps):
            t0 = time.perf_counter()
            f()
            xs.append(time.perf_counter() - t0)
        return 1e3 * statistics.median(xs)

    _once(0.2, True)
    Recorder = recorder.Recorder

    spent = {name: 0.0 for name in SDK_CALLS}
    started = []  # non-empty from the first control step on
    undo = []
    append = Recorder.append

    def first_append(*a, **kw):
        started.append(True)
        Recorder.append = append
        return append(*a, **kw)

    Recorder.append = first_append
    for name in SDK_CALLS:
        f = getattr(rr.RecordingStream, name)

        def timed(*a, _f=f, _name=name, **kw):
            t0 = time.perf_counter()
            try:
                return _f(*a, **kw)
            finally:
                if started:
                    spent[_name] += time.perf_counter() - t0

        setattr(rr.RecordingStream, name, functools.wraps(f)(timed))
        undo.append((name, f))
    sc = load_scenario(SCENARIO, variant="optimal", sets=[f"sim.duration_s={duration_s}"])
    runs = []  # (timers, seconds in each SDK call) of each of 3 runs
    with tempfile.TemporaryDirectory() as d:
        try:
            for k in range(3):
                timers: dict[str, float] = {}
                started.clear()
                spent.update(dict.fromkeys(spent, 0.0))
                Recorder.append = first_append
                fresh_run()
                res = loop.run(sc, os.path.join(d, f"run{k}"), recording=True, progress=False, timers=timers)
                if res.status != "ok":
                    raise RuntimeError(f"benchmark run ended {res.status}: {res.reason}")
                runs.append((timers, dict(spent)))
                if keep is not None:
                    keep.append(timers)
                if between is not None:
                    between()
        finally:
            Recorder.append = append
            for name, f in undo:
                setattr(rr.RecordingStream, name, f)
        path = os.path.join(d, "run0", "timeseries.parquet")
        table = pq.read_table(path)
        chunk = max(1, int(round(loop.FLUSH_S * sc.spec.sim.control_rate_hz)))
        parts = [table.slice(a, chunk) for a in range(0, table.num_rows, chunk)]

        def write_parts() -> None:
            with pa.ipc.new_stream(io.BytesIO(), table.schema) as w:
                for part in parts:
                    w.write_table(part)

        needed = metrics._needed(table.column_names)
        fl = {"parquet_write": med(lambda: pq.write_table(table, io.BytesIO(), **tables._PARQUET)),
              "part_files": med(write_parts),
              "rerun_data": 1e3 * statistics.median(sum(sdk[name] for name in SDK_DATA_CALLS) for _, sdk in runs)}
        by_call = {name: round(1e3 * statistics.median(sdk[name] for _, sdk in runs), 1) for name in SDK_CALLS}
        read_ms = med(lambda: pq.read_table(path, columns=needed, use_threads=False))
    logging_ms = 1e3 * statistics.median(t["logging"] + t["writing"] for t, _ in runs)
    rest_ms = 1e3 * statistics.median(t["wall"] - t["logging"] for t, _ in runs)
    return {"sil_logging_floors_ms": {k: round(v, 1) for k, v in fl.items()},
            "floor_sum_ms": round(sum(fl.values()), 1), "metrics_read_ms": round(read_ms, 1),
            "rerun_sdk_by_call_ms": {k: v for k, v in by_call.items() if v},
            "budget_ms": round(0.05 / 0.95 * rest_ms, 1),
            "rest_of_loop_ms": round(rest_ms, 1), "logging_ms": round(logging_ms, 1),
            "sil_logging_fraction": round(logging_ms / (rest_ms + logging_ms), 3),
            "columns": table.num_columns, "rows": table.num_rows, "duration_s": duration_s}


if __name__ == "__main__":
    if "--breakdown" in sys.argv:
        result = breakdown()
    elif "--floors" in sys.argv:
        result = floors()
    elif "--rss-only" in sys.argv:
        result = rss()
    else:
        result = run(quick="--quick" in sys.argv)
    print(json.dumps(result, indent=2, sort_keys=True))
