"""The Ray engine against a real local Ray head on 127.0.0.1 (issue 11).

The head is started with ``ray start --head`` in its own process session (loopback only:
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``; no token: ``RAY_AUTH_MODE=disabled``, for the head and
the driver) and torn down in the fixture's finaliser by signalling the processes of that session
(only the processes this test started; ``ray stop`` would stop every Ray of the user).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import pytest

from sil.campaign.sweep import FINAL, run_status
from sil.campaign.spec import load_sweep, plan
from sweep_helpers import ROOT, kill_a_worker, processes, summaries_bytes, table_without_wall, tables_equal

# one xdist worker runs this module (and the other Ray test, tests/test_sweep.py): one head at a time
pytestmark = pytest.mark.xdist_group("ray")

LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "disabled"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _session_pids(sid: int) -> list[int]:
    """Live processes of session ``sid`` (Ray workers get their own process group, not session)."""
    return [pid for pid, f in processes() if int(f[3]) == sid and f[0] != "Z"]  # zombies hold nothing


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@pytest.fixture(scope="module")
def ray_head():
    ray_bin = os.path.join(os.path.dirname(sys.executable), "ray")
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="rt-ray-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    env = {**os.environ, **LOOPBACK_ENV}
    head = subprocess.Popen([ray_bin, "start", "--head", "--port", str(port), "--num-cpus", "2",
                             "--include-dashboard", "false", "--disable-usage-stats", "--node-ip-address", "127.0.0.1",
                             "--temp-dir", temp], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, text=True)
    sid = head.pid  # the session this test started: the head, its daemons and their workers
    try:
        log, _ = head.communicate(timeout=90)
        assert head.returncode == 0, log
        yield {"address": f"127.0.0.1:{port}", "env": env, "sid": sid}
    finally:
        # the GCS server and the autoscaler's monitor do not exit on SIGTERM (they were still up 15 s after it,
        # the raylet took 10 s): what outlives 0.5 s is killed (the temp dir of this head is removed below;
        # the grace was 2 s, which those three always used up and the workers do not need)
        for sig, wait_s in ((signal.SIGTERM, 0.5), (signal.SIGKILL, 5.0)):
            pids = _session_pids(sid)
            if not pids:
                break
            for pid in pids:
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            t0 = time.monotonic()
            while _session_pids(sid) and time.monotonic() - t0 < wait_s:
                time.sleep(0.2)
        if head.poll() is None:
            head.kill()
        shutil.rmtree(temp, ignore_errors=True)
        assert not _session_pids(sid), "Ray processes left behind"


def test_ray_cluster_gives_the_local_pool_results_bit_for_bit(ray_head, tiny_runs, tmp_path):
    # the local pool's results: the tiny sweep run with 2 workers (tests/conftest.py, shared with tests/test_sweep.py)
    path, local, remote = tiny_runs["path"], tiny_runs["out2"], str(tmp_path / "ray")
    assert set(tiny_runs["r2"].status.values()) == {"ok"}
    r = subprocess.run([sys.executable, "-m", "sil.cli", "sweep", path, "--engine", "ray", "--address",
                        ray_head["address"], "--out", remote, "--no-figures", "--quiet"], cwd=ROOT,
                       env=ray_head["env"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "executed 8 runs" in r.stdout
    assert summaries_bytes(remote) == summaries_bytes(local)
    assert tables_equal(table_without_wall(remote), table_without_wall(local))


def test_a_killed_ray_worker_is_retried_and_the_campaign_completes(ray_head, killable_runs, tmp_path):
    # 4 runs of about a second each (3 s of simulated time on the ideal plant; 4 s before the reference
    # was shared with the pool's killed-worker test, which ran 3 s), one killed 0.5 s into it (the
    # killer checks that the worker is still inside that run then); the local pool's results of the
    # same runs: tests/conftest.py
    path, local, remote = killable_runs["path"], killable_runs["ref"], str(tmp_path / "ray")
    assert set(killable_runs["res"].status.values()) == {"ok"}
    proc = subprocess.Popen([sys.executable, "-m", "sil.cli", "sweep", path, "--engine", "ray", "--address",
                             ray_head["address"], "--out", remote, "--no-figures", "--quiet"], cwd=ROOT,
                            env=ray_head["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def task_worker():
        for pid in _session_pids(ray_head["sid"]):
            title = _cmdline(pid)
            if title.startswith("ray::rovertrac-run-"):  # a worker inside one of our tasks
                time.sleep(0.5)  # well inside the run
                if _cmdline(pid) == title:  # still inside that task (Ray retitles a worker that finished it)
                    return pid
        return None

    killed, out, err = kill_a_worker(proc, task_worker, poll_s=0.05)
    assert killed is not None, "no Ray worker was seen running a task"
    assert proc.returncode == 0, err[-3000:]
    assert "executed 4 runs, skipped 0 complete ones\n" in out  # and no ", N failed"
    spec, scen = load_sweep(path)
    ids = [r.run_id for r in plan(spec, scen).runs]
    assert all(run_status(os.path.join(remote, "runs", i)) in FINAL for i in ids)
    assert summaries_bytes(remote) == summaries_bytes(local)  # the retried run is the same run
