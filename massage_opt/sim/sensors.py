"""The two force channels of the paper's experiment, as the robot's software sees them.

* :class:`WristSensor` -- the Robotiq FT 300-S at the hand's ``ft_sensor`` joint
  (docs/facts.md#ft-300-s-sensor): a new sample every 10 ms (100 Hz stream) held between
  samples, so the 8 ms control loop sometimes reads the same sample twice; Gaussian noise
  of 0.1 N per axis; saturation at +-300 N per axis; 0.01 N resolution; the bias (the
  hand's weight) is removed with the first samples, before contact.
* :class:`ForcePlate` -- the expert's ZTC-II massage strength instrument
  (docs/facts.md#expert-force-instrument): the force under the tissue, here the sum of the
  tissue patches' forces, averaged over each control period.

Both have the controls the fault injection uses: ``dropout(on)`` (no new samples: the stamp
stops), ``freeze(on)`` (the value sticks bit-for-bit while the stamp keeps advancing: a hung
driver), and ``noise_scale`` (multiplies the noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from massage_opt._validate import positive
from massage_opt.units import FT300_RATE

FT300_NOISE = 0.1  # [N] signal noise
FT300_RANGE = 300.0  # [N] per axis
FT300_RESOLUTION = 0.01  # [N]


@dataclass
class ForceSample:
    """One reading as the controller gets it.

    Attributes:
        force: Force on the tool in world axes (3,) [N], bias removed (the force the body
            exerts on the hand; pressing down gives a positive z component).
        stamp: Time the sample was taken [s] (older than ``t`` when held or dropped).
        saturated: Whether any axis hit the range.
    """

    force: np.ndarray
    stamp: float
    saturated: bool


class WristSensor:
    """FT 300-S model: sample-and-hold at ``rate``, noise, saturation, resolution, bias.

    Args:
        rate: Sample rate [Hz].
        noise: Noise standard deviation per axis [N].
        range_: Saturation per axis [N].
        resolution: Quantization step [N].
        seed: Seed of the noise generator (runs are reproducible).
    """

    def __init__(
        self,
        rate: float = FT300_RATE,
        noise: float = FT300_NOISE,
        range_: float = FT300_RANGE,
        resolution: float = FT300_RESOLUTION,
        *,
        seed: int = 0,
    ) -> None:
        self.rate = positive("rate", rate)
        self.noise = positive("noise", noise, allow_zero=True)
        self.range = positive("range_", range_)
        self.resolution = positive("resolution", resolution, allow_zero=True)
        self.noise_scale = 1.0
        # a corrupted reading (faults): gain x (force - bias) + offset [N, world], or stuck
        self.gain = 1.0
        self.offset = np.zeros(3)
        self.stuck: np.ndarray | None = None
        self._rng = np.random.default_rng(seed)
        self._dropout = False
        self._frozen = False
        self._bias: np.ndarray | None = None
        self._bias_samples: list[np.ndarray] = []
        self._next: float | None = None
        self._sample = ForceSample(np.zeros(3), -np.inf, False)

    # -- fault controls ----------------------------------------------------------------------
    def dropout(self, on: bool = True) -> None:
        """Stop (``on``) or resume delivering new samples; the last one is held."""
        self._dropout = bool(on)

    def freeze(self, on: bool = True) -> None:
        """Repeat the last value bit-for-bit with fresh stamps (``on``), or resume."""
        self._frozen = bool(on)

    @property
    def calibrated(self) -> bool:
        """Whether the bias has been taken."""
        return self._bias is not None

    def calibrate(self) -> None:
        """Take the bias as the mean of the samples seen so far (call before contact)."""
        if self._bias_samples:
            self._bias = np.mean(self._bias_samples, axis=0)
            self._bias_samples.clear()

    # -- sampling ----------------------------------------------------------------------------
    def due(self, t: float) -> bool:
        """Whether a new sample is taken at time ``t`` [s] (saves reading the simulator)."""
        return self._next is None or t + 1e-9 >= self._next

    def update(self, t: float, raw_sensor: np.ndarray, rotation: np.ndarray) -> ForceSample:
        """Feed the true reading at time ``t`` [s] and return what the driver holds.

        Args:
            t: Simulation time [s].
            raw_sensor: True force in the sensor frame (3,) [N].
            rotation: Rotation sensor -> world (3, 3).
        """
        if self._next is not None and t + 1e-9 < self._next:
            return self._sample
        step = 1.0 / self.rate
        self._next = (
            t + step if self._next is None or self._next + step <= t else self._next + step
        )
        if self._dropout:
            return self._sample
        if self._frozen:
            self._sample = ForceSample(self._sample.force, t, self._sample.saturated)
            return self._sample
        noisy = raw_sensor + self.noise * self.noise_scale * self._rng.standard_normal(3)
        clipped = np.clip(noisy, -self.range, self.range)
        saturated = bool(np.any(np.abs(noisy) >= self.range))
        if self.resolution > 0:
            clipped = np.round(clipped / self.resolution) * self.resolution
        # The bias is removed in world axes: gravity is constant there, so this equals a
        # payload compensation with the exact payload when the hand tilts (beat).
        world = rotation @ clipped
        if self._bias is None:
            self._bias_samples.append(world)
            force = np.zeros(3)
        else:
            force = world - self._bias
        if self.stuck is not None:
            force = self.stuck.copy()
        elif self.gain != 1.0 or self.offset.any():
            force = self.gain * force + self.offset
        self._sample = ForceSample(force, t, saturated)
        return self._sample

    @property
    def sample(self) -> ForceSample:
        """The sample currently held."""
        return self._sample


class ForcePlate:
    """Force under the tissue (ZTC-II analog): mean of the per-step totals over a period.

    Args:
        noise: Noise standard deviation [N] added to each period's reading (0 by default:
            the ZTC-II's noise is not published).
        seed: Seed of the noise generator.
    """

    def __init__(self, noise: float = 0.0, *, seed: int = 1) -> None:
        self.noise = positive("noise", noise, allow_zero=True)
        self.noise_scale = 1.0
        self._rng = np.random.default_rng(seed)
        self._dropout = False
        self._frozen = False
        self._acc = 0.0
        self._count = 0
        self.value = 0.0
        self.stamp = -np.inf

    def dropout(self, on: bool = True) -> None:
        """Stop (``on``) or resume updating; the last value is held."""
        self._dropout = bool(on)

    def freeze(self, on: bool = True) -> None:
        """Repeat the last value with fresh stamps (``on``), or resume."""
        self._frozen = bool(on)

    def accumulate(self, force: float) -> None:
        """Add one physics step's total tissue force [N]."""
        self._acc += float(force)
        self._count += 1

    def read(self, t: float) -> float:
        """Close the current period at time ``t`` [s] and return the reading [N]."""
        mean = self._acc / self._count if self._count else self.value
        self._acc, self._count = 0.0, 0
        if self._dropout:
            return self.value
        self.stamp = t
        if not self._frozen:
            self.value = mean + self.noise * self.noise_scale * float(self._rng.standard_normal())
        return self.value


__all__ = [
    "FT300_NOISE",
    "FT300_RANGE",
    "FT300_RATE",
    "FT300_RESOLUTION",
    "ForcePlate",
    "ForceSample",
    "WristSensor",
]
