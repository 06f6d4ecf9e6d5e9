"""The whole-run metrics of sil/run/metrics.py as they were before the chunked pass (kept verbatim as
the reference of tests/test_metrics_chunked.py: every column of the run at once)."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from rovertrac.model.full import input_matrix
from rovertrac.model.tracking import Q_NAMES, inclusion_jacobian, null_basis
from rovertrac.params import RoverParams
from rovertrac.wheels import WHEELS
from sil.scenario.adapters import force_filter_description
from sil.data.derived import normal_source
from sil.scenario import Scenario

__all__ = ["summarize", "slip_events", "moving_average", "EXCLUDED_FROM_DETERMINISM"]

# Keys that depend on the wall clock (left out when two runs are compared for determinism).
EXCLUDED_FROM_DETERMINISM = (("sim", "wall_s"), ("sim", "realtime_factor"))


def _f(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _nanmax(a: np.ndarray) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _nanmin(a: np.ndarray) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.min()) if a.size else None


def _nanrms(a: np.ndarray) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else None


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (shorter at the ends)."""
    x = np.asarray(x, float)
    if n <= 1 or x.size == 0:
        return x.copy()
    k = np.ones(n)
    num = np.convolve(np.nan_to_num(x), k, mode="same")
    den = np.convolve(np.isfinite(x).astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs (stop exclusive) of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def event_runs(t: np.ndarray, mask: np.ndarray, min_duration_s: float) -> list[tuple[int, int]]:
    """Index runs ``(a, b)`` (samples ``a .. b-1``) of ``mask`` lasting at least ``min_duration_s``.

    A run ends at the next sample's time ``t[b]`` (or the last sample's time when it reaches
    the end of the data).
    """
    out = []
    n = len(t)
    for a, b in _runs(mask):
        t0 = float(t[a])
        t1 = float(t[b]) if b < n else float(t[-1])
        if t1 - t0 >= min_duration_s - 1e-12 and (t1 > t0 or min_duration_s == 0):
            out.append((int(a), int(b)))
    return out


def slip_events(t: np.ndarray, mask: np.ndarray, min_duration_s: float) -> list[tuple[float, float]]:
    """(t_start, t_end) of the runs of :func:`event_runs`."""
    n = len(t)
    return [(float(t[a]), float(t[b]) if b < n else float(t[-1])) for a, b in event_runs(t, mask, min_duration_s)]


def _col(cols: Mapping[str, np.ndarray], name: str, n: int) -> np.ndarray:
    v = cols.get(name)
    return np.asarray(v, float) if v is not None else np.full(n, np.nan)


def _est_stats(est: np.ndarray, true: np.ndarray, mask: np.ndarray, rel_floor_N: float = 0.0,
               base: np.ndarray | None = None) -> dict[str, Any]:
    """rmse, bias, rel_rmse = rmse / rms(true) over the rows of ``mask`` (columns pooled).

    ``rel_rmse`` is None with ``rel_rmse_na`` naming the reason when rms(true) is below
    ``rel_floor_N`` (a near-zero denominator: e.g. the lateral force on a straight line)."""
    est, true = np.asarray(est, float), np.asarray(true, float)
    if est.ndim == 1:
        est, true = est[:, None], true[:, None]
    ok = mask[:, None] & np.isfinite(est) & np.isfinite(true)
    if not ok.any():
        return {"rmse_N": None, "bias_N": None, "rel_rmse": None, "rms_true_N": None, "samples": 0,
                "rel_rmse_na": "no samples", **_skill(None, None, None, None, None, rel_floor_N)}
    d = (est - true)[ok]
    rmse = float(np.sqrt(np.mean(d * d)))
    rms_true = float(np.sqrt(np.mean(true[ok] ** 2)))
    out = {"rmse_N": rmse, "bias_N": float(np.mean(d)), "rms_true_N": rms_true, "samples": int(ok.sum())}
    if rms_true > rel_floor_N and rms_true > 0.0:
        out["rel_rmse"] = rmse / rms_true
    else:
        out["rel_rmse"] = None
        out["rel_rmse_na"] = (f"not applicable: rms of the true force {rms_true:.3g} N is below the floor "
                              f"{rel_floor_N:.3g} N (REL_FLOOR_FRACTION of a static wheel load)")
    out.update(_skill(est, true, ok, base, rmse, rel_floor_N))
    return out


def _skill(est, true, ok, base, rmse, floor):
    """baseline_rmse_N, skill, rms_dynamic_N, dynamic_rel_rmse over the rows ``ok`` (whole run at once)."""
    if rmse is None:
        return {"baseline_rmse_N": None, "skill": None, "rms_dynamic_N": None, "dynamic_rel_rmse": None}
    ss = 0.0  # Σ over columns of Σ (x − mean)², from values shifted by the column's first (exact 0 for a steady force)
    for j in range(true.shape[1]):
        x = true[ok[:, j], j]
        if x.size:
            dx = x - x[0]
            ss += float(np.sum(dx * dx) - np.sum(dx) ** 2 / x.size)
    rms_dyn = float(np.sqrt(max(ss, 0.0) / int(ok.sum())))
    brmse = None
    if base is not None:
        b = np.asarray(base, float).reshape(true.shape)
        okb = ok & np.isfinite(b)
        brmse = float(np.sqrt(np.mean((b - true)[okb] ** 2))) if okb.any() else None
    return {"baseline_rmse_N": brmse, "skill": (1.0 - rmse / brmse) if brmse else None, "rms_dynamic_N": rms_dyn,
            "dynamic_rel_rmse": rmse / rms_dyn if rms_dyn > floor else None}


# Relative errors are not applicable (null + reason) where the rms of the true force is below
# this fraction of the mean static wheel load m_total g / 6 (2.3 N for the Table 5.2 rover): the
# lateral force on a straight line, a wheel that barely drives.
REL_FLOOR_FRACTION = 0.01
PHASES = ("all", "straight", "turning", "slip")


def estimation_metrics(scenario: Scenario, cols: Mapping[str, np.ndarray], slipping: np.ndarray,
                       plant: Any = None) -> dict[str, Any]:
    """The ``estimation`` block of summary.json (definitions in the module docstring).

    Truth of row i (:mod:`sil.run.loop`): ``truth.force`` = the contact force of the first physics
    step of the hold interval that row i's torque drives, solved at the state the controller
    measured with that torque (the same state and torque as the estimate: the main figures);
    ``truth.force_f`` = the mean over the physics steps of that hold interval (the block
    ``hold_mean_truth``: what the torque does over its whole interval). Rows left out:
    the last row (it commands no hold), rows with ``t`` below the plant's truth window (the
    first physics step and the filling of the per-step truth ring: ``output.truth_filter_s`` on
    the twin, one hold on the ideal plant) and rows where a wheel is out of contact. Phases:
    ``all`` (no slip), ``straight`` / ``turning`` (|δp| of the measurement below / at or above
    the allocator's mode threshold, no slip) and ``slip`` (rows inside a slip event, reported
    separately and left out of the others).
    """
    from rovertrac.distribution import AllocationOptions

    spec = scenario.spec
    t = np.asarray(cols.get("t", np.zeros(0)), float)
    n = t.size
    hold_s = spec.sim.physics_per_control * spec.sim.dt_s
    aligned = spec.plant != "ideal"
    last = np.ones(n, bool)
    first = np.ones(n, bool)
    for w in WHEELS:
        last &= _col(cols, f"truth.contact.{w}", n) > 0.5
        first &= (_col(cols, f"truth.force.{w}.normal", n) > 0.0) if aligned else True
    if not aligned:
        first = last
    touch = np.flatnonzero(first & last & (t >= hold_s - 1e-9))
    t_touch = float(t[touch[0]]) if touch.size else None
    valid = first & (np.arange(n) >= (touch[0] if touch.size else n))
    if n:
        valid[-1] = False
    slip = np.asarray(slipping, bool)[:n] if n else np.zeros(0, bool)
    if aligned and n:
        slip = np.concatenate([[False], slip[:-1]])  # the row before's readout: the state the truth starts from
    thr = AllocationOptions().steer_threshold
    dp = np.abs(_col(cols, "meas.steer.FL", n))
    masks = {"all": valid & ~slip, "straight": valid & ~slip & (dp < thr), "turning": valid & ~slip & (dp >= thr),
             "slip": valid & slip}
    p = scenario.params
    floor = REL_FLOOR_FRACTION * (p.inertia.mr + 6.0 * p.inertia.mw) * p.inertia.gu / 6.0

    def stack(fmt):
        return np.stack([_col(cols, fmt.format(w=w), n) for w in WHEELS], axis=1) if n else np.zeros((0, 6))

    from rovertrac.estimation import normal_force_model, normal_to_wheels

    kw = normal_to_wheels(normal_force_model(p).k)
    nb = np.tile(kw, (n, 1))
    tq = stack("cmd.tau_wheels.{w}")
    if spec.controller.torque_limit_Nm is not None:
        tq = np.clip(tq, -spec.controller.torque_limit_Nm, spec.controller.torque_limit_Nm)
    lb = tq / p.geometry.Rw
    mt = p.inertia.mr + 6 * p.inertia.mw
    ay = _col(cols, "meas.accel.y", n)
    ab = np.stack([mt * ay * (kw[0] + kw[1]) / kw.sum(), mt * ay * (kw[2] + kw[3]) / kw.sum()], axis=1)
    nh, lh = stack("ctrl.n_hat.{w}"), stack("ctrl.lambda_hat.long_{w}")
    ah = np.stack([_col(cols, "ctrl.lambda_hat.lat_front", n), _col(cols, "ctrl.lambda_hat.lat_centre", n)], axis=1)

    def truths(src):
        nt, lt = stack(f"truth.{src}.{{w}}.normal"), stack(f"truth.{src}.{{w}}.long")
        at = np.stack([_col(cols, f"truth.{src}.FL.lat", n) + _col(cols, f"truth.{src}.FR.lat", n),
                       _col(cols, f"truth.{src}.CL.lat", n) + _col(cols, f"truth.{src}.CR.lat", n)], axis=1)
        return nt, lt, at

    def block(mask, src="force", per_wheel=True):
        nt, lt, at = truths(src)
        out = {"normal": _est_stats(nh, nt, mask, floor, nb), "longitudinal": _est_stats(lh, lt, mask, floor, lb),
               "lateral": _est_stats(ah, at, mask, floor, ab), "samples": int(mask.sum())}
        if per_wheel:
            out["per_wheel"] = {w: {"normal": _est_stats(nh[:, j], nt[:, j], mask, floor, nb[:, j]),
                                    "longitudinal": _est_stats(lh[:, j], lt[:, j], mask, floor, lb[:, j])}
                                for j, w in enumerate(WHEELS)}
            out["per_axle_lateral"] = {a: _est_stats(ah[:, j], at[:, j], mask, floor, ab[:, j])
                                       for j, a in enumerate(("front", "centre"))}
        return out

    est: dict[str, Any] = {
        "truth": ("truth.force: the contact force of the first physics step of the hold interval that the row's "
                  "torque drives, solved at the state the controller measured with that torque (the same state and "
                  f"torque as the estimate); hold_mean_truth: against truth.force_f, the mean over the "
                  f"{spec.sim.physics_per_control} physics steps ({hold_s:g} s) of that hold interval"),
        "truth_step": "the first physics step of the row's hold (output.truth_filter_s >= one hold is enforced)",
        "excluded": (f"the last row (no hold), rows before every wheel has touched down for a whole hold and rows "
                     f"with t < {hold_s:g} s (one hold: the first physics step), rows with a wheel out of contact at "
                     "the truth's step; slip rows only in phase 'slip'"),
        "rows": {"contact_step": ("the truth's own physics step (truth.force normal > 0)" if aligned else
                                  "the ideal plant's one state per row (truth.contact)"),
                 "slip_step": ("truth.slip of the row before (the readout at the state the row's truth starts from)"
                               if aligned else "the row's own"),
                 "startup_end_t_s": t_touch},
        "baselines": {"normal": "each wheel's static load k of (5.15) (lambda = 0, tau = 0)",
                      "longitudinal": "delivered torque over the wheel radius (cmd.tau_wheels within the torque limit) / Rw",
                      "lateral": "the axle's static-load share of m_total * meas.accel.y (body lateral balance)"},
        "rel_floor_N": floor,
        # the plant's own per-step truth filter (truth()'s force_wheel_filtered), whose ring the hold truth reads
        "plant_filter": force_filter_description(plant),
        "steer_threshold_rad": thr,
        "estimator": getattr(spec.controller, "estimator", None),
    }
    main = block(masks["all"])
    est.update({k: main[k] for k in ("normal", "longitudinal", "lateral", "per_wheel", "per_axle_lateral")})
    est["samples_no_slip"] = main["samples"]
    est["phases"] = {ph: block(m) for ph, m in masks.items()}
    est["hold_mean_truth"] = block(masks["all"], src="force_f", per_wheel=False)
    return est


def summarize(scenario: Scenario, cols: Mapping[str, np.ndarray], *, status: str, reason: str, wall_s: float,
              plant: Any = None, delay_steps: int = 0) -> dict[str, Any]:
    """The ``summary.json`` dict of one run (see the module docstring for every definition)."""
    spec = scenario.spec
    out_spec = spec.output
    t = np.asarray(cols.get("t", np.zeros(0)), float)
    n = t.size
    sim_t = float(t[-1]) if n else 0.0
    summary: dict[str, Any] = {
        "status": status,
        "reason": reason,
        "scenario": scenario.name,
        "variant": scenario.variant,
        "plant": spec.plant,
        "controller": {"tracking": spec.controller.tracking, "distribution": spec.controller.distribution,
                       "observer": spec.controller.observer},
        "sim": {"duration_s": sim_t, "steps": int(n), "physics_steps": int(max(n - 1, 0) * spec.sim.physics_per_control),
                "dt_s": spec.sim.dt_s, "control_rate_hz": spec.sim.control_rate_hz, "seed": spec.sim.seed,
                "sensor_delay_s": delay_steps / spec.sim.control_rate_hz,
                "wall_s": float(wall_s), "realtime_factor": (sim_t / wall_s) if wall_s > 0 else None},
    }
    # ---- tracking
    if "e_norm" in cols:
        en = np.asarray(cols["e_norm"], float)
    elif "ctrl.y.x" in cols and "ctrl.y_d.x" in cols:
        en = np.hypot(cols["ctrl.y_d.x"] - cols["ctrl.y.x"], cols["ctrl.y_d.y"] - cols["ctrl.y.y"])
    else:
        en = np.full(n, np.nan)
    after = en[t >= out_spec.settle_s] if n else en
    summary["tracking"] = {"output_error_max_m": _nanmax(en), "output_error_rms_m": _nanrms(en),
                           "output_error_max_after_settle_m": _nanmax(after), "settle_s": out_spec.settle_s}
    # ---- traction
    ideal = spec.plant == "ideal"
    thr, tmin = out_spec.slip_threshold_mps, out_spec.slip_min_duration_s
    events: list[dict[str, Any]] = []
    slipping = np.zeros(n, bool)
    per_wheel: dict[str, Any] = {}
    for w in WHEELS:
        mu_lat = _col(cols, f"mu.{w}.lat", n)
        lat_ok = np.nan_to_num(mu_lat) > 0
        wheel_slip = np.zeros(n, bool)
        for axis in ("long", "lat"):
            if ideal:
                u = _col(cols, f"util.{w}.{axis}", n)
                mask = np.nan_to_num(u) > 1.0
            else:
                s = _col(cols, f"truth.slip.{w}.{axis}", n)
                mask = np.abs(np.nan_to_num(s)) > thr
            if axis == "lat":
                mask &= lat_ok
            for a, b in event_runs(t, mask, tmin):
                events.append({"wheel": w, "axis": axis, "t_start_s": float(t[a]),
                               "t_end_s": float(t[b]) if b < n else float(t[-1])})
                wheel_slip[a:b] = True
        slipping |= wheel_slip
        contact = _col(cols, f"truth.contact.{w}", n) > 0.5
        N = _col(cols, f"truth.force_f.{w}.normal", n)
        per_wheel[w] = {
            "ratio_long_rms": _nanrms(_col(cols, f"ratio.{w}.long", n)),
            "ratio_lat_rms": _nanrms(np.where(lat_ok, _col(cols, f"ratio.{w}.lat", n), np.nan)),
            "utilization_peak": _nanmax(_col(cols, f"util.{w}", n)),
            "slip_time_s": float(np.sum(np.diff(t, append=t[-1])[wheel_slip])) if n else 0.0,
            "normal_min_N": _nanmin(np.where(contact, N, np.nan)),
            "normal_max_N": _nanmax(np.where(contact, N, np.nan)),
            "contact_fraction": float(contact.mean()) if n else None,
        }
    events.sort(key=lambda e: (e["t_start_s"], WHEELS.index(e["wheel"]), e["axis"]))
    first = events[0]["t_start_s"] if events else None
    a_fwd = forward_accel(cols, spec.sim.control_rate_hz)
    before = a_fwd[t < first] if first is not None else a_fwd
    lat_cols = ["ratio.front.lat", "ratio.centre.lat"]
    summary["traction"] = {
        "normal_force_source": ("true contact forces" if normal_source(cols) == "truth" else
                                "estimated n̂ (5.64)-(5.70): the plant has no normal forces"),
        "ratio_long_rms": _nanrms(np.concatenate([_col(cols, f"ratio.{w}.long", n) for w in WHEELS])) if n else None,
        "ratio_lat_rms": _nanrms(np.concatenate([_col(cols, c, n) for c in lat_cols])) if (n and lat_cols) else None,
        "utilization_peak": _nanmax(np.concatenate([_col(cols, f"util.{w}", n) for w in WHEELS])) if n else None,
        "slip_events": events,
        "first_slip_t_s": first,
        "slip_definition": (f"utilisation F/(mu N) > 1 (the ideal plant cannot slip) for >= {tmin:g} s" if ideal else
                            f"|true contact slip velocity| > {thr:g} m/s for >= {tmin:g} s; lateral only where mu_lat > 0"),
        "max_accel_before_slip_mps2": _nanmax(before),
        "per_wheel": per_wheel,
    }
    # ---- estimation (aligned truth, see estimation_metrics)
    summary["estimation"] = estimation_metrics(scenario, cols, slipping, plant=plant)
    # ---- distribution
    summary["distribution"] = _distribution(scenario, cols, n)
    return summary


def _distribution(scenario: Scenario, cols: Mapping[str, np.ndarray], n: int, max_rows: int = 2000) -> dict[str, Any]:
    """Null-space residual max |Br1 W τa| [N m] (Prop. 6.1) over up to ``max_rows`` evenly spaced
    steps, and how often the allocator was in each mode."""
    out: dict[str, Any] = {"nullspace_residual_max": None, "residual_rows": 0}
    tn = sorted((k for k in cols if k.startswith("ctrl.tau_null_thesis.")), key=lambda k: int(k.rsplit(".", 1)[1]))
    qk = [f"ctrl.q.{l}" for l in Q_NAMES]  # the Q1 coordinates (3.41)-(3.45)
    if tn and all(k in cols for k in qk) and n:
        rows = np.unique(np.linspace(0, n - 1, min(n, max_rows)).astype(int))
        r = nullspace_residual(scenario.params, np.stack([cols[k][rows] for k in qk], axis=1),
                               np.stack([cols[k][rows] for k in tn], axis=1))
        out["nullspace_residual_max"] = _nanmax(r)
        out["residual_rows"] = int(np.isfinite(r).sum())
    elif "ctrl.nullspace_residual" in cols:
        out["nullspace_residual_max"] = _nanmax(np.abs(cols["ctrl.nullspace_residual"]))
    mode = cols.get("ctrl.alloc.mode")
    if mode is not None and n:
        vals, counts = np.unique(np.asarray(mode, dtype=str), return_counts=True)
        out["mode_fraction"] = {str(v): float(c) / n for v, c in zip(vals, counts)}
    return out


def nullspace_residual(params: RoverParams, q_rows: np.ndarray, tau_null_rows: np.ndarray) -> np.ndarray:
    """|Br1(q) W τa| [N m] per row: the part of the allocator's torque that reaches the tracking
    dynamics on Q1 (3.8). Zero by Prop. 6.1 (ker Br2 ⊆ ker Br1). ``q_rows`` (n, 7) Q1
    coordinates, ``tau_null_rows`` (n, s) thesis order, s = 7 or 8."""
    q_rows = np.asarray(q_rows, float)
    tn = np.asarray(tau_null_rows, float)
    B_hat = input_matrix(tn.shape[1])
    out = np.full(len(q_rows), np.nan)
    for i, (q, t) in enumerate(zip(q_rows, tn)):
        if np.all(np.isfinite(q)) and np.all(np.isfinite(t)):
            Br = null_basis(params, q).T @ inclusion_jacobian(params, q).T @ B_hat  # (3.8)
            out[i] = float(np.max(np.abs(Br @ t)))
    return out


def forward_accel(cols: Mapping[str, np.ndarray], rate_hz: float, window_s: float = 0.1) -> np.ndarray:
    """Forward acceleration [m/s^2] of the body: d/dt of the measured base velocity projected on the heading."""
    t = np.asarray(cols.get("t", np.zeros(0)), float)
    if t.size < 3 or "meas.base_vel.x" not in cols:
        return np.full(t.size, np.nan)
    yaw = np.asarray(cols["meas.yaw"], float)
    v = np.cos(yaw) * cols["meas.base_vel.x"] + np.sin(yaw) * cols["meas.base_vel.y"]
    a = np.gradient(v, t)
    return moving_average(a, max(1, int(round(window_s * rate_hz))))
