"""Files of a run: ``timeseries.parquet``, ``summary.json`` and JSON in general.

Every file is written to a temporary name in its own folder and renamed into place
(``os.replace``, atomic on one filesystem); ``summary.json`` is written last, so a
``summary.json`` on disk means the other files are complete (docs/outputs.md).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Mapping

import numpy as np

from sil.rerun_log import write_rrd
from sil.scenario import Scenario

__all__ = ["write_outputs", "write_parquet", "read_parquet", "dump_json"]


def write_parquet(path: str, cols: Mapping[str, np.ndarray]) -> None:
    """One row per control step, one column per entry of ``cols`` (text columns as strings)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays, names = [], []
    for k in cols:
        v = cols[k]
        if v.dtype == object:
            arrays.append(pa.array([str(x) for x in v], type=pa.string()))
        else:
            arrays.append(pa.array(np.asarray(v, dtype=np.float64)))
        names.append(k)
    table = pa.Table.from_arrays(arrays, names=names)
    tmp = path + ".tmp"
    # float columns of a simulation rarely repeat: dictionaries and statistics only cost time here
    pq.write_table(table, tmp, compression="zstd", use_dictionary=False, write_statistics=False)
    os.replace(tmp, path)


def read_parquet(path: str) -> dict[str, np.ndarray]:
    """Inverse of :func:`write_parquet`."""
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    out = {}
    for name in t.column_names:
        col = t.column(name)
        out[name] = np.asarray(col.to_pylist(), dtype=object) if str(col.type) == "string" else col.to_numpy()
    return out


def write_outputs(out_dir: str, scenario: Scenario, cols: Mapping[str, np.ndarray], summary: Mapping[str, Any],
                  *, recording: bool, plant: Any = None) -> None:
    """Write ``timeseries.parquet``, ``recording.rrd`` (if ``recording``) and ``summary.json``.

    The summary is written last, so a ``summary.json`` on disk means the other files are complete.
    """
    os.makedirs(out_dir, exist_ok=True)
    write_parquet(os.path.join(out_dir, "timeseries.parquet"), cols)
    rrd = os.path.join(out_dir, "recording.rrd")
    if recording:
        write_rrd(rrd, scenario, [(None, cols)], plant=plant,
                  events=[(summary.get("traction") or {}).get("slip_events") or []])
    elif os.path.exists(rrd):
        os.remove(rrd)  # never leave a recording of another run next to this summary
    dump_json(os.path.join(out_dir, "summary.json"), summary)


def dump_json(path: str, obj: Any) -> None:
    """Write JSON with sorted keys and NaN as null (so the files are byte-stable), through a
    temporary file in the same folder renamed into place."""
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(_clean(obj), fh, indent=2, sort_keys=True, allow_nan=False)
        fh.write("\n")
    os.replace(tmp, path)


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
