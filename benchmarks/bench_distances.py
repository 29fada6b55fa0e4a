"""The session's distance check (``StationGeometry.check``, every 8 ms sample of a session
against the table and the body mesh), its body search's lower bounds side by side in one
run: the body's one bounding box, measured afresh at each configuration (the baseline);
the body's tile boxes, afresh; and the tiles with each primitive's bound carried from one
configuration to the next (what ``check`` does). With the exact mesh distances each
needed per configuration.

    python benchmarks/bench_distances.py [--repeat 5] [--techniques press push]

Plans each technique's shipped session once (from the plan cache when it holds it, not
timed), then times ``--repeat`` checks of each kind and prints the median wall time, and
the largest difference of the body distances from the baseline's: the exact distances are
coal's GJK, warm-started from each pair's last call, so another order of calls moves their
last digits.
"""

from __future__ import annotations

import argparse
import functools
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

    print(f"{'technique':<10}{'samples':>8}{'distinct':>9} {'bound':<14}{'check [s]':>11}"
          f"{'exact/config':>14}{'speed-up':>10}")  # fmt: skip
    for name in args.techniques:
        session = prepare(name, robot, scene, accept_nearest=True, cache=default_cache()).session
        geometry = collision.StationGeometry([("arm", robot, scene.robot_base)], scene)
        tiles = geometry._tiles
        whole = (np.min(tiles[0], axis=0)[None], np.max(tiles[1], axis=0)[None])
        configurations, first = np.unique(session.q, axis=0, return_index=True)
        distinct = len(configurations)
        afresh = functools.partial(_afresh, geometry, configurations)
        carried = functools.partial(_carried, geometry, session)
        results, baseline = {}, None
        for label, bound, measure in (("box", whole, afresh), ("tiles", tiles, afresh),
                                      ("tiles+carried", tiles, carried)):  # fmt: skip
            geometry._tiles = bound
            times = []
            collision.pin.computeDistance, calls[0] = counted, 0
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                results[label] = measure()
                times.append(time.perf_counter() - t0)
            collision.pin.computeDistance = exact
            median = statistics.median(times)
            baseline = baseline or median
            print(f"{name:<10}{len(session.t):>8}{distinct:>9} {label:<14}{median:>11.3f}"
                  f"{calls[0] / args.repeat / distinct:>14.1f}{baseline / median:>9.2f}x")
        carried_min = results["tiles+carried"][first]  # each configuration's first sample
        gap = max(float(np.max(np.abs(results["box"] - results["tiles"]))),
                  float(np.max(np.abs(results["box"] - carried_min))))  # fmt: skip
        print(f"{'':<10}largest difference from the baseline's distances: {gap:.1e} m")

def _afresh(geometry: collision.StationGeometry, configurations: np.ndarray) -> np.ndarray:
    """The least body distance [m] of each configuration alone (no bound carried)."""
    return np.array([geometry._evaluate(q)["arm_body"][0] for q in configurations])


def _carried(geometry: collision.StationGeometry, session) -> np.ndarray:
    """The session's check: every sample's least body distance [m]."""
    return geometry.check([session.q], session.t).arm_body


if __name__ == "__main__":
    main()
