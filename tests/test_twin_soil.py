"""The twin on Bekker–Wong soil (sil/twin/soil.py): at rest, the rut grid's reloading rule, rigid default."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.terramechanics import PRESETS, plastic_depth, sinkage_for_load
from sil.twin import Twin, TwinSettings
from sil.twin.soil import SoilGrid, SoilSettings

SOIL = PRESETS["lunar-nominal"]


@pytest.fixture(scope="module")
def resting():
    """The rover set down on flat lunar-nominal (the default 5 s set-down), then 0.3 s at rest with zero torques."""
    tw = Twin(settings=TwinSettings(dt_s=0.002, wheel_contact="centre", soil=SoilSettings(model="bekker", settle_s=5.0)))
    t0 = tw.truth()
    normals, sink = [], []
    for _ in range(15):
        tw.step_hold(np.zeros(6), np.zeros(2), 10)
        tr = tw.hold_truth(10)
        normals.append(tr.force_wheel_filtered[:, 2].copy())
        sink.append(tr.extra["soil"][:, 0].copy())
    return tw, t0, np.mean(normals, axis=0), np.mean(sink, axis=0)


def test_soil_normals_carry_the_weight_at_rest(resting):
    tw, t0, normals, _ = resting
    weight = tw.params.inertia.m_total * tw.params.inertia.gu
    assert abs(t0.force_wheel[:, 2].sum() - weight) < 0.005 * weight
    assert abs(normals.sum() - weight) < 0.005 * weight


def test_sinkage_at_rest_matches_the_quadrature_for_each_wheels_load(resting):
    tw, t0, normals, sink = resting
    g = tw.params.geometry
    for n, z in ((t0.force_wheel[:, 2], t0.extra["soil"][:, 0]), (normals, sink)):
        z_ref = sinkage_for_load(n, np.zeros(6), g.Rw, g.wheel_width, SOIL)
        assert np.all(np.abs(z - z_ref) < 0.02 * z_ref), (z, z_ref)
    assert np.all(t0.in_contact)
    assert np.all(np.abs(t0.force_wheel[:, :2]) < 0.01)  # no tangential force at rest (κ ≈ 0: the settle leaves µm/s)


def test_soil_grid_reloading_is_elastic_below_the_earlier_pressure():
    """Wong's repetitive loading in SCM's form: a second pass no deeper than the first leaves the
    grid as it was; a deeper one presses the soil further."""
    g = SoilGrid(-0.5, 0.5, -0.5, 0.5, 0.01)
    r, b = 0.2, 0.15
    bottom, lon = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])

    def press(z):
        g.press(bottom, lon, np.array([z]), np.array([r * np.sin(np.arccos(1 - z / r))]), r, b, [SOIL])

    press(0.03)
    first = g.zp.copy()
    assert first.max() == pytest.approx(float(plastic_depth(np.array(0.03 - (r - np.sqrt(r * r - 0.015 ** 2))), SOIL, b)), rel=1e-5)  # the first cell 1.5 cells behind
    press(0.025)
    press(0.03)
    assert np.array_equal(g.zp, first)
    press(0.035)
    assert g.zp.max() > first.max() + 0.004
    assert np.all(g.zp >= first)


def test_rigid_soil_model_is_todays_twin():
    """terrain.soil.model rigid: the same states as a twin without soil settings, bit for bit."""
    a = Twin(settings=TwinSettings(dt_s=0.002))
    b = Twin(settings=TwinSettings(dt_s=0.002, soil=SoilSettings(model="rigid")))
    tau = np.array([3.0, 3.0, 2.0, 2.0, 1.0, 1.0])
    for _ in range(5):
        a.step_hold(tau, np.zeros(2), 10)
        b.step_hold(tau, np.zeros(2), 10)
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)
    assert b.soil is None
