"""The test feed's damper driver on its own clock: each DRV frame first sent at its own offset."""

from __future__ import annotations

from firmware_py import Ecu
from firmware_py.testing import SensorFeed, with_driver

PERIOD_S = 0.002


def _names(feed: SensorFeed, ecu: Ecu, cycles: int, first_s=None) -> list[list[str]]:
    out = []
    for k in range(cycles):
        frames = feed.driver_frames(ecu, k * PERIOD_S, first_s)
        out.append([feed.matrix.decode_message(f).name for f in frames])
    return out


def _cycles_with(rows: list[list[str]], name: str) -> list[int]:
    return [k for k, names in enumerate(rows) if name in names]


def test_without_offsets_every_driver_frame_is_due_in_the_first_cycle():
    ecu = Ecu()
    rows = _names(SensorFeed(), ecu, 101)
    assert _cycles_with(rows, "DRV_Status") == list(range(0, 101, 5))
    assert _cycles_with(rows, "DRV_Faults") == [0, 50, 100]


def test_with_offsets_each_driver_frame_starts_at_its_own_time_then_keeps_its_cycle_time():
    ecu = Ecu()
    rows = _names(SensorFeed(), ecu, 131, {"DRV_Status": 0.004, "DRV_Faults": 0.062})
    assert _cycles_with(rows, "DRV_Status") == list(range(2, 131, 5))
    assert _cycles_with(rows, "DRV_Faults") == [31, 81]


def test_a_frame_the_offsets_leave_out_starts_at_the_first_call():
    ecu = Ecu()
    rows = _names(SensorFeed(), ecu, 60, {"DRV_Faults": 0.010})
    assert _cycles_with(rows, "DRV_Status") == list(range(0, 60, 5))
    assert _cycles_with(rows, "DRV_Faults") == [5, 55]


def test_with_driver_passes_the_offsets_on_and_keeps_the_sensor_rows_first():
    ecu = Ecu()
    feed = SensorFeed()
    rows = [feed.velocity_frames(t=k * PERIOD_S) for k in range(40)]
    out = with_driver(rows, Ecu(), PERIOD_S, {"DRV_Status": 0.006, "DRV_Faults": 0.070})
    m = ecu.matrix
    assert all(r[:4] == list(s) for r, s in zip(out, rows))
    extra = [[m.decode_message(f).name for f in r[4:]] for r in out]
    assert _cycles_with(extra, "DRV_Status") == [3, 8, 13, 18, 23, 28, 33, 38]
    assert _cycles_with(extra, "DRV_Faults") == [35]
