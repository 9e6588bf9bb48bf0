"""What a connected instrument can tell about itself, and whether it is the family asked for.

Every family reports its firmware (0xE000) and hardware (0xE004) versions. The DistoX A3 and the
DistoX2 keep their serial number at 0x8008, and their firmware's major version tells them apart
(1 for the A3, 2 for the DistoX2). A DistoX BLE advertises itself as ``DistoX-nnnn``. Nothing in
the documents tells a DistoX BLE from a Cavway X1 over the link itself (they share the service,
the framing and the memory commands, and no Cavway firmware or name is documented): there the
family the store or ``--family`` gives is trusted unless the advertised name says otherwise.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from distoxcal.device.base import Device
from distoxcal.device.ble_link import BleLink
from distoxcal.device.errors import DeviceError
from distoxcal.device.family import Family, Version

__all__ = ["Identity", "IdentityError", "identify"]

SERIAL_ADDRESS = 0x8008
"""Where the DistoX A3 and the DistoX2 keep their serial number (two bytes, little-endian)."""
_FIRMWARE_MAJOR = {"a3": 1, "x310": 2}
_DISTOX_NAME = re.compile(r"DistoX-?(\d+)", re.IGNORECASE)


class IdentityError(DeviceError):
    """The connected instrument is not what it was taken for; nothing was written."""

    http_status = 409


@dataclass(frozen=True)
class Identity:
    """What the instrument told about itself.

    Attributes
    ----------
    family : Family
        The family it was talked to as (checked as far as it can be: see ``confirmed``).
    firmware, hardware : Version
        Its versions.
    serial : int or None
        Its serial number, where it tells one (0x8008, or the BLE name).
    ble_name : str or None
        The name it advertises over BLE, when the link knows it.
    confirmed : bool
        Whether what it told confirms the family (False: nothing it can tell does).
    how : str
        How the family was confirmed, or why it could not be, in a sentence.

    """

    family: Family
    firmware: Version
    hardware: Version
    serial: int | None
    ble_name: str | None
    confirmed: bool
    how: str

    @property
    def default_name(self) -> str | None:
        """The name an instrument of this serial gets in the store (``DistoX-nnnn``)."""
        if self.ble_name:
            return self.ble_name
        return None if self.serial is None else f"DistoX-{self.serial:04d}"

    def describe(self) -> str:
        """The family, serial and versions in words."""
        serial = "" if self.serial is None else f", serial {self.serial}"
        return f"{self.family.title}{serial} (firmware {self.firmware}, hardware {self.hardware})"

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict."""
        return {"family": self.family.key, "title": self.family.title,
                "firmware": str(self.firmware), "hardware": str(self.hardware),
                "serial": self.serial, "ble_name": self.ble_name, "confirmed": self.confirmed,
                "how": self.how}


def identify(device: Device) -> Identity:
    """Ask the instrument what it is; raise :class:`IdentityError` if it is not ``device.family``.

    Reads the firmware and hardware versions and, on the A3 and the DistoX2, the serial number;
    on BLE, looks at the advertised name.
    """
    fam = device.family
    fw, hw = device.firmware(), device.hardware()
    serial: int | None = None
    name = device.link.advertised_name if isinstance(device.link, BleLink) else None
    if fam.key in _FIRMWARE_MAJOR:
        serial = int.from_bytes(device.read_memory(SERIAL_ADDRESS, 4)[:2], "little")
        want = _FIRMWARE_MAJOR[fam.key]
        if fw.major != want:
            other = next((k for k, v in _FIRMWARE_MAJOR.items() if v == fw.major), None)
            what = {"a3": "a DistoX A3's", "x310": "a DistoX2's"}.get(other or "", "no known")
            raise IdentityError(f"the instrument reports firmware {fw}, {what}: it is not a "
                                f"{fam.title} (its firmware {want}.x)")
        return Identity(fam, fw, hw, serial, None, True,
                        f"firmware {fw.short} is a {fam.title}'s; serial {serial} at 0x8008")
    m = _DISTOX_NAME.fullmatch(name.strip()) if name else None
    if name and fam.key == "cavway" and m is not None:
        raise IdentityError(f"the instrument advertises itself as {name!r}, a DistoX BLE's "
                            "name: it is not a Cavway X1")
    if name and fam.key == "ble" and "cavway" in name.lower():
        raise IdentityError(f"the instrument advertises itself as {name!r}: a Cavway X1, not a "
                            "DistoX BLE")
    if m is not None and fam.key == "ble":
        serial = int(m.group(1))
        return Identity(fam, fw, hw, serial, name, True,
                        f"it advertises itself as {name!r}, a DistoX BLE's name")
    return Identity(fam, fw, hw, serial, name, False,
                    "nothing a DistoX BLE or a Cavway X1 tells over the link tells the two "
                    f"apart: taken as a {fam.title}, as the store or --family says")
