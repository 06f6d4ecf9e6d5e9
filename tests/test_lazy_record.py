"""rovertrac.record_layout.LazyRecord: a record whose buffer entries are views made when read
behaves, for every read and every change, as the dict with all of them made at once."""

from __future__ import annotations

import copy
import json
import pickle

import numpy as np
import pytest

from rovertrac.record_layout import LazyRecord, RecordLayout

LAYOUT = RecordLayout((("a", ("x", "y")), ("w", tuple("0123456789ab")), ("c", ("",))))
ORDER = ("head", "a", "mid", "w", "c", "tail")


def _make():
    buf = np.arange(LAYOUT.size, dtype=float) * 1.5
    buf.setflags(write=False)
    eager = {"head": "h", "mid": 3.0, "tail": [1, 2]}
    rec = LazyRecord.of(eager, buf, LAYOUT.lazy_spec({"w": (6, 2)}), ORDER)
    ref = {"head": "h", "a": buf[0:2], "mid": 3.0, "w": buf[2:14].reshape(6, 2), "c": buf[14:15], "tail": [1, 2]}
    return rec, ref, buf


def _same(rec, ref):
    assert list(rec) == list(ref) and list(rec.keys()) == list(ref.keys()) and len(rec) == len(ref)
    for (k, v), (k2, v2) in zip(rec.items(), ref.items()):
        assert k == k2
        if isinstance(v2, np.ndarray):
            assert type(v) is np.ndarray and v.shape == v2.shape and np.array_equal(v, v2)
        else:
            assert v == v2


@pytest.mark.parametrize("seed", range(8))
def test_any_order_of_reads_gives_the_eager_dict(seed):
    rec, ref, buf = _make()
    rng = np.random.default_rng(seed)
    for k in rng.permutation(ORDER)[: rng.integers(0, len(ORDER) + 1)]:
        v = rec[str(k)]
        assert v is rec[str(k)]  # the same view when read again
    assert len(rec) == len(ref) and all(k in rec for k in ORDER) and "nope" not in rec
    _same(rec, ref)


def test_a_view_is_made_only_when_read_and_is_read_only_on_the_buffer():
    rec, _, buf = _make()
    assert dict.__len__(rec) == 3  # the eager entries only
    w = rec["w"]
    assert dict.__len__(rec) == 4 and w.shape == (6, 2) and w.base is buf and not w.flags.writeable
    assert rec.get("a").base is buf and rec.get("nope", 7) == 7
    with pytest.raises(KeyError):
        rec["nope"]
    assert rec["a"].tolist() == [0.0, 1.5]
    assert rec.buffer is buf
    list(rec.items())  # a read of every entry changes nothing
    assert rec.buffer is buf
    rec["mid"] = 4.0  # a change: an entry may now be another array
    assert rec.buffer is None and rec["w"] is w


@pytest.mark.parametrize("change", ["set", "set_existing", "del", "pop", "update", "setdefault", "ior", "clear",
                                    "popitem"])
def test_a_change_makes_every_view_first_in_order(change):
    rec, ref, _ = _make()
    rec["c"]  # one view read before
    for r in (rec, ref):
        if change == "set":
            r["new"] = 1
        elif change == "set_existing":
            r["a"] = 9
        elif change == "del":
            del r["w"]
        elif change == "pop":
            assert r.pop("mid") == 3.0
        elif change == "update":
            r.update({"new": 2}, x=3)
        elif change == "setdefault":
            r.setdefault("new", 4)
        elif change == "ior":
            r |= {"new": 5}
        elif change == "clear":
            r.clear()
        elif change == "popitem":
            assert r.popitem()[0] == "tail"
    _same(rec, ref)
    if change == "del":  # gone for good: no view comes back
        assert "w" not in rec and rec.get("w") is None


def test_copies_pickles_json_and_comparisons_see_every_entry():
    rec, ref, _ = _make()
    for other in (dict(rec), {**rec}, rec.copy(), pickle.loads(pickle.dumps(rec)), copy.deepcopy(rec),
                  copy.copy(rec)):
        assert type(other) is dict
        _same(other, ref)
    rec2, _, _ = _make()
    small = {"a": 1}
    assert json.loads(json.dumps(LazyRecord.of({"s": 1}, np.zeros(0), {}, ("s",)))) == {"s": 1}
    r3 = LazyRecord.of({"s": 1}, np.zeros(3), RecordLayout((("v", ("x", "y", "z")),)).lazy_spec(), ("s", "v"))
    assert json.loads(json.dumps(r3, default=lambda a: a.tolist())) == {"s": 1, "v": [0.0, 0.0, 0.0]}
    assert (rec != small) and (small != rec) and not (rec == small)
    plain = {"s": 1, "v": np.zeros(3)}
    r4 = LazyRecord.of({"s": 1}, np.zeros(3), RecordLayout((("v", ("x", "y", "z")),)).lazy_spec(), ("s", "v"))
    assert list(r4.keys()) == list(plain.keys())
    assert repr(rec2).startswith("{'head': 'h', 'a': array([0. , 1.5])")
    assert list(reversed(rec2)) == list(reversed(ORDER))
    assert (rec2 | {"z": 0})["z"] == 0 and list({"z": 0} | rec2)[0] == "z"
    with pytest.raises(TypeError):
        hash(rec2)


def test_the_controller_record_reads_as_before_and_makes_the_views_it_is_asked_for():
    """A controller step's Record (C core and Python reference): its keys in the layout's order
    around the eager entries, the traction record's too; the output's torques are the record's views."""
    from rovertrac.controller import Controller, ControllerConfig
    from rovertrac.params import builtin
    from rovertrac.trajectory import build_trajectory, thesis_qhat0
    from sil.plants.ideal import IdealPlant

    p = builtin("thesis-ch5")
    traj = build_trajectory(p, [{"kind": "const_accel", "duration_s": 2.0, "accel_mps2": 0.3}], [], t_end_s=2.0,
                            qhat0=thesis_qhat0(p), dt_s=0.01)
    plant = IdealPlant(p, dt=1e-3, n_inputs=7, qhat0=thesis_qhat0(p).copy(), eta0=np.array([0.5, 0.0]))
    m = plant.sensors()
    for compiled in (True, False):
        ctrl = Controller(p, ControllerConfig(tracking="ors", distribution="optimal", observer=True, n_inputs=7,
                                              compiled=compiled), traj)
        _, out = ctrl.step(ctrl.initial_state(m), m)
        rec = out.record
        assert isinstance(rec, LazyRecord) and out.tau_wheels is rec["tau_wheels"]
        assert dict.__len__(rec) == 5  # traction, t, saturated and the two torques the plant needs
        assert list(rec) == ["traction", "t", *ctrl.record_layout.names, "saturated"]
        tr = rec["traction"]
        assert isinstance(tr, LazyRecord) and tr["lambda_wheels"].shape == (6, 2)
        assert list(tr)[:8] == ["tau7", "tau_par7", "tau_null", "tau_a", "tau_wheels", "tau_steer_p", "lambda_hat",
                                "lambda_wheels"]
        assert np.array_equal(rec["tau"], tr["tau7"]) and rec["q"].base is rec["tau"].base


def test_the_c_cores_state_and_output_constructors_give_the_dataclasses_own():
    """ControllerState._of and ControlOutput._of (the C core's per-step constructors) build the
    same frozen objects as their __init__: same type, same fields, still frozen."""
    import dataclasses

    from rovertrac.control_law import LawState
    from rovertrac.controller import ControllerState, ControlOutput

    law, tw, ts = LawState((1.0, 2.0), (3.0, 4.0)), np.arange(6.0), np.zeros(2)
    a, b = ControllerState._of(law, "tr", 7), ControllerState(law=law, traction="tr", k=7)
    assert type(a) is ControllerState and a == b and vars(a) == vars(b)
    o, p = ControlOutput._of(tw, ts, {"x": 1}), ControlOutput(tau_wheels=tw, tau_steer=ts, record={"x": 1})
    assert type(o) is ControlOutput and list(vars(o)) == list(vars(p))
    assert all(vars(o)[k] is vars(p)[k] or vars(o)[k] == vars(p)[k] for k in vars(p))
    for obj, name in ((a, "k"), (o, "record")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, None)
