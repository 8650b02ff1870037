"""Cost of the E2E CRC: the table-driven pure-Python CRC8 of can_dbc.e2e against the C
``calculate_crc8`` of ``autosar-e2e`` (when installed), per frame and inside an ECU cycle.

    python benchmarks/bench_crc.py [--frames N] [--cycles N] [--rounds N]

Per frame: the CRC of one 8-byte frame with the data ID's part precomputed, as the codec runs it.
Per cycle: benchmarks/bench_ecu.py's cycle (4 sensor frames in, one command out: 5 CRCs) with
``can_dbc.e2e.frame_crc`` being each implementation in turn, interleaved over ``--rounds``.
Figures on a shared machine are noisy: read the ratios of one run, not the absolute values.
Under an emulator (qemu-user) the figures are no speed figures at all.
"""

from __future__ import annotations

import argparse
import platform
import random
import sys
import time

from bench_ecu import bench_cycles

from can_dbc import e2e


def _c_frame_crc():
    try:
        from e2e.crc import calculate_crc8
    except ImportError:
        return None

    def frame_crc(data_id: int, payload, id_crc: int | None = None) -> int:
        start = calculate_crc8(bytes((data_id & 0xFF, (data_id >> 8) & 0xFF))) if id_crc is None else id_crc
        return calculate_crc8(memoryview(payload)[1:], start, False)

    return frame_crc


def per_frame_ns(frame_crc, n: int) -> float:
    rng = random.Random(1)
    data_id = 0x1110
    id_crc = e2e.data_id_crc(data_id)
    payloads = [bytearray(rng.randbytes(8)) for _ in range(256)]
    perf = time.perf_counter_ns
    best = float("inf")
    for _ in range(5):
        t0 = perf()
        for k in range(n):
            frame_crc(data_id, payloads[k & 255], id_crc)
        best = min(best, (perf() - t0) / n)
    return best


def empty_call_ns(n: int) -> float:
    def nothing(data_id, payload, id_crc=None):
        return 0

    return per_frame_ns(nothing, n)


def cycle_p50_us(frame_crc, cycles: int) -> float:
    saved = e2e.frame_crc
    e2e.frame_crc = frame_crc
    try:
        bench_cycles(max(500, cycles // 10), "velocity", "skyhook")
        ns, _ = bench_cycles(cycles, "velocity", "skyhook")
    finally:
        e2e.frame_crc = saved
    ns.sort()
    return ns[len(ns) // 2] / 1000.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--cycles", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    c_crc = _c_frame_crc()
    print(f"python {platform.python_version()} on {platform.machine()}")
    call = empty_call_ns(args.frames)
    py = per_frame_ns(e2e.frame_crc, args.frames)
    print(
        f"one 8-byte frame CRC, best of 5 x {args.frames}: pure Python {py:.0f} ns (a bare call: {call:.0f} ns)"
    )
    if c_crc is None:
        print("autosar-e2e (C) is not installed: no comparison")
        return 0
    c = per_frame_ns(c_crc, args.frames)
    print(f"  C calculate_crc8 {c:.0f} ns; pure / C = {py / c:.2f}; difference {py - c:.0f} ns per frame")
    p50 = {"py": [], "C": []}
    for _ in range(args.rounds):
        p50["C"].append(cycle_p50_us(c_crc, args.cycles))
        p50["py"].append(cycle_p50_us(e2e.frame_crc, args.cycles))
    best_py, best_c = min(p50["py"]), min(p50["C"])
    print(
        f"ECU cycle p50 (4 frames in, 1 out), best of {args.rounds} interleaved rounds x {args.cycles}: "
        f"pure {best_py:.1f} us, C {best_c:.1f} us; pure / C = {best_py / best_c:.3f} "
        f"(+{best_py - best_c:.1f} us per cycle)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
