"""``massage-opt analyze FILE.csv``: the feature table of a force recording or of a run log,
optionally compared with the expert (Table I) and plotted (force curve and spectrum side by
side).

FILE is a recording (``time_s,force_N``; see :mod:`massage_opt.analysis.recording` for the
hand-made and exported files it reads) or a run log written by ``massage-opt simulate`` or
``massage-opt reproduce``. Of a run log it analyses one force channel (``--channel``: the
force plate by default, like the expert's instrument) over the technique phase, and compares
it with the expert's row of the technique named in the log's header (``--technique``
overrides it). A run log is simulated, so its data is synthetic."""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np

from massage_opt._csv import sniff_file
from massage_opt._io import check_output, jsonable
from massage_opt.analysis.compare import compare
from massage_opt.analysis.features import FEATURE_NAMES, FEATURE_UNITS, FeatureWarning
from massage_opt.analysis.plots import ForceTrace, plot_recordings, plot_suffixes
from massage_opt.analysis.recording import Recording, load_recording
from massage_opt.analysis.reference import EXPERT
from massage_opt.cli import add_command
from massage_opt.errors import InvalidInput, UnknownTechnique
from massage_opt.sim.log import CHANNELS, RUN_LOG_FORMAT, RunLog, load_run_log


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(subparsers, "analyze")
    parser.add_argument(
        "recording",
        metavar="FILE",
        help="CSV file: a recording with columns time_s,force_N, or a run log",
    )
    parser.add_argument(
        "--technique",
        metavar="NAME",
        help=f"compare with the expert's Table I row of NAME ({', '.join(EXPERT)}); a run "
        "log is compared with its own technique unless NAME is given",
    )
    parser.add_argument(
        "--channel",
        choices=list(CHANNELS),
        help="force channel of a run log: the force plate (default), the wrist F/T sensor or "
        "the true tissue force",
    )
    parser.add_argument(
        "--plot",
        metavar="OUT.png",
        help="write the force curve (with a run log's desired force f_d and, with a technique, "
        "the expert's Table I max..min band and mean) and the spectrum (its fundamental and "
        "the expert's frequency)",
    )
    parser.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    if args.technique is not None and args.technique not in EXPERT:
        raise UnknownTechnique(args.technique, EXPERT)
    if args.plot:
        check_output(args.plot, suffixes=plot_suffixes())
    log: RunLog | None = None
    if sniff_file(args.recording) == RUN_LOG_FORMAT:
        log = load_run_log(args.recording)
        channel = args.channel or "plate"
        rec = log.to_recording(channel)
    elif args.channel is not None:
        raise InvalidInput(
            "--channel", args.channel, "no --channel for a recording (it has one force column)"
        )
    else:
        channel = None
        rec = load_recording(args.recording)
    technique = args.technique
    if technique is None and log is not None and rec.technique in EXPERT:
        technique = rec.technique  # a run log is compared with its own technique
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FeatureWarning)
        feats = rec.features()
    notes = [str(w.message) for w in caught if issubclass(w.category, FeatureWarning)]
    comparison = compare({technique: feats}) if technique else None
    if args.plot:
        label = technique or rec.technique or "recording"
        plot_recordings(
            {label: _trace(rec, log, technique)},
            args.plot,
            reference=EXPERT if technique else None,
            title=f"{args.recording}",
        )
    safety = log.safety_events if log is not None else []
    if args.json:
        out = {
            "file": args.recording,
            "kind": "run_log" if log is not None else "recording",
            "synthetic": rec.synthetic,
            "technique": rec.technique,
            "source": rec.source,
            "channel": channel,
            "window": rec.meta.get("window") if log is not None else None,
            "safety_events": len(safety) if log is not None else None,
            "features": feats.to_dict(),
            "units": dict(FEATURE_UNITS, resolution="Hz", duration="s", rate="Hz"),
            "warnings": notes,
            "comparison": comparison.to_dict() if comparison else None,
            "plot": args.plot,
        }
        args.summary = jsonable(out)
        return 0
    print(
        f"{args.recording}: {_kind(rec, log)}, {feats.n} samples at {feats.rate:.6g} Hz, "
        f"{feats.duration:.3f} s" + (" (resampled to a uniform grid)" if feats.resampled else "")
    )
    if rec.source:
        print(f"source: {rec.source}")
    if safety:
        first = safety[0]
        print(f"safety: {len(safety)} event(s) in the run, the first at t = {first['t']:.3f} s")
    for name in FEATURE_NAMES:
        print(f"  {name + ' [' + FEATURE_UNITS[name] + ']':<16}{getattr(feats, name):>12.4f}")
    print(f"  {'resolution [Hz]':<16}{feats.resolution:>12.4f}")
    print(f"  {'cycles [-]':<16}{feats.cycles:>12.2f}")
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    if comparison is not None:
        print(f"\n{technique} vs expert (Table I):")
        print(comparison.table())
    if args.plot:
        print(f"plot written to {args.plot}")
    return 0


def _trace(rec: Recording, log: RunLog | None, technique: str | None) -> ForceTrace:
    """What the plot draws: the record analysed (its features are those of the whole record,
    so no window is shaded and the spectrum is that of the table), of a run log also its
    desired force, and the expert row of ``technique`` (the one compared with, which may
    not be the record's own).

    Parameters
    ----------
    rec : Recording
        The record analysed (of a run log: its technique phase).
    log : RunLog or None
        The run log it comes from, if any.
    technique : str or None
        The Table I row compared with.

    Returns
    -------
    ForceTrace
        The trace for :func:`~massage_opt.analysis.plots.plot_recordings`.
    """
    if log is None:
        return ForceTrace(rec, technique=technique)
    # the rows RunLog.to_recording took: the technique phase, else every row
    rows = log.mask("technique")
    if not rows.any():
        rows = np.ones(len(log.t), dtype=bool)
    return ForceTrace(rec, f_d=log.f_d[rows], window_name=rec.meta.get("window", ""),
                      technique=technique)  # fmt: skip


def _kind(rec: Recording, log: RunLog | None) -> str:
    if log is None:
        return "SYNTHETIC data" if rec.synthetic else "recording"
    what = f" ({rec.technique})" if rec.technique else ""
    return f"SYNTHETIC data: simulated run{what}" if rec.synthetic else f"run log{what}"
