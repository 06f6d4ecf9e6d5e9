"""tools/compare_runs.py, the bit-for-bit check of a refactor: it finds a one-ulp change, a sign
of zero, a renamed or missing column, a changed summary entry; NaN equals NaN; --rtol accepts
only what it says."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import compare_runs  # noqa: E402

X = np.array([0.0, 1.0, -2.5, np.nan, 1e-300, 3.0])


def _run(folder, x=X, summary=None, extra=None, text=("a", "b", "c", "d", "e", "f")):
    folder.mkdir(parents=True)
    cols = {"t": np.arange(6) * 0.01, "ctrl.x": x, "mode": list(text), "n": np.arange(6, dtype=np.int64)}
    cols.update(extra or {})
    pq.write_table(pa.table(cols), folder / "timeseries.parquet")
    doc = {"status": "ok", "sim": {"wall_s": 1.23, "realtime_factor": 9.0}, "tracking": {"e_max_m": 0.1},
           "traction": {"slip_events": [{"t_start_s": 0.5}]}}
    doc.update(summary or {})
    (folder / "summary.json").write_text(json.dumps(doc))
    return folder


def _main(capsys, *argv):
    code = compare_runs.main([str(a) for a in argv])
    return code, capsys.readouterr()


def test_identical_runs_and_wall_clock_left_out(tmp_path, capsys):
    a = _run(tmp_path / "a")
    b = _run(tmp_path / "b", summary={"sim": {"wall_s": 7.0, "realtime_factor": 1.0}})
    code, out = _main(capsys, a, b)
    assert code == 0 and "identical (bit for bit)" in out.out


def test_one_ulp_and_the_sign_of_zero_differ(tmp_path, capsys):
    a = _run(tmp_path / "a")
    y = X.copy()
    y[2] = np.nextafter(y[2], 0.0)  # one ulp
    y[0] = -0.0
    code, out = _main(capsys, a, _run(tmp_path / "b", x=y))
    assert code == 1
    line = next(ln for ln in out.out.splitlines() if "ctrl.x" in ln)
    assert "(2 of 6 entries)" in line
    # the same one-ulp change is accepted by a tolerance that covers it, the -0.0 too (|d| = 0)
    assert compare_runs.num_diff(X, y, rtol=1e-15)[2] == 0
    assert compare_runs.num_diff(X, y, rtol=1e-17)[2] == 1


def test_nan_equals_nan_but_not_a_number():
    y = X.copy()
    y[3] = 4.0
    assert compare_runs.num_diff(X, X.copy())[2] == 0
    dab, _, bad = compare_runs.num_diff(X, y)
    assert bad == 1 and dab == np.inf


def test_columns_summary_text_and_types(tmp_path, capsys):
    a = _run(tmp_path / "a", extra={"ctrl.q.theta": X})
    b = _run(tmp_path / "b", extra={"ctrl.q.psi_s": X}, summary={"tracking": {"e_max_m": 0.2}},
             text=("a", "b", "c", "d", "e", "g"))
    code, out = _main(capsys, a, b)
    assert code == 1
    for needle in ("ctrl.q.theta: only in A", "ctrl.q.psi_s: only in B", "summary.tracking.e_max_m",
                   "timeseries.mode: 1 of 6 entries differ"):
        assert needle in out.out, out.out
    b2 = _run(tmp_path / "b2", extra={"ctrl.q.psi_s": X})
    code, out = _main(capsys, a, b2, "--rename", "ctrl.q.theta=ctrl.q.psi_s")
    assert code == 0, out.out
    b3 = _run(tmp_path / "b3", extra={"ctrl.q.theta": X.astype(np.float32)})  # same values but X[4] (underflow)
    code, out = _main(capsys, a, b3)
    assert code == 1 and "type double vs float" in out.out and "(1 of 6 entries)" in out.out


def test_folders_of_runs_and_bad_input(tmp_path, capsys):
    _run(tmp_path / "A" / "r1")
    _run(tmp_path / "A" / "r2")
    _run(tmp_path / "B" / "r1")
    code, out = _main(capsys, tmp_path / "A", tmp_path / "B")
    assert code == 1 and "r2: a run folder only in A" in out.out and "r1: identical" in out.out
    assert _main(capsys, tmp_path / "A", tmp_path / "nowhere")[0] == 2
    (tmp_path / "B" / "r2").mkdir()
    (tmp_path / "B" / "r2" / "summary.json").write_text("{}")
    code, out = _main(capsys, tmp_path / "A", tmp_path / "B")
    assert code == 2 and "timeseries.parquet: missing" in out.err
    assert _main(capsys, tmp_path / "A" / "r1", tmp_path / "B" / "r1", "--rename", "nothing")[0] == 2
