"""Sweep files: a campaign of runs over grids and Monte Carlo draws (``docs/sweeps.md``).

A sweep file (YAML, ``yaml.safe_load``) names one scenario file, the variants to run, a full
factorial ``grid`` of scenario key paths, ``zip`` groups of keys that vary together, Monte
Carlo ``random`` draws (``samples`` per grid point) and fixed ``set`` overrides. Every run is
resolved through :func:`sil.scenario.resolve` (variant merged, overrides applied, validated)
by :func:`plan` before anything runs; a bad value fails the whole sweep at once with one line
``<sweep key>: run <i> (<variant>): <scenario key>: <reason>``.

Determinism (all of it is a function of the sweep file):

* run order: variants (outer, in the listed order) x grid points (grid keys in file order, the
  last varying fastest, each zip group one factor after the grid keys) x samples;
* point index ``p = grid_point * samples + sample`` (the same for every variant, so the
  variants of one point are paired);
* per-run seed: unless the sweep names ``sim.seed`` itself, ``sim.seed`` is
  ``SeedSequence(seed, spawn_key=(0, p)).generate_state(1)[0]`` (a uint32; numpy documents
  SeedSequence as stable across versions and platforms; Python's ``hash()`` is never used);
* Monte Carlo draws: sample ``s`` of key ``k`` comes from
  ``default_rng(SeedSequence(seed, spawn_key=(1, s, crc32(k))))``, so a sample's draws are the
  same at every grid point and for every variant (common random numbers), and adding or
  removing a key leaves the other keys' draws unchanged.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import zlib
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal, Mapping, Sequence, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from sil.scenario import (Scenario, ScenarioError, light_key, load_raw, parse_set, resolve, resolve_like,
                          variant_names)

__all__ = ["SweepError", "SweepSpec", "RunPlan", "RunTable", "Plan", "load_sweep", "parse_sweep", "plan", "draw",
           "count_runs", "MAX_RUNS",
           "run_seed", "run_id", "project_version", "set_string"]


class SweepError(ValueError):
    """A sweep file is invalid. ``str(err)`` is one line: ``<key.path>: <reason>``."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = " ".join(str(reason).split())
        super().__init__(f"{path}: {self.reason}" if path else self.reason)


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Bounded(_M):
    """A distribution with bounds ``low``, ``high`` (either may be None where a subclass allows
    it); where both are given, low < high is required."""

    _order_note: ClassVar[str] = ""

    @model_validator(mode="after")
    def _order(self) -> "_Bounded":
        low, high = self.low, self.high  # declared by each subclass
        if low is not None and high is not None and not low < high:
            raise ValueError(f"needs low < high{self._order_note}, got low={low:g}, high={high:g}")
        return self


class Uniform(_Bounded):
    """x ~ U[low, high)."""

    dist: Literal["uniform"]
    low: float
    high: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


class Normal(_Bounded):
    """x ~ N(mean, std^2), optionally truncated to [low, high] (inverse-CDF sampling)."""

    dist: Literal["normal"]
    mean: float
    std: float = Field(gt=0.0)
    low: float | None = None  # truncation bounds (either or both)
    high: float | None = None

    def sample(self, rng: np.random.Generator) -> float:
        if self.low is None and self.high is None:
            return float(rng.normal(self.mean, self.std))
        from scipy.special import ndtr, ndtri

        a = 0.0 if self.low is None else float(ndtr((self.low - self.mean) / self.std))
        b = 1.0 if self.high is None else float(ndtr((self.high - self.mean) / self.std))
        if not b > a:
            raise ValueError("the truncation interval has no probability mass")
        u = a + (b - a) * float(rng.random())
        x = self.mean + self.std * float(ndtri(u))
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        return float(min(max(x, lo), hi))


class LogNormal(_M):
    """x = exp(y), y ~ N(log_mean, log_std^2) (numpy's ``lognormal(mean, sigma)``); median exp(log_mean)."""

    dist: Literal["lognormal"]
    log_mean: float
    log_std: float = Field(gt=0.0)

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.lognormal(self.log_mean, self.log_std))


class Integers(_Bounded):
    """x ~ uniform on the integers low, low + 1, ..., high - 1 (high exclusive, as numpy)."""

    dist: Literal["integers"]
    low: int
    high: int
    _order_note: ClassVar[str] = " (high exclusive)"

    def sample(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.low, self.high))


class Choice(_M):
    """One of ``values`` (any YAML values), with probabilities ``p`` (default equal)."""

    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1)
    p: list[float] | None = None

    @model_validator(mode="after")
    def _probs(self) -> "Choice":
        if self.p is not None:
            if len(self.p) != len(self.values):
                raise ValueError(f"p needs one probability per value ({len(self.values)}), got {len(self.p)}")
            if any(not (math.isfinite(x) and x >= 0) for x in self.p) or abs(sum(self.p) - 1.0) > 1e-9:
                raise ValueError(f"p must be non-negative and sum to 1, got {self.p}")
        return self

    def sample(self, rng: np.random.Generator) -> Any:
        if self.p is None:
            return self.values[int(rng.integers(0, len(self.values)))]
        return self.values[int(rng.choice(len(self.values), p=self.p))]


Dist = Annotated[Union[Uniform, Normal, LogNormal, Integers, Choice], Field(discriminator="dist")]


class Derived(_M):
    """A report metric ``metric / (scale * axis)`` (e.g. the acceleration limit in units of mu g)."""

    metric: str
    per_axis: str  # an axis key (grid, zip or random)
    scale: float = 1.0
    unit: str = "1"



class SweepSpec(_M):
    name: str = ""
    description: str = ""
    scenario: str  # relative to the sweep file
    variants: list[str] | None = None  # default: all of the scenario's variants (or the base scenario if it has none)
    grid: dict[str, list[Any]] = {}  # key path -> values (full factorial)
    zip: list[dict[str, list[Any]]] = []  # groups of key paths whose value lists advance together
    random: dict[str, Dist] = {}  # key path -> distribution
    samples: int = Field(1, ge=1)  # Monte Carlo draws per grid point
    seed: int = Field(0, ge=0)  # campaign seed
    set: dict[str, Any] = {}  # fixed overrides (key path -> value)
    metrics: list[str] = []  # summary metrics for sweep.md and the figures (dotted summary paths)
    derived: dict[str, Derived] = {}  # extra report metrics

    @field_validator("grid")
    @classmethod
    def _grid(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for k, vals in v.items():
            if not vals:
                raise ValueError(f"{k}: needs at least one value")
        return v

    @field_validator("zip")
    @classmethod
    def _zip(cls, v: list[dict[str, list[Any]]]) -> list[dict[str, list[Any]]]:
        for i, g in enumerate(v):
            if not g:
                raise ValueError(f"group {i} is empty")
            lens = {k: len(x) for k, x in g.items()}
            if len(set(lens.values())) != 1 or 0 in lens.values():
                raise ValueError(f"group {i}: the value lists must have one common, non-zero length, got {lens}")
        return v

    @model_validator(mode="after")
    def _keys(self) -> "SweepSpec":
        seen: dict[str, str] = {}
        places = [("grid", k) for k in self.grid] + [(f"zip[{i}]", k) for i, g in enumerate(self.zip) for k in g]
        places += [("random", k) for k in self.random] + [("set", k) for k in self.set]
        for where, k in places:
            parts = k.split(".")
            if not k or any(not p for p in parts):
                raise ValueError(f"{where}: bad key path {k!r}")
            if parts[0] == "variants":
                raise ValueError(f"{where}.{k}: a sweep cannot change the variants' definitions (list them in 'variants')")
            if k in seen:
                raise ValueError(f"{where}.{k}: the key is also in {seen[k]}")
            seen[k] = where
        axes = set(self.grid) | {k for g in self.zip for k in g} | set(self.random)
        for name, d in self.derived.items():
            if d.per_axis not in axes:
                raise ValueError(f"derived.{name}.per_axis: {d.per_axis!r} is not an axis of the sweep")
        return self

    @property
    def axes(self) -> list[str]:
        """Axis keys in column order: grid keys, zip keys, random keys."""
        return list(self.grid) + [k for g in self.zip for k in g] + list(self.random)


# ---- loading -------------------------------------------------------------------------------

def _loc(loc: Sequence[Any]) -> str:
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p in ("uniform", "normal", "lognormal", "integers", "choice") or str(p).startswith("function-"):
            continue
        else:
            out += ("." if out else "") + str(p)
    return out


def _explain(err: Mapping[str, Any]) -> SweepError:
    path = _loc(err["loc"])
    typ, msg, inp = err["type"], err["msg"], err.get("input")
    if typ == "extra_forbidden":
        return SweepError(path, "unknown key")
    if typ == "missing":
        return SweepError(path, "required key is missing")
    if typ == "union_tag_invalid":
        return SweepError(path + ".dist", f"unknown distribution {err.get('ctx', {}).get('tag', inp)!r} "
                                          "(expected uniform, normal, lognormal, integers, choice)")
    if typ == "union_tag_not_found":
        return SweepError(path, "missing key 'dist' (uniform, normal, lognormal, integers, choice)")
    if typ == "value_error":
        reason = msg.removeprefix("Value error, ")
        head, sep, rest = reason.partition(": ")
        if sep and " " not in head and path in ("", "grid"):  # "key: reason" from a field/model validator
            return SweepError(f"{path}.{head}" if path else head, rest)
        return SweepError(path, reason)
    return SweepError(path, f"{msg}, got {inp!r}")


def parse_sweep(doc: Any, source: str | None = None) -> SweepSpec:
    """Validate a parsed sweep document into a :class:`SweepSpec` (raises :class:`SweepError`)."""
    if not isinstance(doc, dict):
        raise SweepError(source or "sweep", f"top level must be a mapping, got {type(doc).__name__}")
    try:
        return SweepSpec.model_validate(doc)
    except ValidationError as e:
        raise _explain(e.errors(include_url=False)[0]) from None


def load_sweep(path: str) -> tuple[SweepSpec, str]:
    """Parse and validate a sweep file; returns (spec, absolute path of its scenario file)."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except FileNotFoundError:
        raise SweepError(str(path), "no such file") from None
    except OSError as e:
        raise SweepError(str(path), f"cannot read ({e.strerror})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "file"
        raise SweepError(str(path), f"not valid YAML at {where}: {getattr(e, 'problem', None) or e}") from None
    spec = parse_sweep(doc, str(path))
    scen = spec.scenario if os.path.isabs(spec.scenario) else os.path.join(os.path.dirname(os.path.abspath(path)), spec.scenario)
    return spec, os.path.normpath(scen)


# ---- determinism ---------------------------------------------------------------------------

def run_seed(campaign_seed: int, point: int) -> int:
    """``sim.seed`` of point ``point``: the first uint32 word of SeedSequence(seed, spawn_key=(0, point))."""
    return int(np.random.SeedSequence(campaign_seed, spawn_key=(0, point)).generate_state(1, np.uint32)[0])


def draw(spec: SweepSpec, sample: int) -> dict[str, Any]:
    """The Monte Carlo draws of sample ``sample`` (one value per ``random`` key)."""
    out: dict[str, Any] = {}
    for key, dist in spec.random.items():
        ss = np.random.SeedSequence(spec.seed, spawn_key=(1, sample, zlib.crc32(key.encode("utf-8"))))
        try:
            out[key] = dist.sample(np.random.default_rng(ss))
        except ValueError as e:
            raise SweepError(f"random.{key}", str(e)) from None
    return out


def project_version() -> str:
    """The project version (``rovertrac.__version__``, the one place it is written)."""
    from rovertrac import __version__

    return __version__


def canonical_json(obj: Any) -> str:
    """Sorted keys, no spaces, floats by repr: the bytes the run id is hashed from."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True, default=str)


def run_id(scenario: Scenario, version: str) -> str:
    """Stable id of one run: sha256 of the canonical JSON of the resolved scenario
    (the validated spec with every default, the rover set after overrides, the variant name) and
    the project version; the first 16 hex digits."""
    doc = {"scenario": scenario.spec.model_dump(mode="json"), "name": scenario.name,
           "variant": scenario.variant, "version": version}
    return hashlib.sha256(canonical_json(doc).encode("utf-8")).hexdigest()[:16]


def _flow(value: Any) -> str:
    """``value`` as one YAML flow node."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30, allow_unicode=True).strip()
    if text.endswith("\n..."):
        text = text[: -len("\n...")].strip()
    elif text.endswith("..."):
        text = text[:-3].strip()
    return text


def _number_text(value: Any) -> str | None:
    """The YAML text of an int or a finite float (what ``yaml.safe_dump`` writes: ``repr``, a
    float's exponent written with a ``.0`` mantissa), None for anything else."""
    if type(value) is int:
        return str(value)
    if type(value) is float and math.isfinite(value):
        text = repr(value).lower()
        if "." not in text and "e" in text:
            text = text.replace("e", ".0e", 1)
        return text
    return None


def _set_item(key: str, value: Any) -> tuple[str, tuple[list[str], Any]]:
    """(``key=value``, what :func:`sil.scenario.parse_set` makes of it), checked to parse back to
    exactly ``value``. Numbers take a short cut (tests/test_sweep_plan.py checks it against
    the YAML round trip)."""
    text = _number_text(value)
    if text is not None and key.count(".") < 20 and "=" not in key:
        parts = key.split(".")
        if all(parts) and key.strip() == key:
            return f"{key}={text}", (parts, value)
    item = f"{key}={_flow(value)}"
    parts, back = parse_set(item)
    if back != value and not (isinstance(value, float) and isinstance(back, float) and math.isnan(value) and math.isnan(back)):
        raise SweepError(key, f"value {value!r} does not survive as a scenario override")
    return item, (parts, back)


def set_string(key: str, value: Any) -> str:
    """``key=value`` for :func:`sil.scenario.parse_set`, with the value as one YAML flow node that
    parses back to exactly ``value`` (floats by repr)."""
    return _set_item(key, value)[0]


# ---- plan ----------------------------------------------------------------------------------

MAX_RUNS = 1_000_000
"""Most runs one sweep may plan (variants x grid points x samples); more is refused at once."""


@dataclass(frozen=True)
class RunPlan:
    index: int  # position in the run table
    point: int  # grid_point * samples + sample (variant-independent)
    grid_point: int
    sample: int
    variant: str | None
    axes: dict[str, Any]  # axis key -> value (grid, zip, random)
    sets: tuple[str, ...]  # the overrides handed to sil.scenario.resolve, in order
    run_id: str
    seed: int = 0  # the run's sim.seed


class RunTable(Sequence[RunPlan]):
    """The runs of a plan in run order, each rebuilt when asked for from the sweep (its draws,
    grid point and overrides are functions of its index); only the run ids (16 bytes each) and
    seeds (8 bytes) are held, so the table's memory does not grow with anything else per run."""

    def __init__(self, spec: SweepSpec, variants: Sequence[str | None], ids: np.ndarray, seeds: np.ndarray,
                 layout: "_Layout | None" = None) -> None:
        self.spec, self.variants = spec, list(variants)
        self._ids, self._seeds = ids, seeds
        self._lay = layout or _Layout(spec)

    def __len__(self) -> int:
        return len(self._ids)

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        v, rest = divmod(int(i), self._lay.n_points * self.spec.samples)
        g, smp = divmod(rest, self.spec.samples)
        items, axes = self._lay.items(g, smp, seed=int(self._seeds[i]))
        return RunPlan(index=int(i), point=rest, grid_point=g, sample=smp, variant=self.variants[v], axes=axes,
                       sets=tuple(it for _, it, _ in items), run_id=self._ids[i].decode("ascii"),
                       seed=int(self._seeds[i]))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def run_ids(self) -> list[str]:
        """Every run's id, in run order (without rebuilding the runs)."""
        return [x.decode("ascii") for x in self._ids]


@dataclass(frozen=True)
class Plan:
    spec: SweepSpec
    scenario_path: str
    raw: dict[str, Any] = field(repr=False)
    runs: Sequence[RunPlan]
    version: str
    name: str

    def scenario(self, run: RunPlan) -> Scenario:
        """A run's scenario, resolved in full as its worker resolves it."""
        return resolve(self.raw, run.variant, run.sets, source=self.scenario_path)

    def table(self) -> str:
        """The run table (``--dry-run``), one line per run."""
        axes = self.spec.axes
        head = ["run", "id", "variant", "seed"] + axes
        rows = [head]
        for r in self.runs:
            rows.append([str(r.index), r.run_id, r.variant or "-", str(r.seed)] + [_fmt(r.axes[k]) for k in axes])
        w = [max(len(row[i]) for row in rows) for i in range(len(head))]
        return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(row)).rstrip() for row in rows) + "\n"


def _fmt(v: Any) -> str:
    return format(v, ".6g") if isinstance(v, float) else str(v)


def _factors(spec: SweepSpec) -> list[list[dict[str, tuple[str, Any]]]]:
    """The grid's factors in order (grid keys, then each zip group); each level maps key ->
    (sweep key path naming its source, value)."""
    factors: list[list[dict[str, tuple[str, Any]]]] = []
    for k, vals in spec.grid.items():
        factors.append([{k: (f"grid.{k}[{i}]", v)} for i, v in enumerate(vals)])
    for gi, g in enumerate(spec.zip):
        n = len(next(iter(g.values())))
        factors.append([{k: (f"zip[{gi}].{k}[{i}]", g[k][i]) for k in g} for i in range(n)])
    return factors


class _Layout:
    """Grid point ``g`` and sample ``s`` of a sweep -> the run's overrides and axis values (the
    last grid factor varying fastest), without listing the grid."""

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        self.factors = _factors(spec)
        self.n_points = math.prod(len(f) for f in self.factors)
        self.names_seed = "sim.seed" in spec.axes or "sim.seed" in spec.set
        self.fixed = [("set." + k, *_set_item(k, v)) for k, v in spec.set.items()]
        self._by_key: dict[str, list[Any]] = {k: [] for k in spec.random}
        self._drawn: set[int] = set()

    def point(self, g: int) -> dict[str, tuple[str, Any]]:
        out: dict[str, tuple[str, Any]] = {}
        for f in reversed(self.factors):
            g, j = divmod(g, len(f))
            out = {**f[j], **out}
        return {k: out[k] for f in self.factors for k in f[0]}  # in factor order

    def draws(self, s: int) -> dict[str, Any]:
        """Sample ``s``'s draws, computed once (kept per key as one value per sample)."""
        if s not in self._drawn:
            for j in range(len(self._drawn), s + 1):
                for k, v in draw(self.spec, j).items():
                    self._by_key[k].append(v)
                self._drawn.add(j)
        return {k: vals[s] for k, vals in self._by_key.items()}

    def items(self, g: int, s: int, seed: int | None = None) -> tuple[list[tuple[str, str, Any]], dict[str, Any]]:
        """([(sweep key, "key=value", (parts, value))], axes) of grid point g, sample s (``seed``:
        the run's sim.seed if known, else drawn)."""
        p = g * self.spec.samples + s
        gp, dr = self.point(g), self.draws(s)
        one = _set_item
        items: list[tuple[str, str, Any]] = []
        if not self.names_seed:
            items.append(("seed", *one("sim.seed", run_seed(self.spec.seed, p) if seed is None else seed)))
        items += self.fixed
        items += [(src, *one(k, v)) for k, (src, v) in gp.items()]
        items += [(f"random.{k}", *one(k, v)) for k, v in dr.items()]
        return items, {k: v for k, (_, v) in gp.items()} | dict(dr)


def count_runs(spec: SweepSpec, n_variants: int) -> int:
    """Variants x grid points x samples, refused with one line beyond :data:`MAX_RUNS` (before
    anything is listed or drawn)."""
    points = math.prod(len(f) for f in spec.grid.values()) * math.prod(len(next(iter(g.values()))) for g in spec.zip)
    total = n_variants * points * spec.samples
    if total > MAX_RUNS:
        key = "samples" if spec.samples > MAX_RUNS else "grid" if points > MAX_RUNS else "runs"
        raise SweepError(key, f"{n_variants} variant(s) x {points} grid point(s) x {spec.samples} sample(s) = {total} runs; "
                              f"at most {MAX_RUNS} runs per sweep (split the campaign)")
    return total


def plan(spec: SweepSpec, scenario_path: str) -> Plan:
    """Validate every run of the sweep (nothing runs). Raises :class:`SweepError`.

    The first run of each variant is resolved in full (:func:`sil.scenario.resolve`: schema,
    rover set, trajectory, plant, tracking law). The others differ from it only in the values
    of the sweep's varying keys (the seed, grid, zip and random keys); if every one of those is
    a :func:`sil.scenario.light_key` (it reaches neither the rover set, nor the trajectory, nor
    the tracking law), each run is checked by :func:`sil.scenario.resolve_like` (schema, plant
    checks, preflight of the plant) with the same one-line errors; otherwise in full. The
    trajectory itself is built where the run runs (the worker), never here.
    """
    try:
        raw = load_raw(scenario_path)
    except ScenarioError as e:
        raise SweepError("scenario", str(e)) from None
    known = variant_names(raw)
    if spec.variants is None:
        variants: list[str | None] = list(known) or [None]
    else:
        if not spec.variants:
            raise SweepError("variants", "needs at least one variant (or leave it out: all of the scenario's)")
        for i, v in enumerate(spec.variants):
            if v not in known:
                raise SweepError(f"variants[{i}]", f"unknown variant {v!r} (the scenario has: {', '.join(known) or 'none'})")
        variants = list(spec.variants)
    total = count_runs(spec, len(variants))
    version = project_version()
    lay = _Layout(spec)
    varying = list(spec.axes) + ([] if lay.names_seed else ["sim.seed"])
    fixed_keys = list(spec.set)
    light = all(light_key(k) for k in varying) and not any(
        a == b or a.startswith(b + ".") or b.startswith(a + ".") for a in varying for b in fixed_keys)
    ids = np.zeros(total, dtype="S16")
    seeds = np.zeros(total, dtype=np.int64)
    seen: dict[bytes, int] = {}
    idx = 0
    for variant in variants:
        first: Scenario | None = None
        for g in range(lay.n_points):
            for s in range(spec.samples):
                items, _ = lay.items(g, s)
                try:
                    if first is None or not light:
                        sc = resolve(raw, variant, [it for _, it, _ in items], source=scenario_path)
                        first = first or sc
                    else:
                        sc = resolve_like(first, raw, [pv for src, _, pv in items if src != "set" and
                                                       not src.startswith("set.")])
                except ScenarioError as e:
                    raise SweepError(_source_of(e.path, [(src, it) for src, it, _ in items]),
                                     f"run {idx} ({variant or 'base'}): {e}") from None
                rid = run_id(sc, version).encode("ascii")
                if rid in seen:
                    raise SweepError("runs", f"runs {seen[rid]} and {idx} resolve to the same scenario (id "
                                             f"{rid.decode()}); make the draws differ or drop the duplicate")
                seen[rid] = idx
                ids[idx], seeds[idx] = rid, sc.spec.sim.seed
                idx += 1
    del seen
    return Plan(spec=spec, scenario_path=scenario_path, raw=raw, runs=RunTable(spec, variants, ids, seeds, lay),
                version=version, name=spec.name or os.path.splitext(os.path.basename(scenario_path))[0])


def _source_of(path: str, items: Sequence[tuple[str, str]]) -> str:
    """The sweep key whose override the scenario error is about (the longest matching key path)."""
    head = path.replace("[", ".").replace("]", "")
    best, blen = "runs", -1
    for src, item in items:
        key = item.partition("=")[0]
        if (head == key or head.startswith(key + ".") or key.startswith(head + ".")) and len(key) > blen:
            best, blen = src, len(key)
    return best
