"""Run folders: streamed files equal the in-memory columns, earlier runs are never overwritten or
mixed, symlinks are not followed, nothing is written outside the output folder, one process
per folder, and the reader works on complete and on killed folders."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402
from sil.safety import rundir  # noqa: E402
from sil.run.loop import run, run_pair_dir  # noqa: E402
from sil.run.metrics import EXCLUDED_FROM_DETERMINISM  # noqa: E402
from sil.data.tables import read_timeseries, timeseries_rows  # noqa: E402
from sil.view.recording import write_rrd  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = {"name": "folder-test", "plant": "mujoco",
        "sim": {"duration_s": 1.3, "dt_s": 0.002, "control_rate_hz": 100.0, "seed": 3},
        "sensing": {"noise": {"base_vel_mps": 0.002}},
        "output": {"recording": True, "decimation": 3}}


def scenario(**patch):
    return resolve(deep_merge(BASE, patch))


def _run(sc, out, **kw):
    return run(sc, out, plant=LinePlant(sc.params, sc.spec.sim.dt_s), controller=RampController(sc.params, jerk=0.5),
               progress=False, **kw)


def _strip(summary):
    s = json.loads(json.dumps(summary))
    for a, b in EXCLUDED_FROM_DETERMINISM:
        s[a].pop(b)
    return s


def _same(a, b):
    assert list(a) == list(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.dtype == object:
            assert list(x) == list(y), k
        else:
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), k  # bit-identical, NaN included


def _entities(path):
    """{entity: sorted rows} of a recording (the row ids, which are random, left out)."""
    from rerun.chunk import RrdReader
    import pyarrow as pa

    out: dict[str, list[str]] = {}
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/__properties":
            continue
        t = pa.Table.from_batches([ch.to_record_batch()])
        t = t.drop_columns([n for n in t.schema.names if n.startswith("rerun.controls")])
        out.setdefault(ch.entity_path, []).extend(repr(r) for r in t.to_pylist())
    return {k: sorted(v) for k, v in out.items()}


@pytest.mark.parametrize("flush_s", [0.05, 0.37, 2.0])
def test_streamed_files_equal_the_in_memory_columns(tmp_path, flush_s):
    """Chunks of 5 and 37 rows (not aligned with the decimation of 3) and one whole chunk give the
    columns, the summary and the recording of a run held in memory, bit for bit."""
    sc = scenario()
    mem = _run(sc, None)
    res = _run(sc, str(tmp_path / "r"), flush_s=flush_s)
    disk = read_timeseries(str(tmp_path / "r"))
    _same(mem.columns, disk)
    assert _strip(mem.summary) == _strip(json.loads((tmp_path / "r" / "summary.json").read_text()))
    assert res.summary["status"] == "ok" and len(disk["t"]) == sc.spec.sim.control_steps + 1
    write_rrd(str(tmp_path / "mem.rrd"), sc, [(None, mem.columns)])
    assert _entities(str(tmp_path / "mem.rrd")) == _entities(str(tmp_path / "r" / "recording.rrd"))
    assert sorted(os.listdir(tmp_path / "r")) == ["manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]


@pytest.mark.parametrize("flush_s, sizes", [(0.65, [65, 66]), (0.5, [50, 50, 31]), (0.05, [5] * 25 + [6])])
def test_a_chunk_full_at_the_last_step_but_one_takes_the_last_row(tmp_path, monkeypatch, flush_s, sizes):
    """1.3 s at 100 Hz is 131 rows: in chunks of 65 the last row joins the second chunk (66 rows), not
    a part file and a recording send of its own at the close; chunks that do not end there are as
    they were. The files are those of the run held in memory (the test above, chunks of 5)."""
    from sil.data.recorder import Chunk
    from sil.run.outputs import RunWriter

    seen = []
    write = RunWriter.write

    def spy(self, cols, **kw):
        seen.append(cols.n if isinstance(cols, Chunk) else len(cols["t"]))
        return write(self, cols, **kw)

    monkeypatch.setattr(RunWriter, "write", spy)
    sc = scenario()
    res = _run(sc, str(tmp_path / "r"), flush_s=flush_s)
    assert seen == sizes and sum(seen) == sc.spec.sim.control_steps + 1
    assert res.summary["status"] == "ok" and len(read_timeseries(str(tmp_path / "r"))["t"]) == sum(sizes)


def test_an_earlier_run_is_refused_and_kept(tmp_path):
    sc = scenario()
    out = str(tmp_path / "r")
    _run(sc, out)
    before = {n: (tmp_path / "r" / n).read_bytes() for n in os.listdir(out)}
    with pytest.raises(rundir.RunFolderError, match="earlier run.*--force"):
        _run(scenario(sim={"duration_s": 0.5}), out, recording=False)
    assert {n: (tmp_path / "r" / n).read_bytes() for n in os.listdir(out)} == before


def test_force_removes_the_old_files_first_and_leaves_foreign_ones(tmp_path):
    sc = scenario()
    out = tmp_path / "r"
    _run(sc, str(out))
    (out / "notes.txt").write_text("mine")
    (out / "comparison.md").write_text("# an old comparison")
    res = _run(scenario(sim={"duration_s": 0.5}), str(out), recording=False, force=True)
    assert res.status == "ok"
    assert sorted(os.listdir(out)) == ["manifest.json", "notes.txt", "summary.json", "timeseries.parquet"]
    assert len(read_timeseries(str(out))["t"]) == 51  # the new run's rows only
    assert json.loads((out / "manifest.json").read_text())["resolved"]["sim"]["duration_s"] == 0.5


def test_a_file_or_an_unusable_path_is_refused_before_the_run(tmp_path):
    (tmp_path / "f").write_text("x")
    sc = scenario()
    for bad in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(rundir.RunFolderError):
            _run(sc, str(bad))
    assert (tmp_path / "f").read_text() == "x"


@pytest.mark.parametrize("name", ["summary.json", "manifest.json", "timeseries.parquet", "recording.rrd",
                                  "timeseries.parts", "MUJOCO_LOG.TXT"])
def test_planted_symlinks_are_not_followed(tmp_path, name):
    target_dir = tmp_path / "elsewhere"
    target_dir.mkdir()
    target = target_dir / "precious"
    target.write_text("keep me")
    out = tmp_path / "r"
    out.mkdir()
    os.symlink(target_dir if name == "timeseries.parts" else target, out / name)
    with pytest.raises(rundir.RunFolderError):  # a folder holding one of our names is an earlier run
        _run(scenario(), str(out))
    res = _run(scenario(), str(out), force=True)
    assert res.status == "ok"
    assert target.read_text() == "keep me" and os.listdir(target_dir) == ["precious"]
    assert not any(os.path.islink(out / n) for n in os.listdir(out))


def test_the_temporary_name_is_not_followed_either(tmp_path):
    target = tmp_path / "precious"
    target.write_text("keep me")
    os.symlink(target, rundir.tmp_name(str(tmp_path / "x.json")))
    rundir.write_atomic(str(tmp_path / "x.json"), b"{}\n")
    assert target.read_text() == "keep me" and (tmp_path / "x.json").read_text() == "{}\n"


def test_a_folder_held_by_another_process_is_refused(tmp_path):
    """The lock is an flock held by the claim: a second process (here a child) is refused."""
    out = str(tmp_path / "r")
    held = rundir.claim(out)
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from sil.safety import rundir\n"
            "try:\n    rundir.claim(sys.argv[2])\nexcept rundir.RunFolderError as e:\n    print(e); sys.exit(2)\n")
    res = subprocess.run([sys.executable, "-c", code, ROOT, out], capture_output=True, text=True, timeout=120)
    held.release()
    assert res.returncode == 2 and "another rovertrac process" in res.stdout
    res = subprocess.run([sys.executable, "-c", code, ROOT, out], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0  # released: the folder can be claimed again


@pytest.mark.parametrize("name", ["..", ".", "../../E", "/abs/path", "a/b", "x\x00y", "tab\there"])
def test_names_that_are_not_one_component_are_refused(tmp_path, name):
    with pytest.raises(rundir.RunFolderError):
        run_pair_dir(str(tmp_path), name)
    with pytest.raises(rundir.RunFolderError):
        rundir.component(name)
    assert os.listdir(tmp_path) == []
    assert rundir.component("optimal") == "optimal" and run_pair_dir(str(tmp_path), None).endswith("base")


def test_nothing_is_written_outside_the_output_folder(tmp_path):
    """A CLI run (ideal plant) started in an empty working folder writes only into --out."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    scen = os.path.join(ROOT, "scenarios", "thesis-ch4-figure8.yaml")
    res = subprocess.run([sys.executable, "-m", "sil.cli", "run", scen, "--out", str(cwd / "out"), "--quiet",
                          "--set", "sim.duration_s=0.6"], cwd=cwd, env={**os.environ, "PYTHONPATH": ROOT},
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert os.listdir(cwd) == ["out"]
    assert sorted(os.listdir(cwd / "out")) == ["figures", "manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]


def test_mujoco_log_goes_into_the_run_folder(tmp_path, monkeypatch):
    import mujoco

    monkeypatch.chdir(tmp_path)
    (tmp_path / "run").mkdir()
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>")
    d = mujoco.MjData(m)
    d.qvel[0] = 1e300  # unstable: MuJoCo warns and logs
    with rundir.mujoco_log_into(str(tmp_path / "run")):
        mujoco.mj_step(m, d)
    assert os.listdir(tmp_path) == ["run"]
    assert "unstable" in (tmp_path / "run" / "MUJOCO_LOG.TXT").read_text()


def test_reader_on_a_killed_folder_keeps_every_complete_batch(tmp_path):
    """A part file cut in the middle of a batch (as a kill leaves it) reads back up to the last
    complete batch; timeseries_rows says how much."""
    from sil.data.tables import PartWriter

    pw = PartWriter(str(tmp_path / "timeseries.parts"))
    for k in range(5):
        pw.write({"t": np.arange(10.0) + 10 * k, "x": np.full(10, float(k)), "mode": np.array(["a"] * 10, dtype=object)})
    pw.write({"t": np.arange(10.0) + 50, "x": np.zeros(10), "mode": np.array(["b"] * 10, dtype=object),
              "new": np.ones(10)})  # a new column: the next part file
    pw.close()
    first = sorted(os.listdir(tmp_path / "timeseries.parts"))[0]
    p = tmp_path / "timeseries.parts" / first
    data = p.read_bytes()
    p.write_bytes(data[:-60])  # the last batch of the first part cut short
    cols = read_timeseries(str(tmp_path))
    np.testing.assert_array_equal(cols["t"], np.concatenate([np.arange(40.0), np.arange(50.0, 60.0)]))
    assert np.isnan(cols["new"][:40]).all() and (cols["new"][40:] == 1).all()
    assert list(cols["mode"][-1:]) == ["b"]
    assert timeseries_rows(str(tmp_path)) == (50, 59.0)


def test_signal_during_the_final_writes_completes_the_files(tmp_path, monkeypatch):
    """A SIGTERM while the outputs are merged is held: the files are completed, the run is
    marked interrupted and remembers the signal (exit code 143 in the CLI)."""
    import sil.run.outputs as outputs

    real = outputs.merge_parts

    def merge_with_signal(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*a, **k)

    monkeypatch.setattr(outputs, "merge_parts", merge_with_signal)
    res = _run(scenario(), str(tmp_path / "r"))
    assert res.status == "interrupted" and res.signum == signal.SIGTERM and "SIGTERM" in res.reason
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["sim"]["steps"] == len(read_timeseries(str(tmp_path / "r"))["t"]) == 131
    assert sorted(os.listdir(tmp_path / "r")) == ["manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]


class SignallingController(RampController):
    def __init__(self, params, signum, at_s):
        super().__init__(params, jerk=0.5)
        self.signum, self.at_s = signum, at_s

    def step(self, state, meas):
        if meas.t >= self.at_s and self.signum is not None:
            s, self.signum = self.signum, None
            os.kill(os.getpid(), s)
        return super().step(state, meas)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_each_signal_mid_run_ends_it_like_ctrl_c(tmp_path, signum):
    sc = scenario()
    res = run(sc, str(tmp_path / "r"), plant=LinePlant(sc.params, sc.spec.sim.dt_s),
              controller=SignallingController(sc.params, signum, 0.5), progress=False, flush_s=0.2)
    assert res.status == "interrupted" and res.signum == signum
    assert signal.Signals(signum).name in res.reason
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    cols = read_timeseries(str(tmp_path / "r"))
    assert s["status"] == "interrupted" and s["sim"]["steps"] == len(cols["t"]) and cols["t"][-1] == pytest.approx(0.49)
    assert json.loads((tmp_path / "r" / "manifest.json").read_text())["status"] == "interrupted"
    assert signal.getsignal(signal.SIGTERM) is not None  # the handlers come back after the run


def test_an_error_of_the_writer_thread_ends_the_run_with_it(tmp_path, monkeypatch):
    """The chunks are written on a writer thread (sil.run.outputs.RunWriter): a failing write there
    (here the third part write, as a full disk would) is raised in the caller, not lost."""
    from sil.data import tables

    calls = []
    write = tables.PartWriter.write

    def failing(self, cols):
        calls.append(len(cols["t"]))
        if len(calls) == 3:
            raise OSError("no space left on device (test)")
        return write(self, cols)

    monkeypatch.setattr(tables.PartWriter, "write", failing)
    with pytest.raises(OSError, match="no space left on device"):
        _run(scenario(), str(tmp_path / "r"), flush_s=0.2)
    assert len(calls) >= 3


def test_the_manifest_names_the_checkouts_git_revision():
    """The manifest's ``git`` is this checkout's HEAD (it read null after ``sil/`` was regrouped,
    because the root was taken one folder too low)."""
    import os
    import subprocess

    from sil.safety import rundir

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    assert rundir._ROOT == root
    if not os.path.exists(os.path.join(root, ".git")):
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert rundir._git_revision()["revision"] == head
