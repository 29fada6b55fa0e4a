"""Force recordings: a CSV format for instrument exports, synthetic expert-like records,
and fitting a technique's force profile to a recording.

File format (UTF-8 text)::

    # massage_opt recording
    # synthetic: true
    # technique: press
    # source: synthetic: Table I fit of press + Gaussian noise 0.1 N at 1000 Hz
    # description: free text
    time_s,force_N
    0.000,25.39
    0.001,25.50
    ...

- Lines starting with ``#`` before the header are metadata, ``key: value`` each
  (``synthetic``, ``technique``, ``source``, ``description``; other keys are kept in
  ``Recording.meta``). A file without ``# synthetic: true`` is taken as measured.
- The header row names the columns, comma-separated (tab and semicolon also work). The
  time column is ``time_s`` (also accepted: ``time``, ``t``, ``time [s]``, ``time_ms`` in
  milliseconds), the force column ``force_N`` (also: ``force``, ``f``, ``fz``,
  ``force [N]``); matching ignores case, other columns are ignored.
- Time [s] strictly increasing, force [N] finite, at least 2 rows.

Malformed files raise :class:`~massage_opt.errors.FileFormatError` naming the problem
(missing column, non-numeric value, NaN, non-monotonic time, empty file) and its line.
Files are written atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from ._io import write_text_atomic
from ._validate import finite_array, positive
from .analysis.compare import DEFAULT_RULE, Comparison, ToleranceRule
from .analysis.features import Features, features
from .errors import FileFormatError, InvalidInput
from .techniques import fitted_profile
from .techniques.base import ForceProfile
from .techniques.fit import ProfileFit, fit_profile, profile_class

logger = logging.getLogger(__name__)

_TIME_COLUMNS = {
    "time_s": 1.0,
    "time": 1.0,
    "t": 1.0,
    "time [s]": 1.0,
    "time(s)": 1.0,
    "time_ms": 1e-3,
    "time [ms]": 1e-3,
}
_FORCE_COLUMNS = ("force_n", "force", "f", "fz", "force [n]", "force(n)")

#: Default sample rate of synthetic recordings [Hz]: resolves the beat's 10 ms ramps.
SYNTHETIC_RATE = 1000.0
#: Default instrument noise of synthetic recordings (standard deviation) [N], the order of
#: the FT 300-S datasheet's signal noise.
SYNTHETIC_NOISE = 0.1


@dataclass
class Recording:
    """A force record.

    Attributes:
        t: Sample times [s], shape (n,), strictly increasing.
        force: Force [N], shape (n,), compressive positive.
        synthetic: True for generated data; such data is never presented as measured.
        source: Where the data comes from (instrument, generator).
        description: Free text.
        technique: Technique name, if known.
        meta: Other metadata of the file header.
    """

    t: np.ndarray
    force: np.ndarray
    synthetic: bool = False
    source: str = ""
    description: str = ""
    technique: str | None = None
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = finite_array("t", self.t)
        self.force = finite_array("force", self.force, (self.t.size,))
        if self.t.ndim != 1 or self.t.size < 2:
            raise InvalidInput("t", f"shape {self.t.shape}", "a 1-D time vector of >= 2 samples")
        if np.any(np.diff(self.t) <= 0):
            raise InvalidInput("t", "non-increasing times", "strictly increasing times [s]")
        self.synthetic = bool(self.synthetic)

    @property
    def rate(self) -> float:
        """Median sample rate [Hz]."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Length of the record [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def label(self) -> str:
        """Short title, with ``synthetic`` when the data is synthetic."""
        what = self.technique or "recording"
        return f"{what} (synthetic)" if self.synthetic else what

    def features(self) -> Features:
        """Features of the record (see :func:`~massage_opt.analysis.features.features`)."""
        return features(self.force, t=self.t)


def save_recording(rec: Recording, path: str | os.PathLike[str]) -> Path:
    """Write ``rec`` as CSV (format in the module docstring), atomically. Returns the path."""
    path = Path(path)
    lines = ["# massage_opt recording", f"# synthetic: {'true' if rec.synthetic else 'false'}"]
    if rec.technique:
        lines.append(f"# technique: {rec.technique}")
    for key, value in (
        ("source", rec.source),
        ("description", rec.description),
        *sorted(rec.meta.items()),
    ):
        if value:
            lines.append(f"# {key}: {' '.join(str(value).splitlines())}")
    lines.append("time_s,force_N")
    body = "\n".join(f"{t:.6f},{f:.6f}" for t, f in zip(rec.t, rec.force, strict=True))
    return write_text_atomic(path, "\n".join(lines) + "\n" + body + "\n")


def load_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording CSV (format in the module docstring).

    Raises:
        FileFormatError: missing file or column, empty file, non-numeric value, NaN,
            non-monotonic time.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise FileFormatError(path, f"not a UTF-8 text file (byte {exc.start})") from exc
    meta: dict[str, str] = {}
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    sep = ","
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if header is None and line.startswith("#"):
            key, _, entry = line.lstrip("#").partition(":")
            if _:
                meta[key.strip().lower()] = entry.strip()
            continue
        if header is None:
            sep = next((s for s in (",", "\t", ";") if s in line), ",")
            header = [c.strip().strip('"').lower() for c in line.split(sep)]
            continue
        if line.startswith("#"):
            continue
        rows.append((number, line.split(sep)))
    if header is None:
        raise FileFormatError(
            path, "empty file: expected a header row 'time_s,force_N' and data rows"
        )
    time_col = next((i for i, c in enumerate(header) if c in _TIME_COLUMNS), None)
    force_col = next((i for i, c in enumerate(header) if c in _FORCE_COLUMNS), None)
    for col, what in ((time_col, "time column 'time_s'"), (force_col, "force column 'force_N'")):
        if col is None:
            raise FileFormatError(
                path,
                f"missing {what}; the header has columns {header} (expected 'time_s,force_N')",
            )
    time_col, force_col = cast(int, time_col), cast(int, force_col)  # both found above
    if not rows:
        raise FileFormatError(path, "no data rows after the header")
    if len(rows) < 2:
        raise FileFormatError(path, "only one data row; a recording needs at least 2")
    scale = _TIME_COLUMNS[header[time_col]]
    t = np.empty(len(rows))
    f = np.empty(len(rows))
    for k, (number, cells) in enumerate(rows):
        for col, out, name in ((time_col, t, "time"), (force_col, f, "force")):
            try:
                value = float(cells[col])
            except (IndexError, ValueError):
                cell = cells[col].strip() if col < len(cells) else "<missing>"
                raise FileFormatError(
                    path, f"line {number}: {name} value {cell!r} is not a number"
                ) from None
            if not np.isfinite(value):
                raise FileFormatError(
                    path,
                    f"line {number}: {name} is {value} (NaN or infinite values are not allowed)",
                )
            out[k] = value * (scale if name == "time" else 1.0)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise FileFormatError(
            path,
            f"line {rows[k + 1][0]}: time {t[k + 1]:.6g} s does not "
            f"increase after {t[k]:.6g} s (times must be strictly increasing)",
        )
    known = {"synthetic", "technique", "source", "description"}
    return Recording(
        t=t,
        force=f,
        synthetic=meta.get("synthetic", "false").lower() in ("true", "yes", "1"),
        source=meta.get("source", str(path)),
        description=meta.get("description", ""),
        technique=meta.get("technique") or None,
        meta={k: v for k, v in meta.items() if k not in known and k != "massage_opt recording"},
    )


def synthesize_recording(
    technique: str,
    duration: float | None = None,
    rate: float = SYNTHETIC_RATE,
    noise: float = SYNTHETIC_NOISE,
    seed: int | None = 0,
    *,
    profile: ForceProfile | None = None,
) -> Recording:
    """A **synthetic** expert-like recording: a force profile plus instrument noise.

    Args:
        technique: Technique name (its Table I fit is the default profile).
        duration: Length [s]; default ``max(60 s, 10 periods)``.
        rate: Sample rate [Hz]. The default 1 kHz draws the beat's 10 ms ramps; at 100 Hz
            (the FT 300-S stream) the Table I cells of the fits still pass, but the beat's
            ~20 ms hand change-over is only two samples wide.
        noise: Standard deviation of the white Gaussian instrument noise [N].
        seed: Seed of the noise generator (None: fresh entropy).
        profile: Profile to sample instead of the Table I fit.

    Returns:
        A :class:`Recording` with ``synthetic=True``; the force is clipped at 0 N because a
        force plate reads compression only.
    """
    profile = profile or fitted_profile(technique)
    if profile.technique != technique:
        raise InvalidInput("profile", profile.technique, f"a {technique} profile")
    rate = positive("rate", rate)
    noise = positive("noise", noise, allow_zero=True)
    duration = (
        max(60.0, 10.0 * profile.period) if duration is None else positive("duration", duration)
    )
    n = int(round(duration * rate))
    if n < 2:
        raise InvalidInput("duration", duration, f"at least 2 samples at {rate:g} Hz")
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    force = np.maximum(profile(t) + noise * rng.standard_normal(n), 0.0)
    return Recording(
        t=t,
        force=force,
        synthetic=True,
        source=(
            f"synthetic: {technique} profile {profile.params} + Gaussian noise "
            f"{noise:g} N at {rate:g} Hz (seed {seed})"
        ),
        description="synthetic expert-like recording, not measured data",
        technique=technique,
    )


@dataclass(frozen=True)
class TechniqueFit:
    """Result of :func:`fit_technique`.

    Attributes:
        technique: Technique name.
        measured: Features of the recording.
        fit: The profile fit to those features, with the optimizer's diagnostics.
        synthetic: Whether the recording was synthetic.
    """

    technique: str
    measured: Features
    fit: ProfileFit
    synthetic: bool

    @property
    def profile(self) -> ForceProfile:
        """The fitted profile."""
        return self.fit.profile

    @property
    def comparison(self) -> Comparison:
        """The fitted profile's features against the recording's (7 cells)."""
        return self.fit.comparison


def fit_technique(
    recording: Recording, technique: str | None = None, rule: ToleranceRule = DEFAULT_RULE
) -> TechniqueFit:
    """Fit the profile of ``technique`` (default: the recording's) to a recording's features.

    The profile's frequency is set from the recording's dominant frequency and its free
    parameters fitted to the recording's max/min/mean/std/skew/kurtosis (those the shape
    fits: ``FIT_FEATURES`` of its class), starting from the Table I fit.
    """
    if not isinstance(recording, Recording):
        raise InvalidInput("recording", type(recording).__name__, "a Recording")
    technique = technique or recording.technique
    if technique is None:
        raise InvalidInput("technique", None, "a technique name (the recording has none)")
    profile_class(technique)
    measured = recording.features()
    fit = fit_profile(technique, measured, rule, initial=fitted_profile(technique))
    return TechniqueFit(technique, measured, fit, recording.synthetic)


__all__ = [
    "SYNTHETIC_NOISE",
    "SYNTHETIC_RATE",
    "Recording",
    "TechniqueFit",
    "fit_technique",
    "load_recording",
    "save_recording",
    "synthesize_recording",
]
