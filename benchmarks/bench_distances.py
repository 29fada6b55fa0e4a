"""The session's distance check (``StationGeometry.check``, every 8 ms sample of a session
against the table and the body mesh): the body's tile boxes as the search's lower bound
beside the body's one bounding box (the baseline), in the same run, with the exact mesh
distances each needed per configuration.

    python benchmarks/bench_distances.py [--repeat 5] [--techniques press push]

Plans each technique's shipped session once (from the plan cache when it holds it, not
timed), then times ``--repeat`` checks with each bound and prints the median wall time.
It prints the largest difference of the two bounds' distances: the exact distances are
coal's GJK, warm-started from each pair's last call, so a different order of calls moves
their last digits.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin

from massage_opt.model import collision
from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.pipeline import prepare
from massage_opt.planner.cache import default_cache

TECHNIQUES = ("press", "push", "vibrate")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--techniques", nargs="+", default=list(TECHNIQUES), choices=TECHNIQUES)
    args = parser.parse_args()
    robot = load_robot()
    scene = default_scene(robot)
    exact = pin.computeDistance
    calls = [0]

    def counted(*a):
        calls[0] += 1
        return exact(*a)

    print(f"{'technique':<10}{'samples':>8}{'distinct':>9} {'bound':<6}{'check [s]':>11}"
          f"{'exact/config':>14}{'speed-up':>10}")  # fmt: skip
    for name in args.techniques:
        session = prepare(name, robot, scene, accept_nearest=True, cache=default_cache()).session
        geometry = collision.StationGeometry([("arm", robot, scene.robot_base)], scene)
        distinct = len(np.unique(session.q, axis=0))
        tiles = geometry._tiles
        whole = (np.min(tiles[0], axis=0)[None], np.max(tiles[1], axis=0)[None])
        results, baseline = {}, None
        for label, bound in (("box", whole), ("tiles", tiles)):
            geometry._tiles = bound
            times = []
            collision.pin.computeDistance, calls[0] = counted, 0
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                results[label] = geometry.check([session.q], session.t).arm_body
                times.append(time.perf_counter() - t0)
            collision.pin.computeDistance = exact
            median = statistics.median(times)
            baseline = baseline or median
            print(f"{name:<10}{len(session.t):>8}{distinct:>9} {label:<6}{median:>11.3f}"
                  f"{calls[0] / args.repeat / distinct:>14.1f}{baseline / median:>9.2f}x")
        gap = float(np.max(np.abs(results["box"] - results["tiles"])))
        print(f"{'':<10}largest difference of the two bounds' distances: {gap:.1e} m")


if __name__ == "__main__":
    main()
