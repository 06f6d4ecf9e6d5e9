"""sil.safety.heap.trim_heap hands freed heap pages back to the OS (glibc), and nothing else."""

import ctypes.util
import platform

import pytest

from sil.safety import heap


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS")) / 1024.0


glibc = platform.libc_ver()[0] == "glibc" and ctypes.util.find_library("c") is not None


@pytest.mark.skipif(not glibc, reason="malloc_trim is glibc's")
def test_freed_heap_pages_go_back_to_the_os():
    # 3000 blocks of 48 KB (below glibc's mmap threshold, so on the heap), every 50th kept: the
    # kept ones pin the heap's top, so glibc's own trimming at free cannot return the rest
    blocks = [bytearray(48 * 1024) for _ in range(3000)]
    for b in blocks:
        b[::4096] = b"\1" * len(b[::4096])  # touch every page
    keep = blocks[::50]
    grown = _rss_mb()
    del blocks
    freed = _rss_mb()
    heap.trim_heap()
    trimmed = _rss_mb()
    assert keep  # still alive
    # about 141 MB were freed; without the trim most of it stays resident
    assert grown - trimmed > 100.0, (grown, freed, trimmed)
    assert freed - trimmed > 50.0, (grown, freed, trimmed)


def test_trim_is_harmless_to_call_often():
    for _ in range(3):
        heap.trim_heap()
    assert heap._MALLOC_TRIM is not None
