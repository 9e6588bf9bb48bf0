"""Text the store takes: no control or invisible character, real days, no file twice (issue 21
item 11: r3-terminal-injection.sh, r3-append-twice.sh)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

import distoxcal
from distoxcal.cli.main import main
from distoxcal.errors import OptionError, ParseError
from distoxcal.store import Store
from distoxcal.workflow import compute

from ..conftest import DATA

A = DATA / "real/distox2-a.csv"
E = "\x1b]0;PWNED\x07\x1b[2J\x1b[31m"  # retitle the window, clear the screen, turn red


@pytest.mark.parametrize("field", ["comment", "firmware", "address"])
def test_control_characters_in_an_instrument_are_refused(tmp_path: Path, field: str) -> None:
    with Store(tmp_path / "s.sqlite") as st:
        with pytest.raises(OptionError) as e:
            st.add_instrument("cave", **{field: E})
        assert e.value.option == field and "U+001B" in str(e.value)
        st.add_instrument("cave")
        with pytest.raises(OptionError):
            st.update_instrument("cave", **{field: "a\nb"})
        assert st.instruments()[0].comment == ""


@pytest.mark.parametrize(("field", "value"), [
    ("comment", "line1\nline2"), ("comment", E), ("date", E), ("date", "2026-13-45"),
    ("date", "yesterday"), ("date", "NaN")])
def test_bad_comments_and_dates_of_a_calibration_are_refused(tmp_path: Path, field: str,
                                                             value: str) -> None:
    with Store(tmp_path / "s.sqlite") as st:
        st.add_instrument("cave")
        with pytest.raises(OptionError) as e:
            st.new_calibration("jan", instrument="cave", **{field: value})
        assert e.value.option == field
        assert st.calibrations() == []


@pytest.mark.parametrize("name", ["ab\u202edcba", "\u200b", "a\u2066b"])
def test_names_with_invisible_or_turning_characters_are_refused(tmp_path: Path,
                                                                name: str) -> None:
    with Store(tmp_path / "s.sqlite") as st:
        with pytest.raises(OptionError, match="invisible"):
            st.add_instrument(name)
        assert st.instruments() == []


def test_a_day_is_kept_as_iso(tmp_path: Path) -> None:
    with Store(tmp_path / "s.sqlite") as st:
        st.add_instrument("cave")
        assert st.new_calibration("jan", instrument="cave", date="2026.11.21").date == \
            "2026-11-21"


def test_what_an_old_store_holds_is_printed_escaped(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A store written before these checks may hold an ESC or U+202E: the command line writes
    them as escapes, in tables and in --json alike (where they read back the same)."""
    import json

    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.add_instrument("cave")
    conn = sqlite3.connect(db)
    conn.execute("UPDATE instruments SET comment = ?, firmware = ?", (E, "2.5\u202e"))
    conn.commit()
    conn.close()
    assert main(["--db", str(db), "instrument", "list"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\u202e" not in out and "\\u202e" in out
    assert main(["--db", str(db), "instrument", "list", "--json"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\u202e" not in out
    (inst,) = json.loads(out)["instruments"]
    assert (inst["comment"], inst["firmware"]) == (E, "2.5\u202e")


def test_the_field_model_never_takes_today_for_a_date_that_is_none(tmp_path: Path) -> None:
    """With a site set, a calibration dated NaN (an old store) was computed with today's field;
    now the compute says the date is no date."""
    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.import_shots(distoxcal.load(A), name="jan", instrument="cave", create_instrument=True)
        st.update_calibration("jan", site="45.7,13.8")
    conn = sqlite3.connect(db)
    conn.execute("UPDATE calibrations SET day = 'NaN'")
    conn.commit()
    conn.close()
    with Store(db) as st, pytest.raises(OptionError) as e:
        compute(st, "jan", algorithm="linear")
    assert e.value.option == "date" and e.value.value == "NaN"


def test_a_file_s_bad_date_names_the_file(tmp_path: Path) -> None:
    s = distoxcal.load(DATA / "formats/topodroid-export.csv")
    with Store(tmp_path / "s.sqlite") as st:
        with pytest.raises(ParseError) as e:
            st.import_shots(s.replace(meta={**s.meta, "date": "2026-13-45"}), instrument="c")
        assert (e.value.path, e.value.field) == (s.source, "date")
        assert st.calibrations() == []


def test_the_same_file_appended_twice_is_refused_without_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """r3-append-twice.sh: 112 shots, each twice, without a word."""
    db = str(tmp_path / "s.sqlite")
    base = ["--db", db, "calib", "import", str(A), "--instrument", "cave", "--name", "jan"]
    assert main(["--db", db, "instrument", "add", "cave"]) == 0
    assert main(base) == 0
    capsys.readouterr()
    assert main([*base, "--append"]) == 2
    err = capsys.readouterr().err
    assert "all 56 are in it" in err and "--force" in err
    with Store(db) as st:
        assert st.calibration("jan").n_shots == 56
    assert main([*base, "--append", "--force"]) == 0
    with Store(db) as st:
        assert st.calibration("jan").n_shots == 112
