"""Wong–Reece terramechanics of a rigid wheel on Bekker soil (numpy only).

Why here and not in ``sil/twin``: the law is pure algebra on (sinkage, slip, slip angle) and a
soil parameter set, with no MuJoCo state. The twin applies it (``sil/twin/soil.py``: rut grid,
wrench), and a soil-aware estimator or a planner could evaluate the same law without the twin.

Sources (cited beside each equation below):

* [W] J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Wiley 2008, ch. 2 (Bekker pressure–sinkage
  (2.11), Janosi–Hanamoto shear (2.56), rigid wheel: Wong & Reece 1967, J. Terramech. 4(1)).
* [WR] J. Y. Wong, A. R. Reece, "Prediction of rigid wheel performance based on the analysis of
  soil–wheel stresses", J. Terramechanics 4(1) 81–98 and 4(2) 7–25, 1967.
* [I] G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-based model for steering
  maneuver of planetary exploration rovers on loose soil", J. Field Robotics 24(3) 233–250, 2007
  (lateral shear, side-wall bulldozing, θm = (c1 + c2 s) θ1 with c1 ≈ 0.4, c2 ≈ 0.15).
* [SCM] Project Chrono, ``SCMTerrain`` (Soil Contact Model): elastic–plastic step per node,
  σ = K_e (z − z_p) capped by Bekker, damping −R v_n.

Angles θ are measured from the wheel's bottom (the vertical below the axle), positive toward the
front (the direction of travel); the entry angle is θ1, the exit angle 0 ([WR]: rigid soil
rebound neglected). The integrals are taken by fixed-order Gauss–Legendre quadrature on the two
smooth pieces [0, θm] and [θm, θ1] (the stress has a kink at θm), ``N_NODES`` nodes each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["SoilParams", "PRESETS", "preset", "N_NODES", "V_EPS", "V_DIR", "BETA0", "slip_ratio",
           "WheelForces", "wheel_forces", "sinkage_for_load", "bekker_pressure", "plastic_depth",
           "node_angles", "side_wall_coefficients", "slip_event_threshold", "peak_tractive_ratio", "limit_table"]

N_NODES = 16  # Gauss–Legendre nodes per piece ([0, θm] and [θm, θ1]): 32 stress evaluations per wheel
# [m/s] floor of the slip denominator (slip_ratio): below it slip is the slip velocity / V_EPS. It sets the
# explicit spin damping of a slow wheel, r (dT/ds) / V_EPS: with the soil's dT/ds ≤ 100 N m (lunar-nominal
# up to twice the static wheel load), r 0.2 m, J 1 kg m² and dt 2 ms, c dt / J = 0.8 < 2 (stable); at
# 0.01 m/s it was 4 and a rover whose speed passed through zero blew up (lunar-soil-straight at 23.4 s)
V_EPS = 0.05
V_DIR = 0.005  # [m/s] tanh width of the direction of travel (slip_ratio): the tangential forces fade to 0 at rest
BETA0 = 0.02  # [rad] tanh width of the side-wall term's sign in the slip angle (wheel_forces)


@dataclass(frozen=True)
class SoilParams:
    """One soil. Units: kc [N/m^(n+1)], kphi [N/m^(n+2)], c [Pa], phi_deg [deg], K, K_lat [m]."""

    n: float = 1.0  # [-] Bekker exponent, in (0, 2]
    kc: float = 1.4e3  # [N/m^(n+1)] cohesive modulus
    kphi: float = 8.2e5  # [N/m^(n+2)] frictional modulus
    c: float = 170.0  # [Pa] cohesion
    phi_deg: float = 35.0  # [deg] internal friction angle
    K: float = 0.0178  # [m] Janosi–Hanamoto shear deformation modulus (longitudinal)
    K_lat: float | None = None  # [m] lateral shear deformation modulus [I]; None: K
    c1: float = 0.4  # [-] θm = (c1 + c2 s) θ1 [I]
    c2: float = 0.15  # [-]
    rho: float = 1600.0  # [kg/m^3] bulk density (side-wall term [I]); lunar regolith 1500–1800 (Lunar Sourcebook ch. 9)
    k_elastic: float = 2e8  # [Pa/m] SCM elastic (unloading/reloading) stiffness, > kphi + kc/b
    damping: float = 3e4  # [Pa s/m] SCM damping R: σ -= R v_n

    def kb(self, b: float) -> float:
        """[N/m^(n+2)] kc/b + kφ of Bekker's law for a contact of width ``b`` [m] ([W] (2.11))."""
        return self.kc / b + self.kphi

    @property
    def tan_phi(self) -> float:
        return math.tan(math.radians(self.phi_deg))

    @property
    def k_lat(self) -> float:
        return self.K if self.K_lat is None else self.K_lat


# Published sets (docs/scenarios.md, "Soil presets", gives each source).
PRESETS: dict[str, SoilParams] = {
    # Wong's lunar soil estimate ([W] Table 2.3 region); Chrono demo_ROBOT_Viper_SCM (K_e 2e8, R 3e4)
    "lunar-nominal": SoilParams(),
    # lunar simulant, ROBOMECH Journal 7 (2020) s40648-020-00183-0, Table 3; K not given there: K of lunar-nominal
    "lunar-simulant": SoilParams(n=1.1, kc=1000.0, kphi=5e5, c=762.0, phi_deg=22.3, K=0.0178, rho=1430.0),
    # single-wheel SCM benchmark of uwsbel/chrono-wisc (benchmark_Acc_SCM_Viper_SingleWheel: K_e 5e7, R 2e4)
    "viper-benchmark": SoilParams(n=1.1, kc=0.0, kphi=2e7, c=0.0, phi_deg=30.0, K=0.01, k_elastic=5e7, damping=2e4),
    # a compacted track (e.g. a rover's earlier ruts): lunar-nominal with kφ ×5 (modelling choice, not measured)
    "lunar-compacted": SoilParams(kphi=4.1e6, k_elastic=2e8),
}


def preset(name: str, **overrides: float) -> SoilParams:
    """The preset ``name`` with fields replaced by ``overrides``."""
    return replace(PRESETS[name], **overrides)


def bekker_pressure(d: np.ndarray, soil: SoilParams, b: float) -> np.ndarray:
    """[Pa] σ = (kc/b + kφ) dⁿ at depth d ≥ 0 below the undisturbed surface ([W] (2.11))."""
    return soil.kb(b) * np.power(np.maximum(d, 0.0), soil.n)


def plastic_depth(d: np.ndarray, soil: SoilParams, b: float) -> np.ndarray:
    """[m] the plastic sinkage a node pressed to depth d keeps: d − σ_B(d)/K_e ([SCM] plastic branch)."""
    return np.maximum(d - bekker_pressure(d, soil, b) / soil.k_elastic, 0.0)


def slip_ratio(vx: np.ndarray, r_omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, κ): slip in [−1, 1] and the direction of travel κ in (−1, 1).

    In the direction of travel (κ's sign, that of r ω + v_x), with |·| the speeds along it:
    driving (r|ω| ≥ |v_x|) s = 1 − v_x/(r ω) ([W] (2.44)); braking (|v_x| > r|ω|) the skid
    s = r ω / v_x − 1 ∈ [−1, 0) ([W] (2.45), written as a negative slip). Both are
    s = (r ω − v_x) / max(r|ω|, |v_x|), here with the denominator floored at ``V_EPS``: below
    5 cm/s the slip is the slip velocity over V_EPS, so s → 0 continuously at rest (a viscous
    hold instead of a division by zero). κ = tanh((r ω + v_x) / (2 V_DIR)) scales the tangential
    soil forces (wheel_forces): they reverse with the direction of travel and vanish at rest.
    """
    vx = np.asarray(vx, dtype=float)
    ro = np.asarray(r_omega, dtype=float)
    sgn = np.where(ro + vx >= 0.0, 1.0, -1.0)
    den = np.maximum(np.maximum(np.abs(ro), np.abs(vx)), V_EPS)
    s = np.clip(sgn * (ro - vx) / den, -1.0, 1.0)
    return s, np.tanh((ro + vx) / (2.0 * V_DIR))


@dataclass(frozen=True)
class WheelForces:
    """Per wheel (arrays): soil forces on the wheel in its frame, and the stress geometry."""

    W: np.ndarray  # [N] vertical load carried, r b ∫(σ cos θ + τ sin θ) dθ
    DP: np.ndarray  # [N] drawbar pull, r b ∫(τ cos θ − σ sin θ) dθ (forward positive)
    T: np.ndarray  # [N m] resisting torque r² b ∫τ dθ (opposes the wheel's spin)
    Fy: np.ndarray  # [N] lateral force (along the axle, opposing the side slip)
    theta1: np.ndarray  # [rad] entry angle
    theta_m: np.ndarray  # [rad] angle of peak stress
    Rc: np.ndarray  # [N] compaction part of the motion resistance, r b ∫σ sin θ dθ


_GL_X, _GL_W = np.polynomial.legendre.leggauss(N_NODES)
_U = 0.5 * (_GL_X + 1.0)  # nodes on [0, 1]
_UW = 0.5 * _GL_W  # weights on [0, 1]


def node_angles(theta1: np.ndarray, theta_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(θ (k, 2N), θ* (k, 2N), weights (k, 2N)): the quadrature nodes on [0, θm] then [θm, θ1],
    the angle θ* at which each node's normal stress is evaluated ([WR]: mirrored on [0, θm)), and
    the Gauss–Legendre weights (dθ included)."""
    t1 = np.asarray(theta1, dtype=float)[:, None]
    tm = np.asarray(theta_m, dtype=float)[:, None]
    th_r = tm * _U  # [0, θm]
    th_f = tm + (t1 - tm) * _U  # [θm, θ1]
    th = np.concatenate([th_r, th_f], axis=1)
    # θ* = θ1 − θ/θm (θ1 − θm) on [0, θm) ([WR], the definition); θ on [θm, θ1]
    star_r = t1 - _U * (t1 - tm)
    star = np.concatenate([star_r, th_f], axis=1)
    w = np.concatenate([tm * _UW, (t1 - tm) * _UW], axis=1)
    return th, star, w


def side_wall_coefficients(soil: SoilParams) -> tuple[float, float]:
    """(D1, D2) of the side-wall bulldozing resistance ([I] eqs. 12-14, after Bekker):
    D1 = cot X_c + tan(X_c + φ), D2 = cot X_c + cot² X_c / cot φ, X_c = 45° − φ/2."""
    phi = math.radians(soil.phi_deg)
    xc = math.pi / 4.0 - phi / 2.0
    cot_xc = 1.0 / math.tan(xc)
    return cot_xc + math.tan(xc + phi), cot_xc + cot_xc * cot_xc * soil.tan_phi


def wheel_forces(z: np.ndarray, s: np.ndarray, r: float, b: float, soil: SoilParams,
                 tan_beta: np.ndarray | None = None, zp: np.ndarray | None = None,
                 gravity: float = 1.62) -> WheelForces:
    """Wong–Reece forces of k wheels at sinkage ``z`` (k,) [m] below the undisturbed surface and slip ``s`` (k,).

    ``tan_beta`` (k,): tangent of the side-slip angle (v_y / |v_x|), for the lateral force.
    ``zp`` (k, 2N): plastic sinkage already in the soil (ruts of earlier passes) under each node
    (at x = r sin θ ahead of the bottom point); None: undisturbed soil. A node on undisturbed soil
    (z_p = 0) carries the Wong–Reece stress; a node in a rut follows SCM's elastic–plastic step at
    the rim's own depth d = r (cos θ − cos θ1) below the undisturbed surface,
    σ = min(K_e (d − z_p), σ_B(d)) ([SCM]): nothing above the rut bottom, elastic reloading below
    it until the Bekker pressure of that depth (the earlier pressure) is exceeded.
    ``gravity`` [m/s²]: for the side wall's soil weight ([I]).
    The forces are those of driving in the +x direction; the caller mirrors them for reverse.
    """
    z = np.maximum(np.asarray(z, dtype=float), 0.0)
    s = np.asarray(s, dtype=float)
    # θ1 = arccos(1 − z/r) ([WR]); a sinkage beyond the radius is clipped at θ1 = π/2
    theta1 = np.arccos(np.clip(1.0 - z / r, 0.0, 1.0))
    # θm = (c1 + c2 s) θ1 ([I] eq. 5, c1 ≈ 0.4, c2 ≈ 0.15), kept inside [0, θ1]
    theta_m = np.clip(soil.c1 + soil.c2 * s, 0.0, 1.0) * theta1
    th, star, wq = node_angles(theta1, theta_m)
    t1 = theta1[:, None]
    # depth below the undisturbed surface at θ*: d = r (cos θ* − cos θ1) ([WR])
    d = r * (np.cos(star) - np.cos(t1))
    # σ(θ) = (kc/b + kφ) rⁿ (cos θ* − cos θ1)ⁿ ([WR]; Bekker [W] (2.11))
    sigma = bekker_pressure(d, soil, b)
    if zp is not None:  # SCM elastic–plastic step in the ruts: no new plastic sinkage below the earlier pressure
        d_rim = r * (np.cos(th) - np.cos(t1))  # the rim's own depth at the node
        scm = np.minimum(bekker_pressure(d_rim, soil, b), soil.k_elastic * np.maximum(d_rim - zp, 0.0))
        sigma = np.where(zp > 0.0, scm, sigma)
    # j(θ) = r [(θ1 − θ) − (1 − s)(sin θ1 − sin θ)] ([WR]; [W] (2.65))
    j = r * ((t1 - th) - (1.0 - s[:, None]) * (np.sin(t1) - np.sin(th)))
    # τ = (c + σ tan φ)(1 − e^(−|j|/K)), signed with j (Janosi–Hanamoto [W] (2.56), Mohr–Coulomb)
    tau_max = soil.c + sigma * soil.tan_phi
    tau = np.sign(j) * tau_max * (1.0 - np.exp(-np.abs(j) / soil.K))
    c_, s_ = np.cos(th), np.sin(th)
    W = r * b * np.sum(wq * (sigma * c_ + tau * s_), axis=1)  # W = r b ∫(σ cos θ + τ sin θ) dθ ([WR])
    Rc = r * b * np.sum(wq * sigma * s_, axis=1)
    DP = r * b * np.sum(wq * tau * c_, axis=1) - Rc  # DP = r b ∫(τ cos θ − σ sin θ) dθ ([WR])
    T = r * r * b * np.sum(wq * tau, axis=1)  # T = r² b ∫τ dθ ([WR])
    Fy = np.zeros_like(W)
    if tan_beta is not None:
        tb = np.asarray(tan_beta, dtype=float)
        atb = np.abs(tb)[:, None]
        # j_y(θ) = r (1 − s)(θ1 − θ) tan β ([I] eq. 9)
        jy = r * (1.0 - s[:, None]) * (t1 - th) * atb
        # τ_y = (c + σ tan φ)(1 − e^(−j_y/K_y)) ([I] eq. 10); F_u = r b ∫τ_y dθ ([I] eq. 11)
        Fu = r * b * np.sum(wq * tau_max * (1.0 - np.exp(-jy / soil.k_lat)), axis=1)
        # side-wall bulldozing ([I] eqs. 12-14, after Bekker's bulldozing resistance):
        # R_b(h) = D1 (c h + D2 γ h²/2), γ = ρ g (weight density; [I] writes ρ_d),
        # D1 = cot X_c + tan(X_c + φ), D2 = cot X_c + cot² X_c / cot φ, X_c = 45° − φ/2,
        # h(θ) = r (cos θ − cos θ1), F_s = ∫_0^θ1 R_b(h) (r − h cos θ) dθ
        D1, D2 = side_wall_coefficients(soil)
        h = r * (c_ - np.cos(t1))
        Rb = D1 * (soil.c * h + 0.5 * D2 * soil.rho * gravity * h * h)
        Fs = np.sum(wq * Rb * (r - h * c_), axis=1)
        # F_y opposes the side slip; the side wall's sign fades in over |β| ≲ BETA0 (not in [I]:
        # a regularisation so that F_y is continuous at β = 0)
        Fy = -np.sign(tb) * Fu - np.tanh(tb / BETA0) * Fs
    return WheelForces(W=W, DP=DP, T=T, Fy=Fy, theta1=theta1, theta_m=theta_m, Rc=Rc)


def sinkage_for_load(load: np.ndarray, s: np.ndarray, r: float, b: float, soil: SoilParams,
                     iters: int = 60) -> np.ndarray:
    """[m] the sinkage z with W(z, s) = load, per wheel: ``iters`` bisections on [0, r]
    (W grows with z); fixed work, no adaptive step. 60 halvings of r: below 1e-18 m."""
    load = np.atleast_1d(np.asarray(load, dtype=float))
    s = np.broadcast_to(np.asarray(s, dtype=float), load.shape)
    lo = np.zeros_like(load)
    hi = np.full_like(load, r)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        big = wheel_forces(mid, s, r, b, soil).W > load
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return 0.5 * (lo + hi)


def peak_tractive_ratio(load: float, r: float, b: float, soil: SoilParams, n: int = 101) -> tuple[float, float]:
    """(s_peak, DP/W at it): the peak of the drawbar pull over load at constant vertical load
    ``load`` [N], on slips 0..1 (n points; the sinkage solved per slip). The soil's tractive-ratio
    limit (docs/scenarios.md, "Soil"). On Wong–Reece soil the DP–slip curve of a constant load
    may keep rising to s = 1 (the slip-sinkage of θm is small): then s_peak = 1."""
    s = np.linspace(0.0, 1.0, n)
    z = sinkage_for_load(np.full(n, load), s, r, b, soil)
    f = wheel_forces(z, s, r, b, soil)
    ratio = f.DP / np.maximum(f.W, 1e-12)
    i = int(np.argmax(ratio))
    return float(s[i]), float(ratio[i])


def limit_table(loads: np.ndarray, r: float, b: float, soil: SoilParams, fraction: float = 0.95,
                n: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """(peak DP/W, slip threshold) at each load of ``loads`` [N]: :func:`peak_tractive_ratio` and
    :func:`slip_event_threshold` for many loads in one vectorised pass."""
    loads = np.asarray(loads, dtype=float)
    s = np.linspace(0.0, 1.0, n)
    L, S = np.meshgrid(loads, s, indexing="ij")
    z = sinkage_for_load(L.ravel(), S.ravel(), r, b, soil, iters=40)  # r / 2^40: 2e-13 m
    f = wheel_forces(z, S.ravel(), r, b, soil)
    ratio = (f.DP / np.maximum(f.W, 1e-12)).reshape(L.shape)
    peak = ratio.max(axis=1)
    reach = ratio >= fraction * peak[:, None]
    thr = np.where(peak > 0, s[np.argmax(reach, axis=1)], 0.0)
    return peak, thr


def slip_event_threshold(load: float, r: float, b: float, soil: SoilParams, fraction: float = 0.95,
                         n: int = 101) -> float:
    """The slip at which DP/W first reaches ``fraction`` of its peak at this load: beyond it,
    more slip buys (almost) no more pull, the soil's counterpart of breakaway (docs/scenarios.md)."""
    s = np.linspace(0.0, 1.0, n)
    z = sinkage_for_load(np.full(n, load), s, r, b, soil)
    f = wheel_forces(z, s, r, b, soil)
    ratio = f.DP / np.maximum(f.W, 1e-12)
    peak = float(ratio.max())
    if peak <= 0.0:
        return 0.0
    return float(s[int(np.argmax(ratio >= fraction * peak))])
