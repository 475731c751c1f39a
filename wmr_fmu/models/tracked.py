"""Tracked (skid-steer) vehicle with slip (docs/models.md §8).

Sprocket radius r [m] (track speed V = r omega), track gauge B [m]. Slip is
described by the instantaneous centres of rotation of the left and right tracks at
lateral positions y_l > 0 > y_r [m] and of the vehicle at longitudinal x_v [m]
(body frame, reference point the geometric centre). Give either the terrain factor
chi >= 1 (y_l = -y_r = chi B/2; chi = 1 is the differential drive) or y_l and y_r.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from ._base import TwistDrive


class Tracked(TwistDrive):
    """Skid-steer: inputs omega_L, omega_R [rad/s] (sprocket speeds)."""

    inputs = ("omega_L", "omega_R")

    def __init__(self, r=0.1, B=0.5, chi=1.0, x_v=0.0, y_l=None, y_r=None):
        self.r = _checks.positive("r", r)
        self.B = _checks.positive("B", B)
        self.x_v = _checks.finite("x_v", x_v)
        if (y_l is None) != (y_r is None):
            raise ValueError(f"give both y_l and y_r or neither, got y_l={y_l!r}, y_r={y_r!r}")
        if y_l is None:
            self.chi = _checks.in_range("chi", chi, 1.0, np.inf)
            self.y_l = self.chi * self.B / 2.0
            self.y_r = -self.y_l
        else:
            if np.any(np.asarray(chi) != 1.0):
                raise ValueError(f"give either chi or y_l and y_r, got chi={chi!r} with y_l, y_r")
            self.y_l = _checks.positive("y_l", y_l)
            self.y_r = _checks.finite("y_r", y_r)
            if np.any(np.asarray(self.y_r) >= 0):
                raise ValueError(f"y_r must be < 0 (right track ICR, right of the centre), got {y_r!r}")
            self.chi = (self.y_l - self.y_r) / self.B

    def forward(self, omega_L, omega_R):
        """Body twist (v_x, v_y, omega): omega = (V_R - V_L)/(y_l - y_r),
        v_x = (V_R y_l - V_L y_r)/(y_l - y_r), v_y = -x_v omega."""
        V_L = self.r * np.asarray(omega_L, dtype=float)
        V_R = self.r * np.asarray(omega_R, dtype=float)
        span = self.y_l - self.y_r
        w = (V_R - V_L) / span
        return (V_R * self.y_l - V_L * self.y_r) / span, -self.x_v * w, w

    def inverse(self, v_x, omega):
        """Sprocket speeds (omega_L, omega_R) [rad/s]: V_L = v_x - omega y_l, V_R = v_x - omega y_r."""
        v_x = np.asarray(v_x, dtype=float)
        omega = np.asarray(omega, dtype=float)
        return (v_x - omega * self.y_l) / self.r, (v_x - omega * self.y_r) / self.r

    def twist(self, omega_L, omega_R):
        return np.broadcast_arrays(*self.forward(omega_L, omega_R))

    def S(self, q):
        """q' = S(q)[v_x, omega], with v_y = -x_v omega, shape (..., 3, 2)."""
        phi = np.asarray(q, dtype=float)[..., 2]
        phi, x_v = np.broadcast_arrays(phi, self.x_v)
        c, s = np.cos(phi), np.sin(phi)
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return np.stack([np.stack([c, x_v * s], -1), np.stack([s, -x_v * c], -1),
                         np.stack([z, o], -1)], -2)

    def A(self, q):
        """Lateral-slip constraint -sin(phi) x' + cos(phi) y' + x_v phi' = 0, shape (..., 1, 3)."""
        phi = np.asarray(q, dtype=float)[..., 2]
        phi, x_v = np.broadcast_arrays(phi, self.x_v)
        return np.stack([-np.sin(phi), np.cos(phi), x_v], -1)[..., None, :]
