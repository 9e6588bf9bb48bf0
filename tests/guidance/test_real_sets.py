"""The real calibration sets replayed shot by shot through the guide, in the order taken.

Where the stop rule holds, the calibration at the stop must agree with the full set's within the
stop's own figure: the RMS direction error it says a calibration of those shots stays within 19
times in 20. For LWB-RR1-gyflip, whose targets were surveyed, both are checked against them.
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


def replay(shots: distoxcal.Shots) -> Guide | None:
    """The guide at the shot where its stop rule first holds (None: it never does)."""
    guide = Guide()
    for raw in shots.raw.tolist():
        if guide.add(raw).stop.ready:
            return guide
    return None


@pytest.mark.parametrize("name", list(SETS))
def test_the_stop_on_a_real_set_is_within_its_own_figure_of_the_full_set(name: str) -> None:
    shots = distoxcal.load(SETS[name])
    guide = replay(shots)
    if guide is None:
        # distox2-b never stops within its 56 shots (its own noise keeps the bound high): the
        # rule not holding is no wrong stop. The others must stop before the end.
        assert name == "distox2-b"
        return
    fit = guide.last.fit
    assert fit is not None and guide.last.n_shots < len(shots)
    assert rms_between(fit.coefficients, ml(shots)) <= fit.bound_rms95_deg, name
    if name == "LWB-RR1-gyflip":
        targets = read_group_targets(PONY / "truth.csv")
        got = check_targets(shots, targets, {"stop": ml(guide.shots()), "full": ml(shots)})
        stop, full = (c.targets.rms_deg for c in got.checks if c.targets is not None)
        assert abs(stop - full) <= 0.05, (stop, full)
