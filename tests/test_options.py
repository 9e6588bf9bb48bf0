"""A result gives back the options it was computed with (``CalibrationResult.options``), and
whoever computes it again (the report's cross-validation, ``calib crossval``, the web's
figures) uses them all: issue 22, "facts once"."""

from __future__ import annotations

import numpy as np
import pytest

import distoxcal
from distoxcal.calibrate import cross_validate

from .conftest import DATA


@pytest.fixture(scope="module")
def shots() -> distoxcal.Shots:
    return distoxcal.load(DATA / "real" / "distox2-a.csv")


@pytest.mark.parametrize("options", [
    {"algorithm": "ml", "outlier_threshold": 4.0, "loss": "huber", "f_scale": 2.0},
    {"algorithm": "ml", "nonlinear": True},
    {"algorithm": "min", "beta": 2.0, "gamma": 0.1},
    {"algorithm": "linear", "axes": "gy,gx,gz,my,mx,mz", "eps": 1e-5},
])
def test_computing_again_with_the_options_gives_the_same_result(
        shots: distoxcal.Shots, options: dict[str, object]) -> None:
    r = distoxcal.calibrate(shots, groups="angle", crossval=False, **options)
    again = distoxcal.calibrate(shots, **r.options())
    assert again.coefficients.block == r.coefficients.block
    assert np.array_equal(again.groups, r.groups) and again.algorithm == r.algorithm
    assert {k: v for k, v in r.options().items() if k in options} == options


def test_the_report_cross_validates_with_the_outlier_threshold(shots: distoxcal.Shots) -> None:
    from distoxcal.report.calibration import report_data

    r = distoxcal.calibrate(shots, algorithm="ml", groups="four", outlier_threshold=4.0)
    assert r.crossval is None
    want = cross_validate(shots, algorithm="ml", groups="four", outlier_threshold=4.0)
    default = cross_validate(shots, algorithm="ml", groups="four")
    assert want["crossval"]["rms_deg"] != pytest.approx(default["crossval"]["rms_deg"])
    got = report_data(shots, r).result.crossval
    assert got is not None and got.logo["rms_deg"] == pytest.approx(want["crossval"]["rms_deg"])
