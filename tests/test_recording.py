"""Recordings: CSV round trip, malformed files, synthetic data, fitting a recording."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from massage_opt.analysis.compare import compare
from massage_opt.errors import FileFormatError, InvalidInput, UnknownTechnique
from massage_opt.recording import (
    Recording,
    fit_technique,
    load_recording,
    save_recording,
    synthesize_recording,
)
from massage_opt.reference import EXPERT
from massage_opt.techniques import PROFILE_CLASSES, TECHNIQUES, force_profile


def test_round_trip_keeps_data_and_labels(tmp_path):
    rec = synthesize_recording("vibrate", duration=5.0, rate=200.0, seed=1)
    path = save_recording(rec, tmp_path / "sub" / "vib.csv")
    text = path.read_text()
    assert text.startswith("# massage_opt recording\n# synthetic: true\n")
    assert "\ntime_s,force_N\n" in text
    back = load_recording(path)
    assert back.synthetic and back.technique == "vibrate"
    assert "synthetic" in back.source
    np.testing.assert_allclose(back.t, rec.t, atol=1e-6)
    np.testing.assert_allclose(back.force, rec.force, atol=1e-6)
    assert back.rate == pytest.approx(200.0, rel=1e-6)
    assert not list(tmp_path.glob("sub/*.tmp"))  # atomic write leaves no temp file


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


def test_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="cannot read"):
        load_recording(tmp_path / "nope.csv")


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_synthetic_recordings_are_labelled_and_expert_like(technique):
    rec = synthesize_recording(technique, seed=7)
    assert rec.synthetic and "synthetic" in rec.source and "synthetic" in rec.label
    assert rec.rate == pytest.approx(1000.0)
    assert rec.duration >= 10 * force_profile(technique).period - 1e-3
    assert np.all(rec.force >= 0)
    result = compare({technique: rec.features()}, EXPERT)
    unmatched = set(PROFILE_CLASSES[technique].EXPERT_UNMATCHED)
    assert {c.feature for c in result.failed()} == unmatched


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
