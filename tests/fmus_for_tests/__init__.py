"""Tiny pythonfmu FMUs with known behaviour for the co-simulation tests, built at test time.

- Gain: y = k*u + b (direct feedthrough), with and without get/set state.
- Integrator: x' = u, y = x (no feedthrough), units m/s -> m.
- Failing: counts its steps (Integer n, Real y in rad/s) and fails at t >= t_fail.
- Buggy (a wmr-fmu definition, built with the project's glue and status shim): an integrator
  with planted bugs beside a refused parameter (``build_definition_fmu``).
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent
NAMES = ("Gain", "Integrator", "Failing")


def build_all(dest) -> dict:
    """Build every test FMU into dest; returns {name: path}, plus 'GainNoState'."""
    from wmr_fmu.fmi.package import installed_library
    FmuBuilder = installed_library("pythonfmu")[1]
    dest = Path(dest)
    out = {}
    for name in NAMES:
        out[name] = Path(FmuBuilder.build_FMU(HERE / f"{name}.py", dest=dest / "state",
                                              project_files=[HERE / "_structure.py"],
                                              canGetAndSetFMUstate=True))
    out["GainNoState"] = Path(FmuBuilder.build_FMU(HERE / "Gain.py", dest=dest / "nostate",
                                                   project_files=[HERE / "_structure.py"]))
    return out


def build_definition_fmu(name, fmi, dest) -> Path:
    """Build the wmr-fmu definition ``<name>/definition.py`` here as ``dest/<name>.fmu``."""
    from wmr_fmu.fmi.loader import load_definition
    from wmr_fmu.fmi.package import build_fmu
    defn = load_definition(HERE / name / "definition.py", name)
    return build_fmu(defn, fmi, Path(dest) / f"fmi{fmi}" / f"{name}.fmu")
