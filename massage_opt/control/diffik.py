"""Differential IK: a Cartesian correction of the tool to a joint correction (Pinocchio).

The admittance loop moves the tool by an offset along the surface normal on top of the
planned joint trajectory. :class:`OffsetIK` turns that offset into joint positions with one
damped-least-squares step per control period, warm-started from the previous period's joint
correction, so the correction converges over a few periods while the offset changes slowly:

    e = [p_ref + offset - p(q); log3(R_ref R(q)^T)]      (world-aligned, 6,)
    dq = J^T (J J^T + lambda^2 I)^-1 e,   q <- q + dq

with ``J`` the tool frame's LOCAL_WORLD_ALIGNED Jacobian (``frame_jacobian``) and ``q``
the planned configuration plus the joint correction. The orientation of the plan is kept,
unless the step is also given a turn (``rotation_base``, a rotation vector): the target is
then the planned pose turned rigidly about the ``pivot`` frame's origin (the beat's
paper-eq4 correction turns the hand about the flange).
Called repeatedly with the same ``q_ref`` and offset, the steps iterate the damped least
squares to convergence: the protective stop's retract pose
(:func:`massage_opt.control.stop.retract_configuration`) is computed that way.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.model.kinematics import frame_id

_EYE6 = np.eye(6)


class OffsetIK:
    """Joint configuration that moves ``frame`` by a Cartesian offset from the plan.

    Args:
        robot: :class:`massage_opt.model.robot.Robot` (its arm-only Pinocchio model).
        frame: Tool frame, e.g. ``"palm"``.
        damping: Damping lambda of the least squares [m] (keeps steps bounded near
            singularities).
        max_correction: Largest |joint correction| per joint [rad] (None: no bound).
        within_limits: Keep ``q_ref + correction`` inside the robot's joint range
            (``robot.limits``), clipping after each step.
        pivot: Frame whose origin a turn (:meth:`solve`'s ``rotation_base``) pivots about
            (None: the tool frame itself).

    Attributes:
        correction: Joint correction of the last step [rad] (the next step's warm start).
        last_error: Norm of the 6-vector residual before the last step [m or rad].
        last_position_error: Norm of its position part [m].
        last_rotation_error: Norm of its rotation part [rad].
    """

    def __init__(
        self,
        robot,
        frame: str,
        *,
        damping: float = 1e-3,
        max_correction: float | None = 0.5,
        within_limits: bool = False,
        pivot: str | None = None,
    ):
        self.robot = robot
        self.frame = frame
        self._fid = frame_id(robot, frame)
        self._pivot = self._fid if pivot is None else frame_id(robot, pivot)
        self.damping = positive("damping", damping)
        self.max_correction = (
            None if max_correction is None else positive("max_correction", max_correction)
        )
        self.within_limits = bool(within_limits)
        self._data = robot.model.createData()
        self.correction = np.zeros(robot.nq)
        self.last_error = 0.0
        self.last_position_error = 0.0
        self.last_rotation_error = 0.0

    def reset(self) -> None:
        """Forget the warm start."""
        self.correction[:] = 0.0

    def solve(self, q_ref, offset_base, rotation_base=None) -> np.ndarray:
        """Joint positions [rad] placing the frame at its pose at ``q_ref`` moved by
        ``offset_base`` (3,) [m] (in the base frame) and, if given, turned by the rotation
        vector ``rotation_base`` (3,) [rad] (base frame) about the pivot's origin."""
        model, data, fid = self.robot.model, self._data, self._fid
        q_ref = finite_array("q_ref", q_ref, (model.nq,))
        offset = finite_array("offset_base", offset_base, (3,))
        pin.framesForwardKinematics(model, data, q_ref)
        target = pin.SE3(data.oMf[fid])
        if rotation_base is not None:
            turn = pin.exp3(finite_array("rotation_base", rotation_base, (3,)))
            pivot = data.oMf[self._pivot].translation
            target.rotation = turn @ target.rotation
            target.translation = pivot + turn @ (target.translation - pivot)
        target.translation = target.translation + offset
        q = q_ref + self.correction
        # the Jacobian's kinematics place the frame too (data.oMf[fid]): no second pass
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        cur = data.oMf[fid]
        position = target.translation - cur.translation
        rotation = pin.log3(target.rotation @ cur.rotation.T)
        err = np.concatenate([position, rotation])
        self.last_error = math.sqrt(float(err @ err))
        self.last_position_error = math.sqrt(float(position @ position))
        self.last_rotation_error = math.sqrt(float(rotation @ rotation))
        JJt = J @ J.T + self.damping**2 * _EYE6
        dq = J.T @ np.linalg.solve(JJt, err)
        correction = self.correction + dq
        if self.max_correction is not None:
            correction = np.clip(correction, -self.max_correction, self.max_correction)
        if self.within_limits:
            limits = self.robot.limits
            correction = np.clip(q_ref + correction, limits.lower, limits.upper) - q_ref
        self.correction = correction
        return q_ref + self.correction


__all__ = ["OffsetIK"]
