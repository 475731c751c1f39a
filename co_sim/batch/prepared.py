"""A system prepared once and run many times in one worker: the batch fast path.

Its structure (exchange vector, the kernel's operation list, the value-reference tables of
the parameters) is built once. Each run then only resets every FMU instance and sets it up
again through raw FMI calls (``fmi2Reset``, ``fmi2SetupExperiment``, the parameters one call
per value type, ``fmi2EnterInitializationMode``, the initialisation exchange of ``System.run``,
``ExitInitializationMode``; FMI 3 alike), and steps the whole run in the compiled kernel (``co_sim.kernel``).

The calls, values and their order per instance are those of ``System.run`` on reused
instances (``FmuComponent(reuse=True)``), so the results are bit-identical to it. Before its first
run on reset instances a worker makes its last run on fresh instances again on the reset ones
and compares them bit for bit (``SystemRunner._run_prepared``): an FMU whose reset leaves
state behind (FMI 2.0, fmi2Reset: "The FMU goes into the same state as if fmi2Instantiate
would have been called", worded so in modelica/fmi-standard#191; fmi3Reset alike) makes the
runner instantiate anew for every run (``reset_ok`` False, one warning).

Used only when the kernel can step the system (every instance an FMU, no iterated loop, a
C compiler); anything else, and any run whose call fails here, runs on ``System.run``.
"""

from __future__ import annotations

import ctypes
import math
import warnings
from ctypes import c_double, c_int, c_void_p

import numpy as np

from .. import kernel
from ..component import StepFailed
from ..fmu import FmuComponent, _FMI2, _FMI3
from ..results import Recorder, Result


class NotPrepared(Exception):
    """The system cannot take the fast path (the reason is the message)."""


class NotChunked(Exception):
    """These runs cannot go to ``run_chunk`` (the reason is the message): run them one by one."""


class ResetFailed(StepFailed):
    """fmi2Reset/fmi3Reset returned an error: later runs instantiate anew instead."""


class PreparedSystem:
    """``system`` (its instances FmuComponent(reuse=True)) ready to run from start to stop [s]
    at step [s] with ``algorithm`` again and again; ``run(params)`` with {instance: {var: value}}."""

    def __init__(self, system, algorithm: str, start: float, stop: float, step: float):
        if not kernel.enabled() or kernel.library() is None:
            raise NotPrepared("the compiled kernel is off or unavailable")
        sim = system.build(algorithm)
        if any(len(g) > 1 for g in sim.groups):
            raise NotPrepared("an algebraic loop is iterated")
        comps = {n: system.instances[n].component for n in sim.names}
        if not all(isinstance(c, FmuComponent) and c.reuse for c in comps.values()):
            raise NotPrepared("not every instance is a reused FMU")
        n_steps = int(round((stop - start) / step))
        if not (step > 0 and stop > start) or abs(n_steps * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
            raise NotPrepared("the experiment is not a whole number of steps")
        rates = {n: system.instances[n].rate for n in sim.names}
        if any(r > n_steps for r in rates.values()):
            raise NotPrepared("an instance steps less often than once per run")
        self.sim, self.system, self.comps, self.rates = sim, system, comps, rates
        self.start, self.stop, self.step, self.n_steps = float(start), float(stop), float(step), n_steps
        self.jacobi = algorithm == "jacobi"
        self._layout()
        self.program = None
        self._comp_ptrs = None
        self.reset_ok = True
        self.verified = False
        self._tables: dict[str, _ParamTable] = {}
        self.last_fresh = None   # (params, result) of the last run on freshly instantiated instances
        self._init_order = None  # instances in initialisation order; False: a cycle (no run_chunk)

    # -- the structure: what Simulation.run computes before it steps (same order, same indices) --
    def _layout(self):
        sysm, names, comps = self.system, self.sim.names, self.comps
        fed = {dst: src for src, dst in sysm.connections}
        recorded = sysm.recorded if sysm.recorded is not None else [
            f"{n}.{v}" for n in names for v, var in comps[n].variables.items()
            if var.causality == "output" and var.type in ("Real", "Integer", "Boolean")]
        reads: dict[str, list[str]] = {n: [] for n in names}
        for ref in list(dict.fromkeys([src for src, _ in sysm.connections] + recorded)):
            i, v = ref.split(".", 1)
            if v not in reads[i]:
                reads[i].append(v)
        z_index, z_names = {}, []
        for n in names:
            for v in reads[n]:
                z_index[f"{n}.{v}"] = len(z_names)
                z_names.append(f"{n}.{v}")
        self.inputs = {n: [v for v in comps[n].variables if f"{n}.{v}" in fed] for n in names}
        self.gather = {n: np.array([z_index[fed[f"{n}.{v}"]] for v in self.inputs[n]], dtype=np.intp)
                       for n in names}
        self.affine = {}
        for n in names:
            tr = [sysm.transforms.get(f"{n}.{v}", (1.0, 0.0)) for v in self.inputs[n]]
            if any(t != (1.0, 0.0) for t in tr):
                self.affine[n] = (np.array([t[0] for t in tr]), np.array([t[1] for t in tr]))
        self.out_slice = {}
        for n in names:
            idx = [z_index[f"{n}.{v}"] for v in reads[n]]
            self.out_slice[n] = slice(idx[0], idx[-1] + 1) if idx else slice(0, 0)
        self.reads = reads
        self.recorded = list(recorded)
        self.rec_idx = np.array([z_index[r] for r in recorded], dtype=np.intp)
        self.units = [sysm.variable(r).unit or "" for r in recorded]
        self.types = [sysm.variable(r).type for r in recorded]
        self.n_z = len(z_names)
        self.loop_idx = np.array(sorted({z_index[r] for c in self.sim.loops for r in c if r in z_index}),
                                 dtype=np.intp)

    # -- one run -----------------------------------------------------------------------------------
    def run(self, params: dict[str, dict], fresh: bool = False) -> Result:
        """Run with params ({instance: {variable: value}}, every instance's whole set); fresh:
        instantiate anew instead of resetting. Raises what the run raised, after freeing the
        instances (the next run instantiates again)."""
        names, comps = self.sim.names, self.comps
        fresh = fresh or any(comps[n].fmu is None for n in names)
        try:
            for n in names:
                c, p = comps[n], params[n]
                if tuple(c._params) != tuple(p):
                    c.clear_parameters()
                    c.set_parameters(p)
                else:   # only what differs from the values set now is checked and set again
                    changed = {k: v for k, v in p.items() if not _same_value(v, c._params[k])}
                    if changed:
                        c.set_parameters(changed)
            if fresh or not self.reset_ok:
                for n in names:
                    comps[n].free()
                    comps[n].bind(self.inputs[n], self.reads[n])
                    comps[n].setup(self.start, self.stop, stay_in_init=True)
                self.program = None
            else:
                for n in names:
                    t = self._tables.get(n)
                    if t is None or not t.valid(comps[n]):
                        t = self._tables[n] = _ParamTable(comps[n])
                    t.sync(comps[n])
                    _reset_and_initialise(comps[n], self.start, self.stop, t)
            ptrs = [comps[n]._comp for n in names]
            if self.program is None or ptrs != self._comp_ptrs:
                members = [(comps[n], self.rates[n], self.gather[n], self.out_slice[n], n, self.affine.get(n))
                           for n in names]
                self.program = kernel.Program(members, self.step, self.jacobi)
                self._comp_ptrs = ptrs
            res = self._step(names, comps)
            if fresh or not self.reset_ok:
                self.last_fresh = ({n: dict(p) for n, p in params.items()}, res)
            return res
        except BaseException as e:
            if isinstance(e, ResetFailed):
                self.reset_ok = False
            for n in names:
                comps[n].free()
            self.program = None
            raise
        finally:
            for n in names:
                c = comps[n]
                if c.fmu is not None and not c.fatal:
                    _terminate(c)

    def _step(self, names, comps) -> Result:
        z = np.zeros(self.n_z)
        result = Result(np.zeros(0), self.recorded, self.units, self.types, np.zeros((0, len(self.recorded))))
        # System.run's default initialisation (init_exchange="consistent"), on the instances left
        # in initialisation mode: the same exchange, order and calls (docs/cosim.md, Initialisation)
        self.sim._affine = self.affine
        self.sim._consistent_init(comps, z, self.gather, self.out_slice, [comps[n] for n in names], result,
                                  self.start)
        recorder = Recorder(result, self.n_steps + 2)
        recorder.add(self.start, z[self.rec_idx])
        watch = self.jacobi and len(self.loop_idx) > 0
        peak = float(np.max(np.abs(z[self.loop_idx]))) if watch else 0.0
        start_mag = peak
        step, t0 = self.step, self.start

        def failed(name, kind, k, st):
            t, c = t0 + k * step, comps[name]
            rh = self.rates[name] * step
            what = {"set": f"setting inputs returned status {st}",
                    "get": f"getting outputs returned status {st}"}.get(kind)
            if what is None:
                what = ("the FMU asked to terminate the simulation" if st == kernel.TERMINATE else
                        f"doStep({t:.9g}, {rh:.9g}) returned status {st}")
            if st == 4:
                c._status(st)
            raise StepFailed(name, t, what, c.log())
        try:
            _, _, peak, _ = kernel.run(self.program, z, recorder, self.rec_idx, t0, step, self.n_steps, 1, False,
                                       1.0, self.loop_idx if watch else None, peak, failed)
        finally:
            recorder.finish()
        from ..system import DIVERGENCE
        if watch and not peak <= DIVERGENCE * (1.0 + start_mag):
            result.flags.append("Jacobi run of an algebraic loop diverged")
        return result


    # -- a chunk of runs in one C call (kernel.c, wmr_kernel_batch) ----------------------------------
    def chunk_ready(self) -> bool:
        """True if the next runs can go to ``run_chunk``: the reset instances verified against
        fresh ones, alive, the operation list built for them, no initialisation cycle, no LS-BUS."""
        names, comps = self.sim.names, self.comps
        if not (self.verified and self.reset_ok and self.program is not None
                and getattr(self.sim, "net", None) is None and kernel.batch_function() is not None):
            return False
        if not all(comps[n].fmu is not None and not comps[n].fatal for n in names):
            return False
        if [comps[n]._comp for n in names] != self._comp_ptrs:
            return False
        if self._init_order is None:
            groups = self.sim._init_groups()
            self._init_order = [g[0] for g in groups] if all(len(g) == 1 for g in groups) else False
        return self._init_order is not False

    def run_chunk(self, base: dict[str, dict], overrides: list[dict]):
        """The runs with parameters base ({instance: {variable: value}}) updated by each of
        overrides ({"instance.variable": value}, the same keys in every run), as many as can go
        in one C call: every run as ``run`` on reset instances would make it, bit for bit.
        Returns (rec, n): rec[r] = the rows (time [s], the recorded signals) of run r for the
        n runs done; n < len(overrides) when run n failed (its instances are freed: run it
        again with ``run``, which reports it) or its parameters are refused (``run`` says why)."""
        names, comps = self.sim.names, self.comps
        keys = tuple(overrides[0])
        per0 = {n: dict(b) for n, b in base.items()}
        split = []
        for ref in keys:
            inst, var = ref.split(".", 1)
            per0[inst][var] = overrides[0][ref]
            split.append((inst, var))
        n_runs = len(overrides)
        for r, o in enumerate(overrides):
            if tuple(o) != keys:
                n_runs = r
                break
        tables = []   # per instance: [(suffix, vr, values (runs x n))]
        varied = {}   # (instance, variable) -> (table index, group, column)
        for n in names:
            c, p = comps[n], per0[n]
            for var in p:
                v = c.variables.get(var)
                if v is None or v.causality not in ("parameter", "input", "structuralParameter"):
                    raise NotChunked(f"{n}.{var} is not a parameter")
            table = _FMI2 if c.fmi == 2 else _FMI3
            groups: dict[str, tuple[list, list, list]] = {}
            for var, val in p.items():
                suffix = _suffix_of(c, var)
                if suffix == "String":
                    raise NotChunked(f"{n}.{var}: String parameters are set per run")
                g = groups.setdefault(suffix, ([], [], []))
                g[0].append(c._mv[var].valueReference)
                try:
                    g[1].append(c._value(var, val))
                except Exception:   # refused: run() raises it for the first run
                    return np.zeros((0, self.n_steps + 1, 1 + len(self.rec_idx))), 0
                g[2].append(var)
            sets = []
            for gi, (suffix, (vrs, vals, vars_)) in enumerate(groups.items()):
                arr = np.empty((max(n_runs, 1), len(vals)), dtype=table[suffix][0])
                arr[:] = np.array(vals, dtype=table[suffix][0])
                sets.append((suffix, np.array(vrs, dtype=np.uint32), arr))
                for j, var in enumerate(vars_):
                    if (n, var) in split:
                        varied[n, var] = (len(tables), gi, j)
            tables.append(sets)
        for r in range(1, n_runs):
            o = overrides[r]
            try:
                for (inst, var), ref in zip(split, keys):
                    ti, gi, j = varied[inst, var]
                    tables[ti][gi][2][r, j] = comps[inst]._value(var, o[ref])
            except Exception:
                n_runs = r   # refused: run() raises it for this run
                break
        if n_runs == 0:
            return np.zeros((0, self.n_steps + 1, 1 + len(self.rec_idx))), 0
        prog, keep = self.program, []
        insts = (kernel.Inst * len(names))()
        for i, n in enumerate(names):
            c = comps[n]
            f, v = c.fmu._functions, f"fmi{c.fmi}"
            pars = (kernel.ParSet * max(1, len(tables[i])))()
            for j, (suffix, vr, arr) in enumerate(tables[i]):
                pars[j] = kernel.ParSet(kernel._fnptr(f[f"{v}Set{suffix}"]), vr.ctypes.data, len(vr),
                                        arr.ctypes.data, arr.strides[0])
            keep += [pars, tables[i]]
            insts[i] = kernel.Inst(c.fmi == 3, len(tables[i]), c._comp, kernel._fnptr(f[f"{v}Reset"]),
                                   kernel._fnptr(f["fmi2SetupExperiment"]) if c.fmi == 2 else None,
                                   kernel._fnptr(f[f"{v}EnterInitializationMode"]),
                                   kernel._fnptr(f[f"{v}ExitInitializationMode"]), kernel._fnptr(f[f"{v}Terminate"]),
                                   ctypes.addressof(pars))
        ops_of = {}
        for i, (n, kind) in enumerate(zip(prog.names, prog.kinds)):
            ops_of.setdefault((n, kind), []).append(i)
        seq_all = np.array([i for n in names for i in ops_of.get((n, "get"), [])], dtype=np.int64)
        seq_x = np.array([i for n in self._init_order for k in ("set", "get") for i in ops_of.get((n, k), [])],
                         dtype=np.int64)
        z, before = np.zeros(self.n_z), np.zeros(self.n_z)
        rows = self.n_steps + 1
        rec = np.full((n_runs, rows, 1 + len(self.rec_idx)), np.nan)
        rec_idx = np.ascontiguousarray(self.rec_idx, dtype=np.int64)
        b = kernel.Batch(n_runs=n_runs, run=0, n_inst=len(names), inst=ctypes.addressof(insts),
                         seq_all=seq_all.ctypes.data, n_all=len(seq_all), seq_x=seq_x.ctypes.data, n_x=len(seq_x),
                         start=self.start, stop=self.stop, stop_defined=1, n_z=self.n_z, z=z.ctypes.data,
                         before=before.ctypes.data, rows=rows, rec=rec.ctypes.data)
        run = kernel.Run(k=0, n_steps=self.n_steps, every=1, row=1, rows=rows, t0=self.start, h=self.step,
                         realtime=0, rt_factor=1.0)
        for n in names:
            comps[n]._log.clear()
        rc = kernel.batch_function()(prog.ops, prog.n_ops, ctypes.byref(b), rec_idx.ctypes.data, len(rec_idx),
                                     ctypes.byref(run))
        done = int(b.run) if rc else n_runs
        for i, n in enumerate(names):
            comps[n].counts["resets"] += done + (1 if rc else 0)
        last = overrides[done - 1] if done else None
        if last is not None:   # what the instances were given last (run() syncs its tables from it)
            for n in names:
                comps[n]._params = dict(base[n])
            for (inst, var), ref in zip(split, keys):
                comps[inst]._params[var] = last[ref]
        if rc:
            if int(b.phase) in (1, 2, 3, 4, 6):
                failed = comps[names[int(b.f_inst)]]
            else:
                failed = comps[prog.names[int(b.f_op)]]
            if int(b.status) == 4:
                failed._status(4)
            if int(b.phase) == 1:
                self.reset_ok = False
            for n in names:
                c = comps[n]
                if c.fmu is not None and not c.fatal:
                    _terminate(c)
                c.free()
            self.program = None
        return rec[:done], done


def _raw(c: FmuComponent, name: str):
    return c.fmu._functions[name]


def _grouped(c: FmuComponent):
    """The parameters set on c (``c._params``, in order), converted, per FMI setter suffix:
    [(suffix, vr array, value array)]; String values are kept as Python strings."""
    table = _FMI2 if c.fmi == 2 else _FMI3
    groups: dict[str, tuple[list, list]] = {}
    for n, val in c._params.items():
        t = c.variables[n].type
        v = c._value(n, val)
        suffix = _suffix_of(c, n)
        if suffix == "String" and t != "String":
            raise NotPrepared(f"{c.name}.{n}: type {c._mv[n].type} is not set on the fast path")
        g = groups.setdefault(suffix, ([], []))
        g[0].append(c._mv[n].valueReference)
        g[1].append(v)
    out = []
    for suffix, (vrs, vals) in groups.items():
        vr = np.array(vrs, dtype=np.uint32)
        if suffix == "String":
            arr = (ctypes.c_char_p * len(vals))(*[str(v).encode() for v in vals])
        else:
            arr = np.array(vals, dtype=table[suffix][0])
        out.append((suffix, vr, arr))
    return out


def _same_value(a, b) -> bool:
    return a is b or (type(a) is type(b) and not isinstance(a, float) and a == b) or \
        (isinstance(a, float) and type(b) is float and a == b and math.copysign(1, a) == math.copysign(1, b))


class _ParamTable:
    """The parameters of one instance as prepared FMI set calls, one per value type; ``sync``
    converts (``FmuComponent._value``) only the values that changed since the last run."""

    def __init__(self, c: FmuComponent):
        self.comp_ptr, self.keys = c._comp, tuple(c._params)
        self.raw = dict(c._params)
        self.groups = _grouped(c)
        self.slot = {}
        pos = {}
        for n in c._params:
            suffix = _suffix_of(c, n)
            gi = next(i for i, g in enumerate(self.groups) if g[0] == suffix)
            self.slot[n] = (gi, pos.setdefault(gi, 0))
            pos[gi] += 1
        v = "fmi2" if c.fmi == 2 else "fmi3"
        comp = c_void_p(c._comp)
        self.calls = []
        for suffix, vr, arr in self.groups:
            fn = _raw(c, f"{v}Set{suffix}")
            p_vr = vr.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32))
            p = arr if suffix == "String" else arr.ctypes.data_as(fn.argtypes[3])
            args = (comp, p_vr, len(vr), p) if c.fmi == 2 else (comp, p_vr, len(vr), p, len(vr))
            self.calls.append((fn, args, suffix))

    def valid(self, c: FmuComponent) -> bool:
        return c._comp == self.comp_ptr and tuple(c._params) == self.keys

    def sync(self, c: FmuComponent) -> None:
        for n, val in c._params.items():
            if _same_value(val, self.raw[n]):
                continue
            gi, j = self.slot[n]
            suffix, vr, arr = self.groups[gi]
            if suffix == "String":
                arr[j] = str(c._value(n, val)).encode()
            else:
                arr[j] = c._value(n, val)
            self.raw[n] = val


def _suffix_of(c: FmuComponent, n: str) -> str:
    if c.fmi == 2:
        return {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}.get(c.variables[n].type, "String")
    return c._suffix(n) or "String"


def _check(c: FmuComponent, st: int, what: str, t: float) -> None:
    if st > 1:
        c._status(st)
        raise StepFailed(c.name, t, f"{what} returned status {st}", c.log())


def _reset_and_initialise(c: FmuComponent, start: float, stop: float, table: _ParamTable) -> None:
    """fmiReset, then the initialisation of ``FmuComponent._initialise`` through raw calls
    (the parameters from table, synced with ``c._params``)."""
    comp = c_void_p(c._comp)
    c._log.clear()
    v = "fmi2" if c.fmi == 2 else "fmi3"
    st = _raw(c, f"{v}Reset")(comp)
    if st > 1:
        c._status(st)
        raise ResetFailed(c.name, start, f"reset returned status {st}", c.log())
    c.counts["resets"] += 1
    stop_defined = stop is not None
    if c.fmi == 2:
        _check(c, _raw(c, "fmi2SetupExperiment")(comp, 0, 0.0, start, int(stop_defined),
                                                   stop if stop_defined else 0.0), "setupExperiment", start)
    for fn, args, suffix in table.calls:
        _check(c, fn(*args), f"setting parameters ({suffix})", start)
    if c.fmi == 2:
        _check(c, _raw(c, "fmi2EnterInitializationMode")(comp), "enterInitializationMode", start)
    else:
        _check(c, _raw(c, "fmi3EnterInitializationMode")(comp, False, 0.0, start, stop_defined,
                                                           stop if stop_defined else 0.0),
               "enterInitializationMode", start)
    c._init_time = start   # left in initialisation mode: PreparedSystem._step exchanges, then exits


def _terminate(c: FmuComponent) -> None:
    try:
        _raw(c, f"fmi{c.fmi}Terminate")(c_void_p(c._comp))
    except Exception:
        pass


def same(a: Result, b: Result) -> bool:
    """Bit for bit the same recorded rows (NaN payloads included)."""
    n = a.n_rows
    return (n == b.n_rows and a.names == b.names
            and np.asarray(a.time[:n]).tobytes() == np.asarray(b.time[:n]).tobytes()
            and np.ascontiguousarray(a.values[:n]).tobytes() == np.ascontiguousarray(b.values[:n]).tobytes())
