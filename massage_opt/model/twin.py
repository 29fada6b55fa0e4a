"""The robot's forward kinematics as CasADi expressions, for optimisation, and its check
against Pinocchio.

:class:`CasadiKinematics` is built by reading the Pinocchio model (joint placements, joint
types and axes, frame placements), because the PyPI ``pin`` wheel has no
``pinocchio.casadi``. It holds no number of its own: change the URDF and the twin follows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from massage_opt.errors import ConfigurationError, InvalidInput, UnknownFrame
from massage_opt.model.kinematics import _configuration, frame_id, frame_jacobian, frame_pose
from massage_opt.model.robot import Robot


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _revolute(axis: np.ndarray, c, s):
    """Rotation by angle (cos c, sin s) about the unit ``axis`` (Rodrigues), exact for x/y/z."""
    k = _skew(axis)
    return ca.DM.eye(3) + s * ca.DM(k) + (1 - c) * ca.DM(k @ k)


_AXES = {
    "X": np.array([1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]),
}


class CasadiKinematics:
    """Forward kinematics of ``robot.model`` as CasADi expressions.

    Built by reading the Pinocchio model: for each joint its placement in the parent joint
    (``model.jointPlacements``), its type (revolute about x/y/z or an unaligned axis,
    unbounded revolute, prismatic along x/y/z or an unaligned axis) and axis; for each
    frame its parent joint and placement. Works with ``casadi.SX`` and ``casadi.MX``.

    Args:
        robot: The robot; ``robot.model`` (arm joints) is used unless ``model`` is given.
        model: Another Pinocchio model to mirror (e.g. ``robot.full_model``).
    """

    def __init__(self, robot: Robot, model: pin.Model | None = None) -> None:
        self.robot = robot
        self.model = model if model is not None else robot.model
        self._joints = [self._read_joint(i) for i in range(1, self.model.njoints)]
        self._functions: dict[str, ca.Function] = {}

    @property
    def nq(self) -> int:
        """Configuration size of the mirrored model."""
        return self.model.nq

    def _read_joint(self, i: int) -> tuple[str, np.ndarray, int, int, np.ndarray, np.ndarray]:
        joint = self.model.joints[i]
        short = joint.shortname()
        kind = short.removeprefix("JointModel")
        if kind in ("RX", "RY", "RZ"):
            kind, axis = "R", _AXES[kind[1]]
        elif kind in ("PX", "PY", "PZ"):
            kind, axis = "P", _AXES[kind[1]]
        elif kind in ("RUBX", "RUBY", "RUBZ"):
            kind, axis = "RUB", _AXES[kind[3]]
        elif kind == "RevoluteUnaligned":
            kind, axis = "R", np.array(joint.extract().axis, dtype=float)
        elif kind == "PrismaticUnaligned":
            kind, axis = "P", np.array(joint.extract().axis, dtype=float)
        else:
            raise NotImplementedError(f"joint {self.model.names[i]!r} of type {short}")
        placement = self.model.jointPlacements[i]
        return (
            kind,
            axis,
            int(self.model.parents[i]),
            int(joint.idx_q),
            np.array(placement.rotation),
            np.array(placement.translation),
        )

    def joint_poses(self, q) -> list[tuple[ca.GenericExpressionCommon, ...]]:
        """World pose (p (3x1), R (3x3)) of every joint frame, index 0 = universe."""
        if not isinstance(q, (ca.SX, ca.MX, ca.DM)):  # numbers: checked as for Pinocchio
            q = ca.DM(_configuration("q", q, self.nq))
        if q.shape != (self.nq, 1):
            raise ConfigurationError(
                "q", f"expression of shape {q.shape}", f"shape ({self.nq}, 1)"
            )
        # DM for numbers, SX/MX for symbols: the type follows q
        poses: list[tuple[Any, ...]] = [(ca.DM.zeros(3, 1), ca.DM.eye(3))]
        for kind, axis, parent, iq, rot, trans in self._joints:
            p_parent, r_parent = poses[parent]
            r = ca.mtimes(r_parent, ca.DM(rot))
            p = p_parent + ca.mtimes(r_parent, ca.DM(trans))
            if kind == "R":
                r = ca.mtimes(r, _revolute(axis, ca.cos(q[iq]), ca.sin(q[iq])))
            elif kind == "RUB":
                r = ca.mtimes(r, _revolute(axis, q[iq], q[iq + 1]))
            else:  # prismatic: translate along the axis, no rotation
                p = p + ca.mtimes(r, ca.DM(axis)) * q[iq]
            poses.append((p, r))
        return poses

    def frame_pose(self, q, frame: str):
        """Position p (3x1) [m] and rotation R (3x3) of ``frame`` in the base frame, as CasADi
        expressions of the symbol (or numeric vector) ``q`` (nq x 1) [rad]."""
        fid = self._frame_id(frame)
        f = self.model.frames[fid]
        p_joint, r_joint = self.joint_poses(q)[f.parentJoint]
        p = p_joint + ca.mtimes(r_joint, ca.DM(np.array(f.placement.translation)))
        r = ca.mtimes(r_joint, ca.DM(np.array(f.placement.rotation)))
        return p, r

    def frame_jacobian(self, q, frame: str):
        """Jacobian (6 x nq) of ``frame``, LOCAL_WORLD_ALIGNED like :func:`frame_jacobian`:
        the linear rows by AD of p, the angular rows from dR/dq_k R^T (a skew matrix)."""
        p, r = self.frame_pose(q, frame)
        jp = ca.jacobian(p, q)
        rows = []
        for k in range(self.nq):
            dr = ca.reshape(ca.jacobian(ca.vec(r), q)[:, k], 3, 3)
            s = ca.mtimes(dr, r.T)
            rows.append(ca.vertcat(s[2, 1], s[0, 2], s[1, 0]))
        return ca.vertcat(jp, ca.horzcat(*rows))

    def function(self, frame: str) -> ca.Function:
        """``casadi.Function("fk_<frame>", [q], [p, R])`` built on an SX symbol (cached)."""
        if frame not in self._functions:
            q = ca.SX.sym("q", self.nq)
            p, r = self.frame_pose(q, frame)
            self._functions[frame] = ca.Function(f"fk_{frame}", [q], [p, r], ["q"], ["p", "R"])
        return self._functions[frame]

    def _frame_id(self, frame: str) -> int:
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            raise UnknownFrame(str(frame), [f.name for f in self.model.frames])
        return self.model.getFrameId(frame)


@dataclass
class TwinCheck:
    """Agreement of :class:`CasadiKinematics` with Pinocchio (result of :func:`check_twin`).

    Attributes:
        samples: Number of random configurations compared.
        frames: Frames compared.
        max_position_error: Largest position difference [m].
        max_rotation_error: Largest rotation-matrix entry difference [-].
        max_jacobian_error: Largest entry difference of the AD Jacobian against Pinocchio's
            LOCAL_WORLD_ALIGNED frame Jacobian [m/rad or rad/rad].
        seconds: Wall-clock time of the check [s].
    """

    samples: int
    frames: tuple[str, ...]
    max_position_error: float
    max_rotation_error: float
    max_jacobian_error: float
    seconds: float


def check_twin(
    robot: Robot, samples: int = 1000, frames: tuple[str, ...] | None = None, seed: int = 0
) -> TwinCheck:
    """Compare the CasADi twin with Pinocchio on ``samples`` random configurations within the
    joint limits (Jacobians on at most 100 of them)."""
    t0 = time.perf_counter()
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InvalidInput("samples", samples, "an integer >= 1")
    frames = tuple(frames or (*robot.tool_frames, robot.sensor_frame, robot.flange_frame))
    for frame in frames:
        frame_id(robot, frame)
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.limits.lower, -np.pi)
    hi = np.minimum(robot.limits.upper, np.pi)
    qs = rng.uniform(lo, hi, (samples, robot.nq))
    twin = CasadiKinematics(robot)
    q_sym = ca.SX.sym("q", robot.nq)
    err_p = err_r = err_j = 0.0
    for frame in frames:
        p, r = twin.function(frame).map(samples)(qs.T)
        p, r = np.array(p), np.array(r)
        jac = ca.Function(f"jacobian_{frame}", [q_sym], [twin.frame_jacobian(q_sym, frame)])
        for k, q in enumerate(qs):
            pose = frame_pose(robot, q, frame)
            err_p = max(err_p, float(np.abs(p[:, k] - pose.translation).max()))
            err_r = max(err_r, float(np.abs(r[:, 3 * k : 3 * k + 3] - pose.rotation).max()))
            if k < 100:
                diff = np.array(jac(q)) - frame_jacobian(robot, q, frame)
                err_j = max(err_j, float(np.abs(diff).max()))
    return TwinCheck(samples, frames, err_p, err_r, err_j, time.perf_counter() - t0)


__all__ = ["CasadiKinematics", "TwinCheck", "check_twin"]
