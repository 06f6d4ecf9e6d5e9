"""The traction stage of one control step (thesis Ch. 5 and Ch. 6, Prop. 6.1).

The tracking law on Q1 gives τ∥ (5.8). This module, on the traction model Q2, estimates the
tractive forces λ (5.14), the normal forces n (5.15) and the required wrench h (5.23);
optionally observes a rear lateral disturbance (6.3)-(6.12); and adds W τa in ker(Br2)
chosen by an allocator (:mod:`rovertrac.distribution`). Prop. 6.1 (ker Br2 ⊆ ker Br1)
guarantees that W τa leaves the tracking unchanged.

API used by :mod:`rovertrac.controller`::

    cfg = TractionConfig.from_params(params, allocator="optimal", observer=True, tau_max=...)
    ts = traction_initial_state(params, cfg)
    tau7, trec, ts = traction_step(params, cfg, ts, meas, tau_par7, dt)

``trec`` (dict) keys — thesis orders unless the name ends in ``_wheels`` (FL..RR):

* ``tau7`` (7,) applied torque [N m] = ``tau_par7`` + ``tau_null``; ``tau_par7`` (7,);
  ``tau_null`` (7,) = W τa; ``tau_a`` (5,); ``tau_wheels`` (6,), ``tau_steer_p`` [N m];
* ``lambda_hat`` (8,) [N] λ at τ (5.14)/(6.11), order [front lat, centre lat, long FL..RR];
  ``lambda_wheels`` (6, 2) [long, lat] per wheel (lateral split per Assumption 5.8);
* ``n_hat`` (6,) [N] normal forces in wheel order FL..RR; ``n_hat_thesis`` (6,) in (5.72) order;
* ``h`` (3,) [N, N, N m] required wrench at the CoM, body frame (5.23)/(6.12);
* ``d_hat`` (2,) [m/s²] observed output disturbance (6.5) (zeros without observer);
  ``varpi_hat`` [N] rear lateral force (6.10); ``pd_guard`` bool (Remark 6.2 active);
* ``ratios`` (8,) λ_i / (μ_i n'_i) signed; ``ratios_wheels`` (6, 2) [long, lat] per wheel;
  ``peak_ratio`` max |ratio|;
* ``decision`` (dict): allocator, mode, killed (wheel names), fallback, ranks, iterations, cost;
  also flattened as ``mode``, ``killed``, ``fallback``, ``ranks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from rovertrac.distribution import METHODS, AllocationOptions, AllocationProblem, allocate
from rovertrac.estimation import LN_MATRIX, N_OF_WHEEL, TractionEstimator, upsilon_t
from rovertrac.measurement import Measurement
from rovertrac.observer import (ObserverState, disturbance_magnitude, observer_initial_state, observer_step,
                                observer_step_filtered)
from rovertrac.params import RoverParams
from rovertrac.wheels import TAU7_OF_WHEEL

__all__ = ["TractionConfig", "TractionState", "traction_initial_state", "traction_step", "allocation_problem",
           "ratios_to_wheels"]


@dataclass(frozen=True)
class TractionConfig:
    """Configuration of the traction stage (frozen).

    allocator : one of :data:`rovertrac.distribution.METHODS`.
    observer : run the disturbance observer (6.3)-(6.12).
    options : :class:`~rovertrac.distribution.AllocationOptions` (thresholds, τ_max).
    Ko : [1/s] observer gain (6.4), from ``params.control.Ko``.
    pd_sv_tol : [m/s² per N] singular-value floor of Pd (Remark 6.2). 1e-5: below it a 1 N
        force moves the output by less than 1e-5 m/s², and ϖ̂ would amplify d̂'s error by
        more than 1e5.
    observer_form : "lagged-input" (default): d̂ = ho − lag(v), the input passed through the
        same first-order lag that (6.3)-(6.4) put on ë, so that d̂ = lag(d) exactly on the
        nominal model; "thesis": d̂ = ho − v (6.5) as printed, whose neglected Ko⁻¹ ḣo
        (Prop. 6.2's proof) is ≈ v̇/Ko: with Ko = 10 and a PID start transient ~0.4 m/s²,
        i.e. hundreds of N of phantom ϖ̂ (tests/test_observer.py::test_thesis_form_lags_a_changing_input).
    upsilon : υ of (5.46), from ``params.control.upsilon``; f_diag : (8,) friction f (5.78).
    estimator : the fast estimator (:class:`~rovertrac.estimation.TractionEstimator`) of the
        parameter set; f_array : (8,) read-only copy of f_diag; ups_t : (2,) Υt (5.76).
    """

    allocator: str = "pinv"
    observer: bool = False
    options: AllocationOptions = field(default_factory=AllocationOptions)
    Ko: float = 10.0
    pd_sv_tol: float = 1e-5
    observer_form: str = "lagged-input"
    upsilon: float = 2.0
    f_diag: tuple[float, ...] = (1.2, 1.2, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6)
    estimator: TractionEstimator | None = None
    f_array: np.ndarray = field(default_factory=lambda: np.array([1.2, 1.2, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6]))
    ups_t: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        if self.allocator not in METHODS:
            raise ValueError(f"traction.allocator: unknown {self.allocator!r} (known: {', '.join(METHODS)})")
        if not (math.isfinite(self.Ko) and self.Ko > 0):
            raise ValueError(f"traction.Ko: must be > 0, got {self.Ko!r}")
        if self.observer_form not in ("lagged-input", "thesis"):
            raise ValueError(f"traction.observer_form: 'lagged-input' or 'thesis', got {self.observer_form!r}")
        if not (self.pd_sv_tol >= 0):
            raise ValueError(f"traction.pd_sv_tol: must be >= 0, got {self.pd_sv_tol!r}")

    @classmethod
    def from_params(cls, params: RoverParams, allocator: str = "pinv", observer: bool = False,
                    **options) -> "TractionConfig":
        """Build from a parameter set; ``options`` are fields of AllocationOptions
        (steer_threshold, eps_fight, svd_rtol, svd_atol, n_floor, tau_max, ...) or
        ``pd_sv_tol`` / ``Ko`` overrides."""
        top = {k: options.pop(k) for k in ("pd_sv_tol", "Ko", "observer_form") if k in options}
        options = dict(options)
        opt = AllocationOptions(**options)
        f_diag = tuple(float(x) for x in np.diag(params.friction.f_matrix()))
        f_arr = np.array(f_diag)
        f_arr.setflags(write=False)
        return cls(allocator=allocator, observer=bool(observer), options=opt, Ko=float(top.get("Ko", params.control.Ko)),
                   pd_sv_tol=float(top.get("pd_sv_tol", 1e-5)), observer_form=str(top.get("observer_form", "lagged-input")),
                   upsilon=float(params.control.upsilon),
                   f_diag=f_diag, estimator=TractionEstimator.from_params(params), f_array=f_arr,
                   ups_t=upsilon_t(params))


class TractionState(NamedTuple):
    """Immutable state of the traction stage: the observer state and the last d̂ [m/s²], ϖ̂ [N]."""

    obs: ObserverState
    d_hat: tuple = (0.0, 0.0)
    varpi_hat: float = 0.0
    steps: int = 0


def traction_initial_state(params: RoverParams, cfg: TractionConfig) -> TractionState:
    """Observer not started, d̂ = 0."""
    return TractionState(obs=observer_initial_state(), d_hat=(0.0, 0.0), varpi_hat=0.0, steps=0)


# λ (8,) → (6, 2) [long, lat] per wheel FL..RR: index and coefficient tables (Assumption 5.8
# halves an axle's lateral force; the rear wheels carry none). Same as
# rovertrac.estimation.lambda_to_wheels and ratios_to_wheels (tests/test_traction_hook.py).
_LAM_W_IDX = np.array([[2, 0], [3, 0], [4, 1], [5, 1], [6, 0], [7, 0]])
_LAM_W_COEF = np.array([[1.0, 0.5], [1.0, 0.5], [1.0, 0.5], [1.0, 0.5], [1.0, 0.0], [1.0, 0.0]])
_RAT_W_COEF = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
_LAM_W_IDX.setflags(write=False)
_LAM_W_COEF.setflags(write=False)
_RAT_W_COEF.setflags(write=False)


def ratios_to_wheels(ratios: np.ndarray) -> np.ndarray:
    """(6, 2) [long, lat] per wheel FL..RR from the 8 tractive ratios (lateral ratio of the axle)."""
    r = np.asarray(ratios, float)
    out = np.zeros((6, 2))
    out[:, 0] = r[2:]
    out[0:2, 1] = r[0]
    out[2:4, 1] = r[1]
    return out


def _problem(cfg: TractionConfig, est: TractionEstimator, s, tau_par: np.ndarray, varpi: float) -> AllocationProblem:
    lam0, h, K, n0, W, Dl, Dn = est.forces(s, tau_par, varpi)  # (5.14)/(6.11), (5.23)/(6.12), (5.24), (5.15)
    return AllocationProblem(tau_par=tau_par, W=W, lam0=lam0, Dl=Dl, n0=n0, Dn=Dn, h=h, K=K, f_diag=cfg.f_array,
                             delta_p=s.dp, delta_s=s.ds, ups_t=cfg.ups_t, upsilon=cfg.upsilon)


def allocation_problem(params: RoverParams, cfg: TractionConfig, q: np.ndarray, eta: np.ndarray,
                       tau_par7: np.ndarray, varpi: float = 0.0) -> AllocationProblem:
    """The allocation problem at a Q2 state (q (10,), η (2,)) for τ∥ (7,) and a rear lateral
    force ϖ [N] (what :func:`traction_step` solves; for tests and benchmarks)."""
    est = cfg.estimator if cfg.estimator is not None else TractionEstimator(params)
    tau_par = np.array(tau_par7, dtype=float).reshape(7)
    s = est.kinematics(float(q[2]), float(q[9]), float(eta[0]), float(eta[1]))
    return _problem(cfg, est, s, tau_par, float(varpi))


def traction_step(params: RoverParams, cfg: TractionConfig, tstate: TractionState, meas: Measurement,
                  tau_par7: np.ndarray, dt: float, *, e_dot: np.ndarray | None = None,
                  v: np.ndarray | None = None) -> tuple[np.ndarray, dict, TractionState]:
    """One traction step: estimates, observer, allocation.

    Parameters
    ----------
    params, cfg, tstate : parameters, configuration, state.
    meas : the measurement. The Q2 terms need only the measured yaw θ, the port steering angle
        δp and η = [ψ̇p, δ̇p] (positions and wheel angles enter no term).
    tau_par7 : (7,) [N m] τ∥ from the tracking law, τ7 order (Remark 5.8).
    dt : [s] control period (observer integration).
    e_dot, v : optional (2,) output error rate [m/s] and tracking input v (4.14) [m/s²], the
        signals of (6.2)-(6.5). Without them the observer runs on the output itself
        (ẏ = F η, u = w + F μ(τ∥) (3.22)), which has the same d = ÿ − u = ë − v. See
        ``TractionConfig.observer_form`` for the two forms of (6.5).

    Returns
    -------
    (tau7 (7,) [N m], trec (dict, see module docstring), new TractionState)
    """
    tau_par = np.array(tau_par7, dtype=float).reshape(7)
    est = cfg.estimator if cfg.estimator is not None else TractionEstimator(params)
    e0, e1 = float(meas.wheel_rate[0]), float(meas.steer_rate[0])
    s = est.kinematics(meas.yaw, float(meas.steer_angle[0]), e0, e1)

    varpi = 0.0
    guard = False
    new_obs = tstate.obs
    if cfg.observer:
        if e_dot is None or v is None:
            mu0, mu1 = est.mu(s, tau_par)  # (5.20)
            sig = (s.F00 * e0 + s.F01 * e1, s.F10 * e0 + s.F11 * e1)  # ẏ = F η (3.21)
            inp = (s.w0 + s.F00 * mu0 + s.F01 * mu1, s.w1o + s.F10 * mu0 + s.F11 * mu1)  # u = w + F μ (3.22)
        else:
            sig, inp = e_dot, v  # ė, v of (6.2)
        if cfg.observer_form == "thesis":
            d_hat, _, new_obs = observer_step(tstate.obs, sig, inp, cfg.Ko, dt)  # (6.3)-(6.5) literally
        else:
            d_hat, new_obs = observer_step_filtered(tstate.obs, sig, inp, cfg.Ko, dt)  # (6.3)-(6.4), lagged input
        varpi, guard = disturbance_magnitude(est.pd(s), d_hat, cfg.pd_sv_tol)  # (6.9)-(6.10), Remark 6.2
    else:
        d_hat = np.zeros(2)
    P = _problem(cfg, est, s, tau_par, varpi)
    tau_a, dec = allocate(P, cfg.allocator, cfg.options)
    tau_null = P.W @ tau_a
    tau7 = tau_par + tau_null  # (5.8)
    if cfg.allocator == "bounded" and dec.fallback == "saturated":
        tm = cfg.options.tau_max
        tau7[:6] = np.clip(tau7[:6], -tm, tm)
    lam = P.lam(tau_a)
    n = P.normal(tau_a)
    npr = np.maximum(LN_MATRIX @ n, cfg.options.n_floor)
    ratios = lam / (cfg.f_array * npr)
    trec = {
        "tau7": tau7.copy(), "tau_par7": tau_par, "tau_null": tau_null, "tau_a": tau_a,
        "tau_wheels": tau7[TAU7_OF_WHEEL], "tau_steer_p": float(tau7[6]),
        "lambda_hat": lam, "lambda_wheels": lam[_LAM_W_IDX] * _LAM_W_COEF,
        "n_hat": n[N_OF_WHEEL], "n_hat_thesis": n,
        "h": P.h, "d_hat": d_hat, "varpi_hat": float(varpi), "pd_guard": bool(guard),
        "ratios": ratios, "ratios_wheels": ratios[_LAM_W_IDX] * _RAT_W_COEF,
        "peak_ratio": float(np.max(np.abs(ratios))),
        "decision": dec.as_dict(), "mode": dec.mode, "killed": list(dec.killed), "fallback": dec.fallback,
        "ranks": dict(dec.ranks or {}),
    }
    new_state = TractionState(obs=new_obs, d_hat=(float(d_hat[0]), float(d_hat[1])), varpi_hat=float(varpi),
                              steps=tstate.steps + 1)
    return tau7, trec, new_state
