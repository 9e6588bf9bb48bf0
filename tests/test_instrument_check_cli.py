"""``distoxcal check-raw``: the judgement of a check file against stored calibrations and result
files, as a caver runs it (simulated instruments whose truth is known)."""

import json
from pathlib import Path

import pytest

from distoxcal.cli.main import main


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr().out
    return code, out


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store with one simulated instrument's calibration computed, and two check files of
    that instrument: unchanged, and after a battery change worth 2 degrees."""
    root = tmp_path_factory.mktemp("check_raw")
    db = str(root / "db.sqlite")
    for out, extra in (("ok", ["--check-point", "0.3"]), ("battery", ["--change",
                                                                     "hard-iron:2:0,1,0"])):
        assert main(["simulate", str(root / out), "--seed", "21", "--point", "0.3",
                     *extra]) == 0
    assert main(["--db", db, "calib", "import", "--add-instrument", str(root / "ok/calib.csv"),
                 "--name", "jan", "--instrument", "dx"]) == 0
    assert main(["--db", db, "calib", "compute", "jan", "--json"]) == 0
    return root, db


def test_unchanged_check_passes_and_a_battery_fails_naming_the_magnetometer(store, capsys):
    root, db = store
    capsys.readouterr()
    code, out = _run(capsys, "--db", db, "check-raw", str(root / "ok/check.csv"), "--calib",
                     "jan", "--json")
    assert code == 0
    j = json.loads(out)["ranking"][0]["judgement"]
    assert j["level"] == "pass" and j["protocol"] == "fore-back" and j["shots"] == 8
    code, out = _run(capsys, "--db", db, "check-raw", str(root / "battery/check.csv"),
                     "--instrument", "dx")
    assert code == 4  # failed against the calibration in force
    assert "jan (in force, result 1): FAIL" in out
    assert "likely cause: the magnetometer" in out
    assert "what it usually means: the shots of one leg disagree from roll to roll" in out


def test_pointing_alpha_and_protocol_reach_the_judgement(store, capsys):
    root, db = store
    capsys.readouterr()
    code, out = _run(capsys, "--db", db, "check-raw", str(root / "ok/check.csv"), "--calib",
                     "jan", "--pointing", "0.4", "--alpha", "0.05", "--protocol", "F4B4",
                     "--json")
    assert code == 0
    j = json.loads(out)["ranking"][0]["judgement"]
    assert j["pointing_deg"] == 0.4 and j["alpha"] == 0.05 and j["protocol"] == "F4B4"
    assert j["figures"]["pointing_dof"] is None  # given, so not estimated: a chi-square


def test_a_result_file_without_its_shots_is_doubtful(store, capsys, tmp_path):
    root, _ = store
    assert main(["calibrate", str(root / "ok/calib.csv"), "--algorithm", "linear",
                 "--no-crossval", "--json"]) in (0, 3)
    res = tmp_path / "jan.json"
    res.write_text(capsys.readouterr().out)
    code, out = _run(capsys, "check-raw", str(root / "ok/check.csv"), "--calib", str(res),
                     "--json")
    assert code == 0
    j = json.loads(out)["ranking"][0]["judgement"]
    assert j["level"] == "doubtful" and [r["code"] for r in j["reasons"]] == ["no-bound"]
    assert "shots are not at hand" in j["reasons"][0]["text"]


@pytest.mark.parametrize("argv,option", [(["--alpha", "0.7"], "--alpha"),
                                         (["--pointing", "-1"], "--pointing"),
                                         (["--protocol", "Z3"], "protocol")])
def test_bad_options_exit_2_naming_them(store, capsys, argv, option):
    root, db = store
    assert main(["--db", db, "check-raw", str(root / "ok/check.csv"), "--calib", "jan",
                 *argv]) == 2
    assert option in capsys.readouterr().err


def test_help_states_the_test(capsys):
    with pytest.raises(SystemExit):
        main(["check-raw", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "Mahalanobis (generalised least-squares chi-square)" in text
    assert "Bonferroni" in text and "chance at most alpha" in text


def test_readme_states_the_test():
    text = " ".join((Path(__file__).parents[1] / "README.md").read_text().split())
    assert "Mahalanobis" in text and "Bonferroni" in text


def _history_checks(capsys, db):
    assert main(["--db", db, "instrument", "history", "dx", "--json"]) == 0
    return [e for e in json.loads(capsys.readouterr().out)["events"] if e["kind"] == "check"]


def test_instrument_stores_the_check_in_its_history(store, capsys):
    root, db = store
    capsys.readouterr()
    before = len(_history_checks(capsys, db))
    code, out = _run(capsys, "--db", db, "check-raw", str(root / "battery/check.csv"),
                     "--instrument", "dx", "--no-store", "--json")
    assert code == 4 and json.loads(out)["stored"] is None
    code, out = _run(capsys, "--db", db, "check-raw", str(root / "battery/check.csv"),
                     "--instrument", "dx", "--json")
    d = json.loads(out)
    assert code == 4 and d["stored"]["calibration"] == "jan"
    checks = _history_checks(capsys, db)
    assert len(checks) == before + 1
    assert d["ranking"][0]["judgement"]["level"] == "fail"
    assert "fail" in json.dumps(checks[-1])


def test_an_imported_topodroid_calibration_is_judged_by_its_own_shots(tmp_path, capsys):
    # TopoDroid's block and the shots it came with: the bound, the noise and the pointing come
    # from those shots, whatever computed the coefficients. The check: distox2-a's groups 5 and
    # 6 (DX2A is that set), forward at their four rolls.
    import numpy as np

    import distoxcal

    data = Path(__file__).parent / "data"
    db = str(tmp_path / "td.sqlite")
    assert main(["--db", db, "import-topodroid",
                 str(data / "formats/topodroid-device10.sqlite")]) == 0
    s = distoxcal.load(data / "real/distox2-a.csv")
    g = np.asarray(s.groups)
    rows = [",".join(map(str, s.raw[i])) + f",{int(g[i])},0"
            for i in np.flatnonzero(np.isin(g, [5, 6]))]
    path = tmp_path / "check.csv"
    path.write_text("\n".join(["gx,gy,gz,mx,my,mz,leg,back", *rows]) + "\n")
    capsys.readouterr()
    code, out = _run(capsys, "--db", db, "check-raw", str(path), "--calib", "DX2A", "--json")
    judged = json.loads(out)["ranking"][0]["judgement"]
    assert code == 0 and judged["level"] == "pass"
    assert judged["figures"]["predicted_deg"] > 0  # scored, not "no-bound"
    # The instrument's calibration in force is the last imported, SYNNL (a simulated set's):
    # distox2-a's shots fail under it, and the check is kept under that imported result.
    code, out = _run(capsys, "--db", db, "check-raw", str(path), "--instrument",
                     "DistoX-1234", "--json")
    d = json.loads(out)
    assert code == 4 and d["stored"]["calibration"] == "SYNNL"
    assert d["ranking"][0]["judgement"]["level"] == "fail"
