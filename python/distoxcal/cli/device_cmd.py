"""``distoxcal device scan|info|mode|download|read-coeff|write-coeff|reset|shot|simulate``.

Each verb that talks to an instrument takes ``--port PATH`` (Bluetooth SPP, or a simulator's
pseudo-terminal) or ``--ble ADDRESS``, and ``--family``. What needs the calibration store
(``download --calib``, ``write-coeff NAME``, ``read-coeff --store``, the backups, the family of a
known instrument) goes through :class:`StoreSeam`, the one place that touches the store.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections.abc import Iterator
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.device import (
    FAMILIES,
    CalibrationShot,
    CoefficientWrite,
    Device,
    DeviceError,
    DownloadState,
    Settings,
    connect,
    decode_image,
    download,
    image_to_block,
    list_serial_ports,
    read_coefficients,
    reset_coefficients,
    scan_ble,
    write_coefficients,
)
from distoxcal.device.ble_link import ClientFactory
from distoxcal.device.settings import CAVWAY_MODES
from distoxcal.errors import DistoxcalError, OptionError

__all__ = ["CLIENT_FACTORY", "StoreSeam", "StoreUnavailableError", "register"]

CLIENT_FACTORY: ClientFactory | None = None
"""The GATT client behind ``--ble`` (None: bleak's). Tests put the simulator's fake here."""

MEAN_ERROR_WARNING_DEG = 0.5
"""TopoDroid warns before writing a calibration whose mean error is larger."""

# the store spells families its own way
_STORE_FAMILY = {"a3": "A3", "x310": "X310", "ble": "BLE", "cavway": "Cavway"}


class StoreUnavailableError(DistoxcalError):
    """The calibration store is not part of this build."""


# -- the store seam -----------------------------------------------------------------------------
class StoreSeam:
    """Everything the device commands need from the calibration store, and nothing else.

    Opened lazily: verbs that need no store never import it. The resume state of a download
    lives beside the database (``<db>.downloads.json``), written after each shot is stored; a
    shot stored just before a crash is recognised by its values when it comes again.
    """

    def __init__(self, db: str | None) -> None:
        self._path = db
        self._store: Any = None

    @property
    def store(self) -> Any:
        """The open :class:`distoxcal.store.Store`."""
        if self._store is None:
            try:
                from distoxcal.store import Store
            except ImportError as e:
                raise StoreUnavailableError(
                    f"the calibration store is not available ({e}): this needs it") from None
            self._store = Store(self._path)
        return self._store

    def close(self) -> None:
        """Close the store if it was opened."""
        if self._store is not None:
            self._store.close()
            self._store = None

    def known_family(self, instrument: str | None, address: str | None) -> str | None:
        """The family the store has for an instrument (by name, else by address), or None."""
        if instrument is None and address is None:
            return None
        try:
            st = self.store
        except StoreUnavailableError:
            return None
        inst = None
        if instrument is not None:
            with contextlib.suppress(DistoxcalError):
                inst = st.instrument(instrument)
        if inst is None and address is not None:
            inst = next((i for i in st.instruments()
                         if (i.address or "").lower() == address.lower()), None)
        if inst is None:
            return None
        back = {v.lower(): k for k, v in _STORE_FAMILY.items()}
        return back.get(str(inst.family).lower())

    def _instrument(self, name: str, family: str, address: str | None,
                    firmware: str | None) -> Any:
        st = self.store
        try:
            return st.instrument(name)
        except DistoxcalError:
            return st.add_instrument(name, family=_STORE_FAMILY[family], address=address,
                                     firmware=firmware)

    def calibration(self, name: str, *, instrument: str, family: str, address: str | None,
                    firmware: str | None, create: bool) -> tuple[Any, bool]:
        """The calibration ``name`` of ``instrument``; made (and the instrument) if new."""
        st = self.store
        inst = self._instrument(instrument, family, address, firmware)
        try:
            return st.calibration(name, instrument=inst.name), False
        except DistoxcalError:
            if not create:
                raise
        sensors = 2 if family == "cavway" else 1
        algorithm = "linear" if family in ("a3", "cavway") else "auto"
        return st.new_calibration(name, instrument=inst.name, algorithm=algorithm,
                                  sensors=sensors), True

    def last_shot(self, cal: Any) -> tuple[int, ...] | None:
        """The raw counts of the calibration's last stored shot."""
        table = self.store.shots(cal)
        if len(table) == 0:
            return None
        s = table.shots
        row = tuple(int(v) for v in s.raw[-1])
        if s.raw2 is not None:
            row += tuple(int(v) for v in s.raw2[-1])
        return row

    def add_shot(self, cal: Any, shot: CalibrationShot) -> None:
        """Append one downloaded shot to the calibration."""
        from distoxcal.shots import Shots
        from distoxcal.store import shots as stored_shots

        s = Shots.from_arrays([shot.raw], raw2=None if shot.raw2 is None else [shot.raw2])
        stored_shots.add(self.store.db, self.store.calibration(cal), s, times=[shot.received])

    def _state_file(self) -> str | None:
        path = self.store.path
        return None if path in (":memory:", "") else path + ".downloads.json"

    def load_state(self, cal: Any) -> DownloadState | None:
        """Where the last download into ``cal`` stopped, if one did."""
        f = self._state_file()
        if f is None or not os.path.exists(f):
            return None
        with open(f, encoding="utf-8") as fh:
            d = json.load(fh).get(str(cal.id))
        return None if d is None else DownloadState.from_dict(d)

    def save_state(self, cal: Any, state: DownloadState) -> None:
        """Remember where a download into ``cal`` is."""
        f = self._state_file()
        if f is None:
            return
        try:
            with open(f, encoding="utf-8") as fh:
                every = json.load(fh)
        except (FileNotFoundError, json.JSONDecodeError):
            every = {}
        every[str(cal.id)] = state.to_dict()
        tmp = f"{f}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(every, fh)
        os.replace(tmp, f)

    def result_to_write(self, name: str, *, instrument: str | None,
                        result_id: int | None) -> tuple[bytes, dict[str, Any], str]:
        """The block to write for calibration ``name``: (block, figures, description)."""
        st = self.store
        cal = st.calibration(name, instrument=instrument)
        res = st.result(result_id) if result_id is not None else st.latest_result(cal)
        if res is None or res.calibration_id != cal.id:
            raise OptionError("NAME", name, "a calibration with a computed result "
                                            "(distoxcal calib compute NAME)")
        if res.block is None:
            raise OptionError("--result", res.id, "a result with a coefficient block")
        return bytes(res.block), dict(res.figures), f"result {res.id} of {cal.name}"

    def shots_of(self, name: str, *, instrument: str | None) -> Any:
        """The calibration's normal (not deleted) shots, as :class:`~distoxcal.Shots`."""
        return self.store.shots(name, instrument=instrument, deleted=False).shots

    def store_block(self, cal: Any, block: bytes, origin: str) -> int:
        """Keep a coefficient block as an imported result of ``cal``; returns its id."""
        from distoxcal.store import results

        r = results.add_imported(self.store.db, self.store.calibration(cal), block=block,
                                 origin=origin)
        return int(r.id)


# -- options ------------------------------------------------------------------------------------
def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}")
    return v


def _add_link(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--port", metavar="PATH",
                   help="serial port: /dev/rfcomm0, /dev/tty.DistoX-1234, COM5, or the path "
                        "'device simulate' prints")
    g.add_argument("--ble", metavar="ADDRESS", help="Bluetooth LE address of the instrument")
    p.add_argument("--family", choices=list(FAMILIES),
                   help="a3 (DistoX A3), x310 (DistoX2), ble (DistoX BLE), cavway (Cavway X1); "
                        "default: the store's, for a known --instrument or address")
    p.add_argument("--instrument", metavar="NAME",
                   help="the instrument's name in the store (default: its address or serial)")
    p.add_argument("--timeout", type=_seconds, default=None, metavar="SECONDS",
                   help="wait for each reply (default 2; 5 for writes)")
    p.add_argument("--gap", type=_seconds, default=0.05, metavar="SECONDS",
                   help="silence that ends a packet on a serial link (default 0.05)")
    p.add_argument("--settle", type=_seconds, default=0.7, metavar="SECONDS",
                   help="wait after a mode command before reading the mode back (default 0.7)")
    p.add_argument("--trigger", choices=("0x38", "0x35"), default="0x38",
                   help="remote-shot opcode of a DistoX2: 0x38 (TopoDroid's, default) or 0x35 "
                        "(Heeb's notes); unverified on hardware")
    p.add_argument("--cavway-mode", choices=CAVWAY_MODES, default="toggle",
                   help="how to switch a Cavway's calibration mode (disputed; default toggle, "
                        "TopoDroid's 0x32); the mode is read back in any case")
    _add_db(p)
    add_json(p)


def _add_db(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", metavar="PATH", default=argparse.SUPPRESS,
                   help="the store's database file (default: $DISTOXCAL_DB, else the user's "
                        "data folder)")


def _add_yes(p: argparse.ArgumentParser) -> None:
    p.add_argument("--yes", action=argparse.BooleanOptionalAction, default=False,
                   help="write without asking")
    p.add_argument("--backup", metavar="FILE",
                   help="also write the instrument's block, read before writing, to this JSON "
                        "file")


def register(sub: Any) -> None:
    """Add the command and its verbs to the parser."""
    p = sub.add_parser("device", help="talk to an instrument (or a simulated one)",
                       description="Talk to an instrument over Bluetooth: switch calibration "
                                   "mode, download calibration shots, read and write "
                                   "coefficients safely. 'device simulate' serves a simulated "
                                   "instrument to try every verb without hardware.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))

    sc = verbs.add_parser("scan", help="list serial ports and BLE instruments",
                          description="List serial ports that may be instruments and, with "
                                      "--ble, the BLE instruments in range.")
    sc.add_argument("--ble", action=argparse.BooleanOptionalAction, default=True,
                    help="scan for BLE instruments too (default: yes)")
    sc.add_argument("--timeout", type=_seconds, default=5.0, metavar="SECONDS",
                    help="BLE scan time (default 5)")
    add_json(sc)
    sc.set_defaults(run=run_scan)

    inf = verbs.add_parser("info", help="family, firmware, hardware, mode, coefficients",
                           description="Show what the instrument says about itself.")
    _add_link(inf)
    inf.set_defaults(run=run_info)

    mo = verbs.add_parser("mode", help="calibration mode on, off, or its status",
                          description="Switch calibration mode on or off and read it back, or "
                                      "show it.")
    mo.add_argument("state", choices=("on", "off", "status"))
    _add_link(mo)
    mo.set_defaults(run=run_mode)

    dl = verbs.add_parser("download", help="download calibration shots into the store",
                          description="Download calibration shots (G then M) into a "
                                      "calibration of the store, created and bound to the "
                                      "instrument if new, as they arrive, with a live count. "
                                      "Shots the instrument kept come too; nothing is lost or "
                                      "doubled across retransmissions and reconnections, and a "
                                      "stopped download resumes where it stopped.")
    dl.add_argument("--calib", metavar="NAME", required=True, help="the calibration")
    dl.add_argument("--count", type=int, metavar="N", help="stop after N shots")
    dl.add_argument("--idle", type=_seconds, default=10.0, metavar="SECONDS",
                    help="stop when nothing new comes for this long (default 10; 0: until "
                         "interrupted)")
    dl.add_argument("--mode", action=argparse.BooleanOptionalAction, default=False,
                    help="switch calibration mode on first (default: no)")
    _add_link(dl)
    dl.set_defaults(run=run_download)

    rc = verbs.add_parser("read-coeff", help="show the instrument's coefficients",
                          description="Read and show the instrument's coefficients; --store "
                                      "keeps them as a result of a calibration.")
    rc.add_argument("--store", metavar="NAME", help="keep them as a result of calibration NAME "
                                                    "(created and bound if new)")
    _add_link(rc)
    rc.set_defaults(run=run_read_coeff)

    wc = verbs.add_parser("write-coeff", help="write a calibration's coefficients safely",
                          description="Write the latest result of calibration NAME to the "
                                      "instrument: its block is read and stored first as a "
                                      "backup; non-linear terms are refused where the family "
                                      "or firmware lacks them; an angle coverage under 95% or "
                                      "a mean error over 0.5 degrees is warned of; the block "
                                      "is read "
                                      "back and, on any mismatch, the backup is written back. "
                                      "The instrument ends with its old block or the new one, "
                                      "and the command says which.")
    wc.add_argument("name", metavar="NAME", nargs="?",
                    help="the calibration in the store")
    wc.add_argument("--result", type=int, metavar="ID", help="this result, not the latest")
    wc.add_argument("--file", metavar="FILE",
                    help="instead of NAME: a result saved as JSON (CalibrationResult.to_json)")
    _add_yes(wc)
    _add_link(wc)
    wc.set_defaults(run=run_write_coeff)

    rs = verbs.add_parser("reset", help="write the neutral (factory) block, after a backup",
                          description="Write the neutral coefficients (a factory reset of the "
                                      "calibration), after backing up the instrument's block "
                                      "to the store (--store NAME) or a file (--backup FILE) "
                                      "and a confirmation.")
    rs.add_argument("--store", metavar="NAME",
                    help="keep the backup as a result of calibration NAME")
    _add_yes(rs)
    _add_link(rs)
    rs.set_defaults(run=run_reset)

    sh = verbs.add_parser("shot", help="take a calibration shot remotely",
                          description="Laser on, take a shot, and download it (into --calib "
                                      "NAME if given).")
    sh.add_argument("--calib", metavar="NAME", help="store the shot in this calibration")
    sh.add_argument("--wait", type=_seconds, default=0.5, metavar="SECONDS",
                    help="between laser on and the shot (default 0.5)")
    sh.add_argument("--idle", type=_seconds, default=10.0, metavar="SECONDS",
                    help="how long to wait for the shot (default 10)")
    _add_link(sh)
    sh.set_defaults(run=run_shot)

    si = verbs.add_parser("simulate", help="serve a simulated instrument on a pseudo-terminal",
                          description="Serve a simulated instrument on a pseudo-terminal and "
                                      "print its path, to use with --port. Every family, BLE "
                                      "ones included (their framed protocol over the "
                                      "terminal). Runs until interrupted or --for SECONDS.")
    si.add_argument("--family", choices=list(FAMILIES), required=True)
    si.add_argument("--shots", metavar="FILE",
                    help="the shots it holds (default: distoxcal's simulator, --seed)")
    si.add_argument("--seed", type=int, default=1, help="seed of the simulated shots")
    si.add_argument("--no-shots", dest="no_shots", action="store_true",
                    help="hold no shots")
    si.add_argument("--interval", type=_seconds, default=None, metavar="SECONDS",
                    help="take a new shot this often in calibration mode, instead of holding "
                         "them all from the start")
    si.add_argument("--retransmit", type=_seconds, default=5.0, metavar="SECONDS",
                    help="repeat an unacknowledged packet this often (default 5, as the "
                         "instruments do)")
    si.add_argument("--faults", default="", metavar="SPEC",
                    help="e.g. drop=50,garbage=7,twice,disconnect=20,echo=3,silent=10:2.5")
    si.add_argument("--firmware", metavar="X.Y", help="firmware it reports")
    si.add_argument("--calibration-mode", action=argparse.BooleanOptionalAction, default=False,
                    help="start in calibration mode")
    si.add_argument("--for", dest="duration", type=_seconds, default=None, metavar="SECONDS",
                    help="stop after this long")
    si.add_argument("--path", help="where to put the terminal's link (default: a temporary "
                                   "folder)")
    si.set_defaults(run=run_simulate)


# -- helpers ------------------------------------------------------------------------------------
def _settings(args: argparse.Namespace) -> Settings:
    t = args.timeout
    return Settings(read_timeout=2.0 if t is None else t, write_timeout=5.0 if t is None else t,
                    gap=args.gap, mode_settle=args.settle, trigger=int(args.trigger, 16),
                    cavway_mode=args.cavway_mode)


def _family(args: argparse.Namespace, seam: StoreSeam) -> str:
    if args.family:
        return str(args.family)
    known = seam.known_family(args.instrument, args.ble)
    if known is None:
        raise OptionError("--family", None, "one of " + ", ".join(FAMILIES)
                                            + " (the store does not know this instrument)")
    return known


@contextlib.contextmanager
def _session(args: argparse.Namespace) -> Iterator[tuple[Device, StoreSeam]]:
    seam = StoreSeam(getattr(args, "db", None))
    try:
        family = _family(args, seam)
        dev = connect(family, port=args.port, ble=args.ble, settings=_settings(args),
                      client_factory=CLIENT_FACTORY)
        try:
            yield dev, seam
        finally:
            dev.close()
    finally:
        seam.close()


def _instrument_name(args: argparse.Namespace, dev: Device) -> str:
    if args.instrument:
        return str(args.instrument)
    if args.ble:
        return str(args.ble)
    if dev.family.name in ("a3", "x310"):
        serial = int.from_bytes(dev.read_memory(0x8008, 4)[:2], "little")
        return f"DistoX-{serial:04d}"
    return os.path.basename(str(args.port))


def _confirm(args: argparse.Namespace, question: str) -> None:
    if args.yes:
        return
    if not sys.stdin.isatty():
        raise OptionError("--yes", False, f"--yes to confirm ({question}): no terminal to ask")
    sys.stderr.write(f"{question} [y/N] ")
    sys.stderr.flush()
    if sys.stdin.readline().strip().lower() not in ("y", "yes"):
        raise OptionError("confirmation", "no", "yes")


def _image_dict(family: str, image: bytes) -> dict[str, Any]:
    sets = decode_image(family, image)
    return {"image_hex": image.hex(), "coeff_hex": image_to_block(family, image).hex(),
            "sets": [{k: v.tolist() for k, v in s.items() if k != "block"} for s in sets]}


def _image_text(family: str, image: bytes) -> str:
    lines = []
    sets = decode_image(family, image)
    for i, s in enumerate(sets, start=1):
        if len(sets) > 1:
            lines.append(f"sensor set {i}")
        for sensor in ("G", "M"):
            a, b = s[f"a{sensor}"], s[f"b{sensor}"]
            for k, axis in enumerate("xyz"):
                lines.append(f"{sensor}{axis}  " + "  ".join(f"{v:8.4f}" for v in (b[k], *a[k])))
        lines.append("NL  " + "  ".join(f"{v:8.4f}" for v in s["nL"]))
    lines.append(f"block {image_to_block(family, image).hex()}")
    return "\n".join(lines)


def _coverage_warning(shots: Any) -> str | None:
    """TopoDroid's warning for an angle coverage under 95%, where distoxcal can compute it."""
    import importlib

    try:  # by name: the coverage module arrives apart from this one
        module = importlib.import_module("distoxcal.coverage")
    except ImportError:  # no coverage figure in this build: the check is not made
        return None
    warning: str | None = module.coverage(shots).warning
    return warning


def _write_backup_file(path: str, family: str, image: bytes) -> None:
    d = {"family": family, "time": time.time(), **_image_dict(family, image)}
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(d, fh, indent=1)
    os.replace(tmp, path)


def _write_report(args: argparse.Namespace, r: CoefficientWrite, what: str,
                  extra: dict[str, Any]) -> int:
    from distoxcal.cli.main import EXIT_FAILED, EXIT_OK

    if args.json:
        print_json({"holds": r.holds, "written": r.written, "restored": r.restored,
                    "message": r.message, "error": r.error, "image_hex": r.image.hex(),
                    "backup_hex": r.backup.hex(), **extra})
    elif r.ok:
        print(f"the instrument holds the new block ({what}): {r.message}")
    if not r.ok:
        sys.stderr.write(f"error: {r.message}\n")
        return EXIT_FAILED
    return EXIT_OK


# -- verbs --------------------------------------------------------------------------------------
def run_scan(args: argparse.Namespace) -> int:
    """Run ``device scan``."""
    ports = list_serial_ports()
    found: list[dict[str, Any]] = []
    ble_error = None
    if args.ble:
        try:
            found = scan_ble(args.timeout)
        except DeviceError as e:
            ble_error = str(e)
    if args.json:
        print_json({"serial": ports, "ble": found, "ble_error": ble_error})
        return 0
    for p in ports:
        print(f"serial  {p['port']}  {p['description']}")
    for d in found:
        print(f"ble     {d['address']}  {d['name']}  rssi {d['rssi']}")
    if not ports and not found:
        print("nothing found")
    if ble_error:
        sys.stderr.write(f"warning: {ble_error}\n")
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Run ``device info``."""
    with _session(args) as (dev, _):
        fw, hw = dev.firmware(), dev.hardware()
        mode = dev.calibration_mode()
        image = read_coefficients(dev)
        fam = dev.family
        d: dict[str, Any] = {"family": fam.name, "title": fam.title, "link": dev.link.name,
                             "firmware": str(fw), "hardware": str(hw), "calibration_mode": mode,
                             "nonlinear_supported": fam.supports_nonlinear(fw),
                             "coeff_hex": image_to_block(fam, image).hex()}
        if fam.name in ("a3", "x310"):
            d["serial"] = int.from_bytes(dev.read_memory(0x8008, 4)[:2], "little")
    if args.json:
        print_json(d)
    else:
        print(f"{d['title']} on {d['link']}")
        print(f"firmware {d['firmware']}, hardware {d['hardware']}"
              + (f", serial {d['serial']}" if "serial" in d else ""))
        print(f"calibration mode {'on' if mode else 'off'}; non-linear term "
              f"{'supported' if d['nonlinear_supported'] else 'not supported'}")
        print(_image_text(fam.name, image))
    return 0


def run_mode(args: argparse.Namespace) -> int:
    """Run ``device mode on|off|status``."""
    with _session(args) as (dev, _):
        before = dev.calibration_mode()
        state = before if args.state == "status" else dev.set_calibration_mode(args.state == "on")
    if args.json:
        print_json({"calibration_mode": state, "changed": state != before})
    else:
        print(f"calibration mode {'on' if state else 'off'}"
              + (" (switched)" if state != before else ""))
    return 0


class _Progress:
    """The live count of a download, on standard error."""

    def __init__(self, quiet: bool) -> None:
        self.tty = sys.stderr.isatty()
        self.quiet = quiet
        self.n = 0

    def shot(self, total: int) -> None:
        self.n += 1
        if self.tty:
            sys.stderr.write(f"\rdownloaded {self.n} shot(s), {total} in the calibration")
        elif not self.quiet:
            sys.stderr.write(f"downloaded {self.n}\n")
        sys.stderr.flush()

    def done(self) -> None:
        if self.tty and self.n:
            sys.stderr.write("\n")


def run_download(args: argparse.Namespace) -> int:
    """Run ``device download``."""
    if args.count is not None and args.count < 1:
        raise OptionError("--count", args.count, "a positive number")
    with _session(args) as (dev, seam):
        fw = dev.firmware()
        cal, created = seam.calibration(
            args.calib, instrument=_instrument_name(args, dev), family=dev.family.name,
            address=args.ble, firmware=f"{fw.major}.{fw.minor}", create=True)
        state = None if created else seam.load_state(cal)
        last = None if created else seam.last_shot(cal)
        total = int(cal.n_shots)
        progress = _Progress(args.json)
        if args.mode:
            dev.set_calibration_mode(True)

        def sink(shot: CalibrationShot | None, st: DownloadState) -> None:
            nonlocal total
            if shot is not None:
                seam.add_shot(cal, shot)
                total += 1
            seam.save_state(cal, st)
            if shot is not None:
                progress.shot(total)

        try:
            report = download(dev, sink, state=state, count=args.count, idle=args.idle,
                              last_shot=last)
            reason = report.reason
            taken = report.shots
            events = report.events
        except KeyboardInterrupt:
            reason, taken, events = "interrupted", progress.n, []
        progress.done()
    d = {"calibration": cal.name, "instrument": cal.instrument, "created": created,
         "downloaded": taken, "shots": total, "reason": reason, "events": events}
    if args.json:
        print_json(d)
    else:
        why = {"count": "as many as asked", "idle": f"nothing new for {args.idle:g} s",
               "interrupted": "interrupted; run again to resume",
               "stopped": "stopped"}[reason]
        print(f"{taken} shot(s) downloaded into {cal.name} ({cal.instrument}), {total} in all; "
              f"{why}")
    return 0


def run_read_coeff(args: argparse.Namespace) -> int:
    """Run ``device read-coeff``."""
    with _session(args) as (dev, seam):
        image = read_coefficients(dev)
        fam = dev.family.name
        stored = None
        if args.store:
            fw = dev.firmware()
            cal, _ = seam.calibration(args.store, instrument=_instrument_name(args, dev),
                                      family=fam, address=args.ble,
                                      firmware=f"{fw.major}.{fw.minor}", create=True)
            stored = seam.store_block(cal, image_to_block(fam, image),
                                      f"device:{dev.link.name}")
    if args.json:
        print_json({"family": fam, **_image_dict(fam, image), "stored_result": stored})
    else:
        print(_image_text(fam, image))
        if stored is not None:
            print(f"stored as result {stored} of {args.store}")
    return 0


def _backup_hook(args: argparse.Namespace, seam: StoreSeam, dev: Device, cal: Any,
                 what: str) -> Any:
    fam = dev.family.name

    def keep(image: bytes) -> None:
        if cal is not None:
            seam.store_block(cal, image_to_block(fam, image),
                             f"backup:{dev.link.name} before {what}")
        if args.backup:
            _write_backup_file(args.backup, fam, image)

    return keep


def run_write_coeff(args: argparse.Namespace) -> int:
    """Run ``device write-coeff``."""
    if (args.name is None) == (args.file is None):
        raise OptionError("NAME/--file", None, "a calibration NAME or --file FILE")
    with _session(args) as (dev, seam):
        if args.file:
            from distoxcal.result import CalibrationResult

            with open(args.file, encoding="utf-8") as fh:
                res = CalibrationResult.from_json(fh.read())
            block, figures, what, cal = res.block, res.to_dict(), args.file, None
        else:
            block, figures, what = seam.result_to_write(args.name, instrument=args.instrument,
                                                        result_id=args.result)
            cal = seam.store.calibration(args.name, instrument=args.instrument)
        if len(block) != dev.family.block_length:
            raise OptionError("NAME", what, f"a {dev.family.block_length}-byte block for the "
                                            f"{dev.family.title}, not {len(block)} bytes")
        delta = figures.get("delta_deg")
        warnings_: list[str] = []
        if args.file is None:
            cov = _coverage_warning(seam.shots_of(args.name, instrument=args.instrument))
            if cov is not None:
                warnings_.append(cov)
        if delta is not None and delta > MEAN_ERROR_WARNING_DEG:
            warnings_.append(f"mean error {delta:.2f}° is over {MEAN_ERROR_WARNING_DEG}°")
        for w in warnings_:
            sys.stderr.write(f"warning: {w}\n")
        _confirm(args, f"write {what} to the {dev.family.title} on {dev.link.name}"
                       + (", despite the warning" if warnings_ else "") + "?")
        info = None
        if dev.family.name == "cavway" and args.file is None:
            from distoxcal.device.coefficients import cavway_info

            info = cavway_info(time_s=int(time.time()), delta_deg=delta,
                               stddev_deg=figures.get("delta_stddev_deg"),
                               max_error_deg=figures.get("max_error_deg"),
                               dip_deg=figures.get("dip_deg"))
        r = write_coefficients(dev, block, info=info,
                               on_backup=_backup_hook(args, seam, dev, cal, what))
    return _write_report(args, r, what, {"source": what, "warnings": warnings_})


def run_reset(args: argparse.Namespace) -> int:
    """Run ``device reset``."""
    if not args.store and not args.backup:
        raise OptionError("--store/--backup", None,
                          "somewhere to keep the backup: --store NAME or --backup FILE")
    with _session(args) as (dev, seam):
        cal = None
        if args.store:
            fw = dev.firmware()
            cal, _ = seam.calibration(args.store, instrument=_instrument_name(args, dev),
                                      family=dev.family.name, address=args.ble,
                                      firmware=f"{fw.major}.{fw.minor}", create=True)
        _confirm(args, f"reset the coefficients of the {dev.family.title} on {dev.link.name} "
                       "to neutral?")
        r = reset_coefficients(dev, on_backup=_backup_hook(args, seam, dev, cal, "reset"))
    return _write_report(args, r, "the neutral block", {"source": "neutral"})


def run_shot(args: argparse.Namespace) -> int:
    """Run ``device shot``."""
    with _session(args) as (dev, seam):
        cal = None
        if args.calib:
            fw = dev.firmware()
            cal, _ = seam.calibration(args.calib, instrument=_instrument_name(args, dev),
                                      family=dev.family.name, address=args.ble,
                                      firmware=f"{fw.major}.{fw.minor}", create=True)
        got: list[CalibrationShot] = []

        def sink(shot: CalibrationShot | None, _: DownloadState) -> None:
            if shot is not None:
                if cal is not None:
                    seam.add_shot(cal, shot)
                got.append(shot)

        dev.laser(True)
        time.sleep(args.wait)
        dev.trigger()
        download(dev, sink, count=1, idle=args.idle)
    if not got:
        raise DeviceError("no calibration shot came (is the instrument in calibration mode?)")
    s = got[0]
    d = {"raw": list(s.raw), "raw2": None if s.raw2 is None else list(s.raw2),
         "number": s.number, "stored_in": None if cal is None else cal.name}
    if args.json:
        print_json(d)
    else:
        print("shot " + " ".join(str(v) for v in s.raw)
              + ("" if s.raw2 is None else " | " + " ".join(str(v) for v in s.raw2))
              + ("" if cal is None else f" -> {cal.name}"))
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    """Run ``device simulate``."""
    from distoxcal.device import Version
    from distoxcal.device.sim import Faults, PtyServer, SimulatedInstrument, simulated_shots

    faults = Faults.parse(args.faults)
    firmware = None
    if args.firmware:
        try:
            parts = [int(x) for x in args.firmware.split(".")]
            firmware = Version(*[*parts, 0, 0][:3])
        except (ValueError, TypeError):
            raise OptionError("--firmware", args.firmware, "a version such as 2.5") from None
    shots: Any = None
    if not args.no_shots:
        shots = args.shots or simulated_shots(args.seed, two_sensors=args.family == "cavway")
    sim = SimulatedInstrument(args.family, shots=shots, shot_interval=args.interval,
                              firmware=firmware, retransmit=args.retransmit, faults=faults,
                              calibration_mode=args.calibration_mode)
    server = PtyServer(sim, path=args.path).start()
    print(server.path, flush=True)
    sys.stderr.write(f"serving a simulated {sim.family.title} (firmware {sim.firmware}) with "
                     f"{sim.pending} packet(s) waiting; use --port {server.path} --family "
                     f"{args.family}; Ctrl-C stops\n")
    sys.stderr.flush()
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while end is None or time.monotonic() < end:
            time.sleep(0.05)
            if server.error is not None:
                raise DeviceError(f"the simulator stopped: {server.error}")
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    sys.stderr.write(f"served {sim.packets_sent} packet(s), {sim.acks} acknowledged, "
                     f"{sim.writes} memory write(s)\n")
    return 0
