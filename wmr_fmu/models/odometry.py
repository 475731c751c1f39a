"""Odometry from wheel encoders (docs/models.md §4).

Encoders report raw counter values of a ``bits``-wide counter that wraps;
``wrap_delta`` turns two readings into the signed increment (a wrap is not
motion). An estimator converts increments to wheel ground displacements
Δs_i = r·2π·Δn_i/cpr [m], maps them through its drive's forward kinematics in
displacement form (the drive's ``twist`` fed with wheel-angle increments
instead of wheel speeds, which is linear in them) to a body displacement
(dx, dy, dphi), and applies it with ``integrate.body_step``.

Pose covariance P uses the wheel-slip error model: each wheel's true ground
displacement is Δs_i + ε_i with ε_i ~ N(0, k·|Δs_i|), independent between
wheels and steps (k [m] is the slip variance per metre of wheel travel). P is
propagated through the step's Jacobians, P⁺ = F_q P F_qᵀ + G diag(k|Δs|) Gᵀ,
so it grows with travelled distance.

Outages: a wrapping counter read after a gap of ``gap`` seconds can only be
unwrapped if the wheel cannot have turned by half the counter range since the
last reading: |ω|max·gap·cpr/2π < 2^(bits−1). ``update(..., gap=...)`` checks this
against ``max_wheel_speed`` [rad/s, per wheel]; when it fails the step is still
applied with the shortest-way increment, but ``wrap_ambiguous`` counts it,
``distance_uncertain`` is set, and P grows per ambiguous wheel by the wheel
travel of the counter ranges the wheel may have turned through unseen
(σ = max(1, |ω|max·gap·cpr/2π / 2^bits)·r·2π·2^bits/cpr; one range when the gap
is unknown) mapped through the step.

Counter arithmetic is integer (uint64 modulo 2^bits) for every width up to
64 bits; ``total_counts`` accumulates the increments as int64 and
``distance`` is computed from it, so no distance is lost to float rounding.
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from .diffdrive import DiffDrive
from .integrate import body_step, check_method, sinc_and_derivative

_U64 = np.uint64


def _one_count(name: str, x, n) -> int:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be integer counter values, got {x!r} in {n!r}")
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {n!r}")
        if x != int(x):
            raise ValueError(f"{name} must be whole counter values, got {n!r}")
    return int(x) % (1 << 64)


def _counter(name: str, n, bits: int) -> np.ndarray:
    """Raw counter values as uint64 reduced modulo 2^bits (signed or unsigned readings)."""
    a = np.array(n, dtype=object) if isinstance(n, (list, tuple)) else np.asarray(n)
    kind = a.dtype.kind
    if kind == "b":
        raise ValueError(f"{name} must be integer counter values, got booleans {n!r}")
    if kind == "u":
        u = a.astype(_U64)
    elif kind == "i":
        u = a.astype(np.int64).astype(_U64)  # two's complement: congruent modulo 2^64
    elif kind == "f":
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite, got {n!r}")
        if np.any(a != np.round(a)) or np.any(np.abs(a) >= 2.0 ** 63):
            raise ValueError(f"{name} must be whole counter values, got {n!r}")
        u = a.astype(np.int64).astype(_U64)
    elif kind == "O":
        u = np.array([_one_count(name, x, n) for x in a.ravel()], dtype=_U64).reshape(a.shape)
    else:
        raise ValueError(f"{name} must be integer counter values, got {n!r}")
    if bits < 64:
        u = u & _U64((1 << bits) - 1)
    return u


def _wrap(n, n_prev, bits, ring):
    """Δn = ((n − n_prev + 2^(bits−1)) mod 2^bits) − 2^(bits−1) in the ring of n and n_prev:
    ``int`` (exact) or ``np.uint64`` (modulo 2^64, whose int64 reading is Δn since 2^bits divides 2^64)."""
    half, mask = ring(1 << (bits - 1)), ring((1 << bits) - 1)
    return ((n - n_prev + half) & mask) - half


def wrap_delta(n, n_prev, bits):
    """Signed increment of a wrapping ``bits``-wide counter from n_prev to n (docs/models.md §4).

    Δn = ((n − n_prev + 2^(bits−1)) mod 2^bits) − 2^(bits−1), in [−2^(bits−1), 2^(bits−1)),
    computed in integer arithmetic for any width 2..64. Readings may be unsigned
    (0..2^bits−1) or signed; they are taken modulo 2^bits. Give integer types (numpy
    integers or Python ints) for counters wider than 53 bits: floats are accepted only
    when whole. Returns int64, broadcast.
    """
    bits = _checks.integer("bits", bits, 2, 64)
    u = _counter("n", n, bits)
    u_prev = _counter("n_prev", n_prev, bits)
    with np.errstate(over="ignore"):
        d = np.asarray(_wrap(u, u_prev, bits, _U64)).astype(np.int64)
    return d[()] if d.ndim == 0 else d


def tick_bound(max_wheel_speed, cpr, dt):
    """Largest |Δn| [counts] a wheel turning at most ``max_wheel_speed`` [rad/s] makes in ``dt`` [s]."""
    return np.asarray(max_wheel_speed, dtype=float) * cpr / (2.0 * math.pi) * dt


def gap_ambiguous(gap, max_wheel_speed, cpr, bits):
    """True (per wheel) where a counter read ``gap`` [s] after the last reading may have wrapped unseen."""
    return tick_bound(max_wheel_speed, cpr, gap) >= float(1 << (bits - 1))


def _jacobian_rows(phi, dx, dy, dphi, method, xp):
    """Rows of (F_q, F_d) as nested lists of floats or broadcastable arrays (xp: math or numpy)."""
    if method == "euler":
        ang, s, ds, h = phi, 1.0, 0.0, 0.0
    elif method == "rk2":
        ang, s, ds, h = phi + 0.5 * dphi, 1.0, 0.0, 0.5
    else:
        ang, h = phi + 0.5 * dphi, 0.5
        s, ds = sinc_and_derivative(0.5 * dphi)
        ds = 0.5 * ds
    c, sn = xp.cos(ang), xp.sin(ang)
    gx = c * dx - sn * dy  # global displacement before scaling
    gy = sn * dx + c * dy
    F_q = [[1.0, 0.0, -s * gy], [0.0, 1.0, s * gx], [0.0, 0.0, 1.0]]
    F_d = [[s * c, -s * sn, -h * s * gy + ds * gx], [s * sn, s * c, h * s * gx + ds * gy], [0.0, 0.0, 1.0]]
    return F_q, F_d


def step_jacobians(q, dx, dy, dphi, method: str = "exact"):
    """Jacobians of ``body_step(q, dx, dy, dphi, method)``.

    Returns (F_q, F_d), shapes (..., 3, 3): derivatives of the new pose with
    respect to the pose q and to the body displacement (dx, dy, dphi).
    """
    check_method(method)
    q = np.asarray(q, dtype=float)
    if q.shape == (3,) and all(type(d) is float or np.ndim(d) == 0 for d in (dx, dy, dphi)):
        rows = _jacobian_rows(float(q[2]), float(dx), float(dy), float(dphi), method, math)
        return tuple(np.array(F) for F in rows)
    dx, dy, dphi = (np.asarray(a, dtype=float) for a in (dx, dy, dphi))
    phi, dx, dy, dphi = np.broadcast_arrays(q[..., 2], dx, dy, dphi)
    out = []
    for F in _jacobian_rows(phi, dx, dy, dphi, method, np):
        flat = np.broadcast_arrays(phi, *(e for row in F for e in row))[1:]
        out.append(np.stack(flat, -1).reshape(phi.shape + (3, 3)))
    return tuple(out)


def _scalars(**params):
    """Estimator geometry is one robot's: a batch of robots shares it (batch the counts)."""
    for name, value in params.items():
        if value is not None and np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar (one geometry per estimator), got shape {np.shape(value)}")


class EncoderOdometry:
    """Dead reckoning from ``len(wheels)`` wrapping wheel encoders through a drive's kinematics.

    Subclasses set ``wheels`` (the counts' last-axis order), ``aux`` (names of
    extra measured signals, e.g. the steering angle alpha [rad]) and
    ``_body(ds, **aux) -> (dx, dy, dphi)``, linear in the wheel ground
    displacements ds (shape (..., n_wheels)) [m].

    Before the first ``update`` (or ``reset``), the batch shape is unknown; the
    first update only latches the counts and sets pose and P to zero.
    Attributes after latching: ``pose`` (..., 3), ``P`` (..., 3, 3),
    ``total_counts`` (..., n_wheels) int64, ``distance`` (..., n_wheels) [m] net
    signed wheel travel, ``path_length`` (..., n_wheels) [m] travel summed in
    absolute value, and, after an update with dt, ``v`` (forward) [m/s],
    ``v_y`` (left) [m/s] and ``omega`` [rad/s] over the last step (None before).
    """

    wheels: tuple[str, ...] = ()
    aux: tuple[str, ...] = ()

    def __init__(self, r, cpr, bits, method="exact", k=1e-4):
        _scalars(r=r, cpr=cpr, k=k)
        self.r = _checks.positive("r", r)
        self.cpr = _checks.positive("cpr", cpr)
        self.bits = _checks.integer("bits", bits, 2, 64)
        self.method = check_method(method)
        self.k = _checks.nonnegative("k", k)
        self._last = None
        self._B = None
        self.pose = None
        self.P = None
        self.total_counts = None
        self.path_length = None
        self.v = self.v_y = self.omega = None
        self.max_wheel_speed = None  # [rad/s], scalar or per wheel: enables the gap check of update
        self.wrap_ambiguous = 0
        self.distance_uncertain = False

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    def _counts(self, counts) -> np.ndarray:
        a = np.asarray(counts)
        m = self.n_wheels
        if a.ndim == 0 or a.shape[-1] != m:
            raise ValueError(f"counts must have shape (..., {m}) = [{', '.join(self.wheels)}], "
                             f"got shape {a.shape}")
        if self._last is not None and a.shape != self._last.shape:
            raise ValueError(f"counts must keep the latched shape {self._last.shape}, got {a.shape}")
        return _counter("counts", counts, self.bits)

    def reset(self, counts, pose=None, P=None):
        """Latch raw counts as the zero of motion; set pose (default 0) and covariance (default 0)."""
        self._last = None
        u = self._counts(counts)
        batch = u.shape[:-1]
        pose = np.zeros(3) if pose is None else _checks.finite("pose", pose)
        if np.shape(pose)[-1:] != (3,):
            raise ValueError(f"pose must have shape (..., 3), got {np.shape(pose)}")
        P = np.zeros((3, 3)) if P is None else _checks.finite("P", P)
        if np.shape(P)[-2:] != (3, 3):
            raise ValueError(f"P must have shape (..., 3, 3), got {np.shape(P)}")
        try:
            self.pose = np.array(np.broadcast_to(pose, batch + (3,)), dtype=float)
        except ValueError:
            raise ValueError(f"pose must broadcast to {batch + (3,)}, got shape {np.shape(pose)}") from None
        try:
            self.P = np.array(np.broadcast_to(P, batch + (3, 3)), dtype=float)
        except ValueError:
            raise ValueError(f"P must broadcast to {batch + (3, 3)}, got shape {np.shape(P)}") from None
        self.total_counts = np.zeros(u.shape, dtype=np.int64)
        self.path_length = np.zeros(u.shape)
        self.v = self.v_y = self.omega = None
        self._last = u
        return self.pose

    @property
    def distance(self):
        """Net signed travel of each wheel [m] from the cumulative integer counts."""
        if self.total_counts is None:
            return None
        return self.r * (2.0 * math.pi) * self.total_counts / self.cpr

    def _aux(self, aux: dict) -> dict:
        missing = [a for a in self.aux if a not in aux]
        extra = [a for a in aux if a not in self.aux]
        if missing or extra:
            want = ", ".join(self.aux) if self.aux else "none"
            raise ValueError(f"{type(self).__name__}.update needs signals ({want}); "
                             f"missing {missing}, unexpected {extra}")
        return {a: _checks.finite(a, aux[a]) for a in self.aux}

    def _body(self, ds, **aux):
        raise NotImplementedError

    def update(self, counts, dt=None, gap=None, **aux):
        """Advance by the encoder increments since the last call; returns the pose (..., 3).

        counts: raw counter values (..., n_wheels) in the order ``wheels``; dt [s]
        (optional) gives v, v_y, omega; gap [s] (optional, default dt): time since
        the previous reading, checked against ``max_wheel_speed`` for unseen
        wraps (module docstring); aux: the estimator's extra signals over the step
        (e.g. alpha [rad]).
        """
        aux = self._aux(aux)
        if dt is not None:
            dt = _checks.positive("dt", dt)
        if self._last is None:
            return self.reset(counts)
        u = self._counts(counts)
        for name, val in aux.items():
            try:
                fits = np.broadcast_shapes(np.shape(val), u.shape[:-1]) == u.shape[:-1]
            except ValueError:
                fits = False
            if not fits:
                raise ValueError(f"{name} must broadcast to the batch shape {u.shape[:-1]}, "
                                 f"got shape {np.shape(val)}")
        ds = self._wheel_travel(u)
        body = self._body(ds, **aux)
        if u.ndim == 1:
            dx, dy, dphi = (float(a) for a in body)
        else:
            dx, dy, dphi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in body))
        F_q, F_d = step_jacobians(self.pose, dx, dy, dphi, self.method)
        if u.ndim == 1 and not self.aux:  # constant: _body is linear and has no other input
            if self._B is None:
                self._B = self._wheel_jacobian(ds.shape, aux)
            B = self._B
        else:
            B = self._wheel_jacobian(ds.shape, aux)
        G = F_d @ B
        Q = self.k * np.abs(ds)
        Q = Q + self._gap_variance(ds.shape, dt if gap is None else gap)
        self.P = F_q @ self.P @ np.swapaxes(F_q, -1, -2) + (G * Q[..., None, :]) @ np.swapaxes(G, -1, -2)
        self.pose = body_step(self.pose, dx, dy, dphi, self.method)
        if dt is not None:
            self.v, self.v_y, self.omega = dx / dt, dy / dt, dphi / dt
        return self.pose

    def _gap_variance(self, shape, gap):
        """Extra slip variance [m²] per wheel (shape ``shape``) for a reading ``gap`` [s] after the last
        one: the counter ranges it may have wrapped through unseen (module docstring); counts the
        step in ``wrap_ambiguous`` and sets ``distance_uncertain``. 0 without gap or max_wheel_speed."""
        if gap is None or self.max_wheel_speed is None:
            return 0.0
        amb = np.broadcast_to(gap_ambiguous(gap, self.max_wheel_speed, self.cpr, self.bits), shape)
        if not np.any(amb):
            return 0.0
        self.wrap_ambiguous += 1
        self.distance_uncertain = True
        reach = tick_bound(self.max_wheel_speed, self.cpr, gap) / float(1 << self.bits)
        wraps = np.where(np.isfinite(reach), np.maximum(reach, 1.0), 1.0)  # counter ranges possible
        span = self.r * 2.0 * math.pi * float(1 << self.bits) / self.cpr
        return np.where(amb, (wraps * span) ** 2, 0.0)

    def _wheel_travel(self, u) -> np.ndarray:
        """Latch the counter readings u (from ``_counts``); the wheels' ground travel since the last
        ones [m], added to ``total_counts`` and ``path_length``."""
        if u.ndim == 1:  # one robot: exact Python-int counter arithmetic, no array temporaries
            dn = np.array([_wrap(a, b, self.bits, int) for a, b in zip(u.tolist(), self._last.tolist())],
                          dtype=np.int64)
        else:
            dn = wrap_delta(u, self._last, self.bits)
        self._last = u
        self.total_counts = self.total_counts + dn
        ds = self.r * (2.0 * math.pi) * np.asarray(dn, dtype=float) / self.cpr
        self.path_length = self.path_length + np.abs(ds)
        return ds

    def _wheel_jacobian(self, shape, aux) -> np.ndarray:
        """∂(dx, dy, dphi)/∂ds, shape (..., 3, n_wheels): ``_body`` of the unit displacements."""
        m = self.n_wheels
        e = np.broadcast_to(np.eye(m), shape[:-1] + (m, m))  # e[..., i, :] = unit travel of wheel i
        cols = self._body(e, **{k: np.asarray(a)[..., None] for k, a in aux.items()})
        return np.stack(np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in cols)), -2)


class DiffDriveOdometry(EncoderOdometry):
    """Differential-drive odometry from left/right wheel encoders (docs/models.md §2, §4).

    r: wheel radius [m]; L: wheel separation [m]; cpr: counts per wheel
    revolution; bits: counter width (2..64); method: euler|rk2|exact; k: slip
    variance per metre of wheel travel [m]. counts = [count_L, count_R].
    """

    wheels = ("count_L", "count_R")

    def __init__(self, r, L, cpr, bits, method="exact", k=1e-4):
        _scalars(L=L)
        self.drive = DiffDrive(r, L)
        super().__init__(r, cpr, bits, method, k)
        self.L = self.drive.L

    def _body(self, ds):
        return self.drive.twist(ds[..., 0] / self.r, ds[..., 1] / self.r)


class TrackedOdometry(EncoderOdometry):
    """Skid-steer odometry from the two sprocket encoders through ``tracked.Tracked`` (docs/models.md §8).

    r: sprocket radius [m] (track travel r·Δθ); B, chi, x_v, y_l, y_r as ``Tracked``:
    odometry is only as good as the slip parameters. counts = [count_L, count_R].
    """

    wheels = ("count_L", "count_R")

    def __init__(self, r, B, cpr, bits, chi=1.0, x_v=0.0, y_l=None, y_r=None, method="exact", k=1e-4):
        from .tracked import Tracked
        _scalars(B=B, chi=chi, x_v=x_v, y_l=y_l, y_r=y_r)
        self.drive = Tracked(r, B, chi=chi, x_v=x_v, y_l=y_l, y_r=y_r)
        super().__init__(r, cpr, bits, method, k)

    def _body(self, ds):
        return self.drive.twist(ds[..., 0] / self.r, ds[..., 1] / self.r)


class BicycleOdometry(EncoderOdometry):
    """Bicycle odometry from the driven wheel's encoder and the measured steering angle (docs/models.md §6).

    drive="front": the encoder is on the steered wheel (``BicycleFront``); drive="rear": on
    the rear wheel (``BicycleRear``, alpha saturated at ±alpha_max). d: wheelbase [m];
    r: radius of the encoder wheel [m]. counts = [count] (shape (..., 1));
    ``update(counts, alpha=..., dt=None)`` with alpha [rad] over the step.
    """

    wheels = ("count",)
    aux = ("alpha",)

    def __init__(self, d, r, cpr, bits, drive="front", alpha_max=1.4, method="exact", k=1e-4):
        from .bicycle import BicycleFront, BicycleRear
        _checks.choice("drive", drive, ("front", "rear"))
        _scalars(d=d, alpha_max=alpha_max)
        self.drive = BicycleFront(d) if drive == "front" else BicycleRear(d, alpha_max)
        super().__init__(r, cpr, bits, method, k)

    def _body(self, ds, alpha):
        return self.drive.twist(ds[..., 0], alpha)


class TricycleOdometry(EncoderOdometry):
    """Tricycle odometry (docs/models.md §6), from one of two encoder sets.

    encoders="steered": one encoder on the steered wheel (radius r_s, default r) plus the
    steering angle: counts (..., 1) = [count_S], ``update(counts, alpha=...)``; the steered
    wheel's travel fixes the motion whichever wheel is driven (``Tricycle(drive="front")``).
    encoders="rear": the two rear-wheel encoders (radius r, track l), counts (..., 2) =
    [count_RL, count_RR]; the rear axle is a differential drive, no steering angle needed.
    """

    def __init__(self, d, l, r, cpr, bits, encoders="steered", r_s=None, method="exact", k=1e-4):
        from .bicycle import Tricycle
        self.encoders = _checks.choice("encoders", encoders, ("steered", "rear"))
        _scalars(d=d, l=l, r_s=r_s)
        self.drive = Tricycle(d, l, r, drive="front")
        if encoders == "steered":
            self.wheels, self.aux = ("count_S",), ("alpha",)
            r_enc = r if r_s is None else r_s
        else:
            self.wheels, self.aux = ("count_RL", "count_RR"), ()
            self._axle = DiffDrive(r, l)
            r_enc = r
        super().__init__(r_enc, cpr, bits, method, k)

    def _body(self, ds, alpha=None):
        if self.encoders == "steered":
            return self.drive.twist(ds[..., 0], alpha)
        return self._axle.twist(ds[..., 0] / self.r, ds[..., 1] / self.r)


class AckermannOdometry(EncoderOdometry):
    """Car odometry from the rear-wheel encoders and the mean steering angle (docs/models.md §7).

    Travel of the rear-axle midpoint is the mean of the rear wheels' travel; the heading
    change follows from the steering angle through ``Ackermann.forward`` (heading="steering",
    alpha saturated at ±alpha_max) or from the rear wheels' difference over the track l
    (heading="encoders", alpha unused). counts = [count_RL, count_RR];
    ``update(counts, alpha=..., dt=None)``.
    """

    wheels = ("count_RL", "count_RR")
    aux = ("alpha",)

    def __init__(self, d, l, r, cpr, bits, alpha_max=0.6, heading="steering", method="exact", k=1e-4):
        from .ackermann import Ackermann
        self.heading = _checks.choice("heading", heading, ("steering", "encoders"))
        self.aux = ("alpha",) if heading == "steering" else ()
        _scalars(d=d, l=l, alpha_max=alpha_max)
        self.drive = Ackermann(d, l, r, alpha_max)
        self._axle = DiffDrive(r, l)
        super().__init__(r, cpr, bits, method, k)

    def _body(self, ds, alpha=None):
        if self.heading == "encoders":
            return self._axle.twist(ds[..., 0] / self.r, ds[..., 1] / self.r)
        return self.drive.twist(0.5 * (ds[..., 0] + ds[..., 1]), alpha)


class MecanumOdometry(EncoderOdometry):
    """Mecanum odometry from four wheel encoders through ``omni.Mecanum`` (docs/models.md §8).

    r, l_x, l_y as ``Mecanum``; counts = [count_FL, count_FR, count_RL, count_RR].
    """

    wheels = ("count_FL", "count_FR", "count_RL", "count_RR")

    def __init__(self, r, l_x, l_y, cpr, bits, method="exact", k=1e-4):
        from .omni import Mecanum
        _scalars(l_x=l_x, l_y=l_y)
        self.drive = Mecanum(r, l_x, l_y)
        super().__init__(r, cpr, bits, method, k)

    def _body(self, ds):
        return self.drive.twist(*(ds[..., i] / self.r for i in range(4)))


class OmniOdometry(EncoderOdometry):
    """Omni-wheel odometry from n encoders through ``omni.Omni`` (least squares for n > 3).

    r, R_b, theta_0, n as ``Omni``; counts = [count_0, ..., count_{n-1}], shape (..., n).
    """

    def __init__(self, r, R_b, cpr, bits, theta_0=0.0, n=3, method="exact", k=1e-4):
        from .omni import Omni
        _scalars(R_b=R_b, theta_0=theta_0)
        self.drive = Omni(r, R_b, theta_0, n)
        self.wheels = tuple(f"count_{i}" for i in range(self.drive.n))
        super().__init__(r, cpr, bits, method, k)

    def _body(self, ds):
        return self.drive.twist(ds / self.r)


ESTIMATORS = {c.__name__: c for c in (DiffDriveOdometry, TrackedOdometry, BicycleOdometry, TricycleOdometry,
                                      AckermannOdometry, MecanumOdometry, OmniOdometry)}
"""The estimator classes by name: what a mapping file's ``drive.odometry`` may name."""
