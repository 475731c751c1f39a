"""UMBmark on a simulated differential drive with known E_d and E_b (Borenstein & Feng 1996)."""

import math

import numpy as np
import pytest

from wmr_fmu.models import umbmark as u

L, R0, B0 = 4.0, 0.05, 0.3


def actual(E_d, E_b):
    """A robot whose wheel diameters have ratio E_d (mean R0) and whose separation is E_b·B0."""
    return R0 * 2 / (E_d + 1), R0 * 2 * E_d / (E_d + 1), B0 * E_b


def runs(odo, act, n=5, slip=0.0, seed=0):
    rng = np.random.default_rng(seed)
    return ([u.drive_square("cw", L, odo, act, slip=slip, rng=rng)[:2] for _ in range(n)],
            [u.drive_square("ccw", L, odo, act, slip=slip, rng=rng)[:2] for _ in range(n)])


def test_first_order_error_signatures_are_the_papers():
    # type A alone (wheelbase): both x errors -2 L alpha; type B alone: x_cw = -x_ccw = -2 L beta
    alpha = (math.pi / 2) * (1 - 1 / 1.001)
    cw, ccw = runs((R0, R0, B0), actual(1.0, 1.001), n=1)
    np.testing.assert_allclose([cw[0][0], ccw[0][0]], [-2 * L * alpha] * 2, rtol=5e-3)
    np.testing.assert_allclose([cw[0][1], ccw[0][1]], [-2 * L * alpha, 2 * L * alpha], rtol=5e-3)
    E_d = 1.0005
    a = actual(E_d, 1.0)
    beta = L * (a[1] - a[0]) / R0 / B0  # heading gain per straight leg
    cw, ccw = runs((R0, R0, B0), a, n=1)
    np.testing.assert_allclose([cw[0][0], ccw[0][0]], [-2 * L * beta, 2 * L * beta], rtol=2e-2)


@pytest.mark.parametrize("E_d, E_b", [(1.001, 1.01), (0.999, 0.99), (0.9985, 0.985)])
def test_corrections_recover_the_errors_and_cut_the_measure_tenfold(E_d, E_b):
    odo, act = (R0, R0, B0), actual(E_d, E_b)
    cw, ccw = runs(odo, act, slip=0.001, seed=1)
    res = u.umbmark(cw, ccw, L, B0)
    # first order (the paper's formulas): E_d, E_b are off by second-order terms of the errors
    assert abs(res.E_d - E_d) < 0.12 * abs(E_d - 1), (res.E_d, E_d)
    assert abs(res.E_b - E_b) < 0.05 * abs(E_b - 1), (res.E_b, E_b)
    corrected = res.corrected(*odo)
    cw2, ccw2 = runs(corrected, act, slip=0.001, seed=2)
    after = u.umbmark(cw2, ccw2, L, B0)
    ratio = res.e_max / after.e_max
    assert ratio >= 10, (res.e_max, after.e_max)
    # the corrected geometry is the actual one (radius ratio and separation)
    assert abs(corrected[1] / corrected[0] - act[1] / act[0]) < 0.25 * abs(E_d - 1)
    assert abs(corrected[2] - act[2]) < 0.06 * abs(act[2] - B0)


def test_square_path_closes_and_has_the_side():
    t, v, w, q = u.square_path(4.0, "ccw", v=0.4, omega=0.8, dt=0.01)
    np.testing.assert_allclose(q[-1], [0, 0, 2 * math.pi], atol=1e-9)
    assert abs(np.sum(v[:-1]) * 0.01 - 16.0) < 1e-9
    np.testing.assert_allclose(q[np.argmax(np.abs(np.diff(q[:, 2])) > 0)][:2], [4.0, 0.0], atol=1e-9)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="cw_errors must be finite"):
        u.umbmark([[np.nan, 0.0]], [[0.0, 0.0]], 4.0, 0.3)
    with pytest.raises(ValueError, match="direction"):
        u.square_legs(4.0, "left")
