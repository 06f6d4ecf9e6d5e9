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
import os
from typing import Any, Iterator, Mapping

import numpy as np

from rovertrac.params import RoverParams

__all__ = ["build_trajectory", "build_controller", "build_plant", "initial_qhat", "record_groups",
           "TrajectoryBuildError", "PieceMissing"]


class TrajectoryBuildError(ValueError):
    """The trajectory section was refused; ``path`` names the scenario key."""

    def __init__(self, path: str, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")


class PieceMissing(RuntimeError):
    """A module the scenario needs is not in this tree yet."""


def _import(modname: str, what: str) -> Any:
    import importlib

    try:
        return importlib.import_module(modname)
    except ModuleNotFoundError as e:
        if e.name and modname.startswith(e.name):
            raise PieceMissing(f"{what} needs {modname}, which is not available in this tree") from None
        raise


def build_trajectory(spec: Any, params: RoverParams, grid_dt_s: float | None = None) -> Any:
    """:func:`rovertrac.trajectory.build_trajectory` for ``spec.trajectory`` over ``sim.duration_s``.

    Raises :class:`TrajectoryBuildError` whose ``path`` is ``trajectory.<key>`` (the
    TrajectoryError message starts with the segment and key, e.g. ``speed_segments[0]``).
    """
    traj = _import("rovertrac.trajectory", "the trajectory")
    tr = spec.trajectory
    try:
        return traj.build_trajectory(
            params,
            [s.model_dump(exclude_none=True) for s in tr.speed_segments],
            [s.model_dump(exclude_none=True) for s in tr.steer_segments],
            t_end_s=spec.sim.duration_s,
            dt_s=tr.grid_dt_s if grid_dt_s is None else grid_dt_s,
            v0_mps=tr.v0_mps,
        )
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
    """``rovertrac.controller.Controller(params, config, trajectory)`` for the scenario."""
    ctl = _import("rovertrac.controller", "the controller")
    spec = scenario.spec
    if trajectory is None:
        trajectory = build_trajectory(spec, scenario.params)
    c = spec.controller
    cfg_cls = getattr(ctl, "ControllerConfig")
    kwargs = dict(tracking=c.tracking, distribution=c.distribution, observer=c.observer,
                  rate_hz=spec.sim.control_rate_hz, n_inputs=c.inputs)
    if c.torque_limit_Nm is not None:
        kwargs["torque_limit_Nm"] = c.torque_limit_Nm
    config = cfg_cls(**kwargs)
    return ctl.Controller(scenario.params, config, trajectory)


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
        mod = _import("sil.plants.ideal", "plant 'ideal'")
        unc = mod.IdealUncertainty(payload=d.payload, unbalanced_wheel=d.unbalanced_wheel,
                                   rear_lateral=d.rear_lateral.mode == "force")
        return mod.IdealPlant(plant_params(scenario), dt=spec.sim.dt_s, n_inputs=spec.controller.inputs,
                              uncertainty=unc)
    twin = _import("sil.twin", "plant 'mujoco'")
    return twin.Twin(plant_params(scenario), twin_settings(scenario))


def twin_settings(scenario: Any) -> Any:
    """``sil.twin.TwinSettings`` from the terrain, disturbance, output and sim sections.

    Sensor noise and delay are applied by the loop (:class:`sil.loop.SensorChannel`) for every
    plant alike, so the twin's own noise and delay stay off. The Ch. 4 payload and unbalanced
    wheel exist only in the ideal plant (the scenario validation refuses them on the twin).
    """
    twin = _import("sil.twin", "plant 'mujoco'")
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
                  flat_radius_m=h.flat_radius_m)
    rl = spec.disturbances.rear_lateral
    force = 0.0
    if rl.mode == "force":
        force = rl.force_N if rl.force_N is not None else scenario.params.uncertainty.rear_lateral_N
    return twin.TwinSettings(dt_s=spec.sim.dt_s, cone=t.cone, terrain=twin.TerrainSpec(**kw), friction_patches=patches,
                             rolling_resistance=t.rolling_resistance, seed=spec.sim.seed,
                             truth_filter_s=spec.output.truth_filter_s,
                             steer_actuation="both" if spec.controller.inputs == 8 else "port",
                             rear_lateral_force_N=force)


def initial_qhat(scenario: Any, trajectory: Any = None) -> np.ndarray:
    """Start q̂ (3.32): the desired start (the trajectory's ``qhat[0]``, else §4.5's
    ``[-L - l, -c, 0...]`` which puts y_d(0) at the origin) plus ``trajectory.initial_error_m``."""
    g = scenario.params.geometry
    q = np.zeros(11)
    q[0], q[1] = -g.L - g.l, -g.c  # q̂_d(0) of §4.5: y_d(0) = 0
    if trajectory is not None and getattr(trajectory, "qhat", None) is not None:
        q = np.array(trajectory.qhat[0], dtype=float).reshape(11)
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
    """Flatten a Record (dataclass, mapping, or None) into ``(name, value)`` pairs.

    Numbers and arrays of up to 32 entries pass through; strings pass as text; nested
    mappings/dataclasses become ``outer.inner`` names; other values are skipped.
    """
    if record is None:
        return
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        items = ((f.name, getattr(record, f.name)) for f in dataclasses.fields(record))
    elif isinstance(record, Mapping):
        items = record.items()
    else:
        return
    for k, v in items:
        name = f"{prefix}{k}"
        if v is None:
            continue
        if isinstance(v, str):
            yield name, v
        elif isinstance(v, (bool, np.bool_)):
            yield name, float(v)
        elif isinstance(v, (int, float, np.integer, np.floating)):
            yield name, float(v)
        elif isinstance(v, np.ndarray):
            if v.dtype.kind in "fiub" and 0 < v.size <= _MAX_SIZE:
                yield name, v
        elif isinstance(v, (list, tuple)):
            try:
                arr = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                continue
            if 0 < arr.size <= _MAX_SIZE:
                yield name, arr
        elif isinstance(v, Mapping) or (dataclasses.is_dataclass(v) and not isinstance(v, type)):
            yield from record_groups(v, prefix=f"{name}.")
