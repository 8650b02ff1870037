"""Closed loop over CAN against the offline run of the same case (docs/closed-loop.md table).

    python benchmarks/sil_vs_offline.py virtual
    scripts/with-vcan .venv/bin/python benchmarks/sil_vs_offline.py socketcan
"""
from sim_plant.cli_sil import run_sil
from sim_plant.cli_options import ControllerSpec
from sim_plant.roads import Harmonic, Pulse
from sim_plant.runner import simulate
from sim_plant.metrics import rms
from firmware_py.laws import LawGains, make_law
import sys
bus = sys.argv[1]
for name, road in (("harmonic", Harmonic(0.02, 0.02, 1.5, 0.17)), ("pulse", Pulse(0.02, 0.01, 10.4, 3.0, 0.17))):
    res = run_sil(road, ControllerSpec("skyhook", LawGains()), 6.0, 500.0, bus=bus)
    off = simulate(road, make_law("skyhook"), 6.0, 500.0, "mr")
    w = (lambda tr: tr.a_g[tr.t >= (3.0 if name == "harmonic" else 0.0)])
    a, b = rms(w(res.trace)), rms(w(off))
    print(f"{bus} {name}: sil {a:.5f} offline {b:.5f} diff {100*(a/b-1):+.3f} %  missed {res.stats.missed_commands}")
