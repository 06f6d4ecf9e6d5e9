#!/usr/bin/env python3
"""The estimates against the truth in each estimate's own frame (issue 21 item 2; docs/results.md).

``truth.force.<W>.*`` is the ground force on wheel W in that wheel's contact frame (long = axle x n,
lat = n x long, normal = the mean contact normal n; sil/plants/truth.py). The sensor estimators'
normal force is the force along the chassis z axis (the suspension balance (S1) in
rovertrac/force_sensing.py) and their lateral force is an axle's total along the chassis y axis (the
planar body balance). On level ground those frames coincide with the truth's; on a heightfield the
contact normal tilts against the chassis by a few degrees and N sin(tilt) enters the body-frame
components. This tool runs one scenario on the twin with ``Twin.hold_truth`` wrapped so that each
row's truth vector is also rotated into the chassis frame (F_b = R_chassis^T A_W^T f_W, A_W the
wheel's contact axes, both read at the hold's last physics step while f_W is the hold's first step's
force), and prints the rel. RMSE of n̂ against f.normal (the recorded truth) and against F_b.z, and of
the axle lateral λ̂ against the sum of f.lat and against the sum of F_b.y, on the rows where every
wheel is in contact and no wheel slips, after ``--skip`` seconds.

``python tools/estimation_frames.py SCENARIO.yaml --out DIR [--duration S] [--set key=value ...]``
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--out", required=True)
    ap.add_argument("--variant", default="optimal")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--skip", type=float, default=1.0, help="[s] rows before this are left out (touchdown)")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    a = ap.parse_args(argv)

    from rovertrac.wheels import WHEELS
    from sil.run.loop import run
    from sil.scenario import load_scenario
    from sil.twin import Twin

    captured: list[np.ndarray] = []
    orig = Twin.hold_truth

    def hold_truth(self, n_steps):
        tr = orig(self, n_steps)
        axes = tr.extra["wheel_axes"].reshape(6, 3, 3)  # rows [long, lat, normal] (world) per wheel
        f_world = np.einsum("wij,wi->wj", axes, tr.force_wheel)  # A^T f
        R = self.data.xmat[self._chassis].reshape(3, 3)  # chassis axes as columns
        captured.append(f_world @ R)  # (6, 3): R^T F per wheel, chassis x y z
        return tr

    Twin.hold_truth = hold_truth
    sets = [*a.sets, "output.recording=false"]
    if a.duration is not None:
        sets.append(f"sim.duration_s={a.duration}")
    sc = load_scenario(a.scenario, variant=a.variant, sets=sets)
    res = run(sc, a.out, progress=False, force=True)
    Twin.hold_truth = orig

    import pyarrow.parquet as pq

    c = pq.read_table(os.path.join(a.out, "timeseries.parquet")).to_pydict()
    c = {k: np.asarray(v, dtype=float) for k, v in c.items() if k == "t" or k.startswith(("ctrl.n_hat.", "ctrl.lambda_hat.", "truth."))}
    n = len(c["t"])
    if len(captured) == n - 1:  # the last row has no hold (left out below)
        captured.append(np.full((6, 3), np.nan))
    fb = np.array(captured) if len(captured) == n else None
    if fb is None:
        print(f"captured {len(captured)} truths for {n} rows", file=sys.stderr)
        return 1
    ok = c["t"] >= a.skip
    for w in WHEELS:
        ok &= c[f"truth.contact.{w}"] > 0.5
        ok &= np.hypot(c[f"truth.slip.{w}.long"], c[f"truth.slip.{w}.lat"]) < 0.01  # no slip (0.01 m/s)
    ok[-1] = False

    def rel(est, true):
        return float(np.sqrt(np.mean((est - true) ** 2)) / np.sqrt(np.mean(true ** 2)))

    est_n = np.stack([c[f"ctrl.n_hat.{w}"][ok] for w in WHEELS], 1)
    n_wheel = np.stack([c[f"truth.force.{w}.normal"][ok] for w in WHEELS], 1)
    n_body = fb[ok][:, :, 2]
    print(f"rows {int(ok.sum())} of {n} ({res.summary['controller'].get('estimator', sc.spec.controller.estimator)})")
    print(f"normal: n̂ vs truth normal (contact frame) {100 * rel(est_n, n_wheel):.2f} %, "
          f"vs truth along chassis z {100 * rel(est_n, n_body):.2f} %; "
          f"rms(truth normal − truth chassis z) {float(np.sqrt(np.mean((n_wheel - n_body) ** 2))):.2f} N")
    for axle, (l, r) in {"front": ("FL", "FR"), "centre": ("CL", "CR")}.items():
        il, ir = WHEELS.index(l), WHEELS.index(r)
        est = c[f"ctrl.lambda_hat.lat_{axle}"][ok]
        t_w = c[f"truth.force.{l}.lat"][ok] + c[f"truth.force.{r}.lat"][ok]
        t_b = fb[ok][:, il, 1] + fb[ok][:, ir, 1]
        print(f"lateral {axle}: λ̂ vs Σ truth lat (contact frames) {100 * rel(est, t_w):.1f} % (rms true {np.sqrt(np.mean(t_w ** 2)):.1f} N), "
              f"vs Σ truth along chassis y {100 * rel(est, t_b):.1f} % (rms {np.sqrt(np.mean(t_b ** 2)):.1f} N); "
              f"rms(difference of the two truths) {float(np.sqrt(np.mean((t_w - t_b) ** 2))):.1f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
