"""The one codec of the bus: frames to typed values with SI fields, and back.

Every frame layout comes from the DBC through ``cantools``; this module only names the fields.
``encode`` fills in the E2E alive counter and CRC; ``decode`` checks length, CRC and signal
ranges and never raises: a bad frame comes back with a :class:`FrameStatus` saying why.
Counter continuity is the receiver's state: see :class:`can_dbc.e2e.CounterTracker`.

    >>> m = Matrix()
    >>> frame_id, data = m.encode(CornerVelocity(0, 0.12, -0.30), counter=3)
    >>> m.decode(frame_id, data).value
    CornerVelocity(corner=0, body_velocity_mps=0.12, wheel_velocity_mps=-0.3, sensor_status=0)
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

from . import e2e, load_database
from .layout import FrameCodec, Layout, Signals, compile_frame_codec, compile_message, compile_raw_encoder

if TYPE_CHECKING:
    import can
    from cantools.database.can import Message, Signal

CORNERS = ("FL", "FR", "RL", "RR")  # corner index 0..3 = paper's corners 1..4


class FrameStatus(enum.IntEnum):
    OK = 0
    UNKNOWN_ID = 1  # not a frame of this matrix (also extended IDs)
    NOT_DATA = 2  # remote, error or CAN FD frame
    BAD_LENGTH = 3
    BAD_CRC = 4
    BAD_COUNTER = 5  # counter value 15
    OUT_OF_RANGE = 6  # a signal outside its DBC [min, max]


Quad = tuple[float, float, float, float]
Bools4 = tuple[bool, bool, bool, bool]


@dataclass(frozen=True)
class CornerVelocity:
    corner: int
    body_velocity_mps: float
    wheel_velocity_mps: float
    sensor_status: int = 0


@dataclass(frozen=True)
class CornerAccel:
    corner: int
    body_accel_mps2: float
    wheel_accel_mps2: float
    sensor_status: int = 0


@dataclass(frozen=True)
class DamperCommand:
    currents_a: Quad
    mode: int
    #: alive counter of the last sensor frame used; None = none yet, sent as the DBC's NoInput value
    input_counter: int | None = None


@dataclass(frozen=True)
class DriverStatus:
    coil_currents_a: Quad
    supply_voltage_v: float
    state: int


@dataclass(frozen=True)
class DriverFaults:
    open_load: Bools4
    short: Bools4
    over_temp: Bools4
    command_timeout: bool


@dataclass(frozen=True)
class EcuStatus:
    state: int
    corner_stale: Bools4
    corner_invalid: Bools4
    control_law: int
    internal_fault: bool
    tester_failsafe: bool
    rejected_frames: int
    cycle_overruns: int


@dataclass(frozen=True)
class EcuFaults:
    bus_state: int  # BusState value table of the DBC
    corner_fault: tuple[int, int, int, int]  # CornerFault value table of the DBC
    second_ecu: bool
    driver_fault: bool
    missed_cycles: int


@dataclass(frozen=True)
class DiagnosticRequest:
    command: int


@dataclass(frozen=True)
class IsoTpFrame:
    """A frame of a diagnostic message (``MrDiag`` attribute in the DBC): an ISO-TP frame that
    the codec passes through unchanged (no E2E, no signals; the UDS server reads it)."""

    name: str
    data: bytes


class Decoded(NamedTuple):
    status: FrameStatus
    value: Any  # one of the dataclasses above, or None when status is not OK
    counter: int  # alive counter of the frame (-1 when it could not be read)
    name: str  # message name, "" for an unknown ID


# --- field mapping: dataclass <-> signal dict (names only; layout is in the DBC) -------------


def _maker(cls: type) -> Callable[..., Any]:
    """A positional constructor of a frozen dataclass that fills its fields in one step, for the
    decode path (the generated ``__init__`` sets each field through ``object.__setattr__``). The
    value is the same as ``cls(*args)``: equal, same hash, same repr; ``tests/test_codec_e2e.py``
    checks it for every message."""
    names = tuple(f.name for f in dataclass_fields(cls))
    new = object.__new__

    def make(*args: Any) -> Any:
        obj: Any = new(cls)
        obj.__dict__.update(zip(names, args, strict=True))
        return obj

    return make


_CORNER_OF = {f"SNS_{c}_{kind}": i for i, c in enumerate(CORNERS) for kind in ("Velocity", "Accel")}


_make_vel = _maker(CornerVelocity)


def _vel_from(name: str, s: Signals) -> Any:
    return _make_vel(_CORNER_OF[name], s["BodyVelocity_mps"], s["WheelVelocity_mps"], s["SensorStatus"])


def _vel_to(v: CornerVelocity) -> tuple[str, Signals]:
    return f"SNS_{CORNERS[v.corner]}_Velocity", {
        "SensorStatus": v.sensor_status,
        "BodyVelocity_mps": v.body_velocity_mps,
        "WheelVelocity_mps": v.wheel_velocity_mps,
    }


_make_acc = _maker(CornerAccel)


def _acc_from(name: str, s: Signals) -> Any:
    return _make_acc(_CORNER_OF[name], s["BodyAccel_mps2"], s["WheelAccel_mps2"], s["SensorStatus"])


def _acc_to(v: CornerAccel) -> tuple[str, Signals]:
    return f"SNS_{CORNERS[v.corner]}_Accel", {
        "SensorStatus": v.sensor_status,
        "BodyAccel_mps2": v.body_accel_mps2,
        "WheelAccel_mps2": v.wheel_accel_mps2,
    }


_SETPOINTS = tuple(f"CurrentSetpoint{c}_A" for c in CORNERS)
_make_cmd = _maker(DamperCommand)


def _cmd_from(name: str, s: Signals) -> Any:
    fl, fr, rl, rr = _SETPOINTS
    return _make_cmd((s[fl], s[fr], s[rl], s[rr]), s["EcuMode"], s["InputCounterEcho"])


def _cmd_to(v: DamperCommand) -> tuple[str, Signals]:
    d: dict[str, Any] = dict(zip(_SETPOINTS, v.currents_a, strict=True))
    d["EcuMode"] = v.mode
    d["InputCounterEcho"] = v.input_counter  # None: filled in by Matrix.encode (NoInput)
    return "DMP_Command", d


_COILS = tuple(f"CoilCurrent{c}_A" for c in CORNERS)
_make_drv = _maker(DriverStatus)


def _drv_from(name: str, s: Signals) -> Any:
    fl, fr, rl, rr = _COILS
    return _make_drv((s[fl], s[fr], s[rl], s[rr]), s["SupplyVoltage_V"], s["DriverState"])


def _drv_to(v: DriverStatus) -> tuple[str, Signals]:
    d = {f"CoilCurrent{c}_A": v.coil_currents_a[k] for k, c in enumerate(CORNERS)}
    d.update(SupplyVoltage_V=v.supply_voltage_v, DriverState=v.state)
    return "DRV_Status", d


_FAULTS = (("open_load", "OpenLoad"), ("short", "Short"), ("over_temp", "OverTemp"))


def _flags(s: Signals, prefix: str) -> Bools4:
    fl, fr, rl, rr = (bool(s[prefix + c]) for c in CORNERS)
    return (fl, fr, rl, rr)


def _flt_from(name: str, s: Signals) -> Any:
    return DriverFaults(
        _flags(s, "OpenLoad"), _flags(s, "Short"), _flags(s, "OverTemp"), bool(s["CommandTimeout"])
    )


def _flt_to(v: DriverFaults) -> tuple[str, Signals]:
    d = {f"{p}{c}": int(getattr(v, f)[k]) for f, p in _FAULTS for k, c in enumerate(CORNERS)}
    d["CommandTimeout"] = int(v.command_timeout)
    return "DRV_Faults", d


def _ecu_from(name: str, s: Signals) -> Any:
    return EcuStatus(
        s["EcuState"],
        _flags(s, "CornerStale"),
        _flags(s, "CornerInvalid"),
        s["ControlLaw"],
        bool(s["InternalFault"]),
        bool(s["TesterFailSafe"]),
        s["RejectedFrames"],
        s["CycleOverruns"],
    )


def _ecu_to(v: EcuStatus) -> tuple[str, Signals]:
    d = {f"CornerStale{c}": int(v.corner_stale[k]) for k, c in enumerate(CORNERS)}
    d.update({f"CornerInvalid{c}": int(v.corner_invalid[k]) for k, c in enumerate(CORNERS)})
    d.update(
        EcuState=v.state,
        ControlLaw=v.control_law,
        InternalFault=int(v.internal_fault),
        TesterFailSafe=int(v.tester_failsafe),
        RejectedFrames=v.rejected_frames % 65536,
        CycleOverruns=v.cycle_overruns % 65536,
    )
    return "ECU_Status", d


def _efl_from(name: str, s: Signals) -> Any:
    return EcuFaults(
        s["BusState"],
        tuple(s[f"CornerFault{c}"] for c in CORNERS),
        bool(s["SecondEcu"]),
        bool(s["DriverFault"]),
        s["MissedCycles"],
    )


def _efl_to(v: EcuFaults) -> tuple[str, Signals]:
    d = {f"CornerFault{c}": v.corner_fault[k] for k, c in enumerate(CORNERS)}
    d.update(
        BusState=v.bus_state,
        SecondEcu=int(v.second_ecu),
        DriverFault=int(v.driver_fault),
        MissedCycles=v.missed_cycles % 65536,
    )
    return "ECU_Faults", d


def _tst_from(name: str, s: Signals) -> Any:
    return DiagnosticRequest(s["TesterCommand"])


def _tst_to(v: DiagnosticRequest) -> tuple[str, Signals]:
    return "TST_Command", {"TesterCommand": v.command}


_FROM: dict[str, Callable[[str, Signals], Any]] = {
    "DMP_Command": _cmd_from,
    "DRV_Status": _drv_from,
    "DRV_Faults": _flt_from,
    "ECU_Status": _ecu_from,
    "ECU_Faults": _efl_from,
    "TST_Command": _tst_from,
}
for _c in CORNERS:
    _FROM[f"SNS_{_c}_Velocity"] = _vel_from
    _FROM[f"SNS_{_c}_Accel"] = _acc_from
_TO: dict[type, Callable[[Any], tuple[str, Signals]]] = {
    CornerVelocity: _vel_to,
    CornerAccel: _acc_to,
    DamperCommand: _cmd_to,
    DriverStatus: _drv_to,
    DriverFaults: _flt_to,
    EcuStatus: _ecu_to,
    EcuFaults: _efl_to,
    DiagnosticRequest: _tst_to,
}


def _value_fields(name: str) -> tuple[type, dict[str, str]] | None:
    """The typed value of a frame as its class and field -> expression over the message's
    signals (``{Signal}``), for the decode generated per message
    (:func:`can_dbc.layout.compile_frame_codec`): the same values as the ``_FROM`` functions give
    (``tests/test_codec_layout.py``). None: the value is built by its ``_FROM`` function."""
    if name in _CORNER_OF:
        corner = repr(_CORNER_OF[name])
        if name.endswith("_Velocity"):
            return CornerVelocity, {
                "corner": corner,
                "body_velocity_mps": "{BodyVelocity_mps}",
                "wheel_velocity_mps": "{WheelVelocity_mps}",
                "sensor_status": "{SensorStatus}",
            }
        return CornerAccel, {
            "corner": corner,
            "body_accel_mps2": "{BodyAccel_mps2}",
            "wheel_accel_mps2": "{WheelAccel_mps2}",
            "sensor_status": "{SensorStatus}",
        }
    if name == "DMP_Command":
        return DamperCommand, {
            "currents_a": "(" + ", ".join("{" + s + "}" for s in _SETPOINTS) + ")",
            "mode": "{EcuMode}",
            "input_counter": "{InputCounterEcho}",
        }
    if name == "DRV_Status":
        return DriverStatus, {
            "coil_currents_a": "(" + ", ".join("{" + s + "}" for s in _COILS) + ")",
            "supply_voltage_v": "{SupplyVoltage_V}",
            "state": "{DriverState}",
        }
    if name == "DRV_Faults":
        d = {f: "(" + ", ".join("bool({" + p + c + "})" for c in CORNERS) + ")" for f, p in _FAULTS}
        d["command_timeout"] = "bool({CommandTimeout})"
        return DriverFaults, d
    if name == "ECU_Status":
        return EcuStatus, {
            "state": "{EcuState}",
            "corner_stale": "(" + ", ".join("bool({CornerStale" + c + "})" for c in CORNERS) + ")",
            "corner_invalid": "(" + ", ".join("bool({CornerInvalid" + c + "})" for c in CORNERS) + ")",
            "control_law": "{ControlLaw}",
            "internal_fault": "bool({InternalFault})",
            "tester_failsafe": "bool({TesterFailSafe})",
            "rejected_frames": "{RejectedFrames}",
            "cycle_overruns": "{CycleOverruns}",
        }
    if name == "ECU_Faults":
        return EcuFaults, {
            "bus_state": "{BusState}",
            "corner_fault": "(" + ", ".join("{CornerFault" + c + "}" for c in CORNERS) + ")",
            "second_ecu": "bool({SecondEcu})",
            "driver_fault": "bool({DriverFault})",
            "missed_cycles": "{MissedCycles}",
        }
    if name == "TST_Command":
        return DiagnosticRequest, {"command": "{TesterCommand}"}
    return None


def _value_signals(name: str, no_input: int) -> tuple[tuple[str, ...], dict[str, str]] | None:
    """The signals of a frame as expressions over its typed value ``v`` (the same signals as
    the ``_TO`` functions give), with lines that send a value of an unusual shape (a quad that
    is not a tuple of four) to the general path: for the encode generated per message. ``no_input``: the DBC's InputCounterEcho for a command before any input."""
    if name in _CORNER_OF:
        if name.endswith("_Velocity"):
            return (), {
                "SensorStatus": "v.sensor_status",
                "BodyVelocity_mps": "v.body_velocity_mps",
                "WheelVelocity_mps": "v.wheel_velocity_mps",
            }
        return (), {
            "SensorStatus": "v.sensor_status",
            "BodyAccel_mps2": "v.body_accel_mps2",
            "WheelAccel_mps2": "v.wheel_accel_mps2",
        }

    def quads(*fields: str) -> tuple[str, ...]:
        lines: list[str] = []
        for k, f in enumerate(fields):
            lines += [
                f"    q{k} = v.{f}",
                f"    if type(q{k}) is not tuple or len(q{k}) != 4:",
                "        return None",
            ]
        return tuple(lines)

    if name == "DMP_Command":
        d = {sig: f"q0[{k}]" for k, sig in enumerate(_SETPOINTS)}
        d["EcuMode"] = "v.mode"
        d["InputCounterEcho"] = f"({no_input!r} if v.input_counter is None else v.input_counter)"
        return quads("currents_a"), d
    if name == "DRV_Status":
        d = {sig: f"q0[{k}]" for k, sig in enumerate(_COILS)}
        d.update(SupplyVoltage_V="v.supply_voltage_v", DriverState="v.state")
        return quads("coil_currents_a"), d
    if name == "DRV_Faults":
        d = {f"{p}{c}": f"int(q{j}[{k}])" for j, (_, p) in enumerate(_FAULTS) for k, c in enumerate(CORNERS)}
        d["CommandTimeout"] = "int(v.command_timeout)"
        return quads(*(f for f, _ in _FAULTS)), d
    if name == "ECU_Status":
        d = {f"CornerStale{c}": f"int(q0[{k}])" for k, c in enumerate(CORNERS)}
        d.update({f"CornerInvalid{c}": f"int(q1[{k}])" for k, c in enumerate(CORNERS)})
        d.update(
            EcuState="v.state",
            ControlLaw="v.control_law",
            InternalFault="int(v.internal_fault)",
            TesterFailSafe="int(v.tester_failsafe)",
            RejectedFrames="v.rejected_frames % 65536",
            CycleOverruns="v.cycle_overruns % 65536",
        )
        return quads("corner_stale", "corner_invalid"), d
    if name == "ECU_Faults":
        d = {f"CornerFault{c}": f"q0[{k}]" for k, c in enumerate(CORNERS)}
        d.update(
            BusState="v.bus_state",
            SecondEcu="int(v.second_ecu)",
            DriverFault="int(v.driver_fault)",
            MissedCycles="v.missed_cycles % 65536",
        )
        return quads("corner_fault"), d
    if name == "TST_Command":
        return (), {"TesterCommand": "v.command"}
    return None


_E2E_FIELDS = (
    "Crc",
    "AliveCounter",
    e2e.CRC_BYTE,
    e2e.COUNTER_BYTE,
    e2e.COUNTER_MASK,
    e2e.COUNTER_INVALID,
    e2e.COUNTER_MODULO,
)


_F4 = (False, False, False, False)
#: One value of every message, for the self-test of a loaded DBC (exactly representable values).
_SAMPLES = tuple(
    [CornerVelocity(c, 0.5, -0.25, 0) for c in range(4)]
    + [CornerAccel(c, 1.5, -20.0, 0) for c in range(4)]
    + [
        DamperCommand((0.0, 0.125, 0.25, 0.5), 1, 3),
        DriverStatus((0.0, 0.125, 0.25, 0.5), 12.0, 1),
        DriverFaults((True, False, False, False), _F4, _F4, False),
        EcuStatus(1, _F4, (False, True, False, False), 0, False, False, 7, 2),
        EcuFaults(3, (0, 1, 5, 11), True, False, 9),
        DiagnosticRequest(1),
    ]
)


class _Entry(NamedTuple):
    message: Message
    data_id: int
    id_crc: int  # CRC over the data ID alone, the start of every frame's CRC
    limits: tuple[tuple[str, float, float], ...]  # (signal, min, max) checked on encode
    rx_limits: tuple[tuple[str, float, float], ...]  # those a raw value can exceed: checked on decode
    from_signals: Callable[[str, Signals], Any]
    layout: Layout | None  # compiled unpack/pack (None: cantools' general codec)
    name: str
    length: int
    frame: FrameCodec | None  # the whole frame path generated from the layout (None: step by step)


_E2E_SIGNALS = ("Crc", "AliveCounter")  # filled in by encode, checked by CRC and counter rules


def _raw_range(s: Any) -> tuple[float, float]:
    """Physical values the signal's raw bits can carry."""
    lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (0, (1 << s.length) - 1)
    a, b = lo * s.scale + s.offset, hi * s.scale + s.offset
    return min(a, b), max(a, b)


class Matrix:
    """The DBC loaded once, with per-frame E2E data IDs and range limits."""

    def __init__(self, path: str | Path | None = None) -> None:
        """Load and check a DBC. A file this codec cannot serve (unreadable, not a DBC, a message
        or signal missing or different) raises ``ValueError`` with a one-line reason."""
        where = str(path) if path else "the project's DBC"
        try:
            self.db = load_database(path)
        except OSError as exc:
            raise ValueError(f"{where}: cannot read: {exc.strerror or exc}") from None
        except Exception as exc:  # cantools raises its own parse errors
            raise ValueError(
                f"{where}: not a valid DBC: {str(exc).splitlines()[0] if str(exc) else exc!r}"
            ) from None
        self._by_id: dict[int, _Entry] = {}
        self._by_name: dict[str, _Entry] = {}
        self._raw_by_id: dict[int, Any] = {}
        self._diag: dict[str, int] = {}  # MrDiag role -> frame ID
        no_input = _no_input_of(self.db)
        value_encoders: dict[str, tuple[int, Callable[[Any, int], bytes | None]]] = {}
        for msg in self.db.messages:
            attrs = msg.dbc.attributes if msg.dbc else {}
            role = str(attrs["MrDiag"].value) if "MrDiag" in attrs else ""
            if role:  # an ISO-TP carrier: passed through raw, no E2E
                if role in self._diag:
                    raise ValueError(f"{where}: two messages have MrDiag {role!r}")
                self._diag[role] = msg.frame_id
                self._raw_by_id[msg.frame_id] = msg
                continue
            if msg.name not in _FROM:
                raise ValueError(f"{where}: message {msg.name} is not one of this matrix's")
            if "E2EDataId" not in attrs:
                raise ValueError(f"{where}: message {msg.name} has no E2EDataId attribute")
            limits = tuple(
                (s.name, s.minimum, s.maximum)
                for s in msg.signals
                if s.minimum is not None and s.maximum is not None and s.name not in _E2E_SIGNALS
            )
            rx_limits = tuple(
                (name, lo, hi)
                for name, lo, hi in limits
                if not (
                    lo <= _raw_range(msg.get_signal_by_name(name))[0] + 1e-9
                    and _raw_range(msg.get_signal_by_name(name))[1] <= hi + 1e-9
                )
            )
            data_id = int(attrs["E2EDataId"].value)
            id_crc = e2e.data_id_crc(data_id)
            layout = compile_message(msg)
            frame = None
            if layout is not None and 2 <= msg.length <= 64:
                frame = compile_frame_codec(
                    msg.name,
                    layout,
                    id_crc=id_crc,
                    crc=_frame_crc(msg.length),
                    e2e_fields=_E2E_FIELDS,
                    rx_limits=rx_limits,
                    limits=limits,
                    decoded=Decoded,
                    status=FrameStatus,
                    value=_value_fields(msg.name),
                    from_signals=_FROM[msg.name],
                    value_in=None if no_input is None else _value_signals(msg.name, no_input),
                )
                if frame is not None and frame.encode_value is not None:
                    value_encoders[msg.name] = (msg.frame_id, frame.encode_value)
            entry = _Entry(
                msg, data_id, id_crc, limits, rx_limits, _FROM[msg.name], layout, msg.name, msg.length, frame
            )
            self._by_id[msg.frame_id] = entry
            self._by_name[msg.name] = entry
        #: frame ID -> (length, generated decode) of the messages with a whole generated frame path
        self._frame_decode: dict[int, tuple[int, Callable[[Any], Decoded]]] = {
            fid: (e.length, e.frame.decode) for fid, e in self._by_id.items() if e.frame is not None
        }
        self._value_encoders = _value_dispatch(value_encoders)
        self._self_test(where)

    def _self_test(self, where: str) -> None:
        """Every typed value must go through this DBC and come back: names, signals, E2E layout."""
        missing = sorted(set(_FROM) - set(self._by_name))
        if missing:
            raise ValueError(
                f"{where}: message {missing[0]} is missing"
                + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
            )
        try:
            self.no_input_counter  # noqa: B018 - the sentinel a command before any input carries
        except KeyError as exc:
            raise ValueError(f"{where}: {exc.args[0]} (the sentinel of a command before any input)") from None
        for value in _SAMPLES:
            name = _TO[type(value)](value)[0]
            try:
                frame_id, data = self.encode(value, 3)
                d = self.decode(frame_id, data)
            except (KeyError, ValueError, TypeError, AttributeError) as exc:
                raise ValueError(
                    f"{where}: message {name} does not match the codec ({type(exc).__name__}: {exc})"
                ) from None
            if d.status is not FrameStatus.OK or d.value != value or d.counter != 3:
                raise ValueError(
                    f"{where}: message {name} does not round-trip ({d.status.name}); "
                    f"its layout differs from what the codec expects"
                )

    # -- queries ---------------------------------------------------------------------------
    def message(self, name: str) -> Message:
        return self._by_name[name].message

    def data_id(self, name: str) -> int:
        return self._by_name[name].data_id

    def frame_id(self, name: str) -> int:
        entry = self._by_name.get(name)
        if entry is None:
            for m in self._raw_by_id.values():
                if m.name == name:
                    return int(m.frame_id)
            raise KeyError(name)
        return int(entry.message.frame_id)

    def diag_id(self, role: str) -> int:
        """Frame ID of the diagnostic message with ``MrDiag`` = ``role`` (PhysicalRequest,
        FunctionalRequest, Response); KeyError when the matrix has none."""
        return self._diag[role]

    def min_spacing_s(self, name: str) -> float | None:
        """An event message's GenMsgDelayTime: the least time between two of its frames."""
        for m in (*self._raw_by_id.values(), *(e.message for e in self._by_name.values())):
            if m.name == name:
                a = (m.dbc.attributes if m.dbc else {}).get("GenMsgDelayTime")
                return float(a.value) / 1000.0 if a is not None and a.value else None
        raise KeyError(name)

    def signal(self, message_name: str, signal_name: str) -> Signal:
        return self._by_name[message_name].message.get_signal_by_name(signal_name)

    def value_of(self, message_name: str, signal_name: str, label: str) -> int:
        """The raw value that the signal's value table gives ``label`` (KeyError when absent)."""
        choices: dict[int, Any] = dict(self.signal(message_name, signal_name).choices or {})
        for raw, text in choices.items():
            if str(text) == label:
                return int(raw)
        raise KeyError(f"{message_name}.{signal_name} has no value {label!r}")

    def value_table(self, message_name: str, signal_name: str) -> dict[str, int]:
        """The signal's value table as label -> raw value."""
        choices: dict[int, Any] = dict(self.signal(message_name, signal_name).choices or {})
        return {str(text): int(raw) for raw, text in choices.items()}

    def attribute(self, name: str, attribute: str) -> Any:
        """The value of a message attribute of the DBC (its BA_DEF_DEF_ default when the
        message does not set it), None when the DBC does not define the attribute."""
        msg = self._by_name[name].message
        attrs = msg.dbc.attributes if msg.dbc else {}
        if attribute in attrs:
            return attrs[attribute].value
        defn = self.db.dbc.attribute_definitions.get(attribute) if self.db.dbc else None
        return None if defn is None else defn.default_value

    def start_delay_s(self, name: str) -> float:
        """A cyclic message's GenMsgStartDelayTime (ms): how long after the sender's first cycle
        its first frame goes out, which fixes its phase against the sender's other cyclic frames.
        0 when the DBC gives none."""
        ms = self.attribute(name, "GenMsgStartDelayTime")
        return int(ms) / 1000.0 if ms else 0.0

    def rx_timeout_s(self, name: str) -> float | None:
        """The receiver's timeout of a message (attribute MrRxTimeoutTime, ms): for DMP_Command,
        the time after which the damper driver falls to 0 A. None when the DBC gives none."""
        ms = self.attribute(name, "MrRxTimeoutTime")
        return int(ms) / 1000.0 if ms else None

    @property
    def no_input_counter(self) -> int:
        """InputCounterEcho of a command computed before any sensor frame was accepted (NoInput)."""
        return self.value_of("DMP_Command", "InputCounterEcho", "NoInput")

    def cycle_time_s(self, name: str) -> float | None:
        ms = self._by_name[name].message.cycle_time
        return ms / 1000.0 if ms else None

    # -- encode ----------------------------------------------------------------------------
    def encode(self, value: Any, counter: int) -> tuple[int, bytes]:
        """(frame ID, payload) of a typed value, with alive counter and CRC filled in.

        Raises ``ValueError`` for a value outside the DBC range of its signal: the sender
        must limit its outputs before encoding (a wrapped raw value would be worse). An
        :class:`IsoTpFrame` goes out as it is (``counter`` unused)."""
        fast = self._value_encoders.get(type(value))
        if fast is not None:
            out = fast(value, counter)
            if out is not None:
                return out
        return self._encode_general(value, counter)

    def _encode_general(self, value: Any, counter: int) -> tuple[int, bytes]:
        """:meth:`encode` step by step: the value's signals as a dict, limits, pack, E2E."""
        if type(value) is IsoTpFrame:
            fid = self.frame_id(value.name)
            if not 1 <= len(value.data) <= self._raw_by_id[fid].length:
                raise ValueError(
                    f"{value.name}: 1..{self._raw_by_id[fid].length} bytes, got {len(value.data)}"
                )
            return fid, bytes(value.data)
        name, signals = _TO[type(value)](value)
        entry = self._by_name[name]
        if signals.get("InputCounterEcho", 0) is None:
            signals["InputCounterEcho"] = self.no_input_counter
        signals["Crc"] = 0
        signals["AliveCounter"] = counter % e2e.COUNTER_MODULO
        for sig, lo, hi in entry.limits:
            x = signals[sig]
            if not lo <= x <= hi:  # also rejects NaN
                raise ValueError(f"{name}.{sig} = {x!r} is outside [{lo}, {hi}]")
        frame = entry.frame
        if frame is not None:
            return entry.message.frame_id, frame.encode(signals, counter)
        layout = entry.layout
        if layout is not None:
            payload = bytearray(layout.pack(signals))
        else:
            payload = bytearray(entry.message.encode(signals, scaling=True, strict=False))
        e2e.protect(payload, entry.data_id, counter, entry.id_crc)
        return entry.message.frame_id, bytes(payload)

    def raw_encoder(self, name: str, signals: tuple[str, ...]) -> Callable[..., bytes]:
        """``encode(counter, *raw)``: the payload of message ``name`` from the raw (integer)
        values of ``signals``, in that order: every signal of the message but its CRC and alive
        counter. Each raw value is checked against the raw values its DBC limits allow
        (``ValueError`` outside, as :meth:`encode` refuses a physical value outside them), then
        the alive counter and the CRC go in: the bytes :meth:`encode` gives for the physical values
        ``raw * scale + offset``. For a sender whose output stage already works in the signal's
        raw units (the ECU's setpoints, in LSBs): no round trip through floats, no value object.
        ``ValueError`` when ``signals`` does not name each of those signals once."""
        entry = self._by_name[name]
        msg = entry.message
        others = {s.name for s in msg.signals} - set(_E2E_SIGNALS)
        if len(signals) != len(set(signals)) or set(signals) != others:
            raise ValueError(
                f"{name}: a raw encoder takes each of {', '.join(sorted(others))} once, got {', '.join(signals)}"
            )
        limits = {sig: (lo, hi) for sig, lo, hi in entry.limits}
        layout = entry.layout
        fast = None
        if layout is not None and 2 <= entry.length <= 64:
            fast = compile_raw_encoder(
                name,
                layout,
                tuple(signals),
                id_crc=entry.id_crc,
                crc=_frame_crc(entry.length),
                e2e_fields=_E2E_FIELDS,
                limits=limits,
            )
        if fast is not None:
            return fast
        # the general path: a message the layout compiler does not cover
        conv = tuple((sig, msg.get_signal_by_name(sig)) for sig in signals)

        def encode(counter: int, *raw: int) -> bytes:
            values: dict[str, Any] = {}
            for (sig, s), r in zip(conv, raw, strict=True):
                x = values[sig] = r * s.scale + s.offset
                lim = limits.get(sig)
                if lim is not None and not lim[0] - 1e-9 <= x <= lim[1] + 1e-9:
                    raise ValueError(
                        f"{name}.{sig}: raw value {r!r} is outside its limits [{lim[0]}, {lim[1]}]"
                    )
            values["Crc"] = 0
            values["AliveCounter"] = counter % e2e.COUNTER_MODULO
            payload = bytearray(msg.encode(values, scaling=True, strict=False))
            e2e.protect(payload, entry.data_id, counter, entry.id_crc)
            return bytes(payload)

        return encode

    def message_for(self, value: Any, counter: int, timestamp: float = 0.0) -> can.Message:
        """A ``can.Message`` carrying ``value``."""
        frame_id, data = self.encode(value, counter)
        return self.frame(frame_id, data, timestamp)

    @staticmethod
    def frame(frame_id: int, data: bytes, timestamp: float = 0.0) -> can.Message:
        """A ``can.Message`` (11-bit ID, classic CAN) of a payload this codec encoded."""
        cls: type[can.Message] = _MESSAGE if _MESSAGE is not None else _can_message()
        if _POSITIONAL:  # keyword arguments cost a third of the message's construction
            return cls(timestamp, frame_id, False, False, False, None, None, data)
        return cls(arbitration_id=frame_id, data=data, is_extended_id=False, timestamp=timestamp)

    # -- decode ----------------------------------------------------------------------------
    def decode(
        self,
        frame_id: int,
        data: Any,
        *,
        is_extended_id: bool = False,
        is_remote_frame: bool = False,
        is_error_frame: bool = False,
        is_fd: bool = False,
    ) -> Decoded:
        """Check and decode one frame. Never raises."""
        if is_error_frame or is_remote_frame or is_fd:
            return Decoded(FrameStatus.NOT_DATA, None, -1, "")
        entry = None if is_extended_id else self._by_id.get(frame_id)
        if entry is None:
            return self._decode_raw(frame_id, data, is_extended_id)
        return self._decode(entry, data)

    def _decode_raw(self, frame_id: int, data: Any, is_extended_id: bool) -> Decoded:
        """A diagnostic (ISO-TP) frame passed through as it is, or UNKNOWN_ID."""
        raw = None if is_extended_id else self._raw_by_id.get(frame_id)
        if raw is None:
            return Decoded(FrameStatus.UNKNOWN_ID, None, -1, "")
        try:
            payload = bytes(data)
        except (TypeError, ValueError):
            return Decoded(FrameStatus.BAD_LENGTH, None, -1, raw.name)
        if not 1 <= len(payload) <= raw.length:
            return Decoded(FrameStatus.BAD_LENGTH, None, -1, raw.name)
        return Decoded(FrameStatus.OK, IsoTpFrame(raw.name, payload), -1, raw.name)

    def _decode(self, entry: _Entry, data: Any) -> Decoded:
        name = entry.name
        if type(data) is bytearray or type(data) is bytes:
            payload = data  # read, never kept: the value holds numbers only
        else:
            try:
                payload = bytes(data)
            except (TypeError, ValueError):
                return Decoded(FrameStatus.BAD_LENGTH, None, -1, name)
        if len(payload) != entry.length:
            return Decoded(FrameStatus.BAD_LENGTH, None, -1, name)
        frame = entry.frame
        if frame is not None:
            decoded: Decoded = frame.decode(payload)
            return decoded
        counter = e2e.counter_of(payload)
        if payload[0] != e2e.frame_crc(entry.data_id, payload, entry.id_crc):
            return Decoded(FrameStatus.BAD_CRC, None, counter, name)
        if counter == e2e.COUNTER_INVALID:
            return Decoded(FrameStatus.BAD_COUNTER, None, counter, name)
        layout = entry.layout
        signals: Signals
        if layout is not None:
            signals = layout.unpack(payload)
        else:
            # a message without multiplexed containers decodes to a signal dict
            signals = cast(Signals, entry.message.decode(bytes(payload), decode_choices=False, scaling=True))
        for sig, lo, hi in entry.rx_limits:  # values from integers: finite; only these can stray
            if not lo - 1e-9 <= signals[sig] <= hi + 1e-9:
                return Decoded(FrameStatus.OUT_OF_RANGE, None, counter, name)
        return Decoded(FrameStatus.OK, entry.from_signals(name, signals), counter, name)

    def decode_message(self, msg: Any) -> Decoded:
        """Check and decode a ``can.Message`` (or anything with its attributes). Never raises."""
        try:
            if msg.is_error_frame or msg.is_remote_frame or getattr(msg, "is_fd", False):
                return Decoded(FrameStatus.NOT_DATA, None, -1, "")
            ext = msg.is_extended_id
            if not ext:
                fast = self._frame_decode.get(msg.arbitration_id)
                if fast is not None:
                    data = msg.data
                    if type(data) is bytearray and len(data) == fast[0]:
                        return fast[1](data)  # the usual frame: _decode's first steps, inlined
            entry = None if ext else self._by_id.get(msg.arbitration_id)
            if entry is None:
                return self._decode_raw(msg.arbitration_id, msg.data, ext)
            return self._decode(entry, msg.data)
        except Exception:  # a foreign object with odd attributes: still a dropped frame, not a crash
            return Decoded(FrameStatus.NOT_DATA, None, -1, "")


def _no_input_of(db: Any) -> int | None:
    """The DBC's InputCounterEcho value NoInput, None when it has none (the self-test says so)."""
    for m in db.messages:
        if m.name == "DMP_Command":
            for s in m.signals:
                if s.name == "InputCounterEcho":
                    for raw, text in (s.choices or {}).items():
                        if str(text) == "NoInput":
                            return int(raw)
    return None


_ValueEncoder = Callable[[Any, int], "tuple[int, bytes] | None"]


def _value_dispatch(
    by_name: dict[str, tuple[int, Callable[[Any, int], bytes | None]]],
) -> dict[type, _ValueEncoder]:
    """Per value type, the generated encode of its message (sensor values by their corner):
    (frame ID, payload), or None for a value the general path must take (an unusual shape, a
    corner that is not 0..3)."""
    out: dict[type, _ValueEncoder] = {}
    corners: tuple[tuple[type, str], ...] = ((CornerVelocity, "Velocity"), (CornerAccel, "Accel"))
    for cls, kind in corners:
        table = {k: by_name[f"SNS_{c}_{kind}"] for k, c in enumerate(CORNERS) if f"SNS_{c}_{kind}" in by_name}
        if len(table) == len(CORNERS):

            def by_corner(v: Any, counter: int, table: dict[int, Any] = table) -> tuple[int, bytes] | None:
                corner = v.corner
                hit = table.get(corner) if type(corner) is int else None
                if hit is None:
                    return None
                payload = hit[1](v, counter)
                return None if payload is None else (hit[0], payload)

            out[cls] = by_corner
    singles: tuple[tuple[type, str], ...] = (
        (DamperCommand, "DMP_Command"),
        (DriverStatus, "DRV_Status"),
        (DriverFaults, "DRV_Faults"),
        (EcuStatus, "ECU_Status"),
        (EcuFaults, "ECU_Faults"),
        (DiagnosticRequest, "TST_Command"),
    )
    for value_type, name in singles:
        if name in by_name:
            fid, fn = by_name[name]

            def one(v: Any, counter: int, fid: int = fid, fn: Any = fn) -> tuple[int, bytes] | None:
                payload = fn(v, counter)
                return None if payload is None else (fid, payload)

            out[value_type] = one
    return out


_FRAME_CRC: dict[int, Callable[[Any, int], int]] = {}


def _frame_crc(length: int) -> Callable[[Any, int], int]:
    """The unrolled frame CRC for one payload length (shared by the messages of that length)."""
    fn = _FRAME_CRC.get(length)
    if fn is None:
        fn = _FRAME_CRC[length] = e2e.compile_frame_crc(length)
    return fn


_MESSAGE: Any = None
#: ``can.Message``'s first parameters, in the order :meth:`Matrix.frame` passes them by position
MESSAGE_PARAMETERS = (
    "timestamp",
    "arbitration_id",
    "is_extended_id",
    "is_remote_frame",
    "is_error_frame",
    "channel",
    "dlc",
    "data",
)
_POSITIONAL = False


def _can_message() -> Any:
    """``can.Message``, imported on first use (the codec itself needs no python-can); whether its
    constructor takes :data:`MESSAGE_PARAMETERS` in that order (else :meth:`Matrix.frame` names them)."""
    global _MESSAGE, _POSITIONAL
    if _MESSAGE is None:
        import inspect

        from can import Message

        try:
            names = tuple(inspect.signature(Message.__init__).parameters)[1 : 1 + len(MESSAGE_PARAMETERS)]
        except (TypeError, ValueError):
            names = ()
        _POSITIONAL = names == MESSAGE_PARAMETERS
        _MESSAGE = Message
    return _MESSAGE


_DEFAULT: Matrix | None = None


def default_matrix() -> Matrix:
    """The matrix of this process: the project's DBC, loaded once, unless
    :func:`use_matrix` chose another."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Matrix()
    return _DEFAULT


def use_matrix(matrix: Matrix) -> None:
    """Make ``matrix`` (e.g. ``Matrix("vehicle.dbc")``, already checked) the matrix of this process."""
    global _DEFAULT
    _DEFAULT = matrix
