"""Co-simulation masters on the reference closed-loop system: co_sim vs fmpy.ssp vs libcosim.

Same FMUs, same SSP, same run: the reference system of ``wmr-fmu demo`` (Trajectory ->
two WheelSpeedPI -> two DCMotor -> DiffDriveDynamics -> two WheelEncoder -> three
DiffDriveOdometry) for --stop seconds at --step, Jacobi in all three masters.

Printed per master: wall time, real-time factor (simulated / wall), time per step, and the
master's own overhead per instance and step = (wall - the FMUs' own doStep time) /
(instances x steps). The doStep time is measured once by co_sim's profiling run (same FMUs,
same calls), so it is the same figure for every master. Ratios are fmpy/co_sim and
libcosim/co_sim.

    python benchmarks/bench_cosim.py            # 60 s at 1 ms (about two minutes)
    python benchmarks/bench_cosim.py --quick    # 1 s at 1 ms, smoke test
    python benchmarks/bench_cosim.py --native   # native FMUs (fmus/dist/native), if built
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stop", type=float, default=60.0, help="simulated time [s] (default: %(default)s)")
    p.add_argument("--step", type=float, default=1e-3, help="base step [s] (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="1 s of simulated time")
    p.add_argument("--native", action="store_true", help="use the native FMUs instead of pythonfmu")
    p.add_argument("--skip", nargs="*", default=[], choices=["fmpy", "libcosim"], help="masters to skip")
    a = p.parse_args(argv)
    stop = 1.0 if a.quick else a.stop

    from co_sim.reference import run_fmpy_ssp, run_libcosim
    from co_sim.ssp import export_ssp
    from wmr_fmu.demo import reference_fmus, reference_system

    fmus = reference_fmus(fmi=2, native=a.native)
    system = reference_system(fmus)
    n_inst, n_steps = len(system.instances), int(round(stop / a.step))
    signals = ["robot.x", "robot.y", "robot.phi", "odo_exact.x", "odo_exact.y"]
    rows = {}
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        ssp = export_ssp(system, Path(tmp) / "reference.ssp", step=a.step, stop=stop)

        res = system.run(stop=stop, step=a.step, algorithm="jacobi")
        rows["co_sim"] = res.wall_time
        ours = {s: res[s][1:] for s in signals}
        prof = reference_system(fmus).run(stop=stop, step=a.step, algorithm="jacobi", profile=True)
        do_step = sum(v["do_step_s"] for v in prof.profile.values())
        calls = {n: (len(c.component._in), len(c.component._out)) for n, c in system.instances.items()}

        if "libcosim" not in a.skip:
            _, lc, wall = run_libcosim(ssp, stop, a.step, signals)
            rows["libcosim"] = wall
            dev = max(float(np.max(np.abs(lc[s] - ours[s]))) for s in signals)
            print(f"libcosim vs co_sim: max |difference| over {', '.join(signals)} = {dev:.3g}")
        if "fmpy" not in a.skip:
            _, fp, wall = run_fmpy_ssp(ssp, stop, a.step, signals)
            rows["fmpy.ssp"] = wall

    print(f"\nreference system: {n_inst} FMU instances ({'native' if a.native else 'pythonfmu'}, FMI 2), "
          f"{stop:g} s at {a.step:g} s = {n_steps} steps")
    print(f"FMUs' own doStep time (co_sim profile run): {do_step:.3f} s "
          f"= {do_step / (n_inst * n_steps) * 1e6:.2f} us per instance and step")
    print("batched FMI calls per instance and step in co_sim (set groups, get groups): "
          + ", ".join(f"{n} {i}+{o}" for n, (i, o) in calls.items()))
    print(f"\n{'master':<10} {'wall [s]':>9} {'RTF':>7} {'us/step':>9} {'overhead us/(inst*step)':>24} "
          f"{'time / co_sim':>14}")
    for name, wall in rows.items():
        over = (wall - do_step) / (n_inst * n_steps) * 1e6
        print(f"{name:<10} {wall:>9.3f} {stop / wall:>7.2f} {wall / n_steps * 1e6:>9.1f} {over:>24.2f} "
              f"{wall / rows['co_sim']:>14.2f}")
    if "fmpy.ssp" in rows:
        r = rows["fmpy.ssp"] / rows["co_sim"]
        target = 5.0 if a.native else 1.5
        print(f"\nco_sim is {r:.2f}x faster than fmpy.ssp.simulate_ssp (target >= {target}x): "
              f"{'met' if r >= target else 'NOT met'}")
    if "libcosim" in rows:
        r = rows["libcosim"] / rows["co_sim"]
        print(f"co_sim vs libcosim: libcosim takes {r:.2f}x co_sim's time (target >= 1): "
              f"{'met' if r >= 1 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
