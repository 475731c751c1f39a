"""Safe handling of user archives (.ssp, .fmu) and their XML.

Archives are untrusted: entries that would land outside the extraction folder
(absolute paths, ``..``, drive letters, backslashes, symlinks), more entries or more
uncompressed bytes than the limits, and entries whose stated size is a lie are refused
before anything is written. XML is parsed without DTDs, entities or network access.
"""

from __future__ import annotations

import stat
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from lxml import etree

MAX_ENTRIES = 10_000
MAX_TOTAL_BYTES = 1024 ** 3  # written bytes per SSP, its inner FMUs included
MAX_RATIO = 100  # uncompressed / compressed, of every entry and of the whole archive (zip bombs)
SMALL_ENTRY = 64 * 1024  # entries up to this size are exempt from the per-entry ratio
MAX_NAME = 255  # bytes of one path component
MAX_PATH = 1024  # characters of an entry name
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate", zipfile.ZIP_BZIP2: "bzip2",
            zipfile.ZIP_LZMA: "lzma"}


class UnsafeArchive(ValueError):
    """An archive entry or XML document was refused."""


class Budget:
    """Bytes that may still be written by the extractions sharing it (one SSP and its FMUs)."""

    def __init__(self, total: int = MAX_TOTAL_BYTES):
        self.total = self.left = int(total)

    def take(self, n: int, archive, name: str) -> None:
        self.left -= n
        if self.left < 0:
            raise UnsafeArchive(f"{archive}: extraction exceeds {self.total} bytes in total "
                                f"(at entry {name!r})")


def check_entries(archive: str | Path, max_total: int = MAX_TOTAL_BYTES,
                  budget: Budget | None = None) -> list[zipfile.ZipInfo]:
    """The entries of archive, refusing any that would escape or blow up on extraction."""
    budget = budget or Budget(max_total)
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise UnsafeArchive(f"{archive}: not a readable zip archive ({e})") from None
    with zf:
        infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise UnsafeArchive(f"{archive}: {len(infos)} entries, more than the limit {MAX_ENTRIES}")
    total = packed = 0
    files, dirs = set(), set()
    for info in infos:
        name = info.filename
        p = PurePosixPath(name)
        if ("\\" in name or name.startswith("/") or ":" in name or ".." in p.parts
                or "\x00" in name):
            raise UnsafeArchive(f"{archive}: entry {name!r} escapes the extraction folder")
        if not p.parts:
            raise UnsafeArchive(f"{archive}: entry {name!r} is not a file or folder name")
        if len(name) > MAX_PATH or any(len(part.encode()) > MAX_NAME for part in p.parts):
            raise UnsafeArchive(f"{archive}: entry name {name[:60]!r}... is longer than "
                                f"{MAX_NAME} bytes per component / {MAX_PATH} in all")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise UnsafeArchive(f"{archive}: entry {name!r} is a symbolic link")
        if info.compress_type not in _METHODS:
            raise UnsafeArchive(f"{archive}: entry {name!r} uses compression method {info.compress_type} "
                                f"(supported: {', '.join(_METHODS.values())})")
        key = "/".join(p.parts)
        parents = {"/".join(p.parts[:i]) for i in range(1, len(p.parts))}
        if key in files or (not info.is_dir() and key in dirs) or parents & files:
            raise UnsafeArchive(f"{archive}: entry {name!r} clashes with another entry "
                                f"(duplicate, or both a file and a folder)")
        dirs |= parents
        (dirs if info.is_dir() else files).add(key)
        total += info.file_size
        packed += info.compress_size
        if total > budget.left:
            raise UnsafeArchive(f"{archive}: uncompressed size exceeds {budget.total} bytes "
                                f"(at entry {name!r})")
        if info.file_size > SMALL_ENTRY and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise UnsafeArchive(f"{archive}: entry {name!r} expands {info.file_size} bytes from "
                                f"{info.compress_size} (ratio above {MAX_RATIO})")
    if total > 16 * SMALL_ENTRY and total > MAX_RATIO * max(packed, 1):
        raise UnsafeArchive(f"{archive}: expands {total} bytes from {packed} (ratio above {MAX_RATIO})")
    return infos


def safe_extract(archive: str | Path, dest: str | Path | None = None,
                 max_total: int = MAX_TOTAL_BYTES, budget: Budget | None = None) -> Path:
    """Extract archive into dest (a new temporary folder by default) after check_entries.

    budget: shared by the extractions of one SSP (the archive and each FMU in it); bytes
    actually written are taken from it, so the cap holds however the sizes are stated.
    """
    budget = budget or Budget(max_total)
    infos = check_entries(archive, budget=budget)
    if dest is None:
        dest = Path(tempfile.mkdtemp(prefix="co_sim_")).resolve()
        try:
            return _extract(archive, infos, dest, budget)
        except BaseException:
            shutil.rmtree(dest, ignore_errors=True)
            raise
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    return _extract(archive, infos, dest, budget)


def _extract(archive, infos, dest: Path, budget: Budget) -> Path:
    with zipfile.ZipFile(archive) as zf:
        for info in infos:
            target = (dest / info.filename).resolve()
            if dest == target or dest not in target.parents:
                raise UnsafeArchive(f"{archive}: entry {info.filename!r} escapes the extraction folder")
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                written = 0
                with zf.open(info) as src, open(target, "wb") as out:
                    while chunk := src.read(1 << 20):
                        written += len(chunk)
                        if written > info.file_size:
                            raise UnsafeArchive(f"{archive}: entry {info.filename!r} is larger than "
                                                f"its stated size {info.file_size}")
                        budget.take(len(chunk), archive, info.filename)
                        out.write(chunk)
                if written != info.file_size:
                    raise UnsafeArchive(f"{archive}: entry {info.filename!r} has {written} bytes, "
                                        f"not its stated size {info.file_size}")
            except UnsafeArchive:
                raise
            except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, ValueError,
                    RuntimeError) as e:
                raise UnsafeArchive(f"{archive}: entry {info.filename!r} cannot be extracted "
                                    f"({type(e).__name__}: {e})") from None
    return dest


_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                          dtd_validation=False, huge_tree=False)


def parse_xml(data: bytes, what: str):
    """Parse an XML document (any encoding it declares), refusing any DTD: a DOCTYPE, entity
    declarations or references to external ones, wherever they stand in the document."""
    try:
        root = etree.fromstring(data, _PARSER)
    except etree.XMLSyntaxError as e:
        raise ValueError(f"{what}: malformed XML ({e})") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None or info.system_url:
        raise UnsafeArchive(f"{what}: DOCTYPE/ENTITY declarations are not allowed")
    return root


# -- extractions shared by content (batch sweeps: the main process and every worker) ----------
CACHE_MANIFEST = ".co_sim_extraction.json"


def file_sha256(path: str | Path) -> str:
    """SHA-256 of the file's bytes (the key of its shared extraction)."""
    import hashlib
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


EXTRACTED = {"extracted": 0, "reused": 0, "repaired": 0}   # cached_extract calls in this process


def _manifest(folder: Path) -> dict:
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink() and p.name != CACHE_MANIFEST:
            files[p.relative_to(folder).as_posix()] = [p.stat().st_size, file_sha256(p)]
    return files


def _intact(folder: Path) -> dict | None:
    """The manifest of folder if every file it lists is there with its size and SHA-256, else None."""
    import json
    try:
        files = json.loads((folder / CACHE_MANIFEST).read_text())["files"]
        for rel, (size, digest) in files.items():
            p = folder / rel
            if p.is_symlink() or p.stat().st_size != size or file_sha256(p) != digest:
                return None
        return files
    except (OSError, ValueError, KeyError, TypeError):
        return None


def cached_extract(archive: str | Path, root: str | Path, budget: Budget | None = None,
                   key: str | None = None) -> tuple[Path, bool]:
    """(folder, extracted now) of archive's extraction in root/<SHA-256 of its bytes>.

    The extraction is made once (``safe_extract`` into a private folder beside it, a manifest of
    every file's size and SHA-256, then one rename: concurrent sweeps either publish it or take
    the one published first) and reused by every later caller; a reused one is checked against
    its manifest first, and one that differs (a file changed or missing) is moved aside, removed
    and extracted again. The bytes of a reused extraction are taken from budget like written ones.
    The folder is never removed by its users (other sweeps may be reading it).
    """
    import json
    import os
    archive, root = Path(archive), Path(root)
    key = key or file_sha256(archive)
    root.mkdir(parents=True, exist_ok=True, mode=0o700)
    if hasattr(os, "getuid") and root.stat().st_uid != os.getuid():
        raise UnsafeArchive(f"extraction cache {root} belongs to another user")
    dest = root / key
    with _extracting(root, key):
        return _cached_extract(archive, root, key, dest, budget)


def _extracting(root: Path, key: str):
    """An exclusive lock (flock) on the folder root while an extraction in it is checked or made:
    processes extracting the same archive at once (a sweep's workers) wait for the first and
    take its extraction instead of each making one (no lock where fcntl is missing)."""
    import contextlib
    import os
    try:
        import fcntl
    except ImportError:
        return contextlib.nullcontext()

    @contextlib.contextmanager
    def held():
        try:
            fd = os.open(root, os.O_RDONLY)
        except OSError:
            yield
            return
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:
                pass
            yield
        finally:
            os.close(fd)   # releases the lock
    return held()


def _cached_extract(archive: Path, root: Path, key: str, dest: Path, budget: Budget | None):
    import json
    import os
    for _ in range(3):
        if dest.is_dir():
            files = _intact(dest)
            if files is not None:
                if budget is not None:
                    budget.take(sum(s for s, _ in files.values()), archive, "(its shared extraction)")
                EXTRACTED["reused"] += 1
                return dest, False
            bad = root / f".bad-{key[:16]}-{os.getpid()}-{os.urandom(4).hex()}"
            try:
                os.rename(dest, bad)
                EXTRACTED["repaired"] += 1
            except OSError:
                pass   # another process moved it first
            shutil.rmtree(bad, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".new-{key[:16]}-", dir=root))
        try:
            safe_extract(archive, tmp, budget=budget)
            files = _manifest(tmp)
            (tmp / CACHE_MANIFEST).write_text(json.dumps({"archive": archive.name, "files": files}))
            try:
                os.rename(tmp, dest)
                EXTRACTED["extracted"] += 1
                return dest, True
            except OSError:   # published by another process meanwhile: check and take that one
                shutil.rmtree(tmp, ignore_errors=True)
                if budget is not None:
                    budget.left += sum(s for s, _ in files.values())
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    raise UnsafeArchive(f"{archive}: its shared extraction in {dest} keeps changing")
