"""Recorded signals: a numpy structured array, CSV with units in the header, PNG plots."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

_DTYPE = {"Real": np.float64, "Integer": np.int64, "Boolean": np.bool_}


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
        times = np.asarray(self.time[:n], dtype=float).tolist()
        rows = np.asarray(self.values[:n], dtype=float).reshape(n, len(self.names)).tolist()
        real = [t == "Real" for t in self.types]
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.header())
            # numbers never need csv quoting: one join per row, the csv module's line ends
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

    def plot(self, folder: str | Path, prefix: str = "") -> list[Path]:
        """PNG figures: x-y paths of every instance recording both x and y, and signals over time."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        pairs = [(n, n[:-1] + "y") for n in self.names if n.endswith(".x") and n[:-1] + "y" in self.names]
        if pairs:
            fig, ax = plt.subplots(figsize=(6, 6))
            for xn, yn in pairs:
                ax.plot(self[xn], self[yn], label=xn[:-2])
            ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.axis("equal"); ax.grid(True); ax.legend()
            p = folder / f"{prefix}trajectory.png"
            fig.savefig(p, dpi=110); plt.close(fig); written.append(p)
        by_inst: dict[str, list[int]] = {}
        for j, n in enumerate(self.names):
            by_inst.setdefault(n.split(".", 1)[0], []).append(j)
        fig, axes = plt.subplots(len(by_inst), 1, figsize=(8, 2.2 * len(by_inst) + 0.5), sharex=True,
                                 squeeze=False)
        t = self["time"]
        for ax, (inst, cols) in zip(axes[:, 0], by_inst.items()):
            for j in cols:
                u = f" [{self.units[j]}]" if self.units[j] else ""
                ax.plot(t, self.values[:self.n_rows, j], label=self.names[j].split(".", 1)[1] + u)
            ax.set_title(inst, fontsize=9); ax.grid(True); ax.legend(fontsize=7, loc="best")
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        p = folder / f"{prefix}signals.png"
        fig.savefig(p, dpi=100); plt.close(fig); written.append(p)
        return written
