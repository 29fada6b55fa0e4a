"""What a sweep's results say, per technique and region: how many cases pass every cell,
how many ran without a safety event, the worst force margin and tracking error, and which
cases failed (each rerunnable alone: ``massage-opt sweep SPEC --case ID``); two figures
against the tissue's stiffness; a self-contained page.
"""

from __future__ import annotations

import base64
import html
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from massage_opt._io import atomic_path, write_text_atomic
from massage_opt.analysis.features import FEATURE_NAMES
from massage_opt.analysis.page import STYLE

#: Cells of a technique's comparison with Table I.
CELLS = len(FEATURE_NAMES)


@dataclass(frozen=True)
class GroupSummary:
    """The cases of one technique on one region.

    Attributes:
        technique, region: The group.
        cases: Cases in it.
        errors: Cases that could not run (planning or simulation raised).
        all_cells: Fraction of the cases whose headline (the lower of plate and wrist on
            the whole technique phase) has every cell within tolerance of Table I.
        mean_cells: Mean headline cells of the cases that were compared.
        no_events: Fraction of the cases without a safety event (a fault case is expected
            to stop: this counts the stops, :attr:`failed` does not).
        worst_margin: Smallest margin of the true tissue force to the region's limit [N],
            and its case.
        worst_tracking: Largest RMS of plate force minus desired force [N], and its case.
        failed: The ids of the cases that failed (error, force over the limit, or a
            safety event without an injected fault).
    """

    technique: str
    region: str
    cases: int
    errors: int
    all_cells: float
    mean_cells: float | None
    no_events: float
    worst_margin: tuple[float | None, str]
    worst_tracking: tuple[float | None, str]
    failed: tuple[str, ...]


@dataclass(frozen=True)
class SweepSummary:
    """A sweep's results by technique and region.

    Attributes:
        groups: One per technique and region, in the sweep's order.
        failures: Failed case id -> why.
        cases: Cases summarized.
    """

    groups: tuple[GroupSummary, ...]
    failures: dict[str, str]
    cases: int

    def table(self) -> str:
        """The summary as a fixed-width text table, the failed cases below it."""
        head = ("technique", "region", "cases", f"all {CELLS} cells", "mean cells",
                "no safety event", "not failed", "worst margin [N]",
                "worst tracking RMS [N]")  # fmt: skip
        rows = [head]
        for g in self.groups:
            rows.append((
                g.technique, g.region, str(g.cases), _pct(g.all_cells), _num(g.mean_cells, 1),
                _pct(g.no_events), _pct(1.0 - len(g.failed) / g.cases if g.cases else 0.0),
                f"{_num(g.worst_margin[0], 1)} ({g.worst_margin[1]})",
                f"{_num(g.worst_tracking[0], 2)} ({g.worst_tracking[1]})",
            ))  # fmt: skip
        widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                 for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        if self.failures:
            lines += ["", f"failed cases ({len(self.failures)}):"]
            lines += [f"  {i}: {why}" for i, why in self.failures.items()]
        else:
            lines += ["", "failed cases: none"]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"cases": self.cases, "groups": [asdict(g) for g in self.groups],
                "failures": dict(self.failures)}  # fmt: skip


def summarize(rows: Sequence[Mapping[str, Any]]) -> SweepSummary:
    """The :class:`SweepSummary` of results-table rows (``case.COLUMNS``)."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for row in rows:
        key = (str(row["technique"]), str(row.get("region") or "(not run)"))
        groups.setdefault(key, []).append(row)
    out = []
    for (technique, region), members in groups.items():
        compared = [r["cells"] for r in members if r.get("cells") is not None]
        out.append(GroupSummary(
            technique=technique, region=region, cases=len(members),
            errors=sum(r["status"] != "ok" for r in members),
            all_cells=sum(c == CELLS for c in compared) / len(members),
            mean_cells=sum(compared) / len(compared) if compared else None,
            no_events=sum(r["status"] == "ok" and not r["safety_events"]
                          for r in members) / len(members),
            worst_margin=_extreme(members, "margin", min),
            worst_tracking=_extreme(members, "tracking_rms", max),
            failed=tuple(r["id"] for r in members if r.get("failure")),
        ))  # fmt: skip
    failures = {r["id"]: (r["error"] or "error") if r["status"] != "ok" else r["failure"]
                for r in rows if r.get("failure")}  # fmt: skip
    return SweepSummary(tuple(out), failures, len(rows))


def _extreme(rows: Iterable[Mapping[str, Any]], name: str, pick: Any) -> tuple[float | None, str]:
    values = [(float(r[name]), str(r["id"])) for r in rows
              if r.get(name) is not None and math.isfinite(float(r[name]))]  # fmt: skip
    if not values:
        return None, "–"
    return pick(values, key=lambda v: v[0])


def plot_summary(rows: Sequence[Mapping[str, Any]], folder: str | os.PathLike[str]
                 ) -> dict[str, Path]:  # fmt: skip
    """Two figures in ``folder``: ``tracking_vs_stiffness.png`` (plate tracking RMS) and
    ``peak_force_vs_stiffness.png`` (peak true tissue force, the region's limit dashed),
    each against the tissue's stiffness factor, one panel per technique, one marker per
    fault kind. Returns the files by role."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    folder = Path(folder)
    techniques = list(dict.fromkeys(str(r["technique"]) for r in rows))
    kinds = list(dict.fromkeys(_fault_kind(r) for r in rows))
    markers = dict(zip(kinds, "o^sDvP*Xh<>p" * 4, strict=False))
    files = {}
    figures = (("tracking", "tracking_rms", "plate tracking RMS [N]"),
               ("peak_force", "peak_true_force", "peak true tissue force [N]"))  # fmt: skip
    for role, column, label in figures:
        fig = Figure(figsize=(max(5.0, 3.6 * len(techniques)), 3.4), constrained_layout=True)
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(techniques), squeeze=False)[0]
        for ax, technique in zip(axes, techniques, strict=True):
            mine = [r for r in rows if r["technique"] == technique and r.get(column) is not None]
            for kind in kinds:
                pts = sorted((float(r.get("tissue_scale") or 1.0), float(r[column]))
                             for r in mine if _fault_kind(r) == kind)  # fmt: skip
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.plot(xs, ys, marker=markers[kind], linestyle="-" if kind == "none"
                            else "", label=kind, alpha=0.8)  # fmt: skip
            if role == "peak_force":
                limits = sorted({float(r["limit"]) for r in mine if r.get("limit")})
                for lim in limits:
                    ax.axhline(lim, color="k", linestyle="--", linewidth=0.8)
            ax.set_xscale("log")
            scales = sorted({float(r.get("tissue_scale") or 1.0) for r in mine}) or [1.0]
            ax.set_xticks(scales, [f"{x:g}" for x in scales])
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_title(technique)
            ax.set_xlabel("tissue stiffness factor [-]")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[-1].legend(fontsize=7, loc="best")
        fig.suptitle(f"{label} vs tissue stiffness (simulated)", fontsize=10)
        path = folder / f"{role}_vs_stiffness.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        files[role] = path
    return files


def _fault_kind(row: Mapping[str, Any]) -> str:
    spec = str(row.get("fault") or "none")
    return ";".join(s.split(":")[0].strip() for s in spec.split(";") if s.strip())


def write_sweep_page(folder: str | os.PathLike[str], summary: SweepSummary, title: str,
                     figures: Mapping[str, Path], notes: Sequence[str] = ()) -> Path:  # fmt: skip
    """``folder/index.html``: the summary table, the failed cases with the command that
    reruns each, and the figures embedded (it opens with no server and no network)."""
    e = html.escape
    head = ["technique", "region", "cases", "errors", f"all {CELLS} cells", "mean cells",
            "no safety event", "worst margin [N]", "worst tracking RMS [N]", "failed"]  # fmt: skip
    rows = []
    for g in summary.groups:
        cells = [g.technique, g.region, g.cases, g.errors, _pct(g.all_cells),
                 _num(g.mean_cells, 1), _pct(g.no_events),
                 f"{_num(g.worst_margin[0], 1)} ({g.worst_margin[1]})",
                 f"{_num(g.worst_tracking[0], 2)} ({g.worst_tracking[1]})", len(g.failed)]
        rows.append("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in cells) + "</tr>")
    failed = "".join(f"<li><code>{e(i)}</code>: {e(why)}</li>"
                     for i, why in summary.failures.items()) or "<li>none</li>"  # fmt: skip
    images = "".join(
        f'<figure><img alt="{e(p.name)}" src="data:image/png;base64,'
        f'{base64.b64encode(Path(p).read_bytes()).decode("ascii")}"><figcaption>'
        f"{e(p.name)}</figcaption></figure>"
        for p in figures.values()
    )  # fmt: skip
    text = "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(title)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{e(title)}</h1>",
        '<p class="synthetic"><b>Synthetic data.</b> Every case is a simulated run '
        "(PyBullet, a soft nonlinear mannequin, simulated sensors).</p>",
        *(f"<p>{e(n)}</p>" for n in notes),
        "<h2>By technique and region</h2><table><tr>"
        + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>" + "".join(rows) + "</table>",
        "<h2>Failed cases</h2><p>Rerun one alone with <code>massage-opt sweep SPEC --case "
        "ID</code>.</p><ul>" + failed + "</ul>",
        "<h2>Figures</h2>" + images, "</body></html>",
    ])  # fmt: skip
    return write_text_atomic(Path(folder) / "index.html", text + "\n")


def _pct(x: float) -> str:
    return f"{100.0 * x:.0f} %"


def _num(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


__all__ = ["GroupSummary", "SweepSummary", "plot_summary", "summarize", "write_sweep_page"]
