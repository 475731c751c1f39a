"""A synthetic passenger car on its own CAN network (can_bridge/dbc/car.dbc): configuration alone
(can_bridge/maps/car_speeds.toml, car_pulses.toml) recovers its closed-form path.

The car stands, drives forward (hard acceleration, 4 m/s²), steers to full lock at standstill,
reverses out of the space at full lock, steers to a loop and drives a loop at 12 m/s. The
reference is the closed form of Ackermann/bicycle kinematics with piecewise-constant steering
(docs/models.md §6, §7: phi' = v tan(alpha)/d of the rear-axle midpoint; constant curvature
between standstills: arcs and lines), the arc length s(t) a trapezoidal speed profile. Frames
are encoded by cantools: 50 Hz unsigned wheel speeds (km/h) with the reverse-gear bit, or 8-bit
pulse counters with per-wheel direction signals; a 100 Hz clockwise-positive steering-wheel angle
read 3.5 deg off; a 50 Hz yaw rate with a 0.5 deg/s bias and white noise.

Quantisation bound (first order, worst case): the rear-midpoint travel of segment i is off by at
most e_i (speeds: half a DBC step times the segment's duration + one virtual count; pulses: one
pulse per driving run), the road-wheel angle by at most q_a = half a steering-wheel step / ratio.
Heading error after segment i: B_phi,i = sum_{j<=i} (|kappa_j| e_j + S_j q_a / (d cos^2 alpha_j));
position error: B_p = sum_i e_i + sum_i S_i B_phi,i (S_i: the segment's path length).
"""

from __future__ import annotations

import csv
import json
import math
import re
import tomllib

import can
import cantools
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import OdometryBridge
from can_bridge.replay import replay
from wmr_fmu.apps import canbridge as cli

DB = cantools.database.load_file(str(mapping.HERE / "dbc" / "car.dbc"))
D, L, R, RATIO, CPR_PULSE = 2.7, 1.6, 0.32, 15.5, 48
SWA_OFFSET = 3.5                 # [deg] the steering-wheel sensor's reading when driving straight
GYRO_BIAS = math.radians(0.5)    # [rad/s]
GYRO_NOISE = 1e-4                # [rad/s/sqrt(Hz)]
FULL_LOCK = -0.55                # [rad] road-wheel angle (right); alpha_max of the map is 0.6
ALPHA_LOOP = math.atan(D / 20.0)  # a left loop of radius 20 m
SLIP = 0.03                      # rear-left wheel spin under hard forward acceleration (fusion test)

# phases: (kind, duration [s] or (t_acc, t_cruise, t_dec), ...): still, steer alpha0->alpha1 with the
# gear change half-way, move (direction, alpha, acceleration [m/s²])
PHASES = [("still", 1.0, 0.0, "D"),
          ("move", (2.5, 2.0, 2.5), +1, 0.0, 4.0),
          ("still", 0.5, 0.0, "D"),
          ("steer", 1.5, 0.0, FULL_LOCK, "D", "R"),
          ("move", (1.0, 2.0, 1.0), -1, FULL_LOCK, 1.5),
          ("steer", 1.5, FULL_LOCK, ALPHA_LOOP, "R", "D"),
          ("move", (3.0, 7.5, 3.0), +1, ALPHA_LOOP, 4.0),
          ("still", 1.0, ALPHA_LOOP, "D")]


def _phase_list():
    """(t0, t1, phase) with integer-millisecond boundaries."""
    out, t = [], 0
    for ph in PHASES:
        dur = sum(ph[1]) if ph[0] == "move" else ph[1]
        ms = round(dur * 1000)
        out.append((t, t + ms, ph))
        t += ms
    return out


PLAN = _phase_list()
T_END = PLAN[-1][1] / 1000.0


def _s_v(ph, tau):
    """Signed arc length [m] and speed [m/s] tau [s] into a move phase (trapezoidal profile)."""
    (ta, tc, td), sgn, _, a = ph[1:]
    vmax = a * ta
    if tau <= ta:
        s, v = 0.5 * a * tau ** 2, a * tau
    elif tau <= ta + tc:
        s, v = 0.5 * a * ta ** 2 + vmax * (tau - ta), vmax
    else:
        u = min(tau - ta - tc, td)
        s, v = 0.5 * a * ta ** 2 + vmax * tc + vmax * u - 0.5 * (vmax / td) * u ** 2, vmax - vmax / td * u
    return sgn * s, sgn * v


def _arc(q0, kappa, s):
    x0, y0, p0 = q0
    if kappa == 0.0:
        return (x0 + s * math.cos(p0), y0 + s * math.sin(p0), p0)
    p = p0 + kappa * s
    return (x0 + (math.sin(p) - math.sin(p0)) / kappa, y0 - (math.cos(p) - math.cos(p0)) / kappa, p)


def truth(t):
    """(pose (x, y, phi), v [m/s], alpha [rad], gear, omega [rad/s], moving phase) at time t [s]."""
    q = (0.0, 0.0, 0.0)
    for t0, t1, ph in PLAN:
        if ph[0] == "move":
            kappa = math.tan(ph[3]) / D
            tau = min(max(t - t0 / 1000.0, 0.0), (t1 - t0) / 1000.0)
            s, v = _s_v(ph, tau)
            if t <= t1 / 1000.0:
                return _arc(q, kappa, s), v, ph[3], "D" if ph[2] > 0 else "R", v * kappa, ph
            q = _arc(q, kappa, s)
        elif t <= t1 / 1000.0:
            if ph[0] == "still":
                return q, 0.0, ph[2], ph[3], 0.0, ph
            f = (t - t0 / 1000.0) / ((t1 - t0) / 1000.0)
            return q, 0.0, ph[2] + f * (ph[3] - ph[2]), ph[4] if f < 0.5 else ph[5], 0.0, ph
    return truth(T_END)


def car_frames(variant: str, slip: float = 0.0, seed: int = 15):
    """The car's frames (can.Message, reception time = sensor time) and the sample times [s].

    variant "speeds": WHL_SPD + TCU_GEAR; "pulses": WHL_PUL with direction signals."""
    rng = np.random.default_rng(seed)
    alive = {m: 0 for m in ("TCU_GEAR", "SAS_STEERING", "YRS_YAW", "WHL_PUL")}
    pulses = [0.0, 0.0, 0.0, 0.0]  # wheel angle turned in absolute value [rad]: FL, FR, RL, RR
    last = None
    frames, samples = [], []

    def frame(name, values, t):
        if name in alive:
            sig = {"TCU_GEAR": "TCU_ALIVE", "SAS_STEERING": "SAS_MsgCount", "YRS_YAW": "YRS_ALIVE",
                   "WHL_PUL": "WHL_PUL_ALIVE"}[name]
            values[sig] = alive[name]
            alive[name] = (alive[name] + 1) % 16
        m = DB.get_message_by_name(name)
        frames.append(can.Message(timestamp=t, arbitration_id=m.frame_id, is_extended_id=False,
                                  data=m.encode(values), channel=0))

    for j in range(int(round(T_END * 100)) + 1):
        t = j / 100.0
        q, v, alpha, gear, omega, ph = truth(t)
        swa = -math.degrees(alpha) * RATIO + SWA_OFFSET  # clockwise positive, offset
        frame("SAS_STEERING", {"SAS_Angle": swa, "SAS_Speed": 0}, t)
        if j % 2:
            continue
        noise = GYRO_NOISE * math.sqrt(50.0) * rng.standard_normal()
        frame("YRS_YAW", {"YAW_RATE": math.degrees(omega + GYRO_BIAS + noise)}, t)
        frame("TCU_GEAR", {"GEAR_POS": {"D": 5, "R": 7}[gear], "GEAR_R": int(gear == "R")}, t)
        kappa = math.tan(alpha) / D
        wr = [v * (1 - kappa * L / 2) / R, v * (1 + kappa * L / 2) / R]           # RL, RR [rad/s]
        wf = [math.copysign(math.hypot(v * (1 - kappa * L / 2), omega * D), v) / R,
              math.copysign(math.hypot(v * (1 + kappa * L / 2), omega * D), v) / R]  # FL, FR
        hard = ph[0] == "move" and ph[2] > 0 and ph[4] >= 3.0 and t - _t0(ph) < ph[1][0] + 1e-9
        if hard:
            wr[0] *= 1.0 + slip
        w = wf + wr
        if variant == "speeds":
            frame("WHL_SPD", {f"WHL_SPD_{n}": abs(x) * R * 3.6 for n, x in zip(("FL", "FR", "RL", "RR"), w)}, t)
        else:
            if last is not None:
                for i in range(4):
                    pulses[i] += 0.5 * (abs(last[i]) + abs(w[i])) * 0.02  # |speed| linear within the step
            last = w
            vals = {}
            for i, n in enumerate(("FL", "FR", "RL", "RR")):
                vals[f"WHL_PUL_{n}"] = math.floor(pulses[i] * CPR_PULSE / (2 * math.pi) + 1e-9) % 256
                vals[f"WHL_DIR_{n}"] = 0 if w[i] > 0 else 1 if w[i] < 0 else 2
            frame("WHL_PUL", vals, t)
        samples.append(t)
    return frames, samples


def _t0(ph):
    return next(t0 for t0, _, p in PLAN if p is ph) / 1000.0


def bound(variant):
    """(B_phi [rad], B_p [m]): the quantisation bound of the module docstring."""
    swa_step = DB.get_message_by_name("SAS_STEERING").get_signal_by_name("SAS_Angle").scale
    q_a = math.radians(swa_step / 2) / RATIO
    spd_step = DB.get_message_by_name("WHL_SPD").get_signal_by_name("WHL_SPD_RL").scale
    b_phi = b_p = 0.0
    for t0, t1, ph in PLAN:
        if ph[0] != "move":
            continue
        S = abs(_s_v(ph, (t1 - t0) / 1000.0)[0])
        if variant == "speeds":
            e = spd_step / 2 / 3.6 * (t1 - t0) / 1000.0 + 2 * math.pi * R / 65536
        else:
            e = 2 * math.pi * R / CPR_PULSE
        kappa = math.tan(ph[3]) / D
        b_phi += abs(kappa) * e + S * q_a / (D * math.cos(ph[3]) ** 2)
        b_p += e + S * b_phi
    return b_phi, b_p


def map_text(variant, *, gyro=True, heading=None, start=None):
    """The shipped car map, edited as a user would: without [gyro], with another heading source."""
    path = mapping.builtin(f"car_{variant}")
    text = path.read_text().replace('dbc = "../dbc/car.dbc"', f'dbc = "{mapping.HERE / "dbc" / "car.dbc"}"')
    if not gyro:
        text = re.sub(r"\n\[gyro\].*?\n\n", "\n", text, flags=re.S)
        text = text.replace('\n[message.YRS_YAW]\ncounter = "YRS_ALIVE"\n', "\n")
    if heading == "encoders":
        text = text.replace("k = 1e-2 }", 'k = 1e-2, heading = "encoders" }')
        text = re.sub(r"\n\[\[aux\]\].*?\n\n", "\n", text, flags=re.S)
        text = re.sub(r"\n\[message.SAS_STEERING\]\ncounter = \"SAS_MsgCount\"\n", "\n", text)
    if start is not None:
        text = re.sub(r"\n\[start\].*?\n\n", "\n", text, flags=re.S)
        text += f"\n[start]\nx = {start[0]}\ny = {start[1]}\nphi = {start[2]}\n"
    return text


def load(tmp_path, text, name="car.toml"):
    p = tmp_path / name
    p.write_text(text)
    return mapping.load(p)


def run(bmap, frames, **kw):
    b = OdometryBridge(bmap, keep_poses=True, clock=lambda: 0.0, **kw)
    for f in frames:
        b.on_message_received(f)
    b.stop()
    return b, np.array(b.poses)


def compose(start, q):
    x0, y0, p0 = start
    c, s = math.cos(p0), math.sin(p0)
    return (x0 + c * q[0] - s * q[1], y0 + s * q[0] + c * q[1], p0 + q[2])


def errors(poses, start=(0.0, 0.0, 0.0)):
    """(position error [m], heading error [rad]) per pose row (t, x, y, phi) against the closed form."""
    ref = np.array([compose(start, truth(t)[0]) for t in poses[:, 0]])
    dp = np.hypot(poses[:, 1] - ref[:, 0], poses[:, 2] - ref[:, 1])
    dphi = np.angle(np.exp(1j * (poses[:, 3] - ref[:, 2])))
    return dp, dphi


@pytest.fixture(scope="module")
def frames():
    return {v: car_frames(v) for v in ("speeds", "pulses")}


def test_the_closed_form_drives_what_the_test_says():
    """The reference itself: forward, a reverse arc at full lock, a loop of nearly 2 pi."""
    phis = [truth(t1 / 1000.0)[0][2] for _, t1, ph in PLAN if ph[0] == "move"]
    s_rev = _s_v(PHASES[4], 4.0)[0]
    assert s_rev == pytest.approx(-4.5) and truth(5.0)[1] == pytest.approx(10.0)
    assert phis[1] == pytest.approx(-4.5 * math.tan(FULL_LOCK) / D)   # reversing right-locked turns left
    assert phis[2] - phis[1] == pytest.approx(126.0 / 20.0)
    assert truth(T_END)[1] == 0.0


@pytest.mark.parametrize("variant", ["speeds", "pulses"])
def test_configuration_alone_recovers_the_closed_form_path(variant, frames, tmp_path):
    fr, samples = frames[variant]
    b, poses = run(load(tmp_path, map_text(variant, gyro=False)), fr)
    ids = {DB.get_message_by_name(m).frame_id for m in b.map.input_messages}
    assert len(poses) == len(samples) and b.counters.accepted == sum(f.arbitration_id in ids for f in fr)
    assert b.counters.accepted + b.counters.unknown_id == len(fr)
    dp, dphi = errors(poses)
    b_phi, b_p = bound(variant)
    print(f"{variant}: max heading error {np.abs(dphi).max():.2e} rad <= {b_phi:.2e}, "
          f"max position error {dp.max():.3f} m <= {b_p:.3f}")
    assert np.abs(dphi).max() <= b_phi and dp.max() <= b_p, (np.abs(dphi).max(), b_phi, dp.max(), b_p)
    # without the direction signals the reverse arc would be driven forwards: far outside the bound
    mirrored = map_text(variant, gyro=False)
    mirrored = re.sub(r"\n\[direction\].*?\n\n", "\n", mirrored, flags=re.S).replace(
        '\n[message.TCU_GEAR]\ncounter = "TCU_ALIVE"\n', "\n") if variant == "speeds" else \
        re.sub(r"\ndirection = \{[^}]*\}", "", mirrored)
    _, bad = run(load(tmp_path, mirrored, "mirrored.toml"), fr)
    assert errors(bad)[0].max() > 10 * b_p
    # without the offset the 3.5 deg steering-wheel error bends every arc
    _, off = run(load(tmp_path, re.sub(r"\noffset = [^\n]*", "", map_text(variant, gyro=False)), "off.toml"), fr)
    assert np.abs(errors(off)[1]).max() > 10 * b_phi


def test_direction_stop_values_hold_the_last_sign(frames, tmp_path):
    """WHL_DIR = STOP (neither forward nor reverse) holds the sign and is counted, per wheel reading."""
    fr, _ = frames["pulses"]
    b, _ = run(load(tmp_path, map_text("pulses", gyro=False)), fr)
    m = DB.get_message_by_name("WHL_PUL")
    dirs = [m.decode(f.data, decode_choices=False) for f in fr if f.arbitration_id == m.frame_id]
    stops = sum((d["WHL_DIR_RL"] == 2) + (d["WHL_DIR_RR"] == 2) for d in dirs)
    assert stops > 0 and b.counters.direction_unknown == stops


@pytest.mark.parametrize("variant", ["speeds", "pulses"])
def test_fusion_beats_wheel_difference_heading_by_5x(variant, tmp_path):
    """Rear-wheel-difference heading under hard acceleration with rear-left wheel spin, against
    the same wheels fused with the biased gyro (bias estimated, not configured)."""
    fr, _ = car_frames(variant, slip=SLIP)
    _, wheels = run(load(tmp_path, map_text(variant, gyro=False, heading="encoders"), "w.toml"), fr)
    b, fused = run(load(tmp_path, map_text(variant, heading="encoders"), "f.toml"), fr)
    rms_w = float(np.sqrt(np.mean(errors(wheels)[1] ** 2)))
    rms_f = float(np.sqrt(np.mean(errors(fused)[1] ** 2)))
    print(f"{variant}: heading RMS: wheels {math.degrees(rms_w):.2f} deg, fused {math.degrees(rms_f):.3f} deg, "
          f"bias {b.estimator.bias:.5f} rad/s (true {GYRO_BIAS:.5f})")
    assert math.degrees(np.abs(errors(wheels)[1]).max()) > 15.0  # the issue's ~20 deg
    assert rms_f * 5 <= rms_w, (math.degrees(rms_w), math.degrees(rms_f))
    assert b.estimator.bias == pytest.approx(GYRO_BIAS, abs=0.1 * GYRO_BIAS)
    # gyro alone with its bias configured
    text = map_text(variant, heading="encoders").replace('mode = "fused"', f'mode = "gyro"\nbias = {GYRO_BIAS}')
    _, gyro = run(load(tmp_path, text, "g.toml"), fr)
    assert float(np.sqrt(np.mean(errors(gyro)[1] ** 2))) * 5 <= rms_w
    if variant == "pulses":  # 48 pulses/rev at 50 Hz: measured every sample, the bias is pulled off
        b, _ = run(load(tmp_path, map_text(variant, heading="encoders").replace("window = 1.0", "window = 0"),
                        "w0.toml"), fr)
        assert abs(b.estimator.bias - GYRO_BIAS) > GYRO_BIAS


def test_start_pose_from_mapping_api_and_cli(frames, tmp_path):
    fr, _ = frames["speeds"]
    b_phi, b_p = bound("speeds")
    file_start, api_start, cli_start = (5.0, -3.0, 1.0), (-2.0, 7.0, -2.5), (100.0, 50.0, 0.25)
    bmap = load(tmp_path, map_text("speeds", gyro=False, start=file_start), "s.toml")
    assert bmap.start == file_start
    for want, kw in ((file_start, {}), (api_start, {"start": api_start})):
        _, poses = run(bmap, fr, **kw)
        assert poses[0, 1:] == pytest.approx(want)
        dp, dphi = errors(poses, want)
        assert dp.max() <= b_p and np.abs(dphi).max() <= b_phi
    log = tmp_path / "car.log"
    with can.Logger(str(log)) as w:
        for f in fr:
            w.on_message_received(f)
    assert replay(log, bmap, keep_poses=True, start=api_start).poses[0][1:] == pytest.approx(api_start, abs=1e-9)
    out = tmp_path / "pose.csv"
    argv = ["replay", str(log), "--map", str(tmp_path / "s.toml"), "--out", str(out)]
    import contextlib
    import io
    for start, extra in ((file_start, []), (cli_start, ["--start", ",".join(map(str, cli_start))])):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert cli.main(argv + extra) == 0
        pose = json.loads(buf.getvalue())["pose"]
        end = compose(start, truth(T_END)[0])
        assert math.hypot(pose[0] - end[0], pose[1] - end[1]) <= b_p
        assert abs(math.remainder(pose[2] - end[2], 2 * math.pi)) <= b_phi
        with open(out, newline="") as f:
            first = list(csv.reader(f))[1]
        assert [float(v) for v in first[1:4]] == pytest.approx(start, abs=1e-9)


def test_the_shipped_pulse_map_through_the_cli(tmp_path):
    """can-bridge replay --map car_pulses on a BLF of the car (wheel spin, biased gyro): the end
    pose and the gyro bias in the summary, P over (x, y, phi, b_g)."""
    import contextlib
    import io
    fr, _ = car_frames("pulses", slip=SLIP)
    log = tmp_path / "car.blf"
    with can.Logger(str(log)) as w:
        for f in fr:
            w.on_message_received(f)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["replay", str(log), "--map", "car_pulses"]) == 0
    out = json.loads(buf.getvalue())
    assert out["gyro_bias"] == pytest.approx(GYRO_BIAS, rel=0.1) and np.shape(out["P"]) == (4, 4)
    end = truth(T_END)[0]
    assert math.hypot(out["pose"][0] - end[0], out["pose"][1] - end[1]) < 1.0
    assert abs(math.remainder(out["pose"][2] - end[2], 2 * math.pi)) < math.radians(2)
    assert out["counters"]["direction_unknown"] > 0 and out["counters"]["accepted"] > 0


@pytest.mark.parametrize("command", ["replay", "odometry"])
@pytest.mark.parametrize("bad", ["1,2", "1,2,x", "1,2,nan", "", "1,2,3,4"])
def test_bad_start_exits_2_with_one_line(command, bad, tmp_path, capsys):
    log = tmp_path / "one.log"
    with can.Logger(str(log)) as w:
        w.on_message_received(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False, channel=0))
    args = [str(log)] if command == "replay" else ["--interface", "virtual", "--channel", "x", "--duration", "0.1"]
    with pytest.raises(SystemExit) as e:
        cli.main([command, *args, "--map", "car_speeds", "--start", bad])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert err[-1].startswith(f"can-bridge {command}: error: --start must be X,Y,PHI") and repr(bad) in err[-1]


def test_api_start_is_checked(tmp_path):
    bmap = mapping.load(mapping.builtin("car_speeds"))
    with pytest.raises(ValueError, match=r"start must be three finite numbers .*got \(1, 2\)"):
        OdometryBridge(bmap, start=(1, 2))


def test_the_shipped_car_maps_are_what_the_docs_say():
    raw = tomllib.loads(mapping.builtin("car_speeds").read_text())
    k = math.pi / 180 / RATIO
    assert raw["aux"][0]["scale"] == pytest.approx(-k, rel=1e-15)
    assert raw["aux"][0]["offset"] == pytest.approx(SWA_OFFSET * k, rel=1e-15)
    assert raw["wheel"][0]["scale"] == pytest.approx(1 / (3.6 * R), rel=1e-15)


def test_coalesced_updates_keep_the_gyro_heading(tmp_path):
    """Live mode folds waiting samples into one update: the gyro rate of a folded step is the
    time-weighted mean of its samples' rates, so the fused heading stays as good."""
    fr, _ = car_frames("speeds", slip=SLIP)
    bmap = load(tmp_path, map_text("speeds", heading="encoders"), "f.toml")
    _, wheels = run(load(tmp_path, map_text("speeds", gyro=False, heading="encoders"), "w.toml"), fr)
    b = OdometryBridge(bmap, keep_poses=True, clock=lambda: 0.0, coalesce=True)
    wheel_id = DB.get_message_by_name("WHL_SPD").frame_id
    n = 0
    for f in fr:
        b.on_message_received(f)
        n += f.arbitration_id == wheel_id
        if n % 7 == 0:
            b.drain()
    b.stop()
    assert b.counters.coalesced > 0.8 * b.counters.samples
    folded = np.array(b.poses)
    rms_w = float(np.sqrt(np.mean(errors(wheels)[1] ** 2)))
    rms_c = float(np.sqrt(np.mean(errors(folded)[1] ** 2)))
    assert rms_c * 5 <= rms_w, (math.degrees(rms_w), math.degrees(rms_c))


def test_live_runner_takes_the_start_pose(tmp_path):
    """BridgeRunner(start=...) on a virtual bus, frames paced in real time (the car's messages have
    no sensor timestamp: the bridge integrates the speeds over reception time)."""
    import time
    import uuid

    from can_bridge.runner import BridgeRunner
    t_end = 2.5
    fr = [f for f in car_frames("speeds")[0] if f.timestamp <= t_end + 1e-9]
    bmap = load(tmp_path, map_text("speeds", gyro=False), "s.toml")
    ch = f"car-{uuid.uuid4().hex}"
    start = (3.0, 4.0, math.pi / 2)
    out = tmp_path / "live.csv"
    tx = can.Bus(interface="virtual", channel=ch)
    with BridgeRunner(bmap, {"interface": "virtual", "channel": ch}, csv_path=out, start=start) as runner:
        t0 = time.perf_counter()
        for f in fr:
            while (d := t0 + f.timestamp - time.perf_counter()) > 0:
                time.sleep(min(d, 0.002))
            tx.send(f)
        deadline = time.monotonic() + 10
        while runner.bridge.counters.accepted < len(fr) and time.monotonic() < deadline:
            time.sleep(0.02)
        runner.bridge.flush()
    tx.shutdown()
    with open(out, newline="") as f:
        rows = list(csv.reader(f))[1:]
    assert [float(v) for v in rows[0][1:4]] == pytest.approx(start, abs=1e-12)
    end = compose(start, truth(t_end)[0])  # 1.5 s of 4 m/s² along +y: 4.5 m
    assert end[1] == pytest.approx(4.0 + 4.5)
    # reception-time jitter of the paced sender (~1 ms per frame at <= 6 m/s) instead of the bound
    assert math.hypot(float(rows[-1][1]) - end[0], float(rows[-1][2]) - end[1]) <= 0.2
