"""Defects inside a control cycle: each one counted, each one answered with the fail-safe frame."""

from __future__ import annotations

from limits_support import driver_frames

from can_dbc.codec import EcuStatus, Matrix, default_matrix
from firmware_py import Ecu, EcuConfig, EcuState
from firmware_py.testing import SensorFeed, commands

M = default_matrix()


def test_every_defective_cycle_is_counted_and_sends_the_failsafe_command():
    ecu = Ecu(EcuConfig())
    feed = SensorFeed()
    t, _ = feed.drive(ecu, ecu.config.recovery_frames)
    fs = ecu.config.failsafe_current_a
    for k in range(1, 4):
        (cmd,) = commands(M, ecu.tick("not a time"))  # type: ignore[arg-type]
        assert (cmd.mode, cmd.currents_a) == (EcuState.FAILSAFE, (fs,) * 4)
        assert ecu.counters.handler_errors == k
    assert ecu.internal_fault and ecu.state is EcuState.FAILSAFE


class StatusFails(Matrix):
    """The shipped matrix, but building ECU_Status raises: a defect in the middle of a cycle."""

    def message_for(self, value, counter, timestamp=0.0):
        if isinstance(value, EcuStatus):
            raise RuntimeError("defect")
        return super().message_for(value, counter, timestamp)


def test_a_defect_while_building_the_status_sends_the_failsafe_command_at_the_cycle_time():
    ecu = Ecu(EcuConfig(), matrix=StatusFails())
    frames = ecu.tick(1.25)
    (msg,) = frames
    cmd = M.decode_message(msg).value
    assert msg.timestamp == 1.25 and cmd.mode == EcuState.FAILSAFE
    assert ecu.counters.handler_errors == 1


def test_status_and_faults_frames_carry_the_cycle_time():
    ecu = Ecu()
    frames = ecu.tick(3.5)
    names = {M.frame_id(n): n for n in ("DMP_Command", "ECU_Status", "ECU_Faults")}
    assert {names.get(f.arbitration_id) for f in frames} >= set(names.values())
    assert all(f.timestamp == 3.5 for f in frames)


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
