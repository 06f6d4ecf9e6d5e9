"""The scenario schema: typed, frozen sections (pydantic, ``extra="forbid"``, strict types) and
the resolved :class:`Scenario`. Every key, its unit and default is in ``docs/scenarios.md``."""

from __future__ import annotations

import dataclasses
import math
import unicodedata
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from rovertrac.params import RoverParams
from rovertrac.terramechanics import PRESETS, SoilParams, preset

from sil.scenario.yamlsafe import _short

TRACKING_LAWS = ("pid", "opid", "ors")
DISTRIBUTIONS = ("pinv", "optimal", "ratio-nlp", "minimax", "bounded")
PLANTS = ("mujoco", "ideal")
CONES = ("box", "elliptic", "pyramidal")
TERRAINS = ("flat", "incline", "heightfield")
REAR_LATERAL_MODES = ("none", "force", "friction")
SOIL_MODELS = ("rigid", "bekker")

# Limits on what a scenario may ask for (docs/scenarios.md, "Limits").
MAX_VARIANTS = 32
MAX_DURATION_S = 36_000.0  # [s] 10 h of simulated time
MAX_CONTROL_STEPS = 10_000_000  # sim.duration_s * sim.control_rate_hz
MAX_TRAJECTORY_POINTS = 2_000_000  # sim.duration_s / trajectory.grid_dt_s (~250 B each)
MAX_HEIGHTFIELD_SIZE_M = 1000.0  # [m] side of the square heightfield
MAX_AMPLITUDE_M = 10.0  # [m] heightfield peak-to-peak

# The noun used in the one-line error for an unknown choice, per key.
_CHOICE_NOUN = {
    ("controller", "tracking"): ("controller", TRACKING_LAWS),
    ("controller", "distribution"): ("distribution", DISTRIBUTIONS),
    ("plant",): ("plant", PLANTS),
    ("terrain", "cone"): ("friction cone", CONES),
    ("terrain", "kind"): ("terrain", TERRAINS),
    ("terrain", "soil", "model"): ("soil model", SOIL_MODELS),
    ("disturbances", "rear_lateral", "mode"): ("rear lateral mode", REAR_LATERAL_MODES),
}


# ---- schema --------------------------------------------------------------------------------

class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


def _six(v: Any, name: str) -> Any:
    """A scalar or a list of 6 (FL FR CL CR RL RR) -> list of 6 floats."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return [float(v)] * 6
    if isinstance(v, list):
        if len(v) != 6:
            raise ValueError(f"needs one value or 6 values (FL FR CL CR RL RR), got {len(v)}")
        return v
    raise ValueError(f"expected a number or a list of 6 numbers, got {v!r}")


class FrictionSpec(_Model):
    """True ground friction per wheel (the controller keeps the rover set's ``friction``)."""

    mu_long: list[float] | None = None  # [-] FL..RR; default: the rover set's mu_long
    mu_lat: list[float] | None = None  # [-] FL..RR; default: the rover set's mu_lat

    @field_validator("mu_long", "mu_lat", mode="before")
    @classmethod
    def _expand(cls, v: Any) -> Any:
        return None if v is None else _six(v, "mu")

    @field_validator("mu_long", "mu_lat")
    @classmethod
    def _range(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and not all(math.isfinite(x) and 0.0 <= x <= 10.0 for x in v):
            raise ValueError(f"each coefficient must be in [0, 10], got {v}")
        return v

    @field_validator("mu_long")
    @classmethod
    def _grip(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and not all(x > 0.0 for x in v):
            raise ValueError(f"each longitudinal coefficient must be > 0 (a wheel without grip cannot drive), got {v}")
        return v


def _min_max(v: list[float]) -> list[float]:
    """A [min, max] pair with min < max (the x_m / y_m of patches and of the rut grid)."""
    if len(v) != 2 or not v[0] < v[1]:
        raise ValueError(f"needs [min, max] with min < max, got {v}")
    return v


class PatchSpec(_Model):
    """A rectangle of the ground (world frame) with its own friction."""

    x_m: list[float]  # [m] [x_min, x_max]
    y_m: list[float]  # [m] [y_min, y_max]
    mu_long: float = Field(gt=0.0, le=10.0)  # [-]
    mu_lat: float | None = Field(None, ge=0.0, le=10.0)  # [-]; default: the same as mu_long

    @field_validator("x_m", "y_m")
    @classmethod
    def _interval(cls, v: list[float]) -> list[float]:
        return _min_max(v)



class HeightfieldSpec(_Model):
    """Rough ground (mirrors :class:`sil.twin.TwinTerrain`): a file, or seeded procedural terrain."""

    file: str | None = None  # .png (grey levels scaled to amplitude_m) or .npy (heights [m]); relative to the scenario file
    seed: int = Field(0, ge=0)  # procedural terrain seed
    size_m: float = Field(16.0, gt=0.0, le=MAX_HEIGHTFIELD_SIZE_M)  # [m] side of the square heightfield
    cell_m: float = Field(0.25, gt=0.0)  # [m] procedural cell size (>= 0.2 with cylinder wheels)
    amplitude_m: float = Field(0.05, ge=0.0, le=MAX_AMPLITUDE_M)  # [m] peak-to-peak height
    flat_radius_m: float = Field(2.0, ge=0.0)  # [m] flat disc around the start (procedural)
    settle_s: float = Field(1.0, ge=0.0, le=60.0)  # [s] set down at rest, wheels braked, before t = 0 (0: dropped)

    @field_validator("file")
    @classmethod
    def _ext(cls, v: str | None) -> str | None:
        if v is not None and not v.lower().endswith((".png", ".npy")):
            raise ValueError(f"must be a .png or .npy file, got {_short(v)}")
        if v is not None and any(unicodedata.category(ch).startswith("C") for ch in v):
            raise ValueError("must not contain control characters")
        return v

    @model_validator(mode="after")
    def _grid(self) -> "HeightfieldSpec":
        if self.file is None:
            n = self.size_m / self.cell_m
            if n + 1 > 2049:  # sil.twin.settings.MAX_HFIELD_SIDE
                raise ValueError(f"size_m / cell_m = {n:.6g} cells per side; at most 2048 (heights are allocated up front)")
        return self


MAX_SOIL_CELLS = 20_000_000  # rut-grid cells (float32: 80 MB)


class _SoilParamsSpec(_Model):
    """Soil parameters over a preset (None: the preset's value). Units as in rovertrac.terramechanics.SoilParams."""

    preset: str | None = None  # a name of rovertrac.terramechanics.PRESETS
    n: float | None = Field(None, gt=0.0, le=2.0)  # [-] Bekker exponent
    kc: float | None = Field(None, ge=0.0)  # [N/m^(n+1)] cohesive modulus
    kphi: float | None = Field(None, ge=0.0)  # [N/m^(n+2)] frictional modulus
    c: float | None = Field(None, ge=0.0)  # [Pa] cohesion
    phi_deg: float | None = Field(None, gt=0.0, lt=90.0)  # [deg] internal friction angle
    K: float | None = Field(None, gt=0.0)  # [m] Janosi–Hanamoto shear modulus
    K_lat: float | None = Field(None, gt=0.0)  # [m] lateral shear modulus (default K)
    c1: float | None = Field(None, ge=0.0, le=1.0)  # [-] θm = (c1 + c2 s) θ1
    c2: float | None = Field(None, ge=-1.0, le=1.0)  # [-]
    rho: float | None = Field(None, gt=0.0, le=10000.0)  # [kg/m^3] bulk density (side wall)
    k_elastic: float | None = Field(None, gt=0.0)  # [Pa/m] SCM elastic stiffness
    damping: float | None = Field(None, ge=0.0)  # [Pa s/m] SCM damping

    @field_validator("preset")
    @classmethod
    def _known(cls, v: str | None) -> str | None:
        if v is not None and v not in PRESETS:
            raise ValueError(f"unknown soil preset {_short(v)}; one of {', '.join(PRESETS)}")
        return v

    def overrides(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ("n", "kc", "kphi", "c", "phi_deg", "K", "K_lat", "c1", "c2", "rho",
                                              "k_elastic", "damping") if getattr(self, k) is not None}

    def params(self, base: SoilParams | None = None) -> SoilParams:
        """The resolved soil: the preset (else ``base``, else lunar-nominal) with the values given here."""
        if self.preset is None and base is not None:
            return dataclasses.replace(base, **self.overrides())
        return preset(self.preset or "lunar-nominal", **self.overrides())

    @model_validator(mode="after")
    def _consistent(self) -> "_SoilParamsSpec":
        p = self.params()
        if p.kc + p.kphi <= 0.0:
            raise ValueError("kc and kphi cannot both be 0 (the soil would carry no load)")
        if p.k_elastic <= p.kphi:
            raise ValueError(f"k_elastic ({p.k_elastic:g} Pa/m) must exceed kphi ({p.kphi:g}): the elastic branch is the stiffer one")
        return self


class SoilPatchSpec(_SoilParamsSpec):
    """A rectangle with its own soil (over the base soil's preset), or rigid ground (``rigid: true``)."""

    x_m: list[float]  # [m] [x_min, x_max]
    y_m: list[float]  # [m] [y_min, y_max]
    rigid: bool = False

    @field_validator("x_m", "y_m")
    @classmethod
    def _interval(cls, v: list[float]) -> list[float]:
        return _min_max(v)


class SoilGridSpec(_Model):
    """The rut grid: a fixed region (bounded memory), cells of ``cell_m``."""

    x_m: list[float] = [-6.0, 40.0]  # [m]
    y_m: list[float] = [-3.0, 3.0]  # [m]
    cell_m: float = Field(0.01, gt=0.0, le=0.02)  # [m]

    @field_validator("x_m", "y_m")
    @classmethod
    def _interval(cls, v: list[float]) -> list[float]:
        return _min_max(v)

    @model_validator(mode="after")
    def _size(self) -> "SoilGridSpec":
        n = (self.x_m[1] - self.x_m[0]) / self.cell_m * (self.y_m[1] - self.y_m[0]) / self.cell_m
        if n > MAX_SOIL_CELLS:
            raise ValueError(f"{n:.3g} cells; at most {MAX_SOIL_CELLS} (4 bytes each)")
        return self


class SoilSpec(_SoilParamsSpec):
    """``terrain.soil``: the ground under the wheels (docs/scenarios.md, "Soil")."""

    model: Literal["rigid", "bekker"] = "rigid"
    everywhere: bool = True  # the base ground is this soil (false: rigid, soil in the patches only)
    patches: list[SoilPatchSpec] = []
    grid: SoilGridSpec = SoilGridSpec()
    settle_s: float = Field(5.0, ge=0.0, le=60.0)  # [s] set down on memoryless soil before t = 0


class RigSpec(_Model):
    """``rig``: the single-wheel terramechanics rig instead of the rover (docs/scenarios.md, "Single-wheel rig")."""

    speed_mps: float = Field(0.1, gt=0.0, le=5.0)  # [m/s] carriage speed
    load_N: float = Field(gt=0.0, le=1e5)  # [N] vertical load through the free slide (wheel weight included)
    slip: float | None = Field(None, ge=-0.9, lt=1.0)  # [-] held slip (spin servo); or torque_Nm
    torque_Nm: float | None = Field(None, ge=-1e4, le=1e4)  # [N m] drive torque; or slip
    ramp_s: float = Field(1.0, ge=0.0)  # [s] carriage speed ramp from rest
    settle_s: float = Field(1.0, ge=0.0, le=60.0)  # [s] set down at rest on memoryless soil before t = 0
    steady_from_s: float | None = Field(None, ge=0.0)  # [s] the summary's means are over [steady_from_s, sim.duration_s]; None: the second half

    @model_validator(mode="after")
    def _one_drive(self) -> "RigSpec":
        if (self.slip is None) == (self.torque_Nm is None):
            raise ValueError("give exactly one of slip and torque_Nm")
        return self


class TerrainSpec(_Model):
    kind: Literal["flat", "incline", "heightfield"] = "flat"
    incline_deg: float = Field(0.0, ge=0.0, lt=60.0)  # [deg] slope (kind: incline)
    incline_heading_deg: float = Field(0.0, ge=-360.0, le=360.0)  # [deg] world heading of the uphill direction (0 = +x)
    heightfield: HeightfieldSpec | None = None  # (kind: heightfield)
    friction: FrictionSpec = FrictionSpec()
    cone: Literal["box", "elliptic", "pyramidal"] = "box"
    patches: list[PatchSpec] = []
    rolling_resistance: float = Field(0.0, ge=0.0, le=1.0)  # [-] c_rr (twin): torque -c_rr N Rw tanh(w/0.01)
    wheel_collision: Literal["cylinder", "capsule"] = "cylinder"  # twin wheel geometry
    # twin contact points: tread (default) = centre/rear wheels on soft slices across the width, front wheels on
    # the mid-plane; steered = front wheels on the mid-plane, others MuJoCo's rim points; centre = all
    # six on the mid-plane (the thesis' thin rigid wheel); rims = MuJoCo's points everywhere (TwinSettings)
    wheel_contact: Literal["tread", "steered", "centre", "rims"] = "tread"
    soil: SoilSpec = SoilSpec()

    @model_validator(mode="after")
    def _kind_fields(self) -> "TerrainSpec":
        if self.soil.model == "bekker" and self.kind == "heightfield":
            raise ValueError("soil (model bekker) needs kind flat or incline")
        if self.kind == "heightfield" and self.heightfield is None:
            raise ValueError("kind 'heightfield' needs a 'heightfield' section")
        if self.kind != "heightfield" and self.heightfield is not None:
            raise ValueError(f"'heightfield' given but kind is {self.kind!r}")
        if self.kind != "incline" and self.incline_deg != 0.0:
            raise ValueError(f"'incline_deg' given but kind is {self.kind!r}")
        return self


class _ConstAccel(_Model):
    kind: Literal["const_accel"]
    duration_s: float = Field(gt=0.0)  # [s]
    accel_mps2: float  # [m/s^2] v = v_s + a tau


class _Hold(_Model):
    kind: Literal["hold"]
    duration_s: float = Field(gt=0.0)  # [s]


class _SinGrowing(_Model):
    kind: Literal["sin_growing"]
    duration_s: float = Field(gt=0.0)  # [s]
    gain_mps2_per_s: float  # [m/s^3] acceleration g tau sin(2 pi tau / P)
    period_s: float = Field(gt=0.0)  # [s] P


class _Sin2Speed(_Model):
    kind: Literal["sin2_speed"]
    duration_s: float = Field(gt=0.0)  # [s]
    gain_mps_per_s: float  # [m/s^2] speed v_s + g tau sin^2(pi tau / P), the shape of (5.77)
    period_s: float = Field(gt=0.0)  # [s] P


SpeedSegment = Annotated[Union[_ConstAccel, _Hold, _SinGrowing, _Sin2Speed], Field(discriminator="kind")]


class SteerTrapezoid(_Model):
    """Trapezoidal steering-rate command on the port front wheel (rovertrac.trajectory)."""

    kind: Literal["trapezoid"]
    t_start_s: float = Field(ge=0.0)  # [s]
    rise_s: float = Field(gt=0.0)  # [s]
    hold_s: float = Field(ge=0.0)  # [s]
    fall_s: float = Field(gt=0.0)  # [s]
    angle_rad: float | None = None  # [rad] total change of the port steering angle, positive to port
    rate_rad_s: float | None = None  # [rad/s] peak steering rate (instead of angle_rad)

    @model_validator(mode="after")
    def _one(self) -> "SteerTrapezoid":
        if (self.angle_rad is None) == (self.rate_rad_s is None):
            raise ValueError("give exactly one of 'angle_rad' or 'rate_rad_s'")
        return self


SteerSegment = Annotated[Union[SteerTrapezoid], Field(discriminator="kind")]


class TrajectorySpec(_Model):
    """Mirrors :func:`rovertrac.trajectory.build_trajectory` (same keys); ``t_end_s`` is ``sim.duration_s``."""

    v0_mps: float = Field(0.0, ge=0.0)  # [m/s] desired forward speed at t = 0
    speed_segments: list[SpeedSegment] = []  # back to back from t = 0; the speed holds after the last
    steer_segments: list[SteerSegment] = []  # in time order, not overlapping
    grid_dt_s: float = Field(0.01, ge=1e-4, le=0.1)  # [s] integration grid of the desired path
    initial_error_m: list[float] = [0.0, 0.0]  # [m] rover start minus desired start, world x, y (§4.5: [0, 0.5])

    @field_validator("initial_error_m")
    @classmethod
    def _two(cls, v: list[float]) -> list[float]:
        if len(v) != 2:
            raise ValueError(f"needs [x, y], got {len(v)} values")
        return v


class ControllerSpec(_Model):
    tracking: Literal["pid", "opid", "ors"] = "opid"
    distribution: Literal["pinv", "optimal", "ratio-nlp", "minimax", "bounded"] = "pinv"
    observer: bool = False
    gains: dict[str, Union[float, list[float]]] = {}  # overrides of the rover set's `control` group
    torque_limit_Nm: float | None = Field(None, gt=0.0)  # [N m] per wheel (allocator `bounded`)
    inputs: Literal[7, 8] = 7  # 8: both steering torques act (Ch. 4, (3.35)); 7: Remark 5.8
    # force estimates: "attitude" = slope-aware (measured roll/pitch in (5.14), (5.15)), "thesis-flat" = level ground
    # "wheel-dynamics" (λ long from the spin balance), "suspension" (n from the springs), "fused" (both
    # with the body balance, each with its σ): rovertrac/force_sensing.py
    estimator: Literal["attitude", "thesis-flat", "wheel-dynamics", "suspension", "fused"] = "attitude"
    # lateral rows of Ln (5.73) in the thesis optimum's cost: "printed" (as published) or "physical"
    optimal_ln: Literal["printed", "physical"] = "printed"
    # run the controller's C core where it applies (rovertrac/ccontrol.py); false: the Python
    # reference step throughout (the same numbers, tests/test_ccontrol.py)
    compiled: bool = True
    # friction under each wheel in the allocator's cost: the rover set's (nominal), the online
    # estimates mu_hat (estimated) or the ground's true friction (true, an oracle); rovertrac.adaptive
    friction: Literal["nominal", "estimated", "true"] = "nominal"
    # wheel faults in the allocation: ignored (keep commanding the wheel), known (told at the fault's
    # time), detected (the wheel-dynamics residual detector); rovertrac.adaptive
    faults: Literal["ignored", "known", "detected"] = "ignored"


class RearLateralSpec(_Model):
    """Lateral friction on the rear wheels (4.45): as an applied force, or as contact friction (twin)."""

    mode: Literal["none", "force", "friction"] = "none"
    force_N: float | None = Field(None, ge=0.0)  # [N] varpi_r (mode force); default rover uncertainty.rear_lateral_N
    mu_lat: float = Field(0.1, ge=0.0, le=10.0)  # [-] rear wheels' lateral coefficient (mode friction, twin)


FAULT_KINDS = ("dead", "locked", "torque_limit")
WHEEL_NAMES = ("FL", "FR", "CL", "CR", "RL", "RR")


class FaultSpec(_Model):
    """A wheel-motor fault from ``from_s`` on (rovertrac.adaptive; docs/scenarios.md)."""

    wheel: Literal["FL", "FR", "CL", "CR", "RL", "RR"]
    kind: Literal["dead", "locked", "torque_limit"]
    from_s: float = Field(ge=0.0)  # [s] (NaN and inf are refused by allow_inf_nan=False)
    value: float | None = Field(None, gt=0.0)  # [N m] the lower actuator limit (kind torque_limit only)

    @model_validator(mode="after")
    def _value(self) -> "FaultSpec":
        if self.kind == "torque_limit" and self.value is None:
            raise ValueError("kind 'torque_limit' needs 'value' (the new limit, N m)")
        if self.kind != "torque_limit" and self.value is not None:
            raise ValueError(f"'value' is the torque limit of kind 'torque_limit'; kind {self.kind!r} takes none")
        return self


class DisturbanceSpec(_Model):
    payload: bool = False  # Ch. 4 moving payload (4.41)-(4.42), amplitudes: rover.uncertainty
    unbalanced_wheel: bool = False  # Ch. 4 unbalanced port-centre wheel (4.42), (4.44)
    rear_lateral: RearLateralSpec = RearLateralSpec()  # (4.45) lateral friction on the rear wheels
    faults: list[FaultSpec] = []  # wheel-motor faults (plant side; the controller learns of them per controller.faults)

    @model_validator(mode="after")
    def _one_per_wheel(self) -> "DisturbanceSpec":
        seen = [f.wheel for f in self.faults]
        for w in WHEEL_NAMES:
            if seen.count(w) > 1:
                raise ValueError(f"faults: wheel {w} appears {seen.count(w)} times (one fault per wheel)")
        return self


class NoiseSpec(_Model):
    """Standard deviations of white Gaussian noise added to each measured quantity."""

    base_xy_m: float = Field(0.0, ge=0.0)
    yaw_rad: float = Field(0.0, ge=0.0)
    base_vel_mps: float = Field(0.0, ge=0.0)
    yaw_rate_radps: float = Field(0.0, ge=0.0)
    wheel_angle_rad: float = Field(0.0, ge=0.0)
    wheel_rate_radps: float = Field(0.0, ge=0.0)
    steer_angle_rad: float = Field(0.0, ge=0.0)
    steer_rate_radps: float = Field(0.0, ge=0.0)
    gyro_radps: float = Field(0.0, ge=0.0)
    accel_mps2: float = Field(0.0, ge=0.0)
    roll_pitch_rad: float = Field(0.0, ge=0.0)  # attitude reference (Measurement.roll_pitch)
    suspension_m: float = Field(0.0, ge=0.0)  # [m] suspension deflection (Measurement.suspension)
    suspension_rate_mps: float = Field(0.0, ge=0.0)  # [m/s] its rate (Measurement.suspension_rate)
    wheel_torque_Nm: float = Field(0.0, ge=0.0)  # [N m] delivered motor torque (Measurement.wheel_torque)


class SensingSpec(_Model):
    noise: NoiseSpec = NoiseSpec()
    delay_s: float = Field(0.0, ge=0.0, le=1.0)  # [s] age of the measurement the controller sees


class SimSpec(_Model):
    duration_s: float = Field(10.0, gt=0.0, le=MAX_DURATION_S)  # [s]
    dt_s: float = Field(0.002, ge=1e-5, le=0.05)  # [s] (the twin: <= 0.01)
    control_rate_hz: float = Field(100.0, gt=0.0, le=100_000.0)  # [Hz]
    seed: int = Field(0, ge=0)
    max_error_m: float = Field(10.0, gt=0.0)  # [m] output error that counts as divergence
    inject_nan_at_s: float | None = Field(None, ge=0.0)  # [s] fault injection: NaN torque from this time on

    @model_validator(mode="after")
    def _ratio(self) -> "SimSpec":
        n = 1.0 / (self.control_rate_hz * self.dt_s)
        if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6:
            raise ValueError(
                f"control period 1/control_rate_hz = {1.0 / self.control_rate_hz:g} s must be a whole multiple of dt_s = {self.dt_s:g} s")
        if self.duration_s * self.control_rate_hz > MAX_CONTROL_STEPS:
            raise ValueError(f"duration_s * control_rate_hz = {self.duration_s * self.control_rate_hz:.4g} control steps; "
                             f"at most {MAX_CONTROL_STEPS}")
        return self

    @property
    def physics_per_control(self) -> int:
        """Physics steps per control step (zero-order hold)."""
        return int(round(1.0 / (self.control_rate_hz * self.dt_s)))

    @property
    def control_steps(self) -> int:
        """Number of control steps in the run."""
        return int(math.floor(self.duration_s * self.control_rate_hz + 1e-9))


class OutputSpec(_Model):
    recording: bool = True  # write recording.rrd
    decimation: int = Field(1, ge=1)  # keep every n-th control step in the recording (Parquet keeps all)
    truth_filter_s: float = Field(0.03, ge=0.0, le=10.0)  # [s] twin: moving average of the true contact forces
    settle_s: float = Field(10.0, ge=0.0)  # [s] start of the "after settle" tracking window (tf, Table 4.1)
    slip_threshold_mps: float = Field(0.02, gt=0.0)  # [m/s] |contact slip velocity| that counts as slip
    slip_min_duration_s: float = Field(0.05, ge=0.0)  # [s] shorter excursions are not slip events


class GymSpec(_Model):
    """The reward of the Gymnasium environment (sil.gym, docs/gym.md); no effect on runs."""
    reward_error_per_m: float = Field(10.0, ge=0.0)  # [1/m] weight of the output error |e|
    reward_ratio: float = Field(1.0, ge=0.0)  # [-] weight of the largest true tractive ratio


class ScenarioSpec(_Model):
    name: str | None = None  # default: the file name; one safe path component
    description: str = ""
    rover: dict[str, Any] = {"set": "thesis-ch5"}  # validated separately (RoverParams)
    plant: Literal["mujoco", "ideal"] = "ideal"
    terrain: TerrainSpec = TerrainSpec()
    rig: RigSpec | None = None  # the single-wheel rig instead of the rover (needs terrain.soil.model bekker)
    trajectory: TrajectorySpec = TrajectorySpec()
    controller: ControllerSpec = ControllerSpec()
    disturbances: DisturbanceSpec = DisturbanceSpec()
    sensing: SensingSpec = SensingSpec()
    sim: SimSpec = SimSpec()
    variants: dict[str, dict[str, Any]] = {}
    output: OutputSpec = OutputSpec()
    gym: GymSpec = GymSpec()

    @model_validator(mode="after")
    def _rig_needs_soil(self) -> "ScenarioSpec":
        if self.rig is not None and (self.terrain.soil.model != "bekker" or self.plant != "mujoco"):
            raise ValueError("rig: needs plant mujoco and terrain.soil.model bekker")
        if self.terrain.soil.model == "bekker" and self.plant != "mujoco":
            raise ValueError("terrain.soil: model bekker needs plant mujoco (the ideal plant has no ground)")
        if self.rig is not None and self.rig.steady_from_s is not None and not self.rig.steady_from_s < self.sim.duration_s:
            raise ValueError(f"rig.steady_from_s ({self.rig.steady_from_s:g} s) must be < sim.duration_s ({self.sim.duration_s:g} s)")
        return self


# ---- resolved scenario ---------------------------------------------------------------------

@dataclass(frozen=True)
class Scenario:
    """A validated scenario, one variant resolved.

    ``spec`` is the typed content, ``params`` the rover parameter set the controller uses
    (rover set + ``rover`` overrides + ``controller.gains``), ``raw`` the merged dict that was
    validated (for summary files), ``variant`` the variant name or ``None``.
    """

    spec: ScenarioSpec
    params: RoverParams
    name: str
    variant: str | None
    raw: dict[str, Any] = field(repr=False)
    source: str | None = None

    @property
    def variant_names(self) -> tuple[str, ...]:
        return tuple(self.spec.variants)

    def true_friction(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(mu_long, mu_lat) per wheel FL..RR of the ground (terrain.friction, else the rover set's)."""
        fr = self.spec.terrain.friction
        mu_long = tuple(fr.mu_long) if fr.mu_long is not None else self.params.friction.mu_long
        mu_lat = tuple(fr.mu_lat) if fr.mu_lat is not None else self.params.friction.mu_lat
        return mu_long, mu_lat

    def trajectory_segments(self) -> dict[str, Any]:
        """The trajectory section as plain dicts (the form :mod:`rovertrac.trajectory` takes)."""
        return self.spec.trajectory.model_dump()
