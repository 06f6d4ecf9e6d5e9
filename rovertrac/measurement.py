"""What the controller may know about the rover: measured joint and base states.

A :class:`Measurement` is built by the plant's sensor API (ideal plant or MuJoCo twin) and is
the *only* input of the controller besides the desired trajectory. Angles [rad], rates
[rad/s], positions [m], velocities [m/s]; world frame is REP-103 (x forward at start, y left,
z up), yaw positive counter-clockwise. Wheel arrays are ordered FL FR CL CR RL RR.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _ro(a, shape) -> np.ndarray:
    arr = np.array(a, dtype=float).reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Measurement:
    t: float  # [s] time stamp of the sample
    base_xy: np.ndarray  # (2,) [m] body-frame origin (middle of the centre axle) in the world
    yaw: float  # [rad] body yaw θ
    base_vel_xy: np.ndarray  # (2,) [m/s] velocity of the body origin, world frame
    yaw_rate: float  # [rad/s]
    wheel_angle: np.ndarray  # (6,) [rad] spin angle ψ per wheel, FL..RR, positive rolling forward
    wheel_rate: np.ndarray  # (6,) [rad/s]
    steer_angle: np.ndarray  # (2,) [rad] steering δ of FL (port, δp) and FR (starboard, δs)
    steer_rate: np.ndarray  # (2,) [rad/s]
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) [rad/s] body frame
    accel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) [m/s^2] body frame, specific force
    # (2,) [rad] roll φ, pitch β of the body against the local vertical (ZYX, REP-103; β > 0 nose
    # down), as an attitude reference (AHRS) gives them from the accelerometer's gravity
    # direction and the gyro; zeros on level ground. Gravity in body axes is
    # gu (sin β, −sin φ cos β, −cos φ cos β) (rovertrac.estimation.gravity_in_body).
    roll_pitch: np.ndarray = field(default_factory=lambda: np.zeros(2))
    # Wheel-level sensors (FL..RR). suspension (6,) [m]: deflection of each wheel's spring from
    # its reference (free) length along the chassis z axis, compression positive, so the spring
    # pushes the wheel down with k_i d_i (a potentiometer or encoder on the slide); zeros when
    # the plant has none. suspension_rate (6,) [m/s] its rate. wheel_torque (6,) [N m]: the
    # torque each drive motor delivers, as a current sensor reads it (after the actuator limit).
    suspension: np.ndarray = field(default_factory=lambda: np.zeros(6))
    suspension_rate: np.ndarray = field(default_factory=lambda: np.zeros(6))
    wheel_torque: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        for name, shape in (("base_xy", (2,)), ("base_vel_xy", (2,)), ("wheel_angle", (6,)), ("wheel_rate", (6,)),
                            ("steer_angle", (2,)), ("steer_rate", (2,)), ("gyro", (3,)), ("accel", (3,)),
                            ("roll_pitch", (2,)), ("suspension", (6,)), ("suspension_rate", (6,)),
                            ("wheel_torque", (6,))):
            object.__setattr__(self, name, _ro(getattr(self, name), shape))
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "yaw", float(self.yaw))
        object.__setattr__(self, "yaw_rate", float(self.yaw_rate))

    @classmethod
    def of_arrays(cls, t: float, yaw: float, yaw_rate: float, base_xy, base_vel_xy, wheel_angle, wheel_rate,
                  steer_angle, steer_rate, gyro, accel, roll_pitch, suspension, suspension_rate,
                  wheel_torque) -> "Measurement":
        """The same Measurement as the constructor with these fields (a plant's per-step readout):
        the twelve arrays copied into one read-only float64 buffer in one concatenation and
        given as its views, instead of one copy, reshape and flag call each. Arrays of another
        size, or parts that are not arrays, go through the constructor (its checks and errors)."""
        parts = (base_xy, base_vel_xy, wheel_angle, wheel_rate, steer_angle, steer_rate, gyro, accel, roll_pitch,
                 suspension, suspension_rate, wheel_torque)
        try:
            buf = np.concatenate(parts, axis=None, dtype=float) if tuple(map(len, parts)) == _SIZES else None
        except (TypeError, ValueError):
            buf = None
        if buf is None or buf.size != _N_ARRAYS:
            return cls(t=t, base_xy=base_xy, yaw=yaw, base_vel_xy=base_vel_xy, yaw_rate=yaw_rate,
                       wheel_angle=wheel_angle, wheel_rate=wheel_rate, steer_angle=steer_angle, steer_rate=steer_rate,
                       gyro=gyro, accel=accel, roll_pitch=roll_pitch, suspension=suspension,
                       suspension_rate=suspension_rate, wheel_torque=wheel_torque)
        return cls.of_buffer(t, yaw, yaw_rate, buf)

    @classmethod
    def of_buffer(cls, t: float, yaw: float, yaw_rate: float, buf: np.ndarray) -> "Measurement":
        """The Measurement whose twelve arrays are the slices :data:`ARRAY_SLICES` of ``buf``, a new
        (:data:`N_ARRAY_VALUES`,) float64 array the caller hands over (made read-only here): what
        :meth:`of_arrays` builds, for a plant that gathers its readout into that layout itself."""
        if buf.dtype != np.float64 or buf.shape != (_N_ARRAYS,):
            raise ValueError(f"buf must be a ({_N_ARRAYS},) float64 array, got {buf.dtype} {buf.shape}")
        buf.setflags(write=False)
        o = object.__new__(cls)
        d = o.__dict__
        d["t"], d["yaw"], d["yaw_rate"] = float(t), float(yaw), float(yaw_rate)
        for name, a, b in _SLICES:
            d[name] = buf[a:b]
        return o

    def qhat(self) -> np.ndarray:
        """q̂ (3.32) = [xb yb θ ψs δs ψ1 ψ2 ψ3 ψ4 ψp δp] from the measured values."""
        w = self.wheel_angle
        return np.array([self.base_xy[0], self.base_xy[1], self.yaw, w[1], self.steer_angle[1],
                         w[2], w[3], w[4], w[5], w[0], self.steer_angle[0]])

    def qhat_dot(self) -> np.ndarray:
        """dq̂/dt from the measured rates (same order as :meth:`qhat`)."""
        w = self.wheel_rate
        return np.array([self.base_vel_xy[0], self.base_vel_xy[1], self.yaw_rate, w[1], self.steer_rate[1],
                         w[2], w[3], w[4], w[5], w[0], self.steer_rate[0]])

    @classmethod
    def from_qhat(cls, t: float, qhat: np.ndarray, qhat_dot: np.ndarray, **extra) -> "Measurement":
        """Inverse of :meth:`qhat` / :meth:`qhat_dot` (for the ideal plant)."""
        q, qd = np.asarray(qhat, float), np.asarray(qhat_dot, float)
        order = [9, 3, 5, 6, 7, 8]  # FL FR CL CR RL RR in q̂
        return cls(t=t, base_xy=q[:2], yaw=q[2], base_vel_xy=qd[:2], yaw_rate=qd[2],
                   wheel_angle=q[order], wheel_rate=qd[order], steer_angle=q[[10, 4]],
                   steer_rate=qd[[10, 4]], **extra)


# the array fields in order, their sizes and their slices of of_arrays' buffer
_ARRAY_FIELDS = (("base_xy", 2), ("base_vel_xy", 2), ("wheel_angle", 6), ("wheel_rate", 6), ("steer_angle", 2),
                 ("steer_rate", 2), ("gyro", 3), ("accel", 3), ("roll_pitch", 2), ("suspension", 6),
                 ("suspension_rate", 6), ("wheel_torque", 6))
_SIZES = tuple(n for _, n in _ARRAY_FIELDS)
_N_ARRAYS = sum(_SIZES)
_SLICES = tuple((name, sum(_SIZES[:k]), sum(_SIZES[:k + 1])) for k, (name, _) in enumerate(_ARRAY_FIELDS))
N_ARRAY_VALUES = _N_ARRAYS  # the layout of Measurement.of_buffer: field -> slice of its buffer
ARRAY_SLICES = {name: slice(a, b) for name, a, b in _SLICES}
