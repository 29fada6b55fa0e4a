"""Problem files: every shipped file loads and validates; malformed ones are rejected with an
error naming the key and what is allowed."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from massage_opt.errors import FileFormatError, ProblemError
from massage_opt.problem import PROBLEMS_DIR, TECHNIQUES, Problem, load_problem, problem_names

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SHIPPED = sorted(PROBLEMS_DIR.glob("*.toml"))


def test_every_technique_has_a_problem_file():
    assert set(problem_names()) >= set(TECHNIQUES)
    top = Path(__file__).resolve().parents[1] / "problems"
    assert {p.stem for p in top.glob("*.toml")} == {p.stem for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_problem_suite(path):
    """Each shipped problem loads by name and by path to equal, valid objects."""
    by_path = load_problem(path)
    by_name = load_problem(path.stem)
    assert isinstance(by_path, Problem)
    assert by_path == by_name
    assert by_path.technique in TECHNIQUES
    assert by_path.timing.cycle_period > 0
    assert 0 <= by_path.force.mean <= (by_path.force.peak or by_path.force.mean)
    assert by_path.solver.solver in ("ipopt", "fatrop")
    assert by_path.solver.knots >= 10


def test_expert_defaults():
    beat, push = load_problem("beat"), load_problem("push")
    assert beat.timing.frequency == pytest.approx(2.79)
    assert beat.motion.amplitude == pytest.approx(0.165)
    assert beat.motion.rotation == pytest.approx(25.0)
    assert beat.motion.shift == pytest.approx(0.03)
    assert push.timing.frequency == pytest.approx(0.36)
    assert 2 * push.motion.amplitude == pytest.approx(0.20)
    assert load_problem("press").timing.frequency == pytest.approx(0.14)
    assert load_problem("vibrate").timing.frequency == pytest.approx(7.49)


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


PRESS = (PROBLEMS_DIR / "press.toml").read_text()

# (id, file text, exception type, words the message must contain)
BAD = [
    ("unknown-top-key", PRESS + "\ncolour = 'red'\n", ProblemError, ["colour", "unknown"]),
    ("unknown-section-key", _edit(PRESS, "knots = 200", "knots = 200\nnodes = 3"),
     ProblemError, ["solver.nodes", "unknown", "knots"]),
    ("wrong-type-int", _edit(PRESS, "knots = 200", 'knots = "many"'),
     ProblemError, ["solver.knots", "wrong type", "integer"]),
    ("float-for-int", _edit(PRESS, "knots = 200", "knots = 200.5"),
     ProblemError, ["solver.knots", "integer"]),
    ("bool-for-number", _edit(PRESS, "frequency = 0.14", "frequency = true"),
     ProblemError, ["timing.frequency", "number"]),
    ("out-of-range-low", _edit(PRESS, "knots = 200", "knots = 3"),
     ProblemError, ["solver.knots", "out of range", "[10, 2000]"]),
    ("out-of-range-high", _edit(PRESS, "mean = 15.64", "mean = 15.64\npeak = 500.0"),
     ProblemError, ["force.peak", "[0, 210]"]),
    ("bad-choice", _edit(PRESS, 'solver = "ipopt"', 'solver = "snopt"'),
     ProblemError, ["solver.solver", "'fatrop'", "'ipopt'"]),
    ("bad-technique", _edit(PRESS, 'technique = "press"', 'technique = "tickle"'),
     ProblemError, ["technique", "'beat'"]),
    ("bad-tool", _edit(PRESS, 'frame = "palm"', 'frame = "elbow"'),
     ProblemError, ["tool.frame", "'fist'"]),
    ("missing-required", _edit(PRESS, "frequency = 0.14", ""),
     ProblemError, ["timing.frequency", "missing"]),
    ("section-not-table", "solver = 3\n" + _edit(PRESS, "[solver]\n", "[solverx]\n"),
     ProblemError, ["solver", "must be a table"]),
    ("mean-above-peak", _edit(PRESS, "mean = 15.64", "mean = 99.0\npeak = 42.59"),
     ProblemError, ["force.mean", "peak"]),
    ("unknown-profile", _edit(PRESS, '# profile = "paper-eq5"', 'profile = "paper-eq6"'),
     ProblemError, ["force.profile", "'paper-eq6'", "'paper-eq5'", "'fitted'"]),
    ("nan", _edit(PRESS, "tolerance = 1e-6", "tolerance = nan"),
     ProblemError, ["solver.tolerance", "finite"]),
    ("malformed-toml", PRESS + "\n[solver\n", FileFormatError, ["malformed TOML"]),
    ("not-utf8", None, FileFormatError, ["malformed TOML"]),
]  # fmt: skip


@pytest.mark.parametrize("case", BAD, ids=[b[0] for b in BAD])
def test_bad_problem_files_are_rejected(tmp_path, case):
    name, text, exc, words = case
    path = tmp_path / f"{name}.toml"
    if text is None:
        path.write_bytes(b"technique = '\xff\xfe'\n")
    else:
        path.write_text(text)
    with pytest.raises(exc) as info:
        load_problem(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (word, message)
    if exc is ProblemError:
        assert info.value.key in message


def test_push_needs_an_amplitude(tmp_path):
    text = (PROBLEMS_DIR / "push.toml").read_text()
    path = tmp_path / "push.toml"
    path.write_text(_edit(text, "amplitude = 0.10", "amplitude = 0.0"))
    with pytest.raises(ProblemError, match="motion.amplitude"):
        load_problem(path)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(FileFormatError, match="cannot read"):
        load_problem(tmp_path / "nope.toml")
    with pytest.raises(FileFormatError, match="shipped: beat, press, push, vibrate"):
        load_problem("nope")


def test_problem_is_frozen_and_round_trips_through_toml_dict():
    problem = load_problem("beat")
    with pytest.raises(AttributeError):
        problem.technique = "press"  # type: ignore[misc]
    data = tomllib.loads((PROBLEMS_DIR / "beat.toml").read_text())
    assert data["motion"]["amplitude"] == problem.motion.amplitude
    faster = problem.with_solver(knots=40, solver="fatrop")
    assert faster.solver.knots == 40 and faster.solver.solver == "fatrop"
    with pytest.raises(ProblemError, match="solver.knots"):
        problem.with_solver(knots=1)


def test_a_problem_file_names_its_faults(tmp_path):
    """``[[faults]]`` tables become the command line's fault spellings, which the
    simulation stage parses (the kinds are its registry's); a bad table is refused with
    the key that is wrong."""
    from massage_opt.problem import FAULT_KINDS
    from massage_opt.sim.faults import FAULTS, parse_fault

    assert set(FAULT_KINDS) == set(FAULTS)
    base = (PROBLEMS_DIR / "press.toml").read_text()
    path = tmp_path / "press_faults.toml"
    path.write_text(base + '''
[[faults]]
kind = "stiffness_step"
at = 3
factor = 3.0
region = "lumbar"

[[faults]]
kind = "body_shift"
at = 5.0
offset = [0.0, 0.0, 0.04]
ramp = 0.05
''')
    problem = load_problem(path)
    assert problem.faults == (
        "stiffness_step:at=3.0,factor=3.0,region=lumbar",
        "body_shift:at=5.0,offset=0.0/0.0/0.04,ramp=0.05",
    )
    step, shift = (parse_fault(spec) for spec in problem.faults)
    assert (step.at, step.factor, step.region) == (3.0, 3.0, "lumbar")
    assert shift.offset.tolist() == [0.0, 0.0, 0.04] and shift.ramp == 0.05
    assert load_problem("press").faults == ()
    for table, key in (('kind = "tickle"', "faults[0].kind"),
                       ('kind = "stiffness_step"\nat = -1.0', "faults[0].at"),
                       ('kind = "stiffness_step"\nfactor = true', "faults[0].factor"),
                       ('kind = "body_shift"\noffset = ["up"]', "faults[0].offset")):  # fmt: skip
        path.write_text(base + "\n[[faults]]\n" + table + "\n")
        with pytest.raises(ProblemError, match=key.replace("[", r"\[").replace("]", r"\]")):
            load_problem(path)
    path.write_text('faults = "stiffness_step"\n' + base)  # a top-level key, not a table
    with pytest.raises(ProblemError, match="array of tables"):
        load_problem(path)
