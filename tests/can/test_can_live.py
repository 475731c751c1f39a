"""Live runner on a virtual bus: recording (BLF/ASC/candump), replay, reconnect after bus errors, CLI."""

import csv
import json
import math
import time
import uuid

import can
import numpy as np
import pytest
from can.interfaces.virtual import VirtualBus

from can_bridge import mapping
from wmr_fmu.apps import canbridge as cli
from can_bridge.bridge import CAN_ERR_BUSOFF
from can_bridge.codec import EncoderFrames
from can_bridge.replay import replay
from can_bridge.runner import BridgeRunner

R, L, CPR, T = 0.05, 0.3, 4096, 0.01


def arc_counts(n):
    """Constant curvature: 60 and 95 counts per sample; pose independent of the steps taken."""
    k = np.arange(n)
    return np.stack([60 * k, 95 * k], -1) + 1000


def arc_pose(c0, c1):
    s = R * 2 * math.pi * (np.asarray(c1) - np.asarray(c0)) / CPR
    phi = (s[1] - s[0]) / L
    Rc = L / 2 * (s[1] + s[0]) / (s[1] - s[0])
    return np.array([Rc * math.sin(phi), Rc * (1 - math.cos(phi)), phi])


def wait_for(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.005)
    return cond()


def send_paced(bus, frames, period):
    t0 = time.perf_counter()
    for i, f in enumerate(frames):
        while time.perf_counter() < t0 + i * period:
            pass
        bus.send(f)


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_live_run_is_recorded_and_replay_gives_the_same_estimate(tmp_path, suffix):
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = f"live-{uuid.uuid4().hex}-vbus"  # BLF stores a trailing number of the name as the channel
    n = 300
    counts = arc_counts(n)
    enc = EncoderFrames(bm)
    frames = [enc.frames(counts[k], k * T)[0] for k in range(n)]
    log = tmp_path / f"run{suffix}"
    out = tmp_path / "pose.csv"
    tx = can.Bus(interface="virtual", channel=ch)
    spy = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, record=log, csv_path=out)
    with runner:
        send_paced(tx, frames, 0.001)
        assert wait_for(lambda: runner.bridge.counters.accepted == n), (runner.bridge.counters, repr(runner.last_error))
        runner.bridge.flush()
        time.sleep(0.25)  # > one heartbeat period (100 ms) after the input went stale (30 ms)
    live = runner.bridge
    seen = []
    while (m := spy.recv(0)) is not None:
        seen.append(m)
    tx.shutdown(), spy.shutdown()

    np.testing.assert_allclose(live.pose, arc_pose(counts[0], counts[-1]), atol=1e-9)
    assert live.counters.accepted == n and live.counters.bad_checksum == 0
    assert live.counters.record_errors == 0
    # poses and heartbeats went out on the bus and decode to the estimate (1 mm, 1e-4 rad)
    db = bm.db
    pose_frames = [m for m in seen if m.arbitration_id == 0x300]
    assert pose_frames and any(m.arbitration_id == 0x700 for m in seen)
    last = db.decode_message(0x300, pose_frames[-1].data)
    beats = [db.decode_message(0x700, m.data, decode_choices=False) for m in seen if m.arbitration_id == 0x700]
    assert beats[-1]["Accepted"] == n and beats[-1]["Rejected"] == 0
    assert (beats[-1]["State"], beats[-1]["StaleMask"]) == (1, 1)  # WMR_ENC_01 stopped: stale
    assert live.counters.stale >= 1
    twist_t = [db.decode_message(0x301, m.data)["SensorTime"] for m in seen if m.arbitration_id == 0x301]
    assert len(twist_t) == len(pose_frames) - 1  # no twist before the second sample
    assert np.all(np.diff(twist_t) >= 0.020 - 1e-9)  # not faster than the DBC's 20 ms cycle (sensor time)
    # every frame received and sent is in the log
    with can.LogReader(str(log)) as r:
        logged = list(r)
    rx = [m for m in logged if m.is_rx]
    txd = [m for m in logged if not m.is_rx]
    assert len(rx) == n and [bytes(m.data) for m in rx] == [bytes(f.data) for f in frames]
    assert len(txd) == live.counters.frames_tx and len(txd) >= len(pose_frames)
    # replay of the log: the same estimate
    rep = replay(log, bm, csv_path=tmp_path / "replay.csv")
    np.testing.assert_allclose(rep.pose, live.pose, atol=1e-12)
    np.testing.assert_array_equal(rep.distance, live.distance)
    assert rep.counters.unknown_id == 0 and rep.counters.accepted == n
    with open(out) as f:
        rows = list(csv.reader(f))
    assert len(rows) == 1 + live.counters.updates
    np.testing.assert_allclose([float(v) for v in rows[-1][1:4]], live.pose, atol=1e-12)
    assert abs(last["X"] - live.pose[0]) < 0.1 + 1e-3  # last published pose is at most 20 ms old


def test_a_log_writer_error_is_counted_and_does_not_stop_the_estimate(tmp_path):
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = "writer-error-70000"  # BLF keeps the trailing number as a 16-bit channel: 70000 does not fit
    enc = EncoderFrames(bm)
    counts = arc_counts(50)
    tx = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, record=tmp_path / "w.blf",
                          heartbeat=False)
    with runner:
        for k in range(50):
            tx.send(enc.frames(counts[k], k * T)[0])
        assert wait_for(lambda: runner.bridge.counters.accepted == 50), runner.bridge.counters
    tx.shutdown()
    c = runner.bridge.counters
    assert c.record_errors >= 50 and c.reconnects == 0 and c.bus_errors == 0
    assert "65535" in str(runner.bridge.last_record_error)
    np.testing.assert_allclose(runner.bridge.pose, arc_pose(counts[0], counts[-1]), atol=1e-9)


def test_realtime_replay_takes_the_recorded_time(tmp_path):
    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    counts = arc_counts(50)
    log = tmp_path / "r.asc"
    with can.Logger(str(log)) as w:
        for k in range(50):
            f = enc.frames(counts[k], k * T, timestamp=1000.0 + k * T)[0]
            w.on_message_received(f)
    t0 = time.perf_counter()
    b = replay(log, bm, realtime=True)
    took = time.perf_counter() - t0
    assert took >= 0.45  # the log spans 0.49 s; as fast as possible would take a few ms
    np.testing.assert_allclose(b.pose, arc_pose(counts[0], counts[-1]), atol=1e-9)


class FlakyBus(VirtualBus):
    """A virtual bus whose receive fails once after ``fail_after`` frames (a lost controller)."""

    made = []

    def __init__(self, channel=None, fail_after=None, **kw):
        super().__init__(channel=channel, **kw)
        self.fail_after, self.n = fail_after, 0
        FlakyBus.made.append(self)

    def _recv_internal(self, timeout):
        msg, filt = super()._recv_internal(timeout)
        if msg is not None:
            self.n += 1
            if self.fail_after is not None and self.n == self.fail_after:
                raise can.CanOperationError("controller lost (injected)")
        return msg, filt


@pytest.mark.parametrize("how", ["exception", "bus_off"])
def test_bus_error_reconnects_with_backoff_and_loses_no_distance(how):
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = f"flaky-{uuid.uuid4().hex}"
    FlakyBus.made = []

    def factory(**cfg):
        first = not FlakyBus.made
        return FlakyBus(channel=cfg["channel"], fail_after=40 if (first and how == "exception") else None)

    enc = EncoderFrames(bm)
    n = 200
    counts = arc_counts(n)
    frames = [enc.frames(counts[k], k * T)[0] for k in range(n)]
    tx = can.Bus(interface="virtual", channel=ch)
    runner = BridgeRunner(bm, {"channel": ch}, bus_factory=factory, backoff=(0.05, 0.5), heartbeat=False)
    with runner:
        send_paced(tx, frames[:60], 0.001)
        if how == "bus_off":
            tx.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, data=bytes(8)))
        assert wait_for(lambda: runner.bridge.counters.reconnects == 1, 5.0)
        send_paced(tx, frames[150:], 0.001)  # frames 60..149 were sent while nobody listened
        assert wait_for(lambda: abs(runner.bridge.last_sample_time - (n - 1) * T) < 1e-9)
        runner.bridge.flush()
    tx.shutdown()
    c = runner.bridge.counters
    assert len(FlakyBus.made) == 2 and c.reconnects == 1
    assert (c.bus_errors, c.bus_off) == ((1, 0) if how == "exception" else (0, 1))
    # cumulative counts: the distance over the outage is not lost
    np.testing.assert_array_equal(runner.bridge.distance, R * 2 * math.pi * (counts[-1] - counts[0]) / CPR)
    np.testing.assert_allclose(runner.bridge.pose, arc_pose(counts[0], counts[-1]), atol=1e-9)


def test_bus_that_cannot_open_is_retried_and_counted():
    bm = mapping.load(mapping.builtin("diffdrive"))
    tries = []

    def factory(**cfg):
        tries.append(time.monotonic())
        if len(tries) < 3:
            raise can.CanInitializationError("no such device (injected)")
        return VirtualBus(channel=f"late-{uuid.uuid4().hex}")

    runner = BridgeRunner(bm, {}, bus_factory=factory, backoff=(0.05, 1.0), heartbeat=False)
    with runner:
        assert wait_for(lambda: runner.bridge.counters.reconnects == 1, 5.0)
    assert len(tries) == 3 and runner.bridge.counters.bus_errors == 2
    gaps = np.diff(tries)
    assert gaps[1] > 1.5 * gaps[0] * 0.9  # back-off grows
    assert "no such device" in str(runner.last_error)


def test_cli_replay_writes_csv_and_prints_counters(tmp_path, capsys):
    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    counts = arc_counts(30)
    log = tmp_path / "c.log"
    with can.Logger(str(log)) as w:
        for k in range(30):
            f = enc.frames(counts[k], k * T, timestamp=5.0 + k * T)[0]
            f.is_rx = k % 2 == 0  # SocketCAN marks frames made on the local host as not received
            w.on_message_received(f)
        w.on_message_received(can.Message(arbitration_id=0x300, is_extended_id=False, data=bytes(8),
                                          is_rx=False, timestamp=6.0))  # the bridge's own pose frame
    assert cli.main(["replay", str(log), "--out", str(tmp_path / "p.csv")]) == 0
    rep = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(rep["pose"], arc_pose(counts[0], counts[-1]), atol=1e-9)
    assert rep["counters"]["accepted"] == 30 and rep["counters"]["unknown_id"] == 0
    with open(tmp_path / "p.csv") as f:
        assert len(list(csv.reader(f))) == 31


def test_cli_errors_name_the_problem(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["replay", str(tmp_path / "none.blf")])
    assert "none.blf does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["replay", "x.blf", "--map", "nosuchmap"])
    assert "no built-in mapping 'nosuchmap'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["bogus"])
    assert "unknown command 'bogus'" in capsys.readouterr().err


def test_default_interface_is_socketcan_and_options_parse(monkeypatch, tmp_path):
    for v in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    cfg = mapping.bus_config(channel="can0", extra=["receive_own_messages=true", "fd=false"])
    assert cfg == {"channel": "can0", "interface": "socketcan", "receive_own_messages": True, "fd": False}
    assert mapping.bus_config("virtual", "x") == {"interface": "virtual", "channel": "x"}
    with pytest.raises(ValueError, match="--bus-option must be KEY=VALUE"):
        mapping.bus_config(extra=["oops"])


def test_cli_dbc_option_overrides_the_mapping_dbc(tmp_path):
    own = tmp_path / "robot.dbc"
    own.write_text(mapping.DEFAULT_DBC.read_text().replace("WMR_ENC_01", "MY_ENC"))
    with pytest.raises(ValueError, match=r"message 'WMR_ENC_01' is not in robot.dbc"):
        mapping.load_map("diffdrive", dbc=str(own))
    m = tmp_path / "m.toml"
    m.write_text(mapping.builtin("diffdrive").read_text().replace("WMR_ENC_01", "MY_ENC")
                 .replace('dbc = "../dbc/wmr.dbc"', 'dbc = "nowhere.dbc"'))
    bm = mapping.load_map(str(m), dbc=str(own))
    assert bm.wheel_messages == ["MY_ENC"] and bm.message("MY_ENC").frame_id == 0x100
