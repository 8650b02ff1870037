"""Plant speed and accuracy figures (printed; nothing is asserted).

    .venv/bin/python benchmarks/bench_plant.py [--quick]

1. One car with the modified skyhook law in the loop at 1 kHz (fused numba path), no bus:
   real-time factor at the default step, and the error of the body acceleration RMS against a
   converged reference (same loop, step 1/64 ms) for several steps.
2. The same run through the generic Python-callable path (Plant.advance per control period).
3. A plain per-step Python loop (uncompiled derivative, same RK4) in the same process.
4. The paper's frequency sweep: 100 frequencies 0.5-25 Hz, passive and MR skyhook, steady state.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

from firmware_py.laws import make_law
from sim_plant.offline.metrics import peak, psd, settling_time
from sim_plant.offline.runner import simulate
from sim_plant.offline.sweep import frequency_sweep
from sim_plant.physics.integrator import DEFAULT_DT_S, rk4_reference_step
from sim_plant.physics.model import pack_params, static_state
from sim_plant.physics.params import DamperParams, DriverParams, VehicleParams
from sim_plant.physics.roads import Harmonic, Pulse, iso8608


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def best_of(fn, repeat=3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--paper", action="store_true", help="print the side-by-side with the paper instead")
    args = ap.parse_args()
    if args.paper:
        paper_comparison()
        return

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"numba {numba.__version__} ({numba.get_num_threads()} threads), python {platform.python_version()}"
    )
    sky = make_law("skyhook")
    duration = 5.0 if args.quick else 20.0
    roads = {
        "harmonic 2 cm 1.5 Hz": Harmonic(0.02, 0.02, 1.5, 0.17),
        "ISO 8608 class C 50 km/h": iso8608("C", 50 / 3.6, seed=1),
    }
    simulate(roads["harmonic 2 cm 1.5 Hz"], sky, 0.1)  # compile / load cache

    print(f"\n1. one car, skyhook in the loop at 1 kHz, {duration:g} s simulated, fused path")
    for label, road in roads.items():
        wall, tr = best_of(lambda road=road: simulate(road, sky, duration, 1000.0))
        ref = simulate(road, sky, duration, 1000.0, dt_s=1e-3 / 64)
        keep = tr.t >= 1.0
        ref_rms = rms(ref.a_g[keep])
        print(
            f"   {label}: {wall * 1e3:.1f} ms wall = {duration / wall:.0f}x real time at dt "
            f"{DEFAULT_DT_S * 1e3:g} ms"
        )
        for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
            got = simulate(road, sky, duration, 1000.0, dt_s=dt)
            err = abs(rms(got.a_g[keep]) / ref_rms - 1)
            t_run, _ = best_of(lambda road=road, dt=dt: simulate(road, sky, duration, 1000.0, dt_s=dt))
            print(
                f"      dt {dt * 1e3:6.4f} ms: a_g RMS error {err:.2e} vs dt 1/64 ms,"
                f" {duration / t_run:5.0f}x real time"
            )

    road = roads["harmonic 2 cm 1.5 Hz"]
    print("\n2. generic Python-callable controller (Plant.advance once per 1 ms period)")
    d2 = duration / 4
    wall_g, _ = best_of(lambda: simulate(road, lambda vb, vw: sky(vb, vw), d2, 1000.0), 1)
    wall_f, _ = best_of(lambda: simulate(road, sky, d2, 1000.0))
    print(
        f"   {d2:g} s: {wall_g:.3f} s wall = {d2 / wall_g:.1f}x real time; fused is {wall_g / wall_f:.0f}x faster"
    )

    print("\n3. plain per-step Python loop (uncompiled derivative, same RK4, same law), same process")
    d3 = 0.2
    p = pack_params(VehicleParams(), DamperParams(), DriverParams(), "mr")
    x = static_state(VehicleParams(), DamperParams(), "mr")
    h = DEFAULT_DT_S
    n = int(round(d3 / h))
    t0 = time.perf_counter()
    cmd = np.zeros(4)
    for j in range(n):
        t = j * h
        if j % 4 == 0:
            vb = x[7] + p[19:23] * x[8] + p[23:27] * x[9]
            cmd = sky(vb, x[10:14])
        xr = road.displacement(np.array([t, t + h / 2, t + h]))
        x = rk4_reference_step(x, cmd, xr[0], xr[1], xr[2], p, h)
    wall_py = time.perf_counter() - t0
    wall_f3, _ = best_of(lambda: simulate(road, sky, d3, 1000.0))
    print(
        f"   {d3:g} s: {wall_py:.2f} s wall = {d3 / wall_py:.2f}x real time; "
        f"fused path is {wall_py / wall_f3:.0f}x faster"
    )

    print("\n4. paper's sweep: 100 frequencies 0.5-25 Hz (log), passive + MR skyhook, steady state")
    freqs = np.geomspace(0.5, 25.0, 100)
    frequency_sweep(freqs[:2], sky, "mr", settle_s=0.5, measure_s=0.5)  # warm
    t0 = time.perf_counter()
    passive = frequency_sweep(freqs, None, "passive")
    mr = frequency_sweep(freqs, sky, "mr")
    wall_s = time.perf_counter() - t0
    sim_s = 2 * 100 * (5.0 + 2.0)
    print(
        f"   {wall_s:.2f} s wall for {sim_s:.0f} s simulated ({sim_s / wall_s:.0f}x real time overall), "
        f"settle 5 s + 2 s measured per run"
    )
    kp, km = int(np.argmax(passive.t_ag)), int(np.argmax(mr.t_ag))
    print(
        f"   T_ag peak: passive {passive.t_ag[kp]:.3f} at {freqs[kp]:.2f} Hz, MR skyhook {mr.t_ag[km]:.3f} "
        f"at {freqs[km]:.2f} Hz ({100 * (mr.t_ag[km] / passive.t_ag[kp] - 1):+.0f} %)"
    )
    band = (freqs >= 2) & (freqs <= 8)
    print(f"   2-8 Hz mean T_ag: passive {passive.t_ag[band].mean():.3f}, MR {mr.t_ag[band].mean():.3f}")


def paper_comparison() -> None:
    """The cases of the paper's Section 4, passive against MR skyhook (docs/model.md table)."""

    sky = make_law("skyhook")
    cars = (("passive", None, "passive"), ("MR skyhook", sky, "mr"))
    for label, ctl, susp in cars:
        tr = simulate(Harmonic(0.02, 0.02, 1.5, 0.17), ctl, 8.0, suspension=susp).window(4, 8)
        print(
            f"harmonic 2 cm 1.5 Hz, {label}: peak a_g {peak(tr.a_g):.3f}, peak a_u1 {peak(tr.a_u1):.3f} m/s^2"
        )
    for label, ctl, susp in cars:
        tr = simulate(Harmonic(0.025, 0.005, 1.5, 0.17), ctl, 8.0, suspension=susp).window(4, 8)
        print(
            f"asymmetric 2.5/0.5 cm, {label}: peak a_theta {peak(tr.a_theta):.3f}, peak a_phi {peak(tr.a_phi):.3f}"
        )
    for label, ctl, susp in cars:
        tr = simulate(Pulse(), ctl, 5.0, suspension=susp)
        print(
            f"pulse, {label}: "
            + ", ".join(
                f"{n} peak {peak(tr[n]):.3f} settle {settling_time(tr.t, tr[n]):.2f} s"
                for n in ("a_g", "a_theta", "a_phi", "F_t1")
            )
        )
    road = iso8608("C", 50 / 3.6, seed=1)
    for label, ctl, susp in cars:
        tr = simulate(road, ctl, 60.0, suspension=susp).window(2, 60)
        parts = []
        for n in ("a_g", "a_theta", "F_t1"):
            f, p = psd(tr[n], 1000.0)
            lo, hi = (f >= 0.5) & (f <= 2), (f > 2) & (f <= 8)
            parts.append(
                f"{n} power 0.5-2 Hz {np.trapezoid(p[lo], f[lo]):.4g}, 2-8 Hz {np.trapezoid(p[hi], f[hi]):.4g}"
            )
        print(f"ISO C 50 km/h, {label}: " + "; ".join(parts))


if __name__ == "__main__":
    main()
