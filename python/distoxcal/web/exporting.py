"""Files out of the store and into it: export a calibration as text, import an uploaded file."""

from __future__ import annotations

import os
import tempfile
import types
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import distoxcal
from distoxcal.errors import ParseError, UnknownFormatError
from distoxcal.io import FORMATS
from distoxcal.shots import Shots
from distoxcal.store import StoredResult
from distoxcal.store.shots import ShotTable

__all__ = ["SUFFIX", "export_text", "read_upload"]

SUFFIX = {"topodroid-csv": ".csv", "csv": ".csv", "topolinux": ".txt", "pockettopo": ".txt",
          "sexytopo": ".json"}
"""The file suffix of each format's export."""
MAX_UPLOAD = 20 * 1024 * 1024
"""The largest file the workbench imports, in bytes."""


def _writer_result(stored: StoredResult | None, table: ShotTable) -> dict[str, Any]:
    """TopoDroid's writer's ``result`` and ``second`` from the latest stored result.

    As ``calib export`` does: a computed result gives its coefficients, an imported one its
    decoded block, and the per-shot errors are those stored with the shots, so that they line
    up with the shots written.
    """
    if stored is None or stored.block is None or stored.sensor_set == 2:
        return {}
    f = stored.figures

    def z(x: Any) -> float:
        return 0.0 if x is None else float(x)

    sets: list[dict[str, Any]] = (
        [{k: getattr(r, k) for k in ("aG", "bG", "aM", "bM", "nL")} for r in stored.results]
        or stored.coefficients())
    out: dict[str, Any] = {}
    for key, c in zip(("result", "second"), sets, strict=False):
        nl = np.asarray(c["nL"])
        out[key] = types.SimpleNamespace(
            aG=np.asarray(c["aG"]), bG=np.asarray(c["bG"]), aM=np.asarray(c["aM"]),
            bM=np.asarray(c["bM"]), nL=nl, nonlinear=bool(np.any(nl != 0)),
            delta_deg=f.get("delta_deg"), delta_stddev_deg=f.get("delta_stddev_deg"),
            max_error_deg=z(f.get("max_error_deg")), delta_bh=z(f.get("delta_bh")),
            iterations=int(f.get("iterations") or 0), shot_errors_deg=table.error_deg)
    return out


def export_text(table: ShotTable, latest: StoredResult | None,
                fmt: str) -> tuple[str, list[str]]:
    """A calibration's shots in ``fmt`` (TopoDroid's CSV with its latest coefficients), and the
    warnings the writer gave (shots a format cannot hold are left out)."""
    opts = _writer_result(latest, table) if fmt == "topodroid-csv" else {}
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
