"""Replay test vectors through an FMU with fmpy (any FMU of the catalog, native or Python).

``replay(fmu, vectors_rows, fmi)`` instantiates the FMU once per case, sets the
case's parameters and first inputs in initialisation mode, then for every row
sets the inputs and does the row's step; it returns the outputs at every row,
in the same layout as the vectors, for comparison by the caller.
"""

from __future__ import annotations

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class Fmu:
    """A thin fmpy wrapper addressing variables by name (Real/Float64, Integer/Int32, Enumeration, Boolean)."""

    def __init__(self, path, unzipdir=None, instance_name="replay"):
        self.md = read_model_description(path)
        self.fmi = int(self.md.fmiVersion[0])
        self.unzipdir = unzipdir or extract(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.instance_name = instance_name
        self.new()

    def new(self):
        """A fresh fmpy slave (fmpy unloads the library in freeInstance, so one per instance)."""
        kw = dict(unzipDirectory=self.unzipdir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                  instanceName=self.instance_name)
        if self.fmi == 2:
            self.fmu = FMU2Slave(guid=self.md.guid, **kw)
        else:
            self.fmu = FMU3Slave(guid=self.md.instantiationToken, **kw)

    def start(self, start_time=0.0):
        self.fmu.instantiate()
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)

    def exit_init(self):
        self.fmu.exitInitializationMode()

    def set(self, values: dict):
        for name, value in values.items():
            v = self.vars[name]
            vr = [v.valueReference]
            if v.type in ("Real", "Float64"):
                (self.fmu.setReal if self.fmi == 2 else self.fmu.setFloat64)(vr, [float(value)])
            elif v.type == "Enumeration":
                (self.fmu.setInteger if self.fmi == 2 else self.fmu.setInt64)(vr, [int(value)])
            elif v.type in ("Integer", "Int32"):
                (self.fmu.setInteger if self.fmi == 2 else self.fmu.setInt32)(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                raise ValueError(f"variable {name}: type {v.type} not handled")

    def get(self, names):
        out = []
        for name in names:
            v = self.vars[name]
            vr = [v.valueReference]
            if v.type in ("Real", "Float64"):
                out.append((self.fmu.getReal if self.fmi == 2 else self.fmu.getFloat64)(vr)[0])
            elif v.type == "Enumeration":
                out.append((self.fmu.getInteger if self.fmi == 2 else self.fmu.getInt64)(vr)[0])
            elif v.type in ("Integer", "Int32"):
                out.append((self.fmu.getInteger if self.fmi == 2 else self.fmu.getInt32)(vr)[0])
            else:
                out.append(self.fmu.getBoolean(vr)[0])
        return out

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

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
            f.start(rs[0]["time"])
            f.set({n: rs[0][n] for n in pnames})
            f.set({n: rs[0][n] for n in inames})
            f.exit_init()
            got = [f.get(onames)]
            for prev, r in zip(rs, rs[1:]):
                f.set({n: r[n] for n in inames})
                f.step(prev["time"], r["h"])
                got.append(f.get(onames))
            f.stop()
            ref = np.array([[r[n] for n in onames] for r in rs], dtype=float)
            result[case] = (ref, np.array(got, dtype=float))
    finally:
        import shutil
        shutil.rmtree(f.unzipdir, ignore_errors=True)
    return result


def rel_error(ref, got):
    """max over entries of |got - ref| / max(|ref|, column scale, 1e-300), column scale = max |ref| of the column.

    Relative to the size of the signal: a quantity passing through zero (y of a
    path crossing the axis) is compared with its own magnitude, not with the
    value at the crossing, where rounding noise of a few ulp is unbounded relative."""
    scale = np.maximum(np.max(np.abs(ref), axis=0, keepdims=True), 1e-300)
    return float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), scale))) if ref.size else 0.0
