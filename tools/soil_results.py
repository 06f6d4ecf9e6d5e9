#!/usr/bin/env python3
"""Tables of docs/results.md ("Lunar regolith") from compare folders of the soil scenarios.

    python tools/soil_results.py multipass runs/lunar-soil-straight-compare [--window 40 55]
    python tools/soil_results.py estimates runs/lunar-soil-straight-compare runs/soft-patch-compare ...

``multipass``: per wheel, the means over the window (default: case 1's constant-speed hold,
40 ... 55 s) of the normal load, the sinkage below the undisturbed surface, the depth of the rut
the wheel meets, the sinkage below that rut, the compaction (motion) resistance and the slip
ratio. ``estimates``: the force estimates against the soil truth per phase (summary.json →
estimation), and each run's status and slip events.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from rovertrac.wheels import WHEELS  # noqa: E402
from sil.view.figures import read_columns  # noqa: E402


def _variants(folder: str) -> list[str]:
    return sorted(d for d in os.listdir(folder) if os.path.isfile(os.path.join(folder, d, "summary.json")))


def multipass(folder: str, window: tuple[float, float]) -> None:
    for v in _variants(folder):
        c = read_columns(os.path.join(folder, v))
        sel = (c["t"] >= window[0]) & (c["t"] <= window[1])
        print(f"\n{os.path.basename(os.path.normpath(folder))} / {v}: means over t = {window[0]:g} ... {window[1]:g} s "
              f"(speed {np.mean(np.hypot(c['meas.base_vel.x'][sel], c['meas.base_vel.y'][sel])):.2f} m/s)\n")
        print("| wheel | load N [N] | sinkage z [mm] | rut met [mm] | z below the rut [mm] | motion resistance [N] | resistance / load | slip |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for w in WHEELS:
            n = np.mean(c[f"truth.force_f.{w}.normal"][sel])
            z = 1e3 * np.mean(c[f"truth.sinkage.{w}"][sel])
            rut = 1e3 * np.mean(c[f"truth.rut_depth.{w}"][sel])
            rc = np.mean(c[f"truth.motion_resistance.{w}"][sel])
            s = np.mean(c[f"truth.soil_slip.{w}"][sel])
            print(f"| {w} | {n:.1f} | {z:.2f} | {rut:.2f} | {z - rut:.2f} | {rc:.2f} | {rc / n:.3f} | {s:.3f} |")


def estimates(folders: list[str]) -> None:
    print("| scenario | variant | status | slip events | phase | samples | n̂ rel. RMSE | λ̂ long rel. RMSE | n̂ bias [N] | λ̂ long bias [N] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for folder in folders:
        for v in _variants(folder):
            with open(os.path.join(folder, v, "summary.json"), encoding="utf-8") as fh:
                s = json.load(fh)
            e = s.get("estimation") or {}
            ev = len((s.get("traction") or {}).get("slip_events") or [])
            for ph in ("all", "straight", "turning", "slip"):
                p = (e.get("phases") or {}).get(ph) or {}
                if not p or not p.get("samples"):
                    continue
                nn, ll = p.get("normal", {}), p.get("longitudinal", {})

                def f(x, fmt):
                    return "-" if x is None else format(x, fmt)
                print(f"| {s['scenario']} | {v} | {s['status']} | {ev} | {ph} | {p['samples']} | {f(nn.get('rel_rmse'), '.3f')} | "
                      f"{f(ll.get('rel_rmse'), '.3f')} | {f(nn.get('bias_N'), '.1f')} | {f(ll.get('bias_N'), '.1f')} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("multipass", "estimates"))
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--window", type=float, nargs=2, default=(40.0, 55.0))
    args = ap.parse_args(argv)
    if args.what == "multipass":
        for f in args.folders:
            multipass(f, tuple(args.window))
    else:
        estimates(args.folders)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
