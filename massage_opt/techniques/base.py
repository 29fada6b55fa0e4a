"""The small abstract base of every technique's desired-force profile f_d(t)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import fields
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.analysis.features import Features, features, shape_moments
from massage_opt.errors import InvalidInput


class ForceProfile(ABC):
    """A periodic desired contact force f_d(t) [N] of one massage technique.

    Subclasses are frozen dataclasses whose fields are the parameters (SI units, listed in
    ``PARAM_UNITS``). ``FREE`` names the parameters a fit adjusts, ``BOUNDS`` their ranges,
    ``FIT_FEATURES`` the features the fit matches; the frequency parameter is set from the
    target frequency by :meth:`period_params`, not searched.

    The force is compressive, so f_d is clipped at 0 N: a profile never pulls.
    """

    technique: ClassVar[str]
    PARAM_UNITS: ClassVar[Mapping[str, str]]
    FREE: ClassVar[tuple[str, ...]]
    BOUNDS: ClassVar[Mapping[str, tuple[float, float]]]
    FIT_FEATURES: ClassVar[tuple[str, ...]]
    #: Features of Table I this shape cannot match, with the reason (see the module docs).
    EXPERT_UNMATCHED: ClassVar[Mapping[str, str]] = MappingProxyType({})

    @property
    @abstractmethod
    def period(self) -> float:
        """Duration of one technique cycle [s]."""

    @property
    @abstractmethod
    def frequency(self) -> float:
        """Nominal dominant frequency of the profile [Hz]."""

    @classmethod
    @abstractmethod
    def period_params(cls, frequency: float) -> dict[str, float]:
        """The parameters that give the profile the dominant frequency ``frequency`` [Hz]."""

    @abstractmethod
    def _force(self, phase_time: np.ndarray) -> np.ndarray:
        """f_d [N] at times within one period, ``0 <= phase_time < period`` [s]."""

    @property
    def params(self) -> dict[str, float]:
        """The parameters as ``{name: value}`` (units in ``PARAM_UNITS``)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ForceProfile:
        """Build a profile from a ``params`` dict (unknown keys are rejected)."""
        names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
        extra = sorted(set(params) - set(names))
        if extra:
            raise InvalidInput("params", extra, f"parameters of {cls.__name__}: {names}")
        values = {}
        for k, v in params.items():
            try:
                values[k] = float(v)
            except (TypeError, ValueError):
                raise InvalidInput(k, v, f"a number [{cls.PARAM_UNITS.get(k, '-')}]") from None
        return cls(**values)

    def __call__(self, t: Any) -> np.ndarray:
        """Desired force f_d [N] at times ``t`` [s] (any shape, any spacing; periodic)."""
        tt = finite_array("t", t)
        return np.maximum(self._force(np.mod(tt, self.period)), 0.0)

    def moments(self, samples: int = 20000) -> dict[str, float]:
        """max, min, mean, std [N], skew, excess kurtosis [-] over one period, from
        ``samples`` midpoint samples (exact for a long record of whole periods)."""
        u = (np.arange(samples) + 0.5) * (self.period / samples)
        f = np.maximum(self._force(u), 0.0)
        skew, kurtosis = shape_moments(f)
        return {
            "max": float(f.max()),
            "min": float(f.min()),
            "mean": float(f.mean()),
            "std": float(f.std()),
            "skew": skew,
            "kurtosis": kurtosis,
        }

    def harmonic_ratio(self, samples: int = 20000, harmonics: int = 50) -> float:
        """Largest Fourier amplitude of another harmonic of the period over that of the
        nominal frequency [-]: below 1, the spectrum's dominant peak is the nominal
        frequency."""
        u = (np.arange(samples) + 0.5) * (self.period / samples)
        c = np.abs(np.fft.rfft(np.maximum(self._force(u), 0.0)))[1 : harmonics + 1]
        k0 = int(round(self.frequency * self.period))
        nominal = c[k0 - 1]
        others = np.delete(c, k0 - 1)
        return float(np.max(others) / nominal) if nominal > 0 else float("inf")

    def features(self, rate: float = 1000.0, cycles: float = 20.0) -> Features:
        """Features of the noiseless profile sampled at ``rate`` [Hz] for ``cycles`` periods."""
        positive("rate", rate)
        positive("cycles", cycles)
        t = np.arange(int(round(cycles * self.period * rate))) / rate
        return features(self(t), rate)


def rise(x: np.ndarray) -> np.ndarray:
    """Raised-cosine step: 0 for x <= 0, 1 for x >= 1, smooth (C1) in between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def check_params(profile: Any, **conditions: tuple[bool, str]) -> None:
    """Raise InvalidInput for the first parameter that is not a finite number or whose
    condition is False."""
    for f in fields(profile):
        value = getattr(profile, f.name)
        if not isinstance(value, (int, float, np.number)) or not np.isfinite(value):
            unit = profile.PARAM_UNITS.get(f.name, "-")
            raise InvalidInput(f.name, value, f"a finite number [{unit}]")
    for name, (ok, expected) in conditions.items():
        if not ok:
            raise InvalidInput(name, getattr(profile, name, None), expected)


class RateProfile(ForceProfile):
    """A profile with one cycle per period at its field ``rate`` [Hz] (beat, push)."""

    rate: float

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @property
    def frequency(self) -> float:
        return self.rate

    @classmethod
    def period_params(cls, frequency: float) -> dict[str, float]:
        return {"rate": float(frequency)}


__all__ = ["ForceProfile", "RateProfile", "check_params", "rise"]
