"""Target platforms of the native FMUs: toolchains, binary folders, flags, detection, binary checks.

    PLATFORMS["win64"].compiler() -> ["x86_64-w64-mingw32-gcc"] | None
    available() -> [keys whose toolchain is on this machine]    (the host's first)
    resolve("linux64,win64") -> [Platform]                     (one-line error for a bad name)
    exported_symbols(path) -> {name}      FMI functions a binary exports (ELF, PE or Mach-O, from the file)
    pe_imports(path) -> [dll]             DLLs a Windows binary needs (``x86_64-w64-mingw32-objdump -p``)
    macho_arches(path) -> [arch]          architectures of a (possibly universal) Mach-O

Toolchains (Debian packages or PyPI): ``gcc`` for the host, ``gcc-aarch64-linux-gnu``,
``gcc-mingw-w64-x86-64`` and the ``ziglang`` wheel (``zig cc -target <arch>-macos``) for
macOS. FMI 2 has folder names for x86_64 only; the aarch64 Linux binary goes into the FMI 3
tuple folder ``aarch64-linux`` in FMI 2 too, and FMI 2 ``darwin64`` holds one universal
Mach-O with every macOS architecture built (as Apple Silicon tools load ``darwin64``).
"""

from __future__ import annotations

import importlib.util
import os
import platform as _platform
import re
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# no timestamps, no build paths: the same sources give the same bytes
_REPRO = ("-ffile-prefix-map=./=", "-fno-ident")


@dataclass(frozen=True)
class Platform:
    """One target: ``key`` as given to ``--platforms``, its FMI 2 folder and FMI 3 tuple."""
    key: str
    fmi2: str
    fmi3: str
    ext: str
    cc: tuple           # command; "{zig}" is the ziglang wheel's zig
    flags: tuple = ()
    ldflags: tuple = ()
    runner: str = ""    # how to run its binaries here: "" native, "wine", "qemu", "none"
    debian: str = ""    # package with the toolchain
    arch: str = ""

    def folder(self, fmi: int) -> str:
        return self.fmi2 if fmi == 2 else self.fmi3

    def compiler(self) -> list[str] | None:
        """The compiler argv, None when the toolchain is not installed."""
        if self.cc[0] == "{zig}":
            if importlib.util.find_spec("ziglang") is None:
                return None
            return [sys.executable, "-m", "ziglang", *self.cc[1:]]
        if self.key == host_key() and os.environ.get("CC"):
            argv = shlex.split(os.environ["CC"])
        else:
            argv = list(self.cc)
        return argv if shutil.which(argv[0]) else None

    def compiler_version(self) -> str:
        cc = self.compiler()
        if not cc:
            return "none"
        with tempfile.TemporaryDirectory(prefix="wmr_ccv_") as d:  # zig cc --version leaves an a.o behind
            r = subprocess.run([*cc, "--version"], capture_output=True, text=True, cwd=d)
        return (r.stdout or r.stderr).strip()


_COMMON = ("-O2", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden", *_REPRO)
PLATFORMS = {p.key: p for p in (
    Platform("linux64", "linux64", "x86_64-linux", ".so", ("cc",), (*_COMMON, "-fPIC"),
             ("-Wl,--build-id=none",), "", "gcc", "x86_64"),
    Platform("win64", "win64", "x86_64-windows", ".dll", ("x86_64-w64-mingw32-gcc",), _COMMON,
             # libgcc and everything else static; msvcrt.dll (the C runtime) is part of Windows
             ("-static", "-static-libgcc", "-s", "-Wl,--no-insert-timestamp",
              "-Wl,--disable-auto-image-base"), "wine", "gcc-mingw-w64-x86-64",
             "x86_64"),
    Platform("linux-aarch64", "aarch64-linux", "aarch64-linux", ".so", ("aarch64-linux-gnu-gcc",),
             (*_COMMON, "-fPIC"), ("-Wl,--build-id=none",), "qemu", "gcc-aarch64-linux-gnu", "aarch64"),
    Platform("darwin64", "darwin64", "x86_64-darwin", ".dylib", ("{zig}", "cc", "-target", "x86_64-macos"),
             (*_COMMON, "-fPIC"), ("-s",), "none", "ziglang (PyPI)", "x86_64"),
    Platform("darwin-aarch64", "darwin64", "aarch64-darwin", ".dylib", ("{zig}", "cc", "-target", "aarch64-macos"),
             (*_COMMON, "-fPIC"), ("-s",), "none", "ziglang (PyPI)", "aarch64"),
)}


def host_key() -> str | None:
    """The key of the machine this runs on (None for one we do not build for)."""
    m = _platform.machine().lower()
    arch = "aarch64" if m in ("aarch64", "arm64") else "x86_64" if m in ("x86_64", "amd64") else m
    system = "win" if sys.platform.startswith("win") else "darwin" if sys.platform == "darwin" else \
        "linux" if sys.platform.startswith("linux") else sys.platform
    return {("linux", "x86_64"): "linux64", ("linux", "aarch64"): "linux-aarch64", ("win", "x86_64"): "win64",
            ("darwin", "x86_64"): "darwin64", ("darwin", "aarch64"): "darwin-aarch64"}.get((system, arch))


def available() -> list[str]:
    """Keys whose toolchain is present, the host's first (it is always built)."""
    host = host_key()
    keys = [host] if host else []
    return keys + [k for k, p in PLATFORMS.items() if k != host and p.compiler()]


def resolve(spec) -> list[Platform]:
    """``None`` (every available platform), a comma list or an iterable of keys -> Platforms.

    ValueError (one line) for an unknown key or one whose toolchain is missing."""
    if spec is None:
        keys = available()
    else:
        keys = [k.strip() for k in (spec.split(",") if isinstance(spec, str) else spec) if k.strip()]
    out = []
    for k in keys:
        if k not in PLATFORMS:
            raise ValueError(f"--platforms: unknown platform {k!r}; expected a comma list of {', '.join(PLATFORMS)}")
        p = PLATFORMS[k]
        if not p.compiler():
            raise ValueError(f"--platforms: no toolchain for {k} ({p.cc[0].replace('{zig}', 'zig')} "
                             f"missing; install {p.debian})")
        if p not in out:
            out.append(p)
    if not out:
        raise ValueError("--platforms: no platform given")
    return out


# --- reading binaries -----------------------------------------------------------------------------

def _elf_exports(path) -> set[str]:
    r = subprocess.run(["objdump", "-T", str(path)], capture_output=True, text=True, check=True)
    out = set()
    for line in r.stdout.splitlines():
        parts = line.split()
        # "addr g DF .text size Base name": defined, global
        if len(parts) >= 6 and parts[1] == "g" and "*UND*" not in line:
            out.add(parts[-1])
    return out


def pe_objdump() -> str:
    return shutil.which("x86_64-w64-mingw32-objdump") or "objdump"


def _pe_private(path) -> str:
    return subprocess.run([pe_objdump(), "-p", str(path)], capture_output=True, text=True, check=True).stdout


def _pe_exports(path) -> set[str]:
    text = _pe_private(path)
    m = re.search(r"\[Ordinal/Name Pointer\] Table\n(.*?)(?:\n\n|\Z)", text, re.S)
    return {line.split()[-1] for line in m.group(1).splitlines() if line.strip()} if m else set()


def pe_imports(path) -> list[str]:
    """The DLLs a PE binary imports, from ``objdump -p``."""
    return re.findall(r"DLL Name: (\S+)", _pe_private(path))


# the image-header markers the zig (lld) linker exports from every dylib (without the leading
# underscore of Mach-O names); not functions, nothing a host looks up
MACHO_IMAGE_SYMBOLS = frozenset({"_mh_dylib_header", "__dso_handle"})

_MACHO_CPU = {0x01000007: "x86_64", 0x0100000C: "aarch64"}


def _macho_slices(data: bytes):
    """[(arch, offset)] of a thin or universal Mach-O."""
    magic = struct.unpack_from(">I", data)[0]
    if magic == 0xCAFEBABE:
        n = struct.unpack_from(">I", data, 4)[0]
        return [(_MACHO_CPU.get(cpu, hex(cpu)), off) for cpu, _, off, _, _ in
                (struct.unpack_from(">5I", data, 8 + 20 * k) for k in range(n))]
    if struct.unpack_from("<I", data)[0] != 0xFEEDFACF:
        raise ValueError("not a 64-bit Mach-O file")
    return [(_MACHO_CPU.get(struct.unpack_from("<I", data, 4)[0], "?"), 0)]


def macho_arches(path) -> list[str]:
    return [a for a, _ in _macho_slices(Path(path).read_bytes())]


def _macho_exports_slice(data: bytes, base: int) -> set[str]:
    magic, cpu, _, ftype, ncmds, _, _ = struct.unpack_from("<7I", data, base)
    if magic != 0xFEEDFACF:
        raise ValueError("not a 64-bit Mach-O slice")
    off = base + 32
    out = set()
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<2I", data, off)
        if cmd == 0x2:  # LC_SYMTAB
            symoff, nsyms, stroff, _ = struct.unpack_from("<4I", data, off + 8)
            for k in range(nsyms):
                strx, ntype, nsect, _, _ = struct.unpack_from("<IBBHQ", data, base + symoff + 16 * k)
                # external, defined in a section, not a debugging entry
                if ntype & 0x01 and (ntype & 0x0E) == 0x0E and not ntype & 0xE0:
                    s = base + stroff + strx
                    name = data[s:data.index(b"\0", s)].decode()
                    out.add(name[1:] if name.startswith("_") else name)
        off += size
    return out


def exported_symbols(path, arch: str | None = None) -> set[str]:
    """Names a shared library exports, read from the file (ELF, PE via objdump; Mach-O here).
    For a universal Mach-O, the slice ``arch`` (each slice must export the same otherwise)."""
    data = Path(path).read_bytes()[:4]
    if data == b"\x7fELF":
        return _elf_exports(path)
    if data[:2] == b"MZ":
        return _pe_exports(path)
    full = Path(path).read_bytes()
    sets = {a: _macho_exports_slice(full, off) for a, off in _macho_slices(full)}
    if arch:
        return sets[arch]
    first = next(iter(sets.values()))
    if any(s != first for s in sets.values()):
        raise ValueError(f"{path}: the slices of the universal binary export different symbols")
    return first


def lipo(slices: list[Path], out: Path) -> Path:
    """A universal Mach-O of thin 64-bit ``slices`` (the fat header llvm-lipo writes; 16 KiB aligned)."""
    datas = [Path(s).read_bytes() for s in slices]
    if len(datas) == 1:
        out.write_bytes(datas[0])
        return out
    align = 14
    header = struct.pack(">2I", 0xCAFEBABE, len(datas))
    offset = 1 << align
    body = b""
    archs = b""
    for d in datas:
        cpu, sub = struct.unpack_from("<2I", d, 4)
        pad = (-offset - len(body)) % (1 << align)
        body += b"\0" * pad
        archs += struct.pack(">5I", cpu, sub, offset + len(body), len(d), align)
        body += d
    head = header + archs
    out.write_bytes(head + b"\0" * (offset - len(head)) + body)
    return out


def fmi_functions(fmi: int) -> set[str]:
    """Every function the standard header ``fmi<N>Functions.h`` declares (what a binary must export)."""
    from .build import INCLUDE

    text = (INCLUDE / f"fmi{fmi}Functions.h").read_text()
    return set(re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+)\s*;", text))


__all__ = ["PLATFORMS", "Platform", "available", "resolve", "host_key", "exported_symbols", "pe_imports",
           "macho_arches", "lipo", "fmi_functions", "MACHO_IMAGE_SYMBOLS"]
