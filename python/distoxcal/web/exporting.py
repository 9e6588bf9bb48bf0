"""Files out of the store and into it: export a calibration as text, import an uploaded file."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import distoxcal
from distoxcal.errors import ParseError, UnknownFormatError
from distoxcal.io import FORMATS
from distoxcal.shots import Shots
from distoxcal.store import StoredResult
from distoxcal.store.results import export_options
from distoxcal.store.shots import ShotTable

__all__ = ["SUFFIX", "export_text", "read_upload"]

SUFFIX = {"topodroid-csv": ".csv", "csv": ".csv", "topolinux": ".txt", "pockettopo": ".txt",
          "sexytopo": ".json"}
"""The file suffix of each format's export."""
MAX_UPLOAD = 20 * 1024 * 1024
"""The largest file the workbench imports, in bytes."""


def export_text(table: ShotTable, latest: StoredResult | None,
                fmt: str) -> tuple[str, list[str]]:
    """A calibration's shots in ``fmt`` (TopoDroid's CSV with its latest coefficients), and the
    warnings the writer gave (shots a format cannot hold are left out)."""
    opts = export_options(latest, table.error_deg) if fmt == "topodroid-csv" else {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        text = FORMATS[fmt].write(table.shots, **opts)
    return text, [str(w.message) for w in caught]


def read_upload(data: bytes, filename: str, fmt: str | None) -> tuple[Shots, list[str]]:
    """The shots of an uploaded file, named after the file as uploaded; and the warnings.

    The file is read through a temporary copy with the same suffix (formats are told apart by
    suffix and content); errors name the uploaded file, not the copy.
    """
    if len(data) > MAX_UPLOAD:
        raise ParseError(f"the file has {len(data)} bytes; at most {MAX_UPLOAD} are taken",
                         path=filename)
    name = os.path.basename(filename.replace("\\", "/")) or "upload"
    suffix = Path(name).suffix[:10]
    with tempfile.TemporaryDirectory(prefix="distoxcal-upload-") as tmp:
        path = os.path.join(tmp, "upload" + suffix)
        with open(path, "wb") as f:
            f.write(data)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                shots = distoxcal.load(path, format=fmt)
        except ParseError as e:
            raise ParseError(e.message, path=name, line=e.line, field=e.field,
                             value=e.value) from None
        except UnknownFormatError as e:
            raise UnknownFormatError(name, e.tried) from None
    return shots.replace(source=name), [str(w.message) for w in caught]
