"""The twin on slopes: the attitude it reports and the slope-aware estimates against its contact truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac import estimation as es
from rovertrac.params import builtin
from rovertrac.wheels import TAU7_OF_WHEEL
from sil.twin import Twin
from sil.twin.settings import TerrainSpec, TwinSettings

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
    terrain = TerrainSpec() if heading is None else TerrainSpec(kind="incline", incline_deg=alpha,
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
