"""The ``adaptive`` block of summary.json: wheel faults, the detector, fault-tolerant
allocation and the friction estimates (rovertrac.adaptive; docs/outputs.md).

Read chunk by chunk from the run's columns (memory flat in the run's length)."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.wheels import WHEELS

__all__ = ["adaptive_summary", "COLUMNS"]

COLUMNS = ("t", "e_norm", *(f"ctrl.det_flag.{w}" for w in WHEELS), *(f"ctrl.mu_hat.{w}" for w in WHEELS),
           *(f"ctrl.mu_conf.{w}" for w in WHEELS), *(f"util.{w}.long" for w in WHEELS), *(f"mu.{w}.long" for w in WHEELS),
           "ctrl.ft_status", "ctrl.null_residual", *(f"truth.slip.{w}.long" for w in WHEELS))


def _chunks(cols: Mapping[str, np.ndarray], rows: int = 65536):
    """Chunks of the needed columns (a run folder's Parquet one row group at a time, or arrays)."""
    names = [k for k in COLUMNS if k in cols]
    path = getattr(cols, "path", None) if hasattr(cols, "num_rows") else None
    if path is not None:
        from sil.data.tables import _to_numpy, row_group_file

        pf = row_group_file(cols, path)
        for g in range(pf.num_row_groups):
            table = pf.read_row_group(g, columns=names, use_threads=False)
            yield {k: np.asarray(_to_numpy(table.column(k)), float) for k in names}
        return
    n = len(cols["t"]) if "t" in cols else 0
    for a in range(0, n, rows):
        yield {k: np.asarray(cols[k], float)[a:a + rows] for k in names}


def adaptive_summary(scenario: Any, cols: Mapping[str, np.ndarray], fault_events: Sequence[dict] | None,
                     slip_events: Sequence[dict]) -> dict[str, Any] | None:
    """The block (None for a run without faults, adaptive controller columns or friction estimates).

    * ``faults``: the plant's fault events (wheel, kind, from_s, value, t_start = the first hold under it);
    * ``detections``: per wheel the time the detector latched, ``delay_s`` after the fault's start
      on a faulty wheel; ``false_alarms``: latches on a wheel without a fault or before it;
    * ``after_fault``: |e| max and RMS from the first fault's start, slip events that start after it
      (all, and on healthy wheels only);
    * ``status``: control steps and first time of status ``rank`` / ``friction`` (the remaining
      wheels cannot track: rank of the reduced input map, or a tractive ratio above 1 with the
      friction the allocator used); ``null_residual_max``: max |Br2 W τa| of the adaptive steps;
    * ``friction``: final μ̂ and confidence per wheel, the true μ, and the peak longitudinal
      utilisation against the true μ (|F| / (μ N) of the contact truth, derived ``util.<W>.long``)
      over the run and after learning (after the end of the last wheel's first slip: its first
      slip event, or its first run of rows with |truth slip| above ``output.slip_threshold_mps``,
      pauses shorter than ``output.slip_min_duration_s`` included, if that ends later: a slip
      shorter than an event, which μ̂ may learn from, counts as learning); both leave out the rows before ``output.truth_filter_s`` (the truth ring
      filling after the drop).
    """
    has = set(cols)
    det = "ctrl.det_flag.FL" in has and getattr(scenario.spec.controller, "faults", None) == "detected"
    muh = "ctrl.mu_hat.FL" in has
    if not fault_events and not det and not muh and "ctrl.ft_status" not in has:
        return None
    faults = list(fault_events or [])
    t_fault = min((f["t_start"] for f in faults), default=None)
    # the end of each wheel's first slip event (learning), the last of those
    first_end: dict[str, float] = {}
    for ev in sorted(slip_events, key=lambda e: e["t_start_s"]):
        if ev.get("axis", "long") == "long" and ev["wheel"] not in first_end:
            first_end[ev["wheel"]] = float(ev["t_end_s"])
    # rows before the truth ring has filled (the first physics steps after the drop) are left out
    t0 = max(float(scenario.spec.output.truth_filter_s), 1.0 / scenario.spec.sim.control_rate_hz)
    # each wheel's first run of slipping rows (truth), whatever its length: one pass of the chunks
    thr = float(scenario.spec.output.slip_threshold_mps)
    gap = float(scenario.spec.output.slip_min_duration_s)  # a pause shorter than this does not end it
    run_end: dict[str, float] = {}
    lastslip: dict[str, float | None] = {w: None for w in WHEELS}  # last slipping row of the first run
    after: dict[str, float | None] = {w: None for w in WHEELS}  # the row after it
    for ch in _chunks(cols):
        t = ch["t"]
        for w in WHEELS:
            k = f"truth.slip.{w}.long"
            if k not in ch or w in run_end or not t.size:
                continue
            sl = (np.abs(ch[k]) > thr) & (t >= t0)
            for j in range(t.size):
                if sl[j]:
                    lastslip[w], after[w] = float(t[j]), None
                elif lastslip[w] is not None:
                    if after[w] is None:
                        after[w] = float(t[j])
                    if t[j] - lastslip[w] >= gap:
                        run_end[w] = after[w]
                        break
    for w in WHEELS:  # a first run still open at the end of the data
        if w not in run_end and lastslip[w] is not None:
            run_end[w] = after[w] if after[w] is not None else lastslip[w]
    for w, te in run_end.items():
        first_end[w] = max(first_end.get(w, 0.0), te)
    t_learn = max(max(first_end.values(), default=0.0), t0)
    det_t = {w: None for w in WHEELS}
    e_max = e_sq = None
    e_n = 0
    st_n = {1: 0, 2: 0}
    st_t: dict[int, float | None] = {1: None, 2: None}
    nres = None
    peak = {w: None for w in WHEELS}
    peak_after = {w: None for w in WHEELS}
    last: dict[str, float] = {}
    for ch in _chunks(cols):
        t = ch["t"]
        if not t.size:
            continue
        if det:
            for w in WHEELS:
                f = ch[f"ctrl.det_flag.{w}"]
                if det_t[w] is None and np.any(f > 0.5):
                    det_t[w] = float(t[np.argmax(f > 0.5)])
        if t_fault is not None and "e_norm" in ch:
            e = ch["e_norm"][t >= t_fault - 1e-9]
            e = e[np.isfinite(e)]
            if e.size:
                e_max = max(e_max or 0.0, float(e.max()))
                e_sq = (e_sq or 0.0) + float(e @ e)
                e_n += e.size
        if "ctrl.ft_status" in ch:
            s = ch["ctrl.ft_status"]
            for code in (1, 2):
                m = np.abs(s - code) < 0.5
                st_n[code] += int(m.sum())
                if st_t[code] is None and m.any():
                    st_t[code] = float(t[np.argmax(m)])
        if "ctrl.null_residual" in ch:
            r = ch["ctrl.null_residual"]
            r = r[np.isfinite(r)]
            if r.size:
                nres = max(nres or 0.0, float(r.max()))
        for w in WHEELS:
            k = f"util.{w}.long"
            if k in ch:
                u = ch[k]
                ok = np.isfinite(u) & (t >= t0)
                if ok.any():
                    peak[w] = max(peak[w] or 0.0, float(u[ok].max()))
                m = ok & (t > t_learn)
                if m.any():
                    peak_after[w] = max(peak_after[w] or 0.0, float(u[m].max()))
            for k in (f"ctrl.mu_hat.{w}", f"ctrl.mu_conf.{w}", f"mu.{w}.long"):
                if k in ch:
                    last[k] = float(ch[k][-1])
    out: dict[str, Any] = {"faults": faults}
    ctl = scenario.spec.controller
    out["controller"] = {"friction": ctl.friction, "faults": ctl.faults}
    if det:
        start = {f["wheel"]: f["t_start"] for f in faults}
        dets, false = [], []
        for w in WHEELS:
            if det_t[w] is None:
                continue
            if w in start and det_t[w] >= start[w] - 1e-9:
                dets.append({"wheel": w, "t_s": det_t[w], "delay_s": det_t[w] - start[w]})
            else:
                false.append({"wheel": w, "t_s": det_t[w]})
        out["detections"] = dets
        out["false_alarms"] = false
        out["missed"] = [w for w in start if det_t[w] is None]
    if t_fault is not None:
        after = [e for e in slip_events if e["t_start_s"] >= t_fault - 1e-9]
        faulty = {f["wheel"] for f in faults}
        out["after_fault"] = {"t_s": t_fault, "output_error_max_m": e_max,
                              "output_error_rms_m": math.sqrt(e_sq / e_n) if e_n else None,
                              "slip_events": len(after),
                              "slip_events_healthy_wheels": sum(1 for e in after if e["wheel"] not in faulty)}
    out["status"] = {"rank_steps": st_n[1], "rank_first_t_s": st_t[1], "friction_steps": st_n[2],
                     "friction_first_t_s": st_t[2]}
    out["null_residual_max"] = nres
    out["friction"] = {
        "mu_hat_final": {w: last.get(f"ctrl.mu_hat.{w}") for w in WHEELS} if muh else None,
        "mu_conf_final": {w: last.get(f"ctrl.mu_conf.{w}") for w in WHEELS} if muh else None,
        "mu_true": {w: last.get(f"mu.{w}.long") for w in WHEELS},
        "utilization_long_peak": max((v for v in peak.values() if v is not None), default=None),
        "utilization_long_peak_after_learning": max((v for v in peak_after.values() if v is not None), default=None),
        "learning_end_t_s": t_learn,
        "per_wheel_peak": peak,
    }
    return out
