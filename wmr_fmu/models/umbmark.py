"""UMBmark (Borenstein & Feng 1996): systematic odometry errors of a differential drive from a square.

The robot drives an L×L square under its own odometry, clockwise and counter-clockwise, a few
runs each, and the end-position errors are measured (actual end minus start: the odometry
believes it is back at the start). Frame: start at the origin heading +x; CCW turns left.
From the centroids (x_cw, y_cw), (x_ccw, y_ccw) of the errors [m]:

- measure of odometric accuracy E_max = max(|c.g._cw|, |c.g._ccw|) [m]
- alpha = (x_cw + x_ccw)/(−4L) [rad]: under-rotation per 90° turn (wheelbase error, type A)
- beta = (x_cw − x_ccw)/(−4L) [rad]: heading drift per straight leg (unequal wheels, type B)
- R = (L/2)/sin(beta/2), E_d = D_R/D_L = (R + b/2)/(R − b/2), E_b = (pi/2)/(pi/2 − alpha)

Corrections: the odometry's radii r_L·2/(E_d + 1), r_R·2/(1/E_d + 1) (mean kept) and wheel
separation E_b·b. The formulas are first order in the errors (the paper's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .integrate import body_step


def square_legs(side, direction):
    """The square as legs [("straight", side [m]) | ("turn", ±pi/2 [rad])], 4 of each."""
    side = _checks.positive("side", side)
    sgn = {"cw": -1.0, "ccw": 1.0}[_checks.choice("direction", direction, ("cw", "ccw"))]
    return [leg for _ in range(4) for leg in (("straight", side), ("turn", sgn * math.pi / 2))]


def square_path(side=4.0, direction="cw", v=0.3, omega=0.6, dt=0.01):
    """The square as a trajectory: times t (N,) [s], commanded (v [m/s], omega [rad/s]) (N,) and
    the nominal poses (N, 3) [m, m, rad], straight legs at v and turns in place at omega."""
    v, omega, dt = (_checks.positive(n, a) for n, a in (("v", v), ("omega", omega), ("dt", dt)))
    vs, ws = [], []
    for kind, amount in square_legs(side, direction):
        n = max(1, int(round(abs(amount) / ((v if kind == "straight" else omega) * dt))))
        rate = amount / (n * dt)
        vs += [rate if kind == "straight" else 0.0] * n
        ws += [rate if kind == "turn" else 0.0] * n
    vs, ws = np.array(vs), np.array(ws)
    q = [np.zeros(3)]
    for a, b in zip(vs, ws):
        q.append(body_step(q[-1], a * dt, 0.0, b * dt))
    return np.arange(len(vs) + 1) * dt, np.append(vs, 0.0), np.append(ws, 0.0), np.array(q)


def drive_square(direction, side, odometry, actual, n_sub=100, slip=0.0, rng=None):
    """End pose (3,) of a real robot that drives the square by its odometry.

    odometry: (r_L, r_R, b) [m] the robot believes (its wheel-angle commands drive the square in
    its own odometry); actual: (r_L, r_R, b) [m] of the real robot; slip: relative std of random
    longitudinal slip per sub-step and wheel (``rng`` a numpy Generator)."""
    oL, oR, ob = (_checks.positive(n, a) for n, a in zip(("r_L", "r_R", "b"), odometry))
    aL, aR, ab = (_checks.positive(n, a) for n, a in zip(("r_L", "r_R", "b"), actual))
    q = np.zeros(3)
    for kind, amount in square_legs(side, direction):
        s = amount if kind == "straight" else 0.5 * ob * amount  # wheel travel in the odometry's belief
        thL, thR = ((s / oL, s / oR) if kind == "straight" else (-s / oL, s / oR))
        for _ in range(n_sub):
            eL, eR = (1.0, 1.0) if not slip else 1.0 + slip * rng.standard_normal(2)
            sL, sR = aL * thL / n_sub * eL, aR * thR / n_sub * eR
            q = body_step(q, 0.5 * (sL + sR), 0.0, (sR - sL) / ab)
    return q


@dataclass
class UMBmarkResult:
    """Centroids cg_cw, cg_ccw (x, y) [m]; e_max [m] the measure of odometric accuracy;
    alpha, beta [rad]; R [m]; E_d, E_b (dimensionless)."""
    side: float
    b: float
    cg_cw: tuple
    cg_ccw: tuple
    e_max: float
    alpha: float
    beta: float
    R: float
    E_d: float
    E_b: float

    def corrected(self, r_L, r_R, b):
        """(r_L, r_R, b) corrected for E_d, E_b: the radii's mean kept, their ratio E_d."""
        return r_L * 2.0 / (self.E_d + 1.0), r_R * 2.0 / (1.0 / self.E_d + 1.0), b * self.E_b

    def table(self) -> str:
        return (f"c.g. CW ({self.cg_cw[0]:+.4f}, {self.cg_cw[1]:+.4f}) m, CCW ({self.cg_ccw[0]:+.4f}, "
                f"{self.cg_ccw[1]:+.4f}) m; E_max,syst = {self.e_max:.4f} m\n"
                f"alpha = {math.degrees(self.alpha):+.4f} deg, beta = {math.degrees(self.beta):+.4f} deg, "
                f"R = {self.R:.4g} m, E_d = {self.E_d:.6f}, E_b = {self.E_b:.6f}")


def _ends(name, e):
    a = np.asarray(e, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] < 2 or len(a) < 1 or not np.all(np.isfinite(a[:, :2])):
        raise ValueError(f"{name} must be finite end-position errors (n_runs, 2) [m], got shape {np.shape(e)}")
    return a[:, :2]


def umbmark(cw_errors, ccw_errors, side, b) -> UMBmarkResult:
    """UMBmark evaluation from the end-position errors (actual minus start, (n_runs, 2) [m]) of the
    CW and CCW runs of an L = side square; b [m] the nominal wheel separation."""
    side = _checks.positive("side", side)
    b = _checks.positive("b", b)
    cw, ccw = _ends("cw_errors", cw_errors).mean(0), _ends("ccw_errors", ccw_errors).mean(0)
    alpha = (cw[0] + ccw[0]) / (-4.0 * side)
    beta = (cw[0] - ccw[0]) / (-4.0 * side)
    if beta == 0.0:
        R, E_d = math.inf, 1.0
    else:
        R = (side / 2.0) / math.sin(beta / 2.0)
        if abs(R) <= b / 2.0:
            raise ValueError(f"beta = {beta:.4g} rad gives a turn radius |R| = {abs(R):.4g} m below b/2: "
                             "the errors are too large for UMBmark's first-order formulas")
        E_d = (R + b / 2.0) / (R - b / 2.0)
    if not alpha < math.pi / 2:
        raise ValueError(f"alpha = {alpha:.4g} rad: the errors are too large for UMBmark")
    E_b = (math.pi / 2.0) / (math.pi / 2.0 - alpha)
    e_max = max(math.hypot(*cw), math.hypot(*ccw))
    return UMBmarkResult(side, b, (float(cw[0]), float(cw[1])), (float(ccw[0]), float(ccw[1])), e_max,
                         alpha, beta, R, E_d, E_b)
