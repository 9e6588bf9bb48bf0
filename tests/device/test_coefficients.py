"""Coefficient writes: old block or new, never a mix, under every fault; read back equals the
engine's coeff_hex; non-linear terms refused where the family or firmware lacks them."""

from __future__ import annotations

import pytest

import distoxcal
from distoxcal.device import (
    CoefficientWrite,
    UnsupportedError,
    Version,
    block_to_image,
    decode_image,
    image_to_block,
    neutral_block,
    read_coefficients,
    reset_coefficients,
    write_coefficients,
)
from distoxcal.device.coefficients import CAVWAY_RESET_INFO, cavway_info, is_nonlinear
from distoxcal.device.sim import Faults, SimulatedInstrument
from distoxcal.errors import OptionError

from .conftest import FAMILIES, ONE_SET, OTHER_SET, TWO_SETS, served

INFO = cavway_info(time_s=1_700_000_000, delta_deg=0.3, stddev_deg=0.2, max_error_deg=0.9,
                   dip_deg=-61.5)


def linear(path: object, **kw: object) -> distoxcal.CalibrationResult:
    return distoxcal.calibrate(path, algorithm="linear", groups="four", **kw)  # type: ignore[arg-type]


def blocks(family: str) -> tuple[bytes, bytes, str]:
    """(new block, old block, the engine's coeff_hex of the new one) for a family."""
    if family == "cavway":
        s1, s2 = linear(TWO_SETS, sensor_set=1), linear(TWO_SETS, sensor_set=2)
        b1, b2 = s1.coefficients.block, s2.coefficients.block
        return b1 + b2, b2 + b1, (b1 + b2).hex()
    new, old = linear(ONE_SET), linear(OTHER_SET)
    return new.coefficients.block, old.coefficients.block, new.coefficients.block.hex()


def images(family: str) -> tuple[bytes, bytes]:
    new, old, _ = blocks(family)
    info = INFO if family == "cavway" else None
    return block_to_image(family, new, info), block_to_image(family, old, info)


# Where each fault lands inside the write: the backup read takes 12 replies on the A3 (48
# bytes in 4), 13 on the X310, 1 on the BLE, 3 on the Cavway (three regions).
READS = {"a3": 12, "x310": 13, "ble": 1, "cavway": 3}
DROP = {"a3": 40, "x310": 40, "ble": 200, "cavway": 300}

FAULTS = {
    "none": lambda fam: Faults(),
    "drop": lambda fam: Faults(drop_one_in=DROP[fam], seed=5),
    "garbage": lambda fam: Faults(garbage_every=4, seed=6),
    "twice": lambda fam: Faults(send_twice=True),
    "disconnect": lambda fam: Faults(disconnect_after=READS[fam] + 1),
    "echo": lambda fam: Faults(wrong_echo_on_write=1 if fam == "ble" else 2),
    "silence": lambda fam: Faults(silent_after=READS[fam] + 1, silent_for=0.4),
    # longer than every retry of one request: the write fails, the restore outlasts it
    "long-silence": lambda fam: Faults(silent_after=READS[fam] + 1, silent_for=1.0),
}


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("family", FAMILIES)
def test_old_or_new_never_a_mix(family: str, fault: str) -> None:
    new_image, old_image = images(family)
    new_block, _, _ = blocks(family)
    sim = SimulatedInstrument(family, image=old_image, faults=FAULTS[fault](family))
    with served(sim) as dev:
        r = write_coefficients(dev, new_block, info=INFO if family == "cavway" else None)
    assert isinstance(r, CoefficientWrite)
    assert r.backup == old_image
    assert sim.image == (new_image if r.holds == "new" else old_image)  # never a mix
    assert r.ok == (r.holds == "new")
    if fault == "echo":
        assert r.holds == "old" and r.restored and "echoed" in (r.error or "")
        assert "old block" in r.message
    if fault in ("none", "twice"):
        assert r.holds == "new" and not r.restored and r.error is None


@pytest.mark.parametrize("family", FAMILIES)
def test_written_block_reads_back_as_the_engines(family: str) -> None:
    new_block, _, coeff_hex = blocks(family)
    sim = SimulatedInstrument(family)
    with served(sim) as dev:
        r = write_coefficients(dev, new_block, info=INFO if family == "cavway" else None)
        assert r.holds == "new"
        image = read_coefficients(dev)
    assert image_to_block(family, image).hex() == coeff_hex
    if family == "a3":
        assert len(image) == 48  # the A3 gets the 48 linear bytes only
    sets = decode_image(family, image)
    assert len(sets) == (2 if family == "cavway" else 1)


@pytest.mark.parametrize("family", ["x310", "ble"])
def test_nonlinear_block_where_it_is_taken(family: str) -> None:
    r = distoxcal.calibrate(ONE_SET, algorithm="nonlinear", groups="four")
    assert is_nonlinear(r.coefficients.block)
    sim = SimulatedInstrument(family, firmware=Version(2, 3) if family == "x310" else None)
    with served(sim) as dev:
        w = write_coefficients(dev, r.coefficients.block)
        assert w.holds == "new"
        assert image_to_block(family, read_coefficients(dev)).hex() == r.coefficients.block.hex()


@pytest.mark.parametrize(("family", "firmware"), [("a3", None), ("x310", Version(2, 2)),
                                                  ("cavway", None)])
def test_nonlinear_refused_before_anything_is_sent(family: str, firmware: Version | None) -> None:
    block = distoxcal.calibrate(ONE_SET, algorithm="nonlinear", groups="four").coefficients.block
    if family == "cavway":
        block = block * 2
    sim = SimulatedInstrument(family, firmware=firmware)
    before = sim.image
    with served(sim) as dev, pytest.raises(UnsupportedError, match="non-linear"):
        write_coefficients(dev, block)
    assert sim.writes == 0 and sim.image == before


def test_a_failing_backup_store_writes_nothing() -> None:
    new_block, _, _ = blocks("x310")
    sim = SimulatedInstrument("x310")
    before = sim.image

    def refuse(backup: bytes) -> None:
        raise OSError("disk full")

    with served(sim) as dev, pytest.raises(OSError, match="disk full"):
        write_coefficients(dev, new_block, on_backup=refuse)
    assert sim.writes == 0 and sim.image == before


def test_backup_is_handed_over_before_the_first_write() -> None:
    new_block, old_block, _ = blocks("ble")
    sim = SimulatedInstrument("ble", image=old_block)
    seen: list[tuple[bytes, int]] = []
    with served(sim) as dev:
        write_coefficients(dev, new_block, on_backup=lambda b: seen.append((b, sim.writes)))
    assert seen == [(old_block, 0)]


def test_same_block_is_not_written_again() -> None:
    new_block, _, _ = blocks("x310")
    sim = SimulatedInstrument("x310", image=new_block)
    with served(sim) as dev:
        r = write_coefficients(dev, new_block)
    assert r.holds == "new" and not r.written and sim.writes == 0


@pytest.mark.parametrize("family", FAMILIES)
def test_reset_writes_the_neutral_block(family: str) -> None:
    _, old_image = images(family)
    sim = SimulatedInstrument(family, image=old_image)
    with served(sim) as dev:
        r = reset_coefficients(dev)
    assert r.holds == "new" and r.backup == old_image
    assert image_to_block(family, sim.image) == neutral_block(family)
    if family == "cavway":
        assert sim.image[-16:] == CAVWAY_RESET_INFO
    assert neutral_block("x310")[:8].hex() == "0000004000000000"


def test_cavway_keeps_its_info_unless_given_one() -> None:
    new_block, _, _ = blocks("cavway")
    _, old_image = images("cavway")
    sim = SimulatedInstrument("cavway", image=old_image)
    with served(sim) as dev:
        write_coefficients(dev, new_block)
    assert sim.image[-16:] == INFO


def test_block_length_checked() -> None:
    sim = SimulatedInstrument("x310")
    with served(sim) as dev, pytest.raises(OptionError, match="52 bytes"):
        write_coefficients(dev, b"\x00" * 51)
