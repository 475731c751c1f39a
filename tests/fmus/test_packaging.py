"""What an installed (not editable) wmr-fmu carries and where it builds FMUs."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from wmr_fmu import catalog

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("wmr_fmu", "co_sim", "can_bridge", "fmus", "third_party")


def _tracked(*paths):
    out = subprocess.run(["git", "ls-files", *paths], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [f for f in out.stdout.split() if (ROOT / f).is_file()]


@pytest.mark.slow
def test_wheel_holds_every_tracked_data_file(tmp_path):
    """DBCs, mapping files, reference CSVs, native C sources and vectors, shim sources: the
    runtime reads them all, so each tracked non-Python file must be in the wheel."""
    wanted = {f for f in _tracked(*PACKAGES) if not f.endswith(".py")}
    assert {"can_bridge/dbc/wmr.dbc", "fmus/DiffDrive/vectors.csv", "fmus/DiffDrive/model.c",
            "wmr_fmu/fmi/shim/shim2.c", "fmus/_native/layer_core.h", "third_party/fmi/fmi3Functions.h"} <= wanted
    src = tmp_path / "src"  # the tracked tree as a fresh clone has it, without build output
    for f in _tracked():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(src)],
                   check=True, cwd=tmp_path)
    (wheel,) = tmp_path.glob("wmr_fmu-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert wanted - names == set()
    assert not [n for n in names if n.startswith("fmus/dist/")]


def test_build_output_is_fmus_dist_in_a_checkout():
    assert catalog.dist_root() == catalog.FMUS / "dist"


def test_build_output_of_an_installed_copy_is_the_user_cache(monkeypatch, tmp_path):
    site = tmp_path / "site-packages"
    (site / "fmus").mkdir(parents=True)
    monkeypatch.setattr(catalog, "FMUS", site / "fmus")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert catalog.dist_root() == tmp_path / "cache" / "wmr-fmu" / "dist"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert catalog.dist_root() == Path.home() / ".cache" / "wmr-fmu" / "dist"
