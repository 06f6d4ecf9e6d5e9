#!/usr/bin/env python3
"""Speed and modelling-error measurements of the MuJoCo twin.

``run(quick)`` -> ``{"twin_steps_per_s": {...}}`` (merged by ``tools/bench.py``), measured side by
side in one run on the chapter-5 rover, dt 1 ms, zero torques after settling:

* ``bare``: plain ``mujoco.mj_step`` (default MuJoCo frames, no override);
* ``override_box`` / ``override_elliptic`` / ``override_pyramidal``: ``Twin.step`` with the
  wheel-frame friction override, truth filter off;
* ``box_with_truth``: ``Twin.step`` + ``Twin.truth()`` every step, 30 ms filter on (what the
  SIL recorder does);
* ``box_python_reference``: the same as ``override_box`` on the pure-Python override path;
* ``box_hold5_with_hold_truth``: a 5-step control hold as the SIL loop runs it today, five
  ``Twin.step`` then ``Twin.hold_truth(5)`` (30 ms filter on), in physics steps/s;
* ``box_step_hold5_with_hold_truth``: the same hold in one ``Twin.step_hold(..., 5)`` call.
* ``soil``: ``Twin.step`` on flat ``lunar-nominal`` soil (``terrain.soil.model: bekker``; the
  C soil step of ``sil/twin/_cstep.c``), 30 ms truth filter on, 10 N m on every wheel so that
  the rover rolls and presses its ruts; ``soil_python_reference``: the same on the Python path.
  ``twin_soil_over_bare`` is ``soil`` / ``bare`` measured interleaved (a block of each in turn,
  the median of the per-pair ratios), so that a machine whose load changes during the run
  affects both alike; ``twin_soil_over_bare_cpu`` is the same ratio in the process's CPU time
  (``time.process_time``: what the step costs, less disturbed by other processes than the wall clock). ``python tools/bench_twin.py --soil-profile`` says where the soil step's
  time goes (``--soil-profile --python``: the Python path, by cProfile).

Each figure is the median of several repeats. Pin to one core: ``taskset -c 0 python tools/bench_twin.py``.
``python tools/bench_twin.py --errors`` prints the modelling errors quoted in
``models/lunar_rover/README.md`` (static loads, sag, Ackermann residual, breakaway, drift, creep).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from rovertrac.params import builtin  # noqa: E402
from sil.twin import TwinTerrain, Twin, TwinSettings  # noqa: E402

Z6, Z2 = np.zeros(6), np.zeros(2)


def _rate(fn, n: int, reps: int) -> float:
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(n)
        out.append(n / (time.perf_counter() - t0))
    return float(statistics.median(out))


def run(quick: bool = False) -> dict:
    n, reps = (1000, 3) if quick else (5000, 7)
    p = builtin("thesis-ch5")
    twins = {
        "override_box": Twin(p, TwinSettings(cone="box", truth_filter_s=0.0)),
        "override_elliptic": Twin(p, TwinSettings(cone="elliptic", truth_filter_s=0.0)),
        "override_pyramidal": Twin(p, TwinSettings(cone="pyramidal", truth_filter_s=0.0)),
        "box_with_truth": Twin(p, TwinSettings(cone="box", truth_filter_s=0.03)),
        "box_python_reference": Twin(p, TwinSettings(cone="box", truth_filter_s=0.0), backend="python"),
    }
    bare = Twin(p, TwinSettings(cone="box", truth_filter_s=0.0))
    m, d = bare.model, bare.data
    for tw in list(twins.values()) + [bare]:
        for _ in range(300):
            tw.step(Z6, Z2)

    def run_bare(k):
        for _ in range(k):
            mujoco.mj_step(m, d)

    def run_twin(tw):
        def f(k):
            for _ in range(k):
                tw.step(Z6, Z2)
        return f

    def run_truth(tw):
        def f(k):
            for _ in range(k):
                tw.step(Z6, Z2)
                tw.truth()
        return f

    def run_hold(tw, k, one_call):
        def f(n):
            for _ in range(n // k):
                if one_call:
                    tw.step_hold(Z6, Z2, k)
                else:
                    for _ in range(k):
                        tw.step(Z6, Z2)
                tw.hold_truth(k)
        return f

    res = {"bare": _rate(run_bare, n, reps)}
    for key, tw in twins.items():
        res[key] = _rate(run_truth(tw) if key == "box_with_truth" else run_twin(tw), n if "python" not in key else n // 2, reps)
    hold = twins["box_with_truth"]
    res["box_hold5_with_hold_truth"] = _rate(run_hold(hold, 5, False), n, reps)
    res["box_step_hold5_with_hold_truth"] = _rate(run_hold(hold, 5, True), n, reps)
    soil = _soil_twin(p)
    soil_py = _soil_twin(p, backend="python")
    tau = np.full(6, SOIL_TORQUE_NM)

    def run_soil(tw):
        def f(k):
            for _ in range(k):
                tw.step(tau, Z2)
        return f

    # soil and bare interleaved: a block of each in turn, the ratio of each pair
    rs, rb, cs, cb = [], [], [], []
    for _ in range(reps):
        for fn, wall, cpu in ((run_bare, rb, cb), (run_soil(soil), rs, cs)):
            t0, c0 = time.perf_counter(), time.process_time()
            fn(n)
            wall.append(n / (time.perf_counter() - t0))
            cpu.append(n / max(time.process_time() - c0, 1e-9))
    res["soil"] = float(statistics.median(rs))
    res["soil_python_reference"] = _rate(run_soil(soil_py), max(n // 20, 50), max(reps // 2, 1))
    ratio = statistics.median(a / b for a, b in zip(rs, rb))
    ratio_cpu = statistics.median(a / b for a, b in zip(cs, cb))
    return {"twin_steps_per_s": {k: round(v) for k, v in res.items()}, "twin_backend": twins["override_box"].backend,
            "twin_soil_backend": soil.soil.backend, "twin_soil_over_bare": round(ratio, 3),
            "twin_soil_over_bare_cpu": round(ratio_cpu, 3)}


SOIL_TORQUE_NM = 10.0  # [N m] per wheel in the soil benchmark: the rover rolls at a few cm/s and presses its ruts


def _soil_twin(p, backend: str = "auto"):
    from sil.twin.soil import SoilSettings

    tw = Twin(p, TwinSettings(cone="box", truth_filter_s=0.03, wheel_contact="centre",
                              soil=SoilSettings(model="bekker", settle_s=0.5)), backend=backend)
    for _ in range(500):
        tw.step(np.full(6, SOIL_TORQUE_NM), Z2)
    return tw


def soil_profile(n: int = 2000, python: bool = False) -> dict:
    """Where a soil step's time goes. C path (the default): the whole ``Twin.step`` and, timed on
    its own at the same state, each C part, as shares of the step (``rt_soil_compute`` = the law
    + the rut grid reads + the wheel frames and wrench, with no press; the law alone
    (``rt_soil_law`` for the six wheels); a press of all six ruts (as when every wheel is due;
    a wheel is due once it moved a quarter cell, every few steps); the rest is MuJoCo, the
    friction override, the contact exclusion and the per-step truth record). ``python``: the
    Python reference path by cProfile of ``n`` steps, the cumulative share of each part."""
    if not python:
        return _soil_profile_c(n)
    import cProfile
    import pstats

    tw = _soil_twin(builtin("thesis-ch5"), backend="python")
    tau = np.full(6, SOIL_TORQUE_NM)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(n):
        tw.step(tau, Z2)
    prof.disable()
    st = pstats.Stats(prof)
    total = max(st.total_tt, 1e-12)
    parts = {"mj_step1": "mj_step1", "mj_step2": "mj_step2", "friction override": "override.py:151(apply)",
             "soil: whole (wrench, exclusion)": "soil.py", "soil: Wong–Reece law": "wheel_forces",
             "soil: rut grid read": "sample", "soil: rut grid press": "press",
             "constraint rebuild": "rebuild_constraints", "per-step truth": "_record_truth"}
    out: dict = {"steps": n, "us_per_step": 1e6 * total / n}
    for label, key in parts.items():
        cum = 0.0
        for (fname, line, func), (cc, nc, tt, ct, callers) in st.stats.items():
            name = f"{os.path.basename(fname)}:{line}({func})"
            if key == "soil.py":
                hit = os.path.basename(fname) == "soil.py" and func == "apply"
            elif key.startswith("override.py"):  # by file and name (the line moves with edits)
                hit = os.path.basename(fname) == "override.py" and func == "apply"
            else:
                hit = key == func or key in name
            if hit:
                cum = max(cum, ct)
        out[label] = round(cum / total, 3)
    return out


def _soil_profile_c(n: int) -> dict:
    from rovertrac.terramechanics import V_EPS, slip_ratio

    tw = _soil_twin(builtin("thesis-ch5"))
    if tw.soil.backend != "c":
        raise SystemExit("the C soil step is not available here (ROVERTRAC_NO_C, or no compiler); use --python")
    tau = np.full(6, SOIL_TORQUE_NM)
    sc, d = tw.soil.c, tw.data
    reps = 5

    def per_call(fn, k):  # the fastest of the repeats: the least disturbed by other load on the machine
        best = math.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            fn(k)
            best = min(best, (time.perf_counter() - t0) / k)
        return best

    def steps(k):
        for _ in range(k):
            tw.step(tau, Z2)

    def holds(k):  # the SIL loop's way: 10 steps per call
        for _ in range(k // 10):
            tw.step_hold(tau, Z2, 10)

    t_step = per_call(steps, n)
    t_hold = per_call(holds, n)
    soil = tw.soil
    soil.memory = False  # the parts at a fixed state: no rut pressed while they are timed

    def compute(k):
        for _ in range(k):
            sc.compute(d)

    t_compute = per_call(compute, n)
    cols = soil.cols.copy()
    body = soil.wheel_body
    om = d.cvel[body][:, :3]
    axle = d.xmat[body][:, [1, 4, 7]]
    r_om = soil.r * np.einsum("ij,ij->i", om, axle)
    vx = soil.slip_vel[:, 0] + r_om  # slip_vel is v_x − r ω: the law's inputs rebuilt as compute has them
    s, _ = slip_ratio(vx, r_om)
    tb = soil.slip_vel[:, 1] / np.maximum(np.abs(vx), V_EPS)
    batch = 100  # the six wheels' states 100 times in one call: the ctypes call's cost spread thin
    z, s, tb = (np.tile(a, batch) for a in (cols[:, 0], s, tb))

    def law(k):
        for _ in range(k):
            sc.law(0, z, s, tb)

    t_law = per_call(law, max(n // batch, 5)) / batch
    grid = soil.grid.zp.copy()
    pressed = soil._pressed.copy()
    soil.memory = True

    def press_all(k):
        for _ in range(k):
            soil._pressed[:] = np.inf  # every wheel due
            sc.compute(d)

    t_press = per_call(press_all, max(n // 4, 10)) - t_compute
    soil.grid.zp[:] = grid
    soil._pressed[:] = pressed

    def share(t):
        return round(t / t_step, 3)

    return {"steps": n, "us_per_step (Twin.step)": round(1e6 * t_step, 2),
            "us_per_step (Twin.step_hold of 10)": round(1e6 * t_hold, 2),
            "soil: rt_soil_compute (law + grid reads + frames, wrench)": share(t_compute),
            "soil: Wong–Reece law (rt_soil_law, 6 wheels, fresh soil)": share(t_law),
            "soil: rut grid reads, frames, wrench (compute − law)": share(t_compute - t_law),
            "soil: a press of all six ruts (when due)": share(t_press),
            "rest: MuJoCo, override, exclusion, truth record, Python call (step − compute)": share(t_step - t_compute)}


def soil_rest(settle_s: float = 5.0, rest_s: float = 1.0) -> dict:
    """The rover at rest on flat lunar-nominal (dt 2 ms, set down for ``settle_s``): the sum of
    the soil normal forces against the weight and each wheel's sinkage against the quadrature
    for its own load at s = 0, at t = 0 and as the mean over the next ``rest_s`` (zero torques)."""
    from rovertrac.terramechanics import PRESETS, sinkage_for_load
    from sil.twin.soil import SoilSettings

    p = builtin("thesis-ch5")
    tw = Twin(p, TwinSettings(dt_s=0.002, wheel_contact="centre", soil=SoilSettings(model="bekker", settle_s=settle_s)))
    W = p.inertia.m_total * p.inertia.gu
    g = p.geometry

    def row(N, z):
        zq = sinkage_for_load(N, np.zeros(6), g.Rw, g.wheel_width, PRESETS["lunar-nominal"])
        return {"normal_sum_rel_err": float(N.sum() / W - 1), "normal_N": [round(float(x), 2) for x in N],
                "sinkage_mm": [round(1e3 * float(x), 3) for x in z], "quadrature_mm": [round(1e3 * float(x), 3) for x in zq],
                "sinkage_max_rel_err": float(np.max(np.abs(z - zq) / zq))}

    t0 = tw.truth()
    out = {"t0": row(t0.force_wheel[:, 2], t0.extra["soil"][:, 0])}
    N, z = [], []
    for _ in range(int(round(rest_s / 0.02))):
        tw.step_hold(Z6, Z2, 10)
        tr = tw.hold_truth(10)
        N.append(tr.force_wheel_filtered[:, 2].copy())
        z.append(tr.extra["soil"][:, 0].copy())
    out[f"mean_over_{rest_s:g}_s"] = row(np.mean(N, axis=0), np.mean(z, axis=0))
    return out


# ---- modelling errors (README numbers) --------------------------------------------------------

def errors() -> dict:
    from rovertrac import estimation as est
    from sil.twin import mjcf
    from sil.twin.rig import WheelRig, cone_limit

    p = builtin("thesis-ch5")
    out: dict = {}
    nfm = est.normal_force_model(p)
    n_est = est.normal_to_wheels(est.normal_forces(nfm, p, 0.0, np.zeros(8), np.zeros(7)))
    for cone in ("box", "elliptic", "pyramidal"):
        tw = Twin(p, TwinSettings(cone=cone))
        for _ in range(3000):
            tw.step(Z6, Z2)
        tr = tw.truth()
        n = tr.force_wheel_filtered[:, 2]
        W = p.inertia.m_total * p.inertia.gu
        st = mjcf.static_state(p)
        out[f"static_{cone}"] = {
            "normal_N": [round(x, 3) for x in n], "estimate_5_15_N": [round(x, 3) for x in n_est],
            "max_rel_err": float(np.max(np.abs(n - n_est) / n_est)), "sum_rel_err": float(n.sum() / W - 1),
            "chassis_z_m": float(tw.data.qpos[2]), "home_z_m": p.geometry.Rw,
            "susp_m": [round(float(x), 7) for x in tw.data.qpos[tw._susp_q]],
            "susp_theory_m": [round(float(x), 7) for x in st.qsusp_m]}
    # Ackermann: sweep the port angle over +/- 0.62 rad while rolling
    tw = Twin(p, TwinSettings(truth_filter_s=0.0))
    T, res = 4.0, []
    for k in range(int(T / tw.dt)):
        s = tw.sensors()
        dref = 0.62 * math.sin(2 * math.pi * k * tw.dt / T)
        tw.step(np.full(6, 5.0), np.array([600.0 * (dref - s.steer_angle[0]) - 60.0 * s.steer_rate[0], 0.0]))
        res.append(abs(tw.ackermann_residual()))
    xs = np.linspace(-0.6, 0.6, 121)
    fixed = mjcf.ackermann_polycoef(p)
    from rovertrac.model.full import ackermann
    out["ackermann"] = {"max_residual_refit_rad": max(res),
                        "fixed_quartic_max_err_rad": float(max(abs(np.polynomial.polynomial.polyval(x, fixed) - ackermann(p, x)[0]) for x in xs))}
    # breakaway: bisection of the sliding threshold on the one-wheel rig
    bk = {}
    for cone in ("box", "elliptic", "pyramidal"):
        for h in (0.0, 45.0, 90.0):
            rig = WheelRig(cone, 0.6, 1.2, math.radians(h))
            for a in (0.0, 30.0, 45.0, 60.0, 90.0):
                F = cone_limit(cone, 0.6, 1.2, rig.normal, math.radians(a))
                lo, hi = 0.9, 1.1
                for _ in range(7):
                    mid = 0.5 * (lo + hi)
                    v, _ = rig.push(math.radians(a), mid * F, settle_s=0.2, push_s=0.4)
                    lo, hi = (mid, hi) if v < 3e-3 else (lo, mid)
                bk[f"{cone}_h{int(h)}_a{int(a)}"] = round(0.5 * (lo + hi) - 1.0, 4)
    out["breakaway_rel_err"] = bk
    # spinning wheels: 15 N m per wheel on a mu 0.1 / 0.2 ground, 1-3 s
    from sil.twin import FrictionPatch

    tw = Twin(p, TwinSettings(friction_patches=(FrictionPatch(-50, 50, -50, 50, 0.1, 0.2),)))
    inc, raw, filt = [], [], []
    for k in range(3000):
        tw.step(np.full(6, 15.0), Z2)
        if k > 1000:
            tr = tw.truth()
            inc.append(tr.in_contact)
            raw.append(tr.force_wheel[:, 2])
            filt.append(tr.force_wheel_filtered[:, 2])
    inc, raw, filt = np.array(inc), np.array(raw), np.array(filt)
    s = tw.sensors()
    out["spinning_wheels"] = {"slip_long_m_per_s": [round(float(x), 2) for x in s.wheel_rate * p.geometry.Rw - s.base_vel_xy[0]],
                              "contact_fraction": [round(float(x), 2) for x in inc.mean(0)],
                              "raw_normal_max_N": [round(float(x)) for x in raw.max(0)],
                              "raw_normal_mean_N": [round(float(x), 1) for x in raw.mean(0)],
                              "filtered_normal_std_N": [round(float(x), 1) for x in filt.std(0)]}
    # drift and creep
    tw = Twin(p, TwinSettings(truth_filter_s=0.0))
    for _ in range(10000):
        tw.step(Z6, Z2)
    out["parked_drift_10s_m"] = float(np.linalg.norm(tw.sensors().base_xy))
    for cone in ("box", "elliptic", "pyramidal"):
        tw = Twin(p, TwinSettings(cone=cone, truth_filter_s=0.0, terrain=TwinTerrain(kind="incline", incline_deg=10.0)))
        s0 = tw.sensors()
        w0, d0 = s0.wheel_angle.copy(), s0.steer_angle[0]
        for k in range(6000):
            s = tw.sensors()
            if k == 3000:
                pa, ta = s.base_xy.copy(), s.t
            tw.step(-3000.0 * (s.wheel_angle - w0) - 100.0 * s.wheel_rate,
                    np.array([-2000.0 * (s.steer_angle[0] - d0) - 100.0 * s.steer_rate[0], 0.0]))
        s = tw.sensors()
        out[f"creep_10deg_{cone}_m_per_s"] = float(np.linalg.norm(s.base_xy - pa) / (s.t - ta))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--errors", action="store_true", help="print the modelling errors instead of the speeds")
    ap.add_argument("--soil-profile", action="store_true", help="print where the soil step's time goes")
    ap.add_argument("--python", action="store_true", help="with --soil-profile: the Python reference path")
    ap.add_argument("--soil-rest", action="store_true", help="print the rover at rest on soil against the quadrature")
    args = ap.parse_args(argv)
    print(json.dumps(soil_rest() if args.soil_rest else soil_profile(python=args.python) if args.soil_profile else errors() if args.errors else run(args.quick), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
