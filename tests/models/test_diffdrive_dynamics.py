"""Differential-drive dynamics (docs/models.md §10): the Lagrange reduction against the closed
form, constant torques against the closed-form speeds and pose, wheel inertia and rolling
resistance against Newton-Euler by hand."""

import numpy as np
import pytest

from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.dynamics import DiffDriveDynamics

RNG = np.random.default_rng(20261213)
m, J, r, b = 12.0, 0.6, 0.08, 0.42


def gauss_legendre(f, t0, t1, n=60):
    x, w = np.polynomial.legendre.leggauss(n)
    t = 0.5 * (t1 - t0) * x + 0.5 * (t1 + t0)
    return 0.5 * (t1 - t0) * np.sum(w * f(t))


def test_diffdrive_reduction_is_the_models_md_closed_form():
    dd = DiffDriveDynamics(m, J, r, b)
    q = np.array([0.3, -0.2, 0.7, 1.0, 2.0])
    nu = np.array([0.9, -0.4])
    M_t, V_t, E_t = dd.reduced(q, nu)
    np.testing.assert_allclose(M_t, np.diag([m, J]), rtol=0, atol=1e-14)
    np.testing.assert_allclose(V_t, 0.0, atol=1e-14)
    # docs/models.md §10 on [tau_R, tau_L]: (1/r)[[1, 1], [b/2, -b/2]]; ours is on [tau_L, tau_R]
    np.testing.assert_allclose(E_t[:, ::-1], np.array([[1, 1], [b / 2, -b / 2]]) / r, rtol=1e-15)
    tau_L, tau_R = 0.7, 1.9
    x = dd.join(q, nu)
    expected = [(tau_R + tau_L) / (m * r), b * (tau_R - tau_L) / (2 * J * r)]
    np.testing.assert_allclose(dd.accel_generic(x, tau_L, tau_R), expected, rtol=1e-14)
    np.testing.assert_allclose(dd.accel(x, tau_L, tau_R), expected, rtol=1e-15)


def test_diffdrive_constant_torques_give_linear_speeds_and_the_matching_pose():
    dd = DiffDriveDynamics(m, J, r, b, n_sub=4)
    tau_L, tau_R = 0.35, 0.6
    a = (tau_R + tau_L) / (m * r)
    beta = b * (tau_R - tau_L) / (2 * J * r)
    x0, y0, phi0, v0, w0 = 1.0, -0.5, 0.4, 0.2, -0.3
    state = np.array([x0, y0, phi0, v0, w0, 0.1, -0.2])
    T, n = 0.02, 100
    for _ in range(n):
        state = dd.step(state, tau_L, tau_R, T=T)
    t = T * n
    phi = lambda s: phi0 + w0 * s + 0.5 * beta * s * s
    v = lambda s: v0 + a * s
    x_ref = x0 + gauss_legendre(lambda s: v(s) * np.cos(phi(s)), 0, t)
    y_ref = y0 + gauss_legendre(lambda s: v(s) * np.sin(phi(s)), 0, t)
    dist = v0 * t + 0.5 * a * t * t
    turn = w0 * t + 0.5 * beta * t * t
    expected = [x_ref, y_ref, phi(t), v(t), w0 + beta * t,
                0.1 + (dist - b / 2 * turn) / r, -0.2 + (dist + b / 2 * turn) / r]
    np.testing.assert_allclose(state, expected, rtol=0, atol=1e-10)
    out = dd.outputs(state)
    np.testing.assert_allclose([out["omega_L"], out["omega_R"]],
                               DiffDrive(r, b).inverse(v(t), w0 + beta * t), rtol=1e-13)


def test_wheel_inertia_and_rolling_resistance_match_newton_euler_by_hand():
    I_w, c = 0.004, 1.5
    dd = DiffDriveDynamics(m, J, r, b, I_w=I_w, c_roll=c)
    assert dd.mass_eff == pytest.approx(m + 2 * I_w / r**2, rel=1e-15)
    assert dd.inertia_eff == pytest.approx(J + I_w * b**2 / (2 * r**2), rel=1e-15)
    for _ in range(5):
        v, w, tL, tR, phi = RNG.normal(size=5)
        # unknowns [v', w', F_L, F_R] (ground traction on each wheel, forward):
        #   m v' = F_L + F_R - c (v_L + v_R),  J w' = b/2 (F_R - F_L) - b/2 c (v_R - v_L)
        #   I_w thL'' = tL - r F_L,  thL'' = (v' - b w'/2)/r   (and R with +)
        vL, vR = v - b * w / 2, v + b * w / 2
        A = np.array([[m, 0, -1, -1],
                      [0, J, b / 2, -b / 2],
                      [I_w / r, -I_w * b / (2 * r), r, 0],
                      [I_w / r, I_w * b / (2 * r), 0, r]])
        rhs = np.array([-c * (vL + vR), -b / 2 * c * (vR - vL), tL, tR])
        ref = np.linalg.solve(A, rhs)[:2]
        x = np.array([0, 0, phi, v, w, 0, 0])
        np.testing.assert_allclose(dd.accel(x, tL, tR), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dd.accel_generic(x, tL, tR), ref, rtol=1e-12, atol=1e-12)


