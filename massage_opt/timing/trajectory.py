"""A joint trajectory sampled at the controller period, its self-check and its file formats.

A :class:`Trajectory` is what a robot executes: joint positions, velocities and accelerations
at a uniform control period (the JAKA Zu7's ``servo_j`` streams one command every 8 ms, or a
multiple ``step_num x 8 ms``; JAKA SDK manual v2.1.7, docs/facts.md#zu7-arm), with the desired
contact force and a phase label per sample.

File formats (both load back to an equal object, see :meth:`Trajectory.equals`):

* CSV (the dialect of :mod:`massage_opt._csv`): header lines ``# key: <JSON value>`` with
  ``format``, ``version``, ``period`` [s], ``joint_names`` and ``meta``; then one header row
  and one row per sample with the columns ``t`` [s], ``q_<joint>`` [rad] for each joint,
  ``dq_<joint>`` [rad/s], ``ddq_<joint>`` [rad/s^2], ``f_d`` [N] (desired contact force, 0
  out of contact) and ``phase`` (a label such as ``approach``, ``technique``, ``retract``).
  Numbers are written with 17 significant digits, so a round trip is exact.
* JSON: one object with the keys ``format``, ``version``, ``period``, ``joint_names``,
  ``meta``, ``t``, ``q``, ``dq``, ``ddq`` (lists of rows), ``f_d`` and ``phase``.

Both are written atomically (temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt._csv import check_format, dumps, parse_csv, read_text, write_csv
from massage_opt._io import write_text_atomic
from massage_opt.errors import FileFormatError, InvalidInput, LimitViolation
from massage_opt.model.limits import JointLimits
from massage_opt.planner.plan import PlanInfo
from massage_opt.units import SERVO_PERIOD

FORMAT_NAME = "massage_opt.trajectory"
FORMAT_VERSION = 1

#: Quantities that :meth:`Trajectory.check` can report.
QUANTITIES = (
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "nan",
    "time",
    "period",
    "position jump",
    "velocity consistency",
    "acceleration consistency",
)


def validate_period(period: Any) -> float:
    """Return ``period`` [s] as a float, raising :class:`InvalidInput` unless it is a positive
    multiple of the 8 ms servo period (``step_num x 8 ms``)."""
    try:
        p = float(period)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(
            "period", period, "a positive multiple of the 8 ms servo period"
        ) from exc
    k = p / SERVO_PERIOD if math.isfinite(p) else float("nan")
    if not (math.isfinite(k) and round(k) >= 1 and abs(k - round(k)) < 1e-6):
        raise InvalidInput(
            "period",
            period,
            "a positive multiple of the 8 ms servo period (0.008, 0.016, 0.024... s), "
            "because servo_j streams one command per step_num x 8 ms",
        )
    return round(k) * SERVO_PERIOD


@dataclass(frozen=True)
class Violation:
    """One sample of a trajectory that breaks a limit or a consistency rule.

    Attributes:
        sample: Sample index (for jerk and jumps: the first sample of the interval).
        time: Time of that sample [s] (NaN if the time itself is broken).
        joint: Joint name, or ``""`` for whole-sample rules (time, period).
        quantity: One of :data:`QUANTITIES`.
        value: The offending value (in the unit of the quantity; for a position bound the
            position [rad], for a derivative its signed value).
        limit: The limit it broke (for positions, the bound that was crossed).
    """

    sample: int
    time: float
    joint: str
    quantity: str
    value: float
    limit: float

    def __str__(self) -> str:
        who = f" {self.joint}" if self.joint else ""
        return (
            f"sample {self.sample} (t={self.time:.3f} s){who} {self.quantity}: "
            f"{self.value:.6g} exceeds limit {self.limit:.6g}"
        )


@dataclass
class TrajectoryCheck:
    """Result of :meth:`Trajectory.check`.

    Attributes:
        ok: True when nothing is violated.
        violations: Violations found, in order of quantity then sample (at most
            ``max_violations`` are kept; ``n_violations`` counts all of them).
        n_violations: Total number of violations.
        n_samples: Number of samples checked.
        tol: Relative tolerance used [-]: a derivative ``x`` passes if
            ``|x| <= limit * (1 + tol)``; a position passes if it is within
            ``tol * (upper - lower)`` of its bounds.
        max_ratio: Largest ``|value| / limit`` per quantity over all joints and samples
            (velocity, acceleration, jerk) [-].
        checked_jerk: Whether jerk was checked.
    """

    ok: bool
    violations: list[Violation]
    n_violations: int
    n_samples: int
    tol: float
    max_ratio: dict[str, float] = field(default_factory=dict)
    checked_jerk: bool = True

    def summary(self) -> str:
        """One line: pass/fail, counts and the worst ratios."""
        ratios = ", ".join(f"{k} {v:.3f}" for k, v in self.max_ratio.items())
        state = "ok" if self.ok else f"{self.n_violations} violation(s)"
        return f"{state} over {self.n_samples} samples (tol {self.tol:g}); max |x|/limit: {ratios}"

    def raise_if_failed(self) -> None:
        """Raise :class:`LimitViolation` for the first violation, if any."""
        if not self.ok:
            v = self.violations[0]
            name = f"{v.joint} {v.quantity}".strip()
            raise LimitViolation(name, v.value, v.limit, f"sample {v.sample}, t={v.time:.3f} s")


@dataclass(eq=False)
class Trajectory:
    """Joint trajectory sampled at a uniform control period.

    Attributes:
        t: Sample times (K,) [s], starting at 0.
        q: Joint positions (K, n) [rad].
        dq: Joint velocities (K, n) [rad/s].
        ddq: Joint accelerations (K, n) [rad/s^2].
        f_d: Desired contact force (K,) [N]; 0 where the tool is not in contact.
        phase: Phase label per sample (K,) (``"approach"``, ``"technique"``, ``"retract"``,
            ``"hold"``...), without commas, quotes or line breaks.
        period: Control period [s] (a multiple of 8 ms).
        joint_names: Names of the n joints.
        meta: JSON-serializable diagnostics (timing, session, checks).
        info: What the trajectory is for (technique, tool, region: the plan's
            :class:`~massage_opt.planner.plan.PlanInfo`), None for a bare joint path.

    Construction checks shapes and types only; NaN values are allowed so that
    :meth:`check` can report them (a loaded file with NaN is reported, not hidden).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    f_d: np.ndarray
    phase: np.ndarray
    period: float
    joint_names: tuple[str, ...]
    meta: dict = field(default_factory=dict)
    info: PlanInfo | None = None

    def __post_init__(self) -> None:
        self.t = _float_array("t", self.t, 1)
        k = len(self.t)
        if k == 0:
            raise InvalidInput("t", "empty", "at least one sample")
        self.q = _float_array("q", self.q, 2)
        n = self.q.shape[1]
        for name in ("q", "dq", "ddq"):
            arr = _float_array(name, getattr(self, name), 2)
            if arr.shape != (k, n):
                raise InvalidInput(name, f"array of shape {arr.shape}", f"shape ({k}, {n})")
            setattr(self, name, arr)
        self.f_d = _float_array("f_d", self.f_d, 1)
        if self.f_d.shape != (k,):
            raise InvalidInput("f_d", f"array of shape {self.f_d.shape}", f"shape ({k},)")
        phase = np.asarray(self.phase, dtype=object)
        if phase.shape != (k,):
            raise InvalidInput("phase", f"array of shape {phase.shape}", f"shape ({k},)")
        labels = [str(p) for p in phase]
        bad = [p for p in set(labels) if not p or any(c in p for c in ',"\n\r#')]
        if bad:
            raise InvalidInput("phase", bad[0], 'non-empty labels without , " # or line breaks')
        self.phase = np.array(labels, dtype=object)
        try:
            self.period = float(self.period)
        except (TypeError, ValueError) as exc:
            raise InvalidInput("period", self.period, "a number of seconds") from exc
        names = tuple(str(j) for j in self.joint_names)
        if len(names) != n:
            raise InvalidInput("joint_names", names, f"{n} joint names")
        self.joint_names = names
        if not isinstance(self.meta, dict):
            raise InvalidInput("meta", self.meta, "a dict")
        if self.info is not None and not isinstance(self.info, PlanInfo):
            raise InvalidInput("info", type(self.info).__name__, "a PlanInfo or None")

    # -- shape helpers ----------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return len(self.t)

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t[-1])

    def phase_mask(self, label: str) -> np.ndarray:
        """Boolean mask (K,) of the samples with phase ``label``."""
        return self.phase == label

    def phases(self) -> list[tuple[str, int, int]]:
        """Runs of equal phase labels as ``(label, first_sample, last_sample + 1)``."""
        runs: list[tuple[str, int, int]] = []
        start = 0
        for i in range(1, self.n_samples + 1):
            if i == self.n_samples or self.phase[i] != self.phase[start]:
                runs.append((str(self.phase[start]), start, i))
                start = i
        return runs

    # -- checks -----------------------------------------------------------------------------
    def check(
        self,
        limits: JointLimits,
        tol: float = 1e-6,
        *,
        jerk: bool = True,
        max_violations: int = 10_000,
    ) -> TrajectoryCheck:
        """Check every sample against ``limits`` and the sampling rules.

        Rules (with ``T`` the period [s] and ``tol`` the relative tolerance [-]):

        * no NaN/inf (``nan``); ``t[0] == 0`` and strictly increasing time (``time``);
          uniform spacing equal to ``period`` within 1e-9 s, and ``period`` a multiple
          of 8 ms (``period``);
        * position within ``[lower, upper]`` widened by ``tol * (upper - lower)``;
        * ``|dq| <= velocity (1 + tol)``, ``|ddq| <= acceleration (1 + tol)``;
        * jerk from finite differences ``(ddq[k+1] - ddq[k]) / T`` within
          ``jerk (1 + tol)`` (skip with ``jerk=False``, e.g. for an unsmoothed TOPPRA output);
        * continuity: ``|q[k+1] - q[k]| <= velocity T (1 + tol)`` (``position jump``);
          the velocities must integrate to the positions,
          ``|q[k+1] - q[k] - T (dq[k] + dq[k+1]) / 2| <= acceleration T^2 / 4 (1 + tol) + 1e-9``
          (``velocity consistency``), and likewise the accelerations to the velocities with
          the jerk limit (``acceleration consistency``, only when ``jerk``). These bounds are
          the trapezoid-rule error bounds, so a physically possible trajectory always
          passes them.

        Args:
            limits: Joint limits of the robot (same number of joints).
            tol: Relative tolerance [-] (default 1e-6: the numerical noise of the solvers).
            jerk: Also check jerk and acceleration consistency.
            max_violations: Keep at most this many violations (all are counted).

        Returns:
            A :class:`TrajectoryCheck`.

        Raises:
            InvalidInput: Fewer than two samples (no rate can be checked), or bad limits.
        """
        if self.n_samples < 2:
            raise InvalidInput("trajectory", f"{self.n_samples} sample(s)",
                               "2 samples or more: its rates need two")  # fmt: skip
        if not isinstance(limits, JointLimits):
            raise InvalidInput("limits", type(limits).__name__, "a JointLimits")
        if limits.n != self.n_joints:
            raise InvalidInput("limits", f"{limits.n} joints", f"{self.n_joints} joints")
        tol = float(tol)
        if not (math.isfinite(tol) and tol >= 0):
            raise InvalidInput("tol", tol, "a finite relative tolerance >= 0")
        found: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        names = np.array(self.joint_names + ("",), dtype=object)
        K, n, T = self.n_samples, self.n_joints, self.period

        def add(quantity: str, mask: np.ndarray, values: np.ndarray, lim: np.ndarray) -> None:
            if mask.ndim == 1:  # whole-sample rule: joint "" (index n)
                idx = np.flatnonzero(mask)
                found.append((quantity, idx, np.full(len(idx), n), values[idx], lim[idx]))
            else:
                ks, js = np.nonzero(mask)
                found.append((quantity, ks, js, values[ks, js], lim[ks, js]))

        # a value near the float range (1e308) overflows a difference: ±inf, a violation
        with np.errstate(invalid="ignore", over="ignore"):
            for name in ("q", "dq", "ddq"):
                arr = getattr(self, name)
                add("nan", ~np.isfinite(arr), arr, np.zeros_like(arr))
            for arr in (self.t, self.f_d):
                add("nan", ~np.isfinite(arr), arr, np.zeros_like(arr))
            dt = np.diff(self.t)
            bad_t = np.zeros(K, bool)
            bad_t[0] = self.t[0] != 0
            bad_t[1:] = ~(dt > 0)
            add("time", bad_t, self.t, np.r_[0.0, self.t[:-1]])
            try:
                validate_period(T)
                bad_period = np.zeros(K, bool)
                bad_period[1:] = np.abs(dt - T) > 1e-9
                add("period", bad_period, np.r_[T, dt], np.full(K, T))
            except InvalidInput:
                add("period", np.arange(K) == 0, np.full(K, T), np.full(K, SERVO_PERIOD))
                T = float(np.median(dt)) if K > 1 and np.all(dt > 0) else SERVO_PERIOD

            span = (limits.upper - limits.lower) * tol
            lo = np.broadcast_to(limits.lower, (K, n))
            hi = np.broadcast_to(limits.upper, (K, n))
            add("position", self.q < lo - span, self.q, lo)
            add("position", self.q > hi + span, self.q, hi)
            ratio: dict[str, float] = {}
            vmax = np.broadcast_to(limits.velocity, (K, n))
            amax = np.broadcast_to(limits.acceleration, (K, n))
            add("velocity", np.abs(self.dq) > vmax * (1 + tol), self.dq, vmax)
            add("acceleration", np.abs(self.ddq) > amax * (1 + tol), self.ddq, amax)
            ratio["velocity"] = _max_ratio(self.dq, limits.velocity)
            ratio["acceleration"] = _max_ratio(self.ddq, limits.acceleration)
            if K > 1:
                dq_ = np.diff(self.q, axis=0)
                v1 = np.broadcast_to(limits.velocity * T * (1 + tol), (K - 1, n))
                add("position jump", np.abs(dq_) > v1, dq_, v1)
                err = dq_ - 0.5 * T * (self.dq[1:] + self.dq[:-1])
                b = np.broadcast_to(limits.acceleration * T**2 / 4 * (1 + tol) + 1e-9, err.shape)
                add("velocity consistency", np.abs(err) > b, err, b)
                if jerk:
                    jrk = np.diff(self.ddq, axis=0) / T
                    jmax = np.broadcast_to(limits.jerk, (K - 1, n))
                    add("jerk", np.abs(jrk) > jmax * (1 + tol), jrk, jmax)
                    ratio["jerk"] = _max_ratio(jrk, limits.jerk)
                    err = np.diff(self.dq, axis=0) - 0.5 * T * (self.ddq[1:] + self.ddq[:-1])
                    b = np.broadcast_to(limits.jerk * T**2 / 4 * (1 + tol) + 1e-9, err.shape)
                    add("acceleration consistency", np.abs(err) > b, err, b)

        violations: list[Violation] = []
        total = 0
        for quantity, ks, js, values, lims in found:
            total += len(ks)
            for k, j, v, lim in zip(ks, js, values, lims, strict=True):
                if len(violations) >= max_violations:
                    break
                tk = float(self.t[k]) if np.isfinite(self.t[k]) else float("nan")
                violations.append(
                    Violation(int(k), tk, str(names[j]), quantity, float(v), float(lim))
                )
        return TrajectoryCheck(
            ok=total == 0,
            violations=violations,
            n_violations=total,
            n_samples=K,
            tol=tol,
            max_ratio=ratio,
            checked_jerk=jerk,
        )

    # -- comparison -------------------------------------------------------------------------
    def equals(self, other: object, *, rtol: float = 0.0, atol: float = 0.0) -> bool:
        """True if ``other`` is a Trajectory with the same names, period, labels, metadata and
        arrays equal within ``rtol``/``atol`` (NaN equal to NaN). The defaults demand exact
        equality, which a CSV or JSON round trip meets."""
        if not isinstance(other, Trajectory):
            return False
        if (
            self.joint_names != other.joint_names
            or self.period != other.period
            or self.meta != other.meta
            or self.info != other.info
            or self.q.shape != other.q.shape
            or list(self.phase) != list(other.phase)
        ):
            return False
        return all(
            np.allclose(getattr(self, a), getattr(other, a), rtol=rtol, atol=atol, equal_nan=True)
            for a in ("t", "q", "dq", "ddq", "f_d")
        )

    def allclose(self, other: object, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
        """:meth:`equals` with a numerical tolerance."""
        return self.equals(other, rtol=rtol, atol=atol)

    # -- files ------------------------------------------------------------------------------
    def columns(self) -> list[str]:
        """CSV column names: ``t, q_<joint>..., dq_<joint>..., ddq_<joint>..., f_d, phase``."""
        return _columns(self.joint_names)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the trajectory as CSV (format in the module docstring), atomically.

        Returns:
            The path written.
        """
        header = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "period": self.period,
            "joint_names": list(self.joint_names),
            "meta": self.meta,
            **({"info": self.info.as_dict()} if self.info is not None else {}),
        }
        body = np.column_stack([self.t, self.q, self.dq, self.ddq, self.f_d])
        rows = (
            [_num(x) for x in row] + [label] for row, label in zip(body, self.phase, strict=True)
        )
        return write_csv(path, header, self.columns(), rows)

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write the trajectory as JSON (format in the module docstring), atomically.

        Returns:
            The path written.
        """
        doc = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "period": self.period,
            "joint_names": list(self.joint_names),
            "meta": self.meta,
            **({"info": self.info.as_dict()} if self.info is not None else {}),
            "t": self.t.tolist(),
            "q": self.q.tolist(),
            "dq": self.dq.tolist(),
            "ddq": self.ddq.tolist(),
            "f_d": self.f_d.tolist(),
            "phase": [str(p) for p in self.phase],
        }
        return _atomic_write(path, _dumps(doc) + "\n")


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    """Load a trajectory written by :meth:`Trajectory.to_csv` or :meth:`Trajectory.to_json`.

    The format is chosen by the suffix (``.csv``/``.json``), or by the first character for
    other names.

    Raises:
        FileFormatError: The file is missing, unreadable or malformed; the message names the
            problem (line, column, key).
    """
    p = Path(path)
    text = read_text(p)
    is_json = p.suffix.lower() == ".json" or (
        p.suffix.lower() != ".csv" and text.lstrip().startswith("{")
    )
    try:
        return _parse_json(p, text) if is_json else _parse_csv(p, text)
    except InvalidInput as exc:
        raise FileFormatError(p, f"inconsistent content: {exc}") from exc


def hold(q: np.ndarray, like: Trajectory, samples: int | None = None,
         phase: str = "idle", f_d: float = 0.0) -> Trajectory:  # fmt: skip
    """Joint positions ``q`` [rad] held at rest for ``samples`` control periods (default:
    as long as ``like``), at ``like``'s period and joints, with the desired force ``f_d``
    [N] (an idle arm's trajectory, or a tool resting on the body)."""
    samples = like.n_samples if samples is None else int(samples)
    n = like.n_joints
    return Trajectory(
        t=np.arange(samples) * like.period,
        q=np.tile(q, (samples, 1)),
        dq=np.zeros((samples, n)),
        ddq=np.zeros((samples, n)),
        f_d=np.full(samples, float(f_d)),
        phase=np.array([phase] * samples, dtype=object),
        period=like.period,
        joint_names=like.joint_names,
        meta={},
        info=like.info,
    )


def concatenate(parts: list[Trajectory], *, meta: dict | None = None) -> Trajectory:
    """Join trajectories end to start into one, re-timed from 0.

    Each part after the first must start in the state (q, dq, ddq) where the previous one
    ended; that shared sample is kept once (with the label of the later part).

    Args:
        parts: Trajectories with the same joints and period.
        meta: Metadata of the result (default: the first part's).

    Raises:
        InvalidInput: No parts, different joints or periods, or a state jump between parts
            (more than 1e-9 in any of q [rad], dq [rad/s], ddq [rad/s^2]).
    """
    if not parts:
        raise InvalidInput("parts", [], "at least one trajectory")
    first = parts[0]
    for i, part in enumerate(parts[1:], start=1):
        if part.joint_names != first.joint_names or part.period != first.period:
            raise InvalidInput(f"parts[{i}]", "other joints or period", "the same as parts[0]")
        prev = parts[i - 1]
        for a in ("q", "dq", "ddq"):
            gap = float(np.max(np.abs(getattr(prev, a)[-1] - getattr(part, a)[0])))
            if not gap <= 1e-9:
                raise InvalidInput(
                    f"parts[{i}]", f"{a} jumps by {gap:.3g} at the join", "a continuous state"
                )
    # the join sample is kept once, from the later part, so a phase starts at its own state
    cut = [p for p in parts[:-1]]
    last = parts[-1]
    q = np.vstack([p.q[:-1] for p in cut] + [last.q])
    dq = np.vstack([p.dq[:-1] for p in cut] + [last.dq])
    ddq = np.vstack([p.ddq[:-1] for p in cut] + [last.ddq])
    f_d = np.concatenate([p.f_d[:-1] for p in cut] + [last.f_d])
    phase = np.concatenate([p.phase[:-1] for p in cut] + [last.phase])
    t = np.arange(len(q)) * first.period
    return Trajectory(
        t=t,
        q=q,
        dq=dq,
        ddq=ddq,
        f_d=f_d,
        phase=phase,
        period=first.period,
        joint_names=first.joint_names,
        meta=dict(first.meta if meta is None else meta),
        info=next((part.info for part in parts if part.info is not None), None),
    )


# -- helpers ------------------------------------------------------------------------------
def _float_array(name: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, "an array of numbers") from exc
    if arr.ndim != ndim:
        raise InvalidInput(name, f"array with {arr.ndim} dimension(s)", f"{ndim} dimension(s)")
    return arr


def _max_ratio(values: np.ndarray, limit: np.ndarray) -> float:
    if values.size == 0:
        return 0.0
    with np.errstate(invalid="ignore"):
        r = np.abs(values) / limit
    return float(np.nanmax(r)) if np.any(np.isfinite(r)) else float("nan")


def _num(x: float) -> str:
    return repr(float(x))  # shortest repr that round-trips exactly (nan, inf included)


def _dumps(value: Any) -> str:
    return dumps(value, "meta")


def _atomic_write(path: str | os.PathLike, text: str) -> Path:
    # the atomic writer creates a missing folder (and removes it again if the write fails)
    return write_text_atomic(Path(path), text)


def _check_header(p: Path, header: dict[str, Any]) -> tuple[float, tuple[str, ...], dict]:
    check_format(p, header, FORMAT_NAME, FORMAT_VERSION, "trajectory")
    for key in ("period", "joint_names", "meta"):
        if key not in header:
            raise FileFormatError(p, f"missing header key {key!r}")
    period = header["period"]
    if not isinstance(period, (int, float)) or isinstance(period, bool):
        raise FileFormatError(p, f"period {period!r} is not a number")
    names = header["joint_names"]
    if not isinstance(names, list) or not names or not all(isinstance(j, str) for j in names):
        raise FileFormatError(p, "joint_names must be a non-empty list of strings")
    if not isinstance(header["meta"], dict):
        raise FileFormatError(p, "meta must be a JSON object")
    return float(period), tuple(names), header["meta"]


def _columns(names: tuple[str, ...]) -> list[str]:
    cols = ["t"] + [f"{pre}_{j}" for pre in ("q", "dq", "ddq") for j in names]
    return cols + ["f_d", "phase"]


def _parse_csv(p: Path, text: str) -> Trajectory:
    table = parse_csv(p, text, check_header=lambda tab: _check_header(p, tab.header))
    period, names, meta = _check_header(p, table.header)
    n = len(names)
    expected = _columns(names)
    table.expect_columns(expected, "t, q_<joint>..., dq_<joint>..., ddq_<joint>..., f_d, phase")
    if not table.body:
        raise FileFormatError(p, "no samples")
    values = table.floats(expected[:-1])
    labels = table.strings("phase")
    return Trajectory(
        t=values[:, 0],
        q=values[:, 1 : 1 + n],
        dq=values[:, 1 + n : 1 + 2 * n],
        ddq=values[:, 1 + 2 * n : 1 + 3 * n],
        f_d=values[:, 1 + 3 * n],
        phase=np.array(labels, dtype=object),
        period=period,
        joint_names=names,
        meta=meta,
        info=_info(p, table.header),
    )


def _info(p: Path, header: dict[str, Any]) -> PlanInfo | None:
    """The header's ``info`` (absent in files of bare paths)."""
    if header.get("info") is None:
        return None
    try:
        return PlanInfo.from_dict(header["info"])
    except (InvalidInput, AttributeError) as exc:
        raise FileFormatError(p, f"malformed info: {exc}") from None


def _parse_json(p: Path, text: str) -> Trajectory:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(p, f"not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(doc, dict):
        raise FileFormatError(p, "top level is not a JSON object")
    period, names, meta = _check_header(p, doc)
    n = len(names)
    for key in ("t", "q", "dq", "ddq", "f_d", "phase"):
        if key not in doc:
            raise FileFormatError(p, f"missing key {key!r}")
    arrays = {}
    for key in ("t", "q", "dq", "ddq", "f_d"):
        try:
            arr = np.array(doc[key], dtype=float)
        except (TypeError, ValueError) as exc:
            raise FileFormatError(p, f"{key!r} is not an array of numbers") from exc
        want = 1 if key in ("t", "f_d") else 2
        if arr.ndim != want or (want == 2 and arr.shape[1] != n):
            shape = "(K,)" if want == 1 else f"(K, {n})"
            raise FileFormatError(p, f"{key!r} has shape {arr.shape}, expected {shape}")
        arrays[key] = arr
    phase = doc["phase"]
    if not isinstance(phase, list) or not all(isinstance(x, str) for x in phase):
        raise FileFormatError(p, "'phase' must be a list of strings")
    return Trajectory(
        phase=np.array(phase, dtype=object),
        period=period,
        joint_names=names,
        meta=meta,
        info=_info(p, doc),
        **arrays,
    )


__all__ = [
    "QUANTITIES",
    "SERVO_PERIOD",
    "Trajectory",
    "TrajectoryCheck",
    "Violation",
    "concatenate",
    "hold",
    "load_trajectory",
    "validate_period",
]
