"""Drive kinematics against docs/models.md §2-§8: check values, closed forms, hand derivations.

The references here are written independently of the models: rigid-body
velocities of the wheel centres, the closed-form circle of a constant twist, the
tractrix of a trailer, Gauss-Legendre quadrature of the steering-rate bicycle.
"""

import math

import numpy as np
import pytest

from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear, BicycleSteerRate, Tricycle
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.models.trailer import TricycleTrailer
from wmr_fmu.models.unicycle import Unicycle

RNG = np.random.default_rng(20261213)


def rot(phi):
    """Body→global rotation of a 2-vector."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


# --- docs/models.md check values ---------------------------------------------------------

@pytest.mark.parametrize("method,expected", [
    ("exact", (1.26221, 0.68955, 1.0)),
    ("rk2", (1.31637, 0.71914, 1.0)),
    ("euler", (1.5, 0.0, 1.0)),
])
def test_section3_check_values_through_every_unicycle_form_drive(method, expected):
    # r = L = 1, omega_L = 1, omega_R = 2 is v = 1.5 m/s, omega = 1 rad/s
    q0 = np.zeros(3)
    d = 0.8
    alpha_rear = math.atan(d / 1.5)            # v tan(alpha)/d = 1
    alpha_front = math.atan2(d * 1.0, 1.5)     # v_s cos = 1.5, v_s sin/d = 1
    v_s = math.hypot(1.5, d)
    poses = [
        DiffDrive(r=1, L=1).step(q0, 1.0, 2.0, T=1.0, method=method),
        Unicycle().step(q0, 1.5, 1.0, T=1.0, method=method),
        BicycleRear(d).step(q0, 1.5, alpha_rear, T=1.0, method=method),
        BicycleFront(d).step(q0, v_s, alpha_front, T=1.0, method=method),
        Tricycle(d, 0.5, 0.1, drive="rear").step(q0, 1.5, alpha_rear, T=1.0, method=method),
        Ackermann(d, 0.5, 0.1, alpha_max=1.2).step(q0, 1.5, alpha_rear, T=1.0, method=method),
        Tracked(r=1, B=1).step(q0, 1.0, 2.0, T=1.0, method=method),
        Mecanum(r=1, l_x=0.3, l_y=0.2).step(q0, *Mecanum(1, 0.3, 0.2).inverse(1.5, 0.0, 1.0),
                                             T=1.0, method=method),
    ]
    for q in poses:
        np.testing.assert_allclose(q, expected, atol=5e-6)


def test_section7_ackermann_check_values_and_turn_signs():
    car = Ackermann(d=2.0, l=1.0, r=0.3)
    a_L, a_R = car.steering_angles(0.3)
    assert a_L == pytest.approx(0.323487, abs=5e-7)   # left turn: left wheel is inner
    assert a_R == pytest.approx(0.279609, abs=5e-7)
    a_L, a_R = car.steering_angles(-0.3)
    assert a_L == pytest.approx(-0.279609, abs=5e-7)  # right turn: right wheel is inner
    assert a_R == pytest.approx(-0.323487, abs=5e-7)


def test_ackermann_angles_equal_the_icr_formulas():
    d, l = 2.7, 1.6
    car = Ackermann(d, l, 0.3, alpha_max=1.0)
    alpha = RNG.uniform(0.05, 1.0, 50) * RNG.choice([-1, 1], 50)
    R = d / np.tan(np.abs(alpha))
    inner = np.pi / 2 - np.arctan((R - l / 2) / d)
    outer = np.arctan(d / (R + l / 2))
    a_L, a_R = car.steering_angles(alpha)
    np.testing.assert_allclose(a_L, np.where(alpha > 0, inner, -outer), rtol=0, atol=1e-13)
    np.testing.assert_allclose(a_R, np.where(alpha > 0, outer, -inner), rtol=0, atol=1e-13)
    # every wheel axle passes through the ICR (0, R) for a left turn
    left = alpha > 0
    np.testing.assert_allclose(np.tan(a_L[left]) * (R[left] - l / 2), d, rtol=1e-12)
    np.testing.assert_allclose(np.tan(a_R[left]) * (R[left] + l / 2), d, rtol=1e-12)


def test_ackermann_wheel_speeds_are_rigid_body_speeds_of_the_wheel_centres():
    d, l, r, r_f = 2.5, 1.5, 0.3, 0.35
    car = Ackermann(d, l, r, alpha_max=0.6, r_f=r_f)
    v = RNG.uniform(-10, 10, 40)
    alpha = RNG.uniform(-0.6, 0.6, 40)
    w = v * np.tan(alpha) / d
    R = d / np.tan(alpha)
    # docs/models.md §7 with the ICR radius (signed R, so the formulas hold for both turns)
    np.testing.assert_allclose(car.wheel_speeds(v, alpha)[0], w * (R - l / 2) / r, rtol=1e-11)
    np.testing.assert_allclose(car.wheel_speeds(v, alpha)[1], w * (R + l / 2) / r, rtol=1e-11)
    om_RL, om_RR, om_FL, om_FR = car.wheel_speeds(v, alpha)
    a_L, a_R = car.steering_angles(alpha)
    for (x_i, y_i), om, a, rad in [((0, l / 2), om_RL, 0 * alpha, r), ((0, -l / 2), om_RR, 0 * alpha, r),
                                    ((d, l / 2), om_FL, a_L, r_f), ((d, -l / 2), om_FR, a_R, r_f)]:
        vel = np.stack([v - w * y_i, w * x_i])          # body velocity of the wheel centre
        heading = np.stack([np.cos(a), np.sin(a)])
        np.testing.assert_allclose(om * rad, np.sum(vel * heading, 0), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.abs(om * rad), np.hypot(*vel), rtol=1e-12)
        # no lateral slip: the velocity is along the wheel
        np.testing.assert_allclose(vel[1] * heading[0] - vel[0] * heading[1], 0, atol=1e-12)


def test_ackermann_straight_is_finite_and_exact():
    car = Ackermann(2.0, 1.0, 0.25)
    assert car.steering_angles(0.0) == (0.0, 0.0)
    speeds = car.wheel_speeds(3.0, 0.0)
    assert np.all(np.isfinite(speeds))
    np.testing.assert_array_equal(speeds, [12.0, 12.0, 12.0, 12.0])
    assert car.inverse(3.0, 0.0)[1] == 0.0


# --- circles and straight lines ------------------------------------------------------

def _circle_cases():
    d = 0.9
    return [
        ("unicycle", Unicycle(), (np.linspace(0.5, 3, 6), np.linspace(-1.5, 1.2, 6)),
         lambda v, w: (v, 0 * v, w)),
        ("bicycle_front", BicycleFront(d), (np.linspace(0.5, 3, 6), np.linspace(-1.4, 1.3, 6)),
         lambda vs, a: (vs * np.cos(a), 0 * vs, vs * np.sin(a) / d)),
        ("bicycle_rear", BicycleRear(d), (np.array([-2.0, -1.1, 0.4, 1.0, 2.2, 3.0]), np.linspace(-1.2, 1.3, 6)),
         lambda vr, a: (vr, 0 * vr, vr * np.tan(a) / d)),
        ("tricycle_rear", Tricycle(d, 0.6, 0.1, drive="rear"), (np.linspace(0.5, 3, 6), np.linspace(-1, 1, 6)),
         lambda vr, a: (vr, 0 * vr, vr * np.tan(a) / d)),
        ("ackermann", Ackermann(d, 0.6, 0.1), (np.linspace(0.5, 3, 6), np.linspace(-0.55, 0.5, 6)),
         lambda v, a: (v, 0 * v, v * np.tan(a) / d)),
        ("mecanum", Mecanum(0.05, 0.2, 0.15), tuple(RNG.uniform(-20, 20, (4, 6))),
         lambda fl, fr, rl, rr: (0.05 / 4 * (fl + fr + rl + rr), 0.05 / 4 * (-fl + fr + rl - rr),
                                 0.05 / (4 * 0.35) * (-fl + fr - rl + rr))),
        ("tracked_slip", Tracked(0.1, 0.5, x_v=0.07, y_l=0.4, y_r=-0.3), tuple(RNG.uniform(-20, 20, (2, 6))),
         lambda wl, wr: ((0.1 * wr * 0.4 + 0.1 * wl * 0.3) / 0.7, -0.07 * 0.1 * (wr - wl) / 0.7,
                         0.1 * (wr - wl) / 0.7)),
    ]


@pytest.mark.parametrize("name,model,u,twist", _circle_cases(), ids=[c[0] for c in _circle_cases()])
def test_constant_inputs_drive_the_closed_form_circle(name, model, u, twist):
    """Exact steps stay on the circle of radius |v|/|omega| about the ICR, to 5e-11 after 1e4 steps."""
    vx, vy, w = twist(*u)
    T, n = 0.02, 10_000
    q0 = np.stack([RNG.uniform(-5, 5, 6), RNG.uniform(-5, 5, 6), RNG.uniform(-3, 3, 6)], -1)
    q = q0
    for _ in range(n):
        q = model.step(q, *u, T=T)
    dphi = w * T * n
    np.testing.assert_allclose(q[:, 2], q0[:, 2] + dphi, rtol=1e-12)
    for k in range(6):
        icr = q0[k, :2] + rot(q0[k, 2]) @ [-vy[k] / w[k], vx[k] / w[k]]
        # the point of the circle that belongs to the model's own heading (heading checked above)
        expected = icr + rot(q[k, 2] - q0[k, 2]) @ (q0[k, :2] - icr)
        np.testing.assert_allclose(q[k, :2], expected, rtol=0, atol=5e-11)
        assert abs(np.hypot(*(q[k, :2] - icr)) - np.hypot(vx[k], vy[k]) / abs(w[k])) < 5e-11


@pytest.mark.parametrize("w", [0.0, 1e-12])
def test_straight_lines_to_machine_precision_for_steered_and_holonomic_drives(w):
    phi0, T = 0.3, 5.0
    q0 = np.array([1.0, 2.0, phi0])
    d, v = 0.9, 1.7
    alpha = math.atan(w * d / v)
    cases = [
        (BicycleRear(d).step(q0, v, alpha, T=T), (v, 0.0)),
        (Ackermann(d, 0.5, 0.1).step(q0, v, alpha, T=T), (v, 0.0)),
        (BicycleFront(d).step(q0, v / math.cos(math.asin(w * d / v)) if w else v,
                              math.atan2(w * d, v), T=T), (v, 0.0)),
        (Unicycle().step(q0, v, w, T=T), (v, 0.0)),
        (Mecanum(0.05, 0.2, 0.15).step(q0, *Mecanum(0.05, 0.2, 0.15).inverse(v, -0.6, w), T=T), (v, -0.6)),
    ]
    a = w * T
    # omni: the pseudo-inverse returns the twist only to round-off, so use the twist it gives
    omni = Omni(0.05, 0.2, 0.3, 4)
    om = omni.inverse(v, 0.8, w)
    vx_o, vy_o, w_o = map(float, omni.forward(om))
    assert abs(w_o - w) < 1e-15 and abs(vy_o - 0.8) < 1e-14
    for q, (dx, dy), a in [(q, dd, a) for q, dd in cases] + [(omni.step(q0, om, T=T), (vx_o, vy_o), w_o * T)]:
        # first-order SE(2) exponential; the next term is O(a² |d|) ~ 1e-23
        disp = rot(phi0) @ [dx * T, dy * T] + (a / 2) * rot(phi0 + np.pi / 2) @ [dx * T, dy * T]
        np.testing.assert_allclose(q, [1.0 + disp[0], 2.0 + disp[1], phi0 + a], rtol=0, atol=6e-15)


# --- inverse ∘ forward and forward ∘ inverse ---------------------------------------

def _u(n=200, lo=-5.0, hi=5.0):
    return RNG.uniform(lo, hi, n)


def test_inverse_of_forward_is_identity_for_every_drive():
    d = 0.8
    cases = [
        (DiffDrive(0.05, 0.3), (_u(), _u())),
        (Unicycle(), (_u(), _u())),
        (BicycleFront(d), (_u(), RNG.uniform(-1.5, 1.5, 200))),
        (BicycleRear(d), (_u(), RNG.uniform(-1.39, 1.39, 200))),
        (Tricycle(d, 0.5, 0.1, "front"), (_u(), RNG.uniform(-1.5, 1.5, 200))),
        (Tricycle(d, 0.5, 0.1, "rear"), (_u(), RNG.uniform(-1.39, 1.39, 200))),
        (Ackermann(d, 0.5, 0.1), (_u(), RNG.uniform(-0.59, 0.59, 200))),
        # 4 wheels, 3 DOF: only wheel speeds a rigid body can have round-trip
        (Mecanum(0.05, 0.2, 0.15), Mecanum(0.05, 0.2, 0.15).inverse(_u(), _u(), _u())),
        (Tracked(0.1, 0.5, chi=1.4), (_u(), _u())),
        (TricycleTrailer(d, 1.1, 0.2), (_u(), RNG.uniform(-1.5, 1.5, 200))),
        (Tracked(0.1, 0.5, x_v=-0.1, y_l=0.31, y_r=-0.27), (_u(), _u())),
    ]
    for model, u in cases:
        fwd = model.forward(*u)
        if isinstance(model, Tracked):
            fwd = (fwd[0], fwd[2])                   # inverse takes (v_x, omega)
        back = model.inverse(*fwd)
        for a, b in zip(back, u):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=type(model).__name__)
    omni = Omni(0.04, 0.18, 0.2, n=5)
    twist = RNG.uniform(-2, 2, (3, 200))
    np.testing.assert_allclose(omni.forward(omni.inverse(*twist)), twist, atol=1e-12)


def test_forward_of_inverse_is_identity_where_every_velocity_is_reachable():
    v, w = _u(), _u()
    v[:5] = 0.0                                      # turn in place
    for model in (BicycleFront(0.7), Tricycle(0.7, 0.5, 0.1, "front"), DiffDrive(0.05, 0.3), Unicycle()):
        np.testing.assert_allclose(model.forward(*model.inverse(v, w)), (v, w), rtol=1e-12, atol=1e-12)
    v_s, alpha = BicycleFront(0.7).inverse(0.0, 2.0)
    assert alpha == pytest.approx(np.pi / 2) and v_s == pytest.approx(1.4)   # docs/models.md §6 turn in place
    for tr in (Tracked(0.1, 0.5, chi=1.3, x_v=0.05),):
        vx, vy, om = tr.forward(*tr.inverse(v, w))
        np.testing.assert_allclose((vx, vy, om), (v, -0.05 * w, w), rtol=1e-12, atol=1e-12)


def test_rear_steered_inverse_saturates_curvature_it_cannot_drive():
    for model in (BicycleRear(0.5, alpha_max=1.2), Ackermann(0.5, 0.4, 0.1, alpha_max=0.6)):
        am = model.alpha_max
        v_r, alpha = model.inverse(np.array([0.0, 0.0, 1.0, -1.0, 0.0]), np.array([1.0, -1.0, 100.0, 100.0, 0.0]))
        np.testing.assert_array_equal(alpha, [am, -am, am, -am, 0.0])
        np.testing.assert_array_equal(v_r, [0.0, 0.0, 1.0, -1.0, 0.0])
        # reversing: the same path needs the same steering angle
        assert model.inverse(-1.0, -0.3)[1] == pytest.approx(model.inverse(1.0, 0.3)[1])


def test_rear_driven_bicycle_saturates_at_and_past_the_singular_angle():
    d, am = 0.6, 1.3
    for model in (BicycleRear(d, alpha_max=am), Tricycle(d, 0.5, 0.1, "rear", alpha_max=am)):
        alpha = np.array([np.pi / 2, -np.pi / 2, 2.0, np.pi, -10.0, 1e300])
        v, w = model.forward(2.0, alpha)
        assert np.all(np.isfinite(w))
        np.testing.assert_allclose(w, 2.0 * np.tan(am) / d * np.sign(alpha), rtol=1e-14)
        q = model.step(np.zeros(3), 2.0, np.pi / 2, T=1.0)
        assert np.all(np.isfinite(q)) and q[2] == pytest.approx(2.0 * np.tan(am) / d)
    steer = BicycleSteerRate(d, alpha_max=am, n_sub=8)
    q = steer.step(np.array([0, 0, 0, 1.2]), 1.0, 5.0, T=1.0)
    assert q[3] == am and np.all(np.isfinite(q))


# --- drive-specific hand derivations ------------------------------------------------

def test_mecanum_matches_roller_geometry_and_pseudo_inverse():
    r, l_x, l_y = 0.05, 0.22, 0.17
    m = Mecanum(r, l_x, l_y)
    vx, vy, w = RNG.uniform(-2, 2, (3, 50))
    # wheel centre velocity projected on the roller's free direction (45° X layout)
    pos = {"FL": (l_x, l_y, -1), "FR": (l_x, -l_y, 1), "RL": (-l_x, l_y, 1), "RR": (-l_x, -l_y, -1)}
    wheels = m.inverse(vx, vy, w)
    for (x_i, y_i, s), om in zip(pos.values(), wheels):
        np.testing.assert_allclose(om, ((vx - w * y_i) + s * (vy + w * x_i)) / r, rtol=1e-12)
    J = np.array([[1, -1, -(l_x + l_y)], [1, 1, l_x + l_y], [1, 1, -(l_x + l_y)], [1, -1, l_x + l_y]]) / r
    om = RNG.uniform(-30, 30, (4, 50))           # inconsistent wheel speeds: least squares
    np.testing.assert_allclose(np.stack(m.forward(*om)), np.linalg.pinv(J) @ om, rtol=1e-11, atol=1e-12)


def test_omni_inverse_is_wheel_centre_velocity_and_forward_the_closed_form_least_squares():
    r, R_b, th0, n = 0.04, 0.19, 0.3, 5
    o = Omni(r, R_b, th0, n)
    th = th0 + 2 * np.pi * np.arange(n) / n
    vx, vy, w = RNG.uniform(-2, 2, (3, 30))
    wheels = o.inverse(vx, vy, w)
    for i in range(n):
        cx, cy = R_b * np.cos(th[i]), R_b * np.sin(th[i])
        vel = np.stack([vx - w * cy, vy + w * cx])          # wheel centre velocity
        np.testing.assert_allclose(wheels[:, i] * r, -np.sin(th[i]) * vel[0] + np.cos(th[i]) * vel[1], rtol=1e-12)
    om = RNG.uniform(-30, 30, (30, n))
    # equally spaced wheels: J^T J = diag(n/2, n/2, n R_b²)/r², so the pseudo-inverse is explicit
    expected = (2 * r / n * om @ -np.sin(th), 2 * r / n * om @ np.cos(th), r / (n * R_b) * om.sum(-1))
    np.testing.assert_allclose(o.forward(om), expected, rtol=1e-11, atol=1e-12)
    with pytest.raises(ValueError, match=r"omega must have shape \(\.\.\., 5\)"):
        o.forward(np.zeros(3))


def test_tracked_icr_positions_and_no_slip_limit():
    r, B = 0.12, 0.6
    wl, wr = RNG.uniform(-10, 10, (2, 40))
    np.testing.assert_allclose(Tracked(r, B).forward(wl, wr)[::2], DiffDrive(r, B).forward(wl, wr), rtol=1e-13)
    y_l, y_r, x_v = 0.45, -0.38, 0.08
    t = Tracked(r, B, x_v=x_v, y_l=y_l, y_r=y_r)
    vx, vy, w = t.forward(wl, wr)
    # track ICRs: the body's forward velocity at lateral y_l (y_r) equals the left (right) track speed
    np.testing.assert_allclose(vx - w * y_l, r * wl, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vx - w * y_r, r * wr, rtol=1e-12, atol=1e-12)
    # the vehicle ICR (zero-velocity point) has longitudinal position x_v
    np.testing.assert_allclose(-vy / w, x_v, rtol=1e-12)
    # terrain factor: ICRs pushed out to ±chi B/2, so the same tracks turn slower
    chi = 1.5
    np.testing.assert_allclose(Tracked(r, B, chi=chi).forward(wl, wr)[2], r * (wr - wl) / (chi * B), rtol=1e-13)


def test_tricycle_rear_wheel_speeds_follow_the_icr():
    d, l, r = 1.1, 0.7, 0.15
    for drive in ("front", "rear"):
        tri = Tricycle(d, l, r, drive)
        v_s, alpha = _u(50), RNG.uniform(-1.2, 1.2, 50)
        v, w = tri.forward(v_s, alpha)
        R = v / w
        om_RL, om_RR = tri.rear_wheel_speeds(v, w)
        np.testing.assert_allclose(om_RL, w * (R - l / 2) / r, rtol=1e-11)
        np.testing.assert_allclose(om_RR, w * (R + l / 2) / r, rtol=1e-11)
    np.testing.assert_array_equal(Tricycle(d, l, r).rear_wheel_speeds(1.5, 0.0), (10.0, 10.0))
    ref = BicycleFront(d)
    np.testing.assert_allclose(Tricycle(d, l, r, "front").forward(2.0, 0.4), ref.forward(2.0, 0.4), rtol=1e-15)


def test_pose_rates_follow_the_notes_formulas():
    q = np.stack([_u(100), _u(100), RNG.uniform(-4, 4, 100)], -1)
    phi = q[:, 2]
    d = 0.7
    v_s, alpha = _u(100), RNG.uniform(-1.3, 1.3, 100)
    np.testing.assert_allclose(BicycleFront(d).qdot(q, v_s, alpha),
                               np.stack([v_s * np.cos(alpha) * np.cos(phi), v_s * np.cos(alpha) * np.sin(phi),
                                         v_s * np.sin(alpha) / d], -1), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(BicycleRear(d).qdot(q, v_s, alpha),
                               np.stack([v_s * np.cos(phi), v_s * np.sin(phi), v_s * np.tan(alpha) / d], -1),
                               rtol=1e-12, atol=1e-14)
    vx, vy, w = _u(100), _u(100), _u(100)
    m = Mecanum(0.05, 0.2, 0.15)
    np.testing.assert_allclose(m.qdot(q, *m.inverse(vx, vy, w)),
                               np.stack([vx * np.cos(phi) - vy * np.sin(phi), vx * np.sin(phi) + vy * np.cos(phi), w], -1),
                               rtol=1e-11, atol=1e-12)


# --- trailer ------------------------------------------------------------------------------

def test_trailer_on_a_straight_line_follows_the_tractrix():
    L_t, v = 1.3, 0.9
    tr = TricycleTrailer(d=1.0, L_t=L_t, e=0.0, n_sub=50)
    beta0 = np.array([0.3, -1.0, 2.0])
    q0 = np.stack([np.zeros(3), np.zeros(3), np.full(3, 0.4), 0.4 - beta0], -1)
    t = 3.0
    q = tr.step(q0, v, 0.0, T=t)
    # beta' = -v sin(beta)/L_t  =>  tan(beta/2) = tan(beta0/2) exp(-v t/L_t)
    beta = 2 * np.arctan(np.tan(beta0 / 2) * np.exp(-v * t / L_t))
    np.testing.assert_allclose(tr.beta(q), beta, atol=1e-10)
    np.testing.assert_allclose(q[:, :2], np.stack([v * t * np.cos(0.4) * np.ones(3), v * t * np.sin(0.4) * np.ones(3)], -1),
                               atol=1e-12)


@pytest.mark.parametrize("e", [0.0, 0.35, -0.2])
def test_trailer_settles_at_the_steady_articulation_of_a_circle(e):
    d, L_t, v_s, alpha = 1.2, 1.5, 1.0, 0.4
    tr = TricycleTrailer(d, L_t, e, n_sub=4)
    v, w = v_s * np.cos(alpha), v_s * np.sin(alpha) / d
    # theta_t' = omega  <=>  v sin(beta) - e omega cos(beta) = omega L_t
    rho, delta = np.hypot(v, e * w), np.arctan2(e * w, v)
    beta_ss = delta + np.arcsin(w * L_t / rho)
    q = np.array([0.0, 0.0, 0.0, 0.0])
    for _ in range(600):
        q = tr.step(q, v_s, alpha, T=0.1)
    assert tr.beta(q) == pytest.approx(beta_ss, abs=1e-9)
    # the trailer axle then runs on a circle about the tractor's ICR of radius sqrt(R² + e² - L_t²)
    R = d / np.tan(alpha)
    icr = np.array([q[0] - R * np.sin(q[2]), q[1] + R * np.cos(q[2])])
    assert np.hypot(*(np.array(tr.trailer_axle(q)) - icr)) == pytest.approx(np.sqrt(R**2 + e**2 - L_t**2), abs=1e-8)


def test_trailer_axle_moves_along_the_trailer_heading():
    tr = TricycleTrailer(0.9, 1.1, 0.25)
    q = np.stack([_u(50), _u(50), RNG.uniform(-3, 3, 50), RNG.uniform(-3, 3, 50)], -1)
    v_s, alpha = _u(50), RNG.uniform(-1.5, 1.5, 50)
    qd = tr.qdot(q, v_s, alpha)
    h = 1e-5
    vel = (np.array(tr.trailer_axle(q + h * qd)) - np.array(tr.trailer_axle(q - h * qd))) / (2 * h)
    th = q[:, 3]
    np.testing.assert_allclose(-np.sin(th) * vel[0] + np.cos(th) * vel[1], 0, atol=1e-8)


# --- steering-rate bicycle --------------------------------------------------------------

def _steer_rate_reference(q0, v, gamma, d, T):
    """alpha = alpha0 + gamma t, phi = phi0 - v/(d gamma) ln(cos alpha/cos alpha0) in closed form,
    x, y by 40-point Gauss-Legendre quadrature (exact to ~1e-15 for this smooth integrand)."""
    x0, y0, phi0, a0 = q0
    phi = lambda t: phi0 - v / (d * gamma) * np.log(np.cos(a0 + gamma * t) / np.cos(a0))
    nodes, weights = np.polynomial.legendre.leggauss(40)
    t = T / 2 * (nodes + 1)
    return np.array([x0 + T / 2 * np.sum(weights * v * np.cos(phi(t))),
                     y0 + T / 2 * np.sum(weights * v * np.sin(phi(t))), phi(T), a0 + gamma * T])


def test_steer_rate_rk4_converges_at_fourth_order():
    d, v, gamma, T = 0.5, 2.0, 0.8, 1.5
    q0 = np.array([0.3, -0.2, 0.4, -0.3])
    ref = _steer_rate_reference(q0, v, gamma, d, T)
    errs = [np.max(np.abs(BicycleSteerRate(d, n_sub=n).step(q0, v, gamma, T=T) - ref)) for n in (4, 8, 16, 32)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert errs[-1] > 1e-13                       # still above round-off, so the ratio is meaningful
    assert np.all((ratios > 13) & (ratios < 19)), ratios
    e_euler = [np.max(np.abs(BicycleSteerRate(d, n_sub=n).step(q0, v, gamma, T=T, method="euler") - ref))
               for n in (200, 400)]
    assert 1.8 < e_euler[0] / e_euler[1] < 2.2


def test_steer_rate_with_zero_rate_is_the_rear_bicycle_arc():
    d, alpha = 0.6, 0.5
    q0 = np.array([1.0, 2.0, 0.3, alpha])
    q = BicycleSteerRate(d, n_sub=64).step(q0, 1.5, 0.0, T=2.0)
    np.testing.assert_allclose(q[:3], BicycleRear(d).step(q0[:3], 1.5, alpha, T=2.0), atol=1e-11)
    assert q[3] == alpha


# --- batches of robots with different parameters -------------------------------------

def test_a_batch_of_robots_with_different_parameters_equals_a_loop_over_single_robots():
    n = 1000
    rng = np.random.default_rng(7)
    q3 = np.stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-3, 3, n)], -1)
    q4 = np.concatenate([q3, rng.uniform(-0.5, 0.5, (n, 1))], -1)
    d, l, r = rng.uniform(0.5, 3, n), rng.uniform(0.3, 1.5, n), rng.uniform(0.05, 0.4, n)
    am = rng.uniform(0.3, 1.4, n)
    u1, u2 = rng.uniform(-3, 3, n), rng.uniform(-1.5, 1.5, n)
    wheels = rng.uniform(-20, 20, (4, n))
    cases = [
        (lambda k: Ackermann(d[k], l[k], r[k], am[k]), q3, (u1, u2), {}),
        (lambda k: BicycleRear(d[k], am[k]), q3, (u1, u2), {}),
        (lambda k: BicycleFront(d[k]), q3, (u1, u2), {"method": "rk2"}),
        (lambda k: Mecanum(r[k], d[k] / 4, l[k] / 2), q3, tuple(wheels), {}),
        (lambda k: Tracked(r[k], l[k], chi=1 + am[k], x_v=d[k] / 20), q3, (wheels[0], wheels[1]), {"method": "euler"}),
        (lambda k: BicycleSteerRate(d[k], 1.4), q4, (u1, u2), {}),
        (lambda k: TricycleTrailer(d[k], l[k] + 0.5, r[k]), q4, (u1, u2), {}),
    ]
    for make, q, u, kw in cases:
        batch = make(slice(None)).step(q, *u, T=0.1, **kw)
        assert batch.shape == q.shape
        single = np.stack([make(k).step(q[k], *(a[k] for a in u), T=0.1, **kw) for k in range(n)])
        np.testing.assert_allclose(batch, single, rtol=1e-13, atol=1e-13, err_msg=type(make(0)).__name__)
    om = rng.uniform(-20, 20, (n, 3))
    batch = Omni(r, l, am).step(q3, om, T=0.1)
    single = np.stack([Omni(r[k], l[k], am[k]).step(q3[k], om[k], T=0.1) for k in range(n)])
    np.testing.assert_allclose(batch, single, rtol=1e-13, atol=1e-13)
    speeds = Ackermann(d, l, r, am).wheel_speeds(u1, u2)
    np.testing.assert_allclose(np.stack(speeds, -1)[17], Ackermann(d[17], l[17], r[17], am[17]).wheel_speeds(u1[17], u2[17]),
                               rtol=1e-14)


def test_inputs_broadcast_against_a_batch_of_poses():
    q = np.zeros((4, 5, 3))
    out = BicycleRear(0.7).step(q, np.linspace(0, 1, 5), 0.2, T=0.5)
    assert out.shape == (4, 5, 3)
    np.testing.assert_allclose(out[2, 3], BicycleRear(0.7).step(np.zeros(3), 0.75, 0.2, T=0.5), rtol=1e-15)
    assert BicycleSteerRate(0.7).step(np.zeros(4), np.ones((6, 2)), 0.1, T=0.2).shape == (6, 2, 4)


# --- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("make,name", [
    (lambda: BicycleFront(d=0.0), "d"),
    (lambda: BicycleRear(d=-1.0), "d"),
    (lambda: BicycleRear(d=np.inf), "d"),
    (lambda: BicycleRear(alpha_max=0.0), "alpha_max"),
    (lambda: BicycleRear(alpha_max=np.pi / 2), "alpha_max"),
    (lambda: BicycleRear(alpha_max=2.0), "alpha_max"),
    (lambda: BicycleRear(alpha_max=np.nan), "alpha_max"),
    (lambda: BicycleSteerRate(alpha_max=-0.1), "alpha_max"),
    (lambda: BicycleSteerRate(d=np.nan), "d"),
    (lambda: BicycleSteerRate(n_sub=0), "n_sub"),
    (lambda: BicycleSteerRate(n_sub=2.5), "n_sub"),
    (lambda: Tricycle(l=0.0), "l"),
    (lambda: Tricycle(r=-0.1), "r"),
    (lambda: Tricycle(drive="side"), "drive"),
    (lambda: Tricycle(drive="rear", alpha_max=1.6), "alpha_max"),
    (lambda: TricycleTrailer(L_t=0.0), "L_t"),
    (lambda: TricycleTrailer(e=np.inf), "e"),
    (lambda: TricycleTrailer(d=0.0), "d"),
    (lambda: Ackermann(d=0.0), "d"),
    (lambda: Ackermann(l=-1.0), "l"),
    (lambda: Ackermann(r=0.0), "r"),
    (lambda: Ackermann(alpha_max=1.6), "alpha_max"),
    (lambda: Ackermann(r_f=np.nan), "r_f"),
    (lambda: Mecanum(r=0.0), "r"),
    (lambda: Mecanum(l_x=-0.1), "l_x"),
    (lambda: Mecanum(l_y=np.nan), "l_y"),
    (lambda: Omni(r=0.0), "r"),
    (lambda: Omni(R_b=-1.0), "R_b"),
    (lambda: Omni(theta_0=np.inf), "theta_0"),
    (lambda: Omni(n=2), "n"),
    (lambda: Tracked(r=0.0), "r"),
    (lambda: Tracked(B=-0.5), "B"),
    (lambda: Tracked(chi=0.9), "chi"),
    (lambda: Tracked(x_v=np.nan), "x_v"),
    (lambda: Tracked(y_l=-0.1, y_r=-0.3), "y_l"),
    (lambda: Tracked(y_l=0.3, y_r=0.1), "y_r"),
    (lambda: Tracked(y_l=0.3), "y_l"),
    (lambda: Tracked(chi=1.2, y_l=0.3, y_r=-0.3), "chi"),
    (lambda: BicycleRear(d=np.array([1.0, 0.0])), "d"),
])
def test_bad_parameters_raise_value_error_naming_the_parameter(make, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        make()


def test_bad_parameter_message_gives_the_value():
    with pytest.raises(ValueError, match=r"^alpha_max must be in \(0\.0, 1\.57\d*\), got 1\.6$"):
        Ackermann(alpha_max=1.6)
    with pytest.raises(ValueError, match=r"^d must be > 0, got -2$"):
        BicycleFront(d=-2)


@pytest.mark.parametrize("model,q,u", [
    (BicycleSteerRate(), np.zeros(4), (1.0, 0.1)),
    (TricycleTrailer(), np.zeros(4), (1.0, 0.1)),
    (BicycleRear(), np.zeros(3), (1.0, 0.1)),
])
def test_unknown_integrator_is_refused_by_name(model, q, u):
    with pytest.raises(ValueError, match=r"integrator.*'rk45'"):
        model.step(q, *u, T=0.1, method="rk45")
