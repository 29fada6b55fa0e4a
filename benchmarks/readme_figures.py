"""The README's figures from ``massage-opt reproduce``, regenerated from its report.json.

    python benchmarks/readme_figures.py                      # run reproduce, check README.md
    python benchmarks/readme_figures.py --report reproduce_out/report.json --write
    python benchmarks/readme_figures.py --out reproduce_out --write   # keep the run's files

The README's "Reproducing the paper" section quotes a full reproduce run: the cells of
Table I within tolerance per technique (ours and the paper's robot), the force-tracking
errors, the nearest-feasible plans and the safety events. They live between marker lines
of README.md, and this script renders them from a report.json (or from a fresh run):

* ``<!-- figures:reproduce:begin -->`` ... ``<!-- figures:reproduce:end -->``: the figures
  that follow from the code and the libraries' versions. ``--check`` (the default) exits 1
  with a diff when the README and the report disagree; ``--write`` updates them.
* ``<!-- figures:reproduce-timing:begin -->`` ... ``<!-- figures:reproduce-timing:end -->``:
  the wall time and the real-time factors, which depend on the machine and its load. They
  are labelled with the machine they were measured on, updated by ``--write`` and never
  checked.

Exit codes: 0 the README agrees (or was updated), 1 it disagrees (``--check``), 2 the
report or the README cannot be used (a ``--quick`` report, a missing technique, missing
markers). A full run takes several minutes on 2 cores; ``--report`` reuses one.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import sys
import tempfile
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from massage_opt._io import write_text_atomic
from massage_opt.errors import FileFormatError, MassageOptError

README = Path(__file__).resolve().parent.parent / "README.md"
TECHNIQUES = ("beat", "press", "push", "vibrate")
TRACKED = ("press", "push", "vibrate")
#: The evaluation windows and force sources of report.json's scores, as the README names them.
WINDOW_LABELS = {"whole": "whole technique phase", "settled": "settled window"}
SOURCE_LABELS = {"f_d": "desired force f_d", "plate": "plate", "wrist": "wrist FT 300-S"}
TISSUE_LABELS = {"surface": "the analytic skin", "patches": "the patch layer"}
# block name -> whether --check compares it (timing figures vary by machine: never checked)
BLOCKS = {"reproduce": True, "reproduce-timing": False}
GENERATED = (
    "<!-- generated from report.json by benchmarks/readme_figures.py "
    "(edit the script, not this block) -->"
)


def begin_marker(name: str) -> str:
    return f"<!-- figures:{name}:begin -->"


def end_marker(name: str) -> str:
    return f"<!-- figures:{name}:end -->"


# ----------------------------------------------------------------------------- render


def _n(x: float) -> str:
    """A force [N] as the README gives it: 2 decimals below 10 N, 1 above."""
    return f"{x:.1f}" if abs(x) >= 10 else f"{x:.2f}"


def validate(report: Mapping[str, Any], where: str = "report.json") -> None:
    """Refuse a report the README's figures cannot come from (raises FileFormatError)."""
    if not isinstance(report, Mapping) or report.get("format") != "massage_opt.reproduce":
        raise FileFormatError(where, "not a massage-opt reproduce report")
    if report.get("quick"):
        raise FileFormatError(
            where, "a --quick run; the README quotes the full run (massage-opt reproduce)"
        )
    missing = [name for name in TECHNIQUES if name not in report.get("techniques", {})]
    if missing:
        raise FileFormatError(
            where, f"no {', '.join(missing)}: the README quotes a run of all four techniques"
        )


def _plan_note(report: Mapping[str, Any]) -> str:
    """Which techniques were planned at the nearest feasible motion instead of the request."""
    notes = []
    for name in TECHNIQUES:
        meta = report.get("plans", {}).get(name, {}).get("meta", {})
        if not meta.get("accepted_nearest"):
            continue
        used, req = meta.get("used", {}), meta.get("requested", {})
        uf, rf = float(used.get("frequency", math.nan)), float(req.get("frequency", math.nan))
        ua, ra = float(used.get("amplitude", math.nan)), float(req.get("amplitude", math.nan))
        if math.isclose(ua, ra, rel_tol=1e-9, abs_tol=1e-12):
            notes.append(
                f"the {name} is planned at {uf:.3g} Hz instead of the requested {rf:.3g} Hz, "
                f"the fastest the arm's limits allow at the requested {ra * 100:.3g} cm stroke"
            )
        elif math.isclose(uf, rf, rel_tol=1e-9):
            notes.append(
                f"the {name} is planned with a {ua * 100:.3g} cm stroke instead of the "
                f"requested {ra * 100:.3g} cm, the largest the arm's limits allow at the "
                f"requested {rf:.3g} Hz"
            )
        else:
            notes.append(
                f"the {name} is planned at {uf:.3g} Hz and a {ua * 100:.3g} cm stroke instead "
                f"of the requested {rf:.3g} Hz and {ra * 100:.3g} cm, the nearest motion the "
                "arm's limits allow"
            )
    if not notes:
        return "every technique is planned at its requested rate and stroke"
    return "; ".join(notes) + " (the report says so)"


# the spaces that keep a number with its name or unit ("beat 2.25", "194 s") on one line
_GLUE = re.compile(r"(?<=\w) (?=\d)|(?<=\d) (?=(?:s|N|Hz|cm|cores)\b)")


def _para(text: str) -> list[str]:
    """A prose line wrapped like the rest of the README (tables stay one row a line)."""
    glued = _GLUE.sub("\0", text)
    lines = textwrap.wrap(glued, 91, break_long_words=False, break_on_hyphens=False)
    return [line.replace("\0", " ") for line in lines]


def _wrist_bound(techniques: Mapping[str, Any]) -> float:
    """Largest |wrist RMS - plate RMS| [N] over the tracked techniques, rounded up to 0.1 N."""
    diff = 0.0
    for name in TRACKED:
        track = techniques[name].get("tracking", {})
        if "plate" in track and "wrist" in track:
            for key in ("rms", "rms_settled"):
                diff = max(diff, abs(track["wrist"][key] - track["plate"][key]))
    return max(0.1, math.ceil(diff * 10 - 1e-9) / 10)


def render_figures(report: Mapping[str, Any]) -> str:
    """The checked block: cells per technique, force tracking, plans, safety events."""
    techs = report["techniques"]
    total = report["total"]
    lines = [
        GENERATED,
        *_para(f"A full run of `massage-opt reproduce`; {_plan_note(report)}:"),
        "",
        f"| cells within tolerance of Table I | {' | '.join(TECHNIQUES)} | total |",
        "|---|" + "---|" * (len(TECHNIQUES) + 1),
    ]
    for window, label in WINDOW_LABELS.items():
        for source in SOURCE_LABELS:
            cells = [techs[n]["scores"][window].get(source, {}).get("score", 0)
                     for n in TECHNIQUES]  # fmt: skip
            lines.append(f"| {SOURCE_LABELS[source]}, {label} | "
                         + " | ".join(map(str, cells)) + f" | {sum(cells)} / {total} |")
    paper = [techs[n]["paper_robot"]["score"] for n in TECHNIQUES]
    lines += [
        "| the paper's robot (its Table II) | " + " | ".join(map(str, paper))
        + f" | {report['paper_score']} / {total} |",
        "",
        *_para(
            f"Headline fidelity (the lower of plate and wrist on the whole technique phase): "
            f"**{report['score']} / {total}**, against the paper's robot's "
            f"{report['paper_score']} / {total} under the same rule."
        ),
        "",
        *_para(
            "Force tracking (plate under the tissue vs f_d; the wrist channel's RMS is within "
            f"{_wrist_bound(techs):.1f} N of these):"
        ),
        "",
        "| technique | RMS / max [N], whole contact | RMS / max [N], after the first second |",
        "|---|---|---|",
    ]
    for name in TRACKED:
        track = techs[name].get("tracking", {})
        label, err = name, track.get("plate")
        if "plate_mean" in track:  # vibrate: the arm holds the mean, the module vibrates
            label, err = f"{name} (vs the vibration-period mean of f_d)", track["plate_mean"]
        if err is None:
            continue
        lines.append(
            f"| {label} | {_n(err['rms'])} / {_n(err['max'])} | "
            f"{_n(err['rms_settled'])} / {_n(err['max_settled'])} |"
        )
    lines.append("")
    for name, station in sorted(report.get("stations", {}).items()):
        lines += [*_para(_station_note(name, station, techs[name])), ""]
    if report.get("watchdog", True):
        counts = ", ".join(
            f"{n} {len(techs[n]['safety_events'])}"
            for n in TECHNIQUES
            if techs[n].get("safety_events")
        )
        total_events = report.get("safety_events_total", 0)
        lines += _para(
            f"Safety events under the watchdog (ISO/TS 15066 limits): {total_events}"
            + (f" ({counts})." if counts else ".")
        )
    else:
        lines.append("Safety watchdog: off (`--no-watchdog`): no safety check was made.")
    return "\n".join(lines)


def _station_note(name: str, station: Mapping[str, Any], tech: Mapping[str, Any]) -> str:
    """The two-arm run of a technique: rates, contact, least distances."""
    per_arm = sorted(set(round(f, 6) for f in station["per_arm_frequency"].values()))
    # the fundamental at the plate over the whole technique phase
    plate = tech.get("features", {}).get("whole", {}).get("plate", {}).get("frequency", math.nan)
    hands = "; ".join(
        f"{arm} {h['rate']:.3f} Hz, in contact {100 * h['contact_fraction']:.0f} %"
        for arm, h in station["hands"].items()
    )
    kinds = {"arm_arm": "arm-arm", "arm_table": "arm-table", "arm_body": "arm-body"}
    ran = station.get("run_distances") or {}
    dist = ", ".join(
        f"{label} {100 * station['distances'][k]['distance']:.1f} cm"
        + (f" ({100 * ran[k]['distance']:.1f} cm in the run)" if ran.get(k) else "")
        for k, label in kinds.items() if station["distances"].get(k)
    )  # fmt: skip
    return (
        f"The {name} runs on two arms ({station['layout']} layout), each at "
        f"{' / '.join(f'{f:.3f}' for f in per_arm)} Hz, half a cycle apart: "
        f"{station['planned_rate']:.3f} Hz planned at the station, {plate:.3f} Hz measured at "
        f"the plate; each hand ({station['hands'][next(iter(station['hands']))]['window']} "
        f"window): {hands}. Least distances over the planned session, every 8 ms sample (minimum "
        f"{100 * station['min_distance']:.0f} cm): {dist}."
    )


def render_timing(report: Mapping[str, Any]) -> str:
    """The unchecked block: wall time and real-time factors, labelled with the machine."""
    prov = report.get("provenance") or {}
    plat = prov.get("platform") or {}
    git = prov.get("git") or {}
    where = (
        f"{plat.get('platform', 'an unrecorded machine')}, {plat.get('cpus', '?')} cores, "
        f"Python {plat.get('python', '?')}"
    )
    code = f"massage_opt {prov.get('version', '?')}"
    if git.get("commit"):
        code += f" at {git['commit'][:7]}" + (" with uncommitted changes" if git["dirty"] else "")
    date = str(prov.get("date", "an unrecorded date"))[:10]
    techs = report["techniques"]
    rtf = []
    for name in TECHNIQUES:
        meta = techs[name].get("meta", {})
        text = f"{name} {float(meta.get('real_time_factor', math.nan)):.2f}"
        if name == "push" and meta.get("tissue") == "patches" and meta.get("tissue_patches"):
            text += f" ({meta['tissue_patches']} tissue patches under the stroke)"
        rtf.append(text)
    wall = report.get("wall_time")
    plans = report.get("plans") or {}
    cached = [(plans.get(name) or {}).get("from_cache") for name in TECHNIQUES]
    how = (" with every plan from the plan cache" if all(c is True for c in cached) else
           " with every plan solved" if all(c is False for c in cached) else "")  # fmt: skip
    took = f"the whole run took {wall:.0f} s{how}; " if isinstance(wall, (int, float)) else ""
    kind = techs[TECHNIQUES[0]].get("meta", {}).get("tissue")
    if kind in TISSUE_LABELS:
        took += f"on {TISSUE_LABELS[kind]}, "
    return "\n".join(
        [
            "<!-- written by benchmarks/readme_figures.py --write; not checked: wall time "
            "depends on the machine and its load -->",
            *_para(
                f"Measured on {where} ({code}, {date}): {took}real-time factor with the "
                "controller in the loop (simulated s per wall s): " + ", ".join(rtf) + " "
                "(`benchmarks/bench_sim.py` measures the factor per technique)."
            ),
        ]
    )


def render(report: Mapping[str, Any], where: str = "report.json") -> dict[str, str]:
    """Every block's content (marker lines excluded), by block name."""
    validate(report, where)
    return {"reproduce": render_figures(report), "reproduce-timing": render_timing(report)}


# ----------------------------------------------------------------------- README blocks


def _span(text: str, name: str, where: str) -> tuple[int, int]:
    """Start and end offsets of block ``name``'s content (between its marker lines)."""
    begin, end = begin_marker(name), end_marker(name)
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.strip() == begin]
    ends = [i for i, line in enumerate(lines) if line.strip() == end]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise FileFormatError(
            where, f"expected one {begin} line followed by one {end} line around the figures"
        )
    offset = [0]
    for line in lines:
        offset.append(offset[-1] + len(line))
    return offset[starts[0] + 1], offset[ends[0]]


def block(text: str, name: str, where: str = "README.md") -> str:
    """The content of block ``name`` of ``text`` (without its final newline)."""
    a, b = _span(text, name, where)
    return text[a:b].rstrip("\r\n")


def replace_blocks(text: str, blocks: Mapping[str, str], where: str = "README.md") -> str:
    """``text`` with each block's content replaced (the rest of the text untouched)."""
    newline = "\r\n" if "\r\n" in text else "\n"
    for name, content in blocks.items():
        a, b = _span(text, name, where)
        body = content.replace("\n", newline) + newline
        text = text[:a] + body + text[b:]
    return text


def stale(text: str, blocks: Mapping[str, str], where: str = "README.md") -> str:
    """A unified diff of the checked blocks that disagree ('' when all agree)."""
    out: list[str] = []
    for name, content in blocks.items():
        if not BLOCKS.get(name, True):
            continue
        have = block(text, name, where).replace("\r\n", "\n")
        if have != content:
            out.extend(
                difflib.unified_diff(
                    have.splitlines(keepends=True),
                    (content + "\n").splitlines(keepends=True) if content else [],
                    f"{where} ({name} block)",
                    f"rendered from report.json ({name} block)",
                )
            )
    return "".join(line if line.endswith("\n") else line + "\n" for line in out)


# ------------------------------------------------------------------------------- main


def _run_reproduce(out: Path | None) -> dict[str, Any]:
    from massage_opt.reproduce import reproduce

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    if out is not None:
        result = reproduce(out, progress=say)
        return json.loads(result.files["report"].read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory(prefix="readme_figures.") as tmp:
        result = reproduce(Path(tmp) / "reproduce_out", progress=say)
        return json.loads(result.files["report"].read_text(encoding="utf-8"))


def _read(path: Path) -> str:
    with open(path, encoding="utf-8", newline="") as fh:  # keep its line endings
        return fh.read()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--report", type=Path, help="an existing report.json of a full run")
    source.add_argument(
        "--out", type=Path, help="run reproduce into this folder (default: a temporary one)"
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="exit 1 with a diff if stale (default)")
    mode.add_argument("--write", action="store_true", help="update the README's blocks")
    parser.add_argument("--readme", type=Path, default=README, help="default: the project's")
    args = parser.parse_args(argv)
    try:
        text = _read(args.readme)
        for name in BLOCKS:  # a README without its markers fails before a long run
            _span(text, name, str(args.readme))
        if args.report is not None:
            where = str(args.report)
            try:
                report = json.loads(args.report.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise FileFormatError(where, f"cannot be read as JSON ({exc})") from None
        else:
            where = "report.json of the run"
            report = _run_reproduce(args.out)
        blocks = render(report, where)
    except (MassageOptError, OSError) as exc:
        print(f"readme_figures: error: {exc}", file=sys.stderr)
        return 2
    if args.write:
        try:
            # read again: the run takes minutes, and an edit made meanwhile must stay
            text = _read(args.readme)
            new = replace_blocks(text, blocks, str(args.readme))
        except (MassageOptError, OSError) as exc:
            print(f"readme_figures: error: {exc}", file=sys.stderr)
            return 2
        if new != text:
            write_text_atomic(args.readme, new)
            print(f"updated {args.readme}")
        else:
            print(f"{args.readme} is up to date")
        return 0
    diff = stale(text, blocks, str(args.readme))
    if diff:
        sys.stdout.write(diff)
        print(
            f"{args.readme}: the reproduce figures disagree with {where}; "
            "update them with --write",
            file=sys.stderr,
        )
        return 1
    print(f"{args.readme}: the reproduce figures agree with {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
