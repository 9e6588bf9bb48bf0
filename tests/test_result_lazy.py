"""The result a calibration returns takes the engine's figures from its fit when first read
(issue 22, speed): whichever is read first, every value is the engine's, and the result behaves
as the frozen value built from them at once."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import distoxcal
from distoxcal import _core
from distoxcal.result import CalibrationResult

from .conftest import DATA

FIELDS = ("iterations", "converged", "message", "eps", "max_iterations", "coefficients",
          "figures", "saturated", "g_zero", "algorithm", "policy", "groups", "settings", "ml",
          "min", "crossval", "warnings", "choice", "candidates", "format_version")
FIGURES = ("delta_deg", "delta_stddev_deg", "max_error_deg", "delta_bh", "dip_deg",
           "roll_diff_deg", "roll_diff_topodroid_deg")


@pytest.fixture(scope="module")
def shots() -> distoxcal.Shots:
    return distoxcal.load(DATA / "real/distox2-a.csv")


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def _as_engine_gave(r: CalibrationResult, d: _core.Fit) -> None:
    """Every value of ``r`` that comes from the engine is the one its fit ``d`` gave."""
    for name in ("iterations", "converged", "message", "eps", "max_iterations", "saturated",
                 "g_zero"):
        assert _same(getattr(r, name), getattr(d, name)), name
    assert _same(r.coefficients.vector, d.coefficients)
    assert r.coefficients.block == d.block
    for name in FIGURES:
        assert _same(getattr(r.figures, name), getattr(d, name)), name
    assert _same(r.figures.shot_errors_deg, d.shot_errors_deg)


@pytest.mark.parametrize("first", FIELDS)
def test_any_field_read_first_gives_the_engines_values(shots: distoxcal.Shots,
                                                        first: str) -> None:
    g = distoxcal.calibrate(shots, algorithm="linear", groups="four").groups
    d = _core.fit(shots.raw_f64, g, shots.status, algorithm="linear")
    r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    getattr(r, first)
    _as_engine_gave(r, d)
    assert (r.algorithm, r.policy, r.ml, r.min, r.crossval, r.warnings) == (
        "linear", "four", None, None, None, ())
    assert dict(r.settings) == {"nonlinear": False}
    assert np.array_equal(r.groups, g)


@pytest.mark.parametrize("algorithm", ["linear", "min", "ml"])
def test_a_fresh_result_is_the_value_of_its_dict(shots: distoxcal.Shots, algorithm: str) -> None:
    # to_dict, repr, replace and equality read a result not read before as one built at once
    r = distoxcal.calibrate(shots, algorithm=algorithm, groups="four", crossval=True)
    again = distoxcal.calibrate(shots, algorithm=algorithm, groups="four", crossval=True)
    built = CalibrationResult.from_dict(again.to_dict())
    assert repr(distoxcal.calibrate(shots, algorithm=algorithm, groups="four")) == repr(built)
    assert r == built
    replaced = distoxcal.calibrate(shots, algorithm=algorithm, groups="four",
                                   crossval=True).with_warnings("more")
    assert replaced.warnings == (*built.warnings, "more")
    assert replaced.coefficients.block == built.coefficients.block
    assert replaced.to_dict()["shot_errors_deg"] == built.to_dict()["shot_errors_deg"]


def test_a_missing_attribute_is_an_attribute_error(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    assert not hasattr(r, "delta_deg")  # a figure lives in r.figures
    with pytest.raises(AttributeError, match="'CalibrationResult' object has no attribute 'x'"):
        r.x  # type: ignore[attr-defined]  # noqa: B018
    assert r.iterations > 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.iterations = 1  # type: ignore[misc]
