"""The FMI-LS-BUS odometry nodes of the steered drives (AckermannOdometryCan, BicycleOdometryCan,
TricycleOdometryCan: WMR_ENC_01 + WMR_STEER) and of Omni3 (Omni3OdometryCan: WMR_ENC_01 + WMR_ENC_23, three of
the four Ticks slots), fed by WheelEncoderCan (n_wheels 1..4, steer), driven with fmpy's FMU3Slave.

The bus operations are read by the independent codec of test_lsbus_fmus (from the FMI-LS-BUS 1.0.0 header
struct layouts), frames are decoded/encoded with cantools from can_bridge/dbc/wmr.dbc, checksums by crccheck;
the reference is the non-CAN <Drive>Odometry FMU (native, FMI 3) on the counts and steering angles the frames
carry."""

from __future__ import annotations

import math

import pytest
from crccheck.crc import Crc8SaeJ1850
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave
from test_lsbus_fmus import DBC, ODO_OUT, OUT, Chain, Fmu, _unzip, crc_ok, parse_ops, transmit
from test_lsbus_fmus import test_validate_and_package as _validate_and_package

from wmr_fmu.native import build

NODES = ("AckermannOdometryCan", "BicycleOdometryCan", "TricycleOdometryCan", "Omni3OdometryCan")
REFS = {"AckermannOdometryCan": ("AckermannOdometry", ("count_RL", "count_RR")),
        "BicycleOdometryCan": ("BicycleOdometry", ("count",)),
        "TricycleOdometryCan": ("TricycleOdometry", ("count_S",)),
        "Omni3OdometryCan": ("Omni3Odometry", ("count_1", "count_2", "count_3"))}
STEERED = NODES[:3]
STEER = DBC.get_message_by_name("WMR_STEER")
ENC01 = DBC.get_message_by_name("WMR_ENC_01")


@pytest.fixture(scope="module")
def fmus():
    names = ("WheelEncoderCan", "CanBus", *NODES, *(r for r, _ in REFS.values()))
    return {n: build.build_one(n, 3, out=OUT / "fmi3", platforms="linux64") for n in names}


def theta(t):
    """Wheel angles [rad]: three different rates (the second 16-bit counter wraps after ~2.5 s)."""
    return (40.0 * t + 3.0 * math.sin(2.0 * t), 62.0 * t + 0.1 * t * t, -30.0 * t + 2.0 * math.cos(3.0 * t))


def alpha(t):
    """Steering angle [rad], left and right, changing every step (beyond alpha_max = 0.3 of a rear bicycle)."""
    return 0.45 * math.sin(1.7 * t) + 0.05


def counts(t, n, cpr=1024):
    return [math.floor(a * cpr / (2 * math.pi)) for a in theta(t)[:n]]


class SteerChain(Chain):
    """WheelEncoderCan (n wheels, steer) -> [CanBus] -> <Drive>OdometryCan, events on a 1 ns grid (as Chain of
    test_lsbus_fmus). rows: (t, outputs) after each event where the node accepted a frame; steer_sent: the
    WMR_STEER payloads the encoder sent, by tick; to_odo: operations delivered to the node; row_ids: the frame ids
    the node got at each row's event."""

    def __init__(self, fmus, odo, n, steer, odo_params=None, bus_params=None):
        self.n = n
        self.enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": n, "steer": steer})
        self.odo = Node(fmus[odo], "odo", odo_params)
        self.out = [v for v in (*ODO_OUT, "alpha") if v in self.odo.vr] + [f"distance_{i}" for i in range(n)]
        self.bus = Fmu(fmus["CanBus"], "bus", bus_params) if bus_params is not None else None
        self.parts = [p for p in (self.enc, self.bus, self.odo) if p is not None]
        self.steer = steer
        self.rows, self.sent, self.to_odo, self.deliveries, self.row_ids = [], [], [], [], []
        self.bus_due = None

    def event(self, t_ns):
        t = t_ns * 1e-9
        enc_due, odo_due = t_ns % 10_000_000 == 0, t_ns % 20_000_000 == 0
        for p in self.parts:
            p.step_to(t)
            p.s.enterEventMode()
        for i, a in enumerate(theta(t)[:self.n]):
            self.enc.set(f"theta_{i}", a)
        if self.steer:
            self.enc.set("alpha", alpha(t))
        if enc_due:
            self.enc.tick("Can")
        if odo_due:
            self.odo.tick("Can")
        before, n_to_odo = self.odo.get("accepted"), len(self.to_odo)
        if enc_due:
            d = self.enc.tx("Can")
            self.sent.append((t, parse_ops(d)))
        if self.bus is None:
            if enc_due and d:
                self.odo.rx("Can", d)
                self.to_odo.append((t, parse_ops(d)))
            if odo_due and (o := self.odo.tx("Can")):
                self.enc.rx("Can", o)
        else:
            if self.bus_due == t_ns:
                self.bus.tick("Node1")
                self.bus.tick("Node2")
                for node, dst in (("Node1", self.enc), ("Node2", self.odo)):
                    if b := self.bus.tx(node):
                        dst.rx("Can", b)
                        ops = parse_ops(b)
                        self.deliveries += [(t, o[1]["id"]) for o in ops if o[0] == "Transmit"]
                        if dst is self.odo:
                            self.to_odo.append((t, ops))
            if enc_due and d:
                self.bus.rx("Node1", d)
            if odo_due and (o := self.odo.tx("Can")):
                self.bus.rx("Node2", o)
        for p in self.parts:
            p.s.updateDiscreteStates()
        if self.bus is not None:
            iv, q = self.bus.interval("Node1")
            if q == 2:
                self.bus_due = t_ns + round(iv * 1e9)
        for p in self.parts:
            p.s.enterStepMode()
        if self.odo.get("accepted") != before:
            self.rows.append((t, {v: self.odo.get(v) for v in self.out}))
            self.row_ids.append([f["id"] for _, ops in self.to_odo[n_to_odo:] for k, f in ops if k == "Transmit"])

    def steer_sent(self):
        """[(t, Alpha [rad])] of the WMR_STEER frames the encoder sent, decoded by cantools."""
        return [(t, STEER.decode(f["data"])["Alpha"]) for t, ops in self.sent
                for kind, f in ops if kind == "Transmit" and f["id"] == 260]


def set_param(fmu, md, vr, name, value):
    """A parameter by name on an FMU3Slave: Float64, or an Enumeration by item name (Int64 value 1, 2, ...)."""
    (var,) = [v for v in md.modelVariables if v.name == name]
    if var.type == "Enumeration":
        fmu.setInt64([vr[name]], [[i.name for i in var.declaredType.items].index(value) + 1])
    else:
        fmu.setFloat64([vr[name]], [float(value)])


class Reference:
    """The non-CAN <Drive>Odometry FMU, one doStep per sample at the sample's time."""

    def __init__(self, fmus, name, params):
        path = fmus[name]
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=_unzip(path), modelIdentifier=name, instanceName="ref")
        self.s.instantiate()
        self.s.enterInitializationMode()
        for k, v in params.items():
            set_param(self.s, self.md, self.vr, k, v)
        self.s.exitInitializationMode()
        self.outs = [n for n in ODO_OUT if n in self.vr]

    def step(self, t, count_names, cnt, a=None):
        self.s.setUInt64([self.vr[n] for n in count_names], [c % 2 ** 16 for c in cnt])
        if a is not None:
            self.s.setFloat64([self.vr["alpha"]], [a])
        self.s.doStep(t, 0.01)
        return dict(zip(self.outs, self.s.getFloat64([self.vr[n] for n in self.outs])))

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


class Node(Fmu):
    """An LS-BUS node whose Enumeration parameters are given by item name."""

    def set(self, name, value):
        if self.var[name].type == "Enumeration":
            set_param(self.s, self.md, self.vr, name, value)
        else:
            super().set(name, value)


CASES = [
    ("AckermannOdometryCan", {}),
    ("AckermannOdometryCan", {"alpha_max": 0.2, "integrator": "rk2"}),
    ("BicycleOdometryCan", {}),
    ("BicycleOdometryCan", {"drive": "rear", "alpha_max": 0.3}),
    ("BicycleOdometryCan", {"integrator": "euler", "k": 1e-3}),
    ("TricycleOdometryCan", {"d": 0.6, "r": 0.15, "phi0": 1.0}),
    ("Omni3OdometryCan", {}),
    ("Omni3OdometryCan", {"theta_0": 0.3, "R_b": 0.3, "k": 0.0}),
]


# --- tests ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", [*NODES, "WheelEncoderCan"])
def test_validate_and_package(fmus, name):
    """fmpy validate; the LS-BUS files, terminals, mimeType and clocks (the checks of test_lsbus_fmus)."""
    _validate_and_package(fmus, name)


def test_registered_in_the_catalog():
    from wmr_fmu import catalog
    assert set(NODES) <= set(catalog.lsbus_names()) and not set(NODES) & set(catalog.definition_files())
    assert set(NODES) <= set(build.lsbus_names())


@pytest.mark.parametrize("node, case", CASES, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CASES)])
def test_direct_connection_equals_the_odometry_fmu(fmus, node, case):
    """WheelEncoderCan -> node (direct) gives exactly the <Drive>Odometry FMU on the same counts and the same
    (DBC-quantised) steering angles, sample by sample; distances from the cumulative counts."""
    _direct(fmus, node, case, 3)


def test_direct_connection_across_the_sensor_clock_wrap(fmus):
    """11 s: the 20-bit SensorTime wraps at 10.48576 s; the steering pairing and the checks go on through it."""
    _direct(fmus, "AckermannOdometryCan", {"alpha_max": 0.5}, 11)


def _direct(fmus, node, case, stop):
    ref_name, inputs = REFS[node]
    n, steered = len(inputs), node in STEERED
    n_ev = 100 * stop + 1
    ch = SteerChain(fmus, node, n, steered, case).run(stop * 1_000_000_000)
    ref = Reference(fmus, ref_name, case)
    try:
        steer = dict(ch.steer_sent())
        if steered:
            assert len(steer) == n_ev
            for t, a in steer.items():  # the frame's Alpha is the angle to 0.0001 rad (cantools decode)
                assert abs(a - alpha(t)) <= 0.5e-4 + 1e-12
        else:
            assert steer == {}
        # one event per 10 ms: the encoder frame(s) and the WMR_STEER frame of a tick in one Rx_Data
        assert len(ch.rows) == n_ev
        assert ch.odo.get("accepted") == n_ev * ((n + 1) // 2 + steered)
        for k, (t, got) in enumerate(ch.rows):
            want = ref.step(t, inputs, counts(t, n), steer.get(t))
            for v in ref.outs:
                assert got[v] == want[v], (k, t, v, got[v], want[v])
            if steered:
                assert got["alpha"] == steer[t]
        last = ch.rows[-1][1]
        r = ch.odo.get("r")
        for i, dn in enumerate(a - b for a, b in zip(counts(float(stop), n), counts(0.0, n))):
            assert last[f"distance_{i}"] == pytest.approx(r * 2 * math.pi * dn / 1024, rel=1e-12)
        assert abs(last["phi"] - ref.s.getFloat64([ref.vr["phi0"]])[0]) > 0.1 and last["x"] != 0.0
        for c in ("bad_checksum", "counter_gap", "late", "implausible", "duplicate", "stale", "incomplete",
                  "unknown_id", "format_errors"):
            assert ch.odo.get(c) == 0, c
        if steered:
            assert ch.odo.get("waiting_aux") == 0
    finally:
        ref.free()
        ch.free()


def test_bus_with_drops_pairs_steering_by_sensor_time(fmus):
    """WheelEncoderCan -> CanBus (seeded drops) -> AckermannOdometryCan: WMR_STEER (260) arrives one frame time
    after WMR_ENC_01 (256) of its tick. Each update equals the AckermannOdometry FMU stepped at the node's
    event times on the received samples, with the newest received steering angle whose SensorTime is not
    after the sample's (the FMU holds alpha over the following interval); counter_gap = the frames missed.
    11 s: through the wrap of the 20-bit SensorTime at 10.48576 s."""
    ch = SteerChain(fmus, "AckermannOdometryCan", 2, True, {}, {"bit_rate": 500_000, "drop_rate": 0.15, "seed": 5})
    ch.run(11_000_000_000)
    ref = Reference(fmus, "AckermannOdometry", {})
    try:
        steer, enc = [], []  # (event t, SensorTime raw, Alpha) / (event t, SensorTime raw, (Ticks0, Ticks1))
        for t, ops in ch.to_odo:
            for kind, f in ops:
                if kind != "Transmit" or f["id"] not in (256, 260):
                    continue
                assert crc_ok(f["id"], f["data"])
                if f["id"] == 260:
                    d = STEER.decode(f["data"], scaling=False)
                    steer.append((t, d["SensorTime"], STEER.decode(f["data"])["Alpha"]))
                else:
                    d = ENC01.decode(f["data"], scaling=False)
                    enc.append((t, d["SensorTime"], (d["Ticks0"], d["Ticks1"])))
        steer = [(t, st, a) for (t, _, a), st in zip(steer, unwrap([x[1] for x in steer]))]
        enc = [(t, st, n) for (t, _, n), st in zip(enc, unwrap([x[1] for x in enc]))]
        assert enc[-1][1] > 2 ** 20 and steer[-1][1] > 2 ** 20
        dropped = ch.bus.get("frames_dropped")
        assert dropped > 10 and ch.odo.get("bus_errors") == dropped
        assert [e[1] for e in enc[:3]] == [0, 1000, 2000] and [s_[1] for s_ in steer[:3]] == [0, 1000, 2000]
        gaps = sum((ts[-1] - ts[0]) // 1000 + 1 - len(ts) for ts in ([e[1] for e in enc], [s_[1] for s_ in steer]))
        assert gaps > 50 and ch.odo.get("counter_gap") == gaps
        assert ch.odo.get("accepted") == len(enc) + len(steer)
        assert all(a < b for (a, *_), (b, *_) in zip(steer, steer[1:])) and len(ch.rows) == len(enc) + len(steer)
        k = 0
        for (t, got), ids in zip(ch.rows, ch.row_ids):
            if ids != [256]:
                assert ids == [260]
                continue
            te, st, ticks = enc[k]
            assert te == t
            a = [al for _, s_t, al in steer if s_t <= st][-1]  # the steering angle at the sample's sensor time
            want = ref.step(t, ("count_RL", "count_RR"), list(ticks), a)
            for v in ref.outs:
                assert got[v] == want[v], (k, t, v, got[v], want[v])
            k += 1
        assert k == len(enc) > 800 and abs(ch.rows[-1][1]["phi"]) > 0.1
        assert ch.odo.get("waiting_aux") == 0 and ch.odo.get("late") == 0 and ch.odo.get("stale") == 0
    finally:
        ref.free()
        ch.free()


def unwrap(raw, bits=20):
    """Increasing SensorTimes [10 us] from their raw values modulo 2^bits."""
    out, off = [], 0
    for a, b in zip([None, *raw], raw):
        if a is not None and b < a - 2 ** (bits - 1):
            off += 2 ** bits
        out.append(b + off)
    return out


def enc01(k, ticks, counter=None):
    """WMR_ENC_01 of tick k (SensorTime k * 10 ms mod 2^20 x 10 us), encoded by cantools, CRC by crccheck."""
    return _frame(ENC01, {"Counter": k % 16 if counter is None else counter, "SensorTime": _st(k),
                          "Ticks0": ticks[0] % 65536, "Ticks1": ticks[1] % 65536})


def steer_frame(k, a, counter=None, crc_fix=True, length=8):
    return _frame(STEER, {"Counter": k % 16 if counter is None else counter, "SensorTime": _st(k), "Alpha": a},
                  crc_fix, length)


def _st(k):
    """SensorTime [s] of tick k as the 20-bit signal holds it."""
    return (k * 1000 % 2 ** 20) * 1e-5


def quantised(a):
    """The Alpha a WMR_STEER frame carries for angle a (cantools encode and decode)."""
    return STEER.decode(STEER.encode({"CRC": 0, "Counter": 0, "SensorTime": 0, "Alpha": a}))["Alpha"]


def _frame(msg, sig, crc_fix=True, length=8):
    data = bytearray(msg.encode({"CRC": 0, **sig}, scaling=True, strict=False))
    if crc_fix:
        data[0] = Crc8SaeJ1850.calc(bytes(data[1:]) + (msg.frame_id & 0xFFFF).to_bytes(2, "little"))
    return transmit(msg.frame_id, bytes(data[:length]))


def _feed(node, t, payload):
    node.step_to(t)
    node.s.enterEventMode()
    if payload:
        node.rx("Can", payload)
    out = {v: node.get(v) for v in ("x", "y", "phi", "v", "omega", "var_x", "var_phi", "alpha") if v in node.vr}
    node.s.updateDiscreteStates()
    node.s.enterStepMode()
    return out


def test_frame_order_within_an_event_does_not_matter(fmus):
    """WMR_STEER before or after WMR_ENC_01 of the same tick in one Rx_Data: the same pose, bit for bit."""
    a_then_e = Node(fmus["TricycleOdometryCan"], "a")
    e_then_a = Node(fmus["TricycleOdometryCan"], "b")
    try:
        for k in range(60):
            t, ticks, st = k * 0.01, (math.floor(300.0 * k + 20 * math.sin(k)), 0), steer_frame(k, alpha(k * 0.01))
            ga = _feed(a_then_e, t, st + enc01(k, ticks))
            gb = _feed(e_then_a, t, enc01(k, ticks) + st)
            assert ga == gb, (k, ga, gb)
        assert abs(ga["phi"]) > 0.1 and a_then_e.get("accepted") == 120
    finally:
        a_then_e.free()
        e_then_a.free()


def test_steering_frame_checks_and_stale(fmus):
    """The bridge's checks on WMR_STEER: bad CRC, bad length, duplicate, late, counter gap, implausible time
    step, unknown id; stale after timeout without one (while the encoder frames go on), fresh again after."""
    node = Node(fmus["TricycleOdometryCan"], "t", {"timeout": 0.05})
    ticks = lambda k: (37 * k, 0)  # noqa: E731
    try:
        for k in range(5):
            _feed(node, k * 0.01, enc01(k, ticks(k)) + steer_frame(k, 0.1 * k))
        assert node.get("alpha") == quantised(0.4)
        seq = [  # (k, steer payload, counter expected to grow)
            (5, steer_frame(5, -0.3, crc_fix=False), "bad_checksum"),
            (6, steer_frame(6, -0.3, length=7), "bad_length"),
            (7, steer_frame(4, 0.4), "duplicate"),   # the last accepted again: same counter and sensor time
            (8, steer_frame(3, -0.3), "late"),
            (9, steer_frame(9 + 60, -0.3), "implausible"),  # 60 cycles ahead > max_time_step 50
            (10, transmit(261, bytes(8)), "unknown_id"),
        ]
        names = ("bad_checksum", "bad_length", "duplicate", "late", "implausible", "unknown_id", "counter_gap")
        for k, payload, grows in seq:
            before = {n: node.get(n) for n in names}
            _feed(node, k * 0.01, enc01(k, ticks(k)) + payload)
            after = {n: node.get(n) for n in names}
            assert {n for n in names if after[n] != before[n]} == {grows} and after[grows] == before[grows] + 1, k
            assert node.get("alpha") == pytest.approx(0.4, abs=1e-12)  # none of them was taken
        assert node.get("stale") == 1 and node.get("is_stale")  # rejected frames do not refresh: 0.10 - 0.04 > 0.05
        _feed(node, 0.11, enc01(11, ticks(11)) + steer_frame(11, -0.25))  # 5..10 missed: counter_gap 6
        assert node.get("counter_gap") == 6 and node.get("alpha") == pytest.approx(-0.25, abs=1e-12)
        assert not node.get("is_stale") and node.get("stale") == 1
        for k in range(12, 17):  # encoder only
            _feed(node, k * 0.01, enc01(k, ticks(k)))
        assert node.get("stale") == 1 and not node.get("is_stale")  # 0.16 - 0.11 = timeout: not yet
        _feed(node, 0.17, enc01(17, ticks(17)))
        assert node.get("stale") == 2 and node.get("is_stale")  # 0.17 - 0.11 > 0.05
        _feed(node, 0.18, enc01(18, ticks(18)) + steer_frame(18, 0.2))
        assert node.get("stale") == 2 and not node.get("is_stale") and node.get("alpha") == pytest.approx(0.2, abs=1e-12)
        assert node.get("accepted") == 19 + 5 + 2 and node.get("counter_gap") == 6 + 6
        assert node.get("clock_resync") == 0 and node.get("waiting_aux") == 0
    finally:
        node.free()


def test_no_steering_yet_waits(fmus):
    """Encoder frames before any WMR_STEER: counted in waiting_aux, the pose stays at the start; from the first
    steering angle on, the node equals the TricycleOdometry FMU started at that sample."""
    node = Node(fmus["TricycleOdometryCan"], "w")
    ref = Reference(fmus, "TricycleOdometry", {})
    cnt = lambda k: math.floor(250.0 * k + 15.0 * math.sin(0.3 * k))  # noqa: E731
    try:
        for k in range(4):
            got = _feed(node, k * 0.01, enc01(k, (cnt(k), 0)))
            assert (got["x"], got["y"], got["phi"]) == (0.0, 0.0, 0.0)
        assert node.get("waiting_aux") == 3  # sample 0 latches; 1..3 find no angle and latch again
        for k in range(4, 40):
            a = alpha(k * 0.01)
            got = _feed(node, k * 0.01, enc01(k, (cnt(k), 0)) + steer_frame(k, a))
            a_q = quantised(a)
            if k == 4:
                assert node.get("waiting_aux") == 4 and got["x"] == 0.0  # the frame of 4 came after its sample
                ref.step(k * 0.01, ("count_S",), [cnt(k)], a_q)
                continue
            want = ref.step(k * 0.01, ("count_S",), [cnt(k)], a_q)
            for v in ("x", "y", "phi", "v", "omega", "var_x", "var_phi"):
                assert got[v] == want[v], (k, v)
        assert node.get("waiting_aux") == 4 and abs(got["phi"]) > 0.05
    finally:
        ref.free()
        node.free()


def test_omni3_ignores_the_fourth_slot_and_gates_the_third(fmus):
    """Omni3OdometryCan reads Ticks0..2: a jump in the unused Ticks3 is accepted and moves nothing; a jump in
    Ticks2 (wheel 3) beyond max_speed is implausible."""
    enc23 = DBC.get_message_by_name("WMR_ENC_23")
    node = Node(fmus["Omni3OdometryCan"], "o")

    def frames(k, t2, t3):
        return enc01(k, (10 * k, 20 * k)) + _frame(enc23, {"Counter": k % 16, "SensorTime": k * 0.01,
                                                           "Ticks2": t2 % 65536, "Ticks3": t3 % 65536})
    try:
        _feed(node, 0.0, frames(0, 0, 0))
        a = _feed(node, 0.01, frames(1, -15, 0))
        b = _feed(node, 0.02, frames(2, -30, 30000))  # Ticks3 jumps
        assert node.get("implausible") == 0 and node.get("accepted") == 6 and b["x"] != a["x"]
        assert node.get("distance_2") == pytest.approx(node.get("r") * 2 * math.pi * -30 / 1024, rel=1e-12)
        _feed(node, 0.03, frames(3, 20000, 30000))  # wheel 3: 20030 counts in 10 ms
        assert node.get("implausible") == 1 and node.get("incomplete") == 0
    finally:
        node.free()


@pytest.mark.parametrize("n, steer, ids", [(1, True, [256, 260]), (3, False, [256, 257]), (3, True, [256, 257, 260])])
def test_encoder_frames_of_one_and_three_wheels_and_steering(fmus, n, steer, ids):
    """WheelEncoderCan n_wheels 1 or 3 (+ steer): the used Ticks slots carry the counts, the others 0; WMR_STEER
    carries round(alpha / 0.0001) (cantools), counter and SensorTime; CRC by crccheck."""
    enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": n, "steer": steer})
    try:
        for k in range(1, 25):
            t = k * 0.01
            enc.step_to(t)
            enc.s.enterEventMode()
            th = (3.0 * t, -5.0 * t, 700.0 * t, 9.0)
            for i in range(4):
                enc.set(f"theta_{i}", th[i])
            enc.set("alpha", alpha(t) * 5.0)  # up to 2.5 rad: both signs, far from 0
            enc.tick("Can")
            ops = parse_ops(enc.tx("Can"))
            enc.s.updateDiscreteStates()
            enc.s.enterStepMode()
            assert [f["id"] for _, f in ops] == ids and all(crc_ok(f["id"], f["data"]) for _, f in ops)
            for _, f in ops:
                msg = DBC.get_message_by_frame_id(f["id"])
                sig = msg.decode(f["data"], scaling=False)
                assert sig["Counter"] == (k - 1) % 16 and sig["SensorTime"] == round(t / 1e-5)
                if f["id"] == 260:
                    assert sig["Alpha"] == round(alpha(t) * 5.0 / 1e-4)
                    continue
                for w in ((0, 1) if f["id"] == 256 else (2, 3)):
                    want = math.floor(th[w] * 1024 / (2 * math.pi)) % 65536 if w < n else 0
                    assert sig[f"Ticks{w}"] == want, (k, w)
        assert enc.get("frames_sent") == 24 * len(ids)
    finally:
        enc.free()


@pytest.mark.parametrize("bad", [3.5, -3.3, float("nan")])
def test_steering_angle_out_of_the_signal_range_is_an_error(fmus, bad):
    enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": 1, "steer": True})
    try:
        enc.step_to(0.01)
        enc.s.enterEventMode()
        enc.set("alpha", bad)
        enc.tick("Can")
        with pytest.raises(Exception):
            enc.tx("Can")
            enc.s.updateDiscreteStates()
        assert any(st == 3 and "alpha" in m and "[-3.2768, 3.2767]" in m for st, m in enc.log), enc.log
    finally:
        enc.free()


@pytest.mark.parametrize("name", ["AckermannOdometryCan", "Omni3OdometryCan"])
def test_random_and_broken_operations_under_sanitizers(tmp_path, name):
    """The ASan + UBSan fuzz run of test_lsbus_fmus (no warning at -Wall -Wextra, no crash, errors logged)."""
    from test_lsbus_fmus import test_random_and_broken_operations_under_sanitizers as fuzz
    fuzz(tmp_path, name)


def test_steering_pairing_across_the_wrap_with_a_lost_encoder_frame(fmus):
    """Ticks 1040..1060 (the 20-bit SensorTime wraps between 1048 and 1049); the encoder frame of 1049 is lost:
    the update of 1050 takes the angle of 1048 (not the newer wrapped 1049), as the TricycleOdometry FMU
    stepped on the received samples."""
    node = Node(fmus["TricycleOdometryCan"], "w")
    ref = Reference(fmus, "TricycleOdometry", {})
    cnt = lambda k: math.floor(300.0 * (k - 1040) + 25.0 * math.sin(0.2 * k))  # noqa: E731
    try:
        for k in range(1040, 1061):
            a = 0.6 * math.sin(0.7 * k)  # a new angle every tick, up to 0.6 rad
            got = _feed(node, k * 0.01, (b"" if k == 1049 else enc01(k, (cnt(k), 0))) + steer_frame(k, a))
            if k == 1049:
                continue
            want = ref.step(k * 0.01, ("count_S",), [cnt(k)], quantised(a))
            for v in ("x", "y", "phi", "v", "omega", "var_x", "var_phi"):
                assert got[v] == want[v], (k, v)
        assert node.get("counter_gap") == 1 and node.get("late") == 0 and node.get("accepted") == 41
        assert abs(got["phi"]) > 0.05
    finally:
        ref.free()
        node.free()
