"""Calibration of every drive's odometry on synthetic robots with known geometry errors.

The robots are simulated independently of ``calibrate``'s dead reckoning: the plant is the
drive's model class with the *true* geometry (forward kinematics, exact arcs on 8 sub-steps
of piecewise-constant inputs), its wheel angles go through ``sensors.WheelEncoder`` (error
model for the noisy cases), and the truth is sampled with a delay and noise in a frame where
the robot does not start at the origin.
"""

import math

import numpy as np
import pytest

from wmr_fmu.models import calibrate as cal
from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront
from wmr_fmu.models.integrate import body_step
from wmr_fmu.models.odometry import (AckermannOdometry, BicycleOdometry, DiffDriveOdometry, MecanumOdometry,
                                     OmniOdometry, TrackedOdometry, TricycleOdometry)
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.sensors import WheelEncoder

DT, SUB = 0.01, 8
MISS = 1e-3  # noisy robots lose this fraction of count edges
CPR, BITS = 1 << 16, 32
START = np.array([1.5, -2.0, 0.7])  # robot start in the truth frame

# nominal geometry (what the user typed) and the true robot: 2 % radius, 3 % track, 1° steering
NOMINAL = {
    "diffdrive": dict(r_L=0.05, r_R=0.05, b=0.3),
    "tracked": dict(r_L=0.08, r_R=0.08, b=0.5, chi=1.2),
    "bicycle": dict(r=0.3, d=1.2),
    "tricycle": dict(r=0.2, d=0.9),
    "ackermann": dict(r=0.3, d=2.5),
    "mecanum": dict(r=0.05, l_xy=0.35),
    "omni": dict(r=0.04, R_b=0.2),
}
TRUE = {
    "diffdrive": dict(r_L=0.05 * 1.02, r_R=0.05, b=0.3 * 1.03),
    "tracked": dict(r_L=0.08, r_R=0.08 * 0.98, b=0.5, chi=1.2 * 1.03),
    "bicycle": dict(r=0.3 * 1.02, d=1.2 * 1.03, alpha_0=math.radians(1.0)),
    "tricycle": dict(r=0.2 * 0.98, d=0.9 * 1.03, alpha_0=math.radians(-1.0)),
    "ackermann": dict(r=0.3 * 1.02, d=2.5 * 1.03, alpha_0=math.radians(1.0)),
    "mecanum": dict(r=0.05 * 1.02, l_xy=0.35 * 1.03),
    "omni": dict(r=0.04 * 1.02, R_b=0.2 * 1.03),
}
N_WHEELS = {"diffdrive": 2, "tracked": 2, "bicycle": 1, "tricycle": 1, "ackermann": 2, "mecanum": 4, "omni": 3}


def plant(drive, tp, T):
    """True poses (N, 3), wheel angles (N, n) [rad], measured steering (N,) or None, times (N,)."""
    n = int(round(T / DT)) + 1
    t = np.arange(n) * DT
    q = np.zeros(3)
    th = np.zeros(N_WHEELS[drive])
    poses, angles, alpha_m = [q], [th], [0.0]
    for k in range(n - 1):
        tm = t[k] + 0.5 * DT  # inputs held over the sample period
        a_true = None
        if drive in ("diffdrive", "tracked"):
            w = np.array([7.0 + 4.0 * math.sin(0.31 * tm), 7.0 + 4.0 * math.sin(0.31 * tm + 2.0)])
            span = tp["b"] * tp.get("chi", 1.0)
            V = np.array([tp["r_L"] * w[0], tp["r_R"] * w[1]])
            dx, dy, dphi = 0.5 * (V[0] + V[1]), 0.0, (V[1] - V[0]) / span
        elif drive in ("bicycle", "tricycle"):
            w = np.array([6.0 + 2.0 * math.sin(0.2 * tm)])
            a_true = 0.35 * math.sin(0.23 * tm) + 0.15 * math.sin(0.61 * tm)
            dx, dy, dphi = (float(a) for a in BicycleFront(tp["d"]).twist(tp["r"] * w[0], a_true))
        elif drive == "ackermann":
            v = 5.0 + 2.0 * math.sin(0.2 * tm)
            a_true = 0.3 * math.sin(0.23 * tm) + 0.12 * math.sin(0.61 * tm)
            dx, dy, dphi = (float(a) for a in Ackermann(tp["d"], 1.5, tp["r"], 0.6).twist(v, a_true))
            w = np.array([(v - dphi * 0.75) / tp["r"], (v + dphi * 0.75) / tp["r"]])  # rear wheels, track 1.5
        elif drive == "mecanum":
            m = Mecanum(tp["r"], tp["l_xy"] / 2, tp["l_xy"] / 2)
            w = np.array(m.inverse(0.5 * math.sin(0.2 * tm), 0.4 * math.cos(0.15 * tm), 0.6 * math.sin(0.3 * tm)))
            dx, dy, dphi = (float(a) for a in m.forward(*w))
        else:
            o = Omni(tp["r"], tp["R_b"])
            w = o.inverse(0.5 * math.sin(0.2 * tm), 0.4 * math.cos(0.15 * tm), 0.6 * math.sin(0.3 * tm))
            dx, dy, dphi = (float(a) for a in o.forward(w))
        for _ in range(SUB):
            q = body_step(q, dx * DT / SUB, dy * DT / SUB, dphi * DT / SUB)
        th = th + w * DT
        poses.append(q)
        angles.append(th)
        if a_true is not None:
            alpha_m.append(a_true - tp.get("alpha_0", 0.0))
    steered = drive in ("bicycle", "tricycle", "ackermann")
    return np.array(poses), np.array(angles), (np.array(alpha_m) if steered else None), t


def to_truth_frame(poses):
    c, s = math.cos(START[2]), math.sin(START[2])
    return np.stack([START[0] + c * poses[:, 0] - s * poses[:, 1], START[1] + s * poses[:, 0] + c * poses[:, 1],
                     poses[:, 2] + START[2]], -1)


def robot(drive, *, T=60.0, noisy=False, seed=1, delay=0.0):
    """(counts, aux, t, truth poses, t_truth)."""
    poses, angles, alpha_m, t = plant(drive, TRUE[drive], T)
    rng = np.random.default_rng(seed)
    cols = []
    for i in range(angles.shape[1]):
        kw = dict(slip_sigma=0.005, count_noise=1.0, miss_prob=MISS, seed=seed * 10 + i) if noisy else {}
        enc = WheelEncoder(CPR if not noisy else 4096, BITS, **kw)
        cols.append(enc.measure_series(angles[:, i], DT))
    counts = np.stack(cols, -1)
    aux = {} if alpha_m is None else {"alpha": alpha_m + (rng.normal(0, 0.002, len(t)) if noisy else 0.0)}
    gt = to_truth_frame(poses)
    lag = int(round(delay / DT))  # truth stamped t shows the robot at t - delay
    t_truth = t[lag:]
    gt = gt[:len(t) - lag]
    if noisy:
        gt = gt + rng.normal(0, 1, gt.shape) * np.array([0.002, 0.002, 0.003])
    return counts, aux, t, gt, t_truth


def params(drive, noisy=False):
    return {**NOMINAL[drive], "cpr": 4096 if noisy else CPR, "bits": BITS}


@pytest.mark.parametrize("drive", list(NOMINAL))
def test_noise_free_recovers_the_true_geometry_to_01_percent(drive):
    counts, aux, t, gt, tt = robot(drive, T=40.0)
    res = cal.calibrate(drive, counts, aux, t, gt, params(drive), t_truth=tt)
    for k in res.fit:
        true = TRUE[drive].get(k, NOMINAL[drive].get(k))
        assert abs(res.params[k] - true) <= 1e-3 * abs(true), (k, res.params[k], true)
    assert abs(res.latency) < 1e-3
    np.testing.assert_allclose(res.start_pose, START, atol=2e-3)
    assert res.rms_after < 0.02 * res.rms_before and not res.warnings, res.table()


@pytest.mark.parametrize("drive", list(NOMINAL))
def test_noisy_counts_and_delayed_noisy_truth_within_3_standard_errors(drive):
    counts, aux, t, gt, tt = robot(drive, T=90.0, noisy=True, delay=0.04, seed=3)
    res = cal.calibrate(drive, counts, aux, t, gt, params(drive, noisy=True), t_truth=tt)
    # lost counts (miss_prob) make every wheel look larger by 1/(1 - miss_prob): that is the effective radius
    true_p = {**params(drive, noisy=True), **TRUE[drive]}
    true_p.update({k: v / (1.0 - MISS) for k, v in true_p.items() if k in ("r", "r_L", "r_R")})
    for k in res.fit:
        true = true_p[k]
        assert abs(res.params[k] - true) <= 3 * res.stderr[k], (k, res.params[k], true, res.stderr[k])
        if k != "alpha_0":  # informative: far tighter than the 2-3 % errors
            assert res.stderr[k] < 0.005 * abs(true), (k, res.stderr[k])
    assert abs(res.params.get("alpha_0", 0.0) - true_p.get("alpha_0", 0.0)) < 0.2 * math.radians(1.0)
    assert abs(res.latency - 0.04) <= max(3 * res.latency_stderr, 2e-3), (res.latency, res.latency_stderr)
    # with the true geometry (same latency, same alignment) the error is no smaller than 5 % below the
    # trajectory-refined fit's; the segment estimate is near it (its parameter errors are within 3 SE)
    ref = cal.calibrate(drive, counts, aux, t, gt, params(drive, noisy=True), t_truth=tt, objective="trajectory")
    rms_true = cal.trajectory_rms(drive, counts, aux, t, gt, true_p, latency=ref.latency, t_truth=tt)
    assert ref.rms_after <= 1.05 * rms_true, (ref.rms_after, rms_true)
    assert res.rms_after <= 3.0 * rms_true, (res.rms_after, rms_true)
    assert res.rms_before > 3 * ref.rms_after
    for k in res.fit:
        assert abs(ref.params[k] - res.params[k]) <= 5 * res.stderr[k] + 1e-4 * abs(res.params[k]), k


def test_closed_form_diff_drive_start_point_is_the_geometry_for_noise_free_data():
    counts, aux, t, gt, tt = robot("diffdrive", T=40.0)
    res = cal.calibrate("diffdrive", counts, aux, t, gt, params("diffdrive"), t_truth=tt, latency=False)
    # the closed form alone (no nonlinear iterations), against the true geometry
    p = params("diffdrive")
    seg = np.arange(0, len(t), 100)
    rel = cal._relative(np.column_stack([gt[:, :2], np.unwrap(gt[:, 2])]), seg[:-1], seg[1:])
    rL, rR, b = cal.diffdrive_closed_form(cal.wheel_angles(counts, BITS), rel, seg[:-1], seg[1:], p["cpr"])
    for v, k in ((rL, "r_L"), (rR, "r_R"), (b, "b")):
        assert abs(v - TRUE["diffdrive"][k]) < 2e-3 * TRUE["diffdrive"][k], (k, v)
        assert abs(res.params[k] - TRUE["diffdrive"][k]) < 1e-3 * TRUE["diffdrive"][k]


ESTIMATORS = {
    "diffdrive": lambda p: DiffDriveOdometry(p["r_L"], p["b"], p["cpr"], p["bits"]),
    "tracked": lambda p: TrackedOdometry(p["r_L"], p["b"], p["cpr"], p["bits"], chi=p["chi"]),
    "bicycle": lambda p: BicycleOdometry(p["d"], p["r"], p["cpr"], p["bits"]),
    "tricycle": lambda p: TricycleOdometry(p["d"], 0.5, p["r"], p["cpr"], p["bits"]),
    "ackermann": lambda p: AckermannOdometry(p["d"], 1.5, p["r"], p["cpr"], p["bits"]),
    "mecanum": lambda p: MecanumOdometry(p["r"], p["l_xy"] / 2, p["l_xy"] / 2, p["cpr"], p["bits"]),
    "omni": lambda p: OmniOdometry(p["r"], p["R_b"], p["cpr"], p["bits"]),
}


@pytest.mark.parametrize("drive", list(NOMINAL))
def test_dead_reckoning_is_the_odometry_estimator(drive):
    counts, aux, t, gt, tt = robot(drive, T=5.0)
    p = params(drive)
    q = cal.dead_reckon(drive, counts, aux, p)
    est = ESTIMATORS[drive](p)
    ref = [est.update(counts[k], **{a: v[k] for a, v in aux.items()}).copy() for k in range(len(t))]
    np.testing.assert_allclose(q, np.array(ref), atol=1e-9)


def test_params_from_odometry_maps_the_estimator_arguments():
    assert cal.params_from_odometry("DiffDriveOdometry", r=0.05, L=0.3, cpr=4096, bits=16) == \
        dict(r_L=0.05, r_R=0.05, b=0.3, cpr=4096, bits=16)
    assert cal.params_from_odometry("mecanum", r=0.05, l_x=0.2, l_y=0.15, cpr=10, bits=16)["l_xy"] == 0.35


@pytest.mark.parametrize("kw, msg", [
    (dict(fit=["r"]), "fit: \\['r'\\] must be distinct parameters of drive 'diffdrive'"),
    (dict(drive="tracked", fit=["b", "chi"]), "only as chi·b"),
    (dict(drive="hovercraft"), "drive must be one of"),
])
def test_bad_arguments_name_the_parameter(kw, msg):
    counts, aux, t, gt, tt = robot("diffdrive", T=2.0)
    drive = kw.pop("drive", "diffdrive")
    p = params("diffdrive") if drive != "tracked" else params("tracked")
    with pytest.raises(ValueError, match=msg):
        cal.calibrate(drive, counts, aux, t, gt, p, t_truth=tt, **kw)


def test_bad_data_is_refused_with_the_row():
    counts, aux, t, gt, tt = robot("diffdrive", T=2.0)
    gt[7, 1] = np.nan
    with pytest.raises(ValueError, match="ground_truth_poses must be finite, row 7"):
        cal.calibrate("diffdrive", counts, aux, t, gt, params("diffdrive"), t_truth=tt)
    with pytest.raises(ValueError, match="counts must have shape"):
        cal.calibrate("diffdrive", counts[:, :1], aux, t, gt, params("diffdrive"), t_truth=tt)


def _diffdrive_log(tmp_path, T=25.0):
    """A robot with the built-in diffdrive mapping's nominal geometry off by 2 % / 3 %, its 16-bit
    counts as WMR_ENC_01 frames (the project's DBC, CRC and counter) in a BLF log, and the truth CSV."""
    import can

    from can_bridge import mapping
    from can_bridge.codec import EncoderFrames
    bm = mapping.load(mapping.builtin("diffdrive"))
    prm = bm.params
    nominal = cal.params_from_odometry("DiffDriveOdometry", **prm)
    saved = TRUE["diffdrive"]
    TRUE["diffdrive"] = dict(r_L=prm["r"] * 1.02, r_R=prm["r"], b=prm["L"] * 1.03)
    try:
        poses, angles, _, t = plant("diffdrive", TRUE["diffdrive"], T)
    finally:
        true, TRUE["diffdrive"] = TRUE["diffdrive"], saved
    counts = np.stack([WheelEncoder(prm["cpr"], 32).measure_series(angles[:, i], DT) for i in range(2)], -1)
    enc = EncoderFrames(bm)
    log = tmp_path / "run.blf"
    with can.Logger(str(log)) as w:
        for k in range(len(t)):
            for m in enc.frames(counts[k], t[k]):
                w(m)
    gt = to_truth_frame(poses)
    truth = tmp_path / "truth.csv"
    np.savetxt(truth, np.column_stack([t, gt]), delimiter=",", header="t,x,y,phi", comments="", fmt="%.17g")
    return bm, nominal, true, counts, t, gt, log, truth


def test_calibration_over_can_equals_calibration_on_the_counts(tmp_path):
    from wmr_fmu.apps.calibrate import counts_from_can
    bm, nominal, true, counts, t, gt, log, _ = _diffdrive_log(tmp_path)
    t_can, c_can, aux = counts_from_can(log, bm)
    assert aux == {} and len(t_can) == len(t)
    np.testing.assert_allclose(t_can, t, atol=1e-9)
    np.testing.assert_array_equal(c_can % (1 << 16), counts % (1 << 16))  # 16-bit signals on the bus
    over_can = cal.calibrate("DiffDriveOdometry", c_can, aux, t_can, gt, nominal, t_truth=t)
    direct = cal.calibrate("diffdrive", counts, {}, t, gt, {**nominal, "bits": 32}, t_truth=t)
    for k in direct.fit:
        assert over_can.params[k] == pytest.approx(direct.params[k], rel=1e-9)
        assert abs(direct.params[k] - true[k]) < 2e-3 * true[k]  # cpr 4096: quantisation limits it
    assert over_can.rms_after == pytest.approx(direct.rms_after, rel=1e-6)


def test_cli_calibrates_a_can_log_and_a_counts_csv(tmp_path, capsys):
    from wmr_fmu.apps.wmr import main
    bm, nominal, true, counts, t, gt, log, truth = _diffdrive_log(tmp_path, T=15.0)
    assert main(["calibrate", str(log), "--map", "diffdrive", "--truth", str(truth), "--fit", "r_L,r_R,b",
                 "--plot", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.split() and ln.split()[0] in true}
    for k, v in true.items():
        assert abs(float(rows[k][2]) - v) < 3e-3 * v, rows[k]
    assert (tmp_path / "p.png").stat().st_size > 10000
    csv_log = tmp_path / "counts.csv"
    np.savetxt(csv_log, np.column_stack([t, counts]), delimiter=",", header="t,count_L,count_R", comments="",
               fmt=["%.17g", "%d", "%d"])
    assert main(["calibrate", str(csv_log), "--map", "diffdrive", "--truth", str(truth)]) == 0
    out2 = capsys.readouterr().out
    assert [ln for ln in out2.splitlines() if ln.startswith("r_L")] == [ln for ln in out.splitlines()
                                                                        if ln.startswith("r_L")]
    assert (tmp_path / "counts.calibration.png").is_file()


@pytest.mark.parametrize("args, needle", [
    (["--fit", "r,l_xy"], "fit: ['r', 'l_xy'] must be distinct parameters of drive 'diffdrive'"),
    (["--truth", "BAD"], "line 3: column y: expected a number, got 'oops'"),
    (["--truth", "none.csv"], "none.csv: no such file"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, needle):
    from wmr_fmu.apps.wmr import main
    bm, nominal, true, counts, t, gt, log, truth = _diffdrive_log(tmp_path, T=3.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,phi\n0,0,0,0\n0.01,0,oops,0\n")
    argv = ["calibrate", str(log), "--map", "diffdrive", "--truth", str(truth)]
    for i in range(0, len(args), 2):
        v = str(bad) if args[i + 1] == "BAD" else (str(tmp_path / args[i + 1]) if args[i + 1].endswith(".csv")
                                                    else args[i + 1])
        if args[i] in argv:
            argv[argv.index(args[i]) + 1] = v
        else:
            argv += [args[i], v]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_encoder_radius_bias_and_lost_counts_are_recovered_as_the_wheel_radii():
    # the plant has the nominal geometry; the encoders see wheels 2 % larger (left) and 1 % smaller
    # (right), and the right one loses every 50th edge: the odometry needs r(1+b) and r/(1 - 1/50)
    nom = NOMINAL["diffdrive"]
    poses, angles, _, t = plant("diffdrive", nom, 40.0)
    encs = [WheelEncoder(CPR, BITS, radius_bias=0.02), WheelEncoder(CPR, BITS, radius_bias=-0.01, miss_every=50)]
    counts = np.stack([e.measure_series(angles[:, i], DT) for i, e in enumerate(encs)], -1)
    res = cal.calibrate("diffdrive", counts, {}, t, to_truth_frame(poses), params("diffdrive"))
    want = {"r_L": nom["r_L"] * 1.02, "r_R": nom["r_R"] * 0.99 / (1 - 1 / 50), "b": nom["b"]}
    for k, v in want.items():
        assert abs(res.params[k] - v) < 1e-3 * v, (k, res.params[k], v)
