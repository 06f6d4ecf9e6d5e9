"""The traction hook's record layout (rovertrac.traction_hook.TRACTION_RECORD) and its values agree.

The layout is declared once as (name, labels) pairs (rovertrac.record_layout.RecordLayout, the
same mechanism as the controller's Record); every array of the record must be the view of one
buffer that the layout declares, and each entry must be the quantity its name says, recomputed
here from the matrix reference (rovertrac.model.traction.q2_dynamics, rovertrac.estimation's
matrix functions) at the applied torque.
"""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac import estimation as es
from rovertrac.measurement import Measurement
from rovertrac.model.traction import q2_dynamics, q2_state_from_measurement
from rovertrac.observer import observer_initial_state, observer_step_filtered
from rovertrac.params import builtin
from rovertrac.traction_hook import TRACTION_RECORD, TractionConfig, traction_initial_state, traction_step
from rovertrac.wheels import TAU7_OF_WHEEL, WHEELS

P5 = builtin("thesis-ch5")


def test_layout_is_contiguous_and_names_its_columns():
    lay = TRACTION_RECORD
    o = 0
    for name, labels in lay.fields:
        assert lay.slices[name] == slice(o, o + len(labels))
        o += len(labels)
    assert o == lay.size == len(lay.columns) == 7 * 3 + 5 + 6 + 8 + 12 + 6 + 6 + 3 + 2 + 8 + 12
    assert len(set(lay.columns)) == len(lay.columns) and len(set(lay.names)) == len(lay.names)
    assert "lambda_hat.front_lat" in lay.columns and "ratios_wheels.RR_lat" in lay.columns
    assert lay.columns[lay.slices["n_hat"]] == tuple(f"n_hat.{w}" for w in WHEELS)


def _meas(rng):
    q = np.zeros(11)
    q[:3] = rng.uniform(-3, 3, 3)
    q[10] = rng.uniform(-0.5, 0.5)
    qd = np.zeros(11)
    qd[9], qd[10] = rng.uniform(0.5, 6.0), rng.uniform(-0.3, 0.3)
    return Measurement.from_qhat(0.0, q, qd), rng.uniform(-30, 30, 7)


@pytest.mark.parametrize("allocator,structured", [("pinv", True), ("optimal", True), ("optimal", False),
                                                  ("minimax", False)])
def test_record_entries_are_what_their_names_say(allocator, structured):
    cfg = TractionConfig.from_params(P5, allocator=allocator, observer=True, structured=structured)
    nfm = es.normal_force_model(P5)
    rng = np.random.default_rng(11)
    lay = TRACTION_RECORD
    ts, obs = traction_initial_state(P5, cfg), observer_initial_state()
    for _ in range(8):
        m, tp = _meas(rng)
        e_dot, v = rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.1, 0.1, 2)
        _, r, ts = traction_step(P5, cfg, ts, m, tp, 1e-3, e_dot=e_dot, v=v)
        base = r["tau7"].base
        assert base is not None and base.size == lay.size and not base.flags.writeable
        for name in lay.names:  # each entry is the view the layout declares
            assert r[name].base is base
            np.testing.assert_array_equal(r[name].reshape(-1), base[lay.slices[name]])
        # the values, from the matrix reference at the applied torque τ = τ∥ + W τa
        q, eta = q2_state_from_measurement(m)
        d = q2_dynamics(P5, q, eta)
        tau = r["tau7"]
        np.testing.assert_array_equal(r["tau_par7"], tp)
        np.testing.assert_allclose(tau, r["tau_par7"] + r["tau_null"], atol=1e-12)
        np.testing.assert_array_equal(r["tau_wheels"], tau[list(TAU7_OF_WHEEL)])
        fd = es.disturbance_direction_q2(P5, d) * r["varpi_hat"]
        V, D, G = es.tractive_force_terms(d)
        lam = V + D @ tau + G @ fd  # (5.14), (6.11)
        scale = 1.0 + np.max(np.abs(lam))
        np.testing.assert_allclose(r["lambda_hat"], lam, atol=1e-9 * scale)
        n = es.normal_forces(nfm, P5, q[9], lam, tau, r["varpi_hat"])  # (5.15)
        np.testing.assert_allclose(r["n_hat_thesis"], n, atol=1e-9 * scale)
        np.testing.assert_allclose(r["n_hat"], n[es.N_OF_WHEEL], atol=1e-9 * scale)
        h = es.required_wrench(P5, d, r["tau_par7"], fd)  # (5.23), (6.12): the wrench of τ∥
        np.testing.assert_allclose(r["h"], h, atol=1e-9 * (1 + np.max(np.abs(h))))
        lw = np.zeros((6, 2))  # per wheel [long, lat], the axle's lateral λ halved (Assumption 5.8)
        lw[:, 0] = lam[2:]
        lw[0:2, 1], lw[2:4, 1] = lam[0] / 2, lam[1] / 2
        np.testing.assert_allclose(r["lambda_wheels"], lw, atol=1e-9 * scale)
        ratios = lam / (cfg.f_array * np.maximum(es.LN_MATRIX @ n, cfg.options.n_floor))  # (5.16), physical Ln
        np.testing.assert_allclose(r["ratios"], ratios, rtol=1e-8, atol=1e-12)
        rw = np.zeros((6, 2))
        rw[:, 0] = ratios[2:]
        rw[0:2, 1], rw[2:4, 1] = ratios[0], ratios[1]
        np.testing.assert_allclose(r["ratios_wheels"], rw, rtol=1e-8, atol=1e-12)
        d_ref, obs = observer_step_filtered(obs, e_dot, v, cfg.Ko, 1e-3)  # (6.3)-(6.4), lagged input
        np.testing.assert_allclose(r["d_hat"], d_ref, rtol=1e-12, atol=1e-12)
        assert r["tau_steer_p"] == tau[6]
