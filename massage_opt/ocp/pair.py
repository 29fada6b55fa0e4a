"""Two arms in one OCP: each arm's technique OCP declared in one shared ``Opti``, coupled by
the least distance between the arms.

Each arm keeps the whole of its own OCP (:func:`~massage_opt.ocp.build.build_ocp`: limits,
template, skin and the links' clearances); the pair adds, at every knot, that the spheres
covering one arm (:class:`~massage_opt.model.spheres.SphereCover`, conservative: their
distance never exceeds the geometries') stay ``min_distance`` [m] from the other's. Only
the sphere pairs that come near each other at a knot on the starting paths are constrained
there (:data:`NEAR_MARGIN`; a link near the base never meets the other arm). The two-arm
beat's pair had 10365 distance constraints over its 60 knots when every pair within 15 cm
at any knot was constrained at all of them, and has 1780; its build and solve went from
15.8 s to 10.6 s (about half of it is the solver's creation: CasADi's expansion and
derivatives). The final trajectory is checked independently, on every 8 ms sample, with
the exact geometry (:class:`~massage_opt.model.collision.StationGeometry`). The objective
is the sum of the arms'; both arms share the period (the knot interval is one parameter
per arm, set alike).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from massage_opt.errors import InvalidInput
from massage_opt.model.collision import MIN_DISTANCE
from massage_opt.model.spheres import COVER_SLACK, SphereCover
from massage_opt.ocp.build import OCP, build_ocp
from massage_opt.ocp.solve import (
    OCPSolution,
    check_solution,
    read_solution,
    run_solver,
    set_initial,
)
from massage_opt.ocp.solvers import configure_solver

logger = logging.getLogger(__name__)

#: A sphere pair gets a distance constraint at a knot where, on the starting paths, it
#: comes within the least distance + KNOT_MARGIN + this [m] (there or at a neighbouring
#: knot): how far the arms may move from their starts towards each other. A pair left out
#: that still came closer gets its constraint and the pair is solved again (:func:`couple`).
NEAR_MARGIN = 0.05
#: The knots keep this much more than the least distance [m]: the constraint holds at the
#: knots, and between them the arms' samples came 0.3 mm closer on a bilateral press.
KNOT_MARGIN = 0.005


@dataclass
class PairOCP:
    """Both arms' OCPs in one Opti, with the distance between the arms.

    Attributes:
        ocps: One :class:`OCP` per arm (sharing ``opti``).
        opti: The shared CasADi Opti problem.
        covers: One sphere cover per arm.
        pairs: Constrained sphere pairs (P, 2): index into the first and second cover.
        min_distance: Least distance between the arms [m].
        build_time: Wall-clock time to build both OCPs and the coupling [s].
    """

    ocps: tuple[OCP, OCP]
    opti: ca.Opti
    covers: tuple[SphereCover, SphereCover]
    pairs: np.ndarray
    min_distance: float
    build_time: float

    def knot_distances(self, solutions: tuple[OCPSolution, OCPSolution]) -> np.ndarray:
        """Least sphere-cover distance between the arms at each knot (N+1,) [m] (over all
        sphere pairs, constrained or not)."""
        return cover_distances(self.covers, (solutions[0].q, solutions[1].q))


@dataclass
class PairSolution:
    """A solved pair: each arm's solution and the coupling's diagnostics.

    Attributes:
        solutions: One :class:`OCPSolution` per arm (checked independently per arm).
        success: Whether the solver converged.
        status: Solver return status.
        iterations: Solver iterations.
        solve_time: Wall-clock solve time [s].
        knot_distance: Least sphere-cover distance between the arms over the knots [m].
    """

    solutions: tuple[OCPSolution, OCPSolution]
    success: bool
    status: str
    iterations: int
    solve_time: float
    knot_distance: float

    @property
    def template_met(self) -> bool:
        """Whether both arms met their templates (sigma <= 1)."""
        return self.success and all(s.template_met for s in self.solutions)


def pair_covers(arms: tuple[tuple[Any, Any, str], tuple[Any, Any, str]]
                ) -> tuple[SphereCover, SphereCover]:  # fmt: skip
    """The two arms' sphere covers (:data:`COVER_SLACK`), from ``(robot, scene, name)``."""
    a, b = (SphereCover(robot, scene.robot_base, name, slack=COVER_SLACK)
            for robot, scene, name in arms)  # fmt: skip
    return a, b


def cover_distances(covers: tuple[SphereCover, SphereCover],
                    paths: tuple[np.ndarray, np.ndarray]) -> np.ndarray:  # fmt: skip
    """Least distance between two sphere covers [m] at each sample of two joint paths
    (K, n) taken at the same times: a lower bound of the arms' distance."""
    a, b = covers
    ra, rb = a.radii, b.radii
    out = []
    for qa, qb in zip(*paths, strict=True):
        d = np.linalg.norm(a.centers(qa)[:, None, :] - b.centers(qb)[None, :, :], axis=2)
        out.append(float(np.min(d - ra[:, None] - rb[None, :])))
    return np.array(out)


def _near_pairs(covers: tuple[SphereCover, SphereCover], paths: tuple[np.ndarray, np.ndarray],
                near: float) -> np.ndarray:  # fmt: skip
    """Per knot of the starting paths, which sphere pairs come within ``near`` [m] there or
    at a neighbouring knot (K, A, B) (the solution's knot k stays near the start's)."""
    a, b = covers
    ra, rb = a.radii, b.radii
    close = []
    for qa, qb in zip(*paths, strict=True):
        d = np.linalg.norm(a.centers(qa)[:, None, :] - b.centers(qb)[None, :, :], axis=2)
        close.append(d - ra[:, None] - rb[None, :] < near)
    close = np.array(close)
    return close | np.roll(close, 1, axis=0) | np.roll(close, -1, axis=0)


def build_pair_ocp(
    problems: tuple[Any, Any],
    arms: tuple[tuple[Any, Any, str], tuple[Any, Any, str]],
    starts: tuple[OCPSolution, OCPSolution],
    *,
    knots: int | None = None,
    min_distance: float = MIN_DISTANCE,
    near: float | None = None,
    also: tuple[np.ndarray, np.ndarray] | None = None,
    **options: Any,
) -> PairOCP:
    """Build the two arms' OCPs in one Opti with the distance between them.

    Args:
        problems: One problem per arm (same technique and period; e.g. the second arm's
            half a cycle behind: ``timing.phase = 0.5``).
        arms: ``(robot, scene, name)`` per arm, each scene with its arm's base.
        starts: A solution per arm to start from (e.g. each arm planned alone); their
            paths choose the sphere pairs that get a constraint at each knot (closer than
            ``near`` there).
        knots: N (default: the first problem's).
        min_distance: Least distance between the arms [m].
        near: See ``starts`` [m] (default ``min_distance`` + :data:`KNOT_MARGIN` +
            :data:`NEAR_MARGIN`).
        also: Joint paths (N+1, n) per arm whose pairs within the default ``near`` are
            constrained too (a solution in which a pair left out came too close).
        options: For :func:`~massage_opt.ocp.build.build_ocp` (``tool_speed``,
            ``near_distance``, ``objective``: a feasibility OCP shares its period or stroke
            between the arms; ``solver`` is always IPOPT: fatrop's stage structure does not
            span two arms).

    Raises:
        InvalidInput: The problems' periods differ, or a bad ``min_distance``.
    """
    if not min_distance >= 0:
        raise InvalidInput("min_distance", min_distance, ">= 0 m")
    periods = [p.timing.cycle_period for p in problems]
    if abs(periods[0] - periods[1]) > 1e-12:
        raise InvalidInput("problems", periods, "two problems with the same cycle period")
    t0 = time.perf_counter()
    opti = ca.Opti()
    N = int(knots if knots is not None else problems[0].solver.knots)
    ocps = tuple(
        build_ocp(problem, robot, scene, knots=N, solver="ipopt", opti=opti, **options)
        for problem, (robot, scene, _) in zip(problems, arms, strict=True)
    )
    covers = pair_covers(arms)
    wide = min_distance + KNOT_MARGIN + NEAR_MARGIN
    paths = tuple(_resample(s.q, N + 1) for s in starts)
    reach = wide if near is None else float(near)
    close = _near_pairs(covers, paths, reach)  # type: ignore[arg-type]
    if also is not None:
        close |= _near_pairs(covers, tuple(_resample(q, N + 1) for q in also), wide)
    close = close[:N]  # X[N] is X[0]
    pairs = np.argwhere(close.any(axis=0))
    for key in ("h", "amplitude"):  # a feasibility OCP: one period / stroke for both
        if key in ocps[0].free:
            opti.subject_to(ocps[0].free[key] == ocps[1].free[key])
    fa, fb = (c.casadi_centers() for c in covers)
    ra, rb = covers[0].radii, covers[1].radii
    for k in range(N):
        at = np.argwhere(close[k])
        if not len(at):
            continue
        ia, ib = at[:, 0], at[:, 1]
        gap = (fa(ocps[0].X[k][: ocps[0].n])[:, ia.tolist()]
               - fb(ocps[1].X[k][: ocps[1].n])[:, ib.tolist()])  # fmt: skip
        # squared distances: smooth where the distance itself is not (at 0)
        opti.subject_to(ca.sum1(gap * gap).T >= ca.DM((ra[ia] + rb[ib] + min_distance
                                                       + KNOT_MARGIN) ** 2))  # fmt: skip
    opti.minimize(ocps[0].cost_expr + ocps[1].cost_expr)
    configure_solver(ocps[0], "ipopt")
    ocps[1].solver = ocps[1]._solver_set = "ipopt"
    out = PairOCP(ocps, opti, covers, pairs, float(min_distance),  # type: ignore[arg-type]
                  time.perf_counter() - t0)  # fmt: skip
    logger.info("built the pair OCP: N=%d, %d sphere pairs, %.2f s", N, len(pairs),
                out.build_time)  # fmt: skip
    return out


def _resample(q: np.ndarray, count: int) -> np.ndarray:
    if len(q) == count:
        return q
    s_old, s_new = np.linspace(0.0, 1.0, len(q)), np.linspace(0.0, 1.0, count)
    return np.stack([np.interp(s_new, s_old, q[:, j]) for j in range(q.shape[1])], axis=1)


def couple(
    problems: tuple[Any, Any],
    arms: tuple[tuple[Any, Any, str], tuple[Any, Any, str]],
    starts: tuple[OCPSolution, OCPSolution],
    *,
    hold: bool = False,
    attempts: int = 3,
    **options: Any,
) -> tuple[PairOCP, PairSolution]:
    """Build the pair (:func:`build_pair_ocp`, ``options``) and solve it from ``starts``.
    A sphere pair without a constraint at a knot that came closer than the constrained
    distance there gets one, and the pair is solved again from that solution (at most
    ``attempts`` solves in all). ``hold``: each arm's template is its start's period and
    stroke, held as its start met it (a plan, not a feasibility OCP)."""
    also, init = None, starts
    for attempt in range(1, attempts + 1):
        pair = build_pair_ocp(problems, arms, starts, also=also, **options)
        if hold:
            for ocp, start in zip(pair.ocps, starts, strict=True):
                ocp.set_template(start.period, start.amplitude)
                ocp.hold_template(start.template_met)
        solved = solve_pair_ocp(pair, init)
        apart = solved.knot_distance >= pair.min_distance + KNOT_MARGIN - 1e-4
        if apart or not solved.success or attempt == attempts:
            break
        logger.info("pair OCP: a pair without a constraint came to %.3f m; solving again with "
                    "it", solved.knot_distance)  # fmt: skip
        init = solved.solutions
        also = tuple(s.q for s in init)
    return pair, solved


def solve_pair_ocp(pair: PairOCP, starts: tuple[OCPSolution, OCPSolution], *,
                   check: bool = True) -> PairSolution:  # fmt: skip
    """Solve ``pair`` from ``starts`` (one solution per arm) and check each arm's solution
    independently (:func:`~massage_opt.ocp.solve.check_solution`)."""
    for ocp, start in zip(pair.ocps, starts, strict=True):
        set_initial(ocp, start)
    solved = run_solver(pair.opti, "ipopt")
    stats, solve_time = solved.stats, solved.solve_time
    sols = tuple(read_solution(ocp, solved) for ocp in pair.ocps)
    if check:
        for ocp, sol in zip(pair.ocps, sols, strict=True):
            check_solution(ocp, sol)
    out = PairSolution(
        sols,  # type: ignore[arg-type]
        bool(stats.get("success", False)),
        str(stats.get("return_status", "unknown")),
        int(stats.get("iter_count", -1)),
        solve_time,
        float(np.min(pair.knot_distances(sols))),  # type: ignore[arg-type]
    )
    logger.info("pair OCP: %s in %d it, %.2f s, least knot distance %.3f m", out.status,
                out.iterations, solve_time, out.knot_distance)  # fmt: skip
    return out


__all__ = ["KNOT_MARGIN", "NEAR_MARGIN", "PairOCP", "PairSolution", "build_pair_ocp", "couple",
           "cover_distances", "pair_covers", "solve_pair_ocp"]  # fmt: skip
