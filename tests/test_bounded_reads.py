"""Bounded reads of a run's Parquet file for figures and slip events (issue 22, item 1).

The figures of ``run``, ``compare`` and ``plot`` read only the columns they draw, one row group
at a time, min/max-reduced to :data:`sil.data.tables.FIGURE_POINTS` points
(:func:`sil.data.tables.reduce_minmax`); the recording's slip events read only the rows at the
events (:meth:`sil.data.tables.Timeseries.take`). These tests prove the reduction keeps every
bucket's extremes, that short runs are read exactly, that the reduced figure draws the same
envelope as the whole one, and that the memory of building the figures does not grow with the
run's length.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sil.data import tables
from sil.view import figures

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _write(path: str, cols: dict[str, np.ndarray], row_group: int) -> None:
    pq.write_table(pa.table(cols), path, row_group_size=row_group, compression="zstd")


def _synthetic(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A run's figure columns: smooth signals with noise, a few single-row spikes and NaN stretches."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    noise = rng.normal(0.0, 1.0, n + len(figures.figure_columns()))
    cols = {"t": t}
    for j, name in enumerate(figures.figure_columns()):
        v = np.sin(t / (3.0 + j)) * 100.0 + noise[j:j + n]
        spikes = rng.integers(0, n, 5)
        v[spikes] += rng.choice([-1.0, 1.0], 5) * 1e4  # one-row spikes: must show after any reduction
        if j % 7 == 3:
            a = int(rng.integers(0, n - 50))
            v[a:a + 50] = np.nan
        cols[name] = v
    return cols


def test_minmax_buckets_keep_each_bucket_extremes_in_order():
    rng = np.random.default_rng(1)
    n, nb = 10_007, 333
    x = rng.normal(size=n)
    x[rng.integers(0, n, 300)] = np.nan
    x[600:700] = np.nan  # whole buckets without a finite value
    acc = tables.MinMaxBuckets(n, nb)
    r0 = 0
    for size in rng.integers(1, 900, 100):  # chunks of any size, cutting buckets anywhere
        if r0 >= n:
            break
        acc.add(r0, {"x": x[r0:r0 + size]})
        r0 += size
    acc.add(r0, {"x": x[r0:]})
    got = acc.series()["x"].reshape(nb, 2)
    edges = (np.arange(nb + 1) * n) // nb
    for b in range(nb):
        seg = x[edges[b]:edges[b + 1]]
        if not np.any(np.isfinite(seg)):
            assert np.all(np.isnan(got[b]))
            continue
        lo, hi = np.nanmin(seg), np.nanmax(seg)
        assert sorted(got[b]) == [lo, hi]  # exactly, not rounded
        first = lo if np.nanargmin(seg) <= np.nanargmax(seg) else hi
        assert got[b][0] == first  # the extreme that occurs first comes first


def test_a_short_run_is_read_whole(tmp_path):
    cols = _synthetic(3_000)
    path = str(tmp_path / "timeseries.parquet")
    _write(path, cols, 700)
    got = tables.reduce_minmax(path, figures.figure_columns(), points=3_000)
    whole = tables.read_parquet(path)
    assert list(got) == list(whole)
    for k in whole:
        np.testing.assert_array_equal(got[k], whole[k])


def test_a_long_run_keeps_spikes_and_time_span(tmp_path):
    cols = _synthetic(50_000, seed=2)
    path = str(tmp_path / "timeseries.parquet")
    _write(path, cols, 4_096)
    got = tables.reduce_minmax(path, figures.figure_columns(), points=2_000)
    assert all(v.size == 2_000 for v in got.values())
    t = got["t"]
    assert t[0] == cols["t"][0] and t[-1] == cols["t"][-1] and np.all(np.diff(t) >= 0)
    for k in figures.figure_columns():
        # every extreme of the whole run survives (the spikes of ±1e4 among them)
        assert np.nanmax(got[k]) == np.nanmax(cols[k]) and np.nanmin(got[k]) == np.nanmin(cols[k])


def _ink_envelope(fig, ax) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel column inside the axes, the top and bottom row of the line's (tab10 blue) pixels."""
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float) / 255.0
    x0, y0, x1, y1 = (int(round(v)) for v in ax.get_window_extent().extents)
    h = img.shape[0]
    img = img[h - y1 + 2:h - y0 - 2, x0 + 2:x1 - 2]  # inside the frame (rows counted from the top)
    ink = np.all(np.abs(img - np.array([0.12, 0.47, 0.71])) < 0.08, axis=-1)
    top = np.array([np.flatnonzero(c)[0] if c.any() else -1 for c in ink.T])
    bot = np.array([np.flatnonzero(c)[-1] if c.any() else -1 for c in ink.T])
    return top, bot


def test_reduced_figure_draws_the_whole_runs_envelope(tmp_path):
    """The tracking-error figure of a 60 000-row run drawn from the reduced read (4 000 points)
    and from every row, on the same y range: whatever one draws in a pixel column, the other
    draws within that column or a neighbour (a value is drawn at most one bucket, 0.3 s, under
    one pixel column of 0.75 s here, from where it occurred), to 2 pixels (antialiasing). The y range itself comes from the quantiles of the series
    drawn, so the reduced one's (extremes only) is somewhat wider: within 15 % of the span."""
    n = 60_000
    rng = np.random.default_rng(3)
    t = np.arange(n) * 0.01
    e = 0.02 + 0.01 * np.sin(t / 40.0) + np.abs(rng.normal(0, 0.002, n))
    e[rng.integers(0, n, 4)] = 0.09  # spikes of one row
    run = tmp_path / "run"
    run.mkdir()
    _write(str(run / "timeseries.parquet"), {"t": t, "e_norm": e}, 4_096)
    (run / "summary.json").write_text(json.dumps({"scenario": "synthetic", "status": "ok"}))
    plt = figures._plt()
    reduced = figures.load_runs(str(run))
    whole = figures.load_runs(str(run), points=n)
    assert reduced[0].cols["t"].size == tables.FIGURE_POINTS and whole[0].cols["t"].size == n
    fig_r = figures._tracking_error(plt, reduced, figures._colors(1), "s")
    fig_w = figures._tracking_error(plt, whole, figures._colors(1), "s")
    ax_r, ax_w = fig_r.axes[0], fig_w.axes[0]
    (lo_r, hi_r), (lo_w, hi_w) = ax_r.get_ylim(), ax_w.get_ylim()
    assert abs(lo_r - lo_w) <= 0.15 * (hi_w - lo_w) and abs(hi_r - hi_w) <= 0.15 * (hi_w - lo_w)
    ax_r.set_ylim(lo_w, hi_w)
    top_r, bot_r = _ink_envelope(fig_r, ax_r)
    top_w, bot_w = _ink_envelope(fig_w, ax_w)
    plt.close(fig_r)
    plt.close(fig_w)
    assert (top_w >= 0).sum() > 600  # the line spans the axes

    def near(top, bot):  # the extent drawn in a pixel column and its two neighbours
        big = 10 ** 6
        tt, bb = np.where(top < 0, big, top), bot.copy()
        return (np.minimum(np.minimum(tt, np.roll(tt, 1)), np.roll(tt, -1)),
                np.maximum(np.maximum(bb, np.roll(bb, 1)), np.roll(bb, -1)))

    for (top_a, bot_a), (top_b, bot_b) in (((top_r, bot_r), (top_w, bot_w)), ((top_w, bot_w), (top_r, bot_r))):
        nt, nb = near(top_b, bot_b)
        drawn = top_a >= 0
        assert np.all(top_a[drawn] >= nt[drawn] - 2)  # nothing drawn higher than the other within ±1 column
        assert np.all(bot_a[drawn] <= nb[drawn] + 2)  # nor lower
    assert np.min(top_r[top_r >= 0]) <= np.min(top_w[top_w >= 0]) + 2  # the spikes reach as high


_RSS_CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from sil.view.figures import write_figures
write_figures(sys.argv[2])
# VmHWM: this process's own peak (ru_maxrss keeps the parent's peak across fork and exec)
with open("/proc/self/status") as fh:
    print(json.dumps({"rss_mb": next(int(l.split()[1]) for l in fh if l.startswith("VmHWM")) / 1024.0}))
"""


def _run_folder(path, n: int) -> str:
    path.mkdir()
    cols = _synthetic(n, seed=4)
    w = None
    for a in range(0, n, 20_000):  # written in slices: the test itself stays small
        part = pa.table({k: v[a:a + 20_000] for k, v in cols.items()})
        if w is None:
            w = pq.ParquetWriter(str(path / "timeseries.parquet"), part.schema, compression="snappy")
        w.write_table(part, row_group_size=4_096)
    w.close()
    (path / "summary.json").write_text(json.dumps({"scenario": "synthetic", "status": "ok", "traction": {
        "slip_events": [{"wheel": "FL", "axis": "long", "t_start_s": 12.0, "t_end_s": 13.0}]}}))
    return str(path)


def _figures_rss(folder: str) -> float:
    res = subprocess.run([sys.executable, "-c", _RSS_CHILD, ROOT, folder], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])["rss_mb"]


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads VmHWM from /proc")
def test_figure_memory_does_not_grow_with_the_run(tmp_path):
    """Peak RSS of writing the four figures of a 10 000-row and of a 150 000-row run (43 figure
    columns: 52 MB of float64 when read whole), each in a fresh interpreter: the long one within
    25 MB of the short one (one row group and 4 000 points per series are held, whatever the
    length; a whole read would add over 50 MB, and matplotlib's paths of 150 000 points more)."""
    short = _figures_rss(_run_folder(tmp_path / "short", 10_000))
    long_ = _figures_rss(_run_folder(tmp_path / "long", 150_000))
    assert long_ <= short + 25.0, (short, long_)


def test_slip_events_read_only_their_rows(tmp_path):
    """The recording's events from a Timeseries (rows read by row group) equal those from the
    whole columns."""
    from sil.view.recording import _rows_at

    cols = _synthetic(20_000, seed=5)
    run = tmp_path / "run"
    run.mkdir()
    _write(str(run / "timeseries.parquet"), cols, 3_000)
    ts = tables.Timeseries(str(run))
    times = [0.0, 17.004, 29.99, 30.0, 150.0, 1e6, -1.0]
    rows_f, sub_f = _rows_at(ts, times)
    rows_m, sub_m = _rows_at(cols, times)
    np.testing.assert_array_equal(rows_f, rows_m)
    np.testing.assert_array_equal(rows_f, np.unique(np.append(np.searchsorted(cols["t"], times).clip(0, 19_999), 19_999)))
    assert set(sub_f) == set(sub_m)
    for k in sub_m:
        np.testing.assert_array_equal(sub_f[k], sub_m[k])
    assert ts.last("t") == cols["t"][-1]
    assert tables.timeseries_rows(str(run)) == (20_000, float(cols["t"][-1]))


def test_chunks_of_the_compare_recording_are_the_whole_run(tmp_path):
    """``iter_chunks`` (the overlaid recording of ``compare`` reads each run with it) reads one
    row group at a time; the chunks, each of at most ``rows`` rows, are the whole run in order."""
    cols = _synthetic(10_000, seed=6)
    run = tmp_path / "run"
    run.mkdir()
    _write(str(run / "timeseries.parquet"), cols, 3_000)
    chunks = list(tables.iter_chunks(str(run), 700))
    assert max(len(c["t"]) for c in chunks) <= 700
    for k, v in cols.items():
        np.testing.assert_array_equal(np.concatenate([c[k] for c in chunks]), v)
