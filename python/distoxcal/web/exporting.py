"""Files out of the store and into it: export a calibration as text, import an uploaded file."""

from __future__ import annotations

from urllib.parse import quote

import distoxcal
from distoxcal.errors import ParseError
from distoxcal.io import FORMATS, MAX_FILE, dumps
from distoxcal.shots import Shots
from distoxcal.store import ShotTable, StoredResult, export_options

__all__ = ["MAX_UPLOAD", "SUFFIX", "attachment", "export_text", "read_upload", "upload_name"]

SUFFIX = {f.name: f.suffixes[0] for f in FORMATS.values()}
"""The file suffix of each format's export (the format's own first suffix)."""
MAX_UPLOAD = MAX_FILE
"""The largest file the workbench imports, in bytes."""


def export_text(table: ShotTable, latest: StoredResult | None,
                fmt: str) -> tuple[str, list[str]]:
    """A calibration's shots in ``fmt`` (TopoDroid's CSV with its latest coefficients), and the
    warnings the writer gave (shots a format cannot hold are left out)."""
    opts = export_options(latest, table.error_deg) if fmt == "topodroid-csv" else {}
    text, notes = dumps(table.shots, fmt, **opts)
    return text, list(notes)


def attachment(name: str, suffix: str) -> str:
    """The ``Content-Disposition`` of a file named after a calibration: an ASCII ``filename``
    for old browsers and the name as it is, UTF-8, in ``filename*`` (a header is Latin-1)."""
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_"
                   for c in name) or "calibration"
    full = "".join(c for c in name if c.isprintable() and c not in "/\\") or "calibration"
    return (f'attachment; filename="{safe}{suffix}"; '
            f"filename*=UTF-8''{quote(full + suffix, safe='')}")


def upload_name(filename: str) -> str:
    """The name of an uploaded file as the store may take it: its last path part, without
    control characters (NUL, line breaks) or anything that is not Unicode; ``upload`` if
    nothing is left."""
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    base = base.encode("utf-8", "replace").decode("utf-8")
    base = "".join(c for c in base if c.isprintable()).strip()
    return base if base not in ("", ".", "..") else "upload"


def read_upload(data: bytes, filename: str, fmt: str | None) -> tuple[Shots, list[str]]:
    """The shots of an uploaded file, named after the file as uploaded; and the warnings.

    The bytes are read as they are; the name's suffix orders the formats tried, and errors
    name the uploaded file.
    """
    if len(data) > MAX_UPLOAD:
        raise ParseError(f"the file has {len(data)} bytes; at most {MAX_UPLOAD} are taken",
                         path=filename)
    name = upload_name(filename)
    shots = distoxcal.load(data, name=name, format=fmt)
    return shots, list(shots.warnings)
