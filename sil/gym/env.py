"""``rovertrac/Traction-v0``: the SIL loop of ``rovertrac run`` as a Gymnasium environment.

An episode *is* a ``rovertrac run``: :func:`sil.run.loop.run` (the same plant, trajectory,
sensor noise and delay, zero-order hold, divergence checks, metrics and files) runs in a worker
thread with a controller that hands every measurement to the agent and waits for its action
(:class:`_Bridge`). The loop is not copied: the agent only replaces the torques that the
scenario's controller returned, so a ``residual`` episode with zero actions is ``rovertrac run``
of the same scenario and variant, column for column (tests/test_gym.py). The two threads take
strict turns (one queue each way), so an episode is as deterministic as a run.

Per control step ``i`` (period ``1 / sim.control_rate_hz``):

* observation: the :class:`rovertrac.measurement.Measurement` the controller sees (noisy,
  delayed; every field, SI units, REP-103) and the desired output ``y_d``, ``y_d_dot``,
  ``y_d_ddot`` (2,) each of the look-ahead point (3.46) at the sample's time;
* action (float64): ``torques`` — the 6 wheel torques FL..RR and the steering torque(s)
  [N m] (one with ``controller.inputs: 7``, driving both front wheels through the linkage;
  two, FL and FR, with 8), bounded by the actuator limits (wheels ``controller.torque_limit_Nm``,
  else the model's motor peak; steering the model's steering motor peak); ``residual`` — the
  same vector added to the scenario controller's torques (e.g. the thesis optimum). In both
  modes the scenario's controller runs every step (its record fills the ``ctrl.*`` columns and
  the estimates in ``info``); in ``torques`` mode its torques are discarded;
* reward of action ``a_i`` (its hold): ``-(gym.reward_error_per_m * |e_{i+1}| +
  gym.reward_ratio * max_k rho_k)``, where ``e`` [m] is the output error the controller computes
  (``ctrl.e``) at the next sample and ``rho_k = sqrt(long² + lat²) / normal`` the true tractive
  ratio of wheel k over the hold (the twin's contact truth, the row's ``truth.force.*``; 0 for
  a wheel without normal force); weights from the scenario's ``gym`` section;
* ``terminated``: the run diverged (a non-finite value, the output error above
  ``sim.max_error_m``, an unstable plant: ``info["reason"]``); ``truncated``: ``sim.duration_s``
  reached. The last control row of a run commands no hold: it is logged with a zero action;
* ``info``: ``t``, ``truth`` (per wheel force [N] (6, 3) long/lat/normal, slip velocity (6, 2)
  [m/s], in_contact, tractive ratio; base pose) of the hold, ``estimates`` (``n_hat`` (6,) [N],
  ``lambda_hat`` (8,) [N], ``lambda_wheels`` (6, 2) [N] long/lat, ``ratios_wheels`` (6, 2), and
  ``d_hat`` (2,) the observer's disturbance) of the controller's step that commanded it, and at the end
  ``status``, ``reason``, ``summary`` (summary.json's dict) and ``run_dir``.

``reset(seed=s)`` runs the scenario with ``sim.seed = s`` (the sensor noise, and every seeded
part of the plant); without a seed the episode's seed is drawn from the env's generator.
``record_dir``: each episode writes a full run folder ``<record_dir>/episode-<n>`` (manifest,
timeseries.parquet, summary.json, and recording.rrd when ``recording``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import threading
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sil.run import loop
from sil.scenario import adapters, load_raw, resolve
from sil.twin.mjcf import MOTOR_PEAK_TORQUE_NM, STEER_PEAK_TORQUE_NM

__all__ = ["TractionEnv", "ENV_ID", "MEASUREMENT_FIELDS"]

ENV_ID = "rovertrac/Traction-v0"
# every Measurement field and its shape (rovertrac/measurement.py)
MEASUREMENT_FIELDS = (("t", (1,)), ("base_xy", (2,)), ("yaw", (1,)), ("base_vel_xy", (2,)), ("yaw_rate", (1,)),
                      ("wheel_angle", (6,)), ("wheel_rate", (6,)), ("steer_angle", (2,)), ("steer_rate", (2,)),
                      ("gyro", (3,)), ("accel", (3,)), ("roll_pitch", (2,)))
DESIRED_FIELDS = ("y_d", "y_d_dot", "y_d_ddot")
DIVERGED_REWARD = 1e6  # -this where the error or a ratio is not finite (a diverged step)
_TIMEOUT_S = 600.0  # a loop thread that answers nothing in this long is broken


class _Abandon(KeyboardInterrupt):
    """Raised in the loop thread when the env is reset or closed mid-episode: the loop ends the run
    as ``interrupted`` and still writes its files."""


def _ratios(force: np.ndarray) -> np.ndarray:
    """True tractive ratio per wheel: |(long, lat)| / normal (0 where the normal force is not positive)."""
    n = force[:, 2]
    t = np.hypot(force[:, 0], force[:, 1])
    return np.where(n > 0.0, t / np.where(n > 0.0, n, 1.0), 0.0)


_ESTIMATES = ("n_hat", "lambda_hat", "lambda_wheels", "ratios_wheels", "d_hat")


def _estimates(record: Any) -> dict[str, np.ndarray]:
    """The controller's force estimates of one step (its traction record; a controller without one:
    the same keys at the top of its record, where present)."""
    src = record.get("traction") or record
    return {k: np.array(src[k], dtype=float) for k in _ESTIMATES if k in src and src[k] is not None}


class _TruthTap:
    """The plant as the loop sees it, keeping a copy of each hold's truth for the reward and info."""

    def __init__(self, plant: Any) -> None:
        self._plant = plant
        self.force_filter = adapters.force_filter_description(plant)  # as the loop describes the real plant
        self.last: dict[str, np.ndarray] | None = None
        if callable(getattr(plant, "hold_truth", None)):
            self.hold_truth = self._hold_truth

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def _keep(self, tr: Any) -> Any:
        f = np.array(tr.force_wheel, dtype=float)
        self.last = {"force": f, "slip_vel": np.array(tr.slip_vel, dtype=float),
                     "in_contact": np.array(tr.in_contact, dtype=bool), "ratio": _ratios(f),
                     "base_pose": np.array(tr.base_pose, dtype=float)}
        return tr

    def _hold_truth(self, n: int) -> Any:
        return self._keep(self._plant.hold_truth(n))

    def truth(self) -> Any:
        return self._keep(self._plant.truth())


class _Bridge:
    """The controller the loop calls: runs the scenario's controller, hands the measurement to the
    agent and returns the torques of its action (``torques``: instead of the controller's;
    ``residual``: added to them)."""

    def __init__(self, inner: Any, mode: str, n_steer: int, last_step: int, tap: _TruthTap) -> None:
        self.inner, self.mode, self.n_steer, self.last_step, self.tap = inner, mode, n_steer, last_step, tap
        self.to_env: queue.Queue = queue.Queue()
        self.to_loop: queue.Queue = queue.Queue()
        self.k = 0

    compiled = property(lambda self: getattr(self.inner, "compiled", False))
    compiled_reason = property(lambda self: getattr(self.inner, "compiled_reason", None))

    def initial_state(self, meas: Any) -> Any:
        return self.inner.initial_state(meas)

    def step(self, state: Any, meas: Any) -> tuple[Any, Any]:
        nxt, out = self.inner.step(state, meas)
        last = self.k == self.last_step
        self.k += 1
        self.to_env.put(("obs", meas, out, self.tap.last))  # the truth of the hold just done, taken now
        if last:  # the run's last row commands no hold: logged with a zero action, no answer awaited
            action = None
        else:
            action = self.to_loop.get()
            if action is _ABANDON:
                raise _Abandon()
        return nxt, self._apply(out, action)

    def _apply(self, out: Any, action: np.ndarray | None) -> Any:
        tw = np.asarray(out.tau_wheels, dtype=float)
        ts = np.asarray(out.tau_steer, dtype=float)
        if self.mode == "torques":
            a = np.zeros(6 + self.n_steer) if action is None else action
            tw, ts = a[:6].copy(), np.zeros(2)
            ts[:self.n_steer] = a[6:]
        elif action is not None and action.any():  # residual: x + 0.0 would turn -0.0 into +0.0
            tw = tw + action[:6]
            ts = ts.copy()
            ts[:self.n_steer] += action[6:]
        else:
            return out
        return dataclasses.replace(out, tau_wheels=tw, tau_steer=ts)


_ABANDON = object()


class TractionEnv(gym.Env):
    """The rover's traction control loop as a Gymnasium environment (module docstring).

    Parameters: ``scenario`` a scenario YAML path; ``variant`` one of its variants (None: the base
    scenario); ``sets`` ``key.path=value`` overrides as ``--set``; ``action_mode`` ``"residual"``
    or ``"torques"``; ``record_dir`` a folder for one run folder per episode (None: nothing
    written); ``recording`` also write each episode's recording.rrd.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str, variant: str | None = None, sets: Sequence[str] = (),
                 action_mode: str = "residual", record_dir: str | None = None, recording: bool = False) -> None:
        if action_mode not in ("torques", "residual"):
            raise ValueError(f"action_mode: must be 'torques' or 'residual', got {action_mode!r}")
        from sil.scenario import shipped

        self._path = shipped.find(os.fspath(scenario))
        self._raw = load_raw(self._path)  # ScenarioError: one line naming the key
        self._variant, self._sets = variant, [str(s) for s in sets]
        base = resolve(self._raw, variant, self._sets, source=self._path)
        spec = base.spec
        self.mode, self.record_dir, self.recording = action_mode, record_dir, bool(recording)
        self.n_steer = 1 if spec.controller.inputs == 7 else 2
        self.wheel_limit_Nm = float(spec.controller.torque_limit_Nm or MOTOR_PEAK_TORQUE_NM)
        high = np.array([self.wheel_limit_Nm] * 6 + [STEER_PEAK_TORQUE_NM] * self.n_steer)
        self.action_space = spaces.Box(-high, high, dtype=np.float64)
        box = {name: spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float64) for name, shape in MEASUREMENT_FIELDS}
        box.update({name: spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64) for name in DESIRED_FIELDS})
        self.observation_space = spaces.Dict(box)
        self.w_error, self.w_ratio = spec.gym.reward_error_per_m, spec.gym.reward_ratio
        self.dt = 1.0 / spec.sim.control_rate_hz
        self._episode: _Episode | None = None
        self._episodes = 0

    # ---- Gymnasium API ----

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._end_episode()
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        sc = resolve(self._raw, self._variant, [*self._sets, f"sim.seed={ep_seed}"], source=self._path)
        out_dir = None
        if self.record_dir is not None:
            out_dir = os.path.join(self.record_dir, f"episode-{self._episodes:04d}")
        self._episodes += 1
        self._episode = _Episode(self, sc, out_dir)
        obs, info = self._episode.first()
        return obs, info

    def step(self, action: Any):
        if self._episode is None or self._episode.finished:
            raise RuntimeError("step() before reset() or after the episode ended: call reset()")
        return self._episode.step(self._check(action))

    def close(self) -> None:
        self._end_episode()
        super().close()

    # ---- helpers ----

    def _check(self, action: Any) -> np.ndarray:
        """The action as a float64 vector, or a ValueError that names it."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action: not a vector of numbers: {action!r}") from None
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: shape {a.shape}, the {self.mode} action has shape {self.action_space.shape} "
                             f"(6 wheel torques FL..RR and {self.n_steer} steering torque(s) [N m])")
        if not np.all(np.isfinite(a)):
            bad = [i for i, x in enumerate(a.tolist()) if not math.isfinite(x)]
            raise ValueError(f"action: entries {bad} are not finite: {a.tolist()}")
        return a

    def _end_episode(self) -> None:
        if self._episode is not None:
            self._episode.abandon()
            self._episode = None

    def observation(self, meas: Any, traj: Any) -> dict[str, np.ndarray]:
        obs = {name: np.array(getattr(meas, name), dtype=np.float64).reshape(shape) for name, shape in MEASUREMENT_FIELDS}
        for name, v in zip(DESIRED_FIELDS, traj.sample(meas.t)):
            obs[name] = np.array(v, dtype=np.float64).reshape(2)
        return obs


class _Episode:
    """One run of :func:`sil.run.loop.run` in a thread, stepped by the env."""

    def __init__(self, env: TractionEnv, sc: Any, out_dir: str | None) -> None:
        self.env = env
        self.traj = adapters.build_trajectory(sc.spec, sc.params)
        inner = adapters.build_controller(sc, self.traj)
        self.tap = _TruthTap(adapters.build_plant(sc))
        self.bridge = _Bridge(inner, env.mode, env.n_steer, sc.spec.sim.control_steps, self.tap)
        self.finished = False
        self.result: Any = None
        self.error: BaseException | None = None
        self.out_dir = out_dir
        self._last_obs: dict[str, np.ndarray] | None = None
        self._last_record: Any = None

        def work() -> None:
            try:
                self.result = loop.run(sc, out_dir, recording=env.recording and out_dir is not None, progress=False,
                                       plant=self.tap, controller=self.bridge, visual=env.recording and out_dir is not None,
                                       force=True, command_line=["sil.gym", env._path])
            except BaseException as e:  # reported to the env's thread
                self.error = e
            finally:
                self.bridge.to_env.put(("done", None, None, self.tap.last))

        self.thread = threading.Thread(target=work, name="rovertrac-gym-episode", daemon=True)
        self.thread.start()

    def _next(self) -> tuple[str, Any, Any, Any]:
        try:
            return self.bridge.to_env.get(timeout=_TIMEOUT_S)
        except queue.Empty:
            raise RuntimeError("the episode's loop thread answered nothing for 600 s") from None

    def first(self):
        kind, meas, out, _ = self._next()
        if kind != "obs":
            self._finish()
            raise RuntimeError(f"the episode ended before its first step: {self._status()[1]}")
        self._last_obs = self.env.observation(meas, self.traj)
        self._last_record = out.record
        return self._last_obs, {"t": meas.t}

    def step(self, action: np.ndarray):
        record = self._last_record
        self.bridge.to_loop.put(action)
        kind, meas, out, truth = self._next()
        info: dict[str, Any] = {"t": float(self._last_obs["t"][0]),
                                "estimates": _estimates(record)}
        if truth is not None:
            info["truth"] = truth
        terminated = truncated = False
        if kind == "obs":
            obs = self._last_obs = self.env.observation(meas, self.traj)
            self._last_record = out.record
            e = np.asarray(out.record.get("e", (0.0, 0.0)), dtype=float)
            if self.bridge.k > self.bridge.last_step:  # that was the run's last row: the run ends now
                self._finish()
                status, reason = self._status()
                terminated, truncated = status != "ok", status == "ok"
                info.update(self._end_info(status, reason))
        else:  # the loop stopped after this hold (divergence): the last observation stays
            obs = self._last_obs
            e = np.asarray(record.get("e", (0.0, 0.0)), dtype=float)
            self._finish()
            status, reason = self._status()
            terminated = True
            info.update(self._end_info(status, reason))
        rho = float(np.max(truth["ratio"])) if truth is not None else 0.0
        reward = -(self.env.w_error * float(np.hypot(e[0], e[1])) + self.env.w_ratio * rho)
        if not math.isfinite(reward):  # a diverged step: the worst finite reward the docs state
            reward = -DIVERGED_REWARD
        return obs, float(reward), terminated, truncated, info

    def _end_info(self, status: str, reason: str) -> dict[str, Any]:
        res = self.result
        return {"status": status, "reason": reason, "summary": None if res is None else res.summary,
                "run_dir": None if res is None else res.out_dir}

    def _status(self) -> tuple[str, str]:
        if self.error is not None:
            raise self.error
        if self.result is None:
            return "diverged", "the loop thread ended without a result"
        return self.result.status, self.result.reason

    def _finish(self) -> None:
        """Wait for the loop to write its files and return."""
        if not self.finished:
            self.thread.join(timeout=_TIMEOUT_S)
            self.finished = True

    def abandon(self) -> None:
        """End a running episode (its run is marked interrupted, its files written)."""
        if self.finished:
            return
        if self.thread.is_alive():
            self.bridge.to_loop.put(_ABANDON)
            while self.thread.is_alive():
                try:
                    self.bridge.to_env.get(timeout=1.0)
                except queue.Empty:
                    pass
        self.thread.join(timeout=_TIMEOUT_S)
        self.finished = True
