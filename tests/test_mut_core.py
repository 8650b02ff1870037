"""Defects inside a control cycle: each one counted, each one answered with the fail-safe frame."""

from __future__ import annotations

from can_dbc.codec import default_matrix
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
