"""The control grid of sensors faster than the control rate after the clock stepped back (its own
module: it builds the 1 kHz matrix with the simulator's helper, which the gateway install has not)."""

from __future__ import annotations

from firmware_py import Ecu, EcuConfig
from firmware_py.testing import SensorFeed


def test_after_the_clock_went_back_the_minimum_spacing_counts_from_the_late_cycle():
    """1 kHz sensors (minimum spacing 1.5 ms): a cycle whose time is a millisecond before the last
    one (the clock went back) becomes the grid point itself, so the next complete burst 1.5 ms
    after it runs a cycle; the grid is not carried a period on from the old time."""
    from sim_plant.closedloop.node import sensor_matrix

    m = sensor_matrix(1000.0)
    ecu, feed = Ecu(EcuConfig(), matrix=m), SensorFeed(m)
    assert ecu._min_spacing_us == 1500
    t = 0.0
    for _ in range(10):  # cycles on the 2 ms grid
        for c in range(4):
            ecu.handle(feed.velocity(c, 0.1, 0.0, t), t)
        if ecu.cycle_due(t):
            ecu.tick(t)
        t += 0.001
    last = ecu._last_cycle_us / 1e6
    back = last - 0.001
    ecu.tick(back)
    assert ecu._grid_us == round(back * 1e6)
    t_next = back + 0.0015
    for c in range(4):
        ecu.handle(feed.velocity(c, 0.1, 0.0, t_next), t_next)
    assert ecu.cycle_due(t_next)
