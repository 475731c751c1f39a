"""A System exported as one Co-Simulation FMU (FMI 2 or 3) on FMU Manipulation Toolbox's container.

The FMU is an ``fmucontainer`` of the FMU Manipulation Toolbox (``fmu_manipulation_toolbox``:
a C runtime that loads the inner FMUs from ``resources/`` and steps them with one fixed
step). Its stepping is co_sim's Jacobi exactly: at every base step all instances get their
inputs, all step [t, t + h], then all outputs are read. Its initialisation is co_sim's
``run(init_exchange="propagate")``: every instance initialises, then one Gauss–Seidel sweep in
instance order sets the connected inputs and reads the outputs again. co_sim's default
(``init_exchange="consistent"``: the connected values exchanged in initialisation mode in
dependency order) gives the same result unless one sweep in instance order does not reach
the consistent values (a chain of direct feedthroughs against the instance order, an
algebraic loop); the export then warns (ExportWarning, naming the signal). See docs/export.md.

An exposed parameter/input the system leaves at its FMU's start gets no container start value, so
the value an importer sets is kept whenever it sets it. One the system sets to another value
("pinned") gets the system's value from the container at fmi2SetupExperiment /
fmi3EnterInitializationMode, after any value an importer set before: FMI 2 keeps what is set
after fmi2SetupExperiment; FMI 3 exposes pinned variables read-only (calculatedParameter) and
refuses them when asked for by name. See docs/export.md.

What the engine cannot carry is refused with the instance/connection named: Gauss–Seidel,
rates other than 1 (one internal step for all FMUs), SSP linear transformations,
type-changing connections.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Sequence

from .system import SystemDefinitionError

_NUMERIC = {"Real", "Integer", "Boolean", "Enumeration", "Float64", "Float32", "Int8", "UInt8", "Int16",
            "UInt16", "Int32", "UInt32", "Int64", "UInt64"}


class ExportError(SystemDefinitionError):
    """The system cannot be exported as one FMU as asked (names the instance/variable)."""


class ExportWarning(UserWarning):
    """The exported FMU's result will differ from co_sim's default run of the system."""


def init_difference(system, step: float, start: float = 0.0):
    """(signal, default value, propagated value, time) of the first output at which co_sim's default
    initialisation and the container's (``init_exchange="propagate"``) differ over the first
    step, or None when they agree bit for bit (co_sim runs the system for one step both ways)."""
    import numpy as np
    saved = system.recorded
    system.recorded = None
    try:
        a = system.run(stop=start + step, step=step, start=start)
        b = system.run(stop=start + step, step=step, start=start, init_exchange="propagate")
    finally:
        system.recorded = saved
    for row in range(min(a.n_rows, b.n_rows)):
        for name in a.names:
            x, y = float(np.asarray(a[name])[row]), float(np.asarray(b[name])[row])
            if not (x == y or (x != x and y != y)):
                return name, x, y, float(np.asarray(a["time"])[row])
    return None


def _value_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(float(value)) if isinstance(value, float) else str(value)


def export_fmu(system, path, fmi: int = 2, step: float | None = None, inputs: Sequence[str] | None = None,
               outputs: Sequence[str] | None = None, parameters: Sequence[str] | None = None,
               algorithm: str = "jacobi", start: float = 0.0, stop: float | None = None,
               name: str | None = None, check_init: bool = True) -> Path:
    """Write system as the FMU path (FMI fmi = 2 or 3) stepping every instance every step [s].

    inputs: unconnected inner inputs to expose ('instance.variable'; default all of them).
    outputs: inner outputs to expose (default the recorded signals, else every output).
    parameters: inner parameters to expose (default those the system sets; the others keep
    the system's values inside). FMI 3: a parameter/input the system sets to another value than its
    FMU's start is exposed read-only (calculatedParameter), and refused when named in inputs/parameters
    (the container would overwrite what an importer set before initialisation). Names, units, descriptions,
    variability and start values come from the inner modelDescriptions. start/stop [s] go
    to the DefaultExperiment. check_init: run co_sim for one step both ways and warn
    (ExportWarning) when the FMU's initialisation will give another result than co_sim's
    default (see init_difference). Returns the path.
    """
    from .fmu import FmuComponent

    if fmi not in (2, 3):
        raise ExportError(f"fmi must be 2 or 3, got {fmi!r}")
    if algorithm != "jacobi":
        raise ExportError(f"algorithm {algorithm!r}: the container engine steps Jacobi only "
                          f"(every instance on the inputs of t, then one exchange)")
    if step is None or not (isinstance(step, (int, float)) and step > 0 and step < float("inf")):
        raise ExportError(f"step must be a finite number > 0 [s], got {step!r}")
    system.check()
    if not system.instances:
        raise ExportError(f"system {system.name!r} has no instances")
    for n, inst in system.instances.items():
        if not isinstance(inst.component, FmuComponent) or not inst.source:
            raise ExportError(f"instance {n!r} is not an FMU (only FMU instances can be packed)")
        if inst.rate != 1:
            raise ExportError(f"instance {n!r} steps every {inst.rate} base steps: the container engine "
                              f"(FMU Manipulation Toolbox 2.0) has one internal step for all its FMUs, "
                              f"so multi-rate systems cannot be exported (give every instance rate 1)")
    for dst, (f, o) in system.transforms.items():
        raise ExportError(f"connection into {dst} has a linear transformation (factor {f:g}, offset {o:g}): "
                          f"the container engine copies values unchanged")
    _warn_lsbus(system)
    mds = {n: inst.component.md for n, inst in system.instances.items()}
    mvs = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}

    def inner(ref, role):
        system.variable(ref, role)  # unknown names: one line with the closest ones
        i, v = ref.split(".", 1)
        return i, mvs[i][v]

    fed = {dst for _, dst in system.connections}
    for src, dst in system.connections:
        (i, vs), (j, vd) = inner(src, "connection source"), inner(dst, "connection destination")
        if vs.type != vd.type:
            raise ExportError(f"connection {src} -> {dst}: {vs.type} feeds {vd.type}; the export links "
                              f"values of one type only")

    unconnected = [f"{n}.{v.name}" for n in system.instances for v in mds[n].modelVariables
                   if v.causality == "input" and f"{n}.{v.name}" not in fed and v.type in _NUMERIC]
    explicit_inputs, explicit_params = inputs, parameters
    if inputs is None:
        inputs = unconnected
    if outputs is None:
        outputs = system.recorded if system.recorded is not None else [
            f"{n}.{v.name}" for n in system.instances for v in mds[n].modelVariables if v.causality == "output"]
    set_params = [f"{n}.{p}" for n, inst in system.instances.items() for p in inst.parameters
                  if mvs[n][p].causality == "parameter"]
    params = list(dict.fromkeys(set_params if parameters is None else parameters))
    for ref in inputs:
        _, v = inner(ref, "exported input")
        if v.causality != "input":
            raise ExportError(f"exported input {ref!r} is a {v.causality}, not an input")
        if ref in fed:
            raise ExportError(f"exported input {ref!r} is connected inside the system")
    for ref in outputs:
        _, v = inner(ref, "exported output")
        if v.causality not in ("output", "local"):
            raise ExportError(f"exported output {ref!r} is a {v.causality}, not an output")
    for ref in params:
        _, v = inner(ref, "exported parameter")
        if v.causality != "parameter":
            raise ExportError(f"exported parameter {ref!r} is a {v.causality}, not a parameter")
    exposed = list(params) + list(inputs) + list(outputs)
    dup = sorted({r for r in exposed if exposed.count(r) > 1})
    if dup:
        raise ExportError(f"{dup[0]!r} is exported twice (as parameter, input or output)")
    pinned = {ref: sd for ref in list(params) + list(inputs)
              if (sd := _pinned_value(system, ref, inner(ref, "exported variable")[1])) is not None}
    read_only = set()
    if fmi == 3:
        asked = [("parameter", r) for r in (explicit_params or ())] + [("input", r) for r in (explicit_inputs or ())]
        for kind, ref in asked:
            if ref in pinned:
                s, d = pinned[ref]
                raise ExportError(
                    f"exported {kind} {ref!r}: the system sets it to {s!r}, not its FMU's start {d!r}, and the "
                    f"FMI 3 container (FMU Manipulation Toolbox 2.0) sets that value again in "
                    f"fmi3EnterInitializationMode, so a value an importer set before would be lost; export FMI 2, "
                    f"or leave it at its FMU's start in the system (docs/export.md)")
        read_only = set(pinned)  # exposed read-only (calculatedParameter): the importer cannot set them

    try:
        from fmu_manipulation_toolbox.container.builder import FMUContainer
        from fmu_manipulation_toolbox.container.errors import FMUContainerError
    except ImportError as e:
        raise ExportError(f"exporting an FMU needs FMU Manipulation Toolbox 2.0 "
                          f"(pip install 'fmu-manipulation-toolbox>=2.0,<2.1'): {e}") from None

    path = Path(path).resolve()
    work = Path(tempfile.mkdtemp(prefix="co_sim_export_"))
    log = logging.getLogger("fmu_manipulation_toolbox")
    level = log.level
    log.setLevel(logging.ERROR + 10)  # its notes on unconnected ports: co_sim keeps those at start values
    try:
        for n, inst in system.instances.items():  # one file per instance: each is extracted on its own
            os.symlink(Path(inst.source).resolve(), work / f"{n}.fmu")
        c = FMUContainer(name or system.name, work, fmi_version=fmi)
        c.start_time, c.stop_time = float(start), (None if stop is None else float(stop))
        try:
            for n in system.instances:
                c.get_fmu(f"{n}.fmu")
            exposed_set = set(params) | set(inputs)
            for n, inst in system.instances.items():
                for p, val in inst.parameters.items():
                    ref = f"{n}.{p}"
                    if ref in exposed_set and ref not in pinned:
                        continue  # the FMU's own start: no container start value, so the importer's value stays
                    c.add_start_value(f"{n}.fmu", p, _value_text(inst.component._value(p, val)))
            for src, dst in system.connections:
                (i, v), (j, w) = src.split(".", 1), dst.split(".", 1)
                c.add_link(f"{i}.fmu", v, f"{j}.fmu", w)
            for ref in list(params) + list(inputs):
                i, v = ref.split(".", 1)
                c.add_input(ref, f"{i}.fmu", v)
            for ref in outputs:
                i, v = ref.split(".", 1)
                c.add_output(f"{i}.fmu", v, ref)
            for link in c.links.values():  # internal signals: never the name of an exposed variable
                if link.cport_from is not None:
                    link.name = f"link.{link.cport_from.fmu.name[:-4]}.{link.cport_from.port.name}"
            tmp = work / "out.fmu"
            c.make_fmu(tmp, step_size=float(step))
        except FMUContainerError as e:
            raise ExportError(f"system {system.name!r}: {e}") from None
        _keep_importer_inputs(tmp, {(ref.split(".", 1)[0], inner(ref, "exported input")[1].valueReference)
                                    for ref in inputs})
        _add_units(tmp, fmi, {ref: inner(ref, "exported variable") for ref in exposed},
                   {n: md.unitDefinitions for n, md in mds.items()})
        if read_only:
            _mark_read_only(tmp, read_only)
            _refuse_sets(tmp, {ref: inner(ref, "exported variable") for ref in read_only}, mds)
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(tmp), str(path))
    finally:
        log.setLevel(level)
        shutil.rmtree(work, ignore_errors=True)
    if check_init:
        import warnings
        try:
            diff = init_difference(system, float(step), float(start))
        except Exception as e:  # the FMU is written; co_sim could not run the system to compare
            warnings.warn(ExportWarning(f"system {system.name!r}: co_sim could not run one step to check the "
                                        f"initialisation ({type(e).__name__}: {e})"), stacklevel=3)
            diff = None
        if diff is not None:
            ref, x, y, t = diff
            warnings.warn(ExportWarning(
                f"system {system.name!r}: the exported FMU initialises as co_sim's "
                f"run(init_exchange='propagate'), not as its default: {ref} at t={t:g} s is {y!r} "
                f"there and {x!r} by default (one sweep in instance order does not reach the consistent "
                f"initial values, e.g. a chain of direct feedthroughs against the instance order; "
                f"docs/export.md)"), stacklevel=3)
    return path


def _start(v):
    """The start value of the inner variable v as Python value (None without one)."""
    if v.start is None:
        return None
    text = str(v.start).strip()
    if v.type == "Boolean":
        return text in ("true", "1")
    if v.type in ("Real", "Float64", "Float32"):
        return float(text)
    try:
        return int(text)
    except ValueError:
        return None


def _pinned_value(system, ref, v):
    """(system value, FMU start) of the exposed parameter/input ref when the system sets it to another
    value than its FMU's start (the container must then set it), else None."""
    i, name = ref.split(".", 1)
    inst = system.instances[i]
    if name not in inst.parameters:
        return None
    s, d = inst.component._value(name, inst.parameters[name]), _start(v)
    if d is not None and s == d:
        return None
    return s, d


def _mark_read_only(fmu: Path, refs: set) -> None:
    """FMI 3: the exposed variables refs become read-only calculatedParameters (listed as InitialUnknowns): the
    container sets their system values in fmi3EnterInitializationMode, after any value an importer set before."""
    from lxml import etree

    def edit(data: bytes) -> bytes:
        root = etree.fromstring(data)
        vrs = []
        for el in root.find("ModelVariables"):
            if el.get("name") in refs:
                el.set("causality", "calculatedParameter")
                el.set("variability", "fixed")
                el.set("initial", "calculated")
                el.attrib.pop("start", None)
                for st in el.findall("Start"):
                    el.remove(st)
                vrs.append(el.get("valueReference"))
        ms = root.find("ModelStructure")
        known = {u.get("valueReference") for u in ms.findall("InitialUnknown")}
        after = [c for c in ms if c.tag in ("Output", "ContinuousStateDerivative", "ClockedState", "InitialUnknown")]
        at = ms.index(after[-1]) + 1 if after else 0
        for k, vr in enumerate(vr for vr in vrs if vr not in known):
            ms.insert(at + k, etree.Element("InitialUnknown", valueReference=vr))
        return etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    _rewrite(fmu, "modelDescription.xml", edit)


def _refuse_sets(fmu: Path, read_only: dict, mds: dict) -> None:
    """FMI 3: a set of a read-only variable fails (fmi3Error) even from an importer that sets a calculatedParameter
    anyway (fmusim does): its container port also links to an inner output of its type, preferably of its own
    instance, which the FMU refuses to set. The port's value is still read from its own variable (first link)."""
    import zipfile
    from fmu_manipulation_toolbox.container.types import FMI_TO_CONTAINER, enumeration_as_integer
    from lxml import etree

    def kind(v):
        return FMI_TO_CONTAINER[3].get(enumeration_as_integer(v.type, 3))

    with zipfile.ZipFile(fmu) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    vr_of = {el.get("name"): int(el.get("valueReference")) for el in root.find("ModelVariables")}
    names = list(mds)
    guards = {}
    for ref, (inst, v) in read_only.items():
        for j in [inst] + [n for n in names if n != inst]:
            out = next((w for w in mds[j].modelVariables if w.causality == "output" and kind(w) == kind(v)), None)
            if out is not None:
                guards[vr_of[ref]] = (kind(v), names.index(j), out.valueReference)
                break
    if not guards:
        return

    def edit(data: bytes) -> bytes:
        lines = data.decode("utf-8").split("\n")
        section, header = None, None
        for k, line in enumerate(lines):
            if line.startswith("# CONTAINER I/O"):
                section = ""
            elif section is not None and line.startswith("# "):
                if line[2:] not in FMI_TO_CONTAINER[3].values():
                    break
                section, header = line[2:], k + 1
            elif section and k != header:
                tok = line.split()
                g = guards.get(int(tok[0])) if tok else None
                if g is not None and g[0] == section:
                    tok[2] = str(int(tok[2]) + 1)
                    lines[k] = " ".join(tok + [str(g[1]), str(g[2])])
                    n_ports, n_links = lines[header].split()
                    lines[header] = f"{n_ports} {int(n_links) + 1}"
        return "\n".join(lines).encode("utf-8")
    _rewrite(fmu, "resources/container.txt", edit)


def _rewrite(fmu: Path, name: str, edit) -> None:
    """Replace the entry name of the zip fmu by edit(its bytes)."""
    import zipfile
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i)) for i in z.infolist()]
    tmp = fmu.with_name(fmu.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, edit(data) if info.filename == name else data)
    os.replace(tmp, fmu)


def _keep_importer_inputs(fmu: Path, exposed: set) -> None:
    """The container re-applies an input's start value on entering initialisation (RESET 1), which
    drops what the importer set before; an exposed input keeps the importer's value (RESET 0)."""
    import re
    head = re.compile(r"# Start values of (.+)\.fmu - ")

    def edit(data: bytes) -> bytes:
        out, inst = [], None
        for line in data.decode("utf-8").split("\n"):
            m = head.match(line)
            if m:
                inst = m.group(1)
            elif line.startswith("#"):
                inst = None
            elif inst is not None:
                tok = line.split(" ", 3)
                if len(tok) == 4 and tok[0].isdigit() and tok[2] == "1" and (inst, int(tok[0])) in exposed:
                    tok[2] = "0"
                    line = " ".join(tok)
            out.append(line)
        return "\n".join(out).encode("utf-8")
    _rewrite(fmu, "resources/container.txt", edit)


def _warn_lsbus(system) -> None:
    """ExportWarning for a system with Clock/Binary (FMI-LS-BUS) connections: FMU Manipulation Toolbox 2.0
    ticks only countdown clocks and never delivers a Binary clocked by a clock it schedules, so no bus
    operation gets through the container (docs/can_lsbus.md, "FMU Manipulation Toolbox containers")."""
    ev = system.event_connections()
    if ev:
        import warnings
        warnings.warn(ExportWarning(
            f"system {system.name!r}: {len(ev)} Clock/Binary connections (e.g. {ev[0][0]} -> {ev[0][1]}): the "
            f"FMU Manipulation Toolbox 2.0 container passes no bus operation between its FMUs (constant clocks "
            f"never tick, the Binary of a countdown clock is never set on the receiver), so its result differs "
            f"from co_sim's (docs/can_lsbus.md)"), stacklevel=3)


_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _add_units(fmu: Path, fmi: int, exposed: dict, unit_defs: dict) -> None:
    """Give the exposed Real variables of the container the inner FMUs' units (it drops them)."""
    import zipfile
    from lxml import etree

    units, defs = {}, {}
    for ref, (inst, v) in exposed.items():
        u = v.unit or getattr(v.declaredType, "unit", None)
        if u and v.type in ("Real", "Float64", "Float32"):
            units[ref] = u
            for d in unit_defs[inst]:
                if d.name == u:
                    defs.setdefault(u, d)
            defs.setdefault(u, None)
    if not units:
        return
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i)) for i in z.infolist()]
    for k, (info, data) in enumerate(entries):
        if info.filename != "modelDescription.xml":
            continue
        root = etree.fromstring(data)
        for el in root.find("ModelVariables"):
            name = el.get("name")
            if name not in units:
                continue
            target = el.find("Real") if fmi == 2 else el
            if target is not None:
                target.set("unit", units[name])
        ud = etree.Element("UnitDefinitions")
        for name, d in defs.items():
            u = etree.SubElement(ud, "Unit", name=name)
            b = d.baseUnit if d is not None else None
            if b is not None:
                attrs = {a: str(getattr(b, a)) for a in _BASE if getattr(b, a)}
                if b.factor != 1.0:
                    attrs["factor"] = repr(float(b.factor))
                if b.offset != 0.0:
                    attrs["offset"] = repr(float(b.offset))
                etree.SubElement(u, "BaseUnit", **attrs)
        after = [c for c in root if c.tag in ("ModelExchange", "CoSimulation", "ScheduledExecution")]
        old = root.find("UnitDefinitions")
        if old is not None:
            root.remove(old)
        root.insert(root.index(after[-1]) + 1 if after else 0, ud)
        entries[k] = (info, etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    tmp = fmu.with_name(fmu.name + ".units")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, data)
    os.replace(tmp, fmu)
