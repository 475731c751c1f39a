"""Import an FMU definition module from its file (unique module name per FMU)."""

from __future__ import annotations

import importlib.util
import sys


def load_definition(path, name):
    """The ``DEFINITION`` of ``path`` (a definition.py), imported as wmr_fmu_def_<name>."""
    mod_name = f"wmr_fmu_def_{name}"
    spec = importlib.util.spec_from_file_location(mod_name, str(path))
    if spec is None:
        raise FileNotFoundError(f"FMU definition file {path} cannot be imported")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(mod_name, None)
        raise
    d = getattr(mod, "DEFINITION", None)
    if d is None:
        raise ValueError(f"FMU definition file {path} defines no DEFINITION")
    if d.name != name:
        raise ValueError(f"FMU definition file {path}: DEFINITION.name is {d.name!r}, folder says {name!r}")
    d.path = str(path)
    return d
