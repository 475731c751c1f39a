"""Hardware in the loop: a co-simulation component with its encoders and motors on a CAN bus.

``CanHil`` implements ``co_sim.component.Component``. Inputs ``count_<wheel>``
(the WheelEncoder readings, one per wheel of the mapping) are published as the
mapping's encoder frames at the DBC cycle time of their message, stamped with the
simulation time as sensor time. Motor-command frames (WMR_MOTOR_CMD_01/_23:
Setpoint<i> for wheel i, Mode 0 wheel speed [rad/s], 1 voltage [V]) received from
the bus are checked (length, CRC-8, rolling counter) and held on the outputs
``setpoint_<wheel>`` and ``mode``.

With ``pace=True`` the component paces itself to the wall clock (``rt_factor``
times faster): before each encoder frame it waits until the frame's due time; a
frame sent more than one cycle after its due time is a deadline miss. ``report()``
gives the misses, the lateness and the command frame-to-apply latency.
"""

from __future__ import annotations

import threading
import time

import can
import cantools

from co_sim.component import Component, StepFailed, Variable

from . import mapping
from .bridge import stats
from .codec import Codec, EncoderFrames

COMMANDS = ("WMR_MOTOR_CMD_01", "WMR_MOTOR_CMD_23")


class _Commands(can.Listener):
    def __init__(self, hil):
        self.hil = hil

    def on_message_received(self, msg):
        h = self.hil
        codec = h._cmd.get((msg.arbitration_id, msg.is_extended_id))
        if codec is None or msg.is_error_frame:
            return
        if codec.check(msg.data) is not None:
            h.counters["command_rejected"] += 1
            return
        vals = codec.unpack(msg.data, scaling=True)
        k = vals["Counter"]
        last = h._cmd_counter.get(codec.frame_id)
        if last == k:
            h.counters["command_duplicate"] += 1
            return
        h._cmd_counter[codec.frame_id] = k
        with h._lock:
            for name, v in vals.items():
                if name.startswith("Setpoint"):
                    i = int(name[len("Setpoint"):])
                    if i < len(h.wheels):
                        h._set[i] = float(v)
            h._mode = int(vals["Mode"])
            h._pending_rx.append(msg.timestamp)
        h.counters["command_frames"] += 1

    def on_error(self, exc):
        self.hil.counters["bus_errors"] += 1


class CanHil(Component):
    """Encoder frames out, motor commands in; see the module docstring.

    bmap: the mapping whose wheels and encoder messages are used (default the
    built-in ``diffdrive``); bus: an open python-can bus, or ``config`` (keyword
    arguments of ``can.Bus``) to open one in ``setup``.
    """

    def __init__(self, name: str = "can", bmap=None, *, bus=None, config: dict | None = None,
                 pace: bool = True, rt_factor: float = 1.0):
        self.name = name
        self.map = bmap or mapping.load(mapping.builtin("diffdrive"))
        if bus is None and config is None:
            raise ValueError("CanHil needs bus (an open python-can bus) or config (can.Bus arguments)")
        if not rt_factor > 0:
            raise ValueError(f"rt_factor must be > 0, got {rt_factor!r}")
        self.bus, self.config, self.pace, self.rt_factor = bus, config, pace, float(rt_factor)
        self.wheels = [w.name for w in self.map.wheels]
        cycles = [self.map.message(m).cycle_time for m in self.map.wheel_messages]
        if not all(cycles):
            raise ValueError(f"{self.map._where()}: encoder messages need a GenMsgCycleTime in the DBC")
        self.cycle = min(cycles) / 1000.0
        self.variables = {
            **{f"count_{w}": Variable(f"count_{w}", "input", "Integer", None,
                                      f"encoder reading of wheel {w}", 0) for w in self.wheels},
            **{f"setpoint_{w}": Variable(f"setpoint_{w}", "output", "Real", None,
                                         f"motor set-point of wheel {w} from CAN (rad/s or V by mode)",
                                         0.0, depends_on=()) for w in self.wheels},
            "mode": Variable("mode", "output", "Integer", None, "0 wheel speed, 1 voltage", 0, depends_on=()),
            "deadline_misses": Variable("deadline_misses", "output", "Integer", None,
                                        "encoder frames sent more than one cycle late", 0, depends_on=()),
        }
        self._encoder = EncoderFrames(self.map)
        own = cantools.database.load_file(str(mapping.DEFAULT_DBC))
        self._cmd = {}
        for m in COMMANDS:
            try:
                msg = self.map.db.get_message_by_name(m)
            except KeyError:
                msg = own.get_message_by_name(m)
            self._cmd[(msg.frame_id, msg.is_extended_frame)] = Codec(msg)
        self._lock = threading.Lock()
        self.sent: list[tuple] = []

    def setup(self, start_time, stop_time=None):
        self._own_bus = self.bus is None
        if self._own_bus:
            self.bus = can.Bus(**self.config)
        self._set = [0.0] * len(self.wheels)
        self._mode = 0
        self._pending_rx: list[float] = []
        self._cmd_counter: dict = {}
        self.counters = {"frames_sent": 0, "send_errors": 0, "deadline_misses": 0, "command_frames": 0,
                         "command_rejected": 0, "command_duplicate": 0, "bus_errors": 0}
        self.lateness: list[float] = []
        self.command_latency: list[float] = []
        self.sent = []
        self._start = start_time
        self._next = start_time
        self._wall0 = time.perf_counter()
        self._notifier = can.Notifier(self.bus, [_Commands(self)], timeout=0.05)
        self._apply()

    def _apply(self):
        now = time.time()
        with self._lock:
            vals, mode = list(self._set), self._mode
            rx, self._pending_rx = self._pending_rx, []
        self.command_latency += [now - t for t in rx]
        for w, v in zip(self.wheels, vals):
            self.set_output(f"setpoint_{w}", v)
        self.set_output("mode", mode)
        self.set_output("deadline_misses", self.counters["deadline_misses"])

    def _count(self, w):
        n = f"count_{w}"
        return int(round(self.input(n))) if n in self._in_index else 0

    def do_step(self, t, h):
        eps = 1e-9 * max(1.0, abs(t))
        if t >= self._next - eps:
            while self._next <= t + eps:
                self._next += self.cycle
            due = self._wall0 + (t - self._start) / self.rt_factor
            if self.pace:
                while (d := due - time.perf_counter()) > 0:
                    time.sleep(min(d, 0.002))
            late = time.perf_counter() - due
            self.lateness.append(late)
            if late > self.cycle / self.rt_factor:
                self.counters["deadline_misses"] += 1
            counts = [self._count(w) for w in self.wheels]
            for f in self._encoder.frames(counts, t, timestamp=time.time()):
                try:
                    self.bus.send(f)
                    self.counters["frames_sent"] += 1
                except can.CanError as e:
                    self.counters["send_errors"] += 1
                    raise StepFailed(self.name, t, f"sending encoder frame failed: {e}") from e
            self.sent.append((t, *counts))
        self._apply()

    def report(self) -> dict:
        """Counters, lateness of the encoder frames [s] and command frame-to-apply latency [s]."""
        return {**self.counters, "lateness": stats(self.lateness), "command_latency": stats(self.command_latency)}

    def terminate(self):
        if getattr(self, "_notifier", None) is not None:
            self._notifier.stop(timeout=1.0)
            self._notifier = None
        if getattr(self, "_own_bus", False) and self.bus is not None:
            self.bus.shutdown()
            self.bus = None


def run(ssp_path, bmap, config: dict, encoders=(), commands=(), *, stop=None, step=None,
        rt_factor: float = 1.0, out=None):
    """Co-simulate the SSP at ``ssp_path`` with a ``CanHil`` on the bus ``config``; returns
    (report, result). ``encoders``/``commands``: "inst.var" per wheel of ``bmap``, in order.
    Bad input raises ValueError naming it."""
    from co_sim.ssp import import_ssp

    if not rt_factor > 0:
        raise ValueError(f"--rt-factor must be > 0, got {rt_factor!r}")
    if len(encoders) > len(bmap.wheels) or len(commands) > len(bmap.wheels):
        raise ValueError(f"at most {len(bmap.wheels)} --encoder/--command "
                         f"(wheels {', '.join(w.name for w in bmap.wheels)})")
    ssp = import_ssp(ssp_path)
    try:
        stop = stop if stop is not None else ssp.stop
        step = step if step is not None else ssp.step
        if stop is None or step is None:
            raise ValueError("the SSP gives no stop time or step: pass --stop and --step")
        hil = CanHil("can", bmap, config=config, rt_factor=rt_factor)
        ssp.system.add_component(hil)
        for w, src in zip(bmap.wheels, encoders):
            ssp.system.connect(src, f"can.count_{w.name}")
        for w, dst in zip(bmap.wheels, commands):
            ssp.system.connect(f"can.setpoint_{w.name}", dst)
        res = ssp.system.run(stop, step, algorithm=ssp.algorithm or "jacobi", start=ssp.start or 0.0, out=out)
        return hil.report(), res
    finally:
        ssp.close()
