"""Plan a press on the lumbar region, run it in PyBullet under the adaptive admittance,
and compare the simulated force with the expert's (Table I).

    python examples/05_simulate_press.py [OUT_DIR] [--cycles N]

Writes OUT_DIR/press_run.csv (default: the current folder).

Everything printed here is simulated (synthetic) data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from massage_opt.body import default_scene
from massage_opt.evaluate import evaluate_run
from massage_opt.planner import plan
from massage_opt.robot import load_robot
from massage_opt.sim.run import simulate
from massage_opt.timing import retime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for press_run.csv")
    parser.add_argument("--cycles", type=int, default=2, help="press cycles (7.1 s each)")
    args = parser.parse_args()
    out = Path(args.out) / "press_run.csv"

    robot = load_robot()
    scene = default_scene(robot)
    cycle_plan = plan("press", robot, scene)  # one cycle: OCP on the Zu7
    cycle = retime(cycle_plan, robot.limits, method="ruckig")  # 8 ms samples, own timing
    print(f"planned one press cycle: {cycle.duration:.2f} s, peak f_d {cycle.f_d.max():.1f} N")

    log = simulate(
        cycle,
        robot=robot,
        scene=scene,
        cycles=args.cycles,
        progress=lambda t, end: print(f"  simulated {t:4.1f} / {end:.1f} s"),
    )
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
