"""Drive a built FMU with fmpy's low-level API (FMI 2.0 or 3.0): tests and scripts use it.

``run_scripted`` replays a definition's scripted input sequence with its variable
communication steps: inputs u_k are set at t_k, then doStep(t_k, h_k), then the
outputs at t_k + h_k are read (zero-order hold, as in docs/models.md §1).
"""

from __future__ import annotations

import shutil
import uuid

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class Slave:
    """An fmpy co-simulation slave of one FMU, variables addressed by name.

    The common part of ``Instance`` (here) and ``wmr_fmu.native.replay.Fmu``: the
    model description, the unzipped directory, the fmpy slave (``fmu``, not yet
    instantiated), typed get/set by name, initialisation, doStep and ``drive``, the
    scripted sequence with the zero-order hold of docs/models.md §1."""

    def __init__(self, path, name=None, unzip_dir=None):
        self.md = read_model_description(str(path))
        self.fmi = 2 if self.md.fmiVersion == "2.0" else 3
        self._own_dir = unzip_dir is None
        self.dir = unzip_dir or extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        ident = self.md.coSimulation.modelIdentifier
        self.name = name or f"{ident}_{uuid.uuid4().hex[:6]}"
        self.new_slave()

    def new_slave(self):
        """A fresh fmpy slave in ``fmu`` (fmpy unloads the library in freeInstance, so one per instance)."""
        kw = dict(unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                  instanceName=self.name)
        if self.fmi == 2:
            self.fmu = FMU2Slave(guid=self.md.guid, **kw)
        else:
            self.fmu = FMU3Slave(guid=self.md.instantiationToken, **kw)

    def set_values(self, values: dict):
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
            elif v.type == "UInt64":  # a counter: a signed reading as its 64-bit two's complement
                self.fmu.setUInt64(vr, [int(value) % (1 << 64)])
            else:
                raise TypeError(f"variable {name}: type {v.type} not supported")

    def get_values(self, names):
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
            elif v.type == "UInt64":
                out.append(self.fmu.getUInt64(vr)[0])
            else:
                out.append(self.fmu.getBoolean(vr)[0])
        return out

    def enter_initialization(self, start_time=0.0):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)

    def initialize(self, params=None, inputs=None, start_time=0.0):
        """Initialisation mode at ``start_time``: the parameters, then the first inputs."""
        self.enter_initialization(start_time)
        self.set_values(params or {})
        self.set_values(inputs or {})
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def drive(self, params, u0, steps, outputs, start_time=0.0):
        """Outputs after initialisation (``params``, first inputs ``u0``) and after every step
        of ``steps`` = (t_k, h_k, u_k): u_k set at t_k, then doStep(t_k, h_k). The slave
        must be instantiated."""
        self.initialize(params, u0, start_time)
        got = [self.get_values(outputs)]
        for t, h, u in steps:
            self.set_values(u)
            self.step(t, h)
            got.append(self.get_values(outputs))
        return got


class Instance(Slave):
    """One instantiated FMU with name-based get/set; ``messages`` collects the FMU's log."""

    def __init__(self, path, name=None, unzip_dir=None, logging=True):
        super().__init__(path, name, unzip_dir)
        self.messages = []
        if self.fmi == 2:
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
            self.fmu.instantiate(loggingOn=logging, logMessage=self._log3)

    def _log2(self, env, instance, status, category, message):
        self.messages.append((int(status), message.decode(errors="replace")))

    def _log3(self, env, status, category, message):
        self.messages.append((int(status), message.decode(errors="replace")))

    def set(self, **values):
        self.set_values(values)

    def get(self, *names):
        return self.get_values(names)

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
        got = inst.drive(params or {}, u0, sched, outs, defn.start_time)
        times = [defn.start_time, *[t + h for t, h, _ in sched]]
        inputs = [u0, *[u for _, _, u in sched]]
        return [[t, *[u[n] for n in ins], *o] for t, u, o in zip(times, inputs, got)]
    finally:
        inst.close()
