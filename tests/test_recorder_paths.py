"""The Recorder's fast path against its reference, entry by entry, on several scenarios.

The fast path (sil.data.recorder.Recorder) fills the loop's part of a row (sil.data.recorder.ROW) with one
assignment and the fields of the declared record layouts (the controller's Record and the traction
hook's record, rovertrac.record_layout.RecordLayout) with one assignment of each step's layout
buffer. The reference (``reference=True``) stores every entry on its own, the Record through
sil.scenario.adapters.record_groups. Both get the same steps of a real closed loop; every column of every
chunk (derived ones included) must be bitwise the same, NaN where NaN, text equal.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from rovertrac.controller import record_layout as controller_record_layout

from sil.scenario import adapters
from sil.data.recorder import RECORD_LAYOUTS, ROW, Recorder
from sil.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CASES = [  # (scenario, variant, extra settings, layout blocks the fast path must use)
    ("thesis-ch5-case1", "pinv", [], 2),  # twin, 7 inputs, pseudo-inverse distribution
    ("thesis-ch5-case1", "optimal", [], 2),  # twin, 7 inputs, optimal allocation
    ("thesis-ch6-observer", "observer", [], 2),  # twin, optimal + observer
    ("thesis-ch4-figure8", "ors", [], 1),  # ideal plant, 8 inputs (Ch. 4): no traction hook
    ("thesis-ch4-figure8-twin", "opid", [], 1),  # twin, 8 inputs
]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype == object or b.dtype == object:
        return a.dtype == b.dtype and a.tolist() == b.tolist()
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True) \
        and np.array_equal(np.signbit(a), np.signbit(b))


def _compare(fast: Recorder, ref: Recorder, where: str) -> None:
    a, b = fast.columns(), ref.columns()
    assert list(a) == list(b), f"{where}: columns differ: {sorted(set(a) ^ set(b))}"
    for k in a:
        assert _same(a[k], b[k]), f"{where}: column {k} differs"


def _closed_loop(name: str, variant: str, sets=()):
    """(scenario, steps): a 0.6 s closed loop of a shipped scenario, each step
    (k, meas, out, truth, tau_wheels, tau_steer, t) with the measurement the controller saw."""
    sc = load_scenario(os.path.join(ROOT, "scenarios", f"{name}.yaml"), variant=variant,
                       sets=["sim.duration_s=0.6", *sets])
    traj = adapters.build_trajectory(sc.spec, sc.params)
    ctrl = adapters.build_controller(sc, traj)
    plant = adapters.build_plant(sc)
    plant.reset(adapters.initial_qhat(sc, traj))
    k_phys = sc.spec.sim.physics_per_control
    hold = getattr(plant, "hold_truth", None)

    def steps():
        meas = plant.sensors()
        state = ctrl.initial_state(meas)
        for k in range(sc.spec.sim.control_steps):
            state, out = ctrl.step(state, meas)
            tw, ts = np.asarray(out.tau_wheels, float), np.asarray(out.tau_steer, float)
            t = plant.t
            for _ in range(k_phys):
                plant.step(tw, ts)
            truth = hold(k_phys) if callable(hold) else plant.truth()
            yield k, meas, out, truth, tw, ts, t
            meas = plant.sensors()

    return sc, steps()


@pytest.mark.parametrize("name,variant,sets,blocks", CASES)
def test_fast_path_equals_reference(name, variant, sets, blocks):
    sc, steps = _closed_loop(name, variant, sets)
    cap = 23  # chunks end mid-run: clear() and the rows after it are compared too
    fast, ref = Recorder(cap, sc), Recorder(cap, sc, reference=True)
    chunks = 0
    for _, meas, out, truth, tw, ts, t in steps:
        for r in (fast, ref):
            r.append(meas, out, truth, tw, ts, t=t)
        if fast.full:
            _compare(fast, ref, f"{name}:{variant} chunk {chunks}")
            fast.clear()
            ref.clear()
            chunks += 1
    _compare(fast, ref, f"{name}:{variant} last chunk")
    assert chunks >= 2
    # the fast path did use the declared layouts (one block per layout in the Record)
    assert len(fast._blocks) == blocks
    assert not ref._blocks


def test_row_and_layout_widths_name_every_column():
    """ROW gives each column group its width from its labels; the layouts the recorder knows
    cover every numeric field of the controller's Record without overlap."""
    assert ROW.size == sum(len(lab) for _, lab in ROW.fields)
    assert ROW.names[0] == "t" and len(set(ROW.names)) == len(ROW.names)
    for _, layouts in RECORD_LAYOUTS:
        for lay in layouts:
            starts = sorted((sl.start, sl.stop) for sl in lay.slices.values())
            assert starts[0][0] == 0 and starts[-1][1] == lay.size
            assert all(a[1] == b[0] for a, b in zip(starts, starts[1:]))  # contiguous, no overlap


def _check_last_reference(rec: Recorder, max_error_m: float) -> str:
    """Recorder.check_last as it was written before its shortcuts (issue 22): every value looked at."""
    import math
    i = rec.n - 1
    f = rec._num["truth.force"][i].tolist()
    del f[2::3]
    if not (all(map(math.isfinite, f)) and all(map(math.isfinite, rec._num["truth.base"][i].tolist()))):
        return "non-finite plant state or contact force"
    e = rec._num.get("ctrl.e")
    if e is not None:
        en = float(np.hypot(e[i, 0], e[i, 1])) if e.shape[1] >= 2 else float(abs(e[i, 0]))
        if not math.isfinite(en):
            return "non-finite output error"
        if en > max_error_m:
            return f"output error {en:.3g} m exceeds sim.max_error_m = {max_error_m:g} m"
    return ""


def _perturbed(k: int, out, truth):
    """Steps whose Record or truth does not fit the compiled layout (the one-concatenation
    step of the fast path must fall back to entry by entry and still equal the reference): among
    them the controller's LazyRecord changed in place (its buffer no longer its entries'), between
    steps that pass it as it is; and from step 30 on a Record without one entry (a new plan,
    compiled mid-chunk)."""
    import dataclasses
    import types
    rec = out.record
    if not isinstance(rec, dict) or not isinstance(rec.get("traction"), dict):
        if k % 10 == 3:
            truth = dataclasses.replace(truth, in_contact=[bool(x) for x in truth.in_contact])
        return out, truth
    if k < 30 and k % 10 in (0, 2, 4, 6, 8):  # the controller's own Record (a LazyRecord, read as it is)
        return out, truth
    if k < 30 and k % 10 in (5, 9):  # a LazyRecord changed in place: an entry that is no view of its buffer
        part = rec if k % 10 == 5 else rec["traction"]
        key = "e" if k % 10 == 5 else "tau7"  # an entry after the first, the first
        part[key] = np.asarray(part[key]) + 1.0
        return out, truth
    rec = dict(rec)
    tr = rec["traction"] = dict(rec["traction"])
    if k >= 30:
        del tr["g_body"]
    elif k % 10 == 1:
        tr["g_body"] = np.array([1.0, 2.0])  # another width than compiled
    if k % 10 == 3:
        tr["n_sigma"] = [float(x) for x in np.ravel(tr["n_sigma"])]  # a list, not an array
        if isinstance(tr.get("decision"), dict):  # wheel names that are not all text
            tr["decision"] = dict(tr["decision"], killed=["FL", 3, None])
    elif k % 10 == 7:
        tr["varpi_hat"] = None  # a scalar that is no number
        truth = dataclasses.replace(truth, in_contact=[bool(x) for x in truth.in_contact])
    return types.SimpleNamespace(record=rec), truth


def _non_finite(k: int, out, truth):
    """The step with a non-finite contact force and, for odd k, a NaN output error y: a new
    Truth and, for the controller's LazyRecord, a new one on a copy of its buffer."""
    import dataclasses
    import types
    from rovertrac.record_layout import LazyRecord
    f = np.array(truth.force_wheel, dtype=float)
    f.flat[3 * (k % 6)] = (np.nan, np.inf, -np.inf)[k % 3]
    truth = dataclasses.replace(truth, force_wheel=f)
    rec = out.record
    if k % 2 and isinstance(rec, LazyRecord) and rec.buffer is not None:
        layout = controller_record_layout(7 if rec.buffer.size == controller_record_layout(7).size else 8)
        buf = rec.buffer.copy()
        buf[layout.slices["e"].start + 1] = np.nan
        buf.setflags(write=False)
        lazy = layout.lazy_spec()
        order = tuple(rec)
        rec = LazyRecord.of({key: rec[key] for key in order if key not in lazy}, buf, lazy, order)
        out = types.SimpleNamespace(record=rec)
    return out, truth


@pytest.mark.parametrize("name,variant", [("thesis-ch5-case1", "optimal"), ("thesis-ch4-figure8", "ors")])
def test_chunk_fallback_and_check_last_equal_reference(name, variant):
    """The chunk the loop hands to the writer (Recorder.take, its columns built later) equals the
    reference's columns; steps that do not fit the compiled layout (a Record entry of another
    width, a list for an array, a field that is no view of its layout buffer, a list of contact
    flags) are stored as the reference stores them; check_last gives the reference's answer at
    every step, for limits below, at and above the error, and with non-finite values injected."""
    sc, steps = _closed_loop(name, variant)
    cap = 17
    fast, ref = Recorder(cap, sc), Recorder(cap, sc, reference=True)
    chunks = wide_steps = 0
    for k, meas, out, truth, tw, ts, t in steps:
        out_k, truth_k = _perturbed(k, out, truth)
        if k % 13 == 7:  # a non-finite contact force and output error in the step itself
            out_k, truth_k = _non_finite(k, out_k, truth_k)
        wide_steps += fast._wide is not None and (k >= 30 or k % 10 not in (1, 3, 5, 7, 9))
        for r in (fast, ref):
            r.append(meas, out_k, truth_k, tw, ts, t=t)
        if k % 13 == 11:  # non-finite truth and output error written into the row check_last reads
            for r in (fast, ref):
                r._num["truth.force"][r.n - 1, 3 * (k % 6)] = (np.nan, np.inf, -np.inf)[k % 3]
                if "ctrl.e" in r._num and k % 2:
                    r._num["ctrl.e"][r.n - 1, 1] = np.nan
        e = fast._num.get("ctrl.e")
        en = float(np.hypot(*e[fast.n - 1, :2])) if e is not None and e.shape[1] >= 2 else 0.0
        for lim in (0.0, 0.5 * en, en, 1.0101 * en, 2.0 * en, 1e9, float("nan")):
            assert fast.check_last(lim) == _check_last_reference(ref, lim), (k, lim)
        if fast.full:
            a, b = fast.take().columns(), ref.columns(derived=False)
            assert list(a) == list(b)
            for c in a:
                assert _same(a[c], b[c]), f"{name}:{variant} chunk {chunks}: column {c} differs"
            _compare(fast, ref, f"{name}:{variant} chunk {chunks}")
            fast.clear()
            ref.clear()
            chunks += 1
    _compare(fast, ref, f"{name}:{variant} last chunk")
    assert chunks >= 2
    assert wide_steps > 10  # the one-concatenation step was taken where the step fits
    assert fast._wide_paths and all(len(p) == 3 for p in fast._wide_paths)


def test_take_clear_restore_gives_the_rows_back():
    """A chunk taken and the recorder cleared, then the hand-over failing: restore() puts the
    rows back, column by column as they were (the loop writes them at the close)."""
    sc = load_scenario(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml"), variant="optimal",
                       sets=["sim.duration_s=0.2"])
    traj = adapters.build_trajectory(sc.spec, sc.params)
    ctrl = adapters.build_controller(sc, traj)
    plant = adapters.build_plant(sc)
    plant.reset(adapters.initial_qhat(sc, traj))
    k = sc.spec.sim.physics_per_control
    rec = Recorder(40, sc)
    meas = plant.sensors()
    state = ctrl.initial_state(meas)
    for _ in range(11):
        state, out = ctrl.step(state, meas)
        tw, ts = np.asarray(out.tau_wheels, float), np.asarray(out.tau_steer, float)
        t = plant.t
        for _ in range(k):
            plant.step(tw, ts)
        rec.append(meas, out, plant.hold_truth(k), tw, ts, t=t)
        rec.append_visual(*plant.visual_poses())
        meas = plant.sensors()
    before = rec.columns(derived=False)
    chunk = rec.take()
    rec.clear()
    assert rec.n == 0
    rec.restore(chunk)
    after = rec.columns(derived=False)
    assert list(after) == list(before) and rec.n == 11
    for c in before:
        assert _same(after[c], before[c]), c


def test_failed_hand_over_keeps_its_rows(tmp_path, monkeypatch):
    """A hand-over to the writer that raises (the writer thread's error) leaves the chunk's rows
    in the recorder (Recorder.restore): the close writes them, the time series has no gap."""
    import pyarrow.parquet as pq

    from sil.run import loop, outputs

    calls = []
    real = outputs.RunWriter.write

    def write(self, cols, **kw):
        calls.append(kw.get("last", False))
        if len(calls) == 2:
            raise RuntimeError("the writer failed")
        return real(self, cols, **kw)

    monkeypatch.setattr(outputs.RunWriter, "write", write)
    sc = load_scenario(os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml"), variant="optimal",
                       sets=["sim.duration_s=0.6"])
    with pytest.raises(RuntimeError, match="the writer failed"):
        loop.run(sc, str(tmp_path / "run"), recording=False, progress=False, flush_s=0.2)
    assert calls == [False, False, True]
    t = pq.read_table(str(tmp_path / "run" / "timeseries.parquet"), columns=["t"]).column("t").to_numpy()
    dt = 1.0 / sc.spec.sim.control_rate_hz
    assert len(t) == 2 * round(0.2 / dt)  # the first chunk and the one whose hand-over failed
    assert np.allclose(np.diff(t), dt)
