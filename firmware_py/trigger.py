"""When the ECU runs a control cycle: pure functions of the corners' validity and the time.

The shell (``firmware_py.runloop``) asks ``Ecu.cycle_due(now)``; the core answers with these.
A cycle is due when every corner that is not stale has a fresh frame since the last cycle,
received within the gather window before ``now`` (the cycle's sensor frames have all arrived),
or when the back-up timer (period + margin after the last cycle) has run out.

Durations are compared in whole microseconds (:func:`us`), so the decisions do not depend on
the clock's epoch: a monotonic clock live and a log's wall-clock stamps in a replay decide alike.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


def us(dt: float):
    """A duration in whole microseconds. Times compared through it decide the same way whatever
    the clock's epoch, as long as they lie on a microsecond grid, which the shell and the logs keep."""
    x = dt * 1e6
    return round(x) if x - x == 0.0 else x  # inf and NaN (also from overflow) pass through


def timer_due(last_cycle_s: float | None, now: float, period_s: float, margin_s: float) -> bool:
    """The back-up timer has run out: period + margin have passed since the last cycle."""
    return last_cycle_s is not None and us(now - last_cycle_s) >= us(period_s + margin_s)


def cycle_due(
    corner_sources: Iterable,
    last_cycle_s: float | None,
    now: float,
    *,
    period_s: float,
    margin_s: float,
    stale_cycles: int,
    gather_window_s: float,
    min_spacing_s: float = 0.0,
) -> bool:
    """The trigger rule. ``corner_sources``: per corner, its sensor sources (``validity.Source``).
    ``min_spacing_s``: sensors faster than the control rate send several bursts per period; only
    one that comes at least this long after the last cycle triggers one (the others are integrated
    by the estimator, not given a cycle each)."""
    if last_cycle_s is None or not now == now or us(now - last_cycle_s) < 0:
        return True  # before the first cycle, on a NaN time, or when time went backwards
    if timer_due(last_cycle_s, now, period_s, margin_s):
        return True
    if min_spacing_s > 0 and us(now - last_cycle_s) < us(min_spacing_s):
        return False
    window_us = us(gather_window_s) if gather_window_s > 0 else math.inf
    waiting = False
    for sources in corner_sources:
        live = [s for s in sources if s.missed_cycles < stale_cycles or s.fresh]
        if live:
            newest = max((s.last_valid_time_s for s in live if s.fresh), default=None)
            # a corner whose fresh frame is older than the gather window belongs to an earlier
            # burst (left over from a timer cycle): wait for its next frame, which re-aligns the
            # cycle with the sensors instead of running every later cycle one frame behind
            if newest is None or us(now - newest) > window_us:
                return False
            waiting = True
    return waiting


def periodic_due(next_s: float | None, period_s: float, now: float) -> tuple[bool, float | None]:
    """A frame sent every ``period_s`` (the ECU_Status): (due now?, the next due time). The first
    call is due; a late call keeps the schedule unless more than a period was missed; time going
    backwards restarts it."""
    if next_s is None or us(next_s - now) > us(period_s):
        return True, now + period_s
    if us(now - next_s) >= 0:
        return True, (next_s + period_s if us(now - next_s) < us(period_s) else now + period_s)
    return False, next_s
