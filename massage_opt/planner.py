"""Plan one technique cycle: problem -> OCP -> solution -> :class:`Plan`, with the
feasibility search that says what the arm can do when the expert's timing is too fast.

When the OCP cannot meet the template within the arm's limits (the beat at the expert's
16.5 cm and 2.79 Hz needs about 25 m/s^2 at the tool), :func:`plan` computes, by solving
the same OCP (a bisection on the cycle period, then on the amplitude, each step an OCP
solve warm-started from the last), the fastest feasible cycle at the requested amplitude
and the largest feasible amplitude at the requested rate, and raises
:class:`~massage_opt.errors.InfeasibleTechnique` with both; with ``accept_nearest`` it plans
the nearest of the two instead (the smaller relative change) and records it.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from ._io import write_text_atomic
from .errors import FileFormatError, InfeasibleTechnique, InvalidInput, SolverFailure
from .problem import Problem, load_problem

logger = logging.getLogger(__name__)

PLAN_FORMAT = "massage_opt.plan"
PLAN_VERSION = 1


@dataclass
class Plan:
    """A planned technique cycle (periodic: it chains into a session).

    Attributes:
        technique: Technique name.
        t: Knot times (N+1,) [s], from 0 to ``period``.
        q, dq, ddq: Joint position [rad], velocity [rad/s], acceleration [rad/s^2] (N+1, n).
        jerk: Joint jerk per knot interval (N, n) [rad/s^3].
        period: Cycle period [s].
        amplitude: Template amplitude used [m] (beat: vertical stroke; push: half stroke).
        template_position: Fitted Cartesian template, tool positions, world (N+1, 3) [m].
        template_z_axis: Template tool z axes, world (N+1, 3).
        tool_position: Tool positions the plan reaches (Pinocchio), world (N+1, 3) [m].
        tool_rotation: Tool rotations (N+1, 3, 3).
        contact: Contact-phase flag per knot (N+1,).
        f_d: Desired contact force at the knots (N+1,) [N].
        force: The desired force profile over the cycle (callable ``f_d(t)``, ``.period``);
            None after :func:`load_plan` if the technique models are unavailable.
        joint_names: Arm joint names.
        status, success, solver, iterations: Solver diagnostics.
        solve_time: Wall-clock time of the final solve [s]; build_time: OCP build [s];
            total_time: everything including a feasibility search [s].
        cost: Optimal cost [-].
        max_violation: Largest independent (Pinocchio) constraint violation (units of
            each constraint: rad, rad/s, rad/s^2, rad/s^3, m).
        violations: Per-constraint independent violations.
        template_error: Largest deviation from the template: position [m],
            orientation [rad] (finely sampled).
        min_manipulability: Smallest manipulability over the cycle [-].
        meta: technique, problem, tool frame, region, target, requested and used
            frequency/amplitude, ``accepted_nearest``, achievable values...
    """

    technique: str
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    jerk: np.ndarray
    period: float
    amplitude: float
    template_position: np.ndarray
    template_z_axis: np.ndarray
    tool_position: np.ndarray
    tool_rotation: np.ndarray
    contact: np.ndarray
    f_d: np.ndarray
    force: Any
    joint_names: tuple[str, ...]
    status: str
    success: bool
    solver: str
    iterations: int
    solve_time: float
    build_time: float
    total_time: float
    cost: float
    max_violation: float
    violations: dict[str, float]
    template_error: dict[str, float]
    min_manipulability: float
    meta: dict[str, Any] = field(default_factory=dict)
    solution: Any = field(default=None, repr=False, compare=False)

    @property
    def frequency(self) -> float:
        """Cycle frequency [Hz]."""
        return 1.0 / self.period

    @property
    def tool_frame(self) -> str:
        """Tool frame the plan moves."""
        return str(self.meta.get("tool", ""))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict (arrays as nested lists)."""
        force = self.force.to_dict() if hasattr(self.force, "to_dict") else None
        out: dict[str, Any] = {"format": PLAN_FORMAT, "version": PLAN_VERSION}
        for name in _ARRAYS:
            out[name] = np.asarray(getattr(self, name)).tolist()
        for name in _SCALARS:
            out[name] = getattr(self, name)
        out["joint_names"] = list(self.joint_names)
        out["violations"] = dict(self.violations)
        out["template_error"] = dict(self.template_error)
        out["force"] = force
        out["meta"] = self.meta
        return out

    def to_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the plan as JSON atomically (temp file, then ``os.replace``)."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=True))


_ARRAYS = ("t", "q", "dq", "ddq", "jerk", "template_position", "template_z_axis",
           "tool_position", "tool_rotation", "contact", "f_d")  # fmt: skip
_SCALARS = ("technique", "period", "amplitude", "status", "success", "solver", "iterations",
            "solve_time", "build_time", "total_time", "cost", "max_violation",
            "min_manipulability")  # fmt: skip


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read a plan written by :meth:`Plan.to_json`; :class:`FileFormatError` if malformed."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FileFormatError(p, f"cannot read: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise FileFormatError(p, f"not JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise FileFormatError(p, f"not a plan file (format must be {PLAN_FORMAT!r})")
    try:
        kw: dict[str, Any] = {
            name: np.asarray(data[name], dtype=float) for name in _ARRAYS if name != "contact"
        }
        kw["contact"] = np.asarray(data["contact"], dtype=bool)
        kw.update({name: data[name] for name in _SCALARS})
        kw["period"] = float(kw["period"])
        kw["amplitude"] = float(kw["amplitude"])
        plan = Plan(
            **kw,
            force=_rebuild_force(data.get("force")),
            joint_names=tuple(data["joint_names"]),
            violations=dict(data["violations"]),
            template_error=dict(data["template_error"]),
            meta=dict(data["meta"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(p, f"missing or malformed field: {exc}") from exc
    n = len(plan.joint_names)
    if plan.q.ndim != 2 or plan.q.shape != (len(plan.t), n) or plan.dq.shape != plan.q.shape:
        raise FileFormatError(p, f"q/dq must have shape ({len(plan.t)}, {n})")
    return plan


def _rebuild_force(info: Any) -> Any:
    if not info:
        return None
    try:
        from .ocp.template import CycleForce
        from .techniques import force_profile

        profile = force_profile(info["technique"], **info.get("profile_params", {}))
        window = tuple(info["window"]) if info.get("window") else None
        return CycleForce(profile, info["period"], info["scale"], window, info["time_scale"])
    except Exception:  # the plan stays usable without its force model
        logger.warning("could not rebuild the force profile of the plan", exc_info=True)
        return None


def _resolve_problem(technique_or_problem: Any) -> Problem:
    if isinstance(technique_or_problem, Problem):
        return technique_or_problem
    if isinstance(technique_or_problem, (str, os.PathLike)):
        # load_problem takes str() of it, as typed for str | Path
        return load_problem(cast("str | Path", technique_or_problem))
    raise InvalidInput(
        "technique_or_problem", technique_or_problem,
        "a technique name, a problem file path or a Problem",
    )  # fmt: skip


@dataclass(frozen=True)
class Achievable:
    """Result of the feasibility search (each value found by solving the OCP).

    Attributes:
        max_frequency_at_amplitude: Fastest feasible cycle at the requested amplitude [Hz].
        max_amplitude_at_frequency: Largest feasible amplitude at the requested rate [m]
            (NaN for techniques without an amplitude).
        solves: OCP solves the search took.
        search_time: Wall-clock time [s].
    """

    max_frequency_at_amplitude: float
    max_amplitude_at_frequency: float
    solves: int
    search_time: float

    def as_dict(self) -> dict[str, float]:
        out = {"max_frequency_at_amplitude": self.max_frequency_at_amplitude}
        if not math.isnan(self.max_amplitude_at_frequency):
            out["max_amplitude_at_frequency"] = self.max_amplitude_at_frequency
        return out


def _feasible(sol: Any) -> bool:
    return bool(sol.template_met)


def _bisect(
    good: float,
    bad: float,
    best: Any,
    solve_at: Callable[[float], Any],
    width: Callable[[float], float],
) -> tuple[float, Any]:
    """Shrink the bracket between a feasible ``good`` and an infeasible ``bad`` value (either
    order) until it is narrower than ``width(good)``; return the last feasible value and its
    solution (``best`` is the solution at the starting ``good``)."""
    while abs(bad - good) > width(good):
        mid = 0.5 * (good + bad)
        sol = solve_at(mid)
        if _feasible(sol):
            good, best = mid, sol
        else:
            bad = mid
    return good, best


def find_achievable(ocp: Any, failed: Any = None, rtol: float = 0.01) -> tuple[Achievable, dict]:
    """Fastest feasible frequency at the requested amplitude and largest feasible amplitude
    at the requested frequency of ``ocp``'s template, each by bisection over OCP solves
    (IPOPT; every step warm-started from the last feasible solution).

    Args:
        ocp: A built OCP (its template holds the request).
        failed: The infeasible solution at the request (warm start), optional.
        rtol: Relative width [-] of the final bracket.

    Returns:
        (Achievable, {"frequency": (period, solution), "amplitude": (amplitude, solution)})
        with the feasible solutions at the bracket ends the search stopped at.
    """
    from .ocp import solve_ocp

    t0 = time.perf_counter()
    solver = ocp.solver
    if solver != "ipopt":
        ocp.set_solver("ipopt")
    T_req, A_req = ocp.period, ocp.template.amplitude
    solves = 0
    last = failed

    def solve(period: float, amplitude: float) -> Any:
        # warm start from the last feasible solution (the bracket's feasible end): an
        # infeasible one is a compromise the next solve would have to climb out of
        nonlocal solves, last
        ocp.set_template(period, amplitude)
        sol = solve_ocp(ocp, warm_start=last, check=False)
        solves += 1
        if _feasible(sol):
            last = sol
        return sol

    try:
        # fastest cycle at the requested amplitude: grow the period until feasible, bisect
        lo, hi, best = T_req, None, None
        T = T_req
        for _ in range(8):
            T *= 2.0
            sol = solve(T, A_req)
            if _feasible(sol):
                hi, best = T, sol
                break
            lo = T
        if hi is None:
            f_max, found_f = 0.0, None
        else:
            hi, best = _bisect(hi, lo, best, lambda T: solve(T, A_req), lambda T: rtol * T)
            f_max, found_f = 1.0 / hi, (hi, best)
        # largest amplitude at the requested period
        last = failed
        if A_req > 0:
            lo_a, hi_a = 0.0, A_req
            sol = solve(T_req, 0.0)
            if not _feasible(sol):  # the failed request is a poor start for a tiny stroke
                last = None
                sol = solve(T_req, 0.0)
            if _feasible(sol):
                lo_a, best_a = _bisect(
                    lo_a, hi_a, sol, lambda A: solve(T_req, A), lambda _: rtol * A_req
                )
                a_max, found_a = lo_a, (lo_a, best_a)
            else:
                a_max, found_a = 0.0, None
        else:
            a_max, found_a = float("nan"), None
    finally:
        ocp.set_template(T_req, A_req)
        if solver != "ipopt":
            ocp.set_solver(solver)
    result = Achievable(f_max, a_max, solves, time.perf_counter() - t0)
    logger.info("feasibility search: %s in %d solves", result, solves)
    return result, {"frequency": found_f, "amplitude": found_a}


def plan(
    technique_or_problem: str | os.PathLike[str] | Problem,
    robot: Any = None,
    scene: Any = None,
    solver: str | None = None,
    accept_nearest: bool | None = None,
    *,
    knots: int | None = None,
    profile: Any = None,
    warm_start: Any = None,
    search_rtol: float = 0.01,
    safety_limits: Any = None,
) -> Plan:
    """Plan one cycle of a technique, checked against the safety limits.

    After solving, :func:`massage_opt.control.safety.check_plan` checks the desired force
    against the region's planning limit (ISO/TS 15066 Annex A with margins, and a patient's
    tightened limit) and the tool speed near the body; a plan over either is rejected here,
    at planning time. The check's result is in ``plan.meta["safety"]``.

    Args:
        technique_or_problem: ``"beat"``/``"press"``/``"push"``/``"vibrate"`` (a shipped
            problem), a path to a problem TOML file, or a :class:`Problem`.
        robot: :class:`massage_opt.robot.Robot` (default ``load_robot()``, the Zu7).
        scene: :class:`massage_opt.body.Scene` (default ``default_scene(robot)``).
        solver: ``"ipopt"`` or ``"fatrop"`` (default: the problem's).
        accept_nearest: If the request is infeasible, plan the nearest feasible motion
            instead of raising (default: the problem's ``accept_nearest``).
        knots: N (default: the problem's).
        profile: Desired force profile (default: the technique's fitted profile).
        warm_start: An :class:`~massage_opt.ocp.OCPSolution` to start from.
        search_rtol: Relative precision [-] of the feasibility search's bisections.
        safety_limits: A :class:`~massage_opt.control.safety.SafetyLimits` (e.g. the
            scene's, tightened for a patient); default ``SafetyLimits.from_scene(scene)``.

    Raises:
        ForceLimitExceeded: The desired force exceeds the region's limit (the error names
            the region, the limit [N] and the requested force [N]).
        SpeedLimitExceeded: The tool moves faster than allowed near the body (region,
            limit [m/s], requested speed [m/s]).
        InfeasibleTechnique: The requested timing/amplitude is infeasible (with the
            achievable values) and ``accept_nearest`` is off.
        SolverFailure: The solver failed on a feasible-looking request.
    """
    from .control.safety import SafetyLimits
    from .ocp import build_ocp, solve_ocp

    t0 = time.perf_counter()
    problem = _resolve_problem(technique_or_problem)
    if safety_limits is not None and not isinstance(safety_limits, SafetyLimits):
        raise InvalidInput(
            "safety_limits", type(safety_limits).__name__,
            "a SafetyLimits (e.g. SafetyLimits.from_scene(scene).tightened(40.0)) or None",
        )  # fmt: skip
    if robot is None:
        from .robot import load_robot

        robot = load_robot()
    if scene is None:
        from .body import default_scene

        scene = default_scene(robot)
    if safety_limits is None:
        safety_limits = SafetyLimits.from_scene(scene)
    accept = problem.accept_nearest if accept_nearest is None else bool(accept_nearest)
    ocp = build_ocp(problem, robot, scene, profile, knots=knots, solver=solver)
    sol = solve_ocp(ocp, warm_start=warm_start)
    requested = {"frequency": 1.0 / ocp.period, "amplitude": ocp.template.amplitude}
    meta: dict[str, Any] = {
        "technique": problem.technique,
        "problem": problem.name,
        "problem_file": problem.source,
        "tool": problem.tool,
        "target": problem.target,
        "region": ocp.template.region.name,
        "robot": robot.name,
        "knots": ocp.knots,
        "requested": requested,
        "accepted_nearest": False,
        "technique_frequency": problem.timing.frequency,
        "cycles": problem.timing.cycles,
    }
    if not sol.template_met:
        sol = _continuation(ocp, sol)
        meta["continuation"] = sol.template_met
    if not sol.template_met:
        if not sol.success and sol.sigma <= 1.0:
            raise SolverFailure(ocp.solver, sol.status, "try more knots or max_iter")
        achievable, found = find_achievable(ocp, sol, rtol=search_rtol)
        meta["achievable"] = achievable.as_dict()
        meta["feasibility_search"] = {"solves": achievable.solves,
                                      "time": achievable.search_time}  # fmt: skip
        if not accept:
            raise InfeasibleTechnique(problem.technique, requested, achievable.as_dict())
        choice = _nearest(requested, achievable, found)
        if choice is None:
            raise InfeasibleTechnique(problem.technique, requested, achievable.as_dict())
        mode, period, amplitude, seed = choice
        ocp.set_template(period, amplitude)
        sol = solve_ocp(ocp, warm_start=seed)
        if not sol.template_met:
            raise SolverFailure(ocp.solver, sol.status, "the nearest feasible motion did not "
                                "re-solve; try solver='ipopt'")  # fmt: skip
        meta["accepted_nearest"] = True
        meta["nearest_kept"] = "amplitude" if mode == "frequency" else "frequency"
    meta["used"] = {"frequency": 1.0 / ocp.period, "amplitude": ocp.template.amplitude}
    result = _make_plan(ocp, sol, meta, time.perf_counter() - t0)
    result.meta["safety"] = _check_safety(result, safety_limits, scene, robot)
    result.meta["time_optimal_period"] = _time_optimal_period(result.q, robot.limits)
    return result


def _time_optimal_period(q: np.ndarray, limits: Any) -> float | None:
    """TOPPRA's rest-to-rest time-optimal duration [s] of the cycle's geometric path (holds
    removed: they are timing, not geometry), i.e. how fast the arm could trace this motion
    at all; ``None`` if TOPPRA cannot parameterize it."""
    from .errors import MassageOptError
    from .timing import min_duration

    try:
        return float(min_duration(q, limits))
    except MassageOptError as exc:
        logger.info("no time-optimal bound for this path: %s", exc)
        return None


def _check_safety(result: Plan, limits: Any, scene: Any, robot: Any) -> dict[str, Any]:
    """Check the plan against the safety limits (raises on a violation, logged)."""
    from dataclasses import asdict

    from .control.safety import check_plan
    from .errors import SafetyViolation

    try:
        check = check_plan(result, limits, scene, robot)
    except SafetyViolation as exc:
        logger.warning("plan rejected by the safety check: %s", exc)
        raise
    out = asdict(check)
    out["patient_limits"] = {
        name: r.patient_force for name, r in limits.regions.items() if r.patient_force
    }
    # an untouched margin is inf (nothing near the body / no contact): JSON has no inf
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in out.items()}  # fmt: skip


def _continuation(ocp: Any, failed: Any) -> Any:
    """Re-solve at the requested cycle by continuation from slower ones (2, 1.5, 1.25,
    1.1 times the period), each warm-started from the last that met the template.

    A cold start near the feasibility limit can stop in a local optimum that misses the
    template (the beat at 1.2 Hz from the IK guess) although the cycle is feasible; coming
    from a slower feasible cycle finds it. Returns the solution at the requested period.
    """
    from .ocp import solve_ocp

    period, amplitude = ocp.period, ocp.template.amplitude
    last = None
    try:
        for factor in (2.0, 1.5, 1.25, 1.1):
            ocp.set_template(period * factor, amplitude)
            sol = solve_ocp(ocp, warm_start=last, check=False)
            if sol.template_met:
                last = sol
    finally:
        ocp.set_template(period, amplitude)
    if last is None:
        return failed
    sol = solve_ocp(ocp, warm_start=last)
    logger.info("continuation: sigma %.3f -> %.3f", failed.sigma, sol.sigma)
    return sol if sol.sigma < failed.sigma else failed


def _nearest(requested: dict, achievable: Achievable, found: dict) -> tuple | None:
    """The feasible alternative with the smaller relative change: slower at the requested
    amplitude ("frequency") or smaller at the requested rate ("amplitude")."""
    options = []
    if found.get("frequency"):
        period, sol = found["frequency"]
        change = 1.0 - achievable.max_frequency_at_amplitude / requested["frequency"]
        options.append((change, "frequency", period, requested["amplitude"], sol))
    if found.get("amplitude") and requested["amplitude"] > 0:
        amp, sol = found["amplitude"]
        if amp > 0:
            change = 1.0 - amp / requested["amplitude"]
            options.append((change, "amplitude", 1.0 / requested["frequency"], amp, sol))
    if not options:
        return None
    _, mode, period, amplitude, sol = min(options, key=lambda o: o[0])
    return mode, period, amplitude, sol


def _make_plan(ocp: Any, sol: Any, meta: dict, total_time: float) -> Plan:
    from .kinematics import frame_pose

    sample = ocp.template.sample(sol.t)
    base = ocp.scene.robot_base
    poses = [base * frame_pose(ocp.robot, qi, ocp.problem.tool) for qi in sol.q]
    meta = dict(meta)
    meta["sigma"] = sol.sigma
    meta["tolerance"] = {
        "position": ocp.problem.constraints.position_tolerance,
        "orientation": math.radians(ocp.problem.constraints.orientation_tolerance),
    }
    return Plan(
        technique=ocp.problem.technique,
        t=sol.t,
        q=sol.q,
        dq=sol.dq,
        ddq=sol.ddq,
        jerk=sol.jerk,
        period=sol.period,
        amplitude=sol.amplitude,
        template_position=sample.position,
        template_z_axis=sample.z_axis,
        tool_position=np.array([m.translation for m in poses]),
        tool_rotation=np.array([m.rotation for m in poses]),
        contact=sample.contact,
        f_d=sample.f_d,
        force=ocp.template.force,
        joint_names=tuple(ocp.robot.joint_names),
        status=sol.status,
        success=sol.success,
        solver=sol.solver,
        iterations=sol.iterations,
        solve_time=sol.solve_time,
        build_time=ocp.build_time,
        total_time=total_time,
        cost=sol.cost,
        max_violation=sol.max_violation,
        violations=dict(sol.violations),
        template_error=dict(sol.template_error),
        min_manipulability=sol.min_manipulability,
        meta=meta,
        solution=sol,
    )


__all__ = ["PLAN_FORMAT", "Achievable", "Plan", "find_achievable", "load_plan", "plan"]
