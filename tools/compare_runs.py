"""Compare two run folders entry by entry: summary.json and every column of every Parquet file.

Usage::

    python tools/compare_runs.py A_DIR B_DIR [--rtol R] [--ignore KEY ...] [--rename OLD=NEW ...]

A_DIR and B_DIR are run folders (each with ``summary.json`` and ``timeseries.parquet``) or
folders of run folders (compared by matching subfolder names; a run folder on one side only is
a difference). Compared:

* ``summary.json``: every entry of the flattened document (``tracking.output_error_max_m``,
  ``traction.slip_events.0.t_start_s``, ...); numbers by their bits, everything else by equality;
* every ``*.parquet`` file of the run folder (``timeseries.parquet`` and any other): the row
  count, the column names, each column's Arrow type and every value. Numeric columns (floats,
  integers, booleans) are compared as float64 bit patterns, so ``-0.0`` differs from ``0.0``;
  NaN equals NaN at the same place (its payload is not compared). Text and nested columns by
  equality.

"Identical" means bit for bit with the default ``--rtol 0``; ``--rtol R`` accepts numbers whose
difference is at most ``R * max(|a|, |b|)`` (for a change that is known to move round-off; say R
where it is used). For every entry that differs, the maximum absolute and relative difference
and the number of differing values are printed.

Left out: the wall-clock entries of the summary (``sim.wall_s``, ``sim.realtime_factor``, the rig's ``wall_s``, any key
ending in ``_wall_s``; more with ``--ignore KEY``) and ``manifest.json`` (times, command line,
version). ``--rename OLD=NEW`` compares A's column or summary key OLD with B's NEW (a column
renamed between the two versions; repeatable).

Exit code: 0 if everything is identical (within ``--rtol``), 1 if anything differs (the table
says what), 2 on bad input (a missing folder or file, a bad option).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

WALL_CLOCK = ("sim.wall_s", "sim.realtime_factor", "wall_s")  # wall_s: the single-wheel rig's summary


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


def num_diff(a, b, rtol: float = 0.0) -> tuple[float, float, int]:
    """(max abs diff, max rel diff, number of differing entries) of two equal-shape arrays.

    Equal means the same float64 bits (so -0.0 != 0.0), or both NaN, or with ``rtol > 0`` a
    difference of at most ``rtol * max(|a|, |b|)``.
    """
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    both_nan = np.isnan(a) & np.isnan(b)
    same = (a.view(np.uint64) == b.view(np.uint64)) | both_nan
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.where(same, 0.0, np.abs(a - b))
        d = np.where(np.isnan(d), np.inf, d)  # NaN or an infinity on one side only
        scale = np.maximum(np.abs(a), np.abs(b))
        rel = np.where(same, 0.0, np.where(scale > 0, d / np.where(scale > 0, scale, 1.0), 0.0))
    if rtol > 0:
        same = same | (d <= rtol * scale)
    bad = ~same
    n = int(np.count_nonzero(bad))
    if n == 0:
        return 0.0, 0.0, 0
    return float(np.max(d[bad])), float(np.max(rel[bad])), n


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def compare_summary(a: dict, b: dict, ignore=(), rename=None, rtol: float = 0.0) -> list[tuple[str, str]]:
    """Rows (key, what differs) between two summary documents."""
    rename = rename or {}
    fa = {rename.get(k, k): v for k, v in _flatten(a).items()}
    fb = _flatten(b)
    rows = []
    for key in sorted(set(fa) | set(fb)):
        if key in ignore or key.endswith("_wall_s"):
            continue
        if key not in fa or key not in fb:
            rows.append((key, "only in " + ("B" if key not in fa else "A")))
            continue
        va, vb = fa[key], fb[key]
        if _is_number(va) and _is_number(vb):
            dab, drel, bad = num_diff(np.array([va]), np.array([vb]), rtol)
            if bad:
                rows.append((key, f"abs {dab:.3e} rel {drel:.3e}  ({va!r} vs {vb!r})"))
        elif type(va) is not type(vb) or va != vb:
            rows.append((key, f"{va!r} vs {vb!r}"))
    return rows


def _numeric(col) -> np.ndarray | None:
    """A numeric Arrow column as float64 (nulls as NaN), None for text and nested types."""
    import pyarrow as pa

    t = col.type
    if not (pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_boolean(t)):
        return None
    return np.asarray(col.cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=np.float64)


def compare_parquet(pa_path: Path, pb_path: Path, rename=None, rtol: float = 0.0) -> list[tuple[str, str]]:
    """Rows (column, what differs) between two Parquet files."""
    import pyarrow.parquet as pq

    rename = rename or {}
    ta, tb = pq.read_table(pa_path), pq.read_table(pb_path)
    cols_a = {rename.get(n, n): n for n in ta.column_names}
    rows = []
    if ta.num_rows != tb.num_rows:
        rows.append(("(rows)", f"{ta.num_rows} vs {tb.num_rows}"))
    nb = set(tb.column_names)
    for name in sorted(set(cols_a) ^ nb):
        rows.append((name, "only in " + ("A" if name in cols_a else "B")))
    n = min(ta.num_rows, tb.num_rows)
    for name, a_name in cols_a.items():
        if name not in nb:
            continue
        ca, cb = ta.column(a_name).slice(0, n), tb.column(name).slice(0, n)
        if ca.type != cb.type:
            rows.append((name, f"type {ca.type} vs {cb.type}"))
        xa, xb = _numeric(ca), _numeric(cb)
        if xa is None or xb is None:  # text or nested: exact equality only
            bad = sum(1 for u, v in zip(ca.to_pylist(), cb.to_pylist()) if u != v)
            if bad:
                rows.append((name, f"{bad} of {n} entries differ (non-numeric)"))
            continue
        dab, drel, bad = num_diff(xa, xb, rtol)
        if bad:
            rows.append((name, f"abs {dab:.3e} rel {drel:.3e}  ({bad} of {xa.size} entries)"))
    return rows


def compare_run(a: Path, b: Path, ignore=(), rename=None, rtol: float = 0.0) -> list[tuple[str, str]]:
    """Rows (entry, what differs) between two run folders; FileNotFoundError if one lacks a file."""
    for f in ("summary.json", "timeseries.parquet"):
        for d in (a, b):
            if not (d / f).is_file():
                raise FileNotFoundError(f"{f}: missing in {d}")
    rows = [("summary." + k, v) for k, v in compare_summary(json.loads((a / "summary.json").read_text()),
                                                            json.loads((b / "summary.json").read_text()),
                                                            ignore, rename, rtol)]
    pq_a = {p.name for p in a.glob("*.parquet")}
    pq_b = {p.name for p in b.glob("*.parquet")}
    for name in sorted(pq_a ^ pq_b):
        rows.append((name, "only in " + ("A" if name in pq_a else "B")))
    for name in sorted(pq_a & pq_b):
        stem = name[: -len(".parquet")]
        rows += [(f"{stem}.{k}", v) for k, v in compare_parquet(a / name, b / name, rename, rtol)]
    return rows


def _renames(items) -> dict[str, str]:
    out = {}
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old or not new:
            raise ValueError(f"--rename: expected OLD=NEW, got {item!r}")
        out[old] = new
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--ignore", action="append", default=list(WALL_CLOCK),
                    help="summary key to leave out (repeatable); the wall-clock keys always are")
    ap.add_argument("--rename", action="append", default=[], metavar="OLD=NEW",
                    help="A's column or summary key OLD is B's NEW (repeatable)")
    ap.add_argument("--rtol", type=float, default=0.0,
                    help="accepted relative difference per number (default 0: bit for bit)")
    args = ap.parse_args(argv)
    try:
        rename = _renames(args.rename)
        if not (math.isfinite(args.rtol) and args.rtol >= 0):
            raise ValueError(f"--rtol: must be a finite number >= 0, got {args.rtol}")
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    for d in (args.a, args.b):
        if not d.is_dir():
            print(f"{d}: not a folder", file=sys.stderr)
            return 2
    differ = False
    if (args.a / "summary.json").is_file():
        pairs = [(args.a.name, args.a, args.b)]
    else:
        names_a = {p.name for p in args.a.iterdir() if (p / "summary.json").is_file()}
        names_b = {p.name for p in args.b.iterdir() if (p / "summary.json").is_file()}
        for name in sorted(names_a ^ names_b):
            differ = True
            print(f"{name}: a run folder only in {'A' if name in names_a else 'B'}")
        pairs = [(n, args.a / n, args.b / n) for n in sorted(names_a & names_b)]
        if not pairs:
            print(f"{args.a}: no run folders (no summary.json in it or its subfolders)", file=sys.stderr)
            return 2
    for name, a, b in pairs:
        try:
            rows = compare_run(a, b, set(args.ignore), rename, args.rtol)
        except FileNotFoundError as exc:
            print(f"{name}: {exc}", file=sys.stderr)
            return 2
        if rows:
            differ = True
            print(f"{name}: {len(rows)} entries differ")
            for k, v in rows:
                print(f"  {k}: {v}")
        else:
            print(f"{name}: identical" + (" (bit for bit)" if args.rtol == 0 else f" (within rtol {args.rtol:g})"))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
