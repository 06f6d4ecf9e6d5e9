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

import numpy as np

from rovertrac.model.full import input_matrix
from rovertrac.model.tracking import Q_NAMES, inclusion_jacobian, null_basis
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
    return [k for k in names if k in want or k.startswith("ctrl.tau_null_thesis.")]



class _Source:
    """The columns of a run as consecutive chunks of at most ``rows`` rows (a run folder's
    ``timeseries.parquet`` read one row group at a time, or slices of in-memory arrays);
    iterable more than once."""

    def __init__(self, cols: Mapping[str, np.ndarray], rows: int) -> None:
        self.cols, self.rows = cols, max(3, int(rows))
        self.path = getattr(cols, "path", None) if hasattr(cols, "num_rows") else None
        self.names = _needed(list(cols))
        self.has = set(self.names)
        if self.path is not None:
            self.n = int(cols.num_rows)
        else:
            self.n = len(cols["t"]) if "t" in cols else 0

    def __iter__(self):
        if not self.n:
            return
        if self.path is not None:
            import pyarrow.parquet as pq

            from sil.data.tables import _to_numpy

            # one row group at a time (split to `rows`), without pre-buffering: with it, with
            # iter_batches or with several row groups per read, pyarrow's resident memory grows
            # with the rows read
            pf = pq.ParquetFile(self.path, pre_buffer=False)
            for g in range(pf.num_row_groups):
                table = pf.read_row_group(g, columns=self.names, use_threads=False)
                for a in range(0, table.num_rows, self.rows):
                    part = table.slice(a, self.rows)
                    yield {name: _to_numpy(part.column(name)) for name in part.column_names}
                del table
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
    true² and the count of the rows of the mask where both are finite."""

    __slots__ = ("sdd", "sd", "stt", "k")

    def __init__(self) -> None:
        self.sdd = self.sd = self.stt = 0.0
        self.k = 0

    def add(self, est: np.ndarray, true: np.ndarray, mask: np.ndarray) -> None:
        est, true = np.asarray(est, float), np.asarray(true, float)
        if est.ndim == 1:
            est, true = est[:, None], true[:, None]
        ok = mask[:, None] & np.isfinite(est) & np.isfinite(true)
        if not ok.any():
            return
        d = (est - true)[ok]
        tt = true[ok]
        self.sdd += float(np.sum(d * d))
        self.sd += float(np.sum(d))
        self.stt += float(np.sum(tt ** 2))
        self.k += int(ok.sum())

    def value(self, rel_floor_N: float) -> dict[str, Any]:
        if not self.k:
            return {"rmse_N": None, "bias_N": None, "rel_rmse": None, "rms_true_N": None, "samples": 0,
                    "rel_rmse_na": "no samples"}
        rmse = float(np.sqrt(self.sdd / self.k))
        rms_true = float(np.sqrt(self.stt / self.k))
        out = {"rmse_N": rmse, "bias_N": self.sd / self.k, "rms_true_N": rms_true, "samples": self.k}
        if rms_true > rel_floor_N and rms_true > 0.0:
            out["rel_rmse"] = rmse / rms_true
        else:
            out["rel_rmse"] = None
            out["rel_rmse_na"] = (f"not applicable: rms of the true force {rms_true:.3g} N is below the floor "
                                  f"{rel_floor_N:.3g} N (REL_FLOOR_FRACTION of a static wheel load)")
        return out


class _EstBlock:
    """One phase's estimation figures (:func:`estimation_metrics`' ``block``), accumulated."""

    def __init__(self, per_wheel: bool) -> None:
        self.per_wheel = per_wheel
        self.pooled = {"normal": _Est(), "longitudinal": _Est(), "lateral": _Est()}
        self.wheel = {w: {"normal": _Est(), "longitudinal": _Est()} for w in WHEELS} if per_wheel else {}
        self.axle = {a: _Est() for a in ("front", "centre")} if per_wheel else {}
        self.samples = 0

    def add(self, est: tuple, truth: tuple, mask: np.ndarray) -> None:
        nh, lh, ah = est
        nt, lt, at = truth
        self.pooled["normal"].add(nh, nt, mask)
        self.pooled["longitudinal"].add(lh, lt, mask)
        self.pooled["lateral"].add(ah, at, mask)
        self.samples += int(mask.sum())
        for j, w in enumerate(self.wheel):
            self.wheel[w]["normal"].add(nh[:, j], nt[:, j], mask)
            self.wheel[w]["longitudinal"].add(lh[:, j], lt[:, j], mask)
        for j, a in enumerate(self.axle):
            self.axle[a].add(ah[:, j], at[:, j], mask)

    def value(self, floor: float) -> dict[str, Any]:
        out = {k: v.value(floor) for k, v in self.pooled.items()}
        out["samples"] = self.samples
        if self.per_wheel:
            out["per_wheel"] = {w: {k: v.value(floor) for k, v in d.items()} for w, d in self.wheel.items()}
            out["per_axle_lateral"] = {a: v.value(floor) for a, v in self.axle.items()}
        return out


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


def summarize(scenario: Scenario, cols: Mapping[str, np.ndarray], *, status: str, reason: str, wall_s: float,
              plant: Any = None, delay_steps: int = 0, chunk_rows: int = CHUNK_ROWS) -> dict[str, Any]:
    """The ``summary.json`` dict of one run (see the module docstring for every definition).

    ``cols`` is read in chunks of ``chunk_rows`` rows (a :class:`sil.data.tables.Timeseries`: in
    batches from its file), twice: the tracking and traction figures and the slip events, then
    the figures that need the slip rows (estimation, slip time, acceleration before the first
    slip). Memory does not grow with the run's length. Sums are accumulated chunk by chunk, so
    the RMS and mean figures may differ from one sum over the whole run in the last bits
    (relative ~1e-15); maxima, minima, counts and event times are the same."""
    spec = scenario.spec
    out_spec = spec.output
    src = _Source(cols, chunk_rows)
    n, has = src.n, src.has
    ideal = spec.plant == "ideal"
    thr, tmin = out_spec.slip_threshold_mps, out_spec.slip_min_duration_s
    # ---- pass 1: tracking, traction, distribution, the slip events
    e_max = e_after = None
    e_rms = _Rms()
    runs = {(w, ax): _Runs(tmin) for w in WHEELS for ax in ("long", "lat")}
    wr = {w: {"long": _Rms(), "lat": _Rms(), "util": None, "nmin": None, "nmax": None, "contact": 0} for w in WHEELS}
    pool_long, pool_lat = _Rms(), _Rms()
    util_peak = None
    sources: set[str] = set()  # sil.data.derived.normal_source of each chunk
    t_last = 0.0
    dt0: float | None = None
    uniform = True
    t_prev: float | None = None
    tn = sorted((k for k in has if k.startswith("ctrl.tau_null_thesis.")), key=lambda k: int(k.rsplit(".", 1)[1]))
    qk = [k if k in has else OLD_COLUMN.get(k, k) for k in (f"ctrl.q.{l}" for l in Q_NAMES)]  # Q1 (3.41)-(3.45)
    use_residual = bool(tn) and all(k in has for k in qk) and n > 0
    res_rows = np.unique(np.linspace(0, n - 1, min(n, 2000)).astype(int)) if use_residual else np.zeros(0, int)
    res_max, res_count = None, 0
    abs_res_max = None
    modes: dict[str, int] = {}
    r0 = 0
    for ch in src:
        t = np.asarray(ch["t"], float)
        m = t.size
        t_last = float(t[-1])
        # the spacing test of np.gradient over the whole run (diff of t all equal to the first)
        tx = t if t_prev is None else np.concatenate([[t_prev], t])
        if tx.size >= 2:
            d = np.diff(tx)
            if dt0 is None:
                dt0 = float(d[0])
            uniform = uniform and bool(np.all(d == dt0))
        t_prev = float(t[-1])

        def col(name: str) -> np.ndarray:
            v = ch.get(name)
            return np.asarray(v, float) if v is not None else np.full(m, np.nan)

        if "e_norm" in ch:
            en = col("e_norm")
        elif "ctrl.y.x" in ch and "ctrl.y_d.x" in ch:
            en = np.hypot(ch["ctrl.y_d.x"] - ch["ctrl.y.x"], ch["ctrl.y_d.y"] - ch["ctrl.y.y"])
        else:
            en = np.full(m, np.nan)
        e_max = _cmax(e_max, en)
        e_rms.add(en)
        e_after = _cmax(e_after, en[t >= out_spec.settle_s])
        for w in WHEELS:
            lat_ok = np.nan_to_num(col(f"mu.{w}.lat")) > 0
            for axis in ("long", "lat"):
                if ideal:
                    mask = np.nan_to_num(col(f"util.{w}.{axis}")) > 1.0
                else:
                    mask = np.abs(np.nan_to_num(col(f"truth.slip.{w}.{axis}"))) > thr
                    if axis == "long" and f"soil.slip_limit.{w}" in ch:  # on soil: slip beyond the DP–slip knee
                        lim = col(f"soil.slip_limit.{w}")
                        on = np.isfinite(lim)
                        mask = np.where(on, np.abs(np.nan_to_num(col(f"truth.soil_slip.{w}"))) > np.nan_to_num(lim), mask)
                if axis == "lat":
                    mask &= lat_ok
                runs[(w, axis)].add(r0, t, mask)
            contact = col(f"truth.contact.{w}") > 0.5
            N = col(f"truth.force_f.{w}.normal")
            acc = wr[w]
            rl = col(f"ratio.{w}.long")
            acc["long"].add(rl)
            acc["lat"].add(np.where(lat_ok, col(f"ratio.{w}.lat"), np.nan))
            u = col(f"util.{w}")
            acc["util"] = _cmax(acc["util"], u)
            util_peak = _cmax(util_peak, u)
            acc["nmin"] = _cmin(acc["nmin"], np.where(contact, N, np.nan))
            acc["nmax"] = _cmax(acc["nmax"], np.where(contact, N, np.nan))
            acc["contact"] += int(contact.sum())
            pool_long.add(rl)
        for c in ("ratio.front.lat", "ratio.centre.lat"):
            pool_lat.add(col(c))
        sources.add(normal_source(ch))
        if use_residual:
            rows = res_rows[(res_rows >= r0) & (res_rows < r0 + m)] - r0
            if rows.size:
                r = nullspace_residual(scenario.params, np.stack([ch[k][rows] for k in qk], axis=1),
                                       np.stack([ch[k][rows] for k in tn], axis=1))
                res_max = _cmax(res_max, r)
                res_count += int(np.isfinite(r).sum())
        elif "ctrl.nullspace_residual" in ch:
            abs_res_max = _cmax(abs_res_max, np.abs(col("ctrl.nullspace_residual")))
        mode = ch.get("ctrl.alloc.mode")
        if mode is not None:
            vals, counts = np.unique(np.asarray(mode, dtype=str), return_counts=True)
            for v, c in zip(vals, counts):
                modes[str(v)] = modes.get(str(v), 0) + int(c)
        r0 += m
    sim_t = t_last if n else 0.0
    summary: dict[str, Any] = {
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
    summary["tracking"] = {"output_error_max_m": e_max, "output_error_rms_m": e_rms.value(),
                           "output_error_max_after_settle_m": e_after, "settle_s": out_spec.settle_s}
    events: list[dict[str, Any]] = []
    wheel_runs: dict[str, list[tuple[int, int]]] = {}
    for w in WHEELS:
        wheel_runs[w] = []
        for axis in ("long", "lat"):
            for a, b in runs[(w, axis)].finish(n, t_last):
                events.append({"wheel": w, "axis": axis, "t_start_s": None, "t_end_s": None, "_ab": (a, b)})
                wheel_runs[w].append((a, b))
    all_runs = [r for w in WHEELS for r in wheel_runs[w]]
    # the event times t[a], t[b] (or the last time): read in pass 2 (the starts are in runs' order)
    # ---- pass 2: estimation, slip time, forward acceleration before the first slip
    hold_s = spec.sim.physics_per_control * spec.sim.dt_s
    window_s = hold_s if spec.plant == "ideal" else max(float(out_spec.truth_filter_s), hold_s)
    from rovertrac.distribution import AllocationOptions

    steer_thr = AllocationOptions().steer_threshold
    p = scenario.params
    floor = REL_FLOOR_FRACTION * (p.inertia.mr + 6.0 * p.inertia.mw) * p.inertia.gu / 6.0
    blocks = {ph: _EstBlock(True) for ph in PHASES}
    hold_mean = _EstBlock(False)
    slip_time = {w: 0.0 for w in WHEELS}
    need_t = sorted({i for e in events for i in e["_ab"] if i < n})
    t_at: dict[int, float] = {}
    first_idx = min((e["_ab"][0] for e in events), default=None)
    rate = spec.sim.control_rate_hz
    win = max(1, int(round(0.1 * rate)))
    halo = win + 2
    accel_ok = n >= 3 and "meas.base_vel.x" in has
    a_before = None
    fa_cols = ("t", "meas.yaw", "meas.base_vel.x", "meas.base_vel.y")
    prev_tail: dict[str, np.ndarray] | None = None  # the last `halo` rows before the chunk

    def process(r0: int, ch: dict[str, np.ndarray], head: dict[str, np.ndarray] | None,
                prev: dict[str, np.ndarray] | None) -> None:
        """Pass 2 on one chunk (rows r0..), with the `halo` rows before (``prev``) and after it (``head``)."""
        nonlocal a_before
        t = np.asarray(ch["t"], float)
        m = t.size

        def col(name: str) -> np.ndarray:
            v = ch.get(name)
            return np.asarray(v, float) if v is not None else np.full(m, np.nan)

        for i in need_t:
            if r0 <= i < r0 + m:
                t_at[i] = float(t[i - r0])
        slip = _in_runs(all_runs, r0, m)
        # slip time: Σ Δt over the wheel's slip rows, Δt = t[i+1] - t[i] (0 for the last row)
        t_next = float(head["t"][0]) if head is not None else float(t[-1])
        dt = np.diff(t, append=t_next)
        for w in WHEELS:
            ws = _in_runs(wheel_runs[w], r0, m)
            if ws.any():
                slip_time[w] += float(np.sum(dt[ws]))
        # estimation
        contact_all = np.ones(m, bool)
        for w in WHEELS:
            contact_all &= col(f"truth.contact.{w}") > 0.5
        valid = contact_all & (t >= window_s - 1e-9)
        if r0 + m == n:
            valid[-1] = False
        dp = np.abs(col("meas.steer.FL"))
        masks = {"all": valid & ~slip, "straight": valid & ~slip & (dp < steer_thr),
                 "turning": valid & ~slip & (dp >= steer_thr), "slip": valid & slip}

        def stack(fmt: str) -> np.ndarray:
            return np.stack([col(fmt.format(w=w)) for w in WHEELS], axis=1)

        est = (stack("ctrl.n_hat.{w}"), stack("ctrl.lambda_hat.long_{w}"),
               np.stack([col("ctrl.lambda_hat.lat_front"), col("ctrl.lambda_hat.lat_centre")], axis=1))

        def truths(s: str) -> tuple:
            return (stack(f"truth.{s}.{{w}}.normal"), stack(f"truth.{s}.{{w}}.long"),
                    np.stack([col(f"truth.{s}.FL.lat") + col(f"truth.{s}.FR.lat"),
                              col(f"truth.{s}.CL.lat") + col(f"truth.{s}.CR.lat")], axis=1))

        tf = truths("force")
        for ph, mk in masks.items():
            blocks[ph].add(est, tf, mk)
        hold_mean.add(est, truths("force_f"), masks["all"])
        # forward acceleration (forward_accel) on the chunk with `halo` rows of its neighbours
        if accel_ok:
            parts = [x for x in (prev, {k: ch[k] for k in fa_cols if k in ch}, head) if x]
            ext = {k: np.concatenate([np.asarray(x[k], float) if k in x else np.full(len(x["t"]), np.nan)
                                      for x in parts]) for k in fa_cols}
            off = 0 if prev is None else len(prev["t"])
            v = np.cos(ext["meas.yaw"]) * ext["meas.base_vel.x"] + np.sin(ext["meas.yaw"]) * ext["meas.base_vel.y"]
            g = _gradient(v, ext["t"], uniform, first=r0 - off == 0,
                          last=r0 + m + (0 if head is None else len(head["t"])) == n)
            a = moving_average(g, win)[off:off + m]
            if first_idx is None:
                a_before = _cmax(a_before, a)
            else:
                ft = t_at.get(first_idx)
                if ft is None and first_idx >= r0 + m:  # the first slip is later: every row counts
                    a_before = _cmax(a_before, a)
                elif ft is not None:
                    a_before = _cmax(a_before, a[t < ft])

    queue: deque = deque()  # (first row, chunk) read but not processed yet

    def head_of(chunks) -> dict[str, np.ndarray] | None:
        """The first `halo` rows after a chunk (from the chunks queued behind it)."""
        parts = [c for _, c in chunks]
        if not parts:
            return None
        return {k: np.concatenate([np.asarray(c[k]) for c in parts])[:halo] for k in fa_cols if k in parts[0]}

    def pop() -> None:
        nonlocal prev_tail
        r0, c = queue.popleft()
        process(r0, c, head_of(queue), prev_tail)
        prev_tail = {k: (np.concatenate([prev_tail[k], c[k]]) if prev_tail else np.asarray(c[k]))[-halo:]
                     for k in fa_cols if k in c}

    rows_read = 0
    for ch in src:  # a chunk is processed once `halo` rows after it are read
        queue.append((rows_read, ch))
        rows_read += len(ch["t"])
        while len(queue) > 1 and sum(len(c["t"]) for _, c in list(queue)[1:]) >= halo:
            pop()
    while queue:
        pop()
    for e in events:
        a, b = e.pop("_ab")
        e["t_start_s"] = t_at[a]
        e["t_end_s"] = t_at[b] if b < n else t_last
    events.sort(key=lambda e: (e["t_start_s"], WHEELS.index(e["wheel"]), e["axis"]))
    first = events[0]["t_start_s"] if events else None
    per_wheel: dict[str, Any] = {}
    for w in WHEELS:
        acc = wr[w]
        per_wheel[w] = {
            "ratio_long_rms": acc["long"].value(),
            "ratio_lat_rms": acc["lat"].value(),
            "utilization_peak": acc["util"],
            "slip_time_s": slip_time[w] if n else 0.0,
            "normal_min_N": acc["nmin"],
            "normal_max_N": acc["nmax"],
            "contact_fraction": float(acc["contact"] / n) if n else None,
        }
    # sil.data.derived.normal_source of the whole run: "truth" if one chunk has a finite true normal
    # force, else what every chunk says (the same columns in each)
    src_name = (("truth" if "truth" in sources else "estimate") if sources else
                normal_source({k: np.zeros(0) for k in has}))
    summary["traction"] = {
        "normal_force_source": ("true contact forces" if src_name == "truth" else
                                "estimated n̂ (5.64)-(5.70): the plant has no normal forces"),
        "ratio_long_rms": pool_long.value() if n else None,
        "ratio_lat_rms": pool_lat.value() if n else None,
        "utilization_peak": util_peak if n else None,
        "slip_events": events,
        "first_slip_t_s": first,
        "slip_definition": (f"utilisation F/(mu N) > 1 (the ideal plant cannot slip) for >= {tmin:g} s" if ideal else
                            f"|true contact slip velocity| > {thr:g} m/s for >= {tmin:g} s; lateral only where mu_lat > 0"
                            + ("; longitudinal on soil: |slip ratio| beyond the slip where DP/W reaches 95 % of its "
                               "peak at the wheel's load (soil.slip_limit)" if spec.terrain.soil.model == "bekker" else "")),
        "max_accel_before_slip_mps2": a_before,
        "per_wheel": per_wheel,
    }
    est: dict[str, Any] = {
        "truth": ("truth.force: the contact force of the first physics step of the hold interval that the row's "
                  "torque drives, solved at the state the controller measured with that torque (the same state and "
                  f"torque as the estimate); hold_mean_truth: against truth.force_f, the mean over the "
                  f"{spec.sim.physics_per_control} physics steps ({hold_s:g} s) of that hold interval"),
        "excluded": (f"the last row (no hold), rows with t < {window_s:g} s (first physics step, truth ring filling), "
                     "rows with a wheel out of contact; slip rows only in phase 'slip'"),
        "rel_floor_N": floor,
        # the plant's own per-step truth filter (truth()'s force_wheel_filtered), whose ring the hold truth reads
        "plant_filter": force_filter_description(plant),
        "steer_threshold_rad": steer_thr,
        "estimator": getattr(spec.controller, "estimator", None),
    }
    main = blocks["all"].value(floor)
    est.update({k: main[k] for k in ("normal", "longitudinal", "lateral", "per_wheel", "per_axle_lateral")})
    est["samples_no_slip"] = main["samples"]
    est["phases"] = {ph: b.value(floor) for ph, b in blocks.items()}
    est["hold_mean_truth"] = hold_mean.value(floor)
    summary["estimation"] = est
    dist: dict[str, Any] = {"nullspace_residual_max": None, "residual_rows": 0}
    if use_residual:
        dist["nullspace_residual_max"] = res_max
        dist["residual_rows"] = res_count
    elif "ctrl.nullspace_residual" in has:
        dist["nullspace_residual_max"] = abs_res_max
    if "ctrl.alloc.mode" in has and n:
        dist["mode_fraction"] = {v: float(c) / n for v, c in sorted(modes.items())}
    summary["distribution"] = dist
    return summary


def nullspace_residual(params: RoverParams, q_rows: np.ndarray, tau_null_rows: np.ndarray) -> np.ndarray:
    """|Br1(q) W τa| [N m] per row: the part of the allocator's torque that reaches the tracking
    dynamics on Q1 (3.8). Zero by Prop. 6.1 (ker Br2 ⊆ ker Br1). ``q_rows`` (n, 7) Q1
    coordinates, ``tau_null_rows`` (n, s) thesis order, s = 7 or 8."""
    q_rows = np.asarray(q_rows, float)
    tn = np.asarray(tau_null_rows, float)
    B_hat = input_matrix(tn.shape[1])
    out = np.full(len(q_rows), np.nan)
    for i, (q, t) in enumerate(zip(q_rows, tn)):
        if np.all(np.isfinite(q)) and np.all(np.isfinite(t)):
            Br = null_basis(params, q).T @ inclusion_jacobian(params, q).T @ B_hat  # (3.8)
            out[i] = float(np.max(np.abs(Br @ t)))
    return out


