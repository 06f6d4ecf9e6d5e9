"""The MuJoCo digital twin of the six-wheel lunar rover (the plant contract of docs/architecture.md)."""

from __future__ import annotations

import math
import sys
from collections import deque

import mujoco
import numpy as np

from rovertrac.measurement import ARRAY_SLICES, N_ARRAY_VALUES, Measurement
from rovertrac.model.full import ackermann, ackermann_terms
from rovertrac.params import ParameterError, RoverParams, builtin
from rovertrac.wheels import WHEELS
from sil.plants.truth import Truth
from sil.twin.build import build_model
from sil.twin.cstep import READOUT_SIZE, READOUT_SLICES
from sil.twin.mjcf import ackermann_polycoef
from sil.twin.override import TREAD_SLICES, ContactOverride, cross3, rebuild_constraints
from sil.twin.settings import TwinSettings
from sil.twin.soil import SoilContact

__all__ = ["Twin", "ACKERMANN_REFIT_STEP", "ACKERMANN_REFIT_HALF_WIDTH"]

ACKERMANN_REFIT_STEP = 0.005  # [rad] refit the Ackermann quartic when δp has moved this far
ACKERMANN_REFIT_HALF_WIDTH = 0.03  # [rad] half width of the refit window around δp
ROLLING_OMEGA0 = 0.01  # [rad/s] tanh smoothing of the rolling-resistance sign
# [N m s] spin damping that holds a locked wheel (:meth:`Twin.lock_wheel`); MuJoCo's Euler
# integrator takes joint damping implicitly, so any value is stable: with a 100 N contact
# force the held wheel creeps at 100 * 0.2 / 1e6 = 2e-5 rad/s
LOCK_DAMPING = 1e6
SETTLE_BRAKE_NMS = 200.0  # [N m s/rad] parking brake while the rover is set down on soil or a heightfield (Twin._braked_steps)
SETTLE_STEER_NM_PER_RAD = 5000.0  # [N m/rad] steering held at its start angle during the heightfield set-down

# slices of the truth readout block (cstep.READOUT)
_FORCE, _FILT, _SLIP, _AXES, _POSE, _SUSP, _STEER, _FIRST, _MEAN = (
    READOUT_SLICES[k][0] for k in ("force", "force_filtered", "slip", "wheel_axes", "base_pose", "susp", "steer",
                                   "hold_first", "hold_mean"))
_MASK = READOUT_SLICES["contact_mask"][0].start
_S6, _S2 = (6,), (2,)
_POOL_N = 4  # readout blocks the C path cycles through (Twin._free_block)


_ROLL_PITCH = ARRAY_SLICES["roll_pitch"]  # of the Measurement's buffer (Twin.sensors)
_NOISY_ARRAYS = ("base_xy", "base_vel_xy", "wheel_angle", "wheel_rate", "steer_angle", "steer_rate", "gyro", "accel")
_SUSPENSION = ARRAY_SLICES["suspension"]


def yaw_of_quat(qw: float, qx: float, qy: float, qz: float) -> float:
    """Yaw [rad] (rotation about world z, REP-103) of the unit quaternion (w, x, y, z) of a body,
    in (−π, π]."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _readout_block(b: np.ndarray) -> tuple[np.ndarray, ...]:
    """(b, force, filtered, slip, wheel_axes, base_pose, susp, hold_first, hold_mean): read-only
    views of one readout block ``b`` (layout cstep.READOUT) in the shapes of :class:`Truth`."""
    v = (b[_FORCE].reshape(6, 3), b[_FILT].reshape(6, 3), b[_SLIP].reshape(6, 2), b[_AXES].reshape(6, 3, 3),
         b[_POSE], b[_SUSP], b[_FIRST].reshape(6, 3), b[_MEAN].reshape(6, 3))
    for a in v:
        a.setflags(write=False)
    return (b, *v)


def _contact_patterns() -> tuple[np.ndarray, ...]:
    """The 64 in-contact patterns of six wheels as shared read-only (6,) bool arrays, by bit mask."""
    out = []
    for mask in range(64):
        a = np.array([(mask >> w) & 1 == 1 for w in range(6)])
        a.setflags(write=False)
        out.append(a)
    return tuple(out)


_IN_CONTACT = _contact_patterns()


class Twin:
    """MuJoCo twin: wheel-frame friction (box, elliptic or pyramidal), Ackermann, springs.

    Parameters
    ----------
    params : rover parameters (default ``builtin("thesis-ch5")``).
    settings : :class:`~sil.twin.settings.TwinSettings`.
    backend : ``"auto"`` (C override step if it compiles, else Python), ``"c"`` or ``"python"``
        (the reference; same states to 1e-9, tests/test_twin_friction.py::test_c_and_python_paths_agree).
        On the C path a whole control hold (:meth:`step_hold`) is one call of ``rt_hold``, each
        truth one call of ``rt_readout`` and each :meth:`sensors` one call of ``rt_sensors``; with
        a control delay or external wheel forces the hold runs one physics step at a time.

    Besides the plant contract (``reset``, ``step``, ``step_hold``, ``sensors``, ``truth``, ``hold_truth``,
    ``t``, ``dt``) the twin
    offers ``model`` / ``data`` (read-only use by the recorder), ``visual_poses()``,
    ``set_wheel_forces()`` (external forces at the contact points), ``ground_height()`` and
    ``ackermann_residual()``. The controller sees only :meth:`sensors`.

    Time convention: ``step`` advances ``t`` by ``dt``. After a step, :meth:`sensors` returns
    joint and base states at the new ``t``; the IMU channels are MuJoCo's gyro and
    accelerometer of the step just taken (computed at its start and during it: one step of
    latency). :meth:`truth` returns the contact forces and slips of the step just taken,
    stamped with its start time ``t - dt``. :meth:`hold_truth` gives the truth of the last few
    steps (a control hold): the first step's force and the mean over them (what the SIL loop
    compares the estimates with, docs/outputs.md).
    """

    def __init__(self, params: RoverParams | None = None, settings: TwinSettings | None = None,
                 backend: str = "auto") -> None:
        self.params = params if params is not None else builtin("thesis-ch5")
        self.settings = settings if settings is not None else TwinSettings()
        if self.settings.zcm is not None:
            self.params = self.params.with_overrides({"geometry": {"zcm": self.settings.zcm}})
        self.spec, self._m = build_model(self.params, self.settings)
        self._d = mujoco.MjData(self._m)
        m = self._m
        jid = lambda n: m.joint(n).id  # noqa: E731
        self._spin_q = np.array([m.jnt_qposadr[jid(f"spin_{w}")] for w in WHEELS])
        self._spin_v = np.array([m.jnt_dofadr[jid(f"spin_{w}")] for w in WHEELS])
        self._steer_q = np.array([m.jnt_qposadr[jid(f"steer_{w}")] for w in ("FL", "FR")])
        self._steer_v = np.array([m.jnt_dofadr[jid(f"steer_{w}")] for w in ("FL", "FR")])
        self._susp_q = np.array([m.jnt_qposadr[jid(f"susp_{w}")] for w in WHEELS])
        self._susp_v = np.array([m.jnt_dofadr[jid(f"susp_{w}")] for w in WHEELS])
        self._susp_ref = np.array(m.qpos_spring[self._susp_q])  # springref of each slide (the free length)
        self._wheel_body = np.array([m.body(f"{w}_wheel").id for w in WHEELS])
        self._chassis = m.body("chassis").id
        self._visual_ids = np.array([self._chassis, *self._wheel_body])  # bodies of visual_poses()
        self._visual_names = ("chassis", *WHEELS)
        self._root = int(m.body_rootid[self._chassis])
        names = [m.actuator(i).name for i in range(m.nu)]
        expect = [f"drive_{w}" for w in WHEELS] + ["steer_FL"] + (["steer_FR"] if self.settings.steer_actuation == "both" else [])
        if names != expect:  # actuator order must match the controller's input order
            raise RuntimeError(f"actuator order {names} != {expect}")
        self._eq_ack = m.equality("ackermann").id
        self._sens_gyro = slice(m.sensor_adr[m.sensor("imu_gyro").id], m.sensor_adr[m.sensor("imu_gyro").id] + 3)
        self._sens_acc = slice(m.sensor_adr[m.sensor("imu_accel").id], m.sensor_adr[m.sensor("imu_accel").id] + 3)
        cadr = np.array([m.sensor_adr[m.sensor(f"contact_{w}").id] for w in WHEELS])
        self._sens_contact = cadr[:, None] + np.arange(7)[None, :]  # found, force(3), pos(3)
        geom_wheel = -np.ones(m.ngeom, dtype=np.int64)
        geom_sign = np.zeros(m.ngeom)
        for i, w in enumerate(WHEELS):
            for ab, sg in (("a", 1.0), ("b", -1.0)):
                g = m.geom(f"{w}_collision_{ab}").id
                geom_wheel[g] = i
                geom_sign[g] = sg
        f = self.params.friction
        patches = [(p.x_min, p.x_max, p.y_min, p.y_max, p.mu_long, p.mu_lat) for p in self.settings.friction_patches]
        self._flat = self.settings.terrain.kind != "heightfield"
        self.override = ContactOverride(geom_wheel, geom_sign, self._wheel_body, f.mu_long, f.mu_lat,
                                        self.settings.cone, np.array(patches).reshape(-1, 6),
                                        track_normals=not self._flat,
                                        centre_contact=self._centre_contact_mask(),
                                        tread_slices=self._tread_slices(),
                                        wheel_radius=self.params.geometry.Rw,
                                        wheel_half_width=0.5 * self.params.geometry.wheel_width)
        nf = int(round(self.settings.truth_filter_s / self.settings.dt_s))
        self._filter_n = nf if nf >= 1 else 0
        self._filter_window_s = self._filter_n * float(self._m.opt.timestep)
        self._per_step_truth = self._filter_n > 0 or self.settings.rolling_resistance > 0
        self._ring = np.zeros((max(self._filter_n, 1), 6, 3))
        self._ring_sum = np.zeros((6, 3))  # running sum of the ring
        self._ring_state = np.zeros(2, dtype=np.int32)  # [next slot, filled]
        self._force_last = np.zeros((6, 3))
        truth_cfg = dict(sens_adr=cadr, force=self._force_last, ring=self._ring, ring_sum=self._ring_sum, ring_state=self._ring_state,
                         ring_n=self._filter_n, root=self._root, flat=int(self._flat), susp_adr=self._susp_q,
                         steer_adr=self._steer_q, chassis=self._chassis)
        # inputs of one hold for the C path: torques (6 wheels, FL, FR steering), Ackermann refit window
        self._u = np.zeros(8)
        self._ack = np.array([math.inf, ACKERMANN_REFIT_STEP])
        self._t_start = np.zeros(1)
        hold_cfg = dict(u=self._u, ack=self._ack, t_start=self._t_start, lim=self.settings.wheel_torque_limit_Nm,
                        steer_fl=int(self._steer_q[0]), record=self._per_step_truth)
        if backend not in ("auto", "c", "python"):
            raise ValueError(f"backend must be auto, c or python, got {backend!r}")
        self._has_external = self.settings.rolling_resistance > 0 or self.settings.rear_lateral_force_N != 0.0
        soil = self.settings.soil
        self.soil = None
        if soil is not None and soil.on:
            gz = float(np.linalg.norm(self._m.opt.gravity))
            self.soil = SoilContact(soil, self._wheel_body, geom_wheel, self.params.geometry.Rw,
                                    self.params.geometry.wheel_width, gz, self._root,
                                    backend="python" if backend == "python" else "auto")
            self.soil.add = self._has_external
            self._per_step_truth = True
        self._c = None
        if backend != "python":
            from sil.twin import cstep

            lib = cstep.load()
            if lib is None and backend == "c":
                raise RuntimeError("backend 'c': the C override step is not available: "
                                   + (cstep.unavailable_reason() or "it could not be compiled (no C compiler?)"))
            if lib is not None:
                self._c = cstep.COverride(lib, self.override, self._m, self._d, truth_cfg, hold=hold_cfg,
                                          soil=None if self.soil is None else self.soil.c)
        self.backend = "c" if self._c is not None else "python"
        self._ack_k = 2.0 * self.params.geometry.c / self.params.geometry.L  # k = 2c/L of fA (3.34)
        self._blocks = [_readout_block(np.empty(READOUT_SIZE)) for _ in range(_POOL_N)]
        self._block_i = 0
        self._block_free = sum(map(sys.getrefcount, self._blocks[0]))  # the counts with no Truth out
        self._c_hold = self._c is not None and not self.settings.delay_steps and not self._has_external  # rt_hold applies
        self._rng = np.random.default_rng(self.settings.seed)
        self._ctrl = self._d.ctrl  # cached views (attribute access builds a new wrapper each time)
        self._qpos = self._d.qpos
        self._qvel = self._d.qvel
        self._sensordata = self._d.sensordata
        self._actuator_force = self._d.actuator_force
        self._gather = self._measurement_gather()
        self._nu = int(self._m.nu)
        self._port_only = self.settings.steer_actuation == "port"
        self._noise_on = self.settings.noise.any()
        nz = self.settings.noise  # the arrays' noise, in the order of its draws: (slice of the buffer, σ)
        self._array_noise = tuple((ARRAY_SLICES[k], getattr(nz, k)) for k in _NOISY_ARRAYS if getattr(nz, k) > 0)
        self._delay_n = self.settings.delay_steps
        self._steer_fl_q = int(self._steer_q[0])
        self._ext_force = np.zeros((6, 3))  # [N] wheel axes [long, lat, normal]
        g = np.array(self._m.opt.gravity, dtype=float)
        self._g_unit = tuple((g / np.linalg.norm(g)).tolist()) if np.linalg.norm(g) > 0 else (0.0, 0.0, -1.0)
        if self.settings.rear_lateral_force_N:
            self._ext_force[4:, 1] = self.settings.rear_lateral_force_N
        self._damping0 = np.array(self._m.dof_damping[self._spin_v])
        self._csens = None  # the C readout of sensors() (rt_sensors), with the C step
        if self._c is not None:
            from sil.twin import cstep

            self._csens = cstep.CSensors(cstep.load(), self._m, self._d, self._gather, self._susp_ref, self._g_unit,
                                         _ROLL_PITCH.start, _SUSPENSION.start)
            self._csens_head, self._csens_tail = self._csens.buf[:N_ARRAY_VALUES], self._csens.buf[N_ARRAY_VALUES:]
        self.reset()

    def lock_wheel(self, i: int) -> None:
        """Hold wheel ``i``'s (FL..RR) spin joint from now on (a seized motor, fault ``locked``):
        its spin rate is set to 0 and a spin damping of :data:`LOCK_DAMPING` holds it; the
        wheel then skids over the ground. :meth:`reset` releases it."""
        dof = int(self._spin_v[i])
        self._m.dof_damping[dof] = LOCK_DAMPING
        self._qvel[dof] = 0.0

    # ---- plant contract --------------------------------------------------------------------
    @property
    def model(self) -> mujoco.MjModel:
        return self._m

    @property
    def data(self) -> mujoco.MjData:
        return self._d

    @property
    def t(self) -> float:
        return float(self._d.time)

    @property
    def dt(self) -> float:
        return float(self._m.opt.timestep)

    def reset(self, qhat0: np.ndarray | None = None) -> None:
        """Back to the home keyframe, moved to ``qhat0`` (q̂ (3.32)) or ``settings.initial_qhat``."""
        m, d = self._m, self._d
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        if hasattr(self, "_damping0"):  # release locked wheels (lock_wheel)
            m.dof_damping[self._spin_v] = self._damping0
        q = qhat0 if qhat0 is not None else self.settings.initial_qhat
        if q is not None:
            q = np.asarray(q, dtype=float)
            if q.shape != (11,) or not np.all(np.isfinite(q)):
                raise ParameterError("qhat0: needs 11 finite values (q̂ of (3.32))")
            d.qpos[0:2] = q[0:2]
            qb = d.qpos[3:7].copy()
            qy = np.array([math.cos(q[2] / 2), 0.0, 0.0, math.sin(q[2] / 2)])
            mujoco.mju_mulQuat(d.qpos[3:7], qy, qb)
            d.qpos[self._spin_q] = q[[9, 3, 5, 6, 7, 8]]
            d.qpos[self._steer_q] = q[[10, 4]]
            if q[4] == 0.0 and q[10] != 0.0:
                d.qpos[self._steer_q[1]] = ackermann(self.params, float(q[10]))[0]
        if not self._flat:  # start above the terrain: lift the chassis by the highest ground under a wheel
            mujoco.mj_kinematics(m, d)
            xy = d.xpos[self._wheel_body][:, :2]
            h = max(self.ground_height(float(x), float(y)) for x, y in xy)
            d.qpos[2] += max(h, 0.0) + (1e-3 if h > 0 else 0.0)
        self._ack[0] = math.inf
        self._refit_ackermann()
        self._delay = deque(np.zeros(8) for _ in range(self.settings.delay_steps))
        self._rng = np.random.default_rng(self.settings.seed)
        self._yaw_prev = None
        self._ring[:] = 0.0
        self._ring_sum[:] = 0.0
        self._ring_state[:] = 0
        self._force_last[:] = 0.0
        self._truth_cache = None
        if self.soil is not None:
            self._settle_on_soil()
        elif not self._flat and self.settings.terrain.settle_s > 0:
            self._set_down()
        self._forward()
        self._truth_t = float(d.time)
        if self._per_step_truth:
            if self._c is not None:
                self._c.record()
            else:
                self._record_truth()

    def step(self, tau_wheels: np.ndarray, tau_steer: np.ndarray) -> None:
        """Advance one physics step dt with wheel torques (6,) FL..RR and steering torques (2,) (FL, FR) [N m]."""
        self.step_hold(tau_wheels, tau_steer, 1)

    def step_hold(self, tau_wheels: np.ndarray, tau_steer: np.ndarray, n_steps: int) -> None:
        """Advance ``n_steps`` physics steps with the torques held (a control hold); the same as
        ``n_steps`` calls of :meth:`step` with these torques. :meth:`hold_truth` (``n_steps``)
        then gives the truth of the hold."""
        if (self._c_hold and tau_wheels.__class__ is np.ndarray and tau_steer.__class__ is np.ndarray
                and tau_wheels.shape == _S6 and tau_steer.shape == _S2 and (not self._port_only or tau_steer[1] == 0.0)):
            # C path, (6,) and (2,) arrays given: the hold buffer casts to float64 as np.asarray(dtype=float) does
            u = self._u
            u[:6] = tau_wheels
            u[6:] = tau_steer
            self._c_run(int(n_steps))
            return
        tw = np.asarray(tau_wheels, dtype=float).reshape(-1)
        ts = np.asarray(tau_steer, dtype=float).reshape(-1)
        if tw.shape != (6,) or ts.shape != (2,):
            raise ValueError(f"tau_wheels must be (6,) and tau_steer (2,), got {tw.shape} and {ts.shape}")
        if self._port_only and ts[1] != 0.0 and math.isfinite(float(tw.sum() + ts.sum())):
            raise ValueError("tau_steer[1] (FR) must be 0 with steer_actuation='port' (Remark 5.8); use 'both' for 8 inputs")
        n = int(n_steps)
        if not self._c_hold:
            if not math.isfinite(float(tw.sum() + ts.sum())):
                raise ValueError("torques must be finite")
            for _ in range(n):
                self._step_one(tw, ts)
            self._truth_cache = None
            return
        u = self._u
        u[:6] = tw
        u[6:] = ts
        self._c_run(n)

    def _c_run(self, n: int) -> None:
        """C path: the whole hold of ``n`` steps with the torques in ``self._u`` in rt_hold, which
        stops where the Ackermann quartic is due for a refit (refitted here before each call)."""
        done = 0
        qpos, q, ack = self._qpos, self._steer_fl_q, self._ack
        while done < n:
            if not abs(float(qpos[q]) - ack[0]) < ACKERMANN_REFIT_STEP:  # the test of _refit_ackermann
                self._refit_ackermann()
            k = self._c.hold(n - done)
            if k < 0:
                raise ValueError("torques must be finite")
            done += k
        if n > 0:
            self._truth_t = float(self._t_start[0])
        self._truth_cache = None

    def _step_one(self, tw: np.ndarray, ts: np.ndarray) -> None:
        """One physics step, one piece at a time (the reference of rt_hold, and the path with
        a control delay or external forces)."""
        m, d = self._m, self._d
        lim = self.settings.wheel_torque_limit_Nm
        if lim is not None:  # the motors' peak torque
            tw = np.clip(tw, -lim, lim)
        if self._delay_n:
            self._delay.append(np.concatenate([tw, ts]))
            u = self._delay.popleft()
            self._ctrl[:] = u[: self._nu]
        else:
            self._ctrl[:6] = tw
            self._ctrl[6:] = ts[: self._nu - 6]
        self._refit_ackermann()
        if self._has_external:
            self._apply_external()
        self._truth_t = float(d.time)
        if self._c is not None:
            self._c.step(1, self._per_step_truth)
        else:
            mujoco.mj_step1(m, d)
            edited = self.override.apply(m, d)
            if self.soil is not None:
                edited += self.soil.apply(m, d, add=self._has_external)
            if edited:
                rebuild_constraints(m, d)
            mujoco.mj_step2(m, d)
            if self._per_step_truth:
                self._record_truth()

    def sensors(self) -> "Measurement":
        """The controller's only view of the rover (noise per ``settings.noise``)."""
        cs = self._csens
        if cs is not None:  # the C readout (rt_sensors) of what _sensors_py computes, bit for bit
            cs.read()
            buf = self._csens_head.copy()
            yaw, yaw_rate = self._csens_tail.tolist()
        else:
            buf, yaw, yaw_rate = self._sensors_py()
        if self._yaw_prev is not None:  # continuous yaw (no wrap at +/- pi)
            yaw += 2.0 * math.pi * round((self._yaw_prev - yaw) / (2.0 * math.pi))
        self._yaw_prev = yaw
        if self._noise_on:
            nz = self.settings.noise
            for sl, s in self._array_noise:
                buf[sl] = buf[sl] + self._rng.normal(0.0, s, sl.stop - sl.start)
            if nz.yaw > 0:  # after the arrays, yaw before yaw rate: the draws of every earlier run
                yaw = yaw + float(self._rng.normal(0.0, nz.yaw))
            if nz.yaw_rate > 0:
                yaw_rate = yaw_rate + float(self._rng.normal(0.0, nz.yaw_rate))
        return Measurement.of_buffer(self.t, yaw, yaw_rate, buf)

    def _sensors_py(self) -> tuple[np.ndarray, float, float]:
        """(the Measurement's buffer, yaw in (-pi, pi], yaw rate) without noise: the reference of
        ``rt_sensors`` (the C path of :meth:`sensors`, tests/test_twin_model.py)."""
        qpos, qvel, sd = self._qpos, self._qvel, self._sensordata
        qw, qx, qy, qz = qpos[3:7].tolist()
        yaw = yaw_of_quat(qw, qx, qy, qz)
        wx, wy, wz = qvel[3:6].tolist()  # body-frame angular velocity of the free joint
        # world z component: third row of R(quat) times ω_body
        yaw_rate = 2.0 * (qx * qz - qw * qy) * wx + 2.0 * (qy * qz + qw * qx) * wy + (1.0 - 2.0 * (qx * qx + qy * qy)) * wz
        # attitude against the local vertical (an AHRS): the gravity direction in body axes,
        # ĝ_b = Rᵀ ĝ = (sin β, −sin φ cos β, −cos φ cos β); on an incline the model's gravity is
        # rotated (settings.TwinTerrain), so this reads the slope although the chassis is level
        gx, gy, gz = self._g_unit
        r02, r12, r22 = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        r01, r11, r21 = 2.0 * (qx * qy - qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz + qw * qx)
        r00, r10, r20 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy + qw * qz), 2.0 * (qx * qz - qw * qy)
        gbx, gby, gbz = r00 * gx + r10 * gy + r20 * gz, r01 * gx + r11 * gy + r21 * gz, r02 * gx + r12 * gy + r22 * gz
        # the arrays of the Measurement in one gather from qpos | qvel | sensordata | actuator_force
        # (_measurement_gather): positions, rates, the IMU, the slides' compression from their
        # springref (up is positive) and the drives' actuator force of the step just taken (the
        # delivered torque, after the limit)
        buf = np.concatenate((qpos, qvel, sd, self._actuator_force)).take(self._gather)
        buf[_ROLL_PITCH] = math.atan2(-gby, -gbz), math.asin(max(-1.0, min(1.0, gbx)))
        buf[_SUSPENSION] -= self._susp_ref
        return buf, yaw, yaw_rate

    def _measurement_gather(self) -> np.ndarray:
        """(N_ARRAY_VALUES,) indices into qpos | qvel | sensordata | actuator_force of each value of
        the Measurement's buffer (rovertrac.measurement.ARRAY_SLICES; roll and pitch are computed)."""
        nq, nv, ns = self._qpos.size, self._qvel.size, self._sensordata.size
        v, s, a = nq, nq + nv, nq + nv + ns  # where qvel, sensordata and actuator_force start
        src = {"base_xy": [0, 1], "base_vel_xy": [v, v + 1], "wheel_angle": self._spin_q, "wheel_rate": v + self._spin_v,
               "steer_angle": self._steer_q, "steer_rate": v + self._steer_v,
               "gyro": s + np.arange(self._sens_gyro.start, self._sens_gyro.stop),
               "accel": s + np.arange(self._sens_acc.start, self._sens_acc.stop), "roll_pitch": [0, 0],
               "suspension": self._susp_q, "suspension_rate": v + self._susp_v, "wheel_torque": a + np.arange(6)}
        idx = np.empty(N_ARRAY_VALUES, dtype=np.intp)
        for k, sl in ARRAY_SLICES.items():
            idx[sl] = src[k]
        return idx

    def _sensors_reference(self) -> "Measurement":
        """:meth:`sensors` field by field (noise off): the reference of its gather (tests/test_twin_model.py)."""
        qpos, qvel, sd = self._qpos, self._qvel, self._sensordata
        m = self.sensors()  # yaw, yaw rate and attitude are the same scalar code in both
        return Measurement.of_arrays(self.t, m.yaw, m.yaw_rate, base_xy=qpos[0:2], base_vel_xy=qvel[0:2],
                                     wheel_angle=qpos[self._spin_q], wheel_rate=qvel[self._spin_v],
                                     steer_angle=qpos[self._steer_q], steer_rate=qvel[self._steer_v],
                                     gyro=sd[self._sens_gyro], accel=sd[self._sens_acc], roll_pitch=m.roll_pitch,
                                     suspension=qpos[self._susp_q] - self._susp_ref, suspension_rate=qvel[self._susp_v],
                                     wheel_torque=self._d.actuator_force[:6])

    def truth(self) -> Truth:
        """Per-wheel contact truth of the last step (see class docstring for the time stamp)."""
        if self._truth_cache is None:
            self._truth_cache = self._make_truth(0)
        return self._truth_cache

    def hold_truth(self, n_steps: int) -> Truth:
        """Truth aligned with the torque of the last ``n_steps`` physics steps (one control hold).

        ``force_wheel`` is the contact force of the *first* of those steps: MuJoCo solves it at
        the state the step starts from (the state the controller measured before the hold)
        with the held torque. ``force_wheel_filtered`` is the mean of the per-step contact
        forces over the ``n_steps`` steps (the whole hold interval the torque drives). Both
        come from the per-step truth ring (``truth_filter_s``): with a window shorter than
        the hold the mean covers the window only (``extra["hold_steps"]`` says how many
        steps it holds), and without per-step truth both are the last step's force. Slips,
        contact and pose are those of the last step. ``extra["hold_complete"]`` is True when
        the ring held all ``n_steps`` steps.
        """
        return self._make_truth(max(int(n_steps), 0), hold=True)

    def _make_truth(self, n_hold: int, hold: bool = False) -> Truth:
        """The Truth of the last step (``hold=False``) or of the last ``n_hold`` steps, from one readout."""
        if self._c is not None:
            m = self._c.readout(n_hold)
            blk = self._free_block()
            b = blk[0]
            np.copyto(b, self._c.readout_buf)
        else:
            b, m = self._py_readout(n_hold)
            b.setflags(write=False)
            blk = _readout_block(b)
        _, force, filt, slip, axes, pose, susp, first, mean = blk
        dp, ds = b[_STEER].tolist()
        inc = _IN_CONTACT[int(b[_MASK])]
        extra = {"ackermann_residual_rad": ds - ackermann_terms(self._ack_k, math.sin(dp), math.cos(dp))[0],  # δs - fA(δp) (3.34)
                 "ncon": int(self._d.ncon), "filter_window_s": self._filter_window_s, "wheel_axes": axes, "susp_m": susp}
        if self.soil is not None:  # (6, 5) sinkage, rut depth, slip, torque, motion resistance (soil.SOIL_COLUMNS)
            extra["soil"] = self.soil.cols.copy()
        if not hold:
            return Truth._of(self._truth_t, force, filt, slip, inc, pose, extra)
        extra["hold_steps"] = m
        extra["hold_complete"] = (n_hold <= 1) if not self._filter_n else m == n_hold
        return Truth._of(self._truth_t - (m - 1) * self.dt, first, mean, slip, inc, pose, extra)

    def _free_block(self) -> tuple[np.ndarray, ...]:
        """The next readout block of the pool that nothing outside the pool refers to (no Truth
        handed out, no view of one is alive: every reference count at its pool-only value), else
        a new block in its place; so a Truth, once returned, is never written again."""
        i = self._block_i = (self._block_i + 1) % _POOL_N
        blk = self._blocks[i]
        if sum(map(sys.getrefcount, blk)) != self._block_free:
            blk = self._blocks[i] = _readout_block(np.empty(READOUT_SIZE))
        return blk

    def _py_readout(self, n_hold: int) -> tuple[np.ndarray, int]:
        """The readout block of ``rt_readout`` (layout ``cstep.READOUT``) in numpy: the reference."""
        b = np.empty(READOUT_SIZE)
        put = lambda k, v: b.__setitem__(READOUT_SLICES[k][0], np.asarray(v, dtype=float).reshape(-1))  # noqa: E731
        force, slip, inc, axes = self._wheel_truth()
        fill = int(self._ring_state[1]) if self._filter_n else 0
        put("force", force)
        put("force_filtered", self._ring_sum / fill if fill else force)
        put("slip", slip)
        put("in_contact", inc)
        put("contact_mask", [sum(1 << w for w in range(6) if inc[w])])
        put("wheel_axes", axes)
        d = self._d
        yaw = yaw_of_quat(*d.xquat[self._chassis].tolist())
        put("base_pose", [*d.xpos[self._chassis], yaw])
        put("susp", d.qpos[self._susp_q])
        put("steer", d.qpos[self._steer_q])
        if not self._filter_n:
            put("hold_first", force)
            put("hold_mean", force)
            return b, 1
        nxt = int(self._ring_state[0])
        m = max(1, min(n_hold, fill, self._filter_n))
        idx = (nxt - m + np.arange(m)) % self._filter_n  # the last m per-step records, oldest first
        seg = self._ring[idx]
        put("hold_first", seg[0])
        put("hold_mean", seg.mean(axis=0))
        return b, m

    def visual_poses(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """(names, pos (7, 3) [m], quat_wxyz (7, 4)) of chassis + FL..RR wheels (last kinematics pass)."""
        ids = self._visual_ids
        d = self._d
        return self._visual_names, d.xpos.take(ids, axis=0), d.xquat.take(ids, axis=0)  # copies (take: 0.9 µs, [ids] 2.8)

    def set_wheel_forces(self, force_wheel: np.ndarray) -> None:
        """Constant external force (6, 3) [N] per wheel in wheel axes [long, lat, normal], applied at the
        contact point (below the wheel centre) from the next step on. Replaces ``rear_lateral_force_N``."""
        f = np.array(force_wheel, dtype=float)
        if f.shape != (6, 3) or not np.all(np.isfinite(f)):
            raise ValueError("force_wheel must be a finite (6, 3) array")
        self._ext_force = f
        self._has_external = True
        self._c_hold = False
        if self.soil is not None:
            self.soil.add = True

    def ground_height(self, x: float, y: float) -> float:
        """[m] terrain height at world (x, y): 0 on a plane, bilinear in the heightfield otherwise."""
        if self._flat:
            return 0.0
        m = self._m
        g = m.geom("terrain").id
        h = int(m.geom_dataid[g])
        nr, nc = int(m.hfield_nrow[h]), int(m.hfield_ncol[h])
        sx, sy, sz, _ = m.hfield_size[h]
        adr = int(m.hfield_adr[h])
        z = m.hfield_data[adr:adr + nr * nc].reshape(nr, nc)
        px, py = x - m.geom_pos[g][0], y - m.geom_pos[g][1]
        fc = np.clip((px + sx) / (2 * sx) * (nc - 1), 0, nc - 1)
        fr = np.clip((py + sy) / (2 * sy) * (nr - 1), 0, nr - 1)
        c0, r0 = min(int(fc), nc - 2), min(int(fr), nr - 2)
        a, b = fc - c0, fr - r0
        v = (1 - a) * (1 - b) * z[r0, c0] + a * (1 - b) * z[r0, c0 + 1] + (1 - a) * b * z[r0 + 1, c0] + a * b * z[r0 + 1, c0 + 1]
        return float(v * sz + m.geom_pos[g][2])

    def ackermann_residual(self) -> float:
        """[rad] δs - fA(δp) (3.34) at the current state."""
        dp, ds = self._d.qpos[self._steer_q]
        return float(ds - ackermann(self.params, float(dp))[0])

    # ---- internals -------------------------------------------------------------------------
    def _forward(self) -> None:
        """mj_forward with the override (readouts match what a step would use)."""
        m, d = self._m, self._d
        if self._c is not None:
            self._c.forward()
            return
        mujoco.mj_step1(m, d)
        edited = self.override.apply(m, d)
        if self.soil is not None:
            memory, self.soil.memory = self.soil.memory, False  # a readout presses no rut
            edited += self.soil.apply(m, d, add=self._has_external)
            self.soil.memory = memory
        if edited:
            rebuild_constraints(m, d)
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        mujoco.mj_fwdConstraint(m, d)
        mujoco.mj_sensorAcc(m, d)

    def _braked_steps(self, settle_s: float, hold_steer: bool = False) -> float:
        """``settle_s`` of physics with the parking brakes on (wheel torque −SETTLE_BRAKE_NMS ω, a
        spin-rate damper that also holds the rover on a slope); ``hold_steer``: the port steering
        held at its start angle by a stiff PD (SETTLE_STEER_NM_PER_RAD, SETTLE_BRAKE_NMS), else no
        steering torque. Returns the clock before the steps."""
        t0 = float(self._d.time)
        ts = np.zeros(2)
        q, v = int(self._steer_q[0]), int(self._steer_v[0])
        d0 = float(self._qpos[q])
        for _ in range(int(round(settle_s / self.dt))):
            if hold_steer:
                ts[0] = -SETTLE_STEER_NM_PER_RAD * (float(self._qpos[q]) - d0) - SETTLE_BRAKE_NMS * float(self._qvel[v])
            self._step_one(-SETTLE_BRAKE_NMS * self._qvel[self._spin_v], ts)
        return t0

    def _restart_clock(self, t0: float) -> None:
        """Back to the reset time ``t0`` after a set-down, with the truth filter and the last force empty."""
        self._d.time = t0
        self._ring[:] = 0.0
        self._ring_sum[:] = 0.0
        self._ring_state[:] = 0
        self._force_last[:] = 0.0

    def _set_down(self) -> None:
        """Set the rover down at rest on the heightfield before t = 0 (``terrain.settle_s`` of braked
        physics, then the clock restarts at the reset time). Without it the run starts with the
        drop from the lifted start pose: every wheel in the air for about 30 ms, then a landing whose
        bounce lasts about 0.5 s (docs/results.md, "Rest start on the heightfield")."""
        self._restart_clock(self._braked_steps(self.settings.terrain.settle_s, hold_steer=True))

    def _settle_on_soil(self) -> None:
        """Set the rover down on the soil before t = 0: ``soil.settle_s`` of physics with the
        wheels braked (:meth:`_braked_steps`) on memoryless soil (Bekker as a nonlinear elastic ground, so the drop leaves no
        rut of its overshoot), then the resting wheels press their ruts and the clock restarts at
        the reset time (docs/scenarios.md, ``terrain.soil.settle_s``)."""
        d, soil = self._d, self.soil
        soil.reset()
        soil.memory = False
        t0 = self._braked_steps(soil.settings.settle_s)
        soil.memory = True
        mujoco.mj_kinematics(self._m, d)
        mujoco.mj_comPos(self._m, d)
        mujoco.mj_comVel(self._m, d)
        soil.compute(d)  # presses the resting footprints
        self._restart_clock(t0)

    def _refit_ackermann(self) -> None:
        # The equality holds δs = Σ a_k δp^k; refit the quartic to fA (3.34) on a small window
        # around the current δp, so the residual of the polynomial is ~1e-10 rad.
        dp = float(self._qpos[self._steer_fl_q])
        if abs(dp - self._ack[0]) < ACKERMANN_REFIT_STEP:  # the same test as rt_hold in _cstep.c
            return
        self._ack[0] = dp
        self._m.eq_data[self._eq_ack, :5] = ackermann_polycoef(self.params, dp, ACKERMANN_REFIT_HALF_WIDTH)

    def _centre_contact_mask(self) -> np.ndarray:
        """(6,) bool: wheels whose contacts the override moves onto the mid-plane (``settings.wheel_contact``;
        ``"steered"``: the steered front wheels; ``"tread"`` places its own points, ``_tread_slices``)."""
        wc = self.settings.wheel_contact
        steered = np.array([w in ("FL", "FR") for w in WHEELS])
        return steered if wc == "steered" else np.full(6, wc == "centre")

    def _tread_slices(self) -> np.ndarray:
        """(6,) int: soft contact slices per wheel (``"tread"``: TREAD_SLICES across the centre and rear
        wheels, one under the steering axis of each steered wheel; else 0 = MuJoCo's contacts)."""
        if self.settings.wheel_contact != "tread":
            return np.zeros(6, dtype=np.int64)
        return np.array([1 if w in ("FL", "FR") else TREAD_SLICES for w in WHEELS])

    def _wheel_axes(self) -> np.ndarray:
        """(6, 3, 3) rows [long, lat, normal] (world) of each wheel's ground-contact frame.

        normal = ground normal n at the wheel, long = axle x n normalised (rolling direction),
        lat = n x long (the axle projected on the ground). A tilted wheel's normal force thus
        stays out of the lateral channel.
        """
        d = self._d
        lat = d.xmat[self._wheel_body][:, [1, 4, 7]]
        nrm = np.tile([0.0, 0.0, 1.0], (6, 1)) if self._flat else self.override.wheel_normal
        lon = cross3(lat, nrm)
        lon /= np.sqrt(np.einsum("ij,ij->i", lon, lon))[:, None]
        lat_g = cross3(nrm, lon)  # the axle projected on the ground plane
        return np.stack([lon, lat_g, nrm], axis=1)

    def _wheel_truth(self):
        d = self._d
        s = d.sensordata[self._sens_contact]  # (6, 7)
        inc = s[:, 0] > 0
        axes = self._wheel_axes()
        force = np.einsum("wij,wj->wi", axes, s[:, 1:4])
        c = d.subtree_com[self._root]
        cv = d.cvel[self._wheel_body]  # [ang, lin] about the subtree CoM of the root
        vp = cv[:, 3:] + cross3(cv[:, :3], s[:, 4:7] - c)
        slip = np.einsum("wij,wj->wi", axes[:, :2], vp)
        slip[~inc] = 0.0
        if self.soil is not None:  # wheels on soil: the soil's force, the wheel-centre frame and slip
            so = self.soil.on_soil
            if so.any():
                force[so] = self.soil.force[so]
                axes[so] = self.soil.axes[so]
                inc = inc.copy()
                inc[so] = self.soil.force[so, 2] > 0.0
                slip[so] = np.where(inc[so, None], self.soil.slip_vel[so], 0.0)
        return force, slip, inc, axes

    def _record_truth(self) -> None:
        force, _, _, _ = self._wheel_truth()
        self._force_last[:] = force
        if self._filter_n:  # same arithmetic as rt_record in _cstep.c
            k = int(self._ring_state[0])
            self._ring_sum += force - self._ring[k]
            self._ring[k] = force
            self._ring_state[0] = (k + 1) % self._filter_n
            self._ring_state[1] = min(int(self._ring_state[1]) + 1, self._filter_n)
            if self._ring_state[0] == 0:
                self._ring_sum[:] = self._ring.sum(axis=0)

    def _apply_external(self) -> None:
        d = self._d
        ext = self._ext_force
        rr = self.settings.rolling_resistance
        if rr > 0:
            n = np.maximum(self._force_last[:, 2], 0.0)
            w = d.qvel[self._spin_v]
            d.qfrc_applied[self._spin_v] = -rr * n * self.params.geometry.Rw * np.tanh(w / ROLLING_OMEGA0)
        if not ext.any():
            d.xfrc_applied[self._wheel_body] = 0.0
            return
        axes = self._wheel_axes()
        fw = np.einsum("wij,wi->wj", axes, ext)  # world force
        arm = -self.params.geometry.Rw * axes[:, 2]  # contact point relative to the wheel centre
        d.xfrc_applied[self._wheel_body, :3] = fw
        d.xfrc_applied[self._wheel_body, 3:] = cross3(arm, fw)
