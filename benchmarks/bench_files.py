"""Wall time of the files ``massage-opt reproduce`` writes for each technique: its force
figure, its joints figure and its 3D replay, from the run logs of a reproduce folder.

    python benchmarks/bench_files.py [--runs reproduce_out] [--repeat 5]

Reads ``<technique>_run.csv`` (and a two-arm run's ``<technique>_<arm>_run.csv``) from
``--runs``, plans each technique from the plan cache for its joints figure (planned, not
timed, when the cache has no plan), then prints per technique and file the median of
``--repeat`` writes into a temporary folder. To set a change beside its baseline, run it
at both commits in one sitting (a git worktree and ``PYTHONPATH``) on the same folder.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from massage_opt.analysis.plots import plot_joints, plot_recordings, run_trace
from massage_opt.analysis.reference import EXPERT
from massage_opt.analysis.replay import replay_run
from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.model.station import load_station
from massage_opt.pipeline import MIN_CYCLES, MIN_TECHNIQUE_TIME, prepare, prepare_station
from massage_opt.planner.cache import resolve_cache
from massage_opt.problem import load_problem
from massage_opt.sim.log import load_run_log
from massage_opt.techniques import TECHNIQUES, get_technique


def _median(repeat: int, write, *args, **kwargs) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        write(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("reproduce_out"))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--techniques", nargs="+", default=list(TECHNIQUES), choices=TECHNIQUES)
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    cache = resolve_cache(True)
    lengths = {"min_time": MIN_TECHNIQUE_TIME, "min_cycles": MIN_CYCLES}
    print(f"{'technique':<10}{'force figure':>14}{'joints figure':>15}{'replay':>9}  [s]")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name in args.techniques:
            run = load_run_log(args.runs / f"{name}_run.csv")
            arms = sorted(args.runs.glob(f"{name}_*_run.csv"))
            shown = ({p.name.split("_")[1]: load_run_log(p) for p in arms} if arms else run)
            problem = load_problem(name)
            if arms and get_technique(name).alternate:
                station = load_station(len(arms), robot=robot, scene=scene)
                ready = prepare_station(problem, station, accept_nearest=True, cache=cache,
                                        **lengths)  # fmt: skip
                arm, plan = next(iter(ready.plan.plans.items()))
                plan_scene = station.arm(arm).scene
            else:
                plan = prepare(problem, robot, scene, accept_nearest=True, cache=cache,
                               **lengths).plan  # fmt: skip
                plan_scene = scene
            force = _median(args.repeat, plot_recordings, {name: run_trace(run, name)},
                            out / "force.png", reference=EXPERT)  # fmt: skip
            joints = _median(args.repeat, plot_joints, plan, robot, plan_scene,
                             out / "joints.png")  # fmt: skip
            replay = _median(args.repeat, replay_run, shown, out / "replay.html", robot=robot,
                             scene=scene)  # fmt: skip
            print(f"{name:<10}{force:>14.2f}{joints:>15.2f}{replay:>9.2f}")


if __name__ == "__main__":
    main()
