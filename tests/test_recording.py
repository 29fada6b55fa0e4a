"""Recordings: CSV round trip, malformed files, synthetic data, fitting a recording."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from massage_opt.analysis.compare import compare
from massage_opt.analysis.recording import Recording, load_recording, save_recording
from massage_opt.analysis.reference import EXPERT
from massage_opt.errors import FileFormatError, InvalidInput, UnknownTechnique
from massage_opt.techniques import PROFILE_CLASSES, TECHNIQUES, force_profile
from massage_opt.techniques.recordings import fit_technique, synthesize_recording


def test_round_trip_keeps_data_and_labels(tmp_path):
    rec = synthesize_recording("vibrate", duration=5.0, rate=200.0, seed=1)
    rec.description = "two\nlines, with a comma"
    rec.meta = {"operator": "A. B.", "site": "lab 2"}
    path = save_recording(rec, tmp_path / "sub" / "vib.csv")
    text = path.read_text()
    assert text.startswith(
        '# format: "massage_opt.recording"\n# version: 1\n# synthetic: true\n'
        '# technique: "vibrate"\n# source: "synthetic: '
    )
    assert '\n# description: "two\\nlines, with a comma"\n' in text
    assert '\n# meta: {"operator": "A. B.", "site": "lab 2"}\ntime_s,force_N\n' in text
    back = load_recording(path)
    assert back.synthetic and back.technique == "vibrate"
    assert back.source == rec.source and back.description == rec.description
    assert back.meta == rec.meta
    np.testing.assert_allclose(back.t, rec.t, atol=1e-6)
    np.testing.assert_allclose(back.force, rec.force, atol=1e-6)
    assert back.rate == pytest.approx(200.0, rel=1e-6)
    assert save_recording(back, tmp_path / "again.csv").read_text() == text  # as written
    assert not list(tmp_path.glob("sub/*.tmp"))  # atomic write leaves no temp file


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    source=st.text(min_size=1, max_size=40),
    description=st.text(max_size=40),
    meta=st.dictionaries(st.text(max_size=10), st.text(max_size=20), max_size=3),
)
def test_any_labels_survive_the_file(tmp_path, source, description, meta):
    rec = Recording(t=[0.0, 0.5, 1.0], force=[1.0, 2.0, 1.5], synthetic=True, source=source,
                    description=description, technique="push", meta=meta)  # fmt: skip
    back = load_recording(save_recording(rec, tmp_path / "labels.csv"))
    assert (back.source, back.description, back.technique) == (source, description, "push")
    assert back.meta == meta and back.synthetic


def test_measured_recording_without_technique(tmp_path):
    rec = Recording(t=np.arange(50) / 100.0, force=5 + np.sin(np.arange(50)), source="ZTC-II")
    path = save_recording(rec, tmp_path / "m.csv")
    assert "\n# synthetic: false\n# technique: null\n" in path.read_text()
    back = load_recording(path)
    assert not back.synthetic and back.technique is None and back.source == "ZTC-II"
    assert back.label == "recording" and back.meta == {}


def test_files_of_the_old_format_still_load(tmp_path):
    """``# key: value`` lines (values not JSON), as save_recording wrote them before."""
    path = tmp_path / "old.csv"
    path.write_text(
        "# massage_opt recording\n# synthetic: true\n# technique: press\n"
        "# source: synthetic: Table I fit of press + Gaussian noise 0.1 N at 1000 Hz\n"
        "# description: free text\n# operator: A. B.\n"
        "time_s,force_N\n0.000000,25.390000\n0.001000,25.500000\n0.002000,25.450000\n"
    )
    rec = load_recording(path)
    assert rec.synthetic and rec.technique == "press" and rec.description == "free text"
    assert rec.source.startswith("synthetic: Table I fit") and rec.meta == {"operator": "A. B."}
    np.testing.assert_array_equal(rec.force, [25.39, 25.5, 25.45])


@pytest.mark.parametrize(
    "content, t1, force",
    [
        ("time,force\n0,1\n0.5,2\n", 0.5, [1, 2]),  # the usual hand-made file
        ("T,F\n0,1\n0.5,2\n", 0.5, [1, 2]),  # case ignored
        ('"time [s]","force [N]"\n0,1\n0.5,2\n', 0.5, [1, 2]),  # quoted names with units
        ("time(s);force(N)\n0;1\n0.5;2\n", 0.5, [1, 2]),  # semicolons
        ("time_ms\tfz\n0\t1\n500\t2\n", 0.5, [1, 2]),  # tabs, milliseconds
        ("idx,t,fx,force\n0,0,9,1\n1,0.5,9,2\n", 0.5, [1, 2]),  # other columns ignored
        ("0,1\n0.5,2\n", 0.5, [1, 2]),  # no header row: time [s], force [N]
        ("0\t1\n0.5\t2\n", 0.5, [1, 2]),  # no header row, tabs
        ("# from my sensor\n\n0, 1\n0.5, 2\n\n", 0.5, [1, 2]),  # comments, blank lines
        ("time,force\n0,1\n# pause\n0.5,2\n", 0.5, [1, 2]),  # a comment among the rows
        ("\ufefftime_s,force_N\n0,1\n0.5,2\n", 0.5, [1, 2]),  # byte-order mark
        ("# format: csv\ntime,force\n0,1\n0.5,2\n", 0.5, [1, 2]),  # a comment, not JSON
        ("time,force\r\n0,1\r\n0.5,2\r\n", 0.5, [1, 2]),  # Windows line ends
    ],
)
def test_lenient_reader_of_hand_made_files(tmp_path, content, t1, force):
    path = tmp_path / "mine.csv"
    path.write_bytes(content.encode("utf-8"))
    rec = load_recording(path)
    assert not rec.synthetic and rec.technique is None and rec.source == str(path)
    assert rec.t[0] == 0 and rec.t[1] == pytest.approx(t1)
    np.testing.assert_array_equal(rec.force, force)


def test_a_long_hand_made_file_costs_little_more_than_its_text(tmp_path):
    """The lenient reader (a user's own recording) keeps its data lines as text and reads
    them with NumPy: reading a file allocates under 200 bytes a row, its text included
    (measured 141; a list of cells per row took 450), by Python's own allocation count."""
    import tracemalloc

    n = 100_000
    path = tmp_path / "long.csv"
    path.write_text("time_s,force_N\n" + "".join(
        f"{k / 1000:.6f},{20 + np.sin(k / 100):.4f}\n" for k in range(n)))  # fmt: skip
    tracemalloc.start()
    try:
        rec = load_recording(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak / n < 200, f"{peak / n:.0f} bytes a row"
    assert rec.t.shape == (n,) and rec.t[-1] == pytest.approx((n - 1) / 1000)
    assert rec.force[1] == pytest.approx(20 + np.sin(0.01), abs=1e-4)


def test_hand_written_instrument_export(tmp_path):
    path = tmp_path / "export.csv"
    path.write_text(
        "# exported by a ZTC-II\n# operator: A. B.\nTime_ms;Force;Note\n"
        + "".join(f"{10 * k};{3 + np.sin(k / 5):.3f};x\n" for k in range(300))
    )
    rec = load_recording(path)
    assert not rec.synthetic and rec.technique is None
    assert rec.t[1] == pytest.approx(0.01)
    assert rec.meta["operator"] == "A. B."
    assert rec.features().mean == pytest.approx(3.0, abs=0.1)


@pytest.mark.parametrize(
    "content, match",
    [
        ("", "empty file"),
        ("# only comments\n", "empty file"),
        ("time_s,force_N\n", "no data rows"),
        ("time_s,force_N\n0,1\n", "only one data row"),
        ("time_s,pressure\n0,1\n1,2\n", "missing force column"),
        ("force_N\n1\n2\n", "missing time column"),
        ("time_s,force_N\n0,1\n0.1,nan\n", "line 3: force is nan"),
        ("time_s,force_N\n0,1\n0.1,abc\n", "line 3: force value 'abc' is not a number"),
        ("time_s,force_N\n0,1\n0.1\n", "line 3: force value '<missing>'"),
        ("time_s,force_N\n0,1\n0.2,2\n0.1,3\n", "line 4: time 0.1 s does not increase"),
        ("time_s,force_N\n0,1\n0,2\n", "does not increase"),
        ("time_s,force_N\n0,1\n0.1,inf\n", "line 3: force is inf"),
        ("time_s,force_N\n0,1\nnan,2\n", "line 3: time is nan"),
        ("0,1,2\n1,2,3\n", "line 1: no header row and 3 columns"),
        ("0\n1\n", "line 1: no header row and 1 columns"),
        ("0,1\n", "only one data row"),
        ("0,1\n1,x\n", "line 2: force value 'x' is not a number"),
        # the massage_opt format: header keys are JSON, rows have every column
        ('# format: "massage_opt.recording"\n', ": unsupported version None"),
        ('# format: "massage_opt.recording"\n# version: 2\n', "line 2: unsupported version 2"),
        ('# format: "massage_opt.recording"\n# version: 1\n', "no column header row"),
        (
            '# format: "massage_opt.recording"\n# version: 1\n# synthetic: yes\n',
            "line 3: header 'synthetic' is not JSON",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\n# synthetic: "yes"\n',
            "line 3: header 'synthetic' must be true or false",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\n# meta: []\n',
            "line 3: header 'meta' must be a JSON object",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\ntime_s,force_N\n0,1\n0.1,x\n',
            "line 5, column 'force_N': 'x' is not a number",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\ntime_s,force_N\n0,1\n0.1\n',
            "line 5: 1 fields, expected 2",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\ntime_s,force_N\n0,1\n0.1,nan\n',
            "line 5: force is nan",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\ntime_s,force_N\n0,1\n0,1\n',
            "line 5: time 0 s does not increase",
        ),
        (
            '# format: "massage_opt.recording"\n# version: 1\ntime_s,pressure\n0,1\n1,1\n',
            "missing force column",
        ),
        ('# format: "massage_opt.recording"\n# version: 1\ntime_s,force_N\n', "no data rows"),
        (
            '# format: "massage_opt.recording"\n# version: 1\n# version: 1\n',
            "line 3: header 'version' repeated",
        ),
        (
            '# format: "massage_opt.run_log"\n# version: 1\n',
            "not a recording file: format is 'massage_opt.run_log'.*load_run_log",
        ),
        (
            '# format: "massage_opt.trajectory"\n# version: 1\n',
            "not a recording file.*load_trajectory",
        ),
    ],
)
def test_malformed_files(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(FileFormatError, match=match) as info:
        load_recording(path)
    assert info.value.path == str(path)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    content=st.one_of(
        st.binary(max_size=80),
        st.text(alphabet="0123456789.,;-#\nnaetimforc_sN ", max_size=80).map(str.encode),
    )
)
def test_any_file_loads_or_raises_file_format_error(tmp_path, content):
    path = tmp_path / "fuzz.csv"
    path.write_bytes(content)
    try:
        rec = load_recording(path)
    except FileFormatError as exc:
        assert str(path) in str(exc)
    else:
        assert rec.t.size >= 2 and np.all(np.diff(rec.t) > 0)


def test_missing_or_unreadable_file(tmp_path):
    with pytest.raises(FileFormatError, match="cannot read the file: it does not exist"):
        load_recording(tmp_path / "nope.csv")
    with pytest.raises(FileFormatError, match="cannot read the file"):
        load_recording(tmp_path)  # a folder
    (tmp_path / "latin1.csv").write_bytes(b"time,force\n0,1\n0.5,\xb5\n")
    with pytest.raises(FileFormatError, match="not a UTF-8 text file"):
        load_recording(tmp_path / "latin1.csv")


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_synthetic_recordings_are_labelled_and_expert_like(technique):
    rec = synthesize_recording(technique, seed=7)
    assert rec.synthetic and "synthetic" in rec.source and "synthetic" in rec.label
    assert rec.rate == pytest.approx(1000.0)
    assert rec.duration >= 10 * force_profile(technique).period - 1e-3
    assert np.all(rec.force >= 0)
    result = compare({technique: rec.features()}, EXPERT)
    failed = {c.feature for c in result.failed()}
    if technique == "press":
        # Table I's press row is reachable only at the edge (the skew bound of its min,
        # mean and std): the fit keeps 0.24 N above the min's tolerance, and 60 s of
        # 0.1 N noise reach about 4 sigma below the rest.
        assert failed <= {"min"}
        assert result.cell("press", "min").measured > EXPERT["press"].min - 1.0 - 0.5
    else:
        assert failed == set(PROFILE_CLASSES[technique].EXPERT_UNMATCHED)


def test_synthetic_noise_and_seed():
    a = synthesize_recording("press", duration=20.0, rate=100.0, noise=0.5, seed=3)
    b = synthesize_recording("press", duration=20.0, rate=100.0, noise=0.5, seed=3)
    clean = synthesize_recording("press", duration=20.0, rate=100.0, noise=0.0)
    np.testing.assert_array_equal(a.force, b.force)
    assert np.std(a.force - clean.force) == pytest.approx(0.5, rel=0.1)
    with pytest.raises(InvalidInput):
        synthesize_recording("press", rate=0.0)
    with pytest.raises(InvalidInput):
        synthesize_recording("press", noise=-1.0)
    with pytest.raises(UnknownTechnique):
        synthesize_recording("knead")


def test_fit_technique_recovers_a_changed_profile():
    truth = force_profile("push", rate=0.5, force=40.0, stroke=8.0)
    rec = synthesize_recording("push", duration=60.0, profile=truth, seed=2)
    result = fit_technique(rec)
    assert result.synthetic and result.fit.success
    assert result.profile.rate == pytest.approx(0.5, rel=0.01)
    assert result.profile.force == pytest.approx(40.0, rel=0.05)
    assert result.comparison.score == 7
    assert result.measured.frequency == pytest.approx(0.5, rel=0.01)


def test_fit_technique_errors():
    rec = Recording(t=np.arange(100) / 10.0, force=np.sin(np.arange(100)) + 5)
    with pytest.raises(InvalidInput, match="technique"):
        fit_technique(rec)
    with pytest.raises(UnknownTechnique):
        fit_technique(rec, "knead")
    with pytest.raises(InvalidInput):
        Recording(t=[0.0, 0.0, 1.0], force=[1.0, 2.0, 3.0])
    with pytest.raises(InvalidInput):
        Recording(t=[0.0, 1.0], force=[1.0, 2.0, 3.0])
