"""Calibration file formats: one module per format, each with ``read`` and ``write``.

:func:`load` reads a path, an open file or bytes; it picks the format by name, else by the
file's suffix and content, and says which formats it tried when none fits. :func:`save` picks
the writer by the suffix (:func:`format_for`) and writes atomically; :func:`dumps` gives the
text. What a reader or a writer noticed and got past comes back as data (``Shots.warnings``, the
tuple :func:`save` and :func:`dumps` return), never through ``warnings.warn``.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from distoxcal.errors import DistoxcalError, OptionError, ParseError, UnknownFormatError
from distoxcal.io._fields import MAX_FILE, is_zip
from distoxcal.shots import Shots

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["FORMATS", "MAX_FILE", "Format", "Source", "dumps", "format_for", "load", "save",
           "too_large", "writable"]


@dataclass(frozen=True)
class Format:
    """A registered file format.

    ``carries`` names what a write then a read gives back: ``raw`` (the first set's readings),
    ``raw2`` (a second set), ``groups`` (every group number), ``positive_groups`` (the numbers of
    groups above 0; the others read back as 0), ``group_runs`` (which shots share a group, not
    the numbers), ``status`` (deleted shots), and ``meta`` keys (``name date device comment``).
    A format in physical units carries ``raw_scaled`` instead of ``raw``: each reading comes back
    within one count (the field's scale is recomputed from the file); ``layout_groups`` says the
    groups come from the order of the shots (SAP's layout), not from the file. A format that
    cannot mark deleted or unused shots leaves them out when writing; ``write`` is None for a
    format that is read only.
    """

    name: str
    suffixes: tuple[str, ...]
    description: str
    sniff: Callable[[Any], bool]
    read: Callable[..., Shots]
    write: Callable[..., str] | None
    carries: frozenset[str] = frozenset({"raw"})
    binary: bool = False
    """Whether ``sniff`` and ``read`` take the file's bytes (else its text)."""
    beside: bool = False
    """Whether ``read`` takes a third argument: the file's folder (None when not a path), where
    a companion file may be."""


class _Lazy:
    """A function of a format's module, which is imported the first time it is called: a
    command reading one file loads that file's reader only (and those whose sniff ran
    before it), not every format's."""

    __slots__ = ("_function", "module", "name")

    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name
        self._function: Callable[..., Any] | None = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        f = self._function
        if f is None:
            f = getattr(importlib.import_module(f"distoxcal.io.{self.module}"), self.name)
            self._function = f
        return f(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<function distoxcal.io.{self.module}.{self.name}>"


def _format(name: str, suffixes: tuple[str, ...], description: str, module: str,
            names: tuple[str, str, str | None], carries: frozenset[str],
            sniff: Callable[[Any], bool] | None = None, **kw: bool) -> Format:
    """A format whose sniff, read and write are ``names`` of ``distoxcal.io.<module>``, each
    imported when first called (``sniff`` given: that one, not the module's)."""
    s, r, w = names
    return Format(name, suffixes, description, sniff or _Lazy(module, s), _Lazy(module, r),
                  None if w is None else _Lazy(module, w), carries, **kw)


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        _format("topodroid-csv", (".csv",), "TopoDroid's calibration CSV export",
                "topodroid_csv", ("sniff", "read", "write"),
                frozenset({"raw", "raw2", "groups", "status", "name", "date", "device",
                           "comment"})),
        _format("csv", (".csv",), "the simple CSV: gx,gy,gz,mx,my,mz[,gx2..mz2],group",
                "simple_csv", ("sniff", "read", "write"),
                frozenset({"raw", "raw2", "groups", "status"})),
        _format("topolinux", (".txt",), "TopoLinux's calibration file (hex readings)",
                "topolinux", ("sniff", "read", "write"),
                frozenset({"raw", "positive_groups", "status"})),
        _format("pockettopo", (".txt",), "PocketTopo's calibration text export",
                "pockettopo", ("sniff", "read", "write"), frozenset({"raw", "group_runs"})),
        _format("sexytopo", (".json",), "SexyTopo's calibration JSON",
                "sexytopo", ("sniff", "read", "write"), frozenset({"raw"})),
        _format("sap6", (".json",), "SAP6's calibration JSON (mag_cal), with the .cfg beside it",
                "sap", ("sniff_sap6", "read_sap6", "write_sap6"),
                frozenset({"raw_scaled", "groups"}), beside=True),
        _format("sap5-cal", (".cal", ".json"), "SAP5's calibration file (.cal JSON)",
                "sap", ("sniff_cal", "read_cal", "write_cal"),
                frozenset({"raw_scaled", "groups", "name"})),
        # Sniffed for every text file too (whether a binary format wants its bytes): by the
        # zip magic itself, which needs no import of the SAP readers.
        _format("sap5-npz", (".npz",), "SAP5's calibration test set (.npz, read only)",
                "sap", ("sniff_npz", "read_npz", None),
                frozenset({"raw_scaled", "layout_groups"}), sniff=is_zip, binary=True),
    )
}
"""Formats by name, in the order :func:`load` tries them."""


SQLITE_MAGIC = b"SQLite format 3\x00"
"""How a SQLite database (TopoDroid's device10.sqlite) begins."""

Source = str | os.PathLike[str] | bytes | bytearray | memoryview | IO[bytes] | IO[str]
"""What :func:`load` reads: a path, bytes, or a file open in binary or text mode."""


def too_large(size: int, path: str) -> ParseError:
    """The refusal of a file of ``size`` bytes, over :data:`MAX_FILE`."""
    return ParseError(f"the file has {size} bytes: at most {MAX_FILE} ({MAX_FILE >> 20} MB) are "
                      "read, and no calibration file is that large", path=path, value=size)


def _bytes(source: Source, name: str | None) -> tuple[bytes | str, str, str | None]:
    """The content, the name for messages, and the real path (None unless a path was given);
    at most :data:`MAX_FILE` bytes, checked before the content is read."""
    if isinstance(source, (str, os.PathLike)):
        p = os.fspath(source)
        with open(p, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_FILE:
                raise too_large(size, name or p)
            raw = f.read(MAX_FILE + 1)
        if len(raw) > MAX_FILE:  # a file that grew, or a device
            raise too_large(len(raw), name or p)
        return raw, name or p, p
    if isinstance(source, (bytes, bytearray, memoryview)):
        if len(source) > MAX_FILE:
            raise too_large(len(source), name or "<bytes>")
        return bytes(source), name or "<bytes>", None
    if hasattr(source, "read"):
        data = source.read(MAX_FILE + 1)
        own = getattr(source, "name", None)
        label = name or (own if isinstance(own, str) else "<file>")
        if isinstance(data, (str, bytes)):
            if len(data) > MAX_FILE:
                raise too_large(len(data), label)
            return data, label, None
    raise OptionError("source", type(source).__name__,
                      "a path, bytes, or a file open for reading")


def _text(data: bytes | str, name: str) -> str:
    """The text of ``data``: UTF-8 with an optional byte-order mark, valid Unicode only."""
    if isinstance(data, bytes):
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError as e:
            line = data.count(b"\n", 0, e.start) + 1
            raise ParseError(f"not a UTF-8 text file ({e.reason})", path=name, line=line,
                             value=data[e.start:e.start + 4].hex()) from None
    text = data[1:] if data.startswith("\ufeff") else data
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as e:  # a lone surrogate, from a text file or a str
        raise ParseError(f"not valid Unicode ({e.reason})", path=name,
                         line=text.count("\n", 0, e.start) + 1,
                         value=f"U+{ord(text[e.start]):04X}") from None
    return text


def _suffix(name: str) -> str:
    """The suffix of a file's name, lower case (``os.path``: pathlib costs a reading command
    some 2 ms to import)."""
    return os.path.splitext(name)[1].lower()


def _folder(path: str | None) -> Path | None:
    """The folder of the file read, where a companion file may be (None when not a path)."""
    from pathlib import Path

    return None if path is None else Path(path).parent


def load(source: Source, *, name: str | None = None, format: str | None = None) -> Shots:
    r"""Read calibration shots from a file, an open file or bytes.

    Parameters
    ----------
    source : path-like, bytes, or a file open in binary or text mode
        What to read.
    name : str, optional
        The file's name for messages, ``Shots.source`` and the suffix that orders the formats
        tried (default: the path, or the open file's name).
    format : str, optional
        One of :data:`FORMATS`; by default chosen by suffix and content.

    Raises
    ------
    ParseError
        The file is of the format but a line is wrong: the error names file, line and field.
    UnknownFormatError
        No format recognises the file.

    Examples
    --------
    >>> s = load(b"gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6,1\n", name="upload.csv")
    >>> len(s), s.source, s.warnings
    (1, 'upload.csv', ())

    """
    if format is not None and format not in FORMATS:
        raise OptionError("format", format, list(FORMATS))
    data, label, path = _bytes(source, name)
    suffix = _suffix(label)
    if format is not None:
        candidates = [FORMATS[format]]
    else:
        candidates = sorted(FORMATS.values(), key=lambda f: suffix not in f.suffixes)
    text: str | None = None
    not_text: ParseError | None = None
    for f in candidates:
        if f.binary:
            content: Any = data.encode("utf-8", "surrogatepass") if isinstance(data, str) \
                else data
        else:
            if text is None and not_text is None:
                try:
                    text = _text(data, label)
                except ParseError as e:  # perhaps a binary format's: try those
                    not_text = e
                else:
                    if "\r" in text:  # CR-only line ends (old Macs, some exports), or CRLF
                        text = text.replace("\r\n", "\n").replace("\r", "\n")
                    raw = data if isinstance(data, bytes) else b""
                    if not any(g.binary and (format is not None or g.sniff(raw))
                               for g in candidates):
                        data = b""  # no binary format will want the bytes: let them go
            if not_text is not None:
                if format is not None:
                    raise not_text
                continue
            content = text
        if format is None and not f.sniff(content):
            continue
        shots = f.read(label, content, _folder(path)) if f.beside else f.read(label, content)
        return shots if shots.source == label else shots.replace(source=label)
    if not_text is not None:
        if isinstance(data, bytes) and data.startswith(SQLITE_MAGIC):
            raise ParseError("a SQLite database, not a calibration file: TopoDroid's device "
                             "database (device10.sqlite) is read whole by `distoxcal "
                             "import-topodroid FILE` (Store.import_topodroid in Python)",
                             path=label) from None
        raise not_text
    raise UnknownFormatError(label, [f.name for f in candidates])


def format_for(path: str | os.PathLike[str]) -> str:
    """The format :func:`save` writes for ``path``: the first in :data:`FORMATS` that lists its
    suffix (``.csv`` TopoDroid's CSV, ``.txt`` TopoLinux's, ``.json`` SexyTopo's, ...).

    >>> format_for("jan.json"), format_for("jan.CSV")
    ('sexytopo', 'topodroid-csv')

    """
    suffix = _suffix(os.fspath(path))
    for f in FORMATS.values():
        if suffix in f.suffixes and f.write is not None:
            return f.name
    raise OptionError("format", None, f"a format for {os.fspath(path)!r} (no writer for the "
                      f"suffix {suffix or 'none'!r}): one of " + ", ".join(writable()))


def writable() -> list[str]:
    """The formats that have a writer."""
    return [f.name for f in FORMATS.values() if f.write is not None]


def atomic_write(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    from pathlib import Path

    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def dumps(shots: Shots, format: str, **options: Any) -> tuple[str, tuple[str, ...]]:
    """The text of ``shots`` in ``format``, and what the writer said (shots left out).

    ``options`` go to the format's writer (TopoDroid's CSV takes ``result`` and ``second``).
    """
    if format not in FORMATS or FORMATS[format].write is None:
        raise OptionError("format", format, writable())
    notes: list[str] = []
    writer = FORMATS[format].write
    assert writer is not None
    text = writer(shots, notes=notes, **options)
    notes += _lost(shots, text, format)
    return text, tuple(notes)


def _lost(shots: Shots, text: str, format: str) -> list[str]:
    """What a calibration's file in ``format`` cannot carry that its fit needs, found by reading
    the text back: the groups (SAP's files keep only SAP's layout, PocketTopo's only runs of
    shots) and the second sensor set. Each is said, so that an export that would not read back
    to the same fit is never silent."""
    what = FORMATS[format].description
    data = text.encode("utf-8")
    if len(data) > MAX_FILE:
        return [f"the file has {len(data)} bytes: over the {MAX_FILE >> 20} MB that distoxcal "
                "reads, it cannot be imported again"]
    try:
        back = FORMATS[format].read("export", text, None) if FORMATS[format].beside \
            else FORMATS[format].read("export", text)
    except DistoxcalError as e:
        return [f"the file does not read back ({e})"]
    out = []
    if shots.raw2 is not None and back.raw2 is None:
        out.append(f"{what} holds one sensor set: the second set is lost")
    kept, kept_back = shots.groups[shots.status == 0], back.groups[back.status == 0]
    if len(kept) == len(kept_back):
        a, b = np.maximum(kept, 0), np.maximum(kept_back, 0)  # group <= 0: no group
        fours = np.arange(len(b)) // 4 + 1  # calibrate's default for shots without groups
        a, b = (a if a.any() else fours), (b if b.any() else fours)
        pairs = set(zip(a.tolist(), b.tolist(), strict=True))
        if bool(np.any((a == 0) != (b == 0))) or len(pairs) != len(set(a.tolist())) \
                or len(pairs) != len(set(b.tolist())):
            how = "without groups (calibrated in fours, in order)" if not kept_back.any() \
                else "grouped otherwise"
            why = (" (SAP's files hold groups only as SAP's layout: 8 single shots, then runs "
                   "of 8 rolls)" if "layout_groups" in FORMATS[format].carries else
                   " (PocketTopo's file holds a group as a run of shots)"
                   if "group_runs" in FORMATS[format].carries else "")
            out.append(f"{what} cannot carry the groups: read back, its {len(b)} shots come "
                       f"{how}{why}, and its fit is not the calibration's")
    return out


def save(shots: Shots, path: str | os.PathLike[str], format: str | None = None,
         **options: Any) -> tuple[str, ...]:
    """Write shots to a file atomically, in ``format`` (default: by suffix, :func:`format_for`).

    Returns what the writer said, as :func:`dumps` does: the shots a format could not hold and
    left out.
    """
    text, notes = dumps(shots, format or format_for(path), **options)
    atomic_write(path, text)
    return notes
