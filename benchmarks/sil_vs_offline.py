"""Closed loop over CAN against the offline run of the same case (docs/closed-loop.md table).

    python benchmarks/sil_vs_offline.py [virtual]
    scripts/with-vcan .venv/bin/python benchmarks/sil_vs_offline.py socketcan [--channel vcan0]

Body acceleration RMS of the closed loop (the firmware over the bus, lockstep) beside the same
law run offline (no bus), on the harmonic (over the second half of the run) and the pulse road. Prints figures only.
"""

from __future__ import annotations

import argparse

from firmware_py.laws import LawGains
from sim_plant.closedloop.session import BUSES, run_sil
from sim_plant.offline.metrics import rms
from sim_plant.offline.runner import simulate
from sim_plant.offline.spec import ControllerSpec
from sim_plant.physics.roads import Harmonic, Pulse

RATE_HZ = 500.0
CASES = (
    ("harmonic", Harmonic(0.02, 0.02, 1.5, 0.17), 0.5),  # RMS from this share of the run on
    ("pulse", Pulse(0.02, 0.01, 10.4, 3.0, 0.17), 0.0),
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "bus", nargs="?", choices=BUSES, default="virtual", help="python-can bus (default virtual)"
    )
    ap.add_argument("--channel", help="SocketCAN channel (default vcan0)")
    ap.add_argument("--duration", type=float, default=6.0, help="simulated seconds per run (default 6)")
    args = ap.parse_args(argv)
    spec = ControllerSpec("skyhook", LawGains())
    for name, road, share in CASES:
        t0 = share * args.duration  # the harmonic from 3 s of the default 6 s: steady state
        res = run_sil(road, spec, args.duration, RATE_HZ, bus=args.bus, channel=args.channel)
        off = simulate(road, spec.make(), args.duration, RATE_HZ, "mr")
        a, b = rms(res.trace.a_g[res.trace.t >= t0]), rms(off.a_g[off.t >= t0])
        print(
            f"{args.bus} {name}: sil {a:.5f} offline {b:.5f} diff {100 * (a / b - 1):+.3f} %  "
            f"missed {res.stats.missed_commands}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
