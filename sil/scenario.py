"""Scenario files: YAML validated into typed, frozen objects.

A scenario is one YAML file (``yaml.safe_load``, never ``eval``) with the top-level sections
``name``, ``description``, ``rover``, ``plant``, ``terrain``, ``trajectory``, ``controller``,
``disturbances``, ``sensing``, ``sim``, ``variants`` and ``output``. Every key, its unit and
default is documented in ``docs/scenarios.md``.

Loading order (:func:`load_scenario`):

1. the file is parsed to a plain dict;
2. ``--set`` overrides whose path starts with ``variants.`` are applied to it;
3. the chosen variant (``variants.<name>``) is deep-merged onto it (mappings merge key by
   key, everything else — lists included — replaces);
4. the remaining ``--set`` overrides are applied (so ``--set sim.duration_s=2`` wins over a
   variant);
5. the result is validated by pydantic (``extra="forbid"``, strict types), the rover set is
   built with :meth:`rovertrac.params.RoverParams.with_overrides`, the controller gains are
   applied to its ``control`` group, and the trajectory segments are checked by
   :mod:`rovertrac.trajectory` (a backward speed profile violates Assumption 3.8).

Every failure raises :class:`ScenarioError` with ONE line ``<key.path>: <reason>``.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal, Mapping, Sequence, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from rovertrac.params import ParameterError, RoverParams, builtin, BUILTIN_NAMES

__all__ = [
    "ScenarioError",
    "ScenarioSpec",
    "Scenario",
    "load_scenario",
    "load_raw",
    "resolve",
    "parse_set",
    "apply_set",
    "deep_merge",
    "variant_names",
    "TRACKING_LAWS",
    "DISTRIBUTIONS",
]

TRACKING_LAWS = ("pid", "opid", "ors")
DISTRIBUTIONS = ("pinv", "optimal", "ratio-nlp", "minimax", "bounded")
PLANTS = ("mujoco", "ideal")
CONES = ("box", "elliptic", "pyramidal")
TERRAINS = ("flat", "incline", "heightfield")
REAR_LATERAL_MODES = ("none", "force", "friction")

# The noun used in the one-line error for an unknown choice, per key.
_CHOICE_NOUN = {
    ("controller", "tracking"): ("controller", TRACKING_LAWS),
    ("controller", "distribution"): ("distribution", DISTRIBUTIONS),
    ("plant",): ("plant", PLANTS),
    ("terrain", "cone"): ("friction cone", CONES),
    ("terrain", "kind"): ("terrain", TERRAINS),
    ("disturbances", "rear_lateral", "mode"): ("rear lateral mode", REAR_LATERAL_MODES),
}


class ScenarioError(ValueError):
    """A scenario is invalid. ``str(err)`` is one line: ``<key.path>: <reason>``."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = " ".join(str(reason).split())  # one line, always
        super().__init__(f"{path}: {self.reason}" if path else self.reason)


# ---- schema --------------------------------------------------------------------------------

class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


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


class PatchSpec(_Model):
    """A rectangle of the ground (world frame) with its own friction."""

    x_m: list[float]  # [m] [x_min, x_max]
    y_m: list[float]  # [m] [y_min, y_max]
    mu_long: float  # [-]
    mu_lat: float | None = None  # [-]; default: the same as mu_long

    @field_validator("x_m", "y_m")
    @classmethod
    def _interval(cls, v: list[float]) -> list[float]:
        if len(v) != 2 or not v[0] < v[1]:
            raise ValueError(f"needs [min, max] with min < max, got {v}")
        return v

    @field_validator("mu_long", "mu_lat")
    @classmethod
    def _mu(cls, v: float | None) -> float | None:
        if v is not None and not (math.isfinite(v) and 0.0 <= v <= 10.0):
            raise ValueError(f"must be in [0, 10], got {v}")
        return v


class HeightfieldSpec(_Model):
    """Rough ground (mirrors :class:`sil.twin.TerrainSpec`): a file, or seeded procedural terrain."""

    file: str | None = None  # .png (grey levels scaled to amplitude_m) or .npy (heights [m]); relative to the scenario file
    seed: int = 0  # procedural terrain seed
    size_m: float = Field(16.0, gt=0.0)  # [m] side of the square heightfield
    cell_m: float = Field(0.25, gt=0.0)  # [m] procedural cell size (>= 0.2 with cylinder wheels)
    amplitude_m: float = Field(0.05, ge=0.0)  # [m] peak-to-peak height
    flat_radius_m: float = Field(2.0, ge=0.0)  # [m] flat disc around the start (procedural)

    @field_validator("file")
    @classmethod
    def _ext(cls, v: str | None) -> str | None:
        if v is not None and not v.lower().endswith((".png", ".npy")):
            raise ValueError(f"must be a .png or .npy file, got {v!r}")
        return v


class TerrainSpec(_Model):
    kind: Literal["flat", "incline", "heightfield"] = "flat"
    incline_deg: float = Field(0.0, ge=0.0, lt=60.0)  # [deg] slope (kind: incline)
    incline_heading_deg: float = 0.0  # [deg] world heading of the uphill direction (0 = +x)
    heightfield: HeightfieldSpec | None = None  # (kind: heightfield)
    friction: FrictionSpec = FrictionSpec()
    cone: Literal["box", "elliptic", "pyramidal"] = "box"
    patches: list[PatchSpec] = []
    rolling_resistance: float = Field(0.0, ge=0.0, le=1.0)  # [-] c_rr (twin): torque -c_rr N Rw tanh(w/0.01)
    wheel_collision: Literal["cylinder", "capsule"] = "cylinder"  # twin wheel geometry
    # twin contact points: steered = front wheels on the mid-plane, others MuJoCo's rim points; centre = all
    # six on the mid-plane (the thesis' thin rigid wheel); rims = MuJoCo's points everywhere (TwinSettings)
    wheel_contact: Literal["steered", "centre", "rims"] = "steered"

    @model_validator(mode="after")
    def _kind_fields(self) -> "TerrainSpec":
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
    grid_dt_s: float = Field(0.01, gt=0.0, le=0.1)  # [s] integration grid of the desired path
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
    estimator: Literal["attitude", "thesis-flat"] = "attitude"
    # lateral rows of Ln (5.73) in the thesis optimum's cost: "printed" (as published) or "physical"
    optimal_ln: Literal["printed", "physical"] = "printed"


class RearLateralSpec(_Model):
    """Lateral friction on the rear wheels (4.45): as an applied force, or as contact friction (twin)."""

    mode: Literal["none", "force", "friction"] = "none"
    force_N: float | None = Field(None, ge=0.0)  # [N] varpi_r (mode force); default rover uncertainty.rear_lateral_N
    mu_lat: float = Field(0.1, ge=0.0, le=10.0)  # [-] rear wheels' lateral coefficient (mode friction, twin)


class DisturbanceSpec(_Model):
    payload: bool = False  # Ch. 4 moving payload (4.41)-(4.42), amplitudes: rover.uncertainty
    unbalanced_wheel: bool = False  # Ch. 4 unbalanced port-centre wheel (4.42), (4.44)
    rear_lateral: RearLateralSpec = RearLateralSpec()  # (4.45) lateral friction on the rear wheels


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


class SensingSpec(_Model):
    noise: NoiseSpec = NoiseSpec()
    delay_s: float = Field(0.0, ge=0.0, le=1.0)  # [s] age of the measurement the controller sees


class SimSpec(_Model):
    duration_s: float = Field(10.0, gt=0.0)
    dt_s: float = Field(0.002, gt=0.0, le=0.05)
    control_rate_hz: float = Field(100.0, gt=0.0)
    seed: int = Field(0, ge=0)
    max_error_m: float = Field(10.0, gt=0.0)  # [m] output error that counts as divergence
    inject_nan_at_s: float | None = Field(None, ge=0.0)  # [s] fault injection: NaN torque from this time on

    @model_validator(mode="after")
    def _ratio(self) -> "SimSpec":
        n = 1.0 / (self.control_rate_hz * self.dt_s)
        if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6:
            raise ValueError(
                f"control period 1/control_rate_hz = {1.0 / self.control_rate_hz:g} s must be a whole multiple of dt_s = {self.dt_s:g} s")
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


class ScenarioSpec(_Model):
    name: str = ""
    description: str = ""
    rover: dict[str, Any] = {"set": "thesis-ch5"}  # validated separately (RoverParams)
    plant: Literal["mujoco", "ideal"] = "ideal"
    terrain: TerrainSpec = TerrainSpec()
    trajectory: TrajectorySpec = TrajectorySpec()
    controller: ControllerSpec = ControllerSpec()
    disturbances: DisturbanceSpec = DisturbanceSpec()
    sensing: SensingSpec = SensingSpec()
    sim: SimSpec = SimSpec()
    variants: dict[str, dict[str, Any]] = {}
    output: OutputSpec = OutputSpec()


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


# ---- dict helpers --------------------------------------------------------------------------

def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Mappings merge key by key; any other value (lists included) replaces. Inputs are not changed."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_set(item: str) -> tuple[list[str], Any]:
    """``"a.b.c=value"`` -> (["a", "b", "c"], value); the value is parsed as one YAML scalar/flow node."""
    if "=" not in item:
        raise ScenarioError("--set", f"expected key.path=value, got {item!r}")
    key, _, text = item.partition("=")
    parts = [p for p in key.strip().split(".")]
    if not key.strip() or any(not p for p in parts):
        raise ScenarioError("--set", f"bad key path {key!r}")
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as e:
        raise ScenarioError(key.strip(), f"value {text!r} is not valid YAML ({_first_line(e)})") from None
    if isinstance(value, dict):
        raise ScenarioError(key.strip(), "a --set value must be a scalar or a flow list, not a mapping")
    return parts, value


def apply_set(doc: dict[str, Any], parts: Sequence[str], value: Any) -> None:
    """Set ``doc[parts[0]][parts[1]]... = value`` in place, creating mappings on the way.

    A numeric part indexes an existing list (``trajectory.speed.0.accel_mps2``).
    """
    cur: Any = doc
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        path = ".".join(parts[: i + 1])
        if isinstance(cur, list):
            if not p.isdigit() or int(p) >= len(cur):
                raise ScenarioError(path, f"no list item {p!r} (the list has {len(cur)})")
            if last:
                cur[int(p)] = value
            else:
                cur = cur[int(p)]
        elif isinstance(cur, dict):
            if last:
                cur[p] = value
            else:
                if cur.get(p) is None:
                    cur[p] = {}
                cur = cur[p]
        else:
            raise ScenarioError(".".join(parts[:i]), f"is a {type(cur).__name__}, cannot set {p!r} inside it")


def _first_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def load_raw(path: str) -> dict[str, Any]:
    """Parse a scenario file into a plain dict (``yaml.safe_load``)."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except FileNotFoundError:
        raise ScenarioError(str(path), "no such file") from None
    except OSError as e:
        raise ScenarioError(str(path), f"cannot read ({e.strerror})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "file"
        raise ScenarioError(str(path), f"not valid YAML at {where}: {getattr(e, 'problem', None) or _first_line(e)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(str(path), f"top level must be a mapping, got {type(data).__name__}")
    return data


def variant_names(raw: Mapping[str, Any]) -> tuple[str, ...]:
    v = raw.get("variants") or {}
    return tuple(v) if isinstance(v, Mapping) else ()


# ---- validation ----------------------------------------------------------------------------

def _loc(loc: Sequence[Any]) -> str:
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _strip_tags(loc: Sequence[Any]) -> tuple[Any, ...]:
    """Drop pydantic's union/function tags (e.g. 'float', 'list[float]') from a location."""
    tags = {"float", "list[float]", "const_accel", "hold", "sin_growing", "sin2_speed", "trapezoid"}
    return tuple(p for p in loc if not (isinstance(p, str) and (p in tags or p.startswith(("function-", "list[", "nullable[")))))


def _explain(err: Mapping[str, Any], model: type[BaseModel]) -> ScenarioError:
    loc = _strip_tags(err["loc"])
    typ, msg, inp = err["type"], err["msg"], err.get("input")
    path = _loc(loc)
    if typ == "extra_forbidden":
        parent = _fields_at(model, loc[:-1])
        known = f" (known: {', '.join(parent)})" if parent else ""
        return ScenarioError(path, f"unknown key{known}")
    if typ == "literal_error":
        key = tuple(p for p in loc if not isinstance(p, int))
        noun, choices = _CHOICE_NOUN.get(key, ("value", None))
        expected = ", ".join(choices) if choices else err.get("ctx", {}).get("expected", "")
        return ScenarioError(path, f"unknown {noun} {inp!r} (expected {expected})")
    if typ == "missing":
        return ScenarioError(path, "required key is missing")
    if typ in ("float_type", "float_parsing", "int_type", "int_parsing", "bool_type", "string_type", "list_type",
               "dict_type", "model_type", "model_attributes_type", "int_from_float"):
        want = {"float": "a number", "int": "an integer", "bool": "true or false", "string": "a string",
                "list": "a list", "dict": "a mapping", "model": "a mapping", "model_attributes": "a mapping"}
        w = want.get(typ.rsplit("_", 1)[0], typ)
        if typ == "int_from_float":
            w = "an integer"
        return ScenarioError(path, f"expected {w}, got {inp!r}")
    if typ in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ctx = err.get("ctx", {})
        op, lim = {"greater_than": (">", ctx.get("gt")), "greater_than_equal": (">=", ctx.get("ge")),
                   "less_than": ("<", ctx.get("lt")), "less_than_equal": ("<=", ctx.get("le"))}[typ]
        return ScenarioError(path, f"must be {op} {lim}, got {inp!r}")
    if typ == "union_tag_invalid":
        return ScenarioError(path, f"unknown kind {err.get('ctx', {}).get('tag', inp)!r} (expected {err.get('ctx', {}).get('expected_tags', '')})")
    if typ == "union_tag_not_found":
        return ScenarioError(path, "missing key 'kind'")
    if typ == "value_error":
        return ScenarioError(path, msg.removeprefix("Value error, "))
    return ScenarioError(path, f"{msg}, got {inp!r}")


def _fields_at(model: type[BaseModel], loc: Sequence[Any]) -> list[str]:
    """Field names of the sub-model at ``loc`` (for the 'known:' hint)."""
    cur: Any = model
    for p in loc:
        if isinstance(p, int):
            continue
        if not (isinstance(cur, type) and issubclass(cur, BaseModel)) or p not in cur.model_fields:
            return []
        ann = cur.model_fields[p].annotation
        cur = _inner_model(ann)
    if isinstance(cur, type) and issubclass(cur, BaseModel):
        return list(cur.model_fields)
    return []


def _inner_model(ann: Any) -> Any:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()) or ():
        m = _inner_model(a)
        if m is not None:
            return m
    return None


def _build_params(rover: Mapping[str, Any], gains: Mapping[str, Any]) -> RoverParams:
    if not isinstance(rover, Mapping):
        raise ScenarioError("rover", f"expected a mapping, got {type(rover).__name__}")
    rover = dict(rover)
    set_name = rover.pop("set", "thesis-ch5")
    if not isinstance(set_name, str):
        raise ScenarioError("rover.set", f"expected a parameter set name, got {set_name!r}")
    if set_name not in BUILTIN_NAMES:
        raise ScenarioError("rover.set", f"unknown parameter set {set_name!r} (expected {', '.join(BUILTIN_NAMES)})")
    base = builtin(set_name)
    for k in ("name",):
        if k in rover:
            raise ScenarioError(f"rover.{k}", "cannot be overridden (it is the set's name)")
    try:
        params = base.with_overrides(rover)
    except ParameterError as e:
        raise ScenarioError("rover." + str(e).split(":", 1)[0], str(e).split(":", 1)[1]) from None
    except (TypeError, ValueError) as e:
        raise ScenarioError("rover", _first_line(e)) from None
    if gains:
        try:
            params = params.with_overrides({"control": dict(gains)})
        except ParameterError as e:
            key, _, why = str(e).partition(":")
            raise ScenarioError("controller.gains" + key.removeprefix("control"), why) from None
    return params


def _check_trajectory(spec: ScenarioSpec, params: RoverParams) -> None:
    """Let :mod:`rovertrac.trajectory` check the segments (on a coarse grid, for speed).

    Its :class:`~rovertrac.trajectory.TrajectoryError` (e.g. a backward speed profile,
    Assumption 3.8) becomes a ScenarioError naming ``trajectory.<key>``.
    """
    from sil.adapters import TrajectoryBuildError, build_trajectory

    try:
        build_trajectory(spec, params, grid_dt_s=max(spec.trajectory.grid_dt_s, 0.05))
    except TrajectoryBuildError as e:
        raise ScenarioError(e.path, e.reason) from None


def resolve(raw: Mapping[str, Any], variant: str | None = None, sets: Sequence[str] = (),
            source: str | None = None) -> Scenario:
    """Validate a raw scenario dict (one variant, ``--set`` overrides applied) into a :class:`Scenario`."""
    doc = copy.deepcopy(dict(raw))
    parsed = [parse_set(s) for s in sets]
    for parts, value in parsed:
        if parts[0] == "variants":
            apply_set(doc, parts, value)
    variants = doc.get("variants") or {}
    if not isinstance(variants, dict):
        raise ScenarioError("variants", f"expected a mapping of name -> overrides, got {type(variants).__name__}")
    if variant is not None:
        if variant not in variants:
            known = ", ".join(variants) or "none"
            raise ScenarioError("variants", f"unknown variant {variant!r} (known: {known})")
        over = variants[variant]
        if over is None:
            over = {}
        if not isinstance(over, dict):
            raise ScenarioError(f"variants.{variant}", f"expected a mapping, got {type(over).__name__}")
        if "variants" in over:
            raise ScenarioError(f"variants.{variant}.variants", "a variant cannot define variants")
        doc = deep_merge(doc, over)
    for parts, value in parsed:
        if parts[0] != "variants":
            apply_set(doc, parts, value)
    try:
        spec = ScenarioSpec.model_validate(doc)
    except ValidationError as e:
        err = _explain(e.errors(include_url=False)[0], ScenarioSpec)
        raise ScenarioError(_blame(err.path, variant, raw, doc), err.reason) from None
    try:
        params = _build_params(spec.rover, spec.controller.gains)
        _check_trajectory(spec, params)
        _check_plant_support(spec)
    except ScenarioError as err:
        raise ScenarioError(_blame(err.path, variant, raw, doc), err.reason) from None
    name = spec.name or (os.path.splitext(os.path.basename(source))[0] if source else "scenario")
    return Scenario(spec=spec, params=params, name=name, variant=variant, raw=doc, source=source)


def _blame(path: str, variant: str | None, raw: Mapping[str, Any], doc: Mapping[str, Any]) -> str:
    """Name the variant in the path when the bad value came from it."""
    if variant is None:
        return path
    over = (raw.get("variants") or {}).get(variant) or {}
    head = path.split("[")[0].split(".")
    cur: Any = over
    for p in head:
        if isinstance(cur, Mapping) and p in cur:
            cur = cur[p]
        else:
            return path
    return f"variants.{variant}.{path}"


def _check_plant_support(spec: ScenarioSpec) -> None:
    """Combinations that cannot mean anything."""
    if spec.plant == "ideal":
        t = spec.terrain
        if t.kind != "flat":
            raise ScenarioError("terrain.kind", f"the ideal plant runs on flat ground only, got {t.kind!r} (use plant: mujoco)")
        if t.patches:
            raise ScenarioError("terrain.patches", "the ideal plant has no contact friction; friction patches need plant: mujoco")
        if spec.disturbances.rear_lateral.mode == "friction":
            raise ScenarioError("disturbances.rear_lateral.mode",
                                "'friction' acts through contacts; the ideal plant takes mode 'force'")
    if spec.plant == "mujoco":
        d = spec.disturbances
        if d.payload or d.unbalanced_wheel:
            key = "payload" if d.payload else "unbalanced_wheel"
            raise ScenarioError(f"disturbances.{key}", "the Ch. 4 inertial uncertainties exist only in the ideal plant (plant: ideal)")
    c = spec.controller
    if c.inputs == 8 and (c.distribution != "pinv" or c.observer):
        key = "controller.distribution" if c.distribution != "pinv" else "controller.observer"
        raise ScenarioError(key, "8 inputs (Ch. 4) support distribution 'pinv' without observer only (rovertrac.controller)")
    if c.torque_limit_Nm is not None and c.inputs == 8:
        raise ScenarioError("controller.torque_limit_Nm", "a torque limit needs the traction stage (inputs: 7)")


def load_scenario(path: str, variant: str | None = None, sets: Sequence[str] = ()) -> Scenario:
    """Load, merge and validate one scenario file (see the module docstring for the order)."""
    return resolve(load_raw(path), variant=variant, sets=sets, source=str(path))


def validate_all(path: str, sets: Sequence[str] = ()) -> list[Scenario]:
    """The base scenario and every variant, each validated; the first error raises."""
    raw = load_raw(path)
    out = [resolve(raw, None, sets, source=str(path))]
    for name in variant_names(_with_variant_sets(raw, sets)):
        out.append(resolve(raw, name, sets, source=str(path)))
    return out


def _with_variant_sets(raw: Mapping[str, Any], sets: Sequence[str]) -> dict[str, Any]:
    doc = copy.deepcopy(dict(raw))
    for s in sets:
        parts, value = parse_set(s)
        if parts[0] == "variants":
            apply_set(doc, parts, value)
    return doc
