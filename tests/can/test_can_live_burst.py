"""The live runner's burst loop (frames gated one by one, one estimator update per burst) against
the bridge fed frame by frame with one update per sample, on a faulty stream sent in bursts;
and the opt-in SCHED_FIFO receive thread (rt_priority / CAN_BRIDGE_RT_PRIORITY)."""

import csv
import math
import os
import time
import uuid

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge import runner as runner_mod
from can_bridge.bridge import OdometryBridge
from can_bridge.codec import EncoderFrames
from can_bridge.runner import BridgeRunner, check_rt_priority

R, L, CPR, T = 0.05, 0.3, 4096, 0.01
FLAGS = ("frames_rx", "accepted", "unknown_id", "bad_length", "bad_checksum", "duplicate", "late",
         "counter_gap", "counter_stuck", "implausible", "clock_resync", "wrap_ambiguous", "incomplete",
         "error_frames", "bus_off", "samples")


def faulty_frames(n, rng):
    """Constant-curvature WMR_ENC_01 frames (73 and 118 counts per sample, 16-bit wrap) with
    drops, duplicates, swaps, bad CRCs, short frames, unknown ids, error frames and one outage
    of 40 samples (the counters span it)."""
    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    counts = np.stack([73 * np.arange(n), 118 * np.arange(n)], -1) + 60000
    out = []
    for k in range(n):
        f = enc.frames(counts[k], k * T)[0]
        u = rng.random()
        if 300 <= k < 340 or (k > 2 and u < 0.08):
            continue  # dropped
        if u < 0.12:
            out += [f, can.Message(arbitration_id=f.arbitration_id, data=bytes(f.data), is_extended_id=False)]
        elif u < 0.15 and out:
            out.insert(len(out) - 1, f)  # arrives before the frame of the previous sample: that one is late
        elif u < 0.18:
            bad = bytearray(f.data)
            bad[5] ^= 0x10
            out.append(can.Message(arbitration_id=f.arbitration_id, data=bytes(bad), is_extended_id=False))
        elif u < 0.20:
            out.append(can.Message(arbitration_id=f.arbitration_id, data=bytes(f.data[:5]), is_extended_id=False))
        else:
            out.append(f)
        if rng.random() < 0.03:
            out.append(can.Message(arbitration_id=0x555, data=b"\x01", is_extended_id=False))
        if rng.random() < 0.02:
            out.append(can.Message(arbitration_id=0x4, is_error_frame=True, data=bytes(8)))
    return bm, counts, out


def rows(path):
    with open(path, newline="") as f:
        return [[float(x) for x in r[:4]] for r in list(csv.reader(f))[1:]]


@pytest.mark.parametrize("seed", [3, 4])
def test_burst_loop_gives_the_per_frame_flags_distance_and_poses(tmp_path, seed):
    rng = np.random.default_rng(seed)
    bm, counts, stream = faulty_frames(900, rng)
    ch = f"burst-{uuid.uuid4().hex}"
    tx = can.Bus(interface="virtual", channel=ch)
    run = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, csv_path=tmp_path / "live.csv",
                       heartbeat=False, rt_priority=0)
    seen = []
    run.observers.append(seen.append)  # the frames as received (the bus stamps them)
    with run:
        k = 0
        while k < len(stream):  # bursts of 1..60 frames back to back, then a pause
            m = int(rng.integers(1, 61))
            for f in stream[k:k + m]:
                tx.send(f)
            k += m
            time.sleep(0.003)
        end = time.monotonic() + 20
        while run.bridge.counters.frames_rx < len(stream) and time.monotonic() < end:
            time.sleep(0.005)
    tx.shutdown()
    live = run.bridge
    assert len(seen) == len(stream)
    per_frame = OdometryBridge(bm, csv_path=tmp_path / "ref.csv")  # one update per sample
    for f in seen:
        per_frame.on_message_received(f)
    per_frame.stop()
    for name in FLAGS:
        assert getattr(live.counters, name) == getattr(per_frame.counters, name), name
    c = per_frame.counters
    assert min(c.duplicate, c.late, c.bad_checksum, c.bad_length, c.unknown_id, c.error_frames) > 0
    assert c.counter_gap > 40 and c.accepted < 800
    assert live.counters.coalesced > 0 and live.counters.updates < c.updates  # bursts were folded
    np.testing.assert_array_equal(live.distance, per_frame.distance)
    np.testing.assert_array_equal(live.distance, R * 2 * math.pi * (counts[-1] - counts[0]) / CPR)
    # constant curvature: a folded update lands on the per-sample pose at its sample time
    ref = {round(t, 9): p for t, *p in rows(tmp_path / "ref.csv")}
    got = rows(tmp_path / "live.csv")
    assert len(got) == live.counters.updates
    for t, *p in got:
        np.testing.assert_allclose(p, ref[round(t, 9)], rtol=0, atol=1e-9)
    np.testing.assert_allclose(live.pose, per_frame.pose, rtol=0, atol=1e-9)
    assert live.counters.wrap_ambiguous == 0 and not live.distance_uncertain


def test_rt_priority_is_checked_and_named():
    assert check_rt_priority("7") == 7 and check_rt_priority(0) == 0
    for bad in (-1, 100, "high", True, 2.5):
        with pytest.raises(ValueError, match="rt_priority must be 0 .* 1..99"):
            check_rt_priority(bad)
    bm = mapping.load(mapping.builtin("diffdrive"))
    with pytest.raises(ValueError, match="rt_priority"):
        BridgeRunner(bm, {"interface": "virtual"}, rt_priority=120)


def test_rt_priority_from_the_environment(monkeypatch):
    bm = mapping.load(mapping.builtin("diffdrive"))
    monkeypatch.setenv("CAN_BRIDGE_RT_PRIORITY", "fifo")
    with pytest.raises(ValueError, match="CAN_BRIDGE_RT_PRIORITY must be"):
        BridgeRunner(bm, {"interface": "virtual"})
    monkeypatch.setenv("CAN_BRIDGE_RT_PRIORITY", "12")
    assert BridgeRunner(bm, {"interface": "virtual"}).rt_priority == 12
    assert BridgeRunner(bm, {"interface": "virtual"}, rt_priority=0).rt_priority == 0
    monkeypatch.delenv("CAN_BRIDGE_RT_PRIORITY")
    assert BridgeRunner(bm, {"interface": "virtual"}).rt_priority == 0


def _run_with(bm, prio, n=40):
    ch = f"rt-{uuid.uuid4().hex}"
    tx = can.Bus(interface="virtual", channel=ch)
    enc = EncoderFrames(bm)
    lines = []
    run = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, heartbeat=False, rt_priority=prio,
                       log=lines.append)
    policy = []
    run.observers.append(lambda msg: policy.append(os.sched_getscheduler(0)))  # runs in the receive thread
    with run:
        for k in range(n):
            tx.send(enc.frames((1000 + 60 * k, 1000 + 95 * k), k * T)[0])
        end = time.monotonic() + 10
        while run.bridge.counters.accepted < n and time.monotonic() < end:
            time.sleep(0.005)
    tx.shutdown()
    return run, policy, lines


def test_refused_sched_fifo_is_a_note_and_the_frames_still_count(monkeypatch):
    def refuse(*a):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(runner_mod.os, "sched_setscheduler", refuse)
    bm = mapping.load(mapping.builtin("diffdrive"))
    run, policy, lines = _run_with(bm, 30)
    assert run.rt_notes == ["SCHED_FIFO refused (Operation not permitted); default scheduler"]
    assert any("receive thread: SCHED_FIFO refused" in x for x in lines)
    assert run.bridge.counters.accepted == 40 and set(policy) == {os.SCHED_OTHER}


def test_sched_fifo_receive_thread_when_permitted():
    bm = mapping.load(mapping.builtin("diffdrive"))
    run, policy, _ = _run_with(bm, 10)
    if run.rt_notes[0].startswith("SCHED_FIFO refused"):
        pytest.skip(run.rt_notes[0])
    assert run.rt_notes == ["SCHED_FIFO priority 10"]
    assert run.bridge.counters.accepted == 40 and set(policy) == {os.SCHED_FIFO}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's thread is left as it was
