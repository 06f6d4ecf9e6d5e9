"""Campaign planning that scales (issue 22, item 5; sil/campaign/spec.py ``plan``).

The first run of each variant is resolved in full; the others, when every varying key is a
``light_key`` (it reaches neither the rover set, nor the trajectory, nor the tracking law), are
checked by ``resolve_like``; any other key keeps the full resolve per run. These tests show that
an invalid override of every class is still refused before any run, in one line naming the run
and the key; that the light check plans exactly what the full one plans; and that a campaign
beyond ``MAX_RUNS`` is refused before anything is drawn.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from sil.campaign import spec as S
from sil.campaign.spec import MAX_RUNS, SweepError, parse_sweep, plan
from sil.scenario import light_key, parse_set
from sil.scenario import load as L

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAMP = os.path.join(ROOT, "scenarios", "accel-ramp.yaml")
ROUGH = os.path.join(ROOT, "scenarios", "rough-terrain.yaml")


def _spec(scenario: str = RAMP, **kw):
    return parse_sweep({"scenario": scenario, "variants": ["pinv"], "set": {"sim.duration_s": 1.0}, **kw})


def _count_full(monkeypatch) -> list[int]:
    calls = [0]
    real = S.resolve

    def counting(*a, **k):
        calls[0] += 1
        return real(*a, **k)

    monkeypatch.setattr(S, "resolve", counting)
    return calls


def test_number_overrides_spell_what_yaml_spells():
    """The short cut for numbers gives the text ``yaml.safe_dump`` gives and parses back to the
    same value and type."""
    rng = np.random.default_rng(0)
    floats = [float(x) for x in rng.uniform(-1e3, 1e3, 300)] + [float(x) for x in 10.0 ** rng.uniform(-300, 300, 300)]
    floats += [0.0, -0.0, 1e16, 1e-5, 5e-324, 1.7976931348623157e308, 123.0, -2.5e-7]
    ints = [int(x) for x in rng.integers(-2 ** 62, 2 ** 62, 300)] + [0, -1, 2 ** 64]
    for v in floats + ints:
        text = S._number_text(v)
        assert text == S._flow(v), v
        _, back = parse_set(f"a.b={text}")
        assert back == v and type(back) is type(v)
        if isinstance(v, float):
            assert math.copysign(1.0, back) == math.copysign(1.0, v)
    assert S._number_text(True) is None and S._number_text(float("nan")) is None and S._number_text("1") is None


def test_key_classes():
    for k in ("sim.seed", "terrain.friction.mu_long", "terrain.heightfield.cell_m", "sensing.noise.yaw_rad",
              "disturbances.rear_lateral.force_N", "output.settle_s", "plant", "controller.distribution"):
        assert light_key(k), k
    # the trajectory, its duration, the rover set, the law and anything unknown: the full resolve
    for k in ("trajectory.speed_segments.0.accel_mps2", "sim.duration_s", "sim.dt_s", "sim.control_rate_hz",
              "rover.inertia.mr", "controller.gains.kappa", "controller.tracking", "name", "terrain_x",
              "simulation.seed", "sim.seed_x"):
        assert not light_key(k), k


def test_light_check_plans_what_the_full_resolve_plans(monkeypatch):
    spec = _spec(random={"terrain.friction.mu_long": {"dist": "uniform", "low": 0.3, "high": 0.9},
                         "sensing.noise.yaw_rad": {"dist": "uniform", "low": 0.0, "high": 0.01}},
                 grid={"disturbances.rear_lateral.force_N": [0.0, 20.0]}, samples=6, variants=["pinv", "optimal"])
    calls = _count_full(monkeypatch)
    light = plan(spec, RAMP)
    assert calls[0] == 2  # one full resolve per variant, the other 22 runs checked against it
    monkeypatch.setattr(S, "light_key", lambda k: False)
    full = plan(spec, RAMP)
    assert calls[0] == 2 + 24
    assert light.runs.run_ids() == full.runs.run_ids()
    assert [r.seed for r in light.runs] == [r.seed for r in full.runs]
    for r in (light.runs[0], light.runs[7], light.runs[23]):  # the run table rebuilds each run as planned
        assert full.scenario(r).spec.sim.seed == r.seed
        assert S.run_id(full.scenario(r), light.version) == r.run_id


def test_a_key_outside_the_light_classes_is_resolved_in_full_for_every_run(monkeypatch):
    spec = _spec(grid={"sim.duration_s": [1.0, 1.5, 2.0]}, set={})
    calls = _count_full(monkeypatch)
    plan(spec, RAMP)
    assert calls[0] == 3
    # a fixed override under a varying key's path: the full resolve too (the order of applying them matters)
    spec = _spec(grid={"terrain.friction.mu_long": [0.5, 0.6]}, set={"terrain.friction": 0.4})
    with pytest.raises(SweepError, match=r"run 0 \(pinv\)"):
        plan(spec, RAMP)


@pytest.mark.parametrize("scenario, doc, head, key", [
    # schema, light key: a friction coefficient out of range at the third run
    (RAMP, {"grid": {"terrain.friction.mu_long": [0.5, 0.7, -1.0]}},
     "grid.terrain.friction.mu_long[2]: run 2 (pinv): ", "terrain.friction.mu_long: "),
    # schema, light key drawn: a negative seed
    (RAMP, {"grid": {"sim.seed": [1, 2, -3]}}, "grid.sim.seed[2]: run 2 (pinv): ", "sim.seed: "),
    # the twin's settings (preflight), light key: cells too fine for cylinder wheels
    (ROUGH, {"grid": {"terrain.heightfield.cell_m": [0.25, 0.2, 0.1]}},
     "grid.terrain.heightfield.cell_m[2]: run 2 (pinv): ", "terrain.heightfield.cell_m: 0.1 m cells"),
    # the plant checks, light key: friction patches on the ideal plant
    (RAMP, {"grid": {"plant": ["mujoco", "ideal"]}, "set": {"sim.duration_s": 1.0,
                                                            "terrain.patches": [{"x_m": [0, 1], "y_m": [0, 1], "mu_long": 0.3}]}},
     "set.terrain.patches: run 1 (pinv): ", "terrain.patches: the ideal plant has no contact friction"),
    # the trajectory (full resolve): a backward speed profile at the third run
    (RAMP, {"grid": {"trajectory.speed_segments.0.accel_mps2": [0.1, 0.2, -1.0]}},
     "grid.trajectory.speed_segments.0.accel_mps2[2]: run 2 (pinv): ", "trajectory.speed_segments[0]: the forward speed"),
    # the rover set / law gains (full resolve)
    (RAMP, {"set": {"sim.duration_s": 1.0, "controller.tracking": "ors"},
            "grid": {"controller.gains.kappa": [1.0, 2.0, -1.0]}},
     "grid.controller.gains.kappa[2]: run 2 (pinv): ", "controller.gains.kappa: must be"),
    # the duration (full resolve): longer than the trajectory grid allows
    (RAMP, {"set": {}, "grid": {"sim.duration_s": [1.0, 36_001.0]}}, "grid.sim.duration_s[1]: run 1 (pinv): ",
     "sim.duration_s: "),
])
def test_an_invalid_override_of_every_class_is_refused_before_any_run(scenario, doc, head, key, monkeypatch):
    """Refused at planning, in one line naming the sweep key, the run and the scenario key: the
    same line as the full resolve of every run gives."""
    kw = {"set": {"sim.duration_s": 1.0}, **doc}
    with pytest.raises(SweepError) as e:
        plan(_spec(scenario, **kw), scenario)
    msg = str(e.value)
    assert msg.startswith(head + key), msg
    assert "\n" not in msg
    monkeypatch.setattr(S, "light_key", lambda k: False)
    with pytest.raises(SweepError) as full:
        plan(_spec(scenario, **kw), scenario)
    assert str(full.value) == msg


def test_a_campaign_beyond_the_limit_is_refused_at_once():
    with pytest.raises(SweepError, match=r"^samples: 1 variant\(s\) x 1 grid point\(s\) x 100000000000 sample\(s\)"):
        plan(_spec(random={"sim.seed": {"dist": "integers", "low": 0, "high": 1 << 31}}, samples=100_000_000_000), RAMP)
    grid = {f"terrain.friction.mu_long": list(np.linspace(0.3, 0.9, 1000)), "sim.seed": list(range(1001))}
    with pytest.raises(SweepError, match=r"^grid: .* = 1001000 runs; at most 1000000"):
        plan(_spec(grid={k: [float(x) for x in v] if k != "sim.seed" else v for k, v in grid.items()}), RAMP)
    with pytest.raises(SweepError, match=r"^runs: 2 variant\(s\) x 1000 grid point\(s\) x 501 sample\(s\)"):
        plan(_spec(variants=["pinv", "optimal"], grid={"sim.seed": list(range(1000))}, samples=501,
                   random={"sensing.noise.yaw_rad": {"dist": "uniform", "low": 0.0, "high": 0.01}}), RAMP)
    assert S.count_runs(_spec(grid={"sim.seed": list(range(1000))}, samples=1000), 1) == MAX_RUNS  # the limit itself


def test_the_run_table_holds_ids_not_scenarios():
    spec = _spec(random={"terrain.friction.mu_long": {"dist": "uniform", "low": 0.3, "high": 0.9}}, samples=5)
    pl = plan(spec, RAMP)
    assert isinstance(pl.runs, S.RunTable) and not hasattr(pl.runs[0], "scenario")
    assert [r.index for r in pl.runs] == list(range(5)) and pl.runs[-1].index == 4 and len(pl.runs[1:3]) == 2
    assert pl.runs[3].axes["terrain.friction.mu_long"] == S.draw(spec, 3)["terrain.friction.mu_long"]


def test_sweep_json_is_written_run_by_run_and_reads_as_the_whole_document(tmp_path):
    # write_campaign streams the run table from the plan's RunTable (memory flat in the number of
    # runs); the file is byte for byte what one json.dumps of the whole document gives
    import json

    from sil.campaign.sweep import write_campaign
    from sil.data.tables import dump_json, dump_json_streamed

    spec = _spec(random={"terrain.friction.mu_long": {"dist": "uniform", "low": 0.3, "high": 0.9}}, samples=4)
    pl = plan(spec, RAMP)
    write_campaign(pl, str(tmp_path / "c"), "k.yaml")
    doc = {"name": pl.name, "sweep_file": "k.yaml", "scenario": pl.scenario_path, "version": pl.version,
           "sweep": pl.spec.model_dump(mode="json"), "axes": pl.spec.axes,
           "runs": [{"index": r.index, "run_id": r.run_id, "variant": r.variant, "point": r.point,
                     "grid_point": r.grid_point, "sample": r.sample, "axes": r.axes, "sets": list(r.sets)}
                    for r in pl.runs]}
    dump_json(str(tmp_path / "whole.json"), doc)
    streamed = (tmp_path / "c" / "sweep.json").read_bytes()
    assert streamed == (tmp_path / "whole.json").read_bytes()
    assert json.loads(streamed)["runs"][3]["index"] == 3
    for items in ([], [{"x": math.nan, "é": [1, {"b": 2.5}]}], [1, "two", None, [], {}]):
        obj = {"z": 1, "a": {"k": [1, 2]}, "m": "text"}
        dump_json(str(tmp_path / "w.json"), {**obj, "list": items})
        dump_json_streamed(str(tmp_path / "s.json"), obj, "list", iter(items))
        assert (tmp_path / "s.json").read_bytes() == (tmp_path / "w.json").read_bytes(), items
