"""Run a session in the PyBullet world: the loop of plant, sensors, controller and log.

Each control period (8 ms by default) :func:`simulate`:

1. applies the faults to the part of the world they model (the tissue, the body, a sensor)
   and lets a corrupted-reference fault change the desired force the controller is given;
2. reads the wrist sensor's held sample and gives it, with the last measured joints, to the
   :class:`~massage_opt.control.controller.MassageController`, which returns the command
   (and has its watchdog screen it);
3. sends the command and switches the hand's vibration module as the controller says; the
   world interpolates the command at the physics rate;
4. logs the period.

The session is made by the stages before (:func:`massage_opt.pipeline.prepare`): the loop
never plans or retimes. The same controller drives a real arm at 8 ms
(``examples/06_controller_loop.py``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from massage_opt.control.admittance import AdaptiveAdmittance
from massage_opt.control.controller import (
    Command,
    MassageController,
    Observation,
)
from massage_opt.control.correction import StrikeCorrection
from massage_opt.errors import InvalidInput
from massage_opt.model.body import Scene
from massage_opt.model.robot import Robot
from massage_opt.model.station import Station
from massage_opt.planner.plan import PlanInfo
from massage_opt.safety import SafetyLimits, Watchdog, command_use
from massage_opt.sim.faults import Fault, ReferenceFault, parse_fault
from massage_opt.sim.log import RunLog
from massage_opt.sim.world import DEFAULT_TISSUE, ArmHandle, ArmStep, World
from massage_opt.timing.trajectory import Trajectory

log = logging.getLogger(__name__)

STROKE_PATCH = 0.025  # [m] tissue grid under a stroke (push)
STATIC_PATCH = 0.04  # [m] under a tool that stays on its target
_TISSUE_MARGIN = 0.07  # [m] the hand's half size and room for a shifted patient


def _tool_path(robot: Robot, scene: Scene, traj: Trajectory, frame: str) -> np.ndarray:
    """World positions (K', 3) of the tool along the planned contact samples."""
    data = robot.model.createData()
    fid = robot.model.getFrameId(frame)
    idx = np.flatnonzero(traj.f_d > 0)
    if idx.size == 0:
        idx = np.arange(traj.n_samples)
    out = []
    for k in idx[:: max(1, idx.size // 400)]:
        pin.framesForwardKinematics(robot.model, data, traj.q[k])
        out.append((scene.robot_base * data.oMf[fid]).translation.copy())
    return np.array(out)


def tissue_bounds(
    robot: Robot, scene: Scene, traj: Trajectory, frame: str, margin: float = _TISSUE_MARGIN
) -> tuple[tuple[float, float], tuple[float, float]]:
    """World (x, y) ranges [m] the tissue must cover: the planned contact path plus a margin
    (the hand's half size and room for a shifted patient)."""
    p = _tool_path(robot, scene, traj, frame)
    return (
        (float(p[:, 0].min() - margin), float(p[:, 0].max() + margin)),
        (float(p[:, 1].min() - margin), float(p[:, 1].max() + margin)),
    )


def simulate(
    session: Trajectory,
    robot: Robot,
    scene: Scene,
    *,
    duration: float | None = None,
    faults: Iterable[Fault] | None = None,
    watchdog: Watchdog | bool | None = None,
    progress: Callable[[float, float], None] | None = None,
    controller: AdaptiveAdmittance | None = None,
    physics_rate: float = 1000.0,
    gui: bool = False,
    seed: int = 0,
    vibration_amplitude: float | None = None,
    patch_size: float | None = None,
    learn: bool | None = None,
    correction: str | StrikeCorrection | None = None,
    tissue: str = DEFAULT_TISSUE,
    body_model: Scene | None = None,
) -> RunLog:
    """Execute a session trajectory in PyBullet under the massage controller; record it.

    Args:
        session: The session (approach, technique cycles, retract) at the control period:
            ``pipeline.prepare(...).session``, or a loaded trajectory file.
        robot: :class:`massage_opt.model.robot.Robot`.
        scene: :class:`massage_opt.model.body.Scene`.
        duration: Stop after this much simulated time [s] (default: the whole session).
        faults: :class:`~massage_opt.sim.faults.Fault` objects, applied every period; None
            (default): the problem file's ``[[faults]]``, which the plan carries
            (``session.meta["faults"]``, command-line spellings), if any.
        watchdog: A :class:`~massage_opt.safety.Watchdog`; ``True`` builds one with
            the scene's ISO/TS 15066 limits for the session's tool and region. Each period
            it is given the region under the tool (the push stroke crosses from the lumbar
            region into the hip, whose limit is lower).
        progress: Called as ``progress(t, t_end)`` about once per simulated second.
        controller: The admittance (default :class:`AdaptiveAdmittance` at the period).
        physics_rate: Physics rate [Hz] (>= 1000).
        gui: Show the PyBullet GUI.
        seed: Seed of the sensor noise.
        vibration_amplitude: Stroke of the vibration head [m] (<= 2 mm); None: it follows
            the desired force's envelope (:class:`~massage_opt.control.MassageController`).
        patch_size: Tissue grid spacing [m] (default: 2.5 cm for strokes, 4 cm otherwise).
        learn: Cycle-to-cycle learned feed-forward (default on for push).
        correction: The beat's strike correction, ``"depth"`` or ``"paper-eq4"``
            (:data:`massage_opt.control.correction.CORRECTIONS`) or a
            :class:`~massage_opt.control.correction.StrikeCorrection`; None: the problem
            file's ``[control] correction`` (the session's meta), else ``"depth"``.
        tissue: The tissue model, one of :data:`massage_opt.sim.world.TISSUE_MODELS` (default
            the analytic skin, :data:`~massage_opt.sim.world.DEFAULT_TISSUE`).
        body_model: The body the controller knows (its tissue law, against which the
            contact dwell fits the patient), default ``scene``: e.g. a patient's fitted
            model (:func:`massage_opt.pipeline.fit_patient`), the session planned for it.
            The world simulates ``scene`` with ``faults``: the patient as they are.

    Returns:
        A :class:`RunLog`.

    Raises:
        InvalidInput: ``session`` is not a session trajectory, or a bad duration.
    """
    if (
        not isinstance(session, Trajectory)
        or session.info is None
        or "approach" not in set(session.phase.tolist())
    ):
        raise InvalidInput(
            "session", type(session).__name__,
            "a planned session Trajectory (massage_opt.pipeline.prepare(...).session)",
        )  # fmt: skip
    meta = dict(session.meta)
    frame = session.info.tool
    region = session.info.region or next(iter(scene.regions))
    period = float(session.period)
    t_end = session.duration if duration is None else min(float(duration), session.duration)
    if not t_end > 0:
        raise InvalidInput("duration", duration, "> 0 s")
    faults = problem_faults(session) if faults is None else list(faults)
    if watchdog is True:
        watchdog = Watchdog(SafetyLimits.from_scene(scene), robot.limits, period, region, frame)
    elif watchdog is False:
        watchdog = None

    bounds = tissue_bounds(robot, scene, session, frame)
    world = World(
        robot, scene, gui=gui, physics_rate=physics_rate, control_period=period,
        tissue_bounds=bounds, patch_size=_patch(bounds, patch_size), q0=session.q[0], seed=seed,
        tissue=tissue,
    )  # fmt: skip
    try:
        world.command(session.q[0])
        world.tare()
        loop = _ArmLoop(world.arms[0], session, robot, body_model or scene, watchdog or None,
                        world.t, controller=controller, learn=learn, correction=correction,
                        vibration_amplitude=vibration_amplitude)  # fmt: skip
        wall = _run_loop(world, [loop], [], faults, t_end, progress, own_contact=False)
    finally:
        world.close()
    return loop.log(meta, world, wall, physics_rate, bounds, watchdog is not None)


def problem_faults(session: Trajectory) -> list[Fault]:
    """The faults the session's problem file asked for (``meta["faults"]``), built anew
    (a fault keeps its state: each run needs its own)."""
    return [parse_fault(spec) for spec in session.meta.get("faults", [])]


def _patch(bounds: Any, patch_size: float | None) -> float:
    # A stroke slides over the patch grid: the caps' bumps, pitch^2 / (8 cap_radius), make
    # its force ripple (the push at 3 cm: 2.35 N RMS after each landing's first second, at
    # 2.5 cm 1.91 N; about 128 patches crash PyBullet). A tool that stays in place only
    # needs the grid to carry it: coarser is faster.
    spans = max(bounds[0][1] - bounds[0][0], bounds[1][1] - bounds[1][0]) - 2 * _TISSUE_MARGIN
    return patch_size or (STROKE_PATCH if spans > 0.05 else STATIC_PATCH)


class _ArmLoop:
    """One working arm in the loop: its controller, what it logs, its events."""

    def __init__(self, handle: ArmHandle, session: Trajectory, robot: Robot, scene: Scene,
                 watchdog: Watchdog | None, t_offset: float, **options: Any) -> None:  # fmt: skip
        self.handle, self.session, self.t_offset = handle, session, t_offset
        self.tool = _info(session).tool
        self.ctrl = MassageController(session, robot, scene, payload_mass=handle.payload_mass,
                                      watchdog=watchdog, admittance=options.pop("controller"),
                                      **options)  # fmt: skip
        self.rows: dict[str, list] = {k: [] for k in _COLUMNS}
        self.events: list[dict[str, Any]] = []
        self.q_measured: np.ndarray | None = None
        self.cmd: Command | None = None

    def command(self, k: int, f_d: float | None) -> Command:
        """Read the arm's sensor, step its controller, send the command (sample ``k``)."""
        t = float(self.session.t[k])
        sample = self.handle.wrist.sample
        stamp = sample.stamp - self.t_offset if math.isfinite(sample.stamp) else None
        cmd = self.ctrl.step(Observation(t, sample.force, stamp, self.q_measured), f_d=f_d)
        self.events.extend(cmd.events)
        if cmd.vibration is not None:
            on, frequency, amplitude = cmd.vibration
            self.handle.vibrate(True, frequency, amplitude) if on else self.handle.vibrate(False)
        self.handle.command(cmd.q, cmd.dq)
        self.cmd = cmd
        return cmd

    def record(self, t: float, arm: ArmStep, plate: float, true_force: float) -> float:
        """Log the period; return the arm's measured normal force [N]."""
        cmd = self.cmd
        assert cmd is not None  # command() ran this period
        self.q_measured = arm.q
        pose = self.handle.frame_pose(self.tool, arm.q)
        quat = pin.Quaternion(pose.rotation)
        stamp = arm.wrist.stamp - self.t_offset if math.isfinite(arm.wrist.stamp) else None
        wrist = self.ctrl.normal_force(arm.wrist.force, stamp)
        for key, value in (
            ("t", t), ("q", arm.q), ("q_command", cmd.q),
            ("tool_pose", [*pose.translation, quat.x, quat.y, quat.z, quat.w]),
            ("f_d", cmd.f_d), ("wrist_force", wrist), ("plate_force", plate), ("x_c", cmd.x_c),
            ("phi", cmd.phi), ("phase", cmd.phase), ("vibration", self.handle.vibrating),
            ("true_force", true_force),
        ):  # fmt: skip
            self.rows[key].append(value)
        return wrist

    def log(self, meta: dict[str, Any], world: World, wall: float, physics_rate: float,
            bounds: Any, watchdog: bool) -> RunLog:  # fmt: skip
        """The arm's :class:`RunLog`."""
        rows, ctrl, period = self.rows, self.ctrl, float(self.session.period)
        sim_time = float(rows["t"][-1] + period) if rows["t"] else 0.0
        meta = {
            **meta,
            "period": period,
            "physics_rate": physics_rate,
            "wall_time": wall,
            "simulated_time": sim_time,
            "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
            "controller": ctrl.settings(),
            "tissue": world.tissue.kind,
            "tissue_patches": world.tissue.n,
            "tissue_bounds": bounds,
            # where the arm stands (world): x, y, z [m], quaternion x, y, z, w (a replay
            # places a station's arms from it)
            "base": pin.SE3ToXYZQUAT(self.handle.base).tolist(),
            "arm": self.handle.name,
            "watchdog": watchdog,
            "safety_events": sum(e.get("kind") == "safety" for e in self.events),
            "synthetic": True,
        }
        if ctrl.beat is not None:
            meta["beat_strikes"] = [s.__dict__ for s in ctrl.beat.strikes]
            meta["beat_correction"] = ctrl.beat.name
        if ctrl.learner is not None:
            meta["learning"] = {"cycles": ctrl.learner.cycles, "cycle_rms": ctrl.learner.history}
        arr = {k: np.asarray(v) for k, v in rows.items() if k != "phase"}
        if len(arr["t"]) >= 4:  # what the commands asked of the arm, judged after the run
            meta["command_use"] = command_use(arr["q_command"], period, ctrl.robot.limits,
                                              arr["t"]).to_dict()  # fmt: skip
        return RunLog(
            arr["t"], arr["q"], arr["q_command"], arr["tool_pose"], arr["f_d"],
            arr["wrist_force"], arr["plate_force"], arr["x_c"], arr["phi"],
            np.asarray(rows["phase"], dtype=object), arr["vibration"].astype(bool),
            arr["true_force"], self.events, meta, self.session.info,
        )  # fmt: skip


def _run_loop(
    world: World,
    loops: list[_ArmLoop],
    idle: list[tuple[ArmHandle, Trajectory]],
    faults: list[Fault],
    t_end: float,
    progress: Callable[[float, float], None] | None,
    *,
    own_contact: bool,
    total_trip: float | None = None,
) -> float:
    """Run the periods up to ``t_end`` [s]; return the wall time [s]. ``own_contact``: each
    arm logs its own hand's true force (else the whole tissue's); ``total_trip``: stop
    every arm when the arms' measured forces add up to more [N]."""
    session = loops[0].session
    period = float(session.period)
    wall0 = time.perf_counter()
    next_report = 0.0
    stopped = False
    K = int(min(session.n_samples, math.floor(t_end / period + 1e-9) + 1))
    for k in range(K):
        t = float(session.t[k])
        f_d = None
        for fault in faults:
            if isinstance(fault, ReferenceFault):
                f_d = fault.desired_force(t, f_d)
            else:
                fault.apply(world, t)
        for loop in loops:
            loop.command(k, f_d)
        for handle, hold in idle:
            handle.command(hold.q[min(k, hold.n_samples - 1)])
        res = world.step()
        steps = {a.name: a for a in res.arms}
        total = 0.0
        for loop in loops:
            arm = steps[loop.handle.name]
            true = arm.contact if own_contact else res.true_contact
            total += loop.record(t, arm, res.plate, true)
        if len(loops) > 1 and not stopped:
            tripped = [lp for lp in loops if lp.ctrl.stop is not None]
            over = total_trip is not None and total > total_trip
            if tripped or over:
                stopped = True  # one arm's stop, or the pair's total, stops both
                cause = "total_force" if over else "other_arm"
                for lp in loops:
                    if lp.ctrl.stop is None:
                        lp.ctrl.request_stop()
                        lp.events.append({"t": t, "kind": "safety", "cause": cause,
                                          "values": {"total_force": total,
                                                     "limit": total_trip}})  # fmt: skip
        if progress is not None and t >= next_report:
            progress(t, t_end)
            next_report = t + 1.0
    return time.perf_counter() - wall0


@dataclass
class StationRun:
    """A simulated station run.

    Attributes:
        logs: Arm name -> its :class:`RunLog` (working arms): its own wrist channel, its
            hand's true force; ``plate_force`` is the plate's, the sum of every hand.
        idle: The arms that held their parked pose.
        combined: The station as one log: ``f_d`` and ``wrist_force`` summed over the
            arms, the plate, the union of the arms' technique phases (the first working
            arm's joints and tool). What the expert's plate saw of two hands.
        meta: Wall and simulated time, real-time factor, the least distances.
    """

    logs: dict[str, RunLog]
    idle: tuple[str, ...]
    combined: RunLog
    meta: dict[str, Any]


def _info(session: Trajectory) -> PlanInfo:
    if session.info is None:
        raise InvalidInput("session", "a trajectory without plan info",
                           "a planned session (massage_opt.pipeline.prepare_station)")
    return session.info


def combine_logs(logs: dict[str, RunLog]) -> RunLog:
    """One log of several arms' (:attr:`StationRun.combined`)."""
    first = next(iter(logs.values()))
    if len(logs) == 1:
        return first
    phases = np.array(first.phase, dtype=object)
    for log in logs.values():
        phases = np.where(phases == "technique", phases, log.phase)
    return dataclasses.replace(
        first,
        f_d=np.sum([lg.f_d for lg in logs.values()], axis=0),
        wrist_force=np.sum([lg.wrist_force for lg in logs.values()], axis=0),
        phase=phases,
        vibration=np.any([lg.vibration for lg in logs.values()], axis=0),
        true_force=np.sum([lg.true_force for lg in logs.values()], axis=0),
        events=[e for lg in logs.values() for e in lg.events],
        meta={**first.meta, "arms": list(logs),
              "safety_events": sum(lg.meta.get("safety_events", 0) for lg in logs.values()),
              **_most_asked(logs)},
    )  # fmt: skip


def _most_asked(logs: dict[str, RunLog]) -> dict[str, Any]:
    """``command_use`` of the arm whose commands used the largest share of a limit (each
    arm's log has its own)."""
    uses = [lg.meta["command_use"] for lg in logs.values() if "command_use" in lg.meta]
    if not uses:
        return {}
    return {"command_use": max(uses, key=lambda u: max(u["velocity"], u["acceleration"],
                                                       u["jerk"]))}  # fmt: skip


def simulate_station(
    station: Station,
    sessions: dict[str, Trajectory],
    *,
    duration: float | None = None,
    faults: Iterable[Fault] = (),
    watchdog: bool = False,
    progress: Callable[[float, float], None] | None = None,
    physics_rate: float = 1000.0,
    gui: bool = False,
    seed: int = 0,
    patch_size: float | None = None,
    tissue: str = DEFAULT_TISSUE,
) -> StationRun:
    """Execute a station's sessions (:func:`massage_opt.pipeline.prepare_station`) in one
    PyBullet world on one mannequin: each working arm under its own controller with its
    own wrist sensor (and, with ``watchdog``, its own watchdog); the idle arms hold.
    ``tissue`` is the tissue model (:data:`massage_opt.sim.world.TISSUE_MODELS`).

    With ``watchdog`` a trip of one arm stops every arm, and so does the arms' measured
    total force on the region above its trip level (ISO/TS 15066 limit less the margin).
    Faults act on the world (the first arm's sensor for a sensor fault).

    Raises:
        InvalidInput: A session per arm of the station is missing, or a bad duration.
    """
    missing = [a.name for a in station.arms if a.name not in sessions]
    if missing:
        raise InvalidInput("sessions", sorted(sessions), f"one trajectory per arm ({missing})")
    working = [a for a in station.arms if "approach" in set(sessions[a.name].phase.tolist())
               and sessions[a.name].info is not None]  # fmt: skip
    if not working:
        raise InvalidInput("sessions", sorted(sessions), "at least one planned session")
    lead = sessions[working[0].name]
    info = _info(lead)
    period = float(lead.period)
    t_end = lead.duration if duration is None else min(float(duration), lead.duration)
    if not t_end > 0:
        raise InvalidInput("duration", duration, "> 0 s")
    boxes = [tissue_bounds(a.robot, a.scene, sessions[a.name], _info(sessions[a.name]).tool)
             for a in working]  # fmt: skip
    bounds = ((min(b[0][0] for b in boxes), max(b[0][1] for b in boxes)),
              (min(b[1][0] for b in boxes), max(b[1][1] for b in boxes)))  # fmt: skip
    first, others = station.arms[0], station.arms[1:]
    world = World(
        first.robot, first.scene, gui=gui, physics_rate=physics_rate, control_period=period,
        tissue_bounds=bounds, patch_size=_patch(bounds, patch_size), tissue=tissue,
        q0=sessions[first.name].q[0], seed=seed, first_arm_name=first.name,
        more_arms=[(a.name, a.robot, a.base, sessions[a.name].q[0]) for a in others],
    )  # fmt: skip
    limits = SafetyLimits.from_scene(station.scene)
    region = info.region or next(iter(station.scene.regions))
    try:
        for a in station.arms:
            world.arm(a.name).command(sessions[a.name].q[0])
        world.tare()
        loops = []
        for a in working:
            dog = (Watchdog(limits, a.robot.limits, period, region, info.tool)
                   if watchdog else None)  # fmt: skip
            loops.append(_ArmLoop(world.arm(a.name), sessions[a.name], a.robot, a.scene, dog,
                                  world.t, controller=None))  # fmt: skip
        idle = [(world.arm(a.name), sessions[a.name]) for a in station.arms if a not in working]
        trip = limits.trip_force(region, info.tool) if watchdog else None
        wall = _run_loop(world, loops, idle, list(faults), t_end, progress, own_contact=True,
                         total_trip=trip)  # fmt: skip
        logs = {lp.handle.name: lp.log(dict(lp.session.meta), world, wall, physics_rate,
                                       bounds, watchdog) for lp in loops}  # fmt: skip
        plate = np.asarray(loops[0].rows["plate_force"], dtype=float)
        tissue = [float(x) for x in plate]  # the plate is every hand's
    finally:
        world.close()
    combined = combine_logs(logs)
    if len(logs) > 1:
        combined = dataclasses.replace(combined, true_force=np.asarray(tissue))
    sim_time = float(combined.t[-1] + period) if len(combined.t) else 0.0
    meta = {"arms": [a.name for a in station.arms], "working": list(logs),
            "wall_time": wall, "simulated_time": sim_time,
            "real_time_factor": sim_time / wall if wall > 0 else float("nan")}  # fmt: skip
    return StationRun(logs, tuple(a.name for a in station.arms if a not in working), combined,
                      meta)  # fmt: skip


_COLUMNS = ("t", "q", "q_command", "tool_pose", "f_d", "wrist_force", "plate_force", "x_c",
            "phi", "phase", "vibration", "true_force")  # fmt: skip


__all__ = ["STATIC_PATCH", "STROKE_PATCH", "StationRun", "combine_logs", "problem_faults",
           "simulate", "simulate_station", "tissue_bounds"]  # fmt: skip
