"""Shared shape of a kinematic drive whose body twist is constant over a step."""

from __future__ import annotations

import numpy as np

from .integrate import body_step


def rotation(phi):
    """Global→body rotation R(phi) of docs/models.md §1, shape (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    z, o = np.zeros_like(phi), np.ones_like(phi)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)


class TwistDrive:
    """A drive whose inputs map to a body twist (v_x, v_y, omega) held over a step.

    Subclasses define ``inputs`` (names, in order) and ``twist(*u)``; this class
    gives the pose rate and the step. q has shape (..., 3) = [x, y, phi].
    """

    inputs: tuple[str, ...] = ()
    n_q = 3

    def twist(self, *u):
        """Body-frame velocity (v_x [m/s], v_y [m/s], omega [rad/s]) from the inputs."""
        raise NotImplementedError

    def qdot(self, q, *u):
        """External kinematics: [x', y', phi'] in the global frame, shape (..., 3)."""
        vx, vy, w = np.broadcast_arrays(*map(np.asarray, self.twist(*u)))
        phi = np.asarray(q, dtype=float)[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        return np.stack(np.broadcast_arrays(c * vx - s * vy, s * vx + c * vy, w), -1)

    def step(self, q, *u, T, method: str = "exact"):
        """Pose after T [s] with inputs u held (zero-order hold)."""
        vx, vy, w = self.twist(*u)
        return body_step(q, np.multiply(vx, T), np.multiply(vy, T), np.multiply(w, T), method)
