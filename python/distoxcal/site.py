"""The calibration site: where and when, and the Earth's field the World Magnetic Model expects.

A calibration fits the dip of the magnetic field it was taken in; where the site is known, the
World Magnetic Model (NOAA and the British Geological Survey, via the ``pygeomag`` package) says
what that dip should be, how strong the field is, and the declination that turns the
instrument's magnetic azimuths into true ones. A fitted dip far from the expected one means iron
near the calibration site, or a calibration that is wrong.

>>> s = Site.parse("47.5,13.6,1600")
>>> s.latitude_deg, s.longitude_deg, s.altitude_m
(47.5, 13.6, 1600.0)
>>> dip, total, decl = expected_field(s, "2022-07-01")
>>> round(dip, 1), round(total / 1000, 1), round(decl, 1)
(63.9, 48.6, 4.3)
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from distoxcal.errors import OptionError

__all__ = ["MODELS", "ExpectedField", "Site", "decimal_year", "expected_field",
           "field_at", "file_date", "parse_date"]

#: The World Magnetic Model's releases: (first year, last year, coefficient file of pygeomag).
MODELS = ((2010.0, 2015.0, "wmm/WMM_2010.COF"), (2015.0, 2020.0, "wmm/WMM_2015v2.COF"),
          (2020.0, 2025.0, "wmm/WMM_2020.COF"), (2025.0, 2030.0, "wmm/WMM_2025.COF"))

_SITE = "LAT,LON[,ALT]: latitude and longitude in degrees (north and east positive), " \
        "altitude in metres (e.g. 47.5,13.6,1600)"


@dataclass(frozen=True)
class Site:
    """Where a calibration was taken: latitude and longitude (degrees), altitude (metres)."""

    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0

    def __post_init__(self) -> None:
        for name, v, lo, hi in (("latitude", self.latitude_deg, -90.0, 90.0),
                                ("longitude", self.longitude_deg, -180.0, 360.0),
                                ("altitude", self.altitude_m, -1000.0, 850000.0)):
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise OptionError("site", str(self), f"a {name} from {lo:g} to {hi:g}")
        object.__setattr__(self, "latitude_deg", float(self.latitude_deg))
        object.__setattr__(self, "longitude_deg", float(self.longitude_deg))
        object.__setattr__(self, "altitude_m", float(self.altitude_m))

    @classmethod
    def parse(cls, text: str | Site, *, option: str = "site") -> Site:
        """``"LAT,LON"`` or ``"LAT,LON,ALT"``; raises OptionError naming ``option``."""
        if isinstance(text, Site):
            return text
        if not isinstance(text, str):
            raise OptionError(option, text, _SITE)
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (2, 3):
            raise OptionError(option, text, _SITE)
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise OptionError(option, text, _SITE) from None
        try:
            return cls(*vals)
        except OptionError as e:
            raise OptionError(option, text, f"{_SITE}; {e.args[0].split('expected ', 1)[-1]}") \
                from None

    def __str__(self) -> str:
        return f"{self.latitude_deg:g},{self.longitude_deg:g},{self.altitude_m:g}"

    def to_dict(self) -> dict[str, float]:
        """A JSON-ready dict."""
        return {"latitude_deg": self.latitude_deg, "longitude_deg": self.longitude_deg,
                "altitude_m": self.altitude_m}


@dataclass(frozen=True)
class ExpectedField:
    """The field the model expects at a site and date.

    ``dip_deg`` is the inclination (down positive, as the calibration's dip), ``total_nT`` the
    field strength, ``declination_deg`` the angle from true to magnetic north (east positive):
    true azimuth = magnetic azimuth + declination.
    """

    site: Site
    date: float
    model: str
    dip_deg: float
    total_nT: float  # noqa: N815 - the unit's spelling
    declination_deg: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"site": self.site.to_dict(), "date": self.date, "model": self.model,
                "dip_deg": self.dip_deg, "total_nT": self.total_nT,
                "declination_deg": self.declination_deg}

    def compare(self, calibrated_dip_deg: float) -> dict[str, Any]:
        """The calibrated dip against the expected one: ``{"expected", "calibrated",
        "difference_deg", "declination_deg", ...}``."""
        return {**self.to_dict(), "calibrated_dip_deg": float(calibrated_dip_deg),
                "dip_difference_deg": float(calibrated_dip_deg) - self.dip_deg}

    def describe(self, calibrated_dip_deg: float) -> str:
        """One line for a caver: the calibrated dip against this one, and the declination."""
        return (f"Dip {calibrated_dip_deg:.2f}° against {self.dip_deg:.2f}° expected at "
                f"{self.site} ({self.model}, {self.date:.2f}; field {self.total_nT / 1000:.1f} "
                f"µT); declination for the survey {self.declination_deg:+.2f}°")


def parse_date(value: str | _dt.date | float | None, *, option: str = "date") -> float:
    """A date as a decimal year: ``YYYY-MM-DD``, ``YYYY-MM``, a date, or a year such as 2022.5.

    None means today.
    """
    if value is None:
        return decimal_year(_dt.datetime.now(_dt.UTC).date())
    if isinstance(value, _dt.datetime):
        return decimal_year(value.date())
    if isinstance(value, _dt.date):
        return decimal_year(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise OptionError(option, value, "a date such as 2022-07-01, or a year")
        return float(value)
    if isinstance(value, str):
        v = value.strip()
        m = (re.fullmatch(r"(\d{4})-(\d{1,2})(?:-(\d{1,2}))?", v)
             or re.fullmatch(r"(\d{4})[./](\d{1,2})[./](\d{1,2})", v))  # TopoDroid's dots
        try:
            if m:
                return decimal_year(_dt.date(int(m.group(1)), int(m.group(2)),
                                             int(m.group(3) or 1)))
            if re.fullmatch(r"\d{4}(\.\d+)?", v):
                return float(v)
        except ValueError:
            pass
    raise OptionError(option, value, "a date such as 2022-07-01, 2022-07 or 2022.5")


def file_date(value: Any, *, option: str = "date") -> float | None:
    """A file's or a calibration's date as a decimal year, or None where it has none.

    A date that is there but is no date (``yesterday``, ``NaN``, ``2026-13-45``) is an
    :class:`OptionError`, never taken as today's: the field model depends on it.
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    return parse_date(value if isinstance(value, (str, _dt.date, float, int)) else str(value),
                      option=option)


def decimal_year(d: _dt.date) -> float:
    """The date as a year with a fraction, as the magnetic models take it (2022-07-02: 2022.5)."""
    start = _dt.date(d.year, 1, 1)
    days = (_dt.date(d.year + 1, 1, 1) - start).days
    return d.year + (d - start).days / days


@lru_cache(maxsize=8)
def _model(coefficients: str) -> Any:
    from pygeomag import GeoMag  # type: ignore[import-untyped]

    return GeoMag(coefficients_file=coefficients)


def field_at(site: Site | str, date: str | _dt.date | float | None = None) -> ExpectedField:
    """The field the World Magnetic Model expects at ``site`` on ``date`` (default today).

    Raises
    ------
    OptionError
        A malformed site or date, or a date outside the model (2010 to 2030).

    """
    s = Site.parse(site)
    year = parse_date(date)
    cof = next((c for first, last, c in MODELS if first <= year < last), None)
    if cof is None:
        raise OptionError("date", date, f"a date from {MODELS[0][0]:.0f} to "
                          f"{MODELS[-1][1]:.0f}, the years the World Magnetic Model covers")
    g = _model(cof)
    lon = s.longitude_deg - 360.0 if s.longitude_deg > 180.0 else s.longitude_deg
    r = g.calculate(glat=s.latitude_deg, glon=lon, alt=s.altitude_m / 1000.0, time=year)
    return ExpectedField(site=s, date=year, model=str(g.model), dip_deg=float(r.i),
                         total_nT=float(r.f), declination_deg=float(r.d))


def expected_field(site: Site | str, date: str | _dt.date | float | None = None
                   ) -> tuple[float, float, float]:
    """``(dip_deg, total_nT, declination_deg)`` the model expects at ``site`` on ``date``."""
    f = field_at(site, date)
    return f.dip_deg, f.total_nT, f.declination_deg
