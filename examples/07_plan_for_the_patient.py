"""Plan a press for the patient in front of the arm: touch them, read their tissue in the
contact dwell, plan for it, touch again to check, then press; beside it the same patient
pressed with the body model's plan.

    python examples/07_plan_for_the_patient.py [OUT_DIR] [--scale 0.3] [--cycles N] [--knots N]

The patient is simulated: every region's tissue ``--scale`` times as stiff as the body
model's, unknown to the controller and the planner. Writes OUT_DIR/press_patient_run.csv
(default: the current folder). Everything printed here is simulated (synthetic) data.

The shipped 200-knot press (the default) rises to its peak at 213 N/s: on a x0.3 patient
the body model's plan cannot follow that rise (measured over 16 s: 1.85 N RMS; planned
for the patient, 0.69 N). A 30-knot plan (``--knots 30``, quick) rises at 35 N/s
and tracks either way.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.pipeline import prepare, prepare_for_patient
from massage_opt.problem import load_problem
from massage_opt.sim.faults import StiffnessStep
from massage_opt.sim.run import simulate


def tracking(log) -> float:
    """RMS [N] of the true tissue force against f_d over the technique."""
    phase = log.mask("technique")
    return float(np.sqrt(np.mean((log.true_force - log.f_d)[phase] ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the run log")
    parser.add_argument("--scale", type=float, default=0.3, help="the patient's stiffness x")
    parser.add_argument("--cycles", type=int, default=1, help="press cycles (7.1 s each)")
    parser.add_argument("--knots", type=int, default=None,
                        help="OCP knots (default: the problem's 200; 30 plan in seconds)")
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    problem = load_problem("press")
    if args.knots:
        problem = problem.with_solver(knots=args.knots)

    def patient() -> list:  # a fault keeps its state: one per run
        return [StiffnessStep(0.0, factor=args.scale)]

    model_plan = prepare(problem, robot, scene, cycles=args.cycles)
    blind = simulate(model_plan.session, robot, scene, faults=patient())
    print(f"planned for the body model: {tracking(blind):.2f} N RMS on the x{args.scale} patient")

    planned = prepare_for_patient(problem, robot, scene, faults=patient(), cycles=args.cycles)
    for k, fit in enumerate(planned.fits, 1):
        print(f"touch {k}: {fit}")
    log = simulate(planned.prepared.session, robot, scene, faults=patient(),
                   body_model=planned.body_model)  # fmt: skip
    out = log.to_csv(Path(args.out) / "press_patient_run.csv")
    print(f"planned for the patient (x{planned.factor:.3g}): {tracking(log):.2f} N RMS; "
          f"run log {out}")  # fmt: skip


if __name__ == "__main__":
    main()
