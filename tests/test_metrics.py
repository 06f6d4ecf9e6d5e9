"""Summary metrics: slip events, breakaway at mu N, estimation statistics, utilisation per cone."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402

from rovertrac.wheels import WHEELS  # noqa: E402
from sil.run.loop import run  # noqa: E402
from sil.run.metrics import slip_events  # noqa: E402
from sil.data.derived import derive  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402

BASE = {"name": "metrics-test", "plant": "mujoco", "rover": {"set": "thesis-ch5"},
        "sim": {"duration_s": 14.0, "dt_s": 0.002, "control_rate_hz": 100.0},
        "output": {"recording": False, "slip_threshold_mps": 0.02, "slip_min_duration_s": 0.05}}


def test_slip_event_boundaries_and_min_duration():
    t = np.arange(20) * 0.1
    m = np.zeros(20, bool)
    m[2:5] = True  # 0.2 .. 0.5 (3 samples, 0.3 s)
    m[8] = True  # 0.8 .. 0.9 (0.1 s)
    m[17:] = True  # 1.7 .. end 1.9
    assert slip_events(t, m, 0.0) == [(pytest.approx(0.2), pytest.approx(0.5)), (pytest.approx(0.8), pytest.approx(0.9)),
                                      (pytest.approx(1.7), pytest.approx(1.9))]
    assert slip_events(t, m, 0.15) == [(pytest.approx(0.2), pytest.approx(0.5)), (pytest.approx(1.7), pytest.approx(1.9))]


def _ramp(normal=None, jerk=0.1):
    sc = resolve(BASE)
    plant = LinePlant(sc.params, sc.spec.sim.dt_s, normal=normal)
    ctrl = RampController(sc.params, jerk=jerk, n_static=plant.N.copy())
    return sc, run(sc, None, plant=plant, controller=ctrl, progress=False)


def test_equal_loads_equal_torques_break_away_at_mu_g():
    """Six equal loads and equal torques: every wheel breaks away together when F = mu N, i.e.
    at a forward acceleration of mu g (the wheel inertia is inside the torque)."""
    sc, res = _ramp()
    tr = res.summary["traction"]
    mu_g = 0.6 * sc.params.inertia.gu
    assert tr["first_slip_t_s"] is not None
    first = {e["wheel"] for e in tr["slip_events"] if e["t_start_s"] == tr["first_slip_t_s"]}
    assert first == set(WHEELS)
    # the measured acceleration is a 0.1 s moving average of a ramp of 0.1 m/s^3: 1 % of mu g
    assert tr["max_accel_before_slip_mps2"] == pytest.approx(mu_g, rel=0.03)
    assert tr["utilization_peak"] == pytest.approx(1.0, abs=1e-9)  # Coulomb: never above mu N


def test_lightest_wheel_slips_first_at_its_own_limit():
    """Front wheels carry 2/3 of the mean load: with equal torques they break away first, when
    M a / 6 = mu N_front, i.e. a = (2/3) mu g."""
    sc = resolve(BASE)
    m, gu = sc.params.inertia.m_total, sc.params.inertia.gu
    mean = m * gu / 6
    normal = np.array([2 / 3, 2 / 3, 1.0, 1.0, 4 / 3, 4 / 3]) * mean
    _, res = _ramp(normal=normal)
    tr = res.summary["traction"]
    first = [e for e in tr["slip_events"] if e["t_start_s"] == tr["first_slip_t_s"]]
    assert {e["wheel"] for e in first} == {"FL", "FR"}
    assert tr["max_accel_before_slip_mps2"] == pytest.approx(2 / 3 * 0.6 * gu, rel=0.03)
    pw = tr["per_wheel"]
    assert pw["FL"]["slip_time_s"] > pw["RL"]["slip_time_s"]


def _cols(n=5, **over):
    cols = {"t": np.arange(n) * 0.01, "truth.base.x": np.zeros(n), "truth.base.y": np.zeros(n),
            "truth.base.yaw": np.zeros(n)}
    for w in WHEELS:
        cols[f"truth.force_f.{w}.long"] = np.full(n, 30.0)
        cols[f"truth.force_f.{w}.lat"] = np.full(n, 40.0)
        cols[f"truth.force_f.{w}.normal"] = np.full(n, 100.0)
        for a, v in (("long", 30.0), ("lat", 40.0), ("normal", 100.0)):  # first step of the hold: the same
            cols[f"truth.force.{w}.{a}"] = np.full(n, v)
        cols[f"truth.contact.{w}"] = np.ones(n)
    cols.update(over)
    return cols


@pytest.mark.parametrize("cone, expect", [("box", max(0.3 / 0.6, 0.4 / 1.2)),
                                          ("elliptic", float(np.hypot(0.3 / 0.6, 0.4 / 1.2))),
                                          ("pyramidal", 0.3 / 0.6 + 0.4 / 1.2)])
def test_utilisation_follows_the_cone(cone, expect):
    sc = resolve(deep_merge(BASE, {"terrain": {"cone": cone}}))
    d = derive(_cols(), sc)
    np.testing.assert_allclose(d["util.FL"], expect)
    np.testing.assert_allclose(d["util.RL"], 0.3 / 0.6)  # rear mu_lat = 0: longitudinal only
    np.testing.assert_allclose(d["ratio.front.lat"], 0.4)  # (40 + 40) / (100 + 100)


def test_friction_patch_changes_the_limit_under_the_wheel():
    sc = resolve(deep_merge(BASE, {"terrain": {"patches": [{"x_m": [0.5, 2.0], "y_m": [-5.0, 5.0], "mu_long": 0.3}]}}))
    d = derive(_cols(), sc)  # body origin at 0: FL, FR (x = 1) on the patch, CL..RR off it
    np.testing.assert_allclose(d["mu.FL.long"], 0.3)
    np.testing.assert_allclose(d["mu.CL.long"], 0.6)
    np.testing.assert_allclose(d["util.FL.long"], 1.0)


def test_estimation_statistics_over_no_slip_samples():
    from sil.run.metrics import summarize

    sc = resolve(BASE)
    n = 50
    cols = _cols(n)
    for w in WHEELS:
        cols[f"ctrl.n_hat.{w}"] = np.full(n, 105.0)  # +5 N bias
        cols[f"ctrl.lambda_hat.long_{w}"] = np.full(n, 30.0)
        cols[f"truth.slip.{w}.long"] = np.zeros(n)
        cols[f"truth.slip.{w}.lat"] = np.zeros(n)
    cols["truth.slip.FL.long"][40:] = 0.5  # slipping at the end: excluded
    # row i's truth starts from the state of row i - 1's readout, so the slip masks rows 41.. (EstimationRows)
    cols["ctrl.n_hat.FL"][41:] = 1000.0
    cols["ctrl.lambda_hat.lat_front"] = np.full(n, 80.0)
    cols["ctrl.lambda_hat.lat_centre"] = np.full(n, 60.0)  # true 80: -20 N
    cols["meas.steer.FL"] = np.zeros(n)
    cols.update(derive(cols, sc))
    s = summarize(sc, cols, status="ok", reason="", wall_s=1.0)
    e = s["estimation"]
    # rows 1..40 before the (shifted) slip; row 0 (t < one hold: the first physics step) is out
    assert e["samples_no_slip"] == 40
    assert e["normal"]["bias_N"] == pytest.approx(5.0) and e["normal"]["rmse_N"] == pytest.approx(5.0)
    assert e["normal"]["rel_rmse"] == pytest.approx(0.05)
    assert e["longitudinal"]["rmse_N"] == pytest.approx(0.0)
    assert e["lateral"]["bias_N"] == pytest.approx(-10.0)  # mean of 0 (front) and -20 (centre)
    assert e["per_axle_lateral"]["centre"]["bias_N"] == pytest.approx(-20.0)
    assert e["per_wheel"]["FL"]["normal"]["bias_N"] == pytest.approx(5.0)
    # the slip rows 41..48 (the last row 49 commands no hold) are a phase of their own
    assert e["phases"]["slip"]["samples"] == 8
    assert e["phases"]["slip"]["per_wheel"]["FL"]["normal"]["bias_N"] == pytest.approx(900.0)
    assert e["phases"]["straight"]["samples"] == 40 and e["phases"]["turning"]["samples"] == 0
    assert [ev["wheel"] for ev in s["traction"]["slip_events"]] == ["FL"]


def test_startup_ends_at_touchdown_and_contact_is_read_at_the_truth_step():
    """A wheel in the air (first-step normal 0 N) keeps the rows out until every wheel is in
    contact at a hold's first and last step; later, a row whose truth step has a wheel at 0 N is
    out although ``truth.contact`` (the hold's last step) says contact, and the reverse."""
    from sil.run.metrics import summarize

    sc = resolve(BASE)
    n = 40
    cols = _cols(n)
    for w in WHEELS:
        cols[f"ctrl.n_hat.{w}"] = np.full(n, 100.0)
        cols[f"ctrl.lambda_hat.long_{w}"] = np.full(n, 30.0)
    cols["truth.force.RR.normal"][:7] = 0.0  # in the air until row 7
    cols["truth.contact.RR"][:6] = 0.0
    cols["truth.force.CL.normal"][20] = 0.0  # airborne at the row's truth step, contact at the hold's end
    cols["truth.contact.CL"][25] = 0.0  # the reverse: in contact at the truth step
    cols["ctrl.lambda_hat.lat_front"] = np.full(n, 80.0)
    cols["ctrl.lambda_hat.lat_centre"] = np.full(n, 80.0)
    cols.update(derive(cols, sc))
    e = summarize(sc, cols, status="ok", reason="", wall_s=1.0)["estimation"]
    assert e["rows"]["startup_end_t_s"] == pytest.approx(0.07)
    assert e["samples_no_slip"] == (n - 1) - 7 - 1  # rows 7..38, less row 20


def test_skill_and_dynamic_error_against_the_baselines():
    """An estimate equal to the baseline scores 0, the truth itself 1; the dynamic error divides
    by the truth's spread about each wheel's own mean, not by its rms."""
    from rovertrac.estimation import normal_force_model, normal_to_wheels
    from sil.run.metrics import summarize

    sc = resolve(BASE)
    n = 60
    cols = _cols(n)
    k = normal_to_wheels(normal_force_model(sc.params).k)
    rng = np.random.default_rng(1)
    for j, w in enumerate(WHEELS):
        true_n = k[j] + 10.0 * np.sin(np.arange(n) * 0.3 + j)
        cols[f"truth.force.{w}.normal"] = true_n
        cols[f"ctrl.n_hat.{w}"] = np.full(n, k[j])  # the static load: no skill
        cols[f"cmd.tau_wheels.{w}"] = np.full(n, 6.0)
        cols[f"truth.force.{w}.long"] = 6.0 / sc.params.geometry.Rw + rng.normal(0, 2.0, n)
        cols[f"ctrl.lambda_hat.long_{w}"] = cols[f"truth.force.{w}.long"].copy()  # exact
    cols["ctrl.lambda_hat.lat_front"] = np.full(n, 80.0)
    cols["ctrl.lambda_hat.lat_centre"] = np.full(n, 80.0)
    cols["meas.accel.y"] = np.zeros(n)
    cols.update(derive(cols, sc))
    e = summarize(sc, cols, status="ok", reason="", wall_s=1.0)["estimation"]
    nrm, lon = e["normal"], e["longitudinal"]
    assert nrm["skill"] == pytest.approx(0.0, abs=1e-12)
    assert nrm["baseline_rmse_N"] == pytest.approx(nrm["rmse_N"])
    rows = np.arange(1, n - 1)
    dev = np.concatenate([cols[f"truth.force.{w}.normal"][rows] - cols[f"truth.force.{w}.normal"][rows].mean()
                          for w in WHEELS])
    assert nrm["rms_dynamic_N"] == pytest.approx(np.sqrt(np.mean(dev ** 2)), rel=1e-12)
    assert nrm["dynamic_rel_rmse"] == pytest.approx(nrm["rmse_N"] / nrm["rms_dynamic_N"])
    assert nrm["dynamic_rel_rmse"] > 0.99 and nrm["rel_rmse"] < 0.05  # what rel_rmse hides
    assert lon["skill"] == pytest.approx(1.0) and lon["baseline_rmse_N"] == pytest.approx(2.0, rel=0.15)


def test_a_truth_window_shorter_than_a_hold_is_refused():
    from sil.scenario import ScenarioError

    with pytest.raises(ScenarioError) as ei:
        resolve({**BASE, "output": {**BASE["output"], "truth_filter_s": 0.004}})
    assert ei.value.path == "output.truth_filter_s" and "shorter than one control hold" in ei.value.reason
    resolve({**BASE, "output": {**BASE["output"], "truth_filter_s": 0.01}})  # exactly one hold: fine


def test_relative_error_of_a_near_zero_truth_is_not_applicable():
    from sil.run.metrics import summarize

    sc = resolve(BASE)
    n = 50
    cols = _cols(n)
    for w in WHEELS:
        cols[f"truth.force.{w}.lat"] = np.full(n, 0.01)  # straight line: no lateral force
        cols[f"ctrl.n_hat.{w}"] = np.full(n, 100.0)
        cols[f"ctrl.lambda_hat.long_{w}"] = np.full(n, 30.0)
    cols["ctrl.lambda_hat.lat_front"] = np.full(n, 0.5)
    cols["ctrl.lambda_hat.lat_centre"] = np.full(n, -0.5)
    cols.update(derive(cols, sc))
    lat = summarize(sc, cols, status="ok", reason="", wall_s=1.0)["estimation"]["lateral"]
    assert lat["rel_rmse"] is None and lat["rel_rmse_na"].startswith("not applicable")
    assert lat["rmse_N"] == pytest.approx(np.sqrt(0.5 * (0.48 ** 2 + 0.52 ** 2)))


def test_tracking_after_settle_window():
    from sil.run.metrics import summarize

    sc = resolve(deep_merge(BASE, {"output": {"settle_s": 0.02}}))
    cols = _cols(5, **{"ctrl.e.x": np.array([1.0, 0.5, 0.1, 0.2, 0.0]), "ctrl.e.y": np.zeros(5)})
    cols.update(derive(cols, sc))
    tr = summarize(sc, cols, status="ok", reason="", wall_s=1.0)["tracking"]
    assert tr["output_error_max_m"] == 1.0
    assert tr["output_error_max_after_settle_m"] == pytest.approx(0.2)
    assert tr["output_error_rms_m"] == pytest.approx(np.sqrt(np.mean(np.array([1, 0.25, 0.01, 0.04, 0]))))


def test_q1_column_labels_agree_with_the_model_and_the_controller():
    """ctrl.q.* are named after Q1's coordinates in order (they fed the null-space residual under
    the name ``theta`` for ψs before): the recorder, the controller's record and the model agree."""
    from rovertrac.controller import record_layout
    from rovertrac.model.tracking import Q_NAMES, Q_PSI_S
    from sil.data.recorder import CTRL_LABELS

    assert Q_NAMES[Q_PSI_S] == "psi_s"
    for n_inputs in (7, 8):
        assert dict(record_layout(n_inputs).fields)["q"] == Q_NAMES
    assert CTRL_LABELS["q"] == Q_NAMES


def test_nullspace_residual_is_the_row_by_row_product_bit_for_bit():
    """The stacked null-space residual equals |Nᵀ Jᵀ B̂ τ| of one row at a time (the reference),
    bit for bit, for 7 and 8 inputs, with non-finite rows (NaN) and on strided rows."""
    from metrics_reference import nullspace_residual as row_by_row

    from rovertrac.params import builtin
    from sil.run.metrics import nullspace_residual

    p = builtin("thesis-ch5")
    rng = np.random.default_rng(5)
    for s in (7, 8):
        q = rng.normal(size=(600, 7)) * [10, 10, 100, 100, 100, 100, 0.5]
        tau = rng.normal(size=(600, s)) * 30
        q[rng.integers(0, 600, 10), rng.integers(0, 7, 10)] = np.nan
        tau[rng.integers(0, 600, 10), rng.integers(0, s, 10)] = np.inf
        for rows in (slice(None), slice(1, None, 3)):
            want = row_by_row(p, q[rows], tau[rows])
            assert np.isnan(want).any()
            assert np.array_equal(nullspace_residual(p, q[rows], tau[rows]), want, equal_nan=True)
    assert nullspace_residual(p, np.zeros((0, 7)), np.zeros((0, 7))).shape == (0,)
