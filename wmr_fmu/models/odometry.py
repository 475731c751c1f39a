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
from pathlib import Path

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


def _arc_terms(phi, dphi, method):
    """(heading of the chord, chord scale s, ds/d(dphi), d(ang)/d(dphi)) of one step of ``method``."""
    if method == "euler":
        return phi, 1.0, 0.0, 0.0
    if method == "rk2":
        return phi + 0.5 * dphi, 1.0, 0.0, 0.5
    s, ds = sinc_and_derivative(0.5 * dphi)
    return phi + 0.5 * dphi, s, 0.5 * ds, 0.5


def _jacobian_rows(phi, dx, dy, dphi, method, xp):
    """Rows of (F_q, F_d) as nested lists of floats or broadcastable arrays (xp: math or numpy)."""
    ang, s, ds, h = _arc_terms(phi, dphi, method)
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


_METHOD = {"euler": 0, "rk2": 1, "exact": 2}


def _chord_step(phi, dphi, dx, dy, method):
    """The world-frame chord of one step and its Jacobian terms in float arithmetic (docs/models.md).

    Returns (s, gx, gy, a, b, f00, f01, f02, f10, f11, f12): the pose moves by s (gx, gy); a, b are
    the heading columns of F_q; f.. are the rows of F_d for the body displacement (dx, dy, dphi)."""
    ang, s, ds, h = _arc_terms(phi, dphi, method)
    c, sn = math.cos(ang), math.sin(ang)
    gx = c * dx - sn * dy
    gy = sn * dx + c * dy
    return (s, gx, gy, -s * gy, s * gx, s * c, -s * sn, -h * s * gy + ds * gx,
            s * sn, s * c, h * s * gx + ds * gy)


def _scalar_step(x, y, phi, P6, dx, dy, dphi, B, Q, method):
    """One step of pose and covariance in float arithmetic (operations of odometry_kernel.c).

    P6 = [p00, p01, p02, p11, p12, p22]; B: 3 rows of n_wheels; Q: per-wheel variances.
    Returns ((x, y, phi), P6)."""
    s, gx, gy, a, b, f00, f01, f02, f10, f11, f12 = _chord_step(phi, dphi, dx, dy, method)
    p00, p01, p02, p11, p12, p22 = P6
    m02 = p02 + a * p22
    m12 = p12 + b * p22
    n00 = (p00 + a * p02) + a * m02
    n01 = (p01 + a * p12) + b * m02
    n11 = (p11 + b * p12) + b * m12
    n02, n12, n22 = m02, m12, p22
    for b0, b1, b2, q in zip(B[0], B[1], B[2], Q):
        g0 = f00 * b0 + f01 * b1 + f02 * b2
        g1 = f10 * b0 + f11 * b1 + f12 * b2
        g2 = b2
        n00 = n00 + g0 * g0 * q
        n01 = n01 + g0 * g1 * q
        n02 = n02 + g0 * g2 * q
        n11 = n11 + g1 * g1 * q
        n12 = n12 + g1 * g2 * q
        n22 = n22 + g2 * g2 * q
    pose = (x + s * gx, y + s * gy, phi + dphi)
    return pose, [n00, n01, n02, n11, n12, n22]


def _full(P6):
    """(..., 6) upper triangles to (..., 3, 3) symmetric matrices."""
    P6 = np.asarray(P6, dtype=float)
    i = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])
    return P6[..., i]


_KERNEL = Path(__file__).with_name("odometry_kernel.c")
_CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off")
_lib = None
_lib_tried = False


def _kernel_lib():
    """The compiled recurrence (built once per source content into the user cache), or None."""
    global _lib, _lib_tried
    if _lib is not None or _lib_tried:
        return _lib
    _lib_tried = True
    import ctypes
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile
    cc = os.environ.get("CC", "cc")
    try:
        src = _KERNEL.read_bytes()
    except OSError:
        return None
    key = hashlib.sha256(src + repr((cc, _CFLAGS)).encode()).hexdigest()[:20]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wmr_fmu"
    so = cache / f"odometry-{key}.so"
    if not so.is_file():
        if shutil.which(cc) is None:
            return None
        try:
            so.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=so.parent) as d:
                tmp = Path(d) / so.name
                r = subprocess.run([cc, *_CFLAGS, "-o", str(tmp), str(_KERNEL), "-lm"], capture_output=True)
                if r.returncode != 0:
                    return None
                os.replace(tmp, so)
        except OSError:
            return None
    lib = ctypes.CDLL(str(so))
    p, i64 = ctypes.c_void_p, ctypes.c_int64
    lib.wmr_odometry_run.restype = None
    lib.wmr_odometry_run.argtypes = [i64, i64, ctypes.c_int, p, p, p, p, i64, p, p, p]
    f64, i32 = ctypes.c_double, ctypes.c_int
    lib.wmr_gyro_run.restype = None
    lib.wmr_gyro_run.argtypes = [i64, i64, i32, i32, f64, f64, f64, f64, p, p, p, i64, p, p]
    _lib = lib
    return lib


def _run_series(n, m, method, pose, P6, d, B, b_step, Q, poses_out, P_out):
    """The recurrence over n steps: compiled when a C compiler is there, else ``_scalar_step``
    in a loop (the same numbers). pose (3,), P6 (6,) are updated in place."""
    lib = _kernel_lib() if n > 8 else None
    if lib is not None and poses_out.flags.c_contiguous and P_out.flags.c_contiguous:
        lib.wmr_odometry_run(n, m, method, pose.ctypes.data, P6.ctypes.data, d.ctypes.data, B.ctypes.data,
                             b_step, Q.ctypes.data, poses_out.ctypes.data, P_out.ctypes.data)
        return
    name = {v: k for k, v in _METHOD.items()}[method]
    x, y, phi = (float(a) for a in pose)
    p6 = [float(a) for a in P6]
    Bl = B.reshape(-1, 3, m).tolist() if b_step else [B.tolist()]
    for k, (dk, qk) in enumerate(zip(d.tolist(), Q.tolist())):
        (x, y, phi), p6 = _scalar_step(x, y, phi, p6, dk[0], dk[1], dk[2], Bl[k if b_step else 0], qk, name)
        poses_out[k] = (x, y, phi)
        P_out[k] = p6
    pose[:] = (x, y, phi)
    P6[:] = p6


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
            return self._update_one(ds, [float(a) for a in body], aux, dt, gap)
        dx, dy, dphi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in body))
        F_q, F_d = step_jacobians(self.pose, dx, dy, dphi, self.method)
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

    def _slip_q(self, ds, gap):
        """Per-wheel variance [m²] of a step: slip k|Δs|, plus the unseen counter ranges when
        ``gap`` [s] is too long for the counters; counts ``wrap_ambiguous`` per ambiguous step.
        gap: a scalar or None (one step), or (n,) with NaN for none (``run``: row k is step k)."""
        Q = self.k * np.abs(ds)
        if np.ndim(gap) == 0:
            if gap is None or self.max_wheel_speed is None or not self._maybe_ambiguous(gap):
                return Q  # = Q + 0.0 of _gap_variance
            return Q + self._gap_variance(ds.shape, gap)
        if self.max_wheel_speed is None:
            return Q
        g = np.asarray(gap, dtype=float)[:, None]
        amb = np.broadcast_to(gap_ambiguous(g, self.max_wheel_speed, self.cpr, self.bits), ds.shape)
        if np.any(amb):
            self.wrap_ambiguous += int(np.count_nonzero(amb.any(axis=-1)))
            self.distance_uncertain = True
            reach = tick_bound(self.max_wheel_speed, self.cpr, g) / float(1 << self.bits)
            wraps = np.where(np.isfinite(reach), np.maximum(reach, 1.0), 1.0)  # counter ranges possible
            span = self.r * 2.0 * math.pi * float(1 << self.bits) / self.cpr
            Q = Q + np.where(amb, (wraps * span) ** 2, 0.0)
        return Q

    def _maybe_ambiguous(self, gap) -> bool:
        """``gap_ambiguous`` for any wheel, in float arithmetic (the same operations)."""
        w = self.max_wheel_speed
        half = float(1 << (self.bits - 1))
        ws = w.tolist() if isinstance(w, np.ndarray) else w
        if isinstance(ws, (list, tuple)):
            return any(float(x) * self.cpr / (2.0 * math.pi) * gap >= half for x in ws)
        return float(ws) * self.cpr / (2.0 * math.pi) * gap >= half

    def _const_B(self, aux):
        if self._B is None:  # constant: _body is linear and has no other input
            self._B = self._wheel_jacobian((self.n_wheels,), aux)
        return self._B

    def _update_one(self, ds, body, aux, dt, gap):
        """One robot's step in scalar float arithmetic (``_scalar_step``; the operations of
        ``odometry_kernel.c``, so ``run`` gives the same numbers)."""
        B = self._const_B(aux) if not self.aux else self._wheel_jacobian(ds.shape, aux)
        Q = self._slip_q(ds, dt if gap is None else gap)
        P = self.P
        P6 = [float(P[0, 0]), float(P[0, 1]), float(P[0, 2]), float(P[1, 1]), float(P[1, 2]), float(P[2, 2])]
        x, y, phi = (float(a) for a in self.pose)
        dx, dy, dphi = body
        pose, P6 = _scalar_step(x, y, phi, P6, dx, dy, dphi, B.tolist(), Q.tolist(), self.method)
        self.P = _full(np.array(P6))
        self.pose = np.array(pose)
        if dt is not None:
            self.v, self.v_y, self.omega = dx / dt, dy / dt, dphi / dt
        return self.pose

    def run(self, counts, dt=None, gap=None, **aux):
        """``update`` over a series of n samples of one robot at once; returns (poses (n, 3), P (n, 3, 3)).

        counts: (n, n_wheels) raw readings; dt, gap: (n,) [s] per sample, NaN where ``update``
        would get None (default: all None); aux: (n,) arrays (or scalars) of the extra signals.
        Leaves the estimator as n ``update`` calls would, with the same numbers (pose and P
        through the compiled recurrence ``odometry_kernel.c`` = ``_scalar_step``; the body
        displacements through ``_body`` on the whole series). ``self.steps`` keeps the series'
        body displacements dx, dy, dphi [m, m, rad] and cumulative ``total_counts``.
        """
        a = np.asarray(counts)
        m = self.n_wheels
        if a.ndim != 2 or a.shape[1] != m:
            raise ValueError(f"counts must have shape (n, {m}) = [{', '.join(self.wheels)}], got shape {a.shape}")
        n = a.shape[0]
        if self._last is not None and self._last.shape != (m,):
            raise ValueError(f"run is for one robot: the estimator is latched with shape {self._last.shape}")
        dt = np.full(n, np.nan) if dt is None else np.broadcast_to(np.asarray(dt, dtype=float), (n,))
        gap = np.full(n, np.nan) if gap is None else np.broadcast_to(np.asarray(gap, dtype=float), (n,))
        if np.any(dt <= 0):
            raise ValueError(f"dt must be positive (or NaN: none), got {dt[dt <= 0][0]!r}")
        aux = self._aux(aux)
        aux = {k: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for k, v in aux.items()}
        poses, P = np.zeros((n, 3)), np.zeros((n, 6))
        i0 = 0
        if n and self._last is None:
            self.reset(a[0])
            i0 = 1
        if n > i0:
            dx, dy, dphi, B, b_step, Q, tc = self._series_steps(a[i0:], dt[i0:], gap[i0:],
                                                                {k: v[i0:] for k, v in aux.items()})
            d = np.ascontiguousarray(np.stack([dx, dy, dphi], -1))
            P0 = self.P
            P6 = np.array([P0[0, 0], P0[0, 1], P0[0, 2], P0[1, 1], P0[1, 2], P0[2, 2]], dtype=float)
            pose = np.array(self.pose, dtype=float)
            _run_series(n - i0, m, _METHOD[self.method], pose, P6, d, B, b_step, Q, poses[i0:], P[i0:])
            self.pose, self.P = pose, _full(P6)
            with_dt = np.flatnonzero(~np.isnan(dt[i0:]))
            if with_dt.size:
                j = with_dt[-1]
                t = float(dt[i0 + j])
                self.v, self.v_y, self.omega = float(dx[j]) / t, float(dy[j]) / t, float(dphi[j]) / t
            self.steps = {"dx": dx, "dy": dy, "dphi": dphi, "total_counts": tc}
        else:
            self.steps = {"dx": np.zeros(0), "dy": np.zeros(0), "dphi": np.zeros(0),
                          "total_counts": np.zeros((0, m), dtype=np.int64)}
        return poses, _full(P)

    def _series_steps(self, counts, dt, gap, aux):
        """The steps of ``run`` from the latched state over the raw readings counts (n, n_wheels):
        latches them (``total_counts``, ``path_length``, ``wrap_ambiguous`` as n ``update`` calls) and
        returns (dx, dy, dphi (n,), B (n, 3, m) or (3, m), its row stride (0: one B), Q (n, m) slip +
        outage variances, cumulative total_counts (n, m)); gap NaN means dt (``update``'s None)."""
        n, m = counts.shape[0], self.n_wheels
        u = _counter("counts", counts, self.bits)
        prev = np.concatenate([self._last[None, :], u[:-1]])
        dn = wrap_delta(u, prev, self.bits)
        self._last = u[-1].copy()
        tc = self.total_counts + np.cumsum(dn, axis=0)
        self.total_counts = tc[-1].copy()
        ds = self.r * (2.0 * math.pi) * np.asarray(dn, dtype=float) / self.cpr
        self.path_length = np.cumsum(np.concatenate([self.path_length[None, :], np.abs(ds)]), axis=0)[-1]
        dx, dy, dphi = (np.ascontiguousarray(np.broadcast_to(np.asarray(b, dtype=float), (n,)))
                        for b in self._body(ds, **aux))
        if self.aux:
            B, b_step = np.ascontiguousarray(self._wheel_jacobian(ds.shape, aux)), 3 * m
        else:
            B, b_step = np.ascontiguousarray(self._const_B(aux)), 0
        g = np.where(np.isnan(gap), dt, gap)
        Q = np.ascontiguousarray(self._slip_q(ds, g), dtype=float)
        return dx, dy, dphi, B, b_step, Q, tc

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
