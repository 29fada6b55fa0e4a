"""Press (an fa): two desired-force shapes, the plateau fitted to Table I (the default) and
the paper's eq. 5 (``profile = "paper-eq5"`` in a problem file).

Plateau (:class:`PressPlateauProfile`). The expert's row says the hand rests lightly most of
the time and presses hard only briefly: mean 15.64 N is close to the min 8.20 N, far below
the max 42.59 N. With min, mean and std fixed, the skewness of any signal is at least
``1/d - d`` with ``d = (mean - min) / std`` (the two-point distribution is the extreme), i.e.
-0.22 for Table I, so a shape reaches its -0.62 (tolerance 0.5) only if it spends its time
near two levels: a light rest and a press plateau. The max is a short press spike at the end
of the plateau. One period::

    rest at ``low`` | raised-cosine ramp (``ramp`` s) | plateau at ``plateau``,
    ending in a raised-cosine spike to ``peak`` (``spike`` s wide) | ramp back to ``low``

The fit sets ``low``, ``plateau``, ``peak``, the rest's share of the period and the spike
width (at least :attr:`PressPlateauProfile.MIN_SPIKE`, a spike the arm can follow) to the six
moments of Table I; all seven cells pass (``python -m massage_opt.techniques.fit``).

Eq. 5 (:class:`PressProfile`): a sine whose peak is held 3 s and trough 1 s.

Shape (eq. 5, shifted to the expert's force range)::

    s(u) = sin(2 pi u / T)                for 0 <= u < T/4            (rise)
         = 1                              for 3 s                      (peak held)
         = sin(2 pi (u - 3) / T)          until the trough (T/2 more)  (release)
         = -1                             for 1 s                      (trough held)
         = sin(2 pi (u - 4) / T)          for the last T/4             (back to the middle)
    f_d(u) = offset + amplitude * s(u),   period T + 3 s + 1 s

``T`` is ``sine_period`` [s]; the holds are the paper's (``peak_hold`` = 3 s,
``trough_hold`` = 1 s). The fit sets ``T`` from the expert frequency (0.14 Hz:
period 7.14 s, T = 3.14 s) and ``offset`` +- ``amplitude`` to the expert's range
(8.20-42.59 N).

Features this shape cannot match (Table I), documented in ``EXPERT_UNMATCHED``:

- **mean.** Over one period the sine parts average to ``offset`` and the holds add
  ``amplitude * (3 - 1) / period``, so the mean is *above* the middle of the range,
  ``offset = 25.4 N``, for every T. Table I's 15.64 N is far below it (even its tolerance
  edge, 17.2 N, is). The paper's own robot, which ran this shape, read 31.72 N.
- **std.** With the range fixed the std is ``amplitude`` times 0.71 (long sine) to 0.87
  (square wave), i.e. at least 12.2 N; Table I's 6.67 N (+-1 N) is out of reach. The
  robot read 13.92 N.

The two cells say the expert held the low force much longer than eq. 5's 1 s trough; a
profile that matched them would not be the paper's eq. 5, so it is not offered as such.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from massage_opt.techniques.base import ForceProfile, check_params, rise


@dataclass(frozen=True)
class PressProfile(ForceProfile):
    """Eq. 5 of the paper: held sine.

    Attributes:
        amplitude: Half the force range [N].
        offset: Middle of the force range [N].
        sine_period: Period T of the underlying sine [s].
        peak_hold: Time the peak is held [s] (paper: 3 s).
        trough_hold: Time the trough is held [s] (paper: 1 s).
    """

    amplitude: float = 17.195
    offset: float = 25.395
    sine_period: float = 3.142857
    peak_hold: float = 3.0
    trough_hold: float = 1.0

    technique: ClassVar[str] = "press"
    PARAM_UNITS: ClassVar = MappingProxyType(
        {"amplitude": "N", "offset": "N", "sine_period": "s", "peak_hold": "s", "trough_hold": "s"}
    )
    FREE: ClassVar = ("amplitude", "offset")
    BOUNDS: ClassVar = MappingProxyType({"amplitude": (0.0, 300.0), "offset": (0.0, 300.0)})
    FIT_FEATURES: ClassVar = ("max", "min")
    EXPERT_UNMATCHED: ClassVar = MappingProxyType(
        {
            "mean": "eq. 5 holds the peak 3 s and the trough 1 s, so its mean lies above the "
            "middle of the range (25.4 N for Table I's 8.20-42.59 N); Table I's 15.64 N is "
            "below it",
            "std": "with the range fixed to 8.20-42.59 N, eq. 5's std is at least 0.71 x "
            "17.2 N = 12.2 N for any sine period; Table I's 6.67 N is out of reach",
        }
    )

    #: Shortest sine period accepted [s] (a press that fast is a beat).
    MIN_SINE_PERIOD: ClassVar[float] = 0.2

    def __post_init__(self) -> None:
        check_params(
            self,
            amplitude=(self.amplitude >= 0, "an amplitude >= 0 [N]"),
            sine_period=(
                self.sine_period >= self.MIN_SINE_PERIOD,
                f"a sine period >= {self.MIN_SINE_PERIOD} s",
            ),
            peak_hold=(self.peak_hold >= 0, "a hold time >= 0 [s]"),
            trough_hold=(self.trough_hold >= 0, "a hold time >= 0 [s]"),
        )

    @property
    def period(self) -> float:
        return self.sine_period + self.peak_hold + self.trough_hold

    @property
    def frequency(self) -> float:
        return 1.0 / self.period

    @classmethod
    def period_params(
        cls, frequency: float, peak_hold: float = 3.0, trough_hold: float = 1.0
    ) -> dict[str, float]:
        """Sine period for a press cycle of frequency ``frequency`` [Hz]; frequencies above
        ``1 / (holds + MIN_SINE_PERIOD)`` (0.238 Hz with the paper's holds) are clamped."""
        sine = 1.0 / float(frequency) - peak_hold - trough_hold
        return {"sine_period": max(sine, cls.MIN_SINE_PERIOD)}

    def _force(self, u: np.ndarray) -> np.ndarray:
        T, h1, h2 = self.sine_period, self.peak_hold, self.trough_hold
        w = 2.0 * np.pi / T
        s = np.select(
            [u < T / 4, u < T / 4 + h1, u < 3 * T / 4 + h1, u < 3 * T / 4 + h1 + h2],
            [np.sin(w * u), np.ones_like(u), np.sin(w * (u - h1)), -np.ones_like(u)],
            np.sin(w * (u - h1 - h2)),
        )
        return self.offset + self.amplitude * s


@dataclass(frozen=True)
class PressPlateauProfile(ForceProfile):
    """Rest, plateau and a short spike (module docstring): the press fitted to Table I.

    Attributes:
        low: Resting force [N].
        plateau: Pressing force [N].
        peak: Top of the spike at the end of the plateau [N].
        period: Cycle period [s].
        rest_fraction: Share of the period held at ``low`` [-].
        ramp: Duration of each raised-cosine change between ``low`` and ``plateau`` [s].
        spike: Width of the raised-cosine spike [s].
    """

    low: float = 7.5
    plateau: float = 21.2
    peak: float = 39.7
    period: float = 7.142857
    rest_fraction: float = 0.32
    ramp: float = 0.8
    spike: float = 0.3

    technique: ClassVar[str] = "press"
    PARAM_UNITS: ClassVar = MappingProxyType(
        {"low": "N", "plateau": "N", "peak": "N", "period": "s", "rest_fraction": "-",
         "ramp": "s", "spike": "s"}  # fmt: skip
    )
    FREE: ClassVar = ("low", "plateau", "peak", "rest_fraction", "spike")
    #: The spike is at least MIN_SPIKE wide: narrower ones fit Table I better (less time
    #: above the mean) but ask the arm for a force step it cannot follow.
    MIN_SPIKE: ClassVar[float] = 0.25
    BOUNDS: ClassVar = MappingProxyType(
        {"low": (0.0, 300.0), "plateau": (0.0, 300.0), "peak": (0.0, 300.0),
         "rest_fraction": (0.05, 0.8), "spike": (MIN_SPIKE, 2.0)}  # fmt: skip
    )
    FIT_FEATURES: ClassVar = ("max", "min", "mean", "std", "skew", "kurtosis")

    def __post_init__(self) -> None:
        check_params(
            self,
            low=(self.low >= 0, "a resting force >= 0 [N]"),
            plateau=(self.plateau >= self.low, f"a plateau >= low ({self.low} N)"),
            peak=(self.peak >= self.plateau, f"a peak >= plateau ({self.plateau} N)"),
            ramp=(self.ramp > 0, "a ramp time > 0 [s]"),
            spike=(self.spike > 0, "a spike width > 0 [s]"),
            rest_fraction=(0 < self.rest_fraction < 1, "a share of the period in (0, 1)"),
            period=(
                self._plateau_time() >= 0.5 * self.spike,
                "a period long enough for the rest, two ramps and half the spike [s]",
            ),
        )

    def _plateau_time(self) -> float:
        return self.period * (1.0 - self.rest_fraction) - 2.0 * self.ramp

    @property
    def frequency(self) -> float:
        return 1.0 / self.period

    @classmethod
    def period_params(cls, frequency: float) -> dict[str, float]:
        return {"period": 1.0 / float(frequency)}

    def _force(self, u: np.ndarray) -> np.ndarray:
        t_up = self.rest_fraction * self.period  # the rest ends, the ramp up starts
        t_down = t_up + self.ramp + self._plateau_time()  # the ramp down starts
        level = np.where(
            u < t_down,
            self.low + (self.plateau - self.low) * rise((u - t_up) / self.ramp),
            self.plateau + (self.low - self.plateau) * rise((u - t_down) / self.ramp),
        )
        # the spike ends where the release begins: the hand lets go from the hardest press
        centre = t_down - 0.5 * self.spike
        bump = rise(1.0 - np.abs(u - centre) / (0.5 * self.spike))
        return level + (self.peak - self.plateau) * bump


__all__ = ["PressPlateauProfile", "PressProfile"]
