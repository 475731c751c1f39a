"""modelDescription.xml from a definition, for FMI 2.0 and 3.0 (build time only, lxml).

pythonfmu writes the value references, the instantiation token and the binary's
model identifier; everything a tool user reads (units with SI exponents,
descriptions, start values, causality/variability/initial, the enumeration
types, DefaultExperiment, the complete ModelStructure) is written here from
the definition.
"""

from __future__ import annotations

from lxml import etree

from .core import REFUSAL_CATEGORY
from .definition import LSBUS_TYPES, UNITS, Definition

_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

COSIM_OPTIONS = {
    2: {"needsExecutionTool": "true", "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"},
    3: {"needsExecutionTool": "true", "canHandleVariableCommunicationStepSize": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true"},
}


def _num(x):
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def _units_used(defn: Definition, fmi: int):
    seen = []
    for v in defn.variables:
        if v.unit is not None and v.unit not in seen:
            seen.append(v.unit)
    if fmi == 3 and "s" not in seen:
        seen.append("s")
    return seen


def _enum_types(defn: Definition):
    out = {}
    for v in defn.variables:
        if v.type == "Enumeration":
            if v.enum_type in out and out[v.enum_type] != v.items:
                raise ValueError(f"{defn.name}: enumeration type {v.enum_type} declared with different items")
            out[v.enum_type] = v.items
    return out


def _unit_definitions(root, units):
    ud = etree.SubElement(root, "UnitDefinitions")
    for name in units:
        u = etree.SubElement(ud, "Unit", name=name)
        exps = UNITS[name]
        b = etree.SubElement(u, "BaseUnit")
        for k in _BASE_UNITS:
            if exps.get(k):
                b.set(k, str(int(exps[k])))


def _lsbus_variable(mv, v, vr_of):
    """A Binary (clocked bus data, mimeType, maxSize, clocks) or Clock variable (FMI 3 only)."""
    attrs = {"name": v.name, "valueReference": str(vr_of[v.name]), "description": v.description,
             "causality": v.causality}
    if v.type == "Binary":
        attrs.update(variability=v.variability, initial=v.initial, mimeType=v.mime_type, maxSize=str(v.max_size),
                     clocks=" ".join(str(vr_of[c]) for c in v.clocks))
        el = etree.SubElement(mv, "Binary", attrs)
        if v.initial != "calculated":
            etree.SubElement(el, "Start", value=bytes(v.start or b"").hex())
        return el
    attrs["intervalVariability"] = v.interval_variability
    if v.interval is not None:
        attrs["intervalDecimal"] = _num(v.interval)
    if v.shift is not None:
        attrs["shiftDecimal"] = _num(v.shift)
    return etree.SubElement(mv, "Clock", attrs)


def model_description(defn: Definition, generated: bytes, fmi: int) -> bytes:
    """The full modelDescription.xml for ``defn``, from the one pythonfmu(3) generated."""
    if fmi != 3:
        defn.refuse_lsbus(f"FMI {fmi}")
    src = etree.fromstring(generated, etree.XMLParser(remove_blank_text=True))
    vr_of = {e.get("name"): int(e.get("valueReference")) for e in
             (src.find("ModelVariables").iter("ScalarVariable") if fmi == 2 else src.find("ModelVariables"))}
    missing = [v.name for v in defn.variables if v.name not in vr_of]
    if missing:
        raise ValueError(f"{defn.name}: pythonfmu did not register {missing}")
    root = etree.Element("fmiModelDescription", dict(src.attrib))
    root.set("description", defn.description)
    root.set("generationTool", f"wmr-fmu via {src.get('generationTool')}")
    ident = src.find("CoSimulation").get("modelIdentifier")
    cs_opts = {**COSIM_OPTIONS[fmi], **({"hasEventMode": "true"} if defn.lsbus else {})}
    etree.SubElement(root, "CoSimulation", {"modelIdentifier": ident, **cs_opts})
    _unit_definitions(root, _units_used(defn, fmi))
    enums = _enum_types(defn)
    if enums:
        td = etree.SubElement(root, "TypeDefinitions")
        for tname, items in enums.items():
            if fmi == 2:
                st = etree.SubElement(td, "SimpleType", name=tname)
                parent = etree.SubElement(st, "Enumeration")
            else:
                parent = etree.SubElement(td, "EnumerationType", name=tname)
            for i, item in enumerate(items, 1):
                etree.SubElement(parent, "Item", name=item, value=str(i))
    lc = src.find("LogCategories")
    if lc is None:
        lc = etree.Element("LogCategories")
    if not any(c.get("name") == REFUSAL_CATEGORY for c in lc):
        etree.SubElement(lc, "Category", name=REFUSAL_CATEGORY,
                         description="refused parameters, inputs and calls (status error)")
    root.append(lc)
    etree.SubElement(root, "DefaultExperiment", startTime=_num(defn.start_time),
                     stopTime=_num(defn.stop_time), stepSize=_num(defn.step_size))

    mv = etree.SubElement(root, "ModelVariables")
    order = []  # variables in ModelVariables order (FMI 2 indices are 1-based positions)
    if fmi == 3:
        etree.SubElement(mv, "Float64", name="time", valueReference=str(vr_of["time"]),
                         description="simulation time", causality="independent",
                         variability="continuous", unit="s")
        order.append("time")
    for v in defn.variables:
        if v.type in LSBUS_TYPES:
            _lsbus_variable(mv, v, vr_of)
            order.append(v.name)
            continue
        attrs = {"name": v.name, "valueReference": str(vr_of[v.name]), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial and not (fmi == 2 and v.causality == "input"):
            attrs["initial"] = v.initial
        typ = {}
        if v.type == "Enumeration":
            typ["declaredType"] = v.enum_type
        if v.unit is not None and v.type == "Real":
            typ["unit"] = v.unit
        if v.start is not None and v.initial != "calculated":
            typ["start"] = _num(v.to_raw(v.start))
        if v.min is not None:
            typ["min"] = _num(v.min)
        if v.max is not None:
            typ["max"] = _num(v.max)
        if fmi == 2:
            sv = etree.SubElement(mv, "ScalarVariable", attrs)
            etree.SubElement(sv, v.type, typ)
        else:
            tag = {"Real": "Float64", "Integer": "Int32"}.get(v.type, v.type)
            etree.SubElement(mv, tag, {**attrs, **typ})
        order.append(v.name)

    pos = {n: i + 1 for i, n in enumerate(order)}
    ref = (lambda n: pos[n]) if fmi == 2 else (lambda n: vr_of[n])
    params = [p.name for p in defn.parameters]

    def unknown(parent, tag, v, deps):
        deps = sorted(set(deps), key=ref)
        etree.SubElement(parent, tag, {"index" if fmi == 2 else "valueReference": str(ref(v.name)),
                                       "dependencies": " ".join(str(ref(d)) for d in deps),
                                       "dependenciesKind": " ".join("dependent" for _ in deps)})

    ms = etree.SubElement(root, "ModelStructure")
    outs = sorted(defn.outputs, key=lambda v: ref(v.name))
    init = [v for v in outs if v.initial in ("approx", "calculated") and not v.clocks]  # clocked: no InitialUnknown
    if fmi == 2:
        if outs:
            o = etree.SubElement(ms, "Outputs")
            for v in outs:
                unknown(o, "Unknown", v, v.depends)
        if init:
            iu = etree.SubElement(ms, "InitialUnknowns")
            for v in init:
                unknown(iu, "Unknown", v, v.init_depends if v.init_depends is not None else params + list(v.depends))
    else:
        for v in outs:
            unknown(ms, "Output", v, v.depends)
        for v in init:
            unknown(ms, "InitialUnknown", v, v.init_depends if v.init_depends is not None else params + list(v.depends))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
