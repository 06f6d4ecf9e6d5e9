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
import threading
from typing import Any, Mapping, Sequence

import numpy as np

from sil.data.tables import PartWriter, _concat_chunks, dump_json, merge_parts, write_parquet
from sil.safety import rundir
from sil.scenario import Scenario
from sil.view.recording import RrdWriter, write_rrd

__all__ = ["RunWriter", "write_outputs", "RECORDING_EVERY"]

RECORDING_EVERY = 10  # chunks of the time series per send of the recording (Rerun's cost and memory are per send)


class RunWriter:
    """Streams one run into its (claimed) folder: part files and, if ``recording``, the Rerun
    recording; :meth:`close` merges the parts and closes the recording.

    Each chunk goes to its part file at once; the recording gets the chunks ``recording_every``
    at a time (one send of their rows, flushed), and whatever is left at the last chunk or at
    :meth:`close`.
    """

    def __init__(self, run_dir: str, scenario: Scenario, *, recording: bool, plant: Any = None,
                 recording_every: int = RECORDING_EVERY) -> None:
        self.run_dir = run_dir
        self.parts = PartWriter(os.path.join(run_dir, rundir.PARTS))
        self.recording = bool(recording)
        self.rrd: RrdWriter | None = None
        self.logger = None
        # the recording is opened in a thread (the Rerun SDK's import and the stream's set-up, about
        # 0.6 s of CPU, are not paid before the first physics step, and overlap the steps, whose C
        # calls release the GIL: issue 22); its first send waits for it, so the recording's content
        # and order are those of an opening in line
        self._opened: list[BaseException] = []
        self._opening: threading.Thread | None = None
        if self.recording:
            self._opening = threading.Thread(target=self._open_in_thread, name="rovertrac-recording-open",
                                             args=(os.path.join(run_dir, rundir.RECORDING), scenario, plant), daemon=True)
            self._opening.start()
        self.recording_every = max(1, int(recording_every))
        self.row0 = 0
        self._pending: list[Mapping[str, np.ndarray]] = []  # chunks on disk, not yet in the recording
        self._sent = 0  # rows in the recording

    def write(self, cols: Mapping[str, np.ndarray], *, last: bool = False) -> None:
        """One chunk of consecutive rows (with the derived columns); ``last`` for the final one."""
        self.parts.write(cols)
        self.row0 += len(cols["t"])
        if self.recording:
            self._pending.append(cols)
            if last or len(self._pending) >= self.recording_every:
                self._send_pending(last=last)

    def _open_in_thread(self, path: str, scenario: Scenario, plant: Any) -> None:
        try:
            self.rrd = RrdWriter(path, scenario, [None], plant=plant, hold_signals=False)
            self.logger = self.rrd.run(None)
        except BaseException as e:  # re-raised in the caller's thread by _open_recording
            self._opened.append(e)

    def _open_recording(self) -> RrdWriter:
        """The recording, once its opening thread has finished (its error raised here)."""
        if self._opening is not None:
            self._opening.join()
            self._opening = None
            if self._opened:
                raise self._opened[0]
        return self.rrd

    def _send_pending(self, *, last: bool) -> None:
        if not self._pending:
            return
        self._open_recording()
        cols = _concat_chunks(self._pending)
        self._pending = []
        self.logger.send(cols, self._sent, last=last)
        if self.rrd.soil and len(cols["t"]):  # the soil surface as it is now (every few seconds)
            self.rrd.log_soil(float(cols["t"][-1]))
        self.rrd.flush()
        self._sent += len(cols["t"])

    def discard(self) -> None:
        """Close the part stream and the recording without completing them (a run stopped before
        its first step; the folder's entries are then removed by the caller)."""
        try:
            self.parts.close()
        finally:
            if self._opening is not None:
                self._opening.join()
                self._opening = None
            if self.rrd is not None:
                self.rrd.close(complete=False)

    def close_data(self) -> int:
        """Merge the parts into ``timeseries.parquet``; returns the rows (the recording stays open
        for :meth:`close`, which can add the run's slip events once they are known)."""
        self.parts.close()
        return merge_parts(self.run_dir)

    def close(self, events: Sequence[Mapping[str, Any]] | None = None,
              cols: Mapping[str, np.ndarray] | None = None, adaptive: Mapping[str, Any] | None = None) -> None:
        """Close the recording (with the slip ``events`` read at ``cols``, if given, and the
        wheel-motor faults of the summary's ``adaptive`` block)."""
        if self.recording:
            try:
                self._open_recording()
                self._send_pending(last=True)
                if events is not None and cols is not None:
                    self.rrd.log_events(None, cols, events)
                if adaptive:
                    self.rrd.log_fault_events(None, adaptive)
            finally:
                if self.rrd is not None:
                    self.rrd.close()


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
