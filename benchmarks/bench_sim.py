"""Simulated seconds per CPU second of the PyBullet world with the controller in the loop
(admittance, differential IK, Ruckig filter, sensors), per technique and tissue model: the
patch layer (the baseline) beside the analytic skin, in the same run.

    python benchmarks/bench_sim.py [--repeat 3] [--duration 6] [--techniques press push]

Plans once per technique (not timed), then runs ``--repeat`` simulations of ``--duration``
simulated seconds on each tissue model and prints the median real-time factor on the
process's CPU time (the machine's other load does not count), the wall time per control
period, and the speed-up of the skin over the patches. Each run simulates from the start of
the session (the approach, then the technique's first seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.pipeline import prepare
from massage_opt.problem import load_problem
from massage_opt.sim.run import simulate
from massage_opt.sim.world import TISSUE_MODELS

TECHNIQUES = ("beat", "press", "push", "vibrate")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=6.0, help="simulated seconds per run")
    parser.add_argument("--techniques", nargs="+", default=list(TECHNIQUES), choices=TECHNIQUES)
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    print(f"{'technique':<10}{'tissue':<9}{'elements':>9}{'RTF (CPU)':>11}{'min':>7}{'max':>7}"
          f"{'ms/period':>11}{'speed-up':>10}")  # fmt: skip
    for name in args.techniques:
        problem = load_problem(name)
        if name == "beat":  # skip the feasibility search: plan a rate the arm can do
            problem = dataclasses.replace(
                problem, timing=dataclasses.replace(problem.timing, frequency=1.1)
            )
        prepared = prepare(problem.with_solver(knots=40), robot, scene, min_time=args.duration)
        baseline = None
        for tissue in TISSUE_MODELS:
            rtfs, per_period, elements = [], [], 0
            for _ in range(args.repeat):
                t0, w0 = time.process_time(), time.perf_counter()
                log = simulate(prepared.session, robot, scene, duration=args.duration,
                               tissue=tissue)  # fmt: skip
                cpu, wall = time.process_time() - t0, time.perf_counter() - w0
                rtfs.append(log.meta["simulated_time"] / cpu)
                per_period.append(1e3 * wall / len(log.t))
                elements = log.meta["tissue_patches"]
            rtf = statistics.median(rtfs)
            baseline = baseline or rtf
            print(f"{name:<10}{tissue:<9}{elements:>9}{rtf:>11.2f}{min(rtfs):>7.2f}"
                  f"{max(rtfs):>7.2f}{statistics.median(per_period):>11.2f}"
                  f"{rtf / baseline:>9.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
