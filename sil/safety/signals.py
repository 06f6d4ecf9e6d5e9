"""SIGINT, SIGTERM and SIGHUP end a run the way Ctrl-C does.

:func:`installed` makes each of the three signals raise :class:`Interrupted` (a
``KeyboardInterrupt`` that remembers the signal) in the main thread, so the loop stops, writes
every file for the steps done and marks the run ``interrupted``. Inside :func:`held` a signal is
only noted, and raised when the block ends: a chunk flush or the final writes are never cut in
half. A signal that arrives while a module is being imported is raised right after the import
(:func:`_retry`, SIGALRM 20 ms later): an exception inside a C extension's initialisation would
otherwise surface as an ``ImportError`` with a traceback. The exit code of an interrupted command is 130 for SIGINT and 128 + the signal number
otherwise (SIGTERM 143, SIGHUP 129); docs/outputs.md.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any, Iterator

__all__ = ["Interrupted", "installed", "install", "held", "pending", "exit_code", "name", "SIGNALS"]

SIGNALS: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_state = {"hold": 0, "pending": None}  # nesting depth of held(), first signal noted while held


class Interrupted(KeyboardInterrupt):
    """A run stopped by ``signum`` (SIGINT, SIGTERM or SIGHUP)."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {name(signum)}")


def name(signum: int | None) -> str:
    if signum is None:
        return "SIGINT"
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_code(signum: int | None) -> int:
    """130 for SIGINT (or an interrupt of unknown origin), 128 + signum otherwise."""
    return 128 + (signal.SIGINT if signum is None else int(signum))


_RETRY_S = 0.02  # [s] until a signal that arrived during an import is raised


def _importing(frame: Any) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: Any) -> None:
    if _state["hold"]:
        if _state["pending"] is None:
            _state["pending"] = signum
        return
    if _importing(frame):  # raise it once the import is done (_retry), not inside it
        _state.setdefault("deferred", signum)
        signal.signal(signal.SIGALRM, _retry)
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    raise Interrupted(signum)


def _retry(alarm: int, frame: Any) -> None:
    signum = _state.pop("deferred", None)
    if signum is not None:
        _handler(signum, frame)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Within the block the three signals raise :class:`Interrupted` (main thread only; elsewhere a no-op).
    The previous handlers come back at the end."""
    if not _main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def install() -> None:
    """Install the handlers for the rest of the process (the command line does this first thing)."""
    if _main_thread():
        for s in SIGNALS:
            signal.signal(s, _handler)


def pending() -> int | None:
    """The first signal noted so far inside :func:`held` (None if none)."""
    return _state["pending"]


class _Held:
    signum: int | None = None


@contextlib.contextmanager
def held(raise_after: bool = True) -> Iterator[_Held]:
    """Note the signals that arrive within the block instead of raising them. At the end the
    first one noted is in ``.signum`` of the yielded object and, if ``raise_after``, raised as
    :class:`Interrupted`. Only our own handler honours the hold (it is installed by
    :func:`installed` / :func:`install`)."""
    box = _Held()
    outer = _state["hold"] > 0
    _state["hold"] += 1
    try:
        yield box
    finally:
        _state["hold"] -= 1
        if not outer:
            box.signum, _state["pending"] = _state["pending"], None
    if box.signum is not None and raise_after and not outer:
        raise Interrupted(box.signum)
