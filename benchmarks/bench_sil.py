"""Closed-loop figures: lockstep throughput, and real-time latency beside raw python-can round trips.

    python benchmarks/bench_sil.py                          # virtual bus only (lockstep throughput)
    scripts/with-vcan .venv/bin/python benchmarks/bench_sil.py --vcan vcan0   # adds SocketCAN figures

Throughput is simulated seconds per wall second. Latency (realtime pacing on SocketCAN, ECU in
its own process) is measured from the moment the plant has sent the last sensor frame of a cycle to
the moment the command computed from it (matched by InputCounterEcho) is received. The raw
round trip is a python-can echo process on the same bus in the same run: ping sent -> echoed
frame received, both through python-can's socketcan interface.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time

import can

from firmware_py.laws import LawGains
from sim_plant.closedloop.session import run_sil
from sim_plant.offline.spec import ControllerSpec
from sim_plant.physics.roads import Harmonic

ECHO = r"""
import can, sys
bus = can.Bus(interface="socketcan", channel=sys.argv[1])
print("ready", flush=True)
while True:
    m = bus.recv()
    if m.arbitration_id == 0x7F0:
        bus.send(can.Message(arbitration_id=0x7F1, data=m.data, is_extended_id=False))
    elif m.arbitration_id == 0x7F2:
        break
bus.shutdown()
"""


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def round_trips(channel: str, n: int) -> list[float]:
    echo = subprocess.Popen([sys.executable, "-c", ECHO, channel], stdout=subprocess.PIPE, text=True)
    assert echo.stdout.readline().strip() == "ready"
    out = []
    with can.Bus(interface="socketcan", channel=channel) as bus:
        for k in range(n):
            t0 = time.perf_counter()
            bus.send(can.Message(arbitration_id=0x7F0, data=k.to_bytes(4, "little"), is_extended_id=False))
            while True:
                m = bus.recv(2.0)
                if m is None:
                    raise RuntimeError("echo process did not answer")
                if m.arbitration_id == 0x7F1:
                    break
            out.append(time.perf_counter() - t0)
        bus.send(can.Message(arbitration_id=0x7F2, is_extended_id=False))
    echo.wait(10)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vcan", help="SocketCAN channel for the vcan figures (e.g. vcan0)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    args = ap.parse_args()

    road, spec = Harmonic(0.02, 0.02, 1.5, 0.17), ControllerSpec("skyhook", LawGains())
    print(
        f"# {platform.node()} {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d')}"
    )
    run_sil(road, spec, 0.2, 500.0)  # warm-up (imports, numba cache)
    res = run_sil(road, spec, args.duration, 500.0, bus="virtual")
    print(
        f"lockstep virtual  : {res.stats.sim_per_wall:6.2f} sim s / wall s  ({res.stats.cycles} cycles, "
        f"{res.stats.wall_s:.2f} s wall, missed {res.stats.missed_commands})"
    )
    if not args.vcan:
        return 0
    res = run_sil(road, spec, args.duration, 500.0, bus="socketcan", channel=args.vcan)
    print(
        f"lockstep socketcan: {res.stats.sim_per_wall:6.2f} sim s / wall s  ({res.stats.cycles} cycles, "
        f"{res.stats.wall_s:.2f} s wall, missed {res.stats.missed_commands})"
    )
    rtt_before = round_trips(args.vcan, 2000)
    res = run_sil(road, spec, args.duration, 500.0, bus="socketcan", channel=args.vcan, pace="realtime")
    rtt_after = round_trips(args.vcan, 2000)
    lat = res.stats.latencies_s
    rtt = rtt_before + rtt_after
    print(f"realtime socketcan: {len(lat)} of {res.stats.cycles} cycles answered within their period")
    for name, xs in (("sensor->command latency", lat), ("raw python-can round trip", rtt)):
        print(
            f"  {name:<26} p50 {pct(xs, 0.5) * 1e6:8.0f} us   p99 {pct(xs, 0.99) * 1e6:8.0f} us   "
            f"max {max(xs) * 1e6:8.0f} us   (n={len(xs)})"
        )
    print(f"  ratio of medians latency / round trip: {statistics.median(lat) / statistics.median(rtt):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
