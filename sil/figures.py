"""Figures of a run or a comparison (matplotlib, Agg backend), rebuilt from the Parquet files.

Placeholder header; the plotting functions follow below.
"""

from __future__ import annotations

import os

import numpy as np


def read_columns(run_dir: str) -> dict[str, np.ndarray]:
    """The time series of one run folder (``timeseries.parquet``), column name -> 1-D array."""
    from sil.record import read_parquet

    return read_parquet(os.path.join(run_dir, "timeseries.parquet"))
