"""The replay figure, checked on its data: heading-arrow places, wheel speeds from ticks,
which counters are drawn in which group; and the PNG size (docs/can.md)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.image import imread

from can_bridge import plots


def test_heading_arrows_fall_at_each_multiple_of_the_spacing_along_the_path():
    s = np.linspace(0.0, 10.0, 1001)  # 1 cm samples on a straight line at 30 degrees
    pose = np.column_stack([s * math.cos(0.5), s * math.sin(0.5), np.full_like(s, 0.5)])
    assert plots.arrow_indices(pose, 2.5) == [250, 500, 750, 1000]
    assert plots.arrow_indices(pose, 0.0) == [] and plots.arrow_indices(pose[:1], 1.0) == []
    assert plots.arrow_every(pose) == 1.0  # 10 m / 12 -> 0.83 -> 1


def test_wheel_speeds_are_the_tick_increments_over_time():
    t = np.arange(0.0, 1.0, 0.01)
    ticks = np.column_stack([4096 / (2 * math.pi) * 3.0 * t, -4096 / (2 * math.pi) * 7.5 * t])  # 3, -7.5 rad/s
    tr = plots.Trace(t, np.zeros((0, 3)), ["L", "R"], t, ticks, 4096)
    tm, w = tr.wheel_speeds()
    np.testing.assert_allclose(tm, t[:-1] + 0.005, atol=1e-15)
    np.testing.assert_allclose(w, np.tile([3.0, -7.5], (len(t) - 1, 1)), rtol=1e-12)


def test_counters_are_grouped_and_those_that_never_moved_are_left_out():
    c = {"accepted": [0, 5, 9], "bad_checksum": [0, 1, 1], "late": [0, 0, 0], "stale": [0, 0, 2],
         "wrap_ambiguous": [0, 0, 1], "frames_rx": [1, 6, 12], "mystery": [0, 3, 3]}
    assert plots.counter_groups(c) == {"accepted": ["accepted"], "rejected": ["bad_checksum"],
                                       "stale": ["stale"], "flagged": ["wrap_ambiguous", "mystery"]}


def test_the_figure_has_the_documented_size(tmp_path):
    t = np.linspace(0, 5, 51)
    pose = np.column_stack([np.sin(t), 1 - np.cos(t), t])
    tr = plots.Trace(t, pose, ["L", "R"], t, np.column_stack([100 * t, 120 * t]), 4096, t,
                     {"accepted": np.arange(51), "late": (t > 2).astype(int)})
    png = plots.draw(tr, tmp_path / "replay.png", title="test")
    assert imread(png).shape[:2] == (800, 1200)


def test_replay_plot_records_the_run_and_writes_the_documented_size(tmp_path, capsys):
    """`can-bridge replay --plot`: the trace holds every update's pose and counts (their last pose
    is the printed estimate), one corrupted frame shows up as bad_checksum, the PNG is 1200x800."""
    import json

    import can

    from can_bridge import mapping
    from can_bridge.codec import EncoderFrames
    from can_bridge.plots import TraceRecorder
    from can_bridge.replay import replay
    from wmr_fmu.apps import canbridge as cli

    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    log = tmp_path / "run.log"
    with can.Logger(str(log)) as w:
        for k in range(200):
            f = enc.frames((30 * k, 36 * k), 0.01 * k, timestamp=1.0 + 0.01 * k)[0]
            if k == 50:
                f.data[0] ^= 0xFF  # breaks the CRC
            w.on_message_received(f)
    assert cli.main(["replay", str(log), "--out", str(tmp_path / "pose.csv"), "--plot"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert imread(tmp_path / "pose.png").shape[:2] == (800, 1200)
    recs = []
    replay(log, bm, observers=[lambda m: recs[0](m)], on_bridge=lambda b: recs.append(TraceRecorder(b)))
    tr = recs[0].trace()
    assert len(tr.t) == rep["counters"]["updates"] == 199 and tr.wheels == ["L", "R"]
    np.testing.assert_allclose(tr.pose[-1], rep["pose"], rtol=0, atol=0)
    assert tr.ticks[-1].tolist() == [30 * 199, 36 * 199]
    assert tr.counters["bad_checksum"][-1] == 1  # the corrupted frame, and the counter gap it leaves
    assert plots.counter_groups(tr.counters)["rejected"] == ["bad_checksum", "counter_gap"]
    _, w = tr.wheel_speeds()
    np.testing.assert_allclose(np.median(w, axis=0), [30, 36] * np.array(2 * math.pi / 4096 / 0.01), rtol=1e-12)
