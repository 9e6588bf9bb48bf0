"""Which instrument of the store a command means, and which family to talk to it as.

An instrument is found, in this order, by the name given, by the calibration named (its
instrument), by the name its serial gives (``DistoX-nnnn``), by its Bluetooth address. It is made
only when the caller asks (``create``). Whatever is found must be of the family that is connected;
reached by BLE, it keeps the address (:func:`~distoxcal.workflow.linking.keep_address`).
"""

from __future__ import annotations

from typing import Any

from distoxcal.device.identity import Identity, IdentityError
from distoxcal.errors import OptionError
from distoxcal.instruments import Family, family
from distoxcal.store import Instrument, NotFoundError, Store
from distoxcal.workflow.linking import keep_address, meant_instrument

__all__ = ["check_family", "known_family", "match_instrument", "stored_family"]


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
        return keep_address(st, inst, address), False
    new_name = name or identity.default_name or address or fallback_name
    if not create or new_name is None:
        raise NotFoundError("instrument", identity.default_name or address or "",
                            f"in the store is this {identity.describe()}: name it with "
                            "--instrument NAME, or add it with --add-instrument")
    fw = identity.firmware.short
    return st.add_instrument(new_name, family=identity.family.key, address=address,
                             firmware=fw), True

