"""Coefficients on the instrument: the family's image of the engine's block; the safe write.

The safe write backs up first, refuses what the firmware lacks, reads back, and restores on any
mismatch. The engine's block (:attr:`distoxcal.CalibrationResult.block`, 52 bytes a sensor set)
maps to each family's memory as TopoDroid writes it: the A3 stores its 48 linear bytes,
the X310 and the DistoX BLE all 52, the Cavway two sets of 52 + 12 zero bytes and a 16-byte
cali-info.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from distoxcal.coefficients import NAMES, Coefficients
from distoxcal.device.base import Device
from distoxcal.device.errors import (
    CoefficientStateError,
    DeviceError,
    DeviceTimeoutError,
    DisconnectedError,
    UnsupportedError,
)
from distoxcal.device.family import Family, get_family
from distoxcal.device.uninterrupted import interrupts_held
from distoxcal.errors import OptionError

__all__ = [
    "CAVWAY_RESET_INFO",
    "CoefficientWrite",
    "block_to_image",
    "cavway_info",
    "decode_image",
    "describe_image",
    "image_info",
    "image_to_block",
    "is_nonlinear",
    "neutral_block",
    "read_coefficients",
    "reset_coefficients",
    "write_coefficients",
]

SET = 52
"""Bytes of one sensor set's block."""
_CAVWAY_PAD = bytes(12)
CAVWAY_RESET_INFO = b"\x55\x01" + bytes(14)
"""The cali-info a reset writes to a Cavway."""


def is_nonlinear(block: bytes) -> bool:
    """Whether any sensor set of ``block`` carries the non-linear term (bytes 48-50 not FF)."""
    return any(block[i + 48:i + 51] != b"\xff\xff\xff" for i in range(0, len(block), SET))


def _check_block(family: Family, block: bytes) -> bytes:
    block = bytes(block)
    if len(block) != family.block_length:
        raise OptionError("block", f"{len(block)} bytes",
                          f"{family.block_length} bytes for the {family.title}")
    return block


def block_to_image(family: str | Family, block: bytes, info: bytes | None = None) -> bytes:
    """The bytes the family stores for ``block`` (``info``: the Cavway's 16-byte cali-info).

    >>> from distoxcal.device.coefficients import neutral_block
    >>> len(block_to_image("a3", neutral_block("a3")))
    48
    """
    fam = get_family(family)
    block = _check_block(fam, block)
    if fam.name == "a3":
        if is_nonlinear(block):
            raise UnsupportedError("a3", "the DistoX A3 takes no non-linear term")
        return block[:48]
    if fam.name == "cavway":
        if info is None or len(info) != 16:
            raise OptionError("info", info, "the Cavway's 16-byte cali-info")
        return block[:SET] + _CAVWAY_PAD + block[SET:] + _CAVWAY_PAD + bytes(info)
    return block


def image_to_block(family: str | Family, image: bytes) -> bytes:
    """The engine's block held in a family's coefficient image (the A3's gets FF FF FF FF)."""
    fam = get_family(family)
    if len(image) != fam.image_length:
        raise OptionError("image", f"{len(image)} bytes", f"{fam.image_length} bytes")
    if fam.name == "a3":
        return bytes(image) + b"\xff" * 4
    if fam.name == "cavway":
        return bytes(image[:SET]) + bytes(image[64:64 + SET])
    return bytes(image)


def image_info(family: str | Family, image: bytes) -> bytes | None:
    """The Cavway's cali-info in its image; None for the other families."""
    fam = get_family(family)
    return bytes(image[128:144]) if fam.name == "cavway" else None


def neutral_block(family: str | Family) -> bytes:
    """The factory-reset block: identity matrices, zero offsets, no non-linear term."""
    fam = get_family(family)
    return Coefficients.identity().block * fam.sensor_sets


def decode_image(family: str | Family, image: bytes) -> list[dict[str, Any]]:
    """The coefficients in an image, one dict (``aG bG aM bM nL`` arrays) per sensor set."""
    return [{n: c[n] for n in NAMES}
            for c in Coefficients.from_blocks(image_to_block(family, image))]


def cavway_info(*, time_s: int, delta_deg: float | None, stddev_deg: float | None,
                max_error_deg: float | None, dip_deg: float | None) -> bytes:
    """The Cavway's 16-byte cali-info, which the instrument shows with its coefficients.

    Flag 0x55, version 1, the time, then average error, standard deviation, maximum error and
    dip, each x 100 truncated.
    """
    def centi(x: float | None) -> int:
        v = int((x or 0.0) * 100)
        return max(-32768, min(32767, v))

    return struct.pack("<BBI4hH", 0x55, 0x01, time_s & 0xFFFFFFFF, centi(delta_deg),
                       centi(stddev_deg), centi(max_error_deg), centi(dip_deg), 0)


@dataclass(frozen=True)
class CoefficientWrite:
    """How a coefficient write ended.

    Attributes
    ----------
    holds : {"new", "old"}
        The block the instrument holds now, as read back; never a mix of the two.
    image : bytes
        The image that was to be written.
    backup : bytes
        The image the instrument held before (store it).
    written : bool
        Whether anything was sent (False when the instrument already held the image).
    restored : bool
        Whether the backup had to be written back.
    message : str
        What happened, in words.
    error : str or None
        What went wrong, if anything did.

    """

    holds: str
    image: bytes
    backup: bytes
    written: bool
    restored: bool
    message: str
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the instrument holds the new block."""
        return self.holds == "new"


def read_coefficients(device: Device, *, attempts: int = 3) -> bytes:
    """The instrument's coefficient image.

    Reading changes nothing, so a dropped link is reconnected and a read that got no answer is
    tried again, ``attempts`` times in all.
    """
    for i in range(attempts):
        try:
            if not device.link.is_open:
                device.reconnect()
            return device.read_image()
        except (DisconnectedError, DeviceTimeoutError):
            if i == attempts - 1:
                raise
    raise AssertionError("unreachable")


def _check_nonlinear(device: Device, block: bytes) -> None:
    fam = device.family
    if not is_nonlinear(block):
        return
    fw = device.firmware() if fam.nonlinear_since is not None else None
    ok, why = fam.accepts_nonlinear(fw)
    if not ok:
        raise UnsupportedError(fam.name, f"the block has a non-linear term and the {fam.title} "
                                         f"cannot take one ({why}); use a linear calibration")


def _first_difference(a: bytes, b: bytes) -> int:
    return next((i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y), len(a))


def describe_image(family: str | Family, found: bytes | None, new: bytes, old: bytes, *,
                   since: bool = False) -> str:
    """What an image read after a failed write holds, address by address, in words.

    ``since``: writes were sent after ``found`` was read, which may or may not have arrived.

    >>> old, new = bytes(8), bytes([1] * 8)
    >>> describe_image("x310", None, new, old)
    'it could not be read back: it may hold the old block, the new one, or a mix of the two'
    """
    if found is None:
        return ("it could not be read back: it may hold the old block, the new one, or a mix "
                "of the two")
    if since:
        return ("it was last read back holding "
                + describe_image(family, found, new, old).removeprefix("it holds ")
                + ", and the old block was being written back after that: where that arrived "
                "it holds the old coefficients")
    if found == new:
        return "it holds the new block"
    if found == old:
        return "it holds the old block"
    fam = get_family(family)
    runs: list[list[Any]] = []  # [kind, first address, last address]
    i = 0
    for address, n in fam.coefficient_regions:
        for k in range(n):
            f, a, b = found[i + k], new[i + k], old[i + k]
            kind = "either" if f == a == b else "new" if f == a else "old" if f == b else "neither"
            if runs and (kind == "either" or runs[-1][0] in (kind, "either")) \
                    and runs[-1][2] == address + k - 1:
                if runs[-1][0] == "either":
                    runs[-1][0] = kind
                runs[-1][2] = address + k
            else:
                runs.append([kind, address + k, address + k])
        i += n
    words = {"new": "the new coefficients", "old": "the old coefficients",
             "neither": "bytes of neither", "either": "bytes equal in both"}
    parts = [f"0x{a:04X}-0x{b:04X} {words[k]}" for k, a, b in runs]
    return "it holds a mix: " + ", ".join(parts)


def _read_within(device: Device, deadline: float, attempts: int) -> bytes:
    """The image, read again (reconnecting) until it is read or the deadline has passed."""
    tries = 0
    while True:
        tries += 1
        try:
            if not device.link.is_open:
                device.reconnect()
            return device.read_image()
        except DeviceError:
            if tries >= attempts and time.monotonic() >= deadline:
                raise
            time.sleep(min(device.settings.reconnect_delay, 0.2))


def write_coefficients(
    device: Device,
    block: bytes,
    *,
    info: bytes | None = None,
    on_backup: Callable[[bytes], None] | None = None,
    attempts: int = 3,
    window: float | None = None,
) -> CoefficientWrite:
    """Write a coefficient block so that the instrument ends with the old one or the new one.

    1. Refuse a non-linear term where the family or firmware lacks it (the A3, the Cavway, a
       DistoX2 before 2.3), before anything is sent.
    2. Read the instrument's image: the backup. ``on_backup(backup)`` is called before any
       write (store it there); if it raises, nothing is written.
    3. Write, read back, compare. On a wrong echo, a time-out, a lost link or a difference,
       keep reconnecting, reading back and writing the backup's differing regions back, for
       ``window`` seconds, until the instrument holds one whole block, old or new.

    Parameters
    ----------
    device : Device
        An open instrument.
    block : bytes
        The engine's block: 52 bytes, 104 for the Cavway.
    info : bytes, optional
        The Cavway's cali-info (:func:`cavway_info`); by default the instrument's own is kept.
    on_backup : callable, optional
        Called with the backup image before the first write.
    attempts : int
        Reads tried at least, however short the window.
    window : float, optional
        Seconds to go on trying after a failure (default ``settings.restore_window``).

    Returns
    -------
    CoefficientWrite
        ``holds`` says which block the instrument holds; ``backup`` is the old image.

    Raises
    ------
    UnsupportedError
        The block has a non-linear term the instrument cannot take (nothing was written).
    DeviceError
        The backup could not be read (nothing was written).
    CoefficientStateError
        The write failed and within the window the instrument could not be brought back to one
        whole block: the message says what it was last seen to hold, address by address.

    """
    fam = device.family
    block = _check_block(fam, block)
    if not isinstance(attempts, int) or attempts < 1:
        raise OptionError("attempts", attempts, "a positive integer")
    span = device.settings.restore_window if window is None else window
    if not isinstance(span, (int, float)) or not span >= 0:
        raise OptionError("window", window, "a non-negative number of seconds")
    _check_nonlinear(device, block)
    try:
        backup = _read_within(device, time.monotonic() + span, attempts)
    except DeviceError as e:
        raise DeviceError(f"could not read the instrument's coefficients before writing ({e}): "
                          "nothing was written, the instrument holds its old block") from e
    if fam.name == "cavway" and info is None:
        info = image_info(fam, backup)
    new = block_to_image(fam, block, info)
    if on_backup is not None:
        on_backup(backup)
    if backup == new:
        return CoefficientWrite("new", new, backup, written=False, restored=False,
                                message="the instrument already holds this block")
    with interrupts_held():  # from the first memory write to the read-back or the restore
        try:
            device.write_image(new)
            got = device.read_image()
            if got == new:
                return CoefficientWrite("new", new, backup, written=True, restored=False,
                                        message="written and read back")
            error = (f"read back differs from what was written at byte "
                     f"{_first_difference(got, new)}")
        except DeviceError as e:
            error = str(e)
        return _settle(device, new, backup, error, time.monotonic() + span, attempts)


def _settle(device: Device, new: bytes, backup: bytes, error: str, deadline: float,
            attempts: int) -> CoefficientWrite:
    """Bring the instrument back to one whole block after a failed write: the new one if it
    holds it after all, else the backup, region by region."""
    fam = device.family
    seen: bytes | None = None
    last = error
    tries = 0
    restored = False
    since = False  # writes were sent after the last read
    while tries < attempts or time.monotonic() < deadline:
        tries += 1
        try:
            if not device.link.is_open:
                device.reconnect()
            seen = device.read_image()
            since = False
            if seen == new:
                return CoefficientWrite("new", new, backup, written=True, restored=False,
                                        message="written and read back (after: " + error + ")",
                                        error=error)
            if seen == backup:
                return CoefficientWrite(
                    "old", new, backup, written=True, restored=restored, error=error,
                    message=f"write failed ({error}); "
                            + ("the backup was written back and read back"
                               if restored else "nothing of it stayed")
                            + ": the instrument holds its old block")
            i = 0
            for address, n in fam.coefficient_regions:
                if seen[i:i + n] != backup[i:i + n]:
                    restored = since = True
                    device.write_memory(address, backup[i:i + n])
                i += n
        except DisconnectedError as e:
            last = str(e)
            time.sleep(min(device.settings.reconnect_delay, 0.2))
        except DeviceError as e:
            last = str(e)
    raise CoefficientStateError(
        f"write failed ({error}) and the instrument could not be brought back to one whole "
        f"block ({last}): {describe_image(fam, seen, new, backup, since=since)}", backup=backup,
        found=seen)


def reset_coefficients(device: Device, *, on_backup: Callable[[bytes], None] | None = None,
                       window: float | None = None) -> CoefficientWrite:
    """Write the neutral (factory-reset) block safely, after a backup.

    See :func:`write_coefficients`.
    """
    info = CAVWAY_RESET_INFO if device.family.name == "cavway" else None
    return write_coefficients(device, neutral_block(device.family), info=info,
                              on_backup=on_backup, window=window)
