"""docs/models.md §3 check values and the closed-form circle for the shared integrator core."""

import numpy as np
import pytest

from wmr_fmu.models import DiffDrive, body_step, rk4, sinc, unicycle_step


@pytest.mark.parametrize("method,expected", [
    ("exact", (1.26221, 0.68955, 1.0)),
    ("rk2", (1.31637, 0.71914, 1.0)),
    ("euler", (1.5, 0.0, 1.0)),
])
def test_models_md_check_values(method, expected):
    q = DiffDrive(r=1, L=1).step(np.zeros(3), 1.0, 2.0, T=1.0, method=method)
    np.testing.assert_allclose(q, expected, atol=5e-6)


def test_sinc_series_matches_direct_formula_and_is_exact_at_zero():
    a = np.array([0.0, 1e-12, 1e-6, 9.9e-3, 1.01e-2, 0.5, 3.0])
    direct = np.where(a == 0, 1.0, np.sin(a) / np.where(a == 0, 1, a))
    np.testing.assert_allclose(sinc(a), direct, rtol=1e-15, atol=0)
    assert sinc(0.0) == 1.0


def test_exact_step_stays_on_circle_for_a_million_steps():
    v, w, T, n = 1.3, 0.7, 1e-3, 10**6
    q = np.zeros(3)
    for _ in range(n):
        q = unicycle_step(q, v * T, w * T)
    R = v / w
    # on the circle, at the point that belongs to its own heading
    np.testing.assert_allclose(q[:2], [R * np.sin(q[2]), R * (1 - np.cos(q[2]))], rtol=0, atol=1e-9)
    assert abs(q[2] - w * T * n) < 1e-10 * w * T * n  # heading: float summation only


@pytest.mark.parametrize("w", [0.0, 1e-12])
def test_straight_line_limit_to_machine_precision(w):
    phi0 = 0.3
    q = np.array([1.0, 2.0, phi0])
    qn = unicycle_step(q, 5.0, w * 5.0)
    a = w * 5.0  # first-order arc; the next term is O(a²) ~ 1e-23
    expected = [1.0 + 5.0 * (np.cos(phi0) - a / 2 * np.sin(phi0)),
                2.0 + 5.0 * (np.sin(phi0) + a / 2 * np.cos(phi0)), phi0 + a]
    np.testing.assert_allclose(qn, expected, rtol=0, atol=4e-15)


def test_body_step_exact_equals_se2_exponential():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=3)
        dx, dy, dphi = rng.normal(size=3)
        # fine RK4 of the constant body twist is the reference exponential
        f = lambda s: np.array([np.cos(s[2]) * dx - np.sin(s[2]) * dy,
                                np.sin(s[2]) * dx + np.cos(s[2]) * dy, dphi])
        ref = rk4(f, q, 1.0, 2000)
        np.testing.assert_allclose(body_step(q, dx, dy, dphi), ref, atol=1e-12)


def test_unknown_method_is_refused_by_name():
    with pytest.raises(ValueError, match="integrator.*'rk45'"):
        unicycle_step(np.zeros(3), 1.0, 0.0, method="rk45")


@pytest.mark.parametrize("name,kw", [("r", dict(r=0.0)), ("L", dict(L=-1.0)), ("r", dict(r=np.nan))])
def test_diffdrive_bad_parameters_name_the_parameter(name, kw):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        DiffDrive(**kw)
