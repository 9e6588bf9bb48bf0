"""The instrument families, what each stores where, and firmware versions.

Facts from ``instruments.md`` and ``calibration.md`` 4.4 and 7.
"""

from __future__ import annotations

from dataclasses import dataclass

from distoxcal.errors import OptionError

__all__ = ["FAMILIES", "Family", "Version", "get_family"]


@dataclass(frozen=True, order=True)
class Version:
    r"""A firmware or hardware version as the instrument reports it (``major.minor.patch``).

    Examples
    --------
    >>> Version.from_bytes(b"\x02\x05\x00\x00")
    Version(major=2, minor=5, patch=0)
    >>> str(Version(2, 7, 0)), Version(2, 2) < Version(2, 3)
    ('2.7.0', True)

    """

    major: int
    minor: int
    patch: int = 0

    @classmethod
    def from_bytes(cls, data: bytes) -> Version:
        """Read the 4 bytes at 0xE000 (firmware) or 0xE004 (hardware): major, minor, patch."""
        return cls(data[0], data[1], data[2] if len(data) > 2 else 0)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.patch}"


@dataclass(frozen=True)
class Family:
    """One instrument family: its link, packets and coefficient memory.

    Attributes
    ----------
    name : str
        ``a3``, ``x310``, ``ble`` or ``cavway``, as options spell it.
    title : str
        The instrument's name.
    link : {"serial", "ble"}
        Bluetooth SPP (a serial port) or BLE (GATT).
    sensor_sets : int
        1, or 2 for the Cavway X1.
    coefficient_regions : tuple of (address, length)
        Where the coefficients live; their concatenation is the family's coefficient *image*.
    block_length : int
        Bytes of the engine's block this family stores: 52 per sensor set.
    linear_only : bool
        The family never takes the non-linear term (the A3 stores 48 linear bytes; the Cavway
        is always linear).
    nonlinear_since : Version or None
        First firmware that takes the non-linear term, when that depends on the firmware.

    """

    name: str
    title: str
    link: str
    sensor_sets: int
    coefficient_regions: tuple[tuple[int, int], ...]
    block_length: int
    linear_only: bool
    nonlinear_since: Version | None = None

    @property
    def image_length(self) -> int:
        """Bytes of the coefficient image (all regions)."""
        return sum(n for _, n in self.coefficient_regions)

    def supports_nonlinear(self, firmware: Version | None) -> bool:
        """Whether an instrument of this family with this firmware takes the non-linear term."""
        if self.linear_only:
            return False
        if self.nonlinear_since is None:
            return True
        return firmware is not None and firmware >= self.nonlinear_since


FAMILIES: dict[str, Family] = {
    "a3": Family("a3", "DistoX A3", "serial", 1, ((0x8010, 48),), 52, linear_only=True),
    "x310": Family("x310", "DistoX2 (X310)", "serial", 1, ((0x8010, 52),), 52, linear_only=False,
                   nonlinear_since=Version(2, 3)),
    "ble": Family("ble", "DistoX BLE", "ble", 1, ((0x8010, 52),), 52, linear_only=False),
    "cavway": Family("cavway", "Cavway X1", "ble", 2,
                     ((0x9080, 64), (0x90C0, 64), (0x9040, 16)), 104, linear_only=True),
}
"""The families by name."""


def get_family(name: str | Family) -> Family:
    """The family called ``name``; raises :class:`OptionError` for an unknown one."""
    if isinstance(name, Family):
        return name
    try:
        return FAMILIES[name]
    except (KeyError, TypeError):
        raise OptionError("family", name, list(FAMILIES)) from None
