"""The FMU catalog: every ``fmus/<Name>/definition.py`` of the project, and of the folders
named in ``WMR_FMU_PATH`` (``os.pathsep``-separated, each holding ``<Name>/definition.py``
folders laid out as ``fmus/``): adding an FMU is adding a folder."""

from __future__ import annotations

import os
from pathlib import Path

from . import user_cache
from .fmi.loader import load_definition

FMUS = Path(__file__).resolve().parent.parent / "fmus"


def dist_root() -> Path:
    """Where built FMUs go: ``fmus/dist`` in a source checkout (a pyproject.toml beside
    ``fmus/``), else, for an installed wmr-fmu, ``$XDG_CACHE_HOME/wmr-fmu/dist``
    (default ``~/.cache/wmr-fmu/dist``) instead of site-packages."""
    if (FMUS.parent / "pyproject.toml").is_file():
        return FMUS / "dist"
    return user_cache() / "dist"


DIST_ROOT = dist_root()
_SKIP = {"dist", "_native", "__pycache__"}
_cache = {}


def roots() -> list[Path]:
    """The catalog folders: the project's ``fmus/``, then each folder of ``WMR_FMU_PATH``."""
    extra = [Path(p) for p in os.environ.get("WMR_FMU_PATH", "").split(os.pathsep) if p]
    return [FMUS, *extra]


LSBUS_MANIFEST = "fmi-ls-manifest.xml"  # beside definition.py: an FMI-LS-BUS FMU (FMI 3 native only)


def definition_files(root: Path | None = None, lsbus: bool | None = False):
    """{name: path} of every definition module under ``root`` (default: every catalog folder);
    a name found in two folders is refused. ``lsbus``: False (default) the FMUs every backend
    builds, True only the FMI-LS-BUS FMUs (a ``fmi-ls-manifest.xml`` in the folder; FMI 3 native
    only), None both."""
    files = {}
    for r in [Path(root)] if root is not None else roots():
        for p in sorted(r.glob("*/definition.py")):
            name = p.parent.name
            if name in _SKIP:
                continue
            if lsbus is not None and (p.parent / LSBUS_MANIFEST).is_file() != lsbus:
                continue
            if name in files:
                raise ValueError(f"FMU {name!r} is defined twice: {files[name]} and {p}")
            files[name] = p
    return files


def get(name: str):
    """One definition by FMU name (ValueError lists the catalog if unknown)."""
    files = definition_files(lsbus=None)
    if name not in files:
        raise ValueError(f"no FMU named {name!r}; the catalog has {', '.join(files)}")
    path = files[name]
    key = (name, path.stat().st_mtime_ns)
    if key not in _cache:
        _cache[key] = load_definition(path, name)
    return _cache[key]


def catalog():
    """{name: Definition} of the whole catalog."""
    return {name: get(name) for name in definition_files()}


def lsbus_names() -> list[str]:
    """The FMI-LS-BUS FMUs of the catalog (FMI 3 native only), sorted."""
    return list(definition_files(lsbus=True))
