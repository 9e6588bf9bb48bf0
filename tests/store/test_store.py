"""The store through its Python API: names, shots, recoverable delete, grouping, results."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.errors import OptionError, ParseError
from distoxcal.shots import Shots
from distoxcal.store import (
    AmbiguousNameError,
    DuplicateNameError,
    NotEmptyError,
    NotFoundError,
    Store,
    StoreInputError,
)
from distoxcal.workflow import compute

from ..conftest import DATA, read_json

A = DATA / "real/distox2-a.csv"


@pytest.fixture
def st(tmp_path: Path) -> Store:
    s = Store(tmp_path / "s.sqlite")
    s.add_instrument("X310-1", family="x310", address="00:13:43:0B:2A:1F")
    yield s  # type: ignore[misc]
    s.close()


def dump(st: Store) -> list[str]:
    return st.dump()


def compare(r: Any, ref: dict[str, Any]) -> None:
    """TopoDroid's reference figures, within the engine issue's tolerances."""
    assert abs(r.iterations - ref["iterations"]) <= 1
    for k in ("aG", "bG", "aM", "bM", "nL"):
        np.testing.assert_allclose(getattr(r.coefficients, k), ref[k], atol=1e-4, rtol=0, err_msg=k)
    for k in ("delta_deg", "delta_stddev_deg", "max_error_deg", "delta_bh"):
        assert getattr(r.figures, k) == pytest.approx(ref[k], abs=1e-3), k
    np.testing.assert_allclose(r.figures.shot_errors_deg, ref["shot_errors_deg"], atol=1e-3, rtol=0)


def test_instrument_names_are_unique_ignoring_case(st: Store) -> None:
    assert st.instrument("x310-1").family == "x310"
    with pytest.raises(DuplicateNameError):
        st.add_instrument("X310-1".lower())
    with pytest.raises(OptionError) as ei:
        st.add_instrument("y", family="theodolite")
    assert ei.value.option == "family"
    st.add_instrument("other")
    with pytest.raises(DuplicateNameError):
        st.rename_instrument("other", "x310-1")
    assert st.rename_instrument("x310-1", "X310-ONE").name == "X310-ONE"  # case change alone
    with pytest.raises(NotFoundError):
        st.instrument("nope")


def test_instrument_with_calibrations_is_deleted_only_by_force(st: Store) -> None:
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    with pytest.raises(NotEmptyError):
        st.delete_instrument("X310-1")
    assert st.delete_instrument("X310-1", force=True) == 1
    assert st.calibrations() == []
    assert st._db.conn.execute("SELECT count(*) FROM shots").fetchone()[0] == 0


def test_calibration_names_unique_per_instrument_and_ambiguity(st: Store) -> None:
    st.add_instrument("cavway", family="Cavway")
    st.new_calibration("Jan", instrument="X310-1")
    with pytest.raises(DuplicateNameError):
        st.new_calibration("JAN", instrument="x310-1")
    st.new_calibration("jan", instrument="cavway")  # same name, other instrument: fine
    with pytest.raises(AmbiguousNameError) as ei:
        st.calibration("jan")
    assert ei.value.instruments == ("cavway", "X310-1")
    assert st.calibration("jan", instrument="cavway").instrument == "cavway"
    with pytest.raises(NotFoundError):
        st.calibration("feb")
    with pytest.raises(NotFoundError):
        st.calibration("jan", instrument="nope")
    st.rename_calibration("jan", "Feb", instrument="cavway")
    assert st.calibration("feb").instrument == "cavway"
    st.new_calibration("mar", instrument="cavway")
    with pytest.raises(DuplicateNameError):
        st.rename_calibration("mar", "FEB", instrument="cavway")


@pytest.mark.parametrize(("kw", "option"), [
    ({"algorithm": "cubic"}, "algorithm"), ({"sensors": 3}, "sensors"),
    ({"settings": {"groups": "pairs"}}, "groups"), ({"settings": {"eps": -1}}, "eps"),
    ({"settings": {"colour": 1}}, "settings"),
])
def test_new_calibration_options_checked_up_front(st: Store, kw: dict[str, Any],
                                                  option: str) -> None:
    with pytest.raises(OptionError) as ei:
        st.new_calibration("x", instrument="X310-1", **kw)
    assert ei.value.option == option
    assert st.calibrations() == []


def test_import_keeps_every_shot_and_reads_back(st: Store) -> None:
    s = distoxcal.load(DATA / "formats/topodroid-export.csv")
    cal = st.import_shots(s)
    assert (cal.name, cal.instrument, cal.n_shots, cal.n_deleted) == ("DX2A", "X310-1", 56, 1)
    # TopoDroid writes 2026.11.20: the store keeps the day as ISO (issue 21 item 11)
    assert cal.date == "2026-11-20" and cal.comment == "written from the format description"
    assert cal.algorithm == "linear"
    t = st.shots("dx2a")
    np.testing.assert_array_equal(t.shots.raw, s.raw)
    np.testing.assert_array_equal(t.shots.groups, s.groups)
    np.testing.assert_array_equal(t.shots.status, s.status)
    assert t.seq.tolist() == list(range(1, 57))
    assert len(st.shots("dx2a", deleted=False)) == 55


def test_import_two_sensor_sets(st: Store) -> None:
    s = distoxcal.load(DATA / "synthetic/two-sensors/calib.csv")
    # the instrument is made
    cal = st.import_shots(s, name="cw", instrument="cavway", create_instrument=True)
    assert cal.sensors == 2 and st.instrument("cavway").family == "cavway"
    t = st.shots(cal)
    assert t.shots.raw2 is not None and s.raw2 is not None
    np.testing.assert_array_equal(t.shots.raw2, s.raw2)
    with pytest.raises(StoreInputError, match="sensor set"):
        st.add_shots(cal, distoxcal.load(A))


def test_append_continues_the_numbers(st: Store) -> None:
    s = distoxcal.load(A)
    st.import_shots(s, name="jan", instrument="X310-1")
    with pytest.raises(DuplicateNameError):
        st.import_shots(s, name="jan", instrument="X310-1")
    with pytest.raises(OptionError, match="all 56 are in it"):  # the same file twice
        st.import_shots(s, name="JAN", instrument="X310-1", append=True)
    cal = st.import_shots(s, name="JAN", instrument="X310-1", append=True, force=True)
    assert cal.n_shots == 112
    assert st.shots(cal).seq.tolist() == list(range(1, 113))


def test_failed_import_changes_nothing(st: Store, monkeypatch: pytest.MonkeyPatch) -> None:
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    before = dump(st)
    big = distoxcal.load(A)
    calls = []

    def boom(done: int, total: int) -> None:
        calls.append(done)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        st.import_shots(Shots.from_arrays(np.tile(big.raw, (20, 1))), name="feb",
                        instrument="X310-1", progress=boom)
    assert calls == [500]
    assert dump(st) == before
    bad = Shots.from_arrays(np.full((3, 6), 0.5))
    with pytest.raises(OptionError):
        st.import_shots(bad, name="mar", instrument="X310-1")
    assert dump(st) == before


def test_bad_file_leaves_the_store_as_it_was(st: Store, tmp_path: Path) -> None:
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    before = dump(st)
    p = tmp_path / "bad.csv"
    lines = A.read_text().splitlines()
    lines[40] = lines[40].replace(",", ",x", 1)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ParseError) as ei:
        st.import_shots(distoxcal.load(p), name="bad", instrument="X310-1")
    assert (ei.value.path, ei.value.line, ei.value.field) == (str(p), 41, "gy")
    assert dump(st) == before


def test_delete_compute_undelete_compute_gives_the_reference_back(st: Store) -> None:
    ref = read_json(DATA / "reference/distox2-a.four.linear.json")
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    first = compute(st, "jan", algorithm="linear", groups="four")
    compare(first.results[0], ref)
    t0 = st.shots("jan")
    assert st.delete_shots("jan", [4, 18, 30]) == 3
    assert st.delete_shots("jan", [4]) == 0  # already deleted
    t1 = st.shots("jan")
    np.testing.assert_array_equal(t1.shots.raw, t0.shots.raw)  # a delete changes nothing else
    np.testing.assert_array_equal(t1.shots.groups, t0.shots.groups)
    mid = compute(st, "jan", algorithm="linear", groups="four")
    r = mid.results[0]
    assert np.isnan(r.figures.shot_errors_deg[[3, 17, 29]]).all()
    assert r.figures.delta_deg != pytest.approx(ref["delta_deg"], abs=1e-4)
    assert np.isnan(st.shots("jan").error_deg[[3, 17, 29]]).all()
    assert st.undelete_shots("jan", [4, 18, 30]) == 3
    last = compute(st, "jan", algorithm="linear", groups="four")
    compare(last.results[0], ref)
    assert last.coeff_hex == first.coeff_hex
    np.testing.assert_allclose(st.shots("jan").error_deg, ref["shot_errors_deg"], atol=1e-3)
    with pytest.raises(NotFoundError):
        st.delete_shots("jan", [57])


def test_results_reopen_equal_and_in_order(st: Store) -> None:
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    a = compute(st, "jan", algorithm="linear", groups="four")
    b = compute(st, "jan", algorithm="nonlinear", groups="first16", eps=1e-5,
                   max_iterations=150)
    direct = distoxcal.calibrate(distoxcal.load(A), algorithm="nonlinear", groups="first16",
                                 eps=1e-5, max_iterations=150)
    every = st.results("jan")
    assert [x.id for x in every] == [a.id, b.id]
    assert st.latest_result("jan").id == b.id  # type: ignore[union-attr]
    again = st.result(b.id)
    assert again.results[0] == direct  # the whole result, arrays included
    assert (again.algorithm, again.policy, again.eps, again.max_iterations) == \
        ("nonlinear", "first16", 1e-5, 150)
    assert again.figures["delta_deg"] == pytest.approx(direct.figures.delta_deg)
    assert again.block == direct.coefficients.block and len(again.block) == 52  # type: ignore[arg-type]
    assert again.shot_seqs == tuple(range(1, 57))
    assert st.result(a.id).results[0].algorithm == "linear"


def test_two_sensor_compute_stores_a_104_byte_block(st: Store) -> None:
    st.import_shots(distoxcal.load(DATA / "synthetic/two-sensors/calib.csv"), name="cw",
                    instrument="cavway", create_instrument=True)
    both = compute(st, "cw")
    assert len(both.block) == 104 and both.sensor_set is None  # type: ignore[arg-type]
    for k, r in enumerate(both.results, start=1):
        ref = read_json(DATA / f"reference/synthetic-two-sensors.set{k}.linear.json")
        np.testing.assert_allclose(r.coefficients.aM, ref["aM"], atol=1e-4)
        assert r.sensor_set == k and r.algorithm == "linear"
    one = compute(st, "cw", sensor_set=2)
    assert len(one.block) == 52 and one.block == both.block[52:]  # type: ignore[index,arg-type]
    with pytest.raises(OptionError):
        compute(st, "cw", sensor_set=3)


def test_stored_auto_is_calibrates_auto(st: Store) -> None:
    """Issue 10 finding 4: a stored ``auto`` computes what ``calibrate --algorithm auto`` does
    with the same instrument (it was TopoDroid's firmware rule: nonlinear on a new X310)."""
    shots = distoxcal.load(A)
    for inst, fw in (("new-x310", "2.5"), ("old-x310", "2.2")):
        st.add_instrument(inst, family="X310", firmware=fw)
        st.import_shots(shots, name="c", instrument=inst, algorithm="auto")
        stored = compute(st, "c", instrument=inst).results[0]
        direct = distoxcal.calibrate(shots, algorithm="auto", family="x310", firmware=fw)
        assert (stored.algorithm, stored.coefficients) == (direct.algorithm, direct.coefficients)
        assert stored.choice == direct.choice
    assert st.calibrate_options("new-x310") == {"family": "x310", "firmware": "2.5"}


def test_settings_are_the_defaults_of_compute(st: Store) -> None:
    cal = st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    st.update_calibration(cal, algorithm="linear", settings={"groups": "first16", "eps": 1e-5})
    r = compute(st, "jan")
    assert (r.policy, r.eps) == ("first16", 1e-5)
    with pytest.raises(OptionError):
        st.update_calibration(cal, colour="red")


def test_search_worst_first(st: Store) -> None:
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    r = compute(st, "jan", algorithm="linear", groups="four").results[0]
    st.regroup("jan", "four")
    found = st.search("jan", 1.0)
    errs = r.figures.shot_errors_deg
    want = sorted((i for i in range(56) if errs[i] >= 1.0), key=lambda i: -errs[i])
    assert [s for s, _, _ in found] == [i + 1 for i in want]
    assert [e for _, _, e in found] == sorted((e for _, _, e in found), reverse=True)
    assert st.search("jan", 0.0)[-1][2] == pytest.approx(np.nanmin(errs))
    st.delete_shots("jan", [found[0][0]])
    assert found[0][0] not in [s for s, _, _ in st.search("jan", 1.0)]


def test_regroup_from_a_shot_keeps_negative_groups(st: Store) -> None:
    cal = st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    st.set_groups(cal, {10: -1, 11: -2})
    st.delete_shots(cal, [12])
    st.set_groups(cal, {12: 99})
    st.set_groups(cal, {6: 7})
    st.regroup(cal, "four", start=6)
    g = st.shots(cal).shots.groups.tolist()
    assert g[:5] == [1, 1, 1, 1, 2]
    # shot 6 keeps 7 for itself and three more counted shots; 10 and 11 keep theirs, deleted
    # 12 keeps 99
    assert g[5:13] == [7, 7, 7, 7, -1, -2, 99, 8]
    st.regroup(cal, "four")  # from the beginning: TopoDroid's 2.2 overwrites negative groups
    g = st.shots(cal).shots.groups
    assert g[9] > 0 and g[10] > 0 and g[11] == 99
    assert st.reset_groups(cal) > 0
    g = st.shots(cal).shots.groups
    assert (g[np.arange(56) != 11] == 0).all() and g[11] == 99
    with pytest.raises(NotFoundError):
        st.regroup(cal, "four", start=99)
    with pytest.raises(OptionError):
        st.regroup(cal, "pairs")
