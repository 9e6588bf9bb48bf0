"""A report of one calibration, as HTML or PDF: instrument, date, settings, coefficients,
in-sample and cross-validated errors, the error histogram, the coverage discs, the per-shot
table and its flags."""

from __future__ import annotations

import base64
import datetime as _dt
import html
import os
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from distoxcal.coverage import CoverageReport, coverage
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.summary import NOT_DETERMINED
from distoxcal.validation import Diagnostics, diagnostics

__all__ = ["ReportData", "report_data", "write_report"]


@dataclass(frozen=True)
class ReportData:
    """Everything a report shows."""

    title: str
    shots: Shots
    result: CalibrationResult
    coverage: CoverageReport
    diagnostics: Diagnostics
    info: dict[str, str] = field(default_factory=dict)


def report_data(shots: Shots, result: CalibrationResult, *, title: str | None = None,
                info: dict[str, str] | None = None) -> ReportData:
    """Gather a report's contents; cross-validated figures are computed when the result lacks
    them."""
    if result.crossval is None:
        import dataclasses

        from distoxcal.calibrate import cross_validate
        from distoxcal.result import CrossValidation

        cv = cross_validate(shots, **result.options())
        if cv["crossval"] is not None:  # None where it cannot run (too few groups)
            result = dataclasses.replace(result, crossval=CrossValidation(
                logo=cv["crossval"], in_sample=cv["in_sample"]))
    name = title or shots.meta.get("name") or (Path(shots.source).stem if shots.source
                                                else "calibration")
    return ReportData(title=str(name), shots=shots, result=result,
                      coverage=coverage(shots, result), diagnostics=diagnostics(shots, result),
                      info=dict(info or {}))


def _rows(d: ReportData) -> list[list[str]]:
    from distoxcal.report.text import shot_flags

    r, s = d.result, d.shots
    ang = s.uncalibrated()
    f1 = shot_flags(r, s)
    f2 = d.diagnostics.flags()
    out = []
    for i in range(len(s)):
        e = r.figures.shot_errors_deg[i]
        flags = ",".join(x for x in (f1[i], f2[i]) if x)
        out.append([str(i + 1), str(int(r.groups[i])), "-" if np.isnan(e) else f"{e:.3f}",
                    f"{ang[i, 0]:.1f}", f"{ang[i, 1]:.1f}", f"{ang[i, 2]:.1f}",
                    f"{d.diagnostics.g_norm[i]:.4f}", f"{d.diagnostics.m_norm[i]:.4f}",
                    f"{d.diagnostics.gm_angle_deg[i]:.2f}", flags])
    return out


A4 = (8.27, 11.69)
"""An A4 page in inches, every page of the PDF."""

HEADER = ["#", "group", "error°", "azimuth°", "clino°", "roll°", "|G|", "|M|", "G-M°", "flags"]


def _summary(d: ReportData) -> list[tuple[str, str]]:
    r = d.result
    fig, ml = r.figures, r.ml

    def f(x: float | None, fmt: str = "{:.3f}") -> str:
        return "n/a" if x is None else fmt.format(x)

    ins: Mapping[str, float] = {} if r.crossval is None else r.crossval.in_sample
    cv: Mapping[str, float] = r.crossval or {}
    rows = [(k, v) for k, v in d.info.items()]
    if r.verdict is not None:
        rows.append(("verdict", r.verdict.level + (": " + ", ".join(r.verdict.codes)
                                                   if r.verdict.codes else "")))
    rows += [
        ("algorithm", r.algorithm + (f" ({r.choice})" if r.choice else "")),
        ("groups", f"{r.policy}; sensor set {r.sensor_set}"),
        ("settings", f"exit error {r.eps:g}, at most {r.max_iterations} iterations"
                     + "".join(f", {_setting_words(k, v)}" for k, v in r.settings.items())),
        ("iterations", f"{r.iterations} ({r.message})"),
        ("average error (TopoDroid)", f"{f(fig.delta_deg)}° ± {f(fig.delta_stddev_deg)}°, "
                                      f"max {fig.max_error_deg:.3f}°"),
        ("Heeb's delta", f"{fig.delta_bh:.3f}"),
        ("in-sample spread RMS", f"{f(ins.get('rms_deg'))}°"),
        ("cross-validated (leave one group out)",
         f"RMS {f(cv.get('rms_deg'))}°, mean {f(cv.get('mean_deg'))}°, max "
         f"{f(cv.get('max_deg'))}°"),
        ("magnetic dip", f"{fig.dip_deg:.2f}°"),
        ("roll difference", f"{f(fig.roll_diff_deg)}°"),
        ("coverage", f"raw {d.coverage.raw:.1f}%, calibrated {f(d.coverage.calibrated, '{:.1f}')}"
                     f"%, G {d.coverage.g:.1f}%, M {d.coverage.m:.1f}%, roll "
                     f"{d.coverage.roll:.1f}%"),
    ]
    if ml is not None and ml.bound_determined:
        rows.append(("uncertainty (Cramér-Rao bound)",
                     f"RMS {ml.bound_rms_deg:.3f}°, worst {f(ml.bound_max_deg)}°"))
    elif ml is not None and ml.bound_determined is False:
        rows.append(("uncertainty (Cramér-Rao bound)", NOT_DETERMINED))
    if ml is not None:
        rows.append(("outliers", ", ".join(str(i + 1) for i in ml.outliers) or "none"))
    rows.append(("coefficient block", r.coefficients.block.hex()))
    return rows


def _setting_words(key: str, value: Any) -> str:
    """An algorithm's setting in a caver's words ("nonlinear False" is a program's)."""
    if key == "nonlinear":
        return "the quadratic G term fitted" if value else "no quadratic G term"
    if key == "loss":
        return f"robust fit ({value} loss)"
    if key == "f_scale":
        return f"shots beyond {value:g} times the noise weigh less"
    if key == "outlier_threshold":
        return f"a shot is an outlier beyond {value:g} times the noise squared"
    if key == "beta":
        return f"G·M weight {value:g}"
    if key == "gamma":
        return f"group weight {value:g}"
    return f"{key.replace('_', ' ')} {value}"


def _coefficients(r: CalibrationResult) -> list[list[str]]:
    c = r.coefficients
    out = []
    for name, b, a in (("G", c.bG, c.aG), ("M", c.bM, c.aM)):
        for k in range(3):
            out.append([f"{name}{'xyz'[k]}", f"{b[k]:.4f}",
                        *(f"{a[k, j]:.4f}" for j in range(3))])
    out.append(["NL", *(f"{x:.4f}" for x in c.nL), ""])
    return out


def _verdict_html(r: CalibrationResult) -> str:
    """The verdict's reasons, each with what to do (none for a good verdict)."""
    if r.verdict is None or not r.verdict.reasons:
        return ""
    items = "".join(f"<li><b>{html.escape(x.code)}</b> ({html.escape(x.level)}): "
                    f"{html.escape(x.text)}</li>" for x in r.verdict.reasons)
    return f"<h2>Verdict: {html.escape(r.verdict.level)}</h2><ul>{items}</ul>"


def _html(d: ReportData) -> str:
    from distoxcal import __version__
    from distoxcal.report.plots import coverage_figure, histogram_figure, png_bytes

    def img(fig: Any, alt: str) -> str:
        data = base64.b64encode(png_bytes(fig)).decode()
        return f'<img alt="{alt}" src="data:image/png;base64,{data}">'

    def table(head: list[str] | None, rows: list[list[str]], cls: str = "") -> str:
        h = "".join(f"<th>{html.escape(x)}</th>" for x in head) if head else ""
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                       for row in rows)
        return f'<table class="{cls}">' + (f"<tr>{h}</tr>" if h else "") + body + "</table>"

    esc = html.escape
    summary = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in _summary(d))
    rows = _rows(d)
    flagged = sum(1 for row in rows if row[-1])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{esc(d.title)}: calibration report</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
td, th {{ border: 1px solid #ccc; padding: 2px 8px; text-align: left; font-size: 0.9em; }}
table.shots td {{ text-align: right; font-family: monospace; }}
table.shots td:last-child {{ text-align: left; color: #a40000; }}
.coeff td {{ font-family: monospace; text-align: right; }}
</style></head><body>
<h1>{esc(d.title)}</h1>
<p>Calibration report written by distoxcal {__version__} on {_dt.date.today().isoformat()};
{len(d.shots)} shots, {flagged} flagged.</p>
<table>{summary}</table>
{_verdict_html(d.result)}
<h2>Coefficients</h2>
{table(["", "b", "A x", "A y", "A z"], _coefficients(d.result), "coeff")}
<h2>Errors</h2>
{img(histogram_figure(d.result), "error histogram")}
<h2>Coverage</h2>
{img(coverage_figure(d.coverage), "raw coverage discs")}
{img(coverage_figure(d.coverage, calibrated=True), "calibrated coverage discs")}
<h2>Shots</h2>
{table(HEADER, rows, "shots")}
</body></html>
"""


def _pdf(d: ReportData, path: Path) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    from distoxcal.report.plots import _plt, draw_coverage, draw_histogram, plain_text

    plt = _plt()
    with plain_text(), PdfPages(path) as pdf:
        fig = plt.figure(figsize=A4)
        fig.text(0.07, 0.95, d.title, fontsize=18, weight="bold")
        y = 0.91
        for k, v in _summary(d):
            # at spaces, never inside a word ("firm ware", "rol l"); a hex block has none
            keys, values = textwrap.wrap(k, 30) or [""], textwrap.wrap(v, 52) or [""]
            for n in range(max(len(keys), len(values))):
                if n < len(keys):
                    fig.text(0.07, y, keys[n], fontsize=9, weight="bold")
                if n < len(values):
                    fig.text(0.40, y, values[n], fontsize=9, family="monospace")
                y -= 0.022
        y -= 0.02
        fig.text(0.07, y, "Coefficients (b, then the matrix row)", fontsize=11, weight="bold")
        for row in _coefficients(d.result):
            y -= 0.022
            fig.text(0.07, y, "  ".join(f"{c:>8}" for c in row), fontsize=9, family="monospace")
        pdf.savefig(fig)
        plt.close(fig)
        # the figures on one A4 page, as every other page: the histogram, then both coverages
        fig = plt.figure(figsize=A4)
        grid = fig.add_gridspec(3, 2, left=0.1, right=0.92, top=0.95, bottom=0.05,
                                hspace=0.6, wspace=0.1)
        draw_histogram(fig.add_subplot(grid[0, :]), d.result)
        for at, calibrated in ((1, False), (2, True)):
            axes = [fig.add_subplot(grid[at, k]) for k in (0, 1)]
            title = draw_coverage(axes, d.coverage, calibrated=calibrated)
            axes[0].annotate(title, (1.05, 1.2), xycoords="axes fraction", ha="center",
                             fontsize=11)
        pdf.savefig(fig)
        plt.close(fig)
        rows = _rows(d)
        per_page = 45
        for start in range(0, len(rows), per_page):
            fig = plt.figure(figsize=A4)
            ax = fig.add_axes((0.03, 0.03, 0.94, 0.94))
            ax.set_axis_off()
            widths = [0.05, 0.06, 0.07, 0.08, 0.07, 0.07, 0.08, 0.08, 0.07, 0.27]
            t = ax.table(cellText=rows[start:start + per_page], colLabels=HEADER,
                         loc="upper center", cellLoc="right", colWidths=widths)
            t.auto_set_font_size(False)
            t.set_fontsize(6.5)
            t.scale(1, 1.2)
            pdf.savefig(fig)
            plt.close(fig)


def write_report(d: ReportData, path: str | os.PathLike[str], *,
                 format: str | None = None) -> Path:
    """Write the report as HTML or PDF (by ``format`` or the suffix), atomically."""
    p = Path(path)
    fmt = format or ("pdf" if p.suffix.lower() == ".pdf" else "html")
    if fmt not in ("html", "pdf"):
        from distoxcal.errors import OptionError

        raise OptionError("format", fmt, ["html", "pdf"])
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        if fmt == "html":
            tmp.write_text(_html(d), encoding="utf-8")
        else:
            _pdf(d, tmp)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p
