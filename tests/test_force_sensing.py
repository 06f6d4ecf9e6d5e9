"""The wheel-level estimators of rovertrac/force_sensing.py: (S1)-(S2), (W1), (F1) and the fused
estimate's uncertainty, each against something independent (the twin's contact forces, the ideal
plant's multipliers, the filter's own closed form)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from rovertrac.estimation import normal_force_model, normal_forces, normal_to_wheels
from rovertrac.force_sensing import (SensingOptions, filter_noise_gain, rate_filter, sensing_initial_state,
                                     sensing_update, suspension_force, wheel_dynamics_force)
from rovertrac.measurement import Measurement
from rovertrac.params import builtin
from rovertrac.wheels import wheels_to_tau7

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
P = builtin("thesis-ch5")


def _twin_pair(torques, steer, n_pre=400):
    """A twin driven ``n_pre`` steps, then one more: (twin, meas before, truth of that step, meas after)."""
    from sil.twin.settings import TwinSettings
    from sil.twin.twin import Twin

    tw = Twin(P, TwinSettings(truth_filter_s=0.0), backend="python")
    for i in range(n_pre):
        tw.step(torques(i), steer(i))
    m0 = tw.sensors()
    zc = tw.data.xmat[tw._chassis].reshape(3, 3)[:, 2].copy()  # chassis z at the state the step starts from
    tw.step(torques(n_pre), steer(n_pre))
    return tw, m0, tw.truth(), tw.sensors(), zc


@pytest.fixture(scope="module")
def twin_step():
    return _twin_pair(lambda i: np.full(6, 3.0) + (i > 200) * np.array([5, -5, 4, -4, 3, -3.0]),
                      lambda i: np.array([2.0 * (i > 250), 0.0]))


def test_suspension_force_by_finite_differences_matches_the_contact_force(twin_step):
    """(S1)-(S2) with d̈ and ω̇ by finite differences of the measured rates over one physics step
    (semi-implicit Euler: exact) against the twin's contact force on each wheel projected on the
    chassis z axis. Tolerance 0.1 N (5e-4 of a load): the Coriolis term of the steering joint and
    the IMU's one-step latency are left out of (S2); a wrong sign of any term errs by > 1 N."""
    tw, m0, tr, m1, zc = twin_step
    dt = tw.dt
    Fz = suspension_force(P, m0.suspension, m0.suspension_rate, (m1.suspension_rate - m0.suspension_rate) / dt,
                          m1.accel, m0.gyro, (m1.gyro - m0.gyro) / dt)
    fw = np.einsum("wij,wi->wj", tr.extra["wheel_axes"], tr.force_wheel)  # world contact force per wheel
    np.testing.assert_allclose(Fz, fw @ zc, atol=0.1)
    assert np.ptp(Fz) > 50.0  # the loads differ: the check is not of a constant
    # the static part alone (no unsprung inertia) misses by the wheel's weight: the check sees mw
    bare = P.suspension.stiffness6() * m0.suspension + P.suspension.damping6() * m0.suspension_rate
    assert np.min(np.abs(bare - fw @ zc)) > 0.5 * P.inertia.ww


def test_wheel_dynamics_recovers_the_tangential_force_on_the_twin(twin_step):
    """(W1) with the measured delivered torque and ω̇ by finite difference: the twin's true
    longitudinal contact force. Tolerance 0.2 %: the lever is Rw, the contact sits deeper by the
    penetration (~0.1 mm of 0.2 m, 5e-4)."""
    tw, m0, tr, m1, _ = twin_step
    Ft = wheel_dynamics_force(P, m1.wheel_torque, (m1.wheel_rate - m0.wheel_rate) / tw.dt)
    np.testing.assert_allclose(Ft, tr.force_wheel[:, 0], rtol=2e-3, atol=0.02)
    assert np.ptp(tr.force_wheel[:, 0]) > 20.0


def test_wheel_dynamics_is_exact_on_the_ideal_plant():
    """On the ideal plant the wheel rows of (3.2) are Jwy ψ̈ = τ − Rw λ_long exactly: (W1) with the
    plant's own ψ̈ gives its longitudinal multipliers to rounding."""
    from sil.plants.ideal import IdealPlant

    pl = IdealPlant(P, dt=1e-3)
    tau = np.array([4.0, -2.0, 6.0, 1.0, -3.0, 5.0])
    for _ in range(50):
        pl.step(tau, np.array([0.5, 0.0]))
    qd, _, qdd, *_ = pl._accel(pl.t, pl._q, pl._eta, pl._tau8)
    psidd = qdd[[9, 3, 5, 6, 7, 8]]  # FL FR CL CR RL RR in q̂
    lam = pl.multipliers()
    np.testing.assert_allclose(wheel_dynamics_force(P, tau, psidd), lam[3:9], rtol=1e-12, atol=1e-9)


def test_suspension_estimate_is_the_model_on_the_ideal_plant():
    """The ideal plant's springs are those of (5.64)-(5.69): (S1) on its measurement returns (5.15)
    at its true multipliers and held torque (the spring carries N − ww, the unsprung weight mw gu)."""
    from sil.plants.ideal import IdealPlant

    pl = IdealPlant(P, dt=1e-3)
    tau = np.array([8.0, 2.0, 6.0, 1.0, 3.0, 5.0])
    for _ in range(30):
        pl.step(tau, np.array([0.3, 0.0]))
    m = pl.sensors()
    Fz = suspension_force(P, m.suspension, m.suspension_rate, np.zeros(6), m.accel, m.gyro, np.zeros(3))
    lam = pl.multipliers()
    n = normal_to_wheels(normal_forces(normal_force_model(P), P, float(pl._q[10]), lam[1:9],
                                       wheels_to_tau7(tau, 0.3)))
    np.testing.assert_allclose(Fz, n, rtol=1e-12)
    assert np.ptp(n) > 20.0


def test_rate_filter_is_exact_on_a_ramp_and_its_noise_gain_is_the_closed_form():
    dt, T = 0.01, 0.02
    st = sensing_initial_state()
    for k in range(200):  # ω = 3 t: ω̇ = 3 after the transient, exactly (a constant difference)
        m = Measurement(t=k * dt, base_xy=[0, 0], yaw=0.0, base_vel_xy=[0, 0], yaw_rate=0.0, wheel_angle=np.zeros(6),
                        wheel_rate=np.full(6, 3.0 * k * dt), steer_angle=[0, 0], steer_rate=[0, 0])
        st = sensing_update(st, m, dt, T)
    np.testing.assert_allclose(st.w_dot, 3.0, rtol=1e-12)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, 200_000)
    y, out = 0.0, np.empty(x.size - 1)
    for i in range(1, x.size):
        y = rate_filter(x[i - 1], x[i], y, dt, T)
        out[i - 1] = y
    assert np.std(out[100:]) == pytest.approx(filter_noise_gain(dt, T), rel=0.01)  # 200k samples: ~0.3 % spread


def _run(estimator: str, sets=(), duration=3.0, scenario="thesis-ch5-case1.yaml", variant="optimal"):
    from sil.run.loop import run
    from sil.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, "scenarios", scenario), variant=variant,
                       sets=[f"sim.duration_s={duration}", "output.recording=false",
                             f"controller.estimator={estimator}", *sets])
    return sc, run(sc, None, progress=False)


def test_c_core_runs_the_sensor_estimators_unless_compiled_is_off():
    """The C core covers the sensor estimators (tests/test_ccontrol_fused.py compares it with
    this module's reference); ``controller.compiled=false`` still runs the Python step."""
    from rovertrac import ccontrol
    from sil.scenario import adapters, load_scenario

    for est in ("wheel-dynamics", "suspension", "fused"):
        for compiled in ("true", "false"):
            sc = load_scenario(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml"), variant="optimal",
                               sets=[f"controller.estimator={est}", f"controller.compiled={compiled}"])
            ctrl = adapters.build_controller(sc)
            if compiled == "false":
                assert not ctrl.compiled and "compiled is False" in ctrl.compiled_reason
            elif ccontrol.unavailable_reason() is None:
                assert ctrl.compiled, ctrl.compiled_reason


@pytest.fixture(scope="module")
def noisy_fused():
    """rough-terrain's first 6 s (the rover is still on the heightfield's flat, cell-triangulated
    start: its load ripple is the rim contacts'), the optimum with `fused`, every wheel-level
    channel noisy (docs/results.md's realistic values). The whole 40 s run's coverage is in
    docs/results.md."""
    return _run("fused", sets=["sensing.noise.suspension_m=0.0002", "sensing.noise.suspension_rate_mps=0.002",
                               "sensing.noise.wheel_torque_Nm=0.2", "sensing.noise.wheel_rate_radps=0.002",
                               "sensing.noise.accel_mps2=0.02", "sensing.noise.gyro_radps=0.002",
                               "sensing.noise.roll_pitch_rad=0.002"],
                duration=6.0, scenario="rough-terrain.yaml")


def test_fused_uncertainty_covers_its_normal_error(noisy_fused):
    """|n̂ − N| ≤ 1.96 σ_n on about 95 % of the kept rows of a noisy rough-terrain run (σ_n from the
    noise through (S1) and the tilt term, combined with the model's). Accepted 0.85-0.995: a σ
    that ignores a real error source covers far less, one padded to hide it covers ~100 %."""
    sc, res = noisy_fused
    c = res.columns
    t = np.asarray(c["t"])
    from rovertrac.wheels import WHEELS

    ok = (t > 0.5) & (t < t[-1])
    for w in WHEELS:
        ok &= np.asarray(c[f"truth.force.{w}.normal"]) > 0
    inside = []
    for w in WHEELS:
        err = np.asarray(c[f"ctrl.n_hat.{w}"]) - np.asarray(c[f"truth.force.{w}.normal"])
        sig = np.asarray(c[f"ctrl.n_sigma.{w}"])
        assert np.all(np.isfinite(sig[ok])) and np.all(sig[ok] > 0)
        inside.append(np.abs(err[ok]) <= 1.96 * sig[ok])
    cover = float(np.mean(np.concatenate(inside)))
    print(f"fused normal coverage {cover:.3f}")
    assert 0.85 <= cover <= 0.995, cover


def test_the_traction_stage_takes_the_sensor_estimates():
    """A measurement whose springs say the front wheels carry 60 N more than the model: with
    `suspension` n̂ is (S1)'s and the thesis optimum's null-space torque W τa moves; with
    `attitude` the same measurement gives the model's n̂ (the springs are not read)."""
    import dataclasses

    from rovertrac.traction_hook import TractionConfig, traction_initial_state, traction_step
    from sil.plants.ideal import IdealPlant

    pl = IdealPlant(P, dt=1e-3)
    pl.reset(eta0=np.array([2.0, 0.0]))
    tau = np.array([6.0, 6.0, 6.0, 6.0, 6.0, 6.0])
    for _ in range(20):
        pl.step(tau, np.array([0.0, 0.0]))
    m = pl.sensors()
    extra = np.array([60.0, 60.0, 0, 0, 0, 0]) / P.suspension.stiffness6()
    m2 = dataclasses.replace(m, suspension=m.suspension + extra)
    tp = [6.0] * 6 + [0.0]
    out = {}
    for form in ("attitude", "suspension"):
        cfg = TractionConfig.from_params(P, allocator="optimal", estimator_form=form)
        _, rec, _ = traction_step(P, cfg, traction_initial_state(P, cfg), m2, tp, 0.01)
        out[form] = rec
    Fz = suspension_force(P, m2.suspension, m2.suspension_rate, np.zeros(6), m2.accel, m2.gyro, np.zeros(3))
    np.testing.assert_allclose(out["suspension"]["n_hat"], Fz, rtol=1e-12)
    assert out["suspension"]["n_hat"][0] - out["attitude"]["n_hat"][0] == pytest.approx(60.0, abs=1.0)
    assert np.all(np.isnan(out["attitude"]["n_sigma"])) and np.all(np.isfinite(out["suspension"]["n_sigma"]))
    assert np.max(np.abs(out["suspension"]["tau_null"] - out["attitude"]["tau_null"])) > 0.05  # W τa moved [N m]
    np.testing.assert_allclose(out["suspension"]["tau_par7"], out["attitude"]["tau_par7"])  # τ∥ did not


@pytest.mark.parametrize("sets, expected", [
    ([], 0.005),  # noise-free: half a control period at 100 Hz
    (["sim.control_rate_hz=50"], 0.01),
    (["sensing.noise.wheel_rate_radps=0.002"], 0.02),  # a differentiated channel is noisy: SensingOptions' 20 ms
    (["sensing.noise.gyro_radps=0.002"], 0.02),
    (["sensing.noise.wheel_torque_Nm=0.2"], 0.005),  # not differentiated: no reason for the longer filter
])
def test_derivative_filter_time_constant_follows_the_noise(sets, expected):
    """sil/scenario/adapters.py::sensing_options: (F1)'s T_s from which channels are noisy (docs/results.md)."""
    from sil.scenario import adapters, load_scenario

    sc = load_scenario(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml"), variant="optimal",
                       sets=["controller.estimator=fused", *sets])
    assert adapters.sensing_options(sc.spec).T_s == pytest.approx(expected, rel=1e-12)
