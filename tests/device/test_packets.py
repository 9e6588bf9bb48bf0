"""Packets, framing, settings and faults: the byte-level facts of instruments.md."""

from __future__ import annotations

import pytest

from distoxcal.device import Settings, Version
from distoxcal.device.cavway_packet import cavway_ack, decode_cavway, encode_cavway
from distoxcal.device.framing import frame, split_messages, unframe
from distoxcal.device.packets import (
    CalibrationPacket,
    MeasurementPacket,
    MemoryReply,
    VectorPacket,
    ack_byte,
    decode_packet,
    decode_words,
    encode_calibration,
    encode_measurement,
    encode_reply,
    encode_vector,
)
from distoxcal.device.sim import Faults
from distoxcal.device.x310 import status_address
from distoxcal.errors import OptionError


def test_words_decode_as_topodroid_does() -> None:
    # only u > 32768 turns negative: 0x8000 stays +32768 (saturation)
    assert decode_words(bytes.fromhex("0080 0180 ffff ff7f".replace(" ", ""))) == (
        32768, -32767, -1, 32767)


def test_ack_carries_the_sequence_bit() -> None:
    assert ack_byte(0x02) == 0x55 and ack_byte(0x82) == 0xD5 and ack_byte(0xC3) == 0xD5


def test_calibration_packet_round_trip_and_type_mask() -> None:
    p = encode_calibration("G", (100, -200, 32767), seq=0x80, number=9)
    d = decode_packet(p)
    assert isinstance(d, CalibrationPacket)
    assert (d.kind, d.values, d.number) == ("G", (100, -200, 32767), 9)
    # bit 6 set: still a G packet (type = byte0 & 0x3F)
    d2 = decode_packet(bytes([p[0] | 0x40]) + p[1:])
    assert isinstance(d2, CalibrationPacket) and d2.kind == "G"


def test_measurement_vector_and_reply() -> None:
    m = decode_packet(encode_measurement(12.345, 270.0, -45.0, seq=0))
    assert isinstance(m, MeasurementPacket)
    assert m.distance_m == pytest.approx(12.345) and m.azimuth_deg == pytest.approx(270.0)
    assert m.clino_deg == pytest.approx(-45.0)
    v = decode_packet(encode_vector(1000, 2000, -60.0, seq=0x80, backsight=True))
    assert isinstance(v, VectorPacket) and v.backsight
    assert v.dip_deg == pytest.approx(-60.0, abs=0.01)
    r = decode_packet(encode_reply(0x8010, b"\x01\x02\x03\x04"))
    assert r == MemoryReply(0x8010, b"\x01\x02\x03\x04")
    assert decode_packet(b"\x05" + bytes(7)) is None  # unknown type
    assert decode_packet(b"\x02" * 7) is None  # short


def test_long_distance_in_cm_resolution() -> None:
    # DistoX2: raw above 100000 -> (raw - 90000) * 10 mm
    p = bytes([0x41]) + (110000 - 65536).to_bytes(2, "little") + bytes(5)
    m = decode_packet(p)
    assert isinstance(m, MeasurementPacket) and m.distance_m == pytest.approx(200.0)


def test_framing_both_ways() -> None:
    assert frame(b"\x3d\x10\x80\x34") == b"data:\x04\x3d\x10\x80\x34\r\n"
    buf = bytearray(b"\xff\x00" + frame(b"\x31") + b"data:\x05\x01\x02")
    assert unframe(buf) == [b"\x31"]
    buf += b"\x03\x04\x05\r\n"
    assert unframe(buf) == [b"\x01\x02\x03\x04\x05"]
    with pytest.raises(ValueError):
        frame(b"")


def test_split_notifications() -> None:
    g = encode_calibration("G", (1, 2, 3), seq=0)
    m = encode_calibration("M", (4, 5, 6), seq=0)
    note = b"\x02" + g + m
    reply = b"\x3d\x10\x80\x04abcd"
    assert split_messages(note + reply, {2: 17}) == [note, reply]
    assert split_messages(note[:-1], {2: 17}) is None  # a lost byte
    assert split_messages(b"\x99" + note, {2: 17}) is None  # noise in front


def test_cavway_packet() -> None:
    raw1, raw2 = (1, -2, 3, -4, 5, -6), (7, 8, 9, 10, 11, 32768)
    p = encode_cavway(raw1, raw2, seq=0x80, time=1234)
    d = decode_cavway(p)
    assert d is not None and d.raw1 == raw1 and d.raw2 == raw2 and d.time == 1234
    assert cavway_ack(d.flags) == 0xD5
    assert decode_cavway(p[:-1]) is None


def test_x310_status_address_by_firmware() -> None:
    assert [status_address(Version(2, m)) for m in range(8)] == [
        0xC006, 0xC006, 0xC006, 0xC034, 0xC044, 0xC044, 0xC044, 0xC044]


def test_settings_validated_up_front() -> None:
    assert Settings().trigger == 0x38 and Settings().silent_on == 0x33  # documented defaults
    assert Settings().cavway_mode == "toggle"
    for bad in ({"trigger": 0x37}, {"cavway_mode": "guess"}, {"retries": 0}, {"gap": -1},
                {"read_timeout": float("nan")}, {"silent_on": 0x31}):
        with pytest.raises(OptionError):
            Settings(**bad)  # type: ignore[arg-type]


def test_faults_parse() -> None:
    f = Faults.parse("drop=50,garbage=7,twice,disconnect=20,echo=3,silent=10:2.5,seed=4")
    assert (f.drop_one_in, f.garbage_every, f.send_twice, f.disconnect_after,
            f.wrong_echo_on_write, f.silent_after, f.silent_for, f.seed) == (
        50, 7, True, 20, 3, 10, 2.5, 4)
    assert not Faults().any and f.any
    for bad in ("drop=1", "bogus", "echo=x", "silent=0"):
        with pytest.raises(OptionError):
            Faults.parse(bad)
