"""``reproduce`` owns its output folder (a manifest of the files it wrote: a rerun replaces
them and removes the stale ones, a foreign non-empty folder is refused untouched) and
stamps report.json with its provenance.

The folder rule is tested on :func:`prepare_folder` directly (a full ``reproduce --quick``
takes about 90 s on 2 cores); one short end-to-end run (vibrate, ``--quick --no-plots``,
about 13 s) checks the CLI, the report's file list and the provenance block."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from datetime import datetime, timedelta
from pathlib import Path

import pytest

from massage_opt.cli import main
from massage_opt.errors import FileFormatError, InvalidInput, MassageOptError
from massage_opt.provenance import DEPENDENCIES, git_state, provenance
from massage_opt.reproduce import (
    MANIFEST,
    STAGING,
    OutputFolderNotOwned,
    prepare_folder,
)


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every entry under ``folder`` with its content (None for a folder)."""
    return {
        str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes())
        for p in sorted(folder.rglob("*"))
    }


def _run_in(folder: Path, files: dict[str, str]) -> tuple[str, ...]:
    """One committed run that wrote ``files`` (name -> text) into ``folder``."""
    claim = prepare_folder(folder)
    stage = claim.stage()
    for name, text in files.items():
        (stage / name).write_text(text)
    return claim.commit(list(files))


def _manifest(folder: Path) -> list[str]:
    return json.loads((folder / MANIFEST).read_text())["files"]


# ------------------------------------------------------------------------- folder rule


def test_foreign_folder_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "notes.txt").write_text("my notes")
    (out / "sub" / "data.csv").write_text("1,2\n")
    before = _snapshot(out)
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("massage-opt reproduce: error: ")
    assert "not written by reproduce" in err and "'notes.txt'" in err
    assert "new or empty folder" in err
    assert _snapshot(out) == before


def test_output_of_an_older_reproduce_is_named(tmp_path):
    (tmp_path / "report.json").write_text(json.dumps({"format": "massage_opt.reproduce"}))
    (tmp_path / "fig7.png").write_bytes(b"png")
    with pytest.raises(OutputFolderNotOwned) as info:
        prepare_folder(tmp_path)
    assert info.value.legacy and info.value.entries == ["fig7.png", "report.json"]
    assert "older massage_opt reproduce" in str(info.value)
    assert isinstance(info.value, MassageOptError)


def test_a_hidden_file_makes_a_folder_foreign(tmp_path):
    (tmp_path / ".keep").write_text("")
    with pytest.raises(OutputFolderNotOwned):
        prepare_folder(tmp_path)


def test_a_file_is_not_a_folder(tmp_path):
    path = tmp_path / "report.json"
    path.write_text("{}")
    with pytest.raises(InvalidInput):
        prepare_folder(path)
    assert path.read_text() == "{}"


def test_new_and_empty_folders_are_claimed(tmp_path):
    new = tmp_path / "a" / "b"
    claim = prepare_folder(new)
    assert claim.created and claim.fresh and claim.previous == ()
    assert [p.name for p in new.iterdir()] == [MANIFEST]
    assert _manifest(new) == []
    claim.stage()
    claim.abandon()  # a failed first run leaves no folder behind
    assert not new.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    claim = prepare_folder(empty)
    assert claim.fresh and not claim.created
    claim.abandon()
    assert empty.is_dir() and not any(empty.iterdir())


def test_rerun_replaces_its_files_and_removes_stale_ones(tmp_path):
    out = tmp_path / "out"
    assert _run_in(out, {"fig7.png": "old", "a_run.csv": "old", "report.json": "1"}) == ()
    (out / "notes.txt").write_text("a user's file")
    claim = prepare_folder(out)
    assert claim.previous == ("a_run.csv", "fig7.png", "report.json")
    assert claim.others == ("notes.txt",)
    claim.stage()
    (claim.staging / "a_run.csv").write_text("new")
    (claim.staging / "report.json").write_text("2")
    assert claim.commit(["a_run.csv", "report.json"]) == ("fig7.png",)
    assert sorted(p.name for p in out.iterdir()) == [
        MANIFEST,
        "a_run.csv",
        "notes.txt",
        "report.json",
    ]
    assert (out / "a_run.csv").read_text() == "new" and (out / "report.json").read_text() == "2"
    assert (out / "notes.txt").read_text() == "a user's file"  # never reproduce's to remove
    assert _manifest(out) == ["a_run.csv", "report.json"]


def test_failed_rerun_keeps_the_previous_run(tmp_path):
    _run_in(tmp_path, {"a_run.csv": "old", "report.json": "1"})
    before = _snapshot(tmp_path)
    claim = prepare_folder(tmp_path)
    (claim.stage() / "a_run.csv").write_text("half")
    claim.abandon()
    assert _snapshot(tmp_path) == before


def test_leftovers_of_a_killed_run_are_removed(tmp_path):
    _run_in(tmp_path, {"report.json": "1"})
    (tmp_path / STAGING).mkdir()
    (tmp_path / STAGING / "a_run.csv").write_text("half-written")
    (tmp_path / f".{MANIFEST}.abc123.tmp").write_text("{")
    claim = prepare_folder(tmp_path)
    assert claim.others == () and not claim.staging.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST, "report.json"]
    # a first run killed while it claimed its folder: only the manifest's temporary file
    first = tmp_path / "first"
    first.mkdir()
    (first / f".{MANIFEST}.xyz.tmp").write_text("")
    assert prepare_folder(first).fresh
    assert [p.name for p in first.iterdir()] == [MANIFEST]


@pytest.mark.parametrize("name", ["../victim.txt", "/etc/passwd", "sub/x", "..", MANIFEST, 3])
def test_a_manifest_naming_other_paths_is_refused(tmp_path, name):
    out = tmp_path / "out"
    _run_in(out, {"report.json": "1"})
    (tmp_path / "victim.txt").write_text("keep")
    doc = json.loads((out / MANIFEST).read_text())
    doc["files"] = ["report.json", name]
    (out / MANIFEST).write_text(json.dumps(doc))
    with pytest.raises(FileFormatError):
        prepare_folder(out)
    assert (tmp_path / "victim.txt").read_text() == "keep"


# -------------------------------------------------------------------------- provenance


def test_provenance_keys_and_types():
    prov = provenance(["massage-opt", "reproduce"])
    assert prov["package"] == "massage_opt" and isinstance(prov["version"], str)
    assert set(prov["dependencies"]) == set(DEPENDENCIES)
    assert all(v is None or isinstance(v, str) for v in prov["dependencies"].values())
    assert isinstance(prov["dependencies"]["numpy"], str)  # installed, so found
    date = datetime.fromisoformat(prov["date"])
    assert date.utcoffset() == timedelta(0)
    plat = prov["platform"]
    assert all(isinstance(plat[k], str) and plat[k] for k in ("platform", "python", "machine"))
    assert prov["argv"] == ["massage-opt", "reproduce"]
    git = prov["git"]
    assert set(git) == {"commit", "dirty"}
    assert git["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", git["commit"])
    assert (git["commit"] is None) == (git["dirty"] is None)
    json.dumps(prov)  # JSON as it is


def test_git_state_outside_a_checkout_is_null(tmp_path, monkeypatch):
    (tmp_path / "__init__.py").write_text("")
    assert git_state(tmp_path) == {"commit": None, "dirty": None}
    monkeypatch.setenv("PATH", str(tmp_path))  # no git at all: still no failure
    assert git_state() == {"commit": None, "dirty": None}


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_git_state_of_a_checkout(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")

    def git(*args):
        subprocess.run(
            ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
            cwd=tmp_path, check=True, capture_output=True,
        )  # fmt: skip

    git("init", "-q")
    assert git_state(pkg) == {"commit": None, "dirty": None}  # no commit yet
    git("add", ".")
    git("commit", "-q", "-m", "one")
    state = git_state(pkg)
    assert re.fullmatch(r"[0-9a-f]{40}", state["commit"]) and state["dirty"] is False
    (pkg / "__init__.py").write_text("x = 1\n")
    assert git_state(pkg) == {"commit": state["commit"], "dirty": True}


# -------------------------------------------------------------------------- end to end


@pytest.mark.slow
def test_quick_rerun_without_plots(tmp_path, capsys):
    out = tmp_path / "out"
    # a previous run wrote figures and a beat log; this one is vibrate only, no figures
    _run_in(out, {"fig7.png": "png", "beat_run.csv": "csv", "report.json": "{}"})
    (out / "notes.txt").write_text("a user's file")
    argv = ["reproduce", "--quick", "--technique", "vibrate", "--no-plots", "--tissue",
            "surface", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    files = report["files"]
    assert not any(name.endswith(".png") for name in files.values())
    assert "fig7.png" not in stdout
    # exactly the files of this run, the user's file left alone, nothing half-written
    on_disk = {p.name for p in out.iterdir()}
    assert on_disk == set(files.values()) | {"notes.txt"}
    # the page stays (its tables), without figures or replays
    assert set(files.values()) == {"vibrate_run.csv", "table.txt", "report.json", "index.html",
                                   MANIFEST}  # fmt: skip
    assert "No figures in this run" in (out / "index.html").read_text()
    assert sorted(_manifest(out)) == sorted(set(files.values()) - {MANIFEST})
    assert (out / "notes.txt").read_text() == "a user's file"
    prov = report["provenance"]
    assert isinstance(prov["version"], str) and isinstance(prov["date"], str)
    assert set(prov["dependencies"]) == set(DEPENDENCIES)
    assert isinstance(prov["platform"]["platform"], str) and isinstance(prov["argv"], list)
    assert prov["git"]["commit"] is None or isinstance(prov["git"]["commit"], str)
    assert isinstance(report["wall_time"], float) and report["wall_time"] > 0
