"""The matrix decides: a sensor frame without a cycle time in the DBC has no frame-density
evidence of a second sender (there is no cycle to compare the density with)."""

from __future__ import annotations

from pathlib import Path

import can_dbc
from can_dbc.codec import CornerVelocity, Matrix
from firmware_py import Ecu, EcuConfig


def test_a_sensor_frame_without_a_cycle_time_is_not_watched_for_a_second_sender(tmp_path):
    text = (Path(can_dbc.__file__).parent / "mr_suspension.dbc").read_text()
    line = 'BA_ "GenMsgCycleTime" BO_ 272 2;'  # SNS_FL_Velocity
    assert line in text
    p = tmp_path / "variant.dbc"
    p.write_text(text.replace(line, ""))
    m = Matrix(p)
    assert m.cycle_time_s("SNS_FL_Velocity") is None
    ecu = Ecu(EcuConfig(), matrix=m)
    for counter, t in ((0, 1.0), (0, 1.002), (1, 1.004)):  # a repeat among three
        ecu.handle(m.message_for(CornerVelocity(0, 0.1, 0.0), counter, t), t)
    assert ecu.counters.rejected == {"repeated_counter": 1}
    assert ecu.counters.second_sender_events == 0
