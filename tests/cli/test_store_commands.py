"""The store's commands: every verb, --json, --db, ambiguity and exit codes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.cli.main import (
    EXIT_BAD_INPUT,
    EXIT_BAD_VERDICT,
    EXIT_FAILED,
    EXIT_NOT_CONVERGED,
    build_parser,
    main,
)

from ..conftest import DATA, read_json
from .conftest import TD, A, js, run, subcommands

EXPECT = read_json(DATA / "formats/expect.json")


def test_every_command_and_verb_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    cmds = subcommands(build_parser())
    for want in [("instrument", "add"), ("calib", "compute"), ("calib", "export"),
                 ("shot", "group"), ("shot", "search"), ("import-topodroid",)]:
        assert want in cmds
    for cmd in cmds:
        with pytest.raises(SystemExit) as ei:
            main([*cmd, "--help"])
        assert ei.value.code == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: distoxcal {' '.join(cmd)}"), cmd


def test_every_store_command_takes_json_and_db() -> None:
    for cmd in subcommands(build_parser()):
        if (cmd[0] in ("instrument", "calib", "shot") and len(cmd) == 2) or \
                cmd == ("import-topodroid",):
            p = build_parser()
            for name in cmd:
                p = next(a for a in p._actions
                         if isinstance(a, argparse._SubParsersAction)).choices[name]
            opts = {o for a in p._actions for o in a.option_strings}
            assert {"--json", "--no-json", "--db"} <= opts, cmd


def test_db_before_or_after_the_command_and_from_the_environment(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    a, b, c = (str(tmp_path / f"{x}.sqlite") for x in "abc")
    assert main(["--db", a, "instrument", "add", "one"]) == 0
    assert main(["instrument", "add", "two", "--db", b]) == 0
    monkeypatch.setenv("DISTOXCAL_DB", c)
    assert main(["instrument", "add", "three"]) == 0
    capsys.readouterr()
    for path, name in ((a, "one"), (b, "two"), (c, "three")):
        main(["--db", path, "instrument", "list", "--json"])
        assert [i["name"] for i in json.loads(capsys.readouterr().out)["instruments"]] == [name]


def test_instrument_verbs(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    d = js(capsys, db, "instrument", "add", "X310-1", "--family", "x310", "--address",
           "00:11:22:33:44:55", "--firmware", "2.5")
    assert (d["name"], d["family"], d["firmware"]) == ("X310-1", "x310", "2.5")
    code, _, err = run(capsys, db, "instrument", "add", "x310-1")
    assert code == EXIT_BAD_INPUT and "already exists" in err
    code, _, err = run(capsys, db, "instrument", "add", "y", "--family", "theodolite")
    assert code == EXIT_BAD_INPUT and err.startswith("error: family=")
    assert js(capsys, db, "instrument", "rename", "x310-1", "Mine")["name"] == "Mine"
    assert js(capsys, db, "calib", "import", A, "--name", "jan")["instrument"] == "Mine"
    d = js(capsys, db, "instrument", "show", "mine")
    assert d["calibrations"] == 1 and d["calibration_list"][0]["name"] == "jan"
    code, _, err = run(capsys, db, "instrument", "delete", "mine")
    assert code == EXIT_BAD_INPUT and "--force" in err
    assert js(capsys, db, "instrument", "delete", "mine", "--force")["calibrations_deleted"] == 1
    assert js(capsys, db, "instrument", "list")["instruments"] == []
    code, out, _ = run(capsys, db, "instrument", "list")
    assert out == "no instruments\n"


def test_calibration_verbs_and_ambiguity(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, db, "calib", "new", "jan")
    assert code == EXIT_BAD_INPUT and "instrument add" in err
    run(capsys, db, "instrument", "add", "a")
    run(capsys, db, "instrument", "add", "b")
    code, _, err = run(capsys, db, "calib", "new", "jan")
    assert code == EXIT_BAD_INPUT and "one of a, b" in err
    assert js(capsys, db, "calib", "new", "jan", "--instrument", "a", "--date", "2026-01-02",
              "--comment", "cave", "--algorithm", "linear")["date"] == "2026-01-02"
    js(capsys, db, "calib", "new", "JAN", "--instrument", "b", "--sensors", "2")
    for argv in (("calib", "show", "jan"), ("shot", "list", "jan"), ("calib", "compute", "jan"),
                 ("calib", "delete", "jan", "--yes"), ("shot", "delete", "jan", "1")):
        code, out, err = run(capsys, db, *argv)
        assert code == EXIT_BAD_INPUT and "ambiguous" in err and "--instrument" in err, argv
        assert out == ""
    d = js(capsys, db, "calib", "show", "jan", "--instrument", "B")
    assert (d["instrument"], d["sensors"], d["coeff_hex"], d["result"]) == ("b", 2, None, None)
    names = [(c["instrument"], c["name"]) for c in js(capsys, db, "calib", "list")["calibrations"]]
    assert names == [("a", "jan"), ("b", "JAN")]
    assert js(capsys, db, "calib", "list", "--instrument", "a")["calibrations"][0]["comment"] \
        == "cave"
    assert js(capsys, db, "calib", "rename", "jan", "feb", "--instrument", "a")["name"] == "feb"
    # no longer ambiguous
    assert js(capsys, db, "calib", "delete", "jan", "--yes")["instrument"] == "b"
    code, _, err = run(capsys, db, "calib", "show", "jan")
    assert code == EXIT_BAD_INPUT and "no calibration 'jan'" in err


def test_import_compute_show(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "instrument", "add", "dx")
    d = js(capsys, db, "calib", "import", A, "--name", "jan")  # dx is known: no flag needed
    assert (d["imported"], d["shots"]) == (56, 56)
    code, out, err = run(capsys, db, "calib", "compute", "jan", "--algorithm", "linear",
                         "--groups", "four")
    assert code == 0, err
    assert "Gx   0.0996   1.7192   0.0014  -0.0139" in out
    assert "Iterations: 37 (converged)" in out and "Error histogram" in out
    assert "    4      1   1.052     269.5   -85.6    60.7  error" in out
    d = js(capsys, db, "calib", "show", "jan")
    ref = read_json(DATA / "reference/distox2-a.four.linear.json")
    assert d["coeff_hex"][:16] == ref["coeff_hex"][:16]
    assert d["result"]["sets"][0]["iterations"] == 37
    code, out, _ = run(capsys, db, "calib", "show", "jan")
    assert "Average error: 0.4245° (Heeb's delta 0.759)" in out and "Error histogram" in out
    first = d["result"]["id"]
    js(capsys, db, "calib", "compute", "jan", "--algorithm", "nonlinear", "--eps", "1e-5")
    rs = js(capsys, db, "calib", "results", "jan")["results"]
    assert [r["algorithm"] for r in rs] == ["linear", "nonlinear"] and rs[1]["eps"] == 1e-5
    old = js(capsys, db, "calib", "show", "jan", "--result", str(first))
    assert old["result"]["algorithm"] == "linear"
    code, out, _ = run(capsys, db, "calib", "results", "jan")
    assert "nonlinear" in out and out.count("\n") == 3
    code, _, err = run(capsys, db, "calib", "show", "jan", "--result", "999")
    assert code == EXIT_BAD_INPUT and "no result 999" in err


def test_not_converged_is_stored_all_the_same(db: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument",
        str(DATA / "real/distox1-c.csv"), "--instrument", "a3")
    code, out, err = run(capsys, db, "calib", "compute", "distox1-c", "--algorithm", "linear",
                         "--groups", "four", "--json")
    # Not converged, and judged bad (its raw G and M frames are mirror images): the bad
    # verdict's exit 4 wins over 3 (exit 3 alone: tests/verdict/test_verdict_cli.py).
    assert code == EXIT_BAD_VERDICT != EXIT_NOT_CONVERGED and "not converged" in err
    assert json.loads(out)["result"]["converged"] is False
    assert js(capsys, db, "calib", "show", "distox1-c")["result"]["iterations"] == 200


def test_bad_file_names_file_line_field_and_changes_nothing(
        db: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument", A, "--instrument", "dx")
    p = tmp_path / "bad.csv"
    p.write_text("gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6,1\n1,2,3,4,5,abc,1\n")
    code, _, err = run(capsys, db, "calib", "import", "--add-instrument",
                       str(p), "--instrument", "dx")
    assert code == EXIT_BAD_INPUT and f"{p}:3: field mz" in err
    assert [c["name"] for c in js(capsys, db, "calib", "list")["calibrations"]] == ["distox2-a"]


def test_store_path_that_is_not_a_store(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, TD, "instrument", "list")
    assert code == EXIT_FAILED and "import-topodroid" in err
    bad = tmp_path / "x.txt"
    bad.write_text("hello " * 200)
    code, _, err = run(capsys, str(bad), "instrument", "list")
    assert code == EXIT_FAILED and err.startswith("error: ")


def test_shot_list_modes_and_flags(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument",
        str(DATA / "real/distox1-c.csv"), "--instrument", "a3")
    _code, out, _ = run(capsys, db, "shot", "list", "distox1-c")
    assert "2 saturated" in out.splitlines()[0]
    lines = out.splitlines()
    assert lines[1].split() == ["seq", "group", "error°", "azimuth°", "clino°", "roll°", "flags"]
    assert lines[22].endswith("saturated") and lines[22].split()[0] == "21"
    _, out, _ = run(capsys, db, "shot", "list", "distox1-c", "--raw", "gm", "--hex")
    assert lines[2].split()[:2] == ["1", "1"]
    assert out.splitlines()[2].split()[6:12] == ["03e6", "080b", "7e0b", "0bac", "e44c", "8921"]
    _, out, _ = run(capsys, db, "shot", "list", "distox1-c", "--raw", "g")
    assert out.splitlines()[2].split()[6:9] == ["998", "2059", "32267"]
    _, out, _ = run(capsys, db, "shot", "list", "distox1-c", "--raw", "m", "--hex")
    assert out.splitlines()[1].split()[6:9] == ["mx", "my", "mz"]
    assert out.splitlines()[2].split()[6:9] == ["0bac", "e44c", "8921"]
    run(capsys, db, "shot", "delete", "distox1-c", "2-3", "7")
    d = js(capsys, db, "shot", "list", "distox1-c")
    assert [r["seq"] for r in d["shots"]][:3] == [1, 4, 5]
    d = js(capsys, db, "shot", "list", "distox1-c", "--deleted")
    assert d["shots"][1]["flags"] == ["deleted"] and d["shots"][1]["status"] == 1
    assert "saturated" in d["shots"][20]["flags"]
    assert d["shots"][0]["raw"] == [998, 2059, 32267, 2988, -7092, -30431]


def test_far_flag_and_group_verbs(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument", A, "--name", "jan", "--instrument", "dx")
    # move shot 5 (first of group 2) into group 1: it points the other way, so it is far
    js(capsys, db, "shot", "group", "jan", "5", "--set", "1")
    d = js(capsys, db, "shot", "list", "jan")
    assert d["shots"][4]["flags"] == ["far"] and d["shots"][4]["group"] == 1
    assert all("far" not in r["flags"] for r in d["shots"][5:])
    assert js(capsys, db, "shot", "list", "jan", "--tolerance", "179")["shots"][4]["flags"] == []
    g = js(capsys, db, "shot", "group", "jan", "--policy", "angle")["groups"]
    assert [g[str(s)] for s in range(1, 10)] == [1, 1, 1, 1, 2, 2, 2, 2, 3]
    g = js(capsys, db, "shot", "group", "jan", "--policy", "first16")["groups"]
    assert g["17"] == 5 and g["18"] == 6
    js(capsys, db, "shot", "group", "jan", "3", "--set", "-1")
    g = js(capsys, db, "shot", "group", "jan", "--from", "2", "--start-group", "8")["groups"]
    # shot 2's group goes on for three more counted shots; shot 3 keeps its negative group
    assert [g[str(s)] for s in range(1, 9)] == [1, 8, -1, 8, 8, 8, 9, 9]
    g = js(capsys, db, "shot", "group", "jan", "--reset")["groups"]
    assert set(g.values()) == {0}
    for bad in (("jan", "4"), ("jan", "--set", "3"), ("jan", "--start-group", "3"),
                ("jan", "--reset", "--from", "3"), ("jan", "--policy", "angle", "--tolerance",
                                                     "200")):
        code, _, err = run(capsys, db, "shot", "group", *bad)
        assert code == EXIT_BAD_INPUT and err.startswith("error: "), bad
    with pytest.raises(SystemExit) as ei:
        main(["--db", db, "shot", "group", "jan", "--reset", "--set", "1", "4"])
    assert ei.value.code == EXIT_BAD_INPUT


def test_delete_undelete_search(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument", A, "--name", "jan", "--instrument", "dx")
    code, out, _ = run(capsys, db, "shot", "search", "jan")
    assert "no grouped shot" in out  # nothing computed yet
    js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear", "--groups", "four")
    found = js(capsys, db, "shot", "search", "jan")["shots"]
    errs = [f["error_deg"] for f in found]
    assert errs == sorted(errs, reverse=True) and min(errs) >= 1.0 and found[0]["seq"] == 4
    assert len(js(capsys, db, "shot", "search", "jan", "--min-error", "0.5")["shots"]) > \
        len(found)
    d = js(capsys, db, "shot", "delete", "jan", "4", "9-10")
    assert (d["deleted"], d["changed"]) == ([4, 9, 10], 3)
    code, out, _ = run(capsys, db, "shot", "delete", "jan", "4")
    assert "0 shot(s)" in out and "already deleted" in out
    # the stored groups stay as they were; computing with them leaves the deleted shots out
    r = js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear")
    assert r["deleted"] == 3 and r["result"]["policy"] == "file"
    assert r["result"]["sets"][0]["shot_errors_deg"][3] is None
    assert js(capsys, db, "shot", "undelete", "jan", "4,9,10")["changed"] == 3
    r = js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear")
    ref = read_json(DATA / "reference/distox2-a.four.linear.json")
    assert r["result"]["delta_deg"] == pytest.approx(ref["delta_deg"], abs=1e-3)
    code, _, err = run(capsys, db, "shot", "delete", "jan", "57")
    assert code == EXIT_BAD_INPUT and "no shot 57" in err
    code, _, err = run(capsys, db, "shot", "delete", "jan", "5-3")
    assert code == EXIT_BAD_INPUT


def test_import_topodroid(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    d = js(capsys, db, "import-topodroid", TD)
    assert d["shots"] == 224 and len(d["calibrations"]) == 4
    assert sorted(d["instruments_created"]) == ["CavwayX1-0042", "DistoX-1234"]
    for e in EXPECT["topodroid-device10.sqlite"]["calibrations"]:
        s = js(capsys, db, "calib", "show", e["name"])
        assert s["coeff_hex"] == e["coeff_hex"]
        assert s["deleted"] == len(e["deleted"])
    code, out, _ = run(capsys, db, "calib", "show", "CW2")
    assert "Sensor set 2:" in out and "stored coefficients" in out
    code, _, err = run(capsys, db, "import-topodroid", TD)
    assert code == EXIT_BAD_INPUT and "--skip-existing" in err
    assert js(capsys, db, "import-topodroid", TD, "--skip-existing")["calibrations"] == []
    code, _, err = run(capsys, db, "import-topodroid", A)
    assert code == EXIT_BAD_INPUT and A in err


def test_export_formats(db: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js(capsys, db, "import-topodroid", TD)
    out = tmp_path / "dx2a.csv"
    d = js(capsys, db, "calib", "export", "DX2A", str(out))
    assert (d["format"], d["coefficients"]) == ("topodroid-csv", True)
    text = out.read_text()
    assert "# GA 1.7192 0.0014 -0.0139" in text and "# DX2A" in text
    assert "# 00:13:43:0B:2A:1F" in text
    assert js(capsys, db, "calib", "export", "DX2B", str(tmp_path / "b.json"))["format"] == \
        "sexytopo"
    code, _, err = run(capsys, db, "calib", "export", "DX2B", str(tmp_path / "b.xyz"))
    assert code == EXIT_BAD_INPUT and "format" in err
    d = js(capsys, db, "calib", "export", "DX2B", str(tmp_path / "b.dat"), "--format", "topolinux")
    assert d["shots"] == 56


def test_export_says_how_many_shots_it_wrote(db: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 finding 7: SexyTopo's format cannot hold a deleted shot; export said 56."""
    js(capsys, db, "import-topodroid", TD)  # DX2B: 56 shots, 2 deleted
    run(capsys, db, "shot", "delete", "DX2B", "3")
    code, out, err = run(capsys, db, "calib", "export", "DX2B", str(tmp_path / "b.json"))
    assert code == 0 and "wrote 53 shots" in out and "3 deleted shots left out" in err
    assert len(distoxcal.load(tmp_path / "b.json")) == 53


def test_set_verbs(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "instrument", "add", "dx", "--family", "X310")
    run(capsys, db, "calib", "import", "--add-instrument", A, "--name", "jan")
    d = js(capsys, db, "instrument", "set", "dx", "--firmware", "2.4", "--comment", "club's")
    assert (d["family"], d["firmware"], d["comment"]) == ("x310", "2.4", "club's")
    d = js(capsys, db, "calib", "set", "jan", "--groups", "first16", "--eps", "1e-5",
           "--comment", "redo")
    assert d["settings"] == {"groups": "first16", "eps": 1e-5} and d["comment"] == "redo"
    r = js(capsys, db, "calib", "compute", "jan")["result"]
    # auto on an X310 with firmware 2.4 is non-linear; the settings are the defaults
    assert (r["algorithm"], r["policy"], r["eps"]) == ("nonlinear", "first16", 1e-5)
    r = js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear", "--groups", "four")
    assert (r["result"]["algorithm"], r["result"]["policy"]) == ("linear", "four")
    code, _, err = run(capsys, db, "instrument", "set", "dx", "--family", "theodolite")
    assert code == EXIT_BAD_INPUT and "family" in err
    code, _, err = run(capsys, db, "calib", "set", "jan", "--eps", "-1")
    assert code == EXIT_BAD_INPUT and "eps" in err


def test_export_writes_the_computed_coefficients(db: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    run(capsys, db, "calib", "import", "--add-instrument", A, "--name", "jan", "--instrument", "dx")
    js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear", "--groups", "four")
    out = tmp_path / "jan.csv"
    js(capsys, db, "calib", "export", "jan", str(out))
    back = distoxcal.load(out)
    r = distoxcal.calibrate(distoxcal.load(A), algorithm="linear", groups="four")
    res = back.meta["topodroid:result"]
    assert res["figures"]["iter"] == 37
    np.testing.assert_allclose(res["sets"][0]["aM"], r.coefficients.aM,
                               atol=5e-5)  # not the rounded words
    errs = [float(ln.split(", ")[11]) for ln in out.read_text().splitlines()
            if ln and ln[0].isdigit()]
    np.testing.assert_allclose(errs, np.radians(r.figures.shot_errors_deg), atol=1e-4)
