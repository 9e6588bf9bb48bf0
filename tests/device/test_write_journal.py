"""The write journal (issue 21, items 1 and 2): ``kill -9`` of ``device write-coeff`` at random
moments, on the simulated instrument of every family that writes; two writers at once.

A killed write leaves its journal row open. The next ``device`` command finds it, says so, and
settles it: after it the instrument holds exactly the old or the new block, and no backup in
the store is a mixed block. The writer runs in a child process (forked, so that each run costs
milliseconds, not an interpreter's start), and the simulator's own input hook kills it with
SIGKILL at a random byte of what it sends: from before the first memory write to after the last.
The reproduction this replaces is ``tests/data/repro/r3-kill-write-coeff.sh``.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from distoxcal.cli.main import main
from distoxcal.device import block_to_image, image_to_block
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.store import Store

from .conftest import FAMILIES
from .test_write_faults import _blocks

KILLS = 10
"""Random kill moments per test; three tests per family make the 30 the issue asks for (three,
so that parallel test workers share them)."""
PARTS = 3
LINK = ["--timeout", "0.3", "--gap", "0.002", "--settle", "0"]


def _backup_file(path: Path, family: str, block: bytes, image: bytes) -> str:
    """A block as ``write-coeff --file`` takes it (the shape of a ``--backup`` file)."""
    path.write_text(json.dumps({"family": family, "coeff_hex": block.hex(),
                                "image_hex": image.hex()}), encoding="utf-8")
    return str(path)


def _forked(argv: list[str]) -> int:
    """Run the command line in a child process; returns its pid."""
    pid = os.fork()
    if pid == 0:  # the child: its output is not looked at
        code = 1
        try:
            sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115
            code = main(argv)
        finally:
            os._exit(code)
    return pid


def _reap(pid: int, limit: float = 30.0) -> int:
    """Wait for the child; one that has not ended within ``limit`` seconds is killed and the
    test fails (a fork that met a lock held by another thread would otherwise hang it)."""
    end = time.monotonic() + limit
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() > end:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            pytest.fail(f"the forked command line (process {pid}) did not end")
        time.sleep(0.002)


def _killer(sim: SimulatedInstrument, pid: int, at: int) -> Callable[[int], None]:
    start = sim.bytes_in

    def hook(n: int) -> None:
        if n - start >= at:
            sim.on_input = None
            os.kill(pid, signal.SIGKILL)

    return hook


@pytest.mark.parametrize("part", range(PARTS))
@pytest.mark.parametrize("family", FAMILIES)
def test_kill_9_mid_write_is_found_and_settled(family: str, part: int, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rng = random.Random(f"kill-{family}-{part}")
    info = b"\x55\x01" + bytes(14) if family == "cavway" else None
    blocks = _blocks(family)
    images = tuple(block_to_image(family, b, info) for b in blocks)
    files = [_backup_file(tmp_path / f"{k}.json", family, b, i)
             for k, b, i in zip(("old", "new"), blocks, images, strict=True)]
    db = str(tmp_path / "s.sqlite")
    sim = SimulatedInstrument(family, image=images[0])
    with PtyServer(sim, tick=0.0005) as server:
        link = ["--port", server.path, "--family", family, *LINK, "--db", db]
        assert main(["device", "read-coeff", *link, "--instrument", "cave",
                     "--add-instrument", "--store"]) == 0
        # one whole write first: how many bytes it sends, before the first memory write and
        # in all (the kills fall in between, a little before and after)
        first: list[int] = []
        base = sim.bytes_in

        def watch(n: int) -> None:
            if sim.writes and not first:
                first.append(n - base)

        sim.on_input = watch
        assert _reap(_forked(["device", "write-coeff", "--file", files[1], *link,
                              "--instrument", "cave", "--yes"])) == 0
        sim.on_input = None
        assert sim.image == images[1]
        lo, hi = first[0] - 20, sim.bytes_in - base + 5
        found = settled_by_write = 0
        for trial in range(KILLS):
            target = 0 if sim.image == images[1] else 1
            at = rng.randint(lo, hi)
            pid = _forked(["device", "write-coeff", "--file", files[target], *link,
                           "--instrument", "cave", "--yes"])
            sim.on_input = _killer(sim, pid, at)
            _reap(pid)
            sim.on_input = None
            with Store(db) as st:
                left = [e for e in st.open_writes() if e.sent_anything]
            capsys.readouterr()
            # the next device command: a write (--yes restores), or info settling as asked
            if trial % 3 == 0:
                code = main(["device", "write-coeff", "--file", files[target], *link,
                             "--instrument", "cave", "--yes"])
            else:
                code = main(["device", "info", *link, "--unfinished",
                             rng.choice(["restore", "finish"])])
            err = capsys.readouterr().err
            assert code == 0, (trial, at, err)
            if left:
                found += 1
                settled_by_write += trial % 3 == 0
                assert "unfinished coefficient write" in err, (trial, at, err)
                assert "is settled" in err or "is restored" in err or "is finished" in err, err
            assert sim.image in images, (trial, at, err)
            with Store(db) as st:
                assert st.open_writes() == [], (trial, at, err)
                for b in st.backups():
                    assert b.block in {image_to_block(family, i) for i in images}, (trial, b)
        assert server.error is None
    # the kills did land inside writes, and each of those was found the next time
    assert found >= KILLS // 3, found


def test_no_backup_is_taken_of_what_an_unfinished_write_left(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The reproduction's third point: the next write kept the mixed block as its backup.
    from distoxcal.store import instrument_key

    old_block, new_block = _blocks("x310")
    old, new = block_to_image("x310", old_block), block_to_image("x310", new_block)
    db = str(tmp_path / "s.sqlite")
    sim = SimulatedInstrument("x310", image=old)
    with PtyServer(sim, tick=0.0005) as server:
        link = ["--port", server.path, "--family", "x310", *LINK, "--db", db]
        assert main(["device", "read-coeff", *link, "--instrument", "cave",
                     "--add-instrument", "--store"]) == 0
        with Store(db) as st:
            c = st.claim_instrument(instrument_key("x310", sim.serial, server.path),
                                    instrument="cave", family="x310", link=server.path,
                                    writer="device write-coeff")
            c.begin("the new block")
            c.record_images(old, new)
            c.release()  # killed
        mixed = new[:24] + old[24:]
        sim.set_image(mixed)
        capsys.readouterr()
        new_file = _backup_file(tmp_path / "new.json", "x310", new_block, new)
        # with no terminal and no choice, nothing is done, and nothing is kept
        for argv in (["device", "read-coeff", *link, "--store"],
                     ["device", "write-coeff", "--file", new_file, *link, "--instrument",
                      "cave"],
                     ["device", "mode", "on", *link]):
            assert main(argv) == 1, argv
            err = capsys.readouterr().err
            assert "unfinished coefficient write" in err and "nothing was done" in err, err
            assert "0x8010-0x8027 the new coefficients" in err, err
            assert sim.image == mixed and not sim.calibration_mode
        # info shows it, and goes on
        assert main(["device", "info", *link, "--json"]) == 0
        out = capsys.readouterr()
        assert json.loads(out.out)["unfinished_writes"][0]["what"] == "the new block"
        assert sim.image == mixed
        # --unfinished finish writes the new block whole
        assert main(["device", "info", *link, "--unfinished", "finish"]) == 0
        assert "is finished" in capsys.readouterr().err
        assert sim.image == new
        with Store(db) as st:
            assert [b.block for b in st.backups()] == [old_block]
            assert st.open_writes() == []
