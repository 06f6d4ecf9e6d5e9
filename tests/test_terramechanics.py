"""Wong–Reece wheel law (rovertrac.terramechanics) against an independent adaptive quadrature.

The reference below re-writes the issue's equations as scalar functions of θ and integrates them
with scipy.integrate.quad (adaptive, the break point θm given), and solves W(z) = load with
brentq; the module uses fixed-order Gauss–Legendre and bisection. Tolerance 2 % (the issue's);
the agreement measured is far tighter (printed by the assertion message on failure).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from rovertrac.params import builtin
from rovertrac.terramechanics import (PRESETS, V_EPS, SoilParams, bekker_pressure, peak_tractive_ratio, plastic_depth,
                                      sinkage_for_load, slip_event_threshold, slip_ratio, wheel_forces)

P = builtin("thesis-ch5")
R, B = P.geometry.Rw, P.geometry.wheel_width
W_STATIC = P.inertia.m_total * P.inertia.gu / 6.0  # [N] the rover's mean static wheel load on the Moon
SLIPS = (0.05, 0.1, 0.2, 0.3, 0.45, 0.6)
LOADS = (0.5, 1.0, 1.5, 2.0)


def _ref(z: float, s: float, soil: SoilParams) -> tuple[float, float, float]:
    """(W, DP, T) by scipy.integrate.quad of the issue's equations (independent of the module)."""
    t1 = math.acos(1.0 - z / R)
    tm = (soil.c1 + soil.c2 * s) * t1
    kb = soil.kc / B + soil.kphi
    tphi = math.tan(math.radians(soil.phi_deg))

    def sigma(th: float) -> float:
        ts = th if th >= tm else t1 - th / tm * (t1 - tm)
        return kb * R ** soil.n * max(math.cos(ts) - math.cos(t1), 0.0) ** soil.n

    def tau(th: float) -> float:
        j = R * ((t1 - th) - (1.0 - s) * (math.sin(t1) - math.sin(th)))
        return math.copysign((soil.c + sigma(th) * tphi) * (1.0 - math.exp(-abs(j) / soil.K)), j)

    q = lambda f: quad(f, 0.0, t1, points=[tm], epsabs=1e-10, epsrel=1e-9, limit=200)[0]  # noqa: E731
    W = R * B * q(lambda th: sigma(th) * math.cos(th) + tau(th) * math.sin(th))
    DP = R * B * q(lambda th: tau(th) * math.cos(th) - sigma(th) * math.sin(th))
    T = R * R * B * q(tau)
    return W, DP, T


def _ref_sinkage(load: float, s: float, soil: SoilParams) -> float:
    return brentq(lambda z: _ref(z, s, soil)[0] - load, 1e-6, 0.9 * R, xtol=1e-12, rtol=1e-10)


@pytest.mark.parametrize("soil_name", ["lunar-nominal", "viper-benchmark"])
def test_dp_torque_sinkage_match_adaptive_quadrature(soil_name):
    soil = PRESETS[soil_name]
    worst = 0.0
    for f in LOADS:
        load = f * W_STATIC
        s = np.array(SLIPS)
        z = sinkage_for_load(np.full(len(s), load), s, R, B, soil)
        got = wheel_forces(z, s, R, B, soil)
        for i, si in enumerate(SLIPS):
            z_ref = _ref_sinkage(load, si, soil)
            W, DP, T = _ref(z_ref, si, soil)
            assert W == pytest.approx(load, rel=1e-9)
            for name, a, b in (("sinkage", z[i], z_ref), ("DP", got.DP[i], DP), ("T", got.T[i], T)):
                rel = abs(a - b) / abs(b)
                worst = max(worst, rel)
                assert rel < 0.02, f"{soil_name} load {load:.0f} N s {si}: {name} {a} vs {b} ({rel:.2e})"
    assert worst < 0.02


def test_sinkage_at_zero_slip_matches_quadrature():
    soil = PRESETS["lunar-nominal"]
    for load in (174.1, 228.5, 282.9):  # the chapter-5 axle loads per wheel (mujoco.md static check)
        z = sinkage_for_load(np.array([load]), np.array([0.0]), R, B, soil)[0]
        assert z == pytest.approx(_ref_sinkage(load, 0.0, soil), rel=1e-6)


def test_classic_shapes():
    """DP/W rises with slip and saturates; motion resistance at zero slip; torque rises with slip."""
    soil = PRESETS["lunar-nominal"]
    s = np.linspace(0.0, 0.6, 13)
    for f in LOADS:
        z = sinkage_for_load(np.full(len(s), f * W_STATIC), s, R, B, soil)
        r = wheel_forces(z, s, R, B, soil)
        ratio = r.DP / r.W
        assert ratio[0] < 0.0  # motion resistance (negative DP) at s = 0
        assert np.all(np.diff(ratio) > 0.0)
        assert np.all(np.diff(r.T) > 0.0)
        gain = np.diff(ratio)
        assert gain[-1] < 0.5 * gain[0]  # saturating


def test_sinkage_grows_with_load():
    soil = PRESETS["lunar-nominal"]
    z = sinkage_for_load(np.array(LOADS) * W_STATIC, np.zeros(4), R, B, soil)
    assert np.all(np.diff(z) > 0.0)


def test_lateral_force_opposes_side_slip_and_is_odd():
    soil = PRESETS["lunar-nominal"]
    z = np.full(3, 0.03)
    s = np.full(3, 0.2)
    f = wheel_forces(z, s, R, B, soil, tan_beta=np.array([-0.2, 0.0, 0.2]))
    assert f.Fy[1] == 0.0
    assert f.Fy[0] > 0.0 > f.Fy[2]
    assert f.Fy[0] == pytest.approx(-f.Fy[2], rel=1e-12)
    g = wheel_forces(z, s, R, B, soil, tan_beta=np.array([0.1, 0.2, 0.4]))
    assert np.all(np.diff(-g.Fy) > 0.0)  # grows with the slip angle


def test_lateral_shear_matches_quadrature():
    """Ishigami's lateral shear F_u + side wall F_s against quad of the same equations."""
    soil = PRESETS["lunar-nominal"]
    z, s, tb = 0.03, 0.2, 0.15
    t1 = math.acos(1 - z / R)
    tm = (soil.c1 + soil.c2 * s) * t1
    kb = soil.kb(B)
    tphi = soil.tan_phi

    def sigma(th):
        ts = th if th >= tm else t1 - th / tm * (t1 - tm)
        return kb * (R * (math.cos(ts) - math.cos(t1))) ** soil.n

    fu = R * B * quad(lambda th: (soil.c + sigma(th) * tphi) * (1 - math.exp(-R * (1 - s) * (t1 - th) * tb / soil.K)),
                      0, t1, points=[tm])[0]
    phi = math.radians(soil.phi_deg)
    xc = math.pi / 4 - phi / 2
    d1 = 1 / math.tan(xc) + math.tan(xc + phi)
    d2 = 1 / math.tan(xc) + 1 / math.tan(xc) ** 2 / (1 / math.tan(phi))
    h = lambda th: R * (math.cos(th) - math.cos(t1))  # noqa: E731
    fs = quad(lambda th: d1 * (soil.c * h(th) + 0.5 * d2 * soil.rho * 1.62 * h(th) ** 2) * (R - h(th) * math.cos(th)), 0, t1)[0]
    got = wheel_forces(np.array([z]), np.array([s]), R, B, soil, tan_beta=np.array([tb]))
    expect = -(fu + math.tanh(tb / 0.02) * fs)
    assert got.Fy[0] == pytest.approx(expect, rel=1e-6)


def test_slip_definition():
    s, k = slip_ratio(np.array([1.0, 0.5, 1.0, -0.5, 0.0, 0.0, 0.004]), np.array([2.0, 1.0, 0.5, -1.0, 0.0, 0.5, 0.0]))
    assert s[0] == pytest.approx(0.5)  # driving: 1 - v/(rω)
    assert s[1] == pytest.approx(0.5)
    assert s[2] == pytest.approx(-0.5)  # braking skid: rω/v - 1
    assert s[3] == pytest.approx(0.5)  # driving in reverse: the same slip
    assert s[4] == 0.0 and k[4] == 0.0  # at rest: no slip, no direction, no tangential force
    assert s[5] == pytest.approx(1.0)  # spinning in place
    assert s[6] == pytest.approx(-0.004 / V_EPS)  # below V_EPS: slip velocity / V_EPS (continuous at rest)
    assert k[3] < 0 < k[0]


def test_elastic_plastic_reloading_rule():
    """SCM step on a rut pressed at sinkage z0: below z0 the response is elastic (no new plastic
    sinkage, less than Bekker), beyond it the Bekker branch again."""
    soil = PRESETS["lunar-nominal"]
    z0 = 0.03
    zp = plastic_depth(np.array(z0), soil, B)
    assert 0 < z0 - zp < 1e-3  # elastic rebound σ_B(z0)/K_e
    d = np.linspace(0.0, 0.05, 501)
    sig = np.minimum(bekker_pressure(d, soil, B), soil.k_elastic * np.maximum(d - zp, 0.0))
    below = (d > 0) & (d < z0 - 1e-12)
    assert np.all(sig[below] < bekker_pressure(d[below], soil, B))  # elastic: new plastic depth unchanged
    assert np.all(np.maximum(plastic_depth(d[below], soil, B), zp) == zp)
    above = d > z0 + 1e-4
    assert np.allclose(sig[above], bekker_pressure(d[above], soil, B))
    # a wheel in that rut carries less than on virgin soil at the same depth, nothing above the rut
    th_n = 32
    f_v = wheel_forces(np.array([z0]), np.array([0.1]), R, B, soil)
    f_r = wheel_forces(np.array([z0]), np.array([0.1]), R, B, soil, zp=np.full((1, th_n), float(zp)))
    assert f_r.W[0] < 0.1 * f_v.W[0]
    assert f_r.Rc[0] < 0.1 * f_v.Rc[0]


def test_peak_and_slip_event_threshold():
    soil = PRESETS["lunar-nominal"]
    s_pk, r_pk = peak_tractive_ratio(W_STATIC, R, B, soil)
    thr = slip_event_threshold(W_STATIC, R, B, soil)
    assert 0.0 < thr <= s_pk <= 1.0
    assert 0.2 < r_pk < 0.4
