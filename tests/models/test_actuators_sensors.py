"""DC motor, wheel-speed PI, wheel encoder and gyro (docs/models.md §11, §4) against closed forms,
hand-computed values, independent integrations and odometry.wrap_delta."""

import math

import numpy as np
import pytest

from wmr_fmu.models.control import WheelSpeedPI
from wmr_fmu.models.integrate import rk4
from wmr_fmu.models.motor import DCMotor
from wmr_fmu.models.odometry import wrap_delta
from wmr_fmu.models.sensors import Gyro, WheelEncoder

P = dict(R_a=2.0, L_a=0.004, k_t=0.03, k_e=0.03, N=15.0, eta=0.85, u_max=12.0)


# --- DC motor ---------------------------------------------------------------------------------

def test_steady_current_and_stall_torque():
    mot = DCMotor(**P)
    u, w = 9.0, 4.0
    i = mot.step(np.zeros(1), u, w, T=100.0)  # 25000 electrical time constants in one step
    i_ss = (u - P["k_e"] * P["N"] * w) / P["R_a"]  # (9 − 0.45·4)/2 = 3.6 A
    assert i_ss == pytest.approx(3.6)
    assert i[0] == pytest.approx(i_ss, rel=1e-15)
    stall = mot.outputs(mot.step(np.zeros(1), u, 0.0, T=100.0), 0.0)["tau"]
    assert stall == pytest.approx(P["eta"] * P["N"] * P["k_t"] * u / P["R_a"], rel=1e-15)  # 1.72125 N m
    assert mot.stall_torque(u) == pytest.approx(1.72125, rel=1e-14)
    assert mot.no_load_speed(u) == pytest.approx(u / (P["k_e"] * P["N"]), rel=1e-15)
    out = mot.outputs(i, w)
    assert out["omega_m"] == pytest.approx(P["N"] * w)
    assert out["tau"] == pytest.approx(P["eta"] * P["N"] * P["k_t"] * i_ss)


@pytest.mark.parametrize("T", [1e-5, 1e-3, 0.05, 0.5])
def test_current_step_is_exact_for_any_step_size(T):
    mot = DCMotor(**P)
    i0, u, w = np.array([-1.5]), 7.0, 20.0
    ref = rk4(lambda i: (u - P["R_a"] * i - P["k_e"] * P["N"] * w) / P["L_a"], i0, T,
              max(64, int(T / 4e-5)))  # independent fine RK4 of L_a i' = u − R_a i − k_e N w
    np.testing.assert_allclose(mot.step(i0, u, w, T), ref, rtol=1e-10, atol=1e-12)
    half = mot.step(mot.step(i0, u, w, T / 2), u, w, T / 2)
    np.testing.assert_allclose(half, mot.step(i0, u, w, T), rtol=1e-13, atol=1e-14)


def test_mean_torque_is_the_step_average_of_the_torque():
    mot = DCMotor(**P)
    i0, u, w, T = np.array([0.5]), 10.0, 5.0, 0.01
    x, wq = np.polynomial.legendre.leggauss(40)
    t = 0.5 * T * (x + 1)
    tau_t = [mot.outputs(mot.step(i0, u, w, tk), w)["tau"] for tk in t]
    assert mot.mean_torque(i0, u, w, T) == pytest.approx(0.5 * np.dot(wq, tau_t), rel=1e-12)


def test_supply_limit_and_zero_inductance():
    mot = DCMotor(**P)
    np.testing.assert_array_equal(mot.step(np.zeros(1), 40.0, 1.0, 0.01), mot.step(np.zeros(1), 12.0, 1.0, 0.01))
    np.testing.assert_array_equal(mot.step(np.zeros(1), -40.0, 1.0, 0.01), mot.step(np.zeros(1), -12.0, 1.0, 0.01))
    ideal = DCMotor(**{**P, "L_a": 0.0})
    assert ideal.step(np.array([3.0]), 6.0, 2.0, 1e-4)[0] == pytest.approx((6.0 - 0.45 * 2.0) / 2.0)
    assert ideal.mean_torque(np.array([3.0]), 6.0, 2.0, 1e-4) == pytest.approx(0.85 * 15 * 0.03 * 2.55)


def test_speed_model_is_the_first_order_wheel_equation():
    mot = DCMotor(**{**P, "L_a": 0.0})
    J_w, c_w = 0.01, 0.002
    K_dc, tau_p = mot.speed_model(J_w, c_w)
    g = 0.85 * 15 * 0.03 / 2.0  # eta N k_t / R_a
    assert K_dc == pytest.approx(g / (g * 0.45 + c_w))
    assert tau_p == pytest.approx(J_w / (g * 0.45 + c_w))


def test_motor_batch_broadcasts():
    mot = DCMotor(**P)
    i = mot.step(np.zeros((3, 1)), np.array([1.0, 5.0, 30.0]), np.array([0.0, 1.0, 2.0]), 0.002)
    for k, (u, w) in enumerate([(1.0, 0.0), (5.0, 1.0), (30.0, 2.0)]):
        assert i[k, 0] == mot.step(np.zeros(1), u, w, 0.002)[0]


@pytest.mark.parametrize("kw,name", [
    (dict(R_a=0.0), "R_a"), (dict(R_a=-1.0), "R_a"), (dict(N=0.0), "N"), (dict(eta=0.0), "eta"),
    (dict(eta=1.2), "eta"), (dict(L_a=-1e-3), "L_a"), (dict(k_t=0.0), "k_t"), (dict(u_max=0.0), "u_max"),
])
def test_motor_bad_parameters_name_the_parameter(kw, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        DCMotor(**{**P, **kw})


# --- PI controller ----------------------------------------------------------------------------

MOT0 = DCMotor(**{**P, "L_a": 0.0})
J_W, T_S = 0.004, 0.002


def _run_first_order(pi, ref, n, K_dc, tau_p, naive=False):
    """The sampled plant w⁺ = a w + (1 − a) K_dc u, written here, under PI control."""
    a = math.exp(-T_S / tau_p)
    w, z, out = 0.0, np.zeros(1), []
    for _ in range(n):
        if naive:  # clipped output, integrator never frozen: the windup reference
            e = ref - w
            u = min(max(pi.K_p * e + z[0], pi.u_min), pi.u_max)
            z = z + pi.K_i * T_S * e
        else:
            u = float(pi.outputs(z, ref, w))
            z = pi.step(z, ref, w, T_S)
        w = a * w + (1 - a) * K_dc * u
        out.append(w)
    return np.array(out)


def test_pi_linear_response_is_the_first_order_closed_form():
    K_dc, tau_p = MOT0.speed_model(J_W)
    p = 0.9
    pi = WheelSpeedPI.pole_zero(K_dc, tau_p, T_S, p, -12.0, 12.0)
    ref = 2.0
    assert pi.K_p * ref < 12.0  # stays linear
    w = _run_first_order(pi, ref, 200, K_dc, tau_p)
    k = np.arange(1, 201)
    np.testing.assert_allclose(w, ref * (1 - p ** k), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [0.0, 0.6, 0.9])
def test_pi_saturated_step_reaches_the_set_point_without_overshoot(p):
    K_dc, tau_p = MOT0.speed_model(J_W)
    pi = WheelSpeedPI.pole_zero(K_dc, tau_p, T_S, p, -12.0, 12.0)
    ref = 0.85 * K_dc * 12.0  # 85 % of the top speed: saturates for a while, then linear
    n = int(20 * tau_p / T_S) + 200
    w = _run_first_order(pi, ref, n, K_dc, tau_p)
    assert w.max() <= ref * (1 + 1e-12)  # documented bound: no overshoot
    assert abs(w[-1] - ref) < 1e-9 * ref
    windup = _run_first_order(pi, ref, n, K_dc, tau_p, naive=True)
    if p < 0.9:
        assert windup.max() > 1.05 * ref  # without anti-windup the same loop overshoots


def _motor_wheel_exact(mot, J_w):
    """ZOH-exact discretisation of [i, w]' = A [i, w] + B u (L_a > 0) by eigendecomposition."""
    A = np.array([[-mot.R_a / mot.L_a, -mot.k_e * mot.N / mot.L_a],
                  [mot.eta * mot.N * mot.k_t / J_w, 0.0]])
    B = np.array([1.0 / mot.L_a, 0.0])
    lam, V = np.linalg.eig(A)
    Ad = (V @ np.diag(np.exp(lam * T_S)) @ np.linalg.inv(V)).real
    Bd = np.linalg.solve(A, (Ad - np.eye(2)) @ B)
    return Ad, Bd


def test_pi_with_motor_inductance_stays_within_the_documented_overshoot():
    p = 0.8
    tau_cl = -T_S / math.log(p)
    mot = DCMotor(**{**P, "L_a": P["R_a"] * tau_cl / 5})  # tau_e = tau_cl/5
    K_dc, tau_p = mot.speed_model(J_W)  # gains from the L_a → 0 model
    pi = WheelSpeedPI.pole_zero(K_dc, tau_p, T_S, p, -12.0, 12.0)
    Ad, Bd = _motor_wheel_exact(mot, J_W)
    for ref in (0.3 * K_dc * 12, 0.9 * K_dc * 12):
        x, z, ws = np.zeros(2), np.zeros(1), []
        for _ in range(int(10 * tau_p / T_S)):
            u = float(pi.outputs(z, ref, x[1]))
            z = pi.step(z, ref, x[1], T_S)
            x = Ad @ x + Bd * u
            ws.append(x[1])
        ws = np.array(ws)
        assert ws.max() <= 1.01 * ref
        assert abs(ws[-1] - ref) < 1e-3 * ref


def test_pi_output_limits_and_frozen_integrator():
    pi = WheelSpeedPI(K_p=2.0, K_i=10.0, u_min=-5.0, u_max=6.0)
    z = np.array([1.0])
    assert pi.outputs(z, 1.0, 0.5) == pytest.approx(2.0 * 0.5 + 1.0)
    assert pi.outputs(z, 100.0, 0.0) == 6.0 and pi.outputs(z, -100.0, 0.0) == -5.0
    assert pi.step(z, 100.0, 0.0, 0.01)[0] == 1.0  # saturated high, e > 0: frozen
    assert pi.step(z, 1.0, 0.5, 0.01)[0] == pytest.approx(1.0 + 10.0 * 0.01 * 0.5)
    zhi = np.array([5.9])
    assert pi.step(zhi, -0.5, 0.0, 0.01)[0] == pytest.approx(5.9 - 0.05)  # unwinds at once
    with pytest.raises(ValueError, match="^u_min must be < u_max"):
        WheelSpeedPI(1.0, 1.0, 2.0, 2.0)
    with pytest.raises(ValueError, match="^K_p must be >= 0"):
        WheelSpeedPI(-1.0, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="^T must be > 0"):
        pi.step(z, 0.0, 0.0, 0.0)


# --- wheel encoder ----------------------------------------------------------------------------

def test_encoder_counts_and_wrap_by_hand():
    enc = WheelEncoder(cpr=1000, bits=8)
    two_pi = 2 * math.pi
    assert enc.count(two_pi * 0.0015) == 1
    assert enc.count(two_pi * 0.0009) == 0
    assert enc.count(-1e-9) == -1  # floor, not truncation
    assert enc.count(two_pi * 0.1305) == 130 - 256  # signed 8 bits: -128..127
    assert enc.count_range == (-128, 127)
    unsigned = WheelEncoder(cpr=1000, bits=8, signed=False)
    assert unsigned.count(two_pi * 0.1305) == 130
    assert unsigned.count(-1e-9) == 255
    np.testing.assert_array_equal(enc.count(two_pi * np.array([0.0005, 0.2565, -0.1285])), [0, 0, 127])


@pytest.mark.parametrize("signed", [True, False])
def test_encoder_increments_agree_with_wrap_delta_through_many_wraps(signed):
    bits, cpr = 10, 2048
    enc = WheelEncoder(cpr=cpr, bits=bits, signed=signed)
    rng = np.random.default_rng(5)
    theta = np.cumsum(rng.uniform(-0.5, 1.5, size=400))  # ~ 60 revolutions, many wraps
    counts = enc.count(theta)
    raw = np.floor(cpr * theta / (2 * math.pi)).astype(np.int64)
    assert np.all(np.abs(np.diff(raw)) < 2 ** (bits - 1))  # increments fit the counter
    lo, hi = enc.count_range
    assert counts.min() >= lo and counts.max() <= hi
    half, mod = 2 ** (bits - 1), 2 ** bits
    by_hand = (np.diff(counts) + half) % mod - half  # docs/models.md §4
    np.testing.assert_array_equal(by_hand, np.diff(raw))
    np.testing.assert_array_equal(wrap_delta(counts[1:], counts[:-1], bits), np.diff(raw))
    # cumulative distance from the wrapped counts: nothing lost
    assert wrap_delta(counts[1:], counts[:-1], bits).sum() == raw[-1] - raw[0]


@pytest.mark.parametrize("kw,name", [(dict(cpr=0), "cpr"), (dict(cpr=2.5), "cpr"), (dict(bits=1), "bits"),
                                     (dict(bits=63), "bits"), (dict(signed="yes"), "signed")])
def test_encoder_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        WheelEncoder(**{"cpr": 100, "bits": 16, **kw})


def test_encoder_refuses_non_finite_angles():
    with pytest.raises(ValueError, match="^theta must be finite"):
        WheelEncoder(100, 16).count(np.nan)


# --- gyro -------------------------------------------------------------------------------------

def test_gyro_mean_and_variance_match_bias_and_density():
    bias, density, T, n = 0.013, 0.004, 0.005, 400_000
    g = Gyro(bias=bias, noise_density=density, seed=42)
    y = g.measure(np.full(n, 0.5), T)
    sigma = density / math.sqrt(T)
    assert g.sigma(T) == pytest.approx(sigma)
    assert abs(y.mean() - (0.5 + bias)) < 5 * sigma / math.sqrt(n)
    assert abs(y.var() / sigma**2 - 1) < 5 * math.sqrt(2 / n)
    # white: neighbouring samples uncorrelated
    e = y - y.mean()
    assert abs(np.dot(e[1:], e[:-1]) / np.dot(e, e)) < 5 / math.sqrt(n)


def test_gyro_is_reproducible_per_seed_and_resettable():
    a, b = Gyro(0.0, 0.01, seed=7), Gyro(0.0, 0.01, seed=7)
    seq_a = [a.measure(0.2, 0.01) for _ in range(50)]
    seq_b = [b.measure(0.2, 0.01) for _ in range(50)]
    np.testing.assert_array_equal(seq_a, seq_b)
    a.reset()
    np.testing.assert_array_equal([a.measure(0.2, 0.01) for _ in range(50)], seq_a)
    saved = a.state
    ahead = [a.measure(0.2, 0.01) for _ in range(5)]
    a.state = saved
    np.testing.assert_array_equal([a.measure(0.2, 0.01) for _ in range(5)], ahead)
    c = Gyro(0.0, 0.01, seed=8)
    assert not np.array_equal([c.measure(0.2, 0.01) for _ in range(50)], seq_a)


def test_gyro_quantisation():
    g = Gyro(bias=0.0, noise_density=0.0, quantum=0.001, seed=1)
    assert g.measure(0.123456, 0.01) == pytest.approx(0.123, abs=1e-15)
    noisy = Gyro(bias=0.002, noise_density=0.001, quantum=0.0005, seed=3)
    y = noisy.measure(np.full(200_000, 0.1), 0.01)
    k = y / 0.0005
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    # Sheppard: quantisation adds q²/12 to the variance
    sigma2 = (0.001 / math.sqrt(0.01)) ** 2 + 0.0005**2 / 12
    assert abs(y.var() / sigma2 - 1) < 5 * math.sqrt(2 / 200_000)


@pytest.mark.parametrize("kw,name", [(dict(noise_density=-1e-3), "noise_density"), (dict(quantum=-0.1), "quantum"),
                                     (dict(bias=np.inf), "bias"), (dict(seed=-3), "seed")])
def test_gyro_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        Gyro(**kw)
