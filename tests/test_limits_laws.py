"""The control laws on both sides of their switching condition, and their error messages.

Each law is on when its product (v_s*(v_s - v_u) for the skyhook family, -v_u*(v_s - v_u) for the
groundhook) is strictly positive. These tests sit exactly on the boundary (product 0 with the
velocities themselves not 0), one step either side of it, and check the gains and messages.
"""

from __future__ import annotations

import math

import pytest

from firmware_py.laws import I_MAX_A, LAW_NAMES, LawGains, law_function, make_law

G = LawGains(i_on_a=0.4, i_off_a=0.1)  # i_off != 0, so that off is visible in the on-off law
EPS = 1e-6


@pytest.mark.parametrize("v", [0.2, -0.2])
def test_onoff_is_off_when_the_relative_velocity_is_zero_and_on_just_beside_it(v):
    law = law_function("onoff")
    assert law(v, v, G) == pytest.approx(G.i_off_a)  # product exactly 0: off
    assert law(v, v - math.copysign(EPS, v), G) == pytest.approx(G.i_on_a)  # moving apart: on
    assert law(v, v + math.copysign(EPS, v), G) == pytest.approx(G.i_off_a)  # closing: off


def test_onoff_is_off_when_the_body_is_still():
    assert law_function("onoff")(0.0, 0.3, G) == pytest.approx(G.i_off_a)
    assert law_function("onoff")(0.0, -0.3, G) == pytest.approx(G.i_off_a)


@pytest.mark.parametrize("v", [0.2, -0.2])
def test_karnopp_is_zero_when_the_relative_velocity_is_zero(v):
    law = law_function("karnopp")
    assert law(v, v, G) == 0.0
    # just off the boundary, the continuous law is on (and far above the clamp)
    assert law(v, v - math.copysign(1e-3, v), G) > I_MAX_A
    assert law(v, v + math.copysign(1e-3, v), G) == 0.0


def test_karnopp_is_zero_when_the_body_is_still():
    assert law_function("karnopp")(0.0, 0.2, G) == 0.0


@pytest.mark.parametrize("v", [0.2, -0.2])
def test_groundhook_is_off_when_the_relative_velocity_is_zero(v):
    law = law_function("groundhook")
    assert law(v, v, G) == 0.0  # -v_u*(v_s - v_u) = 0
    # the wheel moving away from the body (damper force opposes v_u): on
    assert law(v + math.copysign(0.1, v), v, G) == 0.0
    assert law(v - math.copysign(0.1, v), v, G) == pytest.approx(G.kd_ground * v * v)


def test_groundhook_is_off_when_the_wheel_is_still():
    assert law_function("groundhook")(0.3, 0.0, G) == 0.0


def test_skyhook_is_off_on_its_boundary_and_on_beside_it():
    law = law_function("skyhook")
    assert law(0.2, 0.2, G) == 0.0
    assert law(0.2, 0.2 - EPS, G) == pytest.approx(G.kd * 0.04)
    assert law(0.2, 0.2 + EPS, G) == 0.0


@pytest.mark.parametrize("v", [-2.0, -0.3, 0.0, 0.3, 2.0])
def test_the_constant_law_ignores_the_motion(v):
    assert law_function("constant")(v, -v, LawGains(constant_a=0.3)) == 0.3
    assert law_function("constant")(v, -v, LawGains(constant_a=0.0)) == 0.0


# --- make_law: gains, defaults and the clamp ---------------------------------------------------


def test_make_law_uses_the_given_gains():
    law = make_law("skyhook", LawGains(kd=1.0, m=1.0))
    assert law(0.2, 0.0) == pytest.approx(0.2)
    assert law.gains == LawGains(kd=1.0, m=1.0)
    assert law.law_name == "skyhook"


def test_make_law_without_gains_uses_the_defaults():
    law = make_law("skyhook")
    assert law.gains == LawGains()
    assert law(0.2, 0.0) == pytest.approx(LawGains().kd * 0.2 ** LawGains().m)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_every_made_law_is_named_and_clamped(name):
    law = make_law(name, LawGains(kd=100.0, kd_ground=100.0, constant_a=9.0, i_on_a=9.0))
    assert law.law_name == name
    for vs, vu in ((1.0, -1.0), (-1.0, 1.0), (1.0, 0.5), (0.0, 1.0)):
        assert 0.0 <= law(vs, vu) <= I_MAX_A


# --- messages name the problem -----------------------------------------------------------------


def test_an_unknown_law_is_named_with_the_choices():
    choices = ", ".join(LAW_NAMES)
    for f in (make_law, law_function):
        with pytest.raises(ValueError) as e:
            f("bogus")
        assert str(e.value) == f"unknown control law 'bogus'; choose one of {choices}"


def test_unknown_gains_are_named_in_order():
    with pytest.raises(ValueError) as e:
        LawGains().replace(zeta=1.0, alpha2=2.0, kd=1.0)
    assert str(e.value) == "unknown gain(s): alpha2, zeta"


def test_replace_changes_only_the_named_gains():
    g = LawGains().replace(kd=5.0, alpha=0.2)
    assert (g.kd, g.alpha) == (5.0, 0.2)
    assert g.replace() == g and LawGains().replace() == LawGains()
    assert {f: getattr(g, f) for f in ("m", "c_sky_nspm", "constant_a")} == {
        f: getattr(LawGains(), f) for f in ("m", "c_sky_nspm", "constant_a")
    }
