"""A gateway between an FMI-LS-BUS CAN terminal in a co_sim system and a python-can bus.

``LsBusGateway`` is a co_sim component with one LS-BUS network terminal ``Can`` (``Can.Tx_Data``,
``Can.Tx_Clock`` triggered output, ``Can.Rx_Data``, ``Can.Rx_Clock`` triggered input; MIME type
``application/org.fmi-standard.fmi-ls-bus.can``). Connect it to a node directly
(``system.connect_bus("gw", "enc")``) or to a terminal of a bus simulation FMU: it then plays
the role of the importer's bus (the third topology of the standard) towards the real bus.

- Transmit / CAN FD Transmit operations received on ``Rx_Data`` -> ``bus.send`` (in the event
  at which the node sent them); each sent frame is answered with a Confirm operation in the same
  event (the next super-dense iteration). ``sent`` keeps (simulation time [s], send wall
  timestamp [s, time.time()], id, data) of every frame.
- Frames received from the bus (polled after every step) -> Transmit operations on ``Tx_Data``
  with ``Tx_Clock`` raised at the end of that step. ``received`` keeps the python-can messages
  (their timestamps) with the simulation time they were delivered at.
- Other operations (Configuration, Status, Confirm of what the gateway put into the system, ...)
  are counted and not forwarded.
- A bus that hands the sender its own frames back (python-can's udp_multicast does) would feed
  them into the system again: a received frame equal to one the gateway sent less than
  ``echo_window`` seconds ago (wall clock) is dropped once and counted as ``own_echoes``.

With ``pace=True`` each step waits for the wall clock (``rt_factor`` times faster), as
``can_bridge.hil`` does; a step (the gateway also steps between the bus events of a base step)
that ends later than its own length counts as a deadline miss.
"""

from __future__ import annotations

import time
from collections import deque

import can

from co_sim.component import StepFailed, Variable
from co_sim.lsbus import (MIME_CAN, OP_CAN_TRANSMIT, OP_CANFD_TRANSMIT, Binary, Clock, EventComponent, Ports,
                          Terminal, can_confirm, can_fd_transmit, can_transmit, parse_can)

TERMINAL = "Can"


def _key(msg):
    return (msg.arbitration_id, bool(msg.is_extended_id), bool(msg.is_fd), bool(msg.is_remote_frame),
            bytes(msg.data))


class LsBusGateway(EventComponent):
    """One LS-BUS CAN terminal <-> one python-can bus (see the module docstring).

    bus: an open python-can bus, or config (keyword arguments of ``can.Bus``) to open one in setup.
    """

    def __init__(self, name: str = "gw", *, bus=None, config: dict | None = None, pace: bool = False,
                 rt_factor: float = 1.0, terminal: str = TERMINAL, echo_window: float = 1.0):
        if bus is None and config is None:
            raise ValueError("LsBusGateway needs bus (an open python-can bus) or config (can.Bus arguments)")
        if not rt_factor > 0:
            raise ValueError(f"rt_factor must be > 0, got {rt_factor!r}")
        self.name, self.bus, self.config = name, bus, config
        self.pace, self.rt_factor = bool(pace), float(rt_factor)
        self.echo_window = float(echo_window)
        t = terminal
        m = {k: f"{t}.{k}" for k in ("Tx_Data", "Tx_Clock", "Rx_Data", "Rx_Clock")}
        self.event_ports = Ports(
            clocks={m["Tx_Clock"]: Clock(m["Tx_Clock"], "output", "triggered"),
                    m["Rx_Clock"]: Clock(m["Rx_Clock"], "input", "triggered")},
            binaries={m["Tx_Data"]: Binary(m["Tx_Data"], "output", (m["Tx_Clock"],), MIME_CAN),
                      m["Rx_Data"]: Binary(m["Rx_Data"], "input", (m["Rx_Clock"],), MIME_CAN)},
            terminals={t: Terminal(t, "org.fmi-ls-bus.network-terminal", m)})
        self._m = m
        self.variables = {
            m["Tx_Data"]: Variable(m["Tx_Data"], "output", "Binary", None, "bus operations to the system"),
            m["Tx_Clock"]: Variable(m["Tx_Clock"], "output", "Clock"),
            m["Rx_Data"]: Variable(m["Rx_Data"], "input", "Binary", None, "bus operations from the system"),
            m["Rx_Clock"]: Variable(m["Rx_Clock"], "input", "Clock"),
            "frames_sent": Variable("frames_sent", "output", "Integer", None, "frames sent on the bus", 0,
                                    depends_on=()),
            "frames_received": Variable("frames_received", "output", "Integer", None,
                                        "frames from the bus delivered to the system", 0, depends_on=()),
            "deadline_misses": Variable("deadline_misses", "output", "Integer", None,
                                        "paced steps that ended more than one step late", 0, depends_on=()),
        }

    def setup(self, start_time, stop_time=None):
        super().setup(start_time, stop_time)
        self._own_bus = self.bus is None
        if self._own_bus:
            self.bus = can.Bus(**self.config)
        self._out = bytearray()
        self.sent: list[tuple] = []
        self.received: list[tuple] = []  # (simulation time [s], can.Message)
        self.counters = {"frames_sent": 0, "frames_received": 0, "send_errors": 0, "ignored_operations": 0,
                         "error_frames": 0, "deadline_misses": 0, "own_echoes": 0}
        self._recent: deque = deque(maxlen=4096)  # (wall time [s], frame key) of frames sent
        self.lateness: list[float] = []
        self._start, self._wall0 = start_time, time.perf_counter()
        self._outputs()

    def _outputs(self):
        for k in ("frames_sent", "frames_received", "deadline_misses"):
            self.set_output(k, self.counters[k])

    def do_step(self, t, h):
        self.time = t + h
        if self.pace:
            due = self._wall0 + (t + h - self._start) / self.rt_factor
            while (d := due - time.perf_counter()) > 0:
                time.sleep(min(d, 0.002))
            late = time.perf_counter() - due
            self.lateness.append(late)
            if late > h / self.rt_factor:
                self.counters["deadline_misses"] += 1
        while True:
            msg = self.bus.recv(timeout=0)
            if msg is None:
                break
            if msg.is_error_frame:
                self.counters["error_frames"] += 1
                continue
            if self._own_echo(msg):
                self.counters["own_echoes"] += 1
                continue
            if msg.is_fd:
                self._out += can_fd_transmit(msg.arbitration_id, msg.data, msg.is_extended_id,
                                             msg.bitrate_switch, msg.error_state_indicator)
            else:
                self._out += can_transmit(msg.arbitration_id, b"" if msg.is_remote_frame else msg.data,
                                          msg.is_extended_id, msg.is_remote_frame)
            self.received.append((self.time, msg))
            self.counters["frames_received"] += 1
        if self._out:
            self.raise_clock(self._m["Tx_Clock"])
            self.event_needed = True
        else:
            self.event_needed = False
        self._outputs()

    def _own_echo(self, msg) -> bool:
        now, key = time.monotonic(), _key(msg)
        while self._recent and now - self._recent[0][0] > self.echo_window:
            self._recent.popleft()
        for i, (_, k) in enumerate(self._recent):
            if k == key:
                del self._recent[i]
                return True
        return False

    def tx(self, n):
        out, self._out = bytes(self._out), bytearray()
        return out

    def on_event(self, t, rx):
        try:
            ops = parse_can(rx.get(self._m["Rx_Data"], b""))
        except ValueError as e:
            raise StepFailed(self.name, t, f"{self._m['Rx_Data']}: {e}") from None
        for op in ops:
            if op["op"] not in (OP_CAN_TRANSMIT, OP_CANFD_TRANSMIT):
                self.counters["ignored_operations"] += 1
                continue
            msg = can.Message(arbitration_id=op["id"], is_extended_id=bool(op["ide"]), data=op["data"],
                              is_remote_frame=bool(op.get("rtr", 0)), is_fd=op["op"] == OP_CANFD_TRANSMIT,
                              bitrate_switch=bool(op.get("brs", 0)), timestamp=time.time())
            try:
                self.bus.send(msg)
            except can.CanError as e:
                self.counters["send_errors"] += 1
                raise StepFailed(self.name, t, f"sending frame 0x{op['id']:x} failed: {e}") from e
            self.sent.append((t, msg.timestamp, op["id"], bytes(op["data"])))
            self._recent.append((time.monotonic(), _key(msg)))
            self.counters["frames_sent"] += 1
            self._out += can_confirm(op["id"])
        self._outputs()
        if self._out:
            self.raise_clock(self._m["Tx_Clock"])
            return True
        return False

    def report(self) -> dict:
        from .bridge import stats
        return {**self.counters, "lateness": stats(self.lateness)}

    def terminate(self):
        if getattr(self, "_own_bus", False) and self.bus is not None:
            self.bus.shutdown()
            self.bus = None


def run(ssp_path, config: dict, terminal: str, *, stop=None, step=None, pace: bool = True,
        rt_factor: float = 1.0, out=None):
    """Co-simulate the SSP at ssp_path with a gateway joined to its LS-BUS terminal ``terminal``
    ('inst' or 'inst.Terminal', e.g. a free terminal of its bus simulation FMU) on the bus
    ``config``; returns (gateway report, result). Bad input raises ValueError naming it."""
    from co_sim.ssp import import_ssp
    from co_sim.system import SystemDefinitionError

    if not rt_factor > 0:
        raise ValueError(f"--rt-factor must be > 0, got {rt_factor!r}")
    ssp = import_ssp(ssp_path)
    try:
        stop = stop if stop is not None else ssp.stop
        step = step if step is not None else ssp.step
        if stop is None or step is None:
            raise ValueError("the SSP gives no stop time or step: pass --stop and --step")
        gw = LsBusGateway("lsbus_gw", config=config, pace=pace, rt_factor=rt_factor)
        ssp.system.add_component(gw)
        try:
            ssp.system.connect_bus(gw.name, terminal)
        except (SystemDefinitionError, KeyError) as e:
            raise ValueError(f"--lsbus {terminal}: {str(e).strip(chr(39))}") from None
        res = ssp.system.run(stop, step, algorithm=ssp.algorithm or "jacobi", start=ssp.start or 0.0, out=out)
        return gw.report(), res
    finally:
        ssp.close()
