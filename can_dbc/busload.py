"""Worst-case bus load of the matrix, computed from the DBC (vcan has no bitrate to observe).

Classic CAN, 11-bit identifier, n data bytes: 8n + 47 bits on the wire counting the 3-bit
interframe space, plus at most floor((34 + 8n - 1) / 4) stuff bits (the 34 stuffable header
bits and the data field; CRC delimiter, ACK, EOF and IFS are not stuffed). 8 bytes: 135 bits.

Rates: a cyclic message at ``GenMsgCycleTime``; an event message at most once per
``GenMsgDelayTime``. Messages sharing an ``MrAltGroup`` are alternatives (a corner sensor sends
either its velocity frame or its accelerometer frame): only the heaviest of a group counts.
``control_rate_hz`` rescales every message whose cycle equals the DBC's control cycle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cantools.database.can import Database, Message

#: The usual ceiling for sustained load on classic CAN (rule of thumb).
BUSLOAD_LIMIT = 0.70


def frame_bits_worst_case(dlc: int) -> int:
    """Bits on the wire of a classic 11-bit-ID data frame of ``dlc`` bytes, worst-case stuffing."""
    if not 0 <= dlc <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {dlc}")
    return 8 * dlc + 47 + (34 + 8 * dlc - 1) // 4


@dataclass(frozen=True)
class MessageLoad:
    name: str
    dlc: int
    bits: int
    rate_hz: float
    counted: bool  # False for the lighter alternatives of an MrAltGroup

    @property
    def bits_per_s(self) -> float:
        return self.bits * self.rate_hz


@dataclass(frozen=True)
class BusLoad:
    bitrate_bps: int
    control_rate_hz: float
    messages: tuple[MessageLoad, ...]

    @property
    def bits_per_s(self) -> float:
        return sum(m.bits_per_s for m in self.messages if m.counted)

    @property
    def load(self) -> float:
        return self.bits_per_s / self.bitrate_bps

    def table(self) -> str:
        rows = [f"{'message':<22} {'DLC':>3} {'bits':>5} {'rate/Hz':>8} {'kbit/s':>8}  counted"]
        for m in self.messages:
            rows.append(
                f"{m.name:<22} {m.dlc:>3} {m.bits:>5} {m.rate_hz:>8.1f} {m.bits_per_s / 1000:>8.2f}  "
                f"{'yes' if m.counted else 'no (alternative)'}"
            )
        rows.append(
            f"worst-case load {self.load * 100:.1f} % of {self.bitrate_bps / 1000:g} kbit/s "
            f"at a {self.control_rate_hz:g} Hz control rate (limit {BUSLOAD_LIMIT * 100:.0f} %)"
        )
        return "\n".join(rows)


def _attr(msg: Message, name: str, default: Any = None) -> Any:
    a = (msg.dbc.attributes if msg.dbc else {}).get(name)
    return a.value if a is not None else default


def control_cycle_ms(db: Database) -> int:
    """The control cycle of the matrix: the cycle time of the damper command frame."""
    cycle = db.get_message_by_name("DMP_Command").cycle_time
    if cycle is None:
        raise ValueError("DMP_Command has no cycle time in the matrix")
    return int(cycle)


def bitrate_of(db: Database) -> int:
    a = db.dbc.attributes.get("Baudrate") if db.dbc else None
    return int(a.value) if a is not None else 500_000


def compute(db: Database, bitrate_bps: int | None = None, control_rate_hz: float | None = None) -> BusLoad:
    """Worst-case load of the cyclic and rate-limited event traffic of ``db``."""
    bitrate = int(bitrate_bps or bitrate_of(db))
    base_ms = control_cycle_ms(db)
    rate_ctl = float(control_rate_hz or 1000.0 / base_ms)
    loads = []
    for msg in db.messages:
        period_ms = msg.cycle_time or _attr(msg, "GenMsgDelayTime", 0)
        if not period_ms:
            continue
        rate = rate_ctl if msg.cycle_time == base_ms else 1000.0 / period_ms
        loads.append((msg, MessageLoad(msg.name, msg.length, frame_bits_worst_case(msg.length), rate, True)))
    # keep only the heaviest member of each alternative group
    heaviest: dict[str, str] = {}
    for msg, ml in loads:
        group = _attr(msg, "MrAltGroup", "")
        if group:
            cur = heaviest.get(group)
            if cur is None or ml.bits_per_s > next(x.bits_per_s for m, x in loads if m.name == cur):
                heaviest[group] = msg.name
    out = []
    for msg, ml in loads:
        group = _attr(msg, "MrAltGroup", "")
        counted = not group or heaviest[group] == msg.name
        out.append(MessageLoad(ml.name, ml.dlc, ml.bits, ml.rate_hz, counted))
    return BusLoad(bitrate, rate_ctl, tuple(out))
