"""``massage-opt check TRAJ``: validate a trajectory file (CSV or JSON) against the robot's
limits; print each violation (sample, joint, value, limit) and exit 1 if there is any."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from massage_opt._io import jsonable
from massage_opt.cli import add_command
from massage_opt.errors import FileFormatError, InvalidInput
from massage_opt.model.limits import JointLimits
from massage_opt.model.robot import load_robot
from massage_opt.timing.trajectory import load_trajectory


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "check")
    parser.add_argument("trajectory", type=Path, help="trajectory file (.csv or .json)")
    parser.add_argument("--arm", default="zu7", help="robot whose limits apply (default zu7)")
    parser.add_argument(
        "--limits",
        type=Path,
        default=None,
        help="JSON file with lower, upper, velocity, acceleration, jerk (per joint) and "
        "optionally names, instead of the arm's limits",
    )
    parser.add_argument(
        "--tol", type=float, default=1e-6, help="relative tolerance on every limit (1e-6)"
    )
    jerk = parser.add_mutually_exclusive_group()
    jerk.add_argument(
        "--jerk",
        dest="jerk",
        action="store_true",
        default=None,
        help="check jerk (default: unless the file says it is not jerk-limited)",
    )
    jerk.add_argument("--no-jerk", dest="jerk", action="store_false", help="skip the jerk check")
    parser.add_argument(
        "--max-print", type=int, default=100, help="print at most this many violations (100)"
    )
    parser.set_defaults(func=run)


def load_limits(path: Path) -> JointLimits:
    """Read joint limits from a JSON object with per-joint lists (see ``--limits``)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise FileFormatError(path, "file does not exist") from exc
    except (OSError, json.JSONDecodeError) as exc:
        raise FileFormatError(path, f"not a readable JSON file ({exc})") from exc
    keys = ("lower", "upper", "velocity", "acceleration", "jerk")
    if not isinstance(doc, dict) or any(k not in doc for k in keys):
        raise FileFormatError(path, f"expected a JSON object with the keys {', '.join(keys)}")
    return JointLimits(**{k: doc[k] for k in keys}, names=tuple(doc.get("names", ())))


def run(args: argparse.Namespace) -> int:
    traj = load_trajectory(args.trajectory)
    if args.limits is not None:
        limits = load_limits(args.limits)
        source = str(args.limits)
    else:
        limits = load_robot(args.arm).limits
        source = f"arm {args.arm}"
    if limits.names and traj.joint_names != limits.names:
        raise InvalidInput(
            "joint_names",
            list(traj.joint_names),
            f"the joints of {source}: {', '.join(limits.names)} (pick the arm with --arm)",
        )
    jerk = args.jerk
    if jerk is None:
        jerk = bool(traj.meta.get("timing", {}).get("jerk_limited", True))
    result = traj.check(limits, tol=args.tol, jerk=jerk)
    args.summary = jsonable({
        "file": str(args.trajectory), "ok": result.ok, "samples": traj.n_samples,
        "duration": traj.duration, "period": traj.period, "limits": source, "jerk_checked": jerk,
        "summary": result.summary(), "n_violations": result.n_violations,
        "violations": [dataclasses.asdict(v) for v in result.violations[: max(args.max_print, 0)]],
        "units": {"duration": "s", "period": "s", "time": "s"},
    })  # fmt: skip
    print(
        f"{args.trajectory}: {traj.n_samples} samples, {traj.duration:.3f} s at "
        f"{traj.period * 1e3:g} ms, {traj.n_joints} joints; limits of {source}"
        + ("" if jerk else " (jerk not checked)")
    )
    if result.ok:
        print(f"OK: {result.summary()}")
        return 0
    print(f"FAIL: {result.summary()}")
    print(
        f"{'sample':>7} {'t [s]':>9}  {'joint':<12} {'quantity':<25} {'value':>13} {'limit':>13}"
    )
    for v in result.violations[: max(args.max_print, 0)]:
        print(
            f"{v.sample:>7} {v.time:>9.3f}  {v.joint or '-':<12} {v.quantity:<25} "
            f"{v.value:>13.6g} {v.limit:>13.6g}"
        )
    shown = min(len(result.violations), max(args.max_print, 0))
    if result.n_violations > shown:
        print(f"... and {result.n_violations - shown} more")
    return 1
