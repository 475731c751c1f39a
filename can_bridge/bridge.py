"""The estimator on a bus: frames in, checked, gated, grouped into samples, odometry out.

``OdometryBridge`` is a python-can ``Listener``: attach it to a ``can.Notifier``
(or call it with each frame of a log). Per frame, in order:

1. error frames are counted (bus-off separately); unknown ids are ignored;
2. a wrong length or a bad checksum rejects the frame;
3. the same rolling counter as the last accepted frame of that message, at the
   same sensor time (any time if the message has none), is a duplicate;
4. a sensor time no newer than the last one used (per message, and for wheel
   frames the last sample) is a late frame and is dropped: counts are
   cumulative, so dropping loses no distance while the gap stays short;
5. the plausibility gate (``[gate]`` of the mapping): a sensor time more than
   ``max_time_step`` cycle times ahead of the last accepted frame, or a tick
   increment larger than the wheel's ``max_speed`` allows over the sensor-time
   step (+ ``tick_margin`` counts), or a reception-time gap longer than half
   the sensor clock's range and than the sensor-time step (+ ``max_time_step``
   cycle times: the sensor clock wrapped unseen), rejects the frame as ``implausible``: it
   moves neither the clock nor the counts. Rejected (late or implausible) frames
   that agree with each other are kept; after ``resync_frames`` of them in a row
   (a real sensor clock jump, a counter reset, or the end of a long outage) the
   clock is resynchronised to them (``clock_resync``) and they are applied;
6. wheel frames are grouped by sensor time; when every wheel message of a
   sensor time is in, that sample goes to the drive's odometry
   (``wmr_fmu.models.odometry``), with aux signals (e.g. steering angle)
   sampled and held, and with the time since the previous sample (the larger
   of the sensor-time and reception-time gaps; across a resync the reception
   gap) so the estimator can flag a gap its counters cannot span
   (``wrap_ambiguous``, ``distance_uncertain``).

``counter_gap`` counts missing frames from the sensor-time step and the DBC
cycle time (the rolling counter only without either); ``counter_stuck`` counts
frames whose rolling counter did not advance although their sensor time did.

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
from wmr_fmu.models.odometry import EncoderOdometry, _wrap, tick_bound

from .codec import Codec
from .fastdecode import FrameDecoder
from .mapping import DEFAULT_RIM_SPEED, BridgeMap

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
    counter_gap: int = 0      # frames missed according to sensor-time steps (rolling counter without)
    counter_stuck: int = 0    # frames whose rolling counter repeated at a newer sensor time
    implausible: int = 0      # frames the plausibility gate rejected (time step or tick increment)
    clock_resync: int = 0     # sensor clock resynchronised to agreeing rejected frames
    wrap_ambiguous: int = 0   # samples after a gap the counters cannot span (distance uncertain)
    incomplete: int = 0       # sensor times whose wheel frames never all arrived
    waiting_aux: int = 0      # samples before every aux, direction and gyro signal had a value
    direction_unknown: int = 0  # wheel readings whose direction signal was neither forward nor reverse
    error_frames: int = 0
    bus_off: int = 0
    bus_errors: int = 0       # exceptions raised by the bus
    bad_datagrams: int = 0    # frames the interface could not decode (e.g. garbage UDP datagrams)
    bad_log_lines: int = 0    # replay: unreadable lines/records of the log, skipped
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
    gap: float | None = None  # [s] since the previous sample (None: first)


class _Rule:
    __slots__ = ("name", "codec", "p", "wheels", "aux", "is_wheel", "last_counter", "last_t",
                 "last_rx", "stale", "clock", "timeout", "cycle", "max_step", "candidates",
                 "before", "last_raw", "dirs", "gyro", "timed", "ts_scale", "half_s", "max_step_s",
                 "rx_gate", "tick_wheels", "speed_wheels")

    def __init__(self, name, codec, wheels, aux, is_wheel, cycle, max_step):
        self.name, self.codec, self.p = name, codec, codec.p
        self.wheels, self.aux, self.is_wheel = wheels, aux, is_wheel
        self.last_counter = self.last_t = self.last_rx = None
        self.stale = False
        self.clock = (self.p.timestamp_bits, self.p.timestamp_scale) if self.p.timestamp else None
        self.timeout = self.p.timeout
        self.cycle = cycle          # [s] DBC cycle time (None: unknown)
        self.max_step = max_step    # largest plausible sensor-time step, in the rule's time unit
        self.candidates = []        # rejected frames that agree with each other: (t, raw, rx, counter)
        self.before = None          # (t, raw, rx) of the accepted frame before the last one
        self.last_raw = None
        self.dirs = ()              # direction signals of this message (held for wheels of other messages)
        self.gyro = None            # the yaw-rate signal, if this message carries it
        # constants of the gate's hot path (OdometryBridge._plausible_next)
        self.timed = bool(self.p.timestamp)
        self.ts_scale = self.p.timestamp_scale if self.timed else None
        self.rx_gate = self.timed and math.isfinite(max_step)
        self.half_s = (1 << (self.p.timestamp_bits - 1)) * self.p.timestamp_scale if self.rx_gate else None
        self.max_step_s = max_step * self.p.timestamp_scale if self.rx_gate else None
        self.tick_wheels = tuple((i, sig) for i, sig, speed in wheels if speed is None)
        self.speed_wheels = any(speed is not None for _, _, speed in wheels)


class OdometryBridge(can.Listener):
    """Feeds frames of ``bmap``'s messages into its odometry; see the module docstring.

    bus: where poses/twist go (None: nowhere); csv_path: one row per update;
    recorder: a python-can listener (e.g. ``can.Logger``) that also gets every
    frame this bridge sends; estimator: defaults to ``bmap.estimator()``; start: pose
    (x [m], y [m], phi [rad]) at the first sample, default the mapping's ``[start]``, else 0.
    """

    def __init__(self, bmap: BridgeMap, *, bus=None, csv_path=None, recorder=None, estimator=None,
                 coalesce: bool = False, keep_poses: bool = False, clock=time.time, start=None):
        self.map = bmap
        self.start = check_start(bmap.start if start is None else start)
        self.estimator = bmap.estimator() if estimator is None else estimator
        self.bus, self.recorder, self.clock = bus, recorder, clock
        self.last_record_error = None
        _check_inputs(bmap, self.estimator)
        self.counters = Counters()
        self.coalesce = coalesce
        self._rules: dict[tuple[int, bool], _Rule] = {}
        self.gate = bmap.gate
        r_enc = float(getattr(self.estimator, "r", 1.0))
        self.max_speed = [w.max_speed if w.max_speed is not None else DEFAULT_RIM_SPEED / r_enc
                          for w in bmap.wheels]  # [rad/s] per wheel
        # the tick gate and the outage check need an encoder estimator (counter width, cpr)
        self._ticks_gate = isinstance(getattr(self.estimator, "odo", self.estimator), EncoderOdometry)
        if self._ticks_gate:
            self.estimator.max_wheel_speed = np.array(self.max_speed)
        wheel_msgs = bmap.wheel_messages
        for m in bmap.input_messages:
            msg = bmap.message(m)
            wheels = [(i, w.signal, w.scale if w.kind == "speed" else None)
                      for i, w in enumerate(bmap.wheels) if w.message == m]
            aux = [(a.name, a.signal, a.scale) for a in bmap.aux if a.message == m]
            codec = Codec(msg, bmap.protection[m])
            cycle = msg.cycle_time / 1000.0 if msg.cycle_time else None
            max_step = math.inf
            if cycle is not None:
                max_step = self.gate.max_time_step * cycle
                if codec.p.timestamp:
                    max_step /= codec.p.timestamp_scale
            rule = _Rule(m, codec, wheels, aux, m in wheel_msgs, cycle, max_step)
            self._rules[(msg.frame_id, msg.is_extended_frame)] = rule
            rule.dirs = tuple(dict.fromkeys(w.direction.signal for w in bmap.wheels
                                            if w.direction and w.direction.message == m))
            if bmap.gyro is not None and bmap.gyro.message == m:
                rule.gyro = bmap.gyro.signal
        self._init_signs(bmap)
        self._init_decoders()
        self._n_aux = len(bmap.aux)
        self._gyro_on = bmap.gyro is not None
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
        self._last_offer = None     # (frame timestamp, bridge clock) of the newest frame offered
        self._gap_override = None   # [s] gap of the next sample after a resync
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
        self._last_offer = (msg.timestamp, self.clock())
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
        raw = rule.codec.raw_of(msg.data)
        p = rule.p
        if p.timestamp:
            t = self._sensor_time(rule.clock, raw[p.timestamp])
        else:
            t = float(msg.timestamp)
        newer = rule.last_t is None or t > rule.last_t
        k = raw[p.counter] if p.counter else None
        if p.counter and k == rule.last_counter and (t == rule.last_t or not p.timestamp):
            c.duplicate += 1
            return
        if not newer or (rule.is_wheel and t <= self._t_sample):
            c.late += 1
            self._candidate(rule, t, raw, msg.timestamp, k, "late")
            return
        if not self._plausible_next(rule, raw, t, msg.timestamp):
            c.implausible += 1
            self._candidate(rule, t, raw, msg.timestamp, k, "implausible")
            return
        rule.candidates = []
        self._accept(rule, raw, t, msg.timestamp, k)

    def _step_seconds(self, rule, t, rx):
        """[s] from the rule's last accepted frame to sensor time t (reception time if untimed)."""
        if rule.last_t is None:
            return None
        if rule.p.timestamp:
            return (t - rule.last_t) * rule.p.timestamp_scale
        return t - rule.last_t

    def _plausible(self, rule, raw, t, rx, ref=None) -> bool:
        """The gate: time step within ``max_step`` and tick increments within the speed bound.

        ref: (t, raw, rx) of the frame to compare with (default: the last accepted frame and sample).
        """
        if ref is None:
            if rule.last_t is None:
                return self._speeds_ok(rule, raw)
            step_t, dt = t - rule.last_t, self._step_seconds(rule, t, rx)
        else:
            step_t = t - ref[0]
            dt = step_t * rule.p.timestamp_scale if rule.p.timestamp else step_t
        if step_t <= 0 or (rule.p.timestamp and step_t > rule.max_step):
            return False
        if rule.p.timestamp and math.isfinite(rule.max_step):  # the reception clock saw a gap the sensor
            rx_ref = rule.last_rx if ref is None else ref[2]     # clock cannot span: it wrapped unseen
            half = (1 << (rule.p.timestamp_bits - 1)) * rule.p.timestamp_scale
            if rx_ref is not None and rx - rx_ref > max(half, dt + rule.max_step * rule.p.timestamp_scale):
                return False
        if not self._speeds_ok(rule, raw):
            return False
        if ref is None and (self._t_sample == -math.inf or self._gap_override is not None):
            return True
        if not self._ticks_gate:
            return True
        if not rule.p.timestamp and rule.cycle:
            dt = max(dt, rule.cycle)
        for i, sig, speed in rule.wheels:
            if speed is not None:
                continue
            if ref is None and rule.is_wheel and self._tick is not None:
                dt = max(dt, (t - self._t_sample) * self._tick)
            dn = self._tick_step(i, raw[sig], None if ref is None else ref[1][sig])
            if abs(dn) > self._tick_bound(i, dt) + self.gate.tick_margin:
                return False
        return True

    def _plausible_next(self, rule, raw, t, rx) -> bool:
        """``_plausible(rule, raw, t, rx)`` (against the last accepted frame and sample): the same
        tests in the same integer and float operations, with the rule's constants precomputed."""
        last_t = rule.last_t
        if last_t is None:
            return self._speeds_ok(rule, raw)
        step_t = t - last_t
        if step_t <= 0:
            return False
        if rule.timed:
            if step_t > rule.max_step:
                return False
            dt = step_t * rule.ts_scale
            if rule.rx_gate:
                rx_ref = rule.last_rx
                if rx_ref is not None and rx - rx_ref > max(rule.half_s, dt + rule.max_step_s):
                    return False
        else:
            dt = step_t
        if rule.speed_wheels and not self._speeds_ok(rule, raw):
            return False
        t_sample = self._t_sample
        if t_sample == -math.inf or self._gap_override is not None or not self._ticks_gate:
            return True
        if not rule.timed and rule.cycle:
            dt = max(dt, rule.cycle)
        if not rule.tick_wheels:
            return True
        if rule.is_wheel and self._tick is not None:
            dt = max(dt, (t - t_sample) * self._tick)
        bits = self.estimator.bits
        half, mask = 1 << (bits - 1), (1 << bits) - 1
        counts, rate, w_dir, margin = self._counts, self._tick_rate, self._w_dir, self.gate.tick_margin
        for i, sig in rule.tick_wheels:
            if w_dir[i] is None:
                dn = ((int(raw[sig]) - int(counts[i]) + half) & mask) - half  # _wrap, as _tick_step
            else:
                dn = self._tick_step(i, raw[sig])
            if abs(dn) > rate[i] * dt + margin:
                return False
        return True

    def _speeds_ok(self, rule, raw) -> bool:
        for i, sig, speed in rule.wheels:
            if speed is not None:
                s = rule.codec.message.get_signal_by_name(sig)
                if abs(raw_phys(rule.codec.message, sig, raw[sig]) * speed + self._w_offset[i]) \
                        > self.max_speed[i] + abs(s.scale * speed):
                    return False
        return True

    def _candidate(self, rule, t, raw, rx, k, why):
        """Keep a rejected frame; ``resync_frames`` agreeing ones in a row resynchronise the rule
        (they are then applied, and no longer counted as rejected)."""
        cand = rule.candidates
        if cand and not self._plausible(rule, raw, t, rx, ref=cand[-1]):
            cand.clear()
        cand.append((t, raw, rx, k, why))
        if len(cand) >= self.gate.resync_frames or self._undoes_last(rule, cand):
            self._resync(rule)

    def _undoes_last(self, rule, cand) -> bool:
        """Two late frames in a row that fit between the last two accepted frames: the last one
        was ahead of the stream (a forged or misdated frame), the stream goes on without it."""
        b = rule.before
        if len(cand) < 2 or b is None or not rule.p.timestamp or any(x[4] != "late" for x in cand):
            return False
        if not all(b[0] < x[0] <= rule.last_t for x in cand):
            return False
        return self._plausible(rule, cand[0][1], cand[0][0], cand[0][2], ref=b)

    def _resync(self, rule):
        cand, rule.candidates = rule.candidates, []
        self.counters.clock_resync += 1
        for *_, why in cand:
            setattr(self.counters, why, getattr(self.counters, why) - 1)
        cand = [x[:4] for x in cand]
        rx0 = cand[0][2]
        elapsed = rx0 - rule.last_rx if rule.last_rx is not None and rx0 > rule.last_rx else math.inf
        undo = rule.p.timestamp and rule.before is not None and rule.before[0] < cand[0][0] <= rule.last_t
        if undo:
            elapsed = cand[0][2] - rule.before[2] if cand[0][2] > rule.before[2] else math.inf
        if rule.p.timestamp:
            unit = rule.p.timestamp_scale
            ahead = rule.last_t is not None and cand[0][0] > rule.last_t
            if undo:   # the time line before the last accepted frame goes on
                pass
            elif ahead:  # a long outage or a forward jump: the sensor time stands; the gap is the longer
                step = (cand[0][0] - rule.last_t) * unit
                elapsed = step if not math.isfinite(elapsed) else max(elapsed, step)
            else:      # behind the last accepted time: continue the time line by the reception gap
                step = round(elapsed / unit) if math.isfinite(elapsed) else round((rule.cycle or unit) / unit)
                base = (rule.last_t if rule.last_t is not None else 0) + max(1, step)
                shift = base - cand[0][0]
                cand = [(t + shift, raw, rx, k) for t, raw, rx, k in cand]
            for r in self._rules.values():
                if r.clock == rule.clock and r is not rule:
                    r.last_t = r.last_counter = None
                    r.candidates = []
            last_raw = cand[-1][1][rule.p.timestamp]
            self._clocks[rule.clock] = (last_raw, cand[-1][0])
        if rule.cycle and math.isfinite(elapsed) and rule.p.timestamp and rule.p.counter:
            self.counters.counter_gap += max(0, round(elapsed / rule.cycle) - 1)
        jump = False  # the counts jumped further than the wheels can turn in the gap (a counter reset)
        if rule.is_wheel and self._ticks_gate and not undo and self._t_sample != -math.inf \
                and math.isfinite(elapsed):
            for i, sig, speed in rule.wheels:
                if speed is None:
                    dn = self._tick_step(i, cand[0][1][sig])
                    jump |= abs(dn) > tick_bound(self.max_speed[i], self.estimator.cpr, elapsed) \
                        + self.gate.tick_margin
        if rule.is_wheel:
            self._t_sample = -math.inf
            self._pending.clear()
            self._gap_override = math.inf if jump else elapsed
        rule.last_t = rule.last_counter = None
        for t, raw, rx, k in cand:
            self._accept(rule, raw, t, rx, k, resync=True)

    def _accept(self, rule, raw, t, rx, k, resync=False):
        c, p = self.counters, rule.p
        if p.counter:
            if rule.last_counter is not None:
                dt = self._step_seconds(rule, t, rx)
                if rule.cycle and dt is not None and p.timestamp:
                    c.counter_gap += max(0, round(dt / rule.cycle) - 1)
                else:
                    c.counter_gap += (k - rule.last_counter - 1) % (1 << p.counter_bits)
                if k == rule.last_counter:
                    c.counter_stuck += 1
            rule.last_counter = k
        gap_rx = rx - rule.last_rx if rule.last_rx is not None else None
        rule.before = None if rule.last_t is None or rule.last_rx is None else (rule.last_t, rule.last_raw, rule.last_rx)
        rule.last_raw = raw
        rule.last_t = t
        rule.last_rx = rx
        if rule.stale:
            rule.stale = False
        if p.timestamp and not resync:
            self._clocks[rule.clock] = (raw[p.timestamp], t)
        for name, sig, scale in rule.aux:
            self._hold[name] = raw_phys(rule.codec.message, sig, raw[sig]) * scale + self._aux_offset[name]
        if rule.dirs or rule.gyro:
            self._hold_signs(rule, raw)
        if rule.is_wheel:
            self._wheel_frame(rule, raw, t, rx, gap_rx)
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
                if self._w_dir[i] is None:
                    self._counts[i] = vals[sig]
                else:
                    self._directed_count(i, rule, vals, vals[sig])
                continue
            w = raw_phys(rule.codec.message, sig, vals[sig]) * speed + self._w_offset[i]
            if self._w_dir[i] is not None:
                w *= self._sign(i, rule, vals)
            ts = t * self._tick if self._tick is not None else t
            prev = self._speed.get(i)
            angle = 0.0 if prev is None else prev[2] + 0.5 * (prev[1] + w) * (ts - prev[0])
            self._speed[i] = (ts, w, angle)
            self._counts[i] = math.floor(angle * self.estimator.cpr / (2.0 * math.pi))

    def _wheel_frame(self, rule, raw, t, rx, gap_rx=None):
        if self._n_wheel_msgs == 1:
            self._set_counts(rule, raw, t)
            self._sample(t, rx, gap_rx)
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
        self._sample(t, rx, gap_rx)

    def _sample(self, t, rx, gap_rx=None):
        prev = self._t_sample
        self._t_sample = t
        if self._tick is not None:
            t = t * self._tick
            prev = prev * self._tick
        gap = None if prev == -math.inf else t - prev
        if gap_rx is not None and gap_rx > 0:
            gap = gap_rx if gap is None else max(gap, gap_rx)
        if self._gap_override is not None:
            gap, self._gap_override = self._gap_override, None
        if len(self._hold) < self._n_aux or (self._need is not None and not self._held_all()):
            self.counters.waiting_aux += 1
            return
        self.counters.samples += 1
        s = Sample(t, tuple(self._counts), dict(self._hold), rx, gap)
        if self._gyro_on:
            s.aux["gyro_rate"] = self._gyro_step()
        if self.coalesce:
            self._queue.append(s)
        else:
            self._update(s)

    # ------------------------------------------------------------------ live-path speed
    def _init_decoders(self):
        """Each rule's codec decodes raw values with ``fastdecode.FrameDecoder`` (Python ints,
        equal to cantools' unscaled decode) where the message allows, else with cantools."""
        for r in self._rules.values():
            try:
                r.codec.raw_of = FrameDecoder(r.codec.message).raw
            except ValueError:
                m = r.codec.message
                r.codec.raw_of = lambda data, m=m: m.decode(bytes(data), decode_choices=False, scaling=False)
        est = getattr(self.estimator, "odo", self.estimator)
        cpr = getattr(est, "cpr", 1.0)
        self._tick_rate = [float(np.asarray(w, dtype=float) * cpr / (2.0 * math.pi)) for w in self.max_speed]

    def _tick_bound(self, i, dt) -> float:
        """``tick_bound(max_speed[i], cpr, dt)`` [counts] in float arithmetic (the same operations)."""
        return self._tick_rate[i] * dt

    # ------------------------------------------------------------------ direction, offsets, gyro
    def _init_signs(self, bmap):
        self._w_offset = [w.offset for w in bmap.wheels]
        self._w_dir = [w.direction for w in bmap.wheels]
        self._aux_offset = {a.name: a.offset for a in bmap.aux}
        self._w_sign = [1] * len(bmap.wheels)
        self._dir_hold: dict = {}       # (message, signal) -> raw value of a direction signal
        self._cmod = 1 << int(bmap.params.get("bits", 64))  # counter range of direction-signed ticks
        self._raw_prev = [None] * len(bmap.wheels)
        self._vcount = [0] * len(bmap.wheels)  # signed pulse count of direction-signed ticks
        self._need = {(w.direction.message, w.direction.signal) for w in bmap.wheels  # held from other messages
                      if w.direction and w.direction.message != w.message}
        self._yaw = None                # [rad/s] newest yaw rate (scaled, offset)
        self._yaw_sample = None         # the yaw rate at the previous sample

    def _hold_signs(self, rule, raw):
        for sig in rule.dirs:
            self._dir_hold[(rule.name, sig)] = raw[sig]
        if rule.gyro is not None:
            g = self.map.gyro
            self._yaw = raw_phys(rule.codec.message, rule.gyro, raw[rule.gyro]) * g.scale + g.offset

    def _held_all(self) -> bool:
        """Every held direction signal and the gyro have a value (checked until they do)."""
        if self._need is None:
            return True
        if (self.map.gyro is None or self._yaw is not None) and all(k in self._dir_hold for k in self._need):
            self._need = None
            return True
        return False

    def _sign(self, i, rule, vals) -> int:
        """Sign of wheel i: its direction signal in this frame (same message) or the held one."""
        d = self._w_dir[i]
        v = vals[d.signal] if d.message == rule.name else self._dir_hold.get((d.message, d.signal))
        s = d.sign(v, self._w_sign[i]) if v is not None else self._w_sign[i]
        if v is not None and v not in d.reverse and d.forward and v not in d.forward:
            self.counters.direction_unknown += 1
        self._w_sign[i] = s
        return s

    def _directed_count(self, i, rule, vals, n):
        """Pulses since the last reading, modulo 2^bits, signed by the direction signal; the
        direction at the end of a sample signs every pulse of that sample."""
        prev = self._raw_prev[i]
        sign = self._sign(i, rule, vals)
        if prev is not None:
            self._vcount[i] += sign * ((int(n) - int(prev)) % self._cmod)
        self._raw_prev[i] = n
        self._counts[i] = self._vcount[i]

    def _tick_step(self, i, n, ref=None) -> int:
        """Counts from the last reading of wheel i (or from raw reading ``ref``) to raw reading n."""
        if self._w_dir[i] is None:
            return _wrap(int(n), int(self._counts[i] if ref is None else ref), self.estimator.bits, int)
        prev = self._raw_prev[i] if ref is None else ref
        return 0 if prev is None else (int(n) - int(prev)) % self._cmod

    def _gyro_step(self) -> float:
        """[rad/s] yaw rate over the step to this sample: mean of the rates at its two ends."""
        prev, self._yaw_sample = self._yaw_sample, self._yaw
        return self._yaw if prev is None else 0.5 * (prev + self._yaw)

    def _gyro_mean(self, batch) -> float:
        """[rad/s] time-weighted mean of the samples' rates over the folded step."""
        t0 = self._t_update
        num = den = 0.0
        for x in batch:
            num += x.aux["gyro_rate"] * (x.t - t0)
            den += x.t - t0
            t0 = x.t
        return num / den if den > 0 else batch[-1].aux["gyro_rate"]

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
            gaps = [x.gap for x in batch if x.gap is not None]
            last = batch[-1]
            if gaps:
                last = Sample(last.t, last.counts, last.aux, last.rx_time, max(gaps))
            if self.map.gyro is not None:
                last.aux = {**last.aux, "gyro_rate": self._gyro_mean(batch)}
            self._update(last, [x.rx_time for x in batch])
            return len(batch)

    def _update(self, s: Sample, rx_times=None):
        dt = None if self._t_update is None else s.t - self._t_update
        if dt is not None and not dt > 0:
            dt = None
        est = self.estimator
        gap = {"gap": s.gap} if self._ticks_gate else {}
        if self._t_update is None and self.start is not None:
            pose = est.reset(np.asarray(s.counts, dtype=np.int64), self.start)
        elif dt is None and self._t_update is not None and "gyro_rate" in s.aux:
            return  # no time step to turn the rate into an angle: the counts stay for the next sample
        else:
            pose = est.update(np.asarray(s.counts, dtype=np.int64), dt=dt, **gap, **s.aux)
        self._t_update = s.t
        self.counters.updates += 1
        self.counters.wrap_ambiguous = getattr(est, "wrap_ambiguous", 0)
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
        """Names of input messages with no accepted frame within their timeout at ``now``.

        now: on the frames' clock; default the newest frame's timestamp plus the time since it
        was offered, so a receive thread that lags behind the bus does not read as stale.
        """
        if now is None:
            now = self.clock()
            if self._last_offer is not None:
                now = self._last_offer[0] + (now - self._last_offer[1])
        out = []
        for r in self._rules.values():
            if r.last_rx is None or now - r.last_rx <= r.timeout + 1e-6:  # 1 us: timestamps' rounding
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
    def distance_uncertain(self) -> bool:
        """True once a gap exceeded what the counters can span at the wheels' maximum speed."""
        return bool(getattr(self.estimator, "distance_uncertain", False))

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


def check_start(start):
    """The start pose as (x [m], y [m], phi [rad]) floats; None stays None."""
    if start is None:
        return None
    try:
        q = tuple(float(v) for v in start)
    except (TypeError, ValueError):
        raise ValueError(f"start must be (x [m], y [m], phi [rad]), got {start!r}") from None
    if len(q) != 3 or not all(math.isfinite(v) for v in q):
        raise ValueError(f"start must be three finite numbers (x [m], y [m], phi [rad]), got {start!r}")
    return q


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
