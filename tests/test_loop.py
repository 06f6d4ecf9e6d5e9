"""The SIL loop: zero-order hold, sensing only through the plant API, delay, noise, divergence,
interruption, determinism; and, with the real pieces, that the logged terms add up."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import LinePlant, RampController  # noqa: E402

from sil.run.loop import run  # noqa: E402
from sil.run.metrics import EXCLUDED_FROM_DETERMINISM  # noqa: E402
from sil.data.tables import read_parquet  # noqa: E402
from sil.scenario import deep_merge, resolve  # noqa: E402

BASE = {"name": "loop-test", "plant": "mujoco",
        "sim": {"duration_s": 2.0, "dt_s": 0.002, "control_rate_hz": 100.0, "seed": 3},
        "output": {"recording": False}}


def scenario(**patch):
    return resolve(deep_merge(BASE, patch))


class SpyPlant(LinePlant):
    """Logs the torque of every physics step and every Measurement it hands out."""

    def __init__(self, *a, **k):
        self.applied: list[np.ndarray] = []
        self.handed: list = []
        super().__init__(*a, **k)

    def step(self, tau_wheels, tau_steer):
        self.applied.append(np.array(tau_wheels, float))
        super().step(tau_wheels, tau_steer)

    def sensors(self):
        m = super().sensors()
        self.handed.append(m)
        return m


class SpyController(RampController):
    def __init__(self, *a, **k):
        self.seen: list = []
        self.sent: list[np.ndarray] = []
        super().__init__(*a, **k)

    def step(self, state, meas):
        self.seen.append(meas)
        state, out = super().step(state, meas)
        self.sent.append(np.array(out.tau_wheels))
        return state, out


def _pair(sc, **kw):
    return SpyPlant(sc.params, sc.spec.sim.dt_s, **kw), SpyController(sc.params, jerk=0.05)


def test_zero_order_hold_and_rates():
    sc = scenario()
    plant, ctrl = _pair(sc)
    res = run(sc, None, plant=plant, controller=ctrl, progress=False)
    assert res.status == "ok"
    k = sc.spec.sim.physics_per_control
    assert k == 5
    n_ctrl = sc.spec.sim.control_steps
    assert len(ctrl.sent) == n_ctrl + 1  # one control step at t = 0 and one at the end
    assert len(plant.applied) == n_ctrl * k
    for j, tau in enumerate(plant.applied):  # each physics step applies the last command
        np.testing.assert_array_equal(tau, ctrl.sent[j // k])
    t = res.columns["t"]
    np.testing.assert_allclose(np.diff(t), 1.0 / sc.spec.sim.control_rate_hz, rtol=0, atol=1e-12)


def test_controller_sees_only_the_plant_sensor_api():
    sc = scenario()
    plant, ctrl = _pair(sc)
    run(sc, None, plant=plant, controller=ctrl, progress=False)
    # no noise, no delay: the very objects the plant's sensor API returned, in order
    assert all(a is b for a, b in zip(ctrl.seen, plant.handed))
    assert len(ctrl.seen) == len(plant.handed)


def test_delay_is_whole_control_periods():
    sc = scenario(sensing={"delay_s": 0.03})
    plant, ctrl = _pair(sc)
    res = run(sc, None, plant=plant, controller=ctrl, progress=False)
    assert res.summary["sim"]["sensor_delay_s"] == pytest.approx(0.03)
    t_ctrl = np.array([m.t for m in ctrl.seen])
    t_plant = res.columns["t"]
    np.testing.assert_allclose(t_ctrl[3:], t_plant[3:] - 0.03, atol=1e-9)
    assert np.all(t_ctrl[:4] == 0.0)  # the delay line starts filled with the first sample


def test_noise_is_seeded_and_has_the_stated_spread():
    sd = 0.01
    sc = scenario(sensing={"noise": {"wheel_rate_radps": sd}})
    p1, c1 = _pair(sc)
    run(sc, None, plant=p1, controller=c1, progress=False)
    p2, c2 = _pair(sc)
    run(sc, None, plant=p2, controller=c2, progress=False)
    w1 = np.array([m.wheel_rate for m in c1.seen])
    w2 = np.array([m.wheel_rate for m in c2.seen])
    np.testing.assert_array_equal(w1, w2)  # same seed, same noise
    true = np.array([m.wheel_rate for m in p1.handed])
    d = (w1 - true).ravel()
    # 1206 samples: the sample std is within 10 % of sd with probability > 0.999
    assert abs(d.std() / sd - 1.0) < 0.1 and abs(d.mean()) < 4 * sd / np.sqrt(d.size)
    sc3 = scenario(sensing={"noise": {"wheel_rate_radps": sd}}, sim={"seed": 4})
    p3, c3 = _pair(sc3)
    run(sc3, None, plant=p3, controller=c3, progress=False)
    assert not np.array_equal(np.array([m.wheel_rate for m in c3.seen]), w1)


def _files_complete(d, status):
    for f in ("summary.json", "timeseries.parquet", "recording.rrd"):
        assert os.path.isfile(os.path.join(d, f)), f
    with open(os.path.join(d, "summary.json")) as fh:
        s = json.load(fh)
    assert s["status"] == status
    cols = read_parquet(os.path.join(d, "timeseries.parquet"))
    assert len(cols["t"]) == s["sim"]["steps"]
    return s, cols


def test_injected_nan_torque_diverges_and_writes_everything(tmp_path):
    sc = scenario(sim={"inject_nan_at_s": 1.0}, output={"recording": True})
    plant, ctrl = _pair(sc)
    res = run(sc, str(tmp_path), plant=plant, controller=ctrl, progress=False)
    assert res.status == "diverged" and "non-finite torque" in res.reason
    s, cols = _files_complete(str(tmp_path), "diverged")
    assert cols["t"][-1] == pytest.approx(1.0)
    assert np.isnan(cols["cmd.tau_wheels.FL"][-1]) and np.isfinite(cols["cmd.tau_wheels.FL"][-2])
    assert not any(np.isnan(a).any() for a in plant.applied)  # the NaN never reached the plant


def test_plant_nan_diverges(tmp_path):
    sc = scenario(output={"recording": True})
    plant, ctrl = _pair(sc, nan_at_s=0.5)
    res = run(sc, str(tmp_path), plant=plant, controller=ctrl, progress=False)
    assert res.status == "diverged" and "non-finite measurement" in res.reason
    _files_complete(str(tmp_path), "diverged")


def test_runaway_error_diverges():
    sc = scenario(sim={"max_error_m": 0.05})
    plant = LinePlant(sc.params, sc.spec.sim.dt_s, mu=[0.05] * 6)  # the ramp cannot be followed
    res = run(sc, None, plant=plant, controller=RampController(sc.params, jerk=0.5), progress=False)
    assert res.status == "diverged" and "exceeds sim.max_error_m" in res.reason


class InterruptingController(RampController):
    def step(self, state, meas):
        if meas.t >= 0.5:
            raise KeyboardInterrupt
        return super().step(state, meas)


def test_ctrl_c_is_interrupted_and_writes_everything(tmp_path):
    sc = scenario(output={"recording": True})
    res = run(sc, str(tmp_path), plant=LinePlant(sc.params, 0.002), controller=InterruptingController(sc.params),
              progress=False)
    assert res.status == "interrupted"
    s, cols = _files_complete(str(tmp_path), "interrupted")
    assert cols["t"][-1] == pytest.approx(0.49)


def _strip(summary):
    s = json.loads(json.dumps(summary))
    for a, b in EXCLUDED_FROM_DETERMINISM:
        s[a].pop(b)
    return s


def test_same_seed_same_summary(tmp_path):
    sc = scenario(sensing={"noise": {"base_vel_mps": 0.002}})
    out = []
    for k in range(2):
        d = tmp_path / f"r{k}"
        run(sc, str(d), plant=LinePlant(sc.params, 0.002), controller=RampController(sc.params), progress=False)
        with open(d / "summary.json") as fh:
            out.append(_strip(json.load(fh)))
    assert out[0] == out[1]
    a = read_parquet(str(tmp_path / "r0" / "timeseries.parquet"))
    b = read_parquet(str(tmp_path / "r1" / "timeseries.parquet"))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


# ---- with the real controller and ideal plant ---------------------------------------------

REAL = {"name": "real", "plant": "ideal", "rover": {"set": "thesis-ch5"},
        "trajectory": {"speed_segments": [{"kind": "const_accel", "duration_s": 1.0, "accel_mps2": 0.3}],
                       "steer_segments": [{"kind": "trapezoid", "t_start_s": 0.2, "rise_s": 0.3, "hold_s": 0.0,
                                           "fall_s": 0.3, "angle_rad": 0.05}],
                       "initial_error_m": [0.0, 0.05]},
        "controller": {"tracking": "ors", "distribution": "optimal", "observer": True},
        "sim": {"duration_s": 1.0, "dt_s": 0.005, "control_rate_hz": 100.0},
        "output": {"recording": False}}


def test_logged_terms_add_up_with_the_real_pieces():
    pytest.importorskip("rovertrac.controller")
    res = run(resolve(REAL), None, progress=False)
    c = res.columns
    assert res.status == "ok", res.reason
    for ax in ("x", "y"):  # v = v_eq + v_s (4.14), u = ÿ_d + v (3.30)
        np.testing.assert_allclose(c[f"ctrl.v.{ax}"], c[f"ctrl.v_eq.{ax}"] + c[f"ctrl.v_s.{ax}"], atol=1e-12)
        np.testing.assert_allclose(c[f"ctrl.u.{ax}"], c[f"ctrl.yd_ddot.{ax}"] + c[f"ctrl.v.{ax}"], atol=1e-12)
        np.testing.assert_allclose(c[f"ctrl.e.{ax}"], c[f"ctrl.y.{ax}"] - c[f"ctrl.y_d.{ax}"], atol=1e-12)
    for w in ("FL", "FR", "CL", "CR", "RL", "RR"):  # τ = τ∥ + W τa, and τ is what the plant got
        np.testing.assert_allclose(c[f"ctrl.tau.{w}"], c[f"ctrl.tau_par.{w}"] + c[f"ctrl.W_tau_a.{w}"], atol=1e-9)
        np.testing.assert_allclose(c[f"cmd.tau_wheels.{w}"], c[f"ctrl.tau.{w}"], atol=0)
    assert np.any(np.abs(c["ctrl.W_tau_a.FL"]) > 1e-6)  # the optimum did act
    assert res.summary["distribution"]["nullspace_residual_max"] < 1e-9  # Prop. 6.1
    assert set(c["ctrl.alloc.mode"]) <= {"straight", "curve", "pinv"}  # the allocator's decisions are logged
    # ctrl.q holds Q1's q = [xb yb ψs ψ1 ψ2 ψp δp]: the spin angles advance at the measured wheel
    # rates (ψs = FR, ψp = FL; the trapezoid rule, O(Δt²) apart), and (3.41) gives the measured yaw
    dt = np.diff(c["t"])
    for q_name, wheel in (("psi_s", "FR"), ("psi_1", "CL"), ("psi_2", "CR"), ("psi_p", "FL")):
        rate = c[f"meas.wheel_rate.{wheel}"]
        np.testing.assert_allclose(np.diff(c[f"ctrl.q.{q_name}"]) / dt, 0.5 * (rate[1:] + rate[:-1]),
                                   atol=1e-4 * np.max(np.abs(rate)))  # seen: 4e-6; a wrong wheel: >= 6e-4
    g = resolve(REAL).params.geometry
    np.testing.assert_allclose(g.Rw / (2 * g.c) * (c["ctrl.q.psi_2"] - c["ctrl.q.psi_1"]), c["meas.yaw"], atol=1e-12)


class ResettingPlant(LinePlant):
    """Resets itself at 0.5 s, as MuJoCo does when the simulation becomes unstable."""

    def step(self, tau_wheels, tau_steer):
        super().step(tau_wheels, tau_steer)
        if abs(self.t - 0.5) < 1e-9:
            self.reset()


def test_a_plant_that_resets_itself_diverges():
    sc = scenario()
    res = run(sc, None, plant=ResettingPlant(sc.params, 0.002), controller=RampController(sc.params), progress=False)
    assert res.status == "diverged" and "reset itself" in res.reason
    assert res.columns["t"][-1] == pytest.approx(0.49)  # nothing recorded after the reset
