"""Ground truth a plant reports next to its sensors (never read by the controller)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


# A soil plant's per-wheel soil truth, ``extra["soil"]`` (6, 5) in this column order; recorded as
# ``truth.<name>.<wheel>`` (docs/outputs.md): sinkage below the undisturbed surface [m], depth of the
# rut the wheel meets [m], slip ratio [-], resisting torque [N m], compaction resistance [N].
SOIL_COLUMNS = ("sinkage", "rut_depth", "soil_slip", "soil_torque", "motion_resistance")


@dataclass(frozen=True)
class Truth:
    """Per-wheel contact truth at time ``t``; wheel arrays are ordered FL FR CL CR RL RR.

    ``force_wheel[i] = [long, lat, normal]`` [N] is the force of the ground on wheel i in the
    wheel's own frame: ``long`` along the rolling direction (forward positive), ``lat`` along the
    wheel axle to the wheel's left, ``normal`` along the contact normal (up positive).
    ``force_wheel_filtered`` is the same after the plant's stated low-pass filter (equal to the
    raw force when no filter is set). ``slip_vel[i] = [long, lat]`` [m/s] is the contact-point
    velocity in the same axes.
    """

    t: float  # [s]
    force_wheel: np.ndarray  # (6, 3) [N]
    force_wheel_filtered: np.ndarray  # (6, 3) [N]
    slip_vel: np.ndarray  # (6, 2) [m/s]
    in_contact: np.ndarray  # (6,) bool
    base_pose: np.ndarray  # (4,) [m, m, m, rad]: x, y, z, yaw of the body origin
    extra: dict[str, Any] = field(default_factory=dict)  # plant-specific (e.g. ideal plant's λ)

    @classmethod
    def _of(cls, t: float, force_wheel: np.ndarray, force_wheel_filtered: np.ndarray, slip_vel: np.ndarray,
            in_contact: np.ndarray, base_pose: np.ndarray, extra: dict[str, Any]) -> "Truth":
        """The same Truth as ``Truth(...)`` with these fields (stored as given), for a plant's
        per-step readout: it fills the instance dict in one update instead of the frozen
        ``__init__``'s one ``object.__setattr__`` per field."""
        o = _new(cls)
        o.__dict__.update(t=t, force_wheel=force_wheel, force_wheel_filtered=force_wheel_filtered, slip_vel=slip_vel,
                          in_contact=in_contact, base_pose=base_pose, extra=extra)
        return o


_new = object.__new__
