"""Friction in the wheel frame: breakaway at the cone limit, heading invariance, skidding wheels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac.params import builtin
from sil.twin import FrictionPatch, Twin, TwinSettings
from sil.twin.cstep import READOUT_SLICES
from sil.twin.rig import WheelRig, cone_limit

MU_LONG, MU_LAT = 0.6, 1.2  # (5.78)
STICK_SPEED = 2e-3  # [m/s] after a 0.5 s push below the limit (soft-contact creep is ~1e-4)
SLIDE_SPEED = 5e-3  # [m/s] after a 0.5 s push above the limit (free sliding reaches ~1.5e-2)


@pytest.mark.parametrize("cone", ["box", "elliptic", "pyramidal"])
@pytest.mark.parametrize("heading_deg", [0.0, 45.0, 90.0])
def test_breakaway_at_cone_limit(cone, heading_deg):
    """A loaded wheel pushed at 0/30/45/60/90 deg from its long axis sticks at 97% of the cone's limit
    and slides at 103% (box, ellipse or diamond theory, within 3%), at any heading."""
    rig = WheelRig(cone, MU_LONG, MU_LAT, math.radians(heading_deg))
    for a in (0.0, 30.0, 45.0, 60.0, 90.0):
        F = cone_limit(cone, MU_LONG, MU_LAT, rig.normal, math.radians(a))
        v_lo, f_lo = rig.push(math.radians(a), 0.97 * F, settle_s=0.2, push_s=0.4)
        v_hi, _ = rig.push(math.radians(a), 1.03 * F, settle_s=0.2, push_s=0.4)
        assert v_lo < STICK_SPEED, (cone, heading_deg, a, v_lo)
        assert v_hi > SLIDE_SPEED, (cone, heading_deg, a, v_hi)
        # while stuck, friction balances the push exactly, in wheel axes
        ang = math.radians(a)
        assert np.allclose(f_lo[:2], [-0.97 * F * math.cos(ang), -0.97 * F * math.sin(ang)], atol=0.01 * F)


def test_box_limits_are_the_thesis_box_not_the_ellipse():
    """At 45 deg the box holds 12% more than the ellipse and 50% more than the diamond (the reason for the box)."""
    N = 1.0
    a = math.radians(45.0)
    box, ell, pyr = (cone_limit(c, MU_LONG, MU_LAT, N, a) for c in ("box", "elliptic", "pyramidal"))
    assert box == pytest.approx(MU_LONG * N * math.sqrt(2))
    assert box > 1.1 * ell > 1.1 * pyr


@pytest.mark.parametrize("cone", ["box", "elliptic", "pyramidal"])
def test_zero_lateral_coefficient_gives_no_lateral_force(cone):
    rig = WheelRig(cone, MU_LONG, 0.0, 0.3)
    v, f = rig.push(math.pi / 2, 5.0, settle_s=0.2, push_s=0.3)
    assert abs(f[1]) <= 1e-3
    assert v == pytest.approx(5.0 / 40.0 * 0.3, rel=1e-3)  # free sliding: a = F / m


def _turn(twin: Twin, steps: int = 2500):
    """Drive with 15 N m per wheel while a PD on the measured port steering follows a ramp to 0.4 rad."""
    rear_lat = 0.0
    for k in range(steps):
        s = twin.sensors()
        dref = min(0.4, 0.4 * k / 1000)
        ts = np.array([400.0 * (dref - s.steer_angle[0]) - 40.0 * s.steer_rate[0], 0.0])
        twin.step(np.full(6, 15.0), ts)
        rear_lat = max(rear_lat, float(np.abs(twin.truth().force_wheel[4:, 1]).max()))
    return twin.sensors(), rear_lat


def test_skidding_rear_wheels_carry_no_lateral_force():
    tw = Twin(settings=TwinSettings(truth_filter_s=0.0))
    s, rear_lat = _turn(tw, 2000)
    assert abs(s.yaw) > math.radians(5)  # it did turn, so the rear wheels skid sideways
    slip = tw.truth().slip_vel
    assert np.abs(slip[4:, 1]).min() > 1e-3  # rear wheels slide laterally
    assert rear_lat <= 1e-3


@pytest.mark.parametrize("cone", ["box", "elliptic"])
def test_same_manoeuvre_same_yaw_change_at_any_heading(cone):
    out = []
    for h in (0.0, 45.0, 90.0):
        tw = Twin(settings=TwinSettings(cone=cone, truth_filter_s=0.0))
        q = np.zeros(11)
        q[2] = math.radians(h)
        tw.reset(q)
        y0 = tw.sensors().yaw
        s, _ = _turn(tw, 2500)
        out.append(math.degrees(s.yaw - y0))
    assert abs(out[0]) > 10.0
    assert max(out) - min(out) <= 0.5, out


def test_friction_patch_changes_the_limit_where_it_lies():
    """10 N m per wheel (50 N traction, below 0.6 x 190 N) rolls on the default ground and spins the wheels
    on a mu 0.05 patch under the rover (limit 0.05 x 190 N = 9.5 N)."""
    slips = []
    for patches in ((), (FrictionPatch(-5, 5, -5, 5, 0.05, 0.05),)):
        tw = Twin(settings=TwinSettings(friction_patches=patches, truth_filter_s=0.0))
        for _ in range(400):
            tw.step(np.full(6, 10.0), np.zeros(2))
        slips.append(float(np.abs(tw.truth().slip_vel[:, 0]).max()))
    assert slips[1] > 10 * slips[0]


def _need_c():
    from sil.twin import cstep

    if cstep.load() is None:
        pytest.skip("no C compiler (or ROVERTRAC_NO_C): only the Python override exists")


def test_untested_mujoco_version_falls_back_to_the_python_path(monkeypatch):
    """The fused C step copies one MuJoCo release's mj_step1: other versions must use the Python override."""
    import mujoco

    from sil.twin import cstep

    monkeypatch.setattr(mujoco, "__version__", "4.99.0")
    cstep._lib.cache_clear()
    try:
        assert "4.99.0" in cstep.unavailable_reason()
        assert cstep.load() is None
        tw = Twin(builtin("thesis-ch5"), TwinSettings(), backend="auto")
        assert tw.backend == "python"
        tw.step(np.full(6, 5.0), np.zeros(2))
        assert np.isfinite(tw.truth().force_wheel).all()
        with pytest.raises(RuntimeError, match="4.99.0"):
            Twin(builtin("thesis-ch5"), TwinSettings(), backend="c")
    finally:
        monkeypatch.undo()
        cstep._lib.cache_clear()
    assert cstep.unavailable_reason() is None or "ROVERTRAC_NO_C" in cstep.unavailable_reason()


def _random_holds(seed: int, n: int):
    """(tau_wheels, tau_steer, k) control holds: random torques held for 1..7 steps, the port
    steering torque large enough to move δp past the Ackermann refit step inside holds."""
    rng = np.random.default_rng(seed)
    return [(rng.normal(0, 20, 6), np.array([rng.normal(0, 60), 0.0]), int(rng.integers(1, 8))) for _ in range(n)]


def _same_truth(ta, tb, exact: bool):
    for k in ("force_wheel", "force_wheel_filtered", "slip_vel", "base_pose", "in_contact"):
        a, b = getattr(ta, k), getattr(tb, k)
        if exact:
            assert np.array_equal(a, b), k
        else:
            assert np.allclose(a, b, rtol=0, atol=1e-6 if k.startswith("force") else 1e-9), k
    assert (ta.t == tb.t) if exact else ta.t == pytest.approx(tb.t, abs=1e-12)
    assert ta.extra["hold_steps"] == tb.extra["hold_steps"] and ta.extra["hold_complete"] == tb.extra["hold_complete"]
    assert np.allclose(ta.extra["wheel_axes"], tb.extra["wheel_axes"], rtol=0, atol=0 if exact else 1e-12)
    assert np.allclose(ta.extra["susp_m"], tb.extra["susp_m"], rtol=0, atol=0 if exact else 1e-12)


@pytest.mark.parametrize("wheel_contact", ["steered", "tread"])
def test_c_and_python_paths_agree(wheel_contact):
    """Whole holds in one C call (rt_hold) and the C truth readout (rt_readout) against the Python
    reference stepping one physics step at a time: states to 1e-9, forces to 1e-6 N, hold truth alike
    (``tread``: the slices placed by rt_tread and ContactOverride._tread)."""
    _need_c()
    p = builtin("thesis-ch5")
    a = Twin(p, TwinSettings(truth_filter_s=0.01, wheel_contact=wheel_contact), backend="c")
    b = Twin(p, TwinSettings(truth_filter_s=0.01, wheel_contact=wheel_contact), backend="python")
    for tw, ts, k in _random_holds(1, 60):
        a.step_hold(tw, ts, k)
        for _ in range(k):
            b.step(tw, ts)
        _same_truth(a.hold_truth(k), b.hold_truth(k), exact=False)
    assert np.allclose(a.data.qpos, b.data.qpos, rtol=0, atol=1e-9)
    assert np.allclose(a.model.eq_data, b.model.eq_data, rtol=0, atol=1e-8)  # the same Ackermann refits
    ta, tb = a.truth(), b.truth()
    assert np.allclose(ta.force_wheel, tb.force_wheel, atol=1e-6)
    assert np.allclose(ta.force_wheel_filtered, tb.force_wheel_filtered, atol=1e-6)
    assert np.allclose(ta.slip_vel, tb.slip_vel, atol=1e-9)
    assert ta.extra["ackermann_residual_rad"] == pytest.approx(tb.extra["ackermann_residual_rad"], abs=1e-12)
    _same_truth(a.hold_truth(30), b.hold_truth(30), exact=False)  # longer than the 10-step window
    assert a.hold_truth(30).extra["hold_steps"] == 10 and not a.hold_truth(30).extra["hold_complete"]


def test_one_hold_call_is_bitwise_the_steps_one_at_a_time():
    """step_hold(k) in C (refits of the Ackermann quartic inside the hold, motor limit) is k
    calls of step() bit for bit, and so is its hold truth; the holds do stop for refits."""
    _need_c()
    p = builtin("thesis-ch5")
    s = TwinSettings(truth_filter_s=0.01, wheel_torque_limit_Nm=25.0)
    a, b = Twin(p, s, backend="c"), Twin(p, s, backend="c")
    taken = []
    hold = a._c.hold
    a._c.hold = lambda n: taken.append((n, hold(n))) or taken[-1][1]
    for tw, ts, k in _random_holds(2, 80):
        a.step_hold(tw, ts, k)
        for _ in range(k):
            b.step(tw, ts)
        _same_truth(a.hold_truth(k), b.hold_truth(k), exact=True)
        assert a.t == b.t
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)
    assert any(got < asked for asked, got in taken)  # some holds were cut by a refit and resumed
    assert np.array_equal(a.truth().force_wheel, b.truth().force_wheel)


def test_a_kept_truth_is_a_snapshot_while_the_readout_blocks_are_reused():
    """The C path cycles its truth readout through a pool of blocks: a Truth (or only a view of
    one) a caller keeps never changes later, every truth equals the readout of its own step, the
    Ackermann residual is δs - fA(δp) (3.34), and with nothing kept the pool allocates nothing."""
    _need_c()
    from rovertrac.model.full import ackermann

    p = builtin("thesis-ch5")
    tw = Twin(p, TwinSettings(truth_filter_s=0.01), backend="c")
    kept, views = [], []
    for j, (u, ts, k) in enumerate(_random_holds(4, 40)):
        tw.step_hold(u, ts, k)
        tr = tw.hold_truth(k) if j % 2 else tw.truth()
        n = tw._c.readout(k if j % 2 else 0)
        b = tw._c.readout_buf
        assert np.array_equal(tr.force_wheel.ravel(), b[READOUT_SLICES["hold_first" if j % 2 else "force"][0]])
        dp, ds = b[READOUT_SLICES["steer"][0]]
        assert tr.extra["ackermann_residual_rad"] == ds - ackermann(p, float(dp))[0]
        assert n == tr.extra.get("hold_steps", n)
        if j % 3 == 0:
            kept.append((tr, {f: np.array(getattr(tr, f)) for f in ("force_wheel", "force_wheel_filtered", "slip_vel", "base_pose")},
                         np.array(tr.extra["wheel_axes"])))
        elif j % 3 == 1:
            views.append((tr.force_wheel_filtered[:, 2], tr.force_wheel_filtered[:, 2].copy()))
        with pytest.raises(ValueError):
            tr.force_wheel[0, 0] = 1.0
    last = tw.truth()
    for tr, copies, axes in kept:
        for f, c in copies.items():
            assert np.array_equal(getattr(tr, f), c), f
        assert np.array_equal(tr.extra["wheel_axes"], axes)
    for v, c in views:
        assert np.array_equal(v, c)
    assert not all(np.array_equal(last.force_wheel, c["force_wheel"]) for _, c, _ in kept)  # the state did move
    del kept, views, tr, last, v  # nothing refers to a block any more
    tw._truth_cache = None
    pool = [id(blk[0]) for blk in tw._blocks]
    for u, ts, k in _random_holds(5, 20):
        tw.step_hold(u, ts, k)
        tw.hold_truth(k)
    assert [id(blk[0]) for blk in tw._blocks] == pool


def test_c_readout_matches_the_python_readout_of_the_same_state():
    """rt_readout against Twin._py_readout on one twin's state and ring: the ring-derived entries
    (moving average, hold first step and mean) bit for bit, the fresh readout to round-off."""
    _need_c()
    from sil.twin.cstep import READOUT, READOUT_SLICES

    tw = Twin(builtin("thesis-ch5"), TwinSettings(truth_filter_s=0.012), backend="c")
    for u, ts, k in _random_holds(3, 40):
        tw.step_hold(u, ts, k)
        for n in (1, k, 5, 40):
            m = tw._c.readout(n)
            cb = tw._c.readout_buf.copy()
            pb, pm = tw._py_readout(n)
            assert m == pm
            for name, _ in READOUT:
                sl = READOUT_SLICES[name][0]
                if name in ("force_filtered", "hold_first", "hold_mean"):
                    assert np.array_equal(cb[sl], pb[sl]), name
                else:
                    assert np.allclose(cb[sl], pb[sl], rtol=0, atol=1e-9), name


def test_hold_rejects_bad_torques_without_stepping():
    _need_c()
    tw = Twin(builtin("thesis-ch5"), TwinSettings(), backend="c")
    q0 = tw.data.qpos.copy()
    with pytest.raises(ValueError, match="finite"):
        tw.step_hold(np.array([0, 0, np.nan, 0, 0, 0]), np.zeros(2), 5)
    with pytest.raises(ValueError, match="FR"):
        tw.step_hold(np.zeros(6), np.array([0.0, 1.0]), 5)
    with pytest.raises(ValueError, match="6"):
        tw.step_hold(np.zeros(5), np.zeros(2), 5)
    assert np.array_equal(tw.data.qpos, q0) and tw.t == 0.0


@pytest.mark.parametrize("wheel_contact", ["steered", "tread"])
def test_truth_force_is_the_sum_of_the_edited_contact_forces(wheel_contact):
    """Truth (contact sensor, inside the step) equals Σ mj_contactForce over the step's own edited contacts
    (``tread``: MuJoCo's excluded contacts carry 0, the slices everything)."""
    import mujoco

    tw = Twin(settings=TwinSettings(truth_filter_s=0.0, wheel_contact=wheel_contact), backend="python")
    for k in range(600):
        s = tw.sensors()
        tw.step(np.full(6, 12.0), np.array([300.0 * (0.3 - s.steer_angle[0]) - 30.0 * s.steer_rate[0], 0.0]))
    m, d = tw.model, tw.data
    tr = tw.truth()
    f6 = np.zeros(6)
    tot = np.zeros((6, 3))
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        fw = c.frame.reshape(3, 3).T @ f6[:3]  # force on geom2, world
        g1, g2 = c.geom
        w2, w1 = tw.override.geom_wheel[g2], tw.override.geom_wheel[g1]
        if w2 >= 0:
            tot[w2] += fw
        elif w1 >= 0:
            tot[w1] -= fw
    axes = tr.extra["wheel_axes"]
    expect = np.einsum("wij,wj->wi", axes, tot)
    assert np.allclose(tr.force_wheel, expect, atol=1e-8)
    assert np.abs(tr.force_wheel[:, 1]).max() > 1.0  # the front/centre wheels do carry lateral force in the turn


def test_override_step_is_bitwise_mj_step_without_wheel_contacts():
    import mujoco

    _need_c()
    a = Twin(settings=TwinSettings(truth_filter_s=0.0), backend="python")
    b = Twin(settings=TwinSettings(truth_filter_s=0.0), backend="c")
    for tw in (a, b):
        tw.data.qpos[2] = 1.0  # in the air: nothing to edit
        mujoco.mj_forward(tw.model, tw.data)
    ref = Twin(settings=TwinSettings(truth_filter_s=0.0))
    ref.data.qpos[2] = 1.0
    u = np.array([3.0, -2, 1, 0.5, -1, 2, 0.0])  # no steering torque: no Ackermann refit in the Twin
    for tw in (a, b):
        for _ in range(100):
            tw.step(u[:6], np.array([u[6], 0.0]))
    ref.data.ctrl[:] = u
    for _ in range(100):
        mujoco.mj_step(ref.model, ref.data)
    assert np.array_equal(a.data.qpos, ref.data.qpos)
    assert np.array_equal(b.data.qpos, ref.data.qpos)


def test_slip_velocity_of_spinning_wheels_is_v_minus_omega_r():
    tw = Twin(settings=TwinSettings(friction_patches=(FrictionPatch(-5, 5, -5, 5, 0.05, 0.05),), truth_filter_s=0.0))
    for _ in range(400):
        tw.step(np.full(6, 10.0), np.zeros(2))
    s = tw.sensors()
    tw.step(np.full(6, 10.0), np.zeros(2))
    tr = tw.truth()  # the step that started at s.t
    expect = s.base_vel_xy[0] - s.wheel_rate * tw.params.geometry.Rw
    assert np.all(expect < -0.05)  # wheels spin faster than the rover moves
    c = tr.in_contact  # a spinning wheel hops (impulsive normal force, mujoco.md); out of contact slip is 0
    assert c.sum() >= 2
    assert np.allclose(tr.slip_vel[c, 0], expect[c], atol=2e-3)
    assert np.all(tr.slip_vel[~c] == 0.0)


def test_fused_c_step_is_bitwise_mj_step_when_nothing_is_edited():
    """The C step1 with the edit inlined before the constraint build (one build instead of two) is
    MuJoCo's own mj_step1 bit for bit when it edits nothing, and the unfused path when it edits."""
    import mujoco

    from sil.twin import cstep

    lib = cstep.load()
    if lib is None:
        pytest.skip("no C compiler: the Python override is used")

    def run(mode):
        tw = Twin(settings=TwinSettings(truth_filter_s=0.0), backend="python")
        m, d = tw.model, tw.data
        if mode != "mj_step":
            edit, fused = mode
            tc = dict(sens_adr=np.zeros(6, int), force=np.zeros((6, 3)), ring=np.zeros((1, 6, 3)), ring_sum=np.zeros((6, 3)),
                      ring_state=np.zeros(2, np.int32), ring_n=0, root=0, flat=1)
            c = cstep.COverride(lib, tw.override, m, d, tc, edit=edit, fused=fused)
            assert c.fused == fused
        d.ctrl[:6] = 10.0
        d.ctrl[6] = 5.0
        for _ in range(300):
            if mode == "mj_step":
                mujoco.mj_step(m, d)
            else:
                c.step(1)
        return d.qpos.copy()

    ref = run("mj_step")
    assert np.array_equal(run((False, True)), ref)
    assert np.array_equal(run((False, False)), ref)
    edited = run((True, True))
    assert np.array_equal(edited, run((True, False)))
    assert not np.array_equal(edited, ref)
