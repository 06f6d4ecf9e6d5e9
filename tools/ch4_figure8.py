#!/usr/bin/env python3
"""Thesis §4.5 reproduced: OPID against ORS on the ideal plant with all Ch. 4 uncertainties.

Table 4.1 (``builtin("thesis-ch4")``); desired trajectory: 0.18 m/s² forward acceleration for
100 s, then constant speed, with steering commands at 10 s and 40 s that make a figure
eight (same profile as ``scenarios/thesis-ch4-figure8.yaml``: the amplitude is not printed,
0.0465 rad gives one loop between the commands); ``q̂d(0) = [−L−l, −c, 0…]`` so y_d(0) = 0;
the rover starts at ``q̂(0) = [−L−l, −c+0.5, 0…]`` at rest, an output error of [0, 0.5] m.
8 inputs (both steering torques, (3.35)), minimum-norm distribution (5.8). The integral of
the error starts on the optimal manifold (Remark 4.4) for both laws.

Run: ``python tools/ch4_figure8.py`` (115 s ≈ 1.2 km of travel, plant and controller at
1 kHz; about two minutes). ``--duration``, ``--dt``, ``--control-dt`` change the run.
Prints the table of max and RMS output error after 15 s beside the thesis' figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rovertrac.controller import Controller, ControllerConfig  # noqa: E402
from rovertrac.params import RoverParams, builtin  # noqa: E402
from rovertrac.trajectory import build_trajectory, thesis_qhat0  # noqa: E402
from sil.plants.ideal import IdealPlant, IdealUncertainty  # noqa: E402

# §4.5.1 / scenarios/thesis-ch4-figure8.yaml
SPEED_SEGMENTS = ({"kind": "const_accel", "duration_s": 100.0, "accel_mps2": 0.18},)
STEER_SEGMENTS = (
    {"kind": "trapezoid", "t_start_s": 10.0, "rise_s": 1.0, "hold_s": 0.0, "fall_s": 1.0, "angle_rad": 0.0465},
    {"kind": "trapezoid", "t_start_s": 40.0, "rise_s": 1.0, "hold_s": 0.0, "fall_s": 1.0, "angle_rad": -0.093},
)
INITIAL_ERROR_M = (0.0, 0.5)
THESIS = {"opid": 0.2, "ors": 0.02}  # [m] max output error, §4.5.1 ("almost 0.2 m" / "near 2 cm")


def desired_trajectory(params: RoverParams, duration_s: float):
    """The Ch. 4 desired trajectory (module docstring)."""
    return build_trajectory(params, SPEED_SEGMENTS, STEER_SEGMENTS, t_end_s=duration_s, qhat0=thesis_qhat0(params),
                            dt_s=0.01)


def run_case(kind: str, duration_s: float = 115.0, dt_s: float = 1e-3, control_dt_s: float | None = None,
             uncertainty: IdealUncertainty = IdealUncertainty.all(), params: RoverParams | None = None,
             trajectory=None, settle_s: float = 15.0, keep_records: bool = False) -> dict:
    """Run the Ch. 4 case with law ``kind`` ("opid" | "ors" | "pid") and return metrics.

    Returns
    -------
    dict with ``t`` (k,) [s], ``e`` (k, 2) [m] output error, ``v_eq``, ``v_s``, ``v`` (k, 2),
    ``tau`` (k, 8) [N m] and scalars ``max_err_after_m``, ``rms_err_after_m`` (|e| for
    t ≥ settle_s), ``t_converge_s`` (first time |e| ≤ 5 % of |e(0)|), ``t_reach_s`` (first time from
    which |e| stays ≤ 2 % of |e(0)| for at least 2 s), ``distance_m``.
    """
    p = params if params is not None else builtin("thesis-ch4")
    traj = trajectory if trajectory is not None else desired_trajectory(p, duration_s)
    cdt = dt_s if control_dt_s is None else control_dt_s
    ratio = int(round(cdt / dt_s))
    if ratio < 1 or abs(ratio * dt_s - cdt) > 1e-12:
        raise ValueError("control_dt_s must be a whole multiple of dt_s")
    q0 = thesis_qhat0(p).copy()
    q0[0:2] += np.array(INITIAL_ERROR_M)  # at θ = 0, δp = 0 the output error equals the base offset
    plant = IdealPlant(p, dt=dt_s, n_inputs=8, uncertainty=uncertainty, qhat0=q0)
    ctrl = Controller(p, ControllerConfig(tracking=kind, n_inputs=8, dt=cdt), traj)
    n_ctrl = int(round(duration_s / cdt))
    state = ctrl.initial_state(plant.sensors())
    T = np.empty(n_ctrl)
    E = np.empty((n_ctrl, 2))
    VEQ = np.empty((n_ctrl, 2))
    VS = np.empty((n_ctrl, 2))
    V = np.empty((n_ctrl, 2))
    TAU = np.empty((n_ctrl, 8))
    XY = np.empty((n_ctrl, 2))
    records = [] if keep_records else None
    for k in range(n_ctrl):
        meas = plant.sensors()
        state, out = ctrl.step(state, meas)
        r = out.record
        T[k], E[k], VEQ[k], VS[k], V[k], TAU[k] = r["t"], r["e"], r["v_eq"], r["v_s"], r["v"], r["tau"]
        XY[k] = meas.base_xy
        if records is not None:
            records.append(r)
        for _ in range(ratio):
            plant.step(out.tau_wheels, out.tau_steer)
        if not np.all(np.isfinite(out.tau_wheels)) or np.hypot(*r["e"]) > 50.0:
            raise RuntimeError(f"{kind}: diverged at t = {r['t']:.3f} s (|e| = {np.hypot(*r['e']):.3g} m)")
    en = np.hypot(E[:, 0], E[:, 1])
    after = T >= settle_s
    e0 = en[0]
    below = np.flatnonzero(en <= 0.05 * e0)
    t_reach = float("nan")  # first t with |e| <= 2 % |e0| on [t, t + 2 s]
    big = np.flatnonzero(en > 0.02 * e0)
    for k in np.flatnonzero(en <= 0.02 * e0):
        nxt = big[big > k]
        if nxt.size == 0 or T[nxt[0]] - T[k] >= 2.0:
            t_reach = float(T[k])
            break
    res = {
        "kind": kind,
        "t": T, "e": E, "v_eq": VEQ, "v_s": VS, "v": V, "tau": TAU, "base_xy": XY,
        "max_err_after_m": float(en[after].max()) if after.any() else float("nan"),
        "rms_err_after_m": float(np.sqrt(np.mean(en[after] ** 2))) if after.any() else float("nan"),
        "t_converge_s": float(T[below[0]]) if below.size else float("nan"),
        "t_reach_s": t_reach,
        "distance_m": float(np.sum(np.hypot(*np.diff(XY, axis=0).T))),
        "duration_s": duration_s, "dt_s": dt_s, "control_dt_s": cdt,
    }
    if records is not None:
        res["records"] = records
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=115.0, help="[s] run length (115 s is about 1.2 km)")
    ap.add_argument("--dt", type=float, default=1e-3, help="[s] plant step (RK4)")
    ap.add_argument("--control-dt", type=float, default=None, help="[s] control period (default: --dt)")
    ap.add_argument("--settle", type=float, default=15.0, help="[s] errors are measured after this time")
    ap.add_argument("--inertia-model", choices=("kinematic", "printed"), default="kinematic",
                    help="uncertain inertia: exact kinematics (default) or (4.42) as printed (sil.plants.ideal)")
    ap.add_argument("--dissipative-rear", action="store_true",
                    help="rear lateral friction opposes the sliding (the printed (4.45) sign pushes)")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    args = ap.parse_args(argv)
    p = builtin("thesis-ch4")
    traj = desired_trajectory(p, args.duration)
    unc = IdealUncertainty.all(inertia_model=args.inertia_model, rear_lateral_dissipative=args.dissipative_rear)
    rows = {}
    for kind in ("opid", "ors"):
        t0 = time.perf_counter()
        r = run_case(kind, args.duration, args.dt, args.control_dt, uncertainty=unc, params=p, trajectory=traj,
                     settle_s=args.settle)
        r["wall_s"] = time.perf_counter() - t0
        rows[kind] = r
    keys = ("max_err_after_m", "rms_err_after_m", "t_converge_s", "t_reach_s", "distance_m", "wall_s")
    if args.json:
        print(json.dumps({k: {kk: rows[k][kk] for kk in keys} for k in rows}, indent=2))
        return 0
    print(f"Thesis §4.5 case, ideal plant with all Ch. 4 uncertainties, {args.duration:g} s, "
          f"plant dt {args.dt:g} s, control dt {args.control_dt or args.dt:g} s, inertia model {args.inertia_model}, "
          f"rear friction {'dissipative' if args.dissipative_rear else 'as printed'}")
    print(f"{'law':6s} {'max |e| after %gs [m]' % args.settle:>24s} {'RMS |e| [m]':>12s} {'thesis max [m]':>15s} "
          f"{'t(|e|<=5%e0) [s]':>18s} {'t reach 2% [s]':>16s} {'distance [m]':>13s} {'wall [s]':>9s}")
    for kind, r in rows.items():
        print(f"{kind.upper():6s} {r['max_err_after_m']:24.4f} {r['rms_err_after_m']:12.4f} {'~' + str(THESIS[kind]):>15s} "
              f"{r['t_converge_s']:18.2f} {r['t_reach_s']:16.2f} {r['distance_m']:13.0f} {r['wall_s']:9.1f}")
    ratio = rows["ors"]["max_err_after_m"] / rows["opid"]["max_err_after_m"]
    print(f"ORS/OPID max-error ratio: {ratio:.3f} (thesis about 0.1)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
