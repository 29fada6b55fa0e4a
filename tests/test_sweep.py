"""Robustness sweeps (massage_opt.sweep): the spec, the results table, and a small sweep run
on local processes and on a local Ray instance with identical records, resumed after an
interruption without repeating a finished case.

Without Ray the Ray test skips, unless ``MASSAGE_OPT_REQUIRE_RAY=1`` (``.ci/run`` sets it;
the test extra installs Ray): then it fails.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest

from massage_opt.cli import main
from massage_opt.errors import FileFormatError, OutputError, ProblemError, UnknownName
from massage_opt.pipeline import session_of
from massage_opt.sweep import COLUMNS, load_sweep, parse_sweep, rerun_case, run_sweep
from massage_opt.sweep.case import TIMING
from massage_opt.sweep.engines import make_engine
from massage_opt.sweep.table import ResultsTable

#: A sweep small enough for the suite: one press on the analytic skin, two cases sharing
#: the suite's 30-knot plan (tissue x2, with and without a sensor dropout), each simulated
#: to 2 s into the technique.
SMALL = {
    "sweep": {"name": "small", "techniques": ["press"], "tissue": "surface", "min_time": 1.0,
              "min_cycles": 1, "knots": 30, "duration": 2.0},
    "grid": {"tissue_scale": [2.0], "fault": ["none", "sensor_dropout:at=0.5,duration=0.2"]},
}  # fmt: skip


def _planned_like(first, out):
    """``out`` as the sweep of ``first`` left it once it had planned (its plan is reused,
    not made again)."""
    out.mkdir()
    shutil.copy(first.folder / "sweep.json", out)
    shutil.copytree(first.folder / "plans", out / "plans")
    return out


def _same(rows_a, rows_b):
    """Records equal in every column but the machine's timing."""
    assert [r["id"] for r in rows_a] == [r["id"] for r in rows_b]
    for a, b in zip(rows_a, rows_b, strict=True):
        diff = {c: (a[c], b[c]) for c in COLUMNS if c not in TIMING and a[c] != b[c]}
        assert not diff, (a["id"], diff)


# -- the spec ---------------------------------------------------------------------------


def test_a_grid_is_every_combination_with_ids_that_do_not_depend_on_spelling():
    grid = {"tissue_scale": [1.0, 2.0], "fault": SMALL["grid"]["fault"]}
    spec = parse_sweep({**SMALL, "grid": grid})
    assert len(spec.cases) == 4 and len({c.id for c in spec.cases}) == 4
    assert len({c.plan_key for c in spec.cases}) == 1  # they share one plan
    # a default written out, or another key order, is the same case
    again = parse_sweep({**SMALL, "grid": {"fault": ["none", grid["fault"][1]],
                                           "tissue_scale": [2.0, 1.0], "seed": 0}})  # fmt: skip
    assert {c.id for c in again.cases} == {c.id for c in spec.cases}
    assert spec.fingerprint == again.fingerprint
    other = parse_sweep({**SMALL, "grid": grid, "sweep": {**SMALL["sweep"], "min_time": 2.0}})
    assert other.fingerprint != spec.fingerprint  # other settings: another sweep


def test_random_samples_are_reproducible_and_in_range():
    table = {"n": 5, "seed": 3, "tissue_scale": [0.3, 3.0], "target": ["shenshu", "dachangshu"]}
    a = parse_sweep({"sweep": {"techniques": ["press", "push"]}, "random": table})
    b = parse_sweep({"sweep": {"techniques": ["press", "push"]}, "random": table})
    c = parse_sweep({"sweep": {"techniques": ["press", "push"]}, "random": {**table, "seed": 4}})
    assert [x.id for x in a.cases] == [x.id for x in b.cases]
    assert [x.id for x in a.cases] != [x.id for x in c.cases]
    randoms = [x for x in a.cases if x.params]
    assert randoms and all(0.3 <= x.get("tissue_scale", 1.0) <= 3.0 for x in randoms)
    assert {x.get("target") for x in randoms} <= {"shenshu", "dachangshu"}


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"sweep": {"techniques": ["press"], "tissues": "surface"}}, "sweep.tissues"),
        ({"sweep": {"techniques": ["massage"]}}, "sweep.techniques"),
        ({"sweep": {"techniques": []}}, "sweep.techniques"),
        ({"sweep": {"techniques": ["press"], "tissue": "jelly"}}, "sweep.tissue"),
        ({"sweep": {"techniques": ["press"]}, "grid": {"stiffness": [2.0]}}, "grid.stiffness"),
        ({"sweep": {"techniques": ["press"]}, "grid": {"tissue_scale": [-1.0]}},
         "grid.tissue_scale"),
        ({"sweep": {"techniques": ["press"]}, "grid": {"fault": ["stiffness_stepp:at=1"]}},
         "grid.fault"),
        ({"sweep": {"techniques": ["press"]}, "grid": {"fault": ["body_shift:at=1,offset=1"]}},
         "grid.fault"),
        ({"sweep": {"techniques": ["press"]}, "random": {"n": 2, "tissue_scale": [2.0, 1.0]}},
         "random.tissue_scale"),
        ({"sweep": {"techniques": ["press"]}, "gird": {}}, "gird"),
    ],
)  # fmt: skip
def test_a_bad_spec_names_its_key(data, key):
    with pytest.raises(ProblemError) as err:
        parse_sweep(data)
    assert err.value.key == key and "\n" not in str(err.value)


def test_the_shipped_robustness_sweep():
    spec = load_sweep("robustness")
    assert spec.techniques == ("beat", "press", "push", "vibrate")
    assert len(spec.cases) == 4 * 3 * 8 and len({c.plan_key for c in spec.cases}) == 4
    kinds = {c.get("fault", "none").split(":")[0] for c in spec.cases}
    assert len(kinds - {"none"}) == 7
    with pytest.raises(UnknownName, match="press-"):
        spec.case("press-00000000")


def test_a_missing_sweep_file_names_the_shipped_ones(tmp_path):
    with pytest.raises(FileFormatError, match="robustness"):
        load_sweep(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[sweep\n")
    with pytest.raises(FileFormatError, match="malformed TOML"):
        load_sweep(tmp_path / "bad.toml")


# -- the results table ------------------------------------------------------------------


def test_the_table_reads_back_what_it_wrote_and_drops_a_line_cut_short(tmp_path):
    path = tmp_path / "results.csv"
    table = ResultsTable(path)
    record = dict.fromkeys(COLUMNS)
    record.update(id="press-1", technique="press", tissue_scale=0.1 + 0.2, status="ok",
                  failure="", cells=5, completed=True, margin=-3.5, first_event="")  # fmt: skip
    table.append(record)
    table.append({**record, "id": "press-2", "completed": False})
    with open(path, "a", encoding="utf-8") as f:
        f.write("press-3,press,0.5")  # an interrupted write: no line end
    again = ResultsTable(path)
    assert again.dropped == 1 and list(again.rows) == ["press-1", "press-2"]
    assert again.rows["press-1"] == record  # exact floats, ints, booleans, empty text
    assert again.rows["press-2"]["completed"] is False
    assert ResultsTable(path).dropped == 0  # the torn line is gone from the file
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(FileFormatError, match="not a sweep results table"):
        ResultsTable(tmp_path / "other.csv")


def test_an_unknown_engine_or_bad_jobs_is_refused():
    with pytest.raises(UnknownName, match="local"):
        make_engine("dask")
    with pytest.raises(ValueError, match="jobs"):
        make_engine("local", jobs=0)


# -- a small sweep, run -----------------------------------------------------------------


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, robot, scene, prepared):
    out = tmp_path_factory.mktemp("sweep") / "local"
    lines: list[str] = []
    spec = parse_sweep(SMALL)
    # the suite's 30-knot press: what the sweep would plan (prepare() at 30 knots, one
    # cycle), made once for the whole suite
    session = session_of(prepared["press"].cycle, robot, scene, cycles=1)
    given = {spec.cases[0].plan_key: session}
    return run_sweep(spec, out, jobs=2, say=lines.append, sessions=given), lines


def test_an_event_before_the_fault_is_a_false_trip():
    """A stop after an injected fault is the outcome wanted; one before its onset (or
    without a fault) is the controller's own failure, whatever the fault column says."""
    from massage_opt.sweep.case import _failure

    base = {"status": "ok", "margin": 150.0, "safety_events": 1, "first_event": "contact_lost",
            "fault": "sensor_noise:at=1,factor=10"}  # fmt: skip
    assert _failure({**base, "fault_t": 3.9, "first_event_t": 4.0}) == ""
    early = _failure({**base, "fault_t": 3.9, "first_event_t": 3.58})
    assert early.startswith("false trip: contact_lost at 3.58 s, before the fault")
    assert _failure({**base, "fault": "", "fault_t": None, "first_event_t": 3.58}) != ""
    assert _failure({**base, "margin": -1.0, "fault_t": 3.9, "first_event_t": 4.0}).startswith(
        "force over the limit")


@pytest.mark.xdist_group("sweep")
def test_a_small_sweep_on_local_processes(local_run):
    result, lines = local_run
    assert result.engine == "local" and result.jobs == 2
    assert len(result.ran) == 2 and not result.resumed
    assert result.plans == {result.rows[0]["plan"]: "given"}
    for row in result.rows:
        assert row["status"] == "ok", row["error"]
        assert row["margin"] > 100.0 and row["limit"] == 210.0  # lumbar, palm
        assert row["failure"] == "", row
    dropout = [r for r in result.rows if r["fault"]]
    assert dropout and all(r["first_event"] == "sensor_timeout" for r in dropout)
    # the onset counts from the technique's start; the stop comes after it
    assert all(r["fault_t"] > 1.0 and r["periods_to_stop"] > 0 for r in dropout)
    clean = [r for r in result.rows if not r["fault"]]
    assert all(r["safety_events"] == 0 and r["tracking_rms"] < 2.0 for r in clean)
    assert sum("] press-" in line for line in lines) == 2  # a progress line per case
    folder = result.folder
    for name in ("sweep.json", "results.csv", "summary.json", "summary.txt", "index.html",
                 "tracking_vs_stiffness.png", "peak_force_vs_stiffness.png"):  # fmt: skip
        assert (folder / name).is_file(), name
    group = result.summary.groups[0]
    assert (group.technique, group.region, group.cases, group.errors) == ("press", "lumbar", 2, 0)
    assert group.no_events == 0.5 and group.failed == ()
    assert group.worst_margin[0] == min(r["margin"] for r in result.rows)
    assert json.loads((folder / "summary.json").read_text())["complete"] is True
    # the table on disk is what the run returned
    _same(ResultsTable(folder / "results.csv").ordered(r["id"] for r in result.rows),
          result.rows)  # fmt: skip


@pytest.mark.xdist_group("sweep")
def test_the_same_sweep_on_ray_gives_the_same_records(local_run, tmp_path):
    if os.environ.get("MASSAGE_OPT_REQUIRE_RAY") != "1":
        pytest.importorskip("ray", reason="needs Ray (pip install 'massage_opt[ray]')")
    out = _planned_like(local_run[0], tmp_path / "ray")
    result = run_sweep(parse_sweep(SMALL), out, engine="ray", jobs=2)
    assert result.engine == "ray" and len(result.ran) == 2
    assert set(result.plans.values()) == {"loaded"}
    _same(result.rows, local_run[0].rows)
    import ray

    assert not ray.is_initialized()  # the instance it started is shut down


@pytest.mark.xdist_group("sweep")
def test_an_interrupted_sweep_resumes_without_repeating_a_finished_case(local_run, tmp_path):
    first = local_run[0]
    out = _planned_like(first, tmp_path / "resumed")

    def stop_after_one(line):
        if line.startswith("[1/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(parse_sweep(SMALL), out, jobs=2, say=stop_after_one)
    done = ResultsTable(out / "results.csv").rows
    assert len(done) == 1 and not (out / "summary.json").exists()
    again = run_sweep(parse_sweep(SMALL), out, jobs=1)
    assert again.resumed == tuple(done) and set(again.ran).isdisjoint(done)
    assert len(again.ran) == 1 and set(again.plans.values()) == {"loaded"}
    _same(again.rows, first.rows)


@pytest.mark.xdist_group("sweep")
def test_a_case_reruns_alone_and_another_sweeps_folder_is_refused(local_run, tmp_path):
    first = local_run[0]
    row = next(r for r in first.rows if r["fault"])
    record = rerun_case(parse_sweep(SMALL), row["id"], first.folder, tmp_path / "case.csv")
    _same([record], [row])
    assert (tmp_path / "case.csv").is_file()
    other = {**SMALL, "sweep": {**SMALL["sweep"], "min_time": 2.0}}
    with pytest.raises(OutputError, match="another sweep"):
        run_sweep(parse_sweep(other), first.folder)
    (tmp_path / "stuff").mkdir()
    (tmp_path / "stuff" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty"):
        run_sweep(parse_sweep(SMALL), tmp_path / "stuff")
    assert os.listdir(tmp_path / "stuff") == ["notes.txt"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sweep", "robustness"], "--out"),
        (["sweep", "robustness", "--case", "press-00000000"], "unknown case"),
        (["sweep", "nope-sweep", "--out", "x"], "shipped sweeps: robustness"),
        (["sweep", "robustness", "--out", "x", "--log", "y.csv"], "only with --case"),
    ],
)
def test_cli_errors_are_one_line(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("massage-opt sweep: error")
    assert not (tmp_path / "x").exists()
