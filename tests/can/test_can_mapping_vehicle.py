"""The vehicle keys of mapping files (direction, offset, [start], [gyro]): every malformed entry
ends in exit 2 and one line naming the file and the key, through the CLI; the pieces they drive
(direction-signed pulse counts, offsets, GyroOdometry's outage inflation) against hand-computed values."""

import math
import re

import can
import numpy as np
import pytest

from can_bridge import mapping
from can_bridge.bridge import OdometryBridge
from wmr_fmu.apps import canbridge as cli
from wmr_fmu.models.fusion import GyroOdometry
from wmr_fmu.models.odometry import DiffDriveOdometry

DBC = mapping.HERE / "dbc" / "car.dbc"
SPEEDS = mapping.builtin("car_speeds").read_text().replace('dbc = "../dbc/car.dbc"', f'dbc = "{DBC}"')
PULSES = mapping.builtin("car_pulses").read_text().replace('dbc = "../dbc/car.dbc"', f'dbc = "{DBC}"')
DIR_RL = 'direction = { message = "WHL_PUL", signal = "WHL_DIR_RL", forward = "FWD", reverse = "REV" }'


def edit(old, new, text=SPEEDS):
    assert old in text, old
    return text.replace(old, new)


CASES = {
    "direction unknown key": (edit("reverse = 1", "reverse = 1\nbackward = 1"),
                              r"\[direction\]: unknown key 'backward'"),
    "direction no reverse": (edit("reverse = 1", ""), r"\[direction\] lacks reverse"),
    "direction bad value": (edit("reverse = 1", 'reverse = "R"'),
                            r"\[direction\].reverse must be raw integer values of TCU_GEAR.GEAR_R .*got 'R'"),
    "direction value name typo": (edit('forward = "FWD", reverse = "REV"', 'forward = "FWD", reverse = "RVE"', PULSES),
                                  r"\[\[wheel\]\] 'RL': direction.reverse .*got 'RVE' \(did you mean 'REV'\?\).*value names"),
    "direction float": (edit("reverse = 1", "reverse = 1.0"), r"\[direction\].reverse must be raw integer values"),
    "direction both": (edit("reverse = 1", "reverse = 1\nforward = [0, 1]"),
                       r"\[direction\]: values \[1\] are both forward and reverse"),
    "direction signal": (edit('signal = "GEAR_R"', 'signal = "GEAR_RR"'),
                         r"\[direction\].signal: message 'TCU_GEAR' has no signal 'GEAR_RR' \(did you mean 'GEAR_R'\?\)"),
    "direction message": (edit('message = "TCU_GEAR"', 'message = "TCU_GEARS"'),
                          r"\[direction\].message 'TCU_GEARS' is not in car.dbc \(did you mean 'TCU_GEAR'\?\)"),
    "direction not table": (edit(DIR_RL, 'direction = "WHL_DIR_RL"', PULSES),
                            r"\[\[wheel\]\] 'RL': direction must be a table, got str"),
    "direction half the wheels": (edit(DIR_RL, "", PULSES),
                                  r"tick wheels RR have a direction signal, RL none: give all or none"),
    "direction on a counter": (edit(DIR_RL, 'direction = { message = "WHL_PUL", signal = "WHL_PUL_ALIVE", reverse = 1 }', PULSES),
                               r"direction of 'RL' reads WHL_PUL.WHL_PUL_ALIVE, the message's rolling counter"),
    "direction on a wheel signal": (edit(DIR_RL, 'direction = { message = "WHL_PUL", signal = "WHL_PUL_RR", reverse = 1 }', PULSES),
                                    r"direction of 'RL' reads WHL_PUL.WHL_PUL_RR, the signal of input 'RR'"),
    "offset string": (edit("offset = 0.003941066052890421", 'offset = "3.5 deg"'),
                      r"\[\[aux\]\] 'alpha': offset must be a finite number, got str"),
    "offset on ticks": (edit(DIR_RL, DIR_RL + "\noffset = 2", PULSES),
                        r"\[\[wheel\]\] 'RL': tick signals are raw integer counts, offset must be 0"),
    "offset typo": (edit("offset = 0.003941066052890421", "ofset = 0.0039"),
                    r"\[\[aux\]\] entry 1: unknown key 'ofset' \(did you mean 'offset'\?\)"),
    "start string": (edit("x = 0.0", 'x = "0"'), r"start.x must be a finite number, got str '0'"),
    "start key": (edit("phi = 0.0", "theta = 0.0"), r"\[start\]: unknown key 'theta'; known: x, y, phi"),
    "start not table": (re.sub(r"\[start\][^\n]*\nx = 0.0\ny = 0.0\nphi = 0.0", "", SPEEDS).replace(
        'dbc = "', 'start = [1.0, 2.0, 0.5]\ndbc = "'), r"\[start\] must be a table, got list \[1.0, 2.0, 0.5\]"),
    "start typo": (edit("[start]", "[strat]"), r"top level: unknown key 'strat' \(did you mean 'start'\?\)"),
    "start inf": (edit("y = 0.0", "y = inf"), r"start.y must be a finite number, got float inf"),
    "gyro mode": (edit('mode = "fused"', 'mode = "fuse"'),
                  r"gyro.mode must be one of 'fused', 'gyro', got 'fuse' \(did you mean 'fused'\?\)"),
    "gyro noise": (edit("noise_density = 1e-4", "noise_density = -1e-4"), r"gyro.noise_density must be >= 0"),
    "gyro window": (edit('mode = "fused"', 'mode = "fused"\nwindow = -1'), r"gyro.window must be >= 0, got -1"),
    "gyro key": (edit("bias_walk = 1e-5", "bias_wlak = 1e-5"), r"\[gyro\]: unknown key 'bias_wlak' \(did you mean 'bias_walk'\?\)"),
    "gyro scale zero": (edit("scale = 0.017453292519943295", "scale = 0"), r"gyro.scale must be a finite non-zero number"),
    "gyro bias string": (edit("bias_sigma = 0.02", "bias_sigma = 0.02\nbias = \"0.5 deg/s\""),
                         r"gyro.bias must be a finite number, got str"),
    "gyro signal": (edit('signal = "YAW_RATE"', 'signal = "YAWRATE"'),
                    r"\[gyro\].signal: message 'YRS_YAW' has no signal 'YAWRATE' \(did you mean 'YAW_RATE'\?\)"),
    "gyro lacks signal": (edit('signal = "YAW_RATE"\n', ""), r"\[gyro\] lacks signal"),
    "gyro on steering": (edit('message = "YRS_YAW"\nsignal = "YAW_RATE"', 'message = "SAS_STEERING"\nsignal = "SAS_Angle"'),
                         r"\[gyro\] reads SAS_STEERING.SAS_Angle, the signal of input 'alpha'"),
}


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    p = tmp_path_factory.mktemp("log") / "one.log"
    with can.Logger(str(p)) as w:
        w.on_message_received(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False, channel=0))
    return p


def _exit_2(text, log, tmp_path, capsys):
    m = tmp_path / "m.toml"
    m.write_text(text)
    with pytest.raises(SystemExit) as e:
        cli.main(["replay", str(log), "--map", str(m)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert err[-1].startswith("can-bridge replay: error: mapping file") and str(m) in err[-1]
    return err[-1]


@pytest.mark.parametrize("name", list(CASES))
def test_malformed_vehicle_key_exits_2_naming_it(name, log, tmp_path, capsys):
    text, match = CASES[name]
    line = _exit_2(text, log, tmp_path, capsys)
    assert re.search(match, line), line


def test_direction_on_a_signed_signal_is_refused(log, tmp_path, capsys):
    dbc = tmp_path / "signed.dbc"
    dbc.write_text(DBC.read_text().replace("WHL_SPD_RL : 32|14@1+ (0.03125,0) [0|511.96875]",
                                           "WHL_SPD_RL : 32|14@1- (0.03125,0) [-256|255.96875]"))
    text = SPEEDS.replace(f'dbc = "{DBC}"', f'dbc = "{dbc}"')
    line = _exit_2(text, log, tmp_path, capsys)
    assert "[[wheel]] 'RL': direction signs an unsigned signal; WHL_SPD.WHL_SPD_RL is signed already" in line


def test_vehicle_keys_are_read(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(edit("x = 0.0\ny = 0.0\nphi = 0.0", "x = 1.5\nphi = -0.25").replace(
        "reverse = 1", 'reverse = [1]\nforward = 0'))
    bm = mapping.load(p)
    assert bm.start == (1.5, 0.0, -0.25)
    d = bm.wheels[0].direction
    assert (d.message, d.signal, d.forward, d.reverse) == ("TCU_GEAR", "GEAR_R", {0}, {1}) and bm.wheels[1].direction == d
    assert bm.gyro.mode == "fused" and bm.gyro.noise_density == 1e-4 and bm.gyro.bias == 0.0
    assert bm.aux[0].offset == 0.003941066052890421
    est = bm.estimator()
    assert isinstance(est, GyroOdometry) and est.odo.bits == 32  # speeds: the virtual counters keep their width
    p.write_text(edit('signal = "GEAR_R"\nreverse = 1', 'signal = "GEAR_POS"\nreverse = "R"\nforward = ["D", 0]'))
    d = mapping.load(p).wheels[1].direction
    assert (d.forward, d.reverse) == ({5, 0}, {7}) and d.sign(6, last=-1) == -1 and d.sign(0) == 1  # N holds
    pul = mapping.load(mapping.builtin("car_pulses"))
    assert pul.wheels[0].direction.forward == {0} and pul.wheels[0].direction.reverse == {1}  # by VAL_ name
    assert pul.estimator().odo.bits == 9  # signed pulse increments span 2^8 each way
    assert pul.gyro.window == 1.0 and pul.estimator().window == 1.0 and est.window == 0.0


def _pulse_frame(db, t, rl, rr, dir_rl, dir_rr, alive):
    m = db.get_message_by_name("WHL_PUL")
    data = m.encode({"WHL_PUL_FL": 0, "WHL_PUL_FR": 0, "WHL_PUL_RL": rl, "WHL_PUL_RR": rr, "WHL_DIR_FL": 0,
                     "WHL_DIR_FR": 0, "WHL_DIR_RL": dir_rl, "WHL_DIR_RR": dir_rr, "WHL_PUL_ALIVE": alive % 16})
    return can.Message(timestamp=t, arbitration_id=m.frame_id, is_extended_id=False, data=data)


def test_direction_signed_pulses_unwrap_modulo_the_counter(tmp_path):
    """8-bit pulse counters: the increment is (n - n_prev) mod 256 signed by the direction; so
    up to 255 pulses per sample either way; a direction change inside a sample signs all of its
    pulses with the direction at its end (documented)."""
    text = PULSES
    text = re.sub(r"\n\[\[aux\]\].*?\n\n", "\n", text, flags=re.S)
    text = re.sub(r"\n\[gyro\].*?\n\n", "\n", text, flags=re.S)
    text = text.replace('\n[message.SAS_STEERING]\ncounter = "SAS_MsgCount"\n', "\n").replace(
        '\n[message.YRS_YAW]\ncounter = "YRS_ALIVE"\n', "\n").replace(
        'odometry = "AckermannOdometry"', 'odometry = "DiffDriveOdometry"').replace(
        "params = { d = 2.7, l = 1.6, r = 0.32, cpr = 48, bits = 8, alpha_max = 0.6, k = 1e-2 }",
        "params = { r = 0.32, L = 1.6, cpr = 48, bits = 8 }\nmax_wheel_speed = 3000.0")
    p = tmp_path / "m.toml"
    p.write_text(text)
    bm = mapping.load(p)
    db = bm.db
    # (RL raw, RR raw, dir RL, dir RR); dir 0 FWD, 1 REV, 2 STOP, 3 INVALID (the last two hold the sign)
    seq = [(250, 10, 0, 1), (194, 66, 0, 1), (194, 66, 2, 2), (190, 70, 1, 0), (0, 255, 3, 3), (10, 245, 0, 1)]
    b = OdometryBridge(bm, clock=lambda: 0.0)
    for k, (a, c, da, dc) in enumerate(seq):
        b.on_message_received(_pulse_frame(db, 0.02 * k, a, c, da, dc, k))
    # RL: +200 (250 -> 194 wraps), 0, -252 ((190 - 194) mod 256, REV), -66 (INVALID holds REV), +10
    # RR: -56, 0, +4, +185 (INVALID holds FWD), -246 ((245 - 255) mod 256, REV)
    assert b.counters.accepted == len(seq) and b.counters.direction_unknown == 4
    assert b.estimator.total_counts.tolist() == [200 - 252 - 66 + 10, -56 + 4 + 185 - 246]
    # a direction change inside one sample: RL turns 3 pulses forwards, then 1 back (counter
    # 100 -> 104), the signal says REV at the end: the sample contributes -4, not +2 (error 2 x 3)
    b = OdometryBridge(bm, clock=lambda: 0.0)
    for k, (a, da) in enumerate([(100, 0), (104, 1)]):
        b.on_message_received(_pulse_frame(db, 0.02 * k, a, 0, da, 0, k))
    assert b.estimator.total_counts.tolist() == [-4, 0]


def test_gyro_odometry_inflates_p_after_an_outage_like_the_wheels():
    """GyroOdometry(gap=...) adds the same slip variance per ambiguous wheel as EncoderOdometry."""
    def pair():
        w = DiffDriveOdometry(0.1, 0.5, 100, 8, k=1e-4)
        g = GyroOdometry(DiffDriveOdometry(0.1, 0.5, 100, 8, k=1e-4), 1e-3, mode="gyro")
        for e in (w, g):
            e.max_wheel_speed = 10.0
            e.update([0, 0], dt=0.02) if e is w else e.update([0, 0], 0.0, 0.02)
        return w, g
    w, g = pair()
    w.update([10, 10], dt=0.02, gap=5.0)
    g.update([10, 10], 0.0, 0.02, gap=5.0)
    assert w.wrap_ambiguous == g.wrap_ambiguous == 1 and g.distance_uncertain
    reach = 10.0 * 100 / (2 * math.pi) * 5.0 / 256  # counter ranges turned through in 5 s at 10 rad/s
    var = (reach * 0.1 * 2 * math.pi * 256 / 100) ** 2  # per wheel [m²]
    assert g.P[0, 0] == pytest.approx(2 * var / 4, rel=1e-6) and w.P[0, 0] == pytest.approx(g.P[0, 0], rel=1e-9)
    w2, g2 = pair()
    g2.update([10, 10], 0.0, 0.02, gap=0.02)
    assert g2.wrap_ambiguous == 0 and g2.P[0, 0] < 1e-3 * var


def test_gyro_rate_gets_scale_and_offset(tmp_path):
    """The [gyro] rate is DBC physical * scale + offset: an offset equal to minus the bias in
    mode "gyro" leaves a standing car's heading at 0."""
    text = edit('mode = "fused"', 'mode = "gyro"\noffset = -0.01')
    p = tmp_path / "m.toml"
    p.write_text(text)
    bm = mapping.load(p)
    db = bm.db
    b = OdometryBridge(bm, clock=lambda: 0.0, keep_poses=True)
    spd, gear, yaw, sas = (db.get_message_by_name(n) for n in ("WHL_SPD", "TCU_GEAR", "YRS_YAW", "SAS_STEERING"))
    for k in range(50):
        t = 0.02 * k
        for m, v in ((sas, {"SAS_Angle": 3.5, "SAS_Speed": 0, "SAS_MsgCount": k % 16}),
                     (yaw, {"YAW_RATE": math.degrees(0.01), "YRS_ALIVE": k % 16}),
                     (gear, {"GEAR_POS": 5, "GEAR_R": 0, "TCU_ALIVE": k % 16}),
                     (spd, {"WHL_SPD_FL": 0, "WHL_SPD_FR": 0, "WHL_SPD_RL": 0, "WHL_SPD_RR": 0})):
            b.on_message_received(can.Message(timestamp=t, arbitration_id=m.frame_id, is_extended_id=False,
                                              data=m.encode(v)))
    phi = np.array(b.poses)[:, 3]
    q = db.get_message_by_name("YRS_YAW").get_signal_by_name("YAW_RATE").scale  # deg/s per raw step
    assert np.abs(phi).max() <= math.radians(q / 2) * 0.98 and len(phi) == 50  # without: 0.0098 rad
