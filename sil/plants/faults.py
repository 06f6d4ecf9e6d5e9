"""Wheel-motor faults on the plant side (``disturbances.faults``), the same for every plant.

A fault starts at the first control step whose time is at or after ``from_s`` (faults act
on control holds, the torque a motor delivers is held over a hold as the command is) and
lasts to the end of the run:

* ``dead``: the motor delivers no torque; the wheel spins freely;
* ``locked``: the spin joint is held (a seized gearbox): the motor delivers nothing and the
  plant's ``lock_wheel(i)`` holds the wheel, so that it skids over the ground (the twin; the
  ideal plant's wheels cannot slip and the scenario refuses ``locked`` there);
* ``torque_limit``: the motor delivers at most ``value`` [N m] in magnitude.

The controller's command (``cmd.tau_wheels``) is recorded as commanded; what the motors
delivered differs from it on a faulty wheel by exactly the rules above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rovertrac.wheels import WHEEL_INDEX

__all__ = ["PlantFault", "FaultSchedule"]


@dataclass(frozen=True)
class PlantFault:
    wheel: int  # index FL..RR
    kind: str  # dead | locked | torque_limit
    from_s: float  # [s]
    value: float | None = None  # [N m] torque_limit


class FaultSchedule:
    """The faults of one run; :meth:`delivered` maps the commanded wheel torques to the delivered ones."""

    def __init__(self, faults: Sequence[PlantFault]) -> None:
        self.faults = tuple(faults)
        self._locked_done: set[int] = set()
        self.started: dict[int, float] = {}  # wheel -> time of the first hold under the fault [s]

    @classmethod
    def from_spec(cls, specs: Sequence[Any]) -> "FaultSchedule | None":
        """From ``disturbances.faults`` (None when empty)."""
        if not specs:
            return None
        return cls([PlantFault(WHEEL_INDEX[f.wheel], f.kind, float(f.from_s), f.value) for f in specs])

    def delivered(self, plant: Any, t: float, tau_wheels: np.ndarray) -> np.ndarray:
        """The torques (6,) [N m] the motors deliver over the hold starting at ``t`` [s] for the
        commanded ``tau_wheels``; locks a wheel in the plant at its fault's first hold."""
        out = None
        for f in self.faults:
            if not t >= f.from_s - 1e-9:
                continue
            if out is None:
                out = np.array(tau_wheels, dtype=float)
            self.started.setdefault(f.wheel, float(t))
            if f.kind == "torque_limit":
                lim = float(f.value)
                out[f.wheel] = min(lim, max(-lim, out[f.wheel])) if math.isfinite(out[f.wheel]) else out[f.wheel]
            else:
                out[f.wheel] = 0.0 if math.isfinite(out[f.wheel]) else out[f.wheel]
                if f.kind == "locked" and f.wheel not in self._locked_done:
                    lock = getattr(plant, "lock_wheel", None)
                    if lock is None:
                        raise ValueError(f"disturbances.faults: plant {type(plant).__name__} cannot lock a wheel")
                    lock(f.wheel)
                    self._locked_done.add(f.wheel)
        return tau_wheels if out is None else out

    def events(self) -> list[dict[str, Any]]:
        """One event per fault that started: wheel, kind, from_s, t_start (the first hold's time), value."""
        from rovertrac.wheels import WHEELS

        return [{"wheel": WHEELS[f.wheel], "kind": f.kind, "from_s": f.from_s, "value": f.value,
                 "t_start": self.started[f.wheel]} for f in self.faults if f.wheel in self.started]
