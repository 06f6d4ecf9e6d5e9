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


@pytest.mark.parametrize("name,variant,sets,blocks", CASES)
def test_fast_path_equals_reference(name, variant, sets, blocks):
    sc = load_scenario(os.path.join(ROOT, "scenarios", f"{name}.yaml"), variant=variant,
                       sets=["sim.duration_s=0.6", *sets])
    traj = adapters.build_trajectory(sc.spec, sc.params)
    ctrl = adapters.build_controller(sc, traj)
    plant = adapters.build_plant(sc)
    plant.reset(adapters.initial_qhat(sc, traj))
    k = sc.spec.sim.physics_per_control
    cap = 23  # chunks end mid-run: clear() and the rows after it are compared too
    fast, ref = Recorder(cap, sc), Recorder(cap, sc, reference=True)
    meas = plant.sensors()
    state = ctrl.initial_state(meas)
    hold = getattr(plant, "hold_truth", None)
    chunks = 0
    for i in range(sc.spec.sim.control_steps):
        state, out = ctrl.step(state, meas)
        tw, ts = np.asarray(out.tau_wheels, float), np.asarray(out.tau_steer, float)
        t = plant.t
        for _ in range(k):
            plant.step(tw, ts)
        truth = hold(k) if callable(hold) else plant.truth()
        for r in (fast, ref):
            r.append(meas, out, truth, tw, ts, t=t)
        if fast.full:
            _compare(fast, ref, f"{name}:{variant} chunk {chunks}")
            fast.clear()
            ref.clear()
            chunks += 1
        meas = plant.sensors()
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
