"""Sweeps (issue 11): distributions, axis resolution, run ids, resume, interruption, report
statistics, and the local pool's independence of the worker count."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from scipy import stats as sps

from sil.campaign.sweep import FINAL, run_campaign, run_status
from sil.campaign.report import build_report, stats, unit_of
from sil.campaign.spec import SweepError, draw, load_sweep, parse_sweep, plan, run_seed
from sweep_helpers import (ACCEL_RAMP, ROOT, kill_a_worker, spawned_workers, summaries_bytes, summary_without_wall,
                           table_without_wall, tables_equal, tiny_sweep)


def _spec(**kw):
    return parse_sweep({"scenario": ACCEL_RAMP, **kw})


def _cli(*args, cwd=ROOT, **popen):
    return subprocess.run([sys.executable, "-m", "sil.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, **popen)


# ---- distributions -------------------------------------------------------------------------

N_DRAWS = 1500


def _draws(dist: dict, key: str = "x.y", seed: int = 3) -> np.ndarray:
    spec = _spec(random={key: dist}, seed=seed)
    return np.array([draw(spec, s)[key] for s in range(N_DRAWS)])


def test_draws_are_a_function_of_seed_sample_and_key_only():
    a = _spec(random={"a.b": {"dist": "normal", "mean": 0, "std": 1}}, seed=5)
    b = _spec(random={"z.z": {"dist": "uniform", "low": 0, "high": 1},
                      "a.b": {"dist": "normal", "mean": 0, "std": 1}}, seed=5)
    c = _spec(random={"a.b": {"dist": "normal", "mean": 0, "std": 1}}, seed=6)
    xa = [draw(a, s)["a.b"] for s in range(20)]
    assert xa == [draw(a, s)["a.b"] for s in range(20)]  # reproducible
    assert xa == [draw(b, s)["a.b"] for s in range(20)]  # another key does not shift this one's draws
    assert xa != [draw(c, s)["a.b"] for s in range(20)]  # the campaign seed matters
    assert len(set(xa)) == 20


def test_run_seed_is_stable_and_independent_of_python_hash():
    # SeedSequence(0, spawn_key=(0, p)).generate_state(1, uint32)[0]: numpy documents SeedSequence
    # output as stable across versions; these values were printed by this code on numpy 2.4.
    assert [run_seed(0, p) for p in range(3)] == [4088532484, 3581274545, 1008912121]
    assert run_seed(1, 0) != run_seed(0, 0)


@pytest.mark.parametrize("dist, cdf", [
    ({"dist": "uniform", "low": -1.0, "high": 3.0}, sps.uniform(-1.0, 4.0).cdf),
    ({"dist": "normal", "mean": 600.0, "std": 30.0}, sps.norm(600.0, 30.0).cdf),
    ({"dist": "normal", "mean": 0.0, "std": 1.0, "low": -0.5, "high": 2.0}, sps.truncnorm(-0.5, 2.0).cdf),
    ({"dist": "normal", "mean": 0.1, "std": 0.05, "low": 0.0}, sps.truncnorm(-2.0, np.inf, loc=0.1, scale=0.05).cdf),
    ({"dist": "lognormal", "log_mean": 0.5, "log_std": 0.3}, sps.lognorm(0.3, scale=math.exp(0.5)).cdf),
])
def test_continuous_draws_follow_their_distribution(dist, cdf):
    x = _draws(dist)
    # Kolmogorov-Smirnov against the exact CDF; at alpha 1e-3 a correct sampler fails 1 in 1000 seeds.
    assert sps.kstest(x, cdf).pvalue > 1e-3
    if "low" in dist:
        assert x.min() >= dist["low"]
    if "high" in dist:
        assert x.max() <= dist["high"]


def test_discrete_draws_follow_their_distribution():
    x = _draws({"dist": "integers", "low": 2, "high": 6})
    assert set(x.tolist()) == {2, 3, 4, 5} and all(isinstance(v, int) for v in [draw(_spec(random={"k": {"dist": "integers", "low": 2, "high": 6}}), 0)["k"]])
    assert sps.chisquare(np.bincount(x - 2)).pvalue > 1e-3
    y = _draws({"dist": "choice", "values": ["a", "b", "c"], "p": [0.5, 0.3, 0.2]})
    counts = [int(np.sum(y == v)) for v in "abc"]
    assert sps.chisquare(counts, f_exp=[0.5 * N_DRAWS, 0.3 * N_DRAWS, 0.2 * N_DRAWS]).pvalue > 1e-3


@pytest.mark.parametrize("doc, msg", [
    ({"random": {"a.b": {"dist": "normal", "mean": 0, "std": -1}}}, "random.a.b.std: "),
    ({"random": {"a.b": {"dist": "gamma"}}}, "random.a.b.dist: unknown distribution 'gamma'"),
    ({"random": {"a.b": {"dist": "uniform", "low": 1, "high": 1}}}, "random.a.b: needs low < high"),
    ({"random": {"a.b": {"dist": "choice", "values": [1, 2], "p": [0.5]}}}, "random.a.b: p needs one probability"),
    ({"grid": {"sim.seed": []}}, "grid.sim.seed: needs at least one value"),
    ({"zip": [{"a.b": [1, 2], "c.d": [1]}]}, "zip: group 0: the value lists must have one common"),
    ({"grid": {"sim.seed": [1]}, "set": {"sim.seed": 2}}, "set.sim.seed: the key is also in grid"),
    ({"bogus": 1}, "bogus: unknown key"),
    ({"samples": 0}, "samples: "),
    ({"grid": {"variants.pinv.sim.seed": [1]}}, "a sweep cannot change the variants"),
])
def test_bad_sweep_files_name_the_key(doc, msg):
    with pytest.raises(SweepError) as e:
        _spec(**doc)
    assert msg in str(e.value) and "\n" not in str(e.value)


# ---- axis resolution -----------------------------------------------------------------------

def test_plan_is_the_factorial_of_variants_grid_zip_and_samples():
    spec = _spec(variants=["pinv", "bounded"], grid={"terrain.friction.mu_long": [0.3, 0.6, 0.9]},
                 zip=[{"sim.duration_s": [1.0, 2.0], "output.settle_s": [0.5, 1.5]}],
                 random={"sensing.noise.yaw_rad": {"dist": "uniform", "low": 0, "high": 0.01}}, samples=2,
                 set={"plant": "ideal", "controller.torque_limit_Nm": 45.0}, seed=1)
    pl = plan(spec, ACCEL_RAMP)
    assert len(pl.runs) == 2 * 3 * 2 * 2
    r = pl.runs[7]  # variant pinv, grid point 3 = (mu 0.6, zip 1), sample 1
    assert (r.variant, r.grid_point, r.sample, r.point) == ("pinv", 3, 1, 7)
    s = pl.scenario(r).spec
    assert s.terrain.friction.mu_long == [0.6] * 6
    assert (s.sim.duration_s, s.output.settle_s) == (2.0, 1.5)  # zipped: they move together
    assert s.sensing.noise.yaw_rad == draw(spec, 1)["sensing.noise.yaw_rad"]
    assert s.sim.seed == run_seed(1, 7)
    # the sweep's overrides win over the variant (bounded sets 60 N m)
    b = pl.runs[12]
    assert b.variant == "bounded" and pl.scenario(b).spec.controller.torque_limit_Nm == 45.0
    assert b.point == 0 and b.seed == pl.runs[0].seed  # paired variants
    assert len({x.run_id for x in pl.runs}) == len(pl.runs)
    assert [x.run_id for x in plan(spec, ACCEL_RAMP).runs] == [x.run_id for x in pl.runs]  # stable


def test_run_id_follows_the_resolved_scenario():
    a = plan(_spec(variants=["pinv"], set={"sim.duration_s": 1.0}), ACCEL_RAMP).runs[0]
    b = plan(_spec(variants=["pinv"], set={"sim.duration_s": 1.0, "sim.seed": a.seed}),
             ACCEL_RAMP).runs[0]
    c = plan(_spec(variants=["pinv"], set={"sim.duration_s": 1.5}), ACCEL_RAMP).runs[0]
    assert a.run_id == b.run_id  # same resolved scenario, however it was spelled
    assert a.run_id != c.run_id


def test_a_bad_axis_value_fails_the_whole_sweep_naming_run_and_key():
    spec = _spec(variants=["pinv", "optimal"], grid={"terrain.friction.mu_long": [0.5, 0.7, -1.0]})
    with pytest.raises(SweepError) as e:
        plan(spec, ACCEL_RAMP)
    msg = str(e.value)
    assert msg.startswith("grid.terrain.friction.mu_long[2]: run 2 (pinv): terrain.friction.mu_long: ")
    assert "[0, 10]" in msg
    spec = _spec(variants=["pinv"], random={"sim.dt_s": {"dist": "uniform", "low": 0.1, "high": 0.2}})
    with pytest.raises(SweepError, match=r"^random\.sim\.dt_s: run 0 \(pinv\): sim\.dt_s: must be <= 0\.05"):
        plan(spec, ACCEL_RAMP)
    with pytest.raises(SweepError, match=r"^variants\[1\]: unknown variant 'nope'"):
        plan(_spec(variants=["pinv", "nope"]), ACCEL_RAMP)


def test_cli_bad_sweep_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"scenario": ACCEL_RAMP, "grid": {"sim.dt_s": [0.002, 0.5]}}))
    r = _cli("sweep", str(bad), "--dry-run")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("grid.sim.dt_s[1]: run 1 (pinv): sim.dt_s:")
    assert "Traceback" not in r.stderr
    missing = tmp_path / "missing.yaml"
    missing.write_text(yaml.safe_dump({"scenario": "nowhere.yaml"}))
    r = _cli("sweep", str(missing), "--dry-run")
    assert r.returncode == 2 and r.stderr.startswith("scenario: ") and "no such file" in r.stderr


def test_shipped_sweeps_resolve_and_meet_the_issue_sizes():
    counts = {}
    for name in ("friction-limit", "case1-montecarlo", "terrain-seeds"):
        spec, scen = load_sweep(os.path.join(ROOT, "sweeps", f"{name}.yaml"))
        pl = plan(spec, scen)
        counts[name] = (len(pl.runs), spec.samples, sorted({r.variant for r in pl.runs}))
    assert counts["friction-limit"][0] == 20 and counts["friction-limit"][2] == ["bounded", "minimax", "optimal", "pinv"]
    assert counts["case1-montecarlo"][1] >= 50
    assert counts["terrain-seeds"][1] >= 20


# ---- running, resume, interruption ---------------------------------------------------------

# tiny_runs (tests/conftest.py): the tiny sweep with 1 and with 2 workers, shared with tests/test_sweep_ray.py


def test_worker_count_does_not_change_any_result(tiny_runs):
    pl = tiny_runs["plan"]
    assert set(tiny_runs["r1"].status.values()) == {"ok"} and len(tiny_runs["r1"].executed) == len(pl.runs) == 8
    s1, s2 = summaries_bytes(tiny_runs["out1"]), summaries_bytes(tiny_runs["out2"])
    assert s1 == s2 and len(s1) == 8
    t1, t2 = table_without_wall(tiny_runs["out1"]), table_without_wall(tiny_runs["out2"])
    assert tables_equal(t1, t2) and t1.num_rows == 8
    # the noise draws reached the runs: samples of one point differ
    a = summary_without_wall(os.path.join(tiny_runs["out1"], "runs", pl.runs[0].run_id, "summary.json"))
    b = summary_without_wall(os.path.join(tiny_runs["out1"], "runs", pl.runs[1].run_id, "summary.json"))
    assert a["tracking"] != b["tracking"]


def test_sweep_table_columns_and_units(tiny_runs):
    import pyarrow.parquet as pq

    t = pq.read_table(os.path.join(tiny_runs["out2"], "sweep.parquet"))
    assert t.num_rows == 8
    for c in ("run_id", "variant", "status", "axis.terrain.friction.mu_long", "axis.sensing.noise.wheel_rate_radps",
              "tracking.output_error_max_m", "traction.per_wheel.FL.utilization_peak", "traction.slip_events.count",
              "sim.wall_s"):
        assert c in t.column_names, c
    assert t.schema.field("tracking.output_error_max_m").metadata[b"unit"] == b"m"
    assert t.schema.field("axis.sensing.noise.wheel_rate_radps").metadata[b"unit"] == b"rad/s"
    assert t.column("run_id").to_pylist() == [r.run_id for r in tiny_runs["plan"].runs]
    figs = sorted(os.listdir(os.path.join(tiny_runs["out2"], "figures")))
    assert figs == ["tracking_output_error_max_m_vs_terrain_friction_mu_long.png",
                    "traction_utilization_peak_vs_terrain_friction_mu_long.png"]  # one grid axis, bands over samples
    assert unit_of("traction.max_accel_before_slip_mps2") == "m/s^2" and unit_of("rover.inertia.mr") == "kg"


def test_second_invocation_runs_nothing_and_lost_runs_are_redone(tiny_runs, tmp_path):
    import shutil

    out = str(tmp_path / "copy")
    shutil.copytree(tiny_runs["out1"], out)
    pl = tiny_runs["plan"]
    # one worker: what is skipped and what is redone is the campaign's bookkeeping, the same for any
    # pool (test_worker_count_does_not_change_any_result); one worker start-up fewer each call
    again = run_campaign(pl, out, workers=1, progress=False)
    assert again.executed == [] and len(again.skipped) == 8
    # a lost run (no folder), one cut short (summary status interrupted), one half written (no summary)
    ids = [r.run_id for r in pl.runs]
    shutil.rmtree(os.path.join(out, "runs", ids[1]))
    p = os.path.join(out, "runs", ids[4], "summary.json")
    with open(p) as fh:
        d = json.load(fh)
    d["status"] = "interrupted"
    with open(p, "w") as fh:
        json.dump(d, fh)
    os.remove(os.path.join(out, "runs", ids[6], "summary.json"))
    keep = os.stat(os.path.join(out, "runs", ids[0], "summary.json")).st_mtime_ns
    res = run_campaign(pl, out, workers=1, progress=False)
    assert sorted(res.executed) == sorted([ids[1], ids[4], ids[6]])
    assert all(run_status(os.path.join(out, "runs", i)) in FINAL for i in ids)
    assert os.stat(os.path.join(out, "runs", ids[0], "summary.json")).st_mtime_ns == keep
    build_report(out, figures=False)
    assert summaries_bytes(out) == summaries_bytes(tiny_runs["out1"])


def test_ctrl_c_at_half_way_leaves_a_resumable_folder(tmp_path):
    # 8 runs of 1 s on the ideal plant, about 0.25-0.4 s of wall time each (the run's set-up, the
    # trajectory, is a third of it): polled every 0.05 s, the Ctrl-C after the 4th lands inside the 5th
    # with more than a second of runs still to go, as it did with the 2.5 s runs before
    path = tiny_sweep(tmp_path)
    out = str(tmp_path / "out")
    spec, scen = load_sweep(path)
    ids = [r.run_id for r in plan(spec, scen).runs]
    proc = subprocess.Popen([sys.executable, "-m", "sil.cli", "sweep", path, "--out", out, "--workers", "1",
                             "--no-figures"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            done = [i for i in ids if run_status(os.path.join(out, "runs", i)) in FINAL]
            if len(done) >= 4 or proc.poll() is not None:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole process group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted: run the same command again to resume" in err
    done = {i for i in ids if run_status(os.path.join(out, "runs", i)) in FINAL}
    assert 4 <= len(done) < len(ids)
    assert os.path.isfile(os.path.join(out, "sweep.json"))
    mtimes = {i: os.stat(os.path.join(out, "runs", i, "summary.json")).st_mtime_ns for i in done}
    r = _cli("sweep", path, "--out", out, "--workers", "2", "--no-figures", "--quiet")
    assert r.returncode == 0, r.stderr
    assert f"executed {len(ids) - len(done)} runs, skipped {len(done)} complete ones" in r.stdout
    assert all(os.stat(os.path.join(out, "runs", i, "summary.json")).st_mtime_ns == m for i, m in mtimes.items())
    assert all(run_status(os.path.join(out, "runs", i)) == "ok" for i in ids)


def test_dry_run_prints_the_run_table_and_runs_nothing(tmp_path):
    path = tiny_sweep(tmp_path)
    out = tmp_path / "out"
    r = _cli("sweep", path, "--dry-run", "--out", str(out))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split()[:4] == ["run", "id", "variant", "seed"] and len(lines) == 1 + 8 + 1
    assert lines[-1] == f"8 runs, 8 to run into {out}"
    assert not out.exists()


def test_run_sweep_api_returns_the_table(tmp_path):
    from sil.campaign.sweep import run_sweep

    spec, scen = load_sweep(tiny_sweep(tmp_path, samples=1))
    t = run_sweep(spec, scenario_path=scen, workers=1)  # the table it returns is tested; the pool's size is not
    assert t.num_rows == 4 and set(t.column("status").to_pylist()) == {"ok"}


# ---- report statistics ---------------------------------------------------------------------

def test_stats_against_numpy_and_scipy():
    rng = np.random.default_rng(11)
    x = rng.normal(3.0, 2.0, size=37)
    s = stats(list(x) + [math.nan])  # non-finite values are left out
    assert s["n"] == 37
    assert s["mean"] == pytest.approx(np.mean(x), rel=1e-14)
    assert s["std"] == pytest.approx(np.std(x, ddof=1), rel=1e-14)
    assert [s["q05"], s["q50"], s["q95"]] == pytest.approx(np.quantile(x, [0.05, 0.5, 0.95]), rel=1e-14)
    lo, hi = sps.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=sps.sem(x))
    assert (s["ci_low"], s["ci_high"]) == pytest.approx((lo, hi), rel=1e-12)
    one = stats([2.0])
    assert one["mean"] == 2.0 and math.isnan(one["std"]) and math.isnan(one["ci_low"])


def test_report_of_a_known_table(tmp_path):
    """A hand-made campaign folder: the table and sweep.md carry exactly the numbers put in."""
    out = tmp_path / "camp"
    vals = {"a": [1.0, 2.0, 4.0, 8.0], "b": [3.0, 3.0, 6.0, math.nan]}
    runs = []
    for v, xs in vals.items():
        for k, x in enumerate(xs):
            rid = f"{v}{k:015d}"
            runs.append({"index": len(runs), "run_id": rid, "variant": v, "point": k, "grid_point": 0, "sample": k,
                         "axes": {"sim.seed": k}, "sets": []})
            os.makedirs(out / "runs" / rid)
            summ = {"status": "diverged" if (v, k) == ("a", 3) else "ok", "reason": "",
                    "tracking": {"output_error_max_m": None if math.isnan(x) else x}, "sim": {"wall_s": 1.0}}
            (out / "runs" / rid / "summary.json").write_text(json.dumps(summ))
    runs.append({"index": 8, "run_id": "c" * 16, "variant": "b", "point": 9, "grid_point": 0, "sample": 9,
                 "axes": {"sim.seed": 9}, "sets": []})  # never ran
    camp = {"name": "known", "sweep_file": None, "scenario": ACCEL_RAMP, "version": "0", "axes": ["sim.seed"],
            "sweep": {"seed": 0, "samples": 4, "grid": {}, "zip": [], "set": {}, "derived": {},
                      "metrics": ["tracking.output_error_max_m"]}, "runs": runs}
    (out / "sweep.json").write_text(json.dumps(camp))
    t = build_report(str(out), figures=False)
    assert t.column("status").to_pylist() == ["ok"] * 3 + ["diverged"] + ["ok"] * 4 + ["missing"]
    col = t.column("tracking.output_error_max_m").to_pylist()
    assert col[:7] == [1.0, 2.0, 4.0, 8.0, 3.0, 3.0, 6.0] and math.isnan(col[7]) and math.isnan(col[8])
    md = (out / "sweep.md").read_text()
    sa, sb = stats([1.0, 2.0, 4.0, 8.0]), stats([3.0, 3.0, 6.0])
    assert f"| a | 4 | {sa['mean']:.4g} | {sa['std']:.4g} |" in md  # diverged runs are results
    assert f"| b | 3 | {sb['mean']:.4g} | {sb['std']:.4g} | {sb['q05']:.4g} | {sb['q50']:.4g} | {sb['q95']:.4g} |" in md
    assert "| missing | 1 |" in md and "| diverged | 1 |" in md and "| ok | 7 |" in md


def test_compare_in_parallel_gives_the_serial_outputs(tmp_path, monkeypatch):
    """``compare --workers 2`` writes what one process writes; its figures are drawn by the pool's
    workers while the head writes the recording (the head's own drawing is disabled here), the
    same bytes as ``plot`` draws in this process, with the variants in the scenario's order
    (comparison.json's), not the folders' alphabetical one."""
    from sil import cli
    from sil.view import figures

    def not_here(*a, **kw):
        raise AssertionError("the figures were drawn in the head")

    outs = {}
    for w in ("1", "2"):
        out = tmp_path / f"cmp{w}"
        with monkeypatch.context() as m:
            if w == "2":
                m.setattr(figures, "write_figures", not_here)
            assert cli.main(["compare", ACCEL_RAMP, "--set", "sim.duration_s=0.5", "--out", str(out), "--quiet",
                             "--workers", w] + (["--no-figures"] if w == "1" else [])) == 0
        outs[w] = out
    drawn = sorted(os.listdir(outs["2"] / "figures"))
    assert "tracking_error.png" in drawn and "tractive_ratios.png" in drawn, drawn
    again = tmp_path / "again"  # two of them drawn again here, as `plot` draws them (each worker drew one)
    figures.write_figures(str(outs["2"]), out_dir=str(again), names=("tracking_error.png", "normal_forces.png"))
    for name in ("tracking_error.png", "normal_forces.png"):
        assert (again / name).read_bytes() == (outs["2"] / "figures" / name).read_bytes(), name
    names = ["pinv", "optimal", "ratio-nlp", "minimax", "bounded"]
    for n in names:
        assert summary_without_wall(str(outs["1"] / n / "summary.json")) == \
            summary_without_wall(str(outs["2"] / n / "summary.json"))
    c1, c2 = (json.loads((outs[w] / "comparison.json").read_text()) for w in ("1", "2"))
    assert c1["variants"] == c2["variants"] == names
    md1, md2 = ([ln for ln in (outs[w] / "comparison.md").read_text().splitlines() if "real-time" not in ln]
                for w in ("1", "2"))
    assert md1 == md2
    assert (outs["2"] / "recording.rrd").stat().st_size > 0.5 * (outs["1"] / "recording.rrd").stat().st_size


@pytest.mark.xdist_group("ray")  # beside the head of tests/test_sweep_ray.py, not racing it for a free port
def test_ray_address_without_a_head_is_bad_input(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    r = _cli("sweep", tiny_sweep(tmp_path, samples=1), "--engine", "ray", "--address", f"127.0.0.1:{port}",
             "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2 and r.stderr.startswith(f"--address: no Ray head reachable at 127.0.0.1:{port}")


def test_a_killed_pool_worker_is_replaced_and_its_run_redone(tmp_path, killable_runs):
    # 4 runs of 3 s (tests/conftest.py; their reference, run on the pool, is shared with the Ray
    # killed-worker test)
    path, pl, ref = killable_runs["path"], killable_runs["plan"], killable_runs["ref"]
    out = str(tmp_path / "out")
    proc = subprocess.Popen([sys.executable, "-m", "sil.cli", "sweep", path, "--out", out, "--workers", "2",
                             "--no-figures", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)

    def pool_worker():
        if any(run_status(os.path.join(out, "runs", r.run_id)) in FINAL for r in pl.runs):
            # the first run is done: the pool's workers are inside the next runs
            return next(iter(spawned_workers(proc.pid)), None)
        return None

    killed, stdout, stderr = kill_a_worker(proc, pool_worker)
    assert killed is not None
    assert proc.returncode == 0, stderr
    assert "executed 4 runs, skipped 0 complete ones\n" in stdout
    assert summaries_bytes(out) == summaries_bytes(ref)
