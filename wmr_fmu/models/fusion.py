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
from . import odometry as _odometry
from .odometry import _METHOD, EncoderOdometry, _chord_step

MODES = ("fused", "gyro")
_TRIU = np.triu_indices(4)
_SYM4 = np.zeros((4, 4), dtype=np.int64)
_SYM4[_TRIU] = _SYM4.T[_TRIU] = np.arange(10)


def _gyro_step(st, dx, dy, dphi_w, w_g, dt, B, Q, method, fused, nd2, bw2, window, qvar):
    """One step of the EKF in scalar float arithmetic, for ``GyroOdometry.update`` and ``run`` alike
    (the operations of ``wmr_gyro_run`` in odometry_kernel.c, so ``run`` gives the same numbers
    compiled or not).

    st: [x, y, phi, b, P upper triangle (p00 p01 p02 p03 p11 p12 p13 p22 p23 p33), window sums z T R];
    B: 3 rows of n_wheels; Q: per-wheel variances [m²]. Returns the new st. The products of F, P
    and the Joseph form are written out for the sparse F = [[F_q, -dt F_d[:, 2]], [0, 1]] and
    K H = K (0, 0, 0, T), upper triangle only (P stays exactly symmetric)."""
    x, y, phi, bias, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, az, aT, aR = st
    dphi = (w_g - bias) * dt
    s, gx, gy, a, b, f00, f01, f02, f10, f11, f12 = _chord_step(phi, dphi, dx, dy, method)
    e0, e1, e2 = -dt * f02, -dt * f12, -dt
    m00 = p00 + a * p02 + e0 * p03
    m01 = p01 + a * p12 + e0 * p13
    m02 = p02 + a * p22 + e0 * p23
    m03 = p03 + a * p23 + e0 * p33
    m11 = p11 + b * p12 + e1 * p13
    m12 = p12 + b * p22 + e1 * p23
    m13 = p13 + b * p23 + e1 * p33
    m22 = p22 + e2 * p23
    m23 = p23 + e2 * p33
    s00 = s01 = s11 = 0.0
    for b0, b1, q in zip(B[0], B[1], Q):
        g0 = f00 * b0 + f01 * b1
        g1 = f10 * b0 + f11 * b1
        s00 = s00 + g0 * g0 * q
        s01 = s01 + g0 * g1 * q
        s11 = s11 + g1 * g1 * q
    qn = nd2 * dt
    p00 = (m00 + a * m02 + e0 * m03) + s00 + qn * (f02 * f02)
    p01 = (m01 + b * m02 + e1 * m03) + s01 + qn * (f02 * f12)
    p02 = (m02 + e2 * m03) + qn * f02
    p03 = m03
    p11 = (m11 + b * m12 + e1 * m13) + s11 + qn * (f12 * f12)
    p12 = (m12 + e2 * m13) + qn * f12
    p13 = m13
    p22 = (m22 + e2 * m23) + qn
    p23 = m23
    p33 = p33 + bw2 * dt
    x = x + s * gx
    y = y + s * gy
    phi = phi + dphi
    if fused:
        z = w_g * dt - dphi_w
        T = dt
        r = 0.0
        for b2, q in zip(B[2], Q):
            r = r + b2 * (q * b2)
        R = r + qn
        if window > 0:
            az, aT, aR = az + z, aT + dt, aR + R
            z, T, R = az, aT, aR
            if T >= window:
                r = 0.0
                for b2 in B[2]:
                    r = r + b2 * (qvar * b2)
                R = R + r
                az = aT = aR = 0.0
            else:
                R = -1.0
        S = T * p33 * T + R
        if R >= 0 and S > 0:
            k0, k1, k2, k3 = p03 * T / S, p13 * T / S, p23 * T / S, p33 * T / S
            innov = z - bias * T
            x = x + k0 * innov
            y = y + k1 * innov
            phi = phi + k2 * innov
            bias = bias + k3 * innov
            u0, u1, u2, u3 = k0 * T, k1 * T, k2 * T, k3 * T
            c03, c13, c23, c33 = p03 - u0 * p33, p13 - u1 * p33, p23 - u2 * p33, p33 - u3 * p33
            r0, r1, r2, r3 = R * k0, R * k1, R * k2, R * k3
            p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = (
                (p00 - u0 * p03) - u0 * c03 + r0 * k0, (p01 - u0 * p13) - u1 * c03 + r0 * k1,
                (p02 - u0 * p23) - u2 * c03 + r0 * k2, c03 - u3 * c03 + r0 * k3,
                (p11 - u1 * p13) - u1 * c13 + r1 * k1, (p12 - u1 * p23) - u2 * c13 + r1 * k2,
                c13 - u3 * c13 + r1 * k3, (p22 - u2 * p23) - u2 * c23 + r2 * k2,
                c23 - u3 * c23 + r2 * k3, c33 - u3 * c33 + r3 * k3)
    return [x, y, phi, bias, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, az, aT, aR]


def _full4(P10):
    """(..., 10) upper triangles to (..., 4, 4) symmetric matrices."""
    return np.asarray(P10, dtype=float)[..., _SYM4]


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
        does (``wrap_ambiguous``, ``distance_uncertain``). The EKF step is ``_gyro_step`` (that of
        ``run`` too: the same numbers, bit for bit)."""
        odo = self.odo
        if self.pose is None:
            return self.reset(counts)
        dt = _checks.positive("dt", dt)
        w_g = float(_checks.finite("gyro_rate", gyro_rate))
        aux = odo._aux(aux)
        ds = odo._wheel_travel(odo._counts(counts))
        dx, dy, dphi_w = (float(v) for v in odo._body(ds, **aux))
        B = odo._const_B(aux) if not odo.aux else odo._wheel_jacobian(ds.shape, aux)  # d(dx, dy, dphi)/d ds
        Qs = odo._slip_q(ds, dt if gap is None else gap)
        st = [*(float(v) for v in self.pose), float(self.bias), *self.P[_TRIU].tolist(), *self._acc]
        st = _gyro_step(st, dx, dy, dphi_w, w_g, dt, B.tolist(), Qs.tolist(), odo.method, self.mode == "fused",
                        self.noise_density ** 2, self.bias_walk ** 2, self.window, self._q_var)
        self.pose, self.bias, self.P = np.array(st[:3]), st[3], _full4(st[4:14])
        self._acc = tuple(st[14:])
        odo.pose = self.pose.copy()
        self.v, self.omega = dx / dt, w_g - self.bias
        return self.pose

    def run(self, counts, gyro_rate, dt, gap=None, **aux):
        """``update`` over a series of n samples at once; returns (poses (n, 3), P (n, 4, 4)).

        counts: (n, n_wheels) raw readings; gyro_rate [rad/s], dt [s], gap [s] (NaN: dt): (n,) per
        sample, as n ``update(counts[k], gyro_rate[k], dt[k], gap[k], **aux_k)`` calls (if not yet
        latched, row 0 latches: ``reset``). The pose, bias and covariance recurrence is
        ``_gyro_step`` as in ``update`` (compiled: ``wmr_gyro_run``, the same numbers), the wheel
        steps ``EncoderOdometry`` 's series form: bit-equal to the n ``update`` calls. ``self.steps``: the
        series' dx, dy [m], omega [rad/s] (gyro rate minus the bias after each step), bias, total_counts."""
        odo = self.odo
        a = np.asarray(counts)
        m = odo.n_wheels
        if a.ndim != 2 or a.shape[1] != m:
            raise ValueError(f"counts must have shape (n, {m}) = [{', '.join(odo.wheels)}], got shape {a.shape}")
        n = a.shape[0]
        w_g = np.broadcast_to(np.asarray(gyro_rate, dtype=float), (n,))
        dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
        gap = np.full(n, np.nan) if gap is None else np.broadcast_to(np.asarray(gap, dtype=float), (n,))
        aux = {k: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for k, v in odo._aux(aux).items()}
        poses, P = np.zeros((n, 3)), np.zeros((n, 10))
        i0 = 0
        if n and self.pose is None:
            self.reset(a[0])
            poses[0] = self.pose
            P[0] = self.P[_TRIU]
            i0 = 1
        empty = {"dx": np.zeros(0), "dy": np.zeros(0), "omega": np.zeros(0), "bias": np.zeros(0),
                 "total_counts": np.zeros((0, m), dtype=np.int64)}
        if n <= i0:
            self.steps = empty
            return poses, _full4(P)
        for name, v, ok in (("dt", dt[i0:], dt[i0:] > 0), ("gyro_rate", w_g[i0:], np.isfinite(w_g[i0:]))):
            bad = np.flatnonzero(~(ok & np.isfinite(v)))
            if bad.size:
                raise ValueError(f"{name} must be {'positive' if name == 'dt' else 'finite'}, "
                                 f"got {float(v[bad[0]])!r} at sample {i0 + int(bad[0])}")
        if odo._last.shape != (m,):
            raise ValueError(f"run is for one robot: the estimator is latched with shape {odo._last.shape}")
        dx, dy, dphi_w, B, b_step, Q, tc = odo._series_steps(a[i0:], dt[i0:], gap[i0:],
                                                             {k: v[i0:] for k, v in aux.items()})
        d = np.ascontiguousarray(np.stack([dx, dy, dphi_w, w_g[i0:], dt[i0:]], -1))
        st = np.array([*self.pose, self.bias, *self.P[_TRIU], *self._acc], dtype=float)
        out = np.zeros((n - i0, 14))
        self._run_series(d, B, b_step, Q, st, out)
        poses[i0:], P[i0:] = out[:, :3], out[:, 4:]
        self.pose, self.bias, self.P = st[:3].copy(), float(st[3]), _full4(st[4:14])
        self._acc = tuple(float(v) for v in st[14:])
        odo.pose = self.pose.copy()
        omega = w_g[i0:] - out[:, 3]
        self.v, self.omega = float(dx[-1]) / float(dt[-1]), float(omega[-1])
        self.steps = {"dx": dx, "dy": dy, "omega": omega, "bias": out[:, 3].copy(), "total_counts": tc}
        return poses, _full4(P)

    def _run_series(self, d, B, b_step, Q, st, out):
        """``_gyro_step`` over the rows of d (dx, dy, dphi_wheels, omega_g, dt): compiled when a C
        compiler is there, else in a Python loop (the same numbers). st is updated in place."""
        n, m = d.shape[0], Q.shape[1]
        method, fused = self.odo.method, self.mode == "fused"
        nd2, bw2 = self.noise_density ** 2, self.bias_walk ** 2
        lib = _odometry._kernel_lib() if n > 8 else None
        if lib is not None:
            lib.wmr_gyro_run(n, m, _METHOD[method], int(fused), nd2, bw2, self.window, self._q_var,
                             st.ctypes.data, d.ctypes.data, B.ctypes.data, b_step, Q.ctypes.data, out.ctypes.data)
            return
        s = st.tolist()
        Bl = B.reshape(-1, 3, m).tolist() if b_step else [B.tolist()]
        for k, (dk, qk) in enumerate(zip(d.tolist(), Q.tolist())):
            s = _gyro_step(s, dk[0], dk[1], dk[2], dk[3], dk[4], Bl[k if b_step else 0], qk, method, fused,
                           nd2, bw2, self.window, self._q_var)
            out[k] = s[:14]
        st[:] = s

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
