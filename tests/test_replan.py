"""Replanning on a built OCP (planner.replan.Replanner): a warm replan is the plan a fresh
OCP gives for the same request, whatever was planned before it, in fewer iterations than a
cold solve of that request (the solvers' warm flavour); bad requests are errors."""

from __future__ import annotations

import numpy as np
import pytest

from massage_opt.errors import InvalidInput, ProblemError, UnknownName
from massage_opt.planner import plan
from massage_opt.planner.replan import Replanner
from massage_opt.problem import load_problem

KNOTS = 40


@pytest.fixture(scope="module")
def press(robot, scene):
    return Replanner(load_problem("press").with_solver(knots=KNOTS), robot, scene)


@pytest.fixture(scope="module")
def push(robot, scene):
    return Replanner(load_problem("push").with_solver(knots=KNOTS), robot, scene)


def _same(a, b, tol=1e-4):
    """Two plans of one request: the same joint path and period (the warm and the fresh
    solve meet at the same optimum) and both within the limits at every checked sample."""
    assert a.solution.template_met and b.solution.template_met
    assert a.solution.period == pytest.approx(b.solution.period)
    assert np.max(np.abs(a.solution.q - b.solution.q)) < tol
    for p in (a, b):
        assert p.solution.max_violation <= 1e-6, p.solution.violations


@pytest.mark.parametrize("change", [{"peak_force": 35.0}, {"peak_force": 55.0},
                                    {"target": "dachangshu"}])  # fmt: skip
def test_press_replan_is_the_fresh_plan(press, robot, scene, change):
    press.plan()  # whatever came before: the problem as loaded
    warm = press.plan(**change)
    assert warm.meta["replan"]["warm"]
    assert press.fallbacks == 0
    fresh = plan(press.problem, robot, scene, knots=KNOTS)
    _same(warm, fresh)
    if "peak_force" in change:
        peak = float(np.max(warm.force(np.linspace(0.0, warm.period, 2001))))
        assert peak == pytest.approx(change["peak_force"], rel=1e-3)


def test_push_replan_follows_the_period_and_stroke(push, robot, scene):
    push.plan()
    slow = push.plan(period=3.4, amplitude=0.08)
    assert slow.period == pytest.approx(3.4)
    assert slow.info.used.amplitude == pytest.approx(0.08)
    _same(slow, plan(push.problem, robot, scene, knots=KNOTS))
    # and back: the first request again, warm from the changed one
    again = push.plan(period=1.0 / 0.36, amplitude=0.10)
    _same(again, plan(push.problem, robot, scene, knots=KNOTS))


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_a_warm_replan_takes_fewer_iterations_than_a_cold_solve(robot, scene, solver):
    """The Replanner's solver is tuned for starts from the last solution (the barrier and
    the bounds' push, ocp.solvers): a changed request converges to the cold solve's optimum
    (cost within 1 %: fatrop stops at a looser tolerance) in fewer iterations."""
    replanner = Replanner(load_problem("push").with_solver(knots=KNOTS), robot, scene,
                          solver=solver)  # fmt: skip
    replanner.plan()
    warm = replanner.plan(period=3.2)
    fresh = plan(replanner.problem, robot, scene, solver, knots=KNOTS)
    assert replanner.fallbacks == 0 and warm.solution.template_met
    assert warm.solution.max_violation <= 1e-6, warm.solution.violations
    assert warm.solution.cost == pytest.approx(fresh.solution.cost, rel=1e-2)
    assert warm.solution.iterations < fresh.solution.iterations


def test_bad_requests_are_errors(press):
    before = press.problem
    with pytest.raises(UnknownName, match="target"):
        press.plan(target="no_such_point")
    with pytest.raises(ProblemError):
        press.plan(period=-1.0)
    with pytest.raises(InvalidInput, match="press"):
        press.ocp.retarget(load_problem("push"))
    assert press.problem is before  # a rejected request changes nothing
