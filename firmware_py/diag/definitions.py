"""The diagnostic interface as data: data identifiers (DIDs), trouble codes (DTCs) and routines.

This is the one definition: the UDS server (:mod:`firmware_py.diag.server`), the tester
(:mod:`firmware_py.diag.tester`, ``mr-ecu diag``) and the tables of docs/diagnostics.md
(``python -m firmware_py.diag.docs``) are all made from the tuples below.

Encoding: every DID is a fixed-size big-endian record of fields; a numeric field carries
``raw = round(physical / scale)`` in its struct type, a text field ASCII padded with spaces.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from can_dbc.codec import CORNERS

from ..laws import I_MAX_A, LAW_NAMES

#: Sessions (ISO 14229-1 DiagnosticSessionControl sub-functions).
DEFAULT_SESSION = 0x01
EXTENDED_SESSION = 0x03
SESSION_NAMES = {DEFAULT_SESSION: "default", EXTENDED_SESSION: "extended"}
BOTH = (DEFAULT_SESSION, EXTENDED_SESSION)
EXTENDED = (EXTENDED_SESSION,)


@dataclass(frozen=True)
class Field:
    """One field of a DID or routine record: struct code (``H``, ``h``, ``I``, ``B``, ``17s``),
    scale (physical = raw * scale), unit, and for writable fields the accepted physical range."""

    name: str
    fmt: str
    scale: float = 1.0
    unit: str = ""
    lo: float | None = None
    hi: float | None = None

    @property
    def is_text(self) -> bool:
        return self.fmt.endswith("s")

    @property
    def size(self) -> int:
        return struct.calcsize(">" + self.fmt)

    def raw_limits(self) -> tuple[int, int]:
        code = self.fmt[-1]
        bits = 8 * self.size
        if code.islower():  # signed
            return -(1 << (bits - 1)), (1 << (bits - 1)) - 1
        return 0, (1 << bits) - 1

    def to_raw(self, value: Any, check_range: bool = True) -> Any:
        """Raw value of a physical one; ValueError (with the reason) outside the range (or, with
        ``check_range`` False, only when it does not fit the field: the tester leaves the
        judgement to the ECU)."""
        if self.is_text:
            text = str(value)
            if not text.isascii() or len(text) > self.size:
                raise ValueError(f"{self.name}: at most {self.size} ASCII characters, got {text!r}")
            return text.encode("ascii").ljust(self.size, b" ")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{self.name}: must be a finite number, got {value!r}")
        if check_range and self.lo is not None and value < self.lo - self.scale / 2:
            raise ValueError(f"{self.name}: must be >= {self.lo:g} {self.unit}".rstrip() + f", got {value:g}")
        if check_range and self.hi is not None and value > self.hi + self.scale / 2:
            raise ValueError(f"{self.name}: must be <= {self.hi:g} {self.unit}".rstrip() + f", got {value:g}")
        raw = round(value / self.scale)
        lo, hi = self.raw_limits()
        if not lo <= raw <= hi:
            raise ValueError(f"{self.name}: {value:g} does not fit the {self.fmt} field")
        return raw

    def from_raw(self, raw: Any) -> Any:
        if self.is_text:
            return bytes(raw).rstrip(b" \x00").decode("ascii", "replace")
        return round(raw * self.scale, 9) if self.scale != 1.0 else raw

    def in_range(self, value: float) -> bool:
        return (self.lo is None or value >= self.lo - 1e-12) and (self.hi is None or value <= self.hi + 1e-12)


def _fmt(fields: tuple[Field, ...]) -> str:
    return ">" + "".join(f.fmt for f in fields)


def encode_fields(fields: tuple[Field, ...], values: Iterable[Any], check_range: bool = True) -> bytes:
    return struct.pack(_fmt(fields), *(f.to_raw(v, check_range) for f, v in zip(fields, values)))


def decode_fields(fields: tuple[Field, ...], data: bytes) -> dict[str, Any]:
    raws = struct.unpack(_fmt(fields), bytes(data))
    return {f.name: f.from_raw(r) for f, r in zip(fields, raws)}


def record_size(fields: tuple[Field, ...]) -> int:
    return struct.calcsize(_fmt(fields))


# --- data identifiers ------------------------------------------------------------------------


@dataclass(frozen=True)
class Did:
    did: int
    name: str
    kind: str  # identification | live | calibration | snapshot
    fields: tuple[Field, ...]
    description: str
    read_sessions: tuple[int, ...] = BOTH
    write_sessions: tuple[int, ...] = ()  # () = read-only
    write_security: bool = False
    #: calibration: the EcuConfig value (``law``, ``failsafe_current_a``, ``gains.kd``, ...)
    config_path: str = ""

    @property
    def size(self) -> int:
        return record_size(self.fields)

    @property
    def writable(self) -> bool:
        return bool(self.write_sessions)


def _corners(prefix: str, fmt: str, scale: float, unit: str) -> tuple[Field, ...]:
    return tuple(Field(f"{prefix}_{c}", fmt, scale, unit) for c in CORNERS)


def _calib(
    did: int,
    name: str,
    path: str,
    fmt: str,
    scale: float,
    unit: str,
    lo: float | None,
    hi: float | None,
    text: str,
) -> Did:
    return Did(
        did,
        name,
        "calibration",
        (Field(name, fmt, scale, unit, lo, hi),),
        text,
        write_sessions=EXTENDED,
        write_security=True,
        config_path=path,
    )


#: The value of DID 0xF187.
PART_NUMBER = "MRS-ECU-0001"
#: Highest coil current a calibration or an actuator test may ask for.
CAL_CURRENT_MAX_A = I_MAX_A

DIDS: tuple[Did, ...] = (
    Did(0xF187, "part_number", "identification", (Field("part_number", "16s"),), "ECU part number"),
    Did(0xF189, "software_version", "identification", (Field("software_version", "8s"),), "Software version"),
    Did(
        0xF18C,
        "serial_number",
        "identification",
        (Field("serial_number", "16s"),),
        "ECU serial number (`[diag] serial_number` of the gateway's configuration)",
    ),
    Did(
        0xF190,
        "vin",
        "identification",
        (Field("vin", "17s"),),
        "Vehicle identification number (ISO 3779: 17 of 0-9, A-Z without I, O, Q); writable once, "
        "in the extended session",
        write_sessions=EXTENDED,
    ),
    Did(
        0x0100,
        "ecu_state",
        "live",
        (
            Field("state", "B"),
            Field("law", "B"),
            Field("tester_failsafe", "B"),
            Field("internal_fault", "B"),
            Field("bus_state", "B"),
            Field("active_faults", "B"),
            Field("session", "B"),
            Field("security_unlocked", "B"),
        ),
        "EcuState (DBC value table), ControlLaw code, forced fail-safe, internal fault, BusState, "
        "number of active fault keys, session, security level unlocked",
    ),
    Did(
        0x0101,
        "corner_velocities",
        "live",
        _corners("body", "h", 0.0001, "m/s") + _corners("wheel", "h", 0.0002, "m/s"),
        "Body and wheel vertical velocity the law sees, per corner",
    ),
    Did(
        0x0102,
        "currents_commanded",
        "live",
        _corners("commanded", "H", 0.0001, "A"),
        "Coil current setpoints of the last DMP_Command, per corner",
    ),
    Did(
        0x0103,
        "currents_measured",
        "live",
        _corners("measured", "H", 0.001, "A"),
        "Coil currents the damper driver measured (DRV_Status), per corner; 65.535 A = not known "
        "(the core does not report them)",
    ),
    Did(
        0x0104,
        "counters",
        "live",
        (
            Field("cycles", "I"),
            Field("rejected_frames", "I"),
            Field("cycle_overruns", "I"),
            Field("internal_faults", "I"),
            Field("handler_errors", "I"),
            Field("missed_cycles", "I"),
            Field("tester_requests", "I"),
        ),
        "Control cycles run, frames rejected, cycle overruns, internal faults, handler errors, "
        "missed cycles, TST_Command requests",
    ),
    Did(
        0x0105,
        "cycle_time",
        "live",
        (
            Field("last_cycle_us", "I", 1, "us"),
            Field("max_cycle_us", "I", 1, "us"),
            Field("period_us", "I", 1, "us"),
        ),
        "Compute time of the last and the longest control cycle, and the control period",
    ),
    Did(
        0x0106,
        "diag_counters",
        "live",
        (
            Field("requests", "I"),
            Field("negative_responses", "I"),
            Field("dropped_frames", "I"),
            Field("state_writes", "I"),
            Field("state_write_errors", "I"),
        ),
        "Requests served, negative responses sent, diagnostic frames dropped (busy, malformed, over "
        "the queue), state files written, state file write errors",
    ),
    _calib(
        0xFD00,
        "law",
        "law",
        "B",
        1,
        "",
        0,
        len(LAW_NAMES) - 1,
        "Control law: " + ", ".join(f"{i} {n}" for i, n in enumerate(LAW_NAMES)),
    ),
    _calib(0xFD01, "kd", "gains.kd", "H", 0.001, "A/(m/s)^m", 0.0, 20.0, "Modified skyhook gain k_d"),
    _calib(0xFD02, "m", "gains.m", "H", 0.001, "", 0.1, 4.0, "Modified skyhook exponent m"),
    _calib(
        0xFD03,
        "failsafe_current_a",
        "failsafe_current_a",
        "H",
        0.0001,
        "A",
        0.0,
        CAL_CURRENT_MAX_A,
        "Fail-safe coil current",
    ),
    _calib(
        0xFD04,
        "i_on_a",
        "gains.i_on_a",
        "H",
        0.0001,
        "A",
        0.0,
        CAL_CURRENT_MAX_A,
        "On-off skyhook: on current",
    ),
    _calib(
        0xFD05,
        "i_off_a",
        "gains.i_off_a",
        "H",
        0.0001,
        "A",
        0.0,
        CAL_CURRENT_MAX_A,
        "On-off skyhook: off current",
    ),
    _calib(
        0xFD06,
        "constant_a",
        "gains.constant_a",
        "H",
        0.0001,
        "A",
        0.0,
        CAL_CURRENT_MAX_A,
        "Constant law: current",
    ),
    _calib(0xFD07, "c_sky_nspm", "gains.c_sky_nspm", "H", 1, "N s/m", 0, 20000, "Karnopp: sky-hook damping"),
    _calib(0xFD08, "c_min_nspm", "gains.c_min_nspm", "H", 1, "N s/m", 0, 20000, "Karnopp: damper c at 0 A"),
    _calib(0xFD09, "c_max_nspm", "gains.c_max_nspm", "H", 1, "N s/m", 1, 20000, "Karnopp: damper c at I_max"),
    _calib(0xFD0A, "kd_ground", "gains.kd_ground", "H", 0.001, "A/(m/s)^m", 0.0, 20.0, "Groundhook gain"),
    _calib(0xFD0B, "alpha", "gains.alpha", "H", 0.001, "", 0.0, 1.0, "Hybrid: skyhook share alpha"),
    _calib(
        0xFD0C,
        "slew_rate_a_per_s",
        "slew_rate_a_per_s",
        "H",
        0.1,
        "A/s",
        0.0,
        6000.0,
        "Setpoint slew limit (0: off)",
    ),
    Did(
        0xFD0F,
        "calibration_info",
        "calibration",
        (Field("version", "I"), Field("crc32", "I")),
        "Calibration version (+1 per accepted write, persisted) and CRC-32 (zlib) over the records "
        "of 0xFD00..0xFD0C in DID order",
    ),
    Did(
        0xDF00,
        "dtc_snapshot",
        "snapshot",
        (Field("time_s", "I", 0.001, "s"), Field("operation_cycle", "H"), Field("state", "B"))
        + _corners("body", "h", 0.0001, "m/s")
        + _corners("wheel", "h", 0.0002, "m/s")
        + _corners("commanded", "H", 0.0001, "A"),
        "DTC snapshot record (0x19 0x04): ECU time since start, operation cycle, state, velocities "
        "and current setpoints of every corner",
        read_sessions=(),
    ),
)
DID_BY_ID = {d.did: d for d in DIDS}
DID_BY_NAME = {d.name: d for d in DIDS}
CALIBRATION_DIDS = tuple(d for d in DIDS if d.config_path)
SNAPSHOT_DID = DID_BY_NAME["dtc_snapshot"]

# --- trouble codes ---------------------------------------------------------------------------

#: ISO 14229-1 DTC status bits.
TEST_FAILED = 0x01
TEST_FAILED_THIS_OPERATION_CYCLE = 0x02
PENDING_DTC = 0x04
CONFIRMED_DTC = 0x08
TEST_NOT_COMPLETED_SINCE_LAST_CLEAR = 0x10
TEST_FAILED_SINCE_LAST_CLEAR = 0x20
TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE = 0x40
WARNING_INDICATOR_REQUESTED = 0x80
STATUS_BITS = (
    (TEST_FAILED, "testFailed"),
    (TEST_FAILED_THIS_OPERATION_CYCLE, "testFailedThisOperationCycle"),
    (PENDING_DTC, "pendingDTC"),
    (CONFIRMED_DTC, "confirmedDTC"),
    (TEST_NOT_COMPLETED_SINCE_LAST_CLEAR, "testNotCompletedSinceLastClear"),
    (TEST_FAILED_SINCE_LAST_CLEAR, "testFailedSinceLastClear"),
    (TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE, "testNotCompletedThisOperationCycle"),
    (WARNING_INDICATOR_REQUESTED, "warningIndicatorRequested"),
)
#: The status bits this server supports (0x19 availability mask).
STATUS_AVAILABILITY_MASK = 0xFF
#: Operation cycles without a failure after which a confirmed DTC ages out of the memory.
AGING_CYCLES = 40

_SYSTEMS = {"P": 0, "C": 1, "B": 2, "U": 3}


def dtc_number(code: str, failure_type: int) -> int:
    """The 3-byte DTC of an ISO 15031-6 code (``C1031``) and its failure type byte (SAE J2012)."""
    system, d1, rest = _SYSTEMS[code[0]], int(code[1]), int(code[2:], 16)
    return (system << 22) | (d1 << 20) | (rest << 8) | failure_type


def dtc_text(number: int) -> str:
    """``C1031-13`` for a 3-byte DTC."""
    system = "PCBU"[(number >> 22) & 3]
    return f"{system}{(number >> 20) & 3}{(number >> 8) & 0xFFF:03X}-{number & 0xFF:02X}"


@dataclass(frozen=True)
class Dtc:
    key: str  # the fault key of Ecu.active_faults (or of the diagnostic layer)
    number: int  # 3 bytes: ISO 15031-6 code and failure type byte
    name: str
    debounce_s: float  # the fault must be present this long before testFailed is set
    heal_s: float  # and absent this long before testFailed is cleared
    warning: bool  # warningIndicatorRequested while testFailed
    description: str

    @property
    def text(self) -> str:
        return dtc_text(self.number)


#: Failure type bytes (SAE J2012-DA) used below.
FTB = {
    "circuit_short_to_ground": 0x11,
    "circuit_open": 0x13,
    "circuit_voltage_out_of_range": 0x1C,
    "circuit_intermittent": 0x1F,
    "signal_above_maximum": 0x22,
    "watchdog_failure": 0x47,
    "internal_electronic_failure": 0x49,
    "over_temperature": 0x4B,
    "data_memory_failure": 0x44,
    "missing_calibration": 0x54,
    "invalid_configuration": 0x56,
    "signal_compare_failure": 0x62,
    "signal_plausibility_failure": 0x64,
    "event_information": 0x68,
    "invalid_serial_data": 0x81,
    "alive_counter_incorrect": 0x82,
    "missing_message": 0x87,
    "bus_off": 0x88,
    "performance": 0x92,
    "component_internal_failure": 0x96,
}

# (key pattern, ISO 15031-6 code of corner FL / the ECU, failure type, debounce s, heal s, warning, text)
# A pattern ending in ":C" is one DTC per corner, codes counting up from the FL one.
_TABLE = (
    (
        "sensor_lost:C",
        "U1101",
        "missing_message",
        0.0,
        0.1,
        True,
        "Lost communication with the corner sensor (stale)",
    ),
    (
        "sensor_invalid:C",
        "U1101",
        "invalid_serial_data",
        0.05,
        0.1,
        True,
        "Corner sensor frames invalid (CRC, counter, status)",
    ),
    (
        "sensor_implausible:C",
        "C1021",
        "signal_plausibility_failure",
        0.05,
        0.5,
        True,
        "Corner sensor signal implausible",
    ),
    (
        "sensor_saturated:C",
        "C1021",
        "signal_above_maximum",
        0.1,
        0.5,
        False,
        "Corner sensor signal saturated",
    ),
    (
        "second_sender:C",
        "U1101",
        "alive_counter_incorrect",
        0.0,
        1.0,
        True,
        "A second sender of the corner sensor frames",
    ),
    ("open_load:C", "C1031", "circuit_open", 0.05, 0.5, True, "Damper coil open load"),
    ("short:C", "C1031", "circuit_short_to_ground", 0.0, 0.5, True, "Damper coil short circuit"),
    ("over_temp:C", "C1031", "over_temperature", 0.1, 1.0, True, "Damper driver channel over-temperature"),
    (
        "current_mismatch:C",
        "C1031",
        "signal_compare_failure",
        0.1,
        0.5,
        True,
        "Measured coil current differs from the setpoint",
    ),
    (
        "supply_voltage",
        "C1040",
        "circuit_voltage_out_of_range",
        0.1,
        0.5,
        True,
        "Damper driver supply voltage out of range",
    ),
    ("driver_lost", "U1110", "missing_message", 0.0, 0.1, True, "Lost communication with the damper driver"),
    (
        "driver_fault",
        "C1041",
        "component_internal_failure",
        0.0,
        0.5,
        True,
        "The damper driver reports a fault",
    ),
    (
        "second_ecu",
        "U1120",
        "invalid_serial_data",
        0.0,
        1.0,
        True,
        "A second sender of DMP_Command or ECU_Status",
    ),
    (
        "missed_cycles",
        "C1050",
        "watchdog_failure",
        0.0,
        0.5,
        False,
        "Control cycles not run (stall, clock jump)",
    ),
    (
        "internal_fault",
        "C1051",
        "internal_electronic_failure",
        0.0,
        0.1,
        True,
        "Internal fault: law output not finite",
    ),
    ("tester_failsafe", "C1052", "event_information", 0.0, 0.0, False, "Fail-safe forced by the tester"),
    ("bus_off", "U0001", "bus_off", 0.0, 0.5, True, "CAN bus off"),
    ("bus_error_passive", "U0001", "circuit_intermittent", 0.1, 0.5, False, "CAN controller error passive"),
    ("link_down", "U0001", "circuit_open", 0.0, 0.5, True, "CAN interface down"),
    ("send_failing", "U0001", "performance", 0.05, 0.5, True, "CAN frames cannot be sent"),
    ("config", "C1060", "invalid_configuration", 0.0, 0.0, True, "Configuration invalid"),
    (
        "calibration_lost",
        "C1060",
        "missing_calibration",
        0.0,
        0.0,
        True,
        "Stored calibration missing a field or corrupt: TOML values in use",
    ),
    (
        "fault_memory_lost",
        "C1061",
        "data_memory_failure",
        0.0,
        0.0,
        False,
        "Stored fault memory missing or corrupt: started empty",
    ),
    ("state_write_failed", "C1061", "performance", 0.0, 10.0, False, "A state file could not be written"),
    (
        "unknown_fault",
        "C1099",
        "component_internal_failure",
        0.0,
        0.5,
        True,
        "A fault key this table does not know",
    ),
)


def _expand() -> tuple[Dtc, ...]:
    out = []
    for pattern, code, ftb, deb, heal, warn, text in _TABLE:
        base = dtc_number(code, FTB[ftb])
        if pattern.endswith(":C"):
            kind = pattern[:-2]
            for i, c in enumerate(CORNERS):
                out.append(
                    Dtc(f"{kind}:{c}", base + (i << 8), f"{kind}_{c}", deb, heal, warn, f"{text}, {c}")
                )
        else:
            out.append(Dtc(pattern, base, pattern, deb, heal, warn, text))
    return tuple(out)


DTCS: tuple[Dtc, ...] = _expand()
DTC_BY_KEY = {d.key: d for d in DTCS}
DTC_BY_NUMBER = {d.number: d for d in DTCS}
UNKNOWN_FAULT = DTC_BY_KEY["unknown_fault"]


def dtc_of_key(key: str) -> Dtc:
    """The DTC of a fault key; a key the table lacks maps to ``unknown_fault`` (never lost)."""
    return DTC_BY_KEY.get(key, UNKNOWN_FAULT)


#: Extended data records of 0x19 0x06: number -> (name, field).
EXTENDED_DATA = {
    0x01: Field("occurrence_counter", "B"),
    0x02: Field("aging_counter", "B"),
}

# --- routines ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Routine:
    rid: int
    name: str
    start_params: tuple[Field, ...]
    results: tuple[Field, ...]
    sessions: tuple[int, ...]
    security: bool
    at_rest: bool
    stoppable: bool
    description: str


#: Longest actuator test.
ACTUATOR_TEST_MAX_S = 10.0
#: The car is at rest while every corner is healthy and every body and wheel speed is under this.
REST_SPEED_MPS = 0.05

ROUTINES: tuple[Routine, ...] = (
    Routine(
        0x0201, "force_failsafe", (), (), BOTH, False, False, False, "Every corner at the fail-safe current"
    ),
    Routine(
        0x0202,
        "release_failsafe",
        (),
        (),
        EXTENDED,
        True,
        False,
        False,
        "End a forced fail-safe (the ECU leaves FailSafe only if nothing else holds it)",
    ),
    Routine(
        0x0203,
        "reset_counters",
        (),
        (),
        EXTENDED,
        True,
        False,
        False,
        "Clear the ECU counters; a latched internal fault clears unless still active",
    ),
    Routine(
        0x0210,
        "actuator_test",
        (
            Field("corner", "B", 1, "", 0, 3),
            Field("current_a", "H", 0.0001, "A", 0.0, CAL_CURRENT_MAX_A),
            Field("duration_s", "H", 0.001, "s", 0.001, ACTUATOR_TEST_MAX_S),
        ),
        (Field("state", "B"), Field("remaining_s", "H", 0.001, "s")),
        EXTENDED,
        False,
        True,
        True,
        "One damper (corner 0..3 = FL, FR, RL, RR) at a current for a time, while the car is at rest; "
        "ends early when the car moves or the session ends. Result state: 0 never run, 1 running, "
        "2 done, 3 stopped, 4 aborted (car moved)",
    ),
)
ROUTINE_BY_ID = {r.rid: r for r in ROUTINES}
ROUTINE_BY_NAME = {r.name: r for r in ROUTINES}
ACTUATOR_STATES = {0: "never run", 1: "running", 2: "done", 3: "stopped", 4: "aborted"}

# --- negative response codes -------------------------------------------------------------------

NRC_NAMES = {
    0x10: "generalReject",
    0x11: "serviceNotSupported",
    0x12: "subFunctionNotSupported",
    0x13: "incorrectMessageLengthOrInvalidFormat",
    0x14: "responseTooLong",
    0x21: "busyRepeatRequest",
    0x22: "conditionsNotCorrect",
    0x24: "requestSequenceError",
    0x31: "requestOutOfRange",
    0x33: "securityAccessDenied",
    0x35: "invalidKey",
    0x36: "exceededNumberOfAttempts",
    0x37: "requiredTimeDelayNotExpired",
    0x78: "requestCorrectlyReceivedResponsePending",
    0x7E: "subFunctionNotSupportedInActiveSession",
    0x7F: "serviceNotSupportedInActiveSession",
}

SERVICE_NAMES = {
    0x10: "DiagnosticSessionControl",
    0x11: "ECUReset",
    0x14: "ClearDiagnosticInformation",
    0x19: "ReadDTCInformation",
    0x22: "ReadDataByIdentifier",
    0x27: "SecurityAccess",
    0x2E: "WriteDataByIdentifier",
    0x31: "RoutineControl",
    0x3E: "TesterPresent",
    0x85: "ControlDTCSetting",
}

#: Sessions in which each service is served (others: serviceNotSupportedInActiveSession).
SERVICE_SESSIONS = {
    0x10: BOTH,
    0x11: BOTH,
    0x14: BOTH,
    0x19: BOTH,
    0x22: BOTH,
    0x27: EXTENDED,
    0x2E: EXTENDED,
    0x31: BOTH,
    0x3E: BOTH,
    0x85: EXTENDED,
}
#: Negative responses not sent to a functionally addressed request (ISO 14229-1 7.5).
NRC_SUPPRESSED_WHEN_FUNCTIONAL = frozenset((0x11, 0x12, 0x31, 0x7E, 0x7F))


def encode_saturated(fields: tuple[Field, ...], values: Iterable[Any]) -> bytes:
    """Like :func:`encode_fields` for live data: numbers clipped to what the field can carry."""
    out = []
    for f, v in zip(fields, values):
        if f.is_text:
            out.append(f.to_raw(v))
            continue
        lo, hi = f.raw_limits()
        x = float(v) if v is not None and v == v else 0.0
        raw = round(x / f.scale) if abs(x / f.scale) < 1e18 else (hi if x > 0 else lo)
        out.append(max(lo, min(hi, raw)))
    return struct.pack(_fmt(fields), *out)
