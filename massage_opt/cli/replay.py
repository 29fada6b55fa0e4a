"""``massage-opt replay RUN_LOG [RUN_LOG ...]``: the 3D replay of a saved run (a run log CSV
of ``massage-opt simulate`` or ``reproduce``; a station's arm logs together), written as one
self-contained HTML page (Meshcat, offline) and, with ``--open``, opened in the browser."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import webbrowser
from pathlib import Path

from massage_opt._io import check_output, jsonable
from massage_opt.analysis.replay import DEFAULT_FPS, replay_run
from massage_opt.cli import add_command
from massage_opt.errors import InvalidInput
from massage_opt.sim.log import load_run_log


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "replay")
    parser.add_argument(
        "logs", nargs="+", type=Path, help="run log CSV; several for the arms of one station run"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="HTML file (default: the first log's name, _replay.html)",
    )
    parser.add_argument(
        "--fps",
        type=float,
        default=DEFAULT_FPS,
        help=f"frames per second (default {DEFAULT_FPS:g})",
    )
    parser.add_argument("--open", action="store_true", help="open the page in the browser")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    first = args.logs[0]
    out = args.out or first.with_name(first.stem.removesuffix("_run") + "_replay.html")
    check_output(out, suffixes={".html"})
    if not (math.isfinite(args.fps) and args.fps > 0):  # before reading the logs
        raise InvalidInput("--fps", args.fps, "frames per second > 0")
    logs = {}
    for path in args.logs:
        log = load_run_log(path)
        name = _arm_name(path, log.meta, len(args.logs))
        if name in logs:
            raise InvalidInput("logs", [str(p) for p in args.logs], "one log per arm")
        logs[name] = log
    replay = replay_run(logs, out, fps=args.fps)
    args.summary = jsonable({**dataclasses.asdict(replay), "path": str(replay.path),
                             "logs": [str(p) for p in args.logs]})  # fmt: skip
    print(
        f"replay of {', '.join(replay.arms)}: {replay.frames} frames over "
        f"{replay.duration:.1f} s, peak force {replay.peak_force:.1f} N -> {replay.path} "
        f"({replay.size / 1e6:.1f} MB)"
    )
    if args.open and not webbrowser.open(replay.path.resolve().as_uri()):
        print("note: no browser could be opened; open the file yourself", file=sys.stderr)
    return 0


def _arm_name(path: Path, meta: dict, count: int) -> str:
    """The arm a log belongs to: ``<technique>_<arm>_run.csv`` as reproduce names a
    station's logs, else the file's stem."""
    arm = meta.get("arm")
    if isinstance(arm, str) and arm:
        return arm
    return "arm" if count == 1 else path.stem.removesuffix("_run")
