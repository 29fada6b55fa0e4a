"""``retime()``: a joint path or plan -> a checked trajectory at the controller period."""

from __future__ import annotations

import logging
import math
from typing import Any, cast

import numpy as np
from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

from massage_opt._io import jsonable
from massage_opt._validate import positive
from massage_opt.errors import InexactTiming, InvalidInput
from massage_opt.model.limits import JointLimits
from massage_opt.timing.path import JointPath, as_path
from massage_opt.timing.ruckig_retime import JointState, through_waypoints, track
from massage_opt.timing.toppra_retime import DEFAULT_GRID, ToolSpeedLimit, toppra_samples
from massage_opt.timing.trajectory import Trajectory, validate_period
from massage_opt.units import SERVO_PERIOD

logger = logging.getLogger(__name__)

METHODS = ("ruckig", "toppra")

#: Relative tolerance of the final check of every retimed trajectory [-].
CHECK_TOL = 1e-6


def retime(
    path_or_plan: Any,
    limits: JointLimits,
    method: str = "toppra",
    period: float = SERVO_PERIOD,
    duration: float | None = None,
    *,
    tool_speed: ToolSpeedLimit | None = None,
    n_grid: int = DEFAULT_GRID,
    smooth: bool = True,
    phase: str = "technique",
    accept_nearest: bool = False,
    max_tighten: int = 10,
    allow_stretch: bool = False,
) -> Trajectory:
    """Time-parameterize a joint path within the limits and sample it at the period.

    Methods:

    * ``"toppra"``: time-optimal (or, with ``duration``, TOPPRAsd) from rest to rest along
      the path under joint velocity/acceleration limits and the optional tool-speed limit,
      verified and tightened on the samples (see :mod:`.toppra_retime`). TOPPRA does not
      limit jerk; with ``smooth=True`` (default) the path parameter is smoothed by a
      moving average of width w (``meta["timing"]["smoothing_window"]``) chosen so that
      the sampled jerk holds: the motion stays exactly on the path, starts and ends at
      rest with zero acceleration, and lasts the TOPPRA duration plus w.
    * ``"ruckig"``: a timed plan (with knot times ``t``) is followed exactly with its own
      timing (time-scaled to ``duration`` if given, and stretched to the next whole number
      of periods, so by less than one period and never faster than planned). A plan the
      limits do not allow raises :class:`~massage_opt.errors.InexactTiming` unless
      ``allow_stretch=True``, which returns the jerk-limited motion that follows it as
      closely as the limits allow (longer, lagging; ``meta["timing"]["exact"]`` is False).
      An untimed path is a chain of rest-to-rest Ruckig moves through its waypoints (for a
      few sparse waypoints).

    Args:
        path_or_plan: A :class:`JointPath`, an (N, n) array of waypoints [rad], or a plan
            object with ``.q`` (N, n) and optionally ``.t`` [s], ``.dq``, ``.ddq``, ``.f_d``
            [N], ``.meta``.
        limits: Joint limits of the robot.
        method: ``"toppra"`` or ``"ruckig"``.
        period: Control period [s], a positive multiple of 8 ms.
        duration: Requested duration [s] or None (TOPPRA: fastest; Ruckig: the plan's).
        tool_speed: Optional Cartesian tool-speed limit (TOPPRA only).
        n_grid: TOPPRA grid points.
        smooth: Limit the jerk of a TOPPRA result (moving-average smoothing of the path
            parameter; the motion stays on the path).
        phase: Phase label of the samples.
        accept_nearest: With a too-short ``duration``, return the fastest feasible timing
            instead of raising :class:`~massage_opt.errors.InfeasibleTechnique`.
        max_tighten: Maximum TOPPRA tightening rounds.
        allow_stretch: Ruckig only: accept a tracked motion that cannot keep the plan's
            timing (see above) instead of raising.

    Returns:
        A :class:`Trajectory` at ``period`` whose first and last positions are the path's;
        ``meta["timing"]`` holds the diagnostics (method, solver status, durations [s],
        solve time [s], tightening rounds, the check summary). It passes
        ``check(limits, tol=1e-6)`` (without jerk for an unsmoothed TOPPRA result).

    Raises:
        InvalidInput: Bad method, period, path or duration.
        InfeasibleTechnique: ``duration`` shorter than the time-optimal one.
        InexactTiming: Ruckig cannot keep a timed plan's timing (``allow_stretch`` off).
        SolverFailure: TOPPRA or Ruckig failed.
        LimitViolation: The result still breaks a limit (e.g. the path leaves the joint
            position bounds).
    """
    if method not in METHODS:
        raise InvalidInput("method", method, f"one of {', '.join(METHODS)}")
    if not isinstance(limits, JointLimits):
        raise InvalidInput("limits", type(limits).__name__, "a JointLimits")
    period = validate_period(period)
    if duration is not None:
        duration = positive("duration", duration)
    if tool_speed is not None and method != "toppra":
        raise InvalidInput(
            "tool_speed",
            "given with method='ruckig'",
            "method='toppra' (Ruckig moves "
            "have no Cartesian speed limit; lower the joint limits instead)",
        )
    path = as_path(path_or_plan, limits.n)
    names = path.joint_names or limits.names
    meta = jsonable(path.meta)
    if method == "toppra":
        traj = _toppra(
            path.without_holds(), limits, period, duration, phase, names, meta,
            tool_speed=tool_speed, n_grid=n_grid, jerk=smooth,
            max_tighten=max_tighten, accept_nearest=accept_nearest,
        )  # fmt: skip
        jerk_limited = bool(smooth)
    elif path.timed:
        traj = _track_plan(path, limits, period, duration, phase, names, meta)
        if not traj.meta["timing"]["exact"] and not allow_stretch:
            info = traj.meta["timing"]
            raise InexactTiming(info["target_duration"], info["duration"], info["max_lag"])
        jerk_limited = True
    else:
        traj = through_waypoints(
            path.q, limits, period, duration=duration, f_d=path.f_d, phase=phase, meta=meta
        )
        traj.joint_names = names
        jerk_limited = True
    traj.info = path.info
    result = traj.check(limits, tol=CHECK_TOL, jerk=jerk_limited)
    traj.meta["timing"]["jerk_limited"] = jerk_limited
    traj.meta["timing"]["check"] = result.summary()
    traj.meta["timing"]["max_ratio"] = result.max_ratio
    result.raise_if_failed()
    return traj


def _toppra(
    path: JointPath,
    limits: JointLimits,
    period: float,
    duration: float | None,
    phase: str,
    names: tuple[str, ...],
    meta: dict,
    **options: Any,
) -> Trajectory:
    """TOPPRA retiming sampled at ``period``; ``options`` go to :func:`toppra_samples`."""
    ts = toppra_samples(path, limits, period, duration=duration, **options)
    k = len(ts.t)
    info: dict[str, Any] = {
        "method": "toppra",
        "status": ts.parameterization.status,
        "optimal_duration": ts.optimal_duration,
        "requested_duration": duration,
        "duration": (k - 1) * period,
        "n_grid": ts.parameterization.n_grid,
        "solve_time": ts.solve_time,
        "tighten_rounds": ts.rounds,
        "limit_scales": {
            "velocity": ts.parameterization.scale_velocity,
            "acceleration": ts.parameterization.scale_acceleration,
            "tool_speed": ts.parameterization.scale_tool,
        },
        "smoothing_window": ts.window,
        "time_stretch": ts.stretch,
        "sampled_ratio": ts.max_ratio,
    }
    traj = Trajectory(
        t=ts.t,
        q=ts.q,
        dq=ts.dq,
        ddq=ts.ddq,
        f_d=path.force(ts.s),
        phase=np.full(k, phase, dtype=object),
        period=period,
        joint_names=names,
        meta={**meta, "timing": info},
    )
    return traj


def _track_plan(path: JointPath, limits, period, duration, phase, names, meta) -> Trajectory:
    t_plan = cast(np.ndarray, path.t)  # only called for a timed path
    t_knots = t_plan - t_plan[0]
    span = float(t_knots[-1])
    want = span if duration is None else duration
    # round up: a cycle stretched by less than one period keeps every limit the plan kept
    # (velocity scales by c, acceleration c^2, jerk c^3, all <= 1)
    k = max(math.ceil(want / period - 1e-9), 1)
    c = span / (k * period)  # plan time per trajectory time
    tau = np.minimum(np.arange(k + 1) * period * c, span)
    q, dq, ddq = reference(path, tau)
    dq, ddq = dq * c, ddq * c**2
    f_d = path.force_at(tau + t_plan[0])
    if path.jerk is not None and abs(c - 1.0) <= 1e-12 and _within(q, dq, ddq, limits, period):
        # an OCP's plan at its own timing is already a jerk-limited motion: its exact
        # samples are the trajectory (following them with Ruckig only risks a lag where
        # the plan runs at its limits and leaves no room to catch up)
        states, extra, lag, mode, at_rest = JointState(q, dq, ddq), 0, 0.0, "sample plan", False
    else:
        tracked = track(q, dq, ddq, limits, period)
        states, extra, lag = tracked.states, tracked.settle_samples, tracked.max_lag
        mode, at_rest = "track plan timing", tracked.end_at_rest
    f_d = np.r_[f_d, np.full(extra, f_d[-1])]
    n_out = len(states.q)
    info = {
        "method": "ruckig",
        "mode": mode,
        "plan_duration": span,
        "requested_duration": duration,
        "time_scale": 1.0 / c,
        "target_duration": k * period,
        "settle_samples": extra,
        "max_lag": lag,
        "end_at_rest": at_rest,
        "exact": bool(extra == 0 and lag <= 1e-6),
        "duration": (n_out - 1) * period,
    }
    return Trajectory(
        t=np.arange(n_out) * period,
        q=states.q,
        dq=states.dq,
        ddq=states.ddq,
        f_d=f_d,
        phase=np.full(n_out, phase, dtype=object),
        period=period,
        joint_names=names,
        meta={**meta, "timing": info},
    )


def _within(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, limits: JointLimits,
            period: float, tol: float = 1e-9) -> bool:  # fmt: skip
    """Whether samples keep the position bounds and the velocity, acceleration and (finite
    difference) jerk limits, within a relative ``tol``."""
    up = 1.0 + tol
    jerk = np.diff(ddq, axis=0) / period
    return bool(
        np.all(q >= limits.lower - tol) and np.all(q <= limits.upper + tol)
        and np.all(np.abs(dq) <= limits.velocity * up)
        and np.all(np.abs(ddq) <= limits.acceleration * up)
        and np.all(np.abs(jerk) <= limits.jerk * up)
    )  # fmt: skip


def reference(path: JointPath, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States of a timed plan at plan times ``tau`` [s from its first knot]: the exact
    piecewise-cubic motion when the path has its jerk (an OCP's plan: a quintic through the
    same knots would ask for more jerk between them than the plan used), a quintic Hermite
    through (q, dq, ddq), a cubic Hermite with dq, else a cubic spline (periodic for a
    periodic path)."""
    if path.t is None:
        raise InvalidInput("path", "a path without knot times t", "a timed plan (JointPath t=...)")
    t = path.t - path.t[0]
    if path.jerk is not None and path.dq is not None and path.ddq is not None:
        k = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2)
        h = (tau - t[k])[:, None]
        q0, v0, a0, j = path.q[k], path.dq[k], path.ddq[k], path.jerk[k]
        return (q0 + v0 * h + a0 * h**2 / 2 + j * h**3 / 6, v0 + a0 * h + j * h**2 / 2,
                a0 + j * h)  # fmt: skip
    if path.dq is not None and path.ddq is not None:
        polys = [
            BPoly.from_derivatives(t, np.stack([path.q[:, j], path.dq[:, j], path.ddq[:, j]], 1))
            for j in range(path.n)
        ]
        out = [
            np.column_stack([p.derivative(d)(tau) if d else p(tau) for p in polys])
            for d in range(3)
        ]
        return out[0], out[1], out[2]
    if path.dq is not None:
        spl = CubicHermiteSpline(t, path.q, path.dq)
    elif path.periodic and path.n_points > 3:
        q = path.q.copy()
        q[-1] = q[0]
        spl = CubicSpline(t, q, bc_type="periodic")
    else:
        spl = CubicSpline(t, path.q)
    return spl(tau), spl(tau, 1), spl(tau, 2)


__all__ = ["CHECK_TOL", "METHODS", "reference", "retime"]
