"""Plan one technique cycle: problem -> OCP -> solution -> :class:`Plan`, and say what the
arm can do when the expert's timing is too fast.

When the OCP cannot meet the template within the arm's limits (the beat at the expert's
16.5 cm and 2.79 Hz needs about 25 m/s^2 at the tool), :func:`plan` solves the two
feasibility OCPs of :func:`find_achievable` (the fastest cycle at the requested amplitude
and the largest amplitude at the requested rate, each one optimization, cold from several
starts) and raises :class:`~massage_opt.errors.InfeasibleTechnique` with both; with
``accept_nearest`` it plans the nearer of the two instead (the smaller relative change)
and records it. A solver failure is never read as infeasibility.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from massage_opt._io import jsonable, write_text_atomic
from massage_opt.errors import InfeasibleTechnique, InvalidInput, SolverFailure
from massage_opt.model.body import default_scene
from massage_opt.model.kinematics import frame_placements
from massage_opt.model.robot import load_robot
from massage_opt.ocp import OCP, OCPSolution, build_ocp, solve_ocp
from massage_opt.ocp.template import CycleForce, TemplateSample
from massage_opt.planner.cache import PlanCache, cached, resolve_cache
from massage_opt.planner.feasibility import NEAREST_MARGIN, Achievable, find_achievable
from massage_opt.problem import Problem, load_problem
from massage_opt.units import SERVO_PERIOD

logger = logging.getLogger(__name__)

PLAN_FORMAT = "massage_opt.plan"
PLAN_VERSION = 2


@dataclass(frozen=True)
class Request:
    """A cycle's rate and stroke (0 where not planned).

    Attributes:
        frequency: Cycle frequency [Hz].
        amplitude: Template amplitude [m] (beat: vertical stroke; push: half stroke; 0 for
            techniques without one).
    """

    frequency: float = 0.0
    amplitude: float = 0.0


@dataclass(frozen=True)
class PlanInfo:
    """What a plan is, for the stages after it (``Plan.meta`` holds diagnostics only).

    Attributes:
        technique: Technique name.
        problem: Problem name.
        tool: Tool frame the plan moves, e.g. ``"palm"``.
        target: Target name in the scene.
        region: Body region of the target.
        robot: Robot name.
        knots: N, intervals over the cycle.
        requested: The problem's request.
        used: What was planned (the request, or the nearest feasible motion).
        accepted_nearest: Whether ``used`` is the nearest feasible motion.
        technique_frequency: The technique's characteristic frequency [Hz] (vibrate: the
            hand's vibration module).
        cycles: Cycles of a session in the problem.
    """

    technique: str
    tool: str
    region: str
    problem: str = ""
    target: str = ""
    robot: str = ""
    knots: int = 0
    requested: Request = Request(0.0, 0.0)
    used: Request = Request(0.0, 0.0)
    accepted_nearest: bool = False
    technique_frequency: float = 0.0
    cycles: int = 1

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlanInfo:
        """The inverse of :meth:`as_dict` (:class:`InvalidInput` if malformed)."""
        try:
            return cls(**{**data, "requested": Request(**data.get("requested", {})),
                          "used": Request(**data.get("used", {}))})  # fmt: skip
        except TypeError as exc:
            raise InvalidInput("info", data, f"technique, tool, region... ({exc})") from None


@dataclass
class Plan:
    """A planned technique cycle (periodic: it chains into a session): the solved OCP, the
    template it fits and what it is.

    Attributes:
        info: The typed facts the next stages use (technique, tool, region, timing).
        solution: The OCP's solution with its diagnostics (knots, states, jerk, solver
            status, independent violations); the plan's arrays are views of it.
        template: The template at the knots: positions, tool axes, contact, f_d.
        tool_position: Tool positions the plan reaches (Pinocchio), world (N+1, 3) [m].
        tool_rotation: Tool rotations (N+1, 3, 3).
        force: The desired force over the cycle (callable ``f_d(t)`` [N], ``.period``);
            None after :func:`~massage_opt.planner.files.load_plan` if it cannot be rebuilt.
        joint_names: Arm joint names.
        build_time: OCP build [s].
        total_time: Everything, a feasibility search included [s].
        meta: Diagnostics: the feasibility OCPs' figures, the template slack and
            tolerances, the problem file; and ``control``, the problem's controller
            settings (``{"correction": ...}``), which the session carries to the controller.
    """

    info: PlanInfo
    solution: OCPSolution
    template: TemplateSample
    tool_position: np.ndarray
    tool_rotation: np.ndarray
    force: CycleForce | None
    joint_names: tuple[str, ...]
    build_time: float
    total_time: float
    meta: dict[str, Any] = field(default_factory=dict)

    # views of the solution and the template
    technique = property(lambda self: self.info.technique, doc="Technique name.")
    tool_frame = property(lambda self: self.info.tool, doc="Tool frame the plan moves.")
    t = property(lambda self: self.solution.t, doc="Knot times (N+1,) [s], 0 to period.")
    q = property(lambda self: self.solution.q, doc="Joint positions (N+1, n) [rad].")
    dq = property(lambda self: self.solution.dq, doc="Joint velocities (N+1, n) [rad/s].")
    ddq = property(lambda self: self.solution.ddq, doc="Joint accelerations [rad/s^2].")
    jerk = property(lambda self: self.solution.jerk, doc="Jerk per interval [rad/s^3].")
    period = property(lambda self: self.solution.period, doc="Cycle period [s].")
    amplitude = property(lambda self: self.solution.amplitude, doc="Amplitude used [m].")
    status = property(lambda self: self.solution.status, doc="Solver status.")
    success = property(lambda self: self.solution.success, doc="Solver converged.")
    solver = property(lambda self: self.solution.solver, doc="Solver name.")
    iterations = property(lambda self: self.solution.iterations, doc="Solver iterations.")
    solve_time = property(lambda self: self.solution.solve_time, doc="Final solve [s].")
    cost = property(lambda self: self.solution.cost, doc="Optimal cost [-].")
    max_violation = property(
        lambda self: self.solution.max_violation,
        doc="Largest independent (Pinocchio) violation, in each constraint's unit.",
    )
    violations = property(lambda self: self.solution.violations, doc="Per constraint.")
    template_error = property(
        lambda self: self.solution.template_error,
        doc="Largest template deviation: position [m], orientation [rad].",
    )
    min_manipulability = property(
        lambda self: self.solution.min_manipulability, doc="Smallest manipulability [-]."
    )
    template_position = property(lambda self: self.template.position, doc="[m], world.")
    template_z_axis = property(lambda self: self.template.z_axis, doc="Template tool axes.")
    contact = property(lambda self: self.template.contact, doc="Contact phase per knot.")
    f_d = property(lambda self: self.template.f_d, doc="Desired force at the knots [N].")

    @property
    def frequency(self) -> float:
        """Cycle frequency [Hz]."""
        return 1.0 / self.period

    def f_d_at(self, t: Any) -> np.ndarray:
        """Desired force [N] at cycle times ``t`` [s]: the profile itself between two
        knots in contact, the knots' ``f_d`` interpolated where the contact begins or ends
        (the template decides contact at the knots)."""
        t = np.asarray(t, dtype=float)
        knots = np.asarray(self.t, dtype=float)
        f = np.interp(t, knots, self.f_d)
        if self.force is None:
            return f
        contact = np.asarray(self.contact, dtype=float)
        inside = np.interp(t, knots, contact) >= 1.0 - 1e-12
        return np.where(inside, self.force(t), f)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict (arrays as nested lists)."""
        sol = self.solution
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "info": self.info.as_dict(),
            "solution": {
                **{name: getattr(sol, name) for name in _SOLUTION_SCALARS},
                **{name: np.asarray(getattr(sol, name)).tolist() for name in _SOLUTION_ARRAYS},
                "violations": dict(sol.violations),
                "template_error": dict(sol.template_error),
            },
            "template": {name: np.asarray(getattr(self.template, name)).tolist()
                         for name in _TEMPLATE_ARRAYS},  # fmt: skip
            "tool_position": self.tool_position.tolist(),
            "tool_rotation": self.tool_rotation.tolist(),
            "force": self.force.to_dict() if self.force is not None else None,
            "joint_names": list(self.joint_names),
            "build_time": self.build_time,
            "total_time": self.total_time,
            "meta": self.meta,
        }

    def to_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the plan as JSON atomically (temp file, then ``os.replace``)."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=True))


_SOLUTION_SCALARS = ("status", "success", "solver", "iterations", "solve_time", "cost", "sigma",
                     "period", "amplitude", "max_violation", "min_manipulability")  # fmt: skip
_SOLUTION_ARRAYS = ("t", "q", "dq", "ddq", "jerk")
_TEMPLATE_ARRAYS = ("t", "position", "z_axis", "f_d", "contact", "depth_limit")


def resolve_problem(technique_or_problem: Any) -> Problem:
    """A :class:`Problem` from a technique name, a problem file path or a Problem."""
    if isinstance(technique_or_problem, Problem):
        return technique_or_problem
    if isinstance(technique_or_problem, (str, os.PathLike)):
        # load_problem takes str() of it, as typed for str | Path
        return load_problem(cast("str | Path", technique_or_problem))
    raise InvalidInput(
        "technique_or_problem", technique_or_problem,
        "a technique name, a problem file path or a Problem",
    )  # fmt: skip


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
    tool_speed: float | None = None,
    near_distance: float = 0.05,
    cache: PlanCache | bool | str | os.PathLike[str] | None = None,
) -> Plan:
    """Plan one cycle of a technique: build and solve its OCP; if the template is not met,
    let the feasibility OCPs (:func:`~massage_opt.planner.feasibility.find_achievable`)
    decide whether it is infeasible, and plan the nearest feasible motion on request.

    The plan is checked against the joint limits and the template (independently, with
    Pinocchio). The safety limits and the timing are checked by the stages after it
    (:func:`massage_opt.pipeline.prepare` runs them all).

    Args:
        technique_or_problem: ``"beat"``/``"press"``/``"push"``/``"vibrate"`` (a shipped
            problem), a path to a problem TOML file, or a :class:`Problem`.
        robot: :class:`massage_opt.model.robot.Robot` (default ``load_robot()``, the Zu7).
        scene: :class:`massage_opt.model.body.Scene` (default ``default_scene(robot)``).
        solver: ``"ipopt"`` or ``"fatrop"`` (default: the problem's).
        accept_nearest: If the request is infeasible, plan the nearest feasible motion
            instead of raising (default: the problem's ``accept_nearest``).
        knots: N (default: the problem's).
        profile: Desired force profile (default: the technique's fitted profile).
        warm_start: An :class:`~massage_opt.ocp.OCPSolution` to start from.
        tool_speed: Largest tool speed [m/s] within ``near_distance`` [m] of the skin, a
            constraint of the OCP (the pipeline passes the region's ISO/TS 15066
            transient-contact speed); None: no such bound.
        cache: A :class:`~massage_opt.planner.cache.PlanCache` (or a folder for one, or
            True for the default one) to look the plan up in and store it to, keyed by
            every input above and the library's code; None: plan it.

    Raises:
        InfeasibleTechnique: The requested timing/amplitude is infeasible (with the
            achievable values) and ``accept_nearest`` is off.
        SolverFailure: The solver failed on a feasible-looking request.
        OutputError: ``cache`` is a folder that cannot be written.
    """
    problem = resolve_problem(technique_or_problem)
    if robot is None:
        robot = load_robot()
    if scene is None:
        scene = default_scene(robot)
    accept = problem.accept_nearest if accept_nearest is None else bool(accept_nearest)
    options: dict[str, Any] = {"solver": solver, "knots": knots, "profile": profile,
                               "warm_start": warm_start, "tool_speed": tool_speed,
                               "near_distance": near_distance}  # fmt: skip
    return cached(resolve_cache(cache), "plan", (problem, robot, scene, accept, options),
                  lambda: _plan(problem, robot, scene, accept, **options))  # fmt: skip


def _plan(problem: Problem, robot: Any, scene: Any, accept: bool, *, solver: str | None,
          knots: int | None, profile: Any, warm_start: Any, tool_speed: float | None,
          near_distance: float) -> Plan:  # fmt: skip
    t0 = time.perf_counter()
    speed: dict[str, Any] = {"tool_speed": tool_speed, "near_distance": near_distance}
    ocp = build_ocp(problem, robot, scene, profile, knots=knots, solver=solver, **speed)
    sol = solve_ocp(ocp, warm_start=warm_start)
    requested = {"frequency": 1.0 / ocp.period, "amplitude": ocp.template.amplitude}
    meta = plan_meta(problem)
    accepted = False
    if not sol.template_met:
        # the feasibility OCPs decide; a solve that missed the template proves nothing
        logger.info("%s: the fit missed the template at %.3g Hz; the feasibility OCPs "
                    "decide", problem.technique, 1.0 / ocp.period)  # fmt: skip
        # the stroke OCP only if the request is infeasible: it is for the error and the
        # nearest motion
        achievable, found = find_achievable(problem, robot, scene, profile, knots=ocp.knots,
                                            feasible_at=ocp.period, **speed)  # fmt: skip
        meta["achievable"] = achievable.as_dict()
        meta["feasibility"] = jsonable(asdict(achievable))
        fastest = found["frequency"]
        if fastest.period <= ocp.period:
            # feasible after all: the fastest cycle, slowed to the request, is a feasible start
            ocp.hold_template()
            sol = solve_ocp(ocp, warm_start=fastest)
            if not sol.template_met:
                raise SolverFailure(ocp.solver, sol.status, "the request is feasible (the "
                                    "minimum-period OCP says so) but the fit did not converge "
                                    "from the fastest cycle; try solver='ipopt'")  # fmt: skip
        else:
            error = InfeasibleTechnique(problem.technique, requested, achievable.as_dict(),
                                        knots=achievable.knots, status=achievable.status)
            if not accept:
                raise error
            mode, period, amplitude, seed = _nearest(requested, achievable, found)
            ocp.template_held = True  # feasible by the feasibility OCPs: hold it
            ocp.set_template(period, amplitude)
            sol = solve_ocp(ocp, warm_start=seed)
            if not sol.template_met:
                raise SolverFailure(ocp.solver, sol.status, "the nearest feasible motion did "
                                    "not re-solve; try solver='ipopt'")  # fmt: skip
            accepted = True
            meta["nearest_kept"] = "amplitude" if mode == "frequency" else "frequency"
    info = plan_info(ocp, robot, Request(**requested), accepted)
    return plan_from_solution(ocp, sol, info, meta, time.perf_counter() - t0)


def plan_info(ocp: OCP, robot: Any, requested: Request, accepted: bool) -> PlanInfo:
    """What the plan of the solved ``ocp`` (its problem, period and stroke) is, for
    ``robot``, against the ``requested`` rate and stroke."""
    problem = ocp.problem
    return PlanInfo(
        technique=problem.technique,
        problem=problem.name,
        tool=problem.tool,
        target=problem.target,
        region=ocp.template.region.name,
        robot=robot.name,
        knots=ocp.knots,
        requested=requested,
        used=Request(1.0 / ocp.period, ocp.template.amplitude),
        accepted_nearest=accepted,
        technique_frequency=problem.timing.frequency,
        cycles=problem.timing.cycles,
    )


def plan_meta(problem: Problem) -> dict[str, Any]:
    """What a plan of ``problem`` carries to the session it runs: the problem file, the
    controller's settings and a test scenario's faults."""
    meta: dict[str, Any] = {"problem_file": problem.source,
                            "control": {"correction": problem.control.correction}}
    if problem.faults:
        meta["faults"] = list(problem.faults)
    return meta


def _nearest(requested: dict, achievable: Achievable, found: dict) -> tuple:
    """The feasible alternative with the smaller relative change: slower at the requested
    amplitude ("frequency"; the period rounded up to whole servo periods, so that it
    retimes exactly) or smaller at the requested rate ("amplitude")."""
    fastest = found["frequency"]
    period = fastest.period * (1.0 + NEAREST_MARGIN)
    period = math.ceil(period / SERVO_PERIOD - 1e-9) * SERVO_PERIOD
    options = [(1.0 - 1.0 / (period * requested["frequency"]), "frequency", period,
                requested["amplitude"], fastest)]  # fmt: skip
    biggest = found.get("amplitude")
    if biggest is not None and requested["amplitude"] > 0 and biggest.amplitude > 0:
        amp = biggest.amplitude * (1.0 - NEAREST_MARGIN)
        options.append((1.0 - amp / requested["amplitude"], "amplitude",
                        1.0 / requested["frequency"], amp, biggest))  # fmt: skip
    _, mode, period, amplitude, sol = min(options, key=lambda o: o[0])
    return mode, period, amplitude, sol


def plan_from_solution(ocp: OCP, sol: OCPSolution, info: PlanInfo, meta: dict,
                       total: float) -> Plan:  # fmt: skip
    """The :class:`Plan` of a solved ``ocp`` (tool poses by Pinocchio, the template at the
    knots)."""
    poses = ocp.scene.robot_base.homogeneous @ frame_placements(ocp.robot, sol.q,
                                                                  (ocp.problem.tool,))[:, 0]
    meta = dict(meta)
    meta["sigma"] = sol.sigma
    meta["tolerance"] = {
        "position": ocp.problem.constraints.position_tolerance,
        "orientation": math.radians(ocp.problem.constraints.orientation_tolerance),
    }
    return Plan(
        info=info,
        solution=sol,
        template=ocp.template.sample(sol.t),
        tool_position=poses[:, :3, 3],
        tool_rotation=poses[:, :3, :3],
        force=ocp.template.force,
        joint_names=tuple(ocp.robot.joint_names),
        build_time=ocp.build_time,
        total_time=total,
        meta=meta,
    )


__all__ = ["PLAN_FORMAT", "PLAN_VERSION", "Plan", "PlanInfo", "Request", "plan",
           "plan_from_solution", "plan_info", "plan_meta", "resolve_problem"]  # fmt: skip
