"""A persistent cache of plans on disk, keyed by everything a plan depends on.

A plan is a deterministic function of its request (the problem, the robot, the scene, the
planning options) and of the code that computes it. The cache stores each plan under the
SHA-256 of all of these:

* every input, encoded exactly: floats by their bits, arrays by dtype, shape and bytes,
  dataclasses field by field, a Pinocchio model by its joint placements, inertias and
  limits, a file path with the file's bytes (a robot's URDF, a problem file);
* every file of the installed ``massage_opt`` package (its code, problems, URDFs and
  fitted profiles), so that any change to the library invalidates every entry;
* the versions of Python, NumPy, CasADi and Pinocchio, and the machine's architecture.

An input it cannot encode exactly (an object of an unknown type) makes the request
uncacheable: it is planned, not looked up. A corrupt or unreadable entry is planned again
and replaced. Entries are written atomically (a reader sees the whole entry or none), so
parallel workers may share a folder. Each version of the library has its own subfolder;
the plans of all but the :data:`KEEP_VERSIONS` most recently used versions are removed
when a plan is stored.

Where: ``$MASSAGE_OPT_PLAN_CACHE`` if set (``off`` disables it), else ``plans/`` in the
library's cache folder (``$MASSAGE_OPT_CACHE``, else ``~/.cache/massage_opt``). Entries are
pickles: the folder must be as trusted as the code (it is the user's own).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import logging
import os
import pickle
import platform
import re
import shutil
import struct
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import casadi
import numpy as np
import pinocchio as pin

from massage_opt._io import atomic_path, cache_folder, check_output

logger = logging.getLogger(__name__)

#: The entries' layout; a new one invalidates every entry.
CACHE_FORMAT = 1
#: The library versions (code fingerprints) whose plans are kept, this one included: a
#: developer's every edit makes a new version, and its plans would otherwise pile up.
KEEP_VERSIONS = 3
_VERSION_NAME = re.compile(r"[0-9a-f]{16}")
#: The environment variable that moves (a folder) or disables (``off``) the cache.
CACHE_VARIABLE = "MASSAGE_OPT_PLAN_CACHE"
_OFF = {"off", "0", "no", "false", "none"}

T = TypeVar("T")


class Uncacheable(TypeError):
    """An input the key cannot encode exactly (its type is named)."""


@dataclasses.dataclass
class PlanCache:
    """A folder of plans.

    Args:
        folder: Where the entries live (created on the first write).

    Attributes:
        hits: Requests answered from the folder, in this process.
        misses: Requests planned (and stored), in this process.
    """

    folder: Path
    hits: int = 0
    misses: int = 0

    def __post_init__(self) -> None:
        self.folder = Path(self.folder).expanduser()

    def key(self, what: str, inputs: Any) -> str | None:
        """The entry's name for computing ``what`` from ``inputs``; None if an input cannot
        be encoded (the request is then not cached)."""
        h = hashlib.sha256()
        try:
            _feed(h, (CACHE_FORMAT, what, code_fingerprint(), inputs))
        except Uncacheable as exc:
            logger.debug("not cached (%s): %s", what, exc)
            return None
        return h.hexdigest()

    def path(self, key: str) -> Path:
        """The file of entry ``key``: in the folder of this version of the library."""
        return self.folder / _version() / key[:2] / f"{key}.pickle"

    def load(self, key: str) -> Any | None:
        """The entry ``key``, None if absent or unreadable (a corrupt entry is logged)."""
        path = self.path(key)
        try:
            with open(path, "rb") as fh:
                value = pickle.load(fh)
            with contextlib.suppress(OSError):  # a read-only cache still answers
                os.utime(path.parent.parent)  # this version's folder: used now
            return value
        except FileNotFoundError:
            return None
        except Exception as exc:  # truncated, from another version, unreadable: plan again
            logger.warning("ignoring the plan cache entry %s (%s: %s); planning again", path,
                           type(exc).__name__, exc)  # fmt: skip
            return None

    def store(self, key: str, value: Any) -> None:
        """Write entry ``key``; a folder that cannot be written is logged, not raised (the
        plan is already made)."""
        try:
            with atomic_path(self.path(key)) as tmp, open(tmp, "wb") as fh:
                pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
        except OSError as exc:
            logger.warning("plan not cached: %s", exc)
            return
        self.prune()

    def prune(self) -> list[Path]:
        """Remove the folders of all but the :data:`KEEP_VERSIONS` most recently used
        versions of the library (this one always stays); return them. Only folders named
        as a version (16 hex digits) are touched: anything else in the folder is not the
        cache's."""
        current = self.folder / _version()
        try:
            versions = [p for p in self.folder.iterdir()
                        if p.is_dir() and _VERSION_NAME.fullmatch(p.name) and p != current]
            versions.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        except OSError:
            return []
        removed = versions[KEEP_VERSIONS - 1:]
        for old in removed:
            shutil.rmtree(old, ignore_errors=True)
            logger.info("plan cache: removed the plans of an older version (%s)", old)
        return removed


def default_cache() -> PlanCache | None:
    """The cache at ``$MASSAGE_OPT_PLAN_CACHE`` or the library's cache folder, None if the
    variable says ``off``."""
    setting = os.environ.get(CACHE_VARIABLE, "").strip()
    if setting.lower() in _OFF:
        return None
    return PlanCache(Path(setting) if setting else cache_folder() / "plans")


def resolve_cache(cache: PlanCache | bool | str | os.PathLike[str] | None) -> PlanCache | None:
    """A ``cache`` argument as a :class:`PlanCache`: None/False none, True the default
    (:func:`default_cache`), a folder a cache there (checked writable: an
    :class:`~massage_opt.errors.OutputError` says why not)."""
    if cache is None or cache is False:
        return None
    if cache is True:
        return default_cache()
    if isinstance(cache, PlanCache):
        return cache
    folder = Path(cache).expanduser()
    check_output(folder, folder=True)
    return PlanCache(folder)


def cached(cache: PlanCache | None, what: str, inputs: Any, compute: Callable[[], T]) -> T:
    """``compute()``, or its stored result for the same ``what`` and ``inputs`` in
    ``cache`` (None: always computed). A result is stored after it is computed."""
    key = None if cache is None else cache.key(what, inputs)
    if cache is None or key is None:
        return compute()
    hit = cache.load(key)
    if hit is not None:
        cache.hits += 1
        logger.info("%s: from the plan cache (%s)", what, cache.path(key))
        return hit
    cache.misses += 1
    value = compute()
    cache.store(key, value)
    return value


def _version() -> str:
    """The name of this library version's folder: its code fingerprint's first 16 hex
    digits."""
    return code_fingerprint()[:16]


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of every file of the installed package and of the versions of the libraries
    a plan's numbers depend on."""
    h = hashlib.sha256()
    versions = (sys.version, np.__version__, casadi.__version__, pin.__version__,
                platform.machine())  # fmt: skip
    h.update(repr(versions).encode())
    root = Path(__file__).resolve().parents[1]
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _feed(h: Any, value: Any) -> None:
    """Encode ``value`` into the hash ``h``, exactly and unambiguously (a type tag before
    each value, a length before each sequence)."""
    if value is None or isinstance(value, (bool, int, str, bytes)):
        h.update(f"{type(value).__name__}:{len(repr(value))}:{value!r};".encode())
    elif isinstance(value, float):
        h.update(b"f" + struct.pack("<d", value))
    elif isinstance(value, np.generic):
        _feed(h, value.item())
    elif isinstance(value, np.ndarray):
        if value.dtype == object:
            _feed(h, ("object array", value.shape, value.tolist()))
        else:
            h.update(f"a:{value.dtype.str}:{value.shape};".encode())
            h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (list, tuple)):
        h.update(f"{type(value).__name__}:{len(value)}[".encode())
        for item in value:
            _feed(h, item)
        h.update(b"]")
    elif isinstance(value, Mapping):
        items = sorted(value.items(), key=lambda kv: repr(kv[0]))
        _feed(h, ("mapping", [list(kv) for kv in items]))
    elif isinstance(value, (set, frozenset)):
        _feed(h, ("set", sorted(value, key=repr)))
    elif isinstance(value, os.PathLike):
        path = Path(value)
        _feed(h, ("path", str(path), path.read_bytes() if path.is_file() else None))
    elif isinstance(value, pin.SE3):
        _feed(h, ("SE3", value.homogeneous))
    elif isinstance(value, pin.Model):
        _feed(h, ("Model", value.name, list(value.names), value.nq,
                  [m.homogeneous for m in value.jointPlacements],
                  [i.toDynamicParameters() for i in value.inertias],
                  [f.name for f in value.frames], [f.placement.homogeneous for f in value.frames],
                  value.lowerPositionLimit, value.upperPositionLimit, value.velocityLimit,
                  value.effortLimit))  # fmt: skip
    elif isinstance(value, pin.Data):
        h.update(b"pinocchio.Data;")  # a workspace: no input in it
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        kind = type(value)
        fields = [(f.name, getattr(value, f.name)) for f in dataclasses.fields(value)]
        _feed(h, ("dataclass", f"{kind.__module__}.{kind.__qualname__}", fields))
    else:
        raise Uncacheable(f"cannot key a {type(value).__module__}.{type(value).__qualname__}")


__all__ = ["CACHE_FORMAT", "CACHE_VARIABLE", "KEEP_VERSIONS", "PlanCache", "Uncacheable", "cached",
           "code_fingerprint", "default_cache", "resolve_cache"]  # fmt: skip
