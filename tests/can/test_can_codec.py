"""Frame codec against hand-packed frames and published CRC check values; the DBC in cantools."""

import math

import cantools
import numpy as np
import pytest

from can_bridge import crc, mapping
from can_bridge.codec import Codec, EncoderFrames

DBC = mapping.DEFAULT_DBC


def crc8_bitwise(data: bytes, poly: int) -> int:
    """Reference CRC-8, MSB first, init 0xFF, xorout 0xFF (SAE-J1850: 0x1D, AUTOSAR: 0x2F)."""
    reg = 0xFF
    for b in data:
        reg ^= b
        for _ in range(8):
            reg = ((reg << 1) ^ poly) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
    return reg ^ 0xFF


def test_crc_check_values_are_the_published_ones():
    # catalogue check values of CRC-8/SAE-J1850 and CRC-8/AUTOSAR for "123456789"
    assert crc.crc8_sae_j1850(b"123456789") == 0x4B
    assert crc.crc8_autosar(b"123456789") == 0xDF
    assert crc8_bitwise(b"123456789", 0x1D) == 0x4B
    assert crc8_bitwise(b"123456789", 0x2F) == 0xDF
    rng = np.random.default_rng(0)
    for _ in range(50):
        d = bytes(rng.integers(0, 256, rng.integers(1, 12)).tolist())
        assert crc.crc8_sae_j1850(d) == crc8_bitwise(d, 0x1D)
        assert crc.crc8_autosar(d) == crc8_bitwise(d, 0x2F)


def test_table_driven_crc_equals_crccheck():
    from crccheck.crc import Crc8Autosar, Crc8SaeJ1850
    rng = np.random.default_rng(3)
    for _ in range(200):
        d = bytes(rng.integers(0, 256, rng.integers(0, 16)).tolist())
        assert crc.crc8_sae_j1850(d) == Crc8SaeJ1850.calc(d)
        assert crc.crc8_autosar(d) == Crc8Autosar.calc(d)


def test_unknown_algorithm_is_named():
    with pytest.raises(ValueError, match="checksum algorithm.*'crc16'"):
        crc.algorithm("crc16")


def test_dbc_loads_in_cantools_with_cycle_times():
    db = cantools.database.load_file(str(DBC))
    cycles = {m.name: m.cycle_time for m in db.messages}
    assert cycles["WMR_ENC_01"] == cycles["WMR_ENC_23"] == cycles["WMR_STEER"] == 10
    assert cycles["WMR_MOTOR_CMD_01"] == 10 and cycles["WMR_ODOM_POSE"] == 20 and cycles["WMR_STATUS"] == 100
    assert all(m.length == 8 and not m.is_extended_frame for m in db.messages)
    assert db.get_message_by_name("WMR_ENC_01").frame_id == 0x100


def hand_enc_frame(frame_id, counter, ts_raw, t0, t1):
    """wmr.dbc encoder layout packed by hand: Intel bit order, CRC byte 0 over bytes 1..7 + id."""
    word = (counter & 0xF) << 8 | (ts_raw & 0xFFFFF) << 12 | (t0 & 0xFFFF) << 32 | (t1 & 0xFFFF) << 48
    data = bytearray(word.to_bytes(8, "little"))
    data[0] = crc8_bitwise(bytes(data[1:]) + frame_id.to_bytes(2, "little"), 0x1D)
    return bytes(data)


@pytest.mark.parametrize("counter,ts,t0,t1", [(3, 123456, 65535, 2), (15, 0xFFFFF, 0, 40000), (0, 1, 1, 1)])
def test_encoder_frame_equals_hand_packed(counter, ts, t0, t1):
    db = cantools.database.load_file(str(DBC))
    c = Codec(db.get_message_by_name("WMR_ENC_01"))
    data = c.pack({"SensorTime": ts, "Ticks0": t0, "Ticks1": t1}, scaling=False, counter=counter)
    assert data == hand_enc_frame(0x100, counter, ts, t0, t1)
    assert c.check(data) is None
    raw = c.unpack(data)
    assert (raw["Counter"], raw["SensorTime"], raw["Ticks0"], raw["Ticks1"]) == (counter, ts, t0, t1)


def test_first_frame_bytes_spelled_out():
    # counter 3, SensorTime 0x1E240 (1.23456 s), ticks 0xFFFF and 2:
    # byte1 = 0x03 | (0x0 << 4); bytes2-3 = 0x1E24 little-endian; ticks LE.
    data = hand_enc_frame(0x100, 3, 0x1E240, 0xFFFF, 2)
    assert data[1:] == bytes([0x03, 0x24, 0x1E, 0xFF, 0xFF, 0x02, 0x00])


def test_check_rejects_every_single_bit_flip_and_wrong_length():
    db = cantools.database.load_file(str(DBC))
    c = Codec(db.get_message_by_name("WMR_ENC_01"))
    data = c.pack({"SensorTime": 777, "Ticks0": 1234, "Ticks1": 4321}, scaling=False)
    for bit in range(64):
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        assert c.check(bytes(bad)) == "checksum", bit
    assert c.check(data[:7]) == "length"
    # same payload under another id: the id is part of the protected bytes
    other = Codec(db.get_message_by_name("WMR_ENC_23"))
    assert other.check(data) == "checksum"


def test_rolling_counter_wraps_at_its_width():
    db = cantools.database.load_file(str(DBC))
    c = Codec(db.get_message_by_name("WMR_ENC_01"))
    ks = [c.unpack(c.pack({}, scaling=False))["Counter"] for _ in range(35)]
    assert ks == [k % 16 for k in range(35)]


def test_encoder_frames_round_trip_counts_time_and_aux():
    bmap = mapping.from_dict({
        "drive": {"odometry": "AckermannOdometry", "params": dict(d=2.0, l=1.0, r=0.3, cpr=100, bits=16)},
        "wheel": [{"name": "RL", "message": "WMR_ENC_01", "signal": "Ticks0"},
                  {"name": "RR", "message": "WMR_ENC_01", "signal": "Ticks1"}],
        "aux": [{"name": "alpha", "message": "WMR_STEER", "signal": "Alpha"}],
        "message": {"WMR_ENC_01": {"counter": "Counter", "checksum": "CRC", "timestamp": "SensorTime"},
                    "WMR_STEER": {"counter": "Counter", "checksum": "CRC", "timestamp": "SensorTime"}},
    })
    frames = EncoderFrames(bmap).frames([70000, -3], 12.5, {"alpha": -0.25})
    assert [f.arbitration_id for f in frames] == [0x100, 0x104]
    enc = bmap.message("WMR_ENC_01").decode(frames[0].data, scaling=False)
    assert enc["Ticks0"] == 70000 % 65536 and enc["Ticks1"] == 65533
    assert enc["SensorTime"] == 1250000 % (1 << 20)
    steer = bmap.message("WMR_STEER").decode(frames[1].data)
    assert math.isclose(steer["Alpha"], -0.25, abs_tol=5e-5)
    for f in frames:
        assert f.data[0] == crc8_bitwise(bytes(f.data[1:]) + f.arbitration_id.to_bytes(2, "little"), 0x1D)
