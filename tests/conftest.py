"""Shared fixtures: ``built_fmus`` builds every FMU of the catalog once per session.

The build reuses up-to-date FMUs in fmus/dist/python (hash check), so it is
fast when nothing changed; its file lock keeps parallel workers (and other
sessions) from building the same FMU at once.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def built_fmus():
    """{(name, fmi_version): Path} of every catalog FMU, FMI 2 and 3, in fmus/dist/python."""
    from wmr_fmu.build import build

    paths = build()  # locks fmus/dist/python/.build.lock while it checks and builds
    return {(p.stem, int(p.parent.name.removeprefix("fmi"))): p for p in paths}
