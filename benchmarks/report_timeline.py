"""When each piece of ``mr-sim report`` runs, in which process, and for how long.

    python benchmarks/report_timeline.py [--out DIR] [--jobs N] [--quick] [--width COLUMNS]

Runs the whole report (as ``mr-sim report --out DIR``) with the pieces it is made of timed in
every process: each run (closed loop in a worker, passive in the main process), each CSV written,
the offline sweeps, each case's analysis and figure, and the markdown. Prints one line per piece
(process, start and end from the report's start, wall and CPU seconds), then each process's busy
and CPU time and a chart of the processes against time. The report written is the ordinary one;
only the timing is added around the functions it calls. This script imports the figures module
(matplotlib) before the report starts, to time its functions: the imports it prints are its own,
not those of ``mr-sim report``, which imports matplotlib after the workers have started.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

T_IMPORT0 = time.perf_counter()
from sim_plant.physics.trace import Trace  # noqa: E402
from sim_plant.report import build  # noqa: E402
from sim_plant.report import cases as rc  # noqa: E402
from sim_plant.report import figures as figs  # noqa: E402

IMPORT_S = time.perf_counter() - T_IMPORT0


class Recorder:
    """Appends one JSON line per timed piece to a file every process (the forked workers too)
    writes to; ``perf_counter`` is the system's monotonic clock, the same in every process."""

    def __init__(self, path: str) -> None:
        self.path = path

    def event(self, what: str, t0: float, t1: float, cpu_s: float) -> None:
        line = json.dumps({"pid": os.getpid(), "what": what, "t0": t0, "t1": t1, "cpu_s": cpu_s})
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)

    def wrap(self, fn: Callable[..., Any], name: Callable[..., str]) -> Callable[..., Any]:
        def timed(*args: Any, **kw: Any) -> Any:
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                self.event(name(*args, **kw), t0, time.perf_counter(), time.process_time() - c0)

        return timed


def instrument(rec: Recorder) -> None:
    """Time the report's pieces (module attributes, looked up by the report at each call)."""
    rc.execute = rec.wrap(rc.execute, lambda run, *a, **k: f"run {run.key}")
    rc.sweep_offline = rec.wrap(rc.sweep_offline, lambda *a, **k: "offline sweeps")
    Trace.to_csv = rec.wrap(Trace.to_csv, lambda tr, path, *a, **k: f"csv {os.path.basename(path)}")
    for name in ("time_traces", "psds", "sweep"):
        setattr(figs, name, rec.wrap(getattr(figs, name), lambda path, *a, **k: f"figure {Path(path).name}"))
    build.Reporter._finish = rec.wrap(build.Reporter._finish, lambda self, case, *a, **k: f"finish {case}")
    build.report_md.render = rec.wrap(build.report_md.render, lambda *a, **k: "markdown")


def summarise(events: list[dict[str, Any]], t_start: float, t_end: float, width: int) -> str:
    lines = []
    pids = sorted({e["pid"] for e in events}, key=lambda p: min(e["t0"] for e in events if e["pid"] == p))
    workers = [p for p in pids if p != os.getpid()]
    names = {os.getpid(): "main", **{p: f"worker {k + 1}" for k, p in enumerate(workers)}}
    total = t_end - t_start
    lines.append(f"{'process':9} {'start s':>8} {'end s':>8} {'wall s':>7} {'CPU s':>7}  piece")
    for e in sorted(events, key=lambda e: e["t0"]):
        lines.append(
            f"{names[e['pid']]:9} {e['t0'] - t_start:8.2f} {e['t1'] - t_start:8.2f} "
            f"{e['t1'] - e['t0']:7.2f} {e['cpu_s']:7.2f}  {e['what']}"
        )
    lines.append("")
    for p in pids:
        mine = [e for e in events if e["pid"] == p]
        top = [
            e for e in mine if not any(o is not e and o["t0"] <= e["t0"] and e["t1"] <= o["t1"] for o in mine)
        ]
        busy = sum(e["t1"] - e["t0"] for e in top)
        cpu = sum(e["cpu_s"] for e in top)
        first, last = min(e["t0"] for e in mine) - t_start, max(e["t1"] for e in mine) - t_start
        lines.append(
            f"{names[p]}: first piece at {first:.2f} s, last ends at {last:.2f} s, busy {busy:.2f} s "
            f"({100 * busy / total:.0f} % of the report's {total:.2f} s), CPU in its pieces {cpu:.2f} s"
        )
    lines.append("")
    scale = width / total if total > 0 else 1.0
    for p in pids:
        row = [" "] * width
        for e in events:
            if e["pid"] != p:
                continue
            mark = e["what"].split()[0][0]  # r(un) c(sv) o(ffline) f(igure/finish) m(arkdown)
            for x in range(
                int((e["t0"] - t_start) * scale), min(width, int((e["t1"] - t_start) * scale) + 1)
            ):
                row[x] = mark if row[x] == " " or mark == "r" else row[x]
        lines.append(f"{names[p]:9} |{''.join(row)}|")
    lines.append(f"{'':9}  0 s{' ' * (width - 8)}{total:.0f} s")
    lines.append("r run, c CSV, o offline sweeps, f finish (analysis, figure), m markdown")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="report folder (default a temporary one)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--width", type=int, default=100, help="columns of the chart")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or os.path.join(tmp, "report")
        rec = Recorder(os.path.join(tmp, "events.jsonl"))
        instrument(rec)
        t_start, c_start = time.perf_counter(), time.process_time()
        build.write_report(out, None, rc.Plan.make(args.quick), args.jobs, stream=sys.stderr, bar=False)
        t_end = time.perf_counter()
        with open(rec.path) as fh:
            events = [json.loads(line) for line in fh]
    print(f"imports before the report: {IMPORT_S:.2f} s")
    print(f"report: {t_end - t_start:.2f} s wall, main process CPU {time.process_time() - c_start:.2f} s")
    print(summarise(events, t_start, t_end, args.width))
    return 0


if __name__ == "__main__":
    sys.exit(main())
