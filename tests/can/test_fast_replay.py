"""Fast replay (can_bridge.fastreplay) against the per-frame replay on the same logs.

The reference is ``replay(..., fast=False)``: the live path's code frame by frame. The fast
path must give the same counters, flags, CSV bytes, kept poses, final pose, covariance and
distance, bit for bit, on clean logs and on logs with every fault the gate handles (drops,
duplicates, swapped frames, bad CRC, short frames, unknown ids, error and bus-off frames,
rolling-counter jumps, sensor-clock jumps, outages longer than the counters span, counter
resets, forged frames, stale gaps, damaged log lines) for the built-in mappings, a 4-wheel
robot over two messages and the car mappings (pulse counters + steering, wheel speeds).
"""

import time

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.codec import Codec, EncoderFrames
from can_bridge.fastreplay import supports
from can_bridge.replay import replay
from wmr_fmu.apps import canbridge as cli

T = 0.01


def diffdrive():
    return mapping.load(mapping.builtin("diffdrive"))


def four_wheel(tmp_path):
    """The shipped 4-wheel robot (can_bridge/maps/mecanum.toml: two encoder messages per sample)."""
    return mapping.load(mapping.builtin("mecanum"))


def wheel_counts(n, m, seed=0):
    """Unwrapped counts (n, m): wheels at 6..14 rad/s with a wobble, sample k at k·T."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    w = rng.uniform(6, 14, m)
    theta = w * t[:, None] + 1.5 * np.sin(np.outer(t, rng.uniform(0.3, 1.5, m)))
    return np.floor(4096 * theta / (2 * np.pi)).astype(np.int64) + 60000


def stream(bm, n, seed=0, t0=50.0):
    """One frame per wheel message per sample, sensor time = reception time = t0 + k·T."""
    enc = EncoderFrames(bm)
    c = wheel_counts(n, len(bm.wheels), seed)
    out = []
    for k in range(n):
        for f in enc.frames(c[k], t0 + k * T, timestamp=t0 + k * T):
            out.append(f)
    return out


def clone(f, **kw):
    a = dict(arbitration_id=f.arbitration_id, is_extended_id=f.is_extended_id, data=bytes(f.data),
             timestamp=f.timestamp, is_error_frame=f.is_error_frame, channel=0)
    a.update(kw)
    return can.Message(**a)


def inject(frames, rng, rate=0.08):
    """Seeded faults on a frame list (timestamps kept): drop, dup, swap, crc, short, unknown id,
    error and bus-off frames."""
    out = []
    k = 0
    while k < len(frames):
        f = frames[k]
        u = rng.random()
        if rng.random() < 0.02:
            out.append(can.Message(arbitration_id=0x555, data=b"\x01\x02", timestamp=f.timestamp, channel=0))
        if rng.random() < 0.01:
            out.append(can.Message(arbitration_id=0x40 if rng.random() < 0.5 else 0x4, is_error_frame=True,
                                   data=bytes(8), timestamp=f.timestamp, channel=0))
        if u < rate * 0.4:
            pass                                         # dropped
        elif u < rate * 0.55:
            out += [f, clone(f)]                         # duplicate
        elif u < rate * 0.7 and k + 1 < len(frames):
            out += [frames[k + 1], f]                    # swapped: late
            k += 1
        elif u < rate * 0.85:
            d = bytearray(f.data)
            d[-1] ^= 1 << int(rng.integers(0, 8))
            out.append(clone(f, data=bytes(d)))          # bad checksum
        elif u < rate:
            out.append(clone(f, data=bytes(f.data[:-2])))  # short
        else:
            out.append(f)
        k += 1
    return out


def write(path, frames):
    with can.Logger(str(path)) as w:
        for f in frames:
            f.channel = 0
            w.on_message_received(f)
    return path


def csv_rows(path):
    import csv
    with open(path) as f:
        return list(csv.reader(f))


def same(log, bm, tmp_path, **kw):
    """Replay ``log`` both ways; assert identical results (bit for bit, the fused EKF's too: ``update``
    and ``run`` share its scalar step); returns (per-frame, fast) bridges."""
    a = replay(log, bm, csv_path=tmp_path / "a.csv", keep_poses=True, fast=False, **kw)
    b = replay(log, bm, csv_path=tmp_path / "b.csv", keep_poses=True, **kw)
    assert b.replay_path == "fast" and a.replay_path == "per-frame"
    assert b.counters.as_dict() == a.counters.as_dict()
    assert (tmp_path / "b.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    assert b.poses == a.poses
    assert b.latencies == a.latencies
    if a.estimator.pose is None:
        assert b.estimator.pose is None
    else:
        np.testing.assert_array_equal(b.estimator.pose, a.estimator.pose)
        np.testing.assert_array_equal(b.estimator.P, a.estimator.P)
        np.testing.assert_array_equal(b.distance, a.distance)
        np.testing.assert_array_equal(b.estimator.path_length, a.estimator.path_length)
        if bm.gyro is not None:
            assert b.estimator.bias == a.estimator.bias
    assert (b.distance_uncertain, b.estimator.v, b.estimator.omega) == \
        (a.distance_uncertain, a.estimator.v, a.estimator.omega)
    assert (b.log_damage.lines, b.log_damage.error) == (a.log_damage.lines, a.log_damage.error)
    assert [r.stale for r in b._rules.values()] == [r.stale for r in a._rules.values()]
    return a, b


# ---------------------------------------------------------------------------- clean and faulty logs
@pytest.mark.parametrize("suffix", [".blf", ".log", ".asc"])
def test_clean_log_fast_equals_per_frame(tmp_path, suffix):
    bm = diffdrive()
    log = write(tmp_path / f"clean{suffix}", stream(bm, 1500))
    a, b = same(log, bm, tmp_path)
    assert a.counters.updates == 1500 and a.counters.accepted == 1500


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_injected_faults_fast_equals_per_frame(tmp_path, seed):
    bm = diffdrive()
    rng = np.random.default_rng(seed)
    log = write(tmp_path / "faults.blf", inject(stream(bm, 2000, seed), rng))
    a, b = same(log, bm, tmp_path)
    assert b.replay_frames["vectorised"] > 0.5 * b.counters.frames_rx  # faults do not make it all sequential
    c = a.counters
    assert c.duplicate and c.late and c.bad_checksum and c.bad_length and c.unknown_id and c.error_frames
    assert c.counter_gap and c.accepted < 2000


@pytest.mark.parametrize("seed", [4, 5])
def test_four_wheel_robot_over_two_messages(tmp_path, seed):
    bm = four_wheel(tmp_path)
    frames = stream(bm, 1500, seed)
    # some samples arrive in the other order, some lose one of their two frames (incomplete)
    for k in range(40, 1400, 97):
        frames[2 * k], frames[2 * k + 1] = frames[2 * k + 1], frames[2 * k]
    for k in range(60, 1400, 89):                   # the next sample's first frame overtakes
        frames[2 * k + 1], frames[2 * k + 2] = frames[2 * k + 2], frames[2 * k + 1]
    frames = [f for i, f in enumerate(frames) if i % 211 != 5]
    frames = inject(frames, np.random.default_rng(seed), rate=0.03)
    log = write(tmp_path / "four.blf", frames)
    a, _ = same(log, bm, tmp_path)
    assert a.counters.incomplete > 0 and a.counters.updates > 1000


def test_clock_jump_outage_counter_reset_and_forged_frames(tmp_path):
    bm = diffdrive()
    frames = stream(bm, 3000, 7)
    enc = EncoderFrames(bm)
    c = wheel_counts(3000, 2, 7)
    out = []
    for k, f in enumerate(frames):
        if 500 <= k < 505:
            continue                                   # 50 ms gap: stale
        if 1000 <= k < 1200:
            continue                                   # 2 s outage: more than the counters span at 40 rad/s
        if k >= 1600:                                  # sensor clock jumps by 3.3 s
            f = enc.frames(c[k], 50 + k * T + 3.3, timestamp=f.timestamp)[0]
        if k >= 2200:                                  # the encoder counters reset by 12345 counts
            f = enc.frames(c[k] - 12345, 50 + k * T + 3.3, timestamp=f.timestamp)[0]
        out.append(f)
        if k in (700, 1900):                           # a CRC-valid forged frame 2 s ahead
            codec = Codec(bm.message("WMR_ENC_01"), bm.protection["WMR_ENC_01"])
            raw = {"Ticks0": 1234, "Ticks1": 4321, "SensorTime": int(round((50 + k * T + 2.0) / 1e-5)) % (1 << 20)}
            out.append(can.Message(arbitration_id=0x100, data=codec.pack(raw, scaling=False, counter=3),
                                   timestamp=f.timestamp + 0.001))
        if k == 2600:                                  # a frame just ahead, then the stream goes on
            out.append(enc.frames(c[k + 2], 50 + (k + 2) * T + 3.3, timestamp=f.timestamp + 0.002)[0])
    log = write(tmp_path / "jumps.log", out)
    a, _ = same(log, bm, tmp_path)
    k = a.counters
    assert k.clock_resync >= 2 and k.wrap_ambiguous >= 1 and k.stale >= 2 and k.implausible > 0
    assert a.distance_uncertain


def test_sensor_clock_wraps_and_rolling_counter_jumps(tmp_path):
    bm = diffdrive()
    frames = stream(bm, 2500, 9, t0=8.0)             # SensorTime wraps at 10.48576 s
    codec = Codec(bm.message("WMR_ENC_01"), bm.protection["WMR_ENC_01"])
    out = []
    for k, f in enumerate(frames):
        if k % 53 == 7:                               # the rolling counter skips 3 values
            raw = codec.unpack(f.data)
            raw["Counter"] = (raw["Counter"] + 3) % 16
            f = clone(f, data=codec.pack(raw, scaling=False, counter=raw["Counter"]))
        out.append(f)
    log = write(tmp_path / "wrap.blf", out)
    a, _ = same(log, bm, tmp_path)
    assert a.counters.accepted == 2500 and a.last_sample_time > 10.5


def car_log(bm, n, rng, speeds=False):
    """The car's steering and wheel frames at 50 Hz (reception time), with faults."""
    db = bm.db
    sas = db.get_message_by_name("SAS_STEERING")
    esc = db.get_message_by_name("ESC_WHEEL_SPEED" if speeds else "ESC_WHEEL_PULSE")
    c_esc = Codec(esc, bm.protection.get(esc.name))
    c_sas = Codec(sas, bm.protection.get(sas.name))
    k = np.arange(n)
    deg = 200 * np.sin(0.01 * k)
    out = []
    rl = np.cumsum(9 + (k % 5))
    rr = np.cumsum(10 + (k % 3))
    for i in range(n):
        out.append(c_sas.frame({"SAS_Angle": round(float(deg[i]), 1), "SAS_Speed": 0}, timestamp=i * 0.02))
        if speeds:
            v = {"WHL_SPD_FL": 0, "WHL_SPD_FR": 0, "WHL_SPD_RL": 30 + 0.03125 * (i % 40),
                 "WHL_SPD_RR": 31 + 0.03125 * (i % 30), "WHL_SPD_ALIVE_LO": 0, "WHL_SPD_ALIVE_HI": 0}
        else:
            v = {"WHL_PUL_FL": 0, "WHL_PUL_FR": 0, "WHL_PUL_RL": int(rl[i]) % 256, "WHL_PUL_RR": int(rr[i]) % 256}
        out.append(c_esc.frame(v, timestamp=i * 0.02 + 0.001))
    return inject(out, rng, rate=0.05)


@pytest.mark.parametrize("name,speeds", [("example_car", False), ("example_car_speeds", True)])
def test_car_logs_fast_equal_per_frame(tmp_path, name, speeds):
    bm = mapping.load(mapping.MAPS / f"{name}.toml")
    assert supports(bm) is None
    log = write(tmp_path / "car.blf", car_log(bm, 2500, np.random.default_rng(11), speeds))
    a, _ = same(log, bm, tmp_path)
    assert a.counters.updates > 2000 and np.ptp([q[3] for q in a.poses]) > 0.1  # it turned


def test_start_pose_and_limit(tmp_path):
    bm = diffdrive()
    log = write(tmp_path / "s.blf", stream(bm, 800))
    a, _ = same(log, bm, tmp_path, start=(1.0, -2.0, 0.5))
    assert a.poses[0][1:] == (1.0, -2.0, 0.5)
    a, _ = same(log, bm, tmp_path, limit=333)
    assert a.counters.frames_rx == 333


def test_damaged_text_log(tmp_path):
    bm = diffdrive()
    good = write(tmp_path / "g.log", stream(bm, 600))
    lines = good.read_bytes().splitlines(keepends=True)
    bad = tmp_path / "bad.log"
    bad.write_bytes(b"".join(lines[:100] + [b"not a frame\n", b"\xff\xfe\n"] + lines[100:-1]) + lines[-1][:9])
    a, _ = same(bad, bm, tmp_path)
    assert a.counters.bad_log_lines >= 2 and a.log_damage.lines


def test_own_output_frames_are_skipped_alike(tmp_path):
    bm = diffdrive()
    frames = stream(bm, 500)
    pose = Codec(bm.message("WMR_ODOM_POSE"))
    out = []
    for f in frames:
        out += [f, pose.frame({"X": 1.0, "Y": 2.0, "Phi": 0.1}, timestamp=f.timestamp)]
    log = write(tmp_path / "own.blf", out)
    a, _ = same(log, bm, tmp_path)
    assert a.counters.frames_rx == 500


# ---------------------------------------------------------------------------- dispatch and speed
def test_per_frame_path_runs_with_observers_and_says_why(tmp_path):
    bm = diffdrive()
    log = write(tmp_path / "s.blf", stream(bm, 50))
    b = replay(log, bm, observers=[lambda m: None])
    assert b.replay_path == "per-frame" and "observers" in b.replay_path_reason
    b = replay(log, bm, realtime=False, fast=False)
    assert b.replay_path == "per-frame" and b.replay_path_reason == "fast=False"


def test_cli_summary_names_the_path(tmp_path, capsys):
    import json
    bm = diffdrive()
    log = write(tmp_path / "s.blf", stream(bm, 50))
    assert cli.main(["replay", str(log)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["replay_path"] == "fast" and rep["counters"]["updates"] == 50


def test_fast_path_is_much_faster_than_per_frame(tmp_path):
    """A loose ratio in one process (the benchmark measures the real one)."""
    bm = diffdrive()
    log = write(tmp_path / "s.blf", stream(bm, 3000))
    t0 = time.process_time()
    replay(log, bm, fast=False)
    t1 = time.process_time()
    replay(log, bm)
    t2 = time.process_time()
    assert (t1 - t0) > 5 * (t2 - t1)


def test_frame_decoder_equals_cantools_on_every_package_message():
    """The live path's scalar decoder against cantools' unscaled decode (random payloads)."""
    import cantools

    from can_bridge.fastdecode import FrameDecoder
    rng = np.random.default_rng(0)
    n = 0
    for f in sorted(mapping.HERE.rglob("*.dbc")):
        for m in cantools.database.load_file(str(f)).messages:
            d = FrameDecoder(m)
            for _ in range(200):
                data = bytes(rng.integers(0, 256, m.length, dtype=np.uint8))
                want = m.decode(data, decode_choices=False, scaling=False)
                got = d.raw(data)
                assert got == want and list(got) == list(want), (f.name, m.name)
                n += 1
    assert n >= 200 * 15


def test_fused_car_mapping_with_gear_direction_and_gyro(tmp_path, monkeypatch):
    """car_speeds.toml: wheel speeds signed by the gear, steering with an offset, a fused yaw-rate
    gyro and a start pose: the gate runs vectorised, the EKF over each run's samples at once
    (GyroOdometry.run), with the per-frame path's results bit for bit."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_can
    bm = mapping.load(mapping.MAPS / "car_speeds.toml")
    assert supports(bm) is None
    series_only(monkeypatch)
    frames = bench_can.car_frames(bm.db, 1500)
    tcu = bm.db.get_message_by_name("TCU_GEAR")
    for k in range(len(frames)):                   # reverse gear for a while: the speeds turn negative
        f = frames[k]
        if f.arbitration_id == tcu.frame_id and 2400 <= k < 3600:
            raw = tcu.decode(f.data, decode_choices=False, scaling=False)
            raw["GEAR_R"] = 1
            frames[k] = clone(f, data=tcu.encode(raw, scaling=False))
    log = write(tmp_path / "car.blf", inject(frames, np.random.default_rng(3), rate=0.04))
    a, b = same(log, bm, tmp_path)
    assert a.counters.updates > 1000 and b.replay_frames["vectorised"] > 0.5 * b.counters.frames_rx
    assert b.estimator.P.shape == (4, 4) and b.estimator.bias == a.estimator.bias
    import csv
    with open(tmp_path / "b.csv") as f:
        v = [float(r[4]) for r in list(csv.reader(f))[1:] if r[4]]
    assert min(v) < -5 and max(v) > 5               # forward and, in reverse gear, backwards


@pytest.mark.parametrize("name,seed", [("car_speeds", 302), ("car_speeds", 305), ("example_car", 7)])
def test_heavy_faults_and_jittered_stamps(tmp_path, name, seed):
    """30 % faults and reception stamps jittered by 3 ms (frames out of order): many short runs
    between sequential stretches; aux, direction and yaw values held across runs without samples."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_can
    bm = mapping.load(mapping.MAPS / f"{name}.toml")
    rng = np.random.default_rng(seed)
    frames = bench_can.car_frames(bm.db, 700) if name == "car_speeds" else car_log(bm, 700, rng)
    frames = inject(frames, rng, rate=0.3)
    for f in frames:
        f.timestamp += float(rng.normal(0, 0.003))
    log = write(tmp_path / "heavy.log", frames)
    a, b = same(log, bm, tmp_path)
    assert b.replay_frames["sequential"] > 0 and b.replay_frames["vectorised"] > 0 and a.counters.updates > 300


# ---------------------------------------------------------------------------- the EKF series, pulses
def series_only(monkeypatch):
    """Fail if the fast path falls back to the per-sample EKF update (it must not on these logs)."""
    from can_bridge import fastreplay

    def refuse(*a, **k):
        raise AssertionError("the fast path ran the EKF per sample")
    monkeypatch.setattr(fastreplay._Run, "_per_sample", refuse)


def synthetic_car(variant, seed=15):
    """test_can_car's car: forward, reverse at full lock (direction changes, STOP values), a loop."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import test_can_car
    return test_can_car.car_frames(variant, slip=test_can_car.SLIP, seed=seed)[0]


def car_map(tmp_path, name, edit=lambda t: t):
    text = mapping.builtin(name).read_text().replace('dbc = "../dbc/car.dbc"', f'dbc = "{mapping.HERE / "dbc" / "car.dbc"}"')
    p = tmp_path / f"{name}-edited.toml"
    p.write_text(edit(text))
    return mapping.load(p)


def outage(frames, t0, t1):
    """Every frame received in [t0, t1) lost: stale messages, counters that may have wrapped unseen."""
    return [f for f in frames if not t0 <= f.timestamp < t1]


@pytest.mark.parametrize("suffix", [".blf", ".log"])
def test_pulse_counters_with_direction_signals_on_the_fast_path(tmp_path, monkeypatch, suffix):
    """car_pulses.toml (8-bit pulse counters signed by per-wheel direction signals, fused gyro with
    a 1 s window): the synthetic car reverses at full lock, its counters wrap every 256 pulses."""
    bm = mapping.load(mapping.builtin("car_pulses"))
    assert supports(bm) is None
    series_only(monkeypatch)
    log = write(tmp_path / f"pulses{suffix}", synthetic_car("pulses"))
    a, b = same(log, bm, tmp_path)
    c = a.counters
    assert c.updates > 1300 and c.direction_unknown > 0 and b.replay_frames["sequential"] == 0
    d = np.array([float(r[-1]) for r in csv_rows(tmp_path / "a.csv")[1:]])   # distance of RR [m]
    assert d.max() > 10 and np.max(np.maximum.accumulate(d) - d) > 2          # forwards and backwards


@pytest.mark.parametrize("seed", [21, 22])
def test_pulse_counters_with_faults_outage_and_jitter(tmp_path, monkeypatch, seed):
    """car_pulses.toml on a faulty log: drops, duplicates, swaps, corrupted counters, short frames,
    unknown ids, error frames, a 2.5 s outage (stale, counters wrapped unseen) and 2 ms jitter."""
    bm = mapping.load(mapping.builtin("car_pulses"))
    rng = np.random.default_rng(seed)
    frames = inject(outage(synthetic_car("pulses", seed), 14.0, 16.5), rng, rate=0.06)
    for f in frames:
        f.timestamp += float(rng.normal(0, 0.002))
    log = write(tmp_path / "pulses.blf", frames)
    a, b = same(log, bm, tmp_path)
    c = a.counters
    assert c.stale >= 1 and c.wrap_ambiguous >= 1 and c.duplicate and c.late and c.counter_gap
    assert b.replay_frames["vectorised"] > 0.5 * c.frames_rx and c.updates > 1000


def test_pulse_counters_with_direction_without_gyro_bit_for_bit(tmp_path):
    """Without [gyro] (wheel odometry alone) the pulse path is bit-equal to the per-frame path."""
    import re
    bm = car_map(tmp_path, "car_pulses", lambda t: re.sub(r"\n\[gyro\].*?\n\n", "\n", t, flags=re.S)
                 .replace('\n[message.YRS_YAW]\ncounter = "YRS_ALIVE"\n', "\n"))
    assert bm.gyro is None and supports(bm) is None
    frames = inject(outage(synthetic_car("pulses", 3), 9.0, 10.0), np.random.default_rng(3), rate=0.05)
    log = write(tmp_path / "pulses.log", frames)
    a, _ = same(log, bm, tmp_path)
    assert a.counters.updates > 1000 and a.counters.stale >= 1


@pytest.mark.parametrize("mode,window", [("gyro", 0.0), ("fused", 0.5)])
def test_speeds_gyro_mode_window_and_start_pose(tmp_path, monkeypatch, mode, window):
    """car_speeds.toml with the heading from the gyro alone, or fused over a 0.5 s window, from a
    start pose; the speeds signed by the reverse gear."""
    bm = car_map(tmp_path, "car_speeds", lambda t: t.replace('mode = "fused"', f'mode = "{mode}"\nwindow = {window}'))
    assert bm.gyro.mode == mode and bm.gyro.window == window
    series_only(monkeypatch)
    frames = inject(synthetic_car("speeds", 8), np.random.default_rng(8), rate=0.04)
    log = write(tmp_path / "speeds.blf", frames)
    a, b = same(log, bm, tmp_path, start=(5.0, -3.0, 1.0))
    assert a.poses[0][1:] == b.poses[0][1:] == (5.0, -3.0, 1.0)
    assert a.counters.updates > 1000
    if mode == "gyro":
        assert b.estimator.bias == a.estimator.bias == bm.gyro.bias
        assert b.poses == a.poses                     # prediction only: the same scalar arithmetic
