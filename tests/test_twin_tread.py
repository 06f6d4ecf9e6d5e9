"""The ``tread`` wheel contact (sil/twin/override.py, ``tread_slices``): soft slices across the width.

MuJoCo's rigid cylinder carries a non-steered wheel's load on one rim or the other; in a steady turn
the single-step normal force of the centre and rear wheels swings by more than 100 % (docs/results.md,
issue 21 item 0). The tread replaces a wheel's contacts by 5 soft points across its width.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sil.twin import Twin, TwinSettings
from sil.twin.rig import WheelRig, cone_limit

MU_LONG, MU_LAT = 0.6, 1.2  # (5.78)
# [m/s] SLIDE as tests/test_twin_friction.py; STICK 3e-3 instead of 2e-3: the softened slices creep more
# under a push at the box corner (measured 2.1 mm/s at 97 %, 0.25-0.5 mm/s on the axes; 10.7-21 mm/s at 103 %)
STICK_SPEED, SLIDE_SPEED = 3e-3, 5e-3


@pytest.mark.parametrize("heading_deg", [0.0, 45.0])
def test_tread_breakaway_at_the_box_limit(heading_deg):
    """Five slices, each with the A/B diagonal pair: the wheel sticks at 97 % of the box limit
    (mu_long N, mu_lat N, the corner between) and slides at 103 %, at any heading."""
    rig = WheelRig("box", MU_LONG, MU_LAT, math.radians(heading_deg), tread_slices=5)
    for a in (0.0, 45.0, 90.0):
        F = cone_limit("box", MU_LONG, MU_LAT, rig.normal, math.radians(a))
        v_lo, f_lo = rig.push(math.radians(a), 0.97 * F, settle_s=0.2, push_s=0.4)
        v_hi, _ = rig.push(math.radians(a), 1.03 * F, settle_s=0.2, push_s=0.4)
        assert v_lo < STICK_SPEED, (heading_deg, a, v_lo)
        assert v_hi > SLIDE_SPEED, (heading_deg, a, v_hi)
        assert f_lo[2] == pytest.approx(rig.normal, rel=1e-3)
    rig.push(0.0, 0.0, settle_s=0.2, push_s=0.001)
    assert rig.d.ncon == 2 * 2 + 2 * 5  # at rest: MuJoCo's 2 rims per geom (excluded) + 5 slices per geom
    assert (rig.d.contact.exclude == 0).sum() == 10


def test_tread_static_load_is_the_weight_and_the_axle_split_of_the_rigid_contact():
    """Parked 3 s: the normals sum to m g (0.01 %: the soft contact's creep); each axle carries what
    it carries with MuJoCo's contacts (1 %: the statically indeterminate split depends on the contact
    compliance, which the tread softens); the sag stays below 1 mm."""
    out = {}
    for wc in ("steered", "tread"):
        tw = Twin(settings=TwinSettings(truth_filter_s=0.0, wheel_contact=wc))
        for _ in range(3000):
            tw.step(np.zeros(6), np.zeros(2))
        m = tw.model
        weight = float(m.body_subtreemass[tw._root]) * -m.opt.gravity[2]
        n = tw.truth().force_wheel[:, 2]
        assert n.sum() == pytest.approx(weight, rel=1e-4), wc
        out[wc] = (n, tw.data.xpos[tw._wheel_body][:, 2])
    assert np.allclose(out["tread"][0], out["steered"][0], rtol=0.01)
    sag = tw.params.geometry.Rw - out["tread"][1]
    assert (sag > 0).all() and (sag < 1e-3).all()


def _turn_swing(wheel_contact: str, steer_rad: float) -> np.ndarray:
    """(max - min) / mean of the single-step normal force per wheel in a steady turn on flat ground:
    δp ``steer_rad``, 4 N m per wheel, 6 s transient, then 1 s of single steps (docs/results.md)."""
    tw = Twin(settings=TwinSettings(truth_filter_s=0.0, wheel_contact=wheel_contact))
    n = []
    for k in range(7000):
        s = tw.sensors()
        tw.step(np.full(6, 4.0), np.array([300.0 * (steer_rad - s.steer_angle[0]) - 30.0 * s.steer_rate[0], 0.0]))
        if k >= 6000:
            n.append(tw.truth().force_wheel[:, 2].copy())
    n = np.array(n)
    return (n.max(0) - n.min(0)) / n.mean(0)


@pytest.fixture(scope="module")
def turn():
    """The turn of docs/results.md, δp 0.3 rad, with MuJoCo's rims and with the tread."""
    return {wc: _turn_swing(wc, 0.3) for wc in ("steered", "tread")}


def test_tread_centre_and_rear_wheels_do_not_jump_between_rims(turn):
    """(max - min) / mean of the single-step normal force: tread <= 10 % at CL CR RL RR (measured
    1.6-2.8 %), where MuJoCo's rims (``steered``) swing by more than 100 % (measured 126-133 %)."""
    assert (turn["tread"][2:] < 0.10).all(), turn["tread"]
    assert (turn["steered"][2:] > 1.0).all(), turn["steered"]


def test_tread_steered_wheels_hold_their_load(turn):
    """Every wheel, the steered ones included, swings by <= 5 % in the δp 0.3 rad turn (measured
    2.0 / 2.0 % at FL / FR). The outer steered wheel skids sideways there (|f_lat| = mu_lat N); with
    the single row's damping ratio sqrt(2) times MuJoCo's (before) it lifted out of contact on single
    steps (107 %), with MuJoCo's own ratio it holds (sil/twin/override.py, module docstring)."""
    assert (turn["tread"] < 0.05).all(), turn["tread"]


@pytest.mark.xfail(strict=True, reason="not solved: at δp 0.4 rad the outer steered wheel skids faster and its single "
                   "soft point still lifts out of contact on single steps (FR 104 %, 34 of 1000 steps); docs/results.md")
def test_tread_steered_wheels_hold_their_load_in_a_tighter_turn():
    assert (_turn_swing("tread", 0.4) < 0.10).all()


def _centre_of_pressure(tread_slices: int, roll_rad: float) -> float:
    """[m] axle coordinate of the centre of pressure of a parked rig wheel held at a fixed roll."""
    import mujoco

    rig = WheelRig("box", MU_LONG, MU_LAT, 0.3, tread_slices=tread_slices, roll_rad=roll_rad)
    rig.push(0.0, 0.0, settle_s=0.3, push_s=0.001)
    m, d = rig.m, rig.d
    axle = d.xmat[1].reshape(3, 3)[:, 1]
    f6, fn, mom = np.zeros(6), 0.0, 0.0
    for i in range(d.ncon):
        if d.contact.exclude[i]:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        fn += f6[0]
        mom += f6[0] * float((d.contact.pos[i] - d.xpos[1]) @ axle)
    return mom / fn


def test_tread_centre_of_pressure_moves_smoothly_with_roll():
    """Rig wheel (40 kg, b = 0.15 m) held at rolls of 0..2e-3 rad: with the tread the centre of pressure
    moves monotonically and stays inside the tread (|y| < b/2 - b/10, the outer strip's mid-point);
    MuJoCo's rims put it on a rim (|y| = b/2 within 1 mm) as soon as the wheel rolls by 1e-3 rad."""
    rolls = [0.0, 5e-4, 1e-3, 1.5e-3, 2e-3]
    cop = [_centre_of_pressure(5, r) for r in rolls]
    assert abs(cop[0]) < 1e-6
    assert np.all(np.diff(np.abs(cop)) > 1e-4), cop
    assert max(abs(c) for c in cop) < 0.075 - 0.015 + 1e-9, cop
    rim = abs(_centre_of_pressure(0, 1e-3))
    assert rim == pytest.approx(0.075, abs=1e-3), rim
