"""Recorded signals: a numpy structured array, CSV with units in the header, PNG plots."""

from __future__ import annotations

import csv
import shutil
import tempfile
from pathlib import Path

import numpy as np

_DTYPE = {"Real": np.float64, "Integer": np.int64, "Boolean": np.bool_}
CHUNK_BYTES = 32 * 1024 ** 2  # recording buffer; fuller runs spool to a temporary file
CSV_ROWS = 20_000  # rows formatted at a time by to_csv


class Recorder:
    """Rows (time, signals) appended into one buffer of at most CHUNK_BYTES; a full buffer goes
    to an anonymous temporary file. ``finish`` gives the result its arrays: the buffer itself if
    it never filled, else a memmap of the file (memory bounded by the buffer, not the run)."""

    def __init__(self, result: "Result", max_rows: int, chunk_bytes: int | None = None):
        self.result = result
        width = len(result.names) + 1
        self.chunk = int(max(1, min(max_rows, (chunk_bytes or CHUNK_BYTES) // (8 * width))))
        if max_rows > self.chunk:
            need, free = 8 * width * max_rows, shutil.disk_usage(tempfile.gettempdir()).free
            if need > free:
                raise ValueError(f"recording {max_rows} rows of {width - 1} signals needs {need / 2 ** 30:.3g} GiB "
                                 f"in {tempfile.gettempdir()}, which has {free / 2 ** 30:.3g} GiB free: record "
                                 f"fewer rows (record_every / --record-every) or fewer signals")
        self.buf = np.full((self.chunk, width), np.nan)
        self.i = 0
        self.file = None
        self.rows_on_disk = 0
        self.nonfinite = 0

    def add(self, t: float, values) -> None:
        self.buf[self.i, 0] = t
        self.buf[self.i, 1:] = values
        self.i += 1
        if self.i == self.chunk:
            self.flush()

    def flush(self) -> None:
        rows = self.buf[:self.i]
        self.nonfinite += int(np.count_nonzero(~np.isfinite(rows[:, 1:])))
        if self.file is None:
            self.file = tempfile.TemporaryFile(prefix="co_sim_rec_")
        self.file.write(rows.tobytes())
        self.rows_on_disk += self.i
        self.i = 0

    def finish(self) -> None:
        r = self.result
        if self.file is None:
            rows = self.buf[:self.i]
            self.nonfinite += int(np.count_nonzero(~np.isfinite(rows[:, 1:])))
            n = self.i
        else:
            if self.i:
                self.flush()
            self.file.flush()
            n = self.rows_on_disk
            rows = np.memmap(self.file, dtype=np.float64, mode="r+", shape=(n, self.buf.shape[1])) \
                if n else np.zeros((0, self.buf.shape[1]))
            self.buf = rows
        r.time, r.values, r.n_rows = rows[:, 0], rows[:, 1:], n
        if self.nonfinite and not any(f.startswith("non-finite") for f in r.flags):
            r.flags.append(f"non-finite values: {self.nonfinite} recorded NaN/inf value(s)")


class Result:
    """Rows 0..n_rows-1 of time and the recorded signals (kept even if the run failed)."""

    def __init__(self, time, names, units, types, values):
        self.time, self.names, self.units, self.types = time, list(names), list(units), list(types)
        self.values = values
        self.n_rows = 0
        self.error: BaseException | None = None
        self.wall_time = float("nan")
        self.realtime: dict | None = None
        self.profile: dict | None = None
        self.flags: list[str] = []  # reasons the result may be wrong (empty: none found)

    @property
    def data(self) -> np.ndarray:
        """Structured array with field 'time' and one field per signal ('instance.variable')."""
        n = self.n_rows
        dt = [("time", np.float64)] + [(nm, _DTYPE.get(t, np.float64)) for nm, t in zip(self.names, self.types)]
        out = np.empty(n, dtype=dt)
        out["time"] = self.time[:n]
        for j, nm in enumerate(self.names):
            col = self.values[:n, j]
            out[nm] = np.rint(col) if self.types[j] != "Real" else col
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time[:self.n_rows]
        try:
            return self.values[:self.n_rows, self.names.index(name)]
        except ValueError:
            import difflib
            m = difflib.get_close_matches(name, self.names, n=3)
            raise KeyError(f"no recorded signal {name!r}" + (f" (closest: {', '.join(m)})" if m else "")) from None

    def header(self) -> list[str]:
        return ["time [s]"] + [f"{n} [{u}]" if u else n for n, u in zip(self.names, self.units)]

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        n = self.n_rows
        real = [t == "Real" for t in self.types]
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.header())
            # numbers never need csv quoting: one join per row, the csv module's line ends;
            # CSV_ROWS rows at a time, so memory stays bounded however long the run
            for a in range(0, n, CSV_ROWS):
                b = min(n, a + CSV_ROWS)
                times = np.asarray(self.time[a:b], dtype=float).tolist()
                rows = np.asarray(self.values[a:b], dtype=float).reshape(b - a, len(self.names)).tolist()
                if all(real):
                    lines = (",".join(map(repr, [t, *row])) for t, row in zip(times, rows))
                else:
                    lines = (",".join([repr(t), *(repr(v) if r else str(int(round(v))) for v, r in zip(row, real))])
                             for t, row in zip(times, rows))
                f.writelines(line + "\r\n" for line in lines)
        return path

    @staticmethod
    def read_csv(path: str | Path) -> np.ndarray:
        """A CSV written by to_csv as a structured array (field names without units)."""
        with open(path) as f:
            names = [h.rsplit(" [", 1)[0] for h in next(csv.reader(f))]
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return np.rec.fromarrays(data.T, names=names)

    def plot(self, folder: str | Path, prefix: str = "", signals: str | None = None) -> list[Path]:
        """PNG figures: x-y paths of every instance recording both x and y, and the signals
        over time (``co_sim.plots``: panels per instance and unit, constants in the titles;
        ``signals``: comma-separated patterns choosing what is drawn)."""
        from . import plots
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        pairs = [(n, n[:-1] + "y") for n in self.names if n.endswith(".x") and n[:-1] + "y" in self.names]
        if pairs:
            xu = self.units[self.names.index(pairs[0][0])] or "m"
            yu = self.units[self.names.index(pairs[0][1])] or "m"
            written.append(plots.draw_paths(pairs, self.__getitem__, folder / f"{prefix}trajectory.png", (xu, yu)))
        panels = plots.signal_panels(self.names, self.units, self.__getitem__, signals)
        written.append(plots.draw_signals(panels, self["time"], self.__getitem__, folder / f"{prefix}signals.png"))
        return written
