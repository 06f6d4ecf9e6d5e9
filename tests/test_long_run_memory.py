"""What keeps a long run's memory down (issue 22; docs/outputs.md, Memory): the recording's sends
grow with the run, a send reads only the columns it draws, and the merged file's row groups
balance the merge's buffer against the metadata every reader holds."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from sil.data import tables
from sil.data.tables import ConcatChunks
from sil.run.outputs import RECORDING_EVERY, RECORDING_EVERY_MAX, send_every


class _Counting(Mapping):
    """A chunk that counts the reads of each of its columns."""

    def __init__(self, cols: dict) -> None:
        self.cols, self.reads = cols, {}

    def __getitem__(self, k):
        self.reads[k] = self.reads.get(k, 0) + 1
        return self.cols[k]

    def __iter__(self):
        return iter(self.cols)

    def __len__(self):
        return len(self.cols)


def _chunks(rng: np.random.Generator) -> list[dict]:
    out = []
    for i, n in enumerate((5, 1, 7, 3)):
        c = {"t": np.arange(n, dtype=float) + 10 * i, "a": rng.normal(size=n)}
        if i != 1:
            c["b"] = rng.normal(size=n)  # missing from chunk 1
        if i >= 2:
            c["s"] = np.array([f"x{i}{j}" for j in range(n)], dtype=object)  # text, from chunk 2 on
        out.append(c)
    return out


def test_concatenated_chunks_fill_missing_columns_and_concatenate_only_what_is_read():
    rng = np.random.default_rng(4)
    raw = _chunks(rng)
    chunks = [_Counting(c) for c in raw]
    cc = ConcatChunks(chunks)
    assert list(cc) == ["t", "a", "b", "s"] and len(cc) == 4 and "b" in cc and "z" not in cc
    # the last rows come from the last chunk alone: no column is concatenated for them
    last = cc.last_rows()
    assert all(sum(c.reads.get(k, 0) for c in chunks[:-1]) == 0 for k in cc)
    np.testing.assert_array_equal(cc["a"], np.concatenate([c["a"] for c in raw]))
    assert all(c.reads.get("b", 0) == 0 for c in chunks[:-1])  # not asked for: not concatenated
    b = cc["b"]
    assert np.isnan(b[5]) and np.array_equal(b[:5], raw[0]["b"]) and np.array_equal(b[6:], np.concatenate([raw[2]["b"], raw[3]["b"]]))
    s = cc["s"]
    assert s.dtype == object and list(s[:6]) == [""] * 6 and list(s[6:]) == [*raw[2]["s"], *raw[3]["s"]]
    assert cc["b"] is b  # concatenated once
    for k in cc:
        np.testing.assert_array_equal(last[k], cc[k][-1:])
    with pytest.raises(KeyError):
        cc["z"]
    one = ConcatChunks([raw[0]])
    assert one["a"] is raw[0]["a"]  # a single chunk: its own arrays


def test_recording_sends_grow_with_the_run_and_leave_at_most_a_fifth_unsent():
    """Sends of send_every(sent) chunks: few for a long run, and after each chunk the unsent ones
    are at most the first send or about a quarter of those sent (the cap aside)."""
    sent, pending, sends, worst = 0, 0, 0, 0.0
    for chunk in range(1, 1801):  # 3600 s of case 1 (2 s a chunk)
        pending += 1
        if pending >= send_every(sent):
            sent, pending, sends = sent + pending, 0, sends + 1
        if sent >= 4 * RECORDING_EVERY_MAX:
            worst = max(worst, pending / chunk)
        assert pending < max(RECORDING_EVERY, min(RECORDING_EVERY_MAX, sent // 4))
    assert send_every(0) == RECORDING_EVERY and send_every(10**9) == RECORDING_EVERY_MAX
    assert sends <= 1800 // RECORDING_EVERY_MAX + 20  # 52 here, against 180 at a fixed 10 chunks
    assert worst < 0.2


@pytest.mark.parametrize("data_mb", [16, 160, 973, 10_000])
def test_row_groups_minimise_the_merge_buffer_plus_the_readers_metadata(data_mb):
    """The rows per row group: 8 MB groups for short runs; beyond, the size that minimises
    buffer + metadata, (S) + (T / S) x meta, checked against a numerical minimiser."""
    ncols = 338
    t = data_mb * 1e6
    meta = tables._GROUP_META_BYTES_PER_COLUMN * ncols
    size = 8 * ncols * tables._row_group_rows(int(t), ncols)
    res = minimize_scalar(lambda s: s + t / s * meta, bounds=(1e5, 1e10), method="bounded",
                          options={"xatol": 1.0})
    best = max(tables._ROW_GROUP_BYTES, res.x)
    assert size == pytest.approx(best, rel=0.002)  # rows are whole: 8 x 338 bytes of rounding
    if t * meta < tables._ROW_GROUP_BYTES ** 2:
        assert size == pytest.approx(tables._ROW_GROUP_BYTES, rel=0.002)
