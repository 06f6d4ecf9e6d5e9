"""The twin on slopes: the attitude it reports and the slope-aware estimates against its contact truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac import estimation as es
from rovertrac.params import builtin
from rovertrac.wheels import TAU7_OF_WHEEL
from sil.twin import Twin
from sil.twin.settings import TwinTerrain, TwinSettings

P5 = builtin("thesis-ch5")


@pytest.mark.parametrize("heading, roll, pitch", [(None, 0.0, 0.0), (0.0, 0.0, -10.0), (90.0, 10.0, 0.0),
                                                  (180.0, 0.0, 10.0), (0.0, 0.0, -20.0)])
def test_parked_on_a_slope(heading, roll, pitch):
    """Held still on a 10°/20° incline or cross-slope by the torques the slope-aware model says
    hold it (η̇ = 0): the twin's Measurement reads the tilt (roll_pitch, and the accelerometer's
    specific force −g_b), and the slope-aware n̂, λ̂ match the contact truth (ΣN within 0.3 %,
    each wheel within 2 %, each longitudinal force within 2 N), where the thesis-flat ΣN is
    m gu, off by 1 − cos α."""
    alpha = abs(roll) + abs(pitch)
    terrain = TwinTerrain() if heading is None else TwinTerrain(kind="incline", incline_deg=alpha,
                                                                incline_heading_deg=heading)
    tw = Twin(P5, TwinSettings(terrain=terrain, truth_filter_s=0.02, wheel_contact="centre"))
    est = es.TractionEstimator.from_params(P5)
    tau = np.zeros(7)
    for _ in range(3):  # the holding torque at the measured attitude (the attitude settles with the springs)
        for _ in range(100):
            tw.step(tau[TAU7_OF_WHEEL], np.zeros(2))
        m = tw.sensors()
        gb = es.gravity_in_body(P5.inertia.gu, *m.roll_pitch.tolist())
        s = est.kinematics(m.yaw, float(m.steer_angle[0]), 0.0, 0.0)
        _, _, Br = est.reduced_matrices(s)
        qx, qy, qt, _ = est.gravity_terms(s, gb)
        tau = np.linalg.pinv(Br) @ np.array([-(s.a * (s.ct * qx + s.st * qy) + s.thp * qt), 0.0])
    np.testing.assert_allclose(np.degrees(m.roll_pitch), [roll, pitch], atol=0.1)
    np.testing.assert_allclose(m.accel, -np.array(gb), atol=0.03)
    for _ in range(10):
        tw.step(tau[TAU7_OF_WHEEL], np.zeros(2))
    tr = tw.hold_truth(10)
    fp = est.force_parts(s, tau.tolist(), 0.0, gb)
    n_hat = np.array(fp.n0)[es.N_OF_WHEEL]
    lam_long = np.array(fp.lam0)[es.LAMBDA_LONG_OF_WHEEL]
    N = tr.force_wheel_filtered[:, 2]
    assert abs(n_hat.sum() / N.sum() - 1.0) < 3e-3
    np.testing.assert_allclose(n_hat, N, rtol=0.02)
    np.testing.assert_allclose(lam_long, tr.force_wheel_filtered[:, 0], atol=2.0)
    flat = est.force_parts(s, tau.tolist(), 0.0, None)
    W = (P5.inertia.mr + 6 * P5.inertia.mw) * P5.inertia.gu
    assert sum(flat.n0) == pytest.approx(W, rel=1e-12)
    assert abs(N.sum() / W - math.cos(math.radians(alpha))) < 3e-3


def test_lateral_load_transfer_in_a_steady_turn_on_the_twin():
    """Φ of (5.15) on the twin, in a steady left turn at ~2.4 m/s (δp 0.08 rad, all contacts on
    the wheel mid-planes): the load moved from the port (inner) to the starboard wheels,
    T = (ΣN_starboard − ΣN_port)/2, against the model's T from n = k + Φ λ + Π τ with the twin's
    true λ and the applied τ. The model leaves out the gyroscopic roll moment of the spinning
    wheels, Σ Jwy ψ̇_i θ̇ (their spin momentum turned by the yaw rate), which needs
    ΔT = Σ Jwy ψ̇_i θ̇ / (2c) more on the outer side: the twin's T equals the model's plus ΔT
    within 2 N, and differs from the model's alone by more than 8 N."""
    from rovertrac.wheels import WHEELS
    from sil.run.loop import run
    from sil.scenario import resolve

    raw = {"name": "turn", "plant": "mujoco", "rover": {"set": "thesis-ch5"},
           "terrain": {"kind": "flat", "cone": "box", "wheel_contact": "centre"},
           "trajectory": {"speed_segments": [{"kind": "const_accel", "duration_s": 8.0, "accel_mps2": 0.3}],
                          "steer_segments": [{"kind": "trapezoid", "t_start_s": 8.0, "rise_s": 0.5, "hold_s": 0.0,
                                              "fall_s": 0.5, "angle_rad": 0.08}]},
           "controller": {"tracking": "pid", "distribution": "optimal", "inputs": 7},
           "sim": {"duration_s": 14.0, "dt_s": 0.002, "control_rate_hz": 100.0},
           "output": {"recording": False}}
    res = run(resolve(raw), None, recording=False, progress=False)
    assert res.status == "ok"
    c = res.columns
    m = c["t"] >= 12.0
    m[-1] = False
    F = {(w, a): c[f"truth.force.{w}.{a}"][m] for w in WHEELS for a in ("long", "lat", "normal")}
    lam = np.stack([F["FL", "lat"] + F["FR", "lat"], F["CL", "lat"] + F["CR", "lat"]]
                   + [F[w, "long"] for w in WHEELS], axis=1)  # thesis λ order; FR's lateral is the front axle's too
    tau7 = np.zeros((m.sum(), 7))
    tau7[:, TAU7_OF_WHEEL] = np.stack([c[f"cmd.tau_wheels.{w}"][m] for w in WHEELS], axis=1)
    tau7[:, 6] = c["cmd.tau_steer.FL"][m]
    nfm = es.normal_force_model(P5)
    dp = c["meas.steer.FL"][m]
    n_model = np.array([es.normal_forces(nfm, P5, float(d), l, t)[es.N_OF_WHEEL] for d, l, t in zip(dp, lam, tau7)])
    N = np.stack([F[w, "normal"] for w in WHEELS], axis=1)
    port, stbd = [0, 2, 4], [1, 3, 5]
    T_twin = 0.5 * (N[:, stbd].sum(axis=1) - N[:, port].sum(axis=1)).mean()
    T_model = 0.5 * (n_model[:, stbd].sum(axis=1) - n_model[:, port].sum(axis=1)).mean()
    spin = np.stack([c[f"meas.wheel_rate.{w}"][m] for w in WHEELS], axis=1)
    dT_gyro = (P5.inertia.Jwy * spin.sum(axis=1) * c["meas.yaw_rate"][m]).mean() / (2 * P5.geometry.c)
    assert T_model > 40.0  # a real turn: the lateral forces at ground level move ~70 N
    assert abs(T_twin - (T_model + dT_gyro)) < 2.0, (T_twin, T_model, dT_gyro)
    assert abs(T_twin - T_model) > 8.0
