"""ECU_Faults: the fault detail frame goes out with ECU_Status and carries what the shell notes."""

from __future__ import annotations

from can_dbc.codec import EcuFaults, default_matrix
from firmware_py import Ecu

M = default_matrix()


def _faults_of(frames):
    fid = M.frame_id("ECU_Faults")
    got = [M.decode_message(f).value for f in frames if f.arbitration_id == fid]
    assert len(got) <= 1
    return got[0] if got else None


def test_ecu_faults_goes_out_with_every_ecu_status_and_names_lost_corners():
    ecu = Ecu()
    first = _faults_of(ecu.tick(0.0))
    assert isinstance(first, EcuFaults)
    lost = M.value_of("ECU_Faults", "CornerFaultFL", "SensorLost")
    assert first.corner_fault == (lost,) * 4
    assert _faults_of(ecu.tick(0.002)) is None  # not due again before the status period


def test_bus_state_and_missed_cycles_noted_by_the_shell_are_reported_and_are_faults():
    ecu = Ecu()
    bus_off = M.value_of("ECU_Faults", "BusState", "BusOff")
    ecu.note_bus_state(bus_off)
    ecu.note_missed_cycles(3)
    ecu.note_missed_cycles(0)
    ecu.note_missed_cycles(-5)  # not a count: ignored
    fl = _faults_of(ecu.tick(0.0))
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
