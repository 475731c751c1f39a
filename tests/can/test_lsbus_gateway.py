"""The LS-BUS gateway: an FMI-LS-BUS CAN node in co_sim <-> a python-can bus.

The node is the LS-BUS examples' can-node-triggered-output FMU (built from the fetched sources,
tests/cosim/lsbus_examples.py): it sends id 0x1, data 01 02 03 04 every 0.3 s (App.c) and logs
each CAN frame it receives. The bus side is a python-can virtual bus read by a second handle.
"""

from __future__ import annotations

import sys
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "cosim"))
import lsbus_examples  # noqa: E402

from can_bridge.lsbus_gateway import LsBusGateway  # noqa: E402
from co_sim.system import System  # noqa: E402


@pytest.fixture(scope="module")
def node_fmu():
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler (cc/gcc) to build the FMI-LS-BUS examples")
    return lsbus_examples.build(ROOT / "tmp" / "cache")["can-node-triggered-output"]


def app_c_times(h, stop):
    """Grid times at which App.c sends (NextTransmitTime += 0.3 while <= the step's end)."""
    out, nxt = [], 0.3
    for k in range(1, int(round(stop / h)) + 1):
        if nxt <= k * h:
            out.append(k * h)
            while nxt <= k * h:
                nxt += 0.3
    return out


def drain(bus):
    out = []
    while (m := bus.recv(timeout=0.05)) is not None:
        out.append(m)
    return out


def test_node_frames_reach_the_bus_and_bus_frames_reach_the_node(node_fmu):
    ch = f"lsgw-{uuid.uuid4().hex[:8]}"
    gw_bus = can.Bus(interface="virtual", channel=ch)
    peer = can.Bus(interface="virtual", channel=ch)
    try:
        peer.send(can.Message(arbitration_id=0x123, data=b"\xaa\xbb", is_extended_id=False))
        peer.send(can.Message(arbitration_id=0x1ABCDE, data=bytes(range(8)), is_extended_id=True))
        s = System("gw")
        s.add_fmu("node", node_fmu)
        import collections
        s.instances["node"].component._log = collections.deque()  # the whole FMU log (Trace floods 200 lines)
        gw = LsBusGateway("gw", bus=gw_bus)
        s.add_component(gw)
        s.connect_bus("gw", "node")
        h, stop = 1e-3, 1.0
        res = s.run(stop=stop, step=h)
        got = drain(peer)
    finally:
        gw_bus.shutdown()
        peer.shutdown()
    times = app_c_times(h, stop)
    assert len(times) == 3
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == [(1, False, b"\x01\x02\x03\x04")] * 3
    assert [round(t, 12) for t, *_ in gw.sent] == [round(t, 12) for t in times]
    # each sent frame is confirmed to the node in the same event; configuration ops are not forwarded
    from co_sim.lsbus import parse_can
    to_node = [(t, parse_can(d)) for t, src, dst, d in res.bus_trace if dst == "node.CanChannel.Rx_Data"]
    confirms = [t for t, ops in to_node for op in ops if op["op"] == 0x20 and op["id"] == 1]
    assert [round(t, 12) for t in confirms] == [round(t, 12) for t in times]
    assert gw.counters["ignored_operations"] == 2  # baud rate + arbitration-lost behaviour (App_Instantiate)
    # the two frames from the bus reach the node after the first step, as Transmit operations
    frames = [(t, op["id"], op["ide"], op["data"]) for t, ops in to_node for op in ops if op["op"] == 0x10]
    assert frames == [(pytest.approx(h), 0x123, 0, b"\xaa\xbb"), (pytest.approx(h), 0x1ABCDE, 1, bytes(range(8)))]
    log = s.instances["node"].component.log()
    assert "Received CAN frame with ID 291 and length 2" in log
    assert "Received CAN frame with ID 1752286 and length 8" in log
    assert res["gw.frames_sent"][-1] == 3 and res["gw.frames_received"][-1] == 2


def test_paced_run_follows_the_wall_clock(node_fmu):
    ch = f"lsgw-{uuid.uuid4().hex[:8]}"
    peer = can.Bus(interface="virtual", channel=ch)
    try:
        s = System("gw")
        s.add_fmu("node", node_fmu)
        gw = LsBusGateway("gw", config={"interface": "virtual", "channel": ch}, pace=True, rt_factor=2.0)
        s.add_component(gw)
        s.connect_bus("gw", "node")
        w0 = time.perf_counter()
        s.run(stop=0.7, step=1e-2)
        wall = time.perf_counter() - w0
        got = drain(peer)
    finally:
        peer.shutdown()
    assert wall >= 0.35 - 1e-3  # 0.7 s simulated at twice real time
    assert len(got) == 2
    # the frame of simulation time t went out at wall time t / rt_factor after the start
    walls = [w for t, w, *_ in gw.sent]
    assert walls[1] - walls[0] == pytest.approx(0.3 / 2.0, abs=0.05)


def test_hil_cli_runs_an_lsbus_system_against_a_bus(node_fmu, tmp_path, capsys):
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps.canbridge import main
    s = System("one")
    s.add_fmu("node", node_fmu)
    ssp = export_ssp(s, tmp_path / "one.ssp", step=1e-3, stop=0.7)
    ch = f"lsgw-{uuid.uuid4().hex[:8]}"
    peer = can.Bus(interface="virtual", channel=ch)
    try:
        rc = main(["hil", str(ssp), "--lsbus", "node", "--interface", "virtual", "--channel", ch,
                   "--rt-factor", "100"])
        got = drain(peer)
    finally:
        peer.shutdown()
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(1, b"\x01\x02\x03\x04")] * 2
    assert "2 frames sent" in out.out
    with pytest.raises(SystemExit) as e:
        main(["hil", str(ssp), "--lsbus", "node.Nope", "--interface", "virtual", "--channel", ch])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--lsbus node.Nope" in err and "no terminal 'Nope'" in err and "Traceback" not in err


# -- our nodes (lsfmu16): WheelEncoderCan on CanBus, through the gateway to can_bridge's estimator ---------
@pytest.fixture(scope="module")
def ours():
    from wmr_fmu.native import build
    if lsbus_examples.compiler() is None:
        pytest.skip("no C compiler to build the native FMUs")
    out = build.DIST.parent / "native-lsbus-linux64" / "fmi3"
    return {n: build.build_one(n, 3, out=out, platforms="linux64")
            for n in ("WheelEncoderCan", "CanBus", "DiffDriveOdometryCan")}


def test_encoder_frames_through_the_gateway_give_the_bridge_the_in_fmu_odometry(ours):
    """WheelEncoderCan -> CanBus -> {DiffDriveOdometryCan, gateway -> virtual bus -> OdometryBridge}:
    the bridge (can_bridge/maps/diffdrive.toml) ends on the pose of the odometry node."""
    import math

    from can_bridge import mapping
    from can_bridge.bridge import OdometryBridge
    from co_sim.component import Component, Variable

    class Wheels(Component):
        name = "wheels"
        variables = {"theta_L": Variable("theta_L", "output", "Real", "rad", depends_on=()),
                     "theta_R": Variable("theta_R", "output", "Real", "rad", depends_on=())}

        def do_step(self, t, h):
            t = t + h  # below the map's 40 rad/s plausibility bound
            self.set_output("theta_L", 10.0 * t + math.sin(2.0 * t))
            self.set_output("theta_R", 15.0 * t + 0.5 * t * t)

    bmap = mapping.load(mapping.builtin("diffdrive"))
    cpr = 4096
    ch = f"lsgw-{uuid.uuid4().hex[:8]}"
    gw_bus = can.Bus(interface="virtual", channel=ch)
    peer = can.Bus(interface="virtual", channel=ch)
    bridge = OdometryBridge(bmap)
    try:
        s = System("enc_gw")
        s.add_component(Wheels())
        s.add_fmu("enc", ours["WheelEncoderCan"], parameters={"cpr": cpr})
        s.add_fmu("odo", ours["DiffDriveOdometryCan"], parameters={"cpr": cpr, "r": 0.05, "L": 0.3})
        s.add_fmu("bus", ours["CanBus"])
        s.add_component(LsBusGateway("gw", bus=gw_bus))
        s.connect("wheels.theta_L", "enc.theta_0")
        s.connect("wheels.theta_R", "enc.theta_1")
        s.connect_bus("bus", "enc", "odo", "gw")
        s.record("odo.x", "odo.y", "odo.phi", "odo.accepted", "gw.frames_sent")
        res = s.run(stop=2.0, step=1e-3, algorithm="gauss-seidel")
        for m in drain(peer):
            bridge.on_message_received(m)
            bridge.drain()
    finally:
        gw_bus.shutdown()
        peer.shutdown()
    n = int(res["odo.accepted"][-1])
    assert n == 200  # frames of 0 .. 1.99 s delivered before the stop
    assert bridge.counters.updates == n and bridge.counters.bad_checksum == 0 and bridge.counters.implausible == 0
    x, y, phi = (float(a) for a in np.asarray(bridge.pose, dtype=float).ravel()[:3])
    assert abs(res["odo.x"][-1]) > 0.5
    assert x == pytest.approx(res["odo.x"][-1], rel=1e-12, abs=1e-12)
    assert y == pytest.approx(res["odo.y"][-1], rel=1e-12, abs=1e-12)
    assert phi == pytest.approx(res["odo.phi"][-1], rel=1e-12, abs=1e-12)


def test_hil_cli_puts_the_reference_lsbus_ssp_on_a_bus(capsys):
    """can-bridge hil examples/lsbus_reference.ssp --lsbus bus: the gateway takes the bus simulation's
    next free terminal; the encoder and odometry frames reach a python-can bus, decodable with wmr.dbc."""
    import cantools

    from wmr_fmu.apps.canbridge import main
    db = cantools.database.load_file(str(ROOT / "can_bridge" / "dbc" / "wmr.dbc"))
    ch = f"lsgw-{uuid.uuid4().hex[:8]}"
    peer = can.Bus(interface="virtual", channel=ch)
    try:
        rc = main(["hil", str(ROOT / "examples" / "lsbus_reference.ssp"), "--lsbus", "bus", "--interface", "virtual",
                   "--channel", ch, "--stop", "1.0", "--rt-factor", "50"])
        got = drain(peer)
    finally:
        peer.shutdown()
    out = capsys.readouterr()
    assert rc == 0, out.err
    names = [db.get_message_by_frame_id(m.arbitration_id).name for m in got]
    assert names.count("WMR_ENC_01") == 100  # frames of 0 .. 0.99 s (the one of 1 s is on the wire at the stop)
    # pose and twist every 20 ms from 20 ms (at t = 0 the node has no frame yet, the one of 1 s is on the wire)
    assert names.count("WMR_ODOM_POSE") == 49 and names.count("WMR_ODOM_TWIST") == 49
    enc = [db.decode_message("WMR_ENC_01", bytes(m.data)) for m in got if m.arbitration_id == 0x100]
    assert [e["Counter"] for e in enc] == [k % 16 for k in range(100)]
    assert [e["SensorTime"] for e in enc] == pytest.approx([0.01 * k for k in range(100)], abs=1e-9)
    assert "hil --lsbus bus: 198 frames sent, 0 received" in out.out  # 100 + 49 + 49


def _netns_ok():
    import shutil
    import subprocess
    if not shutil.which("unshare") or not shutil.which("ip"):
        return False
    return subprocess.run(["unshare", "--net", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _netns_ok(), reason="needs unshare --net and ip (root) for a loopback-only namespace")
def test_hil_lsbus_over_udp_multicast(tmp_path):
    """The reference LS-BUS SSP on python-can's udp_multicast, inside a loopback-only network namespace:
    a listener process gets the encoder frames and sends one frame back, which the gateway delivers."""
    import json
    import subprocess
    import textwrap
    group = "239.74.163.3"
    got = tmp_path / "got.json"
    listener = textwrap.dedent(f"""
        import can, json, time
        bus = can.Bus(interface="udp_multicast", channel="{group}")
        ids, t_end, replied = [], time.time() + 60, False
        last = None
        while time.time() < t_end:
            m = bus.recv(timeout=0.2)
            if m is None:
                if last is not None and time.time() - last > 3.0:
                    break
                continue
            last = time.time()
            ids.append(m.arbitration_id)
            if not replied:
                bus.send(can.Message(arbitration_id=0x7F0, data=b"\\x01\\x02", is_extended_id=False))
                replied = True
        json.dump(ids, open("{got}", "w"))
        bus.shutdown()
    """)
    (tmp_path / "listen.py").write_text(listener)
    py = sys.executable
    script = textwrap.dedent(f"""
        set -e
        ip link set lo up
        ip link set lo multicast on
        ip route add 224.0.0.0/4 dev lo
        {py} {tmp_path}/listen.py &
        L=$!
        sleep 1.0
        {py} -m wmr_fmu.apps.canbridge hil {ROOT}/examples/lsbus_reference.ssp --lsbus bus \\
            --interface udp_multicast --channel {group} --stop 1.0 --rt-factor 1
        wait $L
    """)
    r = subprocess.run(["unshare", "--net", "bash", "-c", script], capture_output=True, text=True, timeout=120,
                       cwd=ROOT, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr[-3000:]
    ids = json.loads(got.read_text())
    assert ids.count(0x100) == 100 and ids.count(0x300) == 49
    # udp_multicast hands the gateway its own 198 frames back: dropped, not fed into the system again
    assert "198 frames sent, 1 received" in r.stdout and "198 own echoes dropped" in r.stdout, r.stdout


@pytest.mark.vm
def test_hil_lsbus_on_vcan0_in_a_vm():
    """The reference LS-BUS SSP on the kernel's SocketCAN (vcan0) inside a virtme-ng VM
    (tests/can/vm/guest_lsbus.py; the boot as in tests/can/test_can_vm.py)."""
    import glob
    import json
    import os
    import shutil
    import signal
    import subprocess
    import sysconfig
    import tempfile
    import textwrap
    vng = shutil.which("vng")
    ks = sorted(glob.glob("/boot/vmlinuz-*"))
    if not (vng and ks and shutil.which("qemu-system-x86_64")):
        pytest.skip("needs vng (virtme-ng), a kernel in /boot and qemu-system-x86_64 (bash .ci/run installs them)")
    here = ROOT / "tests" / "can"
    out = Path(tempfile.mkdtemp(prefix="wmr-lsbus-vm-"))
    try:
        (out / "guest.sh").write_text(textwrap.dedent(f"""\
            exec > {out}/guest.log 2>&1
            set -x
            modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0
            cd {ROOT} && PYTHONPATH={ROOT}:{sysconfig.get_paths()["purelib"]}:{sysconfig.get_paths()["platlib"]} \
                {sys.executable} -S -B {here}/vm/guest_lsbus.py {out}
            echo guest-exit $?
            """))
        cmd = [vng, "--run", ks[-1], "--disable-kvm", "--memory", "1G", "--cpus", "2", "--rwdir", str(out),
               "--append", "rootflags=version=9p2000.L,trans=virtio,access=any,msize=524288,cache=loose",
               "--exec", f"sh {out}/guest.sh"]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True, cwd=out)
        try:
            host_log, _ = p.communicate(timeout=float(os.environ.get("WMR_VM_TIMEOUT", 400)))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            host_log, _ = p.communicate()
            pytest.fail(f"VM did not finish in time\n{host_log[-3000:]}")
        log = (out / "guest.log").read_text()[-4000:] if (out / "guest.log").exists() else "(no guest log)"
        assert (out / "result.json").exists(), f"no result (vng exit {p.returncode})\n{host_log[-3000:]}\n{log}"
        res = json.loads((out / "result.json").read_text())
    finally:
        shutil.rmtree(out, ignore_errors=True)
    assert "error" not in res, res.get("error", "") + log
    assert res["bus"] == "SocketcanBus" and res["rc"] == 0, res["stderr"]
    # frames of 0 .. 0.49 s: 50 WMR_ENC_01, 24 WMR_ODOM_POSE (20 ms from 20 ms); the frame sent back arrives
    assert res["ids"].count(0x100) == 50 and res["ids"].count(0x300) == 24
    assert "98 frames sent, 1 received" in res["stdout"]
