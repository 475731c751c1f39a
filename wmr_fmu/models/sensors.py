"""Wheel encoder and gyro (MODELS.md §11, §4).

``WheelEncoder(cpr, bits, signed=True)``: count = floor(cpr·theta/(2 pi)) for
the wheel angle theta [rad], wrapped to a ``bits``-wide counter. signed=True
(default) gives two's-complement readings in [−2^(bits−1), 2^(bits−1)) (so a
32-bit counter fits an FMI Integer), signed=False gives 0..2^bits − 1. Both are
the true count modulo 2^bits, so the MODELS.md §4 increment
((n − n_prev + 2^(bits−1)) mod 2^bits) − 2^(bits−1) (``odometry.wrap_delta``)
of two readings is the true increment whenever that is below 2^(bits−1) in size.

``Gyro(bias, noise_density, quantum, seed)``: omega_meas = omega + bias + w,
w white with the given density [rad/s/√Hz] sampled at the step T, i.e.
N(0, sigma²) with sigma = noise_density/√T, then rounded to a multiple of
quantum [rad/s] (0: no quantisation). The noise comes from a numpy
Generator seeded with ``seed``: one seed gives one sequence; ``reset``
restarts it and ``state`` saves/restores the generator (seed=None draws
fresh OS entropy: not reproducible).
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks


class WheelEncoder:
    inputs = ("theta",)

    def __init__(self, cpr, bits=16, signed=True):
        self.cpr = _checks.integer("cpr", cpr, lo=1)
        self.bits = _checks.integer("bits", bits, 2, 62)
        if not isinstance(signed, (bool, np.bool_)):
            raise ValueError(f"signed must be True or False, got {signed!r}")
        self.signed = bool(signed)

    @property
    def resolution(self):
        """Wheel angle per count, 2 pi/cpr [rad]."""
        return 2.0 * math.pi / self.cpr

    @property
    def count_range(self):
        """(lowest, highest) reading."""
        if self.signed:
            return -(1 << (self.bits - 1)), (1 << (self.bits - 1)) - 1
        return 0, (1 << self.bits) - 1

    def raw_count(self, theta):
        """Unwrapped count floor(cpr·theta/(2 pi)) as int64."""
        theta = np.asarray(theta, dtype=float)
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"theta must be finite, got {theta!r}")
        c = np.floor(theta * (self.cpr / (2.0 * math.pi)))
        if np.any(np.abs(c) >= 2.0 ** 62):
            raise ValueError(f"theta too large for a count: |cpr·theta/(2 pi)| must be < 2^62, got {theta!r}")
        return c.astype(np.int64)

    def wrap(self, n):
        """An integer count wrapped to the counter (int64)."""
        n = np.asarray(n, dtype=np.int64)
        mod = np.int64(1) << np.int64(self.bits)
        if self.signed:
            half = np.int64(1) << np.int64(self.bits - 1)
            return (n + half) % mod - half
        return n % mod

    def count(self, theta):
        """The counter reading for wheel angle theta [rad] (int64, broadcast)."""
        return self.wrap(self.raw_count(theta))

    def outputs(self, theta):
        """dict count."""
        return {"count": self.count(theta)}


class Gyro:
    inputs = ("omega",)

    def __init__(self, bias=0.0, noise_density=0.0, quantum=0.0, seed=None):
        self.bias = _checks.finite("bias", bias)
        self.noise_density = _checks.nonnegative("noise_density", noise_density)
        self.quantum = _checks.nonnegative("quantum", quantum)
        if seed is not None:
            seed = _checks.integer("seed", seed, lo=0)
        self.seed = seed
        self.reset()

    def reset(self, seed=None):
        """Restart the noise sequence (from ``seed`` if given, else the constructor's seed)."""
        if seed is not None:
            self.seed = _checks.integer("seed", seed, lo=0)
        self.rng = np.random.default_rng(self.seed)

    @property
    def state(self):
        """The noise generator's state (a dict, for saving and restoring, e.g. FMI get/set state)."""
        return self.rng.bit_generator.state

    @state.setter
    def state(self, value):
        self.rng.bit_generator.state = value

    def sigma(self, T):
        """Standard deviation of one sample, noise_density/√T [rad/s]."""
        T = _checks.positive("T", T)
        return self.noise_density / np.sqrt(T)

    def measure(self, omega, T):
        """omega_meas [rad/s] for the true rate omega [rad/s] over a sample period T [s]."""
        omega = np.asarray(omega, dtype=float)
        sigma = self.sigma(T)
        noise = self.rng.standard_normal(np.broadcast_shapes(omega.shape, np.shape(sigma)))
        y = omega + self.bias + sigma * noise
        if np.any(np.asarray(self.quantum) > 0):
            q = np.asarray(self.quantum, dtype=float)
            y = np.where(q > 0, np.round(y / np.where(q > 0, q, 1.0)) * q, y)
        return y

    def outputs(self, omega, T):
        """dict omega_meas (draws one sample)."""
        return {"omega_meas": self.measure(omega, T)}
