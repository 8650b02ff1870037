"""Defects inside a control cycle: each one counted, each one answered with the fail-safe frame."""

from __future__ import annotations

import pytest
from limits_support import driver_frames, stale_cycles

from can_dbc.codec import Matrix, default_matrix
from firmware_py import Ecu, EcuConfig, EcuState
from firmware_py.config import ConfigError
from firmware_py.testing import SensorFeed, commands

M = default_matrix()


def test_every_defective_cycle_is_counted_and_sends_the_failsafe_command(monkeypatch):
    ecu = Ecu(EcuConfig())
    feed = SensorFeed()
    t, _ = feed.drive(ecu, ecu.config.recovery_frames)
    fs = ecu.config.failsafe_current_a

    def defect(t_us):
        raise RuntimeError("a defect in the cycle")

    monkeypatch.setattr(ecu._actuator, "verdict_us", defect)
    for k in range(1, 4):
        (cmd,) = commands(M, ecu.tick(t + k * 0.002))
        assert (cmd.mode, cmd.currents_a) == (EcuState.FAILSAFE, (fs,) * 4)
        assert ecu.counters.handler_errors == k
    assert ecu.internal_fault and ecu.state is EcuState.FAILSAFE


class StatusFails(Matrix):
    """The shipped matrix, but building ECU_Status raises: a defect in the middle of a cycle."""

    def raw_encoder(self, name, signals):
        encode = super().raw_encoder(name, signals)
        if name != "ECU_Status":
            return encode

        def defect(counter, *raw):
            raise RuntimeError("defect")

        return defect


def test_a_defect_while_building_the_status_sends_the_failsafe_command_at_the_cycle_time():
    ecu = Ecu(EcuConfig(), matrix=StatusFails())
    frames = ecu.tick(1.25)
    (msg,) = frames
    cmd = M.decode_message(msg).value
    assert msg.timestamp == 1.25 and cmd.mode == EcuState.FAILSAFE
    assert ecu.counters.handler_errors == 1


def test_status_and_faults_frames_carry_the_cycle_time():
    ecu = Ecu()
    names = {M.frame_id(n): n for n in ("DMP_Command", "ECU_Status", "ECU_Faults")}
    t_faults = 3.5 + M.start_delay_s("ECU_Faults")
    for t, sent in ((3.5, {"DMP_Command", "ECU_Status"}), (t_faults, {"DMP_Command", "ECU_Faults"})):
        frames = ecu.tick(t)
        assert {names.get(f.arbitration_id) for f in frames} == sent
        assert all(f.timestamp == t for f in frames)


def test_a_law_that_raises_is_an_internal_fault_counted_once_per_cycle_not_a_handler_error():
    def law(vb, vw):
        raise OverflowError("(34, 'Numerical result out of range')")

    ecu = Ecu(EcuConfig(), law=law)
    feed = SensorFeed()
    n = ecu.config.recovery_frames
    feed.drive(ecu, n + 4)  # the law runs from the n-th cycle on: 5 cycles
    c = ecu.counters
    assert (c.internal_faults, c.handler_errors) == (5, 0)
    assert ecu.state is EcuState.FAILSAFE and ecu.internal_fault


def test_a_non_finite_law_output_is_counted_in_every_cycle_it_happens():
    ecu = Ecu(EcuConfig(), law=lambda vb, vw: float("nan"))
    feed = SensorFeed()
    feed.drive(ecu, ecu.config.recovery_frames + 2)
    assert ecu.counters.internal_faults == 3 and ecu.counters.handler_errors == 0


def test_an_accel_corner_without_any_velocity_frame_starts_both_integrators_from_rest():
    ecu = Ecu(EcuConfig(input_kinds=("auto",) * 4))
    feed = SensorFeed()
    t = 0.0
    for _ in range(ecu.config.recovery_frames):
        for c in range(4):
            ecu.handle(feed.accel(c, 0.0, 0.0, t), t)
        driver_frames(feed, ecu, t)
        ecu.tick(t)
        t += ecu.config.period_s
    c = ecu.corners[0]
    assert c.active_kind == "accel"
    assert (c.body_velocity_mps, c.wheel_velocity_mps) == (0.0, 0.0)


def test_the_first_status_of_a_fresh_ecu_reports_no_invalid_corner():
    ecu = Ecu()
    (st,) = [M.decode_message(f).value for f in ecu.tick(0.0) if f.arbitration_id == M.frame_id("ECU_Status")]
    assert st.corner_invalid == (False,) * 4 and st.rejected_frames == 0


# --- calibration between two cycles and the actuator test ------------------------------------------


def running_ecu(cfg: EcuConfig | None = None, law=None):
    ecu = Ecu(cfg or EcuConfig(), law=law)
    feed = SensorFeed()
    t, _ = feed.drive(ecu, ecu.config.recovery_frames, body_mps=(0.2,) * 4)
    assert ecu.state is EcuState.RUNNING
    return ecu, feed, t


def test_a_calibration_is_taken_at_the_next_cycle_law_gains_failsafe_and_slew_together():
    ecu, feed, t = running_ecu()
    lsb = ecu.limits.lsb_a
    new = ecu.config.replace(law="constant", failsafe_current_a=0.3, slew_rate_a_per_s=2 * lsb * 500)
    new = new.replace(gains=new.gains.replace(constant_a=0.45))
    ecu.request_config(new)
    assert ecu.config.law == "skyhook" and ecu.limits.max_step_raw == 0  # not before the next tick
    before = ecu.setpoints_raw
    t, _ = feed.drive(ecu, 1, t, body_mps=(0.2,) * 4)
    assert ecu.config == new
    assert ecu.limits.max_step_raw == 2  # two LSBs per cycle at 500 Hz
    assert ecu.setpoints_raw == tuple(r + 2 for r in before)  # the new law, slew-limited from the old
    ecu.force_failsafe()
    t, _ = feed.drive(ecu, 1, t)
    assert ecu.setpoints_a == (0.3,) * 4  # the new fail-safe current


def test_a_calibration_of_anything_but_the_calibratable_settings_is_refused_and_nothing_changes():
    ecu, feed, t = running_ecu()
    with pytest.raises(ValueError, match="only law, gains, failsafe_current_a, slew_rate_a_per_s"):
        ecu.request_config(ecu.config.replace(recovery_frames=3, law="groundhook"))
    feed.drive(ecu, 1, t)
    assert ecu.config.law == "skyhook" and ecu.config.recovery_frames == EcuConfig().recovery_frames


def test_a_calibration_the_matrix_refuses_is_refused_before_the_cycle():
    ecu, feed, t = running_ecu()
    too_slow = ecu.limits.lsb_a * ecu.config.control_rate_hz / 2  # under one LSB per cycle
    with pytest.raises(ConfigError, match="slew_rate_a_per_s"):
        ecu.request_config(ecu.config.replace(slew_rate_a_per_s=too_slow))
    feed.drive(ecu, 1, t)
    assert ecu.config.slew_rate_a_per_s == 0.0


@pytest.mark.parametrize("asked,got", [(0.4, 0.4), (0.7, None), (-1.0, 0.0)])
def test_the_actuator_test_sets_one_corner_while_running_clamped_to_the_output_range(asked, got):
    ecu, feed, t = running_ecu(law=lambda vb, vw: 0.1)
    ecu.override_current(2, asked)
    t, _ = feed.drive(ecu, 1, t)
    expect = ecu.limits.max_a if got is None else got
    assert ecu.setpoints_a == pytest.approx((0.1, 0.1, expect, 0.1), abs=ecu.limits.lsb_a / 2)
    ecu.override_current(None)
    t, _ = feed.drive(ecu, 1, t)
    assert ecu.setpoints_a == pytest.approx((0.1,) * 4, abs=ecu.limits.lsb_a / 2)


def test_the_actuator_test_leaves_a_degraded_ecu_alone():
    ecu, feed, t = running_ecu(law=lambda vb, vw: 0.1)
    ecu.override_current(0, 0.4)
    for _ in range(stale_cycles(ecu.config)):
        t, _ = feed.drive(ecu, 1, t, corners=(0, 1, 2))
    assert ecu.state is EcuState.DEGRADED
    fs = ecu.config.failsafe_current_a
    assert ecu.setpoints_a == pytest.approx((0.1, 0.1, 0.1, fs), abs=ecu.limits.lsb_a / 2)
