"""Desired trajectories (Remark 3.3): kinematic consistency, derivatives, constraints, rejection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovertrac.model.full import constraint_matrix
from rovertrac.model.output import look_ahead
from rovertrac.model.tracking import null_basis
from rovertrac.params import builtin
from rovertrac.trajectory import TrajectoryError, build_trajectory, qhat_from_pose, thesis_qhat0

P4 = builtin("thesis-ch4")
P5 = builtin("thesis-ch5")

FIG8_SPEED = [{"kind": "const_accel", "duration_s": 100.0, "accel_mps2": 0.18}]  # §4.5.1
FIG8_STEER = [  # two steering commands at 10 s and 40 s (§4.5.1)
    {"kind": "trapezoid", "t_start_s": 10.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": 0.3},
    {"kind": "trapezoid", "t_start_s": 40.0, "rise_s": 1.0, "hold_s": 2.0, "fall_s": 1.0, "angle_rad": -0.6},
]


def _d4(x: np.ndarray, h: float) -> np.ndarray:
    """4th-order central difference on a uniform grid (interior points 2..n-3)."""
    return (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * h)


def _smooth_interior(tr, corners, dt):
    """Indices k (2..n-3) whose 5-point stencil is uniform and contains no corner."""
    t = tr.t
    ok = []
    for k in range(2, t.size - 2):
        win = t[k - 2 : k + 3]
        if np.allclose(np.diff(win), dt, rtol=1e-9) and not any(win[0] - 1e-12 <= c <= win[-1] + 1e-12 for c in corners):
            ok.append(k)
    return np.array(ok)


def _check_consistency(p, tr, corners, dt, tol_v, tol_a, tol_c):
    k = _smooth_interior(tr, corners, dt)
    idx = k - 2
    dy = _d4(tr.y_d, dt)[idx]
    dyd = _d4(tr.yd_dot, dt)[idx]
    # tolerances are relative to the largest speed / acceleration (the stencil error scales with them)
    assert np.abs(dy - tr.yd_dot[k]).max() < tol_v * max(1.0, np.abs(tr.yd_dot).max())
    assert np.abs(dyd - tr.yd_ddot[k]).max() < tol_a * max(1.0, np.abs(tr.yd_ddot).max())
    # the path satisfies the 9 constraints of (3.33): Â(q̂) dq̂/dt = 0 with dq̂/dt by finite differences
    dq = _d4(tr.qhat, dt)[idx]
    res = max(np.abs(constraint_matrix(p, tr.qhat[kk]) @ dq[i]).max() for i, kk in enumerate(k))
    assert res < tol_c * max(1.0, np.abs(dq).max())


def test_figure_eight_is_kinematically_consistent():
    dt = 0.01
    tr = build_trajectory(P4, FIG8_SPEED, FIG8_STEER, 60.0, dt_s=dt)
    corners = [10, 11, 12, 13, 40, 41, 43, 44]
    _check_consistency(P4, tr, corners, dt, tol_v=1e-6, tol_a=1e-5, tol_c=1e-6)
    np.testing.assert_allclose(tr.y_d[0], 0.0, atol=1e-12)  # §4.5.1: q̂_d(0) puts y_d(0) at 0
    # y_d is the look-ahead output (3.46) of the integrated path
    for k in (0, 1234, 4567, tr.t.size - 1):
        np.testing.assert_allclose(look_ahead(P4, tr.q[k]), tr.y_d[k], atol=1e-12)
    # final steering = sum of the commands
    assert tr.delta_p[-1] == pytest.approx(0.3 - 0.6, abs=1e-12)


def test_sample_matches_finite_differences_and_nodes():
    tr = build_trajectory(P5, [{"kind": "const_accel", "duration_s": 20.0, "accel_mps2": 0.3}],
                [{"kind": "trapezoid", "t_start_s": 3.0, "rise_s": 0.5, "hold_s": 1.0, "fall_s": 0.5, "rate_rad_s": 0.2}],
                20.0, dt_s=0.02)
    rng = np.random.default_rng(1)
    h = 1e-4
    for t in rng.uniform(0.1, 19.9, 40):
        y, yd, ydd = tr.sample(t)
        yp, ydp, _ = tr.sample(t + h)
        ym, ydm, _ = tr.sample(t - h)
        np.testing.assert_allclose((yp - ym) / (2 * h), yd, atol=1e-6)
        np.testing.assert_allclose((ydp - ydm) / (2 * h), ydd, atol=1e-5)
    for k in (0, 17, 333, tr.t.size - 1):
        y, yd, ydd = tr.sample(tr.t[k])
        np.testing.assert_array_equal(y, tr.y_d[k])
        np.testing.assert_array_equal(yd, tr.yd_dot[k])
    # sampling between nodes is close to an independent finer build (integration accuracy)
    fine = build_trajectory(P5, [{"kind": "const_accel", "duration_s": 20.0, "accel_mps2": 0.3}],
                  [{"kind": "trapezoid", "t_start_s": 3.0, "rise_s": 0.5, "hold_s": 1.0, "fall_s": 0.5, "rate_rad_s": 0.2}],
                  20.0, dt_s=0.005)
    for t in rng.uniform(0.1, 19.9, 20):
        for a, b in zip(tr.sample(t), fine.sample(t)):
            np.testing.assert_allclose(a, b, atol=1e-6)


def test_straight_line_constant_acceleration_is_exact():
    a = 0.18
    tr = build_trajectory(P4, [{"kind": "const_accel", "duration_s": 30.0, "accel_mps2": a}], [], 30.0, dt_s=0.05)
    for t in (0.0, 7.3, 30.0):
        y, yd, ydd = tr.sample(t)
        np.testing.assert_allclose(y, [0.5 * a * t * t, 0.0], atol=1e-9)
        np.testing.assert_allclose(yd, [a * t, 0.0], atol=1e-9)
        np.testing.assert_allclose(ydd, [a, 0.0], atol=1e-9)


def test_steady_turn_is_a_circle():
    # constant speed and steering: the look-ahead point moves on a circle at constant speed
    qh0 = qhat_from_pose(P5, 0.0, 0.0, 0.0, delta_p=0.25)
    tr = build_trajectory(P5, [], [], 30.0, qhat0=qh0, v0_mps=1.5, dt_s=0.01)
    sp = np.linalg.norm(tr.yd_dot, axis=1)
    np.testing.assert_allclose(sp, sp[0], rtol=1e-9)
    np.testing.assert_allclose(np.sum(tr.yd_dot * tr.yd_ddot, axis=1), 0.0, atol=1e-9)
    R = sp[0] ** 2 / np.linalg.norm(tr.yd_ddot[0])
    centre = tr.y_d[0] + R * tr.yd_ddot[0] / np.linalg.norm(tr.yd_ddot[0])
    np.testing.assert_allclose(np.linalg.norm(tr.y_d - centre, axis=1), R, atol=1e-6)
    # body yaw rate from the integrated path equals speed / turning radius of the body origin
    g = P5.geometry
    R_body = g.L / math.tan(0.25) + g.c  # instantaneous centre on the centre-axle line (rear wheels skid)
    thd = np.gradient(tr.theta, tr.t)
    np.testing.assert_allclose(thd[5:-5], 1.5 / R_body, rtol=1e-6)


def test_q_dot_is_N_eta_along_the_path():
    tr = build_trajectory(P5, [{"kind": "sin_growing", "duration_s": 20.0, "gain_mps2_per_s": 0.02, "period_s": 7.5}],
                [{"kind": "trapezoid", "t_start_s": 5.0, "rise_s": 1.0, "hold_s": 0.0, "fall_s": 1.0, "angle_rad": -0.2}],
                20.0, dt_s=0.01, v0_mps=1.0)
    dt = 0.01
    k = _smooth_interior(tr, [5, 6, 7, 20], dt)
    dq = _d4(tr.q, dt)[k - 2]
    for i in range(0, k.size, 97):
        np.testing.assert_allclose(dq[i], null_basis(P5, tr.q[k[i]]) @ tr.eta[k[i]], atol=1e-7)
    assert tr.speed.min() > 0


def test_ch5_profile_is_expressible():
    # §5.5: (5.77) for 30 s (as printed, v = 0.4 t sin²(4πt/30) back to 0 at 30 s), then 0.3 m/s²
    # for 8 s, hold to 55 s, brake 0.05 for 5 s, hold 5 s, accelerate 0.05 for 10 s, hold.
    speed = [
        {"kind": "sin2_speed", "duration_s": 30.0, "gain_mps_per_s": 0.4, "period_s": 7.5},
        {"kind": "const_accel", "duration_s": 8.0, "accel_mps2": 0.3},
        {"kind": "hold", "duration_s": 17.0},
        {"kind": "const_accel", "duration_s": 5.0, "accel_mps2": -0.05},
        {"kind": "hold", "duration_s": 5.0},
        {"kind": "const_accel", "duration_s": 10.0, "accel_mps2": 0.05},
    ]
    steer = [{"kind": "trapezoid", "t_start_s": 40.0, "rise_s": 0.5, "hold_s": 1.0, "fall_s": 0.5, "angle_rad": 0.3}]
    tr = build_trajectory(P5, speed, steer, 90.0, dt_s=0.02)
    assert tr.speed_at(30.0) == pytest.approx(0.0, abs=1e-9)
    assert tr.speed_at(38.0) == pytest.approx(2.4, abs=1e-9)
    assert tr.speed_at(89.0) == pytest.approx(2.4 - 0.25 + 0.5, abs=1e-9)
    assert tr.speed.min() >= 0.0


@settings(max_examples=8, deadline=None, derandomize=True)
@given(
    a=st.floats(0.02, 0.5),
    d1=st.floats(-0.5, 0.5),
    d2=st.floats(-0.5, 0.5),
    t1=st.floats(1.0, 4.0),
    rise=st.floats(0.2, 1.5),
    yaw0=st.floats(-3.0, 3.0),
)
def test_random_profiles_are_consistent(a, d1, d2, t1, rise, yaw0):
    dt = 0.01
    steer = [
        {"kind": "trapezoid", "t_start_s": t1, "rise_s": rise, "hold_s": 0.5, "fall_s": rise, "angle_rad": d1},
        {"kind": "trapezoid", "t_start_s": t1 + 2 * rise + 1.0, "rise_s": rise, "hold_s": 0.0, "fall_s": rise, "angle_rad": d2},
    ]
    corners = [t1, t1 + rise, t1 + rise + 0.5, t1 + 2 * rise + 0.5, t1 + 2 * rise + 1.0, t1 + 3 * rise + 1.0, t1 + 4 * rise + 1.0]
    speed = [{"kind": "const_accel", "duration_s": 6.0, "accel_mps2": a}, {"kind": "hold", "duration_s": 2.0}]
    tr = build_trajectory(P5, speed, steer, 12.0, qhat0=qhat_from_pose(P5, 1.0, -2.0, yaw0), dt_s=dt)
    # node grid stays uniform only between corners; the 5-point stencils skip any corner
    _check_consistency(P5, tr, corners + [6.0, 8.0], dt, tol_v=1e-6, tol_a=2e-5, tol_c=1e-6)


# ---- rejection ------------------------------------------------------------------------------


def test_backward_profile_is_rejected_with_assumption_3_8():
    speed = [{"kind": "const_accel", "duration_s": 5.0, "accel_mps2": 0.2}, {"kind": "const_accel", "duration_s": 10.0, "accel_mps2": -0.2}]
    with pytest.raises(TrajectoryError, match=r"speed_segments\[1\].*negative.*Assumption 3.8"):
        build_trajectory(P4, speed, [], 15.0)
    with pytest.raises(TrajectoryError, match=r"v0_mps.*Assumption 3.8"):
        build_trajectory(P4, [], [], 5.0, v0_mps=-0.1)
    # a sinusoidal acceleration from rest dips backwards after its first half period
    with pytest.raises(TrajectoryError, match=r"speed_segments\[0\].*sin_growing.*|speed_segments\[0\]: the forward speed"):
        build_trajectory(P4, [{"kind": "sin_growing", "duration_s": 20.0, "gain_mps2_per_s": 0.05, "period_s": 7.5}], [], 20.0)
    # a profile ending exactly at zero speed and holding there is fine (standing, not reversing)
    tr = build_trajectory(P4, [{"kind": "const_accel", "duration_s": 2.0, "accel_mps2": 0.5},
                               {"kind": "const_accel", "duration_s": 2.0, "accel_mps2": -0.5}], [], 6.0)
    assert abs(tr.speed[-1]) < 1e-12


@pytest.mark.parametrize(
    "speed,steer,match",
    [
        ([{"kind": "jerk", "duration_s": 1.0}], [], r"speed_segments\[0\]\.kind"),
        ([{"kind": "const_accel", "duration_s": 1.0}], [], r"speed_segments\[0\].*accel_mps2"),
        ([{"kind": "hold", "duration_s": -1.0}], [], r"speed_segments\[0\]\.duration_s"),
        ([{"kind": "hold", "duration_s": 1.0, "accel": 2}], [], r"speed_segments\[0\].*accel.*unknown key"),
        ([{"kind": "hold", "duration_s": "5"}], [], r"duration_s.*finite number"),
        ([], [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0}], r"steer_segments\[0\].*angle_rad"),
        ([], [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 0.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": 0.1}], r"rise_s"),
        ([], [{"kind": "ramp", "t_start_s": 1.0}], r"steer_segments\[0\]\.kind"),
        ([], [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": 0.1},
              {"kind": "trapezoid", "t_start_s": 2.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": 0.1}],
         r"steer_segments\[1\]\.t_start_s"),
        ([], [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0, "angle_rad": -1.3}],
         r"steer_segments\[0\].*out of range"),
    ],
)
def test_bad_segments_name_the_key(speed, steer, match):
    with pytest.raises(TrajectoryError, match=match):
        build_trajectory(P4, speed, steer, 10.0, v0_mps=1.0)


def test_inconsistent_initial_configuration_is_rejected():
    qh = thesis_qhat0(P4).copy()
    qh[2] = 0.3  # yaw without the matching centre-wheel angles (3.41)
    with pytest.raises(TrajectoryError, match=r"qhat0\[theta\]"):
        build_trajectory(P4, [], [], 1.0, qhat0=qh)
    with pytest.raises(TrajectoryError, match=r"outside"):
        build_trajectory(P4, [], [], 1.0).sample(1.5)


def test_deterministic():
    a = build_trajectory(P4, FIG8_SPEED, FIG8_STEER, 15.0, dt_s=0.02)
    b = build_trajectory(P4, FIG8_SPEED, FIG8_STEER, 15.0, dt_s=0.02)
    np.testing.assert_array_equal(a.qhat, b.qhat)
    np.testing.assert_array_equal(a.yd_ddot, b.yd_ddot)
    assert not a.qhat.flags.writeable
