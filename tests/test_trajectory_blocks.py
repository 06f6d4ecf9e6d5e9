"""The block-wise trajectory (rovertrac.trajectory) against the whole-grid computation it replaced.

``_reference`` is the former ``build_trajectory``: one pass over the whole grid, every interval's
quintic kept. The block-wise one integrates the same RK4 steps in the same order from each
block's stored start, so its samples and arrays must be the same to the bit (no tolerance)."""

from __future__ import annotations

import bisect
import glob
import math
import os

import numpy as np
import pytest

import rovertrac.trajectory as tj
from rovertrac.model.full import ackermann
from rovertrac.model.output import decoupling_matrix, drift_w, look_ahead
from rovertrac.model.tracking import NQ, Q_DELTA_P, inclusion, null_basis, theta_of
from sil.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml")))


def _reference(params, speed_segments, steer_segments, t_end, dt, v0):
    """The whole-grid build (as before the blocks): (nodes, per-interval records, arrays)."""
    sp = tj._speed_segments(speed_segments, v0)
    st = tj._steer_segments(steer_segments)
    q0 = tj._q_of_qhat(params, tj.thesis_qhat0(params))
    g = params.geometry
    delta0 = float(q0[Q_DELTA_P])
    n_uni = max(1, int(math.ceil(t_end / dt - 1e-9)))
    nodes = set(np.linspace(0.0, t_end, n_uni + 1).tolist())
    corners = [s.t0 for s in sp[1:]] + [c for s in st for c in s.corners()]
    tol = 1e-9 * max(1.0, t_end)
    for c in corners:
        if tol < c < t_end - tol:
            nodes = {x for x in nodes if abs(x - c) > 1e-6 * dt}
            nodes.add(c)
    tn = np.array(sorted(nodes))
    sp_starts = [s.t0 for s in sp]

    def eta_at(t, mid):
        s = sp[bisect.bisect_right(sp_starts, mid) - 1]
        v, a = s.eval(t)
        d, dd, ddd = delta0, 0.0, 0.0
        for s in st:
            c = s.corners()
            piece = 0 if mid < c[0] else 1 if mid < c[1] else 2 if mid < c[2] else 3 if mid < c[3] else 4
            x, y, z = s.eval(t, piece)
            d, dd, ddd = d + x, dd + y, ddd + z
        D = g.L * math.cos(d) + g.c * math.sin(d)
        av = g.Rw / g.L * D
        dav = g.Rw / g.L * (-g.L * math.sin(d) + g.c * math.cos(d)) * dd
        return np.array((v / av, dd)), np.array(((a * av - v * dav) / (av * av), ddd)), v

    n = tn.size
    Q, ETA, V = np.empty((n, NQ)), np.empty((n, 2)), np.empty(n)
    Y, YD, YDD_R, YDD_L = (np.empty((n, 2)) for _ in range(4))
    q = q0.copy()
    Q[0] = q
    left = None
    for k in range(n):
        t = float(tn[k])
        mid_r = 0.5 * (t + tn[k + 1]) if k < n - 1 else 0.5 * (tn[k - 1] + t)
        eta_r, etad_r, v = eta_at(t, mid_r)
        F = decoupling_matrix(params, q)
        w = drift_w(params, q, eta_r)
        ETA[k], V[k], Y[k], YD[k] = eta_r, v, look_ahead(params, q), F @ eta_r
        YDD_R[k] = F @ etad_r + w
        YDD_L[k] = YDD_R[k] if left is None else F @ left + w
        if k == n - 1:
            break
        t1 = float(tn[k + 1])
        h = t1 - t
        tm = t + 0.5 * h
        em = eta_at(tm, tm)[0]
        e1, left, _ = eta_at(t1, tm)
        k1 = null_basis(params, q) @ eta_r
        k2 = null_basis(params, q + 0.5 * h * k1) @ em
        k3 = null_basis(params, q + 0.5 * h * k2) @ em
        k4 = null_basis(params, q + h * k3) @ e1
        q = q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        Q[k + 1] = q
    coef = []
    for k in range(n - 1):
        h = float(tn[k + 1] - tn[k])
        cx = tj._quintic(h, Y[k, 0], YD[k, 0], YDD_R[k, 0], Y[k + 1, 0], YD[k + 1, 0], YDD_L[k + 1, 0])
        cy = tj._quintic(h, Y[k, 1], YD[k, 1], YDD_R[k, 1], Y[k + 1, 1], YD[k + 1, 1], YDD_L[k + 1, 1])
        coef.append(tj._record(float(tn[k]), h, cx, cy))
    arrays = {"t": tn, "q": Q, "qhat": np.array([inclusion(params, x) for x in Q]), "eta": ETA, "speed": V,
              "delta_p": Q[:, Q_DELTA_P], "delta_s": np.array([ackermann(params, d)[0] for d in Q[:, Q_DELTA_P]]),
              "theta": np.array([theta_of(params, x) for x in Q]), "y_d": Y, "yd_dot": YD, "yd_ddot": YDD_R}
    return tn.tolist(), coef, arrays


def _ref_sample(nodes, coef, t):
    """The former ``sample_scalars`` (one bisection over every node)."""
    k = min(max(bisect.bisect_right(nodes, t) - 1, 0), len(nodes) - 2)
    (t0, ih, x0, x1, x2, x3, x4, x5, y0, y1, y2, y3, y4, y5,
     vx0, vx1, vx2, vx3, vx4, vy0, vy1, vy2, vy3, vy4, ax0, ax1, ax2, ax3, ay0, ay1, ay2, ay3) = coef[k]
    s = min(max((t - t0) * ih, 0.0), 1.0)
    return (x0 + s * (x1 + s * (x2 + s * (x3 + s * (x4 + s * x5)))), y0 + s * (y1 + s * (y2 + s * (y3 + s * (y4 + s * y5)))),
            vx0 + s * (vx1 + s * (vx2 + s * (vx3 + s * vx4))), vy0 + s * (vy1 + s * (vy2 + s * (vy3 + s * vy4))),
            ax0 + s * (ax1 + s * (ax2 + s * ax3)), ay0 + s * (ay1 + s * (ay2 + s * ay3)))


def _args(path, grid_dt_s=None):
    sc = load_scenario(path)
    tr = sc.spec.trajectory
    return (sc.params, [s.model_dump(exclude_none=True) for s in tr.speed_segments],
            [s.model_dump(exclude_none=True) for s in tr.steer_segments], sc.spec.sim.duration_s,
            tr.grid_dt_s if grid_dt_s is None else grid_dt_s, tr.v0_mps)


def _compare(args, rng, n_random):
    params, sp, st, t_end, dt, v0 = args
    nodes, coef, arrays = _reference(*args)
    new = tj.build_trajectory(params, sp, st, t_end, dt_s=dt, v0_mps=v0)
    tn = arrays["t"]
    # the control loop's order: every node, every midpoint, just past the ends (the tolerance)
    ts = np.concatenate([[-5e-10], np.sort(np.concatenate([tn, 0.5 * (tn[1:] + tn[:-1])])), [t_end * (1 + 1e-12)]])
    got = [new.sample_scalars(float(t)) for t in ts]
    want = [_ref_sample(nodes, coef, float(t)) for t in ts]
    assert got == want  # bit-identical tuples of floats
    # random access (blocks recomputed from their stored starts, out of order)
    tr = rng.uniform(0.0, t_end, n_random)
    assert [new.sample_scalars(float(t)) for t in tr] == [_ref_sample(nodes, coef, float(t)) for t in tr]
    for t in tr[:5]:
        np.testing.assert_array_equal(new.qhat_at(t), [np.interp(t, tn, arrays["qhat"][:, j]) for j in range(11)])
        assert new.speed_at(t) == float(np.interp(t, tn, arrays["speed"]))
    np.testing.assert_array_equal(new.qhat0, arrays["qhat"][0])
    for name, a in arrays.items():
        np.testing.assert_array_equal(getattr(new, name), a, err_msg=name)
    return new


def test_case1_blocks_are_bit_identical_to_the_whole_grid():
    """Case 1 (the benchmark, 90 s on its 0.01 s grid: 9 blocks of 1024 intervals, corners at
    30, 38, 40, 40.5, 41, 55, 60, 65 s). About 2 s: the reference and the block-wise pass each
    integrate the 9000 nodes (plus a block per random sample), the only full-length check."""
    new = _compare(_args(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")), np.random.default_rng(1), 6)
    assert new._nb == 9 and len(new._cache) <= tj.CACHE_BLOCKS


@pytest.mark.parametrize("path", SCENARIOS, ids=[os.path.basename(p)[:-5] for p in SCENARIOS])
def test_shipped_trajectories_are_bit_identical(path, monkeypatch):
    """Every shipped scenario's profiles on a 0.2 s grid (corners still nodes) with blocks of 37
    intervals, so that many block boundaries and corners inside blocks are crossed."""
    monkeypatch.setattr(tj, "BLOCK_SEGMENTS", 37)
    _compare(_args(path, grid_dt_s=0.2), np.random.default_rng(2), 20)


def test_block_memory_is_bounded():
    """A long trajectory keeps at most CACHE_BLOCKS blocks and one configuration per block."""
    params, sp, st, _, _, v0 = _args(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml"))
    tr = tj.build_trajectory(params, sp, st, 200.0, dt_s=0.05, v0_mps=v0)
    for t in np.arange(0.0, 200.0, 0.5):
        tr.sample_scalars(float(t))
    assert len(tr._cache) == tj.CACHE_BLOCKS and len(tr._ckpt) == tr._nb
    assert not tr._full  # the whole-grid arrays were not built by sampling
