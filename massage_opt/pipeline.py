"""The one place that chains the stages: problem -> plan -> retime -> session -> simulate
-> evaluate.

Every command and example that runs a technique goes through here, so each choice is made
once: the cycle is retimed with Ruckig on the plan's own timing (exact, or an error), the
session keeps the near-body speed limit, the plan and the session are checked against the
safety limits before anything runs, and a session lasts at least :data:`MIN_CYCLES` cycles
and :data:`MIN_TECHNIQUE_TIME` (enough to resolve a technique's frequency).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from massage_opt.analysis.evaluate import TechniqueEvaluation, evaluate_run
from massage_opt.control.correction import CORRECTIONS
from massage_opt.control.envelope import guarded_contact_speed
from massage_opt.errors import InvalidInput, MassageOptError, UnknownName
from massage_opt.model.body import Scene, default_scene
from massage_opt.model.collision import MIN_DISTANCE, DistanceCheck, StationGeometry
from massage_opt.model.robot import Robot, load_robot
from massage_opt.model.station import Station
from massage_opt.planner import Plan, plan
from massage_opt.planner.plan import resolve_problem
from massage_opt.planner.station import StationPlan, plan_station
from massage_opt.problem import Problem
from massage_opt.safety import PlanCheck, SafetyLimits, check_plan
from massage_opt.sim.log import RunLog
from massage_opt.sim.run import StationRun, simulate, simulate_station
from massage_opt.techniques import TECHNIQUE_REGISTRY, get_technique
from massage_opt.timing import Trajectory, min_duration, retime, session
from massage_opt.timing.align import align_sessions
from massage_opt.timing.session import CONTACT_DWELL
from massage_opt.timing.trajectory import hold

logger = logging.getLogger(__name__)

MIN_CYCLES = 5  # cycles needed to resolve a technique's frequency
MIN_TECHNIQUE_TIME = 30.0  # [s] and at least this long (resolution 1/30 Hz)
#: A guarded approach meets the skin at this share of the speed from which the arm can brake
#: on the stiffest patient under the trip level [-]. That speed keeps the patient safe, not
#: the landing: braked within the arm's limits from it, the suite's press on x3 tissue
#: landed at 94 N for 21 N and lifted off after it, and the push lost contact on x1. At half
#: of it the press lands at 44 N and both run (at a quarter the shipped push tracked worse).
GUARDED_SHARE = 0.5


@dataclass
class Prepared:
    """A technique ready to run, every check passed.

    Attributes:
        plan: The planned cycle.
        cycle: The cycle at the servo period (Ruckig on the plan's own timing).
        session: Approach, ``n_cycles`` cycles and retract at the servo period.
        safety: The session's check against the safety limits (peaks and margins).
        time_optimal_period: TOPPRA's rest-to-rest time-optimal duration of the cycle's
            path [s] (how fast the arm could trace it at all), None if TOPPRA cannot
            parameterize it.
        robot, scene: What it was prepared for.
        distances: The session's least distances of the arm to the table and (its links,
            not the hand) to the body, at every sample [m] (None when prepared as one arm
            of a station: :attr:`PreparedStation.distances` checks them all).
    """

    plan: Plan
    cycle: Trajectory
    session: Trajectory
    safety: PlanCheck
    time_optimal_period: float | None
    robot: Robot
    scene: Scene
    distances: DistanceCheck | None = None

    @property
    def n_cycles(self) -> int:
        """Technique cycles in the session."""
        return int(self.session.meta["session"]["n_cycles"])


def cycles_needed(
    cycle_duration: float,
    cycles: int | None = None,
    min_time: float = MIN_TECHNIQUE_TIME,
    min_cycles: int = MIN_CYCLES,
) -> int:
    """``cycles`` if given (an integer >= 1), else enough cycles of ``cycle_duration`` [s]
    for ``min_cycles`` and ``min_time`` [s]."""
    if cycles is not None:
        if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
            raise InvalidInput("cycles", cycles, "an integer >= 1")
        return int(cycles)
    return max(min_cycles, int(math.ceil(min_time / max(cycle_duration, 1e-9))))


def time_optimal_period(p: Plan, robot: Robot) -> float | None:
    """TOPPRA's rest-to-rest time-optimal duration [s] of a plan's geometric path (holds
    removed: they are timing, not geometry); None if TOPPRA cannot parameterize it."""
    try:
        return float(min_duration(p.q, robot.limits))
    except MassageOptError as exc:
        logger.info("no time-optimal bound for this path: %s", exc)
        return None


def session_of(
    source: Plan | Trajectory,
    robot: Robot,
    scene: Scene,
    *,
    cycles: int | None = None,
    min_time: float = MIN_TECHNIQUE_TIME,
    min_cycles: int = MIN_CYCLES,
    home: Any = None,
) -> Trajectory:
    """The session to run from a plan (its cycle retimed with Ruckig on its own timing), a
    one-cycle trajectory (repeated), or a session trajectory (as it is): approach from
    ``home`` [rad] (default ``robot.q_home``), the cycles (:func:`cycles_needed`) and
    retract to it, near the body at the reduced speed."""
    if isinstance(source, Trajectory):
        if "approach" in set(source.phase.tolist()):
            return source
        cycle = source
    elif isinstance(source, Plan):
        cycle = retime(source, robot.limits, method="ruckig")
    else:
        raise InvalidInput("source", type(source).__name__, "a Plan or a Trajectory")
    n = cycles_needed(cycle.duration, cycles, min_time, min_cycles)
    start = robot.q_home if home is None else home
    kind = TECHNIQUE_REGISTRY.get(cycle.info.technique if cycle.info is not None else "")
    # a force-controlled technique lands at rest, guarded, and settles its contact before
    # it starts; not the beat (position mode: its force is the strike's). A push that
    # landed moving met x3 tissue at 129 N and lost contact; landing at the stroke's end
    # it runs its strokes
    rests = kind is not None and not kind.position_mode
    dwell = CONTACT_DWELL if rests else 0.0
    guard = None
    if rests and np.any(cycle.f_d > 0):
        # guarded contact: meet the skin no faster than the arm can brake on the
        # stiffest patient the library supports
        q_touch = cycle.q[int(np.flatnonzero(cycle.f_d > 0)[0])]
        guard = GUARDED_SHARE * guarded_contact_speed(robot, scene, cycle.info.tool,
                                                      q_touch).speed  # fmt: skip
    return session(start, cycle, n, robot.limits, robot=robot, scene=scene, dwell=dwell,
                   contact_speed=guard)  # fmt: skip


def prepare(
    technique_or_problem: str | os.PathLike[str] | Problem,
    robot: Robot | None = None,
    scene: Scene | None = None,
    *,
    solver: str | None = None,
    knots: int | None = None,
    accept_nearest: bool | None = None,
    cycles: int | None = None,
    min_time: float = MIN_TECHNIQUE_TIME,
    min_cycles: int = MIN_CYCLES,
    safety_limits: SafetyLimits | None = None,
    warm_start: Any = None,
    min_distance: float = MIN_DISTANCE,
    cache: Any = None,
) -> Prepared:
    """Plan a technique, retime its cycle, make the session and check them all.

    Args:
        technique_or_problem: A technique name, a problem file or a :class:`Problem`.
        robot: Default ``load_robot()`` (the Zu7).
        scene: Default ``default_scene(robot)``.
        solver, knots, accept_nearest, warm_start, cache: See
            :func:`massage_opt.planner.plan`.
        cycles: Technique cycles in the session (default: :func:`cycles_needed`).
        min_time: Least technique time [s] when ``cycles`` is None.
        min_cycles: Least number of cycles when ``cycles`` is None.
        safety_limits: E.g. the scene's, tightened for a patient (default: the scene's
            ISO/TS 15066 limits).
        min_distance: Least distance [m] of the arm to the table and of its links (not
            the hand) to the body, checked at every sample of the session.

    Raises:
        CollisionError: The session brings the arm closer than ``min_distance`` to the
            table or the body (the pair, the distance, the time).
        ForceLimitExceeded: The desired force exceeds the region's limit (region, limit [N],
            requested [N]) — checked on the plan, before anything is retimed.
        SpeedLimitExceeded: The tool moves too fast near the body (region, limit [m/s],
            requested [m/s]).
        InfeasibleTechnique, SolverFailure, InexactTiming: From planning and retiming.
    """
    if safety_limits is not None and not isinstance(safety_limits, SafetyLimits):
        raise InvalidInput(
            "safety_limits", type(safety_limits).__name__,
            "a SafetyLimits (e.g. SafetyLimits.from_scene(scene).tightened(40.0)) or None",
        )  # fmt: skip
    if cycles is not None:
        cycles_needed(1.0, cycles)  # a bad count fails before the solve
    robot = load_robot() if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    limits = SafetyLimits.from_scene(scene) if safety_limits is None else safety_limits
    problem = resolve_problem(technique_or_problem)
    region = problem.region or scene.target(problem.target).region
    # the tool may touch the body at the region's transient-contact speed: a bound of the
    # OCP, so that the plan keeps what the session check below demands
    p = plan(problem, robot, scene, solver=solver, accept_nearest=accept_nearest, knots=knots,
             warm_start=warm_start, tool_speed=limits.contact_speed(region),
             near_distance=limits.near_distance, cache=cache)  # fmt: skip
    check_plan(p, limits, scene, robot)  # rejected at planning time, before it is timed
    cycle = retime(p, robot.limits, method="ruckig")
    full = session_of(cycle, robot, scene, cycles=cycles, min_time=min_time,
                      min_cycles=min_cycles)  # fmt: skip
    report = check_plan(full, limits, scene, robot)
    geometry = StationGeometry([("arm", robot, scene.robot_base)], scene)
    distances = geometry.check([full.q], full.t, minimum=min_distance)
    distances.raise_if_below()
    return Prepared(p, cycle, full, report, time_optimal_period(p, robot), robot, scene,
                    distances)  # fmt: skip


@dataclass
class PreparedStation:
    """A technique ready to run on a station: every arm's session on one clock, each
    checked against the safety limits, and all of them against each other, the table and
    the body at every control period.

    Attributes:
        station: The arms.
        plan: The station's plan (per working arm, the parked poses of the idle ones).
        prepared: Arm name -> its :class:`Prepared` (working arms only; sessions aligned).
        sessions: Arm name -> the trajectory it runs (idle arms: a hold), one length.
        distances: The independent distance check of all the sessions together.
    """

    station: Station
    plan: StationPlan
    prepared: dict[str, Prepared]
    sessions: dict[str, Trajectory]
    distances: DistanceCheck

    @property
    def rate(self) -> float:
        """The station's strike (cycle) rate [Hz]."""
        return self.plan.rate


def prepare_station(
    technique_or_problem: str | os.PathLike[str] | Problem,
    station: Station,
    *,
    min_distance: float = MIN_DISTANCE,
    cycles: int | None = None,
    min_time: float = MIN_TECHNIQUE_TIME,
    min_cycles: int = MIN_CYCLES,
    safety_limits: SafetyLimits | None = None,
    **options: Any,
) -> PreparedStation:
    """Plan a technique on a station (:func:`~massage_opt.planner.station.plan_station`),
    retime and check each working arm as :func:`prepare` does, put the sessions on one
    clock (:func:`~massage_opt.timing.align.align_sessions`) and check the distances
    between the arms and to the table and the body at every sample.

    Args:
        technique_or_problem: A technique name, a problem file or a :class:`Problem`.
        station: From :func:`massage_opt.model.station.load_station`.
        min_distance: Least distance [m] between the arms (planned and checked), and of
            every arm to the table and (its links, not the hand) to the body (checked).
        cycles, min_time, min_cycles, safety_limits: As for :func:`prepare`.
        options: ``solver``, ``knots``, ``accept_nearest``, ``warm_start``, ``cache``.

    Raises:
        CollisionError: Two arms, an arm and the table or an arm and the body come closer
            than ``min_distance`` (naming the pair, the distance and the time).
        And what :func:`prepare` raises.
    """
    if cycles is not None:
        cycles_needed(1.0, cycles)
    limits = SafetyLimits.from_scene(station.scene) if safety_limits is None else safety_limits
    problem = resolve_problem(technique_or_problem)
    region = problem.region or station.scene.target(problem.target).region
    sp = plan_station(problem, station, min_distance=min_distance,
                      tool_speed=limits.contact_speed(region),
                      near_distance=limits.near_distance, **options)  # fmt: skip
    prepared: dict[str, Prepared] = {}
    for name, p in sp.plans.items():
        arm = station.arm(name)
        check_plan(p, limits, arm.scene, arm.robot)
        cycle = retime(p, arm.robot.limits, method="ruckig")
        full = session_of(cycle, arm.robot, arm.scene, cycles=cycles, min_time=min_time,
                          min_cycles=min_cycles, home=arm.home)  # fmt: skip
        report = check_plan(full, limits, arm.scene, arm.robot)
        prepared[name] = Prepared(p, cycle, full, report, time_optimal_period(p, arm.robot),
                                  arm.robot, arm.scene)  # fmt: skip
    first = next(iter(prepared.values()))
    trajectories = [
        prepared[a.name].session if a.name in prepared else hold(sp.parked[a.name], first.session)
        for a in station.arms
    ]
    names = [a.name for a in station.arms]
    aligned = dict(zip(names, align_sessions(trajectories, first.cycle.duration), strict=True))
    for name, prep in prepared.items():
        prep.session = aligned[name]
    geometry = StationGeometry([(a.name, a.robot, a.base) for a in station.arms], station.scene)
    any_session = next(iter(aligned.values()))
    distances = geometry.check([aligned[a.name].q for a in station.arms], any_session.t,
                               minimum=min_distance)  # fmt: skip
    distances.raise_if_below()
    return PreparedStation(station, sp, prepared, aligned, distances)


def run_station(prepared: PreparedStation, **options: Any) -> StationRun:
    """Simulate a prepared station (:func:`massage_opt.sim.run.simulate_station`)."""
    return simulate_station(prepared.station, prepared.sessions, **options)


def run(prepared: Prepared, **options: Any) -> RunLog:
    """Simulate a prepared session (``options`` go to :func:`massage_opt.sim.run.simulate`:
    faults, watchdog, duration, progress, seed, the beat's ``correction``...)."""
    return simulate(prepared.session, prepared.robot, prepared.scene, **options)


@dataclass
class CorrectionRun:
    """A beat session run with one strike correction, and its evaluation.

    Attributes:
        correction: The correction's name (a key of
            :data:`massage_opt.control.correction.CORRECTIONS`).
        log: The run.
        evaluation: The run against the expert (Table I cells, the plate channel).
    """

    correction: str
    log: RunLog
    evaluation: TechniqueEvaluation

    @property
    def strikes(self) -> list[dict[str, float]]:
        """Each strike the correction learned from: ``t`` [s], ``desired_peak`` and
        ``measured_peak`` [N], ``error`` = desired - measured [N], ``delta`` after it."""
        return [{**s, "error": s["desired_peak"] - s["measured_peak"]}
                for s in self.log.meta.get("beat_strikes", [])]  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """JSON-serializable figures: the cells, the peak-force error per strike and its
        statistics [N], the learned delta (its unit), the run's times [s]."""
        strikes = self.strikes
        errors = [s["error"] for s in strikes]
        meta = self.log.meta
        return {
            "cells": self.evaluation.expert.to_dict()["cells"],
            "score": self.evaluation.expert.score,
            "total": self.evaluation.expert.total,
            "strikes": strikes,
            "peak_error": {
                "mean": sum(errors) / len(errors) if errors else float("nan"),
                "mean_abs": sum(map(abs, errors)) / len(errors) if errors else float("nan"),
                "max_abs": max(map(abs, errors), default=float("nan")),
            },
            "delta_unit": CORRECTIONS[self.correction].delta_unit,
            "final_delta": strikes[-1]["delta"] if strikes else 0.0,
            "safety_events": meta.get("safety_events", 0),
            "simulated_time": meta.get("simulated_time"),
            "wall_time": meta.get("wall_time"),
        }


def compare_corrections(
    prepared: Prepared,
    names: Iterable[str] = tuple(CORRECTIONS),
    *,
    reuse: Mapping[str, RunLog] | None = None,
    **options: Any,
) -> dict[str, CorrectionRun]:
    """Run one prepared beat session with each strike correction and evaluate each run:
    the same plan, session and seed, only the correction differs.

    Args:
        prepared: A single-arm beat (:func:`prepare`; one arm of a
            :class:`PreparedStation` also works, run alone).
        names: The corrections (keys of :data:`~massage_opt.control.correction.CORRECTIONS`).
        reuse: Runs already made of this session, by correction name (not simulated again).
        options: For :func:`run` (watchdog, duration, seed...).

    Raises:
        UnknownName: A name is not a correction.
        InvalidInput: The session is not a position-mode (beat) session, or a reused run
            was made with another correction.
    """
    kind = get_technique(prepared.plan.info.technique)
    if not kind.position_mode:
        raise InvalidInput("prepared", kind.name, "a beat session (position mode, strikes)")
    reuse = dict(reuse or {})
    out: dict[str, CorrectionRun] = {}
    for name in names:
        if name not in CORRECTIONS:
            raise UnknownName("beat correction", name, CORRECTIONS)
        log = reuse.get(name)
        if log is not None and log.meta.get("beat_correction") != name:
            raise InvalidInput(f"reuse[{name!r}]", log.meta.get("beat_correction"),
                               f"a run made with the {name!r} correction")  # fmt: skip
        log = log if log is not None else run(prepared, correction=name, **options)
        out[name] = CorrectionRun(name, log, evaluate_run(log))
    return out


def evaluate(log: RunLog, **options: Any) -> TechniqueEvaluation:
    """A run against the expert: :func:`massage_opt.analysis.evaluate.evaluate_run`."""
    return evaluate_run(log, **options)


__all__ = [
    "MIN_CYCLES",
    "MIN_TECHNIQUE_TIME",
    "CorrectionRun",
    "Prepared",
    "PreparedStation",
    "compare_corrections",
    "cycles_needed",
    "evaluate",
    "prepare",
    "prepare_station",
    "run",
    "run_station",
    "session_of",
    "time_optimal_period",
]
