"""Real sensors against ideal ones: what accelerometers (bias, noise, own rate) cost the closed loop.

    .venv/bin/python benchmarks/sensors.py                  # the table of docs/sensors.md (minutes)
    .venv/bin/python benchmarks/sensors.py --quick          # shorter runs, same table
    .venv/bin/python benchmarks/sensors.py --bands 0,0.01,0.02,0.03   # choose the switch band
    .venv/bin/python benchmarks/sensors.py --plausibility   # detection time and false alarms

Cases: harmonic 1.1, 1.5 and 2.3 Hz, symmetric (2 cm both sides) and asymmetric (2.5 / 0.5 cm),
rear delay 0.17 s; the rounded pulse of the report (0.5 s onset); ISO 8608 class C at 50 km/h
(rear delay 0.199 s, right track at 50 %). The closed loop is the firmware over python-can's
virtual bus (embedded ECU, lockstep, 500 Hz), the modified skyhook of the report (kd 3, m 2).

Sensors: ``ideal`` velocity sensors with the paper's Eq. 5 (the reference); ``ideal+band`` the
same with the chosen switch band; ``accel`` accelerometers with a 0.2 m/s^2 bias (seeded sign per
corner and axis) and 0.02 m/s^2 RMS white noise (independent per corner and axis), synchronous at
500 Hz; ``accel-1k`` the same at 1 kHz, free-running with seeded phases; ``vel-noisy`` velocity
sensors with 0.005 m/s RMS noise. Figures: RMS of a_g, a_theta, a_phi, F_t1 and the peak of a_u1
(front-left wheel acceleration), as ratios to ``ideal`` in the same window. Measured figures only;
the machine is shared, but these are simulated-time figures (deterministic), not timings.
"""

from __future__ import annotations

import argparse
import math
import random
import time
from dataclasses import dataclass

from firmware_py import EcuConfig
from firmware_py.config import ECU_SWITCH_BAND_MPS
from firmware_py.laws import LawGains
from sim_plant.cli.options import ControllerSpec
from sim_plant.cli.sil import run_sil
from sim_plant.closedloop.node import SensorModel
from sim_plant.offline import metrics
from sim_plant.physics.params import VehicleParams
from sim_plant.physics.roads import Harmonic, Pulse, iso8608
from sim_plant.report.cases import steady_window

RATE_HZ = 500.0
SIGNALS = ("a_g", "a_theta", "a_phi", "F_t1")
ACCEL_BIAS_MPS2 = 0.2
ACCEL_NOISE_MPS2 = 0.02
VELOCITY_NOISE_MPS = 0.005
SENSOR_SEED = 1
PULSE_ONSET_S = 0.5
GOAL_RMS = 0.03
GOAL_PEAK = 0.25


@dataclass(frozen=True)
class Case:
    name: str
    road: object
    duration_s: float
    f_hz: float | None  # harmonic: window of whole periods; None: from skip_s to the end
    skip_s: float = 0.0


def cases(quick: bool) -> list[Case]:
    h = 6.0 if quick else 10.0
    out = []
    for f in (1.1, 1.5, 2.3):
        out.append(Case(f"harmonic {f:g} Hz", Harmonic(0.02, 0.02, f, 0.17), h, f))
        out.append(Case(f"asymmetric {f:g} Hz", Harmonic(0.025, 0.005, f, 0.17), h, f))
    out.append(
        Case(
            "pulse",
            Pulse(
                amp_left_m=0.02,
                amp_right_m=0.01,
                w0_radps=10.4,
                mu=3.0,
                rear_delay_s=0.17,
                start_s=PULSE_ONSET_S,
            ),
            3.0 if quick else 5.0,
            None,
            PULSE_ONSET_S,
        )
    )
    out.append(Case("ISO 8608 C, 50 km/h", _iso("C", 50.0), 10.0 if quick else 30.0, None, 2.0))
    return out


def _iso(road_class: str, speed_kmh: float, seed: int = 1):
    v = VehicleParams()
    speed = speed_kmh / 3.6
    return iso8608(road_class, speed, seed=seed, rear_delay_s=v.wheelbase_m / speed, right_scale=0.5)


def sensor_variants(band: float) -> dict[str, tuple[SensorModel, float]]:
    rng = random.Random(SENSOR_SEED)
    phases = tuple(round(rng.uniform(0.0, 0.001) / 2.5e-4) * 2.5e-4 for _ in range(4))
    accel = dict(
        kinds=("accel",) * 4,
        accel_bias_mps2=ACCEL_BIAS_MPS2,
        accel_noise_mps2=ACCEL_NOISE_MPS2,
        random_bias_signs=True,
        seed=SENSOR_SEED,
    )
    return {
        "ideal": (SensorModel(), 0.0),
        "ideal+band": (SensorModel(), band),
        "accel": (SensorModel(**accel), band),
        "accel-1k": (SensorModel(**accel, rate_hz=1000.0, phase_s=phases), band),
        "vel-noisy": (SensorModel(velocity_noise_mps=VELOCITY_NOISE_MPS, seed=SENSOR_SEED), band),
    }


def run_one(case: Case, sensor: SensorModel, band: float, ecu_config: EcuConfig | None = None):
    gains = LawGains(kd=3.0, m=2.0, switch_band_mps=band)
    cfg = (ecu_config or EcuConfig()).replace(gains=gains)
    res = run_sil(
        case.road,
        ControllerSpec("skyhook", gains),
        case.duration_s,
        RATE_HZ,
        sensor=sensor,
        ecu_config=cfg,
        record_rate_hz=1000.0,
    )
    if res.ecu.counters.handler_errors:
        raise RuntimeError(f"{case.name}: the ECU caught {res.ecu.counters.handler_errors} defects")
    return res


def figures(case: Case, trace) -> dict[str, float]:
    if case.f_hz is not None:
        w = trace.window(*steady_window(trace, case.f_hz, 4.0 if case.duration_s >= 10 else 2.0))
    else:
        w = trace.window(case.skip_s, None)
    out = {f"rms {n}": metrics.rms(w[n] - (w[n].mean() if n.startswith("F_t") else 0.0)) for n in SIGNALS}
    out["peak a_u1"] = metrics.peak(w["a_u1"])
    return out


def table(quick: bool, band: float, names=None) -> tuple[list[str], dict]:
    variants = sensor_variants(band)
    names = names or list(variants)
    rows = {}
    for case in cases(quick):
        ref = None
        for v in names:
            sensor, b = variants[v]
            res = run_one(case, sensor, b)
            fig = figures(case, res.trace)
            if v == "ideal":
                ref = fig
            rows[(case.name, v)] = (fig, ref, res.ecu)
    return names, rows


def print_table(names, rows, band: float) -> bool:
    keys = ["rms a_g", "rms a_theta", "rms a_phi", "rms F_t1", "peak a_u1"]
    print(f"switch band {band:g} m/s; ratios to ideal velocity sensors with Eq. 5 (1.000 = equal)")
    print("| case | sensors | " + " | ".join(keys) + " | ECU state | goal |")
    print("|---|---|" + "---|" * len(keys) + "---|---|")
    all_ok = True
    for (case, v), (fig, ref, ecu) in rows.items():
        if v == "ideal":
            cells = [f"{fig[k]:.4g}" for k in keys]
            print(f"| {case} | ideal (absolute) | " + " | ".join(cells) + f" | {ecu.state.name} | |")
            continue
        ratios = [fig[k] / ref[k] if ref[k] > 0 else math.nan for k in keys]
        ok = all(abs(r - 1) <= GOAL_RMS for r in ratios[:4]) and ratios[4] <= 1 + GOAL_PEAK
        if v.startswith("accel"):
            all_ok &= ok
        cells = [f"{r:.3f}" for r in ratios]
        print(
            f"| {case} | {v} | " + " | ".join(cells) + f" | {ecu.state.name} | {'met' if ok else 'NOT met'} |"
        )
    return all_ok


def plausibility_main(quick: bool) -> int:
    raise SystemExit("plausibility figures: not built yet")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--bands", help="compare switch bands, m/s (comma separated)")
    ap.add_argument("--band", type=float, default=ECU_SWITCH_BAND_MPS, help="switch band of the table")
    ap.add_argument("--plausibility", action="store_true", help="detection and false-alarm figures")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.plausibility:
        return plausibility_main(args.quick)
    if args.bands:
        for band in (float(b) for b in args.bands.split(",")):
            names, rows = table(args.quick, band, ["ideal", "ideal+band", "accel"])
            print_table(names, rows, band)
            print()
    else:
        names, rows = table(args.quick, args.band)
        ok = print_table(names, rows, args.band)
        print(
            f"\ngoal (RMS within {GOAL_RMS:.0%}, wheel peak within {GOAL_PEAK:.0%}) on every accel case: {'met' if ok else 'NOT met'}"
        )
    print(f"({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
