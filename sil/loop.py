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
   controller's Record go into the :class:`sil.recorder.Recorder` as row ``i`` at ``t_i`` (one
   row per control step, preallocated columns). The last row commands no hold: its truth is
   the plant's last step's (not aligned; :mod:`sil.metrics` leaves it out of the estimation).

Divergence (a non-finite torque, measurement or truth value, an output error above
``sim.max_error_m``, a plant whose time does not advance by the physics steps (MuJoCo resets
its data when the simulation becomes unstable), or a numerical exception in the plant or the
controller) stops the run
with status ``diverged``; Ctrl-C stops it with ``interrupted``. Either way every output
(``summary.json``, ``timeseries.parquet``, ``recording.rrd``) is written for the steps done.

Runs are deterministic: the only randomness is the sensor noise, drawn from
``numpy.random.default_rng(sim.seed)`` in a fixed order.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rovertrac.measurement import Measurement
from sil import adapters, metrics
from sil.outputs import write_outputs
from sil.recorder import Recorder
from sil.scenario import Scenario

__all__ = ["RunResult", "SensorChannel", "run", "run_pair_dir", "Progress"]

_NUMERICAL = (FloatingPointError, ArithmeticError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class RunResult:
    status: str  # ok | diverged | interrupted
    reason: str
    summary: dict[str, Any]
    out_dir: str | None
    columns: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    plant: Any = field(repr=False, default=None)  # for the meshes of a later comparison recording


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
               ("roll_pitch", "roll_pitch_rad", 2))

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


def _finite(*arrays: Any) -> bool:
    for a in arrays:
        if not np.all(np.isfinite(a)):
            return False
    return True


def run(scenario: Scenario, out_dir: str | None = None, *, recording: bool | None = None,
        progress: bool = True, plant: Any = None, controller: Any = None,
        timers: dict[str, float] | None = None, label: str | None = None, visual: bool | None = None) -> RunResult:
    """Run one scenario (one variant) and write its outputs to ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario (:func:`sil.scenario.load_scenario`).
    out_dir : str or None
        Folder for ``summary.json``, ``timeseries.parquet`` and ``recording.rrd``; ``None``
        writes nothing (the summary is still returned).
    recording : bool or None
        Write ``recording.rrd``; ``None`` takes ``output.recording`` of the scenario.
    plant, controller : optional
        Objects satisfying the plant and controller contracts (docs/architecture.md). By
        default they are built from the scenario by :mod:`sil.adapters`.
    visual : bool or None
        Store the plant's ``visual_poses()`` (twin) every control step for the 3D scene;
        ``None`` = when recording.
    timers : dict or None
        If given, filled with the wall time [s] spent in ``physics`` (plant steps and sensor
        reads), ``truth`` (the plant's truth readout), ``controller``, ``logging`` (buffer
        appends), ``writing`` (the output files) and ``wall`` (the loop), plus step counts
        (for ``tools/bench_sil.py``).

    Returns
    -------
    RunResult
        Status (``ok``, ``diverged``, ``interrupted``), reason, the summary dict and the columns.
    """
    spec = scenario.spec
    sim = spec.sim
    trajectory = None
    if controller is None:
        trajectory = adapters.build_trajectory(spec, scenario.params)
        controller = adapters.build_controller(scenario, trajectory)
    if plant is None:
        plant = adapters.build_plant(scenario)
    record_on = spec.output.recording if recording is None else recording
    n_ctrl = sim.control_steps
    k_phys = sim.physics_per_control
    channel = SensorChannel(scenario)
    recorder = Recorder(n_ctrl + 1, scenario)
    name = label or (f"{scenario.name}:{scenario.variant}" if scenario.variant else scenario.name)
    bar = Progress(sim.duration_s, name, enabled=progress and sim.duration_s >= 5.0)
    fault_step = (int(round(sim.inject_nan_at_s * sim.control_rate_hz))
                  if sim.inject_nan_at_s is not None else None)
    t_phys = t_ctrl = t_log = t_truth = 0.0
    perf = time.perf_counter
    status, reason = "ok", ""
    want_visual = record_on if visual is None else visual
    visual_fn = getattr(plant, "visual_poses", None)
    visual_fn = visual_fn if callable(visual_fn) and want_visual else None
    wall0 = perf()
    i = 0
    pending: BaseException | None = None
    try:
        plant.reset(adapters.initial_qhat(scenario, trajectory))
        meas = channel.read(plant.sensors())
        state = controller.initial_state(meas)
        hold_fn = getattr(plant, "hold_truth", None)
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
            held = i < n_ctrl and _finite(tau_w, tau_s)
            if held:  # the hold first: the row's truth is that of the interval its torque drives
                for _ in range(k_phys):
                    plant.step(tau_w, tau_s)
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
                status, reason = "diverged", f"t={meas.t:.4f} s: {bad}"
                break
            if not _finite(tau_w, tau_s):
                status, reason = "diverged", f"t={meas.t:.4f} s: non-finite torque command"
                break
            if i == n_ctrl:
                break
            if not plant.t > t_before + 0.5 * k_phys * sim.dt_s:  # MuJoCo resets itself when unstable
                status, reason = "diverged", (f"t={t_before:.4f} s: the plant's time went from {t_before:.4f} s to "
                                              f"{plant.t:.4f} s (it reset itself: simulation unstable)")
                break
            meas = channel.read(raw)
            if not _finite(meas.base_xy, meas.yaw, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle):
                status, reason = "diverged", f"t={meas.t:.4f} s: non-finite measurement"
                break
            bar.update(meas.t)
    except KeyboardInterrupt:
        status, reason = "interrupted", f"interrupted by the user at step {i}"
    except _NUMERICAL as e:
        status, reason = "diverged", f"step {i}: {type(e).__name__}: {' '.join(str(e).split())}"
    except Exception as e:  # a bug or an unexpected plant failure: still write what we have, then re-raise
        status, reason = "diverged", f"step {i}: {type(e).__name__}: {' '.join(str(e).split())}"
        pending = e
    finally:
        bar.close()
    wall = perf() - wall0
    cols = recorder.columns()
    summary = metrics.summarize(scenario, cols, status=status, reason=reason, wall_s=wall,
                                plant=plant, delay_steps=channel.delay_steps)
    t_write = 0.0
    if out_dir is not None:
        l0 = perf()
        write_outputs(out_dir, scenario, cols, summary, recording=record_on, plant=plant)
        t_write = perf() - l0
    if timers is not None:
        timers.update(physics=t_phys, truth=t_truth, controller=t_ctrl, logging=t_log, writing=t_write, wall=wall,
                      control_steps=float(recorder.n), physics_steps=float(max(recorder.n - 1, 0) * k_phys))
    if pending is not None:
        raise pending
    return RunResult(status=status, reason=reason, summary=summary, out_dir=out_dir, columns=cols, plant=plant)


def run_pair_dir(base: str, variant: str | None) -> str:
    """Sub-folder of a comparison for one variant (``base/<variant>`` or ``base/base``)."""
    return os.path.join(base, variant or "base")
