"""Settings of the MuJoCo twin (frozen, validated; errors name the field)."""

from __future__ import annotations

import math
import os
import stat
import struct
import zlib
from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from rovertrac.params import ParameterError

__all__ = ["TwinTerrain", "FrictionPatch", "SensorNoise", "TwinSettings", "MIN_CELL_CYLINDER_M",
           "MAX_HFIELD_SIDE", "MAX_HFIELD_FILE_BYTES", "heightfield_shape", "load_heightfield_npy"]

MIN_CELL_CYLINDER_M = 0.2  # [m] smallest heightfield cell for cylinder wheels (mujoco.md: 22% load ripple at 0.05 m)
MAX_HFIELD_SIDE = 2049  # samples per side of a heightfield (file or procedural): 2049^2 heights = 34 MB
MAX_HFIELD_FILE_BYTES = 64 << 20  # a heightfield file larger than 64 MiB is refused unread

_HF_KEY = "terrain.hfield_path"


def _hf_fail(why: str) -> ParameterError:
    return ParameterError(f"{_HF_KEY}: {why}")


def _read_regular_file(path: str, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; the type is checked on the open
    descriptor (O_NONBLOCK: a FIFO cannot block) before anything is read."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise _hf_fail(f"{os.path.basename(path)}: no such file") from None
    except OSError as e:
        raise _hf_fail(f"{os.path.basename(path)}: cannot open ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise _hf_fail(f"{os.path.basename(path)}: is a directory, not a heightfield file")
        if not stat.S_ISREG(st.st_mode):
            raise _hf_fail(f"{os.path.basename(path)}: not a regular file")
        if st.st_size > limit:
            raise _hf_fail(f"{os.path.basename(path)}: {st.st_size} bytes, more than the {limit} allowed")
        chunks, n = [], 0
        while n <= limit:
            b = os.read(fd, min(1 << 20, limit + 1 - n))
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > limit:
            raise _hf_fail(f"{os.path.basename(path)}: more than the {limit} bytes allowed")
        return b"".join(chunks)
    finally:
        os.close(fd)


def _side_ok(n: int) -> bool:
    return 2 <= n <= MAX_HFIELD_SIDE


def _png_shape(data: bytes, name: str) -> tuple[int, int]:
    """(nrow, ncol) of a PNG, checked chunk by chunk (CRC, IEND, the inflated size) before any
    decoding; the dimensions are read from IHDR and bounded first."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise _hf_fail(f"{name}: not a PNG file")
    pos, ihdr, idat, end = 8, None, [], False
    while pos + 12 <= len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        ctype = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc) != 4:
            raise _hf_fail(f"{name}: truncated PNG")
        if struct.unpack(">I", crc)[0] != zlib.crc32(ctype + body) & 0xFFFFFFFF:
            raise _hf_fail(f"{name}: corrupt PNG (bad CRC in a {ctype!r} chunk)")
        if ihdr is None:
            if ctype != b"IHDR" or length != 13:
                raise _hf_fail(f"{name}: corrupt PNG (no IHDR)")
            ncol, nrow, depth, color, _comp, _filt, interlace = struct.unpack(">IIBBBBB", body)
            if not (_side_ok(nrow) and _side_ok(ncol)):
                raise _hf_fail(f"{name}: {ncol} x {nrow} pixels; each side must be 2..{MAX_HFIELD_SIDE}")
            channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(color)
            if channels is None or depth not in (1, 2, 4, 8, 16) or interlace not in (0, 1):
                raise _hf_fail(f"{name}: unsupported PNG format (colour type {color}, bit depth {depth})")
            ihdr = (nrow, ncol, channels * depth, interlace)
        elif ctype == b"IDAT":
            idat.append(body)
        elif ctype == b"IEND":
            end = True
            break
        pos += 12 + length
    if ihdr is None or not end or not idat:
        raise _hf_fail(f"{name}: truncated PNG")
    nrow, ncol, bits, interlace = ihdr
    raw = nrow * (1 + (ncol * bits + 7) // 8)
    bound = raw if interlace == 0 else 2 * raw + 7 * nrow
    d = zlib.decompressobj()
    try:
        out = d.decompress(b"".join(idat), bound + 1)
    except zlib.error:
        raise _hf_fail(f"{name}: corrupt PNG image data") from None
    if (interlace == 0 and len(out) != raw) or len(out) > bound or not d.eof:
        raise _hf_fail(f"{name}: corrupt PNG image data (size does not match {ncol} x {nrow})")
    return nrow, ncol


def _npy_header(data: bytes, name: str) -> tuple[tuple[int, ...], np.dtype, int]:
    import io

    fh = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise ValueError(f"version {version}")
    except (ValueError, SyntaxError, TypeError, OverflowError) as e:
        raise _hf_fail(f"{name}: not a readable .npy file ({' '.join(str(e).split())[:80]})") from None
    return tuple(shape), dtype, fh.tell()


def heightfield_shape(path: str) -> tuple[int, int]:
    """(nrow, ncol) of a ``.png`` or ``.npy`` heightfield file, checked without decoding it.

    Refused with :class:`ParameterError` (``terrain.hfield_path: ...``, naming the file by its base
    name only): a missing file, anything but a regular file (a directory, a FIFO: checked on
    the descriptor before reading), more than :data:`MAX_HFIELD_FILE_BYTES`, a side outside
    2..:data:`MAX_HFIELD_SIDE` (read from the PNG IHDR / the NPY header), a truncated or corrupt
    PNG, an NPY that is not a plain 2-D numeric array (pickled object arrays are refused) or
    whose data is shorter or longer than its header says.
    """
    name = os.path.basename(path)
    data = _read_regular_file(path, MAX_HFIELD_FILE_BYTES)
    if path.lower().endswith(".png"):
        return _png_shape(data, name)
    if not path.lower().endswith(".npy"):
        raise _hf_fail(f"{name}: must be a .png or .npy file")
    shape, dtype, offset = _npy_header(data, name)
    if dtype.hasobject or dtype.kind not in "biuf" or dtype.fields is not None:
        raise _hf_fail(f"{name}: holds {dtype} values; a heightfield needs plain numbers (pickled data is never loaded)")
    if len(shape) != 2 or not (_side_ok(shape[0]) and _side_ok(shape[1])):
        raise _hf_fail(f"{name}: shape {shape}; it must be 2-D with each side 2..{MAX_HFIELD_SIDE}")
    need = offset + shape[0] * shape[1] * dtype.itemsize
    if len(data) != need:
        raise _hf_fail(f"{name}: {'truncated' if len(data) < need else 'trailing data'} ({len(data)} bytes, the header says {need})")
    return int(shape[0]), int(shape[1])


def load_heightfield_npy(path: str) -> np.ndarray:
    """(nrow, ncol) [m] finite heights of an ``.npy`` file checked by :func:`heightfield_shape`
    (``np.load`` with ``allow_pickle=False``, from the bytes already read)."""
    import io

    heightfield_shape(path)
    data = _read_regular_file(path, MAX_HFIELD_FILE_BYTES)
    try:
        h = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise _hf_fail(f"{os.path.basename(path)}: not a readable .npy file ({' '.join(str(e).split())[:80]})") from None
    h = np.asarray(h, dtype=float)
    if h.ndim != 2 or not np.all(np.isfinite(h)):
        raise _hf_fail(f"{os.path.basename(path)}: must hold a finite 2-D array")
    return h


def _chk(cond: bool, name: str, why: str) -> None:
    if not cond:
        raise ParameterError(f"{name}: {why}")


def _fin(x: float) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class TwinTerrain:
    """Ground of the twin.

    ``kind``:
      * ``"flat"``: a plane at z = 0;
      * ``"incline"``: a plane of slope ``incline_deg``, uphill towards the world heading
        ``incline_heading_deg`` (0 = +x). Built as the flat plane with gravity rotated by the
        slope (exactly equivalent for a rigid plane through the origin); world x, y are then
        coordinates on the slope;
      * ``"heightfield"``: from ``hfield_path`` (``.png``: grey levels scaled to
        ``amplitude_m``; ``.npy``: heights in metres) spanning ``size_m`` square, or, without a
        path, a seeded procedural terrain (``seed``, ``size_m``, ``cell_m``, ``amplitude_m``,
        ``flat_radius_m`` around the start pose).

    ``wheel_collision`` ``"cylinder"`` (default, the true wheel) or ``"capsule"`` (rounded
    wheel; needed on heightfield cells finer than 0.2 m, mujoco.md).
    """

    kind: Literal["flat", "incline", "heightfield"] = "flat"
    incline_deg: float = 0.0  # [deg] slope angle (kind "incline")
    incline_heading_deg: float = 0.0  # [deg] world heading of the uphill direction
    hfield_path: str | None = None  # PNG or NPY heights (kind "heightfield")
    seed: int = 0  # procedural terrain seed
    size_m: float = 16.0  # [m] side of the square heightfield
    cell_m: float = 0.25  # [m] procedural cell size
    amplitude_m: float = 0.05  # [m] peak-to-peak height (procedural and PNG)
    flat_radius_m: float = 2.0  # [m] flat disc around the origin (procedural)
    wheel_collision: Literal["cylinder", "capsule"] = "cylinder"
    settle_s: float = 1.0  # [s] heightfield: set down at rest (wheels braked) before t = 0 (Twin._set_down); 0: dropped

    def __post_init__(self) -> None:
        _chk(self.kind in ("flat", "incline", "heightfield"), "terrain.kind", f"must be flat, incline or heightfield, got {self.kind!r}")
        _chk(self.wheel_collision in ("cylinder", "capsule"), "terrain.wheel_collision", f"must be cylinder or capsule, got {self.wheel_collision!r}")
        for n in ("incline_deg", "incline_heading_deg", "size_m", "cell_m", "amplitude_m", "flat_radius_m", "settle_s"):
            _chk(_fin(getattr(self, n)), f"terrain.{n}", f"must be a finite number, got {getattr(self, n)!r}")
        _chk(0.0 <= self.incline_deg < 60.0, "terrain.incline_deg", "must be in [0, 60)")
        _chk(self.size_m > 0, "terrain.size_m", "must be > 0")
        _chk(self.cell_m > 0, "terrain.cell_m", "must be > 0")
        _chk(self.amplitude_m >= 0, "terrain.amplitude_m", "must be >= 0")
        _chk(self.flat_radius_m >= 0, "terrain.flat_radius_m", "must be >= 0")
        _chk(0.0 <= self.settle_s <= 60.0, "terrain.settle_s", "must be in [0, 60]")
        _chk(isinstance(self.seed, int) and not isinstance(self.seed, bool), "terrain.seed", "must be an int")
        if self.hfield_path is not None:
            _chk(str(self.hfield_path).lower().endswith((".png", ".npy")), "terrain.hfield_path", "must be a .png or .npy file")
        _chk(self.seed >= 0, "terrain.seed", "must be >= 0")
        if self.kind == "heightfield" and self.hfield_path is None:
            n = self.size_m / self.cell_m
            _chk(abs(n - round(n)) < 1e-9 and round(n) >= 2, "terrain.cell_m", "must divide size_m into >= 2 cells")
            _chk(round(n) + 1 <= MAX_HFIELD_SIDE, "terrain.cell_m",
                 f"size_m / cell_m = {round(n)} cells; at most {MAX_HFIELD_SIDE - 1} per side")
            if self.wheel_collision == "cylinder":
                _chk(self.cell_m >= MIN_CELL_CYLINDER_M - 1e-12, "terrain.cell_m",
                     f"{self.cell_m} m cells with cylinder wheels give multi-contact load ripple (mujoco.md); "
                     f"use cell_m >= {MIN_CELL_CYLINDER_M} or wheel_collision='capsule'")


@dataclass(frozen=True)
class FrictionPatch:
    """Axis-aligned rectangle of the ground (world x, y [m]) with its own wheel-frame coefficients.

    A contact whose point lies inside uses (mu_long, mu_lat) instead of the wheel's
    ``params.friction``; later patches win where they overlap.
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    mu_long: float  # [-] > 0
    mu_lat: float  # [-] >= 0

    def __post_init__(self) -> None:
        for f in fields(self):
            _chk(_fin(getattr(self, f.name)), f"friction_patches.{f.name}", "must be a finite number")
        _chk(self.x_min < self.x_max, "friction_patches.x_min", "must be < x_max")
        _chk(self.y_min < self.y_max, "friction_patches.y_min", "must be < y_max")
        _chk(0 < self.mu_long <= 10, "friction_patches.mu_long", "must be in (0, 10]")
        _chk(0 <= self.mu_lat <= 10, "friction_patches.mu_lat", "must be in [0, 10]")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviation of zero-mean Gaussian noise per measurement channel (0 = exact)."""

    base_xy: float = 0.0  # [m]
    yaw: float = 0.0  # [rad]
    base_vel_xy: float = 0.0  # [m/s]
    yaw_rate: float = 0.0  # [rad/s]
    wheel_angle: float = 0.0  # [rad]
    wheel_rate: float = 0.0  # [rad/s]
    steer_angle: float = 0.0  # [rad]
    steer_rate: float = 0.0  # [rad/s]
    gyro: float = 0.0  # [rad/s]
    accel: float = 0.0  # [m/s^2]

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            _chk(_fin(v) and v >= 0, f"noise.{f.name}", f"must be a finite number >= 0, got {v!r}")

    def any(self) -> bool:
        return any(getattr(self, f.name) > 0 for f in fields(self))


@dataclass(frozen=True)
class TwinSettings:
    """Everything about a twin run that is not a rover parameter.

    Attributes
    ----------
    dt_s : physics step [s].
    cone : ``"box"`` (exact |f_long| <= mu_long N, |f_lat| <= mu_lat N, the thesis' "Scaled Box"),
        ``"elliptic"`` or ``"pyramidal"`` (diamond), all in the wheel frame.
    terrain : :class:`TwinTerrain`.
    friction_patches : rectangles with their own coefficients.
    rolling_resistance : [-] coefficient c_rr; a torque -c_rr N Rw tanh(ω / 0.01) on each spin joint.
    noise : :class:`SensorNoise`.
    delay_steps : control delay [steps]: the torque given to ``step`` acts ``delay_steps`` steps later.
    seed : seed of the sensor-noise generator.
    truth_filter_s : [s] window of the moving average of ``Truth.force_wheel_filtered`` (0 = off).
    steer_actuation : ``"port"`` (Remark 5.8, 7 inputs) or ``"both"`` (Ch. 4, 8 inputs).
    zcm : [m] chassis CoM height above the axle plane; overrides ``params.geometry.zcm`` if set.
    initial_qhat : (11,) q̂ (3.32) start pose (x, y, yaw, wheel spins, steering); ``None`` = home.
    rear_lateral_force_N : [N] constant force on each rear wheel along its lateral axis, applied at
        the contact point (the Ch. 4/6 disturbance "as an applied force"; positive to port).
    wheel_contact : ``"tread"`` (default): the centre and rear wheels touch in ``TREAD_SLICES`` soft
        contact points across their width, each on the lowest point of the wheel's circle in its
        slice, together as stiff as one MuJoCo cylinder contact, so the load spreads over the tread
        and its centre of pressure moves smoothly with roll (sil/twin/override.py); the steered
        front wheels touch at one point under the steering axis, as with ``"steered"``.
        ``"steered"`` (the default before ``"tread"``): the contacts of the steered (front) wheels are moved
        along the axle onto the wheel's mid-plane, one point under the steering axis, as the
        thesis' rigid wheel (Appendix A); the other wheels keep MuJoCo's own contact points.
        ``"centre"``: all six wheels touch at their mid-plane. ``"rims"``: MuJoCo's own points
        everywhere (a cylinder on a plane touches at its two rims, w apart), which adds a
        Coulomb steering scrub torque mu_long N w / 2 per steered wheel that neither the
        thesis' model nor its controller has (sil/twin/override.py; docs/scenarios.md, case 2).
    wheel_torque_limit_Nm : [N m] peak torque of each wheel motor (the commanded torque is clipped
        to ± this), or ``None``: the motors give any torque.
    soil : :class:`sil.twin.soil.SoilSettings` or ``None`` (rigid ground, box friction: the default).
    """

    dt_s: float = 0.001
    cone: Literal["box", "elliptic", "pyramidal"] = "box"
    terrain: TwinTerrain = field(default_factory=TwinTerrain)
    friction_patches: tuple[FrictionPatch, ...] = ()
    rolling_resistance: float = 0.0
    noise: SensorNoise = field(default_factory=SensorNoise)
    delay_steps: int = 0
    seed: int = 0
    truth_filter_s: float = 0.03
    steer_actuation: Literal["port", "both"] = "port"
    zcm: float | None = None
    initial_qhat: tuple[float, ...] | None = None
    rear_lateral_force_N: float = 0.0
    wheel_contact: Literal["tread", "steered", "centre", "rims"] = "tread"
    wheel_torque_limit_Nm: float | None = None
    soil: object | None = None  # sil.twin.soil.SoilSettings (model "bekker": Wong–Reece soil under the wheels)

    def __post_init__(self) -> None:
        _chk(_fin(self.dt_s) and 1e-5 <= self.dt_s <= 0.01, "twin.dt_s", f"must be in [1e-5, 0.01] s, got {self.dt_s!r}")
        _chk(self.cone in ("box", "elliptic", "pyramidal"), "twin.cone", f"must be box, elliptic or pyramidal, got {self.cone!r}")
        _chk(isinstance(self.terrain, TwinTerrain), "twin.terrain", "must be a TwinTerrain")
        object.__setattr__(self, "friction_patches", tuple(self.friction_patches))
        for p in self.friction_patches:
            _chk(isinstance(p, FrictionPatch), "twin.friction_patches", "entries must be FrictionPatch")
        _chk(_fin(self.rolling_resistance) and 0 <= self.rolling_resistance <= 1, "twin.rolling_resistance", "must be in [0, 1]")
        _chk(isinstance(self.noise, SensorNoise), "twin.noise", "must be a SensorNoise")
        _chk(isinstance(self.delay_steps, int) and not isinstance(self.delay_steps, bool) and 0 <= self.delay_steps <= 10000,
             "twin.delay_steps", "must be an int in [0, 10000]")
        _chk(isinstance(self.seed, int) and not isinstance(self.seed, bool), "twin.seed", "must be an int")
        _chk(_fin(self.truth_filter_s) and 0 <= self.truth_filter_s <= 10, "twin.truth_filter_s", "must be in [0, 10] s")
        _chk(self.steer_actuation in ("port", "both"), "twin.steer_actuation", f"must be port or both, got {self.steer_actuation!r}")
        if self.zcm is not None:
            _chk(_fin(self.zcm) and abs(self.zcm) <= 2.0, "twin.zcm", "must be a finite number with |zcm| <= 2 m")
        if self.initial_qhat is not None:
            q = np.asarray(self.initial_qhat, dtype=float)
            _chk(q.shape == (11,) and bool(np.all(np.isfinite(q))), "twin.initial_qhat", "needs 11 finite values (q̂ of (3.32))")
            object.__setattr__(self, "initial_qhat", tuple(float(v) for v in q))
        _chk(_fin(self.rear_lateral_force_N), "twin.rear_lateral_force_N", "must be finite")
        _chk(self.wheel_contact in ("tread", "steered", "centre", "rims"), "twin.wheel_contact",
             f"must be tread, steered, centre or rims, got {self.wheel_contact!r}")
        if self.wheel_torque_limit_Nm is not None:
            _chk(_fin(self.wheel_torque_limit_Nm) and self.wheel_torque_limit_Nm > 0, "twin.wheel_torque_limit_Nm",
                 f"must be > 0 N m or None, got {self.wheel_torque_limit_Nm!r}")
