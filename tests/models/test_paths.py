"""Path inverse kinematics, turn–drive–turn and the trajectory generator (docs/models.md §5)."""

import math

import numpy as np
import pytest

from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear, BicycleSteerRate, Tricycle
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.paths import (Circle, Lemniscate, Line, SampledPath, Trajectory, drive_inputs,
                                  turn_drive_turn)
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.models.trailer import TricycleTrailer
from wmr_fmu.models.unicycle import Unicycle


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------- analytic paths
@pytest.mark.parametrize("R", [2.0, -0.7])
def test_circle_ik_closed_forms(R):
    speed, pose0 = 1.3, np.array([1.0, -2.0, 0.5])
    c = Circle(R, speed=speed, pose0=pose0)
    t = np.linspace(0, 3 * c.period, 301)
    ik = c.ik(t)
    np.testing.assert_allclose(ik["v"], speed, rtol=1e-14)
    np.testing.assert_allclose(ik["omega"], speed / R, rtol=1e-13)
    np.testing.assert_allclose(ik["kappa"], 1 / R, rtol=1e-13)
    np.testing.assert_allclose(ik["kappa_dot"], 0, atol=1e-12)
    np.testing.assert_allclose(ik["phi"], pose0[2] + speed / R * t, rtol=1e-14, atol=1e-14)  # unwrapped
    # on the circle with centre R to the left of the start pose, at the point of its own heading
    centre = pose0[:2] + R * np.array([-math.sin(pose0[2]), math.cos(pose0[2])])
    np.testing.assert_allclose(ik["x"] - centre[0], R * np.sin(ik["phi"]), atol=1e-12)
    np.testing.assert_allclose(ik["y"] - centre[1], -R * np.cos(ik["phi"]), atol=1e-12)
    back = c.ik(t, reverse=True)
    np.testing.assert_allclose(back["v"], -speed, rtol=1e-14)
    np.testing.assert_allclose(back["omega"], speed / R, rtol=1e-13)
    np.testing.assert_allclose(back["kappa"], -1 / R, rtol=1e-13)
    np.testing.assert_allclose(back["phi"], ik["phi"] + np.pi, rtol=1e-15)
    assert Circle(R, period=4.0).speed == pytest.approx(2 * math.pi * abs(R) / 4.0)


def test_line_ik():
    ik = Line(0.8, pose0=(1, 2, 2.0)).ik(np.array([0.0, 2.5]))
    np.testing.assert_allclose(ik["x"], [1, 1 + 2.0 * math.cos(2.0)])
    np.testing.assert_allclose(ik["y"], [2, 2 + 2.0 * math.sin(2.0)])
    np.testing.assert_allclose([ik["v"], ik["omega"], ik["kappa"], ik["phi"]], [[0.8] * 2, [0] * 2, [0] * 2, [2] * 2])


def _central(f, t, h):
    """Hand-written central differences of positions f(t) (..., 2): first, second, third derivative."""
    p2, p1, p0, m1, m2 = (f(t + k * h) for k in (2, 1, 0, -1, -2))
    return ((p1 - m1) / (2 * h), (p1 - 2 * p0 + m1) / h ** 2, (p2 - 2 * p1 + 2 * m1 - m2) / (2 * h ** 3))


def test_lemniscate_curvature_matches_finite_differences_of_its_samples():
    lem = Lemniscate(2.0, period=20.0, pose0=(0.5, -1.0, 0.3))
    t = np.linspace(0, 40, 801)
    pos = lambda s: lem.derivatives(s)[0]
    d1, d2, d3 = _central(pos, t, 1e-3)
    p, a1, a2, a3 = lem.derivatives(t)
    np.testing.assert_allclose(a1, d1, atol=1e-6)
    np.testing.assert_allclose(a2, d2, atol=1e-5)
    np.testing.assert_allclose(a3, d3, atol=1e-4)
    kappa_fd = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3
    ik = lem.ik(t)
    np.testing.assert_allclose(ik["kappa"], kappa_fd, atol=1e-5)
    np.testing.assert_allclose(ik["omega"], ik["v"] * ik["kappa"], rtol=1e-12, atol=1e-15)
    def kappa_of(s):
        e1, e2, _ = _central(pos, s, 1e-3)
        return (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / np.hypot(e1[:, 0], e1[:, 1]) ** 3
    kdot_fd = (kappa_of(t + 1e-2) - kappa_of(t - 1e-2)) / 2e-2
    np.testing.assert_allclose(ik["kappa_dot"], kdot_fd, atol=2e-3)


def test_lemniscate_speed_never_zero_and_heading_continuous_and_periodic():
    a, P = 1.5, 12.0
    lem = Lemniscate(a, period=P)
    t = np.linspace(-P, 3 * P, 40001)
    ik = lem.ik(t)
    # |v| = aΩ√(cos²u + cos²2u); cos u = 0 forces cos 2u = −1, so the minimum is > 0
    u = np.linspace(0, 2 * np.pi, 200001)
    v_min = a * 2 * np.pi / P * np.sqrt(np.min(np.cos(u) ** 2 + np.cos(2 * u) ** 2))
    assert v_min > 0.5 * a * 2 * np.pi / P
    assert ik["v"].min() >= v_min * (1 - 1e-9)
    np.testing.assert_allclose(wrap(ik["phi"] - np.arctan2(*lem.derivatives(t)[1][..., ::-1].T)), 0, atol=1e-12)
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(ik["phi"]))) < 1.01 * np.max(np.abs(ik["omega"])) * dt  # no 2π jumps
    np.testing.assert_allclose(lem.ik(t + P)["phi"], ik["phi"], atol=1e-9)  # figure-eight: no net turn
    assert lem.ik(0.0)["phi"] == pytest.approx(math.pi / 4)
    # mean speed option: one lap takes lap_length / speed
    assert Lemniscate(a, speed=0.7).period == pytest.approx(lem.lap_length() / 0.7, rel=1e-12)
    # lap length against a fine polyline of the curve
    pts = lem.derivatives(np.linspace(0, P, 200001))[0]
    assert lem.lap_length() == pytest.approx(np.sum(np.hypot(*np.diff(pts, axis=0).T)), rel=1e-9)


# ---------------------------------------------------------------- driving the model with the IK inputs
def _track(drive, lem, n_steps, q0):
    """Drive the exact model one lap with inputs sampled at each step's midpoint; max position error."""
    T = lem.period / n_steps
    q, err = q0, 0.0
    for k in range(n_steps):
        ref = Trajectory(lem, drive=drive).reference((k + 0.5) * T)
        u = [ref[name] for name in drive.inputs]
        q = drive.step(q, *u, T=T)
        p = lem.derivatives((k + 1) * T)[0]
        err = max(err, float(np.hypot(*(q[:2] - p))))
    return err, q


@pytest.mark.parametrize("drive", [DiffDrive(0.05, 0.3), Unicycle(), BicycleFront(0.4), BicycleRear(0.4),
                                   Ackermann(0.2, 0.3, 0.1), Tricycle(0.4, 0.3, 0.1, drive="rear"),
                                   Mecanum(0.05, 0.2, 0.15), Omni(0.04, 0.2, n=3), Tracked(0.1, 0.5, chi=1.3),
                                   BicycleSteerRate(0.4, n_sub=4), TricycleTrailer(0.4, 0.8, 0.1)],
                         ids=lambda d: type(d).__name__)
def test_exact_model_driven_by_ik_inputs_follows_the_lemniscate(drive):
    lem = Lemniscate(2.0, period=20.0, pose0=(1.0, 0.5, -0.4))
    ik0 = lem.ik(0.0)
    q0 = np.array([ik0["x"], ik0["y"], ik0["phi"]], dtype=float)
    if isinstance(drive, BicycleSteerRate):
        q0 = np.append(q0, Trajectory(lem, drive=drive).reference(0.0)["alpha_ref"])
    elif isinstance(drive, TricycleTrailer):
        q0 = np.append(q0, q0[2])  # trailer in line; the tractor's reference point follows the path
    errs = [_track(drive, lem, n, q0)[0] for n in (50, 100, 200)]
    assert errs[1] < errs[0] / 3 and errs[2] < errs[1] / 3  # second order in the step
    assert errs[2] < 2e-3


def test_ackermann_ik_saturates_where_the_curvature_is_too_tight():
    # at the lemniscate's ends (u = π/2) κ = −1/a (hand: ẋ = 0, ẏ = −aΩ, ẍ = −aΩ², ÿ = 0);
    # with a = 1 that needs |alpha| = atan(d/a) = 1.19 > alpha_max = 0.6
    ref = Trajectory("lemniscate", size=1.0, period=10.0, drive=Ackermann(2.5, 1.5, 0.3)).reference(2.5)
    assert ref["kappa_ref"] == pytest.approx(-1 / 1.0, rel=1e-12)
    assert ref["alpha"] == pytest.approx(-0.6)


# ---------------------------------------------------------------- sampled paths
@pytest.mark.parametrize("warp", [0.0, 0.3])
def test_sampled_path_ik_agrees_with_the_analytic_ik(warp):
    lem = Lemniscate(2.0, period=20.0)
    errs = []
    for n in (1000, 2000):
        s = np.linspace(0, 20, n)
        t = s + warp * np.sin(2 * np.pi * s / 20)  # non-uniform, still increasing
        p = lem.derivatives(t)[0]
        sp = SampledPath(t, p[:, 0], p[:, 1])
        got, want = sp.ik(), lem.ik(t)
        e = {k: np.max(np.abs(got[k] - want[k])) for k in ("v", "omega", "kappa", "phi", "kappa_dot")}
        assert e["v"] < 1e-8 and e["phi"] < 1e-8 and e["kappa"] < 2e-6 and e["kappa_dot"] < 2e-4  # ends included
        errs.append(e)
    # 5-point differences: orders 4 (v, phi), 3 (omega, kappa), 2 (kappa_dot) on any spacing
    for k, f in (("v", 10), ("phi", 10), ("omega", 6), ("kappa", 6), ("kappa_dot", 3)):
        assert errs[1][k] < errs[0][k] / f
    # interpolation between samples
    mid = sp.ik(np.array([3.3, 17.1]))
    np.testing.assert_allclose(mid["kappa"], lem.ik(np.array([3.3, 17.1]))["kappa"], atol=3e-4)


def test_trajectory_from_a_sampled_path_matches_the_analytic_trajectory():
    lem = Lemniscate(2.0, period=20.0)
    t = np.linspace(0, 20, 2001)
    p = lem.derivatives(t)[0]
    dd = DiffDrive(0.05, 0.3)
    tq = np.array([0.0, 1.234, 7.5, 19.99])
    got = Trajectory(SampledPath(t, p[:, 0], p[:, 1]), drive=dd).reference(tq)
    want = Trajectory("lemniscate", size=2.0, period=20.0, drive=dd).reference(tq)
    for k in ("x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "omega_L", "omega_R"):
        np.testing.assert_allclose(got[k], want[k], rtol=1e-4, atol=1e-4)


def test_sampled_path_heading_is_unwrapped():
    t = np.linspace(0, 30, 3000)
    c = Circle(1.0, speed=1.0)
    p = c.derivatives(t)[0]
    sp = SampledPath(t, p[:, 0], p[:, 1])
    np.testing.assert_allclose(sp.ik()["phi"], t, atol=1e-4)  # heading = t, up to 30 rad


# ---------------------------------------------------------------- turn–drive–turn
def _simulate(drive, q, phases):
    for ph in phases:
        q = drive.step(q, *ph.inputs.values(), T=ph.T)
    return q


def test_turn_drive_turn_hand_case():
    dd, v = DiffDrive(0.05, 0.4), 0.5
    ph = turn_drive_turn([0, 0, 0], [1, 1, math.pi], dd, v)
    assert [p.name for p in ph] == ["turn", "drive", "turn"]
    # turn π/4 left at φ' = 2v_R/L, drive √2, turn 3π/4 left
    np.testing.assert_allclose([p.T for p in ph], [math.pi / 4 * 0.4 / (2 * v), math.sqrt(2) / v,
                                                    3 * math.pi / 4 * 0.4 / (2 * v)], rtol=1e-14)
    np.testing.assert_allclose(list(ph[0].inputs.values()), [-v / 0.05, v / 0.05])  # v_L = −v_R
    np.testing.assert_allclose(list(ph[1].inputs.values()), [v / 0.05, v / 0.05])
    np.testing.assert_allclose(_simulate(dd, np.zeros(3), ph), [1, 1, math.pi], atol=1e-14)


def test_turn_drive_turn_reaches_random_goals_exactly():
    rng = np.random.default_rng(4)
    dd = DiffDrive(0.05, 0.3)
    q0 = rng.uniform(-3, 3, (200, 3))
    goal = rng.uniform(-3, 3, (200, 3))
    goal[:5, :2] = q0[:5, :2]  # pure rotations
    ph = turn_drive_turn(q0, goal, dd, 0.4, omega=1.1)
    q = _simulate(dd, q0, ph)
    np.testing.assert_allclose(q[:, :2], goal[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(wrap(q[:, 2] - goal[:, 2]), 0, atol=1e-12)
    assert np.all(ph[0].T[:5] == 0) and np.all(ph[1].T[:5] == 0)
    assert np.all(np.abs(ph[0].T * 1.1) <= np.pi + 1e-12)  # short way round


@pytest.mark.parametrize("drive", [BicycleFront(0.5), Tracked(0.1, 0.5, chi=1.4), Mecanum(0.05, 0.2, 0.15),
                                   Omni(0.04, 0.2, n=4), Unicycle()], ids=lambda d: type(d).__name__)
def test_turn_drive_turn_with_other_drives_that_turn_in_place(drive):
    q0, goal = np.array([0.5, -1.0, 2.0]), np.array([-2.0, 1.5, -2.5])
    q = _simulate(drive, q0, turn_drive_turn(q0, goal, drive, 0.6, omega=0.9))
    np.testing.assert_allclose(q[:2], goal[:2], atol=1e-9)
    assert abs(wrap(q[2] - goal[2])) < 1e-12


def test_turn_drive_turn_refuses_drives_that_cannot_turn_in_place():
    with pytest.raises(ValueError, match="Ackermann cannot follow the turn phase"):
        turn_drive_turn([0, 0, 0], [1, 1, 0], Ackermann(), 1.0, omega=0.5)
    with pytest.raises(ValueError, match="^omega must be given for BicycleFront"):
        turn_drive_turn([0, 0, 0], [1, 1, 0], BicycleFront(), 1.0)
    with pytest.raises(ValueError, match="^v must be > 0"):
        turn_drive_turn([0, 0, 0], [1, 1, 0], DiffDrive(), 0.0)
    with pytest.raises(ValueError, match=r"^q_goal must have shape \(\.\.\., 3\)"):
        turn_drive_turn([0, 0, 0], [1, 1], DiffDrive(), 1.0)


# ---------------------------------------------------------------- trajectory generator
def test_trajectory_circle_references_against_closed_forms():
    R, v, r, L = 1.5, 0.6, 0.05, 0.3
    tr = Trajectory("circle", size=R, speed=v, drive=DiffDrive(r, L))
    t = np.linspace(0, 50, 12).reshape(3, 4)
    ref = tr.reference(t)
    assert set(ref) == {"x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "kappa_ref", "omega_L", "omega_R"}
    assert all(a.shape == (3, 4) for a in ref.values())
    w = v / R
    np.testing.assert_allclose(ref["phi_ref"], w * t, rtol=1e-14)  # 20 rad by t = 50: never wrapped
    np.testing.assert_allclose(ref["x_ref"], R * np.sin(w * t), atol=1e-12)
    np.testing.assert_allclose(ref["omega_L"], (v - w * L / 2) / r, rtol=1e-13)
    np.testing.assert_allclose(ref["omega_R"], (v + w * L / 2) / r, rtol=1e-13)


def test_trajectory_wheel_speed_extras_for_car_tricycle_and_steer_rate():
    R, v = 4.0, 2.0
    car = Ackermann(d=2.0, l=1.0, r=0.3)
    ref = Trajectory("circle", size=R, speed=v, drive=car).reference(np.array([0.0, 1.0]))
    w = v / R
    np.testing.assert_allclose(ref["alpha"], math.atan(2.0 / R))
    np.testing.assert_allclose(ref["omega_RL"], w * (R - 0.5) / 0.3)           # docs/models.md §7
    np.testing.assert_allclose(ref["omega_FR"], w * math.hypot(R + 0.5, 2.0) / 0.3)
    tri = Tricycle(1.0, 0.6, 0.2, drive="front")
    ref = Trajectory("circle", size=-R, speed=v, drive=tri).reference(0.0)
    np.testing.assert_allclose([ref["v_s"], ref["alpha"]], [v / math.cos(math.atan(1 / R)), -math.atan(1 / R)])
    np.testing.assert_allclose([ref["omega_RL"], ref["omega_RR"]], [-w * (-R - 0.3) / 0.2, -w * (-R + 0.3) / 0.2])
    ref = Trajectory("circle", size=R, speed=v, drive=BicycleSteerRate(1.0)).reference(3.0)
    np.testing.assert_allclose([ref["v"], ref["gamma"], ref["alpha_ref"]], [v, 0.0, math.atan(1 / R)], atol=1e-15)


def test_trajectory_line_and_reverse_and_omni_input():
    ref = Trajectory("line", speed=0.5, drive=Omni(0.04, 0.2, n=3), pose0=(1, 1, math.pi / 2)).reference([0.0, 4.0])
    np.testing.assert_allclose([ref["x_ref"], ref["y_ref"]], [[1, 1], [1, 3]], atol=1e-15)
    assert ref["omega"].shape == (2, 3)
    # §8: ω_i = (−sin θ_i v_x + cos θ_i v_y + R_b ω)/r with v_x = 0.5, v_y = ω = 0
    np.testing.assert_allclose(ref["omega"][0], -np.sin(2 * np.pi * np.arange(3) / 3) * 0.5 / 0.04, atol=1e-12)
    back = Trajectory("line", speed=0.5, drive=DiffDrive(0.05, 0.3), reverse=True).reference(2.0)
    assert back["x_ref"] == pytest.approx(1.0) and back["v_ref"] == pytest.approx(-0.5)
    assert back["phi_ref"] == pytest.approx(math.pi)
    np.testing.assert_allclose([back["omega_L"], back["omega_R"]], [-10.0, -10.0])


@pytest.mark.parametrize("kw,msg", [
    (dict(shape="square"), "^shape must be one of"),
    (dict(shape="lemniscate", size=-1.0, period=5.0), "^size must be > 0"),
    (dict(shape="circle", size=0.0, speed=1.0), "^R must be nonzero"),
    (dict(shape="circle", size=1.0, speed=1.0, period=2.0), "^give exactly one of speed and period"),
    (dict(shape="circle", size=1.0), "^give exactly one of speed and period"),
    (dict(shape="circle", size=np.inf, speed=1.0), "^size must be finite"),
    (dict(shape="line", size=2.0, speed=1.0), "^size is not used by shape 'line'"),
    (dict(shape="line"), "^speed must be given"),
    (dict(shape="line", speed=-1.0), "^speed must be > 0"),
    (dict(shape="lemniscate", size=1.0, period=0.0), "^period must be > 0"),
    (dict(shape="circle", size=1.0, speed=1.0, pose0=(0, 0)), r"^pose0 must be \(x0, y0, phi0\)"),
    (dict(shape="circle", size=1.0, speed=1.0, drive=object()), "^drive must be one of"),
])
def test_trajectory_bad_parameters(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Trajectory(**kw)


def test_bad_times_and_samples():
    with pytest.raises(ValueError, match="^t must be finite"):
        Trajectory("circle", size=1.0, speed=1.0).reference([0.0, np.nan])
    with pytest.raises(ValueError, match=r"^t must be strictly increasing, got t\[2\]=2.0, t\[3\]=2.0"):
        SampledPath([0, 1, 2, 2, 3], [0, 1, 2, 3, 4], [0] * 5)
    with pytest.raises(ValueError, match="^path speed must be nonzero, but it is zero at sample 0"):
        SampledPath([0, 1, 2, 3, 4], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"^y must have the shape of t"):
        SampledPath([0, 1, 2, 3, 4], [0, 1, 2, 3, 4], [0, 0, 0])
    with pytest.raises(ValueError, match=r"^t must lie in the sampled range \[0.0, 4.0\]"):
        SampledPath([0, 1, 2, 3, 4], [0, 1, 2, 3, 4], [0] * 5).ik(4.5)
    with pytest.raises(ValueError, match=r"^t must be a 1-D array of at least 5 samples"):
        SampledPath([0, 1, 2, 3], [0, 1, 2, 3], [0] * 4)
    with pytest.raises(ValueError, match="kappa_dot is needed"):
        drive_inputs(BicycleSteerRate(), 1.0, 0.1)
