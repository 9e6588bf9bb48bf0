"""SAP's files (SAP6's mag_cal JSON with its .cfg, SAP5's .cal and .npz): every real one loads,
in the DistoX frame by a proper rotation, and the writers round-trip."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.errors import ParseError
from distoxcal.io import FORMATS, format_for, load, sap, save
from distoxcal.shots import Shots

from ..conftest import DATA

SAP6 = DATA / "real/sap/SAP6"
CAL = DATA / "real/sap/cal_data"
NPZ = DATA / "external/sap5-calibration-tests"
ALL = sorted([*SAP6.glob("*.json"), *CAL.glob("*.json"), *NPZ.glob("*.npz")])
LAYOUT = [1, 2, 3, 4, 5, 6, 7, 8] + [9] * 8 + [10] * 8


def test_there_are_files() -> None:
    assert len(ALL) == 7 + 9 + 4


@pytest.mark.parametrize("path", ALL, ids=lambda p: p.name)
def test_every_sap_file_loads_in_the_distox_frame(path: Path) -> None:
    s = load(path)
    fmt = {".npz": "sap5-npz"}.get(path.suffix, "sap6" if path.parent == SAP6 else "sap5-cal")
    assert load(path, format=fmt).raw.tolist() == s.raw.tolist()
    assert len(s) == 24 and s.groups.tolist() == LAYOUT
    assert np.abs(s.raw).max() < 32768
    assert np.linalg.norm(s.raw[:, 3:], axis=1).mean() == pytest.approx(16000, abs=1)
    assert np.linalg.norm(s.raw[:, :3], axis=1).mean() == pytest.approx(16000, rel=0.01)  # 1 g
    if path.name == "HC_improved.json":  # no HC_improved.cfg beside it: SAP6's usual axes
        assert "SAP6's usual sensor axes are taken" in s.warnings[0]
        np.testing.assert_array_equal(s.meta["sap:mag_axes"], "+X+Y-Z")
    else:
        assert s.warnings == ()
    # The laser is the DistoX x axis: within each roll group the clino stays put while the
    # roll goes round (pufine's rolls span only about 120 degrees).
    ang = s.uncalibrated()
    for g in (9, 10):
        sel = s.groups == g
        assert ang[sel, 1].std() < 3.0, (g, ang[sel, 1])
        roll = np.unwrap(np.radians(ang[sel, 2]))
        assert abs(roll[-1] - roll[0]) > np.radians(100)


def test_roll_sense_agrees_for_both_sensors() -> None:
    """The sense in which G and M turn about the laser within a roll group agrees: with one
    sensor mirrored it would not (the mirrored-axes test's raw half)."""
    for path in [SAP6 / "BB.json", CAL / "ab.json", NPZ / "pu.npz"]:
        s = load(path)
        for g in (9, 10):
            r = s.raw_f64[s.groups == g]
            gy, gz, my, mz = r[:, 1], r[:, 2], r[:, 4], r[:, 5]
            turn_g = np.sign(np.diff(np.unwrap(np.arctan2(gy, gz)))).sum()
            turn_m = np.sign(np.diff(np.unwrap(np.arctan2(my, mz)))).sum()
            assert abs(turn_g) >= 5 and np.sign(turn_g) == np.sign(turn_m), (path.name, g)
        # a mirrored M (one axis negated) turns the other way
        bad = r.copy()
        bad[:, 4] *= -1
        turn_bad = np.sign(np.diff(np.unwrap(np.arctan2(bad[:, 4], bad[:, 5])))).sum()
        assert np.sign(turn_bad) != np.sign(turn_g)


def test_the_mapping_is_a_proper_rotation() -> None:
    assert np.linalg.det(sap.TO_DISTOX) == pytest.approx(1.0)
    np.testing.assert_array_equal(sap.TO_DISTOX @ [0, 1, 0], [1, 0, 0])  # laser: SAP y to x
    for axes in ("+X+Y-Z", "-Y-X+Z"):  # SAP6's sensors are each mirrored alike in the device
        assert np.linalg.det(sap.axes_matrix(axes)) == pytest.approx(-1.0)


def test_a_known_shot_comes_out_right(tmp_path: Path) -> None:
    """A shot in SAP's frame with the laser (+y) level towards magnetic north reads azimuth 0,
    clino 0; turned to east it reads 90; tilted up along the laser, a positive clino."""
    dip = np.radians(60)
    cases = {  # SAP device frame readings: G in g, M in µT; gravity along +z when level
        (0.0, 0.0): ([0, 0, 1], [0, np.cos(dip), np.sin(dip)]),
        (90.0, 0.0): ([0, 0, 1], [np.cos(dip), 0, np.sin(dip)]),
    }
    for (az, cl), (g, m) in cases.items():
        text = json.dumps({"name": "t", "shots": {"mag": [50 * x for x in m] * 9,
                                                  "grav": [x for x in g] * 9}})
        s = sap.read_cal("t.cal", text)
        ang = s.uncalibrated()[0]
        assert ang[0] % 360 == pytest.approx(az, abs=1e-3)
        assert ang[1] == pytest.approx(cl, abs=1e-3)
    # the laser tilted up by 30 degrees: gravity gains a component along -y
    t = np.radians(30)
    text = json.dumps({"shots": {"mag": [0, 50.0, 0] * 9,
                                 "grav": [0, -np.sin(t), np.cos(t)] * 9}})
    assert sap.read_cal("t.cal", text).uncalibrated()[0, 1] == pytest.approx(30, abs=1e-3)


def test_npz_equals_the_published_conversion() -> None:
    """SOURCE.md's conversion of the .npz sets (made by the shared data's authors, not here)."""
    for name in ("pu", "pufine", "will2", "will4"):
        s = load(NPZ / f"{name}.npz")
        ref = np.loadtxt(NPZ / f"{name}.csv", delimiter=",", skiprows=1, dtype=np.int64)
        np.testing.assert_array_equal(s.raw, ref[:, :6])
        np.testing.assert_array_equal(s.groups, ref[:, 6])
    k = load(NPZ / "pu.npz").meta["sap:mag_counts_per_uT"]
    assert k == pytest.approx(179.4, abs=0.05)  # as SOURCE.md gives it


def test_sap6_reads_the_cfg_beside_it(tmp_path: Path) -> None:
    shutil.copy(SAP6 / "BB.json", tmp_path / "BB.json")
    alone = load(tmp_path / "BB.json")  # SAP6's usual axes, said
    assert alone.warnings and alone.meta["sap:mag_axes"] == "+X+Y-Z"
    shutil.copy(SAP6 / "BB.cfg", tmp_path / "BB.cfg")
    s = load(tmp_path / "BB.json")
    assert s.warnings == ()
    assert (s.meta["sap:mag_axes"], s.meta["sap:grav_axes"]) == ("+X+Y-Z", "-Y-X+Z")
    np.testing.assert_array_equal(s.raw, alone.raw)
    # another device's .cfg: its maps apply (here the raw axes as the device's)
    cfg = json.loads((SAP6 / "BB.cfg").read_text())
    cfg["mag_axes"] = cfg["grav_axes"] = "+X+Y+Z"
    (tmp_path / "BB.cfg").write_text(json.dumps(cfg))
    other = load(tmp_path / "BB.json")
    assert other.meta["sap:grav_axes"] == "+X+Y+Z"
    np.testing.assert_array_equal(other.raw[:, 2], s.raw[:, 2])  # z stays; x and y swap
    np.testing.assert_array_equal(other.raw[:, 0], s.raw[:, 1])
    np.testing.assert_array_equal(other.raw[:, 5], -s.raw[:, 5])
    cfg["grav_axes"] = "+X+X+Z"
    (tmp_path / "BB.cfg").write_text(json.dumps(cfg))
    with pytest.raises(ParseError, match="grav_axes"):
        load(tmp_path / "BB.json")
    # bytes have no folder: no .cfg, and the warning says so
    assert load((SAP6 / "BB.json").read_bytes(), name="BB.json").warnings


def test_sap6_round_trip(tmp_path: Path) -> None:
    a = load(SAP6 / "BB.json")
    shutil.copy(SAP6 / "BB.cfg", tmp_path / "out.cfg")
    assert save(a, tmp_path / "out.json", format="sap6") == ()
    b = load(tmp_path / "out.json", format="sap6")
    assert np.abs(b.raw - a.raw).max() <= 1  # the field's scale is recomputed from the file
    np.testing.assert_array_equal(b.groups, a.groups)
    orig = json.loads((SAP6 / "BB.json").read_text())
    back = json.loads((tmp_path / "out.json").read_text())
    np.testing.assert_allclose(back["mag"], orig["mag"], atol=2e-3)  # half a count of µT
    np.testing.assert_allclose(back["grav"], orig["grav"], atol=4e-4)  # half a count of m/s²


def test_cal_round_trip_keeps_name_and_conf(tmp_path: Path) -> None:
    a = load(CAL / "ab.json")
    assert a.meta["name"] == "Angry Badger" and "calib" in a.meta["sap:conf"]
    p = tmp_path / "ab.cal"
    assert format_for(p) == "sap5-cal"
    save(a, p)
    b = load(p)
    assert np.abs(b.raw - a.raw).max() <= 1
    assert b.meta["name"] == "Angry Badger"
    orig = json.loads((CAL / "ab.json").read_text())
    back = json.loads(p.read_text())
    assert back["conf"] == orig["conf"] and back["firmware"] == orig["firmware"]
    np.testing.assert_allclose(back["shots"]["mag"], orig["shots"]["mag"][:72], atol=5e-3)


def test_shots_from_elsewhere_round_trip_through_sap(tmp_path: Path) -> None:
    a = load(DATA / "real/distox2-a.csv")
    for fmt, name in (("sap6", "x.json"), ("sap5-cal", "x.cal")):
        save(a, tmp_path / name, format=fmt)
        b = load(tmp_path / name, format=fmt)
        assert np.abs(b.raw[:, :3] - a.raw[:, :3]).max() <= 1, fmt
        # the field comes back scaled to a mean magnitude of 16000 counts, its directions kept
        k = 16000 / np.linalg.norm(a.raw_f64[:, 3:], axis=1).mean()
        assert np.abs(b.raw[:, 3:] - a.raw[:, 3:] * k).max() <= 1, fmt
        # distox2-a's groups of four are not SAP's layout: the file holds them (issue 21 item 9)
        np.testing.assert_array_equal(b.groups, a.groups)
        assert b.warnings == () or fmt == "sap6"  # (no .cfg beside x.json)


def test_deleted_shots_are_left_out_and_said(tmp_path: Path) -> None:
    a = load(CAL / "ab.json")
    a = a.replace(status=[1] + [0] * 23)
    text, notes = distoxcal.io.dumps(a, "sap5-cal")
    assert notes == ("1 deleted shots left out: SAP5's .cal cannot mark them",)
    b = sap.read_cal("x.cal", text)
    # 23 shots are not SAP's layout: their groups are written, and read back
    assert len(b) == 23 and b.warnings == ()
    np.testing.assert_array_equal(b.groups, a.groups[1:])
    bad = json.loads(text)
    bad["groups"] = bad["groups"][:-1]
    with pytest.raises(ParseError, match="expected a list of 23 groups") as e:
        sap.read_cal("x.cal", json.dumps(bad))
    assert e.value.field == "groups"


@pytest.mark.parametrize(("text", "field", "says"), [
    ('{"mag": [[1, 2, 3]], "grav": [[1, 2]]}', "grav", "not three numbers"),
    ('{"mag": [[1, 2, 3]], "grav": [[1, 2, 3], [1, 2, 3]]}', "mag", "1 magnetic readings"),
    ('{"mag": [[1, 2, "x"]], "grav": [[1, 2, 3]]}', "mag", "not a number"),
    ('{"mag": [[1, 2, Infinity]], "grav": [[1, 2, 3]]}', "mag", "not finite"),
    ('{"mag": [[0, 0, 0]], "grav": [[0, 0, 9.8]]}', "mag", "all zero"),
    ('{"mag": [[1, 2, 3]], "grav": [[1e9, 0, 0]]}', "grav/mag", "16-bit range"),
])
def test_sap6_errors(text: str, field: str, says: str) -> None:
    with pytest.raises(ParseError) as e:
        sap.read_sap6("f.json", text)
    assert e.value.field == field and says in str(e.value) and "f.json" in str(e.value)


def test_cal_padding_only_at_the_end() -> None:
    ok = json.dumps({"shots": {"mag": [1.0, 2.0, 3.0, None, None, None, None],
                               "grav": [0, 0, 1.0, float("nan"), 0, 0]}})
    assert len(sap.read_cal("f.cal", ok)) == 1
    gap = json.dumps({"shots": {"mag": [None, None, None, 1.0, 2.0, 3.0],
                                "grav": [0, 0, 1.0, 0, 0, 1.0]}})
    with pytest.raises(ParseError, match="reading 1 is incomplete"):
        sap.read_cal("f.cal", gap)


def test_npz_is_not_unpickled(tmp_path: Path) -> None:
    p = tmp_path / "evil.npz"
    np.savez(p, m=np.array([object()], dtype=object), g=np.zeros(3))
    with pytest.raises(ParseError) as e:
        load(p)
    assert e.value.path == str(p)
    p2 = tmp_path / "short.npz"
    np.savez(p2, m=np.ones((2, 2)), g=np.ones((2, 2)))
    with pytest.raises(ParseError, match="shape"):
        load(p2)


def test_formats_listed() -> None:
    assert {"sap6", "sap5-cal", "sap5-npz"} <= set(FORMATS)
    assert FORMATS["sap5-npz"].write is None and FORMATS["sap5-npz"].binary
    assert isinstance(load(NPZ / "will2.npz"), Shots)


@pytest.mark.parametrize("name", ["BB", "CF", "FG", "HC", "IB", "JG"])
def test_sap6_dip_matches_the_devices_own(name: str) -> None:
    """A known direction from outside: each SAP6 calibrated itself and stored the dip it found
    (``dip_avg`` in its .cfg). distoxcal's calibration of the same shots, read through the axis
    maps and the rotation, finds the same dip within 0.3 degrees; a mirrored or upside-down
    frame would not (an upside-down G gives the dip's opposite)."""
    s = load(SAP6 / f"{name}.json")
    r = distoxcal.calibrate(s, algorithm="linear", crossval=False)
    own = json.loads((SAP6 / f"{name}.cfg").read_text())["calib"]["dip_avg"]
    assert r.converged
    assert r.figures.dip_deg == pytest.approx(own, abs=0.3)


def test_an_npz_under_another_name_is_found() -> None:
    """The text formats come first for a .csv or an unknown suffix; bytes that are not text go on
    to the binary formats instead of stopping at 'not a UTF-8 text file'."""
    data = (NPZ / "pu.npz").read_bytes()
    for name in ("upload", "pu.csv", "pu.bin"):
        np.testing.assert_array_equal(load(data, name=name).raw, load(NPZ / "pu.npz").raw)
    with pytest.raises(ParseError, match="not a UTF-8 text file"):
        load(b"\xff\xfe" + data[4:], name="x.csv")
    with pytest.raises(ParseError, match="not a UTF-8 text file"):
        load(data, name="pu.csv", format="csv")


def test_sap5_devices_agree_on_the_dip() -> None:
    """Seven SAP5 devices calibrated at one place (SAP5's sample data) and the pu test set find
    the same dip, about 66.6 degrees, as they must if the rotation and G's sign are right; an
    upside-down G would give the dip's opposite, a mirrored frame something else."""
    dips = []
    for name in ("ai", "bi", "ee", "fb", "hj", "hj2", "jd"):
        r = distoxcal.calibrate(load(CAL / f"{name}.json"), algorithm="linear", crossval=False)
        assert r.converged, name
        dips.append(r.figures.dip_deg)
    assert max(dips) - min(dips) < 0.2
    r = distoxcal.calibrate(load(NPZ / "pu.npz"), algorithm="linear", crossval=False)
    assert r.figures.dip_deg == pytest.approx(float(np.mean(dips)), abs=0.3)
    assert 66 < np.mean(dips) < 67.5


@pytest.mark.parametrize("name", ["sap6-crlf.json", "sap6-tabs.json"])
def test_sap6_with_crlf_or_tabs_is_recognised(name: str) -> None:
    """IB.json pretty-printed with CRLF line ends or tab indents (issue 21 item 10) is SAP6's
    JSON without --format, the same shots as the file itself."""
    from ..conftest import DATA

    s = load(DATA / "repro" / name)
    assert s.warnings and "no " in s.warnings[0] and ".cfg beside the file" in s.warnings[0]
    np.testing.assert_array_equal(s.raw, load(SAP6 / "IB.json").raw)
