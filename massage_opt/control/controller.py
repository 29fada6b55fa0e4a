"""The massage controller as a stepper: an observation in, a joint command out, every
control period (8 ms on the Zu7), with no simulator in it.

The caller owns the loop (as with Ruckig's ``update(input, output)``)::

    controller = MassageController(session, robot, scene, payload_mass=1.9, watchdog=wd)
    for k in range(session.n_samples):
        q, force, stamp = driver.read()       # joints, wrist F/T sample and its time
        cmd = controller.step(Observation(k * period, force, stamp, q))
        driver.send(cmd.q, cmd.dq)            # servo_j on a real arm, PyBullet in sim.run
        if cmd.vibration is not None:
            hand.vibrate(*cmd.vibration)

(``examples/06_controller_loop.py`` runs this loop against the simulated arm.)

Each period :meth:`MassageController.step`:

1. takes the session's reference sample (joint state, desired force, phase) and the
   surface normal under the planned tool position (the controller's model of the body: a
   shifted patient is not known to it);
2. turns the wrist sensor's sample into ``f_e``, the compressive force along the normal,
   with the payload's inertia removed (the planned acceleration of the sensor at the
   sample's time: the controller knows its own motion);
3. computes the offset ``x_c`` along the pressing direction: the adaptive admittance
   (:class:`~massage_opt.control.admittance.AdaptiveAdmittance`) wherever the plan asks
   for a force, or the beat's strike-to-strike correction in position mode (paper eq. 4:
   a :class:`~massage_opt.control.correction.StrikeCorrection` from
   :data:`~massage_opt.control.correction.CORRECTIONS`, a depth along the pressing direction
   or the paper's turn about the stroke's x axis in movement 2); vibrate switches
   the hand's vibration module on once the force has reached its target and then holds the
   force averaged over one vibration period;
4. turns the offset (and the beat's turn) into joints by differential IK around the
   planned configuration
   (:class:`~massage_opt.control.diffik.OffsetIK`) and passes the correction through a
   Ruckig online filter within the headroom the plan leaves under the joint limits;
5. if a watchdog is given, checks the command before it goes out, and the reading's
   direction against the normal; on a trip the protective stop takes over from the
   commanded position, velocity and acceleration (a jerk-limited retract along the
   surface normal, then hold; its commands still screened for NaN).

The approach re-tares the wrist sensor: the readings over :data:`TARE_TIME` before the tool
comes within :data:`NEAR_SKIN` of the skin are its new zero (if it moved by at least
:data:`TARE_DEADBAND`), and a zero that moved more than the watchdog's ``tare_tolerance``
trips it before the tool touches.
"""

from __future__ import annotations

import copy
import logging
import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from massage_opt.control.admittance import AdaptiveAdmittance
from massage_opt.control.correction import (
    CORRECTIONS,
    DEFAULT_CORRECTION,
    CycleLearning,
    StrikeCorrection,
    StrokePlan,
    make_correction,
)
from massage_opt.control.diffik import OffsetIK
from massage_opt.control.stop import ProtectiveStop
from massage_opt.errors import InvalidInput, SolverFailure, UnknownName
from massage_opt.model.body import Scene
from massage_opt.model.footprint import footprint_depth
from massage_opt.model.geometry import ToolContact, ToolOnBody
from massage_opt.model.limits import JointLimits
from massage_opt.model.robot import Robot
from massage_opt.safety.watchdog import FIT_TOLERANCE, TARE_TOLERANCE, SafetyInput, Watchdog
from massage_opt.techniques import TECHNIQUE_REGISTRY
from massage_opt.techniques.base import rise
from massage_opt.timing.ruckig_retime import OnlineFilter
from massage_opt.timing.trajectory import Trajectory

log = logging.getLogger(__name__)

#: Vibration head stroke [m] when a constant one is asked for (the joint allows 2 mm).
VIBRATION_AMPLITUDE = 0.001
#: Largest vibration head stroke [m] (the hand's vibration_joint range).
VIBRATION_MAX_STROKE = 0.002
#: Time constant of the offset's return to zero outside contact phases [s].
RELEASE_TIME = 0.1
#: The least share of each joint limit [-] the correction keeps where the plan uses all of
#: it (:func:`correction_room`), and all it has while a guarded touch brakes the reference.
ROOM_FLOOR = 0.1
#: Largest lead [m] of the admittance's offset over the offset the arm realizes
#: (:meth:`MassageController._unwind`).
WINDUP = 1e-3
#: A correction's joint further behind its target than this much of the target's motion
#: [s] is sent the target's position only, not its velocity (:meth:`_joint_command`).
CATCH_UP = 0.05
#: How far ahead the correction's room looks at the plan's use of the joints [s]
LOOKAHEAD = 0.3
#: ... along a stroke: its correction moves all along it, and where the plan's lift-off
#: takes the room (joint 2's jerk room from 72 to 10 rad/s^3), 0.3 s of warning was too
#: little to brake within what is left (see MassageController)
STROKE_LOOKAHEAD = 1.1
#: Control periods from a command to the arm's being there: a command goes out at the start
#: of a period and is reached at its end (servo_j; the simulated servo interpolates to it),
#: so a sample taken during the period finds the arm where the plan was one period
#: earlier. Compared with the f_d of its own time, the press's 28 N/s ramps showed the loop
#: 0.2 N of error the tissue never had (plate RMS 0.143 N over 16 s, now 0.105 N). Measure
#: it on a real arm: more periods of delay there need a larger value.
ACTUATION_DELAY = 1
#: Measured force that counts as touching [N] (above the noise and the payload's inertia).
CONTACT_FORCE = 3.0
#: After a planned lift-off the tool has landed once the wrist reads this share of f_d
#: (the force loop resumes then; from the first touch, 3 N, the push on the skin tracked
#: at 2.6 N RMS, from 0.9 f_d at 1.9 N).
LANDED_FRACTION = 0.9
#: ... or once it has touched (the wrist above the lift-off force) this long [s], or its
#: force has fallen LANDING_DROP [N] below the landing's peak: the landing is over. On a
#: stiffer patient a landing can stop short of 0.9 f_d, and the loop, still holding, left
#: the push on x2 tissue 12 N under f_d for most of a stroke (the suite's cycle on x2:
#: plate RMS 9.8 N, now 8.9 N).
LANDING_TIME = 0.1
LANDING_DROP = 1.0
#: Planned clearance under which a measured force is taken as contact [m].
NEAR_SKIN = 0.01
#: The re-tare averages the wrist readings over this long before the tool comes within
#: :data:`NEAR_SKIN` of the skin in the approach [s].
TARE_TIME = 0.2
#: The patient's tissue is estimated from the contact dwell when the tool's depth moved at
#: least this much [m] (a least-squares slope of force on depth needs a spread).
ESTIMATE_SPREAD = 5e-4
#: A press probes its patient in the contact dwell: between the shares PROBE_DOWN of the
#: dwell it eases its force down to DWELL_PROBE of the plan's, holds it, and eases back up
#: to the plan's between PROBE_UP (raised cosines). The step moves the tool's depth on any
#: patient, so the tissue fit has its spread: holding the plan's one force, the shipped
#: 200-knot press on x2 tissue settled within 0.5 mm and had no fit (plate RMS 4.1 N over
#: 12 s; with the probe 0.34 N, fit 1.56). The probe starts from the plan's force, not
#: below it: started low, the 30-knot press on x3 landed at 48 N and lifted off in the
#: rebound. It ends early, and the dwell's second half settles the plan's force before the
#: technique: ending at 0.65 of the dwell, the suite's press tracked at 0.22 N RMS on the
#: nominal tissue (0.15 N without a probe, and now). Its depth has a narrow range on the
#: patch layer: at 0.85 the shipped press on x2 moved too little to fit, and at 0.75 (0.77)
#: the suite's press read the nominal patches as 0.72 (0.69), acted on as a softer patient.
DWELL_PROBE = 0.8
PROBE_DOWN, PROBE_UP = (0.1, 0.2), (0.3, 0.45)  # shares of the dwell [-]
#: The estimated stiffness ratio to the body model's is kept within these [-].
ESTIMATE_RANGE = (0.2, 5.0)
#: A fitted ratio within this factor of 1 is the fit's own error, not another patient, and
#: changes nothing [-]: the shipped 200-knot press's fit reads 0.94 on the nominal tissue
#: and 0.91-0.95 of the law on x0.3-x2, so a x2 patient (1.45) is acted on.
ESTIMATE_DEADBAND = 1.3
#: A re-tare that moved the zero by less than this [N] is not applied: the approach is
#: still decelerating there, and the payload's inertia, removed with the *planned*
#: acceleration, leaves about 0.3 N (measured) that is not the sensor's.
TARE_DEADBAND = 1.0


@dataclass(frozen=True)
class Observation:
    """What the controller reads each period; a real arm's driver provides the same.

    Attributes:
        t: Time since the session's first sample [s] (the reference is sampled there).
        wrist_force: The wrist F/T's latest sample (3,) [N]: world axes, bias removed, the
            force the body exerts on the hand.
        wrist_stamp: Time that sample was taken [s, session time], None before the first.
        q: Measured joint positions (n,) [rad] of the last period, None at the start (the
            tool's region is then taken from the plan).
    """

    t: float
    wrist_force: np.ndarray
    wrist_stamp: float | None
    q: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """What the controller sends this period.

    Attributes:
        q: Joint position command (n,) [rad] (for ``servo_j``).
        dq: Joint velocity at that command (n,) [rad/s] (for interpolation).
        vibration: ``(on, frequency [Hz], amplitude [m])`` to switch the hand's vibration
            module, or None to leave it as it is.
        f_d: Desired force this period [N].
        f_e: The controller's measured force along the normal [N].
        x_c: Offset along the pressing direction [m] (admittance or beat correction plus
            the learned feed-forward).
        angle: The beat correction's turn about the stroke's x axis [rad] (paper-eq4;
            0 otherwise).
        phi: Adaptive term of the admittance [m/s] (0 in position mode).
        phase: The reference's phase, or ``"protective_stop"``.
        normal: Outward surface normal under the planned tool (3,) (world).
        events: New events of this period (dicts with ``t``, ``kind``, ``cause``,
            ``values``): safety events and run events (vibration on/off).
    """

    q: np.ndarray
    dq: np.ndarray
    vibration: tuple[bool, float, float] | None
    f_d: float
    f_e: float
    x_c: float
    phi: float
    phase: str
    normal: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    angle: float = 0.0


class MassageController:
    """Force control of one massage session, one control period per :meth:`step`.

    Args:
        session: The session to follow (approach, technique cycles, retract) at the control
            period, with its meta naming the technique, the tool and the region.
        robot: The arm (Pinocchio model, limits).
        scene: The body model (surface, normals, regions).
        payload_mass: Mass below the wrist sensor [kg] (the F/T driver's payload setting).
        admittance: The adaptive admittance (default: :class:`AdaptiveAdmittance` at the
            session's period); the controller works on a copy, whose mass and damping it
            scales for the patient's tissue fitted in the contact dwell
            (:attr:`stiffness_ratio`; press and push, see :meth:`_schedule`).
        watchdog: Optional :class:`~massage_opt.safety.Watchdog` screening every
            command; its trip starts the protective stop.
        learn: Add the cycle-to-cycle learned feed-forward (default on for push: a stroke
            meets the same tissue every cycle).
        vibration_amplitude: Stroke of the vibration head [m]; None (default): the stroke
            follows the desired force's oscillation, its half range over one vibration
            period divided by the nominal tissue's tangent stiffness at the mean force
            (the profile's envelope drives the module), at most the joint's 2 mm.
        correction: The beat's strike correction (position mode only): a name in
            :data:`~massage_opt.control.correction.CORRECTIONS` (``"depth"``,
            ``"paper-eq4"``) or a :class:`StrikeCorrection`; None: the problem file's
            ``[control] correction``, carried in the session's meta, else ``"depth"``.

    Raises:
        UnknownName: ``correction`` names no correction (listing them).
    """

    def __init__(
        self,
        session: Trajectory,
        robot: Robot,
        scene: Scene,
        *,
        payload_mass: float,
        admittance: AdaptiveAdmittance | None = None,
        watchdog: Watchdog | None = None,
        learn: bool | None = None,
        vibration_amplitude: float | None = None,
        correction: str | StrikeCorrection | None = None,
    ) -> None:
        if not isinstance(session, Trajectory) or session.info is None:
            raise InvalidInput(
                "session", type(session).__name__,
                "a planned session Trajectory (its info names the technique, tool and region)",
            )  # fmt: skip
        info, meta = session.info, session.meta
        self.session = session
        self.robot = robot
        self.scene = scene
        self.technique = info.technique
        kind = TECHNIQUE_REGISTRY.get(self.technique)
        self.tool = info.tool
        self.region = info.region or None
        self.period = float(session.period)
        self.payload_mass = float(payload_mass)
        self.watchdog = watchdog
        self.vibration_amplitude = (VIBRATION_AMPLITUDE if vibration_amplitude is None
                                    else float(vibration_amplitude))  # fmt: skip
        # a copy: the controller schedules its gains on the patient (_schedule), and a
        # caller's admittance must come out of a run as it went in
        self.admittance = (copy.copy(admittance) if admittance is not None
                           else AdaptiveAdmittance(period=self.period))  # fmt: skip
        self.admittance.reset()
        a = self.admittance
        self._hold = AdaptiveAdmittance(4.0 * a.mass, 4.0 * a.damping, 0.0, self.period)
        if correction is None:
            correction = meta.get("control", {}).get("correction", DEFAULT_CORRECTION)
        if not isinstance(correction, StrikeCorrection) and correction not in CORRECTIONS:
            raise UnknownName("beat correction", str(correction), CORRECTIONS)
        self.beat: StrikeCorrection | None = None
        self._turn_axis = np.zeros(3)  # base frame; the paper-eq4 turn's axis
        if kind and kind.position_mode:
            self.beat = (correction if isinstance(correction, StrikeCorrection)
                         else make_correction(correction))  # fmt: skip
            stroke, axis = stroke_plan(session, robot, scene, self.tool)
            self.beat.bind(stroke)
            self._turn_axis = scene.robot_base.rotation.T @ axis
        self._vibration = bool(kind and kind.vibration)
        self._lift_force = kind.lift_force if kind else 0.0
        self._airborne = False  # lifted off by the plan, not landed again yet
        self._touched_at: float | None = None  # when the airborne tool touched again [s]
        self._landing_peak = 0.0  # the largest reading since then [N]
        # a turn pivots at the flange: where the arm's own end effector turns
        self._ik = OffsetIK(robot, self.tool, pivot=robot.flange_frame)
        self._on_body = ToolOnBody(robot, self.tool, scene)
        tech = np.flatnonzero(session.phase == "technique")
        self._tech_start = int(tech[0]) if tech.size else session.n_samples
        n_cycles = int(meta.get("session", {}).get("n_cycles", 1) or 1)
        learn = bool(kind and kind.learn) if learn is None else learn
        self.learner = (
            CycleLearning(int(round(tech.size / n_cycles)))
            if learn and n_cycles > 1 and tech.size >= 2 * n_cycles
            else None
        )
        # The plan is feasible by construction (retime() checked it); replaying it through a
        # Ruckig filter would lag (a time-optimal move to each next state is not the plan).
        # So the filter smooths the controller's correction only, within the headroom the
        # plan leaves: plan + correction then stays within the joint limits.
        # A tool that stays on its spot (press, vibrate) or strokes (push) gets the room
        # the plan leaves at each sample from its touch on; a strike, and any tool before
        # it touches, the least room of the session. Held to the least room (10 % of joint
        # 2's jerk) through the landing and the dwell, the press's filter lagged the
        # admittance by about 0.1 s, and on x3 tissue the shipped press overshot outward
        # and lifted off at 1.75 s. Held to it along the stroke, the push could not follow
        # its planned landing on a softer patient (the suite's push on x0.3: 8.1 N RMS, with
        # this room 5.1 N; on x1 4.3 and 2.9 N). A stroke's room looks further ahead: with
        # 0.3 s, the room fell under the filter's running correction where the plan's
        # lift-off begins, and on x0.3 the palm overshot 3.5 mm into the body (47 N) and
        # then lifted off (contact_lost).
        self._on_the_spot = kind is not None and kind.motion in ("normal", "hold")
        stroke = kind is not None and kind.motion == "sweep"
        self._room_per_sample = self._on_the_spot or stroke
        self._room = correction_room(robot.limits, session, retract=self._room_per_sample,
                                     lookahead=STROKE_LOOKAHEAD if stroke else LOOKAHEAD)
        self.correction_limits = self._room.whole()
        self._room_k = -1
        self._shift = np.zeros(robot.nq)  # the feed-forward in the reference [rad]
        self._dshift = np.zeros(robot.nq)
        self._filter = OnlineFilter(self.correction_limits, self.period)
        self._filter.reset(np.zeros(robot.nq))
        self._correction_prev = np.zeros(robot.nq)
        self._sensor_data = robot.model.createData()
        self._sensor_acc: dict[int, np.ndarray] = {}  # the plan's, per session sample [m/s^2]
        self._sensor_fid = robot.model.getFrameId(robot.sensor_frame)
        self._R_base = scene.robot_base.rotation
        self._vib_frequency = info.technique_frequency
        window = max(1, int(round(1.0 / (self._vib_frequency * self.period))))
        self._f_hist: deque[float] = deque(maxlen=window)
        self._fd_hist: deque[float] = deque(maxlen=window)
        self._reached = 0
        self._touch_count, self._touching = 0, False
        contact = np.flatnonzero(session.f_d > 0)
        self._first_contact = int(contact[0]) if contact.size else session.n_samples
        self._plateau = float(np.mean(session.f_d[contact])) if contact.size else 0.0
        self._strokes: np.ndarray | None = None
        if self._vibration and vibration_amplitude is None and contact.size and self.region:
            self._strokes = _vibration_strokes(session, scene.region(self.region).tissue,
                                               self._plateau, window)  # fmt: skip
        self.vibrating = False
        self.stop: ProtectiveStop | None = None
        self._stop_requested = False
        self._q_prev = session.q[0].copy()
        self._dq_prev = np.zeros(robot.nq)
        self._ddq_prev = np.zeros(robot.nq)
        self.bias = np.zeros(3)  # the re-tare's zero (world axes) [N]
        self._tare_end = _tare_end(session, self._on_body, self._first_contact)
        self._tare_from = self._tare_end - max(1, int(round(TARE_TIME / self.period)))
        self._tare_samples: dict[float, np.ndarray] = {}
        # guarded contact: the approach ends with a slow leg onto the body; once it
        # touches, the plan's remaining descent is not followed (the admittance takes the
        # contact from where it is) and the plan is handed back when the approach ends
        near = meta.get("session", {}).get("near_body", {}) or {}
        self._guarded = near.get("contact_speed") is not None
        self._frozen: int | None = None
        self._handed_over = False
        self._zeros = np.zeros(robot.nq)
        # A guarded touch brakes the reference to rest where it touched, within the arm's
        # full limits: stopped dead, it asked joint 2 for 3.8x its acceleration limit for
        # one period (by finite differences of the command), which a real arm refuses.
        self._brake = OnlineFilter(robot.limits, self.period)
        floor = robot.limits.scaled(ROOM_FLOOR, ROOM_FLOOR, ROOM_FLOOR)
        self._brake_room = self._room.limits(floor.velocity, floor.acceleration, floor.jerk)
        # the patient's tissue, estimated over the contact dwell (force on offset)
        self._dwell_fit: dict[float, tuple[float, float]] = {}
        self.stiffness_ratio: float | None = None  # what the controller acts on
        self.fitted_ratio: float | None = None  # what the dwell's fit read
        # what the dwell read, before the deadband: the fit's ratio, a stroke's depth ratio
        self.dwell_ratio: float | None = None
        self.fit_residual: float | None = None  # its RMS misfit [N]
        # the fit itself: f^(1/n) = slope * depth + intercept (depth [m], f [N])
        self._law: tuple[float, float, float] | None = None
        self._dwell_force = 0.0
        self._depth_prev: tuple[float, float] | None = None  # last period's (t [s], depth [m])
        # the force asked for at each sample [N]: the plan's f_d, times the press's dwell
        # probe; logged, judged and fitted so
        self._f_d = (session.f_d * _dwell_probe(session.phase)
                     if self._on_the_spot and not self._vibration else session.f_d)  # fmt: skip
        self._dwell_depth = 0.0  # the body model's depth at the dwell's force [m]
        self._x_c = 0.0
        self._realized = 0.0  # the offset the filtered correction realizes [m]
        self._angle = 0.0
        self._normal = np.array([0.0, 0.0, 1.0])

    # ------------------------------------------------------------------ the force channel
    def contact_vector(self, force: np.ndarray, stamp: float | None) -> np.ndarray | None:
        """The force (3,) [N] the body exerts on the tool, world axes, from a wrist sample
        (world axes, bias removed) taken at ``stamp`` [s, session time]: the payload's
        inertia m a removed (a the planned acceleration of the sensor at the sample's time)
        and the re-tare's zero subtracted. None before the first sample."""
        if stamp is None or not math.isfinite(stamp):
            return None
        traj = self.session
        ks = min(max(int(round(stamp / self.period)), 0), traj.n_samples - 1)
        acc = self._sensor_acc.get(ks)
        if acc is None:  # a sample is read up to three times (the loop, the watchdog, the log)
            acc = self._sensor_acc[ks] = _sensor_acceleration(
                self.robot, self._sensor_data, self._sensor_fid, traj, ks, self.scene)
        return np.asarray(force, dtype=float) + self.payload_mass * acc - self.bias

    def normal_force(self, force: np.ndarray, stamp: float | None) -> float:
        """Compressive force along the current normal [N] of a wrist sample
        (:meth:`contact_vector`)."""
        vector = self.contact_vector(force, stamp)
        return 0.0 if vector is None else float(vector @ self._normal)

    def _reference_at(self, stamp: float | None, f_ctrl: float, given: bool) -> float:
        """The desired force [N] the reading taken at ``stamp`` [s] is compared with: the
        session's f_d where the plan was when the arm was where the sample found it,
        ACTUATION_DELAY periods before the sample's own time. The FT 300-S streams at 100
        Hz, so a reading is up to 10 ms old; against the f_d of now, a force that rises at
        400 N/s would show 4 N of error the tissue never had, and the loop would chase it.
        A reference given from outside (``f_d`` of :meth:`step`) or the approach's is used
        as it is."""
        if given or stamp is None or not math.isfinite(stamp):
            return f_ctrl
        traj = self.session
        ks = int(round(stamp / self.period)) - ACTUATION_DELAY
        ks = min(max(ks, 0), traj.n_samples - 1)
        then = float(self._f_d[ks])
        return then if then > 0.0 else f_ctrl

    # ---------------------------------------------------------------------------- a period
    def step(self, obs: Observation, f_d: float | None = None) -> Command:
        """One control period: the command for the sample at ``obs.t``.

        Args:
            obs: This period's observation.
            f_d: The desired force to use instead of the session's [N] (a corrupted
                reference, as fault injection models it), or None.
        """
        traj, period = self.session, self.period
        k = min(max(int(round(obs.t / period)), 0), traj.n_samples - 1)
        t = float(traj.t[k])
        q_ref, dq_ref, ddq_ref = traj.q[k], traj.dq[k], traj.ddq[k]
        if self._guarded and self._frozen is None and self._touching and (
            str(traj.phase[k]) == "approach"
        ):
            self._frozen = k  # a guarded approach touched: it descends no further
            # from the plan's state the last command was built on
            j = max(k - 1, 0)
            self._brake.reset(traj.q[j], traj.dq[j], traj.ddq[j])
        if self._frozen is not None and str(traj.phase[k]) == "approach":
            q_ref, dq_ref, ddq_ref = self._brake.step(traj.q[self._frozen])
        elif self._frozen is not None and not self._handed_over:
            self._hand_over(k)
        f_d_given = f_d is not None
        f_d = float(self._f_d[k]) if f_d is None else float(f_d)
        phase = str(traj.phase[k])
        events: list[dict[str, Any]] = []
        vibration: tuple[bool, float, float] | None = None
        f_ctrl = f_d
        if phase == "approach" and k < self._first_contact < traj.n_samples:
            # The approach ends in contact: once the tool touches, hold the force the
            # technique starts with instead of pressing on blindly along the plan.
            f_ctrl = float(traj.f_d[self._first_contact])
        planned = self._on_body.contact(q_ref)
        normal = planned.normal
        self._normal = normal
        f_e = self.normal_force(obs.wrist_force, obs.wrist_stamp)
        # contact in the approach: the plate-independent test is the wrist force above the
        # payload's inertial noise, seen for a few consecutive periods
        near = planned.height * normal[2] < NEAR_SKIN  # the clearance along the normal
        self._touch_count = self._touch_count + 1 if near and f_e > CONTACT_FORCE else 0
        self._touching = self._touching or self._touch_count >= 3
        active = f_ctrl > 0.0 and (f_d > 0.0 or self._touching)
        # from where the plan lifts the tool off (the push's stroke end) until it has landed
        # again (:meth:`_landed`) the force loop holds its correction: the force it misses
        # there is the plan's, and winding it up in the air made the next landing twice f_d
        # on a stiffer patient and lost contact after it
        if phase == "technique" and f_d < self._lift_force:
            self._airborne, self._touched_at, self._landing_peak = True, None, 0.0
        elif self._airborne and self._landed(t, f_e, f_d):
            self._airborne = False
        lifting = self._airborne
        ctrl, hold = self.admittance, self._hold
        if self.beat is not None:
            strike = self.beat.command(k, t, f_d, f_e)
            self._x_c, self._angle = strike.depth, strike.angle
            phi = 0.0
        elif active:
            if self._vibration:
                vibration = self._vibrate(k, t, f_d, f_e, f_ctrl, events)
            elif not lifting:
                self._x_c = ctrl.step(f_e, self._reference_at(obs.wrist_stamp, f_ctrl,
                                                              f_d_given))  # fmt: skip
            phi = hold.state.phi if self.vibrating else ctrl.state.phi
        else:
            if self.vibrating:
                self.vibrating = False
                vibration = (False, self._vib_frequency, self.vibration_amplitude)
                events.append({"t": t, "kind": "run", "cause": "vibration_off", "values": {}})
            self._x_c *= math.exp(-period / RELEASE_TIME)
            ctrl.reset(offset=self._x_c)
            phi = 0.0
        # The dwell's fit (not vibrate: its hold loop follows the period-averaged force, and
        # the module, not the arm, makes the oscillation) and the watchdog read the tool
        # where the arm measured it last period (it lags its command), computed once.
        fitting = (phase == "contact" and self.beat is None and not self._vibration
                   and obs.wrist_stamp is not None and active)  # fmt: skip
        measured = (self._on_body.contact(obs.q) if obs.q is not None
                    and (fitting or self.watchdog is not None) else None)  # fmt: skip
        if fitting and measured is not None:
            # the reading is up to a sensor period older than the joints: its depth is the
            # one at its own stamp, between last period's and this one's
            stamp, depth = float(obs.wrist_stamp), _depth(measured)
            at = depth
            if self._depth_prev is not None and t > self._depth_prev[0]:
                t_prev, d_prev = self._depth_prev
                share = float(np.clip((stamp - t_prev) / (t - t_prev), 0.0, 1.0))
                at = d_prev + share * (depth - d_prev)
            self._depth_prev = (t, depth)
            self._dwell_fit[stamp] = (at, f_e)
            self._dwell_force = f_d
        elif phase == "technique" and self._dwell_fit and self.stiffness_ratio is None:
            self._schedule(t)
        # A stroke's depth is corrected above its lift-off force only (below it the plan
        # lifts the palm off, a clearance, not an indentation) and by the law of the
        # regions under the palm, as the plan's. By the session region's law (the law of
        # the region under the palm's centre steps at a boundary) the suite's push on x3
        # tracked at 3.3 N RMS on the skin, by this one 2.7 N.
        if phase != "technique":
            x_ff = 0.0
        elif self._on_the_spot:
            x_ff = self._feed_forward(f_d, planned.region)
        elif (self.stiffness_ratio or 1.0) > 1.0:
            x_ff = self._feed_forward(max(f_d, self._lift_force), self.region,
                                      planned.position)
        else:
            x_ff = 0.0
        x_learn = x_ff
        if self.learner is not None and phase == "technique" and k >= self._tech_start:
            # periodic stroke: feed-forward learned from the previous cycles' error
            error = f_d - f_e if active and not lifting else 0.0
            x_learn += self.learner.step(k - self._tech_start, error)
        # On a stiffer patient the feed-forward takes back part of the plan's own
        # indentation: plan and feed-forward together use less of each joint than the
        # plan, so they go out unfiltered, and the filter, which has only what the plan
        # leaves (the shipped press's joint 2: 10 % of its jerk at the peak's rise), is
        # left the admittance's correction. Filtered, the feed-forward lagged the rise by
        # 4 mm: 77 N for 39 N on x3 tissue, and the palm lifted off after it.
        base = x_ff if (self.stiffness_ratio or 1.0) > 1.0 else 0.0
        q_send, dq_send, ddq_send = self._joint_command(
            k, q_ref, dq_ref, ddq_ref, self._x_c + x_learn, normal, self._angle, base
        )
        if active and self.beat is None:
            self._unwind(x_learn)
        tare_shift = self._retare(k, obs)
        if tare_shift is not None and self.watchdog is None and tare_shift > TARE_TOLERANCE:
            log.warning("re-tare at t = %.3f s moved the sensor's zero by %.1f N", t, tare_shift)
        if self.watchdog is not None and self.stop is None:
            region = (planned if measured is None else measured).region or self.region
            vector = self.contact_vector(obs.wrist_force, obs.wrist_stamp)
            self._screen(SafetyInput(
                t=t,
                # the contact force (inertia and the re-tare's zero removed) is judged; the
                # sensor's own reading goes as sensor_value: a frozen driver repeats it
                # bit for bit, which the watchdog checks
                force=np.array(obs.wrist_force, dtype=float) if vector is None else vector,
                sensor_stamp=obs.wrist_stamp,
                q_command=q_send,
                q_previous=self._q_prev,
                contact_expected=active and not lifting,
                desired_force=f_d,
                region=region,
                sensor_value=obs.wrist_force,
                normal=normal,
                tare_shift=tare_shift,
                expected_force=self._expected_force(measured, phase),
                fit_residual=self.fit_residual if self._on_the_spot else None,
            ), events)  # fmt: skip
            if self.watchdog.tripped:
                vibration = self.protective_stop() or vibration
        if self._stop_requested and self.stop is None:
            vibration = self.protective_stop() or vibration
        if self.stop is not None:
            q_next = np.asarray(self.stop.step(), dtype=float)
            if self.watchdog is not None and self.watchdog.tripped:
                # a tripped watchdog still screens the stop's commands for NaN (a stop
                # another arm asked for leaves this arm's watchdog to its sensor: the
                # stop's own commands are held below if they are not finite)
                self._screen(SafetyInput(t, 0.0, None, q_next, self._q_prev, desired_force=0.0),
                             events)  # fmt: skip
            if not np.all(np.isfinite(q_next)):
                q_next = self._q_prev.copy()  # hold rather than send a NaN
            dq_send = (q_next - self._q_prev) / period
            ddq_send = (dq_send - self._dq_prev) / period
            q_send = q_next
        self._q_prev, self._dq_prev, self._ddq_prev = q_send, dq_send, ddq_send
        return Command(
            q=q_send,
            dq=dq_send,
            vibration=vibration,
            f_d=f_d,
            f_e=f_e,
            x_c=self._x_c + x_learn,
            phi=phi,
            phase=phase if self.stop is None else "protective_stop",
            normal=normal,
            events=events,
            angle=self._angle,
        )

    def request_stop(self) -> None:
        """Start the protective stop at the next :meth:`step` (another arm's watchdog
        tripped, or the station's total force on the region is over its limit)."""
        self._stop_requested = True

    def protective_stop(self) -> tuple[bool, float, float] | None:
        """Start the protective stop now (retract along the surface normal, then hold) from
        the last command's position, velocity and acceleration, at the arm's full limits;
        returns the vibration switch-off if the module was running."""
        if self.stop is None:
            self.stop = ProtectiveStop(
                self.robot, self.tool, self._normal, self._q_prev, dq=self._dq_prev,
                ddq=self._ddq_prev, period=self.period, robot_base=self.scene.robot_base,
            )  # fmt: skip
        if self.vibrating:
            self.vibrating = False
            return (False, self._vib_frequency, self.vibration_amplitude)
        return None

    # ------------------------------------------------------------------------- the parts
    def _vibrate(self, k: int, t: float, f_d: float, f_e: float, f_ctrl: float,
                 events: list) -> Any:  # fmt: skip
        """Vibrate: the arm holds the mean force (the plan's f_d averaged over one
        vibration period); the vibration module makes the oscillation, from the technique's
        start, its stroke following the profile's envelope (``_strokes``)."""
        self._f_hist.append(f_e)
        self._fd_hist.append(f_ctrl)
        f_mean_d = float(np.mean(self._fd_hist))
        if self.vibrating:
            # a 4x slower loop on the period-averaged force: the average's half-period
            # delay would make the normal loop ring
            self._x_c = self._hold.step(float(np.mean(self._f_hist)), f_mean_d)
            if self._strokes is None:
                return None
            return (True, self._vib_frequency, float(self._strokes[k]))
        self._x_c = self.admittance.step(f_e, f_mean_d)
        on_target = (f_d > 0 and f_mean_d >= 0.9 * self._plateau and f_e >= 0.95 * f_mean_d
                     and str(self.session.phase[k]) == "technique")  # fmt: skip
        self._reached = self._reached + 1 if on_target else 0
        if self._reached < 3:
            return None
        # the force has reached its target: vibrate
        self.vibrating = True
        self._hold.reset(offset=self._x_c)
        events.append({"t": t, "kind": "run", "cause": "vibration_on",
                       "values": {"force": f_e, "f_d": f_mean_d}})  # fmt: skip
        stroke = self.vibration_amplitude if self._strokes is None else float(self._strokes[k])
        return (True, self._vib_frequency, stroke)

    def _joint_command(
        self, k: int, q_ref: np.ndarray, dq_ref: np.ndarray, ddq_ref: np.ndarray, offset: float,
        normal: np.ndarray, angle: float = 0.0, base: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """The plan plus the offset [m] along the pressing direction (and the beat's turn
        [rad] about the stroke's x axis): position, velocity and acceleration of the
        command. The part ``base`` [m] of the offset goes into the reference as it is; the
        rest goes through the filter, within the room the plan leaves at sample ``k``."""
        if self._room_per_sample and k != self._room_k and (
            k >= self._tech_start or self._touching
        ):
            self._room_k = k
            braking = (self._frozen is not None and not self._handed_over
                       and not self._brake.finished)  # fmt: skip
            # while a guarded touch brakes the reference, the brake may use all of each
            # limit: the correction gets the room's floor, not the plan's room at k (with
            # it, brake and correction asked joint 4 for 1.75 times its jerk limit); once
            # the reference is at rest, the plan's room again (held to the floor until the
            # approach's end, a push on x0.3 tissue lost contact after its landing)
            self._filter.set_limits(self._brake_room if braking else self._room.at(k))
        inward = self._R_base.T @ (-normal)
        turn = angle * self._turn_axis if angle != 0.0 else None
        q_cmd = self._ik.solve(q_ref, offset * inward, turn)
        shift = (self._ik.solve(q_ref, base * inward) - q_ref) if base != 0.0 else self._zeros
        moved = shift - self._shift
        if moved.any() and (base == 0.0 or not self._shift.any()):
            # the reference's part starts or ends: the filter takes the difference over,
            # so the command goes on without a step
            state = self._filter.state
            if state is not None:
                self._filter.reset(state.q - moved, state.dq, state.ddq)
            self._correction_prev = self._correction_prev - moved
            dshift = self._zeros
        else:
            dshift = moved / self.period
        ddshift = (dshift - self._dshift) / self.period
        self._shift, self._dshift = shift, dshift
        q_ref, dq_ref, ddq_ref = q_ref + shift, dq_ref + dshift, ddq_ref + ddshift
        correction = q_cmd - q_ref
        # target velocity of the correction: Ruckig then tracks the moving offset instead
        # of stopping at each period's value (a stop at every step is a lag)
        limit = self._filter.limits.velocity
        rate = np.clip((correction - self._correction_prev) / self.period, -limit, limit)
        self._correction_prev = correction
        current = self._filter.state
        if current is not None and np.any(np.abs(correction - current.q)
                                          > np.abs(rate) * CATCH_UP + 1e-4):  # fmt: skip
            # A joint further behind than it can catch up: asked to reach the running
            # target's velocity as well, Ruckig backs a jerk-starved joint up for a
            # run-up, period after period. The shipped press's joint 2 (10 % of its jerk
            # left) then ran away from its target while joint 4 followed its own, and a
            # retract of 34 mm came out as a plunge of 9 mm into a body rising at
            # 0.04 m/s (244 N). Sent the position alone, every joint heads for it and
            # arrives with the others (Ruckig's time synchronization). 1e-4 rad: a joint
            # at rest on its target.
            rate = np.zeros_like(rate)
        try:
            state = self._filter.step(correction, rate)
        except SolverFailure:  # Ruckig's rare numerical failure near zero: restart there
            state = self._filter.reset(np.asarray(current[0]) if current is not None
                                       else correction)  # fmt: skip
        # the offset the filtered correction realizes: its share of the commanded one
        # (the IK is linear in a small offset)
        size = float(correction @ correction)
        share = float(np.asarray(state[0]) @ correction) / size if size > 1e-18 else 1.0
        self._realized = base + share * (offset - base)
        return (q_ref + np.asarray(state[0]), dq_ref + np.asarray(state[1]),
                ddq_ref + np.asarray(state[2]))  # fmt: skip

    def _unwind(self, x_learn: float) -> None:
        """Anti-windup into the body: where the correction filter (jerk-limited, within
        what the plan leaves of the joint limits) cannot follow the offset inward, keep
        the admittance within :data:`WINDUP` of what the arm realizes. Left to integrate
        an error the arm was not yet acting on, it ran ahead: on tissue x0.5 the shipped
        press's fast rise asked 1.8x the plan's motion of a filter with 10 % of the jerk
        limit left, and the filter, caught up, plunged the palm 3 cm into the tissue
        (1667 N). A lead out of the body is not limited: limited the same way it stopped
        the lift-offs of the shipped press on x2 and x3 tissue (contact lost, a protective
        stop), but it also slowed the retract from a body moving into the tool (peak 118 N
        instead of 53 N at half the envelope speed), and a retract is what keeps a
        patient safe."""
        lag = self._x_c + x_learn - self._realized
        if lag <= WINDUP:
            return  # a lead out of the body is left alone (see above)
        loop = self._hold if self.vibrating else self.admittance
        self._x_c = self._realized - x_learn + WINDUP
        # no further in until the arm has caught up; phi holds while clamped
        loop.state = replace(loop.state, offset=self._x_c, velocity=min(loop.state.velocity, 0.0),
                             saturated=True)  # fmt: skip

    def _expected_force(self, measured: ToolContact | None, phase: str) -> float | None:
        """The force [N] the dwell's fit of the patient gives at the ``measured`` tool's
        depth, for the watchdog's plausibility check: in a press's technique (on its spot,
        where the fit holds; vibrate has no fit), None elsewhere."""
        if self._law is None or phase != "technique" or measured is None or not self._on_the_spot:
            return None
        return float(_law_force(self._law, _depth(measured)))

    def _hand_over(self, k: int) -> None:
        """The approach froze at its touch; from sample ``k`` the plan is the reference
        again. The offset and the correction filter take up the difference, so the
        command goes on from where the tool is (no step)."""
        self._handed_over = True
        traj = self.session
        frozen, here = self._on_body.pose(traj.q[self._frozen]), self._on_body.pose(traj.q[k])
        inward = -self._normal  # the pressing direction (world)
        gap = float((frozen.translation - here.translation) @ inward)
        self._x_c += gap
        self.admittance.reset(offset=self._x_c)
        correction = self._q_prev - traj.q[k]
        # and its acceleration: reset at rest, the command's acceleration stepped by the
        # plan's (joint 4's jerk at 1.55 times its limit on the press)
        self._filter.reset(correction, self._dq_prev - traj.dq[k], self._ddq_prev - traj.ddq[k])
        self._correction_prev = correction

    def _schedule(self, t: float) -> None:
        """At the end of the contact dwell: the tissue's tangent stiffness from the dwell's
        samples (least squares of the body model's law on the measured depth), as a ratio
        to the body model's at the same force; the admittance's mass and damping are
        scaled by it (the loop's dynamics then stay those it was tuned for; on a stiffer
        patient by its n-th power, a slower loop) and the plan's indentation is corrected
        for it (:meth:`_feed_forward`). A stroke's ratio is the
        dwell's depth ratio instead (below)."""
        x, f = (np.array(v) for v in zip(*self._dwell_fit.values(), strict=True))
        keep = f > CONTACT_FORCE
        if keep.sum() < 5 or np.ptp(x[keep]) < ESTIMATE_SPREAD or self.region is None:
            self.stiffness_ratio = 1.0
            return
        # The body model's law F = k x^n, fitted as f^(1/n) = (r k)^(1/n) (x - x0): linear
        # in x whatever the unknown skin position x0, and exact over the whole range of the
        # dwell's forces. A straight line of f on x would read the secant over the landing's
        # lower forces, not the tangent at the dwell's: 0.85-0.91 of the law on every
        # patient (the shipped press on x2: 1.35, where the law gives 1.59).
        tissue = self.scene.region(self.region).tissue
        root = f[keep] ** (1.0 / tissue.exponent)
        slope, intercept = (float(c) for c in np.polyfit(x[keep], root, 1))
        law = (slope, intercept, tissue.exponent)
        self._law = law if slope > 0.0 else None
        self.fit_residual = float(np.sqrt(np.mean((f[keep] - _law_force(law, x[keep])) ** 2)))
        # the watchdog's tolerance where there is one: a fit it accepts is used
        tolerance = FIT_TOLERANCE if self.watchdog is None else self.watchdog.fit_tolerance
        if self._on_the_spot and self.fit_residual > tolerance:
            # the readings fit no one tissue: a sensor whose zero moved, or a patient who
            # changed, in the dwell. The fit is not acted on; the watchdog stops the press.
            log.warning("t = %.2f s: the dwell's readings miss the fitted tissue by %.1f N "
                        "RMS (more than %.1f N): the fit is not used", t, self.fit_residual,
                        tolerance)  # fmt: skip
            self._law, self._dwell_fit, self.stiffness_ratio = None, {}, 1.0
            return
        # The tangent stiffness at the same force is r^(1/n) times the model's.
        ratio = float(np.clip(max(slope, 0.0) / tissue.stiffness ** (1.0 / tissue.exponent),
                              *ESTIMATE_RANGE))  # fmt: skip
        self._dwell_fit = {}
        self.fitted_ratio = ratio
        self._dwell_depth = self._depth_of(self._dwell_force, self.region)
        if not self._on_the_spot and self._dwell_depth > 0.0:
            # A stroke is judged by the dwell's depth instead: the body model's depth at the
            # dwell's force over the depth the force loop settled at (its offset added). A
            # power law r times as stiff (tangent, at the same force) needs 1/r of the depth.
            # The push's fit read 1.45-1.5x the law on the patch layer on every patient and
            # 0.82x on the skin; the depth ratio reads 1.01 (x1), 1.69 (x2, the law 1.59)
            # and 2.04 (x3, the law 2.08) there.
            depth = max(self._dwell_depth + self._x_c, 1e-4)
            ratio = float(np.clip(self._dwell_depth / depth, *ESTIMATE_RANGE))
        self.dwell_ratio = ratio
        if 1.0 / ESTIMATE_DEADBAND < ratio < ESTIMATE_DEADBAND:
            self.stiffness_ratio = 1.0  # within the fit's own error: the model's tissue
            return
        self.stiffness_ratio = ratio
        # Scaled by the tangent ratio the loop keeps its dynamics. A stiffer patient's are
        # slowed further, to its law's stiffness factor (ratio^n): the palm's position
        # errors along a stroke (the skin's shape under a flat palm) turn into ratio times
        # the force there, and a loop as fast as the nominal's chases them with its
        # delay. When this came in, the suite's push on x3 went from 8.6 to 6.9 N RMS, and
        # the press from 0.27 to 0.28 N. A softer patient's loop sped up more than the
        # tangent ratio tracked worse (the suite's push on x0.3 8.3 -> 9.5 N).
        gain = ratio**tissue.exponent if ratio > 1.0 else ratio
        self.admittance.mass *= gain
        self.admittance.damping *= gain
        if self.learner is not None:  # its force-to-offset gain too
            self.learner.k_nominal *= ratio
        log.info("t = %.2f s: tissue %.2f x the body model's (tangent, over %.1f mm); "
                 "admittance scaled", t, ratio, 1e3 * np.ptp(x[keep]))  # fmt: skip

    def _depth_of(self, force: float, region: str | None, at: Any = None) -> float:
        """The body model's static indentation [m] for ``force`` [N] in ``region`` (the
        session's where the tool is off the regions); with the tool at ``at`` (world (3,)
        [m]), that of the regions under its footprint there, each over its share."""
        if at is not None:
            return float(footprint_depth(self.scene, self.tool, at[0], at[1], force,
                                         self.region))  # fmt: skip
        return float(self.scene.region(region or self.region).tissue.capped_depth(force))

    def _feed_forward(self, f_d: float, region: str | None, at: Any = None) -> float:
        """The plan indents for the body model's tissue; on tissue ``r`` times as stiff
        (tangent, at the same force) a power law needs ``1/r`` of the depth: the offset
        [m] that corrects the plan's indentation at ``f_d`` [N] in the ``region`` under
        the tool relative to the dwell's (where the admittance's offset already holds the
        patient's); at ``at``, the tool's position, by the regions' laws under its
        footprint. A stroke calls it so, with at least its lift-off force (see
        :meth:`step`)."""
        r = self.stiffness_ratio
        if r is None or r == 1.0 or f_d <= 0.0:
            return 0.0
        return (1.0 / r - 1.0) * (self._depth_of(f_d, region, at) - self._dwell_depth)

    def _landed(self, t: float, f_e: float, f_d: float) -> bool:
        """Whether the tool the plan lifted off has landed at ``t`` [s]: the wrist reads
        LANDED_FRACTION of f_d [N], or the landing is over (LANDING_TIME since the touch,
        or the force LANDING_DROP under the landing's peak)."""
        if f_e >= LANDED_FRACTION * f_d:
            return True
        if self._touched_at is None:
            if f_e < self._lift_force:
                return False
            self._touched_at = t
        self._landing_peak = max(self._landing_peak, f_e)
        return t - self._touched_at >= LANDING_TIME or f_e < self._landing_peak - LANDING_DROP

    def _retare(self, k: int, obs: Observation) -> float | None:
        """Collect the standoff's readings; at its end take their mean as the sensor's new
        zero and return how far it moved [N] (None on every other period). A zero that
        moved more than the watchdog allows is not taken (the watchdog trips), nor one
        within :data:`TARE_DEADBAND`."""
        if not self._tare_from <= k <= self._tare_end or obs.wrist_stamp is None:
            return None
        vector = self.contact_vector(obs.wrist_force, obs.wrist_stamp)
        if k < self._tare_end:
            if vector is not None and np.all(np.isfinite(vector)):
                self._tare_samples[float(obs.wrist_stamp)] = vector  # one per sensor sample
            return None
        if len(self._tare_samples) < 3:
            return None
        moved = np.mean(list(self._tare_samples.values()), axis=0)
        shift = float(np.linalg.norm(moved))
        tolerance = TARE_TOLERANCE if self.watchdog is None else self.watchdog.tare_tolerance
        if TARE_DEADBAND <= shift <= tolerance:
            self.bias = self.bias + moved
        return shift

    def _screen(self, inp: SafetyInput, events: list) -> None:
        for e in self.watchdog.check(inp):  # type: ignore[union-attr]
            events.append({"t": e.t, "kind": "safety", "cause": e.cause, "values": e.values})

    def settings(self) -> dict[str, Any]:
        """The controller's settings and what it learned (for the run log)."""
        a = self.admittance
        out: dict[str, Any] = {
            "mass": a.mass, "damping": a.damping, "sigma": a.sigma, "period": a.period,
            "mode": f"position+{self.beat.name}" if self.beat else "admittance",
            # the patient's tissue against the body model's, from the contact dwell
            "stiffness_ratio": self.stiffness_ratio,
            "fitted_ratio": self.fitted_ratio,
            "dwell_ratio": self.dwell_ratio,
            "fit_residual": self.fit_residual,
        }  # fmt: skip
        if self.beat is not None:
            out["correction"] = {"name": self.beat.name, "delta_unit": self.beat.delta_unit,
                                 "lever": self.beat.stroke.lever,
                                 "cycle": self.beat.stroke.cycle}  # fmt: skip
        return out


def _dwell_probe(phase: np.ndarray) -> np.ndarray:
    """The share of the plan's force [-] a press asks for at each sample: 1, then down to
    DWELL_PROBE and back to 1 within the contact dwell (raised cosines between the shares
    of the dwell PROBE_DOWN and PROBE_UP)."""
    gain = np.ones(phase.size)
    dwell = np.flatnonzero(phase == "contact")
    if not dwell.size:
        return gain
    a, b, c, d = (dwell[0] + int(share * dwell.size) for share in (*PROBE_DOWN, *PROBE_UP))
    step = 1.0 - DWELL_PROBE
    gain[a:b] -= step * rise(np.arange(b - a) / max(b - a, 1))
    gain[b:c] = DWELL_PROBE
    gain[c:d] = DWELL_PROBE + step * rise(np.arange(d - c) / max(d - c, 1))
    return gain


def _law_force(law: tuple[float, float, float], depth: Any) -> Any:
    """The force [N] of the fitted law ``(slope, intercept, n)``, f^(1/n) = slope * depth +
    intercept, at ``depth`` [m] (a number or an array)."""
    slope, intercept, n = law
    return np.maximum(slope * depth + intercept, 0.0) ** n


def _depth(contact: ToolContact) -> float:
    """The tool's depth [m] below the skin along the normal (negative above it)."""
    return -contact.height * float(contact.normal[2])


def _tare_end(session: Trajectory, on_body: ToolOnBody, first_contact: int) -> int:
    """The approach sample at which the planned tool comes within :data:`NEAR_SKIN` of
    the skin before the first contact (the session's length if it never does)."""
    if first_contact >= session.n_samples:
        return session.n_samples
    k = first_contact
    while k > 0:
        here = on_body.contact(session.q[k - 1])
        if here.height * float(here.normal[2]) >= NEAR_SKIN:
            break
        k -= 1
    return k


@dataclass(frozen=True)
class CorrectionRoom:
    """What the plan leaves the controller's correction, per session sample.

    Attributes:
        velocity: Room per sample and joint (K, n) [rad/s].
        acceleration: Room (K, n) [rad/s^2].
        jerk: Room (K, n) [rad/s^3].
        span: Bound of the correction itself [rad].
        names: Joint names.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    span: float
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        # every sample's limits checked at once (the least room is positive only if every
        # sample's is), so at() builds them unchecked
        rows = np.stack([self.velocity, self.acceleration, self.jerk])
        if not np.isfinite(rows).all():
            raise InvalidInput("room", "non-finite limits", "finite joint limits")
        object.__setattr__(self, "_whole", self.limits(self.velocity.min(axis=0),
                                                       self.acceleration.min(axis=0),
                                                       self.jerk.min(axis=0)))  # fmt: skip

    def at(self, k: int) -> JointLimits:
        """The correction's limits at sample ``k``."""
        whole = self._whole
        return JointLimits.derived(whole.lower, whole.upper, self.velocity[k],
                                   self.acceleration[k], self.jerk[k], whole.names)  # fmt: skip

    def whole(self) -> JointLimits:
        """The least room over the session: limits that hold at every sample."""
        return self._whole

    def limits(self, velocity: np.ndarray, acceleration: np.ndarray,
               jerk: np.ndarray) -> JointLimits:  # fmt: skip
        """A correction's limits with these derivative limits (n,) and the room's span."""
        span = np.full(len(velocity), self.span)
        return JointLimits(-span, span, velocity, acceleration, jerk, self.names)


def correction_room(
    limits: JointLimits, traj: Trajectory, floor: float = ROOM_FLOOR, span: float = 0.5,
    lookahead: float = LOOKAHEAD, retract: bool = False,
) -> CorrectionRoom:  # fmt: skip
    """What the plan leaves of each joint limit for the controller's correction at each
    sample (at least ``floor`` of it), the correction itself within +-``span`` [rad].

    The plan's velocity, acceleration and jerk (finite differences of the acceleration)
    count on the contact samples (``retract``: and the retract's), over the next
    ``lookahead`` [s]: so ``plan + correction`` respects ``limits`` where the controller
    acts, and the filter has that long to brake to a room that shrinks. Outside contact the
    correction decays to zero, and the approach (often at the limits) would leave it almost
    no room. The retract is where it decays: given the whole limit there, the correction
    and the retract's plan asked joint 2 for 1.44 of its jerk limit at the shipped push's
    release (the press's joint 4: 1.22); counted, 1.10 (the floor). The least room over a
    session (:meth:`CorrectionRoom.whole`, a strike's) is the contact's.
    The shipped press leaves joint 2 10 % of its jerk at its peak's rise and most of it
    elsewhere. With that 10 % over the whole cycle, the correction on x0.3 tissue could
    not follow the release after the peak, and the palm lifted off in the third cycle.
    """
    used = traj.f_d > 0
    if retract:
        used = used | (traj.phase == "retract")
    if used.sum() < 2:
        used = np.ones(traj.n_samples, dtype=bool)
    # jerk by differences between successive contact samples, on both samples
    idx = np.flatnonzero(used)
    step = np.abs(np.diff(traj.ddq[idx], axis=0)) / traj.period
    jerk = np.zeros_like(traj.ddq)
    jerk[idx[1:]] = step
    jerk[idx[:-1]] = np.maximum(jerk[idx[:-1]], step)
    window = max(1, int(round(lookahead / traj.period))) + 1

    def room(limit: np.ndarray, usage: np.ndarray) -> np.ndarray:
        usage = np.where(used[:, None], np.abs(usage), 0.0)
        ahead = np.pad(usage, ((0, window - 1), (0, 0)))
        peak = np.lib.stride_tricks.sliding_window_view(ahead, window, axis=0).max(axis=-1)
        return np.maximum(limit - peak, floor * limit)

    return CorrectionRoom(room(limits.velocity, traj.dq), room(limits.acceleration, traj.ddq),
                          room(limits.jerk, jerk), float(span), limits.names)  # fmt: skip


def correction_limits(
    limits: JointLimits, traj: Trajectory, floor: float = ROOM_FLOOR, span: float = 0.5
) -> JointLimits:
    """Joint limits for the controller's correction that hold over the whole session:
    the least of :func:`correction_room`."""
    return correction_room(limits, traj, floor, span).whole()


def _sensor_acceleration(
    robot: Robot, data: Any, fid: int, traj: Trajectory, k: int, scene: Scene
) -> np.ndarray:
    """Planned linear acceleration (3,) [m/s^2] of the sensor frame in world at sample k."""
    pin.forwardKinematics(robot.model, data, traj.q[k], traj.dq[k], traj.ddq[k])
    pin.updateFramePlacements(robot.model, data)
    acc = pin.getFrameClassicalAcceleration(
        robot.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    ).linear
    return scene.robot_base.rotation @ acc


def stroke_plan(
    session: Trajectory, robot: Robot, scene: Scene, tool: str, threshold: float = 0.5
) -> tuple[StrokePlan, np.ndarray]:
    """The planned beat stroke as a strike correction needs it, and the axis (3,) (world,
    unit) of the paper-eq4 turn.

    Movement 2 is, in each no-contact gap of the technique phase (desired force at most
    ``threshold`` [N]), the samples after the planned tool's highest point: the return
    from the top of the lift to the body. The lever is the flange-to-tool distance at the
    strike (the sample of the largest desired force). The axis is the scene's body axis
    (the stroke's x axis), in the sense that turns the tool into the body there: its sign
    is that of ``(x × r) · (-n)``, ``r`` the flange-to-tool vector, ``n`` the outward
    surface normal under the tool.
    """
    model, data = robot.model, robot.model.createData()
    fid, pid = model.getFrameId(tool), model.getFrameId(robot.flange_frame)
    base = scene.robot_base
    height = np.empty(session.n_samples)
    for k in range(session.n_samples):
        pin.framesForwardKinematics(model, data, session.q[k])
        height[k] = (base * data.oMf[fid]).translation[2]
    gap = (session.phase == "technique") & (session.f_d <= threshold)
    movement2 = np.zeros(session.n_samples, dtype=bool)
    k = 0
    while k < session.n_samples:
        if not gap[k]:
            k += 1
            continue
        end = k
        while end < session.n_samples and gap[end]:
            end += 1
        top = k + int(np.argmax(height[k:end]))
        movement2[top + 1 : end] = True
        k = end
    strike = int(np.argmax(session.f_d))
    pin.framesForwardKinematics(model, data, session.q[strike])
    r = base.rotation @ (data.oMf[fid].translation - data.oMf[pid].translation)
    normal = ToolOnBody(robot, tool, scene).contact(session.q[strike]).normal
    axis = np.asarray(scene.body_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    sense = 1.0 if np.cross(axis, r) @ (-normal) >= 0.0 else -1.0
    timing = session.meta.get("session", {})
    info = session.info
    cycle = float(timing.get("cycle_duration") or 0.0) or (
        1.0 / info.technique_frequency if info is not None and info.technique_frequency
        else session.duration
    )  # fmt: skip
    stroke = StrokePlan(cycle=cycle, return_time=_return_time(session), movement2=movement2,
                        lever=float(np.linalg.norm(r)))  # fmt: skip
    return stroke, sense * axis


def _return_time(traj: Trajectory) -> float:
    """Mean duration [s] of the no-contact gaps between strikes (the return stroke)."""
    contact = traj.f_d > 0.5
    gaps, run = [], 0
    for c in contact:
        if not c:
            run += 1
        elif run:
            gaps.append(run)
            run = 0
    inner = gaps[1:] if len(gaps) > 1 else gaps
    return float(np.median(inner) * traj.period) if inner else 0.2


def _vibration_strokes(session: Trajectory, tissue: Any, mean_force: float,
                       window: int) -> np.ndarray:  # fmt: skip
    """The vibration head's stroke [m] at each session sample: half the range of f_d over
    the vibration period centred there (``window`` samples), over the tissue's tangent
    stiffness at ``mean_force`` [N]; at most the joint's 2 mm and at least 0.05 mm."""
    f = np.asarray(session.f_d, dtype=float)
    pressed = np.flatnonzero(f > 0)
    # out of contact (approach, retract) the force is the contact's nearest: a window at
    # the technique's ends must not read the drop to 0 N as a vibration
    f = np.interp(np.arange(f.size), pressed, f[pressed])
    pad = np.pad(f, (window // 2, window - 1 - window // 2), mode="edge")
    views = np.lib.stride_tricks.sliding_window_view(pad, window)
    half_range = 0.5 * (views.max(axis=1) - views.min(axis=1))
    stiffness = tissue.static_stiffness(tissue.depth_for_force(mean_force))
    return np.clip(half_range / stiffness, 5e-5, VIBRATION_MAX_STROKE)


__all__ = [
    "CONTACT_FORCE",
    "NEAR_SKIN",
    "RELEASE_TIME",
    "ROOM_FLOOR",
    "TARE_DEADBAND",
    "TARE_TIME",
    "VIBRATION_AMPLITUDE",
    "Command",
    "MassageController",
    "Observation",
    "CorrectionRoom",
    "correction_limits",
    "correction_room",
    "stroke_plan",
]
