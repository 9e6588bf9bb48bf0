"""Write then read gives back every field each format carries (``Format.carries``)."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import distoxcal
from distoxcal.errors import DistoxcalWarning, OptionError
from distoxcal.grouping import runs
from distoxcal.io import FORMATS, Format, load, save
from distoxcal.shots import Shots
from distoxcal.store import Store

from ..conftest import DATA

CATALOGUE = [
    DATA / "real/distox2-a.csv",
    DATA / "real/distox1-c.csv",
    DATA / "real/distox1-c.topolinux.txt",
    DATA / "synthetic/two-sensors/calib.csv",
    DATA / "formats/topodroid-export.csv",
    DATA / "formats/topodroid-export-two-sensors.csv",
    DATA / "formats/pockettopo-export.txt",
    DATA / "formats/sexytopo-calibration.json",
]
META = ("name", "date", "device", "comment")
WRITABLE = [f for f, spec in FORMATS.items() if spec.write is not None]
EXACT = [f for f in WRITABLE if "raw" in FORMATS[f].carries]
"""The formats that keep counts as counts (SAP's keep physical units: see tests/io/test_sap.py)."""


def written(shots: Shots, spec: Format) -> np.ndarray:
    """Indices of the shots a format writes: those it cannot mark are left out."""
    keep = np.ones(len(shots), dtype=bool)
    if "status" not in spec.carries:
        keep &= shots.status == 0
    if "group_runs" in spec.carries:
        keep &= shots.groups > 0
    return np.flatnonzero(keep)


def canonical_runs(groups: np.ndarray) -> list[list[int]]:
    return runs(groups, np.ones(len(groups), dtype=bool))


def words(raw: np.ndarray) -> np.ndarray:
    return np.asarray(raw, dtype=np.int64) & 0xFFFF


def check(a: Shots, b: Shots, spec: Format, *, meta: bool = True) -> None:
    """``b`` (read back) holds what ``spec`` carries of ``a``."""
    keep = written(a, spec)
    assert len(b) == len(keep), spec.name
    if "raw" in spec.carries:
        # -32768 and +32768 are the same 16-bit word
        np.testing.assert_array_equal(words(b.raw), words(a.raw[keep]))
    if "raw_scaled" in spec.carries:  # G within a count, M too once scaled to 16000 on average
        ra = a.raw_f64[keep]
        assert np.abs(b.raw[:, :3] - ra[:, :3]).max() <= 1
        k = 16000 / np.linalg.norm(ra[:, 3:], axis=1).mean()
        assert np.abs(b.raw[:, 3:] - ra[:, 3:] * k).max() <= 1
    if "raw2" in spec.carries and a.raw2 is not None:
        assert b.raw2 is not None
        np.testing.assert_array_equal(words(b.raw2), words(a.raw2[keep]))
    g = a.groups[keep]
    if "groups" in spec.carries:
        np.testing.assert_array_equal(b.groups, g)
    elif "positive_groups" in spec.carries:
        np.testing.assert_array_equal(b.groups, np.where(g > 0, g, 0))
    elif "group_runs" in spec.carries:
        assert canonical_runs(b.groups) == canonical_runs(g)
    if "status" in spec.carries:
        np.testing.assert_array_equal(b.status, a.status[keep])
    for k in META if meta else ():
        if k in spec.carries and k in a.meta:
            assert b.meta[k] == a.meta[k], k


def write_read(shots: Shots, d: Path, fmt: str) -> Shots:
    p = d / f"out.{fmt}"
    kept = len(written(shots, FORMATS[fmt]))
    if not kept:  # nothing the format could hold: refused, and no file made
        with pytest.raises(OptionError):
            save(shots, p, format=fmt)
        assert not p.exists()
        return shots
    dropped = kept < len(shots)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said as data, not as a warning
        notes = save(shots, p, format=fmt)
    left_out = [n for n in notes if "left out" in n]
    assert bool(left_out) == dropped  # leaving shots out is said, never silent
    if dropped:
        assert str(len(shots) - kept) in left_out[0]
    # the rest names what the fit needs and the format cannot carry (issue 21 item 9)
    second = [n for n in notes if "the second set is lost" in n]
    assert bool(second) == (shots.raw2 is not None and "raw2" not in FORMATS[fmt].carries)
    others = set(notes) - set(left_out) - set(second)
    assert all("cannot carry the groups" in n for n in others), notes
    if {"groups", "positive_groups"} & FORMATS[fmt].carries:
        assert not others
    return load(p, format=fmt)


@pytest.mark.parametrize("src", CATALOGUE, ids=lambda p: p.name)
@pytest.mark.parametrize("fmt", WRITABLE)
def test_catalogue_round_trip(src: Path, fmt: str, tmp_path: Path) -> None:
    a = load(src)
    b = write_read(a, tmp_path, fmt)
    if b is not a:
        check(a, b, FORMATS[fmt])


def test_every_format_says_what_it_carries() -> None:
    for spec in FORMATS.values():
        assert ("raw" in spec.carries) != ("raw_scaled" in spec.carries)
        assert spec.carries <= {"raw", "raw_scaled", "raw2", "groups", "positive_groups",
                                "group_runs", "layout_groups", "status", *META}


def test_written_files_are_recognised(tmp_path: Path) -> None:
    """A file each format writes is read back by load() without naming the format."""
    a = load(DATA / "formats/topodroid-export.csv")
    for fmt in WRITABLE:
        spec = FORMATS[fmt]
        p = tmp_path / f"x{spec.suffixes[0]}"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DistoxcalWarning)
            save(a, p, format=fmt)
        b = load(p)
        check(a, b, spec)


raw_counts = st.integers(-32768, 32768)
meta_text = st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), min_size=1,
                    max_size=20).filter(lambda s: s == s.strip())


@given(st.lists(st.tuples(*[raw_counts] * 6, st.integers(-3, 30), st.sampled_from([0, 0, 1])),
                min_size=1, max_size=30),
       st.booleans(), meta_text, meta_text)
def test_round_trip_property(rows: list[tuple[int, ...]], two: bool, name: str,
                             comment: str) -> None:
    arr = np.array(rows, dtype=np.int64)
    shots = Shots.from_arrays(arr[:, :6], groups=arr[:, 6], status=arr[:, 7],
                              raw2=arr[::-1, :6].copy() if two else None,
                              meta={"name": name, "comment": comment, "date": "2026.01.02",
                                    "device": "00:11:22:33:44:55"})
    with tempfile.TemporaryDirectory() as d:
        for fmt in EXACT:
            spec = FORMATS[fmt]
            b = write_read(shots, Path(d), fmt)
            if b is not shots:
                check(shots, b, spec)


@pytest.mark.parametrize("fmt", WRITABLE)
def test_store_export_then_import(fmt: str, tmp_path: Path) -> None:
    """Through the store: export a calibration, import the file, compare the shots."""
    from distoxcal.cli.main import main

    db = tmp_path / "s.sqlite"
    src = DATA / "formats/topodroid-export.csv"
    assert main(["--db", str(db), "calib", "import", "--add-instrument",
                 str(src), "--instrument", "dx"]) == 0
    out = tmp_path / f"out{FORMATS[fmt].suffixes[0]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DistoxcalWarning)
        assert main(["--db", str(db), "calib", "export", "DX2A", str(out), "--format", fmt]) == 0
    assert main(["--db", str(db), "calib", "import", "--add-instrument",
                 str(out), "--format", fmt, "--name",
                 "back", "--instrument", "dx"]) == 0
    with Store(db) as s:
        a, b = s.shots("DX2A").shots, s.shots("back").shots
        check(a, b, FORMATS[fmt], meta=False)
        if fmt == "topodroid-csv":
            assert s.calibration("back").comment == s.calibration("DX2A").comment
    assert distoxcal.load(out, format=fmt) is not None
