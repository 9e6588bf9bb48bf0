"""Calibration file formats: one module per format, each with ``read`` and ``write``.

:func:`load` picks the format by name, else by the file's suffix and content, and says which
formats it tried when none fits. :func:`save` writes atomically.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from distoxcal.errors import OptionError, ParseError, UnknownFormatError
from distoxcal.io import pockettopo, sexytopo, simple_csv, topodroid_csv, topolinux
from distoxcal.shots import Shots

__all__ = ["FORMATS", "Format", "load", "save"]


@dataclass(frozen=True)
class Format:
    """A registered file format.

    ``carries`` names what a write then a read gives back: ``raw`` (the first set's readings),
    ``raw2`` (a second set), ``groups`` (every group number), ``positive_groups`` (the numbers of
    groups above 0; the others read back as 0), ``group_runs`` (which shots share a group, not
    the numbers), ``status`` (deleted shots), and ``meta`` keys (``name date device comment``).
    A format that cannot mark deleted or unused shots leaves them out when writing.
    """

    name: str
    suffixes: tuple[str, ...]
    description: str
    sniff: Callable[[str], bool]
    read: Callable[[str, str], Shots]
    write: Callable[..., str]
    carries: frozenset[str] = frozenset({"raw"})


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("topodroid-csv", (".csv",), "TopoDroid's calibration CSV export",
               topodroid_csv.sniff, topodroid_csv.read, topodroid_csv.write,
               frozenset({"raw", "raw2", "groups", "status", "name", "date", "device",
                          "comment"})),
        Format("csv", (".csv",), "the simple CSV: gx,gy,gz,mx,my,mz[,gx2..mz2],group",
               simple_csv.sniff, simple_csv.read, simple_csv.write,
               frozenset({"raw", "raw2", "groups", "status"})),
        Format("topolinux", (".txt",), "TopoLinux's calibration file (hex readings)",
               topolinux.sniff, topolinux.read, topolinux.write,
               frozenset({"raw", "positive_groups", "status"})),
        Format("pockettopo", (".txt",), "PocketTopo's calibration text export",
               pockettopo.sniff, pockettopo.read, pockettopo.write,
               frozenset({"raw", "group_runs"})),
        Format("sexytopo", (".json",), "SexyTopo's calibration JSON",
               sexytopo.sniff, sexytopo.read, sexytopo.write, frozenset({"raw"})),
    )
}
"""Formats by name, in the order :func:`load` tries them."""


def _read_text(path: str) -> str:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            return f.read()
    except UnicodeDecodeError as e:
        raise ParseError(f"not a text file ({e.reason})", path=path) from None


def load(path: str | os.PathLike[str], format: str | None = None) -> Shots:
    """Read calibration shots from a file.

    Parameters
    ----------
    path : path-like
        The file.
    format : str, optional
        One of :data:`FORMATS`; by default chosen by suffix and content.

    Raises
    ------
    ParseError
        The file is of the format but a line is wrong: the error names file, line and field.
    UnknownFormatError
        No format recognises the file.

    """
    p = os.fspath(path)
    if format is not None:
        if format not in FORMATS:
            raise OptionError("format", format, list(FORMATS))
        return FORMATS[format].read(p, _read_text(p))
    text = _read_text(p)
    suffix = Path(p).suffix.lower()
    candidates = sorted(FORMATS.values(), key=lambda f: suffix not in f.suffixes)
    for f in candidates:
        if f.sniff(text):
            return f.read(p, text)
    raise UnknownFormatError(p, [f.name for f in candidates])


def atomic_write(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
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


def save(shots: Shots, path: str | os.PathLike[str], format: str | None = None,
         **options: Any) -> None:
    """Write shots to a file atomically, in ``format`` (default: by suffix, the simple CSV)."""
    name = format or "csv"
    if name not in FORMATS:
        raise OptionError("format", name, list(FORMATS))
    atomic_write(path, FORMATS[name].write(shots, **options))
