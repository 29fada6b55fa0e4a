"""``massage-opt plan TECHNIQUE``: plan one technique cycle with the OCP and write the plan
(JSON) or, for ``.csv`` / ``--format trajectory``, the controller-rate session trajectory
(approach, the problem's number of cycles, retract) at the 8 ms servo period.

Both are safety-checked before anything is written (:func:`massage_opt.pipeline.prepare`
checks the plan and its session: the region's force limit, the tool speed near the body); a
violation exits 2 with one line naming the region, the limit and the requested value."""

from __future__ import annotations

import argparse
import math
import webbrowser
from pathlib import Path

from massage_opt._io import check_output, jsonable
from massage_opt.analysis.plots import plot_joints, plot_suffixes
from massage_opt.analysis.replay import replay_plan
from massage_opt.cli import add_cache_option, add_command, plan_cache, progress_line
from massage_opt.errors import InvalidInput, UnknownTechnique
from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.pipeline import prepare
from massage_opt.planner.cache import resolve_cache
from massage_opt.planner.feasibility import search_progress
from massage_opt.problem import TECHNIQUES, load_problem


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "plan")
    parser.add_argument("technique", help=f"technique, one of {', '.join(TECHNIQUES)}")
    parser.add_argument("--problem", help="problem TOML file (default: the shipped one)")
    parser.add_argument("--solver", choices=("ipopt", "fatrop"), help="OCP solver")
    parser.add_argument("--knots", type=int, help="number of knots N over one cycle")
    parser.add_argument(
        "--accept-nearest", action="store_true",
        help="if the request is infeasible, plan the nearest feasible motion",
    )  # fmt: skip
    parser.add_argument(
        "--format", choices=("plan", "trajectory"),
        help="plan (JSON) or trajectory (8 ms samples; CSV or JSON); default from --out",
    )  # fmt: skip
    parser.add_argument("--cycles", type=int, help="cycles in the trajectory (default: problem)")
    parser.add_argument("--out", required=True, help="output file (.json or .csv)")
    add_cache_option(parser)
    parser.add_argument(
        "--plot", metavar="OUT.png",
        help="draw each joint's position, velocity, acceleration and jerk over the cycle "
        "against its limits, and the tool speed near the body against 0.25 m/s",
    )  # fmt: skip
    parser.add_argument(
        "--view", action="store_true",
        help="also write the 3D view of the planned cycle (<out>_view.html, Meshcat, "
        "offline) and open it when a browser can be",
    )  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    fmt = args.format or ("trajectory" if out.suffix.lower() == ".csv" else "plan")
    if fmt == "plan" and out.suffix.lower() == ".csv":
        raise InvalidInput("--out", str(out), "a .json file for --format plan")
    if args.technique not in TECHNIQUES:
        raise UnknownTechnique(args.technique, TECHNIQUES)
    if args.cycles is not None and args.cycles < 1:
        raise InvalidInput("--cycles", args.cycles, "a whole number of cycles >= 1")
    check_output(out)  # a folder in the way or a read-only disk: say so before planning
    if args.plot:
        check_output(args.plot, suffixes=plot_suffixes())
    view = out.with_name(out.stem + "_view.html") if args.view else None
    if view is not None:
        check_output(view)
    problem = load_problem(args.problem or args.technique)
    if problem.technique != args.technique:
        raise InvalidInput(
            "--problem", args.problem, f"a problem of technique {args.technique!r} "
            f"(the file is a {problem.technique!r} problem)",
        )  # fmt: skip
    if args.knots is not None:
        problem = problem.with_solver(knots=args.knots)

    robot = load_robot()
    scene = default_scene(robot)
    n = problem.timing.cycles if args.cycles is None else args.cycles
    cache = resolve_cache(plan_cache(args))
    hits = cache.hits if cache is not None else 0
    with search_progress(progress_line):
        prepared = prepare(problem, robot, scene, solver=args.solver,
                           accept_nearest=args.accept_nearest or None, cycles=n,
                           cache=cache)  # fmt: skip
    from_cache = cache is not None and cache.hits > hits
    result, info = prepared.plan, prepared.plan.info
    note = ""
    if info.accepted_nearest:
        used, req = info.used, info.requested
        note = (
            f" (nearest feasible: {used.frequency:.3g} Hz, {used.amplitude * 100:.3g} cm"
            f" instead of {req.frequency:.3g} Hz, {req.amplitude * 100:.3g} cm)"
        )
    if fmt == "plan":
        result.to_json(out)
        what = f"plan, {len(result.t)} knots"
    else:
        traj, safety = prepared.session, prepared.safety
        traj.meta["safety"] = {
            name: (value if math.isfinite(value) else None)  # JSON has no inf
            for name, value in (
                ("peak_speed_near_body", safety.peak_speed_near_body),
                ("speed_margin", safety.speed_margin),
                ("force_margin", safety.force_margin),
            )
        }
        if out.suffix.lower() == ".csv":
            traj.to_csv(out)
        else:
            traj.to_json(out)
        what = f"trajectory, {len(traj.t)} samples at 8 ms, {n} cycles"
    print(
        f"{args.technique}: {result.status} ("
        + ("from the plan cache: " if from_cache else "")
        + f"{result.solver}, {result.iterations} it, "
        f"{result.solve_time * 1e3:.0f} ms), period {result.period:.3f} s, max violation "
        f"{result.max_violation:.2g}{note} -> {out} ({what})"
    )
    if args.plot:
        plot_joints(result, robot, scene, args.plot)
        print(f"  joints against their limits: {args.plot}")
    if view is not None:
        shown = replay_plan(result, view, robot=robot, scene=scene)
        opened = webbrowser.open(shown.path.resolve().as_uri())
        print(f"  3D view of the plan ({shown.frames} frames): {shown.path}"
              + ("" if opened else " (no browser to open it here: open the file)"))  # fmt: skip
    bound = prepared.time_optimal_period
    args.summary = jsonable({
        "technique": args.technique, "out": str(out), "format": fmt, "status": result.status,
        "success": result.success, "solver": result.solver, "iterations": result.iterations,
        "solve_time": result.solve_time, "period": result.period, "frequency": result.frequency,
        "amplitude": result.amplitude, "max_violation": result.max_violation,
        "accepted_nearest": info.accepted_nearest, "requested": info.requested,
        "used": info.used, "time_optimal_period": bound,
        "view": str(view) if view is not None else None, "plot": args.plot,
        "from_cache": from_cache,
        "units": {"solve_time": "s", "period": "s", "frequency": "Hz", "amplitude": "m",
                  "time_optimal_period": "s"},
    })  # fmt: skip
    if bound is not None:
        print(
            f"  time-optimal bound of this path (TOPPRA, rest to rest): {bound:.3f} s "
            f"(the planned period is {result.period / bound:.2f}x that)"
        )
    return 0
