"""Force recordings: a CSV format for instrument exports, synthetic expert-like records,
and fitting a technique's force profile to a recording.

File format written (the CSV dialect of :mod:`massage_opt._csv`)::

    # format: "massage_opt.recording"
    # version: 1
    # synthetic: true
    # technique: "press"
    # source: "synthetic: Table I fit of press + Gaussian noise 0.1 N at 1000 Hz"
    # description: ""
    # meta: {}
    time_s,force_N
    0.000000,25.390000
    0.001000,25.500000
    ...

Header values are JSON: ``synthetic`` true or false (generated data is never presented as
measured), ``technique`` a name or null, ``source`` and ``description`` text, ``meta`` an
object of other metadata (text values). Time [s] and force [N] are written with 6 decimals.

Files read (:func:`load_recording`): that format, and what people write by hand or export
from an instrument, read leniently:

- Lines starting with ``#`` before the header row are metadata, ``key: value`` each
  (``synthetic``, ``technique``, ``source``, ``description``; other keys are kept in
  ``Recording.meta``; lines without a colon are comments). A file without
  ``# synthetic: true`` (also ``yes``, ``1``) is taken as measured. This is also the format
  massage_opt wrote before version 1 (``# massage_opt recording`` first).
- The header row names the columns, comma-separated (tab and semicolon also work). The
  time column is ``time_s`` (also accepted: ``time``, ``t``, ``time [s]``, ``time(s)``,
  ``time_ms`` and ``time [ms]`` in milliseconds), the force column ``force_N`` (also:
  ``force``, ``f``, ``fz``, ``force [N]``, ``force(N)``); matching ignores case and quotes,
  other columns are ignored.
- A file without a header row (its first row all numbers) must have exactly two columns:
  time [s], force [N].
- Blank lines and ``#`` lines among the rows are skipped.

In both: time [s] strictly increasing, force [N] finite, at least 2 rows. Malformed files
raise :class:`~massage_opt.errors.FileFormatError` naming the problem (missing column,
non-numeric value, NaN, non-monotonic time, empty file) and its line. Files are written
atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import json
import logging
import os
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt._csv import Table, parse_csv, read_text, sniff_format, write_csv
from massage_opt._validate import finite_array
from massage_opt.analysis.features import Features, features
from massage_opt.errors import FileFormatError, InvalidInput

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
_SEPARATORS = (",", "\t", ";")

RECORDING_FORMAT = "massage_opt.recording"
RECORDING_VERSION = 1
#: Header keys of the format with a field of their own in :class:`Recording`.
_KNOWN_KEYS = ("format", "version", "synthetic", "technique", "source", "description", "meta")
#: What to do with another kind of massage_opt file handed to :func:`load_recording`.
_OTHER_KINDS = {
    "massage_opt.run_log": "a run log: read it with massage_opt.sim.load_run_log "
    "(massage-opt analyze reads run logs too)",
    "massage_opt.trajectory": "a trajectory: read it with massage_opt.timing.load_trajectory",
}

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
    header = {
        "format": RECORDING_FORMAT,
        "version": RECORDING_VERSION,
        "synthetic": bool(rec.synthetic),
        "technique": rec.technique or None,
        "source": str(rec.source),
        "description": str(rec.description),
        "meta": {str(k): str(v) for k, v in rec.meta.items()},
    }
    rows = ([f"{t:.6f}", f"{f:.6f}"] for t, f in zip(rec.t, rec.force, strict=True))
    return write_csv(path, header, ["time_s", "force_N"], rows)


def load_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording CSV: the format :func:`save_recording` writes, or a hand-made or
    exported file (see the module docstring for what is accepted).

    Raises:
        FileFormatError: missing file or column, empty file, non-numeric value, NaN,
            non-monotonic time, another kind of massage_opt file.
    """
    path = Path(path)
    text = read_text(path)
    if sniff_format(text) is not None:
        return _load_formatted(path, text)
    return _load_lenient(path, text)


# -- the massage_opt format ----------------------------------------------------------------
def _check_header(table: Table) -> None:
    header = table.header
    kind = header.get("format")
    if kind != RECORDING_FORMAT:
        hint = f"; {_OTHER_KINDS[kind]}" if kind in _OTHER_KINDS else ""
        raise FileFormatError(
            table.path,
            f"not a recording file: format is {kind!r}, expected {RECORDING_FORMAT!r}{hint}",
        )
    version = header.get("version")
    if version != RECORDING_VERSION or isinstance(version, bool):
        raise table.error(
            f"unsupported version {version!r} (this library reads version {RECORDING_VERSION})",
            "version" if "version" in header else None,
        )
    if not isinstance(header.get("synthetic", False), bool):
        raise table.error(
            f"header 'synthetic' must be true or false, not {header['synthetic']!r}", "synthetic"
        )
    if not isinstance(header.get("technique"), (str, type(None))):
        raise table.error("header 'technique' must be a name or null", "technique")
    for key in ("source", "description"):
        if not isinstance(header.get(key, ""), str):
            raise table.error(f"header {key!r} must be a JSON string", key)
    if not isinstance(header.get("meta", {}), dict):
        raise table.error("header 'meta' must be a JSON object", "meta")


def _load_formatted(path: Path, text: str) -> Recording:
    table = parse_csv(path, text, check_header=_check_header)
    header = table.header
    names = [c.strip().strip('"').lower() for c in table.columns]
    time_col, force_col = _find_columns(path, names)
    _check_rows(path, len(table.body))
    values = table.floats([table.columns[time_col], table.columns[force_col]])
    t = values[:, 0] * _TIME_COLUMNS[names[time_col]]
    f = values[:, 1]
    _check_values(path, t, f, table.lines)
    meta = {str(k): _text(v) for k, v in header.get("meta", {}).items()}
    meta.update({k: _text(v) for k, v in header.items() if k not in _KNOWN_KEYS})
    return Recording(
        t=t,
        force=f,
        synthetic=bool(header.get("synthetic", False)),
        source=header.get("source") or str(path),
        description=header.get("description", ""),
        technique=header.get("technique") or None,
        meta=meta,
    )


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True)


# -- hand-made and exported files ---------------------------------------------------------
def _load_lenient(path: Path, text: str) -> Recording:
    meta: dict[str, str] = {}
    header: list[str] | None = None
    # the data lines as text, with their numbers: a list of cells per row took 530 bytes a
    # row (a 2-million-row file: 1.06 GB, 11 s)
    body: list[str] = []
    numbers = array("l")
    sep = ","
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if header is None and line.startswith("#"):
            key, colon, entry = line.lstrip("#").partition(":")
            if colon:
                meta[key.strip().lower()] = entry.strip()
            continue
        if header is None:
            sep = next((s for s in _SEPARATORS if s in line), ",")
            cells = [c.strip().strip('"') for c in line.split(sep)]
            if _numbers(cells):  # no header row: the columns are time [s], force [N]
                if len(cells) != 2:
                    raise FileFormatError(
                        path,
                        f"line {number}: no header row and {len(cells)} columns; a file "
                        "without a header row has exactly two columns, time [s] and force "
                        "[N] (or add a header row 'time_s,force_N')",
                    )
                header = ["time_s", "force_n"]
                body.append(line)
                numbers.append(number)
            else:
                header = [c.lower() for c in cells]
            continue
        if line.startswith("#"):
            continue
        body.append(line)
        numbers.append(number)
    del text
    if header is None:
        raise FileFormatError(
            path, "empty file: expected a header row 'time_s,force_N' and data rows"
        )
    time_col, force_col = _find_columns(path, header)
    _check_rows(path, len(body))
    scale = _TIME_COLUMNS[header[time_col]]
    try:  # NumPy's C reader; a cell that is not a number is then found row by row
        values = np.loadtxt(body, delimiter=sep, usecols=(time_col, force_col), dtype=float,
                            ndmin=2, comments=None)  # fmt: skip
        t, f = values[:, 0].copy(), values[:, 1].copy()
    except ValueError:
        t, f = _by_row(path, body, numbers, sep, time_col, force_col)
    t *= scale
    _check_values(path, t, f, numbers)
    known = {"synthetic", "technique", "source", "description"}
    return Recording(
        t=t,
        force=f,
        synthetic=meta.get("synthetic", "false").lower() in ("true", "yes", "1"),
        source=meta.get("source", str(path)),
        description=meta.get("description", ""),
        technique=meta.get("technique") or None,
        meta={k: v for k, v in meta.items() if k not in known},
    )


def _by_row(path: Path, body: Sequence[str], numbers: Sequence[int], sep: str, time_col: int,
            force_col: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The time and force columns read row by row, raising at the first cell that is not
    a finite number (the time's before the force's)."""
    t, f = np.empty(len(body)), np.empty(len(body))
    for k, (number, line) in enumerate(zip(numbers, body, strict=True)):
        cells = line.split(sep)
        for col, out, name in ((time_col, t, "time"), (force_col, f, "force")):
            try:
                value = float(cells[col])
            except (IndexError, ValueError):
                cell = cells[col].strip() if col < len(cells) else "<missing>"
                raise FileFormatError(
                    path, f"line {number}: {name} value {cell!r} is not a number"
                ) from None
            if not np.isfinite(value):
                raise FileFormatError(path, _not_finite(number, name, value))
            out[k] = value
    return t, f


def _numbers(cells: list[str]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True


# -- shared checks ------------------------------------------------------------------------
def _find_columns(path: Path, header: list[str]) -> tuple[int, int]:
    """Positions of the time and force columns in ``header`` (names in lower case)."""
    time_col = next((i for i, c in enumerate(header) if c in _TIME_COLUMNS), None)
    force_col = next((i for i, c in enumerate(header) if c in _FORCE_COLUMNS), None)
    if time_col is None or force_col is None:
        what = "time column 'time_s'" if time_col is None else "force column 'force_N'"
        raise FileFormatError(
            path, f"missing {what}; the header has columns {header} (expected 'time_s,force_N')"
        )
    return time_col, force_col


def _check_rows(path: Path, n: int) -> None:
    if n == 0:
        raise FileFormatError(path, "no data rows after the header")
    if n < 2:
        raise FileFormatError(path, "only one data row; a recording needs at least 2")


def _not_finite(line: int, name: str, value: float) -> str:
    return f"line {line}: {name} is {value} (NaN or infinite values are not allowed)"


def _check_values(path: Path, t: np.ndarray, f: np.ndarray, lines: Sequence[int]) -> None:
    """Finite values (checked row by row, time first) and strictly increasing times."""
    bad = np.flatnonzero(~(np.isfinite(t) & np.isfinite(f)))
    if bad.size:
        k = int(bad[0])
        name, value = ("time", t[k]) if not np.isfinite(t[k]) else ("force", f[k])
        raise FileFormatError(path, _not_finite(lines[k], name, float(value)))
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0])
        raise FileFormatError(
            path,
            f"line {lines[k + 1]}: time {t[k + 1]:.6g} s does not "
            f"increase after {t[k]:.6g} s (times must be strictly increasing)",
        )


__all__ = [
    "RECORDING_FORMAT",
    "RECORDING_VERSION",
    "SYNTHETIC_NOISE",
    "SYNTHETIC_RATE",
    "Recording",
    "load_recording",
    "save_recording",
]
