"""Simulated seconds per CPU second of the PyBullet world with the controller in the loop
(admittance, differential IK, Ruckig filter, sensors), per technique and tissue model: the
patch layer (the baseline) beside the analytic skin, in the same run.

    python benchmarks/bench_sim.py [--repeat 3] [--duration 6 [18 ...]]
        [--patch-size 0.04 [0.02 ...]] [--techniques press push]

Plans once per technique (not timed), then runs ``--repeat`` simulations of each
``--duration`` [simulated s] on each tissue model (the patch layer at each ``--patch-size``
[m]: its contact size, in patches under the tool's region) and prints the median real-time
factor on the process's CPU time (the machine's other load does not count), the wall time
per control period, and the speed-up over the patch layer at the first patch size and the
same duration. Each run simulates from the start of the session (the approach, then the
technique's first seconds).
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
    parser.add_argument("--duration", type=float, nargs="+", default=[6.0],
                        help="simulated seconds per run (several: how the cost grows)")
    parser.add_argument("--patch-size", type=float, nargs="+", default=[None],
                        help="the patch layer's spacing [m] (several: contact size; default "
                             "simulate()'s, 2.5 cm for a stroke, 4 cm otherwise)")  # fmt: skip
    parser.add_argument("--techniques", nargs="+", default=list(TECHNIQUES), choices=TECHNIQUES)
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    print(f"{'technique':<10}{'tissue':<9}{'patch [m]':>10}{'elements':>9}{'duration':>9}"
          f"{'RTF (CPU)':>11}{'min':>7}{'max':>7}{'ms/period':>11}{'speed-up':>10}")  # fmt: skip
    for name in args.techniques:
        problem = load_problem(name)
        if name == "beat":  # skip the feasibility search: plan a rate the arm can do
            problem = dataclasses.replace(
                problem, timing=dataclasses.replace(problem.timing, frequency=1.1)
            )
        prepared = prepare(problem.with_solver(knots=40), robot, scene,
                           min_time=max(args.duration))  # fmt: skip
        for duration in args.duration:
            baseline = None
            cases = [("patches", size) for size in args.patch_size] + [("surface", None)]
            for tissue, size in cases:
                assert tissue in TISSUE_MODELS
                rtfs, per_period, elements = [], [], 0
                for _ in range(args.repeat):
                    t0, w0 = time.process_time(), time.perf_counter()
                    log = simulate(prepared.session, robot, scene, duration=duration,
                                   tissue=tissue, patch_size=size)  # fmt: skip
                    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
                    rtfs.append(log.meta["simulated_time"] / cpu)
                    per_period.append(1e3 * wall / len(log.t))
                    elements = log.meta["tissue_patches"]
                rtf = statistics.median(rtfs)
                baseline = baseline or rtf
                patch = f"{size:.3f}" if size is not None else "default"
                patch = "-" if tissue == "surface" else patch
                print(f"{name:<10}{tissue:<9}{patch:>10}{elements:>9}{duration:>9.1f}"
                      f"{rtf:>11.2f}{min(rtfs):>7.2f}{max(rtfs):>7.2f}"
                      f"{statistics.median(per_period):>11.2f}{rtf / baseline:>9.2f}x",
                      flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
