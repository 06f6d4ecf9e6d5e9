"""The files a run's columns are written to and read from: Parquet, Arrow IPC part files, JSON.

While a run goes, :class:`PartWriter` appends one Arrow IPC record batch per flush to
``timeseries.parts/part-000000.arrows`` (every complete batch can be read back after a
SIGKILL, so a kill loses at most the rows since the last flush); :func:`merge_parts` merges the
parts into ``timeseries.parquet``. Every file is written to a temporary name in its own folder
and renamed into place (``os.replace``, atomic on one filesystem), without following symlinks
(:mod:`sil.safety.rundir`).

:func:`read_timeseries` is the one reader of a run's time series, complete or not.
"""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sil.safety import rundir
from sil.safety.heap import trim_heap

__all__ = ["write_parquet", "read_parquet", "read_timeseries", "timeseries_rows", "Timeseries",
           "iter_chunks", "reduce_minmax", "MinMaxBuckets", "FIGURE_POINTS", "PartWriter", "ConcatChunks", "row_group_file", "merge_parts", "remove_parts", "dump_json", "load_json"]

_PARQUET = dict(compression="zstd", use_dictionary=False, write_statistics=False)
# float columns of a simulation rarely repeat: dictionaries and statistics only cost time here
# Size of a row group of the merged file: at least _ROW_GROUP_BYTES, and for a long run the size S that
# makes the merge's buffer (S) and the file's metadata, which every reader holds whole ((T / S) row groups
# of _GROUP_META_BYTES_PER_COLUMN per column, ~0.29 MB for 338 columns), cost the same: S = sqrt(T x meta)
# for T bytes of data, their least sum (docs/outputs.md, Memory). 8 MB up to ~220 MB of data (~800 s of
# case 1), ~17 MB for 3600 s.
_ROW_GROUP_BYTES = 8 * 1024 * 1024
_GROUP_META_BYTES_PER_COLUMN = 870  # pyarrow's FileMetaData per column chunk (measured: 33 MB for 113 x 338)


def _row_group_rows(data_bytes: int, ncols: int) -> int:
    """Rows per row group for ``data_bytes`` of ``ncols`` float64 columns (see _ROW_GROUP_BYTES)."""
    meta = _GROUP_META_BYTES_PER_COLUMN * max(1, ncols)
    size = max(_ROW_GROUP_BYTES, int(math.sqrt(max(0, data_bytes) * meta)))
    return max(256, size // (8 * max(1, ncols)))


def _table(cols: Mapping[str, np.ndarray]) -> pa.Table:
    arrays, names = [], []
    for k in cols:
        v = cols[k]
        if v.dtype == object:
            arrays.append(pa.array([str(x) for x in v], type=pa.string()))
        else:
            arrays.append(pa.array(np.asarray(v, dtype=np.float64)))
        names.append(k)
    return pa.Table.from_arrays(arrays, names=names)


@contextlib.contextmanager
def _atomic_file(path: str) -> Iterator[Any]:
    """A binary file that becomes ``path`` when the block ends: written to a temporary name in
    the same folder (created exclusively, no symlink followed), synced and renamed into place;
    removed if the block raises."""
    tmp = rundir.tmp_name(path)
    rundir.unlink_quiet(tmp)
    fd = rundir.create_exclusive(tmp)
    try:
        # a 1 MB buffer: pyarrow's Parquet writer hands over many small buffers (one write each
        # with the default 8 KB: ~10 ms of a 20 s case-1 file's 30 ms)
        with os.fdopen(fd, "wb", buffering=1 << 20) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        rundir.unlink_quiet(tmp)
        raise


def _write_table(path: str, table: pa.Table, **kw: Any) -> None:
    """``table`` to ``path`` through a temporary file renamed into place (:func:`_atomic_file`)."""
    with _atomic_file(path) as fh:
        pq.write_table(table, fh, **_PARQUET, **kw)


def write_parquet(path: str, cols: Mapping[str, np.ndarray]) -> None:
    """One row per control step, one column per entry of ``cols`` (text columns as strings)."""
    _write_table(path, _table(cols))


def _to_numpy(col: Any) -> np.ndarray:
    if pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
        return np.asarray(col.to_pylist(), dtype=object)
    return col.to_numpy()


def read_parquet(path: str, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Inverse of :func:`write_parquet` (optionally only ``columns``)."""
    t = pq.read_table(path, columns=None if columns is None else list(columns))
    return {name: _to_numpy(t.column(name)) for name in t.column_names}


# ---- part files ----------------------------------------------------------------------------

def _parts(run_dir: str) -> list[str]:
    return sorted(glob.glob(os.path.join(glob.escape(os.path.join(run_dir, rundir.PARTS)), "part-*.arrows")))


class PartWriter:
    """The time series of a running run as Arrow IPC streams (``part-000000.arrows``, ...).

    Each chunk is one record batch appended to the current stream and flushed to the operating
    system, so after a SIGKILL every complete batch can be read back (:func:`_read_part`). A
    chunk with other columns than the stream's (a new entry of the controller's Record) starts
    the next part file.
    """

    def __init__(self, folder: str) -> None:
        if os.path.lexists(folder):
            raise rundir.RunFolderError(folder, "already exists")
        os.mkdir(folder)
        self.folder, self.k, self.rows = folder, 0, 0
        self._fh: Any = None
        self._w: Any = None
        self._schema: pa.Schema | None = None

    def write(self, cols: Mapping[str, np.ndarray]) -> None:
        table = _table(cols)
        if self._w is None or not table.schema.equals(self._schema):
            self._next(table.schema)
        self._w.write_table(table)
        self._fh.flush()
        self.rows += table.num_rows

    def _next(self, schema: pa.Schema) -> None:
        self.close()
        fd = rundir.create_exclusive(os.path.join(self.folder, f"part-{self.k:06d}.arrows"))
        self._fh = os.fdopen(fd, "wb", buffering=1 << 20)  # one write per batch at flush(), not one per Arrow buffer
        self._w = pa.ipc.new_stream(self._fh, schema)
        self._schema = schema
        self.k += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
            self._fh.close()
            self._w = self._fh = None


def _part_batches(path: str) -> tuple[pa.Schema | None, Iterator[pa.RecordBatch]]:
    """(schema, complete record batches) of one part, read one batch at a time; a batch cut by
    a kill ends the stream; (None, nothing) if not even the schema was written."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    fh = os.fdopen(fd, "rb")
    try:
        reader = pa.ipc.open_stream(fh)
    except (pa.ArrowInvalid, OSError):
        fh.close()
        return None, iter(())

    def batches() -> Iterator[pa.RecordBatch]:
        with fh:
            while True:
                try:
                    yield reader.read_next_batch()
                except StopIteration:
                    return
                except (pa.ArrowInvalid, OSError):  # the batch being written when the run was killed
                    return

    return reader.schema, batches()


def _read_part(path: str, columns: Sequence[str] | None = None) -> pa.Table | None:
    """Every complete record batch of one part (None if not even the schema was written)."""
    schema, batches = _part_batches(path)
    if schema is None:
        return None
    t = pa.Table.from_batches(list(batches), schema=schema)
    if columns is not None:
        t = t.select([c for c in columns if c in t.schema.names])
    return t


def _schema(schemas: Sequence[pa.Schema]) -> pa.Schema:
    """Union of the parts' columns in the order of the last part (the recorder never drops a
    column, so the last part holds every one), then any others in order of appearance."""
    fields = {f.name: f for f in schemas[-1]}
    for sch in schemas:
        for f in sch:
            fields.setdefault(f.name, f)
    return pa.schema(list(fields.values()))


def _conform(table: pa.Table, schema: pa.Schema, columns: Sequence[str] | None = None) -> pa.Table:
    """``table`` with ``schema``'s columns (a column missing from it: NaN, text "")."""
    names = schema.names if columns is None else list(columns)
    have = table.schema.names
    if have == names:
        return table
    pos = {name: j for j, name in enumerate(have)}
    n = table.num_rows
    arrays = []
    for name in names:
        if name in pos:
            arrays.append(table.column(pos[name]))
        else:
            typ = schema.field(name).type
            arrays.append(pa.array([""] * n, type=typ) if pa.types.is_string(typ) else pa.array(np.full(n, np.nan)))
    return pa.Table.from_arrays(arrays, names=names)


def _part_tables(run_dir: str, columns: Sequence[str] | None = None) -> list[pa.Table]:
    return [t for t in (_read_part(p, columns) for p in _parts(run_dir)) if t is not None]


def merge_parts(run_dir: str, *, remove: bool = True) -> int:
    """Merge ``timeseries.parts/`` into ``timeseries.parquet`` (row groups of about 8 MB), then
    remove the parts. Returns the number of rows."""
    out = os.path.join(run_dir, rundir.TIMESERIES)
    paths = _parts(run_dir)
    schemas = [sch for sch in (_part_batches(p)[0] for p in paths) if sch is not None]  # the schemas first
    if not schemas:
        write_parquet(out, {"t": np.zeros(0)})
        rows = 0
    else:
        schema = _schema(schemas)
        group = _row_group_rows(sum(os.path.getsize(p) for p in paths), len(schema))
        rows = 0
        with _atomic_file(out) as fh, pq.ParquetWriter(fh, schema, **_PARQUET) as w:
            buf: list[pa.Table] = []
            held = 0
            for p in paths:  # then the data, one record batch at a time
                for batch in _part_batches(p)[1]:
                    t = _conform(pa.Table.from_batches([batch]), schema)
                    buf.append(t)
                    held += t.num_rows
                    if held < group:
                        continue
                    w.write_table(pa.concat_tables(buf), row_group_size=held)
                    rows += held
                    buf, held = [], 0
            if buf or rows == 0:
                w.write_table(pa.concat_tables(buf) if buf else schema.empty_table(), row_group_size=max(1, held))
                rows += held
    if remove:
        remove_parts(run_dir)
    trim_heap()
    return rows



def remove_parts(run_dir: str) -> None:
    """Remove ``timeseries.parts/`` (its files, then the folder; a symlink is not followed)."""
    pdir = os.path.join(run_dir, rundir.PARTS)
    if os.path.isdir(pdir) and not os.path.islink(pdir):
        for name in os.listdir(pdir):
            rundir.unlink_quiet(os.path.join(pdir, name))
        try:
            os.rmdir(pdir)
        except OSError:
            pass


# ---- readers -------------------------------------------------------------------------------

def read_timeseries(run_dir: str, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Every column (or only ``columns``) of a run's time series as 1-D arrays, text columns as
    object arrays of str.

    Works on a complete run folder (``timeseries.parquet``) and on one whose run was killed
    (the part files written up to the last flush, in order; a column that appeared later is NaN
    / "" before). Raises ``FileNotFoundError`` if the folder holds neither.
    """
    full = os.path.join(run_dir, rundir.TIMESERIES)
    if os.path.isfile(full):
        return read_parquet(full, columns)
    tables = _part_tables(run_dir)
    if not tables:
        raise FileNotFoundError(f"{run_dir}: no time series ({rundir.TIMESERIES} or {rundir.PARTS}/)")
    schema = _schema([t.schema for t in tables])
    names = [f.name for f in schema] if columns is None else [c for c in columns if c in schema.names]
    t = pa.concat_tables([_conform(x, schema, names) for x in tables])
    return {name: _to_numpy(t.column(name)) for name in names}


def timeseries_rows(run_dir: str) -> tuple[int, float | None]:
    """(rows, last time [s]) of a run's time series, complete or not ((0, None) if none); reads
    the file's metadata and last row group, or the parts one record batch at a time."""
    full = os.path.join(run_dir, rundir.TIMESERIES)
    if os.path.isfile(full):
        ts = Timeseries(run_dir)
        last = ts.last("t") if "t" in ts else None
        return (ts.num_rows, last) if ts.num_rows and last is not None else (0, None)
    rows, last = 0, None
    for p in _parts(run_dir):
        schema, batches = _part_batches(p)
        if schema is None or "t" not in schema.names:
            continue
        j = schema.names.index("t")
        for batch in batches:
            if batch.num_rows:
                rows += batch.num_rows
                last = float(batch.column(j)[batch.num_rows - 1].as_py())
    return (rows, last) if rows else (0, None)


class _Columns(Mapping[str, np.ndarray]):
    """A mapping over a fixed, ordered list of column names (``_names``, and ``_set`` of them),
    whose values a subclass's ``__getitem__`` produces when asked for."""

    _names: list[str]
    _set: set[str]

    def __contains__(self, key: object) -> bool:
        return key in self._set

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


class Timeseries(_Columns):
    """The columns of a complete run's ``timeseries.parquet``, each read from the file when asked
    for (a column dict for :func:`sil.run.metrics.summarize` whose memory does not grow with the
    run's length beyond the columns in use)."""

    def __init__(self, run_dir: str) -> None:
        self.run_dir = run_dir
        self.path = os.path.join(run_dir, rundir.TIMESERIES)
        self._file = pq.ParquetFile(self.path)
        self._names = list(self._file.schema_arrow.names)
        self._set = set(self._names)
        self.num_rows = self._file.metadata.num_rows

    def row_group_reader(self) -> pq.ParquetFile:
        """The file opened again for reading row group by row group, without pre-buffering (with
        it pyarrow's resident memory grows with the rows read), sharing this object's metadata:
        for a long run that is tens of MB, which a second parse would hold twice (docs/outputs.md,
        Memory)."""
        return pq.ParquetFile(self.path, metadata=self._file.metadata, pre_buffer=False)

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._set:
            raise KeyError(key)
        return _to_numpy(self._file.read(columns=[key]).column(key))

    def __reduce__(self) -> tuple:  # sent to another process as the folder it reads (pool workers)
        return (Timeseries, (self.run_dir,))

    def _groups(self) -> list[tuple[int, int]]:
        """(first row, rows) of every row group."""
        out, r0 = [], 0
        for g in range(self._file.num_row_groups):
            n = self._file.metadata.row_group(g).num_rows
            out.append((r0, n))
            r0 += n
        return out

    def last(self, key: str) -> float | None:
        """The last value of a numeric column (one row group read), None if the file has no rows."""
        groups = [g for g, (_, n) in enumerate(self._groups()) if n]
        if not groups:
            return None
        col = self._file.read_row_group(groups[-1], columns=[key]).column(0)
        return float(col[len(col) - 1].as_py())

    def searchsorted(self, key: str, values: Sequence[float]) -> np.ndarray:
        """``np.searchsorted(self[key], values)`` for a non-decreasing column (the time), read one
        row group at a time."""
        v = np.asarray(values, float)
        out = np.zeros(v.size, np.int64)
        for g, (r0, n) in enumerate(self._groups()):
            if not n:
                continue
            col = _to_numpy(self._file.read_row_group(g, columns=[key]).column(0))
            out += np.searchsorted(col, v)  # the rows of this group below each value
        return out

    def take(self, rows: Sequence[int], columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """The values at ``rows`` (sorted, unique row indices) of ``columns`` (default every one),
        reading only the row groups that hold them."""
        rows = np.asarray(rows, np.int64)
        names = list(self._names if columns is None else [c for c in columns if c in self._set])
        parts: dict[str, list[np.ndarray]] = {k: [] for k in names}
        for g, (r0, n) in enumerate(self._groups()):
            sel = rows[(rows >= r0) & (rows < r0 + n)] - r0
            if not sel.size:
                continue
            # numpy indexing of each column (Table.take would import pyarrow.compute: ~0.5 s of a run's close)
            table = self._file.read_row_group(g, columns=names, use_threads=False)
            for k in names:
                parts[k].append(_to_numpy(table.column(k))[sel])
        return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}


def row_group_file(cols: Any, path: str) -> pq.ParquetFile:
    """``path`` opened for reading row group by row group, without pre-buffering: through the
    Timeseries ``cols`` when it is one (its metadata shared), else on its own."""
    if isinstance(cols, Timeseries):
        return cols.row_group_reader()
    return pq.ParquetFile(path, pre_buffer=False)


def iter_chunks(run_dir: str, rows: int) -> Iterator[dict[str, np.ndarray]]:
    """A complete run's time series in consecutive chunks of at most ``rows`` rows, read one row
    group at a time without pre-buffering (as the metrics read it: with ``iter_batches`` pyarrow's
    resident memory grows with the rows read); a chunk does not span two row groups."""
    pf = pq.ParquetFile(os.path.join(run_dir, rundir.TIMESERIES), pre_buffer=False)
    rows = max(1, int(rows))
    for g in range(pf.num_row_groups):
        table = pf.read_row_group(g, use_threads=False)
        for a in range(0, table.num_rows, rows):
            part = table.slice(a, rows)
            yield {name: _to_numpy(part.column(j)) for j, name in enumerate(part.schema.names)}
        del table


# ---- bounded reads for figures -----------------------------------------------------------------

FIGURE_POINTS = 4000
"""Points per series of a figure at most: 2 per bucket of the min/max reduction
(:func:`reduce_minmax`), about 4 per pixel column of a 900-pixel-wide figure."""


class MinMaxBuckets:
    """Running per-bucket minimum and maximum of columns given chunk by chunk.

    The rows ``0 .. n - 1`` fall into ``buckets`` consecutive buckets of (almost) equal row
    counts (bucket ``b`` holds rows ``edges[b] .. edges[b + 1] - 1``, ``edges = floor(b n /
    buckets)``). For every column the bucket's smallest and largest finite value and the first
    row where each occurs are kept (NaN and its row at the bucket start if the bucket has none).
    """

    def __init__(self, n: int, buckets: int) -> None:
        self.n, self.nb = int(n), max(1, min(int(buckets), int(n)))
        self.edges = (np.arange(self.nb + 1, dtype=np.int64) * self.n) // self.nb
        self.lo: dict[str, np.ndarray] = {}
        self.hi: dict[str, np.ndarray] = {}
        self.ilo: dict[str, np.ndarray] = {}
        self.ihi: dict[str, np.ndarray] = {}

    def add(self, r0: int, cols: Mapping[str, np.ndarray]) -> None:
        """The chunk of rows ``r0 .. r0 + len - 1`` of ``cols`` (numeric 1-D arrays)."""
        for k, v in cols.items():
            if v.dtype == object or not v.size:  # text columns have no extremes to keep
                continue
            if k not in self.lo:
                self.lo[k], self.hi[k] = np.full(self.nb, np.inf), np.full(self.nb, -np.inf)
                self.ilo[k], self.ihi[k] = self.edges[:-1].copy(), self.edges[:-1].copy()
            v = np.asarray(v, float)
            rows = np.arange(r0, r0 + v.size, dtype=np.int64)
            b = np.searchsorted(self.edges, rows, side="right") - 1
            starts = np.flatnonzero(np.concatenate([[True], b[1:] != b[:-1]]))
            ub = b[starts]
            seg = np.repeat(np.arange(starts.size), np.diff(np.append(starts, v.size)))
            fin = np.isfinite(v)
            for store, istore, fill, red, better in ((self.lo, self.ilo, np.inf, np.minimum, np.less),
                                                     (self.hi, self.ihi, -np.inf, np.maximum, np.greater)):
                x = np.where(fin, v, fill)
                m = red.reduceat(x, starts)
                first = np.minimum.reduceat(np.where(fin & (x == m[seg]), rows, np.iinfo(np.int64).max), starts)
                upd = better(m, store[k][ub])  # strictly better: on a tie the earlier row (an earlier chunk) stays
                store[k][ub[upd]] = m[upd]
                istore[k][ub[upd]] = first[upd]

    def series(self) -> dict[str, np.ndarray]:
        """Two points per bucket and column, the extreme that occurs first in the bucket first
        (NaN where a bucket has no finite value)."""
        out = {}
        for k in self.lo:
            lo, hi = self.lo[k].copy(), self.hi[k].copy()
            lo[~np.isfinite(lo)] = np.nan
            hi[~np.isfinite(hi)] = np.nan
            lo_first = self.ilo[k] <= self.ihi[k]
            out[k] = np.stack([np.where(lo_first, lo, hi), np.where(lo_first, hi, lo)], axis=1).ravel()
        return out


def reduce_minmax(path: str, columns: Sequence[str], points: int = FIGURE_POINTS) -> dict[str, np.ndarray]:
    """The numeric ``columns`` (those the file has) of a ``timeseries.parquet`` and its ``t``,
    read one row group at a time, reduced to at most ``points`` rows for a figure.

    A file of at most ``points`` rows is returned whole (the same arrays as
    :func:`read_parquet`). A longer one is cut into ``points // 2`` buckets of consecutive rows
    (:class:`MinMaxBuckets`): each column gives its bucket's exact minimum and maximum, in the
    order they occur, so that a spike or a slip shows however long the run; ``t`` gives the
    bucket's first and last time. A value is thereby drawn up to one bucket's duration (a pixel
    column or less at :data:`FIGURE_POINTS`) from where it occurred.
    """
    pf = pq.ParquetFile(path, pre_buffer=False)
    have = set(pf.schema_arrow.names)  # once: each call builds the schema anew (~0.5 ms)
    names = [c for c in dict.fromkeys(["t", *columns]) if c in have]
    n = pf.metadata.num_rows
    if n <= points:
        t = pf.read(columns=names, use_threads=False)
        return {k: _to_numpy(t.column(k)) for k in names}
    acc = MinMaxBuckets(n, points // 2)
    t_first, t_last = np.full(acc.nb, np.nan), np.full(acc.nb, np.nan)
    r0 = 0
    for g in range(pf.num_row_groups):
        table = pf.read_row_group(g, columns=names, use_threads=False)
        cols = {k: _to_numpy(table.column(k)) for k in names}
        del table
        m = len(cols["t"]) if "t" in cols else 0
        if m:
            rows = np.arange(r0, r0 + m)
            b = np.searchsorted(acc.edges, rows, side="right") - 1
            is_first, is_last = rows == acc.edges[b], rows == acc.edges[b + 1] - 1
            t_first[b[is_first]] = cols["t"][is_first]
            t_last[b[is_last]] = cols["t"][is_last]
            acc.add(r0, {k: v for k, v in cols.items() if k != "t"})
        r0 += m
    out = {"t": np.stack([t_first, t_last], axis=1).ravel()}
    out.update(acc.series())
    return out


# ---- one run, streamed -----------------------------------------------------------------------



def _filled(c: Mapping[str, np.ndarray], k: str, like: np.ndarray) -> np.ndarray:
    """Column ``k`` of chunk ``c``, or its rows of NaN (text: "") where the chunk has no such column."""
    if k in c:
        return c[k]
    return np.full(len(c["t"]), "", dtype=object) if like.dtype == object else np.full(len(c["t"]), np.nan)


def _concat_column(chunks: Sequence[Mapping[str, np.ndarray]], k: str) -> np.ndarray:
    like = next(c[k] for c in chunks if k in c)
    return np.concatenate([_filled(c, k, like) for c in chunks])


class ConcatChunks(_Columns):
    """Consecutive chunks as one mapping (a column missing from a chunk: NaN, text "", there), a
    column concatenated only when it is asked for: a reader of a few columns of many chunks (the
    recording's send) holds no copy of the others. :meth:`last_rows` is the last row of every
    column without concatenating any."""

    def __init__(self, chunks: Sequence[Mapping[str, np.ndarray]]) -> None:
        self._chunks = list(chunks)
        self._names = list(dict.fromkeys(k for c in self._chunks for k in c))
        self._set = set(self._names)
        self._got: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        v = self._got.get(key)
        if v is None:
            if key not in self._set:
                raise KeyError(key)
            v = self._got[key] = (self._chunks[0][key] if len(self._chunks) == 1
                                  else _concat_column(self._chunks, key))
        return v

    def last_rows(self) -> dict[str, np.ndarray]:
        """``{k: self[k][-1:]}`` for every column, from the last chunk."""
        last = self._chunks[-1]
        return {k: (last[k] if k in last else _filled(last, k, next(c[k] for c in self._chunks if k in c)))[-1:]
                for k in self._names}


def dump_json(path: str, obj: Any) -> None:
    """Write JSON with sorted keys and NaN as null (so the files are byte-stable), through a
    temporary file in the same folder renamed into place (no symlink followed)."""
    text = json.dumps(_clean(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"
    rundir.write_atomic(path, text.encode("utf-8"))


def dump_json_streamed(path: str, obj: Mapping[str, Any], key: str, items: Iterator[Any] | Sequence[Any]) -> None:
    """:func:`dump_json` of ``{**obj, key: list(items)}``, byte for byte, with the list written one
    item at a time: memory does not grow with the number of items (a campaign's run table)."""
    mark = "rovertrac-streamed-list-" + os.urandom(8).hex()
    text = json.dumps(_clean({**obj, key: mark}), indent=2, sort_keys=True, allow_nan=False) + "\n"
    head, sep, tail = text.partition(json.dumps(mark))
    if not sep:  # the mark is a plain string: json.dumps writes it as it is
        raise ValueError(f"cannot place {key!r} in the document")
    with _atomic_file(path) as fh:
        fh.write(head.encode("utf-8"))
        first = True
        for item in items:
            body = json.dumps(_clean(item), indent=2, sort_keys=True, allow_nan=False).replace("\n", "\n    ")
            fh.write((("[\n    " if first else ",\n    ") + body).encode("utf-8"))
            first = False
        fh.write(("[]" if first else "\n  ]").encode("utf-8"))
        fh.write(tail.encode("utf-8"))


def load_json(path: str) -> Any:
    """A JSON file of ours (a symlink is not followed)."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    with os.fdopen(fd, "r", encoding="utf-8") as fh:
        return json.load(fh)


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x
