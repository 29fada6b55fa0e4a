"""Run a planned technique in the PyBullet world under the adaptive admittance loop.

Each control period (8 ms by default) :func:`simulate`:

1. applies the faults (``fault.apply(world, t)``);
2. reads the wrist sensor's held sample and turns it into ``f_e``, the compressive force
   along the outward surface normal under the planned tool position;
3. computes the offset ``x_c`` along the pressing direction: the adaptive admittance
   (press, push, vibrate: :class:`~massage_opt.control.admittance.AdaptiveAdmittance`
   wherever the plan asks for a force) or the beat's cycle-to-cycle correction in position
   mode (:class:`~massage_opt.control.correction.BeatCorrection`, paper eq. 4);
4. turns the offset into joints by damped-least-squares differential IK around the planned
   configuration (:class:`~massage_opt.control.diffik.OffsetIK`) and passes the result
   through the Ruckig online filter, which keeps it within the joint limits;
5. if a watchdog is given, checks the command before sending it
   (``watchdog.check(SafetyInput(...))``, with the region under the tool and the sensor's
   raw reading); on a trip the protective stop
   (:class:`massage_opt.control.safety.ProtectiveStop`) takes over: a jerk-limited retract
   along the surface normal, then hold (its commands still screened for NaN);
6. sends the command; the world interpolates it at the physics rate.

The vibrate technique switches the hand's vibration module on once the measured force has
reached the target (paper section IV), and then feeds the admittance the force averaged
over one vibration period, so the loop holds the mean force and leaves the vibration alone.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._io import write_text_atomic
from ..control.admittance import AdaptiveAdmittance
from ..control.correction import BeatCorrection, CycleLearning
from ..control.diffik import OffsetIK
from ..errors import InvalidInput, SolverFailure
from .world import World

log = logging.getLogger(__name__)

MIN_CYCLES = 5  # cycles needed to resolve a technique's frequency
MIN_TECHNIQUE_TIME = 30.0  # [s] and at least this long (resolution 1/30 Hz)
VIBRATION_AMPLITUDE = 0.001  # [m] vibration head stroke (the joint allows 2 mm)
_RELEASE_TIME = 0.1  # [s] time constant of the offset's return outside contact phases
STROKE_PATCH = 0.03  # [m] tissue grid under a stroke (push)
STATIC_PATCH = 0.04  # [m] under a tool that stays on its target
CONTACT_FORCE = 3.0  # [N] measured force that counts as touching (above noise and inertia)
NEAR_SKIN = 0.01  # [m] planned clearance under which a force is taken as contact


@dataclass
class RunLog:
    """What a simulated run recorded, one row per control period.

    Attributes:
        t: Time (K,) [s] from the start of the trajectory.
        q: Measured arm joint positions (K, n) [rad].
        q_command: Joint commands sent (K, n) [rad].
        tool_pose: Tool frame pose in world from the simulation (K, 7): position [m] and
            quaternion (x, y, z, w).
        f_d: Desired contact force (K,) [N].
        wrist_force: Contact force along the normal from the wrist F/T (K,) [N] (the
            controller's input: held at 100 Hz, noisy, bias removed, payload inertia
            compensated with the planned acceleration).
        plate_force: Force plate under the tissue (K,) [N] (the ZTC-II analog).
        x_c: Commanded offset along the pressing direction (K,) [m] (admittance or beat
            correction, plus the learned feed-forward of a periodic stroke).
        phi: Adaptive term of the admittance (K,) [m/s] (0 in position mode).
        phase: Phase label per row (K,).
        vibration: Whether the vibration module was on (K,).
        true_force: Exact tissue force at the end of each period (K,) [N] (diagnostic).
        events: Safety events and run events (dicts with ``t``, ``cause``, ``values``).
        meta: Technique, tool, region, controller settings, wall time, real-time factor...
    """

    t: np.ndarray
    q: np.ndarray
    q_command: np.ndarray
    tool_pose: np.ndarray
    f_d: np.ndarray
    wrist_force: np.ndarray
    plate_force: np.ndarray
    x_c: np.ndarray
    phi: np.ndarray
    phase: np.ndarray
    vibration: np.ndarray
    true_force: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def period(self) -> float:
        """Control period [s]."""
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else float("nan")

    @property
    def rate(self) -> float:
        """Sample rate of the log [Hz]."""
        return 1.0 / self.period

    def mask(self, phase: str = "technique") -> np.ndarray:
        """Boolean mask of the rows of ``phase``."""
        return self.phase == phase

    @property
    def tripped(self) -> bool:
        """Whether a safety event stopped the run."""
        return any(e.get("kind") == "safety" for e in self.events)

    def columns(self) -> list[str]:
        """CSV column names."""
        n = self.q.shape[1]
        return (
            ["t"]
            + [f"q{i}" for i in range(n)]
            + [f"q_cmd{i}" for i in range(n)]
            + ["tool_x", "tool_y", "tool_z", "tool_qx", "tool_qy", "tool_qz", "tool_qw"]
            + [
                "f_d",
                "wrist_force",
                "plate_force",
                "x_c",
                "phi",
                "vibration",
                "true_force",
                "phase",
            ]
        )

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the log as CSV (a ``#`` header line with the technique), atomically."""
        buf = io.StringIO()
        buf.write(
            f"# massage_opt run log (simulated, PyBullet): {self.meta.get('technique', '')}\n"
        )
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns())
        for k in range(len(self.t)):
            w.writerow(
                [f"{self.t[k]:.6f}"]
                + [f"{v:.6f}" for v in self.q[k]]
                + [f"{v:.6f}" for v in self.q_command[k]]
                + [f"{v:.6f}" for v in self.tool_pose[k]]
                + [
                    f"{self.f_d[k]:.4f}",
                    f"{self.wrist_force[k]:.4f}",
                    f"{self.plate_force[k]:.4f}",
                    f"{self.x_c[k]:.6f}",
                    f"{self.phi[k]:.6f}",
                    int(self.vibration[k]),
                    f"{self.true_force[k]:.4f}",
                    self.phase[k],
                ]
            )
        return write_text_atomic(Path(path), buf.getvalue())


# ------------------------------------------------------------------------ preparing the run


def _cycles_needed(cycle_duration: float, cycles: int | None, min_time: float) -> int:
    if cycles is not None:
        if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
            raise InvalidInput("cycles", cycles, "an integer >= 1")
        return int(cycles)
    return max(MIN_CYCLES, int(math.ceil(min_time / max(cycle_duration, 1e-9))))


def prepare_trajectory(
    plan_or_trajectory: Any,
    robot: Any,
    *,
    scene: Any = None,
    cycles: int | None = None,
    min_time: float = MIN_TECHNIQUE_TIME,
) -> Any:
    """The session trajectory to run: approach + cycles + retract.

    Accepts a :class:`~massage_opt.timing.Trajectory` that already is a session (it has an
    ``approach`` phase: run as given), a single-cycle Trajectory, or a planner
    :class:`~massage_opt.planner.Plan` (retimed with Ruckig on its own timing). A single
    cycle is repeated ``cycles`` times (default: at least 5 cycles and ``min_time``); with
    ``scene`` the approach and retract keep the near-body tool speed limit
    (:func:`massage_opt.timing.session`).
    """
    from ..timing import Trajectory, retime, session

    if isinstance(plan_or_trajectory, Trajectory):
        traj = plan_or_trajectory
        if "approach" in set(traj.phase.tolist()):
            return traj
        cycle = traj
    elif hasattr(plan_or_trajectory, "q") and hasattr(plan_or_trajectory, "t"):
        cycle = retime(plan_or_trajectory, robot.limits, method="ruckig")
    else:
        raise InvalidInput(
            "plan_or_trajectory", type(plan_or_trajectory).__name__, "a Plan or a Trajectory"
        )
    n = _cycles_needed(cycle.duration, cycles, min_time)
    return session(robot.q_home, cycle, n, robot.limits, robot=robot, scene=scene)


def _tool_path(robot: Any, scene: Any, traj: Any, frame: str) -> np.ndarray:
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


def tissue_bounds(robot: Any, scene: Any, traj: Any, frame: str, margin: float = 0.07):
    """World (x, y) ranges [m] the tissue must cover: the planned contact path plus a margin
    (the hand's half size and room for a shifted patient)."""
    p = _tool_path(robot, scene, traj, frame)
    return (
        (float(p[:, 0].min() - margin), float(p[:, 0].max() + margin)),
        (float(p[:, 1].min() - margin), float(p[:, 1].max() + margin)),
    )


# ---------------------------------------------------------------------------- the loop


def simulate(
    plan_or_trajectory: Any,
    *,
    robot: Any = None,
    scene: Any = None,
    duration: float | None = None,
    cycles: int | None = None,
    faults: Iterable[Any] = (),
    watchdog: Any = None,
    progress: Callable[[float, float], None] | None = None,
    controller: AdaptiveAdmittance | None = None,
    physics_rate: float = 1000.0,
    gui: bool = False,
    seed: int = 0,
    min_time: float = MIN_TECHNIQUE_TIME,
    vibration_amplitude: float = VIBRATION_AMPLITUDE,
    patch_size: float | None = None,
    learn: bool | None = None,
) -> RunLog:
    """Execute a plan or trajectory in PyBullet and record the run.

    Args:
        plan_or_trajectory: A planner Plan (one cycle), a one-cycle Trajectory, or a session
            Trajectory (approach + cycles + retract).
        robot: :class:`massage_opt.robot.Robot` (default: the Zu7).
        scene: :class:`massage_opt.body.Scene` (default: the default scene).
        duration: Stop after this much simulated time [s] (default: the whole session).
        cycles: Technique cycles for a one-cycle input (default: >= 5 and >= ``min_time``).
        faults: Objects with ``apply(world, t)`` called every control period.
        watchdog: Optional :class:`massage_opt.control.safety.Watchdog`; ``True`` builds
            :func:`~massage_opt.control.safety.default_watchdog` (the scene's ISO/TS 15066
            limits). Each period it is given the region under the tool (the push stroke
            crosses from the lumbar region into the hip, whose limit is lower).
        progress: Called as ``progress(t, t_end)`` about once per simulated second.
        controller: The admittance (default :class:`AdaptiveAdmittance` at the period).
        physics_rate: Physics rate [Hz] (>= 1000).
        gui: Show the PyBullet GUI.
        seed: Seed of the sensor noise.
        min_time: Least technique time [s] when repeating cycles.
        vibration_amplitude: Stroke of the vibration head [m] (<= 2 mm).
        patch_size: Tissue grid spacing [m] (default: 3 cm for strokes, 4 cm otherwise).
        learn: Add the cycle-to-cycle learned feed-forward
            (:class:`~massage_opt.control.correction.CycleLearning`) to the admittance
            offset; default on for push (a stroke meets the same tissue every cycle).

    Returns:
        A :class:`RunLog`.
    """
    from ..body import default_scene
    from ..robot import load_robot
    from ..timing import OnlineFilter

    robot = load_robot() if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    traj = prepare_trajectory(
        plan_or_trajectory, robot, scene=scene, cycles=cycles, min_time=min_time
    )
    meta = dict(traj.meta)
    technique = str(meta.get("technique", ""))
    frame = str(meta.get("tool") or meta.get("tool_frame") or "palm")
    region = str(meta.get("region", "")) or None
    period = float(traj.period)
    t_end = traj.duration if duration is None else min(float(duration), traj.duration)
    if t_end <= 0:
        raise InvalidInput("duration", duration, "> 0 s")
    faults = list(faults)
    if watchdog is True:
        from ..control.safety import default_watchdog

        # the run's tool and region (a trajectory file may not name them)
        watchdog = default_watchdog(
            robot, scene, _Named(period, {**meta, "tool": frame, "region": region})
        )
    elif watchdog is False:
        watchdog = None

    bounds = tissue_bounds(robot, scene, traj, frame)
    # A stroke slides over the patch grid: a fine grid keeps the caps' bumps small. A tool
    # that stays in place only needs the grid to carry it: coarser is faster.
    spans = max(bounds[0][1] - bounds[0][0], bounds[1][1] - bounds[1][0]) - 2 * 0.07
    patch = patch_size or (STROKE_PATCH if spans > 0.05 else STATIC_PATCH)
    world = World(
        robot,
        scene,
        gui=gui,
        physics_rate=physics_rate,
        control_period=period,
        tissue_bounds=bounds,
        patch_size=patch,
        q0=traj.q[0],
        seed=seed,
    )
    wall0 = time.perf_counter()
    try:
        world.command(traj.q[0])
        world.tare()
        t_offset = world.t  # world time when the trajectory starts [s]
        ctrl = controller or AdaptiveAdmittance(period=period)
        ctrl.reset()
        hold = AdaptiveAdmittance(4.0 * ctrl.mass, 4.0 * ctrl.damping, 0.0, period)
        beat = BeatCorrection() if technique == "beat" else None
        return_time = _return_time(traj) if beat is not None else 0.2
        ik = OffsetIK(robot, frame)
        tech_idx = np.flatnonzero(traj.phase == "technique")
        tech_start = int(tech_idx[0]) if tech_idx.size else traj.n_samples
        n_cycles = int(meta.get("session", {}).get("n_cycles", 1) or 1)
        learner = None
        if learn is None:
            learn = technique == "push"
        if learn and n_cycles > 1 and tech_idx.size >= 2 * n_cycles:
            learner = CycleLearning(int(round(tech_idx.size / n_cycles)))
        # The plan is feasible by construction (retime() checks it); replaying it through a
        # Ruckig filter would lag (a time-optimal move to each next state is not the plan).
        # So the filter smooths the controller's correction only, within the headroom the
        # plan leaves: plan + correction then stays within the joint limits.
        filt_limits = correction_limits(robot.limits, traj)
        filt = OnlineFilter(filt_limits, period)
        filt.reset(np.zeros(robot.nq))
        correction_prev = np.zeros(robot.nq)
        data = robot.model.createData()
        fid = robot.model.getFrameId(frame)
        pdata = robot.model.createData()
        sfid = robot.model.getFrameId(robot.sensor_frame)
        payload = world.payload_mass
        R_base = scene.robot_base.rotation

        def wrist_normal(sample: Any, normal: np.ndarray) -> float:
            if not math.isfinite(sample.stamp):
                return 0.0
            ks = min(max(int(round((sample.stamp - t_offset) / period)), 0), traj.n_samples - 1)
            acc = _sensor_acceleration(robot, pdata, sfid, traj, ks, scene)
            return float((sample.force + payload * acc) @ normal)

        vib_frequency = float(meta.get("technique_frequency") or 7.49)
        vib_window = max(1, int(round(1.0 / (vib_frequency * period))))
        f_hist: deque[float] = deque(maxlen=vib_window)
        fd_hist: deque[float] = deque(maxlen=vib_window)
        reached = 0
        touch_count, touching = 0, False
        contact_idx = np.flatnonzero(traj.f_d > 0)
        first_contact = int(contact_idx[0]) if contact_idx.size else traj.n_samples
        plateau = float(np.mean(traj.f_d[contact_idx])) if contact_idx.size else 0.0
        stop = None
        q_prev = traj.q[0].copy()
        dq_prev = np.zeros(robot.nq)
        x_c = 0.0
        events: list[dict[str, Any]] = []
        rows: dict[str, list] = {
            k: []
            for k in (
                "t",
                "q",
                "q_command",
                "tool_pose",
                "f_d",
                "wrist_force",
                "plate_force",
                "x_c",
                "phi",
                "phase",
                "vibration",
                "true_force",
            )
        }
        next_report = 0.0
        K = int(min(traj.n_samples, math.floor(t_end / period + 1e-9) + 1))
        for k in range(K):
            t = float(traj.t[k])
            for fault in faults:
                fault.apply(world, t)
            q_ref, dq_ref = traj.q[k], traj.dq[k]
            f_d = float(traj.f_d[k]) if world.f_d_override is None else float(world.f_d_override)
            phase = str(traj.phase[k])
            f_ctrl = f_d
            if phase == "approach" and k < first_contact < traj.n_samples:
                # The approach ends in contact: once the tool touches, hold the force the
                # technique starts with instead of pressing on blindly along the plan.
                f_ctrl = float(traj.f_d[first_contact])
            # Planned tool position -> surface normal under it (the controller's model of
            # the body; a shifted patient is not known to it).
            pin.framesForwardKinematics(robot.model, data, q_ref)
            p_world = scene.robot_base.act(data.oMf[fid].translation)
            normal = scene.surface_normal(p_world[0], p_world[1])
            sample = world.wrist.sample
            # Payload compensation, as an F/T driver configured with the hand's mass does:
            # the sensor also feels the hand's inertia m a; a is the planned acceleration
            # of the sensor at the sample's time (the controller knows its own motion).
            f_e = wrist_normal(sample, normal)
            # contact in the approach: the plate-independent test is the wrist force above
            # the payload's inertial noise, seen for a few consecutive periods
            clearance = float((p_world - scene.surface_point(p_world[0], p_world[1])) @ normal)
            near = clearance < NEAR_SKIN
            touch_count = touch_count + 1 if near and f_e > CONTACT_FORCE else 0
            touching = touching or touch_count >= 3
            active = f_ctrl > 0.0 and (f_d > 0.0 or touching)
            if beat is not None:
                x_c = beat.step(t, f_d, f_e, return_time)
                phi = 0.0
            elif active:
                if technique == "vibrate":
                    # The arm holds the mean force (the plan's f_d averaged over one
                    # vibration period); the vibration module makes the oscillation.
                    f_hist.append(f_e)
                    fd_hist.append(f_ctrl)
                    f_mean_d = float(np.mean(fd_hist))
                    if world.vibrating:
                        # a 4x slower loop on the period-averaged force: the average's
                        # half-period delay would make the normal loop ring
                        x_c = hold.step(float(np.mean(f_hist)), f_mean_d)
                    else:
                        x_c = ctrl.step(f_e, f_mean_d)
                        on_target = (
                            f_d > 0 and f_mean_d >= 0.9 * plateau and f_e >= 0.95 * f_mean_d
                        )
                        reached = reached + 1 if on_target else 0
                        if reached >= 3:  # the force has reached its target: vibrate
                            world.vibrate(True, vib_frequency, vibration_amplitude)
                            hold.reset(offset=x_c)
                            events.append(
                                {
                                    "t": t,
                                    "kind": "run",
                                    "cause": "vibration_on",
                                    "values": {"force": f_e, "f_d": f_mean_d},
                                }
                            )
                else:
                    x_c = ctrl.step(f_e, f_ctrl)
                phi = hold.state.phi if world.vibrating else ctrl.state.phi
            else:
                if world.vibrating:
                    world.vibrate(False)
                    events.append({"t": t, "kind": "run", "cause": "vibration_off", "values": {}})
                x_c *= math.exp(-period / _RELEASE_TIME)
                ctrl.reset(offset=x_c)
                phi = 0.0
            x_learn = 0.0
            if learner is not None and phase == "technique" and k >= tech_start:
                # periodic stroke: feed-forward learned from the previous cycles' error
                x_learn = learner.step(k - tech_start, f_d - f_e if active else 0.0)
            d_base = R_base.T @ (-normal)
            q_cmd = ik.solve(q_ref, (x_c + x_learn) * d_base)
            correction = q_cmd - q_ref
            # target velocity of the correction: Ruckig then tracks the moving offset
            # instead of stopping at each period's value (a stop at every step is a lag)
            rate = np.clip(
                (correction - correction_prev) / period,
                -filt_limits.velocity,
                filt_limits.velocity,
            )
            correction_prev = correction
            try:
                state = filt.step(correction, rate)
            except SolverFailure:  # Ruckig's rare numerical failure near zero: restart there
                state = filt.reset(
                    np.asarray(filt.state[0]) if filt.state is not None else correction
                )
            q_send = q_ref + np.asarray(state[0])
            dq_send = dq_ref + np.asarray(state[1])
            if watchdog is not None and stop is None:
                from ..control.safety import SafetyInput

                # the region under the tool now (measured last period), not the plan's
                xy = rows["tool_pose"][-1][:2] if rows["tool_pose"] else p_world[:2]
                try:
                    here = scene.region_at(xy[0], xy[1]).name
                except InvalidInput:  # over no region: the plan's
                    here = region
                new = watchdog.check(
                    SafetyInput(
                        t=t,
                        # the sensor's own reading (world axes, bias removed): a frozen
                        # driver repeats it bit for bit, which the watchdog checks
                        force=np.array(sample.force, dtype=float),
                        sensor_stamp=sample.stamp - t_offset
                        if math.isfinite(sample.stamp)
                        else None,
                        q_command=q_send,
                        q_previous=q_prev,
                        contact_expected=active,
                        desired_force=f_d,
                        region=here,
                        sensor_value=sample.force,
                    )
                )
                for e in new:
                    events.append(
                        {"t": e.t, "kind": "safety", "cause": e.cause, "values": e.values}
                    )
                if watchdog.tripped:
                    stop = _protective_stop(
                        watchdog, robot, frame, normal, q_prev, dq_prev, period, scene
                    )
                    if world.vibrating:
                        world.vibrate(False)
            if stop is not None:
                q_next = np.asarray(stop.step(), dtype=float)
                if watchdog is not None:
                    from ..control.safety import SafetyInput

                    # a tripped watchdog still screens the stop's commands for NaN
                    for e in watchdog.check(
                        SafetyInput(t, 0.0, None, q_next, q_prev, desired_force=0.0)
                    ):
                        events.append(
                            {"t": e.t, "kind": "safety", "cause": e.cause, "values": e.values}
                        )
                if not np.all(np.isfinite(q_next)):
                    q_next = q_prev.copy()  # hold rather than send a NaN
                dq_send = (q_next - q_prev) / period
                q_send = q_next
            world.command(q_send, dq_send)
            res = world.step()
            q_prev, dq_prev = q_send, dq_send
            pose = world.frame_pose(frame, res.q)
            quat = pin.Quaternion(pose.rotation)
            rows["t"].append(t)
            rows["q"].append(res.q)
            rows["q_command"].append(q_send)
            rows["tool_pose"].append([*pose.translation, quat.x, quat.y, quat.z, quat.w])
            rows["f_d"].append(f_d)
            rows["wrist_force"].append(wrist_normal(res.wrist, normal))
            rows["plate_force"].append(res.plate)
            rows["x_c"].append(x_c + x_learn)
            rows["phi"].append(phi)
            rows["phase"].append(phase if stop is None else "protective_stop")
            rows["vibration"].append(world.vibrating)
            rows["true_force"].append(res.true_contact)
            if progress is not None and t >= next_report:
                progress(t, t_end)
                next_report = t + 1.0
        wall = time.perf_counter() - wall0
    finally:
        world.close()
    sim_time = float(rows["t"][-1] + period) if rows["t"] else 0.0
    meta.update(
        {
            "technique": technique,
            "tool": frame,
            "region": region,
            "period": period,
            "physics_rate": physics_rate,
            "wall_time": wall,
            "simulated_time": sim_time,
            "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
            "controller": {
                "mass": ctrl.mass,
                "damping": ctrl.damping,
                "sigma": ctrl.sigma,
                "period": ctrl.period,
                "mode": "position+eq4" if beat else "admittance",
            },
            "tissue_patches": world.tissue.n,
            "tissue_bounds": bounds,
            "watchdog": watchdog is not None,
            "safety_events": sum(e.get("kind") == "safety" for e in events),
            "synthetic": True,
        }
    )
    if beat is not None:
        meta["beat_strikes"] = [s.__dict__ for s in beat.strikes]
    if learner is not None:
        meta["learning"] = {"cycles": learner.cycles, "cycle_rms": learner.history}
    arr = {k: np.asarray(v) for k, v in rows.items()}
    return RunLog(
        arr["t"],
        arr["q"],
        arr["q_command"],
        arr["tool_pose"],
        arr["f_d"],
        arr["wrist_force"],
        arr["plate_force"],
        arr["x_c"],
        arr["phi"],
        np.asarray(rows["phase"], dtype=object),
        arr["vibration"].astype(bool),
        arr["true_force"],
        events,
        meta,
    )


def correction_limits(limits: Any, traj: Any, floor: float = 0.1, span: float = 0.5) -> Any:
    """Joint limits for the controller's correction: what the plan leaves of each limit
    (at least ``floor`` of it), the correction itself within +-``span`` [rad].

    Velocity, acceleration and jerk of the plan are its sampled peaks over the contact
    samples (jerk by finite differences of the acceleration), so ``plan + correction``
    respects ``limits`` where the controller acts; outside contact the correction decays
    to zero.
    """
    from ..limits import JointLimits

    def room(limit: np.ndarray, used: np.ndarray | float) -> np.ndarray:
        return np.maximum(limit - used, floor * limit)

    # The correction acts where the plan is in contact; the approach and retract (often at
    # the limits) would leave it almost no room.
    used = traj.f_d > 0
    if used.sum() < 2:
        used = np.ones(traj.n_samples, dtype=bool)
    dq, ddq = traj.dq[used], traj.ddq[used]
    jerk = np.abs(np.diff(ddq, axis=0)).max(axis=0) / traj.period if len(ddq) > 1 else 0.0
    return JointLimits(
        lower=np.full(limits.n, -span),
        upper=np.full(limits.n, span),
        velocity=room(limits.velocity, np.abs(dq).max(axis=0)),
        acceleration=room(limits.acceleration, np.abs(ddq).max(axis=0)),
        jerk=room(limits.jerk, jerk),
        names=limits.names,
    )


def _sensor_acceleration(
    robot: Any, data: Any, fid: int, traj: Any, k: int, scene: Any
) -> np.ndarray:
    """Planned linear acceleration (3,) [m/s^2] of the sensor frame in world at sample k."""
    pin.forwardKinematics(robot.model, data, traj.q[k], traj.dq[k], traj.ddq[k])
    pin.updateFramePlacements(robot.model, data)
    acc = pin.getFrameClassicalAcceleration(
        robot.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    ).linear
    return scene.robot_base.rotation @ acc


def _return_time(traj: Any) -> float:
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


@dataclass
class _Named:
    """What :func:`~massage_opt.control.safety.default_watchdog` reads of a trajectory."""

    period: float
    meta: dict[str, Any]
    phase: tuple = ()


def _protective_stop(watchdog, robot, frame, normal, q, dq, period, scene):
    """The watchdog's protective stop if it provides one, else the safety module's."""
    if hasattr(watchdog, "protective_stop"):
        return watchdog.protective_stop(
            robot=robot,
            tool_frame=frame,
            normal=normal,
            q=q,
            dq=dq,
            period=period,
            robot_base=scene.robot_base,
        )
    from ..control.safety import ProtectiveStop

    return ProtectiveStop(
        robot, frame, normal, q, dq=dq, period=period, robot_base=scene.robot_base
    )


__all__ = [
    "MIN_CYCLES",
    "MIN_TECHNIQUE_TIME",
    "RunLog",
    "correction_limits",
    "prepare_trajectory",
    "simulate",
    "tissue_bounds",
]
