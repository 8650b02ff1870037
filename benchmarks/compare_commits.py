"""Speed of this tree against another commit, measured side by side in one run.

    python benchmarks/compare_commits.py [--base REV] [--rounds N] [--cycles N] [--sil-duration S]

The base commit's sources are exported with ``git archive`` into a temporary folder; then
``benchmarks/speed_probe.py`` (this tree's copy, so both sides are measured the same way) runs
alternately against the base tree and this working tree, ``--rounds`` times each, every run in a
fresh process with ``PYTHONPATH`` pointing at the tree under test (same interpreter, same installed
dependencies). Each figure is the median over the rounds, every ECU figure also in units of one
cantools decode measured in that same process, and the table gives head / base. Alternating the
two trees spreads the machine's slow and fast moments over both.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PROBE = HERE / "speed_probe.py"


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def export(rev: str, dest: Path) -> str:
    """The sources of ``rev`` into ``dest``; returns its short hash."""
    short = _git("rev-parse", "--short", rev)
    data = subprocess.run(["git", "archive", rev], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return short


def probe(tree: Path, args: argparse.Namespace) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(PROBE), "--json", "--cycles", str(args.cycles)]
    cmd += ["--sil-duration", str(args.sil_duration)] if args.sil_duration > 0 else ["--no-sil"]
    out = subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def figures(run: dict) -> dict[str, float]:
    unit = run["cantools_decode_us"]
    out = {"cantools decode, us": unit}
    if "codec" in run:
        out["sensor frame decode, decodes"] = run["codec"]["sensor_decode_us"] / unit
        out["command message_for, decodes"] = run["codec"]["command_encode_us"] / unit
        if "command_raw_frame_us" in run["codec"]:
            out["command raw encode + Message, decodes"] = run["codec"]["command_raw_frame_us"] / unit
    for kind, r in run["ecu"].items():
        u = r.get("unit_us", unit)  # the decode timed during the cycles, where the probe times it
        for q in ("p50", "p99", "p999"):
            out[f"ECU cycle {kind} {q}, decodes"] = r[f"{q}_us"] / u
        for q in ("p50", "p99", "p999"):
            if f"cpu_{q}_us" in r:
                out[f"ECU cycle {kind} CPU {q}, decodes"] = r[f"cpu_{q}_us"] / u
        out[f"ECU cycle {kind} alloc peak, B"] = r["alloc_peak_bytes_per_cycle_p50"]
        if "ref_cpu_p50_us" in r:  # the machine's spread of a constant workload, in this run
            for q in ("p50", "p99"):
                out[f"reference {r['ref_decodes']} decodes {kind} run {q}"] = r[f"ref_cpu_{q}_us"] / u
    for kind, r in run.get("ecu_driver_offset", {}).items():
        u = r["unit_us"]
        for q in ("p50", "p99", "p999"):
            out[f"ECU {kind} CPU {q}, driver at offsets"] = r[f"cpu_{q}_us"] / u
        out[f"ECU {kind} CPU max, driver at offsets"] = r["cpu_max_us"] / u
    if "sil" in run:
        out["closed loop, sim s / wall s"] = run["sil"]["sim_per_wall"]
        if "sim_per_cpu" in run["sil"]:
            out["closed loop, sim s / CPU s"] = run["sil"]["sim_per_cpu"]
        f = run["floor"]
        out["plant step per period, decodes"] = f["plant_advance_us"] / unit
        out["driver decode, decodes"] = f["driver_decode_us"] / unit
        out["virtual bus 5 frames, decodes"] = f["virtual_bus_5_frames_us"] / unit
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD~1", help="commit to compare against (default HEAD~1)")
    ap.add_argument("--rounds", type=int, default=3, help="runs per tree, alternating (default 3)")
    ap.add_argument("--cycles", type=int, default=20_000, help="ECU cycles per kind and run")
    ap.add_argument("--sil-duration", type=float, default=4.0, help="closed-loop simulated s (0: none)")
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.cycles < 100 or args.sil_duration < 0:
        ap.error("--rounds >= 1, --cycles >= 100 and --sil-duration >= 0 are required")
    head = _git("rev-parse", "--short", "HEAD")
    dirty = " (with uncommitted changes)" if _git("status", "--porcelain", "--untracked-files=no") else ""
    with tempfile.TemporaryDirectory(prefix="mr-base-") as tmp:
        base_short = export(args.base, Path(tmp))
        runs: dict[str, list[dict[str, float]]] = {"base": [], "head": []}
        for k in range(args.rounds):
            for side, tree in (("base", Path(tmp)), ("head", ROOT)):
                print(f"round {k + 1}/{args.rounds}: {side}", file=sys.stderr, flush=True)
                runs[side].append(figures(probe(tree, args)))
    print(
        f"head {head}{dirty} against base {base_short} ({args.base}), {args.rounds} alternating rounds each"
    )
    print(f"{'figure':<40} {'base':>10} {'head':>10} {'head/base':>10}")
    for name in runs["head"][0]:
        in_base = [r[name] for r in runs["base"] if name in r]
        b = statistics.median(in_base) if in_base else float("nan")  # nan: the base has no such figure
        h = statistics.median(r[name] for r in runs["head"])
        print(f"{name:<40} {b:>10.2f} {h:>10.2f} {h / b if b else float('nan'):>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
