"""Build the joint-space OCP of one technique cycle with CasADi ``Opti``.

Decision variables, declared stage by stage (state, control, state, ...) so that fatrop's
structure detection works: at each knot k = 0..N the state
``x_k = [q, dq, ddq, q_0, dq_0, ddq_0, sigma]`` and, for k < N, the control ``u_k`` (joint
jerk, constant over the interval, so the joint path is piecewise cubic and the dynamics
are exact). ``[q_0, dq_0, ddq_0]`` is a copy of the first state carried along the horizon
and ``sigma`` the template slack: both make the periodicity ``x_N = x_0`` and the
cycle-wide slack stage-local, which is what fatrop can solve.

The template (knot positions, tool axes, clearance bounds) and the knot interval are Opti
parameters, so one built OCP serves every period and amplitude of the feasibility search
and warm starts carry over (build once, change parameters: docs/measurements.md#casadi-and-fatrop).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from massage_opt.errors import InvalidInput, UnknownName, UnreachablePose
from massage_opt.model.body import Scene
from massage_opt.model.collision import MIN_DISTANCE
from massage_opt.model.kinematics import frame_id, frame_pose, solve_ik
from massage_opt.model.spheres import COVER_SLACK, SphereCover
from massage_opt.model.twin import CasadiKinematics
from massage_opt.ocp.constraints import (
    Constraint,
    FlangeClearance,
    JointAccelerationLimits,
    JointJerkLimits,
    JointPositionLimits,
    JointVelocityLimits,
    LinkClearance,
    Stage,
    SurfaceClearance,
    TemplateOrientation,
    TemplatePosition,
    ToolCone,
    ToolSpeedNearBody,
)
from massage_opt.ocp.costs import (
    Cost,
    JerkSmoothness,
    PostureCentering,
    TemplateSlack,
    TemplateTracking,
    ToolYaw,
)
from massage_opt.ocp.solvers import configure_solver
from massage_opt.ocp.template import Template
from massage_opt.problem import Problem
from massage_opt.techniques import fitted_profile

logger = logging.getLogger(__name__)

OBJECTIVES = ("fit", "max_amplitude", "min_period")

#: The OCP plans inside the joint velocity, acceleration and jerk limits by this fraction
#: [-]: IPOPT meets bounds only to ~1e-8 relative, and the retimer, which enforces the
#: limits exactly, must be able to follow the plan's own timing (Ruckig rejects a
#: reference at or over its limits and would stretch the cycle).
RATE_MARGIN = 1e-3

#: Upper bound of the template slack in a fit that may miss the template [-].
SIGMA_FREE = 1e3

#: Range of the minimum-period OCP's period, in requested periods [-].
PERIOD_RANGE = (0.05, 50.0)

#: Spheres closer than this to the table or the skin on the starting path [m], beyond the
#: least distance, get a clearance constraint.
CLEARANCE_NEAR = 0.10

#: Weight of the fitting terms in the feasibility OCPs [-]: small enough to leave the
#: optimum (period or stroke) unbiased, large enough to make the solution unique.
FEASIBILITY_REGULARIZATION = 1e-4


@dataclass
class OCP:
    """A built technique OCP, ready to solve (and re-solve with new parameters).

    Attributes:
        problem, robot, scene: What it was built from.
        template: The current template (set with :meth:`set_template`).
        knots: N, number of intervals over one cycle.
        opti: The CasADi Opti problem.
        X, U: State (N+1) and control (N) variables.
        constraints, costs: The terms, in the order they were added.
        q_centre: Centre posture [rad] (IK at the target).
        build_time: Wall-clock time to build [s].
        solver: ``"ipopt"`` or ``"fatrop"``.
        objective: ``"fit"`` (the technique cycle), ``"min_period"`` or
            ``"max_amplitude"`` (the feasibility OCPs: see :func:`build_ocp`).
        free: The feasibility OCP's extra decision variables (``"h"`` or
            ``"amplitude"``), empty for ``"fit"``.
    """

    problem: Problem
    robot: Any
    scene: Scene
    template: Template
    knots: int
    opti: ca.Opti
    X: list
    U: list
    params: dict[str, Any]
    constraints: list[Constraint]
    costs: list[Cost]
    q_centre: np.ndarray
    build_time: float
    solver: str
    cost_expr: Any = None
    objective: str = "fit"
    free: dict[str, Any] = field(default_factory=dict)
    template_held: bool = False
    _solver_set: str = field(default="", repr=False)
    #: X_0, U_0, X_1, ..., X_N as one vector: set and read in one call each (an Opti call
    #: per variable costs about 0.5 ms, 0.2 s a solve at 200 knots)
    decision: Any = field(default=None, repr=False)
    _at_knots: tuple[Any, Any] = field(default=(None, None), repr=False)

    def __post_init__(self) -> None:
        if self.decision is None:
            parts = [v for x, u in zip(self.X, [*self.U, None], strict=True)
                     for v in (x, u) if v is not None]  # fmt: skip
            self.decision = ca.vertcat(*parts)

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return self.robot.nq

    @property
    def period(self) -> float:
        """Cycle period [s] of the current template."""
        return self.template.period

    def knot_times(self) -> np.ndarray:
        """Knot times t_0..t_N [s] (t_N = period)."""
        return np.linspace(0.0, self.period, self.knots + 1)

    def template_at_knots(self) -> Any:
        """The current template sampled at t_0..t_{N-1}, computed once per template (a
        replan reads it three times: the parameters, and the last and the new plan's start)."""
        if self._at_knots[0] is not self.template:
            self._at_knots = (self.template, self.template.sample(self.knot_times()[:-1]))
        return self._at_knots[1]

    def set_template(self, period: float | None = None, amplitude: float | None = None) -> None:
        """Change the cycle period [s] and/or amplitude [m] (the OCP's parameters)."""
        tpl = self.template
        self.template = Template(
            self.problem,
            self.scene,
            tpl.profile,
            period if period is not None else tpl.period,
            amplitude if amplitude is not None else tpl.amplitude,
            tpl.knots,
        )
        self._write_parameters()

    def _write_parameters(self) -> None:
        sample = self.template_at_knots()
        values = {
            # the fit penalizes the template slack; a feasibility OCP, or a fit whose
            # request is known to be feasible, holds it (sigma <= 1)
            "sigma_max": 1.0 if self.objective != "fit" or self.template_held else SIGMA_FREE,
            "h": self.period / self.knots,
            "p_ref": sample.position.T,
            "z_ref": sample.z_axis.T,
            # the maximum-stroke OCP's contact phase moves with the stroke; its template
            # box (sigma <= 1) keeps the tool off the skin outside it, so only the depth
            # limit is a bound of its own
            "clearance": -sample.depth_limit if self.objective == "max_amplitude"
            else SurfaceClearance.bounds(sample),
        }  # fmt: skip
        for con in self.constraints:
            if isinstance(con, ToolSpeedNearBody):
                values["speed"] = con.bounds(sample, self.problem.constraints.position_tolerance)
        for name, value in values.items():
            if name in self.params:
                self.opti.set_value(self.params[name], value)

    def retarget(self, problem: Problem) -> None:
        """Take ``problem``'s request into the parameters: its period, stroke, force level
        and target (the template is rebuilt, in NumPy; nothing of the solver is). Its
        structure must be this OCP's (technique, tool, profile); what the build chose from
        the first request stays: the posture the cost centres on and the links the
        clearance constraint watches, both from the first template's path (the plan is
        checked on every sample after the solve).

        Raises:
            InvalidInput: ``problem`` is another technique or tool.
        """
        if problem.technique != self.problem.technique or problem.tool != self.problem.tool:
            raise InvalidInput(
                "problem", f"{problem.technique} with {problem.tool}",
                f"a {self.problem.technique} with the {self.problem.tool} (this OCP's); "
                "build another OCP for another technique or tool",
            )  # fmt: skip
        if self.objective != "fit":
            raise InvalidInput("objective", self.objective, "a fit OCP ('fit') to retarget")
        self.problem = problem
        self.template = Template(problem, self.scene, self.template.profile, None, None,
                                 self.knots)  # fmt: skip
        self._write_parameters()

    def hold_template(self, held: bool = True) -> None:
        """Hold the template hard (sigma <= 1) in the fit, for a request known to be
        feasible (the penalized slack could otherwise trade a little template for cost)."""
        self.template_held = bool(held)
        self._write_parameters()

    def adopt(self, period: float, amplitude: float) -> None:
        """Take a solved feasibility OCP's period [s] and amplitude [m] as the template
        (without touching the solver's parameters)."""
        tpl = self.template
        self.template = Template(self.problem, self.scene, tpl.profile, period, amplitude,
                                 tpl.knots)  # fmt: skip

    def set_solver(self, solver: str, *, warm: bool = False) -> None:
        """Choose ``"ipopt"`` or ``"fatrop"`` (options from the problem's solver settings;
        ``warm``: tuned for solves from the last solution, :mod:`massage_opt.ocp.solvers`)."""
        configure_solver(self, solver, warm=warm)


class _StageBatch:
    """Collects one stage's path constraints for a single ``Opti.subject_to`` (one call per
    constraint grows with the problem: at 200 knots 2800 calls took 2 s, about half
    of the build); the order, and so the NLP, is the same."""

    def __init__(self, opti: ca.Opti) -> None:
        self.bounded = opti.bounded
        self.items: list[Any] = []

    def subject_to(self, constraint: Any) -> None:
        self.items.append(constraint)


def _link_clearance(robot: Any, scene: Scene, path: np.ndarray,
                    minimum: float) -> LinkClearance:  # fmt: skip
    """The :class:`LinkClearance` of the spheres that come within :data:`CLEARANCE_NEAR` of
    the table top (over its footprint) or of the skin (the arm's links) along ``path``."""
    cover = SphereCover(robot, scene.robot_base, slack=COVER_SLACK)
    r = cover.radii
    hand = np.array([s.hand for s in cover.spheres])
    (cx, cy), (hx, hy) = scene.table_center, scene.table_half_extents
    table = np.zeros(len(r), dtype=bool)
    body = np.zeros(len(r), dtype=bool)
    for q in path:
        c = cover.centers(q)
        over = (np.abs(c[:, 0] - cx) <= hx + r) & (np.abs(c[:, 1] - cy) <= hy + r)
        table |= over & (c[:, 2] - r - scene.table_height < minimum + CLEARANCE_NEAR)
        gap = c[:, 2] - scene.surface_height(c[:, 0], c[:, 1]) - r
        body |= ~hand & (gap < minimum + CLEARANCE_NEAR)
    return LinkClearance(scene, cover, np.flatnonzero(table), np.flatnonzero(body), minimum)


def world_kinematics(robot: Any, scene: Scene, frame: str) -> ca.Function:
    """CasADi function q -> (p [m], R) of ``frame`` in the world (robot base pose applied),
    from the CasADi twin of the Pinocchio model."""
    twin = CasadiKinematics(robot)
    q = ca.SX.sym("q", robot.nq)
    p, R = twin.frame_pose(q, frame)
    base = scene.robot_base
    Rb, tb = ca.DM(base.rotation), ca.DM(base.translation)
    return ca.Function(f"world_{frame}", [q], [Rb @ p + tb, Rb @ R], ["q"], ["p", "R"])


def tool_rotation(z_axis: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Rotation whose z column is ``z_axis`` and x column is ``x_hint`` made orthogonal."""
    z = z_axis / np.linalg.norm(z_axis)
    x = x_hint - z * (z @ x_hint)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _x_hint(robot: Any, scene: Scene, frame: str) -> np.ndarray:
    """World direction of the tool x axis at ``robot.q_home`` (the preferred tool yaw)."""
    return (scene.robot_base * frame_pose(robot, robot.q_home, frame)).rotation[:, 0]


def initial_guess(
    robot: Any,
    scene: Scene,
    frame: str,
    template: Template,
    times: np.ndarray,
    yaw: float = 0.0,
) -> np.ndarray:
    """Joint path (K, n) [rad] following the template by chained IK (seeds the OCP).

    The tool x axis keeps the direction it has at ``robot.q_home`` (projected), turned by
    ``yaw`` [rad] about the tool axis, so the wrist does not turn during the cycle. Knots
    the IK cannot reach keep the previous configuration; the OCP then decides.
    """
    base_inv = scene.robot_base.inverse()
    x_hint = _x_hint(robot, scene, frame)
    sample = template.sample(times)
    q_prev = robot.q_home.copy()
    out = np.empty((len(times), robot.nq))
    turn = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
    for k in range(len(times)):
        pose = pin.SE3(tool_rotation(sample.z_axis[k], x_hint) @ turn, sample.position[k])
        try:
            res = solve_ik(
                robot, base_inv * pose, frame, q0=q_prev, restarts=0 if k else 6,
                position_tolerance=1e-5, rotation_tolerance=1e-4,
            )  # fmt: skip
            q_prev = res.q
        except UnreachablePose:
            logger.debug("initial guess: knot %d out of reach, keeping the previous q", k)
        out[k] = q_prev
    return out


def build_ocp(
    problem: Problem,
    robot: Any,
    scene: Scene,
    profile: Any = None,
    *,
    knots: int | None = None,
    solver: str | None = None,
    period: float | None = None,
    amplitude: float | None = None,
    objective: str = "fit",
    tool_speed: float | None = None,
    near_distance: float = 0.05,
    opti: ca.Opti | None = None,
    link_clearance: float | None = MIN_DISTANCE,
) -> OCP:
    """Build the OCP of one cycle of ``problem`` for ``robot`` in ``scene``.

    ``objective="fit"`` is the technique cycle: the template at the given period and
    amplitude, met within its tolerance as far as the limits allow (the template slack
    sigma is penalized). The two feasibility OCPs are the same periodic problem with the
    same constraints, the template hard (sigma <= 1) and one more decision variable:
    ``"min_period"`` frees the knot interval and minimizes the period at the given
    amplitude; ``"max_amplitude"`` frees the stroke and maximizes it at the given period
    (beat and push; the template's positions and axes become expressions of the stroke).
    The template is a function of the cycle phase, so a motion feasible at a period is
    feasible, time-scaled, at every longer one: the minimum period is the feasibility
    boundary.

    Args:
        problem: The technique problem (:func:`massage_opt.problem.load_problem`).
        robot: :class:`massage_opt.model.robot.Robot`.
        scene: :class:`massage_opt.model.body.Scene`.
        profile: Desired force profile (default ``techniques.fitted_profile(technique)``).
        knots: N (default ``problem.solver.knots``).
        solver: ``"ipopt"`` or ``"fatrop"`` (default ``problem.solver.solver``).
        period: Cycle period [s] (default from the problem).
        amplitude: Stroke [m] (default from the problem).
        objective: ``"fit"``, ``"min_period"`` or ``"max_amplitude"``.
        tool_speed: Largest tool speed [m/s] within ``near_distance`` [m] of the skin
            (:class:`~massage_opt.ocp.constraints.ToolSpeedNearBody`; the pipeline passes
            the region's ISO/TS 15066 transient-contact speed), None for no such bound.
        opti: Declare the OCP in this Opti, shared with another arm's
            (:mod:`massage_opt.ocp.pair`): the objective is then the caller's to set (from
            ``OCP.cost_expr``), and so is the solver.
        link_clearance: Least distance [m] of the arm's links to the table and (not the
            hand) to the skin, on the spheres that come within :data:`CLEARANCE_NEAR` of
            them on the starting path (:class:`~massage_opt.ocp.constraints.LinkClearance`),
            in the fit; None: no such constraint.

    Raises:
        UnknownName: An unknown objective.
        InvalidInput: ``"max_amplitude"`` for a technique without a stroke.
    """
    if objective not in OBJECTIVES:
        raise UnknownName("objective", objective, OBJECTIVES)
    t0 = time.perf_counter()
    frame_id(robot, problem.tool)  # UnknownFrame early, with the known frames
    if profile is None:
        profile = fitted_profile(problem.technique, problem.force.profile or None)
    N = int(knots if knots is not None else problem.solver.knots)
    template = Template(problem, scene, profile, period, amplitude, N)
    n = robot.nq
    lim = robot.limits
    c = problem.constraints
    fk_tool = world_kinematics(robot, scene, problem.tool)
    fk_flange = world_kinematics(robot, scene, robot.flange_frame)

    # centre posture: IK at the template's first knot (a reachable, comfortable posture)
    guess = initial_guess(robot, scene, problem.tool, template,
                          np.linspace(0.0, template.period, 9)[:-1])  # fmt: skip
    q_centre = guess[0]

    inside = 1.0 - RATE_MARGIN
    constraints: list[Constraint] = [
        # first: a constraint on u_k opens a stage
        JointJerkLimits(lim.jerk * c.jerk_scale * inside),
        JointPositionLimits(lim.lower, lim.upper),
        JointVelocityLimits(lim.velocity * c.velocity_scale * inside),
        JointAccelerationLimits(lim.acceleration * c.acceleration_scale * inside),
        ToolCone(scene, math.radians(c.cone)),
        SurfaceClearance(scene),
        FlangeClearance(scene, c.flange_clearance),
        TemplatePosition(c.position_tolerance),
        TemplateOrientation(math.radians(c.orientation_tolerance)),
    ]
    if link_clearance is not None and objective == "fit":
        # the fit only: the feasibility OCPs bound what the arm's limits allow (inactive
        # clearances would still move IPOPT to other local optima of the stroke), and the
        # plan and its trajectory keep the clearance, checked at every sample
        constraints.append(_link_clearance(robot, scene, guess, float(link_clearance)))
    if tool_speed is not None:
        q_sym, dq_sym = ca.SX.sym("q", n), ca.SX.sym("dq", n)
        p_sym = fk_tool(q_sym)[0]
        velocity = ca.Function("tool_velocity", [q_sym, dq_sym],
                               [ca.jacobian(p_sym, q_sym) @ dq_sym])  # fmt: skip
        constraints.append(ToolSpeedNearBody(scene, velocity, float(tool_speed),
                                             float(near_distance)))  # fmt: skip
    w = problem.weights
    costs: list[Cost] = [
        TemplateSlack(w.template),
        TemplateTracking(w.tracking, N),
        JerkSmoothness(w.smoothness, N),
        PostureCentering(w.singularity, N, q_centre),
        ToolYaw(w.yaw, N, _x_hint(robot, scene, problem.tool)),
    ]

    shared = opti is not None
    opti = ca.Opti() if opti is None else opti
    nx = 6 * n + 1
    X, U = [], []
    for k in range(N + 1):
        X.append(opti.variable(nx))
        if k < N:
            U.append(opti.variable(n))
    params: dict[str, Any] = {"clearance": opti.parameter(N), "sigma_max": opti.parameter()}
    if tool_speed is not None:
        params["speed"] = opti.parameter(N)
    free: dict[str, Any] = {}
    if objective == "min_period":
        free["h"] = opti.variable()
        T_req = template.period
        opti.subject_to(opti.bounded(PERIOD_RANGE[0] * T_req / N, free["h"],
                                     PERIOD_RANGE[1] * T_req / N))  # fmt: skip
        h = free["h"]
    else:
        h = params["h"] = opti.parameter()
    if objective == "max_amplitude":
        free["amplitude"] = opti.variable()
        symbolic = template.reference_at_amplitude(
            np.linspace(0.0, template.period, N + 1)[:-1], free["amplitude"]
        )
        if symbolic is None:
            raise InvalidInput("objective", objective,
                               "'min_period' (this technique has no stroke to maximize)")
        opti.subject_to(opti.bounded(0.0, free["amplitude"], template.amplitude))
        p_ref, z_ref = symbolic
    else:
        p_ref = params["p_ref"] = opti.parameter(3, N)
        z_ref = params["z_ref"] = opti.parameter(3, N)
    cost = 0.0
    for k in range(N + 1):
        x = X[k]
        q, dq, ddq = x[0:n], x[n : 2 * n], x[2 * n : 3 * n]
        start, sigma = x[3 * n : 6 * n], x[6 * n]
        if k < N:
            u = U[k]
            p, R = fk_tool(q)
            pf, _ = fk_flange(q)
            stage = Stage(
                k, q, dq, ddq, u, sigma, p, R, pf,
                p_ref[:, k], z_ref[:, k], params["clearance"][k], h,
                params["speed"][k] if "speed" in params else None,
            )  # fmt: skip
            # exact integration of a constant jerk over one interval; fatrop's structure
            # detection wants each stage to open with its gap-closing (dynamics) constraint
            nxt = ca.vertcat(
                q + h * dq + h**2 / 2 * ddq + h**3 / 6 * u,
                dq + h * ddq + h**2 / 2 * u,
                ddq + h * u,
                start,
                sigma,
            )
            opti.subject_to(X[k + 1] == nxt)
            batch = _StageBatch(opti)
            for con in constraints:
                con.add(batch, stage)
            opti.subject_to(batch.items)
            if k == 0:
                opti.subject_to(x[0 : 3 * n] - start == 0)
                opti.subject_to(opti.bounded(0.0, sigma, params["sigma_max"]))
            for term in costs:
                cost = cost + term.stage(stage)
        else:
            opti.subject_to(x[0 : 3 * n] - start == 0)  # periodic: the cycle chains
    if objective == "min_period":
        # the period in seconds; the fitting terms only break ties (their scale is ~1)
        cost = N * h + FEASIBILITY_REGULARIZATION * cost
    elif objective == "max_amplitude":
        cost = -free["amplitude"] / template.amplitude + FEASIBILITY_REGULARIZATION * cost
    ocp = OCP(
        problem, robot, scene, template, N, opti, X, U, params, constraints, costs,
        q_centre, 0.0, solver or problem.solver.solver, cost, objective, free,
    )  # fmt: skip
    ocp._write_parameters()
    if not shared:
        opti.minimize(cost)
        ocp.set_solver(ocp.solver)
    ocp.build_time = time.perf_counter() - t0
    logger.info("built %s OCP, N=%d, in %.3f s", problem.technique, N, ocp.build_time)
    return ocp


__all__ = [
    "OBJECTIVES", "OCP", "RATE_MARGIN", "build_ocp", "initial_guess", "tool_rotation",
    "world_kinematics",
]  # fmt: skip
