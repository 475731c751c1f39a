"""Wheel odometry fused with a yaw-rate gyro: an EKF over (x, y, phi, b_g) (docs/models.md §4, §11).

The translation of each step comes from the wheels (the drive's odometry, its slip model
``k``); the rotation from the gyro, ``dphi = (omega_g - b_g) dt``. The gyro's white noise
(``noise_density`` [rad/s/sqrt(Hz)]: heading variance ``noise_density**2 dt`` per step) and its
bias random walk (``bias_walk`` [rad/s/sqrt(s)]) enter the prediction. In ``mode="fused"`` the
wheels' heading change of the step is then a measurement of the bias,
``z = omega_g dt - dphi_wheels = b_g dt + noise`` with the wheels' slip variance plus the
gyro's; its correction reaches the heading through the covariance (as robot_localization
fuses a gyro with wheel odometry). ``mode="gyro"``: heading from the gyro alone, bias held.
The gyro noise of a step enters the prediction and the bias measurement alike; the filter
treats the two as independent (an approximation of the order of one step's gyro noise).

``window`` [s] > 0 accumulates the bias measurement over that long before applying it once,
``z = sum(omega_g dt) - sum(dphi_wheels) = b_g T + noise``, with the encoder quantisation of
its two ends (each wheel's travel ±half a count: variance (2 pi r / cpr)² / 6 per wheel) added
to the summed slip and gyro variances. Coarse encoders need it: per step, a step without a
count change has near-zero slip variance and reads as "not turning", which biases b_g by the
true yaw rate; over a window the quantisation is one count, however long the window.
"""

from __future__ import annotations


import numpy as np

from . import _checks
from .integrate import body_step
from .odometry import EncoderOdometry, step_jacobians

MODES = ("fused", "gyro")


class GyroOdometry:
    """One robot's pose from wheel encoders (any ``EncoderOdometry``) and a yaw-rate gyro.

    ``pose`` (3,) [m, m, rad], ``bias`` [rad/s], ``P`` (4, 4) covariance of (x, y, phi, b_g)."""

    def __init__(self, odometry: EncoderOdometry, noise_density: float, bias_walk: float = 0.0,
                 bias0: float = 0.0, bias_sigma0: float = 0.01, mode: str = "fused", window: float = 0.0):
        if not isinstance(odometry, EncoderOdometry):
            raise ValueError(f"odometry must be a wmr_fmu.models.odometry estimator, got {type(odometry).__name__}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.odo, self.mode = odometry, mode
        self.noise_density = _checks.nonnegative("noise_density", noise_density)
        self.bias_walk = _checks.nonnegative("bias_walk", bias_walk)
        self.bias0 = float(_checks.finite("bias0", bias0))
        self.bias_sigma0 = _checks.nonnegative("bias_sigma0", bias_sigma0)
        self.window = _checks.nonnegative("window", window)
        self._q_var = (odometry.r * 2.0 * np.pi / odometry.cpr) ** 2 / 6.0  # [m²] per wheel, two window ends
        self.pose = self.P = self.bias = None
        self._acc = (0.0, 0.0, 0.0)  # window: (z [rad], T [s], R [rad²]) so far

    def reset(self, counts, pose=None):
        """Latch the counts; start at ``pose`` (default 0) with the bias prior."""
        self.odo.reset(counts, pose)
        if self.odo.pose.shape != (3,):
            raise ValueError(f"GyroOdometry estimates one robot: counts must have shape ({self.odo.n_wheels},)")
        self.pose = self.odo.pose.copy()
        self.bias = self.bias0
        self.P = np.diag([0.0, 0.0, 0.0, self.bias_sigma0 ** 2])
        self._acc = (0.0, 0.0, 0.0)
        return self.pose

    def update(self, counts, gyro_rate: float, dt: float, gap=None, **aux):
        """Advance by the encoder increments and the gyro's rate [rad/s] over the step dt [s].

        gap [s] (default dt): time since the previous reading; with ``max_wheel_speed`` set, a gap
        the counters cannot span inflates the wheels' slip variance as ``EncoderOdometry.update``
        does (``wrap_ambiguous``, ``distance_uncertain``)."""
        odo = self.odo
        if self.pose is None:
            return self.reset(counts)
        dt = _checks.positive("dt", dt)
        w_g = float(_checks.finite("gyro_rate", gyro_rate))
        aux = odo._aux(aux)
        ds = odo._wheel_travel(odo._counts(counts))
        dx, dy, dphi_w = (float(v) for v in odo._body(ds, **aux))
        B = odo._wheel_jacobian(ds.shape, aux)  # d(dx, dy, dphi)/d ds
        Qs = odo.k * np.abs(ds) + odo._gap_variance(ds.shape, dt if gap is None else gap)

        dphi = (w_g - self.bias) * dt
        F_q, F_d = step_jacobians(self.pose, dx, dy, dphi, odo.method)
        F = np.eye(4)
        F[:3, :3] = F_q
        F[:3, 3] = -dt * F_d[:, 2]
        G = F_d[:, :2] @ B[:2, :]  # wheel slip -> pose, through the translation only
        Q = np.zeros((4, 4))
        Q[:3, :3] = (G * Qs) @ G.T + self.noise_density ** 2 * dt * np.outer(F_d[:, 2], F_d[:, 2])
        Q[3, 3] = self.bias_walk ** 2 * dt
        self.pose = body_step(self.pose, dx, dy, dphi, odo.method)
        self.P = F @ self.P @ F.T + Q

        if self.mode == "fused":
            z = w_g * dt - dphi_w
            T = dt
            R = float(B[2] @ (Qs * B[2])) + self.noise_density ** 2 * dt
            if self.window > 0:
                z, T, R = (a + b for a, b in zip(self._acc, (z, dt, R)))
                self._acc = (z, T, R)
                if T >= self.window:
                    R += float(B[2] @ (self._q_var * B[2]))
                    self._acc = (0.0, 0.0, 0.0)
                else:
                    R = -1.0  # not yet: no measurement this step
            H = np.array([0.0, 0.0, 0.0, T])
            S = float(H @ self.P @ H) + R
            if R >= 0 and S > 0:
                K = self.P @ H / S
                innov = z - self.bias * T
                self.pose = self.pose + K[:3] * innov
                self.bias = self.bias + float(K[3]) * innov
                IKH = np.eye(4) - np.outer(K, H)
                self.P = IKH @ self.P @ IKH.T + R * np.outer(K, K)
        self.P = 0.5 * (self.P + self.P.T)
        odo.pose = self.pose.copy()
        self.v, self.omega = dx / dt, w_g - self.bias
        return self.pose

    # the wheel odometry's geometry and bookkeeping (r, cpr, bits, wheels, aux, distance, ...)
    v = omega = None

    def __getattr__(self, name):
        if name.startswith("__") or name == "odo":
            raise AttributeError(name)
        return getattr(self.odo, name)

    @property
    def max_wheel_speed(self):
        """[rad/s] per wheel: enables the wheels' outage check (``EncoderOdometry``)."""
        return self.odo.max_wheel_speed

    @max_wheel_speed.setter
    def max_wheel_speed(self, value):
        self.odo.max_wheel_speed = value
