"""Encoder odometry (docs/models.md §4): counter wrap, exact constant-curvature replay, covariance."""

import math

import numpy as np
import pytest

from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.integrate import body_step
from wmr_fmu.models.odometry import DiffDriveOdometry, step_jacobians, wrap_delta


# ---------------------------------------------------------------- wrap_delta
@pytest.mark.parametrize("n,n_prev,bits,expected", [
    (5, 65530, 16, 11),             # forward over the wrap: 65530 → 65535 → 0 → 5
    (65530, 5, 16, -11),            # backward over the wrap
    (32767, 0, 16, 32767),          # largest forward step
    (32768, 0, 16, -32768),         # half range reads as backwards (range is [-2^15, 2^15))
    (100, 100, 16, 0),
    (0, 3, 2, 1), (2, 0, 2, -2), (1, 2, 2, -1),
    (-1, 0, 16, -1),                # signed reading of 0xFFFF
    (0x800, 0x7FF, 12, 1), (0, 0xFFF, 12, 1), (0xFFF, 0, 12, -1),
    (0, 2**64 - 1, 64, 1),
    (2**64 - 1, 0, 64, -1),
    (2**63, 0, 64, -2**63),
    (2**63 - 1, 0, 64, 2**63 - 1),
    (3, 2**63 + 5, 64, 2**63 - 2),
    (2**32 + 7, 2**32 - 9, 33, 16),
])
def test_wrap_delta_hand_cases(n, n_prev, bits, expected):
    got = wrap_delta(n, n_prev, bits)
    assert int(got) == expected
    # the docs/models.md formula in Python's exact integers
    assert int(got) == ((n - n_prev + 2 ** (bits - 1)) % 2 ** bits) - 2 ** (bits - 1)


def test_wrap_delta_matches_exact_integer_formula_for_random_widths():
    rng = np.random.default_rng(7)
    for bits in (2, 3, 8, 15, 16, 31, 32, 33, 53, 62, 63, 64):
        n = [int(x) % 2 ** bits for x in rng.integers(0, 2 ** 63, 50, dtype=np.int64) * 3 + 1]
        p = [int(x) % 2 ** bits for x in rng.integers(0, 2 ** 63, 50, dtype=np.int64) * 5]
        got = wrap_delta(np.array(n, dtype=np.uint64), np.array(p, dtype=np.uint64), bits)
        want = [((a - b + 2 ** (bits - 1)) % 2 ** bits) - 2 ** (bits - 1) for a, b in zip(n, p)]
        assert got.dtype == np.int64
        assert got.tolist() == want


@pytest.mark.parametrize("bits", [1, 65, 0, 16.5, None])
def test_wrap_delta_refuses_bad_width(bits):
    with pytest.raises(ValueError, match="bits"):
        wrap_delta(1, 0, bits)


def test_wrap_delta_refuses_non_integer_counts():
    with pytest.raises(ValueError, match="^n must be finite"):
        wrap_delta(np.nan, 0, 16)
    with pytest.raises(ValueError, match="^n_prev must be whole"):
        wrap_delta(1, 0.5, 16)


# ---------------------------------------------------------------- pose replay
def arc_pose(s, dphi, phi0=0.0):
    """Closed-form pose after an arc of length s and turn dphi from (0, 0, phi0)."""
    if dphi == 0:
        return np.array([s * math.cos(phi0), s * math.sin(phi0), phi0])
    R = s / dphi
    return np.array([R * (math.sin(phi0 + dphi) - math.sin(phi0)),
                     -R * (math.cos(phi0 + dphi) - math.cos(phi0)), phi0 + dphi])


def test_models_md_check_value_from_counts():
    # r = L = 1, wheel turns 1 rad (left) and 2 rad (right): cpr = 2000π makes that 1000 and 2000 counts
    for method, want in [("exact", (1.26221, 0.68955, 1)), ("rk2", (1.31637, 0.71914, 1)),
                         ("euler", (1.5, 0.0, 1))]:
        odo = DiffDriveOdometry(1.0, 1.0, cpr=2000 * math.pi, bits=16, method=method)
        odo.update([65000, 100])
        q = odo.update([(65000 + 1000) % 65536, 2100], dt=1.0)
        np.testing.assert_allclose(q, want, atol=5e-6)
        assert odo.v == pytest.approx(1.5) and odo.omega == pytest.approx(1.0)


def test_constant_curvature_counts_reproduce_the_exact_arc_for_any_sampling():
    r, L, cpr, bits = 0.04, 0.3, 2048, 16
    rng = np.random.default_rng(3)
    # left:right increments always 3:7 -> constant curvature; irregular sampling, many wraps
    m = rng.integers(0, 40, 1500)
    inc = np.stack([3 * m, 7 * m], -1)
    cum = np.concatenate([np.zeros((1, 2), dtype=np.int64), np.cumsum(inc, 0)])
    start = np.array([60000, 12345])
    s_L = r * 2 * math.pi * cum[-1, 0] / cpr
    s_R = r * 2 * math.pi * cum[-1, 1] / cpr
    want = arc_pose((s_L + s_R) / 2, (s_R - s_L) / L)
    assert abs(want[2]) > 40  # several full turns
    for stride in (1, 7, 100):
        odo = DiffDriveOdometry(r, L, cpr, bits)
        for c in cum[::stride]:
            odo.update((start + c) % 2 ** bits)
        odo.update((start + cum[-1]) % 2 ** bits)
        np.testing.assert_allclose(odo.pose, want, rtol=0, atol=1e-10)
        assert odo.total_counts.tolist() == cum[-1].tolist()
        np.testing.assert_allclose(odo.distance, [s_L, s_R], rtol=1e-15)


def test_reset_to_a_pose_replays_the_arc_from_there():
    r, L, cpr = 0.04, 0.3, 2048
    odo = DiffDriveOdometry(r, L, cpr, 16)
    P0 = np.diag([1e-4, 2e-4, 1e-3])
    odo.reset([100, 200], pose=[1.0, 2.0, 0.5], P=P0)
    odo.update([100 + 3000, 200 + 5000])
    s_L, s_R = r * 2 * math.pi * 3000 / cpr, r * 2 * math.pi * 5000 / cpr
    want = arc_pose((s_L + s_R) / 2, (s_R - s_L) / L, phi0=0.5) + [1.0, 2.0, 0.0]
    np.testing.assert_allclose(odo.pose, want, atol=1e-12)
    assert odo.P[2, 2] == pytest.approx(1e-3 + 1e-4 * (s_L + s_R) / L ** 2, rel=1e-12)  # heading: additive


def test_16_bit_counter_equals_64_bit_counter_after_many_wraps():
    rng = np.random.default_rng(11)
    steps = rng.integers(-2000, 9000, size=(2500, 2))
    cum = np.cumsum(steps, 0)
    assert cum.max() > 50 * 2 ** 16
    start16 = np.array([65000, 3])
    start64 = [2 ** 64 - 1_000_000, 2 ** 63 - 5]   # the 64-bit counters wrap too (uint64 and signed)
    o16 = DiffDriveOdometry(0.05, 0.4, 4096, 16)
    o64 = DiffDriveOdometry(0.05, 0.4, 4096, 64)
    o16.update(start16)
    o64.update(np.array(start64, dtype=np.uint64))
    for c in cum:
        o16.update((start16 + c) % 2 ** 16)
        o64.update(np.array([(s + int(x)) % 2 ** 64 for s, x in zip(start64, c)], dtype=np.uint64))
    assert o16.total_counts.tolist() == o64.total_counts.tolist() == cum[-1].tolist()
    np.testing.assert_array_equal(o16.pose, o64.pose)
    np.testing.assert_array_equal(o16.P, o64.P)


def test_batch_of_robots_with_python_int_counts():
    odo = DiffDriveOdometry(1.0, 1.0, cpr=2000 * math.pi, bits=64)
    odo.update([[0, 0], [2 ** 64 - 1, 5]])
    q = odo.update([[1000, 2000], [999, 2005]])
    np.testing.assert_allclose(q[0], (1.26221, 0.68955, 1), atol=5e-6)
    np.testing.assert_allclose(q[1], arc_pose(1.5, 1.0), atol=1e-12)
    assert q.shape == (2, 3) and odo.P.shape == (2, 3, 3)


# ---------------------------------------------------------------- covariance
@pytest.mark.parametrize("method", ["euler", "rk2", "exact"])
def test_step_jacobians_match_central_differences(method):
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, d = rng.normal(size=3), rng.normal(size=3) * [1, 0.5, 1]
        d[2] *= rng.choice([1, 1e-3])  # both branches of the sinc series
        F_q, F_d = step_jacobians(q, *d, method=method)
        h = 1e-6
        for j in range(3):
            e = np.eye(3)[j] * h
            np.testing.assert_allclose((body_step(q + e, *d, method) - body_step(q - e, *d, method)) / (2 * h),
                                       F_q[:, j], atol=1e-8)
            np.testing.assert_allclose((body_step(q, *(d + e), method) - body_step(q, *(d - e), method)) / (2 * h),
                                       F_d[:, j], atol=1e-8)


def _wheel_plan(n=60):
    """Increments [count_L, count_R] of a path that drives straight, turns and reverses a bit."""
    a = np.stack([np.full(n, 40), 40 + 15 * np.sin(np.linspace(0, 3, n)).round().astype(int)], -1)
    a[n // 2: n // 2 + 5] *= -1
    return a


def test_covariance_is_symmetric_psd_and_grows_with_distance():
    odo = DiffDriveOdometry(0.05, 0.3, 1000, 16, k=1e-4)
    odo.update([0, 0])
    c = np.zeros(2, dtype=np.int64)
    traces, lengths = [], []
    for inc in _wheel_plan():
        c += inc
        odo.update(c % 2 ** 16)
        P = odo.P
        np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-18)
        assert np.linalg.eigvalsh(P).min() > -1e-15
        traces.append(np.trace(P))
        lengths.append(odo.path_length.sum())
    assert np.all(np.diff(traces) > 0) and np.all(np.diff(lengths) > 0)
    # straight-line closed form: heading variance k(|ΔsL|+|ΔsR|)/L² per step, summed
    odo2 = DiffDriveOdometry(0.05, 0.3, 1000, 16, k=1e-4)
    odo2.update([0, 0])
    for i in range(1, 21):
        odo2.update([50 * i, 50 * i])
    s_wheel = 0.05 * 2 * math.pi * 50 / 1000
    assert odo2.P[2, 2] == pytest.approx(20 * 1e-4 * 2 * s_wheel / 0.3 ** 2, rel=1e-12)
    assert odo2.P[0, 0] == pytest.approx(20 * 1e-4 * 2 * s_wheel / 4, rel=1e-12)
    # no motion, no growth
    P_before = odo2.P.copy()
    odo2.update([1000, 1000])
    np.testing.assert_array_equal(odo2.P, P_before)


@pytest.mark.parametrize("method", ["exact", "euler"])
def test_covariance_matches_monte_carlo_of_the_slip_model(method):
    r, L, cpr, k = 0.05, 0.3, 1000, 2e-4
    plan = _wheel_plan()
    odo = DiffDriveOdometry(r, L, cpr, 16, method=method, k=k)
    odo.update([0, 0])
    c = np.zeros(2, dtype=np.int64)
    for inc in plan:
        c += inc
        odo.update(c % 2 ** 16)
    # Monte Carlo: the true wheel travel is Δs + N(0, k|Δs|); drive the model with it
    rng = np.random.default_rng(2024)
    N = 20000
    dd = DiffDrive(r, L)
    q = np.zeros((N, 3))
    for inc in plan:
        ds = r * 2 * math.pi * inc / cpr
        true = ds + rng.standard_normal((N, 2)) * np.sqrt(k * np.abs(ds))
        q = dd.step(q, true[:, 0] / r, true[:, 1] / r, T=1.0, method=method)
    err = q - odo.pose
    C = np.cov(err.T)
    sd = np.sqrt(np.diag(odo.P))
    assert np.all(np.abs(err.mean(0)) < 4 * sd / np.sqrt(N) + 0.02 * sd)  # unbiased to first order
    Lc = np.linalg.cholesky(odo.P)
    W = np.linalg.solve(Lc, np.linalg.solve(Lc, C).T)  # L⁻¹ C L⁻ᵀ: identity if P is right
    np.testing.assert_allclose(W, np.eye(3), atol=0.06)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw,name", [
    (dict(cpr=0), "cpr"), (dict(cpr=-5), "cpr"), (dict(cpr=np.nan), "cpr"),
    (dict(bits=1), "bits"), (dict(bits=65), "bits"), (dict(bits=12.5), "bits"),
    (dict(r=0.0), "r"), (dict(L=np.inf), "L"), (dict(k=-1e-3), "k"), (dict(method="rk4"), "integrator"),
])
def test_bad_parameters_name_the_parameter(kw, name):
    args = dict(r=0.05, L=0.3, cpr=1024, bits=16) | kw
    with pytest.raises(ValueError, match=rf"^{name} must"):
        DiffDriveOdometry(**args)


def test_geometry_must_be_scalar_and_pose_must_fit_the_batch():
    with pytest.raises(ValueError, match=r"^L must be a scalar \(one geometry per estimator\), got shape \(2,\)"):
        DiffDriveOdometry(0.05, [0.3, 0.4], 1024, 16)
    odo = DiffDriveOdometry(0.05, 0.3, 1024, 16)
    with pytest.raises(ValueError, match=r"^pose must broadcast to \(2, 3\)"):
        odo.reset([[0, 0], [0, 0]], pose=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"^P must have shape \(\.\.\., 3, 3\)"):
        odo.reset([0, 0], P=np.eye(2))


def test_bad_signals_name_the_signal():
    odo = DiffDriveOdometry(0.05, 0.3, 1024, 16)
    with pytest.raises(ValueError, match=r"counts must have shape \(\.\.\., 2\)"):
        odo.update([1, 2, 3])
    odo.update([1, 2])
    with pytest.raises(ValueError, match="^counts must be finite"):
        odo.update([np.nan, 2.0])
    with pytest.raises(ValueError, match="^counts must keep the latched shape"):
        odo.update([[1, 2]])
    with pytest.raises(ValueError, match="^dt must be > 0"):
        odo.update([1, 2], dt=0.0)
    with pytest.raises(ValueError, match="^dt must be finite"):
        odo.update([1, 2], dt=np.nan)
    with pytest.raises(ValueError, match="unexpected.*alpha"):
        odo.update([1, 2], alpha=0.1)


# ---------------------------------------------------------------- the other drives
from wmr_fmu.models.ackermann import Ackermann  # noqa: E402
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear  # noqa: E402
from wmr_fmu.models.odometry import (AckermannOdometry, BicycleOdometry, MecanumOdometry,  # noqa: E402
                                     OmniOdometry, TrackedOdometry, TricycleOdometry)
from wmr_fmu.models.omni import Mecanum, Omni  # noqa: E402
from wmr_fmu.models.tracked import Tracked  # noqa: E402


def se2_exp(Dx, Dy, Dphi):
    """Closed-form pose after a constant body twist with total displacement (Dx, Dy, Dphi) from 0."""
    if Dphi == 0:
        return np.array([Dx, Dy, 0.0])
    s, c = math.sin(Dphi), math.cos(Dphi)
    return np.array([(Dx * s + Dy * (c - 1)) / Dphi, (Dx * (1 - c) + Dy * s) / Dphi, Dphi])


CPR = 1000
RAD = 2 * math.pi / CPR  # wheel angle per count


def _omni3_twist(inc, r=0.04, R_b=0.2, th0=0.3):
    th = th0 + 2 * math.pi * np.arange(3) / 3
    J = np.stack([-np.sin(th), np.cos(th), np.full(3, R_b)], -1) / r  # ω_i = J_i · (v_x, v_y, ω)
    return np.linalg.solve(J, np.asarray(inc) * RAD)


# (name, estimator, per-step increments, aux, hand-derived body displacement per step)
CASES = [
    ("tracked", lambda: TrackedOdometry(0.1, 0.5, CPR, 12, chi=1.5, x_v=0.05), [30, 70], {},
     lambda: (0.1 * RAD * 50, 0.05 * -(0.1 * RAD * 40 / 0.75), 0.1 * RAD * 40 / 0.75)),
    ("bicycle-front", lambda: BicycleOdometry(1.2, 0.3, CPR, 10, drive="front"), [45], dict(alpha=0.4),
     lambda: (0.3 * RAD * 45 * math.cos(0.4), 0.0, 0.3 * RAD * 45 * math.sin(0.4) / 1.2)),
    ("bicycle-rear", lambda: BicycleOdometry(1.2, 0.3, CPR, 10, drive="rear"), [-45], dict(alpha=-0.4),
     lambda: (-0.3 * RAD * 45, 0.0, -0.3 * RAD * 45 * math.tan(-0.4) / 1.2)),
    ("bicycle-rear-saturated", lambda: BicycleOdometry(1.2, 0.3, CPR, 10, drive="rear", alpha_max=0.5),
     [45], dict(alpha=1.0), lambda: (0.3 * RAD * 45, 0.0, 0.3 * RAD * 45 * math.tan(0.5) / 1.2)),
    ("tricycle-steered", lambda: TricycleOdometry(1.0, 0.6, 0.2, CPR, 12, r_s=0.25), [80], dict(alpha=0.7),
     lambda: (0.25 * RAD * 80 * math.cos(0.7), 0.0, 0.25 * RAD * 80 * math.sin(0.7))),
    ("tricycle-rear", lambda: TricycleOdometry(1.0, 0.6, 0.2, CPR, 12, encoders="rear"), [50, 90], {},
     lambda: (0.2 * RAD * 70, 0.0, 0.2 * RAD * 40 / 0.6)),
    ("ackermann", lambda: AckermannOdometry(2.5, 1.5, 0.3, CPR, 12), [60, 64], dict(alpha=0.2),
     lambda: (0.3 * RAD * 62, 0.0, 0.3 * RAD * 62 * math.tan(0.2) / 2.5)),
    ("ackermann-encoders", lambda: AckermannOdometry(2.5, 1.5, 0.3, CPR, 12, heading="encoders"), [60, 64], {},
     lambda: (0.3 * RAD * 62, 0.0, 0.3 * RAD * 4 / 1.5)),
    ("mecanum", lambda: MecanumOdometry(0.05, 0.2, 0.15, CPR, 8), [10, 50, 30, 20], {},
     lambda: (0.05 / 4 * RAD * 110, 0.05 / 4 * RAD * (-10 + 50 + 30 - 20), 0.05 / (4 * 0.35) * RAD * (-10 + 50 - 30 + 20))),
    ("omni3", lambda: OmniOdometry(0.04, 0.2, CPR, 12, theta_0=0.3), [20, -35, 7], {},
     lambda: tuple(_omni3_twist([20, -35, 7]))),
    ("omni4", lambda: OmniOdometry(0.04, 0.2, CPR, 12, n=4), [3 + 5, -7 + 5, -3 + 5, 7 + 5], {},
     lambda: (0.04 * RAD * 7, 0.04 * RAD * 3, 0.04 * RAD * 5 / 0.2)),
]


@pytest.mark.parametrize("name,make,inc,aux,body", CASES, ids=[c[0] for c in CASES])
def test_constant_twist_counts_reproduce_the_se2_exponential(name, make, inc, aux, body):
    odo = make()
    bits = odo.bits
    inc = np.asarray(inc)
    start = np.arange(len(inc)) * 97 + 5
    n = 400
    odo.update(start % 2 ** bits, **aux)
    for i in range(1, n + 1):
        q = odo.update((start + i * inc) % 2 ** bits, dt=0.02, **aux)
    assert int(np.abs(inc).max()) * n > 2 ** bits  # counters wrapped
    Dx, Dy, Dphi = body()
    np.testing.assert_allclose(q, se2_exp(n * Dx, n * Dy, n * Dphi), rtol=0, atol=1e-9)
    np.testing.assert_allclose([odo.v, odo.v_y, odo.omega], np.array([Dx, Dy, Dphi]) / 0.02, rtol=1e-9, atol=1e-12)
    assert odo.total_counts.tolist() == (n * inc).tolist()


# truth for the Monte Carlo: drive the drive class with the noisy wheel travel (T = 1 s)
MC_CASES = [
    ("tracked", lambda: TrackedOdometry(0.1, 0.5, CPR, 12, chi=1.5, x_v=0.05), [30, 70], {},
     lambda q, ds, a: Tracked(0.1, 0.5, chi=1.5, x_v=0.05).step(q, ds[:, 0] / 0.1, ds[:, 1] / 0.1, T=1.0)),
    ("bicycle-front", lambda: BicycleOdometry(1.2, 0.3, CPR, 10), [45], dict(alpha=0.4),
     lambda q, ds, a: BicycleFront(1.2).step(q, ds[:, 0], a, T=1.0)),
    ("bicycle-rear", lambda: BicycleOdometry(1.2, 0.3, CPR, 10, drive="rear"), [45], dict(alpha=-0.4),
     lambda q, ds, a: BicycleRear(1.2).step(q, ds[:, 0], a, T=1.0)),
    ("tricycle-rear", lambda: TricycleOdometry(1.0, 0.6, 0.2, CPR, 12, encoders="rear"), [50, 90], {},
     lambda q, ds, a: DiffDrive(0.2, 0.6).step(q, ds[:, 0] / 0.2, ds[:, 1] / 0.2, T=1.0)),
    ("ackermann", lambda: AckermannOdometry(2.5, 1.5, 0.3, CPR, 12), [60, 64], dict(alpha=0.2),
     lambda q, ds, a: Ackermann(2.5, 1.5, 0.3).step(q, ds.mean(1), a, T=1.0)),
    ("mecanum", lambda: MecanumOdometry(0.05, 0.2, 0.15, CPR, 8), [10, 50, 30, 20], {},
     lambda q, ds, a: Mecanum(0.05, 0.2, 0.15).step(q, *(ds / 0.05).T, T=1.0)),
    ("omni4", lambda: OmniOdometry(0.04, 0.2, CPR, 12, n=4), [8, -2, 2, 12], {},
     lambda q, ds, a: Omni(0.04, 0.2, n=4).step(q, ds / 0.04, T=1.0)),
]


@pytest.mark.parametrize("name,make,inc,aux,truth", MC_CASES, ids=[c[0] for c in MC_CASES])
def test_covariance_of_each_drive_matches_monte_carlo(name, make, inc, aux, truth):
    odo = make()
    m = len(inc)
    steps = 40
    # varying increments (with a reversal) and a varying steering angle
    mod = np.round(np.asarray(inc) * (1 + 0.5 * np.sin(np.arange(steps)[:, None] * (1 + np.arange(m)) / 7))).astype(int)
    mod[20:23] *= -1
    alphas = [{k: v * (1 + 0.3 * math.cos(i / 5)) for k, v in aux.items()} for i in range(steps)]
    odo.update(np.zeros(m, dtype=int), **aux)
    c = np.zeros(m, dtype=np.int64)
    for inc_i, a in zip(mod, alphas):
        c += inc_i
        odo.update(c % 2 ** odo.bits, **a)
    P = odo.P
    assert np.allclose(P, P.T, rtol=0, atol=1e-15) and np.linalg.eigvalsh(P).min() > -1e-15
    rng = np.random.default_rng(99)
    N = 20000
    q = np.zeros((N, 3))
    for inc_i, a in zip(mod, alphas):
        ds = odo.r * RAD * inc_i
        true = ds + rng.standard_normal((N, m)) * np.sqrt(odo.k * np.abs(ds))
        q = truth(q, true, a.get("alpha"))
    C = np.cov((q - odo.pose).T)
    sd = np.sqrt(np.diag(P))
    np.testing.assert_allclose(C / np.outer(sd, sd), P / np.outer(sd, sd), atol=0.05)


def test_bicycle_needs_the_steering_angle_by_name():
    odo = BicycleOdometry(1.0, 0.3, CPR, 12)
    with pytest.raises(ValueError, match=r"needs signals \(alpha\); missing \['alpha'\]"):
        odo.update([0])
    odo.update([0], alpha=0.0)
    with pytest.raises(ValueError, match="^alpha must be finite"):
        odo.update([5], alpha=np.nan)
    with pytest.raises(ValueError, match=r"^alpha must broadcast to the batch shape \(\)"):
        odo.update([5], alpha=[0.1, 0.2])
    with pytest.raises(ValueError, match="^drive must be one of"):
        BicycleOdometry(1.0, 0.3, CPR, 12, drive="middle")
    with pytest.raises(ValueError, match=r"^counts must have shape \(\.\.\., 3\)"):
        OmniOdometry(0.04, 0.2, CPR, 12).update([1, 2])
