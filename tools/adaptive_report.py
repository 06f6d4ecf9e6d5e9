"""Tables of the adaptive-allocation results (docs/results.md) from run folders.

    python tools/adaptive_report.py RUN_DIR [RUN_DIR ...]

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


def row(d: str) -> str:
    s = json.load(open(os.path.join(d, "summary.json"), encoding="utf-8"))
    tr, tk, ad = s["traction"], s["tracking"], s.get("adaptive") or {}
    ev = tr["slip_events"]
    per = {}
    for e in ev:
        per[e["wheel"]] = per.get(e["wheel"], 0) + 1
    slip_t = sum(w["slip_time_s"] or 0.0 for w in tr["per_wheel"].values())
    fr = ad.get("friction") or {}
    af = ad.get("after_fault") or {}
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


HEAD = ("| run | first slip [s] | slip events | slip time [s] | peak util. | peak util. after learning | |e| max after settle [m] "
        "| |e| max / RMS after fault [m] | slips after fault (healthy) | detected (delay) | false alarms | friction / rank steps "
        "| null-space residual |\n|" + " --- |" * 13)

if __name__ == "__main__":
    print(HEAD)
    for d in sys.argv[1:]:
        print(row(d))
