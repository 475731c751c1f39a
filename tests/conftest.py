"""Shared fixtures: ``built_fmus`` builds every FMU of the catalog once per session.

The build reuses up-to-date FMUs in fmus/dist/python (hash check), so it is
fast when nothing changed; a file lock keeps parallel workers from building
the same FMU at once.
"""

from __future__ import annotations

import fcntl

import pytest


@pytest.fixture(scope="session")
def built_fmus():
    """{(name, fmi_version): Path} of every catalog FMU, FMI 2 and 3, in fmus/dist/python."""
    from wmr_fmu.build import DIST, build

    DIST.mkdir(parents=True, exist_ok=True)
    with open(DIST / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            paths = build()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return {(p.stem, int(p.parent.name.removeprefix("fmi"))): p for p in paths}
