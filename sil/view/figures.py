"""Figures of a run or a comparison (matplotlib, Agg backend), rebuilt from the Parquet files.

:func:`write_figures` makes ``figures/*.png`` in a run folder (``timeseries.parquet`` +
``summary.json``) or a compare folder (one such subfolder per variant, overlaid):

* ``tracking_error.png`` — the output error |e| = |y − y_d| [m] over time (the thesis' tracking
  figures, Ch. 4/5), slip-event starts marked;
* ``normal_forces.png`` — per wheel, the estimated normal force n̂ (5.15) against the true
  filtered contact force [N], the band between them shaded (the estimation error);
* ``tractive_forces.png`` — the same for the longitudinal tractive force λ̂ (5.14)/(6.11);
* ``soil_sinkage.png``, ``soil_slip.png`` — on soil only: per wheel the sinkage and the depth of
  the rut met, and the slip ratio against the slip-event threshold;
* ``tractive_ratios.png`` — per wheel, the longitudinal tractive ratio F/N against ± the true
  friction coefficient μ under the wheel (the slip limit, §5.6), slip events hatched.

Every variant has one colour in every figure (the order of ``comparison.json``, matplotlib's
``tab10`` cycle, which is also the recording's); estimates are solid, truths dashed. Legends sit
below the axes, outside the data. The y range of a panel ignores the first 2 % of the run (at
most 0.5 s), where the twin's contact forces build up from 0 N, so that start does not squash
the rest. Wheel panels are laid out as on the rover: rows front, centre, rear; port (left)
wheels in the left column.

Time series are read by :func:`read_columns` (the one reader of the Parquet files here): only
the columns drawn, one row group at a time, and a run longer than
:data:`sil.data.tables.FIGURE_POINTS` rows min/max-reduced to that many points (each bucket's
exact extremes, drawn at its first and last time: spikes and slips stay visible; the y ranges'
quantiles are those of the reduced series). Slip events come exactly from ``summary.json``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from rovertrac.wheels import WHEELS

__all__ = ["FigureInputError", "read_columns", "figure_columns", "load_runs", "write_figures", "FIGURES"]

FIGURES = ("tracking_error.png", "normal_forces.png", "tractive_forces.png", "tractive_ratios.png",
           "friction_estimates.png", "soil_sinkage.png", "soil_slip.png")
_GRID = (("FL", "FR"), ("CL", "CR"), ("RL", "RR"))  # rows front..rear, columns port, starboard
_WIDTH_IN, _DPI = 9.0, 100  # 900 px: readable at 100 % in a README column


class FigureInputError(ValueError):
    """The folder holds no run to plot (one line, for the CLI's exit 2)."""


def figure_columns() -> list[str]:
    """The columns the figures draw (besides ``t``)."""
    cols = ["e_norm"]
    for w in WHEELS:
        cols += [f"ctrl.n_hat.{w}", f"truth.force_f.{w}.normal", f"ctrl.lambda_hat.long_{w}", f"truth.force_f.{w}.long",
                 f"ratio.{w}.long", f"mu.{w}.long", f"ctrl.mu_hat.{w}", f"ctrl.mu_conf.{w}",  # μ̂: friction_estimates.png
                 f"truth.sinkage.{w}", f"truth.rut_depth.{w}", f"truth.soil_slip.{w}", f"soil.slip_limit.{w}"]  # soil_*.png
    return cols


def read_columns(run_dir: str, points: int | None = None) -> dict[str, np.ndarray]:
    """The columns the figures draw of one run folder (``timeseries.parquet``), column name ->
    1-D array: the whole columns of a run of at most ``points`` rows (default
    :data:`sil.data.tables.FIGURE_POINTS`), else their min/max reduction to that many points,
    read one row group at a time (:func:`sil.data.tables.reduce_minmax`), so that memory does
    not grow with the run's length."""
    from sil.data.tables import FIGURE_POINTS, reduce_minmax

    return reduce_minmax(os.path.join(run_dir, "timeseries.parquet"), figure_columns(),
                         FIGURE_POINTS if points is None else points)


@dataclass
class RunData:
    """One run to plot: its label, columns and slip events (from its summary.json)."""

    label: str
    cols: dict[str, np.ndarray]
    slip_events: list[dict[str, Any]] = field(default_factory=list)
    status: str = "ok"
    scenario: str = ""
    faults: list[dict[str, Any]] = field(default_factory=list)  # summary adaptive.faults (wheel-motor faults)
    detections: list[dict[str, Any]] = field(default_factory=list)  # summary adaptive.detections


def load_runs(folder: str, points: int | None = None) -> list[RunData]:
    """The runs of a run folder (one) or of a compare folder (one per variant, in the order of
    its ``comparison.json`` when present, else alphabetical), read by :func:`read_columns`."""
    if not os.path.isdir(folder):
        raise FigureInputError(f"{folder}: no such folder")

    def one(d: str, default_label: str) -> RunData:
        summary: dict[str, Any] = {}
        sp = os.path.join(d, "summary.json")
        if os.path.isfile(sp):
            with open(sp, encoding="utf-8") as fh:
                summary = json.load(fh)
        label = summary.get("variant") or default_label
        events = list((summary.get("traction") or {}).get("slip_events") or [])
        adaptive = summary.get("adaptive") or {}
        return RunData(label, read_columns(d, points), events, summary.get("status", "ok"), summary.get("scenario", ""),
                       list(adaptive.get("faults") or []), list(adaptive.get("detections") or []))

    if os.path.isfile(os.path.join(folder, "timeseries.parquet")):
        return [one(folder, os.path.basename(os.path.normpath(folder)) or "run")]
    order: list[str] = []
    cp = os.path.join(folder, "comparison.json")
    if os.path.isfile(cp):
        with open(cp, encoding="utf-8") as fh:
            order = list(json.load(fh).get("variants") or [])
    subs = sorted(d for d in os.listdir(folder) if os.path.isfile(os.path.join(folder, d, "timeseries.parquet")))
    subs = [d for d in order if d in subs] + [d for d in subs if d not in order]
    if not subs:
        raise FigureInputError(f"{folder}: no timeseries.parquet here or in a subfolder (not a run or compare folder)")
    return [one(os.path.join(folder, d), d) for d in subs]


# ---- plotting helpers ------------------------------------------------------------------------

def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 10.5, "axes.labelsize": 10, "legend.fontsize": 9.5,
                         "xtick.labelsize": 9, "ytick.labelsize": 9, "axes.grid": True, "grid.alpha": 0.3,
                         "lines.linewidth": 1.3, "savefig.dpi": _DPI})
    return plt


def _colors(n: int) -> list[Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return [cmap(k % 10) for k in range(n)]


def _darker(c: Any, f: float = 0.55) -> tuple[float, float, float]:
    return (c[0] * f, c[1] * f, c[2] * f)


def _skip_mask(t: np.ndarray) -> np.ndarray:
    """Samples that set the y range: all but the first 2 % of the run (at most 0.5 s)."""
    if t.size < 3:
        return np.ones(t.size, bool)
    t0 = float(t[0]) + min(0.5, 0.02 * float(t[-1] - t[0]))
    return t >= t0


def _ylim(ax: Any, series: Sequence[tuple[np.ndarray, np.ndarray]], symmetric_floor: float = 0.0) -> None:
    """y range from the 0.5-99.5 % quantiles of the series after the start (see _skip_mask), padded."""
    vals = [y[_skip_mask(t) & np.isfinite(y)] for t, y in series if y is not None]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    v = np.concatenate(vals)
    lo, hi = np.quantile(v, [0.005, 0.995])
    if symmetric_floor:
        lo, hi = min(lo, -symmetric_floor), max(hi, symmetric_floor)
    pad = 0.08 * (hi - lo) if hi > lo else max(1.0, abs(hi)) * 0.1
    ax.set_ylim(lo - pad, hi + pad)


def _wheel_axes(plt: Any, title: str, ylabel: str) -> tuple[Any, dict[str, Any]]:
    fig, axs = plt.subplots(3, 2, figsize=(_WIDTH_IN, 7.6), sharex=True)
    fig.suptitle(title, fontsize=12)
    by = {}
    for r, row in enumerate(_GRID):
        for c, w in enumerate(row):
            ax = axs[r, c]
            ax.set_title({"F": "front", "C": "centre", "R": "rear"}[w[0]] + (" left " if w[1] == "L" else " right ") + f"({w})",
                         loc="left")
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == 2:
                ax.set_xlabel("t [s]")
            by[w] = ax
    return fig, by


_SLIP_HATCH = "////"


def _shade_slips(ax: Any, events: Sequence[dict[str, Any]], wheel: str | None, color: Any) -> bool:
    """Hatch the slip events (of ``wheel``, or all) and mark their starts; True if any.

    One hatched collection of every span and one line of every start marker per call (drawn as
    one ``axvspan`` and one marker per event would be, the same pixels): a figure of a run with
    hundreds of events spent about a fifth of its drawing time adding the artists one by one."""
    from matplotlib.collections import PolyCollection

    spans = [(float(ev["t_start_s"]), float(ev["t_end_s"])) for ev in events if wheel is None or ev.get("wheel") == wheel]
    if not spans:
        return False
    tx = ax.get_xaxis_transform()  # x in data, y in axes coordinates (0 to 1), as axvspan
    # hatched, so that the event reads apart from the (filled) error bands of overlaid variants
    ends = [(a, max(b, a + 1e-3)) for a, b in spans]
    ax.add_collection(PolyCollection([[(a, 0.0), (a, 1.0), (e, 1.0), (e, 0.0)] for a, e in ends], facecolors="none",
                                     edgecolors=[color], hatch=_SLIP_HATCH, alpha=0.45, linewidths=0, transform=tx),
                      autolim=False)
    ax.update_datalim([(x, 0.0) for span in ends for x in span], updatex=True, updatey=False)  # x limits, as axvspan's
    ax.plot([a for a, _ in spans], [1.0] * len(spans), ls="none", marker="v", color=color, ms=6, transform=tx,
            clip_on=False, zorder=5)
    return True


def _mark_faults(ax: Any, run: "RunData", wheel: str | None, color: Any) -> bool:
    """A dash-dot line at each wheel-motor fault's start (of ``wheel``, or all) and a ✕ at its
    detection; True if any."""
    any_ = False
    for f in run.faults:
        if wheel is None or f.get("wheel") == wheel:
            ax.axvline(float(f["t_start"]), color=color, ls="-.", lw=1.2)
            any_ = True
    for d in run.detections:
        if wheel is None or d.get("wheel") == wheel:
            ax.plot([float(d["t_s"])], [0.93], marker="x", color=color, ms=8, mew=2,
                    transform=ax.get_xaxis_transform(), clip_on=False, zorder=6)
    return any_


def _fault_handle(plt: Any) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], color="0.35", ls="-.", marker="x", label="wheel fault (✕ detected)")


def _legend_below(fig: Any, handles: list[Any], labels: list[str], ncol: int, rows: int) -> None:
    """One legend below the axes (outside the data). Entries fill columns first: pass them
    grouped (one column per variant)."""
    fig.legend(handles, labels, loc="lower center", ncol=max(1, ncol), frameon=False, bbox_to_anchor=(0.5, 0.0))
    # fixed margins in inches, not tight_layout: tight_layout draws the whole figure once more to
    # measure it, which was ~40 % of a run's figure time; the margins hold the widest tick labels
    # these figures carry (5 characters and an offset text) and every axes title
    w, h = fig.get_figwidth(), fig.get_figheight()
    nrows = len({ax.get_subplotspec().rowspan.start for ax in fig.axes if ax.get_subplotspec() is not None})
    bottom = 0.012 + 0.034 * rows * 7.6 / h + 0.5 / h
    gap_h, gap_w = 0.42, 0.55  # between rows (an axes title), between columns (tick labels) [in]
    axes_h = ((1 - 0.6 / h - bottom) * h - gap_h * (nrows - 1)) / max(1, nrows)
    axes_w = ((1 - 0.95 / w) * w - gap_w) / 2
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.2 / w, top=1 - 0.6 / h, bottom=bottom,
                        hspace=gap_h / max(axes_h, 0.3), wspace=gap_w / max(axes_w, 0.3))


def _legend_handles(plt: Any, fig: Any, handles: dict[str, Any], slips: bool, ncol: int) -> None:
    """The legend of ``handles`` (label -> artist), the slip entry last if any, ``ncol`` per row."""
    labels = list(handles)
    hs = [handles[k] for k in labels]
    if slips:
        hs.append(_slip_handle(plt))
        labels.append("slip event (▼ start)")
    _legend_below(fig, hs, labels, min(len(labels), ncol), (len(labels) + ncol - 1) // ncol)


def _slip_handle(plt: Any) -> Any:
    from matplotlib.patches import Patch

    return Patch(facecolor="none", edgecolor="0.35", hatch=_SLIP_HATCH, label="slip event (▼ start)")


# ---- the figures ----------------------------------------------------------------------------

def _tracking_error(plt: Any, runs: Sequence[RunData], colors: Sequence[Any], title: str) -> Any:
    if not any("e_norm" in r.cols for r in runs):
        return None
    fig, ax = plt.subplots(figsize=(_WIDTH_IN, 3.8))
    fig.suptitle(f"{title}: output tracking error |e| = |y − y_d|", fontsize=12)
    handles, labels, series = [], [], []
    slips = False
    for r, c in zip(runs, colors):
        if "e_norm" not in r.cols:
            continue
        t, e = r.cols["t"], r.cols["e_norm"]
        (h,) = ax.plot(t, e, color=c)
        handles.append(h)
        labels.append(r.label + ("" if r.status == "ok" else f" ({r.status})"))
        series.append((t, e))
        slips |= _shade_slips(ax, r.slip_events, None, c)
        _mark_faults(ax, r, None, c)
    pos = np.concatenate([e[_skip_mask(t) & np.isfinite(e) & (e > 0)] for t, e in series] or [np.zeros(0)])
    if pos.size and np.quantile(pos, 0.99) / max(np.quantile(pos, 0.01), 1e-300) > 100:
        ax.set_yscale("log")  # errors over decades (a slip against a tracked run)
        ax.set_ylim(np.quantile(pos, 0.01) / 3.0, 2.0 * pos.max())
    else:
        _ylim(ax, series)
        ax.set_ylim(bottom=0)
        # tenths of a millimetre as "1.6" under a "1e-4" offset: matplotlib's default writes 0.00016 in
        # full below 1e-5 only, and such labels pushed |e| [m] off the figure's left edge
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|e| [m]")
    if slips:
        handles.append(_slip_handle(plt))
        labels.append("slip event (▼ start)")
    if any(r.faults for r in runs):
        handles.append(_fault_handle(plt))
        labels.append("wheel fault (✕ detected)")
    _legend_below(fig, handles, labels, len(labels), 1)
    return fig


def _est_vs_true(plt: Any, runs: Sequence[RunData], colors: Sequence[Any], title: str, est_key: str, true_key: str,
                 what: str) -> Any:
    have = [(r, c) for r, c in zip(runs, colors) if est_key.format(w="FL") in r.cols or
            np.any(np.isfinite(r.cols.get(true_key.format(w="FL"), np.full(1, np.nan))))]
    if not have:
        return None
    fig, axes = _wheel_axes(plt, f"{title}: {what}, estimated vs true", f"{what.split()[0]} [N]")
    handles: dict[str, Any] = {}
    slips = False
    for w, ax in axes.items():
        series = []
        for r, c in have:
            t = r.cols["t"]
            est = r.cols.get(est_key.format(w=w))
            tru = r.cols.get(true_key.format(w=w))
            if tru is not None and not np.any(np.isfinite(tru)):
                tru = None  # the ideal plant has no contact forces
            if est is not None and tru is not None:
                ax.fill_between(t, est, tru, color=c, alpha=0.22, lw=0)
                handles.setdefault(f"{r.label}: error band", plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.3))
            if tru is not None:
                (h,) = ax.plot(t, tru, color=_darker(c), ls="--", lw=1.1)
                handles.setdefault(f"{r.label}: true (filtered)", h)
                series.append((t, tru))
            if est is not None:
                (h,) = ax.plot(t, est, color=c, lw=1.4)
                handles.setdefault(f"{r.label}: estimated", h)
                series.append((t, est))
            slips |= _shade_slips(ax, r.slip_events, w, c)
        _ylim(ax, series)
    hs, labels = [], []
    for r, _ in have:  # one legend column per variant: estimated, true, band
        for role in ("estimated", "true (filtered)", "error band"):
            k = f"{r.label}: {role}"
            if k in handles:
                hs.append(handles[k])
                labels.append(k)
    per = max(1, len(labels) // len(have))
    if slips:  # its own column, padded with blank entries so that columns stay one per variant
        from matplotlib.lines import Line2D

        hs.append(_slip_handle(plt))
        labels.append("slip event (▼ start)")
        hs += [Line2D([], [], alpha=0.0)] * (per - 1)
        labels += [""] * (per - 1)
    _legend_below(fig, hs, labels, len(have) + (1 if slips else 0), per)
    return fig


def _with_legend(plt: Any, fig: Any, handles: dict[str, Any], slips: bool) -> Any:
    """``fig`` with the legend of ``handles`` (and the slip-event hatch if any) below it."""
    labels = list(handles)
    hs = [handles[k] for k in labels]
    if slips:
        hs.append(_slip_handle(plt))
        labels.append("slip event (▼ start)")
    _legend_below(fig, hs, labels, min(len(labels), 4), (len(labels) + 3) // 4)
    return fig


def _ratios(plt: Any, runs: Sequence[RunData], colors: Sequence[Any], title: str) -> Any:
    have = [(r, c) for r, c in zip(runs, colors)
            if "ratio.FL.long" in r.cols and np.any(np.isfinite(r.cols["ratio.FL.long"]))]
    if not have:
        return None
    fig, axes = _wheel_axes(plt, f"{title}: longitudinal tractive ratio F/N against the friction limit ±μ", "F/N [–]")
    handles: dict[str, Any] = {}
    slips = False
    for w, ax in axes.items():
        series = []
        for r, c in have:
            t, ratio = r.cols["t"], r.cols[f"ratio.{w}.long"]
            (h,) = ax.plot(t, ratio, color=c)
            handles.setdefault(r.label, h)
            series.append((t, ratio))
            slips |= _shade_slips(ax, r.slip_events, w, c)
            _mark_faults(ax, r, w, c)
        r0 = have[0][0]
        mu = r0.cols.get(f"mu.{w}.long")
        if mu is not None:
            (h,) = ax.plot(r0.cols["t"], mu, color="k", ls=":", lw=1.2)
            ax.plot(r0.cols["t"], -mu, color="k", ls=":", lw=1.2)
            handles.setdefault("±μ (true friction under the wheel)", h)
            series.append((r0.cols["t"], mu))
            series.append((r0.cols["t"], -mu))
        _ylim(ax, series)
    return _with_legend(plt, fig, handles, slips)


def _soil(plt: Any, runs: Sequence[RunData], colors: Sequence[Any], title: str, what: str) -> Any:
    """On soil: per wheel the sinkage below the undisturbed surface (solid) and the depth of the
    rut it meets (dashed) [mm], or the slip ratio against the slip-event threshold (dotted)."""
    have = [(r, c) for r, c in zip(runs, colors) if "truth.sinkage.FL" in r.cols]
    if not have:
        return None
    if what == "sinkage":
        fig, axes = _wheel_axes(plt, f"{title}: sinkage (solid) and depth of the rut met (dashed)", "[mm]")
    else:
        fig, axes = _wheel_axes(plt, f"{title}: slip ratio against the slip-event threshold (dotted)", "s [–]")
    handles: dict[str, Any] = {}
    slips = False
    series: dict[str, list] = {w: [] for w in axes}
    for r, c in have:  # run by run, then wheel by wheel
        t = r.cols["t"]
        for w, ax in axes.items():
            if what == "sinkage":
                z, rut = 1e3 * r.cols[f"truth.sinkage.{w}"], 1e3 * r.cols[f"truth.rut_depth.{w}"]
                (h,) = ax.plot(t, z, color=c)
                ax.plot(t, rut, color=c, ls="--", lw=1.0)
                series[w] += [(t, z), (t, rut)]
            else:
                sl = r.cols[f"truth.soil_slip.{w}"]
                (h,) = ax.plot(t, sl, color=c)
                lim = r.cols.get(f"soil.slip_limit.{w}")
                if lim is not None:
                    ax.plot(t, lim, color=_darker(c), ls=":", lw=1.2)
                series[w].append((t, sl))
                slips |= _shade_slips(ax, r.slip_events, w, c)
            handles.setdefault(r.label, h)
    for w, ax in axes.items():
        _ylim(ax, series[w])
    return _with_legend(plt, fig, handles, slips)


def _friction_estimates(plt: Any, runs: Sequence[RunData], colors: Sequence[Any], title: str) -> Any:
    """Per wheel the online estimate μ̂ (solid), its confirmed part μ̂ × confidence (thin dashed)
    and the true μ under the wheel (black dotted), slip events hatched (rovertrac.adaptive)."""
    have = [(r, c) for r, c in zip(runs, colors) if "ctrl.mu_hat.FL" in r.cols]
    if not have:
        return None
    fig, axes = _wheel_axes(plt, f"{title}: friction estimate μ̂ per wheel against the true μ", "μ [–]")
    handles: dict[str, Any] = {}
    slips = False
    for w, ax in axes.items():
        series = []
        for r, c in have:
            t, m = r.cols["t"], r.cols[f"ctrl.mu_hat.{w}"]
            (h,) = ax.plot(t, m, color=c, lw=1.4)
            handles.setdefault(f"{r.label}: μ̂", h)
            conf = r.cols.get(f"ctrl.mu_conf.{w}")
            if conf is not None:
                (h2,) = ax.plot(t, m * conf, color=c, lw=0.9, ls="--")
                handles.setdefault(f"{r.label}: μ̂ × confidence", h2)
            series.append((t, m))
            slips |= _shade_slips(ax, r.slip_events, w, c)
            _mark_faults(ax, r, w, c)
        r0 = have[0][0]
        mu = r0.cols.get(f"mu.{w}.long")
        if mu is not None:
            (h,) = ax.plot(r0.cols["t"], mu, color="k", ls=":", lw=1.4)
            handles.setdefault("true μ under the wheel", h)
            series.append((r0.cols["t"], mu))
        _ylim(ax, series)
        ax.set_ylim(bottom=0)
    _legend_handles(plt, fig, handles, slips, 3)
    return fig


def write_figures(folder: str, out_dir: str | None = None, points: int | None = None,
                  names: Sequence[str] = FIGURES) -> list[str]:
    """Write the figures of a run or compare folder to ``out_dir`` (default ``folder/figures``),
    each series of at most ``points`` points (:func:`read_columns`); ``names``: only these of
    :data:`FIGURES` (e.g. a pool worker's share, ``sil.campaign.sweep.FigureJob``).

    Returns the paths written (a figure whose data the runs lack, e.g. normal forces of an
    8-input controller on the ideal plant, is left out).
    """
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figures {unknown} (expected some of {list(FIGURES)})")
    runs = load_runs(folder, points)
    plt = _plt()
    out_dir = out_dir or os.path.join(folder, "figures")
    os.makedirs(out_dir, exist_ok=True)
    title = runs[0].scenario or os.path.basename(os.path.normpath(folder))
    colors = _colors(len(runs))
    makers = {
        "tracking_error.png": lambda: _tracking_error(plt, runs, colors, title),
        "normal_forces.png": lambda: _est_vs_true(plt, runs, colors, title, "ctrl.n_hat.{w}", "truth.force_f.{w}.normal",
                                                  "normal force"),
        "tractive_forces.png": lambda: _est_vs_true(plt, runs, colors, title, "ctrl.lambda_hat.long_{w}",
                                                    "truth.force_f.{w}.long", "longitudinal tractive force"),
        "tractive_ratios.png": lambda: _ratios(plt, runs, colors, title),
        "friction_estimates.png": lambda: _friction_estimates(plt, runs, colors, title),
        "soil_sinkage.png": lambda: _soil(plt, runs, colors, title, "sinkage"),
        "soil_slip.png": lambda: _soil(plt, runs, colors, title, "slip"),
    }
    paths = []
    for name in (n for n in FIGURES if n in names):
        fig = makers[name]()
        path = os.path.join(out_dir, name)
        if fig is None:
            if os.path.exists(path):
                os.remove(path)  # never leave a figure of another run
            continue
        tmp = path + ".tmp.png"
        fig.savefig(tmp, dpi=_DPI)
        plt.close(fig)
        os.replace(tmp, path)
        paths.append(path)
    return paths
