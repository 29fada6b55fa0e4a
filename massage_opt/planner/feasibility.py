"""What the arm can do where a request is infeasible: the fastest cycle at the requested
amplitude and the largest amplitude at the requested rate, each the optimum of one OCP (the
technique's periodic OCP with the template held hard and the period, resp. the stroke, a
decision variable), cold from several starts, the best kept. A solver failure is never
read as infeasibility."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from massage_opt.errors import SolverFailure
from massage_opt.ocp import build_ocp, solve_ocp
from massage_opt.problem import Problem
from massage_opt.techniques import get_technique

logger = logging.getLogger(__name__)

#: Cold starts of the feasibility OCPs: the tool's turn about its axis [deg] in the IK
#: guess. The problems are nonconvex and the turn picks the basin (the beat at N = 30:
#: 1.15 Hz from the home turn, 1.44 Hz turned by 45-135 deg, 1.40 Hz by 180-270 deg), so
#: the starts span the whole turn.
START_YAWS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
#: Initial period of the minimum-period OCP's starts, in requested periods [-], and
#: initial stroke of the maximum-stroke OCP's, in requested strokes [-].
PERIOD_START = 2.0
STROKE_START = 0.5

#: Iteration limit of a feasibility start [-] (or the problem's, if lower): the converged
#: starts of the beat's minimum-period OCP take 24-199 iterations; a start still going at
#: twice that is in a basin that does not converge (it ran the problem's 1000 iterations
#: to Maximum_Iterations_Exceeded: 23 s of the 36 s search).
START_MAX_ITER = 400

#: Relative margin [-] by which the nearest feasible motion stays inside the feasibility
#: boundary (the boundary itself is met only to the solver's tolerance).
NEAREST_MARGIN = 1e-3


@dataclass(frozen=True)
class Achievable:
    """What the arm can do where the request is infeasible: the optima of the two
    feasibility OCPs (:func:`find_achievable`).

    Attributes:
        max_frequency_at_amplitude: Fastest feasible cycle at the requested amplitude [Hz]
            (1 / the minimum period).
        max_amplitude_at_frequency: Largest feasible amplitude at the requested rate [m]
            (NaN for a technique without a stroke, or if no start converged).
        knots: N of the OCPs that found them.
        status: Solver status of the kept (best) solution of each OCP.
        converged: Starts that converged to a feasible solution, per OCP, of ``starts``.
        starts: Cold starts tried per OCP.
        solves: OCP solves in all.
        search_time: Wall-clock time [s].
    """

    max_frequency_at_amplitude: float
    max_amplitude_at_frequency: float
    knots: int
    status: dict[str, str]
    converged: dict[str, int]
    starts: int
    solves: int
    search_time: float

    def as_dict(self) -> dict[str, float]:
        out = {"max_frequency_at_amplitude": self.max_frequency_at_amplitude}
        if not math.isnan(self.max_amplitude_at_frequency):
            out["max_amplitude_at_frequency"] = self.max_amplitude_at_frequency
        return out


def _best_of_starts(ocp: Any, period: float, amplitude: float, key: Callable[[Any], float]):
    """Solve ``ocp`` cold from each of :data:`START_YAWS` at the initial period [s] and
    amplitude [m]; return the feasible solution with the smallest ``key`` (or None), the
    statuses and the number of starts that converged to a feasible solution."""
    best, statuses, converged = None, [], 0
    for i, yaw in enumerate(START_YAWS):
        ocp.set_template(period, amplitude)
        sol = solve_ocp(ocp, yaw=math.radians(yaw))
        statuses.append(sol.status)
        logger.info("feasibility: %s OCP, start %d/%d: %s in %.1f s (%.3g Hz, %.3g cm)",
                    ocp.objective.replace("_", "-"), i + 1, len(START_YAWS), sol.status,
                    sol.solve_time, 1.0 / sol.period, sol.amplitude * 100)  # fmt: skip
        if sol.template_met:
            converged += 1
            if best is None or key(sol) < key(best):
                best = sol
    return best, statuses, converged


@contextlib.contextmanager
def search_progress(say: Callable[[str], None]) -> Iterator[None]:
    """While the block runs, pass the planner's INFO records (the feasibility search, start
    by start: the minutes of an infeasible request) to ``say`` as progress lines, and only
    there."""
    planner = logging.getLogger("massage_opt.planner")

    class Forward(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            say(record.getMessage())

    handler, level, propagate = Forward(logging.INFO), planner.level, planner.propagate
    planner.addHandler(handler)
    planner.setLevel(logging.INFO)
    planner.propagate = False
    try:
        yield
    finally:
        planner.removeHandler(handler)
        planner.setLevel(level)
        planner.propagate = propagate


def find_achievable(
    problem: Problem,
    robot: Any,
    scene: Any,
    profile: Any = None,
    *,
    knots: int | None = None,
    period: float | None = None,
    amplitude: float | None = None,
    tool_speed: float | None = None,
    near_distance: float = 0.05,
    feasible_at: float | None = None,
) -> tuple[Achievable, dict[str, Any]]:
    """The fastest feasible cycle at the requested amplitude and the largest feasible
    amplitude at the requested period, each the optimum of one OCP: the technique's
    periodic OCP with the template held hard and the period (resp. the stroke) a decision
    variable (:func:`massage_opt.ocp.build_ocp` objectives ``"min_period"`` and
    ``"max_amplitude"``), solved with IPOPT cold from each of :data:`START_YAWS` (each within
    :data:`START_MAX_ITER` iterations), the best feasible solution kept.

    Args:
        problem, robot, scene, profile: As for :func:`plan`.
        knots: N (default: the problem's).
        period: Requested period [s] (default: the problem's).
        amplitude: Requested amplitude [m] (default: the problem's).
        tool_speed, near_distance: The tool-speed bound near the skin, as for
            :func:`~massage_opt.ocp.build_ocp` (None: none).
        feasible_at: A period [s]: if the minimum period is no longer, the request at it
            is feasible and the maximum-stroke OCP is not solved (its figures are NaN and
            ``None``, its status ``"not needed"``): half the search, for a planner that
            only asks whether a request is feasible.

    Returns:
        (Achievable, {"frequency": minimum-period solution, "amplitude": maximum-stroke
        solution or None}); each solution is at its own period and amplitude.

    Raises:
        SolverFailure: No start of the minimum-period OCP converged (a failure to solve
            is never reported as infeasibility).
    """
    t0 = time.perf_counter()
    limit = min(problem.solver.max_iter, START_MAX_ITER)
    problem = dataclasses.replace(problem, solver=dataclasses.replace(problem.solver,
                                                                      max_iter=limit))
    kw: dict[str, Any] = {"knots": knots, "solver": "ipopt", "period": period,
                          "tool_speed": tool_speed, "near_distance": near_distance,
                          "amplitude": amplitude}  # fmt: skip
    fast = build_ocp(problem, robot, scene, profile, objective="min_period", **kw)
    T_req, A_req = fast.period, fast.template.amplitude
    sol_f, status_f, conv_f = _best_of_starts(
        fast, PERIOD_START * T_req, A_req, key=lambda s: s.period
    )
    if sol_f is None:
        raise SolverFailure("ipopt", ", ".join(status_f),
                            f"the minimum-period OCP (N={fast.knots}) converged from none of "
                            f"{len(START_YAWS)} starts; try more knots or max_iter")  # fmt: skip
    sol_a, status_a, conv_a = None, ["no stroke"], 0
    if feasible_at is not None and sol_f.period <= feasible_at:
        status_a = ["not needed"]
    elif A_req > 0 and get_technique(problem.technique).stroke:
        big = build_ocp(problem, robot, scene, profile, objective="max_amplitude", **kw)
        sol_a, status_a, conv_a = _best_of_starts(
            big, T_req, STROKE_START * A_req, key=lambda s: -s.amplitude
        )
    n_a = len(START_YAWS) if status_a[0] not in ("no stroke", "not needed") else 0
    best_status = {"frequency": sol_f.status, "amplitude": sol_a.status if sol_a else status_a[0]}
    result = Achievable(
        max_frequency_at_amplitude=1.0 / sol_f.period,
        max_amplitude_at_frequency=sol_a.amplitude if sol_a is not None else float("nan"),
        knots=fast.knots,
        status=best_status,
        converged={"frequency": conv_f, "amplitude": conv_a},
        starts=len(START_YAWS),
        solves=len(START_YAWS) + n_a,
        search_time=time.perf_counter() - t0,
    )
    logger.info("feasibility: %s", result)
    return result, {"frequency": sol_f, "amplitude": sol_a}




__all__ = ["NEAREST_MARGIN", "START_MAX_ITER", "START_YAWS", "Achievable", "find_achievable",
           "search_progress"]  # fmt: skip
