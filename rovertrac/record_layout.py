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

__all__ = ["RecordLayout", "LazyRecord"]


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

    def buffer(self, parts: dict) -> np.ndarray:
        """The read-only buffer of ``parts`` = {name: sequence of floats}, in layout order."""
        buf = np.fromiter(chain.from_iterable(self._in_order(parts)), float, self.size)
        buf.setflags(write=False)
        return buf

    def pack(self, parts: dict) -> tuple[np.ndarray, dict]:
        """(:meth:`buffer`, {name: read-only view of it})."""
        buf = self.buffer(parts)
        return buf, {name: buf[sl] for name, sl in self.slices.items()}

    def lazy_spec(self, shapes: dict | None = None) -> dict:
        """``{name: (slice, shape or None)}`` of every field, for :meth:`LazyRecord.of`; ``shapes``
        gives the fields whose view is reshaped (e.g. ``{"lambda_wheels": (6, 2)}``)."""
        shapes = shapes or {}
        return {name: (sl, shapes.get(name)) for name, sl in self.slices.items()}


class LazyRecord(dict):
    """A record (a dict) whose array entries are views of one step's read-only buffer, each
    made when it is first read instead of all at every step.

    Every dict read sees all entries in ``order`` (the record's declared key order): ``rec[k]``,
    ``get``, ``in``, ``len``, iteration, ``keys`` / ``values`` / ``items``, ``==``, ``repr``,
    ``copy`` (a plain dict), pickling and deep copies (a plain dict). A view read twice is the
    same object. The first change (``rec[k] = v``, ``update``, ``del``, ``pop`` ...) makes every
    view first, in order, and the record is an ordinary dict from then on.

    A consumer that copies a step's buffer reads ``buffer`` (``sil.data.recorder``) and makes no
    view: the per-step cost of the record is that of its eager entries (issue 22's control-step
    ratio).
    """

    # ``buffer``: the step's buffer, whose views the layout entries are, while the record is
    # unchanged; None after a change (an entry may then be another array); reads change nothing.
    # A plain slot, not a property: the recorder reads it at every step.
    __slots__ = ("_buf", "_lazy", "_order", "buffer")

    @classmethod
    def of(cls, eager: dict, buf: np.ndarray, lazy: dict, order: tuple) -> "LazyRecord":
        """The record of ``order`` with the ``eager`` values and, for each key of ``lazy``
        (``{key: (slice, shape or None)}``), the view ``buf[slice]`` (reshaped to ``shape``)."""
        r = cls(eager)
        r._buf, r._lazy, r._order = buf, lazy, order
        r.buffer = buf
        return r

    def __missing__(self, key):
        spec = self._lazy.get(key) if self._lazy else None
        if spec is None:
            raise KeyError(key)
        sl, shape = spec
        v = self._buf[sl] if shape is None else self._buf[sl].reshape(shape)
        dict.__setitem__(self, key, v)
        return v

    def _full(self) -> None:
        """Every view made, the entries in ``order``; an ordinary dict from then on."""
        if self._lazy:
            items = [(k, self[k]) for k in self._order]
            self._lazy = None
            dict.clear(self)
            dict.update(self, items)

    def _change(self) -> None:
        """Before a change: every view made, and ``buffer`` no longer stands for the entries."""
        self._full()
        self.buffer = None

    # reads that see every entry
    def __contains__(self, key) -> bool:
        return dict.__contains__(self, key) or (bool(self._lazy) and key in self._lazy)

    def get(self, key, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def __len__(self) -> int:
        return len(self._order) if self._lazy else dict.__len__(self)

    def __iter__(self):
        self._full()
        return dict.__iter__(self)

    def __reversed__(self):
        self._full()
        return dict.__reversed__(self)

    def keys(self):
        self._full()
        return dict.keys(self)

    def values(self):
        self._full()
        return dict.values(self)

    def items(self):
        self._full()
        return dict.items(self)

    def __eq__(self, other):
        self._full()
        if isinstance(other, LazyRecord):
            other._full()
        return dict.__eq__(self, other)

    def __ne__(self, other):
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        self._full()
        return dict.__repr__(self)

    def copy(self) -> dict:
        self._full()
        return dict(self)

    def __reduce__(self):
        self._full()
        return dict, (list(dict.items(self)),)

    def __or__(self, other):
        self._full()
        return dict.__or__(dict(self), other)

    def __ror__(self, other):
        self._full()
        return dict.__or__(dict(other), dict(self)) if isinstance(other, dict) else NotImplemented

    # changes: every view first, then the dict's own
    def __setitem__(self, key, value) -> None:
        self._change()
        dict.__setitem__(self, key, value)

    def __delitem__(self, key) -> None:
        self._change()
        dict.__delitem__(self, key)

    def __ior__(self, other):
        self._change()
        dict.update(self, other)
        return self

    def update(self, *args, **kwargs) -> None:
        self._change()
        dict.update(self, *args, **kwargs)

    def setdefault(self, key, default=None):
        self._change()
        return dict.setdefault(self, key, default)

    def pop(self, key, *default):
        self._change()
        return dict.pop(self, key, *default)

    def popitem(self):
        self._change()
        return dict.popitem(self)

    def clear(self) -> None:
        self._change()
        dict.clear(self)
