"""Replay test vectors through an FMU with fmpy (any FMU of the catalog, native or Python).

``replay(fmu, vectors_rows, fmi)`` instantiates the FMU once per case, sets the
case's parameters and first inputs in initialisation mode, then for every row
sets the inputs and does the row's step; it returns the outputs at every row,
in the same layout as the vectors, for comparison by the caller.
"""

from __future__ import annotations

import shutil

import numpy as np

from wmr_fmu.fmi.host import Slave


class Fmu(Slave):
    """A thin fmpy wrapper addressing variables by name (Real/Float64, Integer/Int32, Enumeration,
    Boolean), instantiated by ``start`` with fmpy's default callbacks (see wmr_fmu.fmi.host.Slave)."""

    def __init__(self, path, unzipdir=None, instance_name="replay"):
        super().__init__(path, name=instance_name, unzip_dir=unzipdir)

    @property
    def unzipdir(self):
        return self.dir

    @property
    def instance_name(self):
        return self.name

    def new(self):
        """A fresh fmpy slave (fmpy unloads the library in freeInstance, so one per instance)."""
        self.new_slave()

    def start(self, start_time=0.0):
        self.fmu.instantiate()
        self.enter_initialization(start_time)

    def exit_init(self):
        self.fmu.exitInitializationMode()

    def set(self, values: dict):
        self.set_values(values)

    def get(self, names):
        return self.get_values(names)

    def stop(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        self.new()


def split_cases(rows):
    """{case: [rows]} keeping order."""
    out = {}
    for r in rows:
        out.setdefault(r["case"], []).append(r)
    return out


def replay(path, header, rows, defn):
    """{case: (reference outputs, FMU outputs)} as float arrays (n_rows, n_outputs)."""
    pnames = [p.name for p in defn.parameters]
    inames = [v.name for v in defn.inputs]
    onames = [v.name for v in defn.outputs]
    f = Fmu(path)
    result = {}
    try:
        for case, rs in split_cases(rows).items():
            f.fmu.instantiate()
            steps = [(prev["time"], r["h"], {n: r[n] for n in inames}) for prev, r in zip(rs, rs[1:])]
            got = f.drive({n: rs[0][n] for n in pnames}, {n: rs[0][n] for n in inames}, steps, onames,
                          rs[0]["time"])
            f.stop()
            ref = np.array([[reference_value(f.fmi, defn.by_name[n], r) for n in onames] for r in rs], dtype=float)
            result[case] = (ref, np.array(got, dtype=float))
    finally:
        shutil.rmtree(f.dir, ignore_errors=True)
    return result


def reference_value(fmi, var, row):
    """The vectors' value of output ``var`` in ``row`` as an FMI ``fmi`` FMU gives it
    (``wmr_fmu.fmi.reference.fmi_value``: a counter register is an FMI 2 signed reading)."""
    from wmr_fmu.fmi.reference import fmi_value
    return fmi_value(fmi, var, row[var.name], row)


def rel_error(ref, got):
    """max over entries of |got - ref| / max(|ref|, column scale, 1e-300), column scale = max |ref| of the column.

    Relative to the size of the signal: a quantity passing through zero (y of a
    path crossing the axis) is compared with its own magnitude, not with the
    value at the crossing, where rounding noise of a few ulp is unbounded relative."""
    scale = np.maximum(np.max(np.abs(ref), axis=0, keepdims=True), 1e-300)
    return float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), scale))) if ref.size else 0.0
