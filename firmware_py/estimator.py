"""Absolute velocity from an accelerometer: an integrator between two high-pass filters.

Continuous model, per signal (body or wheel acceleration a, estimated velocity v):

    V(s) / A(s) = H(s) = s / (s + wc)^2 = [s / (s + wc)] * [1 / s] * [s / (s + wc)]

that is, a high-pass at wc on the acceleration, an integrator, and a high-pass at wc on the
velocity. DC gain is zero, so a constant accelerometer bias (or a slow drift) gives no lasting
velocity offset: the response to a bias step b is b*t*exp(-wc*t), peak b/(e*wc) at t = 1/wc.
Above wc it is the integrator with a phase lead of 2*atan(wc/w) and a gain of 1/(1 + (wc/w)^2).

State-space form (x1: leaky integral of a, x2: its low-passed copy, v = x1 - x2):

    x1' = -wc*x1 + a,   x2' = wc*x1 - wc*x2

discretised exactly at the control period T (Phi = exp(A*T), Gamma = int_0^T exp(A*t) B dt, in
closed form), with the acceleration over each period taken as the mean of the samples at its
two ends: x[k+1] = Phi*x[k] + Gamma*(a[k] + a[k+1])/2. Holding a[k] alone (zero-order hold)
would add a lag of w*T/2 (4 deg at the 11 Hz wheel hop); the mean removes it, at the cost of a
gain cos(w*T/2) (0.9998 at 11 Hz). :func:`frequency_response` gives the discrete filter's exact
response; docs/firmware.md tabulates it.

Pure Python floats only (no numpy on the gateway).
"""

from __future__ import annotations

import cmath
import math


class VelocityEstimator:
    """One acceleration signal in, one velocity estimate out; one :meth:`step` per sample."""

    __slots__ = ("corner_hz", "period_s", "_p", "_wt", "_g1", "_g2", "x1", "x2", "last_accel_mps2")

    def __init__(self, corner_hz: float, period_s: float) -> None:
        if not (corner_hz > 0 and period_s > 0 and math.isfinite(corner_hz) and math.isfinite(period_s)):
            raise ValueError(f"corner frequency and period must be > 0, got {corner_hz!r}, {period_s!r}")
        self.corner_hz = corner_hz
        self.period_s = period_s
        wc = 2.0 * math.pi * corner_hz
        p = math.exp(-wc * period_s)
        self._p = p
        self._wt = wc * period_s * p  # Phi[1][0]
        self._g1 = (1.0 - p) / wc  # Gamma[0]
        self._g2 = (1.0 - p * (1.0 + wc * period_s)) / wc  # Gamma[1]
        self.x1 = 0.0
        self.x2 = 0.0
        self.last_accel_mps2: float | None = None

    @property
    def velocity_mps(self) -> float:
        return self.x1 - self.x2

    def step(self, accel_mps2: float) -> float:
        """Advance by one period to the sample ``accel_mps2``; returns the new estimate."""
        prev = self.last_accel_mps2
        u = accel_mps2 if prev is None else 0.5 * (prev + accel_mps2)
        self.last_accel_mps2 = accel_mps2
        x1, x2, p = self.x1, self.x2, self._p
        self.x1 = p * x1 + self._g1 * u
        self.x2 = self._wt * x1 + p * x2 + self._g2 * u
        return self.x1 - self.x2

    def seed(self, velocity_mps: float) -> None:
        """Start from a known velocity (bumpless switch from a velocity sensor), or 0.

        The state is chosen so that the estimate is ``velocity_mps`` with the slope of the
        input (v' = a): x1 = -v, x2 = -2v. Left alone it then fades as v*(1 + wc*t)*exp(-wc*t)
        (0.07 % after 60 ms at 0.1 Hz), the filter's own forgetting of a constant velocity."""
        v = velocity_mps if math.isfinite(velocity_mps) else 0.0
        self.x1 = -v
        self.x2 = -2.0 * v
        self.last_accel_mps2 = None


def frequency_response(f_hz: float, corner_hz: float, period_s: float) -> complex:
    """V/A of the discrete filter at ``f_hz``: C (zI - Phi)^-1 Gamma (1 + z)/2, z = exp(j*w*T)."""
    wc = 2.0 * math.pi * corner_hz
    p = math.exp(-wc * period_s)
    phi10 = wc * period_s * p
    g1 = (1.0 - p) / wc
    g2 = (1.0 - p * (1.0 + wc * period_s)) / wc
    z = cmath.exp(1j * 2.0 * math.pi * f_hz * period_s)
    # (zI - Phi) is lower triangular: [[z - p, 0], [-phi10, z - p]]
    x1 = g1 / (z - p)
    x2 = (g2 + phi10 * x1) / (z - p)
    return (x1 - x2) * (1.0 + z) / 2.0


def error_vs_integrator(f_hz: float, corner_hz: float, period_s: float) -> tuple[float, float]:
    """(gain ratio, phase error in degrees, lead > 0) of the estimate against the true velocity
    at the sample instants (the ideal integrator 1/(j*w))."""
    w = 2.0 * math.pi * f_hz
    ratio = frequency_response(f_hz, corner_hz, period_s) * (1j * w)
    return abs(ratio), math.degrees(cmath.phase(ratio))
