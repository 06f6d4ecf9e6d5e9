"""Tables of the adaptive-allocation results (docs/results.md) from run folders.

    python tools/adaptive_report.py [--after T] RUN_DIR [RUN_DIR ...]

``--after T`` [s]: for a run without a fault, the "after fault" |e| max / RMS are taken from
T on (the fault-free reference of a fault at T).

One markdown row per run folder: time to first slip, slip events (per wheel), total slip
time, peak longitudinal utilisation |F|/(μ N) against the true μ (contact truth; over the run
and after learning), |e| max after settle, and for runs with a fault: |e| max / RMS after the
fault, slip events after it on healthy wheels, detection delay, false alarms, steps in which
the remaining wheels could not carry the demand (status friction / rank).
"""

from __future__ import annotations

import json
import os
import sys


def _f(x, fmt="{:.3g}"):
    return "–" if x is None else fmt.format(x)


def _error_after(d: str, t0: float) -> tuple[float, float]:
    import numpy as np

    from sil.data.tables import read_timeseries

    c = read_timeseries(d)
    t = np.asarray(c["t"], float)
    e = np.hypot(np.asarray(c["ctrl.e.x"], float), np.asarray(c["ctrl.e.y"], float))[t >= t0]
    return float(e.max()), float(np.sqrt(np.mean(e * e)))


def row(d: str, after: float | None = None) -> str:
    s = json.load(open(os.path.join(d, "summary.json"), encoding="utf-8"))
    tr, tk, ad = s["traction"], s["tracking"], s.get("adaptive") or {}
    ev = tr["slip_events"]
    per = {}
    for e in ev:
        per[e["wheel"]] = per.get(e["wheel"], 0) + 1
    slip_t = sum(w["slip_time_s"] or 0.0 for w in tr["per_wheel"].values())
    fr = ad.get("friction") or {}
    af = ad.get("after_fault") or {}
    if not af and after is not None:
        m, r = _error_after(d, after)
        af = {"output_error_max_m": m, "output_error_rms_m": r}
    dets = ad.get("detections")
    det = "–" if dets is None else (", ".join(f"{x['wheel']} {x['delay_s']:.2f} s" for x in dets) or "none")
    fa = "–" if ad.get("false_alarms") is None else str(len(ad["false_alarms"]))
    st = ad.get("status") or {}
    name = f"{s.get('scenario')}:{s.get('variant')}"
    return (f"| {name} | {_f(tr['first_slip_t_s'], '{:.2f}')} | {len(ev)} ({' '.join(f'{k}×{v}' for k, v in sorted(per.items())) or '–'}) "
            f"| {slip_t:.2f} | {_f(tr['utilization_peak'])} | {_f(fr.get('utilization_long_peak_after_learning'))} "
            f"| {_f(tk['output_error_max_after_settle_m'])} | {_f(af.get('output_error_max_m'))} / {_f(af.get('output_error_rms_m'))} "
            f"| {_f(af.get('slip_events_healthy_wheels'), '{}')} | {det} | {fa} | {st.get('friction_steps', '–')} / {st.get('rank_steps', '–')} "
            f"| {_f((s.get('distribution') or {}).get('nullspace_residual_max'))} |")


HEAD = ("| run | first slip [s] | slip events | slip time [s] | peak util. (long+lat, box) | peak long. util. after learning | \\|e\\| max after settle [m] "
        "| \\|e\\| max / RMS after fault [m] | slips after fault (healthy) | detected (delay) | false alarms | friction / rank steps "
        "| null-space residual |\n|" + " --- |" * 13)

if __name__ == "__main__":
    args = sys.argv[1:]
    after = None
    if args[:1] == ["--after"]:
        after, args = float(args[1]), args[2:]
    print(HEAD)
    for d in args:
        print(row(d, after))
