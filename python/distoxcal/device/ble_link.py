"""The BLE transport: a GATT client (bleak's, or a stand-in) behind the :class:`Link` interface.

bleak is asynchronous; the link runs its own event loop in a background thread, so that the
protocols above it stay plain blocking code. Notifications queue up until :meth:`BleLink.read`.
"""

from __future__ import annotations

import asyncio
import contextlib
import queue
import threading
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, TypeVar

from distoxcal.device.errors import DeviceError, DisconnectedError
from distoxcal.device.framing import NOTIFY_UUID, SERVICE_UUID, WRITE_UUID

__all__ = ["BleLink", "ClientFactory", "GattClient", "scan_ble"]

T = TypeVar("T")


class GattClient(Protocol):
    """The part of ``bleak.BleakClient`` the link uses."""

    @property
    def name(self) -> str:
        """The name the peripheral advertises (bleak: its address when it has none)."""
        ...

    @property
    def is_connected(self) -> bool:
        """Whether the client is connected."""
        ...

    async def connect(self) -> Any:
        """Connect to the peripheral."""
        ...

    async def disconnect(self) -> Any:
        """Disconnect."""
        ...

    async def start_notify(self, char_specifier: str,
                           callback: Callable[[Any, bytearray], None]) -> None:
        """Call ``callback(characteristic, data)`` on every notification."""
        ...

    async def write_gatt_char(self, char_specifier: str, data: bytes,
                              response: bool | None = None) -> None:
        """Write to a characteristic."""
        ...


class ClientFactory(Protocol):
    """Makes a :class:`GattClient` for an address (``bleak.BleakClient`` is one)."""

    def __call__(self, address: str, *, disconnected_callback: Callable[[Any], None]
                 ) -> GattClient:
        """A new, unconnected client."""
        ...


def _bleak_client(address: str, *, disconnected_callback: Callable[[Any], None]) -> GattClient:
    from bleak import BleakClient

    client: GattClient = BleakClient(address, disconnected_callback=disconnected_callback)
    return client


_DROPPED = object()


async def _coro(awaitable: Awaitable[T]) -> T:
    return await awaitable


class BleLink:
    """A BLE instrument as a :class:`~distoxcal.device.link.Link`.

    Parameters
    ----------
    address : str
        The instrument's Bluetooth address (or, on macOS, its identifier).
    client_factory : ClientFactory, optional
        Makes the GATT client; bleak's by default. Tests pass the simulator's fake.
    connect_timeout : float
        Seconds allowed for connecting.

    """

    message_oriented = True

    def __init__(self, address: str, *, client_factory: ClientFactory | None = None,
                 connect_timeout: float = 20.0) -> None:
        self._address = address
        self._factory: ClientFactory = client_factory or _bleak_client
        self._connect_timeout = connect_timeout
        self._client: GattClient | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._inbox: queue.Queue[object] = queue.Queue()
        self._up = False

    @property
    def name(self) -> str:
        """The instrument's address."""
        return self._address

    @property
    def is_open(self) -> bool:
        """Whether the link is connected."""
        return self._up

    @property
    def advertised_name(self) -> str | None:
        """The name the instrument advertises, once connected (None if it gives none)."""
        if self._client is None:
            return None
        name = self._client.name
        return None if not name or name == self._address else str(name)

    def _run(self, coro: Awaitable[T], timeout: float) -> T:
        if self._loop is None:
            raise DisconnectedError(f"{self._address}: not connected")
        fut = asyncio.run_coroutine_threadsafe(_coro(coro), self._loop)
        try:
            return fut.result(timeout)
        except TimeoutError:
            fut.cancel()
            raise DisconnectedError(f"{self._address}: no answer within {timeout:g} s") from None

    def open(self) -> None:
        """Connect and subscribe to the notifications."""
        if self._up:
            return
        if self._loop is None:
            loop = asyncio.new_event_loop()
            self._thread = threading.Thread(target=loop.run_forever, name="distoxcal-ble",
                                            daemon=True)
            self._loop = loop
            self._thread.start()
        self._inbox = queue.Queue()

        async def connect() -> None:
            client = self._factory(self._address, disconnected_callback=self._dropped)
            self._client = client
            await client.connect()
            await client.start_notify(NOTIFY_UUID, self._notified)

        try:
            self._run(connect(), self._connect_timeout)
        except DisconnectedError:
            self.close()
            raise
        except Exception as e:  # bleak raises its own errors and OSError
            self.close()
            raise DeviceError(f"{self._address}: cannot connect: {_why(e)}") from None
        self._up = True

    def _notified(self, _char: Any, data: bytearray) -> None:
        self._inbox.put(bytes(data))

    def _dropped(self, _client: Any) -> None:
        self._up = False
        self._inbox.put(_DROPPED)

    def close(self) -> None:
        """Disconnect and stop the background loop."""
        self._up = False
        client, self._client = self._client, None
        loop, self._loop = self._loop, None
        if loop is None:
            return
        if client is not None:
            with contextlib.suppress(Exception):  # already gone: nothing more to do
                asyncio.run_coroutine_threadsafe(_coro(client.disconnect()), loop).result(5.0)
        loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(5.0)
        loop.close()

    def write(self, data: bytes) -> None:
        """Write one framed message to the instrument's write characteristic."""
        client = self._client
        if not self._up or client is None:
            raise DisconnectedError(f"{self._address}: not connected")
        try:
            self._run(client.write_gatt_char(WRITE_UUID, bytes(data), response=None), 5.0)
        except DisconnectedError:
            self._up = False
            raise
        except Exception as e:
            self._up = False
            raise DisconnectedError(f"{self._address}: write failed: {e}") from None

    def read(self, timeout: float) -> bytes:
        """The next notification, or ``b""`` after ``timeout`` seconds."""
        try:
            item = self._inbox.get(timeout=max(0.0, timeout))
        except queue.Empty:
            if not self._up:
                raise DisconnectedError(f"{self._address}: disconnected") from None
            return b""
        if item is _DROPPED:
            raise DisconnectedError(f"{self._address}: disconnected")
        assert isinstance(item, bytes)
        return item

    def discard_input(self) -> None:
        """Drop queued notifications (a disconnection stays queued)."""
        dropped = False
        while True:
            try:
                item = self._inbox.get_nowait()
            except queue.Empty:
                break
            dropped = dropped or item is _DROPPED
        if dropped:
            self._inbox.put(_DROPPED)

    def __repr__(self) -> str:
        return f"<BleLink {self._address} {'open' if self._up else 'closed'}>"


def _why(e: BaseException) -> str:
    """A BLE failure in words a caver can act on: on Linux, bleak talks to BlueZ over the
    system D-Bus, and without either it says only "No such file or directory"."""
    text = str(e) or type(e).__name__
    if isinstance(e, (FileNotFoundError, ConnectionRefusedError)):
        return (f"no Bluetooth service to talk to ({text}): on Linux the system D-Bus and "
                "BlueZ (bluetoothd) must be running")
    if "org.bluez" in text:
        return f"BlueZ (bluetoothd) is not running ({text})"
    return text


def scan_ble(timeout: float = 5.0) -> list[dict[str, Any]]:
    """BLE instruments in range: ``address``, ``name`` and ``rssi`` of each.

    Those that advertise the DistoX service or a DistoX or Cavway name. Raises
    :class:`DeviceError` without an adapter.
    """
    try:
        from bleak import BleakScanner

        async def discover() -> Any:
            return await BleakScanner.discover(timeout=timeout, return_adv=True)

        found = asyncio.run(discover())
    except Exception as e:  # no adapter, no BlueZ, no permission
        raise DeviceError(f"BLE scan failed: {_why(e)}") from None
    out = []
    for address, (dev, adv) in found.items():
        name = adv.local_name or dev.name or ""
        uuids = [u.lower() for u in adv.service_uuids]
        if SERVICE_UUID in uuids or any(w in name.lower() for w in ("distox", "cavway")):
            out.append({"address": address, "name": name, "rssi": adv.rssi})
    return sorted(out, key=lambda d: -int(d["rssi"] or -999))
