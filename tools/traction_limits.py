"""Straight-line traction limits of the quasi-static model (docs/scenarios.md, (5.77)).

For a forward acceleration a [m/s²] on level ground at rest (δ = 0, η = 0) the tracking law's
minimum-norm torque is τ∥ = Br⁺ Mr [a/Rw, 0] (5.8), (5.20); the estimates are those of the
controller: λ = (τ − Jwy ψ̈)/Rw for each wheel (the wheel rows of (3.6), (5.14)) and
n = k + Φ λ + Π τ (5.15). The limit of a split is the a at which its largest longitudinal
tractive ratio |λ_i| / (μ_i N_i) reaches 1; Pinv is τa = 0, the optimum the thesis' straight
stage (5.27)-(5.41).

    python tools/traction_limits.py                 # both parameter sets
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from rovertrac import distribution as di
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, allocation_problem


def peak_long_ratio(p, cfg, a: float, method: str) -> float:
    est = cfg.estimator
    s = est.kinematics(0.0, 0.0, 0.0, 0.0)
    Mr, Cr_eta, Br = est.reduced_matrices(s)
    tau_par = np.linalg.pinv(Br) @ (Mr @ np.array([a / p.geometry.Rw, 0.0]) + Cr_eta)  # (5.8), (5.20)
    P = allocation_problem(p, cfg, np.zeros(10), np.zeros(2), tau_par)
    x = np.zeros(P.dim) if method == "pinv" else di.allocate_optimal(P, cfg.options)[0]
    lam, n = P.lam(x), P.normal(x)
    own = n[[4, 5, 0, 1, 2, 3]]  # FL FR CL CR RL RR from (5.72)
    return float(np.max(np.abs(lam[2:]) / (P.f_diag[2:] * own)))


def limit(p, method: str) -> float:
    cfg = TractionConfig.from_params(p, allocator="optimal")
    return brentq(lambda a: peak_long_ratio(p, cfg, a, method) - 1.0, 1e-3, 5.0, xtol=1e-6)


def main() -> None:
    for name in ("thesis-ch5", "thesis-ch5-case2"):
        p = builtin(name)
        print(f"{name}: Pinv {limit(p, 'pinv'):.3f} m/s², optimum {limit(p, 'optimal'):.3f} m/s²")


if __name__ == "__main__":
    main()
