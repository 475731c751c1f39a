"""Generate the shim's forwarding functions from the standard FMI headers.

Every ``typedef <ret> fmi<N><Name>TYPE(<params>);`` of ``fmi<N>FunctionTypes.h`` becomes
a slot in the table of the inner library's functions (``inner.<name>``, filled by
``shim_resolve``) and, when the inner library exports it (``exported_functions``) and it
is not written by hand in ``shim<N>.c`` (``HANDWRITTEN``), a forwarder with the header's
signature, so the shim exports the same FMI functions as the library it wraps::

    fmi3Status fmi3DoStep(fmi3Instance a0, fmi3Float64 a1, ...)
    { SHIM_CALL(fmi3DoStep, a0, (SHIM_INNER(a0), a1, ...)); }

``python -m wmr_fmu.fmi.shim.forward 3 [LIBRARY.so]`` prints the generated code.
"""

from __future__ import annotations

import re
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

INCLUDE = Path(__file__).resolve().parents[3] / "third_party" / "fmi"
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
INSTANCE = {2: "fmi2Component", 3: "fmi3Instance"}
HANDWRITTEN = {
    2: {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate", "fmi2FreeInstance",
        "fmi2SetDebugLogging"},
    3: {"fmi3GetVersion", "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
        "fmi3InstantiateScheduledExecution", "fmi3FreeInstance", "fmi3SetDebugLogging"},
}

_TYPEDEF = re.compile(r"typedef\s+([\w\s*]+?)\s*\b(fmi[23]\w+)TYPE\s*\(([^;]*?)\)\s*;", re.S)
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)


@dataclass(frozen=True)
class Function:
    name: str
    ret: str
    params: tuple[str, ...]      # declarations with the names a0, a1, ...
    instance_first: bool


def _param(text: str, i: int) -> str:
    """``const fmi2Byte serializedState[]`` -> ``const fmi2Byte a<i>[]`` (the name may be missing)."""
    text = " ".join(text.split())
    array = text.endswith("]")
    base = text[:text.rindex("[")].rstrip() if array else text
    tokens = re.findall(r"\w+|\*", base)
    kinds = [t for t in tokens if t not in ("const", "*")]
    if len(kinds) >= 2 and re.fullmatch(r"\w+", tokens[-1]):   # last token is the name
        base = base[:base.rindex(tokens[-1])].rstrip()
    return f"{base} a{i}{'[]' if array else ''}"


def functions(fmi: int, include: Path = INCLUDE) -> list[Function]:
    """The functions declared in ``fmi<N>FunctionTypes.h``, in header order."""
    src = _COMMENT.sub(" ", (include / f"fmi{fmi}FunctionTypes.h").read_text())
    out = []
    for ret, name, params in _TYPEDEF.findall(src):
        parts = [p for p in (s.strip() for s in params.split(",")) if p and p != "void"]
        decls = tuple(_param(p, i) for i, p in enumerate(parts))
        first = bool(parts) and parts[0].split()[0] == INSTANCE[fmi]
        out.append(Function(name, " ".join(ret.split()), decls, first))
    if not out:
        raise ValueError(f"no fmi{fmi}...TYPE typedefs found in {include / f'fmi{fmi}FunctionTypes.h'}")
    return out


def exported_functions(library: Path) -> set[str]:
    """Names of the functions an ELF64 little-endian shared library defines in its dynamic symbol table."""
    data = Path(library).read_bytes()
    try:
        symbols = list(_symbols(data, 11))                                       # SHT_DYNSYM
    except ValueError:
        raise ValueError(f"{library} is not a 64-bit little-endian ELF file") from None
    return {name for name, info, shndx, _, _ in symbols if shndx != 0 and info & 0xF == 2}  # defined STT_FUNC


PYSTATE_SYMBOL = "_ZN12_GLOBAL__N_17pyStateE"   # pythonfmu's static std::shared_ptr<PyState> pyState


def _sections(data: bytes):
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError("not a 64-bit little-endian ELF file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    return [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]


def _symbols(data: bytes, table: int):
    """(name, st_info, st_shndx, st_value, st_size) of the symbol tables of section type ``table``."""
    sections = _sections(data)
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != table:
            continue
        strtab = sections[link][4]
        for pos in range(offset, offset + size, entsize):
            st_name, st_info, _, st_shndx, st_value, st_size = struct.unpack_from("<IBBHQQ", data, pos)
            yield (data[strtab + st_name:data.index(b"\0", strtab + st_name)].decode(), st_info, st_shndx,
                   st_value, st_size)


def pystate_offset(library: Path) -> int:
    """Offset from the load base of pythonfmu's static ``pyState`` (a 16-byte shared_ptr) in the
    library's symbol table; 0 when the library has no such symbol (stripped or another version)."""
    for name, _, shndx, value, size in _symbols(Path(library).read_bytes(), 2):     # SHT_SYMTAB
        if name == PYSTATE_SYMBOL and shndx != 0 and size == 16:
            return value
    return 0


def generate(fmi: int, exported: set[str] | None = None, include: Path = INCLUDE,
             pystate: int = 0) -> str:
    """C source: the inner function table, ``shim_resolve`` and a forwarder for each function
    in ``exported`` (default: every function of the header)."""
    fns = functions(fmi, include)
    missing = HANDWRITTEN[fmi] - {f.name for f in fns}
    if missing:
        raise ValueError(f"handwritten functions {sorted(missing)} are not in the FMI {fmi} header")
    lines = [f"/* generated by wmr_fmu/fmi/shim/forward.py from fmi{fmi}FunctionTypes.h: do not edit */",
             f"static const unsigned long shim_pystate_offset = 0x{pystate:x}ul;", "static struct {"]
    lines += [f"    {f.name}TYPE *{f.name};" for f in fns]
    lines += ["} inner;", "", "static void shim_resolve(void)", "{"]
    lines += [f'    inner.{f.name} = ({f.name}TYPE *)dlsym(shim_lib, "{f.name}");' for f in fns]
    lines += ["}", ""]
    for f in fns:
        if f.name in HANDWRITTEN[fmi] or (exported is not None and f.name not in exported):
            continue
        if not f.instance_first or f.ret != f"fmi{fmi}Status":
            raise ValueError(f"{f.name}: not an instance function returning fmi{fmi}Status; "
                             f"add it to HANDWRITTEN and write it in shim{fmi}.c")
        args = ", ".join(["SHIM_INNER(a0)"] + [f"a{i}" for i in range(1, len(f.params))])
        lines += [f"SHIM_EXPORT {f.ret} {f.name}({', '.join(f.params)})",
                  f"{{ SHIM_CALL({f.name}, a0, ({args})); }}", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    fmi = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    lib = Path(sys.argv[2]) if len(sys.argv) > 2 else None
    sys.stdout.write(generate(fmi, exported_functions(lib) if lib else None,
                              pystate=pystate_offset(lib) if lib else 0))
