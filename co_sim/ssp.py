"""SSP 1.0 import and export (``.ssp``: ``SystemStructure.ssd``, FMUs, ``.ssv`` parameter sets).

Export writes what libcosim, ecos and fmpy read alike: typed connectors with units, one
``.ssv`` file per instance (``resources/<instance>.ssv``, variable names unprefixed) whose
ParameterSet is named :data:`PARAMETER_SET` in every instance, so engines that apply one
named set to the whole system (ecos) apply all of them; connections with their
``ssc:LinearTransformation``; the default experiment with the OSP fixed-step annotation
(base step) and, per instance, an OSP step-size hint (its rate times the base step).
Import reads inline or external parameter sets (values with a unit are converted to the
FMU variable's unit, or refused), connections (with LinearTransformation), the default
experiment and the hints. The SSP and every FMU in it are extracted with one
:class:`co_sim.archive.Budget`.
"""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path, PurePosixPath

from lxml import etree

from .archive import MAX_TOTAL_BYTES, Budget, UnsafeArchive, parse_xml, safe_extract
from .system import System, SystemDefinitionError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "https://github.com/wmr-fmu/co_sim",
}
OSP = "com.opensimulationplatform"
CO_SIM = "org.wmr-fmu.co_sim"
PARAMETER_SET = "initialValues"  # the one set name of an exported system (every instance's .ssv)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _param_set(name: str, values: dict, variables) -> etree._Element:
    ps = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                       version="1.0", name=name)
    params = etree.SubElement(ps, _q("ssv", "Parameters"))
    for n, val in values.items():
        v = variables[n]
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=n)
        if v.type == "Real":
            attrs = {"value": repr(float(val))}
            if v.unit:
                attrs["unit"] = v.unit
            etree.SubElement(p, _q("ssv", "Real"), **attrs)
        elif v.type == "Integer":
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(val)))
        elif v.type == "Boolean":
            b = val if isinstance(val, bool) else str(val).lower() in ("1", "true", "1.0")
            etree.SubElement(p, _q("ssv", "Boolean"), value=_fmt(bool(b)))
        else:
            etree.SubElement(p, _q("ssv", "String"), value=str(val))
    return ps


def export_ssp(system: System, path: str | Path, step: float, stop: float | None = None,
               start: float = 0.0, algorithm: str = "jacobi") -> Path:
    """Write system as an SSP archive with its FMUs; returns the path."""
    system.check()
    path = Path(path)
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "osp")},
                         version="1.0", name=system.name, generationTool="co_sim (wmr-fmu)")
    sysel = etree.SubElement(root, _q("ssd", "System"), name=system.name)
    elements = etree.SubElement(sysel, _q("ssd", "Elements"))
    used_units = []
    files: dict[str, Path] = {}
    ssv_files: dict[str, bytes] = {}
    connected = {ref for c in system.connections for ref in c}
    for name, inst in system.instances.items():
        if inst.source is None:
            raise SystemDefinitionError(f"instance {name!r} is a Python component; only FMU "
                                        f"instances can be exported to SSP")
        src = Path(inst.source)
        arc = f"resources/{src.name}"
        if arc in files and files[arc].resolve() != src.resolve():
            arc = f"resources/{name}_{src.name}"
        files[arc] = src
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=name, source=arc,
                                type="application/x-fmu-sharedlibrary")
        conns = etree.SubElement(comp, _q("ssd", "Connectors"))
        variables = inst.component.variables
        for vn, v in variables.items():
            if v.type in ("Binary", "Clock"):
                if f"{name}.{vn}" in connected:
                    _event_connector(conns, inst.component, vn, v)
                continue
            if v.causality not in ("input", "output") or v.type not in ("Real", "Integer", "Boolean"):
                continue
            if f"{name}.{vn}" not in connected and v.causality == "input":
                continue  # fmpy.ssp requires every input connector to be connected
            c = etree.SubElement(conns, _q("ssd", "Connector"), name=vn, kind=v.causality)
            t = etree.SubElement(c, _q("ssc", v.type))
            if v.type == "Real" and v.unit:
                t.set("unit", v.unit)
                if v.unit not in used_units:
                    used_units.append(v.unit)
        if inst.parameters:
            ssv = f"resources/{name}.ssv"
            values = {k: (inst.component._enum_value(k, v) if isinstance(v, str) and variables[k].type == "Integer"
                          and hasattr(inst.component, "_enum_value") else v)
                      for k, v in inst.parameters.items()}
            ssv_files[ssv] = etree.tostring(_param_set(PARAMETER_SET, values, variables),
                                            xml_declaration=True, encoding="UTF-8", pretty_print=True)
            pbs = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
            etree.SubElement(pbs, _q("ssd", "ParameterBinding"), source=ssv,
                             type="application/x-ssp-parameter-set")
        if inst.rate != 1:
            ann = etree.SubElement(etree.SubElement(comp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                                   type=OSP)
            etree.SubElement(ann, _q("osp", "StepSizeHint"), value=repr(inst.rate * float(step)))
    if system.connections:
        cs = etree.SubElement(sysel, _q("ssd", "Connections"))
        for src, dst in system.connections:
            a, av = src.split(".", 1)
            b, bv = dst.split(".", 1)
            ce = etree.SubElement(cs, _q("ssd", "Connection"), startElement=a, startConnector=av,
                                  endElement=b, endConnector=bv)
            if dst in system.transforms:
                f, o = system.transforms[dst]
                etree.SubElement(ce, _q("ssc", "LinearTransformation"), factor=repr(float(f)),
                                 offset=repr(float(o)))
    if used_units:
        units = etree.SubElement(root, _q("ssd", "Units"))
        for u in used_units:
            ue = etree.SubElement(units, _q("ssc", "Unit"), name=u)
            etree.SubElement(ue, _q("ssc", "BaseUnit"), **_base_unit(u))
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(start)))
    if stop is not None:
        de.set("stopTime", repr(float(stop)))
    anns = etree.SubElement(de, _q("ssd", "Annotations"))
    a = etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP)
    etree.SubElement(etree.SubElement(a, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                     baseStepSize=repr(float(step)))
    a2 = etree.SubElement(anns, _q("ssc", "Annotation"), type=CO_SIM)
    etree.SubElement(a2, f"{{{NS['cosim']}}}Master", nsmap={"cosim": NS["cosim"]}, algorithm=algorithm)
    ssd = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for arc, data in ssv_files.items():
            zf.writestr(arc, data)
        for arc, src in files.items():
            zf.write(src, arc, compress_type=zipfile.ZIP_STORED)
    tmp.replace(path)
    return path


def _event_connector(conns, comp, vn, v) -> None:
    """A connector of an FMI 3 Binary variable (ssc:Binary with its MIME type) or Clock (SSP 1.0
    has no Clock type: the connector carries no type element, the FMU's modelDescription says
    what it is, and a co_sim annotation names it a clock)."""
    c = etree.SubElement(conns, _q("ssd", "Connector"), name=vn, kind=v.causality)
    ports = getattr(comp, "event_ports", None)
    if v.type == "Binary":
        b = ports.binaries.get(vn) if ports is not None else None
        t = etree.SubElement(c, _q("ssc", "Binary"))
        if b is not None:
            t.set("mime-type", b.mime_type)
    else:
        ann = etree.SubElement(etree.SubElement(c, _q("ssd", "Annotations")), _q("ssc", "Annotation"), type=CO_SIM)
        ck = ports.clocks.get(vn) if ports is not None else None
        etree.SubElement(ann, f"{{{NS['cosim']}}}Clock", nsmap={"cosim": NS["cosim"]},
                         intervalVariability=ck.interval_variability if ck else "triggered")


_SI = {"m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1}, "m/s": {"m": 1, "s": -1},
       "rad/s": {"rad": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad/s2": {"rad": 1, "s": -2},
       "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
       "A": {"A": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2}, "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
       "H": {"kg": 1, "m": 2, "s": -2, "A": -2}, "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
       "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1}, "1": {}, "1/s": {"s": -1}, "Hz": {"s": -1},
       "1/m": {"m": -1}, "m2": {"m": 2}, "rad2": {"rad": 2}, "N.s/m": {"kg": 1, "s": -1},
       "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1}}


def _base_unit(u: str) -> dict:
    return {k: str(v) for k, v in _SI.get(u, {}).items()}


_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# common scalings of the units above: name -> (base of _SI, factor); value_base = factor * value
_SCALED = {"mm": ("m", 1e-3), "cm": ("m", 1e-2), "km": ("m", 1e3), "ms": ("s", 1e-3),
           "min": ("s", 60.0), "h": ("s", 3600.0), "deg": ("rad", math.pi / 180), "g": ("kg", 1e-3),
           "mm/s": ("m/s", 1e-3), "km/h": ("m/s", 1 / 3.6), "deg/s": ("rad/s", math.pi / 180),
           "rpm": ("rad/s", math.pi / 30), "mA": ("A", 1e-3), "mV": ("V", 1e-3), "kHz": ("Hz", 1e3),
           "g.cm2": ("kg.m2", 1e-7), "mN.m": ("N.m", 1e-3), "mH": ("H", 1e-3), "mOhm": ("Ohm", 1e-3)}


def _unit_defs(el) -> dict:
    """{name: (exponents, factor, offset)} of the ssc:Unit definitions under el (ssd:Units, ssv:Units)."""
    out = {}
    if el is None:
        return out
    for u in el.iter(_q("ssc", "Unit")):
        bu = u.find("ssc:BaseUnit", NS)
        if u.get("name") is None or bu is None:
            continue
        exps = tuple(int(bu.get(k, 0)) for k in _BASE)
        out[u.get("name")] = (exps, float(bu.get("factor", 1.0)), float(bu.get("offset", 0.0)))
    return out


def _builtin(u: str):
    if u in _SI:
        return tuple(_SI[u].get(k, 0) for k in _BASE), 1.0, 0.0
    if u in _SCALED:
        base, f = _SCALED[u]
        return tuple(_SI[base].get(k, 0) for k in _BASE), f, 0.0
    return None


def _fmu_unit(md, u: str):
    for ud in getattr(md, "unitDefinitions", None) or []:
        if ud.name == u and ud.baseUnit is not None:
            b = ud.baseUnit
            return (tuple(int(getattr(b, k, 0) or 0) for k in _BASE), float(b.factor or 1.0),
                    float(b.offset or 0.0))
    return None


def _convert(value: float, unit: str, target: str | None, defs: dict, md, what: str) -> float:
    """value [unit] in the FMU variable's unit target, or SystemDefinitionError naming what."""
    if unit == (target or unit):
        return value
    if not target:
        raise SystemDefinitionError(f"{what}: value has unit {unit!r} but the FMU variable declares "
                                    f"no unit, so it cannot be converted")

    def look(u):
        d = defs.get(u) or _fmu_unit(md, u) or _builtin(u)
        if d is None:
            raise SystemDefinitionError(f"{what}: unit {unit!r} is not defined (no ssc:Unit in the SSP, "
                                        f"not a unit of the FMU or a known scaling of SI units)"
                                        if u == unit else f"{what}: the FMU variable's unit {u!r} is not defined")
        return d
    (e1, f1, o1), (e2, f2, o2) = look(unit), look(target)
    if e1 != e2:
        raise SystemDefinitionError(f"{what}: unit {unit!r} is not a scaling of the FMU variable's unit "
                                    f"{target!r} (different base units)")
    return (f1 * value + o1 - o2) / f2


def _float(el, attr: str, what: str, default=None, positive: bool = False):
    """A finite float attribute, or SystemDefinitionError naming file, element and attribute."""
    raw = el.get(attr) if el is not None else None
    if raw is None:
        return default
    try:
        v = float(raw)
    except ValueError:
        v = float("nan")
    if not math.isfinite(v) or (positive and v <= 0):
        raise SystemDefinitionError(f"{what}: {etree.QName(el).localname} {attr}={raw!r} is not a finite "
                                    f"number{' > 0' if positive else ''}")
    return v


class SspSystem:
    """A system read from an SSP archive, with the experiment it asks for."""

    def __init__(self, system: System, start: float, stop: float | None, step: float | None,
                 algorithm: str | None, folder: Path):
        self.system, self.start, self.stop, self.step = system, start, stop, step
        self.algorithm, self.folder = algorithm, folder

    shared = False   # the folders are in a shared extraction cache: close leaves them

    def close(self):
        """Remove the archive's folder and the FMU folders the System extracted (it cannot run after)."""
        if self.shared:
            self.system._unzip_cache.clear()
            return
        _remove_extractions(self.system)
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> "SspSystem":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _remove_extractions(system: System) -> None:
    cache = getattr(system, "extract_cache", None)
    for d, _ in system._unzip_cache.values():
        if cache is not None and Path(d).parent == Path(cache):
            continue
        shutil.rmtree(d, ignore_errors=True)
    system._unzip_cache.clear()


def _inside(folder: Path, rel: str, what: str) -> Path:
    if not rel or "://" in rel or rel.startswith(("/", "\\")) or ":" in rel or ".." in PurePosixPath(rel).parts:
        raise UnsafeArchive(f"{what}: source {rel!r} must be a relative path inside the archive")
    p = (folder / rel).resolve()
    if folder not in p.parents:
        raise UnsafeArchive(f"{what}: source {rel!r} escapes the archive")
    return p


def _read_params(ps, what: str) -> dict:
    """{name: (value, unit or None)} of an ssv:ParameterSet; refuses missing or malformed values."""
    if ps is None or ps.tag != _q("ssv", "ParameterSet"):
        raise SystemDefinitionError(f"{what}: expected an ssv:ParameterSet")
    out = {}
    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SystemDefinitionError(f"{what}: an ssv:Parameter has no name")
        for t in ("Real", "Integer", "Boolean", "String", "Enumeration"):
            e = p.find(f"ssv:{t}", NS)
            if e is None:
                continue
            val = e.get("value")
            if val is None:
                raise SystemDefinitionError(f"{what}: parameter {name!r} has no value attribute")
            try:
                if t == "Real":
                    v = float(val)
                    if not math.isfinite(v):
                        raise ValueError
                elif t == "Integer":
                    v = int(val)
                elif t == "Boolean":
                    if val.lower() not in ("true", "false", "1", "0"):
                        raise ValueError
                    v = val.lower() in ("true", "1")
                else:
                    v = val
            except ValueError:
                raise SystemDefinitionError(f"{what}: parameter {name!r} value {val!r} is not a valid "
                                            f"{t}") from None
            out[name] = (v, e.get("unit") if t == "Real" else None)
            break
        else:
            raise SystemDefinitionError(f"{what}: parameter {name!r} has no ssv:Real, Integer, Boolean "
                                        f"or String value")
    return out


def import_ssp(path: str | Path, max_total: int | None = None, cache: str | Path | None = None) -> SspSystem:
    """Read an SSP archive into a System (FMUs extracted to a temporary folder).

    cache: a folder of extractions shared by content (``archive.cached_extract``): the archive
    and each FMU in it are extracted there once and reused (never removed by ``close``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SSP file {path} does not exist")
    budget = Budget(max_total or MAX_TOTAL_BYTES)
    if cache is not None:
        from .archive import cached_extract
        folder = cached_extract(path, cache, budget)[0]
        return _import(path, folder, budget, Path(cache))
    folder = safe_extract(path, budget=budget)
    try:
        return _import(path, folder, budget)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


def _import(path: Path, folder: Path, budget: Budget, cache: Path | None = None) -> SspSystem:
    ssd_file = folder / "SystemStructure.ssd"
    if not ssd_file.is_file():
        raise SystemDefinitionError(f"{path}: no SystemStructure.ssd in the archive")
    root = parse_xml(ssd_file.read_bytes(), f"{path}:SystemStructure.ssd")
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SystemDefinitionError(f"{path}: SystemStructure.ssd is not an SSP 1.0 "
                                    f"SystemStructureDescription (root {root.tag})")
    sysel = root.find("ssd:System", NS)
    if sysel is None:
        raise SystemDefinitionError(f"{path}: SystemStructure.ssd has no ssd:System")
    if sysel.find("ssd:Elements/ssd:System", NS) is not None:
        raise SystemDefinitionError(f"{path}: nested systems are not supported")
    system = System(sysel.get("name") or root.get("name") or path.stem)
    system.extract_budget = budget
    system.extract_cache = cache
    try:
        return _fill(system, root, sysel, path, folder)
    except BaseException:
        _remove_extractions(system)  # not left to the System's finalizer: a traceback keeps it alive
        raise


def _fill(system: System, root, sysel, path: Path, folder: Path) -> SspSystem:
    step = stop = algorithm = None
    ssd = f"{path}: SystemStructure.ssd"
    de = root.find("ssd:DefaultExperiment", NS)
    start = _float(de, "startTime", ssd, 0.0)
    stop = _float(de, "stopTime", ssd)
    if stop is not None and not stop > start:
        raise SystemDefinitionError(f"{ssd}: DefaultExperiment stopTime={stop!r} is not after "
                                    f"startTime={start!r}")
    if de is not None:
        for fs in de.iterfind(".//osp:FixedStepAlgorithm", NS):
            step = _float(fs, "baseStepSize", ssd, positive=True)
        for m in de.iterfind(".//cosim:Master", NS):
            algorithm = m.get("algorithm")
    units = _unit_defs(root.find("ssd:Units", NS))
    hints = {}
    for comp in sysel.findall("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        what = f"{path}: component {name!r}"
        fmu = _inside(folder, comp.get("source") or "", what)
        if not fmu.is_file():
            raise SystemDefinitionError(f"{what}: FMU {comp.get('source')!r} is missing from the archive")
        raw = {}
        for pb in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            prefix = pb.get("prefix") or ""
            if pb.get("source"):
                ssv = _inside(folder, pb.get("source"), what)
                if not ssv.is_file():
                    raise SystemDefinitionError(f"{what}: parameter set {pb.get('source')!r} is missing")
                ps_what = f"{path}: {ssv.relative_to(folder)}"
                ps = parse_xml(ssv.read_bytes(), ps_what)
            else:
                ps_what = f"{what} (inline parameter set)"
                ps = pb.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            vals = _read_params(ps, ps_what)
            defs = {**units, **_unit_defs(ps.find("ssv:Units", NS) if ps is not None else None)}
            for k, (v, u) in vals.items():
                if prefix and k.startswith(prefix):
                    k = k[len(prefix):]
                elif k.startswith(name + "."):
                    k = k[len(name) + 1:]
                raw[k] = (v, u, defs, f"{ps_what}: parameter {k!r} of {name!r}")
        hint = comp.find(".//osp:StepSizeHint", NS)
        if hint is not None:
            hints[name] = _float(hint, "value", what, positive=True)
        try:
            _cached_fmu(system, name, fmu)
            comp_ = system.add_fmu(name, fmu)
        except (ValueError, RuntimeError, OSError) as e:
            text = str(e).replace(f"instance {name!r}: {fmu}", "").replace(str(fmu), comp.get("source"))
            raise type(e if isinstance(e, UnsafeArchive) else SystemDefinitionError(""))(
                f"{what} ({comp.get('source')}){'' if text.startswith(':') else ': '}{text}") from None
        params = {}
        for k, (v, u, defs, pwhat) in raw.items():
            var = comp_.variables.get(k)
            if u is not None and var is not None and var.type == "Real":
                v = _convert(v, u, var.unit, defs, getattr(comp_, "md", None), pwhat)
            params[k] = v
        try:
            system.set_parameters(name, params)
        except SystemDefinitionError as e:
            raise SystemDefinitionError(f"{path}: {e}") from None
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        src = f"{c.get('startElement')}.{c.get('startConnector')}"
        dst = f"{c.get('endElement')}.{c.get('endConnector')}"
        if c.get("startElement") is None or c.get("endElement") is None:
            raise SystemDefinitionError(f"{path}: connection {src} -> {dst} uses a system-level "
                                        f"connector, which is not supported")
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is None:
            lt = c.find("ssd:LinearTransformation", NS)
        if lt is not None:
            cw = f"{ssd}: connection {src} -> {dst}"
            system.connect(src, dst, factor=_float(lt, "factor", cw, 1.0), offset=_float(lt, "offset", cw, 0.0))
        else:
            system.connect(src, dst)
    if step is not None:
        for name, h in hints.items():
            r = h / step
            if abs(r - round(r)) > 1e-9 * r or round(r) < 1:
                raise SystemDefinitionError(f"{path}: step-size hint {h} of {name!r} is not a whole "
                                            f"multiple of the base step {step}")
            if stop is not None and h > (stop - start) * (1 + 1e-12):
                raise SystemDefinitionError(f"{path}: component {name!r}: StepSizeHint value={h!r} is longer "
                                            f"than the experiment ({stop - start!r} s): it would never "
                                            f"publish outputs")
            if round(r) > 2 ** 31:
                raise SystemDefinitionError(f"{path}: component {name!r}: StepSizeHint value={h!r} is "
                                            f"{round(r)} base steps (at most 2^31)")
            system.instances[name].rate = int(round(r))
    system.check()
    out = SspSystem(system, start, stop, step, algorithm, folder)
    out.shared = getattr(system, "extract_cache", None) is not None
    return out


def _cached_fmu(system: System, name: str, fmu: Path) -> None:
    """With a shared extraction cache, the FMU's extraction from it (``System.add_fmu`` then
    takes it from its own cache instead of extracting again)."""
    cache = getattr(system, "extract_cache", None)
    key = fmu.resolve()
    if cache is None or key in system._unzip_cache:
        return
    from .archive import cached_extract
    from .fmu import load_model_description
    d = cached_extract(fmu, cache, system.extract_budget)[0]
    system._unzip_cache[key] = (d, load_model_description(fmu, d, name))
