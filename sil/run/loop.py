"""The SIL loop: physics at ``sim.dt_s``, the controller at ``sim.control_rate_hz`` (zero-order hold).

One control step ``i`` at time ``t_i = i / control_rate_hz``:

1. the plant's sensor API gives a :class:`rovertrac.measurement.Measurement`; the loop adds the
   scenario's white noise (seeded, :class:`SensorChannel`) and serves the sample that is
   ``sensing.delay_s`` old (rounded to whole control periods);
2. the controller maps it to wheel and steering torques and a Record of every term;
3. the torques are held for ``physics_per_control`` physics steps;
4. the plant's truth *of that hold* (``plant.hold_truth(k)`` where the plant has it: the contact
   force of the hold's first physics step, solved at the state the controller measured with the
   torque it commanded, and the mean over the hold's steps; else ``plant.truth()``) and the
   controller's Record go into the :class:`sil.data.recorder.Recorder` as row ``i`` at ``t_i`` (one
   row per control step, preallocated columns). The last row commands no hold: its truth is
   the plant's last step's (not aligned; :mod:`sil.run.metrics` leaves it out of the estimation).
   Every ``FLUSH_S`` simulated seconds the recorder's rows go to disk (an Arrow IPC part file
   and the Rerun file sink, :class:`sil.run.outputs.RunWriter`) and it starts over, so memory does
   not grow with the run's length.

Divergence (a non-finite torque, measurement or truth value, an output error above
``sim.max_error_m``, a plant whose time does not advance by the physics steps (MuJoCo resets
its data when the simulation becomes unstable), or a numerical exception in the plant or the
controller) stops the run
with status ``diverged``; Ctrl-C, SIGTERM or SIGHUP stop it with ``interrupted``
(:mod:`sil.safety.signals`). Either way every output (``timeseries.parquet``, ``recording.rrd``,
``manifest.json`` and last ``summary.json``) is written for the steps done; the metrics are
computed from the written file. A SIGKILL leaves the parts up to the last flush
(``rovertrac summarize`` completes such a folder).

Runs are deterministic: the only randomness is the sensor noise, drawn from
``numpy.random.default_rng(sim.seed)`` in a fixed order.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from rovertrac.measurement import Measurement
from sil.plants.faults import FaultSchedule
from sil.scenario import adapters
from sil.run import metrics, rig
from sil.safety import rundir, signals
from sil.data.tables import Timeseries, dump_json
from sil.safety.heap import trim_heap
from sil.run.outputs import RunWriter
from sil.data.recorder import Recorder
from sil.scenario import Scenario

__all__ = ["RunResult", "SensorChannel", "run", "run_pair_dir", "Progress"]

_NUMERICAL = (FloatingPointError, ArithmeticError, np.linalg.LinAlgError)
FLUSH_S = 2.0  # simulated seconds between flushes of a run folder's time series and recording


@dataclass(frozen=True)
class RunResult:
    status: str  # ok | diverged | interrupted
    reason: str
    summary: dict[str, Any]
    out_dir: str | None
    columns: Mapping[str, np.ndarray] = field(repr=False, default_factory=dict)
    plant: Any = field(repr=False, default=None)  # for the meshes of a later comparison recording
    signum: int | None = None  # the signal that interrupted the run (None: Ctrl-C seen as KeyboardInterrupt, or none)


class SensorChannel:
    """Noise and delay between the plant's sensor API and the controller.

    Noise: independent white Gaussian samples per quantity with the ``sensing.noise``
    standard deviations, drawn in a fixed order from one seeded generator. Delay:
    ``round(delay_s * control_rate_hz)`` control periods (a FIFO of measurements).
    """

    _FIELDS = (("base_xy", "base_xy_m", 2), ("yaw", "yaw_rad", 1), ("base_vel_xy", "base_vel_mps", 2),
               ("yaw_rate", "yaw_rate_radps", 1), ("wheel_angle", "wheel_angle_rad", 6),
               ("wheel_rate", "wheel_rate_radps", 6), ("steer_angle", "steer_angle_rad", 2),
               ("steer_rate", "steer_rate_radps", 2), ("gyro", "gyro_radps", 3), ("accel", "accel_mps2", 3),
               ("roll_pitch", "roll_pitch_rad", 2), ("suspension", "suspension_m", 6),
               ("suspension_rate", "suspension_rate_mps", 6), ("wheel_torque", "wheel_torque_Nm", 6))  # drawn in this order

    def __init__(self, scenario: Scenario) -> None:
        s = scenario.spec
        self._std = {f: float(getattr(s.sensing.noise, k)) for f, k, _ in self._FIELDS}
        self._noisy = any(v > 0 for v in self._std.values())
        self._rng = np.random.default_rng(s.sim.seed)
        self.delay_steps = int(round(s.sensing.delay_s * s.sim.control_rate_hz))
        self._fifo: deque[Measurement] = deque()

    def read(self, meas: Measurement) -> Measurement:
        """Noisy, delayed sample for the controller (the first sample fills the delay line)."""
        if self._noisy:
            changes = {}
            for f, _, n in self._FIELDS:
                sd = self._std[f]
                if sd > 0:
                    x = getattr(meas, f)
                    noise = self._rng.normal(0.0, sd, size=n)
                    changes[f] = (x + noise) if n > 1 else float(x + noise[0])
            meas = dataclasses.replace(meas, **changes)
        if self.delay_steps == 0:
            return meas
        if not self._fifo:
            self._fifo.extend([meas] * self.delay_steps)
        self._fifo.append(meas)
        return self._fifo.popleft()


class Progress:
    """A one-line progress bar on stderr, redrawn at most every 0.5 s of wall time."""

    def __init__(self, total_s: float, label: str, enabled: bool) -> None:
        self.total_s, self.label = total_s, label
        self.enabled = enabled
        self._t0 = time.perf_counter()
        self._last = -1.0
        self._tty = sys.stderr.isatty()
        self._shown_pct = -1

    def update(self, t: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.5:
            return
        self._last = now
        frac = min(1.0, t / self.total_s) if self.total_s > 0 else 1.0
        wall = now - self._t0
        rtf = t / wall if wall > 0 else 0.0
        if self._tty:
            n = int(30 * frac)
            sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}% "
                             f"t={t:7.2f}/{self.total_s:.2f} s  x{rtf:5.1f} real time")
            sys.stderr.flush()
        else:
            pct = int(10 * frac) * 10
            if pct > self._shown_pct:
                self._shown_pct = pct
                sys.stderr.write(f"{self.label}: {pct}% (t={t:.1f} s, x{rtf:.1f} real time)\n")

    def close(self) -> None:
        if self.enabled and self._tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _finite(*values: Any) -> bool:
    """True if every entry of every value (a number or an array) is finite."""
    isfinite = math.isfinite
    for a in values:
        if type(a) is np.ndarray:
            if not all(map(isfinite, a.ravel().tolist())):
                return False
        elif not (isfinite(a) if isinstance(a, (float, int)) else np.all(np.isfinite(a))):
            return False
    return True


def _core_of(controller: Any) -> dict[str, Any]:
    """How the controller steps, for the manifest: ``{"compiled": bool, "reason": str | None,
    "origin": str | None}`` (:attr:`rovertrac.controller.Controller.compiled` and ``compiled_reason``;
    a controller without them counts as not compiled; ``origin``: the extension built at install
    time or the developer fallback's first-use compile, :func:`rovertrac.ccontrol.origin`)."""
    from rovertrac import ccontrol

    compiled = bool(getattr(controller, "compiled", False))
    return {"compiled": compiled, "reason": getattr(controller, "compiled_reason", None),
            "origin": ccontrol.origin() if compiled else None}


def _twin_core_of(plant: Any) -> dict[str, Any] | None:
    """The twin's step for the manifest: ``{"compiled": bool, "origin": str | None, "reason": str | None}``
    (None for a plant that is not the MuJoCo twin)."""
    backend = getattr(plant, "backend", None)
    if backend not in ("c", "python"):
        return None
    from sil.twin import cstep

    if backend == "c":
        return {"compiled": True, "origin": cstep.origin(), "reason": None}
    return {"compiled": False, "origin": None, "reason": cstep.unavailable_reason() or "backend 'python' was chosen"}


def run(scenario: Scenario, out_dir: str | None = None, *, recording: bool | None = None,
        progress: bool = True, plant: Any = None, controller: Any = None,
        timers: dict[str, float] | None = None, label: str | None = None, visual: bool | None = None,
        force: bool = False, flush_s: float = FLUSH_S, command_line: list[str] | None = None,
        on_claimed: Callable[[], None] | None = None) -> RunResult:
    """Run one scenario (one variant) and stream its outputs into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario (:func:`sil.scenario.load_scenario`).
    out_dir : str or None
        Run folder for ``manifest.json``, ``timeseries.parquet``, ``recording.rrd`` and
        ``summary.json`` (docs/outputs.md); checked and locked before anything is built
        (:func:`sil.safety.rundir.claim`: :class:`sil.safety.rundir.RunFolderError` if it is a file, not
        writable, held by another process, or holds an earlier run and ``force`` is false).
        ``None`` writes nothing and keeps every step in memory (the summary and columns are
        still returned).
    recording : bool or None
        Write ``recording.rrd``; ``None`` takes ``output.recording`` of the scenario.
    plant, controller : optional
        Objects satisfying the plant and controller contracts (docs/architecture.md). By
        default they are built from the scenario by :mod:`sil.scenario.adapters`.
    visual : bool or None
        Store the plant's ``visual_poses()`` (twin) every control step for the 3D scene;
        ``None`` = when recording.
    force : bool
        Replace an earlier run in ``out_dir`` (its files are removed first).
    flush_s : float
        Simulated time [s] between flushes of the time series (a part file) and the recording
        to disk; a SIGKILL loses at most this much.
    command_line : list of str or None
        For the manifest (default ``sys.argv``).
    on_claimed : callable or None
        Called once the folder is claimed, before anything is built (the CLI's notes: a process
        refused the folder says one line only).
    timers : dict or None
        If given, filled with the wall time [s] spent in ``physics`` (plant steps and sensor
        reads), ``truth`` (the plant's truth readout), ``controller``, ``logging`` (buffer
        appends and the chunk flushes on the loop's thread), ``flush`` (the chunk flushes alone), ``writing`` (the final
        files and the metrics) and ``wall`` (the loop), plus step counts (for ``tools/bench_sil.py``); ``writer_cpu``
        [s of CPU]: the run folder writer's threads during the loop (the chunks' columns, part files and recording
        sends, the recording's opening; tasks that ended by the last step), which on one core take their time from
        the loop's other parts.

    Returns
    -------
    RunResult
        Status (``ok``, ``diverged``, ``interrupted``), reason, the summary dict and the columns
        (for a run folder: read from its ``timeseries.parquet`` when asked for).
    """
    with signals.held(raise_after=False) as claiming:  # a claim is made whole, or not at all
        folder = rundir.claim(out_dir, force=force) if out_dir is not None else None
    try:
        if claiming.signum is not None:
            raise signals.Interrupted(claiming.signum)
        if on_claimed is not None:
            on_claimed()
        with signals.installed():
            if scenario.spec.rig is not None:  # the single-wheel rig instead of the rover
                status, summary, cols = rig.run_rig(scenario, folder, command_line=command_line)
                return RunResult(status=status, reason=summary["reason"], summary=summary,
                                 out_dir=None if folder is None else folder.path, columns=cols)
            return _run(scenario, folder, recording=recording, progress=progress, plant=plant, controller=controller,
                        timers=timers, label=label, visual=visual, flush_s=flush_s, command_line=command_line)
    finally:
        if folder is not None:  # a folder this call created and never wrote to (refused setting) goes again
            folder.release(remove_if_unused=True)


@dataclass
class _Setup:
    """What a run is built from before its first step (:func:`_build`)."""
    scenario: Scenario
    folder: rundir.RunFolder | None
    trajectory: Any
    controller: Any
    plant: Any
    record_on: bool
    channel: SensorChannel
    recorder: Recorder
    chunk: int  # rows per flush of a run folder's time series
    bar: Progress
    fault_step: int | None
    wheel_faults: FaultSchedule | None  # disturbances.faults (None without faults)
    visual_fn: Callable[[], Any] | None
    writer: RunWriter | None = None
    mj_log: Any = field(default_factory=contextlib.nullcontext)
    manifest: dict[str, Any] | None = None


@dataclass
class _Steps:
    """What the step loop did (:func:`_step_until_end`): how it ended and where its time went."""
    status: str = "ok"
    reason: str = ""
    step: int = 0
    signum: int | None = None
    pending: BaseException | None = None  # a bug or an unexpected plant failure, re-raised once the files are written
    wall: float = 0.0
    physics: float = 0.0
    truth: float = 0.0
    controller: float = 0.0
    log: float = 0.0
    flush: float = 0.0
    writer_cpu: float = 0.0  # CPU of the writer's threads in tasks ended by the last step (RunWriter.thread_cpu_s)


def _build(scenario: Scenario, folder: rundir.RunFolder | None, *, recording: bool | None, progress: bool,
           plant: Any, controller: Any, label: str | None, visual: bool | None, flush_s: float,
           command_line: list[str] | None) -> _Setup:
    """The plant, the controller, the sensor channel, the recorder and, for a run folder, its
    manifest and streamed writers."""
    spec = scenario.spec
    sim = spec.sim
    trajectory = None
    if controller is None:
        trajectory = adapters.build_trajectory(spec, scenario.params)
        controller = adapters.build_controller(scenario, trajectory)
    if plant is None:
        plant = adapters.build_plant(scenario)
    record_on = spec.output.recording if recording is None else recording
    channel = SensorChannel(scenario)
    chunk = max(1, int(round(flush_s * sim.control_rate_hz)))
    n_rows = sim.control_steps + 1
    # a run folder's recorder holds a chunk and one row more: the chunk full at the last step but
    # one waits for the last row (the final chunk chunk + 1 rows, not a part file and a recording
    # send of one row at the close; _step_until_end)
    recorder = Recorder(n_rows if folder is None else min(n_rows, chunk + 1), scenario)
    name = label or (f"{scenario.name}:{scenario.variant}" if scenario.variant else scenario.name)
    want_visual = record_on if visual is None else visual
    visual_fn = getattr(plant, "visual_poses", None)
    s = _Setup(scenario=scenario, folder=folder, trajectory=trajectory, controller=controller, plant=plant,
               record_on=record_on, channel=channel, recorder=recorder, chunk=chunk,
               bar=Progress(sim.duration_s, name, enabled=progress and sim.duration_s >= 5.0),
               fault_step=(int(round(sim.inject_nan_at_s * sim.control_rate_hz))
                           if sim.inject_nan_at_s is not None else None),
               wheel_faults=FaultSchedule.from_spec(spec.disturbances.faults),
               visual_fn=visual_fn if callable(visual_fn) and want_visual else None)
    if folder is not None:
        s.manifest = rundir.manifest(scenario, kind="run", command_line=command_line,
                                     extra={"recording": bool(record_on), "flush_s": float(flush_s),
                                            "force_filter": adapters.force_filter_description(plant),
                                            "sensor_delay_steps": channel.delay_steps,
                                            "controller_core": _core_of(controller),
                                            "twin_core": _twin_core_of(plant)})
        dump_json(folder.file(rundir.MANIFEST), s.manifest)
        s.writer = RunWriter(folder.path, scenario, recording=record_on, plant=plant)
        s.mj_log = rundir.mujoco_log_into(folder.path)
    return s


def _step_until_end(s: _Setup) -> _Steps:
    """The control steps (the module docstring), until the last one, a divergence or a signal."""
    sim = s.scenario.spec.sim
    n_ctrl, k_phys = sim.control_steps, sim.physics_per_control
    plant, controller, channel, recorder, writer = s.plant, s.controller, s.channel, s.recorder, s.writer
    visual_fn, fault_step, bar, wheel_faults, chunk_rows = s.visual_fn, s.fault_step, s.bar, s.wheel_faults, s.chunk
    t_phys = t_ctrl = t_log = t_truth = t_flush = 0.0
    perf = time.perf_counter
    r = _Steps()
    wall0 = perf()
    i = 0
    with s.mj_log:
        try:
            plant.reset(adapters.initial_qhat(s.scenario, s.trajectory))
            meas = channel.read(plant.sensors())
            state = controller.initial_state(meas)
            hold_fn = getattr(plant, "hold_truth", None)
            step_hold = getattr(plant, "step_hold", None)
            for i in range(n_ctrl + 1):
                c0 = perf()
                state, out = controller.step(state, meas)
                tau_w = np.asarray(out.tau_wheels, dtype=float)
                tau_s = np.asarray(out.tau_steer, dtype=float)
                if fault_step is not None and i >= fault_step:
                    tau_w = np.full(6, np.nan)
                c1 = perf()
                t_row, t_before = plant.t, plant.t
                vis = visual_fn() if visual_fn is not None else None  # the pose at t_i, before the hold
                finite_cmd = _finite(tau_w, tau_s)
                held = i < n_ctrl and finite_cmd
                if held:  # the hold first: the row's truth is that of the interval its torque drives
                    tau_d = tau_w if wheel_faults is None else wheel_faults.delivered(plant, t_row, tau_w)
                    if step_hold is not None:
                        step_hold(tau_d, tau_s, k_phys)  # the twin: the whole hold in one call (same steps)
                    else:
                        for _ in range(k_phys):
                            plant.step(tau_d, tau_s)
                    raw = plant.sensors()
                p1 = perf()
                truth = hold_fn(k_phys) if (held and callable(hold_fn)) else plant.truth()
                c2 = perf()
                recorder.append(meas, out, truth, tau_w, tau_s, t=t_row)
                if vis is not None:
                    recorder.append_visual(*vis)
                c3 = perf()
                t_ctrl += c1 - c0
                t_phys += p1 - c1
                t_truth += c2 - p1
                t_log += c3 - c2
                bad = recorder.check_last(sim.max_error_m)
                if bad:
                    r.status, r.reason = "diverged", f"t={meas.t:.4f} s: {bad}"
                    break
                if not finite_cmd:
                    r.status, r.reason = "diverged", f"t={meas.t:.4f} s: non-finite torque command"
                    break
                if i == n_ctrl:
                    break
                if writer is not None and recorder.n >= chunk_rows and i != n_ctrl - 1:  # a few simulated seconds: to disk,
                    # start a new chunk (a chunk full at the last step but one takes the last row too)
                    f0 = perf()
                    with signals.held():  # a signal waits until the chunk is whole on disk
                        chunk = recorder.take()  # the rows copied: the recorder starts over before the hand-over
                        recorder.clear()
                        try:
                            writer.write(chunk, derive=recorder.add_derived)  # its columns built on the writer thread
                        except BaseException:  # the writer's error: the rows stay the recorder's (written at the close)
                            recorder.restore(chunk)
                            raise
                    t_flush += perf() - f0
                if not plant.t > t_before + 0.5 * k_phys * sim.dt_s:  # MuJoCo resets itself when unstable
                    r.status, r.reason = "diverged", (f"t={t_before:.4f} s: the plant's time went from {t_before:.4f} s "
                                                      f"to {plant.t:.4f} s (it reset itself: simulation unstable)")
                    break
                meas = channel.read(raw)
                if not _finite(meas.base_xy, meas.yaw, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle):
                    r.status, r.reason = "diverged", f"t={meas.t:.4f} s: non-finite measurement"
                    break
                bar.update(meas.t)
        except KeyboardInterrupt as e:
            r.signum = getattr(e, "signum", None)
            r.status, r.reason = "interrupted", f"interrupted by {signals.name(r.signum)} at step {i}"
        except _NUMERICAL as e:
            r.status, r.reason = "diverged", f"step {i}: {type(e).__name__}: {' '.join(str(e).split())}"
        except Exception as e:  # a bug or an unexpected plant failure: still write what we have, then re-raise
            r.status, r.reason = "diverged", f"step {i}: {type(e).__name__}: {' '.join(str(e).split())}"
            r.pending = e
        finally:
            bar.close()
    r.wall = perf() - wall0
    r.writer_cpu = writer.thread_cpu_s if writer is not None else 0.0
    r.step = i
    r.physics, r.truth, r.controller, r.log, r.flush = t_phys, t_truth, t_ctrl, t_log, t_flush
    return r


def _close_outputs(s: _Setup, r: _Steps) -> tuple[dict[str, Any], Mapping[str, np.ndarray]]:
    """The last chunk and the file merge, the metrics, the recording's close, the manifest and
    ``summary.json`` last; a signal now is noted (``r.status`` becomes ``interrupted`` if it was ``ok``)."""
    writer, folder, recorder = s.writer, s.folder, s.recorder
    if writer is None:
        cols: Mapping[str, np.ndarray] = recorder.columns()
    else:
        writer.write(recorder.take(), last=True, derive=recorder.add_derived)
        try:
            writer.close_data()
            cols = Timeseries(folder.path)
        except BaseException:
            writer.close()
            raise
    summary: dict[str, Any] | None = None
    try:
        summary = metrics.summarize(s.scenario, cols, status=r.status, reason=r.reason, wall_s=r.wall,
                                    plant=s.plant, delay_steps=s.channel.delay_steps,
                                    fault_events=None if s.wheel_faults is None else s.wheel_faults.events())
    finally:  # the recording is closed in any case; with the slip events once they are known
        trim_heap()  # what the metrics' row-group reads freed (sil.safety.heap)
        if writer is not None:
            writer.close(events=((summary or {}).get("traction") or {}).get("slip_events") or [], cols=cols,
                         adaptive=(summary or {}).get("adaptive"))
    sig = signals.pending()
    if sig is not None and r.status == "ok":
        r.status = summary["status"] = "interrupted"
        r.reason = summary["reason"] = (f"{signals.name(sig)} while the outputs were written "
                                        "(the simulation had ended; the files are complete)")
    soil = getattr(s.plant, "soil", None)
    if folder is not None and soil is not None:  # the final rut grid (docs/outputs.md, soil_grid.npz)
        soil.save(folder.file(rundir.SOIL_GRID))
    if folder is not None:
        s.manifest.update(status=r.status, ended_utc=rundir.now_utc(), rows=writer.row0)
        dump_json(folder.file(rundir.MANIFEST), s.manifest)
        dump_json(folder.file(rundir.SUMMARY), summary)  # last: its presence means the rest is complete
    return summary, cols


def _timers(s: _Setup, r: _Steps, t_write: float) -> dict[str, float]:
    """The ``timers`` of :func:`run` (wall seconds per part, step counts)."""
    rows = float(s.writer.row0 if s.writer is not None else s.recorder.n)
    return dict(physics=r.physics, truth=r.truth, controller=r.controller, logging=r.log + r.flush, flush=r.flush,
                writer_cpu=r.writer_cpu, writing=t_write, wall=r.wall, control_steps=rows,
                physics_steps=float(max(rows - 1, 0) * s.scenario.spec.sim.physics_per_control))


def _run(scenario: Scenario, folder: rundir.RunFolder | None, *, recording: bool | None, progress: bool,
         plant: Any, controller: Any, timers: dict[str, float] | None, label: str | None, visual: bool | None,
         flush_s: float, command_line: list[str] | None) -> RunResult:
    # start-up (build, manifest, writers) is not cut by a signal: one that arrives here ends the
    # run before its first step, and the folder is left as it was (nothing of this run in it)
    s: _Setup | None = None
    with signals.held(raise_after=False) as startup:
        s = _build(scenario, folder, recording=recording, progress=progress, plant=plant, controller=controller,
                   label=label, visual=visual, flush_s=flush_s, command_line=command_line)
    if startup.signum is not None:
        if s.writer is not None:
            s.writer.discard()
        if folder is not None:
            folder.discard_entries()
        raise signals.Interrupted(startup.signum)
    r = _step_until_end(s)
    l0 = time.perf_counter()
    # the final writes and the metrics: a signal now is noted, the files are completed, the run is marked
    with signals.held(raise_after=False) as late:
        summary, cols = _close_outputs(s, r)
    if r.signum is None and r.status == "interrupted":
        r.signum = late.signum
    if timers is not None:
        timers.update(_timers(s, r, time.perf_counter() - l0))
    if r.pending is not None:
        raise r.pending
    return RunResult(status=r.status, reason=r.reason, summary=summary,
                     out_dir=None if folder is None else folder.path, columns=cols, plant=s.plant, signum=r.signum)


def run_pair_dir(base: str, variant: str | None) -> str:
    """Sub-folder of a comparison for one variant (``base/<variant>`` or ``base/base``); the
    variant name must be one safe path component (:func:`sil.safety.rundir.inside`)."""
    return rundir.inside(base, variant or "base", "variant name")
