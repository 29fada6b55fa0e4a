"""Wall time of ``massage_opt.reproduce``: the techniques one after the other in this process
without the plan cache (the baseline) beside one worker process per technique, and each
with the plan cache filled by a first run, in the same run, on each tissue model.

    python benchmarks/bench_reproduce.py [--repeat 3] [--full] [--jobs N] [--tissue patches]

``--quick`` runs (the default; ``--full`` for the shipped lengths, minutes each) of the four
techniques, no figures. Prints the median wall time, the CPU time of this process and its
workers, and the speed-up over the baseline. The runs write the same report
(tests/test_sim.py checks workers against this process sample for sample; a cached plan is
the stored one, array for array: tests/test_plan_cache.py).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

from massage_opt.planner.cache import PlanCache
from massage_opt.reproduce import TECHNIQUES, reproduce
from massage_opt.sim.world import TISSUE_MODELS


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--full", action="store_true", help="the shipped lengths, not --quick")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--tissue", nargs="+", default=list(TISSUE_MODELS), choices=TISSUE_MODELS)
    args = parser.parse_args()
    print(f"{len(TECHNIQUES)} techniques, {'full' if args.full else 'quick'} runs, "
          f"{os.cpu_count()} CPUs, median of {args.repeat}")  # fmt: skip
    print(f"{'tissue':<9}{'jobs':>5}{'plans':>12}{'wall [s]':>10}{'min':>8}{'max':>8}"
          f"{'CPU [s]':>9}{'speed-up':>10}")  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        cache = PlanCache(Path(folder))
        # a first run fills the cache (not timed)
        reproduce(Path(folder) / "fill", quick=not args.full, plots=False, cache=cache,
                  jobs=args.jobs, tissue=args.tissue[0])  # fmt: skip
        for tissue in args.tissue:
            baseline = None
            for jobs, plans in ((1, None), (args.jobs, None), (1, cache), (args.jobs, cache)):
                walls, cpus = [], []
                for _ in range(args.repeat):
                    with tempfile.TemporaryDirectory() as out:
                        c0, w0 = _cpu(), time.perf_counter()
                        reproduce(out, quick=not args.full, plots=False, jobs=jobs,
                                  tissue=tissue, cache=plans)  # fmt: skip
                        walls.append(time.perf_counter() - w0)
                        cpus.append(_cpu() - c0)
                wall = statistics.median(walls)
                baseline = baseline or wall
                label = "solved" if plans is None else "from cache"
                print(f"{tissue:<9}{jobs:>5}{label:>12}{wall:>10.1f}{min(walls):>8.1f}"
                      f"{max(walls):>8.1f}{statistics.median(cpus):>9.1f}"
                      f"{baseline / wall:>9.2f}x", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
