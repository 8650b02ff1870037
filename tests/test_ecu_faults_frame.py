"""ECU_Faults: the fault detail frame goes out at its cycle time, half a cycle after ECU_Status, and carries what the shell notes."""

from __future__ import annotations

from can_dbc.codec import EcuFaults, default_matrix
from firmware_py import Ecu

M = default_matrix()


def _faults_of(frames):
    fid = M.frame_id("ECU_Faults")
    got = [M.decode_message(f).value for f in frames if f.arbitration_id == fid]
    assert len(got) <= 1
    return got[0] if got else None


def _names(frames):
    return [M.decode_message(f).name for f in frames]


def test_ecu_faults_goes_out_at_its_cycle_time_half_a_cycle_after_ecu_status_and_names_lost_corners():
    period_s, delay_s = M.cycle_time_s("ECU_Faults"), M.start_delay_s("ECU_Faults")
    assert (period_s, delay_s) == (M.cycle_time_s("ECU_Status"), period_s / 2)  # the DBC's phase
    ecu = Ecu()
    assert _names(ecu.tick(0.0)) == ["DMP_Command", "ECU_Status"]
    assert _names(ecu.tick(delay_s - 0.002)) == ["DMP_Command"]
    first = _faults_of(ecu.tick(delay_s))
    assert isinstance(first, EcuFaults)
    lost = M.value_of("ECU_Faults", "CornerFaultFL", "SensorLost")
    assert first.corner_fault == (lost,) * 4
    assert _faults_of(ecu.tick(delay_s + 0.002)) is None  # not due again before its period
    assert _names(ecu.tick(period_s)) == ["DMP_Command", "ECU_Status"]
    assert _names(ecu.tick(period_s + delay_s - 0.002)) == ["DMP_Command"]
    assert _names(ecu.tick(period_s + delay_s)) == ["DMP_Command", "ECU_Faults"]


def test_bus_state_and_missed_cycles_noted_by_the_shell_are_reported_and_are_faults():
    ecu = Ecu()
    bus_off = M.value_of("ECU_Faults", "BusState", "BusOff")
    ecu.note_bus_state(bus_off)
    ecu.note_missed_cycles(3)
    ecu.note_missed_cycles(0)
    ecu.note_missed_cycles(-5)  # not a count: ignored
    ecu.tick(0.0)
    fl = _faults_of(ecu.tick(M.start_delay_s("ECU_Faults")))
    assert (fl.bus_state, fl.missed_cycles) == (bus_off, 3)
    assert "bus_off" in ecu.active_faults
    ecu.note_bus_state(M.value_of("ECU_Faults", "BusState", "Ok"))
    assert "bus_off" not in ecu.active_faults


def test_tester_functions_force_and_release_failsafe():
    ecu = Ecu()
    ecu.force_failsafe()
    assert "tester_failsafe" in ecu.active_faults and ecu.tester_failsafe
    ecu.release_failsafe()
    assert "tester_failsafe" not in ecu.active_faults and not ecu.tester_failsafe
