"""C path of the override step (``_cstep.c``); pure Python stays the reference.

The mujoco wheel ships its C headers (``mujoco/include``) and ``libmujoco.so``; ``MjModel._address``
and ``MjData._address`` give the raw pointers. The shared object is the extension that
``setup.py`` built at install time against the headers and library of the MuJoCo wheel pinned in
``[build-system] requires``; its build record (``_cstep.build.json``) names that version, and a
run-time MuJoCo of another version does not load it (the step inlines MuJoCo internals, below).
Where no (fresh, matching) extension is installed, the developer fallback compiles the source at
first use against the run-time MuJoCo, cached under ``$XDG_CACHE_HOME/rovertrac`` (default
``~/.cache/rovertrac``) keyed by the source and the MuJoCo version (:mod:`rovertrac._cbuild`).
If neither applies, :func:`load` returns ``None`` and the twin uses :mod:`sil.twin.override`;
:func:`unavailable_reason` and :func:`origin` say why and which.

Per call: ``rt_hold`` runs a control hold (up to ``n`` physics steps with the torques held,
recording every step's wheel forces into the truth ring, stopping where the Ackermann quartic is
due for a refit); ``rt_readout`` writes the truth of the last step and of the last hold into one
block laid out as :data:`READOUT`. ``Twin._py_readout`` is the numpy reference of that block.
``rt_sensors`` (:class:`CSensors`) writes the controller's measurement (``Twin.sensors`` before its
noise) in the buffer layout of ``rovertrac.measurement.ARRAY_SLICES``; ``Twin._sensors_py`` is its
reference.

``_cstep.c`` inlines MuJoCo's ``mj_step1`` (the fused step), which is MuJoCo-internal and may
change between releases. The C path is therefore used only with the MuJoCo versions it has been
tested against (:data:`TESTED_MUJOCO`: ``tests/test_twin_friction.py`` checks the C step bitwise
against ``mj_step``); any other version falls back to the Python path, and
:func:`unavailable_reason` says why.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

import mujoco
import numpy as np

from rovertrac import _cbuild

__all__ = ["load", "COverride", "CSensors", "TESTED_MUJOCO", "READOUT", "READOUT_SLICES", "READOUT_SIZE", "unavailable_reason",
           "origin"]

# MuJoCo releases whose mj_step1 the fused C step reproduces bitwise (tests/test_twin_friction.py);
# pyproject.toml pins mujoco to this range.
TESTED_MUJOCO = frozenset({"4.0.1", "4.1.0"})

_SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_cstep.c")


class _Struct(ctypes.Structure):
    _fields_ = [("geom_wheel", ctypes.c_void_p), ("geom_sign", ctypes.c_void_p), ("wheel_body", ctypes.c_void_p),
                ("mu_long", ctypes.c_void_p), ("mu_lat", ctypes.c_void_p), ("patches", ctypes.c_void_p),
                ("wheel_normal", ctypes.c_void_p), ("mu_tiny", ctypes.c_double), ("nw", ctypes.c_int),
                ("box", ctypes.c_int), ("npatch", ctypes.c_int), ("track_normals", ctypes.c_int),
                ("edit", ctypes.c_int), ("fused", ctypes.c_int), ("centre", ctypes.c_int),
                ("tread", ctypes.c_int), ("kmax", ctypes.c_int), ("nslice", ctypes.c_void_p), ("offsets", ctypes.c_void_p),
                ("radius", ctypes.c_double), ("margin", ctypes.c_double), ("soften", ctypes.c_double),
                ("soil", ctypes.c_void_p)]


class _Soil(ctypes.Structure):  # rt_soil_t
    _fields_ = [("nw", ctypes.c_int), ("wheel_body", ctypes.c_void_p), ("geom_wheel", ctypes.c_void_p),
                ("root", ctypes.c_int), ("r", ctypes.c_double), ("b", ctypes.c_double), ("g", ctypes.c_double),
                ("nsoil", ctypes.c_int), ("soils", ctypes.c_void_p), ("base", ctypes.c_int), ("npatch", ctypes.c_int),
                ("patches", ctypes.c_void_p), ("nq", ctypes.c_int), ("gl_u", ctypes.c_void_p), ("gl_w", ctypes.c_void_p),
                ("zp", ctypes.c_void_p), ("nx", ctypes.c_int), ("ny", ctypes.c_int), ("x0", ctypes.c_double),
                ("y0", ctypes.c_double), ("cell", ctypes.c_double), ("pressed", ctypes.c_void_p), ("memory", ctypes.c_int),
                ("add", ctypes.c_int), ("v_eps", ctypes.c_double), ("v_dir", ctypes.c_double), ("beta0", ctypes.c_double),
                ("press_behind", ctypes.c_double), ("press_dz", ctypes.c_double), ("on_soil", ctypes.c_void_p),
                ("force", ctypes.c_void_p), ("slip_vel", ctypes.c_void_p), ("axes", ctypes.c_void_p),
                ("cols", ctypes.c_void_p), ("wrench", ctypes.c_void_p)]


SOIL_ROW = 14  # RT_SOIL_NP: doubles per soil in rt_soil_t.soils (soil_row)
SOIL_QMAX = 64  # RT_SOIL_QMAX: at most this many Gauss–Legendre nodes per piece


class _Truth(ctypes.Structure):
    _fields_ = [("sens_adr", ctypes.c_void_p), ("force", ctypes.c_void_p), ("ring", ctypes.c_void_p),
                ("ring_sum", ctypes.c_void_p), ("ring_state", ctypes.c_void_p), ("ring_n", ctypes.c_int), ("root", ctypes.c_int), ("flat", ctypes.c_int),
                ("susp_adr", ctypes.c_void_p), ("steer_adr", ctypes.c_void_p), ("chassis", ctypes.c_int)]


class _Hold(ctypes.Structure):
    _fields_ = [("u", ctypes.c_void_p), ("ack", ctypes.c_void_p), ("t_start", ctypes.c_void_p), ("lim", ctypes.c_double),
                ("nu", ctypes.c_int), ("steer_fl", ctypes.c_int)]


class _Sens(ctypes.Structure):  # rt_sens_t
    _fields_ = [("idx", ctypes.c_void_p), ("susp_ref", ctypes.c_void_p), ("n", ctypes.c_int), ("roll_pitch", ctypes.c_int),
                ("susp", ctypes.c_int), ("g", ctypes.c_double * 3)]


class _Ctx(ctypes.Structure):
    _fields_ = [("m", ctypes.c_void_p), ("d", ctypes.c_void_p), ("o", ctypes.c_void_p), ("t", ctypes.c_void_p),
                ("trec", ctypes.c_void_p), ("h", ctypes.c_void_p), ("out", ctypes.c_void_p)]


# The truth readout of rt_readout, in its order: (name, shape) for the six wheels FL..RR.
READOUT = (("force", (6, 3)), ("force_filtered", (6, 3)), ("slip", (6, 2)), ("in_contact", (6,)),
           ("wheel_axes", (6, 3, 3)), ("base_pose", (4,)), ("susp", (6,)), ("steer", (2,)),
           ("hold_first", (6, 3)), ("hold_mean", (6, 3)), ("contact_mask", (1,)))
READOUT_SLICES = {}
_o = 0
for _name, _shape in READOUT:
    _n = int(np.prod(_shape))
    READOUT_SLICES[_name] = (slice(_o, _o + _n), _shape)
    _o += _n
READOUT_SIZE = _o
del _o, _n, _name, _shape


def _compile() -> str | None:
    """The shared object of ``_cstep.c`` against this MuJoCo (built and cached by rovertrac._cbuild), or None."""
    mjdir = os.path.dirname(mujoco.__file__)
    libs = sorted(glob.glob(os.path.join(mjdir, "libmujoco.so*")))
    inc = os.path.join(mjdir, "include")
    if not libs or not os.path.isdir(inc):
        return None
    return _cbuild.build(_SRC, "cstep", cflags=("-I", inc), ldflags=(libs[-1], f"-Wl,-rpath,{mjdir}"),
                         extra_key=mujoco.__version__)


def unavailable_reason() -> str | None:
    """Why the C path is not used (``None`` when it is: the version is tested, it is not disabled and a
    shared object was found or compiled)."""
    if os.environ.get(_cbuild.ENV_NO_C):
        return f"{_cbuild.ENV_NO_C} is set"
    if mujoco.__version__ not in TESTED_MUJOCO:
        return (f"mujoco {mujoco.__version__} is not among the versions the C step is tested against "
                f"({', '.join(sorted(TESTED_MUJOCO))})")
    path, why = _find()
    return None if path is not None else why


@functools.cache
def _find() -> tuple[str | None, str]:
    """(path of the shared object, its origin) or (None, why not): the installed extension when it
    was built from this source against this MuJoCo, else the source compiled at first use."""
    path, info = _cbuild.built(_SRC)
    if path is not None and info.get("mujoco") != mujoco.__version__:
        info = (f"the installed {os.path.basename(path)} was built against mujoco {info.get('mujoco')}, "
                f"this is {mujoco.__version__}")
        path = None
    if path is not None:
        return path, f"extension (mujoco {mujoco.__version__})"
    if _cbuild.compiler() is None:
        return None, f"{info}, and no C compiler found ($CC, cc, gcc)"
    path = _compile()
    if path is None:
        return None, f"{info}, and compiling {os.path.basename(_SRC)} failed"
    return path, f"compiled at first use: {info}"


def origin() -> str | None:
    """Where the loaded step comes from (``"extension (mujoco X)"`` or ``"compiled at first use: <why>"``),
    or None when the Python step runs (:func:`unavailable_reason` then says why)."""
    return _find()[1] if load() is not None else None


@functools.cache
def _lib():
    """The loaded shared object (found or compiled once per process), or None."""
    path = None if unavailable_reason() is not None else _find()[0]
    lib = None
    if path is not None:
        lib = ctypes.CDLL(path)
        for fn in (lib.rt_step, lib.rt_forward, lib.rt_override):
            fn.restype = None
        lib.rt_override.restype = ctypes.c_int
        lib.rt_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        lib.rt_record.restype = None
        lib.rt_record.argtypes = [ctypes.c_void_p] * 3
        lib.rt_forward.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.rt_override.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.rt_hold.restype = ctypes.c_int
        lib.rt_hold.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_int]
        lib.rt_readout.restype = ctypes.c_int
        lib.rt_readout.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int, ctypes.c_void_p]
        for fn in (lib.rt_hold_ctx, lib.rt_readout_ctx):
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.rt_sensors.restype = None
        lib.rt_sensors.argtypes = [ctypes.c_void_p] * 4
        lib.rt_soil_compute.restype = None
        lib.rt_soil_compute.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.rt_soil_apply.restype = ctypes.c_int
        lib.rt_soil_apply.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.rt_soil_law.restype = None
        lib.rt_soil_law.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 5
    return lib


class COverride:
    """The C twin of :class:`sil.twin.override.ContactOverride` for one (model, data) pair."""

    def __init__(self, lib, py_override, m: mujoco.MjModel, d: mujoco.MjData, truth: dict,
                 edit: bool = True, fused: bool | None = None, hold: dict | None = None, soil: "CSoil | None" = None) -> None:
        o = py_override
        self._lib = lib
        self._keep = [np.ascontiguousarray(o.geom_wheel, dtype=np.int32), np.ascontiguousarray(o.geom_sign, dtype=float),
                      np.ascontiguousarray(o.wheel_body, dtype=np.int32), np.ascontiguousarray(o.mu_long, dtype=float),
                      np.ascontiguousarray(o.mu_lat, dtype=float), np.ascontiguousarray(o.patches, dtype=float).reshape(-1, 6),
                      np.ascontiguousarray(o.tread_offsets, dtype=float), np.ascontiguousarray(o.tread_slices, dtype=np.int32)]
        self.wheel_normal = o.wheel_normal  # shared (nw, 3) float64 array, written by C
        from sil.twin.override import MU_TINY, TREAD_MARGIN, TREAD_SOFTENING

        # the fused step1 (edit before the single constraint build) needs no sleeping, no thread pool
        can_fuse = not (int(m.opt.enableflags) & int(mujoco.mjtEnableBit.mjENBL_SLEEP)) and not d.threadpool
        self.fused = can_fuse if fused is None else (bool(fused) and can_fuse)
        self._s = _Struct(*(a.ctypes.data for a in self._keep[:6]), o.wheel_normal.ctypes.data, MU_TINY, len(self._keep[2]),
                          int(o.box), int(self._keep[5].shape[0]), int(o.track_normals), int(edit), int(self.fused),
                          sum(1 << i for i, c in enumerate(o.centre_contact) if c),
                          sum(1 << i for i, k in enumerate(o.tread_slices) if k > 0), int(self._keep[6].shape[1]),
                          self._keep[7].ctypes.data, self._keep[6].ctypes.data, float(o.wheel_radius), TREAD_MARGIN, TREAD_SOFTENING,
                          soil.pointer if soil is not None else None)
        self._soil = soil  # kept alive with the struct that points at it
        self._ps = ctypes.addressof(self._s)
        self._m, self._d = m, d
        self._pm, self._pd = m._address, d._address
        # truth buffers are owned by the Twin (numpy arrays, contiguous, float64 / int32)
        self._tk = [np.ascontiguousarray(truth["sens_adr"], dtype=np.int32),
                    np.ascontiguousarray(truth.get("susp_adr", np.zeros(6)), dtype=np.int32),
                    np.ascontiguousarray(truth.get("steer_adr", np.zeros(2)), dtype=np.int32)]
        for k, dt in (("force", np.float64), ("ring", np.float64), ("ring_sum", np.float64), ("ring_state", np.int32)):
            a = truth[k]
            assert a.dtype == dt and a.flags.c_contiguous, k
        self._t = _Truth(self._tk[0].ctypes.data, truth["force"].ctypes.data, truth["ring"].ctypes.data,
                         truth["ring_sum"].ctypes.data, truth["ring_state"].ctypes.data, int(truth["ring_n"]), int(truth["root"]), int(truth["flat"]),
                         self._tk[1].ctypes.data, self._tk[2].ctypes.data, int(truth.get("chassis", 0)))
        self._pt = ctypes.addressof(self._t)
        # hold inputs (owned by the Twin): u (8,) torques, ack [centre, step], t_start (1,)
        self._hk = None
        self._ph = None
        if hold is not None:
            for k in ("u", "ack", "t_start"):
                a = hold[k]
                assert a.dtype == np.float64 and a.flags.c_contiguous, k
            self._hk = hold
            lim = hold.get("lim")
            self._h = _Hold(hold["u"].ctypes.data, hold["ack"].ctypes.data, hold["t_start"].ctypes.data,
                            float(lim) if lim is not None else 0.0, int(m.nu), int(hold["steer_fl"]))
            self._ph = ctypes.addressof(self._h)
        self.readout_buf = np.zeros(READOUT_SIZE)
        rec = self._pt if hold is not None and hold.get("record") else None
        self._ctx = _Ctx(self._pm, self._pd, self._ps, self._pt, rec, self._ph, self.readout_buf.ctypes.data)
        self._pctx = ctypes.addressof(self._ctx)
        self._rt_hold, self._rt_readout = lib.rt_hold_ctx, lib.rt_readout_ctx
        self._rt_step = lib.rt_step

    def step(self, nstep: int = 1, record: bool = False) -> None:
        self._rt_step(self._pm, self._pd, self._ps, self._pt if record else None, nstep)

    def hold(self, nstep: int) -> int:
        """Up to ``nstep`` steps with the held inputs (``rt_hold``; every step recorded if ``hold["record"]``):
        the steps taken, -1 if a torque is not finite."""
        return self._rt_hold(self._pctx, nstep)

    def readout(self, nhold: int = 0) -> int:
        """Fill :attr:`readout_buf` (layout :data:`READOUT`); returns the records the hold fields cover."""
        return self._rt_readout(self._pctx, nhold)

    def record(self) -> None:
        self._lib.rt_record(self._pd, self._ps, self._pt)

    def forward(self) -> None:
        self._lib.rt_forward(self._pm, self._pd, self._ps)

    def apply(self) -> int:
        return self._lib.rt_override(self._pm, self._pd, self._ps)


class CSensors:
    """The C twin of ``Twin._sensors_py`` (``rt_sensors``) for one (model, data) pair: each call writes
    :attr:`buf`, the Measurement's buffer (``n`` values gathered from ``qpos | qvel | sensordata |
    actuator_force`` by ``idx``, roll and pitch at ``roll_pitch``, the suspension at ``susp`` less
    ``susp_ref``), then the yaw of the free joint in (-pi, pi] and the yaw rate."""

    def __init__(self, lib, m: mujoco.MjModel, d: mujoco.MjData, idx: np.ndarray, susp_ref: np.ndarray,
                 g_unit: tuple[float, float, float], roll_pitch: int, susp: int) -> None:
        n = len(idx)
        if int(np.max(idx)) >= m.nq + m.nv + m.nsensordata + m.nu or int(np.min(idx)) < 0:
            raise ValueError("a sensor index is outside qpos | qvel | sensordata | actuator_force")
        self._keep = (np.ascontiguousarray(idx, dtype=np.int32), np.ascontiguousarray(susp_ref, dtype=float).reshape(6))
        self._s = _Sens(self._keep[0].ctypes.data, self._keep[1].ctypes.data, n, int(roll_pitch), int(susp),
                        (ctypes.c_double * 3)(*g_unit))
        self.buf = np.zeros(n + 2)
        self._m, self._d = m, d  # the pointers below stay valid while these live
        self._args = (m._address, d._address, ctypes.addressof(self._s), self.buf.ctypes.data)
        self._fn = lib.rt_sensors

    def read(self) -> None:
        """Fill :attr:`buf` from the data's current state."""
        self._fn(*self._args)


def soil_row(soil) -> list[float]:
    """The :data:`SOIL_ROW` doubles of one ``SoilParams`` for ``rt_soil_t.soils`` (the wheel width ``b`` in kc/b + kφ
    is the caller's: the row is completed by :class:`CSoil`)."""
    from rovertrac.terramechanics import side_wall_coefficients

    d1, d2 = side_wall_coefficients(soil)
    return [soil.n, 0.0, soil.c, soil.tan_phi, soil.K, soil.k_lat, soil.c1, soil.c2, soil.k_elastic, soil.damping,
            d1, d2, soil.rho, 0.0]


class CSoil:
    """The C twin of :class:`sil.twin.soil.SoilContact`'s step (``rt_soil_*``): a ``rt_soil_t`` that
    points at the contact's own numpy arrays (rut grid, last presses, outputs), which C writes; they
    are written in place by both paths and never replaced (``SoilContact.reset`` zeroes the grid)."""

    def __init__(self, lib, contact, press_behind_cells: float, press_dz: float) -> None:
        """``contact``: a :class:`sil.twin.soil.SoilContact`; ``press_behind_cells``, ``press_dz``: its
        module's ``PRESS_BEHIND_CELLS`` and ``PRESS_DZ`` (passed in: this module does not import it)."""
        from rovertrac import terramechanics as tm

        c, st, g = contact, contact.settings, contact.grid
        self._lib = lib
        soils: list = []  # distinct SoilParams, by identity (the Python path groups the law by identity too)

        def index(sp) -> int:
            if sp is None:
                return -1
            for i, x in enumerate(soils):
                if x is sp:
                    return i
            soils.append(sp)
            return len(soils) - 1

        base = index(st.soil if st.everywhere else None)
        patches = [(p.x_min, p.x_max, p.y_min, p.y_max, float(index(p.soil))) for p in st.patches]
        rows = []
        for sp in soils:
            row = soil_row(sp)
            row[1] = sp.kb(c.b)
            rows.append(row)
        if tm.N_NODES > SOIL_QMAX:
            raise ValueError(f"terramechanics.N_NODES {tm.N_NODES} > {SOIL_QMAX} (RT_SOIL_QMAX of _cstep.c)")
        assert g.zp.dtype == np.float32 and g.zp.flags.c_contiguous
        for a in (c._pressed, c.force, c.slip_vel, c.axes, c.cols, c.wrench):
            assert a.dtype == np.float64 and a.flags.c_contiguous
        assert c.on_soil.dtype == np.bool_ and c.on_soil.itemsize == 1
        self._keep = [np.ascontiguousarray(c.wheel_body, dtype=np.int32), np.ascontiguousarray(c.geom_wheel, dtype=np.int32),
                      np.ascontiguousarray(rows, dtype=float).reshape(-1, SOIL_ROW),
                      np.ascontiguousarray(patches, dtype=float).reshape(-1, 5),
                      np.ascontiguousarray(tm._U, dtype=float), np.ascontiguousarray(tm._UW, dtype=float), c]
        k = self._keep
        self.struct = _Soil(len(k[0]), k[0].ctypes.data, k[1].ctypes.data, int(c._root), c.r, c.b, c.g, len(rows),
                            k[2].ctypes.data, base, len(patches), k[3].ctypes.data, tm.N_NODES, k[4].ctypes.data,
                            k[5].ctypes.data, g.zp.ctypes.data, g.nx, g.ny, g.x0, g.y0, g.cell, c._pressed.ctypes.data,
                            1, 0, tm.V_EPS, tm.V_DIR, tm.BETA0, float(press_behind_cells), float(press_dz),
                            c.on_soil.ctypes.data, c.force.ctypes.data, c.slip_vel.ctypes.data, c.axes.ctypes.data,
                            c.cols.ctypes.data, c.wrench.ctypes.data)
        self.pointer = ctypes.addressof(self.struct)
        self._compute, self._apply = lib.rt_soil_compute, lib.rt_soil_apply

    def compute(self, d: mujoco.MjData) -> None:
        self._compute(d._address, self.pointer)

    def apply(self, d: mujoco.MjData) -> int:
        return self._apply(d._address, self.pointer)

    def law(self, isoil: int, z: np.ndarray, s: np.ndarray, tan_beta: np.ndarray, zp: np.ndarray | None = None) -> np.ndarray:
        """(k, 7) W, DP, T, Fy, θ1, θm, Rc of the C law (``rt_soil_law``) for soil ``isoil`` of the table:
        the counterpart of ``terramechanics.wheel_forces`` (tests)."""
        from rovertrac.terramechanics import N_NODES

        z, s, tb = (np.ascontiguousarray(a, dtype=float) for a in (z, s, tan_beta))
        out = np.zeros((len(z), 7))
        zpa = None if zp is None else np.ascontiguousarray(zp, dtype=float).reshape(len(z), 2 * N_NODES)
        self._lib.rt_soil_law(self.pointer, int(isoil), len(z), z.ctypes.data, s.ctypes.data, tb.ctypes.data,
                              None if zpa is None else zpa.ctypes.data, out.ctypes.data)
        return out


def load():
    """The compiled library, or ``None`` (no compiler, an untested MuJoCo version, or ``ROVERTRAC_NO_C`` set)."""
    return _lib()
