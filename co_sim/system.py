"""Systems of components: definition, checks, fixed-step Jacobi and Gauss–Seidel stepping.

>>> s = System("demo")
>>> s.add_fmu("plant", "Plant.fmu", parameters={"m": 2.0})
>>> s.add_fmu("ctrl", "PI.fmu", rate=2)                 # steps every 2 base steps
>>> s.connect("ctrl.tau", "plant.tau"); s.connect("plant.v", "ctrl.v")
>>> res = s.run(stop=10.0, step=1e-3, algorithm="gauss-seidel")
>>> res.data["plant.v"], res.to_csv("out.csv")

Connections are checked when the system is built: unknown instances/variables (with the
closest names), causality (output -> input, each input fed once), type (Boolean -> Integer
-> Real widen; narrowing is refused) and units (declared units must match).

Stepping with base step h, instance i stepping every ``rate_i`` base steps:

- Jacobi: every due instance gets inputs from the values at t, then all step [t, t + h_i].
- Gauss–Seidel: due instances step one after another in dependency order, each taking its
  inputs from the newest values. The order is the topological order of the connection
  graph; a feedback loop is broken at an output with no direct feedthrough
  (ModelStructure dependencies). A cycle through direct-feedthrough outputs is an algebraic
  loop: reported by variable names, and solved by fixed-point iteration of the step
  (states saved and restored) when every instance in it can get/set its FMU state.

The loop moves values through one float64 vector ``z`` of all read variables; each step of
an instance is one gather of its inputs, one batched set, one doStep, one batched get.
"""

from __future__ import annotations

import difflib
import math
import shutil
import time as _time
import warnings
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from . import kernel
from .component import Component, StepFailed, Variable
from .exchange import ExchangeError
from .pacing import pace
from .results import Recorder, Result

ALGORITHMS = ("jacobi", "gauss-seidel")
INIT_EXCHANGES = ("consistent", "none", "propagate")
_WIDENS = {("Boolean", "Integer"), ("Boolean", "Real"), ("Integer", "Real")}


class SystemDefinitionError(ValueError):
    """A system cannot be built as defined (unknown name, causality, type, unit, file)."""


class AlgebraicLoopError(SystemDefinitionError):
    def __init__(self, loops: list[list[str]], reason: str):
        self.loops = loops
        text = "; ".join(" -> ".join(c + [c[0]]) for c in loops)
        super().__init__(f"algebraic loop (cycle of direct feedthrough): {text}. {reason}")


class LoopNotConverged(RuntimeError):
    """Gauss–Seidel could not solve an algebraic loop at one step (results so far are kept)."""

    def __init__(self, message: str, time: float = float("nan")):
        self.time = time
        super().__init__(message)


DIVERGENCE = 1e6  # a Jacobi-delayed algebraic loop growing this much over its start is flagged


@dataclass
class Instance:
    component: Component
    rate: int = 1
    source: str | None = None  # FMU path, for SSP export
    parameters: dict = field(default_factory=dict)


def _closest(name: str, options) -> str:
    m = difflib.get_close_matches(name, list(options), n=3, cutoff=0.5)
    return f" (closest: {', '.join(m)})" if m else ""


def _split(ref: str, what: str) -> tuple[str, str]:
    if not isinstance(ref, str) or "." not in ref:
        raise SystemDefinitionError(f"{what} {ref!r} must be 'instance.variable'")
    inst, var = ref.split(".", 1)
    return inst, var


class System:
    """A set of named components, their connections and the signals to record."""

    def __init__(self, name: str = "system"):
        self.name = name
        self.instances: dict[str, Instance] = {}
        self.connections: list[tuple[str, str]] = []
        self.recorded: list[str] | None = None
        self.transforms: dict[str, tuple[float, float]] = {}
        self._unzip_cache: dict[Path, tuple[Path, Any]] = {}
        self.extract_budget = None  # an archive.Budget shared by the FMUs of one SSP

    # -- definition ------------------------------------------------------------------------
    def add_fmu(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                rate: int = 1) -> Component:
        """Add an instance of the FMU at path, with start values for parameters/inputs."""
        from .fmu import FmuComponent, load_model_description
        from .archive import safe_extract
        path = Path(path)
        if not path.is_file():
            raise SystemDefinitionError(f"instance {name!r}: FMU file {path} does not exist")
        key = path.resolve()
        if key not in self._unzip_cache:
            d = safe_extract(path, budget=self.extract_budget)
            try:
                md = load_model_description(path, d, name)
            except BaseException:
                shutil.rmtree(d, ignore_errors=True)
                raise
            weakref.finalize(self, shutil.rmtree, d, True)  # the extraction goes with the system
            self._unzip_cache[key] = (d, md)
        d, md = self._unzip_cache[key]
        comp = FmuComponent(name, path, unzipdir=d, model_description=md)
        return self.add_component(comp, parameters, rate, source=str(path))

    def add_component(self, component: Component, parameters: Mapping[str, Any] | None = None,
                      rate: int = 1, source: str | None = None) -> Component:
        name = component.name
        if not name or not isinstance(name, str) or "." in name:
            raise SystemDefinitionError(f"instance name must be a non-empty string without '.', got {name!r}")
        if name in self.instances:
            raise SystemDefinitionError(f"instance {name!r} already exists")
        if int(rate) != rate or rate < 1:
            raise SystemDefinitionError(f"instance {name!r}: rate must be an integer >= 1, got {rate!r}")
        params = dict(parameters or {})
        for p in params:
            if p not in component.variables:
                raise SystemDefinitionError(f"instance {name!r} has no parameter {p!r}"
                                            f"{_closest(p, component.variables)}")
        try:
            component.set_parameters(params)
        except (KeyError, ValueError) as e:
            raise SystemDefinitionError(str(e).strip("'\"")) from None
        self.instances[name] = Instance(component, int(rate), source, params)
        return component

    def set_parameters(self, name: str, values: Mapping[str, Any]) -> None:
        """Give instance name more parameter/input start values (checked like add_fmu's)."""
        if name not in self.instances:
            raise SystemDefinitionError(f"unknown instance {name!r}{_closest(name, self.instances)}")
        comp = self.instances[name].component
        for p in values:
            if p not in comp.variables:
                raise SystemDefinitionError(f"instance {name!r} has no parameter {p!r}"
                                            f"{_closest(p, comp.variables)}")
        try:
            comp.set_parameters(dict(values))
        except (KeyError, ValueError) as e:
            raise SystemDefinitionError(str(e).strip("'\"")) from None
        self.instances[name].parameters.update(values)

    def connect(self, src: str, dst: str, factor: float = 1.0, offset: float = 0.0) -> None:
        """Connect output 'instance.variable' to input 'instance.variable' (checked at build).

        factor/offset: an SSP LinearTransformation, dst = factor * src + offset.
        """
        _split(src, "connection source")
        _split(dst, "connection destination")
        self.connections.append((src, dst))
        if factor != 1.0 or offset != 0.0:
            self.transforms[dst] = (float(factor), float(offset))

    def connect_bus(self, a: str, b: str, *more: str) -> list[tuple[str, str]]:
        """Connect FMI-LS-BUS terminals transceiver-wise (see co_sim.lsbus.connect_bus): two
        nodes directly, or a bus simulation FMU first and its nodes after it."""
        from .lsbus import connect_bus
        return connect_bus(self, a, b, *more)

    def event_connections(self) -> list[tuple[str, str]]:
        """The Clock and Binary connections (the rest carry Real/Integer/Boolean values)."""
        from .lsbus import is_event_variable
        out = []
        for src, dst in self.connections:
            i = src.split(".", 1)[0]
            comp = self.instances[i].component if i in self.instances else None
            v = comp.variables.get(src.split(".", 1)[1]) if comp is not None and "." in src else None
            if is_event_variable(v):
                out.append((src, dst))
        return out

    def value_connections(self) -> list[tuple[str, str]]:
        ev = set(self.event_connections())
        return [c for c in self.connections if c not in ev]

    def record(self, *refs: str) -> None:
        """Signals to record ('instance.variable'); by default every output."""
        self.recorded = (self.recorded or []) + list(refs)

    def variable(self, ref: str, role: str = "variable") -> Variable:
        inst, var = _split(ref, role)
        if inst not in self.instances:
            raise SystemDefinitionError(f"{role} {ref!r}: unknown instance {inst!r}"
                                        f"{_closest(inst, self.instances)}")
        vs = self.instances[inst].component.variables
        if var not in vs:
            raise SystemDefinitionError(f"{role} {ref!r}: instance {inst!r} has no variable {var!r}"
                                        f"{_closest(var, vs)}")
        return vs[var]

    # -- checks and build ----------------------------------------------------------------------
    def check(self) -> None:
        fed: dict[str, str] = {}
        for src, dst in self.connections:
            vs, vd = self.variable(src, "connection source"), self.variable(dst, "connection destination")
            if vs.type in ("Binary", "Clock") or vd.type in ("Binary", "Clock"):
                from .lsbus import check_event_connection
                check_event_connection(self, src, dst, vs, vd)
                if dst in fed:
                    raise SystemDefinitionError(f"input {dst} is connected twice (from {fed[dst]} and {src})")
                fed[dst] = src
                continue
            if vs.causality != "output":
                raise SystemDefinitionError(f"connection {src} -> {dst}: {src} is a {vs.causality}, "
                                            f"not an output")
            if vd.causality != "input":
                raise SystemDefinitionError(f"connection {src} -> {dst}: {dst} is a {vd.causality}, "
                                            f"not an input")
            if dst in fed:
                raise SystemDefinitionError(f"input {dst} is connected twice (from {fed[dst]} and {src})")
            fed[dst] = src
            if vs.type != vd.type and (vs.type, vd.type) not in _WIDENS:
                raise SystemDefinitionError(f"connection {src} -> {dst}: type {vs.type} cannot feed "
                                            f"{vd.type} (only Boolean -> Integer -> Real widen)")
            if vs.unit and vd.unit and vs.unit != vd.unit:
                raise SystemDefinitionError(f"connection {src} -> {dst}: unit {vs.unit!r} does not "
                                            f"match {vd.unit!r}")
        for r in self.recorded or []:
            self.variable(r, "recorded signal")

    def build(self, algorithm: str = "jacobi", loop_tol: float = 1e-10,
              loop_max_iter: int = 100) -> "Simulation":
        self.check()
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
        return Simulation(self, algorithm, loop_tol, loop_max_iter)

    def run(self, stop: float, step: float, algorithm: str = "jacobi", start: float = 0.0,
            **kw) -> Result:
        sim_kw = {k: kw.pop(k) for k in ("loop_tol", "loop_max_iter") if k in kw}
        return self.build(algorithm, **sim_kw).run(stop, step, start=start, **kw)

    def export_fmu(self, path: str | Path, fmi: int = 2, step: float | None = None, inputs=None,
                   outputs=None, parameters=None, **kw) -> Path:
        """Write this system as one Co-Simulation FMU (see co_sim.export.export_fmu)."""
        from .export import export_fmu
        return export_fmu(self, path, fmi=fmi, step=step, inputs=inputs, outputs=outputs,
                          parameters=parameters, **kw)

    # -- structure -------------------------------------------------------------------------------
    def feedthrough(self, ref: str) -> list[str]:
        """Inputs of the same instance that output ref depends on directly."""
        inst, var = ref.split(".", 1)
        vs = self.instances[inst].component.variables
        d = vs[var].depends_on
        ins = [n for n, v in vs.items() if v.causality == "input"]
        return [f"{inst}.{n}" for n in (ins if d is None else d)]

    def algebraic_loops(self) -> list[list[str]]:
        """Elementary cycles through direct feedthrough, as variable names (one per SCC)."""
        graph: dict[str, list[str]] = {}
        conns = self.value_connections()
        for src, dst in conns:
            graph.setdefault(src, []).append(dst)
        outs = {src for src, _ in conns}
        for o in outs:
            for u in self.feedthrough(o):
                graph.setdefault(u, []).append(o)
        loops = []
        for scc in _sccs(graph):
            if len(scc) > 1:
                loops.append(_cycle_in(scc, graph))
        return loops


def _sccs(graph: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components, iterative, in reverse topological order."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    nodes = list(graph) + [w for vs in graph.values() for w in vs if w not in graph]
    for root in dict.fromkeys(nodes):
        if root in index:
            continue
        work = [(root, iter(graph.get(root, ())))]
        index[root] = low[root] = counter[0]; counter[0] += 1
        stack.append(root); on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1
                    stack.append(w); on.add(w)
                    work.append((w, iter(graph.get(w, ()))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop(); on.discard(w); comp.append(w)
                        if w == v:
                            break
                    out.append(comp[::-1])
    return out


def _cycle_in(scc: list[str], graph) -> list[str]:
    members = set(scc)
    start = min(scc)
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in graph.get(v, ()):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return path[::-1]
                if w in members and w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return sorted(scc)


class _Affine:
    """A component seen through SSP LinearTransformations on its inputs."""

    def __init__(self, comp, factor, offset):
        self.comp, self.factor, self.offset = comp, factor, offset
        self._buf = np.empty_like(factor)

    def set_inputs(self, values):
        np.multiply(values, self.factor, out=self._buf)
        self._buf += self.offset
        self.comp.set_inputs(self._buf)

    def __getattr__(self, name):
        return getattr(self.comp, name)


_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def _noop():
    pass


def _fatal(comp, st):
    """Tell an FMU component its call returned st (after Fatal it makes no further FMI call)."""
    note = getattr(comp, "_status", None)
    if note is not None:
        note(st)


class _Timed:
    """A component whose do_step time is accumulated (profiling runs only)."""

    def __init__(self, comp):
        self.comp, self.step_time, self.steps = comp, 0.0, 0

    def do_step(self, t, h):
        t0 = _time.perf_counter()
        self.comp.do_step(t, h)
        self.step_time += _time.perf_counter() - t0
        self.steps += 1

    def __getattr__(self, name):
        return getattr(self.comp, name)


class Simulation:
    """A built system, ready to run (holds the order, index arrays and buffers)."""

    def __init__(self, system: System, algorithm: str, loop_tol: float, loop_max_iter: int):
        self.system, self.algorithm = system, algorithm
        self.loop_tol, self.loop_max_iter = float(loop_tol), int(loop_max_iter)
        inst = system.instances
        self.names = list(inst)
        self.loops = system.algebraic_loops()
        self.order, self.groups = self._order()
        from .lsbus import EventNet
        ev = system.event_connections()
        self.net = EventNet(system, ev) if ev else None  # Clock/Binary part of the system
        self.kernel_reason = ("the system has Clock/Binary connections (FMI-LS-BUS): events need the "
                              "Python master" if ev else None)

    def _order(self):
        """Instance groups in stepping order; a group of more than one is an iterated loop."""
        sysm, names = self.system, self.names
        edges: dict[str, set[str]] = {n: set() for n in names}
        for src, dst in sysm.value_connections():
            a, b = src.split(".", 1)[0], dst.split(".", 1)[0]
            if a != b:
                edges[a].add(b)
        if self.algorithm == "jacobi":
            return names, [[n] for n in names]
        order = []
        loop_members = [{r.split(".", 1)[0] for r in c} for c in self.loops]
        groups = []
        for scc in reversed(_sccs({n: sorted(edges[n]) for n in names})):
            if len(scc) == 1:
                groups.append(scc)
                continue
            # inside a feedback loop keep only edges leaving a direct-feedthrough output
            ft: dict[str, set[str]] = {n: set() for n in scc}
            for src, dst in sysm.value_connections():
                a, b = src.split(".", 1)[0], dst.split(".", 1)[0]
                if a in ft and b in ft and a != b and sysm.feedthrough(src):
                    ft[a].add(b)
            for sub in reversed(_sccs({n: sorted(ft[n]) for n in scc})):
                members = set(sub)
                names_in = [c for c, m in zip(self.loops, loop_members) if m & members]
                if len(sub) > 1 and not names_in:
                    # instance-level cycle but no variable-level one: no loop to solve
                    groups.extend([n] for n in sorted(sub, key=names.index))
                elif len(sub) > 1:
                    bad = [n for n in sub if not sysm.instances[n].component.can_get_set_state]
                    if bad:
                        raise AlgebraicLoopError(names_in, f"It cannot be iterated: "
                                                 f"{', '.join(bad)} cannot get/set its state.")
                    rates = {sysm.instances[n].rate for n in sub}
                    if len(rates) > 1:
                        raise AlgebraicLoopError(names_in, "Its instances must step at one rate to be "
                                                 f"iterated, got rates {sorted(rates)}.")
                    groups.append(sorted(sub, key=names.index))
                else:
                    groups.append(sub)
        order = [n for g in groups for n in g]
        return order, groups

    # -- run -----------------------------------------------------------------------------------
    def run(self, stop: float, step: float, start: float = 0.0, realtime: bool = False,
            rt_factor: float = 1.0, out: str | Path | None = None, profile: bool = False,
            init_exchange: bool | str = True, record_every: int = 1) -> Result:
        """Run from start to stop [s] with base step [s]; stop - start must be a whole number of steps.

        realtime: pace each step to the wall clock (rt_factor times faster); the result's
        ``realtime`` reports deadline misses. profile: the result's ``profile`` gives each
        instance's own doStep time [s] and step count. init_exchange: "consistent" (default;
        True is the same): in initialisation mode every connected input is set from its
        source's output in dependency order, algebraic loops iterated to loop_tol (within
        loop_max_iter sweeps, else the result is flagged), so at t = start every connected
        input equals its source's output (as libcosim and FMI importers, see docs/cosim.md
        "Initialisation"); "none": every instance initialises on its own start values and the
        outputs after that feed the first step (co_sim before, kept for comparison); False:
        as "none", but every connection starts at 0 (as fmpy.ssp.simulate_ssp); "propagate":
        as "none", then one Gauss-Seidel sweep in instance order sets each instance's connected
        inputs and reads its outputs again (as FMU Manipulation Toolbox's container, see
        docs/export.md). record_every: keep every n-th step (and the last).

        Recording streams: rows go to a bounded buffer, full buffers to a temporary file that
        the result maps (``Result.values`` is then a numpy memmap). The result's ``flags`` list
        what may make it wrong (non-finite values, a diverging Jacobi-delayed algebraic loop).
        """
        sysm = self.system
        if not (step > 0 and math.isfinite(step)):
            raise ValueError(f"step must be a finite number > 0, got {step!r}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"start ({start!r}) and stop ({stop!r}) must be finite")
        if not stop > start:
            raise ValueError(f"stop ({stop!r}) must be after start ({start!r})")
        if realtime and not (rt_factor > 0 and math.isfinite(rt_factor)):
            raise ValueError(f"rt_factor must be a finite number > 0, got {rt_factor!r}")
        if init_exchange is True:
            init_exchange = "consistent"
        if init_exchange is not False and init_exchange not in INIT_EXCHANGES:
            raise ValueError(f"init_exchange must be one of {', '.join(map(repr, INIT_EXCHANGES))} or False, "
                             f"got {init_exchange!r}")
        if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        record_every = int(record_every)
        n_steps = int(round((stop - start) / step))
        if abs(n_steps * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
            raise ValueError(f"stop - start = {stop - start!r} s is not a whole number of steps of {step!r} s")
        inst = sysm.instances
        comps = {n: inst[n].component for n in self.names}
        rates = {n: inst[n].rate for n in self.names}
        for n, r in rates.items():
            if r > n_steps:
                raise ValueError(f"instance {n!r} steps every {r} base steps ({r * step!r} s), longer than "
                                 f"the run ({n_steps} steps): it would never publish outputs")

        # the read vector z: every connected output and every recorded variable
        value_conns = sysm.value_connections()
        fed = {dst: src for src, dst in value_conns}
        recorded = sysm.recorded if sysm.recorded is not None else [
            f"{n}.{v}" for n in self.names for v, var in comps[n].variables.items()
            if var.causality == "output" and var.type in ("Real", "Integer", "Boolean")]
        reads: dict[str, list[str]] = {n: [] for n in self.names}
        for ref in list(dict.fromkeys([src for src, _ in value_conns] + recorded)):
            i, v = ref.split(".", 1)
            if v not in reads[i]:
                reads[i].append(v)
        z_index, z_names = {}, []
        for n in self.names:
            for v in reads[n]:
                z_index[f"{n}.{v}"] = len(z_names)
                z_names.append(f"{n}.{v}")
        inputs = {n: [v for v in comps[n].variables if f"{n}.{v}" in fed] for n in self.names}
        gather = {n: np.array([z_index[fed[f"{n}.{v}"]] for v in inputs[n]], dtype=np.intp)
                  for n in self.names}
        self._affine = {}
        for n in self.names:
            tr = [sysm.transforms.get(f"{n}.{v}", (1.0, 0.0)) for v in inputs[n]]
            if any(t != (1.0, 0.0) for t in tr):
                self._affine[n] = (np.array([t[0] for t in tr]), np.array([t[1] for t in tr]))
        out_slice = {}
        for n in self.names:
            idx = [z_index[f"{n}.{v}"] for v in reads[n]]
            out_slice[n] = slice(idx[0], idx[-1] + 1) if idx else slice(0, 0)
        rec_idx = np.array([z_index[r] for r in recorded], dtype=np.intp)
        units = [sysm.variable(r).unit or "" for r in recorded]
        types = [sysm.variable(r).type for r in recorded]

        z = np.zeros(len(z_names))
        result = Result(np.zeros(0), recorded, units, types, np.zeros((0, len(recorded))))
        recorder = Recorder(result, n_steps // record_every + 2)
        loop_idx = np.array(sorted({z_index[r] for c in self.loops for r in c if r in z_index}), dtype=np.intp)
        started = []
        self._t = start  # the step under way, for an ExchangeError raised without its time
        try:
            in_init = []
            for n in self.names:
                c = comps[n]
                c.bind(inputs[n], reads[n])
                started.append(c)
                if init_exchange == "consistent" and hasattr(c, "exit_initialisation"):
                    c.setup(start, stop, stay_in_init=True)
                    in_init.append(c)
                else:
                    c.setup(start, stop)
            if init_exchange == "consistent":
                self._consistent_init(comps, z, gather, out_slice, in_init, result, start)
            else:
                for n in self.names:
                    z[out_slice[n]] = comps[n].get_outputs()
            if init_exchange == "propagate":
                self._propagate_init(comps, z, gather, out_slice)
            if self.net is not None:  # LS-BUS members: the initial event (Event Mode after initialisation)
                self.net.start(comps, start)
                result.bus_trace = self.net.trace
                for n in self.names:
                    z[out_slice[n]] = comps[n].get_outputs()
            self._plan(comps, rates, gather, out_slice, profile)
            recorder.add(start, z[rec_idx])
            if not init_exchange:
                for src, _ in value_conns:
                    z[z_index[src]] = 0.0
            self._loop(comps, z, recorder, rec_idx, result, start, step, n_steps, realtime, rt_factor,
                       record_every, loop_idx)
            recorder.finish()
        except BaseException as e:
            if isinstance(e, ExchangeError):
                e.locate(self._t, sysm.connections)
            recorder.finish()
            if out is not None:
                result.to_csv(out)
            result.error = e
            try:
                e.result = result
            except AttributeError:
                pass
            raise
        finally:
            for c in started:
                try:
                    c.terminate()
                except Exception:
                    pass
        if profile:
            result.profile = {n: {"do_step_s": c.step_time, "steps": c.steps} for n, c in self._timed.items()}
        if out is not None:
            result.to_csv(out)
        return result

    def _init_groups(self):
        """Instance groups in initialisation order: topological over the connections whose
        source depends directly on a connected input of its instance; a group of more than
        one instance is a cycle of such connections, swept to a fixed point."""
        sysm, names = self.system, self.names
        fed = {dst for _, dst in sysm.connections}
        edges: dict[str, set[str]] = {n: set() for n in names}
        for src, dst in sysm.connections:
            a, b = src.split(".", 1)[0], dst.split(".", 1)[0]
            if any(u in fed for u in self._init_feedthrough(src)):
                edges[a].add(b)
        groups = []
        for scc in reversed(_sccs({n: sorted(edges[n]) for n in names})):
            if len(scc) == 1 and scc[0] not in edges[scc[0]]:
                groups.append(scc)
            else:
                groups.append(sorted(scc, key=names.index))
        return groups

    def _init_feedthrough(self, ref):
        """Inputs that output ref depends on at t = start: its direct feedthrough and its
        InitialUnknowns dependencies (an FMU's output may depend on an input only there)."""
        inst, var = ref.split(".", 1)
        comp = self.system.instances[inst].component
        deps = set(self.system.feedthrough(ref))
        init = getattr(comp, "init_depends", {})
        if var in init:
            d = init[var]
            ins = [n for n, v in comp.variables.items() if v.causality == "input"]
            deps |= {f"{inst}.{n}" for n in (ins if d is None else d) if n in ins}
        return deps

    def _init_sweep(self, members, comps, z, gather, out_slice):
        for n in members:
            if len(gather[n]):
                u = z[gather[n]]
                if n in self._affine:
                    u = u * self._affine[n][0] + self._affine[n][1]
                comps[n].set_inputs(u)
            z[out_slice[n]] = comps[n].get_outputs()

    def _init_exchange(self, comps, z, gather, out_slice, t, flags, when):
        """Connected inputs from their sources' outputs, in initialisation order (see
        _init_groups); a cycle is swept until its outputs change by at most loop_tol
        (relative), else a flag is added to ``flags``."""
        for g in self._init_groups():
            if len(g) == 1:
                self._init_sweep(g, comps, z, gather, out_slice)
                continue
            idx = np.concatenate([np.arange(len(z))[out_slice[n]] for n in g])
            prev = z[idx].copy()
            for it in range(self.loop_max_iter):
                self._init_sweep(g, comps, z, gather, out_slice)
                cur = z[idx]
                if np.all(np.abs(cur - prev) <= self.loop_tol * (1.0 + np.abs(cur))):
                    break
                prev = cur.copy()
            else:
                msg = (f"initialisation {when}: the loop {' -> '.join(g)} did not converge at t = {t:.9g} s "
                       f"within {self.loop_max_iter} sweeps (tolerance {self.loop_tol:g}, last change "
                       f"{float(np.max(np.abs(cur - prev))):.3g}): the t = {t:.9g} s values are not consistent")
                warnings.warn(msg, RuntimeWarning, stacklevel=4)
                flags.append(msg)

    def _consistent_init(self, comps, z, gather, out_slice, in_init, result, t):
        """init_exchange="consistent": the exchange in initialisation mode, then every instance
        leaves it; an FMU whose outputs change on leaving (one that answers getters in
        initialisation mode with start values) gets the exchange again at t before its first step."""
        flags = []
        try:
            for n in self.names:
                z[out_slice[n]] = comps[n].get_outputs()
            self._init_exchange(comps, z, gather, out_slice, t, flags, "in initialisation mode")
        except StepFailed as e:
            if isinstance(e, ExchangeError):
                e.phase = "in initialisation mode, "
                raise e.locate(t, self.system.connections) from None
            if not math.isnan(e.time):
                raise
            what = str(e).split(": ", 1)[1].split(f"\n--- log of {e.instance!r}", 1)[0]
            raise StepFailed(e.instance, t, f"in initialisation mode, {what}", e.log) from None
        before = z.copy()
        for c in in_init:
            c.exit_initialisation()
        for n in self.names:
            z[out_slice[n]] = comps[n].get_outputs()
        if not np.array_equal(before, z, equal_nan=True):
            flags = []
            self._init_exchange(comps, z, gather, out_slice, t, flags, "after initialisation mode")
        result.flags.extend(flags)

    def _propagate_init(self, comps, z, gather, out_slice):
        """One Gauss-Seidel sweep at t = start: each instance in order takes its connected inputs
        from z (through its linear transformations) and its outputs are read into z."""
        for n in self.names:
            if len(gather[n]):
                u = z[gather[n]]
                if n in self._affine:
                    u = u * self._affine[n][0] + self._affine[n][1]
                comps[n].set_inputs(u)
            z[out_slice[n]] = comps[n].get_outputs()

    def _plan(self, comps, rates, gather, out_slice, profile=False):
        self._steps = []
        self._timed = {}
        for g in self.groups:
            row = []
            for n in g:
                c = comps[n]
                if profile:
                    c = self._timed[n] = _Timed(c)
                if n in self._affine:
                    c = _Affine(c, *self._affine[n])
                row.append((c, rates[n], gather[n], out_slice[n], n))
            self._steps.append(row)

    def _exchange(self, m, z, u_bufs):
        """(pull, step, push) of one planned instance: in-place on z when the component can."""
        c, r, gi, sl, n = m
        timed = c if isinstance(c, _Timed) else None
        inner = c.comp if timed else c
        fast = inner.direct(z, gi, sl) if hasattr(inner, "direct") and not isinstance(inner, _Affine) else None
        if fast is not None:
            pull, step, push = fast
            ent = getattr(inner, "direct_entries", None)
            if ent is not None and timed is None:
                self._entries[n] = ent
            if timed is not None:
                def step(t, h, f=step, timed=timed, clock=_time.perf_counter):
                    t0 = clock()
                    f(t, h)
                    timed.step_time += clock() - t0
                    timed.steps += 1
            return (pull or _noop), step, (push or _noop)
        buf = u_bufs[n]

        def pull(c=c, gi=gi, buf=buf):
            if len(gi):
                c.set_inputs(z.take(gi, out=buf))

        def push(c=c, sl=sl):
            z[sl] = c.get_outputs()

        def step(t, h, c=c, n=n):
            try:
                c.do_step(t, h)
            except StepFailed:
                raise
            except Exception as e:
                raise StepFailed(n, t, f"{type(e).__name__}: {e}", c.log()) from e
        return pull, step, push

    def _loop(self, comps, z, recorder, rec_idx, result, t0, h, n_steps, realtime, rt_factor,
              every=1, loop_idx=None):
        if self.net is not None:
            from .lsbus import run_loop
            self.kernel_used = False
            self.lateness = None
            return run_loop(self, comps, z, recorder, rec_idx, result, t0, h, n_steps, realtime, rt_factor,
                            every)
        jacobi = self.algorithm == "jacobi"
        watch = jacobi and loop_idx is not None and len(loop_idx) > 0
        if watch:
            start_mag = float(np.max(np.abs(z[loop_idx]))) if len(loop_idx) else 0.0
            peak = start_mag
        rbuf, chunk = recorder.buf, recorder.chunk
        vals = rbuf[:, 1:]
        i = recorder.i
        flat = [m for g in self._steps for m in g]
        wall0 = _time.perf_counter()
        misses, late_max = 0, 0.0
        self.kernel_used = False
        self.lateness = None  # kernel runs with realtime: wall-clock lateness of each step [s]
        if kernel.usable({m[4]: comps[m[4]] for m in flat}, self._steps, bool(self._timed)):
            members = [(comps[m[4]], m[1], m[2], m[3], m[4], self._affine.get(m[4])) for m in flat]
            program = kernel.Program(members, h, jacobi)

            def failed(name, kind, k, st, t0=t0, h=h):
                t, c = t0 + k * h, comps[name]
                rh = next(m[1] for m in flat if m[4] == name) * h
                what = {"set": f"setting inputs returned status {st}",
                        "get": f"getting outputs returned status {st}"}.get(kind)
                if what is None:
                    what = ("the FMU asked to terminate the simulation" if st == kernel.TERMINATE else
                            f"doStep({t:.9g}, {rh:.9g}) returned {_STATUS[st] if st < 6 else st}")
                raise StepFailed(name, t, what, c.log())
            self.kernel_used = True
            misses, late_max, peak_k, self.lateness = kernel.run(program, z, recorder, rec_idx, t0, h, n_steps, every, realtime,
                                                  rt_factor, loop_idx if watch else None,
                                                  peak if watch else 0.0, failed)
            if watch:
                peak = peak_k
        u_bufs = {m[4]: np.empty(len(m[2])) for m in flat}
        # an instance of rate r steps [t, t + r h] at k % r == 0; its outputs become visible
        # at the end of that macro step, (k + 1) % r == 0
        self._entries = {}
        plan = [(m[1], m[1] * h) + self._exchange(m, z, u_bufs) for m in flat]
        groups = [[plan[flat.index(m)] for m in g] if len(g) == 1 else g for g in self._steps]
        rec_all = len(rec_idx) == len(z) and np.array_equal(rec_idx, np.arange(len(z)))
        # Jacobi: per phase of the rate pattern, the pulls, steps and pushes that are due
        period = math.lcm(*(p[0] for p in plan)) if plan else 1
        phases = None
        if jacobi and period <= 10_000:
            # flat call lists: (C function or closure, its arguments, buffer, z indices, name)
            pulls, pushes, steps = [], [], []
            for (r, rh, pull, step, push), m in zip(plan, flat):
                ent = self._entries.get(m[4])
                if ent is not None:
                    pulls.append((r, [e + (m[4],) for e in ent[0]]))
                    pushes.append((r, [e + (m[4],) for e in ent[1]]))
                    steps.append((r, (ent[2][0], ent[2][1], rh, m[4], 0) if ent[2] else (step, None, rh, m[4], 1)))
                else:
                    pulls.append((r, [] if pull is _noop else [(pull, (), None, None, m[4])]))
                    pushes.append((r, [] if push is _noop else [(push, (), None, None, m[4])]))
                    steps.append((r, (step, None, rh, m[4], 1)))
            phases = [([e for r, es in pulls if k % r == 0 for e in es],
                       [e for r, e in steps if k % r == 0],
                       [e for r, es in pushes if (k + 1) % r == 0 for e in es]) for k in range(period)]
        for k in range(0 if self.kernel_used else n_steps):
            t = t0 + k * h
            self._t = t
            if phases is not None:
                p_in, p_step, p_out = phases[k % period]
                for fn, args, buf, idx, name in p_in:
                    if buf is not None:
                        buf[:] = z[idx]
                    st = fn(*args)
                    if st and st > 1:
                        _fatal(comps[name], st)
                        raise StepFailed(name, t, f"setting inputs returned status {st}", comps[name].log())
                for fn, comp, rh, name, generic in p_step:
                    if generic:
                        fn(t, rh)
                    else:
                        st = fn(comp, t, rh, 1)
                        if st > 1:
                            _fatal(comps[name], st)
                            raise StepFailed(name, t, f"doStep({t:.9g}, {rh:.9g}) returned "
                                             f"{_STATUS[st] if st < 6 else st}", comps[name].log())
                for fn, args, buf, idx, name in p_out:
                    st = fn(*args)
                    if st and st > 1:
                        _fatal(comps[name], st)
                        raise StepFailed(name, t, f"getting outputs returned status {st}", comps[name].log())
                    if buf is not None:
                        z[idx] = buf
            elif jacobi:
                for r, rh, pull, step, push in plan:
                    if k % r == 0:
                        pull()
                for r, rh, pull, step, push in plan:
                    if k % r == 0:
                        step(t, rh)
                for r, rh, pull, step, push in plan:
                    if (k + 1) % r == 0:
                        push()
            else:
                for g in groups:
                    if len(g) == 1:
                        r, rh, pull, step, push = g[0]
                        if k % r == 0:
                            pull()
                            step(t, rh)
                        if (k + 1) % r == 0:
                            push()
                    else:
                        self._iterate(g, z, k, t, h, u_bufs)
            if watch:
                m = np.max(np.abs(z[loop_idx]))
                if not m <= peak:
                    peak = m if m == m else float("inf")
            if (k + 1) % every == 0 or k + 1 == n_steps:
                if rec_all:
                    vals[i] = z
                else:
                    vals[i] = z[rec_idx]
                rbuf[i, 0] = t0 + (k + 1) * h
                i += 1
                if i == chunk:
                    recorder.i = i
                    recorder.flush()
                    i = 0
                recorder.i = i
            if realtime:
                misses, late_max = pace(wall0, k, h, rt_factor, misses, late_max)
        result.wall_time = _time.perf_counter() - wall0
        if watch and not peak <= DIVERGENCE * (1.0 + start_mag):
            loops = "; ".join(" -> ".join(c + [c[0]]) for c in self.loops)
            result.flags.append(f"Jacobi run of algebraic loop {loops} diverged: |value| grew from "
                                f"{start_mag:.6g} to {peak:.6g} (Jacobi delays the loop by one step and "
                                f"does not iterate it; Gauss-Seidel reports whether it converges)")
        if realtime:
            result.realtime = {"steps": n_steps, "deadline_misses": misses, "max_lateness_s": late_max}

    def _iterate(self, group, z, k, t, h, u_bufs):
        if any(m[1] != group[0][1] for m in group):
            raise SystemDefinitionError(f"algebraic loop {', '.join(m[4] for m in group)}: "
                                        f"all its instances must step at the same rate")
        members = group if k % group[0][1] == 0 else []
        if not members:
            return
        states = [m[0].get_state() for m in members]
        prev = None
        try:
            for it in range(self.loop_max_iter):
                for c, r, gi, sl, n in members:
                    if len(gi):
                        c.set_inputs(np.take(z, gi, out=u_bufs[n]))
                    c.do_step(t, r * h)
                    z[sl] = c.get_outputs()
                cur = np.concatenate([z[m[3]] for m in members])
                if prev is not None and np.all(np.abs(cur - prev) <= self.loop_tol * (1.0 + np.abs(cur))):
                    self.loop_iterations = getattr(self, "loop_iterations", 0) + it + 1
                    return
                prev = cur
                for c, s in zip(members, states):
                    c[0].set_state(s)
            raise LoopNotConverged(
                f"algebraic loop {' -> '.join(m[4] for m in members)} did not converge at t = {t:.9g} s "
                f"within {self.loop_max_iter} iterations (tolerance {self.loop_tol:g})", t)
        finally:
            for (c, *_), s in zip(members, states):
                if hasattr(c, "free_state"):
                    c.free_state(s)
