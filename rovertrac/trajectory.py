"""Desired trajectories: forward-speed and steering profiles → y_d, ẏ_d, ÿ_d (thesis Remark 3.3).

The desired configuration path is integrated through the Q1 kinematics ``q̇ = N(q) η``
(3.45) (:func:`rovertrac.model.tracking.null_basis`), ``η = [ψ̇p, δ̇p]``, from an initial
configuration ``q̂_d(0)``; the desired output is the look-ahead point (3.46) along it
(:mod:`rovertrac.model.output`): ``y_d = h(q)``, ``ẏ_d = F η`` (3.21), ``ÿ_d = F η̇ + w``
(3.22). The rover only moves forward (Assumption 3.8): a profile whose speed is negative
anywhere is rejected.

Profiles (the SIL's YAML schema uses exactly these keys)
---------------------------------------------------------
``speed`` [m/s] is the forward speed of the body origin (the middle of the centre axle), so
``ψ̇p = speed / a(δp)`` with ``a = (Rw/L)(L cos δp + c sin δp)`` from rows 1-2 of (3.45).

``speed_segments``: a list of mappings run back to back from ``t = 0`` (speed ``v0_mps`` at
0, default 0); after the last one the speed is held. ``τ`` is the time since the segment's
start, ``v_s`` the speed at its start:

* ``{"kind": "const_accel", "duration_s": T, "accel_mps2": a}``: ``v = v_s + a τ``
  (Ch. 4: 0.18 m/s² for 100 s; Ch. 5: 0.3 for 8 s, -0.05 for 5 s, 0.05 for 10 s).
* ``{"kind": "hold", "duration_s": T}``: constant speed.
* ``{"kind": "sin_growing", "duration_s": T, "gain_mps2_per_s": g, "period_s": P}``:
  acceleration ``g τ sin(2π τ / P)``, i.e. periodic acceleration/deceleration of growing
  amplitude (the shape of (5.77), thesis-errata item 6). Needs a start speed high enough to
  stay forward.
* ``{"kind": "sin2_speed", "duration_s": T, "gain_mps_per_s": g, "period_s": P}``:
  ``v = v_s + g τ sin²(π τ / P)``, the literal reading of the printed (5.77)
  "0.4 t sin(4π t/30)²" (g = 0.4, P = 7.5 s); its speed returns to ``v_s`` every P.

``steer_segments``: a list of trapezoidal steering-rate commands ("trapezoidal velocity
profile", §5.5), in time order and not overlapping; the port steering angle starts at
``q̂_d(0)[δp]`` and each command adds its angle:

* ``{"kind": "trapezoid", "t_start_s": t0, "rise_s": tr, "hold_s": th, "fall_s": tf,
  "angle_rad": Δ}`` or the same with ``"rate_rad_s": r`` instead of ``angle_rad``: δ̇p
  rises linearly from 0 to ``r`` in ``tr``, holds ``th``, falls back to 0 in ``tf``;
  ``Δ = r (th + (tr + tf)/2)``; signed, positive to port. ``tr, tf > 0`` (ÿ_d must exist).
  Ch. 4: commands at 10 s and 40 s; Ch. 5: one fast command at 40 s.

Bad input raises :class:`TrajectoryError` naming the segment and key.

Sampling
--------
:meth:`DesiredTrajectory.sample` evaluates a C² piecewise quintic Hermite interpolant of the
grid values (y_d, ẏ_d, ÿ_d), exact at the grid nodes; segment boundaries are grid nodes and
ÿ_d jumps there as the profile's acceleration does. The grid is integrated in blocks of
:data:`BLOCK_SEGMENTS` intervals when they are first sampled and at most :data:`CACHE_BLOCKS`
are kept, so a trajectory's memory is its grid times (8 bytes per node) plus a few blocks
(about 1 MB each), whatever its length; the profiles are checked over the whole grid when it
is built.
"""

from __future__ import annotations

import bisect
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.model.full import ackermann
from rovertrac.model.kinematics import drive_speed, spins_at_yaw
from rovertrac.model.output import decoupling_matrix, drift_w, look_ahead
from rovertrac.model.tracking import NQ, Q_DELTA_P, inclusion, q1_velocity, theta_of
from rovertrac.params import RoverParams

__all__ = ["TrajectoryError", "DesiredTrajectory", "build_trajectory", "check_trajectory", "thesis_qhat0", "qhat_from_pose", "SPEED_KINDS", "STEER_KINDS"]

SPEED_KINDS = ("const_accel", "hold", "sin_growing", "sin2_speed")
STEER_KINDS = ("trapezoid",)
_SPEED_KEYS = {
    "const_accel": ("duration_s", "accel_mps2"),
    "hold": ("duration_s",),
    "sin_growing": ("duration_s", "gain_mps2_per_s", "period_s"),
    "sin2_speed": ("duration_s", "gain_mps_per_s", "period_s"),
}
_BACKWARD = "the look-ahead output (3.46) is non-minimum-phase when driving backwards (Assumption 3.8, Fig. 3.2)"


class TrajectoryError(ValueError):
    """A profile is invalid; the message names the segment and key."""


# ---- profile segments ------------------------------------------------------------------


def _num(seg: Mapping[str, Any], key: str, where: str, lo: float | None = None, strict: bool = False) -> float:
    if key not in seg:
        raise TrajectoryError(f"{where}: missing key {key!r}")
    v = seg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise TrajectoryError(f"{where}.{key}: expected a finite number, got {v!r}")
    v = float(v)
    if lo is not None and (v < lo or (strict and v == lo)):
        raise TrajectoryError(f"{where}.{key}: must be {'>' if strict else '>='} {lo}, got {v!r}")
    return v


def _check_keys(seg: Any, allowed: Sequence[str], where: str) -> None:
    if not isinstance(seg, Mapping):
        raise TrajectoryError(f"{where}: expected a mapping, got {type(seg).__name__}")
    extra = [k for k in seg if k != "kind" and k not in allowed]
    if extra:
        raise TrajectoryError(f"{where}.{extra[0]}: unknown key (allowed: kind, {', '.join(allowed)})")


@dataclass(frozen=True)
class _SpeedSeg:
    kind: str
    t0: float
    T: float
    v0: float
    a: float = 0.0  # const_accel [m/s^2]
    g: float = 0.0  # sin gains
    w: float = 0.0  # [rad/s]
    where: str = ""

    def eval(self, t: float) -> tuple[float, float]:
        """(speed [m/s], acceleration [m/s^2]) at absolute time t (formula extended past the ends)."""
        tau = t - self.t0
        if self.kind == "const_accel":
            return self.v0 + self.a * tau, self.a
        if self.kind == "hold":
            return self.v0, 0.0
        if self.kind == "sin_growing":
            w, g = self.w, self.g
            s, c = math.sin(w * tau), math.cos(w * tau)
            return self.v0 + g * (s - w * tau * c) / (w * w), g * tau * s  # ∫ g τ sin(wτ) dτ
        # sin2_speed: v = v0 + g τ sin²(w τ), w = π/P
        s, c = math.sin(self.w * tau), math.cos(self.w * tau)
        return self.v0 + self.g * tau * s * s, self.g * (s * s + 2.0 * self.w * tau * s * c)


def _segment_list(segs: Any, name: str, kinds: tuple[str, ...], what: str):
    """Yield (where, segment, kind) of a list of segment mappings, refusing what is not one
    (``name`` is the key, e.g. "speed_segments"; ``what`` names the kind in messages)."""
    if not isinstance(segs, Sequence) or isinstance(segs, (str, bytes)):
        raise TrajectoryError(f"{name}: expected a list of mappings")
    for i, seg in enumerate(segs):
        where = f"{name}[{i}]"
        if not isinstance(seg, Mapping):
            raise TrajectoryError(f"{where}: expected a mapping, got {type(seg).__name__}")
        kind = seg.get("kind")
        if kind not in kinds:
            raise TrajectoryError(f"{where}.kind: unknown {what} segment kind {kind!r} (known: {', '.join(kinds)})")
        yield where, seg, kind


def _speed_segments(segs: Sequence[Mapping[str, Any]], v0: float) -> list[_SpeedSeg]:
    out: list[_SpeedSeg] = []
    t, v = 0.0, v0
    for where, seg, kind in _segment_list(segs, "speed_segments", SPEED_KINDS, "speed"):
        _check_keys(seg, _SPEED_KEYS[kind], f"{where} ({kind})")
        T = _num(seg, "duration_s", where, 0.0, strict=True)
        if kind == "const_accel":
            s = _SpeedSeg(kind, t, T, v, a=_num(seg, "accel_mps2", where), where=where)
        elif kind == "hold":
            s = _SpeedSeg(kind, t, T, v, where=where)
        elif kind == "sin_growing":
            P = _num(seg, "period_s", where, 0.0, strict=True)
            s = _SpeedSeg(kind, t, T, v, g=_num(seg, "gain_mps2_per_s", where), w=2.0 * math.pi / P, where=where)
        else:
            P = _num(seg, "period_s", where, 0.0, strict=True)
            s = _SpeedSeg(kind, t, T, v, g=_num(seg, "gain_mps_per_s", where), w=math.pi / P, where=where)
        out.append(s)
        t += T
        v = s.eval(t)[0]
    out.append(_SpeedSeg("hold", t, math.inf, v, where="(hold after the last speed segment)"))
    return out


@dataclass(frozen=True)
class _SteerSeg:
    t0: float
    tr: float
    th: float
    tf: float
    r: float  # peak rate [rad/s]
    where: str

    @property
    def t_end(self) -> float:
        return self.t0 + self.tr + self.th + self.tf

    @property
    def angle(self) -> float:
        return self.r * (self.th + 0.5 * (self.tr + self.tf))

    def corners(self) -> tuple[float, float, float, float]:
        return (self.t0, self.t0 + self.tr, self.t0 + self.tr + self.th, self.t_end)

    def eval(self, t: float, piece: int) -> tuple[float, float, float]:
        """(angle change, rate, rate of rate) at t on trapezoid piece 0..4 (before, rise, hold, fall, after)."""
        r, tr, th, tf = self.r, self.tr, self.th, self.tf
        if piece == 0:
            return 0.0, 0.0, 0.0
        if piece == 1:
            tau = t - self.t0
            return 0.5 * r * tau * tau / tr, r * tau / tr, r / tr
        if piece == 2:
            tau = t - self.t0 - tr
            return 0.5 * r * tr + r * tau, r, 0.0
        if piece == 3:
            tau = t - self.t0 - tr - th
            return 0.5 * r * tr + r * th + r * tau - 0.5 * r * tau * tau / tf, r - r * tau / tf, -r / tf
        return self.angle, 0.0, 0.0


def _steer_segments(segs: Sequence[Mapping[str, Any]]) -> list[_SteerSeg]:
    out: list[_SteerSeg] = []
    for where, seg, kind in _segment_list(segs, "steer_segments", STEER_KINDS, "steering"):
        _check_keys(seg, ("t_start_s", "rise_s", "hold_s", "fall_s", "angle_rad", "rate_rad_s"), f"{where} ({kind})")
        t0 = _num(seg, "t_start_s", where, 0.0)
        tr = _num(seg, "rise_s", where, 0.0, strict=True)
        th = _num(seg, "hold_s", where, 0.0)
        tf = _num(seg, "fall_s", where, 0.0, strict=True)
        has_a, has_r = "angle_rad" in seg, "rate_rad_s" in seg
        if has_a == has_r:
            raise TrajectoryError(f"{where}: give exactly one of 'angle_rad' or 'rate_rad_s'")
        if has_a:
            r = _num(seg, "angle_rad", where) / (th + 0.5 * (tr + tf))
        else:
            r = _num(seg, "rate_rad_s", where)
        s = _SteerSeg(t0, tr, th, tf, r, where)
        if out and t0 < out[-1].t_end - 1e-12:
            raise TrajectoryError(f"{where}.t_start_s: starts at {t0} s, before {out[-1].where} ends at {out[-1].t_end} s "
                                  "(commands must be in time order and not overlap)")
        out.append(s)
    return out


# ---- initial configurations -------------------------------------------------------------


def qhat_from_pose(params: RoverParams, x: float, y: float, yaw: float, delta_p: float = 0.0) -> np.ndarray:
    """A q̂ (11,) at body pose (x [m], y [m], yaw [rad]) and port steering ``delta_p`` [rad] that
    satisfies the holonomic constraints (3.34), (3.41) with zero integration constants
    (Assumption 3.7): ψ1 = ψ3 = -c θ / Rw, ψ2 = ψ4 = c θ / Rw, other wheel angles 0."""
    g = params.geometry
    psi1, psi2 = spins_at_yaw(g.c / g.Rw, 0.0, 0.0, yaw)  # (3.41) about a zero mean
    q = np.array([x, y, 0.0, psi1, psi2, 0.0, delta_p])
    return inclusion(params, q)


def thesis_qhat0(params: RoverParams) -> np.ndarray:
    """§4.5.1: ``q̂_d(0) = [-L - l, -c, 0...]`` so that ``y_d(0) = 0``."""
    g = params.geometry
    return qhat_from_pose(params, -g.L - g.l, -g.c, 0.0)


def _q_of_qhat(params: RoverParams, qhat0: np.ndarray) -> np.ndarray:
    qh = np.array(qhat0, dtype=float)
    if qh.shape != (11,) or not np.all(np.isfinite(qh)):
        raise TrajectoryError(f"qhat0: expected 11 finite numbers [xb yb θ ψs δs ψ1 ψ2 ψ3 ψ4 ψp δp], got shape {qh.shape}")
    q = np.array([qh[0], qh[1], qh[3], qh[5], qh[6], qh[9], qh[10]])
    back = inclusion(params, q)
    bad = np.abs(back - qh) > 1e-9 * (1.0 + np.abs(qh))
    if np.any(bad):
        names = ("xb", "yb", "theta", "psi_s", "delta_s", "psi_1", "psi_2", "psi_3", "psi_4", "psi_p", "delta_p")
        k = int(np.argmax(bad))
        raise TrajectoryError(
            f"qhat0[{names[k]}]: violates the holonomic constraints (3.34)/(3.41) with zero constants (Assumption 3.7): "
            f"got {qh[k]!r}, the constraints give {back[k]!r}; build it with qhat_from_pose()")
    return q


# ---- the trajectory ---------------------------------------------------------------------

BLOCK_SEGMENTS = 1024  # grid intervals per block of the piecewise interpolant
CACHE_BLOCKS = 3  # blocks held at a time (the current one and the two last used)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class _Profile:
    """η(t) of the profiles (3.45): the forward speed and steering segments on the geometry."""

    __slots__ = ("params", "g", "sp", "sp_starts", "st", "st_corners", "delta0", "_cprof")

    def __init__(self, params: RoverParams, sp: list[_SpeedSeg], st: list[_SteerSeg], delta0: float) -> None:
        self.params, self.g = params, params.geometry
        self.sp, self.sp_starts, self.st, self.delta0 = sp, [s.t0 for s in sp], st, delta0
        self.st_corners = [(s, s.corners()) for s in st]  # each segment's corners, once (the same sums)
        self._cprof: np.ndarray | None = None

    def c_layout(self, fma: int) -> np.ndarray:
        """The profile as ``rc_traj_block`` of ``_ccontrol.c`` reads it (``prof``): the geometry,
        δp(0), the segments' numbers and the trapezoids' corners as this profile holds them."""
        if self._cprof is None or self._cprof[7] != fma:
            g = self.g
            kinds = {k: float(i) for i, k in enumerate(SPEED_KINDS)}
            vals = [g.Rw, g.L, g.c, g.l, self.delta0, float(len(self.sp)), float(len(self.st)), float(fma)]
            for s in self.sp:
                vals += [kinds[s.kind], s.t0, s.v0, s.a, s.g, s.w]
            for s, c in self.st_corners:
                vals += [s.t0, s.tr, s.th, s.tf, s.r, *c]
            self._cprof = np.array(vals, dtype=float)
        return self._cprof

    def speed(self, t: float, mid: float) -> tuple[float, float, str]:
        s = self.sp[bisect.bisect_right(self.sp_starts, mid) - 1]
        v, a = s.eval(t)
        return v, a, s.where

    def steer(self, t: float, mid: float) -> tuple[float, float, float, str]:
        d, dd, ddd, where = self.delta0, 0.0, 0.0, ""
        for s, c in self.st_corners:
            piece = 0 if mid < c[0] else 1 if mid < c[1] else 2 if mid < c[2] else 3 if mid < c[3] else 4
            a, b, cc = s.eval(t, piece)
            d += a
            dd += b
            ddd += cc
            if piece >= 1:
                where = s.where  # the latest command that has started
        return d, dd, ddd, where

    def checked(self, t: float, mid: float) -> tuple[float, float, float, float, float, float, float]:
        """(v, a, δp, δ̇p, δ̈p, av, ∂av/∂δp) at t using the segments active at time ``mid``, where
        av = (Rw/L)(L cos δp + c sin δp) is the body speed per ψ̇p (rows 1-2 of (3.45),
        :func:`rovertrac.model.kinematics.drive_speed`); raises :class:`TrajectoryError` where the
        body cannot move forward."""
        g = self.g
        v, a, wv = self.speed(t, mid)
        d, dd, ddd, wd = self.steer(t, mid)
        if v < -1e-9:
            raise TrajectoryError(f"{wv}: the forward speed becomes negative ({v:.6g} m/s at t = {t:.6g} s); {_BACKWARD}")
        av, dav = drive_speed(g.Rw / g.L, g.L, g.c, math.sin(d), math.cos(d))
        if abs(d) >= 0.5 * math.pi or av <= 1e-3 * g.Rw:
            raise TrajectoryError(f"{wd or 'qhat0[delta_p]'}: port steering {d:.6g} rad at t = {t:.6g} s is out of range "
                                  "(needs |δp| < π/2 and L cos δp + c sin δp > 0 for forward motion, (3.45))")
        return v, a, d, dd, ddd, av, dav

    def eta_at(self, t: float, mid: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(η, η̇, speed, δp) at t using the segments active at time ``mid``."""
        v, a, d, dd, ddd, av, dav = self.checked(t, mid)
        dav = dav * dd  # d(av)/dt
        eta = np.array((v / av, dd))
        eta_dot = np.array(((a * av - v * dav) / (av * av), ddd))
        return eta, eta_dot, v, d


def _rk4(p: _Profile, tn: np.ndarray, k: int, q: np.ndarray, eta_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of q̇ = N(q) η(t) (3.45) over [t_k, t_k+1] from q with η(t_k) = ``eta_r``: (q at
    t_k+1, η̇ at t_k+1 from the left)."""
    params = p.params
    t = float(tn[k])
    t1 = float(tn[k + 1])
    h = t1 - t
    tm = t + 0.5 * h
    em = p.eta_at(tm, tm)[0]
    e1, left, _, _ = p.eta_at(t1, tm)
    x = q.tolist()
    k1 = q1_velocity(params, x, eta_r)  # q̇ = N(q) η (3.45)
    k2 = q1_velocity(params, [a + 0.5 * h * b for a, b in zip(x, k1)], em)
    k3 = q1_velocity(params, [a + 0.5 * h * b for a, b in zip(x, k2)], em)
    k4 = q1_velocity(params, [a + h * b for a, b in zip(x, k3)], e1)
    return np.array([a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]), left


# ---- the C core of the integration (rc_traj_block, rc_traj_check of rovertrac/_ccontrol.c) -----------


def _c_core() -> tuple[Any, int] | None:
    """(the controller's C library, numpy's matmul rounding) when the C integration reproduces the
    reference here, else None (:func:`compiled_reason` says why)."""
    return _core_and_reason()[0]


def compiled_reason() -> str | None:
    """Why a trajectory built now would integrate in Python (None: in C)."""
    return _core_and_reason()[1]


def _core_and_reason() -> tuple[tuple[Any, int] | None, str | None]:
    """(:func:`_c_core`, :func:`compiled_reason`): ``ROVERTRAC_NO_C``, no C core
    (:func:`rovertrac.ccontrol.load`), or a numpy whose 2x2 matrix-vector product rounds neither
    way ``_ccontrol.c`` knows."""
    from rovertrac import ccontrol  # the shared object is the controller core's (imported when first needed)

    lib, why = ccontrol.load()
    if lib is None:
        return None, why
    fma = _matmul_rounding(lib)
    if fma is None:
        return None, "numpy's 2x2 products round neither way the C core knows"
    return (lib, fma), None


_MATMUL: dict[int, int | None] = {}


def _matmul_rounding(lib: Any) -> int | None:
    """How this numpy rounds ``F @ e`` for a (2, 2) F and a (2,) e (the reference's (3.21), (3.22) and
    drift_w): 1 as fma(F00, e0, F01 e1) per row (OpenBLAS with FMA kernels), 0 as F00 e0 + F01 e1,
    None as neither; probed once on 64 fixed products (:func:`_probe`; about a third of them tell the two apart)."""
    key = id(lib)
    if key not in _MATMUL:
        probes = [(np.array([[_probe(i, 0), _probe(i, 1)], [_probe(i, 2), _probe(i, 3)]]),
                   np.array([_probe(i, 4), _probe(i, 5)])) for i in range(64)]
        o = np.empty(2)
        found = None
        for mode in (1, 0):
            ok = True
            for F, e in probes:
                lib.rc_matvec2(mode, F.ctypes.data, e.ctypes.data, o.ctypes.data)
                if not np.array_equal(o, F @ e):
                    ok = False
                    break
            if ok:
                found = mode
                break
        _MATMUL[key] = found
    return _MATMUL[key]


def _probe(i: int, j: int) -> float:
    """The j-th number of probe i of :func:`_matmul_rounding`: signs and magnitudes over six decades,
    from math alone (numpy.random costs 8 ms of start-up)."""
    return math.sin(1.0 + 2.718281828 * i + 1.414213562 * j * (i + 1)) * 10.0 ** ((7 * i + 3 * j) % 7 - 3)


def _c_block(core: tuple[Any, int], p: "_Profile", tn: np.ndarray, k0: int, k1: int, q: np.ndarray,
             left: np.ndarray | None) -> tuple["_Block", np.ndarray, np.ndarray] | None:
    """:func:`_build_block` by ``rc_traj_block`` (the same numbers), or None where the reference decides."""
    lib, fma = core
    m = k1 - k0 + 1
    prof = p.c_layout(fma)
    tn = np.ascontiguousarray(tn, dtype=float)
    qq = np.array(q, dtype=float)
    lf = np.zeros(2) if left is None else np.array(left, dtype=float)
    Q, ETA, V, Y, YD, YDD = np.empty((m, NQ)), np.empty((m, 2)), np.empty(m), np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
    coef = np.empty((max(m - 1, 0), 32))
    if lib.rc_traj_block(prof.ctypes.data, tn.ctypes.data, tn.size, k0, k1, qq.ctypes.data, lf.ctypes.data,
                         0 if left is None else 1, Q.ctypes.data, ETA.ctypes.data, V.ctypes.data, Y.ctypes.data,
                         YD.ctypes.data, YDD.ctypes.data, coef.ctypes.data):
        return None
    return _Block(tn[k0:k1].tolist(), list(map(tuple, coef.tolist())), Q, ETA, V, Y, YD, YDD), qq, (lf if m > 1 else left)


def _mid_right(tn: np.ndarray, k: int) -> float:
    """The time whose segments give node k's right limits (the last node takes its left limit;
    η is continuous, speed and steering rate are; only η̇ jumps at the corners)."""
    t = float(tn[k])
    return 0.5 * (t + tn[k + 1]) if k < tn.size - 1 else 0.5 * (tn[k - 1] + t)


class _Block:
    """Nodes k0..k1 (k1 included) of the grid: their values and the interpolant of the
    intervals k0..k1-1."""

    __slots__ = ("nodes", "coef", "Q", "eta", "speed", "y", "yd", "ydd")

    def __init__(self, nodes, coef, Q, eta, speed, y, yd, ydd) -> None:
        self.nodes, self.coef, self.Q, self.eta, self.speed, self.y, self.yd, self.ydd = nodes, coef, Q, eta, speed, y, yd, ydd


def _build_block(p: _Profile, tn: np.ndarray, k0: int, k1: int, q: np.ndarray, left: np.ndarray | None,
                 core: tuple[Any, int] | None = None) -> tuple[_Block, np.ndarray, np.ndarray]:
    """Integrate nodes k0..k1 from q at node k0 (``left``: η̇ there from the left, None at t = 0).
    Returns the block and (q, left) at node k1 (the start of the next block). ``core``
    (:func:`_c_core`): by ``rc_traj_block``, which gives the same numbers, where it can."""
    if core is not None:
        out = _c_block(core, p, tn, k0, k1, q, left)
        if out is not None:
            return out
    params = p.params
    m = k1 - k0 + 1
    Q = np.empty((m, NQ))
    ETA = np.empty((m, 2))
    V = np.empty(m)
    Y = np.empty((m, 2))
    YD = np.empty((m, 2))
    YDD_R = np.empty((m, 2))  # right limit at the node (start of the next interval)
    YDD_L = np.empty((m, 2))  # left limit (end of the previous interval)
    Q[0] = q
    for i in range(m):
        k = k0 + i
        eta_r, etad_r, v, _ = p.eta_at(float(tn[k]), _mid_right(tn, k))
        F = decoupling_matrix(params, q)
        w = drift_w(params, q, eta_r)  # (3.20)
        ETA[i] = eta_r
        V[i] = v
        Y[i] = look_ahead(params, q)  # (3.46)
        YD[i] = F @ eta_r  # (3.21)
        YDD_R[i] = F @ etad_r + w  # (3.22)
        YDD_L[i] = YDD_R[i] if left is None else F @ left + w  # (3.22), left limit
        if i == m - 1:
            break
        q, left = _rk4(p, tn, k, q, eta_r)
        Q[i + 1] = q
    coef = []
    for i in range(m - 1):
        k = k0 + i
        h = float(tn[k + 1] - tn[k])
        cx = _quintic(h, Y[i, 0], YD[i, 0], YDD_R[i, 0], Y[i + 1, 0], YD[i + 1, 0], YDD_L[i + 1, 0])
        cy = _quintic(h, Y[i, 1], YD[i, 1], YDD_R[i, 1], Y[i + 1, 1], YD[i + 1, 1], YDD_L[i + 1, 1])
        coef.append(_record(float(tn[k]), h, cx, cy))
    return _Block(tn[k0:k1].tolist(), coef, Q, ETA, V, Y, YD, YDD_R), q, left


class DesiredTrajectory:
    """A desired trajectory on a time grid, integrated block by block when first asked for.

    The grid is integrated in blocks of :data:`BLOCK_SEGMENTS` intervals, each from the
    configuration where the previous one ended (the same RK4 steps in the same order as one
    pass over the whole grid, so every value is the same to the bit); at most
    :data:`CACHE_BLOCKS` blocks are held, so memory does not grow with the trajectory's length
    beyond the grid times (8 bytes per node) and one configuration per block.

    Attributes
    ----------
    t : (n,) [s] grid nodes, ``t[0] = 0``, ``t[-1] = t_end``; includes every segment corner.
    t_end : [s] trajectory length.

    The whole-grid arrays (read-only, assembled on first access and then kept: memory
    proportional to the grid, for analysis and plots; the control loop does not use them):
    q : (n, 7) desired Q1 coordinates; qhat : (n, 11) the same on Q̂ (3.42).
    eta : (n, 2) [rad/s] ``[ψ̇p, δ̇p]``. speed : (n,) [m/s] body-origin forward speed.
    delta_p, delta_s : (n,) [rad] port / starboard steering (3.34). theta : (n,) [rad] yaw.
    y_d, yd_dot : (n, 2) [m], [m/s]; yd_ddot : (n, 2) [m/s²] (right limits at corners).
    """

    def __init__(self, profile: _Profile, tn: np.ndarray, t_end: float, q0: np.ndarray,
                 core: tuple[Any, int] | None = None) -> None:
        self._p = profile
        self._core = core  # _c_core() of build_trajectory, or None: the Python blocks
        self.t = _ro(tn)
        self.t_end = t_end
        self._hi = t_end * (1.0 + 1e-12) + 1e-9
        n = tn.size
        self._nb = max(1, -(-(n - 1) // BLOCK_SEGMENTS))
        self._starts = [float(tn[j * BLOCK_SEGMENTS]) for j in range(self._nb)]
        self._ckpt: list[tuple[np.ndarray, np.ndarray | None]] = [(q0.copy(), None)]  # (q, left η̇) at each block's start
        self._cache: OrderedDict[int, _Block] = OrderedDict()
        self._full: dict[str, np.ndarray] = {}
        b = self._block(0)
        self._cur = (-math.inf, self._starts[1] if self._nb > 1 else math.inf, b.nodes, b.coef)

    def __getstate__(self) -> dict:  # the C library is the process's own: a copy finds its own
        d = dict(self.__dict__)
        d["_core"] = d["_core"] is not None
        return d

    def __setstate__(self, d: dict) -> None:
        d = dict(d)
        d["_core"] = _c_core() if d["_core"] else None
        self.__dict__.update(d)

    # ---- blocks

    def _range(self, j: int) -> tuple[int, int]:
        return j * BLOCK_SEGMENTS, min((j + 1) * BLOCK_SEGMENTS, self.t.size - 1)

    def _compute(self, j: int) -> _Block:
        """Block j, integrated from the configuration at its start (the blocks before it are
        integrated first if that is not known yet; RK4 only)."""
        tn, p = self.t, self._p
        while len(self._ckpt) <= j:
            jj = len(self._ckpt) - 1
            k0, k1 = self._range(jj)
            q, left = self._ckpt[jj]
            out = None if self._core is None else _c_block(self._core, p, tn, k0, k1, q, left)
            if out is not None:
                q, left = out[1], out[2]
            else:
                for k in range(k0, k1):
                    q, left = _rk4(p, tn, k, q, p.eta_at(float(tn[k]), _mid_right(tn, k))[0])
            self._ckpt.append((q, left))
        b, q1, left1 = _build_block(p, tn, *self._range(j), *self._ckpt[j], core=self._core)
        if len(self._ckpt) == j + 1 and j + 1 < self._nb:
            self._ckpt.append((q1, left1))
        return b

    def _block(self, j: int) -> _Block:
        b = self._cache.get(j)
        if b is not None:
            self._cache.move_to_end(j)
            return b
        b = self._cache[j] = self._compute(j)
        while len(self._cache) > CACHE_BLOCKS:
            self._cache.popitem(last=False)
        return b

    def _block_at(self, t: float) -> tuple[int, _Block]:
        j = bisect.bisect_right(self._starts, t) - 1
        j = 0 if j < 0 else self._nb - 1 if j >= self._nb else j
        return j, self._block(j)

    def _locate(self, t: float) -> tuple:
        j, b = self._block_at(t)
        self._cur = cur = (self._starts[j] if j > 0 else -math.inf, self._starts[j + 1] if j + 1 < self._nb else math.inf,
                           b.nodes, b.coef)
        return cur

    # ---- sampling

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d (2,) [m], ẏ_d (2,) [m/s], ÿ_d (2,) [m/s²]) at time ``t`` in ``[0, t_end]`` [s].

        A node time returns the node's values (ÿ_d: the right limit)."""
        out = np.array(self.sample_scalars(t))
        return out[0:2], out[2:4], out[4:6]

    def sample_scalars(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`sample` as six floats (y_d x, y_d y, ẏ_d x, ẏ_d y, ÿ_d x, ÿ_d y) (the control
        loop's hot path)."""
        t = float(t)
        if not (-1e-9 <= t <= self._hi):
            raise TrajectoryError(f"t: {t} s is outside the trajectory [0, {self.t_end}] s")
        cur = self._cur
        if not (cur[0] <= t < cur[1]):
            cur = self._locate(t)
        k = bisect.bisect_right(cur[2], t) - 1
        if k < 0:
            k = 0
        # per interval: t0, 1/h, the quintic of y_d (x, y) and its derivative polynomials in s
        # (ẏ_d: vx, vy; ÿ_d: ax, ay)
        (t0, ih, x0, x1, x2, x3, x4, x5, y0, y1, y2, y3, y4, y5,
         vx0, vx1, vx2, vx3, vx4, vy0, vy1, vy2, vy3, vy4, ax0, ax1, ax2, ax3, ay0, ay1, ay2, ay3) = cur[3][k]
        s = (t - t0) * ih
        if s < 0.0:
            s = 0.0
        elif s > 1.0:
            s = 1.0
        return (
            x0 + s * (x1 + s * (x2 + s * (x3 + s * (x4 + s * x5)))),
            y0 + s * (y1 + s * (y2 + s * (y3 + s * (y4 + s * y5)))),
            vx0 + s * (vx1 + s * (vx2 + s * (vx3 + s * vx4))),
            vy0 + s * (vy1 + s * (vy2 + s * (vy3 + s * vy4))),
            ax0 + s * (ax1 + s * (ax2 + s * ax3)),
            ay0 + s * (ay1 + s * (ay2 + s * ay3)),
        )

    def _interp(self, t: float, get) -> np.ndarray:
        """Linear interpolation between the nodes of ``get(block)`` (n_block, ...) at t."""
        j, b = self._block_at(float(t))
        k0, k1 = self._range(j)
        tt = self.t[k0:k1 + 1]
        v = get(b)
        if v.ndim == 1:
            return np.interp(t, tt, v)
        return np.array([np.interp(t, tt, v[:, c]) for c in range(v.shape[1])])

    def qhat_at(self, t: float) -> np.ndarray:
        """Desired q̂ (11,) at ``t``, linear between nodes (for plots and initial states)."""
        return self._interp(t, lambda b: np.array([inclusion(self._p.params, qq) for qq in b.Q]))

    def speed_at(self, t: float) -> float:
        """Desired forward speed [m/s] at ``t`` (linear between nodes)."""
        return float(self._interp(t, lambda b: b.speed))

    @property
    def qhat0(self) -> np.ndarray:
        """Desired q̂ (11,) at t = 0 (3.42)."""
        return inclusion(self._p.params, self._ckpt[0][0])

    # ---- the whole grid

    def _whole(self, name: str) -> np.ndarray:
        if not self._full:
            parts: dict[str, list] = {k: [] for k in ("q", "eta", "speed", "y_d", "yd_dot", "yd_ddot")}
            for j in range(self._nb):
                b = self._cache.get(j) or self._compute(j)
                last = j == self._nb - 1
                for key, v in (("q", b.Q), ("eta", b.eta), ("speed", b.speed), ("y_d", b.y), ("yd_dot", b.yd),
                               ("yd_ddot", b.ydd)):
                    parts[key].append(v if last else v[:-1])  # a block's last node is the next one's first
            full = {k: np.concatenate(v) for k, v in parts.items()}
            params = self._p.params
            Q = full["q"]
            full["qhat"] = np.array([inclusion(params, qq) for qq in Q])
            full["delta_p"] = Q[:, Q_DELTA_P]
            full["delta_s"] = np.array([ackermann(params, d)[0] for d in Q[:, Q_DELTA_P]])
            full["theta"] = np.array([theta_of(params, qq) for qq in Q])
            self._full = {k: _ro(v) for k, v in full.items()}
        return self._full[name]

    q = property(lambda self: self._whole("q"))
    qhat = property(lambda self: self._whole("qhat"))
    eta = property(lambda self: self._whole("eta"))
    speed = property(lambda self: self._whole("speed"))
    delta_p = property(lambda self: self._whole("delta_p"))
    delta_s = property(lambda self: self._whole("delta_s"))
    theta = property(lambda self: self._whole("theta"))
    y_d = property(lambda self: self._whole("y_d"))
    yd_dot = property(lambda self: self._whole("yd_dot"))
    yd_ddot = property(lambda self: self._whole("yd_ddot"))


def _quintic(h: float, p0, v0, a0, p1, v1, a1) -> tuple[float, ...]:
    """Coefficients c0..c5 in s = (t - t0)/h of the quintic Hermite with the given end values."""
    v0, v1, a0, a1 = v0 * h, v1 * h, a0 * h * h, a1 * h * h
    c0, c1, c2 = p0, v0, 0.5 * a0
    d = p1 - c0 - c1 - c2  # c3 + c4 + c5
    e = v1 - c1 - 2 * c2  # 3c3 + 4c4 + 5c5
    f = a1 - 2 * c2  # 6c3 + 12c4 + 20c5
    c3 = 10 * d - 4 * e + 0.5 * f
    c4 = -15 * d + 7 * e - f
    c5 = 6 * d - 3 * e + 0.5 * f
    return (c0, c1, c2, c3, c4, c5)


def _record(t0: float, h: float, cx: tuple, cy: tuple) -> tuple:
    """(t0, 1/h, position coefs x, y (6 each), velocity coefs (5 each), acceleration coefs (4 each)) in s."""
    ih = 1.0 / h
    rec = [t0, ih, *cx, *cy]
    for c in (cx, cy):
        rec += [j * c[j] * ih for j in range(1, 6)]
    for c in (cx, cy):
        rec += [j * (j - 1) * c[j] * ih * ih for j in range(2, 6)]
    return tuple(map(float, rec))


def build_trajectory(
    params: RoverParams,
    speed_segments: Sequence[Mapping[str, Any]],
    steer_segments: Sequence[Mapping[str, Any]],
    t_end_s: float,
    qhat0: np.ndarray | None = None,
    dt_s: float = 0.01,
    v0_mps: float = 0.0,
    *,
    compiled: bool = True,
) -> DesiredTrajectory:
    """Integrate the profiles through the Q1 kinematics (3.45) into a desired trajectory.

    The profiles are checked at every time the integration evaluates them (nodes and RK4
    midpoints) here; the integration itself runs block by block as the trajectory is sampled
    (:class:`DesiredTrajectory`).

    Parameters
    ----------
    params : parameter set (geometry).
    speed_segments, steer_segments : profile segments, see the module docstring.
    t_end_s : [s] trajectory length, > 0.
    qhat0 : (11,) initial desired q̂ satisfying (3.34), (3.41) (default :func:`thesis_qhat0`).
    dt_s : [s] grid step of the RK4 integration (segment corners are added as nodes).
    v0_mps : [m/s] speed at t = 0, >= 0.
    compiled : integrate and check with the C core of ``_ccontrol.c`` (``rc_traj_block``,
        ``rc_traj_check``) where it reproduces this module's arithmetic bit for bit (the default; see
        :func:`_c_core`), else with the Python reference here. The two give the same numbers and
        the same errors (tests/test_trajectory_c.py).

    Raises
    ------
    TrajectoryError : bad segment, backward speed (Assumption 3.8), or a steering angle at which
        the body cannot move forward (``L cos δp + c sin δp <= 0``).
    """
    core = _c_core() if compiled else None
    return DesiredTrajectory(*_checked_grid(params, speed_segments, steer_segments, t_end_s, qhat0, dt_s, v0_mps,
                                            core=core), core=core)


def check_trajectory(*args: Any, compiled: bool = True, **kwargs: Any) -> None:
    """The checks of :func:`build_trajectory` on its arguments (the same
    :class:`TrajectoryError`), without integrating the first block (a scenario's validation:
    the run builds its own trajectory)."""
    _checked_grid(*args, core=_c_core() if compiled else None, **kwargs)


def _checked_grid(params, speed_segments, steer_segments, t_end_s, qhat0=None, dt_s=0.01, v0_mps=0.0, *, core=None):
    """(profile, grid nodes, t_end, q0) of :func:`build_trajectory`, every profile check done
    (``core``: :func:`_c_core`, in C where it passes; None: in Python)."""
    t_end = _num({"t_end_s": t_end_s}, "t_end_s", "build_trajectory", 0.0, strict=True)
    dt = _num({"dt_s": dt_s}, "dt_s", "build_trajectory", 0.0, strict=True)
    v0 = _num({"v0_mps": v0_mps}, "v0_mps", "build_trajectory")
    if v0 < 0.0:
        raise TrajectoryError(f"build_trajectory.v0_mps: initial speed {v0} m/s is negative; {_BACKWARD}")
    sp = _speed_segments(speed_segments, v0)
    st = _steer_segments(steer_segments)
    q0 = _q_of_qhat(params, thesis_qhat0(params) if qhat0 is None else qhat0)
    delta0 = float(q0[Q_DELTA_P])
    p = _Profile(params, sp, st, delta0)

    # grid: uniform nodes plus every corner of the profiles
    # (one float64 array: a Python set of the nodes peaked at ~50 MB for an hour's grid)
    n_uni = max(1, int(math.ceil(t_end / dt - 1e-9)))
    nodes = np.linspace(0.0, t_end, n_uni + 1)
    corners = [s.t0 for s in sp[1:]] + [c for s in st for c in s.corners()]
    tol = 1e-9 * max(1.0, t_end)
    for c in corners:
        if tol < c < t_end - tol:  # a corner replaces the nodes within 1e-6 dt of it
            nodes = np.append(nodes[np.abs(nodes - c) > 1e-6 * dt], c)
    nodes.sort()  # sorted, each time once (np.unique's result; it would import numpy.ma, ~20 ms of start-up)
    tn = nodes[np.concatenate(([True], nodes[1:] != nodes[:-1]))] if nodes.size > 1 else nodes
    del nodes
    n = tn.size
    # the profiles at every time the integration evaluates them, in its order: node k's right
    # limit, then the RK4 midpoint and end of interval k (in C where every check passes there with
    # the same numbers; else here, which raises the reference's error)
    passed = core is not None and core[0].rc_traj_check(p.c_layout(core[1]).ctypes.data, tn.ctypes.data, n) == 0
    for k in range(0 if passed else n):
        t = float(tn[k])
        p.checked(t, _mid_right(tn, k))
        if k < n - 1:
            t1 = float(tn[k + 1])
            tm = t + 0.5 * (t1 - t)
            p.checked(tm, tm)
            p.checked(t1, tm)
    # the steering and speed checks on the nodes cover the half steps through RK4's midpoints;
    # check a denser sampling of oscillating speed segments too (a dip between nodes)
    for s in sp:
        if s.kind in ("sin_growing", "sin2_speed") and s.t0 < t_end:
            te = min(s.t0 + s.T, t_end)
            m = max(64, int(64 * (te - s.t0) * s.w))
            for tt in np.linspace(s.t0, te, m):
                v, _ = s.eval(float(tt))
                if v < -1e-9:
                    raise TrajectoryError(f"{s.where}: the forward speed becomes negative ({v:.6g} m/s at t = {tt:.6g} s); {_BACKWARD}")
    return p, tn, t_end, q0
