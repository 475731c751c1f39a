"""The status shim in the pythonfmu/pythonfmu3 FMUs (wmr_fmu/fmi/shim): what the FMU carries,
that the shim exports the FMI functions of the library it wraps, its cache, the forwarders
generated from the FMI headers, and the build without a C compiler."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.build import build
from wmr_fmu.fmi import package, shim
from wmr_fmu.fmi.host import Instance
from wmr_fmu.fmi.shim import forward

HAS_SHIM = shim.fingerprint(2) != "no shim"
needs_shim = pytest.mark.skipif(not HAS_SHIM, reason="no C compiler: no status shim")
WINDOWS = {2: ("win64", "pythonfmu-export.dll"), 3: ("x86_64-windows", "pythonfmu-export.dll")}


def _nm_functions(path: Path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split()[1:2] == ["T"]}


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_linux_binary_is_the_shim_with_pythonfmus_library_beside_it(built_fmus, fmi):
    z = zipfile.ZipFile(built_fmus["DiffDrive", fmi])
    linux = f"binaries/{shim.PLATFORM[fmi]}/"
    assert sorted(n for n in z.namelist() if n.startswith(linux)) == [linux + "DiffDrive.so", linux + shim.INNER_NAME]
    assert z.read(linux + shim.INNER_NAME) == package.inner_library(fmi).read_bytes()
    assert z.read(linux + "DiffDrive.so") == package.shim_library(fmi).read_bytes()
    # the Windows binary is the win64 shim, with pythonfmu's DLL beside it (where mingw-w64 is installed)
    from wmr_fmu.fmi.shim import win64
    folder, dll = WINDOWS[fmi]
    theirs = (package.inner_library(fmi).parents[1] / folder / dll).read_bytes()
    if shutil.which(win64.CC) is None:
        assert z.read(f"binaries/{folder}/DiffDrive.dll") == theirs
    else:
        assert z.read(f"binaries/{folder}/{win64.INNER_NAME}") == theirs
        assert z.read(f"binaries/{folder}/DiffDrive.dll") == win64.library(fmi).read_bytes()
        fmi_fns = {f for f in win64.pe_exports(win64.inner_library(fmi)) if f.startswith(f"fmi{fmi}")}
        assert win64.pe_exports(win64.library(fmi)) == fmi_fns  # exactly the FMI functions it wraps


@needs_shim
@pytest.mark.skipif(shutil.which("nm") is None, reason="nm (binutils) is needed")
@pytest.mark.parametrize("fmi", (2, 3))
def test_shim_exports_the_fmi_functions_of_the_library_it_wraps(fmi, tmp_path):
    inner = {f for f in _nm_functions(package.inner_library(fmi)) if f.startswith(f"fmi{fmi}")}
    mine = _nm_functions(package.shim_library(fmi))
    assert len(inner) == {2: 34, 3: 75}[fmi]           # pythonfmu 0.7 / pythonfmu3 0.3.4, measured
    assert mine == inner                                # the FMI functions, nothing else
    # the build's own ELF reader (which picks the functions to forward) agrees with nm
    assert {f for f in forward.exported_functions(package.inner_library(fmi)) if f.startswith(f"fmi{fmi}")} == inner


@pytest.mark.parametrize("fmi", (2, 3))
def test_forwarders_cover_every_function_the_standard_header_declares(fmi):
    """The typedefs forward.py parses are the functions fmi<N>Functions.h declares for export."""
    text = (forward.INCLUDE / f"fmi{fmi}Functions.h").read_text()
    declared = set(re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+)\s*;", text))
    parsed = forward.functions(fmi)
    assert {f.name for f in parsed} == declared
    assert len(parsed) == {2: 44, 3: 75}[fmi]
    assert all(f.instance_first for f in parsed if f.name not in forward.HANDWRITTEN[fmi])
    src = forward.generate(fmi)
    assert src.count("SHIM_CALL(") == len(parsed) - len(forward.HANDWRITTEN[fmi])


def test_parameter_declarations_get_names_also_where_the_header_has_none():
    assert forward._param("fmi2Byte[]", 2) == "fmi2Byte a2[]"
    assert forward._param("const fmi2Byte serializedState[]", 1) == "const fmi2Byte a1[]"
    assert forward._param("fmi2FMUstate* FMUstate", 1) == "fmi2FMUstate* a1"
    assert forward._param("const fmi3ValueReference valueReferences[]", 1) == "const fmi3ValueReference a1[]"
    assert forward._param("fmi3Instance instance", 0) == "fmi3Instance a0"


@needs_shim
def test_shim_is_compiled_once_per_source_and_library(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    first = package.shim_library(2)
    assert first.is_relative_to(tmp_path / "wmr-fmu" / "shim")
    stamp = first.stat().st_mtime_ns
    assert package.shim_library(2) == first and first.stat().st_mtime_ns == stamp
    monkeypatch.setattr(shim, "source_digest", lambda fmi: "edited source")
    second = package.shim_library(2)
    assert second != first and second.exists()


def test_without_a_c_compiler_the_fmu_keeps_pythonfmus_binary_and_fatal(tmp_path, monkeypatch):
    d = catalog.get("DiffDrive")
    hashes = {v: package.source_hash(d, v) for v in (2, 3)}
    monkeypatch.setattr(shim, "compiler", lambda: None)
    monkeypatch.setattr(shim, "_warned", False)
    no_shim = {v: package.source_hash(d, v) for v in (2, 3)}
    assert all(no_shim[v] != hashes[v] for v in (2, 3)) or not HAS_SHIM   # installing a compiler rebuilds
    with pytest.warns(RuntimeWarning, match="no C compiler found.*without the status shim.*Fatal") as rec:
        paths = build(["DiffDrive"], out=tmp_path)
    assert len([w for w in rec if "status shim" in str(w.message)]) == 1
    for fmi, p in zip((2, 3), paths):
        z = zipfile.ZipFile(p)
        linux = f"binaries/{shim.PLATFORM[fmi]}/"
        assert sorted(n for n in z.namelist() if n.startswith(linux)) == [linux + "DiffDrive.so"]
        assert z.read(linux + "DiffDrive.so") == package.inner_library(fmi).read_bytes()
        i = Instance(p)
        try:
            with pytest.raises(FMICallException) as e:
                i.initialize({"r": -1.0})
            assert e.value.status == 4
            assert (3, "DiffDrive: r must be > 0, got -1.0") in i.messages
        finally:
            i.close(terminate=False)
