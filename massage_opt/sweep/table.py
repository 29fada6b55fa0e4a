"""The results table of a sweep: one CSV row per finished case, appended as each finishes.

A plain CSV (a header row of :data:`~massage_opt.sweep.case.COLUMNS`, ``pandas.read_csv``
reads it) that grows one complete, flushed line per case, so an interrupted sweep leaves
every finished case on disk and nothing else. A line the interruption cut short (no line
end, or the wrong number of fields) is dropped when the table is opened again, and that
case runs again.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from massage_opt._io import output_error, write_text_atomic
from massage_opt.errors import FileFormatError
from massage_opt.sweep.case import COLUMNS

_INTS = frozenset({"seed", "cells", "cells_plate", "cells_wrist", "cells_f_d",
                   "safety_events", "periods_to_stop"})  # fmt: skip
_BOOLS = frozenset({"completed"})
_TEXT = frozenset({"id", "technique", "target", "tissue_region", "fault", "plan", "region",
                   "status", "failure", "error", "limit_region", "first_event"})  # fmt: skip


class ResultsTable:
    """The rows of a results CSV, read at construction and appended to by :meth:`append`.

    Attributes:
        path: The CSV file.
        rows: Case id -> its record, in the file's order.
        dropped: Lines dropped as cut short by an interruption.

    Raises:
        FileFormatError: The file exists but is not a results table (another header).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.rows: dict[str, dict[str, Any]] = {}
        self.dropped = 0
        if self.path.exists():
            self._read()
        else:
            write_text_atomic(self.path, _line(COLUMNS))

    def _read(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        lines = text.splitlines(keepends=True)
        if not lines or next(csv.reader([lines[0]])) != list(COLUMNS):
            raise FileFormatError(
                self.path, "not a sweep results table (its header differs from this "
                "version's columns); write to a new --out",
            )  # fmt: skip
        kept = [lines[0]]
        for line in lines[1:]:
            fields = next(csv.reader([line]), [])
            if not line.endswith("\n") or len(fields) != len(COLUMNS):
                self.dropped += 1  # cut short: its case runs again
                continue
            row = {name: _parse(name, value) for name, value in zip(COLUMNS, fields, strict=True)}
            self.rows[row["id"]] = row
            kept.append(line)
        if self.dropped:
            write_text_atomic(self.path, "".join(kept))

    def append(self, record: Mapping[str, Any]) -> None:
        """Add one case's record as one complete line, on disk before this returns."""
        line = _line([_format(record.get(name)) for name in COLUMNS])
        try:
            with open(self.path, "a", encoding="utf-8", newline="") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise output_error(self.path, exc) from exc
        self.rows[str(record["id"])] = {name: record.get(name) for name in COLUMNS}

    def __contains__(self, case_id: object) -> bool:
        return case_id in self.rows

    def ordered(self, ids: Iterable[str]) -> list[dict[str, Any]]:
        """The rows of ``ids`` that are in the table, in that order."""
        return [self.rows[i] for i in ids if i in self.rows]


def _line(fields: Iterable[str]) -> str:
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(list(fields))
    return out.getvalue()


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(float(value))  # exact: a resumed row equals the one written
    return str(value)


def _parse(name: str, text: str) -> Any:
    if text == "":
        return "" if name in ("failure", "first_event") else None
    if name in _TEXT:
        return text
    if name in _BOOLS:
        return text == "true"
    if name in _INTS:
        return int(text)
    return float(text)


__all__ = ["ResultsTable"]
