"""Which instrument of the store a command means, and which family to talk to it as.

An instrument is found, in this order, by the name given, by the calibration named (its
instrument), by the name its serial gives (``DistoX-nnnn``), by its Bluetooth address. It is made
only when the caller asks (``create``). Whatever is found must be of the family that is connected;
reached by BLE, it keeps the address (:func:`~distoxcal.workflow.linking.keep_address`).
"""

from __future__ import annotations

from typing import Any

from distoxcal.device.identity import Identity, IdentityError
from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.instruments import Family, family
from distoxcal.store import Instrument, NotFoundError, Store
from distoxcal.workflow.in_force import note_firmware
from distoxcal.workflow.linking import keep_address, meant_instrument

__all__ = ["KnownAsError", "check_family", "known_family", "match_instrument",
           "stored_family"]


def stored_family(inst: Instrument) -> Family | None:
    """The family the store has for an instrument; None for ``other`` or an unknown spelling."""
    try:
        f = family(inst.family)
    except OptionError:
        return None
    return None if f.key == "other" else f


def check_family(inst: Instrument, connected: Family) -> None:
    """Refuse an instrument of the store whose family is not the one connected."""
    f = stored_family(inst)
    if f is not None and f.key != connected.key:
        raise IdentityError(f"the store has {inst.name!r} as a {f.title}; the instrument "
                            f"connected is talked to as a {connected.title}: nothing was done")


def known_family(st: Store, *, instrument: str | None = None, calibration: str | None = None,
                 address: str | None = None) -> Family | None:
    """The family of the instrument that a name, a calibration or an address points to, if the
    store knows it."""
    inst = meant_instrument(st, instrument=instrument, calibration=calibration)
    if inst is None and address is not None:
        inst = st.instrument_by_address(address)
    return None if inst is None else stored_family(inst)


def match_instrument(st: Store, identity: Identity, *, name: str | None = None,
                     calibration: Any = None, address: str | None = None,
                     create: bool = False, fallback_name: str | None = None
                     ) -> tuple[Instrument, bool]:
    """The instrument of the store that is connected, and whether it was made now.

    Raises :class:`~distoxcal.store.NotFoundError` when none matches and ``create`` is false,
    :class:`~distoxcal.device.identity.IdentityError` when the one found is of another family.
    """
    inst: Instrument | None = None
    if name is not None:
        try:
            inst = st.instrument(name)
        except NotFoundError:
            if not create:
                raise
    elif calibration is not None:
        inst = st.instrument(calibration.instrument)
    else:
        default = identity.default_name
        if default is not None:
            try:
                inst = st.instrument(default)
            except NotFoundError:
                inst = None
        if inst is None and address is not None:
            inst = st.instrument_by_address(address)
    if inst is not None:
        check_family(inst, identity.family)
        inst = keep_address(st, inst, address)
        note_firmware(st, inst, identity, "connected")
        return st.instrument(inst.id), False
    key = identity.default_name or address
    if not create:  # (a name given and not found was refused above, with its "did you mean")
        raise NotFoundError("instrument", key, f"in the store is this {identity.describe()}: "
                            "name it with --instrument NAME, or add it with --add-instrument")
    if name is not None:
        _check_not_known(st, identity, name, address)
    new_name = name or key or fallback_name or _unused_name(st, identity.family.title)
    fw = identity.firmware.short
    made = st.add_instrument(new_name, family=identity.family.key, address=address, firmware=fw)
    note_firmware(st, made, identity, "connected")
    return st.instrument(made.id), True


class KnownAsError(DistoxcalError):
    """The instrument connected is in the store under another name than the one given to add:
    ``known`` is the instrument of the store, ``asked`` the name given (exit 2, HTTP 409)."""

    exit_code = 2
    http_status = 409

    def __init__(self, known: Instrument, asked: str, why: str) -> None:
        self.known = known
        self.asked = asked
        super().__init__(f"this instrument is {known.name} in the store ({why}): nothing was "
                         f"added; use --instrument {known.name}, or rename it first: distoxcal "
                         f"instrument rename {known.name} {asked}")


def _check_not_known(st: Store, identity: Identity, name: str, address: str | None) -> None:
    """Refuse to add, as ``name``, an instrument the store knows by its serial or address."""
    if identity.default_name is not None:
        try:
            known = st.instrument(identity.default_name)
        except NotFoundError:
            pass
        else:
            raise KnownAsError(known, name, f"by its serial: a {identity.describe()}"
                               if identity.serial is not None else
                               f"by its name {identity.default_name}")
    by_address = None if address is None else st.instrument_by_address(address)
    if by_address is not None:
        raise KnownAsError(by_address, name, f"by its address {address}")


def _unused_name(st: Store, base: str) -> str:
    """``base``, or ``base-2``, ``base-3``... : the first name the store has no instrument of."""
    names = {i.name.lower() for i in st.instruments()}
    n = 1
    while (f"{base}-{n}" if n > 1 else base).lower() in names:
        n += 1
    return f"{base}-{n}" if n > 1 else base

