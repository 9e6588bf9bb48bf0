"""The bodies the JSON API takes, as pydantic models: the OpenAPI schema is made from them.

Every field is checked here, before the store is touched: bad input is refused with 422 and the
field named in ``detail[].loc``, which the pages show next to the field.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from distoxcal.calibrate import ALGORITHMS, POLICIES
from distoxcal.errors import OptionError
from distoxcal.grouping import DEFAULT_TOLERANCE, check_tolerance
from distoxcal.instruments import FAMILIES, FAMILY_KEYS
from distoxcal.instruments import family as family_of
from distoxcal.sim_change import parse_change
from distoxcal.store import ALGORITHM_CHOICES, GROUP_POLICIES

__all__ = [
    "MAX_ID",
    "MAX_ITERATIONS",
    "CalibrationChange",
    "CalibrationNew",
    "Compute",
    "Connect",
    "Download",
    "GroupEdit",
    "InstrumentChange",
    "InstrumentNew",
    "Mode",
    "Regroup",
    "SeqList",
    "Unfinished",
    "Upload",
    "UploadCheck",
]

MAX_ID = 2**63 - 1
"""The largest id or shot number SQLite holds."""
MAX_ITERATIONS = 100_000
"""The largest iteration limit the workbench takes (a run is synchronous)."""
MAX_GROUP = 2**31 - 1
"""Groups are 32-bit signed integers, as in TopoDroid."""


def _change(value: str) -> str:
    try:
        return parse_change(value).text()
    except OptionError as e:
        raise ValueError(f"{value!r}: expected {e.expected}") from None


def _text(value: str) -> str:
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("text must be valid Unicode (no lone surrogates)") from None
    if "\x00" in value:
        raise ValueError("text must not contain NUL characters")
    return value


def _family(value: str) -> str:
    try:
        return family_of(value).key
    except OptionError:
        raise ValueError(f"not a family: one of {', '.join(FAMILY_KEYS)}") from None


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    return value


Text = Annotated[str, Field(max_length=2000), AfterValidator(_text)]
Name = Annotated[str, Field(min_length=1, max_length=200), AfterValidator(_text)]
Id = Annotated[int, Field(ge=1, le=MAX_ID)]
Group = Annotated[int, Field(ge=-MAX_GROUP - 1, le=MAX_GROUP)]
Eps = Annotated[float, Field(gt=0, le=1.0), AfterValidator(_finite)]
Iterations = Annotated[int, Field(ge=1, le=MAX_ITERATIONS)]
Tolerance = Annotated[float, Field(ge=0, le=180), AfterValidator(_finite),
                     AfterValidator(check_tolerance)]  # the bounds shown on the API page
Family = Annotated[str, Field(max_length=40), AfterValidator(_family)]
StoreAlgorithm = Literal[ALGORITHM_CHOICES]  # type: ignore[valid-type]
Algorithm = Literal[ALGORITHMS]  # type: ignore[valid-type]
Policy = Literal[POLICIES]  # type: ignore[valid-type]
GroupPolicy = Literal[GROUP_POLICIES]  # type: ignore[valid-type]
_TALKING = tuple(k for k, f in FAMILIES.items() if f.talks)
DeviceFamily = Literal[_TALKING]  # type: ignore[valid-type]


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


AxisMap = Annotated[str, Field(max_length=200), AfterValidator(_text)]
"""An axis map such as ``gx,-gy,gz,mx,my,mz`` (:class:`distoxcal.axes.Axes`); "" or "none": no
map. The store checks it."""
SiteText = Annotated[str, Field(max_length=200), AfterValidator(_text)]
"""A site as ``LAT,LON[,ALT]`` (:class:`distoxcal.site.Site`); "" or "none": no site. The store
checks it."""


class InstrumentNew(_Body):
    """A new instrument."""

    name: Name
    family: Family = "other"
    address: Text | None = None
    firmware: Text | None = None
    comment: Text = ""
    axes: AxisMap | None = None
    """The axis map of its first sensor set, applied to every computation of its calibrations."""
    axes2: AxisMap | None = None
    """The axis map of its second sensor set."""


class InstrumentChange(_Body):
    """Changes to an instrument; fields left out stay as they are."""

    name: Name | None = None
    family: Family | None = None
    address: Text | None = None
    firmware: Text | None = None
    comment: Text | None = None
    axes: AxisMap | None = None
    axes2: AxisMap | None = None


class CalibrationNew(_Body):
    """A new, empty calibration."""

    name: Name
    instrument_id: Id
    date: Text | None = None
    comment: Text = ""
    algorithm: StoreAlgorithm = "auto"
    sensors: Literal[1, 2] = 1
    groups: Policy | None = None
    eps: Eps | None = None
    max_iterations: Iterations | None = None


class CalibrationChange(_Body):
    """Changes to a calibration; fields left out stay as they are."""

    name: Name | None = None
    date: Text | None = None
    comment: Text | None = None
    algorithm: StoreAlgorithm | None = None
    groups: Policy | None = None
    eps: Eps | None = None
    max_iterations: Iterations | None = None
    site: SiteText | None = None
    """Where it was taken: its verdict weighs the dip the site expects."""


class SeqList(_Body):
    """Shot numbers."""

    seqs: list[Id] = Field(min_length=1, max_length=100_000)


class GroupEdit(_Body):
    """The datum dialog: a shot's new group, then optionally a regroup from that shot on."""

    group: Group
    regroup: GroupPolicy | Literal["none"] = "none"
    tolerance: Tolerance = DEFAULT_TOLERANCE


class Regroup(_Body):
    """Groups by policy, from the beginning or from a shot; or every group reset to 0."""

    policy: GroupPolicy | Literal["reset"] = "four"
    from_seq: Id | None = None
    start_group: Group | None = None
    tolerance: Tolerance = DEFAULT_TOLERANCE


class Compute(_Body):
    """A computation; options left out come from the calibration, then the defaults."""

    algorithm: Algorithm | None = None
    groups: Policy | None = None
    eps: Eps | None = None
    max_iterations: Iterations | None = None
    sensor_set: Literal[1, 2] | None = None
    axes: AxisMap | None = None
    """This computation's axis map (as ``calibrate --axes``), in place of the instrument's."""
    axes2: AxisMap | None = None
    """The same for the second sensor set."""


class Connect(_Body):
    """Connect to an instrument: a serial port, a BLE address, or a simulated instrument."""

    family: DeviceFamily | None = None
    """None: the store's instrument's, else, on a serial port, the one its firmware tells (a
    DistoX A3 or a DistoX2); a BLE or a simulated instrument needs it."""
    transport: Literal["serial", "ble", "simulated"]
    port: Text | None = None
    address: Text | None = None
    instrument_id: Id | None = None
    shot_interval: Annotated[float, Field(gt=0, le=60)] | None = 1.0
    """Simulated instrument: seconds between shots in calibration mode (None: all at once)."""
    seed: Annotated[int, Field(ge=0, le=2**31)] = 1
    """Simulated instrument: the seed of its shots."""
    change: Annotated[str, Field(max_length=100), AfterValidator(_change)] | None = None
    """Simulated instrument: a change since its calibration that its shots carry,
    ``KIND:SIZE[:X,Y,Z]`` (``hard-iron:1``: a battery worth 1 degree RMS; None: unchanged)."""


class Mode(_Body):
    """Calibration mode on or off."""

    on: bool


class Download(_Body):
    """Download calibration shots into a calibration, or into a new one of that name."""

    calibration_id: Id | None = None
    new_name: Name | None = None
    count: Annotated[int, Field(ge=1, le=10_000)] | None = None
    idle: Annotated[float, Field(ge=0, le=3600)] = 0.0
    """Stop after this many seconds without a shot; 0: until stopped."""
    add_instrument: bool = False
    """A new calibration on an instrument the store does not know: add it (else refused)."""
    mode: bool = False
    """Switch calibration mode on first, as the command line's ``download --mode`` does: with
    the mode off the instrument sends no calibration shots."""


class UploadCheck(_Body):
    """The result whose coefficients would be written to the instrument."""

    result_id: Id


class Unfinished(_Body):
    """What to do with an unfinished write: write the old block back, or the new one."""

    action: Literal["restore", "finish"]


class Upload(_Body):
    """Write a result's coefficients: the confirmation that :class:`UploadCheck` gave."""

    result_id: Id
    confirm: Annotated[str, Field(min_length=1, max_length=200), AfterValidator(_text)]
