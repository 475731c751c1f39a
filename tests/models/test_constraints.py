"""Motion constraints (docs/models.md §9, §12): A·S, Lie brackets, accessibility, parallel parking."""

import numpy as np
import pytest

from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear, BicycleSteerRate, Tricycle
from wmr_fmu.models.constraints import (accessibility_rank, check_AS, classify, jacobian, lie_bracket,
                                        parallel_parking)
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.models.trailer import TricycleTrailer
from wmr_fmu.models.unicycle import Unicycle

RNG = np.random.default_rng(912)


def random_q(n, batch=300):
    return np.concatenate([RNG.uniform(-10, 10, (batch, 2)), RNG.uniform(-4, 4, (batch, n - 2))], -1)


def random_q4(batch=300, alpha=1.3):
    q = random_q(4, batch)
    q[:, 3] = RNG.uniform(-alpha, alpha, batch)
    return q


MODELS_3 = [DiffDrive(0.05, 0.3), Unicycle(), BicycleFront(0.8), BicycleRear(0.8), Tricycle(0.8, 0.5, 0.1, "rear"),
            Ackermann(2.5, 1.5, 0.3), Mecanum(0.05, 0.2, 0.15), Omni(0.05, 0.2, 0.1, 4),
            Tracked(0.1, 0.5, x_v=0.12, y_l=0.4, y_r=-0.3)]
MODELS_4 = [BicycleSteerRate(0.7), TricycleTrailer(0.9, 1.2, 0.3)]


@pytest.mark.parametrize("model", MODELS_3 + MODELS_4, ids=lambda m: type(m).__name__)
def test_A_S_is_zero_and_S_spans_the_null_space_of_A(model):
    q = random_q4() if getattr(model, "n_q", 3) == 4 else random_q(3)
    A, S = model.A(q), model.S(q)
    assert check_AS(model.A, model.S, q) < 1e-14
    n = q.shape[-1]
    # constraints + admissible directions together span the whole velocity space
    assert np.all(np.linalg.matrix_rank(A) + np.linalg.matrix_rank(S) == n)


@pytest.mark.parametrize("model", MODELS_3 + MODELS_4, ids=lambda m: type(m).__name__)
def test_the_pose_rate_is_admissible_and_equals_S_times_the_body_speeds(model):
    n = getattr(model, "n_q", 3)
    q = random_q4() if n == 4 else random_q(3)
    k = q.shape[0]
    if isinstance(model, Omni):
        u = (RNG.uniform(-9, 9, (k, 4)),)
    else:
        u = tuple(RNG.uniform(-1.2, 1.2, k) for _ in model.inputs)
    qd = model.qdot(q, *u)
    assert np.max(np.abs(np.einsum("...ij,...j->...i", model.A(q), qd)), initial=0.0) < 1e-13
    if n == 3:
        vx, vy, w = model.twist(*u)
        body = {3: (vx, vy, w), 2: (vx, w)}[model.S(q).shape[-1]]
        np.testing.assert_allclose(np.einsum("...ij,...j->...i", model.S(q), np.stack(body, -1)), qd, atol=1e-13)


@pytest.mark.parametrize("model", [BicycleFront(0.8), BicycleRear(0.8), Tricycle(0.8, 0.5, 0.1, "front")],
                         ids=lambda m: type(m).__name__)
def test_steered_bicycles_satisfy_both_wheel_constraints(model):
    q = random_q(3)
    alpha = RNG.uniform(-1.39, 1.39, q.shape[0])
    assert check_AS(model.A(q, alpha), model.S(q, alpha), q) < 1e-14
    v_s = RNG.uniform(-3, 3, q.shape[0])
    np.testing.assert_allclose(model.S(q, alpha)[..., 0] * v_s[:, None], model.qdot(q, v_s, alpha), atol=1e-14)


def test_check_AS_reports_a_wrong_constraint():
    q = random_q(3, 10)
    seed_a = lambda q: np.stack([np.sin(q[..., 2]), np.cos(q[..., 2]), 0 * q[..., 2]], -1)[..., None, :]
    assert check_AS(seed_a, DiffDrive.S, q) > 0.5
    with pytest.raises(ValueError, match="A has 4 columns but S has 3 rows"):
        check_AS(np.zeros((1, 4)), np.zeros((3, 2)), np.zeros(3))


# --- Lie brackets --------------------------------------------------------------------

def test_lie_bracket_sign_convention_on_linear_fields():
    # f = M q, g = N q  =>  [f, g] = (∂g/∂q) f - (∂f/∂q) g = (N M - M N) q
    M, N = RNG.normal(size=(2, 4, 4))
    q = RNG.normal(size=(20, 4))
    f, g = (lambda q: q @ M.T), (lambda q: q @ N.T)
    np.testing.assert_allclose(lie_bracket(f, g, q), q @ (N @ M - M @ N).T, atol=1e-11)
    np.testing.assert_allclose(lie_bracket(f, g, q, jac=(lambda q: M, lambda q: N)), q @ (N @ M - M @ N).T,
                               atol=1e-13)


def test_numerical_jacobian_is_fourth_order_accurate():
    f = lambda q: np.stack([np.sin(q[..., 0]) * q[..., 1], np.exp(q[..., 1]), np.tan(q[..., 0])], -1)[..., :2]
    q = np.array([[0.4, -0.7], [1.2, 0.3]])
    J = jacobian(f, q)
    exact = np.stack([np.stack([np.cos(q[:, 0]) * q[:, 1], np.sin(q[:, 0])], -1),
                      np.stack([0 * q[:, 0], np.exp(q[:, 1])], -1)], -2)
    np.testing.assert_allclose(J, exact, atol=1e-11)


def test_diff_drive_bracket_is_the_lateral_direction():
    q = random_q(3, 50)
    phi = q[:, 2]
    s1 = lambda q: DiffDrive.S(q)[..., 0]
    s2 = lambda q: DiffDrive.S(q)[..., 1]
    expected = np.stack([np.sin(phi), -np.cos(phi), 0 * phi], -1)
    np.testing.assert_allclose(lie_bracket(s1, s2, q), expected, atol=1e-11)
    J_s1 = lambda q: np.stack([np.stack([0 * q[..., 2], 0 * q[..., 2], -np.sin(q[..., 2])], -1),
                               np.stack([0 * q[..., 2], 0 * q[..., 2], np.cos(q[..., 2])], -1),
                               np.zeros(q.shape)], -2)
    J_s2 = lambda q: np.zeros(q.shape + (3,))
    np.testing.assert_allclose(lie_bracket(s1, s2, q, jac=(J_s1, J_s2)), expected, atol=1e-15)
    # and it is exactly the constraint direction: it leaves span(S)
    np.testing.assert_allclose(np.abs(np.einsum("...ij,...j->...i", DiffDrive.A(q), expected)), 1.0, atol=1e-11)


def test_rear_drive_car_brackets_as_corrected_in_section_12():
    d = 0.7
    car = BicycleSteerRate(d, alpha_max=1.4)
    q = random_q4(100, alpha=1.2)
    phi, alpha = q[:, 2], q[:, 3]
    s1 = lambda q: car.S(q)[..., 0]
    s2 = lambda q: car.S(q)[..., 1]
    s3 = lambda q: lie_bracket(s1, s2, q)
    z = 0 * phi
    k = 1.0 / (d * np.cos(alpha) ** 2)
    np.testing.assert_allclose(s3(q), np.stack([z, z, -k, z], -1), rtol=1e-9, atol=1e-10)
    s4 = lie_bracket(s1, s3, q)
    expected = np.stack([-np.sin(phi) * k, np.cos(phi) * k, z, z], -1)
    np.testing.assert_allclose(s4, expected, rtol=1e-7, atol=1e-8)
    seed_s4 = np.stack([np.sin(phi) * k, np.cos(phi) * k, z, z], -1)   # the notes' +sin(phi)
    big = np.abs(np.sin(phi)) > 0.1
    assert np.all(np.abs(s4 - seed_s4)[big, 0] > 0.1)
    # the corrected s4 is perpendicular to the heading
    np.testing.assert_allclose(s4[:, 0] * np.cos(phi) + s4[:, 1] * np.sin(phi), 0, atol=1e-8)


def test_rear_drive_car_constraint_a2_has_minus_d_cos_alpha():
    d = 0.7
    car = BicycleSteerRate(d)
    q = random_q4(100)
    phi, alpha = q[:, 2], q[:, 3]
    a2 = car.A(q)[:, 1]
    np.testing.assert_allclose(a2, np.stack([np.sin(phi + alpha), -np.cos(phi + alpha), -d * np.cos(alpha), 0 * phi], -1),
                               atol=1e-15)
    s1 = car.S(q)[..., 0]
    seed_a2 = a2 * np.array([1, 1, -1, 1])                        # the notes' +d cos(alpha)
    np.testing.assert_allclose(np.sum(seed_a2 * s1, -1), 2 * np.sin(alpha), atol=1e-13)
    np.testing.assert_allclose(np.sum(a2 * s1, -1), 0, atol=1e-14)


# --- accessibility and classification ----------------------------------------------

def car_without_steering_S(q):
    phi = np.asarray(q)[..., 2]
    return np.stack([np.cos(phi), np.sin(phi), 0 * phi], -1)[..., None]


def test_classification_of_every_model():
    q3, q4 = np.array([0.4, -1.0, 0.7]), np.array([0.4, -1.0, 0.7, 0.35])
    expect = [
        (DiffDrive(), q3, ("nonholonomic", 3, 2, 0, 1)),
        (Unicycle(), q3, ("nonholonomic", 3, 2, 0, 1)),
        (BicycleRear(0.8), q3, ("nonholonomic", 3, 2, 0, 1)),
        (Ackermann(), q3, ("nonholonomic", 3, 2, 0, 1)),
        (Tracked(x_v=0.1), q3, ("nonholonomic", 3, 2, 0, 1)),
        (Mecanum(), q3, ("holonomic", 3, 3, 0, 0)),
        (Omni(n=3), q3, ("holonomic", 3, 3, 0, 0)),
        (BicycleSteerRate(0.7), q4, ("nonholonomic", 4, 2, 0, 2)),
        (TricycleTrailer(0.9, 1.2, 0.3), q4, ("nonholonomic", 4, 2, 0, 2)),
        (TricycleTrailer(0.9, 1.2, 0.0), q4, ("nonholonomic", 4, 2, 0, 2)),
        (car_without_steering_S, q3, ("holonomic", 1, 1, 2, 0)),
    ]
    for model, q, exp in expect:
        assert tuple(classify(model, q)) == exp, model


def test_car_without_steering_keeps_its_two_holonomic_constraints():
    # s1 only: phi = phi0 and (x - x0) sin(phi) - (y - y0) cos(phi) = 0 for any drive along it
    q0 = np.array([1.0, -2.0, 0.6])
    q = q0.copy()
    for v in RNG.uniform(-2, 2, 50):
        q = q + 0.1 * v * car_without_steering_S(q)[:, 0]
    assert q[2] == q0[2]
    assert abs((q[0] - q0[0]) * np.sin(q0[2]) - (q[1] - q0[1]) * np.cos(q0[2])) < 1e-13
    assert accessibility_rank([lambda q: car_without_steering_S(q)[..., 0]], q0, depth=3) == 1


def test_accessibility_rank_needs_depth_two_for_the_car_and_broadcasts():
    car = BicycleSteerRate(0.7)
    fields = [lambda q: car.S(q)[..., 0], lambda q: car.S(q)[..., 1]]
    q = random_q4(5)
    np.testing.assert_array_equal(accessibility_rank(fields, q, depth=0), 2)
    np.testing.assert_array_equal(accessibility_rank(fields, q, depth=1), 3)
    np.testing.assert_array_equal(accessibility_rank(fields, q, depth=2), 4)
    assert accessibility_rank(fields, q[0]) == 4


def test_classify_refuses_a_batch_or_a_mismatched_state():
    with pytest.raises(ValueError, match=r"q must be one state of shape \(n,\)"):
        classify(DiffDrive(), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="S\\(q\\) has 4 rows but q has 3"):
        classify(lambda q: np.zeros((4, 2)), np.zeros(3))


# --- parallel parking -----------------------------------------------------------------

def se2(x, y, phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, x], [s, c, y], [0, 0, 1]])


@pytest.mark.parametrize("eps", [1e-3, 1e-2, 0.1, 0.5])
def test_parallel_parking_q4(eps):
    q4 = parallel_parking(eps)
    # the four flows composed as SE(2) matrices: translate eps, rotate eps, translate -eps, rotate -eps
    T = se2(eps, 0, 0) @ se2(0, 0, eps) @ se2(-eps, 0, 0) @ se2(0, 0, -eps)
    np.testing.assert_allclose(q4, [T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0])], rtol=0, atol=1e-16)
    np.testing.assert_allclose(q4, [eps * (1 - np.cos(eps)), -eps * np.sin(eps), 0], rtol=1e-13, atol=1e-18)
    # docs/models.md §9: q4 = [eps³/2, -eps², 0] up to the next order
    assert abs(q4[0] - eps**3 / 2) <= eps**5 / 24 + 1e-19
    assert abs(q4[1] + eps**2) <= eps**4 / 6 + 1e-19
    assert q4[2] == 0.0


def test_parallel_parking_moves_along_the_bracket_from_any_pose():
    eps = 1e-3
    q0 = np.array([[1.0, 2.0, 0.8], [-3.0, 0.5, -2.0]])
    dq = parallel_parking(eps, q0) - q0
    phi = q0[:, 2]
    bracket = np.stack([np.sin(phi), -np.cos(phi), 0 * phi], -1)
    np.testing.assert_allclose(dq / eps**2, bracket, atol=2 * eps)
    with pytest.raises(ValueError, match=r"^eps must be finite"):
        parallel_parking(np.nan)
