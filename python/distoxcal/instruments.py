"""The instrument registry: every family, its names, its capabilities, and firmware versions.

This is the one place where the facts about the DistoX family live: the canonical keys
(``a3 x310 ble cavway bric sap other``), the display names, the aliases that files and TopoDroid
use, how many sensor sets an instrument has, how it is reached, where it keeps its coefficients,
and which firmware takes the non-linear term. The store, the device layer, the command line and
the web all import these; none defines them again.

Examples
--------
>>> family("DistoX2").key, family("X310").title, family("cavway").sensor_sets
('x310', 'DistoX2 (X310)', 2)
>>> nonlinear_allowed("x310", "2.4")
(True, 'DistoX2 firmware 2.4 accepts non-linear terms')
>>> Version.parse("v2.4.1") >= Version(2, 3)
True

"""

from __future__ import annotations

import re
from dataclasses import dataclass

from distoxcal.errors import OptionError

__all__ = [
    "FAMILIES",
    "FAMILY_KEYS",
    "Family",
    "Version",
    "family",
    "family_of_model",
    "nonlinear_allowed",
]


@dataclass(frozen=True, order=True)
class Version:
    r"""A firmware or hardware version (``major.minor.patch``), compared as numbers.

    Examples
    --------
    >>> Version.from_bytes(b"\x02\x05\x00\x00")
    Version(major=2, minor=5, patch=0)
    >>> str(Version(2, 7, 0)), Version(2, 2) < Version(2, 3), Version.parse("2.10") > Version(2, 9)
    ('2.7.0', True, True)
    >>> Version.parse("unknown") is None
    True

    """

    major: int
    minor: int
    patch: int = 0

    @classmethod
    def from_bytes(cls, data: bytes) -> Version:
        """Read the 4 bytes at 0xE000 (firmware) or 0xE004 (hardware): major, minor, patch."""
        return cls(data[0], data[1], data[2] if len(data) > 2 else 0)

    @classmethod
    def parse(cls, text: str | Version | tuple[int, ...] | None) -> Version | None:
        """A version from text such as ``2.4``, ``v2.4.1`` or ``2.4 (hw 1.2)``; None if absent.

        Only the leading ``major.minor[.patch]`` counts; text with no such number gives None,
        so an unknown firmware is never mistaken for an old or a new one.
        """
        if text is None or isinstance(text, Version):
            return text
        if isinstance(text, tuple):
            parts = [*text, 0, 0][:3]
            return cls(int(parts[0]), int(parts[1]), int(parts[2]))
        m = re.match(r"\s*[vV]?(\d{1,6})\.(\d{1,6})(?:\.(\d{1,6}))?", str(text))
        if m is None:
            return None
        return cls(int(m.group(1)), int(m.group(2)), int(m.group(3) or 0))

    @property
    def short(self) -> str:
        """``major.minor``, as the store and TopoDroid write a firmware."""
        return f"{self.major}.{self.minor}"

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.patch}"


@dataclass(frozen=True)
class Family:
    """One instrument family.

    Attributes
    ----------
    key : str
        The canonical key: ``a3``, ``x310``, ``ble``, ``cavway``, ``bric``, ``sap`` or ``other``.
    title : str
        The instrument's name as a caver knows it.
    aliases : tuple of str
        Other spellings files, TopoDroid and earlier stores use (compared ignoring case, spaces,
        ``-`` and ``_``).
    link : {"serial", "ble"} or None
        Bluetooth SPP (a serial port) or BLE (GATT); None where distoxcal cannot talk to it.
    sensor_sets : int
        1, or 2 for the Cavway X1.
    coefficient_regions : tuple of (address, length)
        Where the coefficients live; their concatenation is the family's coefficient *image*.
    block_length : int
        Bytes of the engine's block this family stores: 52 per sensor set (0: none).
    linear_only : bool
        The family never takes the non-linear term.
    nonlinear_since : Version or None
        First firmware that takes the non-linear term, when that depends on the firmware.
    remote_shot : bool
        Whether the family takes a shot on command from the host at all.
    remote_shot_since : Version or None
        First firmware that takes a shot on command, where that depends on the firmware.

    """

    key: str
    title: str
    aliases: tuple[str, ...]
    link: str | None
    sensor_sets: int
    coefficient_regions: tuple[tuple[int, int], ...]
    block_length: int
    linear_only: bool
    nonlinear_since: Version | None = None
    remote_shot: bool = False
    remote_shot_since: Version | None = None

    @property
    def name(self) -> str:
        """The canonical key (the device layer's older name for it)."""
        return self.key

    @property
    def image_length(self) -> int:
        """Bytes of the coefficient image (all regions)."""
        return sum(n for _, n in self.coefficient_regions)

    @property
    def talks(self) -> bool:
        """Whether distoxcal can talk to this family (download shots, write coefficients)."""
        return self.link is not None and bool(self.coefficient_regions)

    def supports_nonlinear(self, firmware: str | Version | None) -> bool:
        """Whether an instrument of this family with this firmware takes the non-linear term."""
        return self.accepts_nonlinear(firmware)[0]

    def accepts_remote_shot(self, firmware: str | Version | None) -> tuple[bool, str]:
        """Whether it takes a shot on command from the host, and why, in a sentence."""
        if not self.remote_shot:
            return False, f"the {self.title} takes no shot on command"
        if self.remote_shot_since is None:
            return True, f"the {self.title} takes a shot on command"
        fw = Version.parse(firmware)
        since = self.remote_shot_since.short
        if fw is None:
            return False, (f"{self.title} firmware unknown ({since} or later takes a shot on "
                           "command)")
        ok = fw >= self.remote_shot_since
        return ok, (f"{self.title} firmware {fw.short} "
                    f"{'takes a' if ok else 'takes no'} shot on command "
                    f"({since} or later does)")

    def accepts_nonlinear(self, firmware: str | Version | None) -> tuple[bool, str]:
        """Whether it takes the non-linear term, and why, in a sentence."""
        if self.linear_only:
            return False, f"the {self.title} takes linear coefficients only"
        if self.nonlinear_since is None:
            return True, f"the {self.title} accepts non-linear terms"
        fw = Version.parse(firmware)
        since = self.nonlinear_since.short
        if fw is None:
            return False, (f"{self.title} firmware unknown ({since} or later accepts "
                           "non-linear terms)")
        ok = fw >= self.nonlinear_since
        return ok, (f"{self.title.split(' ')[0]} firmware {fw.short} "
                    f"{'accepts' if ok else 'lacks'} non-linear terms")


FAMILIES: dict[str, Family] = {
    "a3": Family("a3", "DistoX A3", ("A3", "DistoX", "DistoX1", "DistoX A3"), "serial", 1,
                 ((0x8010, 48),), 52, linear_only=True),
    "x310": Family("x310", "DistoX2 (X310)", ("X310", "DistoX2", "DistoX X310", "DistoX310"),
                   "serial", 1, ((0x8010, 52),), 52, linear_only=False,
                   nonlinear_since=Version(2, 3), remote_shot=True,
                   remote_shot_since=Version(2, 3)),
    "ble": Family("ble", "DistoX BLE", ("BLE", "DistoXBLE", "DistoX-BLE", "DistoX3"), "ble", 1,
                  ((0x8010, 52),), 52, linear_only=False, remote_shot=True),
    "cavway": Family("cavway", "Cavway X1", ("Cavway", "CavwayX1"), "ble", 2,
                     ((0x9080, 64), (0x90C0, 64), (0x9040, 16)), 104, linear_only=True),
    "bric": Family("bric", "BRIC", ("BRIC4", "BRIC5"), None, 1, (), 0, linear_only=True),
    "sap": Family("sap", "SAP", ("SAP5", "SAP6"), None, 1, (), 0, linear_only=True),
    "other": Family("other", "other", ("unknown",), None, 1, (), 0, linear_only=True),
}
"""Every family by its canonical key."""

FAMILY_KEYS: tuple[str, ...] = tuple(FAMILIES)
"""The canonical keys, in the registry's order."""


def _fold(name: str) -> str:
    return re.sub(r"[\s_\-()]", "", name).lower()


_BY_NAME: dict[str, str] = {}
for _f in FAMILIES.values():
    for _n in (_f.key, _f.title, *_f.aliases):
        _BY_NAME[_fold(_n)] = _f.key


def family(name: str | Family | None) -> Family:
    """The family of a key, display name or alias (any case); raises :class:`OptionError`.

    None is the ``other`` family.
    """
    if isinstance(name, Family):
        return name
    if name is None:
        return FAMILIES["other"]
    key = _BY_NAME.get(_fold(name)) if isinstance(name, str) else None
    if key is None:
        raise OptionError("family", name, FAMILY_KEYS)
    return FAMILIES[key]


def family_of_model(model: str) -> str:
    """The canonical key of a TopoDroid model name (``DistoX``, ``DistoX2``, ``DistoXBLE``, ...).

    Names that fit no family are ``other``.

    Examples
    --------
    >>> family_of_model("DistoX2"), family_of_model("CavwayX1"), family_of_model("DistoX")
    ('x310', 'cavway', 'a3')

    """
    m = _fold(model)
    if m in _BY_NAME:
        return _BY_NAME[m]
    if m.startswith("cavway"):
        return "cavway"
    if "ble" in m:
        return "ble"
    if m.endswith("x310"):
        return "x310"
    if m.startswith("bric"):
        return "bric"
    if m.startswith("sap"):
        return "sap"
    return "other"


def nonlinear_allowed(family_name: str | Family | None,
                      firmware: str | Version | tuple[int, ...] | None = None, *,
                      allow_nonlinear: bool = False) -> tuple[bool, str]:
    """Whether an instrument accepts non-linear terms, and why.

    The DistoX2 does from firmware 2.3 (compared as a version, not TopoDroid's digit test), the
    DistoX BLE always, the others not. Without a family, only ``allow_nonlinear`` allows them.
    """
    if family_name is None:
        return (allow_nonlinear,
                "allowed by --allow-nonlinear" if allow_nonlinear
                else "no instrument given (--allow-nonlinear allows non-linear terms)")
    fam = family(family_name)
    fw = firmware if isinstance(firmware, (Version, str)) or firmware is None \
        else Version.parse(firmware)
    if isinstance(fw, str) and fw.strip() and Version.parse(fw) is None:
        raise OptionError("firmware", firmware, "a version such as '2.4'")
    return fam.accepts_nonlinear(fw)
