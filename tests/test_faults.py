"""Fault injection through the command line (subprocesses): signals at start-up and mid-run,
SIGKILL at a random time, two runs into one folder, comparisons into an earlier one.

The process that is signalled, killed or refused is a CLI process; the commands that only prepare
a folder or read back what a killed process left (``validate``, ``summarize``, the comparison
refused against) run in this process through ``cli.main`` (what the console script calls: the
same exit code and stderr, without a process start-up of about a second each; the CLI process's
own contract on bad input is tests/test_hostile_inputs.py::test_cli_contract)."""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil.data.tables import read_timeseries  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCEN = os.path.join(ROOT, "scenarios", "thesis-ch4-figure8.yaml")  # ideal plant: fast, no MuJoCo build
ENV = {**os.environ, "PYTHONPATH": ROOT}


def _cli(*args, duration=0.6):
    return [sys.executable, "-m", "sil.cli", *args, "--set", f"sim.duration_s={duration}"]


def _cli_here(capsys, *args):
    """``rovertrac ARGS`` in this process: (exit code, stdout, stderr)."""
    from sil import cli

    capsys.readouterr()
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _complete(d):
    """The invariant of a folder after any signal but SIGKILL: absent, or whole."""
    if not os.path.isdir(d) or not os.listdir(d):
        return None
    names = sorted(os.listdir(d))
    assert "summary.json" in names and "manifest.json" in names, names
    assert not [n for n in names if n.endswith((".tmp", ".partial")) or n == "timeseries.parts"], names
    s = json.loads(open(os.path.join(d, "summary.json")).read())
    assert s["sim"]["steps"] == len(read_timeseries(d)["t"])
    return s


def _wait_for(path, proc, timeout=120.0):
    t0 = time.monotonic()
    while not os.path.exists(path):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout
        time.sleep(0.01)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signal_mid_run_writes_everything_and_exits_128_plus_signum(tmp_path, signum):
    """The run's files are whole after the signal; the figures, drawn from those files once the
    run has ended, are drawn (and checked) after SIGINT only (about half of each test's CPU)."""
    d = str(tmp_path / "r")
    figures = signum == signal.SIGINT
    p = subprocess.Popen(_cli("run", SCEN, "--out", d, "--quiet", *([] if figures else ["--no-figures"]), duration=600.0),
                         cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    part = os.path.join(d, "timeseries.parts", "part-000000.arrows")
    _wait_for(part, p)
    while os.path.getsize(part) < 10_000:  # in the loop, after the first flush
        assert p.poll() is None
        time.sleep(0.01)
    p.send_signal(signum)
    out, err = p.communicate(timeout=120)
    assert p.returncode == (130 if signum == signal.SIGINT else 128 + signum), err
    s = _complete(d)
    assert s["status"] == "interrupted" and signal.Signals(signum).name in s["reason"]
    assert "Traceback" not in err
    assert os.path.isfile(os.path.join(d, "figures", "tracking_error.png")) == figures and "figures: not written" not in err


@pytest.mark.parametrize("delay_s", [0.05, 0.4, 1.0])
def test_signal_at_start_up_leaves_nothing_or_a_whole_folder(tmp_path, delay_s):
    d = str(tmp_path / "r")
    p = subprocess.Popen(_cli("run", SCEN, "--out", d, "--quiet", duration=2.0), cwd=tmp_path, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode in (143, -signal.SIGTERM, 0), err  # -15: before Python ran at all; 0: the run was done
    s = _complete(d)
    if p.returncode == 143 and s is not None:
        assert s["status"] == "interrupted"
    assert "Traceback" not in err


def test_sigkill_at_a_random_time_leaves_the_data_up_to_the_last_flush(tmp_path, capsys):
    """Killed at a random moment after the first progress line of a 20 s run from 8 s of
    simulated time on (t_p, a lower bound of where the run was): at least t_p - 5 s of data can
    be read, `validate` and `view` name the folder incomplete, and `summarize` completes it
    (killed-recovered).

    The bar is redrawn at most every 0.5 s of wall time, so which deciles get a line depends on
    the machine's speed (a line for one fixed decile was missed by a fast run): the kill follows
    the first line at t >= 8 s after a random 0-0.2 s, while the run goes on."""
    d = str(tmp_path / "r")
    rng = random.Random()
    p = subprocess.Popen(_cli("run", SCEN, "--out", d, duration=20.0), cwd=tmp_path, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_p = None
    for line in p.stderr:
        m = re.search(r": \d+% \(t=([0-9.]+) s", line)
        if m and float(m.group(1)) >= 8.0:  # t_p >= 8 s: at least 3 s of data required, a flush every 2 s
            t_p = float(m.group(1))
            time.sleep(rng.uniform(0.0, 0.2))
            p.kill()
            break
    p.communicate(timeout=60)
    assert t_p is not None and p.returncode == -signal.SIGKILL
    cols = read_timeseries(d)
    assert cols["t"][-1] >= t_p - 5.0, (t_p, cols["t"][-1])
    code, _, err = _cli_here(capsys, "validate", d)
    assert code == 2 and err.startswith(f"{d}: incomplete run: no summary.json, ")
    assert len(err.strip().splitlines()) == 1
    # `view` in a CLI process (in this one, a folder it failed to refuse would start a viewer)
    r = subprocess.run([sys.executable, "-m", "sil.cli", "view", d], cwd=tmp_path, env=ENV, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith(f"{d}: incomplete run: no summary.json, ")
    assert len(r.stderr.strip().splitlines()) == 1
    code, _, err = _cli_here(capsys, "summarize", d)
    assert code == 0, err
    s = _complete(d)
    assert s["status"] == "killed-recovered" and s["sim"]["steps"] == len(cols["t"])
    assert s["sim"]["duration_s"] == pytest.approx(cols["t"][-1])
    assert sorted(os.listdir(d)) == ["manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]
    code, out, _ = _cli_here(capsys, "validate", d)
    assert code == 0 and "killed-recovered" in out


def test_a_run_killed_right_after_its_first_flush_leaves_a_recording(tmp_path, capsys):
    """The recording opens in a thread beside the first steps; its file exists by the first flush,
    so a run SIGKILLed as soon as its first rows are on disk still leaves a recording, which
    `summarize` closes (before the first chunk waited for the opening, the file appeared only at
    ~20 s of simulated time here and such a run had no recording)."""
    d = str(tmp_path / "r")
    p = subprocess.Popen(_cli("run", SCEN, "--out", d, "--quiet", "--no-figures", duration=40.0), cwd=tmp_path,
                         env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    parts = os.path.join(d, "timeseries.parts")
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and p.poll() is None:
        if os.path.isdir(parts) and any(os.path.getsize(os.path.join(parts, n)) > 0 for n in os.listdir(parts)):
            p.kill()
            break
        time.sleep(0.005)
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    assert "recording.rrd.partial" in os.listdir(d)
    code, _, err = _cli_here(capsys, "summarize", d)
    assert code == 0, err
    assert sorted(os.listdir(d)) == ["manifest.json", "recording.rrd", "summary.json", "timeseries.parquet"]


def test_two_runs_into_one_folder_one_refused_one_complete(tmp_path):
    d = str(tmp_path / "r")
    procs = [subprocess.Popen(_cli("run", SCEN, "--out", d, "--quiet", "--no-figures", duration=3.0), cwd=tmp_path, env=ENV,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    res = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in res)
    assert codes == [0, 2], res
    err = [e for c, e in res if c == 2][0]
    assert len(err.strip().splitlines()) == 1 and ("another rovertrac process" in err or "earlier run" in err)
    assert _complete(d)["status"] == "ok"


def test_compare_refuses_an_earlier_comparison_and_force_leaves_nothing_stale(tmp_path, capsys):
    d = tmp_path / "cmp"
    case = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
    # --workers 1: the folder's claim and --force are what is tested, not the pool (two fewer worker start-ups a compare)
    args = _cli("compare", case, "--out", str(d), "--quiet", "--no-recording", "--workers", "1", duration=0.3)
    # the earlier comparison (in this process) without figures: the listing below shows that --force's run drew its own
    assert _cli_here(capsys, *args[3:], "--no-figures")[0] == 0
    assert "figures" not in os.listdir(d)
    (d / "comparison.md").write_text("old comparison")
    (d / "gone").mkdir()
    (d / "gone" / "summary.json").write_text("{}")  # a variant folder of an older comparison
    r = subprocess.run(args, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "earlier run" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (d / "comparison.md").read_text() == "old comparison"
    code, _, err = _cli_here(capsys, *args[3:], "--force")
    assert code == 0, err
    assert sorted(os.listdir(d)) == ["comparison.json", "comparison.md", "figures", "manifest.json", "optimal", "pinv"]
    assert "old comparison" not in (d / "comparison.md").read_text()
    for v in ("optimal", "pinv"):
        assert _complete(str(d / v))["status"] == "ok"
    code, out, _ = _cli_here(capsys, "validate", str(d))
    assert code == 0 and "complete comparison" in out
    r = subprocess.run(_cli("run", case, "--variant", "pinv", "--out", str(d / "optimal"), "--quiet", duration=0.3),
                       cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "earlier run" in r.stderr  # a variant folder is a run: not overwritten
