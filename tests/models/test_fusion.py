"""Wheel odometry + gyro EKF (wmr_fmu.models.fusion) on a synthetic differential-drive robot
whose left wheel slips while it accelerates and whose gyro is biased and noisy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_fmu.models.fusion import GyroOdometry
from wmr_fmu.models.odometry import DiffDriveOdometry

R, L, CPR = 0.1, 0.5, 4096
DT, T = 0.02, 40.0
BIAS, SIGMA = 0.004, 0.002  # gyro bias [rad/s], noise density [rad/s/sqrt(Hz)]


def drive(seed=3, slip_share=0.10):
    """(counts (n, 2), gyro (n,), true poses (n, 3)): 2 s accelerations with ``slip_share`` left-wheel slip."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T + DT / 2, DT)
    phase = (t % 10.0)
    v = np.where(phase < 2.0, phase, np.where(phase < 8.0, 2.0, 2.0 - (phase - 8.0)))  # m/s
    w = 0.3 * np.sin(2 * math.pi * t / 20.0)  # rad/s
    vl, vr = v - w * L / 2, v + w * L / 2  # ground speeds of the wheel contacts
    slip = np.where(phase < 2.0, slip_share, 0.0)  # the left wheel spins faster than the ground moves
    wl, wr = vl / (1 - slip) / R, vr / R
    wheel = np.column_stack([wl, wr])  # step k -> k + 1 turns the wheels by wheel[k] DT
    th = np.vstack([np.zeros(2), np.cumsum(wheel[:-1] * DT, axis=0)])
    counts = np.floor(CPR * th / (2 * math.pi)).astype(np.int64)
    # true pose: exact integration of the ground twist over each step (constant over the step)
    q = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        vk, wk, ph = 0.5 * (vl[k - 1] + vr[k - 1]), w[k - 1], q[k - 1, 2]
        if abs(wk) < 1e-12:
            q[k] = q[k - 1] + [vk * DT * math.cos(ph), vk * DT * math.sin(ph), 0.0]
        else:
            q[k] = q[k - 1] + [vk / wk * (math.sin(ph + wk * DT) - math.sin(ph)),
                               -vk / wk * (math.cos(ph + wk * DT) - math.cos(ph)), wk * DT]
    gyro = w + BIAS + rng.normal(0, SIGMA / math.sqrt(DT), len(t))
    return counts, gyro, q


def run(est, counts, gyro):
    poses = [est.reset(counts[0]).copy()]
    for k in range(1, len(counts)):
        if isinstance(est, GyroOdometry):
            poses.append(est.update(counts[k], gyro[k - 1], DT).copy())
        else:
            poses.append(est.update(counts[k], DT).copy())
    return np.array(poses)


def test_fusion_beats_wheel_only_heading_by_five_times():
    counts, gyro, q = drive()
    wheel = run(DiffDriveOdometry(R, L, CPR, 32, k=1e-4), counts, gyro)
    fused = run(GyroOdometry(DiffDriveOdometry(R, L, CPR, 32, k=0.01), SIGMA, 1e-4, mode="fused"), counts, gyro)
    gyro_only = run(GyroOdometry(DiffDriveOdometry(R, L, CPR, 32, k=1e-4), SIGMA, mode="gyro"), counts, gyro)
    rms = {n: float(np.sqrt(np.mean((p[:, 2] - q[:, 2]) ** 2))) for n, p in
           (("wheel", wheel), ("fused", fused), ("gyro", gyro_only))}
    assert rms["wheel"] > 0.05  # the slip really corrupts the wheel heading
    assert rms["wheel"] >= 5 * rms["fused"], rms
    assert rms["wheel"] >= 5 * rms["gyro"], rms  # heading from the gyro alone: the documented mode
    pos = float(np.sqrt(np.mean(np.sum((fused[:, :2] - q[:, :2]) ** 2, axis=1))))
    pos_w = float(np.sqrt(np.mean(np.sum((wheel[:, :2] - q[:, :2]) ** 2, axis=1))))
    assert pos < pos_w


def test_without_slip_the_bias_is_learned_and_fusion_beats_the_gyro_alone():
    counts, gyro, q = drive(seed=11, slip_share=0.0)
    est = GyroOdometry(DiffDriveOdometry(R, L, CPR, 32, k=1e-3), SIGMA, 1e-4)
    fused = run(est, counts, gyro)
    gyro_only = run(GyroOdometry(DiffDriveOdometry(R, L, CPR, 32, k=1e-3), SIGMA, mode="gyro"), counts, gyro)
    assert est.bias == pytest.approx(BIAS, abs=3 * math.sqrt(est.P[3, 3]))
    assert np.allclose(est.P, est.P.T) and np.all(np.linalg.eigvalsh(est.P) >= -1e-15)
    err = {n: float(np.sqrt(np.mean((p[:, 2] - q[:, 2]) ** 2))) for n, p in (("fused", fused), ("gyro", gyro_only))}
    assert err["gyro"] >= 5 * err["fused"], err  # the uncorrected bias drifts BIAS * T = 0.16 rad


def test_without_slip_bias_or_noise_fusion_equals_the_wheel_odometry():
    t = np.arange(0, 5.0 + DT / 2, DT)
    th = np.column_stack([3.0 * t, 3.6 * t])
    counts = np.floor(CPR * th / (2 * math.pi)).astype(np.int64)
    w_wheels = np.diff(counts, axis=0) * 2 * math.pi / CPR * R / L @ np.array([-1.0, 1.0]) / DT
    wheel = run(DiffDriveOdometry(R, L, CPR, 32, k=0.0), counts, None)
    fused = run(GyroOdometry(DiffDriveOdometry(R, L, CPR, 32, k=0.0), 0.0, mode="gyro"), counts,
                np.append(w_wheels, 0.0))
    np.testing.assert_allclose(fused, wheel, atol=1e-12)


def test_bad_parameters_name_the_parameter():
    with pytest.raises(ValueError, match="mode must be one of fused, gyro"):
        GyroOdometry(DiffDriveOdometry(R, L, CPR, 16), 0.01, mode="kalman")
    with pytest.raises(ValueError, match="noise_density"):
        GyroOdometry(DiffDriveOdometry(R, L, CPR, 16), -1.0)
    est = GyroOdometry(DiffDriveOdometry(R, L, CPR, 16), 0.01)
    est.reset([0, 0])
    with pytest.raises(ValueError, match="gyro_rate"):
        est.update([1, 1], float("nan"), 0.01)


def test_a_window_removes_the_bias_coarse_encoders_put_into_the_per_step_measurement():
    """32 counts per revolution at 50 Hz on a steady arc: most steps see no count change, which
    the per-step measurement reads as "not turning" (slip variance ~0): the bias estimate is
    pulled towards bias + yaw rate. Over a 1 s window the quantisation is one count."""
    cpr, w, v, n = 32, 0.2, 0.5, 3000
    rng = np.random.default_rng(7)
    t = np.arange(n) * DT
    th = np.column_stack([(v - w * L / 2) / R * t, (v + w * L / 2) / R * t])
    counts = np.floor(cpr * th / (2 * math.pi)).astype(np.int64)
    gyro = w + BIAS + rng.normal(0, SIGMA / math.sqrt(DT), n)
    est = {win: GyroOdometry(DiffDriveOdometry(R, L, cpr, 16, k=1e-5), SIGMA, 1e-5, window=win) for win in (0.0, 1.0)}
    for e in est.values():
        run(e, counts, gyro)
    assert abs(est[0.0].bias - BIAS) > 2 * BIAS
    assert abs(est[1.0].bias - BIAS) < 0.2 * BIAS
    with pytest.raises(ValueError, match="window"):
        GyroOdometry(DiffDriveOdometry(R, L, cpr, 16), SIGMA, window=-1.0)
