"""Native FMUs for win64, aarch64 Linux and macOS (issue 17), checked from the archives themselves.

Windows binaries run in the C host cross-compiled with mingw under wine64, aarch64 ones in the
host cross-compiled with aarch64-linux-gnu-gcc under qemu-aarch64-static: one process start per
platform replays every FMU's committed vectors (FMI 2 and 3), compared to 1e-12 like the Linux
build in test_native.py. macOS binaries cannot run here: their Mach-O headers and export tables
are read from the file (cross-checked with llvm-objdump where installed).
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.validation import validate_fmu

from wmr_fmu import user_cache
from wmr_fmu.native import build, host, platforms, vectors
from wmr_fmu.native.replay import rel_error, split_cases

NAMES = build.native_names()
ALL = list(platforms.PLATFORMS)
RTOL = 1e-12
FMI3_DIRS = {p.fmi3 for p in platforms.PLATFORMS.values()}
FMI2_DIRS = {p.fmi2 for p in platforms.PLATFORMS.values()}
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll"}   # part of every Windows; nothing from mingw


@pytest.fixture(scope="session")
def fmus():
    """Every native FMU, FMI 2 and 3, built for every platform (the shipped build in fmus/dist/native)."""
    missing = [f"{k} ({platforms.PLATFORMS[k].debian})" for k in ALL if not platforms.PLATFORMS[k].compiler()]
    if missing:
        pytest.skip(f"toolchains missing (.ci/run installs them): {', '.join(missing)}")
    paths = build.build_native(NAMES, (2, 3), platforms=ALL)
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


@pytest.fixture(scope="session")
def unzipped(fmus, tmp_path_factory):
    root = tmp_path_factory.mktemp("platform_fmus")
    return {key: Path(extract(str(p), str(root / f"{key[0]}_fmi{key[1]}"))) for key, p in fmus.items()}


@pytest.fixture(scope="session")
def wine_env():
    """Environment for wine runs: the project's own prefix, its server started once and kept for the session."""
    prefix, extra = host.runner("win64")
    if prefix is None:
        pytest.skip(extra)
    env = {**extra, "WINEPREFIX": str(user_cache() / "wine")}
    Path(env["WINEPREFIX"]).mkdir(parents=True, exist_ok=True)
    server = shutil.which("wineserver") or next(
        (s for s in ("/usr/lib/wine/wineserver64", "/usr/lib/wine/wineserver") if os.path.isfile(s)), None)
    full = {**os.environ, **env}
    if server:
        # persistent (300 s after the last client): later wine starts skip the server start-up
        subprocess.run([server, "-p300"], env=full, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=60)
    # the first start of a new prefix sets it up (seconds); the services it starts inherit the
    # output handles, so files, not pipes
    with tempfile.TemporaryFile() as err:
        try:
            r = subprocess.run([*prefix, "cmd", "/c", "exit", "0"], env=full, stdin=subprocess.DEVNULL,
                               stdout=subprocess.DEVNULL, stderr=err, timeout=300)
        except subprocess.TimeoutExpired:
            pytest.skip("wine64 did not start within 300 s")
        err.seek(0)
        if r.returncode != 0:
            pytest.skip(f"wine64 cannot start here (status {r.returncode}): {err.read().decode(errors='replace')[-300:]}")
    yield env
    if server:
        subprocess.run([server, "-k"], env=full, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=60)


@pytest.fixture(scope="session")
def hosts(tmp_path_factory):
    d = tmp_path_factory.mktemp("hosts")
    return {k: host.build_host(d, platform=k) for k in ("linux64", "win64", "linux-aarch64")}


def _reference(name, fmi=3):
    from wmr_fmu.native.replay import reference_value

    header, rows = vectors.read(name)
    defn = build.load(name)
    outs = defn.outputs
    return rows, {c: np.array([[reference_value(fmi, v, r) for v in outs] for r in rs], dtype=float)
                  for c, rs in split_cases(rows).items()}


def _replay_all(platform, unzipped, exe, env=None):
    lines, jobs = [], []
    for (name, fmi), u in sorted(unzipped.items()):
        rows, _ = _reference(name)
        ls, cases = host.replay_script(u, platform, build.load(name), rows)
        lines += ls
        jobs.append(((name, fmi), cases))
    return host.parse_replay(host.run_script(exe, platform, lines, timeout=900, env=env), jobs)


@pytest.fixture(scope="session")
def win64_results(unzipped, hosts, wine_env):
    return _replay_all("win64", unzipped, hosts["win64"], wine_env)


@pytest.fixture(scope="session")
def aarch64_results(unzipped, hosts):
    prefix, reason = host.runner("linux-aarch64")
    if prefix is None:
        pytest.skip(reason)
    return _replay_all("linux-aarch64", unzipped, hosts["linux-aarch64"])


def _check_vectors(results, name, fmi):
    _, refs = _reference(name, fmi)
    got = results[name, fmi]
    assert set(got) == set(refs) and len(refs) >= 2
    for case, ref in refs.items():
        out, notes = got[case]
        assert notes == [], f"{name} fmi{fmi} case {case}: {notes[:3]}"
        assert out.shape == ref.shape and ref.shape[0] > 10
        assert np.all(np.isfinite(out))
        err = rel_error(ref, out)
        assert err <= RTOL, f"{name} fmi{fmi} case {case}: {err:.3g}"


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_win64_binary_under_wine_reproduces_vectors(win64_results, name, fmi):
    _check_vectors(win64_results, name, fmi)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_aarch64_binary_under_qemu_reproduces_vectors(aarch64_results, name, fmi):
    _check_vectors(aarch64_results, name, fmi)


def _error_script(platform, u, name, fmi):
    """A non-finite parameter at initialisation, then (fresh instance) a non-finite input at a step."""
    md = read_model_description(str(u))
    by = {v.name: v for v in md.modelVariables}
    defn = build.load(name)
    token = md.guid if fmi == 2 else md.instantiationToken
    lines = [f"load {fmi} {host.host_path(u, platform)} {name} {token}"]
    real_params = [p.name for p in defn.parameters if p.type == "Real"]
    real_inputs = [v.name for v in defn.inputs if v.type == "Real"]
    if real_params:
        lines += ["inst", "init 0.0", f"set r{by[real_params[0]].valueReference}=nan", "exit", "free"]
    if real_inputs:
        lines += ["inst", "init 0.0", "exit", f"set r{by[real_inputs[0]].valueReference}=inf", "step 0.0 0.1", "free"]
    return lines


def test_win64_error_statuses_and_messages_are_linuxs(unzipped, hosts, wine_env):
    """Same script, same status lines and log messages from the win64 (wine) and linux64 binaries."""
    per = {}
    for plat, env in (("linux64", None), ("win64", wine_env)):
        lines = []
        for (name, fmi), u in sorted(unzipped.items()):
            lines += _error_script(plat, u, name, fmi)
        per[plat] = host.run_script(hosts[plat], plat, lines, env=env)
    lin, win = per["linux64"], per["win64"]
    errors = [ln for ln in lin if ln.startswith("S ") and ln.endswith(" 3")]
    assert len(errors) >= len(NAMES), "every FMU refuses a non-finite parameter or input with Error (3)"
    assert any("must be finite, got nan" in ln for ln in lin)
    assert any("must be finite, got inf" in ln for ln in lin)
    assert win == lin


@pytest.mark.parametrize("fmi", [2, 3])
def test_archives_list_every_platform_and_validate(fmus, fmi):
    want = FMI3_DIRS if fmi == 3 else FMI2_DIRS
    for name in NAMES:
        with zipfile.ZipFile(fmus[name, fmi]) as zf:
            bins = {Path(n).parent.name for n in zf.namelist() if n.startswith("binaries/")}
            src = {n for n in zf.namelist() if n.startswith("sources/")}
        assert bins == want, name
        assert src, name
        assert validate_fmu(str(fmus[name, fmi])) == [], name


@pytest.mark.parametrize("fmi", [2, 3])
def test_windows_binaries_export_exactly_fmi_and_need_no_mingw_dll(unzipped, fmi):
    want = platforms.fmi_functions(fmi)
    assert len(want) == (44 if fmi == 2 else 75)
    for name in NAMES:
        dll = unzipped[name, fmi] / "binaries" / platforms.PLATFORMS["win64"].folder(fmi) / f"{name}.dll"
        text = subprocess.run([platforms.pe_objdump(), "-p", str(dll)], capture_output=True, text=True,
                              check=True).stdout
        assert "pei-x86-64" in text
        assert platforms.exported_symbols(dll) == want, name
        imports = {d.lower() for d in platforms.pe_imports(dll)}
        assert imports <= SYSTEM_DLLS, f"{name}: needs {imports - SYSTEM_DLLS}"


@pytest.mark.parametrize("fmi", [2, 3])
def test_aarch64_binaries_are_aarch64_elf_exporting_exactly_fmi(unzipped, fmi):
    for name in NAMES:
        so = unzipped[name, fmi] / "binaries" / "aarch64-linux" / f"{name}.so"
        head = so.read_bytes()[:20]
        assert head[:4] == b"\x7fELF" and struct.unpack_from("<H", head, 18)[0] == 183  # EM_AARCH64
        assert platforms.exported_symbols(so) == platforms.fmi_functions(fmi), name


def _llvm_exports(path, arch):
    tool = shutil.which("llvm-objdump")
    if not tool:
        return None
    r = subprocess.run([tool, "--macho", "--exports-trie", f"--arch={'arm64' if arch == 'aarch64' else arch}",
                        str(path)], capture_output=True, text=True, check=True)
    return {ln.split()[-1].removeprefix("_") for ln in r.stdout.splitlines() if ln.startswith("0x")}


@pytest.mark.parametrize("fmi", [2, 3])
def test_macos_binaries_are_mach_o_of_the_right_arch_exporting_exactly_fmi(unzipped, fmi):
    want = platforms.fmi_functions(fmi)
    slots = {"darwin64": ["x86_64", "aarch64"]} if fmi == 2 else {"x86_64-darwin": ["x86_64"],
                                                                  "aarch64-darwin": ["aarch64"]}
    for name in NAMES:
        for folder, arches in slots.items():
            lib = unzipped[name, fmi] / "binaries" / folder / f"{name}.dylib"
            assert platforms.macho_arches(lib) == arches, (name, folder)
            for arch in arches:
                got = platforms.exported_symbols(lib, arch)
                assert got - platforms.MACHO_IMAGE_SYMBOLS == want, (name, folder, arch)
                llvm = _llvm_exports(lib, arch)
                if llvm is not None:
                    assert llvm == got, (name, folder, arch)


def test_two_builds_are_byte_identical(fmus, tmp_path):
    """A fresh build in another folder gives the bytes of the shipped one; the GUID is a content hash."""
    for name in ("DiffDrive",):
        for fmi in (2, 3):
            again = build.build_one(name, fmi, tmp_path / f"fmi{fmi}", force=True, platforms=ALL)
            assert again.read_bytes() == fmus[name, fmi].read_bytes(), (name, fmi)
            with zipfile.ZipFile(again) as zf:
                assert {i.date_time for i in zf.infolist()} == {build.ZIP_TIME}
                assert [i.filename for i in zf.infolist()] == sorted(i.filename for i in zf.infolist())
    md2 = read_model_description(str(fmus["DiffDrive", 2]))
    defn = build.load("DiffDrive")
    assert md2.guid == build._token("DiffDrive", 2, defn, build.source_files("DiffDrive", 2))


def test_cli_builds_the_platforms_asked_for(tmp_path, capsys):
    from wmr_fmu.apps.build import main

    if not platforms.PLATFORMS["win64"].compiler():
        pytest.skip("mingw-w64 missing (Debian gcc-mingw-w64-x86-64)")
    assert main(["DiffDrive", "--backend", "native", "--fmi", "3", "--platforms", "linux64,win64",
                 "--out", str(tmp_path)]) == 0
    with zipfile.ZipFile(tmp_path / "fmi3" / "DiffDrive.fmu") as zf:
        assert {Path(n).parent.name for n in zf.namelist() if n.startswith("binaries/")} == \
            {"x86_64-linux", "x86_64-windows"}
    assert main(["DiffDrive", "--backend", "native", "--platforms", "win32", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown platform 'win32'" in err[0]


# --- the pythonfmu FMUs' status shim for win64 ---------------------------------------------------

# A stand-in for pythonfmu's export library: a refused value is logged as the wmr-fmu slaves log it
# (Error, logStatusError) followed by pythonfmu's Fatal; doStep fails Fatal without a refusal.
FAKE_INNER = {2: r'''
#include "fmi2Functions.h"
static fmi2CallbackFunctions cb; static int inst = 1;
FMI2_Export fmi2Component fmi2Instantiate(fmi2String n, fmi2Type t, fmi2String g, fmi2String r,
    const fmi2CallbackFunctions *f, fmi2Boolean v, fmi2Boolean l) { (void)n; (void)t; (void)g; (void)r; (void)v; (void)l; cb = *f; return &inst; }
FMI2_Export void fmi2FreeInstance(fmi2Component c) { (void)c; }
FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real d, fmi2Boolean e, fmi2Real f) { (void)c; (void)a; (void)b; (void)d; (void)e; (void)f; return fmi2OK; }
FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) { size_t k; (void)c; for (k = 0; k < n; k++) v[k] = 0.5 * vr[k]; return fmi2OK; }
FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)v;
    cb.logger(cb.componentEnvironment, "fake", fmi2Error, "logStatusError", "parameter r must be positive, got -1");
    cb.logger(cb.componentEnvironment, "fake", fmi2Fatal, "logStatusFatal", "Fatal py exception encountered");
    return fmi2Fatal; }
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean b) {
    (void)c; (void)t; (void)h; (void)b;
    cb.logger(cb.componentEnvironment, "fake", fmi2Fatal, "logStatusFatal", "unexpected exception");
    return fmi2Fatal; }
''', 3: r'''
#include "fmi3Functions.h"
static fmi3LogMessageCallback logm; static fmi3InstanceEnvironment env; static int inst = 1;
FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(fmi3String n, fmi3String t, fmi3String r, fmi3Boolean v,
    fmi3Boolean l, fmi3Boolean e, fmi3Boolean a, const fmi3ValueReference q[], size_t nq, fmi3InstanceEnvironment ie,
    fmi3LogMessageCallback lm, fmi3IntermediateUpdateCallback iu) {
    (void)n; (void)t; (void)r; (void)v; (void)l; (void)e; (void)a; (void)q; (void)nq; (void)iu; env = ie; logm = lm; return &inst; }
FMI3_Export void fmi3FreeInstance(fmi3Instance c) { (void)c; }
FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean a, fmi3Float64 b, fmi3Float64 d, fmi3Boolean e, fmi3Float64 f) { (void)c; (void)a; (void)b; (void)d; (void)e; (void)f; return fmi3OK; }
FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { (void)c; return fmi3OK; }
FMI3_Export fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) { size_t k; (void)c; (void)nv; for (k = 0; k < n; k++) v[k] = 0.5 * vr[k]; return fmi3OK; }
FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    (void)c; (void)vr; (void)n; (void)v; (void)nv;
    logm(env, fmi3Error, "logStatusError", "parameter r must be positive, got -1");
    logm(env, fmi3Fatal, "logStatusFatal", "Fatal py exception encountered");
    return fmi3Fatal; }
FMI3_Export fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean b, fmi3Boolean *e,
    fmi3Boolean *x, fmi3Boolean *y, fmi3Float64 *z) {
    (void)c; (void)t; (void)h; (void)b; (void)e; (void)x; (void)y; (void)z;
    logm(env, fmi3Fatal, "logStatusFatal", "unexpected exception");
    return fmi3Fatal; }
'''}

SHIM_SCRIPT = ["inst", "init 0.0", "set r1=-1.0", "exit", "get r4", "step 0.0 0.1", "free"]


def _shim_fmu(root, fmi, platform):
    """An extracted-FMU folder with the shim as binary <id> and the stand-in as pythonfmu's library."""
    from wmr_fmu.fmi import shim as linux_shim
    from wmr_fmu.fmi.shim import win64

    plat = platforms.PLATFORMS[platform]
    folder = root / "binaries" / plat.folder(fmi)
    folder.mkdir(parents=True)
    (root / "resources").mkdir()
    (root / "fake.c").write_text(FAKE_INNER[fmi])
    inner = folder / (win64.INNER_NAME if platform == "win64" else linux_shim.INNER_NAME)
    # same bytes every run (relative source, no timestamp): the shim cache keyed by them is reused
    subprocess.run([*plat.compiler(), *plat.flags, "-Werror", "-shared", *plat.ldflags, f"-I{build.INCLUDE}",
                    "-o", str(inner), "fake.c"], check=True, capture_output=True, cwd=root)
    shim = win64.library(fmi, inner) if platform == "win64" else linux_shim.library(fmi, inner)
    if shim is None:
        pytest.skip(f"no status shim for {platform}")
    shutil.copyfile(shim, folder / f"Fake{plat.ext}")
    return [f"load {fmi} {host.host_path(root, platform)} Fake tok", *SHIM_SCRIPT]


@pytest.mark.parametrize("fmi", [2, 3])
def test_win64_shim_turns_a_refusal_into_error_as_on_linux(hosts, wine_env, tmp_path, fmi):
    """The cross-compiled shim under wine: a refusal is Error (its Fatal follow-up dropped), any other
    Fatal stays Fatal, values pass through; line for line what the Linux shim gives."""
    got = {}
    for plat, env in (("linux64", None), ("win64", wine_env)):
        got[plat] = host.run_script(hosts[plat], plat, _shim_fmu(tmp_path / plat, fmi, plat), env=env)
    fn = "fmi2" if fmi == 2 else "fmi3"
    set_fn, get_fn = ("fmi2SetReal", "fmi2GetReal") if fmi == 2 else ("fmi3SetFloat64", "fmi3GetFloat64")
    assert got["linux64"] == ["M 3 parameter r must be positive, got -1", f"S {set_fn} 3", "G 2",
                              "M 4 unexpected exception", f"S {fn}DoStep 4"], get_fn
    assert got["win64"] == got["linux64"]


@pytest.mark.parametrize("fmi", [2, 3])
def test_win64_shim_exports_the_fmi_functions_of_pythonfmus_dll_and_needs_no_mingw_dll(fmi):
    from wmr_fmu.fmi.shim import win64

    lib = win64.library(fmi)
    if lib is None:
        pytest.skip("mingw-w64 missing (Debian gcc-mingw-w64-x86-64)")
    inner = win64.inner_library(fmi)
    want = platforms.exported_symbols(inner) & platforms.fmi_functions(fmi)   # objdump's reading
    assert len(want) >= (34 if fmi == 2 else 75)
    assert win64.pe_exports(lib) == want == platforms.exported_symbols(lib)
    assert {d.lower() for d in platforms.pe_imports(lib)} <= SYSTEM_DLLS


def test_win64_shim_without_python_fails_instantiate_with_a_message(hosts, wine_env, tmp_path):
    """pythonfmu's real DLL needs python3.dll: without a Windows Python the shim says so, no crash."""
    from wmr_fmu.fmi.shim import win64

    lib = win64.library(2)
    folder = tmp_path / "binaries" / "win64"
    folder.mkdir(parents=True)
    shutil.copyfile(win64.inner_library(2), folder / win64.INNER_NAME)
    shutil.copyfile(lib, folder / "Fake.dll")
    with pytest.raises(RuntimeError, match="instantiate returned NULL"):
        host.run_script(hosts["win64"], "win64", [f"load 2 {host.host_path(tmp_path, 'win64')} Fake tok", "inst"],
                        env=wine_env)
