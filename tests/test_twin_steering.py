"""Steering of the twin: the steered wheels' contact (TwinSettings.wheel_contact).

A cylinder on a plane touches at its two rims, w apart. Pivoting the wheel about its steering
axis slides both rims along the rolling direction, so rim contacts resist steering with a Coulomb
torque mu_long N w / 2 per wheel; the thesis' rigid wheel (Appendix A) and its controller have
none. ``wheel_contact="steered"`` (and the default ``"tread"``) puts the steered wheels' contact under the axis.
"""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.params import builtin
from sil.twin import Twin, TwinSettings

RAMP = 10.0  # [N m/s] port steering torque ramp


def _breakaway(wheel_contact: str, v0: float) -> tuple[float, float]:
    """(port steering torque [N m] at which |δp| first exceeds 5 mrad, front normal sum [N])."""
    p = builtin("thesis-ch5-case2")
    tw = Twin(p, TwinSettings(dt_s=0.002, wheel_contact=wheel_contact))
    tw.reset()
    m, d = tw.model, tw.data
    d.qvel[0] = v0
    for w in ("FL", "FR", "CL", "CR", "RL", "RR"):
        d.qvel[m.jnt_dofadr[m.joint(f"spin_{w}").id]] = v0 / p.geometry.Rw
    for _ in range(250):
        tw.step(np.zeros(6), np.zeros(2))
    t0 = tw.t
    while tw.t - t0 < 6.0:
        tau = RAMP * (tw.t - t0)
        tw.step(np.zeros(6), np.array([tau, 0.0]))
        if abs(tw.sensors().steer_angle[0]) > 0.005:
            return tau, float(tw.truth().force_wheel_filtered[:2, 2].sum())
    raise AssertionError("the steering never moved")


@pytest.mark.parametrize("v0", [2.4, 3.6])
def test_rim_contacts_resist_steering_with_the_coulomb_scrub_torque(v0):
    """rims, rolling: breakaway at mu_long (N_FL + N_FR) w / 2 (+-15%: the ramp and the normal-load
    ripple; measured +6 .. +9%; parked it is 78% of it, the box contacts' normal split at rest)."""
    p = builtin("thesis-ch5-case2")
    tau, n_front = _breakaway("rims", v0)
    scrub = p.friction.mu_long[0] * n_front * p.geometry.wheel_width / 2
    assert tau == pytest.approx(scrub, rel=0.15)


@pytest.mark.parametrize("v0", [0.0, 3.6])
def test_steered_wheels_touching_under_the_axis_steer_by_inertia_alone(v0):
    """steered: a 5 mrad turn of the ramp needs only inertia: δ = RAMP t³ / (6 J) with J ≈ 2 Jwz
    (both front wheels through the Ackermann coupling) gives t = 0.1 s, 1 N m; bound 3 N m, a
    seventh of the rim scrub (about 20 N m)."""
    tau, _ = _breakaway("steered", v0)
    assert tau < 3.0
