"""The runs of a sweep, planned lazily: :class:`Plan` is a sequence whose tasks are made when
asked for, so that its size is known (and refused, see ``SweepSpec.max_runs``) before any run
is made.

Runs: the product of the grid values (last parameter fastest), times ``runs`` Monte Carlo
samples. Sample k is drawn from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``
in the order the sampled parameters are given, so it depends only on (seed, k). A run is
identified by a hash of its parameters, seed and sample index (``run_id``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from typing import Any, Mapping

import numpy as np

from .spec import SweepError
from .worker import Task


def _canon(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def run_id(params: Mapping[str, Any], seed: int | None = None, sample: int | None = None) -> str:
    """Stable id of a run: SHA-256 (16 hex digits) of its parameters, seed and sample index."""
    key = {"params": {k: _canon(params[k]) for k in sorted(params)}, "seed": seed, "sample": sample}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def sample_params(samples: Mapping[str, Any], seed: int, k: int) -> dict:
    """Monte Carlo sample k: depends only on (seed, k) and the order of ``samples``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
    return {ref: dist.draw(rng) for ref, dist in samples.items()}


def fmu_seed(seed: int, k: int) -> int:
    """An integer seed for an FMU's own random source in sample k (independent of the samples)."""
    return int(np.random.SeedSequence(seed, spawn_key=(k, 0)).generate_state(1)[0] & 0x7FFFFFFF)


class Plan(Sequence):
    """The tasks of a sweep in run order; ``len`` and indexing without making the others.

    With ``runs`` every grid point is run for samples k = 0..runs-1 (seeded, even without
    sampled parameters: replicates differ by their FMU seed, ``seed_param``).
    """

    def __init__(self, grid: Mapping[str, Sequence] | None = None, samples: Mapping[str, Any] | None = None,
                 runs: int | None = None, seed: int = 0, constants: Mapping[str, Any] | None = None,
                 seed_param: str | None = None):
        grid, self.samples, self.constants = dict(grid or {}), dict(samples or {}), dict(constants or {})
        if runs is not None and (int(runs) != runs or runs < 1):
            raise SweepError(f"runs must be an integer >= 1, got {runs!r}", "runs")
        self.mc = bool(self.samples) or seed_param is not None or runs is not None
        if self.mc and runs is None:
            raise SweepError("runs is needed with samples or seed_param (the number of Monte Carlo samples)",
                             "runs", ("samples", "seed_param"))
        self.n = int(runs) if runs is not None else 1
        self.keys = list(grid)
        self.values = [list(grid[k]) for k in self.keys]
        self.seed, self.seed_param = int(seed), seed_param
        self._len = math.prod(len(v) for v in self.values) * self.n

    def __len__(self) -> int:
        return self._len

    def _task(self, index: int, point: tuple, k: int) -> Task:
        params = {**self.constants, **dict(zip(self.keys, point))}
        sample = k if self.mc else None
        if self.samples:
            params.update(sample_params(self.samples, self.seed, k))
        fs = {self.seed_param: fmu_seed(self.seed, k)} if self.seed_param else {}
        rid = run_id({**params, **fs}, self.seed if self.mc else None, sample)
        return Task(index, rid, params, sample, fs)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._len))]
        i = int(i)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"run {i} of a plan of {self._len}")
        p, k = divmod(i, self.n)
        point = []
        for vals in reversed(self.values):   # the last parameter is the fastest
            p, j = divmod(p, len(vals))
            point.append(vals[j])
        return self._task(i, tuple(reversed(point)), k)

    def __iter__(self):
        index = 0
        for point in itertools.product(*self.values):
            for k in range(self.n):
                yield self._task(index, point, k)
                index += 1


def plan(grid: Mapping[str, Sequence] | None = None, samples: Mapping[str, Any] | None = None,
         runs: int | None = None, seed: int = 0, constants: Mapping[str, Any] | None = None,
         seed_param: str | None = None) -> Plan:
    """The runs of a sweep, in order (a lazy :class:`Plan`)."""
    return Plan(grid, samples, runs, seed, constants, seed_param)
