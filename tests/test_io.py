"""File formats: reading the samples, round trips, and errors that name file, line and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import distoxcal
from distoxcal.errors import ParseError, UnknownFormatError
from distoxcal.io import FORMATS, load, save
from distoxcal.shots import Shots

from .conftest import DATA, read_json

EXPECT = read_json(DATA / "formats/expect.json")


def write_read(shots: Shots, tmp_path: Path, fmt: str) -> Shots:
    p = tmp_path / f"shots.{fmt}.csv"
    save(shots, p, format=fmt)
    return load(p, format=fmt)


# The formats that carry every field these two tests compare; tests/io/test_roundtrip.py checks
# each format on what it carries.
FULL = [f for f, spec in FORMATS.items() if {"raw", "raw2", "groups", "status"} <= spec.carries]

CATALOGUE = [
    DATA / "real/distox2-a.csv",
    DATA / "real/distox1-c.csv",
    DATA / "synthetic/two-sensors/calib.csv",
    DATA / "formats/topodroid-export.csv",
    DATA / "formats/topodroid-export-two-sensors.csv",
]


@pytest.mark.parametrize("src", CATALOGUE, ids=lambda p: p.name)
@pytest.mark.parametrize("fmt", FULL)
def test_write_read_keeps_every_shot(src: Path, fmt: str, tmp_path: Path) -> None:
    a = load(src)
    b = write_read(a, tmp_path, fmt)
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.groups, b.groups)
    np.testing.assert_array_equal(a.status, b.status)
    assert (a.raw2 is None) == (b.raw2 is None)
    if a.raw2 is not None:
        np.testing.assert_array_equal(a.raw2, b.raw2)


def test_topodroid_export() -> None:
    e = EXPECT["topodroid-export.csv"]
    s = load(DATA / "formats/topodroid-export.csv")
    assert s.meta["name"] == e["name"] == "DX2A"
    assert len(s) == e["shots"]
    assert np.flatnonzero(s.status).tolist() == e["deleted"]
    assert np.flatnonzero(s.groups < 0).tolist() == e["negative_group"]
    assert s.meta["topodroid:result"]["figures"]["iter"] == 37
    assert s.meta["topodroid:result"]["sets"][0]["aG"][0] == [1.7192, 0.0014, -0.0139]
    fit = e["linear_fit_of_normal_shots"]
    r = distoxcal.calibrate(s, algorithm="linear")
    assert r.policy == "file"
    assert abs(r.iterations - fit["iterations"]) <= 1
    for k in ("aG", "bG", "aM", "bM"):
        np.testing.assert_allclose(getattr(r.coefficients, k), fit[k], atol=1e-4)
    assert r.figures.delta_bh == pytest.approx(fit["delta_bh"], abs=1e-3)
    assert r.figures.delta_deg == pytest.approx(fit["delta_deg"], abs=1e-3)
    assert r.figures.max_error_deg == pytest.approx(fit["max_error_deg"], abs=1e-3)
    assert np.isnan(r.figures.shot_errors_deg[6]) and np.isnan(r.figures.shot_errors_deg[49])


def test_topodroid_two_sensors_matches_the_simple_csv() -> None:
    a = load(DATA / "formats/topodroid-export-two-sensors.csv")
    b = load(DATA / "synthetic/two-sensors/calib.csv")
    assert a.sensor_sets == 2 and a.meta["name"] == "CW2"
    np.testing.assert_array_equal(a.raw, b.raw)
    assert a.raw2 is not None and b.raw2 is not None
    np.testing.assert_array_equal(a.raw2, b.raw2)
    for sset in (1, 2):
        ref = read_json(DATA / f"reference/synthetic-two-sensors.set{sset}.linear.json")
        r = distoxcal.calibrate(a, algorithm="linear", sensor_set=sset)
        np.testing.assert_allclose(r.coefficients.aM, ref["aM"], atol=1e-4)


def test_topodroid_write_has_coefficients(tmp_path: Path) -> None:
    s = load(DATA / "real/distox2-a.csv")
    r = distoxcal.calibrate(s, algorithm="linear", groups="four")
    p = tmp_path / "x.csv"
    save(s.with_groups(r.groups), p, format="topodroid-csv", result=r)
    text = p.read_text()
    assert text.splitlines()[0].endswith("for TopoDroid v 6.5.0")
    back = load(p)
    res = back.meta["topodroid:result"]
    assert res["figures"]["iter"] == 37
    np.testing.assert_allclose(res["sets"][0]["aM"], r.coefficients.aM, atol=5e-5)
    # the per-shot errors are written in radians, as TopoDroid's export does
    line1 = text.splitlines()[9].split(", ")
    assert float(line1[11]) == pytest.approx(np.radians(r.figures.shot_errors_deg[0]), abs=1e-4)


raw_counts = st.integers(-32768, 32768)


@given(st.lists(st.tuples(*[raw_counts] * 6, st.integers(-5, 60), st.sampled_from([0, 1])),
                min_size=1, max_size=40),
       st.booleans())
def test_round_trip_property(rows: list[tuple[int, ...]], two: bool) -> None:
    import tempfile

    arr = np.array(rows, dtype=np.int64)
    shots = Shots.from_arrays(arr[:, :6], groups=arr[:, 6], status=arr[:, 7],
                              raw2=arr[:, :6][::-1].copy() if two else None)
    with tempfile.TemporaryDirectory() as d:
        for fmt in FULL:
            b = write_read(shots, Path(d), fmt)
            np.testing.assert_array_equal(b.raw, shots.raw)
            np.testing.assert_array_equal(b.groups, shots.groups)
            np.testing.assert_array_equal(b.status, shots.status)


BAD = [
    ("gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6,1\n1,2,x,4,5,6,1\n", 3, "gz"),
    ("gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6\n", 2, None),
    ("gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,99999,1\n", 2, "mz"),
    ("gx,gy,gz,mx,my,mz,grp\n1,2,3,4,5,6,1\n", 1, "grp"),
    ("gx,gy,gz,mx,my,mz,group\n", 1, None),
]


@pytest.mark.parametrize(("text", "line", "field"), BAD)
def test_simple_csv_errors(text: str, line: int, field: str | None, tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ParseError) as ei:
        load(p)
    e = ei.value
    assert e.path == str(p)
    assert e.line == line
    assert e.field == field
    assert str(p) in str(e)


TD_HEAD = "# 2024.05.01 created by TopoDroid v 6.5.0\n\n# X\n# 2024.05.01\n# 00:11\n# c\n"


@pytest.mark.parametrize(("text", "line", "field"), [
    ("# 2024 created by TopoDroid v six\n\n# X\n# d\n# dev\n# c\n# 0\n", 1, "version"),
    (TD_HEAD + "#\n# 1\n# index\n1, 2, 3\n", 7, "algo"),
    (TD_HEAD + "# 0\n# 1\n# index\n1, 2, 3\n", 10, None),
    (TD_HEAD + "# 0\n# 1\n# index\n1, 2, 3, 4, 5, 6, 7, x, 0, 0, 0, 0, 0\n", 10, "group"),
    (TD_HEAD + "# 0\n# 2\n# index\n1, 2, 3, 4, 5, 6, 7, 1, 0, 0, 0, 0, 0\n", 11, None),
])
def test_topodroid_errors(text: str, line: int, field: str | None, tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ParseError) as ei:
        load(p)
    assert (ei.value.line, ei.value.field) == (line, field)


def test_unknown_format_says_what_it_tried(tmp_path: Path) -> None:
    p = tmp_path / "x.txt"
    p.write_text("hello\n")
    with pytest.raises(UnknownFormatError) as ei:
        load(p)
    assert set(ei.value.tried) == set(FORMATS)


def test_save_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    s = load(DATA / "real/distox2-a.csv")
    p = tmp_path / "out.csv"
    p.write_text("old\n")

    def boom(*a: object, **k: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save(s, p)
    assert p.read_text() == "old\n"
    assert [q.name for q in tmp_path.iterdir()] == ["out.csv"]


@pytest.mark.parametrize(("suffix", "fmt"), [(".json", "sexytopo"), (".csv", "topodroid-csv"),
                                             (".CSV", "topodroid-csv"), (".txt", "topolinux")])
def test_save_picks_the_writer_by_suffix(suffix: str, fmt: str, tmp_path: Path) -> None:
    """x.json used to get the simple CSV whatever the suffix said."""
    s = load(DATA / "real/distox2-a.csv")
    p = tmp_path / f"out{suffix}"
    assert save(s, p) == ()
    assert p.read_text() == FORMATS[fmt].write(s) or fmt == "topodroid-csv"
    back = load(p)
    np.testing.assert_array_equal(back.raw, s.raw)
    with pytest.raises(distoxcal.errors.OptionError, match=r"out\.dat"):
        save(s, tmp_path / "out.dat")


def test_load_takes_bytes_and_open_files(tmp_path: Path) -> None:
    """The web reads an upload without a temporary file: bytes, binary or text file, a name."""
    src = DATA / "formats/sexytopo-calibration.json"
    ref = load(src)
    data = src.read_bytes()
    with open(src, "rb") as fb, open(src, encoding="utf-8") as ft:
        for s in (load(data, name="up.json"), load(fb, name="up.json"),
                  load(ft, name="up.json"), load(bytearray(b"\xef\xbb\xbf" + data), name="up")):
            np.testing.assert_array_equal(s.raw, ref.raw)
            assert s.source in ("up.json", "up") and s.warnings == ()
    with open(src, "rb") as fb:
        assert load(fb).source == str(src)  # an open file is named after its own name
    with pytest.raises(ParseError) as ei:
        load(b'[{"gx": 1,\n "gy": x}]', name="upload.json")
    assert (ei.value.path, ei.value.line) == ("upload.json", 2)
    with pytest.raises(ParseError) as ei:
        load(b"gx,gy,gz,mx,my,mz,group\n\xff\n", name="bad.csv")
    assert (ei.value.path, ei.value.line) == ("bad.csv", 2) and "UTF-8" in str(ei.value)
    with pytest.raises(UnknownFormatError, match="<bytes>"):
        load(b"hello")


def test_writers_say_what_they_leave_out_as_data(tmp_path: Path) -> None:
    s = load(DATA / "formats/topodroid-export.csv")  # has deleted shots
    text, notes = distoxcal.io.dumps(s, "sexytopo")
    assert text.startswith("[")
    assert f"{int(s.status.sum())} deleted shots left out" in notes[0]
    assert all("cannot carry the groups" in n for n in notes[1:])
    assert save(s, tmp_path / "x.json") == notes
    assert load(tmp_path / "x.json").raw.shape[0] == len(s) - int(s.status.sum())


def test_survey_readers_take_bytes() -> None:
    """Survey files and raw checks read from bytes as from a path (the workbench's uploads)."""
    from distoxcal.io.survey import read_survey

    p = DATA / "checks/survey-good.csv"
    a, b = read_survey(p), read_survey(p.read_bytes(), name="up.csv")
    assert a.from_ == b.from_ and b.source == "up.csv"
    np.testing.assert_array_equal(a.azimuth, b.azimuth)
    with pytest.raises(ParseError) as ei:
        read_survey(b"from,to,length,azimuth,clino\nA,B,x,1,2\n", name="bad.csv")
    assert (ei.value.path, ei.value.line, ei.value.field) == ("bad.csv", 2, "length")
