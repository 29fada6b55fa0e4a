"""``massage-opt reproduce [--out DIR] [--quick] [--arms 1|2]``: the paper's experiment end
to end.

problems -> plan -> retime -> simulate (PyBullet, adaptive admittance) -> compare, for beat,
press, push and vibrate (the beat on the paper's two arms, fists alternating, unless
``--arms 1``); prints the Table II analog (expert | paper robot | ours) with
pass/fail and the safety events (the runs are under the safety watchdog unless
``--no-watchdog``) and writes the figures, run logs and ``report.json`` to DIR. Exit code 1
if a safety event happened."""

from __future__ import annotations

import argparse
import os
import sys
import time

from massage_opt._io import check_output, jsonable
from massage_opt.cli import add_cache_option, add_command, plan_cache
from massage_opt.reproduce import (
    DEFAULT_OUT,
    TECHNIQUES,
    reproduce,
    safety_summary,
    station_text,
)
from massage_opt.sim.world import DEFAULT_TISSUE, TISSUE_MODELS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "reproduce")
    parser.add_argument(
        "--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"
    )
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument(
        "--technique", action="append", choices=TECHNIQUES,
        help="run only this technique (repeatable; default all four)",
    )  # fmt: skip
    parser.add_argument(
        "--arms", type=int, choices=(1, 2), default=2,
        help="arms of the beat: 2 (default) the paper's two fists striking alternately, "
        "1 one arm (the other techniques use one arm either way)",
    )  # fmt: skip
    parser.add_argument(
        "--jobs", type=int, default=None,
        help="worker processes, one technique each (default: the CPUs, at most the "
        "techniques; 1 runs them one after the other)",
    )  # fmt: skip
    parser.add_argument(
        "--tissue", choices=TISSUE_MODELS, default=DEFAULT_TISSUE,
        help="tissue model of the simulation: the analytic skin (default) or the PyBullet "
        "patch layer (slower)",
    )  # fmt: skip
    add_cache_option(parser)
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--no-watchdog", action="store_true",
        help="run without the safety watchdog (default: on, ISO/TS 15066 limits)",
    )  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output(args.out, folder=True)  # before the minutes of planning and simulating
    start = time.perf_counter()

    def progress(line: str) -> None:
        print(f"[{time.perf_counter() - start:6.1f} s] {line}", file=sys.stderr, flush=True)

    techniques = tuple(args.technique or TECHNIQUES)
    jobs = args.jobs if args.jobs is not None else min(os.cpu_count() or 1, len(techniques))
    result = reproduce(
        args.out,
        quick=args.quick,
        techniques=techniques,
        progress=progress,
        plots=not args.no_plots,
        watchdog=not args.no_watchdog,
        arms=args.arms,
        jobs=jobs,
        tissue=args.tissue,
        cache=plan_cache(args),
    )
    args.summary = jsonable({
        "out": str(result.out), "score": result.evaluation.score,
        "paper_score": result.evaluation.paper_score, "total": result.evaluation.total,
        "scores": result.evaluation.score_matrix(),
        "safety_events_total": result.safety_events_total, "watchdog": result.watchdog,
        "files": {role: str(path) for role, path in result.files.items()},
        "real_time_factor": {n: r.meta["real_time_factor"] for n, r in result.logs.items()},
        "wall_time": time.perf_counter() - start, "units": {"wall_time": "s"},
    })  # fmt: skip
    print(result.evaluation.table())
    print(safety_summary(result.safety_events, result.watchdog))
    for name, summary in result.stations.items():
        print(station_text(name, summary))
    rtf = {n: r.meta["real_time_factor"] for n, r in result.logs.items()}
    print(
        "real-time factor (simulated s per wall s): "
        + ", ".join(f"{n} {v:.2f}" for n, v in rtf.items())
    )
    # the files this run wrote (no fig7.png under --no-plots), not a fixed list
    written = sorted(p.name for role, p in result.files.items() if role != "manifest")
    print(
        f"results in {result.out}/ ({', '.join(written)}); "
        f"total {time.perf_counter() - start:.0f} s"
    )
    # a tripped watchdog is a failed reproduction: exit 1 (library errors exit 2)
    return 1 if result.safety_events_total else 0
