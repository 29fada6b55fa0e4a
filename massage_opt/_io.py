"""Atomic file output: a reader (or a crash) sees the old file or the new one, never half.

OS errors of a write (read-only or full disk, a folder in the way...) become
:class:`~massage_opt.errors.OutputError`, which says what would work; :func:`check_output`
finds most of them before a long computation starts."""

from __future__ import annotations

import errno
import math
import os
import tempfile
from collections.abc import Collection, Iterator, Mapping
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt._interrupt import raise_if_interrupted, temporary
from massage_opt.errors import OutputError


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on a clean exit it replaces ``path``, on an
    exception it is removed. The folder is created if missing. The file gets the ordinary
    permissions of the umask (``mkstemp`` alone would leave it owner-only). Nothing is
    committed after SIGINT/SIGTERM (:mod:`massage_opt._interrupt`); an ``OSError`` becomes
    :class:`OutputError`, and folders created for the file are removed again on failure."""
    target = Path(path)
    created = [p for p in (target.parent, *target.parent.parents) if not p.exists()]
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with temporary(lambda: _mkstemp(target.parent, f".{target.name}.")) as tmp:
            yield tmp
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            raise_if_interrupted()  # the signal's exception may have been swallowed
            os.replace(tmp, target)
    except BaseException as exc:
        for folder in created:  # innermost first; only if still empty
            with suppress(OSError):
                folder.rmdir()
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise output_error(target, exc) from exc
        raise


def check_output(
    path: str | os.PathLike[str], *, suffixes: Collection[str] | None = None, folder: bool = False
) -> Path:
    """Check that ``path`` can be written (or, with ``folder``, filled with files) before a
    long computation, and return it; raise :class:`OutputError` if not. ``suffixes``: the
    accepted lower-case suffixes with their dot (``""`` for none). A full disk shows only at
    write time (:func:`atomic_path` reports it)."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffixes is not None and suffix not in suffixes:
        known = ", ".join(sorted(s for s in suffixes if s))
        what = f"unknown format {suffix!r}" if suffix else "no format suffix"
        raise OutputError(target, what, f"end the name in one of {known}")
    if folder:
        if target.exists() and not target.is_dir():
            raise OutputError(target, "it is a file, not a folder", "give a folder or a new name")
    elif target.is_dir():
        raise OutputError(target, "it is a folder", f"give a file name, e.g. {target / 'out'}")
    base = target if folder else target.parent
    base = Path(os.path.abspath(base))
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise OutputError(target, f"{base} is a file, not a folder", "write under a folder")
    try:  # os.access would say yes to root on a read-only folder, and to /proc
        with temporary(lambda: _mkstemp(base, ".massage-opt-check.")):
            pass
    except OSError as exc:
        raise output_error(target, exc, folder=base) from exc
    return target


def output_error(
    path: str | os.PathLike[str], exc: OSError, folder: str | os.PathLike[str] | None = None
) -> OutputError:
    """The :class:`OutputError` of ``exc`` (an ``OSError`` writing ``path``): the problem in
    words and what would work."""
    target = Path(path)
    where = Path(folder) if folder is not None else target.parent
    code = exc.errno
    reason = exc.strerror or str(exc)
    space, example = "free some space or write elsewhere", f"{target / 'out'}{target.suffix}"
    if code == errno.ENOSPC:
        problem, hint = f"no space left on the device of {where}", space
    elif code == getattr(errno, "EDQUOT", None):
        problem, hint = f"the disk quota of {where} is used up", space
    elif code == errno.EROFS:
        problem, hint = f"{where} is on a read-only file system", "write to a writable folder"
    elif code in (errno.EACCES, errno.EPERM):
        problem, hint = f"permission denied in {where}", "write to a folder you may write to"
    elif code == errno.EISDIR:
        problem, hint = "it is a folder", f"give a file name, e.g. {example}"
    elif code in (errno.ENOTDIR, errno.EEXIST):
        blocker = next((p for p in target.parents if p.exists() and not p.is_dir()), where)
        problem, hint = f"{blocker} is a file, not a folder", "write under a folder"
    elif code == errno.ENAMETOOLONG:
        problem, hint = "the name is too long", "use a shorter name"
    elif code == errno.ENOENT:
        problem, hint = f"{where} takes no new files ({reason})", "write to an ordinary folder"
    else:
        problem = f"{reason} ({errno.errorcode.get(code, code) if code else 'OSError'})"
        hint = "check the folder, its permissions and the free space"
    return OutputError(target, problem, hint, errno=code)


def cache_folder(folder: str | os.PathLike[str] | None = None) -> Path:
    """The library's cache folder, created: ``folder`` if given and writable, else
    ``$MASSAGE_OPT_CACHE``, else ``~/.cache/massage_opt``, else one in the temp folder."""
    candidates: list[str | os.PathLike[str] | None] = [folder] if folder is not None else []
    candidates += [os.environ.get("MASSAGE_OPT_CACHE"), Path.home() / ".cache" / "massage_opt"]
    for c in candidates:
        if c is None:
            continue
        path = Path(c)
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    return Path(tempfile.gettempdir()) / "massage_opt"


def _mkstemp(folder: Path, prefix: str) -> str:
    fd, name = tempfile.mkstemp(dir=folder, prefix=prefix, suffix=".tmp")
    os.close(fd)
    return name


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
    return Path(path)


def jsonable(value: Any) -> Any:
    """A JSON-serializable copy of ``value``: mappings become dicts with str keys, sequences
    and arrays lists, numpy scalars numbers, non-finite floats ``None`` (JSON has no inf or
    NaN), unknown objects their ``str``."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)
