"""`wmr-fmu demo`: integrator error of a differential drive on a circle.

The robot drives constant wheel speeds, so the true path is a circle of radius
v/omega (closed form). Euler, RK2 and exact stepping at a coarse step are
compared with it; the table goes to stdout, the paths to CSV and PNG.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from .models import METHODS, DiffDrive


def circle_pose(v, omega, t):
    """Closed-form pose from the origin, heading 0, after time t."""
    phi = omega * t
    return np.stack([v / omega * np.sin(phi), v / omega * (1 - np.cos(phi)), phi], -1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu demo", description=__doc__)
    p.add_argument("--out", default="out/demo", help="output folder (default: %(default)s)")
    p.add_argument("--step", type=float, default=0.25, help="step size [s] (default: %(default)s)")
    p.add_argument("--stop", type=float, default=20.0, help="stop time [s] (default: %(default)s)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    a = p.parse_args(argv)
    if not a.step > 0 or not a.stop > 0:
        p.error("--step and --stop must be > 0")

    robot = DiffDrive(r=0.05, L=0.3)
    omega_L, omega_R = 8.0, 12.0
    v, w = robot.forward(omega_L, omega_R)
    n = int(round(a.stop / a.step))
    t = np.arange(n + 1) * a.step
    truth = circle_pose(v, w, t)

    paths = {}
    for m in METHODS:
        q = np.zeros((n + 1, 3))
        for k in range(n):
            q[k + 1] = robot.step(q[k], omega_L, omega_R, T=a.step, method=m)
        paths[m] = q

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"DiffDrive r={robot.r} m, L={robot.L} m, omega_L={omega_L}, omega_R={omega_R} rad/s, "
          f"step {a.step} s, {a.stop} s")
    print(f"{'integrator':<10} {'final position error [m]':>26} {'final heading error [rad]':>26}")
    for m, q in paths.items():
        e_pos = float(np.hypot(*(q[-1, :2] - truth[-1, :2])))
        e_phi = float(abs(q[-1, 2] - truth[-1, 2]))
        print(f"{m:<10} {e_pos:>26.3e} {e_phi:>26.3e}")

    with open(out / "demo.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["time [s]"] + [f"{k}_{c} [{u}]" for k in ("true",) + METHODS
                                   for c, u in (("x", "m"), ("y", "m"), ("phi", "rad"))])
        for i in range(n + 1):
            wr.writerow([t[i], *truth[i], *(paths[m][i, j] for m in METHODS for j in range(3))])
    print(f"wrote {out / 'demo.csv'}")
    if not a.no_plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(truth[:, 0], truth[:, 1], "k-", lw=2, label="closed form")
        for m, q in paths.items():
            ax.plot(q[:, 0], q[:, 1], ".-", ms=3, label=m)
        ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.axis("equal"); ax.legend(); ax.grid(True)
        fig.savefig(out / "demo.png", dpi=120); plt.close(fig)
        print(f"wrote {out / 'demo.png'}")
    return 0
