"""The reference result of an FMU: the ``default`` case of its golden file ``fmus/<Name>/vectors.csv``.

The file is written by ``python -m wmr_fmu.native.vectors`` (the pure-Python run of the
scripted sequence for the defaults and the definition's cases). Here each row is: time,
the inputs held over the step that ends there (row 0: the inputs at the start), the
outputs at that time; floats read back bit-exact (17 significant digits).
"""

from __future__ import annotations

from pathlib import Path


def ref_path(defn) -> Path:
    return Path(defn.path).parent / "vectors.csv"


def read_reference(defn):
    """(columns, rows as lists of floats) of the default case, in ``defn.columns()`` order."""
    from wmr_fmu.native.vectors import read

    path = ref_path(defn)
    header, rows = read(defn.name, path)
    cols = ["time", *header[header.index("h") + 1:]]
    out = [[r[c] for c in cols] for r in rows if r["case"] == "default"]
    if not out:
        raise ValueError(f"{path}: no rows of case 'default'")
    return cols, out
