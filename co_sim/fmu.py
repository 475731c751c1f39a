"""An FMI 2 or FMI 3 co-simulation FMU as a :class:`~co_sim.component.Component`, through fmpy.

fmpy loads the FMU (``read_model_description``, ``FMU2Slave``/``FMU3Slave``) and runs its
life cycle. The hot path bypasses fmpy's per-call wrappers: after ``bind`` the value
references and value buffers are preallocated numpy arrays, so one step is one batched
set per type, one doStep and one batched get per type, each a single C call.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import weakref
import re
import shutil
from collections import deque
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_int32, c_uint32
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from fmpy import read_model_description

from .archive import parse_xml, safe_extract
from .component import Component, StepFailed, Variable
from . import exchange

_TYPE = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Int32": "Integer",
         "Int8": "Integer", "Int16": "Integer", "Int64": "Integer", "UInt8": "Integer",
         "UInt16": "Integer", "UInt32": "Integer", "UInt64": "Integer", "Boolean": "Boolean",
         "Enumeration": "Integer", "String": "String", "Binary": "Binary", "Clock": "Clock"}
_LABEL = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
# componentEnvironment -> the log of the instance it was given to: fmpy's FMI 2 logger proxy
# keeps one Python logger for all instances, so a message is routed by its environment
_LOGS: "weakref.WeakValueDictionary[int, deque]" = weakref.WeakValueDictionary()
_ENV = itertools.count(1)
# FMI get/set function suffix -> (numpy dtype, ctypes type) of the value buffer
_FMI2 = {"Real": (np.float64, c_double), "Integer": (np.int32, c_int), "Boolean": (np.int32, c_int)}
_FMI3 = {"Float64": (np.float64, c_double), "Float32": (np.float32, ctypes.c_float),
         "Int8": (np.int8, ctypes.c_int8), "UInt8": (np.uint8, ctypes.c_uint8),
         "Int16": (np.int16, ctypes.c_int16), "UInt16": (np.uint16, ctypes.c_uint16),
         "Int32": (np.int32, c_int32), "UInt32": (np.uint32, c_uint32),
         "Int64": (np.int64, ctypes.c_int64), "UInt64": (np.uint64, ctypes.c_uint64),
         "Boolean": (np.bool_, c_bool)}
_REAL = ("Real", "Float64")


class FmuError(ValueError, RuntimeError):
    """An FMU file cannot be used (version, co-simulation interface, binary, a refused value)."""


# FMI integer types -> (min, max); FMI 2 Integer and Enumeration are fmi2Integer (int32)
_INT_RANGE = {"Integer": (-2 ** 31, 2 ** 31 - 1), "Int32": (-2 ** 31, 2 ** 31 - 1),
              "Int8": (-2 ** 7, 2 ** 7 - 1), "Int16": (-2 ** 15, 2 ** 15 - 1), "Int64": (-2 ** 63, 2 ** 63 - 1),
              "UInt8": (0, 2 ** 8 - 1), "UInt16": (0, 2 ** 16 - 1), "UInt32": (0, 2 ** 32 - 1),
              "UInt64": (0, 2 ** 64 - 1)}
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")


def load_model_description(path: Path, unzipdir: Path, instance: str):
    """The FMU's model description, after checking that it is FMI 2 or 3 co-simulation with a
    modelIdentifier that is a plain file name whose shared library for this platform is in the
    archive (so nothing outside the extraction folder is ever loaded)."""
    md_file = unzipdir / "modelDescription.xml"
    what = f"instance {instance!r}: {path}"
    if not md_file.is_file():
        raise FmuError(f"{what} has no modelDescription.xml")
    root = parse_xml(md_file.read_bytes(), f"{path}:modelDescription.xml")
    version = root.get("fmiVersion") or ""
    if root.tag != "fmiModelDescription" or not re.fullmatch(r"(2\.0|3\.\d+)(\.\d+)*(-\S+)?", version):
        raise FmuError(f"{what}: modelDescription.xml fmiVersion {version!r} is not supported "
                       f"(FMI 2.0 or 3.x co-simulation)")
    cs = root.find("CoSimulation")
    if cs is None:
        raise FmuError(f"{what}: modelDescription.xml has no CoSimulation element "
                       f"(the FMU does not support co-simulation)")
    mi = cs.get("modelIdentifier") or ""
    if not _PLAIN_NAME.fullmatch(mi) or ".." in mi:
        raise FmuError(f"{what}: CoSimulation modelIdentifier {mi!r} is not a plain file name")
    import fmpy
    plat = fmpy.platform if version.startswith("2") else fmpy.platform_tuple
    lib = unzipdir / "binaries" / plat / (mi + fmpy.sharedLibraryExtension)
    if not lib.is_file() or lib.is_symlink():
        raise FmuError(f"{what}: no binary binaries/{plat}/{mi}{fmpy.sharedLibraryExtension} "
                       f"for this platform in the archive")
    try:
        md = read_model_description(str(unzipdir), validate=False)
    except Exception as e:
        raise FmuError(f"{what}: modelDescription.xml cannot be read ({type(e).__name__}: {e})") from None
    if md.coSimulation is None:
        raise FmuError(f"{what} does not support co-simulation")
    return md


def variables_of(md) -> dict[str, Variable]:
    deps = {u.variable.name: u.dependencies for u in md.outputs}
    out = {}
    for v in md.modelVariables:
        if v.causality not in ("input", "output", "parameter", "calculatedParameter", "local",
                               "independent", "structuralParameter"):
            continue
        d = deps.get(v.name) if v.causality == "output" else None
        depends_on = None if d is None else tuple(x.name for x in d)
        out[v.name] = Variable(v.name, v.causality, _TYPE.get(v.type, "String"),
                               v.unit or (v.declaredType.unit if v.declaredType is not None else None),
                               v.description or "", v.start, depends_on)
    return out


class FmuComponent(Component):
    """One instance of an FMU file (FMI 2 or 3, co-simulation)."""

    def __init__(self, name: str, path: str | Path, unzipdir: str | Path | None = None,
                 model_description=None, reuse: bool = False):
        """reuse: keep the instance when a run ends (``terminate`` only terminates it) and
        ``reset`` it at the next ``setup`` instead of instantiating again; ``close`` frees it."""
        self.name = name
        self.path = Path(path)
        self.reuse = bool(reuse)
        self.counts = {"instantiations": 0, "resets": 0}
        if unzipdir is None:
            if not self.path.is_file():
                raise FileNotFoundError(f"instance {name!r}: FMU file {self.path} does not exist")
            self.unzipdir, self._own_dir = safe_extract(self.path), True
        else:
            self.unzipdir, self._own_dir = Path(unzipdir), False
        try:
            self.md = model_description or load_model_description(self.path, self.unzipdir, name)
            self.fmi = int(self.md.fmiVersion.split(".")[0])
            if self.fmi not in (2, 3):
                raise FmuError(f"instance {name!r}: FMI {self.md.fmiVersion} is not supported (2 or 3)")
        except BaseException:
            self._remove_dir()
            raise
        self._mv = {v.name: v for v in self.md.modelVariables}
        self.variables = variables_of(self.md)
        self.can_get_set_state = bool(self.md.coSimulation.canGetAndSetFMUstate)
        # ModelStructure InitialUnknowns: output -> the variables it depends on in initialisation
        self.init_depends = {u.variable.name: None if u.dependencies is None else
                             tuple(x.name for x in u.dependencies) for u in (self.md.initialUnknowns or [])}
        self.fmu = None
        self._fatal_box = [False]
        self._params: dict[str, Any] = {}
        self._log = deque(maxlen=200)
        self.step_calls = 0
        self.event_mode = False  # instantiate with eventModeUsed (set by co_sim.lsbus for LS-BUS systems)
        self.event_needed = False  # the last doStep's eventHandlingNeeded

    # -- set-up ---------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        for n, val in values.items():
            v = self.variables.get(n)
            if v is None:
                raise KeyError(f"instance {self.name!r} has no variable {n!r}")
            if v.causality not in ("parameter", "input", "structuralParameter"):
                raise ValueError(f"{self.name}.{n} is a {v.causality}; only parameters and inputs "
                                 f"take a value")
            self._value(n, val)
            self._params[n] = val

    def clear_parameters(self) -> None:
        """Forget the values given with set_parameters (the FMU's own start values apply again)."""
        self._params.clear()

    def bind(self, inputs, outputs) -> None:
        super().bind(inputs, outputs)
        self._in = self._groups(self.bound_inputs)
        self._out = self._groups(self.bound_outputs)
        self._u = np.zeros(len(self.bound_inputs))
        self._y = np.zeros(len(self.bound_outputs))
        self._real_only_in = len(self._in) <= 1 and all(g[0] in _REAL for g in self._in)
        self._real_only_out = len(self._out) <= 1 and all(g[0] in _REAL for g in self._out)

    def _suffix(self, n):
        """The FMI get/set function suffix of variable n (fmi2GetReal, fmi3GetInt64, ...)."""
        t = self._mv[n].type
        if self.fmi == 2:
            return {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}.get(t)
        return "Int64" if t == "Enumeration" else t if t in _FMI3 else None

    def _groups(self, names):
        """Per FMI type: (suffix, positions in the float vector, vr array, value buffer, pointers, n)."""
        for n in names:
            if self.variables[n].type not in ("Real", "Integer", "Boolean") or self._suffix(n) is None:
                raise FmuError(f"{self.name}.{n}: type {self._mv[n].type} cannot be exchanged")
        groups = []
        table = _FMI2 if self.fmi == 2 else _FMI3
        for suffix, (dtype, ctype) in table.items():
            pos = [i for i, n in enumerate(names) if self._suffix(n) == suffix]
            if not pos:
                continue
            vr = np.array([self._mv[names[i]].valueReference for i in pos], dtype=np.uint32)
            buf = np.zeros(len(pos), dtype=dtype)
            groups.append((suffix, np.array(pos, dtype=np.intp), vr, buf,
                           vr.ctypes.data_as(POINTER(c_uint32)), buf.ctypes.data_as(POINTER(ctype)),
                           len(pos)))
        return groups

    def _logger2(self, env, instance, status, category, message):
        log = _LOGS.get(env) if env else None
        (self._log if log is None else log).append(f"[{_LABEL[status] if 0 <= status < 6 else status}] "
                         f"{(category or b'').decode(errors='replace')}: "
                         f"{(message or b'').decode(errors='replace')}")

    def _logger3(self, env, status, category, message):
        self._logger2(env, None, status, category, message)

    def setup(self, start_time: float, stop_time: float | None = None, stay_in_init: bool = False) -> None:
        """Instantiate and initialise at start_time [s] with the parameters set; with ``reuse``
        an instance kept from the last run is reset instead (instantiated anew if that fails).
        stay_in_init: leave the instance in initialisation mode (inputs may be set and outputs
        read there); ``exit_initialisation`` ends it."""
        if self.fmu is not None and self.reuse:
            try:
                self.reset(start_time, stop_time, stay_in_init)
                return
            except StepFailed:
                self.free()
        self._log.clear()
        self.fatal = False
        kw = dict(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        if self.fmi == 2:
            from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
            from fmpy import calloc, free
            self.fmu = FMU2Slave(**kw)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._logger2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            env = next(_ENV)
            _LOGS[env] = self._log
            cb.componentEnvironment = env
            try:
                from fmpy.logging import addLoggerProxy
                addLoggerProxy(byref(cb))
            except Exception:  # formatting of printf arguments only
                pass
            self._callbacks = cb
            self._call(lambda: self.fmu.instantiate(callbacks=cb, loggingOn=True), "instantiate", start_time)
            f = self.fmu._functions
            self._c_set = {k: f[f"fmi2Set{k}"] for k in _FMI2}
            self._c_get = {k: f[f"fmi2Get{k}"] for k in _FMI2}
            self._c_step = f["fmi2DoStep"]
        else:
            from fmpy.fmi3 import FMU3Slave
            self.fmu = FMU3Slave(**kw)
            em = bool(self.event_mode)
            self._call(lambda: self.fmu.instantiate(loggingOn=True, logMessage=self._logger3,
                                                    eventModeUsed=em), "instantiate", start_time)
            f = self.fmu._functions
            self._c_set = {k: f[f"fmi3Set{k}"] for k in _FMI3}
            self._c_get = {k: f[f"fmi3Get{k}"] for k in _FMI3}
            self._c_step = f["fmi3DoStep"]
            self._flags = [c_bool(), c_bool(), c_bool(), c_double()]
            self._flag_refs = [byref(x) for x in self._flags]
        self.counts["instantiations"] += 1
        self._comp = self.fmu.component
        self._initialise(start_time, stop_time, stay_in_init)

    def reset(self, start_time: float, stop_time: float | None = None, stay_in_init: bool = False) -> None:
        """fmi2Reset/fmi3Reset the instance, then initialise it again at start_time [s] with the
        parameters set now (the FMU's start values for the others).

        Raises StepFailed naming the instance if the reset or the initialisation fails; the
        instance may then only be freed (``free``).
        """
        if self.fmu is None:
            raise FmuError(f"instance {self.name!r}: reset before setup (no instance)")
        self.__dict__.pop("set_inputs", None)
        self.__dict__.pop("get_outputs", None)
        self._log.clear()
        st = self._call(self.fmu.reset, "reset", start_time)
        if st is not None and st > 1:
            self._status(st)
            raise StepFailed(self.name, start_time, f"reset returned {_LABEL[st] if st < 6 else st}", self.log())
        self.counts["resets"] += 1
        self._initialise(start_time, stop_time, stay_in_init)

    def _initialise(self, start_time, stop_time, stay_in_init=False):
        if self.fmi == 2:
            self._call(lambda: self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time),
                       "setupExperiment", start_time)
            self._set_named(self._params)
            self._call(self.fmu.enterInitializationMode, "enterInitializationMode", start_time)
        else:
            self._set_named(self._params)
            self._call(lambda: self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time),
                       "enterInitializationMode", start_time)
        self._fast_in = [(self._c_set[g[0]],) + g for g in self._in]
        self._fast_out = [(self._c_get[g[0]],) + g for g in self._out]
        self._specialise()
        self._init_time = start_time
        if not stay_in_init:
            self.exit_initialisation()

    def exit_initialisation(self) -> None:
        """exitInitializationMode after ``setup(..., stay_in_init=True)``."""
        self._call(self.fmu.exitInitializationMode, "exitInitializationMode", self._init_time)

    def _specialise(self):
        """Per-instance closures for the common all-Real case: one copy and one C call."""
        comp, fmi2, name, log = self._comp, self.fmi == 2, self.name, self.log
        box = self._fatal_box  # not self: the closures must not hold the component in a cycle
        if self._real_only_in and self._fast_in:
            fn, _, _, _, buf, p_vr, p_buf, n = self._fast_in[0]
            args = (comp, p_vr, n, p_buf) if fmi2 else (comp, p_vr, n, p_buf, n)

            def set_inputs(values, buf=buf, fn=fn, args=args):
                buf[:] = values
                st = fn(*args)
                if st > 1:
                    box[0] = box[0] or st == 4
                    raise StepFailed(name, float("nan"), f"setting inputs returned status {st}", log())
            self.set_inputs = set_inputs
        if self._real_only_out and self._fast_out:
            fn, _, _, _, buf, p_vr, p_buf, n = self._fast_out[0]
            args = (comp, p_vr, n, p_buf) if fmi2 else (comp, p_vr, n, p_buf, n)

            def get_outputs(buf=buf, fn=fn, args=args):
                st = fn(*args)
                if st > 1:
                    box[0] = box[0] or st == 4
                    raise StepFailed(name, float("nan"), f"getting outputs returned status {st}", log())
                return buf
            self.get_outputs = get_outputs

    def direct(self, z: np.ndarray, gather: np.ndarray, out_slice: slice):
        """(pull, step, push) closures that exchange with the master's vector z in place.

        pull sets the inputs z[gather], push writes the outputs to z[out_slice]: one C call
        per value type. A Real group whose slots in z are a contiguous run is passed as a
        pointer into z (no copy); other groups go through their preallocated buffer with
        one numpy gather/scatter (Integer/Boolean values are exact in float64).
        """
        if z.dtype != np.float64 or not z.flags.c_contiguous or out_slice.stop - out_slice.start != len(self._y):
            return None
        fmi2, name, log = self.fmi == 2, self.name, self.log
        box = self._fatal_box
        comp = ctypes.c_void_p(self._comp)
        base = z.ctypes.data
        dptr = POINTER(c_double)
        raw = {}

        def unchecked(fn):
            """The same C function without argtypes: every argument is passed as a prepared
            ctypes object, which halves the cost of the call."""
            if fn.__name__ not in raw:
                f = self.fmu.dll._FuncPtr((fn.__name__, self.fmu.dll))
                f.restype = ctypes.c_int
                raw[fn.__name__] = f
            return raw[fn.__name__]

        def contiguous(idx):
            return len(idx) > 0 and bool(np.all(np.diff(idx) == 1))

        def call_args(p_vr, n, p):
            size = ctypes.c_size_t(n)
            return (comp, p_vr, size, p) + (() if fmi2 else (size,))

        pulls, pushes = [], []
        for fn, t, pos, vr, buf, p_vr, p_buf, n in self._fast_in:
            fn = unchecked(fn)
            idx = gather[pos]
            if t in _REAL and contiguous(idx):
                pulls.append((fn, call_args(p_vr, n, ctypes.cast(base + 8 * int(idx[0]), dptr)), None, None))
            elif buf.dtype in exchange._IN:
                pulls.append((self._checked_pull(fn, call_args(p_vr, n, p_buf), buf, idx, z, pos, t), (), None, None))
            else:
                pulls.append((fn, call_args(p_vr, n, p_buf), buf, idx))
        for fn, t, pos, vr, buf, p_vr, p_buf, n in self._fast_out:
            fn = unchecked(fn)
            idx = out_slice.start + pos
            if t in _REAL and contiguous(idx):
                pushes.append((fn, call_args(p_vr, n, ctypes.cast(base + 8 * int(idx[0]), dptr)), None, None))
            elif buf.dtype in exchange.WIDE:
                pushes.append((self._checked_push(fn, call_args(p_vr, n, p_buf), buf, idx, z, pos, t), (), None, None))
            else:
                pushes.append((fn, call_args(p_vr, n, p_buf), buf, idx))

        def fail(what, st):
            raise StepFailed(name, float("nan"), f"{what} returned status {st}", log())

        pull = push = None
        if len(pulls) == 1 and pulls[0][2] is None:
            def pull(fn=pulls[0][0], args=pulls[0][1]):
                st = fn(*args)
                if st > 1:
                    box[0] = box[0] or st == 4
                    fail("setting inputs", st)
        elif pulls:
            def pull(pulls=pulls, z=z):
                for fn, args, buf, idx in pulls:
                    if buf is not None:
                        buf[:] = z[idx]
                    st = fn(*args)
                    if st > 1:
                        box[0] = box[0] or st == 4
                        fail("setting inputs", st)
        if len(pushes) == 1 and pushes[0][2] is None:
            def push(fn=pushes[0][0], args=pushes[0][1]):
                st = fn(*args)
                if st > 1:
                    box[0] = box[0] or st == 4
                    fail("getting outputs", st)
        elif pushes:
            def push(pushes=pushes, z=z):
                for fn, args, buf, idx in pushes:
                    st = fn(*args)
                    if st > 1:
                        box[0] = box[0] or st == 4
                        fail("getting outputs", st)
                    if buf is not None:
                        z[idx] = buf
        step_fn = unchecked(self._c_step)
        step_fn.argtypes = [ctypes.c_void_p, c_double, c_double, c_int]
        # the same calls as data, for the master's innermost loop (no Python frame per call)
        self.direct_entries = (pulls, pushes, (step_fn, comp) if fmi2 else None)
        if fmi2:
            def step(t, h, fn=step_fn, comp=comp):
                st = fn(comp, t, h, 1)
                if st > 1:
                    box[0] = box[0] or st == 4
                    raise StepFailed(name, t, f"doStep({t:.9g}, {h:.9g}) returned "
                                     f"{_LABEL[st] if st < 6 else st}", log())
        else:
            step = self.do_step
        return pull, step, push

    def _checked_pull(self, fn, args, buf, idx, z, pos, ftype):
        """A pull entry of an integer group: z[idx] set only when exact in the input type."""
        name, names, dtype = self.name, self.bound_inputs, buf.dtype

        def pull(fn=fn, args=args, buf=buf, idx=idx, z=z):
            v = z[idx]
            j = exchange.bad_input(v, dtype)
            if j >= 0:
                raise exchange.refuse_input(name, names, pos, v, dtype, ftype, j)
            buf[:] = v
            return fn(*args)
        return pull

    def _checked_push(self, fn, args, buf, idx, z, pos, ftype):
        """A push entry of an Int64/UInt64 group: z[idx] written only when exact in float64."""
        name, names = self.name, self.bound_outputs

        def push(fn=fn, args=args, buf=buf, idx=idx, z=z):
            st = fn(*args)
            if st > 1:
                return st
            j = exchange.bad_output(buf)
            if j >= 0:
                raise exchange.refuse_output(name, names, pos, buf, ftype, j)
            z[idx] = buf
            return st
        return push

    def _call(self, fn, what, t):
        try:
            return fn()
        except Exception as e:
            self._status(getattr(e, "status", 3))
            raise StepFailed(self.name, t, f"{what} failed ({e})", self.log()) from None

    def _status(self, st) -> None:
        """Note a failed call's status: after fmi2Fatal/fmi3Fatal no FMI function may be called
        again on the instance (FMI 2.0.4 §2.1.3), not even terminate or freeInstance."""
        if st == 4:
            self._fatal_box[0] = True

    @property
    def fatal(self) -> bool:
        """True once a call returned Fatal (no further FMI call is made on the instance)."""
        return self._fatal_box[0]

    @fatal.setter
    def fatal(self, value: bool) -> None:
        self._fatal_box[0] = bool(value)

    def _enum_value(self, n, val):
        v = self._mv[n]
        items = getattr(v.declaredType, "items", None) or []
        names = [it.name for it in items]
        if val in names:
            return int(items[names.index(val)].value)
        try:
            return int(val)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name}.{n} must be one of {', '.join(names) or 'an integer'}, "
                             f"got {val!r}") from None

    def _value(self, n, val):
        """val converted to the FMI type of variable n; a value the FMI call would not carry
        exactly (an integer outside the type's range, a fraction, text for a number) is refused
        with FmuError naming the parameter, instead of wrapping or truncating."""
        t = self.variables[n].type
        what = f"{self.name}.{n}"
        if t == "Integer":
            if isinstance(val, str):
                val = self._enum_value(n, val)
            if isinstance(val, bool):
                val = int(val)
            if isinstance(val, float) or isinstance(val, np.floating):
                if not (math.isfinite(val) and float(val).is_integer()):
                    raise FmuError(f"{what} = {val!r} is not an integer")
            try:
                iv = int(val)
            except (TypeError, ValueError, OverflowError):
                raise FmuError(f"{what} = {val!r} is not an integer") from None
            ft = self._mv[n].type
            key = "Integer" if self.fmi == 2 else ("Int64" if ft == "Enumeration" else ft)
            lo, hi = _INT_RANGE.get(key, _INT_RANGE["Int32"])
            if not lo <= iv <= hi:
                label = f"FMI 2 Integer (int32)" if self.fmi == 2 else f"FMI 3 {key}"
                raise FmuError(f"{what} = {iv} is outside the {label} range [{lo}, {hi}]")
            return iv
        if t == "Boolean":
            if isinstance(val, (bool, np.bool_)):
                return bool(val)
            if str(val).lower() in ("1", "true", "1.0"):
                return True
            if str(val).lower() in ("0", "false", "0.0"):
                return False
            raise FmuError(f"{what} = {val!r} is not a Boolean (true/false/1/0)")
        if t == "Real":
            try:
                return float(val)
            except (TypeError, ValueError, OverflowError):
                raise FmuError(f"{what} = {val!r} is not a number") from None
        return str(val)

    def _set_named(self, values):
        for n, val in values.items():
            t = self.variables[n].type
            val = self._value(n, val)
            vr = [self._mv[n].valueReference]
            if self.fmi == 2:
                setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                          "Boolean": self.fmu.setBoolean}.get(t, self.fmu.setString)
            else:
                setter = getattr(self.fmu, f"set{self._suffix(n) or 'String'}")
            setter(vr, [val])

    # -- stepping ---------------------------------------------------------------------------
    def set_inputs(self, values: np.ndarray) -> None:
        for fn, t, pos, vr, buf, p_vr, p_buf, n in self._fast_in:
            if self._real_only_in:
                buf[:] = values
            elif buf.dtype in exchange._IN:
                v = values[pos]
                j = exchange.bad_input(v, buf.dtype)
                if j >= 0:
                    raise exchange.refuse_input(self.name, self.bound_inputs, pos, v, buf.dtype, t, j)
                buf[:] = v
            else:
                buf[:] = values[pos]
            st = fn(self._comp, p_vr, n, p_buf) if self.fmi == 2 else fn(self._comp, p_vr, n, p_buf, n)
            if st > 1:
                self._status(st)
                raise StepFailed(self.name, float("nan"), f"setting inputs returned status {st}", self.log())

    def do_step(self, t: float, h: float) -> None:
        self.step_calls += 1
        if self.fmi == 2:
            st = self._c_step(self._comp, t, h, 1)
        else:
            st = self._c_step(self._comp, t, h, True, *self._flag_refs)
            if st <= 1 and self._flags[1].value:
                raise StepFailed(self.name, t, "the FMU asked to terminate the simulation", self.log())
            self.event_needed = bool(self._flags[0].value)
            if st <= 1 and self._flags[2].value:
                raise StepFailed(self.name, t, f"doStep({t:.9g}, {h:.9g}) returned early at "
                                 f"{self._flags[3].value:.9g} s, which co_sim does not request "
                                 f"(earlyReturnAllowed is false)", self.log())
        if st > 1:
            self._status(st)
            raise StepFailed(self.name, t, f"doStep({t:.9g}, {h:.9g}) returned {_LABEL[st] if st < 6 else st}",
                             self.log())

    def get_outputs(self) -> np.ndarray:
        for fn, t, pos, vr, buf, p_vr, p_buf, n in self._fast_out:
            st = fn(self._comp, p_vr, n, p_buf) if self.fmi == 2 else fn(self._comp, p_vr, n, p_buf, n)
            if st > 1:
                self._status(st)
                raise StepFailed(self.name, float("nan"), f"getting outputs returned status {st}", self.log())
            if self._real_only_out:
                self._y[:] = buf
            else:
                if buf.dtype in exchange.WIDE:
                    j = exchange.bad_output(buf)
                    if j >= 0:
                        raise exchange.refuse_output(self.name, self.bound_outputs, pos, buf, t, j)
                self._y[pos] = buf
        return self._y

    # -- FMI 3 event mode, clocks and Binary variables (driven by co_sim.lsbus) ------------------
    @property
    def event_ports(self):
        """Clocks, Binary variables and bus terminals of the FMU (:class:`co_sim.lsbus.Ports`)."""
        if getattr(self, "_ports", None) is None:
            from .lsbus import read_ports
            self._ports = read_ports(self.unzipdir, self.name)
        return self._ports

    def _event_call(self, what, fn, t=float("nan")):
        try:
            return fn()
        except Exception as e:
            self._status(getattr(e, "status", 3))
            raise StepFailed(self.name, t, f"{what} failed ({e})", self.log()) from None

    def enter_event_mode(self, t=float("nan")) -> None:
        self._event_call("enterEventMode", self.fmu.enterEventMode, t)

    def enter_step_mode(self, t=float("nan")) -> None:
        self._event_call("enterStepMode", self.fmu.enterStepMode, t)

    def update_discrete_states(self, t=float("nan")):
        """(discreteStatesNeedUpdate, terminateSimulation, nextEventTime or None)."""
        r = self._event_call("updateDiscreteStates", self.fmu.updateDiscreteStates, t)
        return bool(r[0]), bool(r[1]), (float(r[5]) if r[4] else None)

    def get_clock(self, n, t=float("nan")) -> bool:
        vr = self._mv[n].valueReference
        return bool(self._event_call(f"getClock({n})", lambda: self.fmu.getClock([vr]), t)[0])

    def set_clock(self, n, t=float("nan")) -> None:
        vr = self._mv[n].valueReference
        self._event_call(f"setClock({n})", lambda: self.fmu.setClock([vr], [True]), t)

    def get_interval(self, n, t=float("nan")):
        """(qualifier 0 not yet known / 1 unchanged / 2 changed, interval [s]) of clock n."""
        vrs = (c_uint32 * 1)(self._mv[n].valueReference)
        iv, q = (c_double * 1)(), (c_int * 1)()
        self._event_call(f"getIntervalDecimal({n})", lambda: self.fmu.getIntervalDecimal(vrs, iv, q), t)
        return int(q[0]), float(iv[0])

    def get_binary(self, n, t=float("nan")) -> bytes:
        vr = self._mv[n].valueReference
        v = self._event_call(f"getBinary({n})", lambda: self.fmu.getBinary([vr]), t)[0]
        return bytes(v or b"")

    def set_binary(self, n, data: bytes, t=float("nan")) -> None:
        vr = (c_uint32 * 1)(self._mv[n].valueReference)
        buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(bytes(data) or b"\0")
        from fmpy.fmi3 import fmi3Binary
        ptr = (fmi3Binary * 1)(ctypes.cast(buf, fmi3Binary))
        size = (ctypes.c_size_t * 1)(len(data))
        self._event_call(f"setBinary({n}, {len(data)} bytes)",
                         lambda: self.fmu.fmi3SetBinary(self.fmu.component, vr, 1, size, ptr, 1), t)

    def get_state(self):
        return self.fmu.getFMUstate() if self.fmi == 2 else self.fmu.getFMUState()

    def set_state(self, state) -> None:
        (self.fmu.setFMUstate if self.fmi == 2 else self.fmu.setFMUState)(state)

    def free_state(self, state) -> None:
        (self.fmu.freeFMUstate if self.fmi == 2 else self.fmu.freeFMUState)(state)

    def terminate(self) -> None:
        """End the run: fmiTerminate, then free the instance (with ``reuse`` it is kept for a reset)."""
        self.__dict__.pop("set_inputs", None)
        self.__dict__.pop("get_outputs", None)
        if self.fmu is not None and not self.fatal:
            try:
                self.fmu.terminate()
            except Exception:
                pass
        if not self.reuse or self.fatal:
            self.close()

    def free(self) -> None:
        """Free the instance (the next setup instantiates again)."""
        self.__dict__.pop("set_inputs", None)
        self.__dict__.pop("get_outputs", None)
        if self.fmu is not None and self.fatal:
            self._log.append("[co_sim] instance returned Fatal: left allocated, no further FMI call")
            self._keep = getattr(self, "_keep", []) + [(self.fmu, getattr(self, "_callbacks", None))]
            self.fmu = None
        elif self.fmu is not None:
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None

    def close(self) -> None:
        """Free the instance and remove the extraction folder this component made itself."""
        self.free()
        self._remove_dir()

    def _remove_dir(self) -> None:
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            self._own_dir = False

    def log(self) -> str:
        return "\n".join(self._log)
