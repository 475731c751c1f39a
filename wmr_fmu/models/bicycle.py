"""Bicycle and tricycle kinematics (docs/models.md §6, §9).

d [m] is the distance from the rear axle (the reference point) to the steered
wheel, alpha [rad] the steering angle (positive turns left). q = [x, y, phi].

- ``BicycleFront``: the steered wheel is driven at ground speed v_s [m/s];
  any alpha is allowed (alpha = ±pi/2 turns in place).
- ``BicycleRear``: the rear wheel is driven at v_r [m/s]; phi' = v_r tan(alpha)/d
  is singular at ±pi/2, so alpha is saturated to ±alpha_max, alpha_max in (0, pi/2).
- ``BicycleSteerRate``: q = [x, y, phi, alpha], inputs v (rear speed) and
  gamma = alpha' [rad/s]; alpha changes inside a step, so ``step`` takes n_sub
  fixed RK4 sub-steps. alpha is held inside ±alpha_max.
- ``Tricycle``: the bicycle plus the speeds of the two rear wheels (track l,
  radius r), front- or rear-driven.

S and A of the 3-state models: ``S(q)``/``A(q)`` are the unicycle form on
[v, omega] (alpha is an input there); ``S(q, alpha)``/``A(q, alpha)`` give the
single admissible direction per unit driving speed, shape (..., 3, 1), and the
two wheel constraints (rear wheel, steered wheel), shape (..., 2, 3).
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from ._base import TwistDrive
from .integrate import rk4
from .unicycle import unicycle_A, unicycle_S

SUB_METHODS = ("rk4", "euler")


def check_alpha_max(alpha_max):
    return _checks.in_range("alpha_max", alpha_max, 0.0, math.pi / 2, lo_open=True, hi_open=True)


def sub_step(f, x, T, n_sub, method):
    """x after T [s] of x' = f(x) in n_sub fixed sub-steps of RK4 or Euler."""
    _checks.choice("integrator", method, SUB_METHODS)
    n_sub = _checks.integer("n_sub", n_sub, lo=1)
    if method == "rk4":
        return rk4(f, x, T, n_sub)
    x = np.asarray(x, dtype=float)
    h = np.asarray(T, dtype=float)[..., None] / n_sub
    for _ in range(n_sub):
        x = x + h * f(x)
    return x


def _columns(*rows):
    """Stack equally shaped components into (..., n, 1)."""
    return np.stack(np.broadcast_arrays(*rows), -1)[..., None]


def _wheel_rows(phi, alpha, d):
    """Rear-wheel and steered-wheel no-lateral-slip rows, shape (..., 2, 3)."""
    phi, alpha, d = np.broadcast_arrays(phi, alpha, d)
    z = np.zeros_like(phi)
    a1 = np.stack([-np.sin(phi), np.cos(phi), z], -1)
    a2 = np.stack([np.sin(phi + alpha), -np.cos(phi + alpha), -d * np.cos(alpha)], -1)
    return np.stack([a1, a2], -2)


class BicycleFront(TwistDrive):
    """Front-wheel-driven bicycle: inputs v_s [m/s] (steered-wheel speed), alpha [rad]."""

    inputs = ("v_s", "alpha")

    def __init__(self, d=1.0):
        self.d = _checks.positive("d", d)

    def forward(self, v_s, alpha):
        """(v [m/s], omega [rad/s]) of the rear-axle midpoint: v_s cos(alpha), v_s sin(alpha)/d."""
        v_s = np.asarray(v_s, dtype=float)
        alpha = np.asarray(alpha, dtype=float)
        return v_s * np.cos(alpha), v_s * np.sin(alpha) / self.d

    def inverse(self, v, omega):
        """(v_s, alpha) for body speeds (v, omega); alpha in [-pi/2, pi/2], v_s has the sign of v.

        Every (v, omega) is reachable: v = 0, omega != 0 gives alpha = ±pi/2 (turn in place).
        """
        v = np.asarray(v, dtype=float)
        omega = np.asarray(omega, dtype=float)
        sgn = np.where(v < 0, -1.0, 1.0)
        return sgn * np.hypot(v, self.d * omega), np.arctan2(sgn * self.d * omega, sgn * v)

    def twist(self, v_s, alpha):
        v, w = np.broadcast_arrays(*self.forward(v_s, alpha))
        return v, np.zeros_like(v), w

    def S(self, q, alpha=None):
        """Unicycle S(q) on [v, omega], or with alpha the direction per unit v_s, (..., 3, 1)."""
        if alpha is None:
            return unicycle_S(q)
        phi = np.asarray(q, dtype=float)[..., 2]
        alpha = np.asarray(alpha, dtype=float)
        c = np.cos(alpha)
        return _columns(c * np.cos(phi), c * np.sin(phi), np.sin(alpha) / self.d)

    def A(self, q, alpha=None):
        """Rear-wheel no-slip row (..., 1, 3), or with alpha both wheels' rows (..., 2, 3)."""
        if alpha is None:
            return unicycle_A(q)
        return _wheel_rows(np.asarray(q, dtype=float)[..., 2], np.asarray(alpha, dtype=float), self.d)


class BicycleRear(TwistDrive):
    """Rear-wheel-driven bicycle: inputs v_r [m/s] (rear-wheel speed), alpha [rad].

    alpha is saturated to ±alpha_max (default 1.4 rad, must lie in (0, pi/2)), so
    a request at or past the singular ±pi/2 turns at the tightest radius
    d/tan(alpha_max), never at an infinite rate.
    """

    inputs = ("v_r", "alpha")

    def __init__(self, d=1.0, alpha_max=1.4):
        self.d = _checks.positive("d", d)
        self.alpha_max = check_alpha_max(alpha_max)

    def saturate(self, alpha):
        """alpha clipped to [-alpha_max, alpha_max]."""
        return np.clip(np.asarray(alpha, dtype=float), -self.alpha_max, self.alpha_max)

    def forward(self, v_r, alpha):
        """(v [m/s], omega [rad/s]) = (v_r, v_r tan(alpha)/d) with alpha saturated."""
        v_r = np.asarray(v_r, dtype=float)
        return v_r, v_r * np.tan(self.saturate(alpha)) / self.d

    def inverse(self, v, omega):
        """(v_r, alpha) for body speeds (v, omega); alpha saturates at ±alpha_max.

        A curvature omega/v tighter than tan(alpha_max)/d (including v = 0, omega != 0)
        cannot be driven: the returned alpha is then ±alpha_max.
        """
        v = np.asarray(v, dtype=float)
        omega = np.asarray(omega, dtype=float)
        v, omega = np.broadcast_arrays(v, omega)
        sgn = np.where(v < 0, -1.0, 1.0)
        return v.copy(), self.saturate(np.arctan2(sgn * self.d * omega, np.abs(v)))

    def twist(self, v_r, alpha):
        v, w = np.broadcast_arrays(*self.forward(v_r, alpha))
        return v, np.zeros_like(v), w

    def S(self, q, alpha=None):
        """Unicycle S(q) on [v, omega], or with alpha the direction per unit v_r, (..., 3, 1)."""
        if alpha is None:
            return unicycle_S(q)
        phi = np.asarray(q, dtype=float)[..., 2]
        return _columns(np.cos(phi), np.sin(phi), np.tan(self.saturate(alpha)) / self.d)

    def A(self, q, alpha=None):
        """Rear-wheel no-slip row (..., 1, 3), or with alpha both wheels' rows (..., 2, 3)."""
        if alpha is None:
            return unicycle_A(q)
        return _wheel_rows(np.asarray(q, dtype=float)[..., 2], self.saturate(alpha), self.d)


class BicycleSteerRate:
    """Rear-driven bicycle with the steering rate as input (docs/models.md §6, §9).

    State q = [x, y, phi, alpha], shape (..., 4); inputs v [m/s] (rear-wheel
    speed) and gamma [rad/s] (steering rate). alpha stays in ±alpha_max: at the
    limit a gamma pushing outwards is ignored.
    """

    inputs = ("v", "gamma")
    n_q = 4

    def __init__(self, d=1.0, alpha_max=1.4, n_sub=4):
        self.d = _checks.positive("d", d)
        self.alpha_max = check_alpha_max(alpha_max)
        self.n_sub = _checks.integer("n_sub", n_sub, lo=1)

    def qdot(self, q, v, gamma):
        """[x', y', phi', alpha'] = s1(q) v + s2 gamma, shape (..., 4)."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        gamma = np.asarray(gamma, dtype=float)
        phi = q[..., 2]
        alpha = np.clip(q[..., 3], -self.alpha_max, self.alpha_max)
        at_limit = ((alpha >= self.alpha_max) & (gamma > 0)) | ((alpha <= -self.alpha_max) & (gamma < 0))
        rate = np.where(at_limit, 0.0, gamma)
        return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi),
                                            v * np.tan(alpha) / self.d, rate), -1)

    def step(self, q, v, gamma, T, method: str = "rk4"):
        """State after T [s] with v, gamma held: n_sub fixed sub-steps (rk4 or euler)."""
        f = lambda x: self.qdot(x, v, gamma)
        x0 = np.broadcast_to(np.asarray(q, dtype=float), np.broadcast_shapes(
            np.shape(q), np.shape(v) + (4,), np.shape(gamma) + (4,)))
        x = sub_step(f, x0, T, self.n_sub, method)
        x[..., 3] = np.clip(x[..., 3], -self.alpha_max, self.alpha_max)
        return x

    def S(self, q):
        """[s1, s2] with s1 = [cos phi, sin phi, tan(alpha)/d, 0], s2 = [0, 0, 0, 1], (..., 4, 2)."""
        q = np.asarray(q, dtype=float)
        phi = q[..., 2]
        alpha = np.clip(q[..., 3], -self.alpha_max, self.alpha_max)
        phi, alpha, d = np.broadcast_arrays(phi, alpha, self.d)
        z, o = np.zeros_like(phi), np.ones_like(phi)
        s1 = np.stack([np.cos(phi), np.sin(phi), np.tan(alpha) / d, z], -1)
        s2 = np.stack([z, z, z, o], -1)
        return np.stack([s1, s2], -1)

    def A(self, q):
        """Rear-wheel row a1 and steered-wheel row a2 (with -d cos alpha), shape (..., 2, 4)."""
        q = np.asarray(q, dtype=float)
        rows = _wheel_rows(q[..., 2], np.clip(q[..., 3], -self.alpha_max, self.alpha_max), self.d)
        return np.concatenate([rows, np.zeros(rows.shape[:-1] + (1,))], -1)


class Tricycle(TwistDrive):
    """Tricycle: the bicycle (wheelbase d) with two rear wheels (track l, radius r).

    drive="front": inputs (v_s, alpha) as ``BicycleFront``; drive="rear": v_s is the
    rear-axle-midpoint speed and alpha saturates at ±alpha_max as ``BicycleRear``.
    """

    inputs = ("v_s", "alpha")

    def __init__(self, d=1.0, l=0.5, r=0.1, drive="front", alpha_max=1.4):
        self.drive = _checks.choice("drive", drive, ("front", "rear"))
        self.l = _checks.positive("l", l)
        self.r = _checks.positive("r", r)
        self.bicycle = BicycleFront(d) if drive == "front" else BicycleRear(d, alpha_max)
        self.d = self.bicycle.d

    def forward(self, v_s, alpha):
        """(v [m/s], omega [rad/s]) of the rear-axle midpoint."""
        return self.bicycle.forward(v_s, alpha)

    def inverse(self, v, omega):
        """(v_s, alpha) for body speeds (v, omega), as the bicycle of this drive."""
        return self.bicycle.inverse(v, omega)

    def twist(self, v_s, alpha):
        return self.bicycle.twist(v_s, alpha)

    def rear_wheel_speeds(self, v, omega):
        """(omega_RL, omega_RR) [rad/s]: ground speeds v ∓ omega l/2 over r (omega(R ∓ l/2))."""
        v = np.asarray(v, dtype=float)
        half = np.asarray(omega, dtype=float) * self.l / 2.0
        return (v - half) / self.r, (v + half) / self.r

    def S(self, q, alpha=None):
        return self.bicycle.S(q, alpha)

    def A(self, q, alpha=None):
        return self.bicycle.A(q, alpha)

    S.__doc__ = BicycleFront.S.__doc__
    A.__doc__ = BicycleFront.A.__doc__
