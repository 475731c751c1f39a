"""Odometry calibration from logs: fit a drive's geometry to ground-truth poses.

``calibrate(drive, counts, aux, t, ground_truth_poses, params, fit)`` re-runs the
drive's encoder odometry (the dead reckoning of ``odometry.py``, vectorised here:
``dead_reckon``) with candidate geometry and fits it with
``scipy.optimize.least_squares`` to the ground truth.

Residuals are relative poses over consecutive segments of the log: for segment
[t_a, t_b] the displacement from pose a to pose b expressed in frame a
(dx, dy) and the heading change dphi, odometry minus truth. Relative poses do not
depend on where the odometry started in the truth frame, so the start-pose offset
does not enter the fit (it is estimated afterwards by an SE(2) alignment and used
for the absolute RMS figures). Ground-truth latency tau [s] is a fitted parameter:
truth stamped t shows the robot at t − tau, so odometry is interpolated at
t_truth − tau. The fit runs twice: the second pass weights position and heading
residuals by the inverse of their first-pass RMS, so the standard errors
(s²·(JᵀJ)⁻¹ of the weighted problem) are in consistent units.

Fitted parameters per drive (names as in ``PARAMS``):

- diffdrive: r_L, r_R [m] wheel radii, b [m] wheel separation (start point: the
  closed-form linear least squares of Antonelli et al. 2005, ``diffdrive_closed_form``)
- tracked: r_L, r_R, b, chi (b and chi enter only as the product chi·b: fit one)
- bicycle, tricycle (steered-wheel encoder), ackermann (rear-wheel encoders, heading
  from steering): r [m] encoder wheel radius, d [m] wheelbase, alpha_0 [rad] steering
  offset, k_alpha steering gain; alpha_true = k_alpha·alpha_measured + alpha_0
- mecanum: r, l_xy [m] (= l_x + l_y, the only combination the kinematics sees)
- omni: r, R_b [m]

Units: counts are raw (wrapping) encoder readings, t [s], poses (x [m], y [m], phi [rad]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import _checks
from .odometry import wrap_delta

#: drive -> (wheel count or None for omni's n, aux signals, geometry parameters, default fit)
PARAMS = {
    "diffdrive": (2, (), ("r_L", "r_R", "b"), ("r_L", "r_R", "b")),
    "tracked": (2, (), ("r_L", "r_R", "b", "chi"), ("r_L", "r_R", "chi")),
    "bicycle": (1, ("alpha",), ("r", "d", "alpha_0", "k_alpha"), ("r", "d", "alpha_0")),
    "tricycle": (1, ("alpha",), ("r", "d", "alpha_0", "k_alpha"), ("r", "d", "alpha_0")),
    "ackermann": (2, ("alpha",), ("r", "d", "alpha_0", "k_alpha"), ("r", "d", "alpha_0")),
    "mecanum": (4, (), ("r", "l_xy"), ("r", "l_xy")),
    "omni": (None, (), ("r", "R_b"), ("r", "R_b")),
}

#: odometry class name (as in a CAN mapping) -> drive
ODOMETRY_CLASSES = {
    "DiffDriveOdometry": "diffdrive", "TrackedOdometry": "tracked", "BicycleOdometry": "bicycle",
    "TricycleOdometry": "tricycle", "AckermannOdometry": "ackermann", "MecanumOdometry": "mecanum",
    "OmniOdometry": "omni",
}

# fixed (not fitted) settings per drive, with defaults
_FIXED = {"cpr": None, "bits": 32, "theta_0": 0.0, "n": 3, "alpha_max": None, "l": 0.5}


def drive_name(drive: str) -> str:
    """A drive of ``PARAMS`` from its name or its odometry class name."""
    d = ODOMETRY_CLASSES.get(drive, drive)
    if d not in PARAMS:
        raise ValueError(f"drive must be one of {', '.join(PARAMS)} (or an odometry class "
                         f"{', '.join(ODOMETRY_CLASSES)}), got {drive!r}")
    return d


def params_from_odometry(drive: str, **kw) -> dict:
    """Calibration parameters from an odometry class's constructor arguments (e.g. a CAN mapping's
    ``params``): DiffDriveOdometry(r, L, cpr, bits) -> {r_L: r, r_R: r, b: L, cpr, bits}, ..."""
    d = drive_name(drive)
    p = {k: kw[k] for k in ("cpr", "bits", "theta_0", "n", "alpha_max", "l") if k in kw}
    if d == "diffdrive":
        p.update(r_L=kw["r"], r_R=kw["r"], b=kw["L"])
    elif d == "tracked":
        if kw.get("y_l") is not None:
            raise ValueError("tracked calibration needs a symmetric track (chi), not y_l/y_r")
        p.update(r_L=kw["r"], r_R=kw["r"], b=kw["B"], chi=kw.get("chi", 1.0))
    elif d == "tricycle":
        if kw.get("encoders", "steered") != "steered":
            raise ValueError("tricycle calibration takes the steered-wheel encoder (encoders='steered'); "
                             "for the two rear encoders calibrate them as drive 'diffdrive' with b = l")
        p.update(r=kw["r"] if kw.get("r_s") is None else kw["r_s"], d=kw["d"])
    elif d == "bicycle":
        if kw.get("drive", "front") != "front":
            raise ValueError("bicycle calibration takes the steered-wheel encoder (drive='front')")
        p.update(r=kw["r"], d=kw["d"])
    elif d == "ackermann":
        if kw.get("heading", "steering") != "steering":
            raise ValueError("ackermann calibration takes heading='steering'; with heading='encoders' "
                             "calibrate the rear axle as drive 'diffdrive' with b = l")
        p.update(r=kw["r"], d=kw["d"])
    elif d == "mecanum":
        p.update(r=kw["r"], l_xy=kw["l_x"] + kw["l_y"])
    else:
        p.update(r=kw["r"], R_b=kw["R_b"])
    if d in ("bicycle", "tricycle", "ackermann"):
        p.update(alpha_0=0.0, k_alpha=1.0)
    return p


def _complete(d: str, params: dict) -> dict:
    names = PARAMS[d][2]
    unknown = [k for k in params if k not in names and k not in _FIXED]
    if unknown:
        raise ValueError(f"params: {unknown} are not parameters of drive {d!r}; "
                         f"it has {', '.join(names)} and the settings cpr, bits"
                         + (", n, theta_0" if d == "omni" else "")
                         + (", alpha_max" if d in ("bicycle", "ackermann") else ""))
    p = dict(params)
    p.setdefault("alpha_0", 0.0)
    p.setdefault("k_alpha", 1.0)
    p.setdefault("chi", 1.0)
    missing = [k for k in names if k not in p] + (["cpr"] if "cpr" not in p else [])
    if missing:
        raise ValueError(f"params: drive {d!r} needs {', '.join(missing)}")
    for k in names:
        if k in ("alpha_0",):
            _checks.finite(k, p[k])
        else:
            _checks.positive(k, p[k])
    _checks.positive("cpr", p["cpr"])
    return p


def wheel_angles(counts, bits) -> np.ndarray:
    """Wheel-angle increments per count step, shape (N−1, n_wheels) [counts], from raw readings."""
    c = np.asarray(counts)
    return wrap_delta(c[1:], c[:-1], int(bits)).astype(float)


def body_displacements(drive: str, dn, aux: dict, params: dict):
    """(dx, dy, dphi) per step, each (N−1,): the drive's odometry model applied to the count
    increments dn (N−1, n_wheels) and the aux signals over each step (the value at its end)."""
    from .ackermann import Ackermann
    from .bicycle import BicycleFront
    from .omni import Mecanum, Omni
    d = drive_name(drive)
    p = params
    k = 2.0 * math.pi / p["cpr"]
    zero = np.zeros(len(dn))
    if d in ("diffdrive", "tracked"):
        sL, sR = p["r_L"] * k * dn[:, 0], p["r_R"] * k * dn[:, 1]
        span = p["b"] * (p["chi"] if d == "tracked" else 1.0)  # Tracked with x_v = 0: span = chi·B
        return 0.5 * (sL + sR), zero, (sR - sL) / span
    if d in ("bicycle", "tricycle", "ackermann"):
        alpha = p["k_alpha"] * np.asarray(aux["alpha"], dtype=float) + p["alpha_0"]
        if d == "ackermann":
            ds = p["r"] * k * 0.5 * (dn[:, 0] + dn[:, 1])
            car = Ackermann(p["d"], 1.0, 1.0, p["alpha_max"] if p.get("alpha_max") else 0.6)
            return car.twist(ds, alpha)
        ds = p["r"] * k * dn[:, 0]
        return BicycleFront(p["d"]).twist(ds, alpha)
    if d == "mecanum":
        half = 0.5 * p["l_xy"]
        return Mecanum(1.0, half, half).twist(*(p["r"] * k * dn[:, i] for i in range(4)))
    om = Omni(1.0, p["R_b"], p.get("theta_0", 0.0), dn.shape[1])
    return om.twist(p["r"] * k * dn)


def integrate_poses(dx, dy, dphi, pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Poses (N, 3) from body displacements by exact arcs (``integrate.body_step`` "exact"),
    heading unwrapped (continuous)."""
    from .integrate import sinc
    phi = pose0[2] + np.concatenate([[0.0], np.cumsum(dphi)])
    ang = phi[:-1] + 0.5 * dphi
    s = sinc(0.5 * dphi)
    c, sn = np.cos(ang), np.sin(ang)
    x = pose0[0] + np.concatenate([[0.0], np.cumsum(s * (c * dx - sn * dy))])
    y = pose0[1] + np.concatenate([[0.0], np.cumsum(s * (sn * dx + c * dy))])
    return np.stack([x, y, phi], -1)


def dead_reckon(drive, counts, aux, params) -> np.ndarray:
    """Odometry poses (N, 3) from raw counts (N, n_wheels) and aux {name: (N,)} with ``params``;
    the same dead reckoning as the ``odometry.py`` estimator of the drive (exact arcs), from pose 0."""
    d = drive_name(drive)
    p = _complete(d, params)
    dn = wheel_angles(counts, p["bits"])
    aux_s = {a: np.asarray(aux[a], dtype=float)[1:] for a in PARAMS[d][1]}
    return integrate_poses(*body_displacements(d, dn, aux_s, p))


def _interp_poses(t_q, t, poses):
    return np.stack([np.interp(t_q, t, poses[:, i]) for i in range(3)], -1)


def _relative(poses, a, b):
    """Displacement from pose a to pose b in frame a, and heading change; shape (n_seg, 3)."""
    dp = poses[b, :2] - poses[a, :2]
    c, s = np.cos(poses[a, 2]), np.sin(poses[a, 2])
    return np.stack([c * dp[:, 0] + s * dp[:, 1], -s * dp[:, 0] + c * dp[:, 1], poses[b, 2] - poses[a, 2]], -1)


def align_se2(src, dst):
    """Rigid 2D transform (x0, y0, phi0) minimising Σ|R·src + p − dst|² (Kabsch/Umeyama, no scale)."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    phi0 = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])),
                      float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    c, s = math.cos(phi0), math.sin(phi0)
    p = md - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return float(p[0]), float(p[1]), phi0


def apply_se2(T, poses):
    """Poses (N, 3) mapped by the transform T = (x0, y0, phi0)."""
    x0, y0, phi0 = T
    c, s = math.cos(phi0), math.sin(phi0)
    return np.stack([x0 + c * poses[:, 0] - s * poses[:, 1], y0 + s * poses[:, 0] + c * poses[:, 1],
                     poses[:, 2] + phi0], -1)


def diffdrive_closed_form(dn, truth_rel, seg_a, seg_b, cpr):
    """Closed-form (r_L, r_R, b) by two linear least squares (Antonelli, Chiaverini & Fusco 2005).

    Heading: Δphi_seg = c_R·Σ Δθ_R − c_L·Σ Δθ_L, linear in (c_L, c_R) = (r_L/b, r_R/b). Position:
    with the heading profile this gives, the segment displacement in its start frame is linear
    in (r_L, r_R). dn: count increments (N−1, 2); truth_rel (n_seg, 3) as ``_relative``; seg_a,
    seg_b: count-sample indices of each segment's ends."""
    k = 2.0 * math.pi / cpr
    th = np.vstack([np.zeros((1, 2)), np.cumsum(dn * k, 0)])  # wheel angles at each sample [rad]
    A = np.stack([-(th[seg_b, 0] - th[seg_a, 0]), th[seg_b, 1] - th[seg_a, 1]], -1)
    cL, cR = np.linalg.lstsq(A, truth_rel[:, 2], rcond=None)[0]
    rows, rhs = [], []
    dphi = cR * dn[:, 1] * k - cL * dn[:, 0] * k
    phi = np.concatenate([[0.0], np.cumsum(dphi)])
    for a, b, rel in zip(seg_a, seg_b, truth_rel):
        ang = phi[a:b] + 0.5 * dphi[a:b] - phi[a]
        cs, sn = np.cos(ang), np.sin(ang)
        hl, hr = 0.5 * dn[a:b, 0] * k, 0.5 * dn[a:b, 1] * k
        rows += [[np.sum(cs * hl), np.sum(cs * hr)], [np.sum(sn * hl), np.sum(sn * hr)]]
        rhs += [rel[0], rel[1]]
    rL, rR = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    b = 0.5 * (rL / cL + rR / cR)
    return float(rL), float(rR), float(b)


def _rms(q, gt):
    e = q - gt
    return (math.sqrt(float(np.mean(np.sum(e[:, :2] ** 2, 1)))),
            math.sqrt(float(np.mean(np.angle(np.exp(1j * e[:, 2])) ** 2))))


def _aligned(poses, t, t_truth, gt, tau):
    q = _interp_poses(t_truth - tau, t, poses)
    T = align_se2(q[:, :2], gt[:, :2])
    return apply_se2(T, q), T


def trajectory_rms(drive, counts, aux, t, ground_truth_poses, params, *, latency=0.0, t_truth=None) -> float:
    """RMS position error [m] of the odometry with ``params`` against the truth, the odometry
    taken at t_truth − latency and aligned to the truth by ``align_se2`` (as ``calibrate``'s figures;
    truth poses outside the counts' time are left out)."""
    t = np.asarray(t, dtype=float)
    tt = t if t_truth is None else np.asarray(t_truth, dtype=float)
    gt = np.asarray(ground_truth_poses, dtype=float)
    use = (tt - latency >= t[0]) & (tt - latency <= t[-1])
    q, _ = _aligned(dead_reckon(drive, counts, aux, params), t, tt[use], gt[use], latency)
    return _rms(q, gt[use])[0]


@dataclass
class CalibrationResult:
    """Outcome of ``calibrate``. Lengths [m], angles [rad], latency [s].

    params: every geometry parameter after the fit (nominal where not fitted); nominal: before;
    stderr: standard error of each fitted one; latency (+ latency_stderr): fitted truth delay;
    start_pose: (x0, y0, phi0) of the odometry start in the truth frame (SE(2) alignment);
    rms_before / rms_after: RMS position error of the aligned odometry vs the truth with the
    nominal / fitted parameters (and rms_heading_*); t_truth, truth, poses_before, poses_after:
    the curves (odometry at t_truth − latency, aligned); warnings: what may make it wrong.
    """
    drive: str
    fit: tuple
    params: dict
    nominal: dict
    stderr: dict
    latency: float
    latency_stderr: float
    start_pose: tuple
    rms_before: float
    rms_after: float
    rms_heading_before: float
    rms_heading_after: float
    n_segments: int
    t_truth: np.ndarray = field(repr=False)
    truth: np.ndarray = field(repr=False)
    poses_before: np.ndarray = field(repr=False)
    poses_after: np.ndarray = field(repr=False)
    success: bool = True
    message: str = ""
    warnings: list = field(default_factory=list)

    def table(self) -> str:
        """A plain-text table: parameter, nominal, fitted, standard error, change [%]."""
        lines = [f"{'parameter':<10} {'nominal':>12} {'fitted':>12} {'std err':>10} {'change':>9}"]
        for k in self.fit:
            n, v, e = self.nominal[k], self.params[k], self.stderr[k]
            ch = f"{100 * (v - n) / n:+8.3f}%" if n != 0 else f"{v - n:+9.2e}"
            lines.append(f"{k:<10} {n:>12.6g} {v:>12.6g} {e:>10.2g} {ch:>9}")
        lines.append(f"{'latency':<10} {'':>12} {self.latency:>12.4g} {self.latency_stderr:>10.2g}   [s]")
        lines.append(f"RMS position error: {self.rms_before:.4g} m before, {self.rms_after:.4g} m after "
                     f"({self.rms_before / max(self.rms_after, 1e-300):.3g}x); heading "
                     f"{self.rms_heading_before:.3g} rad -> {self.rms_heading_after:.3g} rad")
        lines.append(f"start pose in the truth frame: x0={self.start_pose[0]:.4g} m, "
                     f"y0={self.start_pose[1]:.4g} m, phi0={self.start_pose[2]:.4g} rad; {self.n_segments} segments")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)


def _as_array(name, a, shape_tail=None, n=None):
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {type(a).__name__}") from None
    if a.ndim == 0:
        raise ValueError(f"{name} must be an array, got the scalar {a!r}")
    if n is not None and len(a) != n:
        raise ValueError(f"{name} must have {n} rows (one per time), got {len(a)}")
    if shape_tail is not None and a.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {a.shape}")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero((~np.isfinite(a.reshape(len(a), -1))).any(1))[0])
        raise ValueError(f"{name} must be finite, row {bad} is not: {a[bad]!r}")
    return a


def calibrate(drive, counts, aux, t, ground_truth_poses, params, fit=None, *, t_truth=None,
              segment=None, latency=True, max_latency=0.5, closed_form=True,
              objective="segments") -> CalibrationResult:
    """Fit the geometry ``fit`` of ``drive``'s odometry to ground-truth poses (module docstring).

    drive: a key of ``PARAMS`` or an odometry class name; counts: raw encoder readings
    (N, n_wheels) at times t (N,) [s], increasing; aux: {"alpha": (N,)} [rad] for the steered
    drives (measured steering angle, the value at each count time), {} otherwise;
    ground_truth_poses: (M, 3) (x, y, phi) at times t_truth (default: t); params: nominal
    geometry (``PARAMS`` names) plus cpr and bits (see ``params_from_odometry``); fit: names
    to fit (default: the drive's default list); segment: segment length [s] (default: 1/30 of
    the log, at least 2 truth samples); latency: fit the truth delay (else 0), bounded by
    ±max_latency [s]; closed_form: diff drive start point from ``diffdrive_closed_form``;
    objective: "segments" (the estimate with standard errors) or "trajectory": then refine it
    by minimising the RMS position error of the whole aligned trajectory (start pose and latency
    free), the geometry that reproduces *this* log best; it absorbs the log's random drift, so
    its values may lie outside the segment fit's standard errors (which are the ones reported).
    """
    from scipy.optimize import least_squares
    d = drive_name(drive)
    n_w, aux_names, names, default_fit = PARAMS[d]
    p0 = _complete(d, params)
    fit = tuple(default_fit if fit is None else fit)
    bad = [f for f in fit if f not in names]
    if bad or not fit or len(set(fit)) != len(fit):
        raise ValueError(f"fit: {list(fit)} must be distinct parameters of drive {d!r} from {', '.join(names)}")
    if d == "tracked" and "b" in fit and "chi" in fit:
        raise ValueError("fit: b and chi enter the tracked odometry only as chi·b; fit one of them")
    t = _as_array("t", t)
    if t.ndim != 1 or len(t) < 3 or np.any(np.diff(t) <= 0):
        raise ValueError(f"t must be increasing times [s], at least 3, got shape {t.shape}")
    N = len(t)
    counts = np.asarray(counts)
    if counts.ndim != 2 or len(counts) != N or (n_w is not None and counts.shape[1] != n_w):
        raise ValueError(f"counts must have shape ({N}, {n_w if n_w else 'n'}) for drive {d!r}, got {counts.shape}")
    aux = dict(aux or {})
    if sorted(aux) != sorted(aux_names):
        raise ValueError(f"aux: drive {d!r} needs signals ({', '.join(aux_names) or 'none'}), got {sorted(aux)}")
    aux = {k: _as_array(k, v, (), N) for k, v in aux.items()}
    t_truth = t if t_truth is None else _as_array("t_truth", t_truth)
    gt = _as_array("ground_truth_poses", ground_truth_poses, (3,), len(t_truth))
    if np.any(np.diff(t_truth) <= 0):
        raise ValueError("t_truth must be increasing")
    gt = gt.copy()
    gt[:, 2] = np.unwrap(gt[:, 2])
    max_latency = float(max_latency) if latency else 0.0
    use = (t_truth - max_latency >= t[0]) & (t_truth + max_latency <= t[-1])
    idx = np.flatnonzero(use)
    if len(idx) < 4:
        raise ValueError(f"ground truth: fewer than 4 poses overlap the counts' time "
                         f"[{t[0]:.6g}, {t[-1]:.6g}] s (less ±{max_latency} s latency margin)")
    span = t_truth[idx[-1]] - t_truth[idx[0]]
    seg = span / 30.0 if segment is None else _checks.positive("segment", segment)
    bounds_t = np.arange(t_truth[idx[0]], t_truth[idx[-1]] + 1e-12, seg)
    ends = np.unique(idx[np.clip(np.searchsorted(t_truth[idx], bounds_t), 0, len(idx) - 1)])
    if len(ends) < 3:
        raise ValueError(f"segment={seg:.6g} s leaves fewer than 2 segments in {span:.6g} s of ground truth")
    sa, sb = ends[:-1], ends[1:]
    truth_rel = _relative(gt, sa, sb)

    dn = wheel_angles(counts, p0["bits"])
    aux_s = {a: aux[a][1:] for a in aux_names}
    warnings = []

    def odo(p):
        return integrate_poses(*body_displacements(d, dn, aux_s, p))

    def with_(x):
        p = dict(p0)
        p.update(zip(fit, x[:len(fit)]))
        return p, (x[len(fit)] if latency else 0.0)

    def residuals(x, w):
        p, tau = with_(x)
        q = _interp_poses(t_truth - tau, t, odo(p))
        r = _relative(q, sa, sb) - truth_rel
        return (r * w).ravel()

    start = dict(p0)
    if closed_form and d == "diffdrive":
        ia = np.searchsorted(t, t_truth[sa]).clip(0, N - 1)
        ib = np.searchsorted(t, t_truth[sb]).clip(0, N - 1)
        try:
            rL, rR, b = diffdrive_closed_form(dn, truth_rel, ia, ib, p0["cpr"])
            if all(v > 0 and math.isfinite(v) for v in (rL, rR, b)):
                start.update(r_L=rL, r_R=rR, b=b)
        except np.linalg.LinAlgError:
            warnings.append("closed-form start point failed; started from the nominal geometry")
    x0 = np.array([start[k] for k in fit] + ([0.0] if latency else []), dtype=float)
    lo = np.array([(-math.inf if k == "alpha_0" else 1e-9) for k in fit] + ([-max_latency] if latency else []))
    hi = np.array([math.inf for _ in fit] + ([max_latency] if latency else []))
    x0 = np.clip(x0, np.where(np.isfinite(lo), lo * (1 + 1e-9), lo), hi)
    scale = np.array([max(abs(v), 1e-3) for v in x0[:len(fit)]] + ([0.01] if latency else []))
    w = np.ones(3)
    sol = None
    for _ in range(2):
        sol = least_squares(residuals, x0, args=(w,), bounds=(lo, hi), x_scale=scale, method="trf",
                            xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=400)
        x0 = sol.x
        r = residuals(sol.x, np.ones(3)).reshape(-1, 3)
        s_pos = math.sqrt(float(np.mean(r[:, :2] ** 2)))
        s_phi = math.sqrt(float(np.mean(r[:, 2] ** 2)))
        if s_pos == 0.0 or s_phi == 0.0:
            break
        w = np.array([1.0 / s_pos, 1.0 / s_pos, 1.0 / s_phi])
    r = residuals(sol.x, w)
    m, k = r.size, sol.x.size
    J = sol.jac
    s2 = float(r @ r) / max(m - k, 1)
    try:
        cov = np.linalg.inv(J.T @ J) * s2
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        cond = np.linalg.cond(J / np.linalg.norm(J, axis=0).clip(1e-300))
        if cond > 1e8:
            warnings.append(f"the fitted parameters are nearly confounded (condition number {cond:.3g}): "
                            f"drop one of {', '.join(fit)} or drive a richer path")
    except np.linalg.LinAlgError:
        se = np.full(k, math.inf)
        warnings.append(f"singular fit: {', '.join(fit)} cannot all be told apart from this log")
    if not sol.success:
        warnings.append(f"least squares did not converge: {sol.message}")
    if latency and abs(abs(sol.x[-1]) - max_latency) < 1e-6 * max(max_latency, 1.0):
        warnings.append(f"fitted latency {sol.x[-1]:.4g} s sits on its bound ±{max_latency} s")
    pf, tau = with_(sol.x)
    if _checks.choice("objective", objective, ("segments", "trajectory")) == "trajectory":
        gi, ti_ = gt[idx], t_truth[idx]

        def traj(x):
            p, tau_ = with_(x[:-3])
            q = apply_se2(x[-3:], _interp_poses(ti_ - tau_, t, odo(p)))
            return (q[:, :2] - gi[:, :2]).ravel()

        T0 = align_se2(_interp_poses(ti_ - tau, t, odo(pf))[:, :2], gi[:, :2])
        sol2 = least_squares(traj, np.concatenate([sol.x, T0]), bounds=(np.concatenate([lo, [-np.inf] * 3]),
                             np.concatenate([hi, [np.inf] * 3])), x_scale=np.concatenate([scale, [1.0, 1.0, 0.1]]),
                             xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)
        if not sol2.success:
            warnings.append(f"trajectory refinement did not converge: {sol2.message}")
        pf, tau = with_(sol2.x[:-3])
    fitted = {k_: float(pf[k_]) for k_ in names}
    for k_ in fit:
        n_ = p0[k_]
        if n_ != 0 and abs(fitted[k_] - n_) > 0.3 * abs(n_):
            warnings.append(f"{k_} moved {100 * (fitted[k_] - n_) / n_:+.1f}% from nominal: check the log and units")

    ti = t_truth[idx]
    before, _ = _aligned(odo(p0), t, ti, gt[idx], tau)
    after, T_after = _aligned(odo(pf), t, ti, gt[idx], tau)
    (rb, hb), (ra, ha) = _rms(before, gt[idx]), _rms(after, gt[idx])
    return CalibrationResult(
        drive=d, fit=fit, params=fitted, nominal={k_: float(p0[k_]) for k_ in names},
        stderr={k_: float(se[i]) for i, k_ in enumerate(fit)}, latency=float(tau),
        latency_stderr=float(se[-1]) if latency else 0.0, start_pose=T_after,
        rms_before=rb, rms_after=ra, rms_heading_before=hb, rms_heading_after=ha, n_segments=len(sa),
        t_truth=ti, truth=gt[idx], poses_before=before, poses_after=after,
        success=bool(sol.success), message=str(sol.message), warnings=warnings)


def plot(result: CalibrationResult, path):
    """Write a figure: path before/after vs ground truth, and position error over time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    g, qb, qa = result.truth, result.poses_before, result.poses_after
    a.plot(g[:, 0], g[:, 1], "k-", lw=2, label="ground truth")
    a.plot(qb[:, 0], qb[:, 1], "r--", label=f"nominal geometry (RMS {result.rms_before:.3g} m)")
    a.plot(qa[:, 0], qa[:, 1], "b-", label=f"calibrated (RMS {result.rms_after:.3g} m)")
    a.set_aspect("equal")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(fontsize=8)
    a.set_title(f"{result.drive}: fitted {', '.join(result.fit)}")
    b.plot(result.t_truth, np.hypot(*(qb - g)[:, :2].T), "r--", label="nominal")
    b.plot(result.t_truth, np.hypot(*(qa - g)[:, :2].T), "b-", label="calibrated")
    b.set_xlabel("time [s]")
    b.set_ylabel("position error [m]")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
