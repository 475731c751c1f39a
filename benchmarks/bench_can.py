"""CAN bridge benchmarks: the live path at a saturated classic CAN bus, and offline replay.

Live: a sender thread puts WMR_ENC_01 frames on a python-can virtual bus at
9,009 frames/s (8-byte frames, 11-bit ids, 1 Mbit/s: 111 bits worst case with
stuffing, so 1e6/111 frames/s); ``BridgeRunner`` receives them and runs
DiffDriveOdometry, one update each time the bus has no frame waiting (samples
that arrived meanwhile are folded in). Prints drops (frames not received, rejected or with a counter gap) and the
p50/p99 frame-to-pose latency (frame timestamp at send to estimator update done).

Replay: a BLF log of the same frames is read by ``can.LogReader`` alone and by
``can_bridge.replay`` (one estimator update per sample, as the live path without
folding); prints frames/s of both and their ratio, and the bridge's own per-frame
cost without estimator updates (checks, decode, grouping) for the breakdown.

    python benchmarks/bench_can.py [--seconds 3] [--frames 20000]
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np

from can_bridge import mapping
from can_bridge.bridge import OdometryBridge, stats
from can_bridge.codec import EncoderFrames
from can_bridge.replay import replay
from can_bridge.runner import BridgeRunner

RATE = 1_000_000 / 111  # frames/s of a saturated 1 Mbit/s bus with 8-byte, 11-bit-id frames


def frames_for(bm, n, T=1 / RATE):
    enc = EncoderFrames(bm)
    k = np.arange(n)
    cL, cR = 1000 + 3 * k + (k % 5), 1000 + 4 * k
    return [enc.frames((int(cL[i]), int(cR[i])), i * T)[0] for i in range(n)]


def live(bm, seconds: float, rate: float = RATE) -> dict:
    n = int(seconds * rate)
    frames = frames_for(bm, n, 1 / rate)
    ch = f"bench-{uuid.uuid4().hex}"
    tx = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, coalesce=True).start()
    bridge = runner.bridge
    late = []

    def send():
        t0 = time.perf_counter()
        for i, f in enumerate(frames):
            due = t0 + i / rate
            d = due - time.perf_counter()
            if d > 0.0005:
                time.sleep(d)
            late.append(time.perf_counter() - due)
            tx.send(f)

    th = threading.Thread(target=send)
    t0 = time.perf_counter()
    th.start()
    th.join()
    took = time.perf_counter() - t0
    end = time.monotonic() + 30
    while bridge.counters.frames_rx < n and time.monotonic() < end:
        time.sleep(0.001)
    runner.stop()
    tx.shutdown()
    c = bridge.counters
    drops = (n - c.frames_rx) + (c.frames_rx - c.accepted) + c.counter_gap
    lat = stats(bridge.latencies)
    return {"frames": n, "rate_achieved": n / took, "drops": drops, "updates": c.updates,
            "coalesced": c.coalesced, "samples": c.samples, "latency": lat,
            "sender_lateness_p99": float(np.percentile(late, 99))}


class _NoEstimator:
    """Stands in for the odometry to time the bridge's own per-frame work."""
    wheels = ("count_L", "count_R")
    aux = ()
    pose = distance = v = omega = None

    def update(self, counts, dt=None):
        return np.zeros(3)


def replay_throughput(bm, n: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "bench.blf"
        with can.Logger(str(log)) as w:
            for i, f in enumerate(frames_for(bm, n)):
                f.timestamp = 1000.0 + i / RATE
                w.on_message_received(f)
        t0 = time.perf_counter()
        with can.LogReader(str(log)) as r:
            m = sum(1 for _ in r)
        t_reader = time.perf_counter() - t0
        assert m == n
        t0 = time.perf_counter()
        b = replay(log, bm)
        t_replay = time.perf_counter() - t0
        assert b.counters.accepted == n and b.counters.updates == n
        fake = OdometryBridge(bm, estimator=_NoEstimator(), clock=lambda: 0.0)
        t0 = time.perf_counter()
        with can.LogReader(str(log)) as r:
            for msg in r:
                fake.on_message_received(msg)
        t_frames = time.perf_counter() - t0
    return {"frames": n, "reader_fps": n / t_reader, "replay_fps": n / t_replay,
            "ratio": t_reader / t_replay, "bridge_without_estimator_fps": n / t_frames,
            "estimator_update_us": 1e6 * (t_replay - t_frames) / n}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3.0, help="live run length [s]")
    p.add_argument("--frames", type=int, default=20000, help="frames in the replay log")
    a = p.parse_args(argv)
    bm = mapping.load(mapping.builtin("diffdrive"))
    lv = live(bm, a.seconds)
    lat = lv["latency"]
    print(f"live, virtual bus: {lv['frames']} frames at {lv['rate_achieved']:.0f} frames/s "
          f"(target {RATE:.0f}); drops {lv['drops']}; {lv['updates']} estimator updates, "
          f"{lv['coalesced']} samples folded")
    print(f"  frame-to-pose latency: p50 {lat['p50'] * 1e3:.3f} ms, p99 {lat['p99'] * 1e3:.3f} ms, "
          f"max {lat['max'] * 1e3:.3f} ms (sender lateness p99 {lv['sender_lateness_p99'] * 1e3:.3f} ms)")
    rp = replay_throughput(bm, a.frames)
    print(f"replay, BLF, {rp['frames']} frames: can.LogReader alone {rp['reader_fps']:.0f} frames/s, "
          f"can-bridge replay {rp['replay_fps']:.0f} frames/s, ratio {rp['ratio']:.3f}")
    print(f"  bridge checks+decode+grouping alone {rp['bridge_without_estimator_fps']:.0f} frames/s; "
          f"estimator update {rp['estimator_update_us']:.0f} us per sample")
    return 0 if lv["drops"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
