"""Replanning in a running process: one technique's OCP built once, each new request a warm
solve of it.

Building a technique's OCP (the CasADi expressions and the solver) costs about as much as
solving it cold; what a user varies between plans enters the OCP only through its
parameters (the knot interval and the template's positions and axes,
:meth:`massage_opt.ocp.OCP.retarget`). A :class:`Replanner` keeps the built OCP and its last
solution, so a new rate, stroke, force level or target is a parameter write and a solve
from the last plan::

    replanner = Replanner("push", solver="fatrop")
    first = replanner.plan()                        # the problem as loaded (a cold solve)
    slower = replanner.plan(period=3.2)             # warm: the same OCP, new parameters
    harder = replanner.plan(peak_force=60.0, target="dachangshu")

A request whose warm solve misses the template is planned the long way (:func:`plan`: a
fresh OCP, the feasibility OCPs, the nearest motion if the problem accepts it), so a
replan never returns less than :func:`plan` would.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from typing import Any

from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.ocp import OCPSolution, build_ocp, solve_ocp
from massage_opt.ocp.solve import predicted
from massage_opt.planner.plan import (
    Plan,
    Request,
    plan,
    plan_from_solution,
    plan_info,
    plan_meta,
    resolve_problem,
)
from massage_opt.problem import Problem, validated

logger = logging.getLogger(__name__)


def changed(
    problem: Problem,
    scene: Any,
    *,
    period: float | None = None,
    amplitude: float | None = None,
    peak_force: float | None = None,
    mean_force: float | None = None,
    target: str | None = None,
) -> Problem:
    """``problem`` with these values changed, validated like a problem file: ``period`` of
    the arm's cycle [s], ``amplitude`` [m] (the beat's stroke, the push's half stroke),
    ``peak_force`` and ``mean_force`` [N], ``target`` (a target of ``scene``; the region
    follows it).

    Raises:
        InvalidInput, UnknownName: A value the problem's schema or the scene rejects.
    """
    p = problem
    timing = p.timing if period is None else replace(p.timing, period=float(period))
    motion = p.motion if amplitude is None else replace(p.motion, amplitude=float(amplitude))
    force = p.force
    if peak_force is not None:
        force = replace(force, peak=float(peak_force))
    if mean_force is not None:
        force = replace(force, mean=float(mean_force))
    changes: dict[str, Any] = {"timing": timing, "motion": motion, "force": force}
    if target is not None:
        scene.target(target)  # UnknownName with the scene's targets
        changes.update(target=target, region="")
    return validated(replace(p, **changes))


class Replanner:
    """The built OCP of one technique, replanned warm for new requests.

    Args:
        technique_or_problem: A technique name, a problem file or a :class:`Problem`: the
            OCP's structure (technique, tool, knots, limits, weights) and its first request.
        robot: The arm (default ``load_robot()``).
        scene: The body (default ``default_scene(robot)``).
        solver: ``"ipopt"`` or ``"fatrop"`` (default: the problem's).
        knots: N (default: the problem's).
        tool_speed: Largest tool speed [m/s] within ``near_distance`` [m] of the skin (as
            :func:`~massage_opt.planner.plan`), None for no such bound.

    Attributes:
        problem: The request last planned.
        last: Its solution (the next solve's start), None before the first plan.
        solves: Warm solves done; ``fallbacks``: requests planned the long way.
    """

    def __init__(
        self,
        technique_or_problem: Any,
        robot: Any = None,
        scene: Any = None,
        *,
        solver: str | None = None,
        knots: int | None = None,
        tool_speed: float | None = None,
        near_distance: float = 0.05,
    ) -> None:
        self.problem: Problem = resolve_problem(technique_or_problem)
        self.robot = load_robot() if robot is None else robot
        self.scene = default_scene(self.robot) if scene is None else scene
        self._speed = {"tool_speed": tool_speed, "near_distance": near_distance}
        self.ocp = build_ocp(self.problem, self.robot, self.scene, knots=knots, solver=solver,
                             **self._speed)  # fmt: skip
        self.ocp.set_solver(self.ocp.solver, warm=True)  # its solver is built at the first solve
        self.last: OCPSolution | None = None
        self.solves = 0
        self.fallbacks = 0

    def request(self, **changes: Any) -> Problem:
        """The last request with ``changes`` (the keywords of :func:`changed`: ``period``,
        ``amplitude``, ``peak_force``, ``mean_force``, ``target``), validated like a
        problem file."""
        return changed(self.problem, self.scene, **changes)

    def plan(self, **changes: Any) -> Plan:
        """Plan the last request with ``changes`` (those of :meth:`request`): a warm solve
        of the built OCP from the last plan, or (its template missed) :func:`plan`.

        Raises:
            InvalidInput, UnknownName: A change the problem or the scene rejects.
            InfeasibleTechnique, SolverFailure: As :func:`plan`, for a request the warm
                solve could not meet.
        """
        t0 = time.perf_counter()
        problem = self.request(**changes)
        ocp = self.ocp
        before = ocp.template_at_knots().position
        ocp.retarget(problem)
        warm = self.last is not None
        start = predicted(ocp, self.last, before) if warm else None
        sol = solve_ocp(ocp, warm_start=start)
        self.solves += 1
        if not sol.template_met:
            logger.info("%s: the warm solve missed the template; planning it from scratch",
                        problem.technique)  # fmt: skip
            self.fallbacks += 1
            result = plan(problem, self.robot, self.scene, ocp.solver, knots=ocp.knots,
                          profile=ocp.template.profile, **self._speed)  # fmt: skip
            self.problem, self.last = problem, result.solution
            return result
        self.problem, self.last = problem, sol
        info = plan_info(ocp, self.robot, Request(1.0 / ocp.period, ocp.template.amplitude),
                         accepted=False)  # fmt: skip
        meta = plan_meta(problem)
        meta["replan"] = {"warm": warm, "solve_time": sol.solve_time}
        return plan_from_solution(ocp, sol, info, meta, time.perf_counter() - t0)


__all__ = ["Replanner", "changed"]
