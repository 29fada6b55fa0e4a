"""Wall time of a sweep on one process, on local worker processes and on a local Ray
instance, in one run, each into a fresh folder (plans included: nothing is reused), and
whether the three gave the same records.

    python benchmarks/bench_sweep.py                       # the shipped robustness sweep
    python benchmarks/bench_sweep.py --spec my.toml --engines local ray --jobs 2

Prints per engine the wall time, this process's CPU time (the workers' is not in it), the
speed-up over one process and the summary table of the last run.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from massage_opt.sweep import COLUMNS, load_sweep, run_sweep
from massage_opt.sweep.case import TIMING


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="robustness", help="sweep file or shipped name")
    parser.add_argument("--engines", nargs="+", default=["local", "ray", "one"],
                        choices=("one", "local", "ray"),
                        help="one: one process (the baseline); local: worker processes")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    spec = load_sweep(args.spec)
    print(f"{spec.name}: {len(spec.cases)} cases, {len({c.plan_key for c in spec.cases})} "
          f"plans, tissue {spec.tissue}; {os.cpu_count()} cores")  # fmt: skip
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.engines:
            engine, jobs = ("local", 1) if name == "one" else (name, args.jobs)
            t0, c0 = time.perf_counter(), _cpu()
            result = run_sweep(spec, Path(tmp) / name, engine=engine, jobs=jobs, plots=False)
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
            results[name] = (result, wall)
            print(f"{name:>5} ({engine}, {jobs} job(s)): wall {wall:7.1f} s, this process's "
                  f"CPU {cpu:6.1f} s", flush=True)  # fmt: skip
    if "one" in results:
        base = results["one"][1]
        print("speed-up over one process: " + ", ".join(
            f"{name} {base / wall:.2f}x" for name, (_, wall) in results.items()))
    rows = [r.rows for r, _ in results.values()]
    same = all(
        [{c: row[c] for c in COLUMNS if c not in TIMING} for row in other]
        == [{c: row[c] for c in COLUMNS if c not in TIMING} for row in rows[0]]
        for other in rows[1:]
    )  # fmt: skip
    print(f"records identical across {', '.join(results)}: {same}")
    print(next(iter(results.values()))[0].summary.table())


if __name__ == "__main__":
    main()
