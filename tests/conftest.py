"""Shared fixtures. The expensive ones are session-scoped, so each technique is planned
once per suite run (at :data:`KNOTS`, enough for every check here; the shipped problems use
60-100 knots, measured in benchmarks/)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Mapping

import pytest
from hypothesis import settings

from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot
from massage_opt.model.station import load_station
from massage_opt.pipeline import Prepared, prepare, prepare_station, run_station
from massage_opt.planner import Plan, feasibility
from massage_opt.problem import load_problem

# every test plans afresh (and the command lines it runs too): a plan from the cache
# would test the cache, not the planner (tests/test_plan_cache.py tests the cache)
os.environ["MASSAGE_OPT_PLAN_CACHE"] = "off"

# the randomized tests draw the same cases on every machine and run, so the suite gives one
# answer everywhere (a case drawn afresh each run once failed one run in several);
# MASSAGE_OPT_EXPLORE=1 draws new ones, to look for such cases on purpose
settings.register_profile("same", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("explore" if os.environ.get("MASSAGE_OPT_EXPLORE") else "same")

KNOTS = 30
#: The push's lift-off needs the 20 harmonics of its shipped indentation, 4 knots each
#: (Template.harmonics): at 30 knots the 0.2 s lift-off and landing are smeared over 0.6 s.
PUSH_KNOTS = 80
#: The beat the tests run: the expert's 2.79 Hz is beyond one arm (test_ocp checks that),
#: so a feasible rate.
BEAT_FREQUENCY = 1.1


class _Lazy(Mapping[str, Prepared]):
    """Technique -> its prepared session, planned on first use and kept."""

    def __init__(self, robot, scene) -> None:
        self._robot, self._scene = robot, scene
        self._done: dict[str, Prepared] = {}

    def __getitem__(self, name: str) -> Prepared:
        if name not in self._done:
            problem = load_problem(name).with_solver(knots=PUSH_KNOTS if name == "push" else KNOTS)
            if name == "beat":
                problem = dataclasses.replace(
                    problem, timing=dataclasses.replace(problem.timing, frequency=BEAT_FREQUENCY)
                )
            self._done[name] = prepare(problem, self._robot, self._scene)
        return self._done[name]

    def __iter__(self) -> Iterator[str]:
        return iter(("beat", "press", "push", "vibrate"))

    def __len__(self) -> int:
        return 4


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def scene(robot):
    return default_scene(robot)


@pytest.fixture(scope="session")
def prepared(robot, scene) -> Mapping[str, Prepared]:
    """Technique -> :class:`~massage_opt.pipeline.Prepared` (plan, cycle, session, checks)."""
    return _Lazy(robot, scene)


@pytest.fixture(scope="session")
def plans(prepared) -> Mapping[str, Plan]:
    """Technique -> its plan (the one in ``prepared``)."""
    return {name: prepared[name].plan for name in ("press", "push", "vibrate")}


@pytest.fixture(scope="session")
def station(robot, scene):
    """The dual-arm station (two Zu7 arms either side of the table)."""
    return load_station(2, robot=robot, scene=scene)


@pytest.fixture(scope="session")
def station_beat(station):
    """The two-arm beat at the expert's combined 2.79 Hz (each arm half of it), planned at
    :data:`KNOTS` and prepared with a few cycles; each arm's feasibility from 2 of the 8
    cold starts, for the suite's time (test_ocp checks the starts across knot counts)."""
    problem = load_problem("beat").with_solver(knots=KNOTS)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(feasibility, "START_YAWS", (0.0, 180.0))
        return prepare_station(problem, station, min_time=4.0, min_cycles=3)


@pytest.fixture(scope="session")
def station_beat_run(station_beat):
    """The two-arm beat simulated under the watchdog."""
    return run_station(station_beat, watchdog=True)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory, robot, scene):
    """A quick reproduce of the press in this process, on the analytic skin (the patch
    layer runs in the simulation tests), with its figures, replay and page: (result,
    folder, progress lines). Its tests are in the xdist group ``"tiny-reproduce"``, so it
    runs once."""
    from massage_opt.reproduce import reproduce

    out, lines = tmp_path_factory.mktemp("tiny"), []
    result = reproduce(out, quick=True, techniques=("press",), robot=robot, scene=scene,
                       progress=lines.append, tissue="surface")  # fmt: skip
    return result, out, lines
