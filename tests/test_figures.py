"""Figures (sil/view/figures.py): written by run/compare by default, rebuilt by ``plot`` from the
Parquet files, one colour per variant, legends outside the data, the start not squashing the axes."""

from __future__ import annotations

import os
import sys

import matplotlib
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import fake_scenario  # noqa: E402
  # noqa: E402
from sil import cli  # noqa: E402
  # noqa: E402
from sil.view import figures  # noqa: E402

GOOD = fake_scenario("fig-test", "{duration_s: 1.0, dt_s: 0.002, control_rate_hz: 100.0}",
                     {"a": "{}", "b": "{sim: {duration_s: 0.8}}", "c": "{}"})


@pytest.fixture
def compared(tmp_path, fakes):
    p = tmp_path / "s.yaml"
    p.write_text(GOOD)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(p), "--out", str(out), "--quiet", "--no-recording", "--workers", "1"]) == 0  # the fakes live in this process
    return out


def test_compare_writes_figures_and_plot_rebuilds_them(compared):
    import matplotlib.image as mpimg

    figdir = compared / "figures"
    made = sorted(os.listdir(figdir))
    assert made and set(made) <= set(figures.FIGURES)
    for name in made:
        img = mpimg.imread(figdir / name)
        assert img.shape[1] == 900  # 9 in at 100 dpi: readable at 100 % in a README
    for name in made:
        os.remove(figdir / name)
    assert cli.main(["plot", str(compared)]) == 0
    assert sorted(os.listdir(figdir)) == made
    assert cli.main(["plot", str(compared / "a")]) == 0  # one run folder
    assert sorted(os.listdir(compared / "a" / "figures")) == made


def test_no_figures_and_bad_folder(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path / "nothing")]) == 2
    (tmp_path / "empty").mkdir()
    assert cli.main(["plot", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not a run or compare folder" in err[1]


def _synthetic_runs(k: int, n: int = 400) -> list[figures.RunData]:
    t = np.linspace(0.0, 20.0, n)
    runs = []
    for j in range(k):
        cols = {"t": t, "e_norm": 1e-3 * (1 + j) * (1.1 + np.sin(t))}
        for w in figures.WHEELS:
            true = 200.0 + 10 * np.sin(t + j)
            true[0] = 0.0  # the twin's contact force at t = 0
            cols[f"truth.force_f.{w}.normal"] = true
            cols[f"ctrl.n_hat.{w}"] = true + 5.0
            cols[f"truth.force_f.{w}.long"] = 20 * np.sin(t)
            cols[f"ctrl.lambda_hat.long_{w}"] = 20 * np.sin(t) + 1
            cols[f"ratio.{w}.long"] = 0.1 * (j + 1) * np.sin(t)
            cols[f"mu.{w}.long"] = np.full(n, 0.6)
        ev = [{"wheel": "FL", "axis": "long", "t_start_s": 5.0, "t_end_s": 6.0}] if j == 0 else []
        runs.append(figures.RunData(f"v{j}", cols, ev))
    return runs


@pytest.mark.parametrize("maker", ["tracking", "normal", "ratios"])
def test_one_colour_per_variant_and_legend_outside_every_axes(maker):
    plt = figures._plt()
    runs = _synthetic_runs(3)
    colors = figures._colors(3)
    fig = {"tracking": lambda: figures._tracking_error(plt, runs, colors, "x"),
           "normal": lambda: figures._est_vs_true(plt, runs, colors, "x", "ctrl.n_hat.{w}", "truth.force_f.{w}.normal",
                                                  "normal force"),
           "ratios": lambda: figures._ratios(plt, runs, colors, "x")}[maker]()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (legend,) = fig.legends
    lb = legend.get_window_extent(renderer)
    for ax in fig.axes:
        assert not lb.overlaps(ax.get_window_extent(renderer)), "legend covers an axes"
        solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and len(ln.get_xdata()) > 2]
        # the solid lines are the variants' estimates (or ratios, errors), in the variants' order and colours
        got = [matplotlib.colors.to_rgb(ln.get_color()) for ln in solid]
        assert got == [matplotlib.colors.to_rgb(c) for c in colors], ax.get_title(loc="left")
    plt.close(fig)


@pytest.mark.parametrize("scale", [1e-4, 1e-2])
def test_the_tracking_error_label_stays_on_the_figure(scale):
    """A linear |e| axis of tenths of a millimetre (case 1's optimum over 600 s) writes its ticks
    under an offset, so that the axis label stays inside the figure's left edge."""
    plt = figures._plt()
    t = np.linspace(0.0, 20.0, 400)
    runs = [figures.RunData("v", {"t": t, "e_norm": scale * (1.5 + 0.1 * np.sin(t))}, [])]
    fig = figures._tracking_error(plt, runs, figures._colors(1), "x")
    fig.canvas.draw()
    (ax,) = fig.axes
    assert ax.get_yscale() == "linear"
    assert ax.yaxis.label.get_window_extent(fig.canvas.get_renderer()).x0 >= 0.0
    plt.close(fig)


def test_the_start_does_not_squash_the_axes():
    plt = figures._plt()
    runs = _synthetic_runs(1)
    fig = figures._est_vs_true(plt, runs, figures._colors(1), "x", "ctrl.n_hat.{w}", "truth.force_f.{w}.normal", "normal force")
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        assert 180.0 < lo < 190.0 and 215.0 < hi < 225.0, (lo, hi)  # data 190..215 N; the 0 N at t = 0 is cut
    plt.close(fig)


def test_slip_events_marked_on_their_wheel_only():
    plt = figures._plt()
    runs = _synthetic_runs(2)
    fig = figures._ratios(plt, runs, figures._colors(2), "x")
    spans = {ax.get_title(loc="left"): _slip_spans(ax) for ax in fig.axes}
    assert len(spans.pop("front left (FL)")) == 1 and not any(spans.values())
    plt.close(fig)


def _slip_spans(ax) -> list[tuple[float, float]]:
    """The (start, end) [s] of the hatched slip spans drawn on ``ax``."""
    from matplotlib.collections import PolyCollection

    return [(float(p.vertices[:, 0].min()), float(p.vertices[:, 0].max()))
            for c in ax.collections if isinstance(c, PolyCollection) and c.get_hatch() == figures._SLIP_HATCH
            for p in c.get_paths()]


def _axvspan_reference(ax, events, wheel, color) -> None:
    """The drawing that figures._shade_slips replaced: one axvspan and one marker per event."""
    for ev in events:
        if wheel is None or ev.get("wheel") == wheel:
            a, b = float(ev["t_start_s"]), float(ev["t_end_s"])
            ax.axvspan(a, max(b, a + 1e-3), facecolor="none", edgecolor=color, hatch=figures._SLIP_HATCH, alpha=0.45, lw=0)
            ax.plot([a], [1.0], marker="v", color=color, ms=6, transform=ax.get_xaxis_transform(), clip_on=False, zorder=5)


def test_slip_spans_are_the_pixels_of_one_axvspan_per_event():
    """The slip events of a wheel (one shorter than a millisecond, one ending past the data, one
    of another wheel) as one hatched collection: the spans are the events', the x limits reach
    the last end as axvspan's do, and the figure is the same image as one axvspan and one start
    marker per event."""
    plt = figures._plt()
    events = [{"wheel": "FL", "t_start_s": 0.2, "t_end_s": 0.35}, {"wheel": "FL", "t_start_s": 0.5, "t_end_s": 0.5},
              {"wheel": "FR", "t_start_s": 0.6, "t_end_s": 0.7}, {"wheel": "FL", "t_start_s": 0.9, "t_end_s": 1.3}]
    images = []
    for draw in (figures._shade_slips, _axvspan_reference):
        fig, ax = plt.subplots(figsize=(4.0, 2.0))
        ax.plot([0.0, 1.0], [0.0, 1.0])  # the data end at 1 s, the last event at 1.3 s
        assert draw(ax, events, "FL", "C1") in (True, None)
        fig.canvas.draw()
        if draw is figures._shade_slips:
            assert _slip_spans(ax) == [(0.2, 0.35), (0.5, 0.501), (0.9, 1.3)]
            assert not ax.patches
        assert ax.get_xlim()[1] > 1.3
        images.append(np.asarray(fig.canvas.buffer_rgba()).copy())
        plt.close(fig)
    assert images[0].shape == images[1].shape and np.array_equal(images[0], images[1])
    fig, ax = plt.subplots()
    assert figures._shade_slips(ax, events, "CL", "C1") is False and not ax.collections and not ax.lines
    plt.close(fig)
