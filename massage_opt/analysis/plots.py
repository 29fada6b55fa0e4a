"""Plots of force records: the force curve and its spectrum side by side, one row per
technique (the layout of the seed paper's Figs. 5 and 7), drawn so a reader can check the
feature table by eye.

Each force panel overlays, when known, the desired force ``f_d`` of the run, the
reference's (Table I's) max..min band with its mean, and shades the evaluation window (the
samples the features were computed on). The force is drawn against its real time: samples
that are not contiguous are never joined by a line, so a gap in the window shows as an
unshaded stretch and a gap in the record as a gap. A record with many cycles (the beat, the
vibration) gets a zoomed panel of a few cycles beside it, so the shape of each cycle can be
seen. The spectrum is that of the evaluation window (its contiguous runs evaluated
separately, as the features are) and marks the fundamental, the largest peak when it is
another one, and the reference frequency.

Titles say ``synthetic`` when the data is synthetic. matplotlib is imported inside the
functions (Agg canvas, no pyplot state is touched).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from massage_opt._io import atomic_path, check_output
from massage_opt.analysis.evaluate import window_mask
from massage_opt.analysis.features import Spectrum, segments, spectrum
from massage_opt.analysis.recording import Recording
from massage_opt.errors import InvalidInput, UnknownTechnique
from massage_opt.model.geometry import ToolOnBody
from massage_opt.ocp.solve import sample_solution
from massage_opt.techniques import TECHNIQUE_REGISTRY
from massage_opt.timing.near_body import NEAR_BODY_DISTANCE
from massage_opt.units import NEAR_BODY_SPEED

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: A force panel showing more cycles of the fundamental than this gets a zoomed panel [-].
ZOOM_MIN_CYCLES = 20.0
#: Legend label of the reference's band, mean and frequency line (by default Table I).
REFERENCE_LABEL = "expert Table I"

# One colour per meaning, the same in every panel: measured force, desired force,
# reference (band, mean and frequency), fundamental, largest peak, evaluation window.
_FORCE, _DESIRED, _REFERENCE, _FUNDAMENTAL, _PEAK, _WINDOW = (
    "C0", "C3", "C2", "C1", "C4", "0.55",
)  # fmt: skip


@dataclass(frozen=True)
class ForceTrace:
    """A force record and what its figure overlays.

    Attributes
    ----------
    recording : Recording
        The force record: times [s] and force [N], drawn against its own times.
    f_d : numpy.ndarray or None
        Desired force (n,) [N] at ``recording.t`` (e.g. a run log's ``f_d``), or None.
    window : numpy.ndarray or None
        Boolean mask (n,): the samples the features are evaluated on (shaded; the spectrum
        uses its contiguous runs), or None for the whole record.
    window_name : str
        Name of the window (e.g. ``"contact"``), said in the force panel's title.
    technique : str or None
        The reference row drawn (default: ``recording.technique``).
    """

    recording: Recording
    f_d: np.ndarray | None = None
    window: np.ndarray | None = None
    window_name: str = ""
    technique: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.recording, Recording):
            raise InvalidInput("recording", self.recording, "a Recording")
        n = self.recording.t.size
        if self.f_d is not None:
            f_d = np.asarray(self.f_d, dtype=float)
            if f_d.shape != (n,) or not np.all(np.isfinite(f_d)):
                raise InvalidInput("f_d", f"shape {f_d.shape}", f"{n} finite forces [N]")
            object.__setattr__(self, "f_d", f_d)
        if self.window is not None:
            window = np.asarray(self.window)
            if window.shape != (n,) or window.dtype != bool:
                raise InvalidInput(
                    "window", f"{window.dtype} of shape {window.shape}", f"{n} booleans"
                )
            object.__setattr__(self, "window", window)

    @property
    def label(self) -> str:
        """Default row label: the reference technique, else the record's, else
        ``"recording"``."""
        return self.technique or self.recording.technique or "recording"


def run_trace(log: Any, technique: str | None = None, *, channel: str = "plate") -> ForceTrace:
    """The technique phase of a run log with its desired force and evaluation window.

    Parameters
    ----------
    log : massage_opt.sim.log.RunLog
        The run.
    technique : str, optional
        Technique whose evaluation window is used and whose reference row is drawn
        (default: the log's own).
    channel : str
        Force channel drawn (``"plate"``, like the expert's instrument, ``"wrist"`` or
        ``"true"``).

    Returns
    -------
    ForceTrace
        The whole technique phase against real time (all rows if the log has none), its
        ``f_d`` and the mask of :func:`massage_opt.analysis.evaluate.window_mask` (the
        samples the feature table is computed on) with that window's name.

    Raises
    ------
    UnknownTechnique
        ``technique`` given but not a known technique.
    UnknownName
        An unknown channel.
    """
    if technique is not None and technique not in TECHNIQUE_REGISTRY:
        raise UnknownTechnique(technique, TECHNIQUE_REGISTRY)
    name = technique or str(log.technique or "")
    rec = log.to_recording(channel, "technique")
    # the rows to_recording took: the technique phase, else every row
    rows = log.mask("technique")
    if not rows.any():
        rows = np.ones(len(log.t), dtype=bool)
    mask, window = window_mask(log, name)
    return ForceTrace(
        rec,
        f_d=np.asarray(log.f_d, dtype=float)[rows],
        window=np.asarray(mask, dtype=bool)[rows],
        window_name=window,
        technique=name or None,
    )


def plot_recordings(
    recordings: Recording | ForceTrace | Sequence[Any] | Mapping[str, Any],
    path: str | os.PathLike[str] | None = None,
    *,
    reference: Mapping[str, Any] | None = None,
    title: str | None = None,
    max_frequency: float | None = None,
    time_window: float | None = None,
    zoom: bool | None = None,
    zoom_cycles: float = 4.0,
    reference_label: str = REFERENCE_LABEL,
) -> Figure:
    """Force [N] over time [s] (left), a zoom on a few cycles (middle, when there are many)
    and the amplitude spectrum [N] over frequency [Hz] (right), one row per record.

    Parameters
    ----------
    recordings : Recording, ForceTrace, or a list or ``{label: ...}`` mapping of them
        The records; a :class:`ForceTrace` adds its desired force and evaluation window
        (:func:`run_trace` makes one of a run log).
    path : str or os.PathLike, optional
        Where to save the figure (format from the suffix, e.g. ``.png``), atomically.
    reference : mapping, optional
        ``{technique: features}`` (e.g. ``EXPERT``) with ``max``, ``min``, ``mean`` [N] and
        ``frequency`` [Hz] (attributes or keys): a record whose technique is in it gets the
        max..min band with the mean line on its force panels and the frequency on its
        spectrum.
    title : str, optional
        Figure title; ``(synthetic data)`` is appended when any record is synthetic.
    max_frequency : float, optional
        Upper limit of the spectrum axes [Hz] (default: 4x the fundamental and past the
        largest peak and the reference, at least 2 Hz, at most Nyquist).
    time_window : float, optional
        Show only the first ``time_window`` seconds [s] of each force curve (the spectrum
        always uses the whole evaluation window); default the whole record.
    zoom : bool, optional
        Zoomed panels: None (default) for the records whose force panel shows more than
        :data:`ZOOM_MIN_CYCLES` cycles of the fundamental, True for every record, False
        for none.
    zoom_cycles : float
        Cycles of the fundamental a zoomed panel shows [-].
    reference_label : str
        Legend label of the reference.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas).

    Raises
    ------
    InvalidInput
        No records, or something that is not one.
    OutputError
        ``path`` cannot be written (e.g. an unknown suffix, a read-only folder).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = _rows(recordings)
    if not (np.isfinite(zoom_cycles) and zoom_cycles > 0):
        raise InvalidInput("zoom_cycles", zoom_cycles, "a positive number of cycles")
    if path is not None:  # before the work: a bad name fails fast
        check_output(path, suffixes=plot_suffixes())
    # The spectra first: the fundamental decides whether a row gets a zoom.
    spectra = [spectrum(tr.recording.force, t=tr.recording.t, mask=tr.window) for _, tr in rows]
    shown = [_shown(tr.recording.t, time_window) for _, tr in rows]
    zoomed = [
        _wants_zoom(zoom, spec, tr.recording.t[keep])
        for (_, tr), spec, keep in zip(rows, spectra, shown, strict=True)
    ]
    columns = 3 if any(zoomed) else 2
    fig = Figure(figsize=(14 if columns == 3 else 11, 0.7 + 2.8 * len(rows)),
                 constrained_layout=True)  # fmt: skip
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(
        len(rows), columns, width_ratios=[2.3, 1.2, 1.6] if columns == 3 else [1.4, 1.0]
    )
    force_axes = []
    for i, ((label, tr), spec, keep, zoom_row) in enumerate(
        zip(rows, spectra, shown, zoomed, strict=True)
    ):
        rec = tr.recording
        tag = f"{label} (synthetic)" if rec.synthetic and "synthetic" not in label else label
        ref = _reference_row(reference, tr.technique or rec.technique)
        # A row without a zoom lets its force panel take the zoom's column too.
        ax_f = fig.add_subplot(grid[i, 0] if zoom_row or columns == 2 else grid[i, 0:2])
        t, force = rec.t[keep], rec.force[keep]
        f_d = tr.f_d[keep] if tr.f_d is not None else None
        window = tr.window[keep] if tr.window is not None else None
        what = rec.meta.get("channel")
        _draw_force(ax_f, t, force, f_d, window, ref, reference_label, what)
        heading = f"{tag}: force"
        if tr.window_name:
            heading += f" (window: {tr.window_name})"
        ax_f.set(xlabel="time [s]", ylabel="force [N]")
        ax_f.set_title(heading, fontsize=10)
        force_axes.append(ax_f)
        if zoom_row:
            ax_z = fig.add_subplot(grid[i, 1], sharey=ax_f)
            start, end = _zoom_span(t, force, window, spec.fundamental, zoom_cycles)
            near = (t >= start - 2 / rec.rate) & (t <= end + 2 / rec.rate)
            _draw_force(ax_z, t[near], force[near], None if f_d is None else f_d[near],
                        None if window is None else window[near], ref, reference_label,
                        what)  # fmt: skip
            ax_z.set_xlim(start, end)
            ax_z.set(xlabel="time [s]", ylabel="force [N]")
            ax_z.set_title(f"zoom: {zoom_cycles:g} cycles of {spec.fundamental:.3g} Hz",
                           fontsize=10)  # fmt: skip
            # where the zoom is, on the full panel (an outline: the data stays visible)
            ax_f.axvspan(start, end, fill=False, edgecolor="0.2", ls=":", lw=1.0, zorder=4,
                         label="zoomed span")  # fmt: skip
        ax_s = fig.add_subplot(grid[i, columns - 1])
        _draw_spectrum(ax_s, spec, ref, reference_label, max_frequency)
        heading = f"{tag}: spectrum"
        if tr.window_name:
            runs = f", {spec.segments} segments" if spec.segments > 1 else ""
            heading += f" ({tr.window_name}{runs})"
        ax_s.set_title(heading, fontsize=10)
    _figure_legend(fig, force_axes)
    heading = title or "Force and spectrum"
    if any(tr.recording.synthetic for _, tr in rows) and "synthetic" not in heading.lower():
        heading += " (synthetic data)"
    fig.suptitle(heading)
    if path is not None:
        _save(fig, Path(path))
    return fig


def _rows(recordings: Any) -> list[tuple[str, ForceTrace]]:
    """``(label, trace)`` per record; InvalidInput for anything else."""

    def trace(item: Any) -> ForceTrace | None:
        if isinstance(item, ForceTrace):
            return item
        return ForceTrace(item) if isinstance(item, Recording) else None

    items: list[tuple[str | None, ForceTrace | None]]
    if isinstance(recordings, (Recording, ForceTrace)):
        items = [(None, trace(recordings))]
    elif isinstance(recordings, Mapping):
        items = [(str(k), trace(v)) for k, v in recordings.items()]
    elif isinstance(recordings, Sequence) and not isinstance(recordings, (str, bytes)):
        items = [(None, trace(r)) for r in recordings]
    else:
        items = []
    if not items or any(tr is None for _, tr in items):
        raise InvalidInput(
            "recordings", recordings, "a Recording or ForceTrace, a list or a mapping of them"
        )
    single = len(items) == 1
    return [
        (label or (tr.label if single or tr.label != "recording" else f"recording {i}"), tr)
        for i, (label, tr) in enumerate(items)
        if tr is not None
    ]


def _shown(t: np.ndarray, time_window: float | None) -> np.ndarray:
    """Mask of the samples drawn: the first ``time_window`` seconds, or all."""
    if time_window is None:
        return np.ones(t.size, dtype=bool)
    if not (np.isfinite(time_window) and time_window > 0):
        raise InvalidInput("time_window", time_window, "a positive duration [s]")
    return t <= t[0] + float(time_window)


def _wants_zoom(zoom: bool | None, spec: Spectrum, t: np.ndarray) -> bool:
    """Whether a row gets a zoomed panel (see ``zoom`` of :func:`plot_recordings`)."""
    if zoom is not None:
        return bool(zoom)
    # Past some 20 cycles per panel a cycle is a few pixels wide: its shape is lost.
    return spec.fundamental * float(t[-1] - t[0]) > ZOOM_MIN_CYCLES


def _reference_row(reference: Mapping[str, Any] | None, technique: str | None) -> Any:
    if reference is None or technique is None:
        return None
    return reference.get(technique)


def _ref_value(ref: Any, name: str) -> float | None:
    """Feature ``name`` of a reference row (a mapping or an object), None if it has none."""
    value = ref.get(name) if isinstance(ref, Mapping) else getattr(ref, name, None)
    return None if value is None else float(value)


def _gapped(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """``t`` and ``ys`` with a NaN after each gap (a step over 1.5 sample periods), so a line
    is broken there instead of joining samples that are not contiguous."""
    if t.size < 3:
        return (t, *ys)
    dt = np.diff(t)
    at = np.flatnonzero(dt > 1.5 * np.median(dt)) + 1
    if not at.size:
        return (t, *ys)
    return tuple(np.insert(np.asarray(v, dtype=float), at, np.nan) for v in (t, *ys))


def _draw_force(
    ax: Axes,
    t: np.ndarray,
    force: np.ndarray,
    f_d: np.ndarray | None,
    window: np.ndarray | None,
    ref: Any,
    reference_label: str,
    channel: str | None,
) -> None:
    """One force panel: the window's runs shaded, the reference band and mean, the force
    and the desired force."""
    if window is not None:
        period = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        for k, run in enumerate(segments(window)):
            # each run shaded on its own: a gap in the window is left unshaded
            ax.axvspan(t[run.start] - period / 2, t[run.stop - 1] + period / 2,
                       color=_WINDOW, alpha=0.15, lw=0, zorder=0,
                       label="evaluation window" if k == 0 else "_window")  # fmt: skip
    if ref is not None:
        low, high, mean = (_ref_value(ref, k) for k in ("min", "max", "mean"))
        if low is not None and high is not None:
            ax.axhspan(low, high, color=_REFERENCE, alpha=0.13, lw=0, zorder=0.5,
                       label=f"{reference_label}: min..max")  # fmt: skip
        if mean is not None:
            ax.axhline(mean, color=_REFERENCE, lw=1.3, zorder=1.5,
                       label=f"{reference_label}: mean")  # fmt: skip
    what = f"force ({channel})" if channel else "force"
    # the measured force on top: where the two coincide, the data is what stays visible
    ax.plot(*_gapped(t, force), color=_FORCE, lw=0.8, zorder=3, label=what)
    if f_d is not None:
        ax.plot(*_gapped(t, f_d), color=_DESIRED, ls="--", lw=1.0, zorder=2,
                label="desired f_d")  # fmt: skip
    ax.grid(alpha=0.3)


def _zoom_span(
    t: np.ndarray, force: np.ndarray, window: np.ndarray | None, f0: float, cycles: float
) -> tuple[float, float]:
    """(start, end) [s] of a zoom of ``cycles`` periods of ``f0`` [Hz]: in the middle of the
    longest run of the window (steady operation), starting in a trough so that every cycle
    shown is whole."""
    runs = segments(window) if window is not None else []
    run = max(runs, key=lambda s: s.stop - s.start) if runs else slice(0, t.size)
    t0, t1 = float(t[run.start]), float(t[run.stop - 1])
    period = 1.0 / f0 if f0 > 0 else (t1 - t0) / max(cycles, 1.0)
    span = cycles * period
    start = max(t0, 0.5 * (t0 + t1) - 0.5 * span)
    look = (t >= start) & (t < start + period)
    if look.sum() >= 3:
        y, tt = force[look], t[look]
        # The trough: the middle of the longest stretch near the minimum (a beat rests at
        # 0 N between strikes; a sine has a single lowest sample).
        low = y <= y.min() + 0.05 * (y.max() - y.min())
        rest = max(segments(low), key=lambda s: s.stop - s.start)
        start = float(tt[(rest.start + rest.stop - 1) // 2])
    # a tenth of a period either side: a cycle that begins at its trough is not cut there
    start -= 0.1 * period
    end = start + span + 0.2 * period
    if end > t[-1]:  # a short record: show what there is
        start, end = max(float(t[0]), float(t[-1]) - span), float(t[-1])
    return max(start, float(t[0])), end


def _draw_spectrum(
    ax: Axes, spec: Spectrum, ref: Any, reference_label: str, max_frequency: float | None
) -> None:
    """Amplitude spectrum with the fundamental, the largest peak when it is another, and
    the reference frequency."""
    f_ref = _ref_value(ref, "frequency") if ref is not None else None
    f0, peak = spec.fundamental, spec.peak
    top = max_frequency or min(
        max(4.0 * f0, 1.25 * peak, 1.25 * (f_ref or 0.0), 2.0), spec.rate / 2
    )
    keep = spec.frequency <= top
    ax.plot(spec.frequency[keep], spec.amplitude[keep], color=_FORCE, lw=0.9)
    ax.axvline(f0, color=_FUNDAMENTAL, ls="--", lw=1.0, label=f"fundamental {f0:.3g} Hz")
    # Within half a resolution the two are one peak: a second line would only hide it.
    if abs(peak - f0) > 0.5 * spec.resolution:
        ax.axvline(peak, color=_PEAK, ls="-.", lw=1.0, label=f"largest peak {peak:.3g} Hz")
    if f_ref is not None:
        ax.axvline(f_ref, color=_REFERENCE, ls=":", lw=1.5,
                   label=f"{reference_label} {f_ref:.3g} Hz")  # fmt: skip
    ax.set_xlim(0.0, top)
    # headroom above the highest peak: the legend sits there, not on the data
    highest = float(np.max(spec.amplitude[keep])) if keep.any() else 0.0
    ax.set_ylim(0.0, 1.45 * highest if highest > 0 else 1.0)
    ax.set(xlabel="frequency [Hz]", ylabel="amplitude [N]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def _figure_legend(fig: Figure, axes: Sequence[Axes]) -> None:
    """One legend for the force panels (their entries mean the same in every row), under
    the panels, so it covers none of them (nor the title)."""
    entries: dict[str, Any] = {}
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        for handle, label in zip(handles, labels, strict=True):
            entries.setdefault(label, handle)
    if entries:
        fig.legend(list(entries.values()), list(entries), loc="outside lower center",
                   ncols=min(len(entries), 6), fontsize=9, frameon=False)  # fmt: skip


def plot_suffixes() -> frozenset[str]:
    """The file suffixes a plot can be saved as.

    Returns
    -------
    frozenset of str
        matplotlib's formats (e.g. ``".png"``; ``""``: no suffix, PNG), to check an output
        name before the work that leads to it.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    return frozenset({""} | {f".{fmt}" for fmt in FigureCanvasBase.get_supported_filetypes()})


def plot_hands(
    t: Any,
    plate: Any,
    hands: Mapping[str, Any],
    path: str | os.PathLike[str] | None = None,
    *,
    title: str = "Two-arm beat",
    time_window: tuple[float, float] | None = None,
) -> Figure:
    """The plate's force [N] (the sum of every hand) above each hand's wrist force [N] over
    time [s], on shared axes: who strikes when. Simulated data, said in the title.

    Parameters
    ----------
    t : array_like
        Times (K,) [s].
    plate : array_like
        Plate force (K,) [N].
    hands : mapping
        ``{arm name: wrist normal force (K,) [N]}``.
    path : str or os.PathLike, optional
        Where to save the figure (atomically), or None.
    title : str
        Figure title (``(synthetic data)`` is appended).
    time_window : tuple of float, optional
        (start, end) [s] shown; default the whole record.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(t, dtype=float)
    mask = np.ones(len(t), dtype=bool)
    if time_window is not None:
        mask = (t >= time_window[0]) & (t <= time_window[1])
    if not mask.any():
        raise InvalidInput("time_window", time_window, f"a span inside [{t[0]}, {t[-1]}] s")
    fig = Figure(figsize=(11, 2.2 * (1 + len(hands))), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1 + len(hands), 1, sharex=True, squeeze=False)[:, 0]
    axes[0].plot(t[mask], np.asarray(plate, float)[mask], color="k", lw=1.0)
    axes[0].set_ylabel("plate [N]")
    for ax, (name, force) in zip(axes[1:], hands.items(), strict=True):
        ax.plot(t[mask], np.asarray(force, float)[mask], lw=1.0)
        ax.set_ylabel(f"{name} wrist [N]")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title} (synthetic data: PyBullet simulation)")
    if path is not None:
        _save(fig, Path(path))
    return fig


def plot_joints(
    plan: Any,
    robot: Any,
    scene: Any,
    path: str | os.PathLike[str] | None = None,
    *,
    near_distance: float = NEAR_BODY_DISTANCE,
    speed_limit: float = NEAR_BODY_SPEED,
) -> Figure:
    """Each joint's position, velocity, acceleration and jerk over the planned cycle as a
    fraction of its limit (±1 is the limit; the position's range maps to [-1, 1]), and the
    tool's speed against ``speed_limit`` [m/s] where it is within ``near_distance`` [m] of
    the skin. The cycle is sampled exactly between the knots (piecewise cubic, 8 samples per
    interval).

    Parameters
    ----------
    plan : Plan
        A planned cycle (:func:`massage_opt.planner.plan`).
    robot, scene
        The arm (its limits) and the scene (the skin).
    path : str or os.PathLike, optional
        Where to save the figure (atomically), or None.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t, q, dq, ddq, jerk = sample_solution(plan.solution, refine=8)
    lim = robot.limits
    mid, half = (lim.upper + lim.lower) / 2, (lim.upper - lim.lower) / 2
    rows = [("position", (q - mid) / half), ("velocity", dq / lim.velocity),
            ("acceleration", ddq / lim.acceleration), ("jerk", jerk / lim.jerk)]  # fmt: skip
    tool = ToolOnBody(robot, plan.tool_frame, scene)
    speed = np.array([tool.state_speed(qi, dqi) for qi, dqi in zip(q, dq, strict=True)])
    clearance = scene.clearance(np.array([tool.pose(qi).translation for qi in q]))
    fig = Figure(figsize=(11, 11), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows) + 1, 1, sharex=True)
    for ax, (name, frac) in zip(axes, rows, strict=False):
        for j, joint in enumerate(robot.joint_names):
            ax.plot(t, frac[:, j], lw=1.0, label=joint)
        ax.axhline(1.0, color="r", lw=1.0, ls="--")
        ax.axhline(-1.0, color="r", lw=1.0, ls="--")
        worst = float(np.max(np.abs(frac)))
        ax.set_ylabel(f"{name}\n/ limit [-]")
        ax.set_title(f"{name}: at most {worst:.1%} of the limit", fontsize=9, loc="left")
    axes[0].legend(ncol=len(robot.joint_names), fontsize=8, loc="upper right")
    near = clearance < near_distance
    ax = axes[-1]
    ax.plot(t, speed, color="k", lw=1.0, label="tool speed")
    top = speed.max(initial=speed_limit) * 1.1
    ax.fill_between(t, 0, top, where=near, color="tab:orange", alpha=0.2,
                    label=f"within {near_distance * 100:.0f} cm of the skin")  # fmt: skip
    ax.axhline(speed_limit, color="r", lw=1.0, ls="--", label=f"{speed_limit} m/s")
    ax.set_ylabel("tool speed [m/s]")
    ax.set_xlabel("cycle time [s]")
    ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Planned {plan.technique} cycle at {plan.frequency:.3g} Hz against the "
                 f"limits of {robot.name} (limits: red dashes)")  # fmt: skip
    if path is not None:
        _save(fig, Path(path))
    return fig


def _save(fig: Figure, path: Path) -> None:
    check_output(path, suffixes=plot_suffixes())  # matplotlib would say "Format 'xyz' is..."
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=110)


__all__ = [
    "REFERENCE_LABEL",
    "ZOOM_MIN_CYCLES",
    "ForceTrace",
    "plot_hands",
    "plot_joints",
    "plot_recordings",
    "plot_suffixes",
    "run_trace",
]
