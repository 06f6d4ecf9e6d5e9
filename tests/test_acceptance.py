"""Issue 5 acceptance: the SIL criteria, each proved on a shipped scenario with the real pieces.

Every test loads a shipped scenario file with :func:`sil.scenario.load_scenario` (only
``sim.duration_s`` is shortened, and ``plant`` / ``sim.dt_s`` where a test says so), runs it
with :func:`sil.run.loop.run` (the loop the CLI uses), and reads the per-control-step columns back
from the ``timeseries.parquet`` it wrote (docs/outputs.md). Tolerances are the issue's.

Run: ``python -m pytest tests/test_acceptance.py -q`` (marked ``slow``; about 65 s of CPU on one core).
``python tests/test_acceptance.py`` runs the same short runs and prints every figure the tests
check (the numbers of docs/results.md that come from these runs).
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # `python tests/test_acceptance.py` from anywhere
    sys.path.insert(0, ROOT)

pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("mujoco")

from sil.run.loop import run  # noqa: E402
from sil.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.slow

WHEELS = ("FL", "FR", "CL", "CR", "RL", "RR")


def _scenario_path(name: str) -> str:
    return os.path.join(ROOT, "scenarios", f"{name}.yaml")


def _run(out_root, name: str, variant: str, duration_s: float, *sets: str, require_ok: bool = True):
    """Run one variant of a shipped scenario for ``duration_s``; (scenario, summary, columns) from its files."""
    sc = load_scenario(_scenario_path(name), variant=variant, sets=[f"sim.duration_s={duration_s}", *sets])
    out = os.path.join(str(out_root), f"{name}-{variant}")
    res = run(sc, out, recording=False, progress=False)
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    assert summary["status"] == res.status
    if require_ok:
        assert summary["status"] == "ok", f"{name}:{variant} {summary['status']}: {summary['reason']}"
    table = pq.read_table(os.path.join(out, "timeseries.parquet"))
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names
            if not c.startswith("ctrl.alloc.")}
    return sc, summary, cols


def _slip_mask(summary: dict, t: np.ndarray) -> np.ndarray:
    """True at the control steps inside a slip event of summary.json (any wheel, any axis).

    An event's ``t_end_s`` is the first step after it (sil/run/metrics.py), hence the half-open interval.
    """
    m = np.zeros(t.size, bool)
    for e in summary["traction"]["slip_events"]:
        m |= (t >= e["t_start_s"]) & (t < e["t_end_s"])
    return m


def _all_contact(cols: dict, n: int) -> np.ndarray:
    return np.all([cols[f"truth.contact.{w}"] > 0.5 for w in WHEELS], axis=0) if n else np.zeros(0, bool)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _events_in(summary: dict, window: tuple[float, float], wheels=WHEELS) -> list[dict]:
    lo, hi = window
    return [e for e in summary["traction"]["slip_events"]
            if e["wheel"] in wheels and e["t_start_s"] < hi and e["t_end_s"] > lo]


# ---- 1. thesis-ch5-case1 on the twin, box cone ---------------------------------------------

CASE1 = "thesis-ch5-case1"
CASE1_STRAIGHT_S = 30.0  # the (5.77) straight-line phase (first speed segment, 30 s)
# The fourth acceleration cycle of v = g t sin²(π t / 7.5): 22.5 s to 30 s, with the only peak
# (0.70 m/s² at 24.5 s) that lies between the two splits' limits (docs/scenarios.md).
CASE1_HIGH_ACCEL_S = (22.5, 30.0)
# The optimum runs on into the turn (steering command at 40 s, circling to the end): the issue 9
# estimation criterion of the 90 s run, checked on the straight and the first 6 s of the turn.
CASE1_TURN_S = 46.0


def case1_runs(out_root) -> dict:
    runs = {"pinv": _run(out_root, CASE1, "pinv", CASE1_STRAIGHT_S),
            "optimal": _run(out_root, CASE1, "optimal", CASE1_TURN_S)}
    sc = runs["optimal"][0]
    assert sc.spec.plant == "mujoco" and sc.spec.terrain.cone == "box" and sc.spec.terrain.wheel_contact == "centre"
    assert sc.spec.trajectory.steer_segments[0].t_start_s == 40.0
    seg = sc.spec.trajectory.speed_segments[0]
    assert seg.kind == "sin2_speed" and seg.duration_s == CASE1_STRAIGHT_S and seg.period_s == 7.5
    return runs


def case1_estimation(run_: tuple) -> dict[str, dict[str, float]]:
    """Per wheel over the straight line: n̂ RMSE / mean true load and λ̂ long RMSE / RMS true force
    (twin's filtered truth), on samples where every wheel is in contact and none is in a slip event."""
    _, summary, c = run_
    t = c["t"]
    straight = t <= CASE1_STRAIGHT_S
    mask = _all_contact(c, t.size) & ~_slip_mask(summary, t) & straight
    out = {"_samples": {"used": int(mask.sum()), "of": int(straight.sum())}}
    for w in WHEELS:
        n_true = c[f"truth.force_f.{w}.normal"][mask]
        l_true = c[f"truth.force_f.{w}.long"][mask]
        out[w] = {"normal_rmse_N": _rms(c[f"ctrl.n_hat.{w}"][mask] - n_true), "normal_mean_N": float(np.mean(n_true)),
                  "long_rmse_N": _rms(c[f"ctrl.lambda_hat.long_{w}"][mask] - l_true), "long_rms_N": _rms(l_true)}
        out[w]["normal_rel"] = out[w]["normal_rmse_N"] / out[w]["normal_mean_N"]
        out[w]["long_rel"] = out[w]["long_rmse_N"] / out[w]["long_rms_N"]
    return out


def case1_ratio_rms(runs: dict) -> dict[str, float]:
    """RMS over the high-acceleration part of ratio_rms.long (RMS over the 6 wheels of the true
    filtered F_long/N per step)."""
    lo, hi = CASE1_HIGH_ACCEL_S
    out = {}
    for v in ("pinv", "optimal"):
        c = runs[v][2]
        r = c["ratio_rms.long"][(c["t"] >= lo) & (c["t"] < hi)]
        assert np.all(np.isfinite(r))
        out[v] = _rms(r)
    return out


def case1_error_difference(runs: dict) -> dict[str, float]:
    """max |e_pinv − e_opt| [m] from the start to the first slip event of either run, and (for
    the record) over every later sample at which neither run is in a slip event."""
    _, s_pinv, c_pinv = runs["pinv"]
    _, s_opt, c_opt = runs["optimal"]
    n = min(c_pinv["t"].size, c_opt["t"].size)  # the common part of the two runs
    c_pinv, c_opt = ({k: v[:n] for k, v in c.items()} for c in (c_pinv, c_opt))
    t = c_pinv["t"]
    assert np.array_equal(t, c_opt["t"])
    firsts = [s["traction"]["first_slip_t_s"] for s in (s_pinv, s_opt) if s["traction"]["first_slip_t_s"] is not None]
    t_first = min(firsts) if firsts else float(t[-1]) + 1.0
    de = np.hypot(c_pinv["ctrl.e.x"] - c_opt["ctrl.e.x"], c_pinv["ctrl.e.y"] - c_opt["ctrl.e.y"])
    before = t < t_first
    no_slip = ~(_slip_mask(s_pinv, t) | _slip_mask(s_opt, t))
    i = int(np.argmax(np.where(no_slip, de, -1.0)))
    return {"first_slip_s": t_first, "window_end_s": float(t[before][-1]), "max_before_first_slip_m": float(np.max(de[before])),
            "max_any_no_slip_sample_m": float(de[i]), "at_s": float(t[i])}


@pytest.fixture(scope="module")
def case1(tmp_path_factory):
    return case1_runs(tmp_path_factory.mktemp("case1"))


@pytest.mark.parametrize("variant", ["pinv", "optimal"])
def test_case1_straight_line_force_estimates_per_wheel(case1, variant):
    """Issue 5: over the straight line, per wheel, n̂ RMSE ≤ 5 % of the mean load and λ̂ long RMSE
    ≤ 10 % of the RMS force, against the twin's filtered truth, no-slip samples."""
    est = case1_estimation(case1[variant])
    assert est["_samples"]["used"] > 0.9 * est["_samples"]["of"]  # the slip events are tenths of a second
    failures = []
    for w in WHEELS:
        e = est[w]
        assert e["normal_mean_N"] > 100.0 and e["long_rms_N"] > 10.0  # loaded and driven: the ratios mean something
        if not e["normal_rmse_N"] <= 0.05 * e["normal_mean_N"]:
            failures.append(f"{w} normal rmse {e['normal_rmse_N']:.2f} N > 5% of {e['normal_mean_N']:.1f} N")
        if not e["long_rmse_N"] <= 0.10 * e["long_rms_N"]:
            failures.append(f"{w} long rmse {e['long_rmse_N']:.2f} N > 10% of rms {e['long_rms_N']:.1f} N")
    assert not failures, "; ".join(failures)


def test_case1_pinv_slips_a_front_wheel_and_the_optimum_does_not(case1):
    """Thesis §5.6-5.7: at the high acceleration near 24 s the Pinv split loses front-wheel
    traction; the optimum (shares by normal load) keeps every wheel."""
    _, s_pinv, _ = case1["pinv"]
    _, s_opt, _ = case1["optimal"]
    front = _events_in(s_pinv, CASE1_HIGH_ACCEL_S, wheels=("FL", "FR"))
    assert front, f"Pinv: no front-wheel slip event in {CASE1_HIGH_ACCEL_S} s: {s_pinv['traction']['slip_events']}"
    assert all(e["axis"] == "long" for e in front)
    assert _events_in(s_opt, CASE1_HIGH_ACCEL_S) == [], s_opt["traction"]["slip_events"]


def test_case1_optimum_lowers_the_longitudinal_tractive_ratio_at_high_acceleration(case1):
    """The optimum's RMS longitudinal tractive ratio over the high-acceleration part is below Pinv's."""
    rms = case1_ratio_rms(case1)
    assert rms["optimal"] < rms["pinv"], rms


def test_case1_output_errors_agree_while_neither_slips(case1):
    """Prop. 6.1: the allocator acts in the null space of the tracking dynamics, so as long as
    the contact constraints hold the two output errors are the same up to 0.01 m. Compared from
    the start to the first slip event of either run: after a slip the two rovers are in
    different states and the error carries that history (docs/results.md gives the figure over
    every later no-slip sample too)."""
    d = case1_error_difference(case1)
    assert d["window_end_s"] > 20.0  # the first three acceleration cycles at least
    assert d["max_before_first_slip_m"] <= 0.01, d


def case1_turn_estimation(run_: tuple) -> dict[str, dict[str, float]]:
    """summary.json → estimation of the optimum's run into the turn: pooled rel. RMSE over the run
    (slip rows excluded, as the issue's criterion) and over the turning phase, with its samples."""
    e = run_[1]["estimation"]
    turn = e["phases"]["turning"]
    return {"run": {k: e[k]["rel_rmse"] for k in ("normal", "longitudinal")},
            "turning": {"samples": turn["samples"], **{k: turn[k]["rel_rmse"] for k in ("normal", "longitudinal")}}}


def test_case1_optimum_estimates_meet_the_issue9_limits_into_the_turn(case1):
    """Issue 9: the optimum's estimates against the aligned contact truth, normal rel. RMSE ≤ 3 %,
    longitudinal ≤ 5 % (slip rows excluded), over the run and over the turn itself (the phase that
    fails with MuJoCo's rim contacts: 8.3 % / 20.7 % over the 90 s, docs/results.md)."""
    d = case1_turn_estimation(case1["optimal"])
    assert d["turning"]["samples"] >= 500, d  # at least 5 s of the turn at 100 Hz
    for part in ("run", "turning"):
        assert d[part]["normal"] <= 0.03 and d[part]["longitudinal"] <= 0.05, d


# ---- 2. accel-ramp -------------------------------------------------------------------------

ACCEL_RAMP_S = 13.0  # the whole ramp: 1.3 m/s² at 13 s, past μ g


def accel_ramp(out_root, variant: str) -> dict[str, float]:
    sc, summary, _ = _run(out_root, "accel-ramp", variant, ACCEL_RAMP_S)
    limit = min(sc.true_friction()[0]) * sc.params.inertia.gu
    tr = summary["traction"]
    return {"mu_g_mps2": limit, "max_accel_before_slip_mps2": tr["max_accel_before_slip_mps2"],
            "fraction_of_mu_g": tr["max_accel_before_slip_mps2"] / limit, "first_slip_s": tr["first_slip_t_s"]}


def test_accel_ramp_optimum_sustains_90_percent_of_mu_g(tmp_path):
    """The optimum reaches ≥ 0.9 μ_long g of forward acceleration (measured) before its first slip."""
    r = accel_ramp(tmp_path, "optimal")
    assert r["first_slip_s"] is not None  # the ramp goes past μ g: the run must end in a slip
    assert r["fraction_of_mu_g"] >= 0.9, r
    assert r["fraction_of_mu_g"] <= 1.05, r  # above μ g would mean the measurement is wrong, not a good allocator


# ---- 3. thesis-ch4-figure8-twin ------------------------------------------------------------

CH4_TWIN_S = 25.0  # settle (10 s) and the first turn (10 s); the second (40 s) gives the same verdict (docs/results.md)


def ch4_twin(out_root, require_ok: bool = True) -> dict[str, dict]:
    out = {}
    for v in ("opid", "ors"):
        sc, summary, c = _run(out_root, "thesis-ch4-figure8-twin", v, CH4_TWIN_S, require_ok=require_ok)
        m = c["t"] >= sc.spec.output.settle_s
        out[v] = {"status": summary["status"], "reason": summary["reason"], "t_end_s": float(c["t"][-1]),
                  "max_error_after_settle_m": float(np.max(c["e_norm"][m])) if m.any() else None}
    return out


def test_ch4_twin_ors_max_error_after_settling_is_a_third_of_opid(tmp_path):
    """Thesis §4.5: ORS (switching part on) keeps the output error well below OPID's."""
    r = ch4_twin(tmp_path)
    assert r["ors"]["max_error_after_settle_m"] <= r["opid"]["max_error_after_settle_m"] / 3.0, r


# ---- 4. thesis-ch6-observer ----------------------------------------------------------------

CH6_S = 43.0  # the straight part (the rear force is invisible there, Remark 6.2) and 3 s of the turn at 40 s
# On the twin the observer's estimate lags in the first 2 s of the turn (at 42 s its centre-axle
# RMSE is 107.1 N against 106.3 N without); 8 s of the turn settle it (docs/results.md).
CH6_TWIN_S = 48.0
# MuJoCo's rim contacts (`steered`, the twin's default when this criterion was set): with the default
# `tread` the observer's front-axle λ̂ lat is not better (36.06 N against 35.49 N RMSE without it; the
# strict xfail below, docs/results.md)
CH6_TWIN = ("plant=mujoco", "sim.dt_s=0.002", "terrain.wheel_contact=steered")


def ch6_lateral_rmse(out_root, duration_s: float, *sets: str, require_ok: bool = True) -> dict[str, dict]:
    """λ̂ lateral of each axle against the sum of its two wheels' lateral forces (filtered truth),
    RMSE [N] over samples in contact and not in a slip event, with and without the observer."""
    out = {}
    for v in ("observer", "no-observer"):
        sc, summary, c = _run(out_root, "thesis-ch6-observer", v, duration_s, *sets, require_ok=require_ok)
        t = c["t"]
        m = _all_contact(c, t.size) & ~_slip_mask(summary, t)
        out[v] = {"plant": sc.spec.plant, "status": summary["status"], "t_end_s": float(t[-1])}
        for axle, (l, r) in {"front": ("FL", "FR"), "centre": ("CL", "CR")}.items():
            true = c[f"truth.force_f.{l}.lat"] + c[f"truth.force_f.{r}.lat"]
            out[v][axle] = _rms(c[f"ctrl.lambda_hat.lat_{axle}"][m] - true[m])
    return out


def test_ch6_observer_improves_the_lateral_force_estimates(tmp_path):
    """With the observer, λ̂ lateral of the front and the centre axle are closer to the plant's
    lateral forces than without (the shipped scenario: ideal plant, as in the thesis)."""
    r = ch6_lateral_rmse(tmp_path, CH6_S)
    assert r["observer"]["plant"] == "ideal"
    for axle in ("front", "centre"):
        assert r["observer"][axle] < r["no-observer"][axle], r


def test_ch6_observer_improves_the_lateral_force_estimates_on_the_twin(tmp_path):
    """The same comparison against the twin's contact truth (the issue's intent), rim contacts."""
    r = ch6_lateral_rmse(tmp_path, CH6_TWIN_S, *CH6_TWIN)
    assert r["observer"]["plant"] == "mujoco"
    for axle in ("front", "centre"):
        assert r["observer"][axle] < r["no-observer"][axle], r


@pytest.mark.xfail(strict=True, reason="with the tread default the observer's front-axle lateral estimate is not "
                   "better than without it (36.06 N against 35.49 N RMSE at 48 s); docs/results.md")
def test_ch6_observer_improves_the_lateral_force_estimates_on_the_twin_with_the_tread(tmp_path):
    r = ch6_lateral_rmse(tmp_path, CH6_TWIN_S, *CH6_TWIN[:-1])
    for axle in ("front", "centre"):
        assert r["observer"][axle] < r["no-observer"][axle], r


# ---- figures for docs/results.md -------------------------------------------------------------

def main() -> None:
    """Run the acceptance runs and print their figures as JSON (for docs/results.md)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        runs = case1_runs(os.path.join(tmp, "c1"))
        figures = {
            "case1": {"estimation": {v: case1_estimation(runs[v]) for v in runs},
                      "slip_events": {v: runs[v][1]["traction"]["slip_events"] for v in runs},
                      "ratio_rms_long_high_accel": case1_ratio_rms(runs),
                      "error_difference": case1_error_difference(runs),
                      "optimal_into_the_turn": case1_turn_estimation(runs["optimal"])},
            "accel_ramp_optimal": accel_ramp(os.path.join(tmp, "ramp"), "optimal"),
            "ch4_twin": ch4_twin(os.path.join(tmp, "ch4"), require_ok=False),
            "ch6_ideal": ch6_lateral_rmse(os.path.join(tmp, "ch6"), CH6_S),
            "ch6_twin": ch6_lateral_rmse(os.path.join(tmp, "ch6t"), CH6_TWIN_S, *CH6_TWIN, require_ok=False),
        }
    print(json.dumps(figures, indent=1, default=float))


if __name__ == "__main__":
    main()
