"""Write examples/reference_system.ssp: the `wmr-fmu demo` closed loop as an SSP 1.0 archive.

The system is built by ``wmr_fmu.apps.demo.reference_system`` from the catalog FMUs (built
first if needed) and exported by ``co_sim.ssp.export_ssp`` with the demo's base step and
stop time, so libcosim, fmpy.ssp and ``co-sim run`` can run it:

    python examples/make_reference_ssp.py [--fmi 2] [--out examples/reference_system.ssp]
    co-sim run examples/reference_system.ssp --out out/reference.csv --plot
"""

import argparse
import sys
from pathlib import Path

from co_sim.ssp import export_ssp
from wmr_fmu.apps.demo import STEP, reference_fmus, reference_system


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    p.add_argument("--step", type=float, default=STEP, help="base step [s] (default: %(default)s)")
    p.add_argument("--stop", type=float, default=20.0, help="stop time [s] (default: %(default)s)")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent / "reference_system.ssp"))
    a = p.parse_args(argv)
    path = export_ssp(reference_system(reference_fmus(fmi=a.fmi)), a.out, step=a.step, stop=a.stop)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
