"""One :class:`Technique` object per technique: what every stage needs to know about it,
so that no stage chooses behaviour by comparing technique names.

The geometry of each technique's motion template lives with the OCP
(:mod:`massage_opt.ocp.template`, keyed by :attr:`Technique.motion`); the force profile
with the profiles of this package (:attr:`Technique.profile`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from massage_opt.errors import UnknownName, UnknownTechnique
from massage_opt.techniques.base import ForceProfile
from massage_opt.techniques.beat import BeatProfile
from massage_opt.techniques.press import PressPlateauProfile, PressProfile
from massage_opt.techniques.push import PushProfile
from massage_opt.techniques.vibrate import VibrateProfile


@dataclass(frozen=True)
class Technique:
    """A massage technique, for every stage.

    Attributes:
        name: Its name in problem files and tables.
        profile: Its default desired-force profile class (fitted to Table I).
        variants: Other profile classes by name (``[force] profile = NAME`` in a problem
            file), e.g. the press's ``"paper-eq5"``; the default is ``"fitted"``.
        motion: The motion template: ``"strike"`` (lift and return, the beat),
            ``"normal"`` (along the normal at the target, the press), ``"sweep"`` (along the
            body on the skin, the push) or ``"hold"`` (approach, hold, retract: vibrate).
        stroke: Whether the template has a stroke (amplitude) [m] the feasibility's
            maximum-stroke OCP can vary, and the problem file must give.
        position_mode: Run in position mode with the cycle-to-cycle strike correction
            (paper eq. 4) instead of the admittance (the beat: its force is the contact's).
        vibration: The hand's vibration module makes the technique's oscillation: the arm
            holds the mean force, the cycle is an explicit arm period, and the evaluation
            window is while the module runs.
        learn: Learn a feed-forward from cycle to cycle by default (the push: a stroke
            meets the same tissue every cycle).
        alternate: On a two-arm station the hands take turns, half a cycle apart (the
            beat: two fists strike alternately); the technique's frequency is then the
            combined rate, each arm's cycle twice as long.
        lift_force: Under this desired force [N] the plan lifts the tool off the skin
            (the push at its stroke's near end), so no contact is expected there; 0: the
            tool is expected on the body wherever f_d > 0.
    """

    name: str
    profile: type[ForceProfile]
    motion: str
    stroke: bool = False
    position_mode: bool = False
    vibration: bool = False
    learn: bool = False
    alternate: bool = False
    lift_force: float = 0.0
    variants: Mapping[str, type[ForceProfile]] = field(
        default_factory=lambda: MappingProxyType({})
    )

    @property
    def profiles(self) -> dict[str, type[ForceProfile]]:
        """Every profile class by name, the default (``"fitted"``) first."""
        return {DEFAULT_PROFILE: self.profile, **self.variants}

    def profile_class(self, variant: str | None = None) -> type[ForceProfile]:
        """The profile class called ``variant`` (None: the default); UnknownName if none."""
        profiles = self.profiles
        try:
            return profiles[variant or DEFAULT_PROFILE]
        except (KeyError, TypeError):
            raise UnknownName(f"{self.name} profile", variant, tuple(profiles)) from None


#: Name of each technique's default profile (the shape fitted to Table I).
DEFAULT_PROFILE = "fitted"


#: Every technique by name, in the order of the seed paper's tables.
TECHNIQUE_REGISTRY: dict[str, Technique] = {
    t.name: t
    for t in (
        Technique("beat", BeatProfile, "strike", stroke=True, position_mode=True,
                  alternate=True),
        Technique("press", PressPlateauProfile, "normal",
                  variants=MappingProxyType({"paper-eq5": PressProfile})),
        Technique("push", PushProfile, "sweep", stroke=True, learn=True, lift_force=5.0),
        Technique("vibrate", VibrateProfile, "hold", vibration=True),
    )
}
TECHNIQUES: tuple[str, ...] = tuple(TECHNIQUE_REGISTRY)


def get_technique(name: str) -> Technique:
    """The technique called ``name``; :class:`UnknownTechnique` (listing them) if none."""
    try:
        return TECHNIQUE_REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownTechnique(str(name), TECHNIQUE_REGISTRY) from None


__all__ = ["DEFAULT_PROFILE", "TECHNIQUES", "TECHNIQUE_REGISTRY", "Technique", "get_technique"]
