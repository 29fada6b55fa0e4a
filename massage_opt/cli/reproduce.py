"""``massage-opt reproduce [--out DIR] [--quick]``: the paper's experiment end to end.

problems -> plan -> retime -> simulate (PyBullet, adaptive admittance) -> compare, for beat,
press, push and vibrate; prints the Table II analog (expert | paper robot | ours) with
pass/fail and writes the figures, run logs and ``report.json`` to DIR."""

from __future__ import annotations

import argparse
import sys
import time

from ..reproduce import DEFAULT_OUT, TECHNIQUES


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "reproduce", help="plan, simulate and compare all four techniques with the paper"
    )
    parser.add_argument(
        "--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"
    )
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument(
        "--technique", action="append", choices=TECHNIQUES,
        help="run only this technique (repeatable; default all four)",
    )  # fmt: skip
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..reproduce import reproduce

    start = time.perf_counter()

    def progress(line: str) -> None:
        print(f"[{time.perf_counter() - start:6.1f} s] {line}", file=sys.stderr, flush=True)

    result = reproduce(
        args.out,
        quick=args.quick,
        techniques=tuple(args.technique or TECHNIQUES),
        progress=progress,
        plots=not args.no_plots,
    )
    print(result.evaluation.table())
    rtf = {n: r.meta["real_time_factor"] for n, r in result.logs.items()}
    print(
        "real-time factor (simulated s per wall s): "
        + ", ".join(f"{n} {v:.2f}" for n, v in rtf.items())
    )
    print(
        f"results in {result.out}/ (report.json, table.txt, fig7.png, *_run.csv); "
        f"total {time.perf_counter() - start:.0f} s"
    )
    return 0
