"""Talking to the instrument: protocols, transports, downloads and safe coefficient writes.

One module per family (:mod:`~distoxcal.device.a3`, :mod:`~distoxcal.device.x310`,
:mod:`~distoxcal.device.ble`, :mod:`~distoxcal.device.cavway`) over one small
:class:`~distoxcal.device.link.Link` interface with two transports (serial, BLE), a download
that hands each shot to a sink exactly once, and :func:`write_coefficients`, which leaves the
instrument with its old block or the new one, never a mix. :mod:`distoxcal.device.sim` holds a
simulated instrument of each family. Nothing here imports the store or the command line.

>>> from distoxcal.device import connect
>>> from distoxcal.device.sim import PtyServer, SimulatedInstrument
>>> with PtyServer(SimulatedInstrument("x310")) as server:
...     with connect("x310", port=server.path) as dev:
...         str(dev.firmware()), dev.calibration_mode()
('2.5.0', False)
"""

from __future__ import annotations

from distoxcal.device.a3 import A3Device
from distoxcal.device.base import DataMessage, Device
from distoxcal.device.ble import DistoxBleDevice
from distoxcal.device.ble_link import BleLink, ClientFactory, scan_ble
from distoxcal.device.cavway import CavwayDevice
from distoxcal.device.coefficients import (
    CoefficientWrite,
    block_to_image,
    cavway_info,
    decode_image,
    image_info,
    image_to_block,
    is_nonlinear,
    neutral_block,
    read_coefficients,
    reset_coefficients,
    write_coefficients,
)
from distoxcal.device.download import CalibrationShot, DownloadReport, DownloadState, download
from distoxcal.device.errors import (
    CoefficientStateError,
    DeviceError,
    DeviceTimeoutError,
    DisconnectedError,
    EchoMismatchError,
    UnsupportedError,
)
from distoxcal.device.family import FAMILIES, Family, Version, get_family
from distoxcal.device.link import Link
from distoxcal.device.serial_link import (
    PortBusyError,
    SerialLink,
    list_serial_ports,
    may_be_instrument,
    set_port_holder,
)
from distoxcal.device.settings import Settings
from distoxcal.device.x310 import X310Device
from distoxcal.errors import OptionError

__all__ = [
    "DEVICES",
    "FAMILIES",
    "A3Device",
    "BleLink",
    "CalibrationShot",
    "CavwayDevice",
    "CoefficientStateError",
    "CoefficientWrite",
    "DataMessage",
    "Device",
    "DeviceError",
    "DeviceTimeoutError",
    "DisconnectedError",
    "DistoxBleDevice",
    "DownloadReport",
    "DownloadState",
    "EchoMismatchError",
    "Family",
    "Link",
    "PortBusyError",
    "SerialLink",
    "Settings",
    "UnsupportedError",
    "Version",
    "X310Device",
    "block_to_image",
    "cavway_info",
    "connect",
    "decode_image",
    "download",
    "get_family",
    "image_info",
    "image_to_block",
    "is_nonlinear",
    "list_serial_ports",
    "may_be_instrument",
    "neutral_block",
    "open_serial",
    "read_coefficients",
    "reset_coefficients",
    "scan_ble",
    "set_port_holder",
    "write_coefficients",
]

DEVICES: dict[str, type[Device]] = {"a3": A3Device, "x310": X310Device, "ble": DistoxBleDevice,
                                    "cavway": CavwayDevice}
"""The protocol class of each family."""


def connect(
    family: str | Family,
    *,
    port: str | None = None,
    ble: str | None = None,
    link: Link | None = None,
    settings: Settings | None = None,
    client_factory: ClientFactory | None = None,
) -> Device:
    """Open a conversation with an instrument.

    Parameters
    ----------
    family : str
        ``a3``, ``x310``, ``ble`` or ``cavway``.
    port : str, optional
        A serial port (SPP: ``/dev/rfcomm0``, ``COM5``; or a simulator's path).
    ble : str, optional
        A BLE address.
    link : Link, optional
        A link of one's own instead of ``port`` or ``ble``.
    settings : Settings, optional
        Time-outs, retries and the disputed opcodes.
    client_factory : ClientFactory, optional
        The GATT client for ``ble`` (bleak's by default).

    Returns
    -------
    Device
        Open; use it as a context manager to close it.

    Raises
    ------
    OptionError
        Not exactly one of ``port``, ``ble`` and ``link``, or an unknown family.
    DeviceError
        The instrument cannot be reached.

    """
    fam = get_family(family)
    given = [x for x in (port, ble, link) if x is not None]
    if len(given) != 1:
        raise OptionError("port/ble", given, "exactly one of port, ble and link")
    if link is None:
        if port is not None:
            link = SerialLink(port)
        else:
            assert ble is not None
            link = BleLink(ble, client_factory=client_factory)
    dev = DEVICES[fam.name](link, settings)
    return dev.open()


def open_serial(port: str, settings: Settings | None = None) -> Device:
    """Connect to the instrument on a serial port as its family, which the firmware it reports
    tells: 1.x is a DistoX A3, 2.x a DistoX2 (both answer the same memory read at 0xE000).
    A DistoX2 stays on the connection that asked it; an A3 is connected to again as one.

    Raises
    ------
    DeviceError
        Nothing answers as a DistoX A3 or a DistoX2, or it reports another firmware.

    """
    dev = connect("x310", port=port, settings=settings)
    try:
        fw = dev.firmware()
    except DeviceError as e:
        dev.close()
        raise DeviceError(f"{port}: no answer as a DistoX A3 or a DistoX2 ({e}): give --family "
                          "(a BLE family's simulator on a terminal needs --family ble or "
                          "cavway)") from None
    if fw.major == 2:
        return dev
    dev.close()
    if fw.major == 1:
        return connect("a3", port=port, settings=settings)
    raise DeviceError(f"{port}: the instrument reports firmware {fw}, neither a DistoX A3's "
                      "(1.x) nor a DistoX2's (2.x): give --family")
