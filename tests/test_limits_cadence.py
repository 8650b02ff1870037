"""The cadence's stall count at its bounds: a stall counts the whole periods owed since the last
cycle, so a held-back cycle found late is a stall of no missed cycle."""

from __future__ import annotations

from test_shell_cadence import GAP_S, PERIOD_S, _ready_ecu

from firmware_py.runloop import Cadence, Due
from firmware_py.trigger import us


def test_a_held_cycle_found_late_by_a_loop_with_no_stall_tolerance_misses_no_cycle():
    ecu, cad0, feed = _ready_ecu()
    cad = Cadence(ecu, stall_s=0.0)  # every late wake-up is a stall
    last = cad0.last_s
    cad.last_s = last
    t = round(last + GAP_S / 2, 6)
    for m in feed.velocity_frames((0.2,) * 4, (0.0,) * 4, t):
        ecu.handle(m, t)
    assert cad.after(t) == Due() and cad.pending_s is not None  # held back to the half-period gap
    due = cad.before(round(last + GAP_S, 6))  # found at its time: less than a period since the last
    assert due == Due((), 0)


def test_a_stall_counts_each_whole_period_owed_since_the_last_cycle():
    ecu, cad0, _ = _ready_ecu()
    cad = Cadence(ecu, stall_s=PERIOD_S)
    cad.last_s = cad0.last_s
    p = us(PERIOD_S)
    for late_us, owed in ((3 * p, 2), (3 * p + 1, 3), (10 * p, 9)):  # after the last cycle
        due = cad.before(round(cad0.last_s + late_us * 1e-6, 6))
        assert due == Due((), owed), late_us
