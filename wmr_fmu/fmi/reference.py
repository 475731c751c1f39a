"""The reference result of an FMU: the ``default`` case of its golden file ``fmus/<Name>/vectors.csv``.

The file is written by ``python -m wmr_fmu.native.vectors`` (the pure-Python run of the
scripted sequence for the defaults and the definition's cases). Here each row is: time,
the inputs held over the step that ends there (row 0: the inputs at the start), the
outputs at that time; floats read back bit-exact (17 significant digits).
"""

from __future__ import annotations

import csv
from pathlib import Path


def ref_path(defn) -> Path:
    return Path(defn.path).parent / "vectors.csv"


def read_reference(defn):
    """(columns, rows as lists of floats) of the default case: ``defn.columns()`` order."""
    path = ref_path(defn)
    if not path.is_file():
        raise FileNotFoundError(f"no golden file {path}; run python -m wmr_fmu.native.vectors {defn.name}")
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        t, h = header.index("time"), header.index("h")
        cols = [header[t], *header[h + 1:]]
        rows = [[float(row[t]), *map(float, row[h + 1:])] for row in r if row[0] == "default"]
    if not rows:
        raise ValueError(f"{path}: no rows of case 'default'")
    return cols, rows
