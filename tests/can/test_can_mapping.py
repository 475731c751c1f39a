"""A third-party DBC plus a mapping file drives the estimator; mapping errors name the entry."""

import math

import can
import cantools
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import OdometryBridge
from wmr_fmu.models.odometry import AckermannOdometry

from test_can_codec import crc8_bitwise

CAR = mapping.MAPS / "example_car.toml"
RATIO = 15.5


def car_frames(n, T=0.02):
    """The car's ESC/SAS frames built with cantools and a hand CRC-8/AUTOSAR (not can_bridge)."""
    db = cantools.database.load_file(str(mapping.MAPS / "example_car.dbc"))
    esc, sas = db.get_message_by_name("ESC_WHEEL_PULSE"), db.get_message_by_name("SAS_STEERING")
    k = np.arange(n)
    rl = np.cumsum(9 + (k % 5))            # pulses; 8-bit counters wrap every ~23 frames
    rr = np.cumsum(10 + (k % 3))
    wheel_deg = 12.0 * np.sin(0.05 * k)    # steering-wheel angle [deg], 0.1 deg resolution
    frames = []
    for i in range(n):
        frames.append(can.Message(arbitration_id=sas.frame_id, is_extended_id=False, timestamp=i * T,
                                  data=sas.encode({"SAS_Angle": round(wheel_deg[i], 1), "SAS_Speed": 0,
                                                   "SAS_MsgCount": i % 16})))
        d = bytearray(esc.encode({"WHL_PUL_FL": 0, "WHL_PUL_FR": 0, "WHL_PUL_RL": int(rl[i]) % 256,
                                  "WHL_PUL_RR": int(rr[i]) % 256, "WHL_PUL_ALIVE": i % 16,
                                  "WHL_PUL_CHKSUM": 0}))
        d[5] = crc8_bitwise(bytes(d[:5]), 0x2F)
        frames.append(can.Message(arbitration_id=esc.frame_id, is_extended_id=False, data=bytes(d),
                                  timestamp=i * T + 0.001))
    alpha = np.round(wheel_deg, 1) * math.pi / 180 / RATIO
    return frames, np.stack([rl, rr], -1), alpha


def test_third_party_dbc_with_mapping_drives_ackermann_odometry():
    bm = mapping.load(CAR)
    frames, counts, alpha = car_frames(400)
    b = OdometryBridge(bm)
    for f in frames:
        b.on_message_received(f)
    ref = AckermannOdometry(d=2.7, l=1.6, r=0.32, cpr=48, bits=8)
    for i in range(len(counts)):
        ref.update(counts[i] % 256, alpha=alpha[i])
    assert counts[-1, 0] > 10 * 256  # the car's counters wrapped many times
    np.testing.assert_allclose(b.pose, ref.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.distance, 0.32 * 2 * math.pi * (counts[-1] - counts[0]) / 48, rtol=1e-14)
    c = b.counters
    assert c.accepted == 800 and c.bad_checksum == 0 and c.counter_gap == 0 and c.updates == 400


def test_third_party_checksum_and_alive_counter_are_enforced():
    bm = mapping.load(CAR)
    frames, counts, alpha = car_frames(60)
    bad = frames[21]  # an ESC frame
    frames[21] = can.Message(arbitration_id=bad.arbitration_id, is_extended_id=False, timestamp=bad.timestamp,
                             data=bytes([bad.data[0] ^ 0x10]) + bytes(bad.data[1:]))
    frames.insert(40, frames[39])  # repeated ESC frame: same alive counter
    b = OdometryBridge(bm)
    for f in frames:
        b.on_message_received(f)
    assert (b.counters.bad_checksum, b.counters.duplicate) == (1, 1)
    np.testing.assert_allclose(b.distance, 0.32 * 2 * math.pi * (counts[-1] - counts[0]) / 48, rtol=1e-14)


def raw_car(**over):
    raw = {
        "dbc": str(mapping.MAPS / "example_car.dbc"),
        "drive": {"odometry": "AckermannOdometry", "params": dict(d=2.7, l=1.6, r=0.32, cpr=48, bits=8)},
        "wheel": [{"name": "RL", "message": "ESC_WHEEL_PULSE", "signal": "WHL_PUL_RL"},
                  {"name": "RR", "message": "ESC_WHEEL_PULSE", "signal": "WHL_PUL_RR"}],
        "aux": [{"name": "alpha", "message": "SAS_STEERING", "signal": "SAS_Angle", "scale": 0.001}],
    }
    raw.update(over)
    return raw


@pytest.mark.parametrize("over,match", [
    (dict(wheel=[{"name": "RL", "message": "ESC_WHEEL_PULSE", "signal": "WHL_PUL_XX"}]),
     r"'RL': message 'ESC_WHEEL_PULSE' has no signal 'WHL_PUL_XX'"),
    (dict(wheel=[{"name": "RL", "message": "NOPE", "signal": "A"}]), r"message 'NOPE' is not in example_car.dbc"),
    (dict(drive={"odometry": "AckermannOdometry", "params": dict(d=2.7, l=1.6, r=0.32, cpr=48, bits=12)}),
     r"bits = 12 exceeds the 8-bit signal ESC_WHEEL_PULSE.WHL_PUL_RL"),
    (dict(message={"ESC_WHEEL_PULSE": {"checksum": "WHL_PUL_ALIVE"}}), r"checksum 'WHL_PUL_ALIVE' \(4 bits at start bit 32, little_endian\) must be one or two whole bytes"),
    (dict(message={"ESC_WHEEL_PULSE": {"checksum": "WHL_PUL_CHKSUM", "checksum_algorithm": "xor"}}),
     r"checksum algorithm must be one of .*'xor'"),
    (dict(message={"ESC_WHEEL_PULSE": {"timeout": -1}}), r"timeout must be > 0 s, got -1"),
    (dict(dbc="missing.dbc"), r"dbc file .*missing.dbc does not exist"),
])
def test_bad_mapping_names_the_entry(over, match):
    with pytest.raises(ValueError, match=match):
        mapping.from_dict(raw_car(**over))


def test_wheels_over_two_untimed_messages_are_refused():
    raw = raw_car(wheel=[{"name": "RL", "message": "ESC_WHEEL_PULSE", "signal": "WHL_PUL_RL"},
                         {"name": "RR", "message": "SAS_STEERING", "signal": "SAS_Speed"}])
    with pytest.raises(ValueError, match="need a timestamp signal"):
        mapping.from_dict(raw)


def test_mapping_that_does_not_fit_the_estimator_is_refused():
    bm = mapping.from_dict(raw_car(aux=[]))
    with pytest.raises(ValueError, match=r"AckermannOdometry takes counts \[count_RL, count_RR\] and aux \(alpha\)"):
        OdometryBridge(bm)


def test_mapping_file_errors_name_the_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("dbc = [")
    with pytest.raises(ValueError, match=f"mapping file {p} is not valid TOML"):
        mapping.load(p)
    with pytest.raises(ValueError, match="does not exist"):
        mapping.load(tmp_path / "nope.toml")


def test_wheel_speed_signals_are_integrated_into_counts():
    bm = mapping.load(mapping.MAPS / "example_car_speeds.toml")
    db = bm.db
    spd, sas = db.get_message_by_name("ESC_WHEEL_SPEED"), db.get_message_by_name("SAS_STEERING")
    T, n = 0.02, 250
    v_RL, v_RR, wheel_deg = 36.0, 36.5, 30.0  # km/h (multiples of 0.03125), deg
    b = OdometryBridge(bm)
    for i in range(n):
        b.on_message_received(can.Message(arbitration_id=sas.frame_id, is_extended_id=False, timestamp=i * T,
                                          data=sas.encode({"SAS_Angle": wheel_deg, "SAS_Speed": 0,
                                                           "SAS_MsgCount": i % 16})))
        b.on_message_received(can.Message(
            arbitration_id=spd.frame_id, is_extended_id=False, timestamp=i * T + 0.001,
            data=spd.encode({"WHL_SPD_FL": 0, "WHL_SPD_FR": 0, "WHL_SPD_RL": v_RL, "WHL_SPD_RR": v_RR,
                             "WHL_SPD_ALIVE_LO": 0, "WHL_SPD_ALIVE_HI": 0})))
    t = (n - 1) * T
    travel = np.array([v_RL, v_RR]) / 3.6 * t  # m, constant speeds
    one = 2 * math.pi * 0.32 / 65536  # one virtual count of wheel travel
    np.testing.assert_allclose(b.distance, travel, rtol=0, atol=one)
    # constant speeds and steering: AckermannOdometry fed with the closed-form angles' counts
    ref = AckermannOdometry(d=2.7, l=1.6, r=0.32, cpr=65536, bits=32)
    alpha = wheel_deg * math.pi / 180 / RATIO
    for i in range(n):
        ang = np.array([v_RL, v_RR]) / 3.6 / 0.32 * i * T
        ref.update(np.floor(ang * 65536 / (2 * math.pi)).astype(np.int64), alpha=alpha)
    np.testing.assert_allclose(b.pose, ref.pose, rtol=0, atol=5 * one)
    assert abs(b.pose[2]) > 0.3  # it turned


def test_speed_kind_is_checked():
    raw = raw_car(wheel=[{"name": "RL", "message": "ESC_WHEEL_PULSE", "signal": "WHL_PUL_RL", "kind": "rpm"}])
    with pytest.raises(ValueError, match="kind must be 'ticks' or 'speed', got 'rpm'"):
        mapping.from_dict(raw)
