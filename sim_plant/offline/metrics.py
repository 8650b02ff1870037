"""Ride and handling metrics of a run: RMS, peak, T_ag, DLC_i, Welch PSD, settling time, ISO 2631-1 Wk.

All functions are pure, on numpy arrays (or a :class:`~sim_plant.physics.trace.Trace` for
:func:`summary`).
"""

from __future__ import annotations

import math

import numpy as np

from sim_plant.physics.params import VehicleParams
from sim_plant.physics.trace import Trace

#: ISO 2631-1 (via ISO 8041) Wk parameters: band limits f1, f2 (Q = 1/sqrt 2), a-v transition
#: f3, f4, Q4, upward step f5, Q5, f6, Q6, gain K = 1.
WK = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91)


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("RMS of an empty signal")
    return float(np.sqrt(np.mean(x * x)))


def peak(x) -> float:
    """Largest absolute value."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("peak of an empty signal")
    return float(np.max(np.abs(x)))


def t_ag(a_g, a_road) -> float:
    """Acceleration transmissibility RMS(a_g)/RMS(road acceleration)."""
    r = rms(a_road)
    if r == 0:
        raise ValueError("T_ag undefined: the road acceleration is zero")
    return rms(a_g) / r


def dlc(f_tyre_n, static_load_n: float) -> float:
    """Dynamic load coefficient RMS(F_t)/static tyre load."""
    return rms(f_tyre_n) / static_load_n


def psd(x, fs_hz: float, nperseg: int | None = None):
    """One-sided Welch PSD (Hann window, 50 % overlap): (f_hz, units^2/Hz)."""
    from scipy.signal import welch  # imported here: scipy.signal alone takes a second to import

    x = np.asarray(x, dtype=float)
    nperseg = min(x.size, nperseg or int(4 * fs_hz))
    return welch(x, fs=fs_hz, nperseg=nperseg)


def settling_time(t, x, fraction: float = 0.05, t_start: float | None = None) -> float:
    """Time from ``t_start`` (default the first sample) to the last instant at which
    |x| exceeds ``fraction`` of its peak |x|; 0 if it never does after t_start."""
    t = np.asarray(t, dtype=float)
    x = np.abs(np.asarray(x, dtype=float))
    t0 = t[0] if t_start is None else t_start
    after = t >= t0
    if not np.any(after):
        raise ValueError("settling time: no samples after the start time")
    level = fraction * np.max(x[after])
    above = np.nonzero(after & (x > level))[0]
    if above.size == 0:
        return 0.0
    return float(t[above[-1]] - t0)


def wk_response(f_hz):
    """Complex Wk weighting H(j 2 pi f) of ISO 2631-1, Annex A (band limits included)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w = {k: 2 * math.pi * v for k, v in WK.items() if k.startswith("f")}
    q1 = q2 = 1 / math.sqrt(2)
    hh = s * s / (s * s + w["f1"] * s / q1 + w["f1"] ** 2)
    hl = w["f2"] ** 2 / (s * s + w["f2"] * s / q2 + w["f2"] ** 2)
    ht = (1 + s / w["f3"]) / (1 + s / (WK["q4"] * w["f4"]) + (s / w["f4"]) ** 2)
    hs = (
        (1 + s / (WK["q5"] * w["f5"]) + (s / w["f5"]) ** 2)
        / (1 + s / (WK["q6"] * w["f6"]) + (s / w["f6"]) ** 2)
        * (w["f5"] / w["f6"]) ** 2
    )
    return hh * hl * ht * hs


def wk_filter(x, fs_hz: float):
    """The signal weighted by Wk, applied in the frequency domain (exact analog magnitude and
    phase at each FFT bin; the record is treated as periodic, so give it whole transients)."""
    x = np.asarray(x, dtype=float)
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(x.size, 1.0 / fs_hz)
    return np.fft.irfft(spec * wk_response(f), x.size)


def wk_rms(x, fs_hz: float) -> float:
    """ISO 2631-1 frequency-weighted RMS acceleration a_w (vertical, Wk)."""
    return rms(wk_filter(x, fs_hz))


def summary(
    trace: Trace,
    start_s: float | None = None,
    end_s: float | None = None,
    vehicle: VehicleParams | None = None,
) -> dict[str, float]:
    """Metrics over a window of a recorded run: RMS and peak of accelerations, tyre forces,
    strokes, currents; T_ag (needs a_r1), DLC_i, Wk-weighted RMS of a_g, settling time of a_g."""
    vehicle = vehicle or VehicleParams()
    w = trace.window(start_s, end_s)
    if len(w) < 2:
        raise ValueError("the window holds fewer than 2 samples")
    for need in ("t", "a_g"):
        if need not in w:
            raise ValueError(f"the run has no column {need!r}")
    out: dict[str, float] = {"start_s": float(w.t[0]), "end_s": float(w.t[-1]), "samples": float(len(w))}
    for name in ["a_g", "a_theta", "a_phi"] + [
        f"{p}{k}" for p in ("a_u", "F_t", "stroke_", "i_") for k in range(1, 5)
    ]:
        if name in w:
            out[f"rms_{name}"] = rms(w[name])
            out[f"peak_{name}"] = peak(w[name])
    if "a_r1" in w and rms(w["a_r1"]) > 0:
        out["T_ag"] = t_ag(w.a_g, w.a_r1)
    static = vehicle.static_tyre_load_n()
    for k in range(1, 5):
        if f"F_t{k}" in w:
            out[f"DLC_{k}"] = dlc(w[f"F_t{k}"], static[k - 1])
    dt = float(np.median(np.diff(w.t)))
    if dt > 0:
        out["wk_rms_a_g"] = wk_rms(w.a_g, 1.0 / dt)
    out["settling_a_g_s"] = settling_time(w.t, w.a_g)
    return out
