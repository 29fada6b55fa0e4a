"""Planning for the patient: a touch reads the patient's tissue, the technique is planned
for it, and the session then tracks as it does on the body model's own patient.

The patients are the issue's: x0.3 and x3 the body model's stiffness from the start,
unknown to the controller and the planner (``StiffnessStep`` at 0 s). The shipped
problems are planned (200-knot press, 100-knot push): their peaks and landings are what a
patient far from the model could not follow (the press on x0.3: 4.5x its nominal error).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from massage_opt.analysis.safety import safety_margin
from massage_opt.cli import main
from massage_opt.errors import InvalidInput
from massage_opt.pipeline import fit_patient, prepare, prepare_for_patient
from massage_opt.problem import load_problem
from massage_opt.safety.commands import COMMAND_TOLERANCE, command_use
from massage_opt.sim.faults import StiffnessStep
from massage_opt.sim.run import simulate
from massage_opt.timing.trajectory import hold

pytestmark = pytest.mark.xdist_group("patient")  # the shipped plans, made once per worker

CYCLES = {"press": 1, "push": 2}


def _tracking(log) -> float:
    """RMS [N] of the true tissue force against f_d over the technique phase."""
    phase = log.mask("technique")
    return float(np.sqrt(np.mean((log.true_force - log.f_d)[phase] ** 2)))


@pytest.fixture(scope="module")
def nominal(robot, scene):
    """Each shipped problem's session and its run on the body model's own patient."""
    out = {}
    for name, cycles in CYCLES.items():
        prepared = prepare(name, robot, scene, cycles=cycles)
        out[name] = (prepared, simulate(prepared.session, robot, scene, watchdog=True))
    return out


def test_the_shipped_sessions_release_within_the_limits_floor(robot, nominal):
    """The release into the retract, where the correction decays while the retract's plan
    uses the limits: before its room counted the retract, joint 2 of the shipped push went
    to 1.40 of its jerk limit (the press's joint 4: 1.22). Every command of the sessions,
    approach to retract, within the limits and the correction's 10 % floor."""
    for name, (_, log) in nominal.items():
        assert (log.phase == "retract").any()
        use = command_use(log.q_command, float(log.meta["period"]), robot.limits)
        assert max(use.velocity, use.acceleration, use.jerk) <= 1.0 + COMMAND_TOLERANCE + 1e-6, (
            name, use)  # fmt: skip


def test_the_body_models_own_patient_is_read_as_it(robot, scene, nominal):
    """On the nominal tissue the touch reads the model within the fit's own error: no
    other plan (the fitted body model is the scene itself)."""
    prepared, _ = nominal["press"]
    fit = fit_patient(prepared.session, robot, scene)
    assert fit.ratio is not None and abs(fit.ratio - 1.0) < 0.2, fit
    assert fit.factor == 1.0 and fit.body_model is scene
    assert not fit.safety_events
    # the touch ran to the technique's first samples, no further
    start = float(prepared.session.t[np.flatnonzero(prepared.session.phase == "technique")[0]])
    assert start < fit.log.t[-1] < start + 0.1


@pytest.mark.parametrize(("name", "factor"), [("press", 0.3), ("push", 0.3), ("push", 3.0)])
def test_a_plan_for_the_fitted_patient_tracks_within_twice_the_nominal(robot, scene, nominal,
                                                                       name, factor):
    """Planned for the body model, these patients track at 3.5-4.5x the nominal error, and
    the stiffer patient's push commands 13x joint 2's jerk limit (its feed-forward of the
    missing depth is not planned). Planned for the patient the touches read, the same
    controller tracks within 2x the nominal and the technique's commands within the arm's
    limits and the correction's floor (measured, skin: press x0.3 0.63 N against 0.41 N;
    push x0.3 0.9 N and x3 1.5 N against 1.0 N)."""
    patient = [StiffnessStep(0.0, factor=factor)]
    planned = prepare_for_patient(name, robot, scene, faults=patient, cycles=CYCLES[name])
    fits = planned.fits
    assert len(fits) >= 2 and fits[-1].factor == 1.0, [str(f) for f in fits]  # converged
    assert not any(f.safety_events for f in fits)
    assert 0.7 * factor < planned.factor < 1.3 * factor, planned.factor
    region = planned.prepared.session.info.region
    assert planned.body_model.region(region).tissue.stiffness == pytest.approx(
        planned.factor * scene.region(region).tissue.stiffness)  # fmt: skip
    log = simulate(planned.prepared.session, robot, scene, faults=patient, watchdog=True,
                   body_model=planned.body_model)  # fmt: skip
    judged = safety_margin(log, scene)
    assert judged.first_event is None and judged.completed, judged
    assert log.meta["controller"]["stiffness_ratio"] == 1.0  # the patient planned for
    blind = simulate(nominal[name][0].session, robot, scene,
                     faults=[StiffnessStep(0.0, factor=factor)])  # fmt: skip
    rms, reference, unplanned = _tracking(log), _tracking(nominal[name][1]), _tracking(blind)
    print(f"\n{name} x{factor}: {rms:.2f} N RMS planned for x{planned.factor:.3f} "
          f"({len(fits)} touches), {unplanned:.2f} N planned for the body model, nominal "
          f"{reference:.2f} N")  # fmt: skip
    assert rms < 2.0 * reference and rms < unplanned, (rms, reference, unplanned)
    technique = log.mask("technique")
    use = command_use(log.q_command[technique], float(log.meta["period"]), robot.limits)
    assert max(use.velocity, use.acceleration, use.jerk) <= 1.0 + COMMAND_TOLERANCE + 1e-6, use


def test_planning_for_the_patient_rejects_bad_input(robot, scene, nominal):
    with pytest.raises(InvalidInput, match="rounds"):
        prepare_for_patient("press", robot, scene, rounds=0)
    session = nominal["press"][0].session
    with pytest.raises(InvalidInput, match="technique"):  # a hold: no technique to touch for
        fit_patient(hold(session.q[0], session, 50, phase="approach"), robot, scene)
    with pytest.raises(InvalidInput, match="factor"):
        scene.with_tissue_scaled(-1.0)
    with pytest.raises(InvalidInput, match="factor"):
        scene.with_tissue_scaled(math.nan)


def test_a_scaled_body_scales_every_region(scene):
    softer = scene.with_tissue_scaled(0.5)
    assert scene.with_tissue_scaled(1.0) is scene
    for name, region in scene.regions.items():
        assert softer.region(name).tissue.stiffness == pytest.approx(0.5 * region.tissue.stiffness)
        assert softer.region(name).tissue.exponent == region.tissue.exponent
        assert softer.region(name).max_force == region.max_force  # the limits stay
    assert softer.targets == scene.targets


def test_the_command_line_plans_for_the_patient(tmp_path, capsys):
    """``simulate --tissue-scale 0.5 --fit-patient``: the touches, the plan for the fitted
    patient and its run, in ``--json`` (a 30-knot press from a problem file: quick)."""
    shipped = Path(load_problem("press").source).read_text()
    assert "knots = 200" in shipped
    problem = tmp_path / "press30.toml"
    problem.write_text(shipped.replace("knots = 200", "knots = 30"))
    argv = ["simulate", str(problem), "--tissue-scale", "0.5", "--cycles", "1", "--out",
            str(tmp_path / "run.csv"), "--json"]  # fmt: skip
    assert main(argv) == 0  # planned for the body model: the run says what it read
    assert "--fit-patient plans for the patient" in capsys.readouterr().err
    assert main([*argv, "--fit-patient"]) == 0
    captured = capsys.readouterr()
    assert "touch 1: patient fit (lumbar)" in captured.err and "note:" not in captured.err
    summary = json.loads(captured.out)
    fits = summary["patient_fits"]
    assert len(fits) >= 2 and fits[-1]["factor"] == 1.0 and fits[0]["ratio"] < 1.0, fits
    assert 0.35 < summary["planned_for_tissue"] < 0.65, summary["planned_for_tissue"]
    assert summary["completed"] and summary["first_event"] is None
    assert (tmp_path / "run.csv").is_file()


def test_fit_patient_needs_a_problem_on_the_command_line(tmp_path, capsys):
    """A saved trajectory cannot be planned again for the patient: one line, before
    anything runs."""
    saved = tmp_path / "session.csv"
    saved.write_text("t\n0\n")
    assert main(["simulate", str(saved), "--fit-patient", "--out", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fit-patient" in err[0] and "technique or problem" in err[0]
    assert not (tmp_path / "r.csv").exists()
