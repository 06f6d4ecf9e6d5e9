"""Summary figures of one run (the content of ``summary.json``).

Definitions (also in docs/outputs.md):

* Output error: ``|e| = |y_d - y|`` of the controller's look-ahead output (3.46) [m];
  ``output_error_max_after_settle_m`` is the maximum over ``t >= output.settle_s``.
* Tractive ratios F/N from the plant's filtered contact forces (``truth.force_f``) and the
  true normal forces (the ideal plant has none: there the controller's n̂); RMS over time and
  the 6 longitudinal ratios, and over time and the 2 axle lateral ratios (front, centre: the
  rear wheels skid-steer and have no lateral constraint), :func:`sil.data.derived.derive`.
* Friction utilisation ``F/(mu N)`` per :func:`sil.data.derived.derive`; ``utilization_peak`` is its
  maximum over in-contact samples.
* Slip event: the true contact-point slip speed of one wheel along one axis stays above
  ``output.slip_threshold_mps`` for at least ``output.slip_min_duration_s``. The lateral axis
  counts only for wheels with mu_lat > 0. The ideal plant enforces the no-slip constraints
  exactly, so its slip speed is always 0: there an event is a friction demand above the limit
  (utilisation > 1) for the same minimum duration ("would slip").
* ``max_accel_before_slip_mps2``: the largest forward acceleration of the body (measured
  base velocity projected on the heading, differentiated, moving average over 0.1 s) reached
  before the first slip event starts (over the whole run when there is none).
* Estimation errors (:func:`estimation_metrics`): each row's estimate against the truth of
  the same state and torque, ``truth.force`` = the contact force of the first physics step
  of the hold interval that the row's torque drives (:mod:`sil.run.loop`); the mean over that
  hold interval (``truth.force_f``) in ``hold_mean_truth``. Rows out: the
  last (no hold), ``t`` below the truth window, any wheel out of contact. n̂ against the true
  normal force, λ̂ longitudinal against the true longitudinal force, λ̂ lateral per axle
  against the sum of the two wheels' true lateral forces; per wheel and pooled, for the
  phases ``all`` (no slip: the main figure), ``straight``, ``turning`` and ``slip``.
  ``bias = mean(est - true)``, ``rel_rmse = rmse / rms(true)``, null with ``rel_rmse_na``
  where rms(true) is below ``REL_FLOOR_FRACTION`` of a static wheel load.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Mapping

import math

import numpy as np

from rovertrac.model.full import input_matrix
from rovertrac.model.tracking import Q_NAMES, inclusion_jacobian_rows, null_basis_rows
from rovertrac.params import RoverParams
from rovertrac.wheels import WHEELS
from sil.scenario.adapters import force_filter_description
from sil.data.derived import normal_source
from sil.scenario import Scenario

__all__ = ["summarize", "slip_events", "moving_average", "EXCLUDED_FROM_DETERMINISM"]

# Keys that depend on the wall clock (left out when two runs are compared for determinism).
EXCLUDED_FROM_DETERMINISM = (("sim", "wall_s"), ("sim", "realtime_factor"))


def _nanmax(a: np.ndarray) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _nanmin(a: np.ndarray) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.min()) if a.size else None


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (shorter at the ends)."""
    x = np.asarray(x, float)
    if n <= 1 or x.size == 0:
        return x.copy()
    k = np.ones(n)
    num = np.convolve(np.nan_to_num(x), k, mode="same")
    den = np.convolve(np.isfinite(x).astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs (stop exclusive) of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def event_runs(t: np.ndarray, mask: np.ndarray, min_duration_s: float) -> list[tuple[int, int]]:
    """Index runs ``(a, b)`` (samples ``a .. b-1``) of ``mask`` lasting at least ``min_duration_s``.

    A run ends at the next sample's time ``t[b]`` (or the last sample's time when it reaches
    the end of the data).
    """
    out = []
    n = len(t)
    for a, b in _runs(mask):
        t0 = float(t[a])
        t1 = float(t[b]) if b < n else float(t[-1])
        if t1 - t0 >= min_duration_s - 1e-12 and (t1 > t0 or min_duration_s == 0):
            out.append((int(a), int(b)))
    return out


def slip_events(t: np.ndarray, mask: np.ndarray, min_duration_s: float) -> list[tuple[float, float]]:
    """(t_start, t_end) of the runs of :func:`event_runs`."""
    n = len(t)
    return [(float(t[a]), float(t[b]) if b < n else float(t[-1])) for a, b in event_runs(t, mask, min_duration_s)]


# Relative errors are not applicable (null + reason) where the rms of the true force is below
# this fraction of the mean static wheel load m_total g / 6 (2.3 N for the Table 5.2 rover): the
# lateral force on a straight line, a wheel that barely drives.
REL_FLOOR_FRACTION = 0.01
PHASES = ("all", "straight", "turning", "slip")


# ---- the metrics pass, chunk by chunk ----------------------------------------------------------

# run folders written before a record column was renamed: its name then (ctrl.q.psi_s, the
# starboard front wheel angle of Q1, was written as ctrl.q.theta)
OLD_COLUMN = {"ctrl.q.psi_s": "ctrl.q.theta"}

_READ_COLUMNS = 25  # columns per read of a row group (the metrics' pass at 3600 s of case 1: +30 MB against +46 for all ~150 at once)
CHUNK_ROWS = 4096  # rows per chunk of the metrics pass at most (~5 MB of the ~150 columns it reads); a file: its row groups


def _needed(names: Any) -> list[str]:
    """The columns the summary reads (of those the run has)."""
    want = {"t", "e_norm", "ctrl.y.x", "ctrl.y.y", "ctrl.y_d.x", "ctrl.y_d.y", "ratio.front.lat", "ratio.centre.lat",
            "meas.yaw", "meas.base_vel.x", "meas.base_vel.y", "meas.steer.FL", "ctrl.lambda_hat.lat_front",
            "ctrl.lambda_hat.lat_centre", "ctrl.nullspace_residual", "ctrl.alloc.mode"}
    for w in WHEELS:
        want |= {f"mu.{w}.lat", f"util.{w}", f"util.{w}.long", f"util.{w}.lat", f"truth.slip.{w}.long",
                 f"truth.slip.{w}.lat", f"truth.contact.{w}", f"ratio.{w}.long", f"ratio.{w}.lat",
                 f"ctrl.n_hat.{w}", f"ctrl.lambda_hat.long_{w}", f"truth.soil_slip.{w}", f"soil.slip_limit.{w}"}
        for src in ("force", "force_f"):
            want |= {f"truth.{src}.{w}.{a}" for a in ("normal", "long", "lat")}
    want |= {f"ctrl.q.{l}" for l in Q_NAMES} | set(OLD_COLUMN.values())
    want |= {f"cmd.tau_wheels.{w}" for w in WHEELS} | {"meas.accel.y"}  # the baselines (estimation_baselines)
    return [k for k in names if k in want or k.startswith("ctrl.tau_null_thesis.")]



class _Source:
    """The columns of a run as consecutive chunks of at most ``rows`` rows (a run folder's
    ``timeseries.parquet`` read one row group at a time, or slices of in-memory arrays);
    iterable more than once. A file of one row group (a case-1 run shorter than 36 s) is read
    and decoded once: the second pass takes the chunks of the first (as much memory as reading
    that row group holds)."""

    def __init__(self, cols: Mapping[str, np.ndarray], rows: int) -> None:
        self.cols, self.rows = cols, max(3, int(rows))
        self.path = getattr(cols, "path", None) if hasattr(cols, "num_rows") else None
        self.names = _needed(list(cols))
        self.has = set(self.names)
        self._pf = None  # the file, opened at the first pass
        self._kept: list[dict[str, np.ndarray]] | None = None  # the chunks of a file of one row group
        if self.path is not None:
            self.n = int(cols.num_rows)
        else:
            self.n = len(cols["t"]) if "t" in cols else 0

    def __iter__(self):
        if not self.n:
            return
        if self._kept is not None:
            yield from self._kept
            return
        if self.path is not None:
            from sil.data.tables import _to_numpy, row_group_file

            # one row group at a time (split to `rows`), without pre-buffering: with it, with
            # iter_batches or with several row groups per read, pyarrow's resident memory grows
            # with the rows read; the file's metadata read once for both passes
            if self._pf is None:
                self._pf = row_group_file(self.cols, self.path)
            pf = self._pf
            kept: list[dict[str, np.ndarray]] | None = [] if pf.num_row_groups == 1 else None
            for g in range(pf.num_row_groups):
                group: dict[str, np.ndarray] = {}
                for a in range(0, len(self.names), _READ_COLUMNS):  # pyarrow's decoding buffers: a few columns' worth
                    table = pf.read_row_group(g, columns=self.names[a:a + _READ_COLUMNS], use_threads=False)
                    group.update((name, _to_numpy(table.column(name))) for name in table.column_names)
                    del table
                for a in range(0, pf.metadata.row_group(g).num_rows, self.rows):
                    ch = {name: v[a:a + self.rows] for name, v in group.items()}
                    if kept is not None:
                        kept.append(ch)
                    yield ch
                del group
            self._kept = kept
        else:
            arrays = {k: self.cols[k] for k in self.names}
            for a in range(0, self.n, self.rows):
                yield {k: v[a:a + self.rows] for k, v in arrays.items()}


def _cmax(acc: float | None, a: np.ndarray) -> float | None:
    m = _nanmax(a)
    return m if acc is None else acc if m is None else max(acc, m)


def _cmin(acc: float | None, a: np.ndarray) -> float | None:
    m = _nanmin(a)
    return m if acc is None else acc if m is None else min(acc, m)


class _Rms:
    """sqrt(mean(x²)) over the finite values of every chunk added (``_nanrms`` of them all)."""

    __slots__ = ("ss", "n")

    def __init__(self) -> None:
        self.ss, self.n = 0.0, 0

    def add(self, a: np.ndarray) -> None:
        a = np.asarray(a, float)
        a = a[np.isfinite(a)]
        self.ss += float(np.sum(a * a))
        self.n += a.size

    def value(self) -> float | None:
        return float(np.sqrt(self.ss / self.n)) if self.n else None


class _Runs:
    """:func:`event_runs` of a mask given chunk by chunk: the (a, b) index runs of at least
    ``min_duration_s``, with the same end times (``t[b]``, or the last time at the data's end)."""

    __slots__ = ("tmin", "a", "t0", "runs")

    def __init__(self, min_duration_s: float) -> None:
        self.tmin, self.a, self.t0, self.runs = min_duration_s, None, 0.0, []

    def _close(self, b: int, t1: float) -> None:
        if t1 - self.t0 >= self.tmin - 1e-12 and (t1 > self.t0 or self.tmin == 0):
            self.runs.append((self.a, b))
        self.a = None

    def add(self, r0: int, t: np.ndarray, mask: np.ndarray) -> None:
        m = np.asarray(mask, bool)
        if not m.size:
            return
        prev = self.a is not None
        d = np.diff(np.concatenate([[prev], m]).astype(np.int8))
        for i in np.flatnonzero(d):
            if d[i] == 1:
                self.a, self.t0 = r0 + int(i), float(t[i])
            else:
                self._close(r0 + int(i), float(t[i]))

    def finish(self, n: int, t_last: float) -> list[tuple[int, int]]:
        if self.a is not None:
            self._close(n, t_last)
        return self.runs


def _in_runs(runs: list[tuple[int, int]], r0: int, m: int) -> np.ndarray:
    """Rows r0..r0+m-1 that lie in one of the index ``runs``."""
    out = np.zeros(m, bool)
    for a, b in runs:
        lo, hi = max(a, r0), min(b, r0 + m)
        if lo < hi:
            out[lo - r0:hi - r0] = True
    return out


class _Est:
    """:func:`_est_stats` accumulated over chunks: sums of (est - true)², (est - true) and
    true² and the count of the rows of the mask where both are finite; with a baseline, also
    (baseline - true)² (:func:`skill_figures`), and per column (wheel or axle) the sum and
    count of the true force, for the "dynamic" error about each column's own mean."""

    __slots__ = ("sdd", "sd", "stt", "k", "sbb", "kb", "cs", "css", "ck", "c0")

    def __init__(self) -> None:
        self.sdd = self.sd = self.stt = self.sbb = 0.0
        self.k = self.kb = 0
        self.cs = self.css = self.ck = self.c0 = None  # per column Σ (true − c0), Σ (true − c0)², count

    def add(self, est: np.ndarray, true: np.ndarray, mask: np.ndarray, base: np.ndarray | None = None) -> None:
        est, true = np.asarray(est, float), np.asarray(true, float)
        if est.ndim == 1:
            est, true = est[:, None], true[:, None]
            base = None if base is None else np.asarray(base, float)[:, None]
        ok = mask[:, None] & np.isfinite(est) & np.isfinite(true)
        if self.cs is None:
            c = est.shape[1]
            self.cs, self.css, self.ck = np.zeros(c), np.zeros(c), np.zeros(c)
            self.c0 = np.full(c, np.nan)  # per column: the first true value, the shift of the sums
        if not ok.any():
            return
        d = (est - true)[ok]
        tt = true[ok]
        self.sdd += float(np.sum(d * d))
        self.sd += float(np.sum(d))
        self.stt += float(np.sum(tt ** 2))
        self.k += int(ok.sum())
        c0 = self.c0
        for j in np.flatnonzero(np.isnan(c0) & ok.any(axis=0)):  # shifted sums: no cancellation for a steady force
            c0[j] = true[np.flatnonzero(ok[:, j])[0], j]
        tz = np.where(ok, true - np.nan_to_num(c0), 0.0)
        self.cs += tz.sum(axis=0)
        self.css += (tz * tz).sum(axis=0)
        self.ck += ok.sum(axis=0)
        if base is not None:
            okb = ok & np.isfinite(base)
            db = (np.asarray(base, float) - true)[okb]
            self.sbb += float(np.sum(db * db))
            self.kb += int(okb.sum())

    def value(self, rel_floor_N: float) -> dict[str, Any]:
        if not self.k:
            return {"rmse_N": None, "bias_N": None, "rel_rmse": None, "rms_true_N": None, "samples": 0,
                    "rel_rmse_na": "no samples", **skill_figures(None, 0.0, 0, None, rel_floor_N)}
        rmse = float(np.sqrt(self.sdd / self.k))
        rms_true = float(np.sqrt(self.stt / self.k))
        out = {"rmse_N": rmse, "bias_N": self.sd / self.k, "rms_true_N": rms_true, "samples": self.k}
        if rms_true > rel_floor_N and rms_true > 0.0:
            out["rel_rmse"] = rmse / rms_true
        else:
            out["rel_rmse"] = None
            out["rel_rmse_na"] = (f"not applicable: rms of the true force {rms_true:.3g} N is below the floor "
                                  f"{rel_floor_N:.3g} N (REL_FLOOR_FRACTION of a static wheel load)")
        use = self.ck > 0
        var = float(np.sum(self.css[use] - self.cs[use] ** 2 / self.ck[use]))  # Σ (true − column mean)²
        out.update(skill_figures(rmse, self.sbb, self.kb, math.sqrt(max(var, 0.0) / self.k), rel_floor_N))
        return out


def skill_figures(rmse: float | None, sbb: float, kb: int, rms_dyn: float | None, rel_floor_N: float) -> dict[str, Any]:
    """The figures that cannot flatter, beside an estimate's rmse [N] (docs/outputs.md):
    ``baseline_rmse_N`` (the baseline's rmse from its Σ (baseline − true)² ``sbb`` over ``kb``
    rows), ``skill = 1 − rmse / baseline_rmse`` (1: exact; 0: no better than the baseline;
    < 0: worse), ``rms_dynamic_N`` (rms of the true force about its per-wheel, per-axle mean over
    the same rows) and ``dynamic_rel_rmse = rmse / rms_dynamic`` (null where rms_dynamic is below
    ``rel_floor_N``: a force that does not move)."""
    brmse = math.sqrt(sbb / kb) if kb else None
    skill = (1.0 - rmse / brmse) if (rmse is not None and brmse) else None
    dyn = (rmse / rms_dyn) if (rmse is not None and rms_dyn is not None and rms_dyn > rel_floor_N) else None
    return {"baseline_rmse_N": brmse, "skill": skill, "rms_dynamic_N": rms_dyn, "dynamic_rel_rmse": dyn}


class _EstBlock:
    """One phase's estimation figures (:func:`estimation_metrics`' ``block``), accumulated."""

    def __init__(self, per_wheel: bool) -> None:
        self.per_wheel = per_wheel
        self.pooled = {"normal": _Est(), "longitudinal": _Est(), "lateral": _Est()}
        self.wheel = {w: {"normal": _Est(), "longitudinal": _Est()} for w in WHEELS} if per_wheel else {}
        self.axle = {a: _Est() for a in ("front", "centre")} if per_wheel else {}
        self.samples = 0

    def add(self, est: tuple, truth: tuple, mask: np.ndarray, base: tuple = (None, None, None)) -> None:
        nh, lh, ah = est
        nt, lt, at = truth
        nb, lb, ab = base
        self.pooled["normal"].add(nh, nt, mask, nb)
        self.pooled["longitudinal"].add(lh, lt, mask, lb)
        self.pooled["lateral"].add(ah, at, mask, ab)
        self.samples += int(mask.sum())
        col = lambda b, j: None if b is None else b[:, j]  # noqa: E731
        for j, w in enumerate(self.wheel):
            self.wheel[w]["normal"].add(nh[:, j], nt[:, j], mask, col(nb, j))
            self.wheel[w]["longitudinal"].add(lh[:, j], lt[:, j], mask, col(lb, j))
        for j, a in enumerate(self.axle):
            self.axle[a].add(ah[:, j], at[:, j], mask, col(ab, j))

    def value(self, floor: float) -> dict[str, Any]:
        out = {k: v.value(floor) for k, v in self.pooled.items()}
        out["samples"] = self.samples
        if self.per_wheel:
            out["per_wheel"] = {w: {k: v.value(floor) for k, v in d.items()} for w, d in self.wheel.items()}
            out["per_axle_lateral"] = {a: v.value(floor) for a, v in self.axle.items()}
        return out


class EstimationRows:
    """Which rows the estimation figures keep, chunk by chunk (docs/outputs.md, "Rows left out").

    * Contact at the truth's own physics step: on the twin ``truth.force`` is the hold's first
      step, so a wheel counts as in contact in a row where that force's normal component is
      > 0 (``truth.contact`` is the hold's last step, up to one hold later). The ideal plant's
      truth and contact flags are of one state.
    * Slip at the truth's step: ``truth.slip`` of row i is read at the last step of hold i; the
      state the row's truth is solved at (the start of hold i) is that of row i − 1's readout,
      so on the twin a row is in a slip event when row i − 1 is (events shifted by one row).
    * Start-up: rows before the first hold in which every wheel is in contact at both its
      first and its last physics step (touchdown: a dropped rover on rough ground is in the
      air for a while), and rows with t below one hold (the first physics step).
    """

    def __init__(self, spec: Any, n: int) -> None:
        self.hold_s = spec.sim.physics_per_control * spec.sim.dt_s
        self.aligned = spec.plant != "ideal"
        self.n = n
        self.touchdown: int | None = None  # first row of the touchdown hold
        self.t_touchdown: float | None = None

    def choose(self, r0: int, t: np.ndarray, col: Any, slip_runs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
        """(kept (m,), slip (m,)) bool of rows r0 .. r0 + m − 1."""
        m = t.size
        last = np.ones(m, bool)
        for w in WHEELS:
            last &= col(f"truth.contact.{w}") > 0.5
        if self.aligned:
            first = np.ones(m, bool)
            for w in WHEELS:
                first &= col(f"truth.force.{w}.normal") > 0.0
        else:
            first = last
        if self.touchdown is None:
            idx = np.flatnonzero(first & last & (t >= self.hold_s - 1e-9))
            if idx.size:
                self.touchdown, self.t_touchdown = r0 + int(idx[0]), float(t[idx[0]])
        after = (np.arange(r0, r0 + m) >= self.touchdown) if self.touchdown is not None else np.zeros(m, bool)
        kept = first & after
        if r0 + m == self.n and m:
            kept[-1] = False
        k = 1 if self.aligned else 0
        slip = _in_runs([(a + k, b + k) for a, b in slip_runs], r0, m)
        return kept, slip

    def describe(self) -> dict[str, Any]:
        return {
            "contact_step": ("the truth's own physics step (truth.force normal > 0)" if self.aligned else
                             "the ideal plant's one state per row (truth.contact)"),
            "slip_step": ("truth.slip of the row before (the readout at the state the row's truth starts from)"
                          if self.aligned else "the row's own"),
            "startup_end_t_s": self.t_touchdown,
        }


def estimation_baselines(p: RoverParams, col: Any, m: int, torque_limit: float | None) -> tuple:
    """(normal (m, 6), longitudinal (m, 6), lateral (m, 2)) [N]: the baselines an estimate's skill
    is measured against (docs/outputs.md).

    * normal: each wheel's static load from the model, k of (5.15) at λ = 0, τ = 0;
    * longitudinal: the delivered torque over the wheel radius, ``cmd.tau_wheels`` clipped to
      ``controller.torque_limit_Nm`` (the motors' limit) / Rw;
    * lateral: the axle's share of the body's lateral balance, m_total · a_y with a_y the
      measured body-lateral specific force (``meas.accel.y``: what the contact forces give the
      rover), shared by the axles' static loads (front, centre of k).
    """
    from rovertrac.estimation import normal_force_model, normal_to_wheels

    k = normal_to_wheels(normal_force_model(p).k)  # FL..RR
    nb = np.broadcast_to(k, (m, 6))
    tau = np.stack([col(f"cmd.tau_wheels.{w}") for w in WHEELS], axis=1)
    if torque_limit is not None:
        tau = np.clip(tau, -torque_limit, torque_limit)
    lb = tau / p.geometry.Rw
    mt = p.inertia.mr + 6.0 * p.inertia.mw
    share = np.array([k[0] + k[1], k[2] + k[3]]) / float(np.sum(k))
    ab = mt * col("meas.accel.y")[:, None] * share[None, :]
    return nb, lb, ab


def _gradient(f: np.ndarray, x: np.ndarray, uniform: bool, first: bool, last: bool) -> np.ndarray:
    """``np.gradient(f, x)`` (edge order 1) of a whole run, on a window of it: ``uniform`` is
    the whole run's spacing test, ``first`` / ``last`` whether the window holds the run's ends
    (the one-sided differences); other edge values are NaN (not used)."""
    out = np.full(f.size, np.nan)
    if f.size < 2:
        return out
    dx = np.diff(x)
    if uniform:
        h = dx[0]
        out[1:-1] = (f[2:] - f[:-2]) / (2. * h)
    else:
        dx1, dx2 = dx[0:-1], dx[1:]
        a = -(dx2) / (dx1 * (dx1 + dx2))
        b = (dx2 - dx1) / (dx1 * dx2)
        c = dx1 / (dx2 * (dx1 + dx2))
        out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    if first:
        out[0] = (f[1] - f[0]) / (h if uniform else dx[0])
    if last:
        out[-1] = (f[-1] - f[-2]) / (h if uniform else dx[-1])
    return out


def _col(ch: Mapping[str, np.ndarray], m: int, name: str) -> np.ndarray:
    """Column ``name`` of a chunk of ``m`` rows as floats (all NaN where the run has no such column)."""
    v = ch.get(name)
    return np.asarray(v, float) if v is not None else np.full(m, np.nan)


# ---- pass 1: one accumulator per figure group, each fed every chunk in order -------------------

class _TimeGrid:
    """The run's last time and the spacing test of ``np.gradient`` over the whole run (every
    difference of ``t`` equal to the first)."""

    def __init__(self) -> None:
        self.t_last = 0.0
        self.dt0: float | None = None
        self.uniform = True
        self._t_prev: float | None = None

    def add(self, t: np.ndarray) -> None:
        self.t_last = float(t[-1])
        tx = t if self._t_prev is None else np.concatenate([[self._t_prev], t])
        if tx.size >= 2:
            d = np.diff(tx)
            if self.dt0 is None:
                self.dt0 = float(d[0])
            self.uniform = self.uniform and bool(np.all(d == self.dt0))
        self._t_prev = float(t[-1])


class _OutputError:
    """``tracking``: max, RMS and max after ``settle_s`` of |e| = |y_d - y| (3.46)."""

    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self.max = self.after = None
        self.rms = _Rms()

    def add(self, ch: Mapping[str, np.ndarray], t: np.ndarray) -> None:
        m = t.size
        if "e_norm" in ch:
            en = _col(ch, m, "e_norm")
        elif "ctrl.y.x" in ch and "ctrl.y_d.x" in ch:
            en = np.hypot(ch["ctrl.y_d.x"] - ch["ctrl.y.x"], ch["ctrl.y_d.y"] - ch["ctrl.y.y"])
        else:
            en = np.full(m, np.nan)
        self.max = _cmax(self.max, en)
        self.rms.add(en)
        self.after = _cmax(self.after, en[t >= self.settle_s])

    def section(self) -> dict[str, Any]:
        return {"output_error_max_m": self.max, "output_error_rms_m": self.rms.value(),
                "output_error_max_after_settle_m": self.after, "settle_s": self.settle_s}


class _SlipRuns:
    """The slip runs of each wheel and axis (the module docstring's slip event), as row ranges."""

    def __init__(self, ideal: bool, threshold_mps: float, min_duration_s: float) -> None:
        self.ideal, self.thr = ideal, threshold_mps
        self.runs = {(w, ax): _Runs(min_duration_s) for w in WHEELS for ax in ("long", "lat")}

    def add(self, ch: Mapping[str, np.ndarray], r0: int, t: np.ndarray) -> None:
        m = t.size
        for w in WHEELS:
            lat_ok = np.nan_to_num(_col(ch, m, f"mu.{w}.lat")) > 0
            for axis in ("long", "lat"):
                if self.ideal:
                    mask = np.nan_to_num(_col(ch, m, f"util.{w}.{axis}")) > 1.0
                else:
                    mask = np.abs(np.nan_to_num(_col(ch, m, f"truth.slip.{w}.{axis}"))) > self.thr
                    if axis == "long" and f"soil.slip_limit.{w}" in ch:  # on soil: slip beyond the DP–slip knee
                        lim = _col(ch, m, f"soil.slip_limit.{w}")
                        on = np.isfinite(lim)
                        mask = np.where(on, np.abs(np.nan_to_num(_col(ch, m, f"truth.soil_slip.{w}"))) > np.nan_to_num(lim),
                                        mask)
                if axis == "lat":
                    mask &= lat_ok
                self.runs[(w, axis)].add(r0, t, mask)

    def events(self, n: int, t_last: float) -> tuple[list[dict[str, Any]], dict[str, list[tuple[int, int]]]]:
        """(the events without their times, their row range in ``_ab``; the row ranges per wheel)."""
        events: list[dict[str, Any]] = []
        wheel_runs: dict[str, list[tuple[int, int]]] = {}
        for w in WHEELS:
            wheel_runs[w] = []
            for axis in ("long", "lat"):
                for a, b in self.runs[(w, axis)].finish(n, t_last):
                    events.append({"wheel": w, "axis": axis, "t_start_s": None, "t_end_s": None, "_ab": (a, b)})
                    wheel_runs[w].append((a, b))
        return events, wheel_runs


class _TractionRatios:
    """Tractive ratios (RMS per wheel and pooled), utilisation peaks, normal-force range and
    contact count per wheel, and the normal-force source of each chunk."""

    def __init__(self) -> None:
        self.wheel = {w: {"long": _Rms(), "lat": _Rms(), "util": None, "nmin": None, "nmax": None, "contact": 0}
                      for w in WHEELS}
        self.pool_long, self.pool_lat = _Rms(), _Rms()
        self.util_peak = None
        self.sources: set[str] = set()  # sil.data.derived.normal_source of each chunk

    def add(self, ch: Mapping[str, np.ndarray], m: int) -> None:
        for w in WHEELS:
            lat_ok = np.nan_to_num(_col(ch, m, f"mu.{w}.lat")) > 0
            contact = _col(ch, m, f"truth.contact.{w}") > 0.5
            N = _col(ch, m, f"truth.force_f.{w}.normal")
            acc = self.wheel[w]
            rl = _col(ch, m, f"ratio.{w}.long")
            acc["long"].add(rl)
            acc["lat"].add(np.where(lat_ok, _col(ch, m, f"ratio.{w}.lat"), np.nan))
            u = _col(ch, m, f"util.{w}")
            acc["util"] = _cmax(acc["util"], u)
            self.util_peak = _cmax(self.util_peak, u)
            acc["nmin"] = _cmin(acc["nmin"], np.where(contact, N, np.nan))
            acc["nmax"] = _cmax(acc["nmax"], np.where(contact, N, np.nan))
            acc["contact"] += int(contact.sum())
            self.pool_long.add(rl)
        for c in ("ratio.front.lat", "ratio.centre.lat"):
            self.pool_lat.add(_col(ch, m, c))
        self.sources.add(normal_source(ch))

    def per_wheel(self, n: int, slip_time: Mapping[str, float]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for w in WHEELS:
            acc = self.wheel[w]
            out[w] = {
                "ratio_long_rms": acc["long"].value(),
                "ratio_lat_rms": acc["lat"].value(),
                "utilization_peak": acc["util"],
                "slip_time_s": slip_time[w] if n else 0.0,
                "normal_min_N": acc["nmin"],
                "normal_max_N": acc["nmax"],
                "contact_fraction": float(acc["contact"] / n) if n else None,
            }
        return out

    def normal_source(self, has: set[str]) -> str:
        """sil.data.derived.normal_source of the whole run: "truth" if one chunk has a finite true
        normal force, else what every chunk says (the same columns in each)."""
        if self.sources:
            return "truth" if "truth" in self.sources else "estimate"
        return normal_source({k: np.zeros(0) for k in has})


class _Allocation:
    """``distribution``: the null-space residual |Br1 W τa| (3.8) on at most 2000 rows spread over
    the run (or the recorded ``ctrl.nullspace_residual``), and the fraction of rows per allocator mode."""

    def __init__(self, params: RoverParams, has: set[str], n: int) -> None:
        self.params, self.has = params, has
        self.tn = sorted((k for k in has if k.startswith("ctrl.tau_null_thesis.")), key=lambda k: int(k.rsplit(".", 1)[1]))
        self.qk = [k if k in has else OLD_COLUMN.get(k, k) for k in (f"ctrl.q.{l}" for l in Q_NAMES)]  # Q1 (3.41)-(3.45)
        self.use_residual = bool(self.tn) and all(k in has for k in self.qk) and n > 0
        self.res_rows = (np.unique(np.linspace(0, n - 1, min(n, 2000)).astype(int)) if self.use_residual
                         else np.zeros(0, int))
        self.res_max, self.res_count = None, 0
        self.abs_res_max = None
        self.modes: dict[str, int] = {}

    def add(self, ch: Mapping[str, np.ndarray], r0: int, m: int) -> None:
        if self.use_residual:
            rows = self.res_rows[(self.res_rows >= r0) & (self.res_rows < r0 + m)] - r0
            if rows.size:
                r = nullspace_residual(self.params, np.stack([ch[k][rows] for k in self.qk], axis=1),
                                       np.stack([ch[k][rows] for k in self.tn], axis=1))
                self.res_max = _cmax(self.res_max, r)
                self.res_count += int(np.isfinite(r).sum())
        elif "ctrl.nullspace_residual" in ch:
            self.abs_res_max = _cmax(self.abs_res_max, np.abs(_col(ch, m, "ctrl.nullspace_residual")))
        mode = ch.get("ctrl.alloc.mode")
        if mode is not None:
            vals, counts = np.unique(np.asarray(mode, dtype=str), return_counts=True)
            for v, c in zip(vals, counts):
                self.modes[str(v)] = self.modes.get(str(v), 0) + int(c)

    def section(self, n: int) -> dict[str, Any]:
        dist: dict[str, Any] = {"nullspace_residual_max": None, "residual_rows": 0}
        if self.use_residual:
            dist["nullspace_residual_max"] = self.res_max
            dist["residual_rows"] = self.res_count
        elif "ctrl.nullspace_residual" in self.has:
            dist["nullspace_residual_max"] = self.abs_res_max
        if "ctrl.alloc.mode" in self.has and n:
            dist["mode_fraction"] = {v: float(c) / n for v, c in sorted(self.modes.items())}
        return dist


# ---- pass 2: the figures that need the slip rows -----------------------------------------------

class _EventTimes:
    """The times of the rows where the slip events start and end (read as the rows pass)."""

    def __init__(self, events: list[dict[str, Any]], n: int) -> None:
        self.need = sorted({i for e in events for i in e["_ab"] if i < n})
        self.t_at: dict[int, float] = {}

    def add(self, r0: int, t: np.ndarray) -> None:
        for i in self.need:
            if r0 <= i < r0 + t.size:
                self.t_at[i] = float(t[i - r0])

    def timed(self, events: list[dict[str, Any]], n: int, t_last: float) -> list[dict[str, Any]]:
        """The events with their start and end times, in order of start (then wheel, axis)."""
        for e in events:
            a, b = e.pop("_ab")
            e["t_start_s"] = self.t_at[a]
            e["t_end_s"] = self.t_at[b] if b < n else t_last
        events.sort(key=lambda e: (e["t_start_s"], WHEELS.index(e["wheel"]), e["axis"]))
        return events


class _SlipTime:
    """Per wheel Σ Δt over its slip rows, Δt = t[i+1] - t[i] (0 for the last row)."""

    def __init__(self, wheel_runs: Mapping[str, list[tuple[int, int]]]) -> None:
        self.wheel_runs = wheel_runs
        self.seconds = {w: 0.0 for w in WHEELS}

    def add(self, r0: int, t: np.ndarray, head: Mapping[str, np.ndarray] | None) -> None:
        t_next = float(head["t"][0]) if head is not None else float(t[-1])
        dt = np.diff(t, append=t_next)
        for w in WHEELS:
            ws = _in_runs(self.wheel_runs[w], r0, t.size)
            if ws.any():
                self.seconds[w] += float(np.sum(dt[ws]))


class _EstimationErrors:
    """``estimation``: n̂, λ̂ against the truth of the same state and torque, per phase, and
    against the hold's mean truth (the module docstring)."""

    def __init__(self, scenario: Scenario, n: int) -> None:
        from rovertrac.distribution import AllocationOptions

        spec = scenario.spec
        self.n = n
        self.hold_s = spec.sim.physics_per_control * spec.sim.dt_s
        self.rows = EstimationRows(spec, n)
        self.params, self.torque_limit = scenario.params, spec.controller.torque_limit_Nm
        self.steer_thr = AllocationOptions().steer_threshold
        p = scenario.params
        self.floor = REL_FLOOR_FRACTION * (p.inertia.mr + 6.0 * p.inertia.mw) * p.inertia.gu / 6.0
        self.blocks = {ph: _EstBlock(True) for ph in PHASES}
        self.hold_mean = _EstBlock(False)

    def add(self, ch: Mapping[str, np.ndarray], r0: int, t: np.ndarray, slip_runs: list[tuple[int, int]]) -> None:
        m = t.size

        def col(name: str) -> np.ndarray:
            return _col(ch, m, name)

        # the rows (EstimationRows) and the baselines of the skill figures
        valid, eslip = self.rows.choose(r0, t, col, slip_runs)
        dp = np.abs(col("meas.steer.FL"))
        masks = {"all": valid & ~eslip, "straight": valid & ~eslip & (dp < self.steer_thr),
                 "turning": valid & ~eslip & (dp >= self.steer_thr), "slip": valid & eslip}
        base = estimation_baselines(self.params, col, m, self.torque_limit)

        def stack(fmt: str) -> np.ndarray:
            return np.stack([_col(ch, m, fmt.format(w=w)) for w in WHEELS], axis=1)

        est = (stack("ctrl.n_hat.{w}"), stack("ctrl.lambda_hat.long_{w}"),
               np.stack([_col(ch, m, "ctrl.lambda_hat.lat_front"), _col(ch, m, "ctrl.lambda_hat.lat_centre")], axis=1))

        def truths(s: str) -> tuple:
            return (stack(f"truth.{s}.{{w}}.normal"), stack(f"truth.{s}.{{w}}.long"),
                    np.stack([_col(ch, m, f"truth.{s}.FL.lat") + _col(ch, m, f"truth.{s}.FR.lat"),
                              _col(ch, m, f"truth.{s}.CL.lat") + _col(ch, m, f"truth.{s}.CR.lat")], axis=1))

        tf = truths("force")
        for ph, mk in masks.items():
            self.blocks[ph].add(est, tf, mk, base)
        self.hold_mean.add(est, truths("force_f"), masks["all"], base)

    def section(self, scenario: Scenario, plant: Any) -> dict[str, Any]:
        spec = scenario.spec
        est: dict[str, Any] = {
            "truth": ("truth.force: the contact force of the first physics step of the hold interval that the row's "
                      "torque drives, solved at the state the controller measured with that torque (the same state and "
                      f"torque as the estimate); hold_mean_truth: against truth.force_f, the mean over the "
                      f"{spec.sim.physics_per_control} physics steps ({self.hold_s:g} s) of that hold interval"),
            "truth_step": "the first physics step of the row's hold (output.truth_filter_s >= one hold is enforced)",
            "excluded": (f"the last row (no hold), rows before every wheel has touched down for a whole hold and rows "
                         f"with t < {self.hold_s:g} s (one hold: the first physics step), rows with a wheel out of "
                         "contact at the truth's step; slip rows only in phase 'slip'"),
            "rows": self.rows.describe(),
            "baselines": {"normal": "each wheel's static load k of (5.15) (lambda = 0, tau = 0)",
                          "longitudinal": "delivered torque over the wheel radius (cmd.tau_wheels within the torque limit) / Rw",
                          "lateral": "the axle's static-load share of m_total * meas.accel.y (body lateral balance)"},
            "rel_floor_N": self.floor,
            # the plant's own per-step truth filter (truth()'s force_wheel_filtered), whose ring the hold truth reads
            "plant_filter": force_filter_description(plant),
            "steer_threshold_rad": self.steer_thr,
            "estimator": getattr(spec.controller, "estimator", None),
        }
        main = self.blocks["all"].value(self.floor)
        est.update({k: main[k] for k in ("normal", "longitudinal", "lateral", "per_wheel", "per_axle_lateral")})
        est["samples_no_slip"] = main["samples"]
        est["phases"] = {ph: b.value(self.floor) for ph, b in self.blocks.items()}
        est["hold_mean_truth"] = self.hold_mean.value(self.floor)
        return est


_ACCEL_COLUMNS = ("t", "meas.yaw", "meas.base_vel.x", "meas.base_vel.y")


class _AccelBeforeSlip:
    """``max_accel_before_slip_mps2``: the maximum of the body's forward acceleration (the measured
    base velocity on the heading, ``np.gradient`` of the whole run, a 0.1 s moving average) before
    the first slip event starts, over the whole run when there is none. Each chunk is
    differentiated with ``halo`` rows of its neighbours, so that its values are the whole run's."""

    def __init__(self, n: int, has: set[str], rate_hz: float, uniform: bool, first_row: int | None) -> None:
        self.n, self.uniform, self.first_row = n, uniform, first_row
        self.win = max(1, int(round(0.1 * rate_hz)))
        self.halo = self.win + 2
        self.on = n >= 3 and "meas.base_vel.x" in has
        self.value = None

    def add(self, ch: Mapping[str, np.ndarray], r0: int, t: np.ndarray, head: Mapping[str, np.ndarray] | None,
            prev: Mapping[str, np.ndarray] | None, t_at: Mapping[int, float]) -> None:
        if not self.on:
            return
        m = t.size
        parts = [x for x in (prev, {k: ch[k] for k in _ACCEL_COLUMNS if k in ch}, head) if x]
        ext = {k: np.concatenate([np.asarray(x[k], float) if k in x else np.full(len(x["t"]), np.nan)
                                  for x in parts]) for k in _ACCEL_COLUMNS}
        off = 0 if prev is None else len(prev["t"])
        v = np.cos(ext["meas.yaw"]) * ext["meas.base_vel.x"] + np.sin(ext["meas.yaw"]) * ext["meas.base_vel.y"]
        g = _gradient(v, ext["t"], self.uniform, first=r0 - off == 0,
                      last=r0 + m + (0 if head is None else len(head["t"])) == self.n)
        a = moving_average(g, self.win)[off:off + m]
        if self.first_row is None:
            self.value = _cmax(self.value, a)
        else:
            ft = t_at.get(self.first_row)
            if ft is None and self.first_row >= r0 + m:  # the first slip is later: every row counts
                self.value = _cmax(self.value, a)
            elif ft is not None:
                self.value = _cmax(self.value, a[t < ft])


def _chunks_with_halo(src: "_Source", halo: int, names: tuple[str, ...]):
    """(first row, chunk, the first ``halo`` rows after it or None, the last ``halo`` rows before
    it or None) of each chunk of ``src``, in order; of the neighbours only the columns ``names``.
    A chunk is yielded once ``halo`` rows after it are read."""
    queue: deque = deque()  # (first row, chunk) read but not yielded yet
    prev_tail: dict[str, np.ndarray] | None = None

    def head_of(chunks) -> dict[str, np.ndarray] | None:
        parts = [c for _, c in chunks]
        if not parts:
            return None
        return {k: np.concatenate([np.asarray(c[k]) for c in parts])[:halo] for k in names if k in parts[0]}

    def pop():
        nonlocal prev_tail
        r0, c = queue.popleft()
        item = (r0, c, head_of(queue), prev_tail)
        prev_tail = {k: (np.concatenate([prev_tail[k], c[k]]) if prev_tail else np.asarray(c[k]))[-halo:]
                     for k in names if k in c}
        return item

    rows_read = 0
    for ch in src:
        queue.append((rows_read, ch))
        rows_read += len(ch["t"])
        while len(queue) > 1 and sum(len(c["t"]) for _, c in list(queue)[1:]) >= halo:
            yield pop()
    while queue:
        yield pop()


def _run_section(scenario: Scenario, *, status: str, reason: str, n: int, sim_t: float, wall_s: float,
                 delay_steps: int) -> dict[str, Any]:
    """The summary's head: status, what ran, and ``sim`` (steps, rates, wall time)."""
    spec = scenario.spec
    return {
        "status": status,
        "reason": reason,
        "scenario": scenario.name,
        "variant": scenario.variant,
        "plant": spec.plant,
        "controller": {"tracking": spec.controller.tracking, "distribution": spec.controller.distribution,
                       "observer": spec.controller.observer},
        "sim": {"duration_s": sim_t, "steps": int(n), "physics_steps": int(max(n - 1, 0) * spec.sim.physics_per_control),
                "dt_s": spec.sim.dt_s, "control_rate_hz": spec.sim.control_rate_hz, "seed": spec.sim.seed,
                "sensor_delay_s": delay_steps / spec.sim.control_rate_hz,
                "wall_s": float(wall_s), "realtime_factor": (sim_t / wall_s) if wall_s > 0 else None},
    }


def summarize(scenario: Scenario, cols: Mapping[str, np.ndarray], *, status: str, reason: str, wall_s: float,
              plant: Any = None, delay_steps: int = 0, chunk_rows: int = CHUNK_ROWS,
              fault_events: list | None = None) -> dict[str, Any]:
    """The ``summary.json`` dict of one run (see the module docstring for every definition).

    ``cols`` is read in chunks of ``chunk_rows`` rows (a :class:`sil.data.tables.Timeseries`: in
    batches from its file), twice: the tracking and traction figures and the slip events, then
    the figures that need the slip rows (estimation, slip time, acceleration before the first
    slip). Memory does not grow with the run's length. Sums are accumulated chunk by chunk, so
    the RMS and mean figures may differ from one sum over the whole run in the last bits
    (relative ~1e-15; up to ~2e-12 where a figure is a small difference of large sums, e.g. an
    RMS of the dynamic part; a file's chunks follow its row groups, which grow with a run beyond
    ~800 s of case 1); maxima, minima, counts and event times are the same."""
    spec = scenario.spec
    out_spec = spec.output
    src = _Source(cols, chunk_rows)
    n, has = src.n, src.has
    ideal = spec.plant == "ideal"
    thr, tmin = out_spec.slip_threshold_mps, out_spec.slip_min_duration_s
    # pass 1: tracking, traction, distribution, the slip events
    grid, error, slips = _TimeGrid(), _OutputError(out_spec.settle_s), _SlipRuns(ideal, thr, tmin)
    ratios, alloc = _TractionRatios(), _Allocation(scenario.params, has, n)
    r0 = 0
    for ch in src:
        t = np.asarray(ch["t"], float)
        grid.add(t)
        error.add(ch, t)
        slips.add(ch, r0, t)
        ratios.add(ch, t.size)
        alloc.add(ch, r0, t.size)
        r0 += t.size
    t_last = grid.t_last
    sim_t = t_last if n else 0.0
    events, wheel_runs = slips.events(n, t_last)
    all_runs = [r for w in WHEELS for r in wheel_runs[w]]
    # pass 2: estimation, slip time, forward acceleration before the first slip
    times, slip_time, estimation = _EventTimes(events, n), _SlipTime(wheel_runs), _EstimationErrors(scenario, n)
    accel = _AccelBeforeSlip(n, has, spec.sim.control_rate_hz, grid.uniform,
                             min((e["_ab"][0] for e in events), default=None))
    for r0, ch, head, prev in _chunks_with_halo(src, accel.halo, _ACCEL_COLUMNS):
        t = np.asarray(ch["t"], float)
        times.add(r0, t)
        slip_time.add(r0, t, head)
        estimation.add(ch, r0, t, all_runs)
        accel.add(ch, r0, t, head, prev, times.t_at)
    events = times.timed(events, n, t_last)
    summary = _run_section(scenario, status=status, reason=reason, n=n, sim_t=sim_t, wall_s=wall_s,
                           delay_steps=delay_steps)
    summary["tracking"] = error.section()
    summary["traction"] = {
        "normal_force_source": ("true contact forces" if ratios.normal_source(has) == "truth" else
                                "estimated n̂ (5.64)-(5.70): the plant has no normal forces"),
        "ratio_long_rms": ratios.pool_long.value() if n else None,
        "ratio_lat_rms": ratios.pool_lat.value() if n else None,
        "utilization_peak": ratios.util_peak if n else None,
        "slip_events": events,
        "first_slip_t_s": events[0]["t_start_s"] if events else None,
        "slip_definition": (f"utilisation F/(mu N) > 1 (the ideal plant cannot slip) for >= {tmin:g} s" if ideal else
                            f"|true contact slip velocity| > {thr:g} m/s for >= {tmin:g} s; lateral only where mu_lat > 0"
                            + ("; longitudinal on soil: |slip ratio| beyond the slip where DP/W reaches 95 % of its "
                               "peak at the wheel's load (soil.slip_limit)" if spec.terrain.soil.model == "bekker" else "")),
        "max_accel_before_slip_mps2": accel.value,
        "per_wheel": ratios.per_wheel(n, slip_time.seconds),
    }
    summary["estimation"] = estimation.section(scenario, plant)
    summary["distribution"] = alloc.section(n)
    from sil.run.adaptive_metrics import adaptive_summary  # faults, detector, friction estimates

    ad = adaptive_summary(scenario, cols, fault_events, events)
    if ad is not None:
        summary["adaptive"] = ad
    return summary


def nullspace_residual(params: RoverParams, q_rows: np.ndarray, tau_null_rows: np.ndarray) -> np.ndarray:
    """|Br1(q) W τa| [N m] per row: the part of the allocator's torque that reaches the tracking
    dynamics on Q1 (3.8). Zero by Prop. 6.1 (ker Br2 ⊆ ker Br1). ``q_rows`` (n, 7) Q1
    coordinates, ``tau_null_rows`` (n, s) thesis order, s = 7 or 8; NaN where a row is not finite.

    The rows' matrices are stacked and multiplied in one ``matmul`` each, which runs the same
    BLAS product per row as ``Nᵀ Jᵀ B̂ τ`` of one row does (the same values, bit for bit)."""
    q_rows = np.asarray(q_rows, float)
    tn = np.asarray(tau_null_rows, float)
    B_hat = input_matrix(tn.shape[1])
    out = np.full(len(q_rows), np.nan)
    ok = np.flatnonzero(np.isfinite(q_rows).all(axis=1) & np.isfinite(tn).all(axis=1))
    if ok.size:
        q = q_rows[ok]
        NT, JT = np.swapaxes(null_basis_rows(params, q), 1, 2), np.swapaxes(inclusion_jacobian_rows(params, q), 1, 2)
        Br = NT @ JT @ B_hat  # (3.8), (n, 2, s)
        out[ok] = np.max(np.abs(Br @ tn[ok][:, :, None]), axis=(1, 2))
    return out
