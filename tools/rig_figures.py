#!/usr/bin/env python3
"""The single-wheel rig's figures from a finished ``sweeps/single-wheel-slip.yaml`` campaign.

    python tools/rig_figures.py runs/sweep-single-wheel-slip [--out docs/img/rig-dp-slip.png]

Three panels against the measured slip, one colour per vertical load: drawbar pull over load
DP/W, resisting torque T and sinkage z; the rig's steady means (markers, from each run's
``summary.json`` → ``rig``) over the Wong–Reece curves of ``rovertrac.terramechanics`` at the same
load (lines; the rig is checked against an independent scipy quadrature in tests/test_soil_rig.py).
Also prints the table of the runs with the relative differences to the curves.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from rovertrac.params import builtin  # noqa: E402
from rovertrac.terramechanics import PRESETS, sinkage_for_load, wheel_forces  # noqa: E402


def read_runs(folder: str) -> list[dict]:
    out = []
    for p in sorted(glob.glob(os.path.join(folder, "runs", "*", "summary.json"))):
        with open(p, encoding="utf-8") as fh:
            s = json.load(fh)
        if s.get("status") == "ok" and s.get("rig"):
            out.append(s["rig"])
    return out


def curves(load: float, slips: np.ndarray, r: float, b: float, soil) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = sinkage_for_load(np.full(len(slips), load), slips, r, b, soil)
    f = wheel_forces(z, slips, r, b, soil)
    return f.DP / f.W, f.T, z


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--out", default=None, help="PNG path (default FOLDER/figures/rig-dp-slip.png)")
    ap.add_argument("--soil", default="lunar-nominal")
    args = ap.parse_args(argv)
    runs = read_runs(args.folder)
    if not runs:
        sys.stderr.write(f"{args.folder}: no finished rig runs\n")
        return 2
    p = builtin("thesis-ch5")
    r, b = p.geometry.Rw, p.geometry.wheel_width
    soil = PRESETS[args.soil]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loads = sorted({x["commanded"]["load_N"] for x in runs})
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2))
    s_line = np.linspace(0.0, 0.7, 71)
    print("| load [N] | slip | DP/W rig | DP/W law | T rig [N m] | T law | z rig [mm] | z law | max rel. diff |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for k, load in enumerate(loads):
        c = plt.cm.viridis(k / max(len(loads) - 1, 1))
        dpw, T, z = curves(load, s_line, r, b, soil)
        for ax, y in zip(axs, (dpw, T, 1e3 * z)):
            ax.plot(s_line, y, color=c, lw=1.2)
        pts = sorted((x for x in runs if x["commanded"]["load_N"] == load), key=lambda x: x["slip"])
        s = np.array([x["slip"] for x in pts])
        rig = np.array([[x["drawbar_pull_over_load"], x["torque_Nm"], 1e3 * x["sinkage_m"]] for x in pts])
        law = np.stack(curves(load, s, r, b, soil), axis=1) * np.array([1.0, 1.0, 1e3])
        for j, ax in enumerate(axs):
            ax.plot(s, rig[:, j], "o", color=c, ms=5, label=f"{load:.0f} N" if j == 0 else None)
        for x, a, w in zip(s, rig, law):
            rel = np.max(np.abs(a - w) / np.maximum(np.abs(w), 1e-9))
            print(f"| {load:.1f} | {x:.3f} | {a[0]:.4f} | {w[0]:.4f} | {a[1]:.3f} | {w[1]:.3f} | {a[2]:.2f} | {w[2]:.2f} | {rel:.2%} |")
    for ax, lab in zip(axs, ("drawbar pull / load DP/W [–]", "resisting torque T [N m]", "sinkage z [mm]")):
        ax.set_xlabel("slip s [–]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axs[0].axhline(0.0, color="k", lw=0.6)
    axs[0].legend(title="vertical load", fontsize=8)
    fig.suptitle(f"Single-wheel rig on {args.soil} (r {r} m, b {b} m, 0.1 m/s): rig means (markers) "
                 "over the Wong–Reece law (lines)", fontsize=11)
    fig.tight_layout()
    out = args.out or os.path.join(args.folder, "figures", "rig-dp-slip.png")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
