"""DC motor with gearbox (docs/models.md §11).

Armature resistance R_a [Ω], inductance L_a [H] (0: the current follows the
voltage instantly), torque constant k_t [N m/A], back-emf constant k_e
[V s/rad], gear ratio N (motor speed = N · wheel speed), gearbox efficiency
eta in (0, 1] (applied to the torque in both power directions), supply limit
u_max [V]:

    L_a i' = u − R_a i − k_e N omega_w,   |u| <= u_max,   tau = eta N k_t i.

State [i] (shape (..., 1)). With u and the wheel speed omega_w held over a
step the current ODE is linear with time constant tau_e = L_a/R_a and is
integrated exactly, i(T) = i_ss + (i0 − i_ss) exp(−T/tau_e) with
i_ss = (u − k_e N omega_w)/R_a: stable and exact for any step size.
``outputs`` evaluates tau, i, omega_m at the state it is given, so after
``step`` they are the values at the end of the step; ``mean_torque`` is the
exact average of tau over the step (the impulse / T).
"""

from __future__ import annotations

import numpy as np

from . import _checks


class DCMotor:
    inputs = ("u", "omega_w")
    state_names = ("i",)

    def __init__(self, R_a, L_a, k_t, k_e, N=1.0, eta=1.0, u_max=np.inf):
        self.R_a = _checks.positive("R_a", R_a)
        self.L_a = _checks.nonnegative("L_a", L_a)
        self.k_t = _checks.positive("k_t", k_t)
        self.k_e = _checks.positive("k_e", k_e)
        self.N = _checks.positive("N", N)
        self.eta = _checks.in_range("eta", eta, 0.0, 1.0, lo_open=True)
        if not (np.all(np.asarray(u_max, dtype=float) > 0)):
            raise ValueError(f"u_max must be > 0, got {u_max!r}")
        self.u_max = u_max if np.ndim(u_max) else float(u_max)

    @property
    def tau_e(self):
        """Electrical time constant L_a/R_a [s]."""
        return self.L_a / self.R_a

    def voltage(self, u):
        """The applied voltage after the supply limit, clip(u, −u_max, u_max) [V]."""
        return np.clip(np.asarray(u, dtype=float), -self.u_max, self.u_max)

    def steady_current(self, u, omega_w):
        """i_ss = (u − k_e N omega_w)/R_a [A] for held u (limited) and omega_w."""
        return (self.voltage(u) - self.k_e * self.N * np.asarray(omega_w, dtype=float)) / self.R_a

    def _decay(self, T):
        T = _checks.positive("T", T)
        L = np.asarray(self.L_a, dtype=float)
        safe = np.where(L > 0, L, 1.0)
        return np.where(L > 0, np.exp(-T * self.R_a / safe), 0.0), T

    def step(self, i, u, omega_w, T):
        """Current after T [s] with u [V] and omega_w [rad/s] held, shape (..., 1)."""
        i = np.asarray(i, dtype=float)
        if i.shape[-1:] != (1,):
            raise ValueError(f"state i must have shape (..., 1), got {i.shape}")
        i_ss = self.steady_current(u, omega_w)[..., None]
        e, _ = self._decay(T)
        e = np.asarray(e)[..., None] if np.ndim(e) else e
        return i_ss + (i - i_ss) * e

    def mean_torque(self, i, u, omega_w, T):
        """Average wheel torque over the step [N m]: eta N k_t times the mean current."""
        i0 = np.asarray(i, dtype=float)[..., 0]
        i_ss = self.steady_current(u, omega_w)
        T = _checks.positive("T", T)
        L = np.asarray(self.L_a, dtype=float)
        x = T * self.R_a / np.where(L > 0, L, 1.0)
        frac = np.where(L > 0, -np.expm1(-x) / np.where(x > 0, x, 1.0), 0.0)  # (1 − e^−x)/x
        return self.eta * self.N * self.k_t * (i_ss + (i0 - i_ss) * frac)

    def stall_torque(self, u):
        """Wheel torque at standstill in steady state, eta N k_t u/R_a [N m]."""
        return self.eta * self.N * self.k_t * self.voltage(u) / self.R_a

    def no_load_speed(self, u):
        """Wheel speed [rad/s] where the steady current is zero, u/(k_e N)."""
        return self.voltage(u) / (self.k_e * self.N)

    def speed_model(self, J_w, c_w=0.0):
        """(K_dc [rad/s per V], tau_p [s]) of the wheel speed for L_a → 0 driving a wheel
        of inertia J_w [kg m²] with viscous friction c_w [N m s/rad]:
        J_w omega_w' = eta N k_t (u − k_e N omega_w)/R_a − c_w omega_w."""
        J_w = _checks.positive("J_w", J_w)
        c_w = _checks.nonnegative("c_w", c_w)
        g = self.eta * self.N * self.k_t / self.R_a
        damp = g * self.k_e * self.N + c_w
        return g / damp, J_w / damp

    def outputs(self, i, omega_w):
        """dict tau [N m] (wheel torque), i [A], omega_m [rad/s] (motor speed) at state i."""
        i = np.asarray(i, dtype=float)[..., 0]
        return {"tau": self.eta * self.N * self.k_t * i, "i": i,
                "omega_m": self.N * np.asarray(omega_w, dtype=float)}
