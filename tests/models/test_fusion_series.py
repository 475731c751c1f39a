"""GyroOdometry.run (a series at once, odometry_kernel.c wmr_gyro_run) against n calls of update.

References: the per-sample ``update`` (the live path's code and the DiffDriveGyroOdometry FMU's;
its EKF step is the scalar ``_gyro_step`` that ``run`` loops, so the two agree bit for bit), the
no-compiler Python loop of the same scalar step (bit for bit), and closed forms of the filter
(a standing robot: the bias is the information-weighted mean of the measurements; the gyro mode's
heading variance sigma0² t² + q t).
"""

import copy
import math

import numpy as np
import pytest

from wmr_fmu.models import odometry as o
from wmr_fmu.models.fusion import GyroOdometry


def estimator(kind, mode, window):
    odo = {"diff": lambda: o.DiffDriveOdometry(0.05, 0.3, 1024, 16),
           "diff-euler": lambda: o.DiffDriveOdometry(0.05, 0.3, 1024, 16, method="euler"),
           "diff-rk2": lambda: o.DiffDriveOdometry(0.05, 0.3, 1024, 16, method="rk2"),
           "ackermann": lambda: o.AckermannOdometry(2.7, 1.6, 0.32, 48, 8, k=1e-2),
           "mecanum": lambda: o.MecanumOdometry(0.05, 0.2, 0.25, 4096, 16)}[kind]()
    est = GyroOdometry(odo, noise_density=1e-3, bias_walk=1e-4, bias0=0.01, bias_sigma0=0.02, mode=mode,
                       window=window)
    est.max_wheel_speed = np.full(odo.n_wheels, 40.0)
    return est


def faulty_series(est, n, rng):
    """Counts that wrap, run backwards for a while (direction changes) and jump after an outage;
    irregular steps, a long gap (wrap ambiguous) and short ones; a biased, noisy gyro."""
    m = est.n_wheels
    steps = rng.integers(-3, 25, size=(n, m))
    steps[n // 3:n // 2] *= -1                       # reversing
    c = np.cumsum(steps, axis=0) % (1 << est.bits)
    c[n // 2 + 40:] = (c[n // 2 + 40:] + 97) % (1 << est.bits)   # the counts jump after the outage
    dt = rng.uniform(0.005, 0.03, n)
    gap = np.full(n, np.nan)
    gap[n // 2 + 40] = 300.0                         # an outage longer than the counters span
    gap[n // 4] = 0.2                                # a stale stretch the counters can span
    dt[n // 4] = 0.2
    w = 0.3 * np.sin(np.arange(n) * 0.01) + 0.01 + rng.normal(0, 0.05, n)
    aux = {"alpha": rng.uniform(-0.5, 0.5, n)} if est.aux else {}
    return c, w, dt, gap, aux


def per_sample(est, c, w, dt, gap, aux):
    out = []
    for k in range(len(c)):
        est.update(c[k], w[k], dt[k], None if np.isnan(gap[k]) else gap[k], **{a: v[k] for a, v in aux.items()})
        out.append((*est.pose, est.bias, *est.P.ravel()))
    return np.array(out)


CASES = [(k, "fused", 0.0) for k in ("diff", "diff-euler", "diff-rk2", "ackermann", "mecanum")] + \
    [("diff", "fused", 0.5), ("ackermann", "fused", 1.0), ("diff", "gyro", 0.0), ("ackermann", "gyro", 0.0)]


@pytest.mark.parametrize("kind,mode,window", CASES)
def test_run_equals_per_sample_updates(kind, mode, window, monkeypatch):
    est = estimator(kind, mode, window)
    rng = np.random.default_rng(len(kind) + int(10 * window))
    n = 1200
    c, w, dt, gap, aux = faulty_series(est, n, rng)
    compiled, python = copy.deepcopy(est), copy.deepcopy(est)
    want = per_sample(est, c, w, dt, gap, aux)
    runs = {}
    for name, twin in (("compiled", compiled), ("python", python)):
        if name == "python":
            monkeypatch.setattr(o, "_kernel_lib", lambda: None)
        # in three pieces: each continues from the state (and the window sums) the last one left
        parts = [twin.run(c[i:j], w[i:j], dt[i:j], gap[i:j], **{a: v[i:j] for a, v in aux.items()})
                 for i, j in ((0, 1), (1, 500), (500, n))]
        q = np.concatenate([p[0] for p in parts])
        P = np.concatenate([p[1] for p in parts])
        runs[name] = (q, P, twin.steps["bias"])
        assert twin.wrap_ambiguous == est.wrap_ambiguous == 1 and twin.distance_uncertain
        np.testing.assert_array_equal(twin.total_counts, est.total_counts)
        np.testing.assert_array_equal(twin.path_length, est.path_length)
        np.testing.assert_array_equal(twin.distance, est.distance)
        assert twin.v == est.v and twin.omega == est.omega
        assert twin._acc == est._acc
        if window and mode == "fused":
            assert twin._acc[1] > 0                  # a window open across the end
        np.testing.assert_array_equal(q, want[:, :3])
        np.testing.assert_array_equal(P.reshape(n, 16), want[:, 4:])
        np.testing.assert_array_equal(twin.steps["bias"], want[500:, 3])
        assert twin.bias == est.bias
        np.testing.assert_array_equal(twin.P, est.P)
        assert np.array_equal(twin.P, twin.P.T) and np.array_equal(twin.pose, twin.odo.pose)
    for a, b in zip(runs["compiled"], runs["python"]):
        np.testing.assert_array_equal(a, b)           # the C recurrence is the Python step, bit for bit
    # the run moved: forwards, backwards, and the bias moved off its prior in the fused mode
    assert np.ptp(want[:, 0]) > 0.5 and (mode == "gyro") == (est.bias == 0.01)


def test_standing_robot_bias_is_the_information_weighted_mean():
    """Wheels at rest: z_k = omega_k dt, R = q dt, H = dt, no bias walk: P_bb = 1/(1/s0² + k dt/q),
    b = P_bb (b0/s0² + sum z_k / q); the heading follows the gyro minus the running bias."""
    q, s0, b0, dt, n = 1e-4, 0.02, 0.003, 0.01, 4000
    est = GyroOdometry(o.DiffDriveOdometry(0.05, 0.3, 1024, 16, k=1e-3), math.sqrt(q), 0.0, bias0=b0,
                       bias_sigma0=s0)
    rng = np.random.default_rng(5)
    w = 0.02 + rng.normal(0, math.sqrt(q / dt), n)
    c = np.zeros((n + 1, 2), dtype=np.int64) + 777
    est.run(c[:1], 0.0, dt)
    _, P = est.run(c[1:], w, dt)
    k = np.arange(1, n + 1)
    p_bb = 1.0 / (1.0 / s0 ** 2 + k * dt / q)
    b = p_bb * (b0 / s0 ** 2 + np.cumsum(w * dt) / q)
    np.testing.assert_allclose(P[:, 3, 3], p_bb, rtol=1e-12)
    np.testing.assert_allclose(est.steps["bias"], b, rtol=1e-11)
    assert est.bias == pytest.approx(0.02, abs=3 * math.sqrt(p_bb[-1]))
    assert np.all(est.pose[:2] == 0.0)


def test_gyro_mode_heading_variance_closed_form():
    """Heading from the gyro alone, bias held at b0 with s0: phi = sum (omega - b0) dt,
    var(phi) = s0² t² + q t, cov(phi, b) = -s0² t; straight line x = sum of the wheel travel."""
    q, s0, b0, dt, n, cpr, r = 4e-6, 0.01, 0.002, 0.02, 3000, 1024, 0.05
    est = GyroOdometry(o.DiffDriveOdometry(r, 0.3, cpr, 32, k=0.0), math.sqrt(q), 0.0, bias0=b0,
                       bias_sigma0=s0, mode="gyro")
    c = np.repeat((np.arange(n + 1) * 50)[:, None], 2, axis=1)
    w = np.full(n + 1, b0)                            # the true rate 0: the heading stays 0
    poses, P = est.run(c, w, dt)
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(P[:, 2, 2], s0 ** 2 * t ** 2 + q * t, rtol=1e-12)
    np.testing.assert_allclose(P[:, 2, 3], -s0 ** 2 * t, rtol=1e-12)
    np.testing.assert_array_equal(poses[:, 2], 0.0)
    np.testing.assert_allclose(poses[:, 0], np.arange(n + 1) * 50 * 2 * math.pi * r / cpr, rtol=1e-13)
    assert np.all(P[:, 3, 3] == s0 ** 2)


def test_run_checks_its_inputs():
    est = estimator("diff", "fused", 0.0)
    with pytest.raises(ValueError, match=r"counts must have shape \(n, 2\)"):
        est.run(np.zeros((3, 3)), 0.0, 0.01)
    est.run(np.zeros((1, 2)), 0.0, 0.01)
    with pytest.raises(ValueError, match="dt must be positive, got 0.0 at sample 2"):
        est.run(np.zeros((3, 2)), 0.0, [0.01, 0.01, 0.0])
    with pytest.raises(ValueError, match="gyro_rate must be finite, got nan at sample 1"):
        est.run(np.zeros((3, 2)), [0.0, np.nan, 0.0], 0.01)
    ack = estimator("ackermann", "fused", 0.0)
    with pytest.raises(ValueError, match="alpha"):
        ack.run(np.zeros((3, 2)), 0.0, 0.01)


def test_the_compiled_recurrence_is_there_when_a_compiler_is():
    """Else the "compiled" runs above would silently be the Python loop."""
    import os
    import shutil
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no C compiler: run uses the Python step")
    lib = o._kernel_lib()
    assert lib is not None and lib.wmr_gyro_run.argtypes is not None
