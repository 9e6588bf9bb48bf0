"""The one door to the instrument: open it from what a caver gives, identified and checked.

A caver gives some of: the store, a family, a serial port or a BLE address (or the kind of link,
to be found by a scan), the instrument meant (by name or id), a calibration (whose instrument it
is), a backup to write back (whose instrument it is), the simulator, the link settings, and
something to tell what is done on the way (a scan, the family asked of the instrument, the link
chosen). :func:`open_instrument` turns that into an open :class:`Connection`:

1. the family: the one given, checked against the store's for the instrument meant; else the
   store's; else, on a serial port, the one the firmware tells (a DistoX A3 or a DistoX2);
2. the link: the one given; else the address the store keeps for the instrument, or the one
   port or BLE instrument a scan finds (:func:`~distoxcal.workflow.linking.choose_link`); or a
   simulated instrument, served on a pseudo-terminal (serial families) or a fake GATT client
   (BLE families);
3. the identity (:func:`~distoxcal.device.identity.identify`), refused when the store has the
   instrument meant as another family, or knows the one a scan found under another name; an
   instrument of the store reached by BLE keeps the address.

The command line (``distoxcal device ...``) and the workbench (``POST /api/device/connect``)
both call it; neither opens a device by itself.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass
from typing import Any, Literal

from distoxcal.device import (
    FAMILIES,
    Device,
    DeviceError,
    DeviceTimeoutError,
    Settings,
    connect,
    open_serial,
)
from distoxcal.device.ble_link import ClientFactory
from distoxcal.device.family import get_family
from distoxcal.device.identity import Identity, IdentityError, identify
from distoxcal.errors import DistoxcalError
from distoxcal.instruments import Family
from distoxcal.store import Instrument, Store
from distoxcal.workflow.in_force import note_firmware
from distoxcal.workflow.linking import (
    LinkChoice,
    LinkNotFoundError,
    check_found,
    choose_link,
    keep_address,
    meant_instrument,
)
from distoxcal.workflow.matching import check_family, known_family, stored_family

__all__ = ["Connection", "FamilyNeededError", "Simulator", "open_instrument"]

Transport = Literal["serial", "ble", "simulated"]
StoreSource = Store | Callable[[], Store]
"""The store, or a function that opens it when first needed (a command that names no
instrument never opens it)."""


class FamilyNeededError(DistoxcalError, ValueError):
    """The family of the instrument could not be told: ``reason`` says why."""

    exit_code = 2
    http_status = 422
    option = "family"

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(f"the instrument's family is needed ({', '.join(FAMILIES)}): {reason}")


@dataclass(frozen=True)
class Simulator:
    """A simulated instrument to open instead of a real one: the seed of the shots it holds,
    the seconds between two shots in calibration mode (None: all at once), and a change of the
    instrument since its calibration that every shot carries (``KIND:SIZE``,
    :func:`distoxcal.sim_change.parse_change`; None: unchanged)."""

    seed: int = 1
    shot_interval: float | None = 1.0
    change: str | None = None


@dataclass
class Connection:
    """An open instrument, identified: what :func:`open_instrument` gives."""

    device: Device
    identity: Identity
    link: LinkChoice
    """The port or address opened, and how it was chosen (``given``, ``simulated``, or in
    words: the store's address, or what a scan found)."""
    transport: Transport
    instrument: Instrument | None = None
    """The instrument of the store the caver meant (by name, id, calibration or backup),
    checked; None when none was meant or the store does not have it yet."""
    server: Any = None
    """The simulator's pseudo-terminal server, if any."""
    simulator: Any = None
    """The simulated instrument, if any."""

    @property
    def family(self) -> Family:
        """The family the instrument is talked to as."""
        return self.device.family

    @property
    def where(self) -> str:
        """The link's name: the port, or the address."""
        return str(self.device.link.name)

    def close(self) -> None:
        """Close the link and stop the simulator (never raises)."""
        with suppress(Exception):
            self.device.close()
        if self.server is not None:
            with suppress(Exception):
                self.server.stop()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class _Store:
    """The store, opened on first use when given as a function."""

    def __init__(self, source: StoreSource | None) -> None:
        self._source = source

    def __call__(self) -> Store:
        if self._source is None:
            raise LinkNotFoundError("no store to find the instrument in")
        if not isinstance(self._source, Store):
            self._source = self._source()
        return self._source


def open_instrument(
    store: StoreSource | None = None,
    *,
    family: str | None = None,
    port: str | None = None,
    ble: str | None = None,
    transport: Transport | None = None,
    instrument: str | int | None = None,
    calibration: str | int | None = None,
    backup: int | None = None,
    simulator: Simulator | None = None,
    settings: Settings | None = None,
    client_factory: ClientFactory | None = None,
    tell: Callable[[str], None] | None = None,
) -> Connection:
    """Open the instrument a caver means, identified and checked (see the module's text).

    Parameters
    ----------
    store : Store or callable, optional
        The store (or a function opening it), asked only when something is to be found in it.
    family : str, optional
        ``a3``, ``x310``, ``ble`` or ``cavway``; default: the store's for the instrument meant,
        else, on a serial port, the one its firmware tells.
    port, ble : str, optional
        The serial port or the BLE address (at most one).
    transport : {"serial", "ble", "simulated"}, optional
        The kind of link, when neither ``port`` nor ``ble`` is given: it is found by a scan of
        that kind ("simulated": ``simulator``'s, or the default one). Default: the family's.
    instrument : str or int, optional
        The instrument of the store meant, by id (which must be there) or by name (which may
        be new: :func:`~distoxcal.workflow.match_instrument` makes it when asked).
    calibration : str or int, optional
        A calibration of the store, whose instrument is meant when ``instrument`` is not given.
    backup : int, optional
        A backup to write back, whose instrument is meant when ``instrument`` is not given.
    simulator : Simulator, optional
        Open a simulated instrument of ``family`` instead.
    settings : Settings, optional
        Time-outs, the gap that ends a packet, the disputed opcodes.
    client_factory : ClientFactory, optional
        The GATT client of a BLE link (bleak's by default).
    tell : callable, optional
        Told, in words, what is done on the way: a scan about to listen, the family the firmware
        tells, the link chosen.

    Raises
    ------
    FamilyNeededError
        No family given, the store knows none, and the link tells none (BLE, a simulator).
    LinkNotFoundError
        No link given, and none found (or several).
    IdentityError
        The family given is not the store's, the instrument connected is of another family
        than the store has, or a scan found one the store knows under another name.
    DeviceError
        The instrument did not answer.

    """
    st = _Store(store)
    say = tell or (lambda _: None)
    if simulator is not None:
        transport = "simulated"
    if backup is not None and instrument is None:
        instrument = st().backup(backup).instrument_id
    inst = _meant(st, instrument, calibration)
    unlinked = port is None and ble is None and transport != "simulated"
    if unlinked and transport is None and inst is None and family is None:
        raise LinkNotFoundError("no link given, and no instrument named to find it by "
                                "(--instrument NAME, --family F)")
    fam = _family(st, family, inst, ble)
    if fam is None and (transport in ("ble", "simulated") or ble is not None):
        raise FamilyNeededError("a simulated instrument is of the family asked for"
                                if transport == "simulated" else
                                "nothing over a BLE link tells a DistoX BLE from a Cavway X1")
    server = sim = None
    if fam is not None and transport == "simulated":
        device, choice, server, sim = _simulate(fam, simulator or Simulator(), settings)
    else:
        choice = _choose(st, fam, transport, inst, say) if unlinked else LinkChoice(
            port, ble, "given")
        if fam is None:
            assert choice.port is not None  # a BLE link needs the family: refused above
            # a serial port: a DistoX A3 or a DistoX2, told apart by the firmware it reports;
            # the connection that asked is the one used
            device = open_serial(choice.port, settings)
            say(f"family: {device.family.key} (a {device.family.title}, by its firmware)")
        else:
            device = connect(fam, port=choice.port, ble=choice.ble, settings=settings,
                             client_factory=client_factory)
    kind: Transport = ("simulated" if sim is not None else
                       "serial" if choice.port is not None else "ble")
    try:
        try:
            identity = identify(device)
        except DeviceTimeoutError as e:
            raise _no_answer_as(e, device.family, family is not None, choice) from e
        if inst is not None:
            check_family(inst, identity.family)
            if kind != "simulated":
                check_found(st(), choice, identity, instrument=inst.name)
            if kind == "ble":
                inst = keep_address(st(), inst, str(device.link.name))
            note_firmware(st(), inst, identity, f"{kind} {device.link.name}")
    except BaseException:
        with suppress(Exception):
            device.close()
        if server is not None:
            server.stop()
        raise
    return Connection(device, identity, choice, kind, inst, server, sim)


def _no_answer_as(e: DeviceTimeoutError, fam: Family, given: bool,
                  choice: LinkChoice) -> DeviceError:
    """What a silence at the first question likely means: not the family it was asked as."""
    where = choice.port or choice.ble
    if given and choice.port is not None and fam.link == "ble":
        return DeviceError(f"{e}: nothing at {where} answers as a {fam.title}. A {fam.title} "
                           "talks BLE (--ble ADDRESS); on a serial port, leave the family out "
                           "and the instrument tells its own (a DistoX A3 or a DistoX2)")
    if given:
        return DeviceError(f"{e}: nothing at {where} answers as a {fam.title}: is it one? (on "
                           "a serial port, leave the family out and the instrument tells its "
                           "own; else check that it is on and in range)")
    return DeviceError(f"{e}: the instrument at {where} does not answer; check that it is on "
                       "and in range")


def _meant(st: _Store, instrument: str | int | None,
           calibration: str | int | None) -> Instrument | None:
    """The instrument of the store meant: by id (which must be there), by name or by the
    calibration's (None when the store has neither: a new one, to be made when asked)."""
    if isinstance(instrument, int):
        return st().instrument(instrument)
    if instrument is None and isinstance(calibration, int):
        return st().instrument(st().calibration(calibration).instrument_id)
    if instrument is None and calibration is None:
        return None
    return meant_instrument(st(), instrument=instrument,
                            calibration=None if calibration is None else str(calibration))


def _family(st: _Store, given: str | None, inst: Instrument | None,
            ble: str | None) -> Family | None:
    """The family given, checked against the store's for the instrument meant; else the
    store's; None when neither says."""
    known = stored_family(inst) if inst is not None else None
    if inst is None and ble is not None:
        known = known_family(st(), address=ble)
    if given is not None:
        fam = get_family(given)
        if known is not None and known.key != fam.key:
            raise IdentityError(f"--family {fam.key}, but the store has this instrument as a "
                                f"{known.title}: nothing was done")
        return fam
    return known


def _choose(st: _Store, fam: Family | None, transport: Transport | None,
            inst: Instrument | None, say: Callable[[str], None]) -> LinkChoice:
    """The link found for the instrument meant: the store's address, or a scan's."""
    # a family still to be asked of the instrument is an A3 or a DistoX2: on a serial port
    by = fam or get_family("x310")
    if transport is not None and by.link != transport:
        raise LinkNotFoundError(f"a {by.title} is reached by "
                                f"{'BLE' if by.link == 'ble' else 'a serial port'}")
    choice = choose_link(st(), by, instrument=None if inst is None else inst.name, on_scan=say)
    say(f"link: {choice.option()} ({choice.how})")
    return choice


def _simulate(fam: Family, spec: Simulator, settings: Settings | None
              ) -> tuple[Device, LinkChoice, Any, Any]:
    """A simulated instrument of ``fam``, served and connected to: the device, its link, the
    pseudo-terminal server (serial families) and the simulated instrument."""
    from distoxcal.device.sim import (
        PtyServer,
        SimulatedInstrument,
        fake_client_factory,
        simulated_shots,
        simulated_truth,
    )

    two = fam.sensor_sets == 2
    sim = SimulatedInstrument(fam.key, shots=simulated_shots(spec.seed, two_sensors=two),
                              shot_interval=spec.shot_interval, change=spec.change,
                              truth=simulated_truth(spec.seed, two_sensors=two),
                              change_seed=spec.seed)
    if fam.link == "serial":
        server = PtyServer(sim).start()
        try:
            dev = connect(fam.key, port=server.path, settings=settings)
        except BaseException:
            server.stop()
            raise
        return dev, LinkChoice(server.path, None, "simulated"), server, sim
    address = f"SIM:{fam.name}"
    dev = connect(fam.key, ble=address, settings=settings,
                  client_factory=fake_client_factory(sim))
    return dev, LinkChoice(None, address, "simulated"), None, sim
