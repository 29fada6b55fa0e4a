"""Plan a press on the lumbar region, run it in PyBullet under the adaptive admittance,
and compare the simulated force with the expert's (Table I).

    python examples/05_simulate_press.py [OUT_DIR] [--cycles N] [--knots N]

Writes OUT_DIR/press_run.csv (default: the current folder).

Everything printed here is simulated (synthetic) data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from massage_opt.analysis.evaluate import evaluate_run
from massage_opt.pipeline import prepare, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for press_run.csv")
    parser.add_argument("--cycles", type=int, default=2, help="press cycles (7.1 s each)")
    parser.add_argument("--knots", type=int, default=None,
                        help="OCP knots (default: the problem's 200, which follow the press's "
                             "0.25 s spike; 30 plan in seconds)")  # fmt: skip
    args = parser.parse_args()
    out = Path(args.out) / "press_run.csv"

    # one cycle planned (OCP on the Zu7), retimed at 8 ms on its own timing, a session of
    # approach, cycles and retract made and checked against the safety limits
    press = prepare("press", cycles=args.cycles, knots=args.knots)
    cycle = press.cycle
    print(f"planned one press cycle: {cycle.duration:.2f} s, peak f_d {cycle.f_d.max():.1f} N")

    log = run(press, progress=lambda t, end: print(f"  simulated {t:4.1f} / {end:.1f} s"))
    log.to_csv(out)
    result = evaluate_run(log)
    track = result.tracking["plate"]
    print(f"real-time factor {log.meta['real_time_factor']:.2f}; log written to {out}")
    print(
        f"force tracking (plate vs f_d): RMS {track.rms:.2f} N, max {track.max:.2f} N; "
        f"after the first second RMS {track.rms_settled:.2f} N"
    )
    print(result.expert.table())
    for feature, why in result.reasons.items():
        print(f"  {feature}: {why}")


if __name__ == "__main__":
    main()
