"""How much of the per-axle lateral force truth any body-balance estimator can see (issue 21).

The ``fused`` estimator's lateral forces come from the body's lateral and yaw balance ((5.14)/(5.15)
with the measured acceleration and yaw rate): two equations for the three axle forces. The
sensors of issue 21 (suspension travel and rate, delivered torque, wheel rate) measure nothing
lateral. Whatever part of the axle forces carries no net lateral force and no net yaw moment -
the rover's axles pushing against each other through the rigid chassis, a statically
indeterminate internal force - is therefore invisible to every such estimator.

For each kept row this splits the true axle forces Y = (front, centre, rear) [N] (``truth.force.*.lat``
summed over each axle's two wheels) into the part the balance determines, P Y, with P the
orthogonal projection onto the rows of A = [[1, 1, 1], [x_F, x_C, x_R]] (net force; yaw moment of
the lateral forces about the body origin, axle x from the rover set: L, 0, -L0), and the internal
part (I - P) Y, which has zero net force and zero moment. It prints:

* ``internal_share``: sum |(I - P) Y|^2 / sum |Y|^2 over the rows;
* ``best_rel_rmse``: sqrt(internal_share), the per-axle lateral rel. RMSE of an estimator that knew
  the true body force and moment exactly and nothing about the internal mode (it cannot do better
  unless a prior of its own predicts that mode);
* ``internal_r2_linear_fit``: the in-sample R^2 of a least-squares fit of the internal mode's
  amplitude on the measured per-axle left-right suspension travel and rate differences and sums,
  wheel-rate and torque differences, the yaw rate, the lateral acceleration and the steering angle:
  an optimistic bound (fitted to the very rows it scores) on what these sensors could add.

Assumption: the axle forces are the only lateral forces on the rover besides inertia and gravity,
so a scenario with an applied force (``disturbances.rear_lateral``, e.g. ``thesis-ch6-observer``,
whose rear wheels carry no lateral friction) is outside what this split means.

Approximation: the truth's lateral axis is the axle projected on the ground plane, taken here as
the body's y axis (steering |delta| <= 0.05 rad and ground tilt ~0.01 rad on the shipped
heightfields: a few per cent). Rows: t >= --from-s, every wheel in contact (``truth.contact``), and
not the last row.

``python tools/lateral_observability.py RUN_DIR [--rover thesis-ch5] [--from-s 1.0]`` prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

AXLES = (("front", "FL", "FR"), ("centre", "CL", "CR"), ("rear", "RL", "RR"))


def balance_projection(axle_x: np.ndarray) -> np.ndarray:
    """(3, 3) orthogonal projection onto the axle-force patterns the body's lateral force and yaw
    moment determine (rows of A = [1 1 1; x_F x_C x_R])."""
    a = np.vstack([np.ones(3), np.asarray(axle_x, float)])
    return a.T @ np.linalg.solve(a @ a.T, a)


def internal_mode(axle_x: np.ndarray) -> np.ndarray:
    """(3,) unit axle-force pattern with zero net force and zero moment (the null space of A)."""
    p = balance_projection(axle_x)
    w, v = np.linalg.eigh(np.eye(3) - p)
    return v[:, int(np.argmax(w))]


def split(y: np.ndarray, axle_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(observable, internal) parts of axle forces ``y`` (n, 3) [N]; they add up to ``y``."""
    p = balance_projection(axle_x)
    obs = y @ p.T
    return obs, y - obs


def analyse(cols: dict[str, np.ndarray], axle_x: np.ndarray, from_s: float = 1.0) -> dict:
    t = np.asarray(cols["t"], float)
    keep = t >= from_s
    keep[-1:] = False
    for _, l, r in AXLES:
        keep &= np.asarray(cols[f"truth.contact.{l}"], bool) & np.asarray(cols[f"truth.contact.{r}"], bool)
    y = np.stack([np.asarray(cols[f"truth.force.{l}.lat"], float) + np.asarray(cols[f"truth.force.{r}.lat"], float)
                  for _, l, r in AXLES], axis=1)[keep]
    obs, internal = split(y, axle_x)
    share = float(np.sum(internal ** 2) / np.sum(y ** 2))
    amp = internal @ internal_mode(axle_x)
    feats = []
    for _, l, r in AXLES:
        for q in ("suspension", "suspension_rate"):
            feats += [cols[f"meas.{q}.{l}"] - cols[f"meas.{q}.{r}"], cols[f"meas.{q}.{l}"] + cols[f"meas.{q}.{r}"]]
        feats += [cols[f"meas.wheel_rate.{l}"] - cols[f"meas.wheel_rate.{r}"],
                  cols[f"meas.wheel_torque.{l}"] - cols[f"meas.wheel_torque.{r}"]]
    feats += [cols["meas.yaw_rate"], cols["meas.accel.y"], cols["meas.steer.FL"], np.ones(len(t))]
    x = np.stack([np.asarray(f, float) for f in feats], axis=1)[keep]
    coef, *_ = np.linalg.lstsq(x, amp, rcond=None)
    r2 = float(1.0 - np.var(amp - x @ coef) / np.var(amp))
    rms = lambda v: float(np.sqrt(np.mean(v ** 2)))  # noqa: E731
    return {
        "rows": int(keep.sum()),
        "axle_x_m": [float(v) for v in axle_x],
        "rms_axle_N": {a: rms(y[:, i]) for i, (a, _, _) in enumerate(AXLES)},
        "rms_observable_N": {a: rms(obs[:, i]) for i, (a, _, _) in enumerate(AXLES)},
        "rms_internal_N": {a: rms(internal[:, i]) for i, (a, _, _) in enumerate(AXLES)},
        "internal_share": share,
        "best_rel_rmse": float(np.sqrt(share)),
        "internal_mode": [float(v) for v in internal_mode(axle_x)],
        "internal_r2_linear_fit": r2,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--rover", default="thesis-ch5", help="rover set of the run (its axle positions)")
    ap.add_argument("--from-s", type=float, default=1.0, help="first row time kept [s]")
    a = ap.parse_args(argv)
    import pyarrow.parquet as pq

    from rovertrac.params import builtin

    g = builtin(a.rover).geometry
    path = os.path.join(a.run_dir, "timeseries.parquet")
    if not os.path.exists(path):
        print(f"{path}: no such file", file=sys.stderr)
        return 2
    cols = {k: np.asarray(v) for k, v in pq.read_table(path).to_pydict().items() if not k.startswith("phase")}
    print(json.dumps(analyse(cols, np.array([g.L, 0.0, -g.L0]), a.from_s), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
