"""A run of the single-wheel rig (a scenario with a ``rig`` section): per-step columns and the
steady means in ``summary.json`` → ``rig`` (docs/outputs.md, "Single-wheel rig")."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sil.data.tables import dump_json, write_parquet
from sil.safety import rundir
from sil.scenario import Scenario, adapters
from sil.twin.soil_rig import SoilRig

__all__ = ["build_rig", "rig_summary", "run_rig"]

MEAN_KEYS = (("slip", "rig.slip"), ("sinkage_m", "rig.sinkage_m"), ("drawbar_pull_N", "rig.drawbar_pull_N"),
             ("torque_Nm", "rig.torque_Nm"), ("load_N", "rig.load_N"))


def build_rig(scenario: Scenario) -> SoilRig:
    spec = scenario.spec
    rg, g = spec.rig, scenario.params.geometry
    return SoilRig(adapters.soil_settings(spec.terrain.soil), g.Rw, g.wheel_width, scenario.params.inertia.mw,
                   scenario.params.inertia.gu, rg.speed_mps, rg.load_N, slip=rg.slip, torque_Nm=rg.torque_Nm,
                   dt=spec.sim.dt_s, spin_inertia=scenario.params.inertia.Jwy)


def rig_summary(scenario: Scenario, cols: dict[str, np.ndarray]) -> dict[str, Any]:
    """Means over the steady window [steady_from_s, end] and the window itself."""
    rg = scenario.spec.rig
    t = cols["t"]
    t0 = rg.steady_from_s if rg.steady_from_s is not None else 0.5 * scenario.spec.sim.duration_s
    sel = t >= t0
    out: dict[str, Any] = {k: float(np.mean(cols[c][sel])) for k, c in MEAN_KEYS}
    out["drawbar_pull_over_load"] = out["drawbar_pull_N"] / out["load_N"] if out["load_N"] > 0 else float("nan")
    out["window_s"] = [float(t[sel][0]), float(t[-1])] if sel.any() else None
    out["sinkage_std_m"] = float(np.std(cols["rig.sinkage_m"][sel]))
    out["commanded"] = {"speed_mps": rg.speed_mps, "load_N": rg.load_N, "slip": rg.slip, "torque_Nm": rg.torque_Nm}
    return out


def run_rig(scenario: Scenario, folder: rundir.RunFolder | None, command_line: list[str] | None = None) -> tuple[str, dict, dict]:
    """Run the rig; write ``timeseries.parquet``, ``soil_grid.npz``, ``manifest.json`` and
    ``summary.json`` (last) into ``folder``. Returns (status, summary, columns)."""
    spec = scenario.spec
    w0 = time.perf_counter()
    man = rundir.manifest(scenario, kind="rig", command_line=command_line) if folder is not None else None
    if folder is not None:
        dump_json(folder.file(rundir.MANIFEST), man)
    rig = build_rig(scenario)
    cols = rig.run(spec.sim.duration_s, ramp_s=spec.rig.ramp_s, settle_s=spec.rig.settle_s)
    ok = all(np.all(np.isfinite(v)) for v in cols.values())
    status = "ok" if ok else "diverged"
    summary = {"scenario": scenario.name, "variant": scenario.variant, "status": status,
               "reason": "" if ok else "non-finite rig state", "wall_s": time.perf_counter() - w0,
               "rig": rig_summary(scenario, cols) if ok else None}
    dec = max(1, int(spec.output.decimation))
    if folder is not None:
        write_parquet(folder.file(rundir.TIMESERIES), {k: v[::dec] for k, v in cols.items()})
        rig.contact.save(folder.file(rundir.SOIL_GRID))
        man.update(status=status, ended_utc=rundir.now_utc(), rows=len(cols["t"][::dec]))
        dump_json(folder.file(rundir.MANIFEST), man)
        dump_json(folder.file(rundir.SUMMARY), summary)
    return status, summary, cols
