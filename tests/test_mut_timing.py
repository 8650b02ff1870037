"""Times handed on by the core: the damper driver's frames judged on the core's own time scale
(lost exactly after their bound, even far from time zero), a driver frame without a time taken
without a defect, the tester's alive counter re-synchronised after a silence."""

from __future__ import annotations

from can_dbc.codec import DiagnosticRequest, DriverStatus, default_matrix
from firmware_py import Ecu, EcuConfig
from firmware_py import TesterCommand as Cmd
from firmware_py.actuator import LOST_CYCLES
from firmware_py.testing import SensorFeed

M = default_matrix()


def test_driver_status_is_lost_exactly_after_its_bound_far_from_time_zero():
    cfg = EcuConfig()
    t0 = 1000.0
    bound_us = max(round(LOST_CYCLES * M.cycle_time_s("DRV_Status") * 1e6), cfg.sensor_timeout_us)
    for extra_us, lost in ((0, False), (1, True)):
        ecu, feed = Ecu(cfg), SensorFeed()
        t, _ = feed.drive(ecu, cfg.recovery_frames, t0)
        last = t - cfg.period_s
        ecu.handle(feed.message(DriverStatus(tuple(ecu.setpoints_a), 12.0, 1), last), last)
        at = last + (bound_us + extra_us) / 1e6
        for msg in feed.velocity_frames(t=at):
            ecu.handle(msg, at)
        ecu.tick(at)
        assert ("driver_lost" in ecu.active_faults) is lost, extra_us


def test_a_driver_frame_without_a_time_is_counted_not_a_defect():
    ecu = Ecu()
    ecu.handle(SensorFeed().message(DriverStatus((0.0,) * 4, 12.0, 1)), float("nan"))
    assert ecu.counters.handler_errors == 0 and ecu.actuator_counters.status_frames == 1


def test_the_tester_counter_resynchronises_after_a_silence_of_the_sensor_timeout():
    ecu = Ecu()
    timeout_s = ecu.config.sensor_timeout_us / 1e6
    ecu.handle(M.message_for(DiagnosticRequest(int(Cmd.NONE)), 3), 1.0)
    ecu.handle(M.message_for(DiagnosticRequest(int(Cmd.NONE)), 3), 1.0 + timeout_s / 2)  # a repeat
    assert ecu.counters.tester_requests == 1
    ecu.handle(M.message_for(DiagnosticRequest(int(Cmd.FORCE_FAILSAFE)), 3), 2.0)  # long after: taken
    assert ecu.counters.tester_requests == 2 and ecu.tester_failsafe
