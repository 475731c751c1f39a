"""`co-sim run SYSTEM.ssp --stop T --step h [--algorithm jacobi|gauss-seidel] [--out results.csv] [--plot]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .archive import UnsafeArchive
from .component import StepFailed
from .system import ALGORITHMS, SystemDefinitionError


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["sweep"]:  # owns its arguments: co_sim.batch
        from .batch import main as sweep_main
        return sweep_main(argv[1:])
    p = argparse.ArgumentParser(prog="co-sim", description="Co-simulation master for FMUs (SSP systems)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("sweep", help="parameter sweep / Monte Carlo of a system or FMU (co-sim sweep -h)")
    r = sub.add_parser("run", help="run an SSP system and write the recorded signals")
    r.add_argument("ssp", help="SSP archive (.ssp)")
    r.add_argument("--stop", type=float, help="stop time [s] (default: the SSP's default experiment)")
    r.add_argument("--step", type=float, help="base step [s] (default: the SSP's base step)")
    r.add_argument("--start", type=float, help="start time [s] (default: the SSP's, else 0)")
    r.add_argument("--algorithm", choices=ALGORITHMS, help="default: the SSP's, else jacobi")
    r.add_argument("--out", default="results.csv", help="CSV file (default: %(default)s)")
    r.add_argument("--plot", action="store_true", help="write PNG figures next to the CSV")
    r.add_argument("--realtime", action="store_true", help="pace steps to the wall clock")
    a = p.parse_args(argv)

    from .ssp import import_ssp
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
                e.result.plot(out.parent, prefix=out.stem + "_")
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
            for f in res.plot(out.parent, prefix=out.stem + "_"):
                print(f"wrote {f}")
        return 0
    finally:
        ssp.close()


if __name__ == "__main__":
    sys.exit(main())
