"""``mr-sim report``: the paper's Section 4 comparison of the MR and the passive car, end to end.

    mr-sim report --out DIR [--only harmonic,sweep] [--quick] [--jobs N]

Five cases (see :mod:`sim_plant.report.cases`): harmonic, asymmetric, sweep, pulse, random.
Every MR result is the closed loop with the real firmware (``firmware_py.Ecu``) over python-can's
virtual bus, lockstep; the passive car runs offline. Writes ``DIR/<case>.png``,
``DIR/report.md``, ``DIR/report.html`` and the data every number was computed from,
``DIR/data/*.csv`` and ``DIR/data/metrics.json``. One progress line per case on stderr.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing
import os
import sys
import time

import numpy as np

from sim_plant.physics.trace import Trace
from sim_plant.report import cases as rc


def parse_cases(text: str | None) -> list[str]:
    """``--only`` text to the list of cases (report order); an unknown name is an error."""
    if text is None:
        return list(rc.CASE_NAMES)
    asked = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in asked if c not in rc.CASE_NAMES]
    if bad or not asked:
        raise ValueError(
            f"--only: unknown case {', '.join(bad) or repr(text)}; choose from {', '.join(rc.CASE_NAMES)}"
        )
    return [c for c in rc.CASE_NAMES if c in asked]


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "report",
        help="the paper's MR-versus-passive analysis: figures, tables, report.md",
        description="Run the paper's Section 4 cases (MR through the firmware over CAN, "
        "passive offline) and write figures, CSV data and report.md/.html.",
        allow_abbrev=False,
    )
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument(
        "--only", metavar="CASE[,CASE]", help=f"cases to run, from {','.join(rc.CASE_NAMES)} (default all)"
    )
    p.add_argument("--quick", action="store_true", help="short runs and few frequencies (for tests)")
    p.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="processes for the closed-loop runs (default 2)",
    )
    return p


def _execute_to_csv(run: rc.Run, csv_path: str):
    """Worker: one run, its CSV written here (in parallel), (trace, stats) returned."""
    trace, stats = rc.execute(run)
    trace.to_csv(csv_path)
    return trace, stats


class _Serial:
    """The executor interface, running each task at once in this process (--jobs 1)."""

    def submit(self, fn, *args):
        fut = cf.Future()
        fut.set_result(fn(*args))
        return fut

    def shutdown(self, wait=True):
        pass


class Reporter:
    """Runs the selected cases and collects everything the markdown and the figures need."""

    def __init__(
        self, out_dir: str, cases: list[str], plan: rc.Plan, jobs: int, log=None, clock=time.perf_counter
    ):
        self.out_dir, self.cases, self.plan, self.jobs = out_dir, cases, plan, jobs
        self.data_dir = os.path.join(out_dir, "data")
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.clock = clock
        self.t0 = clock()
        self.results: dict[str, rc.CaseResult] = {}
        self.runs: dict[str, list[rc.Run]] = {}
        self.stats: dict[str, object] = {}
        self.figures: dict[str, str] = {}

    def _csv(self, key: str) -> str:
        sub = "sweep" if key.startswith("sweep_") else ""
        name = key[len("sweep_") :] if sub else key
        return os.path.join(self.data_dir, sub, name + ".csv")

    def run(self) -> dict:
        from sim_plant.physics.params import VehicleParams
        from sim_plant.report import figures as figs  # noqa: F401  (import matplotlib before the workers fork)

        os.makedirs(os.path.join(self.data_dir, "sweep"), exist_ok=True)
        self.static_n = VehicleParams().static_tyre_load_n()[0]
        plan = {c: rc.runs_for(c, self.plan) for c in self.cases}
        self.runs = plan
        mr_runs = sorted(
            (r for c in self.cases for r in plan[c] if r.suspension == "mr"), key=lambda r: -r.duration_s
        )
        pool = (
            _Serial()
            if self.jobs <= 1
            else cf.ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("fork"))
        )
        try:
            futures = {r.key: pool.submit(_execute_to_csv, r, self._csv(r.key)) for r in mr_runs}
            for c in self.cases:  # the offline work of each case here, while the workers run
                passive, mr = {}, {}
                for r in plan[c]:
                    if r.suspension == "passive":
                        passive[r.key], _ = rc.execute(r)
                        passive[r.key].to_csv(self._csv(r.key))
                dense = rc.sweep_offline(self.plan) if c == "sweep" else None
                for r in plan[c]:
                    if r.suspension == "mr":
                        mr[r.key], self.stats[r.key] = futures[r.key].result()
                self._finish(c, mr, passive, dense)
        finally:
            pool.shutdown(wait=True)
        return self.results

    def _finish(self, case: str, mr: dict, passive: dict, dense) -> None:
        from sim_plant.report import figures as figs

        png = os.path.join(self.out_dir, f"{case}.png")
        if case in ("harmonic", "asymmetric"):
            names = ("a_g", "a_u1") if case == "harmonic" else ("a_theta", "a_phi")
            p, m = passive[f"{case}_passive"], mr[f"{case}_mr"]
            res = rc.analyse_steady(case, p, m, names, self.plan)
            amps = "2 cm both sides" if case == "harmonic" else "2.5 cm left, 0.5 cm right"
            figs.time_traces(
                png, f"Harmonic 1.5 Hz, {amps}, rear delayed 0.17 s: steady state", p, m, names, res.window_s
            )
        elif case == "pulse":
            p, m = passive["pulse_passive"], mr["pulse_mr"]
            res = rc.analyse_pulse(p, m)
            figs.time_traces(
                png,
                "Rounded pulse, 2 cm left / 1 cm right, rear delayed 0.17 s",
                p,
                m,
                rc.PULSE_SIGNALS,
                (0.0, min(3.0, float(m.t[-1]))),
            )
        elif case == "random":
            p, m = passive["random_passive"], mr["random_mr"]
            res = rc.analyse_random(p, m, self.plan, self.static_n)
            self._write_psd(res)
            figs.psds(
                png,
                f"ISO 8608 class {rc.ROAD_CLASS} road, 50 km/h, rear delayed 0.199 s, right side 50 %: "
                "Welch PSD",
                res.extra["psd_passive"],
                res.extra["psd_mr"],
                rc.RANDOM_SIGNALS,
            )
        else:
            res = self._finish_sweep(mr, dense, png)
        self.results[case] = res
        self.figures[case] = png
        n_mr = sum(r.suspension == "mr" for r in self.runs[case])
        first = res.rows[0]
        self.log(
            f"[{self.clock() - self.t0:6.1f} s] {case}: {len(self.runs[case])} runs ({n_mr} over the bus); "
            f"{first['label']}: passive {first['passive']:.4g}, MR {first['mr']:.4g} ({first['change_pct']:+.1f} %)"
        )

    def _finish_sweep(self, mr: dict, dense, png: str) -> rc.CaseResult:
        from sim_plant.report import figures as figs

        freqs, dense_f = self.plan.sweep_freqs()
        keys = [r.key for r in self.runs["sweep"]]
        mr_w = rc.sweep_windows([mr[k] for k in keys], freqs, self.plan)
        pas_w_dense, off_w_dense = dense
        step = self.plan.sweep_dense
        pas_w = pas_w_dense[::step]
        for k, (wm, wp) in enumerate(zip(mr_w, pas_w)):
            wm.to_csv(os.path.join(self.data_dir, "sweep", f"mr_window_{k:02d}.csv"))
            wp.to_csv(os.path.join(self.data_dir, "sweep", f"passive_window_{k:02d}.csv"))
        curves = {}
        for name, ws in (
            ("mr", mr_w),
            ("passive", pas_w),
            ("passive_dense", pas_w_dense),
            ("offline", off_w_dense),
        ):
            vals = np.array([rc.sweep_point_metrics(w, self.static_n) for w in ws])
            curves[name] = {"T_ag": vals[:, 0], "DLC_1": vals[:, 1]}
        d = {
            "f_hz": dense_f,
            "T_ag_passive": curves["passive_dense"]["T_ag"],
            "T_ag_offline": curves["offline"]["T_ag"],
            "DLC_1_passive": curves["passive_dense"]["DLC_1"],
            "DLC_1_offline": curves["offline"]["DLC_1"],
        }
        Trace(d).to_csv(os.path.join(self.data_dir, "sweep_dense.csv"))
        Trace(
            {
                "freq_hz": freqs,
                "T_ag_mr": curves["mr"]["T_ag"],
                "T_ag_passive": curves["passive"]["T_ag"],
                "DLC_1_mr": curves["mr"]["DLC_1"],
                "DLC_1_passive": curves["passive"]["DLC_1"],
            }
        ).to_csv(os.path.join(self.data_dir, "sweep.csv"))
        res = rc.analyse_sweep(freqs, curves["mr"], curves["passive"], d)
        figs.sweep(
            png,
            freqs,
            curves["mr"],
            {"f_hz": dense_f, **curves["passive_dense"]},
            {"f_hz": dense_f, **curves["offline"]},
            f"Eq. 6 harmonic (1 cm, f_T = 1.3 Hz), rear delayed 0.17 s: steady state, "
            f"{len(freqs)} MR frequencies",
        )
        return res

    def _write_psd(self, res: rc.CaseResult) -> None:
        pp, pm = res.extra["psd_passive"], res.extra["psd_mr"]
        cols = {"f_hz": pp["f_hz"]}
        for n in rc.RANDOM_SIGNALS:
            cols[f"{n}_passive"], cols[f"{n}_mr"] = pp[n], pm[n]
        Trace(cols).to_csv(os.path.join(self.data_dir, "random_psd.csv"))

    def metrics_json(self) -> dict:
        out = {}
        for c, res in self.results.items():
            st = [self.stats[r.key] for r in self.runs[c] if r.suspension == "mr"]
            out[c] = {
                "window_s": res.window_s,
                "rows": res.rows,
                "commands": [
                    r.command(os.path.relpath(self._csv(r.key), self.out_dir)) for r in self.runs[c]
                ],
                "cycles": sum(s.cycles for s in st),
                "commands_taken": sum(s.commands for s in st),
                "missed_commands": sum(s.missed_commands for s in st),
                "frames": sum(s.frames_sent + s.frames_received for s in st),
                "sil_wall_s": sum(s.wall_s for s in st),
                "sil_sim_s": sum(s.sim_s for s in st),
            }
            if c == "sweep":
                out[c]["dense_peaks"] = res.extra
        return out


def run(args: argparse.Namespace) -> int:
    from sim_plant.report import markdown as report_md

    cases = parse_cases(args.only)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    plan = rc.Plan.make(args.quick)
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create {args.out}: {exc.strerror}") from None
    wall0 = time.perf_counter()
    rep = Reporter(args.out, cases, plan, args.jobs)
    rep.run()
    data = rep.metrics_json()
    wall = time.perf_counter() - wall0
    argv = (
        ["mr-sim", "report", "--out", args.out]
        + (["--only", ",".join(cases)] if args.only else [])
        + (["--quick"] if args.quick else [])
        + ["--jobs", str(args.jobs)]
    )
    meta = report_md.setup_info(plan, " ".join(argv), wall)
    with open(os.path.join(args.out, "data", "metrics.json"), "w") as fh:
        json.dump({"setup": meta, "cases": data}, fh, indent=1, default=float)
    md = report_md.render(rep.results, data, meta, plan)
    with open(os.path.join(args.out, "report.md"), "w") as fh:
        fh.write(md)
    with open(os.path.join(args.out, "report.html"), "w") as fh:
        fh.write(report_md.to_html(md, "MR versus passive suspension"))
    rep.log(
        f"[{time.perf_counter() - wall0:6.1f} s] wrote {os.path.join(args.out, 'report.md')}, "
        f"report.html, {len(rep.figures)} figures, data/"
    )
    return 0
