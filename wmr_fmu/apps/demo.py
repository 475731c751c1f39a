"""`wmr-fmu demo`: the reference closed-loop system of FMUs, run by co_sim.

Trajectory -> WheelSpeedPI (left, right) -> DCMotor (left, right) -> DiffDriveDynamics ->
WheelEncoder (left, right) -> DiffDriveOdometry with each integrator (euler, rk2, exact).
The trajectory's wheel-speed references are tracked by the PI loops around the motors;
the encoders count the true wheel angles of the dynamics; the three odometry instances
integrate the same counts at a coarser rate. The table compares each estimate with the
true pose of the dynamics. The CAN leg then sends the counts the odometry sampled as
encoder frames over a python-can virtual bus into the bridge's estimator and checks that
the estimate over CAN equals the odometry FMU's estimate without CAN. The CSV and PNG go
to --out.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

FMU_NAMES = ("Trajectory", "WheelSpeedPI", "DCMotor", "DiffDriveDynamics", "WheelEncoder",
             "DiffDriveOdometry")
METHODS = ("euler", "rk2", "exact")

# geometry and parameters of the reference robot (SI units)
ROBOT = dict(m=8.0, J=0.4, r=0.05, b=0.3)
MOTOR = dict(R_a=1.2, L_a=0.5e-3, k_t=0.03, k_e=0.03, N=15.0, eta=0.9, u_max=12.0)
PI = dict(K_p=1.0, K_i=20.0, u_min=-12.0, u_max=12.0)
ENCODER = dict(cpr=2048, bits=16)
# a circle: the Trajectory FMU's default shape, since libcosim cannot set FMI 2 enumerations
PATH = dict(shape="circle", size=1.0, speed=0.5)
STEP = 1e-2
ODO_RATE = 10  # odometry every 10 base steps (0.1 s)


def reference_fmus(fmi: int = 2, native: bool = False, build: bool = True,
                   names=FMU_NAMES) -> dict[str, Path]:
    """{name: FMU path} of the reference system's FMUs, building them first if needed."""
    if native:
        from wmr_fmu.native.build import DIST as NATIVE_DIST
        root = NATIVE_DIST / f"fmi{fmi}"
        paths = {n: root / f"{n}.fmu" for n in names}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"native FMUs not built: {', '.join(missing)}")
        return paths
    from wmr_fmu.build import build as build_fmus
    from wmr_fmu.build import DIST
    if build:
        paths = build_fmus(list(names), fmi=(fmi,))
        return {p.stem: p for p in paths}
    return {n: DIST / f"fmi{fmi}" / f"{n}.fmu" for n in names}


def reference_system(fmus: dict[str, Path], odo_rate: int = ODO_RATE, prefix: str = "", system=None):
    """The reference closed loop as a co_sim System (instance names as in the SSP); with ``system``,
    added to it, every instance name starting with ``prefix`` (several robots in one system)."""
    from co_sim.system import System

    s = system if system is not None else System("wmr_reference")
    P = prefix
    s.add_fmu(f"{P}traj", fmus["Trajectory"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"], **PATH))
    for side in "LR":
        s.add_fmu(f"{P}pi_{side}", fmus["WheelSpeedPI"], parameters=PI)
        s.add_fmu(f"{P}motor_{side}", fmus["DCMotor"], parameters=MOTOR)
    s.add_fmu(f"{P}robot", fmus["DiffDriveDynamics"], parameters=ROBOT)
    for side in "LR":
        s.add_fmu(f"{P}enc_{side}", fmus["WheelEncoder"], parameters=ENCODER)
    for m in METHODS:
        s.add_fmu(f"{P}odo_{m}", fmus["DiffDriveOdometry"], rate=odo_rate, parameters=dict(
            r=ROBOT["r"], L=ROBOT["b"], integrator=m, **ENCODER))
    for side in "LR":
        s.connect(f"{P}traj.omega_{side}_ref", f"{P}pi_{side}.omega_ref")
        s.connect(f"{P}robot.omega_{side}", f"{P}pi_{side}.omega_meas")
        s.connect(f"{P}pi_{side}.u", f"{P}motor_{side}.u")
        s.connect(f"{P}robot.omega_{side}", f"{P}motor_{side}.omega_w")
        s.connect(f"{P}motor_{side}.tau", f"{P}robot.tau_{side}")
        s.connect(f"{P}robot.theta_{side}", f"{P}enc_{side}.theta")
        for m in METHODS:
            s.connect(f"{P}enc_{side}.count", f"{P}odo_{m}.count_{side}")
    recorded = ["traj.x_ref", "traj.y_ref", "robot.x", "robot.y", "robot.phi", "robot.v", "robot.omega",
                "robot.theta_L", "robot.theta_R", "motor_L.tau", "motor_R.tau", "pi_L.u", "pi_R.u",
                "enc_L.count", "enc_R.count", *(f"odo_{m}.{c}" for m in METHODS for c in ("x", "y", "phi"))]
    s.record(*(P + r for r in recorded))
    return s


def _wrap(n, bits):
    half = 1 << (bits - 1)
    return (np.asarray(n, dtype=np.int64) + half) % (1 << bits) - half


def count_lag(res) -> int:
    """Base steps between a wheel angle and the count that reports it (0 or 1), checked exactly."""
    cpr, bits = ENCODER["cpr"], ENCODER["bits"]
    for lag in (0, 1):
        ok = True
        for side in "LR":
            theta = res[f"robot.theta_{side}"]
            n = res[f"enc_{side}.count"]
            want = _wrap(np.floor(cpr * theta[:len(theta) - lag] / (2 * math.pi)), bits)
            # FMI 2: the signed reading; FMI 3: the register n mod 2^bits (docs/fmus_counters.md)
            got = [int(c) for c in n[lag:]]
            ok &= len(got) == len(want) and all((c - int(w)) % (1 << bits) == 0 for c, w in zip(got, want))
        if ok:
            return lag
    raise RuntimeError("the encoder counts match neither the wheel angles of the same step nor of "
                       "the step before")


def odometry_lag(sim, res, odo_rate: int = ODO_RATE) -> int:
    """Base steps between the true pose and the odometry estimate built from its counts.

    An odometry instance steps [t, t + R h] on the counts in the exchange at t and
    publishes at t + R h. Under Gauss-Seidel an encoder ordered before it has already
    refreshed the counts to t + h; under Jacobi they are those of t. Plus count_lag.
    """
    fresh = sim.algorithm == "gauss-seidel" and sim.order.index("enc_L") < sim.order.index("odo_exact")
    return odo_rate - (1 if fresh else 0) + count_lag(res)


def odometry_errors(res, lag: int, odo_rate: int = ODO_RATE) -> dict[str, dict[str, float]]:
    """Per integrator: final and largest position [m] and heading [rad] error against the true
    pose at the instant the counts were taken (rows where the odometry has published)."""
    i = np.arange(odo_rate, res.n_rows, odo_rate)
    i = i[i >= lag]
    out = {}
    for m in METHODS:
        ex = np.hypot(res[f"odo_{m}.x"][i] - res["robot.x"][i - lag], res[f"odo_{m}.y"][i] - res["robot.y"][i - lag])
        eh = np.abs(res[f"odo_{m}.phi"][i] - res["robot.phi"][i - lag])
        out[m] = dict(pos_final=float(ex[-1]), pos_max=float(ex.max()),
                      phi_final=float(eh[-1]), phi_max=float(eh.max()))
    return out


def quantisation_bounds(res) -> dict[str, float]:
    """Encoder quantisation bounds (docs/models.md §4, §11). A count floors the wheel angle, so each
    wheel's travel is short by less than one count, eps_s = 2 pi r/cpr [m]; the heading, a
    difference of the two, is off by less than eps_phi = eps_s/L [rad] for every integrator;
    the position after a path of length S by at most eps_s + S eps_phi [m] (exact arcs)."""
    eps_s = 2 * math.pi * ROBOT["r"] / ENCODER["cpr"]
    eps_phi = eps_s / ROBOT["b"]
    S = float(np.hypot(np.diff(res["robot.x"]), np.diff(res["robot.y"])).sum())
    return dict(eps_s=eps_s, eps_phi=eps_phi, path_length=S, pos=eps_s + S * eps_phi)


def can_leg(res, odo_rate: int = ODO_RATE, period: float = 2e-3) -> dict:
    """Counts sampled by the odometry instances, sent as frames over a virtual CAN bus.

    Under Jacobi an odometry instance steps [t_j, t_j + R h] on the counts of row j and
    publishes at row j + R, so the pose after the k-th frame is compared with the
    odo_exact FMU's output at row j_k + R. Frames leave every ``period`` [s] of wall time. Returns demo_leg.run's dict plus
    ``max_diff_fmu`` [m or rad], the largest difference to the FMU estimate.
    """
    from can_bridge import demo_leg

    rows = np.arange(0, res.n_rows - odo_rate, odo_rate)
    leg = demo_leg.run(res["time"][rows], res["enc_L.count"][rows], res["enc_R.count"][rows],
                       r=ROBOT["r"], L=ROBOT["b"], cpr=ENCODER["cpr"], bits=ENCODER["bits"],
                       method="exact", period=period)
    fmu = np.stack([res[f"odo_exact.{c}"][rows + odo_rate] for c in ("x", "y", "phi")], -1)
    n = len(leg["pose_can"])
    leg["max_diff_fmu"] = (float(np.max(np.abs(leg["pose_can"] - fmu[:n]))) if n == len(rows)
                           else float("inf"))
    return leg


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu demo", description=__doc__)
    p.add_argument("--out", default="out/demo", help="output folder (default: %(default)s)")
    p.add_argument("--stop", type=float, default=20.0, help="stop time [s] (default: %(default)s)")
    p.add_argument("--step", type=float, default=STEP, help="base step [s] (default: %(default)s)")
    p.add_argument("--algorithm", default="jacobi", choices=("jacobi", "gauss-seidel"))
    p.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--no-can", action="store_true", help="skip the CAN leg")
    a = p.parse_args(argv)
    if not a.step > 0 or not a.stop > 0:
        p.error("--step and --stop must be > 0")

    print(f"building/reusing the FMUs ({', '.join(FMU_NAMES)}), FMI {a.fmi} ...", flush=True)
    fmus = reference_fmus(fmi=a.fmi)
    system = reference_system(fmus)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    sim = system.build(a.algorithm)
    res = sim.run(stop=a.stop, step=a.step, out=out / "demo.csv")
    n = res.n_rows - 1
    print(f"{len(system.instances)} FMU instances, {n} steps of {a.step} s ({a.algorithm}), "
          f"odometry every {ODO_RATE * a.step:g} s: {res.wall_time:.2f} s wall "
          f"({a.stop / res.wall_time:.1f}x real time)")
    b = quantisation_bounds(res)
    lag = odometry_lag(sim, res)
    print(f"path length {b['path_length']:.2f} m, encoder {ENCODER['cpr']} counts/rev "
          f"({b['eps_s'] * 1e3:.3f} mm per count, heading quantum {b['eps_phi']:.2e} rad); "
          f"estimates compared with the true pose {lag} steps earlier (when their counts were taken)")
    errs = odometry_errors(res, lag)
    print(f"\n{'integrator':<10} {'final pos. err [m]':>19} {'max pos. err [m]':>17} "
          f"{'final heading err [rad]':>24} {'max heading err [rad]':>22}")
    for m, e in errs.items():
        print(f"{m:<10} {e['pos_final']:>19.3e} {e['pos_max']:>17.3e} {e['phi_final']:>24.3e} "
              f"{e['phi_max']:>22.3e}")
    print(f"quantisation bounds: heading < {b['eps_phi']:.3e} rad for every integrator, exact-arc position "
          f"< {b['pos']:.3e} m (one count per wheel plus the heading bound over the path)")
    if not a.no_can and a.algorithm == "jacobi":
        leg = can_leg(res)
        c, lat = leg["counters"], leg["latency"]
        print(f"\nCAN leg (python-can virtual bus, WMR_ENC_01 frames with counter, CRC-8 and sensor time): "
              f"{c['frames_rx']} frames received, {c['accepted']} accepted, {c['updates']} estimator "
              f"updates, {c['bad_checksum']} bad CRC; one frame per odometry step ({ODO_RATE * STEP:g} s) "
              f"where the DBC cycle is 10 ms, so counter_gap counts {c['counter_gap']} cycles without a frame")
        print(f"exact estimate over CAN vs odometry FMU without CAN: max |difference| "
              f"{leg['max_diff_fmu']:.3e}; frame-to-pose latency p50 {lat['p50'] * 1e3:.3f} ms, "
              f"p99 {lat['p99'] * 1e3:.3f} ms")
        if not leg["max_diff_fmu"] <= 1e-12:
            print("error: the estimate over CAN differs from the estimate without CAN", file=sys.stderr)
            return 1
    print(f"\nwrote {out / 'demo.csv'}")
    if not a.no_plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.2, 1]})
        ax.plot(res["traj.x_ref"], res["traj.y_ref"], "k:", lw=1, label="reference")
        ax.plot(res["robot.x"], res["robot.y"], "k-", lw=2, label="true (dynamics)")
        i = np.arange(ODO_RATE, res.n_rows, ODO_RATE)
        i = i[i >= lag]
        for m in METHODS:
            ax.plot(res[f"odo_{m}.x"][i], res[f"odo_{m}.y"][i], "-", lw=1, label=f"odometry {m}")
            err = np.hypot(res[f"odo_{m}.x"][i] - res["robot.x"][i - lag],
                           res[f"odo_{m}.y"][i] - res["robot.y"][i - lag])
            ax2.semilogy(res["time"][i], np.maximum(err, 1e-9), lw=1, label=m)
        ax2.axhline(b["pos"], color="grey", ls="--", lw=1, label="quantisation bound (exact)")
        ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.axis("equal"); ax.grid(True)
        ax.legend(fontsize=8); ax.set_title("true and estimated paths")
        ax2.set_xlabel("time [s]"); ax2.set_ylabel("position error [m]"); ax2.grid(True, which="both")
        ax2.legend(fontsize=8); ax2.set_title("odometry position error")
        fig.tight_layout()
        fig.savefig(out / "demo.png", dpi=110); plt.close(fig)
        print(f"wrote {out / 'demo.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
