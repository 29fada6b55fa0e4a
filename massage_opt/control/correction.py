"""Strike-to-strike corrections of the beat (paper eq. 4), and the push's cycle learning.

The beat runs in position mode: the fist follows the planned stroke, and the force of each
strike depends on how deep the stroke reaches into tissue whose stiffness the controller
does not know. The paper corrects movement 2, the return stroke from the top of the lift
back to the body, by ``r_x,2 = r_x,1 + cos(wt) + delta`` (eq. 4) "to compensate for the
accumulated mechanical errors". Two readings of it are implemented, chosen by name
(:data:`CORRECTIONS`; problem file ``[control] correction = "..."``, or the ``correction``
argument of :class:`~massage_opt.control.controller.MassageController` and
:func:`massage_opt.sim.run.simulate`). Both are a :class:`StrikeCorrection`: bound to the
planned stroke (:class:`StrokePlan`), stepped every control period with the desired and
measured force, each returns a :class:`StrikeCommand` (a depth along the pressing
direction and an angle about the stroke's x axis) that the controller adds to the planned
pose through the same differential IK and Ruckig filter, within the joint limits' headroom.
Both learn from the peak force of each strike (a strike: a run of samples with the plan's
desired force above ``contact_threshold``), each keeping a :class:`StrikeRecord` per strike.

``"depth"`` (:class:`BeatCorrection`, the default): the project's correction, an offset
``delta`` [m] of the stroke along the pressing direction::

    delta_{k+1} = delta_k + gain * (F_peak_desired - F_peak_measured_k) / k_nominal

blended in during the no-contact gap that follows strike ``k`` with the paper's cosine
shape, ``delta(t) = delta_k + (delta_{k+1} - delta_k) (1 - cos(pi s)) / 2`` for ``s`` from
0 (end of contact) to 1 (next contact), so the commanded motion stays smooth. ``k_nominal``
[N/m] is a generic tissue stiffness (8 N/mm, docs/facts.md#soft-tissue), not the simulated
tissue's: the iteration converges as long as the true tangent stiffness is below
``2 k_nominal / gain`` (0.5–2x the default back with the default gain).

``"paper-eq4"`` (:class:`PaperEq4Correction`): eq. 4 as printed, a rotation. During
movement 2 (from the top of the lift to the next contact, taken from the plan) the tool
turns about the stroke's x axis (the body axis, the axis of movement 1's 25 deg) by an
extra angle, in the paper's units, degrees::

    theta(t) = cos(w tau) + delta   [deg]   in movement 2,    0 elsewhere

* ``w = 2 pi / T_cycle`` [rad/s], the beat's angular frequency (the arm's own strike
  cycle; on a two-arm station each arm's, not the pair's combined rate);
* ``tau`` [s], the time since the current movement 2 began: the paper gives ``t`` no
  origin, and this one gives every return stroke the same shape on either arm. The cosine
  is then a fixed sweep from +1 deg at the top of the lift to ``cos(w T_2)`` deg at contact
  (about -0.6 deg for the 1.1 Hz single-arm beat, whose movement 2 lasts 0.33 s);
* the turn pivots at the wrist (the arm's flange, where a robot without a tool centre
  point turns its end effector), so the fist swings on the lever from the flange to the
  fist contact point; its sense is chosen so that a positive angle turns the fist into the
  body at the planned strike;
* ``delta`` [deg] is learned from strike to strike from the peak-force error, the same law
  as the depth correction with the force error turned into an angle through the tissue
  stiffness and the lever arm ``L`` [m] (the flange-to-fist distance at the strike)::

      delta_{k+1} = delta_k + (180/pi) * gain * (F_peak_desired - F_peak_measured_k)
                                       / (k_nominal * L)

  i.e. the angle that would move the fist ``gain * error / k_nominal`` deeper if the whole
  swing ``L * theta`` went into the body. That is the largest depth a turn of the wrist can
  give, so the steps are the smallest defensible ones (0.6 / (8 N/mm * 0.14 m) = 0.031 deg
  per N with the defaults); ``|delta| <= max_delta`` (5 deg).

The printed angle steps at both ends of movement 2 (to ``1 + delta`` deg at its start,
back to 0 at contact). The controller's Ruckig filter turns the steps into jerk-limited
motion within the headroom the plan leaves under the joint limits, and the beat's plan uses
its whole acceleration and jerk limits at the top and bottom of the lift, which leaves the
filter's floor, 10 % of them (:func:`~massage_opt.control.controller.correction_limits`).
So the arm does not execute the printed form: on the 1.1 Hz single-arm beat the commanded
turn rises slowly through movement 2, lagging it by 0.2–0.3 s, reaches about 1 deg at the
contact and decays during the strike. By the printed form the fist would meet the body on
the planned pose whatever ``delta`` is: on this project's absolute-pose plan (each stroke
starts from the plan, not from where the last one ended, as the paper's relative moves
would) the printed form cannot change the strike it learns from; what does change it is
the filtered turn's tail in the contact. ``massage_opt.reproduce`` reports both
corrections on the same session, so the difference is measured, not assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from massage_opt._validate import positive
from massage_opt.errors import InvalidInput, UnknownName

K_NOMINAL = 8000.0  # [N/m] generic back (docs/facts.md#soft-tissue), not the simulated one
#: The correction a beat uses when neither the problem file nor the caller names one.
DEFAULT_CORRECTION = "depth"


@dataclass
class StrikeRecord:
    """One strike: its desired and measured peak force [N], and the correction's ``delta``
    after it (in the correction's :attr:`StrikeCorrection.delta_unit`: m for ``"depth"``,
    deg for ``"paper-eq4"``)."""

    t: float
    desired_peak: float
    measured_peak: float
    delta: float


@dataclass(frozen=True)
class StrokePlan:
    """What a strike correction knows of the planned session (the controller fills it in).

    Attributes:
        cycle: Duration of one arm cycle [s] (one strike per cycle; ``w = 2 pi / cycle``).
        return_time: Median duration of the no-contact gaps between strikes [s].
        movement2: Per session sample, whether it is in movement 2 (from the top of the lift
            to the next contact) (n_samples,) bool.
        lever: Distance from the wrist (flange) to the fist contact point at the strike [m].
    """

    cycle: float = 1.0
    return_time: float = 0.2
    movement2: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    lever: float = 0.14

    @property
    def omega(self) -> float:
        """The beat's angular frequency ``2 pi / cycle`` [rad/s]."""
        return 2.0 * math.pi / self.cycle


@dataclass(frozen=True)
class StrikeCommand:
    """What a strike correction adds to the planned pose this period.

    Attributes:
        depth: Offset along the pressing direction [m].
        angle: Turn about the stroke's x axis, pivoting at the wrist [rad] (positive: the
            fist into the body at the strike).
    """

    depth: float = 0.0
    angle: float = 0.0


@dataclass
class StrikeCorrection:
    """The part every beat correction shares: its learning settings, the strikes it has
    seen, and the interface the controller calls (:meth:`bind` once, :meth:`command` every
    period), so that the controller never asks which correction it holds.

    Args:
        gain: Learning gain [-] (0 < gain <= 1).
        k_nominal: Assumed tissue stiffness [N/m] that scales force errors to depth.
        max_delta: Largest |delta| [:attr:`delta_unit`].
        contact_threshold: Desired force [N] above which the plan expects contact.

    Subclasses set :attr:`name` (their key in :data:`CORRECTIONS`), :attr:`delta_unit` and
    their own ``max_delta`` default.
    """

    gain: float = 0.6
    k_nominal: float = K_NOMINAL
    max_delta: float = 0.0
    contact_threshold: float = 0.5
    strikes: list[StrikeRecord] = field(default_factory=list)

    name: ClassVar[str] = ""
    delta_unit: ClassVar[str] = ""

    def __post_init__(self) -> None:
        positive("gain", self.gain)
        positive("k_nominal", self.k_nominal)
        positive("max_delta", self.max_delta)
        self._reset_strikes()
        self._delta = 0.0

    def bind(self, stroke: StrokePlan) -> None:
        """Tell the correction the planned stroke it will correct."""
        self.stroke = stroke

    def command(self, k: int, t: float, f_d: float, f_measured: float) -> StrikeCommand:
        """Advance one control period: sample ``k`` of the session at time ``t`` [s], the
        plan's desired force ``f_d`` [N] and the measured force [N]."""
        raise NotImplementedError

    def _reset_strikes(self) -> None:
        self.stroke = StrokePlan()
        self._in_contact = False
        self._peak_d = 0.0
        self._peak_m = 0.0

    def _strike_ended(self, f_d: float, f_measured: float) -> tuple[float, float] | None:
        """Track the peaks of the current strike; when one has just ended, its desired and
        measured peak force [N] (and forget them), else None."""
        contact = f_d > self.contact_threshold
        ended = None
        if contact:
            self._peak_d = max(self._peak_d, f_d)
            self._peak_m = max(self._peak_m, f_measured)
        elif self._in_contact:
            ended = (self._peak_d, self._peak_m)
            self._peak_d = self._peak_m = 0.0
        self._in_contact = contact
        return ended


@dataclass
class BeatCorrection(StrikeCorrection):
    """Learns the depth offset of the beat stroke from the peak force of each strike
    (``"depth"``, the module docstring).

    Args: as :class:`StrikeCorrection`'s; ``max_delta`` [m], default 2 cm.
    """

    max_delta: float = 0.02

    name: ClassVar[str] = "depth"
    delta_unit: ClassVar[str] = "m"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._target = 0.0
        self._ramp_t0: float | None = None
        self._ramp_from = 0.0
        self._ramp_length = 0.2

    @property
    def delta(self) -> float:
        """The offset currently applied [m] (along the pressing direction)."""
        return self._delta

    def step(self, t: float, f_d: float, f_measured: float, return_time: float = 0.2) -> float:
        """Advance one control period and return the offset to apply [m].

        Args:
            t: Time [s].
            f_d: Desired force of the plan now [N].
            f_measured: Measured contact force [N].
            return_time: Expected duration of the return stroke [s] (cosine blend length).
        """
        ended = self._strike_ended(f_d, f_measured)
        if ended is not None:  # a strike just ended: learn, then blend on the way back
            peak_d, peak_m = ended
            new = self._target + self.gain * (peak_d - peak_m) / self.k_nominal
            new = max(-self.max_delta, min(self.max_delta, new))
            self.strikes.append(StrikeRecord(t, peak_d, peak_m, new))
            self._ramp_from, self._target = self._delta, new
            self._ramp_t0, self._ramp_length = t, max(return_time, 1e-3)
        if self._ramp_t0 is not None:
            s = min(1.0, (t - self._ramp_t0) / self._ramp_length)
            self._delta = self._ramp_from + (self._target - self._ramp_from) * 0.5 * (
                1.0 - math.cos(math.pi * s)
            )
            if s >= 1.0:
                self._ramp_t0 = None
        return self._delta

    def command(self, k: int, t: float, f_d: float, f_measured: float) -> StrikeCommand:
        """:meth:`step` with the bound stroke's return time, as a :class:`StrikeCommand`."""
        return StrikeCommand(depth=self.step(t, f_d, f_measured, self.stroke.return_time))


def eq4_angle(tau: float, omega: float, delta: float) -> float:
    """The paper's eq. 4 correction ``cos(omega tau) + delta`` [deg] at ``tau`` [s] into
    movement 2, ``omega`` [rad/s], ``delta`` [deg]."""
    return math.cos(omega * tau) + delta


@dataclass
class PaperEq4Correction(StrikeCorrection):
    """The paper's eq. 4 as printed: an extra turn ``cos(w tau) + delta`` [deg] about the
    stroke's x axis during movement 2, ``delta`` learned from the peak force of each strike
    (``"paper-eq4"``, the module docstring).

    Args: as :class:`StrikeCorrection`'s (the depth correction's gain); ``max_delta``
        [deg], default 5 deg.
    """

    max_delta: float = 5.0

    name: ClassVar[str] = "paper-eq4"
    delta_unit: ClassVar[str] = "deg"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._angle = 0.0
        self._start: float | None = None

    @property
    def delta(self) -> float:
        """The learned part of the angle [deg]."""
        return self._delta

    @property
    def angle(self) -> float:
        """The angle of the last period [deg] (0 outside movement 2)."""
        return self._angle

    def command(self, k: int, t: float, f_d: float, f_measured: float) -> StrikeCommand:
        ended = self._strike_ended(f_d, f_measured)
        if ended is not None:  # learn from the strike that just ended
            peak_d, peak_m = ended
            step = self.gain * (peak_d - peak_m) / (self.k_nominal * self.stroke.lever)
            new = self._delta + math.degrees(step)
            self._delta = max(-self.max_delta, min(self.max_delta, new))
            self.strikes.append(StrikeRecord(t, peak_d, peak_m, self._delta))
        mask = self.stroke.movement2
        if 0 <= k < mask.size and mask[k]:
            if self._start is None:
                self._start = t  # movement 2 begins: tau counts from here
            self._angle = eq4_angle(t - self._start, self.stroke.omega, self._delta)
        else:
            self._start = None
            self._angle = 0.0
        return StrikeCommand(angle=math.radians(self._angle))


#: The beat's corrections by the name a problem file or a caller gives
#: (``massage_opt.problem.CORRECTION_NAMES`` lists the same names).
CORRECTIONS: dict[str, type[StrikeCorrection]] = {
    BeatCorrection.name: BeatCorrection,
    PaperEq4Correction.name: PaperEq4Correction,
}


def make_correction(name: str) -> StrikeCorrection:
    """A new correction of the kind ``name`` (a key of :data:`CORRECTIONS`), with its
    default settings; :class:`~massage_opt.errors.UnknownName` listing them if none."""
    try:
        kind = CORRECTIONS[name]
    except (KeyError, TypeError):
        raise UnknownName("beat correction", str(name), CORRECTIONS) from None
    return kind()


#: A cycle whose RMS error is this many times the best cycle's undoes the learning since
#: (:class:`CycleLearning`).
WORSE = 1.25


class CycleLearning:
    """Cycle-to-cycle learning of a force-error feed-forward for periodic strokes (push).

    The same idea as the beat's eq. 4 correction, per sample of the cycle instead of per
    strike: a stroke over a curved back meets the same tissue at the same phase of every
    cycle, so the admittance's residual error repeats. After each cycle the offset profile
    [m] along the pressing direction is updated from that cycle's error, with a phase lead
    that covers the loop's delay, and the result low-passed (Q, a periodic moving average,
    as on the error: iterative learning control's robustness filter)::

        u_{k+1} = Q(u_k + gain * Q(e_k)[j + lead] / k_nominal),   e = f_d - f

    A cycle worse than :data:`WORSE` times the best one so far puts the best cycle's
    profile back and halves the gain: a learner must not make the stroke worse.

    Args:
        samples: Samples per cycle.
        gain: Learning gain [-] (the push, 11 cycles in PyBullet: 3.8 N RMS without
            learning, 3.3 N with 0.5).
        k_nominal: Assumed tissue stiffness [N/m] (generic, not the simulated tissue's;
            the controller scales it by the patient's fitted stiffness ratio).
        lead: Phase lead [samples] (about the loop delay, 25 ms).
        smoothing: Width of the moving-average smoothing [samples].
        max_offset: Largest |u| [m].
    """

    def __init__(
        self,
        samples: int,
        *,
        gain: float = 0.5,
        k_nominal: float = K_NOMINAL,
        lead: int = 3,
        smoothing: int = 15,
        max_offset: float = 0.01,
    ) -> None:
        if isinstance(samples, bool) or int(samples) != samples or samples < 2:
            raise InvalidInput("samples", samples, "an integer >= 2 samples per cycle")
        self.samples = int(samples)
        self.gain = positive("gain", gain)
        self.k_nominal = positive("k_nominal", k_nominal)
        self.lead = int(lead)
        self.smoothing = max(1, int(smoothing))
        self.max_offset = positive("max_offset", max_offset)
        self.profile = np.zeros(self.samples)
        self._errors = np.zeros(self.samples)
        self._seen = np.zeros(self.samples, dtype=bool)
        self.cycles = 0
        self.history: list[float] = []  # RMS error of each finished cycle [N]
        self._best = (math.inf, self.profile.copy())  # the lowest cycle RMS and its profile

    def step(self, j: int, error: float) -> float:
        """Record the force error ``f_d - f`` [N] at sample ``j`` of the cycle and return
        the learned offset [m] to apply there. Call with j = 0, 1, ... every period."""
        j = int(j) % self.samples
        if j == 0 and self._seen.all():
            self._update()
        self._errors[j] = float(error)
        self._seen[j] = True
        return float(self.profile[j])

    def _update(self) -> None:
        e = self._errors
        rms = float(np.sqrt(np.mean(e**2)))
        self.history.append(rms)
        if rms <= self._best[0]:
            self._best = (rms, self.profile.copy())
        if rms > WORSE * self._best[0]:
            # the profile made the cycle worse (learning that does not converge, as on a
            # stiffer patient than the gain assumes): back to the best one, at half the gain
            self.profile = self._best[1].copy()
            self.gain *= 0.5
        else:
            ahead = np.roll(self._smooth(e), -self.lead)
            # the whole profile is low-passed again each cycle (the Q-filter of iterative
            # learning control): without it the errors the loop cannot remove (a force
            # step) pile up cycle after cycle, and by the tenth the push's offset rang at 2 mm
            learned = self._smooth(self.profile + self.gain * ahead / self.k_nominal)
            self.profile = np.clip(learned, -self.max_offset, self.max_offset)
        self._seen[:] = False
        self.cycles += 1

    def _smooth(self, values: np.ndarray) -> np.ndarray:
        """Periodic moving average over :attr:`smoothing` samples (zero phase)."""
        w = self.smoothing
        padded = np.concatenate([values[-w:], values, values[:w]])  # the cycle is periodic
        return np.convolve(padded, np.ones(w) / w, mode="same")[w:-w]


__all__ = [
    "CORRECTIONS",
    "DEFAULT_CORRECTION",
    "K_NOMINAL",
    "BeatCorrection",
    "CycleLearning",
    "PaperEq4Correction",
    "StrikeCommand",
    "StrikeCorrection",
    "StrikeRecord",
    "StrokePlan",
    "eq4_angle",
    "make_correction",
]
