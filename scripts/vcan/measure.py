"""Figures for docs/vcan.md: what the UML guest of scripts/with-vcan costs.

    python scripts/vcan/measure.py [--cold] [--repeat N]

Prints: cached boot time (``with-vcan true``), and for a CPU-bound pure-Python
loop and a ``python -c "import numpy, cantools"`` the best of N runs on the host
and inside the guest, with the ratio. ``--cold`` also times a first run with an
empty cache (downloads about 60 MB from Debian). Uses the interpreter that runs
it (run it with the project's .venv python).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WITH_VCAN = str(Path(__file__).resolve().parent.parent / "with-vcan")
LOOP_N = 3_000_000
LOOP_CODE = f"s = 0\nfor i in range({LOOP_N}):\n    s += i * i\n"


def inner(repeat: int) -> dict[str, float]:
    """Best-of-``repeat`` timings in this process's environment (host or guest)."""
    loop_s = min(_timed_exec(LOOP_CODE) for _ in range(repeat))
    import_s = min(_timed_run([sys.executable, "-c", "import numpy, cantools"]) for _ in range(repeat))
    return {"loop_s": loop_s, "import_s": import_s}


def _timed_exec(code: str) -> float:
    start = time.perf_counter()
    exec(code, {})
    return time.perf_counter() - start


def _timed_run(cmd: list[str], env: dict[str, str] | None = None) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--cold", action="store_true", help="also time a run with an empty cache")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (best is kept)")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.inner:
        print(json.dumps(inner(args.repeat)))
        return

    env = dict(os.environ, MR_VCAN_QUIET="1")
    if args.cold:
        with tempfile.TemporaryDirectory(prefix="with-vcan-cold.") as cold:
            cold_s = _timed_run([WITH_VCAN, "true"], env=dict(env, MR_VCAN_CACHE=cold))
        print(f"first run, empty cache (download + prepare + boot): {cold_s:6.1f} s")
    _timed_run([WITH_VCAN, "true"], env=env)  # make sure the cache is ready
    boot_s = min(_timed_run([WITH_VCAN, "true"], env=env) for _ in range(args.repeat))
    print(f"cached run of `with-vcan true` (boot + power-off):  {boot_s:6.2f} s")

    me = [sys.executable, __file__, "--inner", "--repeat", str(args.repeat)]
    host = json.loads(subprocess.run(me, check=True, capture_output=True, text=True).stdout)
    guest_out = subprocess.run([WITH_VCAN, *me], check=True, capture_output=True, text=True, env=env)
    guest = json.loads(guest_out.stdout)
    for key, label in (
        ("loop_s", f"pure-Python loop, {LOOP_N:,} iterations"),
        ("import_s", "python -c 'import numpy, cantools'"),
    ):
        print(
            f"{label:42s} host {host[key]:6.3f} s  guest {guest[key]:6.3f} s"
            f"  ratio {guest[key] / host[key]:5.2f}"
        )


if __name__ == "__main__":
    main()
