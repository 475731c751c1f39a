"""Wheel encoder and gyro (docs/models.md §11, §4).

``WheelEncoder(cpr, bits, signed=True)``: count = floor(cpr·theta/(2 pi)) for
the wheel angle theta [rad], wrapped to a ``bits``-wide counter. signed=True
(default) gives two's-complement readings in [−2^(bits−1), 2^(bits−1)) (so a
32-bit counter fits an FMI Integer), signed=False gives 0..2^bits − 1. Both are
the true count modulo 2^bits, so the docs/models.md §4 increment
((n − n_prev + 2^(bits−1)) mod 2^bits) − 2^(bits−1) (``odometry.wrap_delta``)
of two readings is the true increment whenever that is below 2^(bits−1) in size.

Error model (all default to "no error"; then ``count`` is the reading): theta is the
angle a wheel of the *nominal* radius turns for the ground travel, the encoder wheel
turns theta_e: radius_bias b (actual radius r(1+b)) gives theta_e = theta/(1+b), so
odometry with the nominal radius under-reads the travel by 1/(1+b) and calibration
recovers r(1+b). Longitudinal slip scales each step's increment of theta by 1 + kappa,
kappa = slip_gain·|Δtheta|/h + slip_sigma·N(0, 1) (drawn per step; the wheel spins
more than the ground moves for kappa > 0). Count edges are lost: every miss_every-th
edge (a fixed pattern; 0: none) and each other edge with probability miss_prob; lost
edges accumulate. count_noise [counts] adds round(count_noise·N(0, 1)) to each reading
(not accumulating). Stateful use, as the FMU: ``reading(theta)`` is the output at the
current input, ``step(theta, h)`` commits it and draws the next step's random terms
(random misses of a step show from the next reading); ``measure_series`` runs a sampled
sequence. Seeded (``seed``) as ``Gyro``.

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

    def __init__(self, cpr, bits=16, signed=True, radius_bias=0.0, slip_sigma=0.0, slip_gain=0.0,
                 count_noise=0.0, miss_every=0, miss_prob=0.0, seed=None):
        self.cpr = _checks.integer("cpr", cpr, lo=1)
        self.bits = _checks.integer("bits", bits, 2, 62)
        if not isinstance(signed, (bool, np.bool_)):
            raise ValueError(f"signed must be True or False, got {signed!r}")
        self.signed = bool(signed)
        self.radius_bias = _checks.in_range("radius_bias", radius_bias, -0.5, 0.5)
        self.slip_sigma = _checks.nonnegative("slip_sigma", slip_sigma)
        self.slip_gain = _checks.nonnegative("slip_gain", slip_gain)
        self.count_noise = _checks.nonnegative("count_noise", count_noise)
        self.miss_every = _checks.integer("miss_every", miss_every, lo=0)
        self.miss_prob = _checks.in_range("miss_prob", miss_prob, 0.0, 1.0)
        self.seed = None if seed is None else _checks.integer("seed", seed, lo=0)
        self.reset()

    @property
    def stateful(self) -> bool:
        """True when slip, missing counts or noise make the reading depend on the history."""
        return bool(self.slip_sigma or self.slip_gain or self.count_noise or self.miss_every or self.miss_prob)

    def reset(self, seed=None):
        """Forget the history and restart the noise sequence (from ``seed`` if given)."""
        if seed is not None:
            self.seed = _checks.integer("seed", seed, lo=0)
        self.rng = np.random.default_rng(self.seed)
        # theta_prev, theta_e, h_last, kappa; n_prev, edges, lost, noise; started
        self.st = {"theta": 0.0, "theta_e": 0.0, "h": 0.0, "kappa": 0.0, "n": 0, "edges": 0, "lost": 0,
                   "noise": 0, "started": 0}

    def _ideal(self, theta_e):
        c = math.floor(theta_e * (self.cpr / (2.0 * math.pi)))
        if not abs(c) < 2.0 ** 62:
            raise ValueError(f"theta too large for a count: |cpr·theta/(2 pi)| must be < 2^62, got {theta_e!r}")
        return int(c)

    def _advance(self, theta):
        """(theta_e, ideal count, edges, lost) after moving from the committed state to theta."""
        st = self.st
        dth = theta - st["theta"]
        k = st["kappa"] + (self.slip_gain * abs(dth) / st["h"] if st["h"] > 0 else 0.0)
        theta_e = st["theta_e"] + dth * (1.0 + k) / (1.0 + self.radius_bias)
        n = self._ideal(theta_e)
        dn = n - st["n"]
        m = 0
        if self.miss_every:
            m = (st["edges"] + abs(dn)) // self.miss_every - st["edges"] // self.miss_every
        lost = st["lost"] + (m if dn > 0 else -m)
        return theta_e, n, st["edges"] + abs(dn), lost, abs(dn) - m, (1 if dn > 0 else -1)

    def reading(self, theta):
        """The counter reading (int) at wheel angle theta [rad] given the committed history."""
        theta = _checks.finite("theta", theta)
        if not self.stateful or not self.st["started"]:
            return int(self.wrap(self._ideal(theta / (1.0 + self.radius_bias))))
        _, n, _, lost, _, _ = self._advance(theta)
        return int(self.wrap(n - lost + self.st["noise"]))

    def step(self, theta, h):
        """Commit the reading at theta [rad] (the input over a step of h [s]), draw the next step's
        slip and count noise, and the random misses of the committed interval."""
        theta = _checks.finite("theta", theta)
        h = _checks.positive("h", h)
        st = self.st
        if not st["started"]:
            te = theta / (1.0 + self.radius_bias)
            st.update(theta=theta, theta_e=te, n=self._ideal(te), started=1)
        else:
            te, n, edges, lost, free, sgn = self._advance(theta)
            if self.miss_prob > 0 and free > 0:
                lost += sgn * int(self.rng.binomial(free, self.miss_prob))
            st.update(theta=theta, theta_e=te, n=n, edges=edges, lost=lost)
        st["h"] = h
        st["kappa"] = self.slip_sigma * float(self.rng.standard_normal()) if self.slip_sigma else 0.0
        st["noise"] = int(round(self.count_noise * float(self.rng.standard_normal()))) if self.count_noise else 0

    def measure_series(self, theta, T):
        """Readings (int64, len(theta)) of a sampled angle sequence theta [rad] at period T [s]:
        reading then step at each sample, as an FMU on a fixed communication step."""
        out = np.empty(len(theta), dtype=np.int64)
        for i, th in enumerate(np.asarray(theta, dtype=float)):
            out[i] = self.reading(float(th))
            self.step(float(th), T)
        return out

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
