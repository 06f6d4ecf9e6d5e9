"""The C path of the soil step (sil/twin/_cstep.c, rt_soil_*) against the Python reference
(rovertrac/terramechanics.py, sil/twin/soil.py): the law on random wheel states, the rig and the
rover over short runs, the rut grid's bounds, and ROVERTRAC_NO_C.

Tolerances: C evaluates the same expressions in the same order as numpy (the same Gauss–Legendre
nodes and weights, passed from numpy; sums in numpy's pairwise order), so the two differ only
where libm's cos, sin, exp, acos and tanh round differently from numpy's (at most an ulp or two
each): the law agrees to 1e-12 relative to the size of the integrals' terms. Over a run these
rounding differences feed back through the dynamics; over the ≤ 1.5 s runs here they stay below
1e-8 in every column (measured 1e-11 to 1e-10).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from rovertrac.params import builtin
from rovertrac.terramechanics import N_NODES, PRESETS, wheel_forces
from sil.twin import Twin, TwinSettings, cstep
from sil.twin.soil import SoilContact, SoilSettings
from sil.twin.soil_rig import SoilRig

pytestmark = pytest.mark.skipif(cstep.load() is None, reason="no C step here (no compiler, or ROVERTRAC_NO_C)")

P = builtin("thesis-ch5")
R, B = P.geometry.Rw, P.geometry.wheel_width
W_STATIC = P.inertia.m_total * P.inertia.gu / 6.0


def _contact(soil_name: str) -> SoilContact:
    """A one-wheel SoilContact on the C path whose soil table holds ``soil_name`` at index 0."""
    st = SoilSettings(model="bekker", soil=PRESETS[soil_name], grid=(-0.5, 0.5, -0.5, 0.5), cell_m=0.01)
    c = SoilContact(st, np.array([1]), -np.ones(2, dtype=np.int64), R, B, 1.62, 0, backend="c")
    assert c.backend == "c"
    return c


@pytest.mark.parametrize("soil_name", sorted(PRESETS))
def test_c_law_equals_the_python_law_on_random_wheel_states(soil_name):
    """Sinkage 0..r (and beyond: θ1 clipped), slip −1..1, side slip, fresh soil and ruts."""
    rng = np.random.default_rng(20)
    k = 400
    z = np.concatenate([rng.uniform(0.0, 0.08, k - 4), [0.0, 1e-9, R, 1.3 * R]])
    s = rng.uniform(-1.0, 1.0, k)
    tb = np.where(rng.random(k) < 0.2, 0.0, rng.normal(0.0, 0.5, k))
    # ruts under the nodes: none on a third of the states, else random depths up to the sinkage
    zp = rng.uniform(0.0, 1.0, (k, 2 * N_NODES)) * z[:, None] * (rng.random((k, 1)) < 0.66)
    zp[rng.random(zp.shape) < 0.3] = 0.0
    c = _contact(soil_name)
    soil = PRESETS[soil_name]
    for ruts in (None, zp):
        ref = wheel_forces(z, s, R, B, soil, tan_beta=tb, zp=ruts, gravity=1.62)
        got = c.c.law(0, z, s, tb, ruts)
        for j, name in enumerate(("W", "DP", "T", "Fy", "theta1", "theta_m", "Rc")):
            want = getattr(ref, name)
            scale = np.max(np.abs(want)) + 1e-300
            assert np.all(np.abs(got[:, j] - want) <= 1e-12 * scale), (name, np.max(np.abs(got[:, j] - want)) / scale)


def _rig(backend: str, grid=(-1.0, 1.5, -0.3, 0.3)) -> tuple[SoilRig, dict]:
    soil = SoilSettings(model="bekker", grid=grid, cell_m=0.01)
    rig = SoilRig(soil, R, B, P.inertia.mw, P.inertia.gu, speed_mps=0.3, load_N=1.5 * W_STATIC, slip=0.3, dt=0.002,
                  spin_inertia=P.inertia.Jwy, backend=backend)
    assert rig.contact.backend == backend
    return rig, rig.run(1.5, ramp_s=0.3, settle_s=0.3)


def test_c_rig_equals_the_python_rig_and_the_grid_stays_bounded():
    """The rig's columns (sinkage, DP, torque, load, lateral, rut depth) and its rut grid, C against
    Python; the wheel drives off the end of a grid 0.25 m long and the grid neither grows nor
    takes a value outside [0, the deepest sinkage]."""
    grid = (-0.1, 0.15, -0.2, 0.2)
    (rc, a), (rp, b) = _rig("c", grid), _rig("python", grid)
    for k in a:
        assert np.all(np.abs(a[k] - b[k]) <= 1e-8 * (1.0 + np.max(np.abs(b[k])))), (k, np.max(np.abs(a[k] - b[k])))
    assert np.max(np.abs(rc.contact.grid.zp - rp.contact.grid.zp)) <= 1e-7  # float32 cells: a few of their ulps
    g = rc.contact.grid
    assert g.zp.shape == (40, 25) and g.zp.dtype == np.float32  # the fixed region at 1 cm, 4 bytes a cell
    assert float(rc.d.qpos[0]) > 0.3  # the wheel left the grid (carriage at 0.3 m/s for > 1 s), still on soil:
    assert np.all(a["rig.sinkage_m"][a["t"] > 1.2] > 0.0) and np.all(a["rig.load_N"][a["t"] > 1.2] > 0.0)
    assert np.all(np.isfinite(g.zp)) and g.zp.min() >= 0.0 and g.zp.max() <= a["rig.sinkage_m"].max() + 1e-7
    assert g.zp.max() > 0.0


@pytest.fixture(scope="module")
def rover_runs():
    """The rover on lunar-nominal, C and Python: 0.5 s set-down, then a rut pressed ahead of every
    wheel (cells 0.13-0.5 m ahead, within b of its track, 60 % of its resting sinkage deep: the
    SCM reload branch), then 1 s of 30 N m on every wheel and a steering torque (it rolls, turns,
    presses and rolls into the ruts), in 10-step holds."""
    out = {}
    for backend in ("c", "python"):
        tw = Twin(P, TwinSettings(dt_s=0.002, wheel_contact="centre", truth_filter_s=0.03,
                                  soil=SoilSettings(model="bekker", settle_s=0.5)), backend=backend)
        assert tw.backend == backend and tw.soil.backend == backend
        g = tw.soil.grid
        xc = g.x0 + (np.arange(g.nx) + 0.5) * g.cell
        yc = g.y0 + (np.arange(g.ny) + 0.5) * g.cell
        for (x, y), z in zip(tw.data.xpos[tw.soil.wheel_body][:, :2], tw.soil.cols[:, 0]):
            band = (np.abs(yc - y) < B)[:, None] & ((xc > x + 0.13) & (xc < x + 0.5))[None, :]
            g.zp[band] = np.float32(0.6 * z)
        rows = []
        for k in range(50):
            tw.step_hold(np.full(6, 30.0), np.array([2.0, 0.0]), 10)
            tr = tw.hold_truth(10)
            rows.append(np.concatenate([tr.force_wheel.ravel(), tr.force_wheel_filtered.ravel(), tr.slip_vel.ravel(),
                                        tr.in_contact.ravel(), tr.extra["wheel_axes"].ravel(), tr.extra["soil"].ravel(),
                                        tw.data.qpos, tw.data.qvel]))
        out[backend] = (tw, np.array(rows))
    return out


def test_c_rover_run_equals_the_python_run(rover_runs):
    (tc, a), (tp, b) = rover_runs["c"], rover_runs["python"]
    err = np.abs(a - b) / (1.0 + np.abs(b))
    assert err.max() <= 1e-8, err.max()
    assert np.max(np.abs(tc.soil.grid.zp - tp.soil.grid.zp)) <= 1e-7
    soil = a[:, -len(tc.data.qpos) - len(tc.data.qvel) - 30:-len(tc.data.qpos) - len(tc.data.qvel)].reshape(len(a), 6, 5)
    assert np.all(soil[:, :, 0] > 0.0)  # every wheel sank (columns are not trivially zero) ...
    assert np.all(np.max(soil[:, :, 1], axis=0) > 0.01)  # ... and every wheel met the rut ahead of it
    assert float(tc.data.qpos[0]) > 0.05  # the rover moved


def test_python_path_with_rovertrac_no_c():
    """ROVERTRAC_NO_C=1: the twin and its soil run the Python reference."""
    code = ("from sil.twin import Twin, TwinSettings; from sil.twin.soil import SoilSettings; "
            "tw = Twin(settings=TwinSettings(soil=SoilSettings(model='bekker', settle_s=0.01))); "
            "print(tw.backend, tw.soil.backend)")
    env = dict(os.environ, ROVERTRAC_NO_C="1", PYTHONPATH=os.getcwd())
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["python", "python"]
