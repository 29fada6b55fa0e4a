"""Evaluation of simulated runs against the paper: features vs the expert (Table I), side by
side with the paper's robot (Table II), per-cell pass/fail, fidelity score, force tracking.

Channels. The expert's force was measured under the treated surface (ZTC-II,
docs/facts.md#expert-force-instrument); the paper's robot with its wrist FT 300-S. A run
log has both: ``plate_force`` (the force plate under the simulated tissue) and
``wrist_force`` (the simulated FT 300-S, as the controller sees it). The comparison uses
the plate by default, like the expert's instrument; the wrist channel's features are
reported too.

Window. Features are computed over the technique phase of the run (approach and retract
excluded), in steady operation: from ``SETTLE_TIME`` after the first contact (the settling
from the plan's nominal indentation to the measured force is reported in the tracking
errors, not in the features). Vibrate uses the samples with the vibration module on (the
technique proper: pressing and vibrating). For press, whose expert record never leaves the
body (Table I minimum above 1 N), only the samples where the plan asks for contact
(``f_d > 0``) are used, since a planned cycle may lift off while the expert kept the hand on.

Tracking (press, push, vibrate): RMS and largest |f - f_d| [N] over the contact samples, also
after the first second of contact (the settling from the plan's nominal indentation). For
vibrate the arm holds the mean force and the vibration module makes the oscillation, so its
error is also given against ``f_d`` averaged over one vibration period.

Why a cell fails. Each failed cell gets a reason: if the plan's own desired force ``f_d``
misses the cell too, the cause is upstream (the technique profile or the planner, e.g. a
beat slowed down to the arm's limits); otherwise it is the execution (tracking, contact
dynamics, sensing), and the reason gives the desired force's value for comparison.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from massage_opt._io import jsonable
from massage_opt.analysis.compare import DEFAULT_RULE, Comparison, ToleranceRule, compare
from massage_opt.analysis.features import (
    FEATURE_NAMES,
    FEATURE_UNITS,
    Features,
    features,
    segments,
)
from massage_opt.analysis.reference import EXPERT, PAPER_ROBOT
from massage_opt.errors import InvalidInput
from massage_opt.techniques import TECHNIQUE_REGISTRY, get_technique

#: Techniques whose force tracks f_d (the beat runs in position mode).
TRACKED = tuple(name for name, t in TECHNIQUE_REGISTRY.items() if not t.position_mode)
SETTLE_TIME = 1.0  # [s] of contact excluded from the "settled" tracking error
CHANNELS = ("plate", "wrist")


@dataclass(frozen=True)
class TrackingError:
    """Force-tracking error of one channel against f_d.

    Attributes:
        rms: Root mean square of f - f_d [N] over the contact samples.
        max: Largest |f - f_d| [N].
        rms_settled: RMS [N] after the first ``SETTLE_TIME`` of each contact segment.
        max_settled: Largest |f - f_d| [N] after it.
        n: Number of samples.
        reference: ``"f_d"`` or ``"f_d (vibration-period mean)"``.
    """

    rms: float
    max: float
    rms_settled: float
    max_settled: float
    n: int
    reference: str = "f_d"


#: The evaluation windows, headline first (module docstring).
WINDOWS = ("whole", "settled")
#: The force sources scored against Table I: the plan's desired force and both channels.
SOURCES = ("f_d", "plate", "wrist")


@dataclass(frozen=True)
class EvalWindow:
    """The samples one score is computed on.

    Attributes:
        name: ``"whole"`` or ``"settled"``.
        description: What the window holds, in words (e.g. ``"vibration on, from 1 s
            after the first contact"``).
        start: Time of its first sample [s].
        end: Time of its last sample [s].
        samples: Number of samples.
        segments: Number of contiguous runs (features are computed per run, never
            spliced).
        mask: The samples (boolean, the log's length); not serialized.
    """

    name: str
    description: str
    start: float
    end: float
    samples: int
    segments: int
    mask: np.ndarray = field(repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if k != "mask"}


@dataclass
class TechniqueEvaluation:
    """One technique's run, evaluated.

    Attributes:
        technique: Technique name.
        channel: The channel of the headline comparison ``expert``: the lower scoring of
            plate and wrist on the whole technique phase (unless the caller chose one).
        windows: The evaluation windows by name (:data:`WINDOWS`).
        features: Features per window and source (``features["whole"]["plate"]``);
            sources :data:`SOURCES`.
        scores: Comparison with Table I per window and source (7 cells each).
        expert: The headline comparison: ``scores["whole"][channel]``.
        paper_robot: Comparison of the paper's robot (Table II) with Table I.
        tracking: Tracking errors per channel (press, push, vibrate); for vibrate also
            ``"plate_mean"`` against the vibration-period mean of f_d.
        reasons: Why each failed cell of ``expert`` failed (feature -> text).
        meta: Run metadata (frequency used, real-time factor...).
    """

    technique: str
    channel: str
    windows: dict[str, EvalWindow]
    features: dict[str, dict[str, Features]]
    scores: dict[str, dict[str, Comparison]]
    expert: Comparison
    paper_robot: Comparison
    tracking: dict[str, TrackingError] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def score(self, source: str, window: str = "whole") -> int:
        """Cells of ``source`` on ``window`` within tolerance of Table I."""
        return self.scores[window][source].score

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict."""
        return {
            "technique": self.technique,
            "channel": self.channel,
            "windows": {k: w.to_dict() for k, w in self.windows.items()},
            "features": {w: {k: v.to_dict() for k, v in f.items()}
                         for w, f in self.features.items()},  # fmt: skip
            "scores": {w: {k: v.to_dict() for k, v in c.items()}
                       for w, c in self.scores.items()},  # fmt: skip
            "expert": self.expert.to_dict(),
            "paper_robot": self.paper_robot.to_dict(),
            "tracking": {k: asdict(v) for k, v in self.tracking.items()},
            "reasons": dict(self.reasons),
            "meta": jsonable(self.meta),
        }


@dataclass
class Evaluation:
    """All techniques: the Table II analog and the fidelity scores.

    Attributes:
        techniques: Per-technique evaluations, in order.
        rule: Tolerance rule.
    """

    techniques: dict[str, TechniqueEvaluation]
    rule: ToleranceRule = DEFAULT_RULE

    def total_of(self, source: str, window: str = "whole") -> int:
        """Cells of ``source`` on ``window`` within tolerance, summed over the techniques
        (missing sources, e.g. a constant f_d, count 0)."""
        return sum(
            e.scores[window][source].score
            for e in self.techniques.values()
            if source in e.scores.get(window, {})
        )

    @property
    def score(self) -> int:
        """The headline fidelity: the lower of the plate's and the wrist's cells within
        tolerance of Table I on the whole technique phase."""
        return min(self.total_of("plate"), self.total_of("wrist"))

    @property
    def total(self) -> int:
        """Number of cells compared."""
        return sum(e.expert.total for e in self.techniques.values())

    @property
    def paper_score(self) -> int:
        """Cells of the paper's robot (Table II) within tolerance of the expert."""
        return sum(e.paper_robot.score for e in self.techniques.values())

    def score_matrix(self) -> dict[str, dict[str, int]]:
        """``{window: {source: cells}}`` over all techniques."""
        return {w: {s: self.total_of(s, w) for s in SOURCES} for w in WINDOWS}

    def table(self) -> str:
        """The Table II analog: per technique and feature, expert | paper robot | f_d,
        plate and wrist on the whole technique phase and on the settled window, each
        with ok/FAIL under the rule; the windows; then the scores."""
        lines = []
        for name, ev in self.techniques.items():
            lines.append(f"{name}")
            for w in ev.windows.values():
                lines.append(
                    f"  window {w.name}: {w.description}; {w.start:.2f}-{w.end:.2f} s, "
                    f"{w.samples} samples in {w.segments} segment(s)"
                )
            cols = [(w, s) for w in WINDOWS for s in SOURCES]
            head = f"  {'feature':<15}{'expert':>8}{'paper':>13}" + "".join(
                f"{s + ' ' + w[0]:>13}" for w, s in cols
            )
            lines.append(head)
            for feature in FEATURE_NAMES:
                paper = ev.paper_robot.cell(name, feature)
                label = f"{feature} [{FEATURE_UNITS[feature]}]"
                row = f"  {label:<15}{paper.reference:>8.2f}{_cell_text(paper)}"
                for w, s in cols:
                    comparison = ev.scores[w].get(s)
                    row += _cell_text(comparison.cell(name, feature)) if comparison else (
                        f"{'-':>13}")  # fmt: skip
                lines.append(row)
            row = f"  {'cells':<15}{'':>8}{ev.paper_robot.score:>10}/7 "
            for w, s in cols:
                comparison = ev.scores[w].get(s)
                row += f"{comparison.score if comparison else 0:>10}/7 "
            lines.append(row)
            for channel, err in ev.tracking.items():
                lines.append(
                    f"  tracking ({channel} vs {err.reference}): RMS {err.rms:.2f} N, max "
                    f"{err.max:.2f} N; after {SETTLE_TIME:g} s: RMS {err.rms_settled:.2f} N, "
                    f"max {err.max_settled:.2f} N"
                )
            for feature, why in ev.reasons.items():
                lines.append(f"  {feature} ({ev.channel}, whole) failed: {why}")
            lines.append("")
        lines.append("columns: w = whole technique phase (first to last planned contact), "
                     "s = settled window; f_d = the plan's desired force (the model's "
                     "ceiling), plate = force plate (the expert's instrument), wrist = FT "
                     "300-S (the paper robot's)")  # fmt: skip
        matrix = self.score_matrix()
        for w in WINDOWS:
            lines.append(
                f"cells on the {w} window: "
                + ", ".join(f"{s} {matrix[w][s]}/{self.total}" for s in SOURCES)
            )
        lines.append(
            f"fidelity (headline: the lower of plate and wrist on the whole technique "
            f"phase): ours {self.score}/{self.total}, paper robot {self.paper_score}/"
            f"{self.total}"
        )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable dict (the ``report.json`` content)."""
        return {
            "headline": "the lower of plate and wrist on the whole technique phase",
            "rule": asdict(self.rule),
            "score": self.score,
            "paper_score": self.paper_score,
            "total": self.total,
            "scores": self.score_matrix(),
            "techniques": {k: v.to_dict() for k, v in self.techniques.items()},
        }


def _cell_text(cell: Any) -> str:
    return f"{cell.measured:>8.2f} {'ok' if cell.passed else 'FAIL':>4}"


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x.copy()
    kernel = np.ones(n) / n
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, kernel, mode="valid")


def tracking_error(
    t: np.ndarray, force: np.ndarray, f_d: np.ndarray, reference: str = "f_d"
) -> TrackingError:
    """Tracking error of ``force`` [N] against ``f_d`` [N] at times ``t`` [s]."""
    if force.size == 0:
        raise InvalidInput("force", "empty", "samples in contact")
    e = force - f_d
    # settled: at least SETTLE_TIME after the start of each contact segment
    period = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    starts = np.r_[True, np.diff(t) > 1.5 * period] if t.size > 1 else np.array([True])
    seg_start = t[np.maximum.accumulate(np.where(starts, np.arange(t.size), 0))]
    settled = t >= seg_start + SETTLE_TIME
    es = e[settled] if settled.any() else e
    return TrackingError(
        float(np.sqrt(np.mean(e**2))),
        float(np.max(np.abs(e))),
        float(np.sqrt(np.mean(es**2))),
        float(np.max(np.abs(es))),
        int(e.size),
        reference,
    )


def _features(x: np.ndarray, rate: float, mask: np.ndarray | None = None) -> Features:
    with warnings.catch_warnings():
        # short quick runs: the record's cycles and periodicity are in its features
        warnings.simplefilter("ignore")
        return features(x, rate, mask=mask)


def _planned_contact(log: Any) -> tuple[np.ndarray, np.ndarray]:
    """The technique phase (the whole log if it has none) and its samples from the first
    to the last planned contact (``f_d > 0``)."""
    technique_phase = log.mask("technique")
    if not technique_phase.any():
        technique_phase = np.ones(len(log.t), dtype=bool)
    contact = np.flatnonzero(technique_phase & (log.f_d > 0))
    whole = technique_phase.copy()
    if contact.size:
        whole[: contact[0]] = False
        whole[contact[-1] + 1 :] = False
    return technique_phase, whole


def window_mask(log: Any, technique: str) -> tuple[np.ndarray, str]:
    """The settled window: boolean mask of its samples and its name (module docstring)."""
    technique_phase, whole = _planned_contact(log)
    contact = np.flatnonzero(whole)
    if contact.size:
        # steady operation: from SETTLE_TIME after the first contact of the technique
        technique_phase = technique_phase & (log.t >= log.t[contact[0]] + SETTLE_TIME)
    kind = TECHNIQUE_REGISTRY.get(technique)
    if kind and kind.vibration and int(np.sum(technique_phase & log.vibration)) >= 16:
        return technique_phase & log.vibration, "vibration on"
    expert = EXPERT.get(technique)
    if expert is not None and float(expert.min) > 1.0:
        pressed = technique_phase & (log.f_d > 0)
        if pressed.sum() >= 16:
            return pressed, "contact"
    return technique_phase, "technique"


_SETTLED = {
    "vibration on": "the vibration module on, from {s:g} s after the first contact",
    "contact": "planned contact (f_d > 0), from {s:g} s after the first contact",
    "technique": "the technique phase from {s:g} s after the first contact",
}


def windows(log: Any, technique: str) -> dict[str, EvalWindow]:
    """The two evaluation windows of a run (:data:`WINDOWS`): ``"whole"``, the technique
    phase from its first to its last planned contact, and ``"settled"``
    (:func:`window_mask`)."""
    _, whole = _planned_contact(log)
    settled, name = window_mask(log, technique)
    described = {
        "whole": (whole, "the technique phase, first to last planned contact (f_d > 0)"),
        "settled": (settled, _SETTLED[name].format(s=SETTLE_TIME)),
    }
    out = {}
    for key, (mask, text) in described.items():
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            raise InvalidInput("log", f"{technique} run without samples in its {key} window",
                               "a run that reaches the technique phase")  # fmt: skip
        out[key] = EvalWindow(key, text, float(log.t[idx[0]]), float(log.t[idx[-1]]),
                              int(idx.size), len(segments(mask)), mask)  # fmt: skip
    return out


def evaluate_run(
    log: Any,
    technique: str | None = None,
    *,
    channel: str | None = None,
    rule: ToleranceRule = DEFAULT_RULE,
) -> TechniqueEvaluation:
    """Evaluate one run log (see the module docstring).

    Args:
        log: A :class:`massage_opt.sim.log.RunLog`.
        technique: Technique name (default: the log's, ``log.info.technique``).
        channel: The headline channel: ``"plate"`` (like the expert's ZTC-II) or
            ``"wrist"`` (like the paper's robot); default the lower scoring of the two on
            the whole technique phase (the plate on a tie).
        rule: Tolerance rule.
    """
    if channel is not None and channel not in CHANNELS:
        raise InvalidInput("channel", channel, f"one of {CHANNELS}")
    technique = technique or str(log.technique or "")
    info = log.info
    if technique not in EXPERT:
        raise InvalidInput("technique", technique, f"one of {sorted(EXPERT)}")
    wins = windows(log, technique)
    rate = log.rate
    signals = {"f_d": log.f_d, "plate": log.plate_force, "wrist": log.wrist_force}
    feats: dict[str, dict[str, Features]] = {}
    scores: dict[str, dict[str, Comparison]] = {}
    for key, win in wins.items():
        feats[key], scores[key] = {}, {}
        for source, values in signals.items():
            try:
                feats[key][source] = _features(values, rate, win.mask)
            except InvalidInput:  # e.g. a short run whose window holds a constant f_d
                if source != "f_d":
                    raise InvalidInput(
                        "log",
                        f"{technique} run of {log.t[-1]:.1f} s",
                        f"a run whose {key} window ({win.description}) holds a varying "
                        "force: run longer (more cycles)",
                    ) from None
                continue
            scores[key][source] = compare({technique: feats[key][source]}, EXPERT, rule)
    if channel is None:
        channel = min(CHANNELS, key=lambda ch: (scores["whole"][ch].score, ch != "plate"))
    mine = scores["whole"][channel]
    paper = compare({technique: PAPER_ROBOT[technique]}, EXPERT, rule)
    planned = scores["whole"].get("f_d")
    mask = wins["whole"].mask
    tracking: dict[str, TrackingError] = {}
    if technique in TRACKED:
        # tracking covers every contact sample of the technique, the settling included
        contact = log.mask("technique") & (log.f_d > 0)
        t = log.t[contact]
        for ch, values in (("plate", log.plate_force), ("wrist", log.wrist_force)):
            tracking[ch] = tracking_error(t, values[contact], log.f_d[contact])
        if get_technique(technique).vibration:
            freq = info.technique_frequency if info is not None else 7.49
            n = max(1, int(round(rate / freq)))
            f_mean = _moving_mean(log.f_d, n)
            tracking["plate_mean"] = tracking_error(
                t, log.plate_force[contact], f_mean[contact], "f_d (vibration-period mean)"
            )
    reasons = {}
    for cell in mine.failed():
        if planned is None:
            reasons[cell.feature] = (
                "not diagnosed: the desired force is constant over this window (a short run)"
            )
            continue
        planned_cell = planned.cell(technique, cell.feature)
        unit = "" if FEATURE_UNITS[cell.feature] == "-" else FEATURE_UNITS[cell.feature]
        if not planned_cell.passed:
            why = (
                f"upstream: the plan's desired force already gives "
                f"{planned_cell.measured:.2f} {unit} (expert {cell.reference:.2f} {unit}, "
                f"tolerance {cell.tolerance:.2f})"
            )
            used = asdict(info.used) if info is not None else {}
            requested = asdict(info.requested) if info is not None else {}
            if (
                cell.feature == "frequency"
                and used
                and requested
                and (
                    abs(float(used.get("frequency", 0)) - float(requested.get("frequency", 0)))
                    > 1e-6
                )
            ):
                why += (
                    f"; the planner slowed the cycle from {float(requested['frequency']):.2f} "
                    f"Hz to {float(used['frequency']):.2f} Hz to stay within the arm's limits"
                )
            if cell.feature == "min" and float(log.f_d[mask].min()) <= 0:
                why += "; the plan lifts the tool off between cycles"
        else:
            why = (
                f"execution: the plan's desired force gives {planned_cell.measured:.2f} {unit}, "
                f"the simulated {channel} force {cell.measured:.2f} {unit}"
            )
            if cell.feature in ("std", "kurtosis", "skew") and get_technique(technique).vibration:
                why += " (the vibration module's stroke sets the oscillation, not f_d)"
            if get_technique(technique).position_mode:
                why += " (position mode: the strike's force follows the contact dynamics)"
        reasons[cell.feature] = why
    facts = (
        {k: v for k, v in info.as_dict().items()
         if k in ("technique", "tool", "region", "target", "used", "requested")}
        if info is not None else {}
    )  # fmt: skip
    meta = {
        **facts,
        **{k: log.meta[k] for k in ("real_time_factor", "simulated_time", "wall_time",
                                    "tissue", "tissue_patches", "command_use")
           if k in log.meta},  # fmt: skip
    }
    return TechniqueEvaluation(technique, channel, wins, feats, scores, mine, paper, tracking,
                               reasons, meta)  # fmt: skip


#: A hand touches the body while its true contact force is above this [N].
CONTACT_FORCE = 1.0


@dataclass(frozen=True)
class HandSummary:
    """One hand of a station run over the evaluated window.

    Attributes:
        rate: Fundamental frequency of its wrist force [Hz] (its own strike rate).
        contact_fraction: Fraction of the window its true contact force exceeds
            :data:`CONTACT_FORCE` [-].
        peak: Largest true contact force of the hand [N].
        window: The window's name (:func:`window_mask` of the combined run).
    """

    rate: float
    contact_fraction: float
    peak: float
    window: str


def hands_summary(logs: Mapping[str, Any], combined: Any,
                  technique: str | None = None) -> dict[str, HandSummary]:  # fmt: skip
    """Each hand's rate, contact fraction and peak (a station's run: per-arm ``logs`` and
    the ``combined`` log, whose window is used for every hand)."""
    technique = technique or str(combined.technique or "")
    mask, window = window_mask(combined, technique)
    out = {}
    for name, log in logs.items():
        feats = _features(np.asarray(log.wrist_force), combined.rate, mask)
        true = np.asarray(log.true_force)[mask]
        out[name] = HandSummary(float(feats.frequency), float(np.mean(true > CONTACT_FORCE)),
                                float(np.max(true)) if true.size else 0.0, window)  # fmt: skip
    return out


def evaluate(
    logs: Mapping[str, Any], *, channel: str | None = None, rule: ToleranceRule = DEFAULT_RULE
) -> Evaluation:
    """Evaluate several runs ``{technique: RunLog}``: the Table II analog and scores
    (``channel`` as :func:`evaluate_run`'s)."""
    if not isinstance(logs, Mapping) or not logs:
        raise InvalidInput("logs", logs, "a non-empty mapping {technique: RunLog}")
    return Evaluation(
        {name: evaluate_run(log, name, channel=channel, rule=rule) for name, log in logs.items()},
        rule,
    )


__all__ = [
    "CONTACT_FORCE",
    "EvalWindow",
    "SOURCES",
    "WINDOWS",
    "windows",
    "SETTLE_TIME",
    "TRACKED",
    "Evaluation",
    "HandSummary",
    "TechniqueEvaluation",
    "TrackingError",
    "evaluate",
    "evaluate_run",
    "hands_summary",
    "tracking_error",
    "window_mask",
]
