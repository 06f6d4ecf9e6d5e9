"""The C heap handed back to the OS at the points of a run where much was freed.

glibc keeps freed pages in its heap, and a long run frees a lot in pieces: the Rerun SDK's
threads allocate and free each record batch they encode and write (a 3600 s case-1 run's
resident memory grew by about 60 MB in its loop, most of it free but kept, a standalone check
with 60 entities x 361 sends of 4000 rows: 151 -> 312 MB, 229 MB after ``malloc_trim``), and
the Parquet merge frees its row-group buffers and the writer's footer metadata at the end.
:func:`trim_heap` calls ``malloc_trim(0)``, which returns every free page to the OS; it is
called after each recording send (every ``send_every`` chunks, on the writer thread) and its close, at the
end of the merge and after the metrics (docs/outputs.md, Memory). It changes no output. On a
C library without ``malloc_trim`` (not glibc) it does nothing.
"""

from __future__ import annotations

from typing import Any

__all__ = ["trim_heap"]

_MALLOC_TRIM: Any = None  # the function once looked up; False where there is none


def trim_heap() -> None:
    """``malloc_trim(0)`` where the C library has it (glibc); nothing elsewhere."""
    global _MALLOC_TRIM
    if _MALLOC_TRIM is None:
        import ctypes
        import ctypes.util

        try:
            _MALLOC_TRIM = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):  # not glibc
            _MALLOC_TRIM = False
    if _MALLOC_TRIM:
        _MALLOC_TRIM(0)
