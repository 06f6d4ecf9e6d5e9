"""Force estimates from the wheel-level sensors, and their fusion with the body model.

Beyond the thesis (whose estimates (5.14)/(5.15) use the body's motion alone): the estimators
``wheel-dynamics``, ``suspension`` and ``fused`` of ``controller.estimator`` read the
wheel-level channels of :class:`rovertrac.measurement.Measurement` (``wheel_rate``,
``wheel_torque``, ``suspension``, ``suspension_rate``, ``accel``, ``gyro``). Wheel arrays are
FL..RR here; :func:`corrected_parts` hands the results to the traction stage in the thesis
orders of :class:`rovertrac.estimation.ForceParts`.

Derivatives (``rate_filter``). A measured rate x_k (every control period dt) gives its
derivative through a first-order low-pass of the backward difference, the discrete form of
s / (T s + 1)::

    ẋ̂_k = a ẋ̂_{k-1} + (1 − a) (x_k − x_{k-1}) / dt,     a = exp(−dt / T)            (F1)

(T = ``SensingOptions.T_s``; group delay ≈ T + dt/2). White noise σ on x gives ẋ̂ a standard
deviation σ_d = σ (1 − a)/dt · √(2/(1 + a)) (the stationary variance of (F1) driven by the
differenced noise: ẋ̂_k = (1 − a)/dt (e_k − (1 − a) Σ_{j≥1} a^{j−1} e_{k−j})).

Wheel dynamics (the spin row of the wheel, any contact angle: the moment of the contact force
about the axle is r F_t with F_t along the tread, the truth's ``long`` axis)::

    Jwy ω̇_i = τ_i − Rw F_t,i     ⇒     F̂_t,i(τ) = (τ_i − Jwy ω̇̂_i) / Rw                  (W1)

τ_i is the torque the estimate is for (the allocator's τ∥ + W τa, clipped to ``tau_max`` when
the motors have a limit: what the motor will deliver), ω̇̂_i from (F1) on ``wheel_rate``. The
measured ``wheel_torque`` (after the actuator limit) gives the estimate's reference point
(the force the last hold produced, F̂_t,i(τ_meas)); no spin-joint friction is modelled.

Suspension (the wheel's balance along the slide, the chassis z axis ẑ, unsprung mass mw)::

    F_z,i = k_i d_i + c_i ḋ_i + mw (f_z,i + d̈_i)                                          (S1)
    f_z,i = f_z + (ω̇ × r_i)_z + (ω × (ω × r_i))_z                                          (S2)

d_i the deflection from the spring reference (compression positive), f the IMU's specific
force and ω the gyro (body frame, IMU at the body origin), r_i = (x_i, y_i, 0) the slide's
attachment, d̈_i and ω̇ from (F1). F_z,i is the ground force along ẑ: the contact normal
force when the contact normal is ẑ (level or rigidly pitched ground); on rough ground the
normal tilts by α against ẑ and F_z = N cos α + (tangential terms), a model error stated in
the uncertainty (``SensingOptions.sigma_tilt``).

Fusion (``fused``; each estimate with its standard deviation σ):

* normal: per wheel, the weighted least-squares combination of (S1) (σ_s from the sensor
  noise through (S1) and the tilt term) and the body model (5.15) with the attitude terms
  (σ_m = ``sigma_model_normal``): n̂ = (n_s/σ_s² + n_m/σ_m²) / (1/σ_s² + 1/σ_m²),
  σ² = 1 / (1/σ_s² + 1/σ_m²);
* longitudinal: (W1) combined the same way with the model's λ (σ_w from the rate and torque
  noise through (W1) and (F1); σ_m = ``sigma_model_long``);
* lateral: the planar balance of (5.14)'s derivation, with the measured motion in place of the
  modelled one: the ground wrench on the rover is m_t f_b (body x, y; the specific force
  already holds gravity) and the yaw moment M_o = m33 ψ̈ + m13 ẍ + m23 ÿ (ψ̈ = ω̇_z from (F1)),
  and the two axle lateral forces follow from the longitudinal ones (W1) exactly as in
  :meth:`rovertrac.estimation.TractionEstimator.force_parts`; combined with the model's by the
  same weighted mean (σ_b from the accelerometer, gyro and longitudinal σ; σ_m =
  ``sigma_model_lat``).

Frames: normal along the truth's contact normal (estimated as ẑ), longitudinal along the
tread (the truth's ``long`` axis), lateral the axle's total along the body y axis (the truth's
sum of the two wheels' ``lat``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["ESTIMATORS", "SENSOR_ESTIMATORS", "SensingOptions", "SensingState", "sensing_initial_state",
           "sensing_update", "rate_filter", "filter_noise_gain", "suspension_force", "wheel_dynamics_force",
           "WheelEstimates", "wheel_estimates", "corrected_parts", "balance_lateral"]

ESTIMATORS = ("attitude", "thesis-flat", "wheel-dynamics", "suspension", "fused")
SENSOR_ESTIMATORS = ("wheel-dynamics", "suspension", "fused")

# wheel order FL..RR inside the thesis orders: τ7 / ForceParts wheel vectors [FR CL CR RL RR FL],
# n (5.72) [CL CR RL RR FL FR], λ long entries 2..7 = FL..RR
_T7 = (5, 0, 1, 2, 3, 4)  # wheel j's index in the τ7 wheel vectors
_NW = (4, 5, 0, 1, 2, 3)  # wheel j's index in n (5.72)


@dataclass(frozen=True)
class SensingOptions:
    """Filter and uncertainty settings of the sensor estimators.

    T_s : [s] time constant of the derivative filter (F1). 0.02 s: two control periods at
        100 Hz, well above the suspension's 5 Hz wheel mode's needs and ~12 dB of noise
        reduction against the raw difference. The scenario adapter (sil/scenario/adapters.py)
        keeps it where a differentiated channel (wheel rate, suspension rate, gyro) is noisy and
        uses half a control period where none is: there the filter has no noise to reduce and
        its lag (≈ T + dt/2) is the whole of its error (docs/results.md).
    sigma_* : the sensors' noise standard deviations (``sensing.noise``: a real controller knows
        its sensors' data sheets), propagated into each estimate's σ.
    sigma_tilt : [-] relative model error of (S1) from the unknown contact-normal tilt (1 − cos α
        with α ≈ 0.2 rad at the shipped heightfield's steepest cells: 0.02).
    sigma_model_normal, sigma_model_long, sigma_model_lat : [N] the body model's error per
        wheel / axle when the ground is not the model's (rough ground: the terrain-driven force
        the model cannot see). Normal 20 N and lateral 20 N: about the rms of the true force about
        its per-wheel (per-axle) mean on the shipped rough-terrain run (21 N, 24 N;
        docs/results.md); longitudinal 5 N: a stated prior of the order of the delivered-torque
        baseline's rms error over that run's first 20 s (3.5 N). Not fitted to a test.
    """

    T_s: float = 0.02
    sigma_wheel_rate: float = 0.0
    sigma_wheel_torque: float = 0.0
    sigma_suspension: float = 0.0
    sigma_suspension_rate: float = 0.0
    sigma_accel: float = 0.0
    sigma_gyro: float = 0.0
    sigma_tilt: float = 0.02
    sigma_model_normal: float = 20.0
    sigma_model_long: float = 5.0
    sigma_model_lat: float = 20.0


class SensingState(NamedTuple):
    """The filters' memory: the last rates and the filtered derivatives (F1). ``started``:
    False before the first sample (derivatives 0)."""

    started: bool
    w: tuple  # (6,) last wheel rates [rad/s]
    w_dot: tuple  # (6,) ω̇̂ [rad/s²]
    sr: tuple  # (6,) last suspension rates [m/s]
    s_dd: tuple  # (6,) d̈̂ [m/s²]
    g: tuple  # (3,) last gyro [rad/s]
    g_dot: tuple  # (3,) ω̇̂ body [rad/s²]


def sensing_initial_state() -> SensingState:
    z6, z3 = (0.0,) * 6, (0.0,) * 3
    return SensingState(False, z6, z6, z6, z6, z3, z3)


def rate_filter(prev_x: float, x: float, prev_dot: float, dt: float, T: float) -> float:
    """One step of (F1): the filtered derivative of x."""
    a = math.exp(-dt / T) if T > 0 else 0.0
    return a * prev_dot + (1.0 - a) * (x - prev_x) / dt


def filter_noise_gain(dt: float, T: float) -> float:
    """σ of (F1)'s output per unit σ of white noise on x: (1 − a)/dt · √(2/(1 + a))."""
    a = math.exp(-dt / T) if T > 0 else 0.0
    return (1.0 - a) / dt * math.sqrt(2.0 / (1.0 + a))


def sensing_update(st: SensingState, meas, dt: float, T: float) -> SensingState:
    """The filters (F1) advanced by one measurement."""
    w = tuple(meas.wheel_rate.tolist())
    sr = tuple(meas.suspension_rate.tolist())
    g = tuple(meas.gyro.tolist())
    if not st.started:
        return SensingState(True, w, (0.0,) * 6, sr, (0.0,) * 6, g, (0.0,) * 3)
    f = rate_filter
    return SensingState(True, w, tuple(f(a, b, c, dt, T) for a, b, c in zip(st.w, w, st.w_dot)), sr,
                        tuple(f(a, b, c, dt, T) for a, b, c in zip(st.sr, sr, st.s_dd)), g,
                        tuple(f(a, b, c, dt, T) for a, b, c in zip(st.g, g, st.g_dot)))


def suspension_force(p, d, d_rate, d_acc, f_body, omega, omega_dot) -> np.ndarray:
    """F_z (6,) [N] of (S1)-(S2) FL..RR: the ground force along the chassis z axis."""
    s, m = p.suspension, p.inertia
    xy = p.geometry.wheel_xy()
    x, y = xy[:, 0], xy[:, 1]
    wx, wy, wz = omega
    ax, ay, _ = omega_dot
    fz = f_body[2] + (ax * y - ay * x) + wz * (wx * x + wy * y)  # (S2)
    return s.stiffness6() * np.asarray(d, float) + s.damping6() * np.asarray(d_rate, float) + m.mw * (
        fz + np.asarray(d_acc, float))  # (S1)


def wheel_dynamics_force(p, tau, w_dot) -> np.ndarray:
    """F_t (6,) [N] of (W1) FL..RR for the wheel torques ``tau`` and spin accelerations."""
    return (np.asarray(tau, float) - p.inertia.Jwy * np.asarray(w_dot, float)) / p.geometry.Rw  # (W1)


class WheelEstimates(NamedTuple):
    """What the sensors say at the measured state (FL..RR; lateral per axle front, centre), and σ."""

    normal: np.ndarray  # (6,) [N] (S1)
    normal_sigma: np.ndarray  # (6,) [N]
    long_meas: np.ndarray  # (6,) [N] (W1) at the measured (delivered) torque
    long_sigma: np.ndarray  # (6,) [N]
    w_dot: np.ndarray  # (6,) ω̇̂ [rad/s²]


def wheel_estimates(p, opts: SensingOptions, st: SensingState, meas, dt: float) -> WheelEstimates:
    """(S1) and (W1) at the measurement, with σ from the sensor noise (and the tilt for (S1))."""
    gd = np.array(st.g_dot)
    Fz = suspension_force(p, meas.suspension, meas.suspension_rate, np.array(st.s_dd), meas.accel, meas.gyro, gd)
    s, m = p.suspension, p.inertia
    gain = filter_noise_gain(dt, opts.T_s)
    xy = p.geometry.wheel_xy()
    arm = np.hypot(xy[:, 0], xy[:, 1])
    var_s = ((s.stiffness6() * opts.sigma_suspension) ** 2 + (s.damping6() * opts.sigma_suspension_rate) ** 2
             + (m.mw * opts.sigma_suspension_rate * gain) ** 2 + (m.mw * opts.sigma_accel) ** 2
             + (m.mw * arm * opts.sigma_gyro * gain) ** 2 + (opts.sigma_tilt * Fz) ** 2)
    wd = np.array(st.w_dot)
    Ft = wheel_dynamics_force(p, meas.wheel_torque, wd)
    sig_t = np.full(6, math.hypot(opts.sigma_wheel_torque, m.Jwy * opts.sigma_wheel_rate * gain) / p.geometry.Rw)
    return WheelEstimates(Fz, np.sqrt(var_s), Ft, sig_t, wd)


def _wmean(a: float, sa: float, b: float, sb: float) -> tuple[float, float]:
    """Weighted least-squares mean of two estimates with σ sa, sb (either may be 0: exact)."""
    if sa <= 0.0:
        return a, 0.0
    if sb <= 0.0:
        return b, 0.0
    wa, wb = 1.0 / (sa * sa), 1.0 / (sb * sb)
    return (wa * a + wb * b) / (wa + wb), 1.0 / math.sqrt(wa + wb)


def corrected_parts(est, fp, s, form: str, we: WheelEstimates, st: SensingState, meas, opts: SensingOptions,
                    dt: float, tau_max: float | None):
    """(ForceParts with λ0, n0 replaced by the chosen estimator's, σ_n (6,) FL..RR, σ_λ (8,) λ order).

    ``fp`` are the model's force parts at τ∥ (attitude terms), ``s`` the state scalars; the
    allocator keeps the model's sensitivities to τa (D of (5.14)/(5.15)) around the corrected
    values, so a measured force moves the ratios, the optimum and the comparison allocators'
    inputs. σ entries are NaN where the estimate is the model's.
    """
    p = est.p
    lam = list(fp.lam0)
    n = list(fp.n0)
    sn = [math.nan] * 6
    sl = [math.nan] * 8
    tau_w = [fp.tau[_T7[j]] for j in range(6)]  # τ∥ FL..RR
    if tau_max is not None:  # what the motors will deliver
        tau_w = [min(tau_max, max(-tau_max, x)) for x in tau_w]
    if form in ("wheel-dynamics", "fused"):
        Ft = wheel_dynamics_force(p, tau_w, we.w_dot)  # (W1) at the torque of the estimate
        for j in range(6):
            if form == "fused":
                lam[2 + j], sl[2 + j] = _wmean(float(Ft[j]), float(we.long_sigma[j]), lam[2 + j], opts.sigma_model_long)
            else:
                lam[2 + j], sl[2 + j] = float(Ft[j]), float(we.long_sigma[j])
    if form in ("suspension", "fused"):
        for j in range(6):
            i = _NW[j]
            if form == "fused":
                n[i], sn[j] = _wmean(float(we.normal[j]), float(we.normal_sigma[j]), n[i], opts.sigma_model_normal)
            else:
                n[i], sn[j] = float(we.normal[j]), float(we.normal_sigma[j])
    if form == "fused":
        lF, lC, sF, sC = balance_lateral(est, s, we.long_meas, we.long_sigma, meas.accel, st.g_dot[2],
                                         opts, filter_noise_gain(dt, opts.T_s))
        dtau = [tau_w[j] - float(meas.wheel_torque[j]) for j in range(6)]  # estimate's torque − delivered
        lF += sum(fp.gF[_T7[j]] * dtau[j] for j in range(6))  # the model's ∂λ_lat/∂τ
        lC += sum(fp.gC[_T7[j]] * dtau[j] for j in range(6))
        lam[0], sl[0] = _wmean(lF, sF, lam[0], opts.sigma_model_lat)
        lam[1], sl[1] = _wmean(lC, sC, lam[1], opts.sigma_model_lat)
    return fp._replace(lam0=lam, n0=n), sn, sl


def balance_lateral(est, s, long_w, long_sigma, accel, yaw_acc: float, opts: SensingOptions, gain: float):
    """(λ_front,lat, λ_centre,lat, σF, σC) [N] from the measured planar motion and the
    longitudinal forces ``long_w`` (6,) FL..RR: the equations of
    :meth:`~rovertrac.estimation.TractionEstimator.force_parts` with the measured ground wrench.

    The ground force on the rover is m_t f_b (body x, y: the specific force holds gravity); its
    yaw moment about the origin M_o = m33 ψ̈ + (rx f_y − ry f_x) (M̂'s planar rows (Appendix A)
    with m13 (ẍ − g_x) + m23 (ÿ − g_y) written in body axes; the steering inertia's Jwz δ̈ left
    out). ``yaw_acc`` ψ̈ from (F1) on the gyro's z; ``gain`` (F1)'s noise gain."""
    L, L0, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy, xc, yc = est._c
    sp, cp, ss, cs = s.sp, s.cp, s.ss, s.cs
    fx, fy = float(accel[0]), float(accel[1])
    Fbx, Fby = mt * fx, mt * fy
    Mo = m33 * yaw_acc + rx * fy - ry * fx
    lFL, lFR, lCL, lCR, lRL, lRR = (float(x) for x in long_w)
    aFL, aFR = L * sp - c * cp, L * ss + c * cs
    den = L * cp + c * sp
    lF = (Mo - aFL * lFL - aFR * lFR - c * (-lCL + lCR - lRL + lRR)) / den
    lC = Fby - cp * lF - sp * lFL - ss * lFR
    sg = [float(x) for x in long_sigma]
    sM = math.hypot(m33 * opts.sigma_gyro * gain, math.hypot(rx, ry) * opts.sigma_accel)
    sF = math.sqrt(sM ** 2 + (aFL * sg[0]) ** 2 + (aFR * sg[1]) ** 2 + c * c * sum(x * x for x in sg[2:])) / abs(den)
    sC = math.sqrt((mt * opts.sigma_accel) ** 2 + (cp * sF) ** 2 + (sp * sg[0]) ** 2 + (ss * sg[1]) ** 2)
    return lF, lC, sF, sC
