"""``wmr-fmu build`` and ``wmr-fmu list``: the catalog as FMI 2.0 and 3.0 FMUs (python or native backend)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wmr_fmu import catalog as _catalog
from wmr_fmu.build import DIST, build


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu build", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all)")
    p.add_argument("--fmi", type=int, choices=(2, 3), action="append",
                   help="FMI version (repeatable; default: both)")
    p.add_argument("--out", type=Path, default=None, help=f"output folder (default: {DIST})")
    p.add_argument("--force", action="store_true", help="rebuild even when nothing changed")
    p.add_argument("-j", "--jobs", type=int, default=None, help="parallel build processes")
    p.add_argument("--backend", choices=("python", "native"), default="python",
                   help="python: pythonfmu/pythonfmu3 (default); native: C (wmr_fmu.native, fmus/dist/native)")
    p.add_argument("--platforms", default=None,
                   help="native backend: comma list of linux64, win64, linux-aarch64, darwin64, darwin-aarch64 "
                        "(default: every platform whose toolchain is installed, always the host's)")
    a = p.parse_args(argv)
    if a.platforms is not None and a.backend != "native":
        p.error("--platforms is for --backend native (the python backend builds for the host)")
    if a.backend == "native":
        from wmr_fmu.native.build import main as native_main
        return native_main([*a.names, *(["--fmi", str(a.fmi[0])] if a.fmi and len(a.fmi) == 1 else []),
                            *(["--out", str(a.out)] if a.out else []), *(["--force"] if a.force else []),
                            *(["--platforms", a.platforms] if a.platforms is not None else [])])
    try:
        paths = build(a.names or None, tuple(a.fmi or (2, 3)), a.out, a.jobs, a.force, log=print)
    except ValueError as e:
        p.error(str(e))
    print(f"{len(paths)} FMU(s) up to date in {a.out or DIST}")
    return 0


def _fmt(v):
    if v.type == "Enumeration":
        return f"{v.start} ({'|'.join(v.items)})" if v.start is not None else "|".join(v.items)
    return "" if v.start is None else repr(v.start)


def list_main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu list", description="print the FMU catalog")
    p.add_argument("names", nargs="*", metavar="NAME")
    a = p.parse_args(argv)
    cat = _catalog.catalog()
    for name in a.names or cat:
        if name not in cat:
            p.error(f"unknown FMU {name!r}; the catalog has {', '.join(cat)}")
        d = cat[name]
        print(f"{name}: {d.description}")
        for v in d.variables:
            unit = v.unit or ("-" if v.type != "Enumeration" else v.enum_type)
            default = f" default={_fmt(v)}" if v.causality in ("parameter", "input") else ""
            print(f"  {v.causality:<9} {v.name:<12} {v.type:<11} [{unit}]{default}  {v.description}")
        print()
    sys.stdout.flush()
    return 0
