"""Start-up time of the command line (wall time of a fresh process, median of several runs).

    python benchmarks/bench_cli.py [--repeat 5] [--plan-repeat 3]

Beside each command it prints the baseline of importing everything the command line used
to import before its subcommands were loaded on demand (the whole pipeline), measured in
the same run. Then a plan in a fresh process, imports included (``massage-opt plan push``):
solved (``--no-cache``) beside taken from the plan cache (a temporary one, filled by the
first solved plan), ``--plan-repeat`` times each (0: skip them).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = {
    "massage-opt --help": [sys.executable, "-m", "massage_opt.cli", "--help"],
    "massage-opt plan --help": [sys.executable, "-m", "massage_opt.cli", "plan", "--help"],
    "massage-opt check --help": [sys.executable, "-m", "massage_opt.cli", "check", "--help"],
    "massage-opt info": [sys.executable, "-m", "massage_opt.cli", "info"],
    "massage-opt info --twin": [sys.executable, "-m", "massage_opt.cli", "info", "--twin"],
    "baseline: import every subcommand": [
        sys.executable, "-c",
        "import massage_opt.cli." + ", massage_opt.cli.".join(
            ("info", "analyze", "plan", "check", "simulate", "reproduce")
        ),
    ],  # fmt: skip
}


def wall(cmd: list[str], env: dict[str, str] | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--plan-repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"{'command':<40}{'median [s]':>12}{'min':>8}{'max':>8}")
    for name, cmd in CASES.items():
        times = [wall(cmd) for _ in range(args.repeat)]
        print(f"{name:<40}{statistics.median(times):>12.3f}{min(times):>8.3f}{max(times):>8.3f}")
    if args.plan_repeat < 1:
        return
    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "MASSAGE_OPT_PLAN_CACHE": str(Path(folder) / "plans")}
        plan = [sys.executable, "-m", "massage_opt.cli", "plan", "push", "--out",
                str(Path(folder) / "push.json")]  # fmt: skip
        for name, cmd in (("massage-opt plan push --no-cache", [*plan, "--no-cache"]),
                          ("massage-opt plan push (from the cache)", plan)):  # fmt: skip
            if "--no-cache" not in cmd:
                wall([*plan], env)  # fills the cache
            times = [wall(cmd, env) for _ in range(args.plan_repeat)]
            print(f"{name:<40}{statistics.median(times):>12.3f}{min(times):>8.3f}"
                  f"{max(times):>8.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
