"""calibrate(site=, date=): the site's field weighs in the verdict and goes into the settings."""

from __future__ import annotations

import pytest

from distoxcal.errors import OptionError

from ..conftest import DATA


def test_calibrate_takes_the_site_for_its_verdict() -> None:
    import distoxcal

    f = DATA / "external/ponycal-lwb-rr1/LWB-RR1-gyflip.csv"
    r = distoxcal.calibrate(f, algorithm="linear", site="47.5,13.6,1600", date="2022-07-01")
    assert r.settings["site"] == "47.5,13.6,1600"
    assert r.settings["date"] == pytest.approx(2022.5, abs=0.01)
    assert r.verdict is not None
    assert "dip-mismatch" not in [x.code for x in r.verdict.reasons]  # 66.8 against 63.9
    # The same calibration said to be from the southern hemisphere: the dips disagree.
    far = distoxcal.calibrate(f, algorithm="linear", site="-30,20", date=2012.0)
    assert far.verdict is not None
    assert "dip-mismatch" in [x.code for x in far.verdict.reasons]
    with pytest.raises(OptionError) as e:
        distoxcal.calibrate(f, date="2022-07-01")
    assert e.value.option == "date"
    with pytest.raises(OptionError) as e:
        distoxcal.calibrate(f, site="47.5,400")
    assert e.value.option == "site"
