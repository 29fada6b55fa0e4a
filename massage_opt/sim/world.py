"""The PyBullet world of the paper's experiment: the arm with its hand, the mannequin's soft
tissue on its table, the wrist F/T sensor and the force plate.

* The robot is the combined arm + FT 300-S + hand URDF (``robot.urdf_path``), its base at
  ``scene.robot_base``. The arm is position controlled: each control period
  :meth:`World.command` gives the state to reach at the end of the period, and the world
  interpolates it (cubic Hermite on position and velocity) at the physics rate -- holding a
  target for 8 ms and then jumping makes the wrist sensor ring (docs/measurements.md#pybullet).
* The arm's link masses are scaled to the Zu7's 22 kg (the description's inertials sum to
  about 92 kg, docs/facts.md#zu7-arm), and its joint servos are stiff.
* The hand's ``vibration_joint`` is driven as a joint: :meth:`World.vibrate` switches a
  sinusoid of the given frequency and amplitude on or off. Switching off fades the
  amplitude out over one vibration period (a real motor coasts down): a joint target that
  jumps from ``A sin(wt)`` to 0 in one physics step knocks the head into the tissue and
  reads as a single ~90 N wrist sample.
* The tissue (:class:`massage_opt.sim.tissue.TissueLayer`) covers ``tissue_bounds``;
  there is no other collision geometry on the patient side (the table is drawn only).

Physics runs at ``physics_rate`` (>= 1 kHz).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model.body import Scene
from massage_opt.sim.display import require_display
from massage_opt.sim.sensors import ForcePlate, ForceSample, WristSensor
from massage_opt.sim.tissue import TissueLayer
from massage_opt.units import SERVO_PERIOD

log = logging.getLogger(__name__)

ARM_MASS = 22.0  # [kg] Zu7 datasheet (docs/facts.md#zu7-arm)
SERVO_FORCE = 2000.0  # [N*m] stiff position servo
POSITION_GAIN = 0.4
VELOCITY_GAIN = 1.0
VIBRATION_AMPLITUDE = 0.0018  # [m] inside the joint's +-2 mm range
VIBRATION_FREQUENCY = 7.49  # [Hz] expert Table I


@dataclass
class StepResult:
    """What one control period of the world produced.

    Attributes:
        t: Time at the end of the period [s].
        q: Measured arm joint positions (n,) [rad].
        dq: Measured arm joint velocities (n,) [rad/s].
        wrist: The wrist sensor's held sample (world axes, bias removed).
        plate: Force plate reading [N] (mean over the period).
        true_contact: Exact total tissue force at the end of the period [N] (diagnostic).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    wrist: ForceSample
    plate: float
    true_contact: float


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


class World:
    """Robot, tissue and sensors in a PyBullet client.

    Args:
        robot: :class:`massage_opt.model.robot.Robot`.
        scene: :class:`massage_opt.model.body.Scene`.
        gui: Open the PyBullet GUI instead of DIRECT.
        physics_rate: Physics steps per second [Hz] (>= 1000).
        control_period: Period of :meth:`step` [s] (a multiple of the physics step).
        tissue_bounds: ((x_min, x_max), (y_min, y_max)) world area [m] the tissue covers;
            default: a 0.2 m square around the scene's first target.
        patch_size: Tissue grid spacing [m].
        q0: Initial arm configuration [rad] (default ``robot.q_home``).
        seed: Seed of the sensor noise.
    """

    def __init__(
        self,
        robot: Any,
        scene: Scene,
        gui: bool = False,
        physics_rate: float = 1000.0,
        *,
        control_period: float = SERVO_PERIOD,
        tissue_bounds: tuple[tuple[float, float], tuple[float, float]] | None = None,
        patch_size: float = 0.03,
        q0: np.ndarray | None = None,
        seed: int = 0,
    ) -> None:
        import pybullet as p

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
        self.robot = robot
        self.scene = scene
        if gui:
            require_display()  # else PyBullet exit(1)s: "cannot connect to X server"
        with _quiet_stdout():  # PyBullet's C code prints its build time and URDF merges
            self.client = p.connect(p.GUI if gui else p.DIRECT)
        cid = self.client
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt,
            numSubSteps=0,
            numSolverIterations=10,
            physicsClientId=cid,
        )
        base = scene.robot_base
        with _quiet_stdout():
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
        q_init = robot.q_home if q0 is None else finite_array("q0", q0, (n,))
        for j, qi in zip(self.arm_joints, q_init, strict=True):
            p.resetJointState(self.body, j, float(qi), 0.0, physicsClientId=cid)
        self._q_from = np.array(q_init, float)
        self._dq_from = np.zeros(n)
        self._q_to = self._q_from.copy()
        self._dq_to = np.zeros(n)
        if tissue_bounds is None:
            target = next(iter(scene.targets.values())).position
            tissue_bounds = (
                (target[0] - 0.1, target[0] + 0.1),
                (target[1] - 0.1, target[1] + 0.1),
            )
        self.tissue = TissueLayer(
            cid, scene, tissue_bounds[0], tissue_bounds[1], patch_size=patch_size
        )
        if gui:
            self._draw_table()
        self.wrist = WristSensor(seed=seed)
        self.plate = ForcePlate(seed=seed + 1)
        self.t = 0.0
        self._vib_on = False
        self._vib_frequency = VIBRATION_FREQUENCY
        self._vib_amplitude = VIBRATION_AMPLITUDE
        self._vib_t0 = 0.0
        self._vib_off_at: float | None = None  # start of the fade-out [s] (None: no fade)
        self._body_offset = np.zeros(3)
        # A desired force that replaces the plan's (fault injection); read by simulate().
        self.last: StepResult | None = None

    # -- set-up helpers ------------------------------------------------------------------------
    def _index_joints(self) -> None:
        p, cid = self._p, self.client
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
                force=200.0,
                positionGain=0.5,
                velocityGain=1.0,
                physicsClientId=cid,
            )
        self._fk_data = self.robot.model.createData()
        self._sensor_fid = self.robot.model.getFrameId(self.robot.sensor_frame)
        if self._sensor_fid >= len(self.robot.model.frames):
            raise UnknownName(
                "frame", self.robot.sensor_frame, [f.name for f in self.robot.model.frames]
            )
        self.payload_mass = _payload_mass(self.robot.urdf_path, self.robot.sensor_frame)

    def _scale_arm_mass(self) -> None:
        p, cid = self._p, self.client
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

    def _draw_table(self) -> None:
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

    # -- reading -------------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured arm joint positions [rad] and velocities [rad/s]."""
        s = self._p.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
        return np.array([x[0] for x in s]), np.array([x[1] for x in s])

    def frame_pose(self, frame: str, q: np.ndarray | None = None) -> pin.SE3:
        """World pose of a robot frame (tool, sensor...) at the measured (or given) arm
        configuration, by Pinocchio forward kinematics from the base pose."""
        model, data = self.robot.model, self._fk_data
        fid = model.getFrameId(frame)
        if fid >= len(model.frames):
            raise UnknownName("frame", frame, [f.name for f in model.frames])
        q = self.joint_state()[0] if q is None else q
        pin.framesForwardKinematics(model, data, q)
        return self.scene.robot_base * data.oMf[fid]

    def contact_force(self) -> np.ndarray:
        """Total force the patient exerts on the robot, world axes (3,) [N]: the normal and
        friction forces of every contact between the hand and the tissue."""
        p = self._p
        total = np.zeros(3)
        for c in p.getContactPoints(self.body, self.tissue.body, physicsClientId=self.client):
            # contact normal points from B (tissue) to A (robot)
            total += (
                c[9] * np.asarray(c[7]) + c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13])
            )
        return total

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
        rot = self.scene.robot_base.rotation @ data.oMf[self._sensor_fid].rotation
        acc_world = self.scene.robot_base.rotation @ acc
        gravity = np.array([0.0, 0.0, -9.81])
        # force on the payload from the sensor = m a - m g - F_contact; the sensor reports
        # the force the tool side exerts on it, i.e. the opposite
        force_world = self.contact_force() - self.payload_mass * (acc_world - gravity)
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
        if amplitude is not None:
            a = positive("amplitude", amplitude)
            if a > 0.002:
                raise InvalidInput("amplitude", amplitude, "<= 0.002 m (vibration_joint range)")
            self._vib_amplitude = a
        if on and not self._vib_on:
            if self._vib_off_at is None or self._fade(self.t) <= 0.0:
                self._vib_t0 = self.t  # a fresh start (a fade in progress keeps its phase)
            self._vib_off_at = None
        elif not on and self._vib_on:
            self._vib_off_at = self.t  # fade out over one vibration period
        self._vib_on = bool(on)

    def _fade(self, t: float) -> float:
        """Amplitude factor [-] of the vibration at time ``t`` [s]: 1 while on, a raised
        cosine from 1 to 0 over one vibration period after switch-off, then 0."""
        if self._vib_on:
            return 1.0
        if self._vib_off_at is None:
            return 0.0
        s = (t - self._vib_off_at) * self._vib_frequency
        return 0.5 * (1.0 + math.cos(math.pi * s)) if s < 1.0 else 0.0

    def _vibration_target(self, t: float) -> tuple[float, float]:
        """Vibration joint target position [m] and velocity [m/s] at time ``t`` [s]."""
        fade = self._fade(t)
        if fade <= 0.0:
            return 0.0, 0.0
        w = 2 * math.pi * self._vib_frequency
        tv = t - self._vib_t0
        a = self._vib_amplitude
        target = fade * a * math.sin(w * tv)
        rate = fade * a * w * math.cos(w * tv)
        if not self._vib_on:  # d(fade)/dt of the raised cosine
            assert self._vib_off_at is not None  # off with fade > 0: fading out since then
            s = (t - self._vib_off_at) * self._vib_frequency
            dfade = -0.5 * math.pi * self._vib_frequency * math.sin(math.pi * s)
            rate += dfade * a * math.sin(w * tv)
        return target, rate

    @property
    def vibrating(self) -> bool:
        """Whether the vibration module is switched on (after switch-off its amplitude still
        fades out over one vibration period)."""
        return self._vib_on

    def step(self) -> StepResult:
        """Advance one control period (``substeps`` physics steps) and read the sensors."""
        p, cid = self._p, self.client
        T = self.control_period
        q0, dq0, q1, dq1 = self._q_from, self._dq_from, self._q_to, self._dq_to
        forces = [SERVO_FORCE] * len(self.arm_joints)
        kp = [POSITION_GAIN] * len(self.arm_joints)
        kd = [VELOCITY_GAIN] * len(self.arm_joints)
        vib = self.hand_joints.get("vibration_joint")
        wrist = self.wrist.sample
        for k in range(1, self.substeps + 1):
            s = k / self.substeps
            # cubic Hermite between the previous and the new command
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            q = h00 * q0 + h10 * T * dq0 + h01 * q1 + h11 * T * dq1
            dh00, dh10 = (6 * s**2 - 6 * s) / T, 3 * s**2 - 4 * s + 1
            dh01, dh11 = (-6 * s**2 + 6 * s) / T, 3 * s**2 - 2 * s
            dq = dh00 * q0 + dh10 * dq0 + dh01 * q1 + dh11 * dq1
            p.setJointMotorControlArray(
                self.body,
                self.arm_joints,
                p.POSITION_CONTROL,
                targetPositions=list(q),
                targetVelocities=list(dq),
                forces=forces,
                positionGains=kp,
                velocityGains=kd,
                physicsClientId=cid,
            )
            if vib is not None:
                target, rate = self._vibration_target(self.t + self.physics_dt)
                p.setJointMotorControl2(
                    self.body,
                    vib,
                    p.POSITION_CONTROL,
                    targetPosition=target,
                    targetVelocity=rate,
                    force=200.0,
                    positionGain=0.5,
                    velocityGain=1.0,
                    physicsClientId=cid,
                )
            self.tissue.step()
            p.stepSimulation(physicsClientId=cid)
            self.t += self.physics_dt
            self.plate.accumulate(self._plate_now())
            if self.wrist.due(self.t):
                ddq = ((12 * s - 6) * (q0 - q1) / T + (6 * s - 4) * dq0 + (6 * s - 2) * dq1) / T
                raw, rot = self._raw_wrist(q, ddq, dq)
                wrist = self.wrist.update(self.t, raw, rot)
        # the period's target is reached: without a new command the arm holds it
        self._q_from, self._dq_from = self._q_to, self._dq_to
        qm, dqm = self.joint_state()
        plate = self.plate.read(self.t)
        self.last = StepResult(self.t, qm, dqm, wrist, plate, self._plate_now())
        return self.last

    def tare(self, settle: float = 0.2, average: float = 0.1) -> None:
        """Hold the current command for ``settle`` [s], then take the wrist sensor's bias
        over ``average`` [s] (out of contact, as before a real session)."""
        for _ in range(int(round(settle / self.control_period))):
            self.step()
        self.wrist._bias, self.wrist._bias_samples = None, []
        for _ in range(max(1, int(round(average / self.control_period)))):
            self.step()
        self.wrist.calibrate()

    def _plate_now(self) -> float:
        # The patches' force as applied for the step just taken (the state read before it).
        return self.tissue.plate_force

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


__all__ = ["StepResult", "World"]
