"""A sweep file: which techniques, over which grid or random samples of patients, tissues
and faults, run how.

A sweep is a TOML file with three tables (``problems/sweeps/robustness.toml`` is the
shipped one)::

    [sweep]
    name = "robustness"
    techniques = ["press", "push"]
    tissue = "surface"        # the tissue model of every case ("patches" or "surface")
    min_time = 6.0            # technique time per case [s] (and min_cycles cycles)
    min_cycles = 2
    knots = 60                # optional: the plans' knot count (default: each problem's)
    duration = 3.0            # optional: simulate only this long after the technique starts

    [grid]                    # every combination (with every technique)
    tissue_scale = [0.5, 1.0, 2.0]
    fault = ["none", "stiffness_step:at=1,factor=3"]

    [random]                  # and/or n random cases per technique
    n = 10
    seed = 7
    tissue_scale = [0.3, 3.0] # two numbers: uniform in [low, high]; a list of other
    target = ["shenshu", "dachangshu"]  # lengths or of strings: a choice among them

A case's parameters (:data:`PARAMETERS`) either change the plan (``target``,
``peak_force``, ``mean_force``, ``period``: cases with the same ones share one plan) or the
run (``tissue_scale``, ``tissue_region``, ``fault``, ``seed``). A fault is written as on the
command line (``massage-opt simulate --fault``), several joined by ``;``, and its onset
``at`` [s] counts from the **start of the technique** (after the approach and the contact
dwell), so one spec means the same moment for every technique.

Each case has an id, a hash of its technique and parameters (``press-1a2b3c4d``): the same
case has the same id in every run and on every machine, which is what lets an interrupted
sweep resume and a failed case be rerun alone.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt.errors import FileFormatError, MassageOptError, ProblemError, UnknownName
from massage_opt.problem import PROBLEMS_DIR
from massage_opt.sim.faults import parse_fault
from massage_opt.techniques import TECHNIQUES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Where the shipped sweeps are (``problems/sweeps/<name>.toml``, inside the package).
SWEEPS_DIR = PROBLEMS_DIR / "sweeps"

#: Tissue models a sweep may run on (the names of ``massage_opt.sim.world.TISSUE_MODELS``,
#: a stage this module does not import).
TISSUES = ("patches", "surface")

#: The parameters a case may vary: name -> (what it changes, the value's kind, its text).
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "target": ("plan", "str", "a target of the scene, e.g. 'shenshu'"),
    "peak_force": ("plan", "float", "the profile's peak force [N]"),
    "mean_force": ("plan", "float", "the profile's mean force [N]"),
    "period": ("plan", "float", "the arm's cycle [s]"),
    "tissue_scale": ("run", "float", "tissue stiffness x this, unknown to the controller"),
    "tissue_region": ("run", "str", "the region tissue_scale applies to, or 'all'"),
    "fault": ("run", "str", "fault specs ('KIND:key=value,...', ';' between) or 'none'"),
    "seed": ("run", "int", "the sensor noise's seed"),
}

_SETTINGS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "name": (str, "the sweep's name"),
    "techniques": (list, f"a list of techniques ({', '.join(TECHNIQUES)})"),
    "tissue": (str, f"one of {', '.join(TISSUES)}"),
    "min_time": ((int, float), "technique time per case [s] > 0"),
    "min_cycles": (int, "technique cycles per case >= 1"),
    "knots": (int, "the plans' knot count >= 10"),
    "duration": ((int, float), "simulated time after the technique's start [s] > 0"),
    "solver": (str, "'ipopt' or 'fatrop'"),
    "watchdog": (bool, "true or false"),
    "save_logs": (bool, "true or false: keep each case's run log (logs/<id>.csv)"),
}


@dataclass(frozen=True, eq=False)
class Case:
    """One run of a sweep.

    Attributes:
        technique: The technique (a shipped problem's name).
        params: Its parameters (:data:`PARAMETERS` names; the others take their defaults).
        id: ``<technique>-<8 hex digits>``, a hash of the technique and the parameters.
    """

    technique: str
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.technique}-{_digest([self.technique, dict(self.params)])}"

    @property
    def plan_params(self) -> dict[str, Any]:
        """The parameters that change the plan (cases with equal ones share it)."""
        return {k: v for k, v in self.params.items() if PARAMETERS[k][0] == "plan"}

    @property
    def plan_key(self) -> str:
        """The shared plan's name: ``<technique>-<hash of its plan parameters>``."""
        return f"{self.technique}-{_digest([self.technique, self.plan_params])}"

    def get(self, name: str, default: Any = None) -> Any:
        return self.params.get(name, default)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Case) and other.id == self.id

    def __hash__(self) -> int:
        return hash(self.id)


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: its settings and its cases (see the module docstring for the file).

    Attributes:
        name: The sweep's name.
        techniques: The techniques, in order.
        cases: Every case, in a fixed order (the grid's, then the random samples').
        tissue: The tissue model of every case.
        min_time: Technique time per case [s].
        min_cycles: Technique cycles per case (at least).
        knots: The plans' knot count (None: each problem's).
        duration: Simulated time per case after the technique's start [s] (None: the
            whole session, approach to retract). A run cut short this way is judged on
            what it ran: its safety outcome and tracking, but too little technique for
            the cells.
        solver: The plans' solver (None: each problem's).
        watchdog: Run under the safety watchdog.
        save_logs: Keep each case's run log.
        source: The file it was read from ("" if built in code).
    """

    name: str
    techniques: tuple[str, ...]
    cases: tuple[Case, ...]
    tissue: str = "surface"
    min_time: float = 6.0
    min_cycles: int = 2
    knots: int | None = None
    duration: float | None = None
    solver: str | None = None
    watchdog: bool = True
    save_logs: bool = False
    source: str = ""

    @property
    def settings(self) -> dict[str, Any]:
        """What every case runs with (the run's fingerprint holds it)."""
        return {"tissue": self.tissue, "min_time": self.min_time,
                "min_cycles": self.min_cycles, "knots": self.knots, "solver": self.solver,
                "duration": self.duration, "watchdog": self.watchdog}  # fmt: skip

    @property
    def fingerprint(self) -> str:
        """A hash of the settings and the set of case ids (not their order): a results
        folder belongs to one."""
        return _digest([self.settings, sorted(c.id for c in self.cases)])

    def case(self, case_id: str) -> Case:
        """The case of that id.

        Raises:
            UnknownName: No case has it (the message lists a few that do).
        """
        for c in self.cases:
            if c.id == case_id:
                return c
        raise UnknownName("case", case_id, [c.id for c in self.cases])


def load_sweep(name_or_path: str | os.PathLike[str]) -> SweepSpec:
    """A sweep from a TOML file or a shipped sweep's name (``"robustness"``).

    Raises:
        FileFormatError: The file is missing or not valid TOML.
        ProblemError: A key is unknown, of the wrong type or out of range (its dotted name
            and what is allowed).
    """
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SWEEPS_DIR / f"{path.name}.toml"
    try:
        raw = path.read_bytes()
    except OSError as exc:
        shipped = sorted(p.stem for p in SWEEPS_DIR.glob("*.toml"))
        raise FileFormatError(path, f"cannot read it ({exc.strerror}); shipped sweeps: "
                              f"{', '.join(shipped)}") from None  # fmt: skip
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(path, f"malformed TOML: {exc}") from None
    return parse_sweep(data, path)


def parse_sweep(data: Mapping[str, Any], path: Any = "<sweep>") -> SweepSpec:
    """A :class:`SweepSpec` from the parsed TOML tables (see :func:`load_sweep`)."""
    unknown = sorted(set(data) - {"sweep", "grid", "random"})
    if unknown:
        raise ProblemError(path, unknown[0], "unknown table", "[sweep], [grid], [random]")
    settings = dict(_table(data, "sweep", path))
    for key, value in settings.items():
        if key not in _SETTINGS:
            raise ProblemError(path, f"sweep.{key}", "unknown key", ", ".join(_SETTINGS))
        kind, text = _SETTINGS[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ProblemError(path, f"sweep.{key}", f"got {value!r}", text)
    techniques = tuple(settings.pop("techniques", ()))
    if not techniques:
        raise ProblemError(path, "sweep.techniques", "missing or empty",
                           f"a list of techniques ({', '.join(TECHNIQUES)})")  # fmt: skip
    for t in techniques:
        if t not in TECHNIQUES:
            raise ProblemError(path, "sweep.techniques", f"unknown technique {t!r}",
                               ", ".join(TECHNIQUES))  # fmt: skip
    _check(path, "sweep.tissue", settings.get("tissue", "surface") in TISSUES,
           settings.get("tissue"), " or ".join(TISSUES))  # fmt: skip
    if "duration" in settings:
        settings["duration"] = float(settings["duration"])
        _check(path, "sweep.duration", settings["duration"] > 0, settings["duration"], "> 0 s")
    min_time = float(settings.pop("min_time", 6.0))
    _check(path, "sweep.min_time", math.isfinite(min_time) and min_time > 0, min_time, "> 0 s")
    _check(path, "sweep.min_cycles", settings.get("min_cycles", 1) >= 1,
           settings.get("min_cycles"), ">= 1")  # fmt: skip
    _check(path, "sweep.knots", settings.get("knots", 10) >= 10, settings.get("knots"),
           ">= 10")  # fmt: skip
    _check(path, "sweep.solver", settings.get("solver", "ipopt") in ("ipopt", "fatrop"),
           settings.get("solver"), "'ipopt' or 'fatrop'")  # fmt: skip
    grid = _grid(_table(data, "grid", path), path)
    cases = [Case(t, dict(p)) for t in techniques for p in grid]
    if "random" in data:
        cases += _random(_table(data, "random", path), techniques, path)
    unique = list(dict.fromkeys(cases))  # a random draw may repeat a grid case
    return SweepSpec(
        name=str(settings.pop("name", Path(str(path)).stem)), techniques=techniques,
        cases=tuple(unique), min_time=min_time, source=str(path), **settings,
    )  # fmt: skip


def _table(data: Mapping[str, Any], name: str, path: Any) -> Mapping[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, Mapping):
        raise ProblemError(path, name, f"got {table!r}", "a table")
    return table


def _check(path: Any, key: str, ok: bool, value: Any, allowed: str) -> None:
    if not ok:
        raise ProblemError(path, key, f"got {value!r}", allowed)


def _value(path: Any, key: str, name: str, value: Any) -> Any:
    """A parameter's value, checked against its kind (:data:`PARAMETERS`)."""
    if name not in PARAMETERS:
        raise ProblemError(path, key, "unknown parameter", ", ".join(PARAMETERS))
    kind, text = PARAMETERS[name][1], PARAMETERS[name][2]
    if name == "fault" and isinstance(value, str) and value.strip():
        for spec in fault_specs(value):
            try:
                parse_fault(spec)  # a bad spec fails here, before anything runs
            except MassageOptError as exc:
                raise ProblemError(path, key, str(exc), text) from None
        return value.strip()
    if kind == "str" and isinstance(value, str) and value.strip():
        return value.strip()
    if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
        return int(value)
    if (kind == "float" and isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0):  # fmt: skip
        return float(value)
    raise ProblemError(path, key, f"got {value!r}", text)


def _grid(table: Mapping[str, Any], path: Any) -> list[dict[str, Any]]:
    """Every combination of the grid's values (one empty case without a grid)."""
    axes: list[list[tuple[str, Any]]] = []
    for name, values in table.items():
        values = values if isinstance(values, list) else [values]
        if not values:
            raise ProblemError(path, f"grid.{name}", "an empty list", "one value or more")
        axes.append([(name, _value(path, f"grid.{name}", name, v)) for v in values])
    return [_without_defaults(dict(combo)) for combo in itertools.product(*axes)]


def _random(table: Mapping[str, Any], techniques: tuple[str, ...], path: Any) -> list[Case]:
    """``n`` cases per technique, each parameter drawn from its range or choices with a
    generator seeded by ``seed`` (the same cases on every machine)."""
    table = dict(table)
    n, seed = table.pop("n", 0), table.pop("seed", 0)
    for key, value in (("n", n), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ProblemError(path, f"random.{key}", f"got {value!r}", "an integer >= 0")
    draws: dict[str, Any] = {}
    for name, spec in table.items():
        key = f"random.{name}"
        if not isinstance(spec, list) or not spec:
            raise ProblemError(path, key, f"got {spec!r}",
                               "[low, high] (uniform) or a list of choices")  # fmt: skip
        uniform = (len(spec) == 2 and PARAMETERS.get(name, ("", "str"))[1] != "str"
                   and all(isinstance(v, (int, float)) for v in spec))  # fmt: skip
        if uniform:
            low, high = (_value(path, key, name, v) for v in spec)
            if not low < high:
                raise ProblemError(path, key, f"got [{low}, {high}]", "low < high")
            draws[name] = ("uniform", float(low), float(high))
        else:
            draws[name] = ("choice", [_value(path, key, name, v) for v in spec])
    rng = np.random.default_rng(seed)
    cases = []
    for technique in techniques:
        for _ in range(n):
            params = {}
            for name, draw in draws.items():
                if draw[0] == "uniform":
                    params[name] = round(float(rng.uniform(draw[1], draw[2])), 4)
                else:
                    params[name] = draw[1][int(rng.integers(len(draw[1])))]
            cases.append(Case(technique, _without_defaults(params)))
    return cases


def _without_defaults(params: dict[str, Any]) -> dict[str, Any]:
    """Drop values that mean "as by default", so a case has one id however it is written."""
    defaults = {"fault": "none", "tissue_scale": 1.0, "tissue_region": "all", "seed": 0}
    out = {k: v for k, v in params.items() if defaults.get(k, object()) != v}
    if out.get("tissue_region") and "tissue_scale" not in out:
        out.pop("tissue_region")
    return dict(sorted(out.items()))


def fault_specs(text: str) -> list[str]:
    """The fault specs of a ``fault`` parameter (``;`` between them; ``none``: no fault)."""
    specs = [s.strip() for s in str(text).split(";") if s.strip()]
    return [] if specs == ["none"] else specs


def _digest(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


__all__ = ["PARAMETERS", "SWEEPS_DIR", "Case", "SweepSpec", "fault_specs", "load_sweep",
           "parse_sweep"]
