"""The one place that chains the stages: problem -> plan -> retime -> session -> simulate
-> evaluate.

Every command and example that runs a technique goes through here, so each choice is made
once: the cycle is retimed with Ruckig on the plan's own timing (exact, or an error), the
session keeps the near-body speed limit, the plan and the session are checked against the
safety limits before anything runs, and a session lasts at least :data:`MIN_CYCLES` cycles
and :data:`MIN_TECHNIQUE_TIME` (enough to resolve a technique's frequency).
"""

from __future__ import annotations

import copy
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
from massage_opt.sim.world import DEFAULT_TISSUE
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


@dataclass(frozen=True)
class PatientFit:
    """A patient's tissue as the controller read it in a contact dwell (:func:`fit_patient`).

    Attributes:
        factor: The patient's tissue stiffness over the body model's [-], assumed the same
            in every region: ``ratio ** n`` (``n`` the touched region's exponent); 1.0
            where the ratio lies within the fit's own error (the controller's deadband,
            ``ESTIMATE_DEADBAND``) or there is no fit.
        ratio: What the dwell read [-]: the tangent stiffness at the same force over the
            body model's (a press), or the model's depth at the dwell's force over the
            measured depth (a stroke); None: no fit (a technique without a dwell fit, too
            few samples in contact, readings that fit no one tissue).
        residual: The fit's RMS misfit [N], None without a fit.
        region: The region touched.
        body_model: The body model for this patient, ``scene.with_tissue_scaled(factor)``:
            plan for it (:func:`prepare`) and give it to the controller
            (:func:`~massage_opt.sim.run.simulate`'s ``body_model``).
        log: The probe's run: the session's approach, guarded touch and contact dwell.
    """

    factor: float
    ratio: float | None
    residual: float | None
    region: str
    body_model: Scene
    log: RunLog

    @property
    def safety_events(self) -> list[dict[str, Any]]:
        """The probe's safety events (a tripped probe's fit is no ground to plan on)."""
        return self.log.safety_events

    def as_dict(self) -> dict[str, Any]:
        """JSON-able summary: ratio, factor, residual [N], region and safety events."""
        return {"ratio": self.ratio, "factor": self.factor, "residual": self.residual,
                "region": self.region, "safety_events": self.safety_events}  # fmt: skip

    def __str__(self) -> str:
        if self.ratio is None:
            return f"patient fit ({self.region}): none, the body model's tissue is kept"
        return (f"patient fit ({self.region}): the dwell read {self.ratio:.3f} x the body "
                f"model's (misfit {self.residual or 0.0:.2f} N RMS): tissue "
                f"{self.factor:.3g} x as stiff")  # fmt: skip


def fit_patient(
    session: Trajectory,
    robot: Robot,
    scene: Scene,
    *,
    body_model: Scene | None = None,
    faults: Iterable[Any] = (),
    tissue: str = DEFAULT_TISSUE,
    watchdog: bool = True,
    seed: int = 0,
) -> PatientFit:
    """Touch the patient and read their tissue before the technique: the ``session``'s
    approach, guarded touch and contact dwell, simulated up to the technique's first
    sample on the patient (``scene`` with ``faults``, e.g. a stiffness step at 0 s, each
    fault copied: a fault keeps its state), and the controller's fit of its
    ``body_model``'s law (default ``scene``) in the dwell (press and push).

    A plan for the body model gives a patient 0.3x as stiff 45 % of the indentation they
    need (the law's depth goes as the stiffness to the -1/n): the correction then has to
    find the rest within the room the plan leaves the arm (the shipped press on x0.3
    tracked at 4.7x its nominal error). Planned for the fitted patient
    (:attr:`PatientFit.body_model`), the indentation is the plan's own.

    Raises:
        InvalidInput: A session without a technique phase.
    """
    technique = np.flatnonzero(session.phase == "technique")
    if technique.size == 0:
        raise InvalidInput("session", "no technique phase",
                           "a planned session (approach, dwell, technique, retract)")  # fmt: skip
    end = float(session.t[technique[0]]) + 2.0 * float(session.period)
    model = scene if body_model is None else body_model
    log = simulate(session, robot, scene, duration=end, faults=copy.deepcopy(list(faults)),
                   watchdog=watchdog, seed=seed, tissue=tissue, body_model=model)  # fmt: skip
    settings = log.meta["controller"]
    region = session.info.region or next(iter(scene.regions))  # as simulate() judges it
    ratio, acted = settings.get("dwell_ratio"), settings.get("stiffness_ratio")
    factor = 1.0 if ratio is None or not acted else float(acted) ** (
        model.region(region).tissue.exponent)  # fmt: skip
    return PatientFit(factor, ratio, settings.get("fit_residual") if ratio is not None else None,
                      region, model.with_tissue_scaled(factor), log)  # fmt: skip


@dataclass(frozen=True)
class PatientPlan:
    """A technique planned for the patient it will touch (:func:`prepare_for_patient`).

    Attributes:
        prepared: The last plan, made for the last fit's body model (``prepared.scene``).
            Simulated on the patient: ``simulate(prepared.session, robot, scene,
            faults=..., body_model=prepared.scene)``.
        fits: Every probe's fit, the first on the body model's own plan; the last one
            read the patient within the fit's error of the model planned for (factor 1)
            unless ``rounds`` ran out or a probe stopped (:attr:`PatientFit.safety_events`).
    """

    prepared: Prepared
    fits: list[PatientFit]

    @property
    def body_model(self) -> Scene:
        """The body model the plan was made for (the patient as fitted)."""
        return self.prepared.scene

    @property
    def factor(self) -> float:
        """The fitted patient's tissue stiffness over ``scene``'s [-]."""
        return math.prod(f.factor for f in self.fits)


def prepare_for_patient(
    technique_or_problem: str | os.PathLike[str] | Problem,
    robot: Robot,
    scene: Scene,
    *,
    faults: Iterable[Any] = (),
    tissue: str = DEFAULT_TISSUE,
    watchdog: bool = True,
    rounds: int = 3,
    **options: Any,
) -> PatientPlan:
    """Plan a technique for the patient in front of the arm: prepare it for the body model
    (``scene``), touch the patient (:func:`fit_patient`; in simulation the patient is
    ``scene`` with ``faults``), and while the dwell reads another tissue than the one
    planned for, plan again for the fitted patient and touch again (at most ``rounds``
    touches). ``options`` go to :func:`prepare` (``cache``, ``accept_nearest``,
    ``min_time``...).

    Why more than one touch: the dwell reads a patient far from the body model with a
    bias (the shipped push on x0.3 read 0.2), and a patient read within the fit's error
    of the plan's model leaves the plan's indentation alone.

    Raises:
        InvalidInput: ``rounds`` < 1. As :func:`prepare` and :func:`fit_patient`.
    """
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise InvalidInput("rounds", rounds, "an integer >= 1 (touches of the patient)")
    faults = list(faults)
    problem = resolve_problem(technique_or_problem)
    prepared = prepare(problem, robot, scene, **options)
    fits: list[PatientFit] = []
    for _ in range(rounds):
        fit = fit_patient(prepared.session, robot, scene, body_model=prepared.scene,
                          faults=faults, tissue=tissue, watchdog=watchdog)  # fmt: skip
        fits.append(fit)
        if fit.factor == 1.0 or fit.safety_events:
            break
        logger.info("%s", fit)
        prepared = prepare(problem, robot, fit.body_model, **options)
    return PatientPlan(prepared, fits)


def evaluate(log: RunLog, **options: Any) -> TechniqueEvaluation:
    """A run against the expert: :func:`massage_opt.analysis.evaluate.evaluate_run`."""
    return evaluate_run(log, **options)


__all__ = [
    "MIN_CYCLES",
    "MIN_TECHNIQUE_TIME",
    "CorrectionRun",
    "PatientFit",
    "PatientPlan",
    "Prepared",
    "PreparedStation",
    "compare_corrections",
    "cycles_needed",
    "evaluate",
    "fit_patient",
    "prepare",
    "prepare_for_patient",
    "prepare_station",
    "run",
    "run_station",
    "session_of",
    "time_optimal_period",
]
