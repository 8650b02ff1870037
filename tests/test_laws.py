"""Control laws of firmware_py.laws: table-driven, against hand-computed values."""

from __future__ import annotations

import math

import pytest

from firmware_py.laws import I_MAX_A, LAW_NAMES, LawGains, law_function, limit_current, make_law

G = LawGains()  # kd = 3, m = 2, alpha = 0.7, c_sky 2500, c_min 1000, c_max 4600
EPS2 = 1e-6  # the Karnopp regularisation, (1 mm/s)^2


def karnopp_ref(vs: float, vu: float) -> float:
    vrel = vs - vu
    if vs * vrel <= 0:
        return 0.0
    c = 2500.0 * vs * vrel / (vrel * vrel + EPS2)
    return 0.5 * (c - 1000.0) / 3600.0


# (law, v_body, v_wheel, expected raw demand)
CASES = [
    # Eq. 5: i = kd*|vs|^m when vs*(vs - vu) > 0, the four sign quadrants and the boundaries
    ("skyhook", 0.2, 0.0, 3 * 0.04),  # body up, moving away from wheel: on
    ("skyhook", 0.2, 0.3, 0.0),  # body up, wheel faster up: off
    ("skyhook", -0.2, 0.0, 3 * 0.04),  # body down, moving away: on
    ("skyhook", -0.2, -0.3, 0.0),  # body down, wheel faster down: off
    ("skyhook", 0.0, 0.4, 0.0),  # vs = 0: product 0, off
    ("skyhook", 0.25, 0.25, 0.0),  # v_rel = 0: off
    ("skyhook", 0.5, 0.1, 3 * 0.25),  # 0.75 A raw: clamped below
    ("onoff", 0.1, 0.0, I_MAX_A),
    ("onoff", 0.1, 0.2, 0.0),
    ("onoff", -0.1, 0.1, I_MAX_A),
    ("karnopp", 0.2, 0.0, karnopp_ref(0.2, 0.0)),
    ("karnopp", 0.2, 0.1, karnopp_ref(0.2, 0.1)),  # above i_max: clamped
    ("karnopp", 0.05, -0.2, karnopp_ref(0.05, -0.2)),  # c_wanted < c_min: negative, clamped to 0
    ("karnopp", 0.2, 0.3, 0.0),
    ("groundhook", 0.0, 0.2, 3 * 0.04),  # -vu*(vs - vu) = 0.04 > 0
    ("groundhook", 0.5, 0.2, 0.0),
    ("groundhook", 0.0, -0.2, 3 * 0.04),
    ("hybrid", 0.2, 0.0, 0.7 * 0.12 + 0.3 * 0.0),
    ("hybrid", 0.0, 0.2, 0.7 * 0.0 + 0.3 * 0.12),
    ("constant", 1.0, -1.0, 0.0),
]


@pytest.mark.parametrize("name,vs,vu,expected", CASES)
def test_raw_law_values(name, vs, vu, expected):
    assert law_function(name)(vs, vu, G) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("name,vs,vu,expected", CASES)
def test_made_law_is_clamped(name, vs, vu, expected):
    assert make_law(name, G)(vs, vu) == pytest.approx(min(max(expected, 0.0), I_MAX_A), abs=1e-12)


def test_karnopp_reference_covers_both_clamps():
    assert karnopp_ref(0.2, 0.1) > I_MAX_A and karnopp_ref(0.05, -0.2) < 0.0


@pytest.mark.parametrize(
    "x,expected", [(-1.0, 0.0), (0.0, 0.0), (0.3, 0.3), (0.5, 0.5), (0.7, 0.5), (1e6, 0.5)]
)
def test_limit_current(x, expected):
    assert limit_current(x) == expected


def test_limit_current_huge_demand():
    assert limit_current(1e300) == 0.5
    assert limit_current(1e17) == 0.5 and limit_current(-1e300) == 0.0


def test_limit_current_keeps_nan_for_the_output_stage():
    assert math.isnan(limit_current(float("nan")))


def test_gains_are_used():
    g = LawGains(kd=2.0, m=1.0, constant_a=0.3, i_on_a=0.4, i_off_a=0.1)
    assert law_function("skyhook")(0.1, 0.0, g) == pytest.approx(0.2)
    assert law_function("constant")(0.1, 0.0, g) == pytest.approx(0.3)
    assert law_function("onoff")(0.1, 0.0, g) == pytest.approx(0.4)
    assert law_function("onoff")(0.1, 0.2, g) == pytest.approx(0.1)


def test_unknown_law_and_gain():
    with pytest.raises(ValueError, match="unknown control law"):
        make_law("bogus")
    with pytest.raises(ValueError, match="unknown gain"):
        LawGains().replace(kdd=1.0)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_arrays_match_floats(name):
    np = pytest.importorskip("numpy")
    vs = np.linspace(-0.6, 0.6, 13)
    vu = np.linspace(0.5, -0.7, 13)
    law = make_law(name, G)
    got = law(vs, vu)
    ref = [law(float(a), float(b)) for a, b in zip(vs, vu)]
    assert np.allclose(got, ref, rtol=0, atol=1e-15)
