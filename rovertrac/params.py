"""Parameter sets of the six-wheel lunar rover.

All values are SI. Every field carries its unit and source in a comment. The built-in
sets reproduce the thesis tables:

* ``thesis-ch4``  : Table 4.1 (Ch. 4 tracking study; no suspension in the thesis, the
  Table 5.1 springs are used so that a twin can be built from it).
* ``thesis-ch5``  : Table 5.2 (Ch. 5 case 1) with the friction matrix (5.78).
* ``thesis-ch5-case2`` : Table 5.3 (Ch. 5 case 2) with the friction matrix (5.79).

Frames follow REP-103 (x forward, y left/port, z up). The body frame origin is the middle
of the centre axle at axle height (thesis §3.4).

Wheel names are FL FR CL CR RL RR (port = left); see :mod:`rovertrac.wheels`.

YAML io (:func:`load_yaml`, :func:`save_yaml`) imports PyYAML lazily; everything else is
pure Python + numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any, Mapping

import numpy as np

from rovertrac.wheels import WHEELS

__all__ = [
    "Geometry",
    "Inertia",
    "Suspension",
    "Friction",
    "ControlGains",
    "Uncertainty",
    "RoverParams",
    "ParameterError",
    "builtin",
    "BUILTIN_NAMES",
    "load_yaml",
    "save_yaml",
]



class ParameterError(ValueError):
    """A parameter is out of range or unknown. The message names the field."""


def _check(cond: bool, name: str, why: str) -> None:
    if not cond:
        raise ParameterError(f"{name}: {why}")


def _positive(obj: Any, *names: str, prefix: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(math.isfinite(v) and v > 0, f"{prefix}.{n}", f"must be a finite number > 0, got {v!r}")


def _finite(obj: Any, *names: str, prefix: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(math.isfinite(v), f"{prefix}.{n}", f"must be finite, got {v!r}")


def _tuple6(obj: Any, name: str, prefix: str, lo: float = 0.0, hi: float = 10.0) -> None:
    v = getattr(obj, name)
    _check(len(v) == 6, f"{prefix}.{name}", f"needs 6 values (FL FR CL CR RL RR), got {len(v)}")
    for w, x in zip(WHEELS, v):
        _check(math.isfinite(x) and lo <= x <= hi, f"{prefix}.{name}[{w}]", f"must be in [{lo}, {hi}], got {x!r}")


@dataclass(frozen=True)
class Geometry:
    """Kinematic dimensions (thesis Fig. 3.1)."""

    L: float = 1.0  # [m] body origin to front axle (Table 4.1/5.1)
    L0: float = 0.5  # [m] body origin to rear axle (Table 4.1/5.1)
    c: float = 0.55  # [m] half track: lateral distance origin to wheel centre plane (Table 5.1)
    Rw: float = 0.2  # [m] wheel radius (Table 5.1)
    l: float = 1.0  # [m] look-ahead distance ahead of the port front wheel (Table 5.1)
    xcm: float = 0.05  # [m] main-body CoM x in body frame (Table 5.2)
    ycm: float = 0.0  # [m] main-body CoM y in body frame (Table 5.2)
    zcm: float = 0.0  # [m] main-body CoM height above the axle plane; 0 is the thesis' implicit
    #                   assumption of the normal-force model (§5.4); twin only
    wheel_width: float = 0.15  # [m] tyre width; not in the thesis (modelling choice, twin only)

    def __post_init__(self) -> None:
        _positive(self, "L", "L0", "c", "Rw", "l", "wheel_width", prefix="geometry")
        _finite(self, "xcm", "ycm", "zcm", prefix="geometry")
        _check(-self.L0 < self.xcm < self.L, "geometry.xcm", "must lie between the rear and front axles")
        _check(abs(self.ycm) < self.c, "geometry.ycm", "must lie between the wheels")

    def wheel_xy(self) -> np.ndarray:
        """(6, 2) wheel-centre positions in the body frame, order FL FR CL CR RL RR [m]."""
        L, L0, c = self.L, self.L0, self.c
        return np.array([[L, c], [L, -c], [0.0, c], [0.0, -c], [-L0, c], [-L0, -c]])


@dataclass(frozen=True)
class Inertia:
    """Masses and inertias (Table 4.1/5.1; kg m^2 for J, see thesis-errata item 5)."""

    mr: float = 600.0  # [kg] main body mass (Table 5.1)
    mw: float = 40.0  # [kg] mass of one wheel (Table 5.1)
    Jr: float = 450.0  # [kg m^2] main body yaw inertia about its CoM (Table 5.1)
    Jwy: float = 1.0  # [kg m^2] wheel spin inertia (Table 5.1)
    Jwz: float = 1.0  # [kg m^2] wheel inertia about the vertical axis (Table 5.1)
    gu: float = 1.632  # [m/s^2] lunar gravity (Table 5.1)

    def __post_init__(self) -> None:
        _positive(self, "mr", "mw", "Jr", "Jwy", "Jwz", "gu", prefix="inertia")

    @property
    def m_total(self) -> float:
        """[kg] total mass, body + six wheels."""
        return self.mr + 6.0 * self.mw

    @property
    def ww(self) -> float:
        """[N] weight of one wheel (Assumption 5.7)."""
        return self.mw * self.gu


@dataclass(frozen=True)
class Suspension:
    """Vertical suspension springs per axle (Table 5.1; kr is N/m, thesis-errata item 5).

    Dampers: the thesis' validation model (§5.5) used 10000 / 15000 /
    20000 N s/m for the front / centre / rear wheels, "high damping ratios for satisfaction of
    the quasi-static assumption"; the planar controller model itself has no suspension.
    """

    kf: float = 30000.0  # [N/m] front spring stiffness per wheel (Table 5.1)
    kc: float = 45000.0  # [N/m] centre spring stiffness per wheel (Table 5.1)
    kr: float = 60000.0  # [N/m] rear spring stiffness per wheel (Table 5.1, unit typo m/s)
    cf: float = 10000.0  # [N s/m] front damper per wheel (§5.5)
    cc: float = 15000.0  # [N s/m] centre damper per wheel (§5.5)
    cr: float = 20000.0  # [N s/m] rear damper per wheel (§5.5)

    def __post_init__(self) -> None:
        _positive(self, "kf", "kc", "kr", prefix="suspension")
        for n in ("cf", "cc", "cr"):
            v = getattr(self, n)
            _check(math.isfinite(v) and v >= 0, f"suspension.{n}", f"must be a finite number >= 0, got {v!r}")

    def stiffness6(self) -> np.ndarray:
        """[N/m] stiffness per wheel, order FL FR CL CR RL RR."""
        return np.array([self.kf, self.kf, self.kc, self.kc, self.kr, self.kr])

    def damping6(self) -> np.ndarray:
        """[N s/m] damper per wheel, order FL FR CL CR RL RR."""
        return np.array([self.cf, self.cf, self.cc, self.cc, self.cr, self.cr])


@dataclass(frozen=True)
class Friction:
    """Static friction coefficients per wheel, in the wheel's own axes.

    The thesis matrix f (5.78) is diag(mu_lat front, mu_lat centre, 6 x mu_long). The rear
    wheels skid-steer (no lateral constraint, §3.4), so their lateral coefficient is 0 by
    default; the starboard front and centre carry the same coefficients as the port ones.
    """

    mu_long: tuple[float, ...] = (0.6,) * 6  # [-] longitudinal, FL..RR ((5.78) diagonal 3-8)
    mu_lat: tuple[float, ...] = (1.2, 1.2, 1.2, 1.2, 0.0, 0.0)  # [-] lateral, FL..RR ((5.78) 1-2)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu_long", tuple(float(x) for x in self.mu_long))
        object.__setattr__(self, "mu_lat", tuple(float(x) for x in self.mu_lat))
        _tuple6(self, "mu_long", "friction")
        _tuple6(self, "mu_lat", "friction")
        for w, x in zip(WHEELS, self.mu_long):
            _check(x > 0, f"friction.mu_long[{w}]", "must be > 0")

    def f_matrix(self) -> np.ndarray:
        """The thesis' 8x8 friction matrix f ((5.78)): [front lat, centre lat, FL FR CL CR RL RR long]."""
        return np.diag([self.mu_lat[0], self.mu_lat[2], *self.mu_long])


@dataclass(frozen=True)
class ControlGains:
    """Controller and traction-optimisation parameters (Table 4.1 and Table 5.2)."""

    Kv: tuple[float, float] = (1.0, 1.0)  # [-] LQR weight on v, diagonal (Table 4.1)
    Ke: tuple[float, float] = (1.0, 1.0)  # [-] LQR weight on the error, diagonal (Table 4.1)
    tf: float = 10.0  # [s] convergence time of the optimal manifold (Table 4.1)
    eps1: float = 0.31  # [-] uncertainty bound epsilon_1 (Table 4.1, (4.27))
    eps2: float = 1.0  # [-] uncertainty bound epsilon_2 (Table 4.1, (4.27))
    kappa: float = 0.55  # [-] boundary-layer width (4.39) (Table 4.1)
    beta0: float = 1e-4  # [m/s^2] switching gain floor beta_0 (Table 4.1, (4.29))
    Kp: float = 48.0  # [1/s^2] PID proportional gain (Table 5.1)
    KI: float = 64.0  # [1/s^3] PID integral gain (Table 5.1)
    Kd: float = 12.0  # [1/s] PID derivative gain (Table 5.1)
    upsilon: float = 2.0  # [-] weight of the lateral stage cost, upsilon in (5.46) (Table 5.2)
    Ko: float = 10.0  # [1/s] disturbance-observer gain (6.4): "Ko = 10 I2x2" (§6.3)

    def __post_init__(self) -> None:
        object.__setattr__(self, "Kv", tuple(float(x) for x in self.Kv))
        object.__setattr__(self, "Ke", tuple(float(x) for x in self.Ke))
        for n in ("Kv", "Ke"):
            v = getattr(self, n)
            _check(len(v) == 2 and all(math.isfinite(x) and x > 0 for x in v), f"control.{n}", "needs 2 values > 0")
        _positive(self, "tf", "kappa", "beta0", "Kp", "KI", "Kd", "upsilon", "Ko", prefix="control")
        for n in ("eps1", "eps2"):
            v = getattr(self, n)
            _check(math.isfinite(v) and v >= 0, f"control.{n}", "must be >= 0")
        _check(self.eps1 < 1.0, "control.eps1", "must be < 1 ((4.28) divides by 1 - eps1)")


@dataclass(frozen=True)
class Uncertainty:
    """Ch. 4 uncertainty model (4.41)-(4.45), Table 4.1 amplitudes.

    Moving payload: mass ``ml`` at (xl, yl) = (xl0 + ax cos(t/wx)..., ...) as tabulated:
    xl(t) = xl_amp cos(t/3) [printed -0.5 cos(t/3)], yl(t) = yl_amp sin(t/3); Izl(t) =
    Izl0 - Izl_amp cos(t/2). Unbalanced port-centre wheel: mass mu(t) = mu0 - mu_amp cos(5t)
    at radius Ru. Lateral friction force on each rear wheel: ``rear_lateral_N``.
    """

    ml: float = 250.0  # [kg] payload mass (Table 4.1)
    xl_amp: float = -0.5  # [m] payload x(t) = xl_amp cos(t/3) (Table 4.1)
    yl_amp: float = 0.3  # [m] payload y(t) = yl_amp sin(t/3) (Table 4.1)
    w_payload: float = 1.0 / 3.0  # [rad/s] payload angular rate (Table 4.1)
    Izl0: float = 75.0  # [kg m^2] payload inertia mean (Table 4.1)
    Izl_amp: float = 20.0  # [kg m^2] payload inertia amplitude, Izl = Izl0 - amp cos(t/2) (Table 4.1)
    w_Izl: float = 0.5  # [rad/s] (Table 4.1)
    mu0: float = 0.1  # [kg] unbalanced mass mean (Table 4.1)
    mu_amp: float = 0.025  # [kg] unbalanced mass amplitude, mu = mu0 - amp cos(5t) (Table 4.1)
    w_mu: float = 5.0  # [rad/s] (Table 4.1)
    Ru: float = 0.3  # [m] radius of the unbalanced mass (Table 4.1)
    rear_lateral_N: float = 140.0  # [N] lateral friction force on the rear wheels, varpi_r (Table 4.1)

    def __post_init__(self) -> None:
        _finite(self, *[f.name for f in fields(self)], prefix="uncertainty")
        _check(self.ml >= 0, "uncertainty.ml", "must be >= 0")
        _check(self.mu0 >= abs(self.mu_amp), "uncertainty.mu0", "must be >= |mu_amp| (mass stays >= 0)")
        _check(self.Izl0 >= abs(self.Izl_amp), "uncertainty.Izl0", "must be >= |Izl_amp|")


@dataclass(frozen=True)
class RoverParams:
    """A complete parameter set."""

    name: str = "thesis-ch5"
    geometry: Geometry = field(default_factory=Geometry)
    inertia: Inertia = field(default_factory=Inertia)
    suspension: Suspension = field(default_factory=Suspension)
    friction: Friction = field(default_factory=Friction)
    control: ControlGains = field(default_factory=ControlGains)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)

    # ---- dict / YAML -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of Python floats, tuples as lists (YAML friendly)."""

        def conv(x: Any) -> Any:
            if is_dataclass(x):
                return {f.name: conv(getattr(x, f.name)) for f in fields(x)}
            if isinstance(x, tuple):
                return [conv(v) for v in x]
            return x

        return conv(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: "RoverParams | None" = None) -> "RoverParams":
        """Build from a nested mapping; missing fields come from ``base`` (default: this class's defaults).

        Unknown keys raise :class:`ParameterError` naming the key.
        """
        base = base if base is not None else cls()
        return with_overrides(base, data)

    def with_overrides(self, data: Mapping[str, Any]) -> "RoverParams":
        return with_overrides(self, data)


def with_overrides(obj: Any, data: Mapping[str, Any], prefix: str = "") -> Any:
    """Return a copy of dataclass ``obj`` with the nested ``data`` applied; names the bad key."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{prefix or 'rover'}: expected a mapping, got {type(data).__name__}")
    names = {f.name: f for f in fields(obj)}
    changes: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if k not in names:
            raise ParameterError(f"{key}: unknown parameter (known: {', '.join(names)})")
        cur = getattr(obj, k)
        if is_dataclass(cur):
            changes[k] = with_overrides(cur, v, key)
        elif isinstance(cur, tuple):
            if not isinstance(v, (list, tuple)) or not all(_is_number(x) for x in v):
                raise ParameterError(f"{key}: expected a list of numbers")
            changes[k] = tuple(float(x) for x in v)
        elif isinstance(cur, str):
            if not isinstance(v, str):
                raise ParameterError(f"{key}: expected a string")
            changes[k] = v
        else:
            if not _is_number(v):
                raise ParameterError(f"{key}: expected a number, got {v!r}")
            changes[k] = float(v)
    return replace(obj, **changes)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# ---- built-in sets ------------------------------------------------------------------------

def _ch4() -> RoverParams:
    # Table 4.1: L 1, L0 0.5, c 0.5, Rw 0.3, l 1, xcm 0.25, ycm 0, mr 600, mw 40, Jr 450,
    # Jwy 1.3, Jwz 1, gu 1.636; Kv = Ke = I, tf 10, eps1 0.31, eps2 1, kappa 0.55, beta0 1e-4.
    return RoverParams(
        name="thesis-ch4",
        geometry=Geometry(L=1.0, L0=0.5, c=0.5, Rw=0.3, l=1.0, xcm=0.25, ycm=0.0),
        inertia=Inertia(mr=600.0, mw=40.0, Jr=450.0, Jwy=1.3, Jwz=1.0, gu=1.636),
        suspension=Suspension(),  # Table 5.1 springs (Ch. 4 has none)
        friction=Friction(),  # (5.78), used only by a twin run of the Ch. 4 case
        control=ControlGains(),
    )


def _ch5() -> RoverParams:
    # Table 5.2 with (5.78): xcm 0.05, upsilon 2.
    return RoverParams(name="thesis-ch5")


def _ch5_case2() -> RoverParams:
    # Table 5.3 with (5.79): xcm -0.0667 (total CoM at the body origin), upsilon 1,
    # mu_lat 3.6 (front, centre), mu_long 0.9.
    return RoverParams(
        name="thesis-ch5-case2",
        geometry=Geometry(xcm=-0.0667),
        friction=Friction(mu_long=(0.9,) * 6, mu_lat=(3.6, 3.6, 3.6, 3.6, 0.0, 0.0)),
        control=ControlGains(upsilon=1.0),
    )


_BUILTIN = {"thesis-ch4": _ch4, "thesis-ch5": _ch5, "thesis-ch5-case2": _ch5_case2}
BUILTIN_NAMES = tuple(_BUILTIN)


def builtin(name: str) -> RoverParams:
    """One of the thesis parameter sets by name (see :data:`BUILTIN_NAMES`)."""
    try:
        return _BUILTIN[name]()
    except KeyError:
        raise ParameterError(f"rover.set: unknown parameter set {name!r} (known: {', '.join(BUILTIN_NAMES)})") from None


def load_yaml(path: str) -> RoverParams:
    """Load a parameter file: ``{set: <builtin name>, ...overrides}`` or a full dict."""
    import yaml  # lazy: keeps the control library importable without file-format packages

    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: top level must be a mapping")
    data = dict(data)
    base = builtin(data.pop("set")) if "set" in data else RoverParams()
    return with_overrides(base, data)


def save_yaml(params: RoverParams, path: str) -> None:
    """Write the full parameter set as YAML (loadable by :func:`load_yaml`)."""
    import yaml

    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(params.to_dict(), fh, sort_keys=False)
