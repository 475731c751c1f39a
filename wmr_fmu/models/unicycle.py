"""Synchronous drive as the unicycle (docs/models.md §2, §8).

All wheels are steered and driven together, so the inputs are the body speeds
themselves: v [m/s] along the heading and omega [rad/s]. Also the home of the
unicycle-form S(q), A(q) shared by every drive that reduces to (v, omega).
"""

from __future__ import annotations

import numpy as np

from ._base import TwistDrive


def unicycle_S(q):
    """Admissible velocities q' = S(q)[v, omega] of the unicycle, shape (..., 3, 2)."""
    phi = np.asarray(q, dtype=float)[..., 2]
    c, s = np.cos(phi), np.sin(phi)
    z, o = np.zeros_like(phi), np.ones_like(phi)
    return np.stack([np.stack([c, z], -1), np.stack([s, z], -1), np.stack([z, o], -1)], -2)


def unicycle_A(q):
    """No-lateral-slip row [-sin phi, cos phi, 0] as A(q), shape (..., 1, 3)."""
    phi = np.asarray(q, dtype=float)[..., 2]
    return np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], -1)[..., None, :]


class Unicycle(TwistDrive):
    """Synchronous drive: inputs v [m/s] (forward), omega [rad/s] (yaw rate)."""

    inputs = ("v", "omega")

    def forward(self, v, omega):
        """Body speeds (v, omega) from the inputs: the identity for this drive."""
        return np.asarray(v, dtype=float), np.asarray(omega, dtype=float)

    def inverse(self, v, omega):
        """Inputs (v, omega) for body speeds (v, omega): the identity for this drive."""
        return np.asarray(v, dtype=float), np.asarray(omega, dtype=float)

    def twist(self, v, omega):
        v, omega = np.broadcast_arrays(*self.forward(v, omega))
        return v, np.zeros_like(v), omega

    S = staticmethod(unicycle_S)
    A = staticmethod(unicycle_A)
