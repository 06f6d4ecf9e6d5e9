"""The row recorder of a run: one preallocated row per control step.

:class:`Recorder` keeps the measurement the controller saw, its output (the controller's
Record, read through :mod:`sil.scenario.adapters`), the plant's truth and the commanded torques, with no
per-step allocation beyond the controller's own Record. :meth:`Recorder.columns` gives every
column as a 1-D array plus the derived ones (:func:`sil.data.derived.derive`); the files are written by
:mod:`sil.run.outputs` and :mod:`sil.view.recording`.

Column names are ``<group>.<label>``: e.g. ``truth.force.FL.normal`` [N], ``ctrl.e.x`` [m],
``cmd.tau_wheels.RR`` [N m] (docs/outputs.md).
"""

from __future__ import annotations

import math
import operator
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.controller import record_layout as controller_record_layout
from rovertrac.record_layout import RecordLayout
from rovertrac.traction_hook import TRACTION_RECORD
from rovertrac.wheels import WHEELS
from sil.scenario import adapters
from sil.data.derived import derive, normal_source
from sil.plants.truth import SOIL_COLUMNS
from sil.scenario import Scenario

__all__ = ["Recorder", "Chunk", "CTRL_LABELS", "STEER", "ROW", "RECORD_LAYOUTS"]

AX3 = ("long", "lat", "normal")
AX2 = ("long", "lat")
XY = ("x", "y")
ETA = ("psi_p", "delta_p")  # components along η = [ψ̇p, δ̇p] (μ, u_f, η)
STEER = ("FL", "FR")
LAMBDA = ("lat_front", "lat_centre") + tuple(f"long_{w}" for w in WHEELS)  # λ (Q2) in SIL names

# Labels of the controller-record groups the SIL knows (sil.scenario.adapters.record_groups gives them).
CTRL_LABELS: dict[str, tuple[str, ...]] = {
    "y": XY, "y_d": XY, "e": XY, "e_dot": XY, "y_dot": XY, "yd_dot": XY, "yd_ddot": XY, "v_eq": XY, "v_s": XY,
    "v": XY, "u": XY, "w": XY, "mu": ETA, "u_f": ETA, "eta": ETA, "d_hat": XY,
    "q": ("xb", "yb", "psi_s", "psi_1", "psi_2", "psi_p", "delta_p"), "h": ("Fx", "Fy", "Mz"), "ratios": LAMBDA, "tau": WHEELS, "tau_par": WHEELS, "W_tau_a": WHEELS, "tau_steer": STEER,
    "tau_par_steer": STEER, "W_tau_a_steer": STEER, "lambda_hat": LAMBDA, "n_hat": WHEELS,
    "lambda_sigma": LAMBDA, "n_sigma": WHEELS,
}


def _labels(name: str, n: int) -> tuple[str, ...]:
    lab = CTRL_LABELS.get(name)
    if lab is not None and len(lab) == n:
        return lab
    if n == 1:
        return ("",)  # a scalar: the column is named after the key alone
    if n == 6:
        return WHEELS
    return tuple(str(j) for j in range(n))


def _layout_of(node: Mapping[str, Any], layouts: Sequence[RecordLayout]) -> RecordLayout | None:
    """The layout of ``layouts`` whose fields are all in ``node`` as views of one float64 buffer of
    its size, each holding that buffer's values at the field's slice (None if none is)."""
    for layout in layouts:
        try:
            base = node[layout.names[0]].base
            if not (isinstance(base, np.ndarray) and base.dtype == np.float64 and base.shape == (layout.size,)):
                continue
            if all(node[n].base is base and np.array_equal(np.ravel(node[n]), base[sl], equal_nan=True)
                   for n, sl in layout.slices.items()):
                return layout
        except (KeyError, AttributeError, TypeError):
            continue
    return None


# The loop's own part of a row, declared once: (name, labels) in buffer order; width = len(labels).
ROW = RecordLayout((
    ("t", ("",)), ("meas.yaw", ("",)), ("meas.yaw_rate", ("",)), ("meas.base_xy", XY), ("meas.base_vel", XY),
    ("meas.wheel_rate", WHEELS), ("meas.steer", STEER), ("meas.accel", ("x", "y", "z")),
    ("meas.suspension", WHEELS), ("meas.suspension_rate", WHEELS), ("meas.wheel_torque", WHEELS),
    ("truth.base", ("x", "y", "z", "yaw")),
    ("truth.force", tuple(f"{w}.{a}" for w in WHEELS for a in AX3)),
    ("truth.force_f", tuple(f"{w}.{a}" for w in WHEELS for a in AX3)),
    ("truth.slip", tuple(f"{w}.{a}" for w in WHEELS for a in AX2)), ("truth.contact", WHEELS),
    ("cmd.tau_wheels", WHEELS), ("cmd.tau_steer", STEER),
))

# The records whose numbers arrive as views of one buffer per step, by where they sit in the
# controller's Record: the controller's own (7 or 8 inputs) at the top, the traction hook's under "traction".
RECORD_LAYOUTS: tuple[tuple[tuple, tuple[RecordLayout, ...]], ...] = (
    ((), (controller_record_layout(7), controller_record_layout(8))),
    (("traction",), (TRACTION_RECORD,)),
)


def _row_values(t: float, meas: Any, truth: Any, tau_wheels: np.ndarray, tau_steer: np.ndarray) -> tuple:
    """The values of :data:`ROW` in its order (each flattened in C order: the (6, 3) forces wheel
    by wheel); the three leading scalars as one tuple."""
    return ((t, meas.yaw, meas.yaw_rate), meas.base_xy, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle,
            meas.accel, meas.suspension, meas.suspension_rate, meas.wheel_torque, truth.base_pose, truth.force_wheel,
            truth.force_wheel_filtered, truth.slip_vel, truth.in_contact, tau_wheels, tau_steer)


def _row_parts(t: float, meas: Any, truth: Any, tau_wheels: np.ndarray, tau_steer: np.ndarray) -> dict[str, Any]:
    """The values of :data:`ROW` by name (the reference path's reading of :func:`_row_values`)."""
    (t, yaw, yaw_rate), *rest = _row_values(t, meas, truth, tau_wheels, tau_steer)
    return dict(zip(ROW.names, ((t,), (yaw,), (yaw_rate,), *rest)))


_concat = np.concatenate
_ROW_TAIL = slice(3, ROW.size)  # the row after its three leading scalars (t, yaw, yaw rate)
_CHECK = slice(ROW.slices["truth.base"].start, ROW.slices["truth.force"].stop)  # check_last's values
if ROW.slices["truth.base"].stop != ROW.slices["truth.force"].start:  # pragma: no cover (ROW's order)
    raise RuntimeError("check_last reads truth.base and truth.force as one slice of ROW")
_CHECK_NORMALS = slice(ROW.slices["truth.force"].start - _CHECK.start + 2, None, 3)  # in that slice


class Chunk:
    """A recorder's rows as handed to the writer (:meth:`Recorder.take`): each column group
    copied once, transposed, so that :meth:`columns` (on the writer thread) splits them into
    the columns of :meth:`Recorder.columns` without copying again."""

    __slots__ = ("n", "_parts", "_txt")

    def __init__(self, n: int, parts: list[tuple[str, tuple[str, ...], np.ndarray]],
                 txt: list[tuple[str, list[str]]]) -> None:
        self.n = n
        self._parts = parts  # (group name, labels, (width, n) C-contiguous copy)
        self._txt = txt  # (column name, values)

    def columns(self) -> dict[str, np.ndarray]:
        """The columns of :meth:`Recorder.columns` with ``derived=False`` (the same names, order
        and values; each a contiguous 1-D row of its group's copy)."""
        out: dict[str, np.ndarray] = {}
        for name, lab, arr in self._parts:
            if name == "t":
                out["t"] = arr[0]
                continue
            for j, l in enumerate(lab):
                out[f"{name}.{l}" if l else name] = arr[j]
        for name, col in self._txt:
            out[name] = np.array(col, dtype=object)
        return out


def _layout_buffer(node: Any, first: str) -> np.ndarray | None:
    """The buffer whose views a node's layout entries are: an unchanged LazyRecord's own
    (:attr:`~rovertrac.record_layout.LazyRecord.buffer`), a plain dict's first entry's base;
    None for a changed LazyRecord (an entry may be another array: stored one by one)."""
    b = getattr(node, "buffer", None)
    if b is not None:
        return b
    return node[first].base if type(node) is dict else None


class Recorder:
    """Preallocated per-control-step buffers: a bounded chunk of rows.

    A run written to a folder keeps ``capacity`` rows (a few simulated seconds), hands them to
    the writer with :meth:`take` (a :class:`Chunk`: each column group copied once; its columns
    are built where it is written) when :attr:`full` and starts over with :meth:`clear`; a run
    held in memory has room for every step.

    The loop's part of a row (:data:`ROW`) is one buffer. The controller's Record is read by the
    plan of :func:`sil.scenario.adapters.record_plan` (its names and conversions); the entries
    that are fields of a declared record layout (:data:`RECORD_LAYOUTS`: the controller's and the
    traction hook's :class:`~rovertrac.record_layout.RecordLayout`) are views of one block per
    layout, filled from the step's layout buffer; the numeric scalars are one buffer filled by
    one assignment; the text is read entry by entry. Once a plan is compiled (its first step
    read entry by entry), :data:`ROW`, the blocks and the Record's 1-D array entries are the
    columns of one chunk buffer and a step writes them with one concatenation into its row
    (:meth:`_append_wide`); a step whose values do not fit the compiled shapes is read the
    entry-by-entry way. ``reference=True`` reads everything entry by entry instead, the Record
    through :func:`sil.scenario.adapters.record_groups`: the reference the fast path is tested
    against (tests/test_recorder_paths.py).

    Parameters
    ----------
    capacity : int
        Maximum number of rows of one chunk (control steps + 1 for a whole run).
    scenario : Scenario
        Used for the wheel geometry and the true friction map (derived columns).
    reference : bool
        Read every entry one by one (slow; for tests).
    """

    def __init__(self, capacity: int, scenario: Scenario, *, reference: bool = False) -> None:
        self.capacity = int(capacity)
        self.scenario = scenario
        self.reference = bool(reference)
        self.visual_names: tuple[str, ...] = ()
        self.n = 0
        self._num: dict[str, np.ndarray] = {}
        self._block_entries: list[list[tuple]] = []  # per block: its entries, stored one by one when it is no one buffer
        self._lab: dict[str, tuple[str, ...]] = {}
        self._txt: dict[str, list[str]] = {}
        self._row = np.full((self.capacity, ROW.size), np.nan)  # ROW's column groups are views of it
        for name, labels in ROW.fields:
            self._num[name] = self._row[:, ROW.slices[name]]
            self._lab[name] = labels
        self._sig: Any = None
        self._plan: list[tuple[str, tuple, str, str]] = []  # (column group, key path, conversion, label name)
        self._compiled = False
        self._blocks: list[tuple[np.ndarray, tuple]] = []  # (rows of a layout's buffer, path to one of its views)
        self._entries: list[tuple[np.ndarray | None, list | None, tuple, str | None]] = []  # the other entries
        self._scalars: tuple[np.ndarray, tuple] | None = None  # (buffer, (parent path, getter) ...): _group_scalars
        self._scalar_entries: list[tuple] = []  # the same entries one by one (a step where one does not fit)
        self._wide: np.ndarray | None = None  # the chunk buffer of a compiled plan (_compile)
        self._wide_tail = slice(3, ROW.size)
        self._wide_paths: tuple[tuple[tuple, bool, tuple], ...] = ()  # (path, a layout's buffer?, shape)
        self._wide_entries: list[tuple] = []  # the wide entries, for a step written entry by entry
        self._vis3: tuple[np.ndarray, np.ndarray] | None = None  # (n, 3) / (n, 4) row views of vis.pos / vis.quat
        self._normal_src: str | None = None  # decided by the first chunk (sil.data.derived.normal_source)

    @property
    def full(self) -> bool:
        return self.n >= self.capacity

    def clear(self) -> None:
        """Forget the rows (after they were written): every buffer back to NaN (text: empty), so a
        row an entry does not write stays NaN as in a run held whole. The columns and the
        compiled plan stay."""
        filled: set[int] = set()
        for buf in (self._row, *(b for b, _ in self._blocks), *self._num.values()):
            base = buf if buf.base is None else buf.base  # a column group's view: its buffer, once
            if id(base) not in filled:
                filled.add(id(base))
                base.fill(np.nan)
        for col in self._txt.values():
            col[:] = [""] * self.capacity
        self.n = 0

    def append(self, meas: Any, out: Any, truth: Any, tau_wheels: np.ndarray, tau_steer: np.ndarray,
               t: float | None = None) -> None:
        """Store one control step at plant time ``t`` (default ``truth.t``): the measurement the
        controller saw, its output, the plant truth."""
        i = self.n
        if i >= self.capacity:
            raise IndexError("recorder is full")
        t = truth.t if t is None else t
        rec = getattr(out, "record", None)
        soil = truth.extra.get("soil") if isinstance(getattr(truth, "extra", None), dict) else None
        if soil is not None:  # a soil plant's per-wheel soil truth (sil.plants.truth.SOIL_COLUMNS)
            for k, name in enumerate(SOIL_COLUMNS):
                self._store("truth." + name, soil[:, k], i, name)
        if self.reference:
            parts = _row_parts(t, meas, truth, tau_wheels, tau_steer)
            for name in ROW.names:
                self._num[name][i] = np.ravel(parts[name])
            for name, val in adapters.record_groups(rec):
                self._store("ctrl." + name, val, i, name)
            self.n = i + 1
            return
        mapping = isinstance(rec, dict) or isinstance(rec, Mapping)  # a dict, a LazyRecord first (typing's check is slow)
        if mapping:
            sig = adapters.record_signature(rec)
            if sig == self._sig and self._wide is not None and self._append_wide(t, meas, truth, tau_wheels,
                                                                              tau_steer, rec, i):
                self._append_fast(rec, i, wide=True)  # the rest: the scalars and the text
                self.n = i + 1
                return
        try:  # the row: its three scalars, then one concatenation of the 1-D (or raveled) parts into it
            r = self._row[i]
            r[0], r[1], r[2] = t, meas.yaw, meas.yaw_rate
            _concat((meas.base_xy, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle, meas.accel, meas.suspension,
                     meas.suspension_rate, meas.wheel_torque, truth.base_pose, truth.force_wheel.ravel(),
                     truth.force_wheel_filtered.ravel(), truth.slip_vel.ravel(), truth.in_contact, tau_wheels,
                     tau_steer), out=r[_ROW_TAIL])
        except (AttributeError, TypeError, ValueError):  # a part that is not such an array: as the reference
            try:
                self._row[i] = np.concatenate(_row_values(t, meas, truth, tau_wheels, tau_steer), axis=None)
            except BaseException:
                self._row[i] = np.nan
                raise
        if mapping:
            if sig != self._sig:  # a new plan: its first step entry by entry, then the layout blocks
                self._sig, self._compiled, self._wide = sig, False, None
                self._plan = [("ctrl." + name, path, kind, name) for name, path, kind in adapters.record_plan(rec)]
            if self._compiled:
                self._append_fast(rec, i)
            else:
                for key, path, kind, name in self._plan:
                    try:
                        self._store(key, adapters.convert(adapters.fetch(rec, path), kind), i, name)
                    except (KeyError, IndexError, TypeError):
                        continue
                self._compile(rec, i)
        else:
            for name, val in adapters.record_groups(rec):
                self._store("ctrl." + name, val, i, name)
        self.n = i + 1

    def _append_wide(self, t: float, meas: Any, truth: Any, tau_wheels: np.ndarray, tau_steer: np.ndarray,
                     rec: Mapping[str, Any], i: int) -> bool:
        """One step's fixed-layout numbers in one concatenation into row ``i`` of the chunk buffer
        (:meth:`_compile`): the parts of :data:`ROW`, the layout buffers, the 1-D array entries;
        False (nothing to keep written) if one is missing or is not of its compiled shape (the
        step then goes the entry-by-entry way of :meth:`_append_fast`)."""
        parts = [meas.base_xy, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle, meas.accel, meas.suspension,
                 meas.suspension_rate, meas.wheel_torque, truth.base_pose, truth.force_wheel.ravel(),
                 truth.force_wheel_filtered.ravel(), truth.slip_vel.ravel(), truth.in_contact, tau_wheels, tau_steer]
        try:
            for path, block, shape in self._wide_paths:
                v = rec
                if block:  # a layout's buffer
                    for p in path[:-1]:
                        v = v[p]
                    v = _layout_buffer(v, path[-1])
                else:
                    for p in path:
                        v = v[p]
                if v.shape != shape:
                    return False
                parts.append(v)
            r = self._wide[i]
            _concat(parts, out=r[self._wide_tail])
            r[0], r[1], r[2] = t, meas.yaw, meas.yaw_rate
        except (KeyError, IndexError, TypeError, ValueError, AttributeError):
            return False
        return True

    def _append_fast(self, rec: Mapping[str, Any], i: int, wide: bool = False) -> None:
        """One row of a compiled plan: one copy per layout buffer, then the other entries one by
        one; an entry whose value is missing or does not fit leaves its row NaN (text: empty).
        ``wide``: the layout buffers and the array entries are written (:meth:`_append_wide`)."""
        for b, (buf, path) in enumerate(() if wide else self._blocks):
            try:
                v = rec
                for p in path[:-1]:
                    v = v[p]
                base = _layout_buffer(v, path[-1])
                if base is None:  # no longer one buffer: its entries one by one
                    self._store_each(rec, i, self._block_entries[b])
                    continue
                buf[i] = base
            except (KeyError, IndexError, TypeError, ValueError, AttributeError):
                continue
        if self._scalars is not None:  # the numeric scalars: one row assignment (:meth:`_group_scalars`)
            sbuf, groups = self._scalars
            try:
                vals: list[Any] = []
                for parent, get in groups:
                    v = rec
                    for p in parent:
                        v = v[p]
                    vals.extend(get(v))
                sbuf[i] = vals
            except (KeyError, IndexError, TypeError, ValueError, AttributeError):
                self._store_each(rec, i, self._scalar_entries)
        self._store_each(rec, i, self._entries)
        if not wide:
            self._store_each(rec, i, self._wide_entries)

    def _store_each(self, rec: Mapping[str, Any], i: int, entries: Sequence[tuple]) -> None:
        conv = adapters.convert
        for buf, txt, path, kind in entries:
            try:
                v = rec
                for p in path:
                    v = v[p]
                if kind is not None:  # text: a str as it is, a list of wheel names joined; else convert()
                    tv = type(v)
                    if tv is str and kind == "str":
                        pass
                    elif tv is list and kind == "killed":
                        try:
                            v = "+".join(v)  # the names are str: convert()'s "+".join(str(x) for x in v)
                        except TypeError:
                            v = conv(v, kind)
                    else:
                        v = conv(v, kind)
                if buf is not None:
                    buf[i] = v
                else:
                    txt[i] = v
            except (KeyError, IndexError, TypeError, ValueError):
                continue

    def _compile(self, rec: Mapping[str, Any], i: int) -> None:
        """After the first step of a plan (its values stored entry by entry): the plan's numeric
        entries that are fields of a declared layout found in ``rec`` (:data:`RECORD_LAYOUTS`,
        :func:`_layout_of`) become views of one (capacity, layout.size) block at the field's
        slice; the numeric scalars one buffer (:meth:`_group_scalars`); the other numeric
        entries whose value is a 1-D array of their width (the "wide" entries) views of their
        own columns; the rest stay entries read one by one. The loop's row (:data:`ROW`), the
        blocks and the wide entries are the columns of one (capacity, width) chunk buffer, so
        that a step writes them with one concatenation (:meth:`_append_wide`)."""
        found = []  # (parent path, layout, node)
        for parent, layouts in RECORD_LAYOUTS:
            try:
                node = adapters.fetch(rec, parent)
            except (KeyError, IndexError, TypeError):
                continue
            layout = _layout_of(node, layouts) if isinstance(node, Mapping) else None
            if layout is not None:
                found.append((parent, layout, node))
        covered: dict[str, tuple[int, slice]] = {}  # entry -> (its block, its slice there)
        for b, (parent, layout, _) in enumerate(found):
            for key, path, kind, _ in self._plan:
                if kind != "num" or path[:-1] != parent or path[-1] not in layout.slices or key not in self._num:
                    continue
                sl = layout.slices[path[-1]]
                if sl.stop - sl.start != self._num[key].shape[1]:
                    continue
                covered[key] = (b, sl)
        self._entries = [(self._num.get(key), self._txt.get(key), path, None if kind == "num" else kind)
                         for key, path, kind, _ in self._plan
                         if key not in covered and (key in self._num or key in self._txt)]
        self._group_scalars(rec, i)
        wide_entries = []
        for e in self._entries:
            buf, _, path, kind = e
            if kind is not None or buf is None:
                continue
            try:
                v = adapters.fetch(rec, path)
            except (KeyError, IndexError, TypeError):
                continue
            if isinstance(v, np.ndarray) and v.ndim == 1 and v.shape[0] == buf.shape[1] and v.dtype.kind in "fiub":
                wide_entries.append(e)
        self._entries = [e for e in self._entries if not any(e is w for w in wide_entries)]
        # the chunk buffer: ROW, the blocks, the wide entries (the rows written so far copied in)
        width = ROW.size + sum(layout.size for _, layout, _ in found) + sum(e[0].shape[1] for e in wide_entries)
        wide = np.full((self.capacity, width), np.nan)
        wide[:, :ROW.size] = self._row
        self._row = wide[:, :ROW.size]
        for name in ROW.names:
            self._num[name] = self._row[:, ROW.slices[name]]
        o = ROW.size
        self._blocks, self._block_entries, paths = [], [], []
        path_of = {key: path for key, path, _, _ in self._plan}
        for b, (parent, layout, node) in enumerate(found):
            buf = wide[:, o:o + layout.size]
            o += layout.size
            buf[i] = node[layout.names[0]].base
            for key, (bb, sl) in covered.items():
                if bb == b:
                    view = buf[:, sl]
                    view[:i] = self._num[key][:i]  # rows written before this plan
                    self._num[key] = view
            path = (*parent, layout.names[0])
            self._blocks.append((buf, path))
            self._block_entries.append([(self._num[key], None, path_of[key], None)
                                        for key, (bb, _) in covered.items() if bb == b])
            paths.append((path, True, (layout.size,)))
        key_of = {id(buf): k for k, buf in self._num.items()}
        self._wide_entries = []
        for buf, txt, path, kind in wide_entries:
            w = buf.shape[1]
            view = wide[:, o:o + w]
            o += w
            view[:i + 1] = buf[:i + 1]  # rows written before (this step's included)
            self._num[key_of[id(buf)]] = view
            self._wide_entries.append((view, txt, path, kind))
            paths.append((path, False, (w,)))
        self._wide, self._wide_tail, self._wide_paths = wide, slice(3, width), tuple(paths)
        self._compiled = True

    def _group_scalars(self, rec: Mapping[str, Any], i: int) -> None:
        """The other numeric entries whose value is one number (ϖ̂, the guard, the peak ratio,
        the decision's iterations and cost, ``saturated``) become the columns of one
        (capacity, k) buffer, filled by one assignment per step from the values fetched by
        parent (``operator.itemgetter``); a step where one does not fit stores them one by one."""
        scal, rest = [], []
        for e in self._entries:
            buf, txt, path, kind = e
            ok = kind is None and buf is not None and buf.shape[1] == 1 and len(path) >= 1
            if ok:
                try:
                    v = adapters.fetch(rec, path)
                    ok = isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating))
                except (KeyError, IndexError, TypeError):
                    ok = False
            (scal if ok else rest).append(e)
        self._scalars, self._scalar_entries = None, []
        if len(scal) < 2:
            return
        by_parent: dict[tuple, list[tuple]] = {}
        for e in scal:
            by_parent.setdefault(tuple(e[2][:-1]), []).append(e)
        order = [e for es in by_parent.values() for e in es]
        sbuf = np.full((self.capacity, len(order)), np.nan)
        key_of = {id(b): k for k, b in self._num.items()}
        for j, (buf, _, _, _) in enumerate(order):
            sbuf[:i + 1, j] = buf[:i + 1, 0]  # rows written before (this step's included)
            self._num[key_of[id(buf)]] = sbuf[:, j:j + 1]
        groups = []
        for parent, es in by_parent.items():
            keys = [e[2][-1] for e in es]
            get = operator.itemgetter(*keys) if len(keys) > 1 else (lambda node, k=keys[0]: (node[k],))
            groups.append((parent, get))
        self._scalars = (sbuf, tuple(groups))
        self._scalar_entries = [(sbuf[:, j:j + 1], None, e[2], None) for j, e in enumerate(order)]
        self._entries = rest

    def append_visual(self, names: Sequence[str], pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        """World poses of the plant's visual bodies at the last appended step (twin ``visual_poses()``)."""
        i = self.n - 1
        buf = self._num.get("vis.pos")
        if buf is None:
            self.visual_names = tuple(names)
            buf = self._num["vis.pos"] = np.full((self.capacity, 3 * len(names)), np.nan)
            self._lab["vis.pos"] = tuple(f"{n}.{a}" for n in names for a in "xyz")
            self._num["vis.quat"] = np.full((self.capacity, 4 * len(names)), np.nan)
            self._lab["vis.quat"] = tuple(f"{n}.{a}" for n in names for a in ("qw", "qx", "qy", "qz"))
            self._vis3 = (buf.reshape(self.capacity, len(names), 3),
                          self._num["vis.quat"].reshape(self.capacity, len(names), 4))
        try:
            self._vis3[0][i] = pos  # (n, 3) into the row's (n, 3) view
            self._vis3[1][i] = quat_wxyz
        except ValueError:  # flattened input
            buf[i] = np.asarray(pos).ravel()
            self._num["vis.quat"][i] = np.asarray(quat_wxyz).ravel()

    def _store(self, key: str, val: Any, i: int, name: str) -> None:
        if isinstance(val, str):
            col = self._txt.get(key)
            if col is None:
                col = self._txt[key] = [""] * self.capacity
            col[i] = val
            return
        buf = self._num.get(key)
        if buf is None:
            arr = np.atleast_1d(np.asarray(val, dtype=float)).ravel()
            buf = self._num[key] = np.full((self.capacity, arr.size), np.nan)
            self._lab[key] = _labels(name, arr.size)
        try:
            buf[i] = val
        except (ValueError, TypeError):  # a value whose size changed: leave the row NaN
            pass

    def check_last(self, max_error_m: float) -> str:
        """Reason string if the last row shows divergence (non-finite truth or a runaway error), else ''."""
        i = self.n - 1
        num = self._num
        isfinite = math.isfinite
        v = self._row[i, _CHECK].tolist()  # truth.base, then truth.force [long, lat, normal] wheel by wheel
        # a planar plant reports NaN normal forces by design: check the tractive components
        del v[_CHECK_NORMALS]
        if not isfinite(sum(v)) and not all(map(isfinite, v)):  # a finite sum: all finite (else look at each)
            return "non-finite plant state or contact force"
        e = num.get("ctrl.e")
        if e is not None:
            if e.shape[1] >= 2:
                e0, e1 = e[i, :2].tolist()
                if abs(e0) + abs(e1) < 0.99 * max_error_m:  # finite and below the limit (hypot <= |e0| + |e1|)
                    return ""
            en = float(np.hypot(e[i, 0], e[i, 1])) if e.shape[1] >= 2 else float(abs(e[i, 0]))
            if not math.isfinite(en):
                return "non-finite output error"
            if en > max_error_m:
                return f"output error {en:.3g} m exceeds sim.max_error_m = {max_error_m:g} m"
        return ""

    def columns(self, derived: bool = True) -> dict[str, np.ndarray]:
        """All columns (rows 0..n-1) as 1-D arrays (copies), plus the derived ones (:func:`derive`;
        ``derived=False``: without them, for :meth:`add_derived` later, e.g. on a writer thread)."""
        out = self.take().columns()
        if derived:
            self.add_derived(out)
        return out

    def take(self) -> Chunk:
        """The rows 0..n-1 as a :class:`Chunk` (one transposed copy per column group, the text
        copied): what a flush hands to the writer thread, which builds the columns; the
        recorder can be :meth:`clear`-ed at once."""
        n = self.n
        lab = self._lab
        return Chunk(n, [(name, lab[name], buf[:n].T.copy()) for name, buf in self._num.items()],
                     [(name, col[:n]) for name, col in self._txt.items()])

    def restore(self, chunk: Chunk) -> None:
        """Put the rows of a :meth:`take` back after :meth:`clear` (a hand-over to the writer
        that failed: the rows stay the recorder's, as if never taken)."""
        for name, _, arr in chunk._parts:
            self._num[name][:chunk.n] = arr.T
        for name, col in chunk._txt:
            self._txt[name][:chunk.n] = col
        self.n = chunk.n

    def add_derived(self, out: dict[str, np.ndarray]) -> None:
        """Add the thesis-named and the derived columns to one chunk's ``out`` (of
        :meth:`columns` with ``derived=False``), in place; chunks in their order (the first
        decides where the ratios' normal forces come from)."""
        out.update(adapters.thesis_columns(out))
        if self._normal_src is None and len(out.get("t", ())):
            self._normal_src = normal_source(out)
        out.update(derive(out, self.scenario, normal_src=self._normal_src))
