"""Bad input at the public entry points: a specific MassageOptError, never a bare built-in
error, and nothing half-written on disk.

Property-based (hypothesis): each entry point is driven with generated bad values (NaN,
inf, wrong shapes, unknown names, zero/negative durations and periods, limits of the
wrong sign, malformed files). Every entry point must exist: a missing one fails.
"""

from __future__ import annotations

import importlib
import math
import os
import string
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from massage_opt.errors import MassageOptError

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NOT_POSITIVE = st.one_of(st.floats(max_value=0.0, allow_nan=False), NONFINITE)
NAMES = st.text(alphabet=string.ascii_letters + string.digits + "_ -./", min_size=0, max_size=12)


def api(module: str, name: str) -> Any:
    """``massage_opt.<module>.<name>`` (an AttributeError/ImportError fails the test)."""
    return getattr(importlib.import_module(f"massage_opt.{module}"), name)


def rejects(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> MassageOptError:
    """Call ``fn``; it must raise a MassageOptError (a bare built-in error fails)."""
    try:
        fn(*args, **kwargs)
    except MassageOptError as exc:
        assert str(exc), "the error says nothing"
        return exc
    except Exception as exc:  # the point of the test: nothing else may escape
        pytest.fail(f"{fn.__name__}: {type(exc).__name__} is not a MassageOptError: {exc}")
    pytest.fail(f"{fn.__name__} accepted bad input {args!r} {kwargs!r}")


@st.composite
def bad_vector(draw, n: int) -> np.ndarray:
    """A vector meant to have ``n`` finite entries: wrong length, or a non-finite entry."""
    if draw(st.booleans()):
        m = draw(st.integers(0, 9).filter(lambda m: m != n))
        return np.zeros(m)
    v = np.zeros(n)
    v[draw(st.integers(0, n - 1))] = draw(NONFINITE)
    return v


@pytest.fixture(scope="module")
def joint_limits():
    from massage_opt.model.limits import JointLimits

    return JointLimits(np.full(6, -3.0), np.full(6, 3.0), 3.14, 10.0, 100.0)


def listing(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


# ---------------------------------------------------------------- robot, kinematics


@given(name=NAMES)
@SETTINGS
def test_load_robot_unknown_arm(name):
    load_robot = api("model.robot", "load_robot")
    assume(name not in ("panda", "ur5", "zu7"))
    rejects(load_robot, name)


@given(value=st.one_of(NOT_POSITIVE, st.just([1.0, 2.0])))
@SETTINGS
def test_load_robot_bad_limits(value):
    load_robot = api("model.robot", "load_robot")
    rejects(load_robot, "zu7", velocity=value)


@given(data=st.data())
@SETTINGS
def test_frame_pose_bad_configuration_or_frame(robot, data):
    frame_pose = api("model.kinematics", "frame_pose")
    frame_jacobian = api("model.kinematics", "frame_jacobian")
    rejects(frame_pose, robot, data.draw(bad_vector(robot.nq)), "palm")
    rejects(frame_jacobian, robot, data.draw(bad_vector(robot.nq)), "palm")
    frame = data.draw(NAMES)
    assume(not robot.model.existFrame(frame))
    rejects(frame_pose, robot, robot.q_home, frame)


@given(data=st.data())
@SETTINGS
def test_solve_ik_bad_frame_or_seed(robot, data):
    import pinocchio as pin

    solve_ik = api("model.kinematics", "solve_ik")
    frame_pose = api("model.kinematics", "frame_pose")
    target = frame_pose(robot, robot.q_home, "palm")
    frame = data.draw(NAMES)
    assume(not robot.model.existFrame(frame))
    rejects(solve_ik, robot, target, frame)
    rejects(solve_ik, robot, target, "palm", q0=data.draw(bad_vector(robot.nq)))
    bad = pin.SE3(target.rotation, np.array([data.draw(NONFINITE), 0.0, 0.0]))
    rejects(solve_ik, robot, bad, "palm")


# ------------------------------------------------------------------ limits, body


@given(sign=st.sampled_from(["velocity", "acceleration", "jerk"]), value=NOT_POSITIVE)
@SETTINGS
def test_joint_limits_of_the_wrong_sign(sign, value):
    from massage_opt.model.limits import JointLimits

    kwargs = dict(lower=[-1.0, -1.0], upper=[1.0, 1.0], velocity=1.0, acceleration=1.0, jerk=1.0)
    kwargs[sign] = [1.0, value]
    rejects(JointLimits, **kwargs)
    rejects(
        JointLimits, lower=[1.0, 0.0], upper=[-1.0, 1.0], velocity=1.0, acceleration=1.0, jerk=1.0
    )


@given(value=NOT_POSITIVE, name=NAMES, force=st.one_of(NONFINITE, st.floats(max_value=-1e-6)))
@SETTINGS
def test_body_bad_tissue_region_target(value, name, force):
    body = importlib.import_module("massage_opt.model.body")
    rejects(body.Tissue, value)
    scene = body.default_scene()
    assume(name not in scene.regions and name not in scene.targets)
    rejects(scene.region, name)
    rejects(scene.target, name)
    rejects(scene.region_at, 5.0, 5.0)  # off the body
    rejects(scene.regions["lumbar"].tissue.depth_for_force, force)


# ------------------------------------------------------------ techniques, analysis


@given(name=NAMES)
@SETTINGS
def test_unknown_technique(name):
    fitted_profile = api("techniques", "fitted_profile")
    force_profile = api("techniques", "force_profile")
    assume(name not in ("beat", "press", "push", "vibrate"))
    rejects(fitted_profile, name)
    rejects(force_profile, name)


@given(data=st.data())
@SETTINGS
def test_force_profile_bad_parameter(data):
    fitted_profile = api("techniques", "fitted_profile")
    force_profile = api("techniques", "force_profile")
    technique = data.draw(st.sampled_from(["beat", "press", "push", "vibrate"]))
    params = sorted(fitted_profile(technique).params)
    key = data.draw(st.sampled_from(params))
    rejects(force_profile, technique, **{key: data.draw(NONFINITE)})


@given(data=st.data())
@SETTINGS
def test_features_bad_record(data):
    features = api("analysis.features", "features")
    good = 20.0 + 5.0 * np.sin(2 * np.pi * 2.0 * np.arange(2000) / 200.0)
    kind = data.draw(st.sampled_from(["nan", "shape", "empty", "rate", "t", "constant"]))
    if kind == "nan":
        f = good.copy()
        f[data.draw(st.integers(0, len(f) - 1))] = data.draw(NONFINITE)
        rejects(features, f, 200.0)
    elif kind == "shape":
        rejects(features, np.tile(good, (2, 1)), 200.0)
    elif kind == "empty":
        rejects(features, np.zeros(0), 200.0)
    elif kind == "rate":
        rejects(features, good, data.draw(NOT_POSITIVE))
    elif kind == "t":
        t = np.arange(len(good)) / 200.0
        t[data.draw(st.integers(1, len(t) - 1))] = -1.0  # not increasing
        rejects(features, good, t=t)
    else:
        rejects(features, np.full(100, 3.0), 200.0)


@given(data=st.data())
@SETTINGS
def test_compare_bad_tables(data):
    compare = api("analysis.compare", "compare")
    expert = api("analysis.reference", "EXPERT")
    name = data.draw(NAMES)
    assume(name not in expert)
    rejects(compare, {name: expert["beat"]})
    row = dict(expert["press"].to_dict())
    row[data.draw(st.sampled_from(sorted(row)))] = data.draw(NONFINITE)
    rejects(compare, {"press": row})
    rejects(compare, {})


# -------------------------------------------------------------- problems, files


@given(name=NAMES)
@SETTINGS
def test_load_problem_unknown_name(name):
    load_problem = api("problem", "load_problem")
    names = api("problem", "problem_names")()
    assume(name not in names and name.strip() and not os.path.exists(name))
    rejects(load_problem, name)


MALFORMED_TOML = st.one_of(
    st.text(max_size=80),
    st.binary(max_size=60).map(lambda b: b.decode("latin-1")),
    st.sampled_from(
        [
            "technique = ",
            "[timing]\nperiod = -0.008\n",
            "[timing]\nperiod = nan\n",
            "technique = 'tickle'\n",
            "[[[",
            "x = 1\nx = 2\n",
        ]
    ),
)


@given(text=MALFORMED_TOML)
@SETTINGS
def test_load_problem_malformed_file(tmp_path, text):
    load_problem = api("problem", "load_problem")
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    rejects(load_problem, path)


@given(data=st.data())
@SETTINGS
def test_problem_out_of_range_values(tmp_path, data):
    load_problem = api("problem", "load_problem")
    shipped = api("problem", "PROBLEMS_DIR") / "press.toml"
    text = shipped.read_text()
    # replace one number of the shipped file by a bad one (sign, zero, non-finite)
    import re

    numbers = list(re.finditer(r"(?m)^(\s*\w+\s*=\s*)(\d+\.?\d*)\s*$", text))
    assume(numbers)
    m = data.draw(st.sampled_from(numbers))
    bad = data.draw(st.sampled_from(["-1.0", "0.0", "nan", "inf", "-inf", "'text'", "1e308"]))
    edited = text[: m.start(2)] + bad + text[m.end(2) :]
    path = tmp_path / "edited.toml"
    path.write_text(edited)
    try:
        load_problem(path)
    except MassageOptError:
        return
    except Exception as exc:
        pytest.fail(f"{type(exc).__name__} escaped load_problem: {exc}")
    # some keys accept 0 or -1 (e.g. offsets): then the value was simply valid; non-finite
    # values never are
    assert bad not in ("nan", "inf", "-inf", "'text'"), f"{bad} accepted in {m.group(0)!r}"


def small_trajectory():
    Trajectory = api("timing.trajectory", "Trajectory")
    t = np.arange(5) * 0.008
    q = np.zeros((5, 2))
    return Trajectory(t, q, q, q, np.zeros(5), ["hold"] * 5, 0.008, ("a", "b"), {"tool": "palm"})


MALFORMED_TRAJ = st.one_of(
    st.text(max_size=200),
    st.sampled_from(
        [
            "{",
            "{}",
            '{"format": "massage_opt.trajectory", "version": 1}',
            '# format: "massage_opt.trajectory"\nt,q_a\n0,nan\n',
            "t,q\n0,1\n",
            "# period: -1\n",
        ]
    ),
)


@given(text=MALFORMED_TRAJ, suffix=st.sampled_from([".csv", ".json", ".txt"]))
@SETTINGS
def test_load_trajectory_malformed(tmp_path, text, suffix):
    load_trajectory = api("timing.trajectory", "load_trajectory")
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    rejects(load_trajectory, path)
    rejects(load_trajectory, tmp_path / "missing.csv")


@given(cut=st.floats(0.05, 0.95), suffix=st.sampled_from([".csv", ".json"]))
@SETTINGS
def test_load_trajectory_truncated_file(tmp_path, cut, suffix):
    load_trajectory = api("timing.trajectory", "load_trajectory")
    path = (
        small_trajectory().to_csv(tmp_path / f"good{suffix}")
        if suffix == ".csv"
        else (small_trajectory().to_json(tmp_path / f"good{suffix}"))
    )
    text = Path(path).read_text()
    bad = tmp_path / f"cut{suffix}"
    bad.write_text(text[: int(len(text) * cut)])
    try:
        load_trajectory(bad)
    except MassageOptError:
        return
    except Exception as exc:
        pytest.fail(f"{type(exc).__name__} escaped load_trajectory: {exc}")
    # a cut exactly at a row boundary of a CSV is a valid shorter file


@given(data=st.data())
@SETTINGS
def test_trajectory_bad_shapes_and_nothing_half_written(tmp_path, data):
    Trajectory = api("timing.trajectory", "Trajectory")
    t = np.arange(5) * 0.008
    q = np.zeros((5, 2))
    which = data.draw(st.sampled_from(["q", "dq", "f_d", "phase", "joint_names", "meta"]))
    kwargs = dict(
        t=t,
        q=q,
        dq=q,
        ddq=q,
        f_d=np.zeros(5),
        phase=["hold"] * 5,
        period=0.008,
        joint_names=("a", "b"),
        meta={},
    )
    kwargs[which] = {
        "q": np.zeros((4, 2)),
        "dq": np.zeros((5, 3)),
        "f_d": np.zeros(6),
        "phase": ["a,b"] * 5,
        "joint_names": ("a",),
        "meta": [1, 2],
    }[which]
    rejects(Trajectory, **kwargs)
    # writing an unserializable trajectory leaves nothing behind, not even a temp file
    traj = small_trajectory()
    traj.meta = {"bad": object()}
    before = listing(tmp_path)
    for method, name in ((traj.to_csv, "x.csv"), (traj.to_json, "x.json")):
        rejects(method, tmp_path / name)
        assert listing(tmp_path) == before


# --------------------------------------------------------------------- timing


@given(period=st.one_of(NOT_POSITIVE, st.sampled_from([0.005, 0.0081, 1e-9])))
@SETTINGS
def test_bad_periods(joint_limits, period):
    OnlineFilter = api("timing.ruckig_retime", "OnlineFilter")
    point_to_point = api("timing.ruckig_retime", "point_to_point")
    rejects(OnlineFilter, joint_limits, period)
    rejects(point_to_point, np.zeros(6), np.ones(6) * 0.1, joint_limits, period)


@given(data=st.data())
@SETTINGS
def test_retime_bad_paths(joint_limits, data):
    point_to_point = api("timing.ruckig_retime", "point_to_point")
    min_duration = api("timing.toppra_retime", "min_duration")
    rejects(point_to_point, data.draw(bad_vector(6)), np.zeros(6), joint_limits)
    rejects(point_to_point, np.zeros(6), np.full(6, 10.0), joint_limits)  # beyond the range
    path = np.zeros((4, 6))
    path[:, 0] = np.linspace(0.0, 1.0, 4)
    path[data.draw(st.integers(0, 3)), data.draw(st.integers(0, 5))] = data.draw(NONFINITE)
    rejects(min_duration, path, joint_limits)
    rejects(min_duration, np.zeros((1, 6)), joint_limits)  # a single waypoint
    rejects(min_duration, np.zeros((4, 5)), joint_limits)  # wrong joint count


@given(data=st.data())
@SETTINGS
def test_retime_dispatch_bad_method_and_duration(joint_limits, data):
    retime = api("timing", "retime")
    path = np.zeros((4, 6))
    path[:, 0] = np.linspace(0.0, 0.5, 4)
    method = data.draw(NAMES)
    assume(method not in ("toppra", "ruckig"))
    rejects(retime, path, joint_limits, method=method)
    rejects(retime, path, joint_limits, duration=data.draw(NOT_POSITIVE))
    rejects(retime, path, joint_limits, period=data.draw(NOT_POSITIVE))


# -------------------------------------------------------------------- control


@given(which=st.sampled_from(["mass", "damping", "period"]), value=NOT_POSITIVE)
@SETTINGS
def test_admittance_bad_parameters(which, value):
    AdaptiveAdmittance = api("control.admittance", "AdaptiveAdmittance")
    kwargs = {"mass": 1.0, "damping": 40.0, "sigma": 0.2, "period": 0.008}
    kwargs[which] = value
    rejects(AdaptiveAdmittance, **kwargs)


@given(data=st.data())
@SETTINGS
def test_safety_bad_inputs(joint_limits, data):
    from massage_opt.model.body import default_scene
    from massage_opt.safety import SafetyLimits, Watchdog

    limits = SafetyLimits.from_scene(default_scene())
    rejects(limits.tightened, data.draw(NOT_POSITIVE))
    rejects(limits.tightened, data.draw(st.floats(210.01, 1e6)))
    name = data.draw(NAMES)
    assume(name not in limits.regions)
    rejects(limits.tightened, 50.0, name)
    rejects(Watchdog, limits, joint_limits, data.draw(NOT_POSITIVE), "lumbar", "palm")
    wd = Watchdog(limits, joint_limits, 0.008, "lumbar", "palm")
    rejects(wd.check, 0.0, 10.0, 0.0, data.draw(bad_vector(6)).reshape(-1)[:3], np.zeros(6))


# ------------------------------------------------------------------------ CLI


def cli_main():
    """``massage_opt.cli.main``; the subcommands these tests drive must all exist."""
    from massage_opt.cli import main

    return main


BAD_CLI = [
    ("plan", ["plan", "no_such_problem"]),
    ("plan", ["plan", "/nonexistent/dir/x.toml"]),
    ("plan", ["plan", "tickle", "--out", "out.json"]),
    ("plan", ["plan", "press", "--knots", "-3", "--out", "out.json"]),
    ("plan", ["plan", "press", "--cycles", "0", "--out", "out.json"]),
    ("plan", ["plan", "press", "--problem", "/nonexistent/p.toml", "--out", "out.json"]),
    ("check", ["check", "/nonexistent/traj.csv"]),
    ("simulate", ["simulate", "/nonexistent/traj.csv"]),
    ("analyze", ["analyze", "/nonexistent/rec.csv"]),
    ("info", ["info", "--arm", "no_such_arm"]),
    ("simulate", ["simulate", "no_such_problem"]),
    ("reproduce", ["reproduce", "--technique", "tickle"]),
    ("simulate", ["simulate", "press", "--tissue", "gel"]),
    ("reproduce", ["reproduce", "--tissue", "gel"]),
    ("reproduce", ["reproduce", "--jobs", "0"]),
    ("simulate", ["simulate", "press", "--duration", "-1"]),
    ("simulate", ["simulate", "press", "--cycles", "0", "--json"]),
    ("replay", ["replay", "/nonexistent/run.csv"]),
    ("replay", ["replay", "run.csv", "--out", "r.png"]),
    ("replay", ["replay", "run.csv", "--fps", "0"]),
    ("plan", ["plan", "press", "--out", "p.json", "--plot", "p.xyz"]),
]


MALFORMED_RECORDING = st.one_of(
    st.text(max_size=120),
    st.sampled_from(
        [
            "time_s,force_N\n",
            "time_s,force_N\n0,nan\n0.01,1\n",
            "time_s,force_N\n0,1\n0,2\n",
            "a,b\n1,2\n",
            "time_s,force_N\n0,1,2\n",
        ]
    ),
)


@given(text=MALFORMED_RECORDING)
@SETTINGS
def test_cli_analyze_malformed_recording(tmp_path, text, capsys):
    main = cli_main()
    path = tmp_path / "rec.csv"
    path.write_text(text)
    before = listing(tmp_path)
    code = main(["analyze", str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert listing(tmp_path) == before


@pytest.mark.parametrize(("command", "argv"), BAD_CLI, ids=[" ".join(a) for _, a in BAD_CLI])
def test_cli_bad_input_exits_2_with_one_line(command, argv, capsys, tmp_path):
    main = cli_main()
    before = listing(tmp_path)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors also exit 2
        code = exc.code
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 if "usage:" not in err else True, err
    assert "Traceback" not in err
    assert listing(tmp_path) == before  # nothing written


@given(text=MALFORMED_TRAJ)
@SETTINGS
def test_cli_check_malformed_trajectory(tmp_path, text, capsys):
    main = cli_main()
    path = tmp_path / "bad.csv"
    path.write_text(text)
    code = main(["check", str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err


# ------------------------------------------------ planner, recordings, sessions, faults


@given(name=NAMES)
@SETTINGS
def test_plan_unknown_technique(name):
    plan = api("planner", "plan")
    names = api("problem", "problem_names")()
    assume(name not in names and name.strip() and not os.path.exists(name))
    rejects(plan, name)


@given(text=st.one_of(st.text(max_size=80), st.sampled_from(["{}", "[]", '{"format": 1}'])))
@SETTINGS
def test_load_plan_malformed(tmp_path, text):
    load_plan = api("planner", "load_plan")
    path = tmp_path / "plan.json"
    path.write_text(text)
    rejects(load_plan, path)
    rejects(load_plan, tmp_path / "missing.json")


@given(text=MALFORMED_RECORDING)
@SETTINGS
def test_load_recording_malformed(tmp_path, text):
    load_recording = api("analysis.recording", "load_recording")
    path = tmp_path / "rec.csv"
    path.write_text(text)
    rejects(load_recording, path)


@given(data=st.data())
@SETTINGS
def test_synthesize_recording_bad_arguments(data):
    synthesize = api("techniques.recordings", "synthesize_recording")
    name = data.draw(NAMES)
    assume(name not in ("beat", "press", "push", "vibrate"))
    rejects(synthesize, name)
    which = data.draw(st.sampled_from(["duration", "rate", "noise"]))
    bad = data.draw(NONFINITE if which == "noise" else NOT_POSITIVE)
    rejects(synthesize, "press", **{which: bad})


@given(data=st.data())
@SETTINGS
def test_session_bad_arguments(joint_limits, data):
    session = api("timing.session", "session")
    traj = small_trajectory()
    from massage_opt.model.limits import JointLimits

    two = JointLimits(np.full(2, -3.0), np.full(2, 3.0), 3.14, 10.0, 100.0)
    n = data.draw(st.one_of(st.integers(max_value=0), st.sampled_from([1.5, math.nan])))
    rejects(session, np.zeros(2), traj, n, two)
    rejects(session, data.draw(bad_vector(2)), traj, 1, two)
    rejects(session, np.zeros(6), traj, 1, joint_limits)  # 6 joints vs a 2-joint cycle


@given(data=st.data())
@SETTINGS
def test_fault_bad_parameters(data):
    faults = api("sim.faults", "make_fault")
    known = sorted(api("sim.faults", "FAULTS"))
    name = data.draw(NAMES)
    assume(name not in known)
    rejects(faults, name, 1.0)
    rejects(
        faults,
        data.draw(st.sampled_from(known)),
        data.draw(st.one_of(NONFINITE, st.floats(max_value=-1e-9))),
    )
    rejects(faults, "stiffness_step", 1.0, factor=data.draw(NOT_POSITIVE))
    rejects(faults, "sensor_dropout", 1.0, duration=data.draw(NOT_POSITIVE))
    rejects(faults, "body_shift", 1.0, offset=data.draw(bad_vector(3)))
    rejects(faults, "sensor_noise", 1.0, bogus=1.0)


def test_simulate_bad_arguments(robot, scene):
    simulate = api("sim.run", "simulate")
    rejects(simulate, "not a plan", robot, scene)
    rejects(simulate, np.zeros(3), robot, scene)
    session_of = api("pipeline", "session_of")
    rejects(session_of, "not a plan", robot, scene)


@given(name=NAMES)
@settings(
    max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_reproduce_unknown_technique_writes_nothing(tmp_path, name):
    reproduce = api("reproduce", "reproduce")
    assume(name not in ("beat", "press", "push", "vibrate"))
    out = tmp_path / "out"
    rejects(reproduce, out, techniques=(name,), plots=False)
    assert not out.exists() or not any(out.iterdir())
