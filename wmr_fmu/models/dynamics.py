"""Constrained Lagrange dynamics of the drives (docs/models.md §10).

A drive is written down once as its Lagrange ingredients in generalised
coordinates q (pose [x, y, phi] first, then wheel or steering angles):
inertia M(q), admissible velocities q' = S(q) nu, the drift Ṡ nu, input map
E(q), Coriolis/centrifugal V, friction F and gravity G (zero on flat ground).
``reduce`` projects them onto the admissible velocities,

    M̃ = Sᵀ M S,   Ṽ = Sᵀ M Ṡ nu + Sᵀ (V + F + G),   Ẽ = Sᵀ E,

``forward_dynamics`` solves M̃ nu' = Ẽ u − Ṽ and ``inverse_dynamics`` returns
u = Ẽ⁻¹ (M̃ nu' + Ṽ) (least squares / minimum norm where Ẽ is not square).

Every concrete model keeps an explicit state array x = [x, y, phi, nu...,
extra coordinates...] (shape (..., n_x), names in ``state_names``), and has a
pure ``step(x, *u, T)`` that takes ``n_sub`` fixed RK4 sub-steps of
x' = [S nu; M̃⁻¹ (Ẽ u − Ṽ)] with the inputs held, plus ``outputs(x)``.
Everything broadcasts over leading batch dimensions, parameters included.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from . import _checks
from .integrate import rk4
from .omni import Omni

G_EARTH = 9.80665


def _T(a):
    return np.swapaxes(a, -1, -2)


def _mv(A, x):
    return (A @ np.asarray(x, dtype=float)[..., None])[..., 0]


def reduce(M, S, E, Sdot_nu=None, V=None, F=None, G=None):
    """Reduced (M̃ (..., k, k), Ṽ (..., k), Ẽ (..., k, p)) of docs/models.md §10.

    M (..., n, n), S (..., n, k), E (..., n, p); Sdot_nu = Ṡ nu and the
    generalised forces V, F, G (on the left-hand side of M q'' + V + F + G = E u)
    have shape (..., n); None means zero.
    """
    M, S, E = (np.asarray(a, dtype=float) for a in (M, S, E))
    St = _T(S)
    M_t = St @ M @ S
    rest = np.zeros(M.shape[:-1])
    if Sdot_nu is not None:
        rest = rest + _mv(M, Sdot_nu)
    for f in (V, F, G):
        if f is not None:
            rest = rest + np.asarray(f, dtype=float)
    V_t = _mv(St, rest)
    return M_t, V_t, St @ E


def forward_dynamics(M_t, V_t, E_t, u):
    """nu' = M̃⁻¹ (Ẽ u − Ṽ), shape (..., k)."""
    b = _mv(E_t, u) - V_t
    return np.linalg.solve(M_t, b[..., None])[..., 0]


def inverse_dynamics(M_t, V_t, E_t, nu_dot):
    """u = Ẽ⁻¹ (M̃ nu' + Ṽ), shape (..., p).

    For a non-square Ẽ: the least-squares u for a tall Ẽ (exact when nu' is
    reachable), the minimum-norm u for a wide Ẽ (e.g. four Mecanum wheels).
    """
    E_t = np.asarray(E_t, dtype=float)
    b = _mv(M_t, nu_dot) + V_t
    if E_t.shape[-1] == E_t.shape[-2]:
        return np.linalg.solve(E_t, b[..., None])[..., 0]
    return _mv(np.linalg.pinv(E_t), b)


def _shape(q, *params):
    return np.broadcast_shapes(np.shape(q)[:-1], *(np.shape(p) for p in params))


def _vec(*comps):
    try:
        return np.stack(comps, -1)
    except ValueError:
        return np.stack(np.broadcast_arrays(*comps), -1)


def _mat(rows):
    """Matrix (..., n, k) from nested rows of broadcastable components."""
    flat = np.broadcast_arrays(*(e for row in rows for e in row))
    k = len(rows[0])
    return np.stack([np.stack(flat[i * k:(i + 1) * k], -1) for i in range(len(rows))], -2)


def _diag(shape, *d):
    n = len(d)
    out = np.zeros(shape + (n, n))
    for i, di in enumerate(d):
        out[..., i, i] = di
    return out


_REALS = (int, float, np.integer, np.floating)


# ``xp`` of the one-robot path: math's cos and sin round as numpy's do, its tan and tanh do
# not (numpy has its own), so those stay numpy's and both paths give the same bits.
FLOAT_MATH = SimpleNamespace(cos=math.cos, sin=math.sin, tan=lambda a: float(np.tan(a)),
                             tanh=lambda a: float(np.tanh(a)))


def _real_scalars(values) -> bool:
    """True when every value is one real number (not bool): the one-robot path applies."""
    return all(isinstance(a, _REALS) and not isinstance(a, (bool, np.bool_)) for a in values)


def _scalar_params(model) -> bool:
    """True when every parameter in ``model._params`` is one number: the one-robot path applies."""
    return all(np.ndim(getattr(model, p)) == 0 for p in model._params)


def _rot_body(phi):
    """Body→global rotation (..., 3, 3) acting on a body twist [v_x, v_y, omega]."""
    c, s = np.cos(phi), np.sin(phi)
    z, o = np.zeros_like(phi), np.ones_like(phi)
    return _mat([[c, -s, z], [s, c, z], [z, z, o]])


class LagrangeModel:
    """Shared machinery: state packing, reduction, RK4 step, energy bookkeeping.

    Subclasses set ``inputs``, ``nu_names``, ``extra_names`` and define
    ``M(q)``, ``S(q)``, ``Sdot_nu(q, nu)``, ``E(q)`` and optionally
    ``V(q, qdot)``, ``F(q, qdot)``; q = [x, y, phi, extra...].
    """

    inputs: tuple[str, ...] = ()
    nu_names: tuple[str, ...] = ()
    extra_names: tuple[str, ...] = ()
    _params: tuple[str, ...] = ()  # parameters ``_rates`` reads; all scalar for the one-robot path

    def __init__(self, n_sub):
        self.n_sub = _checks.integer("n_sub", n_sub, lo=1)

    def _rates(self, x, u, xp):
        """x' as a tuple in state order from the state components x and the inputs u, each a
        float or an array, with xp = FLOAT_MATH or numpy (models without it step on arrays only)."""
        raise NotImplementedError

    @property
    def state_names(self):
        return ("x", "y", "phi") + self.nu_names + self.extra_names

    @property
    def n_state(self):
        return 3 + len(self.nu_names) + len(self.extra_names)

    def V(self, q, qdot):
        return None

    def F(self, q, qdot):
        return None

    def input_vector(self, *u):
        """The inputs stacked as u (..., p) in the order of ``inputs``."""
        self._count(u)
        return _vec(*(np.asarray(a, dtype=float) for a in u))

    def split(self, state):
        """(q, nu) from a state array (..., n_state)."""
        x = np.asarray(state, dtype=float)
        if x.shape[-1:] != (self.n_state,):
            raise ValueError(f"state must have shape (..., {self.n_state}) = "
                             f"[{', '.join(self.state_names)}], got {x.shape}")
        k = len(self.nu_names)
        return np.concatenate([x[..., :3], x[..., 3 + k:]], -1), x[..., 3:3 + k]

    def join(self, q, nu):
        """The state array from q = [x, y, phi, extra...] and nu."""
        q, nu = np.asarray(q, dtype=float), np.asarray(nu, dtype=float)
        if q.shape[:-1] == nu.shape[:-1]:
            return np.concatenate([q[..., :3], nu, q[..., 3:]], -1)
        shape = np.broadcast_shapes(q.shape[:-1], nu.shape[:-1])
        q = np.broadcast_to(q, shape + q.shape[-1:])
        nu = np.broadcast_to(nu, shape + nu.shape[-1:])
        return np.concatenate([q[..., :3], nu, q[..., 3:]], -1)

    def reduced(self, q, nu):
        """(M̃, Ṽ, Ẽ) at (q, nu)."""
        S = self.S(q)
        qdot = _mv(S, nu)
        return reduce(self.M(q), S, self.E(q), self.Sdot_nu(q, nu), self.V(q, qdot), self.F(q, qdot))

    def accel_generic(self, state, *u):
        """nu' through the generic reduction (``reduce``, ``forward_dynamics``), shape (..., k)."""
        q, nu = self.split(state)
        return forward_dynamics(*self.reduced(q, nu), self.input_vector(*u))

    def accel(self, state, *u):
        """nu' [SI] from the state and the inputs (the model's closed form), shape (..., k)."""
        return self.accel_generic(state, *u)

    def coordinate_rates(self, q, nu):
        """q' = S(q) nu, shape (..., n_q)."""
        return _mv(self.S(q), nu)

    def inverse(self, state, nu_dot):
        """The inputs that give the acceleration nu' in this state, stacked (..., p)."""
        q, nu = self.split(state)
        return inverse_dynamics(*self.reduced(q, nu), nu_dot)

    def _count(self, u):
        if len(u) != len(self.inputs):
            raise ValueError(f"{type(self).__name__} takes inputs {', '.join(self.inputs)}, "
                             f"got {len(u)} values")

    def rhs(self, state, *u):
        """x' = [S nu; nu'] laid out as the state, shape (..., n_state)."""
        self._count(u)
        q, nu = self.split(state)
        return self.join(self.coordinate_rates(q, nu), self.accel(state, *u))

    def substeps(self, T):
        """Number of RK4 sub-steps ``step`` takes over T [s]."""
        return self.n_sub

    def _one_robot(self, state, u, T) -> bool:
        if np.shape(state) != (self.n_state,) or not _real_scalars(u) or not isinstance(T, float):
            return False
        return type(self)._rates is not LagrangeModel._rates and _scalar_params(self)

    def step(self, state, *u, T):
        """State after T [s] with the inputs held: ``substeps(T)`` fixed RK4 sub-steps.

        One robot (state (n_state,), scalar inputs and parameters) evaluates ``_rates`` on
        floats with ``FLOAT_MATH`` in each RK4 stage instead of the array ``rhs``: same equations,
        no array temporaries."""
        T = _checks.positive("T", T)
        self._count(u)
        self.split(state)
        if self._one_robot(state, u, T):
            u = tuple(float(a) for a in u)
            return rk4(lambda x: np.array(self._rates(x.tolist(), u, FLOAT_MATH)), state, T, self.substeps(T))
        return rk4(lambda x: self.rhs(x, *u), state, T, self.substeps(T))

    def kinetic_energy(self, state):
        """½ nuᵀ M̃ nu [J]."""
        q, nu = self.split(state)
        M_t = _T(self.S(q)) @ self.M(q) @ self.S(q)
        return 0.5 * np.einsum("...i,...ij,...j->...", nu, M_t, nu)

    def input_power(self, state, *u):
        """Power of the inputs uᵀ Ẽᵀ nu [W]."""
        q, nu = self.split(state)
        E_t = _T(self.S(q)) @ self.E(q)
        return np.einsum("...i,...ij,...j->...", nu, E_t, self.input_vector(*u))

    def dissipation(self, state):
        """Power lost to friction Fᵀ q' [W] (>= 0)."""
        q, nu = self.split(state)
        qdot = _mv(self.S(q), nu)
        F = self.F(q, qdot)
        return np.zeros(qdot.shape[:-1]) if F is None else np.einsum("...i,...i->...", F, qdot)


class DiffDriveDynamics(LagrangeModel):
    """Differential drive dynamics (docs/models.md §10, §2).

    Mass m [kg] with the centre of mass on the axle, yaw inertia J [kg m²]
    about the axle midpoint (wheels' yaw share included), wheel radius r [m],
    track b [m], wheel spin inertia I_w [kg m²] each, viscous rolling
    resistance c_roll [N s/m] per wheel (force c_roll·r·theta' at the contact,
    against the wheel's ground speed). Inputs: wheel torques tau_L, tau_R [N m].
    Generalised coordinates q = [x, y, phi, theta_L, theta_R] with the wheel
    angles, nu = [v, omega]; the reduction gives the effective mass
    m + 2 I_w/r² and inertia J + I_w b²/(2 r²), and Ṽ = c_roll [2 v, b² omega/2].
    State [x, y, phi, v, omega, theta_L, theta_R].
    """

    inputs = ("tau_L", "tau_R")
    nu_names = ("v", "omega")
    extra_names = ("theta_L", "theta_R")
    _params = ("m", "J", "r", "b", "I_w", "c_roll")

    def __init__(self, m, J, r, b, I_w=0.0, c_roll=0.0, n_sub=4):
        super().__init__(n_sub)
        self.m = _checks.positive("m", m)
        self.J = _checks.positive("J", J)
        self.r = _checks.positive("r", r)
        self.b = _checks.positive("b", b)
        self.I_w = _checks.nonnegative("I_w", I_w)
        self.c_roll = _checks.nonnegative("c_roll", c_roll)

    def M(self, q):
        return _diag(_shape(q, self.m, self.J, self.I_w), self.m, self.m, self.J, self.I_w, self.I_w)

    def S(self, q):
        phi = np.asarray(q, dtype=float)[..., 2]
        r, h = self.r, self.b / (2.0 * self.r)
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return _mat([[np.cos(phi), z], [np.sin(phi), z], [z, o], [o / r, -h * o], [o / r, h * o]])

    def Sdot_nu(self, q, nu):
        phi = np.asarray(q, dtype=float)[..., 2]
        vw = nu[..., 0] * nu[..., 1]
        z = np.zeros_like(vw)
        return _vec(-np.sin(phi) * vw, np.cos(phi) * vw, z, z, z)

    def E(self, q):
        o = np.ones(np.shape(q)[:-1])
        z = 0.0 * o
        return _mat([[z, z], [z, z], [z, z], [o, z], [z, o]])

    def F(self, q, qdot):
        k = self.c_roll * self.r ** 2
        z = np.zeros(np.shape(qdot)[:-1])
        return _vec(z, z, z, k * qdot[..., 3], k * qdot[..., 4])

    @property
    def mass_eff(self):
        """m + 2 I_w/r² [kg]."""
        return self.m + 2.0 * self.I_w / self.r ** 2

    @property
    def inertia_eff(self):
        """J + I_w b²/(2 r²) [kg m²]."""
        return self.J + self.I_w * self.b ** 2 / (2.0 * self.r ** 2)

    def _nu_dot(self, v, w, tau_L, tau_R):
        vdot = ((tau_L + tau_R) / self.r - 2.0 * self.c_roll * v) / self.mass_eff
        wdot = (self.b * (tau_R - tau_L) / (2.0 * self.r)
                - 0.5 * self.c_roll * self.b ** 2 * w) / self.inertia_eff
        return vdot, wdot

    def _q_dot(self, phi, v, w, xp):
        h = w * self.b / 2.0
        return v * xp.cos(phi), v * xp.sin(phi), w, (v - h) / self.r, (v + h) / self.r

    def _rates(self, x, u, xp):
        q = self._q_dot(x[2], x[3], x[4], xp)
        return q[:3] + self._nu_dot(x[3], x[4], *u) + q[3:]

    def accel(self, state, tau_L, tau_R):
        x = np.asarray(state, dtype=float)
        tau_L, tau_R = np.asarray(tau_L, dtype=float), np.asarray(tau_R, dtype=float)
        return _vec(*self._nu_dot(x[..., 3], x[..., 4], tau_L, tau_R))

    def coordinate_rates(self, q, nu):
        return _vec(*self._q_dot(q[..., 2], nu[..., 0], nu[..., 1], np))

    def outputs(self, state):
        """x, y, phi, v, omega, omega_L, omega_R [rad/s], theta_L, theta_R [rad] as a dict."""
        x = np.asarray(state, dtype=float)
        v, w = x[..., 3], x[..., 4]
        h = w * self.b / 2.0
        out = dict(zip(self.state_names, np.moveaxis(x, -1, 0)))
        out["omega_L"] = (v - h) / self.r
        out["omega_R"] = (v + h) / self.r
        return out


class UnicycleDynamics(LagrangeModel):
    """Unicycle / synchronous drive dynamics (docs/models.md §10, §8).

    Mass m [kg] (centre of mass at the reference point), yaw inertia J [kg m²];
    inputs: traction force F [N] along the heading and yaw torque tau [N m];
    optional viscous resistance c_v [N s/m] on v and c_omega [N m s/rad] on
    omega. No lateral slip: q = [x, y, phi], nu = [v, omega], so
    v' = (F − c_v v)/m, omega' = (tau − c_omega omega)/J. State [x, y, phi, v, omega].
    """

    inputs = ("F", "tau")
    nu_names = ("v", "omega")
    _params = ("m", "J", "c_v", "c_omega")

    def __init__(self, m, J, c_v=0.0, c_omega=0.0, n_sub=4):
        super().__init__(n_sub)
        self.m = _checks.positive("m", m)
        self.J = _checks.positive("J", J)
        self.c_v = _checks.nonnegative("c_v", c_v)
        self.c_omega = _checks.nonnegative("c_omega", c_omega)

    def M(self, q):
        return _diag(_shape(q, self.m, self.J), self.m, self.m, self.J)

    def S(self, q):
        phi = np.asarray(q, dtype=float)[..., 2]
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return _mat([[np.cos(phi), z], [np.sin(phi), z], [z, o]])

    def Sdot_nu(self, q, nu):
        phi = np.asarray(q, dtype=float)[..., 2]
        vw = nu[..., 0] * nu[..., 1]
        return _vec(-np.sin(phi) * vw, np.cos(phi) * vw, np.zeros_like(vw))

    def E(self, q):
        phi = np.asarray(q, dtype=float)[..., 2]
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return _mat([[np.cos(phi), z], [np.sin(phi), z], [z, o]])

    def F(self, q, qdot):
        return _vec(self.c_v * qdot[..., 0], self.c_v * qdot[..., 1], self.c_omega * qdot[..., 2])

    def _nu_dot(self, v, w, F, tau):
        return (F - self.c_v * v) / self.m, (tau - self.c_omega * w) / self.J

    def _q_dot(self, phi, v, w, xp):
        return v * xp.cos(phi), v * xp.sin(phi), w

    def _rates(self, x, u, xp):
        return self._q_dot(x[2], x[3], x[4], xp) + self._nu_dot(x[3], x[4], *u)

    def accel(self, state, F, tau):
        x = np.asarray(state, dtype=float)
        return _vec(*self._nu_dot(x[..., 3], x[..., 4], np.asarray(F, dtype=float), np.asarray(tau, dtype=float)))

    def coordinate_rates(self, q, nu):
        return _vec(*self._q_dot(q[..., 2], nu[..., 0], nu[..., 1], np))

    def outputs(self, state):
        """x, y, phi, v, omega as a dict."""
        return dict(zip(self.state_names, np.moveaxis(np.asarray(state, dtype=float), -1, 0)))


class _PlanarWheeled(LagrangeModel):
    """A body with a free planar twist nu = [v_x, v_y, omega] (body frame) and
    n wheels whose spin is tied to it by a constant wheel Jacobian W (n, 3):
    theta' = W nu (rollers free and massless). q = [x, y, phi, theta_1..n],
    M = diag(m, m, J, I_w, ...), wheel torques act on the wheel angles, wheel
    bearings lose c_w theta'² each."""

    nu_names = ("v_x", "v_y", "omega")

    def _init_body(self, m, J, I_w, c_w, n_sub, **geometry):
        LagrangeModel.__init__(self, n_sub)
        for name, value in geometry.items():
            if np.ndim(value) != 0:
                raise ValueError(f"{name} must be a scalar (one wheel geometry per {type(self).__name__}), "
                                 f"got {value!r}")
        self.m = _checks.positive("m", m)
        self.J = _checks.positive("J", J)
        self.I_w = _checks.nonnegative("I_w", I_w)
        self.c_w = _checks.nonnegative("c_w", c_w)

    def wheel_jacobian(self):
        """W (n, 3): wheel speeds [rad/s] = W [v_x, v_y, omega]."""
        return self._W

    def _finish(self):
        W = self._W
        shape = np.broadcast_shapes(np.shape(self.m), np.shape(self.J), np.shape(self.I_w))
        self.M_body = _diag(shape, self.m, self.m, self.J) + np.multiply.outer(self.I_w, W.T @ W)
        self._M_inv = np.linalg.inv(self.M_body)

    def accel(self, state, *u):
        x = np.asarray(state, dtype=float)
        nu = x[..., 3:6]
        vx, vy, w = nu[..., 0], nu[..., 1], nu[..., 2]
        W = self._W
        Q = _mv(W.T, self.input_vector(*u) - self.c_w * _mv(W, nu))
        m = np.asarray(self.m)[..., None]
        return _mv(self._M_inv, Q + m * _vec(w * vy, -w * vx, 0.0 * w))

    def coordinate_rates(self, q, nu):
        phi = q[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        vx, vy = nu[..., 0], nu[..., 1]
        pose = _vec(c * vx - s * vy, s * vx + c * vy, nu[..., 2])
        wheels = _mv(self._W, nu)
        shape = np.broadcast_shapes(pose.shape[:-1], wheels.shape[:-1])
        return np.concatenate([np.broadcast_to(pose, shape + (3,)),
                               np.broadcast_to(wheels, shape + wheels.shape[-1:])], -1)

    def M(self, q):
        n = len(self.extra_names)
        return _diag(_shape(q, self.m, self.J, self.I_w), self.m, self.m, self.J, *([self.I_w] * n))

    def S(self, q):
        phi = np.asarray(q, dtype=float)[..., 2]
        W = np.broadcast_to(self.wheel_jacobian(), phi.shape + self.wheel_jacobian().shape)
        return np.concatenate([_rot_body(phi), W], -2)

    def Sdot_nu(self, q, nu):
        phi = np.asarray(q, dtype=float)[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        vx, vy, w = nu[..., 0], nu[..., 1], nu[..., 2]
        head = _vec(-w * (s * vx + c * vy), w * (c * vx - s * vy), 0.0 * w)
        return np.concatenate([head, np.zeros(head.shape[:-1] + (len(self.extra_names),))], -1)

    def E(self, q):
        n = len(self.extra_names)
        shape = np.shape(q)[:-1]
        return np.broadcast_to(np.concatenate([np.zeros((3, n)), np.eye(n)]), shape + (n + 3, n))

    def F(self, q, qdot):
        z = np.zeros(np.shape(qdot)[:-1] + (3,))
        return np.concatenate([z, self.c_w * qdot[..., 3:]], -1)

    def outputs(self, state):
        """x, y, phi, v_x, v_y, omega, the wheel angles and wheel speeds (omega_<wheel>) as a dict."""
        x = np.asarray(state, dtype=float)
        out = dict(zip(self.state_names, np.moveaxis(x, -1, 0)))
        speeds = _mv(self.wheel_jacobian(), x[..., 3:6])
        for i, name in enumerate(self.extra_names):
            out["omega_" + name.split("_", 1)[1]] = speeds[..., i]
        return out


class MecanumDynamics(_PlanarWheeled):
    """Mecanum platform dynamics (docs/models.md §8, §10), 45° rollers, wheels FL, FR, RL, RR.

    Mass m [kg], yaw inertia J [kg m²] about the geometric centre (centre of
    mass there), wheel radius r [m], half wheelbase l_x and half track l_y [m],
    wheel spin inertia I_w [kg m²], bearing friction c_w [N m s/rad]. Inputs:
    wheel torques tau_FL, tau_FR, tau_RL, tau_RR [N m]; they act on the body
    through the roller Jacobian W (docs/models.md §8 inverse kinematics), so
    M̃ = diag(m, m, J) + I_w WᵀW, Ẽ = Wᵀ. State [x, y, phi, v_x, v_y, omega,
    theta_FL, theta_FR, theta_RL, theta_RR]. Ẽ is 3×4: ``inverse`` returns the
    minimum-norm wheel torques.
    """

    inputs = ("tau_FL", "tau_FR", "tau_RL", "tau_RR")
    extra_names = ("theta_FL", "theta_FR", "theta_RL", "theta_RR")

    def __init__(self, m, J, r, l_x, l_y, I_w=0.0, c_w=0.0, n_sub=4):
        self._init_body(m, J, I_w, c_w, n_sub, r=r, l_x=l_x, l_y=l_y)
        self.r = _checks.positive("r", r)
        self.l_x = _checks.positive("l_x", l_x)
        self.l_y = _checks.positive("l_y", l_y)
        k = self.l_x + self.l_y
        self._W = np.array([[1.0, -1.0, -k], [1.0, 1.0, k], [1.0, 1.0, -k], [1.0, -1.0, k]]) / self.r
        self._finish()


class OmniDynamics(_PlanarWheeled):
    """Omnidirectional platform dynamics (docs/models.md §8, §10), n wheels with 90° rollers.

    Wheels at angles theta_i = theta_0 + 2 pi i/n on radius R_b [m], wheel
    radius r [m]; mass m [kg], yaw inertia J [kg m²] about the centre, wheel
    spin inertia I_w, bearing friction c_w [N m s/rad]. One input ``tau`` of
    shape (..., n) [N m]. W rows (−sin theta_i, cos theta_i, R_b)/r. State
    [x, y, phi, v_x, v_y, omega, theta_0..theta_{n-1}] (wheel angles).
    """

    inputs = ("tau",)

    def __init__(self, m, J, r, R_b, theta_0=0.0, n=3, I_w=0.0, c_w=0.0, n_sub=4):
        self._init_body(m, J, I_w, c_w, n_sub, r=r, R_b=R_b, theta_0=theta_0)
        self.r = _checks.positive("r", r)
        self.R_b = _checks.positive("R_b", R_b)
        self.theta_0 = _checks.finite("theta_0", theta_0)
        self.n = _checks.integer("n", n, lo=3)
        self._W = Omni(self.r, self.R_b, self.theta_0, self.n).J
        self.extra_names = tuple(f"theta_{i}" for i in range(self.n))
        self._finish()

    def input_vector(self, *u):
        if len(u) != 1:
            raise ValueError(f"OmniDynamics takes one input tau of shape (..., {self.n}), got {len(u)} values")
        tau = np.asarray(u[0], dtype=float)
        if tau.shape[-1:] != (self.n,):
            raise ValueError(f"tau must have shape (..., {self.n}), got {tau.shape}")
        return tau


class TrackedDynamics(LagrangeModel):
    """Tracked (skid-steer) vehicle with a simple slip model (docs/models.md §8, §10).

    Parameters: mass m [kg], yaw inertia J [kg m²] about the geometric centre,
    sprocket radius r [m], track separation B [m] (centre to centre), track
    contact length l_t [m], longitudinal friction coefficient mu, lateral
    friction coefficient mu_lat, sprocket+track inertia I_s [kg m²] per side
    (> 0: the sprockets are dynamic states), regularisation speed v_eps [m/s],
    gravity g [m/s²]. Inputs: sprocket torques tau_L, tau_R [N m].

    Assumptions:
    - flat ground, centre of mass at the geometric centre, each track carries
      N = m g/2 spread uniformly over its contact length;
    - longitudinal traction of a track F_i = mu N tanh(s_i/v_eps), driven by
      its slip s_i = r omega_i − (v_x ∓ omega B/2) (track speed minus ground
      speed under the left/right track): the sprocket torque pushes the track
      through I_s omega_i' = tau_i − r F_i, so the traction comes from the
      track torque and is limited by mu N (Coulomb with tanh regularisation);
    - lateral resistance F_y = mu_lat m g tanh(v_y/v_eps) against the body's
      lateral speed at the centre;
    - yaw resisting moment M_r = mu_lat m g (l_t/4) tanh(omega l_t/(4 v_eps)):
      the Coulomb moment of a uniformly loaded track pair turning about its
      centre (mean lateral sliding speed |omega| l_t/4);
    - no bulldozing, no track sag, the three resistances are independent.

    The slip law is stiff (slope mu N/v_eps): explicit RK4 is stable only for
    sub-steps of a few 1/lambda; ``max_substep()`` is 1/lambda. With n_sub=None (default) ``step`` takes
    ceil(T/max_substep()) sub-steps, at most ``MAX_SUBSTEPS`` (ValueError beyond, as the native FMU);
    an integer n_sub is used as given.
    q = [x, y, phi, theta_L, theta_R] (sprocket angles), nu = [v_x, v_y, omega,
    omega_L, omega_R] with no constraint (S square), dissipation
    F_L s_L + F_R s_R + F_y v_y + M_r omega >= 0. State [x, y, phi, v_x, v_y,
    omega, omega_L, omega_R, theta_L, theta_R].
    """

    inputs = ("tau_L", "tau_R")
    nu_names = ("v_x", "v_y", "omega", "omega_L", "omega_R")
    extra_names = ("theta_L", "theta_R")
    _params = ("m", "J", "r", "B", "l_t", "mu", "mu_lat", "I_s", "v_eps", "g")

    def __init__(self, m, J, r, B, l_t, mu=0.8, mu_lat=0.5, I_s=0.05, v_eps=0.05,
                 g=G_EARTH, n_sub=None):
        super().__init__(1 if n_sub is None else n_sub)
        self.auto_sub = n_sub is None
        self.m = _checks.positive("m", m)
        self.J = _checks.positive("J", J)
        self.r = _checks.positive("r", r)
        self.B = _checks.positive("B", B)
        self.l_t = _checks.positive("l_t", l_t)
        self.mu = _checks.nonnegative("mu", mu)
        self.mu_lat = _checks.nonnegative("mu_lat", mu_lat)
        self.I_s = _checks.positive("I_s", I_s)
        self.v_eps = _checks.positive("v_eps", v_eps)
        self.g = _checks.positive("g", g)

    def M(self, q):
        return _diag(_shape(q, self.m, self.J, self.I_s), self.m, self.m, self.J, self.I_s, self.I_s)

    def max_substep(self):
        """Largest RK4 sub-step [s] used: 1/lambda with lambda the largest decay rate of
        the linearised slip dynamics (track slip, lateral and yaw sliding); h lambda = 1
        is well inside the RK4 stability limit 2.785 and resolves the slip transient."""
        k = self.mu * self.m * self.g / (2.0 * self.v_eps)
        lam_track = k * (self.r ** 2 / self.I_s + 1.0 / self.m + (self.B / 2.0) ** 2 / self.J)
        lam_lat = self.mu_lat * self.g / self.v_eps
        lam_yaw = self.mu_lat * self.m * self.g * (self.l_t / 4.0) ** 2 / (self.v_eps * self.J)
        lam = np.maximum(np.maximum(lam_track, lam_lat), lam_yaw)
        return float(np.min(1.0 / lam))

    MAX_SUBSTEPS = 10 ** 6   # MAX_SUB of fmus/TrackedDynamics/model.c

    def substeps(self, T):
        """RK4 sub-steps for a step of T [s]; ValueError when more than ``MAX_SUBSTEPS`` are needed."""
        if not self.auto_sub:
            return self.n_sub
        h_max = self.max_substep()
        n = math.ceil(float(np.max(T)) / h_max)
        if not n <= self.MAX_SUBSTEPS:
            raise ValueError(f"step size T={float(np.max(T))!r} s needs {n:.3g} RK4 sub-steps of at most "
                             f"{h_max:.3g} s (limit {self.MAX_SUBSTEPS})")
        return max(1, int(n))

    def S(self, q):
        phi = np.asarray(q, dtype=float)[..., 2]
        S = np.zeros(phi.shape + (5, 5))
        S[..., :3, :3] = _rot_body(phi)
        S[..., 3, 3] = S[..., 4, 4] = 1.0
        return S

    def Sdot_nu(self, q, nu):
        phi = np.asarray(q, dtype=float)[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        vx, vy, w = nu[..., 0], nu[..., 1], nu[..., 2]
        z = 0.0 * w
        return _vec(-w * (s * vx + c * vy), w * (c * vx - s * vy), z, z, z)

    def body_forces(self, nu):
        """(F_L, F_R, F_y, M_r) [N, N, N, N m] of the slip model at nu (..., 5)."""
        return self._forces(*(nu[..., i] for i in range(5)), np)

    def _forces(self, vx, vy, w, wL, wR, xp):
        N = self.m * self.g / 2.0
        h = self.B / 2.0
        F_L = self.mu * N * xp.tanh((self.r * wL - (vx - w * h)) / self.v_eps)
        F_R = self.mu * N * xp.tanh((self.r * wR - (vx + w * h)) / self.v_eps)
        F_y = self.mu_lat * self.m * self.g * xp.tanh(vy / self.v_eps)
        M_r = self.mu_lat * self.m * self.g * self.l_t / 4.0 * xp.tanh(w * self.l_t / (4.0 * self.v_eps))
        return F_L, F_R, F_y, M_r

    def F(self, q, qdot):
        phi = np.asarray(q, dtype=float)[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        nu = _mv(_T(self.S(q)), qdot)  # S is orthogonal: nu = Sᵀ q'
        F_L, F_R, F_y, M_r = self.body_forces(nu)
        Fx = F_L + F_R
        return -_vec(Fx * c + F_y * s, Fx * s - F_y * c, (self.B / 2.0) * (F_R - F_L) - M_r,
                     -self.r * F_L, -self.r * F_R)

    def E(self, q):
        shape = np.shape(q)[:-1]
        return np.broadcast_to(np.concatenate([np.zeros((3, 2)), np.eye(2)]), shape + (5, 2))

    def _nu_dot(self, vx, vy, w, wL, wR, tau_L, tau_R, xp):
        F_L, F_R, F_y, M_r = self._forces(vx, vy, w, wL, wR, xp)
        return ((F_L + F_R) / self.m + w * vy, -F_y / self.m - w * vx,
                ((self.B / 2.0) * (F_R - F_L) - M_r) / self.J,
                (tau_L - self.r * F_L) / self.I_s, (tau_R - self.r * F_R) / self.I_s)

    def _q_dot(self, phi, vx, vy, w, wL, wR, xp):
        c, s = xp.cos(phi), xp.sin(phi)
        return c * vx - s * vy, s * vx + c * vy, w, wL, wR

    def _rates(self, x, u, xp):
        q = self._q_dot(x[2], *x[3:8], xp)
        return q[:3] + self._nu_dot(*x[3:8], *u, xp) + q[3:]

    def accel(self, state, tau_L, tau_R):
        x = np.asarray(state, dtype=float)
        return _vec(*self._nu_dot(*(x[..., i] for i in range(3, 8)), np.asarray(tau_L, dtype=float),
                                  np.asarray(tau_R, dtype=float), np))

    def coordinate_rates(self, q, nu):
        return _vec(*self._q_dot(q[..., 2], *(nu[..., i] for i in range(5)), np))

    def outputs(self, state):
        """x, y, phi, v_x, v_y, omega, omega_L, omega_R, theta_L, theta_R and the
        track slips s_L, s_R [m/s] as a dict."""
        x = np.asarray(state, dtype=float)
        out = dict(zip(self.state_names, np.moveaxis(x, -1, 0)))
        h = self.B / 2.0
        out["s_L"] = self.r * out["omega_L"] - (out["v_x"] - out["omega"] * h)
        out["s_R"] = self.r * out["omega_R"] - (out["v_x"] + out["omega"] * h)
        return out


class BicycleDynamics:
    """Bicycle / tricycle / Ackermann mean-model dynamics, no tyre slip (docs/models.md §6, §7, §10).

    Reference point: rear-axle midpoint; d [m] wheelbase, the centre of mass a
    [m] ahead of the rear axle, mass m [kg], yaw inertia J [kg m²] about the
    centre of mass, driven-wheel radius r [m], steering (fork) inertia J_s
    [kg m²] about the vertical steering axis, alpha the steering angle (the
    virtual mean angle of an Ackermann car; a rear axle with a differential
    carries the total torque tau). q = [x, y, phi, alpha]; the generalised
    velocity is the rear-axle speed v, with s1 = [cos phi, sin phi, tan alpha/d, 0]
    (alpha changes only by the steering, s2 = [0, 0, 0, 1]).

    - drive="rear": tau [N m] on the rear wheel, ground force tau/r along the heading;
      drive="front": tau on the steered wheel, force tau/r along phi + alpha at
      the front contact (generalised force 1/(r cos alpha) per unit v).
    - steering="angle": inputs (tau, alpha); alpha is saturated to ±alpha_max and
      imposed at the start of each step (the rear-axle speed v is kept, so the
      yaw rate jumps with it), then held.
      steering="rate": inputs (tau, gamma) with gamma = alpha' [rad/s] held over
      the step; alpha stays inside ±alpha_max (an outward gamma is ignored at the limit).
    S depends on alpha and Ṡ nu = [−sin phi, cos phi, gamma/(d cos² alpha), 0] v.
    State [x, y, phi, alpha, v]; ``steering_torque`` gives the torque the
    steering actuator must apply to keep the prescribed gamma.
    """

    state_names = ("x", "y", "phi", "alpha", "v")
    n_state = 5
    _params = ("m", "J", "d", "r", "a", "J_s", "alpha_max")  # all scalar for the one-robot path

    def __init__(self, m, J, d, r, a=0.0, J_s=0.0, drive="rear", steering="angle",
                 alpha_max=1.4, n_sub=4):
        self.m = _checks.positive("m", m)
        self.J = _checks.positive("J", J)
        self.d = _checks.positive("d", d)
        self.r = _checks.positive("r", r)
        self.a = _checks.finite("a", a)
        self.J_s = _checks.nonnegative("J_s", J_s)
        self.drive = _checks.choice("drive", drive, ("rear", "front"))
        self.steering = _checks.choice("steering", steering, ("angle", "rate"))
        self.alpha_max = _checks.in_range("alpha_max", alpha_max, 0.0, math.pi / 2,
                                          lo_open=True, hi_open=True)
        self.n_sub = _checks.integer("n_sub", n_sub, lo=1)
        self.inputs = ("tau", "alpha") if steering == "angle" else ("tau", "gamma")

    def _check(self, state):
        x = np.asarray(state, dtype=float)
        if x.shape[-1:] != (5,):
            raise ValueError(f"state must have shape (..., 5) = [x, y, phi, alpha, v], got {x.shape}")
        return x

    def M(self, q):
        phi = q[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        m, ma, Js = self.m, self.m * self.a, self.J_s
        shape = _shape(q, self.m, self.a, self.J, self.J_s)
        z = np.zeros(shape)
        Jc = self.J + ma * self.a + Js
        return _mat([[m + z, z, -ma * s, z], [z, m + z, ma * c, z],
                     [-ma * s, ma * c, Jc + z, Js + z], [z, z, Js + z, Js + z]])

    def S(self, q):
        """[s1, s2], shape (..., 4, 2)."""
        phi, alpha = q[..., 2], q[..., 3]
        z, o = np.zeros_like(phi), np.ones_like(phi)
        return _mat([[np.cos(phi), z], [np.sin(phi), z], [np.tan(alpha) / self.d, z], [z, o]])

    def Sdot_nu(self, q, v, gamma):
        phi, alpha = q[..., 2], q[..., 3]
        w = v * np.tan(alpha) / self.d
        return _vec(-np.sin(phi) * w * v, np.cos(phi) * w * v,
                    gamma * v / (self.d * np.cos(alpha) ** 2), 0.0 * w)

    def V(self, q, w):
        phi = q[..., 2]
        k = -self.m * self.a * w * w
        return _vec(k * np.cos(phi), k * np.sin(phi), 0.0 * k, 0.0 * k)

    def E(self, q):
        """Drive torque and steering torque columns, shape (..., 4, 2)."""
        phi, alpha = q[..., 2], q[..., 3]
        z, o = np.zeros_like(phi), np.ones_like(phi)
        if self.drive == "rear":
            e = [np.cos(phi) / self.r, np.sin(phi) / self.r, z, z]
        else:
            e = [np.cos(phi + alpha) / self.r, np.sin(phi + alpha) / self.r,
                 self.d * np.sin(alpha) / self.r, z]
        return _mat([[e[0], z], [e[1], z], [e[2], z], [e[3], o]])

    def _gamma(self, alpha, u2):
        if self.steering == "angle":
            return 0.0 if isinstance(alpha, float) else np.zeros_like(alpha)
        g = u2 if type(u2) is float else np.asarray(u2, dtype=float)
        at_limit = ((alpha >= self.alpha_max) & (g > 0)) | ((alpha <= -self.alpha_max) & (g < 0))
        if isinstance(at_limit, bool):
            return 0.0 if at_limit else g
        return np.where(at_limit, 0.0, g)

    def reduced(self, state, gamma):
        """(M̃ 2×2, Ṽ 2, Ẽ 2×2) on nu = [v, gamma] and u = [tau, tau_s]."""
        x = self._check(state)
        q, v = x[..., :4], x[..., 4]
        S = self.S(q)
        w = v * np.tan(q[..., 3]) / self.d
        return reduce(self.M(q), S, self.E(q), self.Sdot_nu(q, v, gamma), self.V(q, w))

    def _accel_generic(self, x, tau, gamma):
        M_t, V_t, E_t = self.reduced(x, gamma)
        # gamma is held (gamma' = 0) and tau_s is whatever keeps it: only the s1 row is free
        return (E_t[..., 0, 0] * tau - V_t[..., 0]) / M_t[..., 0, 0], (M_t, V_t, E_t)

    def accel_generic(self, state, tau, u2):
        """v' [m/s²] through the generic reduction."""
        x = self._check(state)
        return self._accel_generic(x, np.asarray(tau, dtype=float), self._gamma(x[..., 3], u2))[0]

    def _accel(self, alpha, v, tau, gamma, xp=np):
        K = self.J + self.m * self.a ** 2 + self.J_s
        c = xp.cos(alpha)
        k = xp.tan(alpha) / self.d
        e = 1.0 / self.r if self.drive == "rear" else 1.0 / (self.r * c)
        return (e * tau - K * k * gamma * v / (self.d * c * c)) / (self.m + K * k * k)

    def accel(self, state, tau, u2):
        """v' [m/s²] = (e tau − K k k' gamma v)/(m + K k²), K = J + m a² + J_s,
        k = tan(alpha)/d, k' = 1/(d cos² alpha), e = 1/r (rear) or 1/(r cos alpha) (front)."""
        x = self._check(state)
        return self._accel(x[..., 3], x[..., 4], np.asarray(tau, dtype=float), self._gamma(x[..., 3], u2))

    def _rates(self, x, tau, u2, xp):
        phi, alpha, v = x[2], x[3], x[4]
        gamma = self._gamma(alpha, u2)
        vdot = self._accel(alpha, v, tau, gamma, xp)
        return v * xp.cos(phi), v * xp.sin(phi), v * xp.tan(alpha) / self.d, gamma, vdot

    def rhs(self, state, tau, u2):
        """x' = [s1 v + s2 gamma; v'] (..., 5) with gamma = 0 for steering="angle"."""
        x = self._check(state)
        return _vec(*self._rates([x[..., i] for i in range(5)], np.asarray(tau, dtype=float), u2, np))

    def steering_torque(self, state, tau, u2):
        """Torque [N m] the steering actuator applies to hold the prescribed gamma (0 for J_s = 0)."""
        x = self._check(state)
        gamma = self._gamma(x[..., 3], u2)
        vdot, red = self._accel_generic(x, np.asarray(tau, dtype=float), gamma)
        return inverse_dynamics(*red, _vec(vdot, 0.0 * vdot))[..., 1]

    def inverse(self, state, v_dot, gamma=0.0):
        """(tau, tau_s) that give v' with gamma held (gamma' = 0)."""
        x = self._check(state)
        gamma = self._gamma(x[..., 3], gamma) if self.steering == "rate" else 0.0 * x[..., 3]
        u = inverse_dynamics(*self.reduced(x, gamma), _vec(v_dot, 0.0 * np.asarray(v_dot)))
        return u[..., 0], u[..., 1]

    def step(self, state, tau, u2, T):
        """State after T [s] with (tau, alpha) or (tau, gamma) held: n_sub RK4 sub-steps."""
        T = _checks.positive("T", T)
        x = self._check(state)
        if self.steering == "angle":
            alpha = np.clip(np.asarray(u2, dtype=float), -self.alpha_max, self.alpha_max)
            x, alpha = np.broadcast_arrays(x, alpha[..., None])
            x = x.copy()
            x[..., 3] = alpha[..., 0]
        if x.shape == (5,) and _real_scalars((tau, u2)) and _scalar_params(self):
            tau, u2 = float(tau), float(u2)
            f = lambda s: np.array(self._rates(s.tolist(), tau, u2, FLOAT_MATH))  # noqa: E731
        else:
            f = lambda s: self.rhs(s, tau, u2)  # noqa: E731
        x = rk4(f, x, T, self.n_sub)
        x[..., 3] = np.clip(x[..., 3], -self.alpha_max, self.alpha_max)
        return x

    def kinetic_energy(self, state, gamma=0.0):
        """½ q'ᵀ M q' [J] with q' = s1 v + s2 gamma (gamma enters through J_s only)."""
        x = self._check(state)
        q = x[..., :4]
        qd = _mv(self.S(q), _vec(x[..., 4], np.asarray(gamma, dtype=float) + 0.0 * x[..., 4]))
        return 0.5 * np.einsum("...i,...ij,...j->...", qd, self.M(q), qd)

    def outputs(self, state):
        """x, y, phi, alpha, v, omega [rad/s], v_s (steered-wheel ground speed) and
        omega_w (driven-wheel speed) [rad/s] as a dict."""
        x = self._check(state)
        out = dict(zip(self.state_names, np.moveaxis(x, -1, 0)))
        out["omega"] = out["v"] * np.tan(out["alpha"]) / self.d
        out["v_s"] = out["v"] / np.cos(out["alpha"])
        out["omega_w"] = (out["v"] if self.drive == "rear" else out["v_s"]) / self.r
        return out
