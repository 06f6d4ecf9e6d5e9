"""The wiring between a validated :class:`sil.scenario.Scenario` and the pieces it drives.

Everything that knows the constructor signatures of the controller, the trajectory, the ideal
plant and the MuJoCo twin lives here, so that the loop, the recorder and the CLI depend only
on the contracts of docs/architecture.md:

* :func:`build_trajectory` — ``rovertrac.trajectory`` from ``trajectory``;
* :func:`build_controller` — ``rovertrac.controller.Controller(params, config, trajectory)``;
* :func:`build_plant` — ``sil.plants.ideal`` (``plant: ideal``) or ``sil.twin`` (``plant: mujoco``);
* :func:`initial_qhat` — the rover's start q̂ (3.32): the desired start plus ``initial_error_m``;
* :func:`record_groups` — the controller's Record as ``(name, value)`` pairs in SIL order.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections import OrderedDict
from typing import Any, Iterator, Mapping

import numpy as np

from rovertrac import controller as ctl
from rovertrac import trajectory as traj
from rovertrac.params import RoverParams
from rovertrac.wheels import TAU7_OF_WHEEL as _TAU7_OF_WHEEL, TAU8_OF_WHEEL as _TAU8_OF_WHEEL, WHEELS
from sil import twin
from sil.plants import ideal
from sil.twin.soil import SoilPatch, SoilSettings

__all__ = ["build_trajectory", "build_controller", "build_plant", "initial_qhat", "record_groups",
           "TrajectoryBuildError"]


class TrajectoryBuildError(ValueError):
    """The trajectory section was refused; ``path`` names the scenario key."""

    def __init__(self, path: str, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")


TRAJECTORY_MEMO_SIZE = 2  # trajectories kept by build_trajectory, by their inputs (a campaign's runs share one)
_trajectory_memo: "OrderedDict[tuple, Any]" = OrderedDict()


def build_trajectory(spec: Any, params: RoverParams, grid_dt_s: float | None = None, *, check_only: bool = False) -> Any:
    """:func:`rovertrac.trajectory.build_trajectory` for ``spec.trajectory`` over ``sim.duration_s``
    (``check_only``: :func:`rovertrac.trajectory.check_trajectory`, the same checks, None).

    A trajectory is a pure function of its inputs (parameters, segments, length, grid, start
    speed) and is only sampled, so the last :data:`TRAJECTORY_MEMO_SIZE` built are kept and given
    again for the same inputs: the runs of a Monte Carlo campaign over seeds or friction in one
    worker integrate it once (on case 1's 8 s runs the integration is a third of a run).

    Raises :class:`TrajectoryBuildError` whose ``path`` is ``trajectory.<key>`` (the
    TrajectoryError message starts with the segment and key, e.g. ``speed_segments[0]``).
    """
    tr = spec.trajectory
    speed = [s.model_dump(exclude_none=True) for s in tr.speed_segments]
    steer = [s.model_dump(exclude_none=True) for s in tr.steer_segments]
    dt = tr.grid_dt_s if grid_dt_s is None else grid_dt_s
    key = None
    if not check_only:
        key = (params, json.dumps([speed, steer], sort_keys=True), repr(spec.sim.duration_s), repr(dt), repr(tr.v0_mps))
        hit = _trajectory_memo.get(key)
        if hit is not None:
            _trajectory_memo.move_to_end(key)
            return hit
    try:
        out = (traj.check_trajectory if check_only else traj.build_trajectory)(
            params, speed, steer, t_end_s=spec.sim.duration_s, dt_s=dt, v0_mps=tr.v0_mps)
        if key is not None:
            _trajectory_memo[key] = out
            while len(_trajectory_memo) > TRAJECTORY_MEMO_SIZE:
                _trajectory_memo.popitem(last=False)
        return out
    except traj.TrajectoryError as e:
        msg = " ".join(str(e).split())
        key, sep, why = msg.partition(": ")
        if not sep:
            raise TrajectoryBuildError("trajectory", msg) from None
        key = key.split(" (")[0]  # "speed_segments[0] (const_accel).x" -> "speed_segments[0]"
        if key.startswith("build_trajectory."):
            key = key.removeprefix("build_trajectory.")
            key = {"t_end_s": "sim.duration_s", "dt_s": "trajectory.grid_dt_s"}.get(key, f"trajectory.{key}")
        elif not key.startswith("trajectory"):
            key = f"trajectory.{key}"
        raise TrajectoryBuildError(key, why) from None


def build_controller(scenario: Any, trajectory: Any = None) -> Any:
    """``rovertrac.controller.Controller(params, ControllerConfig(...), trajectory)`` for the scenario.

    ``controller.torque_limit_Nm`` is the wheel motors' peak torque: the controller clips to it
    with anti-windup (``ControllerConfig.wheel_torque_limit``), the twin's motors saturate at it
    (``TwinSettings.wheel_torque_limit_Nm``), and it reaches the traction stage as
    ``AllocationOptions.tau_max`` (allocator ``bounded``) through ``ControllerConfig.traction_options``.
    """
    spec = scenario.spec
    if trajectory is None:
        trajectory = build_trajectory(spec, scenario.params)
    c = spec.controller
    options = () if c.torque_limit_Nm is None else (("tau_max", c.torque_limit_Nm),)
    if c.inputs == 7:
        options = options + (("optimal_ln", c.optimal_ln),)
        adapt = adapt_config(scenario)
        if adapt is not None:
            options = options + (("adapt", adapt),)
    if c.inputs == 7 and c.estimator in ("wheel-dynamics", "suspension", "fused"):
        options = options + (("sensing", sensing_options(spec)),)
    config = ctl.ControllerConfig(tracking=c.tracking, distribution=c.distribution, observer=c.observer,
                                  n_inputs=c.inputs, dt=1.0 / spec.sim.control_rate_hz,
                                  wheel_torque_limit=c.torque_limit_Nm, traction_options=options,
                                  estimator=c.estimator, compiled=c.compiled)
    ctrl = ctl.Controller(scenario.params, config, trajectory)
    return ctrl


def sensing_options(spec: Any) -> Any:
    """:class:`rovertrac.force_sensing.SensingOptions` with the scenario's sensor noise
    (``sensing.noise``: what the controller knows of its sensors' data sheets)."""
    from rovertrac.force_sensing import SensingOptions

    nz = spec.sensing.noise
    # (F1)'s time constant: SensingOptions' 20 ms where a differentiated channel is noisy; half a control
    # period where none is (the filter then has no noise to reduce and only adds lag; rovertrac/force_sensing.py)
    noisy = nz.wheel_rate_radps > 0 or nz.suspension_rate_mps > 0 or nz.gyro_radps > 0
    T = SensingOptions.T_s if noisy else 0.5 / spec.sim.control_rate_hz
    return SensingOptions(T_s=T, sigma_wheel_rate=nz.wheel_rate_radps, sigma_wheel_torque=nz.wheel_torque_Nm,
                          sigma_suspension=nz.suspension_m, sigma_suspension_rate=nz.suspension_rate_mps,
                          sigma_accel=nz.accel_mps2, sigma_gyro=nz.gyro_radps)


def adapt_config(scenario: Any) -> Any:
    """``rovertrac.adaptive.AdaptConfig`` from ``controller.friction`` / ``controller.faults``
    (None for nominal friction with faults ignored: today's allocation, bit for bit). ``known``
    faults are those of ``disturbances.faults``; the ``true`` oracle reads ``terrain.friction``."""
    from rovertrac import adaptive

    c = scenario.spec.controller
    if c.friction == "nominal" and c.faults == "ignored":
        return None
    known = ()
    if c.faults == "known":
        known = tuple(adaptive.WheelFault(WHEELS.index(f.wheel), f.kind, float(f.from_s), f.value)
                      for f in scenario.spec.disturbances.faults)
    mu_true = tuple(scenario.true_friction()[0]) if c.friction == "true" else None
    return adaptive.AdaptConfig.from_params(scenario.params, 1.0 / scenario.spec.sim.control_rate_hz,
                                            friction=c.friction, faults=c.faults, known=known, mu_true=mu_true,
                                            slip_threshold=scenario.spec.output.slip_threshold_mps,
                                            tau_limit=c.torque_limit_Nm,
                                            delay_steps=int(round(scenario.spec.sensing.delay_s * scenario.spec.sim.control_rate_hz)))


def plant_params(scenario: Any) -> RoverParams:
    """The plant's parameter set: the controller's, with the ground's true friction
    (``terrain.friction``, rear lateral friction in mode ``friction``) and the scenario's
    disturbance magnitude. The controller keeps ``scenario.params`` (its model of the rover)."""
    p = scenario.params
    d = scenario.spec.disturbances.rear_lateral
    mu_long, mu_lat = (list(x) for x in scenario.true_friction())
    if d.mode == "friction":
        mu_lat[4] = mu_lat[5] = d.mu_lat
    over: dict[str, Any] = {"friction": {"mu_long": mu_long, "mu_lat": mu_lat}}
    if d.force_N is not None:
        over["uncertainty"] = {"rear_lateral_N": d.force_N}
    return p.with_overrides(over)


def build_plant(scenario: Any) -> Any:
    """The plant the scenario names (``ideal`` or ``mujoco``)."""
    spec = scenario.spec
    d = spec.disturbances
    if spec.plant == "ideal":
        unc = ideal.IdealUncertainty(payload=d.payload, unbalanced_wheel=d.unbalanced_wheel,
                                   rear_lateral=d.rear_lateral.mode == "force")
        return ideal.IdealPlant(plant_params(scenario), dt=spec.sim.dt_s, n_inputs=spec.controller.inputs,
                              uncertainty=unc)
    return twin.Twin(plant_params(scenario), twin_settings(scenario))


def twin_settings(scenario: Any) -> Any:
    """``sil.twin.TwinSettings`` from the terrain, disturbance, output and sim sections.

    Sensor noise and delay are applied by the loop (:class:`sil.run.loop.SensorChannel`) for every
    plant alike, so the twin's own noise and delay stay off. The Ch. 4 payload and unbalanced
    wheel exist only in the ideal plant (the scenario validation refuses them on the twin).
    """
    spec = scenario.spec
    t = spec.terrain
    patches = tuple(twin.FrictionPatch(x_min=p.x_m[0], x_max=p.x_m[1], y_min=p.y_m[0], y_max=p.y_m[1],
                                       mu_long=p.mu_long, mu_lat=p.mu_long if p.mu_lat is None else p.mu_lat)
                    for p in t.patches)
    kw: dict[str, Any] = dict(kind=t.kind, incline_deg=t.incline_deg, incline_heading_deg=t.incline_heading_deg,
                              wheel_collision=t.wheel_collision)
    if t.heightfield is not None:
        h = t.heightfield
        path = h.file
        if path is not None and not os.path.isabs(path) and scenario.source:
            path = os.path.join(os.path.dirname(os.path.abspath(scenario.source)), path)
        kw.update(hfield_path=path, seed=h.seed, size_m=h.size_m, cell_m=h.cell_m, amplitude_m=h.amplitude_m,
                  flat_radius_m=h.flat_radius_m, settle_s=h.settle_s)
    rl = spec.disturbances.rear_lateral
    force = 0.0
    if rl.mode == "force":
        force = rl.force_N if rl.force_N is not None else scenario.params.uncertainty.rear_lateral_N
        # ϖr is the total lateral force at the rear axle, as the ideal plant applies it (4.45);
        # the twin's setting is per rear wheel (tests/test_adapters.py::test_rear_force_total_matches_ideal_plant)
        force = 0.5 * force
    extra: dict[str, Any] = {}
    if t.soil.model != "rigid":  # the default leaves TwinSettings as it was (rigid ground, bit for bit)
        extra["soil"] = soil_settings(t.soil)
    return twin.TwinSettings(**extra, dt_s=spec.sim.dt_s, cone=t.cone, terrain=twin.TwinTerrain(**kw), friction_patches=patches,
                             rolling_resistance=t.rolling_resistance, seed=spec.sim.seed,
                             truth_filter_s=spec.output.truth_filter_s,
                             steer_actuation="both" if spec.controller.inputs == 8 else "port",
                             rear_lateral_force_N=force, wheel_torque_limit_Nm=spec.controller.torque_limit_Nm,
                             wheel_contact=t.wheel_contact)


def soil_settings(s: Any) -> Any:
    """``sil.twin.soil.SoilSettings`` of a ``terrain.soil`` section (patches over the base soil's preset)."""
    base = s.params()
    patches = tuple(SoilPatch(p.x_m[0], p.x_m[1], p.y_m[0], p.y_m[1], None if p.rigid else p.params(base))
                    for p in s.patches)
    g = s.grid
    return SoilSettings(model=s.model, soil=base, everywhere=s.everywhere, patches=patches,
                        grid=(g.x_m[0], g.x_m[1], g.y_m[0], g.y_m[1]), cell_m=g.cell_m, settle_s=s.settle_s)


def initial_qhat(scenario: Any, trajectory: Any = None) -> np.ndarray:
    """Start q̂ (3.32): the desired start (the trajectory's ``qhat[0]``, else §4.5's
    ``[-L - l, -c, 0...]`` which puts y_d(0) at the origin) plus ``trajectory.initial_error_m``."""
    g = scenario.params.geometry
    q = np.zeros(11)
    q[0], q[1] = -g.L - g.l, -g.c  # q̂_d(0) of §4.5: y_d(0) = 0
    q_start = getattr(trajectory, "qhat0", None) if trajectory is not None else None  # (not the whole grid's qhat)
    if q_start is None and trajectory is not None and getattr(trajectory, "qhat", None) is not None:
        q_start = trajectory.qhat[0]
    if q_start is not None:
        q = np.array(q_start, dtype=float).reshape(11)
    dx, dy = scenario.spec.trajectory.initial_error_m
    q[0] += dx
    q[1] += dy
    return q


def force_filter_description(plant: Any) -> str:
    """How the plant's ``force_wheel_filtered`` is filtered (stated in summary.json)."""
    own = getattr(plant, "force_filter", None)
    if isinstance(own, str) and own:
        return own
    settings = getattr(plant, "settings", None)
    win = getattr(settings, "truth_filter_s", None)
    if win is not None:
        return f"moving average over {win:g} s of the contact forces (twin truth_filter_s)" if win > 0 else "none (raw contact forces)"
    if type(plant).__name__ == "IdealPlant":
        return "none: the ideal plant's forces are its exact constraint multipliers"
    return "not stated by the plant"


# ---- the controller's Record ---------------------------------------------------------------

_MAX_SIZE = 32  # larger arrays (matrices) are not logged per step


def record_groups(record: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """The controller's Record as ``(name, value)`` pairs for :class:`sil.data.recorder.Recorder`.

    For the Record of :mod:`rovertrac.controller`: the thesis-order torques ``tau_par``,
    ``tau_null`` (= W τa) and ``tau`` are kept as ``*_thesis`` (τ7 / τ8); the recorder adds
    their wheel-order columns at the end (:func:`thesis_columns`: ``tau_par``, ``W_tau_a``,
    ``tau`` FL..RR and ``*_steer`` [FL, FR]); the traction
    hook's dict is flattened (``lambda_hat``, ``n_hat``, ``d_hat``, ``h``, ``ratios``,
    ``varpi_hat``, ``tau_a``...); its decision becomes ``alloc.mode``, ``alloc.killed`` (text,
    wheel names joined by '+'), ``alloc.fallback`` (text), ``alloc.iterations``, ``alloc.cost``.
    Otherwise: numbers and arrays of up to 32 entries pass through, strings as text, nested
    mappings/dataclasses become ``outer.inner``. (The Recorder uses the equivalent compiled
    :func:`record_plan` on mappings; this generator is the reference and handles dataclasses.)
    """
    if record is None:
        return
    if isinstance(record, Mapping):
        for name, path, kind in record_plan(record, prefix):
            try:
                v = convert(fetch(record, path), kind)
            except (KeyError, IndexError, TypeError):
                continue
            if v is not None:
                yield name, v
        return
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        yield from record_groups({f.name: getattr(record, f.name) for f in dataclasses.fields(record)}, prefix)


def fetch(record: Any, path: tuple) -> Any:
    for p in path:
        record = record[p]
    return record


def convert(v: Any, kind: str) -> Any:
    """Apply a :func:`record_plan` conversion to a fetched value (None: skip this step)."""
    if kind == "num":
        return v
    if v is None:
        return "" if kind in ("str", "killed") else None
    if kind == "str":
        return str(v)
    if kind == "killed":
        return "+".join(str(x) for x in v)
    if kind == "arr":
        return np.asarray(v, dtype=float)
    a = np.asarray(v, dtype=float)
    if kind == "w7":
        return a[_TAU7_OF_WHEEL]
    if kind == "w8":
        return a[_TAU8_OF_WHEEL]
    if kind == "s7":
        return np.array([a[6], 0.0])
    if kind == "s8":
        return np.array([a[7], a[1]])
    raise ValueError(kind)


def _kind_of(v: Any) -> str | None:
    if isinstance(v, str):
        return "str"
    if isinstance(v, (bool, np.bool_, int, float, np.integer, np.floating)):
        return "num"
    if isinstance(v, np.ndarray):
        return "num" if v.dtype.kind in "fiub" and 0 < v.size <= _MAX_SIZE else None
    if isinstance(v, (list, tuple)):
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return None
        return "arr" if 0 < arr.size <= _MAX_SIZE else None
    return None


_TRACTION_SKIP = frozenset({"tau7", "tau_par7", "tau_null", "tau_wheels", "tau_steer_p", "lambda_wheels",
                            "ratios_wheels", "n_hat_thesis", "decision", "mode", "killed", "fallback", "ranks"})


def record_plan(record: Mapping[str, Any], prefix: str = "") -> list[tuple[str, tuple, str]]:
    """How to read a mapping Record every step: ``(name, key path, conversion)`` entries.

    Built once from the first Record (and again whenever its keys change), so that the
    per-step cost is a few dict lookups per entry (see :func:`record_groups` for the names).
    """
    plan: list[tuple[str, tuple, str]] = []
    thesis = not prefix and "tau_null" in record and "tau_par" in record
    for k, v in record.items():
        name = f"{prefix}{k}"
        if thesis and k in ("tau_par", "tau_null", "tau"):
            n = np.asarray(v).size
            if n in (7, 8):  # kept in thesis order; wheel order is derived at the end (thesis_columns)
                plan.append((f"{k}_thesis", (k,), "num" if isinstance(v, np.ndarray) else "arr"))
                continue
        if thesis and k in ("t", "tau_wheels", "tau_steer"):
            continue  # duplicates of the loop's own columns
        if k == "traction" and isinstance(v, Mapping) and not prefix:
            dec = v.get("decision")
            if isinstance(dec, Mapping):
                plan += [("alloc.mode", ("traction", "decision", "mode"), "str"),
                         ("alloc.killed", ("traction", "decision", "killed"), "killed"),
                         ("alloc.fallback", ("traction", "decision", "fallback"), "str")]
                plan += [(f"alloc.{kk}", ("traction", "decision", kk), "num") for kk in ("iterations", "cost")
                         if isinstance(dec.get(kk), (int, float))]
            for kk, vv in v.items():
                kind = None if kk in _TRACTION_SKIP else _kind_of(vv)
                if kind is not None:
                    plan.append((kk, ("traction", kk), kind))
            continue
        if isinstance(v, Mapping) or (dataclasses.is_dataclass(v) and not isinstance(v, type)):
            sub = v if isinstance(v, Mapping) else {f.name: getattr(v, f.name) for f in dataclasses.fields(v)}
            if isinstance(v, Mapping):
                plan += [(n2, (k, *p2), kd) for n2, p2, kd in record_plan(sub, prefix=f"{name}.")]
            continue
        kind = _kind_of(v)
        if kind is not None:
            plan.append((name, (k,), kind))
    return plan


def thesis_columns(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Wheel-order columns from the thesis-order torque columns of the Record (vectorised).

    ``ctrl.{tau_par,tau_null,tau}_thesis.<i>`` (τ7 or τ8) -> ``ctrl.tau_par.<W>``,
    ``ctrl.W_tau_a.<W>``, ``ctrl.tau.<W>`` (FL..RR) and ``*_steer.{FL,FR}``.
    """
    out: dict[str, np.ndarray] = {}
    for src, dst in (("tau_par", "tau_par"), ("tau_null", "W_tau_a"), ("tau", "tau")):
        keys = [f"ctrl.{src}_thesis.{i}" for i in range(8)]
        n = 8 if keys[7] in cols else 7 if keys[6] in cols else 0
        if not n:
            continue
        idx = _TAU8_OF_WHEEL if n == 8 else _TAU7_OF_WHEEL
        for w, j in zip(WHEELS, idx):
            out[f"ctrl.{dst}.{w}"] = np.asarray(cols[keys[j]], float).copy()
        out[f"ctrl.{dst}_steer.FL"] = np.asarray(cols[keys[n - 1]], float).copy()
        out[f"ctrl.{dst}_steer.FR"] = (np.asarray(cols[keys[1]], float).copy() if n == 8
                                       else np.zeros(len(cols[keys[0]])))
    return out


def record_signature(record: Any) -> Any:
    """Cheap signature of a mapping Record (its key counts): the plan is rebuilt when it changes."""
    tr = record.get("traction")
    if isinstance(tr, dict):  # a dict or a LazyRecord
        dec = tr.get("decision")
        return (len(record), len(tr), len(dec) if type(dec) is dict else -1)
    return (len(record), -1, -1)
