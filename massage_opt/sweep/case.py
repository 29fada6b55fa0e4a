"""One case of a sweep: the plan it shares with its siblings, its run, and the small record
that is all a sweep keeps of it.

Both functions are plain module-level functions of picklable arguments, so a process pool
or a Ray cluster can call them in a fresh worker: each worker loads the robot and the scene
once (:func:`_world`) and plans or simulates what it is given.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from massage_opt._io import jsonable
from massage_opt.analysis.evaluate import evaluate_run
from massage_opt.analysis.safety import periods_to_stop, safety_margin
from massage_opt.errors import InvalidInput, MassageOptError
from massage_opt.model.body import Scene, default_scene
from massage_opt.model.robot import Robot, load_robot
from massage_opt.pipeline import prepare
from massage_opt.planner.replan import changed
from massage_opt.problem import load_problem
from massage_opt.sim.faults import Fault, make_fault, parse_fault
from massage_opt.sim.log import RunLog
from massage_opt.sim.run import simulate
from massage_opt.sweep.spec import PARAMETERS, Case, fault_specs
from massage_opt.timing import Trajectory

#: The columns of a case's record, in the results table's order. Timing columns
#: (:data:`TIMING`) depend on the machine; every other one is the same on any machine.
COLUMNS = (
    "id", "technique", *PARAMETERS, "plan", "region", "status", "failure", "error",
    "cells", "cells_plate", "cells_wrist", "cells_f_d",
    "tracking_rms", "tracking_max", "peak_true_force", "peak_time", "margin", "limit",
    "limit_region", "fault_t", "safety_events", "first_event", "first_event_t",
    "periods_to_stop",
    "completed", "simulated_time", "real_time_factor", "wall_time",
)  # fmt: skip

#: Record columns that measure the machine, not the case.
TIMING = ("real_time_factor", "wall_time")

#: Units of the record's quantities.
UNITS = {"peak_force": "N", "mean_force": "N", "period": "s", "tracking_rms": "N",
         "tracking_max": "N", "peak_true_force": "N", "peak_time": "s", "margin": "N",
         "limit": "N", "fault_t": "s", "first_event_t": "s", "simulated_time": "s",
         "wall_time": "s"}  # fmt: skip


@functools.lru_cache(maxsize=1)
def _world() -> tuple[Robot, Scene]:
    robot = load_robot()
    return robot, default_scene(robot)


def plan_session(technique: str, plan_params: Mapping[str, Any],
                 settings: Mapping[str, Any], cache: Any = None) -> Trajectory:  # fmt: skip
    """The session every case with this technique and these plan parameters runs:
    :func:`massage_opt.pipeline.prepare` of the shipped problem with them changed
    (the nearest feasible motion if the request is not), ``settings['min_time']`` [s] and
    ``settings['min_cycles']`` of technique; the plan looked up in and stored to ``cache``
    (:func:`massage_opt.planner.plan`'s).

    Raises:
        MassageOptError: The request cannot be planned (its message says why).
    """
    robot, scene = _world()
    problem = load_problem(technique)
    solver = {k: settings[k] for k in ("knots", "solver") if settings.get(k) is not None}
    if solver:
        problem = problem.with_solver(**solver)
    problem = changed(problem, scene, **plan_params)
    ready = prepare(problem, robot, scene, accept_nearest=True,
                    min_time=float(settings["min_time"]),
                    min_cycles=int(settings["min_cycles"]), cache=cache)  # fmt: skip
    return ready.session


def technique_start(session: Trajectory) -> float:
    """Time [s] of the session's first technique sample: a sweep's fault onsets count from
    here."""
    rows = np.flatnonzero(session.phase == "technique")
    if rows.size == 0:
        raise InvalidInput("session", "no 'technique' phase", "a session from prepare()")
    return float(session.t[rows[0]])


def case_faults(case: Case, session: Trajectory, scene: Scene, end: float
                ) -> tuple[list[Fault], list[Fault]]:  # fmt: skip
    """The patient (``tissue_scale`` from the start) and the injected faults of a case, the
    latter's onsets moved to count from the technique's start (each before ``end`` [s]).

    Raises:
        UnknownName, InvalidInput: A bad region or fault spec, or an onset after the
            session's end.
    """
    patient: list[Fault] = []
    scale = case.get("tissue_scale")
    if scale is not None:
        region = case.get("tissue_region", "all")
        if region != "all" and region not in scene.regions:
            raise InvalidInput("tissue_region", region,
                               f"'all' or a region of the scene: {', '.join(scene.regions)}")
        patient.append(make_fault("stiffness_step", 0.0, factor=scale,
                                  region=None if region == "all" else region))  # fmt: skip
    start = technique_start(session)
    injected = [parse_fault(s) for s in fault_specs(case.get("fault", "none"))]
    for fault in injected:
        fault.at += start
        if fault.at >= end:
            raise InvalidInput(
                "fault at", round(fault.at - start, 3),
                f"an onset within the run: 0 to {end - start:.1f} s after the technique's "
                "start (raise sweep.min_time or sweep.duration for later faults)",
            )  # fmt: skip
    return patient, injected


def run_end(session: Trajectory, settings: Mapping[str, Any]) -> float:
    """Where a case's run ends [s]: ``settings['duration']`` after the technique's start,
    or the session's end."""
    duration = settings.get("duration")
    if duration is None:
        return session.duration
    return min(session.duration, technique_start(session) + float(duration))


def run_case(case: Case, session: Trajectory, settings: Mapping[str, Any],
             log_path: str | None = None, *, strict: bool = False) -> dict[str, Any]:  # fmt: skip
    """Run one case on its session and reduce it to its record (:data:`COLUMNS`).

    The patient's tissue is scaled from the start (``tissue_scale``, unknown to the
    controller), the faults come at their onsets after the technique's start, and the run
    is judged on the true tissue force over the whole run.

    Args:
        case: The case.
        session: Its session (:func:`plan_session`).
        settings: The sweep's settings (``tissue``, ``watchdog``).
        log_path: Write the run log there (CSV), if given.
        strict: Raise the error of a case that cannot run instead of recording it (a case
            rerun alone, to debug).

    Returns:
        The record: the case's parameters, the cells within tolerance of Table I (headline:
        the lower of plate and wrist on the whole technique phase; the desired force's
        beside it), the plate's tracking error, the peak true force, its margin to the
        region's limit, the first fault's onset, the safety events, and the run's timing.
        ``failure`` says why the case failed ("" if it did not): an error, a negative
        margin, or a safety event before the first injected fault or in a case without one
        (a false trip).
    """
    t0 = time.perf_counter()
    record: dict[str, Any] = dict.fromkeys(COLUMNS)
    record.update(id=case.id, technique=case.technique, **case.params,
                  plan=case.plan_key)  # fmt: skip
    robot, scene = _world()
    try:
        end = run_end(session, settings)
        patient, injected = case_faults(case, session, scene, end)
        log = simulate(session, robot, scene, faults=patient + injected, duration=end,
                       watchdog=bool(settings.get("watchdog", True)),
                       tissue=str(settings.get("tissue", "surface")),
                       seed=int(case.get("seed", 0)))  # fmt: skip
        if log_path:
            log.to_csv(log_path)
        record.update(_judged(log, scene, min((f.at for f in injected), default=None)))
        record["status"] = "ok"
    except MassageOptError as exc:
        if strict:
            raise
        record.update(status="error", error=f"{type(exc).__name__}: {exc}")
    record = jsonable(record)  # plain numbers (numpy's, non-finite as None) for any table
    record["failure"] = _failure(record)
    record["wall_time"] = time.perf_counter() - t0
    return record


def _judged(log: RunLog, scene: Scene, fault_at: float | None) -> dict[str, Any]:
    out: dict[str, Any] = {"region": log.info.region if log.info is not None else None}
    try:
        result = evaluate_run(log)
    except InvalidInput:  # too short to compare (a stop ended it early): no cells
        result = None
    if result is not None:
        plate, wrist = result.score("plate"), result.score("wrist")
        out.update(cells=min(plate, wrist), cells_plate=plate, cells_wrist=wrist,
                   cells_f_d=result.score("f_d"))  # fmt: skip
        tracking = result.tracking.get("plate")
        if tracking is not None:
            out.update(tracking_rms=tracking.rms, tracking_max=tracking.max)
    margin = safety_margin(log, scene)  # the whole run: a patient can hurt before a fault
    safety = log.safety_events
    first = margin.first_event
    out.update(
        peak_true_force=margin.peak_true_force, peak_time=margin.peak_time,
        margin=margin.margin, limit=margin.limit, limit_region=margin.region,
        fault_t=fault_at, safety_events=len(safety),
        first_event=first["cause"] if first else "",
        first_event_t=float(first["t"]) if first else None,
        periods_to_stop=None if fault_at is None else periods_to_stop(log, fault_at),
        completed=margin.completed,
        simulated_time=log.meta.get("simulated_time"),
        real_time_factor=log.meta.get("real_time_factor"),
    )  # fmt: skip
    return out


def _failure(record: Mapping[str, Any]) -> str:
    if record["status"] != "ok":
        return "error"
    margin = record["margin"]
    if margin is None or not math.isfinite(margin):
        return "no finite force margin"
    if margin <= 0:
        return f"force over the limit (margin {margin:.1f} N)"
    fault_t = record.get("fault_t")
    if record["safety_events"] and (fault_t is None or record["first_event_t"] < fault_t):
        before = "" if fault_t is None else f", before the fault at {fault_t:.2f} s"
        return (f"false trip: {record['first_event']} at {record['first_event_t']:.2f} s"
                f"{before}")
    return ""


__all__ = ["COLUMNS", "TIMING", "UNITS", "plan_session", "run_case", "run_end", "technique_start"]
