"""Closed loop over CAN against the offline run of the same case (docs/closed-loop.md table).

python benchmarks/sil_vs_offline.py virtual
scripts/with-vcan .venv/bin/python benchmarks/sil_vs_offline.py socketcan
"""

import sys

from firmware_py.laws import LawGains, make_law
from sim_plant.closedloop.session import run_sil
from sim_plant.offline.metrics import rms
from sim_plant.offline.runner import simulate
from sim_plant.offline.spec import ControllerSpec
from sim_plant.physics.roads import Harmonic, Pulse

bus = sys.argv[1]
for name, road in (
    ("harmonic", Harmonic(0.02, 0.02, 1.5, 0.17)),
    ("pulse", Pulse(0.02, 0.01, 10.4, 3.0, 0.17)),
):
    res = run_sil(road, ControllerSpec("skyhook", LawGains()), 6.0, 500.0, bus=bus)
    off = simulate(road, make_law("skyhook"), 6.0, 500.0, "mr")
    t0 = 3.0 if name == "harmonic" else 0.0
    a, b = rms(res.trace.a_g[res.trace.t >= t0]), rms(off.a_g[off.t >= t0])
    print(
        f"{bus} {name}: sil {a:.5f} offline {b:.5f} diff {100 * (a / b - 1):+.3f} %  missed {res.stats.missed_commands}"
    )
