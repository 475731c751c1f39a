"""The estimator on a bus: frames in, checked, grouped into samples, odometry out.

``OdometryBridge`` is a python-can ``Listener``: attach it to a ``can.Notifier``
(or call it with each frame of a log). Per frame, in order:

1. error frames are counted (bus-off separately); unknown ids are ignored;
2. a wrong length or a bad checksum rejects the frame;
3. the same rolling counter as the last accepted frame of that message, at a
   sensor time no newer than it, is a duplicate; a jump counts the frames missed;
4. a sensor time no newer than the last one used (per message, and for wheel
   frames the last sample) is a late frame and is dropped: counts are
   cumulative, so dropping loses no distance;
5. wheel frames are grouped by sensor time; when every wheel message of a
   sensor time is in, that sample goes to the drive's odometry
   (``wmr_fmu.models.odometry``), with aux signals (e.g. steering angle)
   sampled and held.

With ``coalesce=False`` every sample is one update, in the caller's thread.
With ``coalesce=True`` samples wait until ``drain()``, which folds all waiting
samples into one update with the newest counts (no distance is lost; on
constant curvature the pose is the same). ``BridgeRunner`` calls ``drain`` each
time the bus has no frame waiting, so the estimator never falls behind the bus.
Poses go to the bus at the DBC cycle time of the pose message and to CSV.
"""

from __future__ import annotations

import csv
import math
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass

import can
import numpy as np

from wmr_fmu.models.integrate import wrap_angle

from .codec import Codec
from .mapping import BridgeMap

CAN_ERR_BUSOFF = 0x00000040  # linux/can/error.h: error class of a bus-off error frame
_MAX_PENDING = 64


@dataclass
class Counters:
    frames_rx: int = 0        # every frame offered to the bridge
    frames_tx: int = 0        # frames the bridge sent
    accepted: int = 0
    unknown_id: int = 0
    bad_length: int = 0
    bad_checksum: int = 0
    duplicate: int = 0
    late: int = 0
    counter_gap: int = 0      # frames missed according to rolling-counter jumps
    incomplete: int = 0       # sensor times whose wheel frames never all arrived
    waiting_aux: int = 0      # samples before every aux signal had a value
    error_frames: int = 0
    bus_off: int = 0
    bus_errors: int = 0       # exceptions raised by the bus
    reconnects: int = 0
    stale: int = 0            # transitions of a message into the stale state
    samples: int = 0
    updates: int = 0
    coalesced: int = 0        # samples folded into a later update
    send_errors: int = 0
    record_errors: int = 0    # frames the log writer refused

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Sample:
    t: float                  # sensor time [s], unwrapped
    counts: tuple
    aux: dict
    rx_time: float            # reception timestamp of the frame that completed it


class _Rule:
    __slots__ = ("name", "codec", "p", "wheels", "aux", "is_wheel", "last_counter", "last_t",
                 "last_rx", "stale", "clock", "timeout")

    def __init__(self, name, codec, wheels, aux, is_wheel):
        self.name, self.codec, self.p = name, codec, codec.p
        self.wheels, self.aux, self.is_wheel = wheels, aux, is_wheel
        self.last_counter = self.last_t = self.last_rx = None
        self.stale = False
        self.clock = (self.p.timestamp_bits, self.p.timestamp_scale) if self.p.timestamp else None
        self.timeout = self.p.timeout


class OdometryBridge(can.Listener):
    """Feeds frames of ``bmap``'s messages into its odometry; see the module docstring.

    bus: where poses/twist go (None: nowhere); csv_path: one row per update;
    recorder: a python-can listener (e.g. ``can.Logger``) that also gets every
    frame this bridge sends; estimator: defaults to ``bmap.estimator()``.
    """

    def __init__(self, bmap: BridgeMap, *, bus=None, csv_path=None, recorder=None, estimator=None,
                 coalesce: bool = False, keep_poses: bool = False, clock=time.time):
        self.map = bmap
        self.estimator = bmap.estimator() if estimator is None else estimator
        self.bus, self.recorder, self.clock = bus, recorder, clock
        self.last_record_error = None
        _check_inputs(bmap, self.estimator)
        self.counters = Counters()
        self.coalesce = coalesce
        self._rules: dict[tuple[int, bool], _Rule] = {}
        wheel_msgs = bmap.wheel_messages
        for m in bmap.input_messages:
            msg = bmap.message(m)
            wheels = [(i, w.signal, w.scale if w.kind == "speed" else None)
                      for i, w in enumerate(bmap.wheels) if w.message == m]
            aux = [(a.name, a.signal, a.scale) for a in bmap.aux if a.message == m]
            codec = Codec(msg, bmap.protection[m])
            self._rules[(msg.frame_id, msg.is_extended_frame)] = _Rule(m, codec, wheels, aux, m in wheel_msgs)
        self._wheel_rules = [r for r in self._rules.values() if r.is_wheel]
        self._n_wheel_msgs = len(self._wheel_rules)
        self._clocks: dict = {}
        self._pending: dict[float, dict] = {}
        self._counts = [0] * len(bmap.wheels)
        self._speed: dict[int, tuple] = {}  # speed wheels: (t [s], omega [rad/s], angle [rad])
        self._hold: dict[str, float] = {}
        self._t_sample = -math.inf
        timed = [r.p.timestamp_scale for r in self._wheel_rules if r.p.timestamp]
        self._tick = timed[0] if timed else None  # seconds per sensor-clock tick of the wheel frames
        self._t_update = None
        self._out = {k: Codec(bmap.message(v)) for k, v in bmap.output.items()}
        self._pose_period = self._period("pose")
        self._next_pose_t = -math.inf
        self.latencies: list[float] = []
        self.poses: list[tuple] = [] if keep_poses else None
        self._lock = threading.RLock()
        self._csv_file = self._csv = None
        if csv_path is not None:
            self._csv_file = open(csv_path, "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["sensor_time [s]", "x [m]", "y [m]", "phi [rad]", "v [m/s]", "omega [rad/s]"]
                               + [f"distance_{w.name} [m]" for w in bmap.wheels])
        self._queue: deque = deque()
        self._drain_lock = threading.Lock()

    def _period(self, key):
        m = self.map.output.get(key)
        ct = self.map.message(m).cycle_time if m else None
        return ct / 1000.0 if ct else 0.0

    # ------------------------------------------------------------------ frames in
    def on_message_received(self, msg: can.Message) -> None:
        c = self.counters
        c.frames_rx += 1
        if msg.is_error_frame:
            c.error_frames += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                c.bus_off += 1
            return
        rule = self._rules.get((msg.arbitration_id, msg.is_extended_id))
        if rule is None or msg.is_remote_frame:
            c.unknown_id += 1
            return
        bad = rule.codec.check(msg.data)
        if bad == "length":
            c.bad_length += 1
            return
        if bad == "checksum":
            c.bad_checksum += 1
            return
        raw = rule.codec.message.decode(bytes(msg.data), decode_choices=False, scaling=False)
        p = rule.p
        if p.timestamp:
            t = self._sensor_time(rule.clock, raw[p.timestamp])
        else:
            t = float(msg.timestamp)
        newer = rule.last_t is None or t > rule.last_t
        if p.counter:
            k = raw[p.counter]
            if k == rule.last_counter and (not newer or not p.timestamp):
                c.duplicate += 1
                return
        if not newer or (rule.is_wheel and t <= self._t_sample):
            c.late += 1
            return
        if p.counter:
            if rule.last_counter is not None:
                c.counter_gap += (k - rule.last_counter - 1) % (1 << p.counter_bits)
            rule.last_counter = k
        rule.last_t = t
        rule.last_rx = msg.timestamp
        if rule.stale:
            rule.stale = False
        if p.timestamp:
            self._clocks[rule.clock] = (raw[p.timestamp], t)
        for name, sig, scale in rule.aux:
            self._hold[name] = raw_phys(rule.codec.message, sig, raw[sig]) * scale
        if rule.is_wheel:
            self._wheel_frame(rule, raw, t, msg.timestamp)
        c.accepted += 1

    def _sensor_time(self, clock, raw_t):
        """Unwrapped sensor clock in raw ticks (an int, so equal readings give equal keys)."""
        ref = self._clocks.get(clock)
        if ref is None:
            return raw_t
        bits = clock[0]
        raw_ref, t_ref = ref
        half = 1 << (bits - 1)
        return t_ref + (((raw_t - raw_ref + half) % (1 << bits)) - half)

    def _set_counts(self, rule, vals, t):
        for i, sig, speed in rule.wheels:
            if speed is None:
                self._counts[i] = vals[sig]
                continue
            w = raw_phys(rule.codec.message, sig, vals[sig]) * speed
            ts = t * self._tick if self._tick is not None else t
            prev = self._speed.get(i)
            angle = 0.0 if prev is None else prev[2] + 0.5 * (prev[1] + w) * (ts - prev[0])
            self._speed[i] = (ts, w, angle)
            self._counts[i] = math.floor(angle * self.estimator.cpr / (2.0 * math.pi))

    def _wheel_frame(self, rule, raw, t, rx):
        if self._n_wheel_msgs == 1:
            self._set_counts(rule, raw, t)
            self._sample(t, rx)
            return
        got = self._pending.setdefault(t, {})
        got[rule.name] = raw
        if len(got) < self._n_wheel_msgs:
            if len(self._pending) > _MAX_PENDING:
                del self._pending[min(self._pending)]
                self.counters.incomplete += 1
            return
        for tp in [tp for tp in self._pending if tp <= t]:
            if tp < t:
                self.counters.incomplete += 1
            del self._pending[tp]
        for r in self._wheel_rules:
            self._set_counts(r, got[r.name], t)
        self._sample(t, rx)

    def _sample(self, t, rx):
        self._t_sample = t
        if self._tick is not None:
            t = t * self._tick
        if len(self._hold) < len(self.map.aux):
            self.counters.waiting_aux += 1
            return
        self.counters.samples += 1
        s = Sample(t, tuple(self._counts), dict(self._hold), rx)
        if self.coalesce:
            self._queue.append(s)
        else:
            self._update(s)

    def drain(self) -> int:
        """Apply the waiting samples as one update (the first sample ever alone); returns how many."""
        with self._drain_lock:
            batch = []
            while self._queue:
                batch.append(self._queue.popleft())
            if not batch:
                return 0
            if self._t_update is None:  # the first sample latches the counts: never fold it
                self._update(batch.pop(0))
                if not batch:
                    return 1
            self.counters.coalesced += len(batch) - 1
            self._update(batch[-1], [x.rx_time for x in batch])
            return len(batch)

    def _update(self, s: Sample, rx_times=None):
        dt = None if self._t_update is None else s.t - self._t_update
        pose = self.estimator.update(np.asarray(s.counts, dtype=np.int64), dt=dt, **s.aux)
        self._t_update = s.t
        self.counters.updates += 1
        now = self.clock()
        for rx in (rx_times or (s.rx_time,)):
            self.latencies.append(now - rx)
        v = self.estimator.v if dt is not None else None
        w = self.estimator.omega if dt is not None else None
        if self.poses is not None:
            self.poses.append((s.t, *np.asarray(pose, dtype=float).ravel()[:3]))
        if self._csv is not None:
            d = np.asarray(self.estimator.distance, dtype=float).ravel()
            pq = np.asarray(pose, dtype=float).ravel()[:3]
            self._csv.writerow([repr(float(s.t)), *(repr(float(a)) for a in pq),
                                "" if v is None else repr(float(v)), "" if w is None else repr(float(w)),
                                *(repr(float(a)) for a in d)])
        if self.bus is not None and s.t >= self._next_pose_t:
            self._next_pose_t = s.t + self._pose_period
            self._publish(s.t, pose, v, w)

    def _publish(self, t, pose, v, w):
        x, y, phi = (float(a) for a in np.asarray(pose, dtype=float).ravel()[:3])
        if "pose" in self._out:
            self.send(self._out["pose"].frame(
                {"X": _clip(self._out["pose"], "X", x), "Y": _clip(self._out["pose"], "Y", y),
                 "Phi": _clip(self._out["pose"], "Phi", float(wrap_angle(phi)))}))
        if "twist" in self._out and v is not None:
            c = self._out["twist"]
            vals = {"V": _clip(c, "V", float(v)), "Omega": _clip(c, "Omega", float(w))}
            if c.p.timestamp:
                vals[c.p.timestamp] = (round(t / c.p.timestamp_scale) % (1 << c.p.timestamp_bits)) \
                    * c.p.timestamp_scale
            self.send(c.frame(vals))

    def send(self, msg: can.Message) -> bool:
        """Send a frame on the bridge's bus and record it; False (and counted) on failure."""
        if self.bus is None:
            return False
        msg.timestamp = self.clock()
        try:
            self.bus.send(msg)
        except can.CanError:
            self.counters.send_errors += 1
            return False
        self.counters.frames_tx += 1
        if self.recorder is not None:
            msg.is_rx = False
            self.record(msg)
        return True

    def record(self, msg: can.Message) -> None:
        """Write a frame to the recorder; a writer error is counted, never stops the estimator."""
        with self._lock:
            try:
                self.recorder.on_message_received(msg)
            except Exception as e:  # e.g. BLF needs an integer channel
                self.counters.record_errors += 1
                self.last_record_error = e

    # ------------------------------------------------------------------ health
    def check_stale(self, now: float | None = None) -> list[str]:
        """Names of input messages with no accepted frame within their timeout at ``now``."""
        now = self.clock() if now is None else now
        out = []
        for r in self._rules.values():
            if r.last_rx is None or now - r.last_rx <= r.timeout:
                continue
            if not r.stale:
                r.stale = True
                self.counters.stale += 1
            out.append(r.name)
        return out

    def stale_wheels(self, now: float | None = None) -> list[str]:
        """Wheel names whose message is stale at ``now``."""
        bad = set(self.check_stale(now))
        return [w.name for w in self.map.wheels if w.message in bad]

    def status_frame(self, state: int | None = None) -> can.Message | None:
        """The heartbeat (mapping's [output] status) with the current counters."""
        c = self._out.get("status")
        if c is None:
            return None
        stale = self.check_stale()
        mask = sum(1 << i for i, r in enumerate(self._rules.values()) if r.name in stale)
        k = self.counters
        if state is None:
            state = 3 if k.accepted == 0 else 1 if stale else 0
        rejected = k.bad_length + k.bad_checksum + k.duplicate + k.late
        return c.frame({"State": state, "StaleMask": mask & 0xFF, "Rejected": rejected % 65536,
                        "Accepted": k.accepted % (1 << 24)})

    def on_error(self, exc: Exception) -> None:
        self.counters.bus_errors += 1

    @property
    def last_sample_time(self) -> float:
        """Sensor time [s] of the newest complete sample (-inf before the first)."""
        if self._tick is None or self._t_sample == -math.inf:
            return self._t_sample
        return self._t_sample * self._tick

    @property
    def pose(self):
        return self.estimator.pose

    @property
    def distance(self):
        return self.estimator.distance

    def flush(self) -> None:
        """Apply every waiting sample (coalescing mode)."""
        self.drain()

    def stop(self) -> None:
        self.drain()
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file = self._csv = None


def _check_inputs(bmap, est):
    want_w = tuple(getattr(est, "wheels", ()))
    want_a = set(getattr(est, "aux", ()))
    got_a = {a.name for a in bmap.aux}
    if len(bmap.wheels) != len(want_w) or got_a != want_a:
        raise ValueError(f"{bmap._where()}: {type(est).__name__} takes counts "
                         f"[{', '.join(want_w)}] and aux ({', '.join(sorted(want_a)) or 'none'}); "
                         f"the mapping gives {len(bmap.wheels)} [[wheel]] "
                         f"({', '.join(w.name for w in bmap.wheels)}) and aux ({', '.join(sorted(got_a)) or 'none'})")


def raw_phys(message, signal: str, raw) -> float:
    s = message.get_signal_by_name(signal)
    return raw * s.scale + s.offset


def _clip(codec, name, value):
    s = codec.message.get_signal_by_name(name)
    lo = s.minimum if s.minimum is not None else -math.inf
    hi = s.maximum if s.maximum is not None else math.inf
    return min(max(value, lo), hi)


def stats(latencies) -> dict:
    """p50/p99/max of latencies [s] (empty: NaN)."""
    a = np.asarray(latencies, dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": math.nan, "p99": math.nan, "max": math.nan}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}
