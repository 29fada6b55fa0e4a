"""The results of a reproduce run as one self-contained web page (``index.html``), built
from ``report.json`` alone and the figures beside it: the Table II analog with pass/fail
per cell on both channels and the desired force, the score matrix, the figures (embedded
as ``data:`` URIs), tracking errors, safety events, the plans, the 3D replays (linked:
each is a page of its own) and the run's provenance. It opens from the folder with no
server and no network."""

from __future__ import annotations

import base64
import html
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from massage_opt._io import write_text_atomic
from massage_opt.analysis.evaluate import SOURCES, WINDOWS
from massage_opt.errors import FileFormatError

REPORT_FORMAT = "massage_opt.reproduce"

#: Column titles of the sources.
_SOURCE_TITLES = {
    "f_d": "f_d (desired)",
    "plate": "plate (simulated)",
    "wrist": "wrist FT 300-S (simulated)",
}

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; padding: 0 1em;
       color: #222; }
h1 { font-size: 1.6em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th { background: #f2f2f2; } td.name { text-align: left; }
td.ok { background: #e5f5e0; } td.fail { background: #fde0dd; }
.synthetic { background: #fff3cd; border: 1px solid #e0c060; padding: 0.6em 1em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
code, pre { background: #f6f6f6; } pre { padding: 0.6em; overflow-x: auto; }
"""


def write_page(
    folder: str | os.PathLike[str],
    report: Mapping[str, Any] | None = None,
    name: str = "index.html",
) -> Path:
    """Write ``folder/name`` from ``report`` (default: ``folder/report.json``) and the
    figures the report lists; return its path.

    Raises:
        FileFormatError: ``report.json`` is missing, unreadable or not a reproduce report.
    """
    folder = Path(folder)
    if report is None:
        report = read_report(folder / "report.json")
    return write_text_atomic(folder / name, page(report, folder))


def read_report(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A reproduce run's ``report.json``; :class:`FileFormatError` if it is not one."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(str(path), f"not a readable JSON report ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT:
        raise FileFormatError(str(path), f"not a report of format {REPORT_FORMAT!r}")
    return doc


def page(report: Mapping[str, Any], folder: Path) -> str:
    """The HTML text of the page (figures read from ``folder``)."""
    files = report.get("files", {})
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>massage_opt reproduce: simulated robot vs the expert</title>",
        f"<style>{STYLE}</style></head><body>",
        "<h1>massage_opt reproduce: the seed paper's experiment, simulated</h1>",
        '<p class="synthetic"><b>Synthetic data.</b> The robot runs are simulated (PyBullet, '
        "a soft nonlinear mannequin, simulated wrist F/T sensor and force plate); the expert "
        "(Table I) and the paper's robot (Table II) are the seed paper's published figures."
        + (
            " <b>Quick run</b>: short technique phases, a smoke test."
            if report.get("quick")
            else ""
        )
        + "</p>",
        _headline(report),
        _score_matrix(report),
        _cells(report),
        _figures(report, folder, files),
        _replays(files),
        _tracking(report),
        _safety(report),
        _plans(report),
        _provenance(report, files),
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def _e(value: Any) -> str:
    return html.escape(str(value))


def _num(value: Any, digits: int = 2) -> str:
    return "–" if value is None else f"{float(value):.{digits}f}"


def _headline(report: Mapping[str, Any]) -> str:
    score, total = report.get("score"), report.get("total")
    paper = report.get("paper_score")
    return (
        f"<p><b>Fidelity: {_e(score)}/{_e(total)} cells</b> within tolerance of the "
        f"expert (Table I), {_e(report.get('headline', ''))}; the paper's robot "
        f"(Table II): {_e(paper)}/{_e(total)}. Tolerance rule: "
        f"<code>{_e(json.dumps(report.get('rule', {})))}</code>.</p>"
    )


def _score_matrix(report: Mapping[str, Any]) -> str:
    scores = report.get("scores", {})
    rows = [
        "<h2>Scores by window and source</h2>",
        "<table><tr><th>window</th>"
        + "".join(f"<th>{_e(_SOURCE_TITLES.get(s, s))}</th>" for s in SOURCES)
        + "</tr>",
    ]
    for window in WINDOWS:
        cells = scores.get(window, {})
        rows.append(
            f'<tr><td class="name">{_e(window)}</td>'
            + "".join(f"<td>{_e(cells.get(s, '–'))}</td>" for s in SOURCES)
            + "</tr>"
        )
    rows.append(
        "</table><p>The desired force f_d is the model's ceiling: a channel cannot "
        "earn a cell its f_d misses except by chance.</p>"
    )
    return "\n".join(rows)


def _cells(report: Mapping[str, Any]) -> str:
    """Per technique: feature, unit, expert, paper robot, each source on the whole
    technique phase (pass/fail coloured), tolerance, and the windows."""
    out = ["<h2>Table II analog: the whole technique phase</h2>"]
    for name, tech in report.get("techniques", {}).items():
        whole = tech.get("scores", {}).get("whole", {})
        paper = {c["feature"]: c for c in tech.get("paper_robot", {}).get("cells", [])}
        by_source = {
            s: {c["feature"]: c for c in whole.get(s, {}).get("cells", [])} for s in SOURCES
        }
        head = (
            "<tr><th>feature</th><th>unit</th><th>expert (Table I)</th>"
            "<th>paper robot (Table II)</th>"
            + "".join(f"<th>{_e(_SOURCE_TITLES.get(s, s))}</th>" for s in SOURCES)
            + "<th>tolerance</th></tr>"
        )
        rows = []
        for ref in tech.get("expert", {}).get("cells", []):
            feature = ref["feature"]
            row = [
                f'<td class="name">{_e(feature)}</td><td>{_e(ref.get("unit", ""))}</td>',
                f"<td>{_num(ref.get('reference'))}</td>",
                _cell(paper.get(feature)),
            ]
            row += [_cell(by_source[s].get(feature)) for s in SOURCES]
            row.append(f"<td>±{_num(ref.get('tolerance'))}</td>")
            rows.append("<tr>" + "".join(row) + "</tr>")
        score = {s: whole.get(s, {}).get("score", "–") for s in SOURCES}
        windows = tech.get("windows", {})
        out += [
            f"<h3>{_e(name)} (headline channel: {_e(tech.get('channel', ''))})</h3>",
            "<table>" + head + "".join(rows) + "</table>",
            "<p>Cells within tolerance: "
            + ", ".join(f"{_e(_SOURCE_TITLES.get(s, s))} {_e(v)}/7" for s, v in score.items())
            + "</p>",
            _windows(windows),
            _reasons(tech.get("reasons", {})),
        ]
    return "\n".join(out)


def _cell(cell: Mapping[str, Any] | None) -> str:
    if not cell:
        return "<td>–</td>"
    mark = "ok" if cell.get("passed") else "fail"
    return f'<td class="{mark}">{_num(cell.get("measured"))} {mark}</td>'


def _windows(windows: Mapping[str, Any]) -> str:
    items = [
        f"<li><b>{_e(k)}</b>: {_e(w.get('description', ''))}; t = {_num(w.get('start'))}"
        f"–{_num(w.get('end'))} s, {_e(w.get('samples'))} samples in "
        f"{_e(w.get('segments'))} segments</li>"
        for k, w in windows.items()
    ]
    return "<ul>" + "".join(items) + "</ul>" if items else ""


def _reasons(reasons: Mapping[str, str]) -> str:
    if not reasons:
        return ""
    return (
        "<p>Failed cells of the headline channel:</p><ul>"
        + "".join(f"<li>{_e(k)}: {_e(v)}</li>" for k, v in reasons.items())
        + "</ul>"
    )


def _figures(report: Mapping[str, Any], folder: Path, files: Mapping[str, str]) -> str:
    """The PNG figures the report lists, embedded (the page stands alone)."""
    out = ["<h2>Figures</h2>"]
    captions = {
        "fig7": "Force (plate) and spectrum per technique, the layout of the paper's Fig. 7: "
        "the desired force, the expert's Table I band and the evaluation window shaded.",
    }
    for role, name in files.items():
        if not str(name).endswith(".png"):
            continue
        path = folder / name
        if not path.is_file():
            out.append(f"<p>Figure {_e(name)} is missing from the folder.</p>")
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        caption = captions.get(role) or _caption(role)
        out.append(
            f'<figure><img alt="{_e(name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(name)}: {caption}</figcaption></figure>"
        )
    if len(out) == 1:
        out.append("<p>No figures in this run (--no-plots).</p>")
    return "\n".join(out)


def _caption(role: str) -> str:
    name, _, kind = role.rpartition("_")
    texts = {
        "figure": "force (plate) with f_d, the expert's band and the window; its spectrum",
        "joints": "each joint's position, velocity, acceleration and jerk over the planned "
        "cycle as a fraction of its limit, and the tool speed near the body against its limit",
        "hands": "the plate (every hand) above each hand's wrist force: who strikes when",
    }
    return f"{_e(name)}: {texts.get(kind, _e(kind))}"


def _replays(files: Mapping[str, str]) -> str:
    links = [
        f'<li><a href="{_e(name)}">{_e(role.removesuffix("_replay"))}</a></li>'
        for role, name in files.items()
        if role.endswith("_replay")
    ]
    if not links:
        return ""
    return (
        "<h2>3D replays</h2><p>The arms, the hand and the mannequin through each "
        "simulated run, the contact force as an arrow (Meshcat; each opens offline):</p>"
        "<ul>" + "".join(links) + "</ul>"
    )


def _tracking(report: Mapping[str, Any]) -> str:
    rows = []
    for name, tech in report.get("techniques", {}).items():
        for channel, err in tech.get("tracking", {}).items():
            rows.append(
                f'<tr><td class="name">{_e(name)}</td><td class="name">{_e(channel)}</td>'
                f"<td>{_num(err.get('rms'))}</td><td>{_num(err.get('max'))}</td></tr>"
            )
    if not rows:
        return ""
    return (
        "<h2>Tracking: the measured force against f_d</h2><table><tr><th>technique</th>"
        "<th>channel</th><th>RMS [N]</th><th>max [N]</th></tr>" + "".join(rows) + "</table>"
    )


def _safety(report: Mapping[str, Any]) -> str:
    total = report.get("safety_events_total", 0)
    watchdog = report.get("watchdog", True)
    out = [
        "<h2>Safety</h2>",
        f"<p>Watchdog {'on (ISO/TS 15066 limits)' if watchdog else 'OFF'}; "
        f"safety events: <b>{_e(total)}</b>.</p>",
    ]
    margins = []
    for name, tech in report.get("techniques", {}).items():
        m = tech.get("safety_margin")
        if isinstance(m, Mapping):
            margins.append(
                f'<tr><td class="name">{_e(name)}</td><td>{_num(m.get("peak_true_force"), 1)}'
                f'</td><td>{_num(m.get("peak_time"), 2)}</td><td>{_num(m.get("limit"), 0)}</td>'
                f'<td class="name">{_e(m.get("region"))}</td><td>{_num(m.get("margin"), 1)}</td>'
                "</tr>"
            )
    if margins:
        out.append(
            "<p>Margins on the true tissue force (the simulation's exact contact force; the "
            "wrist channel saturates at the sensor's range):</p><table><tr><th>technique</th>"
            "<th>peak [N]</th><th>at [s]</th><th>limit [N]</th><th>region</th>"
            "<th>margin [N]</th></tr>" + "".join(margins) + "</table>"
        )
    rows = []
    for name, tech in report.get("techniques", {}).items():
        for event in tech.get("safety_events", []):
            rows.append(
                f'<tr><td class="name">{_e(name)}</td><td>{_num(event.get("t"), 3)}</td>'
                f'<td class="name">{_e(event.get("cause"))}</td>'
                f'<td class="name">{_e(json.dumps(event.get("values")))}</td></tr>'
            )
    if rows:
        out.append(
            "<table><tr><th>technique</th><th>t [s]</th><th>cause</th><th>values</th>"
            "</tr>" + "".join(rows) + "</table>"
        )
    return "\n".join(out)


def _plans(report: Mapping[str, Any]) -> str:
    rows = []
    for name, p in report.get("plans", {}).items():
        meta = p.get("meta", {})
        rows.append(
            f'<tr><td class="name">{_e(name)}</td><td>{_num(p.get("frequency"), 3)}</td>'
            f"<td>{_num(p.get('period'), 3)}</td><td>{_num(p.get('amplitude'), 4)}</td>"
            f'<td class="name">{_e(p.get("status"))}</td><td>{_num(p.get("solve_time"), 2)}</td>'
            f"<td>{_num(p.get('total_time'), 1)}</td>"
            f'<td class="name">{"yes" if meta.get("accepted_nearest") else "no"}</td></tr>'
        )
    if not rows:
        return ""
    return (
        "<h2>Plans</h2><table><tr><th>technique</th><th>frequency [Hz]</th><th>period [s]"
        "</th><th>amplitude [m]</th><th>status</th><th>solve [s]</th><th>planning [s]</th>"
        "<th>nearest feasible</th></tr>" + "".join(rows) + "</table>"
    )


def _provenance(report: Mapping[str, Any], files: Mapping[str, str]) -> str:
    prov = report.get("provenance", {})
    links = "".join(f'<li><a href="{_e(n)}">{_e(n)}</a> ({_e(r)})</li>' for r, n in files.items())
    return (
        f"<h2>Provenance</h2><p>Wall time {_num(report.get('wall_time'), 1)} s.</p>"
        f"<pre>{_e(json.dumps(prov, indent=1))}</pre><h3>Files</h3><ul>{links}</ul>"
    )


__all__ = ["REPORT_FORMAT", "page", "read_report", "write_page"]
