"""Ctrl-C in the middle of a coefficient write: held off until the write is read back, so that
the instrument never holds part of one block and part of another. Run in a child process (the
interrupt is a real SIGINT, sent to itself after the write's second packet), through the
command line's ``device write-coeff``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import distoxcal

from .conftest import FAST_CLI, ONE_SET

CHILD = r"""
import os, signal, sys
from distoxcal.cli.main import main
from distoxcal.device import image_to_block
from distoxcal.device.base import Device
from distoxcal.device.serial_link import SerialLink
from distoxcal.device.sim import PtyServer, SimulatedInstrument

family, result, *fast = sys.argv[1:]
sim = SimulatedInstrument(family)
before = sim.image
armed, sent = [False], [0]
write_image, link_write = Device.write_image, SerialLink.write

def arming(self, image):
    armed[0] = True
    return write_image(self, image)

def interrupting(self, data):
    link_write(self, data)
    if armed[0]:
        sent[0] += 1
        if sent[0] == 2:  # the write has begun and is not done: Ctrl-C
            os.kill(os.getpid(), signal.SIGINT)

Device.write_image, SerialLink.write = arming, interrupting
with PtyServer(sim) as server:
    code = main(["device", "write-coeff", "--file", result, "--yes", "--port", server.path,
                 "--family", family, *fast])
print("code", code, "interrupted", sent[0] >= 2)
print("image", image_to_block(family, sim.image).hex(), "before",
      image_to_block(family, before).hex())
"""


@pytest.mark.parametrize("family", ["a3", "x310"])
def test_ctrl_c_during_a_write_leaves_the_instrument_whole(family: str, tmp_path: Path) -> None:
    r = distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four")
    res = tmp_path / "r.json"
    res.write_text(r.to_json())
    p = subprocess.run([sys.executable, "-c", CHILD, family, str(res), *FAST_CLI],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    lines = dict(line.split(" ", 1) for line in p.stdout.splitlines())
    assert lines["code"] == "0 interrupted True", p.stderr
    new, before = lines["image"].split(" before ")
    assert new == r.coefficients.block.hex() != before
    assert "Ctrl-C while the coefficients are being written: the write goes on" in p.stderr
    assert "written and read back" in p.stderr + p.stdout
