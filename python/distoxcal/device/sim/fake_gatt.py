"""An in-process stand-in for ``bleak.BleakClient`` that is a simulated BLE instrument.

:class:`~distoxcal.device.ble_link.BleLink` takes it through its ``client_factory``, so the
whole BLE layer above bleak runs as with a real instrument: framed writes in, notifications
out, disconnections through the disconnected callback.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from distoxcal.device.ble_link import ClientFactory, GattClient
from distoxcal.device.errors import DeviceError
from distoxcal.device.framing import NOTIFY_UUID, WRITE_UUID
from distoxcal.device.sim.instrument import SimulatedInstrument

__all__ = ["FakeGattClient", "fake_client_factory"]


class FakeGattClient:
    """A GATT client connected to a simulated instrument instead of a radio."""

    def __init__(self, instrument: SimulatedInstrument, address: str, *,
                 disconnected_callback: Callable[[Any], None] | None = None,
                 tick: float = 0.002) -> None:
        self.instrument = instrument
        self.address = address
        self._on_disconnect = disconnected_callback
        self._callback: Callable[[Any, bytearray], None] | None = None
        self._task: asyncio.Task[None] | None = None
        self._connected = False
        self.tick = tick
        self.reachable = True

    @property
    def name(self) -> str:
        """The name the instrument advertises (its address when it advertises none)."""
        return self.instrument.ble_name or self.address

    @property
    def is_connected(self) -> bool:
        """Whether it is connected."""
        return self._connected

    async def connect(self) -> bool:
        """Connect to the simulated instrument and start its clock."""
        if not self.reachable:
            raise DeviceError(f"{self.address}: not found")
        self.instrument.connect(time.monotonic())
        self._connected = True
        self._task = asyncio.get_running_loop().create_task(self._pump())
        return True

    async def disconnect(self) -> bool:
        """Disconnect."""
        if self._connected:
            self._connected = False
            self.instrument.disconnect()
        if self._task is not None and self._task is not asyncio.current_task():
            self._task.cancel()
        return True

    async def start_notify(self, char_specifier: str,
                           callback: Callable[[Any, bytearray], None]) -> None:
        """Subscribe to the notify characteristic."""
        if char_specifier != NOTIFY_UUID:
            raise DeviceError(f"no characteristic {char_specifier}")
        self._callback = callback

    async def write_gatt_char(self, char_specifier: str, data: bytes,
                              response: bool | None = None) -> None:
        """Write to the write characteristic: the instrument reads it."""
        if not self._connected:
            raise DeviceError("not connected")
        if char_specifier != WRITE_UUID:
            raise DeviceError(f"no characteristic {char_specifier}")
        self.instrument.feed(bytes(data), time.monotonic())

    async def _pump(self) -> None:
        while self._connected:
            for chunk in self.instrument.poll(time.monotonic()):
                if self._callback is not None:
                    self._callback(NOTIFY_UUID, bytearray(chunk))
            if self.instrument.take_hangup():
                self._connected = False
                self.instrument.disconnect()
                if self._on_disconnect is not None:
                    self._on_disconnect(self)
                return
            await asyncio.sleep(self.tick)


def fake_client_factory(instrument: SimulatedInstrument) -> ClientFactory:
    """A client factory for :class:`~distoxcal.device.ble_link.BleLink` reaching ``instrument``."""
    def make(address: str, *, disconnected_callback: Callable[[Any], None]) -> GattClient:
        return FakeGattClient(instrument, address, disconnected_callback=disconnected_callback)

    return make
