"""The time of a received frame: ``Ecu.handle`` converts the time it is given to microseconds once
for a batch of frames handed over at one time (the same object), and afresh for any other.

A frame must be judged at its own time whatever came before it: the same time object again,
another time, a time equal in value but another object, the first time again after another,
and a value that is not a time between two that are.
"""

from __future__ import annotations

import pytest

from firmware_py import Ecu, EcuConfig
from firmware_py.testing import SensorFeed


def last_valid_s(ecu: Ecu) -> list[float | None]:
    return [c.last_valid_time_s for c in ecu.corners]


def test_each_frame_keeps_the_time_it_was_handed_over_at():
    ecu, feed = Ecu(EcuConfig()), SensorFeed()
    t_a, t_b = 1.002, 2.004
    t_a_again = float("1.002")  # equal in value, another object
    assert t_a_again is not t_a
    ecu.handle(feed.velocity(0, 0.1, 0.0, t_a), t_a)
    ecu.handle(feed.velocity(1, 0.1, 0.0, t_a), t_a)  # the same object: one conversion
    ecu.handle(feed.velocity(2, 0.1, 0.0, t_b), t_b)
    ecu.handle(feed.velocity(3, 0.1, 0.0, t_a_again), t_a_again)
    assert last_valid_s(ecu) == pytest.approx([1.002, 1.002, 2.004, 1.002], abs=1e-9)
    ecu.handle(feed.velocity(2, 0.1, 0.0, t_a), t_a)  # the first time again after another
    assert last_valid_s(ecu)[2] == pytest.approx(1.002, abs=1e-9)


def test_the_first_frame_gets_its_time_not_the_empty_one_before_it():
    ecu, feed = Ecu(EcuConfig()), SensorFeed()
    ecu.handle(feed.velocity(0, 0.1, 0.0, 0.5), 0.5)
    assert last_valid_s(ecu)[0] == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("not_a_time", [None, float("nan"), float("inf"), "soon"])
def test_a_frame_without_a_usable_time_between_two_timed_ones_takes_none_of_theirs(not_a_time):
    ecu, feed = Ecu(EcuConfig()), SensorFeed()
    ecu.handle(feed.velocity(0, 0.1, 0.0, 0.5), 0.5)
    ecu.handle(feed.velocity(1, 0.1, 0.0, 0.5), not_a_time)
    assert ecu.counters.handler_errors == 0
    # a frame without a time takes the next cycle's time, not the one before it
    assert last_valid_s(ecu)[1] is None
    ecu.handle(feed.velocity(2, 0.1, 0.0, 0.7), 0.7)
    first, second, third, fourth = last_valid_s(ecu)
    assert (first, third) == (pytest.approx(0.5, abs=1e-9), pytest.approx(0.7, abs=1e-9))
    assert second is None and fourth is None
    ecu.tick(0.7)
    assert last_valid_s(ecu)[1] == pytest.approx(0.7, abs=1e-9)


@pytest.mark.parametrize("not_a_time", [None, float("nan")])
def test_a_first_frame_without_a_usable_time_is_taken_like_any_other(not_a_time):
    ecu, feed = Ecu(EcuConfig()), SensorFeed()
    ecu.handle(feed.velocity(0, 0.1, 0.0, 0.0), not_a_time)
    assert ecu.counters.handler_errors == 0 and not ecu.internal_fault
    assert last_valid_s(ecu)[0] is None
    ecu.tick(0.002)  # the next cycle's time
    assert last_valid_s(ecu)[0] == pytest.approx(0.002, abs=1e-9)
