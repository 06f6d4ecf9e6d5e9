"""The results of a sweep folder: ``sweep.parquet``, ``sweep.md`` and ``figures/*.png``.

Everything is rebuilt from ``DIR/sweep.json`` and ``DIR/runs/<id>/summary.json``
(``rovertrac sweep-report DIR``).

``sweep.parquet``: one row per planned run, in run order. Columns:

* ``run_index``, ``run_id``, ``variant``, ``point``, ``grid_point``, ``sample``, ``status``
  (``ok``, ``diverged``, ``interrupted``, ``missing`` = not run yet), ``reason``;
* ``axis.<key path>``: the value of every grid / zip / random key (float64 for numbers,
  int64 for integers, else the value as JSON text);
* ``<summary path>``: every numeric leaf of ``summary.json`` flattened with dots
  (``traction.max_accel_before_slip_mps2``, ``traction.per_wheel.FL.utilization_peak``), float64,
  NaN where a run has no value; a list becomes ``<path>.count`` (its length);
* ``derived.<name>``: ``metric / (scale * axis)`` of the sweep file's ``derived`` section.

Each field's metadata has ``unit`` (from the SI suffix of its name: ``_m`` m, ``_mps2`` m/s^2,
``_N`` N, ...; ``1`` for ratios and counts; empty when unknown). The wall-time columns are
``sim.wall_s`` and ``sim.realtime_factor`` (they differ between invocations; nothing else does).

Statistics in ``sweep.md`` and the figures are over the runs with status ``ok`` or ``diverged``
(diverged runs are results: their summary covers the steps before the divergence) and a finite value: n, mean,
sample standard deviation (ddof 1), the 5/50/95 % quantiles (numpy's linear interpolation) and
the t-based 95 % confidence interval of the mean, mean +- t(0.975, n - 1) s / sqrt(n).
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["build_report", "build_table", "stats", "flatten", "unit_of", "WALL_COLUMNS", "read_campaign", "warm_imports"]

WALL_COLUMNS = ("sim.wall_s", "sim.realtime_factor")
_RESULT = ("ok", "diverged")  # runs whose metrics are results (a diverged run's summary covers the steps done)

_SUFFIX_UNITS = (
    ("_mps2", "m/s^2"), ("_mps", "m/s"), ("_radps", "rad/s"), ("_rad", "rad"), ("_deg", "deg"),
    ("_Nm", "N m"), ("_N", "N"), ("_hz", "Hz"), ("_m", "m"), ("_s", "s"), ("_kg", "kg"),
)
_NAME_UNITS = {  # rover parameter names without a suffix (rovertrac.params)
    "mr": "kg", "mw": "kg", "ml": "kg", "Jr": "kg m^2", "Jwy": "kg m^2", "Jwz": "kg m^2", "gu": "m/s^2",
    "L": "m", "L0": "m", "c": "m", "Rw": "m", "l": "m", "xcm": "m", "ycm": "m", "zcm": "m", "wheel_width": "m",
    "kf": "N/m", "kc": "N/m", "kr": "N/m", "cf": "N s/m", "cc": "N s/m", "cr": "N s/m", "mu_long": "1", "mu_lat": "1",
    "seed": "1", "count": "1", "samples": "1", "steps": "1", "physics_steps": "1", "residual_rows": "1",
    "realtime_factor": "1", "rel_rmse": "1", "decimation": "1",
}


def unit_of(name: str) -> str:
    """SI unit of a column from its last path component (see the module docstring)."""
    last = name.rsplit(".", 1)[-1]
    if last in _NAME_UNITS:
        return _NAME_UNITS[last]
    for suf, u in _SUFFIX_UNITS:
        if last.endswith(suf):
            return u
    if any(w in last for w in ("ratio", "fraction", "utilization", "residual", "rel_")):
        return "1"
    return ""


def flatten(summary: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a summary dict as ``{"a.b.c": float}`` (lists -> ``.count``, None -> NaN)."""
    out: dict[str, float] = {}
    for k, v in summary.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        elif isinstance(v, (list, tuple)):
            out[key + ".count"] = float(len(v))
        elif isinstance(v, bool) or isinstance(v, str):
            continue
        elif isinstance(v, (int, float)):
            out[key] = float(v)
        elif v is None:
            out[key] = math.nan
    return out


def read_campaign(out_dir: str) -> dict[str, Any]:
    path = os.path.join(out_dir, "sweep.json")
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        from sil.campaign.spec import SweepError

        raise SweepError(out_dir, "not a sweep folder (no sweep.json)") from None


def _read_summary(folder: str) -> dict[str, Any] | None:
    try:
        with open(os.path.join(folder, "summary.json"), encoding="utf-8") as fh:
            d = json.load(fh)
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


def _axis_column(values: Sequence[Any]) -> tuple[Any, list[Any]]:
    import pyarrow as pa

    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64(), list(values)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64(), [float(v) for v in values]
    return pa.string(), [json.dumps(v, sort_keys=True) for v in values]


def build_table(out_dir: str) -> Any:
    """The ``sweep.parquet`` table of a sweep folder (:class:`pyarrow.Table`)."""
    import pyarrow as pa

    camp = read_campaign(out_dir)
    runs = camp["runs"]
    axes: list[str] = camp["axes"]
    summaries = [_read_summary(os.path.join(out_dir, "runs", r["run_id"])) for r in runs]
    flat = [flatten(s) if s else {} for s in summaries]
    metric_names = sorted(set().union(*flat)) if flat else []
    fields, arrays = [], []

    def add(name: str, typ: Any, vals: list[Any], unit: str = "") -> None:
        fields.append(pa.field(name, typ, metadata={"unit": unit}))
        arrays.append(pa.array(vals, type=typ))

    add("run_index", pa.int64(), [r["index"] for r in runs])
    add("run_id", pa.string(), [r["run_id"] for r in runs])
    add("variant", pa.string(), [r["variant"] or "base" for r in runs])
    add("point", pa.int64(), [r["point"] for r in runs])
    add("grid_point", pa.int64(), [r["grid_point"] for r in runs])
    add("sample", pa.int64(), [r["sample"] for r in runs])
    add("status", pa.string(), [(s or {}).get("status", "missing") for s in summaries])
    add("reason", pa.string(), [str((s or {}).get("reason", "")) for s in summaries])
    for k in axes:
        typ, vals = _axis_column([r["axes"][k] for r in runs])
        add(f"axis.{k}", typ, vals, unit_of(k))
    for m in metric_names:
        add(m, pa.float64(), [f.get(m, math.nan) for f in flat], unit_of(m))
    for name, d in camp["sweep"].get("derived", {}).items():
        vals = []
        for r, f in zip(runs, flat):
            x = r["axes"].get(d["per_axis"])
            v = f.get(d["metric"], math.nan)
            ok = isinstance(x, (int, float)) and not isinstance(x, bool) and x != 0
            vals.append(v / (d["scale"] * x) if ok else math.nan)
        add(f"derived.{name}", pa.float64(), vals, d.get("unit", "1"))
    meta = {"sweep": json.dumps({k: camp[k] for k in ("name", "version", "axes", "sweep")}, sort_keys=True)}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def stats(values: Sequence[float]) -> dict[str, float]:
    """n, mean, std (ddof 1), q05, q50, q95 and the t-based 95 % CI of the mean of the finite values."""
    from scipy.stats import t as student_t

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    n = int(x.size)
    nan = math.nan
    if n == 0:
        return {"n": 0, "mean": nan, "std": nan, "q05": nan, "q50": nan, "q95": nan, "ci_low": nan, "ci_high": nan}
    mean = float(np.mean(x))
    q05, q50, q95 = (float(q) for q in np.quantile(x, [0.05, 0.5, 0.95]))
    if n < 2:
        return {"n": n, "mean": mean, "std": nan, "q05": q05, "q50": q50, "q95": q95, "ci_low": nan, "ci_high": nan}
    std = float(np.std(x, ddof=1))
    half = float(student_t.ppf(0.975, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "q05": q05, "q50": q50, "q95": q95,
            "ci_low": mean - half, "ci_high": mean + half}


def _report_metrics(camp: Mapping[str, Any], table: Any) -> list[str]:
    names = list(camp["sweep"].get("metrics") or [])
    names += [f"derived.{k}" for k in camp["sweep"].get("derived", {})]
    if not names:
        names = ["tracking.output_error_max_m", "traction.utilization_peak", "estimation.normal.rel_rmse"]
    return [m for m in names if m in table.column_names]


def _one_axis(camp: Mapping[str, Any]) -> str | None:
    """The axis of a one-factor grid (one grid key or one zip group) with more than one value:
    its first key (file order) whose values are all numbers; else None."""
    sw = camp["sweep"]
    factors = [[k] for k in sw.get("grid", {})] + [list(g) for g in sw.get("zip", [])]
    if len(factors) != 1:
        return None
    values = dict(sw.get("grid", {}))
    for g in sw.get("zip", []):
        values.update(g)
    for k in [a for a in camp["axes"] if a in factors[0]]:
        vals = values[k]
        if len(vals) >= 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            return k
    return None


def _g(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, ".4g")


def _stats_table(rows: list[tuple[str, dict[str, float]]], label: str) -> str:
    out = [f"| {label} | n | mean | std | 5 % | 50 % | 95 % | 95 % CI of the mean |", "|---|---|---|---|---|---|---|---|"]
    for name, s in rows:
        ci = "-" if not math.isfinite(s["ci_low"]) else f"[{_g(s['ci_low'])}, {_g(s['ci_high'])}]"
        out.append(f"| {name} | {s['n']} | {_g(s['mean'])} | {_g(s['std'])} | {_g(s['q05'])} | {_g(s['q50'])} | "
                   f"{_g(s['q95'])} | {ci} |")
    return "\n".join(out) + "\n"


def _short(v: Any) -> str:
    text = json.dumps(v)
    return text if len(text) <= 60 else (f"[{len(v)} items]" if isinstance(v, list) else text[:57] + "...")


def _fname(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", s).strip("_")


def build_report(out_dir: str, figures: bool = True) -> Any:
    """Write ``sweep.parquet``, ``sweep.md`` and (unless ``figures`` is False) ``figures/*.png``;
    returns the table."""
    import pyarrow.parquet as pq

    camp = read_campaign(out_dir)
    table = build_table(out_dir)
    tmp = os.path.join(out_dir, "sweep.parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, os.path.join(out_dir, "sweep.parquet"))
    cols = table.to_pydict()
    metrics = _report_metrics(camp, table)
    axis = _one_axis(camp)
    figs = write_figures(out_dir, camp, cols, metrics, axis) if figures else []
    md = _markdown(camp, cols, metrics, axis, figs, table)
    with open(os.path.join(out_dir, "sweep.md"), "w", encoding="utf-8") as fh:
        fh.write(md)
    return table


def _variants(cols: Mapping[str, list[Any]]) -> list[str]:
    seen: list[str] = []
    for v in cols["variant"]:
        if v not in seen:
            seen.append(v)
    return seen


def _values(cols: Mapping[str, list[Any]], metric: str, variant: str) -> list[float]:
    """The ``metric`` of every run of ``variant`` with a result (status ``ok`` or ``diverged``), in run order."""
    return [val for v, st, val in zip(cols["variant"], cols["status"], cols[metric]) if v == variant and st in _RESULT]


def _rows_by_point(cols: Mapping[str, list[Any]], axis: str, results: bool = False) -> dict[tuple[Any, Any], list[int]]:
    """(variant, value of ``axis``) -> the rows of that grid point, in run order (only those with a
    result, status ``ok`` or ``diverged``, if ``results``): one pass over the runs, so that a
    report's per-point tables and figures take time linear in the runs, not runs x points."""
    out: dict[tuple[Any, Any], list[int]] = {}
    for i, (v, x, st) in enumerate(zip(cols["variant"], cols[f"axis.{axis}"], cols["status"])):
        if not results or st in _RESULT:
            out.setdefault((v, x), []).append(i)
    return out


def _markdown(camp: Mapping[str, Any], cols: Mapping[str, list[Any]], metrics: list[str], axis: str | None,
              figs: list[str], table: Any) -> str:
    sw = camp["sweep"]
    n = len(cols["run_id"])
    lines = [f"# Sweep `{camp['name']}`", ""]
    if sw.get("description"):
        lines += [" ".join(sw["description"].split()), ""]
    lines += [f"- sweep file: `{camp.get('sweep_file')}`", f"- scenario: `{os.path.basename(camp['scenario'])}`",
              f"- project version: {camp['version']}", f"- campaign seed: {sw['seed']}, samples per grid point: {sw['samples']}",
              f"- axes: {', '.join(f'`{a}`' for a in camp['axes']) or 'none'}",
              f"- fixed overrides: {', '.join(f'`{k}={_short(v)}`' for k, v in sw.get('set', {}).items()) or 'none'}",
              f"- runs: {n} ({len(_variants(cols))} variants)", "", "## Runs by status", "",
              "| status | runs |", "|---|---|"]
    counts: dict[str, int] = {}
    for s in cols["status"]:
        counts[s] = counts.get(s, 0) + 1
    lines += [f"| {k} | {v} |" for k, v in sorted(counts.items())]
    bad = [(cols["run_index"][i], cols["variant"][i], cols["status"][i], cols["reason"][i]) for i in range(n)
           if cols["status"][i] != "ok"]
    if bad:
        lines += ["", "Runs not `ok`:", ""] + [f"- run {i} ({v}): {s}{': ' + r if r else ''}" for i, v, s, r in bad[:50]]
        if len(bad) > 50:
            lines.append(f"- ... and {len(bad) - 50} more (see sweep.parquet)")
    lines += ["", "## Statistics", "",
              "Over the runs with status `ok` or `diverged` (a diverged run's summary covers the steps before "
              "it diverged) and a finite value; std is the sample standard deviation "
              "(ddof 1), quantiles by linear interpolation, and the 95 % confidence interval of the mean is "
              "t-based: mean ± t(0.975, n − 1) · std / √n.", ""]
    at = _rows_by_point(cols, axis, results=sw["samples"] > 1) if axis is not None else {}
    for m in metrics:
        unit = table.schema.field(m).metadata.get(b"unit", b"").decode()
        lines += [f"### `{m}`" + (f" [{unit}]" if unit else ""), ""]
        lines.append(_stats_table([(v, stats(_values(cols, m, v))) for v in _variants(cols)], "variant"))
        if axis is not None and sw["samples"] > 1:
            xs = sorted(set(cols[f"axis.{axis}"]))
            rows = [(f"{v}, {axis} = {_g(x)}", stats([cols[m][i] for i in at.get((v, x), ())]))
                    for v in _variants(cols) for x in xs]
            lines.append(_stats_table(rows, "variant, point"))
        elif axis is not None:
            vs = _variants(cols)
            xs = sorted(set(cols[f"axis.{axis}"]))
            head = f"| `{axis}` | " + " | ".join(vs) + " |"
            lines += [head, "|---|" + "---|" * len(vs)]
            for x in xs:
                cells = []
                for v in vs:
                    rows_vx = at.get((v, x), ())
                    got, st = [cols[m][i] for i in rows_vx], [cols["status"][i] for i in rows_vx]
                    cells.append(", ".join(_g(g) + ("" if s == "ok" else f" ({s})") for g, s in zip(got, st)) or "-")
                lines.append(f"| {_g(x)} | " + " | ".join(cells) + " |")
            lines.append("")
    if figs:
        lines += ["## Figures", ""] + [f"![{f}](figures/{f})" for f in figs] + [""]
    return "\n".join(lines).rstrip() + "\n"


def warm_imports(figures: bool = True) -> None:
    """Import what :func:`build_report` needs (SciPy's t distribution, pyarrow's Parquet writer,
    matplotlib with the Agg backend), e.g. in a thread while the campaign runs, so that the
    report at its end does not start with them."""
    import pyarrow.parquet  # noqa: F401
    from scipy.stats import t  # noqa: F401

    if figures:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401


def write_figures(out_dir: str, camp: Mapping[str, Any], cols: Mapping[str, list[Any]], metrics: list[str],
                  axis: str | None) -> list[str]:
    """One PNG per metric: against the axis (one-factor grid) or histograms and box plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = os.path.join(out_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    for old in os.listdir(fig_dir):  # figures of an earlier report (other metrics) must not linger
        if old.endswith(".png"):
            os.remove(os.path.join(fig_dir, old))
    names: list[str] = []
    variants = _variants(cols)
    at = _rows_by_point(cols, axis, results=True) if axis is not None else {}
    for m in metrics:
        if axis is not None:
            fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=110)
            xs = sorted(set(cols[f"axis.{axis}"]))
            for v in variants:
                med, lo, hi, xv = [], [], [], []
                for x in xs:
                    vals = [cols[m][i] for i in at.get((v, x), ()) if math.isfinite(cols[m][i])]
                    if vals:
                        q = np.quantile(vals, [0.05, 0.5, 0.95])
                        xv.append(x)
                        lo.append(q[0])
                        med.append(q[1])
                        hi.append(q[2])
                line, = ax.plot(xv, med, "o-", label=v)
                if camp["sweep"]["samples"] > 1:
                    ax.fill_between(xv, lo, hi, color=line.get_color(), alpha=0.2)
            ax.set_xlabel(f"{axis} [{unit_of(axis) or '-'}]")
            ax.set_ylabel(f"{m} [{unit_of(m) or '-'}]" if not m.startswith("derived.") else
                          f"{m} [{camp['sweep']['derived'][m[8:]].get('unit', '1')}]")
            band = " (median, 5-95 % band)" if camp["sweep"]["samples"] > 1 else ""
            ax.set_title(f"{camp['name']}: {m}{band}", fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            name = f"{_fname(m)}_vs_{_fname(axis)}.png"
        else:
            fig, (ah, ab) = plt.subplots(1, 2, figsize=(10.0, 4.2), dpi=110)
            data = [[x for x in _values(cols, m, v) if math.isfinite(x)] for v in variants]
            allv = [x for d in data for x in d]
            bins = np.histogram_bin_edges(allv, bins=15) if allv else 10
            for v, d in zip(variants, data):
                if d:
                    ah.hist(d, bins=bins, histtype="step", linewidth=1.5, label=f"{v} (n={len(d)})")
            ah.set_xlabel(f"{m} [{unit_of(m) or '-'}]")
            ah.set_ylabel("runs")
            ah.legend(fontsize=8)
            ah.grid(True, alpha=0.3)
            ab.boxplot([d if d else [math.nan] for d in data], whis=(5, 95))
            ab.set_xticks(range(1, len(variants) + 1), variants)
            ab.set_ylabel(f"{m} [{unit_of(m) or '-'}]")
            ab.set_title("box: quartiles, whiskers 5-95 %", fontsize=9)
            ab.grid(True, alpha=0.3)
            fig.suptitle(f"{camp['name']}: {m}", fontsize=10)
            name = f"{_fname(m)}_hist.png"
        fig.tight_layout()
        fig.savefig(os.path.join(fig_dir, name))
        plt.close(fig)
        names.append(name)
    return names
