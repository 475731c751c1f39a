"""Fault injection on a python-can virtual bus.

A simulated differential drive produces wheel angles; the encoder model of
docs/models.md §11 (count = floor(cpr·θ/2π), 16-bit wrap) gives the counts that
travel in WMR_ENC_01 frames. The faulty stream drops 10 % of the frames and
adds duplicates, swapped pairs, corrupted checksums, short frames, unknown ids
and error frames. References, computed without CAN:

- distance: r·2π·(n_final − n_first)/cpr from the simulation's unwrapped counts;
- pose: DiffDriveOdometry fed directly with the counts of the samples that
  survive (the stream with the faulty frames simply missing);
- constant curvature: the fault-free pose (exact integration does not depend
  on the step there).
"""

import math
import time
import uuid

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import CAN_ERR_BUSOFF, OdometryBridge
from can_bridge.codec import EncoderFrames
from wmr_fmu.models.odometry import DiffDriveOdometry

R, L, CPR, BITS, T = 0.05, 0.3, 4096, 16, 0.01


def bmap():
    return mapping.load(mapping.builtin("diffdrive"))


def wheel_counts(n, constant=False):
    """Unwrapped encoder counts (n, 2) of the left/right wheel, sample k at t = k·T."""
    t = np.arange(n) * T
    if constant:  # integer counts per sample: every step has the same curvature
        return np.stack([73 * np.arange(n), 118 * np.arange(n)], -1) + 60000
    theta_L = 9.0 * t + 2.0 * np.sin(1.3 * t)
    theta_R = 12.0 * t - 1.5 * np.sin(0.7 * t) + 0.5 * t * t
    return np.floor(CPR * np.stack([theta_L, theta_R], -1) / (2 * np.pi)).astype(np.int64) + 65000


def plan_faults(n, rng):
    """Per frame index: '', 'drop' (exactly 10 %), 'dup', 'swap' (with the next), 'crc', 'short'.

    The first two and last three frames stay clean.
    """
    plan = [""] * n
    for k in rng.choice(np.arange(2, n - 3), size=n // 10, replace=False):
        plan[k] = "drop"
    k = 2
    while k < n - 3:
        u = rng.random()
        if plan[k]:
            pass
        elif u < 0.05:
            plan[k] = "dup"
        elif u < 0.10 and not plan[k + 1]:
            plan[k] = "swap"
            k += 1  # the partner stays clean
        elif u < 0.13:
            plan[k] = "crc"
        elif u < 0.15:
            plan[k] = "short"
        k += 1
    return plan


def faulty_stream(frames, plan, rng):
    """The frames as the bus delivers them, plus which clean indices never count."""
    out, missing = [], set()
    k = 0
    while k < len(frames):
        f, p = frames[k], plan[k]
        if rng.random() < 0.03:
            out.append(can.Message(arbitration_id=0x555, data=b"\x01\x02", is_extended_id=False))
        if rng.random() < 0.02:
            out.append(can.Message(arbitration_id=0x00000004, is_error_frame=True, data=bytes(8)))
        if p == "drop":
            missing.add(k)
        elif p == "dup":
            out += [f, copy(f)]
        elif p == "swap":
            out += [frames[k + 1], f]  # f arrives after a newer frame: late
            missing.add(k)
            k += 1
        elif p == "crc":
            bad = bytearray(f.data)
            bad[4 + int(rng.integers(0, 4))] ^= 1 << int(rng.integers(0, 8))
            out.append(can.Message(arbitration_id=f.arbitration_id, data=bytes(bad), is_extended_id=False))
            missing.add(k)
        elif p == "short":
            out.append(can.Message(arbitration_id=f.arbitration_id, data=bytes(f.data[:6]), is_extended_id=False))
            missing.add(k)
        else:
            out.append(f)
        k += 1
    return out, missing


def copy(f):
    return can.Message(arbitration_id=f.arbitration_id, data=bytes(f.data), is_extended_id=f.is_extended_id)


def over_virtual_bus(bm, frames, **kw):
    """Send frames on a fresh virtual channel; the bridge listens through a can.Notifier."""
    ch = f"faults-{uuid.uuid4().hex}"
    rx = can.Bus(interface="virtual", channel=ch)
    tx = can.Bus(interface="virtual", channel=ch)
    bridge = OdometryBridge(bm, **kw)
    notifier = can.Notifier(rx, [bridge], timeout=0.05)
    try:
        for f in frames:
            tx.send(f)
        end = time.monotonic() + 30
        while bridge.counters.frames_rx < len(frames) and time.monotonic() < end:
            time.sleep(0.005)
    finally:
        notifier.stop()
        tx.shutdown()
        rx.shutdown()
    assert bridge.counters.frames_rx == len(frames)
    return bridge


def direct(counts, keep):
    est = DiffDriveOdometry(R, L, CPR, BITS)
    prev = None
    for k in keep:
        est.update(counts[k] % (1 << BITS), dt=None if prev is None else (k - prev) * T)
        prev = k
    return est


@pytest.mark.parametrize("seed", [1, 2])
def test_faults_lose_no_distance_and_equal_the_stream_without_them(seed):
    rng = np.random.default_rng(seed)
    n = 1200
    counts = wheel_counts(n)
    assert counts[-1, 1] - counts[0, 1] > 2 * (1 << BITS)  # the 16-bit counters wrap (twice)
    bm = bmap()
    enc = EncoderFrames(bm)
    frames = [enc.frames(counts[k], k * T)[0] for k in range(n)]
    plan = plan_faults(n, rng)
    stream, missing = faulty_stream(frames, plan, rng)

    bridge = over_virtual_bus(bm, stream)
    clean = over_virtual_bus(bm, frames)
    keep = [k for k in range(n) if k not in missing]
    ref = direct(counts, keep)
    ref_all = direct(counts, range(n))

    # no distance is lost: exactly the fault-free run's, and the hand value
    np.testing.assert_array_equal(bridge.distance, clean.distance)
    np.testing.assert_array_equal(bridge.distance, ref_all.distance)
    hand = R * 2 * math.pi * (counts[-1] - counts[0]) / CPR
    np.testing.assert_allclose(bridge.distance, hand, rtol=1e-15)
    # duplicates, late and corrupted frames: the pose of the stream without them
    np.testing.assert_allclose(bridge.pose, ref.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bridge.estimator.P, ref.P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(clean.pose, ref_all.pose, rtol=0, atol=1e-12)
    assert np.linalg.norm(bridge.pose[:2] - clean.pose[:2]) > 1e-9  # the faults did matter here

    c = bridge.counters
    count = {p: plan.count(p) for p in ("drop", "dup", "swap", "crc", "short")}
    assert count["drop"] == n // 10 and min(count.values()) > 0
    assert c.duplicate == count["dup"]
    assert c.late == count["swap"]
    assert c.bad_checksum == count["crc"]
    assert c.bad_length == count["short"]
    assert c.unknown_id == sum(1 for f in stream if f.arbitration_id == 0x555 and not f.is_error_frame)
    assert c.error_frames == sum(1 for f in stream if f.is_error_frame) > 0
    assert c.accepted == c.samples == c.updates == len(keep)
    assert c.counter_gap == len(missing)  # never 16 in a row here, so the 4-bit counter sees each
    assert c.incomplete == 0 and c.bus_off == 0


def test_constant_curvature_pose_equals_fault_free_pose():
    rng = np.random.default_rng(7)
    n = 900
    counts = wheel_counts(n, constant=True)
    bm = bmap()
    enc = EncoderFrames(bm)
    frames = [enc.frames(counts[k], k * T)[0] for k in range(n)]
    plan = plan_faults(n, rng)
    stream, missing = faulty_stream(frames, plan, rng)
    bridge = over_virtual_bus(bm, stream)
    ref_all = direct(counts, range(n))
    assert len(missing) > 0.15 * n
    np.testing.assert_allclose(bridge.pose, ref_all.pose, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(bridge.distance, ref_all.distance)
    # and the closed-form arc: R_c = (L/2)(s_R + s_L)/(s_R - s_L), heading = (s_R - s_L)/L
    s = R * 2 * math.pi * (counts[-1] - counts[0]) / CPR
    phi = (s[1] - s[0]) / L
    Rc = L / 2 * (s[1] + s[0]) / (s[1] - s[0])
    np.testing.assert_allclose(bridge.pose, [Rc * math.sin(phi), Rc * (1 - math.cos(phi)), phi], atol=1e-9)


def test_counter_wrap_sixteen_frames_lost_is_not_a_duplicate():
    bm = bmap()
    enc = EncoderFrames(bm)
    counts = wheel_counts(40)
    frames = [enc.frames(counts[k], k * T)[0] for k in range(40)]
    stream = frames[:5] + frames[21:]  # 16 lost: the 4-bit counter comes back to the same value
    b = OdometryBridge(bm)
    for f in stream:
        b.on_message_received(f)
    assert b.counters.duplicate == 0 and b.counters.accepted == len(stream)
    np.testing.assert_array_equal(b.distance, direct(counts, range(40)).distance)


def test_sensor_time_unwraps_past_its_20_bit_range():
    bm = bmap()
    enc = EncoderFrames(bm)
    n = 1500  # 15 s of samples; SensorTime wraps every 10.48576 s
    counts = wheel_counts(n, constant=True)
    b = OdometryBridge(bm, keep_poses=True)
    for k in range(n):
        b.on_message_received(enc.frames(counts[k], k * T)[0])
    times = np.array([p[0] for p in b.poses])
    np.testing.assert_allclose(times, np.arange(n) * T, atol=1e-9)
    assert b.counters.late == 0


def test_stale_wheel_is_flagged_after_three_cycle_times():
    bm = bmap()
    enc = EncoderFrames(bm)
    b = OdometryBridge(bm)
    for k in range(5):
        b.on_message_received(enc.frames([k, k], k * T, timestamp=100.0 + k * T)[0])
    last = 100.0 + 4 * T
    assert b.check_stale(last + 0.029) == []
    assert b.stale_wheels(last + 0.031) == ["L", "R"]
    assert b.check_stale(last + 0.5) == ["WMR_ENC_01"]
    assert b.counters.stale == 1  # one transition, however often it is asked
    b.on_message_received(enc.frames([9, 9], 9 * T, timestamp=last + 0.6)[0])
    assert b.check_stale(last + 0.61) == []


def test_bus_off_error_frame_is_counted_apart():
    b = OdometryBridge(bmap())
    b.on_message_received(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, data=bytes(8)))
    b.on_message_received(can.Message(arbitration_id=0x4, is_error_frame=True, data=bytes(8)))
    assert (b.counters.error_frames, b.counters.bus_off) == (2, 1)


def test_four_wheel_frames_are_grouped_by_sensor_time():
    bm = mapping.from_dict({
        "drive": {"odometry": "MecanumOdometry", "params": dict(r=0.05, l_x=0.2, l_y=0.15, cpr=1024, bits=16)},
        "wheel": [{"name": n, "message": m, "signal": s} for n, m, s in [
            ("FL", "WMR_ENC_01", "Ticks0"), ("FR", "WMR_ENC_01", "Ticks1"),
            ("RL", "WMR_ENC_23", "Ticks2"), ("RR", "WMR_ENC_23", "Ticks3")]],
        "message": {m: {"counter": "Counter", "checksum": "CRC", "timestamp": "SensorTime"}
                    for m in ("WMR_ENC_01", "WMR_ENC_23")},
    })
    from wmr_fmu.models.odometry import MecanumOdometry
    n = 300
    k = np.arange(n)[:, None]
    counts = np.concatenate([30 * k - 5 * k, 30 * k + 5 * k, 30 * k + 5 * k, 30 * k - 5 * k], 1) + (k % 7)
    enc = EncoderFrames(bm)
    frames = [enc.frames(counts[i], i * T) for i in range(n)]
    stream, lost = [], set()
    for i, (a, b_) in enumerate(frames):
        if i % 10 == 3:
            stream.append(b_)  # ENC_01 of this time lost: the sample cannot complete
            lost.add(i)
        elif i % 10 == 6:
            stream += [b_, a]  # other order within one sensor time: still one sample
        else:
            stream += [a, b_]
    b = OdometryBridge(bm)
    for f in stream:
        b.on_message_received(f)
    ref = MecanumOdometry(0.05, 0.2, 0.15, 1024, 16)
    for i in range(n):
        if i not in lost:
            ref.update(counts[i])
    np.testing.assert_allclose(b.pose, ref.pose, atol=1e-12)
    np.testing.assert_array_equal(b.distance, ref.distance)
    assert b.counters.incomplete == len(lost) and b.counters.samples == n - len(lost)
