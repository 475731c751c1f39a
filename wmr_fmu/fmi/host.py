"""Drive a built FMU with fmpy's low-level API (FMI 2.0 or 3.0): tests and scripts use it.

``run_scripted`` replays a definition's scripted input sequence with its variable
communication steps: inputs u_k are set at t_k, then doStep(t_k, h_k), then the
outputs at t_k + h_k are read (zero-order hold, as in MODELS.md §1).
"""

from __future__ import annotations

import shutil
import uuid

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class Instance:
    """One instantiated FMU with name-based get/set; ``messages`` collects the FMU's log."""

    def __init__(self, path, name=None, unzip_dir=None, logging=True):
        self.md = read_model_description(str(path))
        self.fmi = 2 if self.md.fmiVersion == "2.0" else 3
        self._own_dir = unzip_dir is None
        self.dir = unzip_dir or extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        ident = self.md.coSimulation.modelIdentifier
        name = name or f"{ident}_{uuid.uuid4().hex[:6]}"
        if self.fmi == 2:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=ident,
                                 instanceName=name)
            from ctypes import byref
            from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = defaultCallbacks.allocateMemory
            cb.freeMemory = defaultCallbacks.freeMemory
            try:
                from fmpy.logging import addLoggerProxy
                addLoggerProxy(byref(cb))
            except Exception:  # formatting proxy missing: messages arrive unformatted
                pass
            self._cb = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=logging)
        else:
            self.fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=self.dir,
                                 modelIdentifier=ident, instanceName=name)
            self.fmu.instantiate(loggingOn=logging, logMessage=self._log3)

    def _log2(self, env, instance, status, category, message):
        self.messages.append((int(status), message.decode(errors="replace")))

    def _log3(self, env, status, category, message):
        self.messages.append((int(status), message.decode(errors="replace")))

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            vr = [v.valueReference]
            if v.type in ("Real", "Float64"):
                (self.fmu.setReal if self.fmi == 2 else self.fmu.setFloat64)(vr, [float(value)])
            elif v.type == "Enumeration":
                if isinstance(value, str):
                    value = [i.name for i in v.declaredType.items].index(value) + 1
                (self.fmu.setInteger if self.fmi == 2 else self.fmu.setInt64)(vr, [int(value)])
            elif v.type in ("Integer", "Int32"):
                (self.fmu.setInteger if self.fmi == 2 else self.fmu.setInt32)(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                raise TypeError(f"variable {name}: type {v.type} not supported")

    def get(self, *names):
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

    def initialize(self, params=None, inputs=None, start_time=0.0):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)
        self.set(**(params or {}))
        self.set(**(inputs or {}))
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(t, h) if self.fmi == 2 else self.fmu.doStep(currentCommunicationPoint=t,
                                                                   communicationStepSize=h)

    def close(self, terminate=True):
        try:
            if terminate:
                self.fmu.terminate()
        finally:
            # frees the instance and unloads the binary: a pythonfmu binary still loaded at
            # process exit can corrupt the heap in its library destructor (README, FMUs)
            self.fmu.freeInstance()
            if self._own_dir:
                shutil.rmtree(self.dir, ignore_errors=True)


def run_scripted(path, defn, params=None, unzip_dir=None):
    """Rows [t, inputs..., outputs...] of the FMU on the definition's scripted sequence."""
    inst = Instance(path, unzip_dir=unzip_dir)
    try:
        sched = defn.schedule()
        ins = [v.name for v in defn.inputs]
        outs = [v.name for v in defn.outputs]
        u0 = {**{v.name: v.start for v in defn.inputs}, **sched[0][2]}
        inst.initialize(params or {}, u0, defn.start_time)
        rows = [[defn.start_time, *[u0[n] for n in ins], *inst.get(*outs)]]
        for t, h, u in sched:
            inst.set(**u)
            inst.step(t, h)
            rows.append([t + h, *[u[n] for n in ins], *inst.get(*outs)])
        return rows
    finally:
        inst.close()
