"""Scenario schema: every shipped file validates; bad input gives one line naming the key."""

from __future__ import annotations

import glob
import os

import pytest
import yaml

from sil.scenario import ScenarioError, apply_set, deep_merge, load_raw, load_scenario, parse_set, resolve, validate_all

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml")))
SHORT = ["sim.duration_s=2"]  # keeps the trajectory build of the validation quick

BASE = {
    "name": "t",
    "plant": "ideal",
    "trajectory": {"speed_segments": [{"kind": "const_accel", "duration_s": 1.0, "accel_mps2": 0.1}]},
    "sim": {"duration_s": 2.0},
}


def _err(doc, variant=None, sets=()):
    with pytest.raises(ScenarioError) as ei:
        resolve(doc, variant=variant, sets=sets)
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


def test_shipped_scenarios_exist():
    names = {os.path.splitext(os.path.basename(p))[0] for p in SCENARIOS}
    for n in ("thesis-ch4-figure8", "thesis-ch4-figure8-twin", "thesis-ch5-case1", "thesis-ch5-case2",
              "thesis-ch6-observer", "accel-ramp", "rough-terrain"):
        assert n in names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: os.path.basename(p))
def test_every_shipped_scenario_and_variant_validates(path):
    scs = validate_all(path, SHORT)
    assert scs[0].variant is None
    assert len(scs) >= 2, "each shipped scenario compares at least two variants"
    for sc in scs:
        assert sc.spec.sim.duration_s == 2.0  # --set beats the variant
        assert sc.name == os.path.splitext(os.path.basename(path))[0]


def test_variants_deep_merge_and_set_wins():
    path = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
    sc = load_scenario(path, variant="pinv", sets=SHORT)
    assert sc.spec.controller.distribution == "pinv"
    assert sc.spec.controller.tracking == "pid"  # untouched by the variant
    sc2 = load_scenario(path, variant="pinv", sets=SHORT + ["controller.distribution=minimax"])
    assert sc2.spec.controller.distribution == "minimax"
    sc3 = load_scenario(path, variant="pinv", sets=SHORT + ["variants.pinv.controller.distribution=bounded"])
    assert sc3.spec.controller.distribution == "bounded"


def test_deep_merge_rules():
    a = {"x": {"y": 1, "z": [1, 2]}, "k": 1}
    b = {"x": {"z": [3]}, "n": 2}
    m = deep_merge(a, b)
    assert m == {"x": {"y": 1, "z": [3]}, "k": 1, "n": 2}
    assert a == {"x": {"y": 1, "z": [1, 2]}, "k": 1}  # inputs untouched


def test_set_values_are_yaml_scalars_never_evaluated():
    assert parse_set("sim.seed=3") == (["sim", "seed"], 3)
    assert parse_set("controller.observer=true") == (["controller", "observer"], True)
    assert parse_set("a.b=[1, 2]") == (["a", "b"], [1, 2])
    assert parse_set("a.b=__import__('os')") == (["a", "b"], "__import__('os')")  # a string, not code
    with pytest.raises(ScenarioError):
        parse_set("no-equals-sign")
    doc = {"trajectory": {"speed_segments": [{"accel_mps2": 1}]}}
    apply_set(doc, ["trajectory", "speed_segments", "0", "accel_mps2"], 2)
    assert doc["trajectory"]["speed_segments"][0]["accel_mps2"] == 2


@pytest.mark.parametrize("patch, key, words", [
    ({"controller": {"tracking": "foo"}}, "controller.tracking", "unknown controller 'foo' (expected pid, opid, ors)"),
    ({"controller": {"distribution": "magic"}}, "controller.distribution", "unknown distribution"),
    ({"controler": {}}, "controler", "unknown key"),
    ({"sim": {"duration_s": "ten"}}, "sim.duration_s", "expected a number"),
    ({"sim": {"seed": 1.5}}, "sim.seed", "expected an integer"),
    ({"sim": {"dt_s": 0.003}}, "sim", "whole multiple"),
    ({"rover": {"set": "thesis-ch5", "inertia": {"mr": -5}}}, "rover.inertia.mr", "> 0"),
    ({"rover": {"set": "thesis-ch5", "inertia": {"mx": 5}}}, "rover.inertia.mx", "unknown parameter"),
    ({"rover": {"set": "nope"}}, "rover.set", "unknown parameter set"),
    ({"controller": {"gains": {"Kq": 1.0}}}, "controller.gains.Kq", "unknown parameter"),
    ({"controller": {"gains": {"eps1": 1.5}}}, "controller.gains.eps1", "< 1"),
    ({"trajectory": {"speed_segments": [{"kind": "const_accel", "duration_s": 5.0, "accel_mps2": -0.1}]}},
     "trajectory.speed_segments[0]", "Assumption 3.8"),
    ({"trajectory": {"speed_segments": [{"kind": "warp", "duration_s": 5.0}]}}, "trajectory.speed_segments[0]", "warp"),
    ({"trajectory": {"steer_segments": [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 0.5, "hold_s": 0.0,
                                          "fall_s": 0.5}]}}, "trajectory.steer_segments[0]", "exactly one"),
    ({"terrain": {"friction": {"mu_long": [1, 2]}}}, "terrain.friction.mu_long", "6 values"),
    ({"terrain": {"kind": "heightfield"}}, "terrain", "needs a 'heightfield' section"),
    ({"plant": "gazebo"}, "plant", "unknown plant 'gazebo'"),
    ({"terrain": {"kind": "incline", "incline_deg": 5.0}}, "terrain.kind", "ideal plant"),
    ({"plant": "mujoco", "disturbances": {"payload": True}}, "disturbances.payload", "ideal plant"),
    ({"controller": {"inputs": 8, "distribution": "optimal"}}, "controller.distribution", "8 inputs"),
    ({"sensing": {"delay_s": -1.0}}, "sensing.delay_s", ">= 0"),
])
def test_bad_input_names_the_key(patch, key, words):
    msg = _err(deep_merge(BASE, patch))
    assert msg.startswith(key + ": "), msg
    assert words in msg, msg


def test_errors_inside_a_variant_name_the_variant():
    doc = deep_merge(BASE, {"variants": {"bad": {"controller": {"tracking": "nope"}}}})
    resolve(doc)  # the base is fine
    msg = _err(doc, variant="bad")
    assert msg.startswith("variants.bad.controller.tracking: unknown controller 'nope'"), msg
    assert _err(doc, variant="missing").startswith("variants: unknown variant 'missing'")


def test_file_errors_are_one_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("a: [1, 2\n")
    with pytest.raises(ScenarioError) as ei:
        load_raw(str(p))
    assert "not valid YAML" in str(ei.value) and "\n" not in str(ei.value)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="top level must be a mapping"):
        load_raw(str(p))
    with pytest.raises(ScenarioError, match="no such file"):
        load_raw(str(tmp_path / "none.yaml"))


def test_yaml_is_loaded_safely(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("name: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_raw(str(p))


def test_controller_keeps_its_model_of_friction_while_the_ground_changes():
    sc = resolve(deep_merge(BASE, {"terrain": {"friction": {"mu_long": 0.3}}}))
    assert sc.params.friction.mu_long == (0.6,) * 6  # the controller's model (5.78)
    assert sc.true_friction()[0] == (0.3,) * 6  # the ground
    from sil.scenario.adapters import plant_params

    assert plant_params(sc).friction.mu_long == (0.3,) * 6


def test_gains_reach_the_parameter_set():
    sc = resolve(deep_merge(BASE, {"controller": {"gains": {"Kp": 10.0, "Kv": [2.0, 3.0]}}}))
    assert sc.params.control.Kp == 10.0 and sc.params.control.Kv == (2.0, 3.0)


def test_shipped_yaml_has_no_unknown_top_level_sections():
    allowed = {"name", "description", "rover", "plant", "terrain", "trajectory", "controller", "disturbances",
               "sensing", "sim", "variants", "output", "rig"}
    for p in SCENARIOS:
        with open(p, encoding="utf-8") as fh:
            assert set(yaml.safe_load(fh)) <= allowed
