"""Python API for people who bring their own controller.

The CLI's pieces, small and stable: load a scenario, build its plant (the MuJoCo twin or the
ideal plant) and its desired trajectory, and close the loop with any object that satisfies the
controller contract; the result has the same columns, metrics and files as ``rovertrac run``.
docs/python-api.md has a worked example (executed by tests/test_api.py).

Two ways to close the loop:

* :func:`run` — the CLI's loop (sensor noise and delay, zero-order hold at the control rate,
  divergence checks, Ctrl-C handling) with your controller::

      sc = api.load("scenarios/thesis-ch5-case1.yaml", variant="optimal")
      result = api.run(sc, MyController(sc), out_dir="runs/mine")
      result.summary["tracking"]["output_error_max_m"]

* your own loop on the plant contract (``reset``, ``step``, ``sensors``, ``truth``), logging
  each control step in a :class:`Log`, whose :meth:`Log.finish` computes the same summary and
  writes the same files::

      plant = api.build_plant(sc)
      plant.reset(api.initial_qhat(sc))
      log = api.Log(sc)
      ...  # meas = plant.sensors(); out = ...; t = plant.t; plant.step(...) k times; log.append(meas, out, plant.hold_truth(k), t)
      summary = log.finish(out_dir="runs/mine", plant=plant)

Units and frames as everywhere: SI, REP-103 (x forward, y to port, z up), wheels
``FL FR CL CR RL RR`` (port = left); wheel torques [N m] positive driving forward, steering
torques [N m] for (FL, FR).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence, TypeVar

import numpy as np

from rovertrac.measurement import Measurement
from sil.run.loop import RunResult
from sil.scenario import Scenario
from sil.plants.truth import Truth

__all__ = ["ControlOutput", "Controller", "Plant", "Log", "RunResult", "Scenario", "load", "build_plant",
           "trajectory", "initial_qhat", "run"]

S = TypeVar("S")


@dataclass(frozen=True)
class ControlOutput:
    """What a controller returns each control step.

    ``tau_wheels`` (6,) [N m] FL..RR; ``tau_steer`` (2,) [N m] (FL, FR) — with a 7-input
    scenario (``controller.inputs: 7``, the Ch. 5/6 ones) one steering torque drives both
    front wheels through the Ackermann linkage: put it in FL and leave FR 0. ``record``: any
    values to log, as a mapping of name -> number, string or small array; the keys ``y``,
    ``y_d``, ``e`` (each (2,) [m], world frame) feed the tracking metrics, ``n_hat`` (6,) [N]
    and ``lambda_hat`` (8,) [N] (λ order of docs/architecture.md) the estimation metrics.
    Each entry becomes ``ctrl.<name>[.<label>]`` columns (docs/outputs.md).
    """

    tau_wheels: np.ndarray
    tau_steer: np.ndarray
    record: Mapping[str, Any] = field(default_factory=dict)


class Controller(Protocol[S]):
    """The controller contract (docs/architecture.md): immutable steps on an explicit state."""

    def initial_state(self, meas: Measurement) -> S:
        """State before the first step, from the first measurement."""

    def step(self, state: S, meas: Measurement) -> tuple[S, ControlOutput]:
        """One control step: the next state and the torques to hold until the next step."""


class Plant(Protocol):
    """The plant contract (docs/architecture.md), satisfied by the twin and the ideal plant."""

    t: float
    dt: float

    def reset(self, qhat0: np.ndarray | None = None) -> None:
        """To the initial state; ``qhat0`` (11,) q̂ (3.32) of the start pose."""

    def step(self, tau_wheels: np.ndarray, tau_steer: np.ndarray) -> None:
        """Advance one physics step of ``dt`` [s] with these torques [N m]."""

    def sensors(self) -> Measurement:
        """The sensor reading now (the plant's own, before the scenario's noise and delay)."""

    def truth(self) -> Truth:
        """Per-wheel contact forces [N] in wheel axes, slip velocities [m/s], contact, base pose."""

    def hold_truth(self, n_steps: int) -> Truth:
        """The truth of the last ``n_steps`` physics steps (one control hold): ``force_wheel`` of
        its first step, ``force_wheel_filtered`` its mean; what a row's estimate is compared with."""


def load(path: str, variant: str | None = None, sets: Sequence[str] = ()) -> Scenario:
    """A validated scenario: the YAML file, one variant's overrides, then ``sets``
    (``"key.path=value"``, as ``--set``). Raises :class:`sil.scenario.ScenarioError` (its
    message names the key) on bad input."""
    from sil.scenario import load_scenario

    return load_scenario(path, variant=variant, sets=list(sets))


def build_plant(scenario: Scenario) -> Plant:
    """The plant the scenario names: the MuJoCo twin (``plant: mujoco``: terrain, patches,
    cone, motor limit) or the ideal plant (``plant: ideal``), with the ground's true friction."""
    from sil.scenario import adapters

    return adapters.build_plant(scenario)


def trajectory(scenario: Scenario) -> Any:
    """The scenario's desired trajectory (:class:`rovertrac.trajectory.Trajectory`):
    ``sample(t)`` gives (y_d (2,) [m], ẏ_d (2,) [m/s], ÿ_d (2,) [m/s²]) of the look-ahead output
    (3.46) at ``t`` in [0, sim.duration_s]."""
    from sil.scenario import adapters

    return adapters.build_trajectory(scenario.spec, scenario.params)


def initial_qhat(scenario: Scenario) -> np.ndarray:
    """The start pose q̂ (3.32) (11,) the CLI resets the plant to (desired start plus
    ``trajectory.initial_error_m``)."""
    from sil.scenario import adapters

    return adapters.initial_qhat(scenario, trajectory(scenario))


def run(scenario: Scenario, controller: Controller[Any], out_dir: str | None = None, *, plant: Plant | None = None,
        recording: bool = False, figures: bool = False, progress: bool = False) -> RunResult:
    """Close the loop of ``scenario`` with ``controller`` exactly as ``rovertrac run`` does.

    ``out_dir`` (or None: nothing written) receives ``summary.json``, ``timeseries.parquet``,
    ``recording.rrd`` (if ``recording``) and ``figures/*.png`` (if ``figures``). ``plant``
    defaults to :func:`build_plant`. The result's ``status`` is ``ok``, ``diverged`` or
    ``interrupted``; ``summary`` is the summary.json dict, ``columns`` every column.
    """
    from sil.run import loop

    res = loop.run(scenario, out_dir, recording=recording, progress=progress, plant=plant, controller=controller)
    if figures and out_dir is not None:
        from sil.view.figures import write_figures

        write_figures(out_dir)
    return res


class Log:
    """The per-control-step log of a loop you write yourself.

    Call :meth:`append` once per control step with the measurement your controller saw, its
    :class:`ControlOutput` and the plant's truth at that moment; :meth:`finish` computes the
    summary (the CLI's metrics) and writes the CLI's files.
    """

    def __init__(self, scenario: Scenario, capacity: int | None = None) -> None:
        from sil.data.recorder import Recorder

        self.scenario = scenario
        self._rec = Recorder(capacity or scenario.spec.sim.control_steps + 1, scenario)
        self._t0 = time.perf_counter()

    def append(self, meas: Measurement, out: ControlOutput, truth: Truth, t: float) -> None:
        """Log one control step at plant time ``t`` [s] (``plant.t``; the twin stamps its truth
        one physics step earlier, the forces of the step just taken). Raises IndexError when
        the capacity is reached."""
        self._rec.append(meas, out, truth, np.asarray(out.tau_wheels, float), np.asarray(out.tau_steer, float), t=t)

    @property
    def steps(self) -> int:
        """Control steps logged so far."""
        return self._rec.n

    def columns(self) -> dict[str, np.ndarray]:
        """Every column so far (the Parquet file's), derived ones included."""
        return self._rec.columns()

    def finish(self, out_dir: str | None = None, *, plant: Plant | None = None, status: str = "ok",
               reason: str = "", recording: bool = False) -> dict[str, Any]:
        """The summary.json dict of the logged steps; with ``out_dir`` also the CLI's files."""
        from sil.run import metrics
        from sil.run.outputs import write_outputs

        cols = self.columns()
        summary = metrics.summarize(self.scenario, cols, status=status, reason=reason,
                                    wall_s=time.perf_counter() - self._t0, plant=plant)
        if out_dir is not None:
            write_outputs(out_dir, self.scenario, cols, summary, recording=recording, plant=plant)
        return summary
