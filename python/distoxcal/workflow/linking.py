"""Where to reach the instrument a command means: the link given, the store's address, a scan.

A command names its link with a serial port or a BLE address. Without either, the instrument
the command means (by its name, or by the calibration's instrument) is reached at the address
the store keeps for it (a BLE family), or found among the serial ports or the BLE instruments
in range, when exactly one of them can be it. Connected by BLE, an instrument of the store
keeps that address for the next time (:func:`keep_address`).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from distoxcal.device import DeviceError, list_serial_ports, may_be_instrument, scan_ble
from distoxcal.device.identity import Identity, IdentityError
from distoxcal.errors import DistoxcalError
from distoxcal.instruments import Family
from distoxcal.store import Instrument, NotFoundError, Store

__all__ = ["SCAN_SECONDS", "LinkChoice", "LinkNotFoundError", "check_found", "check_not_other",
           "choose_link", "keep_address", "meant_instrument"]

SCAN_SECONDS = 5.0
"""How long a BLE scan for an instrument without an address listens."""

_HINT = "give --port PATH or --ble ADDRESS (`distoxcal device scan` lists what is in range)"


class LinkNotFoundError(DistoxcalError, LookupError):
    """No link was given and none was found, or several could be it (``candidates``);
    ``reason`` says which, without the command line's hint that the message adds."""

    exit_code = 2
    http_status = 422

    def __init__(self, reason: str, candidates: tuple[str, ...] = ()) -> None:
        self.reason = reason
        self.candidates = candidates
        super().__init__(f"{reason}: {_HINT}")


@dataclass(frozen=True)
class LinkChoice:
    """The link to open: a serial ``port`` or a ``ble`` address, and how it was chosen."""

    port: str | None
    ble: str | None
    how: str
    """``given``, or in words: the store's address, or what a scan found."""

    def option(self) -> str:
        """The link as command-line options (for a hint to resume or restore)."""
        return f"--port {self.port}" if self.port is not None else f"--ble {self.ble}"


def meant_instrument(st: Store, *, instrument: str | None = None,
                     calibration: str | None = None) -> Instrument | None:
    """The stored instrument a command names, by its name or by the calibration's; None when
    it names none or the store does not have it."""
    try:
        if instrument is not None:
            return st.instrument(instrument)
        if calibration is not None:
            return st.instrument(st.calibration(calibration).instrument_id)
    except NotFoundError:
        return None
    return None


def _address_key(address: str | None) -> str | None:
    """A Bluetooth address as its 12 hex digits, as a Windows port's hardware id spells it."""
    if not address:
        return None
    digits = re.sub(r"[^0-9a-f]", "", address.lower())
    return digits if len(digits) == 12 else None


def _names_it(text: str, inst: Instrument | None) -> bool:
    """Whether a port's or a BLE device's text names the instrument: its name as a whole word
    (an instrument called ``a`` is not named by every port with an "a" in it), or its address's
    12 hex digits."""
    if inst is None:
        return False
    text = text.lower()
    word = rf"(?<![0-9a-z]){re.escape(inst.name.lower())}(?![0-9a-z])"
    key = _address_key(inst.address)
    return re.search(word, text) is not None or (
        key is not None and key in re.sub(r"[^0-9a-f]", "", text))


def _one(candidates: list[dict[str, Any]], inst: Instrument | None, what: str,
         describe: Callable[[dict[str, Any]], str]) -> dict[str, Any]:
    """The candidate that names the instrument, else the only one; else an error listing them."""
    named = [c for c in candidates if _names_it(" ".join(str(v) for v in c.values()), inst)]
    if len(named) == 1:
        return named[0]
    if len(candidates) == 1 and not named:
        return candidates[0]
    if not candidates:
        raise LinkNotFoundError(f"no link given, and no {what} found")
    listed = tuple(describe(c) for c in (named or candidates))
    raise LinkNotFoundError(f"no link given, and {len(listed)} {what}s could be it "
                            f"({', '.join(listed)})", listed)


def choose_link(st: Store, fam: Family, *, port: str | None = None, ble: str | None = None,
                instrument: str | None = None, calibration: str | None = None,
                serial_ports: Callable[[], list[dict[str, str]]] | None = None,
                ble_scan: Callable[[float], list[dict[str, Any]]] | None = None,
                scan_seconds: float = SCAN_SECONDS,
                on_scan: Callable[[str], None] | None = None) -> LinkChoice:
    """The link to the instrument a command means.

    The ``port`` or ``ble`` given wins. Else the instrument named (``instrument``, or
    ``calibration``'s) is reached at the address the store keeps for it when its family talks
    BLE; else the serial ports (a family on Bluetooth SPP) or the BLE instruments in range are
    looked through: one that names the instrument (its name, or its address in a port's
    hardware id), else the only one there is. ``on_scan`` is told before a BLE scan, which
    takes ``scan_seconds``. ``serial_ports`` and ``ble_scan`` stand in for the device layer's
    :func:`~distoxcal.device.list_serial_ports` and :func:`~distoxcal.device.scan_ble`.

    Raises
    ------
    LinkNotFoundError
        Nothing given and nothing found, or several that could be it (listed).

    """
    if port is not None or ble is not None:
        return LinkChoice(port, ble, "given")
    inst = meant_instrument(st, instrument=instrument, calibration=calibration)
    if fam.link == "ble":
        if inst is not None and inst.address:
            return LinkChoice(None, inst.address, f"the address the store keeps for {inst.name}")
        if on_scan is not None:
            on_scan(f"no --ble given: looking for a {fam.title} in range ({scan_seconds:g} s)")
        try:
            found = (ble_scan or scan_ble)(scan_seconds)
        except DeviceError as e:
            raise LinkNotFoundError(f"no link given, and {e}") from None
        c = _one(found, inst, "BLE instrument", lambda d: f"{d['address']} {d['name']}".strip())
        return LinkChoice(None, str(c["address"]), f"found by a scan: {c['address']} "
                                                   f"{c['name']}".strip())
    if fam.link == "serial":
        ports = (serial_ports or list_serial_ports)()
        likely = [p for p in ports if may_be_instrument(p)
                  or _names_it(p["port"] + " " + p["description"] + " " + p["hwid"], inst)]
        if not likely and inst is not None and inst.address and sys.platform.startswith("linux"):
            # On Linux a paired DistoX has a serial port only once it is bound to one.
            raise LinkNotFoundError(f"no link given, and no Bluetooth serial port found (bind "
                                    f"{inst.name}'s to one first: sudo rfcomm bind 0 "
                                    f"{inst.address}, then --port /dev/rfcomm0)")
        c = _one(likely, inst, "Bluetooth serial port", lambda p: str(p["port"]))
        return LinkChoice(str(c["port"]), None, f"found among the serial ports: {c['port']}")
    raise LinkNotFoundError(f"no link given, and distoxcal has none to a {fam.title}")


def keep_address(st: Store, inst: Instrument, ble: str | None) -> Instrument:
    """Keep the BLE address an instrument of the store was reached at (returned updated).

    An address that changed (a phone or a Mac sees a BLE instrument under an address of its
    own) is replaced: the one kept is the one that last worked."""
    if not ble or (inst.address is not None and inst.address.lower() == ble.lower()):
        return inst
    return st.update_instrument(inst.name, address=ble)


def check_found(st: Store, choice: LinkChoice, identity: Identity, *,
                instrument: str | None = None, calibration: str | None = None) -> None:
    """Refuse an instrument found by a scan that the store knows under another name than the
    one the command means (its serial's ``DistoX-nnnn``, or its BLE name)."""
    if choice.how == "given":
        return
    inst = meant_instrument(st, instrument=instrument, calibration=calibration)
    if inst is not None:
        check_not_other(st, inst, identity, str(choice.port or choice.ble))


def check_not_other(st: Store, inst: Instrument, identity: Identity, where: str) -> None:
    """Refuse the instrument connected at ``where`` when the store knows it (by its serial's
    ``DistoX-nnnn`` or its BLE name) as another instrument than ``inst``: a backup of one
    instrument is not written into another."""
    name = identity.default_name
    if name is None or name.lower() == inst.name.lower():
        return
    try:
        other = st.instrument(name)
    except NotFoundError:
        return
    if other.id != inst.id:
        raise IdentityError(f"the instrument found at {where} is {other.name} in the store, "
                            f"not {inst.name}: nothing was done; name {inst.name}'s own link")
