"""Discretisation of planar rigid-body motion (docs/models.md §3).

Every drive reduces, over one step with inputs held, to a body-frame
displacement (dx, dy, dphi): forward [m], lateral (left) [m], heading [rad].
``body_step`` applies it to the pose q = [x, y, phi] with one of

- ``euler``: rotate the displacement by phi;
- ``rk2``: rotate it by the midpoint heading phi + dphi/2;
- ``exact``: the SE(2) exponential, which is the midpoint rotation scaled by
  sinc(dphi/2). It is exact for any dphi, including 0, with no branch.

For dy = 0 these are the notes' unicycle formulas. Arrays broadcast: q has
shape (..., 3) and the displacements shape (...).
"""

from __future__ import annotations

import math

import numpy as np

METHODS = ("euler", "rk2", "exact")

_SERIES = 1e-2  # |a| below which sin(a)/a uses 1 - a²/6 + a⁴/120 (truncation < 2e-16)


def _sinc_series(a):
    a2 = a * a
    return 1.0 - a2 / 6.0 + a2 * a2 / 120.0


def _dsinc_series(a):
    return -a / 3.0 + a * a * a / 30.0


def sinc(a):
    """sin(a)/a, unnormalised, accurate to machine precision at and near 0."""
    if isinstance(a, float):
        return _sinc_series(a) if abs(a) < _SERIES else math.sin(a) / a
    a = np.asarray(a, dtype=float)
    small = np.abs(a) < _SERIES
    safe = np.where(small, 1.0, a)
    return np.where(small, _sinc_series(a), np.sin(safe) / safe)


def sinc_and_derivative(a):
    """sin(a)/a and its derivative (cos a − sinc a)/a, both with the series of ``sinc`` near 0."""
    if isinstance(a, float):
        s = sinc(a)
        return s, _dsinc_series(a) if abs(a) < _SERIES else (math.cos(a) - s) / a
    a = np.asarray(a, dtype=float)
    small = np.abs(a) < _SERIES
    safe = np.where(small, 1.0, a)
    s = sinc(a)
    return s, np.where(small, _dsinc_series(a), (np.cos(safe) - s) / safe)


def check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"integrator must be one of {', '.join(METHODS)}, got {method!r}")
    return method


def _apply(x, y, phi, dx, dy, dphi, method, xp):
    if method == "euler":
        ang, scale = phi, 1.0
    elif method == "rk2":
        ang, scale = phi + 0.5 * dphi, 1.0
    else:
        ang, scale = phi + 0.5 * dphi, sinc(0.5 * dphi)
    c, s = xp.cos(ang), xp.sin(ang)
    return x + scale * (c * dx - s * dy), y + scale * (s * dx + c * dy), phi + dphi


def body_step(q, dx, dy, dphi, method: str = "exact"):
    """Pose after a body-frame displacement (dx, dy, dphi) taken from pose q."""
    check_method(method)
    q = np.asarray(q, dtype=float)
    if q.shape == (3,) and all(type(d) is float or np.ndim(d) == 0 for d in (dx, dy, dphi)):
        return np.array(_apply(float(q[0]), float(q[1]), float(q[2]),
                               float(dx), float(dy), float(dphi), method, math))
    dx, dy, dphi = (np.asarray(d, dtype=float) for d in (dx, dy, dphi))
    out = _apply(q[..., 0], q[..., 1], q[..., 2], dx, dy, dphi, method, np)
    return np.stack(np.broadcast_arrays(*out), -1)


def unicycle_step(q, ds, dphi, method: str = "exact"):
    """Pose after travelling ds [m] along the heading while turning dphi [rad]."""
    return body_step(q, ds, 0.0, dphi, method)


def rk4(f, x, T, n_sub: int = 1):
    """Fixed-step RK4 over [0, T] in n_sub equal sub-steps; f(x) -> dx/dt, x of shape (..., n)."""
    if int(n_sub) != n_sub or n_sub < 1:
        raise ValueError(f"n_sub must be an integer >= 1, got {n_sub!r}")
    x = np.asarray(x, dtype=float)
    h = np.asarray(T, dtype=float)[..., None] / n_sub
    for _ in range(int(n_sub)):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def wrap_angle(phi):
    """Heading wrapped to [-pi, pi) for display; models never wrap internally."""
    return (np.asarray(phi) + np.pi) % (2.0 * np.pi) - np.pi
