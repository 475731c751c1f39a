"""Omnidirectional drives: Mecanum (4 wheels) and omni (n wheels) (docs/models.md §8).

Body twist (v_x, v_y, omega): v_x forward, v_y left [m/s], omega [rad/s];
reference point the geometric centre. Wheel speeds omega_* [rad/s], wheel radius r.
No velocity constraint: S(q) is the body→global rotation and A(q) has no rows.
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from ._base import TwistDrive, rotation


def _free_S(q):
    """q' = S(q)[v_x, v_y, omega]: the body→global rotation, shape (..., 3, 3)."""
    return np.swapaxes(rotation(np.asarray(q, dtype=float)[..., 2]), -1, -2)


def _free_A(q):
    """No constraint rows, shape (..., 0, 3)."""
    return np.zeros(np.shape(q)[:-1] + (0, 3))


class Mecanum(TwistDrive):
    """Mecanum platform, 45° rollers in X layout, wheels FL, FR, RL, RR.

    r [m] wheel radius, l_x [m] half wheelbase, l_y [m] half track, k = l_x + l_y.
    """

    inputs = ("omega_FL", "omega_FR", "omega_RL", "omega_RR")

    def __init__(self, r=0.05, l_x=0.2, l_y=0.15):
        self.r = _checks.positive("r", r)
        self.l_x = _checks.positive("l_x", l_x)
        self.l_y = _checks.positive("l_y", l_y)
        self.k = self.l_x + self.l_y

    def forward(self, omega_FL, omega_FR, omega_RL, omega_RR):
        """Body twist (v_x, v_y, omega) from the four wheel speeds [rad/s]."""
        fl, fr, rl, rr = (np.asarray(w, dtype=float) for w in (omega_FL, omega_FR, omega_RL, omega_RR))
        q = self.r / 4.0
        return (q * (fl + fr + rl + rr), q * (-fl + fr + rl - rr),
                q / self.k * (-fl + fr - rl + rr))

    def inverse(self, v_x, v_y, omega):
        """Wheel speeds (omega_FL, omega_FR, omega_RL, omega_RR) [rad/s] for a body twist."""
        v_x, v_y, omega = (np.asarray(a, dtype=float) for a in (v_x, v_y, omega))
        kw = self.k * omega
        return ((v_x - v_y - kw) / self.r, (v_x + v_y + kw) / self.r,
                (v_x + v_y - kw) / self.r, (v_x - v_y + kw) / self.r)

    def twist(self, *omega):
        return np.broadcast_arrays(*self.forward(*omega))

    S = staticmethod(_free_S)
    A = staticmethod(_free_A)


class Omni(TwistDrive):
    """n omni wheels (90° rollers) at angles theta_i = theta_0 + 2 pi i/n on radius R_b.

    r [m] wheel radius, R_b [m] wheel distance from the centre, theta_0 [rad] angle of
    wheel 0 from the body x axis, n >= 3. Input: one array omega of shape (..., n).
    """

    inputs = ("omega",)

    def __init__(self, r=0.05, R_b=0.2, theta_0=0.0, n=3):
        self.r = _checks.positive("r", r)
        self.R_b = _checks.positive("R_b", R_b)
        self.theta_0 = _checks.finite("theta_0", theta_0)
        self.n = _checks.integer("n", n, lo=3)
        self.theta = np.asarray(self.theta_0)[..., None] + 2.0 * math.pi * np.arange(self.n) / self.n
        r_ = np.asarray(self.r)[..., None]
        rb = np.broadcast_to(np.asarray(self.R_b)[..., None], self.theta.shape)
        # inverse kinematics matrix (..., n, 3): row i = [-sin theta_i, cos theta_i, R_b]/r
        self.J = np.stack([-np.sin(self.theta), np.cos(self.theta), rb], -1) / r_[..., None]
        self.J_pinv = np.linalg.pinv(self.J)

    def forward(self, omega):
        """Body twist (v_x, v_y, omega_z): least-squares fit (pseudo-inverse) to n wheel speeds."""
        omega = np.asarray(omega, dtype=float)
        if omega.shape[-1:] != (self.n,):
            raise ValueError(f"omega must have shape (..., {self.n}), got {omega.shape}")
        t = np.einsum("...ij,...j->...i", self.J_pinv, omega)
        return t[..., 0], t[..., 1], t[..., 2]

    def inverse(self, v_x, v_y, omega):
        """Wheel speeds [rad/s], array (..., n), for a body twist."""
        t = np.stack(np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (v_x, v_y, omega))), -1)
        return np.einsum("...ij,...j->...i", self.J, t)

    def twist(self, omega):
        return np.broadcast_arrays(*self.forward(omega))

    S = staticmethod(_free_S)
    A = staticmethod(_free_A)
