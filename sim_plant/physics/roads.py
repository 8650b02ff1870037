"""Road inputs: displacement, velocity and acceleration under each wheel at times t (vectorised).

Every road has ``displacement(t)``, ``velocity(t)`` and ``acceleration(t)`` taking an array of
times (s) and returning an array of shape ``t.shape + (4,)`` (corners FL, FR, RL, RR), in m,
m/s, m/s^2. Left wheels are 1 and 3, right wheels 2 and 4; the rear wheels see the front input
delayed by ``rear_delay_s``, (a+b)/v unless given.

Only the displacement enters the equations of motion (the tyre is a spring); velocity and
acceleration are reported (e.g. for T_ag = RMS(a_g)/RMS(road acceleration)).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_plant.physics.params import VehicleParams

WHEELBASE_M = VehicleParams().wheelbase_m
ISO8608_CLASSES = "ABCDEFGH"
ISO8608_N0 = 0.1  # cycles/m


def default_delay_s(speed_mps: float, wheelbase_m: float = WHEELBASE_M) -> float:
    if not speed_mps > 0:
        raise ValueError(f"speed must be > 0 m/s, got {speed_mps!r}")
    return wheelbase_m / speed_mps


def _stack(front_left, front_right, rear_left, rear_right):
    return np.stack([front_left, front_right, rear_left, rear_right], axis=-1)


class _SideRoad:
    """A road given by one function of time per side, the rear delayed by ``rear_delay_s``."""

    rear_delay_s: float

    def _side(self, t, side: int, order: int):  # side 0 left, 1 right; order 0, 1, 2 (derivative)
        raise NotImplementedError

    def _eval(self, t, order):
        t = np.asarray(t, dtype=float)
        tr = t - self.rear_delay_s
        return _stack(
            self._side(t, 0, order),
            self._side(t, 1, order),
            self._side(tr, 0, order),
            self._side(tr, 1, order),
        )

    def displacement(self, t):
        return self._eval(t, 0)

    def velocity(self, t):
        return self._eval(t, 1)

    def acceleration(self, t):
        return self._eval(t, 2)


@dataclass(frozen=True)
class Harmonic(_SideRoad):
    """x_r = amp*sin(2 pi f t) per side; the rear wheels start after the delay (x_r = 0 before)."""

    amp_left_m: float = 0.02
    amp_right_m: float = 0.02
    freq_hz: float = 1.5
    rear_delay_s: float = 0.17

    def __post_init__(self):
        if not self.freq_hz > 0:
            raise ValueError(f"harmonic road: frequency must be > 0 Hz, got {self.freq_hz!r}")
        if not self.rear_delay_s >= 0:
            raise ValueError(f"harmonic road: delay must be >= 0 s, got {self.rear_delay_s!r}")

    def _side(self, t, side, order):
        amp = self.amp_left_m if side == 0 else self.amp_right_m
        w = 2 * math.pi * self.freq_hz
        on = t >= 0
        if order == 0:
            return amp * np.sin(w * t) * on
        if order == 1:
            return amp * w * np.cos(w * t) * on
        return -amp * w * w * np.sin(w * t) * on


def sweep_amplitude_m(freq_hz, amp_m: float = 0.01, f_t_hz: float = 1.3):
    """Eq. 6: a_m for f <= f_T, a_m*f_T/f above (constant amplitude, then constant velocity)."""
    f = np.asarray(freq_hz, dtype=float)
    return amp_m * np.where(f <= f_t_hz, 1.0, f_t_hz / np.maximum(f, 1e-300))


def sweep_point(
    freq_hz: float, amp_m: float = 0.01, f_t_hz: float = 1.3, rear_delay_s: float = 0.17
) -> Harmonic:
    """One frequency of the paper's sweep: the same Eq. 6 harmonic under all four wheels."""
    a = float(sweep_amplitude_m(freq_hz, amp_m, f_t_hz))
    return Harmonic(a, a, freq_hz, rear_delay_s)


@dataclass(frozen=True)
class Sweep(_SideRoad):
    """Continuous logarithmic sine sweep from f_start to f_end over sweep_s seconds, the
    amplitude following Eq. 6 at the instantaneous frequency; same on both sides."""

    f_start_hz: float = 0.5
    f_end_hz: float = 25.0
    sweep_s: float = 60.0
    amp_m: float = 0.01
    f_t_hz: float = 1.3
    rear_delay_s: float = 0.17

    def __post_init__(self):
        if not (0 < self.f_start_hz < self.f_end_hz):
            raise ValueError("sweep road: need 0 < f_start < f_end")
        if not self.sweep_s > 0:
            raise ValueError("sweep road: sweep duration must be > 0 s")

    def _side(self, t, side, order):
        tc = np.clip(t, 0.0, self.sweep_s)
        r = math.log(self.f_end_hz / self.f_start_hz) / self.sweep_s
        f = self.f_start_hz * np.exp(r * tc)
        phase = 2 * math.pi * self.f_start_hz / r * (np.exp(r * tc) - 1.0)
        on = (t >= 0) & (t <= self.sweep_s)
        low = f <= self.f_t_hz
        amp = np.where(low, self.amp_m, self.amp_m * self.f_t_hz / f)
        damp = np.where(low, 0.0, -amp * r)  # d(amp)/dt
        ddamp = np.where(low, 0.0, amp * r * r)
        w = 2 * math.pi * f  # d(phase)/dt
        dw = w * r
        s, c = np.sin(phase), np.cos(phase)
        if order == 0:
            return amp * s * on
        if order == 1:
            return (damp * s + amp * w * c) * on
        return (ddamp * s + 2 * damp * w * c + amp * (dw * c - w * w * s)) * on


@dataclass(frozen=True)
class Pulse(_SideRoad):
    """Rounded pulse (Eqs. 7-8): x_r = 0.25 a_m e^2 (mu w0 t)^2 exp(-mu w0 t) u(t), peak a_m at
    mu w0 t = 2; the rear wheels get the same pulse delayed by rear_delay_s. ``start_s`` moves
    the onset (t = 0 of the equations) later, e.g. to let a firmware finish its start-up first."""

    amp_left_m: float = 0.02
    amp_right_m: float = 0.01
    w0_radps: float = 10.4
    mu: float = 3.0
    rear_delay_s: float = 0.17
    start_s: float = 0.0

    def __post_init__(self):
        if not (self.w0_radps > 0 and self.mu > 0):
            raise ValueError("pulse road: w0 and mu must be > 0")
        if not self.start_s >= 0:
            raise ValueError("pulse road: start must be >= 0 s")

    def _side(self, t, side, order):
        amp = self.amp_left_m if side == 0 else self.amp_right_m
        lam = self.mu * self.w0_radps
        t = t - self.start_s
        tp = np.maximum(t, 0.0)
        s = lam * tp
        e = np.exp(-s) * (t >= 0)
        k = 0.25 * amp * math.e**2
        if order == 0:
            return k * s * s * e
        if order == 1:
            return k * lam * (2 * s - s * s) * e
        return k * lam * lam * (2 - 4 * s + s * s) * e


@dataclass(frozen=True)
class Profile:
    """A road profile on a regular distance grid, driven at ``speed_mps``.

    ``left_m`` / ``right_m`` are heights at distances ``x0_m + k*dx_m``; ``d1``, ``d2``, ``d3``
    hold (left, right) arrays of their first three derivatives along the road (per metre; by
    central differences unless given). Between grid points the height is the cubic Hermite
    interpolant of (height, slope), so it is smooth (C1); velocity and acceleration are the
    Hermite interpolants of (slope, curvature) and (curvature, d3), times speed and speed^2.
    The front wheels are at distance speed*t, the rear ones speed*rear_delay_s behind. Beyond
    the grid the profile repeats if ``periodic`` (generated random roads), else it is an error.
    """

    dx_m: float
    left_m: np.ndarray
    right_m: np.ndarray
    speed_mps: float
    rear_delay_s: float
    d1: Any = field(default=None, repr=False)
    d2: Any = field(default=None, repr=False)
    d3: Any = field(default=None, repr=False)
    periodic: bool = False
    x0_m: float = 0.0

    def __post_init__(self):
        if not self.speed_mps > 0:
            raise ValueError(f"road speed must be > 0 m/s, got {self.speed_mps!r}")
        prev = (self.left_m, self.right_m)
        for name in ("d1", "d2", "d3"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, tuple(np.gradient(h, self.dx_m) for h in prev))
            prev = getattr(self, name)

    @property
    def length_m(self) -> float:
        return self.dx_m * (len(self.left_m) - (0 if self.periodic else 1))

    def _hermite(self, values, slopes, dist):
        u = (dist - self.x0_m) / self.dx_m
        n = len(values)
        if self.periodic:
            u = np.mod(u, n)
        elif np.any(u > n - 1 + 1e-9):
            raise ValueError(
                f"road profile too short: {self.length_m:.1f} m, run needs "
                f"{float(np.max(dist)):.1f} m; shorten the run or lengthen the profile"
            )
        u = np.maximum(u, 0.0)
        k = np.minimum(np.floor(u).astype(np.int64), n - 1 if self.periodic else n - 2)
        w = u - k
        k1 = (k + 1) % n
        w2, w3 = w * w, w * w * w
        return (
            (2 * w3 - 3 * w2 + 1) * values[k]
            + (w3 - 2 * w2 + w) * self.dx_m * slopes[k]
            + (3 * w2 - 2 * w3) * values[k1]
            + (w3 - w2) * self.dx_m * slopes[k1]
        )

    def _eval(self, t, pair, scale, masked):
        (vl, vr), (sl, sr) = pair
        t = np.asarray(t, dtype=float)
        front = self.speed_mps * np.maximum(t, 0.0)
        rear = self.speed_mps * np.maximum(t - self.rear_delay_s, 0.0)
        fl, fr = self._hermite(vl, sl, front), self._hermite(vr, sr, front)
        rl, rr = self._hermite(vl, sl, rear), self._hermite(vr, sr, rear)
        if not masked:
            return _stack(fl, fr, rl, rr)
        on_f = (t >= 0) * scale
        on_r = (t >= self.rear_delay_s) * scale
        return _stack(fl * on_f, fr * on_f, rl * on_r, rr * on_r)

    def displacement(self, t):
        return self._eval(t, ((self.left_m, self.right_m), self.d1), 1.0, False)

    def velocity(self, t):
        return self._eval(t, (self.d1, self.d2), self.speed_mps, True)

    def acceleration(self, t):
        return self._eval(t, (self.d2, self.d3), self.speed_mps**2, True)


def iso8608_gd0(road_class: str) -> float:
    """Geometric mean Gd(n0) of an ISO 8608 class in m^3: A 16e-6, B 64e-6, ..., x4 per class."""
    c = str(road_class).upper()
    if len(c) != 1 or c not in ISO8608_CLASSES:
        raise ValueError(f"unknown ISO 8608 road class {road_class!r}; choose one of A-H")
    return 16e-6 * 4.0 ** ISO8608_CLASSES.index(c)


def iso8608_psd(n_cpm, gd0_m3: float, waviness: float = 2.0):
    """Gd(n) = Gd(n0)*(n/n0)^-w, displacement PSD in m^3 (m^2 per cycle/m)."""
    return gd0_m3 * (np.asarray(n_cpm, dtype=float) / ISO8608_N0) ** (-waviness)


def iso8608(
    road_class: str = "C",
    speed_mps: float = 50 / 3.6,
    seed: int = 0,
    rear_delay_s: float | None = None,
    right_scale: float = 0.5,
    lr_correlation: float = 1.0,
    n_min_cpm: float = 0.011,
    n_max_cpm: float = 2.83,
    dx_m: float = 0.025,
    n_points: int = 2**15,
    waviness: float = 2.0,
    wheelbase_m: float = WHEELBASE_M,
) -> Profile:
    """ISO 8608 random road, a periodic sum of sinusoids on a regular grid (inverse FFT).

    Components at n_k = k/L (L = n_points*dx_m) inside [n_min, n_max], amplitude
    sqrt(2*Gd(n_k)*dn) (so the one-sided PSD is exactly Gd on that band), random phases from
    ``seed``. The right track is right_scale*(rho*left + sqrt(1-rho^2)*independent). Defaults
    follow the paper's random case: right wheels at 50 % of the left, fully correlated.
    """
    if not 0.0 <= lr_correlation <= 1.0:
        raise ValueError(f"left/right correlation must be in [0, 1], got {lr_correlation!r}")
    if not (0 < n_min_cpm < n_max_cpm < 0.5 / dx_m):
        raise ValueError("ISO 8608 road: need 0 < n_min < n_max < 1/(2 dx)")
    if right_scale < 0:
        raise ValueError(f"right-side scale must be >= 0, got {right_scale!r}")
    gd0 = iso8608_gd0(road_class)
    length = n_points * dx_m
    n = np.fft.rfftfreq(n_points, dx_m)
    band = (n >= n_min_cpm) & (n <= n_max_cpm)
    amp = np.zeros_like(n)
    amp[band] = np.sqrt(2.0 * iso8608_psd(n[band], gd0, waviness) / length)
    rng = np.random.default_rng(seed)
    phase_l = rng.uniform(0, 2 * np.pi, n.size)
    phase_i = rng.uniform(0, 2 * np.pi, n.size)
    spec_l = amp * np.exp(1j * phase_l)
    spec_r = right_scale * (
        lr_correlation * spec_l + math.sqrt(1 - lr_correlation**2) * amp * np.exp(1j * phase_i)
    )
    jw = 2j * np.pi * n

    def synth(spec):  # sum_k a_k cos(2 pi n_k x + phi_k) on the grid
        return np.fft.irfft(spec * n_points / 2.0, n_points)

    left, right = synth(spec_l), synth(spec_r)
    left, right = left - left[0], right - right[0]  # start level: no jolt at t = 0
    d1 = (synth(spec_l * jw), synth(spec_r * jw))
    d2 = (synth(spec_l * jw**2), synth(spec_r * jw**2))
    d3 = (synth(spec_l * jw**3), synth(spec_r * jw**3))
    delay = default_delay_s(speed_mps, wheelbase_m) if rear_delay_s is None else rear_delay_s
    return Profile(dx_m, left, right, speed_mps, delay, d1, d2, d3, periodic=True)


def load_profile_csv(
    path: str, speed_mps: float, rear_delay_s: float | None = None, wheelbase_m: float = WHEELBASE_M
) -> Profile:
    """A measured profile from CSV with header ``distance_m,left_m,right_m`` (regular spacing).

    Heights are taken relative to the first row (a constant offset is a static shift of the
    car; removing it avoids a jolt at t = 0). The car starts at the first row's distance."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ValueError(f"cannot read road profile {path}: {exc.strerror}") from None
    if not rows or [c.strip() for c in rows[0]] != ["distance_m", "left_m", "right_m"]:
        raise ValueError(f"road profile {path}: first line must be the header distance_m,left_m,right_m")
    try:
        data = np.array([[float(c) for c in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise ValueError(f"road profile {path}: non-numeric value ({exc})") from None
    if data.ndim != 2 or data.shape[1] != 3 or data.shape[0] < 3:
        raise ValueError(f"road profile {path}: need at least 3 rows of 3 columns")
    if not np.all(np.isfinite(data)):
        raise ValueError(f"road profile {path}: values must be finite")
    d = np.diff(data[:, 0])
    dx = float(np.mean(d))
    if dx <= 0 or np.max(np.abs(d - dx)) > 1e-6 * max(dx, 1.0):
        raise ValueError(f"road profile {path}: distance_m must increase in equal steps")
    delay = default_delay_s(speed_mps, wheelbase_m) if rear_delay_s is None else rear_delay_s
    left, right = data[:, 1] - data[0, 1], data[:, 2] - data[0, 2]  # heights relative to the start
    return Profile(dx, left, right, speed_mps, delay, x0_m=float(data[0, 0]))


def flat() -> Harmonic:
    """No excitation."""
    return Harmonic(0.0, 0.0, 1.0, 0.0)
