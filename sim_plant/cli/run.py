"""``mr-sim run``: one offline run (plant plus controller, no bus); prints a summary, writes CSV."""

from __future__ import annotations

import argparse
import time

from sim_plant.cli.options import (
    add_road_and_control_args,
    controller_spec_from_args,
    params_from_args,
    road_from_args,
    select_columns,
)
from sim_plant.offline.metrics import summary
from sim_plant.offline.runner import simulate


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run",
        help="simulate the car on a road with a control law",
        description="Simulate the car on a road with a control law (no bus).",
        allow_abbrev=False,
    )
    add_road_and_control_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    road = road_from_args(args, params)
    spec = controller_spec_from_args(args)
    wall = time.perf_counter()
    trace = simulate(
        road,
        spec.make(),
        args.duration,
        args.rate,
        spec.suspension,
        params.vehicle,
        params.damper,
        params.driver,
        args.dt,
        args.record_rate,
    )
    wall = time.perf_counter() - wall
    out = select_columns(trace, args.columns)
    if args.out:
        out.to_csv(args.out)
    s = summary(trace, vehicle=params.vehicle)
    print(
        f"{args.road} road, {spec.name} ({spec.suspension}), {args.duration:g} s at {args.rate:g} Hz "
        f"in {wall:.2f} s wall"
    )
    print(
        f"  rms a_g {s['rms_a_g']:.4f} m/s^2   peak a_g {s['peak_a_g']:.4f} m/s^2   "
        f"rms a_theta {s['rms_a_theta']:.4f}   rms a_phi {s['rms_a_phi']:.4f} rad/s^2"
    )
    print(
        "  DLC "
        + "  ".join(f"{s[f'DLC_{k}']:.4f}" for k in range(1, 5))
        + (f"   T_ag {s['T_ag']:.4f}" if "T_ag" in s else "")
    )
    if args.out:
        print(f"  wrote {len(out)} rows x {len(out.names)} columns to {args.out}")
    return 0
