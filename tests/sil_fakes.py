"""Test doubles for the SIL harness tests: a straight-line plant with Coulomb wheels, a speed controller.

They satisfy the plant and controller contracts of docs/architecture.md, so the loop, the
recorder, the metrics and the CLI can be tested before (and independently of) the real pieces.

``LinePlant``: the rover moves along world x only. Body mass ``M`` (whole rover), wheel spin
inertia ``Jwy``, radius ``Rw``, fixed normal loads ``N`` (6,), Coulomb friction ``mu`` per wheel.
Each step solves the stick/slip active set exactly: sticking wheels satisfy ``Rw ω̇ = v̇``; a
wheel whose required force exceeds ``mu N`` slips with force ``mu N sign``; a slipping wheel
re-sticks when its slip speed changes sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rovertrac.measurement import Measurement
from sil.plants.truth import Truth


class LinePlant:
    def __init__(self, params, dt: float, normal=None, mu=None, nan_at_s: float | None = None) -> None:
        g = params.geometry
        self.params = params
        self.Rw = g.Rw
        self.Jw = params.inertia.Jwy
        self.M = params.inertia.m_total
        grav = params.inertia.gu
        self.N = np.full(6, self.M * grav / 6.0) if normal is None else np.asarray(normal, float).copy()
        self.mu = np.asarray(params.friction.mu_long if mu is None else mu, float).copy()
        self.dt = float(dt)
        self.nan_at_s = nan_at_s
        self.force_filter = "none (exact forces of the test plant)"
        self.reset()

    def reset(self, qhat0=None) -> None:
        self.t = 0.0
        self._k = 0
        self.x = 0.0 if qhat0 is None else float(qhat0[0])
        self.y = 0.0 if qhat0 is None else float(qhat0[1])
        self.v = 0.0
        self.psi = np.zeros(6)
        self.w = np.zeros(6)
        self.F = np.zeros(6)
        self.slip = np.zeros(6, bool)

    def _solve(self, tau: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        R, J, M = self.Rw, self.Jw, self.M
        slip = self.slip.copy()
        s_vel = self.w * R - self.v
        for _ in range(8):
            F = np.zeros(6)
            sign = np.sign(s_vel)
            F[slip] = self.mu[slip] * self.N[slip] * sign[slip]
            stick = ~slip
            # M vdot = sum F;  sticking: F = (tau - J vdot / R) / R
            ns = stick.sum()
            vdot = (F[slip].sum() + tau[stick].sum() / R) / (M + ns * J / R**2)
            F[stick] = (tau[stick] - J * vdot / R) / R
            over = stick & (np.abs(F) > self.mu * self.N)
            if not over.any():
                break
            slip |= over
            s_vel = np.where(over, np.sign(F) * 1e-9, s_vel)
        wdot = np.where(stick, vdot / R, (tau - F * R) / J)
        return vdot, wdot, F, slip  # type: ignore[return-value]

    def step(self, tau_wheels, tau_steer) -> None:
        tau = np.asarray(tau_wheels, float)
        vdot, wdot, F, slip = self._solve(tau)
        dt = self.dt
        v_new = self.v + vdot * dt
        w_new = self.w + wdot * dt
        # re-stick a slipping wheel whose slip speed crosses zero
        s_old = self.w * self.Rw - self.v
        s_new = w_new * self.Rw - v_new
        restick = slip & (np.sign(s_old) != np.sign(s_new)) & (np.abs(s_old) > 0)
        w_new = np.where(restick, v_new / self.Rw, w_new)
        slip = slip & ~restick
        self.x += 0.5 * (self.v + v_new) * dt
        self.psi += 0.5 * (self.w + w_new) * dt
        self.v, self.w, self.F, self.slip = v_new, w_new, F, slip
        self._k += 1
        self.t = self._k * dt
        if self.nan_at_s is not None and self.t >= self.nan_at_s:
            self.v = float("nan")

    def sensors(self) -> Measurement:
        return Measurement(t=self.t, base_xy=[self.x, self.y], yaw=0.0, base_vel_xy=[self.v, 0.0], yaw_rate=0.0,
                           wheel_angle=self.psi, wheel_rate=self.w, steer_angle=[0.0, 0.0], steer_rate=[0.0, 0.0])

    def truth(self) -> Truth:
        f = np.zeros((6, 3))
        f[:, 0] = self.F
        f[:, 2] = self.N
        s = np.zeros((6, 2))
        s[:, 0] = self.w * self.Rw - self.v
        return Truth(t=self.t, force_wheel=f, force_wheel_filtered=f.copy(), slip_vel=s,
                     in_contact=np.ones(6, bool), base_pose=np.array([self.x, self.y, 0.0, 0.0]))


@dataclass(frozen=True)
class Out:
    tau_wheels: np.ndarray
    tau_steer: np.ndarray
    record: dict


class RampController:
    """Tracks x_d(t) with a_d(t) = jerk * t (constant jerk) by equal wheel torques + PD on the output error."""

    def __init__(self, params, jerk: float = 0.02, kp: float = 4.0, kd: float = 4.0, n_static=None) -> None:
        self.params = params
        self.jerk, self.kp, self.kd = jerk, kp, kd
        g = params.geometry
        self.offset = np.array([g.L + g.l, g.c])  # y = base + offset on a straight line (yaw 0)
        self.Meff = params.inertia.m_total + 6 * params.inertia.Jwy / g.Rw**2
        self.n_static = np.full(6, params.inertia.m_total * params.inertia.gu / 6) if n_static is None else n_static

    def initial_state(self, meas):
        return (float(meas.t), np.array(meas.base_xy, float))

    def step(self, state, meas):
        t = float(meas.t)
        j = self.jerk
        x0 = state[1][0]
        xd, vd, ad = x0 + j * t**3 / 6, j * t**2 / 2, j * t
        y = np.array(meas.base_xy) + self.offset
        y_d = np.array([xd + self.offset[0], state[1][1] + self.offset[1]])
        e = y_d - y
        edot = np.array([vd - meas.base_vel_xy[0], -meas.base_vel_xy[1]])
        a = ad + self.kp * e[0] + self.kd * edot[0]
        tau = np.full(6, self.Meff * a * self.params.geometry.Rw / 6)
        lam = np.concatenate([[0.0, 0.0], tau / self.params.geometry.Rw])
        rec = {"y": y, "y_d": y_d, "e": e, "ydd_d": np.array([ad, 0.0]), "v_eq": np.array([a - ad, 0.0]),
               "v_s": np.zeros(2), "tau": tau, "tau_par": tau.copy(), "W_tau_a": np.zeros(6),
               "lambda_hat": lam, "n_hat": self.n_static.copy(), "d_hat": np.zeros(2),
               "alloc_mode": "pinv", "nullspace_residual": 0.0}
        return state, Out(tau_wheels=tau, tau_steer=np.zeros(2), record=rec)


def fake_scenario(name: str, sim: str, variants: dict[str, str], extra: str = "") -> str:
    """A scenario file's text for the test doubles (the ``fakes`` fixture of tests/conftest.py):
    1 s of 0.2 m/s² acceleration, PID tracking, pinv distribution; ``sim`` and each variant's
    overrides as YAML flow mappings, ``extra`` more top-level lines before ``variants``."""
    lines = [f"name: {name}", "plant: mujoco", "trajectory:", "  speed_segments:",
             "    - {kind: const_accel, duration_s: 1.0, accel_mps2: 0.2}",
             "controller: {tracking: pid, distribution: pinv}", f"sim: {sim}", *extra.splitlines(), "variants:",
             *(f"  {k}: {v}" for k, v in variants.items())]
    return "\n".join(lines) + "\n"
