"""Random, truncated and mutated files fed to every parser: a clean ParseError or a correct
parse, never another exception, and never a partial write to the store.

The mutations are the damage files meet and what a hostile sender tries: cut lines, swapped
fields, noise, huge and long integers (past 64 bits, past Python's 4300 digits), deep nesting,
NUL, lone surrogates, non-finite numbers, and large files.
"""

from __future__ import annotations

import json
import math
import shutil
import sqlite3
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from distoxcal.errors import DistoxcalError, ParseError, UnknownFormatError
from distoxcal.io import FORMATS, load, topodroid_db
from distoxcal.shots import Shots
from distoxcal.store import Store

from ..conftest import DATA

SAMPLES = {
    "csv": DATA / "synthetic/two-sensors/calib.csv",
    "topodroid-csv": DATA / "formats/topodroid-export-two-sensors.csv",
    "topolinux": DATA / "real/distox1-c.topolinux.txt",
    "pockettopo": DATA / "formats/pockettopo-export.txt",
    "sexytopo": DATA / "formats/sexytopo-calibration.json",
    "sap6": DATA / "real/sap/SAP6/BB.json",
    "sap5-cal": DATA / "real/sap/cal_data/ab.json",
    "sap5-npz": DATA / "external/sap5-calibration-tests/pu.npz",
}
TEXT_FORMATS = [f for f in FORMATS if not FORMATS[f].binary]
BINARY_FORMATS = [f for f in FORMATS if FORMATS[f].binary]
TEXTS = {k: SAMPLES[k].read_text() for k in TEXT_FORMATS}
BYTES = {k: SAMPLES[k].read_bytes() for k in BINARY_FORMATS}
PATH = "fuzzed.file"


def test_every_format_has_a_sample() -> None:
    assert set(SAMPLES) == set(FORMATS)


def valid(s: Shots) -> None:
    """What every successful parse must give."""
    n = len(s)
    assert n > 0
    assert s.raw.shape == (n, 6) and s.raw.dtype.kind == "i"
    assert np.abs(s.raw).max() <= 32768
    if s.raw2 is not None:
        assert s.raw2.shape == (n, 6) and np.abs(s.raw2).max() <= 32768
    assert s.groups.shape == (n,) and set(np.unique(s.status)) <= {0, 1}


def parse(fmt: str, text: str) -> Shots | None:
    try:
        s = FORMATS[fmt].read(PATH, text)
    except ParseError as e:
        assert e.path == PATH
        assert PATH in str(e)
        if e.line is not None:
            assert 1 <= e.line <= max(1, text.count("\n") + 1)
        return None
    valid(s)
    return s


# Mutations of a valid file: the kinds of damage files meet, and what a hostile sender tries.
NOISE = st.sampled_from([
    "", " ", ",", "-", "#", "\n", "0x", "A", "99999", "-32769", "nan", "1e3", "\t", "{", "}", "[",
    "]", '"', ":", "\x00", "é", "0", "32768",
    "99999999999999999999", "-9223372036854775809", "1" * 5000, "-" + "9" * 4400,  # big integers
    "0x" + "f" * 30, "1e400", "-1e400", "Infinity", "NaN", "null", "true",  # numbers that are not
    "[" * 3000, "{\"a\":" * 2000, "[{" * 1500,  # deep nesting
    "\x00" * 5, "\ud800", "\udfff\ud800", "\ufeff", "\u2028", "\r",  # NUL, lone surrogates
])


@st.composite
def mutated(draw: st.DrawFn, text: str) -> str:
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.integers(0, 5))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == 0:  # replace a piece of a line
            ln = lines[i]
            a = draw(st.integers(0, len(ln)))
            b = draw(st.integers(a, min(len(ln), a + 8)))
            lines[i] = ln[:a] + draw(NOISE) + ln[b:]
        elif kind == 1:
            del lines[i]
            if not lines:
                lines = [""]
        elif kind == 2:
            lines.insert(i, lines[i])
        elif kind == 3:
            lines[i] = draw(st.text(max_size=30))
        elif kind == 4:
            toks = lines[i].split()
            if len(toks) > 1:
                j = draw(st.integers(0, len(toks) - 2))
                toks[j], toks[j + 1] = toks[j + 1], toks[j]
                lines[i] = " ".join(toks)
        else:
            lines.insert(i, draw(NOISE) * draw(st.integers(1, 3)))
    return "\n".join(lines)


@pytest.mark.parametrize("fmt", TEXT_FORMATS)
@given(data=st.data())
def test_random_text(fmt: str, data: st.DataObject) -> None:
    parse(fmt, data.draw(st.text(max_size=400)))


@pytest.mark.parametrize("fmt", TEXT_FORMATS)
@given(data=st.data())
def test_truncated(fmt: str, data: st.DataObject) -> None:
    text = TEXTS[fmt]
    k = data.draw(st.integers(0, len(text)))
    s = parse(fmt, text[:k])
    if s is not None:  # a cut file parses only to a prefix of the shots
        full = FORMATS[fmt].read(PATH, text)
        assert len(s) <= len(full)
        np.testing.assert_array_equal(s.raw[:len(s) - 1], full.raw[:len(s) - 1])


@pytest.mark.parametrize("fmt", TEXT_FORMATS)
@given(data=st.data())
def test_mutated(fmt: str, data: st.DataObject) -> None:
    parse(fmt, data.draw(mutated(TEXTS[fmt])))


def large(fmt: str, size: int = 1_000_000) -> str:
    """The sample's shots repeated to about ``size`` characters."""
    text = TEXTS[fmt]
    reps = size // len(text) + 1
    if fmt == "sexytopo":
        body = text.strip()[1:-1].strip()
        return "[" + ",\n".join([body] * reps) + "]\n"
    if fmt in ("sap6", "sap5-cal"):
        obj = json.loads(text)
        if fmt == "sap6":
            return json.dumps({"mag": obj["mag"] * reps, "grav": obj["grav"] * reps}, indent=1)
        obj["shots"] = {k: [x for x in v if x == x][:72] * reps for k, v in obj["shots"].items()}
        return json.dumps(obj, indent=1)
    lines = text.split("\n")
    first = next(i for i, ln in enumerate(lines) if i > 0 and ln.strip() and not ln.startswith("#"))
    body = [ln for ln in lines[first:] if ln.strip() and not ln.startswith("#")]
    return "\n".join(lines[:first] + body * reps) + "\n"


@pytest.mark.parametrize("fmt", TEXT_FORMATS)
def test_large_files(fmt: str) -> None:
    """About 1 MB of shots reads whole; a bad value far down, or a field of 1 MB, is a
    ParseError naming its line (the readers are linear: see BENCHMARKS.md)."""
    big = large(fmt)
    s = parse(fmt, big)
    assert s is not None and len(s) > 2000
    k = big.count("\n") * 3 // 4  # a line far down
    lines = big.split("\n")
    for bad in (" x", ",7" + "7" * 1_000_000):
        with pytest.raises(ParseError) as e:
            FORMATS[fmt].read(PATH, "\n".join([*lines[:k], lines[k] + bad, *lines[k + 1:]]))
        if bad == " x" or fmt not in ("sap6", "sap5-cal"):
            assert e.value.line == k + 1, (fmt, e.value.line, k + 1)
        assert len(str(e.value)) < 400


@pytest.mark.parametrize("fmt", BINARY_FORMATS)
@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.integers(0, 2000), st.integers(0, 255)), max_size=20),
       cut=st.integers(0, 2000))
def test_damaged_binary(fmt: str, edits: list[tuple[int, int]], cut: int) -> None:
    b = bytearray(BYTES[fmt])
    for pos, val in edits:
        if pos < len(b):
            b[pos] = val
    data = bytes(b[:cut] if cut < len(b) and edits else b)
    try:
        s = FORMATS[fmt].read(PATH, data)
    except ParseError as e:
        assert e.path == PATH
        return
    valid(s)


@settings(suppress_health_check=[HealthCheck.too_slow], max_examples=40)
@given(data=st.data())
def test_load_guessing_the_format(data: st.DataObject) -> None:
    fmt = data.draw(st.sampled_from(TEXT_FORMATS))
    text = data.draw(mutated(TEXTS[fmt]))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / ("x" + FORMATS[fmt].suffixes[0])
        p.write_bytes(text.encode("utf-8", errors="surrogatepass"))
        try:
            valid(load(p))
        except (ParseError, UnknownFormatError) as e:
            assert str(p) in str(e)


@settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_no_partial_write(data: st.DataObject) -> None:
    """Importing a damaged file either stores all its shots or changes nothing."""
    fmt = data.draw(st.sampled_from(TEXT_FORMATS))
    text = data.draw(mutated(TEXTS[fmt]))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "in.txt"
        p.write_text(text, encoding="utf-8", errors="surrogatepass")
        with Store(Path(d) / "s.sqlite") as s:
            s.add_instrument("I")
            before = s.dump()
            try:
                shots = load(p, format=fmt)
            except ParseError:
                assert s.dump() == before
                return
            cal = s.import_shots(shots, name="x", instrument="I")
            assert cal.n_shots == len(shots)
            np.testing.assert_array_equal(s.shots(cal).shots.raw, shots.raw)


# -- TopoDroid's database ----------------------------------------------------------------------
DB_BYTES = (DATA / "formats/topodroid-device10.sqlite").read_bytes()


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(DB_BYTES) - 1), st.integers(0, 255)),
                min_size=1, max_size=40), st.booleans())
def test_damaged_topodroid_database(edits: list[tuple[int, int]], cut: bool) -> None:
    b = bytearray(DB_BYTES)
    for pos, val in edits:
        b[pos] = val
    if cut:
        b = b[:edits[0][0]]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "device10.sqlite"
        p.write_bytes(bytes(b))
        try:
            td = topodroid_db.read(p)
        except ParseError as e:
            assert e.path == str(p)
            return
        for c in td.calibrations:
            valid(c.shots) if len(c.shots) else None
            assert c.block is None or len(c.block) in (52, 104)
        with Store(Path(d) / "s.sqlite") as s:
            before = s.dump()
            try:
                s.import_topodroid(p)
            except DistoxcalError:  # refused cleanly (a name the store does not take): no trace
                assert s.dump() == before
            except Exception:
                assert s.dump() == before
                raise


@settings(max_examples=40)
@given(st.sampled_from(["id", "name", "coeff", "algo", "sensors", "dip", "grp", "gx", "mzt",
                        "status", "time", "error"]),
       st.one_of(st.none(), st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True),
                 st.text(max_size=10), st.binary(max_size=120),
                 st.sampled_from(["9" * 5000, "9" * 4999 + "x", "1e400", "Infinity", "\x00",
                                  float("inf"), -float("inf"), 2**63 - 1])))
def test_odd_values_in_topodroid_columns(col: str, value: object) -> None:
    """Any value SQLite can hold in any column: read cleanly or a ParseError naming it."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "device10.sqlite"
        shutil.copy(DATA / "formats/topodroid-device10.sqlite", p)
        conn = sqlite3.connect(p)
        table = "calibs" if col in ("id", "name", "coeff", "algo", "sensors", "dip") else "gms"
        where = "id = 1" if table == "calibs" else "calibId = 1 AND id = 3"
        conn.execute(f"UPDATE {table} SET {col} = ? WHERE {where}", (value,))
        conn.commit()
        conn.close()
        try:
            td = topodroid_db.read(p)
        except ParseError as e:
            assert e.path == str(p)
            return
        for c in td.calibrations:
            if len(c.shots):
                valid(c.shots)
            for v in (c.error, c.max_error, c.stddev, c.delta_bh, c.dip, c.roll):
                assert not math.isinf(v)
            assert not np.isinf(c.errors_rad).any() and not np.isinf(c.times).any()
        # what was read imports, or is refused cleanly, and the store's JSON is strict JSON
        with Store(Path(d) / "s.sqlite") as st_:
            try:
                st_.import_topodroid(p)
            except DistoxcalError:
                return
            for cal in st_.calibrations():
                json.dumps(st_.calibration_dict(cal.id), allow_nan=False)
                json.dumps(st_.shots(cal.id).to_dict(), allow_nan=False)


def _npy_header(shape: tuple[int, ...], descr: str, fortran: bool) -> bytes:
    d = f"{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape!r}, }}"
    h = d + " " * (64 - (len(d) + 11) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h.encode()


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(members=st.lists(st.tuples(
    st.sampled_from(["m.npy", "g.npy", "m", "g", "x.npy", "../m.npy"]),
    st.lists(st.sampled_from([0, 1, 3, 24, 2**20, 10**12, 2**62]), min_size=0, max_size=3),
    st.sampled_from(["<f8", ">f4", "<i2", "|O", "<c16", "|b1", "<U3", "|V8"]),
    st.booleans(), st.integers(0, 300), st.sampled_from(["npy", "pickle", "junk"])),
    max_size=5, unique_by=lambda t: t[0]), compress=st.booleans())
def test_hostile_npz(members: list[tuple[str, list[int], str, bool, int, str]],
                     compress: bool) -> None:
    """.npz archives with members of any header (shapes up to 2^62, objects, strings), of
    pickles and of junk (issue 21 item 4): a ParseError or a valid parse, and never more
    inflated than the member's declared size allows."""
    import io
    import pickle
    import zipfile

    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED) as z:
        for name, shape, descr, fortran, n, kind in members:
            body = {"npy": _npy_header(tuple(shape), descr, fortran) + bytes(8 * n),
                    "pickle": pickle.dumps([1.0, 2.0, 3.0]), "junk": bytes(range(n % 256))}[kind]
            z.writestr(name, body)
    try:
        s = FORMATS["sap5-npz"].read(PATH, b.getvalue())
    except ParseError as e:
        assert e.path == PATH
        return
    valid(s)
