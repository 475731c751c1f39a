"""`co-sim run SYSTEM.ssp --stop T --step h [--algorithm jacobi|gauss-seidel] [--out results.csv] [--plot]` and `co-sim sweep`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from co_sim.archive import UnsafeArchive
from co_sim.component import StepFailed
from co_sim.system import ALGORITHMS, SystemDefinitionError

from .dispatch import dispatch


def run_main(argv) -> int:
    p = argparse.ArgumentParser(prog="co-sim run", description="run an SSP system and write the recorded signals")
    p.add_argument("ssp", help="SSP archive (.ssp)")
    p.add_argument("--stop", type=float, help="stop time [s] (default: the SSP's default experiment)")
    p.add_argument("--step", type=float, help="base step [s] (default: the SSP's base step)")
    p.add_argument("--start", type=float, help="start time [s] (default: the SSP's, else 0)")
    p.add_argument("--algorithm", choices=ALGORITHMS, help="default: the SSP's, else jacobi")
    p.add_argument("--out", default="results.csv", help="CSV file (default: %(default)s)")
    p.add_argument("--plot", action="store_true", help="write PNG figures next to the CSV")
    p.add_argument("--signals", metavar="PATTERN",
                   help="signals to plot: comma-separated patterns on instance.variable, e.g. 'robot.*,enc_L.count' "
                        "(default: every signal that is not constant over the run)")
    p.add_argument("--realtime", action="store_true", help="pace steps to the wall clock")
    a = p.parse_args(argv)

    from co_sim.ssp import import_ssp
    try:
        ssp = import_ssp(a.ssp)
    except (SystemDefinitionError, UnsafeArchive, FileNotFoundError, ValueError) as e:
        print(f"co-sim: {e}", file=sys.stderr)
        return 2
    try:
        stop = a.stop if a.stop is not None else ssp.stop
        step = a.step if a.step is not None else ssp.step
        start = a.start if a.start is not None else ssp.start
        if stop is None or step is None:
            print("co-sim: give --stop and --step (the SSP does not define them)", file=sys.stderr)
            return 2
        algorithm = a.algorithm or ssp.algorithm or "jacobi"
        out = Path(a.out)
        try:
            res = ssp.system.run(stop=stop, step=step, start=start, algorithm=algorithm,
                                 realtime=a.realtime, out=out)
        except StepFailed as e:
            print(f"co-sim: {e}\nco-sim: results up to t = {e.result['time'][-1]:.9g} s kept in {out}",
                  file=sys.stderr)
            if a.plot:
                e.result.plot(out.parent, prefix=out.stem + "_", signals=a.signals)
            return 1
        except (SystemDefinitionError, ValueError) as e:
            print(f"co-sim: {e}", file=sys.stderr)
            return 2
        print(f"{ssp.system.name}: {res.n_rows - 1} steps of {step} s ({algorithm}) in "
              f"{res.wall_time:.3f} s wall, {len(res.names)} signals -> {out}")
        if res.realtime:
            print(f"real time: {res.realtime['deadline_misses']} deadline misses of "
                  f"{res.realtime['steps']} steps, worst {res.realtime['max_lateness_s'] * 1e3:.3f} ms late")
        if a.plot:
            try:
                figures = res.plot(out.parent, prefix=out.stem + "_", signals=a.signals)
            except ValueError as e:
                print(f"co-sim: --signals: {e}", file=sys.stderr)
                return 2
            for f in figures:
                print(f"wrote {f}")
        return 0
    finally:
        ssp.close()


COMMANDS = {
    "run": (run_main, "run an SSP system and write the recorded signals"),
    "sweep": ("co_sim.batch:main", "parameter sweep / Monte Carlo of a system or FMU (co-sim sweep -h)"),
}


def main(argv=None) -> int:
    return dispatch("co-sim", "Co-simulation master for FMUs (SSP systems)", COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
