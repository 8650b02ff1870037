"""The compiled layouts agree with cantools bit for bit, both directions, on every message."""

from __future__ import annotations

import random

import cantools
import pytest

from can_dbc import dbc_path
from can_dbc.codec import default_matrix
from can_dbc.layout import compile_message

DB = cantools.database.load_file(str(dbc_path()))
# the E2E-protected messages (the diagnostic frames carry raw ISO-TP bytes, not signals)
MESSAGES = [m for m in DB.messages if "MrDiag" not in (m.dbc.attributes if m.dbc else {})]
N_FRAMES = 400


def test_every_message_of_the_matrix_is_compiled():
    assert [m.name for m in MESSAGES if compile_message(m) is None] == []
    entries = default_matrix()._by_name.values()
    assert all(e.layout is not None for e in entries)


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
def test_unpack_equals_cantools_decode_on_random_payloads(message):
    layout = compile_message(message)
    rng = random.Random(message.frame_id)
    for _ in range(N_FRAMES):
        payload = bytes(rng.getrandbits(8) for _ in range(message.length))
        want = message.decode(payload, decode_choices=False, scaling=True)
        got = layout.unpack(payload)
        assert got == want
        assert [type(v) for v in got.values()] == [type(want[k]) for k in got]  # int stays int


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
def test_pack_equals_cantools_encode_on_random_values(message):
    layout = compile_message(message)
    rng = random.Random(message.frame_id + 1)
    for _ in range(N_FRAMES):
        values = {}
        for s in message.signals:
            lo, hi = s.minimum, s.maximum
            x = rng.uniform(lo, hi)
            # integers, values on the grid, and values between grid points (rounding)
            if s.conversion.scale == 1 and s.conversion.offset == 0:
                x = rng.randint(int(lo), int(hi))
            elif rng.random() < 0.3:
                x = round(x / s.conversion.scale) * s.conversion.scale
            values[s.name] = x
        want = message.encode(values, scaling=True, strict=False)
        assert layout.pack(values) == want, values


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
def test_pack_of_unpack_gives_the_payload_back_where_every_bit_is_a_signal(message):
    layout = compile_message(message)
    used = 0
    for s in layout.signals:
        used |= s.mask << s.start
    rng = random.Random(message.frame_id + 2)
    for _ in range(N_FRAMES):
        payload = bytes(rng.getrandbits(8) for _ in range(message.length))
        back = layout.pack(layout.unpack(payload))
        assert int.from_bytes(back, "little") == int.from_bytes(payload, "little") & used


def test_a_raw_value_that_does_not_fit_its_bits_is_refused_not_wrapped():
    msg = DB.get_message_by_name("DMP_Command")
    layout = compile_message(msg)
    values = {s.name: 0 for s in msg.signals}
    values["AliveCounter"] = 16  # 4 bits
    with pytest.raises(ValueError, match="AliveCounter"):
        layout.pack(values)
    values["AliveCounter"] = 0
    values["CurrentSetpointFL_A"] = -0.00025  # below raw 0 of an unsigned signal
    with pytest.raises(ValueError, match="CurrentSetpointFL_A"):
        layout.pack(values)


def test_decoded_values_are_ordinary_frozen_dataclasses_equal_to_the_constructed_ones():
    import dataclasses

    from can_dbc.codec import _SAMPLES

    m = default_matrix()
    for value in _SAMPLES:
        got = m.decode(*m.encode(value, 5)).value
        assert got == value and hash(got) == hash(value) and repr(got) == repr(value)
        assert type(got) is type(value)
        first = dataclasses.fields(got)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(got, first, None)
