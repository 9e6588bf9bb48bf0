"""The real calibration sets replayed shot by shot through the guide, in the order taken.

Where the stop rule holds (and where the bound alone would have stopped, the coverage aside),
the calibration at the stop must agree with the full set's within the stop's own figure: the
RMS direction error it says a calibration of those shots stays within 19 times in 20. For
LWB-RR1-gyflip, whose targets were surveyed, both are checked against them.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.guidance import Guide
from distoxcal.simulate import Truth
from distoxcal.standard import sensor_frame
from distoxcal.targets import check_targets, read_group_targets

DATA = Path(__file__).parent.parent / "data"
PONY = DATA / "external" / "ponycal-lwb-rr1"
SETS = {"distox2-a": DATA / "real" / "distox2-a.csv",
        "distox2-b": DATA / "real" / "distox2-b.csv",
        "tl2012-a": DATA / "external" / "topolinux-log-2012" / "tl2012-a.csv",
        "tl2012-b": DATA / "external" / "topolinux-log-2012" / "tl2012-b.csv",
        "LWB-RR1-gyflip": PONY / "LWB-RR1-gyflip.csv"}


def ml(shots: distoxcal.Shots) -> distoxcal.CalibrationResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return distoxcal.calibrate(shots, algorithm="ml", crossval=False)


def rms_between(a: distoxcal.Coefficients, full: distoxcal.CalibrationResult,
                n: int = 2000) -> float:
    """The RMS angle (degrees) between the directions two calibrations give over the sphere:
    readings made from uniformly random orientations by inverting the full set's."""
    c = full.coefficients
    truth = Truth(c.aG, c.bG, c.aM, c.bM, np.zeros(3), float(full.figures.dip_deg))
    rng = np.random.default_rng(1)
    az, cl = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n))
    g, m = sensor_frame(az, cl, rng.uniform(0, 2 * np.pi, n), np.radians(truth.dip))
    raw = truth.raw(g, m)

    def units(angles: np.ndarray) -> np.ndarray:
        a, b = np.radians(angles[:, 0]), np.radians(angles[:, 1])
        return np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], axis=1)

    cos = np.sum(units(a.angles(raw)) * units(c.angles(raw)), axis=1)
    return float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(cos, -1, 1)) ** 2))))


def replay(shots: distoxcal.Shots, *, coverage: bool = True) -> Guide | None:
    """The guide at the shot where its stop rule first holds (None: it never does); without
    ``coverage``, where all of it but the angle coverage holds (the stop of the bound alone)."""
    guide = Guide()
    for raw in shots.raw.tolist():
        s = guide.add(raw).stop
        if s.ready or (not coverage and s.bound_ok and s.groups_ok and s.verdict_ok):
            return guide
    return None


# Where the rule stops (shots kept), and where the bound alone would have: the sets whose own
# full design stays under TopoDroid's 95% angle coverage (tl2012-a 79.6%, tl2012-b 76.5%,
# LWB-RR1-gyflip 84.4%) are never enough, and distox2-b's noise keeps its bound up.
STOPS = {"distox2-a": (53, 48), "distox2-b": (None, None), "tl2012-a": (None, 43),
         "tl2012-b": (None, 36), "LWB-RR1-gyflip": (None, 37)}


@pytest.mark.parametrize("name", list(SETS))
def test_the_stop_on_a_real_set_is_within_its_own_figure_of_the_full_set(name: str) -> None:
    shots = distoxcal.load(SETS[name])
    full = ml(shots)
    for coverage, expected in zip((True, False), STOPS[name], strict=True):
        guide = replay(shots, coverage=coverage)
        assert (None if guide is None else guide.last.n_shots) == expected
        if guide is None:
            continue
        fit = guide.last.fit
        assert fit is not None
        assert rms_between(fit.coefficients, full) <= fit.bound_rms95_deg, (name, coverage)
        if name == "LWB-RR1-gyflip":
            targets = read_group_targets(PONY / "truth.csv")
            got = check_targets(shots, targets, {"stop": ml(guide.shots()), "full": full})
            stop, whole = (c.targets.rms_deg for c in got.checks if c.targets is not None)
            assert abs(stop - whole) <= 0.05, (stop, whole)
