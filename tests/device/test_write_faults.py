"""Coefficient writes over every fault kind, for every family, many times.

Where the link comes back within the retry window, the instrument ends holding exactly the old
block or exactly the new one, and the outcome says which. Where it stays gone, the outcome says
what the instrument may hold and how to write the backup back, and that statement is true of
the simulated instrument's memory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from distoxcal.coefficients import Coefficients
from distoxcal.device import DeviceError, block_to_image, image_to_block
from distoxcal.device.coefficients import describe_image
from distoxcal.device.identity import identify
from distoxcal.device.sim import Faults, SimulatedInstrument
from distoxcal.store import Store
from distoxcal.workflow import WriteSource, preflight, write

from .conftest import FAMILIES, FAST, served

WINDOW = 1.5
"""The retry window of these tests (the instruments' default is 30 s)."""
SETTINGS = FAST.with_(restore_window=WINDOW)


def _set(scale: float) -> bytes:
    """One sensor set's block: scaled identity matrices and small offsets (linear)."""
    eye = np.eye(3) * scale
    return Coefficients(aG=eye, bG=np.full(3, 0.01 * scale), aM=eye * 0.98,
                        bM=np.full(3, -0.02 * scale), nL=np.zeros(3)).block


def _blocks(family: str) -> tuple[bytes, bytes]:
    """(old, new) engine blocks for a family, different in every sensor set."""
    sets = 2 if family == "cavway" else 1
    return _set(0.9) * sets, _set(1.1) * sets


BEFORE = {"a3": 15, "x310": 16, "ble": 3, "cavway": 5}
"""Replies before the first write: identification (firmware, hardware, serial) and backup."""
WRITES = {"a3": 12, "x310": 13, "ble": 1, "cavway": 3}
"""Memory writes (each echoed) of a coefficient write."""


def _trials(family: str) -> list[tuple[str, Faults, bool]]:
    """(kind, faults, whether the link comes back within the window) of each trial."""
    base, writes = BEFORE[family], WRITES[family]
    n = base + 2 * writes
    drop = 60 if family == "cavway" else 25
    out: list[tuple[str, Faults, bool]] = []
    out += [("drop", Faults(drop_one_in=drop, seed=k), True) for k in range(4)]
    if family == "cavway":  # the link of issue 13 defect 10, which left a mixed block
        out += [("drop40", Faults(drop_one_in=40, seed=k), True) for k in (5, 8)]
    out += [("garbage", Faults(garbage_every=2 + k, seed=k), True) for k in range(3)]
    out += [("twice", Faults(send_twice=True), True)]
    out += [("disconnect", Faults(disconnect_after=1 + k * n // 4), True) for k in range(5)]
    out += [("echo", Faults(wrong_echo_on_write=1 + k), True) for k in range(min(writes, 4))]
    out += [("silent", Faults(silent_after=base + k * writes // 2, silent_for=0.3), True)
            for k in range(3)]
    # the link goes for good after the backup was read: before, within and after the writes
    out += [("gone", Faults(silent_after=base + k * writes // 2, silent_for=120.0), False)
            for k in range(3)]
    return out


@pytest.mark.parametrize("family", FAMILIES)
def test_every_fault_leaves_one_whole_block_or_says_what(family: str, tmp_path: Path) -> None:
    old_block, new_block = _blocks(family)
    info = b"\x55\x01" + bytes(14) if family == "cavway" else None
    old = block_to_image(family, old_block, info)
    with Store(str(tmp_path / "s.sqlite")) as st:
        inst = st.add_instrument("I", family=family)
        seen_kinds: set[str] = set()
        for kind, faults, comes_back in _trials(family):
            sim = SimulatedInstrument(family, image=old, faults=faults)
            pf = preflight(WriteSource(new_block, "the new block"), family, sim.firmware)
            assert pf.allowed
            # the lossiest link needs the longer window a real write has (30 s by default)
            window = 10.0 if kind == "drop40" else WINDOW
            with served(sim, settings=SETTINGS) as dev:
                try:
                    ident = identify(dev)
                except DeviceError:  # too lossy to say what it is: nothing is written
                    assert sim.image == old and sim.writes == 0
                    seen_kinds.add(kind + ":unidentified")
                    continue
                try:
                    r = write(dev, pf, store=st, instrument=inst.id, window=window,
                              info=info, identity=ident)
                except DeviceError as e:
                    # nothing could be read before writing: nothing was written
                    assert "nothing was written" in str(e), (kind, faults, e)
                    assert sim.image == old, (kind, faults)
                    seen_kinds.add(kind + ":unread")
                    continue
            new = block_to_image(family, new_block, info)
            trial = (kind, faults, r.message)
            if r.holds == "new":
                assert sim.image == new, trial
            elif r.holds == "old":
                assert sim.image == old, trial
                assert "holds its old block" in r.message, trial
            else:
                assert not comes_back, trial
                assert r.holds == "unknown", trial
                # how to restore: the stored backup, by id
                assert f"--restore {r.backup_id}" in r.message, trial
                assert st.backup(r.backup_id).block == image_to_block(family, old)
                # what it holds, as said, is what it holds
                if "it holds" in r.message and "was last read back" not in r.message:
                    assert describe_image(family, sim.image, new, old) in r.message, trial
                # the write stays in the journal, unfinished, with both images; the next trial
                # is another (simulated) instrument of the same serial: closed by hand here
                (open_write,) = st.open_writes(instrument=inst.id)
                assert (open_write.old_image, open_write.new_image) == (old, new), trial
                assert "unfinished" in r.message, trial
                with st.claim_instrument(open_write.key, instrument=inst.id, family=family,
                                         link="test", writer="test") as c:
                    c.settle(open_write, "a new simulated instrument")
            assert not st.open_writes(instrument=inst.id), trial
            seen_kinds.add(f"{kind}:{r.holds}")
    # the link that stays gone was met, and every kind that comes back ended whole
    # the link that stays gone was met in the middle of a write, and said so
    assert "gone:unknown" in seen_kinds, seen_kinds
