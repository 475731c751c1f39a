"""An FMU Manipulation Toolbox 2.0 LS-BUS container (co_sim.export / the toolbox API) run in fmpy against co_sim.

Issue 16: "an FMU Manipulation Toolbox LS-BUS container of encoder + bus + odometry runs in fmpy and gives the
co_sim result". With fmu-manipulation-toolbox 2.0 this is BLOCKED by the toolbox (docs/can_lsbus.md, "FMU
Manipulation Toolbox containers"): its builder schedules only ``countdown`` clocks, so our nodes' ``constant``
Tx_Clock never ticks inside the container; and its runtime never delivers a Binary clocked by a clock it
schedules itself (a bus simulation's countdown Tx_Clock), so no receiver behind a bus gets a frame whatever
clock kind the nodes use. Each test runs the real container and the co_sim run of the same system, compares
them where the container works, and reports xfail only when the container shows exactly that defect (the
co_sim run then exchanges frames, the container none); any other difference fails.

The ``patched`` tests build the same containers with third_party/fmu_manipulation_toolbox/ls-bus-clocks.patch
(tests/cosim/toolbox_runtime.py: patched builder copy, patched runtime built with gcc) and require the co_sim
result; with countdown nodes they pass.
"""

from __future__ import annotations

import importlib.util
import math
import re
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from co_sim.component import Component, Variable
from co_sim.export import ExportWarning
from co_sim.system import System

import lsbus_examples

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("fmu_manipulation_toolbox.container.builder")

BLOCKED_CLOCKS = ("FMU Manipulation Toolbox 2.0 schedules only countdown clocks (container/builder.py: ClockList gets "
                  "a link's target only if intervalVariability == 'countdown'): the constant Tx_Clock of "
                  "WheelEncoderCan never ticks in the container (docs/can_lsbus.md)")
BLOCKED_DELIVERY = ("FMU Manipulation Toolbox 2.0 runtime drops every Binary clocked by a clock it schedules, a "
                    "countdown Tx_Clock (container.c container_proceed_event reads it, container_clocks_deactivate "
                    "clears the clock before container_update_discrete_state -> fmu_set_clocked_inputs, which sets "
                    "only inputs whose clock is active): no receiver gets those frames (docs/can_lsbus.md)")

POSE = ("x", "y", "phi", "v", "omega", "var_x", "var_y", "var_phi")


ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ours():
    """The catalog's nodes (constant Tx_Clock) and CanBus, and key "countdown": the nodes with tx_clock="countdown"."""
    from wmr_fmu.fmi.definition import parameter
    from wmr_fmu.fmi.lsbus import odometry_can
    from wmr_fmu.native import build
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler to build the native FMUs")
    out = build.DIST.parent / "native-lsbus-linux64" / "fmi3"
    paths = {n: build.build_one(n, 3, out=out, platforms="linux64")
             for n in ("WheelEncoderCan", "CanBus", "DiffDriveOdometryCan")}
    spec = importlib.util.spec_from_file_location("wheel_encoder_can",
                                                  ROOT / "fmus" / "WheelEncoderCan" / "definition.py")
    enc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(enc)
    odo = odometry_can("DiffDriveOdometryCan", "DiffDrive", "docs/models.md §4",
                       [parameter("r", 0.05, "m", "wheel radius", gt=0.0),
                        parameter("L", 0.3, "m", "wheel separation", gt=0.0)],
                       wheels=("left", "right"), tx_clock="countdown")
    cd = out.parent.parent / "native-lsbus-countdown-linux64" / "fmi3"
    paths["countdown"] = dict(paths, WheelEncoderCan=build.build_one(
        "WheelEncoderCan", 3, out=cd, defn=enc.make("countdown"), platforms="linux64"),
        DiffDriveOdometryCan=build.build_one("DiffDriveOdometryCan", 3, out=cd, defn=odo, platforms="linux64"))
    return paths


def wheel_angles(t):
    """Wheel angles [rad] of a turning robot."""
    return 40.0 * t + 3.0 * math.sin(2.0 * t), 62.0 * t + 0.1 * t * t


class Wheels(Component):
    """theta_L, theta_R = wheel_angles(t) after the step [t, t + h]: what the container's encoder sees at an
    event at t + h, where its inputs are still those the importer set for the step [t, t + h]."""

    name = "wheels"
    variables = {"theta_L": Variable("theta_L", "output", "Real", "rad", depends_on=()),
                 "theta_R": Variable("theta_R", "output", "Real", "rad", depends_on=())}

    def do_step(self, t, h):
        a, b = wheel_angles(t)
        self.set_output("theta_L", a)
        self.set_output("theta_R", b)


def chain(ours, wheels):
    s = System("lsbus_container")
    if wheels:
        s.add_component(Wheels())
    s.add_fmu("enc", ours["WheelEncoderCan"])
    s.add_fmu("bus", ours["CanBus"])
    s.add_fmu("odo", ours["DiffDriveOdometryCan"])
    if wheels:
        s.connect("wheels.theta_L", "enc.theta_0")
        s.connect("wheels.theta_R", "enc.theta_1")
    s.connect_bus("bus", "enc", "odo")
    return s


SIGNALS = [f"odo.{n}" for n in POSE] + ["odo.accepted", "odo.frames_rx", "enc.frames_sent", "bus.frames_delivered"]


def enc_frames(result):
    """(t [s], Ticks 32|16 and 48|16, SensorTime 12|20) of the CAN Transmit operations the encoder sent; the
    operation read with the layout of fmi3LsBusCan.h (header opCode, length; id, ide, rtr, dataLength; data)."""
    out = []
    for t, src, dst, d in result.bus_trace:
        if src == "enc.Can.Tx_Data" and d:
            code, length, _id, _ide, _rtr, n = struct.unpack_from("<IIIBBH", d)
            assert (code, length, n) == (0x10, 24, 8)
            p = int.from_bytes(d[16:24], "little")
            out.append((t, p >> 32, (p >> 12) & 0xFFFFF))
    return out


def test_countdown_nodes_in_co_sim(ours):
    """tx_clock="countdown": the encoder sends every 10 ms from 10 ms on (its fmi3GetIntervalDecimal), the same
    samples as the constant clock's frames after the first; the odometry starts from the frame of 10 ms, so its
    heading and wheel travels are the constant run's minus their values at that frame."""
    from fmpy.validation import validate_fmu
    for n in ("WheelEncoderCan", "DiffDriveOdometryCan"):
        assert validate_fmu(str(ours["countdown"][n])) == [], n
    T, h = 0.5, 1e-3
    rec = ("odo.phi", "odo.distance_0", "odo.distance_1", "odo.accepted", "odo.counter_gap", "enc.frames_sent")
    runs = {}
    for kind, fmus in (("constant", ours), ("countdown", ours["countdown"])):
        s = chain(fmus, wheels=True)
        s.record(*rec)
        runs[kind] = s.run(stop=T, step=h, algorithm="jacobi")
    a, b = runs["constant"], runs["countdown"]
    fa, fb = enc_frames(a), enc_frames(b)
    assert [t for t, *_ in fa] == pytest.approx([0.01 * k for k in range(51)], abs=1e-12)
    assert [t for t, *_ in fb] == pytest.approx([0.01 * k for k in range(1, 51)], abs=1e-12)
    assert [f[1:] for f in fb] == [f[1:] for f in fa[1:]]
    assert a["odo.accepted"][-1] == 50 and b["odo.accepted"][-1] == 49 and b["odo.counter_gap"][-1] == 0
    first = int(np.flatnonzero(np.diff(b["odo.accepted"]) > 0)[0]) + 1  # row of the frame of 10 ms (+0.27 ms)
    assert first == 11 and a["odo.accepted"][first] == 2
    for n in ("odo.phi", "odo.distance_0", "odo.distance_1"):
        np.testing.assert_allclose(b[n][first:], a[n][first:] - a[n][first], rtol=0, atol=1e-12, err_msg=n)
    assert abs(b["odo.phi"][-1]) > 0.5


@pytest.mark.parametrize("tx_clock", ["constant", "countdown"])
def test_container_of_encoder_bus_odometry_gives_the_co_sim_result(ours, tmp_path, tx_clock):
    T, h = 0.5, 1e-3
    fmus = ours if tx_clock == "constant" else ours["countdown"]
    ref = chain(fmus, wheels=True)
    ref.record(*SIGNALS)
    want = ref.run(stop=T, step=h, algorithm="jacobi")
    n_frames = int(want["odo.accepted"][-1])
    assert n_frames >= 45 and want["enc.frames_sent"][-1] > n_frames  # co_sim: the frames get through

    s = chain(fmus, wheels=False)
    s.record(*SIGNALS)
    with pytest.warns(ExportWarning, match=r"8 Clock/Binary connections .*passes no bus operation"):
        fmu = s.export_fmu(tmp_path / "lsbus_container.fmu", fmi=3, step=h,
                           inputs=["enc.theta_0", "enc.theta_1"], check_init=False)
    t = np.arange(int(round(T / h)) + 1) * h
    table = np.zeros(len(t), dtype=[("time", float), ("enc.theta_0", float), ("enc.theta_1", float)])
    table["time"] = t
    table["enc.theta_0"], table["enc.theta_1"] = np.array([wheel_angles(float(x)) for x in t]).T  # as Wheels
    got = fmpy.simulate_fmu(str(fmu), stop_time=T, step_size=h, output_interval=h, input=table, output=SIGNALS)
    np.testing.assert_allclose(got["time"], want["time"], rtol=0, atol=1e-12)

    if tx_clock == "constant" and got["enc.frames_sent"][-1] == 0 and got["odo.accepted"][-1] == 0:
        pytest.xfail(BLOCKED_CLOCKS)
    if tx_clock == "countdown":
        # the toolbox ticks the countdown clock as co_sim does: the encoder sends the same frames at the same rows
        np.testing.assert_array_equal(got["enc.frames_sent"], want["enc.frames_sent"])
        if got["bus.frames_delivered"][-1] == 0 and got["odo.frames_rx"][-1] == 0:
            pytest.xfail(BLOCKED_DELIVERY)
    assert got["odo.accepted"][-1] > 0, "the odometry in the container accepted no frame"
    for name in ("odo.accepted", "odo.frames_rx", "enc.frames_sent", "bus.frames_delivered"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in POSE:
        np.testing.assert_allclose(got[f"odo.{name}"], want[f"odo.{name}"], rtol=0, atol=1e-9, err_msg=name)


def _examples_system(ex):
    """The LS-BUS examples' two triggered-output nodes on their bus simulation, in co_sim."""
    ref = System("ls")
    for n in ("n1", "n2"):
        ref.add_fmu(n, ex["can-node-triggered-output"])
    ref.add_fmu("bus", ex["can-bus-simulation"])
    ref.connect_bus("bus", "n1", "n2")
    return ref


def _examples_container_logs(ex, tmp_path, container_cls, runtime=None):
    """The same system as a toolbox container (built by container_cls; runtime: a container.so put in its
    place), run 1 s in fmpy; returns its log messages."""
    work = tmp_path / "parts"
    work.mkdir()
    shutil.copyfile(ex["can-bus-simulation"], work / "bus.fmu")
    for n in ("n1", "n2"):
        shutil.copyfile(ex["can-node-triggered-output"], work / f"{n}.fmu")
    c = container_cls("examples", work, fmi_version=3)
    for n in ("bus", "n1", "n2"):
        c.get_fmu(f"{n}.fmu")
    c.add_link("n1.fmu", "CanChannel", "bus.fmu", "Node1")
    c.add_link("n2.fmu", "CanChannel", "bus.fmu", "Node2")
    c.make_fmu(tmp_path / "examples.fmu", step_size=0.1)
    if runtime is not None:
        import toolbox_runtime
        toolbox_runtime.substitute_runtime(tmp_path / "examples.fmu", runtime)
    logs = []

    def log(*a):
        m = a[-1]
        logs.append(m.decode("utf-8", "replace") if isinstance(m, bytes) else str(m))

    fmpy.simulate_fmu(str(tmp_path / "examples.fmu"), stop_time=1.0, step_size=0.1, output_interval=0.1,
                      logger=log, debug_logging=True)
    return logs


def test_container_of_the_lsbus_examples_delivers_the_bus_frames(tmp_path):
    """The toolbox's own LS-BUS setup (its docs/user-guide/fmucontainer/ls-bus.md: the LS-BUS examples' two
    triggered-output nodes on their bus simulation, one container) against co_sim: the nodes must log the
    frames the bus delivered to them ("Received CAN frame", App.c) as often as in co_sim."""
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler (cc/gcc) to build the FMI-LS-BUS examples")
    from fmu_manipulation_toolbox.container.builder import FMUContainer

    ex = lsbus_examples.build(ROOT / "tmp" / "cache")
    ref = _examples_system(ex)
    res = ref.run(stop=1.0, step=0.1)
    want = {n: ref.instances[n].component.log().count("Received CAN frame with ID 1") for n in ("n1", "n2")}
    sent = sum(1 for _, src, _, _ in res.bus_trace if src.startswith("n") and src.endswith("Tx_Data"))
    assert want == {"n1": 3, "n2": 3} and sent > 0

    logs = _examples_container_logs(ex, tmp_path, FMUContainer)
    got = {n: sum(1 for m in logs if re.match(rf"{n}\.fmu: Received CAN frame with ID 1", m)) for n in ("n1", "n2")}
    bus_rx = sum(1 for m in logs if m.startswith("bus.fmu: Received CAN frame with ID 1"))
    bus_tx = sum(1 for m in logs if m.startswith("bus.fmu: Sending CAN frame with ID 1"))
    assert bus_rx == 6 and bus_tx == 6  # node -> bus works in the container: the nodes' triggered output clocks
    if got == {"n1": 0, "n2": 0} and not any(re.match(r"n\d\.fmu: Set RX buffer", m) for m in logs):
        pytest.xfail(BLOCKED_DELIVERY)
    assert got == want


# --- FMU Manipulation Toolbox 2.0 + third_party/fmu_manipulation_toolbox/ls-bus-clocks.patch ---------------------

@pytest.fixture(scope="module")
def patched_toolbox():
    """(patched container.so, patched builder module); skip without gcc."""
    import toolbox_runtime
    if shutil.which("gcc") is None:
        pytest.skip("no gcc to build the patched container runtime")
    return toolbox_runtime.runtime(ROOT / "tmp" / "cache"), toolbox_runtime.patched_builder()


@pytest.mark.parametrize("bit_rate", [500000, 250000])
def test_patched_container_of_encoder_bus_odometry_gives_the_co_sim_result(ours, tmp_path, patched_toolbox,
                                                                           monkeypatch, bit_rate):
    """Countdown nodes + CanBus in a container built by the patched builder (the bus's Rx_Clocks connected) and
    run by the patched runtime (Binaries of scheduled clocks delivered) in fmpy: the co_sim result, frame for
    frame (counts equal at every 1 ms row) and the pose to 1e-9. At 250 kbit/s a frame takes 0.54 ms, so the
    third frame queued at 20 ms ends at 21.08 ms, after the container step's end (the patch's hunk for a cut
    step)."""
    import fmu_manipulation_toolbox.container.builder as stock
    import toolbox_runtime
    so, builder = patched_toolbox
    T, h = 0.5, 1e-3
    fmus = ours["countdown"]
    ref = chain(fmus, wheels=True)
    ref.set_parameters("bus", {"bit_rate": bit_rate})
    ref.record(*SIGNALS)
    want = ref.run(stop=T, step=h, algorithm="jacobi")
    n_frames = int(want["odo.accepted"][-1])
    assert n_frames >= 45 and want["bus.frames_delivered"][-1] >= n_frames

    s = chain(fmus, wheels=False)
    s.set_parameters("bus", {"bit_rate": bit_rate})
    s.record(*SIGNALS)
    monkeypatch.setattr(stock, "FMUContainer", builder.FMUContainer)
    with pytest.warns(ExportWarning):
        fmu = s.export_fmu(tmp_path / "lsbus_container.fmu", fmi=3, step=h,
                           inputs=["enc.theta_0", "enc.theta_1"], check_init=False)
    toolbox_runtime.substitute_runtime(fmu, so)
    t = np.arange(int(round(T / h)) + 1) * h
    table = np.zeros(len(t), dtype=[("time", float), ("enc.theta_0", float), ("enc.theta_1", float)])
    table["time"] = t
    table["enc.theta_0"], table["enc.theta_1"] = np.array([wheel_angles(float(x)) for x in t]).T  # as Wheels
    got = fmpy.simulate_fmu(str(fmu), stop_time=T, step_size=h, output_interval=h, input=table, output=SIGNALS)
    np.testing.assert_allclose(got["time"], want["time"], rtol=0, atol=1e-12)
    assert got["odo.accepted"][-1] > 0, "the odometry in the patched container accepted no frame"
    for name in ("odo.accepted", "odo.frames_rx", "enc.frames_sent", "bus.frames_delivered"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in POSE:
        np.testing.assert_allclose(got[f"odo.{name}"], want[f"odo.{name}"], rtol=0, atol=1e-9, err_msg=name)


def test_patched_container_of_the_lsbus_examples_delivers_the_bus_frames(tmp_path, patched_toolbox):
    """The toolbox's own LS-BUS setup (the LS-BUS examples' two triggered-output nodes on their bus simulation)
    built by the patched builder and run by the patched runtime: each node logs the frames the bus delivered
    ("Received CAN frame", App.c) as often as in co_sim, and the bus as many as in co_sim."""
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler (cc/gcc) to build the FMI-LS-BUS examples")
    so, builder = patched_toolbox
    ex = lsbus_examples.build(ROOT / "tmp" / "cache")
    ref = _examples_system(ex)
    ref.run(stop=1.0, step=0.1)
    want = {n: ref.instances[n].component.log().count("Received CAN frame with ID 1") for n in ("n1", "n2")}
    want_bus = ref.instances["bus"].component.log().count("Received CAN frame with ID 1")
    assert want == {"n1": 3, "n2": 3} and want_bus == 6

    logs = _examples_container_logs(ex, tmp_path, builder.FMUContainer, so)
    got = {n: sum(1 for m in logs if re.match(rf"{n}\.fmu: Received CAN frame with ID 1", m)) for n in ("n1", "n2")}
    assert sum(1 for m in logs if m.startswith("bus.fmu: Received CAN frame with ID 1")) == want_bus
    assert got == want
