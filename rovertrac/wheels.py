"""Wheel names and the maps between the SIL's wheel order and the thesis' own orders.

Everything the SIL sees is ordered ``FL FR CL CR RL RR`` (port = left, REP-103). The thesis
orders live only inside :mod:`rovertrac` and are reached through the index arrays below.

Thesis coordinates (3.32): q̂ = [xb yb θ ψs δs ψ1 ψ2 ψ3 ψ4 ψp δp] with
ψs = starboard front (FR), ψ1 = port centre (CL), ψ2 = starboard centre (CR),
ψ3 = port rear (RL), ψ4 = starboard rear (RR), ψp = port front (FL).
"""

from __future__ import annotations

import numpy as np

WHEELS: tuple[str, ...] = ("FL", "FR", "CL", "CR", "RL", "RR")
WHEEL_INDEX: dict[str, int] = {w: i for i, w in enumerate(WHEELS)}

# Indices into q̂ (11 coordinates, (3.32)).
QH_X, QH_Y, QH_TH, QH_PSI_S, QH_DELTA_S, QH_PSI_1, QH_PSI_2, QH_PSI_3, QH_PSI_4, QH_PSI_P, QH_DELTA_P = range(11)
QHAT_NAMES: tuple[str, ...] = ("xb", "yb", "theta", "psi_s", "delta_s", "psi_1", "psi_2", "psi_3", "psi_4", "psi_p", "delta_p")

# Spin coordinate of each wheel in q̂, in SIL order FL FR CL CR RL RR.
QHAT_SPIN_OF_WHEEL = np.array([QH_PSI_P, QH_PSI_S, QH_PSI_1, QH_PSI_2, QH_PSI_3, QH_PSI_4])

# Row order of the six no-longitudinal-slip constraints in Â (3.33), rows 4..9:
# port front, starboard front, centre port, centre starboard, rear port, rear starboard.
THESIS_LONG_ORDER: tuple[str, ...] = ("FL", "FR", "CL", "CR", "RL", "RR")

# 8-input actuation (Ch. 4, (3.35)): τ8 = [τs, τδs, τ1, τ2, τ3, τ4, τp, τδp] acting on q̂[3:].
TAU8_NAMES: tuple[str, ...] = ("FR", "steer_FR", "CL", "CR", "RL", "RR", "FL", "steer_FL")
# 7-input actuation (Remark 5.8): τ7 = [τs, τ1, τ2, τ3, τ4, τp, τδp].
TAU7_NAMES: tuple[str, ...] = ("FR", "CL", "CR", "RL", "RR", "FL", "steer_FL")
# q̂ coordinate driven by each τ7 entry.
TAU7_QHAT = np.array([QH_PSI_S, QH_PSI_1, QH_PSI_2, QH_PSI_3, QH_PSI_4, QH_PSI_P, QH_DELTA_P])

# Wheel torque of each SIL wheel inside τ7 / τ8.
TAU7_OF_WHEEL = np.array([TAU7_NAMES.index(w) for w in WHEELS])
TAU8_OF_WHEEL = np.array([TAU8_NAMES.index(w) for w in WHEELS])


# Index of each SIL wheel (FL FR CL CR RL RR) in the thesis normal-force vector n (5.72).
N_OF_WHEEL = np.array([4, 5, 0, 1, 2, 3])
# Index of each SIL wheel's longitudinal force in λ.
LAMBDA_LONG_OF_WHEEL = np.array([2, 3, 4, 5, 6, 7])

# (5.73): n' = Ln n (8x6), n in (5.72) order, n' aligned with λ. Two forms of the lateral rows:
#
# * LN_THESIS, (5.73) as printed: the axle's lateral λ (a total over both wheels) against the
#   axle's *mean* normal load (N_L + N_R)/2. The ratio λ/(μ n') it gives is twice the physical one.
# * LN_MATRIX, the physical form used by every ratio the project computes (minimax, ratio-nlp,
#   bounded, the record, peak_ratio): by Assumption 5.8 each wheel carries half the axle force,
#   so the per-wheel ratio is (λ/2)/(μ (N_L + N_R)/2) = λ/(μ (N_L + N_R)): n'_lat = N_L + N_R.
#
# The longitudinal rows (a wheel's own normal force) are the same in both. The thesis optimum
# keeps the printed cost (AllocationOptions.optimal_ln = "printed") or takes the physical one.
LN_MATRIX = np.zeros((8, 6))
LN_MATRIX[0, 4] = LN_MATRIX[0, 5] = 1.0  # front lateral: Np + Ns (physical, Assumption 5.8)
LN_MATRIX[1, 0] = LN_MATRIX[1, 1] = 1.0  # centre lateral: N1 + N2
LN_MATRIX[2 + np.arange(6), N_OF_WHEEL] = 1.0  # longitudinal FL FR CL CR RL RR
LN_MATRIX.setflags(write=False)
LN_THESIS = np.array(LN_MATRIX)
LN_THESIS[0, 4] = LN_THESIS[0, 5] = 0.5  # (5.73) as printed: (Np + Ns)/2
LN_THESIS[1, 0] = LN_THESIS[1, 1] = 0.5  # (N1 + N2)/2
LN_THESIS.setflags(write=False)

def tau7_to_wheels(tau7: np.ndarray) -> tuple[np.ndarray, float]:
    """Split a thesis τ7 into (wheel torques FL..RR [N m], port steering torque [N m])."""
    tau7 = np.asarray(tau7, dtype=float)
    return tau7[TAU7_OF_WHEEL].copy(), float(tau7[6])


def wheels_to_tau7(tau_wheels: np.ndarray, tau_steer_p: float) -> np.ndarray:
    """Inverse of :func:`tau7_to_wheels`."""
    out = np.empty(7)
    out[TAU7_OF_WHEEL] = np.asarray(tau_wheels, dtype=float)
    out[6] = tau_steer_p
    return out


def tau8_to_wheels(tau8: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Split a thesis τ8 into (wheel torques FL..RR, port steering torque, starboard steering torque)."""
    tau8 = np.asarray(tau8, dtype=float)
    return tau8[TAU8_OF_WHEEL].copy(), float(tau8[7]), float(tau8[1])
