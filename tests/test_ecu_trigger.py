"""The cycle trigger: all live corners fresh within the gather window, or the back-up timer."""

import pytest

from can_dbc.codec import CornerVelocity, default_matrix
from firmware_py import Ecu, EcuConfig
from firmware_py.config import ConfigError

M = default_matrix()
PERIOD = 0.002


class Sensors:
    def __init__(self):
        self.counter = [0, 0, 0, 0]

    def frame(self, corner):
        msg = M.message_for(CornerVelocity(corner, 0.1, 0.0), self.counter[corner])
        self.counter[corner] = (self.counter[corner] + 1) % 15
        return msg


def test_first_frames_then_a_full_burst_triggers_on_its_last_frame():
    ecu, s = Ecu(EcuConfig()), Sensors()
    for c in range(4):
        ecu.handle(s.frame(c), 0.0)
    assert ecu.cycle_due(0.0)
    ecu.tick(0.0)
    t = PERIOD
    for c in range(3):
        ecu.handle(s.frame(c), t)
        assert not ecu.cycle_due(t)
    ecu.handle(s.frame(3), t)
    assert ecu.cycle_due(t)


def test_a_left_over_frame_does_not_shift_every_later_cycle():
    """A timer cycle ran after three of four frames; the fourth arrives just after it. Without the
    gather window the next cycle would run on the fourth corner's old frame, and so on for ever."""
    ecu, s = Ecu(EcuConfig()), Sensors()
    for c in range(4):
        ecu.handle(s.frame(c), 0.0)
    ecu.tick(0.0)
    t = PERIOD
    for c in range(3):
        ecu.handle(s.frame(c), t)
    timer = t + 0.0005  # back-up deadline: period + margin after the last cycle, RR late
    assert ecu.cycle_due(timer + 0.0005 + 1e-9) and ecu.next_deadline_s() == pytest.approx(PERIOD + 0.0005)
    ecu.tick(ecu.next_deadline_s())
    ecu.handle(s.frame(3), timer + 0.0001)  # RR of the same burst, after the timer cycle
    t2 = 2 * PERIOD
    for c in range(3):
        ecu.handle(s.frame(c), t2)
        assert not ecu.cycle_due(t2), c  # RR's frame is 1.4 ms old: wait for its next one
    ecu.handle(s.frame(3), t2 + 0.0001)
    assert ecu.cycle_due(t2 + 0.0001)  # re-aligned on the burst


def test_gather_window_zero_is_the_plain_all_fresh_rule():
    ecu, s = Ecu(EcuConfig(gather_window_s=0.0)), Sensors()
    for c in range(4):
        ecu.handle(s.frame(c), 0.0)
    ecu.tick(0.0)
    ecu.handle(s.frame(3), 0.0019)
    for c in range(3):
        ecu.handle(s.frame(c), 0.0030)
    assert ecu.cycle_due(0.0030)


@pytest.mark.parametrize("window,ok", [(-0.0001, False), (0.0, True), (0.002, True), (0.0021, False)])
def test_gather_window_bounds(window, ok):
    if ok:
        assert EcuConfig(gather_window_s=window).gather_window == window
    else:
        with pytest.raises(ConfigError, match="control.gather_window_s"):
            EcuConfig(gather_window_s=window)


def _fl(counter, t, ecu):
    ecu.handle(M.message_for(CornerVelocity(0, 0.1, 0.0), counter), t)


def test_counter_resynchronises_after_a_silence_but_not_while_frozen():
    """After a silence of stale_cycles cycles the sender's counter may have wrapped onto the last
    value: the ECU re-synchronises on it. A sender repeating a frozen counter is never silent."""
    ecu = Ecu(EcuConfig(stale_cycles=10))
    t = 0.0
    _fl(4, t, ecu)
    for _ in range(10):  # ten cycles without any FL frame
        ecu.tick(t)
        t += PERIOD
    _fl(4, t, ecu)  # e.g. 14 frames lost: the counter is back where it was
    assert ecu.corners[0].rejected == {}
    for _ in range(12):  # now frozen: the same counter every cycle
        ecu.tick(t)
        t += PERIOD
        _fl(4, t, ecu)
    assert ecu.corners[0].rejected == {"repeated_counter": 12}


@pytest.mark.parametrize(
    "jump,ok", [(0, False), (1, True), (14, True), (15, False), (True, False), (2.0, False)]
)
def test_max_counter_jump_bounds(jump, ok):
    if ok:
        assert EcuConfig(max_counter_jump=jump).max_counter_jump == jump
    else:
        with pytest.raises(ConfigError, match="inputs.max_counter_jump"):
            EcuConfig(max_counter_jump=jump)


@pytest.mark.parametrize("jump,rejected", [(1, {"skipped_counter": 1}), (2, {}), (3, {})])
def test_frame_after_one_lost_frame(jump, rejected):
    """Counters 0, 1, then 3 (frame 2 lost): dropped with the strict default, taken with jump >= 2."""
    ecu = Ecu(EcuConfig(max_counter_jump=jump))
    for counter, t in ((0, 0.0), (1, PERIOD), (3, 3 * PERIOD)):
        _fl(counter, t, ecu)
    assert ecu.corners[0].rejected == rejected


def test_max_counter_jump_from_toml(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text("[inputs]\nmax_counter_jump = 3\n")
    assert EcuConfig.from_toml(p).max_counter_jump == 3
    p.write_text("[inputs]\nmax_counter_jump = 0\n")
    with pytest.raises(ConfigError, match="inputs.max_counter_jump: must be a whole number 1..14, got 0"):
        EcuConfig.from_toml(p)


def test_periodic_schedule_of_the_status_frame():
    from firmware_py.trigger import periodic_due

    assert periodic_due(None, 0.1, 5.0) == (True, pytest.approx(5.1))  # first call
    assert periodic_due(5.1, 0.1, 5.05) == (False, 5.1)  # not yet
    assert periodic_due(5.1, 0.1, 5.1) == (True, pytest.approx(5.2))  # on time
    assert periodic_due(5.1, 0.1, 5.13) == (True, pytest.approx(5.2))  # late: the schedule holds
    assert periodic_due(5.1, 0.1, 5.35) == (True, pytest.approx(5.45))  # a period missed: restart
    assert periodic_due(5.1, 0.1, 4.0) == (True, pytest.approx(4.1))  # time went backwards


def test_microsecond_comparison_ignores_the_epoch():
    from firmware_py.trigger import timer_due, us

    assert us(0.0025) == 2500 and us(float("inf")) == float("inf")
    for epoch in (0.0, 1.0e5, 1.797e9):  # a monotonic clock, a wall clock
        last = epoch + 0.123456
        assert timer_due(last, last + 0.0025, 0.002, 0.0005)
        assert not timer_due(last, last + 0.002499, 0.002, 0.0005)
