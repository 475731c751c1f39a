"""Two processes over python-can's udp_multicast at a paced rate: the estimator tracks the robot.

Both run inside a network namespace of their own (``unshare --net``) whose only
interface is loopback, with the multicast range routed to it, so no datagram
leaves the machine.
"""

import csv
import json
import math
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from wmr_fmu.models.odometry import DiffDriveOdometry

GROUP, PORT = "239.74.163.2", 43117
R, L, CPR = 0.05, 0.3, 4096


def netns_ok():
    if not shutil.which("unshare") or not shutil.which("ip"):
        return False
    return subprocess.run(["unshare", "--net", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not netns_ok(), reason="needs unshare --net and ip (root) for a loopback-only namespace")
def test_estimator_process_tracks_robot_process_over_udp_multicast(tmp_path):
    truth, pose = tmp_path / "truth.json", tmp_path / "pose.csv"
    py = sys.executable
    script = textwrap.dedent(f"""
        set -e
        ip link set lo up
        ip link set lo multicast on
        ip route add 224.0.0.0/4 dev lo
        {py} -m wmr_fmu.apps.canbridge odometry --interface udp_multicast --channel {GROUP} \\
            --bus-option port={PORT} --every-sample --out {pose} > {tmp_path}/est.json 2> {tmp_path}/est.err &
        EST=$!
        for i in $(seq 300); do grep -q "listening" {tmp_path}/est.err && break; sleep 0.1; done
        {py} -m can_bridge.sim --interface udp_multicast --channel {GROUP} --port {PORT} \\
            --rate 100 --duration 2.0 --truth {truth}
        sleep 0.5
        kill -TERM $EST
        wait $EST
    """)
    r = subprocess.run(["unshare", "--net", "bash", "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-3000:] + _read(tmp_path / "est.err")
    est = json.loads((tmp_path / "est.json").read_text())
    rows = np.array(json.loads(truth.read_text())["rows"])
    n = len(rows)
    assert n == 201
    c = est["counters"]
    assert c["accepted"] == n and c["bad_checksum"] == 0 and c["counter_gap"] == 0, c
    with open(pose) as f:
        got = np.array([[float(v or "nan") for v in row[:4]] for row in list(csv.reader(f))[1:]])
    # the estimate at every sample, against the other process's true pose (count resolution)
    np.testing.assert_allclose(got[:, 0], rows[:, 0], atol=1e-5)
    assert np.max(np.hypot(got[:, 1] - rows[:, 1], got[:, 2] - rows[:, 2])) < 2e-3
    assert np.max(np.abs(got[:, 3] - rows[:, 3])) < 2 * (2 * math.pi * R / CPR) / L
    assert np.hypot(rows[-1, 1], rows[-1, 2]) > 0.5  # the robot went somewhere
    # and exactly the estimate of the sent counts without a bus
    ref = DiffDriveOdometry(R, L, CPR, 16)
    for cl, cr in rows[:, 4:].astype(int):
        ref.update((cl, cr))
    np.testing.assert_allclose(est["pose"], ref.pose, atol=1e-12)


def _read(p):
    try:
        return p.read_text()[-3000:]
    except OSError:
        return ""
