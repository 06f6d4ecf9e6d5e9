"""Parameter sets: the built-ins equal the thesis tables, YAML round trip, range errors."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.params import BUILTIN_NAMES, ParameterError, RoverParams, builtin, load_yaml, save_yaml

# Table 4.1
TABLE_4_1 = {
    "geometry": {"L": 1.0, "L0": 0.5, "c": 0.5, "Rw": 0.3, "l": 1.0, "xcm": 0.25, "ycm": 0.0},
    "inertia": {"mr": 600.0, "mw": 40.0, "Jr": 450.0, "Jwy": 1.3, "Jwz": 1.0, "gu": 1.636},
    "uncertainty": {"ml": 250.0, "xl_amp": -0.5, "yl_amp": 0.3, "Izl0": 75.0, "Izl_amp": 20.0, "mu0": 0.1,
                    "mu_amp": 0.025, "Ru": 0.3, "rear_lateral_N": 140.0},
    "control": {"Kv": (1.0, 1.0), "Ke": (1.0, 1.0), "tf": 10.0, "eps1": 0.31, "eps2": 1.0, "kappa": 0.55,
                "beta0": 1e-4},
}
# Table 5.1 / 5.2 (lines ~5405-5440, 5600-5640); friction (5.78)
TABLE_5_2 = {
    "geometry": {"L": 1.0, "L0": 0.5, "c": 0.55, "Rw": 0.2, "l": 1.0, "xcm": 0.05, "ycm": 0.0},
    "inertia": {"mr": 600.0, "mw": 40.0, "Jr": 450.0, "Jwy": 1.0, "Jwz": 1.0, "gu": 1.632},
    "suspension": {"kf": 30000.0, "kc": 45000.0, "kr": 60000.0},
    "control": {"Kp": 48.0, "KI": 64.0, "Kd": 12.0, "upsilon": 2.0},
}
# Table 5.3 (lines ~6150-6185); friction (5.79)
TABLE_5_3 = {**TABLE_5_2, "geometry": {**TABLE_5_2["geometry"], "xcm": -0.0667},
             "control": {**TABLE_5_2["control"], "upsilon": 1.0}}


def _check(p: RoverParams, table: dict) -> None:
    for group, vals in table.items():
        for k, v in vals.items():
            assert getattr(getattr(p, group), k) == pytest.approx(v, abs=0), f"{group}.{k}"


def test_builtin_sets_equal_the_tables():
    _check(builtin("thesis-ch4"), TABLE_4_1)
    _check(builtin("thesis-ch5"), TABLE_5_2)
    _check(builtin("thesis-ch5-case2"), TABLE_5_3)
    # Table 4.1 rates: ẋl = 0.16 sin(t/3) (printed, truncated 0.5/3), ẏl = 0.1 cos(t/3), İzl = 10 sin(t/2), ṁu = 0.125 sin 5t
    u = builtin("thesis-ch4").uncertainty
    assert abs(u.xl_amp) * u.w_payload == pytest.approx(0.1667, abs=1e-3)
    assert u.yl_amp * u.w_payload == pytest.approx(0.1, abs=1e-12)
    assert u.Izl_amp * u.w_Izl == pytest.approx(10.0)
    assert u.mu_amp * u.w_mu == pytest.approx(0.125)
    f578 = np.diag([1.2, 1.2] + [0.6] * 6)
    f579 = np.diag([3.6, 3.6] + [0.9] * 6)
    np.testing.assert_array_equal(builtin("thesis-ch5").friction.f_matrix(), f578)
    np.testing.assert_array_equal(builtin("thesis-ch5-case2").friction.f_matrix(), f579)


def test_case2_puts_the_total_centre_of_mass_at_the_origin():
    """§5.7: xcm = −0.0667 puts the total CoM at the body origin: mr xcm + 2 mw (L − L0) ≈ 0."""
    p = builtin("thesis-ch5-case2")
    g, m = p.geometry, p.inertia
    assert m.mr * g.xcm + 2 * m.mw * (g.L - g.L0) == pytest.approx(0.0, abs=0.03)


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_yaml_round_trip(name, tmp_path):
    p = builtin(name)
    path = tmp_path / "p.yaml"
    save_yaml(p, str(path))
    assert load_yaml(str(path)) == p
    path2 = tmp_path / "o.yaml"
    path2.write_text(f"set: {name}\ngeometry: {{l: 1.5}}\n")
    q = load_yaml(str(path2))
    assert q.geometry.l == 1.5 and q.geometry.L == p.geometry.L


@pytest.mark.parametrize("override,field", [
    ({"geometry": {"Rw": -0.1}}, "geometry.Rw"),
    ({"geometry": {"xcm": 5.0}}, "geometry.xcm"),
    ({"inertia": {"mr": 0.0}}, "inertia.mr"),
    ({"control": {"eps1": 1.5}}, "control.eps1"),
    ({"friction": {"mu_long": [0.6] * 5}}, "friction.mu_long"),
    ({"uncertainty": {"mu0": 0.01}}, "uncertainty.mu0"),
    ({"geometry": {"Lx": 1.0}}, "geometry.Lx"),
    ({"geometry": {"L": "one"}}, "geometry.L"),
])
def test_range_errors_name_the_field(override, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        builtin("thesis-ch4").with_overrides(override)


def test_unknown_builtin_is_named():
    with pytest.raises(ParameterError, match="nope"):
        builtin("nope")
