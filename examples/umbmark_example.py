"""UMBmark worked example: a differential drive with unequal wheels and a wrong wheelbase.

    python examples/umbmark_example.py [OUT.png]     (default docs/gallery/umbmark.png)

The robot believes r_L = r_R = 0.05 m, b = 0.3 m; in truth its wheel diameters differ by
E_d = 1.001 and its effective wheelbase is E_b = 1.01 times the nominal one. It drives a
4 m square five times clockwise and five times counter-clockwise by its odometry (with a
little random slip), UMBmark turns the end-position errors into E_d and E_b, the odometry
takes the corrected geometry, and the runs are repeated.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_fmu.models import umbmark as u  # noqa: E402
from wmr_fmu.models.integrate import body_step  # noqa: E402

L, R0, B0, E_D, E_B = 4.0, 0.05, 0.3, 1.001, 1.01
ACTUAL = (R0 * 2 / (E_D + 1), R0 * 2 * E_D / (E_D + 1), B0 * E_B)


def runs(odo, seed):
    rng = np.random.default_rng(seed)
    return ([u.drive_square("cw", L, odo, ACTUAL, slip=0.001, rng=rng)[:2] for _ in range(5)],
            [u.drive_square("ccw", L, odo, ACTUAL, slip=0.001, rng=rng)[:2] for _ in range(5)])


def path(direction, odo):
    """The actual path of one noise-free run (for the picture)."""
    q, out = np.zeros(3), [np.zeros(3)]
    for kind, amount in u.square_legs(L, direction):
        s = amount if kind == "straight" else 0.5 * odo[2] * amount
        thL, thR = (s / odo[0], s / odo[1]) if kind == "straight" else (-s / odo[0], s / odo[1])
        for _ in range(100):
            sL, sR = ACTUAL[0] * thL / 100, ACTUAL[1] * thR / 100
            q = body_step(q, 0.5 * (sL + sR), 0.0, (sR - sL) / ACTUAL[2])
            out.append(q)
    return np.array(out)


def main(out="docs/gallery/umbmark.png"):
    nominal = (R0, R0, B0)
    cw, ccw = runs(nominal, 1)
    before = u.umbmark(cw, ccw, L, B0)
    corrected = before.corrected(*nominal)
    cw2, ccw2 = runs(corrected, 2)
    after = u.umbmark(cw2, ccw2, L, B0)
    print("before:", before.table(), sep="\n")
    print(f"corrected geometry: r_L = {corrected[0]:.6f} m, r_R = {corrected[1]:.6f} m, b = {corrected[2]:.6f} m "
          f"(actual {ACTUAL[0]:.6f}, {ACTUAL[1]:.6f}, {ACTUAL[2]:.6f})")
    print("after:", after.table(), sep="\n")
    print(f"measure of odometric accuracy: {before.e_max:.4f} m -> {after.e_max:.4f} m "
          f"({before.e_max / after.e_max:.1f}x)")

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 5))
    for d, c in (("cw", "tab:red"), ("ccw", "tab:blue")):
        a.plot(*path(d, nominal)[:, :2].T, color=c, ls="--", label=f"{d.upper()} nominal geometry")
        a.plot(*path(d, corrected)[:, :2].T, color=c, label=f"{d.upper()} after UMBmark")
    a.plot([0, L, L, 0, 0], [0, 0, L, L, 0], "k:", lw=1, label="CCW square (CW: mirrored in y)")
    a.plot([0, L, L, 0, 0], [0, 0, -L, -L, 0], "k:", lw=1)
    a.set_aspect("equal")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(fontsize=7, loc="center")
    a.set_title(f"4 m square, E_d = {E_D}, E_b = {E_B}")
    for pts, m, c, lab in ((cw, "o", "tab:red", "CW before"), (ccw, "o", "tab:blue", "CCW before"),
                           (cw2, "x", "tab:red", "CW after"), (ccw2, "x", "tab:blue", "CCW after")):
        pts = np.array(pts)
        b.plot(pts[:, 0], pts[:, 1], m, color=c, label=lab)
    b.axhline(0, color="k", lw=0.5)
    b.axvline(0, color="k", lw=0.5)
    b.set_aspect("equal")
    b.set_xlabel("end error x [m]")
    b.set_ylabel("end error y [m]")
    b.set_title(f"E_max,syst {before.e_max:.3f} m -> {after.e_max:.4f} m ({before.e_max / after.e_max:.0f}x)")
    b.legend(fontsize=8)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return before, after


if __name__ == "__main__":
    main(*sys.argv[1:2])
