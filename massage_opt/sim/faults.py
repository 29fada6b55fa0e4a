"""Fault injection for simulated runs: the patient, the sensor or the plan misbehaves.

Each fault is a small object with ``apply(world, t)``, which :func:`massage_opt.sim.run.
simulate` calls once per control period (before the watchdog's check). A fault switches on
at ``at`` [s] and, when it has a ``duration`` [s], off again after it. It acts only through
the part of the world it models, through the World's own controls, so the same faults can
drive any World; a corrupted reference is a fault of the plan, not of the world:

* ``world.set_region_stiffness(region, factor)`` -- :class:`StiffnessStep`
* ``world.shift_body(offset)`` (absolute offset [m]) -- :class:`BodyShift`
* ``world.remove_contact()`` -- :class:`ContactLost`
* ``world.wrist.dropout(on)`` / ``.noise_scale`` / ``.freeze(on)`` -- :class:`SensorDropout`,
  :class:`SensorNoise`, :class:`FrozenSensor`
* the desired force the controller is given (a :class:`ReferenceFault`, which the loop asks
  each period) -- :class:`DesiredForceSpike`

Expected outcomes (tests/test_faults.py): the contact force stays within the region's
limit, a protective stop follows within a stated number of control periods where the
fault is dangerous, no NaN reaches a command, and the run log holds the event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, UnknownName


@dataclass
class Fault:
    """Base class: a fault active from ``at`` for ``duration`` (None: to the end).

    Attributes:
        at: Onset [s] (simulation time).
        duration: How long it lasts [s], or None.
        started: Whether the onset has been applied.
        ended: Whether it has been switched off.
    """

    at: float
    duration: float | None = None
    started: bool = field(default=False, init=False)
    ended: bool = field(default=False, init=False)

    name: ClassVar[str] = "fault"

    def __post_init__(self) -> None:
        self.at = positive("at", self.at, allow_zero=True)
        if self.duration is not None:
            self.duration = positive("duration", self.duration)

    @property
    def end(self) -> float:
        """Time the fault stops [s] (inf if it lasts)."""
        return math.inf if self.duration is None else self.at + self.duration

    def active(self, t: float) -> bool:
        """Whether the fault is on at ``t`` [s]."""
        return self.at <= t < self.end

    def apply(self, world: Any, t: float) -> None:
        """Switch the fault on or off as ``t`` [s] passes its onset and end."""
        if not self.started and t >= self.at:
            self.started = True
            self.on(world, t)
        if self.started and not self.ended and t >= self.end:
            self.ended = True
            self.off(world, t)
        elif self.started and not self.ended:
            self.during(world, t)

    # Subclasses override these.
    def on(self, world: Any, t: float) -> None:
        """Called once at the onset."""

    def during(self, world: Any, t: float) -> None:
        """Called each period while active (after ``on``)."""

    def off(self, world: Any, t: float) -> None:
        """Called once at the end."""


def _sensor(world: Any, name: str) -> Any:
    try:
        return getattr(world, name)
    except AttributeError:
        raise UnknownName("sensor", name, ("plate", "wrist")) from None


@dataclass
class StiffnessStep(Fault):
    """The patient tenses: tissue stiffness k times ``factor`` in one step, relative to the
    stiffness when it starts (a x3 step on a patient already at x0.5 makes x1.5); at its
    end the stiffness before it comes back.

    Attributes:
        factor: Stiffness factor [-] (> 0; 3 = three times stiffer).
        region: Region name, or None for every region of the scene.
    """

    factor: float = 3.0
    region: str | None = None
    _before: dict[str, float] = field(default_factory=dict, init=False, repr=False)
    name: ClassVar[str] = "stiffness_step"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.factor = positive("factor", self.factor)

    def _regions(self, world: Any) -> list[str]:
        regions = list(world.scene.regions)
        if self.region is None:
            return regions
        if self.region not in regions:
            raise UnknownName("region", self.region, regions)
        return [self.region]

    def on(self, world: Any, t: float) -> None:
        self._before = {r: world.tissue.region_stiffness_factor(r) for r in self._regions(world)}
        for r, before in self._before.items():
            world.set_region_stiffness(r, before * self.factor)

    def off(self, world: Any, t: float) -> None:
        for r, before in self._before.items():
            world.set_region_stiffness(r, before)


@dataclass
class BodyShift(Fault):
    """The patient moves: the body slides by ``offset`` over ``ramp`` seconds, and stays.

    Attributes:
        offset: Displacement (3,) [m] in world (default 2 cm across the body, +y).
        ramp: Time the move takes [s] (0: a jump).
    """

    offset: Any = (0.0, 0.02, 0.0)
    ramp: float = 0.1
    name: ClassVar[str] = "body_shift"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.offset = finite_array("offset", self.offset, (3,)).copy()
        self.ramp = positive("ramp", self.ramp, allow_zero=True)
        self._base: np.ndarray | None = None

    def _move(self, world: Any, t: float) -> None:
        s = 1.0 if self.ramp == 0 else min(max((t - self.at) / self.ramp, 0.0), 1.0)
        world.shift_body(self._base + s * self.offset)

    def on(self, world: Any, t: float) -> None:
        self._base = np.asarray(getattr(world, "body_offset", np.zeros(3)), dtype=float)
        self._move(world, t)

    def during(self, world: Any, t: float) -> None:
        if t <= self.at + self.ramp + 1e-12:
            self._move(world, t)

    def off(self, world: Any, t: float) -> None:
        world.shift_body(self._base)  # the patient goes back where it was


@dataclass
class SensorDropout(Fault):
    """The force sensor stops delivering samples (the last one is held).

    Attributes:
        sensor: ``"wrist"`` (FT 300-S) or ``"plate"``.
    """

    duration: float | None = 0.2
    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_dropout"

    def on(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).dropout(True)

    def off(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).dropout(False)


@dataclass
class SensorNoise(Fault):
    """The sensor's noise grows ``factor`` times (a loose cable, electrical noise).

    Attributes:
        factor: Noise multiplier [-] (> 0).
        sensor: ``"wrist"`` or ``"plate"``.
    """

    factor: float = 10.0
    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_noise"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.factor = positive("factor", self.factor)

    def on(self, world: Any, t: float) -> None:
        self._previous = float(_sensor(world, self.sensor).noise_scale)
        _sensor(world, self.sensor).noise_scale = self.factor * self._previous

    def off(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).noise_scale = self._previous


@dataclass
class FrozenSensor(Fault):
    """The sensor's value sticks bit-for-bit while its stamps keep coming (a hung driver).

    Attributes:
        sensor: ``"wrist"`` or ``"plate"``.
    """

    sensor: str = "wrist"
    name: ClassVar[str] = "frozen_sensor"

    def on(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).freeze(True)

    def off(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).freeze(False)


def _wrist(world: Any, sensor: str) -> Any:
    if sensor != "wrist":
        raise InvalidInput("sensor", sensor, "'wrist' (the plate has no such fault)")
    return world.wrist


@dataclass
class SensorBias(Fault):
    """The wrist reading jumps by ``offset`` and stays off (a drifting or knocked sensor):
    ``offset = 0/0/-20`` under-reads a downward press by 20 N.

    Attributes:
        offset: Added to the reading (3,) [N], world axes (+z: the body pushing the hand up).
    """

    offset: Any = (0.0, 0.0, -20.0)
    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_bias"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.offset = finite_array("offset", self.offset, shape=(3,))

    def on(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).offset = self.offset.copy()

    def off(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).offset = np.zeros(3)


@dataclass
class SensorSignFlip(Fault):
    """The wrist reading's sign flips (a mis-set driver axis): a press reads as a pull."""

    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_sign_flip"

    def on(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).gain = -1.0

    def off(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).gain = 1.0


@dataclass
class SensorStuck(Fault):
    """The wrist reading sticks at ``value`` while its stamps keep coming (a driver that
    repeats a stale or default frame).

    Attributes:
        value: The reading (3,) [N], world axes.
    """

    value: Any = (0.0, 0.0, 0.0)
    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_stuck"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.value = finite_array("value", self.value, shape=(3,))

    def on(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).stuck = self.value.copy()

    def off(self, world: Any, t: float) -> None:
        _wrist(world, self.sensor).stuck = None


@dataclass
class SensorIntermittent(Fault):
    """The sensor drops out for ``fraction`` of every ``period`` (a loose connector): each
    gap holds the last sample.

    Attributes:
        period: Repeat period of the dropouts [s].
        fraction: Share of each period without samples [-], in (0, 1).
        sensor: ``"wrist"`` or ``"plate"``.
    """

    period: float = 0.1
    fraction: float = 0.5
    sensor: str = "wrist"
    name: ClassVar[str] = "sensor_intermittent"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.period = positive("period", self.period)
        if not 0.0 < float(self.fraction) < 1.0:
            raise InvalidInput("fraction", self.fraction, "a share in (0, 1)")

    def on(self, world: Any, t: float) -> None:
        self.during(world, t)

    def during(self, world: Any, t: float) -> None:
        phase = ((t - self.at) / self.period) % 1.0
        _sensor(world, self.sensor).dropout(phase < self.fraction)

    def off(self, world: Any, t: float) -> None:
        _sensor(world, self.sensor).dropout(False)


class ReferenceFault(Fault):
    """A fault of the reference the controller is given (a corrupted plan or parameter),
    not of the world: the loop asks it for the desired force each period."""

    def desired_force(self, t: float, f_d: float | None) -> float | None:
        """The desired force [N] the controller gets at ``t`` [s]: the corrupted value
        while the fault is active, else ``f_d`` (None: the session's own)."""
        return f_d


@dataclass
class DesiredForceSpike(ReferenceFault):
    """The desired force jumps to ``force`` [N] (a corrupted plan or a bad parameter).

    Attributes:
        force: Desired force during the spike [N] (default beyond every ISO region limit).
    """

    duration: float | None = 0.1
    force: float = 250.0
    name: ClassVar[str] = "desired_force_spike"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.force = positive("force", self.force)

    def desired_force(self, t: float, f_d: float | None) -> float | None:
        return self.force if self.active(t) else f_d


@dataclass
class ContactLost(Fault):
    """The patient leaves (the body drops away from the tool)."""

    name: ClassVar[str] = "contact_lost"

    def on(self, world: Any, t: float) -> None:
        world.remove_contact()


FAULTS: dict[str, type[Fault]] = {
    cls.name: cls
    for cls in (
        BodyShift,
        ContactLost,
        DesiredForceSpike,
        FrozenSensor,
        SensorBias,
        SensorDropout,
        SensorIntermittent,
        SensorNoise,
        SensorSignFlip,
        SensorStuck,
        StiffnessStep,
    )
}


def make_fault(name: str, at: float, **params: Any) -> Fault:
    """A fault by name (one of :data:`FAULTS`) with onset ``at`` [s] and its parameters."""
    try:
        cls = FAULTS[name]
    except KeyError:
        raise UnknownName("fault", name, FAULTS) from None
    try:
        return cls(at, **params)
    except TypeError as exc:  # an unknown parameter name
        raise InvalidInput(f"{name} parameters", sorted(params), str(exc)) from None


def parse_fault(spec: str) -> Fault:
    """A fault from its command-line spelling ``KIND:key=value,...``, e.g.
    ``stiffness_step:at=3,factor=3,region=lumbar`` or ``body_shift:at=5,offset=0/0/0.04``:
    ``at`` [s] is the onset (default 0), a vector's components are separated by ``/``,
    ``none`` is None, a number is a float, anything else a string.

    Raises:
        UnknownName: ``KIND`` is not one of :data:`FAULTS`.
        InvalidInput: A malformed ``key=value`` or a parameter the fault does not have.
    """
    example = "KIND:key=value,... e.g. stiffness_step:at=3,factor=3"
    kind, _, rest = str(spec).partition(":")
    params: dict[str, Any] = {}
    for item in (i.strip() for i in rest.split(",") if i.strip()):
        key, eq, value = item.partition("=")
        if not eq or not key.strip() or not value.strip():
            raise InvalidInput("fault", spec, example)
        params[key.strip()] = _spec_value(value.strip())
    at = params.pop("at", 0.0)
    if not isinstance(at, float):
        raise InvalidInput("fault at", at, "an onset time [s], e.g. at=3")
    return make_fault(kind.strip(), at, **params)


def _spec_value(text: str) -> Any:
    if text.lower() == "none":
        return None
    parts = text.split("/")
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        return text
    return numbers[0] if len(numbers) == 1 else tuple(numbers)


__all__ = [
    "FAULTS",
    "BodyShift",
    "ContactLost",
    "DesiredForceSpike",
    "Fault",
    "FrozenSensor",
    "ReferenceFault",
    "SensorBias",
    "SensorDropout",
    "SensorIntermittent",
    "SensorNoise",
    "SensorSignFlip",
    "SensorStuck",
    "StiffnessStep",
    "make_fault",
    "parse_fault",
]
