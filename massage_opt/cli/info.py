"""``massage-opt info``: the robot, its joints and limits, the tool frames at home, an IK
check, and with ``--twin`` a check of the CasADi kinematics twin against Pinocchio (it
imports CasADi: without it the command starts in well under a second)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import time

import numpy as np

from massage_opt._io import jsonable
from massage_opt.cli import add_command
from massage_opt.model.kinematics import frame_pose, solve_ik
from massage_opt.model.robot import KNOWN_ARMS, load_robot


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "info")
    parser.add_argument("--arm", default="zu7", help=f"arm model, one of {', '.join(KNOWN_ARMS)}")
    parser.add_argument(
        "--twin", action="store_true", help="also check the CasADi twin against Pinocchio"
    )
    parser.add_argument(
        "--samples", type=int, default=1000, help="random configurations for the twin check"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = load_robot(args.arm)
    lim = robot.limits
    print(f"robot: {robot.name} + FT 300-S + massage hand ({robot.nq} arm joints)")
    print(f"urdf:  {robot.urdf_path}")
    print()
    print(f"{'joint':<22}{'lower':>9}{'upper':>9}{'vel':>8}{'acc':>8}{'jerk':>8}{'q_home':>9}")
    print(f"{'':<22}{'[rad]':>9}{'[rad]':>9}{'[r/s]':>8}{'[r/s2]':>8}{'[r/s3]':>8}{'[rad]':>9}")
    for i, name in enumerate(robot.joint_names):
        print(
            f"{name:<22}{lim.lower[i]:>9.3f}{lim.upper[i]:>9.3f}{lim.velocity[i]:>8.2f}"
            f"{lim.acceleration[i]:>8.1f}{lim.jerk[i]:>8.0f}{robot.q_home[i]:>9.4f}"
        )
    fm = robot.full_model
    hand = []
    for name in robot.hand_joint_names:
        j = fm.joints[fm.getJointId(name)]
        kind = "prismatic [m]" if j.shortname().startswith("JointModelP") else "revolute [rad]"
        lo, hi = fm.lowerPositionLimit[j.idx_q], fm.upperPositionLimit[j.idx_q]
        hand.append(f"{name} ({kind}, {lo:g} .. {hi:g})")
    print(f"hand joints: {'; '.join(hand)}")
    print()
    print("frames at q_home, in the robot base frame:")
    print(f"{'frame':<16}{'position [m]':>26}   {'z axis (pressing direction)':>28}")
    frames = (*robot.tool_frames, robot.sensor_frame, robot.flange_frame)
    poses = {frame: frame_pose(robot, robot.q_home, frame) for frame in frames}
    for frame, pose in poses.items():
        p = "  ".join(f"{v:+.4f}" for v in pose.translation)
        z = "  ".join(f"{v:+.3f}" for v in pose.rotation[:, 2])
        print(f"{frame:<16}{p:>26}   {z:>28}")
    print()
    if args.twin:
        # on demand, as the subcommands are (massage_opt.cli): the twin imports CasADi
        twin = importlib.import_module("massage_opt.model.twin")
        check = twin.check_twin(robot, samples=args.samples)
        print(
            f"CasADi twin vs Pinocchio on {check.samples} random configurations, "
            f"{len(check.frames)} frames: max position error {check.max_position_error:.2e} "
            f"m, rotation {check.max_rotation_error:.2e}, Jacobian (AD) "
            f"{check.max_jacobian_error:.2e}"
        )
    target = frame_pose(robot, robot.q_home + 0.2, "palm")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        result = solve_ik(robot, target, "palm")
        times.append(time.perf_counter() - t0)
    args.summary = jsonable({
        "robot": robot.name, "urdf": str(robot.urdf_path),
        "joints": [{"name": name, "lower": lim.lower[i], "upper": lim.upper[i],
                    "velocity": lim.velocity[i], "acceleration": lim.acceleration[i],
                    "jerk": lim.jerk[i], "q_home": robot.q_home[i]}
                   for i, name in enumerate(robot.joint_names)],
        "frames_at_home": {frame: {"position": pose.translation, "z_axis": pose.rotation[:, 2]}
                           for frame, pose in poses.items()},
        "twin": dataclasses.asdict(check) if args.twin else None,
        "ik": {"position_error": result.position_error, "iterations": result.iterations,
               "time": float(np.median(times))},
        "units": {"lower": "rad", "upper": "rad", "velocity": "rad/s",
                  "acceleration": "rad/s^2", "jerk": "rad/s^3", "position": "m",
                  "position_error": "m", "time": "s"},
    })  # fmt: skip
    print(
        f"IK of the palm from q_home to q_home + 0.2 rad: position error "
        f"{result.position_error:.1e} m, {result.iterations} iterations, "
        f"{np.median(times) * 1e3:.2f} ms (median of 5)"
    )
    return 0
