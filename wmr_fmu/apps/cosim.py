"""`co-sim run SYSTEM.ssp --stop T --step h [--algorithm jacobi|gauss-seidel] [--out results.csv] [--plot]`, `co-sim export SYSTEM.ssp --fmu X.fmu` and `co-sim sweep`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from co_sim.archive import UnsafeArchive
from co_sim.component import StepFailed
from co_sim.system import ALGORITHMS, LoopNotConverged, SystemDefinitionError

from .dispatch import dispatch


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return v


def _finite(text):
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _open_ssp(path):
    """The imported SSP, or None after a one-line refusal on stderr."""
    from co_sim.ssp import import_ssp
    try:
        return import_ssp(path)
    except (SystemDefinitionError, UnsafeArchive, FileNotFoundError, ValueError) as e:
        print(f"co-sim: {e}", file=sys.stderr)
    except (OSError, RuntimeError) as e:
        print(f"co-sim: {path}: {type(e).__name__}: {e}", file=sys.stderr)
    return None


def run_main(argv) -> int:
    """Exit status: 0 done, 1 a step failed or a loop did not converge (results so far kept),
    2 refused input (archive, SSP, parameter, options), 3 done but the result is flagged."""
    p = argparse.ArgumentParser(prog="co-sim run", description="run an SSP system and write the recorded signals")
    p.add_argument("ssp", help="SSP archive (.ssp)")
    p.add_argument("--stop", type=_finite, help="stop time [s] (default: the SSP's default experiment)")
    p.add_argument("--step", type=_finite, help="base step [s] (default: the SSP's base step)")
    p.add_argument("--start", type=_finite, help="start time [s] (default: the SSP's, else 0)")
    p.add_argument("--algorithm", choices=ALGORITHMS, help="default: the SSP's, else jacobi")
    p.add_argument("--out", default="results.csv", help="CSV file (default: %(default)s)")
    p.add_argument("--record-every", type=_positive_int, default=1, metavar="N",
                   help="record every N-th step and the last (default: every step)")
    p.add_argument("--plot", action="store_true", help="write PNG figures next to the CSV")
    p.add_argument("--signals", metavar="PATTERN",
                   help="signals to plot: comma-separated patterns on instance.variable, e.g. 'robot.*,enc_L.count' "
                        "(default: every signal that is not constant over the run)")
    p.add_argument("--realtime", action="store_true", help="pace steps to the wall clock")
    p.add_argument("--rt-factor", type=_finite, default=1.0, help="with --realtime: run this many times "
                   "faster than the wall clock (> 0, default 1)")
    a = p.parse_args(argv)

    ssp = _open_ssp(a.ssp)
    if ssp is None:
        return 2
    try:
        stop = a.stop if a.stop is not None else ssp.stop
        step = a.step if a.step is not None else ssp.step
        start = a.start if a.start is not None else ssp.start
        if stop is None or step is None:
            print("co-sim: give --stop and --step (the SSP does not define them)", file=sys.stderr)
            return 2
        algorithm = a.algorithm or ssp.algorithm or "jacobi"
        if algorithm not in ALGORITHMS:
            print(f"co-sim: {a.ssp}: algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}",
                  file=sys.stderr)
            return 2
        out = Path(a.out)
        try:
            res = ssp.system.run(stop=stop, step=step, start=start, algorithm=algorithm,
                                 realtime=a.realtime, rt_factor=a.rt_factor, out=out,
                                 record_every=a.record_every)
        except (StepFailed, LoopNotConverged) as e:
            r = getattr(e, "result", None)
            if isinstance(e, StepFailed) and (r is None or r.n_rows == 0):
                print(f"co-sim: {a.ssp}: {e}", file=sys.stderr)  # refused while instantiating/initialising
                return 2
            print(f"co-sim: {e}\nco-sim: results up to t = {r.time[r.n_rows - 1]:.9g} s kept in {out}",
                  file=sys.stderr)
            if a.plot:
                try:
                    r.plot(out.parent, prefix=out.stem + "_", signals=a.signals)
                except ValueError as pe:
                    print(f"co-sim: --signals: {pe}", file=sys.stderr)
            return 1
        except (SystemDefinitionError, ValueError) as e:
            print(f"co-sim: {a.ssp}: {e}", file=sys.stderr)
            return 2
        except (OSError, RuntimeError) as e:
            print(f"co-sim: {a.ssp}: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        print(f"{ssp.system.name}: {n_steps(stop, start, step)} steps of {step} s ({algorithm}) in "
              f"{res.wall_time:.3f} s wall, {len(res.names)} signals, {res.n_rows} rows -> {out}")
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
        for f in res.flags:
            print(f"co-sim: WARNING: result may be wrong: {f}", file=sys.stderr)
        return 3 if res.flags else 0
    finally:
        ssp.close()


def export_main(argv) -> int:
    """Exit status: 0 written, 2 refused input (archive, SSP, names, what the engine cannot carry)."""
    p = argparse.ArgumentParser(prog="co-sim export", description="export an SSP system as one "
                                "Co-Simulation FMU (FMU Manipulation Toolbox container, Jacobi)")
    p.add_argument("ssp", help="SSP archive (.ssp)")
    p.add_argument("--fmu", required=True, help="FMU file to write")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default: %(default)s)")
    p.add_argument("--step", type=_finite, help="fixed step [s] (default: the SSP's base step)")
    p.add_argument("--input", action="append", metavar="INST.VAR",
                   help="unconnected input to expose (repeat; default: every unconnected input)")
    p.add_argument("--output", action="append", metavar="INST.VAR",
                   help="output to expose (repeat; default: the SSP's recorded signals, else every output)")
    p.add_argument("--parameter", action="append", metavar="INST.VAR",
                   help="parameter to expose (repeat; default: those the SSP sets); naming any replaces that set")
    a = p.parse_args(argv)

    ssp = _open_ssp(a.ssp)
    if ssp is None:
        return 2
    try:
        step = a.step if a.step is not None else ssp.step
        if step is None:
            print("co-sim: give --step (the SSP does not define a base step)", file=sys.stderr)
            return 2
        import warnings
        from co_sim.export import ExportWarning
        try:
            with warnings.catch_warnings(record=True) as notes:
                warnings.simplefilter("always", ExportWarning)
                out = ssp.system.export_fmu(a.fmu, fmi=a.fmi, step=step, inputs=a.input, outputs=a.output,
                                            parameters=a.parameter, algorithm=ssp.algorithm or "jacobi",
                                            start=ssp.start or 0.0, stop=ssp.stop)
            for w in notes:
                if issubclass(w.category, ExportWarning):
                    print(f"co-sim: warning: {w.message}", file=sys.stderr)
                else:
                    warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        except (SystemDefinitionError, ValueError) as e:
            print(f"co-sim: {a.ssp}: {e}", file=sys.stderr)
            return 2
        except OSError as e:
            print(f"co-sim: {a.fmu}: {type(e).__name__}: {e}", file=sys.stderr)
            return 2
        print(f"{ssp.system.name}: {len(ssp.system.instances)} FMUs, step {step} s -> {out} (FMI {a.fmi})")
        return 0
    finally:
        ssp.close()


def n_steps(stop, start, step) -> int:
    return int(round((stop - start) / step))


COMMANDS = {
    "run": (run_main, "run an SSP system and write the recorded signals"),
    "export": (export_main, "export an SSP system as one Co-Simulation FMU (FMI 2 or 3)"),
    "sweep": ("co_sim.batch:main", "parameter sweep / Monte Carlo of a system or FMU (co-sim sweep -h)"),
}


def main(argv=None) -> int:
    return dispatch("co-sim", "Co-simulation master for FMUs (SSP systems)", COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
