"""The shared CSV dialect (massage_opt._csv): header, columns, rows, and the errors' lines."""

from __future__ import annotations

import os

import numpy as np
import pytest

from massage_opt._csv import check_format, format_csv, parse_csv, sniff_format, write_csv
from massage_opt.errors import FileFormatError, InvalidInput

HEADER = {"format": "massage_opt.demo", "version": 1, "meta": {"b": [1, 2], "a": "x"}}


def test_write_and_read(tmp_path):
    path = write_csv(tmp_path / "sub" / "d.csv", HEADER, ["t", "f", "label"],
                     [["0.0", "1.5", "on"], [0.5, 2, "off"]])  # fmt: skip
    text = path.read_text()
    assert text == (
        '# format: "massage_opt.demo"\n# version: 1\n# meta: {"a": "x", "b": [1, 2]}\n'
        "t,f,label\n0.0,1.5,on\n0.5,2,off\n"
    )
    table = parse_csv(path, text, check_header=lambda tab: check_format(
        tab.path, tab.header, "massage_opt.demo", 1, "demo"))  # fmt: skip
    assert table.header == {"format": "massage_opt.demo", "version": 1, "meta": HEADER["meta"]}
    assert table.header_lines == {"format": 1, "version": 2, "meta": 3}
    assert table.columns == ["t", "f", "label"] and table.columns_line == 4
    assert list(table.lines) == [5, 6]
    np.testing.assert_array_equal(table.floats(["f", "t"]), [[1.5, 0.0], [2.0, 0.5]])
    assert table.strings("label") == ["on", "off"]
    assert sniff_format(text) == "massage_opt.demo"
    assert not [n for n in os.listdir(path.parent) if n.endswith(".tmp")]


def test_unserializable_header_writes_nothing(tmp_path):
    with pytest.raises(InvalidInput, match="meta"):
        write_csv(tmp_path / "x.csv", {"format": "massage_opt.demo", "meta": object()}, [], [])
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "text, problem",
    [
        ("# format\n", "line 1: header line without 'key: value'"),
        ("#: 1\n", "line 1: header line without 'key: value'"),
        ('# format: "x"\n# format: "y"\n', "line 2: header 'format' repeated"),
        ("# version: v1\n", "line 1: header 'version' is not JSON"),
        ("# version: 1\n", "no column header row"),
        ("t,f\n0,1\n1\n", "line 3: 1 fields, expected 2"),
        ("t,f\n0,1\n1,one\n", "line 3, column 'f': 'one' is not a number"),
        ("# a: 1\n# b: 2\nt,f\n\n", "line 4: 0 fields, expected 2"),
    ],
)
def test_errors_name_the_line(tmp_path, text, problem):
    path = tmp_path / "bad.csv"
    with pytest.raises(FileFormatError, match=problem) as info:
        parse_csv(path, text).floats()
    assert str(info.value).startswith(f"{path}: ")


def test_nan_and_inf_are_numbers_here():
    table = parse_csv("x.csv", "t,f\n0,nan\n1,-inf\n")
    values = table.floats()
    assert np.isnan(values[0, 1]) and values[1, 1] == -np.inf
    assert parse_csv("x.csv", "t,f\n").floats().shape == (0, 2)


@pytest.mark.parametrize(
    "text, kind",
    [
        ('# format: "massage_opt.run_log"\n', "massage_opt.run_log"),
        ('\n\n# format: "massage_opt.recording"\n# version: 1\n', "massage_opt.recording"),
        ("# format: csv\n", None),  # a comment of a hand-made file, not JSON
        ('# format: "csv"\n', None),  # not one of massage_opt's
        ('# version: 1\n# format: "massage_opt.run_log"\n', None),  # format comes first
        ("time,force\n", None),
        ("", None),
    ],
)
def test_sniff_format(text, kind):
    assert sniff_format(text) == kind


def test_format_csv_quotes_what_needs_it():
    text = format_csv({"format": "massage_opt.demo"}, ["a", "b"], [["1", "x,y"]])
    assert text.endswith('a,b\n1,"x,y"\n')
    assert parse_csv("q.csv", text).strings("b") == ["x,y"]


def test_a_long_table_costs_little_more_than_its_text():
    """Reading numbers does not hold a list of cells per row (once 480 bytes a row: a
    2-million-row recording took 1.2 GB): the parse and the floats together allocate under
    150 bytes a row over the text (measured: 94), by Python's own allocation count."""
    import tracemalloc

    n = 100_000
    text = "# format: \"massage_opt.demo\"\n# version: 1\ntime_s,force_N\n" + "".join(
        f"{k / 1000:.6f},{20 + np.sin(k / 100):.4f}\n" for k in range(n)
    )
    tracemalloc.start()
    try:
        table = parse_csv("long.csv", text)
        values = table.floats(["time_s", "force_N"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert values.shape == (n, 2) and values[-1, 0] == pytest.approx((n - 1) / 1000)
    assert peak / n < 150, f"{peak / n:.0f} bytes a row"
    assert table.strings("force_N")[:2] == ["20.0000", "20.0100"]
    assert list(table.lines[:2]) == [4, 5]
