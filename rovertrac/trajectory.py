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
ÿ_d jumps there as the profile's acceleration does.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from rovertrac.model.full import ackermann
from rovertrac.model.output import decoupling_matrix, drift_w, look_ahead
from rovertrac.model.tracking import NQ, Q_DELTA_P, inclusion, null_basis, theta_of
from rovertrac.params import RoverParams

__all__ = ["TrajectoryError", "DesiredTrajectory", "build_trajectory", "thesis_qhat0", "qhat_from_pose", "SPEED_KINDS", "STEER_KINDS"]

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
    half = g.c / g.Rw * yaw
    q = np.array([x, y, 0.0, -half, half, 0.0, delta_p])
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


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DesiredTrajectory:
    """A desired trajectory on a time grid; all arrays read-only.

    Attributes
    ----------
    t : (n,) [s] grid nodes, ``t[0] = 0``, ``t[-1] = t_end``; includes every segment corner.
    q : (n, 7) desired Q1 coordinates; qhat : (n, 11) the same on Q̂ (3.42).
    eta : (n, 2) [rad/s] ``[ψ̇p, δ̇p]``. speed : (n,) [m/s] body-origin forward speed.
    delta_p, delta_s : (n,) [rad] port / starboard steering (3.34). theta : (n,) [rad] yaw.
    y_d, yd_dot : (n, 2) [m], [m/s]; yd_ddot : (n, 2) [m/s²] (right limits at corners).
    """

    t: np.ndarray
    q: np.ndarray
    qhat: np.ndarray
    eta: np.ndarray
    speed: np.ndarray
    delta_p: np.ndarray
    delta_s: np.ndarray
    theta: np.ndarray
    y_d: np.ndarray
    yd_dot: np.ndarray
    yd_ddot: np.ndarray
    t_end: float
    _nodes: list = field(repr=False)
    _coef: list = field(repr=False)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_d (2,) [m], ẏ_d (2,) [m/s], ÿ_d (2,) [m/s²]) at time ``t`` in ``[0, t_end]`` [s].

        A node time returns the node's values (ÿ_d: the right limit)."""
        out = np.array(self.sample_scalars(t))
        return out[0:2], out[2:4], out[4:6]

    def sample_scalars(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`sample` as six floats (y_d x, y_d y, ẏ_d x, ẏ_d y, ÿ_d x, ÿ_d y) (the control
        loop's hot path)."""
        t = float(t)
        if not (-1e-9 <= t <= self.t_end * (1.0 + 1e-12) + 1e-9):
            raise TrajectoryError(f"t: {t} s is outside the trajectory [0, {self.t_end}] s")
        nodes = self._nodes
        k = bisect.bisect_right(nodes, t) - 1
        if k < 0:
            k = 0
        elif k >= len(nodes) - 1:
            k = len(nodes) - 2
        # per segment: t0, 1/h, the quintic of y_d (x, y) and its derivative polynomials in s
        # (ẏ_d: vx, vy; ÿ_d: ax, ay)
        (t0, ih, x0, x1, x2, x3, x4, x5, y0, y1, y2, y3, y4, y5,
         vx0, vx1, vx2, vx3, vx4, vy0, vy1, vy2, vy3, vy4, ax0, ax1, ax2, ax3, ay0, ay1, ay2, ay3) = self._coef[k]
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

    def qhat_at(self, t: float) -> np.ndarray:
        """Desired q̂ (11,) at ``t``, linear between nodes (for plots and initial states)."""
        return np.array([np.interp(t, self.t, self.qhat[:, j]) for j in range(11)])

    def speed_at(self, t: float) -> float:
        """Desired forward speed [m/s] at ``t`` (linear between nodes)."""
        return float(np.interp(t, self.t, self.speed))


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
    return tuple(float(v) for v in rec)


def build_trajectory(
    params: RoverParams,
    speed_segments: Sequence[Mapping[str, Any]],
    steer_segments: Sequence[Mapping[str, Any]],
    t_end_s: float,
    qhat0: np.ndarray | None = None,
    dt_s: float = 0.01,
    v0_mps: float = 0.0,
) -> DesiredTrajectory:
    """Integrate the profiles through the Q1 kinematics (3.45) into a desired trajectory.

    Parameters
    ----------
    params : parameter set (geometry).
    speed_segments, steer_segments : profile segments, see the module docstring.
    t_end_s : [s] trajectory length, > 0.
    qhat0 : (11,) initial desired q̂ satisfying (3.34), (3.41) (default :func:`thesis_qhat0`).
    dt_s : [s] grid step of the RK4 integration (segment corners are added as nodes).
    v0_mps : [m/s] speed at t = 0, >= 0.

    Raises
    ------
    TrajectoryError : bad segment, backward speed (Assumption 3.8), or a steering angle at which
        the body cannot move forward (``L cos δp + c sin δp <= 0``).
    """
    t_end = _num({"t_end_s": t_end_s}, "t_end_s", "build_trajectory", 0.0, strict=True)
    dt = _num({"dt_s": dt_s}, "dt_s", "build_trajectory", 0.0, strict=True)
    v0 = _num({"v0_mps": v0_mps}, "v0_mps", "build_trajectory")
    if v0 < 0.0:
        raise TrajectoryError(f"build_trajectory.v0_mps: initial speed {v0} m/s is negative; {_BACKWARD}")
    sp = _speed_segments(speed_segments, v0)
    st = _steer_segments(steer_segments)
    q0 = _q_of_qhat(params, thesis_qhat0(params) if qhat0 is None else qhat0)
    g = params.geometry
    delta0 = float(q0[Q_DELTA_P])

    # grid: uniform nodes plus every corner of the profiles
    n_uni = max(1, int(math.ceil(t_end / dt - 1e-9)))
    nodes = set(np.linspace(0.0, t_end, n_uni + 1).tolist())
    corners = [s.t0 for s in sp[1:]] + [c for s in st for c in s.corners()]
    tol = 1e-9 * max(1.0, t_end)
    for c in corners:
        if tol < c < t_end - tol:
            nodes = {x for x in nodes if abs(x - c) > 1e-6 * dt}
            nodes.add(c)
    tn = np.array(sorted(nodes))
    sp_starts = [s.t0 for s in sp]

    def speed(t: float, mid: float) -> tuple[float, float, str]:
        s = sp[bisect.bisect_right(sp_starts, mid) - 1]
        v, a = s.eval(t)
        return v, a, s.where

    def steer(t: float, mid: float) -> tuple[float, float, float, str]:
        d, dd, ddd, where = delta0, 0.0, 0.0, ""
        for s in st:
            c = s.corners()
            piece = 0 if mid < c[0] else 1 if mid < c[1] else 2 if mid < c[2] else 3 if mid < c[3] else 4
            a, b, cc = s.eval(t, piece)
            d += a
            dd += b
            ddd += cc
            if piece >= 1:
                where = s.where  # the latest command that has started
        return d, dd, ddd, where

    def eta_at(t: float, mid: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(η, η̇, speed, δp) at t using the segments active at time ``mid``."""
        v, a, wv = speed(t, mid)
        d, dd, ddd, wd = steer(t, mid)
        if v < -1e-9:
            raise TrajectoryError(f"{wv}: the forward speed becomes negative ({v:.6g} m/s at t = {t:.6g} s); {_BACKWARD}")
        D = g.L * math.cos(d) + g.c * math.sin(d)
        if abs(d) >= 0.5 * math.pi or D <= 1e-3 * g.L:
            raise TrajectoryError(f"{wd or 'qhat0[delta_p]'}: port steering {d:.6g} rad at t = {t:.6g} s is out of range "
                                  "(needs |δp| < π/2 and L cos δp + c sin δp > 0 for forward motion, (3.45))")
        av = g.Rw / g.L * D  # body speed per ψ̇p, rows 1-2 of (3.45)
        dav = g.Rw / g.L * (-g.L * math.sin(d) + g.c * math.cos(d)) * dd
        eta = np.array((v / av, dd))
        eta_dot = np.array(((a * av - v * dav) / (av * av), ddd))
        return eta, eta_dot, v, d

    n = tn.size
    Q = np.empty((n, NQ))
    ETA = np.empty((n, 2))
    V = np.empty(n)
    Y = np.empty((n, 2))
    YD = np.empty((n, 2))
    YDD_R = np.empty((n, 2))  # right limit at the node (start of the next interval)
    YDD_L = np.empty((n, 2))  # left limit (end of the previous interval)
    q = q0.copy()
    Q[0] = q
    coef: list = []
    left: tuple | None = None  # (η̇) at node k from the left, carried over from the RK4 step
    for k in range(n):
        t = float(tn[k])
        # right-limit quantities (start of interval k); the last node takes its left limit.
        # η is continuous (speed and steering rate are); only η̇ jumps at the corners.
        mid_r = 0.5 * (t + tn[k + 1]) if k < n - 1 else 0.5 * (tn[k - 1] + t)
        eta_r, etad_r, v, _ = eta_at(t, mid_r)
        F = decoupling_matrix(params, q)
        w = drift_w(params, q, eta_r)  # (3.20)
        ETA[k] = eta_r
        V[k] = v
        Y[k] = look_ahead(params, q)  # (3.46)
        YD[k] = F @ eta_r  # (3.21)
        YDD_R[k] = F @ etad_r + w  # (3.22)
        YDD_L[k] = YDD_R[k] if left is None else F @ left + w  # (3.22), left limit
        if k == n - 1:
            break
        # RK4 of q̇ = N(q) η(t) (3.45) over [t, t1]
        t1 = float(tn[k + 1])
        h = t1 - t
        tm = t + 0.5 * h
        em = eta_at(tm, tm)[0]
        e1, left, _, _ = eta_at(t1, tm)
        k1 = null_basis(params, q) @ eta_r
        k2 = null_basis(params, q + 0.5 * h * k1) @ em
        k3 = null_basis(params, q + 0.5 * h * k2) @ em
        k4 = null_basis(params, q + h * k3) @ e1
        q = q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        Q[k + 1] = q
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
    for k in range(n - 1):
        h = float(tn[k + 1] - tn[k])
        cx = _quintic(h, Y[k, 0], YD[k, 0], YDD_R[k, 0], Y[k + 1, 0], YD[k + 1, 0], YDD_L[k + 1, 0])
        cy = _quintic(h, Y[k, 1], YD[k, 1], YDD_R[k, 1], Y[k + 1, 1], YD[k + 1, 1], YDD_L[k + 1, 1])
        coef.append(_record(float(tn[k]), h, cx, cy))
    qhat = np.array([inclusion(params, qq) for qq in Q])
    ds = np.array([ackermann(params, d)[0] for d in Q[:, Q_DELTA_P]])
    th = np.array([theta_of(params, qq) for qq in Q])
    return DesiredTrajectory(
        t=_ro(tn), q=_ro(Q), qhat=_ro(qhat), eta=_ro(ETA), speed=_ro(V), delta_p=_ro(Q[:, Q_DELTA_P]), delta_s=_ro(ds),
        theta=_ro(th), y_d=_ro(Y), yd_dot=_ro(YD), yd_ddot=_ro(YDD_R), t_end=t_end, _nodes=tn.tolist(), _coef=coef,
    )

