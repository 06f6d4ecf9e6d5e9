"""Traction on the ideal plant (Ch. 5 case): exact λ, unchanged tracking, Prop. 6.1 end to end."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.controller import Controller, ControllerConfig
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, traction_initial_state, traction_step
from rovertrac.trajectory import build_trajectory, thesis_qhat0
from rovertrac.wheels import tau7_to_wheels
from sil.plants.ideal import IdealPlant

P5 = builtin("thesis-ch5")


def _plant_at(p, qhat, eta, tau7):
    """A fresh ideal plant at (q̂, η) holding τ7 (its multipliers are those of this state)."""
    pl = IdealPlant(p, dt=1e-3, n_inputs=7, qhat0=qhat, eta0=eta)
    tw, tsp = tau7_to_wheels(tau7)
    pl._tau8 = pl._tau8_from(tw, np.array([tsp, 0.0]))
    return pl


@pytest.mark.parametrize("allocator", ["pinv", "optimal", "minimax"])
def test_lambda_hat_equals_the_plant_constraint_forces(allocator):
    """λ̂ of the traction stage (at the applied τ = τ∥ + W τa) equals the ideal plant's
    multipliers λ̂[1:] of Â (3.33) to 1e-8 relative, over random forward states and torques."""
    rng = np.random.default_rng(2)
    cfg = TractionConfig.from_params(P5, allocator=allocator)
    worst = 0.0
    for k in range(40):
        qh = np.zeros(11)
        qh[:3] = rng.uniform(-3, 3, 3)
        qh[3:10] = rng.uniform(-3, 3, 7)
        qh[10] = 0.0 if k % 4 == 0 else rng.uniform(-0.6, 0.6)
        eta = np.array([rng.uniform(0.0, 8.0), rng.uniform(-0.5, 0.5)])
        pl = IdealPlant(P5, dt=1e-3, n_inputs=7, qhat0=qh, eta0=eta)
        meas = pl.sensors()
        tau_par = rng.uniform(-40, 40, 7)
        tau7, rec, _ = traction_step(P5, cfg, traction_initial_state(P5, cfg), meas, tau_par, 1e-3)
        lam_true = _plant_at(P5, pl.qhat, eta, tau7).multipliers()[1:]
        err = np.max(np.abs(rec["lambda_hat"] - lam_true)) / np.max(np.abs(lam_true))
        worst = max(worst, err)
    assert worst <= 1e-8


def _ch5_traj(p, t_end):
    # Ch. 5 shape (§5.6): accelerate on a straight line, then one steering command
    return build_trajectory(p, [{"kind": "const_accel", "duration_s": t_end, "accel_mps2": 0.3}],
                            [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 0.5, "hold_s": 0.5, "fall_s": 0.5,
                              "angle_rad": 0.2}], t_end_s=t_end, qhat0=thesis_qhat0(p), dt_s=0.01)


def _closed_loop(distribution, t_end=3.0, observer=False):
    p = P5
    traj = _ch5_traj(p, t_end)
    ctrl = Controller(p, ControllerConfig(tracking="pid", distribution=distribution, observer=observer, n_inputs=7),
                      traj)
    q0 = thesis_qhat0(p).copy()
    q0[:2] += (0.05, -0.03)
    plant = IdealPlant(p, dt=1e-3, n_inputs=7, qhat0=q0, eta0=np.array([0.5, 0.0]))
    st = ctrl.initial_state(plant.sensors())
    ys, modes, recs = [], [], []
    for _ in range(int(round(t_end / 1e-3))):
        st, o = ctrl.step(st, plant.sensors())
        ys.append(o.record["y"].copy())
        tr = o.record["traction"]
        modes.append(tr["mode"])
        recs.append(tr)
        plant.step(o.tau_wheels, o.tau_steer)
    return np.array(ys), modes, recs


def test_optimal_distribution_leaves_the_output_unchanged():
    """Ch. 5 case on the ideal plant, PID tracking (§5.6): the output trajectory with the thesis
    optimum equals the one with Pinv to 1e-6 m (ker Br2 ⊆ ker Br1, Prop. 6.1), while the torques
    and tractive forces differ; both straight and curve modes are exercised."""
    y_p, _, rec_p = _closed_loop("pinv")
    y_o, modes, rec_o = _closed_loop("optimal")
    assert "straight" in modes and "curve" in modes
    assert np.max(np.abs(y_o - y_p)) <= 1e-6
    dtau = max(np.max(np.abs(a["tau7"] - b["tau7"])) for a, b in zip(rec_o, rec_p))
    assert dtau > 1.0  # the distribution really acts
