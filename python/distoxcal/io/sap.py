"""The Shetland Attack Pony's calibration files (SAP5 and SAP6, by Phil Underwood).

Three formats, all of them readings in physical units in SAP's own frame:

- **SAP6** (``sap6``), mag_cal's JSON: ``{"mag": [[x, y, z], ...], "grav": [[x, y, z], ...]}``,
  the magnetometer in µT and the accelerometer in m/s², each in its sensor's own axes. The
  device's ``.cfg`` beside the file (same name, suffix ``.cfg``) says how each sensor's axes sit
  in the device: ``"mag_axes": "+X+Y-Z"``, ``"grav_axes": "-Y-X+Z"`` (device axis ``i`` is the
  signed raw axis written at place ``i``). Without a ``.cfg`` SAP6's usual axes are taken (the
  ones above, which every SAP6 here has; taking the raw axes as the device's would mirror both
  sensors alike, which no calibration can see), and ``Shots.warnings`` says so.
- **SAP5's ``.cal``** (``sap5-cal``): ``{"name", "firmware", "shots": {"mag": [...], "grav":
  [...]}, "conf"}``, flat lists of x, y, z triples in device axes, µT and g, padded at the end with
  NaN or null (the padding is dropped). ``name`` becomes the shots' name; ``conf`` (the device's
  own calibration) is kept in ``meta["sap:conf"]`` and written back.
- **SAP5's ``.npz``** test sets (``sap5-npz``): NumPy arrays ``m`` (µT) and ``g`` (g), of shape
  (3, n) or flat triples, in device axes, read with ``allow_pickle=False``. Read only.

SAP's device frame has the laser along +Y. The DistoX frame has it along +X, and the readings are
turned into it by the proper rotation ``(X, Y, Z) = (y, -x, z)``, the same for both sensors, so
that neither sensor's frame is mirrored. Units become counts as the shared data's conversions of
SAP5's test sets do: gravity at 16000 counts per g, and the magnetic field scaled so that its mean
magnitude in the file is 16000 counts (the scale, counts per µT, is kept in
``meta["sap:mag_counts_per_uT"]``; the calibrated directions do not depend on it).

SAP's calibration takes 24 shots: 8 in scattered directions, then two targets shot at 8 rolls
each. A file of 8 + 8k shots reads with the first 8 in groups of their own (1 to 8) and each run
of 8 after them as one group; any other count reads ungrouped, with a warning. The writers write
the shots not deleted, in order (the formats cannot mark deleted shots). Shots whose groups are
not SAP's layout are written with one more key, ``"groups"`` (one integer a shot, in order),
which a file distoxcal reads takes instead of the layout: an export reads back to the same fit.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import re
import zipfile
import zlib
from array import array
from pathlib import Path
from typing import Any

import numpy as np

from distoxcal.errors import OptionError, ParseError
from distoxcal.io._fields import GROUP_LIMIT, MAX_FILE, is_zip, note, short
from distoxcal.shots import Shots

__all__ = ["COUNTS_PER_G", "SAP6_GRAV_AXES", "SAP6_MAG_AXES", "STANDARD_GRAVITY", "TO_DISTOX",
           "axes_matrix", "read_cal",
           "read_npz", "read_sap6", "sniff_cal", "sniff_npz", "sniff_sap6", "write_cal",
           "write_sap6"]

COUNTS_PER_G = 16000.0
"""Counts of one g of gravity."""
MAG_MEAN_COUNTS = 16000.0
"""The mean magnitude of the magnetic readings of a file, in counts, when read."""
STANDARD_GRAVITY = 9.80665
"""m/s² in one g (SAP6 writes gravity in m/s²)."""
TO_DISTOX = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], dtype=np.float64)
"""SAP's device frame to the DistoX frame: a proper rotation (determinant +1)."""
_AXES = re.compile(r"([+-][XYZ])([+-][XYZ])([+-][XYZ])")
LAYOUT_SINGLES = 8
"""Shots in scattered directions at the start of SAP's calibration."""
LAYOUT_ROLLS = 8
"""Shots at one target, at 8 rolls, in each group after them."""


def axes_matrix(text: str) -> np.ndarray:
    """The matrix taking a sensor's raw axes to the device's, from mag_cal's axis string.

    ``"-Y-X+Z"`` means device x is -raw y, device y is -raw x, device z is +raw z.

    >>> axes_matrix("-Y-X+Z") @ [1.0, 2.0, 3.0]
    array([-2., -1.,  3.])

    """
    m = _AXES.fullmatch(text.strip().upper())
    if m is None or sorted(g[1] for g in m.groups()) != ["X", "Y", "Z"]:
        raise OptionError("axes", text, "three signed axes, each of X, Y, Z once, as +X+Y-Z")
    out = np.zeros((3, 3))
    for i, g in enumerate(m.groups()):
        out[i, "XYZ".index(g[1])] = 1.0 if g[0] == "+" else -1.0
    return out


SAP6_MAG_AXES = "+X+Y-Z"
"""The magnetometer's axes in the SAP6 devices' own configurations."""
SAP6_GRAV_AXES = "-Y-X+Z"
"""The accelerometer's axes in the SAP6 devices' own configurations."""


def _line(text: str, key: str) -> int:
    at = text.find(f'"{key}"')
    return text.count("\n", 0, max(at, 0)) + 1


def _groups(n: int) -> tuple[list[int], list[str]]:
    if n > LAYOUT_SINGLES and (n - LAYOUT_SINGLES) % LAYOUT_ROLLS == 0:
        singles = list(range(1, LAYOUT_SINGLES + 1))
        runs = [LAYOUT_SINGLES + 1 + i // LAYOUT_ROLLS for i in range(n - LAYOUT_SINGLES)]
        return singles + runs, []
    return [0] * n, [f"{n} shots are not SAP's layout (8 single shots, then groups of 8 rolls): "
                     "read without groups"]


def _counts(path: str, g_units: np.ndarray, m_ut: np.ndarray, *, meta: dict[str, Any],
            device_axes: tuple[np.ndarray, np.ndarray], warnings: list[str],
            groups: list[int] | None = None) -> Shots:
    """Shots in DistoX counts from readings in g and µT in raw sensor axes."""
    mg, mm = (TO_DISTOX @ a for a in device_axes)
    g = g_units @ mg.T * COUNTS_PER_G
    mean = float(np.mean(np.linalg.norm(m_ut, axis=1)))
    if not mean > 0:
        raise ParseError("the magnetic readings are all zero", path=path, field="mag")
    k = MAG_MEAN_COUNTS / mean
    m = m_ut @ mm.T * k
    raw = np.rint(np.hstack([g, m]))
    big = np.flatnonzero(np.abs(raw).max(axis=1) > 32768)
    if len(big):
        raise ParseError(f"shot {big[0] + 1} is outside the 16-bit range once in counts (a "
                         "reading far from the others)", path=path, field="grav/mag",
                         value=short(raw[big[0]].tolist()))
    groups, notes = (groups, []) if groups is not None else _groups(len(raw))
    meta = {**meta, "sap:mag_counts_per_uT": k}
    return Shots.from_arrays(raw.astype(np.int64), groups=groups, meta=meta, source=path,
                             warnings=[*warnings, *notes])


def _triples(path: str, text: str, value: Any, key: str, *, nested: bool,
             padded: bool = False) -> np.ndarray:
    """An (n, 3) array of finite numbers from a list of triples or a flat list."""
    line = _line(text, key)
    if not isinstance(value, list):
        raise ParseError(f"expected a list, got {short(value)}", path=path, line=line, field=key)
    if nested:
        for i, r in enumerate(value):
            if not (isinstance(r, list) and len(r) == 3):
                raise ParseError(f"reading {i + 1} is not three numbers: {short(r)}", path=path,
                                 line=line, field=key, value=short(r))
    flat = itertools.chain.from_iterable(value) if nested else value
    vals = array("d")  # 8 bytes a value, not a list's 32
    for i, x in enumerate(flat):
        if x is None and padded:
            vals.append(math.nan)
            continue
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ParseError(f"value {i + 1} is not a number: {short(x)}", path=path, line=line,
                             field=key, value=short(x))
        v = float(x)
        if math.isinf(v) or (math.isnan(v) and not padded):
            raise ParseError(f"value {i + 1} is not finite", path=path, line=line, field=key,
                             value=x)
        vals.append(v)
    n = len(vals) // 3
    if not padded and len(vals) != 3 * n:
        raise ParseError(f"{len(vals)} values are not whole x, y, z triples", path=path,
                         line=line, field=key)
    arr = np.frombuffer(vals, dtype=np.float64, count=3 * n).reshape(n, 3)
    if padded:  # the padding ends the list; a gap before real readings is an error
        bad: np.ndarray = np.asarray(np.isnan(arr).any(axis=1))
        used = int(np.flatnonzero(~bad)[-1]) + 1 if (~bad).any() else 0
        if bad[:used].any():
            i = int(np.flatnonzero(bad[:used])[0])
            raise ParseError(f"reading {i + 1} is incomplete (NaN or null) before readings that "
                             "are not", path=path, line=line, field=key)
        arr = arr[:used]
    return arr


def _json(path: str, text: str) -> dict[str, Any]:
    try:
        obj = json.loads(text, parse_constant=float)  # NaN pads SAP5's lists
    except json.JSONDecodeError as e:
        raise ParseError(f"bad JSON: {e.msg}", path=path, line=e.lineno,
                         value=text[e.pos:e.pos + 20]) from None
    except (RecursionError, ValueError) as e:  # nesting; an integer of thousands of digits
        raise ParseError(f"not readable JSON ({short(str(e), 60)})", path=path, line=1) from None
    if not isinstance(obj, dict):
        raise ParseError("expected a JSON object", path=path, line=1)
    return obj


def _pair(path: str, g: np.ndarray, m: np.ndarray, line: int) -> None:
    if len(g) != len(m):
        raise ParseError(f"{len(m)} magnetic readings against {len(g)} of gravity", path=path,
                         line=line, field="mag")
    if not len(g):
        raise ParseError("no shots", path=path, line=line)


def _file_groups(path: str, text: str, obj: dict[str, Any], n: int) -> list[int] | None:
    """The ``groups`` a file written by distoxcal holds (one integer a shot), or None."""
    if "groups" not in obj:
        return None
    v = obj["groups"]
    line = _line(text, "groups")
    if not isinstance(v, list) or len(v) != n:
        raise ParseError(f"expected a list of {n} groups, one a shot, got {short(v)}", path=path,
                         line=line, field="groups", value=short(v))
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int) or not -GROUP_LIMIT <= x <= GROUP_LIMIT:
            raise ParseError(f"group {i + 1} is not a 32-bit integer: {short(x)}", path=path,
                             line=line, field="groups", value=short(x))
    return list(v)


def _groups_to_write(shots: Shots) -> list[int] | None:
    """The kept shots' groups, when SAP's layout would not give them back (else None: the file
    stays as SAP writes it)."""
    groups = [int(x) for x in shots.groups[shots.status == 0]]
    return None if groups == _groups(len(groups))[0] else groups


# -- SAP6: mag_cal's JSON ------------------------------------------------------------------------
def sniff_sap6(text: str) -> bool:
    """Whether the text is a JSON object with ``mag`` and ``grav`` lists of triples."""
    head = re.sub(r"[ \t\r\n]+", "", text.lstrip(" \t\r\n")[:400])  # JSON whitespace: CRLF, tabs
    return head.startswith("{") and ('"mag":[[' in head or '"grav":[[' in head)


def _cfg_axes(path: str, cfg: Path) -> tuple[str, str]:
    with open(cfg, "rb") as f:  # a companion of a few hundred bytes: bounded all the same
        text = f.read(MAX_FILE).decode("utf-8-sig", errors="replace")  # a BOM is no error
    obj = _json(str(cfg), text)
    calib: dict[str, Any] = obj["calib"] if isinstance(obj.get("calib"), dict) else {}
    found = []
    for sensor in ("mag", "grav"):
        sub: dict[str, Any] = calib[sensor] if isinstance(calib.get(sensor), dict) else {}
        a = obj.get(f"{sensor}_axes", sub.get("axes"))
        if not isinstance(a, str):
            raise ParseError(f"no {sensor}_axes in the device's configuration", path=str(cfg),
                             field=f"{sensor}_axes")
        try:
            axes_matrix(a)
        except OptionError:
            raise ParseError(f"{sensor}_axes {short(a)} is not an axis map like +X+Y-Z",
                             path=str(cfg), line=_line(text, f"{sensor}_axes"),
                             field=f"{sensor}_axes", value=short(a)) from None
        found.append(a.upper())
    return found[0], found[1]


def read_sap6(path: str, text: str, folder: Path | None = None) -> Shots:
    """Parse mag_cal's JSON; the ``.cfg`` of the same name in ``folder`` gives the axes."""
    obj = _json(path, text)
    for key in ("mag", "grav"):
        if key not in obj:
            raise ParseError(f"no {key!r} list", path=path, line=1, field=key)
    m = _triples(path, text, obj.pop("mag"), "mag", nested=True)  # each list let go once read
    g = _triples(path, text, obj.pop("grav"), "grav", nested=True) / STANDARD_GRAVITY
    _pair(path, g, m, _line(text, "mag"))
    groups = _file_groups(path, text, obj, len(m))
    cfg = None if folder is None else folder / (Path(path).stem + ".cfg")
    warnings = []
    if cfg is not None and cfg.is_file():
        mag_axes, grav_axes = _cfg_axes(path, cfg)
    else:
        mag_axes, grav_axes = SAP6_MAG_AXES, SAP6_GRAV_AXES
        warnings.append(
            f"no {Path(path).stem}.cfg beside the file: SAP6's usual sensor axes are taken (mag "
            f"{SAP6_MAG_AXES}, grav {SAP6_GRAV_AXES}, as every SAP6 here has); if this device's "
            "differ, put its .cfg beside the file")
    meta = {"sap:mag_axes": mag_axes, "sap:grav_axes": grav_axes}
    return _counts(path, g, m, meta=meta, device_axes=(axes_matrix(grav_axes),
                                                       axes_matrix(mag_axes)),
                   warnings=warnings, groups=groups)


def _units(shots: Shots, notes: list[str] | None, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    """The kept shots' gravity (g) and field (µT) in SAP's device frame."""
    keep = np.flatnonzero(shots.status == 0)
    if not len(keep):
        raise OptionError("shots", f"{len(shots)} shots, all deleted", "shots not deleted")
    if len(keep) < len(shots):
        note(notes, f"{len(shots) - len(keep)} deleted shots left out: {fmt} cannot mark them")
    raw = shots.raw_f64[keep]
    k = shots.meta.get("sap:mag_counts_per_uT")
    if not isinstance(k, (int, float)) or not math.isfinite(k) or k <= 0:
        # not read from SAP: write the field with a mean magnitude of 50 µT
        k = float(np.mean(np.linalg.norm(raw[:, 3:], axis=1)) or 1.0) / 50.0
    g = raw[:, :3] @ TO_DISTOX / COUNTS_PER_G  # TO_DISTOX is orthogonal: its inverse is .T
    m = raw[:, 3:] @ TO_DISTOX / float(k)
    return g, m


def write_sap6(shots: Shots, *, notes: list[str] | None = None) -> str:
    """mag_cal's JSON of the shots not deleted, in the sensors' axes the shots were read with.

    Shots not read from SAP6 are written in SAP6's usual axes (as read with no ``.cfg``); the
    field's scale is the one they were read with, else 50 µT for the mean magnitude.
    """
    g, m = _units(shots, notes, "SAP6's JSON")
    out: dict[str, Any] = {}
    for key, arr, axes, usual, scale in (
            ("mag", m, "sap:mag_axes", SAP6_MAG_AXES, 1.0),
            ("grav", g, "sap:grav_axes", SAP6_GRAV_AXES, STANDARD_GRAVITY)):
        a = shots.meta.get(axes, usual)
        mat = axes_matrix(a if isinstance(a, str) else usual)
        out[key] = [[round(float(x), 6) for x in row] for row in arr @ mat * scale]
    groups = _groups_to_write(shots)
    if groups is not None:
        out["groups"] = groups
    return json.dumps(out) + "\n"


# -- SAP5's .cal -----------------------------------------------------------------------------
def sniff_cal(text: str) -> bool:
    """Whether the text is a JSON object with a ``shots`` object (SAP5's ``.cal``)."""
    head = text.lstrip()
    return head.startswith("{") and '"shots"' in head[:200000] and (
        '"mag"' in head and '"grav"' in head) and not sniff_sap6(text)  # after MBs of "mag"


def read_cal(path: str, text: str) -> Shots:
    """Parse SAP5's ``.cal`` JSON; ``path`` is for messages only."""
    obj = _json(path, text)
    shots = obj.get("shots")
    if not isinstance(shots, dict) or "mag" not in shots or "grav" not in shots:
        raise ParseError("expected \"shots\": {\"mag\": [...], \"grav\": [...]}", path=path,
                         line=_line(text, "shots"), field="shots")
    m = _triples(path, text, shots.pop("mag"), "mag", nested=False, padded=True)
    g = _triples(path, text, shots.pop("grav"), "grav", nested=False, padded=True)
    _pair(path, g, m, _line(text, "mag"))
    groups = _file_groups(path, text, obj, len(m))
    meta: dict[str, Any] = {}
    if isinstance(obj.get("name"), str):
        meta["name"] = obj["name"]
    for key in ("firmware", "conf"):
        if key in obj:
            meta[f"sap:{key}"] = obj[key]
    eye = np.eye(3)
    return _counts(path, g, m, meta=meta, device_axes=(eye, eye), warnings=[], groups=groups)


def _plain(v: Any) -> Any:
    """A JSON value from ``meta`` (read-only mappings and tuples back to dicts and lists)."""
    if isinstance(v, dict) or hasattr(v, "items"):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def write_cal(shots: Shots, *, notes: list[str] | None = None) -> str:
    """SAP5's ``.cal`` JSON of the shots not deleted, with the name, firmware and ``conf`` that
    were read (SAP5's firmware reads ``conf`` as its own calibration)."""
    g, m = _units(shots, notes, "SAP5's .cal")
    out: dict[str, Any] = {"name": str(shots.meta.get("name", "calibration"))}
    if "sap:firmware" in shots.meta:
        out["firmware"] = _plain(shots.meta["sap:firmware"])
    out["shots"] = {"mag": [round(float(x), 6) for x in m.ravel()],
                    "grav": [round(float(x), 7) for x in g.ravel()]}
    if "sap:conf" in shots.meta:
        out["conf"] = _plain(shots.meta["sap:conf"])
    groups = _groups_to_write(shots)
    if groups is not None:
        out["groups"] = groups
    return json.dumps(out, allow_nan=False) + "\n"


# -- SAP5's .npz test sets -------------------------------------------------------------------
def sniff_npz(data: bytes) -> bool:
    """Whether the bytes are a zip archive (NumPy's ``.npz``)."""
    return is_zip(data)


MAX_NPZ_ARRAY = MAX_FILE // 2
"""The most bytes an array of an ``.npz`` may declare (half of the largest file read: what
either of the two arrays of a 20 MB file holds, 400,000 readings of three float64); a larger one
is refused before anything is inflated."""
MAX_NPZ_MEMBERS = 16
"""The most members an ``.npz`` may have (SAP5's have two)."""


def _npz_array(path: str, z: zipfile.ZipFile, info: zipfile.ZipInfo, key: str) -> np.ndarray:
    """One ``.npy`` member read by hand: its header is checked (numbers only, a shape whose
    bytes the member declares and :data:`MAX_NPZ_ARRAY` allows) before its data is inflated."""
    if info.file_size > MAX_NPZ_ARRAY + 4096:
        raise ParseError(f"array {key!r} declares {info.file_size} bytes inflated: more than "
                         f"the {MAX_NPZ_ARRAY} taken (a zip bomb, or not a calibration)",
                         path=path, field=key, value=info.file_size)
    with z.open(info) as f:
        magic = f.read(8)
        if magic[:6] != b"\x93NUMPY" or len(magic) < 8:
            raise ParseError(f"member {info.filename!r} is not a NumPy array (no .npy header)",
                             path=path, field=key, value=short(magic))
        version = (magic[6], magic[7])
        try:
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"NumPy format version {version[0]}.{version[1]}")
        except (ValueError, SyntaxError, TypeError, EOFError) as e:
            raise ParseError(f"member {info.filename!r} is not a NumPy array ({short(str(e), 60)})",
                             path=path, field=key) from None
        if dtype.kind not in "fiu" or dtype.hasobject or dtype.fields is not None:
            raise ParseError(f"array {key!r} holds {dtype}, not numbers", path=path, field=key,
                             value=str(dtype))
        if any(int(n) < 0 for n in shape):
            raise ParseError(f"array {key!r} has shape {short(shape, 40)}", path=path, field=key,
                             value=short(shape, 40))
        count = math.prod(int(n) for n in shape)
        size = count * dtype.itemsize
        if size > MAX_NPZ_ARRAY:
            raise ParseError(f"array {key!r} claims shape {short(shape, 40)}, {size} bytes: more "
                             f"than the {MAX_NPZ_ARRAY} taken", path=path, field=key,
                             value=short(shape, 40))
        if size > info.file_size - f.tell():
            raise ParseError(f"array {key!r} claims shape {short(shape, 40)}, {size} bytes: more "
                             "than the member holds", path=path, field=key,
                             value=short(shape, 40))
        buf = f.read(size)
    if len(buf) != size:
        raise ParseError(f"array {key!r} is cut short", path=path, field=key)
    return np.frombuffer(buf, dtype=dtype, count=count).reshape(
        shape, order="F" if fortran else "C")


def read_npz(path: str, data: bytes) -> Shots:
    """Parse SAP5's ``.npz`` test set (arrays ``m`` and ``g``), without unpickling anything.

    Every member's declared size is checked before it is inflated, and only NumPy's ``.npy``
    arrays of numbers are read; anything else is a :class:`ParseError`.
    """
    if data.count(b"PK\x01\x02") > MAX_NPZ_MEMBERS:
        raise ParseError(f"more than {MAX_NPZ_MEMBERS} members: not SAP5's .npz (it has two)",
                         path=path)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            infos = {i.filename: i for i in z.infolist()}
            arrays = {}
            for k in ("m", "g"):
                info = infos.get(f"{k}.npy")
                if info is None:
                    other = " (not a .npy array)" if k in infos else ""
                    names = ", ".join(short(n, 30) for n in list(infos)[:8]) or "none"
                    raise ParseError(f"no array {k!r}{other} (has {names})", path=path, field=k)
                arrays[k] = _npz_array(path, z, info, k)
    except ParseError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError, NotImplementedError,
            RuntimeError, zlib.error) as e:
        raise ParseError(f"not a readable .npz ({short(str(e), 80)})", path=path) from None
    out = {}
    for k, a in arrays.items():
        a = np.asarray(a, dtype=np.float64)
        if a.ndim == 2 and a.shape[0] == 3:
            a = a.T
        elif a.ndim == 1 and len(a) % 3 == 0:
            a = a.reshape(-1, 3)
        else:
            raise ParseError(f"array {k!r} has shape {a.shape}: expected (3, n) or flat x, y, z "
                             "triples", path=path, field=k)
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ParseError(f"reading {i + 1} of {k!r} is not finite", path=path, field=k)
        out[k] = a
    _pair(path, out["g"], out["m"], 1)
    eye = np.eye(3)
    return _counts(path, out["g"], out["m"], meta={}, device_axes=(eye, eye), warnings=[])
