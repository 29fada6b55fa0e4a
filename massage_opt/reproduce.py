"""Reproduce the paper's experiment end to end: problems -> plan -> retime -> simulate ->
compare, for the four techniques, and write the results.

:func:`reproduce` loads each shipped problem (``problems/<technique>.toml``), plans one cycle
(:func:`massage_opt.planner.plan`; a request the arm cannot meet -- the beat at the expert's
rate -- is planned at the nearest feasible rate and the report says so), retimes it at the
8 ms control period on its own timing (Ruckig), runs a session of enough cycles in PyBullet
under the adaptive admittance (:func:`massage_opt.sim.run.simulate`) with the safety
watchdog on (:func:`massage_opt.control.safety.default_watchdog`: the scene's ISO/TS 15066
limits, the region under the tool) and evaluates the force against the expert and the
paper's robot (:mod:`massage_opt.evaluate`).

Written to ``out`` (each file atomically, ``report.json`` last):

* ``report.json`` -- per technique the features (plate, wrist, f_d), the per-cell pass/fail
  against Table I with reasons, the tracking errors, the plan and run diagnostics and the
  safety events (``safety_events``: ``t`` [s], ``cause``, ``values``), and
  ``safety_events_total``;
* ``table.txt`` -- the Table II analog (expert | paper robot | ours);
* ``fig7.png`` -- force curve and spectrum per technique (the layout of the paper's Fig. 7);
  ``<technique>_force.png`` one per technique;
* ``<technique>_run.csv`` -- the run logs.

All data produced here is simulated (labelled ``synthetic``).
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._io import jsonable, write_text_atomic
from .errors import InvalidInput, UnknownTechnique

log = logging.getLogger(__name__)

TECHNIQUES = ("beat", "press", "push", "vibrate")
DEFAULT_OUT = "reproduce_out"
QUICK_TIME = 6.0  # [s] of technique per run with quick=True
QUICK_CYCLES = 2


@dataclass
class ReproduceResult:
    """What :func:`reproduce` produced.

    Attributes:
        evaluation: The :class:`massage_opt.evaluate.Evaluation`.
        logs: Run logs by technique.
        plans: Planner results by technique.
        files: Files written, by role.
        timings: Wall time per stage and technique [s].
        out: Output directory.
        safety_events: Safety events by technique (dicts ``t`` [s], ``cause``, ``values``;
            empty lists when the watchdog was off).
        watchdog: Whether the runs had the safety watchdog.
    """

    evaluation: Any
    logs: dict[str, Any]
    plans: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)
    out: Path = Path(DEFAULT_OUT)
    safety_events: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    watchdog: bool = True

    @property
    def safety_events_total(self) -> int:
        """Number of safety events over all techniques."""
        return sum(len(v) for v in self.safety_events.values())


def _plot(logs: dict[str, Any], evaluation: Any, out: Path) -> dict[str, Path]:
    """Fig. 7 layout with the TECHNIQUES engineer's plot helper (plate channel, window)."""
    from .analysis.plots import plot_recordings
    from .evaluate import window_mask
    from .recording import Recording
    from .reference import EXPERT

    recs = {}
    for name, run in logs.items():
        mask, _ = window_mask(run, name)
        # a contact-only window is concatenated, so lay it on a uniform grid
        t = run.t[mask][0] + run.period * np.arange(int(mask.sum()))
        recs[name] = Recording(
            t,
            run.plate_force[mask],
            synthetic=True,
            source="PyBullet simulation (force plate)",
            technique=name,
        )
    files = {"fig7": out / "fig7.png"}
    plot_recordings(
        recs,
        files["fig7"],
        reference=EXPERT,
        title="Simulated robot massage: force (plate) and spectrum",
    )
    for name, rec in recs.items():
        path = out / f"{name}_force.png"
        plot_recordings(
            {name: rec},
            path,
            reference=EXPERT,
            title=f"Simulated {name}: force (plate) and spectrum",
        )
        files[f"{name}_figure"] = path
    return files


def reproduce(
    out: str | os.PathLike[str] = DEFAULT_OUT,
    *,
    quick: bool = False,
    techniques: Sequence[str] = TECHNIQUES,
    robot: Any = None,
    scene: Any = None,
    progress: Callable[[str], None] | None = None,
    plots: bool = True,
    watchdog: bool = True,
) -> ReproduceResult:
    """Run the whole pipeline for ``techniques`` and write the results to ``out``.

    Args:
        out: Output directory (created).
        quick: Short runs (about ``QUICK_TIME`` s of technique each) for a smoke test.
        techniques: Subset of :data:`TECHNIQUES`.
        robot: Robot (default the Zu7); scene: scene (default :func:`default_scene`).
        progress: Called with one line of text per step (the CLI prints them).
        plots: Write the figures.
        watchdog: Run each technique under the safety watchdog
            (:func:`~massage_opt.control.safety.default_watchdog`); a trip stops that run
            (protective stop) and is reported.
    """
    from .body import default_scene
    from .control.safety import default_watchdog
    from .evaluate import evaluate
    from .planner import plan
    from .problem import load_problem
    from .robot import load_robot
    from .sim.run import MIN_TECHNIQUE_TIME, simulate
    from .timing import retime

    for name in techniques:
        if name not in TECHNIQUES:
            raise UnknownTechnique(name, TECHNIQUES)
    if not techniques:
        raise InvalidInput("techniques", techniques, f"a non-empty subset of {TECHNIQUES}")
    say = progress or (lambda line: log.info("%s", line))
    out = Path(out)
    robot = load_robot() if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    logs: dict[str, Any] = {}
    plans: dict[str, Any] = {}
    timings: dict[str, dict[str, float]] = {}
    safety: dict[str, list[dict[str, Any]]] = {}
    for name in techniques:
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        problem = load_problem(name)
        say(f"[{name}] planning ({problem.path if hasattr(problem, 'path') else name})")
        p = plan(problem, robot, scene, accept_nearest=True)
        times["plan"] = time.perf_counter() - t0
        plans[name] = p
        used = p.meta.get("used", {})
        say(
            f"[{name}] planned in {times['plan']:.1f} s: "
            f"{float(used.get('frequency', p.frequency)):.3g} Hz"
            + (" (nearest feasible)" if p.meta.get("accepted_nearest") else "")
        )
        t1 = time.perf_counter()
        cycle = retime(p, robot.limits, method="ruckig")
        times["retime"] = time.perf_counter() - t1
        min_time = QUICK_TIME if quick else MIN_TECHNIQUE_TIME
        cycles = None
        if quick:
            cycles = max(QUICK_CYCLES, int(-(-QUICK_TIME // cycle.duration)))

        def sim_progress(t: float, t_end: float, name: str = name) -> None:
            say(f"[{name}] simulating {t:5.1f} / {t_end:.1f} s")

        t2 = time.perf_counter()
        run = simulate(
            cycle,
            robot=robot,
            scene=scene,
            cycles=cycles,
            min_time=min_time,
            progress=sim_progress,
            watchdog=default_watchdog(robot, scene, cycle) if watchdog else None,
        )
        times["simulate"] = time.perf_counter() - t2
        run.meta.setdefault("used", used)
        run.meta.setdefault("requested", p.meta.get("requested", {}))
        logs[name] = run
        timings[name] = times
        say(
            f"[{name}] simulated {run.meta['simulated_time']:.1f} s in {times['simulate']:.1f} s "
            f"({run.meta['real_time_factor']:.2f}x real time)"
        )
        safety[name] = [
            {"t": float(e["t"]), "cause": e["cause"], "values": e["values"]}
            for e in run.events
            if e.get("kind") == "safety"
        ]
        if watchdog:
            say(f"[{name}] safety events: {len(safety[name])}")
            for e in safety[name]:
                say(f"[{name}]   t = {e['t']:.3f} s: {e['cause']} {e['values']}")
        else:
            say(f"[{name}] safety watchdog off")
    evaluation = evaluate(logs)
    files: dict[str, Path] = {}
    for name, run in logs.items():
        files[f"{name}_run"] = run.to_csv(out / f"{name}_run.csv")
    if plots:
        say("writing figures")
        files.update(_plot(logs, evaluation, out))
    table = evaluation.table() + "\n" + safety_summary(safety, watchdog)
    files["table"] = write_text_atomic(out / "table.txt", table + "\n")
    tech_report = evaluation.to_dict()
    for name, events in safety.items():
        entry = tech_report.get("techniques", {}).get(name)
        if isinstance(entry, dict):
            entry["safety_events"] = events
    report = {
        "format": "massage_opt.reproduce",
        "version": 1,
        "synthetic": True,
        "note": "simulated (PyBullet) robot runs compared with the seed paper's Tables I-II",
        "quick": bool(quick),
        **tech_report,
        "watchdog": bool(watchdog),
        "safety_events_total": sum(len(v) for v in safety.values()),
        "plans": {
            name: {
                "frequency": float(p.frequency),
                "period": float(p.period),
                "amplitude": float(p.amplitude),
                "status": p.status,
                "success": bool(p.success),
                "solve_time": float(p.solve_time),
                "total_time": float(p.total_time),
                "meta": p.meta,
            }
            for name, p in plans.items()
        },
        "timings": timings,
        "files": {k: v.name for k, v in files.items()},
    }
    files["report"] = write_text_atomic(
        out / "report.json", json.dumps(_clean(report), indent=2) + "\n"
    )
    say(f"wrote {out / 'report.json'}")
    return ReproduceResult(
        evaluation, logs, plans, files, timings, out, safety, watchdog=bool(watchdog)
    )


def safety_summary(safety: dict[str, list[dict[str, Any]]], watchdog: bool = True) -> str:
    """Lines that state the safety outcome under the table: the events per technique and,
    if any, a warning that those runs ended in a protective stop."""
    if not watchdog:
        return "safety watchdog: OFF (--no-watchdog): no safety check was made"
    total = sum(len(v) for v in safety.values())
    counts = ", ".join(f"{name} {len(events)}" for name, events in safety.items())
    lines = [f"safety events (watchdog on, ISO/TS 15066 limits): {total} ({counts})"]
    if total:
        lines.append(
            f"!!! SAFETY: {total} safety event(s): the watchdog tripped and the protective "
            "stop ended the run of: "
            + ", ".join(name for name, events in safety.items() if events)
            + " -- the scores of those runs do not describe a completed massage"
        )
        for name, events in safety.items():
            for e in events:
                lines.append(f"!!!   {name} t = {e['t']:.3f} s: {e['cause']} {e['values']}")
    return "\n".join(lines)


def _clean(value: Any) -> Any:
    return jsonable(value)


__all__ = ["DEFAULT_OUT", "TECHNIQUES", "ReproduceResult", "reproduce", "safety_summary"]
