"""Technique problem files: what to plan (technique, tool, target, timing, forces, solver).

A problem is a small TOML file (``problems/<technique>.toml``, user-editable) loaded into
frozen dataclasses by :func:`load_problem`. Every key is checked against one schema: an
unknown key, a value of the wrong type or out of its range raises
:class:`~massage_opt.errors.ProblemError` naming the dotted key and what is allowed;
malformed TOML raises :class:`~massage_opt.errors.FileFormatError`.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from massage_opt.errors import FileFormatError, InvalidInput, ProblemError
from massage_opt.techniques import TECHNIQUES, get_technique

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PROBLEMS_DIR = Path(__file__).parent / "problems"
SOLVERS = ("fatrop", "ipopt")
TOOL_FRAMES = ("fist", "palm", "thumb", "vibration_head")
#: How a station of two arms works a technique (:attr:`Problem.hands`).
HANDS = ("alternate", "one", "together")
#: The beat's strike corrections (:attr:`Control.correction`); the same names as the
#: registry ``massage_opt.control.correction.CORRECTIONS``, a stage above this module.
CORRECTION_NAMES = ("depth", "paper-eq4")
#: The faults a problem file may inject (``[[faults]]``, :attr:`Problem.faults`); the names
#: of the registry ``massage_opt.sim.faults.FAULTS``, a stage above this module.
FAULT_KINDS = (
    "body_shift", "contact_lost", "desired_force_spike", "frozen_sensor", "sensor_bias",
    "sensor_dropout", "sensor_intermittent", "sensor_noise", "sensor_sign_flip",
    "sensor_stuck", "stiffness_step",
)  # fmt: skip


@dataclass(frozen=True)
class Timing:
    """Cycle timing.

    Attributes:
        frequency: Characteristic frequency of the technique [Hz] (expert Table I; for
            vibrate the hand's vibration module frequency).
        period: Duration of one arm cycle [s]; 0 means ``1 / frequency``.
        cycles: Number of cycles in a session [-].
        phase: Fraction of a cycle [-] by which this arm's cycle runs behind the clock
            (0: the cycle starts at t = 0; the second arm of an alternating beat: 0.5).
    """

    frequency: float
    period: float = 0.0
    cycles: int = 3
    phase: float = 0.0

    @property
    def cycle_period(self) -> float:
        """Duration of one planned arm cycle [s]."""
        return self.period if self.period > 0 else 1.0 / self.frequency


@dataclass(frozen=True)
class Motion:
    """Cartesian template amplitudes.

    Attributes:
        amplitude: beat: vertical stroke [m]; push: half stroke A of ``x0 + A sin(wt)``
            along the body [m]; press, vibrate: unused (0).
        shift: beat: translation along the body during movement 1 [m].
        rotation: beat: rotation about the body (X) axis during movement 1 [deg].
        harmonics: press, push: harmonics of the cycle kept in the nominal indentation [-].
    """

    amplitude: float = 0.0
    shift: float = 0.0
    rotation: float = 0.0
    harmonics: int = 6


@dataclass(frozen=True)
class Force:
    """Force targets (expert Table I by default).

    Attributes:
        mean: Mean desired contact force [N] (reported, and vibrate's hold force).
        peak: Peak desired contact force [N]; the profile is scaled to it. None: the
            profile's own forces, as fitted to Table I.
        profile: The technique's desired-force shape: ``""`` its default (fitted to
            Table I) or a named alternative, e.g. the press's ``"paper-eq5"``
            (:attr:`massage_opt.techniques.Technique.variants`).
    """

    mean: float
    peak: float | None = None
    profile: str = ""


@dataclass(frozen=True)
class Constraints:
    """Constraint settings of the OCP.

    Attributes:
        cone: Largest angle between the tool z axis and the inward surface normal [deg].
        position_tolerance: Allowed deviation of the tool from the template [m].
        orientation_tolerance: Allowed deviation of the tool z axis from the template [deg].
        velocity_scale: Fraction of the joint velocity limits the plan may use [-].
        acceleration_scale: Fraction of the joint acceleration limits [-].
        jerk_scale: Fraction of the joint jerk limits [-].
        flange_clearance: Least height of the flange above the skin [m].
    """

    cone: float = 20.0
    position_tolerance: float = 0.005
    orientation_tolerance: float = 3.0
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    jerk_scale: float = 1.0
    flange_clearance: float = 0.03


@dataclass(frozen=True)
class Solver:
    """Solver settings.

    Attributes:
        solver: ``"ipopt"`` or ``"fatrop"``.
        knots: Number of knots N over one cycle [-].
        max_iter: Iteration limit [-].
        tolerance: Convergence tolerance [-].
    """

    solver: str = "ipopt"
    knots: int = 100
    max_iter: int = 1000
    tolerance: float = 1e-6


@dataclass(frozen=True)
class Control:
    """Controller settings.

    Attributes:
        correction: The beat's strike-to-strike correction in position mode (paper eq. 4):
            ``"depth"`` (the project's: an offset along the pressing direction [m]) or
            ``"paper-eq4"`` (the paper's as printed: a turn of ``cos(wt) + delta`` [deg]
            about the stroke's x axis in movement 2); see
            :mod:`massage_opt.control.correction`. Other techniques ignore it.
    """

    correction: str = "depth"


@dataclass(frozen=True)
class Weights:
    """Cost weights.

    Attributes:
        template: Weight of the worst template deviation (exact penalty) [-].
        tracking: Weight of the squared template deviation [1/m^2].
        smoothness: Weight of the squared joint jerk [s^6/rad^2].
        singularity: Weight of the squared distance to the centre posture [1/rad^2].
        yaw: Weight of the tool's turn about its z axis away from its home direction [-].
    """

    template: float = 100.0
    tracking: float = 1.0e3
    smoothness: float = 1.0e-8
    singularity: float = 1.0e-2
    yaw: float = 10.0


@dataclass(frozen=True)
class Problem:
    """One technique planning problem.

    Attributes:
        name: Problem name (file stem by default).
        technique: ``"beat"``, ``"press"``, ``"push"`` or ``"vibrate"``.
        tool: Tool frame of the hand, e.g. ``"fist"``.
        target: Target name in the scene (the contact point / stroke centre).
        region: Region name; empty: the target's region.
        bilateral: The pair of points (by its right-side name) the two arms of a station
            work, one each side; empty: ``target``'s pair. The dual beat strikes farther
            apart than the single arm (its hands pass each other mid-stroke).
        timing, motion, force, constraints, solver, weights, control: see their classes.
        accept_nearest: Plan the nearest feasible motion when the request is infeasible.
        faults: Faults to inject when the problem is simulated, from the file's
            ``[[faults]]`` tables (``kind = "stiffness_step"``, ``at`` [s] and the fault's
            parameters), each in the command line's spelling
            (``"stiffness_step:at=3,factor=3"``, :func:`massage_opt.sim.faults.parse_fault`).
        hands: On a station of two arms: ``"alternate"`` (both, half a cycle apart, the
            rate combined: the beat), ``"together"`` (both in step on the ``bilateral``
            pair: a bilateral press), ``"one"`` (the arm on the target's side; the other
            parks); empty: the technique's own (:attr:`Technique.alternate`).
        description: Free text.
        source: File it was read from ("" if built in code).
    """

    name: str
    technique: str
    tool: str
    target: str
    timing: Timing
    force: Force
    motion: Motion = Motion()
    constraints: Constraints = Constraints()
    solver: Solver = Solver()
    weights: Weights = Weights()
    control: Control = Control()
    region: str = ""
    bilateral: str = ""
    accept_nearest: bool = False
    hands: str = ""
    faults: tuple[str, ...] = ()
    description: str = ""
    source: str = ""

    def with_solver(self, **changes: Any) -> Problem:
        """A copy with solver settings changed (validated like a file)."""
        return validated(replace(self, solver=replace(self.solver, **changes)))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON/TOML-serializable)."""
        return asdict(self)


# Schema: section -> key -> (type, lower, upper, choices). Ranges are inclusive; a value
# outside them is rejected because the OCP or the arm cannot use it, not for taste.
_INF = math.inf
_SCHEMA: dict[str, dict[str, tuple]] = {
    "": {
        "name": (str, None, None, None),
        "technique": (str, None, None, TECHNIQUES),
        "description": (str, None, None, None),
        "accept_nearest": (bool, None, None, None),
        "hands": (str, None, None, HANDS),
    },
    "tool": {"frame": (str, None, None, TOOL_FRAMES)},
    "target": {"name": (str, None, None, None), "region": (str, None, None, None),
               "bilateral": (str, None, None, None)},
    "timing": {
        "frequency": (float, 0.01, 20.0, None),
        "period": (float, 0.0, 60.0, None),
        "cycles": (int, 1, 1000, None),
        "phase": (float, 0.0, 1.0, None),
    },
    "motion": {
        "amplitude": (float, 0.0, 0.30, None),
        "shift": (float, -0.10, 0.10, None),
        "rotation": (float, -45.0, 45.0, None),
        "harmonics": (int, 1, 50, None),
    },
    "force": {"peak": (float, 0.0, 210.0, None), "mean": (float, 0.0, 210.0, None),
              "profile": (str, None, None, None)},
    "constraints": {
        "cone": (float, 1.0, 60.0, None),
        "position_tolerance": (float, 1e-4, 0.05, None),
        "orientation_tolerance": (float, 0.1, 30.0, None),
        "velocity_scale": (float, 0.01, 1.0, None),
        "acceleration_scale": (float, 0.01, 1.0, None),
        "jerk_scale": (float, 0.01, 1.0, None),
        "flange_clearance": (float, 0.0, 0.5, None),
    },
    "solver": {
        "solver": (str, None, None, SOLVERS),
        "knots": (int, 10, 2000, None),
        "max_iter": (int, 1, 100000, None),
        "tolerance": (float, 1e-12, 1e-1, None),
    },
    "weights": {
        "template": (float, 0.0, 1e9, None),
        "tracking": (float, 0.0, 1e9, None),
        "smoothness": (float, 0.0, 1e9, None),
        "singularity": (float, 0.0, 1e9, None),
        "yaw": (float, 0.0, 1e9, None),
    },
    "control": {"correction": (str, None, None, CORRECTION_NAMES)},
}
_REQUIRED = {"": ("technique",), "tool": ("frame",), "target": ("name",),
             "timing": ("frequency",), "force": ("mean",)}  # fmt: skip
_TOP_KEYS = ("name", "technique", "description", "accept_nearest", "hands")
#: The schema's sections that are a Problem attribute of the same name.
_SECTIONS = ("timing", "motion", "force", "constraints", "solver", "weights", "control")


def _allowed(kind: type, lo: Any, hi: Any, choices: Any) -> str:
    if choices:
        return "one of " + ", ".join(repr(c) for c in choices)
    noun = {bool: "true or false", str: "a string", int: "an integer", float: "a number"}[kind]
    if lo is None:
        return noun
    return f"{noun} in [{lo:g}, {hi:g}]"


def _check_value(path: Any, key: str, value: Any, spec: tuple) -> Any:
    kind, lo, hi, choices = spec
    allowed = _allowed(kind, lo, hi, choices)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if kind is bool and not isinstance(value, bool):
        raise ProblemError(path, key, f"wrong type {type(value).__name__}", allowed)
    if kind is not bool and (isinstance(value, bool) or not isinstance(value, kind)):
        raise ProblemError(path, key, f"wrong type {type(value).__name__}", allowed)
    if kind is float and not math.isfinite(value):
        raise ProblemError(path, key, f"value {value} is not finite", allowed)
    if lo is not None and not lo <= value <= hi:
        raise ProblemError(path, key, f"value {value!r} out of range", allowed)
    if choices and value not in choices:
        raise ProblemError(path, key, f"value {value!r} not allowed", allowed)
    return value


def parse_problem(data: dict[str, Any], path: Any = "<problem>", name: str = "") -> Problem:
    """Validate a problem given as a nested dict (as read from TOML) and build it."""
    if not isinstance(data, dict):
        raise FileFormatError(path, "a problem must be a table of keys")
    clean: dict[str, dict[str, Any]] = {section: {} for section in _SCHEMA}
    faults: tuple[str, ...] = ()
    for key, value in data.items():
        if key in _SCHEMA and key != "":
            if not isinstance(value, dict):
                raise ProblemError(path, key, "must be a table", f"[{key}] with its keys")
            for sub, subval in value.items():
                spec = _SCHEMA[key].get(sub)
                if spec is None:
                    known = ", ".join(sorted(_SCHEMA[key]))
                    raise ProblemError(path, f"{key}.{sub}", "unknown key", known)
                clean[key][sub] = _check_value(path, f"{key}.{sub}", subval, spec)
        elif key == "faults":
            faults = _fault_specs(path, value)
        elif key in _TOP_KEYS:
            clean[""][key] = _check_value(path, key, value, _SCHEMA[""][key])
        else:
            known = ", ".join(sorted([*_TOP_KEYS, "faults", *(s for s in _SCHEMA if s)]))
            raise ProblemError(path, key, "unknown key", known)
    for section, keys in _REQUIRED.items():
        for key in keys:
            if key not in clean[section]:
                dotted = f"{section}.{key}" if section else key
                spec = _SCHEMA[section][key]
                raise ProblemError(path, dotted, "missing required key", _allowed(*spec))
    top = clean[""]
    problem = Problem(
        name=top.get("name", name or top["technique"]),
        technique=top["technique"],
        tool=clean["tool"]["frame"],
        target=clean["target"]["name"],
        region=clean["target"].get("region", ""),
        bilateral=clean["target"].get("bilateral", ""),
        timing=Timing(**clean["timing"]),
        motion=Motion(**clean["motion"]),
        force=Force(**clean["force"]),
        constraints=Constraints(**clean["constraints"]),
        solver=Solver(**clean["solver"]),
        weights=Weights(**clean["weights"]),
        control=Control(**clean["control"]),
        accept_nearest=top.get("accept_nearest", False),
        hands=top.get("hands", ""),
        faults=faults,
        description=top.get("description", ""),
        source=str(path),
    )
    return validated(problem, path)


def _fault_specs(path: Any, tables: Any) -> tuple[str, ...]:
    """``[[faults]]`` tables -> their command-line spellings (checked: a known kind, a
    finite onset >= 0, plain values; each fault's own parameters are checked when it is
    built)."""
    example = '[[faults]] tables, e.g. kind = "stiffness_step", at = 3.0, factor = 3.0'
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ProblemError(path, "faults", "must be an array of tables", example)
    specs = []
    for i, table in enumerate(tables):
        where = f"faults[{i}]"
        kind = table.get("kind")
        if kind not in FAULT_KINDS:
            raise ProblemError(path, f"{where}.kind", f"unknown fault {kind!r}",
                               "one of " + ", ".join(FAULT_KINDS))  # fmt: skip
        parts = []
        for key, value in table.items():
            if key == "kind":
                continue
            values = value if isinstance(value, list) else [value]
            if not values or not all(_plain(v) for v in values) or (
                isinstance(value, list) and not all(isinstance(v, (int, float)) for v in values)
            ):
                raise ProblemError(path, f"{where}.{key}", f"value {value!r} not allowed",
                                   "a finite number, a string, or a list of numbers")  # fmt: skip
            if key == "at" and not (isinstance(value, (int, float)) and value >= 0):
                raise ProblemError(path, f"{where}.at", f"value {value!r} not allowed",
                                   "an onset time >= 0 [s]")  # fmt: skip
            text = "/".join(repr(float(v)) if isinstance(v, (int, float)) else str(v)
                            for v in values)  # fmt: skip
            parts.append(f"{key}={text}")
        specs.append(f"{kind}:{','.join(parts)}")
    return tuple(specs)


def _plain(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return math.isfinite(value)
    return isinstance(value, str) and value.strip() != "" and not set(value) & set(",=:/")


def validated(problem: Problem, path: Any = None) -> Problem:
    """Cross-field checks that a single key's range cannot express; returns ``problem``."""
    path = path if path is not None else (problem.source or "<problem>")
    # every key's range again: a Problem changed in code (with_solver, a replan's request)
    # must hold what a file must
    for section in _SECTIONS:
        values = getattr(problem, section)
        for key, spec in _SCHEMA[section].items():
            value = getattr(values, key)
            if value is not None:  # an optional key left out (force.peak)
                _check_value(path, f"{section}.{key}", value, spec)
    if problem.force.peak is not None and problem.force.mean > problem.force.peak:
        raise ProblemError(
            path, "force.mean", f"{problem.force.mean} exceeds force.peak", "mean <= peak"
        )
    kind = get_technique(problem.technique)
    if problem.force.profile and problem.force.profile not in kind.profiles:
        raise ProblemError(
            path, "force.profile", f"unknown profile {problem.force.profile!r}",
            f"one of {', '.join(repr(v) for v in kind.profiles)} for the {kind.name}",
        )  # fmt: skip
    if kind.stroke and problem.motion.amplitude <= 0:
        raise ProblemError(
            path, "motion.amplitude", f"must be > 0 for {problem.technique}", "(0, 0.3] m"
        )
    if kind.vibration and problem.timing.period <= 0:
        raise ProblemError(
            path, "timing.period", "vibrate needs the arm cycle (approach, hold, retract)",
            "a duration in (0, 60] s",
        )  # fmt: skip
    return problem


def problem_names() -> tuple[str, ...]:
    """Names of the problem files shipped in ``problems/``."""
    return tuple(sorted(p.stem for p in PROBLEMS_DIR.glob("*.toml")))


def load_problem(name_or_path: str | os.PathLike[str]) -> Problem:
    """Load and validate a problem: a shipped name (``"beat"``) or a path to a TOML file.

    Raises:
        FileFormatError: The file is missing or not valid TOML.
        ProblemError: A key is unknown, missing, of the wrong type or out of range.
    """
    try:
        text = os.fspath(name_or_path)
    except TypeError as exc:
        raise InvalidInput("name_or_path", name_or_path, "a problem name or a path") from exc
    path = Path(text)
    if not text.endswith(".toml") and not path.exists():
        path = PROBLEMS_DIR / f"{text}.toml"
        if not path.exists():
            known = ", ".join(problem_names())
            raise FileFormatError(path, f"no problem named {text!r}; shipped: {known}")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(path, f"malformed TOML: {exc}") from exc
    return parse_problem(data, path, name=path.stem)


__all__ = [
    "CORRECTION_NAMES",
    "PROBLEMS_DIR",
    "HANDS",
    "SOLVERS",
    "TECHNIQUES",
    "TOOL_FRAMES",
    "Constraints",
    "Control",
    "Force",
    "Motion",
    "Problem",
    "Solver",
    "Timing",
    "Weights",
    "load_problem",
    "parse_problem",
    "problem_names",
    "validated",
]
