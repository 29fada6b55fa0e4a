"""The one CSV dialect of massage_opt's tables (trajectories, run logs, recordings).

A file is UTF-8 text in three parts::

    # format: "massage_opt.run_log"
    # version: 1
    # period: 0.008
    # meta: {"region": "lumbar", "synthetic": true, "technique": "press"}
    t,q0,q1,...,phase
    0.000000,0.120000,...,approach
    ...

* header lines ``# key: <JSON value>``, one key per line: ``format`` (the file's kind,
  ``massage_opt.<kind>``) first, then ``version`` (an integer), then keys of the kind
  (``period``, ``joint_names``, ``meta``, ``synthetic``, ``technique``, ``source``...);
  values are JSON (objects with sorted keys), so strings are quoted;
* one column header row (comma separated, the column names);
* one row per sample, numbers as the writer formats them, a few text columns (such as
  ``phase``) without commas, quotes or line breaks.

Writing goes through the atomic writer (:func:`massage_opt._io.write_text_atomic`); reading
raises :class:`~massage_opt.errors.FileFormatError` naming the line (and the column) of what
is malformed. Each kind checks its own header keys and columns on the :class:`Table` this
module returns.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt._io import write_text_atomic
from massage_opt.errors import FileFormatError, InvalidInput

#: Prefix of every format name of this dialect.
FORMAT_PREFIX = "massage_opt."


def dumps(value: Any, name: str = "header") -> str:
    """``value`` as one line of JSON (sorted keys; NaN and infinity as Python writes them).

    Raises:
        InvalidInput: ``value`` is not JSON-serializable (``name`` names it).
    """
    try:
        return json.dumps(value, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, "JSON-serializable metadata") from exc


def format_csv(
    header: Mapping[str, Any], columns: Sequence[str], rows: Iterable[Sequence[object]]
) -> str:
    """The text of a file: ``header`` as ``# key: <JSON>`` lines in its order, the column
    header row, then ``rows`` (cells already formatted as the kind wants them; other cells
    are written with ``str``).

    Raises:
        InvalidInput: A header value is not JSON-serializable (named by its key).
    """
    buf = io.StringIO()
    for key, value in header.items():
        buf.write(f"# {key}: {dumps(value, str(key))}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(columns))
    writer.writerows(rows)
    return buf.getvalue()


def write_csv(
    path: str | os.PathLike[str],
    header: Mapping[str, Any],
    columns: Sequence[str],
    rows: Iterable[Sequence[object]],
) -> Path:
    """Write a file of this dialect (see :func:`format_csv`) atomically; return its path.

    The text is built before anything is written, so a header that cannot be serialized
    leaves no file (not even a temporary one).
    """
    # the atomic writer creates a missing folder (and removes it again if the write fails)
    return write_text_atomic(Path(path), format_csv(header, columns, rows))


def read_text(path: str | os.PathLike[str]) -> str:
    """The text of ``path`` (UTF-8, a leading byte-order mark dropped).

    Raises:
        FileFormatError: The file does not exist, cannot be read or is not UTF-8 text.
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8-sig")
    except FileNotFoundError as exc:
        raise FileFormatError(p, "cannot read the file: it does not exist") from exc
    except UnicodeDecodeError as exc:
        raise FileFormatError(p, f"not a UTF-8 text file (byte {exc.start})") from exc
    except OSError as exc:
        raise FileFormatError(p, f"cannot read the file ({exc.strerror or exc})") from exc


def sniff_format(text: str) -> str | None:
    """The format name of ``text`` if it is a file of this dialect, else ``None``.

    A file of this dialect starts (blank lines aside) with ``# format: "massage_opt...."``;
    a hand-made ``# format: csv`` comment (not JSON) is not one.
    """
    for line in text.splitlines():
        if not line.strip():
            continue
        key, sep, value = line[1:].partition(":") if line.startswith("#") else ("", "", "")
        if not sep or key.strip() != "format":
            return None
        try:
            name = json.loads(value)
        except json.JSONDecodeError:
            return None
        return name if isinstance(name, str) and name.startswith(FORMAT_PREFIX) else None
    return None


def sniff_file(path: str | os.PathLike[str]) -> str | None:
    """:func:`sniff_format` of the file's first lines; ``None`` if it cannot be read (the
    loader then reports why)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            head = fh.read(4096)
    except (OSError, UnicodeDecodeError):
        return None
    return sniff_format(head)


def check_format(
    path: str | os.PathLike[str], header: Mapping[str, Any], name: str, version: int, what: str
) -> None:
    """Check the ``format`` and ``version`` keys of a header.

    Raises:
        FileFormatError: ``not a <what> file: format is ..., expected ...`` or ``unsupported
            version ... (this library reads version ...)``.
    """
    if header.get("format") != name:
        raise FileFormatError(
            path, f"not a {what} file: format is {header.get('format')!r}, expected {name!r}"
        )
    found = header.get("version")
    if found != version or isinstance(found, bool):
        raise FileFormatError(
            path, f"unsupported version {found!r} (this library reads version {version})"
        )


@dataclass
class Table:
    """A file of this dialect, parsed: header, column names and the data lines as text.

    The data lines are kept as they are (about 60 bytes a line over their text) and split
    into cells only when asked (:attr:`rows`); :meth:`floats` reads numbers with NumPy's C
    reader: a 2-million-row recording takes some 150 MB, not the 1.2 GB of a list of cells
    per row.

    Attributes:
        path: The file (for error messages).
        header: The header values, by key, in file order.
        header_lines: Line number (1-based) of each header key.
        columns: Column names of the column header row.
        columns_line: Line number of the column header row.
        body: The data lines, as text.
    """

    path: Path
    header: dict[str, Any]
    header_lines: dict[str, int]
    columns: list[str]
    columns_line: int
    body: list[str] = field(default_factory=list, repr=False)

    @functools.cached_property
    def rows(self) -> list[list[str]]:
        """Data rows, each a list of cells (text)."""
        return [_cells(line) for line in self.body]

    @property
    def lines(self) -> range:
        """Line number (1-based) of each data row."""
        return range(self.columns_line + 1, self.columns_line + 1 + len(self.body))

    def error(self, problem: str, key: str | None = None) -> FileFormatError:
        """A :class:`FileFormatError` of this file, prefixed with the line of header ``key``."""
        line = self.header_lines.get(key) if key is not None else None
        return FileFormatError(self.path, f"line {line}: {problem}" if line else problem)

    def require(self, key: str) -> Any:
        """The value of header ``key``; raises :class:`FileFormatError` if it is missing."""
        if key not in self.header:
            raise FileFormatError(self.path, f"missing header key {key!r}")
        return self.header[key]

    def expect_columns(self, expected: Sequence[str], hint: str) -> None:
        """Check that the columns are exactly ``expected`` (``hint`` says what they should be,
        e.g. ``"t, q_<joint>..., phase"``)."""
        if self.columns != list(expected):
            missing = [c for c in expected if c not in self.columns]
            what = f"missing columns {missing}" if missing else "columns out of order or extra"
            raise FileFormatError(
                self.path,
                f"line {self.columns_line}: bad column header ({what}); expected {hint}",
            )

    def index(self, name: str) -> int:
        """Position of column ``name``."""
        try:
            return self.columns.index(name)
        except ValueError:
            raise FileFormatError(
                self.path, f"line {self.columns_line}: no column {name!r} in {self.columns}"
            ) from None

    def check_widths(self) -> None:
        """Every data row has one cell per column (``line N: k fields, expected W``)."""
        width = len(self.columns)
        for text, line in zip(self.body, self.lines, strict=True):
            n = text.count(",") + 1 if text and '"' not in text else len(_cells(text))
            if n != width:
                raise FileFormatError(self.path, f"line {line}: {n} fields, expected {width}")

    def floats(self, names: Sequence[str] | None = None) -> np.ndarray:
        """The named columns (default: all) as floats, shape (rows, len(names)); ``nan`` and
        ``inf`` are numbers here (the kind decides whether it takes them).

        Raises:
            FileFormatError: A row of the wrong width, or ``line N, column 'c': 'x' is not a
                number``.
        """
        names = list(self.columns) if names is None else list(names)
        idx = [self.index(n) for n in names]
        width = len(self.columns)
        if not self.body:
            return np.empty((0, len(idx)))
        # the dialect's cells hold no commas or quotes: a line's commas count its cells
        if all(line.count(",") == width - 1 and '"' not in line for line in self.body):
            try:
                values = np.loadtxt(self.body, delimiter=",", usecols=idx, dtype=float,
                                    ndmin=2, comments=None)  # fmt: skip
                if values.shape == (len(self.body), len(idx)):
                    return values
            except ValueError:
                pass  # the cell by cell reading below names the first that is not a number
        self.check_widths()
        cells = [[row[i] for i in idx] for row in self.rows]
        try:
            return np.array(cells, dtype=float).reshape(len(cells), len(idx))
        except ValueError:
            pass  # find the first cell that is not a number, for the message
        for row, line in zip(cells, self.lines, strict=True):
            for name, cell in zip(names, row, strict=True):
                try:
                    float(cell)
                except ValueError:
                    raise FileFormatError(
                        self.path, f"line {line}, column {name!r}: {cell!r} is not a number"
                    ) from None
        raise FileFormatError(self.path, "a cell is not a number")  # pragma: no cover

    def strings(self, name: str) -> list[str]:
        """Column ``name`` as text (after the width check)."""
        self.check_widths()
        i = self.index(name)
        return [_cells(line)[i] for line in self.body]


def parse_csv(
    path: str | os.PathLike[str],
    text: str,
    *,
    check_header: Callable[[Table], object] | None = None,
    min_rows: int = 0,
) -> Table:
    """Parse ``text`` (the content of ``path``) as a file of this dialect.

    Args:
        path: The file, for error messages.
        text: Its content.
        check_header: Called with the table once the header is read (before the columns
            and rows), to check the kind's keys, e.g. with :func:`check_format`.
        min_rows: Fewest data rows accepted (``no samples`` below it).

    Raises:
        FileFormatError: A header line without ``key: value`` or with a value that is not
            JSON, a repeated key, no column header row, fewer than ``min_rows`` rows, or what
            ``check_header`` raises.
    """
    p = Path(path)
    lines = text.splitlines()
    table = Table(p, {}, {}, [], 0)
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        key, sep, value = lines[i][1:].partition(":")
        key = key.strip()
        if not sep or not key:
            raise FileFormatError(p, f"line {i + 1}: header line without 'key: value'")
        if key in table.header:
            before = table.header_lines[key]
            raise FileFormatError(
                p, f"line {i + 1}: header {key!r} repeated (first on line {before})"
            )
        try:
            table.header[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise FileFormatError(p, f"line {i + 1}: header {key!r} is not JSON") from exc
        table.header_lines[key] = i + 1
        i += 1
    if check_header is not None:
        check_header(table)
    if i >= len(lines):
        raise FileFormatError(p, "no column header row")
    table.columns, table.columns_line = _cells(lines[i]), i + 1
    table.body = lines[i + 1 :]
    del lines  # the body is the list's tail: one copy of the text, not two
    if len(table.body) < min_rows:
        raise FileFormatError(p, "no samples" if not table.body else f"fewer than {min_rows} rows")
    return table


def _cells(line: str) -> list[str]:
    """The cells of one line (the csv module's reading, for a line with quotes)."""
    if '"' not in line:
        return line.split(",") if line else []
    return next(csv.reader([line]), [])


def read_csv(
    path: str | os.PathLike[str],
    *,
    check_header: Callable[[Table], object] | None = None,
    min_rows: int = 0,
) -> Table:
    """:func:`read_text` then :func:`parse_csv`."""
    return parse_csv(path, read_text(path), check_header=check_header, min_rows=min_rows)


__all__ = [
    "FORMAT_PREFIX",
    "Table",
    "check_format",
    "dumps",
    "format_csv",
    "parse_csv",
    "read_csv",
    "read_text",
    "sniff_file",
    "sniff_format",
    "write_csv",
]
