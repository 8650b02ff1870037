"""A repeated alive counter on a sensor frame restarts its source's run of good frames (checked
on a bench configuration, where frame density is no evidence, so only the counter rule acts)."""

from __future__ import annotations

from limits_support import tick

from firmware_py import Ecu, EcuConfig, EcuState
from firmware_py.testing import SensorFeed


def test_a_repeated_frame_restarts_the_run_of_good_frames():
    ecu = Ecu(EcuConfig(bench_timing=True))
    feed = SensorFeed()
    n = ecu.config.recovery_frames
    t, _ = feed.drive(ecu, n - 1)
    last = feed.velocity(0, 0.0, 0.0, t)
    for msg in [last] + feed.velocity_frames(t=t, corners=(1, 2, 3)):
        ecu.handle(msg, t)
    assert ecu.corners[0].sources[0].good_run == n
    ecu.handle(last, t)  # the same frame again
    assert ecu.counters.rejected == {"repeated_counter": 1} and ecu.counters.second_sender_events == 0
    assert ecu.corners[0].sources[0].good_run == 0
    tick(ecu, feed, t)
    assert ecu.state is EcuState.STARTUP  # FL's run restarted; the others have theirs
