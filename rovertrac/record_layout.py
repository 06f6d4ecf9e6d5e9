"""Records declared once: (name, labels) pairs that give a step's buffer its value order,
the slice of each entry and the flat column names.

Used by the controller's Record (:func:`rovertrac.controller.record_layout`) and the traction
hook's record (:data:`rovertrac.traction_hook.TRACTION_RECORD`): each packs one fresh read-only
float64 buffer per step and hands out views of it, which ``sil`` copies in one assignment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import chain
from operator import itemgetter
from typing import Any

import numpy as np

__all__ = ["RecordLayout"]


@dataclass(frozen=True)
class RecordLayout:
    """The numeric part of a record, declared once as (name, labels) pairs (width = len(labels)).

    ``names`` is the value order of the step's buffer, ``slices[name]`` where each entry sits
    in it, ``columns`` the flat column names ``<name>.<label>``, ``size`` the buffer length.
    """

    fields: tuple[tuple[str, tuple[str, ...]], ...]
    names: tuple[str, ...] = field(init=False)
    slices: dict = field(init=False, repr=False)
    _in_order: Any = field(init=False, repr=False)  # parts -> their values in layout order
    columns: tuple[str, ...] = field(init=False, repr=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        slices, o = {}, 0
        for name, labels in self.fields:
            slices[name] = slice(o, o + len(labels))
            o += len(labels)
        object.__setattr__(self, "names", tuple(n for n, _ in self.fields))
        object.__setattr__(self, "_in_order", itemgetter(*self.names))
        object.__setattr__(self, "slices", slices)
        object.__setattr__(self, "columns", tuple(f"{n}.{lab}" for n, labels in self.fields for lab in labels))
        object.__setattr__(self, "size", o)

    def pack(self, parts: dict) -> tuple[np.ndarray, dict]:
        """(buffer, {name: read-only view}) from ``parts`` = {name: sequence of floats}, in layout order."""
        buf = np.fromiter(chain.from_iterable(self._in_order(parts)), float, self.size)
        buf.setflags(write=False)
        return buf, {name: buf[sl] for name, sl in self.slices.items()}
