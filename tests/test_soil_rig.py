"""The single-wheel rig on the twin's soil against the independent quadrature of the Wong–Reece
equations (scipy quad + brentq, tests/test_terramechanics.py): DP, torque and sinkage within 2 %."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.params import builtin
from rovertrac.terramechanics import PRESETS
from sil.twin.soil import SoilSettings
from sil.twin.soil_rig import SoilRig
from tests.test_terramechanics import _ref, _ref_sinkage

P = builtin("thesis-ch5")
W_STATIC = P.inertia.m_total * P.inertia.gu / 6.0


@pytest.mark.parametrize("slip,load_factor", [(0.05, 0.5), (0.3, 1.0), (0.6, 2.0)])
def test_rig_matches_the_quadrature(slip, load_factor):
    g = P.geometry
    soil = SoilSettings(model="bekker", grid=(-1.0, 1.5, -0.3, 0.3), cell_m=0.01)
    rig = SoilRig(soil, g.Rw, g.wheel_width, P.inertia.mw, P.inertia.gu, speed_mps=0.2, load_N=load_factor * W_STATIC,
                  slip=slip, dt=0.002, spin_inertia=P.inertia.Jwy)
    cols = rig.run(3.0, ramp_s=0.5, settle_s=0.5)
    sel = cols["t"] >= 2.0  # steady: 1.5 s after the ramp
    s = float(np.mean(cols["rig.slip"][sel]))
    load = float(np.mean(cols["rig.load_N"][sel]))
    assert abs(s - slip) < 0.005 and abs(load - load_factor * W_STATIC) < 0.005 * load
    # the quadrature at the rig's measured slip and load
    z_ref = _ref_sinkage(load, s, PRESETS["lunar-nominal"])
    _, dp_ref, t_ref = _ref(z_ref, s, PRESETS["lunar-nominal"])
    for name, col, ref in (("sinkage", "rig.sinkage_m", z_ref), ("DP", "rig.drawbar_pull_N", dp_ref),
                           ("torque", "rig.torque_Nm", t_ref)):
        got = float(np.mean(cols[col][sel]))
        assert abs(got - ref) < 0.02 * abs(ref), f"{name}: rig {got} vs quadrature {ref}"
