"""Matplotlib figures of a calibration: the error histogram and the coverage discs (and the
discs as a PNG file)."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from distoxcal.coverage import CoverageReport
    from distoxcal.result import CalibrationResult

__all__ = ["coverage_figure", "draw_coverage", "draw_histogram", "histogram_figure", "plain_text",
           "png_bytes", "save_coverage_png"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plain_text() -> Any:
    r"""A context in which no text of a figure is parsed as markup (matplotlib's mathtext reads
    ``$...$``): names and comments come from files and users, and ``$\foo$.csv`` must print as
    it is, not crash the report."""
    import matplotlib

    return matplotlib.rc_context({"text.parse_math": False})


def histogram_figure(r: CalibrationResult) -> Any:
    """The per-shot error histogram in 0.1° bins, with TopoDroid's marks at 0.5° and 1°."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 2.6))
    draw_histogram(ax, r)
    fig.tight_layout()
    return fig


def draw_histogram(ax: Any, r: CalibrationResult) -> None:
    """The histogram of :func:`histogram_figure` on ``ax``; its axis counts whole shots."""
    from matplotlib.ticker import MaxNLocator

    e = r.figures.shot_errors_deg
    e = e[~np.isnan(e)]
    top = max(2.0, float(np.ceil(e.max() * 10) / 10) if len(e) else 2.0)
    ax.hist(e, bins=np.arange(0, top + 0.1, 0.1), color="#3465a4", edgecolor="white")
    ax.axvline(0.5, color="#c4a000", lw=1.5, label="0.5°")
    ax.axvline(1.0, color="#cc0000", lw=1.5, label="1.0°")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("per-shot error (degrees)")
    ax.set_ylabel("shots")
    ax.legend(loc="upper right")


def coverage_figure(c: CoverageReport, *, calibrated: bool = False) -> Any:
    """The two hemisphere discs, green covered and red uncovered."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(6, 3.3))
    fig.suptitle(draw_coverage(axes, c, calibrated=calibrated), fontsize=11)
    fig.tight_layout()
    return fig


def draw_coverage(axes: Any, c: CoverageReport, *, calibrated: bool = False) -> str:
    """The discs of :func:`coverage_figure` on two axes; returns their title."""
    from matplotlib.colors import LinearSegmentedColormap

    from distoxcal.coverage import WARN_BELOW, disc_images

    values, pct = c.raw_values, c.raw
    if calibrated and c.calibrated_values is not None and c.calibrated is not None:
        values, pct = c.calibrated_values, c.calibrated
    cmap = LinearSegmentedColormap.from_list("cover", [(0, 0.8, 0), (0.85, 0, 0)])
    upper, lower = disc_images(values)
    for ax, img, title in zip(axes, (upper, lower), ("upper hemisphere", "lower hemisphere"),
                              strict=True):
        ax.imshow(img, cmap=cmap, vmin=0, vmax=1)
        ax.set_title(title, fontsize=10)
        ax.text(90, 2, "N", ha="center", va="top")
        ax.text(178, 90, "E", ha="right", va="center")
        ax.set_axis_off()
    kind = "calibrated" if calibrated else "raw"
    warn = "  (below 95%)" if pct < WARN_BELOW else ""
    return f"{kind} coverage {pct:.1f}%{warn}"


def png_bytes(fig: Any) -> bytes:
    """A figure as PNG bytes; the figure is closed."""
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def save_coverage_png(report: CoverageReport, path: str | os.PathLike[str], *,
                      calibrated: bool = False) -> None:
    """Draw the two discs (green covered, red uncovered) into a PNG file, atomically."""
    if calibrated and report.calibrated_values is None:
        raise ValueError("no calibrated coverage: pass a result to coverage()")
    data = png_bytes(coverage_figure(report, calibrated=calibrated))
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
