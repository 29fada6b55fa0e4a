"""Plan a technique on a station of one or two arms.

* An alternating technique (the beat, :attr:`Technique.alternate`) on two arms: each arm
  gets its own problem (:func:`arm_problems`: the target on its side, the lateral motion
  mirrored, half the combined rate, the second arm half a cycle behind); each is planned
  alone first (:func:`~massage_opt.planner.plan.plan`, with its feasibility search), then
  both together in one OCP with the distance between the arms
  (:mod:`massage_opt.ocp.pair`), started from the two single plans.
* Both arms in step (``hands = "together"`` in the problem: a bilateral press on the two
  ``bilateral`` points): the same, at the problem's rate, in phase.
* Any other technique, or one arm: the arm that works the problem's target plans it; the
  other holds its parked pose (:attr:`StationPlan.parked`).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from massage_opt.errors import InvalidInput, SolverFailure
from massage_opt.model.collision import MIN_DISTANCE
from massage_opt.model.station import Arm, Station
from massage_opt.ocp.pair import PairSolution, couple, cover_distances, pair_covers
from massage_opt.planner.cache import cached, resolve_cache
from massage_opt.planner.feasibility import Achievable, find_achievable
from massage_opt.planner.plan import Plan, plan, plan_from_solution, resolve_problem
from massage_opt.problem import Problem
from massage_opt.techniques import get_technique
from massage_opt.units import SERVO_PERIOD

logger = logging.getLogger(__name__)


@dataclass
class StationPlan:
    """A technique planned on a station.

    Attributes:
        plans: Arm name -> its plan, for the arms that work (both for an alternating beat).
        parked: Arm name -> joint positions [rad] it holds, for the idle arms.
        alternate: Whether the working arms take turns (then ``rate`` is the combined one).
        rate: Strikes (or cycles) per second of the whole station [Hz]: the per-arm
            frequency times the number of alternating arms.
        pair: The two-arm OCP's solution (None with one working arm).
        min_distance: Least distance the arms are planned to keep [m].
        total_time: Wall-clock planning time [s].
    """

    plans: dict[str, Plan]
    parked: dict[str, np.ndarray]
    alternate: bool
    rate: float
    pair: PairSolution | None = None
    min_distance: float = MIN_DISTANCE
    total_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)


def arm_problems(problem: Problem, station: Station) -> dict[str, Problem]:
    """Each working arm's own problem.

    One working arm (the one that works ``problem.target``'s side; the first arm on a
    single-arm station): the problem as it is, its target and lateral motion taken to the
    arm's side. Two arms and an alternating technique: each arm at ``1 / n`` of the
    problem's rate (the problem's rate is the combined one), arm i ``i / n`` of a cycle
    behind, on the problem's ``bilateral`` pair of points.
    """
    mode = hands(problem, station)
    if mode != "one":
        n = station.n_arms
        timing = problem.timing
        pair = dataclasses.replace(problem, target=problem.bilateral or problem.target)
        if mode == "together":
            return {arm.name: _on_arm(pair, arm, timing) for arm in station.arms}
        period = timing.period * n if timing.period > 0 else 0.0
        return {
            arm.name: _on_arm(pair, arm, dataclasses.replace(
                timing, frequency=timing.frequency / n, period=period, phase=i / n))
            for i, arm in enumerate(station.arms)
        }  # fmt: skip
    arm = working_arm(problem, station)
    return {arm.name: _on_arm(problem, arm, problem.timing)}


def hands(problem: Problem, station: Station) -> str:
    """How ``station`` works ``problem``: ``"one"``, ``"alternate"`` or ``"together"``
    (:attr:`Problem.hands`, else the technique's own; always ``"one"`` with one arm)."""
    if station.n_arms == 1:
        return "one"
    if problem.hands:
        return problem.hands
    return "alternate" if get_technique(problem.technique).alternate else "one"


def working_arm(problem: Problem, station: Station) -> Arm:
    """The arm that works ``problem.target`` (its side), the first arm if there is one."""
    if station.n_arms == 1:
        return station.arms[0]
    for arm in station.arms:
        if arm.target(problem.target) == problem.target:
            return arm
    return station.arms[0]


def _on_arm(problem: Problem, arm: Arm, timing: Any) -> Problem:
    motion = dataclasses.replace(problem.motion, rotation=problem.motion.rotation * arm.mirror)
    return dataclasses.replace(problem, target=arm.target(problem.target), motion=motion,
                               timing=timing)  # fmt: skip


def plan_station(
    technique_or_problem: Any,
    station: Station,
    *,
    min_distance: float = MIN_DISTANCE,
    **options: Any,
) -> StationPlan:
    """Plan a technique on ``station``.

    Args:
        technique_or_problem: A technique name, a problem file or a :class:`Problem`.
        station: From :func:`massage_opt.model.station.load_station`.
        min_distance: Least distance between the arms [m] (the pair OCP's constraint).
        options: For :func:`~massage_opt.planner.plan.plan` (``knots``, ``solver``,
            ``accept_nearest``, ``tool_speed``, ``near_distance``, ``warm_start``,
            ``cache``: the station's plan is cached whole, each arm's too).

    Raises:
        InfeasibleTechnique: An arm cannot make its share (with the achievable values).
        SolverFailure: The two-arm OCP did not converge from the single plans.
    """
    problem = resolve_problem(technique_or_problem)
    cache = resolve_cache(options.pop("cache", None))
    options = {**options, "cache": cache}
    inputs = (problem, station, float(min_distance),
              {k: v for k, v in options.items() if k != "cache"})  # fmt: skip
    compute = functools.partial(_plan_station, problem, station, float(min_distance), options)
    return cached(cache, "plan_station", inputs, compute)


def _plan_station(problem: Problem, station: Station, min_distance: float,
                  options: dict[str, Any]) -> StationPlan:  # fmt: skip
    t0 = time.perf_counter()
    problems = arm_problems(problem, station)
    arms = {name: station.arm(name) for name in problems}
    plans = {name: plan(p, arms[name].robot, arms[name].scene, **options)
             for name, p in problems.items()}  # fmt: skip
    parked = {a.name: a.home.copy() for a in station.arms if a.name not in plans}
    alternate = hands(problem, station) == "alternate"
    pair = None
    if len(plans) > 1:
        plans, pair = _plan_pair(problems, plans, arms, min_distance, options)
    first = next(iter(plans.values()))
    rate = first.frequency * (len(plans) if alternate else 1)
    out = StationPlan(plans, parked, alternate, rate, pair, float(min_distance),
                      time.perf_counter() - t0)  # fmt: skip
    logger.info("planned %s on %d arm(s): %.3f Hz at the station in %.1f s", problem.technique,
                len(plans), rate, out.total_time)  # fmt: skip
    return out


@dataclass(frozen=True)
class StationAchievable:
    """What two alternating arms can do together (:func:`station_feasibility`).

    Attributes:
        max_rate_at_amplitude: Fastest strike rate of the station at the requested stroke
            [Hz]: the arms' shared minimum period, both in one OCP with the distance
            between them, times the number of arms.
        max_amplitude_at_rate: Largest common stroke at the requested station rate [m].
        per_arm: Each arm's own feasibility (:class:`Achievable`), the starts of the pair.
        status: The pair OCPs' solver status, per objective.
        search_time: Wall-clock time [s].
    """

    max_rate_at_amplitude: float
    max_amplitude_at_rate: float
    per_arm: dict[str, Achievable]
    status: dict[str, str]
    search_time: float


def station_feasibility(
    technique_or_problem: Any,
    station: Station,
    *,
    knots: int | None = None,
    min_distance: float = MIN_DISTANCE,
    **options: Any,
) -> StationAchievable:
    """The feasibility OCPs of an alternating technique on two arms: each arm's own
    (:func:`~massage_opt.planner.feasibility.find_achievable`, several cold starts), then
    both arms in one minimum-period OCP and one maximum-stroke OCP, sharing the period or
    the stroke and keeping ``min_distance`` [m] apart, started from the arms' optima.

    Raises:
        InvalidInput: Not two arms taking turns (:func:`hands` is not ``"alternate"``).
    """
    t0 = time.perf_counter()
    problem = resolve_problem(technique_or_problem)
    if hands(problem, station) != "alternate":
        raise InvalidInput("technique_or_problem", problem.name,
                           "an alternating technique (the beat) on a station of two arms")
    problems = arm_problems(problem, station)
    a, b = tuple(problems)
    arm_pair = ((station.arm(a).robot, station.arm(a).scene, a),
                (station.arm(b).robot, station.arm(b).scene, b))  # fmt: skip
    per_arm, found = {}, {}
    for (robot, scene, name) in arm_pair:
        per_arm[name], found[name] = find_achievable(problems[name], robot, scene, knots=knots,
                                                     **options)  # fmt: skip
    N = per_arm[a].knots
    figures, status = {}, {}
    for objective, key in (("min_period", "frequency"), ("max_amplitude", "amplitude")):
        starts = (found[a][key], found[b][key])
        _, solved = couple((problems[a], problems[b]), arm_pair, starts, knots=N,
                           min_distance=min_distance, objective=objective, **options)
        status[key] = solved.status
        sol = solved.solutions[0]
        ok = solved.template_met
        figures[key] = (len(problems) / sol.period if key == "frequency" else sol.amplitude
                        ) if ok else math.nan  # fmt: skip
    return StationAchievable(figures["frequency"], figures["amplitude"], per_arm, status,
                             time.perf_counter() - t0)  # fmt: skip


def _plan_pair(
    problems: dict[str, Problem],
    plans: dict[str, Plan],
    arms: dict[str, Arm],
    min_distance: float,
    options: dict[str, Any],
) -> tuple[dict[str, Plan], PairSolution]:
    # both arms at the slower one's period (an arm that accepted the nearest motion may be
    # slower than the other), on whole servo periods so that the cycles retime exactly
    period = max(p.period for p in plans.values())
    period = float(np.ceil(period / SERVO_PERIOD - 1e-9) * SERVO_PERIOD)
    for name, p in list(plans.items()):
        if abs(p.period - period) > 1e-9:
            timing = dataclasses.replace(problems[name].timing, period=period)
            amplitude = dataclasses.replace(problems[name].motion, amplitude=p.amplitude)
            problems[name] = dataclasses.replace(problems[name], timing=timing, motion=amplitude)
            arm = arms[name]
            plans[name] = plan(problems[name], arm.robot, arm.scene,
                               **{**options, "warm_start": p.solution})  # fmt: skip
    a, b = tuple(plans)
    speed = {k: options[k] for k in ("tool_speed", "near_distance") if k in options}
    names = (a, b)
    starts = (plans[a].solution, plans[b].solution)
    arm_pair = ((arms[a].robot, arms[a].scene, a), (arms[b].robot, arms[b].scene, b))
    gaps = cover_distances(pair_covers(arm_pair), (starts[0].q, starts[1].q))
    if gaps.min() >= min_distance:
        # apart already: the pair's cost is the sum of the arms' own, so the two single
        # optima are the pair's (the sessions' exact check follows in prepare_station)
        solved = PairSolution(starts, True, "apart without coupling", 0, 0.0, float(gaps.min()))
        for n in names:
            plans[n].meta["pair"] = {"knot_distance": solved.knot_distance, "sphere_pairs": 0}
        return plans, solved
    pair, solved = couple((problems[a], problems[b]), arm_pair, starts, hold=True,
                          knots=plans[a].info.knots, min_distance=min_distance, **speed)
    if not solved.template_met:
        raise SolverFailure("ipopt", solved.status, "the two-arm OCP did not converge from the "
                            "single-arm plans; lower min_distance or move the bases apart")
    out = {}
    for n, ocp, sol in zip(names, pair.ocps, solved.solutions, strict=True):
        meta = {**plans[n].meta, "pair": {"knot_distance": solved.knot_distance,
                                          "sphere_pairs": int(len(pair.pairs))}}  # fmt: skip
        out[n] = plan_from_solution(ocp, sol, plans[n].info, meta,
                                    plans[n].total_time + pair.build_time + solved.solve_time)
    return out, solved


__all__ = ["StationAchievable", "StationPlan", "arm_problems", "hands", "plan_station",
           "station_feasibility", "working_arm"]  # fmt: skip
