"""Derived columns of a run: true friction under each wheel, tractive ratios, utilisation.

Computed vectorised from the recorded columns (:meth:`sil.data.recorder.Recorder.columns` calls
:func:`derive`); docs/outputs.md lists them with their units.
"""

from __future__ import annotations

import functools
import warnings
from typing import Mapping

import numpy as np

from rovertrac.terramechanics import SoilParams, limit_table
from rovertrac.wheels import WHEELS
from sil.scenario import Scenario, adapters

__all__ = ["derive", "friction_at", "normal_source", "wheel_world_xy", "soil_limits"]

_LIMIT_LOADS = np.geomspace(5.0, 5000.0, 31)  # [N] the loads of the soil's limit tables (interpolated between)


@functools.lru_cache(maxsize=16)
def _limit_table(soil: SoilParams, r: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    return limit_table(_LIMIT_LOADS, r, b, soil)


def soil_limits(cols: Mapping[str, np.ndarray], scenario: Scenario, normal: Mapping[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """On soil (``terrain.soil.model: bekker``): per wheel and row, where the wheel stands on soil
    (``truth.sinkage`` > 0), the tractive-ratio limit (the peak DP/W of the Wong–Reece curve at
    the wheel's load ``normal[w]``) and the slip-event threshold (the slip at which DP/W first
    reaches 95 % of that peak): ``{f"peak.{w}", f"slip_limit.{w}"}``, NaN off soil. None on rigid ground."""
    sp = scenario.spec.terrain.soil
    if sp.model != "bekker" or f"truth.sinkage.{WHEELS[0]}" not in cols:
        return None
    settings = adapters.soil_settings(sp)
    g = scenario.params.geometry
    p = wheel_world_xy(cols, scenario)
    out: dict[str, np.ndarray] = {}
    for j, w in enumerate(WHEELS):
        on = np.asarray(cols[f"truth.sinkage.{w}"], float) > 0.0
        N = np.asarray(normal[w], float)
        peak = np.full(len(N), np.nan)
        thr = np.full(len(N), np.nan)
        where: list[tuple[SoilParams | None, np.ndarray]] = [(settings.soil if settings.everywhere else None, np.ones(len(N), bool))]
        for pa in settings.patches:
            where.append((pa.soil, (p[:, j, 0] >= pa.x_min) & (p[:, j, 0] <= pa.x_max) &
                          (p[:, j, 1] >= pa.y_min) & (p[:, j, 1] <= pa.y_max)))
        soil_of = np.full(len(N), -1)
        soils = []
        for k, (soil, m) in enumerate(where):
            soils.append(soil)
            soil_of[m] = k
        for k, soil in enumerate(soils):
            m = (soil_of == k) & on
            if soil is None or not m.any():
                continue
            pk, th = _limit_table(soil, g.Rw, g.wheel_width)
            ln = np.log(np.clip(N[m], _LIMIT_LOADS[0], _LIMIT_LOADS[-1]))
            peak[m] = np.interp(ln, np.log(_LIMIT_LOADS), pk)
            thr[m] = np.interp(ln, np.log(_LIMIT_LOADS), th)
        out[f"peak.{w}"], out[f"slip_limit.{w}"] = peak, thr
    return out


def wheel_world_xy(cols: Mapping[str, np.ndarray], scenario: Scenario) -> np.ndarray:
    """(n, 6, 2) wheel-centre positions in the world from the true base pose [m]."""
    xy = scenario.params.geometry.wheel_xy()
    x, y, yaw = cols["truth.base.x"], cols["truth.base.y"], cols["truth.base.yaw"]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = x[:, None] + c * xy[None, :, 0] - s * xy[None, :, 1]
    wy = y[:, None] + s * xy[None, :, 0] + c * xy[None, :, 1]
    return np.stack([wx, wy], axis=-1)


def friction_at(cols: Mapping[str, np.ndarray], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """True (mu_long, mu_lat), each (n, 6): the terrain's per-wheel friction, patches applied (last wins)."""
    mu_long0, mu_lat0 = scenario.true_friction()
    n = len(cols["t"])
    mu_long = np.tile(np.asarray(mu_long0, float), (n, 1))
    mu_lat = np.tile(np.asarray(mu_lat0, float), (n, 1))
    patches = scenario.spec.terrain.patches
    if patches and n:
        p = wheel_world_xy(cols, scenario)
        for pa in patches:
            inside = ((p[..., 0] >= pa.x_m[0]) & (p[..., 0] <= pa.x_m[1]) &
                      (p[..., 1] >= pa.y_m[0]) & (p[..., 1] <= pa.y_m[1]))
            mu_long[inside] = pa.mu_long
            # a wheel without a lateral constraint (rear, mu_lat 0) keeps 0
            lat = pa.mu_long if pa.mu_lat is None else pa.mu_lat
            mu_lat[inside] = np.where(mu_lat[inside] > 0, lat, 0.0)
    return mu_long, mu_lat


def normal_source(cols: Mapping[str, np.ndarray]) -> str:
    """Where the normal forces of the ratios come from: ``truth`` or ``estimate``.

    A planar plant (the ideal plant) has no normal forces (NaN); its ratios then use the
    controller's quasi-static estimate n̂ (5.64)-(5.70), as the thesis' §5.6 study did.
    """
    n = cols.get("truth.force_f.FL.normal")
    if n is not None and np.any(np.isfinite(n)):
        return "truth"
    return "estimate" if "ctrl.n_hat.FL" in cols else "truth"


def derive(cols: Mapping[str, np.ndarray], scenario: Scenario, *, normal_src: str | None = None) -> dict[str, np.ndarray]:
    """Tractive ratios F/N, friction utilisation F/(mu N) and the true friction per wheel.

    Forces are the plant's filtered ones (``truth.force_f``); normal forces per
    :func:`normal_source` (or ``normal_src``: a run written in chunks decides it once). A ratio is NaN where the wheel is out of contact or carries less
    than 1 N. Lateral ratios are per wheel (``ratio.<W>.lat``) and per axle
    (``ratio.front.lat`` = (F_FL + F_FR)/(N_FL + N_FR), likewise ``centre``; the thesis' lateral
    ratio, §5.6: the axle's summed normal force carries its lateral force). Utilisation per axis
    is |F_axis| / (mu_axis N) (NaN where mu_axis = 0); on the ideal plant, whose rigid model
    cannot tell how an axle shares its lateral force, the lateral utilisation of a wheel is its
    axle's. The combined value follows ``terrain.cone``: box -> max of the two, elliptic ->
    hypot, pyramidal -> sum.
    """
    out: dict[str, np.ndarray] = {}
    if not len(cols.get("t", ())):
        return out
    mu_long, mu_lat = friction_at(cols, scenario)
    cone = scenario.spec.terrain.cone
    src = normal_source(cols) if normal_src is None else normal_src
    per_axle_lat = scenario.spec.plant == "ideal"
    N_all, ok_all, Flat = {}, {}, {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for w in WHEELS:
            N = cols[f"truth.force_f.{w}.normal"] if src == "truth" else cols[f"ctrl.n_hat.{w}"]
            ok = (N > 1.0) & (cols[f"truth.contact.{w}"] > 0.5)
            N_all[w], ok_all[w] = np.where(ok, N, np.nan), ok
            Flat[w] = cols[f"truth.force_f.{w}.lat"]
        for axle, (a, b) in (("front", ("FL", "FR")), ("centre", ("CL", "CR"))):
            out[f"ratio.{axle}.lat"] = (Flat[a] + Flat[b]) / (N_all[a] + N_all[b])
        soil = soil_limits(cols, scenario, N_all)
        if soil is not None:  # on soil the longitudinal limit is the peak DP/W at the wheel's load
            for j, w in enumerate(WHEELS):
                pk = soil[f"peak.{w}"]
                on = np.isfinite(pk)
                mu_long[on, j] = pk[on]
                out[f"soil.slip_limit.{w}"] = soil[f"slip_limit.{w}"]
        rl = []
        for j, w in enumerate(WHEELS):
            Nn = N_all[w]
            r_long = cols[f"truth.force_f.{w}.long"] / Nn
            r_lat = Flat[w] / Nn
            u_long = np.abs(r_long) / mu_long[:, j]
            r_lat_u = out["ratio.front.lat"] if (per_axle_lat and j < 2) else out["ratio.centre.lat"] if (per_axle_lat and j < 4) else r_lat
            u_lat = np.where(mu_lat[:, j] > 0, np.abs(r_lat_u) / mu_lat[:, j], np.nan)
            if cone == "box":
                u = np.fmax(u_long, u_lat)
            elif cone == "elliptic":
                u = np.hypot(u_long, np.nan_to_num(u_lat))
            else:
                u = u_long + np.nan_to_num(u_lat)
            out[f"mu.{w}.long"] = mu_long[:, j].copy()
            out[f"mu.{w}.lat"] = mu_lat[:, j].copy()
            out[f"ratio.{w}.long"] = r_long
            out[f"ratio.{w}.lat"] = r_lat
            out[f"util.{w}.long"] = u_long
            out[f"util.{w}.lat"] = u_lat
            out[f"util.{w}"] = np.where(ok_all[w], u, np.nan)
            rl.append(r_long)
        # RMS over the tractive ratios at each time (thesis Fig. 5.14): 6 longitudinal, 2 axle lateral
        with warnings.catch_warnings():  # all-NaN rows (no wheel in contact) give NaN, quietly
            warnings.simplefilter("ignore", RuntimeWarning)
            out["ratio_rms.long"] = np.sqrt(np.nanmean(np.square(np.stack(rl)), axis=0))
            out["ratio_rms.lat"] = np.sqrt(np.nanmean(np.square(np.stack([out["ratio.front.lat"], out["ratio.centre.lat"]])), axis=0))
    if "ctrl.e.x" in cols and "ctrl.e.y" in cols:
        out["e_norm"] = np.hypot(cols["ctrl.e.x"], cols["ctrl.e.y"])
    return out
