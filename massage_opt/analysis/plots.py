"""Plots of force records: the force curve and its spectrum side by side, one row per
technique (the layout of the seed paper's Figs. 5 and 7). Titles say ``synthetic`` when
the data is synthetic. matplotlib is imported inside the functions (Agg canvas, no pyplot
state is touched)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from massage_opt._io import atomic_path, check_output
from massage_opt.analysis.features import spectrum
from massage_opt.analysis.recording import Recording
from massage_opt.errors import InvalidInput

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from massage_opt.analysis.recording import Recording


def plot_recordings(
    recordings: Recording | Sequence[Recording] | Mapping[str, Recording],
    path: str | os.PathLike[str] | None = None,
    *,
    reference: Mapping[str, Any] | None = None,
    title: str | None = None,
    max_frequency: float | None = None,
    time_window: float | None = None,
) -> Figure:
    """Force [N] over time [s] (left) and amplitude spectrum [N] over frequency [Hz] (right),
    one row per recording.

    Args:
        recordings: One recording, a list, or ``{label: recording}``.
        path: Where to save the figure (format from the suffix, e.g. ``.png``), atomically.
        reference: ``{technique: features}`` (e.g. ``EXPERT``): the reference frequency is
            marked on the spectrum of a recording whose technique is in it.
        title: Figure title; ``(synthetic data)`` is appended when any record is synthetic.
        max_frequency: Upper limit of the spectrum axes [Hz] (default: 4x the dominant
            frequency, at least 2 Hz, at most Nyquist).
        time_window: Show only the first ``time_window`` seconds of each force curve (the
            spectrum always uses the whole record); default the whole record.

    Returns:
        The matplotlib ``Figure``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = _rows(recordings)
    fig = Figure(figsize=(11, 2.6 * len(rows)), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), 2, squeeze=False)
    for (label, rec), (ax_f, ax_s) in zip(rows, axes, strict=True):
        tag = f"{label} (synthetic)" if rec.synthetic and "synthetic" not in label else label
        shown = slice(None)
        if time_window is not None:
            shown = rec.t <= rec.t[0] + float(time_window)
        ax_f.plot(rec.t[shown], rec.force[shown], lw=0.8)
        ax_f.set(xlabel="time [s]", ylabel="force [N]", title=f"{tag}: force")
        ax_f.grid(alpha=0.3)
        spec = spectrum(rec.force, t=rec.t)
        top = max_frequency or min(max(4.0 * spec.peak, 2.0), spec.rate / 2)
        keep = spec.frequency <= top
        ax_s.plot(spec.frequency[keep], spec.amplitude[keep], lw=0.9)
        ax_s.axvline(spec.peak, color="C1", ls="--", lw=0.9, label=f"peak {spec.peak:.3g} Hz")
        if reference is not None and rec.technique in reference:
            ref = reference[cast(str, rec.technique)]  # a key of reference: a str
            f_ref = ref["frequency"] if isinstance(ref, Mapping) else ref.frequency
            ax_s.axvline(f_ref, color="C2", ls=":", lw=1.2, label=f"reference {f_ref:.3g} Hz")
        ax_s.set(xlabel="frequency [Hz]", ylabel="amplitude [N]", title=f"{tag}: spectrum")
        ax_s.legend(loc="upper right", fontsize=8)
        ax_s.grid(alpha=0.3)
    heading = title or "Force and spectrum"
    if any(rec.synthetic for _, rec in rows) and "synthetic" not in heading.lower():
        heading += " (synthetic data)"
    fig.suptitle(heading)
    if path is not None:
        _save(fig, Path(path))
    return fig


def _rows(recordings: Any) -> list[tuple[str, Recording]]:
    if isinstance(recordings, Recording):
        items = [(recordings.technique or "recording", recordings)]
    elif isinstance(recordings, Mapping):
        items = [(str(k), v) for k, v in recordings.items()]
    elif isinstance(recordings, Sequence):
        items = [(r.technique or f"recording {i}", r) for i, r in enumerate(recordings)]
    else:
        items = []
    if not items or not all(isinstance(r, Recording) for _, r in items):
        raise InvalidInput("recordings", recordings, "a Recording, a list or a mapping of them")
    return items


def plot_suffixes() -> frozenset[str]:
    """The file suffixes a plot can be saved as (matplotlib's formats, e.g. ``".png"``;
    ``""``: no suffix, PNG), to check an output name before the work that leads to it."""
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

    Args:
        t: Times (K,) [s].
        plate: Plate force (K,) [N].
        hands: ``{arm name: wrist normal force (K,) [N]}``.
        path: Where to save the figure (atomically), or None.
        title: Figure title (``(synthetic data)`` is appended).
        time_window: (start, end) [s] shown; default the whole record.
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


def _save(fig: Figure, path: Path) -> None:
    check_output(path, suffixes=plot_suffixes())  # matplotlib would say "Format 'xyz' is..."
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=110)


__all__ = ["plot_hands", "plot_recordings", "plot_suffixes"]
