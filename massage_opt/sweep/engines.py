"""Where a sweep's tasks run: local worker processes (the default) or a Ray cluster.

An engine takes a module-level function and a list of argument tuples and yields
``(index, result)`` as each call finishes, in whatever order they finish: the sweep writes
each result as it comes. Engines are registered by name (:data:`ENGINES`) and chosen with
:func:`make_engine`; they are context managers (leaving one shuts down what it started).

Every worker is a fresh process (``spawn`` locally, Ray's own workers) with its numerical
libraries on one thread: one process per core is the parallelism, and a result does not
depend on how many threads a library chose on that machine.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from types import TracebackType
from typing import Any, ClassVar

from massage_opt.errors import ConfigurationError, InvalidInput, UnknownName

#: Environment variables that cap a numerical library's threads.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_setup() -> None:
    """A fresh worker process: its numerical libraries on one thread each, and quiet (its
    results are its records; what a case's run logs as a warning is in its record, and
    PyBullet's banner is printed by C to the process's stdout)."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    logging.getLogger("massage_opt").setLevel(logging.ERROR)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)


class Engine(ABC):
    """Runs calls of a function, each in a worker, and yields their results as they finish.

    Attributes:
        jobs: Calls run at once.
    """

    name: ClassVar[str]

    def __init__(self, jobs: int | None = None) -> None:
        if jobs is not None and (isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1):
            raise InvalidInput("jobs", jobs, "an integer >= 1, or None for every core")
        self.jobs = int(jobs) if jobs is not None else (os.cpu_count() or 1)

    @abstractmethod
    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """``(i, fn(*tasks[i]))`` for every task, as each finishes. A call's exception is
        raised here (the remaining calls are cancelled)."""

    @abstractmethod
    def close(self) -> None:
        """Shut down what the engine started."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:  # fmt: skip
        self.close()


class LocalEngine(Engine):
    """Worker processes on this machine (``spawn``ed, ``jobs`` of them: default one per
    core); ``jobs=1`` runs every call in this process, one after the other."""

    name = "local"

    def __init__(self, jobs: int | None = None) -> None:
        super().__init__(jobs)
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        if self.jobs == 1:
            for i, args in enumerate(tasks):
                yield i, fn(*args)
            return
        if self._pool is None:  # one pool for the engine's life: workers keep their caches
            self._pool = ProcessPoolExecutor(
                max_workers=self.jobs, mp_context=multiprocessing.get_context("spawn"),
                initializer=worker_setup,
            )  # fmt: skip
        futures = {self._pool.submit(fn, *args): i for i, args in enumerate(tasks)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield futures[future], future.result()
        except BaseException:
            self.close(terminate=True)  # Ctrl-C or a failed call: stop the running ones too
            raise

    def close(self, terminate: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if terminate:
            # shutdown() waits for the running calls (a case is seconds of simulation); the
            # pool has no public way to stop them (Python 3.14 adds terminate_workers)
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


class RayEngine(Engine):
    """Ray tasks, one core each: on the cluster at ``address`` (``"auto"``,
    ``"ray://host:10001"``), or on a local Ray instance this engine starts with ``jobs``
    CPUs (default all) and shuts down when it is closed. Ray is an optional dependency
    (``pip install "massage_opt[ray]"``); the cluster's workers need massage_opt installed
    as here."""

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None) -> None:
        super().__init__(jobs)
        try:
            import ray
        except ImportError:
            raise ConfigurationError(
                "engine", "ray", 'Ray installed (pip install "massage_opt[ray]"), or the '
                "local engine (drop --ray)",
            ) from None  # fmt: skip
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            # Ray gives a one-CPU task OMP_NUM_THREADS=1 itself (OpenBLAS follows it)
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address is None:
                options["num_cpus"] = self.jobs
            ray.init(address=address, **options)

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        refs = {remote.remote(*args): i for i, args in enumerate(tasks)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        value = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:  # the task's own error
                        raise exc.as_instanceof_cause() from None
                    yield refs[ref], value
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


#: The engines by name.
ENGINES: dict[str, type[Engine]] = {cls.name: cls for cls in (LocalEngine, RayEngine)}


def make_engine(name: str = "local", **options: Any) -> Engine:
    """An engine by name (:data:`ENGINES`) with its options (``jobs``; Ray's ``address``).

    Raises:
        UnknownName: No engine has that name.
    """
    try:
        cls = ENGINES[name]
    except KeyError:
        raise UnknownName("engine", name, ENGINES) from None
    return cls(**options)


__all__ = ["ENGINES", "Engine", "LocalEngine", "RayEngine", "make_engine", "worker_setup"]
