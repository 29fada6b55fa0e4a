"""The record of a simulated (or real) run: one row per control period, and its CSV file.

File format: the CSV dialect of :mod:`massage_opt._csv`, for example::

    # format: "massage_opt.run_log"
    # version: 1
    # period: 0.008
    # n_joints: 6
    # meta: {"region": "lumbar", "synthetic": true, "technique": "press", "tool": "palm", ...}
    # events: [{"cause": "vibration_on", "kind": "run", "t": 1.216, "values": {...}}, ...]
    t,q0,...,q5,q_cmd0,...,q_cmd5,tool_x,tool_y,tool_z,tool_qx,tool_qy,tool_qz,tool_qw,f_d,...
    0.000000,0.120000,...,approach

``period`` [s] is the control period, ``n_joints`` the number of arm joints, ``meta`` the
run's metadata (``synthetic`` is ``true`` unless the log says otherwise: a simulated run is
synthetic data) and ``events`` the safety and run events (dicts with ``t``, ``kind``,
``cause``, ``values``); values JSON cannot hold (NaN, numpy arrays) are written as ``null`` and
lists. The columns are :func:`run_log_columns`; times, joint angles [rad], the tool pose [m, -],
``x_c`` [m] and ``phi`` [m/s] are written with 6 decimals, forces [N] with 4, ``vibration`` as
0 or 1 and ``phase`` as its label; :func:`load_run_log` reads the numbers back exactly as
written.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from massage_opt._csv import Table, check_format, read_csv, write_csv
from massage_opt._io import jsonable
from massage_opt.analysis.recording import Recording
from massage_opt.errors import FileFormatError, InvalidInput, UnknownName
from massage_opt.planner.plan import PlanInfo

RUN_LOG_FORMAT = "massage_opt.run_log"
RUN_LOG_VERSION = 1

#: Force channels of a run log: name -> attribute of :class:`RunLog`.
CHANNELS = {"plate": "plate_force", "wrist": "wrist_force", "true": "true_force"}

_TOOL = ["tool_x", "tool_y", "tool_z", "tool_qx", "tool_qy", "tool_qz", "tool_qw"]
_TAIL = ["f_d", "wrist_force", "plate_force", "x_c", "phi", "vibration", "true_force", "phase"]


def run_log_columns(n: int) -> list[str]:
    """CSV column names of a run log of an ``n``-joint arm."""
    return ["t"] + [f"q{i}" for i in range(n)] + [f"q_cmd{i}" for i in range(n)] + _TOOL + _TAIL


@dataclass
class RunLog:
    """What a simulated run recorded, one row per control period.

    Attributes:
        t: Time (K,) [s] from the start of the trajectory.
        q: Measured arm joint positions (K, n) [rad].
        q_command: Joint commands sent (K, n) [rad].
        tool_pose: Tool frame pose in world from the simulation (K, 7): position [m] and
            quaternion (x, y, z, w).
        f_d: Desired contact force (K,) [N].
        wrist_force: Contact force along the normal from the wrist F/T (K,) [N] (the
            controller's input: held at 100 Hz, noisy, bias removed, payload inertia
            compensated with the planned acceleration).
        plate_force: Force plate under the tissue (K,) [N] (the ZTC-II analog).
        x_c: Commanded offset along the pressing direction (K,) [m] (admittance or beat
            correction, plus the learned feed-forward of a periodic stroke).
        phi: Adaptive term of the admittance (K,) [m/s] (0 in position mode).
        phase: Phase label per row (K,).
        vibration: Whether the vibration module was on (K,).
        true_force: Exact tissue force at the end of each period (K,) [N] (diagnostic).
        events: Safety events and run events (dicts with ``t``, ``cause``, ``values``).
        meta: Diagnostics: controller settings, wall time, real-time factor, tissue...
        info: What was run (the session's :class:`~massage_opt.planner.plan.PlanInfo`:
            technique, tool, region, the planned rate), None if the session had none.
    """

    t: np.ndarray
    q: np.ndarray
    q_command: np.ndarray
    tool_pose: np.ndarray
    f_d: np.ndarray
    wrist_force: np.ndarray
    plate_force: np.ndarray
    x_c: np.ndarray
    phi: np.ndarray
    phase: np.ndarray
    vibration: np.ndarray
    true_force: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    info: PlanInfo | None = None

    @property
    def technique(self) -> str | None:
        """The technique run, if the log says."""
        return self.info.technique if self.info is not None else None

    @property
    def period(self) -> float:
        """Control period [s]."""
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else float("nan")

    @property
    def rate(self) -> float:
        """Sample rate of the log [Hz]."""
        return 1.0 / self.period

    def mask(self, phase: str = "technique") -> np.ndarray:
        """Boolean mask of the rows of ``phase``."""
        return self.phase == phase

    @property
    def safety_events(self) -> list[dict[str, Any]]:
        """The run's safety events (``kind`` "safety": ``t`` [s], ``cause``, ``values``)."""
        return [e for e in self.events if e.get("kind") == "safety"]

    @property
    def tripped(self) -> bool:
        """Whether a safety event stopped the run."""
        return bool(self.safety_events)

    def columns(self) -> list[str]:
        """CSV column names (:func:`run_log_columns`)."""
        return run_log_columns(self.q.shape[1])

    def force(self, channel: str = "plate") -> np.ndarray:
        """The force of ``channel`` (``"plate"``, ``"wrist"`` or ``"true"``, see
        :data:`CHANNELS`) [N], shape (K,)."""
        if channel not in CHANNELS:
            raise UnknownName("force channel", channel, CHANNELS)
        return np.asarray(getattr(self, CHANNELS[channel]), dtype=float)

    def to_recording(self, channel: str = "plate", phase: str | None = "technique") -> Recording:
        """The force of ``channel`` over the rows of ``phase`` as a :class:`Recording`.

        Args:
            channel: ``"plate"`` (the force plate, the expert's instrument), ``"wrist"`` (the
                FT sensor as the controller sees it) or ``"true"`` (the exact tissue force).
            phase: Rows of this phase (``None``: all rows; all rows too if the log has none
                of ``phase``).

        Returns:
            A recording, ``synthetic`` unless the log's meta says otherwise, with the log's
            technique; ``meta`` holds ``channel`` and ``window`` (the rows taken).

        Raises:
            UnknownName: An unknown channel.
            InvalidInput: Fewer than 2 rows, or a NaN force, in the window.
        """
        force = self.force(channel)
        rows = self.mask(phase) if phase is not None else np.ones(len(self.t), dtype=bool)
        window = f"phase {phase!r}"
        if phase is None or not rows.any():
            rows = np.ones(len(self.t), dtype=bool)
            window = "all rows" + (f" (no rows of phase {phase!r})" if phase is not None else "")
        synthetic = bool(self.meta.get("synthetic", True))
        technique = self.technique
        what = "simulated run (PyBullet)" if synthetic else "run"
        return Recording(
            t=self.t[rows],
            force=force[rows],
            synthetic=synthetic,
            source=f"{what}: {channel} force, {window}",
            technique=str(technique) if technique else None,
            meta={"channel": channel, "window": window},
        )

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the log as CSV (format in the module docstring), atomically.

        Returns:
            The path written.
        """
        period = self.meta.get("period", self.period)
        if not isinstance(period, (int, float)) or isinstance(period, bool):
            period = self.period
        header = {
            "format": RUN_LOG_FORMAT,
            "version": RUN_LOG_VERSION,
            "period": jsonable(float(period)),
            "n_joints": int(self.q.shape[1]),
            "meta": jsonable({"synthetic": True, **self.meta}),
            "events": jsonable(list(self.events)),
            **({"info": self.info.as_dict()} if self.info is not None else {}),
        }
        return write_csv(path, header, self.columns(), self._rows())

    def _rows(self) -> Iterator[list[object]]:
        six = np.column_stack([self.t, self.q, self.q_command, self.tool_pose])
        for k in range(len(self.t)):
            yield (
                [f"{v:.6f}" for v in six[k]]
                + [
                    f"{self.f_d[k]:.4f}",
                    f"{self.wrist_force[k]:.4f}",
                    f"{self.plate_force[k]:.4f}",
                    f"{self.x_c[k]:.6f}",
                    f"{self.phi[k]:.6f}",
                    int(self.vibration[k]),
                    f"{self.true_force[k]:.4f}",
                    self.phase[k],
                ]
            )


def load_run_log(path: str | os.PathLike) -> RunLog:
    """Read a run log written by :meth:`RunLog.to_csv`.

    The arrays come back exactly as written (6 or 4 decimals, see the module docstring), so
    writing the loaded log again gives the same file.

    Raises:
        FileFormatError: The file is missing or unreadable, is not a run log (another
            ``format``, another ``version``), or is malformed; the message names the line and
            the column or header key.
    """
    table = read_csv(path, check_header=_check_header, min_rows=1)
    n = int(table.header["n_joints"])
    if 2 * n + 16 != len(table.columns):  # before building the names of a huge n_joints
        raise FileFormatError(
            table.path,
            f"line {table.columns_line}: bad column header ({len(table.columns)} columns; "
            f"n_joints {n} needs {2 * n + 16})",
        )
    cols = run_log_columns(n)
    table.expect_columns(
        cols,
        "t, q<i>..., q_cmd<i>..., tool_x, tool_y, tool_z, tool_qx, tool_qy, tool_qz, tool_qw, "
        + ", ".join(_TAIL),
    )
    values = table.floats(cols[:-1])
    vib = values[:, cols.index("vibration")]
    bad = np.flatnonzero((vib != 0) & (vib != 1))
    if bad.size:
        k = int(bad[0])
        cell = table.rows[k][cols.index("vibration")]
        raise FileFormatError(
            table.path, f"line {table.lines[k]}, column 'vibration': {cell!r} is not 0 or 1"
        )

    def col(name: str) -> np.ndarray:
        return values[:, cols.index(name)]

    q0 = 1
    return RunLog(
        t=col("t"),
        q=values[:, q0 : q0 + n],
        q_command=values[:, q0 + n : q0 + 2 * n],
        tool_pose=values[:, q0 + 2 * n : q0 + 2 * n + 7],
        f_d=col("f_d"),
        wrist_force=col("wrist_force"),
        plate_force=col("plate_force"),
        x_c=col("x_c"),
        phi=col("phi"),
        phase=np.array(table.strings("phase"), dtype=object),
        vibration=vib.astype(bool),
        true_force=col("true_force"),
        events=list(table.header["events"]),
        meta=dict(table.header["meta"]),
        info=_info(table),
    )


def _info(table: Table) -> PlanInfo | None:
    data = table.header.get("info")
    if data is None:
        return None
    try:
        return PlanInfo.from_dict(data)
    except (InvalidInput, AttributeError) as exc:
        raise table.error(f"malformed info: {exc}", "info") from None


def _check_header(table: Table) -> None:
    header = table.header
    check_format(table.path, header, RUN_LOG_FORMAT, RUN_LOG_VERSION, "run log")
    for key in ("period", "n_joints", "meta", "events"):
        table.require(key)
    n = header["n_joints"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise table.error(f"n_joints {n!r} is not a positive integer", "n_joints")
    period = header["period"]
    number = isinstance(period, (int, float)) and not isinstance(period, bool)
    if period is not None and not (number and math.isfinite(period)):
        raise table.error(f"period {period!r} is not a number of seconds", "period")
    if not isinstance(header["meta"], dict):
        raise table.error("meta must be a JSON object", "meta")
    events = header["events"]
    if not isinstance(events, list) or not all(isinstance(e, dict) for e in events):
        raise table.error("events must be a JSON list of objects", "events")


__all__ = [
    "CHANNELS",
    "RUN_LOG_FORMAT",
    "RUN_LOG_VERSION",
    "RunLog",
    "load_run_log",
    "run_log_columns",
]
