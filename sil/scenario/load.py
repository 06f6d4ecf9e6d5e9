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
import os
from typing import Any, Mapping, Sequence

import yaml
from pydantic import BaseModel, ValidationError

from rovertrac.params import ParameterError, RoverParams, builtin, BUILTIN_NAMES


from sil.scenario.schema import _CHOICE_NOUN, MAX_TRAJECTORY_POINTS, MAX_VARIANTS, Scenario, ScenarioSpec
from sil.scenario.yamlsafe import (MAX_NAME_CHARS, ScenarioError, _Refused, _check_component, _check_strings, _first_line,
                                   _safe_yaml, _short, _yaml11_hint, load_raw)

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
    from sil.scenario.adapters import TrajectoryBuildError, build_trajectory

    points = spec.sim.duration_s / spec.trajectory.grid_dt_s
    if points > MAX_TRAJECTORY_POINTS:
        raise ScenarioError("trajectory.grid_dt_s", f"sim.duration_s / grid_dt_s = {points:.4g} points of the desired path; "
                                                    f"at most {MAX_TRAJECTORY_POINTS} (use a coarser grid_dt_s)")
    try:
        build_trajectory(spec, params, grid_dt_s=max(spec.trajectory.grid_dt_s, 0.05), check_only=True)
    except TrajectoryBuildError as e:
        raise ScenarioError(e.path, e.reason) from None


def resolve(raw: Mapping[str, Any], variant: str | None = None, sets: Sequence[str] = (),
            source: str | None = None, *, trajectory: bool = True) -> Scenario:
    """Validate a raw scenario dict (one variant, ``--set`` overrides applied) into a :class:`Scenario`.

    This is the one validation path: ``validate`` and ``run`` (and ``compare``, ``model export``)
    all come here, and everything that building the run would refuse is checked here
    (:func:`_preflight`), so a scenario that validates does not fail at build time.
    ``trajectory=False`` skips the check of the desired trajectory (a coarse build of it): for a
    worker whose head already checked the same scenario, and whose run builds it anyway.
    """
    try:
        return _resolve(raw, variant, sets, source, trajectory)
    except ScenarioError as err:
        reason = _yaml11_hint(err.reason)
        if reason != err.reason:
            raise ScenarioError(err.path, reason) from None
        raise


def _resolve(raw: Mapping[str, Any], variant: str | None, sets: Sequence[str], source: str | None,
             trajectory: bool = True) -> Scenario:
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
    return _checked(doc, variant, base, source, None, trajectory)


def _checked(doc: dict[str, Any], variant: str | None, base: Mapping[str, Any], source: str | None,
             like: Scenario | None, trajectory: bool = True) -> Scenario:
    """``doc`` (variant merged, overrides applied) validated into a Scenario. With ``like`` (a
    scenario resolved in full whose rover set, trajectory and tracking law ``doc`` does not
    change: :func:`resolve_like`) the rover set is taken from it and the trajectory and the
    tracking law are not checked again."""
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
        if like is None:
            params = _build_params(spec.rover, spec.controller.gains)
            if trajectory:
                _check_trajectory(spec, params)
        else:
            params = like.params
        _check_plant_support(spec)
        sc = Scenario(spec=spec, params=params, name=name, variant=variant, raw=doc, source=source)
        _preflight(sc, law=like is None)
    except ScenarioError as err:
        raise ScenarioError(_blame(err.path, variant, base, doc), err.reason) from None
    return sc


# Key paths (and everything under them) that reach none of the rover set (rover.*,
# controller.gains.*), the desired trajectory (trajectory.*, sim.duration_s, the rover set) and
# the tracking law (the rover set, controller.tracking): changing only such keys, a scenario
# needs the schema, the plant checks and the preflight of the plant again, not the trajectory
# (the expensive check) or the law. Any other key: the whole resolve (the conservative default).
LIGHT_KEYS = ("sim.seed", "terrain", "sensing", "disturbances", "output", "plant", "controller.distribution",
              "controller.observer", "controller.torque_limit_Nm", "controller.inputs")


def light_key(key: str) -> bool:
    """Whether overriding ``key`` leaves the rover set, the trajectory and the tracking law as they are."""
    return any(key == p or key.startswith(p + ".") for p in LIGHT_KEYS)


def _apply_copied(doc: Mapping[str, Any], parts: Sequence[str], value: Any) -> dict[str, Any]:
    """:func:`apply_set` on a copy of ``doc`` that shares everything off the key's path."""
    out = dict(doc)
    cur: Any = out
    for p in parts[:-1]:
        if isinstance(cur, dict) and isinstance(cur.get(p), (dict, list)):
            cur[p] = copy.copy(cur[p])
            cur = cur[p]
        elif isinstance(cur, list) and p.isdigit() and int(p) < len(cur) and isinstance(cur[int(p)], (dict, list)):
            cur[int(p)] = copy.copy(cur[int(p)])
            cur = cur[int(p)]
        else:
            break  # apply_set creates what is missing here, or refuses
    apply_set(out, parts, value)
    return out


def resolve_like(like: Scenario, raw: Mapping[str, Any], sets: Sequence[tuple[list[str], Any]]) -> Scenario:
    """The scenario ``like`` (resolved in full by :func:`resolve` from ``raw``) with the parsed
    overrides ``sets`` applied again, each of a key ``like`` was resolved with and every one a
    :func:`light_key`: validated as :func:`resolve` would, with the same one-line errors, but
    without checking the trajectory and the tracking law again (their inputs are ``like``'s)."""
    doc: Mapping[str, Any] = like.raw
    for parts, value in sets:
        doc = _apply_copied(doc, parts, value)
    try:
        return _checked(dict(doc), like.variant, raw, like.source, like)
    except ScenarioError as err:
        reason = _yaml11_hint(err.reason)
        if reason != err.reason:
            raise ScenarioError(err.path, reason) from None
        raise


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
    if spec.plant == "ideal":
        for i, f in enumerate(spec.disturbances.faults):
            if f.kind == "locked":
                raise ScenarioError(f"disturbances.faults[{i}].kind",
                                    "'locked' makes the wheel skid; the ideal plant's wheels cannot slip (plant: mujoco)")
    c = spec.controller
    if (c.friction != "nominal" or c.faults != "ignored") and c.inputs != 7:
        key = "controller.friction" if c.friction != "nominal" else "controller.faults"
        raise ScenarioError(key, "needs the traction stage (inputs: 7)")
    if c.friction == "true" and spec.terrain.patches:
        raise ScenarioError("controller.friction", "the 'true' oracle reads terrain.friction per wheel; it does not follow "
                            "friction patches (terrain.patches)")
    if spec.plant == "mujoco":
        _check_truth_window(spec)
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


def _check_truth_window(spec: ScenarioSpec) -> None:
    """The twin's per-step truth ring must hold a whole control hold: the row's truth
    (``truth.force``) is the hold's first physics step only then (sil.run.metrics)."""
    hold_s = spec.sim.physics_per_control * spec.sim.dt_s
    if spec.output.truth_filter_s < hold_s - 1e-9:
        raise ScenarioError("output.truth_filter_s", f"{spec.output.truth_filter_s:g} s is shorter than one control hold "
                            f"({hold_s:g} s = 1/sim.control_rate_hz): the truth would leave the hold's first step")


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


def _preflight(sc: Scenario, law: bool = True) -> None:
    """Build, without running, everything that ``run`` builds from the scenario and that can refuse
    it: the plant's parameter set, the twin's settings and heightfield file, the tracking law
    (unless ``law`` is False: :func:`resolve_like`)."""
    from rovertrac.control_law import TrackingLaw
    from sil.scenario import adapters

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
    if law and kind in ("opid", "ors"):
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
