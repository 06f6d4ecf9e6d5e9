"""The ``rovertrac`` command line: exit codes, one-line errors, outputs; shipped scenarios run."""

from __future__ import annotations

import glob
import json
import os
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import fake_scenario  # noqa: E402
  # noqa: E402
from sil import cli  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml")))

GOOD = fake_scenario("cli-test", "{duration_s: 1.0, dt_s: 0.002, control_rate_hz: 100.0}",
                     {"slow": "{sim: {duration_s: 0.5}}", "fast": "{}"})

BROKEN = {
    "unknown-key": ("sim: {duration_s: 1.0, speed: 3}\n", "sim.speed: unknown key"),
    "wrong-type": ("sim: {duration_s: ten}\n", "sim.duration_s: expected a number, got 'ten'"),
    "negative-mass": ("rover: {set: thesis-ch5, inertia: {mr: -600}}\n", "rover.inertia.mr: must be a finite number > 0"),
    "backward-speed": ("trajectory:\n  speed_segments:\n    - {kind: const_accel, duration_s: 2.0, accel_mps2: -0.5}\n",
                       "trajectory.speed_segments[0]: the forward speed becomes negative"),
    "unknown-controller": ("controller: {tracking: foo}\n",
                           "controller.tracking: unknown controller 'foo' (expected pid, opid, ors)"),
}


def _cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "sil.cli", *args], capture_output=True, text=True, cwd=cwd or ROOT,
                          env=env, timeout=600)


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_scenarios_exit_2_with_one_line(tmp_path, case, capsys):
    """In this process (``cli.main``, what the console script calls; an exception would fail the
    test): the CLI process itself, exit code and stderr, is checked on 13 hostile inputs by
    tests/test_hostile_inputs.py::test_cli_contract."""
    body, expect = BROKEN[case]
    p = tmp_path / f"{case}.yaml"
    p.write_text("name: broken\nplant: ideal\n" + body)
    for cmd in (["validate"], ["run", "--out", str(tmp_path / "out")]):
        code = cli.main([*cmd, str(p)])
        err = capsys.readouterr().err
        assert code == 2, (cmd, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(expect), lines[0]
    assert not (tmp_path / "out").exists()


def test_bad_set_and_bad_variant_exit_2(tmp_path):
    p = tmp_path / "good.yaml"
    p.write_text(GOOD)
    assert cli.main(["validate", str(p), "--set", "controller.distribution=warp"]) == 2
    assert cli.main(["run", str(p), "--variant", "nope", "--out", str(tmp_path / "o")]) == 2
    assert cli.main(["validate", str(p)]) == 0


def test_run_writes_three_files_and_exits_0(tmp_path, fakes, capsys):
    p = tmp_path / "good.yaml"
    p.write_text(GOOD)
    out = tmp_path / "out"
    assert cli.main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    assert sorted(os.listdir(out)) == ["figures", "manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["scenario"] == "cli-test" and s["variant"] is None
    assert "cli-test: ok" in capsys.readouterr().out
    assert cli.main(["run", str(p), "--out", str(out), "--no-recording", "--no-figures", "--quiet", "--force"]) == 0
    assert not (out / "recording.rrd").exists()  # no stale recording next to a new summary
    assert not (out / "figures").exists()  # nor stale figures


def test_injected_nan_exits_3_with_complete_files(tmp_path, fakes):
    p = tmp_path / "good.yaml"
    p.write_text(GOOD)
    out = tmp_path / "nan"
    assert cli.main(["run", str(p), "--out", str(out), "--set", "sim.inject_nan_at_s=0.3", "--quiet"]) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "diverged" and "non-finite torque" in s["reason"]
    assert (out / "timeseries.parquet").stat().st_size > 0 and (out / "recording.rrd").stat().st_size > 0


def test_compare_runs_every_variant(tmp_path, fakes, capsys):
    p = tmp_path / "good.yaml"
    p.write_text(GOOD)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(p), "--out", str(out), "--quiet", "--workers", "1"]) == 0  # the fakes live in this process
    for v in ("slow", "fast"):
        s = json.loads((out / v / "summary.json").read_text())
        assert s["variant"] == v and s["status"] == "ok"
    cmp = json.loads((out / "comparison.json").read_text())
    assert cmp["variants"] == ["slow", "fast"]
    assert cmp["metrics"]["sim.realtime_factor"].keys() == {"slow", "fast"}
    md = (out / "comparison.md").read_text()
    assert "| metric | slow | fast |" in md
    assert "| metric | slow | fast |" in capsys.readouterr().out
    assert (out / "recording.rrd").is_file()


def test_compare_without_variants_is_bad_input(tmp_path):
    p = tmp_path / "novar.yaml"
    p.write_text(GOOD.split("variants:")[0])
    assert cli.main(["compare", str(p), "--out", str(tmp_path / "o")]) == 2


def test_view_without_recording_is_bad_input(tmp_path):
    assert cli.main(["view", str(tmp_path)]) == 2


def test_model_export_writes_mjcf(tmp_path):
    pytest.importorskip("sil.twin")
    out = tmp_path / "m.xml"
    path = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
    assert cli.main(["model", "export", path, str(out), "--set", "sim.duration_s=1"]) == 0
    text = out.read_text()
    assert "<mujoco" in text and "FL" in text
    path4 = os.path.join(ROOT, "scenarios", "thesis-ch4-figure8.yaml")  # ideal plant: nothing to export
    assert cli.main(["model", "export", path4, str(out), "--set", "sim.duration_s=1"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: os.path.basename(p))
def test_shipped_scenarios_run_to_ok(tmp_path, path, capsys):
    """Every shipped scenario, every variant, 0.3 s with the real pieces: ``compare`` with its
    recording and figures, in this process with the variants one after the other (``--workers 1``:
    no CLI process and no pool to start per scenario; the pool gives the same outputs,
    tests/test_sweep.py::test_compare_in_parallel_gives_the_serial_outputs; the CLI process runs
    ``compare`` in tests/test_readme_commands.py)."""
    from sil.scenario import load_raw

    out = tmp_path / "c"
    code = cli.main(["compare", path, "--out", str(out), "--set", "sim.duration_s=0.3", "--quiet", "--workers", "1"])
    cap = capsys.readouterr()
    assert code == 0, cap.err[-2000:] + cap.out[-2000:]
    cmp = json.loads((out / "comparison.json").read_text())
    assert cmp["variants"] and not cmp["not_run"]
    assert all(s["status"] == "ok" for s in cmp["summaries"].values())
    rover = "rig" not in load_raw(path)  # the single-wheel rig has no recording and none of these figures
    assert "figures: not written" not in cap.err, cap.err[-2000:]
    assert (out / "figures" / "tracking_error.png").is_file() == rover and (out / "recording.rrd").is_file() == rover


@pytest.mark.slow
@pytest.mark.parametrize("name", ["thesis-ch5-case1", "thesis-ch6-observer"])
def test_same_scenario_and_seed_give_identical_summaries(tmp_path, name):
    """Real pieces (twin / ideal plant): two runs of one scenario and seed, each in its own CLI
    process, agree exactly, wall time aside (``--no-figures``: the figures are drawn from the
    files after the summary is written, so they cannot change it)."""
    from sil.run.metrics import EXCLUDED_FROM_DETERMINISM

    path = os.path.join(ROOT, "scenarios", f"{name}.yaml")
    out = []
    for k in range(2):
        d = tmp_path / f"r{k}"
        r = _cli("run", path, "--out", str(d), "--set", "sim.duration_s=0.5", "--set", "sensing.noise.wheel_rate_radps=0.01",
                 "--no-recording", "--no-figures", "--quiet")
        assert r.returncode == 0, r.stderr[-2000:]
        s = json.loads((d / "summary.json").read_text())
        for a, b in EXCLUDED_FROM_DETERMINISM:
            s[a].pop(b)
        out.append(s)
    assert out[0] == out[1]


def test_compare_reports_a_killed_variant_worker_in_one_line(tmp_path):
    """``compare`` runs its variants on sil.campaign.workers.WorkerPool: a worker SIGKILLed inside its run
    costs that variant only (one line on stderr, exit 3, marked in comparison.md); the other
    variant completes. Before, the pool's exception came out as a traceback."""
    import signal
    import time

    from sweep_helpers import kill_a_worker, spawned_workers

    out = tmp_path / "c"
    path = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
    proc = subprocess.Popen([sys.executable, "-m", "sil.cli", "compare", path, "--out", str(out), "--workers", "2",
                             "--set", "plant=ideal", "--set", "sim.duration_s=8", "--no-recording", "--no-figures",
                             "--quiet"], cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    names = ("pinv", "optimal")

    def busy_worker():
        if all((out / n / "manifest.json").exists() for n in names):  # both variants are inside their runs
            time.sleep(0.2)
            return next(iter(spawned_workers(proc.pid)), None)
        return None

    killed, stdout, stderr = kill_a_worker(proc, busy_worker)
    assert killed is not None
    lines = stderr.strip().splitlines()
    assert proc.returncode == 3 and len(lines) == 1, stderr
    victim = lines[0].split(":")[0]
    other = next(n for n in names if n != victim)
    assert victim in names and f"the worker process died (killed by signal {int(signal.SIGKILL)})" in lines[0]
    assert not (out / victim / "summary.json").exists()
    assert json.loads((out / other / "summary.json").read_text())["status"] == "ok"
    assert f"**Incomplete**: {victim}: the worker process died" in (out / "comparison.md").read_text()
