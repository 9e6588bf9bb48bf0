"""The site: the World Magnetic Model against its own published test values, and parsing."""

from __future__ import annotations

import datetime as dt
import math

import pytest

from distoxcal.errors import OptionError
from distoxcal.site import Site, decimal_year, expected_field, field_at, parse_date

from ..conftest import DATA


def published() -> list[list[float]]:
    lines = (DATA / "external/wmm/test-values.csv").read_text().splitlines()
    rows = [ln for ln in lines if ln and not ln.startswith("#")]
    return [[float(v) for v in r.split(",")] for r in rows[1:]]


def test_all_published_values_are_here() -> None:
    assert len(published()) == 24


@pytest.mark.parametrize("row", published(), ids=lambda r: f"{r[0]}-{r[1]:g}km-{r[2]:g}-{r[3]:g}")
def test_model_matches_its_published_test_values(row: list[float]) -> None:
    year, alt_km, lat, lon, d, i, f = row
    site = Site(lat, lon if lon <= 180 else lon - 360, alt_km * 1000.0)
    dip, total, decl = expected_field(site, year)
    # The values are published to 0.01 deg and 0.1 nT (WMM2010 and WMM2020 reports).
    assert decl == pytest.approx(d, abs=0.0051)
    assert dip == pytest.approx(i, abs=0.0051)
    assert total == pytest.approx(f, abs=0.051)


def wmm2025() -> list[list[float]]:
    lines = (DATA / "external/wmm/wmm2025-declination.csv").read_text().splitlines()
    rows = [ln for ln in lines if ln and not ln.startswith("#")]
    return [[float(v) for v in r.split(",")] for r in rows[1:]]


def test_wmm2025_declinations_match_the_published_values() -> None:
    rows = wmm2025()
    assert len(rows) == 40
    for year, alt_km, lat, lon, d in rows:
        f = field_at(Site(lat, lon, alt_km * 1000.0), year)
        assert f.model == "WMM-2025"
        assert f.declination_deg == pytest.approx(d, abs=0.0051), (year, lat, lon)


def test_the_model_follows_the_date() -> None:
    assert field_at("45,10", 2012.5).model == "WMM-2010"
    assert field_at("45,10", "2017-03-01").model.startswith("WMM-2015")
    assert field_at("45,10", dt.date(2021, 1, 1)).model == "WMM-2020"
    assert field_at("45,10", "2026-06").model == "WMM-2025"
    with pytest.raises(OptionError, match="2010 to 2030"):
        field_at("45,10", "2008-05-01")


def test_site_parsing() -> None:
    assert Site.parse("47.5, 13.6") == Site(47.5, 13.6, 0.0)
    assert str(Site.parse("47.5,13.6,1600")) == "47.5,13.6,1600"
    for bad in ("47.5", "a,b", "95,10", "45,10,900000", "1,2,3,4"):
        with pytest.raises(OptionError) as e:
            Site.parse(bad)
        assert e.value.option == "site" and e.value.value == bad


def test_dates() -> None:
    assert parse_date("2022-07-02") == pytest.approx(2022.5, abs=0.002)
    assert parse_date("2020-01") == 2020.0
    assert parse_date(2022.25) == 2022.25
    assert decimal_year(dt.date(2024, 12, 31)) == pytest.approx(2024 + 365 / 366)
    assert math.isfinite(parse_date(None))
    for bad in ("2022-13-01", "yesterday", "22-01-01"):
        with pytest.raises(OptionError) as e:
            parse_date(bad)
        assert e.value.value == bad


def test_comparison_with_a_calibrated_dip() -> None:
    f = field_at("47.5,13.6,1600", "2022-07-01")
    c = f.compare(66.0)
    assert c["dip_difference_deg"] == pytest.approx(66.0 - f.dip_deg)
    assert c["model"] == "WMM-2020" and c["site"]["altitude_m"] == 1600.0



def test_file_dates_and_the_line_for_a_caver() -> None:
    from distoxcal.site import file_date

    assert file_date("2022-07-02") == pytest.approx(2022.5, abs=0.002)
    assert file_date(None) is None and file_date("") is None
    # a date that is there but is no date is refused, never taken as today's (issue 21, item 11)
    with pytest.raises(OptionError, match="garbage"):
        file_date("garbage")
    f = field_at("47.5,13.6,1600", "2022-07-01")
    line = f.describe(66.0)
    assert line.startswith("Dip 66.00° against 63.91° expected at 47.5,13.6,1600 (WMM-2020")
    assert line.endswith("declination for the survey +4.31°")
