"""``mr-sim metrics RUN.csv``: RMS, peak, T_ag, DLC_i, Wk-weighted RMS over a time window."""

from __future__ import annotations

import argparse

from sim_plant.cli.options import params_from_args
from sim_plant.offline.metrics import summary
from sim_plant.physics.trace import Trace


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "metrics",
        help="metrics of a recorded run (CSV from mr-sim run --out)",
        description="RMS and peak values, T_ag, DLC_i and ISO 2631-1 Wk RMS of a run.",
        allow_abbrev=False,
    )
    p.add_argument("csv", help="CSV written by mr-sim run --out")
    p.add_argument("--start", type=float, help="window start, s")
    p.add_argument("--end", type=float, help="window end, s")
    p.add_argument("--params", help="TOML parameter file (for the static tyre loads of DLC_i)")
    return p


def run(args: argparse.Namespace) -> int:
    if args.start is not None and args.end is not None and args.end <= args.start:
        raise ValueError(f"--end ({args.end}) must be after --start ({args.start})")
    trace = Trace.from_csv(args.csv)
    s = summary(trace, args.start, args.end, params_from_args(args).vehicle)
    print(f"window {s['start_s']:.4f} .. {s['end_s']:.4f} s, {int(s['samples'])} samples")
    names = [k[4:] for k in s if k.startswith("rms_")]
    if names:
        print(f"{'signal':>10} {'rms':>12} {'peak':>12}")
        for n in names:
            print(f"{n:>10} {s['rms_' + n]:12.6g} {s['peak_' + n]:12.6g}")
    for k in ("T_ag", "DLC_1", "DLC_2", "DLC_3", "DLC_4", "wk_rms_a_g", "settling_a_g_s"):
        if k in s:
            print(f"{k:>14} {s[k]:.6g}")
    return 0
