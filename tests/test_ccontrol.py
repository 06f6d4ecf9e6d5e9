"""The controller's C core (rovertrac.ccontrol, rovertrac/_ccontrol.c) against the Python reference.

Tolerance: every float of the step (the Record, the traction record, the decision, the next
state) within 1e-12 relative to max(1, |value|) of its entry. The core evaluates the reference's
expressions in the same order in IEEE-754 double precision with no fused multiply-add
(-ffp-contract=off) and the same libm sin/cos/atan2 and a correctly rounded sqrt, so the
expected difference is zero; 1e-12 would still hold a differently rounded intermediate (1e-16
relative) amplified by the chain's condition up to 1e4. On this build the tests also assert
the stronger result, the same bits (``assert_same`` counts the floats that differ at all).
"""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from rovertrac import _cbuild, ccontrol
from rovertrac.controller import Controller, ControllerConfig
from rovertrac.trajectory import thesis_qhat0
from sil.plants.ideal import IdealPlant, IdealUncertainty
from tests.ccontrol_helpers import assert_same, case_setup, random_input

RTOL = 1e-12  # module docstring

pytestmark = pytest.mark.skipif(ccontrol.unavailable_reason() is not None,
                                reason=f"C core unavailable: {ccontrol.unavailable_reason()}")

CONFIGS = {  # the paths the core covers
    "pinv": dict(distribution="pinv"),
    "optimal": dict(distribution="optimal"),
    "optimal+observer": dict(distribution="optimal", observer=True),
    "optimal+observer, thesis-flat": dict(distribution="optimal", observer=True, estimator="thesis-flat"),
    "pinv, thesis-flat, pid, torque limit": dict(tracking="pid", distribution="pinv", estimator="thesis-flat",
                                                 wheel_torque_limit=8.0),
    "optimal, physical Ln, torque limit": dict(distribution="optimal", traction_options={"optimal_ln": "physical"},
                                               wheel_torque_limit=8.0),
}


@pytest.fixture(scope="module")
def setup():
    return case_setup()


@pytest.mark.parametrize("name", list(CONFIGS))
def test_random_states_match_the_reference(setup, name):
    """300 random (state, measurement) pairs: every entry of the C step equals the reference's."""
    p, traj = setup
    ctrl = Controller(p, ControllerConfig(**CONFIGS[name]), traj)
    assert ctrl.compiled, ctrl.compiled_reason
    rng = np.random.default_rng(13)
    differing, modes, fallbacks = 0, set(), set()
    for i in range(300):
        st, meas = random_input(rng, straight=i % 4 == 0)
        got = ctrl._ccore.step(st, meas)
        assert got is not None, f"the core refused a finite state ({i})"
        ref = ctrl._step_reference(st, meas)
        differing += assert_same(got, ref, RTOL, name)
        modes.add(ref[1].record["traction"]["mode"])
        fallbacks.add(ref[1].record["traction"]["fallback"])
    assert differing == 0  # the same bits (module docstring)
    if "optimal" in name:  # both stages of §5.3 and the fallbacks were met
        assert modes == {"straight", "curve"} and {None, "lateral-fighting"} <= fallbacks


def _closed_loop(p, traj, n: int, compiled: bool, expect: bool | None = None, **cfg):
    """n steps of the controller (``config.compiled``) on the ideal plant; ``expect``: whether
    the C core is used (default: ``compiled``). Returns ([(state, output)], steps the core refused)."""
    plant = IdealPlant(p, dt=1e-3, n_inputs=7, uncertainty=IdealUncertainty(rear_lateral=True),
                       qhat0=thesis_qhat0(p), eta0=np.array([0.5, 0.0]))
    ctrl = Controller(p, ControllerConfig(dt=1e-3, compiled=compiled, **cfg), traj)
    assert ctrl.compiled == (compiled if expect is None else expect), ctrl.compiled_reason
    st = ctrl.initial_state(plant.sensors())
    outs, refused = [], 0
    for _ in range(n):
        m = plant.sensors()
        if ctrl.compiled and ctrl._ccore.step(st, m) is None:
            refused += 1
        st, o = ctrl.step(st, m)
        outs.append((st, o))
        plant.step(o.tau_wheels, o.tau_steer)
    return outs, refused


@pytest.mark.parametrize("name", ["pinv", "optimal", "optimal+observer", "optimal+observer, thesis-flat",
                                  "pinv, thesis-flat, pid, torque limit"])
def test_closed_loop_matches_the_reference(setup, name):
    """Two closed loops on the ideal plant (rear lateral force on, steering from 0.1 s): the
    compiled controller's and the reference's records and states agree at every step."""
    p, traj = setup
    a, refused = _closed_loop(p, traj, 400, True, **CONFIGS[name])
    b, _ = _closed_loop(p, traj, 400, False, **CONFIGS[name])
    assert refused == 0
    assert sum(assert_same(x, y, RTOL, f"{name} step {k}") for k, (x, y) in enumerate(zip(a, b))) == 0
    if name == "optimal+observer":  # the observer saw the disturbance and its magnitude was lifted (6.10)
        assert max(abs(s.traction.varpi_hat) for s, _ in a) > 1.0
    if "torque limit" in name:  # saturation and anti-windup were exercised
        assert any(o.record["saturated"] == 1.0 for _, o in a)


def test_same_path_same_bits(setup):
    p, traj = setup
    a, _ = _closed_loop(p, traj, 150, True, distribution="optimal", observer=True)
    b, _ = _closed_loop(p, traj, 150, True, distribution="optimal", observer=True)
    assert sum(assert_same(x, y, 0.0) for x, y in zip(a, b)) == 0


def test_a_pickled_controller_builds_its_own_core(setup):
    p, traj = setup
    ctrl = Controller(p, ControllerConfig(distribution="optimal", observer=True), traj)
    copy = pickle.loads(pickle.dumps(ctrl))
    assert copy.compiled and copy._ccore is not ctrl._ccore
    st, meas = random_input(np.random.default_rng(5))
    assert_same(copy.step(st, meas), ctrl.step(st, meas), 0.0)


def test_refused_step_runs_the_reference(setup):
    """A non-finite measurement: the core returns None and Controller.step gives the reference's result."""
    p, traj = setup
    ctrl = Controller(p, ControllerConfig(distribution="optimal", observer=True), traj)
    st, meas = random_input(np.random.default_rng(3))
    bad = type(meas)(**{**meas.__dict__, "wheel_rate": np.array([np.nan, 0, 0, 0, 0, 0])})
    assert ctrl._ccore.step(st, bad) is None
    got, ref = ctrl.step(st, bad), ctrl._step_reference(st, bad)
    assert np.isnan(got[1].record["mu"]).all() and np.isnan(ref[1].record["mu"]).all()
    assert_same(got, ref, 0.0)


@pytest.mark.parametrize("kw, why", [
    (dict(n_inputs=8), "7-input"), (dict(fast=False), "fast=False"), (dict(theta_source="wheels"), "yaw"),
    (dict(distribution="minimax"), "minimax"), (dict(distribution="optimal", traction_options={"structured": False}),
                                                "structured=False"),
    (dict(distribution="optimal", observer=True, traction_options={"observer_form": "thesis"}), "thesis"),
    (dict(compiled=False), "compiled is False")])
def test_configurations_outside_the_core_use_the_reference(setup, kw, why):
    p, traj = setup
    ctrl = Controller(p, ControllerConfig(**kw), traj)
    assert not ctrl.compiled and why in ctrl.compiled_reason


@pytest.mark.parametrize("env, why", [({"CC": "/nonexistent/cc"}, "no C compiler"),
                                      ({"CC": "false"}, "failed"),
                                      ({_cbuild.ENV_NO_C: "1"}, _cbuild.ENV_NO_C)])
def test_no_compiler_falls_back_to_the_reference(setup, tmp_path, monkeypatch, env, why):
    """No extension built at install time and no compiler (a fresh cache), a failing one, or
    ROVERTRAC_NO_C: the controller runs the Python path and gives its results."""
    p, traj = setup
    try:
        with monkeypatch.context() as mp:
            mp.setattr(_cbuild, "built", lambda src: (None, "no _ccontrol extension (hidden by the test)"))
            mp.setenv("XDG_CACHE_HOME", str(tmp_path))
            for k, v in env.items():
                mp.setenv(k, v)
            ccontrol._lib.cache_clear()
            assert why in ccontrol.unavailable_reason()
            ctrl = Controller(p, ControllerConfig(distribution="optimal", observer=True), traj)
            assert not ctrl.compiled and why in ctrl.compiled_reason
            a, _ = _closed_loop(p, traj, 60, True, expect=False, distribution="optimal", observer=True)
            assert not list(tmp_path.rglob("*.so"))
    finally:
        ccontrol._lib.cache_clear()  # the real library again for the other tests
    b, _ = _closed_loop(p, traj, 60, True, distribution="optimal", observer=True)  # compiled
    assert sum(assert_same(x, y, RTOL) for x, y in zip(a, b)) == 0


def test_build_is_cached_by_source(tmp_path, monkeypatch):
    """rovertrac._cbuild: one object per (source, flags); the second call compiles nothing."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    src = tmp_path / "x.c"
    src.write_text("double twice(double x) { return 2.0 * x; }\n")
    a = _cbuild.build(str(src), "x")
    assert a is not None and a.startswith(str(tmp_path / "cache" / "rovertrac"))
    mtime = os.stat(a).st_mtime_ns
    assert _cbuild.build(str(src), "x") == a and os.stat(a).st_mtime_ns == mtime
    assert _cbuild.build(str(src), "x", cflags=("-O1",)) != a
    src.write_text("double twice(double x) { return x + x; }\n")
    assert _cbuild.build(str(src), "x") != a
    assert _cbuild.build(str(tmp_path / "missing.c"), "x") is None  # a source not installed: no object
