"""EncoderOdometry.run (a series of samples at once) against n calls of update, bit for bit.

The reference is the per-sample ``update`` (the live path's code); ``run`` goes through the
compiled recurrence (odometry_kernel.c) or, without a compiler, the same scalar step in Python.
The closed form of a straight line checks that both are right, not only equal.
"""

import copy
import math

import numpy as np
import pytest

from wmr_fmu.models import odometry as o


def estimators():
    return [o.DiffDriveOdometry(0.05, 0.3, 4096, 16),
            o.DiffDriveOdometry(0.05, 0.3, 4096, 16, method="euler"),
            o.DiffDriveOdometry(0.05, 0.3, 4096, 16, method="rk2"),
            o.MecanumOdometry(0.05, 0.2, 0.25, 4096, 16),
            o.AckermannOdometry(2.7, 1.6, 0.32, 48, 8),
            o.AckermannOdometry(2.7, 1.6, 0.32, 48, 8, heading="encoders"),
            o.BicycleOdometry(2.7, 0.32, 48, 12),
            o.TricycleOdometry(1.2, 0.6, 0.1, 1024, 16),
            o.TrackedOdometry(0.1, 0.5, 2048, 16, chi=1.2),
            o.OmniOdometry(0.05, 0.2, 4096, 16, n=4)]


def series(est, n, rng):
    m = est.n_wheels
    c = np.cumsum(rng.integers(-40, 200, size=(n, m)), axis=0) % (1 << est.bits)
    dt = np.full(n, 0.01)
    dt[5] = np.nan                       # a sample without a time step
    gap = np.full(n, np.nan)
    gap[100] = 100.0                     # an outage longer than the counters span
    aux = {"alpha": rng.uniform(-0.5, 0.5, n)} if est.aux else {}
    return c, dt, gap, aux


def per_sample(est, c, dt, gap, aux):
    poses, Ps = [], []
    for k in range(len(c)):
        kw = {a: v[k] for a, v in aux.items()}
        p = est.update(c[k], dt=None if np.isnan(dt[k]) else dt[k], gap=None if np.isnan(gap[k]) else gap[k], **kw)
        poses.append(p.copy())
        Ps.append(est.P.copy())
    return np.array(poses), np.array(Ps)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("i", range(10))
def test_run_equals_per_sample_updates_bit_for_bit(i, compiled, monkeypatch):
    est = estimators()[i]
    est.max_wheel_speed = np.full(est.n_wheels, 40.0)
    if not compiled:
        monkeypatch.setattr(o, "_kernel_lib", lambda: None)
    rng = np.random.default_rng(i)
    c, dt, gap, aux = series(est, 1500, rng)
    twin = copy.deepcopy(est)
    want_q, want_P = per_sample(est, c, dt, gap, aux)
    # in two pieces: the second continues from the state the first left
    q1, P1 = twin.run(c[:700], dt[:700], gap[:700], **{a: v[:700] for a, v in aux.items()})
    q2, P2 = twin.run(c[700:], dt[700:], gap[700:], **{a: v[700:] for a, v in aux.items()})
    np.testing.assert_array_equal(np.concatenate([q1, q2]), want_q)
    np.testing.assert_array_equal(np.concatenate([P1, P2]), want_P)
    np.testing.assert_array_equal(twin.total_counts, est.total_counts)
    np.testing.assert_array_equal(twin.path_length, est.path_length)
    assert (twin.v, twin.omega, twin.wrap_ambiguous, twin.distance_uncertain) == \
        (est.v, est.omega, est.wrap_ambiguous, est.distance_uncertain)
    assert est.wrap_ambiguous == 1 and est.distance_uncertain


def test_run_follows_the_closed_form_straight_line():
    """Both wheels 100 counts per step: x = n·r·2π·100/cpr, y = phi = 0, P[0,0] = k·Σ|Δs|/2."""
    r, L, cpr = 0.05, 0.3, 4096
    est = o.DiffDriveOdometry(r, L, cpr, 16, k=1e-4)
    n = 2000
    c = (np.arange(n)[:, None] * 100 + np.array([0, 7])) % 65536
    q, P = est.run(c, np.full(n, 0.01))
    step = r * 2 * math.pi * 100 / cpr
    np.testing.assert_allclose(q[:, 0], np.arange(n) * step, rtol=0, atol=1e-12)
    assert np.all(q[:, 1:] == 0.0)
    # each step: var(dx) = (k|ds|/4)·2 = k·step/2 per wheel pair, accumulated along x
    np.testing.assert_allclose(P[-1, 0, 0], (n - 1) * 1e-4 * step / 2, rtol=1e-12)


def test_run_rejects_bad_input():
    est = o.DiffDriveOdometry(0.05, 0.3, 4096, 16)
    with pytest.raises(ValueError, match=r"counts must have shape \(n, 2\)"):
        est.run(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="dt must be positive"):
        est.run(np.zeros((5, 2), dtype=int), dt=np.array([0.01, 0.0, 0.01, 0.01, 0.01]))
