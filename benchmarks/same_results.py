"""The closed loop's results of this tree against another commit's: identical to the last digit?

    python benchmarks/same_results.py [--base REV] [--report quick|full]
    python benchmarks/same_results.py --dirs BASE_REPORT HEAD_REPORT

A set of lockstep closed-loop runs (every road kind, velocity and accelerometer corners, sensor
noise, bus and driver faults) is run once against the base commit's sources (exported with
``git archive``) and once against this working tree, each in a fresh process with ``PYTHONPATH``
pointing at the tree under test. Each run's trace CSV, its bus counters and the ECU's counters
are hashed (SHA-256); the script prints one line per run and exits non-zero if any differs.
``--report`` also runs ``mr-sim report`` (``--quick`` or the whole report) on both trees and
compares every file under ``data/`` byte for byte (``metrics.json`` on its results: the commit,
command, machine, date and wall-clock times it records are left out); ``--dirs`` compares two
reports already written. Lockstep on the virtual bus is deterministic, so a speed change must
leave every digit as it was.
"""

from __future__ import annotations

import argparse
import filecmp
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from compare_commits import ROOT, export  # noqa: E402

#: name -> (road kind and options, sensor kinds, noise, faults spec strings, duration s)
RUNS = {
    "harmonic": ({"kind": "harmonic"}, ("velocity",) * 4, 0.0, (), 2.0),
    "sweep_point_7hz": (
        {"kind": "harmonic", "freq_hz": 7.0, "amp_left_m": 0.003},
        ("velocity",) * 4,
        0.0,
        (),
        1.0,
    ),
    "pulse": ({"kind": "pulse", "start_s": 0.1}, ("velocity",) * 4, 0.0, (), 2.0),
    "iso8608": ({"kind": "iso8608", "seed": 3}, ("velocity",) * 4, 0.0, (), 2.0),
    "sweep": ({"kind": "sweep", "sweep_s": 2.0}, ("velocity",) * 4, 0.0, (), 2.0),
    "accel_noisy": ({"kind": "harmonic"}, ("accel",) * 4, 0.05, (), 2.0),
    "mixed_faults": (
        {"kind": "pulse", "start_s": 0.1},
        ("velocity", "accel", "velocity", "accel"),
        0.0,
        ("drop:rate=0.05", "crc:rate=0.02", "open_load:corner=1,start=0.5,end=1.0"),
        2.0,
    ),
}


def child(out_dir: str) -> int:
    """Run every case in this process (the tree on ``PYTHONPATH``) and print a JSON of hashes."""
    from firmware_py.laws import LawGains
    from sim_plant.closedloop.faults import FaultInjector, parse_faults
    from sim_plant.closedloop.node import SensorModel
    from sim_plant.closedloop.session import run_sil
    from sim_plant.offline.spec import ControllerSpec
    from sim_plant.physics import roads

    spec = ControllerSpec("skyhook", LawGains(kd=3.0, m=2.0))
    out = {}
    for name, (road_kw, kinds, noise, faults, duration) in RUNS.items():
        kw = dict(road_kw)
        kind = kw.pop("kind")
        if kind == "harmonic":
            road = roads.Harmonic(**kw)
        elif kind == "pulse":
            road = roads.Pulse(**kw)
        elif kind == "sweep":
            road = roads.Sweep(**kw)
        else:
            road = roads.iso8608(**kw)
        sensor = SensorModel(kinds=kinds, velocity_noise_mps=noise, accel_noise_mps2=10 * noise, seed=5)
        injector = FaultInjector(parse_faults(list(faults)), seed=7) if faults else None
        res = run_sil(road, spec, duration, 500.0, sensor=sensor, injector=injector)
        path = os.path.join(out_dir, name + ".csv")
        res.trace.to_csv(path)
        h = hashlib.sha256(Path(path).read_bytes())
        st = res.stats
        h.update(
            repr((st.cycles, st.commands, st.missed_commands, st.frames_sent, st.frames_received)).encode()
        )
        h.update(repr(sorted(vars(res.ecu.counters).items())).encode())
        h.update(repr(sorted(res.node.driver.counters.rejected.items())).encode())
        out[name] = h.hexdigest()
    print(json.dumps(out))
    return 0


def run_tree(tree: Path, out_dir: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", out_dir]
    res = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if res.returncode:
        sys.exit(f"same_results: the run against {tree} failed: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def report_tree(tree: Path, out_dir: str, full: bool) -> None:
    env = dict(os.environ, PYTHONPATH=str(tree))
    quick = () if full else ("--quick",)
    cmd = [sys.executable, "-m", "sim_plant.cli.main", "report", *quick, "--out", out_dir]
    res = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if res.returncode:
        sys.exit(f"same_results: the report against {tree} failed: {res.stderr.strip().splitlines()[-1:]}")


#: What metrics.json records about the run itself rather than its results (the commit, the
#: command, the machine, the date, wall-clock times): left out of the comparison.
RUN_KEYS = ("commit", "command", "wall_s", "machine", "date")
CASE_RUN_KEYS = ("sil_wall_s",)


def results_of(metrics_path: str) -> dict:
    """metrics.json without what describes the run rather than its results."""
    with open(metrics_path) as f:
        m = json.load(f)
    for k in RUN_KEYS:
        m.get("setup", {}).pop(k, None)
    for case in m.get("cases", {}).values():
        for k in CASE_RUN_KEYS:
            case.pop(k, None)
    return m


def same_tree(a: str, b: str) -> list[str]:
    """Files under a and b (recursively) that differ or exist on one side only (metrics.json
    compared on its results)."""
    cmp = filecmp.dircmp(a, b)
    bad = [os.path.join(a, x) for x in cmp.left_only + cmp.right_only + cmp.funny_files]
    files = [f for f in cmp.common_files if f != "metrics.json"]
    _, mismatch, errors = filecmp.cmpfiles(a, b, files, shallow=False)
    bad += [os.path.join(a, x) for x in mismatch + errors]
    if "metrics.json" in cmp.common_files:
        if results_of(os.path.join(a, "metrics.json")) != results_of(os.path.join(b, "metrics.json")):
            bad.append(os.path.join(a, "metrics.json"))
    for sub in cmp.common_dirs:
        bad += same_tree(os.path.join(a, sub), os.path.join(b, sub))
    return bad


def compare_dirs(a: str, b: str) -> int:
    """Two reports' data folders, file by file; prints the verdict, returns the number differing."""
    da, db = os.path.join(a, "data"), os.path.join(b, "data")
    for d in (da, db):
        if not os.path.isdir(d):
            sys.exit(f"same_results: {d} is not a report's data folder")
    diff = same_tree(da, db)
    n = sum(len(f) for _, _, f in os.walk(db))
    print(
        f"report data {a} against {b}: {n} files, " + ("identical" if not diff else f"{len(diff)} DIFFERENT")
    )
    for f in diff:
        print(f"    {os.path.relpath(f, da)}")
    return len(diff)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD~1", help="commit to compare against (default HEAD~1)")
    ap.add_argument(
        "--report",
        choices=("quick", "full"),
        help="also run `mr-sim report` (--quick, or the whole report) on both trees and compare its data",
    )
    ap.add_argument(
        "--dirs",
        nargs=2,
        metavar=("BASE", "HEAD"),
        help="only compare the data of two reports already written",
    )
    ap.add_argument("--child", metavar="DIR", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child(args.child)
    if args.dirs:
        return 1 if compare_dirs(*args.dirs) else 0
    with tempfile.TemporaryDirectory(prefix="mr-same-") as tmp:
        base_tree = Path(tmp, "tree")
        base_short = export(args.base, base_tree)
        dirs = {side: os.path.join(tmp, side) for side in ("base", "head")}
        for d in dirs.values():
            os.makedirs(d)
        base = run_tree(base_tree, dirs["base"])
        head = run_tree(ROOT, dirs["head"])
        bad = 0
        print(f"closed-loop runs of this tree against {base_short} ({args.base}):")
        for name in RUNS:
            same = base[name] == head[name]
            bad += not same
            print(f"  {name:<18} {'identical' if same else 'DIFFERENT'} {head[name][:16]}")
        if args.report:
            rdirs = {side: os.path.join(tmp, "report-" + side) for side in ("base", "head")}
            report_tree(base_tree, rdirs["base"], args.report == "full")
            report_tree(ROOT, rdirs["head"], args.report == "full")
            bad += bool(compare_dirs(rdirs["base"], rdirs["head"]))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
