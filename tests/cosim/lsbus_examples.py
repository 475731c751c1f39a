"""Build the FMI-LS-BUS examples' CAN FMUs (modelica/fmi-ls-bus-examples) from the fetched mirrors.

The examples' ``PackFmu.py`` downloads the LS-BUS headers from GitHub; here it is patched to take
them (and the licence) from the fetched modelica/fmi-ls-bus mirror, then ``fmpy compile`` builds
the binary. Builds are cached by the two mirrors' commits under ``tmp/cache/lsbus_examples``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

MIRRORS = Path("/work/.mirror")
EXAMPLES = MIRRORS / "modelica+fmi-ls-bus-examples" / "repo"
LS_BUS = MIRRORS / "modelica+fmi-ls-bus" / "repo"
FMUS = {"can-node-triggered-output": "DemoCanNodeTriggeredOutput",
        "can-bus-simulation": "DemoCanBusSimulation"}
HEADERS = ["fmi3LsBus.h", "fmi3LsBusCan.h", "fmi3LsBusUtil.h", "fmi3LsBusUtilCan.h"]

_DOWNLOAD = ("            with urllib.request.urlopen(f'https://raw.githubusercontent.com/{LS_BUS_REPO}/"
             "{LS_BUS_REV}/headers/{ls_bus_header}') as f:\n"
             "                fmu.writestr(f'sources/{ls_bus_header}', f.read())")
_LOCAL = ("            fmu.write(Path(os.environ['LS_BUS_HEADERS']) / ls_bus_header, "
          "f'sources/{ls_bus_header}')")
_LICENSE = "fmu.write(root_dir / 'LICENSE.txt', 'documentation/licenses/LICENSE.txt')"
_LICENSE_LOCAL = "fmu.write(Path(os.environ['LS_BUS_HEADERS']) / 'LICENSE.txt', 'documentation/licenses/LICENSE.txt')"


def _git(repo: Path, *args: str) -> bytes:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True).stdout


def compiler() -> str | None:
    return shutil.which("cc") or shutil.which("gcc")


def build(cache_root: Path) -> dict[str, Path]:
    """{example folder: built .fmu} (raises RuntimeError with the build log on failure)."""
    rev = _git(EXAMPLES, "rev-parse", "HEAD").decode().strip()[:12] + "-" + \
        _git(LS_BUS, "rev-parse", "HEAD").decode().strip()[:12]
    out = cache_root / "lsbus_examples" / rev
    fmus = {d: out / f"{mi}.fmu" for d, mi in FMUS.items()}
    if all(p.is_file() for p in fmus.values()):
        return fmus
    work = out / "work"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    headers = work / "headers"
    headers.mkdir()
    for h in HEADERS:
        (headers / h).write_bytes(_git(LS_BUS, "show", f"HEAD:headers/{h}"))
    (headers / "LICENSE.txt").write_bytes(_git(LS_BUS, "show", "HEAD:LICENSE.txt"))
    tar = subprocess.run(["git", "-C", str(EXAMPLES), "archive", "HEAD", *FMUS], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "x", "-C", str(work)], input=tar, check=True)
    for d, mi in FMUS.items():
        pack = work / d / "PackFmu.py"
        text = pack.read_text()
        for old, new in ((_DOWNLOAD, _LOCAL), (_LICENSE, _LICENSE_LOCAL)):
            if old not in text:
                raise RuntimeError(f"{pack}: the expected line {old.strip()!r} is not there (upstream changed)")
            text = text.replace(old, new)
        pack.write_text("import os\n" + text)
        # FmuIdentifier.h prefixes the FMI functions with the model identifier (static linking,
        # as fmpy's CMake does only on Windows); a shared library must export the plain names
        ident = work / d / "src" / "FmuIdentifier.h"
        it = ident.read_text()
        if f"#define FMI3_FUNCTION_PREFIX {mi}_" not in it:
            raise RuntimeError(f"{ident}: no FMI3_FUNCTION_PREFIX {mi}_ definition (upstream changed)")
        ident.write_text(it.replace(f"#define FMI3_FUNCTION_PREFIX {mi}_", "", 1))
        # the sources call the MSVC name _strdup; on other platforms it is POSIX strdup
        bd = work / d / "description" / "buildDescription.xml"
        xml = bd.read_text()
        if not sys.platform.startswith("win"):
            xml = xml.replace('</SourceFileSet>',
                              '  <PreprocessorDefinition name="_strdup" value="strdup"/>\n'
                              '      <PreprocessorDefinition name="_POSIX_C_SOURCE" value="200809L"/>\n'
                              '    </SourceFileSet>', 1)
            bd.write_text(xml)
        env = dict(os.environ, LS_BUS_HEADERS=str(headers))
        r = subprocess.run([sys.executable, str(pack)], cwd=work / d, env=env, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"{pack} failed:\n{r.stdout}\n{r.stderr}")
        fmu = work / d / f"{mi}.fmu"
        r = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(fmu)],
                           cwd=work / d, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"fmpy compile {fmu} failed:\n{r.stdout}\n{r.stderr}")
        shutil.copy2(fmu, fmus[d])
    shutil.rmtree(work, ignore_errors=True)
    return fmus


if __name__ == "__main__":
    print(build(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("tmp/cache")))
