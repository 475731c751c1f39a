"""Dynamics (docs/models.md §10): closed forms, the generic reduction against hand derivations,
agreement with the kinematics classes, energy balance, inverse∘forward, bad parameters."""

import math

import numpy as np
import pytest

from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleSteerRate, Tricycle
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.dynamics import (BicycleDynamics, DiffDriveDynamics, MecanumDynamics,
                                     OmniDynamics, TrackedDynamics, UnicycleDynamics,
                                     forward_dynamics, inverse_dynamics, reduce)
from wmr_fmu.models.integrate import rk4
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.models.unicycle import Unicycle

RNG = np.random.default_rng(20261213)
m, J, r, b = 12.0, 0.6, 0.08, 0.42


def gauss_legendre(f, t0, t1, n=60):
    x, w = np.polynomial.legendre.leggauss(n)
    t = 0.5 * (t1 - t0) * x + 0.5 * (t1 + t0)
    return 0.5 * (t1 - t0) * np.sum(w * f(t))


# --- hand derivations of the other drives ---------------------------------------------------

def _newton_euler_body(mass, inertia, nu, Q, M_extra):
    """Body-frame Newton–Euler m(v_x' − w v_y) = Q_x, m(v_y' + w v_x) = Q_y, J w' = Q_z,
    with an extra inertia M_extra (3×3) on nu' from spinning wheels."""
    vx, vy, w = nu
    A = np.diag([mass, mass, inertia]) + M_extra
    return np.linalg.solve(A, Q + mass * np.array([w * vy, -w * vx, 0.0]))


def _mecanum_rows(r_, lx, ly):
    k = lx + ly  # docs/models.md §8 inverse kinematics, wheels FL, FR, RL, RR
    return np.array([[1, -1, -k], [1, 1, k], [1, 1, -k], [1, -1, k]]) / r_


def test_mecanum_matches_newton_euler_with_spinning_wheels():
    r_, lx, ly, I_w, c_w = 0.05, 0.22, 0.17, 2e-3, 0.03
    md = MecanumDynamics(m, J, r_, lx, ly, I_w=I_w, c_w=c_w)
    W = _mecanum_rows(r_, lx, ly)
    for _ in range(5):
        nu, tau = RNG.normal(size=3), RNG.normal(size=4)
        wheel = W @ nu
        # each wheel passes tau − c_w theta' − I_w theta'' to the ground; theta'' = W nu'
        Q = W.T @ (tau - c_w * wheel)
        ref = _newton_euler_body(m, J, nu, Q, I_w * W.T @ W)
        x = np.concatenate([[0.1, 0.2, RNG.normal()], nu, np.zeros(4)])
        np.testing.assert_allclose(md.accel(x, *tau), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(md.accel_generic(x, *tau), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_omni_matches_newton_euler_with_spinning_wheels(n):
    r_, Rb, th0, I_w, c_w = 0.04, 0.2, 0.3, 1e-3, 0.02
    od = OmniDynamics(m, J, r_, Rb, theta_0=th0, n=n, I_w=I_w, c_w=c_w)
    th = th0 + 2 * np.pi * np.arange(n) / n
    W = np.stack([-np.sin(th), np.cos(th), np.full(n, Rb)], 1) / r_
    for _ in range(4):
        nu, tau = RNG.normal(size=3), RNG.normal(size=n)
        Q = W.T @ (tau - c_w * (W @ nu))
        ref = _newton_euler_body(m, J, nu, Q, I_w * W.T @ W)
        x = np.concatenate([[0, 0, RNG.normal()], nu, np.zeros(n)])
        np.testing.assert_allclose(od.accel(x, tau), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(od.accel_generic(x, tau), ref, rtol=1e-12, atol=1e-12)


TRACK = dict(m=150.0, J=12.0, r=0.12, B=0.6, l_t=0.9, mu=0.8, mu_lat=0.5, I_s=0.08, v_eps=0.05, g=9.81)


def _track_forces(nu, p=TRACK):
    vx, vy, w, wL, wR = nu
    N = p["m"] * p["g"] / 2
    sL = p["r"] * wL - (vx - w * p["B"] / 2)
    sR = p["r"] * wR - (vx + w * p["B"] / 2)
    FL, FR = p["mu"] * N * np.tanh(sL / p["v_eps"]), p["mu"] * N * np.tanh(sR / p["v_eps"])
    Fy = p["mu_lat"] * p["m"] * p["g"] * np.tanh(vy / p["v_eps"])
    Mr = p["mu_lat"] * p["m"] * p["g"] * p["l_t"] / 4 * np.tanh(w * p["l_t"] / (4 * p["v_eps"]))
    return FL, FR, Fy, Mr, sL, sR


def test_tracked_matches_newton_euler_with_slip_forces():
    td = TrackedDynamics(**TRACK)
    p = TRACK
    for _ in range(5):
        nu = RNG.normal(size=5) * [1, 0.1, 0.5, 8, 8]
        tL, tR = RNG.normal(size=2) * 50
        FL, FR, Fy, Mr, _, _ = _track_forces(nu)
        body = _newton_euler_body(p["m"], p["J"], nu[:3],
                                  np.array([FL + FR, -Fy, p["B"] / 2 * (FR - FL) - Mr]), 0.0)
        ref = np.concatenate([body, [(tL - p["r"] * FL) / p["I_s"], (tR - p["r"] * FR) / p["I_s"]]])
        x = np.concatenate([[0, 0, RNG.normal()], nu, [0, 0]])
        np.testing.assert_allclose(td.accel(x, tL, tR), ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(td.accel_generic(x, tL, tR), ref, rtol=1e-12, atol=1e-10)


def test_tracked_traction_is_limited_by_mu_n():
    td = TrackedDynamics(**TRACK)
    x = np.zeros(10)
    acc = []
    for _ in range(200):  # a huge torque spins the sprockets up; the body is pulled by at most 2 mu N
        x = td.step(x, 400.0, 400.0, T=0.005)
        acc.append(td.accel(x, 400.0, 400.0)[0])
    acc = np.array(acc)
    mu_g = TRACK["mu"] * TRACK["g"]
    assert np.all(acc <= mu_g * (1 + 1e-12))
    assert acc[-1] == pytest.approx(mu_g, rel=1e-6)
    assert x[6] * TRACK["r"] > 10 * x[3]  # the tracks slip: track speed far above ground speed


def test_tracked_default_substeps_resolve_the_slip_transient():
    td = TrackedDynamics(**TRACK)  # n_sub=None: ceil(T/max_substep()) sub-steps
    fine = TrackedDynamics(**TRACK, n_sub=400)
    x0 = np.array([0, 0, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0, 0])
    assert td.substeps(0.1) == math.ceil(0.1 / td.max_substep())
    x, xf = x0, x0
    for _ in range(4):
        x, xf = td.step(x, 40.0, 20.0, T=0.1), fine.step(xf, 40.0, 20.0, T=0.1)
    np.testing.assert_allclose(x, xf, rtol=1e-4, atol=1e-4)
    # four sub-steps over 0.1 s are far outside RK4's stability region for this slip stiffness
    coarse = TrackedDynamics(**TRACK, n_sub=4).step(x0, 40.0, 20.0, T=0.1)
    assert not np.allclose(coarse, fine.step(x0, 40.0, 20.0, T=0.1), rtol=1e-2, atol=1e-2)


def test_tracked_without_slip_moves_as_the_kinematic_skid_steer():
    td = TrackedDynamics(**TRACK)
    kin = Tracked(r=TRACK["r"], B=TRACK["B"])
    wL, wR, phi = 3.0, 5.0, 0.8
    vx, vy, w = kin.twist(wL, wR)
    x = np.array([0, 0, phi, vx, vy, w, wL, wR, 0, 0])
    out = td.outputs(x)
    assert abs(out["s_L"]) < 1e-15 and abs(out["s_R"]) < 1e-15
    np.testing.assert_allclose(td.rhs(x, 0.0, 0.0)[:3], kin.qdot(x[:3], wL, wR), rtol=1e-14)
    # no slip: no traction, so the sprockets feel no ground reaction
    np.testing.assert_allclose(td.accel(x, 0.0, 0.0)[3:], 0.0, atol=1e-12)


def _bicycle_hand(p, alpha, v, tau, gamma):
    """Power balance with a massless-trail fork: d/dt[½ mu(alpha) v² + ½ J_s (k v + gamma)²]
    = e tau v + tau_s gamma with the fork's own balance tau_s = J_s (omega)' (no trail), so
    (mu + J_s k²) v' = e tau − (½ mu' + J_s k k') gamma v, mu = m + (J + m a²) k²."""
    k, kp = math.tan(alpha) / p["d"], 1 / (p["d"] * math.cos(alpha) ** 2)
    e = 1 / p["r"] if p["drive"] == "rear" else 1 / (p["r"] * math.cos(alpha))
    K = p["J"] + p["m"] * p["a"] ** 2
    mu = p["m"] + K * k * k
    vdot = (e * tau - (K * k * kp + p["J_s"] * k * kp) * gamma * v) / (mu + p["J_s"] * k * k)
    tau_s = p["J_s"] * (k * vdot + kp * gamma * v)
    return vdot, tau_s


@pytest.mark.parametrize("drive", ["rear", "front"])
@pytest.mark.parametrize("J_s", [0.0, 0.3])
def test_bicycle_matches_power_balance_derivation(drive, J_s):
    p = dict(m=40.0, J=3.0, d=1.1, r=0.3, a=0.4, J_s=J_s, drive=drive)
    bd = BicycleDynamics(**p, steering="rate")
    for _ in range(6):
        alpha, v, tau, gamma = RNG.uniform(-1, 1), RNG.normal(), RNG.normal() * 5, RNG.normal()
        x = np.array([0.2, -0.1, RNG.normal(), alpha, v])
        vdot, tau_s = _bicycle_hand(p, alpha, v, tau, gamma)
        assert bd.accel(x, tau, gamma) == pytest.approx(vdot, rel=1e-12, abs=1e-12)
        assert bd.accel_generic(x, tau, gamma) == pytest.approx(vdot, rel=1e-12, abs=1e-12)
        assert bd.steering_torque(x, tau, gamma) == pytest.approx(tau_s, rel=1e-11, abs=1e-12)


def test_bicycle_steering_angle_input_is_imposed_and_saturated():
    bd = BicycleDynamics(40.0, 3.0, 1.1, 0.3, a=0.4, steering="angle", alpha_max=0.5)
    x = bd.step(np.array([0, 0, 0, 0.1, 2.0]), 0.0, 0.9, T=0.1)
    assert x[3] == 0.5
    # tau = 0, alpha held: kinetic energy conserved, so v is constant (mu(alpha) is constant)
    assert x[4] == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(x[:3], BicycleSteerRate(1.1).step(np.array([0, 0, 0, 0.5]), 2.0, 0.0, 0.1)[:3],
                               atol=1e-9)


# --- S(q) nu against the kinematics classes ---------------------------------------------------

def test_S_nu_equals_the_kinematic_qdot_of_each_drive():
    q = np.array([0.4, -1.0, 0.9])
    # differential drive: pose and wheel-angle rates
    dd = DiffDriveDynamics(m, J, r, b)
    v, w = 0.7, -0.3
    wL, wR = DiffDrive(r, b).inverse(v, w)
    rates = dd.rhs(np.concatenate([q, [v, w, 0, 0]]), 0, 0)
    np.testing.assert_allclose(rates[:3], DiffDrive(r, b).qdot(q, wL, wR), rtol=1e-14)
    np.testing.assert_allclose(rates[5:], [wL, wR], rtol=1e-14)
    # synchronous drive
    ud = UnicycleDynamics(m, J)
    np.testing.assert_allclose(ud.rhs(np.concatenate([q, [v, w]]), 0, 0)[:3], Unicycle().qdot(q, v, w))
    # Mecanum and omni: pose rates and wheel-angle rates
    nu = np.array([0.5, -0.2, 0.8])
    md = MecanumDynamics(m, J, 0.05, 0.2, 0.15)
    kin = Mecanum(0.05, 0.2, 0.15)
    wheels = kin.inverse(*nu)
    rates = md.rhs(np.concatenate([q, nu, np.zeros(4)]), 0, 0, 0, 0)
    np.testing.assert_allclose(rates[:3], kin.qdot(q, *wheels), rtol=1e-13)
    np.testing.assert_allclose(rates[6:], wheels, rtol=1e-13)
    out = md.outputs(np.concatenate([q, nu, np.zeros(4)]))
    np.testing.assert_allclose([out[f"omega_{w}"] for w in ("FL", "FR", "RL", "RR")], wheels, rtol=1e-13)
    od = OmniDynamics(m, J, 0.04, 0.2, theta_0=0.1, n=4)
    okin = Omni(0.04, 0.2, theta_0=0.1, n=4)
    wheels = okin.inverse(*nu)
    rates = od.rhs(np.concatenate([q, nu, np.zeros(4)]), np.zeros(4))
    np.testing.assert_allclose(rates[:3], okin.qdot(q, wheels), rtol=1e-13)
    np.testing.assert_allclose(rates[6:], wheels, rtol=1e-13)
    out = od.outputs(np.concatenate([q, nu, np.zeros(4)]))
    np.testing.assert_allclose([out[f"omega_{i}"] for i in range(4)], wheels, rtol=1e-13)
    # steered drives: rear-axle speed v, steering rate gamma
    d, alpha, gamma = 1.3, 0.35, 0.2
    bd = BicycleDynamics(m, J, d, 0.3, steering="rate")
    x = np.concatenate([q, [alpha, v]])
    np.testing.assert_allclose(bd.rhs(x, 0, gamma)[:4], BicycleSteerRate(d).qdot(x[:4], v, gamma), rtol=1e-14)
    v_s = v / math.cos(alpha)
    np.testing.assert_allclose(bd.rhs(x, 0, 0)[:3], BicycleFront(d).qdot(q, v_s, alpha), rtol=1e-14)
    np.testing.assert_allclose(bd.rhs(x, 0, 0)[:3], Tricycle(d, 0.5, 0.1, drive="rear").qdot(q, v, alpha))
    np.testing.assert_allclose(bd.rhs(x, 0, 0)[:3], Ackermann(d, 0.5, 0.3).qdot(q, v, alpha), rtol=1e-14)
    assert bd.outputs(x)["v_s"] == pytest.approx(v_s, rel=1e-15)


# --- energy balance ---------------------------------------------------------------------------

def _energy_residual(model, x0, u, T, steps, ke, power, loss):
    """|KE(end) − KE(0) − (W_in − W_loss)| with W integrated by the same RK4 sub-steps."""
    n_sub = model.substeps(T) if hasattr(model, "substeps") else model.n_sub
    f = lambda X: np.concatenate([model.rhs(X[:-2], *u), [power(X[:-2], *u), loss(X[:-2], *u)]])
    X = np.concatenate([x0, [0.0, 0.0]])
    x = x0
    for _ in range(steps):
        X = rk4(f, X, T, n_sub)
        x = model.step(x, *u, T=T)
    np.testing.assert_allclose(X[:-2], x, rtol=1e-13, atol=1e-13)  # same integrator as step
    W_in, W_loss = X[-2], X[-1]
    return abs(ke(x) - ke(x0) - (W_in - W_loss)), W_in, W_loss


def _dd_energy(I_w, c):
    kin = DiffDrive(r, b)
    wheels = lambda x: kin.inverse(x[3], x[4])
    ke = lambda x: 0.5 * m * x[3] ** 2 + 0.5 * J * x[4] ** 2 + 0.5 * I_w * sum(np.square(wheels(x)))
    power = lambda x, tL, tR: tL * wheels(x)[0] + tR * wheels(x)[1]
    loss = lambda x, tL, tR: c * r**2 * sum(np.square(wheels(x)))
    return DiffDriveDynamics(m, J, r, b, I_w=I_w, c_roll=c), np.array([0, 0, 0.3, 0.5, 0.2, 0, 0]), (0.4, -0.3), ke, power, loss


def _uni_energy():
    cv, cw = 2.0, 0.3
    ke = lambda x: 0.5 * m * x[3] ** 2 + 0.5 * J * x[4] ** 2
    return (UnicycleDynamics(m, J, cv, cw), np.array([0, 0, 0, 0.5, -0.4]), (3.0, 0.5), ke,
            lambda x, F, t: F * x[3] + t * x[4], lambda x, F, t: cv * x[3] ** 2 + cw * x[4] ** 2)


def _wheeled_energy(model, W, u, I_w, c_w):
    ke = lambda x: 0.5 * m * (x[3] ** 2 + x[4] ** 2) + 0.5 * J * x[5] ** 2 + 0.5 * I_w * np.sum((W @ x[3:6]) ** 2)
    power = lambda x, *tau: np.dot(np.ravel(tau), W @ x[3:6])
    loss = lambda x, *tau: c_w * np.sum((W @ x[3:6]) ** 2)
    x0 = np.concatenate([[0, 0, 0.2, 0.3, -0.2, 0.5], np.zeros(W.shape[0])])
    return model, x0, u, ke, power, loss


def _tracked_energy():
    p = TRACK
    ke = lambda x: 0.5 * p["m"] * (x[3] ** 2 + x[4] ** 2) + 0.5 * p["J"] * x[5] ** 2 + 0.5 * p["I_s"] * (x[6] ** 2 + x[7] ** 2)
    power = lambda x, tL, tR: tL * x[6] + tR * x[7]

    def loss(x, tL, tR):
        FL, FR, Fy, Mr, sL, sR = _track_forces(x[3:8])
        return FL * sL + FR * sR + Fy * x[4] + Mr * x[5]
    # explicit n_sub: h = 0.42 ms (below max_substep()), halved with T for the order check
    return TrackedDynamics(**p, n_sub=120), np.array([0, 0, 0, 0.5, 0.05, 0.3, 4.0, 5.0, 0, 0]), (30.0, 60.0), ke, power, loss


def _bicycle_energy(drive, J_s, steering="rate"):
    p = dict(m=40.0, J=3.0, d=1.1, r=0.3, a=0.4, J_s=J_s, drive=drive)
    bd = BicycleDynamics(**p, steering=steering)
    g_held = 0.25 if steering == "rate" else 0.0

    def ke(x, gamma=g_held):
        phi, alpha, v = x[2], x[3], x[4]
        w = v * math.tan(alpha) / p["d"]
        vc = [v * math.cos(phi) - p["a"] * w * math.sin(phi), v * math.sin(phi) + p["a"] * w * math.cos(phi)]
        return 0.5 * p["m"] * (vc[0] ** 2 + vc[1] ** 2) + 0.5 * p["J"] * w * w + 0.5 * J_s * (w + gamma) ** 2

    def power(x, tau, u2):
        e = 1 / p["r"] if drive == "rear" else 1 / (p["r"] * math.cos(x[3]))
        return tau * e * x[4] + _bicycle_hand(p, x[3], x[4], tau, g_held)[1] * g_held

    u = (4.0, 0.25) if steering == "rate" else (4.0, -0.3)  # angle input = the initial alpha
    return bd, np.array([0, 0, 0, -0.3, 1.5]), u, ke, power, lambda x, *u: 0.0


def _energy_cases():
    Wm = _mecanum_rows(0.05, 0.2, 0.15)
    th = 0.2 + 2 * np.pi * np.arange(3) / 3
    Wo = np.stack([-np.sin(th), np.cos(th), np.full(3, 0.2)], 1) / 0.04
    cases = {
        "diffdrive": _dd_energy(0.0, 0.0),
        "diffdrive_inertia_roll": _dd_energy(0.004, 1.5),
        "unicycle": _uni_energy(),
        "mecanum": _wheeled_energy(MecanumDynamics(m, J, 0.05, 0.2, 0.15, I_w=2e-3, c_w=0.02), Wm,
                                   (0.3, -0.1, 0.2, 0.05), 2e-3, 0.02),
        "omni": _wheeled_energy(OmniDynamics(m, J, 0.04, 0.2, theta_0=0.2, I_w=1e-3, c_w=0.01), Wo,
                                (np.array([0.2, -0.1, 0.05]),), 1e-3, 0.01),
        "tracked": _tracked_energy(),
    }
    for drive in ("rear", "front"):
        for J_s in (0.0, 0.3):
            cases[f"bicycle_{drive}_Js{J_s}"] = _bicycle_energy(drive, J_s)
        cases[f"bicycle_{drive}_angle"] = _bicycle_energy(drive, 0.3, steering="angle")
    return cases


@pytest.mark.parametrize("name", list(_energy_cases()))
def test_work_of_inputs_minus_losses_equals_kinetic_energy_change(name):
    model, x0, u, ke, power, loss = _energy_cases()[name]
    T, steps = 0.05, (5 if name == "tracked" else 20)
    res1, W_in, W_loss = _energy_residual(model, x0, u, T, steps, ke, power, loss)
    res2, _, _ = _energy_residual(model, x0, u, T / 2, 2 * steps, ke, power, loss)
    scale = abs(W_in) + abs(W_loss) + ke(x0)
    assert abs(W_in) > 1e-3 * scale  # the inputs did work
    if isinstance(model, BicycleDynamics):
        gamma = u[1] if model.steering == "rate" else 0.0
        assert model.kinetic_energy(x0, gamma) == pytest.approx(ke(x0), rel=1e-13)
    else:  # the model's own bookkeeping agrees with the hand-written one
        assert model.kinetic_energy(x0) == pytest.approx(ke(x0), rel=1e-13)
        assert model.input_power(x0, *u) == pytest.approx(power(x0, *u), rel=1e-13)
        assert model.dissipation(x0) == pytest.approx(loss(x0, *u), rel=1e-13, abs=1e-15)
    assert res1 < 1e-6 * scale
    assert res2 < res1 / 10 or res2 < 1e-12 * scale  # the residual shrinks at 4th order


def test_energy_check_detects_a_wrong_model():
    """The same bookkeeping flags a drive whose effective mass misses the wheel inertia."""
    class Wrong(DiffDriveDynamics):
        @property
        def mass_eff(self):
            return self.m
    model, x0, u, ke, power, loss = _dd_energy(0.004, 0.0)
    wrong = Wrong(m, J, r, b, I_w=0.004)
    res, W_in, _ = _energy_residual(wrong, x0, u, 0.05, 20, ke, power, loss)
    assert res > 1e-3 * abs(W_in)


# --- inverse dynamics -------------------------------------------------------------------------

@pytest.mark.parametrize("model,n_x,n_u", [
    (DiffDriveDynamics(m, J, r, b, I_w=0.003, c_roll=0.7), 7, 2),
    (UnicycleDynamics(m, J, 0.5, 0.1), 5, 2),
    (TrackedDynamics(**TRACK), 10, 2),
    (OmniDynamics(m, J, 0.04, 0.2, I_w=1e-3, c_w=0.01), 9, 3),
])
def test_inverse_of_forward_returns_the_inputs(model, n_x, n_u):
    X = RNG.normal(size=(6, n_x))
    U = RNG.normal(size=(6, n_u))
    u_args = (U,) if isinstance(model, OmniDynamics) else tuple(U.T)
    nu_dot = model.accel(X, *u_args)
    np.testing.assert_allclose(model.inverse(X, nu_dot), U, rtol=1e-10, atol=1e-10)


def test_mecanum_inverse_returns_the_minimum_norm_torques():
    md = MecanumDynamics(m, J, 0.05, 0.2, 0.15, I_w=2e-3, c_w=0.01)
    W = _mecanum_rows(0.05, 0.2, 0.15)
    x = np.concatenate([[0, 0, 0.3], RNG.normal(size=3), np.zeros(4)])
    tau_rowspace = W @ RNG.normal(size=3)  # in the range of Ẽᵀ = W: recovered exactly
    np.testing.assert_allclose(md.inverse(x, md.accel(x, *tau_rowspace)), tau_rowspace, rtol=1e-10, atol=1e-12)
    tau = RNG.normal(size=4)  # any torques: same acceleration, smaller norm, differs by the null space
    tau_min = md.inverse(x, md.accel(x, *tau))
    np.testing.assert_allclose(md.accel(x, *tau_min), md.accel(x, *tau), rtol=1e-10, atol=1e-12)
    null = np.array([1, 1, -1, -1])  # W.T @ null = 0: front against rear, nothing moves
    np.testing.assert_allclose(W.T @ null, 0, atol=1e-12)
    np.testing.assert_allclose(tau - tau_min, null * np.dot(tau, null) / 4, atol=1e-12)


@pytest.mark.parametrize("drive", ["rear", "front"])
def test_bicycle_inverse_returns_drive_and_steering_torque(drive):
    bd = BicycleDynamics(40.0, 3.0, 1.1, 0.3, a=0.4, J_s=0.3, drive=drive, steering="rate")
    for _ in range(4):
        x = np.array([0, 0, RNG.normal(), RNG.uniform(-1, 1), RNG.normal()])
        tau, gamma = RNG.normal() * 5, RNG.normal()
        tau_back, tau_s = bd.inverse(x, bd.accel(x, tau, gamma), gamma)
        assert tau_back == pytest.approx(tau, rel=1e-10, abs=1e-12)
        assert tau_s == pytest.approx(bd.steering_torque(x, tau, gamma), rel=1e-10, abs=1e-12)


def test_generic_functions_on_a_batch_with_a_non_square_E():
    M = np.broadcast_to(np.diag([2.0, 3.0, 4.0]), (5, 3, 3))
    S = np.broadcast_to(np.array([[1.0, 0], [0, 1], [1, 1]]), (5, 3, 2))
    E = np.broadcast_to(np.array([[1.0], [0], [2]]), (5, 3, 1))
    M_t, V_t, E_t = reduce(M, S, E)
    np.testing.assert_allclose(M_t[0], [[6, 4], [4, 7]])
    np.testing.assert_allclose(E_t[0], [[3], [2]])
    np.testing.assert_allclose(V_t, 0)
    u = RNG.normal(size=(5, 1))
    nu_dot = forward_dynamics(M_t, V_t, E_t, u)
    np.testing.assert_allclose(inverse_dynamics(M_t, V_t, E_t, nu_dot), u, rtol=1e-12)


# --- batches, bad parameters ------------------------------------------------------------------

def test_batch_step_equals_one_by_one():
    dd = DiffDriveDynamics(m, J, r, b, I_w=0.003, c_roll=0.5)
    X = RNG.normal(size=(4, 7))
    tL, tR = RNG.normal(size=(2, 4))
    batch = dd.step(X, tL, tR, T=0.1)
    for i in range(4):
        np.testing.assert_allclose(batch[i], dd.step(X[i], tL[i], tR[i], T=0.1), rtol=1e-15, atol=1e-15)
    fleet = DiffDriveDynamics(np.array([8.0, 12.0, 20.0, 30.0]), J, r, np.array([0.3, 0.4, 0.5, 0.6]), I_w=0.003)
    batch = fleet.step(X, tL, tR, T=0.1)
    for i, (mi, bi) in enumerate([(8.0, 0.3), (12.0, 0.4), (20.0, 0.5), (30.0, 0.6)]):
        one = DiffDriveDynamics(mi, J, r, bi, I_w=0.003).step(X[i], tL[i], tR[i], T=0.1)
        np.testing.assert_allclose(batch[i], one, rtol=1e-15, atol=1e-15)
    bd = BicycleDynamics(40.0, 3.0, 1.1, 0.3, steering="angle")
    Xb = np.zeros((3, 5))
    Xb[:, 4] = 1.0
    out = bd.step(Xb, np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, -0.3]), T=0.1)
    assert out.shape == (3, 5)
    np.testing.assert_allclose(out[:, 3], [0.1, 0.2, -0.3])


@pytest.mark.parametrize("make,name", [
    (lambda: DiffDriveDynamics(0.0, J, r, b), "m"),
    (lambda: DiffDriveDynamics(m, -1.0, r, b), "J"),
    (lambda: DiffDriveDynamics(m, J, r, b, I_w=-1e-3), "I_w"),
    (lambda: DiffDriveDynamics(m, J, r, b, n_sub=0), "n_sub"),
    (lambda: UnicycleDynamics(-2.0, J), "m"),
    (lambda: UnicycleDynamics(m, 0.0), "J"),
    (lambda: MecanumDynamics(m, J, 0.05, 0.2, 0.15, n_sub=-1), "n_sub"),
    (lambda: OmniDynamics(m, 0.0, 0.04, 0.2), "J"),
    (lambda: OmniDynamics(m, J, 0.04, 0.2, n=2), "n"),
    (lambda: MecanumDynamics(m, J, np.array([0.05, 0.06]), 0.2, 0.15), "r"),
    (lambda: TrackedDynamics(m, J, 0.1, 0.5, 0.8, I_s=0.0), "I_s"),
    (lambda: TrackedDynamics(m, J, 0.1, 0.5, 0.8, mu=-0.1), "mu"),
    (lambda: BicycleDynamics(0.0, J, 1.0, 0.3), "m"),
    (lambda: BicycleDynamics(m, J, 1.0, 0.3, alpha_max=1.6), "alpha_max"),
    (lambda: BicycleDynamics(m, J, 1.0, 0.3, steering="torque"), "steering"),
])
def test_bad_parameters_name_the_parameter(make, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        make()


def test_bad_state_and_step_are_refused():
    dd = DiffDriveDynamics(m, J, r, b)
    with pytest.raises(ValueError, match=r"state must have shape \(\.\.\., 7\)"):
        dd.step(np.zeros(5), 0, 0, T=0.1)
    with pytest.raises(ValueError, match="^T must be > 0"):
        dd.step(np.zeros(7), 0, 0, T=0.0)
    with pytest.raises(ValueError, match="tau_L, tau_R"):
        dd.rhs(np.zeros(7), 0.0)
