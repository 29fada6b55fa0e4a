"""Run a sweep into a folder, resumably: plan what the cases share, run the cases on an
engine, write each record as it finishes, summarize.

The folder holds::

    sweep.json          the sweep (its cases and settings, a fingerprint, provenance)
    results.csv         one row per finished case (massage_opt.sweep.table)
    plans/<key>.json    each shared session, as planned (reused on resume and by --case)
    logs/<id>.csv       each case's run log, if the sweep saves them
    summary.json, summary.txt, tracking_vs_stiffness.png, peak_force_vs_stiffness.png,
    index.html          written when every case has finished

Running the same sweep into the same folder again resumes it: the finished cases are read,
not rerun, and a plan on disk is loaded, not replanned. A folder of another sweep (other
cases or settings) is refused. Every case runs on a session loaded from its plan file, so
a case gives the same record whether its plan was made now, by another engine, or before
an interruption.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from massage_opt._io import check_output, jsonable, write_text_atomic
from massage_opt.errors import MassageOptError, OutputError
from massage_opt.planner.cache import PlanCache, resolve_cache
from massage_opt.provenance import provenance
from massage_opt.sweep.case import COLUMNS, UNITS, plan_session, run_case
from massage_opt.sweep.engines import make_engine
from massage_opt.sweep.spec import Case, SweepSpec, load_sweep
from massage_opt.sweep.summary import SweepSummary, plot_summary, summarize, write_sweep_page
from massage_opt.sweep.table import ResultsTable
from massage_opt.timing import Trajectory, load_trajectory

SWEEP_FORMAT = "massage_opt.sweep"


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        spec: The sweep.
        folder: Its results folder.
        rows: Every case's record, in the sweep's order (``case.COLUMNS``).
        ran: Ids of the cases this call ran.
        resumed: Ids of the cases found finished in the folder.
        plans: Plan key -> ``"planned"``, ``"loaded"`` or the error that stopped it.
        summary: The summary by technique and region.
        engine: The engine's name; jobs: its workers.
        wall_time: This call's wall time [s].
    """

    spec: SweepSpec
    folder: Path
    rows: list[dict[str, Any]]
    ran: tuple[str, ...]
    resumed: tuple[str, ...]
    plans: dict[str, str]
    summary: SweepSummary
    engine: str
    jobs: int
    wall_time: float


def run_sweep(
    spec: SweepSpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    engine: str = "local",
    jobs: int | None = None,
    address: str | None = None,
    plots: bool = True,
    say: Callable[[str], None] | None = None,
    sessions: Mapping[str, Trajectory] | None = None,
    cache: Any = None,
) -> SweepResult:
    """Run (or resume) a sweep into the folder ``out``.

    Args:
        spec: A :class:`SweepSpec`, a sweep file or a shipped sweep's name.
        out: The results folder: new, empty, or this sweep's (resumed).
        engine: ``"local"`` (worker processes) or ``"ray"``
            (:data:`massage_opt.sweep.engines.ENGINES`).
        jobs: Workers (default: every core; Ray: the local instance's CPUs).
        address: Ray only: a running cluster's address (default: start a local instance).
        plots: Write the two figures and the page's images.
        say: Called with a progress line as each plan and case finishes.
        sessions: Sessions you already have, by plan key (``Case.plan_key``): saved to
            ``plans/`` and run as if planned here (e.g. one made in this process).
        cache: Where the plans of the sessions to plan are looked up and stored
            (:func:`massage_opt.planner.plan`'s ``cache``; each worker reads and writes
            the folder, on its own machine under Ray); None: planned.

    Raises:
        OutputError: ``out`` cannot be written, or holds something else (another sweep's
            results, other files).
        MassageOptError: A bad spec, an unknown engine, Ray missing for ``"ray"``.
    """
    t0 = time.perf_counter()
    spec = spec if isinstance(spec, SweepSpec) else load_sweep(spec)
    say = say or (lambda line: None)
    cache = resolve_cache(cache)
    folder = _folder(out, spec)
    table = ResultsTable(folder / "results.csv")
    if table.dropped:
        say(f"dropped {table.dropped} line(s) an interruption cut short; those cases run again")
    resumed = tuple(c.id for c in spec.cases if c.id in table)
    todo = [c for c in spec.cases if c.id not in table]
    if resumed:
        say(f"resuming {spec.name}: {len(resumed)} of {len(spec.cases)} cases done")
    options: dict[str, Any] = {"jobs": jobs}
    if address is not None:
        options["address"] = address
    plans: dict[str, str] = {}
    ran: list[str] = []
    with make_engine(engine, **options) as pool:
        if todo:
            given = _plans(todo, spec, folder, pool, plans, say, sessions or {}, cache)
            tasks, skipped = [], []
            for case in todo:
                session = given.get(case.plan_key)
                if isinstance(session, Trajectory):
                    tasks.append((case, session, spec.settings, _log_path(spec, folder, case)))
                else:
                    skipped.append(_unplanned(case, plans[case.plan_key]))
            for record in skipped:
                table.append(record)
                ran.append(record["id"])
                say(_line(len(ran), len(todo), record))
            for _, record in pool.map(run_case, tasks):
                table.append(record)
                ran.append(record["id"])
                say(_line(len(ran), len(todo), record))
        jobs_used = pool.jobs
    rows = table.ordered(c.id for c in spec.cases)
    summary = summarize(rows)
    _write_summary(folder, spec, summary, rows, plots)
    return SweepResult(spec, folder, rows, tuple(ran), resumed, plans, summary, engine,
                       jobs_used, time.perf_counter() - t0)  # fmt: skip


def rerun_case(spec: SweepSpec | str | os.PathLike[str], case_id: str,
               folder: str | os.PathLike[str] | None = None,
               log_path: str | os.PathLike[str] | None = None,
               cache: Any = None) -> dict[str, Any]:  # fmt: skip
    """Run one case of a sweep alone, in this process, and return its record; its plan is
    read from ``folder/plans`` if the sweep ran there, else planned (looked up in and
    stored to ``cache``, as :func:`run_sweep`'s). A case that cannot run raises its error
    (nothing is recorded)."""
    spec = spec if isinstance(spec, SweepSpec) else load_sweep(spec)
    case = spec.case(case_id)
    if log_path is not None:
        check_output(log_path, suffixes={".csv"})
    saved = Path(folder) / "plans" / f"{case.plan_key}.json" if folder is not None else None
    if saved is not None and saved.is_file():
        session = load_trajectory(saved)
    else:
        session = plan_session(case.technique, case.plan_params, spec.settings,
                               resolve_cache(cache))  # fmt: skip
    return run_case(case, session, spec.settings, None if log_path is None else str(log_path),
                    strict=True)  # fmt: skip


def _plan_task(technique: str, params: Mapping[str, Any], settings: Mapping[str, Any],
               cache: PlanCache | None = None) -> Trajectory | str:  # fmt: skip
    """:func:`plan_session` in a worker; a request that cannot be planned is its message."""
    try:
        return plan_session(technique, params, settings, cache)
    except MassageOptError as exc:
        return f"{type(exc).__name__}: {exc}"


def _plans(todo: list[Case], spec: SweepSpec, folder: Path, pool: Any, status: dict[str, str],
           say: Callable[[str], None], given: Mapping[str, Trajectory],
           cache: PlanCache | None = None) -> dict[str, Trajectory | str]:  # fmt: skip
    """The sessions the cases to run need: loaded from ``plans/``, given, or planned (in
    parallel) and saved there; each is then read back from its file, the one copy every
    case runs."""
    needed = {c.plan_key: c for c in todo}
    out: dict[str, Trajectory | str] = {}
    missing = []
    for key, case in needed.items():
        path = folder / "plans" / f"{key}.json"
        if not path.is_file() and key in given:
            given[key].to_json(path)
            status[key] = "given"
        if path.is_file():
            out[key] = load_trajectory(path)
            status.setdefault(key, "loaded")
        else:
            missing.append((key, case))
    tasks = [(c.technique, c.plan_params, spec.settings, cache) for _, c in missing]
    for k, result in pool.map(_plan_task, tasks):
        key, case = missing[k]
        if isinstance(result, str):
            out[key] = status[key] = result
            say(f"plan {key} ({_request(case)}) failed: {result}")
            continue
        path = result.to_json(folder / "plans" / f"{key}.json")
        out[key], status[key] = load_trajectory(path), "planned"
        say(f"planned {key} ({_request(case)}): {result.duration:.1f} s session")
    return out


def _request(case: Case) -> str:
    return " ".join([case.technique, *(f"{k}={v}" for k, v in case.plan_params.items())])


def _unplanned(case: Case, error: str) -> dict[str, Any]:
    record: dict[str, Any] = dict.fromkeys(COLUMNS)
    record.update(id=case.id, technique=case.technique, **case.params, plan=case.plan_key,
                  status="error", failure="error", error=f"planning: {error}")  # fmt: skip
    return record


def _log_path(spec: SweepSpec, folder: Path, case: Case) -> str | None:
    return str(folder / "logs" / f"{case.id}.csv") if spec.save_logs else None


def _line(k: int, n: int, r: Mapping[str, Any]) -> str:
    head = f"[{k}/{n}] {r['id']}"
    if r["status"] != "ok":
        return f"{head} error: {r['error']}"
    cells = "–" if r["cells"] is None else f"{r['cells']}/7"
    tracking = "" if r["tracking_rms"] is None else f", tracking {r['tracking_rms']:.2f} N RMS"
    event = f", stop: {r['first_event']}" if r["first_event"] else ""
    failed = f"  FAILED: {r['failure']}" if r["failure"] else ""
    return (f"{head} cells {cells}, peak {r['peak_true_force']:.1f} N, margin "
            f"{r['margin']:.1f} N{tracking}{event} ({r['wall_time']:.1f} s){failed}")


def _folder(out: str | os.PathLike[str], spec: SweepSpec) -> Path:
    """The results folder for ``spec``: created, or resumed if it holds this sweep."""
    folder = check_output(out, folder=True)
    marker = folder / "sweep.json"
    if marker.is_file():
        try:
            held = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            held = {}
        if held.get("format") != SWEEP_FORMAT or held.get("fingerprint") != spec.fingerprint:
            raise OutputError(folder, f"it holds the results of another sweep "
                              f"({held.get('name', 'unreadable sweep.json')}: other cases or "
                              "settings)", "give a new --out folder")  # fmt: skip
        return folder
    if folder.is_dir() and any(folder.iterdir()):
        raise OutputError(folder, "it is not empty and not a sweep's results folder",
                          "give a new or empty --out folder")  # fmt: skip
    doc = {
        "format": SWEEP_FORMAT, "version": 1, "name": spec.name, "source": spec.source,
        "fingerprint": spec.fingerprint, "settings": spec.settings,
        "cases": [{"id": c.id, "technique": c.technique, "params": dict(c.params)}
                  for c in spec.cases],
        "units": UNITS, "synthetic": True, "provenance": provenance(),
    }  # fmt: skip
    write_text_atomic(marker, json.dumps(jsonable(doc), indent=1) + "\n")
    return folder


def _write_summary(folder: Path, spec: SweepSpec, summary: SweepSummary,
                   rows: list[dict[str, Any]], plots: bool) -> None:  # fmt: skip
    done = len(rows) == len(spec.cases)
    doc = {"format": SWEEP_FORMAT + ".summary", "name": spec.name, "complete": done,
           **summary.to_dict(), "units": {"worst_margin": "N", "worst_tracking": "N"}}  # fmt: skip
    write_text_atomic(folder / "summary.json", json.dumps(jsonable(doc), indent=1) + "\n")
    write_text_atomic(folder / "summary.txt", summary.table() + "\n")
    figures = plot_summary(rows, folder) if plots and rows else {}
    notes = [f"{spec.name}: {len(rows)} of {len(spec.cases)} cases; tissue model "
             f"{spec.tissue}; at least {spec.min_time:g} s and {spec.min_cycles} cycles of "
             "technique per case; fault onsets count from the technique's start."]
    write_sweep_page(folder, summary, f"massage_opt sweep: {spec.name}", figures, notes)


__all__ = ["SWEEP_FORMAT", "SweepResult", "rerun_case", "run_sweep"]
