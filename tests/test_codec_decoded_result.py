"""The generated decode builds its result with the result type it is given: the codec's named
tuple directly (as its own constructor would), any other callable by calling it."""

from __future__ import annotations

from can_dbc import codec
from can_dbc.codec import CornerVelocity, Decoded, FrameStatus, default_matrix


class _Result:
    """A result type that is no tuple: built by calling it."""

    def __init__(self, status, value, counter, name):
        self.status, self.value, self.counter, self.name = status, value, counter, name


def test_a_named_tuple_result_is_built_as_its_constructor_builds_it():
    m = default_matrix()
    frame = m.message_for(CornerVelocity(2, 0.1, -0.2, 0), 3)
    got = m.decode_message(frame)
    assert type(got) is Decoded and got.status is FrameStatus.OK and got.counter == 3
    assert got == Decoded(FrameStatus.OK, got.value, 3, "SNS_RL_Velocity")
    assert got.value == CornerVelocity(2, 0.1, -0.2, 0)
    entry = m._by_name["SNS_RL_Velocity"]
    assert "_tuple_new" in entry.frame.decode.__code__.co_names


def test_any_other_result_callable_is_called_with_the_four_fields(monkeypatch):
    frame = default_matrix().message_for(CornerVelocity(2, 0.1, -0.2, 0), 3)
    want = default_matrix().decode_message(frame)
    monkeypatch.setattr(codec, "Decoded", _Result)
    m = codec.Matrix()
    got = m.decode_message(frame)
    assert type(got) is _Result and (got.status, got.value, got.counter, got.name) == tuple(want)
    assert "_tuple_new" not in m._by_name["SNS_RL_Velocity"].frame.decode.__code__.co_names
