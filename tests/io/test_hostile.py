"""The inputs that broke the readers (tests/data/repro, issue 13): each is a ParseError naming
file, line and field, or reads with its bad values as unknown and a warning, never a traceback."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.errors import ParseError
from distoxcal.io import topodroid_db
from distoxcal.store import Store

from ..conftest import DATA

R = DATA / "repro"


@pytest.mark.parametrize(("name", "line", "field", "says"), [
    ("csv-huge-group.csv", 2, "group", "99999999999999999999 is outside -2147483647..2147483647"),
    ("topodroid-huge-group.csv", 10, "group", "is outside -2147483647..2147483647"),
    ("topolinux-huge-group.txt", 2, "group", "is outside -2147483647..2147483647"),
    ("sexytopo-5000-digit-int.json", 1, "gx", "(5000 characters) is outside the 16-bit range"),
    ("pockettopo-5965-digit-int.txt", 43, "gx", "(5965 characters) is outside the 16-bit"),
    ("topolinux-5000-digit-group.txt", 2, "group", "(5000 characters) is outside -2147483647"),
])
def test_huge_and_long_integers(name: str, line: int, field: str, says: str) -> None:
    with pytest.raises(ParseError) as e:
        distoxcal.load(R / name)
    assert (e.value.path, e.value.line, e.value.field) == (str(R / name), line, field)
    assert says in str(e.value)
    assert len(str(e.value)) < 300  # the 5000 digits are not echoed


def test_the_cli_exits_2_on_them(capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli.main import main

    for name in ("csv-huge-group.csv", "sexytopo-5000-digit-int.json"):
        assert main(["calibrate", str(R / name)]) == 2
        err = capsys.readouterr().err
        assert f"{R / name}:" in err and "field" in err and "Traceback" not in err


def test_huge_time_reads_as_unknown_and_imports(tmp_path: Path) -> None:
    p = R / "topodroid-huge-time.sqlite"
    td = topodroid_db.read(p)
    c = td.calibrations[0]
    assert np.isnan(c.times).all() and len(c.times) == 56
    assert td.warnings == (f"{p}: gms calibId 1: 56 shot(s) have a time before 1970 or after "
                           "9999 (gms.time, ids 1, 2, 3, 4, 5, ... (56 in all)): read as unknown",)
    with Store(tmp_path / "s.sqlite") as st:
        st.import_topodroid(p)
        cals = {c.name: c for c in st.calibrations()}
        assert len(cals) == len(td.calibrations)
        assert st.shots(cals[c.name]).shots.raw.tolist() == c.shots.raw.tolist()


@pytest.mark.parametrize("name", ["topodroid-inf-figures.sqlite",
                                  "topodroid-inf-shot-error.sqlite"])
def test_infinite_figures_read_as_unknown(name: str, tmp_path: Path) -> None:
    td = topodroid_db.read(R / name)
    for c in td.calibrations:
        for v in (c.error, c.max_error, c.stddev, c.delta_bh, c.dip, c.roll):
            assert math.isnan(v) or math.isfinite(v)
        assert not np.isinf(c.errors_rad).any() and not np.isinf(c.times).any()
    assert td.warnings and all("read as unknown" in w for w in td.warnings)
    if name == "topodroid-inf-figures.sqlite":
        c = td.calibrations[0]
        assert [math.isnan(v) for v in (c.error, c.max_error, c.stddev, c.roll)] == [True] * 4
        assert c.dip == pytest.approx(67.775452)
    else:
        assert np.isnan(td.calibrations[0].errors_rad[:3]).all()
    # nothing non-finite reaches the store: its JSON is strict JSON
    db = tmp_path / name
    shutil.copy(R / name, db)
    with Store(tmp_path / "s.sqlite") as st:
        st.import_topodroid(db)
        for cal in st.calibrations():
            table = st.shots(cal)
            assert not np.isinf(table.error_deg).any()
            for r in st.results(cal):
                json.dumps(r.to_dict() if hasattr(r, "to_dict") else vars(r), allow_nan=False,
                           default=str)


def test_sexytopo_counts_each_character_once() -> None:
    """The SexyTopo reader is linear: it counted lines from the file's start for every element
    (a 3.4 MB file took 33 s); the line counter now scans each character at most once."""
    from distoxcal.io import sexytopo

    n = 20_000
    raw = np.arange(6 * n).reshape(n, 6) % 30000
    text = sexytopo.write(distoxcal.Shots.from_arrays(raw))
    lines = sexytopo._Lines(text)
    elements = sexytopo._elements("big.json", text, lines)
    assert len(elements) == n
    assert lines.scanned <= len(text)
    # the line of each element is still right: one object of 8 lines per shot after "["
    assert [e[0] for e in elements[:3]] == [2, 10, 18] and elements[-1][0] == 2 + 8 * (n - 1)


def test_topodroid_database_with_thousands_of_digits(tmp_path: Path) -> None:
    """Text of 5000 digits in an integer column: a ParseError naming table, row and column,
    without the 5000 digits."""
    import sqlite3

    p = tmp_path / "device10.sqlite"
    shutil.copy(DATA / "formats/topodroid-device10.sqlite", p)
    conn = sqlite3.connect(p)
    conn.execute("UPDATE gms SET grp = ? WHERE calibId = 1 AND id = 3", ("9" * 4999 + "x",))
    conn.commit()
    conn.close()
    with pytest.raises(ParseError) as e:
        topodroid_db.read(p)
    assert e.value.field == "gms.grp" and "calibId 1 id 3" in str(e.value)
    assert "(5000 characters)" in str(e.value) and len(str(e.value)) < 300


def test_topodroid_database_is_read_in_one_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """One query of gms for all calibrations: a query each scanned the whole table once per
    calibration (gms has no index on calibId), 16 s for 2000 calibrations (BENCHMARKS.md)."""
    import sqlite3

    statements: list[str] = []
    real = sqlite3.connect

    def connect(*a: Any, **k: Any) -> sqlite3.Connection:
        conn = real(*a, **k)
        conn.set_trace_callback(statements.append)
        return conn

    monkeypatch.setattr(topodroid_db.sqlite3, "connect", connect)
    td = topodroid_db.read(DATA / "formats/topodroid-device10.sqlite")
    assert len(td.calibrations) == 4
    assert len([s for s in statements if "FROM gms" in s]) == 1


@pytest.mark.parametrize(("name", "says"), [
    ("npz-bomb-240mb.npz", "declares 240000128 bytes inflated: more than the 10485760 taken"),
    ("npz-claims-huge.npz", "claims shape (1000000000000,), 8000000000000 bytes: more than"),
    ("npz-raw-pickle.npz", "member 'm.npy' is not a NumPy array (no .npy header)"),
])
def test_hostile_npz_is_one_clean_error(name: str, says: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A zip bomb, a header claiming 10^12 float64, pickles for arrays (issue 21 item 4): one
    ParseError naming file and field, before anything is inflated or unpickled."""
    from distoxcal.cli.main import main

    p = R / name
    with pytest.raises(ParseError) as e:
        distoxcal.load(p)
    assert (e.value.path, e.value.field) == (str(p), "m") and says in str(e.value)
    assert main(["calibrate", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err
    assert not Path("/tmp/distoxcal-npz/PWNED_UNPICKLED").exists()


def test_npz_members_are_never_inflated_past_their_check(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bomb's member is refused from its declared size: not a byte of it is inflated."""
    import zipfile

    opened: list[str] = []
    real = zipfile.ZipFile.open

    def spy(self: zipfile.ZipFile, name: Any, *a: Any, **k: Any) -> Any:
        opened.append(getattr(name, "filename", name))
        return real(self, name, *a, **k)

    monkeypatch.setattr(zipfile.ZipFile, "open", spy)
    with pytest.raises(ParseError):
        distoxcal.load(R / "npz-bomb-240mb.npz")
    assert "m.npy" not in opened


def test_a_wal_database_leaves_nothing_beside_it(tmp_path: Path) -> None:
    """r3 (issue 21 item 11): importing a WAL-mode TopoDroid database left -shm and -wal files
    beside the caver's file; it is read immutable, and the file is not changed."""
    p = tmp_path / "device10.sqlite"
    shutil.copy(R / "topodroid-wal.sqlite", p)
    before = p.read_bytes()
    with Store(tmp_path / "s.sqlite") as st:
        st.import_topodroid(p)
        assert len(st.calibrations()) == 4
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith("device10")) == [
        "device10.sqlite"]
    assert p.read_bytes() == before


@pytest.mark.parametrize("what", ["calibration file", "database"])
def test_a_file_over_20_mb_is_refused_before_it_is_read(tmp_path: Path, what: str) -> None:
    """r3-topodroid-many-rows.py, r3-sap6-huge.py: a 134 MB database took 3.9 GB, a 28 MB SAP6
    JSON 1.6 GB. Any file over 20 MB (the workbench's limit) is refused from its size (a sparse
    file here: nothing of it is read)."""
    from distoxcal.io import MAX_FILE

    p = tmp_path / ("huge.json" if what == "calibration file" else "device10.sqlite")
    with open(p, "wb") as f:
        f.write(b"SQLite format 3\x00" if what == "database" else b'{"mag": [[')
        f.truncate(MAX_FILE + 1)
    with pytest.raises(ParseError) as e:
        if what == "database":
            topodroid_db.read(p)
        else:
            distoxcal.load(p)
    assert e.value.path == str(p)
    assert f"has {MAX_FILE + 1} bytes: at most {MAX_FILE}" in str(e.value)


@pytest.mark.parametrize(("name", "src"), [
    ("topodroid-cr-only.csv", "formats/topodroid-export.csv"),
    ("topolinux-cr-only.txt", "real/distox1-c.topolinux.txt"),
    ("pockettopo-cr-only.txt", "formats/pockettopo-export.txt"),
])
def test_cr_only_line_ends_read(name: str, src: str) -> None:
    """Issue 21 item 11: TopoDroid CSV, TopoLinux and PocketTopo files with CR-only line ends
    (old Macs) failed; they read as the files they were made from."""
    a, b = distoxcal.load(R / name), distoxcal.load(DATA / src)
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.groups, b.groups)
    assert {k: a.meta[k] for k in ("name", "date")} == {k: b.meta[k] for k in ("name", "date")} \
        if "name" in b.meta else True


def test_a_cfg_with_a_byte_order_mark_is_read() -> None:
    """Issue 21 item 11: IB.cfg with a UTF-8 BOM was "bad JSON"; it gives the axes."""
    s = distoxcal.load(R / "sap6-bom.json")
    assert s.warnings == ()  # the .cfg was read, not the usual axes taken
    assert (s.meta["sap:mag_axes"], s.meta["sap:grav_axes"]) == ("+X+Y-Z", "-Y-X+Z")


def test_a_cal_with_a_10_kb_name_is_read() -> None:
    """Issue 21 item 11: ai.json with a 10 kB name was "not a known calibration file"."""
    s = distoxcal.load(R / "sap5-10kb-name.cal")
    assert s.meta["name"] == "n" * 10000 and len(s) == 24


def test_topodroid_text_with_control_characters(tmp_path: Path) -> None:
    """Issue 21 item 11 in TopoDroid's database: a comment with ESC or a newline is read with
    spaces and a warning, a bad day as unknown, a name with ESC is refused naming the row."""
    import sqlite3

    p = tmp_path / "device10.sqlite"
    shutil.copy(DATA / "formats/topodroid-device10.sqlite", p)
    conn = sqlite3.connect(p)
    conn.execute("UPDATE calibs SET comment = ?, day = 'yesterday' WHERE id = 1",
                 ("a\x1b[2Jb\nc",))
    conn.commit()
    td = topodroid_db.read(p)
    c = next(c for c in td.calibrations if c.id == 1)
    assert (c.comment, c.day) == ("a [2Jb c", "")
    assert any("calibs.comment holds control characters" in w for w in td.warnings)
    assert any("calibs.day 'yesterday' is not a day" in w for w in td.warnings)
    with Store(tmp_path / "s.sqlite") as st:
        st.import_topodroid(p)
    conn.execute("UPDATE calibs SET name = ? WHERE id = 1", ("x\x1b[31m",))
    conn.commit()
    conn.close()
    with pytest.raises(ParseError) as e:
        topodroid_db.read(p)
    assert e.value.field == "calibs.name" and "calibs id 1" in str(e.value)


@pytest.mark.parametrize(("line", "value", "field"), [
    (4, "# 0", "date"), (4, "# 2026-13-45", "date"), (6, "# a\x1b[2Jb", "comment")])
def test_topodroid_csv_header_text_is_refused_where_it_stands(
        tmp_path: Path, line: int, value: str, field: str) -> None:
    """A TopoDroid CSV whose date is no day, or whose comment holds a control character, is
    refused by the reader naming its line and field (the hypothesis test met a date '0' that
    the reader passed on and the store refused later, without a line)."""
    src = (DATA / "repro/topodroid-huge-group.csv").read_text().split("\n")
    src[line - 1] = value
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(src))
    with pytest.raises(ParseError) as e:
        distoxcal.load(p)
    assert (e.value.line, e.value.field) == (line, field)
