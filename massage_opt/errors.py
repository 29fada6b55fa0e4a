"""Exceptions of massage_opt: one root, specific subclasses that carry the offending values.

Every error a user can trigger with bad input or an impossible request is a subclass of
:class:`MassageOptError`, so ``except MassageOptError`` catches all of them, and each
subclass keeps the values that caused it as attributes (for programs) and says in its
message what was wrong and what would work (for people).

Subclasses also inherit from the matching built-in (``ValueError``, ``KeyError``...)
where one fits, so generic code that catches those keeps working.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class MassageOptError(Exception):
    """Root of every exception raised by massage_opt."""


class InvalidInput(MassageOptError, ValueError):
    """A value handed to the library is malformed: NaN, wrong shape, wrong sign...

    Attributes:
        name: Name of the argument or field.
        value: The offending value (or a short description of it).
        expected: What would have been accepted.
    """

    def __init__(self, name: str, value: Any, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        super().__init__(f"{name}={_short(value)} is invalid: expected {expected}")


class UnknownName(MassageOptError, KeyError):
    """A name (technique, frame, region, arm, solver...) that the library does not know.

    Attributes:
        kind: What sort of name it is, e.g. ``"frame"``.
        name: The unknown name.
        known: The names that would have worked.
    """

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        super().__init__(f"unknown {kind} {name!r}; known: {', '.join(self.known)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0])


class UnknownFrame(UnknownName):
    """A frame name that is not in the robot model."""

    def __init__(self, name: str, known: Iterable[str]) -> None:
        super().__init__("frame", name, known)


class UnknownTechnique(UnknownName):
    """A massage technique the library has no model for."""

    def __init__(self, name: str, known: Iterable[str]) -> None:
        super().__init__("technique", name, known)


class ConfigurationError(InvalidInput):
    """A joint configuration (or velocity...) of the wrong shape or with NaN/inf."""


class LimitViolation(MassageOptError, ValueError):
    """A value exceeds a limit (joint, force, speed...).

    Attributes:
        quantity: What is limited, e.g. ``"joint_3 velocity"``.
        value: The value found.
        limit: The limit it broke.
        where: Optional location (sample index, time) of the violation.
    """

    def __init__(self, quantity: str, value: float, limit: float, where: str = "") -> None:
        self.quantity = quantity
        self.value = value
        self.limit = limit
        self.where = where
        at = f" at {where}" if where else ""
        super().__init__(f"{quantity} = {value:.6g} exceeds its limit {limit:.6g}{at}")


class UnreachablePose(MassageOptError, ValueError):
    """Inverse kinematics found no configuration for a pose within the joint limits.

    Attributes:
        frame: The tool frame.
        position_error: Remaining position error [m].
        rotation_error: Remaining rotation error [rad].
    """

    def __init__(self, frame: str, position_error: float, rotation_error: float) -> None:
        self.frame = frame
        self.position_error = position_error
        self.rotation_error = rotation_error
        super().__init__(
            f"pose of frame {frame!r} is out of reach within the joint limits: best residual "
            f"{position_error * 1e3:.2f} mm, {rotation_error:.3g} rad; move the target closer "
            f"to the base or relax its orientation"
        )


class InfeasibleTechnique(MassageOptError, ValueError):
    """A technique's requested timing/amplitude cannot be met within the arm's limits.

    Attributes:
        technique: Technique name.
        requested: The request, e.g. ``{"frequency": 2.79, "amplitude": 0.165}``.
        achievable: What the arm can do, e.g. the fastest feasible frequency at the
            requested amplitude and the largest amplitude at the requested frequency.
        knots: N of the feasibility OCPs that found the achievable values (None if not
            from an OCP).
        status: Solver status behind each achievable value, e.g.
            ``{"frequency": "Solve_Succeeded", "amplitude": "Solve_Succeeded"}``.
    """

    def __init__(
        self,
        technique: str,
        requested: dict[str, float],
        achievable: dict[str, float],
        *,
        knots: int | None = None,
        status: dict[str, str] | None = None,
    ) -> None:
        self.technique = technique
        self.requested = dict(requested)
        self.achievable = dict(achievable)
        self.knots = knots
        self.status = dict(status or {})
        req = ", ".join(f"{k}={v:.4g}" for k, v in self.requested.items())
        ach = ", ".join(f"{k}={v:.4g}" for k, v in self.achievable.items())
        how = f" (feasibility OCPs, N={knots}: {', '.join(self.status.values())})" if knots else ""
        super().__init__(
            f"{technique}: requested {req} is infeasible within the arm's limits; "
            f"achievable: {ach}{how}; accept the nearest feasible motion with "
            f"accept_nearest=True (CLI: --accept-nearest)"
        )


class SolverFailure(MassageOptError, RuntimeError):
    """A numerical solver (OCP, TOPPRA, Ruckig) did not return a usable solution."""

    def __init__(self, solver: str, status: str, hint: str = "") -> None:
        self.solver = solver
        self.status = status
        super().__init__(f"{solver} failed with status {status!r}" + (f"; {hint}" if hint else ""))


class InexactTiming(MassageOptError, ValueError):
    """A timed plan cannot be followed with its own timing within the joint limits.

    Attributes:
        plan_duration: The plan's duration [s].
        duration: The duration of the motion the limits allow on this reference [s].
        max_lag: Largest joint-space distance from the plan's timing [rad].
    """

    def __init__(self, plan_duration: float, duration: float, max_lag: float) -> None:
        self.plan_duration = plan_duration
        self.duration = duration
        self.max_lag = max_lag
        super().__init__(
            f"the plan's timing ({plan_duration:.4g} s) cannot be followed within the joint "
            f"limits: jerk-limited tracking lags up to {max_lag:.3g} rad and lasts "
            f"{duration:.4g} s; plan against these limits (plan() does), retime with "
            f"method='toppra', or pass allow_stretch=True to accept the stretched motion"
        )


class FileFormatError(MassageOptError, ValueError):
    """A file (recording, problem, trajectory) is malformed.

    Attributes:
        path: The file.
        problem: What is wrong with it.
    """

    def __init__(self, path: Any, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class OutputError(MassageOptError, OSError):
    """An output file cannot be written: read-only or full disk, a folder in its place, a
    file where its folder should be, a format nobody can write.

    Attributes:
        path: The file that was to be written.
        problem: What is wrong, e.g. ``"no space left on the device of /data"``.
        hint: What would work, e.g. ``"free some space or write elsewhere"``.
        errno: The OS error number behind it (``None`` if no OS call failed).
    """

    def __init__(self, path: Any, problem: str, hint: str = "", errno: int | None = None) -> None:
        self.path = str(path)
        self.problem = problem
        self.hint = hint
        super().__init__(f"cannot write {self.path}: {problem}" + (f"; {hint}" if hint else ""))
        self.errno = errno  # after OSError.__init__, which resets it


class DisplayUnavailable(MassageOptError, RuntimeError):
    """A GUI was asked for but there is no display to open it on (PyBullet would exit(1)).

    Attributes:
        display: The ``DISPLAY`` value tried (``""`` if unset).
        hint: What would work.
    """

    def __init__(self, display: str, hint: str) -> None:
        self.display = display
        self.hint = hint
        what = f"cannot open the display {display!r}" if display else "DISPLAY is not set"
        super().__init__(f"the PyBullet GUI needs a display but {what}; {hint}")


class SafetyViolation(MassageOptError):
    """A plan or a command would exceed a safety limit (force, pressure, speed)."""


class RegionLimitExceeded(SafetyViolation, ValueError):
    """A plan asks a body region for more than its safety limit allows.

    Attributes:
        region: Body region name (under the tool).
        limit: The limit there (after margins and the patient's limit).
        requested: The peak value the plan asks for.
        where: Optional location (sample index, time).
    """

    quantity = "value"
    unit = ""
    hint = ""

    def __init__(self, region: str, limit: float, requested: float, where: str = "") -> None:
        self.region = region
        self.limit = limit
        self.requested = requested
        self.where = where
        at = f" at {where}" if where else ""
        super().__init__(
            f"{self.quantity} {requested:.4g} {self.unit} on region {region!r} exceeds its "
            f"safety limit {limit:.4g} {self.unit}{at}; {self.hint}"
        )


class ForceLimitExceeded(RegionLimitExceeded):
    """Desired contact force beyond a region's limit (ISO/TS 15066 Annex A) [N]."""

    quantity, unit = "desired force", "N"
    hint = "lower the force or pick a region/tool that allows it"


class SpeedLimitExceeded(RegionLimitExceeded):
    """Tool speed near the body beyond the safety limit [m/s]."""

    quantity, unit = "tool speed", "m/s"
    hint = "slow the motion (longer duration) or raise the clearance"


class CollisionError(SafetyViolation, ValueError):
    """Two bodies come closer than the least allowed distance: the arms' links and hands,
    an arm and the table, an arm and the patient outside the tool's contact.

    Attributes:
        pair: The two geometries, e.g. ``("left/Link_5", "right/fist")``.
        distance: Their distance [m] (negative: penetration depth).
        minimum: The least allowed distance [m].
        where: Optional location (time or sample), e.g. ``"at t=0.344 s"``.
    """

    def __init__(self, pair: tuple[str, str], distance: float, minimum: float,
                 where: str = "") -> None:  # fmt: skip
        self.pair = (str(pair[0]), str(pair[1]))
        self.distance = float(distance)
        self.minimum = float(minimum)
        self.where = where
        at = f" {where}" if where else ""
        gap = (f"are {100 * self.distance:.1f} cm apart" if self.distance >= 0
               else f"overlap by {-100 * self.distance:.1f} cm")  # fmt: skip
        super().__init__(
            f"{self.pair[0]} and {self.pair[1]} {gap}{at}, less than the minimum "
            f"{100 * self.minimum:.1f} cm; move the arms' bases apart, plan the arms with the "
            "distance constraints, or lower min_distance"
        )


class ProblemError(FileFormatError):
    """A problem file has an unknown key, a value of the wrong type or out of range.

    Attributes:
        key: Dotted key, e.g. ``"solver.knots"``.
        allowed: What would have been accepted, e.g. ``"an integer in [10, 2000]"``.
    """

    def __init__(self, path: Any, key: str, problem: str, allowed: str = "") -> None:
        self.key = key
        self.allowed = allowed
        super().__init__(path, f"{key}: {problem}" + (f"; allowed: {allowed}" if allowed else ""))


def _short(value: Any, width: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


__all__ = [
    "CollisionError",
    "ConfigurationError",
    "DisplayUnavailable",
    "FileFormatError",
    "ForceLimitExceeded",
    "InexactTiming",
    "InfeasibleTechnique",
    "InvalidInput",
    "LimitViolation",
    "MassageOptError",
    "OutputError",
    "ProblemError",
    "RegionLimitExceeded",
    "SafetyViolation",
    "SolverFailure",
    "SpeedLimitExceeded",
    "UnknownFrame",
    "UnknownName",
    "UnknownTechnique",
    "UnreachablePose",
]
