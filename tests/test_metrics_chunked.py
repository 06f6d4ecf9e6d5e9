"""The chunked metrics pass (sil.run.metrics.summarize) against the whole-run computation it replaced
(tests/metrics_reference.py, every column at once).

Maxima, minima, counts, event times, the slip time's rows and the acceleration before the first
slip (the same gradient and moving average, read with a halo of neighbouring rows) must be the
same; the RMS, mean and bias figures are sums accumulated chunk by chunk instead of one numpy
pairwise sum over the run, so they may differ in the last bits: tolerance 1e-12 relative (a
sum of N terms in another order differs by at most ~N·eps relative in the worst case, ~1e-16
·sqrt(N) typically; 1e-12 leaves room for N ~ 1e4 and fails on any real change)."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import metrics_reference as ref  # noqa: E402
from sil_fakes import LinePlant, RampController  # noqa: E402
  # noqa: E402
from sil.run import metrics  # noqa: E402
from sil.run.loop import run  # noqa: E402
from sil.data.tables import Timeseries  # noqa: E402
from sil.scenario import resolve  # noqa: E402

REL = 1e-12
BASE = {"name": "metrics-chunks", "plant": "mujoco", "rover": {"set": "thesis-ch5"},
        "sim": {"duration_s": 14.0, "dt_s": 0.002, "control_rate_hz": 100.0},
        "output": {"recording": False, "slip_threshold_mps": 0.02, "slip_min_duration_s": 0.05}}
SUMS = ("rms", "rmse", "bias", "rel_rmse", "rms_true", "slip_time", "skill")  # accumulated: round-off allowed


def _compare(a, b, path="", worst=None):
    """Assert a == b (floats of accumulated sums within REL); returns the largest relative difference seen."""
    worst = [0.0] if worst is None else worst
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            _compare(a[k], b[k], f"{path}.{k}", worst)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _compare(x, y, f"{path}[{i}]", worst)
    elif isinstance(a, float) and isinstance(b, float) and any(s in path.rsplit(".", 1)[-1] for s in SUMS):
        if a != b:
            rel = abs(a - b) / max(abs(a), abs(b))
            worst[0] = max(worst[0], rel)
            assert rel <= REL, f"{path}: {a!r} vs {b!r} (relative {rel:.3g})"
    else:
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), f"{path}: {a!r} vs {b!r}"
        assert type(a) is type(b) or {type(a), type(b)} <= {int, float}, f"{path}: {type(a)} vs {type(b)}"
    return worst[0]


@pytest.fixture(scope="module")
def ramp_run(tmp_path_factory):
    """The breakaway ramp of test_metrics (every wheel slips; 1401 rows), into a run folder."""
    sc = resolve(BASE)
    plant = LinePlant(sc.params, sc.spec.sim.dt_s)
    ctrl = RampController(sc.params, jerk=0.1, n_static=plant.N.copy())
    out = str(tmp_path_factory.mktemp("m") / "run")
    res = run(sc, out, plant=plant, controller=ctrl, progress=False)
    assert res.summary["traction"]["slip_events"]
    return sc, out


@pytest.mark.parametrize("rows", [11, 37, 500, metrics.CHUNK_ROWS])
def test_chunked_summary_equals_the_whole_run(ramp_run, rows):
    sc, out = ramp_run
    ts = Timeseries(out)
    whole = {k: ts[k] for k in ts}  # every column in memory, as the reference read them
    want = ref.summarize(sc, whole, status="ok", reason="", wall_s=1.0)
    got_file = metrics.summarize(sc, ts, status="ok", reason="", wall_s=1.0, chunk_rows=rows)  # Parquet batches
    got_mem = metrics.summarize(sc, whole, status="ok", reason="", wall_s=1.0, chunk_rows=rows)  # array slices
    worst = _compare(want, got_file)
    _compare(want, got_mem)
    assert worst < REL
    assert got_file["traction"]["max_accel_before_slip_mps2"] == want["traction"]["max_accel_before_slip_mps2"]


def _case1_ideal(tmp_path, duration_s):
    """(scenario, RunResult, Timeseries) of thesis case 1, optimum, on the ideal plant, into a folder."""
    from sil.scenario import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sc = load_scenario(os.path.join(root, "scenarios", "thesis-ch5-case1.yaml"), variant="optimal",
                       sets=["plant=ideal", f"sim.duration_s={duration_s}", "output.recording=false"])
    res = run(sc, str(tmp_path / "run"), progress=False)
    return sc, res, Timeseries(res.out_dir)


def test_chunked_summary_of_the_ideal_plant_with_the_real_controller(tmp_path):
    """Case 1 on the ideal plant for 4 s with the optimal allocator (the utilisation slip rule,
    the null-space residual rows, the allocator modes, n̂ as the normal source); ~1 s."""
    sc, res, ts = _case1_ideal(tmp_path, 4.0)
    whole = {k: ts[k] for k in ts}
    want = ref.summarize(sc, whole, status=res.status, reason=res.reason, wall_s=res.summary["sim"]["wall_s"])
    for rows in (7, 64, 1000):
        _compare(want, metrics.summarize(sc, ts, status=res.status, reason=res.reason,
                                         wall_s=res.summary["sim"]["wall_s"], chunk_rows=rows))
    assert want["distribution"]["residual_rows"] > 0 and want["distribution"].get("mode_fraction")


def test_empty_and_tiny_runs_match():
    sc = resolve(BASE)
    for n in (0, 1, 2, 3, 5):
        cols = {"t": np.arange(n) * 0.01, "meas.yaw": np.zeros(n), "meas.base_vel.x": np.linspace(0, 1, n),
                "meas.base_vel.y": np.zeros(n)}
        want = ref.summarize(sc, cols, status="ok", reason="", wall_s=1.0)
        for rows in (1, 3, 100):
            _compare(want, metrics.summarize(sc, cols, status="ok", reason="", wall_s=1.0, chunk_rows=rows))


def test_a_folder_from_before_the_psi_s_rename_gives_the_same_residual(tmp_path):
    """Run folders written before ``ctrl.q.psi_s`` had its name call it ``ctrl.q.theta``
    (metrics.OLD_COLUMN); re-summarising one (``rovertrac summarize`` of a killed run) still checks
    the null-space residual on the same rows, with the same result."""
    sc, res, ts = _case1_ideal(tmp_path, 2.0)
    new = {k: ts[k] for k in ts}
    old = {("ctrl.q.theta" if k == "ctrl.q.psi_s" else k): v for k, v in new.items()}
    assert "ctrl.q.psi_s" in new and "ctrl.q.psi_s" not in old
    kw = dict(status=res.status, reason=res.reason, wall_s=1.0)
    want = metrics.summarize(sc, new, **kw)["distribution"]
    assert want["residual_rows"] > 0 and want["nullspace_residual_max"] is not None
    assert metrics.summarize(sc, old, **kw)["distribution"] == want


def test_a_file_of_one_row_group_is_read_once_and_of_several_at_each_pass(ramp_run, tmp_path, monkeypatch):
    """The metrics' two passes read a file of one row group once (the second pass takes the first's
    chunks, the same arrays) and a file of several row groups at each pass; the summary is the same."""
    import pyarrow.parquet as pq

    sc, out = ramp_run
    ts = Timeseries(out)
    assert ts._file.num_row_groups == 1
    reads, asked = [], []
    real = pq.ParquetFile.read_row_group

    def counted(self, g, **kw):
        reads.append(g)
        asked.append(list(kw["columns"]))
        return real(self, g, **kw)

    monkeypatch.setattr(pq.ParquetFile, "read_row_group", counted)
    src = metrics._Source(ts, 500)
    first, second = list(src), list(src)
    # a row group is read in reads of a few columns each (pyarrow's decoding buffers stay small),
    # which together ask for every needed column once
    assert all(len(c) <= metrics._READ_COLUMNS for c in asked) and sorted(sum(asked, [])) == sorted(src.names)
    assert _groups(reads) == [0] and len(first) == 3 and all(a is b for a, b in zip(first, second))
    one = metrics.summarize(sc, ts, status="ok", reason="", wall_s=1.0, chunk_rows=500)
    split = tmp_path / "split"  # the same rows in row groups of 500
    split.mkdir()
    pq.write_table(pq.read_table(ts.path), str(split / "timeseries.parquet"), row_group_size=500)
    reads.clear()
    several = metrics.summarize(sc, Timeseries(str(split)), status="ok", reason="", wall_s=1.0, chunk_rows=500)
    assert _groups(reads) == [0, 1, 2, 0, 1, 2]
    assert several == one


def _groups(reads: list[int]) -> list[int]:
    """The row groups in the order read, each run of reads of one group counted once."""
    return [g for i, g in enumerate(reads) if i == 0 or reads[i - 1] != g]
