"""FMI 3 clocks, Binary variables, event mode and FMI-LS-BUS terminals in co_sim.

An importer of FMI-LS-BUS (Low-Cut) FMUs needs only FMI 3 features: Binary variables that carry
Bus Operations, Clocks that say when they are valid, and Event Mode in Co-Simulation
(``hasEventMode``). This module gives co_sim those:

- :func:`read_ports`: the Clocks, Binary variables and bus terminals of an FMU
  (``modelDescription.xml``, ``terminalsAndIcons/terminalsAndIcons.xml``,
  ``extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml``).
- :func:`connect_bus`: connect terminals by name, transceiver-wise (``Tx_*`` -> ``Rx_*``), for
  the direct topology (two nodes) and the bus-simulation-FMU topology (nodes <-> the terminals
  of an FMU whose manifest says ``isBusSimulationFMU="true"``).
- :class:`EventNet`: the event-driven part of a run. The networked instances (every instance
  with a Clock or Binary connection) advance together between communication points; they stop
  at every tick of a time-based Clock (interval from the modelDescription or
  ``fmi3GetIntervalDecimal``) and after a step that returned ``eventHandlingNeeded`` (a
  triggered output Clock). At such a time all of them enter Event Mode; in each super-dense
  iteration the active Clocks are found (time-based ticks, ``fmi3GetClock`` of triggered
  output Clocks), the Binary outputs they clock are read and set on the connected inputs with
  the connected input Clocks, then every instance updates its discrete states; iterations repeat
  while an instance asks for it, a countdown Clock ticks again at once (interval 0) or an
  operation is still to be delivered. Instances without event connections keep fixed steps on
  the base grid; Real/Integer/Boolean values are exchanged at the grid points as usual.
- :func:`parse_can` / :func:`can_transmit` / :func:`can_confirm`: CAN Bus Operations
  (``fmi3LsBusCan.h``; little-endian, packed).

A Python component takes part by having ``event_ports`` (a :class:`Ports`) and the methods of
:class:`EventComponent`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

from .archive import parse_xml
from .component import Component, StepFailed
from .pacing import pace

MIME_CAN = 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
NETWORK_TERMINAL = "org.fmi-ls-bus.network-terminal"
TIME_BASED = ("constant", "fixed", "tunable", "changing", "countdown")
MAX_ITERATIONS = 1000  # super-dense iterations at one event time

# CAN operation codes (fmi3LsBusCan.h)
OP_FORMAT_ERROR, OP_CAN_TRANSMIT, OP_CANFD_TRANSMIT, OP_CANXL_TRANSMIT = 0x01, 0x10, 0x11, 0x12
OP_CONFIRM, OP_ARBITRATION_LOST, OP_BUS_ERROR = 0x20, 0x30, 0x31
OP_CONFIGURATION, OP_STATUS, OP_WAKEUP = 0x40, 0x41, 0x42


# -- ports ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Clock:
    name: str
    causality: str
    interval_variability: str  # triggered / constant / fixed / tunable / changing / countdown
    interval: float | None = None  # intervalDecimal [s]
    shift: float = 0.0  # shiftDecimal [s]

    @property
    def time_based(self) -> bool:
        return self.interval_variability in TIME_BASED


@dataclass(frozen=True)
class Binary:
    name: str
    causality: str
    clocks: tuple[str, ...] = ()
    mime_type: str = "application/octet-stream"
    max_size: int | None = None


@dataclass(frozen=True)
class Terminal:
    name: str
    kind: str
    members: dict  # memberName (Tx_Data, Tx_Clock, Rx_Data, Rx_Clock) -> variable name


@dataclass
class Ports:
    clocks: dict = field(default_factory=dict)
    binaries: dict = field(default_factory=dict)
    terminals: dict = field(default_factory=dict)
    bus_simulation: bool = False


def read_ports(unzipdir: str | Path, instance: str = "") -> Ports:
    """Clocks, Binary variables and LS-BUS terminals of the extracted FMU in unzipdir."""
    d = Path(unzipdir)
    root = parse_xml((d / "modelDescription.xml").read_bytes(), f"instance {instance!r}: modelDescription.xml")
    ports = Ports()
    mv = root.find("ModelVariables")
    by_vr = {}
    for v in (mv if mv is not None else []):
        if v.get("name") is not None and v.get("valueReference") is not None:
            by_vr[v.get("valueReference")] = v.get("name")
    for v in (mv if mv is not None else []):
        if v.tag == "Clock":
            iv, sh = v.get("intervalDecimal"), v.get("shiftDecimal")
            ports.clocks[v.get("name")] = Clock(v.get("name"), v.get("causality", "local"),
                                                v.get("intervalVariability", "triggered"),
                                                float(iv) if iv is not None else None,
                                                float(sh) if sh is not None else 0.0)
        elif v.tag == "Binary":
            clocks = tuple(by_vr.get(x, x) for x in (v.get("clocks") or "").split())
            ms = v.get("maxSize")
            ports.binaries[v.get("name")] = Binary(v.get("name"), v.get("causality", "local"), clocks,
                                                   v.get("mimeType") or "application/octet-stream",
                                                   int(ms) if ms else None)
    ti = d / "terminalsAndIcons" / "terminalsAndIcons.xml"
    if ti.is_file():
        troot = parse_xml(ti.read_bytes(), f"instance {instance!r}: terminalsAndIcons.xml")
        for t in troot.iter("Terminal"):
            if t.get("terminalKind") != NETWORK_TERMINAL:
                continue
            members = {m.get("memberName"): m.get("variableName") for m in t.findall("TerminalMemberVariable")}
            ports.terminals[t.get("name")] = Terminal(t.get("name"), t.get("terminalKind"), members)
    man = d / "extra" / "org.fmi-standard.fmi-ls-bus" / "fmi-ls-manifest.xml"
    if man.is_file():
        mroot = parse_xml(man.read_bytes(), f"instance {instance!r}: fmi-ls-manifest.xml")
        ports.bus_simulation = (mroot.get("isBusSimulationFMU") or "").lower() == "true"
    return ports


def ports_of(component) -> Ports | None:
    return getattr(component, "event_ports", None)


def mime_base(mime: str) -> str:
    return mime.split(";", 1)[0].strip().lower()


# -- CAN bus operations ---------------------------------------------------------------------------
def can_transmit(can_id: int, data: bytes, ide: bool = False, rtr: bool = False) -> bytes:
    """A CAN Transmit operation (opCode 0x10): header, id, ide, rtr, dataLength, data."""
    data = bytes(data)
    return struct.pack("<IIIBBH", OP_CAN_TRANSMIT, 16 + len(data), can_id, int(ide), int(rtr), len(data)) + data


def can_fd_transmit(can_id: int, data: bytes, ide: bool = False, brs: bool = False, esi: bool = False) -> bytes:
    """A CAN FD Transmit operation (opCode 0x11): header, id, ide, brs, esi, dataLength, data."""
    data = bytes(data)
    return struct.pack("<IIIBBBH", OP_CANFD_TRANSMIT, 17 + len(data), can_id, int(ide), int(brs), int(esi),
                       len(data)) + data


def can_confirm(can_id: int) -> bytes:
    return struct.pack("<III", OP_CONFIRM, 12, can_id)


def can_configuration_baudrate(baud: int) -> bytes:
    return struct.pack("<IIBI", OP_CONFIGURATION, 13, 1, baud)


def parse_can(buf: bytes) -> list[dict]:
    """The CAN bus operations in buf, in order, as dicts with 'op' and the operation's fields.

    Raises ValueError naming the byte offset of an operation whose length does not fit.
    """
    out, pos, buf = [], 0, bytes(buf)
    while pos < len(buf):
        if len(buf) - pos < 8:
            raise ValueError(f"bus operation at byte {pos}: {len(buf) - pos} bytes left, a header needs 8")
        code, length = struct.unpack_from("<II", buf, pos)
        if length < 8 or pos + length > len(buf):
            raise ValueError(f"bus operation 0x{code:x} at byte {pos}: length {length} does not fit "
                             f"the {len(buf) - pos} bytes left")
        body = buf[pos + 8:pos + length]
        op: dict = {"op": code, "length": length}
        if code == OP_CAN_TRANSMIT and len(body) >= 8:
            op.update(zip(("id", "ide", "rtr", "data_length"), struct.unpack_from("<IBBH", body)))
            op["data"] = body[8:8 + op["data_length"]]
        elif code == OP_CANFD_TRANSMIT and len(body) >= 9:
            op.update(zip(("id", "ide", "brs", "esi", "data_length"), struct.unpack_from("<IBBBH", body)))
            op["data"] = body[9:9 + op["data_length"]]
        elif code in (OP_CONFIRM, OP_ARBITRATION_LOST) and len(body) >= 4:
            op["id"] = struct.unpack_from("<I", body)[0]
        elif code == OP_BUS_ERROR and len(body) >= 7:
            op.update(zip(("id", "error_code", "error_flag", "is_sender"), struct.unpack_from("<IBBB", body)))
        elif code == OP_CONFIGURATION and len(body) >= 2:
            op["parameter_type"] = body[0]
            op["value"] = struct.unpack_from("<I", body + b"\0\0\0", 1)[0] if body[0] in (1, 2, 3) else body[1]
        elif code == OP_STATUS and len(body) >= 1:
            op["status"] = body[0]
        else:
            op["raw"] = body
        out.append(op)
        pos += length
    return out


# -- connections ------------------------------------------------------------------------------------
def is_event_variable(var) -> bool:
    return getattr(var, "type", None) in ("Binary", "Clock")


def _terminal(system, ref: str, used: set):
    """(instance, Terminal) for 'inst' (its only network terminal) or 'inst.Terminal'."""
    from .system import SystemDefinitionError, _closest
    inst, _, tname = ref.partition(".")
    if inst not in system.instances:
        raise SystemDefinitionError(f"bus connection {ref!r}: unknown instance {inst!r}"
                                    f"{_closest(inst, system.instances)}")
    ports = ports_of(system.instances[inst].component)
    terms = ports.terminals if ports is not None else {}
    if not terms:
        raise SystemDefinitionError(f"bus connection {ref!r}: instance {inst!r} has no FMI-LS-BUS network "
                                    f"terminal (terminalsAndIcons.xml with terminalKind {NETWORK_TERMINAL!r})")
    if tname:
        if tname not in terms:
            raise SystemDefinitionError(f"bus connection {ref!r}: instance {inst!r} has no terminal {tname!r}"
                                        f"{_closest(tname, terms)} (it has {', '.join(terms)})")
        return inst, terms[tname]
    free = [t for n, t in terms.items() if (inst, n) not in used]
    if len(terms) == 1:
        return inst, next(iter(terms.values()))
    if not free:
        raise SystemDefinitionError(f"bus connection {ref!r}: every terminal of {inst!r} "
                                    f"({', '.join(terms)}) is connected already")
    return inst, free[0]


def _used_terminals(system) -> set:
    used, conn = set(), {r for c in system.connections for r in c}
    for inst, ins in system.instances.items():
        ports = ports_of(ins.component)
        for n, t in (ports.terminals.items() if ports is not None else ()):
            if any(f"{inst}.{v}" in conn for v in t.members.values()):
                used.add((inst, n))
    return used


def _link(system, a, ta, b, tb):
    from .system import SystemDefinitionError
    for side, inst, t in (("a", a, ta), ("b", b, tb)):
        missing = [m for m in ("Tx_Data", "Tx_Clock", "Rx_Data", "Rx_Clock") if m not in t.members]
        if missing:
            raise SystemDefinitionError(f"bus terminal {inst}.{t.name} lacks the member(s) {', '.join(missing)}")
    pa, pb = ports_of(system.instances[a].component), ports_of(system.instances[b].component)
    ma = pa.binaries.get(ta.members["Tx_Data"])
    mb = pb.binaries.get(tb.members["Rx_Data"])
    if ma is not None and mb is not None and mime_base(ma.mime_type) != mime_base(mb.mime_type):
        raise SystemDefinitionError(f"bus connection {a}.{ta.name} <-> {b}.{tb.name}: MIME type "
                                    f"{ma.mime_type!r} does not match {mb.mime_type!r}")
    for src, st, dst, dt in ((a, ta, b, tb), (b, tb, a, ta)):
        system.connect(f"{src}.{st.members['Tx_Data']}", f"{dst}.{dt.members['Rx_Data']}")
        system.connect(f"{src}.{st.members['Tx_Clock']}", f"{dst}.{dt.members['Rx_Clock']}")
    return (f"{a}.{ta.name}", f"{b}.{tb.name}")


def connect_bus(system, a: str, b: str, *more: str) -> list[tuple[str, str]]:
    """Connect LS-BUS terminals transceiver-wise; returns the (terminal, terminal) pairs made.

    ``connect_bus(s, "enc", "odo")``: direct topology, two nodes (a terminal is 'inst' when the
    instance has one network terminal, else 'inst.Terminal'). ``connect_bus(s, "bus", "enc",
    "odo", ...)`` where 'bus' is a bus simulation FMU: each node to the next free terminal of
    the bus (or name them, 'bus.Node1'). A direct connection of more than two nodes is refused
    (the standard limits direct Low-Cut communication to two FMUs).
    """
    from .system import SystemDefinitionError
    used = _used_terminals(system)
    inst_a = a.split(".", 1)[0]
    pa = ports_of(system.instances[inst_a].component) if inst_a in system.instances else None
    if more and not (pa is not None and pa.bus_simulation):
        raise SystemDefinitionError(f"connect_bus({a!r}, {b!r}, {', '.join(map(repr, more))}): a direct Low-Cut "
                                    f"connection joins exactly two FMUs; put a bus simulation FMU first "
                                    f"to connect more nodes")
    pairs = []
    if pa is not None and pa.bus_simulation and "." not in a:
        for node in (b,) + more:
            ni, nt = _terminal(system, node, used)
            bi, bt = _terminal(system, a, used)
            used |= {(bi, bt.name), (ni, nt.name)}
            pairs.append(_link(system, bi, bt, ni, nt))
        return pairs
    if more:
        raise SystemDefinitionError(f"connect_bus: name the bus terminal of each node, or give the bus "
                                    f"instance {inst_a!r} without a terminal to fill its terminals in order")
    ia, ta = _terminal(system, a, used)
    used.add((ia, ta.name))
    ib, tb = _terminal(system, b, used)
    return [_link(system, ia, ta, ib, tb)]


def check_event_connection(system, src: str, dst: str, vs, vd) -> None:
    """Refuse a Clock/Binary connection the standard does not allow (one-line reason)."""
    from .system import SystemDefinitionError
    what = f"connection {src} -> {dst}"
    if vs.type != vd.type:
        raise SystemDefinitionError(f"{what}: a {vs.type} variable cannot feed a {vd.type} variable")
    si, sv = src.split(".", 1)
    di, dv = dst.split(".", 1)
    ps = ports_of(system.instances[si].component)
    pd = ports_of(system.instances[di].component)
    if ps is None or pd is None:
        raise SystemDefinitionError(f"{what}: {si if ps is None else di} does not describe its clocks and "
                                    f"Binary variables (no event_ports)")
    if vd.causality != "input":
        raise SystemDefinitionError(f"{what}: {dst} is a {vd.causality}, not an input")
    if vs.type == "Clock":
        cs = ps.clocks.get(sv)
        if cs is None or not (vs.causality == "output" or (vs.causality == "input" and cs.time_based)):
            raise SystemDefinitionError(f"{what}: the source clock must be an output clock or a time-based "
                                        f"input clock (an importer-provided clock source)")
        if sv not in ps.clocks or dv not in pd.clocks:
            raise SystemDefinitionError(f"{what}: clock not found in the modelDescription")
    else:
        if vs.causality != "output":
            raise SystemDefinitionError(f"{what}: {src} is a {vs.causality}, not an output")
        bs, bd = ps.binaries.get(sv), pd.binaries.get(dv)
        if bs is not None and bd is not None and mime_base(bs.mime_type) != mime_base(bd.mime_type):
            raise SystemDefinitionError(f"{what}: MIME type {bs.mime_type!r} does not match {bd.mime_type!r}")


# -- Python components with clocks and Binary variables ----------------------------------------------
class EventComponent(Component):
    """Base of a Python component with Clocks and Binary variables (event mode like an FMU).

    Subclasses fill ``event_ports`` and ``variables`` (types 'Clock'/'Binary' for those) and
    implement do_step (setting ``event_needed``), ``on_event(t, rx)`` and ``tx(clock)``.
    """

    event_ports: Ports = Ports()
    event_needed = False

    def setup(self, start_time, stop_time=None):
        self._rx: dict[str, bytes] = {}
        self._active: set[str] = set()
        self._raised: set[str] = set()
        self.time = start_time

    def enter_event_mode(self, t=float("nan")):
        pass

    def enter_step_mode(self, t=float("nan")):
        self._raised.clear()

    def set_clock(self, n, t=float("nan")):
        self._active.add(n)

    def set_binary(self, n, data, t=float("nan")):
        self._rx[n] = bytes(data)

    def get_clock(self, n, t=float("nan")) -> bool:
        if n in self._raised:
            self._raised.discard(n)
            return True
        return False

    def get_interval(self, n, t=float("nan")):
        return 0, 0.0

    def get_binary(self, n, t=float("nan")) -> bytes:
        return self.tx(n)

    def update_discrete_states(self, t=float("nan")):
        rx = {n: d for n, d in self._rx.items()
              if any(c in self._active for c in self.event_ports.binaries[n].clocks)}
        self._rx.clear()
        self._active.clear()
        need = self.on_event(self.time, rx)
        return bool(need), False, None

    def raise_clock(self, n):
        """Make output clock n active at the current event (read by the master's getClock)."""
        self._raised.add(n)

    def on_event(self, t, rx: dict) -> bool:
        """rx: Binary input name -> bytes received at this event; return True for another iteration."""
        return False

    def tx(self, n) -> bytes:
        return b""


# -- the event-driven run ------------------------------------------------------------------------------
def _eps(t):
    return 1e-12 * max(1.0, abs(t))


class EventNet:
    """The networked instances of a built system and their Clock/Binary connections."""

    def __init__(self, system, event_connections):
        from .system import SystemDefinitionError
        self.system = system
        self.connections = list(event_connections)
        names = []
        for src, dst in self.connections:
            for r in (src, dst):
                n = r.split(".", 1)[0]
                if n not in names:
                    names.append(n)
        self.members = [n for n in system.instances if n in names]
        for n in self.members:
            c = system.instances[n].component
            if system.instances[n].rate != 1:
                raise SystemDefinitionError(f"instance {n!r} has clock/Binary connections and steps between "
                                            f"bus communication points: its rate must be 1, got "
                                            f"{system.instances[n].rate}")
            md = getattr(c, "md", None)
            if md is not None:
                cs = md.coSimulation
                if int(str(md.fmiVersion).split(".")[0]) != 3 or not getattr(cs, "hasEventMode", False):
                    raise SystemDefinitionError(f"instance {n!r} has clock/Binary connections but is not an FMI 3 "
                                                f"co-simulation FMU with hasEventMode=\"true\"")
                c.event_mode = True
        self.clock_to = {}  # source clock ref -> [destination clock refs]
        self.data_to = {}  # source Binary ref -> [destination Binary refs]
        for src, dst in self.connections:
            v = system.variable(src)
            (self.clock_to if v.type == "Clock" else self.data_to).setdefault(src, []).append(dst)
        self.ports = {n: ports_of(system.instances[n].component) for n in self.members}
        # Binary outputs by the clock (ref) that clocks them
        self.clocked = {}
        for src in self.data_to:
            i, v = src.split(".", 1)
            for ck in self.ports[i].binaries[v].clocks:
                self.clocked.setdefault(f"{i}.{ck}", []).append(src)
        self.output_clocks = [f"{n}.{c}" for n in self.members for c, ck in self.ports[n].clocks.items()
                              if ck.causality == "output"]
        self.timed = [f"{n}.{c}" for n in self.members for c, ck in self.ports[n].clocks.items()
                      if ck.causality == "input" and ck.time_based]
        self.fixed_step = [n for n in self.members
                           if getattr(getattr(system.instances[n].component, "md", None), "coSimulation", None)
                           is not None and not system.instances[n].component.md.coSimulation.
                           canHandleVariableCommunicationStepSize]
        self.flags: list[str] = []  # what may make the result wrong
        self.trace: list[tuple[float, str, str, bytes]] = []  # (t [s], source, destination, operations)
        self.events = 0
        self.iterations = 0

    # schedule: clock ref -> next tick time [s]; instance -> next event time [s]
    def start(self, comps, t0):
        self.comps = comps
        self.ticks: dict[str, float] = {}
        self.interval: dict[str, float] = {}
        self.next_event: dict[str, float] = {}
        for ref in self.timed:
            i, c = ref.split(".", 1)
            ck = self.ports[i].clocks[c]
            if ck.interval_variability == "constant" and ck.interval:
                self.interval[ref] = ck.interval
                self.ticks[ref] = t0 + ck.shift  # FMI 3: ticks at shiftDecimal (default 0) + k intervalDecimal
        self._event(t0, initial=True)

    def next_time(self):
        return min(list(self.ticks.values()) + list(self.next_event.values()), default=math.inf)

    def advance(self, t, tend):
        """Step the members from t to tend [s], handling every event on the way; returns True
        if an event is due at tend itself: the caller exchanges the values of tend first (in
        Event Mode the inputs are those at the event time) and then calls ``event(tend)``."""
        tc = t
        while True:
            tn = self.next_time()
            if tn > tend - _eps(tend):
                tn = tend
            needs = False
            if tn > tc + _eps(tc):
                if self.fixed_step and (abs(tc - t) > _eps(t) or abs(tn - tend) > _eps(tend)):
                    for n in self.fixed_step:
                        self.flags.append(f"instance {n!r} declares canHandleVariableCommunicationStepSize=false "
                                          f"but a bus event at t = {tn if tn < tend else tc:.9g} s split its "
                                          f"step [{t:.9g}, {tend:.9g}] s")
                    self.fixed_step = []
                for n in self.members:
                    c = self.comps[n]
                    try:
                        c.do_step(tc, tn - tc)
                    except StepFailed:
                        raise
                    except Exception as e:
                        raise StepFailed(n, tc, f"{type(e).__name__}: {e}", c.log()) from e
                    needs = needs or bool(getattr(c, "event_needed", False))
                tc = tn
            due = needs or self.next_time() <= tc + _eps(tc)
            if tc >= tend - _eps(tend):
                return due
            if due:
                self._event(tc)

    def event(self, t):
        self._event(t)

    def _event(self, t, initial=False):
        comps = self.comps
        self.events += 1
        if not initial:
            for n in self.members:
                comps[n].enter_event_mode(t)
        pending: list[tuple[str, bytes | None]] = []  # deliveries for the next iteration
        for it in range(MAX_ITERATIONS):
            self.iterations += 1
            active = []
            for ref, tt in list(self.ticks.items()):
                if tt <= t + _eps(t):
                    active.append(ref)
                    del self.ticks[ref]
                    if ref in self.interval and self.ports[ref.split(".", 1)[0]].clocks[
                            ref.split(".", 1)[1]].interval_variability in ("constant", "fixed", "tunable"):
                        self.ticks[ref] = tt + self.interval[ref]
            for n in list(self.next_event):
                if self.next_event[n] <= t + _eps(t):
                    del self.next_event[n]
            for ref in self.output_clocks:
                i, c = ref.split(".", 1)
                if comps[i].get_clock(c, t):
                    active.append(ref)
            for ref in active:
                i, c = ref.split(".", 1)
                if self.ports[i].clocks[c].causality == "input":
                    comps[i].set_clock(c, t)
            read = set()  # instances whose importer-clocked outputs were read in this iteration
            for dst, data in pending:
                self._set(dst, data, t)
            pending = []
            # outputs of FMU-raised (output) clocks were computed in the step: read them all
            # first; then the outputs of importer-ticked input clocks, an instance's only after
            # what reaches it in this iteration was set (else that waits for the next iteration)
            first = [r for r in active if r in self.output_clocks]
            second = [r for r in active if r not in self.output_clocks]
            got = [(ref, src, comps[src.split(".", 1)[0]].get_binary(src.split(".", 1)[1], t))
                   for ref in first for src in self.clocked.get(ref, [])]
            for ref, src, data in got:
                for dst in self.data_to[src]:
                    self.trace.append((t, src, dst, data))
                    self._set(dst, data, t)
            for ref in first:
                for dst in self.clock_to.get(ref, []):
                    self._set(dst, None, t)
            feeds = {}
            for ref in second:
                for src in self.clocked.get(ref, []):
                    for dst in self.data_to[src]:
                        feeds.setdefault(dst.split(".", 1)[0], set()).add(src.split(".", 1)[0])
            for ref in self._ordered(second, feeds):
                srcs = self.clocked.get(ref, [])
                for src in srcs:
                    i, v = src.split(".", 1)
                    data = comps[i].get_binary(v, t)
                    read.add(i)
                    for dst in self.data_to[src]:
                        self.trace.append((t, src, dst, data))
                        if dst.split(".", 1)[0] in read:
                            pending.append((dst, data))
                        else:
                            self._set(dst, data, t)
                for dst in self.clock_to.get(ref, []):
                    if dst.split(".", 1)[0] in read:
                        pending.append((dst, None))
                    else:
                        self._set(dst, None, t)
            need = False
            for n in self.members:
                upd, term, nxt = comps[n].update_discrete_states(t)
                if term:
                    raise StepFailed(n, t, "the FMU asked to terminate the simulation (updateDiscreteStates)",
                                     comps[n].log())
                if nxt is not None:
                    if not nxt >= t - _eps(t):
                        raise StepFailed(n, t, f"updateDiscreteStates gave nextEventTime {nxt!r} s, before "
                                         f"the current time", comps[n].log())
                    self.next_event[n] = nxt
                need = need or upd
            for ref in self.timed:
                i, c = ref.split(".", 1)
                ck = self.ports[i].clocks[c]
                if ck.interval_variability == "constant" or (not initial and ck.interval_variability == "fixed"):
                    continue
                q, iv = comps[i].get_interval(c, t)
                if q == 2 or (q == 1 and initial and ck.interval_variability in ("fixed", "tunable")):
                    if not (iv >= 0 and math.isfinite(iv)):
                        raise StepFailed(i, t, f"getIntervalDecimal({c}) gave {iv!r} s (expected a finite "
                                         f"interval >= 0)", comps[i].log())
                    self.interval[ref] = iv
                    if ck.interval_variability in ("countdown", "changing"):
                        self.ticks[ref] = t + iv
                    elif ref not in self.ticks:  # periodic: from shiftDecimal (modelDescription, default 0)
                        self.ticks[ref] = t + (ck.shift if initial else iv)
            due = any(tt <= t + _eps(t) for tt in self.ticks.values())
            if not (need or pending or due):
                break
        else:
            raise StepFailed(self.members[0], t, f"event at t = {t:.9g} s did not settle within "
                             f"{MAX_ITERATIONS} super-dense iterations")
        for n in self.members:
            comps[n].enter_step_mode(t)

    def _set(self, dst, data, t):
        i, v = dst.split(".", 1)
        c = self.comps[i]
        if data is None:
            c.set_clock(v, t)
        else:
            c.set_binary(v, data, t)

    @staticmethod
    def _ordered(refs, feeds):
        """refs (clock refs) so that an instance fed by another one in refs is read after it
        (Kahn's order; a cycle is cut at the first remaining ref)."""
        inst = {r: r.split(".", 1)[0] for r in refs}
        out, todo = [], list(refs)
        while todo:
            ready = [r for r in todo if not any(inst[o] != inst[r] and inst[o] in feeds.get(inst[r], ())
                                                for o in todo)]
            pick = (ready or todo)[0]
            todo.remove(pick)
            out.append(pick)
        return out


def _event_at(net, plan, t):
    """An event at a communication point: the networked instances get the values of t (their
    inputs are set in Event Mode), handle the event, and publish what it changed."""
    for m in net.members:
        plan[m][2]()
    net.event(t)
    for m in net.members:
        plan[m][4]()


def run_loop(sim, comps, z, recorder, rec_idx, result, t0, h, n_steps, realtime, rt_factor, every):
    """The stepping loop of a system with an EventNet (Simulation._loop for LS-BUS systems).

    Per base step [t, t + h]: float inputs are pulled, instances outside the net step h (at
    their rate), the net advances through its events, outputs are pushed; Gauss–Seidel runs the
    net as one block at the place of its first member.
    """
    import time as _time
    import numpy as np
    net = sim.net
    flat = [m for g in sim._steps for m in g]
    u_bufs = {m[4]: np.empty(len(m[2])) for m in flat}
    sim._entries = {}
    plan = {m[4]: (m[1], m[1] * h) + sim._exchange(m, z, u_bufs) for m in flat}
    members = set(net.members)
    order = [m[4] for m in flat]
    jacobi = sim.algorithm == "jacobi"
    # Gauss–Seidel: the networked instances step as one block (None), after the last instance
    # outside it that feeds it (else at the place of its first member)
    feeders = {src.split(".", 1)[0] for src, dst in sim.system.value_connections()
               if dst.split(".", 1)[0] in members and src.split(".", 1)[0] not in members}
    gs_order = [n for n in order if n not in members]
    at = max((gs_order.index(n) + 1 for n in feeders), default=None)
    if at is None:
        first = next(i for i, n in enumerate(order) if n in members)
        at = sum(1 for n in order[:first] if n not in members)
    gs_order.insert(at, None)
    rbuf, chunk = recorder.buf, recorder.chunk
    i = recorder.i
    wall0 = _time.perf_counter()
    misses, late_max = 0, 0.0
    for k in range(n_steps):
        t, tend = t0 + k * h, t0 + (k + 1) * h
        if jacobi:
            for n in order:
                if k % plan[n][0] == 0:
                    plan[n][2]()
            for n in order:
                r, rh, pull, step, push = plan[n]
                if n not in members and k % r == 0:
                    step(t, rh)
            at_end = net.advance(t, tend)
            for n in order:
                if (k + 1) % plan[n][0] == 0:
                    plan[n][4]()
            if at_end:
                _event_at(net, plan, tend)
        else:
            for n in gs_order:
                if n is None:
                    for m in net.members:
                        plan[m][2]()
                    at_end = net.advance(t, tend)
                    for m in net.members:
                        plan[m][4]()
                    if at_end:
                        _event_at(net, plan, tend)
                    continue
                r, rh, pull, step, push = plan[n]
                if k % r == 0:
                    pull()
                    step(t, rh)
                if (k + 1) % r == 0:
                    push()
        if (k + 1) % every == 0 or k + 1 == n_steps:
            rbuf[i, 1:] = z[rec_idx]
            rbuf[i, 0] = tend
            i += 1
            if i == chunk:
                recorder.i = i
                recorder.flush()
                i = 0
            recorder.i = i
        if realtime:
            misses, late_max = pace(wall0, k, h, rt_factor, misses, late_max)
    result.wall_time = _time.perf_counter() - wall0
    result.flags += net.flags
    if realtime:
        result.realtime = {"steps": n_steps, "deadline_misses": misses, "max_lateness_s": late_max}
