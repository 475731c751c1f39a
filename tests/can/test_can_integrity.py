"""Integrity of the bridge under seeded fault injection: no frame, outage or log defect may
silently corrupt the odometry.

The reference for every droppable fault is the clean run of the same stream (and the
hand distance r·2π·Δn/cpr of the unwrapped counts); for outages the reference is the
counter-range limit |ω|max·gap·cpr/2π < 2^15 of the mapping (max_wheel_speed = 40 rad/s:
1.257 s), computed here by hand, not by the bridge.
"""

import csv
import json
import math

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import CAN_ERR_BUSOFF, OdometryBridge
from can_bridge.codec import Codec, EncoderFrames
from can_bridge.replay import replay
from wmr_fmu.apps import canbridge as cli
from wmr_fmu.models.odometry import DiffDriveOdometry

R, L, CPR, BITS, T = 0.05, 0.3, 4096, 16, 0.01
W_MAX = 40.0                                   # [rad/s] max_wheel_speed of maps/diffdrive.toml
LIMIT = (1 << (BITS - 1)) / (W_MAX * CPR / (2 * math.pi))  # [s] longest gap the counters can span
CLOCK = (1 << 20) * 1e-5                       # [s] SensorTime wraps


def bmap():
    return mapping.load(mapping.builtin("diffdrive"))


def counts_at(t, w=(9.0, 12.0)):
    """Unwrapped counts (n, 2) of wheels turning at w [rad/s] plus a slow wobble, at times t [s]."""
    t = np.asarray(t, dtype=float)
    theta = np.stack([w[0] * t + 0.8 * np.sin(1.3 * t), w[1] * t - 0.6 * np.sin(0.7 * t)], -1)
    return np.floor(CPR * theta / (2 * np.pi)).astype(np.int64) + 65000


class Stream:
    """Encoder frames of one robot, sample k at sensor time and reception time t0 + k·T."""

    def __init__(self, n, w=(9.0, 12.0), t0=100.0):
        self.bm = bmap()
        self.enc = EncoderFrames(self.bm)
        self.t = t0 + np.arange(n) * T
        self.counts = counts_at(self.t - t0, w)

    def frame(self, k, sensor_offset=0.0):
        return self.enc.frames(self.counts[k], self.t[k] + sensor_offset, timestamp=float(self.t[k]))[0]

    def frames(self, ks=None, offsets=None):
        ks = range(len(self.t)) if ks is None else ks
        return [self.frame(k, 0.0 if offsets is None else offsets[k]) for k in ks]


def run(frames, bm=None, **kw):
    b = OdometryBridge(bm or bmap(), **kw)
    for f in frames:
        b.on_message_received(f)
    b.stop()
    return b


def hand_distance(counts):
    return R * 2 * math.pi * (counts[-1] - counts[0]) / CPR


def forged(bm, rng, t_sensor, rx):
    """A CRC-valid frame (as 1 in 256 random payloads are) with random ticks and counter."""
    codec = Codec(bm.message("WMR_ENC_01"), bm.protection["WMR_ENC_01"])
    raw = {"Ticks0": int(rng.integers(0, 1 << 16)), "Ticks1": int(rng.integers(0, 1 << 16)),
           "SensorTime": int(round(t_sensor / 1e-5)) % (1 << 20)}
    return can.Message(arbitration_id=0x100, is_extended_id=False, timestamp=rx,
                       data=codec.pack(raw, scaling=False, counter=int(rng.integers(0, 16))))


# ---------------------------------------------------------------------------- forged frames
@pytest.mark.parametrize("seed", [3, 4, 5])
def test_forged_crc_valid_frames_cost_at_most_their_own_sample(seed):
    rng = np.random.default_rng(seed)
    s = Stream(3000)
    clean = run(s.frames())
    bm = bmap()
    out, where = [], set()
    for k in range(3000):
        out.append(s.frame(k))
        if 10 < k < 2990 and rng.random() < 0.07:  # ~200 forged frames, sensor time -5..+5 s off
            off = rng.uniform(-5, 5) if rng.random() < 0.8 else rng.uniform(0, 10 * T)
            out.append(forged(bm, rng, s.t[k] + off, float(s.t[k]) + 0.0001))
            where.add(k)
    b = run(out, keep_poses=True)
    clean = run(s.frames(), keep_poses=True)
    n_forged = len(where)
    assert n_forged > 150
    # the distance is the clean run's to 1e-9 m (exactly, here) and the hand value
    np.testing.assert_allclose(b.distance, clean.distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.distance, hand_distance(s.counts), rtol=1e-14)
    c = b.counters
    # random ticks never pass the speed bound: every forged frame is rejected, every valid one used
    assert c.implausible + c.late == n_forged and c.accepted == 3000 and c.duplicate == 0
    assert used_samples(b, clean) == 3000
    assert not b.distance_uncertain and c.wrap_ambiguous == 0
    np.testing.assert_array_equal(b.pose, clean.pose)


def used_samples(b, clean):
    """How many of the clean run's sample times [s] are among ``b``'s (0.5 ms)."""
    bt = np.array([p[0] for p in b.poses])
    return sum(bool(np.min(np.abs(bt - p[0])) < 5e-4) for p in clean.poses)


def test_forged_frame_seconds_ahead_rejects_nothing_valid():
    """Issue 13.1: a CRC-valid frame 3 s ahead with garbage ticks used to make 300 frames late."""
    rng = np.random.default_rng(11)
    s = Stream(1500, w=(35.0, 38.0))
    out = s.frames()
    out.insert(401, forged(s.bm, rng, s.t[400] + 3.0, float(s.t[400]) + 1e-4))
    b, clean = run(out), run(s.frames())
    c = b.counters
    assert (c.implausible, c.late, c.accepted, c.clock_resync) == (1, 0, 1500, 0)
    np.testing.assert_array_equal(b.distance, clean.distance)
    np.testing.assert_allclose(b.pose, clean.pose, rtol=0, atol=1e-12)


@pytest.mark.parametrize("ahead", [2, 3, 4, 5, 9])
def test_forged_frame_just_ahead_is_undone_by_the_valid_frames(ahead):
    """The worst forgery: a few cycles ahead, ticks within the speed bound. It is applied; the
    valid frames after it are late, fit between the two frames before, and undo it: every valid
    frame is used, the time line stays the sensor's, the pose moves by at most the forged sample."""
    s = Stream(600)
    k0 = 300
    f = EncoderFrames(s.bm).frames(s.counts[k0] + 300, s.t[k0] + ahead * T, timestamp=float(s.t[k0]) + 1e-4)[0]
    out = s.frames()
    out.insert(k0 + 1, f)
    b, clean = run(out, keep_poses=True), run(s.frames(), keep_poses=True)
    c = b.counters
    assert (c.accepted, c.clock_resync, c.late, c.implausible) == (601, 1, 0, 0)
    assert used_samples(b, clean) == 600
    np.testing.assert_array_equal(b.distance, clean.distance)
    travel = R * 2 * math.pi * 300 / CPR  # [m] the forged sample's wheel travel (both wheels)
    d = np.hypot(*(b.pose[:2] - clean.pose[:2]))
    assert d <= 0.01 * travel  # forward and back on the same arc: second order
    assert abs(b.pose[2] - clean.pose[2]) < 1e-12
    assert not b.distance_uncertain


# ---------------------------------------------------------------------------- outages
@pytest.mark.parametrize("w", [5.0, 10.0, 20.0, 38.0])  # + 1 rad/s wobble: below W_MAX
@pytest.mark.parametrize("gap", [0.5, 1.0, 2.0, 5.0, 10.5, 20.0])
def test_outage_is_folded_only_when_the_counters_can_span_it(w, gap):
    n0, m = 300, int(round(gap / T))
    s = Stream(n0 + m + 300, w=(w, w))
    ks = [k for k in range(len(s.t)) if not n0 <= k < n0 + m]
    b = run(s.frames(ks))
    ref = DiffDriveOdometry(R, L, CPR, BITS)
    for k in ks:
        ref.update(s.counts[k] % (1 << BITS))
    c = b.counters
    assert c.accepted == len(ks)  # no frame after the outage is lost
    assert c.counter_gap == m      # from the sensor time: not mod 16
    true_ticks = np.abs(s.counts[n0 + m] - s.counts[n0 - 1]).max()
    flagged = gap + T > LIMIT  # by hand: the bound at max_wheel_speed, not the true speed
    assert b.distance_uncertain == flagged and (c.wrap_ambiguous >= 1) == flagged
    if true_ticks < 1 << 15:
        np.testing.assert_allclose(b.distance, hand_distance(s.counts), rtol=0, atol=1e-9)
    else:  # a wrap was lost: the distance is off by whole counter ranges, and flagged
        assert flagged
        lost = R * 2 * math.pi * (1 << 16) / CPR
        err = np.abs(b.distance - hand_distance(s.counts))
        assert np.all(np.abs(err / lost - np.round(err / lost)) < 1e-9) and err.max() > 1
    if flagged:  # the pose output says so: P inflated by a counter range of wheel travel
        assert np.trace(b.estimator.P) > np.trace(ref.P) + (R * 2 * math.pi * (1 << 16) / CPR) ** 2 * 0.1
    else:
        np.testing.assert_allclose(b.estimator.P, ref.P, rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------- clock jumps
@pytest.mark.parametrize("jump", [6.0, -3.0, 0.5, -0.2])
def test_sensor_clock_jump_resyncs_and_loses_no_frame(jump):
    s = Stream(1500)
    k0 = 700
    offsets = [0.0 if k < k0 else jump for k in range(1500)]
    b = run(s.frames(offsets=offsets), keep_poses=True)
    clean = run(s.frames())
    c = b.counters
    assert c.clock_resync == 1 and c.accepted == 1500 and c.late == 0 and c.implausible == 0
    np.testing.assert_allclose(b.distance, clean.distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.pose, clean.pose, rtol=0, atol=1e-9)
    assert not b.distance_uncertain
    t = np.array([p[0] for p in b.poses])
    assert np.all(np.diff(t) > 0)  # the time line goes on


# ---------------------------------------------------------------------------- stuck counters
def test_stuck_rolling_counter_is_not_a_gap():
    s = Stream(200)
    out = []
    for k in range(200):
        f = s.frame(k)
        if 50 <= k < 70:  # the counter stays at frame 50's value for 20 frames
            d = bytearray(f.data)
            d[1] = (d[1] & 0xF0) | (50 % 16)
            codec = Codec(s.bm.message("WMR_ENC_01"), s.bm.protection["WMR_ENC_01"])
            d[0] = codec.checksum(bytes(d))
            f = can.Message(arbitration_id=f.arbitration_id, is_extended_id=False, data=bytes(d),
                            timestamp=f.timestamp)
        out.append(f)
    b = run(out)
    c = b.counters
    assert (c.counter_gap, c.counter_stuck, c.accepted, c.duplicate) == (0, 19, 200, 0)
    np.testing.assert_array_equal(b.distance, run(s.frames()).distance)


# ---------------------------------------------------------------------------- bus-off bursts
def test_bus_off_bursts_are_counted_and_cost_nothing():
    s = Stream(1000)
    out = []
    for k, f in enumerate(s.frames()):
        out.append(f)
        if k % 20 == 0:
            out += [can.Message(arbitration_id=CAN_ERR_BUSOFF | 0x4, is_error_frame=True, data=bytes(8),
                                timestamp=f.timestamp) for _ in range(3)]
    b, clean = run(out), run(s.frames())
    assert (b.counters.bus_off, b.counters.error_frames, b.counters.accepted) == (150, 150, 1000)
    np.testing.assert_array_equal(b.distance, clean.distance)
    np.testing.assert_array_equal(b.pose, clean.pose)


# ---------------------------------------------------------------------------- stale
def test_replay_counts_stale_after_three_cycles(tmp_path):
    s = Stream(300)
    ks = [k for k in range(300) if not 100 <= k < 104 and not 200 <= k < 202]  # 50 ms and 30 ms gaps
    log = tmp_path / "s.log"
    with can.Logger(str(log)) as w:
        for f in s.frames(ks):
            w.on_message_received(f)
    b = replay(log, bmap())
    assert b.counters.stale == 1  # 50 ms > 3 cycles; 30 ms is not more than 3 cycles


# ---------------------------------------------------------------------------- damaged logs
def write(path, frames):
    with can.Logger(str(path)) as w:
        for f in frames:
            f.channel = 0
            w.on_message_received(f)


@pytest.mark.parametrize("suffix", [".log", ".asc", ".csv", ".trc"])
def test_bad_lines_of_a_text_log_are_skipped_and_counted(tmp_path, suffix):
    s = Stream(400)
    good = tmp_path / f"good{suffix}"
    write(good, s.frames())
    lines = good.read_bytes().splitlines(keepends=True)
    body = [i for i, ln in enumerate(lines) if b"100" in ln.upper() or b"0x100" in ln.lower()]
    first = body[0]
    damaged = lines[:first + 50] + [b"this is not a frame at all\n", b"\xff\xfe\x00 not utf-8\n"] \
        + lines[first + 50:first + 200] + [b"(12.5) can0 1#zz\n"] + lines[first + 200:]
    cut = b"".join(damaged)
    cut = cut[:len(cut) - len(damaged[-1]) // 2]  # the file ends in the middle of the last frame
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(cut)
    ref = replay(good, bmap())
    b = replay(bad, bmap(), csv_path=tmp_path / "p.csv")
    d = b.log_damage
    # .asc/.trc readers take a line that is no frame for another event (a comment, a status):
    # only the non-UTF-8 line is unreadable there
    strict = suffix in (".log", ".csv")
    assert b.counters.bad_log_lines >= (3 if strict else 1)
    assert d.lines[0] == first + (51 if strict else 52)
    # every frame but the cut one was read: the distance of the clean log less its last sample
    less = run(s.frames(range(399)))
    got = b.counters.accepted
    assert got in (399, 400)
    np.testing.assert_allclose(b.distance, (ref if got == 400 else less).distance, rtol=0, atol=1e-9)
    with open(tmp_path / "p.csv") as f:
        assert len(list(csv.reader(f))) == 1 + b.counters.updates


def test_truncated_and_corrupt_blf_yield_the_frames_before_the_damage(tmp_path, capsys):
    s = Stream(9000)  # BLF containers hold 128 KiB: about 2700 frames each
    good = tmp_path / "good.blf"
    write(good, s.frames())
    data = good.read_bytes()
    at = int(0.7 * len(data))
    cases = {"truncated": data[:at + 7],
             "corrupt": data[:at] + bytes(b ^ 0x5A for b in data[at:at + 64]) + data[at + 64:],
             "empty": b""}
    for name, blob in cases.items():
        p = tmp_path / f"{name}.blf"
        p.write_bytes(blob)
        out = tmp_path / f"{name}.csv"
        rc = cli.main(["replay", str(p), "--out", str(out)])
        text = capsys.readouterr()
        rep = json.loads(text.out)
        n = rep["counters"]["accepted"]
        assert rc == 4, (name, text.err)
        if name == "empty":
            assert n == 0 and f"{p}" in text.err and "cannot be read" in text.err
            continue
        assert 0 < n < 9000 and rep["log_error"] and str(p) in rep["log_error"], name
        np.testing.assert_allclose(rep["distance"], hand_distance(s.counts[:n]), rtol=0, atol=1e-9)
        with open(out) as f:
            assert len(list(csv.reader(f))) == 1 + n
        if name == "corrupt":
            assert "byte offset" in text.err and str(p) in text.err


# ---------------------------------------------------------------------------- CLI statuses
def test_cli_replay_exit_status_flags_an_outage(tmp_path, capsys):
    s = Stream(700, w=(30.0, 30.0))
    ks = [k for k in range(700) if not 200 <= k < 400]  # 2 s at 30 rad/s: 39000 ticks > 2^15 possible
    log = tmp_path / "o.log"
    write(log, s.frames(ks))
    assert cli.main(["replay", str(log)]) == 3
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    assert rep["distance_uncertain"] is True and rep["counters"]["wrap_ambiguous"] == 1
    assert "distance uncertain" in cap.err
    write(log, s.frames())
    assert cli.main(["replay", str(log)]) == 0
    assert json.loads(capsys.readouterr().out)["distance_uncertain"] is False


def test_stale_is_not_raised_by_a_receive_thread_that_lags():
    """Frames processed 200 ms after their reception stamp keep arriving: not stale; when they
    stop, stale after 3 cycles of the bridge's clock."""
    wall = [1000.0]
    s = Stream(100, t0=1000.0)
    b = OdometryBridge(bmap(), clock=lambda: wall[0])
    for k in range(100):
        wall[0] = s.t[k] + 0.2  # the thread handles each frame 200 ms late
        b.on_message_received(s.frame(k))
        assert b.check_stale() == []
    wall[0] += 0.025
    assert b.check_stale() == []
    wall[0] += 0.010  # 35 ms without a frame
    assert b.check_stale() == ["WMR_ENC_01"] and b.counters.stale == 1


def test_encoder_counter_reset_is_resynchronised_and_flagged():
    """A sensor that restarts its counters mid-run: the jump is no motion the wheels could make in
    the gap, so after the resync the distance is flagged, never silently wrong."""
    s = Stream(400)
    out = s.frames(range(200)) + [s.enc.frames(s.counts[k] - s.counts[200] + 5, s.t[k], timestamp=float(s.t[k]))[0]
                                  for k in range(200, 400)]
    b = run(out)
    c = b.counters
    assert c.clock_resync == 1 and c.accepted == 400 and c.implausible == 0
    assert b.distance_uncertain and c.wrap_ambiguous == 1
