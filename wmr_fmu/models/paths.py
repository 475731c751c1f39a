"""Reference paths, inverse kinematics along them, turn–drive–turn, trajectories (docs/models.md §5).

A path is (x(t), y(t)) [m] in the global frame as a function of time t [s]. The
robot starts on it with its heading along the velocity, exact model, no slip:

    v = ±√(ẋ² + ẏ²),  φ = atan2(ẏ, ẋ) (+π when reversing),
    ω = (ẋÿ − ẏẍ)/(ẋ² + ẏ²),  κ = ω/v,

and the drive's inverse kinematics turns (v, ω) into its inputs (``drive_inputs``).
Built-in paths have analytic derivatives (``Line``, ``Circle``, ``Lemniscate``, a
figure-eight with nonzero speed everywhere); ``SampledPath`` takes a user's samples
and differentiates numerically. Headings are continuous (never wrapped).
A built-in path is written in a local frame, starting at its origin, and placed by
``pose0`` = (x0, y0, φ0): local origin at (x0, y0), local x axis along φ0. Line and
circle start with local heading 0 (so the start pose is pose0), the lemniscate with π/4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .ackermann import Ackermann
from .bicycle import BicycleSteerRate, Tricycle
from .diffdrive import DiffDrive
from .omni import Mecanum, Omni
from .tracked import Tracked

SHAPES = ("line", "circle", "lemniscate")


def _time(t):
    return np.asarray(_checks.finite("t", t), dtype=float)


def _pose0(pose0):
    p = np.asarray(_checks.finite("pose0", pose0), dtype=float)
    if p.shape != (3,):
        raise ValueError(f"pose0 must be (x0, y0, phi0), got shape {p.shape}")
    return p


def ik_from_derivatives(dx, dy, ddx, ddy, dddx=None, dddy=None, reverse=False):
    """(v, omega, kappa, kappa_dot) from the first three time derivatives of (x, y).

    v [m/s] (negative when ``reverse``), omega [rad/s], kappa = omega/v [1/m] in the
    robot frame, kappa_dot = dκ/dt [1/(m s)] (None without third derivatives).
    Raises ValueError where the path speed is zero (heading undefined).
    """
    s2 = dx * dx + dy * dy
    if np.any(s2 == 0):
        raise ValueError("path speed must be nonzero: the heading is undefined where ẋ = ẏ = 0")
    speed = np.sqrt(s2)
    cross = dx * ddy - dy * ddx
    omega = cross / s2
    sgn = -1.0 if reverse else 1.0
    kappa = sgn * cross / (s2 * speed)
    kappa_dot = None
    if dddx is not None:
        dcross = dx * dddy - dy * dddx
        kappa_dot = sgn * (dcross * s2 - 3.0 * cross * (dx * ddx + dy * ddy)) / (s2 * s2 * speed)
    return sgn * speed, omega, kappa, kappa_dot


class Path:
    """Base of the analytic paths: a local curve placed by the rigid motion ``pose0``.

    Subclasses give ``_local(t) -> (p, dp, ddp, dddp)`` (each a pair of arrays) and
    ``_local_heading(t)`` (continuous).
    """

    period = None

    def __init__(self, pose0=(0.0, 0.0, 0.0)):
        self.pose0 = _pose0(pose0)
        self._rot = float(self.pose0[2])

    def derivatives(self, t):
        """(p, dp, ddp, dddp): position and its first three time derivatives, each (..., 2)."""
        t = _time(t)
        c, s = math.cos(self._rot), math.sin(self._rot)
        out = []
        for i, (a, b) in enumerate(self._local(t)):
            a, b = np.broadcast_arrays(a, b)
            g = np.stack([c * a - s * b, s * a + c * b], -1)
            out.append(g + self.pose0[:2] if i == 0 else g)
        return tuple(out)

    def heading(self, t):
        """Continuous heading of the path velocity [rad]."""
        return self._local_heading(_time(t)) + self._rot

    def ik(self, t, reverse=False):
        """Inverse kinematics at times t: dict x, y, phi, v, omega, kappa, kappa_dot."""
        p, d1, d2, d3 = self.derivatives(t)
        v, omega, kappa, kappa_dot = ik_from_derivatives(
            d1[..., 0], d1[..., 1], d2[..., 0], d2[..., 1], d3[..., 0], d3[..., 1], reverse)
        phi = self.heading(t) + (math.pi if reverse else 0.0)
        return dict(x=p[..., 0], y=p[..., 1], phi=np.broadcast_to(phi, v.shape) + 0.0,
                    v=v, omega=omega, kappa=kappa, kappa_dot=kappa_dot)


class Line(Path):
    """Straight line at constant speed [m/s] (> 0) from pose0 along φ0."""

    def __init__(self, speed, pose0=(0.0, 0.0, 0.0)):
        self.speed = _checks.positive("speed", speed)
        super().__init__(pose0)

    def _local(self, t):
        z = np.zeros_like(t)
        return (self.speed * t, z), (self.speed + z, z), (z, z), (z, z)

    def _local_heading(self, t):
        return np.zeros_like(t)


class Circle(Path):
    """Circle of signed radius R [m] (R > 0 turns left) at constant speed [m/s] (> 0).

    Local form x = R sin(Ωt), y = R(1 − cos Ωt) with Ω = speed/R: v = speed, κ = 1/R,
    heading Ωt. Give speed or period (time for one lap, speed = 2π|R|/period).
    """

    def __init__(self, R, speed=None, period=None, pose0=(0.0, 0.0, 0.0)):
        self.R = _checks.finite("R", R)
        if self.R == 0:
            raise ValueError(f"R must be nonzero (signed radius), got {R!r}")
        if (speed is None) == (period is None):
            raise ValueError(f"give exactly one of speed and period, got speed={speed!r}, period={period!r}")
        if speed is None:
            self.period = _checks.positive("period", period)
            self.speed = 2.0 * math.pi * abs(self.R) / self.period
        else:
            self.speed = _checks.positive("speed", speed)
            self.period = 2.0 * math.pi * abs(self.R) / self.speed
        self.Omega = self.speed / self.R
        super().__init__(pose0)

    def _local(self, t):
        R, W = self.R, self.Omega
        s, c = np.sin(W * t), np.cos(W * t)
        return ((R * s, R * (1 - c)), (R * W * c, R * W * s), (-R * W * W * s, R * W * W * c),
                (-R * W ** 3 * c, -R * W ** 3 * s))

    def _local_heading(self, t):
        return self.Omega * t


class Lemniscate(Path):
    """Figure-eight (lemniscate of Gerono) of half-width a [m]: x = a sin u, y = (a/2) sin 2u, u = 2πt/period.

    Its speed aΩ√(cos²u + cos²2u) is never zero (cos u = 0 forces cos 2u = −1), so
    heading and curvature are defined everywhere. The velocity never points along the
    local +y axis, which makes φ = −π/2 + atan2(cos u, −cos 2u) continuous. The first
    lobe is the right one, driven clockwise. Give period or mean speed (lap length /
    period).
    """

    def __init__(self, a, period=None, speed=None, pose0=(0.0, 0.0, 0.0)):
        self.a = _checks.positive("a", a)
        if (speed is None) == (period is None):
            raise ValueError(f"give exactly one of speed and period, got speed={speed!r}, period={period!r}")
        if speed is None:
            self.period = _checks.positive("period", period)
        else:
            self.period = self.lap_length() / _checks.positive("speed", speed)
        self.Omega = 2.0 * math.pi / self.period
        super().__init__(pose0)

    def lap_length(self):
        """Length of one lap [m] (periodic trapezoid rule: spectrally accurate)."""
        u = np.linspace(0.0, 2.0 * math.pi, 4096, endpoint=False)
        return float(self.a * np.mean(np.hypot(np.cos(u), np.cos(2 * u))) * 2.0 * math.pi)

    def _local(self, t):
        a, W = self.a, self.Omega
        u = W * t
        s1, c1, s2, c2 = np.sin(u), np.cos(u), np.sin(2 * u), np.cos(2 * u)
        return ((a * s1, 0.5 * a * s2), (a * W * c1, a * W * c2), (-a * W * W * s1, -2 * a * W * W * s2),
                (-a * W ** 3 * c1, -4 * a * W ** 3 * c2))

    def _local_heading(self, t):
        u = self.Omega * t
        return -0.5 * math.pi + np.arctan2(np.cos(u), -np.cos(2 * u))


def _derivatives_5pt(t, f):
    """First three derivatives of samples f (..., n) at strictly increasing t (n,), n >= 5.

    Each sample uses the 5 nearest samples (shifted inwards at the ends) and the weights
    that are exact for quartics (the local Taylor system), so on any spacing the errors
    are O(h⁴), O(h³), O(h²) for the first, second and third derivative, ends included.
    """
    n = t.size
    idx = np.clip(np.arange(n) - 2, 0, n - 5)[:, None] + np.arange(5)
    dt = t[idx] - t[:, None]
    h = np.max(np.abs(dt), axis=1)
    k = np.arange(5)
    V = (dt / h[:, None])[:, None, :] ** k[None, :, None] / np.array([1, 1, 2, 6, 24.0])[None, :, None]
    W = np.linalg.solve(V, np.broadcast_to(np.eye(5), V.shape))  # W[i, j, m]: weight of point j for d^m/dt^m
    fi = f[..., idx]  # (..., n, 5)
    return tuple(np.einsum("...nj,nj->...n", fi, W[:, :, m]) / h ** m for m in (1, 2, 3))


class SampledPath:
    """A user's path sampled at strictly increasing times t [s]: positions x, y [m].

    Derivatives are 5-point finite differences on the given spacing (``_derivatives_5pt``),
    the heading is the unwrapped angle of the velocity. ``ik(t)`` interpolates linearly
    between samples (``ik()`` returns the samples).
    """

    def __init__(self, t, x, y):
        t, x, y = (np.asarray(_checks.finite(n, a), dtype=float) for n, a in (("t", t), ("x", x), ("y", y)))
        if t.ndim != 1 or t.size < 5:
            raise ValueError(f"t must be a 1-D array of at least 5 samples, got shape {t.shape}")
        for name, a in (("x", x), ("y", y)):
            if a.shape != t.shape:
                raise ValueError(f"{name} must have the shape of t {t.shape}, got {a.shape}")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise ValueError(f"t must be strictly increasing, got t[{i}]={float(t[i])!r}, "
                             f"t[{i + 1}]={float(t[i + 1])!r}")
        self.t, self.x, self.y = t, x, y
        (dx, dy), (ddx, ddy), (dddx, dddy) = _derivatives_5pt(t, np.stack([x, y]))
        if np.any(dx * dx + dy * dy == 0):
            i = int(np.argmax(dx * dx + dy * dy == 0))
            raise ValueError(f"path speed must be nonzero, but it is zero at sample {i} (t={float(t[i])!r})")
        self._d = (dx, dy, ddx, ddy, dddx, dddy)
        self.phi = np.unwrap(np.arctan2(dy, dx))

    def ik(self, t=None, reverse=False):
        """Inverse kinematics: dict x, y, phi, v, omega, kappa, kappa_dot at the samples or at times t."""
        v, omega, kappa, kappa_dot = ik_from_derivatives(*self._d, reverse=reverse)
        out = dict(x=self.x, y=self.y, phi=self.phi + (math.pi if reverse else 0.0),
                   v=v, omega=omega, kappa=kappa, kappa_dot=kappa_dot)
        if t is None:
            return out
        t = _time(t)
        if np.any(t < self.t[0]) or np.any(t > self.t[-1]):
            raise ValueError(f"t must lie in the sampled range [{float(self.t[0])}, {float(self.t[-1])}], "
                             f"got values in [{float(t.min())}, {float(t.max())}]")
        return {k: np.interp(t, self.t, a) for k, a in out.items()}


def drive_inputs(drive, v, omega, kappa_dot=None):
    """The drive's inputs, named as ``drive.inputs``, that give body speeds (v, omega).

    Holonomic drives (``Mecanum``, ``Omni``) keep the heading along the path (v_y = 0);
    ``BicycleSteerRate`` needs kappa_dot for its steering rate
    gamma = d·κ̇/(1 + (dκ)²) (α = arctan(dκ), κ = omega/v).
    """
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    if isinstance(drive, (Mecanum, Omni)):
        u = drive.inverse(v, np.zeros_like(v), omega)
        return dict(zip(drive.inputs, u if isinstance(drive, Mecanum) else (u,)))
    if isinstance(drive, Tracked):
        return dict(zip(drive.inputs, drive.inverse(v, omega)))
    if isinstance(drive, BicycleSteerRate):
        if kappa_dot is None:
            raise ValueError("kappa_dot is needed for BicycleSteerRate's steering rate gamma")
        if np.any(v == 0):
            raise ValueError("v must be nonzero for BicycleSteerRate (curvature omega/v)")
        dk = drive.d * omega / v
        return dict(v=v, gamma=drive.d * np.asarray(kappa_dot, dtype=float) / (1.0 + dk * dk))
    if len(getattr(drive, "inputs", ())) == 2 and hasattr(drive, "inverse"):
        return dict(zip(drive.inputs, drive.inverse(v, omega)))
    raise ValueError(f"drive must be one of the wmr_fmu.models drive classes, got {type(drive).__name__}")


def steer_rate_alpha(drive, v, omega):
    """Steering angle α = arctan(d·omega/v) [rad] of a rear-driven bicycle on the path."""
    return np.arctan(drive.d * np.asarray(omega, dtype=float) / np.asarray(v, dtype=float))


# ---------------------------------------------------------------- turn–drive–turn
@dataclass(frozen=True)
class Phase:
    """One phase of a plan: constant ``inputs`` (named as the drive's) held for T [s]."""

    name: str
    T: np.ndarray
    inputs: dict
    v: np.ndarray
    omega: np.ndarray


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def turn_drive_turn(q0, q_goal, drive, v, omega=None):
    """Rotate in place towards the goal, drive straight to it, rotate to the goal heading (docs/models.md §5).

    q0, q_goal: poses (..., 3); drive: a drive that can turn in place; v [m/s] > 0 the
    driving speed; omega [rad/s] > 0 the turning rate (default for ``DiffDrive`` 2v/L:
    the wheels turn at the driving wheel speed, v_L = −v_R). Each turn takes the short
    way (|Δφ| ≤ π), so the final heading equals the goal's modulo 2π.
    Returns three ``Phase``s ("turn", "drive", "turn"); a phase with nothing to do has T = 0.
    """
    q0 = np.asarray(_checks.finite("q0", q0), dtype=float)
    q_goal = np.asarray(_checks.finite("q_goal", q_goal), dtype=float)
    for name, q in (("q0", q0), ("q_goal", q_goal)):
        if q.shape[-1:] != (3,):
            raise ValueError(f"{name} must have shape (..., 3) = [x, y, phi], got {q.shape}")
    v = _checks.positive("v", v)
    if omega is None:
        if not isinstance(drive, DiffDrive):
            raise ValueError(f"omega must be given for {type(drive).__name__} (the default 2v/L is for DiffDrive)")
        omega = 2.0 * v / drive.L
    omega = _checks.positive("omega", omega)
    d = q_goal[..., :2] - q0[..., :2]
    D = np.hypot(d[..., 0], d[..., 1])
    moving = D > 0
    line = np.where(moving, np.arctan2(d[..., 1], d[..., 0]), q0[..., 2])
    dphi1 = np.where(moving, _wrap(line - q0[..., 2]), 0.0)
    dphi3 = _wrap(q_goal[..., 2] - line)
    phases = []
    for name, vv, ww, T in (("turn", 0.0, np.sign(dphi1) * omega, np.abs(dphi1) / omega),
                            ("drive", np.where(moving, v, 0.0), 0.0, D / v),
                            ("turn", 0.0, np.sign(dphi3) * omega, np.abs(dphi3) / omega)):
        vv, ww = np.broadcast_arrays(np.asarray(vv, dtype=float), np.asarray(ww, dtype=float))
        u = drive_inputs(drive, vv, ww)
        got = np.asarray(drive.twist(*u.values()), dtype=float)
        want = np.stack([vv, np.zeros_like(vv), ww])
        if not np.allclose(got, want, rtol=1e-9, atol=1e-12 * (1.0 + v + omega)):
            raise ValueError(f"drive {type(drive).__name__} cannot follow the {name} phase "
                             f"(v={vv.tolist()}, omega={ww.tolist()}): it cannot turn in place")
        phases.append(Phase(name, T, u, vv, ww))
    return phases


# ---------------------------------------------------------------- trajectory generator
class Trajectory:
    """A built-in path as a reference signal at any time t (vectorised).

    shape: "line" | "circle" | "lemniscate", or a ``Path``/``SampledPath`` instance;
    size: circle radius R [m] (signed, R < 0 turns right) or lemniscate half-width a [m]
    (not used by "line"); speed [m/s] or period [s] (line: speed; circle: either;
    lemniscate: period or mean speed); drive: a drive instance whose input references
    are added; pose0: start pose (x0, y0, φ0); reverse: drive the path backwards.

    ``reference(t)`` returns x_ref, y_ref [m], phi_ref [rad] (continuous), v_ref [m/s],
    omega_ref [rad/s], kappa_ref [1/m], and the drive's inputs under the drive's own
    input names (plus alpha_ref for ``BicycleSteerRate``, the wheel speeds omega_RL,
    omega_RR (and omega_FL, omega_FR for ``Ackermann``) for tricycle and Ackermann).
    """

    def __init__(self, shape="circle", size=None, speed=None, period=None, drive=None,
                 pose0=(0.0, 0.0, 0.0), reverse=False):
        if isinstance(shape, (Path, SampledPath)):
            if size is not None or speed is not None or period is not None:
                raise ValueError("size, speed and period belong to the built-in shapes, not to a given path")
            self.path = shape
        else:
            _checks.choice("shape", shape, SHAPES)
            if shape == "line":
                if size is not None:
                    raise ValueError(f"size is not used by shape 'line', got size={size!r}")
                if period is not None:
                    raise ValueError(f"period is not defined for shape 'line', got period={period!r}")
                if speed is None:
                    raise ValueError("speed must be given for shape 'line'")
                self.path = Line(speed, pose0)
            else:
                if size is None:
                    raise ValueError(f"size must be given for shape {shape!r}")
                if shape == "circle":
                    self.path = Circle(_checks.finite("size", size), speed=speed, period=period, pose0=pose0)
                else:
                    self.path = Lemniscate(_checks.positive("size", size), period=period, speed=speed, pose0=pose0)
        self.drive = drive
        self.reverse = bool(reverse)
        if drive is not None:
            drive_inputs(drive, 1.0, 0.0, kappa_dot=0.0)  # refuse an unknown drive now

    def reference(self, t):
        """Reference signals at times t [s] (any shape), as a dict of arrays of t's shape."""
        ik = self.path.ik(t, reverse=self.reverse)
        out = dict(x_ref=ik["x"], y_ref=ik["y"], phi_ref=ik["phi"], v_ref=ik["v"],
                   omega_ref=ik["omega"], kappa_ref=ik["kappa"])
        dr = self.drive
        if dr is not None:
            out.update(drive_inputs(dr, ik["v"], ik["omega"], ik["kappa_dot"]))
            if isinstance(dr, BicycleSteerRate):
                out["alpha_ref"] = steer_rate_alpha(dr, ik["v"], ik["omega"])
            elif isinstance(dr, Ackermann):
                out.update(zip(("omega_RL", "omega_RR", "omega_FL", "omega_FR"),
                               dr.wheel_speeds(ik["v"], out["alpha"])))
            elif isinstance(dr, Tricycle):
                out.update(zip(("omega_RL", "omega_RR"), dr.rear_wheel_speeds(ik["v"], ik["omega"])))
        return out
