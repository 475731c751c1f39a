"""Vectorised stepping of many differential-drive robots against a plain Python loop.

Steps N robots (default 10^5) for S steps (default 1,000) with one vectorised
``DiffDrive.step`` call per step, then times a plain Python loop (one scalar
``DiffDrive.step`` call per robot per step) on a subset (default 10^3 robots x
100 steps) and scales it per robot-step. Both run in this process, one after the
other, and the loop's poses are checked against the batch's.

    python benchmarks/bench_kinematics.py [--robots N] [--steps S] [--loop-robots n] [--loop-steps s]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wmr_fmu.models.diffdrive import DiffDrive


def fleet(n, seed=0):
    rng = np.random.default_rng(seed)
    q0 = np.stack([rng.uniform(-10, 10, n), rng.uniform(-10, 10, n), rng.uniform(-np.pi, np.pi, n)], -1)
    return q0, rng.uniform(-10, 10, n), rng.uniform(-10, 10, n)


def run_batch(model, q, omega_L, omega_R, steps, T, method):
    for _ in range(steps):
        q = model.step(q, omega_L, omega_R, T=T, method=method)
    return q


def run_loop(model, q, omega_L, omega_R, steps, T, method):
    out = []
    for k in range(q.shape[0]):
        qk, wl, wr = q[k].copy(), float(omega_L[k]), float(omega_R[k])
        for _ in range(steps):
            qk = model.step(qk, wl, wr, T=T, method=method)
        out.append(qk)
    return np.array(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=100_000)
    p.add_argument("--steps", type=int, default=1_000)
    p.add_argument("--loop-robots", type=int, default=1_000)
    p.add_argument("--loop-steps", type=int, default=100)
    p.add_argument("--method", default="exact", choices=("euler", "rk2", "exact"))
    p.add_argument("--T", type=float, default=0.01, help="step [s]")
    a = p.parse_args(argv)
    if min(a.robots, a.steps, a.loop_robots, a.loop_steps) < 1:
        p.error("--robots, --steps, --loop-robots and --loop-steps must be >= 1")
    if a.loop_robots > a.robots:
        p.error(f"--loop-robots ({a.loop_robots}) must not exceed --robots ({a.robots})")

    model = DiffDrive(r=0.05, L=0.3)
    q0, wl, wr = fleet(a.robots)

    t0 = time.perf_counter()
    q_batch = run_batch(model, q0, wl, wr, a.steps, a.T, a.method)
    t_batch = time.perf_counter() - t0
    rate_batch = a.robots * a.steps / t_batch

    n = a.loop_robots
    t0 = time.perf_counter()
    q_loop = run_loop(model, q0[:n], wl[:n], wr[:n], a.loop_steps, a.T, a.method)
    t_loop = time.perf_counter() - t0
    rate_loop = n * a.loop_steps / t_loop

    q_check = run_batch(model, q0[:n], wl[:n], wr[:n], a.loop_steps, a.T, a.method)
    err = float(np.max(np.abs(q_loop - q_check)))
    if not np.all(np.isfinite(q_batch)) or err > 1e-9:
        raise SystemExit(f"loop and batch disagree: max |dq| = {err:.3g}")

    print(f"differential drive, method={a.method}, T={a.T} s")
    print(f"vectorised: {a.robots} robots x {a.steps} steps, one call per step: "
          f"{t_batch:.3f} s, {rate_batch:.3e} robot-steps/s")
    print(f"python loop: {n} robots x {a.loop_steps} steps (subset, scaled per robot-step): "
          f"{t_loop:.3f} s, {rate_loop:.3e} robot-steps/s")
    print(f"speed-up vectorised / loop: {rate_batch / rate_loop:.1f}x (loop equals batch to {err:.1e})")
    return rate_batch, rate_loop


if __name__ == "__main__":
    main()
