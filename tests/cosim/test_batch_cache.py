"""The shared extraction cache of batch sweeps (``co_sim.archive.cached_extract``): one
extraction per archive content, reused by the sweep's process and its workers, checked on
reuse and extracted again when corrupted. Contents are checked against ``zipfile`` directly.
"""

from __future__ import annotations

import json
import os
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from co_sim import archive
from co_sim.archive import CACHE_MANIFEST, Budget, UnsafeArchive, cached_extract, file_sha256
from co_sim.batch import store as store_mod, sweep
from co_sim.batch.store import read_signals
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import System

WL, WR = 2.0, 3.0


@pytest.fixture(scope="module")
def ref_ssp(built_fmus, tmp_path_factory):
    s = System("ref")
    s.add_fmu("robot", built_fmus[("DiffDrive", 2)], parameters={"omega_L": WL, "omega_R": WR})
    s.add_fmu("twin", built_fmus[("DiffDrive", 2)], parameters={"omega_L": WR, "omega_R": WL})
    return export_ssp(s, tmp_path_factory.mktemp("ssp") / "ref.ssp", step=0.01, stop=0.3)


def _same_as_zip(folder: Path, arc: Path) -> None:
    with zipfile.ZipFile(arc) as zf:
        names = [i.filename for i in zf.infolist() if not i.is_dir()]
        for n in names:
            assert (folder / n).read_bytes() == zf.read(n), n
    on_disk = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()} - {CACHE_MANIFEST}
    assert on_disk == set(names)


def _fmu_in(ssp: Path, tmp: Path) -> Path:
    with zipfile.ZipFile(ssp) as zf:
        name = next(n for n in zf.namelist() if n.endswith(".fmu"))
        out = tmp / Path(name).name
        out.write_bytes(zf.read(name))
    return out


def test_one_extraction_per_content_reused_and_budgeted(ref_ssp, tmp_path):
    fmu, root = _fmu_in(ref_ssp, tmp_path), tmp_path / "cache"
    d1, new1 = cached_extract(fmu, root)
    d2, new2 = cached_extract(fmu, root)
    assert (new1, new2) == (True, False) and d1 == d2 == root / file_sha256(fmu)
    _same_as_zip(d1, fmu)
    # a copy of the same bytes under another name is the same entry
    copy = tmp_path / "other_name.fmu"
    copy.write_bytes(fmu.read_bytes())
    assert cached_extract(copy, root) == (d1, False)
    assert [p.name for p in root.iterdir()] == [d1.name]   # nothing left beside it
    # a reused extraction still counts against the SSP's byte budget
    size = sum(i.file_size for i in zipfile.ZipFile(fmu).infolist())
    b = Budget(10 * size)
    cached_extract(fmu, root, b)
    assert b.left == 9 * size
    with pytest.raises(UnsafeArchive, match="exceeds"):
        cached_extract(fmu, root, Budget(size - 1))


@pytest.mark.parametrize("damage", ["changed", "truncated", "missing", "manifest"])
def test_a_corrupted_entry_is_detected_and_extracted_again(ref_ssp, tmp_path, damage):
    fmu, root = _fmu_in(ref_ssp, tmp_path), tmp_path / "cache"
    d, _ = cached_extract(fmu, root)
    lib = next(p for p in d.rglob("*") if p.is_file() and p.suffix in (".so", ".dll", ".dylib"))
    if damage == "changed":   # same size, one byte different
        data = bytearray(lib.read_bytes())
        data[len(data) // 2] ^= 0xFF
        lib.write_bytes(bytes(data))
    elif damage == "truncated":
        lib.write_bytes(lib.read_bytes()[:100])
    elif damage == "missing":
        (d / "modelDescription.xml").unlink()
    else:
        (d / CACHE_MANIFEST).write_text("{not json")
    before = dict(archive.EXTRACTED)
    d2, new = cached_extract(fmu, root)
    assert d2 == d and new is True
    assert archive.EXTRACTED["repaired"] == before["repaired"] + 1
    _same_as_zip(d2, fmu)
    assert json.loads((d2 / CACHE_MANIFEST).read_text())["files"]
    assert sorted(p.name for p in root.iterdir()) == [d.name]   # the damaged copy is gone


def test_concurrent_callers_share_one_published_extraction(ref_ssp, tmp_path):
    fmu, root = _fmu_in(ref_ssp, tmp_path), tmp_path / "cache"
    got, errors = [], []

    def one():
        try:
            got.append(cached_extract(fmu, root))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)
    threads = [threading.Thread(target=one) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert {d for d, _ in got} == {root / file_sha256(fmu)}
    assert sum(new for _, new in got) >= 1
    assert sorted(p.name for p in root.iterdir()) == [file_sha256(fmu)]
    _same_as_zip(root / file_sha256(fmu), fmu)


def test_import_ssp_from_the_cache_runs_like_a_private_extraction_and_close_keeps_it(ref_ssp, tmp_path):
    root = tmp_path / "cache"
    private = import_ssp(ref_ssp)
    try:
        want = private.system.run(stop=0.3, step=0.01)
    finally:
        private.close()
    before = dict(archive.EXTRACTED)
    shared = import_ssp(ref_ssp, cache=root)
    dirs = {inst.component.unzipdir for inst in shared.system.instances.values()}
    try:
        got = shared.system.run(stop=0.3, step=0.01)
    finally:
        shared.close()
    # one entry for the SSP and one for its single FMU (two instances of it)
    assert archive.EXTRACTED["extracted"] == before["extracted"] + 2
    assert len(dirs) == 1 and next(iter(dirs)).parent == root and next(iter(dirs)).is_dir()
    assert got.values[:got.n_rows].tobytes() == want.values[:want.n_rows].tobytes()
    again = import_ssp(ref_ssp, cache=root)
    again.close()
    assert archive.EXTRACTED["extracted"] == before["extracted"] + 2
    assert archive.EXTRACTED["reused"] == before["reused"] + 2


def _entries(root: Path) -> dict:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in root.iterdir()}


def test_sweep_workers_reuse_the_extraction_of_the_sweep_and_repair_a_corrupted_one(ref_ssp, tmp_path, monkeypatch):
    root = tmp_path / "cache"
    kw = dict(grid={"robot.omega_L": [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]}, metrics=["x=final(robot.x)", "y=final(twin.y)"],
              executor="processes", workers=2, chunk=1, plots=False, progress=False)
    seen = {}   # sweep folder -> files in its workers' scratch folder while they run
    add = store_mod.Store.add

    def spy(self, rec):
        seen.setdefault(self.out.name, set()).update(
            p.name for p in self.scratch.rglob("*") if p.is_file())
        return add(self, rec)
    monkeypatch.setattr(store_mod.Store, "add", spy)
    monkeypatch.setenv("CO_SIM_EXTRACT_CACHE", "off")
    want = sweep(ref_ssp, out=tmp_path / "private", **kw)
    assert "modelDescription.xml" in seen["private"]   # without the cache each worker extracts its own
    monkeypatch.setenv("CO_SIM_EXTRACT_CACHE", str(root))
    first = sweep(ref_ssp, out=tmp_path / "a", **kw)
    entries = _entries(root)
    assert len(entries) == 2   # the SSP and its FMU, extracted once by the sweep's process
    second = sweep(ref_ssp, out=tmp_path / "b", **kw)
    assert _entries(root) == entries   # taken as they were by the second sweep and its two workers
    assert not seen["a"] and not seen["b"]   # the workers extracted nothing of their own
    assert len({r["worker"] for r in second.rows}) == 2
    # a corrupted binary in the FMU's entry: found by the next sweep, extracted again, same results
    fmu_entry = root / file_sha256(_fmu_in(ref_ssp, tmp_path))
    lib = next(p for p in fmu_entry.rglob("*") if p.is_file() and p.suffix in (".so", ".dll", ".dylib"))
    lib.write_bytes(b"\0" * lib.stat().st_size)
    third = sweep(ref_ssp, out=tmp_path / "c", **kw)
    assert _entries(root)[fmu_entry.name] != entries[fmu_entry.name]
    _same_as_zip(fmu_entry, _fmu_in(ref_ssp, tmp_path))
    # by default: a folder of the sweep's own, shared with its workers, removed at the end
    import tempfile
    monkeypatch.delenv("CO_SIM_EXTRACT_CACHE")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    fourth = sweep(ref_ssp, out=tmp_path / "d", **kw)
    assert not seen["d"] and list((tmp_path / "tmp").iterdir()) == []
    for res, out in ((first, "a"), (second, "b"), (third, "c"), (fourth, "d")):
        assert res.n_failed == 0
        assert [(r["run_id"], r["metrics"]) for r in res.rows] == [(r["run_id"], r["metrics"]) for r in want.rows]
        for r in res.rows:
            a = read_signals(tmp_path / "private" / "signals" / f"{r['run_id']}.csv").values
            b = read_signals(tmp_path / out / "signals" / f"{r['run_id']}.csv").values
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes()


def test_a_cache_folder_of_another_user_is_refused(ref_ssp, tmp_path, monkeypatch):
    fmu, root = _fmu_in(ref_ssp, tmp_path), tmp_path / "cache"
    root.mkdir()
    monkeypatch.setattr(os, "getuid", lambda: os.stat(root).st_uid + 1)
    with pytest.raises(UnsafeArchive, match="another user"):
        cached_extract(fmu, root)
