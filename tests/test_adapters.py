"""Scenario → plant wiring that both plants must agree on."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sil.scenario import adapters
from sil.scenario import load_scenario

SCEN = Path(__file__).parents[1] / "scenarios"


def test_rear_force_total_matches_ideal_plant():
    """`disturbances.rear_lateral.force_N` is ϖr, the total at the rear axle (4.45), on both plants.

    Parked on the twin with zero torque, the ground must hold the rover against exactly ϖr:
    the lateral contact forces of all wheels sum to −ϖr (the rear wheels skid, μ_lat = 0, so
    the front and centre wheels carry it).
    """
    sc = load_scenario(str(SCEN / "thesis-ch6-observer.yaml"), sets=["plant=mujoco", "sim.dt_s=0.002"])
    force = sc.spec.disturbances.rear_lateral.force_N
    plant = adapters.build_plant(sc)
    plant.reset(adapters.initial_qhat(sc))
    lat = []
    for k in range(1500):
        plant.step(np.zeros(6), np.zeros(2))
        if k >= 1000:
            lat.append(plant.truth().force_wheel[:, 1].sum())
    # the body's lateral acceleration at rest is ~0, so the contact forces balance the push;
    # 1% for the residual creep of the soft contact
    assert abs(np.mean(lat) + force) <= 0.01 * force, (np.mean(lat), force)
