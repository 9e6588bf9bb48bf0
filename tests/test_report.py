"""The PDF report as a caver prints it: every page A4, its words whole, whole shots counted."""

from __future__ import annotations

import pytest
from pypdf import PdfReader

import distoxcal
from distoxcal.cli.main import main

from .conftest import DATA

A4_PT = (595.3, 841.9)  # 210 x 297 mm


@pytest.fixture(scope="module")
def pdf(tmp_path_factory: pytest.TempPathFactory) -> PdfReader:
    tmp = tmp_path_factory.mktemp("report")
    db = str(tmp / "store.sqlite")
    for argv in (["instrument", "add", "DistoX-10783", "--family", "x310", "--firmware", "2.5"],
                 ["calib", "import", str(DATA / "real/distox2-a.csv"), "--name", "january",
                  "--instrument", "DistoX-10783"],
                 ["calib", "compute", "january", "--algorithm", "ml"],
                 ["calib", "report", "january", "-o", str(tmp / "january.pdf")]):
        assert main(["--db", db, *argv]) == 0, argv
    return PdfReader(tmp / "january.pdf")


def test_every_page_is_a4(pdf: PdfReader) -> None:
    # issue 26, 13: the figures' pages were 432x187 and 432x238 pt among A4 pages
    sizes = [(float(p.mediabox.width), float(p.mediabox.height)) for p in pdf.pages]
    assert len(sizes) >= 3
    for w, h in sizes:
        assert (w, h) == pytest.approx(A4_PT, abs=1.0), sizes


def test_the_report_s_words_are_whole(pdf: PdfReader) -> None:
    # issue 26, 13: "firm ware", "rol l 97.0%" (the summary was cut every 52 characters)
    words = pdf.pages[0].extract_text().split()
    for want in ("firmware", "roll", "DistoX-10783", "january", "coverage"):
        assert want in words, (want, words)
    # issue 26, 11: the settings in words, not as the program's names
    text = " ".join(words)
    for jargon in ("nonlinear False", "f_scale", "outlier_threshold", "eps 1e-06"):
        assert jargon not in text, jargon


def test_the_histogram_counts_whole_shots() -> None:
    # issue 26, 13: its axis read 2.5, 7.5 shots
    from distoxcal.report.plots import histogram_figure

    s = distoxcal.load(DATA / "real/distox2-a.csv")
    fig = histogram_figure(distoxcal.calibrate(s, algorithm="linear"))
    ax = fig.axes[0]
    fig.canvas.draw()
    lo, hi = ax.get_ylim()
    ticks = [t for t in ax.get_yticks() if lo <= t <= hi]
    assert len(ticks) >= 3 and all(float(t).is_integer() for t in ticks), ticks

