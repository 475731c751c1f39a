"""Native C FMUs (FMI 2.0 and 3.0) from the catalog folders ``fmus/<Name>/``.

The modelDescription is written by the same code as the Python FMUs'
(``wmr_fmu.fmi.xml.model_description``) from the same ``fmus/<Name>/definition.py``,
with the value references pythonfmu/pythonfmu3 assign (registration order; FMI 3
has ``time`` first), so names, value references, units and start values cannot
diverge. The native layer adds only what the Python FMUs do not have: the Model
Exchange interface for ODE models (derivative variables after the last value
reference), the source-code description and ``needsExecutionTool="false"``.

The C code reads its variables by name through ``model_vars.h``, generated here
from the same list, so a renamed or missing variable is a compile error. The
parameters' declared bounds become ``DECLARED_CHECKS`` there, which the layer
runs (``fmus/_native/param_check.h``) before the model's own ``model_check``,
with the Python FMU's messages.

    build_native(names=None, fmi=(2, 3), out=None, platforms=None) -> [Path of each .fmu]

One archive carries a binary per platform (``wmr_fmu.native.platforms``: linux64, win64,
linux-aarch64, darwin64, darwin-aarch64; default every one whose toolchain is installed), all
compiled from its sources/. Archives are reproducible: sorted entries, fixed timestamps,
GUID/instantiationToken a hash of definition and sources, binaries without build paths.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from lxml import etree

from wmr_fmu import catalog as _catalog
from wmr_fmu.fmi.definition import LSBUS_TYPES, UNITS
from wmr_fmu.fmi.xml import _BASE_UNITS

ROOT = Path(__file__).resolve().parents[2]
FMUS = ROOT / "fmus"
COMMON = FMUS / "_native"
INCLUDE = ROOT / "third_party" / "fmi"
LSBUS_INCLUDE = ROOT / "third_party" / "fmi_ls_bus"
LSBUS_HEADERS = ("fmi3LsBus.h", "fmi3LsBusCan.h", "fmi3LsBusUtil.h", "fmi3LsBusUtilCan.h")
PROJECT_DBC = ROOT / "can_bridge" / "dbc" / "wmr.dbc"
LSBUS_EXTRA = "extra/org.fmi-standard.fmi-ls-bus"
DIST = _catalog.DIST_ROOT / "native"

FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
BINARY_DIR = {2: "linux64", 3: "x86_64-linux"}
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra")

DER_UNIT = {"m": "m/s", "rad": "rad/s", "m/s": "m/s2", "rad/s": "rad/s2"}

LOG_CATEGORIES = ("logStatusError", "logStatusWarning", "logEvents")


def model_dir(name) -> Path:
    """The FMU's folder: definition.py, model.c (+ model.h), vectors.csv."""
    files = _catalog.definition_files(lsbus=None)
    if name not in files:
        raise ValueError(f"no FMU named {name!r}; the catalog has {', '.join(files)}")
    return files[name].parent


def native_names():
    """Catalog names with a native implementation (a model.c beside the definition), sorted."""
    return [n for n, p in _catalog.definition_files().items() if (p.parent / "model.c").is_file()]


def lsbus_names():
    """Catalog names of the FMI-LS-BUS FMUs (FMI 3 native only), sorted."""
    return [n for n in _catalog.lsbus_names() if (model_dir(n) / "model.c").is_file()]


def load(name):
    """The catalog definition of ``name`` (``fmus/<name>/definition.py``)."""
    from wmr_fmu import catalog

    return catalog.get(name)


def value_references(defn, fmi: int) -> dict:
    """{name: vr} as pythonfmu (FMI 2: 0, 1, ...) / pythonfmu3 (FMI 3: time=0, then 1, ...) assign them."""
    if fmi == 2:
        return {v.name: k for k, v in enumerate(defn.variables)}
    return {"time": 0, **{v.name: k + 1 for k, v in enumerate(defn.variables)}}


def _c_name(name: str) -> str:
    m = re.fullmatch(r"der\((\w+)\)", name)
    c = f"der_{m.group(1)}" if m else name.replace(".", "_")  # LS-BUS structured names: Node1.X -> Node1_X
    if not re.fullmatch(r"[A-Za-z_]\w*", c):
        raise ValueError(f"variable name {name!r} is not usable from C")
    return c


def _kind(v) -> str:
    if v.causality == "parameter":
        return "t" if v.variability == "tunable" else "p"
    return {"input": "i", "output": "o", "local": "l"}[v.causality]


def _cnum(x) -> str:
    return repr(float(x)) if not isinstance(x, (int, bool)) else str(int(x))


def source_files(name, fmi: int):
    """(file name, source path) of everything in the FMU's sources/ folder."""
    files = [(f"fmi{fmi}_layer.c", COMMON / f"fmi{fmi}_layer.c")]
    lsbus = load(name).lsbus
    files += [(p.name, p) for p in sorted(COMMON.iterdir())
              if p.suffix in (".c", ".h") and not p.name.startswith("fmi") and (lsbus or not p.name.startswith("lsbus"))]
    if lsbus:
        files += [(h, LSBUS_INCLUDE / h) for h in LSBUS_HEADERS]
        files += [("LICENSE_FMI_LS_BUS_HEADERS.txt", LSBUS_INCLUDE / "LICENSE.txt")]
    files += [(h, INCLUDE / h) for h in FMI_HEADERS[fmi]]
    files += [("LICENSE_FMI_HEADERS.txt", INCLUDE / "LICENSE.txt")]
    files += [(p.name, p) for p in sorted(model_dir(name).iterdir()) if p.suffix in (".c", ".h")]
    return files


def c_sources(name, fmi):
    return [f for f, _ in source_files(name, fmi) if f.endswith(".c")]


def _token(name, fmi, defn, files) -> str:
    h = hashlib.sha256(f"{name} fmi{fmi}".encode())
    for v in defn.variables:
        h.update(repr((v.name, v.causality, v.variability, v.type, v.unit, v.start, v.items)).encode())
        h.update(repr((v.gt, v.ge, v.lt, v.le, v.min, v.max, v.finite)).encode())
        if v.type == "UInt64":
            h.update(repr(("fmi2_type", v.fmi2_type)).encode())
        if v.type in LSBUS_TYPES:
            h.update(repr((v.mime_type, v.max_size, v.clocks, v.interval_variability, v.interval, v.shift)).encode())
            if v.cycle is not None:
                h.update(repr(("cycle", v.cycle)).encode())
    for _, p in files:
        h.update(p.read_bytes())
    d = h.hexdigest()
    return "{%s-%s-%s-%s-%s}" % (d[:8], d[8:12], d[12:16], d[16:20], d[20:32])


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def declared_checks(defn) -> list:
    """C lines of DECLARED_CHECKS: for each parameter in declaration order, the refusals of
    ``Variable.check`` (finite first, then the bounds), with its messages."""
    lines = []
    for v in defn.parameters:
        c = _c_name(v.name)
        if v.type == "Real":
            x = f"V({c})"
            if v.finite:
                lines.append(f"WMR_CHECK_REAL({c}, isfinite({x}), {_c_string(f'{v.name} must be finite')})")
            conds = [f"{x} {op} {repr(float(b))}" for op, b in ((">", v.gt), (">=", v.ge), ("<", v.lt), ("<=", v.le))
                     if b is not None]
            if conds:
                lines.append(f"WMR_CHECK_REAL({c}, {' && '.join(conds)}, "
                             f"{_c_string(f'{v.name} must be {v.bound_text()}')})")
        elif v.type in ("Integer", "Enumeration"):
            x = f"I({c})"
            lo, hi = (1, len(v.items)) if v.type == "Enumeration" else (v.min, v.max)
            conds = [f"{x} {op} {b}" for op, b in ((">=", lo), ("<=", hi)) if b is not None]
            if conds:
                lines.append(f"WMR_CHECK_INT({c}, {' && '.join(conds)}, "
                             f"{_c_string(f'{v.name} must be {v.bound_text()}')})")
    return lines


def _counter_table(v, fmi) -> str:
    """Where a UInt64 counter lives: FMI 3 its own table, FMI 2 the Integer or (wide_counters) Real one."""
    return "UInt64" if fmi == 3 else v.fmi2_type


def counter_macros(defn, fmi, u64s) -> list:
    """U_<name>: the reading of each counter input as uint64_t (read by U(name) in the model), and
    WIDE_COUNTER_CHECKS, run with the inputs' checks: an FMI 2 wide counter (a Real) must be a
    whole number below 2^53 in magnitude, with the Python FMU's message (docs/fmus_counters.md)."""
    counters = [v for v in defn.variables if v.type == "UInt64"]
    out = [f"#define N_U64 {len(u64s)}"]
    out += [f"#define UI_{_c_name(r[0])} {k}" for k, r in enumerate(u64s)]
    checks = []
    for v in counters:
        c = _c_name(v.name)
        where = _counter_table(v, fmi)
        if v.causality == "output":
            out.append(_counter_setter(c, where))
            out.append(f'#define WMR_COUNTER_OUT "{v.name}"')  # the vectors' replay (test/sanitize_driver.c)
            out.append(f'#define WMR_COUNTER_OUT_WIDTH "{v.width}"')
            continue
        if where == "UInt64":
            out.append(f"#define U_{c} (inst->s.u64[UI_{c}])")
        elif where == "Integer":
            out.append(f"#define U_{c} ((uint64_t)(int64_t)inst->s.integer[II_{c}])")
        else:
            out.append(f"#define U_{c} wmr_counter_of_real(inst->s.real[RI_{c}])")
            msg = (f"input {v.name} must be a whole number of counts of magnitude below 2^53 "
                   f"(an FMI 2 wide counter is a Real, exact only there), got %.17g")
            checks.append(f"if (!wmr_whole_below_2p53(inst->s.real[RI_{c}])) "
                          f"return wmr_fail(inst, {_c_string(msg)}, inst->s.real[RI_{c}]);")
    if checks:
        out.append("#define WIDE_COUNTER_CHECKS" + "".join(f" \\\n    {c}" for c in checks))
    return ["", "/* counter inputs (UInt64 in the definition) */", *out]


def _counter_setter(c, where) -> str:
    """SET_COUNTER_<name>(reg, sgn): a counter output gets the register n mod 2^bits (FMI 3 UInt64)
    or its signed reading (FMI 2 Integer, or Real with wide_counters; docs/fmus_counters.md)."""
    target = {"UInt64": f"(void)(sgn), inst->s.u64[UI_{c}] = (uint64_t)(reg)",
              "Integer": f"(void)(reg), inst->s.integer[II_{c}] = (int32_t)(sgn)",
              "Real": f"(void)(reg), inst->s.real[RI_{c}] = (double)(sgn)"}[where]
    return f"#define SET_COUNTER_{c}(reg, sgn) ({target})"


def u64_tables(u64s, table) -> list:
    """VR/START/KIND/NAME tables of the UInt64 variables (FMI 3)."""
    return [table("unsigned int", "VR_U64", u64s, lambda r: str(r[1])),
            table("uint64_t", "START_U64", u64s, lambda r: f"{int(r[2])}ULL"),
            table("char", "KIND_U64", u64s, lambda r: f"'{r[3]}'"),
            table("char *const", "NAME_U64", u64s, lambda r: f'"{r[0]}"')]


def model_vars_h(name, defn, fmi, token, states) -> str:
    """The generated header: variable tables in value-reference order of each type."""
    vr = value_references(defn, fmi)
    reals, ints, bools = [], [], []
    if fmi == 3:
        reals.append(("time", vr["time"], 0.0, "l", False))
    u64s = []
    for v in defn.variables:
        if v.type in LSBUS_TYPES:
            continue
        start = v.to_raw(v.start) if v.start is not None else 0
        row = (v.name, vr[v.name], start, _kind(v), v.type == "Enumeration")
        if v.type == "UInt64":
            {"UInt64": u64s, "Integer": ints, "Real": reals}[_counter_table(v, fmi)].append(row)
            continue
        {"Real": reals, "Integer": ints, "Enumeration": ints, "Boolean": bools}[v.type].append(row)
    next_vr = max(vr.values()) + 1
    ders = []
    for k, s in enumerate(states):
        ders.append((f"der({s})", next_vr + k, 0.0, "l", False))
    reals += ders
    out = [f"/* Generated by wmr_fmu.native.build from fmus/{name}/definition.py (FMI {fmi}); do not edit. */",
           "#ifndef MODEL_VARS_H", "#define MODEL_VARS_H", "",
           f'#define MODEL_NAME "{name}"', f'#define INSTANTIATION_TOKEN "{token}"',
           f"#define N_REAL {len(reals)}", f"#define N_INT {len(ints)}", f"#define N_BOOL {len(bools)}",
           f"#define N_X {len(states)}", ""]
    for prefix, rows in (("RI", reals), ("II", ints), ("BI", bools)):
        out += [f"#define {prefix}_{_c_name(r[0])} {k}" for k, r in enumerate(rows)]
    checks = declared_checks(defn)
    out += ["", "/* declared parameter bounds (definition.py), run by param_check.h before model_check */",
            "#define DECLARED_CHECKS" + "".join(f" \\\n    {c}" for c in checks)]
    out += counter_macros(defn, fmi, u64s)
    ls_public, ls_layer = lsbus_vars_h(defn, vr) if defn.lsbus else ([], [])
    out += ls_public
    out += ["", "#ifdef WMR_LAYER"]
    out += ls_layer

    def table(ctype, tname, rows, fmt):
        body = ", ".join(fmt(r) for r in rows) if rows else "0"
        return f"static const {ctype} {tname}[{max(len(rows), 1)}] = {{{body}}};"

    for suffix, rows, ctype in (("REAL", reals, "double"), ("INT", ints, "int32_t"), ("BOOL", bools, "int32_t")):
        out.append(table("unsigned int", f"VR_{suffix}", rows, lambda r: str(r[1])))
        out.append(table(ctype, f"START_{suffix}", rows, lambda r: _cnum(r[2])))
        out.append(table("char", f"KIND_{suffix}", rows, lambda r: f"'{r[3]}'"))
        out.append(table("char *const", f"NAME_{suffix}", rows, lambda r: f'"{r[0]}"'))
    out.append(table("int", "ENUM_INT", ints, lambda r: str(int(r[4]))))
    if fmi == 3:
        out += u64_tables(u64s, table)
    if states:
        ri = {r[0]: k for k, r in enumerate(reals)}
        out.append(f"static const int X_RI[{len(states)}] = {{{', '.join(str(ri[s]) for s in states)}}};")
        out.append(f"static const int DX_RI[{len(states)}] = {{{', '.join(str(ri[f'der({s})']) for s in states)}}};")
    out += ["#endif", "", "#endif", ""]
    return "\n".join(out)


def _c_ident(name: str) -> str:
    """C identifier of a structured LS-BUS name: Node1.Tx_Data -> Node1_Tx_Data."""
    return _c_name(name.replace(".", "_"))


CLOCK_KIND_CODE = {"constant": "c", "fixed": "f", "tunable": "t", "changing": "h", "countdown": "d", "triggered": "g"}


def lsbus_vars_h(defn, vr):
    """(public lines, layer-table lines) of model_vars.h for the Binary and Clock variables of an
    FMI-LS-BUS FMU: BN_<name>/CK_<name> indices, N_BIN, N_CLK, BIN_CAP and the tables of
    fmus/_native/lsbus.h (value references, causality, maxSize, clock of each Binary, kind and
    interval of each Clock)."""
    bins = [v for v in defn.variables if v.type == "Binary"]
    clks = [v for v in defn.variables if v.type == "Clock"]
    ck = {v.name: k for k, v in enumerate(clks)}
    pub = ["", "/* FMI-LS-BUS: Binary and Clock variables (fmus/_native/lsbus.h) */",
           f"#define N_BIN {len(bins)}", f"#define N_CLK {len(clks)}",
           f"#define BIN_CAP {max(v.max_size for v in bins) if bins else 1}"]
    pub += [f"#define BN_{_c_ident(v.name)} {k}" for k, v in enumerate(bins)]
    pub += [f"#define CK_{_c_ident(v.name)} {k}" for k, v in enumerate(clks)]

    def table(ctype, tname, vals):
        return f"static const {ctype} {tname}[{max(len(vals), 1)}] = {{{', '.join(vals) if vals else '0'}}};"

    lay = [table("unsigned int", "VR_BIN", [str(vr[v.name]) for v in bins]),
           table("char", "KIND_BIN", [f"'{_kind(v)}'" for v in bins]),
           table("char *const", "NAME_BIN", [f'"{v.name}"' for v in bins]),
           table("unsigned int", "MAX_BIN", [str(v.max_size) for v in bins]),
           table("int", "CLK_OF_BIN", [str(ck[v.clocks[0]]) for v in bins]),
           table("unsigned int", "VR_CLK", [str(vr[v.name]) for v in clks]),
           table("char", "KIND_CLK", [f"'{_kind(v)}'" for v in clks]),
           table("char *const", "NAME_CLK", [f'"{v.name}"' for v in clks]),
           table("char", "IVAR_CLK", [f"'{CLOCK_KIND_CODE[v.interval_variability]}'" for v in clks]),
           table("double", "PERIOD_CLK", [_cnum(v.interval or v.cycle or 0.0) for v in clks]),
           table("double", "SHIFT_CLK", [_cnum(v.shift or 0.0) for v in clks])]
    return pub, lay


def terminals_and_icons(defn) -> bytes:
    """terminalsAndIcons/terminalsAndIcons.xml: one FMI-LS-BUS network terminal per ``<T>.*`` group."""
    root = etree.Element("fmiTerminalsAndIcons", fmiVersion="3.0")
    ts = etree.SubElement(root, "Terminals")
    for term, members in defn.terminals().items():
        t = etree.SubElement(ts, "Terminal", terminalKind="org.fmi-ls-bus.network-terminal",
                             matchingRule="org.fmi-ls-bus.transceiver", name=term,
                             description=f"CAN bus terminal {term} (FMI-LS-BUS CAN Low-Cut)")
        for member in ("Rx_Clock", "Rx_Data", "Tx_Clock", "Tx_Data"):
            etree.SubElement(t, "TerminalMemberVariable", variableKind="signal",
                             variableName=members[member], memberName=member)
        extra = [m for m in members if m not in ("Rx_Clock", "Rx_Data", "Tx_Clock", "Tx_Data")]
        if extra:
            c = etree.SubElement(t, "Terminal", terminalKind="org.fmi-ls-bus.network-terminal.configuration",
                                 name="Configuration", matchingRule="bus")
            for member in extra:
                etree.SubElement(c, "TerminalMemberVariable", variableKind="signal",
                                 variableName=members[member], memberName=member)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _skeleton(name, defn, fmi, token) -> bytes:
    """The part of a modelDescription pythonfmu would generate: root attributes, identifiers, value references."""
    vr = value_references(defn, fmi)
    root = etree.Element("fmiModelDescription", {
        "fmiVersion": f"{fmi}.0", "modelName": name, ("guid" if fmi == 2 else "instantiationToken"): token,
        "generationTool": "native C layer (fmus/_native)"})
    if fmi == 2:
        root.set("variableNamingConvention", "flat")
        root.set("numberOfEventIndicators", "0")
    etree.SubElement(root, "CoSimulation", modelIdentifier=name)
    lc = etree.SubElement(root, "LogCategories")
    for c in LOG_CATEGORIES:
        etree.SubElement(lc, "Category", name=c)
    mv = etree.SubElement(root, "ModelVariables")
    for n, r in vr.items():
        etree.SubElement(mv, "ScalarVariable" if fmi == 2 else "Float64", name=n, valueReference=str(r))
    return etree.tostring(root)


def model_description(name, defn, fmi, token, states, sources) -> bytes:
    """The native modelDescription.xml: the catalog's, plus Model Exchange and sources."""
    from wmr_fmu.fmi.xml import model_description as catalog_md

    root = etree.fromstring(catalog_md(defn, _skeleton(name, defn, fmi, token), fmi))
    cs = root.find("CoSimulation")
    cs.set("needsExecutionTool", "false")
    if fmi == 2:
        cs.set("canRunAsynchronuously", "false")
        sf = etree.SubElement(cs, "SourceFiles")
        for f in sources:
            etree.SubElement(sf, "File", name=f)
    if states:
        vr = value_references(defn, fmi)
        next_vr = max(vr.values()) + 1
        me = etree.Element("ModelExchange", modelIdentifier=name)
        if fmi == 2:
            me.attrib.update({"completedIntegratorStepNotNeeded": "true", "canNotUseMemoryManagementFunctions": "true",
                              "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"})
            sf = etree.SubElement(me, "SourceFiles")
            for f in sources:
                etree.SubElement(sf, "File", name=f)
        else:
            me.attrib.update({"needsCompletedIntegratorStep": "false",
                              "canGetAndSetFMUState": "true", "canSerializeFMUState": "true"})
        cs.addprevious(me)
        mv = root.find("ModelVariables")
        by = defn.by_name
        if fmi == 2:
            index = {sv.get("name"): k + 1 for k, sv in enumerate(mv)}
        ms = root.find("ModelStructure")
        der_entries = []
        for k, s in enumerate(states):
            unit = by[s].unit
            dunit = DER_UNIT[unit]
            attrs = {"name": f"der({s})", "valueReference": str(next_vr + k),
                     "description": f"time derivative of {s} (Model Exchange)",
                     "causality": "local", "variability": "continuous", "initial": "calculated"}
            if fmi == 2:
                sv = etree.SubElement(mv, "ScalarVariable", attrs)
                etree.SubElement(sv, "Real", unit=dunit, derivative=str(index[s]))
                der_entries.append(str(len(mv)))
            else:
                etree.SubElement(mv, "Float64", {**attrs, "unit": dunit, "derivative": str(vr[s])})
                der_entries.append(str(next_vr + k))
        unit_names = {u.get("name") for u in root.find("UnitDefinitions")}
        for s in states:
            du = DER_UNIT[by[s].unit]
            if du not in unit_names:
                u = etree.SubElement(root.find("UnitDefinitions"), "Unit", name=du)
                b = etree.SubElement(u, "BaseUnit")
                for bu in _BASE_UNITS:
                    if UNITS[du].get(bu):
                        b.set(bu, str(int(UNITS[du][bu])))
                unit_names.add(du)
        # every state and input may influence a derivative
        if fmi == 2:
            deps = sorted({index[s] for s in states} | {index[v.name] for v in defn.inputs})
            dep_str = " ".join(map(str, deps))
            der = etree.Element("Derivatives")
            for e in der_entries:
                etree.SubElement(der, "Unknown", index=e, dependencies=dep_str,
                                 dependenciesKind=" ".join("dependent" for _ in deps))
            outs = ms.find("Outputs")
            if outs is not None:
                outs.addnext(der)
            else:
                ms.insert(0, der)
            iu = ms.find("InitialUnknowns")
            if iu is None:
                iu = etree.SubElement(ms, "InitialUnknowns")
            params = [index[p.name] for p in defn.parameters]
            for e in der_entries:
                d = sorted(set(params) | {index[v.name] for v in defn.inputs})
                etree.SubElement(iu, "Unknown", index=e, dependencies=" ".join(map(str, d)),
                                 dependenciesKind=" ".join("dependent" for _ in d))
            items = sorted(iu, key=lambda el: int(el.get("index")))
            for el in items:
                iu.remove(el)
                iu.append(el)
        else:
            deps = sorted({vr[s] for s in states} | {vr[v.name] for v in defn.inputs})
            outs = ms.findall("Output")
            anchor = outs[-1] if outs else None
            for e in der_entries:
                el = etree.Element("ContinuousStateDerivative", valueReference=e,
                                   dependencies=" ".join(map(str, deps)),
                                   dependenciesKind=" ".join("dependent" for _ in deps))
                if anchor is None:
                    ms.insert(0, el)
                else:
                    anchor.addnext(el)
                anchor = el
            params = [vr[p.name] for p in defn.parameters]
            for e in der_entries:
                d = sorted(set(params) | {vr[v.name] for v in defn.inputs})
                etree.SubElement(ms, "InitialUnknown", valueReference=e, dependencies=" ".join(map(str, d)),
                                 dependenciesKind=" ".join("dependent" for _ in d))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def build_description(name, sources) -> bytes:
    """sources/buildDescription.xml (FMI 3)."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = etree.SubElement(root, "BuildConfiguration", modelIdentifier=name)
    sfs = etree.SubElement(bc, "SourceFileSet", language="C99")
    for f in sources:
        etree.SubElement(sfs, "SourceFile", name=f)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def stage(name, fmi: int, root: Path, defn=None) -> Path:
    """Write the unzipped FMU (without binary) into ``root``; returns root."""
    defn = defn or load(name)
    files = source_files(name, fmi)
    token = _token(name, fmi, defn, files)
    src = root / "sources"
    src.mkdir(parents=True, exist_ok=True)
    for fname, path in files:
        shutil.copyfile(path, src / fname)
    (src / "model_vars.h").write_text(model_vars_h(name, defn, fmi, token, defn.states))
    csrc = c_sources(name, fmi)
    if fmi == 3:
        (src / "buildDescription.xml").write_bytes(build_description(name, csrc))
    (root / "modelDescription.xml").write_bytes(model_description(name, defn, fmi, token, defn.states, csrc))
    if defn.lsbus:
        (root / "terminalsAndIcons").mkdir(exist_ok=True)
        (root / "terminalsAndIcons" / "terminalsAndIcons.xml").write_bytes(terminals_and_icons(defn))
        extra = root / LSBUS_EXTRA
        extra.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(model_dir(name) / _catalog.LSBUS_MANIFEST, extra / "fmi-ls-manifest.xml")
        shutil.copyfile(PROJECT_DBC, extra / PROJECT_DBC.name)
    return root


def compile_binary(root: Path, name: str, fmi: int, cc: str | None = None, extra_flags=(), out: Path | None = None,
                   platform: str | None = None):
    """Compile sources/ into binaries/<folder>/<name><ext> for ``platform`` (a key of
    ``platforms.PLATFORMS``; default the host's, with ``cc`` or $CC). The binary must export
    exactly the FMI functions of the standard header; returns its path."""
    from . import platforms as _pl

    plat = _pl.PLATFORMS[platform or _pl.host_key() or "linux64"]
    argv = shlex.split(cc) if cc else plat.compiler()
    if not argv:
        raise RuntimeError(f"no toolchain for {plat.key} (install {plat.debian})")
    out = Path(out) if out else root / "binaries" / plat.folder(fmi) / f"{name}{plat.ext}"
    out.parent.mkdir(parents=True, exist_ok=True)
    src = root / "sources"
    # relative source names from inside sources/: no build path ends up in the binary
    cmd = [*argv, *plat.flags, *extra_flags, "-shared", "-I.", "-o", str(out.resolve()),
           *c_sources(name, fmi), *plat.ldflags, "-lm"]
    if plat.ext == ".dylib":  # not the build path
        cmd[-1:-1] = [f"-Wl,-install_name,@rpath/{name}.dylib"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=src)
    if r.returncode != 0 or r.stderr.strip():
        msg = f"compiling native FMU {name} (FMI {fmi}) for {plat.key} failed" if r.returncode else \
            f"compiling native FMU {name} (FMI {fmi}) for {plat.key} gave warnings"
        raise RuntimeError(f"{msg}:\n{' '.join(cmd)}\n{r.stderr}")
    if plat.ext == ".dylib" or shutil.which("objdump"):
        got, want = _pl.exported_symbols(out) - _pl.MACHO_IMAGE_SYMBOLS, _pl.fmi_functions(fmi)
        if got != want:
            raise RuntimeError(f"native FMU {name} (FMI {fmi}) for {plat.key} exports "
                               f"{sorted(got - want)} extra, {sorted(want - got)} missing")
    return out


ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _zip(root: Path, fmu: Path):
    """Zip ``root`` reproducibly: sorted entries, fixed timestamps and permissions, deflate level 9."""
    fmu.parent.mkdir(parents=True, exist_ok=True)
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for p in sorted(root.rglob("*"), key=lambda q: q.relative_to(root).as_posix()):
            if p.is_file():
                info = zipfile.ZipInfo(p.relative_to(root).as_posix(), ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                info.create_system = 3
                zf.writestr(info, p.read_bytes(), compresslevel=9)
    os.replace(tmp, fmu)


def _stamp_of(name, fmi, cc, defn=None, plats=()) -> str:
    """Hash of everything an FMU is made from: definition and sources (the token), the
    generators (this module, platforms.py, wmr_fmu/fmi/xml.py), compilers, their versions and flags."""
    from wmr_fmu.fmi import xml as _xml

    from . import platforms as _pl

    defn = defn or load(name)
    h = hashlib.sha256(_token(name, fmi, defn, source_files(name, fmi)).encode())
    if defn.lsbus:
        h.update((model_dir(name) / _catalog.LSBUS_MANIFEST).read_bytes() + PROJECT_DBC.read_bytes())
    for p in (Path(__file__), Path(_pl.__file__), Path(_xml.__file__)):
        h.update(p.read_bytes())
    h.update(repr((cc or os.environ.get("CC", "cc"), CFLAGS)).encode())
    for k in sorted(plats):
        h.update(repr((k, _compiler_version(k))).encode())
    return h.hexdigest()


_versions: dict = {}


def _compiler_version(key) -> str:
    from . import platforms as _pl

    if key not in _versions:
        _versions[key] = _pl.PLATFORMS[key].compiler_version()
    return _versions[key]


def _platform_keys(platforms) -> list[str]:
    from . import platforms as _pl

    return [p.key for p in _pl.resolve(platforms)]


def build_one(name, fmi: int, out: Path | None = None, cc=None, force=False, defn=None, platforms=None) -> Path:
    """Build one FMU with a binary per platform (``platforms``: keys or a comma list, default every
    one with a toolchain here) unless ``out/.<name>.sha256`` says the same inputs already made it."""
    from . import platforms as _pl

    keys = _platform_keys(platforms)
    out = Path(out) if out else DIST / f"fmi{fmi}"
    out.mkdir(parents=True, exist_ok=True)
    fmu = out / f"{name}.fmu"
    stamp = out / f".{name}.sha256"
    defn = defn or load(name)
    key = _stamp_of(name, fmi, cc, defn, keys)
    if not force and fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == key:
        return fmu
    with tempfile.TemporaryDirectory(prefix=f"wmr_native_{name}_") as d:
        root = stage(name, fmi, Path(d), defn)
        darwin = []
        for k in keys:
            plat = _pl.PLATFORMS[k]
            if fmi == 2 and plat.fmi2 == "darwin64":  # one universal darwin64 binary, slices built aside
                darwin.append(compile_binary(root, name, fmi, platform=k,
                                             out=Path(d) / "darwin" / k / f"{name}.dylib"))
            else:
                compile_binary(root, name, fmi, cc=cc if k == _pl.host_key() else None, platform=k)
        if darwin:
            (root / "binaries" / "darwin64").mkdir(parents=True)
            _pl.lipo(darwin, root / "binaries" / "darwin64" / f"{name}.dylib")
            shutil.rmtree(Path(d) / "darwin")
        _zip(root, fmu)
    stamp.write_text(key + "\n")
    return fmu


def build_native(names=None, fmi=(2, 3), out=None, cc=None, force=False, platforms=None):
    """Build the native FMUs ``names`` (default: all) for the FMI versions ``fmi``, each with a
    binary for every platform of ``platforms`` (keys or a comma list; default: every platform
    whose toolchain is here, see ``wmr_fmu.native.platforms``).

    ``out`` is the folder that receives ``fmi2/`` and ``fmi3/`` (default
    ``fmus/dist/native``); an FMU whose inputs did not change is kept (``force``
    rebuilds). Returns the paths of the .fmu files.
    """
    avail = native_names()
    ls = lsbus_names()
    names = list(names) if names else avail
    unknown = [n for n in names if n not in avail and n not in ls]
    if unknown:
        raise ValueError(f"no native implementation for {', '.join(unknown)}; native FMUs: {', '.join(avail)}")
    versions = (fmi,) if isinstance(fmi, int) else tuple(fmi)
    for v in versions:
        if v not in (2, 3):
            raise ValueError(f"fmi must be 2 or 3, got {v!r}")
    if versions == (2,):  # an LS-BUS FMU asked for FMI 2 alone; with both versions it gets FMI 3
        for n in names:
            if n in ls:
                load(n).refuse_lsbus("FMI 2")
    keys = _platform_keys(platforms)
    for k in keys:
        _compiler_version(k)  # once, before the threads
    base = Path(out) if out else DIST
    defs = {n: load(n) for n in names}  # imports stay in this thread
    jobs = [(n, v) for n in names for v in versions if not (v == 2 and n in ls)]
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as ex:  # gcc runs in subprocesses
        return list(ex.map(lambda job: build_one(job[0], job[1], base / f"fmi{job[1]}", cc=cc,
                                                    force=force, defn=defs[job[0]], platforms=keys),
                               jobs))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu build --backend native", description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="FMUs to build (default: every native one)")
    p.add_argument("--fmi", choices=("2", "3"), help="FMI version (default: both)")
    p.add_argument("--out", help="output folder for fmi2/ and fmi3/ (default fmus/dist/native)")
    p.add_argument("--force", action="store_true", help="rebuild even if nothing changed")
    p.add_argument("--platforms", help="comma list of linux64, win64, linux-aarch64, darwin64, darwin-aarch64 "
                                       "(default: every platform whose toolchain is installed)")
    a = p.parse_args(argv)
    try:
        paths = build_native(a.names, (int(a.fmi),) if a.fmi else (2, 3), a.out, force=a.force,
                             platforms=a.platforms)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        print(f"wmr-fmu build --backend native: {e}", file=sys.stderr)
        return 2 if isinstance(e, ValueError) else 1
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
