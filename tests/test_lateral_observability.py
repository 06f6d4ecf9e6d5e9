"""tools/lateral_observability.py, the bound on the per-axle lateral estimate (issue 21): the
body's lateral and yaw balance see only a projection of the axle forces; the rest is an internal
force with no net force and no net moment, and the tool measures its share exactly."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import lateral_observability as lo  # noqa: E402

X = np.array([1.0, 0.0, -0.5])  # thesis-ch5 axles: L, 0, -L0 [m]


def test_the_internal_mode_carries_no_net_force_and_no_moment_and_the_split_adds_up():
    mode = lo.internal_mode(X)
    assert np.linalg.norm(mode) == pytest.approx(1.0)
    assert abs(mode.sum()) < 1e-12 and abs(mode @ X) < 1e-12
    p = lo.balance_projection(X)
    assert np.allclose(p @ p, p) and np.allclose(p, p.T)  # an orthogonal projection
    y = np.random.default_rng(3).normal(0.0, 20.0, (50, 3))
    obs, internal = lo.split(y, X)
    assert np.allclose(obs + internal, y)
    assert np.allclose(internal.sum(axis=1), 0.0) and np.allclose(internal @ X, 0.0)
    # the observable part is fixed by the net force and the moment alone
    assert np.allclose(obs.sum(axis=1), y.sum(axis=1)) and np.allclose(obs @ X, y @ X)


def _cols(y_axle: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = len(y_axle)
    cols: dict[str, np.ndarray] = {"t": np.arange(n) * 0.01 + 2.0}
    for i, (_, l, r) in enumerate(lo.AXLES):
        split = rng.uniform(0.2, 0.8, n)
        cols[f"truth.force.{l}.lat"], cols[f"truth.force.{r}.lat"] = split * y_axle[:, i], (1 - split) * y_axle[:, i]
        cols[f"truth.contact.{l}"] = cols[f"truth.contact.{r}"] = np.ones(n, bool)
        for w in (l, r):
            for q in ("suspension", "suspension_rate", "wheel_rate", "wheel_torque"):
                cols[f"meas.{q}.{w}"] = rng.normal(size=n)
    for k in ("meas.yaw_rate", "meas.accel.y", "meas.steer.FL"):
        cols[k] = rng.normal(size=n)
    return cols


@pytest.mark.parametrize("internal_rms, expected", [(0.0, 0.0), (1.0, None)])
def test_the_share_is_what_was_put_in(internal_rms, expected):
    rng = np.random.default_rng(7)
    n = 400
    f_net, moment = rng.normal(0, 10, n), rng.normal(0, 5, n)
    a = np.vstack([np.ones(3), X])
    y_obs = np.linalg.lstsq(a, np.vstack([f_net, moment]), rcond=None)[0].T  # min-norm: in the row space
    y_int = internal_rms * 30.0 * rng.normal(size=n)[:, None] * lo.internal_mode(X)
    y = y_obs + y_int
    res = lo.analyse(_cols(y, rng), X, from_s=0.0)
    share = np.sum(y_int[:-1] ** 2) / np.sum(y[:-1] ** 2)  # the last row is never kept
    assert res["rows"] == n - 1
    assert res["internal_share"] == pytest.approx(share, abs=1e-12)
    if expected is not None:
        assert res["internal_share"] == pytest.approx(expected, abs=1e-12)
    else:
        assert 0.5 < res["internal_share"] < 1.0
        assert res["best_rel_rmse"] == pytest.approx(np.sqrt(share))
        assert res["internal_r2_linear_fit"] < 0.2  # noise features explain nothing
