"""Tables of the adaptive-allocation results (docs/results.md) from run folders.

    python tools/adaptive_report.py [--after T] RUN_DIR [RUN_DIR ...]
    python tools/adaptive_report.py --campaign SWEEP_DIR [--after T] [--figure OUT.png [--ref E]]

``--campaign``: one row per run of a campaign folder (``rovertrac sweep``), labelled by its
grid point (a fault: wheel and kind; a friction list: the port wheels' μ) and variant.
``--after T`` [s]: also the peak longitudinal utilisation of every run after T (one window for
all variants, e.g. the end of the estimated run's learning). ``--figure``: the campaign's figure: for faults, \\|e\\| max after the fault per wheel and kind,
tolerant against ignored (``--ref E``: lines at the fault-free E [m] and 2 E); for split friction, the peak longitudinal utilisation after learning
and the slip events against the port wheels' μ, one line per variant.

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

def _label(axes: dict) -> str:
    out = []
    for k, v in axes.items():
        if k == "disturbances.faults":
            out.append(", ".join(f"{f['wheel']} {f['kind']}" + (f" {f['value']:g} N m" if f.get("value") else "") for f in v))
        elif k == "terrain.friction.mu_long":
            out.append(f"port μ {v[0]:g}")
        else:
            out.append(f"{k}={v}")
    return "; ".join(out)


CAMPAIGN_HEAD = ("| grid point | variant | status | first slip [s] | slip events | slip time [s] | peak long. util. after learning / after T "
                 "| \\|e\\| max after settle [m] | \\|e\\| max after fault [m] | slips after fault (healthy) | null-space residual |\n|"
                 + " --- |" * 11)


def _cell(s: dict | None) -> str:
    """|e| max after the fault, slips after it on healthy wheels (all), status: one pivot cell."""
    if s is None:
        return "not run"
    af = (s.get("adaptive") or {}).get("after_fault") or {}
    out = f"{_f(af.get('output_error_max_m'))} m, {_f(af.get('slip_events_healthy_wheels'), '{}')} ({_f(af.get('slip_events'), '{}')})"
    if s.get("status") != "ok":
        t = str(s.get("reason", ""))[2:].split(" s")[0] if str(s.get("reason", "")).startswith("t=") else "?"
        out += f", **{s['status']} at {float(t):.2f} s**" if t != "?" else f", **{s['status']}**"
    return out


def fault_pivot(d: str) -> str:
    """wheel × kind rows, one column per variant: |e| max after the fault, slip events after it
    on the healthy wheels (all wheels)."""
    runs = _campaign_runs(d)
    variants = list(dict.fromkeys(r["variant"] for r, _ in runs))
    head = ("| fault from 30 s | " + " | ".join(f"{v}: \\|e\\| max after, slips healthy (all)" for v in variants)
            + " |\n|" + " --- |" * (1 + len(variants)))
    rows, seen = [head], []
    for r, _ in runs:
        lab = _label(r["axes"])
        if lab in seen:
            continue
        seen.append(lab)
        cells = [_cell(next((s for q, s in runs if _label(q["axes"]) == lab and q["variant"] == v), None)) for v in variants]
        rows.append(f"| {lab} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _peak_after(d: str, t0: float | None) -> float | None:
    """The largest |F| / (μ N) (contact truth, ``util.<W>.long``) of a run after ``t0`` [s]."""
    if t0 is None:
        return None
    import numpy as np

    from sil.data.tables import read_timeseries

    c = read_timeseries(d)
    t = np.asarray(c["t"], float)
    u = [np.asarray(c[k], float)[t > t0] for k in c if k.startswith("util.") and k.endswith(".long")]
    u = np.concatenate(u) if u else np.zeros(0)
    u = u[np.isfinite(u)]
    return float(u.max()) if u.size else None


def campaign(d: str, after: float | None = None) -> str:
    sw = json.load(open(os.path.join(d, "sweep.json"), encoding="utf-8"))
    if next(iter(sw["runs"][0]["axes"])) == "disturbances.faults":
        return fault_pivot(d)
    rows = [CAMPAIGN_HEAD]
    for r in sw["runs"]:
        f = os.path.join(d, "runs", r["run_id"], "summary.json")
        if not os.path.exists(f):
            rows.append(f"| {_label(r['axes'])} | {r['variant']} | not run |" + " |" * 8)
            continue
        s = json.load(open(f, encoding="utf-8"))
        tr, tk, ad = s["traction"], s["tracking"], s.get("adaptive") or {}
        slip_t = sum(w["slip_time_s"] or 0.0 for w in tr["per_wheel"].values())
        fr, af = ad.get("friction") or {}, ad.get("after_fault") or {}
        st = s.get("status", "ok")
        if st != "ok" and str(s.get("reason", "")).startswith("t="):
            st = f"{st} at {s['reason'][2:].split(' s')[0]} s"
        pa = _peak_after(os.path.dirname(f), after)
        rows.append(f"| {_label(r['axes'])} | {r['variant']} | {st} | {_f(tr['first_slip_t_s'], '{:.2f}')} | {len(tr['slip_events'])} "
                    f"| {slip_t:.2f} | {_f(fr.get('utilization_long_peak_after_learning'))} / {_f(pa)} | {_f(tk['output_error_max_after_settle_m'])} "
                    f"| {_f(af.get('output_error_max_m'))} | {_f(af.get('slip_events_healthy_wheels'), '{}')} "
                    f"| {_f((s.get('distribution') or {}).get('nullspace_residual_max'))} |")
    return "\n".join(rows)


def _campaign_runs(d: str) -> list[tuple[dict, dict | None]]:
    sw = json.load(open(os.path.join(d, "sweep.json"), encoding="utf-8"))
    out = []
    for r in sw["runs"]:
        f = os.path.join(d, "runs", r["run_id"], "summary.json")
        out.append((r, json.load(open(f, encoding="utf-8")) if os.path.exists(f) else None))
    return out


def campaign_figure(d: str, path: str, ref: float | None = None, after: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    runs = _campaign_runs(d)
    axis = next(iter(runs[0][0]["axes"]))
    if axis == "disturbances.faults":
        kinds = ("dead", "locked", "torque_limit")
        wheels = ("FL", "FR", "CL", "CR", "RL", "RR")
        fig, axs = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
        for ax, kind in zip(axs, kinds):
            for k, (var, col) in enumerate((("tolerant", "tab:green"), ("ignored", "tab:red"))):
                ys, hatch = [], []
                for w in wheels:
                    s = next((s for r, s in runs if r["variant"] == var and r["axes"][axis][0]["wheel"] == w
                              and r["axes"][axis][0]["kind"] == kind), None)
                    y = ((s or {}).get("adaptive") or {}).get("after_fault", {}).get("output_error_max_m")
                    ys.append(y if y is not None else float("nan"))
                    hatch.append(s is not None and s.get("status") != "ok")
                xs = [i + (k - 0.5) * 0.38 for i in range(6)]
                bars = ax.bar(xs, ys, 0.38, color=col, label=var)
                for b, h in zip(bars, hatch):
                    if h:
                        b.set_hatch("//")
                        b.set_edgecolor("black")
            if ref is not None:
                ax.axhline(ref, color="k", lw=0.8, label="fault-free")
                ax.axhline(2 * ref, color="k", lw=0.8, ls="--", label="2 × fault-free")
            ax.set_xticks(range(6), wheels)
            ax.set_yscale("log")
            ax.set_title(f"{kind} from 30 s")
            ax.grid(True, axis="y", alpha=0.3)
        axs[0].set_ylabel("|e| max after the fault [m]")
        axs[0].legend(title="hatched: diverged", fontsize=8)
    else:
        fig, axs = plt.subplots(1, 2, figsize=(11, 3.8))
        variants = list(dict.fromkeys(r["variant"] for r, _ in runs))
        for var in variants:
            pts = sorted((r["axes"][axis][0], s) for r, s in runs if r["variant"] == var and s is not None)
            mu = [p for p, _ in pts]
            if after is not None:  # one window for every variant
                ids = {json.dumps(r["axes"][axis][0]): r["run_id"] for r, _ in runs if r["variant"] == var}
                pk = [_peak_after(os.path.join(d, "runs", ids[json.dumps(p)]), after) for p in mu]
            else:
                pk = [((s.get("adaptive") or {}).get("friction") or {}).get("utilization_long_peak_after_learning") for _, s in pts]
            ev = [len(s["traction"]["slip_events"]) for _, s in pts]
            ls = "--" if var.startswith("minimax") else "-"
            axs[0].plot(mu, [float("nan") if v is None else v for v in pk], ls, marker="o", label=var)
            axs[1].plot(mu, ev, ls, marker="o", label=var)
        axs[0].set_ylabel("peak |F|/(μ N) (true μ), " + (f"t > {after:g} s" if after is not None else "after learning"))
        axs[1].set_ylabel("slip events")
        axs[1].set_yscale("symlog", linthresh=1)
        for ax in axs:
            ax.set_xlabel("port wheels' μ (starboard 0.6, the controller's set 0.6)")
            ax.grid(True, alpha=0.3)
        axs[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--campaign"]:
        t_after = None
        if "--after" in args:
            k = args.index("--after")
            t_after = float(args[k + 1])
            args = args[:k] + args[k + 2:]
        print(campaign(args[1], t_after))
        if args[2:3] == ["--figure"]:
            campaign_figure(args[1], args[3], float(args[5]) if args[4:5] == ["--ref"] else None, t_after)
        sys.exit(0)
    after = None
    if args[:1] == ["--after"]:
        after, args = float(args[1]), args[2:]
    print(HEAD)
    for d in args:
        print(row(d, after))
