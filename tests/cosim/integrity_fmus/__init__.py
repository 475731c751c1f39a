"""Test FMUs and archive helpers for the co-simulation integrity tests.

``build(dest)`` builds the tiny test FMUs of ``fmus_for_tests`` plus ``Wheel`` (parameters of
every FMI 2 type, a refused ``cpr <= 0``). ``ssp(path, ssd, files)`` zips an SSP from an SSD
text and {archive name: bytes or Path}; ``rewrite_fmu`` copies an FMU with its
modelDescription.xml (or other entries) changed.
"""

import sys
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def build(dest) -> dict:
    from fmus_for_tests import HERE as TEST_FMUS, build_all
    from wmr_fmu.fmi.package import installed_library
    if str(TEST_FMUS) not in sys.path:
        sys.path.insert(0, str(TEST_FMUS))  # Wheel imports _structure as the other test FMUs do
    out = build_all(dest)
    builder = installed_library("pythonfmu")[1]
    out["Wheel"] = Path(builder.build_FMU(HERE / "Wheel.py", dest=Path(dest) / "state",
                                          project_files=[TEST_FMUS / "_structure.py"],
                                          canGetAndSetFMUstate=True))
    return out


def ssp(path, ssd: str | bytes, files=None, method=zipfile.ZIP_DEFLATED) -> Path:
    path = Path(path)
    with zipfile.ZipFile(path, "w", method) as zf:
        zf.writestr("SystemStructure.ssd", ssd if isinstance(ssd, bytes) else ssd.encode())
        for name, data in (files or {}).items():
            zf.writestr(name, Path(data).read_bytes() if isinstance(data, Path) else data)
    return path


def rewrite_fmu(src, dest, edit_md=None, drop=(), add=None) -> Path:
    """Copy FMU src to dest, modelDescription.xml passed through edit_md(text) -> text, entries
    starting with a prefix in drop left out, add {name: bytes} written."""
    dest = Path(dest)
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            if any(info.filename.startswith(d) for d in drop):
                continue
            data = zi.read(info)
            if info.filename == "modelDescription.xml" and edit_md:
                data = edit_md(data.decode()).encode()
            zo.writestr(info.filename, data)
        for name, data in (add or {}).items():
            zo.writestr(name, data)
    return dest


NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


def ssd(components: str, connections: str = "", experiment: str = 'startTime="0" stopTime="1"',
        step: str = "0.1", units: str = "", head: str = "") -> str:
    """An SSD: components/connections XML inside ssd:Elements/ssd:Connections."""
    return f"""<?xml version="1.0" encoding="UTF-8"?>{head}
<ssd:SystemStructureDescription {NS} name="t" version="1.0">
 <ssd:System name="t">
  <ssd:Elements>{components}</ssd:Elements>
  <ssd:Connections>{connections}</ssd:Connections>
 </ssd:System>
 {units}
 <ssd:DefaultExperiment {experiment}>
  <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
   <osp:FixedStepAlgorithm baseStepSize="{step}"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>
 </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>"""


def wheel(params: str = "", name: str = "robot", source: str = "resources/Wheel.fmu", extra: str = "") -> str:
    """A Wheel component with inline parameters (ssv:Parameter elements)."""
    pb = (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
          f'<ssv:ParameterSet version="1.0" name="initialValues"><ssv:Parameters>{params}'
          f'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
          f'</ssd:ParameterBindings>') if params else ""
    return (f'<ssd:Component name="{name}" source="{source}" type="application/x-fmu-sharedlibrary">'
            f'<ssd:Connectors><ssd:Connector name="x" kind="output"><ssc:Real unit="m"/></ssd:Connector>'
            f'</ssd:Connectors>{pb}{extra}</ssd:Component>')
