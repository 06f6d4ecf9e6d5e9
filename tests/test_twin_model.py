"""The generated MJCF of the twin: bytes, layout, mass matrix, static loads, validation."""

from __future__ import annotations

import math
import os
import re

import mujoco
import numpy as np
import pytest

from rovertrac.model.full import mass_matrix
from rovertrac.params import ParameterError, builtin
from rovertrac.wheels import WHEELS
from sil.twin import TwinTerrain, Twin, TwinSettings, export_xml
from sil.twin import mjcf

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL_DIR = os.path.join(ROOT, "models", "lunar_rover")
Z6, Z2 = np.zeros(6), np.zeros(2)


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
# Tolerance of the numeric comparison. The committed XML holds least-squares fits (the
# Ackermann ``polycoef``), whose last digits depend on the LAPACK/BLAS build: numpy 2.4.6 /
# scipy 1.17.1 builds were seen to differ by 4e-12 relative. 1e-9 relative is three orders
# above that spread and far below any change of the model (a parameter change moves the
# written values by more than 1e-6).
_RTOL, _ATOL = 1e-9, 1e-12


def _xml_differences(committed: str, generated: str) -> list[str]:
    """Differences between two MJCF texts: the text between numbers must match exactly,
    the numbers within ``_RTOL``/``_ATOL``."""
    a_nums, b_nums = _NUMBER.findall(committed), _NUMBER.findall(generated)
    a_text, b_text = _NUMBER.split(committed), _NUMBER.split(generated)
    if a_text != b_text or len(a_nums) != len(b_nums):
        lines = [f"line {i + 1}: {x!r} != {y!r}" for i, (x, y) in
                 enumerate(zip(_NUMBER.sub("#", committed).splitlines(), _NUMBER.sub("#", generated).splitlines())) if x != y]
        return lines[:5] or ["different number of lines or numbers"]
    out = []
    for x, y in zip(a_nums, b_nums):
        fx, fy = float(x), float(y)
        if abs(fx - fy) > _ATOL + _RTOL * max(abs(fx), abs(fy)):
            out.append(f"{x} != {y}")
    return out


def test_regenerated_xml_matches_committed_files():
    for name, text in mjcf.generate(builtin("thesis-ch5")).items():
        with open(os.path.join(MODEL_DIR, name), encoding="utf-8") as fh:
            diffs = _xml_differences(fh.read(), text)
        assert not diffs, (f"models/lunar_rover/{name} no longer matches its generator (sil/twin/mjcf.py, parameter set "
                           f"thesis-ch5): {diffs[:5]}. If you changed the generator or the parameters on purpose, "
                           "regenerate with `python tools/generate_model.py` and commit the files; otherwise it is a bug.")


def test_xml_comparison_can_fail():
    base = '<joint polycoef="0.0027597061872219413 1.0393301347844712"/>'
    assert not _xml_differences(base, '<joint polycoef="0.002759706187222185 1.0393301347844712"/>')  # last-digit LAPACK spread
    assert _xml_differences(base, '<joint polycoef="0.0027597071872219413 1.0393301347844712"/>')  # 4e-7 relative
    assert _xml_differences(base, '<joint polycoef="0.0027597061872219413 1.0393301347844712" x="1"/>')  # structure
    assert _xml_differences(base, '<joint polycoef="0.0027597061872219413"/>')


def test_generation_is_deterministic_and_follows_parameters():
    a = mjcf.generate(builtin("thesis-ch5"))
    assert a == mjcf.generate(builtin("thesis-ch5"))
    b = mjcf.generate(builtin("thesis-ch4"))
    assert b["rover.xml"] != a["rover.xml"]


def test_menagerie_layout():
    m = mujoco.MjModel.from_xml_path(os.path.join(MODEL_DIR, "scene.xml"))
    text = open(os.path.join(MODEL_DIR, "rover.xml")).read()
    assert '<compiler angle="radian" autolimits="true"' in text
    assert m.key("home").id == 0
    for w in WHEELS:
        assert m.geom_group[m.geom(f"{w}_visual").id] == 2
        assert m.geom_contype[m.geom(f"{w}_visual").id] == 0 and m.geom_conaffinity[m.geom(f"{w}_visual").id] == 0
        for ab in "ab":
            assert m.geom_group[m.geom(f"{w}_collision_{ab}").id] == 3
    # actuator order = controller input order: FL..RR drives, then steering FL, FR
    assert [m.actuator(i).name for i in range(m.nu)] == [f"drive_{w}" for w in WHEELS] + ["steer_FL", "steer_FR"]
    # every actuator limited (ctrlrange = forcerange): drives at the committed model's motor peak torque,
    # steering at the steering motors' peak
    lim, slim = mjcf.MOTOR_PEAK_TORQUE_NM, mjcf.STEER_PEAK_TORQUE_NM
    assert m.actuator_ctrllimited[:6].all() and m.actuator_forcelimited[:6].all()
    np.testing.assert_array_equal(m.actuator_ctrlrange[:6], np.tile([-lim, lim], (6, 1)))
    np.testing.assert_array_equal(m.actuator_forcerange[:6], np.tile([-lim, lim], (6, 1)))
    assert m.actuator_ctrllimited[6:].all() and m.actuator_forcelimited[6:].all()
    np.testing.assert_array_equal(m.actuator_ctrlrange[6:], np.tile([-slim, slim], (2, 1)))
    np.testing.assert_array_equal(m.actuator_forcerange[6:], np.tile([-slim, slim], (2, 1)))
    mujoco.MjModel.from_xml_path(os.path.join(MODEL_DIR, "scene_terrain.xml"))


@pytest.mark.parametrize("theta, dp", [(0.0, 0.0), (0.7, 0.3), (-2.1, -0.45)])
def test_planar_mass_matrix_matches_rovertrac(theta, dp):
    """MuJoCo's M restricted to q̂'s 11 coordinates (suspension at 0, chassis level) equals M̂(θ) (Appendix A)."""
    p = builtin("thesis-ch5")
    tw = Twin(p, TwinSettings(), backend="python")
    m, d = tw.model, tw.data
    d.qpos[:] = m.qpos0
    d.qpos[2] = p.geometry.Rw + 0.5  # in the air: no contact needed
    d.qpos[3:7] = [math.cos(theta / 2), 0, 0, math.sin(theta / 2)]
    d.qpos[m.jnt_qposadr[m.joint("steer_FL").id]] = dp
    d.qpos[m.jnt_qposadr[m.joint("steer_FR").id]] = 0.37 * dp
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dof = lambda n: m.jnt_dofadr[m.joint(n).id]  # noqa: E731
    # q̂ = [xb yb θ ψs δs ψ1 ψ2 ψ3 ψ4 ψp δp]; free joint dofs 0, 1 (world x, y) and 5 (body z = world z, level)
    idx = [0, 1, 5, dof("spin_FR"), dof("steer_FR"), dof("spin_CL"), dof("spin_CR"), dof("spin_RL"), dof("spin_RR"),
           dof("spin_FL"), dof("steer_FL")]
    Mmj = M[np.ix_(idx, idx)]
    Mh = mass_matrix(p, theta)
    scale = np.abs(Mh).max()
    assert np.abs(Mmj - Mh).max() <= 1e-6 * scale, np.abs(Mmj - Mh).max()


def _static_estimate(p):
    """Quasi-static normal loads at τ = 0 from (5.15), FL..RR (via rovertrac.estimation)."""
    try:
        from rovertrac import estimation as est
    except ImportError:  # traction helper not landed: (5.64)-(5.69) statics, Table 5.2 numbers
        return None
    nfm = est.normal_force_model(p)
    return est.normal_to_wheels(est.normal_forces(nfm, p, 0.0, np.zeros(8), np.zeros(7)))


@pytest.mark.parametrize("cone", ["box", "elliptic"])
def test_static_loads_on_flat(cone):
    p = builtin("thesis-ch5")
    tw = Twin(p, TwinSettings(cone=cone))
    for _ in range(2000):
        tw.step(Z6, Z2)
    n = tw.truth().force_wheel_filtered[:, 2]
    W = p.inertia.m_total * p.inertia.gu
    assert abs(n.sum() - W) <= 1e-3 * W
    est = _static_estimate(p)
    table = np.array([190.4, 190.4, 228.5, 228.5, 266.6, 266.6])  # (5.64)-(5.69) with Table 5.2 (thesis-errata item 3)
    if est is not None:
        assert np.allclose(est, table, atol=0.06)
    ref = est if est is not None else table
    assert np.all(np.abs(n - ref) <= 0.02 * ref), (n, ref)


def test_static_state_of_generator_is_the_rigid_body_statics():
    st = mjcf.static_state(builtin("thesis-ch5"))
    assert np.allclose(st.normal_force_N, [190.4, 190.4, 228.48, 228.48, 266.56, 266.56], atol=0.005)
    assert st.sag_m == pytest.approx(979.2 / 270000.0)


def test_export_xml_compiles_and_reflects_settings(tmp_path):
    path = tmp_path / "x.xml"
    text = export_xml(builtin("thesis-ch5"), TwinSettings(cone="pyramidal", terrain=TwinTerrain(kind="heightfield")), str(path))
    assert path.read_text() == text
    m = mujoco.MjModel.from_xml_string(text)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.nhfield == 1


@pytest.mark.parametrize("kw, field", [
    (dict(cone="cubic"), "twin.cone"),
    (dict(dt_s=0.5), "twin.dt_s"),
    (dict(delay_steps=-1), "twin.delay_steps"),
    (dict(steer_actuation="none"), "twin.steer_actuation"),
    (dict(initial_qhat=(0.0,) * 3), "twin.initial_qhat"),
])
def test_settings_errors_name_the_field(kw, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        TwinSettings(**kw)


def test_fine_heightfield_with_cylinder_wheels_is_rejected():
    with pytest.raises(ParameterError, match=r"terrain\.cell_m"):
        TwinTerrain(kind="heightfield", cell_m=0.05)
    TwinTerrain(kind="heightfield", cell_m=0.05, wheel_collision="capsule")  # capsule wheels allowed


def test_heightfield_from_npy(tmp_path):
    h = mjcf.procedural_heights(3, 41, 0.25, 0.04, 1.5)
    path = tmp_path / "h.npy"
    np.save(path, h)
    tw = Twin(settings=TwinSettings(terrain=TwinTerrain(kind="heightfield", hfield_path=str(path), size_m=10.0)))
    for _ in range(500):
        tw.step(Z6, Z2)
    assert tw.truth().in_contact.all()


def _write_png(path, a):
    """8-bit grey PNG writer (zlib only), for the heightfield test."""
    import struct
    import zlib

    a = (np.clip(a, 0, 1) * 255).astype(np.uint8)
    raw = b"".join(b"\x00" + r.tobytes() for r in a)

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", a.shape[1], a.shape[0], 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.mark.parametrize("terrain", ["png", "capsule_fine"])
def test_heightfield_loads_carry_the_weight(tmp_path, terrain):
    if terrain == "png":
        path = tmp_path / "flat.png"
        _write_png(path, np.zeros((41, 41)))
        spec = TwinTerrain(kind="heightfield", hfield_path=str(path), size_m=10.0)
    else:
        spec = TwinTerrain(kind="heightfield", cell_m=0.05, size_m=8.0, wheel_collision="capsule")
    p = builtin("thesis-ch5")
    tw = Twin(p, TwinSettings(terrain=spec))
    for _ in range(800):
        tw.step(Z6, Z2)
    n = tw.truth().force_wheel_filtered[:, 2]
    assert n.sum() == pytest.approx(p.inertia.m_total * p.inertia.gu, rel=1e-3)
    assert np.all(n > 150.0)


def test_ground_height_matches_the_procedural_terrain_and_reset_starts_above_it():
    spec = TwinTerrain(kind="heightfield", seed=4, flat_radius_m=0.0, amplitude_m=0.08, settle_s=0.0)  # the drop
    tw = Twin(settings=TwinSettings(terrain=spec, initial_qhat=(3.0, -2.0) + (0.0,) * 9))
    h = mjcf.procedural_heights(4, 65, 0.25, 0.08, 0.0)
    # grid node (row 40, col 52) lies at x = -8 + 52 * 0.25, y = -8 + 40 * 0.25
    assert tw.ground_height(-8 + 52 * 0.25, -8 + 40 * 0.25) == pytest.approx(h[40, 52], abs=1e-6)
    m, d = tw.model, tw.data
    lowest = min(d.xpos[m.body(f"{w}_wheel").id][2] - tw.ground_height(*d.xpos[m.body(f"{w}_wheel").id][:2]) for w in WHEELS)
    assert lowest >= tw.params.geometry.Rw - 1e-9
    for _ in range(1500):
        tw.step(Z6, Z2)
    assert all(int(w.number) == 0 for w in d.warning)
    assert tw.truth().force_wheel_filtered[:, 2].sum() > 0.9 * 840 * 1.632 * 0.9


def _start_on_rough_ground(settle_s: float) -> tuple[Twin, np.ndarray]:
    """A twin reset on seed 4's rough ground (no flat disc) off the origin, yawed and steered, and
    the per-wheel normal force [N] of its first physics step with free wheels and no steering torque."""
    spec = TwinTerrain(kind="heightfield", seed=4, flat_radius_m=0.0, amplitude_m=0.08, settle_s=settle_s)
    q = np.zeros(11)
    q[0:3] = 3.0, -2.0, 0.4  # x, y [m], yaw [rad]
    q[10] = 0.1  # δp [rad]
    tw = Twin(settings=TwinSettings(terrain=spec, initial_qhat=tuple(q)))
    tw.step(Z6, Z2)
    return tw, tw.truth().force_wheel[:, 2]


def test_the_default_heightfield_start_is_at_rest_on_the_ground():
    # terrain.settle_s (default 1 s): the rover is set down with the brakes on before t = 0, so the
    # run starts with every wheel loaded, the weight carried and the body at rest, at the start
    # pose and steering angle; settle_s = 0 keeps the lifted start, whose first step is free fall.
    tw, n = _start_on_rough_ground(1.0)
    m_g = tw.params.inertia.m_total * tw.params.inertia.gu
    assert tw.t == pytest.approx(tw.dt)  # the clock restarted at 0
    assert np.all(n > 0.3 * m_g / 6), n
    assert n.sum() == pytest.approx(m_g, rel=0.03)  # normals tilt with the ground: a few per cent
    s = tw.sensors()
    assert np.hypot(*s.base_vel_xy) < 2e-3 and abs(s.yaw_rate) < 2e-3
    assert np.allclose(s.base_xy, [3.0, -2.0], atol=5e-3) and s.yaw == pytest.approx(0.4, abs=2e-3)
    assert s.steer_angle[0] == pytest.approx(0.1, abs=2e-3)
    assert np.all(np.abs(s.wheel_rate) < 0.02)
    _, n_drop = _start_on_rough_ground(0.0)
    assert n_drop.sum() < 0.5 * m_g  # the lifted start: in the air


@pytest.mark.parametrize("zcm", [0.0, 0.4])
def test_static_loads_case2_and_independent_of_cog_height(zcm):
    """Table 5.3 set (xcm -0.0667): about 152.3 / 228.5 / 304.7 N per wheel ((5.64)-(5.69), thesis-errata item 3); a raised
    chassis CoM changes nothing at rest on flat ground (it only matters under acceleration or on slopes)."""
    p = builtin("thesis-ch5-case2")
    tw = Twin(p, TwinSettings(zcm=zcm))
    for _ in range(2000):
        tw.step(Z6, Z2)
    n = tw.truth().force_wheel_filtered[:, 2]
    ref = _static_estimate(p)
    if ref is None:
        ref = np.array([152.3, 152.3, 228.5, 228.5, 304.7, 304.7])
    assert np.allclose(ref, [152.3, 152.3, 228.5, 228.5, 304.7, 304.7], atol=0.1)
    assert np.all(np.abs(n - ref) <= 0.02 * ref), (n, ref)


def test_the_sensors_gather_is_the_field_by_field_readout():
    """``Twin.sensors`` gathers the Measurement's arrays in one ``take``: the same numbers as
    reading each field from MuJoCo's arrays (``Twin._sensors_reference``), bit for bit, over random
    torques on a heightfield; with noise, the same draws in the same order as adding them field by
    field (the order the noise was added in before the gather: its runs stay the same runs)."""
    import copy

    from rovertrac.measurement import ARRAY_SLICES
    from sil.twin import SensorNoise

    noise = SensorNoise(base_xy=0.01, yaw=0.002, base_vel_xy=0.02, yaw_rate=0.003, wheel_angle=0.001,
                        wheel_rate=0.05, steer_angle=0.001, steer_rate=0.01, gyro=0.004, accel=0.05)
    p = builtin("thesis-ch5")
    terrain = TwinTerrain(kind="heightfield")
    quiet = Twin(p, TwinSettings(seed=3, terrain=terrain))
    noisy = Twin(p, TwinSettings(seed=3, terrain=terrain, noise=noise))
    rng = np.random.default_rng(0)
    arrays = list(ARRAY_SLICES)
    for _ in range(40):
        tw, ts = rng.normal(0.0, 15.0, 6), np.array([rng.normal(0.0, 3.0), 0.0])
        for tw_ in (quiet, noisy):
            tw_.step_hold(tw, ts, 5)
        got, ref = quiet.sensors(), quiet._sensors_reference()
        for k in arrays:
            np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=k)
            assert not getattr(got, k).flags.writeable
        assert (got.t, got.yaw, got.yaw_rate) == (ref.t, ref.yaw, ref.yaw_rate)
        draws = copy.deepcopy(noisy._rng)  # the noise, added field by field as before the gather
        want = {k: getattr(got, k) for k in arrays}
        for k in ("base_xy", "base_vel_xy", "wheel_angle", "wheel_rate", "steer_angle", "steer_rate", "gyro", "accel"):
            want[k] = want[k] + draws.normal(0.0, getattr(noise, k), np.shape(want[k]))
        yaw, yaw_rate = got.yaw + float(draws.normal(0.0, noise.yaw)), got.yaw_rate + float(draws.normal(0.0, noise.yaw_rate))
        n = noisy.sensors()
        for k in arrays:
            np.testing.assert_array_equal(getattr(n, k), want[k], err_msg=k)
        assert (n.yaw, n.yaw_rate) == (yaw, yaw_rate)
    assert abs(quiet.sensors().suspension).max() > 0 and abs(quiet.sensors().wheel_torque).max() > 0


@pytest.mark.parametrize("terrain", [TwinTerrain(kind="heightfield"),
                                     TwinTerrain(kind="incline", incline_deg=12.0, incline_heading_deg=70.0)],
                         ids=["heightfield", "incline"])
def test_the_c_sensors_are_the_python_sensors_bit_for_bit(terrain):
    """``rt_sensors`` (the C path of ``Twin.sensors``) computes what ``Twin._sensors_py`` does, bit for
    bit: the gathered arrays, the suspension less its springref, roll and pitch against the
    model's gravity (rotated on the incline), the raw yaw and the yaw rate; over random torques
    and steering that roll, pitch and turn the rover, and at states set by hand where the clamp
    of the attitude and the atan2 quadrants matter (a quaternion turned past +/- pi, gravity
    along a body axis, a NaN)."""
    from rovertrac.measurement import ARRAY_SLICES
    from sil.twin import cstep

    if cstep.load() is None:
        pytest.skip(f"no C step: {cstep.unavailable_reason()}")
    tw = Twin(builtin("thesis-ch5"), TwinSettings(seed=3, terrain=terrain))
    assert tw._csens is not None
    rng = np.random.default_rng(1)
    n = len(tw._csens_head)

    def same():
        tw._csens.read()
        buf, yaw, yaw_rate = tw._sensors_py()
        c = tw._csens.buf
        np.testing.assert_array_equal(c[:n], buf)  # NaN where NaN
        np.testing.assert_array_equal(c[n:], [yaw, yaw_rate])
        return buf, yaw

    roll_pitch, yaws = [], []
    for _ in range(60):
        tw.step_hold(rng.normal(0.0, 25.0, 6), np.array([rng.normal(0.0, 5.0), 0.0]), 5)
        buf, yaw = same()
        roll_pitch.append(buf[ARRAY_SLICES["roll_pitch"]])
        yaws.append(yaw)
    rp = np.array(roll_pitch)
    assert np.count_nonzero(rp) == rp.size and np.count_nonzero(yaws) == len(yaws)  # every term was computed
    d = tw.data
    for q in ([0.0, 0.0, 0.0, 1.0], [-0.01, 0.0, 0.0, 1.0], [0.70710678, 0.70710678, 0.0, 0.0],
              [0.70710678, 0.0, 0.70710678, 0.0], [0.5, -0.5, 0.5, -0.5], [float("nan"), 0.0, 0.0, 1.0]):
        d.qpos[3:7] = q
        d.qvel[3:6] = rng.normal(0.0, 1.0, 3)
        same()

