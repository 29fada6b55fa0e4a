"""``massage-opt sweep SPEC --out DIR``: run a robustness sweep (``massage_opt.sweep``) on
local worker processes or Ray; an interrupted sweep resumes when run again into the same
folder. ``--case ID`` reruns one case alone in this process and prints its record. Exit code
1 if a case failed (an error, a force over the limit, or a false trip)."""

from __future__ import annotations

import argparse
import sys
import time

from massage_opt._io import check_output, jsonable
from massage_opt.cli import add_cache_option, add_command, plan_cache, progress_line
from massage_opt.errors import InvalidInput
from massage_opt.sweep import load_sweep, rerun_case, run_sweep
from massage_opt.sweep.case import UNITS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "sweep")
    parser.add_argument("spec", help="sweep .toml file or a shipped sweep's name (robustness)")
    parser.add_argument(
        "--out", default=None,
        help="results folder (new, empty, or this sweep's to resume it); with --case: the "
        "folder whose saved plans to reuse",
    )  # fmt: skip
    parser.add_argument("--jobs", type=int, default=None,
                        help="workers at once (default: every core)")  # fmt: skip
    parser.add_argument("--ray", action="store_true",
                        help="run on Ray (a local instance unless --address)")  # fmt: skip
    parser.add_argument("--address", default=None,
                        help="a running Ray cluster's address (ray://host:10001, auto); "
                        "implies --ray")  # fmt: skip
    parser.add_argument("--case", default=None, metavar="ID",
                        help="rerun this case alone (its id from results.csv or the summary)")
    parser.add_argument("--log", default=None, metavar="RUN.csv",
                        help="with --case: write the case's run log there")  # fmt: skip
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_cache_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    spec = load_sweep(args.spec)  # a bad file fails before anything runs
    if args.case is not None:
        spec.case(args.case)  # an unknown id fails before the planning
        record = rerun_case(spec, args.case, args.out, args.log, cache=plan_cache(args))
        args.summary = jsonable({**record, "units": UNITS})
        for key, value in record.items():
            if value is not None and value != "":
                print(f"{key}: {value}")
        return 1 if record["failure"] else 0
    if args.out is None:
        raise InvalidInput("--out", None, "a results folder, e.g. --out sweep_out")
    if args.log is not None:
        raise InvalidInput("--log", args.log, "only with --case ID")
    check_output(args.out, folder=True)
    start = time.perf_counter()

    def say(line: str) -> None:
        progress_line(f"[{time.perf_counter() - start:6.1f} s] {line}")

    engine = "ray" if (args.ray or args.address) else "local"
    print(f"{spec.name}: {len(spec.cases)} cases on {engine}", file=sys.stderr)
    result = run_sweep(spec, args.out, engine=engine, jobs=args.jobs, address=args.address,
                       plots=not args.no_plots, say=say, cache=plan_cache(args))  # fmt: skip
    print(result.summary.table())
    print(f"{len(result.ran)} cases run, {len(result.resumed)} resumed, on {engine} "
          f"({result.jobs} workers) in {result.wall_time:.0f} s; results in "
          f"{result.folder}/ (results.csv, summary.txt, index.html)")  # fmt: skip
    args.summary = jsonable({
        "out": str(result.folder), "cases": len(spec.cases), "ran": list(result.ran),
        "resumed": list(result.resumed), "engine": engine, "jobs": result.jobs,
        "wall_time": result.wall_time, "plans": result.plans, **result.summary.to_dict(),
        "units": {"wall_time": "s", "worst_margin": "N", "worst_tracking": "N"},
    })  # fmt: skip
    return 1 if result.summary.failures else 0
