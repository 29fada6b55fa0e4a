"""Solve a built technique OCP (IPOPT or fatrop), warm start, and check the solution
independently with Pinocchio at a finer time resolution than the knots."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any, cast

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from massage_opt.errors import SolverFailure
from massage_opt.model.geometry import ToolOnBody
from massage_opt.model.kinematics import frame_jacobian, frame_placements
from massage_opt.ocp.build import OCP, initial_guess
from massage_opt.ocp.constraints import (
    Samples,
    TemplateOrientation,
    TemplatePosition,
    ToolSpeedNearBody,
)
from massage_opt.ocp.solvers import configure_solver

logger = logging.getLogger(__name__)

@dataclass
class OCPSolution:
    """A solved technique cycle with its diagnostics.

    Attributes:
        status: Solver return status (e.g. ``"Solve_Succeeded"``).
        success: Whether the solver converged.
        solver: ``"ipopt"`` or ``"fatrop"``.
        iterations: Solver iterations.
        solve_time: Wall-clock solve time [s].
        cost: Optimal cost [-].
        sigma: Template slack [-]: worst template deviation at the knots in units of the
            OCP's (margined) tolerance; <= 1 means the template is met at the knots.
        t: Knot times (N+1,) [s], t_N = period.
        q, dq, ddq: Joint position, velocity, acceleration at the knots (N+1, n).
        jerk: Joint jerk per interval (N, n) [rad/s^3].
        period: Cycle period [s].
        amplitude: Template amplitude [m].
        violations: Independent (Pinocchio, finely sampled) violation per constraint,
            in its unit (rad, rad/s, rad/s^2, rad/s^3, m); plus ``periodicity``.
        max_violation: Largest entry of ``violations``.
        template_error: Largest deviation from the template, finely sampled:
            ``{"position": m, "orientation": rad}``.
        min_manipulability: Smallest Yoshikawa manipulability of the tool Jacobian over
            the cycle (distance from singularity) [-].
        lam_g: Constraint multipliers as the solver sees them (for warm starts).
    """

    status: str
    success: bool
    solver: str
    iterations: int
    solve_time: float
    cost: float
    sigma: float
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    jerk: np.ndarray
    period: float
    amplitude: float
    violations: dict[str, float] = field(default_factory=dict)
    max_violation: float = float("nan")
    template_error: dict[str, float] = field(default_factory=dict)
    min_manipulability: float = float("nan")
    lam_g: np.ndarray | None = field(default=None, repr=False)

    @property
    def template_met(self) -> bool:
        """Whether the OCP met the template at the knots (sigma <= 1)."""
        return self.success and self.sigma <= 1.0 + 1e-6


def _state_guess(q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Periodic finite-difference velocity and acceleration of a periodic path (N, n)."""
    dq = (np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)) / (2 * h)
    ddq = (np.roll(q, -1, axis=0) - 2 * q + np.roll(q, 1, axis=0)) / h**2
    return dq, ddq, (np.roll(ddq, -1, axis=0) - ddq) / h


def _spline_state(q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity and acceleration at the knots and jerk per interval of the periodic cubic
    spline through a periodic path (N, n) at knot interval ``h`` [s]: piecewise constant
    jerk with continuous position, velocity and acceleration, the OCP's own integrator, so
    the state it gives meets the dynamics exactly."""
    t = np.arange(len(q) + 1) * h
    spline = CubicSpline(t, np.vstack([q, q[:1]]), bc_type="periodic")
    return spline(t[:-1], 1), spline(t[:-1], 2), 6.0 * spline.c[0]


def predicted(ocp: OCP, start: OCPSolution, before: np.ndarray) -> OCPSolution:
    """``start`` moved to ``ocp``'s template: each knot's joints shifted by the
    differential IK of the tool position's change from ``before`` (the template's knot
    positions (N, 3) [m, world] that ``start`` solved) to the current template's, their
    derivatives by the periodic cubic spline through the shifts (so the start still meets
    the dynamics); the multipliers kept. A warm start from another request then starts on
    the new template instead of a force level's few millimetres off it (the press between
    peaks of 35 and 42 N on IPOPT: 17-25 iterations without, 9-19 with; on fatrop, 10-11
    with the shifts' finite differences, 8-9 with the spline)."""
    N, n = ocp.knots, ocp.n
    if len(start.q) != N + 1 or abs(start.period - ocp.period) > 1e-12:
        return start  # set_initial rescales another period's path itself
    after = ocp.template_at_knots().position
    to_base = ocp.scene.robot_base.rotation.T
    shift = np.zeros((N, n))
    for k in range(N):
        jac = frame_jacobian(ocp.robot, start.q[k], ocp.problem.tool)[:3]
        shift[k] = np.linalg.lstsq(jac, to_base @ (after[k] - before[k]), rcond=None)[0]
    dq, ddq, jerk = _spline_state(shift, ocp.period / N)
    close = lambda a: np.vstack([a, a[:1]])  # noqa: E731 - the periodic end knot
    return replace(start, q=start.q + close(shift), dq=start.dq + close(dq),
                   ddq=start.ddq + close(ddq), jerk=start.jerk + jerk)  # fmt: skip


def set_initial(ocp: OCP, warm_start: OCPSolution | None, yaw: float = 0.0) -> np.ndarray | None:
    """Initial values of ``ocp``'s variables: ``warm_start`` (time-rescaled to the current
    period), else the IK path of the template with the tool turned ``yaw`` [rad]. Returns
    the multipliers to start from: ``warm_start``'s when they fit, else None (zeros; a cold
    start must not inherit the previous solve's)."""
    opti, N, n = ocp.opti, ocp.knots, ocp.n
    if warm_start is not None:
        q, dq, ddq, jerk = warm_start.q, warm_start.dq, warm_start.ddq, warm_start.jerk
        # a warm start from another period: same joint path, derivatives rescaled in time
        r = warm_start.period / ocp.period
        if len(q) != N + 1:
            s_old = np.linspace(0.0, 1.0, len(q))
            s_new = np.linspace(0.0, 1.0, N + 1)
            q = np.stack([np.interp(s_new, s_old, q[:, j]) for j in range(n)], axis=1)
            dq, ddq, jerk = _state_guess(q[:-1], ocp.period / N)
            dq, ddq = np.vstack([dq, dq[:1]]), np.vstack([ddq, ddq[:1]])
            r = 1.0
        dq, ddq, jerk = dq * r, ddq * r**2, jerk * r**3
        sigma = max(warm_start.sigma, 0.0)
    else:
        qk = initial_guess(ocp.robot, ocp.scene, ocp.problem.tool, ocp.template,
                           ocp.knot_times()[:-1], yaw)  # fmt: skip
        qk = np.unwrap(qk, axis=0)
        dqk, ddqk, jerk = _state_guess(qk, ocp.period / N)
        q, dq, ddq = (np.vstack([a, a[:1]]) for a in (qk, dqk, ddqk))
        sigma = 0.05  # the IK guess follows the template closely
    if ocp.objective != "fit":
        sigma = min(sigma, 1.0)  # the feasibility OCPs hold the template hard
    start = np.concatenate([q[0], dq[0], ddq[0]])
    states = np.hstack([q, dq, ddq, np.tile(start, (N + 1, 1)), np.full((N + 1, 1), sigma)])
    stages = np.hstack([states[:-1], np.asarray(jerk)[:N]])  # x_k then u_k
    opti.set_initial(ocp.decision, np.concatenate([stages.ravel(), states[-1]]))
    if "h" in ocp.free:
        opti.set_initial(ocp.free["h"], ocp.period / N)
    if "amplitude" in ocp.free:
        opti.set_initial(ocp.free["amplitude"], ocp.template.amplitude)
    if warm_start is not None and warm_start.lam_g is not None:
        if warm_start.lam_g.shape[0] == opti.ng and warm_start.solver == ocp.solver:
            return warm_start.lam_g
    return None


def solve_ocp(
    ocp: OCP, warm_start: OCPSolution | None = None, *, solver: str | None = None,
    check: bool = True, refine: int = 8, raise_on_failure: bool = False, yaw: float = 0.0,
) -> OCPSolution:  # fmt: skip
    """Solve ``ocp`` and (``check=True``) verify the solution with Pinocchio.

    Args:
        ocp: From :func:`massage_opt.ocp.build_ocp`.
        warm_start: A previous solution (same or another period/amplitude) to start from;
            its multipliers are reused when the constraint count matches.
        solver: Switch solver (``"ipopt"`` / ``"fatrop"``) before solving.
        check: Run the independent check (:func:`check_solution`).
        refine: Samples per knot interval for the check [-].
        raise_on_failure: Raise :class:`SolverFailure` if the solver did not converge.
        yaw: A cold start's turn of the tool about its axis [rad], relative to its
            direction at home (different starts of a nonconvex problem).
    """
    if solver is not None and solver != ocp._solver_set:
        configure_solver(ocp, solver)
    lam = set_initial(ocp, warm_start, yaw)
    solved = run_solver(ocp.opti, ocp.solver, lam)
    result = read_solution(ocp, solved)
    if raise_on_failure and not result.success:
        raise SolverFailure(ocp.solver, result.status, "try more knots, a longer period or "
                            "max_iter")  # fmt: skip
    if check:
        check_solution(ocp, result, refine=refine)
    return result


@dataclass
class SolverRun:
    """One run of an Opti's solver: ``value`` reads an expression of its variables at the
    result, ``stats`` are the solver's, ``solve_time`` its wall time [s] and ``lam_g`` its
    constraint multipliers as the solver sees them (the next warm start's)."""

    value: Any
    stats: dict[str, Any]
    solve_time: float
    lam_g: np.ndarray | None


def run_solver(opti: ca.Opti, solver: str, lam_g: np.ndarray | None = None) -> SolverRun:
    """Solve ``opti`` from its initial values and the multipliers ``lam_g`` (zeros if None);
    a solver that stops with an error leaves the start (its status says why).

    Once Opti has built its solver, the start goes to the solver as arguments: Opti's own
    ``set_initial(opti.lam_g, ...)`` costs 20-140 ms at these sizes (push to press), as much
    as a warm solve's iterations."""
    adv = opti.advanced
    lam0 = np.zeros(opti.ng) if lam_g is None else lam_g
    t0 = time.perf_counter()
    try:
        if adv.problem_dirty() or adv.solver_dirty():  # only Opti's solve builds the solver
            opti.set_initial(opti.lam_g, lam0)
            opti.solve_limited()
            lam = np.asarray(opti.value(opti.lam_g)).ravel()
        else:
            adv.solve_prepare()
            arg = adv.arg()
            arg["lam_g0"] = lam0
            res = adv.solve_actual(arg)
            adv.res(res)  # ``advanced`` is a copy of the Opti: it holds the result
            adv.mark_solved()
            opti = adv
            lam = np.asarray(res["lam_g"]).ravel()
    except RuntimeError as exc:  # e.g. a failed step computation, a NaN parameter
        reason = str(exc).strip().splitlines()[-1]
        logger.info("%s stopped with an error: %s", solver, reason)
        start = opti.initial()
        return SolverRun(lambda expr: opti.value(expr, start),
                         {"return_status": f"error: {reason}", "success": False},
                         time.perf_counter() - t0, None)  # fmt: skip
    return SolverRun(opti.value, opti.stats(), time.perf_counter() - t0, lam)


def read_solution(ocp: OCP, solved: SolverRun) -> OCPSolution:
    """The :class:`OCPSolution` of ``ocp``'s variables in a solved Opti (unchecked)."""
    values, stats, solve_time = solved.value, solved.stats, solved.solve_time
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False))
    if ocp.solver == "fatrop" and status == "0":
        status = "Solve_Succeeded"  # fatrop reports its exit code
    iterations = int(stats.get("iter_count", -1))
    n, N = ocp.n, ocp.knots
    if ocp.free:  # a feasibility OCP found its own period or stroke
        h = ocp.free.get("h")
        a = ocp.free.get("amplitude")
        ocp.adopt(
            N * float(values(h)) if h is not None else ocp.period,
            float(values(a)) if a is not None else ocp.template.amplitude,
        )
    flat = np.asarray(values(ocp.decision)).ravel()
    nx = 6 * n + 1
    stages = flat[: N * (nx + n)].reshape(N, nx + n)
    Xv = np.vstack([stages[:, :nx], flat[N * (nx + n):]])
    Uv = stages[:, nx:]
    try:
        cost = float(values(ocp.cost_expr))
    except RuntimeError:
        cost = float("nan")
    result = OCPSolution(
        status=status,
        success=success,
        solver=ocp.solver,
        iterations=iterations,
        solve_time=solve_time,
        cost=cost,
        sigma=float(Xv[0, 6 * n]),
        t=ocp.knot_times(),
        q=Xv[:, :n],
        dq=Xv[:, n : 2 * n],
        ddq=Xv[:, 2 * n : 3 * n],
        jerk=Uv.reshape(N, n),
        period=ocp.period,
        amplitude=ocp.template.amplitude,
        lam_g=solved.lam_g,
    )
    logger.info(
        "%s %s: %s in %d it, %.1f ms, sigma %.3f", ocp.problem.technique, ocp.solver,
        status, iterations, solve_time * 1e3, result.sigma,
    )  # fmt: skip
    return result


def sample_solution(sol: OCPSolution, refine: int = 8) -> tuple[np.ndarray, ...]:
    """Exact samples of the piecewise-cubic joint path between the knots.

    Returns ``(t, q, dq, ddq, jerk)`` with ``refine`` samples per interval plus the end.
    """
    N = len(sol.jerk)
    h = sol.period / N
    tau = np.arange(refine) / refine * h
    ts, qs, dqs, ddqs, js = [], [], [], [], []
    for k in range(N):
        q, dq, ddq, u = sol.q[k], sol.dq[k], sol.ddq[k], sol.jerk[k]
        tt = tau[:, None]
        ts.append(sol.t[k] + tau)
        qs.append(q + dq * tt + ddq * tt**2 / 2 + u * tt**3 / 6)
        dqs.append(dq + ddq * tt + u * tt**2 / 2)
        ddqs.append(ddq + u * tt)
        js.append(np.tile(u, (refine, 1)))
    ts.append([sol.t[-1]])
    qs.append(sol.q[-1:])
    dqs.append(sol.dq[-1:])
    ddqs.append(sol.ddq[-1:])
    js.append(sol.jerk[-1:])
    return tuple(np.concatenate(a) for a in (ts, qs, dqs, ddqs, js))


def check_solution(ocp: OCP, sol: OCPSolution, refine: int = 8) -> dict[str, float]:
    """Independent check: sample the solution ``refine`` times per interval, evaluate the
    tool and flange with Pinocchio (``kinematics.frame_placements``) and every constraint's
    violation; store them in ``sol.violations`` / ``sol.max_violation`` and return them."""
    t, q, dq, ddq, jerk = sample_solution(sol, refine)
    robot, tool = ocp.robot, ocp.problem.tool
    frames = frame_placements(robot, q, (tool, robot.flange_frame))
    world = ocp.scene.robot_base.homogeneous @ frames
    p, R, flange = world[:, 0, :3, 3], world[:, 0, :3, :3], world[:, 1, :3, 3]
    # the tool speed only where a constraint bounds it (a Jacobian per sample)
    speed = np.zeros(len(t))
    if any(isinstance(con, ToolSpeedNearBody) for con in ocp.constraints):
        on_body = ToolOnBody(robot, tool, ocp.scene)
        speed = np.array([on_body.state_speed(qi, dqi) for qi, dqi in zip(q, dq, strict=True)])
    samples = Samples(t, q, dq, ddq, jerk, p, R, flange, ocp.template.sample(t), speed)
    violations = {con.name: con.violation(samples) for con in ocp.constraints}
    x0 = np.concatenate([sol.q[0], sol.dq[0], sol.ddq[0]])
    xN = np.concatenate([sol.q[-1], sol.dq[-1], sol.ddq[-1]])
    violations["periodicity"] = float(np.max(np.abs(xN - x0)))
    sol.violations = violations
    sol.max_violation = float(max(violations.values()))
    by_name = {con.name: con for con in ocp.constraints}
    position = cast(TemplatePosition, by_name["template_position"])
    orientation = cast(TemplateOrientation, by_name["template_orientation"])
    sol.template_error = {
        "position": float(np.max(position.deviation(samples))),
        "orientation": float(np.max(orientation.deviation(samples))),
    }
    manip = []
    for qi in q[::refine]:
        J = frame_jacobian(robot, qi, tool)
        manip.append(float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0))))
    sol.min_manipulability = float(min(manip))
    return violations


__all__ = ["OCPSolution", "SolverRun", "check_solution", "predicted", "read_solution",
           "run_solver", "sample_solution", "set_initial", "solve_ocp"]  # fmt: skip
