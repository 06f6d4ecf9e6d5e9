"""Files of a run: the time series streamed as it is produced, the recording, ``summary.json``.

While a run goes, :class:`RunWriter` appends one Arrow IPC record batch per flush to
``timeseries.parts/part-000000.arrows`` (:class:`sil.data.tables.PartWriter`) and sends the same
rows to the Rerun file sink (:class:`sil.view.recording.RrdWriter`). At the end the parts are
merged into ``timeseries.parquet`` and the recording is closed (footer) and renamed from
``recording.rrd.partial`` to ``recording.rrd``. ``summary.json`` is written last, so a
``summary.json`` on disk means the other files are complete (docs/outputs.md).
"""

from __future__ import annotations

import os
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from sil.data.recorder import Chunk
from sil.data.tables import ConcatChunks, PartWriter, dump_json, merge_parts, write_parquet
from sil.safety import rundir
from sil.safety.heap import trim_heap
from sil.scenario import Scenario
from sil.view.recording import RrdWriter, write_rrd

__all__ = ["RunWriter", "write_outputs", "send_every", "RECORDING_EVERY", "RECORDING_EVERY_MAX"]

RECORDING_EVERY = 10  # chunks of the time series per send of the recording at first, growing with the run to
RECORDING_EVERY_MAX = 40  # this: a quarter of the chunks sent so far (so a killed run's recording keeps at least
# about 80 % of the rows sent to disk). Rerun's cost and memory are per send: each send is one Rerun chunk per
# entity, and the file's footer keeps a manifest row per chunk until the close (docs/outputs.md, Memory)
MAX_QUEUED = 1  # chunks with the writer thread at most (a hand-over waits for the one before): a SIGKILL
# loses at most this chunk besides the one in the recorder (tests/test_faults.py: the data to t_p - 5 s survive)


def send_every(sent_chunks: int, first: int = RECORDING_EVERY, most: int = RECORDING_EVERY_MAX) -> int:
    """Chunks per send of the recording once ``sent_chunks`` are in it: ``first``, then a quarter
    of those sent, at most ``most``. So the sends of a long run are few (Rerun's cost is per send)
    and the chunks not yet sent are at most ``first`` or a quarter of those sent (capped)."""
    return min(max(first, most), max(first, sent_chunks // 4))


class RunWriter:
    """Streams one run into its (claimed) folder: part files and, if ``recording``, the Rerun
    recording; :meth:`close` merges the parts and closes the recording.

    Each chunk goes to its part file; the recording gets the chunks :func:`send_every` at a
    time (``recording_every``, growing with the run up to ``recording_every_max``; one send of
    their rows, flushed), and whatever is left at the last chunk or at :meth:`close`.

    The writing runs on one writer thread, in the order the chunks came (issue 22: the loop hands
    a chunk over and steps on while pyarrow and the Rerun SDK, which release the GIL, write it):
    every chunk's columns are built there (from a recorder's :class:`~sil.data.recorder.Chunk`:
    the loop thread only copies its column groups), derived there (``derive``, if given), written to its part file and, as above,
    to the recording. The recording is opened by a thread of its own (the SDK's import and
    set-up, about 0.6 s of CPU, off the start-up and overlapping the first steps); its first send
    waits for it. At most :data:`MAX_QUEUED` chunks wait; an error of either thread is raised by
    the next :meth:`write` or by :meth:`close_data`. The files are those of writing in line (the
    same calls in the same order; the recording's time stamps differ as they always do). A
    recorded soil run writes in line (its recording reads the plant's rut grid at each send).
    """

    def __init__(self, run_dir: str, scenario: Scenario, *, recording: bool, plant: Any = None,
                 recording_every: int = RECORDING_EVERY, recording_every_max: int = RECORDING_EVERY_MAX) -> None:
        self.run_dir = run_dir
        self.parts = PartWriter(os.path.join(run_dir, rundir.PARTS))
        self.recording = bool(recording)
        self.rrd: RrdWriter | None = None
        self.logger = None
        self.recording_every = max(1, int(recording_every))
        self.recording_every_max = int(recording_every_max)  # send_every keeps it >= recording_every
        self._sent_chunks = 0  # chunks in the recording
        self.row0 = 0
        self._pending: list[Mapping[str, np.ndarray]] = []  # chunks on disk, not yet in the recording
        self._sent = 0  # rows in the recording
        # CPU seconds of this writer's threads (the chunks' columns, part files and sends; the
        # recording's opening), each task's counted when it ends: on one core they share the
        # loop's wall time with the steps (tools/bench_ratios.py, per_step_logging_fraction); a writer
        # that writes in line (a recorded soil run, below) counts the loop thread's CPU of its writes,
        # which the loop's flush time holds too
        self.thread_cpu_s = 0.0
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rovertrac-writer")
        self._tasks: deque[Future] = deque()
        # a soil run's recording draws the rut grid as it is at the send: that send must not
        # overlap the steps that change the grid, so a soil run writes in line
        self._inline = recording and scenario.spec.terrain.soil.model == "bekker"
        self._opening: Future | None = None
        if self.recording:
            self._opener = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rovertrac-recording-open")
            self._opening = self._opener.submit(self._open_recording, os.path.join(run_dir, rundir.RECORDING),
                                                scenario, plant)
            self._opener.shutdown(wait=False)

    def _submit(self, fn: Callable[..., None], *args: Any) -> None:
        if self._inline:
            fn(*args)
            return
        while self._tasks and (self._tasks[0].done() or len(self._tasks) >= MAX_QUEUED):
            self._tasks.popleft().result()  # the thread's error, if it had one
        self._tasks.append(self._pool.submit(fn, *args))

    def wait(self) -> None:
        """Until everything handed over is written; the writer thread's first error is raised."""
        while self._tasks:
            self._tasks.popleft().result()

    def _open_recording(self, path: str, scenario: Scenario, plant: Any) -> None:
        # signals are not held: only the main thread is ever interrupted by one
        c0 = time.thread_time()
        try:
            self.rrd = RrdWriter(path, scenario, [None], plant=plant, hold_signals=False)
            self.logger = self.rrd.run(None)
        finally:
            self.thread_cpu_s += time.thread_time() - c0

    def _opened(self) -> None:
        """The recording is open (its opening's error raised here)."""
        if self._opening is not None:
            f, self._opening = self._opening, None
            f.result()

    def write(self, cols: Mapping[str, np.ndarray] | Chunk, *, last: bool = False,
              derive: Callable[[dict[str, np.ndarray]], None] | None = None) -> None:
        """One chunk of consecutive rows: its columns (with the derived ones, or without them and
        ``derive`` adding them in place on the writer thread) or a recorder's
        :class:`~sil.data.recorder.Chunk` (its columns built on the writer thread, then derived);
        ``last`` for the final one."""
        self.row0 += cols.n if isinstance(cols, Chunk) else len(cols["t"])
        # the recording is opened in a thread beside the first steps, which hold the GIL: waited for
        # here, at the first chunk, so that its file exists from the first flush on (a run killed
        # later leaves a recording for `rovertrac summarize` to close; left to itself the opening
        # finished only at ~20 s of simulated time on the ideal plant)
        self._opened()
        self._submit(self._write, cols, last, derive)

    def _write(self, cols: dict[str, np.ndarray] | Chunk, last: bool,
               derive: Callable[[dict[str, np.ndarray]], None] | None) -> None:
        c0 = time.thread_time()
        try:
            self._write_chunk(cols, last, derive)
        finally:
            self.thread_cpu_s += time.thread_time() - c0

    def _write_chunk(self, cols: dict[str, np.ndarray] | Chunk, last: bool,
                     derive: Callable[[dict[str, np.ndarray]], None] | None) -> None:
        if isinstance(cols, Chunk):
            cols = cols.columns()
        if derive is not None:
            derive(cols)
        self.parts.write(cols)
        if self.recording:
            self._pending.append(cols)
            if last or len(self._pending) >= self.send_every():
                self._send_pending(last=last)

    def send_every(self) -> int:
        """Chunks per send of the recording now (:func:`send_every`)."""
        return send_every(self._sent_chunks, self.recording_every, self.recording_every_max)

    def _send_pending(self, *, last: bool) -> None:
        self._opened()
        if not self._pending or self.logger is None:
            return
        cols = ConcatChunks(self._pending)  # the columns the recording reads, concatenated as it reads them
        self._sent_chunks += len(self._pending)
        self._pending = []
        self.logger.send(cols, self._sent, last=last)
        if self.rrd.soil and len(cols["t"]):  # the soil surface as it is now (every few seconds)
            self.rrd.log_soil(float(cols["t"][-1]))
        self.rrd.flush()
        self._sent += len(cols["t"])
        trim_heap()  # the SDK's encoders free what they held for this send (sil.safety.heap)

    def discard(self) -> None:
        """Close the part stream and the recording without completing them (a run stopped before
        its first step; the folder's entries are then removed by the caller)."""
        try:
            try:
                self.wait()
            finally:
                self._pool.shutdown(wait=True)
                self.parts.close()
        finally:
            try:
                self._opened()
            finally:
                if self.rrd is not None:
                    self.rrd.close(complete=False)

    def close_data(self) -> int:
        """Merge the parts into ``timeseries.parquet``; returns the rows (the recording stays open
        for :meth:`close`, which can add the run's slip events once they are known)."""
        try:
            self.wait()
        finally:
            self.parts.close()
        return merge_parts(self.run_dir)

    def close(self, events: Sequence[Mapping[str, Any]] | None = None,
              cols: Mapping[str, np.ndarray] | None = None, adaptive: Mapping[str, Any] | None = None) -> None:
        """Close the recording (with the slip ``events`` read at ``cols``, if given, and the
        wheel-motor faults of the summary's ``adaptive`` block)."""
        try:
            self.wait()
            self._opened()
        finally:
            self._pool.shutdown(wait=True)
            if self._opening is not None:  # an error above: the opening still finishes, and is closed
                self._opening.exception()
                self._opening = None
            if self.rrd is not None:
                try:
                    self._send_pending(last=True)
                    if events is not None and cols is not None:
                        self.rrd.log_events(None, cols, events)
                    if adaptive:
                        self.rrd.log_fault_events(None, adaptive)
                finally:
                    self.rrd.close()
                    trim_heap()  # the footer the SDK built for the close, freed (sil.safety.heap)


def write_outputs(out_dir: str, scenario: Scenario, cols: Mapping[str, np.ndarray], summary: Mapping[str, Any],
                  *, recording: bool, plant: Any = None) -> None:
    """Write in-memory columns as a run folder: ``timeseries.parquet``, ``recording.rrd`` (if
    ``recording``) and ``summary.json`` last (into an existing folder: a caller's own, not
    checked; runs use :func:`sil.run.loop.run`, which claims its folder)."""
    os.makedirs(out_dir, exist_ok=True)
    write_parquet(os.path.join(out_dir, rundir.TIMESERIES), cols)
    rrd = os.path.join(out_dir, rundir.RECORDING)
    if recording:
        write_rrd(rrd, scenario, [(None, cols)], plant=plant,
                  events=[(summary.get("traction") or {}).get("slip_events") or []])
    elif os.path.lexists(rrd):
        os.remove(rrd)  # never leave a recording of another run next to this summary
    dump_json(os.path.join(out_dir, rundir.SUMMARY), summary)
