"""Start-up time of the command line (wall time of a fresh process, median of several runs).

    python benchmarks/bench_cli.py [--repeat 5]

Beside each command it prints the baseline of importing everything the command line used
to import before its subcommands were loaded on demand (the whole pipeline), measured in
the same run.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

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


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(f"{'command':<36}{'median [s]':>12}{'min':>8}{'max':>8}")
    for name, cmd in CASES.items():
        times = [wall(cmd) for _ in range(args.repeat)]
        print(f"{name:<36}{statistics.median(times):>12.3f}{min(times):>8.3f}{max(times):>8.3f}")


if __name__ == "__main__":
    main()
