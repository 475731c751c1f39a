"""The output folder of a sweep: manifest (``sweep.json``), journal (``runs.jsonl``), signals,
table (``runs.csv``, ``runs.parquet``), plots; a lock, and the scratch folder of its workers.
"""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import numpy as np

from .metrics import RunData
from .plan import _canon
from .spec import SweepError


class SweepAborted(RuntimeError):
    """The sweep stopped because its results could not be kept (disk full, folder gone, ...);
    what was journalled before is kept and a restart on the folder runs the rest."""


class Store:
    """The output folder of a sweep: manifest, journal, signals, table, plots.

    Held by one sweep at a time (``.lock``, an flock); its workers' temporary files go to
    ``.scratch``, which the next sweep on the folder removes if a killed sweep left it. The
    journal gets each record whole or not at all; a torn last line (a crash or a full disk
    in the middle of a write by an older version) is cut off when the folder is opened.
    """

    def __init__(self, out: str | Path, manifest: dict, signals_format: str = "csv"):
        self.out = Path(out)
        self.signals_format = signals_format
        self.signals = self.out / "signals"
        self.journal = self.out / "runs.jsonl"
        self.scratch = self.out / ".scratch"
        self.repaired: list[str] = []   # what was cleaned up on opening (journal, stale scratch)
        self._fd = self._lock = None
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self._take_lock()
            mf = self.out / "sweep.json"
            if mf.is_file():
                try:
                    old = json.loads(mf.read_text())
                except ValueError as e:
                    raise SweepError(f"out: {mf} is not a sweep manifest ({e}); use another folder", "out") from None
                diff = [k for k in sorted(set(old) | set(manifest)) if old.get(k) != manifest.get(k)]
                if diff:
                    k = diff[0]
                    raise SweepError(f"out: folder {self.out} holds a different sweep ({k}: "
                                     f"{old.get(k)!r} there, {manifest.get(k)!r} now); use another folder",
                                     "out")
            else:
                _write_whole(mf, (json.dumps(manifest, indent=1) + "\n").encode())
            self._clean_stale()
            self._repair_journal()
            self._fd = os.open(self.journal, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as e:
            self.close()
            raise SweepError(f"out: cannot use {self.out} as the output folder "
                             f"({e.strerror or e}{f': {e.filename}' if e.filename else ''})", "out") from None
        except BaseException:
            self.close()
            raise

    def _take_lock(self) -> None:
        import fcntl
        self._lock = os.open(self.out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(self._lock, 32, 0).decode(errors="replace").strip() or "?"
            os.close(self._lock)
            self._lock = None
            raise SweepError(f"out: folder {self.out} is in use by another sweep (process {other})", "out") \
                from None
        os.ftruncate(self._lock, 0)
        os.pwrite(self._lock, f"{os.getpid()}\n".encode(), 0)

    def _clean_stale(self) -> None:
        """Remove what a sweep killed before its end left behind: its workers' scratch folder
        and half-written signal files (this sweep holds the lock: none of it is in use)."""
        import shutil
        if self.scratch.exists():
            size = sum(p.stat().st_size for p in self.scratch.rglob("*") if p.is_file() and not p.is_symlink())
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.repaired.append(f"removed the scratch folder a stopped sweep left ({size} bytes)")
        if self.signals.is_dir():
            for p in self.signals.glob(".*.tmp"):
                p.unlink(missing_ok=True)

    def _repair_journal(self) -> None:
        """Cut a torn last line off the journal (the run it held is run again)."""
        if not self.journal.is_file():
            return
        with open(self.journal, "r+b") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return
            pos = size
            while pos > 0:   # back to the last newline
                step = min(pos, 1 << 16)
                f.seek(pos - step)
                i = f.read(step).rfind(b"\n")
                if i >= 0:
                    pos = pos - step + i + 1
                    break
                pos -= step
            f.truncate(pos)
            os.fsync(f.fileno())
        self.repaired.append(f"cut a torn last record ({size - pos} bytes) off {self.journal}")

    def make_scratch(self) -> Path:
        self.scratch.mkdir(exist_ok=True)
        return self.scratch

    def close(self) -> None:
        """Release the journal and the lock (and the scratch folder, when the workers are gone)."""
        import shutil
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._lock is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)
            os.close(self._lock)
            self._lock = None

    def done(self) -> dict[str, dict]:
        """Records already in the folder, by run_id (the last one wins); lines that are not a
        record (glued by a crash of an older version) are skipped, and their runs run again."""
        out = {}
        if self.journal.is_file():
            with open(self.journal, "rb") as f:
                for line in f:
                    line = line.strip()
                    if not line:
                        continue
                    try:
                        rec = json.loads(line)
                        out[rec["run_id"]] = rec
                    except (ValueError, KeyError, TypeError):
                        continue
        return out

    def signal_path(self, rid: str) -> Path:
        return self.signals / f"{rid}.{self.signals_format}"

    def add(self, rec: dict) -> dict:
        """Journal a finished run; write its signals file unless the worker wrote it.

        The record's line is written with one ``write`` to the end of the journal; if it does
        not all go (disk full), what went is cut off again and :class:`SweepAborted` raised.
        """
        _preload_table_writer()
        sig = rec.pop("signals", None)
        try:
            if sig is not None:
                self.signals.mkdir(exist_ok=True)
                path = self.signal_path(rec["run_id"])
                tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
                try:
                    write_signals(RunData(sig["time"], sig["names"], sig["units"], sig["types"], sig["values"]),
                                  tmp, self.signals_format)
                    os.replace(tmp, path)
                finally:
                    tmp.unlink(missing_ok=True)
                rec["signals_file"] = str(path)
        except OSError as e:
            raise SweepAborted(f"signals file of run {rec['run']} ({rec['run_id']}): {e.strerror or e}; "
                               f"{self._kept()}") from None
        if rec.get("signals_file"):
            rec["signals_file"] = self._relative(rec["signals_file"])
        line = (json.dumps(rec, default=_json_default) + "\n").encode()
        end = os.fstat(self._fd).st_size
        try:
            n = os.write(self._fd, line)
            if n != len(line):
                raise OSError(28, f"only {n} of {len(line)} bytes written (No space left on device?)")
        except OSError as e:
            try:
                os.ftruncate(self._fd, end)
            except OSError:
                pass
            raise SweepAborted(f"journal {self.journal}: {e.strerror or e}; {self._kept()}") from None
        return rec

    def _relative(self, path: str) -> str:
        """os.path.relpath(path, self.out), without its two abspath calls for a normalised path
        inside the folder (the workers' files: ~0.25 ms a record)."""
        prefix = self.__dict__.get("_prefix")
        if prefix is None:
            prefix = self._prefix = os.path.join(os.path.abspath(self.out), "")
        if isinstance(path, str) and path.startswith(prefix) and os.path.normpath(path) == path:
            return path[len(prefix):]
        return os.path.relpath(path, self.out)

    def _kept(self) -> str:
        return (f"the runs journalled before are kept in {self.journal}; start the sweep again on "
                f"{self.out} to run the rest")

    def write_table(self, rows: list[dict], param_cols: list[str], metric_cols: list[str]) -> list[Path]:
        cols = ["run", "run_id", "status", "error", *param_cols, "sample", *metric_cols, "wall_time_s",
                "cpu_time_s", "worker"]
        table = {c: [] for c in cols}
        for r in rows:
            for c in cols:
                if c in param_cols:
                    table[c].append(r["params"].get(c))
                elif c in metric_cols:
                    table[c].append(r["metrics"].get(c))
                else:
                    table[c].append(r.get(c))
        written = []
        p = self.out / "runs.csv"
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for i in range(len(rows)):
                w.writerow(["" if table[c][i] is None else repr(table[c][i]) if isinstance(table[c][i], float)
                            else table[c][i] for c in cols])
        written.append(p)
        if _PRELOAD["thread"] is not None:
            _PRELOAD["thread"].join()
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return written
        arrays = {}
        for c in cols:
            vals = table[c]
            if c in param_cols or c in metric_cols or c in ("wall_time_s", "cpu_time_s"):
                arrays[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
            elif c in ("run", "sample"):
                arrays[c] = pa.array(vals, pa.int64())
            else:
                arrays[c] = pa.array(["" if v is None else str(v) for v in vals], pa.string())
        p = self.out / "runs.parquet"
        pq.write_table(pa.table(arrays), p)
        written.append(p)
        return written

    def plot(self, rows: list[dict], param_cols: list[str], metric_cols: list[str], units: dict | None = None) -> list[Path]:
        """PNG per metric over the varied parameters; axes labelled ``name [unit]`` from ``units``
        ({parameter or metric: unit}, the modelDescription's; '1' for a dimensionless one)."""
        units = units or {}

        def label(n):
            return axis_label(n, units)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        folder = self.out / "plots"
        written = []
        varied = [c for c in param_cols if len({_canon(r["params"].get(c)) for r in rows}) > 1]
        if not varied or not rows:
            return written
        folder.mkdir(exist_ok=True)
        ok = [r for r in rows if r["status"] == "ok"]
        bad = [r for r in rows if r["status"] != "ok"]
        for m in metric_cols:
            y = np.array([r["metrics"].get(m, np.nan) for r in ok], dtype=float)
            grid2 = None
            if len(varied) == 2 and all(r.get("sample") in (None, 0) for r in rows):
                xs = sorted({r["params"][varied[0]] for r in rows})
                ys = sorted({r["params"][varied[1]] for r in rows})
                if len(xs) * len(ys) == len(rows):
                    grid2 = (xs, ys)
            if grid2:
                xs, ys = grid2
                z = np.full((len(ys), len(xs)), np.nan)
                for r, val in zip(ok, y):
                    z[ys.index(r["params"][varied[1]]), xs.index(r["params"][varied[0]])] = val
                fig, ax = plt.subplots(figsize=(6.5, 5))
                pc = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), shading="flat")
                fig.colorbar(pc, ax=ax, label=label(m))
                for r in bad:
                    ax.text(r["params"][varied[0]], r["params"][varied[1]], "failed", ha="center",
                            va="center", color="red", fontsize=8)
                ax.set_xlabel(label(varied[0])); ax.set_ylabel(label(varied[1]))
            else:
                fig, axes = plt.subplots(1, len(varied), figsize=(5 * len(varied), 4), squeeze=False)
                for ax, c in zip(axes[0], varied):
                    x = np.array([r["params"][c] for r in ok], dtype=float)
                    if len(varied) == 1 and all(r.get("sample") in (None, 0) for r in rows):
                        o = np.argsort(x)
                        ax.plot(x[o], y[o], "o-")
                    else:
                        ax.plot(x, y, "o", ms=4, alpha=0.7)
                    if bad:
                        xb = [r["params"][c] for r in bad]
                        ax.plot(xb, [np.nanmin(y) if np.isfinite(y).any() else 0.0] * len(xb), "rx",
                                label="failed")
                        ax.legend(fontsize=8)
                    ax.set_xlabel(label(c)); ax.set_ylabel(label(m)); ax.grid(True)
            fig.suptitle(f"{m} ({len(ok)} ok, {len(bad)} failed)", fontsize=10)
            fig.tight_layout()
            p = folder / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', m)}.png"
            fig.savefig(p, dpi=100)
            plt.close(fig)
            written.append(p)
        return written


def axis_label(name: str, units: dict) -> str:
    """``name [unit]`` ('1' for a dimensionless quantity); the bare name when the unit is unknown."""
    u = units.get(name)
    return name if u is None else f"{name} [{u or '1'}]"


def _edges(v):
    v = np.asarray(v, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def write_signals(data: RunData, path: Path, fmt: str = "csv") -> None:
    """One run's signals to path: CSV as ``co-sim run``, or npy: one float64 array, rows x
    (time [s], the signals), the same values, with the column names, units and types (the
    same for every run of a sweep) in ``columns.json`` beside it (written once)."""
    if fmt == "npy":
        cols = path.parent / COLUMNS
        if not cols.is_file():
            _write_whole(cols, json.dumps({"names": data.names, "units": data.units,
                                           "types": data.types}).encode())
        rows = getattr(data, "block", None)   # a chunk's run: already rows x (time, signals)
        if rows is None or not rows.flags.c_contiguous or rows.dtype != np.float64:
            rows = np.empty((len(data.time), 1 + len(data.names)))
            rows[:, 0] = data.time
            rows[:, 1:] = data.values
        with open(path, "wb") as f:
            f.write(_npy_header(rows.shape))
            f.write(rows.tobytes())
    else:
        data.to_result().to_csv(path)


def write_npy_rows(rows: np.ndarray, path: str, tmp: str) -> None:
    """rows (C-ordered float64: rows x (time [s], the signals)) as an npy signal file at path,
    written at tmp and renamed (whole or not at all); columns.json is the caller's
    (``write_columns``)."""
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        try:
            data = [_npy_header(rows.shape), memoryview(np.ascontiguousarray(rows, dtype=np.float64)).cast("B")]
            n = os.writev(fd, data)
            if n != len(data[0]) + len(data[1]):
                os.write(fd, (data[0] + data[1].tobytes())[n:])
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_columns(folder: Path, names, units, types) -> None:
    """The columns.json of a folder of npy signal files (once)."""
    cols = Path(folder) / COLUMNS
    if not cols.is_file():
        _write_whole(cols, json.dumps({"names": list(names), "units": list(units), "types": list(types)}).encode())


COLUMNS = "columns.json"
_HEADERS: dict = {}


def _npy_header(shape) -> bytes:
    """The .npy (format 1.0) header of a C-ordered little-endian float64 array of shape."""
    h = _HEADERS.get(shape)
    if h is None:
        import io
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
        h = _HEADERS[shape] = buf.getvalue()
    return h


def read_signals(path: str | Path) -> RunData:
    """A run's signal file (.csv, or .npy with its folder's columns.json) as RunData; Integer
    and Boolean values as float64 (CSV: types left empty)."""
    path = Path(path)
    if path.suffix == ".npy":
        cols = json.loads((path.parent / COLUMNS).read_text())
        rows = np.load(path, allow_pickle=False)
        return RunData(rows[:, 0], cols["names"], cols["units"], cols["types"], rows[:, 1:])
    import csv as _csv
    with open(path, newline="") as f:
        header = next(_csv.reader(f))
    names, units = [], []
    for h in header[1:]:
        n, _, u = h.partition(" [")
        names.append(n)
        units.append(u[:-1] if u.endswith("]") else "")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return RunData(data[:, 0], names, units, [""] * len(names), data[:, 1:])


def _write_whole(path: Path, data: bytes) -> None:
    """path holds data, or is untouched (written beside it, then renamed)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


_PRELOAD = {"thread": None}


def _preload_table_writer() -> None:
    """Import pyarrow's parquet writer in a background thread while the runs go (the sweep's
    process mostly waits then), not after the last run (~0.3-0.8 s on first import)."""
    if _PRELOAD["thread"] is not None:
        return
    import sys
    import threading
    if "pyarrow.parquet" in sys.modules:
        _PRELOAD["thread"] = threading.Thread()   # nothing to do; join() of an unstarted thread raises
        _PRELOAD["thread"].start()
        return

    def load():
        try:
            import pyarrow.parquet  # noqa: F401
        except Exception:
            pass
    t = threading.Thread(target=load, name="co_sim-preload-pyarrow", daemon=True)
    _PRELOAD["thread"] = t
    t.start()
