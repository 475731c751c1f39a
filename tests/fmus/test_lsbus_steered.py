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
from test_lsbus_fmus import DBC, ODO_OUT, OUT, Fmu, _unzip, crc_ok, parse_ops, transmit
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


class SteerChain:
    """WheelEncoderCan (n wheels, steer) -> [CanBus] -> <Drive>OdometryCan, events on a 1 ns grid (as Chain of
    test_lsbus_fmus). rows: (t, outputs) after each event where the node accepted a frame; steer_sent: the
    WMR_STEER payloads the encoder sent, by tick; to_odo: operations delivered to the node."""

    def __init__(self, fmus, odo, n, steer, odo_params=None, bus_params=None):
        self.n = n
        self.enc = Fmu(fmus["WheelEncoderCan"], "enc", {"n_wheels": n, "steer": steer})
        self.odo = Node(fmus[odo], "odo", odo_params)
        self.out = [v for v in (*ODO_OUT, "alpha") if v in self.odo.vr] + [f"distance_{i}" for i in range(n)]
        self.bus = Fmu(fmus["CanBus"], "bus", bus_params) if bus_params is not None else None
        self.parts = [p for p in (self.enc, self.bus, self.odo) if p is not None]
        self.steer = steer
        self.rows, self.sent, self.to_odo, self.deliveries = [], [], [], []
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
        before = self.odo.get("accepted")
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

    def run(self, stop_ns):
        t_ns = 0
        while t_ns <= stop_ns:
            self.event(t_ns)
            nxt = (t_ns // 10_000_000 + 1) * 10_000_000
            if self.bus_due is not None and t_ns < self.bus_due < nxt:
                nxt = self.bus_due
            t_ns = nxt
        return self

    def steer_sent(self):
        """[(t, Alpha [rad])] of the WMR_STEER frames the encoder sent, decoded by cantools."""
        return [(t, STEER.decode(f["data"])["Alpha"]) for t, ops in self.sent
                for kind, f in ops if kind == "Transmit" and f["id"] == 260]

    def free(self):
        for p in self.parts:
            p.free()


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
    ref_name, inputs = REFS[node]
    n, steered = len(inputs), node in STEERED
    ch = SteerChain(fmus, node, n, steered, case).run(3_000_000_000)
    ref = Reference(fmus, ref_name, case)
    try:
        steer = dict(ch.steer_sent())
        if steered:
            assert len(steer) == 301
            for t, a in steer.items():  # the frame's Alpha is the angle to 0.0001 rad (cantools decode)
                assert abs(a - alpha(t)) <= 0.5e-4 + 1e-12
        else:
            assert steer == {}
        # one event per 10 ms: the encoder frame(s) and the WMR_STEER frame of a tick in one Rx_Data
        assert len(ch.rows) == 301
        assert ch.odo.get("accepted") == 301 * ((n + 1) // 2 + steered)
        for k, (t, got) in enumerate(ch.rows):
            want = ref.step(t, inputs, counts(t, n), steer.get(t))
            for v in ref.outs:
                assert got[v] == want[v], (k, t, v, got[v], want[v])
            if steered:
                assert got["alpha"] == steer[t]
        last = ch.rows[-1][1]
        r = ch.odo.get("r")
        for i, dn in enumerate(a - b for a, b in zip(counts(3.0, n), counts(0.0, n))):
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
