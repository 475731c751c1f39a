"""The one-robot fast paths give the vectorised path's numbers.

A model fed one robot (counts (n_wheels,), state (n_state,)) takes a path with
plain floats and Python integers; the same model fed a batch of one (a leading
axis of length 1) takes the numpy path. Both run the same equation code, so
they must agree to 1e-12 on random inputs, across integrators, counter wraps
and drives; bad input must raise the same errors on both.
"""

import math
import zlib

import numpy as np
import pytest

from wmr_fmu.models import dynamics as dyn
from wmr_fmu.models.integrate import METHODS, body_step, sinc, sinc_and_derivative
from wmr_fmu.models.odometry import (AckermannOdometry, BicycleOdometry, DiffDriveOdometry,
                                     MecanumOdometry, OmniOdometry, TrackedOdometry,
                                     TricycleOdometry, step_jacobians, wrap_delta)

TOL = dict(rtol=1e-12, atol=1e-12)

ESTIMATORS = {
    "diffdrive": lambda bits, m: DiffDriveOdometry(0.05, 0.3, 1024, bits, method=m, k=2e-4),
    "tracked": lambda bits, m: TrackedOdometry(0.1, 0.5, 1000, bits, chi=1.5, x_v=0.05, method=m),
    "bicycle-front": lambda bits, m: BicycleOdometry(1.2, 0.3, 1000, bits, drive="front", method=m),
    "bicycle-rear": lambda bits, m: BicycleOdometry(1.2, 0.3, 1000, bits, drive="rear", alpha_max=0.5,
                                                    method=m),
    "tricycle-steered": lambda bits, m: TricycleOdometry(1.0, 0.6, 0.2, 1000, bits, r_s=0.25, method=m),
    "tricycle-rear": lambda bits, m: TricycleOdometry(1.0, 0.6, 0.2, 1000, bits, encoders="rear", method=m),
    "ackermann": lambda bits, m: AckermannOdometry(2.5, 1.5, 0.3, 1000, bits, method=m),
    "ackermann-encoders": lambda bits, m: AckermannOdometry(2.5, 1.5, 0.3, 1000, bits, heading="encoders",
                                                            method=m),
    "mecanum": lambda bits, m: MecanumOdometry(0.05, 0.2, 0.15, 1000, bits, method=m),
    "omni3": lambda bits, m: OmniOdometry(0.04, 0.2, 1000, bits, theta_0=0.3, method=m),
    "omni4": lambda bits, m: OmniOdometry(0.04, 0.2, 1000, bits, n=4, method=m),
}


def _readings(rng, n_wheels, bits, steps):
    """Raw counter readings (steps, n_wheels) of a ``bits`` counter that wraps several times."""
    lim = min(1 << (bits - 1), 400)
    inc = rng.integers(-lim // 2, lim, size=(steps, n_wheels))  # drifts forward: wraps a 12-bit counter
    start = rng.integers(0, 1 << min(bits, 62), size=n_wheels)
    return [[(int(s) + int(c)) % (1 << bits) for s, c in zip(start, row)]
            for row in np.cumsum(inc, axis=0)]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bits", [4, 12, 64])
@pytest.mark.parametrize("name", ESTIMATORS)
def test_one_robot_odometry_equals_the_batch_of_one(name, bits, method):
    rng = np.random.default_rng(zlib.crc32(f"{name} {bits} {method}".encode()))
    one, batch = ESTIMATORS[name](bits, method), ESTIMATORS[name](bits, method)
    wraps = 0
    readings = _readings(rng, one.n_wheels, bits, 80)
    for k, counts in enumerate(readings):
        aux = {a: float(rng.uniform(-0.8, 0.8)) for a in one.aux}
        dt = float(rng.uniform(0.001, 0.1))
        p1 = one.update(np.array(counts, dtype=np.uint64), dt=dt, **aux)
        pb = batch.update(np.array([counts], dtype=np.uint64), dt=dt, **{a: np.array([v]) for a, v in aux.items()})
        np.testing.assert_allclose(p1, pb[0], **TOL)
        np.testing.assert_allclose(one.P, batch.P[0], **TOL)
        np.testing.assert_array_equal(one.total_counts, batch.total_counts[0])
        np.testing.assert_allclose(one.path_length, batch.path_length[0], **TOL)
        if k:
            np.testing.assert_allclose([one.v, one.v_y, one.omega],
                                       [batch.v[0], batch.v_y[0], batch.omega[0]], **TOL)
            wraps += sum(abs(a - b) > (1 << (bits - 1)) for a, b in zip(counts, readings[k - 1]))
    if bits < 64:
        assert wraps > 0  # the readings did cross the counter's wrap
    # the exact integer docs/models.md §4 formula over the whole run
    total = [sum(((b - a + (1 << (bits - 1))) % (1 << bits)) - (1 << (bits - 1))
                 for a, b in zip(col[:-1], col[1:])) for col in zip(*readings)]
    assert one.total_counts.tolist() == total


@pytest.mark.parametrize("bits", [2, 7, 16, 33, 63, 64])
def test_python_int_wrap_equals_numpy_wrap_delta(bits):
    rng = np.random.default_rng(bits)
    odo = DiffDriveOdometry(0.05, 0.3, 1024, bits)
    n = [int(x) for x in rng.integers(0, 2 ** 63, 200, dtype=np.int64) * 2 + 1]
    n = [x % (1 << bits) for x in n] + [0, (1 << bits) - 1, 1 << (bits - 1)]
    odo.update([n[0], n[1]])
    for a, b in zip(n[2::2], n[3::2]):
        prev = odo._last.copy()
        before = odo.total_counts.copy()
        odo.update([a, b])
        np.testing.assert_array_equal(odo.total_counts - before, wrap_delta(np.array([a, b], dtype=np.uint64),
                                                                          prev, bits))


@pytest.mark.parametrize("method", METHODS)
def test_scalar_jacobians_and_body_step_equal_the_array_path(method):
    rng = np.random.default_rng(3)
    for _ in range(300):
        q = rng.normal(0, 3, 3)
        dx, dy = rng.normal(0, 0.2, 2)
        dphi = float(rng.choice([0.0, 1e-9, -3e-3, 0.009, 0.011, rng.normal(0, 1.5)]))
        Fq, Fd = step_jacobians(q, float(dx), float(dy), dphi, method)
        Fqb, Fdb = step_jacobians(q[None], np.array([dx]), np.array([dy]), np.array([dphi]), method)
        np.testing.assert_allclose(Fq, Fqb[0], **TOL)
        np.testing.assert_allclose(Fd, Fdb[0], **TOL)
        np.testing.assert_allclose(body_step(q, float(dx), float(dy), dphi, method),
                                   body_step(q[None], np.array([dx]), np.array([dy]), np.array([dphi]),
                                             method)[0], **TOL)


def test_scalar_sinc_and_derivative_equal_the_array_path_on_both_sides_of_the_series_switch():
    for a in [0.0, 1e-12, -5e-3, 0.00999999, 0.01, -0.0100001, 0.7, -2.5, 40.0]:
        s, d = sinc_and_derivative(a)
        sa, da = sinc_and_derivative(np.array([a]))
        assert isinstance(s, float) and isinstance(d, float)
        np.testing.assert_allclose([s, d], [sa[0], da[0]], rtol=1e-15, atol=1e-17)
        assert sinc(a) == s
        assert s == pytest.approx(math.sin(a) / a if a else 1.0, rel=1e-15)


@pytest.mark.parametrize("counts,match", [
    ([1.5, 2], "counts must be whole counter values"),
    ([np.nan, 2], "counts must be finite"),
    ([True, False], "counts must be integer counter values"),
    ([1, 2, 3], r"counts must have shape \(\.\.\., 2\)"),
])
def test_one_robot_bad_counts_give_the_same_errors(counts, match):
    odo = DiffDriveOdometry(0.05, 0.3, 1024, 16)
    odo.update([0, 0])
    with pytest.raises(ValueError, match=match):
        odo.update(counts)
    with pytest.raises(ValueError, match="^dt must be > 0, got -0.1"):
        odo.update([1, 2], dt=-0.1)
    with pytest.raises(ValueError, match="^dt must be finite, got inf"):
        odo.update([1, 2], dt=float("inf"))
    with pytest.raises(ValueError, match="^alpha must be finite"):
        BicycleOdometry(1.2, 0.3, 1000, 12).update([0], alpha=float("nan"))


# ---------------------------------------------------------------- dynamics
DYNAMICS = {
    "diffdrive": lambda n: dyn.DiffDriveDynamics(8.0, 0.4, 0.05, 0.3, I_w=0.002, c_roll=0.5, n_sub=n or 4),
    "diffdrive-lossless": lambda n: dyn.DiffDriveDynamics(3.0, 0.1, 0.1, 0.5, n_sub=n or 1),
    "unicycle": lambda n: dyn.UnicycleDynamics(5.0, 0.3, c_v=0.7, c_omega=0.05, n_sub=n or 4),
    "tracked-auto": lambda n: dyn.TrackedDynamics(60.0, 4.0, 0.12, 0.6, 0.8),
    "tracked": lambda n: dyn.TrackedDynamics(60.0, 4.0, 0.12, 0.6, 0.8, mu=0.6, v_eps=0.2, n_sub=n or 3),
}


@pytest.mark.parametrize("n_sub", [None, 1, 7])
@pytest.mark.parametrize("name", DYNAMICS)
def test_one_robot_dynamics_step_equals_the_batch_of_one(name, n_sub):
    model = DYNAMICS[name](n_sub)
    rng = np.random.default_rng(zlib.crc32(f"{name} {n_sub}".encode()))
    for _ in range(25):
        x = rng.normal(0, 1.5, model.n_state)
        u = [float(a) for a in rng.normal(0, 2.0, len(model.inputs))]
        T = float(rng.uniform(1e-3, 0.05))
        one = model.step(x, *u, T=T)
        batch = model.step(x[None], *(np.array([a]) for a in u), T=T)
        assert one.shape == (model.n_state,)
        np.testing.assert_allclose(one, batch[0], **TOL)
        # and as the notes write x' = [S nu; nu'] through the array rhs, the step's first stage
        k1 = model.rhs(x[None], *(np.array([a]) for a in u))[0]
        np.testing.assert_allclose(np.array(model._rates(x.tolist(), u, dyn.FLOAT_MATH)), k1, **TOL)
    # integer inputs and numpy scalars take the same path and give the same numbers
    x = rng.normal(0, 1.0, model.n_state)
    np.testing.assert_allclose(model.step(x, *(np.float64(2) for _ in model.inputs), T=0.01),
                               model.step(x[None], *([2] for _ in model.inputs), T=0.01)[0], **TOL)
    np.testing.assert_allclose(model.step(x, *(2 for _ in model.inputs), T=0.01),
                               model.step(x[None], *([2] for _ in model.inputs), T=0.01)[0], **TOL)


BICYCLES = [dict(drive=d, steering=st, a=a, J_s=js) for d in ("rear", "front") for st in ("angle", "rate")
            for a, js in ((0.0, 0.0), (0.4, 0.08))]


@pytest.mark.parametrize("kw", BICYCLES, ids=lambda kw: "-".join(map(str, kw.values())))
def test_one_robot_bicycle_step_equals_the_batch_of_one(kw):
    model = dyn.BicycleDynamics(m=150.0, J=20.0, d=1.1, r=0.3, alpha_max=0.6, n_sub=3, **kw)
    rng = np.random.default_rng(zlib.crc32(repr(kw).encode()))
    at_limit = 0
    for _ in range(60):
        x = rng.normal(0, 1.0, 5)
        x[3] = rng.choice([rng.uniform(-0.6, 0.6), 0.6, -0.6])  # on the steering stops too
        tau, u2 = float(rng.normal(0, 20.0)), float(rng.normal(0, 1.0))
        T = float(rng.uniform(1e-3, 0.05))
        one = model.step(x, tau, u2, T)
        batch = model.step(x[None], np.array([tau]), np.array([u2]), T)
        np.testing.assert_allclose(one, batch[0], **TOL)
        at_limit += abs(x[3]) == 0.6 and x[3] * u2 > 0
    assert at_limit > 0  # an outward steering rate at the stop was held at zero in both paths


def test_one_robot_dynamics_bad_input_gives_the_same_errors():
    dd = DYNAMICS["diffdrive"](None)
    x = np.zeros(7)
    for call, match in [
        (lambda: dd.step(x, 1.0, T=0.01), "DiffDriveDynamics takes inputs tau_L, tau_R, got 1 values"),
        (lambda: dd.step(np.zeros(6), 1.0, 1.0, T=0.01), r"state must have shape \(\.\.\., 7\)"),
        (lambda: dd.step(x, 1.0, 1.0, T=0.0), "^T must be > 0"),
        (lambda: dd.step(x, 1.0, 1.0, T=float("nan")), "^T must be finite"),
        (lambda: dd.step(x, "a", 1.0, T=0.01), "could not convert string to float"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()


def test_batch_parameters_keep_the_array_path():
    dd = dyn.DiffDriveDynamics(np.array([8.0, 9.0]), 0.4, 0.05, 0.3, c_roll=0.5)
    out = dd.step(np.zeros(7), 1.0, 2.0, T=0.01)
    assert out.shape == (2, 7)
    for i, m in enumerate((8.0, 9.0)):
        np.testing.assert_allclose(out[i], dyn.DiffDriveDynamics(m, 0.4, 0.05, 0.3, c_roll=0.5)
                                   .step(np.zeros(7), 1.0, 2.0, T=0.01), **TOL)
