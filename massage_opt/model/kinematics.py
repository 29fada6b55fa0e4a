"""Kinematics of the robot on Pinocchio: forward kinematics and IK (the CasADi twin for
optimisation is :mod:`massage_opt.model.twin`, so that loading a robot needs no CasADi).

- :func:`frame_pose`, :func:`frame_jacobian`: Pinocchio, about 1-2 us a call; use these in
  loops and in the controller.
- :func:`solve_ik`: damped least squares (Levenberg-Marquardt) on Pinocchio, inside the
  joint limits, with restarts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import ConfigurationError, InvalidInput, UnknownFrame, UnreachablePose

if TYPE_CHECKING:  # the robot computes its home posture with this module's IK
    from massage_opt.model.robot import Robot


def frame_id(robot: Robot, frame: str) -> int:
    """Index of ``frame`` in ``robot.model``; :class:`UnknownFrame` (listing the known
    frames) if there is none."""
    if not isinstance(frame, str) or not robot.model.existFrame(frame):
        raise UnknownFrame(str(frame), robot.frames)
    return robot.model.getFrameId(frame)


def check_configuration(robot: Robot, q, name: str = "q") -> np.ndarray:
    """Return ``q`` as a float array of shape ``(robot.nq,)``; :class:`ConfigurationError`
    if it has another shape or a NaN/inf."""
    return _configuration(name, q, robot.nq)


def _configuration(name: str, q, n: int) -> np.ndarray:
    try:
        return finite_array(name, q, (n,))
    except InvalidInput as exc:
        raise ConfigurationError(exc.name, exc.value, exc.expected) from None


def frame_pose(robot: Robot, q, frame: str) -> pin.SE3:
    """Pose of ``frame`` in the base frame (``universe``) at joint configuration ``q`` [rad].

    Translation in [m]. Raises :class:`UnknownFrame` or :class:`ConfigurationError`.
    """
    fid = frame_id(robot, frame)
    q = check_configuration(robot, q)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return pin.SE3(robot.data.oMf[fid])


def frame_placements(robot: Robot, qs, frames: tuple[str, ...]) -> np.ndarray:
    """Homogeneous poses (K, F, 4, 4) of ``frames`` in the base frame at each row of ``qs``
    (K, nq) [rad]: one forward kinematics per sample for all the frames (a finely sampled
    check needs thousands). Raises :class:`UnknownFrame` or :class:`ConfigurationError`."""
    ids = [frame_id(robot, f) for f in frames]
    qs = np.asarray(qs, dtype=float)
    if qs.ndim != 2 or qs.shape[1] != robot.nq or not np.all(np.isfinite(qs)):
        raise ConfigurationError("qs", qs.shape, f"finite (K, {robot.nq}) joint positions [rad]")
    model, data = robot.model, robot.data
    out = np.empty((len(qs), len(ids), 4, 4))
    for i, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        for j, fid in enumerate(ids):
            out[i, j] = pin.updateFramePlacement(model, data, fid).homogeneous
    return out


def frame_jacobian(robot: Robot, q, frame: str) -> np.ndarray:
    """Jacobian (6, nq) of ``frame`` at ``q`` [rad], LOCAL_WORLD_ALIGNED: rows 0-2 the
    velocity of the frame origin [m/s per rad/s], rows 3-5 the angular velocity [rad/s per
    rad/s], both in base-frame axes."""
    fid = frame_id(robot, frame)
    q = check_configuration(robot, q)
    return pin.computeFrameJacobian(
        robot.model, robot.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    ).copy()


# ----------------------------------------------------------------------------- IK


@dataclass
class IKResult:
    """Result of :func:`solve_ik`.

    Attributes:
        q: Joint configuration [rad], within the joint limits.
        success: True (an unreachable pose raises :class:`UnreachablePose` instead).
        position_error: Distance between the frame and the target [m].
        rotation_error: Angle between the frame's and the target's orientation [rad].
        iterations: Iterations over all attempts.
        attempts: Start configurations tried (1 = the first converged).
        solve_time: Wall-clock time [s].
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int
    attempts: int
    solve_time: float


def solve_ik(
    robot: Robot,
    target: pin.SE3,
    frame: str,
    q0=None,
    *,
    position_tolerance: float = 1e-6,
    rotation_tolerance: float = 1e-6,
    max_iterations: int = 200,
    restarts: int = 10,
    seed: int = 0,
) -> IKResult:
    """Joint configuration placing ``frame`` at ``target`` (base frame), inside the limits.

    Levenberg-Marquardt on the frame's SE(3) error (Pinocchio ``log6`` and frame Jacobian),
    each step projected onto the position limits. Starts from ``q0``, then ``robot.q_home``,
    then ``restarts`` random configurations within the limits (``seed`` fixes them).

    Args:
        robot: The robot.
        target: Desired pose of ``frame`` in the base frame (translation [m]).
        frame: A frame of ``robot.model``, e.g. ``"palm"``.
        q0: Start configuration [rad] (default: ``robot.q_home``).
        position_tolerance: Accepted position error [m].
        rotation_tolerance: Accepted rotation error [rad].
        max_iterations: Iterations per start.
        restarts: Random starts after ``q0`` and ``q_home``.
        seed: Seed of the random starts.

    Raises:
        UnreachablePose: No start converged; carries the best residuals.
        UnknownFrame, ConfigurationError, InvalidInput: Bad arguments.
    """
    t_start = time.perf_counter()
    fid = frame_id(robot, frame)
    if not isinstance(target, pin.SE3):
        raise InvalidInput("target", type(target).__name__, "a pinocchio.SE3 pose")
    finite_array("target", target.homogeneous, (4, 4))
    positive("position_tolerance", position_tolerance)
    positive("rotation_tolerance", rotation_tolerance)
    for name, value, least in (("max_iterations", max_iterations, 1), ("restarts", restarts, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise InvalidInput(name, value, f"an integer >= {least}")
    starts = []
    if q0 is not None:
        starts.append(check_configuration(robot, q0, "q0"))
    if not any(np.array_equal(robot.q_home, q) for q in starts):
        starts.append(np.array(robot.q_home, dtype=float))
    lower, upper = robot.limits.lower, robot.limits.upper
    rng = np.random.default_rng(seed)
    # random starts within the limits, folded into one turn for the +/- 2 pi joints
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    starts += [rng.uniform(lo, hi) for _ in range(int(restarts))]
    best = (np.inf, np.inf, None)
    iterations = 0
    for attempt, q in enumerate(starts, start=1):
        q, pos_err, rot_err, its = _lm(
            robot,
            fid,
            target,
            np.clip(q, lower, upper),
            position_tolerance,
            rotation_tolerance,
            max_iterations,
        )
        iterations += its
        if pos_err <= position_tolerance and rot_err <= rotation_tolerance:
            return IKResult(
                q=q,
                success=True,
                position_error=pos_err,
                rotation_error=rot_err,
                iterations=iterations,
                attempts=attempt,
                solve_time=time.perf_counter() - t_start,
            )
        if pos_err + 0.1 * rot_err < best[0] + 0.1 * best[1]:
            best = (pos_err, rot_err, q)
    raise UnreachablePose(frame, float(best[0]), float(best[1]))


def _lm(robot, fid, target, q, tol_p, tol_r, max_iterations):
    model, data = robot.model, robot.data
    lower, upper = robot.limits.lower, robot.limits.upper

    def residual(q):
        pin.framesForwardKinematics(model, data, q)
        oMf = pin.SE3(data.oMf[fid])  # a copy: data is overwritten by rejected trial steps
        err = pin.log6(oMf.actInv(target)).vector  # target seen from the frame, local axes
        return err, oMf

    err, oMf = residual(q)
    cost = err @ err
    lam = 1e-3
    its = 0
    for its in range(1, max_iterations + 1):
        pos_err = float(np.linalg.norm(oMf.translation - target.translation))
        rot_err = float(np.linalg.norm(pin.log3(oMf.rotation.T @ target.rotation)))
        if pos_err <= tol_p and rot_err <= tol_r:
            return q, pos_err, rot_err, its - 1
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        # d err / dq, as in Pinocchio's IK example: err = log6(iMd), iMd = oMf^-1 target
        jac = -pin.Jlog6(oMf.actInv(target).inverse()) @ jac
        hess = jac.T @ jac
        grad = -jac.T @ err
        while True:
            step = np.linalg.solve(hess + lam * np.eye(len(q)), grad)
            # joints on a limit that the step pushes outwards are held (projected LM):
            # clipping them alone would distort the step of the others
            held = ((q <= lower + 1e-12) & (step < 0)) | ((q >= upper - 1e-12) & (step > 0))
            if held.any():
                free = ~held
                step = np.zeros_like(q)
                h = hess[np.ix_(free, free)] + lam * np.eye(int(free.sum()))
                step[free] = np.linalg.solve(h, grad[free])
            q_new = np.clip(q + step, lower, upper)
            err_new, oMf_new = residual(q_new)
            cost_new = err_new @ err_new
            if cost_new < cost:
                q, err, oMf, cost = q_new, err_new, oMf_new, cost_new
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 4.0
            if lam > 1e6:
                break
        if lam > 1e6:
            break  # stuck: a local minimum or a limit blocks progress
    pin.framesForwardKinematics(model, data, q)
    oMf = data.oMf[fid]
    pos_err = float(np.linalg.norm(oMf.translation - target.translation))
    rot_err = float(np.linalg.norm(pin.log3(oMf.rotation.T @ target.rotation)))
    return q, pos_err, rot_err, its


__all__ = [
    "IKResult",
    "check_configuration",
    "frame_id",
    "frame_jacobian",
    "frame_pose",
    "solve_ik",
]
