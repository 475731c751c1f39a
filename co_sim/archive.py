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
MAX_TOTAL_BYTES = 2 * 1024 ** 3
MAX_RATIO = 1000  # uncompressed / compressed of one entry (zip bombs)


class UnsafeArchive(ValueError):
    """An archive entry or XML document was refused."""


def check_entries(archive: str | Path, max_total: int = MAX_TOTAL_BYTES) -> list[zipfile.ZipInfo]:
    """The entries of archive, refusing any that would escape or blow up on extraction."""
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as e:
        raise UnsafeArchive(f"{archive}: not a readable zip archive ({e})") from None
    with zf:
        infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise UnsafeArchive(f"{archive}: {len(infos)} entries, more than the limit {MAX_ENTRIES}")
    total = 0
    for info in infos:
        name = info.filename
        p = PurePosixPath(name)
        if ("\\" in name or name.startswith("/") or ":" in name or ".." in p.parts
                or "\x00" in name):
            raise UnsafeArchive(f"{archive}: entry {name!r} escapes the extraction folder")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise UnsafeArchive(f"{archive}: entry {name!r} is a symbolic link")
        total += info.file_size
        if total > max_total:
            raise UnsafeArchive(f"{archive}: uncompressed size exceeds {max_total} bytes "
                                f"(at entry {name!r})")
        if info.compress_size and info.file_size / info.compress_size > MAX_RATIO and info.file_size > 1 << 20:
            raise UnsafeArchive(f"{archive}: entry {name!r} expands {info.file_size} bytes from "
                                f"{info.compress_size} (ratio above {MAX_RATIO})")
    return infos


def safe_extract(archive: str | Path, dest: str | Path | None = None,
                 max_total: int = MAX_TOTAL_BYTES) -> Path:
    """Extract archive into dest (a new temporary folder by default) after check_entries."""
    infos = check_entries(archive, max_total)
    if dest is None:
        dest = Path(tempfile.mkdtemp(prefix="co_sim_")).resolve()
        try:
            return _extract(archive, infos, dest)
        except BaseException:
            shutil.rmtree(dest, ignore_errors=True)
            raise
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    return _extract(archive, infos, dest)


def _extract(archive, infos, dest: Path) -> Path:
    with zipfile.ZipFile(archive) as zf:
        for info in infos:
            target = (dest / info.filename).resolve()
            if dest != target and dest not in target.parents:
                raise UnsafeArchive(f"{archive}: entry {info.filename!r} escapes the extraction folder")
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
                    out.write(chunk)
    return dest


_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                          dtd_validation=False, huge_tree=False)


def parse_xml(data: bytes, what: str):
    """Parse an XML document, refusing DOCTYPE declarations (entity expansion tricks)."""
    head = data[:4096].lower()
    if b"<!doctype" in head or b"<!entity" in data.lower():
        raise UnsafeArchive(f"{what}: DOCTYPE/ENTITY declarations are not allowed")
    try:
        return etree.fromstring(data, _PARSER)
    except etree.XMLSyntaxError as e:
        raise ValueError(f"{what}: malformed XML ({e})") from None
