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
import re
import reprlib
import stat
import unicodedata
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

# Limits on what a scenario may ask for (docs/scenarios.md, "Limits"): each rules out input that
# cannot be parsed, checked or run in bounded time and memory.
MAX_FILE_BYTES = 1 << 20  # a scenario file of more than 1 MiB is refused unread
MAX_YAML_TEXT_NODES = 20_000  # scalars + collections as written (a shipped scenario has ~300)
MAX_YAML_NODES = 100_000  # scalars + collections after alias expansion (a 650-byte alias bomb has ~10^9)
MAX_YAML_DEPTH = 32  # nesting of mappings / lists (a scenario needs 6)
MAX_NAME_CHARS = 100  # scenario and variant names (one path component)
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
    ("disturbances", "rear_lateral", "mode"): ("rear lateral mode", REAR_LATERAL_MODES),
}


class ScenarioError(ValueError):
    """A scenario is invalid. ``str(err)`` is one line: ``<key.path>: <reason>``."""

    def __init__(self, path: str, reason: str) -> None:
        path = " ".join(str(path).split())
        self.path = path if len(path) <= 200 else path[:200] + "..."  # a key of the file can be long
        reason = " ".join(str(reason).split())  # one line, always
        self.reason = reason if len(reason) <= 500 else reason[:500] + "..."
        super().__init__(f"{path}: {self.reason}" if path else self.reason)


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlevel = 2


def _short(value: Any) -> str:
    """A bounded repr for messages: never formats more than a few elements of a (possibly
    alias-expanded) value."""
    return _REPR.repr(value)


# ---- bounded YAML --------------------------------------------------------------------------

class _Refused(Exception):
    """A YAML document refused by a limit (the reason is one line)."""


# libyaml's parser when present (about 25x faster than PyYAML's own), else PyYAML's; both safe.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _prescan(text: str) -> None:
    """Count nesting depth and values on the event stream (iterative, nothing is built), so that
    the composer, which recurses, only ever sees bounded input."""
    depth = nodes = 0
    for ev in yaml.parse(text, Loader=_YAML_LOADER):
        if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            nodes += 1
            if depth > MAX_YAML_DEPTH:
                raise _Refused(f"nesting deeper than {MAX_YAML_DEPTH} levels (line {ev.start_mark.line + 1})")
        elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(ev, (yaml.ScalarEvent, yaml.AliasEvent)):
            nodes += 1
        if nodes > MAX_YAML_TEXT_NODES:
            raise _Refused(f"more than {MAX_YAML_TEXT_NODES} values in the text")


def _graph_size(root: yaml.Node, max_nodes: int = MAX_YAML_NODES) -> tuple[int, int]:
    """(values, depth) of a composed node graph once its aliases are expanded, without expanding it.

    Aliases make the graph a DAG whose tree can be exponentially larger than the text (an alias
    bomb); sizes are summed with memoisation in one iterative pass, so the cost is that of the
    text. Stops with :class:`_Refused` as soon as a subtree exceeds ``max_nodes`` values, and on a
    recursive alias (a node containing itself).
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()

    def children(n: yaml.Node) -> list[yaml.Node]:
        if isinstance(n, yaml.SequenceNode):
            return list(n.value)
        if isinstance(n, yaml.MappingNode):
            return [x for kv in n.value for x in kv]
        return []

    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        n, done = stack.pop()
        if done:
            on_path.discard(id(n))
            ch = children(n)
            size[id(n)] = 1 + sum(size[id(c)] for c in ch)
            depth[id(n)] = 1 + max((depth[id(c)] for c in ch), default=0)
            if size[id(n)] > max_nodes:
                raise _Refused(f"more than {max_nodes} values after expanding aliases (an alias bomb?)")
            continue
        if id(n) in size:
            continue
        if id(n) in on_path:
            raise _Refused("a recursive alias (a value that contains itself)")
        on_path.add(id(n))
        stack.append((n, True))
        for c in children(n):
            if id(c) in on_path:
                raise _Refused("a recursive alias (a value that contains itself)")
            if id(c) not in size:
                stack.append((c, False))
    return size[id(root)], depth[id(root)]


def _safe_yaml(text: str) -> Any:
    """``yaml.safe_load`` of one document within the node and depth limits (raises _Refused or
    yaml.YAMLError). Returns None for an empty document."""
    _prescan(text)
    loader = _YAML_LOADER(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _graph_size(node)[1] > MAX_YAML_DEPTH:
            raise _Refused(f"nesting deeper than {MAX_YAML_DEPTH} levels after expanding aliases")
        try:
            return loader.construct_document(node)
        except (ValueError, OverflowError, TypeError) as e:  # e.g. an integer of more than 4300 digits
            raise _Refused(f"a value cannot be read ({_first_line(e)[:80]})") from None
    finally:
        loader.dispose()


def _check_strings(data: Any, where: str = "") -> None:
    """Refuse NUL and other control characters in every key and string (iterative walk)."""
    stack: list[tuple[Any, str]] = [(data, where)]
    while stack:
        v, path = stack.pop()
        if isinstance(v, str):
            bad = next((ch for ch in v if unicodedata.category(ch) == "Cc" and ch not in "\t\n\r"), None)
            if bad is not None:
                raise ScenarioError(path or "(top level)", f"contains the control character U+{ord(bad):04X} (NUL bytes and control characters are not allowed)")
        elif isinstance(v, dict):
            for k, x in v.items():
                kp = f"{path}.{k}" if path else str(k)
                if isinstance(k, str):
                    stack.append((k, kp))
                stack.append((x, kp))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                stack.append((x, f"{path}[{i}]"))


def _check_component(value: Any, key: str, what: str) -> str:
    """A scenario or variant name used as one folder name: a non-empty string of at most
    :data:`MAX_NAME_CHARS` characters, no path separator, not ``.`` or ``..``, no control or
    invisible-format characters, no leading or trailing space."""
    if not isinstance(value, str):
        raise ScenarioError(key, f"{what} must be a string, got {_short(value)}")
    why = None
    if not value:
        why = "must not be empty"
    elif len(value) > MAX_NAME_CHARS:
        why = f"must be at most {MAX_NAME_CHARS} characters, got {len(value)}"
    elif "/" in value or "\\" in value or (os.sep in value) or (os.altsep and os.altsep in value):
        why = "must not contain a path separator"
    elif value in (".", "..") or set(value) == {"."}:
        why = f"must not be {value!r}"
    elif any(unicodedata.category(ch)[0] in "CZ" and ch != " " for ch in value):
        why = "must not contain control, format or line-break characters"
    elif value != value.strip():
        why = "must not start or end with a space"
    elif value.startswith("-"):
        why = "must not start with '-'"
    if why:
        raise ScenarioError(key, f"{what} {_short(value)} is used as a folder name and {why}")
    return value


_YAML11_EXP = re.compile(r"'[-+]?(\d+\.?|\.\d+)\d*[eE][-+]?\d+'")


def _yaml11_hint(reason: str) -> str:
    """YAML 1.1 (PyYAML) reads 1e308 (no dot, or no exponent sign) as a string: say so."""
    m = _YAML11_EXP.search(reason)
    if m is None or "YAML 1.1" in reason:
        return reason
    txt = m.group(0).strip("'")
    try:
        x = float(txt)
    except ValueError:
        return reason
    if "an integer" in reason:
        if not (math.isfinite(x) and x.is_integer() and abs(x) < 1e18):
            return reason
        suggestion = str(int(x))
    else:  # the same digits in the form YAML 1.1 reads as a float: a dot and a signed exponent
        mant, exp = re.split("[eE]", txt)
        suggestion = (mant if "." in mant else mant + ".0") + "e" + (exp if exp[0] in "+-" else "+" + exp)
    how = "without a dot" if "." not in re.split("[eE]", txt)[0] else "without a sign in the exponent"
    return f"{reason} (YAML 1.1 reads {txt} {how} as a string: write {suggestion})"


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


class PatchSpec(_Model):
    """A rectangle of the ground (world frame) with its own friction."""

    x_m: list[float]  # [m] [x_min, x_max]
    y_m: list[float]  # [m] [y_min, y_max]
    mu_long: float = Field(gt=0.0, le=10.0)  # [-]
    mu_lat: float | None = Field(None, ge=0.0, le=10.0)  # [-]; default: the same as mu_long

    @field_validator("x_m", "y_m")
    @classmethod
    def _interval(cls, v: list[float]) -> list[float]:
        if len(v) != 2 or not v[0] < v[1]:
            raise ValueError(f"needs [min, max] with min < max, got {v}")
        return v



class HeightfieldSpec(_Model):
    """Rough ground (mirrors :class:`sil.twin.TwinTerrain`): a file, or seeded procedural terrain."""

    file: str | None = None  # .png (grey levels scaled to amplitude_m) or .npy (heights [m]); relative to the scenario file
    seed: int = Field(0, ge=0)  # procedural terrain seed
    size_m: float = Field(16.0, gt=0.0, le=MAX_HEIGHTFIELD_SIZE_M)  # [m] side of the square heightfield
    cell_m: float = Field(0.25, gt=0.0)  # [m] procedural cell size (>= 0.2 with cylinder wheels)
    amplitude_m: float = Field(0.05, ge=0.0, le=MAX_AMPLITUDE_M)  # [m] peak-to-peak height
    flat_radius_m: float = Field(2.0, ge=0.0)  # [m] flat disc around the start (procedural)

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
    estimator: Literal["attitude", "thesis-flat"] = "attitude"
    # lateral rows of Ln (5.73) in the thesis optimum's cost: "printed" (as published) or "physical"
    optimal_ln: Literal["printed", "physical"] = "printed"
    # run the controller's C core where it applies (rovertrac/ccontrol.py); false: the Python
    # reference step throughout (the same numbers, tests/test_ccontrol.py)
    compiled: bool = True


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


class ScenarioSpec(_Model):
    name: str | None = None  # default: the file name; one safe path component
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
    if len(item) > 10_000:
        raise ScenarioError(key.strip()[:100], "a --set value of more than 10000 characters")
    try:
        value = _safe_yaml(text) if text.strip() else None
    except yaml.YAMLError as e:
        raise ScenarioError(key.strip(), f"value {_short(text)} is not valid YAML ({_first_line(e)[:120]})") from None
    except _Refused as e:
        raise ScenarioError(key.strip(), f"value refused: {e}") from None
    if isinstance(value, dict):
        raise ScenarioError(key.strip(), "a --set value must be a scalar or a flow list, not a mapping")
    _check_strings(value, key.strip())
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


def _read_scenario_bytes(path: str) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES`; the file type is checked
    on the descriptor (opened O_NONBLOCK, so a FIFO cannot block) before reading."""
    key = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ScenarioError(key, "no such file") from None
    except OSError as e:
        raise ScenarioError(key, f"cannot read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(key, "is a directory, not a scenario file")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(key, "not a regular file")
        if st.st_size > MAX_FILE_BYTES:
            raise ScenarioError(key, f"file too large ({st.st_size} bytes; a scenario is at most {MAX_FILE_BYTES})")
        chunks, n = [], 0
        while n <= MAX_FILE_BYTES:
            try:
                b = os.read(fd, MAX_FILE_BYTES + 1 - n)
            except OSError as e:
                raise ScenarioError(key, f"cannot read ({e.strerror})") from None
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > MAX_FILE_BYTES:
            raise ScenarioError(key, f"file too large (a scenario is at most {MAX_FILE_BYTES} bytes)")
        return b"".join(chunks)
    finally:
        os.close(fd)


def load_raw(path: str) -> dict[str, Any]:
    """Parse a scenario file into a plain dict (safe YAML within the limits of docs/scenarios.md)."""
    key = str(path)
    data_bytes = _read_scenario_bytes(path)
    if b"\x00" in data_bytes:
        at = data_bytes.index(bytes(1))
        line = data_bytes.count(b"\n", 0, at) + 1
        raise ScenarioError(key, f"not a text file (a NUL byte at line {line}, offset {at})")
    try:
        text = data_bytes.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(key, f"not UTF-8 text (byte 0x{data_bytes[e.start]:02x} at offset {e.start})") from None
    try:
        data = _safe_yaml(text)
    except _Refused as e:
        raise ScenarioError(key, f"refused: {e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "file"
        why = getattr(e, "problem", None) or _first_line(e)
        raise ScenarioError(key, f"not valid YAML at {where}: {' '.join(str(why).split())[:120]}") from None
    if data is None:
        raise ScenarioError(key, "empty scenario (the file holds no YAML mapping)")
    if not isinstance(data, dict):
        raise ScenarioError(key, f"top level must be a mapping, got {type(data).__name__}")
    _check_strings(data)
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
        return ScenarioError(path, f"unknown {noun} {_short(inp)} (expected {expected})")
    if typ == "finite_number":
        return ScenarioError(path, f"must be a finite number, got {_short(inp)}")
    if typ == "missing":
        return ScenarioError(path, "required key is missing")
    if typ in ("float_type", "float_parsing", "int_type", "int_parsing", "bool_type", "string_type", "list_type",
               "dict_type", "model_type", "model_attributes_type", "int_from_float"):
        want = {"float": "a number", "int": "an integer", "bool": "true or false", "string": "a string",
                "list": "a list", "dict": "a mapping", "model": "a mapping", "model_attributes": "a mapping"}
        w = want.get(typ.rsplit("_", 1)[0], typ)
        if typ == "int_from_float":
            w = "an integer"
        return ScenarioError(path, f"expected {w}, got {_short(inp)}")
    if typ in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ctx = err.get("ctx", {})
        op, lim = {"greater_than": (">", ctx.get("gt")), "greater_than_equal": (">=", ctx.get("ge")),
                   "less_than": ("<", ctx.get("lt")), "less_than_equal": ("<=", ctx.get("le"))}[typ]
        return ScenarioError(path, f"must be {op} {lim}, got {_short(inp)}")
    if typ == "union_tag_invalid":
        return ScenarioError(path, f"unknown kind {err.get('ctx', {}).get('tag', inp)!r} (expected {err.get('ctx', {}).get('expected_tags', '')})")
    if typ == "union_tag_not_found":
        return ScenarioError(path, "missing key 'kind'")
    if typ == "value_error":
        return ScenarioError(path, msg.removeprefix("Value error, "))
    return ScenarioError(path, f"{msg}, got {_short(inp)}")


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

    points = spec.sim.duration_s / spec.trajectory.grid_dt_s
    if points > MAX_TRAJECTORY_POINTS:
        raise ScenarioError("trajectory.grid_dt_s", f"sim.duration_s / grid_dt_s = {points:.4g} points of the desired path; "
                                                    f"at most {MAX_TRAJECTORY_POINTS} (use a coarser grid_dt_s)")
    try:
        build_trajectory(spec, params, grid_dt_s=max(spec.trajectory.grid_dt_s, 0.05))
    except TrajectoryBuildError as e:
        raise ScenarioError(e.path, e.reason) from None


def resolve(raw: Mapping[str, Any], variant: str | None = None, sets: Sequence[str] = (),
            source: str | None = None) -> Scenario:
    """Validate a raw scenario dict (one variant, ``--set`` overrides applied) into a :class:`Scenario`.

    This is the one validation path: ``validate`` and ``run`` (and ``compare``, ``model export``)
    all come here, and everything that building the run would refuse is checked here
    (:func:`_preflight`), so a scenario that validates does not fail at build time.
    """
    try:
        return _resolve(raw, variant, sets, source)
    except ScenarioError as err:
        reason = _yaml11_hint(err.reason)
        if reason != err.reason:
            raise ScenarioError(err.path, reason) from None
        raise


def _resolve(raw: Mapping[str, Any], variant: str | None, sets: Sequence[str], source: str | None) -> Scenario:
    _check_strings(raw)
    parsed = [parse_set(s) for s in sets]
    base = copy.deepcopy(dict(raw))
    for parts, value in parsed:
        if parts[0] == "variants":
            apply_set(base, parts, value)
    variants = base.get("variants") or {}
    if not isinstance(variants, dict):
        raise ScenarioError("variants", f"expected a mapping of name -> overrides, got {type(variants).__name__}")
    if len(variants) > MAX_VARIANTS:
        raise ScenarioError("variants", f"{len(variants)} variants; at most {MAX_VARIANTS}")
    for vname in variants:
        _check_component(vname, f"variants.{_short(vname) if not isinstance(vname, str) else vname[:MAX_NAME_CHARS]}",
                         "variant name")
    doc = base
    if variant is not None:
        _check_component(variant, "variants", "variant name")
        if variant not in variants:
            known = ", ".join(variants) or "none"
            raise ScenarioError("variants", f"unknown variant {_short(variant)} (known: {known})")
        over = variants[variant]
        if over is None:
            over = {}
        if not isinstance(over, dict):
            raise ScenarioError(f"variants.{variant}", f"expected a mapping, got {type(over).__name__}")
        if "variants" in over:
            raise ScenarioError(f"variants.{variant}.variants", "a variant cannot define variants")
        doc = deep_merge(base, over)
    for parts, value in parsed:
        if parts[0] != "variants":
            apply_set(doc, parts, value)
    try:
        spec = ScenarioSpec.model_validate(doc)
    except ValidationError as e:
        err = _explain(e.errors(include_url=False)[0], ScenarioSpec)
        raise ScenarioError(_blame(err.path, variant, base, doc), err.reason) from None
    try:
        if spec.name is not None:
            name = _check_component(spec.name, "name", "scenario name")
        else:
            name = os.path.splitext(os.path.basename(source))[0] if source else "scenario"
            _check_component(name, "name", f"scenario name (from the file name {os.path.basename(str(source))!r}; set 'name:')")
        params = _build_params(spec.rover, spec.controller.gains)
        _check_trajectory(spec, params)
        _check_plant_support(spec)
        sc = Scenario(spec=spec, params=params, name=name, variant=variant, raw=doc, source=source)
        _preflight(sc)
    except ScenarioError as err:
        raise ScenarioError(_blame(err.path, variant, base, doc), err.reason) from None
    return sc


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


# What the twin's settings and the plant parameters call a key -> the scenario key.
_TWIN_KEYS = {
    "terrain.size_m": "terrain.heightfield.size_m", "terrain.cell_m": "terrain.heightfield.cell_m",
    "terrain.amplitude_m": "terrain.heightfield.amplitude_m", "terrain.flat_radius_m": "terrain.heightfield.flat_radius_m",
    "terrain.seed": "terrain.heightfield.seed", "terrain.hfield_path": "terrain.heightfield.file",
    "friction_patches": "terrain.patches", "twin.friction_patches": "terrain.patches", "twin.dt_s": "sim.dt_s",
    "twin.rolling_resistance": "terrain.rolling_resistance", "twin.truth_filter_s": "output.truth_filter_s",
    "twin.rear_lateral_force_N": "disturbances.rear_lateral.force_N", "twin.seed": "sim.seed",
    "twin.wheel_torque_limit_Nm": "controller.torque_limit_Nm", "twin.cone": "terrain.cone",
    "friction": "terrain.friction", "uncertainty.rear_lateral_N": "disturbances.rear_lateral.force_N",
}


def _scenario_key(message: str) -> tuple[str, str]:
    """``"<twin or parameter key>: reason"`` -> (scenario key, reason)."""
    key, sep, why = " ".join(str(message).split()).partition(": ")
    if not sep:
        return "plant", key
    base = key.split("[")[0]
    for k in sorted(_TWIN_KEYS, key=len, reverse=True):
        if base == k or base.startswith(k + "."):
            return _TWIN_KEYS[k], why
    return key, why


def _heightfield_path(sc: Scenario) -> str | None:
    """The heightfield file, which must lie inside the scenario's folder (docs/scenarios.md)."""
    h = sc.spec.terrain.heightfield
    if h is None or h.file is None:
        return None
    base = os.path.realpath(os.path.dirname(os.path.abspath(sc.source)) if sc.source else os.getcwd())
    path = os.path.realpath(os.path.join(base, h.file))
    if os.path.commonpath([base, path]) != base or path == base:
        raise ScenarioError("terrain.heightfield.file", "must name a file inside the scenario's folder "
                                                        "(a relative path that does not leave it, no symlink out of it)")
    return path


def _preflight(sc: Scenario) -> None:
    """Build, without running, everything that ``run`` builds from the scenario and that can refuse
    it: the plant's parameter set, the twin's settings and heightfield file, the tracking law."""
    from rovertrac.control_law import TrackingLaw
    from sil import adapters

    spec = sc.spec
    if spec.plant == "mujoco" and spec.sim.dt_s > 0.01:
        raise ScenarioError("sim.dt_s", f"the MuJoCo twin needs dt_s <= 0.01 s, got {spec.sim.dt_s:g}")
    try:
        adapters.plant_params(sc)
    except ParameterError as e:
        raise ScenarioError(*_scenario_key(str(e))) from None
    if spec.plant == "mujoco":
        path = _heightfield_path(sc)
        try:
            from sil.twin.settings import MIN_CELL_CYLINDER_M, heightfield_shape

            from sil.twin.settings import load_heightfield_npy

            settings = adapters.twin_settings(sc)
            if path is not None:
                # the whole check the build does: header, size, regular file; an NPY's values as well
                nrow, ncol = load_heightfield_npy(path).shape if path.lower().endswith(".npy") else heightfield_shape(path)
                cell = spec.terrain.heightfield.size_m / (max(nrow, ncol) - 1)
                if spec.terrain.wheel_collision == "cylinder" and cell < MIN_CELL_CYLINDER_M - 1e-12:
                    raise ScenarioError("terrain.heightfield.size_m",
                                        f"{ncol} x {nrow} samples over {spec.terrain.heightfield.size_m:g} m give "
                                        f"{cell:.3f} m cells < {MIN_CELL_CYLINDER_M} m with cylinder wheels; "
                                        "use terrain.wheel_collision: capsule or a larger size_m")
            del settings
        except ParameterError as e:
            raise ScenarioError(*_scenario_key(str(e))) from None
    kind = spec.controller.tracking
    if kind in ("opid", "ors"):
        try:
            TrackingLaw.from_params(sc.params, kind)
        except ValueError as e:
            key, _, why = " ".join(str(e).split()).partition(": ")
            key = key.split(" ")[0]
            full = f"controller.gains.{key}" if key in spec.controller.gains else f"rover.control.{key}"
            raise ScenarioError(full, why or key) from None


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
