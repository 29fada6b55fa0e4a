"""The plan cache: a repeated request is answered from disk with the same plan; any change
to an input or to the library's code is planned again; a bad entry or folder never breaks
planning."""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import os

import numpy as np
import pytest

from massage_opt.cli import main
from massage_opt.errors import OutputError
from massage_opt.model.robot import load_robot
from massage_opt.planner import cache as cache_module
from massage_opt.planner.cache import PlanCache, default_cache, resolve_cache
from massage_opt.planner.plan import plan
from massage_opt.planner.station import plan_station
from massage_opt.problem import load_problem

KNOTS = 30  # as the suite plans (conftest.KNOTS)
# the module, which massage_opt.planner.plan (the function) hides
plan_module = importlib.import_module("massage_opt.planner.plan")


@pytest.fixture
def counted(monkeypatch):
    """plan() with its OCPs replaced by a stand-in that counts the plans made."""
    calls = []

    def fake(problem, robot, scene, accept, **options):
        calls.append(problem)
        return {"plan": len(calls), "knots": problem.solver.knots}

    monkeypatch.setattr(plan_module, "_plan", fake)
    return calls


def test_a_repeated_request_is_the_same_plan_from_disk(tmp_path, robot, scene, monkeypatch):
    cache = PlanCache(tmp_path)
    problem = load_problem("push").with_solver(knots=KNOTS)
    first = plan(problem, robot, scene, cache=cache)
    assert (cache.hits, cache.misses) == (0, 1)
    monkeypatch.setattr(plan_module, "_plan", lambda *a, **k: pytest.fail("planned again"))
    again = plan(problem, robot, scene, cache=cache)
    assert (cache.hits, cache.misses) == (1, 1)
    assert again is not first
    np.testing.assert_array_equal(again.q, first.q)
    np.testing.assert_array_equal(again.dq, first.dq)
    np.testing.assert_array_equal(again.t, first.t)
    assert again.info == first.info
    # a second cache object on the same folder (another process) finds it too
    other = PlanCache(tmp_path)
    np.testing.assert_array_equal(plan(problem, robot, scene, cache=other).q, first.q)
    assert other.hits == 1


def test_every_input_and_the_code_are_in_the_key(tmp_path, robot, scene, counted, monkeypatch):
    cache = PlanCache(tmp_path)
    problem = load_problem("press").with_solver(knots=KNOTS)
    plan(problem, robot, scene, cache=cache)
    plan(problem, robot, scene, cache=cache)
    assert len(counted) == 1
    stiffer = dataclasses.replace(problem.control, correction="none")
    jerkier = load_robot(jerk=250.0)
    region = scene.regions["lumbar"]
    tissue = dataclasses.replace(region.tissue, stiffness=0.5 * region.tissue.stiffness)
    regions = {**scene.regions, "lumbar": dataclasses.replace(region, tissue=tissue)}
    softer = dataclasses.replace(scene, regions=regions)
    changed = [
        dict(technique_or_problem=problem.with_solver(knots=KNOTS + 2)),
        dict(technique_or_problem=dataclasses.replace(problem, control=stiffer)),
        dict(robot=jerkier),
        dict(scene=softer),
        dict(solver="fatrop"),
        dict(tool_speed=0.5),
        dict(near_distance=0.04),
        dict(accept_nearest=not problem.accept_nearest),
    ]
    for n, change in enumerate(changed, start=2):
        args = {"technique_or_problem": problem, "robot": robot, "scene": scene, **change}
        plan(cache=cache, **args)
        assert len(counted) == n, f"{sorted(change)} did not change the key"
        plan(cache=cache, **args)
        assert len(counted) == n, f"{sorted(change)}: the same request planned twice"
    # the library's code (every file of the package) and the cache's format
    monkeypatch.setattr(cache_module, "code_fingerprint", lambda: "another version")
    plan(problem, robot, scene, cache=cache)
    assert len(counted) == len(changed) + 2


def test_an_input_it_cannot_key_is_planned_not_cached(tmp_path, robot, scene, counted):
    cache = PlanCache(tmp_path)
    problem = load_problem("press").with_solver(knots=KNOTS)
    for _ in range(2):
        plan(problem, robot, scene, profile=object(), cache=cache)
    assert len(counted) == 2
    assert not list(tmp_path.rglob("*.pickle"))


def test_a_corrupt_entry_is_planned_again_and_replaced(tmp_path, robot, scene, counted, caplog):
    cache = PlanCache(tmp_path)
    problem = load_problem("press").with_solver(knots=KNOTS)
    plan(problem, robot, scene, cache=cache)
    (entry,) = tmp_path.rglob("*.pickle")
    entry.write_bytes(entry.read_bytes()[:20])  # truncated, as by a full disk
    with caplog.at_level(logging.WARNING):
        assert plan(problem, robot, scene, cache=cache) == {"plan": 2, "knots": KNOTS}
    assert "ignoring the plan cache entry" in caplog.text
    assert plan(problem, robot, scene, cache=cache) == {"plan": 2, "knots": KNOTS}  # replaced
    assert len(counted) == 2


def test_an_unwritable_folder_is_an_error_or_a_warning(tmp_path, robot, scene, counted, caplog):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="not a folder"):
        resolve_cache(blocker / "plans")
    # a cache whose folder cannot be written still plans (the entry is lost, and said so)
    problem = load_problem("press").with_solver(knots=KNOTS)
    with caplog.at_level(logging.WARNING):
        assert plan(problem, robot, scene, cache=PlanCache(blocker / "plans")) is not None
    assert "plan not cached" in caplog.text


def test_the_environment_moves_or_disables_the_default_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MASSAGE_OPT_PLAN_CACHE", "off")
    assert default_cache() is None
    assert resolve_cache(True) is None
    monkeypatch.setenv("MASSAGE_OPT_PLAN_CACHE", str(tmp_path / "plans"))
    assert resolve_cache(True).folder == tmp_path / "plans"
    monkeypatch.delenv("MASSAGE_OPT_PLAN_CACHE")
    monkeypatch.setenv("MASSAGE_OPT_CACHE", str(tmp_path / "cache"))
    assert default_cache().folder == tmp_path / "cache" / "plans"
    assert resolve_cache(None) is None and resolve_cache(False) is None


def test_a_station_plan_is_cached_whole(tmp_path, station):
    cache = PlanCache(tmp_path)
    problem = load_problem("press").with_solver(knots=KNOTS)
    first = plan_station(problem, station, cache=cache)
    assert cache.misses == 2  # the station's plan and its working arm's
    again = plan_station(problem, station, cache=cache)
    assert cache.hits == 1
    assert again.plans.keys() == first.plans.keys()
    for name, p in first.plans.items():
        np.testing.assert_array_equal(again.plans[name].q, p.q)
    for name, q in first.parked.items():
        np.testing.assert_array_equal(again.parked[name], q)


class _Planned(Exception):
    """Stops a command once it has asked for its plan."""


@pytest.mark.parametrize("command", ["plan", "simulate", "reproduce", "sweep"])
def test_the_command_line_uses_the_cache_unless_told_not_to(tmp_path, monkeypatch, command):
    """Each planning command hands the planner the default cache, or none with --no-cache."""
    seen = []

    def asked(*args, cache=None, **kwargs):
        seen.append(cache)
        raise _Planned

    target = {"plan": "massage_opt.cli.plan.prepare",
              "simulate": "massage_opt.cli.simulate.prepare",
              "reproduce": "massage_opt.cli.reproduce.reproduce",
              "sweep": "massage_opt.cli.sweep.run_sweep"}[command]  # fmt: skip
    monkeypatch.setattr(target, asked)
    argv = {"plan": ["plan", "press", "--out", str(tmp_path / "p.json")],
            "simulate": ["simulate", "press", "--out", str(tmp_path / "r.csv")],
            "reproduce": ["reproduce", "--out", str(tmp_path / "out")],
            "sweep": ["sweep", "robustness", "--out", str(tmp_path / "s")]}[command]  # fmt: skip
    monkeypatch.setenv("MASSAGE_OPT_PLAN_CACHE", str(tmp_path / "plans"))
    for extra in ([], ["--no-cache"]):
        with pytest.raises(_Planned):
            main(argv + extra)
    # the default cache (True, or the PlanCache it resolves to), then none
    assert [bool(c) for c in seen] == [True, False]
    assert seen[0] is True or seen[0].folder == tmp_path / "plans"


def test_a_second_plan_command_says_it_came_from_the_cache(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MASSAGE_OPT_PLAN_CACHE", str(tmp_path / "plans"))
    argv = ["plan", "push", "--knots", str(KNOTS), "--out", str(tmp_path / "p.json")]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert main(argv + ["--json"]) == 0
    again = capsys.readouterr()
    assert "from the plan cache" not in first
    assert "from the plan cache: " in again.err  # --json: the messages go to stderr
    assert json.loads(again.out)["from_cache"] is True
    assert (tmp_path / "p.json").read_text()  # the plan file is written either way


def test_only_the_latest_versions_plans_are_kept(tmp_path, robot, scene, counted):
    """Every edit of the library is a new version: the plans of all but the most recently
    used ones are removed when a plan is stored, and nothing else in the folder is."""
    old = []
    for n in range(4):  # four older versions, the first the least recently used
        folder = tmp_path / f"{n:016x}"
        (folder / "ab").mkdir(parents=True)
        (folder / "ab" / "entry.pickle").write_bytes(b"old plan")
        os.utime(folder, (1000.0 + n, 1000.0 + n))
        old.append(folder)
    mine = tmp_path / "notes"  # not a version's folder: never touched
    mine.mkdir()
    plan(load_problem("press").with_solver(knots=KNOTS), robot, scene, cache=PlanCache(tmp_path))
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == sorted([old[2].name, old[3].name, "notes", cache_module._version()])
    assert cache_module.KEEP_VERSIONS == 3


def test_a_sweep_plans_through_the_cache(tmp_path, monkeypatch):
    """run_sweep hands the cache to its planning, each planning task to plan_session, and
    a rerun case too."""
    from massage_opt.sweep import run as sweep_run

    seen = []

    def planning(technique, params, settings, cache=None):
        seen.append(cache)
        raise _Planned

    def plans(todo, spec, folder, pool, status, say, given, cache=None):
        seen.append(cache)
        raise _Planned

    monkeypatch.setattr(sweep_run, "plan_session", planning)
    monkeypatch.setattr(sweep_run, "_plans", plans)
    cache = PlanCache(tmp_path / "plans")
    with pytest.raises(_Planned):
        sweep_run.run_sweep("robustness", tmp_path / "a", jobs=1, plots=False, cache=cache)
    with pytest.raises(_Planned):
        sweep_run._plan_task("press", {}, {}, cache)
    spec = sweep_run.load_sweep("robustness")
    with pytest.raises(_Planned):
        sweep_run.rerun_case(spec, spec.cases[0].id, cache=cache)
    assert seen == [cache, cache, cache]
