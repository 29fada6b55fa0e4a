"""The PyBullet world of the paper's experiment: one or more arms with their hands, the
mannequin's soft tissue on its table, each arm's wrist F/T sensor and the force plate.

* Each robot is the combined arm + FT 300-S + hand URDF (``robot.urdf_path``). The first
  arm's base is ``scene.robot_base``; a dual-arm station adds the others with their own
  base poses (``more_arms``), each an :class:`ArmHandle` with its own joints, wrist sensor,
  command interpolation and vibration module. The arms' bodies collide with each other
  (PyBullet's default): two arms over one patient must not pass through each other.
* An arm is position controlled: each control period :meth:`ArmHandle.command` gives the
  state to reach at the end of the period, and the world interpolates it (cubic Hermite on
  position and velocity) at the physics rate -- holding a target for 8 ms and then jumping
  makes the wrist sensor ring (docs/measurements.md#pybullet).
* Each arm's link masses are scaled to the Zu7's 22 kg (the description's inertials sum to
  about 92 kg, docs/facts.md#zu7-arm), and its joint servos are stiff.
* The hand's ``vibration_joint`` is driven as a joint: :meth:`ArmHandle.vibrate` switches a
  sinusoid of the given frequency and amplitude on or off. Switching on fades the
  amplitude in over one vibration period, and switching off fades it out (a real motor
  spins up and coasts down): a joint target that jumps from ``A sin(wt)`` to 0 in one
  physics step knocks the head into the tissue and reads as a single ~90 N wrist sample,
  and one that starts at full amplitude starts at the full head speed ``A w`` (a single
  wrist sample 17 N off at the press-like vibrate's start).
* The tissue (:class:`massage_opt.sim.tissue.TissueLayer`) covers ``tissue_bounds``;
  there is no other collision geometry on the patient side (the table is drawn only). The
  force plate under it reads the sum of every hand's force.
* What :class:`World` offers for one arm (``command``, ``wrist``, ``frame_pose``...) is the
  first arm's, so single-arm code does not change.

Physics runs at ``physics_rate`` (>= 1 kHz).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model.body import Scene
from massage_opt.model.robot import Robot
from massage_opt.sim.display import require_display
from massage_opt.sim.sensors import ForcePlate, ForceSample, WristSensor
from massage_opt.sim.skin import SkinSurface, hand_probes
from massage_opt.sim.tissue import TissueLayer, TissueModel
from massage_opt.units import SERVO_PERIOD

log = logging.getLogger(__name__)

ARM_MASS = 22.0  # [kg] Zu7 datasheet (docs/facts.md#zu7-arm)
SERVO_FORCE = 2000.0  # [N*m] stiff position servo
POSITION_GAIN = 0.4
VELOCITY_GAIN = 1.0
VIBRATION_AMPLITUDE = 0.0018  # [m] inside the joint's +-2 mm range
VIBRATION_FREQUENCY = 7.49  # [Hz] expert Table I
HAND_FORCE = 200.0  # [N] hand joint servos (the vibration head's drive)
GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2] world
PEDESTAL_RADIUS = 0.08  # [m] drawn under each arm's base in the GUI
#: The wrist sensor's bias is the mean of this long of readings [s] (50 samples at 100 Hz):
#: the zero's error is the noise over the square root of the samples, per axis. Over 0.1 s
#: (10 samples of 0.1 N noise, 0.03 N) the shipped press's zero was 0.073 N off along the
#: normal, and the loop pressed that much less than it read.
TARE_AVERAGE = 0.5
#: The tissue models :class:`World` offers: a grid of PyBullet skin patches the hands
#: collide with (:class:`~massage_opt.sim.tissue.TissueLayer`), or the scene's analytic
#: skin pressed by each hand's probes (:class:`~massage_opt.sim.skin.SkinSurface`).
TISSUE_MODELS = ("patches", "surface")
#: The tissue model a simulation uses unless told: the analytic skin, the same region law
#: as the patches without a grid to ride over, and three to ten times faster (the patch
#: layer stays as the validated reference: tests/test_skin.py).
DEFAULT_TISSUE = "surface"


@dataclass
class ArmStep:
    """What one arm did over a control period.

    Attributes:
        name: The arm's name.
        q: Measured joint positions (n,) [rad].
        dq: Measured joint velocities (n,) [rad/s].
        wrist: That arm's wrist sensor's held sample (world axes, bias removed).
        contact: Norm of that arm's exact hand-tissue contact force at the end of the
            period [N] (diagnostic).
    """

    name: str
    q: np.ndarray
    dq: np.ndarray
    wrist: ForceSample
    contact: float


@dataclass
class StepResult:
    """What one control period of the world produced.

    ``q``, ``dq`` and ``wrist`` are the first arm's (as ``arms[0]``), for single-arm code.

    Attributes:
        t: Time at the end of the period [s].
        q: Measured joint positions of the first arm (n,) [rad].
        dq: Measured joint velocities of the first arm (n,) [rad/s].
        wrist: The first arm's wrist sensor's held sample (world axes, bias removed).
        plate: Force plate reading [N] (mean over the period; every hand's force).
        true_contact: Exact total tissue force at the end of the period [N] (diagnostic).
        arms: Every arm's state, in :attr:`World.arms` order (the first included).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    wrist: ForceSample
    plate: float
    true_contact: float
    arms: tuple[ArmStep, ...]


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the C-level stdout (file descriptor 1) for the duration: PyBullet prints
    from C, which Python's sys.stdout redirection cannot catch, and library code must not
    print (the CLI's output would be polluted)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout: nothing to hide
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _payload_mass(urdf_path, sensor_link: str) -> float:
    """Mass [kg] of the links below ``sensor_link`` in the URDF (the sensor's payload)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(str(urdf_path)).getroot()
    children: dict[str, list[str]] = {}
    # a URDF <joint> has <parent link=...> and <child link=...>, a <mass> its value
    for joint in root.iter("joint"):
        children.setdefault(
            cast(str, cast(ET.Element, joint.find("parent")).get("link")), []
        ).append(cast(str, cast(ET.Element, joint.find("child")).get("link")))
    mass = {}
    for link in root.iter("link"):
        m = link.find("inertial/mass")
        mass[link.get("name")] = float(cast(str, m.get("value"))) if m is not None else 0.0
    total, stack = 0.0, [sensor_link]
    while stack:
        name = stack.pop()
        total += mass.get(name, 0.0)
        stack.extend(children.get(name, []))
    return total


def _quat(rotation: np.ndarray) -> list[float]:
    q = pin.Quaternion(rotation)
    return [q.x, q.y, q.z, q.w]


def _arm_specs(
    more_arms: Sequence[tuple[str, Robot, pin.SE3, np.ndarray | None]],
) -> list[tuple[str, Robot, pin.SE3, np.ndarray | None]]:
    """``more_arms`` checked: each a (name, robot, base pose, q0 or None) tuple."""
    out = []
    for i, entry in enumerate(more_arms):
        try:
            name, robot, base, q0 = entry
        except (TypeError, ValueError):
            raise InvalidInput(f"more_arms[{i}]", entry, "(name, robot, base SE3, q0)") from None
        if not isinstance(base, pin.SE3):
            raise InvalidInput(f"more_arms[{i}] base", base, "a pinocchio.SE3 world pose")
        out.append((name, robot, base, q0))
    return out


class ArmHandle:
    """One arm of the world: its PyBullet body, joints, wrist sensor, command interpolation
    and vibration module. Made by :class:`World` (``World.arms``, ``World.arm(name)``).

    Args:
        world: The world the arm lives in (its client, clock and tissue).
        name: The arm's name (unique in the world).
        robot: :class:`massage_opt.model.robot.Robot`.
        base: World pose of the arm's base (translation [m]).
        q0: Initial configuration [rad] (default ``robot.q_home``).
        seed: Seed of the arm's wrist sensor noise.

    Attributes:
        name: The arm's name.
        robot: Its robot model.
        base: World pose of its base.
        body: PyBullet body id.
        arm_joints: PyBullet indices of the arm joints, in ``robot.joint_names`` order.
        hand_joints: PyBullet indices of the hand's movable joints by name.
        payload_mass: Mass below the wrist sensor [kg] (sensor and hand).
        wrist: Its FT 300-S.
    """

    def __init__(
        self,
        world: World,
        name: str,
        robot: Robot,
        base: pin.SE3,
        q0: np.ndarray | None,
        seed: int,
    ) -> None:
        p, cid = world._p, world.client
        self._world = world
        self._p, self._client = p, cid
        self.name = name
        self.robot = robot
        self.base = pin.SE3(base)  # a copy: the caller's pose may change afterwards
        with _quiet_stdout():  # PyBullet's C code prints its URDF merges
            self.body = p.loadURDF(
                str(robot.urdf_path),
                list(base.translation),
                _quat(base.rotation),
                useFixedBase=True,
                flags=p.URDF_MERGE_FIXED_LINKS,
                physicsClientId=cid,
            )
        self._index_joints()
        self._scale_arm_mass()
        n = len(self.arm_joints)
        label = "q0" if not world.arms else f"q0 of arm {name!r}"
        q_init = robot.q_home if q0 is None else finite_array(label, q0, (n,))
        for j, qi in zip(self.arm_joints, q_init, strict=True):
            p.resetJointState(self.body, j, float(qi), 0.0, physicsClientId=cid)
        self._q_from = np.array(q_init, float)
        self._dq_from = np.zeros(n)
        self._q_to = self._q_from.copy()
        self._dq_to = np.zeros(n)
        self._q_now, self._dq_now = self._q_from, self._dq_from  # interpolated, this substep
        # constant servo settings, built once (step() sends them every physics step)
        self._forces = [SERVO_FORCE] * n
        self._kp = [POSITION_GAIN] * n
        self._kd = [VELOCITY_GAIN] * n
        self._vib_joint = self.hand_joints.get("vibration_joint")
        self.wrist = WristSensor(seed=seed)
        self._vib_on = False
        self._vib_sent: tuple[float, float] | None = None  # the joint's last target, rate
        self._vib_frequency = VIBRATION_FREQUENCY
        self._vib_amplitude = VIBRATION_AMPLITUDE
        self._vib_amp_from, self._vib_amp_t0 = VIBRATION_AMPLITUDE, -math.inf
        self._vib_t0 = 0.0
        self._vib_off_at: float | None = None  # start of the fade-out [s] (None: no fade)
        self._vib_on_at = -math.inf  # start of the fade-in [s]

    def __repr__(self) -> str:
        return f"ArmHandle({self.name!r}, {self.robot.name!r}, body={self.body})"

    # -- set-up helpers ------------------------------------------------------------------------
    def _index_joints(self) -> None:
        p, cid = self._p, self._client
        by_name = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=cid)):
            info = p.getJointInfo(self.body, j, physicsClientId=cid)
            by_name[info[1].decode()] = j
        try:
            self.arm_joints = [by_name[n] for n in self.robot.joint_names]
        except KeyError as exc:
            raise UnknownName("joint", str(exc.args[0]), by_name) from None
        self.hand_joints = {n: by_name[n] for n in self.robot.hand_joint_names if n in by_name}
        for j in self.hand_joints.values():
            p.setJointMotorControl2(
                self.body,
                j,
                p.POSITION_CONTROL,
                targetPosition=0.0,
                force=HAND_FORCE,
                positionGain=0.5,
                velocityGain=1.0,
                physicsClientId=cid,
            )
        self._fk_data = self.robot.model.createData()  # its own: two arms may share a Robot
        self._sensor_fid = self.robot.model.getFrameId(self.robot.sensor_frame)
        if self._sensor_fid >= len(self.robot.model.frames):
            raise UnknownName(
                "frame", self.robot.sensor_frame, [f.name for f in self.robot.model.frames]
            )
        self.payload_mass = _payload_mass(self.robot.urdf_path, self.robot.sensor_frame)

    def _scale_arm_mass(self) -> None:
        p, cid = self._p, self._client
        # the last arm link carries the merged sensor and hand: leave its mass alone
        arm_links = sorted(self.arm_joints)[:-1]
        masses = [p.getDynamicsInfo(self.body, j, physicsClientId=cid)[0] for j in arm_links]
        last = p.getDynamicsInfo(self.body, sorted(self.arm_joints)[-1], physicsClientId=cid)[0]
        total = sum(masses) + max(last - self.payload_mass, 0.0)
        if total <= 0:
            return
        factor = ARM_MASS / total
        for j, m in zip(arm_links, masses, strict=True):
            inertia = p.getDynamicsInfo(self.body, j, physicsClientId=cid)[2]
            p.changeDynamics(
                self.body,
                j,
                mass=m * factor,
                localInertiaDiagonal=[i * factor for i in inertia],
                physicsClientId=cid,
            )

    # -- reading -------------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured arm joint positions [rad] and velocities [rad/s]."""
        s = self._p.getJointStates(self.body, self.arm_joints, physicsClientId=self._client)
        return np.array([x[0] for x in s]), np.array([x[1] for x in s])

    def frame_pose(self, frame: str, q: np.ndarray | None = None) -> pin.SE3:
        """World pose of a robot frame (tool, sensor...) at the measured (or given) arm
        configuration, by Pinocchio forward kinematics from this arm's base."""
        model, data = self.robot.model, self._fk_data
        fid = model.getFrameId(frame)
        if fid >= len(model.frames):
            raise UnknownName("frame", frame, [f.name for f in model.frames])
        q = self.joint_state()[0] if q is None else q
        pin.framesForwardKinematics(model, data, q)
        return self.base * data.oMf[fid]

    def contact_force(self) -> np.ndarray:
        """Total force the patient exerts on this arm, world axes (3,) [N]: the tissue's
        force on its hand (normal and friction)."""
        return np.array(self._contact_xyz())

    def _contact_xyz(self) -> tuple[float, float, float]:
        return self._world.tissue.contact_force(self.body)

    def _raw_wrist(
        self, q: np.ndarray, ddq: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """True force through the FT 300-S in its own frame, and its rotation to world.

        The robot is loaded with its fixed links merged (three times faster), so the
        sensor's reading is rebuilt from what passes through it: the contact forces on the
        hand and the inertia of the payload below the sensor, ``m (a - g)`` with ``a`` the
        sensor origin's acceleration (Pinocchio, from the interpolated joint motion). The
        weight part is constant in world axes and goes with the bias.
        """
        model, data = self.robot.model, self._fk_data
        pin.forwardKinematics(model, data, q, dq, ddq)
        pin.updateFramePlacements(model, data)
        acc = pin.getFrameClassicalAcceleration(
            model, data, self._sensor_fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).linear
        rot = self.base.rotation @ data.oMf[self._sensor_fid].rotation
        acc_world = self.base.rotation @ acc
        # force on the payload from the sensor = m a - m g - F_contact; the sensor reports
        # the force the tool side exerts on it, i.e. the opposite
        force_world = self.contact_force() - self.payload_mass * (acc_world - GRAVITY)
        return rot.T @ force_world, rot

    # -- commanding ----------------------------------------------------------------------------
    def command(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Arm state [rad, rad/s] to reach at the end of the next control period."""
        n = len(self.arm_joints)
        self._q_to = finite_array("q", q, (n,)).copy()
        self._dq_to = np.zeros(n) if dq is None else finite_array("dq", dq, (n,)).copy()

    def vibrate(
        self, on: bool, frequency: float | None = None, amplitude: float | None = None
    ) -> None:
        """Switch the vibration module on/off; frequency [Hz], amplitude [m] (<= 2 mm)."""
        if frequency is not None:
            self._vib_frequency = positive("frequency", frequency)
        t = self._world.t
        if amplitude is not None:
            a = positive("amplitude", amplitude)
            if a > 0.002:
                raise InvalidInput("amplitude", amplitude, "<= 0.002 m (vibration_joint range)")
            # a new stroke is reached over one control period, not in one physics step:
            # a step in the head's target is an impulse the wrist sensor reads
            self._vib_amp_from = self._amplitude(t)
            self._vib_amp_t0 = t
            self._vib_amplitude = a
        if on and not self._vib_on:
            level = self._fade(t)
            if self._vib_off_at is None or level <= 0.0:
                self._vib_t0 = t  # a fresh start (a fade in progress keeps its phase)
            # fade in from the level the head is at (0, or part-way through a fade-out)
            s0 = math.acos(1.0 - 2.0 * min(max(level, 0.0), 1.0)) / math.pi
            self._vib_on_at = t - s0 / self._vib_frequency
            self._vib_off_at = None
        elif not on and self._vib_on:
            self._vib_off_at = t  # fade out over one vibration period
        self._vib_on = bool(on)

    @property
    def vibrating(self) -> bool:
        """Whether the vibration module is switched on (after switch-off its amplitude still
        fades out over one vibration period)."""
        return self._vib_on

    def _fade(self, t: float) -> float:
        """Amplitude factor [-] of the vibration at time ``t`` [s]: a raised cosine from 0
        to 1 over one vibration period after switch-on, then 1; from 1 to 0 over one
        period after switch-off, then 0."""
        if self._vib_on:
            s = (t - self._vib_on_at) * self._vib_frequency
            return 0.5 * (1.0 - math.cos(math.pi * s)) if s < 1.0 else 1.0
        if self._vib_off_at is None:
            return 0.0
        s = (t - self._vib_off_at) * self._vib_frequency
        return 0.5 * (1.0 + math.cos(math.pi * s)) if s < 1.0 else 0.0

    def _amplitude(self, t: float) -> float:
        """The head's stroke [m] at time ``t`` [s]: linear over one control period from
        the previous stroke to the last one asked for."""
        s = (t - self._vib_amp_t0) / self._world.control_period
        if s >= 1.0:
            return self._vib_amplitude
        return self._vib_amp_from + max(s, 0.0) * (self._vib_amplitude - self._vib_amp_from)

    def _vibration_target(self, t: float) -> tuple[float, float]:
        """Vibration joint target position [m] and velocity [m/s] at time ``t`` [s]."""
        fade = self._fade(t)
        if fade <= 0.0:
            return 0.0, 0.0
        w = 2 * math.pi * self._vib_frequency
        tv = t - self._vib_t0
        a = self._amplitude(t)
        target = fade * a * math.sin(w * tv)
        rate = fade * a * w * math.cos(w * tv)
        ramp = self._world.control_period
        if t - self._vib_amp_t0 < ramp:  # d(stroke)/dt of the ramp to a new stroke
            rate += fade * (self._vib_amplitude - self._vib_amp_from) / ramp * math.sin(w * tv)
        if not self._vib_on:  # d(fade)/dt of the raised cosine
            assert self._vib_off_at is not None  # off with fade > 0: fading out since then
            s = (t - self._vib_off_at) * self._vib_frequency
            dfade = -0.5 * math.pi * self._vib_frequency * math.sin(math.pi * s)
            rate += dfade * a * math.sin(w * tv)
        elif (t - self._vib_on_at) * self._vib_frequency < 1.0:  # fading in
            s = (t - self._vib_on_at) * self._vib_frequency
            dfade = 0.5 * math.pi * self._vib_frequency * math.sin(math.pi * s)
            rate += dfade * a * math.sin(w * tv)
        return target, rate

    # -- one physics step (called by World.step) -------------------------------------------------
    def _interpolate(self, weights: np.ndarray) -> None:
        """The period's servo targets at every physics step at once: the cubic Hermite
        ``weights`` (substeps, 8) (:func:`_hermite`) applied to the period's two commands."""
        ends = np.stack([self._q_from, self._dq_from, self._q_to, self._dq_to])  # (4, n)
        self._q_steps = weights[:, :4] @ ends
        self._dq_steps = weights[:, 4:] @ ends
        self._q_lists, self._dq_lists = self._q_steps.tolist(), self._dq_steps.tolist()

    def _drive(self, k: int, t_next: float) -> None:
        """Send the servo targets for physics step ``k`` of the period (ending at ``t_next``
        [s]): the period's interpolated commands (:meth:`_interpolate`), and the vibration
        joint's target."""
        p, cid = self._p, self._client
        self._q_now, self._dq_now = self._q_steps[k], self._dq_steps[k]
        p.setJointMotorControlArray(
            self.body,
            self.arm_joints,
            p.POSITION_CONTROL,
            targetPositions=self._q_lists[k],
            targetVelocities=self._dq_lists[k],
            forces=self._forces,
            positionGains=self._kp,
            velocityGains=self._kd,
            physicsClientId=cid,
        )
        if self._vib_joint is not None:
            target, rate = self._vibration_target(t_next)
            if (target, rate) == self._vib_sent:  # PyBullet keeps the motor's last target
                return
            self._vib_sent = (target, rate)
            p.setJointMotorControl2(
                self.body,
                self._vib_joint,
                p.POSITION_CONTROL,
                targetPosition=target,
                targetVelocity=rate,
                force=HAND_FORCE,
                positionGain=0.5,
                velocityGain=1.0,
                physicsClientId=cid,
            )

    def _sense(self, t: float, s: float, period: float) -> None:
        """Feed the wrist sensor at time ``t`` [s], fraction ``s`` [-] through the control
        ``period`` [s], if a sample is due (reading the simulator costs)."""
        if not self.wrist.due(t):
            return
        q0, dq0, q1, dq1 = self._q_from, self._dq_from, self._q_to, self._dq_to
        T = period
        ddq = ((12 * s - 6) * (q0 - q1) / T + (6 * s - 4) * dq0 + (6 * s - 2) * dq1) / T
        raw, rot = self._raw_wrist(self._q_now, ddq, self._dq_now)
        self.wrist.update(t, raw, rot)

    def _finish(self) -> ArmStep:
        """Close the period: the target is reached and held without a new command."""
        self._q_from, self._dq_from = self._q_to, self._dq_to
        q, dq = self.joint_state()
        return ArmStep(self.name, q, dq, self.wrist.sample, math.hypot(*self._contact_xyz()))


def _hermite(s: float, period: float) -> tuple[float, ...]:
    """Cubic Hermite weights at fraction ``s`` [-] of a ``period`` [s]: position
    ``q = h0 q0 + h1 dq0 + h2 q1 + h3 dq1`` and velocity ``dq = h4 q0 + ... + h7 dq1``
    between the states (q0, dq0) and (q1, dq1) at the period's ends."""
    T = period
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    dh00, dh10 = (6 * s**2 - 6 * s) / T, 3 * s**2 - 4 * s + 1
    dh01, dh11 = (-6 * s**2 + 6 * s) / T, 3 * s**2 - 2 * s
    return (h00, h10 * T, h01, h11 * T, dh00, dh10, dh01, dh11)


class World:
    """Robots, tissue and sensors in a PyBullet client.

    The first arm stands at ``scene.robot_base``; ``more_arms`` adds others (a dual-arm
    station). The single-arm API (``command``, ``wrist``, ``frame_pose``, ``body``...) is the
    first arm's; :attr:`arms` and :meth:`arm` reach every arm.

    Args:
        robot: :class:`massage_opt.model.robot.Robot` of the first arm.
        scene: :class:`massage_opt.model.body.Scene`.
        gui: Open the PyBullet GUI instead of DIRECT.
        physics_rate: Physics steps per second [Hz] (>= 1000).
        control_period: Period of :meth:`step` [s] (a multiple of the physics step).
        tissue_bounds: ((x_min, x_max), (y_min, y_max)) world area [m] the tissue covers;
            default: a 0.2 m square around the scene's first target.
        patch_size: Tissue grid spacing [m] (the patch model's).
        tissue: The tissue model, one of :data:`TISSUE_MODELS` (default :data:`DEFAULT_TISSUE`,
            the analytic skin).
        q0: Initial configuration of the first arm [rad] (default ``robot.q_home``).
        seed: Seed of the sensor noise (the first arm's wrist ``seed``, the plate
            ``seed + 1``, arm ``i``'s wrist ``seed + 2 i``).
        more_arms: The other arms, each ``(name, robot, base, q0)``: its name, its
            :class:`~massage_opt.model.robot.Robot`, the world pose of its base and its
            initial configuration [rad] (None: ``robot.q_home``).
        first_arm_name: Name of the first arm.

    Raises:
        InvalidInput: A bad rate or period, a malformed arm entry, or two arms of one name.
        UnknownName: ``tissue`` is not one of :data:`TISSUE_MODELS`.
    """

    def __init__(
        self,
        robot: Robot,
        scene: Scene,
        gui: bool = False,
        physics_rate: float = 1000.0,
        *,
        control_period: float = SERVO_PERIOD,
        tissue_bounds: tuple[tuple[float, float], tuple[float, float]] | None = None,
        patch_size: float = 0.03,
        tissue: str = DEFAULT_TISSUE,
        q0: np.ndarray | None = None,
        seed: int = 0,
        more_arms: Sequence[tuple[str, Robot, pin.SE3, np.ndarray | None]] = (),
        first_arm_name: str = "arm",
    ) -> None:
        import pybullet as p

        if tissue not in TISSUE_MODELS:
            raise UnknownName("tissue model", tissue, TISSUE_MODELS)
        self._p = p
        rate = positive("physics_rate", physics_rate)
        if rate < 1000.0:
            raise InvalidInput("physics_rate", physics_rate, ">= 1000 Hz (stable tissue contact)")
        self.physics_dt = 1.0 / rate
        self.control_period = positive("control_period", control_period)
        sub = self.control_period / self.physics_dt
        if abs(sub - round(sub)) > 1e-6:
            raise InvalidInput(
                "control_period",
                control_period,
                f"a multiple of the physics step {self.physics_dt} s",
            )
        self.substeps = int(round(sub))
        # the interpolation weights are the same every period: computed once
        self._hermite = np.array([
            _hermite(k / self.substeps, self.control_period) for k in range(1, self.substeps + 1)
        ])  # fmt: skip
        specs = [(first_arm_name, robot, scene.robot_base, q0), *_arm_specs(more_arms)]
        names = [s[0] for s in specs]
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise InvalidInput("arm names", names, "unique non-empty strings")
        self.scene = scene
        if gui:
            require_display()  # else PyBullet exit(1)s: "cannot connect to X server"
        with _quiet_stdout():  # PyBullet's C code prints its build time
            self.client = p.connect(p.GUI if gui else p.DIRECT)
        cid = self.client
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt,
            numSubSteps=0,
            numSolverIterations=10,
            physicsClientId=cid,
        )
        self.t = 0.0
        self.arms: list[ArmHandle] = []
        try:  # a bad q0 or URDF must not leave the client connected
            for i, (name, arm_robot, base, arm_q0) in enumerate(specs):
                self.arms.append(ArmHandle(self, name, arm_robot, base, arm_q0, seed + 2 * i))
            if tissue_bounds is None:
                target = next(iter(scene.targets.values())).position
                tissue_bounds = (
                    (target[0] - 0.1, target[0] + 0.1),
                    (target[1] - 0.1, target[1] + 0.1),
                )
            self.tissue: TissueModel
            if tissue == "surface":
                hands = tuple(hand_probes(arm) for arm in self.arms)
                self.tissue = SkinSurface(cid, scene, hands, self.physics_dt)
            else:
                self.tissue = TissueLayer(
                    cid, scene, tissue_bounds[0], tissue_bounds[1], patch_size=patch_size
                )
        except BaseException:
            self.close()
            raise
        self._by_name = {a.name: a for a in self.arms}
        if gui:
            self._draw_station()
        self.plate = ForcePlate(seed=seed + 1)
        self._body_offset = np.zeros(3)
        self.last: StepResult | None = None  # the latest step's result

    def _draw_station(self) -> None:
        """Draw (no collision) the table and a pedestal under each arm's base."""
        p, cid = self._p, self.client
        h = self.scene.table_height
        (cx, cy), (hx, hy) = self.scene.table_center, self.scene.table_half_extents
        vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[hx, hy, h / 2],
            rgbaColor=[0.6, 0.6, 0.65, 1],
            physicsClientId=cid,
        )
        p.createMultiBody(0, -1, vis, [cx, cy, h / 2], physicsClientId=cid)
        for arm in self.arms:
            x, y, z = arm.base.translation
            if z <= 0.0:  # a base on the floor needs none
                continue
            vis = p.createVisualShape(
                p.GEOM_CYLINDER,
                radius=PEDESTAL_RADIUS,
                length=z,
                rgbaColor=[0.35, 0.35, 0.4, 1],
                physicsClientId=cid,
            )
            p.createMultiBody(0, -1, vis, [x, y, z / 2], physicsClientId=cid)

    # -- the arms ------------------------------------------------------------------------------
    def arm(self, name: str) -> ArmHandle:
        """The arm called ``name``; :class:`UnknownName` if there is none."""
        try:
            return self._by_name[name]
        except KeyError:
            raise UnknownName("arm", name, self._by_name) from None

    # The first arm's parts, as a single-arm world had them.
    robot = property(lambda self: self.arms[0].robot, doc="The first arm's robot.")
    body = property(lambda self: self.arms[0].body, doc="The first arm's PyBullet body id.")
    arm_joints = property(
        lambda self: self.arms[0].arm_joints, doc="The first arm's PyBullet joint indices."
    )
    hand_joints = property(
        lambda self: self.arms[0].hand_joints, doc="The first arm's hand joint indices by name."
    )
    payload_mass = property(
        lambda self: self.arms[0].payload_mass, doc="Mass below the first arm's sensor [kg]."
    )

    @property
    def wrist(self) -> WristSensor:
        """The first arm's wrist sensor (the faults poke it; it may be replaced)."""
        return self.arms[0].wrist

    @wrist.setter
    def wrist(self, sensor: WristSensor) -> None:
        self.arms[0].wrist = sensor

    @property
    def vibrating(self) -> bool:
        """Whether the first arm's vibration module is switched on."""
        return self.arms[0].vibrating

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The first arm's measured joint positions [rad] and velocities [rad/s]."""
        return self.arms[0].joint_state()

    def frame_pose(self, frame: str, q: np.ndarray | None = None) -> pin.SE3:
        """World pose of a frame of the first arm (:meth:`ArmHandle.frame_pose`)."""
        return self.arms[0].frame_pose(frame, q)

    def contact_force(self) -> np.ndarray:
        """Force the patient exerts on the first arm's hand, world axes (3,) [N]."""
        return self.arms[0].contact_force()

    def command(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """The first arm's state [rad, rad/s] to reach at the end of the next period."""
        self.arms[0].command(q, dq)

    def vibrate(
        self, on: bool, frequency: float | None = None, amplitude: float | None = None
    ) -> None:
        """Switch the first arm's vibration module (:meth:`ArmHandle.vibrate`)."""
        self.arms[0].vibrate(on, frequency, amplitude)

    # -- stepping ------------------------------------------------------------------------------
    def step(self) -> StepResult:
        """Advance one control period (``substeps`` physics steps) with every arm and read
        the sensors: each arm follows its own command, the tissue and the physics step once
        per physics step."""
        p, cid = self._p, self.client
        arms, tissue, plate = self.arms, self.tissue, self.plate
        T, dt = self.control_period, self.physics_dt
        for arm in arms:
            arm._interpolate(self._hermite)
        for k in range(1, self.substeps + 1):
            for arm in arms:
                arm._drive(k - 1, self.t + dt)
            tissue.step()
            p.stepSimulation(physicsClientId=cid)
            self.t += dt
            # the patches' force as applied for the step just taken (the state read before it)
            plate.accumulate(tissue.plate_force)
            s = k / self.substeps
            for arm in arms:
                arm._sense(self.t, s, T)
        steps = tuple(arm._finish() for arm in arms)
        first = steps[0]
        reading = plate.read(self.t)
        self.last = StepResult(
            self.t, first.q, first.dq, first.wrist, reading, tissue.plate_force, steps
        )
        return self.last

    def tare(self, settle: float = 0.2, average: float = TARE_AVERAGE) -> None:
        """Hold the current commands for ``settle`` [s], then take every wrist sensor's bias
        over ``average`` [s] (out of contact, as before a real session)."""
        for _ in range(int(round(settle / self.control_period))):
            self.step()
        for arm in self.arms:
            arm.wrist._bias, arm.wrist._bias_samples = None, []
        for _ in range(max(1, int(round(average / self.control_period)))):
            self.step()
        for arm in self.arms:
            arm.wrist.calibrate()

    # -- faults ----------------------------------------------------------------------------------
    def set_region_stiffness(self, region: str, factor: float) -> None:
        """Scale a region's tissue stiffness by ``factor`` from now on (a patient tensing)."""
        self.tissue.set_region_stiffness(region, factor)

    def shift_body(self, offset) -> None:
        """Displace the patient (the whole tissue layer) to ``offset`` (3,) [m] from its
        original place (not cumulative: ``shift_body(0)`` puts it back)."""
        self._body_offset = finite_array("offset", offset, (3,)).copy()
        self.tissue.shift(self._body_offset)

    def remove_contact(self) -> None:
        """The patient leaves (or the table drops): move the tissue 0.5 m down."""
        self.shift_body(self._body_offset + np.array([0.0, 0.0, -0.5]))

    @property
    def body_offset(self) -> np.ndarray:
        """Current displacement of the patient [m]."""
        return self._body_offset.copy()

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        try:
            self._p.disconnect(physicsClientId=self.client)
        except Exception:  # already disconnected
            pass

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["ArmHandle", "ArmStep", "StepResult", "World"]
