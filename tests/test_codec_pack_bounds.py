"""The generated encode leaves out a raw range check only where the range check before it already
bounds the raw value within the signal's bits (that check could never fail); elsewhere it stays."""

from __future__ import annotations

import math

import pytest

from can_dbc.layout import SignalLayout, _known_raw, _pack_lines


def _row(kind: str, mask: int = 255, sign_bit: int = 0, scale: float = 1, offset: float = 0) -> SignalLayout:
    to_raw = round if kind == "identity" else (lambda x: round(x))  # a conversion that is not round itself
    return SignalLayout("S", 0, mask, sign_bit, scale, offset, to_raw, kind)


def test_the_raw_range_of_a_checked_identity_signal_is_its_rounded_limits():
    assert _known_raw(_row("identity"), -0.4, 3.6) == (0, 4)


def test_the_raw_range_of_a_checked_linear_signal_follows_its_positive_scale_and_offset():
    assert _known_raw(_row("linear", scale=0.5, offset=-1.0), -1.0, 4.0) == (0, 10)
    assert _known_raw(_row("linear", scale=0.0001), -3.2768, 3.2767) == (-32768, 32767)


@pytest.mark.parametrize(
    "row,lo,hi",
    [
        (_row("linear", scale=-0.5), 0.0, 1.0),  # a negative scale: not worked out here
        (_row("integer"), 0.0, 1.0),  # cantools' own conversion: not known here
        (_row("identity"), -math.inf, 1.0),
        (_row("identity"), 0.0, math.nan),
    ],
)
def test_no_raw_range_is_known_for_other_conversions_or_unbounded_limits(row, lo, hi):
    assert _known_raw(row, lo, hi) is None


def _checks(known) -> int:
    return sum("does not fit" in line for line in _pack_lines((_row("identity", mask=15),), {}, None, known))


def test_a_raw_check_is_left_out_only_when_the_known_range_lies_within_the_bits():
    assert _checks(None) == 1
    assert _checks({}) == 1
    assert _checks({"S": (0, 15)}) == 0
    assert _checks({"S": (3, 3)}) == 0
    assert _checks({"S": (0, 16)}) == 1  # one past the 4 bits: kept
    assert _checks({"S": (-1, 15)}) == 1  # an unsigned signal below 0: kept
    assert _checks({"Other": (0, 15)}) == 1
