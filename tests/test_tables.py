"""Plain CSV tables with a JSON sidecar, and the one JSON encoder."""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from geomtrack.tables import (TableError, json_safe, read_table, sidecar_path, table_text,
                              to_json, write_table)


def test_json_turns_nan_and_infinities_into_null_and_is_strict():
    @dataclass(frozen=True)
    class P:
        x: float

    obj = {"a": math.nan, "b": [np.float64(np.inf), -math.inf, np.float32(1.5)],
           "c": np.arange(3), "d": (np.int64(4), np.bool_(True)), 5: Path("/x/y"),
           "e": P(math.nan), "f": {2, 1}}
    text = to_json(obj)
    back = json.loads(text)                     # strict JSON: no NaN token
    assert "NaN" not in text and "Infinity" not in text
    assert back == {"a": None, "b": [None, None, 1.5], "c": [0, 1, 2], "d": [4, True],
                    "5": "/x/y", "e": {"x": None}, "f": [1, 2]}
    assert json_safe(True) is True and json_safe(3) == 3


def test_a_table_round_trips_numbers_bit_for_bit_and_text_with_commas(tmp_path):
    rng = np.random.default_rng(3)
    x = rng.normal(size=7) * 1e-7
    x[2] = np.nan
    cols = {"i": np.arange(7), "x": x, "ok": x > 0,
            "note": ["a, b", 'say "hi"', "# not a comment", "two\nlines", "", "plain", "ü"]}
    path = write_table(tmp_path / "t.csv", cols, meta={"theta_c_deg": 1.25, "n": math.nan},
                       units={"x": "mm"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.json"]
    # plain: numpy reads it with no options, one name per column, NaN where NaN
    t = np.genfromtxt(path, names=True, delimiter=",")
    assert t.dtype.names == ("i", "x", "ok", "note") and t.shape == (7,)
    np.testing.assert_array_equal(t["x"], x)
    np.testing.assert_array_equal(t["ok"], (x > 0).astype(float))
    back, meta = read_table(path)
    np.testing.assert_array_equal(back["x"], x)          # repr: every bit
    np.testing.assert_array_equal(back["i"], np.arange(7))
    assert list(back["note"]) == cols["note"]             # originals from the sidecar
    assert meta["theta_c_deg"] == 1.25 and meta["n"] is None
    assert meta["units"] == {"x": "mm"} and meta["columns"] == ["i", "x", "ok", "note"]
    assert "," not in path.read_text().splitlines()[1].split(",", 3)[3]


def test_without_meta_there_is_no_sidecar_and_nan_can_be_spelt(tmp_path):
    write_table(tmp_path / "t.csv", {"a": [1.0, math.nan]}, na_rep="nan")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
    assert (tmp_path / "t.csv").read_text() == "a\n1.0\nnan\n"
    assert table_text({"a": [1.0, math.nan], "b": [2, 3]}) == "a,b\n1.0,2\n,3\n"
    assert sidecar_path("x/r.csv") == Path("x/r.json")


def test_tables_are_refused_unless_forced_and_bad_ones_named(tmp_path):
    write_table(tmp_path / "t.csv", {"a": [1]}, meta={})
    with pytest.raises(FileExistsError, match="t.csv"):
        write_table(tmp_path / "t.csv", {"a": [2]}, meta={})
    write_table(tmp_path / "t.csv", {"a": [2]}, meta={"k": 1}, force=True)
    assert read_table(tmp_path / "t.csv")[1]["k"] == 1
    with pytest.raises(TableError, match="'b' has 1 values"):
        write_table(tmp_path / "u.csv", {"a": [1, 2], "b": [1]})
    with pytest.raises(TableError, match="reserved"):
        write_table(tmp_path / "u.csv", {"a": [1]}, meta={"columns": 1})
    assert not (tmp_path / "u.csv").exists()
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n3\n")
    with pytest.raises(TableError, match="line 3"):
        read_table(tmp_path / "bad.csv")


def test_an_old_hash_header_table_is_read_with_its_values(tmp_path):
    p = tmp_path / "old.csv"
    p.write_text("# geomtrack rods\n# elements = 40\n# dt = 2.5e-06\n# contact = penalty\n"
                 "theta_deg,torque_Nmm\n0,0.5\n1,0.75\n")
    cols, meta = read_table(p)
    assert meta == {"elements": 40, "dt": 2.5e-06, "contact": "penalty"}
    np.testing.assert_array_equal(cols["torque_Nmm"], [0.5, 0.75])


def test_read_text_skips_a_byte_order_mark_and_names_a_bad_byte(tmp_path):
    from geomtrack.errors import GeomtrackError
    from geomtrack.tables import read_text

    p = tmp_path / "t.txt"
    p.write_bytes(b"\xef\xbb\xbfa,b\r\n1,2\n")
    assert read_text(p, what="x") == "a,b\r\n1,2\n"
    data = "a,b\n1,\u00e9\n".encode("utf-8") + b"\xe9\n"     # a good e-acute, then a bad one
    bad = data.rindex(0xe9)
    p.write_bytes(data)
    with pytest.raises(TableError, match=rf"^my file is not UTF-8 text: byte 0xe9 at offset "
                                         rf"{bad} cannot be decoded$"):
        read_text(p, what="my file")
    p.write_bytes("a\n".encode("utf-16"))
    with pytest.raises(TableError, match="UTF-16 byte-order mark"):
        read_text(p, what="my file")

    class MyError(GeomtrackError, ValueError):
        pass

    with pytest.raises(MyError, match=r"^cannot read the missing file: "):
        read_text(tmp_path / "missing.txt", what="the missing file", error=MyError)


def test_a_table_that_is_not_utf8_names_the_file_and_offset(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_bytes(b"a,b\n1,2\n3,\xff\n")
    with pytest.raises(TableError, match=r"table .*bad\.csv is not UTF-8 text: byte 0xff "
                                         "at offset 10"):
        read_table(p)
