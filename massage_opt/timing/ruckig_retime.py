"""Jerk-limited motion with Ruckig: state-to-state moves, waypoint chains, tracking, filtering.

Ruckig computes time-optimal trajectories between kinematic states under velocity,
acceleration and jerk limits. Here it makes

* the moves between states of a session (:func:`point_to_point`: approach from home to the
  first contact, transitions between techniques, retract) and rest-to-rest chains through
  waypoints (:func:`through_waypoints`);
* a tracking pass (:func:`track`) that replays a reference sampled at the period; each
  step asks Ruckig to reach the next reference state in exactly one period, so a reference
  that respects the limits is reproduced exactly, and one that does not is followed as
  closely as the limits allow (then settles on the reference's final state);
* the :class:`OnlineFilter` that keeps streamed joint commands (the admittance loop's
  corrections) within the limits, one control period per :meth:`OnlineFilter.step`.

All durations are multiples of the control period, so the samples land on the period grid
and the final sample is exactly the goal state.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np
import ruckig

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, LimitViolation, SolverFailure
from massage_opt.model.limits import JointLimits
from massage_opt.timing.trajectory import Trajectory, concatenate, validate_period
from massage_opt.units import SERVO_PERIOD

# Safety margin so that a target clipped to the limits is strictly inside them [-].
_TARGET_MARGIN = 1.0 - 1e-9


class JointState(NamedTuple):
    """Joint state: positions (n,) [rad], velocities (n,) [rad/s], accelerations (n,) [rad/s^2]."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


def as_state(value, n: int, name: str = "state") -> JointState:
    """Return ``value`` (a JointState, a ``(q, dq, ddq)`` tuple or positions at rest) as a
    validated :class:`JointState` of ``n`` joints."""
    if isinstance(value, tuple) and len(value) == 3 and np.ndim(value[0]) == 1:
        q, dq, ddq = value
    else:
        q, dq, ddq = value, np.zeros(n), np.zeros(n)
    return JointState(
        finite_array(f"{name}.q", q, (n,)).copy(),
        finite_array(f"{name}.dq", dq, (n,)).copy(),
        finite_array(f"{name}.ddq", ddq, (n,)).copy(),
    )


def _vector(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        return finite_array(name, arr, (n,))  # raises with the precise problem
    return arr


def _input(limits: JointLimits) -> ruckig.InputParameter:
    inp = ruckig.InputParameter(limits.n)
    _write_limits(inp, limits)
    return inp


def _write_limits(inp: ruckig.InputParameter, limits: JointLimits) -> None:
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()


def _clip_target(state: JointState, limits: JointLimits) -> JointState:
    # Ruckig rejects targets outside its limits; tiny solver overshoots are clipped instead.
    v = limits.velocity * _TARGET_MARGIN
    a = limits.acceleration * _TARGET_MARGIN
    # minimum(maximum()) is np.clip without its wrapper's cost (this runs every period)
    dq = np.minimum(np.maximum(state.dq, -v), v)
    ddq = np.minimum(np.maximum(state.ddq, -a), a)
    # a target whose acceleration would carry the velocity past the limit cannot be held
    coast = dq + ddq * np.abs(ddq) / (2 * limits.jerk)
    ddq = np.where(np.abs(coast) > v, 0.0, ddq)
    return JointState(np.minimum(np.maximum(state.q, limits.lower), limits.upper), dq, ddq)


def _check_state_within(state: JointState, limits: JointLimits, name: str) -> None:
    tol = 1e-9
    span = (limits.upper - limits.lower) * tol
    if np.any(state.q < limits.lower - span) or np.any(state.q > limits.upper + span):
        raise InvalidInput(
            f"{name}.q",
            state.q.tolist(),
            f"positions within the joint range {limits.lower.tolist()} .. {limits.upper.tolist()}",
        )
    if np.any(np.abs(state.dq) > limits.velocity * (1 + tol)):
        raise InvalidInput(f"{name}.dq", state.dq.tolist(), "velocities within the limits")
    if np.any(np.abs(state.ddq) > limits.acceleration * (1 + tol)):
        raise InvalidInput(f"{name}.ddq", state.ddq.tolist(), "accelerations within the limits")
    # bringing the acceleration to 0 at the jerk limit changes the velocity by a|a|/(2j):
    # beyond the velocity limit no trajectory from (or to) this state respects the limits
    coast = state.dq + state.ddq * np.abs(state.ddq) / (2 * limits.jerk)
    if np.any(np.abs(coast) > limits.velocity * (1 + tol)):
        raise InvalidInput(
            name,
            f"dq={state.dq.tolist()}, ddq={state.ddq.tolist()}",
            "a state whose velocity stays within the limit while the acceleration is brought "
            "to 0 at the jerk limit (|dq + ddq|ddq|/(2 jerk)| <= velocity)",
        )


def point_to_point(
    start,
    goal,
    limits: JointLimits,
    period: float = SERVO_PERIOD,
    *,
    min_duration: float = 0.0,
    phase: str = "transition",
    f_d: float = 0.0,
    meta: dict | None = None,
) -> Trajectory:
    """Time-optimal jerk-limited move from ``start`` to ``goal`` (Ruckig, offline).

    Args:
        start: Start state: a :class:`JointState`/``(q, dq, ddq)`` or positions (n,) [rad]
            at rest.
        goal: Goal state, same forms.
        limits: Joint limits (velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3]).
        period: Sampling period [s], a multiple of 8 ms.
        min_duration: Make the move last at least this long [s].
        phase: Phase label of every sample.
        f_d: Desired force during the move [N] (normally 0: out of contact).
        meta: Metadata of the result.

    Returns:
        A :class:`Trajectory` whose first sample is ``start`` and last sample is exactly
        ``goal``; its duration is a multiple of the period. ``meta["timing"]`` holds the
        Ruckig diagnostics (status, calculation time [s]).

    Raises:
        InvalidInput: Bad states or period, or a state outside the limits.
        SolverFailure: Ruckig found no trajectory.
    """
    period = validate_period(period)
    n = limits.n
    a, b = as_state(start, n, "start"), as_state(goal, n, "goal")
    _check_state_within(a, limits, "start")
    _check_state_within(b, limits, "goal")
    positive("min_duration", min_duration, allow_zero=True)
    otg = ruckig.Ruckig(n, period)
    inp = _input(limits)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        a.q.tolist(),
        a.dq.tolist(),
        a.ddq.tolist(),
    )
    inp.target_position, inp.target_velocity, inp.target_acceleration = (
        b.q.tolist(),
        b.dq.tolist(),
        b.ddq.tolist(),
    )
    # Discrete: the duration is a whole number of periods, so the last sample is the goal.
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    if min_duration > 0:
        inp.minimum_duration = float(np.ceil(min_duration / period - 1e-9) * period)
    traj = ruckig.Trajectory(n)
    t0 = time.perf_counter()
    try:
        result = otg.calculate(inp, traj)
    except ruckig.RuckigError as exc:
        raise SolverFailure("ruckig", "error", str(exc).strip()) from exc
    calc = time.perf_counter() - t0
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise SolverFailure("ruckig", str(result), "check that both states are within the limits")
    k_end = max(int(round(traj.duration / period)), 0)
    q, dq, ddq = sample_ruckig(traj, np.arange(k_end + 1) * period)
    low = np.flatnonzero(np.any(q < limits.lower, axis=1))
    high = np.flatnonzero(np.any(q > limits.upper, axis=1))
    if low.size or high.size:
        k = int(min(np.r_[low, high]))
        j = int(np.argmax(np.maximum(limits.lower - q[k], q[k] - limits.upper)))
        bound = limits.lower[j] if q[k, j] < limits.lower[j] else limits.upper[j]
        raise LimitViolation(
            f"{limits.names[j]} position",
            float(q[k, j]),
            float(bound),
            f"t={k * period:.3f} s of the move (it overshoots while braking: start slower "
            "or farther from the bound)",
        )
    q[0], dq[0], ddq[0] = a.q, a.dq, a.ddq
    q[-1], dq[-1], ddq[-1] = b.q, b.dq, b.ddq
    info = {
        "method": "ruckig",
        "status": str(result),
        "calculation_time": calc,
        "duration": k_end * period,
    }
    return Trajectory(
        t=np.arange(k_end + 1) * period,
        q=q,
        dq=dq,
        ddq=ddq,
        f_d=np.full(k_end + 1, float(f_d)),
        phase=np.full(k_end + 1, phase, dtype=object),
        period=period,
        joint_names=limits.names,
        meta={**(meta or {}), "timing": info},
    )


def sample_ruckig(traj: ruckig.Trajectory, times: np.ndarray) -> tuple[np.ndarray, ...]:
    """Evaluate a Ruckig trajectory at ``times`` [s]: arrays q, dq, ddq of shape (K, n)."""
    n = traj.degrees_of_freedom
    out = np.empty((3, len(times), n))
    for i, t in enumerate(times):
        p, v, a = traj.at_time(float(min(t, traj.duration)))
        out[0, i], out[1, i], out[2, i] = p, v, a
    return out[0], out[1], out[2]


def through_waypoints(
    waypoints: np.ndarray,
    limits: JointLimits,
    period: float = SERVO_PERIOD,
    *,
    duration: float | None = None,
    f_d: np.ndarray | None = None,
    phase: str = "transition",
    meta: dict | None = None,
) -> Trajectory:
    """Jerk-limited rest-to-rest moves through each waypoint in turn (Ruckig).

    The arm stops at every waypoint (Ruckig's community version has no pass-through
    waypoints), so use this for a few sparse waypoints (home, above the target, contact),
    not for a dense path: retime a dense path with TOPPRA, or track its timing.

    Args:
        waypoints: Positions (N, n) [rad], N >= 2.
        limits: Joint limits.
        period: Sampling period [s], a multiple of 8 ms.
        duration: Total duration [s]; when longer than the fastest chain, every segment is
            stretched by the same factor.
        f_d: Desired force at each waypoint (N,) [N]; held during the move that leaves it.
        phase: Phase label.
        meta: Metadata of the result.

    Returns:
        A :class:`Trajectory` through all waypoints, at rest at each one.
    """
    period = validate_period(period)
    wp = finite_array("waypoints", waypoints, (None, limits.n))
    if len(wp) < 2:
        raise InvalidInput("waypoints", f"{len(wp)} waypoint(s)", "at least 2 waypoints")
    forces = np.zeros(len(wp)) if f_d is None else finite_array("f_d", f_d, (len(wp),))
    segs = [
        point_to_point(wp[i], wp[i + 1], limits, period, phase=phase, f_d=forces[i])
        for i in range(len(wp) - 1)
    ]
    fastest = sum(s.duration for s in segs)
    if duration is not None and positive("duration", duration) > fastest + 1e-12:
        factor = duration / fastest
        segs = [
            point_to_point(
                wp[i],
                wp[i + 1],
                limits,
                period,
                phase=phase,
                f_d=forces[i],
                min_duration=segs[i].duration * factor,
            )
            for i in range(len(wp) - 1)
        ]

    out = concatenate(segs, meta=dict(meta or {}))
    out.meta["timing"] = {
        "method": "ruckig",
        "mode": "rest-to-rest waypoints",
        "fastest_duration": fastest,
        "duration": out.duration,
        "calculation_time": sum(s.meta["timing"]["calculation_time"] for s in segs),
    }
    return out


class OnlineFilter:
    """Ruckig online filter: keeps a stream of joint targets within velocity, acceleration and
    jerk limits, one control period per :meth:`step`.

    Args:
        limits: Joint limits; targets are also clipped to the position bounds.
        period: Control period [s], a multiple of 8 ms.
        exact: Plan every step to last at least one period, so a target that is reachable in
            one period (e.g. the next state of a feasible reference) is reached exactly at the
            end of the step instead of earlier. Use it to replay references; leave it off for
            a stream of position setpoints.

    Attributes:
        state: The current output :class:`JointState`.
        last_result: Ruckig's result of the last step (``Working`` or ``Finished``).
        last_calculation_time: Wall time of the last Ruckig update [s].
    """

    def __init__(self, limits: JointLimits, period: float = SERVO_PERIOD, *, exact: bool = False):
        if not isinstance(limits, JointLimits):
            raise InvalidInput("limits", type(limits).__name__, "a JointLimits")
        self.limits = limits
        self.period = validate_period(period)
        self.exact = bool(exact)
        self._otg = ruckig.Ruckig(limits.n, self.period)
        self._inp = _input(limits)
        self._out = ruckig.OutputParameter(limits.n)
        self.state: JointState | None = None
        self.last_result: ruckig.Result | None = None
        self.last_calculation_time = 0.0

    @property
    def finished(self) -> bool:
        """Whether the last step reached its target (Ruckig's ``Finished``)."""
        return self.last_result == ruckig.Result.Finished

    def set_limits(self, limits: JointLimits) -> None:
        """Limits for the next steps (same joints). A current state beyond the new limits
        is brought back within them by Ruckig's braking pre-trajectory."""
        if not isinstance(limits, JointLimits) or limits.n != self.limits.n:
            raise InvalidInput("limits", getattr(limits, "n", type(limits).__name__),
                               f"a JointLimits of {self.limits.n} joints")  # fmt: skip
        self.limits = limits
        _write_limits(self._inp, limits)

    def reset(self, q, dq=None, ddq=None) -> JointState:
        """Set the current state (velocities and accelerations default to 0) [rad, rad/s,
        rad/s^2]."""
        n = self.limits.n
        z = np.zeros(n)
        state = as_state((q, z if dq is None else dq, z if ddq is None else ddq), n, "reset")
        self.state = state
        self._inp.current_position = state.q.tolist()
        self._inp.current_velocity = state.dq.tolist()
        self._inp.current_acceleration = state.ddq.tolist()
        self._otg.reset()
        return state

    def step(self, q_target, dq_target=None, ddq_target=None) -> JointState:
        """Advance one period towards the target state and return the new state.

        Args:
            q_target: Target positions (n,) [rad] (clipped to the position bounds).
            dq_target: Target velocities (n,) [rad/s], default 0 (clipped to the limits).
            ddq_target: Target accelerations (n,) [rad/s^2], default 0 (clipped).

        Returns:
            The new :class:`JointState` (a named tuple ``(q, dq, ddq)``).

        Raises:
            ConfigurationError/InvalidInput: Called before :meth:`reset`, or a bad target.
            SolverFailure: Ruckig failed even for the target at rest.
        """
        if self.state is None:
            raise InvalidInput("OnlineFilter", "not reset", "a call to reset(q) before step()")
        n = self.limits.n
        z = np.zeros(n)
        # fast path of as_state: this runs once per control period
        target = JointState(
            _vector("q_target", q_target, n),
            z if dq_target is None else _vector("dq_target", dq_target, n),
            z if ddq_target is None else _vector("ddq_target", ddq_target, n),
        )
        target = _clip_target(target, self.limits)
        inp = self._inp
        inp.minimum_duration = self.period if self.exact else None
        # A target state that cannot be held (e.g. accelerating at full speed) is refused by
        # Ruckig: retry without its acceleration, then at rest.
        for tgt in (target, target._replace(ddq=z), target._replace(dq=z, ddq=z)):
            inp.target_position = tgt.q.tolist()
            inp.target_velocity = tgt.dq.tolist()
            inp.target_acceleration = tgt.ddq.tolist()
            t0 = time.perf_counter()
            try:
                result = self._otg.update(inp, self._out)
            except ruckig.RuckigError as exc:  # raised for an infeasible target state
                result = exc
            self.last_calculation_time = time.perf_counter() - t0
            if result in (ruckig.Result.Working, ruckig.Result.Finished):
                break
        else:
            raise SolverFailure("ruckig", str(result), "the current state may violate the limits")
        self.last_result = result
        out = self._out
        self.state = JointState(
            np.array(out.new_position), np.array(out.new_velocity), np.array(out.new_acceleration)
        )
        out.pass_to_input(inp)
        return self.state


@dataclass
class TrackResult:
    """Output of :func:`track`.

    Attributes:
        states: Output states, arrays (K + settle_samples, n) [rad, rad/s, rad/s^2].
        settle_samples: Samples added after the reference ended, to reach its final state.
        max_lag: Largest joint-space distance between output and reference at the same
            sample [rad] (0 when the reference respects the limits).
        end_at_rest: True if the reference's final (moving) state could not be reached, so
            the output settled at rest on the final position instead.
    """

    states: JointState
    settle_samples: int
    max_lag: float
    end_at_rest: bool


def track(
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    limits: JointLimits,
    period: float = SERVO_PERIOD,
    *,
    max_settle: float = 30.0,
) -> TrackResult:
    """Replay a reference sampled at the period through an exact :class:`OnlineFilter`.

    The output starts at the reference's first state (clipped to the limits), follows it
    (exactly where the reference respects the limits), and after the reference ends keeps
    stepping until it reaches the reference's final state exactly; if that moving state
    cannot be reached (e.g. it is at the velocity limit and the output has overshot it), it
    settles at rest on the final position.

    Args:
        q, dq, ddq: Reference states (K, n) at times ``k * period``.
        limits: Joint limits.
        period: Period [s].
        max_settle: Give up settling after this long [s].

    Raises:
        SolverFailure: The filter does not settle within ``max_settle``.
    """
    filt = OnlineFilter(limits, period, exact=True)
    start = _clip_target(JointState(q[0], dq[0], ddq[0]), limits)
    filt.reset(*start)
    out_q, out_dq, out_ddq = [start.q], [start.dq], [start.ddq]
    lag = 0.0
    for k in range(1, len(q)):
        s = filt.step(q[k], dq[k], ddq[k])
        out_q.append(s.q)
        out_dq.append(s.dq)
        out_ddq.append(s.ddq)
        lag = max(lag, float(np.linalg.norm(s.q - q[k])))
    goal = _clip_target(JointState(q[-1], dq[-1], ddq[-1]), limits)
    if not np.any(goal.dq):
        # at rest the final state cannot keep accelerating: settle with zero acceleration
        goal = goal._replace(ddq=np.zeros_like(goal.ddq))
    extra = 0
    at_rest = False
    # Ruckig may report Working on the step that reaches a moving target: compare states
    while not _same(cast(JointState, filt.state), goal):  # set by reset()
        if at_rest and filt.finished:
            break  # at rest on the goal to Ruckig's precision (~1e-8 rad): snapped below
        if extra * period > max_settle:
            raise SolverFailure("ruckig", "not settled", f"after {max_settle} s of settling")
        gave_up = filt.finished or extra * period > max_settle / 2
        if gave_up and not at_rest and extra:
            goal = JointState(goal.q, np.zeros_like(goal.dq), np.zeros_like(goal.ddq))
            at_rest = True
        s = filt.step(*goal)
        out_q.append(s.q)
        out_dq.append(s.dq)
        out_ddq.append(s.ddq)
        extra += 1
    # the last state is the goal up to round-off: make it exact
    out_q[-1], out_dq[-1], out_ddq[-1] = goal.q, goal.dq, goal.ddq
    states = JointState(np.array(out_q), np.array(out_dq), np.array(out_ddq))
    return TrackResult(states, extra, lag, at_rest)


def _same(a: JointState, b: JointState, tol: float = 1e-9) -> bool:
    return all(float(np.max(np.abs(x - y))) <= tol for x, y in zip(a, b, strict=True))


__all__ = [
    "JointState",
    "OnlineFilter",
    "TrackResult",
    "as_state",
    "point_to_point",
    "sample_ruckig",
    "through_waypoints",
    "track",
]
