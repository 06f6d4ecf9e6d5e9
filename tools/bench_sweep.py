#!/usr/bin/env python3
"""Sweep engine benchmark (merged by tools/bench.py).

``run(quick)`` returns::

    {"sweep_speedup": T(--workers 1) / T(--workers 2),
     "sweep_run_wall_s": mean wall time of one run [s],
     "sweep_runs": number of runs per campaign,
     "sweep_ray_overhead_s": per-run cost of the Ray engine on a warm one-CPU local instance [s],
     "sweep_ray_startup_s": ray.init() of a local instance [s],
     "sweep_plan_ms_per_run": planning time per run [ms]}

``sweep_plan_ms_per_run``: :func:`sil.campaign.spec.plan` of a Monte Carlo campaign on case 1
(2 variants x N samples of ``sim.seed`` and ``terrain.friction.mu_long``; N = 2500, 250 with
``quick``) in this process after a warm-up plan (imports done), wall time / runs. The first run
of each variant is resolved in full (its trajectory built: about 0.5 s each here), the others
checked against it (docs/sweeps.md). Aim (issue 22): a 10 000-run dry run in <= 10 s.

``sweep_speedup``: the same campaign (``thesis-ch5-case1``, variant ``optimal``, on the twin,
``sim.duration_s`` chosen so that one run takes about 10 s of wall time; 8 runs) is run by the
local pool with one worker and then with two, side by side in this one invocation, each into a
fresh folder. The times include the planning and the pool's start-up (spawned workers import
the project), which overlap as in ``rovertrac sweep`` (``sil.campaign.sweep.local_pool``).
Aim (issue 11): >= 1.7 on 2 cores. ``quick``: 4 runs of about 2 s (a smoke run, not the aim).

``sweep_ray_overhead_s``: 16 short runs (ideal plant, 1 s simulated) executed (a) one after
another in this process, (b) through the Ray engine on a local instance with one CPU, after a
warm-up campaign (workers started and the project imported); overhead per run =
(T_ray - T_in_process) / 16: scheduling, the scratch folder, returning and writing the files.
Aim: <= 0.5 s.

``--timeline`` (:func:`timeline`): the issue's 8 runs of 8 s, end to end through the CLI on 1 and 2
workers and by phases in this process (the pool's start, the runs, one run): how much of the
campaign a second worker can split, and the CPU time that bounds it. ``--duration-s S`` sets the
runs' simulated length (e.g. 40: runs as long in wall time as the issue's 8 s runs were then).

Numbers taken on a machine shared with other jobs are noisy; the two speed-up campaigns run back
to back so that they see the same load as far as possible.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

CASE1 = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
RAMP = os.path.join(ROOT, "scenarios", "accel-ramp.yaml")


def _one_run_wall(duration_s: float) -> float:
    from sil.run.loop import run
    from sil.scenario import load_scenario

    sc = load_scenario(CASE1, variant="optimal", sets=[f"sim.duration_s={duration_s}"])
    from sil.scenario import adapters

    adapters._trajectory_memo.clear()  # a user's single run integrates its trajectory
    t0 = time.perf_counter()
    run(sc, None, recording=False, progress=False)
    return time.perf_counter() - t0


def _campaign(spec_doc: dict, workers: int, engine: str = "local") -> tuple[float, int]:
    """Wall time of planning and running a campaign as ``rovertrac sweep`` does it (the local
    pool started before the plan, so that the workers' start-up overlaps it)."""
    import contextlib

    from sil.campaign.sweep import local_pool, run_campaign
    from sil.campaign.spec import parse_sweep, plan

    spec = parse_sweep(spec_doc)
    out = tempfile.mkdtemp(prefix="rovertrac-bench-sweep-")
    try:
        t0 = time.perf_counter()
        with (local_pool(workers) if engine == "local" else contextlib.nullcontext(None)) as pool:
            pl = plan(spec, spec_doc["scenario"])
            res = run_campaign(pl, out, engine=engine, workers=workers, progress=False, pool=pool)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    bad = {k: v for k, v in res.status.items() if v != "ok"}
    if bad:
        raise RuntimeError(f"benchmark runs did not end ok: {bad}")
    return wall, len(pl.runs)


def speedup(quick: bool) -> dict:
    target_s = 2.0 if quick else 10.0
    runs = 4 if quick else 8
    _one_run_wall(0.5)  # imports, model build
    probe_s = 5.0
    per_sim_s = _one_run_wall(probe_s) / probe_s
    duration = round(max(1.0, target_s / per_sim_s), 1)
    doc = {"scenario": CASE1, "variants": ["optimal"], "samples": runs, "seed": 1,
           "random": {"sim.seed": {"dist": "integers", "low": 0, "high": 1 << 31}},
           "set": {"sim.duration_s": duration}}
    t1, n = _campaign(doc, 1)
    t2, _ = _campaign(doc, 2)
    return {"sweep_speedup": t1 / t2, "sweep_runs": n, "sweep_run_wall_s": t1 / n,
            "sweep_times_s": {"workers_1": t1, "workers_2": t2, "sim_duration_s": duration}}


def ray_overhead() -> dict:
    import ray

    from sil.campaign.sweep import execute_run
    from sil.campaign.spec import parse_sweep, plan

    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    doc = {"scenario": RAMP, "variants": ["pinv"], "samples": 16, "seed": 2,
           "random": {"sim.seed": {"dist": "integers", "low": 0, "high": 1 << 31}},
           "set": {"plant": "ideal", "sim.duration_s": 1.0}}
    spec = parse_sweep(doc)
    pl = plan(spec, RAMP)
    tasks = [{"run_id": r.run_id, "raw": pl.raw, "variant": r.variant, "sets": list(r.sets), "source": RAMP,
              "out_dir": None, "recording": False, "return_files": True} for r in pl.runs]
    execute_run(tasks[0])  # warm
    t0 = time.perf_counter()
    for t in tasks:
        execute_run(t)
    t_inproc = time.perf_counter() - t0
    t0 = time.perf_counter()
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, logging_level="WARNING",
             runtime_env={"env_vars": {"PYTHONPATH": ROOT}})
    startup = time.perf_counter() - t0
    try:
        _campaign({**doc, "seed": 3}, 1, engine="ray")  # warm-up: the worker starts and imports
        t_ray, n = _campaign(doc, 1, engine="ray")
    finally:
        ray.shutdown()
    return {"sweep_ray_overhead_s": (t_ray - t_inproc) / n, "sweep_ray_startup_s": startup,
            "sweep_ray_times_s": {"in_process": t_inproc, "ray": t_ray, "runs": n}}


def plan_ms_per_run(samples: int) -> dict:
    from sil.campaign.spec import parse_sweep, plan

    def doc(n: int, seed: int) -> dict:
        return {"scenario": CASE1, "variants": ["pinv", "optimal"], "samples": n, "seed": seed,
                "random": {"sim.seed": {"dist": "integers", "low": 0, "high": 1 << 31},
                           "terrain.friction.mu_long": {"dist": "uniform", "low": 0.3, "high": 0.9}}}

    plan(parse_sweep(doc(2, 0)), CASE1)  # imports
    spec = parse_sweep(doc(samples, 1))
    t0, c0 = time.perf_counter(), time.process_time()
    pl = plan(spec, CASE1)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = len(pl.runs)
    return {"sweep_plan_ms_per_run": 1e3 * wall / n,
            "sweep_plan": {"runs": n, "wall_s": wall, "cpu_s": cpu, "cpu_ms_per_run": 1e3 * cpu / n}}


def _timed_run(task: dict) -> tuple[float, float, str]:
    """A pool task: :func:`sil.campaign.sweep.execute_run` with its start and end (``time.time``)."""
    from sil.campaign.sweep import execute_run

    t0 = time.time()
    out = execute_run(task)
    return t0, time.time(), out["status"]


def timeline(runs: int = 8, duration_s: float = 8.0, rounds: int = 2) -> dict:
    """``--timeline``: the issue's campaign (``runs`` runs of ``duration_s`` of case 1, optimum, one
    per ``sim.seed``) on 1 and on 2 workers, alternating, ``rounds`` times:

    * ``cli_s``: ``rovertrac sweep FILE --workers W --quiet`` end to end in a new process (what the
      issue's 1.7x aim times: start-up, the plan, the runs, the report with its figures, the exit);
    * in this process: ``pool_to_first_run_s`` (the pool's start until a worker begins its first
      run: the spawn and the imports, overlapping the plan), ``runs_s`` (the first run's start to
      the last run's end) and ``run_s`` (the mean of one run inside a worker).

    ``runs_speedup`` is ``runs_s`` on 1 worker over 2 workers, ``cli_speedup`` the same for
    ``cli_s``; ``fixed_s`` = ``cli_s`` - ``runs_s`` (medians) is what a second worker cannot split.

    ``cli_cpu_s``: the CPU time (user + system) of the ``rovertrac sweep`` process and of its
    workers (``RUSAGE_CHILDREN``: the CLI waits for its workers, this process for the CLI).
    Whatever the schedule, the 2-worker campaign takes at least its CPU time over the cores it may
    use (``cores``, this process's CPU affinity), so ``cpu_bound_speedup`` = ``cli_s`` on 1 worker
    over (``cli_cpu_s`` on 2 workers / ``cores``) is the most a second worker can give this
    campaign on this machine (medians).
    """
    import resource
    import statistics
    import subprocess

    import yaml

    from sil.campaign.spec import load_sweep, plan
    from sil.campaign.sweep import local_pool

    tmp = tempfile.mkdtemp(prefix="rovertrac-bench-timeline-")
    try:
        path = os.path.join(tmp, "timeline.yaml")
        with open(path, "w", encoding="utf-8") as fh:
            yaml.safe_dump({"name": "timeline", "scenario": CASE1, "variants": ["optimal"],
                            "grid": {"sim.seed": list(range(1, runs + 1))}, "set": {"sim.duration_s": duration_s}}, fh)
        got: dict[int, dict[str, list[float]]] = {1: {}, 2: {}}

        def put(w: int, k: str, v: float) -> None:
            got[w].setdefault(k, []).append(v)

        env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
        for r in range(rounds):
            for w in (1, 2):
                out = os.path.join(tmp, f"cli-{r}-{w}")
                ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "sil.cli", "sweep", path, "--workers", str(w), "--out", out,
                                "--quiet"], check=True, env=env, stdout=subprocess.DEVNULL)
                put(w, "cli_s", time.perf_counter() - t0)
                ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                put(w, "cli_cpu_s", (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime))
                t0 = time.time()
                with local_pool(w) as pool:
                    spec, scen = load_sweep(path)
                    pl = plan(spec, scen)
                    tasks = [{"run_id": x.run_id, "raw": pl.raw, "variant": x.variant, "sets": list(x.sets),
                              "source": pl.scenario_path, "out_dir": os.path.join(tmp, f"api-{r}-{w}", x.run_id),
                              "recording": False, "return_files": False} for x in pl.runs]
                    res = pool.run_all(_timed_run, tasks)
                times = [v for ok, v in res if ok and v[2] == "ok"]
                if len(times) != len(tasks):
                    raise RuntimeError(f"timeline runs did not end ok: {res}")
                put(w, "pool_to_first_run_s", min(a for a, _, _ in times) - t0)
                put(w, "runs_s", max(b for _, b, _ in times) - min(a for a, _, _ in times))
                put(w, "run_s", statistics.mean(b - a for a, b, _ in times))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = {w: {k: round(statistics.median(v), 3) for k, v in d.items()} for w, d in got.items()}
    for w in med:
        med[w]["fixed_s"] = round(med[w]["cli_s"] - med[w]["runs_s"], 3)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return {"runs": runs, "duration_s": duration_s, "rounds": rounds, "cores": cores,
            "cpu_bound_speedup": round(med[1]["cli_s"] / (med[2]["cli_cpu_s"] / min(2, cores)), 2),
            "workers_1": {**med[1], "cli_s_all": [round(x, 2) for x in got[1]["cli_s"]]},
            "workers_2": {**med[2], "cli_s_all": [round(x, 2) for x in got[2]["cli_s"]]},
            "runs_speedup": round(med[1]["runs_s"] / med[2]["runs_s"], 2),
            "cli_speedup": round(med[1]["cli_s"] / med[2]["cli_s"], 2)}


def run(quick: bool = False) -> dict:
    """Benchmark the sweep engines; see the module docstring."""
    out = plan_ms_per_run(250 if quick else 2500)
    out.update(speedup(quick))
    out.update(ray_overhead())
    return out


if __name__ == "__main__":
    if "--timeline" in sys.argv:  # [--duration-s S]: the runs' simulated length (default 8 s, the issue's)
        dur = float(sys.argv[sys.argv.index("--duration-s") + 1]) if "--duration-s" in sys.argv else 8.0
        print(json.dumps(timeline(duration_s=dur, rounds=1 if "--quick" in sys.argv else 2), indent=2, sort_keys=True))
    elif "--plan-only" in sys.argv:
        print(json.dumps(plan_ms_per_run(250 if "--quick" in sys.argv else 2500), indent=2, sort_keys=True))
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=2, sort_keys=True))
