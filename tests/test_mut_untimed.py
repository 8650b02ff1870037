"""Frames without a usable time (NaN from a broken clock or a log) in the cycle trigger: a fresh
frame without a time counts as the corner's frame of this cycle, and a corner whose last frame
had none is still waited for."""

from __future__ import annotations

from limits_support import tick

from firmware_py import Ecu, EcuConfig
from firmware_py.testing import SensorFeed

CFG = EcuConfig()
NAN = float("nan")


def started(t0: float = 1.0) -> tuple[Ecu, SensorFeed]:
    ecu, feed = Ecu(CFG), SensorFeed()
    n = CFG.recovery_frames + 1
    feed.drive(ecu, n, t0 - n * CFG.period_s)
    for msg in feed.velocity_frames(t=t0):
        ecu.handle(msg, t0)
    tick(ecu, feed, t0)
    return ecu, feed


def test_a_fresh_frame_without_a_time_counts_for_its_corner():
    ecu, feed = started()
    t = 1.0 + CFG.period_s
    ecu.handle(feed.velocity(0, 0.1, 0.0), NAN)
    for c in (1, 2, 3):
        ecu.handle(feed.velocity(c, 0.1, 0.0, t), t)
    assert ecu.cycle_due(t)


def test_a_corner_whose_last_frame_had_no_time_is_waited_for():
    ecu, feed = started()
    for c in range(4):
        ecu.handle(feed.velocity(c, 0.1, 0.0), NAN)
    ecu.tick(NAN)  # a cycle without a time: the frames of this cycle keep their corners live
    assert not any(c.stale for c in ecu.corners)
    t = 1.0 + CFG.period_s
    for c in (1, 2, 3):
        ecu.handle(feed.velocity(c, 0.1, 0.0, t), t)
    assert not ecu.cycle_due(t)  # FL has not sent since
    ecu.handle(feed.velocity(0, 0.1, 0.0, t), t)
    assert ecu.cycle_due(t)
