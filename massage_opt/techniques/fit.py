"""Fit a technique's force profile so that its features match a target row (Table I).

The frequency parameter is set from the target frequency (``period_params``); the free
parameters (``FREE``, within ``BOUNDS``) are found by ``scipy.optimize.least_squares``
(trust-region reflective) on the residuals ``(feature - target) / tolerance`` of the
shape's ``FIT_FEATURES``, the tolerance being that of the comparison rule, so a residual
of magnitude <= 1 is a passing cell. Features are the exact moments of one period
(``ForceProfile.moments``); the achieved features are then measured on a sampled record
with :func:`~massage_opt.analysis.features.features`, frequency included.

Table I fits are shipped in ``massage_opt/data/fitted_profiles.json``; regenerate it with
``python -m massage_opt.techniques.fit`` after changing a shape or the table.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import optimize

from massage_opt._io import write_text_atomic
from massage_opt.analysis.compare import DEFAULT_RULE, Comparison, ToleranceRule, compare
from massage_opt.analysis.features import FEATURE_NAMES, Features
from massage_opt.analysis.reference import EXPERT
from massage_opt.errors import InvalidInput, UnknownTechnique
from massage_opt.techniques.base import ForceProfile
from massage_opt.techniques.technique import TECHNIQUE_REGISTRY, get_technique

logger = logging.getLogger(__name__)

PROFILE_CLASSES: Mapping[str, type[ForceProfile]] = {
    name: t.profile for name, t in TECHNIQUE_REGISTRY.items()
}

FITTED_JSON = Path(__file__).resolve().parent.parent / "data" / "fitted_profiles.json"

#: Sample rate [Hz] and length [periods] of the record the achieved features are measured on.
CHECK_RATE = 1000.0
CHECK_CYCLES = 20.0
#: Another harmonic may reach this fraction of the nominal one before the fit is penalized.
DOMINANCE_MARGIN = 0.9
DOMINANCE_WEIGHT = 10.0
#: Share of its tolerance a fitted cell may use before it costs OVER_WEIGHT more per unit.
FIT_MARGIN = 0.75
OVER_WEIGHT = 10.0


@dataclass(frozen=True)
class ProfileFit:
    """Result of :func:`fit_profile`.

    Attributes:
        technique: Technique name.
        profile: The fitted profile.
        target: The seven target features (units as ``FEATURE_UNITS``).
        achieved: Features of the fitted profile sampled at ``CHECK_RATE`` for
            ``CHECK_CYCLES`` periods.
        comparison: ``achieved`` against ``target`` under ``rule`` (7 cells).
        residuals: ``(feature - target) / tolerance`` of each fitted feature [-].
        harmonic_ratio: Largest other harmonic over the nominal one [-] (< 1: the dominant
            frequency is the nominal one).
        unmatched: Features the shape is documented not to reach, with the reason
            (only for Table I targets; empty otherwise).
        success: The optimizer converged.
        status: scipy's status code.
        message: scipy's message.
        cost: Half the sum of squared residuals at the solution [-].
        nfev: Function evaluations.
        solve_time: Wall time of the optimization [s].
    """

    technique: str
    profile: ForceProfile
    target: dict[str, float]
    achieved: Features
    comparison: Comparison
    residuals: dict[str, float]
    harmonic_ratio: float
    unmatched: dict[str, str]
    success: bool
    status: int
    message: str
    cost: float
    nfev: int
    solve_time: float


#: The named alternative profiles, ``{technique: {variant: class}}`` (the press's eq. 5).
VARIANT_CLASSES: Mapping[str, Mapping[str, type[ForceProfile]]] = {
    name: t.variants for name, t in TECHNIQUE_REGISTRY.items() if t.variants
}


def profile_class(technique: str, variant: str | None = None) -> type[ForceProfile]:
    """The profile class of ``technique``: its default, or the alternative ``variant``."""
    if technique not in PROFILE_CLASSES:
        raise UnknownTechnique(str(technique), PROFILE_CLASSES)
    return get_technique(technique).profile_class(variant)


def fit_profile(
    technique: str,
    target: Any = None,
    rule: ToleranceRule = DEFAULT_RULE,
    *,
    initial: ForceProfile | None = None,
    variant: str | None = None,
) -> ProfileFit:
    """Fit the profile of ``technique`` to the features ``target``.

    Args:
        technique: One of ``beat``, ``press``, ``push``, ``vibrate``.
        target: Seven features (a ``FeatureRow``, ``Features`` or mapping); default the
            technique's Table I row.
        rule: Tolerance rule that scales the residuals and judges the result.
        initial: Start point (default: the class defaults, i.e. near the Table I fit).
        variant: An alternative profile of the technique (e.g. the press's
            ``"paper-eq5"``); default its fitted shape.

    Returns:
        The :class:`ProfileFit` with the profile and its diagnostics.
    """
    cls = type(initial) if initial is not None else profile_class(technique, variant)
    is_expert = target is None
    row = EXPERT[technique] if is_expert else target
    want = compare({technique: row}, {technique: row}, rule)  # validates the row
    target_values = {c.feature: c.reference for c in want.cells}
    if target_values["frequency"] <= 0:
        raise InvalidInput("target.frequency", target_values["frequency"], "a frequency > 0 Hz")
    fixed = {**(initial or cls()).params, **cls.period_params(target_values["frequency"])}
    scale = np.array([rule.tolerance(f, target_values[f]) or 1.0 for f in cls.FIT_FEATURES])
    goal = np.array([target_values[f] for f in cls.FIT_FEATURES])
    lower = np.array([cls.BOUNDS[p][0] for p in cls.FREE])
    upper = np.array([cls.BOUNDS[p][1] for p in cls.FREE])
    x0 = np.clip([fixed[p] for p in cls.FREE], lower, upper)
    # Fitting in unit box coordinates keeps the finite-difference steps sensible for
    # parameters in N and in ms alike.
    span = upper - lower

    def build(z: np.ndarray) -> ForceProfile:
        return cls.from_params({**fixed, **dict(zip(cls.FREE, lower + z * span, strict=True))})

    def residuals(z: np.ndarray) -> np.ndarray:
        try:
            profile = build(z)
        except InvalidInput:
            return np.full(goal.size + 1, 1e3)  # a parameter combination the shape rejects
        m = profile.moments()
        # The frequency cell is the spectrum's largest peak: keep the nominal frequency
        # ahead of every other harmonic (by DOMINANCE_MARGIN) or the peak jumps.
        jump = max(0.0, profile.harmonic_ratio() - DOMINANCE_MARGIN) * DOMINANCE_WEIGHT
        r = (np.array([m[f] for f in cls.FIT_FEATURES]) - goal) / scale
        # Least squares alone may leave one cell outside its tolerance to pull the others
        # to the centre (the press: skew against max); beyond FIT_MARGIN a cell costs more.
        over = OVER_WEIGHT * np.maximum(np.abs(r) - FIT_MARGIN, 0.0)
        return np.concatenate([r, over, [jump]])

    start = time.perf_counter()
    result = optimize.least_squares(
        residuals,
        (x0 - lower) / span,
        bounds=(0.0, 1.0),
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-10,
    )
    solve_time = time.perf_counter() - start
    profile = build(result.x)
    achieved = profile.features(CHECK_RATE, CHECK_CYCLES)
    comparison = compare({technique: achieved}, {technique: target_values}, rule)
    logger.info(
        "fitted %s in %.3f s (%d evaluations): %s",
        technique,
        solve_time,
        result.nfev,
        profile.params,
    )
    return ProfileFit(
        technique=technique,
        profile=profile,
        target=target_values,
        achieved=achieved,
        comparison=comparison,
        residuals={
            f: float(r)
            for f, r in zip(cls.FIT_FEATURES, result.fun[: len(cls.FIT_FEATURES)], strict=True)
        },
        harmonic_ratio=profile.harmonic_ratio(),
        unmatched=dict(cls.EXPERT_UNMATCHED) if is_expert else {},
        success=bool(result.success),
        status=int(result.status),
        message=str(result.message),
        cost=float(result.cost),
        nfev=int(result.nfev),
        solve_time=solve_time,
    )


def load_fitted(path: Path = FITTED_JSON) -> dict[str, ForceProfile] | None:
    """The shipped Table I fits, ``{technique: profile}`` and ``{"technique/variant":
    profile}`` for the alternatives, or None when the file is missing or was made from
    another table or another set of parameters."""
    try:
        data = json.loads(Path(path).read_text())
        if data.get("table") != {k: EXPERT[k].to_dict() for k in PROFILE_CLASSES}:
            logger.warning("%s was fitted to another table; refitting", path)
            return None
        out = {k: profile_class(k).from_params(v) for k, v in data["profiles"].items()}
        for k, named in data.get("variants", {}).items():
            out.update({f"{k}/{v}": profile_class(k, v).from_params(p) for v, p in named.items()})
        return out
    except (OSError, ValueError, KeyError, TypeError) as exc:
        logger.info("no usable fitted profiles in %s (%s); fitting", path, exc)
        return None


def write_fitted(path: Path = FITTED_JSON) -> dict[str, ProfileFit]:
    """Fit the four profiles to Table I and write them to ``path`` atomically."""
    fits = {k: fit_profile(k) for k in PROFILE_CLASSES}
    variants = {
        k: {v: fit_profile(k, variant=v) for v in named} for k, named in VARIANT_CLASSES.items()
    }
    data = {
        "generated_by": "python -m massage_opt.techniques.fit",
        "reference": EXPERT["beat"].source,
        "table": {k: EXPERT[k].to_dict() for k in PROFILE_CLASSES},
        "units": {k: dict(profile_class(k).PARAM_UNITS) for k in PROFILE_CLASSES},
        "profiles": {k: fit.profile.params for k, fit in fits.items()},
        "score": {k: f"{fit.comparison.score}/{fit.comparison.total}" for k, fit in fits.items()},
        "variants": {
            k: {v: fit.profile.params for v, fit in named.items()} for k, named in variants.items()
        },
        "variant_units": {
            k: {v: dict(fit.profile.PARAM_UNITS) for v, fit in named.items()}
            for k, named in variants.items()
        },
        "variant_score": {
            k: {v: f"{fit.comparison.score}/{fit.comparison.total}" for v, fit in named.items()}
            for k, named in variants.items()
        },
    }
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")
    return fits


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - maintenance script
    """Regenerate the shipped fits and print the table against Table I."""
    fits = write_fitted(Path(argv[0]) if argv else FITTED_JSON)
    measured = {k: fit.achieved for k, fit in fits.items()}
    print(compare(measured).table())
    for k, fit in fits.items():
        print(k, fit.profile.params, f"{fit.solve_time:.2f} s", fit.message)
    return 0


__all__ = [
    "FEATURE_NAMES",
    "FITTED_JSON",
    "PROFILE_CLASSES",
    "ProfileFit",
    "VARIANT_CLASSES",
    "fit_profile",
    "load_fitted",
    "profile_class",
    "write_fitted",
]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
