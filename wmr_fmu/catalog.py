"""The FMU catalog: every ``fmus/<Name>/definition.py`` of the project."""

from __future__ import annotations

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


def definition_files(root: Path = FMUS):
    """{name: path} of every definition module under ``root``."""
    return {p.parent.name: p for p in sorted(root.glob("*/definition.py")) if p.parent.name not in _SKIP}


def get(name: str):
    """One definition by FMU name (ValueError lists the catalog if unknown)."""
    files = definition_files()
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
