"""Compare two run folders entry by entry: summary.json and every column of timeseries.parquet.

Usage::

    python tools/compare_runs.py A_DIR B_DIR [--ignore sim.wall_s --ignore sim.realtime_factor]

A_DIR and B_DIR are run folders (each with ``summary.json`` and ``timeseries.parquet``) or
folders of run folders (compared by matching subfolder names). For every numeric entry the
maximum absolute and relative difference is printed (relative to max(|a|, |b|) of the entry);
NaN equals NaN at the same place. Wall-clock entries (``sim.wall_s``,
``sim.realtime_factor`` and any key ending in ``_wall_s``) are left out by default.

Exit code: 0 if everything is bit-identical, 1 if anything differs (the table says what),
2 on bad input (a missing folder or file).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

WALL_CLOCK = ("sim.wall_s", "sim.realtime_factor")


def _flatten(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(_flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = d
    return out


def _num_diff(a: np.ndarray, b: np.ndarray) -> tuple[float, float, int]:
    """(max abs diff, max rel diff, number of differing entries); NaN == NaN."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    n = int(np.size(same) - np.count_nonzero(same))
    if n == 0:
        return 0.0, 0.0, 0
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(same, 0.0, np.abs(a - b))
        d = np.where(np.isnan(d), np.inf, d)  # NaN on one side only
        scale = np.maximum(np.abs(a), np.abs(b))
        rel = np.where(same, 0.0, d / np.where(scale > 0, scale, 1.0))
    return float(np.max(d)), float(np.max(rel)), n


def compare_summary(a: dict, b: dict, ignore) -> list[tuple[str, str]]:
    fa, fb = _flatten(a), _flatten(b)
    rows = []
    for key in sorted(set(fa) | set(fb)):
        if key in ignore or key.endswith("_wall_s"):
            continue
        if key not in fa or key not in fb:
            rows.append((key, "only in " + ("B" if key not in fa else "A")))
            continue
        va, vb = fa[key], fb[key]
        num = (int, float)
        if isinstance(va, num) and isinstance(vb, num) and not isinstance(va, bool) and not isinstance(vb, bool):
            if va == vb or (isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb)):
                continue
            dab, drel, _ = _num_diff(np.array([va]), np.array([vb]))
            rows.append((key, f"abs {dab:.3e} rel {drel:.3e}  ({va!r} vs {vb!r})"))
        elif va != vb:
            rows.append((key, f"{va!r} vs {vb!r}"))
    return rows


def compare_parquet(pa: Path, pb: Path) -> list[tuple[str, str]]:
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(pa), pq.read_table(pb)
    rows = []
    if ta.num_rows != tb.num_rows:
        rows.append(("(rows)", f"{ta.num_rows} vs {tb.num_rows}"))
    na, nb = set(ta.column_names), set(tb.column_names)
    for name in sorted(na ^ nb):
        rows.append((name, "only in " + ("A" if name in na else "B")))
    n = min(ta.num_rows, tb.num_rows)
    for name in ta.column_names:
        if name not in nb:
            continue
        ca, cb = ta.column(name).slice(0, n).to_pylist(), tb.column(name).slice(0, n).to_pylist()
        try:
            xa = np.array([np.nan if v is None else v for v in ca], dtype=float)
            xb = np.array([np.nan if v is None else v for v in cb], dtype=float)
        except (TypeError, ValueError):  # text or nested: exact equality only
            bad = sum(1 for u, v in zip(ca, cb) if u != v)
            if bad:
                rows.append((name, f"{bad} of {n} entries differ (non-numeric)"))
            continue
        dab, drel, bad = _num_diff(xa, xb)
        if bad:
            rows.append((name, f"abs {dab:.3e} rel {drel:.3e}  ({bad} of {xa.size} entries)"))
    return rows


def compare_run(a: Path, b: Path, ignore) -> list[tuple[str, str]]:
    rows = []
    for f in ("summary.json", "timeseries.parquet"):
        if not (a / f).is_file() or not (b / f).is_file():
            raise FileNotFoundError(f"{f}: missing in {a if not (a / f).is_file() else b}")
    rows += [("summary." + k, v) for k, v in compare_summary(json.loads((a / "summary.json").read_text()),
                                                          json.loads((b / "summary.json").read_text()), ignore)]
    rows += [("parquet." + k, v) for k, v in compare_parquet(a / "timeseries.parquet", b / "timeseries.parquet")]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--ignore", action="append", default=list(WALL_CLOCK),
                    help="summary key to leave out (repeatable); default: the wall-clock keys")
    args = ap.parse_args(argv)
    for d in (args.a, args.b):
        if not d.is_dir():
            print(f"{d}: not a folder", file=sys.stderr)
            return 2
    if (args.a / "summary.json").is_file():
        pairs = [(args.a.name, args.a, args.b)]
    else:
        names = sorted(p.name for p in args.a.iterdir() if (p / "summary.json").is_file())
        pairs = [(n, args.a / n, args.b / n) for n in names]
    differ = False
    for name, a, b in pairs:
        try:
            rows = compare_run(a, b, set(args.ignore))
        except FileNotFoundError as exc:
            print(f"{name}: {exc}", file=sys.stderr)
            return 2
        if rows:
            differ = True
            print(f"{name}: {len(rows)} entries differ")
            for k, v in rows:
                print(f"  {k}: {v}")
        else:
            print(f"{name}: bit-identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
