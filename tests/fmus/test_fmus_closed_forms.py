"""FMUs against hand derivations (not the adapter): the numbers below are worked out here
from docs/models.md, so a wrong parameter mapping or port in a definition shows up."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_fmu.fmi.host import Instance


def run(path, params, inputs, steps):
    i = Instance(path)
    try:
        i.initialize(params, inputs)
        t = 0.0
        for h in steps:
            i.step(t, h)
            t += h
        return i
    except BaseException:
        i.close(terminate=False)
        raise


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("theta", [0.0, 1.0, 421.7, -7.5, 2 * math.pi * 40000 / 1024])
def test_wheel_encoder_count_is_floor_wrapped(built_fmus, fmi, theta):
    cpr, bits = 1024, 16
    n = math.floor(cpr * theta / (2 * math.pi))
    expected = ((n + 2 ** (bits - 1)) % 2 ** bits) - 2 ** (bits - 1)
    if fmi == 3:  # the UInt64 register (docs/fmus_counters.md)
        expected = n % 2 ** bits
    i = run(built_fmus["WheelEncoder", fmi], {"cpr": cpr, "bits": bits}, {"theta": theta}, [0.1])
    assert i.get("count") == [expected]
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_dc_motor_current_settles_at_the_steady_state(built_fmus, fmi):
    R_a, L_a, k_t, k_e, N, eta, u, w = 2.0, 1e-3, 0.04, 0.05, 10.0, 0.8, 9.0, 3.0
    i_ss = (u - k_e * N * w) / R_a
    tau_e = L_a / R_a
    i = run(built_fmus["DCMotor", fmi], dict(R_a=R_a, L_a=L_a, k_t=k_t, k_e=k_e, N=N, eta=eta),
            {"u": u, "omega_w": w}, [tau_e, 0.5])
    cur, tau, wm = i.get("i", "tau", "omega_m")
    np.testing.assert_allclose(cur, i_ss, rtol=1e-12)
    np.testing.assert_allclose(tau, eta * N * k_t * i_ss, rtol=1e-12)
    assert wm == N * w
    i.close()
    # one time constant from i = 0: the exact exponential, 1 - 1/e of the way
    i = run(built_fmus["DCMotor", fmi], dict(R_a=R_a, L_a=L_a, k_t=k_t, k_e=k_e, N=N, eta=eta),
            {"u": u, "omega_w": w}, [tau_e])
    np.testing.assert_allclose(i.get("i"), [i_ss * (1 - math.exp(-1))], rtol=1e-12)
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_diff_drive_dynamics_equal_torques_accelerate_straight(built_fmus, fmi):
    """docs/models.md §10 with wheel inertia: v' = (tau_L + tau_R)/(r (m + 2 I_w/r^2)), omega' = 0."""
    m, J, r, b, I_w, tau, T = 12.0, 0.6, 0.08, 0.4, 0.02, 0.3, 2.0
    i = run(built_fmus["DiffDriveDynamics", fmi], dict(m=m, J=J, r=r, b=b, I_w=I_w),
            {"tau_L": tau, "tau_R": tau}, [0.5, 0.25, 1.25])
    a = 2 * tau / (r * (m + 2 * I_w / r ** 2))
    x, y, phi, v, w, wl, wr = i.get("x", "y", "phi", "v", "omega", "omega_L", "omega_R")
    np.testing.assert_allclose([x, v, wl, wr], [a * T ** 2 / 2, a * T, a * T / r, a * T / r], rtol=1e-10)
    assert abs(y) < 1e-15 and abs(phi) < 1e-15 and abs(w) < 1e-15
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_diff_drive_dynamics_opposite_torques_spin_in_place(built_fmus, fmi):
    """omega' = b (tau_R - tau_L)/(2 r J_eff), J_eff = J + I_w b^2/(2 r^2) (docs/models.md §10)."""
    m, J, r, b, I_w, tau, T = 12.0, 0.6, 0.08, 0.4, 0.02, 0.2, 1.5
    i = run(built_fmus["DiffDriveDynamics", fmi], dict(m=m, J=J, r=r, b=b, I_w=I_w),
            {"tau_L": -tau, "tau_R": tau}, [0.7, 0.8])
    alpha = b * 2 * tau / (2 * r * (J + I_w * b ** 2 / (2 * r ** 2)))
    x, y, phi, v, w = i.get("x", "y", "phi", "v", "omega")
    np.testing.assert_allclose([phi, w], [alpha * T ** 2 / 2, alpha * T], rtol=1e-10)
    assert max(abs(x), abs(y), abs(v)) < 1e-14
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_trajectory_circle_and_its_wheel_references(built_fmus, fmi):
    R, v, r, L, t = 2.0, 0.8, 0.05, 0.3, 3.7
    i = run(built_fmus["Trajectory", fmi], dict(shape="circle", size=R, speed=v, r=r, L=L), {}, [1.2, 2.5])
    w = v / R
    got = i.get("x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "kappa_ref", "omega_L_ref", "omega_R_ref")
    np.testing.assert_allclose(got, [R * math.sin(w * t), R * (1 - math.cos(w * t)), w * t, v, w, 1 / R,
                                     (v - w * L / 2) / r, (v + w * L / 2) / r], rtol=0, atol=1e-12)
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_mecanum_pure_sideways_motion(built_fmus, fmi):
    """docs/models.md §8: omega = (-w, w, w, -w) gives v_y = r w and nothing else."""
    r, w, T = 0.05, 8.0, 1.3
    i = run(built_fmus["Mecanum", fmi], dict(r=r, l_x=0.2, l_y=0.15, phi0=0.4),
            dict(omega_FL=-w, omega_FR=w, omega_RL=w, omega_RR=-w), [0.3, 1.0])
    x, y, phi, vx, vy, om = i.get("x", "y", "phi", "v_x", "v_y", "omega")
    np.testing.assert_allclose([x, y, phi, vx, vy, om],
                               [-r * w * T * math.sin(0.4), r * w * T * math.cos(0.4), 0.4, 0, r * w, 0],
                               atol=1e-14)
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_ackermann_models_md_check_angles(built_fmus, fmi):
    """docs/models.md §7: alpha = 0.3, d = 2, l = 1 -> outer 0.279609, inner 0.323487 (left turn)."""
    i = run(built_fmus["Ackermann", fmi], dict(d=2.0, l=1.0), dict(v=1.0, alpha=0.3), [0.1])
    a_l, a_r = i.get("alpha_L", "alpha_R")
    np.testing.assert_allclose([a_l, a_r], [0.323487, 0.279609], atol=5e-7)
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_front_bicycle_turns_in_place_at_right_angle(built_fmus, fmi):
    """docs/models.md §6: alpha = pi/2 gives phi' = v_s/d and no translation."""
    d, vs, T = 1.5, 0.9, 2.0
    i = run(built_fmus["BicycleFront", fmi], dict(d=d), dict(v_s=vs, alpha=math.pi / 2), [1.0, 1.0])
    x, y, phi = i.get("x", "y", "phi")
    np.testing.assert_allclose([x, y, phi], [0, 0, vs / d * T], atol=1e-15)
    i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_diff_drive_odometry_straight_line_across_a_counter_wrap(built_fmus, fmi):
    """docs/models.md §4: equal increments n give x = r 2 pi n / cpr; a 16-bit wrap is not motion."""
    r, L, cpr = 0.05, 0.3, 1024
    wrap = lambda n: ((n + 2 ** 15) % 2 ** 16) - 2 ** 15
    start = 32000
    i = Instance(built_fmus["DiffDriveOdometry", fmi])
    try:
        i.initialize(dict(r=r, L=L, cpr=cpr, bits=16, k=0.0), dict(count_L=wrap(start), count_R=wrap(start)))
        t = 0.0
        for k in range(1, 5):
            n = start + 700 * (k - 1)
            i.set(count_L=wrap(n), count_R=wrap(n))
            i.step(t, 0.25)
            t += 0.25
        x, y, phi, v = i.get("x", "y", "phi", "v")
        n_total = 700 * 3
        np.testing.assert_allclose([x, y, phi, v], [r * 2 * math.pi * n_total / cpr, 0, 0,
                                                    r * 2 * math.pi * 700 / cpr / 0.25], atol=1e-12)
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_gyro_noise_is_the_seeded_numpy_sequence(built_fmus, fmi):
    """omega_meas = omega + bias + sqrt(psd/h) N(0, 1) with numpy's default_rng(seed), per step."""
    bias, psd, seed, omega = 0.02, 4e-4, 7, 0.3
    steps = [0.1, 0.05, 0.2, 0.1]
    rng = np.random.default_rng(seed)
    expected = [omega + bias + math.sqrt(psd / h) * rng.standard_normal() for h in steps]
    i = Instance(built_fmus["Gyro", fmi])
    try:
        i.initialize(dict(bias=bias, noise_psd=psd, seed=seed), dict(omega=omega))
        assert i.get("omega_meas") == [omega + bias]
        got, t = [], 0.0
        for h in steps:
            i.step(t, h)
            t += h
            got += i.get("omega_meas")
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    finally:
        i.close()
