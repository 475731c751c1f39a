"""Reference results ``fmus/<Name>/<Name>_ref.csv``: the pure-Python run of the scripted sequence.

    python -m wmr_fmu.fmi.reference [NAME ...]

Each row: time, the inputs held over the step that ends there (row 0: the
inputs at the start), the outputs at that time. Numbers are written with
17 significant digits, so they read back bit-exact.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def ref_path(defn) -> Path:
    return Path(defn.path).parent / f"{defn.name}_ref.csv"


def write_reference(defn) -> Path:
    p = ref_path(defn)
    with open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(defn.columns())
        for row in defn.run():
            w.writerow([repr(float(x)) if isinstance(x, float) else x for x in row])
    return p


def read_reference(defn):
    """(columns, rows as lists of floats)."""
    with open(ref_path(defn), newline="") as f:
        r = csv.reader(f)
        cols = next(r)
        return cols, [[float(x) for x in row] for row in r]


def main(argv=None):
    from wmr_fmu import catalog
    names = list(sys.argv[1:] if argv is None else argv) or list(catalog.catalog())
    for n in names:
        print(write_reference(catalog.get(n)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
