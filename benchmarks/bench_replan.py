"""Plan versus replan in a running process (wall time, median of several runs): a fresh
``plan()`` (the OCP built and solved cold) beside a warm replan on a built OCP
(:class:`massage_opt.planner.replan.Replanner`) for a changed request, and beside the same
``plan()`` answered from the plan cache (:mod:`massage_opt.planner.cache`, a temporary
folder filled by the first fresh plan), per technique and solver, in the same run.

    python benchmarks/bench_replan.py [--repeat 5] [--knots N] [--techniques press push]

The replans alternate between two requests (press: peak force 35 / 42 N, push: a 3.2 / 2.8 s
cycle, vibrate: mean force 22 / 20 N), each warm from the one before. The
``solve`` column is the solver's own time of a replan; ``replan`` adds the template's new
parameters, the independent Pinocchio check and the plan's tool poses.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.planner import plan
from massage_opt.planner.cache import PlanCache
from massage_opt.planner.replan import Replanner
from massage_opt.problem import load_problem

CHANGES = {"press": ({"peak_force": 35.0}, {"peak_force": 42.0}),
           "push": ({"period": 3.2}, {"period": 2.8}),
           "vibrate": ({"mean_force": 22.0}, {"mean_force": 20.0})}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--knots", type=int, help="N (default: each problem's)")
    parser.add_argument("--techniques", nargs="+", default=list(CHANGES), choices=CHANGES)
    parser.add_argument("--solvers", nargs="+", default=["ipopt", "fatrop"])
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    print(f"{'technique':<10}{'solver':<8}{'N':>5}{'plan() [s]':>12}{'replan [s]':>12}"
          f"{'solve [s]':>11}{'iterations':>12}{'speed-up':>10}{'cached [s]':>12}")  # fmt: skip
    folder = tempfile.TemporaryDirectory()
    cache = PlanCache(folder.name)
    for name in args.techniques:
        problem = load_problem(name)
        if args.knots:
            problem = problem.with_solver(knots=args.knots)
        for solver in args.solvers:
            fresh, cached = [], []
            for k in range(args.repeat):
                t0 = time.perf_counter()
                plan(problem, robot, scene, solver, cache=cache if k == 0 else None)
                fresh.append(time.perf_counter() - t0)
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                plan(problem, robot, scene, solver, cache=cache)
                cached.append(time.perf_counter() - t0)
            replanner = Replanner(problem, robot, scene, solver=solver)
            replanner.plan()
            walls, solves, iterations = [], [], []
            for k in range(args.repeat):
                t0 = time.perf_counter()
                p = replanner.plan(**CHANGES[name][k % 2])
                walls.append(time.perf_counter() - t0)
                solves.append(p.solution.solve_time)
                iterations.append(p.solution.iterations)
            cold, warm = statistics.median(fresh), statistics.median(walls)
            print(f"{name:<10}{solver:<8}{replanner.ocp.knots:>5}{cold:>12.3f}{warm:>12.3f}"
                  f"{statistics.median(solves):>11.3f}{statistics.median(iterations):>12.0f}"
                  f"{cold / warm:>9.1f}x{statistics.median(cached):>12.4f}",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
