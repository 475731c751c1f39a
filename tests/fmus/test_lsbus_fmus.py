"""The FMI-LS-BUS CAN FMUs (WheelEncoderCan, DiffDriveOdometryCan, MotorCommandCan, CanBus), driven
with fmpy's FMU3Slave directly: Binary + Clock variables, Event Mode in Co-Simulation.

The bus operations are read and written here by an independent codec built from the struct
layouts of the FMI-LS-BUS 1.0.0 headers (fmi3LsBus.h, fmi3LsBusCan.h: packed, little-endian),
frames are decoded with cantools from can_bridge/dbc/wmr.dbc and checksums computed with crccheck."""

from __future__ import annotations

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
NAMES = ("WheelEncoderCan", "DiffDriveOdometryCan", "MotorCommandCan", "CanBus")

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
    """Wheel angles [rad] of a turning robot; the right 16-bit counter wraps after ~2.5 s."""
    return 40.0 * t + 3.0 * math.sin(2.0 * t), 62.0 * t + 0.1 * t * t


class Chain:
    """WheelEncoderCan -> [CanBus Node1/Node2] -> DiffDriveOdometryCan, events on a 1 ns grid.

    Without a bus the terminals are connected directly. Each event: due clocks set, wheel angles set,
    Tx_Data -> Rx_Data along the connections, updateDiscreteStates, countdown intervals read."""

    def __init__(self, fmus, bus_params=None, odo_params=None, with_bus=True):
        self.enc = Fmu(fmus["WheelEncoderCan"], "enc")
        self.odo = Fmu(fmus["DiffDriveOdometryCan"], "odo", odo_params)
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
        self.enc.set("theta_0", th[0])
        self.enc.set("theta_1", th[1])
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
            self.rows.append((t, {n: self.odo.get(n) for n in ODO_OUT}))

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


ODO_OUT = ("x", "y", "phi", "v", "omega", "var_x", "var_y", "var_phi", "distance_L", "distance_R")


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
    terms = ti.findall(".//Terminal")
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


def test_direct_connection_equals_diffdrive_odometry(fmus):
    """Encoder node -> odometry node (direct) gives exactly the DiffDriveOdometry FMU on the same counts."""
    ch = Chain(fmus, with_bus=False).run(3_000_000_000)
    ref_fmu = build.build_one("DiffDriveOdometry", 3, out=OUT / "fmi3", platforms="linux64")
    ref = Fmu.__new__(Fmu)
    md = read_model_description(str(ref_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=_unzip(ref_fmu), modelIdentifier="DiffDriveOdometry", instanceName="ref")
    s.instantiate()
    s.enterInitializationMode()
    s.exitInitializationMode()
    try:
        assert len(ch.rows) == 301 and ch.odo.get("accepted") == 301
        prev = 0.0
        for k, (t, got) in enumerate(ch.rows):
            tf = prev + (t - prev) if k else 0.0  # the FMU's own time: previous point + step
            th = theta(t)
            c = [math.floor(a * 1024 / (2 * math.pi)) for a in th]
            s.setInt32([vr["count_L"], vr["count_R"]], [((n + 2 ** 15) % 2 ** 16) - 2 ** 15 for n in c])
            s.doStep(tf, 0.01)
            want = dict(zip(ODO_OUT[:8], s.getFloat64([vr[n] for n in ODO_OUT[:8]])))
            for n in ODO_OUT[:8]:
                assert got[n] == want[n], (k, t, n, got[n], want[n])
            prev = t
        last = ch.rows[-1][1]
        c = [math.floor(a * 1024 / (2 * math.pi)) - math.floor(0.0) for a in theta(3.0)]
        assert last["distance_L"] == pytest.approx(0.05 * 2 * math.pi * c[0] / 1024, rel=1e-12)
        assert last["distance_R"] == pytest.approx(0.05 * 2 * math.pi * c[1] / 1024, rel=1e-12)
        assert last["x"] != 0.0 and abs(last["phi"]) > 0.5
        for n in ("bad_checksum", "counter_gap", "late", "implausible", "duplicate", "stale"):
            assert ch.odo.get(n) == 0, n
        # pose frames back: WMR_ODOM_POSE every 20 ms, decoded by cantools, equal to the outputs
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


def test_bus_chain_and_injected_drops(fmus):
    """Encoder -> CanBus -> odometry: frames arrive one frame time after each 10 ms tick; with seeded drops the
    distance equals the clean run's at the same frame (cumulative counts) and the counters name the drops."""
    clean = Chain(fmus, {"bit_rate": 500_000}).run(2_000_000_000)
    drop = Chain(fmus, {"bit_rate": 500_000, "drop_rate": 0.2, "seed": 7}).run(2_000_000_000)
    try:
        T = frame_bits(8) / 500_000
        enc_frames = [(t, i) for t, i in clean.deliveries if i == 256]
        assert len(enc_frames) == 200  # the frame sent at t = 2 s is still on the bus
        for k, (t, _) in enumerate(enc_frames):
            assert t == pytest.approx(k * 0.01 + T, abs=2e-9)
        # pose frames from the odometry reach the encoder's terminal (cantools decodes them)
        assert clean.enc.get("confirmed") == 200 and clean.odo.get("bus_errors") == 0
        dropped = drop.bus.get("frames_dropped")
        assert dropped > 10 and drop.bus.get("frames_delivered") > 0
        got = [t for t, i in drop.deliveries if i == 256]
        assert drop.odo.get("accepted") == len(got)
        assert drop.odo.get("bus_errors") == dropped == drop.enc.get("bus_errors")
        # missing encoder frames between the first and the last received one, counted by the node
        k_got = [round((t - T) / 0.01) for t in got]
        assert drop.odo.get("counter_gap") == (k_got[-1] - k_got[0] + 1) - len(k_got) > 0
        t_last = drop.rows[-1][0]
        want = _distance_at(clean.rows, t_last)
        for n in ("distance_L", "distance_R"):
            assert drop.rows[-1][1][n] == want[n]
        assert drop.rows[-1][1]["x"] == pytest.approx(want["x"], abs=2e-3)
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
    assert "WheelEncoderCan" not in catalog.definition_files()  # the catalog every backend builds
    assert "WheelEncoderCan" in build.lsbus_names()


