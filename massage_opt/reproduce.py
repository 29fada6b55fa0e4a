"""Reproduce the paper's experiment end to end: problems -> plan -> retime -> simulate ->
compare, for the four techniques, and write the results.

:func:`reproduce` loads each shipped problem (``problems/<technique>.toml``), plans one cycle
(:func:`massage_opt.planner.plan`; a request the arm cannot meet -- the beat at the expert's
rate -- is planned at the nearest feasible rate and the report says so), retimes it at the
8 ms control period on its own timing (Ruckig), runs a session of enough cycles in PyBullet
under the adaptive admittance (:func:`massage_opt.sim.run.simulate`) with the safety
watchdog on (:class:`massage_opt.safety.Watchdog`: the scene's ISO/TS 15066
limits, the region under the tool) and evaluates the force against the expert and the
paper's robot (:mod:`massage_opt.analysis.evaluate`).

Written to ``out``, a folder reproduce owns (see :func:`prepare_folder`): each file is made
in a staging folder inside it and moved in once the whole run has succeeded (``report.json``
last), so a failed or interrupted run leaves the previous run's files as they were:

* ``report.json`` -- per technique the features (plate, wrist, f_d), the per-cell pass/fail
  against Table I with reasons, the tracking errors, the plan and run diagnostics and the
  safety events (``safety_events``: ``t`` [s], ``cause``, ``values``), and
  ``safety_events_total``;
* ``table.txt`` -- the Table II analog (expert | paper robot | ours);
* ``fig7.png`` -- force curve and spectrum per technique (the layout of the paper's Fig. 7);
  ``<technique>_force.png`` one per technique;
* ``<technique>_run.csv`` -- the run logs;
* ``index.html`` -- all of it as one self-contained web page
  (:mod:`massage_opt.analysis.page`), and ``<technique>_replay.html`` the 3D replay of each
  run (:mod:`massage_opt.analysis.replay`), both opened from the folder with no server;
* ``.massage_opt_reproduce`` -- the manifest: the files this run wrote.

``report.json`` (its schema: ``docs/report_schema.md``) lists exactly the files of the run
(``files``, role -> name, itself and the manifest included) and carries its
``provenance`` (:func:`massage_opt.provenance.provenance`: versions, git commit, platform,
date, command line).

All data produced here is simulated (labelled ``synthetic``).
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import queue
import shutil
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from massage_opt._io import jsonable, write_text_atomic
from massage_opt.analysis.evaluate import evaluate, hands_summary, window_mask
from massage_opt.analysis.page import write_page
from massage_opt.analysis.plots import plot_hands, plot_joints, plot_recordings, run_trace
from massage_opt.analysis.reference import EXPERT
from massage_opt.analysis.replay import replay_run
from massage_opt.analysis.safety import SafetyMargin, safety_margin
from massage_opt.control.correction import CORRECTIONS
from massage_opt.errors import (
    FileFormatError,
    InvalidInput,
    MassageOptError,
    UnknownName,
    UnknownTechnique,
)
from massage_opt.model.body import default_scene
from massage_opt.model.collision import StationGeometry
from massage_opt.model.robot import load_robot
from massage_opt.model.station import load_station
from massage_opt.pipeline import (
    MIN_CYCLES,
    MIN_TECHNIQUE_TIME,
    Prepared,
    PreparedStation,
    compare_corrections,
    prepare,
    prepare_station,
    run_station,
)
from massage_opt.pipeline import run as run_prepared
from massage_opt.planner.cache import PlanCache, resolve_cache
from massage_opt.planner.feasibility import search_progress
from massage_opt.problem import load_problem
from massage_opt.provenance import provenance
from massage_opt.safety import CommandUse
from massage_opt.sim.run import StationRun
from massage_opt.sim.world import DEFAULT_TISSUE, TISSUE_MODELS
from massage_opt.techniques import TECHNIQUES, get_technique

log = logging.getLogger(__name__)

DEFAULT_OUT = "reproduce_out"
PAGE = "index.html"  # the run's results as one web page
#: ``report.json``'s version (docs/report_schema.md): 2 added the page, the replays and the
#: joints figures to ``files``.
REPORT_VERSION = 2
QUICK_TIME = 6.0  # [s] of technique per run with quick=True
QUICK_CYCLES = 2
MANIFEST = ".massage_opt_reproduce"  # the files reproduce wrote into its folder (JSON)
STAGING = ".massage_opt_reproduce.partial"  # where a run writes until it has succeeded
_MANIFEST_FORMAT = "massage_opt.reproduce.manifest"


@dataclass
class ReproduceResult:
    """What :func:`reproduce` produced.

    Attributes:
        evaluation: The :class:`massage_opt.analysis.evaluate.Evaluation`.
        logs: Run logs by technique.
        plans: Planner results by technique.
        files: Files written, by role.
        timings: Wall time per stage and technique [s].
        out: Output directory.
        safety_events: Safety events by technique (dicts ``t`` [s], ``cause``, ``values``;
            empty lists when the watchdog was off).
        watchdog: Whether the runs had the safety watchdog.
        removed: Files of the previous run in ``out`` that this run no longer writes, which
            it removed (names).
        others: Entries of ``out`` that reproduce did not write, left alone (names).
        stations: For a technique run on two arms (the beat): its station summary
            (:func:`station_summary`: rates, contact fractions, least distances).
        station_runs: The two-arm runs (:class:`~massage_opt.sim.run.StationRun`).
    """

    evaluation: Any
    logs: dict[str, Any]
    plans: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)
    out: Path = Path(DEFAULT_OUT)
    safety_events: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    watchdog: bool = True
    removed: tuple[str, ...] = ()
    others: tuple[str, ...] = ()
    stations: dict[str, dict[str, Any]] = field(default_factory=dict)
    station_runs: dict[str, StationRun] = field(default_factory=dict)

    @property
    def safety_events_total(self) -> int:
        """Number of safety events over all techniques."""
        return sum(len(v) for v in self.safety_events.values())


class OutputFolderNotOwned(MassageOptError, ValueError):
    """An output folder is not empty and holds no reproduce manifest: its files are someone
    else's, and writing there would mix the run's files with them or overwrite them.

    Attributes:
        path: The folder.
        entries: Its entries (names), sorted.
        legacy: Whether it looks like the output of a reproduce from before the manifest
            (a ``report.json`` of format ``massage_opt.reproduce``).
    """

    def __init__(self, path: Any, entries: Iterable[str], legacy: bool = False) -> None:
        self.path = str(path)
        self.entries = sorted(entries)
        self.legacy = legacy
        shown = ", ".join(repr(e) for e in self.entries[:3])
        if len(self.entries) > 3:
            shown += f" and {len(self.entries) - 3} more"
        if legacy:
            why = (
                "it looks like the output of an older massage_opt reproduce, which kept no "
                f"manifest of its files ({MANIFEST}): remove the folder or use a new one"
            )
        else:
            why = "use a new or empty folder (--out), or empty this one yourself"
        super().__init__(
            f"output folder {self.path} is not empty and was not written by reproduce "
            f"(it holds {shown}); {why}"
        )


def _names(value: Any, manifest: Path) -> tuple[str, ...]:
    """The file names of a manifest, each a plain name in the folder (a manifest that
    names a path outside it, or the bookkeeping files, is refused: reruns delete these)."""
    if not isinstance(value, list):
        raise FileFormatError(manifest, "'files' is not a list of names")
    names = []
    for name in value:
        if (
            not isinstance(name, str)
            or name in ("", ".", "..", MANIFEST, STAGING)
            or Path(name).name != name
            or "\\" in name
        ):
            raise FileFormatError(
                manifest,
                f"'files' holds {name!r}, not a file name in this folder; remove the folder "
                "or use a new one",
            )
        names.append(name)
    return tuple(sorted(set(names)))


def _read_manifest(path: Path) -> tuple[str, ...]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(
            path, f"unreadable reproduce manifest ({exc}); remove the folder or use a new one"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != _MANIFEST_FORMAT:
        raise FileFormatError(
            path, f"not a reproduce manifest (format {_MANIFEST_FORMAT!r} expected)"
        )
    return _names(doc.get("files"), path)


def _write_manifest(folder: Path, names: Iterable[str]) -> Path:
    doc = {
        "format": _MANIFEST_FORMAT,
        "version": 1,
        "note": (
            "files massage-opt reproduce wrote in this folder; a rerun replaces them and "
            "removes those it no longer writes, and leaves every other file alone"
        ),
        "files": sorted(set(names)),
    }
    return write_text_atomic(folder / MANIFEST, json.dumps(doc, indent=1) + "\n")


def _is_legacy_report(path: Path) -> bool:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(doc, dict) and doc.get("format") == "massage_opt.reproduce"


@dataclass
class OutputFolder:
    """A folder :func:`prepare_folder` claimed for one run of :func:`reproduce`.

    The run writes into :attr:`staging` (made by :meth:`stage` before the techniques run:
    each technique's worker writes its run logs, figures and replay there as soon as it has
    them); :meth:`commit` moves
    the files into the folder and removes the previous run's files this run did not write;
    :meth:`abandon` (a failed or interrupted run) drops the staging folder and leaves the
    folder as it was.

    Attributes:
        path: The folder.
        previous: Files the previous run wrote there (its manifest; empty if none).
        others: Entries reproduce did not write (a file a user put in a folder reproduce
            owns): never touched.
        fresh: Whether the folder was new or empty (:func:`prepare_folder` wrote its
            manifest), so that :meth:`abandon` leaves it empty again.
        created: Whether :func:`prepare_folder` made the folder (:meth:`abandon` removes it).
    """

    path: Path
    previous: tuple[str, ...] = ()
    others: tuple[str, ...] = ()
    fresh: bool = False
    created: bool = False

    @property
    def staging(self) -> Path:
        """Where the run writes its files until :meth:`commit`."""
        return self.path / STAGING

    def stage(self) -> Path:
        """Make :attr:`staging` (empty) and return it."""
        self.staging.mkdir(exist_ok=True)
        return self.staging

    def commit(self, written: Sequence[str]) -> tuple[str, ...]:
        """Move ``written`` (names in :attr:`staging`, in the order given: the last one, the
        report, marks a complete run) into the folder, replacing the previous run's files,
        remove the previous run's files not in ``written`` and write the manifest. Returns
        the names removed."""
        names = _names(list(written), self.path / MANIFEST)
        # claim both runs' files first: a crash between the moves leaves nothing unowned
        _write_manifest(self.path, set(self.previous) | set(names))
        self.fresh = self.created = False  # from here on the folder holds this run's files
        for name in written:
            os.replace(self.staging / name, self.path / name)
        removed = []
        for name in sorted(set(self.previous) - set(names)):
            stale = self.path / name
            # a folder or a dangling name is not a file reproduce wrote: leave it
            if stale.is_symlink() or stale.is_file():
                stale.unlink()
                removed.append(name)
        shutil.rmtree(self.staging, ignore_errors=True)
        _write_manifest(self.path, names)
        return tuple(removed)

    def abandon(self) -> None:
        """Drop the staged files; the folder keeps the previous run's files (or, if this run
        made it, is removed again)."""
        shutil.rmtree(self.staging, ignore_errors=True)
        if self.fresh:
            (self.path / MANIFEST).unlink(missing_ok=True)
        if self.created:
            try:
                self.path.rmdir()  # only if still empty: something else may be there now
            except OSError:
                pass


def prepare_folder(out: str | os.PathLike[str]) -> OutputFolder:
    """Claim ``out`` for a run of :func:`reproduce`, before any long work starts.

    The rule: reproduce writes only into a folder that is new, empty, or holds its manifest
    (``.massage_opt_reproduce``, the files an earlier run wrote). A new or empty folder gets
    a manifest at once, so an interrupted first run still leaves a folder reproduce knows
    as its own. Anything else is refused with :class:`OutputFolderNotOwned`, and nothing in
    it is touched: a rerun replaces and removes only files a manifest names, so a mistyped
    ``--out`` (a home folder, a source tree) can never lose a file. Leftovers of an earlier
    run that was killed (its staging folder, a manifest's temporary file) are removed.

    Raises:
        OutputFolderNotOwned: ``out`` is a non-empty folder without a manifest.
        InvalidInput: ``out`` exists and is not a folder.
        FileFormatError: The manifest is unreadable or names a path outside the folder.
    """
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise InvalidInput("out", str(path), "a folder (new, empty, or written by reproduce)")
    created = not path.exists()
    path.mkdir(parents=True, exist_ok=True)
    entries = {e.name for e in path.iterdir()}
    leftovers = {e for e in entries if e.startswith(f".{MANIFEST}.") and e.endswith(".tmp")}
    # a manifest's temporary file alone is a first run killed while claiming the folder
    fresh = not (entries - leftovers)
    if MANIFEST in entries:
        previous = _read_manifest(path / MANIFEST)
    elif not fresh:
        raise OutputFolderNotOwned(path, entries, _is_legacy_report(path / "report.json"))
    else:
        previous = ()
        _write_manifest(path, ())
    for name in leftovers:
        (path / name).unlink(missing_ok=True)
    shutil.rmtree(path / STAGING, ignore_errors=True)
    others = tuple(sorted(entries - set(previous) - leftovers - {MANIFEST, STAGING}))
    return OutputFolder(path, previous, others, fresh=fresh, created=created)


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
    arms: int = 2,
    jobs: int = 1,
    tissue: str = DEFAULT_TISSUE,
    cache: Any = None,
) -> ReproduceResult:
    """Run the whole pipeline for ``techniques`` and write the results to ``out``.

    Args:
        out: Output folder: new, empty, or one an earlier run wrote (see
            :func:`prepare_folder`; checked before any work starts).
        quick: Short runs (about ``QUICK_TIME`` s of technique each) for a smoke test.
        techniques: Subset of :data:`TECHNIQUES`.
        robot: Robot (default the Zu7); scene: scene (default :func:`default_scene`).
        progress: Called with one line of text per step (the CLI prints them).
        plots: Write the figures.
        watchdog: Run each technique under the safety watchdog
            (:class:`~massage_opt.safety.Watchdog`); a trip stops that run
            (protective stop) and is reported.
        arms: 2 (default): the beat on the paper's two arms, fists alternating
            (:func:`~massage_opt.pipeline.prepare_station`); 1: today's single-arm beat.
            The other techniques use one arm either way.
        jobs: Worker processes: each technique runs in its own (``spawn``ed: the robot
            and scene are sent to it, or loaded there when None), ``jobs`` at a time; 1
            (default) runs them one after the other in this process. The report is the
            same either way: every stage is deterministic.
        tissue: The simulation's tissue model (:data:`massage_opt.sim.world.TISSUE_MODELS`;
            default the analytic skin).
        cache: Where plans are looked up and stored (:func:`massage_opt.planner.plan`'s
            ``cache``: a :class:`~massage_opt.planner.cache.PlanCache`, a folder, True for
            the default one); None (default): every technique is planned. The report says
            which plans came from it (``plans.<technique>.from_cache``).

    Raises:
        OutputFolderNotOwned: ``out`` is not empty and no reproduce wrote it.
        InvalidInput: An empty ``techniques``, ``arms`` not 1 or 2, ``jobs`` < 1.
        UnknownName: ``tissue`` is not a tissue model.
        OutputError: ``cache`` is a folder that cannot be written.
    """
    for name in techniques:
        if name not in TECHNIQUES:
            raise UnknownTechnique(name, TECHNIQUES)
    if not techniques:
        raise InvalidInput("techniques", techniques, f"a non-empty subset of {TECHNIQUES}")
    if isinstance(arms, bool) or arms not in (1, 2):
        raise InvalidInput("arms", arms, "1 (single-arm beat) or 2 (the paper's two arms)")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InvalidInput("jobs", jobs, "an integer >= 1 (worker processes)")
    if tissue not in TISSUE_MODELS:
        raise UnknownName("tissue model", tissue, TISSUE_MODELS)
    say = progress or (lambda line: log.info("%s", line))
    began = time.perf_counter()
    cache = resolve_cache(cache)
    # the folder is checked (and claimed) before the minutes of planning and simulation
    folder = prepare_folder(out)
    out = folder.path
    if folder.previous:
        say(f"output folder {out}: replacing the files of its previous reproduce run")
    if folder.others:
        say(
            f"output folder {out}: leaving alone {len(folder.others)} entries reproduce did "
            "not write: " + ", ".join(folder.others)
        )
    try:
        return _run(folder, say, began, quick, techniques, robot, scene, plots, watchdog, arms,
                    jobs, tissue, cache)  # fmt: skip
    except BaseException:
        # failed or interrupted (Ctrl-C): the folder keeps the previous run's files
        folder.abandon()
        raise


def _run(
    folder: OutputFolder,
    say: Callable[[str], None],
    began: float,
    quick: bool,
    techniques: Sequence[str],
    robot: Any,
    scene: Any,
    plots: bool,
    watchdog: bool,
    arms: int,
    jobs: int,
    tissue: str,
    cache: PlanCache | None,
) -> ReproduceResult:
    """The pipeline of :func:`reproduce`, writing into the folder's staging folder, then
    the commit."""
    out = folder.path
    robot = load_robot() if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    stage = folder.stage()  # each technique writes its own files there as it finishes
    options = {"quick": quick, "watchdog": bool(watchdog), "arms": arms, "tissue": tissue,
               "cache": cache, "outputs": stage, "plots": plots}  # fmt: skip
    done = _schedule(techniques, robot, scene, options, jobs, say)
    logs = {name: d.run for name, d in done.items()}
    plans = {name: d.plan for name, d in done.items()}
    timings = {name: d.times for name, d in done.items()}
    safety = {name: d.safety for name, d in done.items()}
    stations = {name: d.station for name, d in done.items() if d.station is not None}
    station_runs = {name: d.station_run for name, d in done.items()
                    if d.station_run is not None}  # fmt: skip
    corrections = next((d.corrections for d in done.values() if d.corrections), {})
    evaluation = evaluate(logs)
    files: dict[str, Path] = {}
    for d in done.values():
        files.update(d.files)
    if plots:
        say("writing Fig. 7")
        files["fig7"] = stage / "fig7.png"
        plot_recordings({name: run_trace(run, name) for name, run in logs.items()},
                        files["fig7"], reference=EXPERT,
                        title="Simulated robot massage: force (plate) and spectrum")  # fmt: skip
    table = evaluation.table() + "\n" + safety_summary(safety, watchdog)
    for name, summary in stations.items():
        table += "\n" + station_text(name, summary)
    table += "\n" + corrections["line"] if corrections else ""
    files["table"] = write_text_atomic(stage / "table.txt", table + "\n")
    tech_report = evaluation.to_dict()
    for name, events in safety.items():
        entry = tech_report.get("techniques", {}).get(name)
        if isinstance(entry, dict):
            entry["safety_events"] = events
            margin = done[name].margin
            entry["safety_margin"] = margin.to_dict() if margin is not None else None
    report = {
        "format": "massage_opt.reproduce",
        "version": REPORT_VERSION,
        "synthetic": True,
        "note": "simulated (PyBullet) robot runs compared with the seed paper's Tables I-II",
        "quick": bool(quick),
        **tech_report,
        "watchdog": bool(watchdog),
        "safety_events_total": sum(len(v) for v in safety.values()),
        "arms": int(arms),
        "stations": stations,
        "corrections": corrections,
        "plans": {
            name: {
                "frequency": float(p.frequency),
                "period": float(p.period),
                "amplitude": float(p.amplitude),
                "status": p.status,
                "success": bool(p.success),
                "solve_time": float(p.solve_time),
                "total_time": float(p.total_time),
                "from_cache": done[name].from_cache,
                "meta": {**p.info.as_dict(), **p.meta},
            }
            for name, p in plans.items()
        },
        "timings": timings,
        # wall time of the whole run up to this report [s]: planning, simulation, figures
        "wall_time": time.perf_counter() - began,
        "provenance": provenance(),
        # exactly the files of this run: the outputs, this report and the manifest
        "files": {
            **{k: v.name for k, v in files.items()},
            "report": "report.json",
            "page": PAGE,
            "manifest": MANIFEST,
        },
    }
    files["page"] = write_page(stage, _clean(report), PAGE)
    files["report"] = write_text_atomic(
        stage / "report.json", json.dumps(_clean(report), indent=2) + "\n"
    )
    # report.json last: once it is in place the folder holds one complete run
    removed = folder.commit([v.name for k, v in files.items() if k != "report"] + ["report.json"])
    files = {k: out / v.name for k, v in files.items()}
    files["manifest"] = out / MANIFEST
    if removed:
        say(f"removed {len(removed)} files of the previous run: " + ", ".join(removed))
    say(f"wrote {out / 'report.json'}")
    return ReproduceResult(
        evaluation,
        logs,
        plans,
        files,
        timings,
        out,
        safety,
        watchdog=bool(watchdog),
        removed=removed,
        others=folder.others,
        stations=stations,
        station_runs=station_runs,
    )


@dataclass
class _TechniqueRun:
    """One technique's share of a reproduce run (what :func:`_technique` returns, from this
    process or a worker)."""

    run: Any
    plan: Any
    times: dict[str, float]
    safety: list[dict[str, Any]]
    station: dict[str, Any] | None = None
    station_run: StationRun | None = None
    corrections: dict[str, Any] | None = None
    plan_scene: Any = None  # the scene the plan was made in (a station arm's own base)
    margin: SafetyMargin | None = None  # judged on the true tissue force
    from_cache: bool = False  # the plan was the plan cache's
    files: dict[str, Path] = field(default_factory=dict)  # what it wrote, by role


@dataclass
class _Planned:
    """One technique planned (what the plan task returns, in this process or a worker):
    its one-arm ``prepared`` or its station's ``ready``, the plan (a station's first arm's)
    and the scene it was made in."""

    name: str
    plan: Any
    plan_scene: Any
    prepared: Prepared | None
    ready: PreparedStation | None
    times: dict[str, float]
    from_cache: bool

    @property
    def one_arm(self) -> Prepared:
        """The one-arm session the beat's strike corrections run (a station's first arm's)."""
        if self.ready is not None:
            return next(iter(self.ready.prepared.values()))
        assert self.prepared is not None
        return self.prepared


def _plan_technique(name: str, robot: Any, scene: Any, *, quick: bool, arms: int,
                    cache: PlanCache | None, say: Callable[[str], None],
                    **_: Any) -> _Planned:  # fmt: skip
    """Plan one technique (a station's plan for the two-arm beat) for its reproduce run."""
    lengths: dict[str, Any] = {"min_time": QUICK_TIME if quick else MIN_TECHNIQUE_TIME,
                               "min_cycles": QUICK_CYCLES if quick else MIN_CYCLES}  # fmt: skip
    t0 = time.perf_counter()
    problem = load_problem(name)
    two = arms > 1 and get_technique(name).alternate
    say(f"[{name}] planning ({problem.source or name})" + (" on two arms" if two else ""))
    hits = 0 if cache is None else cache.hits
    ready = prepared = None
    with search_progress(lambda line: say(f"[{name}] {line}")):
        if two:
            station = load_station(arms, robot=robot, scene=scene)
            ready = prepare_station(problem, station, accept_nearest=True, cache=cache,
                                    **lengths)  # fmt: skip
            arm, p = next(iter(ready.plan.plans.items()))
            plan_scene = station.arm(arm).scene
        else:
            prepared = prepare(problem, robot, scene, accept_nearest=True, cache=cache,
                               **lengths)  # fmt: skip
            p, plan_scene = prepared.plan, scene
    times = {"plan": time.perf_counter() - t0}
    from_cache = cache is not None and cache.hits > hits
    say(
        f"[{name}] planned in {times['plan']:.1f} s"
        + (" (from the plan cache)" if from_cache else "")
        + f": {p.info.used.frequency:.3g} Hz"
        + (f" per arm, {ready.rate:.3g} Hz at the station" if ready is not None else "")
        + (" (nearest feasible)" if p.info.accepted_nearest else "")
    )
    return _Planned(name, p, plan_scene, prepared, ready, times, from_cache)


def _run_technique(planned: _Planned, robot: Any, scene: Any, *, watchdog: bool, tissue: str,
                   say: Callable[[str], None], outputs: Path | None = None, plots: bool = True,
                   **_: Any) -> _TechniqueRun:  # fmt: skip
    """Simulate one planned technique; write its run logs and (``plots``) its figures and
    3D replay into ``outputs``. A one-arm beat's run is also its own correction's entry
    (``corrections``); the other corrections are tasks of their own (:func:`_correction`)."""
    name, ready, times = planned.name, planned.ready, dict(planned.times)
    station_run = summary = None
    corrections: dict[str, Any] | None = None

    def sim_progress(t: float, t_end: float, name: str = name) -> None:
        say(f"[{name}] simulating {t:5.1f} / {t_end:.1f} s")

    t2 = time.perf_counter()
    if ready is not None:
        station_run = run_station(ready, progress=sim_progress, watchdog=bool(watchdog),
                                  tissue=tissue)  # fmt: skip
        run = station_run.combined
        summary = station_summary(ready, station_run, name)
    else:
        run = run_prepared(planned.prepared, progress=sim_progress, watchdog=bool(watchdog),
                           tissue=tissue)  # fmt: skip
    times["simulate"] = time.perf_counter() - t2
    if get_technique(name).position_mode and ready is None:  # its run is one correction's
        own = run.meta["beat_correction"]
        corrections = {
            c: _correction(planned, c, robot, scene, watchdog=watchdog, tissue=tissue)
            if c != own else {**_correction_entry(compare_corrections(
                planned.one_arm, (c,), reuse={c: run})[c], run), "wall_time": 0.0}
            for c in CORRECTIONS
        }  # fmt: skip
    say(
        f"[{name}] simulated {run.meta['simulated_time']:.1f} s in {times['simulate']:.1f} s "
        f"({run.meta['real_time_factor']:.2f}x real time)"
    )
    safety = [{"t": float(e["t"]), "cause": e["cause"], "values": e["values"]}
              for e in run.safety_events]  # fmt: skip
    if watchdog:
        say(f"[{name}] safety events: {len(safety)}")
        for e in safety:
            say(f"[{name}]   t = {e['t']:.3f} s: {e['cause']} {e['values']}")
    else:
        say(f"[{name}] safety watchdog off")
    margin = safety_margin(run, scene)  # the true tissue force (both hands' on a station)
    say(f"[{name}] {margin}")
    if "command_use" in run.meta:
        say(f"[{name}] {CommandUse.from_dict(run.meta['command_use'])}")
    p, plan_scene = planned.plan, planned.plan_scene
    files = {} if outputs is None else _files(name, run, station_run, p, plan_scene, robot,
                                              scene, outputs, plots, say)  # fmt: skip
    return _TechniqueRun(run, p, times, safety, summary, station_run, corrections, plan_scene,
                         margin, planned.from_cache, files)  # fmt: skip


def _correction(planned: _Planned, correction: str, robot: Any, scene: Any, *, watchdog: bool,
                tissue: str, **_: Any) -> dict[str, Any]:  # fmt: skip
    """One strike correction's run of the beat's one-arm session, as its entry in
    ``report.json``'s ``corrections`` (with ``wall_time`` [s], the run's)."""
    t0 = time.perf_counter()
    runs = compare_corrections(planned.one_arm, (correction,), watchdog=bool(watchdog),
                               tissue=tissue)  # fmt: skip
    return {**_correction_entry(runs[correction], None), "wall_time": time.perf_counter() - t0}


def _correction_entry(run: Any, main: Any) -> dict[str, Any]:
    return {**run.summary(), "reused": run.log is main}


def corrections_report(entries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The beat's strike corrections side by side (``report.json`` ``corrections``): per
    correction (in :data:`~massage_opt.control.correction.CORRECTIONS`' order) its Table I
    cells and the peak-force error of every strike (one arm's session of the beat run with
    each: :func:`~massage_opt.pipeline.compare_corrections`); ``line`` for the table (no
    wall time in it, so that two runs write the same table); ``wall_time`` [s] what their
    runs took together (in the progress line and the report; reproduce's own run of a
    one-arm beat, reused for its correction, adds none)."""
    out: dict[str, Any] = {}
    wall = 0.0
    for name in CORRECTIONS:
        if name in entries:
            entry = dict(entries[name])
            wall += entry.pop("wall_time", 0.0)
            out[name] = entry
    out["wall_time"] = wall
    out["line"] = "beat strike corrections (one arm, same session): " + "; ".join(
        f"{name} {e['score']}/{e['total']} cells, peak-force error (desired - measured) "
        f"mean {e['peak_error']['mean']:+.2f} N, mean |e| {e['peak_error']['mean_abs']:.2f} N "
        f"over {len(e['strikes'])} strikes" for name, e in out.items() if isinstance(e, dict)
    )  # fmt: skip
    return out


def _files(name: str, run: Any, station_run: StationRun | None, p: Any, plan_scene: Any,
           robot: Any, scene: Any, out: Path, plots: bool,
           say: Callable[[str], None]) -> dict[str, Path]:  # fmt: skip
    """One technique's files in ``out``, by role: its run log (and each arm's), and with
    ``plots`` its force figure (the plate channel: the technique phase against real time
    with its ``f_d``, the expert's Table I band and the evaluation window shaded, and that
    window's spectrum: :func:`~massage_opt.analysis.plots.run_trace`), its joints against
    their limits, the two hands' forces (a station) and its 3D replay."""
    files = {f"{name}_run": run.to_csv(out / f"{name}_run.csv")}
    for arm, arm_log in (station_run.logs.items() if station_run is not None else ()):
        files[f"{name}_{arm}_run"] = arm_log.to_csv(out / f"{name}_{arm}_run.csv")
    if not plots:
        return files
    say(f"[{name}] writing its figures and 3D replay")
    files[f"{name}_figure"] = out / f"{name}_force.png"
    plot_recordings({name: run_trace(run, name)}, files[f"{name}_figure"], reference=EXPERT,
                    title=f"Simulated {name}: force (plate) and spectrum")  # fmt: skip
    if station_run is not None:
        files[f"{name}_hands"] = _plot_hands(station_run, name, out / f"{name}_hands.png")
    files[f"{name}_joints"] = out / f"{name}_joints.png"
    plot_joints(p, robot, plan_scene, files[f"{name}_joints"])
    shown = station_run.logs if station_run is not None else run
    files[f"{name}_replay"] = replay_run(shown, out / f"{name}_replay.html", robot=robot,
                                         scene=scene).path  # fmt: skip
    return files


#: What a reproduce run is made of: each task's function, called with its inputs, the
#: robot, the scene and the run's options (keyword).
_TASKS: dict[str, Callable[..., Any]] = {
    "plan": _plan_technique,
    "run": _run_technique,
    "correction": _correction,
}

#: About how long each task takes [s] (both cores busy, plans from the cache, at the
#: shipped lengths, 2026-12-25): a free worker takes the longest one ready, every plan
#: first (a plan makes its technique's other tasks ready).
_COST = {("plan", "beat"): 1.0, ("run", "beat"): 12.0, ("run", "push"): 9.0,
         ("run", "press"): 8.5, ("run", "vibrate"): 8.0, ("correction", "beat"): 4.0}  # fmt: skip


@dataclass(frozen=True)
class _Task:
    """One piece of a reproduce run: ``_TASKS[kind](*inputs, robot, scene, **options)``."""

    kind: str
    technique: str
    inputs: tuple[Any, ...] = ()

    @property
    def priority(self) -> tuple[int, float]:
        return (self.kind != "plan", -_COST.get((self.kind, self.technique), 0.0))


def _follow(task: _Task, result: Any) -> list[_Task]:
    """The tasks ``task``'s result makes ready: a plan's run and, for the two-arm beat, one
    task per strike correction (a one-arm beat's run makes them itself: its run is one)."""
    if task.kind != "plan":
        return []
    follow = [_Task("run", task.technique, (result,))]
    if get_technique(task.technique).position_mode and result.ready is not None:
        follow += [_Task("correction", task.technique, (result, name)) for name in CORRECTIONS]
    return follow


def _do(task: _Task, robot: Any, scene: Any, options: dict[str, Any],
        say: Callable[[str], None]) -> Any:  # fmt: skip
    return _TASKS[task.kind](*task.inputs, robot, scene, say=say, **options)


def _worker(task: _Task, robot: Any, scene: Any, options: dict[str, Any], lines: Any) -> Any:
    """A task in a worker process; its progress lines go to the ``lines`` queue."""
    return _do(task, robot, scene, options, lines.put)


def _schedule(
    techniques: Sequence[str],
    robot: Any,
    scene: Any,
    options: dict[str, Any],
    jobs: int,
    say: Callable[[str], None],
) -> dict[str, _TechniqueRun]:
    """Every task of the run, ``jobs`` at a time: in this process (``jobs`` 1), else in
    worker processes (started fresh: ``spawn``, not a fork of a process whose BLAS and
    solver threads may hold locks), the workers' progress lines passed on as they come.
    The beat's station run and its strike corrections are tasks of their own, so that the
    two workers share the work evenly."""
    ready = [_Task("plan", name, (name,)) for name in techniques]
    runs: dict[str, _TechniqueRun] = {}
    entries: dict[str, dict[str, dict[str, Any]]] = {}

    def take() -> _Task:
        ready.sort(key=lambda t: t.priority)
        return ready.pop(0)

    def done(task: _Task, result: Any) -> None:
        ready.extend(_follow(task, result))
        if task.kind == "run":
            runs[task.technique] = result
            entries.setdefault(task.technique, {}).update(result.corrections or {})
        elif task.kind == "correction":
            entries.setdefault(task.technique, {})[task.inputs[1]] = result

    if jobs == 1:
        while ready:
            task = take()
            done(task, _do(task, robot, scene, options, say))
    else:
        context = multiprocessing.get_context("spawn")
        with context.Manager() as manager:
            lines = manager.Queue()
            with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
                running: dict[Any, _Task] = {}
                try:
                    while ready or running:
                        while ready and len(running) < jobs:
                            task = take()
                            running[pool.submit(_worker, task, robot, scene, options,
                                                lines)] = task  # fmt: skip
                        finished, _ = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                        _drain(lines, say)
                        for future in finished:
                            # a task's error is the run's
                            done(running.pop(future), future.result())
                    _drain(lines, say)
                except BaseException:
                    for future in running:
                        future.cancel()
                    raise
    for name, found in entries.items():
        if found:
            runs[name].corrections = corrections_report(found)
            line = runs[name].corrections["line"]
            say(f"{line}; {runs[name].corrections['wall_time']:.0f} s added")
    return {name: runs[name] for name in techniques}


def _drain(lines: Any, say: Callable[[str], None]) -> None:
    while True:
        try:
            say(lines.get_nowait())
        except queue.Empty:
            return


def station_summary(ready: PreparedStation, run: StationRun, technique: str) -> dict[str, Any]:
    """A two-arm run in figures: the planned rates, each hand's measured rate, contact
    fraction and peak, and the least distances, of the planned sessions and of the run's
    measured joints (every control period; an idle arm at its planned hold)."""
    hands = hands_summary(run.logs, run.combined, technique)
    pair = ready.plan.pair
    station = ready.station
    geometry = StationGeometry([(a.name, a.robot, a.base) for a in station.arms],
                               station.scene)  # fmt: skip
    k = len(run.combined.t)
    measured = [run.logs[a.name].q if a.name in run.logs else ready.sessions[a.name].q[:k]
                for a in station.arms]  # fmt: skip
    ran = geometry.check(measured, run.combined.t, minimum=ready.plan.min_distance)
    return {
        "arms": [a.name for a in ready.station.arms],
        "layout": ready.station.layout,
        "planned_rate": ready.rate,  # [Hz] strikes per second of both hands
        "per_arm_frequency": {n: p.frequency for n, p in ready.plan.plans.items()},  # [Hz]
        "hands": {n: asdict(h) for n, h in hands.items()},
        "min_distance": ready.plan.min_distance,  # [m] the least allowed
        "distances": ready.distances.as_dict(),  # [m] planned, at every 8 ms sample
        "run_distances": ran.as_dict(),  # [m] the simulated run's measured joints
        "pair": None if pair is None else {
            "knot_distance": pair.knot_distance, "iterations": pair.iterations,
            "solve_time": pair.solve_time, "status": pair.status},
        "plan_time": ready.plan.total_time,  # [s]
        "simulation": {k: run.meta[k] for k in ("wall_time", "simulated_time",
                                                "real_time_factor")},
    }  # fmt: skip


def station_text(technique: str, summary: dict[str, Any]) -> str:
    """Lines of text of a :func:`station_summary` for the table."""
    lines = [f"{technique} on {len(summary['arms'])} arms ({summary['layout']} layout): "
             f"planned {summary['planned_rate']:.3f} Hz at the station"]  # fmt: skip
    for name, h in summary["hands"].items():
        lines.append(f"  {name} hand: {h['rate']:.3f} Hz, in contact "
                     f"{100 * h['contact_fraction']:.0f} % of the {h['window']} window, "
                     f"peak {h['peak']:.1f} N")  # fmt: skip
    planned, ran = summary["distances"], summary["run_distances"]
    for kind in ("arm_arm", "arm_table", "arm_body"):
        if planned.get(kind) and ran.get(kind):
            lines.append(f"  least {kind.replace('_', '-')} distance: planned "
                         f"{100 * planned[kind]['distance']:.1f} cm, in the run "
                         f"{100 * ran[kind]['distance']:.1f} cm (minimum "
                         f"{100 * summary['min_distance']:.1f} cm)")  # fmt: skip
    return "\n".join(lines)


def _plot_hands(run: StationRun, technique: str, path: Path) -> Path:
    combined = run.combined
    mask, _ = window_mask(combined, technique)
    t = combined.t
    start = float(t[mask][0]) if mask.any() else float(t[0])
    plot_hands(t, combined.plate_force, {n: lg.wrist_force for n, lg in run.logs.items()},
               path, title=f"Two-arm {technique}: plate and each hand's wrist force",
               time_window=(start, start + 3.0))  # fmt: skip
    return path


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


__all__ = [
    "DEFAULT_OUT",
    "MANIFEST",
    "TECHNIQUES",
    "OutputFolder",
    "OutputFolderNotOwned",
    "ReproduceResult",
    "prepare_folder",
    "reproduce",
    "safety_summary",
]
