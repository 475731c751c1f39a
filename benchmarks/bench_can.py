"""CAN bridge benchmarks: offline replay against can.LogReader, and the live path at a saturated bus.

Modes (ratios are measured in one run and printed; in the replay modes ``can.LogReader`` and the
replay are timed alternately twice per log and mapping, and the fastest of each is kept):

- ``replay-robot``: a 4-wheel (Mecanum) robot (``can_bridge/maps/mecanum.toml``), two encoder
  messages per 10 ms sample, >= 100 k frames, as BLF and as candump .log: ``can.LogReader`` alone
  (iterating the log), the fast replay (``can_bridge.replay``) and the per-frame replay (on the
  first frames, as a rate).
- ``replay-car``: a car at 50 Hz with wheel speeds, steering angle, yaw rate and gear
  (``can_bridge/dbc/car.dbc``): the same three timings, for a wheel-speed + steering mapping
  and for the shipped ``car_speeds`` mapping with [gyro] and [direction] (both on the fast path:
  the fused EKF runs over the series, ``GyroOdometry.run``).
- ``live``: a sender process puts WMR_ENC_01 frames on python-can's ``udp_multicast`` at 9,009
  frames/s (8-byte frames, 11-bit ids, 1 Mbit/s: 111 bits worst case with stuffing) inside a
  loopback-only network namespace (``unshare --net``); ``BridgeRunner`` in another process
  receives them and runs DiffDriveOdometry. Prints drops (frames not received, rejected or with a
  counter gap), the p50/p99 frame-to-pose latency (kernel receive stamp of the frame to the
  estimator update done), the machine's steal time over the run (/proc/stat) and load average,
  the CPU share of sender and receiver, how often the receiver was preempted and its GC pauses;
  one run per ``--rt-priority`` (default: the default scheduler, then the receive thread under
  SCHED_FIFO 50). The sender sleeps between frames and spins only the last ``SPIN`` seconds;
  sender and receiver are pinned to CPUs 0 and 1.

    python benchmarks/bench_can.py [replay-robot|replay-car|live|all] [--frames 100000] [--seconds 3]
                                   [--rt-priority 0 50]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import can
import numpy as np

from can_bridge import mapping
from can_bridge.codec import Codec
from can_bridge.fastdecode import bit_positions

RATE = 1_000_000 / 111  # frames/s of a saturated 1 Mbit/s bus with 8-byte, 11-bit-id frames
GROUP, PORT = "239.74.163.2", 43119
RCVBUF = 4 << 20  # [bytes] receive buffer of the live receiver's socket
SPIN = 30e-6      # [s] the live sender spins this long before each frame's due time (sleeps before)
REPEAT = 2        # replay modes: reader and replay timed alternately, the fastest of each kept

CAR_NO_FUSION = """
dbc = "{dbc}"
[drive]
odometry = "AckermannOdometry"
params = {{ d = 2.7, l = 1.6, r = 0.32, cpr = 65536, bits = 32, alpha_max = 0.6, k = 1e-3 }}
[[wheel]]
name = "RL"
message = "WHL_SPD"
signal = "WHL_SPD_RL"
kind = "speed"
scale = 0.8680555555555555
[[wheel]]
name = "RR"
message = "WHL_SPD"
signal = "WHL_SPD_RR"
kind = "speed"
scale = 0.8680555555555555
[[aux]]
name = "alpha"
message = "SAS_STEERING"
signal = "SAS_Angle"
scale = -0.0011260188722544062
offset = 0.003941066052890421
[message.SAS_STEERING]
counter = "SAS_MsgCount"
"""


def encode_many(message, raw: dict, n: int) -> np.ndarray:
    """(n, length) payloads of ``message`` with raw integer signal values (arrays or scalars)."""
    bits = np.zeros((n, 8 * message.length), dtype=np.uint8)
    for s in message.signals:
        v = np.broadcast_to(np.asarray(raw.get(s.name, 0), dtype=np.int64), (n,)).astype(np.uint64)
        for i, pos in enumerate(bit_positions(s.start, s.length, s.byte_order)):
            bits[:, pos] = (v >> np.uint64(s.length - 1 - i)) & np.uint64(1)
    return np.packbits(bits, axis=1, bitorder="little")


def messages(msg, payloads, stamps, codec=None):
    out = []
    for p, t in zip(payloads, stamps.tolist()):
        d = bytearray(p.tobytes())
        if codec is not None and codec.p.checksum:
            codec._crc.write(d)
        out.append(can.Message(arbitration_id=msg.frame_id, is_extended_id=msg.is_extended_frame,
                               data=bytes(d), timestamp=t, channel=0))
    return out


def robot_frames(bm, n_samples, T=0.01, t0=100.0):
    """Two encoder frames per sample of a 4-wheel robot (ticks with a wobble)."""
    k = np.arange(n_samples)
    t = t0 + k * T
    w = np.array([9.0, 11.0, 10.0, 12.0])
    theta = w * (k * T)[:, None] + 0.7 * np.sin(np.outer(k * T, [0.3, 0.5, 0.7, 0.9]))
    ticks = (np.floor(4096 * theta / (2 * np.pi)).astype(np.int64) + 60000) % 65536
    st = np.round(t / 1e-5).astype(np.int64) % (1 << 20)
    out = []
    for name, sigs, cols in (("WMR_ENC_01", ("Ticks0", "Ticks1"), (0, 1)), ("WMR_ENC_23", ("Ticks2", "Ticks3"), (2, 3))):
        msg = bm.message(name)
        pay = encode_many(msg, {"Counter": k % 16, "SensorTime": st, sigs[0]: ticks[:, cols[0]],
                                sigs[1]: ticks[:, cols[1]]}, n_samples)
        out.append(messages(msg, pay, t + (0.0002 if name == "WMR_ENC_23" else 0.0),
                            Codec(msg, bm.protection[name])))
    return [f for pair in zip(*out) for f in pair]


def car_frames(db, n_samples, T=0.02):
    """A car at 50 Hz: wheel speeds, steering-wheel angle, yaw rate, gear (car.dbc)."""
    k = np.arange(n_samples)
    t = k * T
    v = 40 + 10 * np.sin(0.05 * t)                        # km/h
    swa = 90 * np.sin(0.2 * t)                            # deg
    yaw = 5 * np.sin(0.2 * t)                             # deg/s
    spd = db.get_message_by_name("WHL_SPD")
    sas = db.get_message_by_name("SAS_STEERING")
    yrs = db.get_message_by_name("YRS_YAW")
    tcu = db.get_message_by_name("TCU_GEAR")
    q = np.round(v / 0.03125).astype(np.int64)
    out = [messages(spd, encode_many(spd, {"WHL_SPD_FL": q, "WHL_SPD_FR": q, "WHL_SPD_RL": q, "WHL_SPD_RR": q + 3},
                                     n_samples), t + 0.001),
           messages(sas, encode_many(sas, {"SAS_Angle": np.round(swa / 0.1).astype(np.int64) & 0xFFFF,
                                           "SAS_MsgCount": k % 16}, n_samples), t + 0.002),
           messages(yrs, encode_many(yrs, {"YAW_RATE": np.round((yaw + 163.84) / 0.005).astype(np.int64),
                                           "YRS_ALIVE": k % 16}, n_samples), t + 0.003),
           messages(tcu, encode_many(tcu, {"GEAR_POS": 4, "GEAR_R": 0, "TCU_ALIVE": k % 16}, n_samples), t + 0.004)]
    return [f for group in zip(*out) for f in group]


def write(path, frames):
    with can.Logger(str(path)) as w:
        for f in frames:
            w.on_message_received(f)
    return path


def reader_time(log) -> tuple[int, float]:
    t0 = time.perf_counter()
    with can.LogReader(str(log)) as r:
        n = sum(1 for _ in r)
    return n, time.perf_counter() - t0


def time_replay(log, bm, n, per_frame_frames, repeat=REPEAT):
    """(bridge, reader time, replay time, per-frame rate): ``can.LogReader`` and the replay timed
    alternately ``repeat`` times, the fastest of each kept (a load spike on the shared machine
    slows one of them, not the ratio)."""
    from can_bridge.replay import per_frame_reason, replay
    m = min(n, per_frame_frames)
    t_reader = t_fast = math.inf
    for _ in range(repeat):
        t_reader = min(t_reader, reader_time(log)[1])
        t0 = time.perf_counter()
        b = replay(log, bm, limit=None if per_frame_reason(bm) is None else m)  # the per-frame path: a rate
        t_fast = min(t_fast, (time.perf_counter() - t0) * n / b.counters.frames_rx)
    t0 = time.perf_counter()
    replay(log, bm, fast=False, limit=m)
    t_slow = time.perf_counter() - t0
    return b, t_reader, t_fast, m / t_slow


def replay_mode(kind, frames_target, per_frame_frames=4000):
    d = Path(tempfile.mkdtemp(prefix="bench-can-"))
    try:
        rows = []
        if kind == "robot":
            maps = {"4-wheel robot": mapping.load(mapping.builtin("mecanum"))}
            t0 = time.perf_counter()
            frames = robot_frames(maps["4-wheel robot"], frames_target // 2)
        else:
            car_dbc = mapping.HERE / "dbc" / "car.dbc"
            (d / "car.toml").write_text(CAR_NO_FUSION.format(dbc=car_dbc.as_posix()))
            maps = {"car, speeds+steering": mapping.load(d / "car.toml"),
                    "car, car_speeds.toml ([gyro], [direction])": mapping.load(mapping.MAPS / "car_speeds.toml")}
            t0 = time.perf_counter()
            frames = car_frames(maps["car, speeds+steering"].db, frames_target // 4)
        t_gen = time.perf_counter() - t0
        for suffix in (".blf", ".log"):
            log = write(d / f"{kind}{suffix}", frames)
            n, _ = reader_time(log)
            for label, bm in maps.items():
                b, t_reader, t_fast, pf_fps = time_replay(log, bm, n, per_frame_frames)
                rows.append({"log": suffix, "mapping": label, "frames": n, "reader_fps": n / t_reader,
                             "replay_fps": n / t_fast, "ratio": t_reader / t_fast, "path": b.replay_path,
                             "why": b.replay_path_reason, "per_frame_fps": pf_fps,
                             "per_frame_ratio": pf_fps * t_reader / n, "updates": b.counters.updates,
                             "accepted": b.counters.accepted})
        return rows, t_gen
    finally:
        shutil.rmtree(d, ignore_errors=True)


# ---------------------------------------------------------------------------- live
def steal() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs from /proc/stat."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    return v[7] if len(v) > 7 else 0, sum(v[:8])


def _pin(cpu):
    """Keep this process on one CPU (sender 0, receiver 1) where there are two or more: a sender
    that wakes 9,009 times a second would otherwise preempt the receiver whenever they share one."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) >= 2 and not os.environ.get("BENCH_CAN_NO_PIN"):
        os.sched_setaffinity(0, {cpus[cpu]})


def live_tx(n, rate, ready, sender_rt=0, spin=SPIN):
    """Sender process: n WMR_ENC_01 frames at ``rate`` frames/s on udp_multicast. It sleeps to
    ``spin`` seconds before each frame's due time (timer slack 1 ns) and spins the rest, so it
    takes a fraction of a core instead of all of one (a real bus costs the host nothing). When it
    falls behind (preempted), it keeps at least 1/rate between frames, as a bus would, instead of
    sending the missed frames in a burst; lateness is measured against the nominal schedule."""
    from can_bridge.codec import EncoderFrames
    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    k = np.arange(n)
    cL, cR = 1000 + 3 * k + (k % 5), 1000 + 4 * k
    frames = [enc.frames((int(cL[i]), int(cR[i])), i / rate)[0] for i in range(n)]
    try:
        import ctypes
        ctypes.CDLL(None).prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK: 1 ns
    except (OSError, AttributeError):
        pass
    _pin(0)
    if sender_rt:  # a bus is hardware: the harness's sender should not wait for the scheduler either
        from can_bridge.runner import enter_rt
        enter_rt(sender_rt)
    while not Path(ready).exists():
        time.sleep(0.01)
    late = np.zeros(n)
    with can.Bus(interface="udp_multicast", channel=GROUP, port=PORT) as bus:
        cpu0 = time.process_time()
        t0 = time.perf_counter()
        due = t0 - 1.0
        for i, f in enumerate(frames):
            late[i] = time.perf_counter() - (t0 + i / rate)  # behind the nominal schedule
            due = max(t0 + i / rate, due + 1.0 / rate)  # late, it keeps the bus's frame spacing: no burst
            d = due - time.perf_counter()
            if d > spin:
                time.sleep(d - spin)
            while time.perf_counter() < due:
                pass
            bus.send(f)
        took = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
    print(json.dumps({"sent": n, "rate": n / took, "lateness_p99": float(np.percentile(late, 99)),
                      "cpu_share": cpu / took}))


def live_rx(n, seconds, ready, out, rt_priority=0):
    """Receiver process: BridgeRunner on udp_multicast until n frames or a timeout."""
    import gc
    import resource
    from can_bridge.bridge import stats
    from can_bridge.runner import BridgeRunner
    _pin(1)
    bm = mapping.load(mapping.builtin("diffdrive"))

    def bus_factory(**cfg):  # a 4 MiB socket receive buffer, as a host sets net.core.rmem_max for a busy bus
        bus = can.Bus(**cfg)
        bus._multicast._socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), RCVBUF)
        return bus
    runner = BridgeRunner(bm, {"interface": "udp_multicast", "channel": GROUP, "port": PORT}, coalesce=True,
                          heartbeat=False, bus_factory=bus_factory, rt_priority=rt_priority).start()
    b = runner.bridge
    pauses, gc_t0 = [], [0.0]

    def gc_watch(phase, info):  # garbage-collection pauses during the run [s]
        if phase == "start":
            gc_t0[0] = time.perf_counter()
        else:
            pauses.append(time.perf_counter() - gc_t0[0])
    if rt_priority:  # this thread takes the GIL too (as any thread of a host should under SCHED_FIFO)
        from can_bridge.runner import enter_rt
        enter_rt(rt_priority)
    time.sleep(0.3)
    gc.callbacks.append(gc_watch)
    s0, r0, w0 = steal(), resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    Path(ready).touch()
    end = time.monotonic() + seconds + 20
    got, w1, r1 = 0, w0, r0
    while b.counters.frames_rx < n and time.monotonic() < end:
        time.sleep(0.05)  # rarely: each wake-up takes the GIL from the receive thread
        if b.counters.frames_rx > got:  # the CPU share counts up to the last frame received
            got, w1, r1 = b.counters.frames_rx, time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
        elif got and time.perf_counter() - w1 > 2.0 + seconds:
            break  # nothing more is coming (frames were dropped)
    time.sleep(0.05)
    if b.counters.frames_rx > got:
        w1, r1 = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
    s1 = steal()
    gc.callbacks.remove(gc_watch)
    runner.stop()
    c = b.counters
    res = {"frames": n, "frames_rx": c.frames_rx, "accepted": c.accepted, "counter_gap": c.counter_gap,
           "drops": (n - c.accepted) + c.counter_gap, "updates": c.updates,  # (own pose frames loop back)
           "coalesced": c.coalesced, "latency": stats(b.latencies),
           "steal_percent": 100.0 * (s1[0] - s0[0]) / max(1, s1[1] - s0[1]),
           "cpu_share": (r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime) / (w1 - w0),
           "preempted": r1.ru_nivcsw - r0.ru_nivcsw, "gc_pauses": len(pauses),
           "gc_max": max(pauses, default=0.0), "rt": runner.rt_notes[-1] if runner.rt_notes else "default scheduler"}
    Path(out).write_text(json.dumps(res))


def live_mode(seconds, rate=RATE, rt_priority=0, sender_rt=0):
    if not shutil.which("unshare") or subprocess.run(["unshare", "--net", "true"], capture_output=True).returncode:
        raise SystemExit("live: needs unshare --net (root) for a loopback-only network namespace")
    n = int(seconds * rate)
    d = Path(tempfile.mkdtemp(prefix="bench-can-live-"))
    py, me = sys.executable, Path(__file__).resolve()
    env = f"PYTHONPATH={os.environ.get('PYTHONPATH', '')} BENCH_CAN_NO_PIN={os.environ.get('BENCH_CAN_NO_PIN', '')}"
    script = textwrap.dedent(f"""
        set -e
        ip link set lo up
        ip link set lo multicast on
        ip route add 224.0.0.0/4 dev lo
        {env} {py} {me} _rx {n} {seconds} {d}/ready {d}/rx.json {rt_priority} &
        RX=$!
        {env} {py} {me} _tx {n} {rate} {d}/ready {sender_rt} > {d}/tx.json
        wait $RX
    """)
    try:
        r = subprocess.run(["unshare", "--net", "bash", "-c", script], capture_output=True, text=True,
                           timeout=seconds + 120)
        if r.returncode != 0:
            raise SystemExit(f"live: the namespace run failed: {r.stderr[-2000:]}")
        rx = json.loads((d / "rx.json").read_text())
        tx = json.loads((d / "tx.json").read_text())
        return rx, tx
    finally:
        shutil.rmtree(d, ignore_errors=True)


def print_replay(rows, t_gen, kind):
    print(f"replay, {kind} (log generated in {t_gen:.1f} s):")
    for r in rows:
        print(f"  {r['log']:5s} {r['mapping']}: {r['frames']} frames; can.LogReader {r['reader_fps']:.0f} frames/s, "
              f"replay {r['replay_fps']:.0f} frames/s ({r['path']} path{'' if r['why'] is None else ': ' + r['why']}), "
              f"ratio {r['ratio']:.2f}; per-frame path {r['per_frame_fps']:.0f} frames/s, "
              f"ratio {r['per_frame_ratio']:.3f}; {r['updates']} updates")


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["_tx"]:
        live_tx(int(argv[1]), float(argv[2]), argv[3], int(argv[4]))
        return 0
    if argv[:1] == ["_rx"]:
        live_rx(int(argv[1]), float(argv[2]), argv[3], argv[4], int(argv[5]))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", nargs="?", default="all", choices=("replay-robot", "replay-car", "live", "all"))
    p.add_argument("--frames", type=int, default=100_000, help="frames per replay log")
    p.add_argument("--seconds", type=float, default=3.0, help="live run length [s]")
    p.add_argument("--rt-priority", type=int, nargs="+", default=[0, 50], metavar="P",
                   help="live: one run per value, the receive thread under SCHED_FIFO at P (0: the default "
                        "scheduler; default: %(default)s)")
    p.add_argument("--no-pin", action="store_true", help="live: leave sender and receiver to the scheduler's placement")
    p.add_argument("--sender-rt", type=int, default=0, metavar="P",
                   help="live: the sender process under SCHED_FIFO at P (0: the default scheduler)")
    a = p.parse_args(argv)
    if a.no_pin:
        os.environ["BENCH_CAN_NO_PIN"] = "1"  # read by the sender and receiver processes
    ok = True
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, python {sys.version.split()[0]}, "
          f"python-can {can.__version__}")
    for mode, kind, label in (("replay-robot", "robot", "4-wheel robot"), ("replay-car", "car", "car at 50 Hz")):
        if a.mode in (mode, "all"):
            s0 = steal()
            rows, t_gen = replay_mode(kind, a.frames)
            s1 = steal()
            print_replay(rows, t_gen, label)
            print(f"  load average {os.getloadavg()[0]:.2f} after the run; steal time "
                  f"{100.0 * (s1[0] - s0[0]) / max(1, s1[1] - s0[1]):.2f} % of CPU time over it")
            ok &= all(r["ratio"] >= 0.5 for r in rows if r["path"] == "fast")
    if a.mode in ("live", "all"):
        print(f"live, udp_multicast, sender in another process (9,009 frames/s, one WMR_ENC_01 frame each); "
              f"latency = estimator update done (time.time) minus the frame's kernel receive stamp "
              f"(SO_TIMESTAMPNS), one value per sample; receiver socket buffer {RCVBUF >> 20} MiB")
        met = []
        for prio in a.rt_priority:
            load = os.getloadavg()[0]
            rx, tx = live_mode(a.seconds, rt_priority=prio, sender_rt=a.sender_rt)
            lat = rx["latency"]
            good = rx["drops"] == 0 and lat["p99"] <= 2e-3
            met.append(good)
            print(f"  receive thread: {rx['rt']}{'' if a.no_pin else ' (sender on CPU 0, receiver on CPU 1)'}; "
                  f"load average {load:.2f}; steal time {rx['steal_percent']:.2f} % of CPU time over the run")
            print(f"    {rx['frames']} frames at {tx['rate']:.0f} frames/s (target {RATE:.0f}; sender lateness p99 "
                  f"{tx['lateness_p99'] * 1e3:.3f} ms, sender CPU {100 * tx['cpu_share']:.0f} % of a core); drops "
                  f"{rx['drops']} (received {rx['frames_rx']}, accepted {rx['accepted']}, counter gap "
                  f"{rx['counter_gap']}); {rx['updates']} updates, {rx['coalesced']} samples folded")
            print(f"    frame-to-pose latency p50 {lat['p50'] * 1e3:.3f} ms, p99 {lat['p99'] * 1e3:.3f} ms, "
                  f"max {lat['max'] * 1e3:.3f} ms ({'target met' if good else 'target p99 <= 2 ms, 0 drops: NOT met'}); "
                  f"receiver CPU {100 * rx['cpu_share']:.0f} % of a core, preempted {rx['preempted']} times, "
                  f"{rx['gc_pauses']} GC pauses (longest {rx['gc_max'] * 1e3:.2f} ms)")
        ok &= any(met)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
