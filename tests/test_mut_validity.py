"""A source's last valid time: a frame's own time when it has one, the cycle's time when it came
without one; the staleness bound counts from it."""

from __future__ import annotations

import pytest

from firmware_py import Ecu, EcuConfig
from firmware_py.testing import SensorFeed

CFG = EcuConfig()


def test_a_timed_frame_keeps_its_own_time_through_the_cycle_and_goes_stale_from_it():
    ecu, feed = Ecu(CFG), SensorFeed()
    t_f = 2.0
    ecu.handle(feed.velocity(0, 0.1, 0.0, t_f), t_f)
    ecu.tick(t_f + 0.001)  # the cycle a millisecond after the frame
    src = ecu.corners[0].sources[0]
    assert src.last_valid_time_s == pytest.approx(t_f) and not src.stale
    ecu.tick(t_f + CFG.sensor_timeout_us / 1e6)
    assert ecu.corners[0].sources[0].stale


def test_a_frame_without_a_time_takes_the_time_of_its_cycle():
    ecu, feed = Ecu(CFG), SensorFeed()
    ecu.handle(feed.velocity(0, 0.1, 0.0), float("nan"))
    ecu.tick(3.0)
    src = ecu.corners[0].sources[0]
    assert src.last_valid_time_s == 3.0 and not src.stale
    ecu.tick(3.0 + CFG.sensor_timeout_us / 1e6 - 1e-6)
    assert not ecu.corners[0].sources[0].stale
