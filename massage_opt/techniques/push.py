"""Push (tui fa): reciprocation at the expert's frequency.

Shape. One back-and-forth stroke per period ``1 / rate``, starting at the stroke's near
end (the template's ``x0 - A cos(wt)``, :mod:`massage_opt.ocp.template`), where the palm
is at rest along the body. The palm lands there (raised-cosine rise over ``ramp`` [s]) and
sinks into the tissue, a force bump ``sink`` [N] of Gaussian width ``sink_width`` [s]
centred at the end of the landing; along the stroke the force varies as
``force + stroke * sin(2 pi rate u)`` (heavier while pushing away, lighter on the way
back); back at the near end the palm lifts off (fall over ``ramp``)::

    f_d(u) = w(u) * (force + stroke sin(2 pi u rate) + sink exp(-((u - ramp)/sink_width)^2 / 2))
    w(u)   = rise(u / ramp) * rise((1/rate - u) / ramp)

Why this shape. The paper gives the push motion (eq. 6), not its force. Table I's push
row (min 0 N, max 81.65 N; skew 0.11 and excess kurtosis -0.16, close to a normal
distribution) needs a lift-off each cycle (the min) on a force that is otherwise spread
like a normal one (a plain sinusoidal force has kurtosis -1.5). The landing bump and the
lift-off give the tails.

What it cannot have, and why (``EXPERT_UNMATCHED``): **the max.** 81.65 N is 5.8 standard
deviations above the mean in a distribution with the kurtosis of a normal one, so the
time spent near it is a few milliseconds a cycle: a peak of height ``h`` standard
deviations lasting ``tau`` adds about ``h^4 tau / T`` to the kurtosis (``T`` the 2.78 s
period); a sinusoidal stroke force's -1.5 leaves at most 1.8 to spend before Table I's
kurtosis (-0.16 + 0.5) is passed, so with ``h`` = 5.8, ``tau`` < 1.8 T / 5.8^4 = 4 ms. An earlier
version of this shape met all seven cells with a 10 ms landing spike and 10 ms ramps; no
arm delivers them (the plan's indentation keeps the cycle's first harmonics, 25 at most
at the shipped 100 knots, i.e. about 9 Hz), and in the run the palm never lifted off (the
plate's min was 13 N) while f_d "met" the min with one 8 ms sample at full stroke speed.
The ramps are now at least :attr:`PushProfile.MIN_RAMP` (a lift-off and landing the plan
can follow within the near-body speed limit), the fit leaves the max out, and the other
six cells are met (the std at 0.75 of its tolerance: longer ramps spend more time between
the stroke force and 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from massage_opt.techniques.base import RateProfile, check_params, rise


@dataclass(frozen=True)
class PushProfile(RateProfile):
    """Reciprocating push stroke.

    Attributes:
        rate: Strokes per second [Hz].
        force: Mean force along the stroke [N].
        stroke: Amplitude of the force variation along the stroke [N].
        sink: Height of the landing (palm-sinking) bump [N].
        sink_width: Gaussian width (standard deviation) of the landing bump [s].
        ramp: Landing and lifting time [s].
    """

    rate: float = 0.36
    force: float = 25.0
    stroke: float = 4.0
    sink: float = 17.0
    sink_width: float = 0.5
    ramp: float = 0.2

    technique: ClassVar[str] = "push"
    PARAM_UNITS: ClassVar = MappingProxyType(
        {"rate": "Hz", "force": "N", "stroke": "N", "sink": "N", "sink_width": "s", "ramp": "s"}
    )
    #: Shortest landing and lift-off [s]. The plan's indentation keeps the cycle's first
    #: ``motion.harmonics`` (20 in push.toml: up to 7.2 Hz); the palm must rise through the
    #: indentation, the skin's rise under it in the lumbar hollow (5.3 mm) and a clearance.
    #: On the analytic skin, 4 cycles: at 0.1 s the plate never read under 1.5-10 N; at
    #: 0.2 s it lifts off (0.0 N) and tracks f_d within 2.2 N RMS; at 0.3 s the fit loses
    #: two more cells.
    MIN_RAMP: ClassVar[float] = 0.2
    FREE: ClassVar = ("force", "stroke", "sink", "sink_width", "ramp")
    BOUNDS: ClassVar = MappingProxyType(
        {
            "force": (0.0, 300.0),
            "stroke": (-150.0, 150.0),
            "sink": (0.0, 300.0),
            "sink_width": (0.01, 1.0),
            "ramp": (MIN_RAMP, 1.0),
        }
    )
    FIT_FEATURES: ClassVar = ("min", "mean", "std", "skew", "kurtosis")
    EXPERT_UNMATCHED: ClassVar = MappingProxyType(
        {
            "max": "Table I's 81.65 N lies 5.8 std above the mean of a near-normal "
            "distribution (kurtosis -0.16), so it lasts about 4 ms a cycle at most; the "
            "lift-off and landing take at least MIN_RAMP (0.2 s), which the arm can follow",
        }
    )

    def __post_init__(self) -> None:
        check_params(
            self,
            rate=(self.rate > 0, "a stroke rate > 0 [Hz]"),
            sink=(self.sink >= 0, "a landing peak >= 0 [N]"),
            sink_width=(self.sink_width > 0, "a peak width > 0 [s]"),
            ramp=(
                self.ramp > 0 and 2 * self.ramp < 1 / self.rate,
                "a ramp > 0 [s] shorter than half the stroke period",
            ),
        )

    def _force(self, u: np.ndarray) -> np.ndarray:
        w = rise(u / self.ramp) * rise((self.period - u) / self.ramp)
        peak = self.sink * np.exp(-0.5 * ((u - self.ramp) / self.sink_width) ** 2)
        return w * (self.force + self.stroke * np.sin(2.0 * np.pi * self.rate * u) + peak)


__all__ = ["PushProfile"]
