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


def fmi_value(fmi, var, value, params):
    """The reference ``value`` of output ``var`` as an FMI ``fmi`` FMU gives it: a counter output's
    register (the reference's value) is an FMI 2 signed reading of width ``params[var.width]``
    (docs/fmus_counters.md); anything else as is."""
    if fmi == 2 and var.type == "UInt64" and var.causality == "output":
        from wmr_fmu.fmi.definition import fmi2_counter
        return fmi2_counter(int(value), int(params[var.width]))
    return value


def read_reference(defn, fmi=3):
    """(columns, rows as lists of floats) of the default case, in ``defn.columns()`` order,
    with the outputs as an FMI ``fmi`` FMU gives them (``fmi_value``)."""
    from wmr_fmu.native.vectors import read

    path = ref_path(defn)
    header, rows = read(defn.name, path)
    cols = ["time", *header[header.index("h") + 1:]]
    by = defn.by_name
    out = [[float(fmi_value(fmi, by[c], r[c], r)) if c in by else r[c] for c in cols]
           for r in rows if r["case"] == "default"]
    if not out:
        raise ValueError(f"{path}: no rows of case 'default'")
    return cols, out
