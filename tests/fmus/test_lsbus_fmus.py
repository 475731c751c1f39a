"""The FMI-LS-BUS CAN FMUs (WheelEncoderCan, DiffDriveOdometryCan, MotorCommandCan, CanBus), driven
with fmpy's FMU3Slave directly: Binary + Clock variables, Event Mode in Co-Simulation.

The bus operations are read and written here by an independent codec built from the struct
layouts of the FMI-LS-BUS 1.0.0 headers (fmi3LsBus.h, fmi3LsBusCan.h: packed, little-endian),
frames are decoded with cantools from can_bridge/dbc/wmr.dbc and checksums computed with crccheck."""

from __future__ import annotations

import ctypes
import math
import struct
from pathlib import Path

import cantools
import pytest
from crccheck.crc import Crc8SaeJ1850
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference
from fmpy.validation import validate_fmu

from wmr_fmu.native import build

ROOT = Path(__file__).resolve().parents[2]
DBC = cantools.database.load_file(str(ROOT / "can_bridge" / "dbc" / "wmr.dbc"))
OUT = build.DIST.parent / "native-lsbus-linux64"
NAMES = ("WheelEncoderCan", "DiffDriveOdometryCan", "MecanumOdometryCan", "TrackedOdometryCan", "MotorCommandCan",
         "CanBus")

# --- FMI-LS-BUS 1.0.0 operations, from the header definitions (#pragma pack(1), little-endian) ---
OP_FORMAT_ERROR, OP_TRANSMIT, OP_CONFIRM, OP_ARB_LOST, OP_BUS_ERROR = 0x01, 0x10, 0x20, 0x30, 0x31
OP_CONFIG, OP_STATUS, OP_WAKEUP = 0x40, 0x41, 0x42
HEADER = struct.Struct("<II")               # fmi3LsBusOperationHeader: opCode, length
TRANSMIT = struct.Struct("<IIIBBH")         # + id, ide, rtr, dataLength, data[]
ID_ONLY = struct.Struct("<III")             # Confirm, Arbitration Lost: + id
BUS_ERROR = struct.Struct("<IIIBBB")        # + id, errorCode, errorFlag, isSender
CONFIG_BEHAVIOR = struct.Struct("<IIBB")    # + parameterType 4, arbitrationLostBehavior
FORMAT_ERROR = struct.Struct("<IIH")        # + dataLength, data[]


def transmit(can_id, data, ide=0, rtr=0):
    return TRANSMIT.pack(OP_TRANSMIT, TRANSMIT.size + len(data), can_id, ide, rtr, len(data)) + bytes(data)


def parse_ops(buf: bytes):
    """[(name, fields)] of a Tx_Data/Rx_Data buffer; AssertionError on any framing error."""
    out, pos = [], 0
    while pos < len(buf):
        code, length = HEADER.unpack_from(buf, pos)
        assert length >= HEADER.size and pos + length <= len(buf), (pos, length, len(buf))
        op = buf[pos:pos + length]
        if code == OP_TRANSMIT:
            _, _, i, ide, rtr, n = TRANSMIT.unpack_from(op)
            assert length == TRANSMIT.size + n
            out.append(("Transmit", dict(id=i, ide=ide, rtr=rtr, data=op[TRANSMIT.size:])))
        elif code in (OP_CONFIRM, OP_ARB_LOST):
            assert length == ID_ONLY.size
            out.append(("Confirm" if code == OP_CONFIRM else "ArbitrationLost", dict(id=ID_ONLY.unpack(op)[2])))
        elif code == OP_BUS_ERROR:
            assert length == BUS_ERROR.size
            _, _, i, ec, ef, snd = BUS_ERROR.unpack(op)
            out.append(("BusError", dict(id=i, errorCode=ec, errorFlag=ef, isSender=snd)))
        elif code == OP_FORMAT_ERROR:
            _, _, n = FORMAT_ERROR.unpack_from(op)
            assert length == FORMAT_ERROR.size + n
            out.append(("FormatError", dict(data=op[FORMAT_ERROR.size:])))
        else:
            out.append((f"op{code:#x}", dict(raw=op)))
        pos += length
    return out


def crc_ok(can_id, data):
    """The wmr.dbc checksum, recomputed with crccheck: CRC-8/SAE-J1850 of bytes 1..7 + id (LE)."""
    return data[0] == Crc8SaeJ1850.calc(bytes(data[1:]) + (can_id & 0xFFFF).to_bytes(2, "little"))


def frame_bits(n):
    """Worst-case bit-stuffed classic CAN frame, 11-bit id, n data bytes."""
    return 8 * n + 47 + (34 + 8 * n - 1) // 4


# --- building and driving ------------------------------------------------------------------

@pytest.fixture(scope="module")
def fmus():
    return {n: build.build_one(n, 3, out=OUT / "fmi3", platforms="linux64") for n in NAMES
            if n in build.lsbus_names()}


class Fmu:
    """One FMU3Slave in Event-Mode Co-Simulation, variables by name, log messages kept."""

    def __init__(self, path, name, params=None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.log = []

        def log(env, status, category, message):
            self.log.append((status, message.decode()))
        self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=_unzip(path), modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.s.instantiate(eventModeUsed=True, logMessage=log)
        self.s.enterInitializationMode(startTime=0.0)
        for k, v in (params or {}).items():
            self.set(k, v)
        self.s.exitInitializationMode()   # -> Event Mode (eventModeUsed)
        self.s.updateDiscreteStates()
        self.s.enterStepMode()
        self.t = 0.0

    def set(self, name, value):
        t = self.var[name].type
        if t == "Float64":
            self.s.setFloat64([self.vr[name]], [float(value)])
        elif t == "Boolean":
            self.s.setBoolean([self.vr[name]], [bool(value)])
        else:
            self.s.setInt32([self.vr[name]], [int(value)])

    def get(self, name):
        t = self.var[name].type
        if t == "Float64":
            return self.s.getFloat64([self.vr[name]])[0]
        if t == "Boolean":
            return self.s.getBoolean([self.vr[name]])[0]
        return self.s.getInt32([self.vr[name]])[0]

    def tx(self, term):
        return self.s.getBinary([self.vr[f"{term}.Tx_Data"]])[0] or b""

    def rx(self, term, data):
        self.s.setClock([self.vr[f"{term}.Rx_Clock"]], [True])
        self.s.setBinary([self.vr[f"{term}.Rx_Data"]], [bytes(data)])

    def tick(self, term):
        self.s.setClock([self.vr[f"{term}.Tx_Clock"]], [True])

    def interval(self, term):
        vr = (fmi3ValueReference * 1)(self.vr[f"{term}.Tx_Clock"])
        iv, q = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)()
        self.s.getIntervalDecimal(vr, iv, q)
        return iv[0], q[0]

    def step_to(self, t):
        if t > self.t:
            self.s.doStep(self.t, t - self.t)
            self.t = t

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


_unzipped = {}


def _unzip(path):
    from fmpy import extract
    if path not in _unzipped:
        _unzipped[path] = extract(str(path))
    return _unzipped[path]


def theta(t):
    """Wheel angles [rad] of a turning robot (4 wheels: a mecanum crab-and-turn); the second 16-bit
    counter wraps after ~2.5 s."""
    return (40.0 * t + 3.0 * math.sin(2.0 * t), 62.0 * t + 0.1 * t * t, -30.0 * t + 2.0 * math.cos(3.0 * t),
            45.0 * t)


class Chain:
    """WheelEncoderCan -> [CanBus Node1/Node2] -> DiffDriveOdometryCan, events on a 1 ns grid.

    Without a bus the terminals are connected directly. Each event: due clocks set, wheel angles set,
    Tx_Data -> Rx_Data along the connections, updateDiscreteStates, countdown intervals read."""

    def __init__(self, fmus, bus_params=None, odo_params=None, with_bus=True, odo="DiffDriveOdometryCan", n_wheels=2):
        self.n = n_wheels
        self.enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": n_wheels})
        self.odo = Fmu(fmus[odo], "odo", odo_params)
        self.out = [n for n in ODO_OUT if n in self.odo.vr] + [f"distance_{i}" for i in range(n_wheels)]
        self.bus = Fmu(fmus["CanBus"], "bus", bus_params) if with_bus else None
        self.parts = [p for p in (self.enc, self.bus, self.odo) if p is not None]
        self.t_ns = 0
        self.bus_due = None
        self.rows = []        # (t, odo outputs) after each event where the odometry accepted a frame
        self.to_odo = []      # (t, ops) delivered to the odometry
        self.deliveries = []  # (t, id) frames the bus delivered (Transmit to a receiver)

    def event(self, t_ns):
        t = t_ns * 1e-9
        enc_due, odo_due = t_ns % 10_000_000 == 0, t_ns % 20_000_000 == 0
        bus_due = self.bus is not None and self.bus_due == t_ns
        for p in self.parts:
            p.step_to(t)
            p.s.enterEventMode()
        th = theta(t)
        for i in range(self.n):
            self.enc.set(f"theta_{i}", th[i])
        if enc_due:
            self.enc.tick("Can")
        if odo_due:
            self.odo.tick("Can")
        before = self.odo.get("accepted")
        if self.bus is None:
            if enc_due and (d := self.enc.tx("Can")):
                self.odo.rx("Can", d)
                self.to_odo.append((t, parse_ops(d)))
            if odo_due and (d := self.odo.tx("Can")):
                self.enc.rx("Can", d)
        else:
            if bus_due:
                self.bus.tick("Node1")
                self.bus.tick("Node2")
                for node, dst in (("Node1", self.enc), ("Node2", self.odo)):
                    d = self.bus.tx(node)
                    if d:
                        dst.rx("Can", d)
                        ops = parse_ops(d)
                        self.deliveries += [(t, o[1]["id"]) for o in ops if o[0] == "Transmit"]
                        if dst is self.odo:
                            self.to_odo.append((t, ops))
            for src, node, due in ((self.enc, "Node1", enc_due), (self.odo, "Node2", odo_due)):
                if due and (d := src.tx("Can")):
                    self.bus.rx(node, d)
        for p in self.parts:
            p.s.updateDiscreteStates()
        if self.bus is not None:
            iv, q = self.bus.interval("Node1")
            if q == 2:  # fmi3IntervalChanged
                self.bus_due = t_ns + round(iv * 1e9)
        for p in self.parts:
            p.s.enterStepMode()
        if self.odo.get("accepted") != before:
            self.rows.append((t, {n: self.odo.get(n) for n in self.out}))

    def run(self, stop_ns):
        t_ns = 0
        while t_ns <= stop_ns:
            self.event(t_ns)
            nxt = (t_ns // 10_000_000 + 1) * 10_000_000
            if self.bus_due is not None and t_ns < self.bus_due < nxt:
                nxt = self.bus_due
            t_ns = nxt
        return self

    def free(self):
        for p in self.parts:
            p.free()


ODO_OUT = ("x", "y", "phi", "v", "v_y", "omega", "var_x", "var_y", "var_phi")


# --- tests ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_validate_and_package(fmus, name):
    """fmpy validate; the LS-BUS files and the mimeType/clocks the standard requires."""
    if name not in fmus:
        pytest.skip(f"{name} not built in this tree")
    assert validate_fmu(str(fmus[name])) == []
    import zipfile
    with zipfile.ZipFile(fmus[name]) as z:
        files = set(z.namelist())
        assert {"terminalsAndIcons/terminalsAndIcons.xml", "extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml",
                "extra/org.fmi-standard.fmi-ls-bus/wmr.dbc", "sources/fmi3LsBusUtilCan.h"} <= files
        from lxml import etree
        man = etree.fromstring(z.read("extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml"))
        ns = "{http://fmi-standard.org/fmi-ls-manifest}"
        assert man.get(ns + "fmi-ls-name") == "org.fmi-standard.fmi-ls-bus"
        assert man.get(ns + "fmi-ls-version") == "1.0.0"
        assert man.get("isBusSimulationFMU") == ("true" if name == "CanBus" else "false")
        ti = etree.fromstring(z.read("terminalsAndIcons/terminalsAndIcons.xml"))
        mdx = etree.fromstring(z.read("modelDescription.xml"))
    md = read_model_description(str(fmus[name]))
    assert md.coSimulation.hasEventMode
    by = {e.get("name"): e for e in mdx.find("ModelVariables")}
    terms = ti.find("Terminals").findall("Terminal")
    assert terms and all(t.get("terminalKind") == "org.fmi-ls-bus.network-terminal" for t in terms)
    for t in terms:
        m = {e.get("memberName"): by[e.get("variableName")] for e in t.findall("TerminalMemberVariable")}
        assert set(m) == {"Rx_Data", "Tx_Data", "Rx_Clock", "Tx_Clock"}
        assert m["Rx_Data"].tag == m["Tx_Data"].tag == "Binary" and m["Rx_Clock"].tag == m["Tx_Clock"].tag == "Clock"
        for d in ("Rx_Data", "Tx_Data"):
            assert m[d].get("mimeType") == 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
            assert m[d].get("clocks") == m[d.replace("Data", "Clock")].get("valueReference")
        assert m["Rx_Data"].get("causality") == m["Rx_Clock"].get("causality") == "input"
        assert m["Tx_Data"].get("causality") == "output"
        assert m["Rx_Clock"].get("intervalVariability") == "triggered"
        conf = t.findall("Terminal")
        if name == "CanBus":  # a bus simulation says whether it sends bus notifications
            (c,) = conf
            assert (c.get("terminalKind"), c.get("name"), c.get("matchingRule")) == \
                ("org.fmi-ls-bus.network-terminal.configuration", "Configuration", "bus")
            bn = by[c.find("TerminalMemberVariable").get("variableName")]
            assert c.find("TerminalMemberVariable").get("memberName") == "BusNotifications"
            assert (bn.tag, bn.get("causality"), bn.get("variability"), bn.get("start")) == \
                ("Boolean", "output", "constant", "true")
        else:
            assert conf == []


def test_encoder_frames(fmus):
    """Every 10 ms: WMR_ENC_01 (and WMR_ENC_23 with 4 wheels), decoded by cantools: counts, counter, time."""
    enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": 4, "cpr": 2048})
    try:
        for k in range(1, 20):
            t = k * 0.01
            enc.step_to(t)
            enc.s.enterEventMode()
            th = (3.0 * t, -5.0 * t, 700.0 * t, 0.25)
            for i, a in enumerate(th):
                enc.set(f"theta_{i}", a)
            enc.tick("Can")
            ops = parse_ops(enc.tx("Can"))
            enc.s.updateDiscreteStates()
            enc.s.enterStepMode()
            assert [o[1]["id"] for o in ops] == [256, 257] and all(o[0] == "Transmit" for o in ops)
            for (_, f), m in zip(ops, ("WMR_ENC_01", "WMR_ENC_23")):
                assert crc_ok(f["id"], f["data"]) and f["ide"] == 0 and f["rtr"] == 0
                sig = DBC.get_message_by_name(m).decode(f["data"], scaling=False)
                w = (0, 1) if m == "WMR_ENC_01" else (2, 3)
                assert sig[f"Ticks{w[0]}"] == math.floor(th[w[0]] * 2048 / (2 * math.pi)) % 65536
                assert sig[f"Ticks{w[1]}"] == math.floor(th[w[1]] * 2048 / (2 * math.pi)) % 65536
                assert sig["Counter"] == (k - 1) % 16
                assert sig["SensorTime"] == round(t / 1e-5) % (1 << 20)
        assert enc.get("frames_sent") == 38
    finally:
        enc.free()


@pytest.mark.parametrize("node, ref, inputs", [
    ("DiffDriveOdometryCan", "DiffDriveOdometry", ("count_L", "count_R")),
    ("TrackedOdometryCan", "TrackedOdometry", ("count_L", "count_R")),
    ("MecanumOdometryCan", "MecanumOdometry", ("count_FL", "count_FR", "count_RL", "count_RR")),
])
def test_direct_connection_equals_the_odometry_fmu(fmus, node, ref, inputs):
    """Encoder node -> odometry node (direct) gives exactly the <Drive>Odometry FMU on the same counts."""
    ch = Chain(fmus, with_bus=False, odo=node, n_wheels=len(inputs)).run(3_000_000_000)
    ref_fmu = build.build_one(ref, 3, out=OUT / "fmi3", platforms="linux64")
    md = read_model_description(str(ref_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=_unzip(ref_fmu), modelIdentifier=ref, instanceName="ref")
    s.instantiate()
    s.enterInitializationMode()
    s.exitInitializationMode()
    outs = [n for n in ODO_OUT if n in vr]
    try:
        # one event per 10 ms; with 4 wheels both frames of a sensor time make one sample
        assert len(ch.rows) == 301 and ch.odo.get("accepted") == 301 * (len(inputs) // 2)
        prev, k = 0.0, 0
        for t, got in ch.rows:
            tf = prev + (t - prev) if k else 0.0  # the FMU's own time: previous point + step
            c = [math.floor(a * 1024 / (2 * math.pi)) for a in theta(t)[:len(inputs)]]
            s.setInt32([vr[n] for n in inputs], [((n + 2 ** 15) % 2 ** 16) - 2 ** 15 for n in c])
            s.doStep(tf, 0.01)
            want = dict(zip(outs, s.getFloat64([vr[n] for n in outs])))
            for n in outs:
                assert got[n] == want[n], (k, t, n, got[n], want[n])
            prev, k = t, k + 1
        assert k == 301
        last = ch.rows[-1][1]
        r = ch.odo.get("r")
        for i, (a, a0) in enumerate(zip(theta(3.0)[:len(inputs)], theta(0.0))):  # travel since the first frame
            dn = math.floor(a * 1024 / (2 * math.pi)) - math.floor(a0 * 1024 / (2 * math.pi))
            assert last[f"distance_{i}"] == pytest.approx(r * 2 * math.pi * dn / 1024, rel=1e-12)
        assert last["x"] != 0.0 and abs(last["phi"]) > 0.1
        for n in ("bad_checksum", "counter_gap", "late", "implausible", "duplicate", "stale", "incomplete"):
            assert ch.odo.get(n) == 0, n
        assert ch.enc.get("format_errors") == 0
    finally:
        s.terminate()
        s.freeInstance()
        ch.free()


def test_bus_arbitration_order_and_frame_times(fmus):
    """Three nodes send at once: delivered by identifier, back to back, each lasting frame_bits(n)/bit_rate;
    Confirm to each sender, the frame to the two others; bus load = busy time / elapsed time."""
    rate = 250_000
    bus = Fmu(fmus["CanBus"], "bus", {"bit_rate": rate})
    sent = {"Node1": (0x300, bytes(range(8))), "Node2": (0x100, b"\x01\x02"), "Node3": (0x200, b"\xaa" * 5)}
    try:
        t = 0.005
        bus.step_to(t)
        bus.s.enterEventMode()
        for node, (i, d) in sent.items():
            bus.rx(node, transmit(i, d))
        bus.s.updateDiscreteStates()
        got, times = [], []
        expect_t = t
        for want_id, n in ((0x100, 2), (0x200, 5), (0x300, 8)):
            iv, q = bus.interval("Node1")
            assert q == 2 and iv == pytest.approx(frame_bits(n) / rate, rel=1e-12)
            assert all(bus.interval(nd) == (iv, 2) for nd in ("Node2", "Node3", "Node4"))  # every Tx clock
            assert bus.interval("Node1") == (iv, 1)  # changed is reported once
            vr = (fmi3ValueReference * 1)(bus.vr["Node2.Tx_Clock"])
            cnt, res, qq = (ctypes.c_uint64 * 1)(), (ctypes.c_uint64 * 1)(), (fmi3IntervalQualifier * 1)()
            bus.s.fmi3GetIntervalFraction(bus.s.component, vr, 1, cnt, res, qq)
            assert res[0] == 10 ** 9 and cnt[0] == round(iv * 1e9) and qq[0] == 1
            bus.s.enterStepMode()
            expect_t += frame_bits(n) / rate
            bus.step_to(bus.t + iv)
            assert bus.t == pytest.approx(expect_t, abs=1e-12)
            bus.s.enterEventMode()
            for nd in ("Node1", "Node2", "Node3"):
                bus.tick(nd)
            ops = {nd: parse_ops(bus.tx(nd)) for nd in ("Node1", "Node2", "Node3")}
            sender = next(nd for nd, (i, _) in sent.items() if i == want_id)
            for nd, o in ops.items():
                if nd == sender:
                    assert o == [("Confirm", {"id": want_id})]
                else:
                    assert o == [("Transmit", {"id": want_id, "ide": 0, "rtr": 0, "data": sent[sender][1]})]
            got.append(want_id)
            times.append(bus.t)
            assert bus.get("last_id") == want_id and bus.get("last_end") == pytest.approx(expect_t, abs=1e-12)
            bus.s.updateDiscreteStates()
        assert bus.interval("Node1")[1] == 0  # idle: not yet known
        busy = sum(frame_bits(n) for n in (2, 5, 8)) / rate
        assert bus.get("busy_time") == pytest.approx(busy, rel=1e-12)
        assert bus.get("bus_load") == pytest.approx(busy / bus.t, rel=1e-12)
        assert bus.get("frames_delivered") == 3 and bus.get("arbitration_lost") == 3  # 0x300 lost twice, 0x200 once
    finally:
        bus.free()


def test_bus_discard_and_notify(fmus):
    """DISCARD_AND_NOTIFY (Configuration operation): the losers get Arbitration Lost, only the winner is sent."""
    bus = Fmu(fmus["CanBus"], "bus")
    try:
        bus.step_to(0.001)
        bus.s.enterEventMode()
        cfg = CONFIG_BEHAVIOR.pack(OP_CONFIG, CONFIG_BEHAVIOR.size, 4, 2)
        bus.rx("Node1", cfg + transmit(0x123, b"\x00"))
        bus.rx("Node2", transmit(0x050, b"\x00\x00"))
        bus.s.updateDiscreteStates()
        iv, _ = bus.interval("Node1")
        assert iv == pytest.approx(frame_bits(2) / 500_000, rel=1e-12)
        bus.s.enterStepMode()
        bus.step_to(bus.t + iv)
        bus.s.enterEventMode()
        bus.tick("Node1")
        bus.tick("Node2")
        assert parse_ops(bus.tx("Node1")) == [("ArbitrationLost", {"id": 0x123}),
                                              ("Transmit", {"id": 0x050, "ide": 0, "rtr": 0, "data": b"\x00\x00"})]
        assert parse_ops(bus.tx("Node2")) == [("Confirm", {"id": 0x050})]
        bus.s.updateDiscreteStates()
        assert bus.interval("Node1")[1] == 0 and bus.get("frames_delivered") == 1
    finally:
        bus.free()


def _distance_at(rows, t):
    return [r for tt, r in rows if tt <= t][-1]


@pytest.mark.parametrize("node, n_wheels", [("DiffDriveOdometryCan", 2), ("MecanumOdometryCan", 4)])
def test_bus_chain_and_injected_drops(fmus, node, n_wheels):
    """Encoder -> CanBus -> odometry: frames arrive one frame time after each 10 ms tick (back to back for two
    messages); with seeded drops the distance equals the clean run's at the same frame (cumulative counts)
    and the counters name the drops."""
    kw = dict(odo=node, n_wheels=n_wheels)
    clean = Chain(fmus, {"bit_rate": 500_000}, **kw).run(2_000_000_000)
    drop = Chain(fmus, {"bit_rate": 500_000, "drop_rate": 0.2, "seed": 7}, **kw).run(2_000_000_000)
    try:
        T = frame_bits(8) / 500_000
        for m, can_id in enumerate((256, 257)[:n_wheels // 2]):
            frames = [t for t, i in clean.deliveries if i == can_id]
            assert len(frames) == 200  # the frames sent at t = 2 s are still on the bus
            for k, t in enumerate(frames):  # WMR_ENC_23 waits for WMR_ENC_01 (lower id wins)
                assert t == pytest.approx(k * 0.01 + (m + 1) * T, abs=2e-9)
        # every 20 ms both nodes send at once: the bus serialises the frames by identifier, back to back
        enc_ids = (256, 257)[:n_wheels // 2]
        for k in range(1, 100):
            t0 = k * 0.02
            burst = [(t, i) for t, i in clean.deliveries if t0 < t < t0 + 0.005]
            ids = [*enc_ids, 768, 769]
            assert [i for _, i in burst] == ids
            for j, (t, _) in enumerate(burst):
                assert t == pytest.approx(t0 + (j + 1) * T, abs=2e-9)
        # every completed frame went to the one other connected node: busy time and load from the formula
        assert clean.bus.get("busy_time") == pytest.approx(len(clean.deliveries) * T, rel=1e-12)
        assert clean.bus.get("bus_load") == pytest.approx(len(clean.deliveries) * T / 2.0, rel=1e-12)
        assert clean.enc.get("confirmed") == 200 * n_wheels // 2 and clean.odo.get("bus_errors") == 0
        assert clean.odo.get("incomplete") == 0 and clean.odo.get("counter_gap") == 0
        dropped = drop.bus.get("frames_dropped")
        assert dropped > 10 and drop.bus.get("frames_delivered") > 0
        assert drop.odo.get("bus_errors") == dropped == drop.enc.get("bus_errors")
        gaps, got_total = 0, 0
        for m, can_id in enumerate((256, 257)[:n_wheels // 2]):
            got = [t for t, i in drop.deliveries if i == can_id]
            got_total += len(got)
            k_got = [round((t - (m + 1) * T) / 0.01) for t in got]
            gaps += (k_got[-1] - k_got[0] + 1) - len(k_got)  # missing between the first and last received
        assert drop.odo.get("accepted") == got_total
        assert drop.odo.get("counter_gap") == gaps > 0
        if n_wheels == 4:
            assert drop.odo.get("incomplete") > 0
        final = drop.rows[-1][1]
        same = [t for t, r in clean.rows if all(r[f"distance_{i}"] == final[f"distance_{i}"] for i in range(n_wheels))]
        assert same and drop.rows[-1][0] - 0.1 < same[-1] <= drop.rows[-1][0]
        assert final["x"] == pytest.approx(_distance_at(clean.rows, same[-1])["x"], abs=5e-3)
    finally:
        clean.free()
        drop.free()


def test_corrupted_frames_fail_the_checksum(fmus):
    """corrupt_rate flips one bit: the odometry's bad_checksum equals the corrupted encoder frames it got."""
    ch = Chain(fmus, {"corrupt_rate": 0.3, "seed": 1}).run(1_000_000_000)
    try:
        enc = [o[1] for _, ops in ch.to_odo for o in ops if o[0] == "Transmit" and o[1]["id"] == 256]
        bad = sum(not crc_ok(256, f["data"]) for f in enc)
        assert bad > 5 and ch.odo.get("bad_checksum") == bad and ch.odo.get("accepted") == len(enc) - bad
        assert ch.bus.get("frames_corrupted") >= bad
    finally:
        ch.free()


@pytest.mark.parametrize("payload, why", [
    (HEADER.pack(OP_TRANSMIT, 4), "has length 4, expected 8..8"),
    (transmit(256, bytes(8))[:12], "has length 24, expected 8..12"),
    (b"\x10\x00\x00", "cut short"),
])
def test_malformed_operation_is_an_error_with_log(fmus, payload, why):
    odo = Fmu(fmus["DiffDriveOdometryCan"], "odo")
    try:
        odo.step_to(0.01)
        odo.s.enterEventMode()
        odo.rx("Can", payload)
        with pytest.raises(Exception):
            odo.s.updateDiscreteStates()
        assert any(st == 3 and "Can.Rx_Data" in m and why in m for st, m in odo.log), odo.log
    finally:
        odo.free()


def test_unknown_operation_gets_format_error(fmus):
    """A well-framed operation of unknown code: answered with Format Error carrying it, simulation goes on."""
    odo = Fmu(fmus["DiffDriveOdometryCan"], "odo")
    try:
        odo.step_to(0.02)
        odo.s.enterEventMode()
        bad = HEADER.pack(0x77, 12) + b"\x01\x02\x03\x04"
        odo.rx("Can", bad + transmit(0x7FF, b""))
        odo.tick("Can")
        assert parse_ops(odo.tx("Can")) == [("FormatError", {"data": bad})]
        odo.s.updateDiscreteStates()
        assert odo.get("format_errors") == 1 and odo.get("unknown_id") == 1 and odo.get("frames_rx") == 1
        assert any(st == 1 and "unknown operation code" in m for st, m in odo.log)
    finally:
        odo.free()


def test_fmi2_and_python_backend_refuse_lsbus():
    from wmr_fmu import catalog
    from wmr_fmu.fmi.package import build_fmu

    with pytest.raises(ValueError, match="FMI-LS-BUS FMU .*FMI 2"):
        build.build_native(["WheelEncoderCan"], fmi=2)
    with pytest.raises(ValueError, match="Python backend"):
        build_fmu(catalog.get("WheelEncoderCan"), 3, Path("/nonexistent/x.fmu"))
    from wmr_fmu.build import build as build_python
    with pytest.raises(ValueError, match="WheelEncoderCan is an FMI-LS-BUS FMU.*Python backend"):
        build_python(["WheelEncoderCan"])
    assert "WheelEncoderCan" not in catalog.definition_files()  # the catalog every backend builds
    assert "WheelEncoderCan" in build.lsbus_names()




def motor_frame(name, counter, mode, sp, crc_fix=True):
    """A WMR_MOTOR_CMD_* payload encoded by cantools, CRC by crccheck."""
    m = DBC.get_message_by_name(name)
    base = 0 if name.endswith("01") else 2
    data = bytearray(m.encode({"CRC": 0, "Counter": counter, "Mode": mode,
                               f"Setpoint{base}": sp[0], f"Setpoint{base + 1}": sp[1]}))
    if crc_fix:
        data[0] = Crc8SaeJ1850.calc(bytes(data[1:]) + (m.frame_id & 0xFFFF).to_bytes(2, "little"))
    return transmit(m.frame_id, bytes(data))


def test_motor_command_node(fmus):
    """WMR_MOTOR_CMD_01/_23 in -> set-points out; counter gaps/repeats, bad CRC, Mode 1 and stale as counted."""
    mc = Fmu(fmus["MotorCommandCan"], "mc", {"n_wheels": 4, "timeout": 0.05})
    seq = [  # (t, ops, expected w_0..w_3, u_2, u_3)
        (0.01, motor_frame("WMR_MOTOR_CMD_01", 0, 0, (1.5, -2.25)) + motor_frame("WMR_MOTOR_CMD_23", 0, 1, (6.0, -0.5)),
         (1.5, -2.25, 0.0, 0.0), (6.0, -0.5)),
        (0.02, motor_frame("WMR_MOTOR_CMD_01", 1, 0, (3.0, 4.0)), (3.0, 4.0, 0.0, 0.0), (6.0, -0.5)),
        (0.03, motor_frame("WMR_MOTOR_CMD_01", 3, 0, (-1.0, 0.001)), (-1.0, 0.001, 0.0, 0.0), (6.0, -0.5)),  # gap 1
        (0.04, motor_frame("WMR_MOTOR_CMD_01", 3, 0, (9.0, 9.0)), (-1.0, 0.001, 0.0, 0.0), (6.0, -0.5)),  # stuck
        (0.05, motor_frame("WMR_MOTOR_CMD_01", 4, 0, (9.0, 9.0), crc_fix=False), (-1.0, 0.001, 0.0, 0.0), (6.0, -0.5)),
        (0.07, motor_frame("WMR_MOTOR_CMD_01", 4, 0, (0.5, 0.25)), (0.5, 0.25, 0.0, 0.0), (0.0, 0.0)),  # 23 stale
    ]
    try:
        for t, ops, w, u23 in seq:
            mc.step_to(t)
            mc.s.enterEventMode()
            mc.rx("Can", ops)
            got_w = [mc.get(f"w_{i}") for i in range(4)]
            assert got_w == pytest.approx(w, abs=1e-12), t
            assert [mc.get("u_2"), mc.get("u_3")] == pytest.approx(u23, abs=1e-12), t
            mc.s.updateDiscreteStates()
            mc.s.enterStepMode()
        assert (mc.get("accepted"), mc.get("counter_gap"), mc.get("counter_stuck"), mc.get("bad_checksum")) == (5, 1, 1, 1)
        assert mc.get("mode_23") == 1 and mc.get("stale") == 1 and mc.get("is_stale")
        mc.step_to(0.2)
        assert mc.get("stale") == 2 and [mc.get(f"w_{i}") for i in range(4)] == [0.0] * 4
    finally:
        mc.free()


@pytest.mark.parametrize("name", ["DiffDriveOdometryCan", "CanBus"])
def test_random_and_broken_operations_under_sanitizers(tmp_path, name):
    """ASan + UBSan build (wmr_fmu.native.sanitize): random valid, invalid and broken operations never
    crash; each Error status comes with a log message (the driver checks); some were refused."""
    import os
    import re
    import shutil
    import subprocess

    from wmr_fmu.native.sanitize import build_lsbus_driver

    if not shutil.which(os.environ.get("CC", "cc")):
        pytest.skip("no C compiler")
    exe = build_lsbus_driver(name, tmp_path)
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:halt_on_error=1", UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    r = subprocess.run([str(exe), "2000", "3"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0 and "runtime error" not in r.stderr and "Sanitizer" not in r.stderr, r.stderr[-3000:]
    m = re.fullmatch(r"events 2000 errors (\d+) messages (\d+)", r.stdout.strip())
    assert m and int(m.group(1)) > 50 and int(m.group(2)) >= int(m.group(1))


def test_bus_for_three_nodes_from_make(tmp_path):
    """CanBus.make(3): three terminals; a frame from Node3 reaches Node1 and Node2, Confirm to Node3."""
    from wmr_fmu import catalog
    import importlib.util
    spec = importlib.util.spec_from_file_location("canbus_def", catalog.definition_files(lsbus=True)["CanBus"])
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    path = build.build_one("CanBus", 3, out=OUT / "n3", defn=mod.make(3), platforms="linux64")
    assert validate_fmu(str(path)) == []
    bus = Fmu(path, "bus3", {"bit_rate": 125_000})
    try:
        assert not any(n.startswith("Node4") for n in bus.vr)
        bus.step_to(0.002)
        bus.s.enterEventMode()
        bus.rx("Node3", transmit(0x7FF, b"\x5a" * 3))
        bus.s.updateDiscreteStates()
        iv, q = bus.interval("Node3")
        assert q == 2 and iv == pytest.approx(frame_bits(3) / 125_000, rel=1e-12)
        bus.s.enterStepMode()
        bus.step_to(bus.t + iv)
        bus.s.enterEventMode()
        for nd in ("Node1", "Node2", "Node3"):
            bus.tick(nd)
        got = {nd: parse_ops(bus.tx(nd)) for nd in ("Node1", "Node2", "Node3")}
        frame = ("Transmit", {"id": 0x7FF, "ide": 0, "rtr": 0, "data": b"\x5a" * 3})
        assert got == {"Node1": [frame], "Node2": [frame], "Node3": [("Confirm", {"id": 0x7FF})]}
        bus.s.updateDiscreteStates()
    finally:
        bus.free()


def test_pose_frames_carry_the_outputs(fmus):
    """WMR_ODOM_POSE/WMR_ODOM_TWIST from the odometry node every 20 ms, decoded by cantools, hold its outputs."""
    enc = Fmu(fmus["WheelEncoderCan"], "enc")
    odo = Fmu(fmus["DiffDriveOdometryCan"], "odo")
    pose, twist = DBC.get_message_by_name("WMR_ODOM_POSE"), DBC.get_message_by_name("WMR_ODOM_TWIST")
    n_pose = 0
    try:
        for k in range(0, 120):
            t = k * 0.01
            for p in (enc, odo):
                p.step_to(t)
                p.s.enterEventMode()
            th = theta(t)
            enc.set("theta_0", th[0])
            enc.set("theta_1", th[1])
            enc.tick("Can")
            odo.rx("Can", enc.tx("Can"))
            if k % 2 == 0:
                odo.tick("Can")
                ops = parse_ops(odo.tx("Can"))
                out = {n: odo.get(n) for n in ("x", "y", "phi", "v", "omega")}
                ids = [o[1]["id"] for o in ops]
                assert ids == ([768] if k == 0 else [768, 769])
                d = pose.decode(ops[0][1]["data"])
                assert d["X"] == pytest.approx(out["x"], abs=5e-4) and d["Y"] == pytest.approx(out["y"], abs=5e-4)
                assert d["Phi"] == pytest.approx((out["phi"] + math.pi) % (2 * math.pi) - math.pi, abs=5e-5)
                n_pose += 1
                if k:
                    f = ops[1][1]
                    assert crc_ok(769, f["data"])
                    d = twist.decode(f["data"])
                    assert d["V"] == pytest.approx(out["v"], abs=5e-4)
                    assert d["Omega"] == pytest.approx(out["omega"], abs=5e-4)
                    assert d["Counter"] == (k // 2 - 1) % 16 and d["SensorTime"] == pytest.approx(t, abs=1e-5)
            for p in (enc, odo):
                p.s.updateDiscreteStates()
                p.s.enterStepMode()
        assert n_pose == 60 and odo.get("frames_tx") == 60 + 59 and abs(odo.get("phi")) > 0.1
    finally:
        enc.free()
        odo.free()


def test_fmu_state_keeps_the_bus(fmus):
    """canGetAndSetFMUState: a state saved while a frame is on the bus replays the same delivery."""
    bus = Fmu(fmus["CanBus"], "bus", {"corrupt_rate": 0.5, "seed": 11})
    try:
        bus.step_to(0.001)
        bus.s.enterEventMode()
        bus.rx("Node1", transmit(0x101, bytes(range(8))) + transmit(0x102, b"\x01"))
        bus.s.updateDiscreteStates()
        iv, _ = bus.interval("Node1")
        bus.s.enterStepMode()
        saved, t_saved = bus.s.getFMUState(), bus.t
        runs = []
        for _ in range(2):
            bus.step_to(t_saved + iv)
            bus.s.enterEventMode()
            bus.tick("Node1")
            bus.tick("Node2")
            runs.append((parse_ops(bus.tx("Node1")), parse_ops(bus.tx("Node2")), bus.get("frames_corrupted")))
            bus.s.updateDiscreteStates()
            runs[-1] += (bus.interval("Node1"),)
            bus.s.enterStepMode()
            bus.s.setFMUState(saved)
            bus.t = t_saved
        assert runs[0] == runs[1] and runs[0][0] == [("Confirm", {"id": 0x101})]
        assert runs[0][3] == (pytest.approx(frame_bits(1) / 500_000, rel=1e-12), 2)  # 0x102 next
        bus.s.freeFMUState(saved)
    finally:
        bus.free()
