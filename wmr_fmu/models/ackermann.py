"""Ackermann-steered car (docs/models.md §7).

Wheelbase d [m], track l [m], rear-wheel radius r [m] (front wheels r_f, default r),
virtual (mean) steering angle alpha [rad], positive turns left, saturated to
±alpha_max. Reference point: rear-axle midpoint, speed v [m/s]. Every formula is
written with tan(alpha) instead of R = d/tan(alpha), so alpha = 0 (straight) is
finite and exact.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from ._base import TwistDrive
from .bicycle import check_alpha_max
from .unicycle import unicycle_A, unicycle_S


class Ackermann(TwistDrive):
    """Car: inputs v [m/s] (rear-axle midpoint), alpha [rad] (mean steering angle)."""

    inputs = ("v", "alpha")

    def __init__(self, d=2.5, l=1.5, r=0.3, alpha_max=0.6, r_f=None):
        self.d = _checks.positive("d", d)
        self.l = _checks.positive("l", l)
        self.r = _checks.positive("r", r)
        self.r_f = self.r if r_f is None else _checks.positive("r_f", r_f)
        self.alpha_max = check_alpha_max(alpha_max)

    def saturate(self, alpha):
        """alpha clipped to [-alpha_max, alpha_max]."""
        return np.clip(np.asarray(alpha, dtype=float), -self.alpha_max, self.alpha_max)

    def steering_angles(self, alpha):
        """(alpha_L, alpha_R) [rad] of the front wheels for mean angle alpha (saturated).

        Turning left the left wheel is inner, arctan(d/(R - l/2)); turning right both
        angles are negative and the right wheel is inner. alpha = 0 gives (0, 0).
        """
        t = np.tan(self.saturate(alpha))
        dt = self.d * t
        return np.arctan2(dt, self.d - self.l * t / 2.0), np.arctan2(dt, self.d + self.l * t / 2.0)

    def forward(self, v, alpha):
        """(v [m/s], omega [rad/s]) = (v, v tan(alpha)/d), alpha saturated."""
        v = np.asarray(v, dtype=float)
        return v, v * np.tan(self.saturate(alpha)) / self.d

    def inverse(self, v, omega):
        """(v, alpha) for body speeds (v, omega); alpha saturates at ±alpha_max.

        A curvature tighter than tan(alpha_max)/d (including v = 0, omega != 0) cannot be
        driven: alpha is then ±alpha_max.
        """
        v, omega = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(omega, dtype=float))
        sgn = np.where(v < 0, -1.0, 1.0)
        return v.copy(), self.saturate(np.arctan2(sgn * self.d * omega, np.abs(v)))

    def twist(self, v, alpha):
        v, w = np.broadcast_arrays(*self.forward(v, alpha))
        return v, np.zeros_like(v), w

    def wheel_speeds(self, v, alpha):
        """(omega_RL, omega_RR, omega_FL, omega_FR) [rad/s] for speed v and mean angle alpha.

        Rear: ground speeds v ∓ omega l/2 (= omega(R ∓ l/2)); front: the speed of each
        steered wheel centre, sign(v) sqrt((v ∓ omega l/2)² + (omega d)²)
        (= omega sqrt((R ∓ l/2)² + d²)).
        """
        v, w = np.broadcast_arrays(*self.forward(v, alpha))
        half = w * self.l / 2.0
        sgn = np.sign(v)
        wd = w * self.d
        return ((v - half) / self.r, (v + half) / self.r,
                sgn * np.hypot(v - half, wd) / self.r_f, sgn * np.hypot(v + half, wd) / self.r_f)

    S = staticmethod(unicycle_S)
    A = staticmethod(unicycle_A)
