"""Random sensor-frame loss against ride comfort: at what loss rate does MR stop beating passive?

    .venv/bin/python benchmarks/loss_sweep.py [--seeds 3] [--duration 6] [--rates 0,0.1,...]

The closed loop (embedded ECU, lockstep, 500 Hz) on the harmonic road (2 cm, 1.5 Hz, rear delay
0.17 s), with ``DropRandom`` on the four SNS_xx_Velocity frames — the fault that
``mr-sim sil --fault drop:rate=R,frames=SNS_FL_Velocity+SNS_FR_Velocity+SNS_RL_Velocity+SNS_RR_Velocity``
injects. Body (heave) acceleration RMS from 2 s to the end (whole periods of 1.5 Hz), against
the passive car over the same window, and against the car held at the ECU's fail-safe current
on every corner (what the ECU falls back to when it has no usable input). Per rate: RMS (mean,
min, max over seeds), share of cycles in each ECU state, frames the ECU rejected. For each
reference, the grid is refined between the last rate at which MR beats it for every seed and the
first at which it does not. Prints figures only.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from can_dbc.codec import CORNERS, default_matrix
from firmware_py import EcuConfig
from firmware_py.laws import LawGains, make_law
from sim_plant.closedloop.faults import DropRandom, FaultInjector
from sim_plant.closedloop.session import run_sil
from sim_plant.offline.metrics import rms
from sim_plant.offline.runner import simulate
from sim_plant.offline.spec import ControllerSpec
from sim_plant.physics.roads import Harmonic

RATE_HZ = 500.0
SETTLE_S = 2.0
ROAD = Harmonic(amp_left_m=0.02, amp_right_m=0.02, freq_hz=1.5, rear_delay_s=0.17)
FRAMES = tuple(f"SNS_{c}_Velocity" for c in CORNERS)
STATES = ("Startup", "Running", "Degraded", "FailSafe")
M = default_matrix()
CMD_ID = M.frame_id("DMP_Command")


class ModeCounter:
    """FaultInjector hooks that also count the EcuMode of every DMP_Command sent."""

    def __init__(self, inj: FaultInjector):
        self.inj = inj
        self.modes = [0, 0, 0, 0]

    def on_cycle(self, k):
        self.inj.on_cycle(k)

    def filter(self, msgs, t_s, rx=False):
        msgs = list(msgs)
        if rx:
            for m in msgs:
                if m.arbitration_id == CMD_ID:
                    d = M.decode_message(m)
                    if d.value is not None:
                        self.modes[d.value.mode] += 1
        return self.inj.filter(msgs, t_s, rx)


MAX_COUNTER_JUMP = 1  # the ECU's inputs.max_counter_jump (--max-counter-jump)


def one(rate: float, seed: int, duration_s: float):
    probe = ModeCounter(FaultInjector([DropRandom(rate=rate, frames=FRAMES)], seed=seed))
    res = run_sil(
        ROAD,
        ControllerSpec("skyhook", LawGains()),
        duration_s,
        RATE_HZ,
        injector=probe,
        record_rate_hz=RATE_HZ,
        ecu_config=EcuConfig(max_counter_jump=MAX_COUNTER_JUMP),
    )
    assert res.ecu.counters.handler_errors == 0
    r = rms(res.trace.window(SETTLE_S, duration_s)["a_g"])
    return r, probe.modes, res.ecu.counters.rejected_total


def row(rate, seeds, duration_s, refs):
    """One printed line; returns, per reference RMS, whether MR beat it for every seed."""
    rs, modes, rejected = [], np.zeros(4), 0
    for s in seeds:
        r, m, rej = one(rate, s, duration_s)
        rs.append(r)
        modes += m
        rejected += rej
    share = 100 * modes / modes.sum()
    beats = [all(r < ref for r in rs) for ref in refs]
    print(
        f"{100 * rate:6.1f} %  {np.mean(rs):.4f}  {min(rs):.4f}  {max(rs):.4f}  "
        + "  ".join(
            f"{100 * (np.mean(rs) / ref - 1):+6.1f} % {'yes' if b else 'NO ':>3}"
            for ref, b in zip(refs, beats)
        )
        + "  "
        + "  ".join(f"{x:5.1f}" for x in share)
        + f"  {rejected / len(seeds):8.0f}",
        flush=True,
    )
    return beats


def crossing(name, results, rates, seeds, duration_s, refs, k, refine):
    """Refine and print where MR stops beating reference k."""
    last_yes = first_no = None
    for rate, beats in zip(rates, results):
        if beats[k] and first_no is None:
            last_yes = rate
        elif not beats[k] and first_no is None:
            first_no = rate
    if first_no is None:
        print(f"vs {name}: MR beats it at every loss rate tried (up to {100 * rates[-1]:.1f} %)")
        return
    if last_yes is None:
        print(f"vs {name}: MR does not beat it even at {100 * first_no:.1f} % loss")
        return
    if refine > 0:
        print(f"vs {name}: refining between {100 * last_yes:.1f} % and {100 * first_no:.1f} %")
        for rate in np.linspace(last_yes, first_no, refine + 2)[1:-1]:
            if row(float(rate), seeds, duration_s, refs)[k]:
                last_yes = float(rate)
            else:
                first_no = float(rate)
                break
    print(
        f"vs {name}: MR no longer beats it (for every seed) from {100 * first_no:.1f} % loss; "
        f"last rate that still does: {100 * last_yes:.1f} %"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per rate (default 3)")
    ap.add_argument("--duration", type=float, default=6.0, help="simulated seconds per run (default 6)")
    ap.add_argument(
        "--rates",
        default="0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,0.95,0.99,1.0",
        help="loss rates, comma-separated",
    )
    ap.add_argument("--refine", type=int, default=4, help="extra rates between the bracketing grid points")
    ap.add_argument(
        "--max-counter-jump",
        type=int,
        default=1,
        help="the ECU's inputs.max_counter_jump (default 1: a frame after a lost one is dropped)",
    )
    a = ap.parse_args(argv)
    global MAX_COUNTER_JUMP
    MAX_COUNTER_JUMP = a.max_counter_jump
    print(f"ECU inputs.max_counter_jump = {MAX_COUNTER_JUMP}")
    seeds = list(range(1, a.seeds + 1))
    rates = [float(x) for x in a.rates.split(",")]
    t0 = time.perf_counter()
    window = (SETTLE_S, a.duration)
    passive = rms(simulate(ROAD, None, a.duration, RATE_HZ, "passive").window(*window)["a_g"])
    fs_a = EcuConfig().failsafe_current_a
    held = make_law("constant", LawGains(constant_a=fs_a))
    failsafe = rms(simulate(ROAD, held, a.duration, RATE_HZ, "mr").window(*window)["a_g"])
    clean = one(0.0, 0, a.duration)[0]
    refs = (passive, failsafe)
    print(
        f"{platform.python_version()} on {platform.machine()}; harmonic 2 cm 1.5 Hz, delay 0.17 s; "
        f"{a.duration:g} s per run, RMS from {SETTLE_S:g} s; seeds {seeds}"
    )
    print(
        f"rms a_g: passive {passive:.4f}, MR held at the fail-safe {fs_a:g} A {failsafe:.4f}, "
        f"MR without loss {clean:.4f} m/s^2"
    )
    print(
        "  loss    mean     min     max   vs passive     vs fail-safe  "
        + "  ".join(f"{s[:5]:>5}" for s in STATES)
        + "  rejected/run   (state shares in % of cycles)"
    )
    results = [row(rate, seeds, a.duration, refs) for rate in rates]
    for k, name in enumerate(("passive", "the fail-safe current")):
        worse = [f"{100 * r:g}" for r, b in zip(rates, results) if not b[k]]
        print(f"grid rates (%) at which some seed does not beat {name}: {', '.join(worse) or 'none'}")
    crossing("passive", results, rates, seeds, a.duration, refs, 0, a.refine)
    crossing(f"the fail-safe {fs_a:g} A", results, rates, seeds, a.duration, refs, 1, a.refine)
    print(f"wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
