"""Digital models of the massage techniques: parametric desired-force profiles f_d(t).

``TECHNIQUES`` lists the techniques of the seed paper. ``force_profile(name, **params)``
builds a profile with the given parameters; ``fitted_profile(name)`` returns the profile
fitted to the expert's Table I (shipped in ``massage_opt/data/fitted_profiles.json``,
cached in memory after the first call).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from massage_opt.techniques.base import ForceProfile
from massage_opt.techniques.beat import BeatProfile
from massage_opt.techniques.fit import (
    PROFILE_CLASSES,
    VARIANT_CLASSES,
    ProfileFit,
    fit_profile,
    load_fitted,
    profile_class,
)
from massage_opt.techniques.press import PressPlateauProfile, PressProfile
from massage_opt.techniques.push import PushProfile
from massage_opt.techniques.technique import (
    DEFAULT_PROFILE,
    TECHNIQUE_REGISTRY,
    TECHNIQUES,
    Technique,
    get_technique,
)
from massage_opt.techniques.vibrate import VibrateProfile


def force_profile(technique: str, variant: str | None = None, **params: Any) -> ForceProfile:
    """A profile of ``technique`` (its ``variant``, default the fitted shape): the Table I
    fit with ``params`` overriding its values (names and units in ``PARAM_UNITS``)."""
    base = fitted_profile(technique, variant).params
    return profile_class(technique, variant).from_params({**base, **params})


def fitted_profile(technique: str, variant: str | None = None) -> ForceProfile:
    """The profile of ``technique`` fitted to Table I (fast: loaded once, then cached);
    ``variant`` names an alternative shape (the press's ``"paper-eq5"``)."""
    profile_class(technique, variant)  # UnknownTechnique / UnknownName for a bad name
    fitted = _fitted()
    return fitted[f"{technique}/{variant}" if variant and variant != DEFAULT_PROFILE
                  else technique]  # fmt: skip


def _keys() -> set[str]:
    return set(TECHNIQUES) | {f"{k}/{v}" for k, named in VARIANT_CLASSES.items() for v in named}


@lru_cache(maxsize=1)
def _fitted() -> dict[str, ForceProfile]:
    shipped = load_fitted()
    if shipped is not None and set(shipped) == _keys():
        return shipped
    out = {k: fit_profile(k).profile for k in TECHNIQUES}
    for k, named in VARIANT_CLASSES.items():
        out.update({f"{k}/{v}": fit_profile(k, variant=v).profile for v in named})
    return out


__all__ = [
    "PROFILE_CLASSES",
    "TECHNIQUES",
    "TECHNIQUE_REGISTRY",
    "Technique",
    "BeatProfile",
    "ForceProfile",
    "PressPlateauProfile",
    "PressProfile",
    "ProfileFit",
    "PushProfile",
    "VibrateProfile",
    "fit_profile",
    "get_technique",
    "fitted_profile",
    "force_profile",
]
