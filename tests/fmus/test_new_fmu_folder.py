"""Adding an FMU is adding a folder: a renamed copy of DiffDrive in a temporary catalog folder
(``WMR_FMU_PATH``) gets its golden vectors, builds for both backends and both FMI versions and
reproduces DiffDrive's results, with no edit anywhere else."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from wmr_fmu import catalog
from wmr_fmu.build import build
from wmr_fmu.fmi.host import run_scripted
from wmr_fmu.fmi.reference import read_reference
from wmr_fmu.native import build as native, vectors
from wmr_fmu.native.replay import replay

ROOT = Path(__file__).resolve().parents[2]
NEW = "DiffDriveCopy"


def _tracked_state():
    r = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                       capture_output=True, text=True)
    return r.stdout if r.returncode == 0 else None


@pytest.fixture
def new_catalog(tmp_path, monkeypatch):
    src = catalog.FMUS / "DiffDrive"
    folder = tmp_path / "catalog" / NEW
    folder.mkdir(parents=True)
    for f in ("model.c", "model.h"):
        shutil.copy2(src / f, folder / f)
    text = (src / "definition.py").read_text()
    assert text.count('name="DiffDrive"') == 1
    (folder / "definition.py").write_text(text.replace('name="DiffDrive"', f'name="{NEW}"'))
    monkeypatch.setenv("WMR_FMU_PATH", str(tmp_path / "catalog"))
    return folder


def test_a_new_folder_is_a_new_fmu_of_both_backends(new_catalog, tmp_path):
    before = _tracked_state()
    assert NEW in catalog.definition_files() and NEW in native.native_names()
    assert native.model_dir(NEW) == new_catalog

    # golden vectors: the generator writes them into the new folder, equal to DiffDrive's
    path = vectors.write(NEW)
    assert path == new_catalog / "vectors.csv"
    assert path.read_bytes() == (catalog.FMUS / "DiffDrive" / "vectors.csv").read_bytes()

    d = catalog.get(NEW)
    _, ref = read_reference(d)
    header, rows = vectors.read(NEW)
    for fmi in (2, 3):
        (py,) = build([NEW], fmi, out=tmp_path / "python")
        assert validate_fmu(str(py)) == []
        got = np.array(run_scripted(py, d), dtype=float)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)

        (c,) = native.build_native([NEW], fmi, out=tmp_path / "native")
        assert validate_fmu(str(c)) == []
        for case, (want, have) in replay(c, header, rows, d).items():
            np.testing.assert_array_equal(have, want, err_msg=f"{NEW} FMI {fmi} case {case}")
    assert _tracked_state() == before  # nothing outside the new folder was touched


def test_a_name_defined_twice_is_refused(tmp_path, monkeypatch):
    dup = tmp_path / "catalog" / "DiffDrive"
    dup.mkdir(parents=True)
    shutil.copy2(catalog.FMUS / "DiffDrive" / "definition.py", dup / "definition.py")
    monkeypatch.setenv("WMR_FMU_PATH", str(tmp_path / "catalog"))
    with pytest.raises(ValueError, match="FMU 'DiffDrive' is defined twice"):
        catalog.definition_files()
