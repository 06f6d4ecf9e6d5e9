"""Task functions for tests/test_workers.py (importable by name in a spawned worker)."""

from __future__ import annotations

import os
import tempfile
import time


def square(x: int) -> int:
    return x * x


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"bad {x}")
    return x


def getpid(_: object) -> int:
    return os.getpid()


def sleep_then(arg: tuple[float, object]) -> object:
    time.sleep(arg[0])
    return arg[1]


def marker(pid: int) -> str:
    return os.path.join(tempfile.gettempdir(), f"rovertrac-pool-test-{pid}.sending")


class _SlowBytes:
    """Pickles to 64 MB, leaving a marker file when pickling starts: the pipe then holds part of it."""

    def __reduce__(self):
        with open(marker(os.getpid()), "w"):
            pass
        return (bytes, (bytes(64 << 20),))  # the 64 MB go into the pickle


def big_result_slowly(arg: tuple[float, object]) -> object:
    return _SlowBytes()


def loaded_modules(names: list[str]) -> list[bool]:
    """Which of ``names`` the worker had imported before this task."""
    import sys

    return [n in sys.modules for n in names]
