"""``massage-opt simulate SOURCE``: run a technique in PyBullet under the adaptive admittance
and write the run log; prints the features against the expert, the tracking errors and the
safety events (the run is under the safety watchdog unless ``--no-watchdog``; exit code 1 if
it tripped).

SOURCE is a technique or problem name (planned now), a problem TOML file (planned now), a
plan JSON (``massage-opt plan --out plan.json``) or a trajectory CSV/JSON (``massage-opt plan
--out traj.csv``)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from massage_opt._io import check_output, jsonable
from massage_opt.analysis.evaluate import evaluate_run
from massage_opt.analysis.safety import safety_margin
from massage_opt.cli import add_cache_option, add_command, plan_cache, progress_line
from massage_opt.errors import FileFormatError, InvalidInput
from massage_opt.model.body import Scene, default_scene
from massage_opt.model.robot import Robot, load_robot
from massage_opt.pipeline import (
    PatientPlan,
    cycles_needed,
    prepare,
    prepare_for_patient,
    session_of,
)
from massage_opt.planner import load_plan
from massage_opt.planner.feasibility import search_progress
from massage_opt.problem import load_problem
from massage_opt.sim.display import require_display
from massage_opt.sim.faults import FAULTS, make_fault, parse_fault
from massage_opt.sim.run import problem_faults, simulate
from massage_opt.sim.world import DEFAULT_TISSUE, TISSUE_MODELS
from massage_opt.techniques import TECHNIQUES
from massage_opt.timing import Trajectory, load_trajectory


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "simulate")
    parser.add_argument(
        "source", help="technique/problem name, problem .toml, plan .json or trajectory .csv"
    )
    parser.add_argument("--cycles", type=int, help="technique cycles (default: >= 5, >= 30 s)")
    parser.add_argument("--duration", type=float, help="stop after this simulated time [s]")
    parser.add_argument("--out", default=None, help="run log CSV (default <technique>_run.csv)")
    parser.add_argument("--gui", action="store_true", help="show the PyBullet GUI")
    parser.add_argument(
        "--tissue", choices=TISSUE_MODELS, default=DEFAULT_TISSUE,
        help="tissue model: the analytic skin (default) or the PyBullet patch layer (slower)",
    )  # fmt: skip
    parser.add_argument(
        "--fault", action="append", default=[], metavar="KIND:key=value,...",
        help=f"inject a fault (repeatable), e.g. stiffness_step:at=3,factor=3; kinds: "
        f"{', '.join(FAULTS)}; at= is the onset [s]",
    )  # fmt: skip
    parser.add_argument(
        "--tissue-scale", type=float, default=None, metavar="X",
        help="every region's tissue stiffness times X from the start, unknown to the "
        "controller (a patient it was not tuned for)",
    )  # fmt: skip
    parser.add_argument(
        "--fit-patient", action="store_true",
        help="touch the patient first (the session's approach and contact dwell), plan for "
        "the tissue the dwell reads, touch again until it reads the tissue planned for "
        "(at most 3 touches), then run (a technique or problem source; press and push)",
    )  # fmt: skip
    parser.add_argument(
        "--accept-nearest", action="store_true",
        help="if the problem's request is infeasible, plan and run the nearest feasible "
        "motion (default: the problem's accept_nearest)",
    )  # fmt: skip
    parser.add_argument(
        "--no-watchdog", action="store_true",
        help="run without the safety watchdog (default: on, ISO/TS 15066 limits)",
    )  # fmt: skip
    add_cache_option(parser)
    parser.set_defaults(func=run)


def _is_file(source: str) -> bool:
    """Whether ``source`` names a saved plan or trajectory (not a problem to plan)."""
    return Path(source).suffix.lower() in (".csv", ".json")


def _load(source: str, robot: Robot, scene: Scene, cycles: int | None,
          accept_nearest: bool, cache: bool = False) -> Trajectory:  # fmt: skip
    """The session to run from ``source`` (see the module docstring)."""
    path = Path(source)
    if _is_file(source):
        if not path.is_file():
            raise FileFormatError(str(path), "no such file")
        if path.suffix.lower() == ".json":
            try:
                return session_of(load_plan(path), robot, scene, cycles=cycles)
            except FileFormatError:
                pass  # not a plan: a trajectory file then
        if accept_nearest:
            print("note: --accept-nearest does not apply to a saved plan or trajectory",
                  file=sys.stderr)  # fmt: skip
        traj = load_trajectory(path)
        if cycles is not None and "approach" in set(traj.phase.tolist()):
            print("note: --cycles does not apply to a session trajectory; it runs as it is",
                  file=sys.stderr)  # fmt: skip
        return session_of(traj, robot, scene, cycles=cycles)
    problem = load_problem(source)  # a name or a .toml; raises on unknown names
    print(f"planning {problem.name} ...", file=sys.stderr, flush=True)
    with search_progress(progress_line):
        return prepare(problem, robot, scene, accept_nearest=accept_nearest or None,
                       cycles=cycles, cache=cache).session  # fmt: skip


def _for_patient(args: argparse.Namespace, robot: Robot, scene: Scene,
                 patient: list[Any]) -> PatientPlan:  # fmt: skip
    """``--fit-patient``: the source planned for the patient (``scene`` with the faults
    ``patient``), touch by touch (:func:`~massage_opt.pipeline.prepare_for_patient`)."""
    problem = load_problem(args.source)
    print(f"planning {problem.name} for the patient ...", file=sys.stderr, flush=True)
    with search_progress(progress_line):
        planned = prepare_for_patient(
            problem, robot, scene, faults=patient, tissue=args.tissue,
            watchdog=not args.no_watchdog, accept_nearest=args.accept_nearest or None,
            cycles=args.cycles, cache=plan_cache(args),
        )  # fmt: skip
    for k, fit in enumerate(planned.fits, 1):
        print(f"touch {k}: {fit}", file=sys.stderr)
    print(f"planned for tissue {planned.factor:.3g} x the body model's", file=sys.stderr)
    return planned


def run(args: argparse.Namespace) -> int:
    # before planning and simulating: the run log's place, the GUI's display
    if args.out:
        check_output(args.out)
    else:  # <technique>_run.csv here
        check_output(Path.cwd(), folder=True)
    if args.gui:
        require_display("drop --gui, or run under a display (e.g. xvfb-run massage-opt ...)")
    if args.cycles is not None:
        cycles_needed(1.0, args.cycles)  # a bad count fails before any planning
    if args.fit_patient and _is_file(args.source):
        raise InvalidInput("--fit-patient", args.source,
                           "a technique or problem to plan for the patient (a saved plan "
                           "or trajectory cannot be planned again)")  # fmt: skip
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InvalidInput("--duration", args.duration, "a simulated time > 0 s")
    cli_faults = [parse_fault(spec) for spec in args.fault]  # a bad spec fails here
    tissue_scale = ([] if args.tissue_scale is None else
                    [make_fault("stiffness_step", 0.0, factor=args.tissue_scale)])  # fmt: skip
    robot = load_robot()
    scene = default_scene(robot)
    planned = model = None
    if args.fit_patient:  # the patient is the tissue scale, not the injected faults
        planned = _for_patient(args, robot, scene, tissue_scale)
        source, model = planned.prepared.session, planned.body_model
        touched = planned.fits[-1].safety_events
        if touched:  # the touch stopped: no ground to plan the session on
            e = touched[0]
            print(f"!!! SAFETY: the watchdog tripped at t = {e['t']:.3f} s of touch "
                  f"{len(planned.fits)} ({e['cause']}); the session was not run")  # fmt: skip
            args.summary = jsonable({"technique": source.info.technique if source.info else None,
                                     "patient_fits": [f.as_dict() for f in planned.fits],
                                     "safety_events": touched,
                                     "completed": False})  # fmt: skip
            return 1
    else:
        source = _load(args.source, robot, scene, args.cycles, args.accept_nearest,
                       plan_cache(args))  # fmt: skip
    from_file = list(source.meta.get("faults", []))  # the problem file's [[faults]]
    if from_file:
        print(f"faults from the problem file: {', '.join(from_file)}", file=sys.stderr)
    injected = problem_faults(source) + cli_faults  # what --json judges the margin from
    faults = tissue_scale + injected
    specs = from_file + list(args.fault)
    end = source.duration if args.duration is None else min(args.duration, source.duration)
    with tqdm(total=end, desc="simulated", file=sys.stderr, leave=False,
              bar_format="{desc} {n:.1f} / {total:.1f} s |{bar}| [{elapsed}<{remaining}]",
              ) as bar:  # fmt: skip

        def progress(t: float, t_end: float) -> None:
            bar.update(t - bar.n)

        log = simulate(
            source, robot, scene, duration=args.duration, progress=progress, gui=args.gui,
            watchdog=not args.no_watchdog, tissue=args.tissue, faults=faults, body_model=model,
        )  # fmt: skip
    technique = log.technique or "run"
    out = Path(args.out or f"{technique}_run.csv")
    log.to_csv(out)
    print(f"real-time factor {log.meta['real_time_factor']:.2f}; run log: {out}")
    result = None
    if technique in TECHNIQUES:
        try:
            result = evaluate_run(log, technique)
        except InvalidInput as exc:  # a run too short to compare: the run itself stands
            print(f"note: no comparison with the expert: {exc}", file=sys.stderr)
    if result is not None:
        print(result.expert.table())
        for channel, err in result.tracking.items():
            print(f"tracking ({channel}): RMS {err.rms:.2f} N, max {err.max:.2f} N")
    safety = log.safety_events
    # margins and periods to the stop from the first --fault's onset (--tissue-scale is
    # the patient, not a fault)
    onset = min(f.at for f in injected) if injected else None
    outcome = safety_margin(log, scene, fault_at=onset)
    print(outcome)
    read = log.meta.get("controller", {})
    if not args.fit_patient and read.get("stiffness_ratio") not in (None, 1.0):
        # the controller adapted to the patient, within the room of a plan for another one
        print(f"note: the contact dwell read the tissue {read['dwell_ratio']:.2f} x the body "
              f"model's (a ratio outside the fit's own error); --fit-patient plans for the "
              f"patient it reads", file=sys.stderr)  # fmt: skip
    args.summary = jsonable({
        "run_log": str(out), "technique": log.technique, "tissue": args.tissue,
        "simulated_time": log.meta.get("simulated_time"),
        "real_time_factor": log.meta.get("real_time_factor"),
        "watchdog": not args.no_watchdog, "faults": specs,
        "tissue_scale": args.tissue_scale, "safety_events": safety,
        "patient_fits": [f.as_dict() for f in planned.fits] if planned is not None else None,
        "planned_for_tissue": planned.factor if planned is not None else None,
        "command_use": log.meta.get("command_use"),
        "first_event": safety[0] if safety else None,
        # judged on the true tissue force (the wrist log saturates at the sensor's range)
        **outcome.to_dict(),
        "expert": result.expert.to_dict() if result is not None else None,
        "tracking": ({k: dataclasses.asdict(v) for k, v in result.tracking.items()}
                     if result is not None else None),
        "units": {"simulated_time": "s", "peak_true_force": "N", "peak_time": "s",
                  "margin": "N", "limit": "N", "t": "s", "tracking": "N"},
    })  # fmt: skip
    if args.no_watchdog:
        print("safety watchdog: OFF (--no-watchdog): no safety check was made")
        return 0
    for e in safety:
        print(f"safety event at t = {e['t']:.3f} s: {e['cause']} {e['values']}")
    print(f"safety events: {len(safety)}")
    if safety:
        print(
            f"!!! SAFETY: the watchdog tripped at t = {safety[0]['t']:.3f} s "
            f"({safety[0]['cause']}); the protective stop ended the run"
        )
    return 1 if safety else 0
