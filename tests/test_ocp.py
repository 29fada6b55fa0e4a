"""Technique OCPs: every constraint re-checked here with Pinocchio between the knots
(limits, tool orientation, clearance), periodicity, the template fitted within its
tolerance, fatrop and warm starts, and the infeasible expert beat raising with the
achievable values found by optimization.

Small N (30-40 knots) keeps the file fast; the shipped problems use 60-100 (benchmarks).
"""

from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from massage_opt.errors import InfeasibleTechnique, SolverFailure, UnknownName
from massage_opt.model.footprint import region_shares
from massage_opt.model.kinematics import frame_pose
from massage_opt.model.spheres import SphereCover
from massage_opt.ocp import build_ocp, check_solution, solve_ocp
from massage_opt.ocp.constraints import LinkClearance
from massage_opt.ocp.solve import predicted
from massage_opt.ocp.template import Template
from massage_opt.pipeline import prepare
from massage_opt.planner import load_plan, plan
from massage_opt.problem import load_problem
from massage_opt.techniques import fitted_profile

REFINE = 10  # samples per knot interval in the independent checks


def _fine(p):
    """Exact samples of the piecewise-cubic joint path (constant jerk per interval),
    re-implemented here so the check does not share code with the library."""
    h = p.period / len(p.jerk)
    out = {"t": [], "q": [], "dq": [], "ddq": []}
    for k in range(len(p.jerk)):
        for i in range(REFINE):
            tau = i * h / REFINE
            j = p.jerk[k]
            out["t"].append(p.t[k] + tau)
            out["q"].append(p.q[k] + p.dq[k] * tau + p.ddq[k] * tau**2 / 2 + j * tau**3 / 6)
            out["dq"].append(p.dq[k] + p.ddq[k] * tau + j * tau**2 / 2)
            out["ddq"].append(p.ddq[k] + j * tau)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("technique", ["press", "push", "vibrate"])
def test_constraints_hold_between_knots(plans, robot, scene, technique):
    p = plans[technique]
    assert p.success and p.status == "Solve_Succeeded"
    lim = robot.limits
    fine = _fine(p)
    assert len(fine["t"]) == REFINE * (len(p.t) - 1)
    tol = 1e-6
    assert np.all(fine["q"] >= lim.lower - tol) and np.all(fine["q"] <= lim.upper + tol)
    assert np.max(np.abs(fine["dq"]) / lim.velocity) <= 1 + 1e-6
    assert np.max(np.abs(fine["ddq"]) / lim.acceleration) <= 1 + 1e-6
    assert np.max(np.abs(p.jerk) / lim.jerk) <= 1 + 1e-6
    problem = load_problem(technique)
    cone = math.radians(problem.constraints.cone)
    tpl_max = 0.0

    template = Template(problem, scene, p.force.profile, p.period, p.amplitude, len(p.t) - 1)
    ref = template.sample(fine["t"])
    for k, q in enumerate(fine["q"]):
        pose = scene.robot_base * frame_pose(robot, q, problem.tool)
        x, y, z = pose.translation
        n = scene.surface_normal(x, y)
        angle = math.acos(np.clip(-pose.rotation[:, 2] @ n, -1, 1))
        assert angle <= cone + 1e-6, (k, math.degrees(angle))
        # the tool's lowest point: a flat face meets the skin the sag before its frame
        height = z - scene.surface_height(x, y) - ref.sag[k]
        if ref.contact[k]:
            assert height >= -ref.depth_limit[k] - 1e-6  # ISO force limit via tissue
        else:
            assert height >= -1e-6, (k, height)  # no penetration outside contact
        flange = (scene.robot_base * frame_pose(robot, q, robot.flange_frame)).translation
        assert flange[2] - scene.surface_height(flange[0], flange[1]) >= 0.03 - 1e-6
        tpl_max = max(tpl_max, float(np.linalg.norm(pose.translation - ref.position[k])))
    # the template is fitted within the problem's stated tolerance, between knots too
    assert tpl_max <= problem.constraints.position_tolerance
    # the same figure as the plan's own check, up to where each samples the largest
    # deviation between knots
    assert tpl_max == pytest.approx(p.template_error["position"], abs=3e-5)
    assert p.max_violation <= 1e-5  # IPOPT relaxes bounds by 1e-8 x |limit|


@pytest.mark.parametrize("technique", ["press", "push", "vibrate"])
def test_cycle_is_periodic_and_follows_its_technique(plans, scene, technique):
    p = plans[technique]
    np.testing.assert_allclose(p.q[-1], p.q[0], atol=1e-7)
    np.testing.assert_allclose(p.dq[-1], p.dq[0], atol=1e-6)
    np.testing.assert_allclose(p.ddq[-1], p.ddq[0], atol=1e-5)
    assert p.t[0] == 0 and p.t[-1] == pytest.approx(p.period)
    target = scene.targets[p.info.target]
    if technique == "push":
        # x = x0 - A cos(wt) along the body: 20 cm of travel, centred on the target, from
        # the near end, where the palm lifts off and lands
        travel = np.ptp(p.tool_position[:, 0])
        assert travel == pytest.approx(0.20, abs=0.006)
        assert np.mean(p.tool_position[:, 0]) == pytest.approx(target.position[0], abs=0.003)
        assert p.tool_position[0, 0] == pytest.approx(target.position[0] - 0.10, abs=0.003)
        assert p.f_d[0] == 0.0 and np.argmax(p.tool_position[:, 0]) == pytest.approx(
            len(p.t) // 2, abs=1)
        assert p.frequency == pytest.approx(0.36)
    if technique == "press":
        # on the normal through the target, indentation for f_d from the nominal tissue
        offset = p.tool_position - target.position
        lateral = offset - np.outer(offset @ target.normal, target.normal)
        assert np.max(np.linalg.norm(lateral, axis=1)) < 0.002
        # the palm's lowest point, the sag under its face below the frame, indents the body
        depth = -(offset @ target.normal) + p.template.sag
        tissue = scene.regions[p.info.region].tissue
        assert np.max(depth) == pytest.approx(tissue.depth_for_force(p.f_d.max()), abs=0.003)
        # the spike as the plan's knots resolve it: at most the profile's peak
        assert p.f_d_at(np.linspace(0.0, p.period, 20001)).max() <= fitted_profile(
            "press").peak * 1.01
        assert p.frequency == pytest.approx(0.14)
    if technique == "vibrate":
        assert p.contact.all()  # held on the point for the whole cycle
        hold = p.f_d > 0
        assert np.all(p.contact[hold])  # force only where the tool may indent
        assert np.mean(p.f_d[hold]) == pytest.approx(20.07, abs=1.5)  # Table I mean
        depth = -((p.tool_position - target.position) @ target.normal)
        tissue = scene.regions[p.info.region].tissue
        assert np.max(depth) == pytest.approx(tissue.depth_for_force(20.07), abs=0.002)


def test_check_detects_violations(robot, scene):
    """The independent check is not a rubber stamp: a perturbed solution fails it."""
    # the paper's smooth eq. 5 press: 30 knots follow it within the template tolerance
    problem = load_problem("press")
    problem = dataclasses.replace(problem, force=dataclasses.replace(
        problem.force, profile="paper-eq5", peak=42.59))  # fmt: skip
    ocp = build_ocp(problem, robot, scene, knots=30)
    sol = solve_ocp(ocp)
    assert sol.max_violation <= 1e-5  # IPOPT relaxes bounds by 1e-8 x |limit|
    sol.q = sol.q.copy()
    sol.q[:, 1] += 0.05  # shoulder 0.05 rad off: the palm leaves its template
    check_solution(ocp, sol)
    assert sol.violations["template_position"] > 0.01
    sol.dq = sol.dq * 0 + 4.0
    check_solution(ocp, sol)
    assert sol.violations["joint_velocity"] >= 4.0 - 3.14 - 1e-9


def test_fatrop_and_warm_start(robot, scene):
    problem = load_problem("push")
    ocp = build_ocp(problem, robot, scene, knots=30)
    ref = solve_ocp(ocp)
    warm = solve_ocp(ocp, warm_start=ref)
    assert warm.success and warm.iterations <= ref.iterations
    fat = solve_ocp(ocp, solver="fatrop")
    assert fat.solver == "fatrop" and fat.success, fat.status
    assert fat.max_violation <= 1e-5  # IPOPT relaxes bounds by 1e-8 x |limit|
    np.testing.assert_allclose(fat.q, ref.q, atol=2e-3)
    with pytest.raises(UnknownName, match="solver"):
        solve_ocp(ocp, solver="snopt")
    # a cold solve after the warm ones starts from the IK guess with zero multipliers, as
    # the first did (Opti keeps the last solve's multipliers unless told otherwise)
    again = solve_ocp(ocp, solver="ipopt")
    assert again.iterations == ref.iterations and again.status == ref.status
    np.testing.assert_allclose(again.q, ref.q, atol=1e-9)


def test_a_retargeted_warm_start_meets_the_dynamics(robot, scene):
    """The warm start moved onto a new force level's template (ocp.solve.predicted) is a
    state the OCP's integrator produces: piecewise-constant jerk, q, dq and ddq continuous
    and periodic at every knot (the shifts' periodic cubic spline), on the new template."""
    problem = load_problem("press")
    ocp = build_ocp(problem, robot, scene, knots=40)
    sol = solve_ocp(ocp, check=False)
    before = ocp.template_at_knots().position
    ocp.retarget(dataclasses.replace(problem, force=dataclasses.replace(problem.force,
                                                                        peak=30.0)))
    start = predicted(ocp, sol, before)
    h = ocp.period / ocp.knots
    q, dq, ddq, u = start.q, start.dq, start.ddq, start.jerk
    np.testing.assert_allclose(q[1:], q[:-1] + h * dq[:-1] + h**2 / 2 * ddq[:-1]
                               + h**3 / 6 * u, atol=1e-10)  # fmt: skip
    np.testing.assert_allclose(dq[1:], dq[:-1] + h * ddq[:-1] + h**2 / 2 * u, atol=1e-9)
    np.testing.assert_allclose(ddq[1:], ddq[:-1] + h * u, atol=1e-8)
    moved = np.abs(start.q - sol.q).max()
    assert moved > 1e-4  # a 12 N lower peak moves the path
    after = ocp.template_at_knots().position
    base = ocp.scene.robot_base
    tool = [base.act(frame_pose(robot, qk, problem.tool).translation) for qk in q[:-1]]
    off = np.linalg.norm(np.array(tool) - after, axis=1).max()
    assert off < 0.1 * np.linalg.norm(after - before, axis=1).max()  # on the new template

def test_a_solve_that_stops_with_an_error_is_an_unsuccessful_solution(robot, scene,
                                                                      monkeypatch):  # fmt: skip
    """A solve that CasADi stops with an error (a failed step computation, say: raised here)
    gives an unsuccessful solution whose status says why, or SolverFailure when asked to
    raise, not a crash while reading it; the OCP solves again afterwards."""
    ocp = build_ocp(load_problem("push"), robot, scene, knots=30)
    ref = solve_ocp(ocp)  # Opti builds the solver; later solves go to it directly

    def fails(self, arg):
        raise RuntimeError("Error in Opti::solve_actual\nthe step computation failed")

    with monkeypatch.context() as patch:
        patch.setattr(ca.OptiAdvanced, "solve_actual", fails)
        bad = solve_ocp(ocp, warm_start=ref, check=False)
        assert not bad.success and bad.lam_g is None
        assert bad.status == "error: the step computation failed"
        with pytest.raises(SolverFailure, match="step computation"):
            solve_ocp(ocp, warm_start=ref, check=False, raise_on_failure=True)
    again = solve_ocp(ocp, warm_start=ref)
    assert again.success and again.template_met
    np.testing.assert_allclose(again.q, ref.q, atol=1e-6)


@pytest.fixture(scope="module")
def beat_nearest(robot, scene):
    problem = load_problem("beat").with_solver(knots=20)
    return plan(problem, robot, scene, accept_nearest=True)


def test_expert_beat_is_infeasible_with_achievable_values(robot, scene, beat_nearest):
    problem = load_problem("beat").with_solver(knots=20)
    with pytest.raises(InfeasibleTechnique) as info:
        plan(problem, robot, scene)
    err = info.value
    assert err.requested == {"frequency": pytest.approx(2.79), "amplitude": pytest.approx(0.165)}
    f_max = err.achievable["max_frequency_at_amplitude"]
    a_max = err.achievable["max_amplitude_at_frequency"]
    # tool acceleration of a raised-cosine stroke A/2 (2 pi f)^2: ~25 m/s^2 requested
    assert 0.165 / 2 * (2 * math.pi * 2.79) ** 2 == pytest.approx(25.4, abs=0.1)
    assert 0.3 < f_max < 2.79
    assert 0.0 < a_max < 0.165
    assert "max_frequency_at_amplitude" in str(err)
    # the figures say where they come from: the knot count and the solver status
    assert err.knots == 20
    assert err.status == {"frequency": "Solve_Succeeded", "amplitude": "Solve_Succeeded"}
    assert "N=20" in str(err) and "--accept-nearest" in str(err)

    # accept_nearest plans one of the two, records it, and the result is feasible
    nearest = beat_nearest
    meta = nearest.meta
    assert nearest.info.accepted_nearest is True
    assert meta["achievable"] == pytest.approx(err.achievable)
    used = dataclasses.asdict(nearest.info.used)
    # the nearest cycle: just inside the boundary, on whole 8 ms servo periods
    assert used["frequency"] == pytest.approx(f_max, rel=0.02) or used[
        "amplitude"
    ] == pytest.approx(a_max, rel=0.01)
    assert used["frequency"] <= f_max and used["amplitude"] <= 0.165 + 1e-12
    periods = (1.0 / used["frequency"]) / 0.008
    assert periods == pytest.approx(round(periods), abs=1e-6)
    assert nearest.max_violation <= 1e-5  # IPOPT relaxes bounds by 1e-8 x |limit|
    assert nearest.template_error["position"] <= problem.constraints.position_tolerance
    # the paper's movement 1: lift, 3 cm shift (scaled) and a tilt about the body axis
    lift = np.ptp(nearest.tool_position[:, 2])
    assert lift == pytest.approx(used["amplitude"], abs=0.012)
    top = int(np.argmax(nearest.tool_position[:, 2]))
    scale = used["amplitude"] / 0.165
    shift = nearest.tool_position[top, 0] - nearest.tool_position[0, 0]
    assert shift == pytest.approx(0.03 * scale, abs=0.012)
    z0, z1 = nearest.tool_rotation[0][:, 2], nearest.tool_rotation[top][:, 2]
    tilt = math.degrees(math.acos(np.clip(z0 @ z1, -1, 1)))
    assert tilt == pytest.approx(25.0 * scale, abs=6.0)


def test_plan_round_trips_through_json(plans, tmp_path):
    p = plans["press"]
    path = p.to_json(tmp_path / "press.json")
    back = load_plan(path)
    np.testing.assert_array_equal(back.q, p.q)
    np.testing.assert_array_equal(back.contact, p.contact)
    assert back.meta == p.meta and back.joint_names == p.joint_names
    assert back.force is not None
    np.testing.assert_allclose(back.force(p.t), p.force(p.t))


def test_cli_plan_writes_atomically_and_fails_cleanly(tmp_path, capsys):
    from massage_opt.cli import main

    out = tmp_path / "press.json"
    # --json: the result alone on stdout, the messages on stderr; --view: the plan in 3D
    argv = ["plan", "press", "--knots", "30", "--out", str(out), "--json", "--view",
            "--plot", str(tmp_path / "joints.png")]  # fmt: skip
    assert main(argv) == 0
    assert load_plan(out).technique == "press"
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["status"] == "Solve_Succeeded" and summary["out"] == str(out)
    assert summary["units"]["period"] == "s"
    assert summary["view"] == str(tmp_path / "press_view.html")
    assert "3D view of the plan" in captured.err and (tmp_path / "joints.png").stat().st_size
    view = (tmp_path / "press_view.html").read_text()
    assert "MeshCat.Viewer" in view and "Plan: press" in view
    bad = tmp_path / "bad.toml"
    bad.write_text((load_problem("press").source and open(load_problem("press").source).read())
                   .replace("knots = 200", "knots = 2"))  # fmt: skip
    target = tmp_path / "never.json"
    assert main(["plan", "press", "--problem", str(bad), "--out", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "solver.knots" in err[0] and "[10, 2000]" in err[0]
    assert not target.exists() and list(tmp_path.glob(".never*")) == []


@pytest.mark.parametrize("technique", ["press", "push", "vibrate"])
def test_sessions_of_the_default_plans_pass_the_safety_check(plans, robot, scene, technique):
    from massage_opt.errors import SpeedLimitExceeded
    from massage_opt.safety import SafetyLimits, check_plan
    from massage_opt.timing import retime, session

    p = plans[technique]
    safety = SafetyLimits.from_scene(scene)
    assert check_plan(p, safety, scene, robot).ok  # the cycle itself (pipeline.prepare did)
    cycle = retime(p, robot.limits, method="ruckig")
    # the old single time-optimal approach reaches the skin at 0.4-0.7 m/s
    with pytest.raises(SpeedLimitExceeded):
        check_plan(session(robot.q_home, cycle, 2, robot.limits), safety, scene, robot)
    full = session(robot.q_home, cycle, 2, robot.limits, robot=robot, scene=scene)
    report = check_plan(full, safety, scene, robot)
    assert report.peak_speed_near_body <= safety.max_tool_speed
    assert full.check(robot.limits, tol=1e-6).ok


def test_plan_rejects_a_force_above_the_patient_limit(robot, scene):
    from massage_opt.errors import ForceLimitExceeded, InvalidInput
    from massage_opt.safety import SafetyLimits

    patient = SafetyLimits.from_scene(scene).tightened(40.0, region="lumbar")
    limit = patient.plan_force("lumbar", "palm")  # 40 N less the margins: 24 N
    assert limit == pytest.approx(24.0)
    with pytest.raises(ForceLimitExceeded) as info:
        prepare("press", robot, scene, knots=30, safety_limits=patient)
    err = info.value
    assert err.region == "lumbar" and err.limit == pytest.approx(limit)
    assert err.requested > limit  # the press asks ~42 N at its peak
    assert (
        "lumbar" in str(err) and f"{limit:.4g}" in str(err) and f"{err.requested:.4g}" in str(err)
    )
    # a limit the press stays below passes, and the check is recorded with the session
    looser = SafetyLimits.from_scene(scene).tightened(100.0, region="lumbar")
    ok = prepare("press", robot, scene, knots=30, safety_limits=looser).safety
    assert ok.ok and 0.0 < ok.force_margin and ok.peak_force["lumbar"] < 60.0
    # the margin is to the patient's plan limit (100 N less the margins), not the ISO one
    assert ok.force_margin == pytest.approx(
        looser.plan_force("lumbar", "palm") - ok.peak_force["lumbar"]
    )
    with pytest.raises(InvalidInput, match="safety_limits"):
        prepare("press", robot, scene, knots=30, safety_limits={"lumbar": 40.0})


def test_beat_session_starts_at_the_top_of_the_stroke(robot, scene, beat_nearest):
    """The beat's cycle starts at the strike's bottom with nearly full joint acceleration:
    no approach reaches that state below 0.25 m/s (~0.36 m/s just before it), so the
    session starts the periodic cycle where the fist is highest and passes the check."""
    from massage_opt.safety import SafetyLimits, check_plan
    from massage_opt.timing import retime, session

    cycle = retime(beat_nearest, robot.limits, method="ruckig")
    assert cycle.meta["timing"]["exact"]
    full = session(robot.q_home, cycle, 3, robot.limits, robot=robot, scene=scene)
    near = full.meta["session"]["near_body"]
    assert near["ok"] and 0 < near["cycle_start_sample"] < cycle.n_samples - 1
    start = near["cycle_start_sample"]
    a = int(np.flatnonzero(full.phase == "technique")[0])
    np.testing.assert_array_equal(full.q[a], cycle.q[start])
    assert np.sum(full.phase == "technique") == 3 * (cycle.n_samples - 1)
    assert sorted(full.f_d[full.phase == "technique"]) == pytest.approx(
        sorted(np.r_[cycle.f_d[1:], cycle.f_d[1:], cycle.f_d[1:]]), abs=1e-12
    )
    report = check_plan(full, SafetyLimits.from_scene(scene), scene, robot)
    assert report.speed_margin >= 0.0
    assert full.check(robot.limits, tol=1e-6).ok


def test_a_held_point_has_no_time_optimal_bound(prepared):
    """Vibrate holds one configuration: its path has no length, TOPPRA has nothing to
    parameterize, and the plan says so (None) instead of a number."""
    p = prepared["vibrate"]
    assert np.ptp(p.plan.q, axis=0).max() < 1e-6
    assert p.time_optimal_period is None


@pytest.mark.parametrize("technique", ["press", "push"])
def test_plan_reports_the_time_optimal_bound(prepared, robot, technique):
    """TOPPRA's rest-to-rest optimum of the cycle's path is below the planned period (the
    expert's timing), and a retiming of that path can never be faster than it."""
    from massage_opt.timing import retime

    p = prepared[technique].plan
    bound = prepared[technique].time_optimal_period
    assert bound is not None and 0 < bound < p.period
    fastest = retime(p, robot.limits, method="toppra")  # holds collapse: geometry only
    assert fastest.duration >= bound - 1e-9
    assert np.allclose(fastest.q[[0, -1]], p.q[[0, -1]], atol=1e-9)  # endpoints exact


def test_beat_feasibility_agrees_across_knot_counts(robot, scene):
    """The feasibility figures are optima of OCPs (minimum period, maximum stroke), each the
    best of several cold starts, not a bisection of solver outcomes: they agree within 1 %
    whatever the discretization, and every start's solution is a checked motion."""
    from massage_opt.planner import find_achievable
    from massage_opt.planner.feasibility import START_YAWS, search_progress

    results = {}
    for knots in (20, 60):
        lines: list[str] = []  # the search says where it is, start by start (CLI progress)
        with search_progress(lines.append):
            achievable, found = find_achievable(load_problem("beat"), robot, scene, knots=knots)
        n = len(START_YAWS)
        assert [line.split(":")[1].strip() for line in lines[: 2 * n]] == (
            [f"min-period OCP, start {i}/{n}" for i in range(1, n + 1)]
            + [f"max-amplitude OCP, start {i}/{n}" for i in range(1, n + 1)]
        )
        assert achievable.knots == knots
        assert achievable.converged["frequency"] >= 2  # more than one start found it
        fastest, biggest = found["frequency"], found["amplitude"]
        assert fastest.template_met and fastest.max_violation <= 1e-5
        assert biggest.template_met and biggest.max_violation <= 1e-5
        assert fastest.amplitude == pytest.approx(0.165)
        assert biggest.period == pytest.approx(1 / 2.79)
        results[knots] = (
            achievable.max_frequency_at_amplitude,
            achievable.max_amplitude_at_frequency,
        )
    f = np.array([r[0] for r in results.values()])
    a = np.array([r[1] for r in results.values()])
    assert np.ptp(f) / np.min(f) < 0.01, results
    assert np.ptp(a) / np.min(a) < 0.01, results
    assert 1.0 < np.min(f) and np.max(f) < 2.79 and 0.01 < np.min(a) and np.max(a) < 0.165


def test_a_feasible_request_stops_the_search_before_the_stroke(robot, scene, monkeypatch):
    """Asked whether 1 Hz is feasible, the search solves the minimum-period OCP and stops:
    the maximum-stroke OCP is for an infeasible request only (two starts: its figures are
    the test above's)."""
    from massage_opt.planner import feasibility

    monkeypatch.setattr(feasibility, "START_YAWS", (0.0, 180.0))
    achievable, found = feasibility.find_achievable(load_problem("beat"), robot, scene,
                                                    knots=20, feasible_at=1.0)  # fmt: skip
    assert achievable.max_frequency_at_amplitude > 1.0 and found["amplitude"] is None
    assert achievable.status["amplitude"] == "not needed" and achievable.solves == 2
    assert math.isnan(achievable.max_amplitude_at_frequency)


@pytest.mark.parametrize("frequency", [1.0, 1.4])  # the slowest and the fastest it plans
def test_beat_retimes_exactly_at_every_feasible_rate(robot, scene, frequency):
    """A plan the planner accepts keeps its timing through Ruckig retiming: the cycle lasts
    the plan's period to one 8 ms servo period, it follows the plan (no lag), and a plan
    the limits do not allow raises instead of coming back stretched."""
    from dataclasses import replace

    from massage_opt.errors import InexactTiming
    from massage_opt.timing import retime

    base = load_problem("beat").with_solver(knots=30)
    problem = replace(base, timing=replace(base.timing, frequency=frequency))
    p = plan(problem, robot, scene)
    assert p.period == pytest.approx(1.0 / frequency)
    cycle = retime(p, robot.limits, method="ruckig")
    timing = cycle.meta["timing"]
    assert timing["exact"] and timing["max_lag"] <= 1e-6
    assert abs(cycle.duration - p.period) <= 0.008 + 1e-9
    assert cycle.duration >= p.period - 1e-9  # never faster than planned
    assert cycle.check(robot.limits, tol=1e-6).ok
    # the same joint path squeezed into 60 % of the time breaks the limits: an error,
    # unless the stretched result is asked for by name
    with pytest.raises(InexactTiming, match="allow_stretch"):
        retime(p, robot.limits, method="ruckig", duration=0.6 * p.period)
    stretched = retime(p, robot.limits, method="ruckig", duration=0.6 * p.period,
                       allow_stretch=True)  # fmt: skip
    assert not stretched.meta["timing"]["exact"] and stretched.check(robot.limits).ok


def test_links_keep_off_the_table_and_the_body(robot, scene, prepared):
    """The fit bounds the spheres near the table or the skin; the session is checked with
    the exact geometry at every sample; the constraint measures a link in the table."""
    press = prepared["press"]
    assert press.distances is not None and press.distances.ok
    for kind in ("arm_table", "arm_body"):
        assert np.all(getattr(press.distances, kind) >= 0.03), kind
    ocp = build_ocp(load_problem("beat"), robot, scene, knots=20)
    (clear,) = [c for c in ocp.constraints if isinstance(c, LinkClearance)]
    assert len(clear.body) and not any(clear.cover.spheres[i].hand for i in clear.body)
    # an arm standing on the table top, 2 cm above it: its base is inside the 3 cm margin
    low = SphereCover(robot, pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.72])))
    on_table = LinkClearance(scene, low, np.arange(len(low.radii)), np.array([], int), 0.03)
    at_home = SimpleNamespace(q=np.array([robot.q_home]))
    assert on_table.violation(at_home) > 0.02
    assert clear.violation(at_home) == 0.0


def test_a_fatrop_beat_retimes_with_toppra(robot, scene):
    """Found while profiling: the fatrop beat at 1 Hz (its 60 knots) gave TOPPRA samples
    whose velocities left their accelerations' trapezoid by more than the jerk limit allows
    (``acceleration consistency``), which the tightening did not look at: retime raised
    LimitViolation. The tightening now counts that gap as jerk between samples."""
    from massage_opt.timing import retime

    base = load_problem("beat").with_solver(solver="fatrop", knots=60)
    p = plan(dataclasses.replace(base, timing=dataclasses.replace(base.timing, frequency=1.0)),
             robot, scene)  # fmt: skip
    assert p.solver == "fatrop" and p.success
    traj = retime(p, robot.limits, method="toppra")
    assert traj.check(robot.limits).ok
    assert traj.duration >= 1.0  # TOPPRA's own timing: no faster than the plan allows


def test_the_push_plans_the_law_of_the_tissues_under_the_palm(scene):
    """The push's nominal indentation uses the regions' laws over the palm's footprint:
    each share's law together gives the force, and the depth for a constant force runs
    smoothly across the lumbar/hip boundary instead of stepping where the centre
    crosses."""
    template = Template(load_problem("push"), scene, fitted_profile("push"))
    xs = np.linspace(0.45, 0.62, 341)
    ys = np.full_like(xs, 0.05)
    force = np.full_like(xs, 30.0)
    depth = template._depths(xs, ys, force)
    lumbar, hip = (scene.region(n).tissue for n in ("lumbar", "hip"))
    assert depth[0] == pytest.approx(lumbar.capped_depth(30.0), rel=1e-9)
    assert depth[-1] == pytest.approx(hip.capped_depth(30.0), rel=1e-9)
    step = lumbar.capped_depth(30.0) - hip.capped_depth(30.0)
    assert np.all(np.diff(depth) >= -1e-12)  # deeper into the softer hip, monotonically
    assert np.max(np.diff(depth)) < 0.1 * abs(step)  # no step at the boundary
    shares = region_shares(scene, "palm", xs, ys, "lumbar")
    together = sum(w * scene.region(n).tissue.force(depth) for n, w in shares.items())
    np.testing.assert_allclose(together, 30.0, rtol=1e-9)
