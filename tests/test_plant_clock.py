"""The plant clock in whole microseconds: intervals are whole numbers of steps by integer
arithmetic, on both sides of every limit."""

import math

import pytest

from sim_plant.offline.runner import step_grid
from sim_plant.physics.plant import steps_in, to_us


@pytest.mark.parametrize(
    "seconds,us", [(0.0, 0), (2.5e-4, 250), (0.002, 2000), (1 / 500, 2000), (1 / 3, None), (1e-6, 1)]
)
def test_a_time_is_whole_microseconds_or_refused(seconds, us):
    if us is None:
        with pytest.raises(ValueError, match="whole number of microseconds"):
            to_us(seconds)
    else:
        assert to_us(seconds) == us


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_time_that_is_not_finite_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="record period must be finite"):
        to_us(bad, "record period")


def test_half_a_microsecond_is_not_a_time_of_the_plant():
    assert to_us(250e-6) == 250
    with pytest.raises(ValueError):
        to_us(250.5e-6)


def test_steps_fit_exactly_or_the_interval_is_refused():
    assert steps_in(1e-3, 2.5e-4) == 4
    assert steps_in(0.0, 2.5e-4) == 0
    with pytest.raises(ValueError, match="not a whole number of integration steps"):
        steps_in(1e-3 + 1e-6, 2.5e-4)
    with pytest.raises(ValueError, match="not a whole number of integration steps"):
        steps_in(1e-3 - 1e-6, 2.5e-4)
    with pytest.raises(ValueError, match="not a whole number of integration steps"):
        steps_in(-1e-3, 2.5e-4)


def test_a_step_below_one_microsecond_is_refused():
    with pytest.raises(ValueError):
        steps_in(1e-3, 4e-7)


def test_many_periods_add_up_without_drift():
    """A million 2 ms periods are exactly 2000 s: counting steps, not adding floats."""
    assert steps_in(2000.0, 2.5e-4) == 8_000_000
    assert 1_000_000 * steps_in(0.002, 2.5e-4) == steps_in(2000.0, 2.5e-4)


@pytest.mark.parametrize(
    "rate_hz,dt_s,subs",
    [(500.0, 2.5e-4, 8), (1000.0, 2.5e-4, 4), (800.0, 2.5e-4, 5), (2500.0, 2e-4, 2), (1600.0, 1.25e-4, 5)],
)
def test_the_default_step_is_the_longest_whole_microsecond_divisor_up_to_250_us(rate_hz, dt_s, subs):
    got_dt, got_subs, _, _ = step_grid(1.0, rate_hz, None, None)
    assert (got_dt, got_subs) == (pytest.approx(dt_s, rel=1e-12), subs)
    assert got_dt <= 2.5e-4


def test_a_rate_whose_period_is_not_whole_microseconds_is_refused_by_name():
    with pytest.raises(ValueError, match=r"controller period \(1/3000 Hz\)"):
        step_grid(1.0, 3000.0, None, None)
