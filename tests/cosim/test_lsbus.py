"""co_sim hosting FMI-LS-BUS CAN FMUs: clocks, Binary variables, event mode, bus topologies, SSP.

The FMUs are the LS-BUS examples' own (modelica/fmi-ls-bus-examples: can-node-triggered-output,
can-bus-simulation), built from the fetched sources (tests/cosim/lsbus_examples.py). The bus
operations are parsed here with ctypes structures written from fmi3LsBusCan.h (pack(1)), not
with co_sim.lsbus; the expected frames and times follow the examples' App.c.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from co_sim.component import Component, Variable
from co_sim.lsbus import Binary, Clock, EventComponent, Ports, Terminal
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import System, SystemDefinitionError

import lsbus_examples

ROOT = Path(__file__).resolve().parents[2]


# -- an independent reader of the bus operations (fmi3LsBus.h / fmi3LsBusCan.h, #pragma pack(1)) --
class Header(ctypes.LittleEndianStructure):
    _pack_ = 1
    _fields_ = [("opCode", ctypes.c_uint32), ("length", ctypes.c_uint32)]


class CanTransmit(ctypes.LittleEndianStructure):
    _pack_ = 1
    _fields_ = [("header", Header), ("id", ctypes.c_uint32), ("ide", ctypes.c_uint8), ("rtr", ctypes.c_uint8),
                ("dataLength", ctypes.c_uint16)]


class Confirm(ctypes.LittleEndianStructure):
    _pack_ = 1
    _fields_ = [("header", Header), ("id", ctypes.c_uint32)]


class Configuration(ctypes.LittleEndianStructure):
    _pack_ = 1
    _fields_ = [("header", Header), ("parameterType", ctypes.c_uint8), ("baudrate", ctypes.c_uint32)]


def read_ops(buf: bytes) -> list[tuple]:
    """('T', id, data) / ('C', id) / ('cfg', type, value) per operation, in order."""
    out, pos = [], 0
    assert ctypes.sizeof(CanTransmit) == 16 and ctypes.sizeof(Confirm) == 12  # the header's static_asserts
    while pos < len(buf):
        h = Header.from_buffer_copy(buf, pos)
        assert h.length >= 8 and pos + h.length <= len(buf), f"operation at {pos} overruns the buffer"
        if h.opCode == 0x10:
            op = CanTransmit.from_buffer_copy(buf, pos)
            assert h.length == 16 + op.dataLength
            out.append(("T", op.id, bytes(buf[pos + 16:pos + 16 + op.dataLength])))
        elif h.opCode == 0x20:
            out.append(("C", Confirm.from_buffer_copy(buf, pos).id))
        elif h.opCode == 0x40:
            raw = bytes(buf[pos:pos + h.length]) + bytes(16)
            op = Configuration.from_buffer_copy(raw)
            out.append(("cfg", op.parameterType, op.baudrate if op.parameterType == 1 else raw[9]))
        else:
            out.append(("op", h.opCode))
        pos += h.length
    return out


# -- fixtures ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def examples():
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler (cc/gcc) to build the FMI-LS-BUS examples")
    return lsbus_examples.build(ROOT / "tmp" / "cache")


def transmit_times(h: float, stop: float) -> list[float]:
    """Grid times at which the example node sends (App.c: NextTransmitTime += 0.3 while <= target)."""
    out, nxt = [], 0.3
    for k in range(1, int(round(stop / h)) + 1):
        target = k * h
        if nxt <= target:
            out.append(target)
            while nxt <= target:
                nxt = nxt + 0.3
    return out


def trace_ops(result):
    return [(t, src, dst, read_ops(d)) for t, src, dst, d in result.bus_trace]


FRAME = ("T", 1, bytes([1, 2, 3, 4]))
CONFIG = [("cfg", 1, 100000), ("cfg", 4, 1)]  # App_Instantiate: baud rate, BUFFER_AND_RETRANSMIT


def test_examples_exchange_frames_through_their_bus_simulation(examples):
    s = System("ls")
    s.add_fmu("n1", examples["can-node-triggered-output"])
    s.add_fmu("n2", examples["can-node-triggered-output"])
    s.add_fmu("bus", examples["can-bus-simulation"])
    pairs = s.connect_bus("bus", "n1", "n2")
    assert pairs == [("bus.Node1", "n1.CanChannel"), ("bus.Node2", "n2.CanChannel")]
    sim = s.build()
    assert sim.kernel_reason and "Clock/Binary" in sim.kernel_reason
    h, stop = 1e-3, 1.0
    res = sim.run(stop=stop, step=h)
    assert sim.kernel_used is False
    got = trace_ops(res)
    # configuration at the initial event, both nodes
    assert [(t, src, ops) for t, src, dst, ops in got if t == 0.0] == [
        (0.0, "n1.CanChannel.Tx_Data", CONFIG), (0.0, "n2.CanChannel.Tx_Data", CONFIG)]
    frame_time = (44 + 4) / 100000  # the bus example's Tx clock interval: (44 + data bytes) bits / baud
    expected = []
    for T in transmit_times(h, stop):
        expected += [(T, "n1.CanChannel.Tx_Data", "bus.Node1.Rx_Data", [FRAME]),
                     (T, "n2.CanChannel.Tx_Data", "bus.Node2.Rx_Data", [FRAME]),
                     # equal ids: node 1 wins arbitration (App_GetNextFrame takes the first lowest id)
                     (T + frame_time, "bus.Node1.Tx_Data", "n1.CanChannel.Rx_Data", [("C", 1)]),
                     (T + frame_time, "bus.Node2.Tx_Data", "n2.CanChannel.Rx_Data", [FRAME]),
                     (T + 2 * frame_time, "bus.Node1.Tx_Data", "n1.CanChannel.Rx_Data", [FRAME]),
                     (T + 2 * frame_time, "bus.Node2.Tx_Data", "n2.CanChannel.Rx_Data", [("C", 1)])]
    rest = [g for g in got if g[0] > 0.0]
    assert len(expected) == 18 and len(rest) == len(expected)
    for (t, src, dst, ops), (te, se, de, oe) in zip(rest, expected):
        assert (src, dst, ops) == (se, de, oe)
        assert t == pytest.approx(te, abs=1e-12)
    # each node's own log says it parsed the frame the bus delivered
    assert s.instances["n2"].component.log().count("Received CAN frame with ID 1 and length 4") >= 1


def test_examples_direct_topology(examples):
    s = System("direct")
    s.add_fmu("a", examples["can-node-triggered-output"])
    s.add_fmu("b", examples["can-node-triggered-output"])
    s.connect_bus("a", "b")
    res = s.run(stop=0.7, step=1e-3)
    got = trace_ops(res)
    times = transmit_times(1e-3, 0.7)
    assert [(t, src, dst) for t, src, dst, ops in got if ops == [FRAME]] == [
        x for T in times for x in ((T, "a.CanChannel.Tx_Data", "b.CanChannel.Rx_Data"),
                                   (T, "b.CanChannel.Tx_Data", "a.CanChannel.Rx_Data"))]
    with pytest.raises(SystemDefinitionError, match="exactly two FMUs"):
        s2 = System("three")
        for n in "abc":
            s2.add_fmu(n, examples["can-node-triggered-output"])
        s2.connect_bus("a", "b", "c")


def test_bus_terminal_errors(examples):
    s = System("e")
    s.add_fmu("bus", examples["can-bus-simulation"])
    s.add_fmu("n1", examples["can-node-triggered-output"])
    with pytest.raises(SystemDefinitionError, match="no terminal 'Node3'.*Node1, Node2"):
        s.connect_bus("bus.Node3", "n1")
    s.connect(  "n1.CanChannel.Tx_Data", "bus.Node1.Rx_Clock")
    with pytest.raises(SystemDefinitionError, match="Binary variable cannot feed a Clock"):
        s.check()


def test_ssp_round_trip_of_a_bus_system(examples, tmp_path):
    s = System("ls")
    s.add_fmu("n1", examples["can-node-triggered-output"])
    s.add_fmu("n2", examples["can-node-triggered-output"])
    s.add_fmu("bus", examples["can-bus-simulation"])
    s.connect_bus("bus", "n1", "n2")
    ref = s.run(stop=0.4, step=1e-3)
    p = export_ssp(s, tmp_path / "ls.ssp", step=1e-3, stop=0.4)
    import zipfile
    ssd = zipfile.ZipFile(p).read("SystemStructure.ssd").decode()
    assert 'mime-type="application/org.fmi-standard.fmi-ls-bus.can' in ssd and "cosim:Clock" in ssd
    with import_ssp(p) as ss:
        assert sorted(ss.system.connections) == sorted(s.connections)
        res = ss.system.run(stop=0.4, step=1e-3)
    assert [(t, a, b, bytes(d)) for t, a, b, d in res.bus_trace] == \
        [(t, a, b, bytes(d)) for t, a, b, d in ref.bus_trace]


# -- time-based clocks with a Python event component ------------------------------------------------------
class Ticker(EventComponent):
    """A node whose Tx clock is a time-based input clock of constant interval 2.5 ms: at each
    tick it sends a Transmit with a 1-byte counter; it counts what it receives."""

    def __init__(self, name, interval=2.5e-3):
        self.name = name
        self.event_ports = Ports(
            clocks={"Tx_Clock": Clock("Tx_Clock", "input", "constant", interval),
                    "Rx_Clock": Clock("Rx_Clock", "input", "triggered")},
            binaries={"Tx_Data": Binary("Tx_Data", "output", ("Tx_Clock",), "application/org.fmi-standard.fmi-ls-bus.can"),
                      "Rx_Data": Binary("Rx_Data", "input", ("Rx_Clock",), "application/org.fmi-standard.fmi-ls-bus.can")},
            terminals={"Can": Terminal("Can", "org.fmi-ls-bus.network-terminal",
                                       {"Tx_Data": "Tx_Data", "Tx_Clock": "Tx_Clock", "Rx_Data": "Rx_Data",
                                        "Rx_Clock": "Rx_Clock"})})
        self.variables = {"Tx_Clock": Variable("Tx_Clock", "input", "Clock"),
                          "Rx_Clock": Variable("Rx_Clock", "input", "Clock"),
                          "Tx_Data": Variable("Tx_Data", "output", "Binary"),
                          "Rx_Data": Variable("Rx_Data", "input", "Binary"),
                          "received": Variable("received", "output", "Integer")}

    def setup(self, start_time, stop_time=None):
        super().setup(start_time, stop_time)
        self.sent, self.got = 0, []

    def do_step(self, t, h):
        self.time = t + h
        self.set_output("received", len(self.got))

    def tx(self, n):
        from co_sim.lsbus import can_transmit
        self.sent += 1
        return can_transmit(0x100, bytes([self.sent % 256]))

    def on_event(self, t, rx):
        for d in rx.values():
            self.got += [(t, op) for op in read_ops(d)]
        self.set_output("received", len(self.got))
        return False


def test_time_based_clock_ticks_and_python_components():
    s = System("py")
    a, b = Ticker("a"), Ticker("b", interval=4e-3)
    s.add_component(a)
    s.add_component(b)
    s.connect_bus("a", "b")
    s.build()
    res = s.run(stop=0.02, step=1e-3)
    # a ticks every 2.5 ms (off the 1 ms grid), b every 4 ms, both from t = 0 (shiftDecimal 0);
    # each frame reaches the other at its tick
    ta = [t for t, op in b.got]
    assert ta == pytest.approx([2.5e-3 * k for k in range(0, 9)], abs=1e-12)
    assert [op for t, op in b.got] == [("T", 0x100, bytes([k])) for k in range(1, 10)]
    assert [t for t, op in a.got] == pytest.approx([4e-3 * k for k in range(0, 6)], abs=1e-12)
    assert res["b.received"][-1] == 9 and res["a.received"][-1] == 6


def test_co_sim_operations_match_the_header_layout():
    from co_sim.lsbus import can_confirm, can_transmit, parse_can
    buf = can_transmit(0x7FF, b"\x10\x20\x30") + can_confirm(0x42) + can_transmit(0x1FFFFFFF, b"", ide=True)
    assert read_ops(buf) == [("T", 0x7FF, b"\x10\x20\x30"), ("C", 0x42), ("T", 0x1FFFFFFF, b"")]
    assert [op["id"] for op in parse_can(buf)] == [0x7FF, 0x42, 0x1FFFFFFF]
    with pytest.raises(ValueError, match="at byte 19: length 12 does not fit the 11 bytes left"):
        parse_can(buf[:30])


def test_a_networked_instance_must_step_at_rate_1():
    s = System("rate")
    s.add_component(Ticker("a"), rate=2)
    s.add_component(Ticker("b"))
    s.connect_bus("a", "b")
    with pytest.raises(SystemDefinitionError, match="instance 'a' has clock/Binary connections.*rate must be 1, got 2"):
        s.build()


class TimeSource(Component):
    """A plain co_sim component: y = t at the end of each step [s]."""
    name = "src"
    variables = {"y": Variable("y", "output", "Real", "s", depends_on=())}

    def do_step(self, t, h):
        self.set_output("y", t + h)


class Sampler(Ticker):
    """Sends its Real input u (float64) at each tick of its time-based clock."""

    def __init__(self, name, interval):
        super().__init__(name, interval)
        self.variables = {**self.variables, "u": Variable("u", "input", "Real", "s")}

    def tx(self, n):
        import struct
        from co_sim.lsbus import can_transmit
        return can_transmit(0x200, struct.pack("<d", self.input("u")))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_an_event_at_a_communication_point_sees_the_inputs_of_that_time(algorithm):
    import struct
    s = System("sample")
    s.add_component(TimeSource())
    a, b = Sampler("a", 2e-3), Ticker("b", interval=1.0)
    s.add_component(a)
    s.add_component(b)
    s.connect("src.y", "a.u")
    s.connect_bus("a", "b")
    s.run(stop=0.01, step=1e-3, algorithm=algorithm)
    got = [(t, struct.unpack("<d", op[2])[0]) for t, op in b.got]
    assert [t for t, _ in got] == pytest.approx([2e-3 * k for k in range(0, 6)], abs=1e-12)
    assert [u for _, u in got] == pytest.approx([t for t, _ in got], abs=1e-12)


# -- our LS-BUS FMUs (lsfmu16: WheelEncoderCan, CanBus, DiffDriveOdometryCan) ------------------------------
@pytest.fixture(scope="module")
def ours():
    from wmr_fmu.native import build
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler to build the native FMUs")
    out = build.DIST.parent / "native-lsbus-linux64" / "fmi3"
    return {n: build.build_one(n, 3, out=out, platforms="linux64")
            for n in ("WheelEncoderCan", "CanBus", "DiffDriveOdometryCan", "WheelEncoder", "DiffDriveOdometry")}


def wheel_angles(t):
    """Wheel angles [rad] of a turning robot (the right 16-bit counter wraps after ~2.5 s)."""
    return 40.0 * t + 3.0 * math.sin(2.0 * t), 62.0 * t + 0.1 * t * t


class Wheels(Component):
    """theta_L, theta_R = wheel_angles(t + h) at the end of each step [t, t + h]; with lag,
    wheel_angles(t) (the value one step old)."""

    name = "wheels"
    variables = {"theta_L": Variable("theta_L", "output", "Real", "rad", depends_on=()),
                 "theta_R": Variable("theta_R", "output", "Real", "rad", depends_on=())}

    def __init__(self, lag=False):
        self.lag = lag

    def do_step(self, t, h):
        a, b = wheel_angles(t if self.lag else t + h)
        self.set_output("theta_L", a)
        self.set_output("theta_R", b)


POSE = ("x", "y", "phi", "v", "omega", "var_x", "var_y", "var_phi")  # odometry_outputs of both FMUs


def same(got, want, name):
    """Pose and variances bit for bit; the rates v, omega divide by the time between two frames as the
    node sees it (event times), the reference by its step: equal up to that rounding (a few ulp)."""
    if name in ("v", "omega"):
        np.testing.assert_allclose(got, want, rtol=4e-15, atol=0, err_msg=name)
    else:
        np.testing.assert_array_equal(got, want, err_msg=name)


def can_chain(ours, bus=True, **bus_params):
    s = System("can")
    s.add_component(Wheels())
    s.add_fmu("enc", ours["WheelEncoderCan"])
    s.add_fmu("odo", ours["DiffDriveOdometryCan"])
    s.connect("wheels.theta_L", "enc.theta_0")
    s.connect("wheels.theta_R", "enc.theta_1")
    if bus:
        s.add_fmu("bus", ours["CanBus"], parameters=bus_params)
        s.connect_bus("bus", "enc", "odo")
    else:
        s.connect_bus("enc", "odo")
    return s


def test_encoder_canbus_odometry_equals_the_non_can_odometry(ours):
    """WheelEncoderCan -> CanBus -> DiffDriveOdometryCan in co_sim gives the DiffDriveOdometry FMU's pose
    on WheelEncoder counts of the same wheel angles, sampled at the frame times (10 ms)."""
    T = 3.0
    s = can_chain(ours)
    s.record(*[f"odo.{n}" for n in POSE], "odo.accepted", "bus.frames_delivered", "bus.last_id")
    res = s.run(stop=T, step=1e-3, algorithm="gauss-seidel")
    ref = System("ref")
    ref.add_component(Wheels(lag=True))  # its step [t_j, t_j+1] integrates the counts of theta(t_j)
    ref.add_fmu("encL", ours["WheelEncoder"])
    ref.add_fmu("encR", ours["WheelEncoder"])
    ref.add_fmu("odo", ours["DiffDriveOdometry"])
    ref.connect("wheels.theta_L", "encL.theta")
    ref.connect("wheels.theta_R", "encR.theta")
    ref.connect("encL.count", "odo.count_L")
    ref.connect("encR.count", "odo.count_R")
    ref.record(*[f"odo.{n}" for n in POSE])
    want = ref.run(stop=T, step=0.01, algorithm="gauss-seidel")
    # the frame of t_j (counts of theta(t_j)) reaches the odometry 0.27 ms later (135 bits at 500 kbit/s):
    # CAN row t_j + 1 ms holds what the reference has after its step [t_j, t_j+1]
    n = int(round(T / 0.01))
    assert res["odo.accepted"][-1] == n  # frames of 0, 10 ms, ..., 2.99 s; the one of 3 s arrives after the stop
    for name in POSE:
        same(res[f"odo.{name}"][1::10][:n], want[f"odo.{name}"][1:n + 1], name)
    assert abs(want["odo.phi"][-1]) > 0.5 and want["odo.x"][-1] != 0.0


def test_encoder_direct_to_odometry_equals_the_bus_run(ours):
    res_d = can_chain(ours, bus=False).run(stop=0.5, step=1e-3, algorithm="gauss-seidel")
    res_b = can_chain(ours).run(stop=0.5, step=1e-3, algorithm="gauss-seidel")
    for name in POSE:
        # direct: delivered at the frame time itself (row t_j); via the bus 0.27 ms later (row t_j + 1 ms)
        same(res_b[f"odo.{name}"][1:], res_d[f"odo.{name}"][:-1], name)
    assert res_d["odo.x"][-1] != 0.0


def test_the_reference_lsbus_ssp(tmp_path):
    """examples/lsbus_reference.ssp (examples/make_lsbus_ssp.py): the demo robot with its encoder and
    odometry on CanBus. The CAN odometry is the plain one on the same wheels, shifted by the frame
    delivery (one 10 ms row) and by the first 10 ms interval that the plain odometry never sees (it
    latches its first reading after its first step, the CAN node the frame of t = 0)."""
    ssp = ROOT / "examples" / "lsbus_reference.ssp"
    with import_ssp(ssp) as ss:
        assert (ss.step, ss.algorithm) == (0.01, "gauss-seidel")
        assert len(ss.system.event_connections()) == 8
        s = ss.system
        s.record("odo.x", "odo.y", "odo.phi", "odo_ref.x", "odo_ref.y", "odo_ref.phi", "odo.accepted",
                 "odo.counter_gap", "enc.frames_sent", "bus.frames_delivered")
        res = s.run(2.0, ss.step, algorithm=ss.algorithm)
    assert res["odo.accepted"][-1] == 200 and res["odo.counter_gap"][-1] == 0
    assert res["enc.frames_sent"][-1] == 201
    for n in ("phi",):
        d = res[f"odo.{n}"][2:] - res[f"odo_ref.{n}"][1:-1]
        assert d[0] == res["odo.phi"][2]  # the first interval, integrated by the CAN node only
        np.testing.assert_allclose(d, d[0], rtol=0, atol=1e-12)
    assert abs(res["odo.phi"][-1]) > 0.5


def test_a_failed_run_keeps_the_bus_operations_so_far():
    from co_sim.component import StepFailed

    class Breaks(Ticker):
        def on_event(self, t, rx):
            if t > 4e-3:
                raise StepFailed(self.name, t, "refuses the frame")
            return super().on_event(t, rx)

    s = System("fail")
    s.add_component(Ticker("a", interval=2e-3))
    s.add_component(Breaks("b", interval=1.0))
    s.connect_bus("a", "b")
    with pytest.raises(StepFailed, match="instance 'b' failed its step at t = 0.006 s: refuses the frame") as e:
        s.run(stop=0.01, step=1e-3)
    kept = [(round(t, 9), src) for t, src, dst, d in e.value.result.bus_trace if src == "a.Tx_Data"]
    assert kept == [(0.0, "a.Tx_Data"), (0.002, "a.Tx_Data"), (0.004, "a.Tx_Data"), (0.006, "a.Tx_Data")]


def test_dropped_frames_keep_the_distance_and_are_counted(ours):
    """CanBus drop_rate: the odometry integrates cumulative counts, so after the next frame that gets
    through its wheel travel equals the clean run's; its counter_gap counts the frames the bus dropped."""
    rec = ("odo.distance_0", "odo.distance_1", "odo.accepted", "odo.counter_gap", "bus.frames_dropped")
    clean = can_chain(ours)
    clean.record(*rec)
    a = clean.run(stop=1.0, step=1e-3, algorithm="gauss-seidel")
    lossy = can_chain(ours, drop_rate=0.2, seed=7)
    lossy.record(*rec)
    b = lossy.run(stop=1.0, step=1e-3, algorithm="gauss-seidel")
    dropped = int(b["bus.frames_dropped"][-1])
    assert dropped > 5
    # the encoder's frames dropped: the odometry's 100 minus what it accepted (pose frames may be dropped too)
    lost = 100 - int(b["odo.accepted"][-1])
    assert 0 < lost <= dropped and b["odo.counter_gap"][-1] == lost
    # rows just after a frame was accepted in the lossy run: the same travel as the clean run
    got = np.flatnonzero(np.diff(b["odo.accepted"]) > 0) + 1
    assert len(got) == 100 - lost
    for n in ("odo.distance_0", "odo.distance_1"):
        np.testing.assert_array_equal(b[n][got], a[n][got], err_msg=n)
    assert a["odo.distance_1"][-1] > 1.0
