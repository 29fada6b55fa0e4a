"""Wall time of ``massage_opt.reproduce``: the techniques one after the other in this process
(the baseline) beside one worker process per technique, in the same run, on each tissue
model.

    python benchmarks/bench_reproduce.py [--repeat 3] [--full] [--jobs N] [--tissue patches]

``--quick`` runs (the default; ``--full`` for the shipped lengths, minutes each) of the four
techniques, no figures. Prints the median wall time, the CPU time of this process and its
workers, and the speed-up of the workers over the baseline. The two runs of a pair write
the same report (tests/test_sim.py checks it sample for sample).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time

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
    print(f"{'tissue':<9}{'jobs':>5}{'wall [s]':>10}{'min':>8}{'max':>8}{'CPU [s]':>9}"
          f"{'speed-up':>10}")  # fmt: skip
    for tissue in args.tissue:
        baseline = None
        for jobs in (1, args.jobs):
            walls, cpus = [], []
            for _ in range(args.repeat):
                with tempfile.TemporaryDirectory() as out:
                    c0, w0 = _cpu(), time.perf_counter()
                    reproduce(out, quick=not args.full, plots=False, jobs=jobs, tissue=tissue)
                    walls.append(time.perf_counter() - w0)
                    cpus.append(_cpu() - c0)
            wall = statistics.median(walls)
            baseline = baseline or wall
            print(f"{tissue:<9}{jobs:>5}{wall:>10.1f}{min(walls):>8.1f}{max(walls):>8.1f}"
                  f"{statistics.median(cpus):>9.1f}{baseline / wall:>9.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
