"""Tricycle with a trailer (docs/models.md §6).

Front-wheel-driven tractor (wheelbase d, steered-wheel speed v_s [m/s], steering
angle alpha [rad]) towing a trailer hitched e [m] behind the tractor's rear-axle
midpoint (e < 0: in front of it), trailer axle L_t [m] behind the hitch.
State q = [x, y, phi, theta_t], shape (..., 4): tractor reference pose and trailer
heading; articulation beta = phi - theta_t.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from .bicycle import BicycleFront, sub_step


class TricycleTrailer:
    """Tractor-trailer: inputs (v_s, alpha); ``step`` uses n_sub fixed RK4 sub-steps."""

    inputs = ("v_s", "alpha")
    n_q = 4

    def __init__(self, d=1.0, L_t=1.0, e=0.0, n_sub=4):
        self.tractor = BicycleFront(d)
        self.d = self.tractor.d
        self.L_t = _checks.positive("L_t", L_t)
        self.e = _checks.finite("e", e)
        self.n_sub = _checks.integer("n_sub", n_sub, lo=1)

    def forward(self, v_s, alpha):
        """Tractor (v [m/s], omega [rad/s]) from (v_s, alpha)."""
        return self.tractor.forward(v_s, alpha)

    def inverse(self, v, omega):
        """(v_s, alpha) for tractor body speeds (v, omega), as ``BicycleFront.inverse``."""
        return self.tractor.inverse(v, omega)

    @staticmethod
    def beta(q):
        """Articulation angle beta = phi - theta_t [rad]."""
        q = np.asarray(q, dtype=float)
        return q[..., 2] - q[..., 3]

    def trailer_axle(self, q):
        """Trailer axle midpoint (x_t, y_t) [m] in the global frame."""
        q = np.asarray(q, dtype=float)
        phi, th = q[..., 2], q[..., 3]
        return (q[..., 0] - self.e * np.cos(phi) - self.L_t * np.cos(th),
                q[..., 1] - self.e * np.sin(phi) - self.L_t * np.sin(th))

    def qdot(self, q, v_s, alpha):
        """[x', y', phi', theta_t'] with theta_t' = (v sin beta - e omega cos beta)/L_t, (..., 4)."""
        q = np.asarray(q, dtype=float)
        v, w = self.forward(v_s, alpha)
        phi, b = q[..., 2], self.beta(q)
        th_dot = (v * np.sin(b) - self.e * w * np.cos(b)) / self.L_t
        return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi), w, th_dot), -1)

    def step(self, q, v_s, alpha, T, method: str = "rk4"):
        """State after T [s] with v_s, alpha held: n_sub fixed sub-steps (rk4 or euler)."""
        x0 = np.broadcast_to(np.asarray(q, dtype=float), np.broadcast_shapes(
            np.shape(q), np.shape(v_s) + (4,), np.shape(alpha) + (4,)))
        return sub_step(lambda x: self.qdot(x, v_s, alpha), x0, T, self.n_sub, method)

    def S(self, q):
        """Admissible velocities on the tractor's [v, omega], shape (..., 4, 2)."""
        q = np.asarray(q, dtype=float)
        phi, b = q[..., 2], self.beta(q)
        phi, b, e, L_t = np.broadcast_arrays(phi, b, self.e, self.L_t)
        z, o = np.zeros_like(phi), np.ones_like(phi)
        s_v = np.stack([np.cos(phi), np.sin(phi), z, np.sin(b) / L_t], -1)
        s_w = np.stack([z, z, o, -e * np.cos(b) / L_t], -1)
        return np.stack([s_v, s_w], -1)

    def A(self, q):
        """No lateral slip of the tractor's rear axle and of the trailer axle, shape (..., 2, 4).

        a2 = [-sin theta_t, cos theta_t, -e cos beta, -L_t]: the trailer axle velocity
        has no component across the trailer heading.
        """
        q = np.asarray(q, dtype=float)
        phi, th = q[..., 2], q[..., 3]
        phi, th, e, L_t = np.broadcast_arrays(phi, th, self.e, self.L_t)
        z = np.zeros_like(phi)
        a1 = np.stack([-np.sin(phi), np.cos(phi), z, z], -1)
        a2 = np.stack([-np.sin(th), np.cos(th), -e * np.cos(phi - th), -L_t], -1)
        return np.stack([a1, a2], -2)
