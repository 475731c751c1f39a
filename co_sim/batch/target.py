"""The target of a sweep (an .ssp system or a single .fmu), read once in the sweep's process,
and the checks of parameter and signal names and values against it.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from .spec import SweepError


# -- the target ------------------------------------------------------------------------------------
# the values an FMI integer type holds (FMI 2 Integer and Enumeration are 32-bit)
INT_RANGES = {"Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1), "Int8": (-2**7, 2**7 - 1),
              "Int16": (-2**15, 2**15 - 1), "Int32": (-2**31, 2**31 - 1), "Int64": (-2**63, 2**63 - 1),
              "UInt8": (0, 2**8 - 1), "UInt16": (0, 2**16 - 1), "UInt32": (0, 2**32 - 1),
              "UInt64": (0, 2**64 - 1), "Boolean": (0, 1)}


@dataclass
class Target:
    kind: str                 # "ssp" | "fmu"
    path: Path
    sha256: str
    variables: dict           # ref -> (causality, type, unit); type Real, Integer, Boolean, String, ...
    outputs: list             # default recorded signals
    start: float
    stop: float | None
    step: float | None
    algorithm: str | None
    fmi_types: dict = field(default_factory=dict)   # ref -> the FMI type (Int32, UInt8, ...) where known


def _sha256(path: Path) -> str:
    """SHA-256 of the archive's entries (names and contents), not of the zip container."""
    import zipfile
    h = hashlib.sha256()
    with zipfile.ZipFile(path) as zf:
        for info in sorted(zf.infolist(), key=lambda i: i.filename):
            h.update(info.filename.encode() + b"\0")
            with zf.open(info) as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
    return h.hexdigest()


_READ: dict = {}   # (suffix, SHA-256 of the file's bytes) -> Target read from those bytes in this process
_READ_MAX = 8


def load_target(path: str | Path, cache: str | Path | None = None) -> Target:
    """Read an .ssp or .fmu once in this process: its variables and default experiment.

    An .fmu goes through the same safe extraction as an SSP's FMUs (``co_sim.archive``) and
    its modelDescription.xml through the same XML checks before fmpy reads it. cache: an SSP
    and its FMUs are extracted into this shared folder (``archive.cached_extract``), where the
    sweep's workers find them. A file whose bytes this process has read before (same SHA-256)
    is not read again: its Target is reused and the workers extract it into cache themselves.
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"target {path} does not exist (an .ssp system or an .fmu)", "target")
    suffix = path.suffix.lower()
    if suffix not in (".ssp", ".fmu"):
        return _load_target(path, cache)
    from ..archive import file_sha256
    try:
        key = (suffix, file_sha256(path))
    except OSError:
        return _load_target(path, cache)
    tgt = _READ.get(key)
    if tgt is None:
        tgt = _load_target(path, cache)
        try:
            same = file_sha256(path) == key[1]   # not changed while it was read
        except OSError:
            same = False
        if same:
            if len(_READ) >= _READ_MAX:
                _READ.pop(next(iter(_READ)))
            _READ[key] = tgt
    return dataclasses.replace(tgt, path=path, variables=dict(tgt.variables), outputs=list(tgt.outputs),
                               fmi_types=dict(tgt.fmi_types))


def _load_target(path: Path, cache: str | Path | None = None) -> Target:
    suffix = path.suffix.lower()
    if suffix == ".ssp":
        from ..ssp import import_ssp
        with import_ssp(path, cache=cache) as ssp:
            sysm = ssp.system
            variables, fmi_types = {}, {}
            for n, inst in sysm.instances.items():
                md = getattr(inst.component, "md", None)
                precise = {v.name: v.type for v in md.modelVariables} if md is not None else {}
                for v, var in inst.component.variables.items():
                    variables[f"{n}.{v}"] = (var.causality, var.type, var.unit)
                    fmi_types[f"{n}.{v}"] = precise.get(v, var.type)
            outputs = sysm.recorded or [r for r, (c, t, _) in variables.items()
                                        if c == "output" and t in ("Real", "Integer", "Boolean")]
            return Target("ssp", path, _sha256(path), variables, list(outputs), ssp.start or 0.0,
                          ssp.stop, ssp.step, ssp.algorithm, fmi_types)
    if suffix == ".fmu":
        md = _read_fmu(path)
        variables = {v.name: (v.causality, "Real" if v.type in ("Real", "Float64", "Float32") else v.type,
                              v.unit) for v in md.modelVariables}
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        de = md.defaultExperiment
        try:
            f = lambda x: None if x is None else float(x)
            start, stop, step = (f(de.startTime) or 0.0, f(de.stopTime), f(de.stepSize)) if de else (0.0, None, None)
        except ValueError as e:
            raise SweepError(f"target {path}: DefaultExperiment: {e}", "target") from None
        return Target("fmu", path, _sha256(path), variables, outputs, start, stop, step, None,
                      {v.name: v.type for v in md.modelVariables})
    raise SweepError(f"target {path}: expected an .ssp system or an .fmu, got {suffix or 'no suffix'!r}",
                     "target")


def _read_fmu(path: Path):
    """The model description of a co-simulation FMU, read from a safe extraction of it."""
    from fmpy import read_model_description

    from ..archive import UnsafeArchive, parse_xml, safe_extract
    try:
        unzipdir = safe_extract(path)
    except UnsafeArchive:
        raise
    except Exception as e:   # zipfile's own errors: bad CRC, encryption, unknown compression, ...
        raise SweepError(f"target {path}: cannot extract the FMU ({type(e).__name__}: {e})", "target") from None
    try:
        mdx = unzipdir / "modelDescription.xml"
        if not mdx.is_file():
            raise SweepError(f"target {path}: no modelDescription.xml in the FMU", "target")
        parse_xml(mdx.read_bytes(), f"{path}: modelDescription.xml")
        try:
            md = read_model_description(str(mdx), validate=False)
        except Exception as e:
            raise SweepError(f"target {path}: modelDescription.xml: {type(e).__name__}: {e}", "target") from None
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    if md.coSimulation is None:
        raise SweepError(f"target {path}: the FMU does not support co-simulation", "target")
    return md


def check_param(target: Target, ref: str, values: Iterable, name: str) -> list:
    """The values of parameter ref as the FMU takes them, refused unless it can take them
    (integers outside the variable's FMI range would wrap through the FMI calls)."""
    v = target.variables.get(ref)
    if v is None:
        close = difflib.get_close_matches(ref, list(target.variables), n=3, cutoff=0.5)
        form = "instance.variable" if target.kind == "ssp" else "an FMU variable name"
        raise SweepError(f"{name} {ref!r}: {target.path.name} has no variable {ref!r} ({form})"
                         + (f"; closest: {', '.join(close)}" if close else ""), name)
    causality, typ, _ = v
    if causality not in ("parameter", "input", "structuralParameter"):
        raise SweepError(f"{name} {ref!r}: {ref} is a {causality}; only parameters and inputs take a value", name)
    fmi_type = target.fmi_types.get(ref, typ)
    rng = INT_RANGES.get(fmi_type) or INT_RANGES.get(typ)
    out = []
    for x in values:
        if typ == "String":
            raise SweepError(f"{name} {ref!r}: String variables cannot be swept", name)
        if rng is None:
            out.append(float(x))
            continue
        if isinstance(x, float) and x != round(x):
            raise SweepError(f"{name} {ref!r}: {ref} is {fmi_type}, value {x!r} is not a whole number", name)
        i = int(x)
        if not rng[0] <= i <= rng[1]:
            what = "Boolean, 0 or 1" if fmi_type == "Boolean" else f"{fmi_type}, range [{rng[0]}, {rng[1]}]"
            raise SweepError(f"{name} {ref!r}: value {x!r} is outside what {ref} holds ({what}); "
                             f"it would wrap through the FMI calls", name)
        out.append(i)
    return out


def check_signal(target: Target, sig: str, recorded: Sequence[str], what: str) -> None:
    if sig not in recorded:
        close = difflib.get_close_matches(sig, list(recorded), n=3, cutoff=0.5)
        raise SweepError(f"{what}: signal {sig!r} is not recorded (recorded: "
                         f"{', '.join(close) if close else ', '.join(list(recorded)[:8])}"
                         f"{'' if close or len(recorded) <= 8 else ', ...'}; add it to record)", None, ("record",))
