#!/usr/bin/env python3
"""Speed aims as ratios measured in one process (issue 22, item 2; merged by tools/bench.py as
area ``ratios``). Ratios of two figures measured side by side carry from machine to machine
where absolute times do not. ``run(quick)`` returns ``{"ratios": {name: {...}}}``, each with its
inputs, the aim, and ``median`` / ``p99`` over its samples:

* ``sil_over_bare`` (aim >= 0.30): the SIL real-time factor of case 1 (``thesis-ch5-case1``,
  optimum, with recording, 20 s; simulated time over the loop plus the final files, as
  ``sil_realtime_factor``) over the bare twin's real-time factor (``mujoco.mj_step`` of the same
  model at the same dt, zero controls, in the same process: simulated over wall time of a block
  of 2 simulated seconds before the first SIL run and after each, wall time as in the SIL's
  factor); one sample per SIL run, over the median bare factor.
* ``control_step_over_mj_step`` (aim <= 1.0): one ``ors_optimal_observer`` control step (the
  sequence of ``tools/bench_traction.py``, C core) over one bare ``mj_step`` of the case-1 model;
  passes of the two alternate, and each control step's time is a sample over the median
  ``mj_step`` of its pass (the median is the typical step, p99 its tail).
* ``per_step_logging_fraction`` (aim <= 0.05): the per-step appends and the chunk flushes
  (``timers["logging"]`` of :func:`sil.run.loop.run`) over the loop's wall time (``timers["wall"]``),
  one sample per SIL run. Unlike ``sil_logging_fraction`` it leaves out the once-per-run close,
  which the next ratio measures against what the libraries need. The writer thread's share is
  beside it, not in it: ``inputs.writer_thread_cpu_s`` (``timers["writer_cpu"]``, the CPU of the run
  writer's threads during the loop: the chunks' columns, part files and recording sends and the
  recording's opening) and ``inputs.with_writer_thread`` (the fraction with that CPU added to the
  loop thread's logging). Pinned to one core that CPU is wall time the steps lose, so the ratio
  alone understates the logging's share there; with a free second core it overlaps the steps.
* ``close_over_floor`` (aim <= 1.5): the once-per-run close (the last chunk, the Parquet merge,
  the metrics, the recording's close, the JSON: ``timers["writing"]``) over ``floor_sum_ms`` of
  ``tools/bench_sil.py --floors`` (Parquet write, part files, Rerun's data calls) of the same
  runs; one sample per SIL run.

The three SIL runs are those of ``bench_sil.floors`` (the SDK calls it times cost microseconds
against seconds). ``quick``: 5 s runs, shorter passes. ``python tools/bench_ratios.py [--quick]
[--tree DIR]`` prints the JSON; ``--tree DIR`` measures another checkout (e.g. the parent
commit's) with this script, in a fresh process. Pin to one core for steadier numbers:
``taskset -c 0 python tools/bench_ratios.py``. ``--budget`` prints where one control step of the
``sil_over_bare`` run goes against the bare steps of its denominator (:func:`budget`; with
``--tree DIR`` that of the other tree).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

AIMS = {"sil_over_bare": (">=", 0.30), "control_step_over_mj_step": ("<=", 1.0),
        "per_step_logging_fraction": ("<=", 0.05), "close_over_floor": ("<=", 1.5)}


def _dist(xs) -> dict:
    a = np.asarray(xs, float)
    return {"median": round(float(np.median(a)), 4), "p99": round(float(np.percentile(a, 99)), 4), "n": int(a.size)}


def _ratio(name: str, samples, **inputs) -> dict:
    op, aim = AIMS[name]
    d = _dist(samples)
    met = d["median"] >= aim if op == ">=" else d["median"] <= aim
    return {**d, "aim": f"{op} {aim}", "met": bool(met), "inputs": inputs}


def _bare_model():
    """(model, data) of the case-1 twin (the model and dt the SIL steps), settled for 300 steps."""
    import mujoco

    import bench_sil

    *_, load_scenario, adapters = bench_sil.layout()
    sc = load_scenario(bench_sil.SCENARIO, variant="optimal", sets=["sim.duration_s=1.0"])
    plant = adapters.build_plant(sc)
    m = plant.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(300):
        mujoco.mj_step(m, d)
    return m, d, sc.spec.sim.dt_s


def _mj_steps(m, d, n: int) -> float:
    """Median seconds of one bare ``mj_step`` over ``n`` steps, each timed (the median leaves out
    the steps another process interrupted)."""
    import mujoco

    step, perf = mujoco.mj_step, time.perf_counter
    ts = []
    for _ in range(n):
        t0 = perf()
        step(m, d)
        ts.append(perf() - t0)
    return float(np.median(ts))


def _mj_wall(m, d, n: int) -> float:
    """Wall seconds per bare ``mj_step`` over a block of ``n`` steps (what another process takes
    from it counts, as it does in the SIL run it is set against)."""
    import mujoco

    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n):
        step(m, d)
    return (time.perf_counter() - t0) / n


def sil_ratios(quick: bool, duration_s: float | None = None) -> dict:
    import bench_sil

    m, d, dt = _bare_model()
    n_bare = int(round(2.0 / dt))
    bare = [_mj_wall(m, d, n_bare)]
    keep: list[dict] = []
    duration = duration_s or (5.0 if quick else 20.0)
    fl = bench_sil.floors(duration_s=duration, reps=1 if quick else 3, keep=keep,
                          between=lambda: bare.append(_mj_wall(m, d, n_bare)))
    bare_rtf = [dt / s for s in bare]
    sil_rtf = [duration / (t["wall"] + t["writing"]) for t in keep]
    med_bare = statistics.median(bare_rtf)
    floor_ms = fl["floor_sum_ms"]
    return {
        "sil_over_bare": _ratio("sil_over_bare", [x / med_bare for x in sil_rtf],
                                sil_realtime_factor=[round(x, 2) for x in sil_rtf],
                                bare_realtime_factor=[round(x, 1) for x in bare_rtf],
                                bare_mj_step_us=round(1e6 * statistics.median(bare), 2), dt_s=dt, duration_s=duration),
        "per_step_logging_fraction": _ratio("per_step_logging_fraction", [t["logging"] / t["wall"] for t in keep],
                                            logging_s=[round(t["logging"], 4) for t in keep],
                                            writer_thread_cpu_s=[round(t.get("writer_cpu", float("nan")), 4) for t in keep],
                                            with_writer_thread=_dist([(t["logging"] + t.get("writer_cpu", float("nan")))
                                                                      / t["wall"] for t in keep]),
                                            flush_s=[round(t["flush"], 4) for t in keep],
                                            loop_wall_s=[round(t["wall"], 3) for t in keep]),
        "close_over_floor": _ratio("close_over_floor", [1e3 * t["writing"] / floor_ms for t in keep],
                                   close_ms=[round(1e3 * t["writing"], 1) for t in keep], floor_sum_ms=floor_ms,
                                   floors_ms=fl["sil_logging_floors_ms"]),
    }


def control_ratio(quick: bool) -> dict:
    import bench_traction
    from rovertrac.controller import Controller, ControllerConfig

    n = 400 if quick else 3000
    passes = 3 if quick else 5
    p, traj, meas, _ = bench_traction.recorded_sequence(n)
    ctrl = Controller(p, ControllerConfig(tracking="ors", distribution="optimal", observer=True, n_inputs=7), traj)
    m, d, _ = _bare_model()
    samples, ctrl_us, mj_us = [], [], []
    perf = time.perf_counter
    for _ in range(passes):
        st = ctrl.initial_state(meas[0])
        ts = []
        for k in range(n):
            t0 = perf()
            st, _o = ctrl.step(st, meas[k])
            ts.append(perf() - t0)
        mj = _mj_steps(m, d, n)
        samples += [t / mj for t in ts]
        ctrl_us += ts
        mj_us.append(mj)
    return {"control_step_over_mj_step": _ratio(
        "control_step_over_mj_step", samples, control_step_us=_dist(1e6 * np.asarray(ctrl_us)),
        mj_step_us=[round(1e6 * x, 2) for x in mj_us], compiled=bool(ctrl.compiled),
        compiled_reason=ctrl.compiled_reason)}


def budget(duration_s: float = 20.0, reps: int = 3) -> dict:
    """``--budget``: where one control step of ``sil_over_bare``'s SIL run goes, in µs, against the
    bare ``mj_step`` of its denominator (each figure the median of ``reps`` rounds, one process).

    * ``sil_us``: the loop's timers of :func:`sil.run.loop.run` (case 1, optimum, recording,
      ``duration_s``) over its control steps: ``physics`` (the twin's hold, its ``sensors()`` and
      the pose the recording draws), ``truth``, ``controller`` (with the desired trajectory),
      ``logging``, ``rest`` (the loop's wall less those: checks, the measurement channel, the
      progress bar) and ``close`` (the once-per-run close, spread over the steps).
    * ``twin_us``: the same run's commanded torques replayed open loop on a new twin with
      ``Twin.step_hold`` (the C hold: the contact override, the per-step truth record), and its
      ``sensors()``, each timed alone.
    * ``bare_us``: ``physics_per_control`` bare ``mj_step``s of the parked model
      (:func:`_bare_model`, as ``sil_over_bare`` times them) and of the replayed torques.

    ``bound_sil_over_bare`` is what ``sil_over_bare`` would read if everything but the C hold
    cost nothing: the hold's share of the floor that the Python around it leaves.

    * ``close_ms``: the close of those runs by parts (ms a run): ``data`` (``RunWriter.close_data``:
      the writer thread's last chunk and the recording's sends it still holds, then ``merge``, the
      Parquet merge), ``metrics`` (``summarize``), ``recording`` (``RunWriter.close``: the static
      scene, ``blueprint`` the ranged blueprint, the SDK's flush and close), ``files`` (the rest: the
      manifest and ``summary.json``, fsynced); ``all`` the whole close.
    * ``close_floor_ms``: ``floor_sum_ms`` of ``tools/bench_sil.py --floors`` (the Parquet write, the
      part files, the recording's data in the SDK). ``close_bound_over_floor`` is what
      ``close_over_floor`` would read if the merge and the recording's data cost no more than their
      floors: (floor + metrics + blueprint + files) / floor, the work of these outputs that the
      floors leave out.
    """
    import bench_sil
    from sil.run import metrics as run_metrics
    from sil.run import outputs as run_outputs
    from sil.view.recording import RrdWriter

    loop, _, _, _, load_scenario, adapters = bench_sil.layout()
    sc = load_scenario(bench_sil.SCENARIO, variant="optimal", sets=[f"sim.duration_s={duration_s}"])
    k = sc.spec.sim.physics_per_control
    m, d, _ = _bare_model()
    rows: dict[str, list[float]] = {}

    def put(key: str, v: float) -> None:
        rows.setdefault(key, []).append(v)

    spent: dict[str, float] = {}  # seconds in each part of the close of the run under way
    parts = (("data", run_outputs.RunWriter, "close_data"), ("merge", run_outputs, "merge_parts"),
             ("metrics", run_metrics, "summarize"), ("recording", run_outputs.RunWriter, "close"),
             ("blueprint", RrdWriter, "_send_ranged_blueprint"))
    with bench_sil.timed_calls(parts, spent), tempfile.TemporaryDirectory() as tmp:
        _budget_runs(loop, adapters, sc, k, m, d, tmp, reps, put, spent)
    floor = bench_sil.floors(duration_s, reps=3)["floor_sum_ms"]
    med = {key: round(statistics.median(v), 1) for key, v in rows.items()}
    out: dict = {"duration_s": duration_s, "physics_per_control": k, "reps": reps}
    for key, v in med.items():
        area, name = key.split(".")
        out.setdefault(area, {})[name] = v
    out["twin_hold_over_bare"] = round(med["twin_us.hold"] / med["bare_us.parked"], 2)
    out["sil_over_bare"] = round(med["bare_us.parked"] / med["sil_us.total"], 3)
    out["bound_sil_over_bare"] = round(med["bare_us.parked"] / med["twin_us.hold"], 3)
    c = out["close_ms"]
    out["close_floor_ms"] = floor
    out["close_bound_over_floor"] = round((floor + c["metrics"] + c["blueprint"] + c["files"]) / floor, 2)
    return out


def _budget_runs(loop: Any, adapters: Any, sc: Any, k: int, m: Any, d: Any, tmp: str, reps: int,
                 put: Callable[[str, float], None], spent: dict[str, float]) -> None:
    """The runs of :func:`budget` (the first of ``reps + 1`` warms up), each replayed on a new twin."""
    import mujoco
    import pyarrow.parquet as pq

    import bench_sil
    from rovertrac.wheels import WHEELS

    perf = time.perf_counter
    for r in range(reps + 1):  # the first round warms the imports, the C builds and the SDK
        bench_sil.fresh_run()
        tm: dict[str, float] = {}
        out = os.path.join(tmp, f"r{r}")
        spent.clear()
        loop.run(sc, out, recording=True, progress=False, timers=tm)
        close = dict(spent)
        n = int(tm["control_steps"])
        tab = pq.read_table(os.path.join(out, "timeseries.parquet"),
                            columns=[f"cmd.tau_wheels.{w}" for w in WHEELS] + ["cmd.tau_steer.FL", "cmd.tau_steer.FR"])
        U = np.column_stack([tab.column(i).to_numpy() for i in range(tab.num_columns)])
        plant = adapters.build_plant(sc)
        m2 = plant.model
        d2 = mujoco.MjData(m2)
        d2.qpos[:], d2.qvel[:] = plant.data.qpos, plant.data.qvel
        mujoco.mj_forward(m2, d2)
        tw, ts = np.empty(6), np.empty(2)
        hold = sens = bare_driven = 0.0
        for u in U[:-1]:
            tw[:], ts[:] = u[:6], u[6:]
            t0 = perf()
            plant.step_hold(tw, ts, k)
            t1 = perf()
            plant.sensors()
            t2 = perf()
            plant.hold_truth(k)
            d2.ctrl[:6] = tw
            d2.ctrl[6:] = ts[: m2.nu - 6]
            t3 = perf()
            for _ in range(k):
                mujoco.mj_step(m2, d2)
            bare_driven += perf() - t3
            hold += t1 - t0
            sens += t2 - t1
        if r == 0:
            continue
        steps = len(U) - 1
        bare = _mj_wall(m, d, steps * k) * k
        timed = tm["physics"] + tm["truth"] + tm["controller"] + tm["logging"]
        for key, v in (("physics", tm["physics"]), ("truth", tm["truth"]), ("controller", tm["controller"]),
                       ("logging", tm["logging"]), ("rest", tm["wall"] - timed), ("close", tm["writing"])):
            put("sil_us." + key, 1e6 * v / n)
        put("sil_us.total", 1e6 * (tm["wall"] + tm["writing"]) / n)
        put("twin_us.hold", 1e6 * hold / steps)
        put("twin_us.sensors", 1e6 * sens / steps)
        put("bare_us.parked", 1e6 * bare)
        put("bare_us.driven", 1e6 * bare_driven / steps)
        for part in ("data", "merge", "metrics", "recording", "blueprint"):
            put("close_ms." + part, 1e3 * close.get(part, 0.0))
        put("close_ms.files", 1e3 * (tm["writing"] - close.get("data", 0.0) - close.get("metrics", 0.0)
                                     - close.get("recording", 0.0)))
        put("close_ms.all", 1e3 * tm["writing"])


def run(quick: bool = False) -> dict:
    out = {"ratios": {**control_ratio(quick), **sil_ratios(quick)}}
    import sil

    out["ratios"]["tree"] = os.path.dirname(os.path.dirname(os.path.abspath(sil.__file__)))  # the sil/ measured
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tree", help="measure this checkout's sil/ and rovertrac/ (in a fresh process)")
    ap.add_argument("--budget", action="store_true", help="where a control step goes against bare mj_step (budget())")
    a = ap.parse_args(argv)
    if a.tree:  # --budget too: both measure the other tree's code
        env = dict(os.environ, ROVERTRAC_BENCH_TREE=os.path.abspath(a.tree), PYTHONPATH=os.path.abspath(a.tree))
        return subprocess.run([sys.executable, os.path.abspath(__file__), *(["--quick"] if a.quick else []),
                               *(["--budget"] if a.budget else [])], env=env, cwd=os.path.abspath(a.tree)).returncode
    if a.budget:
        print(json.dumps(budget(5.0 if a.quick else 20.0, 1 if a.quick else 3), indent=2, sort_keys=True))
        return 0
    print(json.dumps(run(a.quick), indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
