"""Frame layouts compiled from the DBC: unpack and pack as integer shifts and masks.

``cantools`` interprets a message's signal list on every call (bitstruct formats, dicts, a
conversion object per signal). The layouts of this matrix are simple (little-endian integer
signals, no multiplexing), so at load time each message is turned into a tuple of
(name, shift, mask, sign bit, scale, offset) rows; a frame is then one ``int.from_bytes`` and one
shift-and-mask per signal. The scaling follows cantools' own conversions exactly (integer
arithmetic where the DBC's factor and offset are integers, ``round`` on the way back), and
``tests/test_codec_layout.py`` checks both directions bit for bit against cantools on random
frames of every message. A message this compiler does not cover (big-endian, float or
multiplexed signals) is left to cantools: :func:`compile_message` returns None for it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from cantools.database.conversion import (
    IdentityConversion,
    LinearConversion,
    LinearIntegerConversion,
    NamedSignalConversion,
)

#: name -> physical value (int or float, as cantools gives it)
Signals = dict[str, Any]
#: physical -> raw, as cantools rounds it (an int for every conversion this module compiles)
ToRaw = Callable[[float], int | float]
Unpack = Callable[[bytes], Signals]
Pack = Callable[[Signals], bytes]


class SignalLayout(NamedTuple):
    name: str
    start: int  # bit position of the LSB in the little-endian payload integer
    mask: int  # (1 << length) - 1
    sign_bit: int  # 1 << (length - 1) for a signed signal, 0 for an unsigned one
    scale: float
    offset: float
    to_raw: ToRaw
    kind: str  # "identity", "integer" or "linear": which cantools conversion


class Layout(NamedTuple):
    length: int  # payload bytes
    signals: tuple[SignalLayout, ...]
    unpack: Unpack
    pack: Pack


def _numeric(conv: Any) -> Any:
    """The numeric conversion under a value table (decode_choices=False uses only that)."""
    if isinstance(conv, NamedSignalConversion):
        return getattr(conv, "_conversion", None)
    return conv


def _to_raw_of(conv: Any) -> ToRaw | None:
    if isinstance(conv, IdentityConversion) and not conv.is_float:
        return round
    if isinstance(conv, LinearIntegerConversion | LinearConversion) and not conv.is_float:
        return conv.numeric_scaled_to_raw  # cantools' own rounding, so both agree to the bit
    return None


def compile_message(message: Any) -> Layout | None:
    """The compiled layout of a cantools message, or None if it needs cantools' general codec."""
    if message.is_multiplexed() or message.is_container:
        return None
    rows = []
    for s in message.signals:
        conv = _numeric(s.conversion)
        to_raw = _to_raw_of(conv)
        if s.byte_order != "little_endian" or s.is_float or to_raw is None:
            return None
        mask = (1 << s.length) - 1
        rows.append(
            SignalLayout(
                s.name,
                s.start,
                mask,
                (1 << (s.length - 1)) if s.is_signed else 0,
                conv.scale,
                conv.offset,
                to_raw,
                "linear"
                if isinstance(conv, LinearConversion)
                else "identity"
                if to_raw is round
                else "integer",
            )
        )
    signals = tuple(rows)
    unpack, pack = _generate(message.name, message.length, signals)
    return Layout(message.length, signals, unpack, pack)


def _generate(name: str, length: int, rows: tuple[SignalLayout, ...]) -> tuple[Unpack, Pack]:
    """Straight-line unpack and pack functions for one message, as Python source compiled once
    (the way ``collections.namedtuple`` builds its classes): no loop, no per-signal lookups."""
    env: dict[str, Any] = {"_from_bytes": int.from_bytes}
    un = ["def unpack(payload):", "    raw = _from_bytes(payload, 'little')"]
    items = []
    for k, r in enumerate(rows):
        un.append(f"    v{k} = (raw >> {r.start}) & {r.mask}")
        if r.sign_bit:
            un.append(f"    if v{k} & {r.sign_bit}:")
            un.append(f"        v{k} -= {r.sign_bit << 1}")
        expr = f"v{k}"
        if not (r.scale == 1 and type(r.scale) is int):
            expr += f" * {r.scale!r}"
        if not (r.offset == 0 and (type(r.offset) is int or type(r.scale) is float)):
            expr += f" + {r.offset!r}"
        items.append(f"{r.name!r}: {expr}")
    un.append("    return {" + ", ".join(items) + "}")
    pk = ["def pack(values):", "    raw = 0"]
    for k, r in enumerate(rows):
        env[f"_to_raw{k}"] = r.to_raw
        lo, hi = (-r.sign_bit, r.sign_bit - 1) if r.sign_bit else (0, r.mask)
        if r.to_raw is round:
            pk.append(f"    v = round(values[{r.name!r}])")
        elif r.kind == "linear":  # LinearConversion.numeric_scaled_to_raw, inlined
            pk.append(f"    v = round((values[{r.name!r}] - {r.offset!r}) / {r.scale!r})")
        else:
            pk.append(f"    v = _to_raw{k}(values[{r.name!r}])")
        pk.append(f"    if not {lo} <= v <= {hi}:")
        pk.append(
            f"        raise ValueError({r.name!r} + ': raw value ' + str(v) + "
            f"' does not fit in its {r.mask.bit_length()} bits')"
        )
        pk.append(f"    raw |= (v & {r.mask}) << {r.start}" if r.sign_bit else f"    raw |= v << {r.start}")
    pk.append(f"    return raw.to_bytes({length}, 'little')")
    exec(compile("\n".join(un + [""] + pk) + "\n", f"<layout of {name}>", "exec"), env)
    return env["unpack"], env["pack"]
