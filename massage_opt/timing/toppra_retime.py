"""Time-optimal retiming of a joint path with TOPPRA, verified on the sampled trajectory.

TOPPRA (reachability-analysis time-optimal path parameterization) finds the fastest
progress ``s(t)`` along a geometric path ``q(s)`` under joint velocity and acceleration
limits, and here optionally a Cartesian tool-speed limit near the body. Its
``TOPPRAsd`` variant finds a parameterization of a requested duration.

TOPPRA enforces the acceleration limit only at its grid points (docs/measurements.md#toppra:
with 100 grid points the sampled trajectory exceeded the limit 2.06x, 1.06x with 500). So
this module

1. discretizes with enough grid points (default 500) and evaluates the solution with the
   constant-path-acceleration model TOPPRA optimizes over, exactly on the geometric path;
2. samples the result at the control period, with the duration rounded up to a whole
   number of periods (a uniform time stretch, which only lowers velocities and
   accelerations);
3. checks the sampled velocities, accelerations, tool speeds (and jerks, when smoothing),
   and if one exceeds its limit, scales that limit down by the excess (times 0.98) and
   solves again (a jerk excess widens the smoothing window instead); after
   ``max_tighten // 2`` such rounds it stretches the time uniformly by the remaining excess
   (velocity x, acceleration sqrt(x), jerk cbrt(x)), which always converges. For a
   time-optimal request it also tries a pure time stretch of the fastest solution (with
   smoothing windows of 0.75 to 3 x max(acceleration / jerk)) and keeps the shortest
   trajectory that passes. The rounds, scales, window and stretch are reported.

TOPPRA does not limit jerk: its accelerations switch between bounds. To limit jerk the path
parameter is smoothed by a moving average in time (:meth:`Parameterization.evaluate`):
the motion stays exactly on the path, starts and ends at rest with zero acceleration, and
lasts the TOPPRA duration plus the window.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import toppra
import toppra.algorithm as talgo
import toppra.constraint as tcon
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from massage_opt._validate import positive
from massage_opt.errors import InfeasibleTechnique, InvalidInput, SolverFailure
from massage_opt.model.limits import JointLimits
from massage_opt.timing.path import JointPath, as_path
from massage_opt.timing.trajectory import validate_period
from massage_opt.units import SERVO_PERIOD

logger = logging.getLogger(__name__)

#: Default number of TOPPRA grid points (docs/measurements.md#toppra: 500 points -> 1.06x
#: acceleration overshoot before the tightening loop, about 9 ms per solve).
DEFAULT_GRID = 500

# Upper bound on the path speed [rad/s of chord length] so that stretches where the path
# does not move (holds) stay finite; far above any joint speed limit.
_MAX_PATH_SPEED = 100.0


@dataclass(frozen=True)
class ToolSpeedLimit:
    """Cartesian speed limit of the tool, e.g. near or on the body.

    Attributes:
        jacobian: ``jacobian(q) -> (3, n)`` linear velocity Jacobian of the tool frame in a
            world-aligned frame [m/rad] (a (6, n) Jacobian with the linear part first is
            accepted too; e.g. ``lambda q: frame_jacobian(robot, q, "palm")``).
        max_speed: Maximum tool speed [m/s].
        active: ``active(q) -> bool``: where the limit applies (e.g. tool within 5 cm of
            the skin); None applies it along the whole path.
    """

    jacobian: Callable[[np.ndarray], np.ndarray]
    max_speed: float
    active: Callable[[np.ndarray], bool] | None = None

    def __post_init__(self) -> None:
        if not callable(self.jacobian):
            raise InvalidInput("jacobian", self.jacobian, "a callable q -> (3, n) Jacobian")
        object.__setattr__(self, "max_speed", positive("max_speed", self.max_speed))
        if self.active is not None and not callable(self.active):
            raise InvalidInput("active", self.active, "a callable q -> bool or None")

    def linear(self, q: np.ndarray) -> np.ndarray:
        """Linear Jacobian (3, n) at ``q`` [m/rad]."""
        jac = np.asarray(self.jacobian(q), dtype=float)
        if jac.ndim != 2 or jac.shape[0] not in (3, 6) or jac.shape[1] != len(q):
            raise InvalidInput("jacobian(q)", f"shape {jac.shape}", f"(3, {len(q)}) or (6, n)")
        return jac[:3]

    def applies(self, q: np.ndarray) -> bool:
        """Whether the limit applies at ``q``."""
        return True if self.active is None else bool(self.active(q))

    def speeds(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Tool speed [m/s] at each sample (K,) where the limit applies, 0 elsewhere."""
        return np.array(
            [
                float(np.linalg.norm(self.linear(qk) @ vk)) if self.applies(qk) else 0.0
                for qk, vk in zip(q, dq, strict=True)
            ]
        )


class _Path(toppra.interpolator.AbstractGeometricPath):
    """Geometric path ``q(s)`` for TOPPRA over ``s in [0, L]`` (L: chord length [rad])."""

    def __init__(self, path: JointPath) -> None:
        chord = float(np.sum(np.linalg.norm(np.diff(path.q, axis=0), axis=1)))
        self.length = max(chord, 1e-6)
        s = cast(np.ndarray, path.s)  # JointPath always sets s
        self.scale = self.length / (s[-1] - s[0])  # d s_internal / d s_user
        self.knots = (s - s[0]) * self.scale
        if path.dq is not None and path.t is not None and np.allclose(s, path.t):
            # a timed plan: keep its velocities as the path tangents (dq/ds = dq/dt here)
            self.spline = CubicHermiteSpline(self.knots, path.q, path.dq / self.scale)
        elif path.periodic and path.n_points > 3:
            q = path.q.copy()
            q[-1] = q[0]
            self.spline = CubicSpline(self.knots, q, bc_type="periodic")
        else:
            self.spline = CubicSpline(self.knots, path.q)
        self.d1 = self.spline.derivative(1)
        self.d2 = self.spline.derivative(2)
        self._dof = path.n

    def __call__(self, s, order: int = 0):
        if order == 0:
            return self.spline(s)
        if order == 1:
            return self.d1(s)
        if order == 2:
            return self.d2(s)
        raise ValueError(f"order {order} is not supported")

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.length])


class _PathSpeedConstraint(tcon.LinearConstraint):
    """Bound ``x = sd^2`` per grid point: ``0 <= x <= xmax(s)``."""

    def __init__(self, dof: int, xmax: Callable[[_Path, np.ndarray], np.ndarray]) -> None:
        super().__init__()
        self.dof = dof
        self._xmax = xmax
        self._format_string = "    path speed bound\n"

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        xbound = np.zeros((len(gridpoints), 2))
        xbound[:, 1] = self._xmax(path, gridpoints)
        return None, None, None, None, None, None, xbound


def _tool_speed_bound(tool: ToolSpeedLimit) -> Callable[[_Path, np.ndarray], np.ndarray]:
    def xmax(path: _Path, grid: np.ndarray) -> np.ndarray:
        qs, dqs = path(grid, 0), path(grid, 1)
        out = np.full(len(grid), _MAX_PATH_SPEED**2)
        for i, (q, dq) in enumerate(zip(qs, dqs, strict=True)):
            if tool.applies(q):
                gain = float(np.linalg.norm(tool.linear(q) @ dq))  # [m per unit s]
                if gain > 1e-12:
                    out[i] = min(out[i], (tool.max_speed / gain) ** 2)
        return out

    return xmax


@dataclass
class Parameterization:
    """A TOPPRA solution: path speed on a grid, evaluated with constant path acceleration.

    Attributes:
        status: TOPPRA's return code.
        duration: Duration of the parameterization [s] (before rounding to the period).
        grid: Grid points (M,) in internal path units [rad of chord length].
        sd: Path speed at the grid points (M,) [1/s in internal units].
        t_grid: Time at the grid points (M,) [s].
        solve_time: Wall time of the solve [s].
        n_grid: Number of uniform grid points (the waypoints are added to them).
        scale_velocity: Factor applied to the velocity limits for this solve [-].
        scale_acceleration: Factor applied to the acceleration limits [-].
        scale_tool: Factor applied to the tool-speed limit [-].
    """

    status: str
    duration: float
    grid: np.ndarray
    sd: np.ndarray
    t_grid: np.ndarray
    solve_time: float
    n_grid: int
    path: _Path = field(repr=False)
    scale_velocity: float = 1.0
    scale_acceleration: float = 1.0
    scale_tool: float = 1.0

    def profile(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """Path position, speed, acceleration and time integral of the position at ``times``
        [s] (internal units), extended at rest before 0 and after the end.

        Returns:
            ``(s, sd, sdd, S)`` with ``S(t) = integral of s from 0 to t``.
        """
        x = self.sd**2
        h = np.diff(self.t_grid)
        ds = np.diff(self.grid)
        u = (x[1:] - x[:-1]) / (2 * ds)  # constant path acceleration per stage
        # integral of s over each stage, accumulated at the grid times
        stage = self.grid[:-1] * h + self.sd[:-1] * h**2 / 2 + u * h**3 / 6
        s_cum = np.r_[0.0, np.cumsum(stage)]
        t = np.asarray(times, dtype=float)
        tt = np.clip(t, 0.0, self.t_grid[-1])
        i = np.clip(np.searchsorted(self.t_grid, tt, side="right") - 1, 0, len(ds) - 1)
        dt = tt - self.t_grid[i]
        s = np.minimum(self.grid[i] + self.sd[i] * dt + 0.5 * u[i] * dt**2, self.grid[i + 1])
        sd = np.maximum(self.sd[i] + u[i] * dt, 0.0)
        sdd = u[i].copy()
        S = s_cum[i] + self.grid[i] * dt + self.sd[i] * dt**2 / 2 + u[i] * dt**3 / 6
        before, after = t < 0.0, t > self.t_grid[-1]
        s[before], sd[before], sdd[before], S[before] = 0.0, 0.0, 0.0, 0.0
        sd[after], sdd[after] = 0.0, 0.0
        S[after] = s_cum[-1] + self.grid[-1] * (t[after] - self.t_grid[-1])
        return s, sd, sdd, S

    def evaluate(self, times: np.ndarray, window: float = 0.0) -> tuple[np.ndarray, ...]:
        """Path parameter (internal units), q, dq, ddq at ``times`` [s].

        With ``window`` w > 0 [s] the path parameter is the moving average of TOPPRA's
        ``s(t)`` over ``[t - w, t]`` (so the motion lasts ``duration + w``): its speed is
        ``(s(t) - s(t - w)) / w`` and its acceleration ``(sd(t) - sd(t - w)) / w``, so the
        path jerk is bounded by (change of path acceleration) / w, while the motion stays
        exactly on the geometric path.
        """
        t = np.asarray(times, dtype=float)
        if window > 0:
            s1, sd1, _, S1 = self.profile(t)
            s0, sd0, _, S0 = self.profile(t - window)
            s = np.clip((S1 - S0) / window, 0.0, self.grid[-1])
            sd = (s1 - s0) / window
            sdd = (sd1 - sd0) / window
        else:
            s, sd, sdd, _ = self.profile(t)
        p1, p2 = self.path(s, 1), self.path(s, 2)
        q = self.path(s, 0)
        dq = p1 * sd[:, None]
        ddq = p2 * sd[:, None] ** 2 + p1 * sdd[:, None]
        return s, q, dq, ddq


def parameterize(
    path: JointPath,
    limits: JointLimits,
    *,
    duration: float | None = None,
    tool_speed: ToolSpeedLimit | None = None,
    n_grid: int = DEFAULT_GRID,
    scale_velocity: float = 1.0,
    scale_acceleration: float = 1.0,
    scale_tool: float = 1.0,
) -> Parameterization:
    """Solve TOPPRA (or TOPPRAsd with ``duration``) once, from rest to rest.

    Args:
        path: The geometric path.
        limits: Joint limits (velocity [rad/s], acceleration [rad/s^2]).
        duration: Requested duration [s], or None for the time-optimal one.
        tool_speed: Optional tool-speed limit.
        n_grid: Number of grid points (>= 10).
        scale_velocity, scale_acceleration, scale_tool: Factors (0, 1] on the limits.

    Raises:
        SolverFailure: TOPPRA found no parameterization.
    """
    if not (isinstance(n_grid, (int, np.integer)) and n_grid >= 10):
        raise InvalidInput("n_grid", n_grid, "an integer >= 10")
    gp = _Path(path)
    constraints = [
        tcon.JointVelocityConstraint(limits.velocity * scale_velocity),
        tcon.JointAccelerationConstraint(
            limits.acceleration * scale_acceleration,
            discretization_scheme=tcon.DiscretizationType.Interpolation,
        ),
        _PathSpeedConstraint(path.n, lambda p, g: np.full(len(g), _MAX_PATH_SPEED**2)),
    ]
    if tool_speed is not None:
        scaled = ToolSpeedLimit(
            tool_speed.jacobian, tool_speed.max_speed * scale_tool, tool_speed.active
        )
        constraints.append(_PathSpeedConstraint(path.n, _tool_speed_bound(scaled)))
    # uniform grid plus the waypoints, where the path's curvature changes most
    grid = np.union1d(np.linspace(0.0, gp.length, int(n_grid)), gp.knots)
    grid = grid[np.r_[True, np.diff(grid) > 1e-9 * gp.length]]
    grid[-1] = gp.length
    t0 = time.perf_counter()
    if duration is None:
        inst = talgo.TOPPRA(constraints, gp, gridpoints=grid, solver_wrapper="seidel")
    else:
        inst = talgo.TOPPRAsd(constraints, gp, gridpoints=grid, solver_wrapper="seidel")
        inst.set_desired_duration(float(duration))
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    solve = time.perf_counter() - t0
    code = inst.problem_data.return_code
    if sd is None or code != talgo.ParameterizationReturnCode.Ok or np.any(~np.isfinite(sd)):
        raise SolverFailure(
            "toppra",
            str(code),
            "the path may pass through a configuration where the limits "
            "allow no motion; check the limits and the waypoints",
        )
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    mean = 0.5 * (sd[1:] + sd[:-1])
    if np.any(mean <= 1e-12):
        raise SolverFailure("toppra", "zero path speed", "the path stops inside; split it there")
    t_grid = np.r_[0.0, np.cumsum(np.diff(grid) / mean)]
    return Parameterization(
        status=str(code.name),
        duration=float(t_grid[-1]),
        grid=grid,
        sd=sd,
        t_grid=t_grid,
        solve_time=solve,
        n_grid=int(n_grid),
        path=gp,
        scale_velocity=scale_velocity,
        scale_acceleration=scale_acceleration,
        scale_tool=scale_tool,
    )


@dataclass
class ToppraSamples:
    """A TOPPRA retiming sampled at the control period and checked.

    Attributes:
        t: Sample times (K,) [s], uniform, ``t[-1]`` a multiple of the period.
        s: Path parameter at each sample (K,) (user units of :attr:`JointPath.s`).
        q, dq, ddq: Joint states (K, n) [rad, rad/s, rad/s^2].
        optimal_duration: TOPPRA's duration with the unscaled limits [s] (time-optimal, or
            the TOPPRAsd result when a duration was requested).
        parameterization: The final solve.
        rounds: Number of tightening rounds (0 if the first solve passed).
        max_ratio: Largest |value|/limit for ``velocity``, ``acceleration`` and
            ``tool_speed`` on the samples [-].
        solve_time: Total TOPPRA wall time over all rounds [s].
        window: Width of the smoothing moving average [s] (0: none, jerk not limited).
        stretch: Uniform time stretch applied when sampling [-] (>= 1; above the rounding
            to whole periods only when the re-solves did not converge).
    """

    t: np.ndarray
    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    optimal_duration: float
    parameterization: Parameterization
    rounds: int
    max_ratio: dict[str, float]
    solve_time: float
    window: float = 0.0
    stretch: float = 1.0


def sample(
    param: Parameterization,
    period: float,
    path: JointPath,
    window: float = 0.0,
    stretch: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Sample ``param`` at ``period`` [s] over a whole number of periods.

    The motion (TOPPRA's duration, plus ``window`` when smoothing with the moving average of
    :meth:`Parameterization.evaluate`) is stretched uniformly in time by a factor
    ``r >= stretch`` (>= 1), the smallest that makes it a whole number of periods: the
    velocities scale by 1/r, the accelerations by 1/r^2, the jerks by 1/r^3.

    Returns:
        ``(t, s, q, dq, ddq, r)``, ``s`` in the path's own units; the first and last
        positions are exactly the path's ends.
    """
    span = param.duration + window
    k = max(int(math.ceil(stretch * span / period - 1e-9)), 1)
    r = k * period / span
    t = np.arange(k + 1) * period
    s_int, q, dq, ddq = param.evaluate(t / r, window)
    dq /= r
    ddq /= r**2
    if window > 0:
        ddq[0] = ddq[-1] = 0.0
    q[0], q[-1] = path.q[0], path.q[-1]
    dq[0] = dq[-1] = 0.0
    s_path = cast(np.ndarray, path.s)  # JointPath always sets s
    s_user = s_path[0] + s_int / param.path.scale
    s_user[0], s_user[-1] = s_path[0], s_path[-1]
    return t, s_user, q, dq, ddq, r


def toppra_samples(
    path: JointPath,
    limits: JointLimits,
    period: float = SERVO_PERIOD,
    *,
    duration: float | None = None,
    tool_speed: ToolSpeedLimit | None = None,
    n_grid: int = DEFAULT_GRID,
    jerk: bool = True,
    max_tighten: int = 10,
    accept_nearest: bool = False,
) -> ToppraSamples:
    """Retime ``path`` with TOPPRA, sample at ``period`` and tighten until the samples hold.

    With ``jerk``, the path parameter is smoothed by a moving average of width w (see
    :meth:`Parameterization.evaluate`), starting from ``w = max(acceleration / jerk)``;
    the motion stays on the path and lasts ``TOPPRA duration + w``. With a requested
    ``duration``, TOPPRAsd is solved for ``duration - w`` so the result lasts
    ``duration`` (rounded up to a whole period).

    Tightening (see the module docstring): a velocity, acceleration or tool-speed excess on
    the samples scales that limit down by the excess (times 0.98) and solves again; a jerk
    excess widens w by the excess (times 1.05); after ``max_tighten // 2`` rounds the time
    is stretched uniformly instead. Without a requested duration, pure time stretches of
    the fastest solution (w = 0.75 ... 3 x the initial w) are candidates too; the shortest
    passing trajectory is returned.

    Args:
        path: Geometric path.
        limits: Joint limits.
        period: Control period [s].
        duration: Requested duration [s] (TOPPRAsd), or None for time-optimal.
        tool_speed: Optional tool-speed limit.
        n_grid: TOPPRA grid points.
        jerk: Limit jerk with the smoothing window.
        max_tighten: Maximum number of tightening rounds.
        accept_nearest: With a ``duration`` shorter than the fastest feasible one, return
            the fastest instead of raising.

    Raises:
        InfeasibleTechnique: ``duration`` is shorter than the time-optimal duration.
        SolverFailure: TOPPRA failed, or the samples still violate after ``max_tighten``.
    """
    period = validate_period(period)
    fastest = parameterize(path, limits, tool_speed=tool_speed, n_grid=n_grid)
    optimal = fastest.duration
    if duration is not None:
        duration = positive("duration", duration)
        if duration < optimal - 1e-9:
            if not accept_nearest:
                raise InfeasibleTechnique(
                    str(path.meta.get("technique", "path")),
                    {"duration": duration},
                    {"duration": optimal},
                )
            duration = None
    scales = {"velocity": 1.0, "acceleration": 1.0, "tool_speed": 1.0}
    window = float(np.max(limits.acceleration / limits.jerk)) if jerk else 0.0
    solve_time = fastest.solve_time
    param = fastest

    def solve() -> Parameterization:
        nonlocal solve_time
        # TOPPRAsd returns the fastest parameterization when the target is too short
        # (2e-5 s below: TOPPRAsd meets its duration within 1e-5 s, and rounding up to a
        # whole period must not add a period for that)
        target = None if duration is None else max(duration - window - 2e-5, 1e-3)
        result = _solve(path, limits, target, tool_speed, n_grid, scales)
        solve_time += result.solve_time
        return result

    def ratios(t, q, dq, ddq) -> dict[str, float]:
        # mean velocity over each period too: between samples the speed may peak higher
        mean_v = np.abs(np.diff(q, axis=0)) / period if len(t) > 1 else np.zeros((1, path.n))
        vel = np.maximum(np.abs(dq).max(0), mean_v.max(0))
        out = {
            "velocity": float(np.max(vel / limits.velocity)),
            "acceleration": float(np.max(np.abs(ddq) / limits.acceleration)),
        }
        if jerk and len(t) > 1:
            # the jerk between samples, twice: the accelerations' differences, and how far
            # the velocities' differences leave the accelerations' trapezoid (the bound
            # Trajectory.check holds them to, "acceleration consistency")
            jrk = np.abs(np.diff(ddq, axis=0)) / period
            gap = np.abs(np.diff(dq, axis=0) - 0.5 * period * (ddq[1:] + ddq[:-1]))
            out["jerk"] = float(max(np.max(jrk / limits.jerk),
                                    np.max(gap / (limits.jerk * period**2 / 4 + 1e-9))))
        if tool_speed is not None:
            out["tool_speed"] = float(np.max(tool_speed.speeds(q, dq)) / tool_speed.max_speed)
        return out

    def stretch_for(r: float, worst: dict[str, float]) -> float:
        # velocity scales with 1/r, acceleration 1/r^2, jerk 1/r^3
        power = {"acceleration": 2.0, "jerk": 3.0}
        return r * max(v ** (1.0 / power.get(k, 1.0)) for k, v in worst.items()) * 1.002

    candidates: list[ToppraSamples] = []
    if duration is None:
        # stretch-only candidates on the fastest solution, for a few smoothing windows
        for m in (0.75, 1.0, 1.5, 2.0, 3.0) if jerk else (0.0,):
            stretch = 1.0
            for _ in range(4):
                t, s, q, dq, ddq, r = sample(fastest, period, path, m * window, stretch)
                ratio = ratios(t, q, dq, ddq)
                worst = {k: v for k, v in ratio.items() if v > 1.0 + 1e-9}
                if not worst:
                    candidates.append(
                        ToppraSamples(
                            t,
                            s,
                            q,
                            dq,
                            ddq,
                            optimal,
                            fastest,
                            0,
                            ratio,
                            solve_time,
                            m * window,
                            r,
                        )
                    )
                    break
                stretch = stretch_for(r, worst)
    else:
        param = solve()
    # tightening: re-solve with lower limits / a wider window, then stretch
    worst = {}
    stretch = 1.0
    for rounds in range(max_tighten + 1):
        t, s, q, dq, ddq, r = sample(param, period, path, window, stretch)
        ratio = ratios(t, q, dq, ddq)
        worst = {k: v for k, v in ratio.items() if v > 1.0 + 1e-9}
        if not worst:
            candidates.append(
                ToppraSamples(
                    t, s, q, dq, ddq, optimal, param, rounds, ratio, solve_time, window, r
                )
            )
            break
        if rounds == max_tighten:
            break
        if rounds >= max_tighten // 2:
            # the re-solves have not converged (the smoothing window and the velocity limit
            # can push each other): a uniform time stretch lowers every ratio at once
            stretch = stretch_for(r, worst)
            logger.info("TOPPRA samples exceed %s; stretching time by %.4f", worst, stretch)
            continue
        resolve = duration is not None and "jerk" in worst
        if "jerk" in worst:
            window = window * worst.pop("jerk") * 1.05
        for k, v in worst.items():
            scales[k] *= 0.98 / v
            resolve = True
        logger.info("TOPPRA samples exceed limits; scales %s, window %.3f s", scales, window)
        if resolve:
            param = solve()
    if not candidates:
        raise SolverFailure(
            "toppra",
            f"samples exceed the limits after {max_tighten} tightening rounds: {worst}",
            "use more grid points (n_grid) or lower limits",
        )
    best = min(candidates, key=lambda c: c.t[-1])
    best.solve_time = solve_time
    return best


def _solve(path, limits, duration, tool_speed, n_grid, scales) -> Parameterization:
    return parameterize(
        path,
        limits,
        duration=duration,
        tool_speed=tool_speed,
        n_grid=n_grid,
        scale_velocity=scales["velocity"],
        scale_acceleration=scales["acceleration"],
        scale_tool=scales["tool_speed"],
    )


def min_duration(
    path_or_plan,
    limits: JointLimits,
    *,
    tool_speed: ToolSpeedLimit | None = None,
    n_grid: int = DEFAULT_GRID,
) -> float:
    """TOPPRA's time-optimal duration [s] of a path, from rest to rest.

    This is the solver's optimum on ``n_grid`` grid points (limits enforced at the grid
    points); the duration of a verified trajectory at the control period is at least this.

    Args:
        path_or_plan: A :class:`JointPath`, an (N, n) waypoint array or a plan with ``.q``
            (and ``.t``: then the path parameter is the plan's time).
        limits: Joint limits.
        tool_speed: Optional tool-speed limit.
        n_grid: TOPPRA grid points.
    """
    path = as_path(path_or_plan, limits.n).without_holds()
    return parameterize(path, limits, tool_speed=tool_speed, n_grid=n_grid).duration


__all__ = [
    "DEFAULT_GRID",
    "Parameterization",
    "ToolSpeedLimit",
    "ToppraSamples",
    "min_duration",
    "parameterize",
    "sample",
    "toppra_samples",
]
