"""Column buffers of a run, and the files made from them.

:class:`Recorder` keeps one preallocated row per control step (no per-step allocation beyond
the controller's own Record). At the end :func:`write_outputs` writes

* ``timeseries.parquet`` — every column, one row per control step (zstd, docs/outputs.md);
* ``recording.rrd`` — a Rerun 0.41 recording built with ``send_columns`` (one call per
  entity, explicit :class:`rerun.RecordingStream` with its own recording id, footer written by
  closing the stream in a ``finally``);
* ``summary.json`` — :func:`sil.metrics.summarize`.

Column names are ``<group>.<label>``: e.g. ``truth.force.FL.normal`` [N], ``ctrl.e.x`` [m],
``cmd.tau_wheels.RR`` [N m]. Derived columns (friction at each wheel, tractive ratios,
utilisation) are computed vectorised in :meth:`Recorder.columns`.
"""

from __future__ import annotations

import math
import operator
import os
import uuid
import warnings
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.wheels import WHEELS
from sil.scenario import Scenario

__all__ = ["Recorder", "write_outputs", "write_parquet", "write_rrd", "read_parquet", "rover_meshes",
           "blueprint", "derive"]

AX3 = ("long", "lat", "normal")
AX2 = ("long", "lat")
XY = ("x", "y")
STEER = ("FL", "FR")
LAMBDA = ("lat_front", "lat_centre") + tuple(f"long_{w}" for w in WHEELS)  # λ (Q2) in SIL names

# Labels of the controller-record groups the SIL knows (sil.adapters.record_groups gives them).
CTRL_LABELS: dict[str, tuple[str, ...]] = {
    "y": XY, "y_d": XY, "e": XY, "e_dot": XY, "y_dot": XY, "yd_dot": XY, "yd_ddot": XY, "v_eq": XY, "v_s": XY,
    "v": XY, "u": XY, "w": XY, "mu": XY, "u_f": XY, "eta": ("psi_p", "delta_p"), "d_hat": XY,
    "q": ("xb", "yb", "theta", "psi_1", "psi_2", "psi_p", "delta_p"), "h": ("Fx", "Fy", "Mz"), "ratios": LAMBDA, "tau": WHEELS, "tau_par": WHEELS, "W_tau_a": WHEELS, "tau_steer": STEER,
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
    """Preallocated per-control-step buffers.

    Parameters
    ----------
    capacity : int
        Maximum number of rows (control steps + 1).
    scenario : Scenario
        Used for the wheel geometry and the true friction map (derived columns).
    """

    def __init__(self, capacity: int, scenario: Scenario) -> None:
        from sil import adapters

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
        from sil.adapters import thesis_columns

        out.update(thesis_columns(out))
        out.update(derive(out, self.scenario))
        return out


# ---- derived columns ---------------------------------------------------------------------

def _wheel_world_xy(cols: Mapping[str, np.ndarray], scenario: Scenario) -> np.ndarray:
    """(n, 6, 2) wheel-centre positions in the world from the true base pose [m]."""
    xy = scenario.params.geometry.wheel_xy()
    x, y, yaw = cols["truth.base.x"], cols["truth.base.y"], cols["truth.base.yaw"]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = x[:, None] + c * xy[None, :, 0] - s * xy[None, :, 1]
    wy = y[:, None] + s * xy[None, :, 0] + c * xy[None, :, 1]
    return np.stack([wx, wy], axis=-1)


def friction_at(cols: Mapping[str, np.ndarray], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """True (mu_long, mu_lat), each (n, 6): the terrain's per-wheel friction, patches applied (last wins)."""
    mu_long0, mu_lat0 = scenario.true_friction()
    n = len(cols["t"])
    mu_long = np.tile(np.asarray(mu_long0, float), (n, 1))
    mu_lat = np.tile(np.asarray(mu_lat0, float), (n, 1))
    patches = scenario.spec.terrain.patches
    if patches and n:
        p = _wheel_world_xy(cols, scenario)
        for pa in patches:
            inside = ((p[..., 0] >= pa.x_m[0]) & (p[..., 0] <= pa.x_m[1]) &
                      (p[..., 1] >= pa.y_m[0]) & (p[..., 1] <= pa.y_m[1]))
            mu_long[inside] = pa.mu_long
            # a wheel without a lateral constraint (rear, mu_lat 0) keeps 0
            lat = pa.mu_long if pa.mu_lat is None else pa.mu_lat
            mu_lat[inside] = np.where(mu_lat[inside] > 0, lat, 0.0)
    return mu_long, mu_lat


def normal_source(cols: Mapping[str, np.ndarray]) -> str:
    """Where the normal forces of the ratios come from: ``truth`` or ``estimate``.

    A planar plant (the ideal plant) has no normal forces (NaN); its ratios then use the
    controller's quasi-static estimate n̂ (5.64)-(5.70), as the thesis' §5.6 study did.
    """
    n = cols.get("truth.force_f.FL.normal")
    if n is not None and np.any(np.isfinite(n)):
        return "truth"
    return "estimate" if "ctrl.n_hat.FL" in cols else "truth"


def derive(cols: Mapping[str, np.ndarray], scenario: Scenario) -> dict[str, np.ndarray]:
    """Tractive ratios F/N, friction utilisation F/(mu N) and the true friction per wheel.

    Forces are the plant's filtered ones (``truth.force_f``); normal forces per
    :func:`normal_source`. A ratio is NaN where the wheel is out of contact or carries less
    than 1 N. Lateral ratios are per wheel (``ratio.<W>.lat``) and per axle
    (``ratio.front.lat`` = (F_FL + F_FR)/(N_FL + N_FR), likewise ``centre``; the thesis' lateral
    ratio, §5.6: the axle's summed normal force carries its lateral force). Utilisation per axis
    is |F_axis| / (mu_axis N) (NaN where mu_axis = 0); on the ideal plant, whose rigid model
    cannot tell how an axle shares its lateral force, the lateral utilisation of a wheel is its
    axle's. The combined value follows ``terrain.cone``: box -> max of the two, elliptic ->
    hypot, pyramidal -> sum.
    """
    out: dict[str, np.ndarray] = {}
    if not len(cols.get("t", ())):
        return out
    mu_long, mu_lat = friction_at(cols, scenario)
    cone = scenario.spec.terrain.cone
    src = normal_source(cols)
    per_axle_lat = scenario.spec.plant == "ideal"
    N_all, ok_all, Flat = {}, {}, {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for w in WHEELS:
            N = cols[f"truth.force_f.{w}.normal"] if src == "truth" else cols[f"ctrl.n_hat.{w}"]
            ok = (N > 1.0) & (cols[f"truth.contact.{w}"] > 0.5)
            N_all[w], ok_all[w] = np.where(ok, N, np.nan), ok
            Flat[w] = cols[f"truth.force_f.{w}.lat"]
        for axle, (a, b) in (("front", ("FL", "FR")), ("centre", ("CL", "CR"))):
            out[f"ratio.{axle}.lat"] = (Flat[a] + Flat[b]) / (N_all[a] + N_all[b])
        rl = []
        for j, w in enumerate(WHEELS):
            Nn = N_all[w]
            r_long = cols[f"truth.force_f.{w}.long"] / Nn
            r_lat = Flat[w] / Nn
            u_long = np.abs(r_long) / mu_long[:, j]
            r_lat_u = out["ratio.front.lat"] if (per_axle_lat and j < 2) else out["ratio.centre.lat"] if (per_axle_lat and j < 4) else r_lat
            u_lat = np.where(mu_lat[:, j] > 0, np.abs(r_lat_u) / mu_lat[:, j], np.nan)
            if cone == "box":
                u = np.fmax(u_long, u_lat)
            elif cone == "elliptic":
                u = np.hypot(u_long, np.nan_to_num(u_lat))
            else:
                u = u_long + np.nan_to_num(u_lat)
            out[f"mu.{w}.long"] = mu_long[:, j].copy()
            out[f"mu.{w}.lat"] = mu_lat[:, j].copy()
            out[f"ratio.{w}.long"] = r_long
            out[f"ratio.{w}.lat"] = r_lat
            out[f"util.{w}.long"] = u_long
            out[f"util.{w}.lat"] = u_lat
            out[f"util.{w}"] = np.where(ok_all[w], u, np.nan)
            rl.append(r_long)
        # RMS over the tractive ratios at each time (thesis Fig. 5.14): 6 longitudinal, 2 axle lateral
        with warnings.catch_warnings():  # all-NaN rows (no wheel in contact) give NaN, quietly
            warnings.simplefilter("ignore", RuntimeWarning)
            out["ratio_rms.long"] = np.sqrt(np.nanmean(np.square(np.stack(rl)), axis=0))
            out["ratio_rms.lat"] = np.sqrt(np.nanmean(np.square(np.stack([out["ratio.front.lat"], out["ratio.centre.lat"]])), axis=0))
    if "ctrl.e.x" in cols and "ctrl.e.y" in cols:
        out["e_norm"] = np.hypot(cols["ctrl.e.x"], cols["ctrl.e.y"])
    return out


# ---- files -------------------------------------------------------------------------------

def write_parquet(path: str, cols: Mapping[str, np.ndarray]) -> None:
    """One row per control step, one column per entry of ``cols`` (text columns as strings)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays, names = [], []
    for k in cols:
        v = cols[k]
        if v.dtype == object:
            arrays.append(pa.array([str(x) for x in v], type=pa.string()))
        else:
            arrays.append(pa.array(np.asarray(v, dtype=np.float64)))
        names.append(k)
    table = pa.Table.from_arrays(arrays, names=names)
    tmp = path + ".tmp"
    # float columns of a simulation rarely repeat: dictionaries and statistics only cost time here
    pq.write_table(table, tmp, compression="zstd", use_dictionary=False, write_statistics=False)
    os.replace(tmp, path)


def read_parquet(path: str) -> dict[str, np.ndarray]:
    """Inverse of :func:`write_parquet`."""
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    out = {}
    for name in t.column_names:
        col = t.column(name)
        out[name] = np.asarray(col.to_pylist(), dtype=object) if str(col.type) == "string" else col.to_numpy()
    return out


def write_outputs(out_dir: str, scenario: Scenario, cols: Mapping[str, np.ndarray], summary: Mapping[str, Any],
                  *, recording: bool, plant: Any = None) -> None:
    """Write ``timeseries.parquet``, ``recording.rrd`` (if ``recording``) and ``summary.json``.

    The summary is written last, so a ``summary.json`` on disk means the other files are complete.
    """
    from sil.loop import dump_json

    os.makedirs(out_dir, exist_ok=True)
    write_parquet(os.path.join(out_dir, "timeseries.parquet"), cols)
    rrd = os.path.join(out_dir, "recording.rrd")
    if recording:
        write_rrd(rrd, scenario, [(None, cols)], plant=plant)
    elif os.path.exists(rrd):
        os.remove(rrd)  # never leave a recording of another run next to this summary
    dump_json(os.path.join(out_dir, "summary.json"), summary)


# ---- Rerun -------------------------------------------------------------------------------

_COLORS = {
    "FL": (230, 25, 75), "FR": (60, 180, 75), "CL": (255, 180, 25), "CR": (0, 130, 200),
    "RL": (145, 30, 180), "RR": (70, 200, 200),
}
_VARIANT_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                   (140, 86, 75), (227, 119, 194), (127, 127, 127)]


def rover_meshes(params: Any) -> dict[str, Any]:
    """Simple visual meshes from the parameter set (trimesh): the body box and one wheel cylinder.

    The body spans the axles (−L0 − Rw .. L + Rw) and sits above the axle plane; the wheel
    cylinder has radius Rw and width ``wheel_width`` with its axis along the body y axis, and
    vertex colours in two halves so that its spin is visible.
    """
    import trimesh

    g = params.geometry
    length = g.L + g.L0 + 2.0 * g.Rw
    width = 2.0 * g.c - g.wheel_width - 0.1
    body = trimesh.creation.box(extents=(length, width, 0.3))
    body.apply_translation(((g.L - g.L0) / 2.0, 0.0, 0.15 + 0.5 * g.Rw))
    wheel = trimesh.creation.cylinder(radius=g.Rw, height=g.wheel_width, sections=24)
    wheel.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2.0, (1, 0, 0)))
    v = np.asarray(wheel.vertices)
    colors = np.where((v[:, 0] >= 0)[:, None], np.array([[70, 70, 70, 255]]), np.array([[200, 200, 200, 255]]))
    return {"body": body, "wheel": wheel, "wheel_colors": colors.astype(np.uint8)}


def model_meshes(model: Any, bodies: Sequence[str]) -> dict[str, Any]:
    """Visual meshes (trimesh, body frame) of the named MuJoCo bodies, from their visual geoms.

    Visual geoms are those that collide with nothing (contype = conaffinity = 0); a body with
    none uses all its geoms. Boxes, cylinders, spheres, capsules and ellipsoids are rebuilt with
    trimesh from ``geom_size``, placed by ``geom_pos`` / ``geom_quat``; vertex colours from
    ``geom_rgba``. Returns {body: trimesh.Trimesh} for the bodies found.
    """
    import trimesh

    out: dict[str, Any] = {}
    for b in bodies:
        try:
            bid = model.body(b).id
        except KeyError:
            continue
        gids = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid]
        vis = [g for g in gids if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0] or gids
        parts = []
        for g in vis:
            typ, size = int(model.geom_type[g]), model.geom_size[g]
            if typ == 6:  # box: half extents
                m = trimesh.creation.box(extents=2.0 * size)
            elif typ == 5:  # cylinder: radius, half length, axis z
                m = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
            elif typ == 2:
                m = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
            elif typ == 3:
                m = trimesh.creation.capsule(radius=size[0], height=2.0 * size[1])
            elif typ == 4:
                m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
                m.apply_scale(size)
            else:
                continue
            T = trimesh.transformations.quaternion_matrix(model.geom_quat[g])  # wxyz
            T[:3, 3] = model.geom_pos[g]
            m.apply_transform(T)
            v = np.asarray(m.vertices)
            rgba = (np.clip(model.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
            shade = np.where((v[:, 0] - model.geom_pos[g][0] >= 0)[:, None], 0.6, 1.0) if typ == 5 else np.ones((len(v), 1))
            col = np.concatenate([(rgba[None, :3] * shade).astype(np.uint8), np.full((len(v), 1), 255, np.uint8)], axis=1)
            m.visual.vertex_colors = col
            parts.append(m)
        if parts:
            out[b] = trimesh.util.concatenate(parts)
    return out


def model_terrain_mesh(model: Any, max_cells: int = 200) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, triangles) of a MuJoCo heightfield geom of the world body (at most
    ``max_cells`` per side, subsampled), or None if the ground is not a heightfield."""
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0 or int(model.geom_type[g]) != 1:
            continue
        h = int(model.geom_dataid[g])
        nr, nc = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        sx, sy, sz, _ = model.hfield_size[h]
        adr = int(model.hfield_adr[h]) if hasattr(model, "hfield_adr") else 0
        z = np.asarray(model.hfield_data[adr:adr + nr * nc]).reshape(nr, nc) * sz
        step = max(1, int(math.ceil(max(nr, nc) / max_cells)))
        z = z[::step, ::step]
        r, c = z.shape
        ys = np.linspace(-sy, sy, nr)[::step]
        xs = np.linspace(-sx, sx, nc)[::step]
        X, Y = np.meshgrid(xs, ys)
        off = model.geom_pos[g]
        v = np.stack([X.ravel() + off[0], Y.ravel() + off[1], z.ravel() + off[2]], axis=1)
        idx = np.arange(r * c).reshape(r, c)
        a, b, cc, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
        f = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)]).astype(np.uint32)
        return v, f
    return None


def _terrain_mesh(scenario: Scenario, cols_list: Sequence[Mapping[str, np.ndarray]], plant: Any) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the ground: the twin's heightfield if there is one, else a plane
    through the wheels' contact height (tilted for an ideal-plant incline)."""
    model = getattr(plant, "model", None)
    if model is not None:
        hf = model_terrain_mesh(model)
        if hf is not None:
            return hf
    xs = np.concatenate([c["truth.base.x"] for c in cols_list if len(c["t"])] or [np.zeros(1)])
    ys = np.concatenate([c["truth.base.y"] for c in cols_list if len(c["t"])] or [np.zeros(1)])
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    lo_x, hi_x = (float(xs.min()) - 5, float(xs.max()) + 5) if xs.size else (-5.0, 5.0)
    lo_y, hi_y = (float(ys.min()) - 5, float(ys.max()) + 5) if ys.size else (-5.0, 5.0)
    z = 0.0 if model is not None else -scenario.params.geometry.Rw  # the twin's plane is z = 0
    # the twin builds an incline by rotating gravity (world x, y lie on the slope): a plane
    slope = 0.0 if model is not None else math.tan(math.radians(scenario.spec.terrain.incline_deg))
    v = np.array([[lo_x, lo_y, z + slope * lo_x], [hi_x, lo_y, z + slope * hi_x],
                  [hi_x, hi_y, z + slope * hi_x], [lo_x, hi_y, z + slope * lo_x]])
    f = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    return v, f


def _quat_z(angle: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw quaternions of rotations about z."""
    h = 0.5 * np.asarray(angle, float)
    return np.stack([np.zeros_like(h), np.zeros_like(h), np.sin(h), np.cos(h)], axis=1)


def _quat_zy(yaw: np.ndarray, spin: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw of Rz(yaw) · Ry(spin)."""
    a, b = 0.5 * yaw, 0.5 * spin
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    # q = (0,0,sa,ca) ⊗ (0,sb,0,cb)
    x = -sa * sb
    y = ca * sb
    z = sa * cb
    w = ca * cb
    return np.stack([x, y, z, w], axis=1)


def _wheel_frames(cols: Mapping[str, np.ndarray], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """World heading (n, 6) of each wheel and its contact point (n, 6, 3)."""
    yaw = cols["truth.base.yaw"]
    steer = np.zeros((len(yaw), 6))
    steer[:, 0] = cols["meas.steer.FL"]
    steer[:, 1] = cols["meas.steer.FR"]
    heading = yaw[:, None] + steer
    p = _wheel_world_xy(cols, scenario)
    z = cols["truth.base.z"][:, None] - scenario.params.geometry.Rw
    contact = np.concatenate([p, np.broadcast_to(z, p.shape[:2])[..., None]], axis=-1)
    return heading, contact


def _forces_world(f_long: np.ndarray, f_lat: np.ndarray, f_n: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(n, 6, 3) world force vectors from per-wheel [long, lat, normal] (flat-ground approximation)."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * f_long - s * f_lat, s * f_long + c * f_lat, f_n], axis=-1)


def _lambda_per_wheel(cols: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """Estimated (long, lat) per wheel (n, 6) from λ̂; an axle's lateral λ is split by n̂ between its wheels."""
    if "ctrl.lambda_hat.long_FL" not in cols:
        return None
    n = len(cols["t"])
    lon = np.stack([cols[f"ctrl.lambda_hat.long_{w}"] for w in WHEELS], axis=1)
    lat = np.zeros((n, 6))
    if "ctrl.n_hat.FL" in cols:
        nh = np.stack([cols[f"ctrl.n_hat.{w}"] for w in WHEELS], axis=1)
    else:
        nh = np.ones((n, 6))
    with np.errstate(invalid="ignore", divide="ignore"):
        for axle, (a, b) in (("front", (0, 1)), ("centre", (2, 3))):
            tot = cols[f"ctrl.lambda_hat.lat_{axle}"]
            share = nh[:, a] / (nh[:, a] + nh[:, b])
            share = np.where(np.isfinite(share), share, 0.5)
            lat[:, a] = tot * share
            lat[:, b] = tot * (1 - share)
    return lon, lat


def _time_index(cols: Mapping[str, np.ndarray], rows: np.ndarray) -> list[Any]:
    import rerun as rr

    t_ns = np.round(cols["t"][rows] * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn("sim_time", duration=t_ns), rr.TimeColumn("step", sequence=rows.astype(np.int64))]


def _series_specs(prefix_variant: str | None) -> list[tuple[str, list[str], list[str]]]:
    """(entity, column names, series names) for the time-series plots."""
    sfx = f"/{prefix_variant}" if prefix_variant else ""
    tag = f"{prefix_variant} " if prefix_variant else ""
    specs: list[tuple[str, list[str], list[str]]] = []
    for w in WHEELS:
        specs.append((f"/plots/wheels/{w}/normal{sfx}", [f"ctrl.n_hat.{w}", f"truth.force.{w}.normal", f"truth.force_f.{w}.normal"],
                      [f"{tag}estimated", f"{tag}true", f"{tag}true filtered"]))
        specs.append((f"/plots/wheels/{w}/long{sfx}", [f"ctrl.lambda_hat.long_{w}", f"truth.force.{w}.long", f"truth.force_f.{w}.long"],
                      [f"{tag}estimated", f"{tag}true", f"{tag}true filtered"]))
        specs.append((f"/plots/wheels/{w}/lat{sfx}", [f"_lat_est_{w}", f"truth.force.{w}.lat", f"truth.force_f.{w}.lat"],
                      [f"{tag}estimated (axle λ̂ split by n̂)", f"{tag}true", f"{tag}true filtered"]))
    specs.append((f"/plots/axle_lat/front{sfx}", ["ctrl.lambda_hat.lat_front", "_lat_front_true"], [f"{tag}estimated", f"{tag}true (FL+FR)"]))
    specs.append((f"/plots/axle_lat/centre{sfx}", ["ctrl.lambda_hat.lat_centre", "_lat_centre_true"], [f"{tag}estimated", f"{tag}true (CL+CR)"]))
    specs.append((f"/plots/ratio/long{sfx}", [f"ratio.{w}.long" for w in WHEELS] + ["ratio_rms.long"], [f"{tag}{w}" for w in WHEELS] + [f"{tag}rms"]))
    specs.append((f"/plots/ratio/lat{sfx}", ["ratio.front.lat", "ratio.centre.lat", "ratio_rms.lat"],
                  [f"{tag}front axle", f"{tag}centre axle", f"{tag}rms"]))
    specs.append((f"/plots/utilization{sfx}", [f"util.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/slip/long{sfx}", [f"truth.slip.{w}.long" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/slip/lat{sfx}", [f"truth.slip.{w}.lat" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/torque/wheels{sfx}", [f"cmd.tau_wheels.{w}" for w in WHEELS], [f"{tag}{w}" for w in WHEELS]))
    specs.append((f"/plots/torque/par{sfx}", [f"ctrl.tau_par.{w}" for w in WHEELS], [f"{tag}τ_par {w}" for w in WHEELS]))
    specs.append((f"/plots/torque/W_tau_a{sfx}", [f"ctrl.W_tau_a.{w}" for w in WHEELS], [f"{tag}Wτa {w}" for w in WHEELS]))
    specs.append((f"/plots/torque/steer{sfx}", ["cmd.tau_steer.FL", "cmd.tau_steer.FR"], [f"{tag}FL", f"{tag}FR"]))
    specs.append((f"/plots/error/output{sfx}", ["ctrl.e.x", "ctrl.e.y", "e_norm"], [f"{tag}e_x", f"{tag}e_y", f"{tag}|e|"]))
    specs.append((f"/plots/control/v{sfx}", ["ctrl.v_eq.x", "ctrl.v_eq.y", "ctrl.v_s.x", "ctrl.v_s.y"],
                  [f"{tag}v_eq x", f"{tag}v_eq y", f"{tag}v_s x", f"{tag}v_s y"]))
    specs.append((f"/plots/observer/d_hat{sfx}", ["ctrl.d_hat.x", "ctrl.d_hat.y"], [f"{tag}d̂ x", f"{tag}d̂ y"]))
    return specs


def blueprint(variants: Sequence[str | None]) -> Any:
    """Default layout: the 3D scene beside tabs of time series; the time panel on ``sim_time``."""
    import rerun.blueprint as rrb

    def ts(origin: str, name: str) -> Any:
        return rrb.TimeSeriesView(origin=origin, name=name)

    force_tabs = []
    for axis, label in (("normal", "normal N"), ("long", "longitudinal F"), ("lat", "lateral F")):
        force_tabs.append(rrb.Grid(*[ts(f"/plots/wheels/{w}/{axis}", f"{w} {label}") for w in WHEELS],
                                   grid_columns=2, name=f"{label} per wheel"))
    force_tabs.append(rrb.Vertical(ts("/plots/axle_lat/front", "front axle lateral λ"),
                                   ts("/plots/axle_lat/centre", "centre axle lateral λ"), name="lateral per axle"))
    traction = rrb.Vertical(ts("/plots/ratio/long", "tractive ratio long F/N"), ts("/plots/ratio/lat", "tractive ratio lat F/N"),
                            ts("/plots/utilization", "friction utilisation F/(μN)"), ts("/plots/slip/long", "slip long [m/s]"),
                            ts("/plots/slip/lat", "slip lat [m/s]"), name="traction")
    control = rrb.Vertical(ts("/plots/error/output", "output error [m]"), ts("/plots/torque/wheels", "wheel torque τ [N m]"),
                           ts("/plots/torque/par", "τ_par [N m]"), ts("/plots/torque/W_tau_a", "Wτa [N m]"),
                           ts("/plots/torque/steer", "steering torque [N m]"), ts("/plots/control/v", "v_eq, v_s [m/s²]"),
                           ts("/plots/observer/d_hat", "observer d̂ [m/s²]"), name="control")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="scene"),
            rrb.Tabs(*force_tabs, traction, control),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


def write_rrd(path: str, scenario: Scenario, runs: Sequence[tuple[str | None, Mapping[str, np.ndarray]]],
              *, plant: Any = None, recording_id: str | None = None) -> str:
    """Write one Rerun recording with one or several runs overlaid (``compare``: one per variant).

    Returns the recording id. Every entity is sent with one ``send_columns`` call; the stream
    is closed (footer written) in a ``finally``.
    """
    import rerun as rr

    rid = recording_id or str(uuid.uuid4())
    rec = rr.RecordingStream("rovertrac", recording_id=rid)
    tmp = path + ".tmp"
    variants = [v for v, _ in runs]
    try:
        rec.save(tmp, default_blueprint=blueprint(variants))
        rec.send_recording_name(f"{scenario.name}" + (f" [{', '.join(v for v in variants if v)}]" if any(variants) else ""))
        meshes = rover_meshes(scenario.params)
        model = getattr(plant, "model", None)
        if model is not None:
            meshes["model"] = model_meshes(model, ["chassis", *[f"{w}_wheel" for w in WHEELS]])
        v, f = _terrain_mesh(scenario, [c for _, c in runs], plant)
        rec.log("/world/terrain", rr.Mesh3D(vertex_positions=v, triangle_indices=f, albedo_factor=(120, 110, 100, 255)),
                static=True)
        for k, (variant, cols) in enumerate(runs):
            _log_run(rec, scenario, variant, cols, meshes, _VARIANT_COLORS[k % len(_VARIANT_COLORS)])
    finally:
        rec.flush()
        rec.disconnect()
    os.replace(tmp, path)
    return rid


def _log_run(rec: Any, scenario: Scenario, variant: str | None, cols: Mapping[str, np.ndarray],
             meshes: Mapping[str, Any], color: tuple[int, int, int]) -> None:
    import rerun as rr

    n = len(cols["t"])
    base = f"/world/{variant}" if variant else "/world/run"
    if n == 0:
        return
    dec = scenario.spec.output.decimation
    rows = np.arange(0, n, dec)
    if rows[-1] != n - 1:
        rows = np.append(rows, n - 1)  # always keep the last step (divergence point)
    idx = _time_index(cols, rows)
    g = scenario.params.geometry
    # finite copies for the scene (a diverged last row must not poison transforms)
    def fin(a: np.ndarray) -> np.ndarray:
        return np.nan_to_num(np.asarray(a, float), nan=0.0, posinf=0.0, neginf=0.0)

    model = meshes.get("model") or {}
    if "vis.pos.chassis.x" in cols and "chassis" in model and all(f"{w}_wheel" in model for w in WHEELS):
        _log_model_rover(rec, base, cols, rows, idx, model)
    else:
        _log_simple_rover(rec, base, cols, rows, idx, meshes, color, g, fin)
    _log_rest(rec, scenario, base, variant, cols, rows, idx, color, fin)


def _log_model_rover(rec: Any, base: str, cols: Mapping[str, np.ndarray], rows: np.ndarray, idx: list[Any],
                     model: Mapping[str, Any]) -> None:
    """Chassis and wheels from the twin's own visual geoms, posed by its ``visual_poses()``."""
    import rerun as rr
    from scipy.spatial.transform import Rotation as R

    def pose(name: str) -> tuple[np.ndarray, np.ndarray]:
        p = np.stack([cols[f"vis.pos.{name}.{a}"][rows] for a in "xyz"], axis=1)
        q = np.stack([cols[f"vis.quat.{name}.{a}"][rows] for a in ("qx", "qy", "qz", "qw")], axis=1)  # xyzw
        bad = ~(np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5))
        p[bad] = 0.0
        q[bad] = (0.0, 0.0, 0.0, 1.0)
        return p, q

    pc, qc = pose("chassis")
    rc = R.from_quat(qc)
    rec.send_columns(f"{base}/rover", indexes=idx, columns=rr.Transform3D.columns(translation=pc, quaternion=qc))
    _mesh(rec, f"{base}/rover/body", model["chassis"])
    for w in WHEELS:
        pw, qw = pose(w)
        rel_p = rc.inv().apply(pw - pc)  # wheel pose in the chassis frame
        rel_q = (rc.inv() * R.from_quat(qw)).as_quat()
        rec.send_columns(f"{base}/rover/{w}", indexes=idx, columns=rr.Transform3D.columns(translation=rel_p, quaternion=rel_q))
        _mesh(rec, f"{base}/rover/{w}/tyre", model[f"{w}_wheel"])


def _mesh(rec: Any, entity: str, m: Any) -> None:
    import rerun as rr

    colors = getattr(m.visual, "vertex_colors", None)
    rec.log(entity, rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.faces, vertex_normals=m.vertex_normals,
                              vertex_colors=None if colors is None else np.asarray(colors)[:, :4]), static=True)


def _log_simple_rover(rec: Any, base: str, cols: Mapping[str, np.ndarray], rows: np.ndarray, idx: list[Any],
                      meshes: Mapping[str, Any], color: tuple[int, int, int], g: Any, fin: Any) -> None:
    """Box body and cylinder wheels from the parameter set, posed by the planar truth."""
    import rerun as rr

    n = len(cols["t"])
    body = meshes["body"]
    wheel = meshes["wheel"]
    rec.log(f"{base}/rover/body", rr.Mesh3D(vertex_positions=body.vertices, triangle_indices=body.faces,
                                            vertex_normals=body.vertex_normals, albedo_factor=(*color, 255)), static=True)
    x, y, z, yaw = (fin(cols[f"truth.base.{a}"][rows]) for a in ("x", "y", "z", "yaw"))
    rec.send_columns(f"{base}/rover", indexes=idx,
                     columns=rr.Transform3D.columns(translation=np.stack([x, y, z], axis=1), quaternion=_quat_z(yaw)))
    wxy = g.wheel_xy()
    # wheel spin angle: integral of the measured wheel rate (trapezoid), starting at 0
    t = cols["t"]
    for j, w in enumerate(WHEELS):
        rate = fin(cols[f"meas.wheel_rate.{w}"])
        ang = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))]) if n > 1 else np.zeros(1)
        steer = fin(cols[f"meas.steer.{w}"][rows]) if w in STEER else np.zeros(len(rows))
        rec.log(f"{base}/rover/{w}/tyre", rr.Mesh3D(vertex_positions=wheel.vertices, triangle_indices=wheel.faces,
                                                    vertex_normals=wheel.vertex_normals,
                                                    vertex_colors=meshes["wheel_colors"]), static=True)
        tr = np.tile([wxy[j, 0], wxy[j, 1], 0.0], (len(rows), 1))
        rec.send_columns(f"{base}/rover/{w}", indexes=idx,
                         columns=rr.Transform3D.columns(translation=tr, quaternion=_quat_zy(steer, ang[rows])))


def _log_rest(rec: Any, scenario: Scenario, base: str, variant: str | None, cols: Mapping[str, np.ndarray],
              rows: np.ndarray, idx: list[Any], color: tuple[int, int, int], fin: Any) -> None:
    """Paths, look-ahead points, force arrows and the time series."""
    import rerun as rr

    n = len(cols["t"])
    # paths (static): desired output, actual output, base origin
    strips, labels, colors = [], [], []
    for cx, cy, lab, colr in (("ctrl.y_d.x", "ctrl.y_d.y", "desired output y_d", (255, 255, 255)),
                              ("ctrl.y.x", "ctrl.y.y", "output y", color),
                              ("truth.base.x", "truth.base.y", "base origin", tuple(int(0.6 * c) for c in color))):
        if cx in cols:
            pts = np.stack([cols[cx], cols[cy], np.zeros(n)], axis=1)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts) >= 2:
                strips.append(pts)
                labels.append(lab)
                colors.append(colr)
    if strips:
        rec.log(f"{base}/paths", rr.LineStrips3D(strips, labels=labels, colors=colors, radii=0.02), static=True)
    # look-ahead points (actual, desired)
    if "ctrl.y.x" in cols and "ctrl.y_d.x" in cols:
        pts = np.stack([np.stack([fin(cols["ctrl.y.x"][rows]), fin(cols["ctrl.y.y"][rows]), np.zeros(len(rows))], axis=1),
                        np.stack([fin(cols["ctrl.y_d.x"][rows]), fin(cols["ctrl.y_d.y"][rows]), np.zeros(len(rows))], axis=1)],
                       axis=1).reshape(-1, 3)
        rec.send_columns(f"{base}/lookahead", indexes=idx,
                         columns=[*rr.Points3D.columns(positions=pts).partition(np.full(len(rows), 2)),
                                  *rr.Points3D.columns(colors=np.tile([[*color, 255], [255, 255, 255, 255]], (len(rows), 1)),
                                                       radii=np.full(2 * len(rows), 0.06)).partition(np.full(len(rows), 2))])
    # contact-force arrows, true and estimated (scale 1 m per 500 N)
    sub = {k: np.asarray(v)[rows] for k, v in cols.items() if v.dtype != object}
    heading, contact = _wheel_frames(sub, scenario)
    scale = 1.0 / 500.0
    fl = np.stack([sub[f"truth.force_f.{w}.long"] for w in WHEELS], axis=1)
    ft = np.stack([sub[f"truth.force_f.{w}.lat"] for w in WHEELS], axis=1)
    fn = np.stack([sub[f"truth.force_f.{w}.normal"] for w in WHEELS], axis=1)
    vec = fin(_forces_world(fl, ft, fn, heading)) * scale
    _send_arrows(rec, f"{base}/forces/true", idx, fin(contact), vec, (255, 80, 80, 255))
    est = _lambda_per_wheel(sub)
    if est is not None and "ctrl.n_hat.FL" in sub:
        nh = np.stack([sub[f"ctrl.n_hat.{w}"] for w in WHEELS], axis=1)
        vec = fin(_forces_world(est[0], est[1], nh, heading)) * scale
        _send_arrows(rec, f"{base}/forces/estimated", idx, fin(contact), vec, (80, 160, 255, 255))
    # time series
    extra = {}
    if "truth.force_f.FL.lat" in sub:
        extra["_lat_front_true"] = sub["truth.force_f.FL.lat"] + sub["truth.force_f.FR.lat"]
    if est is not None:
        for j, w in enumerate(WHEELS[:4]):  # the rear wheels have no lateral constraint (no λ)
            extra[f"_lat_est_{w}"] = est[1][:, j]
        extra["_lat_centre_true"] = sub["truth.force_f.CL.lat"] + sub["truth.force_f.CR.lat"]
    for entity, names, series in _series_specs(variant):
        have = [(c, s) for c, s in zip(names, series) if c in sub or c in extra]
        if not have:
            continue
        data = np.stack([sub[c] if c in sub else extra[c] for c, _ in have], axis=1)
        labels = [s for _, s in have]
        rec.log(entity, rr.SeriesLines(names=labels, colors=_series_colors(labels, color)), static=True)
        rec.send_columns(entity, indexes=idx, columns=rr.Scalars.columns(scalars=data))


def _series_colors(labels: Sequence[str], color: tuple[int, int, int]) -> list[tuple[int, int, int]]:
    """One hue per variant (its colour in the 3D scene), one shade per role: the estimate in the
    variant's colour, raw truth lighter, filtered truth darker; other groups a ramp of shades."""

    def mix(c: tuple[int, int, int], to: float, f: float) -> tuple[int, int, int]:
        return tuple(int(round(x + (to - x) * f)) for x in c)  # type: ignore[return-value]

    roles = []
    for s in labels:
        if "estimated" in s:
            roles.append(color)
        elif "true filtered" in s:
            roles.append(mix(color, 0.0, 0.45))
        elif s.endswith("true"):
            roles.append(mix(color, 255.0, 0.55))
        else:
            roles.append(None)
    if all(r is not None for r in roles):
        return roles  # type: ignore[return-value]
    k = len(labels)
    return [mix(color, 0.0, 0.5) if k == 1 else
            (mix(color, 0.0, 0.5 * (1 - 2 * i / (k - 1))) if i < (k - 1) / 2 else mix(color, 255.0, 0.6 * (2 * i / (k - 1) - 1)))
            for i in range(k)]


def _send_arrows(rec: Any, entity: str, idx: list[Any], origins: np.ndarray, vectors: np.ndarray,
                 color: tuple[int, int, int, int]) -> None:
    import rerun as rr

    m = origins.shape[0]
    rec.log(entity, rr.Arrows3D.from_fields(colors=[color], radii=[0.015]), static=True)
    rec.send_columns(entity, indexes=idx,
                     columns=rr.Arrows3D.columns(origins=origins.reshape(-1, 3), vectors=vectors.reshape(-1, 3)).partition(np.full(m, 6)))
