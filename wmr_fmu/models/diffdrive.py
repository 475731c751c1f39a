"""Differential drive (docs/models.md §2, §9).

Parameters: wheel radius r [m], wheel separation L [m]. Inputs: wheel angular
speeds omega_L, omega_R [rad/s]. Reference point: axle midpoint. Body frame
x forward, y left.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from ._base import TwistDrive


class DiffDrive(TwistDrive):
    inputs = ("omega_L", "omega_R")

    def __init__(self, r=0.05, L=0.3):
        self.r = _checks.positive("r", r)
        self.L = _checks.positive("L", L)

    def forward(self, omega_L, omega_R):
        """Internal kinematics: (v [m/s], omega [rad/s]) from wheel speeds [rad/s]."""
        omega_L = np.asarray(omega_L, dtype=float)
        omega_R = np.asarray(omega_R, dtype=float)
        return self.r * (omega_L + omega_R) / 2.0, self.r * (omega_R - omega_L) / self.L

    def inverse(self, v, omega):
        """Wheel speeds (omega_L, omega_R) [rad/s] for body speeds v [m/s], omega [rad/s]."""
        v = np.asarray(v, dtype=float)
        omega = np.asarray(omega, dtype=float)
        half = omega * self.L / 2.0
        return (v - half) / self.r, (v + half) / self.r

    def twist(self, omega_L, omega_R):
        v, w = self.forward(omega_L, omega_R)
        return v, np.zeros_like(v), w

    @staticmethod
    def icr_radius(v_L, v_R, L):
        """Signed ICR radius [m] from wheel ground speeds; ±inf when driving straight."""
        v_L, v_R = np.asarray(v_L, dtype=float), np.asarray(v_R, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (L / 2.0) * (v_R + v_L) / (v_R - v_L)

    @staticmethod
    def S(q):
        """Admissible velocities q' = S(q)[v, omega], shape (..., 3, 2)."""
        phi = np.asarray(q, dtype=float)[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return np.stack([np.stack([c, z], -1), np.stack([s, z], -1), np.stack([z, o], -1)], -2)

    @staticmethod
    def A(q):
        """Constraint rows A(q) q' = 0 (no lateral slip), shape (..., 1, 3)."""
        phi = np.asarray(q, dtype=float)[..., 2]
        return np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], -1)[..., None, :]
