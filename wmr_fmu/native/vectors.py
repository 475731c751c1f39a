"""Test vectors for the native FMUs, from the Python reference.

    python -m wmr_fmu.native.vectors [NAMES]

For every FMU, runs the catalog definition's scripted input sequence
through its pure-Python adapter (the code the pythonfmu FMUs run, which calls
``wmr_fmu.models``) for several parameter sets and writes
``fmus/<Name>/vectors.csv`` (the FMU's one golden file; its ``default`` case
is the reference of the Python FMUs too): one row per communication point with the
columns ``case``, the parameters (enumerations as their FMI integer), ``time``,
``h`` (the step that led to this row, 0 on the first), the inputs and the
outputs. Floats are written with 17 significant digits (round trip exact).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

from .build import load, model_dir


def vectors_path(name) -> Path:
    return model_dir(name) / "vectors.csv"


def cases(name, defn):
    """[(case name, parameter overrides)]: defaults, each integrator, the model's own."""
    out = [("default", {})]
    integ = defn.by_name.get("integrator")
    if integ is not None:
        out += [(f"integrator={it}", {"integrator": it}) for it in integ.items if it != integ.start]
    out += [(f"case{k}", dict(c)) for k, c in enumerate(defn.cases, 1)]
    return out


def _fmt(x):
    if isinstance(x, bool):
        return str(int(x))
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def vectors(name, defn=None):
    """(header, rows) of the vector file of ``name``."""
    defn = defn or load(name)
    params = defn.parameters
    header = ["case", *[p.name for p in params], "time", "h", *defn.columns()[1:]]
    steps = [0.0] + [h for _, h, _ in defn.schedule()]
    rows = []
    for cname, over in cases(name, defn):
        p = {**defn.defaults(), **over}
        praw = [v.to_raw(p[v.name]) for v in params]
        for h, r in zip(steps, defn.run(over), strict=True):
            rows.append([cname, *praw, r[0], h, *r[1:]])
    return header, rows


def write(name) -> Path:
    header, rows = vectors(name)
    path = vectors_path(name)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            w.writerow([r[0], *map(_fmt, r[1:])])
    return path


def read(name, path=None):
    """(header, rows as list of dicts with floats, case as str) of a committed vector file
    (``path``, default the FMU's ``vectors.csv``)."""
    path = Path(path) if path is not None else vectors_path(name)
    if not path.is_file():
        raise FileNotFoundError(f"no golden file {path}; run python -m wmr_fmu.native.vectors {name}")
    with open(path, newline="") as f:
        rd = csv.reader(f)
        header = next(rd)
        rows = [{k: (v if k == "case" else float(v)) for k, v in zip(header, r)} for r in rd]
    return header, rows


def _all():
    from wmr_fmu import catalog
    return catalog.definition_files()


def main(argv=None) -> int:
    names = list(sys.argv[1:] if argv is None else argv) or list(_all())
    for n in names:
        print(write(n))
    return 0


if __name__ == "__main__":
    sys.exit(main())
