"""The traction hook (rovertrac.traction_hook): record adds up, wheel maps, determinism, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac import estimation as es
from rovertrac.measurement import Measurement
from rovertrac.params import builtin
from rovertrac.traction_hook import (TractionConfig, ratios_to_wheels, traction_initial_state, traction_step)

P5 = builtin("thesis-ch5")


def _meas(seed):
    rng = np.random.default_rng(seed)
    q = np.zeros(11)
    q[:3] = rng.uniform(-3, 3, 3)
    q[10] = 0.0 if seed % 3 == 0 else rng.uniform(-0.5, 0.5)
    qd = np.zeros(11)
    qd[9] = rng.uniform(0.5, 6.0)
    qd[10] = rng.uniform(-0.3, 0.3)
    return Measurement.from_qhat(0.0, q, qd), rng.uniform(-30, 30, 7)


@pytest.mark.parametrize("allocator", ["pinv", "optimal", "ratio-nlp", "minimax", "bounded"])
@pytest.mark.parametrize("observer", [False, True])
def test_record_adds_up(allocator, observer):
    cfg = TractionConfig.from_params(P5, allocator=allocator, observer=observer, tau_max=25.0)
    for seed in range(6):
        m, tau_par = _meas(seed)
        ts0 = traction_initial_state(P5, cfg)
        tau7, r, ts1 = traction_step(P5, cfg, ts0, m, tau_par, 1e-3)
        tau7b, rb, _ = traction_step(P5, cfg, ts0, m, tau_par.copy(), 1e-3)
        np.testing.assert_array_equal(tau7, tau7b)  # deterministic, and ts0 was not modified
        np.testing.assert_array_equal(r["lambda_hat"], rb["lambda_hat"])
        assert ts1.steps == ts0.steps + 1 and ts0.steps == 0
        if r["fallback"] != "saturated":
            np.testing.assert_array_equal(r["tau7"], r["tau_par7"] + r["tau_null"])  # τ = τ∥ + W τa (5.8)
        else:
            assert np.max(np.abs(r["tau7"][:6])) <= 25.0
        if allocator == "bounded":
            assert np.max(np.abs(r["tau7"][:6])) <= 25.0 * (1 + 1e-9)
        np.testing.assert_array_equal(r["tau7"], tau7)
        np.testing.assert_allclose(r["lambda_wheels"], es.lambda_to_wheels(r["lambda_hat"]), rtol=0, atol=0)
        np.testing.assert_allclose(r["n_hat"], es.normal_to_wheels(r["n_hat_thesis"]), rtol=0, atol=0)
        np.testing.assert_allclose(r["ratios_wheels"], ratios_to_wheels(r["ratios"]), rtol=0, atol=0)
        np.testing.assert_allclose(r["ratios"], es.tractive_ratios(r["lambda_hat"], r["n_hat_thesis"], cfg.f_array,
                                                                   cfg.options.n_floor), rtol=1e-15)
        assert r["peak_ratio"] == np.max(np.abs(r["ratios"]))
        assert r["decision"]["allocator"] == allocator and r["mode"] in ("pinv", "straight", "curve")
        np.testing.assert_array_equal(r["tau_wheels"], r["tau7"][[5, 0, 1, 2, 3, 4]])  # FL FR CL CR RL RR
        assert all(np.all(np.isfinite(np.asarray(r[k]))) for k in ("lambda_hat", "n_hat", "h", "d_hat", "tau7"))


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="traction.allocator"):
        TractionConfig.from_params(P5, allocator="magic")
    with pytest.raises(ValueError, match="traction.tau_max"):
        TractionConfig.from_params(P5, allocator="bounded", tau_max=-1.0)
    with pytest.raises(ValueError, match="traction.observer_form"):
        TractionConfig.from_params(P5, observer=True, observer_form="other")
    with pytest.raises(TypeError):
        TractionConfig.from_params(P5, no_such_option=1.0)


def test_config_takes_the_parameter_set():
    p = builtin("thesis-ch5-case2")
    cfg = TractionConfig.from_params(p)
    assert cfg.upsilon == 1.0 and cfg.f_diag == (3.6, 3.6, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9)  # Table 5.3, (5.79)
    assert cfg.Ko == p.control.Ko
