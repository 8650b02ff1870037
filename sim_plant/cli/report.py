"""``mr-sim report``: the paper's MR-versus-passive analysis, end to end.

    mr-sim report --out DIR [--only harmonic,sweep] [--quick] [--jobs N]

Parses the options and calls :func:`sim_plant.report.build.write_report`.
"""

from __future__ import annotations

import argparse
import os

from sim_plant.report.build import parse_cases, write_report
from sim_plant.report.cases import CASE_NAMES, Plan


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "report",
        help="the paper's MR-versus-passive analysis: figures, tables, report.md",
        description="Run the paper's Section 4 cases (MR through the firmware over CAN, "
        "passive offline) and write figures, CSV data and report.md/.html.",
        allow_abbrev=False,
    )
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument(
        "--only", metavar="CASE[,CASE]", help=f"cases to run, from {','.join(CASE_NAMES)} (default all)"
    )
    p.add_argument("--quick", action="store_true", help="short runs and few frequencies (for tests)")
    p.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="processes for the closed-loop runs (default 2)",
    )
    p.add_argument("--no-bar", action="store_true", help="progress as lines even on a terminal (no tqdm bar)")
    return p


def run(args: argparse.Namespace) -> int:
    cases = parse_cases(args.only)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    argv = (
        ["mr-sim", "report", "--out", args.out]
        + (["--only", ",".join(cases)] if args.only else [])
        + (["--quick"] if args.quick else [])
        + ["--jobs", str(args.jobs)]
    )
    write_report(
        args.out,
        cases,
        Plan.make(args.quick),
        args.jobs,
        " ".join(argv),
        bar=False if args.no_bar else None,
    )
    return 0
