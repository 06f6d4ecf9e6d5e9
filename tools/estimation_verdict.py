#!/usr/bin/env python3
"""The estimation verdict (docs/results.md): every ``controller.estimator`` on each terrain.

``python tools/estimation_verdict.py --out DIR [--duration S] [--scenarios a,b] [--estimators x,y]
[--set key=value ...]`` runs each (scenario, estimator) pair with its ``optimal`` variant (the
thesis optimum; scenarios without it: their first variant, with the optimum too) into DIR/<scenario>/<estimator> and prints one Markdown table: rel. RMSE, skill
and dynamic rel. error per force against ``truth.force`` (the first physics step of the row's
hold: one truth definition), phase ``all`` (no slip) and, per force, ``straight``/``turning``.
An existing complete run folder is reused (delete it to rerun). ``--figure PNG`` draws the
per-wheel normal force of one scenario, every estimator against the truth.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = ("thesis-ch5-case1", "incline-climb", "cross-slope", "rough-terrain", "rough-terrain-2")
ESTIMATORS = ("thesis-flat", "attitude", "wheel-dynamics", "suspension", "fused")
FORCES = (("normal", "n"), ("longitudinal", "long"), ("lateral", "lat"))


def _run(scenario: str, estimator: str, out: str, duration: float | None, sets: list[str]) -> dict:
    from sil.run.loop import run
    from sil.scenario import load_scenario

    folder = os.path.join(out, scenario, estimator)
    summ = os.path.join(folder, "summary.json")
    if os.path.exists(summ):
        return json.load(open(summ))
    extra = [f"controller.estimator={estimator}", "output.recording=false", *sets]
    if duration is not None:
        extra.append(f"sim.duration_s={duration}")
    path = os.path.join(ROOT, "scenarios", f"{scenario}.yaml")
    names = load_scenario(path).variant_names
    # the thesis optimum: the "optimal" variant, else the first (incline-climb, cross-slope: their variants
    # only choose the estimator, which --set overrides; both run the optimum)
    sc = load_scenario(path, variant="optimal" if "optimal" in names else names[0], sets=extra)
    os.makedirs(os.path.dirname(folder), exist_ok=True)
    return run(sc, folder, progress=False, force=True).summary


def _fmt(v, pct=True) -> str:
    if v is None:
        return "–"
    return f"{100 * v:.1f} %" if pct else f"{v:.2f}"


def table(results: dict) -> str:
    head = "| scenario | estimator | " + " | ".join(
        f"{f} rel / skill / dyn" for f, _ in FORCES) + " | normal rel straight / turning | rows |"
    lines = [head, "| " + " | ".join(["---"] * (len(FORCES) + 4)) + " |"]
    for (sc, est), s in results.items():
        e = s["estimation"]
        cells = [f"{_fmt(e[f]['rel_rmse'])} / {_fmt(e[f]['skill'], False)} / {_fmt(e[f]['dynamic_rel_rmse'])}"
                 for f, _ in FORCES]
        ph = e["phases"]
        cells.append(f"{_fmt(ph['straight']['normal']['rel_rmse'])} / {_fmt(ph['turning']['normal']['rel_rmse'])}")
        lines.append(f"| {sc} | {est} | " + " | ".join(cells) + f" | {e['samples_no_slip']} |")
    return "\n".join(lines)


def figure(out: str, scenario: str, estimators, png: str, t_range=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from rovertrac.wheels import WHEELS
    from sil.data.tables import Timeseries

    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    truth_drawn = False
    for est in estimators:
        ts = Timeseries(os.path.join(out, scenario, est))
        t = np.asarray(ts["t"])
        sel = slice(None) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
        for ax, w in zip(axes.ravel(), WHEELS):
            if not truth_drawn:
                ax.plot(t[sel], np.asarray(ts[f"truth.force.{w}.normal"])[sel], color="k", lw=1.6, label="truth")
            ax.plot(t[sel], np.asarray(ts[f"ctrl.n_hat.{w}"])[sel], lw=0.8, label=est)
            ax.set_title(w)
            ax.set_ylabel("N [N]")
        truth_drawn = True
    axes[0, 0].legend(fontsize=7, ncol=2)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{scenario}: per-wheel normal force, each estimator against truth.force (first step of the hold)")
    fig.tight_layout()
    fig.savefig(png, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration", type=float, default=None, help="sim.duration_s of every run [s]")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--estimators", default=",".join(ESTIMATORS))
    ap.add_argument("--set", action="append", default=[], help="extra key=value for every run")
    ap.add_argument("--figure", default=None, help="PNG of the per-wheel normal force of the first scenario")
    ap.add_argument("--figure-range", default=None, help="t0,t1 of the figure [s]")
    a = ap.parse_args(argv)
    scs, ests = a.scenarios.split(","), a.estimators.split(",")
    res = {}
    for sc in scs:
        for est in ests:
            res[(sc, est)] = _run(sc, est, a.out, a.duration, a.set)
            print(f"{sc} {est}: {res[(sc, est)]['status']}", file=sys.stderr)
    print(table(res))
    if a.figure:
        rng = tuple(float(x) for x in a.figure_range.split(",")) if a.figure_range else None
        figure(a.out, scs[0], ests, a.figure, rng)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
