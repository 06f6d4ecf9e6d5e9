"""sil.safety.heap.trim_heap hands freed heap pages back to the OS (glibc), and nothing else; the CLI
has the allocators pyarrow and the Rerun SDK bundle (mimalloc) hand theirs back too."""

import ctypes.util
import os
import platform
import subprocess
import sys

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


_MIMALLOC_CHILD = r"""
import os, sys, time
import sil.cli  # noqa: F401  (sets the bundled allocators' purge delay, unless the environment has one)
import pyarrow as pa
def rss():
    with open("/proc/self/status") as fh:
        return next(int(l.split()[1]) for l in fh if l.startswith("VmRSS")) / 1024.0
r0 = rss()
bufs = [pa.allocate_buffer(48_000) for _ in range(4000)]  # ~190 MB through pyarrow's mimalloc
for b in bufs:
    memoryview(b).cast("B")[::4096]
del bufs, b
for _ in range(2):  # mimalloc purges on its own calls
    x = [pa.allocate_buffer(100) for _ in range(10)]
    time.sleep(0.05)
print(rss() - r0, os.environ["MIMALLOC_PURGE_DELAY"])
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads VmRSS from /proc")
def test_the_cli_process_returns_what_pyarrow_freed_and_keeps_a_users_allocator_setting():
    """The CLI sets MIMALLOC_PURGE_DELAY=0 for the mimalloc pyarrow and the Rerun SDK bundle: of
    ~190 MB allocated and freed through pyarrow almost nothing stays resident; with a user's own
    delay (kept) most of it does."""
    env = {k: v for k, v in os.environ.items() if k != "MIMALLOC_PURGE_DELAY"}
    ours = subprocess.run([sys.executable, "-c", _MIMALLOC_CHILD], env=env, capture_output=True, text=True, check=True)
    kept, delay = ours.stdout.split()
    assert delay == "0" and float(kept) < 30.0, ours.stdout
    users = subprocess.run([sys.executable, "-c", _MIMALLOC_CHILD], env={**env, "MIMALLOC_PURGE_DELAY": "60000"},
                           capture_output=True, text=True, check=True)
    kept, delay = users.stdout.split()
    assert delay == "60000" and float(kept) > 100.0, users.stdout
