"""The row recorder of a run: one preallocated row per control step.

:class:`Recorder` keeps the measurement the controller saw, its output (the controller's
Record, read through :mod:`sil.adapters`), the plant's truth and the commanded torques, with no
per-step allocation beyond the controller's own Record. :meth:`Recorder.columns` gives every
column as a 1-D array plus the derived ones (:func:`sil.derived.derive`); the files are written by
:mod:`sil.outputs` and :mod:`sil.rerun_log`.

Column names are ``<group>.<label>``: e.g. ``truth.force.FL.normal`` [N], ``ctrl.e.x`` [m],
``cmd.tau_wheels.RR`` [N m] (docs/outputs.md).
"""

from __future__ import annotations

import math
import operator
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.wheels import WHEELS
from sil import adapters
from sil.derived import derive, normal_source
from sil.scenario import Scenario

__all__ = ["Recorder", "CTRL_LABELS", "STEER"]

AX3 = ("long", "lat", "normal")
AX2 = ("long", "lat")
XY = ("x", "y")
STEER = ("FL", "FR")
LAMBDA = ("lat_front", "lat_centre") + tuple(f"long_{w}" for w in WHEELS)  # λ (Q2) in SIL names

# Labels of the controller-record groups the SIL knows (sil.adapters.record_groups gives them).
CTRL_LABELS: dict[str, tuple[str, ...]] = {
    "y": XY, "y_d": XY, "e": XY, "e_dot": XY, "y_dot": XY, "yd_dot": XY, "yd_ddot": XY, "v_eq": XY, "v_s": XY,
    "v": XY, "u": XY, "w": XY, "mu": XY, "u_f": XY, "eta": ("psi_p", "delta_p"), "d_hat": XY,
    "q": ("xb", "yb", "psi_s", "psi_1", "psi_2", "psi_p", "delta_p"), "h": ("Fx", "Fy", "Mz"), "ratios": LAMBDA, "tau": WHEELS, "tau_par": WHEELS, "W_tau_a": WHEELS, "tau_steer": STEER,
    "tau_par_steer": STEER, "W_tau_a_steer": STEER, "lambda_hat": LAMBDA, "n_hat": WHEELS,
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



class Recorder:
    """Preallocated per-control-step buffers: a bounded chunk of rows.

    A run written to a folder keeps ``capacity`` rows (a few simulated seconds), hands them to
    the writer with :meth:`columns` when :attr:`full` and starts over with :meth:`clear`; a run
    held in memory has room for every step.

    Parameters
    ----------
    capacity : int
        Maximum number of rows of one chunk (control steps + 1 for a whole run).
    scenario : Scenario
        Used for the wheel geometry and the true friction map (derived columns).
    """

    def __init__(self, capacity: int, scenario: Scenario) -> None:
        self.capacity = int(capacity)
        self.scenario = scenario
        self.visual_names: tuple[str, ...] = ()
        self.n = 0
        self._num: dict[str, np.ndarray] = {}
        self._lab: dict[str, tuple[str, ...]] = {}
        self._txt: dict[str, list[str]] = {}
        self._groups = adapters.record_groups
        self._plan_of = adapters.record_plan
        self._signature = adapters.record_signature
        self._convert = adapters.convert
        self._fetch = adapters.fetch
        self._fast: list | None = None
        self._sig: Any = None
        self._plan: list[tuple[str, tuple, str, str]] = []
        self._fixed = (
            ("t", 1), ("meas.base_xy", 2), ("meas.yaw", 1), ("meas.base_vel", 2), ("meas.yaw_rate", 1),
            ("meas.wheel_rate", 6), ("meas.steer", 2), ("truth.base", 4), ("truth.force", 18), ("truth.force_f", 18),
            ("truth.slip", 12), ("truth.contact", 6), ("cmd.tau_wheels", 6), ("cmd.tau_steer", 2),
        )
        labs = {"t": ("",), "meas.base_xy": XY, "meas.yaw": ("",), "meas.base_vel": XY, "meas.yaw_rate": ("",),
                "meas.wheel_rate": WHEELS, "meas.steer": STEER, "truth.base": ("x", "y", "z", "yaw"),
                "truth.force": tuple(f"{w}.{a}" for w in WHEELS for a in AX3),
                "truth.force_f": tuple(f"{w}.{a}" for w in WHEELS for a in AX3),
                "truth.slip": tuple(f"{w}.{a}" for w in WHEELS for a in AX2), "truth.contact": WHEELS,
                "cmd.tau_wheels": WHEELS, "cmd.tau_steer": STEER}
        # one row buffer for the fixed columns (one assignment per step); the groups are views
        order = ("t", "meas.yaw", "meas.yaw_rate", "meas.base_xy", "meas.base_vel", "meas.wheel_rate", "meas.steer",
                 "truth.base", "truth.force", "truth.force_f", "truth.slip", "truth.contact", "cmd.tau_wheels",
                 "cmd.tau_steer")
        width = dict(self._fixed)
        self._row = np.full((self.capacity, sum(width.values())), np.nan)
        off = 0
        for name in order:
            k = width[name]
            self._num[name] = self._row[:, off:off + k]
            self._lab[name] = labs[name]
            off += k
        self._shared: list[tuple[np.ndarray, tuple]] = []  # (buffer, path to one view of the controller's buffer)
        self._scalars = np.full((self.capacity, 0), np.nan)  # the plan's plain numeric scalars, one row per step
        self._grouped: list[tuple[tuple, Any, list]] = []  # (parent path, scalar getter, other entries)
        self._vis3: tuple[np.ndarray, np.ndarray] | None = None  # (n, 3) / (n, 4) row views of vis.pos / vis.quat
        self._normal_src: str | None = None  # decided by the first chunk (sil.derived.normal_source)

    @property
    def full(self) -> bool:
        return self.n >= self.capacity

    def clear(self) -> None:
        """Forget the rows (after they were written): every buffer back to NaN (text: empty), so a
        row an entry does not write stays NaN as in a run held whole. The columns and the
        compiled plan stay."""
        self._row.fill(np.nan)
        self._scalars.fill(np.nan)
        for buf, _ in self._shared:
            buf.fill(np.nan)
        for buf in self._num.values():
            buf.fill(np.nan)
        for key, col in self._txt.items():
            col[:] = [""] * self.capacity
        self.n = 0

    def append(self, meas: Any, out: Any, truth: Any, tau_wheels: np.ndarray, tau_steer: np.ndarray,
               t: float | None = None) -> None:
        """Store one control step at plant time ``t`` (default ``truth.t``): the measurement the
        controller saw, its output, the plant truth."""
        i = self.n
        if i >= self.capacity:
            raise IndexError("recorder is full")
        self._row[i] = np.concatenate((  # axis=None flattens every piece (the (6, 3) forces, (6, 2) slips)
            (truth.t if t is None else t, meas.yaw, meas.yaw_rate), meas.base_xy, meas.base_vel_xy, meas.wheel_rate, meas.steer_angle,
            truth.base_pose, truth.force_wheel, truth.force_wheel_filtered, truth.slip_vel,
            truth.in_contact, tau_wheels, tau_steer), axis=None)
        rec = getattr(out, "record", None)
        if type(rec) is dict or isinstance(rec, Mapping):
            sig = self._signature(rec)
            if sig != self._sig:
                self._sig, self._plan = sig, self._compile(rec)
                self._fast = None
            if self._fast is None:  # first step of a plan: create the buffers, then go fast
                for key, path, kind, lab in self._plan:
                    try:
                        self._store(key, self._convert(self._fetch(rec, path), kind), i, lab)
                    except (KeyError, IndexError, TypeError):
                        continue
                self._build_fast(rec, i)
            else:
                try:
                    self._append_grouped(rec, i)
                except (KeyError, IndexError, TypeError, ValueError, AttributeError):
                    self._append_entries(rec, i)  # entry by entry, skipping what does not fit
        else:
            for name, val in self._groups(rec):
                self._store("ctrl." + name, val, i, name)
        self.n = i + 1

    def _append_grouped(self, rec: Mapping[str, Any], i: int) -> None:
        """The per-step path of a compiled plan: one copy per shared controller buffer, one
        ``itemgetter`` per parent mapping for the plain numeric scalars, which go into one row
        buffer with one assignment. Raises on anything unexpected (then :meth:`_append_entries`)."""
        for buf, path in self._shared:
            v = rec
            for p in path:
                v = v[p]
            buf[i] = v.base
        row: list = []
        conv = self._convert
        for path, get_scalars, rest in self._grouped:
            v = rec
            for p in path:
                v = v[p]
            if get_scalars is not None:
                row.extend(get_scalars(v))
            for leaf, buf, txt, kind in rest:
                x = v[leaf]
                if kind is not None:
                    x = conv(x, kind)
                if buf is not None:
                    buf[i] = x
                elif txt is not None:
                    txt[i] = x
        if row:
            self._scalars[i] = row

    def _append_entries(self, rec: Mapping[str, Any], i: int) -> None:
        """Entry by entry (the reference of :meth:`_append_grouped`): an entry whose value is
        missing or does not fit its buffer leaves its row NaN (text: empty)."""
        for buf, path in self._shared:
            try:
                v = rec
                for p in path:
                    v = v[p]
                buf[i] = v.base
            except (KeyError, IndexError, TypeError, ValueError, AttributeError):
                continue
        conv = self._convert
        for buf, txt, path, kind in self._fast:
            try:
                v = rec
                for p in path:
                    v = v[p]
                if kind is not None:
                    v = conv(v, kind)
                if buf is not None:
                    buf[i] = v
                elif txt is not None:
                    txt[i] = v
            except (KeyError, IndexError, TypeError, ValueError):
                continue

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

    def _build_fast(self, rec: Mapping[str, Any], i: int) -> None:
        """After the first step of a plan: entries that are views of one shared controller buffer
        (rovertrac.controller hands out views of one fresh array per step) are copied with one
        assignment of that buffer; the named columns become views of the copy."""
        groups: dict[int, list] = {}
        for key, path, kind, _ in self._plan:
            if kind != "num" or key not in self._num:
                continue
            try:
                v = self._fetch(rec, path)
            except (KeyError, IndexError, TypeError):
                continue
            base = getattr(v, "base", None)
            if isinstance(v, np.ndarray) and isinstance(base, np.ndarray) and base.ndim == 1 and base.dtype == np.float64 \
                    and v.ndim == 1 and v.dtype == np.float64 and v.strides == (8,):
                off = (v.__array_interface__["data"][0] - base.__array_interface__["data"][0]) // 8
                groups.setdefault(id(base), [base, path, []])[2].append((key, int(off), v.size))
        self._shared = []
        grouped = set()
        for base, path, members in groups.values():
            if len(members) < 2:
                continue
            buf = np.full((self.capacity, base.size), np.nan)
            buf[i] = base
            for key, off, size in members:
                old = self._num[key]
                view = buf[:, off:off + size]
                view[:i] = old[:i]  # rows written before this plan
                self._num[key] = view
                grouped.add(key)
            self._shared.append((buf, path))
        rest = [(key, path, kind) for key, path, kind, _ in self._plan if key not in grouped]
        # Plain numeric scalars (width-1 columns holding a Python/NumPy scalar now) share one row
        # buffer, filled parent mapping by parent mapping with one itemgetter each; the columns
        # become views of it.
        scalar = set()
        for key, path, kind in rest:
            buf = self._num.get(key)
            if kind != "num" or buf is None or buf.shape[1] != 1:
                continue
            try:
                v = self._fetch(rec, path)
            except (KeyError, IndexError, TypeError):
                continue
            if isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating)):
                scalar.add(key)
        by_parent: dict[tuple, list] = {}
        for entry in rest:
            by_parent.setdefault(entry[1][:-1], []).append(entry)
        order = [key for entries in by_parent.values() for key, _, _ in entries if key in scalar]
        self._scalars = np.full((self.capacity, len(order)), np.nan)
        for m, key in enumerate(order):
            self._scalars[:, m] = self._num[key][:, 0]  # rows written so far (this one included)
            self._num[key] = self._scalars[:, m:m + 1]
        self._fast = [(self._num.get(key), self._txt.get(key), path, None if kind == "num" else kind)
                      for key, path, kind in rest]
        self._grouped = []
        for parent, entries in by_parent.items():
            leaves = [path[-1] for key, path, _ in entries if key in scalar]
            get = None
            if len(leaves) > 1:
                get = operator.itemgetter(*leaves)
            elif leaves:
                get = (lambda d, k=leaves[0]: (d[k],))
            others = [(path[-1], self._num.get(key), self._txt.get(key), None if kind == "num" else kind)
                      for key, path, kind in entries if key not in scalar
                      and (self._num.get(key) is not None or self._txt.get(key) is not None)]
            self._grouped.append((parent, get, others))

    def _compile(self, rec: Mapping[str, Any]) -> list[tuple[str, tuple, str, str]]:
        return [("ctrl." + name, path, kind, name) for name, path, kind in self._plan_of(rec)]

    def check_last(self, max_error_m: float) -> str:
        """Reason string if the last row shows divergence (non-finite truth or a runaway error), else ''."""
        i = self.n - 1
        num = self._num
        f = num["truth.force"][i].reshape(6, 3)
        # a planar plant reports NaN normal forces by design: check the tractive components
        if not (np.all(np.isfinite(f[:, :2])) and np.all(np.isfinite(num["truth.base"][i]))):
            return "non-finite plant state or contact force"
        e = num.get("ctrl.e")
        if e is not None:
            en = float(np.hypot(e[i, 0], e[i, 1])) if e.shape[1] >= 2 else float(abs(e[i, 0]))
            if not math.isfinite(en):
                return "non-finite output error"
            if en > max_error_m:
                return f"output error {en:.3g} m exceeds sim.max_error_m = {max_error_m:g} m"
        return ""

    def columns(self) -> dict[str, np.ndarray]:
        """All columns (rows 0..n-1) as 1-D arrays, plus the derived ones (:func:`derive`)."""
        n = self.n
        out: dict[str, np.ndarray] = {}
        for name, buf in self._num.items():
            lab = self._lab[name]
            if name == "t":
                out["t"] = buf[:n, 0].copy()
                continue
            for j, l in enumerate(lab):
                out[f"{name}.{l}" if l else name] = buf[:n, j].copy()
        for name, col in self._txt.items():
            out[name] = np.array(col[:n], dtype=object)
        out.update(adapters.thesis_columns(out))
        if self._normal_src is None and n:
            self._normal_src = normal_source(out)
        out.update(derive(out, self.scenario, normal_src=self._normal_src))
        return out
