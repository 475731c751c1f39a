"""Live: error frames (bus-off bit set) and garbage datagrams are counted, never a reason to reopen
the bus; 5 error frames per second for 10 s lose no valid frame (virtual bus in one process, and
udp_multicast across processes in a network namespace of their own)."""

import json
import math
import subprocess
import sys
import textwrap
import threading
import time
import uuid

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import CAN_ERR_BUSOFF
from can_bridge.codec import EncoderFrames
from can_bridge.runner import BridgeRunner

from test_can_udp import netns_ok

R, CPR, T = 0.05, 4096, 0.01
GROUP, PORT = "239.74.163.3", 43119


def test_error_frames_on_a_virtual_bus_lose_no_frame():
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = f"errs-{uuid.uuid4().hex}"
    n = 1001  # 10 s at 100 Hz
    k = np.arange(n)
    counts = np.stack([120 * k, 150 * k], -1) + 7
    enc = EncoderFrames(bm)
    frames = [enc.frames(counts[i], i * T)[0] for i in range(n)]
    tx = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, backoff=(0.05, 0.5), heartbeat=False)
    sent_err = 0
    with runner:
        t0 = time.perf_counter()
        for i, f in enumerate(frames):
            while time.perf_counter() < t0 + i * T:
                time.sleep(0.0005)
            tx.send(f)
            if i % 20 == 10:  # 5 per second
                tx.send(can.Message(arbitration_id=CAN_ERR_BUSOFF | 0x4, is_error_frame=True, data=bytes(8)))
                sent_err += 1
        end = time.monotonic() + 10
        while runner.bridge.counters.accepted < n and time.monotonic() < end:
            time.sleep(0.01)
        runner.bridge.flush()
    tx.shutdown()
    c = runner.bridge.counters
    assert sent_err == 50
    assert (c.accepted, c.reconnects, c.bus_off, c.error_frames) == (n, 0, 50, 50), c
    np.testing.assert_array_equal(runner.bridge.distance, R * 2 * math.pi * (counts[-1] - counts[0]) / CPR)


def test_bus_off_that_lasts_reopens_the_bus():
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = f"busoff-{uuid.uuid4().hex}"
    tx = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, backoff=(0.05, 0.5), heartbeat=False)
    with runner:
        time.sleep(0.1)
        t0 = time.monotonic()
        tx.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, data=bytes(8)))
        while runner.bridge.counters.reconnects == 0 and time.monotonic() < t0 + 5:
            time.sleep(0.01)
        took = time.monotonic() - t0
    tx.shutdown()
    assert runner.bridge.counters.reconnects == 1
    assert took > bm.gate.bus_off_timeout  # not at the first bus-off frame


@pytest.mark.skipif(not netns_ok(), reason="needs unshare --net and ip (root) for a loopback-only namespace")
def test_error_frames_and_garbage_datagrams_over_udp_multicast_lose_no_frame(tmp_path):
    py = sys.executable
    inject = textwrap.dedent(f"""
        import socket, time, can
        bus = can.Bus(interface="udp_multicast", channel="{GROUP}", port={PORT})
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        for i in range(50):
            bus.send(can.Message(arbitration_id={CAN_ERR_BUSOFF | 0x4}, is_error_frame=True, data=bytes(8)))
            raw.sendto(b"\\xc1 garbage %d" % i, ("{GROUP}", {PORT}))
            time.sleep(0.2)
        bus.shutdown()
    """)
    (tmp_path / "inject.py").write_text(inject)
    truth = tmp_path / "truth.json"
    script = textwrap.dedent(f"""
        set -e
        ip link set lo up
        ip link set lo multicast on
        ip route add 224.0.0.0/4 dev lo
        {py} -m wmr_fmu.apps.canbridge odometry --interface udp_multicast --channel {GROUP} \\
            --bus-option port={PORT} > {tmp_path}/est.json 2> {tmp_path}/est.err &
        EST=$!
        for i in $(seq 300); do grep -q "listening" {tmp_path}/est.err && break; sleep 0.1; done
        {py} {tmp_path}/inject.py &
        INJ=$!
        {py} -m can_bridge.sim --interface udp_multicast --channel {GROUP} --port {PORT} \\
            --rate 100 --duration 10.0 --truth {truth}
        wait $INJ
        sleep 0.5
        kill -TERM $EST
        wait $EST
    """)
    r = subprocess.run(["unshare", "--net", "bash", "-c", script], capture_output=True, text=True, timeout=120)
    err = (tmp_path / "est.err").read_text() if (tmp_path / "est.err").exists() else ""
    assert r.returncode == 0, r.stderr[-3000:] + err
    est = json.loads((tmp_path / "est.json").read_text())
    rows = json.loads(truth.read_text())["rows"]
    c = est["counters"]
    assert len(rows) == 1001
    assert (c["accepted"], c["reconnects"], c["counter_gap"]) == (1001, 0, 0), c
    assert c["bad_datagrams"] == 50 and c["bus_off"] == 50, c
    assert "down" not in err
