"""The C core's sensor estimators (``_ccontrol.c`` sensor_estimates: rovertrac.force_sensing's
(F1), (S1)-(S2), (W1), the weighted means and balance_lateral) against the Python reference.

As tests/test_ccontrol.py: every entry of the step (the Record, the traction record with its
σ columns, the decision, the next state with its SensingState) within 1e-12 of its magnitude,
and on this build the same bits (``assert_same`` counts the floats that differ at all; the
tests assert that count is 0). The constants that need exp or hypot are evaluated once in Python
with the reference's own expressions (rovertrac.ccontrol._sensor_constants), the Python float
``x ** 2`` of balance_lateral is the same libm pow in C, Python's sum() is py_sum.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import sys

import numpy as np
import pytest

from rovertrac import ccontrol
from rovertrac.controller import Controller, ControllerConfig
from rovertrac.force_sensing import SensingOptions, SensingState
from rovertrac.trajectory import thesis_qhat0
from tests.ccontrol_helpers import assert_same, assert_tables_bit_identical, case_setup, random_input

RTOL = 1e-12
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.skipif(ccontrol.unavailable_reason() is not None,
                                reason=f"C core unavailable: {ccontrol.unavailable_reason()}")

SENSING = {  # the branches of (F1) and _wmean
    # every channel noisy (docs/results.md's realistic values): every σ > 0, the weighted means
    "noisy": SensingOptions(T_s=0.02, sigma_wheel_rate=0.002, sigma_wheel_torque=0.2, sigma_suspension=2e-4,
                            sigma_suspension_rate=0.002, sigma_accel=0.02, sigma_gyro=0.002),
    # noise-free (the adapter's half period): σ of (W1) and of the lateral balance 0, those estimates exact
    "noise-free": SensingOptions(T_s=0.005),
    # T_s = 0 (a = 0, the raw difference) and a model σ of 0: the model's estimate wins
    "raw, exact model": SensingOptions(T_s=0.0, sigma_wheel_torque=0.2, sigma_tilt=0.0, sigma_model_normal=0.0,
                                       sigma_model_long=0.0, sigma_model_lat=0.0),
}
CONFIGS = {
    "optimal": dict(distribution="optimal"),
    "pinv": dict(distribution="pinv"),
    "optimal+observer, torque limits": dict(distribution="optimal", observer=True, wheel_torque_limit=8.0,
                                            traction_options={"tau_max": 8.0}),
}
FORMS = ("fused", "wheel-dynamics", "suspension")


@pytest.fixture(scope="module")
def setup():
    return case_setup()


def _controller(p, traj, form, sensing, **cfg):
    cfg = dict(cfg)
    topts = dict(cfg.pop("traction_options", {}))
    topts["sensing"] = SENSING[sensing]
    return Controller(p, ControllerConfig(dt=0.01, estimator=form, traction_options=topts, **cfg), traj)


def random_sensor_input(rng, straight=False):
    """random_input with the wheel-level channels drawn too (suspension ±5 cm, its rate ±0.2 m/s,
    specific force about gu up, gyro ±0.5 rad/s, motor torques ±20 N m) and a SensingState
    started (random last rates and derivatives) or not."""
    st, meas = random_input(rng, straight)
    meas = dataclasses.replace(meas, suspension=rng.uniform(-0.05, 0.05, 6), suspension_rate=rng.uniform(-0.2, 0.2, 6),
                               accel=[*rng.uniform(-1.0, 1.0, 2), rng.uniform(1.0, 2.2)], gyro=rng.uniform(-0.5, 0.5, 3),
                               wheel_torque=rng.uniform(-20.0, 20.0, 6))
    sens = None
    if rng.random() < 0.8:
        u = lambda a, n: tuple(rng.uniform(-a, a, n).tolist())  # noqa: E731
        sens = SensingState(bool(rng.random() < 0.9), tuple((meas.wheel_rate + rng.uniform(-0.05, 0.05, 6)).tolist()),
                            u(5.0, 6), tuple((meas.suspension_rate + rng.uniform(-0.01, 0.01, 6)).tolist()), u(5.0, 6),
                            tuple((meas.gyro + rng.uniform(-0.01, 0.01, 3)).tolist()), u(2.0, 3))
    return dataclasses.replace(st, traction=st.traction._replace(sens=sens)), meas


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("sensing", list(SENSING))
@pytest.mark.parametrize("form", FORMS)
def test_random_states_match_the_reference(setup, form, sensing, config):
    """200 random (state, measurement) pairs with every wheel-level channel and a random filter
    state: every entry of the C step equals the reference's, bit for bit."""
    p, traj = setup
    ctrl = _controller(p, traj, form, sensing, **CONFIGS[config])
    assert ctrl.compiled, ctrl.compiled_reason
    rng = np.random.default_rng(29)
    differing, modes, sn, sl = 0, set(), [], []
    for i in range(200):
        st, meas = random_sensor_input(rng, straight=i % 4 == 0)
        got = ctrl._ccore.step(st, meas)
        assert got is not None, f"the core refused a finite state ({i})"
        ref = ctrl._step_reference(st, meas)
        differing += assert_same(got, ref, RTOL, f"{form}/{sensing}/{config} {i}")
        trec = ref[1].record["traction"]
        modes.add(trec["mode"])
        sn.append(trec["n_sigma"])
        sl.append(trec["lambda_sigma"])
        assert got[0].traction.sens is not None and got[0].traction.sens.started
    assert differing == 0  # the same bits (module docstring)
    sn, sl = np.array(sn), np.array(sl)
    # the σ columns are the form's: NaN where the model's estimate stands
    assert np.isnan(sn).all() == (form == "wheel-dynamics")
    assert np.isnan(sl[:, 2:]).all() == (form == "suspension")
    assert np.isnan(sl[:, :2]).all() == (form != "fused")
    if form == "fused" and sensing == "noisy":  # the weighted means, both stages of §5.3
        assert np.all(sn > 0) and np.all(sl > 0)
        if "optimal" in config:
            assert modes == {"straight", "curve"}
    if form == "fused" and sensing == "raw, exact model":  # a model σ of 0: the model's value, σ 0
        assert np.all(sn == 0) and np.all(sl == 0)


def test_sensor_estimates_move_the_step(setup):
    """Not a pass-through: on the same random inputs the fused step's λ̂, n̂ and torques differ
    from the attitude model's (so the comparison above compares the sensor branch)."""
    p, traj = setup
    a = _controller(p, traj, "fused", "noisy", distribution="optimal")
    b = _controller(p, traj, "attitude", "noisy", distribution="optimal")
    rng = np.random.default_rng(2)
    for _ in range(20):
        st, meas = random_sensor_input(rng)
        ra, rb = a._ccore.step(st, meas)[1].record, b._ccore.step(st, meas)[1].record
        for key in ("lambda_hat", "n_hat"):
            assert np.max(np.abs(ra["traction"][key] - rb["traction"][key])) > 1e-6, key
        assert np.max(np.abs(ra["traction"]["n_hat"] - rb["traction"]["n_hat"])) > 1e-6


def _closed_loop(p, traj, n, compiled, form, sensing, **cfg):
    from sil.plants.ideal import IdealPlant, IdealUncertainty

    plant = IdealPlant(p, dt=1e-3, n_inputs=7, uncertainty=IdealUncertainty(rear_lateral=True),
                       qhat0=thesis_qhat0(p), eta0=np.array([0.5, 0.0]))
    topts = dict(cfg.pop("traction_options", {}))
    topts["sensing"] = SENSING[sensing]
    ctrl = Controller(p, ControllerConfig(dt=1e-3, compiled=compiled, estimator=form, traction_options=topts, **cfg),
                      traj)
    assert ctrl.compiled == compiled, ctrl.compiled_reason
    st = ctrl.initial_state(plant.sensors())
    outs, refused = [], 0
    for _ in range(n):
        m = plant.sensors()
        if compiled and ctrl._ccore.step(st, m) is None:
            refused += 1
        st, o = ctrl.step(st, m)
        outs.append((st, o))
        plant.step(o.tau_wheels, o.tau_steer)
    return outs, refused


@pytest.mark.parametrize("form, sensing, cfg", [
    ("fused", "noisy", dict(distribution="optimal", observer=True)),
    ("fused", "noise-free", dict(distribution="pinv")),
    ("wheel-dynamics", "noisy", dict(distribution="optimal")),
    ("suspension", "noisy", dict(distribution="optimal", wheel_torque_limit=8.0)),
])
def test_closed_loop_matches_the_reference(setup, form, sensing, cfg):
    """400 steps on the ideal plant (rear lateral force on, steering from 0.1 s; its springs
    and motor torques are the wheel-level channels): the compiled controller's and the
    reference's records and states, the filters' included, agree at every step."""
    p, traj = setup
    a, refused = _closed_loop(p, traj, 400, True, form, sensing, **cfg)
    b, _ = _closed_loop(p, traj, 400, False, form, sensing, **cfg)
    assert refused == 0
    assert sum(assert_same(x, y, RTOL, f"{form} step {k}") for k, (x, y) in enumerate(zip(a, b))) == 0
    assert a[-1][0].traction.sens.started and any(abs(x) > 0 for x in a[-1][0].traction.sens.w_dot)


NOISY_SETS = ["sensing.noise.suspension_m=0.0002", "sensing.noise.suspension_rate_mps=0.002",
              "sensing.noise.wheel_torque_Nm=0.2", "sensing.noise.wheel_rate_radps=0.002",
              "sensing.noise.accel_mps2=0.02", "sensing.noise.gyro_radps=0.002",
              "sensing.noise.roll_pitch_rad=0.002"]


@pytest.mark.parametrize("noisy", [True, False], ids=["noisy", "noise-free"])
def test_rough_terrain_fused_on_the_twin_c_against_python_every_parquet_column_bit_identical(tmp_path, monkeypatch,
                                                                                           noisy):
    """scenarios/rough-terrain.yaml (the MuJoCo twin, heightfield), the optimum with ``fused``,
    8 s (off the flat start disc onto the heightfield), ``controller.compiled`` true and false:
    the manifests say which ran, the C core decided every step of the compiled run, and every
    column of the two timeseries.parquet files (the σ columns ctrl.n_sigma.*,
    ctrl.lambda_sigma.* among them) has the same bits."""
    import pyarrow.parquet as pq

    from sil.run.loop import run
    from sil.scenario import load_scenario

    calls = {"steps": 0, "refused": 0}
    step = ccontrol.CCore.step

    def counted(self, state, meas):
        res = step(self, state, meas)
        calls["steps"] += 1
        calls["refused"] += res is None
        return res

    monkeypatch.setattr(ccontrol.CCore, "step", counted)
    out = {}
    for compiled in (True, False):
        sc = load_scenario(os.path.join(ROOT, "scenarios", "rough-terrain.yaml"), variant="optimal",
                           sets=["sim.duration_s=8", "controller.estimator=fused",
                                 f"controller.compiled={str(compiled).lower()}", *(NOISY_SETS if noisy else [])])
        d = tmp_path / str(compiled)
        res = run(sc, str(d), recording=False, progress=False)
        assert res.status == "ok", res.reason
        man = json.loads((d / "manifest.json").read_text())
        assert man["controller_core"]["compiled"] is compiled, man["controller_core"]
        out[compiled] = pq.read_table(d / "timeseries.parquet")
    assert calls["steps"] >= 800 and calls["refused"] == 0, calls  # 8 s at 100 Hz, all in C
    a, b = out[True], out[False]
    assert a.column_names == b.column_names and a.num_rows == b.num_rows > 100
    sig = [c for c in a.column_names if "sigma" in c]
    assert len(sig) == 14, sig
    assert_tables_bit_identical(a, b)
    s = np.asarray(a["ctrl.lambda_sigma.long_FL"].to_numpy(zero_copy_only=False))
    assert (np.nanmax(s) > 0) == noisy  # the noisy run's weighted means, the noise-free run's exact (W1)


def test_py_sq_is_pythons_float_power():
    """py_sq of _ccontrol.c (balance_lateral's σ terms) is CPython's ``x ** 2`` bit for bit,
    including where libm's pow(x, 2) is not the correctly rounded product x * x (about 1 in
    1200 uniform draws with this glibc; a transcription with x * x would differ there)."""
    lib, _ = ccontrol.load()
    rng = np.random.default_rng(11)
    xs = [0.0, -0.0, 1.0, -1.0, 3.0, 1e-200, -1e-160, 1e150, *rng.uniform(-1e3, 1e3, 300_000).tolist(),
          *(rng.normal(0, 1, 100_000) * 10.0 ** rng.integers(-30, 30, 100_000)).tolist()]
    product_differs = 0
    for x in xs:
        want = x ** 2
        got = lib.rc_pysq(x)
        assert got == want and math.copysign(1, got) == math.copysign(1, want), x
        product_differs += want != x * x
    assert product_differs > 0  # pow, not the product, is what CPython's ** 2 calls
    assert math.isnan(lib.rc_pysq(1e200))  # Python raises OverflowError: the core refuses


def _sum312(xs):
    """CPython 3.12's sum() of floats (Neumaier), transcribed from bltinmodule.c builtin_sum_impl."""
    s, c = 0.0 + xs[0], 0.0
    for x in xs[1:]:
        t = s + x
        c += (s - t) + x if abs(s) >= abs(x) else (x - t) + s
        s = t
    return s + c if c and math.isfinite(c) else s


def test_py_sum_is_pythons_sum():
    """py_sum of _ccontrol.c (the lateral balance's Σ ∂λ/∂τ Δτ) against this interpreter's sum()
    (plain addition up to 3.11, compensated from 3.12) and both of its branches against the two
    algorithms, on sums with cancellation and signed zeros."""
    lib, _ = ccontrol.load()
    rng = np.random.default_rng(7)
    cases = [[-0.0] * 6, [0.0, -0.0, -0.0, -0.0, -0.0, -0.0], [1e16, 1.0, -1e16, 3.0, 1e-3, -2.0]]
    cases += [(rng.normal(0, 1, 6) * 10.0 ** rng.integers(-8, 9, 6)).tolist() for _ in range(2000)]
    newer = sys.version_info >= (3, 12)
    for xs in cases:
        buf = (ctypes.c_double * 6)(*xs)
        plain, comp = lib.rc_pysum(0, buf, 6), lib.rc_pysum(1, buf, 6)
        want_plain = 0.0
        for x in xs:
            want_plain += x
        assert math.copysign(1, plain) == math.copysign(1, want_plain) and plain == want_plain
        w = _sum312(xs)
        assert comp == w and math.copysign(1, comp) == math.copysign(1, w)
        native = sum(x for x in xs)
        got = comp if newer else plain
        assert got == native and math.copysign(1, got) == math.copysign(1, native), xs


@pytest.mark.parametrize("kw, why", [
    (dict(estimator="fused", compiled=False), "compiled is False"),
    (dict(estimator="fused", distribution="minimax"), "minimax"),
    (dict(estimator="fused", distribution="optimal", traction_options={"structured": False}), "structured=False"),
    (dict(estimator="fused", distribution="optimal", observer=True, traction_options={"observer_form": "thesis"}),
     "thesis"),
    (dict(estimator="fused", theta_source="wheels"), "yaw"),
])
def test_core_for_refuses_what_it_should_with_fused(setup, kw, why):
    p, traj = setup
    ctrl = Controller(p, ControllerConfig(**kw), traj)
    assert not ctrl.compiled and why in ctrl.compiled_reason


def test_no_c_runs_the_reference_for_fused(setup, monkeypatch):
    """ROVERTRAC_NO_C=1: a fused controller has no core and Controller.step is the reference."""
    from rovertrac import _cbuild

    p, traj = setup
    monkeypatch.setenv(_cbuild.ENV_NO_C, "1")
    ctrl = _controller(p, traj, "fused", "noisy", distribution="optimal")
    assert not ctrl.compiled and _cbuild.ENV_NO_C in ctrl.compiled_reason
    st, meas = random_sensor_input(np.random.default_rng(4))
    assert_same(ctrl.step(st, meas), ctrl._step_reference(st, meas), 0.0)


def test_core_for_accepts_the_sensor_estimators_and_refuses_the_adaptive_allocation():
    """The shipped scenario adapter: fused, wheel-dynamics, suspension get the C core; with the
    adaptive allocation (controller.friction) the core still refuses (rovertrac.adaptive is Python)."""
    from sil.scenario import adapters, load_scenario

    case1 = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
    for est in FORMS:
        ctrl = adapters.build_controller(load_scenario(case1, variant="optimal", sets=[f"controller.estimator={est}"]))
        assert ctrl.compiled, (est, ctrl.compiled_reason)
        assert ctrl._ccore._sensor
    ctrl = adapters.build_controller(load_scenario(case1, variant="optimal",
                                                   sets=["controller.estimator=fused", "controller.friction=estimated"]))
    assert ctrl._tcfg.adapt is not None
    assert not ctrl.compiled and "adaptive" in ctrl.compiled_reason
