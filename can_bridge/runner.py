"""Live session: a python-can bus, the bridge, a recorder and a heartbeat.

``BridgeRunner`` opens the bus with ``can.Bus(**config)`` (so python-can's own
configuration files and environment apply to whatever is not given), feeds
every frame to the recorder (``can.Logger``: .blf, .asc, .log candump, ...) and
the bridge, sends the status heartbeat at its DBC cycle time, and when the bus
really fails (``recv`` raises, or bus-off lasts longer than the mapping's
``gate.bus_off_timeout`` with no valid frame in between) it closes the bus and
opens it again after an exponential back-off (``backoff`` = (first, max) [s]).
Error frames are counted and dropped; a frame the interface cannot decode (a
garbage UDP datagram on ``udp_multicast``) is counted as ``bad_datagrams`` and
dropped: neither is a reason to reconnect.

Its receive thread works like ``can.Notifier`` (``bus.recv``, listener callbacks,
``on_error``) and in addition, whenever the bus has no frame waiting, lets the
bridge apply what it has (``OdometryBridge.drain``): one estimator update per
burst, and within a long burst every ``max_wait`` seconds.

Latency (docs/can_speed.md, "Live path"): ``rt_priority`` 1..99 (default: the environment
variable ``CAN_BRIDGE_RT_PRIORITY``, else 0 = the scheduler as it is) runs the receive thread
under SCHED_FIFO, so other processes cannot preempt it between frames (and the supervisor thread,
which takes the GIL now and then); a refusal (no
CAP_SYS_NICE) is a note in ``rt_notes`` and the log, never an error. ``gc_freeze`` (default
True) calls ``gc.freeze()`` when the bus is first opened, so a full garbage collection during
the loop does not scan the objects made at start-up (the DBC, numpy, the mapping).
"""

from __future__ import annotations

import gc
import os
import signal
import threading
import time

import can

from .bridge import CAN_ERR_BUSOFF, OdometryBridge
from .mapping import BridgeMap


def _undecodable(exc) -> bool:
    """An exception of ``recv`` that is about one received frame, not the bus (python-can's
    udp_multicast wraps its unpacking error in CanOperationError)."""
    cause = exc.__cause__
    return isinstance(exc, can.CanOperationError) and cause is not None and not isinstance(cause, OSError) \
        and "unpack" in str(exc)


RT_ENV = "CAN_BRIDGE_RT_PRIORITY"


def check_rt_priority(value, where="rt_priority") -> int:
    """0 (the default scheduler) or a SCHED_FIFO priority 1..99; else ValueError naming ``where``."""
    try:
        v = int(str(value).strip()) if not isinstance(value, bool) else None
    except ValueError:
        v = None
    if v is None or not 0 <= v <= 99:
        raise ValueError(f"{where} must be 0 (the default scheduler) or a SCHED_FIFO priority 1..99, got {value!r}")
    return v


def _rt_default() -> int:
    text = os.environ.get(RT_ENV)
    return 0 if not text else check_rt_priority(text, RT_ENV)


def enter_rt(priority: int) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (0: nothing); a note saying what
    became of it (None for 0). A refusal is a note, not an error."""
    if not priority:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: this thread (Linux)
    except (OSError, AttributeError) as e:
        return f"SCHED_FIFO refused ({getattr(e, 'strerror', None) or e}); default scheduler"
    return f"SCHED_FIFO priority {priority}"


class _Tap:
    """Notifier callback: records, then feeds the bridge; no ``stop`` so reconnects keep both."""

    def __init__(self, runner):
        self.runner = runner

    def __call__(self, msg):
        r = self.runner
        if r.recorder is not None:
            r.bridge.record(msg)
        r.bridge.on_message_received(msg)
        for observe in r.observers:
            observe(msg)
        if msg.is_error_frame:
            if msg.arbitration_id & CAN_ERR_BUSOFF and r._bus_off_since is None:
                r._bus_off_since = time.monotonic()
        else:
            r._bus_off_since = None

    def on_error(self, exc):
        self.runner.bridge.on_error(exc)
        self.runner.last_error = exc
        self.runner._broken.set()


class BridgeRunner:
    """Run ``bmap``'s estimator on the bus described by ``config`` (python-can keyword arguments).

    record: log path for every frame received and sent (None: no log);
    csv_path: pose CSV; bus_factory: how a bus is made (default ``can.Bus``); start: pose
    (x [m], y [m], phi [rad]) at the first sample (default the mapping's ``[start]``);
    rt_priority: SCHED_FIFO priority of the receive and supervisor threads (0: off; None:
    ``CAN_BRIDGE_RT_PRIORITY``);
    gc_freeze: ``gc.freeze()`` at the first open (see the module docstring).
    """

    def __init__(self, bmap: BridgeMap, config: dict, *, record=None, csv_path=None,
                 coalesce: bool = True, bus_factory=can.Bus, backoff=(0.1, 5.0),
                 heartbeat: bool = True, poll: float = 0.05, max_wait: float = 0.005, log=None, start=None,
                 rt_priority: int | None = None, gc_freeze: bool = True):
        self.rt_priority = _rt_default() if rt_priority is None else check_rt_priority(rt_priority)
        self.rt_notes = []  # what became of rt_priority, one note per receive thread started
        self.gc_freeze = gc_freeze
        self.map, self.config = bmap, dict(config)
        self.bus_factory = bus_factory
        self.backoff = backoff
        self.recorder = can.Logger(str(record)) if record is not None else None
        self.bridge = OdometryBridge(bmap, csv_path=csv_path, recorder=self.recorder, coalesce=coalesce,
                                     start=start)
        self.heartbeat = heartbeat and "status" in bmap.output
        self.poll = poll
        self.log = log or (lambda text: None)  # called with one line per bus state change
        self.max_wait = max_wait  # [s] within a burst, apply waiting samples at least this often
        self.bus = self.notifier = None
        self.opens = 0  # successful bus opens
        self.last_error = None
        self.observers = []  # callables given each frame after the bridge (e.g. a plots.TraceRecorder)
        self._broken = threading.Event()
        self._bus_off_since = None
        self.bus_off_timeout = bmap.gate.bus_off_timeout
        self._stop = threading.Event()
        self._thread = None

    def _open(self) -> bool:
        try:
            self.bus = self.bus_factory(**self.config)
        except (can.CanError, OSError) as e:
            self.last_error = e
            self.bridge.counters.bus_errors += 1
            self.bus = None
            return False
        self.bridge.bus = self.bus
        if self.gc_freeze and not self.opens:
            gc.freeze()
        self.opens += 1
        self._rx_stop = threading.Event()
        self.notifier = threading.Thread(target=self._rx, args=(self.bus, self._rx_stop, _Tap(self)),
                                         name="can-bridge-rx", daemon=True)
        self.notifier.start()
        return True

    def _rx(self, bus, stop, tap):
        note = enter_rt(self.rt_priority)
        if note is not None:
            self.rt_notes.append(note)
            self.log(f"can-bridge: receive thread: {note}")
        last = time.perf_counter()
        while not stop.is_set():
            try:
                msg = bus.recv(self.poll)
                while msg is not None:
                    tap(msg)
                    if stop.is_set():
                        return
                    if self.bridge._queue and time.perf_counter() - last > self.max_wait:
                        self.bridge.drain()
                        last = time.perf_counter()
                    msg = bus.recv(0.0)
            except Exception as exc:  # as can.Notifier: hand it to on_error, then let the supervisor act
                if _undecodable(exc):
                    self.bridge.counters.bad_datagrams += 1
                    continue
                tap.on_error(exc)
                stop.wait(self.poll)
                continue
            self.bridge.drain()
            last = time.perf_counter()

    def _close(self):
        if self.notifier is not None:
            self._rx_stop.set()
            self.notifier.join(5.0)
            self.notifier = None
        if self.bus is not None:
            self.bridge.bus = None
            try:
                self.bus.shutdown()
            except (can.CanError, OSError):
                pass
            self.bus = None

    def start(self) -> "BridgeRunner":
        """Open the bus and supervise it in a background thread until ``stop``."""
        if self._open():
            self.log(f"can-bridge: listening on {self.config.get('interface', '?')}:{self.config.get('channel', '?')}")
        else:
            self._broken.set()
        self._thread = threading.Thread(target=self._supervise, name="can-bridge", daemon=True)
        self._thread.start()
        return self

    def _supervise(self):
        if self.rt_priority:  # it takes the GIL now and then: preempted with it, it would stall the receiver
            enter_rt(self.rt_priority)
        period = self.bridge._period("status") or 0.1
        next_beat = time.monotonic()
        delay = self.backoff[0]
        while not self._stop.is_set():
            if self._broken.is_set():
                self._close()
                self.log(f"can-bridge: bus {self.config.get('interface', '?')}:{self.config.get('channel', '?')}"
                         f" down ({self.last_error}); reopening in {delay:.2f} s")
                if self._stop.wait(delay):
                    break
                self._broken.clear()
                if self._open():
                    self._bus_off_since = None
                    self.bridge.counters.reconnects += 1
                    self.log("can-bridge: bus reopened")
                    delay = self.backoff[0]
                else:
                    self._broken.set()
                    delay = min(2 * delay, self.backoff[1])
                continue
            now = time.monotonic()
            since = self._bus_off_since
            if since is not None and now - since > self.bus_off_timeout:
                self._bus_off_since = None
                self.last_error = f"bus-off for {now - since:.2f} s"
                self._broken.set()
                continue
            if now >= next_beat:
                next_beat = now + period
                self.bridge.check_stale()
                if self.heartbeat:
                    f = self.bridge.status_frame()
                    if f is not None:
                        self.bridge.send(f)
            self._stop.wait(min(self.poll, max(0.0, next_beat - time.monotonic())))

    def run(self, duration: float | None = None) -> None:
        """Start, block for ``duration`` seconds (None: until Ctrl-C or SIGTERM), stop."""
        done = threading.Event()
        old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.signal(signal.SIGTERM, lambda *_: done.set())
        self.start()
        try:
            done.wait(duration)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()
            if old is not None:
                signal.signal(signal.SIGTERM, old)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self._close()
        self.bridge.stop()
        if self.recorder is not None:
            self.recorder.stop()
            self.recorder = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
