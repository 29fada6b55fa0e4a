"""The station: one or two arms, each a Zu7 with the FT 300-S and the massage hand, placed
around the massage table of a scene.

The seed paper's robot is a dual-arm one: its beat is two fists striking alternately. A
:class:`Station` holds its arms; each :class:`Arm` carries the scene as that arm sees it
(the same patient and table, its own ``robot_base``), so everything that takes a robot
and a scene works per arm unchanged.

Layouts (:data:`LAYOUTS`):

* ``"single"``: today's one arm on a pedestal on the patient's left, 0.36 m from the spine,
  reaching across to the right-side points (:func:`massage_opt.model.body.default_scene`).
* ``"dual"``: one arm on each side of the table, 0.55 m from the spine, 0.35 m above the
  table top, at the middle of the targets along the spine; each arm works the points of its
  own side (``shenshu_left`` for the left arm, ``shenshu`` for the right arm), so the arms
  never reach across each other. 0.55 m puts each arm's own-side points 0.42–0.50 m from
  its base, the distance at which the single arm reaches its points with margin; the test
  checks every own-side target with every tool by IK (joint margin >= 0.3 rad, away from
  singularities), as the single-arm scan does.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from massage_opt.errors import CollisionError, InvalidInput, UnknownName
from massage_opt.model.body import TABLE_HEIGHT, Scene, default_scene
from massage_opt.model.collision import MIN_DISTANCE, StationGeometry
from massage_opt.model.kinematics import solve_ik
from massage_opt.model.robot import HOME_PALM_ROTATION, Robot, load_robot

#: Suffix of a left-side (y < 0) acupoint's name (``massage_opt.model.body``).
LEFT = "_left"

# Dual layout: bases 0.55 m either side of the spine, 0.35 m above the table top.
_DUAL_X, _DUAL_Y, _DUAL_Z = 0.38, 0.55, TABLE_HEIGHT + 0.35
# Dual layout's rest pose: palm down, 0.30 m in front of the base, 0.15 m above it [m].
_DUAL_HOME = np.array([0.30, 0.0, 0.15])


@dataclass(frozen=True)
class Arm:
    """One arm of a station.

    Attributes:
        name: ``"left"`` (the patient's left, world y < 0) or ``"right"``.
        robot: The arm's Pinocchio models and limits.
        scene: The scene as this arm sees it: ``scene.robot_base`` is its base [m].
        side: -1 on the patient's left (y < 0), +1 on the right.
        home: The arm's rest configuration [rad], where its sessions start and end: the
            robot's ``q_home`` (palm 0.5 m in front of the base) for the single arm; in
            the dual layout, palm 0.30 m in front of the base (0.25 m apart from the other
            arm's, where 0.5 m would bring the hands within 2 cm of each other).
        reach: +1 if the arm works the points on its own side, -1 if it reaches across
            the body (the single-arm layout).
    """

    name: str
    robot: Robot
    scene: Scene
    side: int
    home: np.ndarray = field(repr=False)
    reach: int = 1

    @property
    def base(self) -> pin.SE3:
        """World pose of the arm's base."""
        return self.scene.robot_base

    def target(self, name: str) -> str:
        """The name of the point ``name`` on the side this arm works (``shenshu`` ->
        ``shenshu_left`` for an arm that works the left side)."""
        bare = name.removesuffix(LEFT)
        self.scene.target(bare)  # UnknownName with the known targets
        return bare + LEFT if self.side * self.reach < 0 else bare

    @property
    def mirror(self) -> float:
        """Sign of a lateral motion (the beat's tilt about the body axis) for this arm:
        +1 on the patient's left, where the problem files' single arm stands, -1 on the
        right (the motion mirrored, so that each hand tilts away from the other)."""
        return -float(self.side)


@dataclass(frozen=True)
class Station:
    """The arms of a massage cell around one patient.

    Attributes:
        arms: The arms, in a fixed order (the dual layout: left, right).
        layout: ``"single"`` or ``"dual"``.
    """

    arms: tuple[Arm, ...]
    layout: str

    def __post_init__(self) -> None:
        names = [a.name for a in self.arms]
        if not names or len(set(names)) != len(names):
            raise InvalidInput("arms", names, "one or more arms with distinct names")

    @property
    def n_arms(self) -> int:
        """Number of arms."""
        return len(self.arms)

    @property
    def scene(self) -> Scene:
        """The patient scene (the first arm's view of it)."""
        return self.arms[0].scene

    def arm(self, name: str) -> Arm:
        """The arm called ``name``; :class:`UnknownName` if there is none."""
        for a in self.arms:
            if a.name == name:
                return a
        raise UnknownName("arm", name, [a.name for a in self.arms])

    def __iter__(self) -> Iterator[Arm]:
        return iter(self.arms)

    def __len__(self) -> int:
        return len(self.arms)


def _dual_bases() -> dict[str, tuple[int, pin.SE3]]:
    def base(side: int) -> pin.SE3:
        # the base's x axis points across the table, towards the spine
        yaw = -side * math.pi / 2
        return pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, yaw),
                       np.array([_DUAL_X, side * _DUAL_Y, _DUAL_Z]))  # fmt: skip

    return {"left": (-1, base(-1)), "right": (1, base(1))}


#: The layouts :func:`load_station` knows, by number of arms.
LAYOUTS = {1: "single", 2: "dual"}


def load_station(
    arms: int = 2,
    *,
    robot: Robot | None = None,
    scene: Scene | None = None,
    bases: dict[str, pin.SE3] | None = None,
    min_distance: float = MIN_DISTANCE,
    **limits: Any,
) -> Station:
    """A station of ``arms`` Zu7 arms (1: the single-arm layout, 2: the dual layout),
    checked at rest: :func:`check_station`.

    Args:
        arms: 1 or 2.
        robot: The arm model, shared by every arm (default ``load_robot(**limits)``): the
            arms are identical, only their bases differ.
        scene: The patient scene (default :func:`default_scene`); its ``robot_base`` is the
            single arm's, each arm of the dual layout gets a copy with its own.
        bases: World poses of the dual layout's ``"left"`` / ``"right"`` bases instead of
            the default ones (another cell).
        min_distance: Least distance [m] the arms at rest must keep from each other, the
            table and the body.
        limits: ``velocity``, ``acceleration``, ``jerk`` for :func:`load_robot`.

    Raises:
        InvalidInput: ``arms`` is not 1 or 2, or ``bases`` names an unknown arm.
        CollisionError: The arms at rest come closer than ``min_distance`` (to each
            other, the table or the body), naming the pair and the distance.
    """
    if isinstance(arms, bool) or arms not in LAYOUTS:
        raise InvalidInput("arms", arms, "1 (single-arm layout) or 2 (dual-arm layout)")
    robot = load_robot(**limits) if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    if arms == 1:
        station = Station((Arm("left", robot, scene, -1, robot.q_home.copy(), reach=-1),),
                          LAYOUTS[1])  # fmt: skip
        check_station(station, min_distance)
        return station
    layout = _dual_bases()
    for name, base in (bases or {}).items():
        if name not in layout or not isinstance(base, pin.SE3):
            raise InvalidInput(f"bases[{name!r}]", base, "a pinocchio.SE3 for 'left' or 'right'")
        layout[name] = (layout[name][0], base)
    home = solve_ik(robot, pin.SE3(HOME_PALM_ROTATION, _DUAL_HOME), "palm", q0=robot.q_home,
                    restarts=0, position_tolerance=1e-10, rotation_tolerance=1e-10).q  # fmt: skip
    # each arm its own Robot (the models are shared): its q_home is the arm's rest pose,
    # which the planner's tool-yaw preference and the sessions start from
    arm_robot = dataclasses.replace(robot, q_home=home, data=robot.model.createData())
    out = tuple(
        Arm(name, arm_robot, dataclasses.replace(scene, robot_base=base), side, home.copy())
        for name, (side, base) in layout.items()
    )
    station = Station(out, LAYOUTS[2])
    check_station(station, min_distance)
    return station


def check_station(station: Station, min_distance: float = MIN_DISTANCE) -> None:
    """Check the arms at rest (each at its ``home``) against each other, the table and the
    body (:class:`~massage_opt.model.collision.StationGeometry`).

    Raises:
        CollisionError: Two geometries closer than ``min_distance`` [m]: the pair and the
            distance, e.g. ``left/Link_5 and right/fist are 1.2 cm apart``.
    """
    geometry = StationGeometry([(a.name, a.robot, a.base) for a in station.arms], station.scene)
    rest = geometry.distances([a.home for a in station.arms])
    for kind in ("arm_arm", "arm_table", "arm_body"):
        if getattr(rest, kind) < min_distance:
            raise CollisionError(rest.pairs[kind], getattr(rest, kind), min_distance, "at rest")


__all__ = ["LAYOUTS", "LEFT", "Arm", "Station", "check_station", "load_station"]
