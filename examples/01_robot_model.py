"""The robot model: JAKA Zu7 + FT 300-S sensor + massage hand.

Prints the tool frames' poses at the home configuration and checks the CasADi kinematics
twin against Pinocchio. Run: python examples/01_robot_model.py [arm]   (zu7, ur5, panda)
"""

import sys

import numpy as np

from massage_opt.model.kinematics import frame_pose, solve_ik
from massage_opt.model.robot import load_robot
from massage_opt.model.twin import CasadiKinematics, check_twin

robot = load_robot(sys.argv[1] if len(sys.argv) > 1 else "zu7")
print(f"{robot.name}: {robot.nq} joints {robot.joint_names}")
print(f"q_home [rad] = {np.round(robot.q_home, 4).tolist()}")
print("tool frames at q_home (base frame): position [m], z axis = pressing direction")
for frame in robot.tool_frames:
    pose = frame_pose(robot, robot.q_home, frame)
    p, z = np.round(pose.translation, 4), np.round(pose.rotation[:, 2], 3)
    print(f"  {frame:<15} p = {p}   z = {z}")

# The twin: CasADi expressions of the same kinematics, for optimisation.
fk = CasadiKinematics(robot).function("palm")
p, R = fk(robot.q_home)
print(f"twin palm position at q_home: {np.round(np.array(p).ravel(), 4)}")
check = check_twin(robot, samples=1000)
print(
    f"twin vs Pinocchio, {check.samples} random configurations: max position error "
    f"{check.max_position_error:.1e} m, rotation {check.max_rotation_error:.1e}, "
    f"Jacobian {check.max_jacobian_error:.1e}"
)

# Inverse kinematics: press the palm 5 cm lower than at home.
target = frame_pose(robot, robot.q_home, "palm")
target.translation = target.translation - np.array([0.0, 0.0, 0.05])
result = solve_ik(robot, target, "palm")
print(
    f"IK palm 5 cm lower: q = {np.round(result.q, 4).tolist()}, error "
    f"{result.position_error:.1e} m, {result.iterations} iterations, "
    f"{result.solve_time * 1e3:.2f} ms"
)
