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
    assert "save" not in by_call  # the file sink opens before the first control step
    assert abs(out["floor_sum_ms"] - sum(fl.values())) < 0.2  # each entry rounded to 0.1 ms
    assert out["rows"] == 101 and out["columns"] > 250  # 1 s at 100 Hz: 101 rows
    # the budget is 5/95 of the rest of the loop
    assert abs(out["budget_ms"] - 0.05 / 0.95 * out["rest_of_loop_ms"]) < 0.1
