"""A ``spawn`` process pool in which every worker has a pipe of its own.

The campaign engine (``sil.campaign.sweep``) and ``rovertrac compare`` run scenarios on it. A worker that
dies (SIGKILL, out of memory, a crash in native code) loses only the task it was running: the
parent sees the end of that worker's pipe or its process sentinel, reports the task as
:class:`WorkerDied` and starts a fresh worker for the next task. Nothing is shared between the
workers, so there is no lock a dying worker can leave held.

Why not ``concurrent.futures.ProcessPoolExecutor``: its workers share one call queue and one
result queue behind process-shared locks and a feeder thread. A worker killed at the wrong
moment can leave the executor, or its ``shutdown``, waiting forever (CPython issues gh-94777 and
gh-125451; a sweep whose worker was SIGKILLed never ended on Python 3.11.7 in CI).

Usage::

    with WorkerPool(2, initializer=ignore_sigint) as pool:
        pool.submit(fn, arg, tag="a")
        for tag, ok, value in pool.wait(0.5):
            ...  # ok: value is fn's result; else the exception (WorkerDied if the worker died)
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import time
from typing import Any, Callable, Iterable, Sequence

__all__ = ["WorkerPool", "WorkerDied"]


class WorkerDied(RuntimeError):
    """The worker running a task ended before it sent the task's result."""

    def __init__(self, exitcode: int | None) -> None:
        how = "still running" if exitcode is None else (
            f"killed by signal {-exitcode}" if exitcode < 0 else f"exit code {exitcode}")
        super().__init__(f"the worker process died ({how})")
        self.exitcode = exitcode


def _main(conn: Any, initializer: Callable[[], None] | None) -> None:
    """A worker: receive ``(fn, arg)``, send back ``(True, fn(arg))`` or ``(False, exception)``;
    ``None`` or the end of the pipe ends it."""
    if initializer is not None:
        initializer()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        fn, arg = msg
        try:
            out: tuple[bool, Any] = (True, fn(arg))
        except BaseException as e:  # noqa: BLE001 - the parent decides; KeyboardInterrupt included
            out = (False, e)
        try:
            conn.send(out)
        except (EOFError, OSError):  # the parent is gone
            return
        except Exception as e:  # noqa: BLE001 - an unpicklable result or exception
            conn.send((False, RuntimeError(f"{type(e).__name__} while sending the result: {e}")))


class _Worker:
    __slots__ = ("proc", "conn", "tag")

    def __init__(self, proc: Any, conn: Any) -> None:
        self.proc, self.conn, self.tag = proc, conn, None


class WorkerPool:
    """At most ``workers`` ``spawn`` processes, started when a task needs one; see the module
    docstring. Not thread-safe: one thread submits and waits."""

    def __init__(self, workers: int, *, initializer: Callable[[], None] | None = None) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self._ctx = mp.get_context("spawn")  # no inherited MuJoCo or thread state; works everywhere
        self._n = workers
        self._init = initializer
        self._idle: list[_Worker] = []
        self._busy: list[_Worker] = []

    # -- state --
    @property
    def busy(self) -> int:
        """Tasks in flight."""
        return len(self._busy)

    @property
    def free(self) -> int:
        """Tasks that can be submitted now."""
        return self._n - len(self._busy)

    def pids(self) -> list[int]:
        """The pids of the workers running a task."""
        return [w.proc.pid for w in self._busy]

    # -- work --
    def _start(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_main, args=(child, self._init), daemon=True, name="rovertrac-worker")
        proc.start()
        child.close()  # only the worker holds its end: its death is an end of file here
        return _Worker(proc, parent)

    def start(self) -> None:
        """Start every worker now (each runs its initializer while the caller goes on), not when
        a task first needs one."""
        while len(self._idle) + len(self._busy) < self._n:
            self._idle.append(self._start())

    def submit(self, fn: Callable[[Any], Any], arg: Any, tag: Any = None) -> None:
        """Run ``fn(arg)`` on a free worker (``fn`` importable by name, ``arg`` picklable)."""
        if not self.free:
            raise RuntimeError("no free worker: wait for a result first")
        while True:
            w = self._idle.pop() if self._idle else self._start()
            try:
                w.conn.send((fn, arg))
                break
            except (BrokenPipeError, EOFError, ConnectionResetError):  # an idle worker that died: replace it
                self._discard(w)
        w.tag = tag
        self._busy.append(w)

    def wait(self, timeout: float | None) -> list[tuple[Any, bool, Any]]:
        """The tasks that ended within ``timeout`` seconds (none if nothing did), as
        ``(tag, ok, value)``: ``ok`` and fn's result, or not ``ok`` and the exception it raised
        (``WorkerDied`` if its worker died: that worker is replaced by the next ``submit``)."""
        if not self._busy:
            return []
        handles = [w.conn for w in self._busy] + [w.proc.sentinel for w in self._busy]
        ready = set(mp.connection.wait(handles, timeout))
        out = []
        for w in list(self._busy):
            if w.conn not in ready and w.proc.sentinel not in ready:
                continue
            self._busy.remove(w)
            try:
                if not w.conn.poll():  # the sentinel fired and nothing was sent
                    raise EOFError
                ok, value = w.conn.recv()
            except (EOFError, OSError):  # died before or while sending its result
                w.proc.join(5.0)
                out.append((w.tag, False, WorkerDied(w.proc.exitcode)))
                self._discard(w)
                continue
            out.append((w.tag, ok, value))
            w.tag = None
            self._idle.append(w)
        return out

    def run_all(self, fn: Callable[[Any], Any], args: Sequence[Any]) -> list[tuple[bool, Any]]:
        """``fn(a)`` for every ``a`` of ``args`` on the pool, as ``(ok, result or exception)`` in
        ``args``' order (a task whose worker died: ``(False, WorkerDied)``; nothing is raised)."""
        results: dict[int, tuple[bool, Any]] = {}
        pending = list(enumerate(args))
        while pending or self._busy:
            while pending and self.free:
                i, a = pending.pop(0)
                self.submit(fn, a, tag=i)
            for i, ok, value in self.wait(None):
                results[i] = (ok, value)
        return [results[i] for i in range(len(args))]

    def map(self, fn: Callable[[Any], Any], args: Sequence[Any]) -> list[Any]:
        """``[fn(a) for a in args]`` on the pool; the first failure in ``args``' order is raised."""
        out = self.run_all(fn, args)
        for ok, value in out:
            if not ok:
                raise value
        return [value for _, value in out]

    def interrupt(self) -> None:
        """SIGINT to every worker running a task (idle workers ignore it if their initializer says so)."""
        for w in self._busy:
            try:
                os.kill(w.proc.pid, signal.SIGINT)
            except OSError:
                pass

    def drain(self, timeout: float) -> Iterable[tuple[Any, bool, Any]]:
        """The results of the tasks in flight that end within ``timeout`` seconds in all."""
        end = time.monotonic() + timeout
        while self._busy and (left := end - time.monotonic()) > 0:
            yield from self.wait(left)

    # -- end --
    def _discard(self, w: _Worker) -> None:
        if w.proc.is_alive():
            w.proc.kill()
        w.proc.join(5.0)
        w.conn.close()

    def close(self, grace_s: float = 0.0, kill: bool = False) -> None:
        """Stop the idle workers; give the busy ones ``grace_s`` seconds to finish (their results
        are dropped), then kill what is left. ``kill``: kill every worker at once (a pool that is
        abandoned, e.g. its campaign refused, need not wait for workers still starting)."""
        if kill:
            for w in self._idle + self._busy:
                self._discard(w)
            self._idle, self._busy = [], []
            return
        if grace_s > 0:
            for _ in self.drain(grace_s):
                pass
        for w in self._idle:
            try:
                w.conn.send(None)
            except OSError:
                pass
        end = time.monotonic() + 5.0
        for w in self._idle:
            w.proc.join(max(0.0, end - time.monotonic()))
        for w in self._idle + self._busy:
            self._discard(w)
        self._idle, self._busy = [], []

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        # Ctrl-C: the workers got it too (same process group) and are writing their "interrupted"
        # files; give them the time the loop needs for that
        self.close(grace_s=30.0 if exc_type is KeyboardInterrupt else 0.0)
