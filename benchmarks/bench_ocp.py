"""Benchmark of the technique OCPs: per technique and solver, build time, cold and warm
solve time, iterations (median of REPEATS runs), on this machine.

Build: Opti problem + solver creation (SX expansion) + first initial guess, measured as
the time to the end of the first solve less a cold solve from the same guess (Opti creates
its solver inside the first solve). IK guess: the
chained IK along the template that seeds a cold solve (not inside "cold"). Cold: the solve
from that guess. Warm: the solve from the previous solution and its multipliers. The beat
is benchmarked at the paper robot's 1.00 Hz with the 16.5 cm stroke (the expert's 2.79 Hz
is infeasible; the feasibility search and its figures are printed at the end).

"ok": every run converged AND met the template at the knots (sigma <= 1) AND the
independent Pinocchio check found no violation above 1e-6 ("max viol").

Usage: python benchmarks/bench_ocp.py [--knots N [N ...]] [--repeats R] [--techniques press,push]

``--knots 30 60 100 200`` prints each technique and solver at each N, in one run: how the
build, the solves and the iterations grow with the knots.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

from massage_opt.errors import InfeasibleTechnique
from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.ocp import build_ocp, initial_guess, solve_ocp
from massage_opt.planner import plan
from massage_opt.problem import load_problem

BEAT_BENCH_FREQUENCY = 1.0  # [Hz]


def bench(technique, solver, robot, scene, knots, repeats, period=None, amplitude=None):
    problem = load_problem(technique)
    builds, guesses, colds, warms, it_cold, it_warm, ok = [], [], [], [], [], [], True
    for _ in range(repeats):
        t0 = time.perf_counter()
        ocp = build_ocp(problem, robot, scene, knots=knots, solver=solver,
                        period=period, amplitude=amplitude)  # fmt: skip
        solve_ocp(ocp, check=False)  # creates the solver (expand) in the first solve
        to_first = time.perf_counter() - t0
        t1 = time.perf_counter()
        initial_guess(robot, scene, problem.tool, ocp.template, ocp.knot_times()[:-1])
        guesses.append(time.perf_counter() - t1)
        cold = solve_ocp(ocp, check=False)
        builds.append(to_first - cold.solve_time)
        warm = solve_ocp(ocp, warm_start=cold, check=False)
        colds.append(cold.solve_time)
        warms.append(warm.solve_time)
        it_cold.append(cold.iterations)
        it_warm.append(warm.iterations)
        ok = ok and cold.template_met and warm.template_met
    check = solve_ocp(ocp, warm_start=cold)
    ok = ok and check.max_violation <= 1e-6
    med = statistics.median
    return {
        "build": med(builds), "guess": med(guesses), "cold": med(colds), "warm": med(warms),
        "it_cold": med(it_cold), "it_warm": med(it_warm), "ok": ok,
        "violation": check.max_violation,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--knots", type=int, nargs="+", default=None,
                    help="N, or several (default: each problem's)")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--techniques", default="press,push,vibrate,beat")
    ap.add_argument("--solvers", default="ipopt,fatrop")
    args = ap.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    techniques = args.techniques.split(",")
    beat_meta = None
    if "beat" in techniques:
        t0 = time.perf_counter()
        nearest = plan("beat", robot, scene, knots=args.knots and args.knots[0],
                       accept_nearest=True)  # fmt: skip
        beat_meta = dict(nearest.info.as_dict(), **nearest.meta,
                         search_wall=time.perf_counter() - t0)  # fmt: skip
    print(f"OCP benchmark, median of {args.repeats} runs (times in ms; build includes the "
          "solver's creation: the first solve less a cold solve)")  # fmt: skip
    head = (f"{'technique':<9} {'solver':<7} {'N':>4} {'build':>8} {'IK guess':>8} "
            f"{'cold':>8} {'warm':>8} "
            f"{'it cold':>8} {'it warm':>8} {'max viol':>9} ok")  # fmt: skip
    print(head)
    print("-" * len(head))
    for tech in techniques:
        problem = load_problem(tech)
        period = amplitude = None
        if tech == "beat":
            # the paper's robot beat at 1.00 Hz (Table II) with the full 16.5 cm stroke:
            # feasible from a cold start (the nearest feasible ~1.42 Hz comes from the
            # feasibility OCPs, which a cold-start benchmark of the fit would not measure)
            period = 1.0 / BEAT_BENCH_FREQUENCY
        for knots, solver in itertools.product(args.knots or [problem.solver.knots],
                                               args.solvers.split(",")):  # fmt: skip
            r = bench(tech, solver, robot, scene, knots, args.repeats, period, amplitude)
            print(
                f"{tech:<9} {solver:<7} {knots:>4} {r['build'] * 1e3:>8.0f} "
                f"{r['guess'] * 1e3:>8.0f} "
                f"{r['cold'] * 1e3:>8.0f} {r['warm'] * 1e3:>8.0f} {r['it_cold']:>8.0f} "
                f"{r['it_warm']:>8.0f} {r['violation']:>9.1e} {'yes' if r['ok'] else 'NO'}",
                flush=True,
            )
    if beat_meta is not None:
        req, ach, used = beat_meta["requested"], beat_meta["achievable"], beat_meta["used"]
        print()
        print(
            f"beat feasibility (N={beat_meta['knots']}): requested {req['frequency']:.2f} Hz at "
            f"{req['amplitude'] * 100:.1f} cm is infeasible; fastest at that stroke "
            f"{ach['max_frequency_at_amplitude']:.3f} Hz; largest stroke at "
            f"{req['frequency']:.2f} Hz {ach['max_amplitude_at_frequency'] * 100:.2f} cm "
            f"({beat_meta['feasibility']['solves']} OCP solves, "
            f"{beat_meta['search_wall']:.1f} s); nearest used: {used['frequency']:.3f} Hz, "
            f"{used['amplitude'] * 100:.2f} cm"
        )
        try:
            plan("beat", robot, scene, knots=args.knots and args.knots[0])
        except InfeasibleTechnique as exc:
            print(f"InfeasibleTechnique raised without accept_nearest: {exc}")


if __name__ == "__main__":
    main()
