"""Wheel-speed PI controller with output limits and anti-windup (discrete time).

Gains K_p [V s/rad], K_i [V/rad], output limits u_min < u_max [V]. State
[z], the integral part of the output (shape (..., 1)). With e = omega_ref − omega_meas
sampled at the start of a step:

    u = clip(K_p e + z, u_min, u_max)                 (``outputs``, held over the step)
    z⁺ = clip(z + K_i T e, u_min, u_max)  unless frozen  (``step``)

Anti-windup by conditional integration (clamping): the integrator is frozen
while the unclipped output K_p e + z is beyond a limit and e would push it
further out; z itself never leaves [u_min, u_max].

Overshoot bound (what the tests check). For a first-order plant sampled with
zero-order hold, omega⁺ = a omega + (1 − a) K_dc u, a = exp(−T/tau_p), the
gains of ``pole_zero`` put the PI zero on the plant pole, so in the linear
range the loop is exactly first order, omega_k − omega_ref ∝ p^k with
0 <= p < 1: no overshoot. After a saturated start the clamped integrator
enters the linear range below its final value, so the response still
approaches the set-point from below: overshoot <= 0 (round-off aside). With
a motor inductance (second-order plant, tau_e = L_a/R_a, gains from the
L_a → 0 model ``DCMotor.speed_model``) the overshoot of a step stays below
1 % of the step for tau_e <= tau_cl/5, tau_cl = −T/ln p the closed-loop time constant.
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks


class WheelSpeedPI:
    inputs = ("omega_ref", "omega_meas")
    state_names = ("z",)

    def __init__(self, K_p, K_i, u_min, u_max):
        self.K_p = _checks.nonnegative("K_p", K_p)
        self.K_i = _checks.nonnegative("K_i", K_i)
        self.u_min = _checks.finite("u_min", u_min)
        self.u_max = _checks.finite("u_max", u_max)
        if np.any(np.asarray(self.u_min) >= np.asarray(self.u_max)):
            raise ValueError(f"u_min must be < u_max, got u_min={u_min!r}, u_max={u_max!r}")

    @classmethod
    def pole_zero(cls, K_dc, tau_p, T, p, u_min, u_max):
        """Gains for the sampled first-order plant (K_dc, tau_p) at step T [s] that cancel
        the plant pole and place the closed-loop pole at p in [0, 1):
        K_p = (1 − p)/((1 − a) K_dc), K_i = K_p (1 − a)/T, a = exp(−T/tau_p)."""
        K_dc = _checks.positive("K_dc", K_dc)
        tau_p = _checks.positive("tau_p", tau_p)
        T = _checks.positive("T", T)
        p = _checks.in_range("p", p, 0.0, 1.0, hi_open=True)
        one_a = -math.expm1(-T / tau_p)
        K_p = (1.0 - p) / (one_a * K_dc)
        return cls(K_p, K_p * one_a / T, u_min, u_max)

    def _z(self, z):
        z = np.asarray(z, dtype=float)
        if z.shape[-1:] != (1,):
            raise ValueError(f"state z must have shape (..., 1), got {z.shape}")
        return z[..., 0]

    def _unclipped(self, z, omega_ref, omega_meas):
        e = np.asarray(omega_ref, dtype=float) - np.asarray(omega_meas, dtype=float)
        return e, self.K_p * e + z

    def outputs(self, z, omega_ref, omega_meas):
        """Control output u [V] for the step (held), from the state before the step."""
        _, u = self._unclipped(self._z(z), omega_ref, omega_meas)
        return np.clip(u, self.u_min, self.u_max)

    def step(self, z, omega_ref, omega_meas, T):
        """Integrator state after the step, shape (..., 1)."""
        T = _checks.positive("T", T)
        z = self._z(z)
        e, u = self._unclipped(z, omega_ref, omega_meas)
        frozen = ((u > self.u_max) & (e > 0)) | ((u < self.u_min) & (e < 0))
        z_new = np.where(frozen, z, np.clip(z + self.K_i * T * e, self.u_min, self.u_max))
        return z_new[..., None]
