"""`wmr-fmu calibrate LOG --map FILE --truth poses.csv --fit r,l_xy`: odometry calibration from a log.

LOG is a CAN log (any python-can format: .blf, .asc, .log, ...) decoded through the mapping's
DBC and signals by the bridge's replay, or a CSV of counts with a header: ``t`` [s], the
estimator's wheel names (e.g. count_L, count_R) and its aux signals (e.g. alpha [rad]).
The mapping gives the drive and the nominal geometry. The truth CSV has the header t, x, y,
phi ([s], [m], [m], [rad]). Prints the table of nominal/fitted parameters with their standard
errors and the RMS before/after, and writes a plot (path vs truth, error over time).
"""

from __future__ import annotations

import argparse
import copy
import csv
import math
import sys
from pathlib import Path

import numpy as np



class _Recorder:
    """An estimator wrapper that keeps every update's counts and aux values (the bridge's input)."""

    def __init__(self, est):
        self._est = est
        self.rows = []

    def update(self, counts, dt=None, **aux):
        self.rows.append((np.array(counts, dtype=np.int64), dict(aux)))
        return self._est.update(counts, dt=dt, **aux)

    def __getattr__(self, name):
        return getattr(self._est, name)


def counts_from_can(log, bmap):
    """(t [s], counts (N, n) raw, aux {name: (N,)}) of every sample the bridge's replay decodes."""
    from can_bridge.replay import replay
    rec = _Recorder(bmap.estimator())
    m = copy.copy(bmap)
    m.estimator = lambda: rec
    bridge = replay(log, m, keep_poses=True)
    if not rec.rows:
        raise ValueError(f"log {log}: no encoder sample decoded with the mapping "
                         f"({bridge.counters.as_dict()})")
    t = np.array([p[0] for p in bridge.poses], dtype=float)
    counts = np.stack([r[0] for r in rec.rows])
    aux = {a: np.array([float(r[1][a]) for r in rec.rows]) for a in rec.rows[0][1]}
    return t, counts, aux


def read_columns(path, need, ints=()):
    """{column: array} of a CSV with a header row; the error names file, line and column."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    with open(path, newline="") as f:
        rd = csv.reader(f)
        try:
            head = [h.strip() for h in next(rd)]
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected a header with {', '.join(need)}") from None
        missing = [c for c in need if c not in head]
        if missing:
            raise ValueError(f"{path}: line 1: header lacks {', '.join(missing)} (has {', '.join(head)})")
        idx = [head.index(c) for c in need]
        cols = {c: [] for c in need}
        for line, row in enumerate(rd, 2):
            if not row or all(not x.strip() for x in row):
                continue
            for c, i in zip(need, idx):
                try:
                    v = int(row[i]) if c in ints else float(row[i])
                except (ValueError, IndexError):
                    raise ValueError(f"{path}: line {line}: column {c}: expected "
                                     f"{'an integer count' if c in ints else 'a number'}, got "
                                     f"{row[i] if i < len(row) else 'nothing'!r}") from None
                if c not in ints and not math.isfinite(v):
                    raise ValueError(f"{path}: line {line}: column {c}: not finite ({row[i]!r})")
                cols[c].append(v)
    if not cols[need[0]]:
        raise ValueError(f"{path}: no data rows")
    return {c: np.array(v) for c, v in cols.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu calibrate", description=__doc__.split("\n\n")[0])
    p.add_argument("log", metavar="LOG", help="CAN log (python-can format) or counts CSV")
    p.add_argument("--map", required=True, help="mapping file (TOML) or built-in name: drive and nominal geometry")
    p.add_argument("--dbc", help="DBC file (overrides the mapping's)")
    p.add_argument("--truth", required=True, help="ground-truth CSV with columns t, x, y, phi")
    p.add_argument("--fit", help="comma-separated parameters to fit (default: the drive's)")
    p.add_argument("--segment", type=float, help="segment length [s] (default: 1/30 of the log)")
    p.add_argument("--no-latency", action="store_true", help="do not fit a ground-truth latency")
    p.add_argument("--max-latency", type=float, default=0.5, help="bound of the latency [s] (default: %(default)s)")
    p.add_argument("--objective", choices=("segments", "trajectory"), default="segments")
    p.add_argument("--plot", help="figure to write (default: LOG with suffix .calibration.png)")
    a = p.parse_args(argv)
    from can_bridge.mapping import load_map

    from wmr_fmu.models import calibrate as cal
    try:
        bmap = load_map(a.map, a.dbc)
        drive = cal.drive_name(bmap.odometry)
        nominal = cal.params_from_odometry(drive, **bmap.params)
        est = bmap.estimator()
        log = Path(a.log)
        if log.suffix.lower() == ".csv":
            cols = read_columns(log, ["t", *est.wheels, *est.aux], ints=est.wheels)
            t = cols["t"]
            counts = np.stack([cols[w] for w in est.wheels], -1).astype(np.int64)
            aux = {x: cols[x] for x in est.aux}
        else:
            if not log.is_file():
                raise ValueError(f"{log}: no such file")
            t, counts, aux = counts_from_can(log, bmap)
        truth = read_columns(a.truth, ["t", "x", "y", "phi"])
        fit = None if not a.fit else [f.strip() for f in a.fit.split(",") if f.strip()]
        res = cal.calibrate(drive, counts, aux, t, np.stack([truth["x"], truth["y"], truth["phi"]], -1),
                            nominal, fit, t_truth=truth["t"], segment=a.segment, latency=not a.no_latency,
                            max_latency=a.max_latency, objective=a.objective)
    except ValueError as e:
        print(f"wmr-fmu calibrate: error: {e}", file=sys.stderr)
        return 2
    print(f"{drive} odometry from {len(t)} samples of {a.log}, truth {a.truth} ({len(truth['t'])} poses)")
    print(res.table())
    out = Path(a.plot) if a.plot else log.with_suffix(".calibration.png")
    try:
        cal.plot(res, out)
    except OSError as e:
        print(f"wmr-fmu calibrate: error: cannot write the plot {out}: {e}", file=sys.stderr)
        return 2
    print(f"plot: {out}")
    return 0 if res.success and not res.warnings else 1


if __name__ == "__main__":
    sys.exit(main())
