"""tools/bench_sil.py --floors measures what it says and leaves the code it times as it was."""

from __future__ import annotations

import os
import sys

import rerun as rr

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))

import bench_sil  # noqa: E402
from sil.data.recorder import Recorder  # noqa: E402


def test_floors_of_a_short_run_are_positive_and_the_timers_are_removed():
    sdk = {name: getattr(rr.RecordingStream, name) for name in bench_sil.SDK_CALLS}
    append = Recorder.append
    out = bench_sil.floors(duration_s=1.0, reps=1)
    assert {getattr(rr.RecordingStream, name) for name in sdk} == set(sdk.values())
    assert Recorder.append is append
    fl = out["sil_logging_floors_ms"]
    assert set(fl) == {"parquet_write", "part_files", "rerun_data"}
    assert all(v > 0 for v in fl.values())
    by_call = out["rerun_sdk_by_call_ms"]
    assert set(bench_sil.SDK_DATA_CALLS) <= set(by_call) <= set(bench_sil.SDK_CALLS)
    # (``save`` may be timed: the file sink opens in a thread beside the first control steps,
    # sil.run.outputs; it is not one of SDK_DATA_CALLS, so not in the floor)
    assert abs(out["floor_sum_ms"] - sum(fl.values())) < 0.2  # each entry rounded to 0.1 ms
    assert out["rows"] == 101 and out["columns"] > 250  # 1 s at 100 Hz: 101 rows
    # the budget is 5/95 of the rest of the loop
    assert abs(out["budget_ms"] - 0.05 / 0.95 * out["rest_of_loop_ms"]) < 0.1


def test_the_ratios_are_the_quotients_of_their_inputs():
    import numpy as np

    import bench_ratios

    r = bench_ratios.sil_ratios(quick=True, duration_s=2.5)  # one chunk (2 s) handed to the writer in the loop
    sob = r["sil_over_bare"]
    i = sob["inputs"]
    want = np.median([x / np.median(i["bare_realtime_factor"]) for x in i["sil_realtime_factor"]])
    assert abs(sob["median"] - want) < 0.01 * want + 1e-3  # inputs rounded to 0.01 / 0.1
    assert len(i["bare_realtime_factor"]) == len(i["sil_realtime_factor"]) + 1 == 4  # before the runs, after each
    lf = r["per_step_logging_fraction"]["inputs"]
    frac = np.median(np.array(lf["logging_s"]) / np.array(lf["loop_wall_s"]))
    assert abs(r["per_step_logging_fraction"]["median"] - frac) < 0.01 * frac + 1e-3
    assert all(f <= g for f, g in zip(lf["flush_s"], lf["logging_s"]))  # the flushes are part of the logging
    # the writer's threads did work during the loop (the recording's opening and the first chunk),
    # and the fraction beside the ratio adds exactly that CPU to the loop thread's logging
    assert all(c > 0 for c in lf["writer_thread_cpu_s"])
    with_w = np.median((np.array(lf["logging_s"]) + lf["writer_thread_cpu_s"]) / np.array(lf["loop_wall_s"]))
    assert abs(lf["with_writer_thread"]["median"] - with_w) < 0.01 * with_w + 1e-3
    assert lf["with_writer_thread"]["median"] > r["per_step_logging_fraction"]["median"]
    c = r["close_over_floor"]
    assert abs(c["median"] - np.median(c["inputs"]["close_ms"]) / c["inputs"]["floor_sum_ms"]) < 0.01 * c["median"] + 1e-3
    for name, v in r.items():
        op, aim = bench_ratios.AIMS[name]
        assert v["met"] == (v["median"] >= aim if op == ">=" else v["median"] <= aim)


def test_the_budget_splits_the_whole_control_step():
    """``tools/bench_ratios.py --budget``: the loop's parts and the close add up to the SIL's step
    (the ``rest`` is the wall the timers leave), the replayed hold and sensors are part of the
    loop's physics, and the two ratios are the quotients they name."""
    import bench_ratios

    b = bench_ratios.budget(duration_s=1.0, reps=1)
    s = b["sil_us"]
    parts = s["physics"] + s["truth"] + s["controller"] + s["logging"] + s["rest"] + s["close"]
    assert abs(parts - s["total"]) < 0.5, b  # each rounded to 0.1 µs
    assert min(s.values()) > 0 and b["physics_per_control"] == 5, b
    assert b["twin_us"]["hold"] > 0 and b["twin_us"]["sensors"] > 0 and b["bare_us"]["parked"] > 0, b
    assert abs(b["sil_over_bare"] - b["bare_us"]["parked"] / s["total"]) < 2e-3, b
    assert abs(b["bound_sil_over_bare"] - b["bare_us"]["parked"] / b["twin_us"]["hold"]) < 5e-3 * b["bound_sil_over_bare"], b
    # the close by parts: they add up to it, the merge inside the data's part, the blueprint inside
    # the recording's, each part run (the close of a recorded run does all of them)
    c = b["close_ms"]
    assert abs(c["data"] + c["metrics"] + c["recording"] + c["files"] - c["all"]) < 0.3, b
    assert 0 < c["merge"] < c["data"] and 0 < c["blueprint"] < c["recording"] and c["metrics"] > 0 and c["files"] > 0, b
    assert abs(c["all"] - 1e-3 * s["close"] * (1.0 / 0.01 + 1)) < 0.05 * c["all"], b  # the same close, per run
    assert b["close_bound_over_floor"] == round((b["close_floor_ms"] + c["metrics"] + c["blueprint"] + c["files"])
                                                / b["close_floor_ms"], 2), b
