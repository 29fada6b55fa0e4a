"""The robot: an arm with the FT 300-S sensor and the massage hand, as Pinocchio models.

:func:`load_robot` returns a :class:`Robot` for the JAKA Zu7 (default) or for an arm of
``example-robot-data`` (UR5, Panda) carrying the same sensor and hand. The combined URDF
(arm + sensor + hand) is the single source: Pinocchio and PyBullet both load that file.
"""

from __future__ import annotations

import functools
import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
import pinocchio as pin

from massage_opt._io import cache_folder, write_text_atomic
from massage_opt._validate import finite_array, positive
from massage_opt.errors import FileFormatError, InvalidInput, UnknownName
from massage_opt.model.assembly import FLANGE_LINK, HAND_URDF, ZU7_MASSAGE_URDF, mount_hand
from massage_opt.model.kinematics import solve_ik
from massage_opt.model.limits import JointLimits

logger = logging.getLogger(__name__)

KNOWN_ARMS = ("panda", "ur5", "zu7")

# Tool frames of the hand (massage_hand.urdf). z of each points along its pressing direction.
TOOL_FRAMES = ("palm", "fist", "thumb", "vibration_head", "knead")
SENSOR_FRAME = "ft_sensor"

# JAKA publishes no joint acceleration or jerk limits (docs/facts.md#zu7-arm): these are
# conservative defaults, used for every arm unless the caller overrides them.
DEFAULT_ACCELERATION = 10.0  # [rad/s^2]
DEFAULT_JERK = 100.0  # [rad/s^3]
# Zu7 joint speed limit, 180 deg/s on every joint (description and SDK manual).
ZU7_VELOCITY = 3.14  # [rad/s]

# Home pose of the palm in the robot base frame: 0.5 m in front of the base, palm facing
# straight down (rotation of pi about the base x axis: tool x = base x, tool z = -base z).
HOME_PALM_POSITION = np.array([0.50, 0.0, 0.15])  # [m]
HOME_PALM_ROTATION = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class _ArmSpec:
    urdf: Callable[[], Path]  # the arm's own URDF (or, for the Zu7, the committed combined one)
    flange_link: str
    seed: tuple[float, ...]  # elbow-up start for the home-pose IK [rad]
    drop_links: tuple[str, ...] = ()
    velocity: float | None = None  # overrides the URDF's velocity limits [rad/s]
    prebuilt: bool = False  # urdf() is already the combined arm + hand file


def _erd_share() -> Path:
    """``.../share`` folder of example-robot-data (the parent of its package folder)."""
    try:
        import importlib.metadata  # 45 ms, for another arm only (massage-opt info's start)

        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise FileFormatError("example-robot-data", "package not installed") from exc
    for f in files:
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts and str(f).endswith(".urdf"):
            located = Path(str(f.locate())).resolve()
            i = located.parts.index("example-robot-data")
            return Path(*located.parts[:i])
    raise FileFormatError("example-robot-data", "no robots/*.urdf in the installed package")


def _erd_urdf(rel: str) -> Callable[[], Path]:
    return lambda: _erd_share() / "example-robot-data" / "robots" / rel


_ARMS: dict[str, _ArmSpec] = {
    "zu7": _ArmSpec(
        urdf=lambda: ZU7_MASSAGE_URDF,
        flange_link="Link_6",
        seed=(-0.23, 1.34, -1.64, 1.88, 1.57, -1.80),
        velocity=ZU7_VELOCITY,
        prebuilt=True,
    ),
    "ur5": _ArmSpec(
        urdf=_erd_urdf("ur_description/urdf/ur5_robot.urdf"),
        flange_link="tool0",
        seed=(-0.22, -1.49, 1.91, -1.99, -1.57, -1.79),
    ),
    "panda": _ArmSpec(
        urdf=_erd_urdf("panda_description/urdf/panda.urdf"),
        flange_link="panda_link8",
        seed=(0.07, 0.11, -0.07, -2.39, 0.01, 2.50, -0.01),
        drop_links=("panda_hand",),  # the Franka gripper, replaced by the massage hand
    ),
}


@dataclass
class Robot:
    """An arm carrying the FT 300-S sensor and the massage hand.

    Attributes:
        name: Arm name (one of :data:`KNOWN_ARMS`).
        model: Pinocchio model of the ARM joints only (hand joints locked at their neutral
            position); its frames include every link of the arm, sensor and hand.
        data: Pinocchio data of ``model``.
        full_model: Pinocchio model with the hand joints too (``hand_joint_names``).
        urdf_path: The combined arm + sensor + hand URDF, which PyBullet loads.
        joint_names: Arm joint names, in model order.
        hand_joint_names: Actuated hand joints (vibration head [m], kneading thumb [rad]).
        tool_frames: Contact frames of the hand; z of each points into the body when pressing.
        sensor_frame: Frame of the FT 300-S measurement (tool-side face of the sensor).
        flange_frame: The arm's tool flange (z out of the flange).
        limits: Joint limits of the arm joints [rad, rad/s, rad/s^2, rad/s^3].
        q_home: Home configuration [rad]: palm facing straight down, 0.5 m in front of the
            base, 0.15 m above the base plane (:data:`HOME_PALM_POSITION`).
    """

    name: str
    model: pin.Model = field(repr=False)
    data: pin.Data = field(repr=False)
    full_model: pin.Model = field(repr=False)
    urdf_path: Path
    joint_names: tuple[str, ...]
    hand_joint_names: tuple[str, ...]
    tool_frames: tuple[str, ...]
    sensor_frame: str
    flange_frame: str
    limits: JointLimits
    q_home: np.ndarray = field(repr=False)

    @property
    def nq(self) -> int:
        """Number of arm joints (configuration size of ``model``)."""
        return self.model.nq

    @property
    def frames(self) -> tuple[str, ...]:
        """Names of every frame of ``model`` (links, joints, tool frames, sensor, flange)."""
        return tuple(f.name for f in self.model.frames)

    def full_configuration(
        self, q: np.ndarray, hand: dict[str, float] | None = None
    ) -> np.ndarray:
        """Configuration of ``full_model`` from arm joints ``q`` [rad] and hand joint values
        (name -> value [m or rad]; unnamed hand joints at 0)."""
        q = finite_array("q", q, (self.nq,))
        hand = dict(hand or {})
        unknown = set(hand) - set(self.hand_joint_names)
        if unknown:
            raise UnknownName("hand joint", sorted(unknown)[0], self.hand_joint_names)
        out = pin.neutral(self.full_model)
        for name, value in zip(self.joint_names, q, strict=True):
            out[self.full_model.idx_qs[self.full_model.getJointId(name)]] = value
        for name, value in hand.items():
            out[self.full_model.idx_qs[self.full_model.getJointId(name)]] = float(value)
        return out


def load_robot(
    arm: str = "zu7",
    *,
    velocity: float | np.ndarray | None = None,
    acceleration: float | np.ndarray | None = None,
    jerk: float | np.ndarray | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
) -> Robot:
    """Load an arm with the FT 300-S sensor and the massage hand mounted at its flange.

    Position limits come from the URDF. Velocity limits: 3.14 rad/s for the Zu7 (180 deg/s,
    the manufacturer's figure), the arm's URDF values for other arms. Acceleration and jerk:
    JAKA publishes none, so conservative defaults are used (:data:`DEFAULT_ACCELERATION`
    = 10 rad/s^2, :data:`DEFAULT_JERK` = 100 rad/s^3, for every arm); override them here or
    later with ``JointLimits.scaled``.

    Args:
        arm: One of :data:`KNOWN_ARMS` ("zu7" is the seed paper's robot).
        velocity: Joint speed limit [rad/s], a scalar or one per joint (default: see above).
        acceleration: Joint acceleration limit [rad/s^2], scalar or per joint.
        jerk: Joint jerk limit [rad/s^3], scalar or per joint.
        cache_dir: Where the combined URDF of an arm other than the Zu7 is written
            (default ``$MASSAGE_OPT_CACHE`` or ``~/.cache/massage_opt``, else a temp folder).

    Raises:
        UnknownName: ``arm`` is not one of :data:`KNOWN_ARMS`.
        InvalidInput: A limit is not positive and finite or has the wrong length.
    """
    if not isinstance(arm, str) or arm not in _ARMS:
        raise UnknownName("arm", str(arm), KNOWN_ARMS)
    spec = _ARMS[arm]
    path = spec.urdf() if spec.prebuilt else _combined_urdf(arm, spec, cache_dir)
    full_model = pin.buildModelFromUrdf(str(path))
    hand_joints = _movable_joints(HAND_URDF)
    lock = [full_model.getJointId(name) for name in hand_joints]
    model = pin.buildReducedModel(full_model, lock, pin.neutral(full_model))
    for name in (*TOOL_FRAMES, SENSOR_FRAME, FLANGE_LINK):
        if not model.existFrame(name):
            raise FileFormatError(path, f"frame {name!r} missing from the combined model")
    joint_names = tuple(model.names[1:])
    for i in range(1, model.njoints):
        if model.joints[i].nq != 1:
            raise FileFormatError(path, f"joint {model.names[i]!r} is not a 1-DOF joint")
    n = model.nq
    limits = JointLimits(
        lower=model.lowerPositionLimit.copy(),
        upper=model.upperPositionLimit.copy(),
        velocity=_limit("velocity", velocity, spec.velocity or model.velocityLimit.copy(), n),
        acceleration=_limit("acceleration", acceleration, DEFAULT_ACCELERATION, n),
        jerk=_limit("jerk", jerk, DEFAULT_JERK, n),
        names=joint_names,
    )
    robot = Robot(
        name=arm,
        model=model,
        data=model.createData(),
        full_model=full_model,
        urdf_path=Path(path),
        joint_names=joint_names,
        hand_joint_names=hand_joints,
        tool_frames=TOOL_FRAMES,
        sensor_frame=SENSOR_FRAME,
        flange_frame=FLANGE_LINK,
        limits=limits,
        q_home=np.array(spec.seed, dtype=float),  # replaced by the exact home pose below
    )
    robot.q_home = _home(robot, np.array(spec.seed))
    return robot


def _limit(name: str, value, default, n: int) -> np.ndarray:
    if value is None:
        value = default
    arr = finite_array(name, np.atleast_1d(np.asarray(value, dtype=float)))
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,):
        raise InvalidInput(name, arr.tolist(), f"a scalar or {n} values")
    for x in arr:
        positive(name, x)
    return arr


@functools.cache
def _movable_joints(path: Path) -> tuple[str, ...]:
    root = ET.parse(path).getroot()
    names = (cast(str, j.get("name")) for j in root.findall("joint") if j.get("type") != "fixed")
    return tuple(sorted(names))


def _combined_urdf(arm: str, spec: _ArmSpec, cache_dir) -> Path:
    text = mount_hand(
        spec.urdf(),
        spec.flange_link,
        package_dirs=[_erd_share()],
        drop_links=spec.drop_links,
        robot_name=f"{arm}_massage",
    )
    path = cache_folder(cache_dir) / f"{arm}_massage.urdf"
    if not (path.is_file() and path.read_text(encoding="utf-8") == text):
        write_text_atomic(path, text)
        logger.info("wrote combined URDF %s", path)
    return path


def _home(robot: Robot, seed: np.ndarray) -> np.ndarray:
    target = pin.SE3(HOME_PALM_ROTATION, HOME_PALM_POSITION)
    return solve_ik(
        robot,
        target,
        "palm",
        q0=seed,
        restarts=0,
        position_tolerance=1e-10,
        rotation_tolerance=1e-10,
    ).q


__all__ = [
    "DEFAULT_ACCELERATION",
    "DEFAULT_JERK",
    "HOME_PALM_POSITION",
    "HOME_PALM_ROTATION",
    "KNOWN_ARMS",
    "SENSOR_FRAME",
    "TOOL_FRAMES",
    "Robot",
    "ZU7_VELOCITY",
    "load_robot",
]
