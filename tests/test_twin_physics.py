"""Twin behaviour: parking drift, slope creep, Ackermann, warnings, determinism, the plant contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac.measurement import Measurement
from rovertrac.model.full import ackermann
from rovertrac.params import builtin
from sil.plants.truth import Truth
from sil.twin import SensorNoise, TwinTerrain, Twin, TwinSettings

Z6, Z2 = np.zeros(6), np.zeros(2)
NOF = dict(truth_filter_s=0.0)


def test_parked_on_flat_drifts_less_than_1mm_in_10s():
    tw = Twin(settings=TwinSettings(**NOF))
    p0 = tw.sensors().base_xy
    for _ in range(10000):
        tw.step(Z6, Z2)
    s = tw.sensors()
    assert s.t == pytest.approx(10.0)
    assert np.linalg.norm(s.base_xy - p0) <= 1e-3
    assert abs(s.yaw) <= 1e-6


def _hold(tw: Twin, steps: int, record_from: int):
    """PD on the measured wheel and steering angles (wheels held); returns the positions at record_from and end."""
    s0 = tw.sensors()
    w0, d0 = s0.wheel_angle.copy(), s0.steer_angle[0]
    pa = ta = None
    for k in range(steps):
        s = tw.sensors()
        if k == record_from:
            pa, ta = s.base_xy.copy(), s.t
        tw.step(-3000.0 * (s.wheel_angle - w0) - 100.0 * s.wheel_rate,
                np.array([-2000.0 * (s.steer_angle[0] - d0) - 100.0 * s.steer_rate[0], 0.0]))
    s = tw.sensors()
    return pa, ta, s


# [m/s] creep bound per wheel contact: MuJoCo's contacts (``steered``, measured 34 um/s; mujoco.md: 20 um/s
# with impratio 10); the default ``tread`` softens the friction rows' reference with the normal's
# (sil/twin/override.py), so the soft friction creeps more (measured 123 um/s; docs/results.md)
CREEP_BOUND = {"steered": 50e-6, "tread": 150e-6}


@pytest.mark.slow
@pytest.mark.parametrize("wheel_contact", ["steered", "tread"])
def test_creep_on_10deg_slope_with_wheels_held(wheel_contact):
    tw = Twin(settings=TwinSettings(terrain=TwinTerrain(kind="incline", incline_deg=10.0, incline_heading_deg=30.0),
                                    wheel_contact=wheel_contact, **NOF))
    pa, ta, s = _hold(tw, 5000, 2500)
    creep = np.linalg.norm(s.base_xy - pa) / (s.t - ta)
    assert creep <= CREEP_BOUND[wheel_contact], creep


def test_incline_gravity_is_the_slope():
    """On the 10 deg incline the accelerometer (specific force) at rest reads g rotated by the slope."""
    tw = Twin(settings=TwinSettings(terrain=TwinTerrain(kind="incline", incline_deg=10.0), **NOF))
    _, _, s = _hold(tw, 1500, 0)
    g = builtin("thesis-ch5").inertia.gu
    assert np.linalg.norm(s.accel) == pytest.approx(g, rel=1e-3)
    # normal loads sum to m g cos(10 deg)
    n = tw.truth().force_wheel[:, 2].sum()
    assert n == pytest.approx(840.0 * g * math.cos(math.radians(10.0)), rel=2e-3)


def test_ackermann_residual_over_the_steering_range():
    tw = Twin(settings=TwinSettings(**NOF))
    T = 4.0
    n = int(T / tw.dt)
    res, dps = [], []
    for k in range(n):
        s = tw.sensors()
        dref = 0.62 * math.sin(2 * math.pi * k * tw.dt / T)
        tw.step(np.full(6, 5.0), np.array([600.0 * (dref - s.steer_angle[0]) - 60.0 * s.steer_rate[0], 0.0]))
        res.append(abs(tw.ackermann_residual()))
        dps.append(s.steer_angle[0])
    assert min(dps) < -0.6 and max(dps) > 0.59
    assert max(res) <= 1e-4, max(res)
    # the residual is against the exact law (3.34), not the fitted polynomial
    s = tw.sensors()
    assert s.steer_angle[1] == pytest.approx(ackermann(tw.params, s.steer_angle[0])[0], abs=1e-4)


@pytest.mark.parametrize("terrain", [TwinTerrain(), TwinTerrain(kind="incline", incline_deg=8.0, incline_heading_deg=120.0),
                                     TwinTerrain(kind="heightfield")], ids=["flat", "incline", "heightfield"])
@pytest.mark.parametrize("cone", ["box", "elliptic", "pyramidal"])
def test_no_mujoco_warning_under_random_torques(terrain, cone):
    tw = Twin(settings=TwinSettings(terrain=terrain, cone=cone, steer_actuation="both", **NOF))
    rng = np.random.default_rng(7)
    for k in range(5000):
        if k % 50 == 0:
            u = rng.uniform(-60, 60, 6)
            v = rng.uniform(-40, 40, 2)
        tw.step(u, v)
    assert all(int(w.number) == 0 for w in tw.data.warning), [(i, int(w.number)) for i, w in enumerate(tw.data.warning)]
    assert np.all(np.isfinite(tw.data.qpos))


def test_same_seed_same_final_state():
    def run():
        tw = Twin(settings=TwinSettings(noise=SensorNoise(yaw=0.01, wheel_rate=0.1), seed=3, delay_steps=2))
        rng = np.random.default_rng(5)
        ms = []
        for _ in range(1500):
            m = tw.sensors()
            ms.append(m.yaw)
            tw.step(rng.normal(0, 20, 6) - 5 * m.wheel_rate, np.array([-50 * m.steer_angle[0], 0.0]))
        return tw.data.qpos.copy(), tw.data.qvel.copy(), np.array(ms)

    a, b = run(), run()
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def test_plant_contract_and_time_stamps():
    tw = Twin()
    assert tw.t == 0.0 and tw.dt == 0.001
    m0 = tw.sensors()
    assert isinstance(m0, Measurement) and m0.t == 0.0
    tw.step(np.full(6, 5.0), Z2)
    tr = tw.truth()
    assert isinstance(tr, Truth)
    assert tr.t == 0.0  # forces of the step that started at t = 0
    assert tw.sensors().t == pytest.approx(0.001)
    assert tr.force_wheel.shape == (6, 3) and tr.slip_vel.shape == (6, 2) and tr.in_contact.shape == (6,)
    assert not tr.force_wheel.flags.writeable
    names, pos, quat = tw.visual_poses()
    assert names == ("chassis", "FL", "FR", "CL", "CR", "RL", "RR") and pos.shape == (7, 3) and quat.shape == (7, 4)
    with pytest.raises(ValueError, match="tau_steer"):
        tw.step(Z6, np.array([0.0, 1.0]))  # port-only actuation (Remark 5.8)
    with pytest.raises(ValueError):
        tw.step(np.zeros(5), Z2)


def _turn_step(tw: Twin, k: int, sign: float = 1.0) -> Measurement:
    s = tw.sensors()
    dref = sign * min(0.4, 0.4 * k / 1000)
    tw.step(np.full(6, 15.0), np.array([400.0 * (dref - s.steer_angle[0]) - 40.0 * s.steer_rate[0], 0.0]))
    return s


def test_measurement_is_continuous_in_yaw_through_pi():
    q = np.zeros(11)
    q[2] = math.pi - 0.2
    tw = Twin(settings=TwinSettings(initial_qhat=tuple(q), **NOF))
    s = tw.sensors()
    assert s.yaw == pytest.approx(math.pi - 0.2, abs=1e-3)
    yaws = [_turn_step(tw, k).yaw for k in range(2500)]
    assert max(yaws) > math.pi + 0.05  # passed pi without wrapping
    assert np.all(np.abs(np.diff(yaws)) < 0.01)


def test_gyro_and_yaw_rate_agree():
    tw = Twin(settings=TwinSettings(**NOF))
    for k in range(2000):
        _turn_step(tw, k)
    s = tw.sensors()
    assert abs(s.yaw_rate) > 0.05
    # the gyro is MuJoCo's sensor of the last step (one step older than the joint states)
    assert s.gyro[2] == pytest.approx(s.yaw_rate, rel=1e-2)


def test_control_delay_shifts_the_response_by_k_steps():
    """delay k with torque from step 0 == no delay with the same torque from step k (exactly)."""
    k, n = 7, 200
    a = Twin(settings=TwinSettings(delay_steps=k, **NOF))
    b = Twin(settings=TwinSettings(**NOF))
    for i in range(n):
        a.step(np.full(6, 10.0), Z2)
        b.step(np.full(6, 10.0) if i >= k else Z6, Z2)
    assert np.array_equal(a.data.qpos, b.data.qpos)
    c = Twin(settings=TwinSettings(**NOF))
    for i in range(n):
        c.step(np.full(6, 10.0), Z2)
    assert not np.array_equal(a.data.qpos, c.data.qpos)


def test_sensor_noise_has_the_stated_std():
    tw = Twin(settings=TwinSettings(noise=SensorNoise(base_xy=0.01, wheel_angle=0.002), seed=1, **NOF))
    xs = np.array([tw.sensors().base_xy for _ in range(2000)])
    ws = np.array([tw.sensors().wheel_angle for _ in range(2000)])
    assert xs.std() == pytest.approx(0.01, rel=0.05)
    assert ws.std() == pytest.approx(0.002, rel=0.05)


def test_applied_rear_lateral_force_pushes_the_rear_sideways():
    """140 N on each rear wheel (Table 4.1's ϖ) on a parked rover: the rear lateral friction is 0, so the
    front and centre lateral friction must hold it; the rover yaws until they do."""
    tw = Twin(settings=TwinSettings(rear_lateral_force_N=20.0, **NOF))
    for _ in range(1500):
        tw.step(Z6, Z2)
    tr = tw.truth()
    lat = tr.force_wheel[:, 1]
    # lateral balance of the rover (free wheels spin, longitudinal forces ~ 0): ground lateral = -applied
    assert lat.sum() == pytest.approx(-40.0, abs=1.0)
    assert np.abs(lat[4:]).max() <= 1e-3


def test_rolling_resistance_decelerates_a_coasting_rover():
    v = []
    for crr in (0.0, 0.05):
        tw = Twin(settings=TwinSettings(rolling_resistance=crr, **NOF))
        for _ in range(1000):
            tw.step(np.full(6, 10.0), Z2)
        for _ in range(1000):
            tw.step(Z6, Z2)
        v.append(tw.sensors().base_vel_xy[0])
    # torque c_rr N Rw on each rolling wheel for 2 s: Δv = c_rr W / (m + 6 Jwy / Rw^2) * 2 s
    p = builtin("thesis-ch5")
    W = p.inertia.m_total * p.inertia.gu
    m_eff = p.inertia.m_total + 6 * p.inertia.Jwy / p.geometry.Rw**2
    assert v[0] - v[1] == pytest.approx(0.05 * W / m_eff * 2.0, rel=0.02)


def test_yaw_of_quat_is_the_z_angle_of_the_zyx_euler_decomposition():
    """The twin's one yaw formula (sensors and truth) against scipy's intrinsic Z-Y-X angles."""
    from scipy.spatial.transform import Rotation

    from sil.twin.twin import yaw_of_quat

    rng = np.random.default_rng(3)
    eul = np.column_stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(-1.4, 1.4, 300), rng.uniform(-np.pi, np.pi, 300)])
    quat = Rotation.from_euler("ZYX", eul).as_quat(scalar_first=True)
    got = np.array([yaw_of_quat(*q) for q in quat.tolist()])
    np.testing.assert_allclose(np.angle(np.exp(1j * (got - eul[:, 0]))), 0.0, atol=1e-9)
