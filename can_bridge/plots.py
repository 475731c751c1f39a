"""The figure of a replay or a live odometry run, decided on its data, then drawn.

Three panels: the estimated path (start marked, heading arrows every ``arrow_every`` metres of
path), each wheel's speed from its tick increments, and the fault counters over time
(accepted; rejected by cause; stale; flagged), so a user sees where a log went wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SIZE_IN, DPI = (12.0, 8.0), 100  # 1200 x 800 px
ACCEPTED = ("accepted",)
REJECTED = ("bad_length", "bad_checksum", "duplicate", "late", "counter_gap", "incomplete", "unknown_id",
            "implausible", "bad_log_lines", "error_frames", "bus_errors")
STALE = ("stale",)
FLAGGED = ("wrap_ambiguous", "clock_resync", "bus_off", "reconnects", "distance_uncertain")


@dataclass
class Trace:
    """What a run of the estimator leaves to draw.

    ``t`` [s] and ``pose`` (n, 3: x [m], y [m], phi [rad]) at each estimator update;
    ``wheel_t`` [s] and ``ticks`` (m, n_wheels: unwrapped counts) at each accepted sample with
    ``cpr`` counts per revolution; ``counter_t`` [s] and ``counters`` {name: cumulative count}
    snapshots."""

    t: np.ndarray
    pose: np.ndarray
    wheels: list[str] = field(default_factory=list)
    wheel_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ticks: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    cpr: float = 1.0
    counter_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    counters: dict = field(default_factory=dict)

    def wheel_speeds(self):
        """(mid-times [s], speeds (m-1, n_wheels) [rad/s]) from the tick increments."""
        t = np.asarray(self.wheel_t, dtype=float)
        ticks = np.asarray(self.ticks, dtype=float)
        if len(t) < 2:
            return np.zeros(0), np.zeros((0, len(self.wheels)))
        dt = np.diff(t)
        ok = dt > 0
        w = np.diff(ticks, axis=0)[ok] * (2 * math.pi / self.cpr) / dt[ok, None]
        return (0.5 * (t[1:] + t[:-1]))[ok], w


def arrow_indices(pose, every: float) -> list[int]:
    """Indices of the poses where the path length first reaches each multiple of ``every`` [m]."""
    pose = np.asarray(pose, dtype=float)
    if len(pose) < 2 or not every > 0:
        return []
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pose[:, :2], axis=0).T))])
    marks = np.arange(every, s[-1] + 1e-12, every)
    return sorted(set(int(i) for i in np.searchsorted(s, marks - 1e-12)))


def counter_groups(counters: dict) -> dict[str, list[str]]:
    """{group: counters that moved}: accepted, rejected (by cause), stale, flagged; counters
    that stayed 0 are left out, unknown non-zero ones go to flagged."""
    moved = [n for n, v in counters.items() if np.any(np.asarray(v) != 0)]
    groups = {"accepted": [n for n in ACCEPTED if n in moved],
              "rejected": [n for n in REJECTED if n in moved],
              "stale": [n for n in STALE if n in moved],
              "flagged": [n for n in FLAGGED if n in moved]}
    known = set(ACCEPTED + REJECTED + STALE + FLAGGED)
    skip = {"frames_rx", "frames_tx", "samples", "updates", "coalesced", "send_errors", "record_errors"}
    groups["flagged"] += [n for n in moved if n not in known and n not in skip]
    return {g: ns for g, ns in groups.items() if ns}


def arrow_every(pose) -> float:
    """A heading-arrow spacing [m]: about 12 arrows over the path, rounded to 1, 2 or 5 x 10^k."""
    pose = np.asarray(pose, dtype=float)
    if len(pose) < 2:
        return 1.0
    length = float(np.sum(np.hypot(*np.diff(pose[:, :2], axis=0).T)))
    if length <= 0:
        return 1.0
    raw = length / 12
    k = 10 ** math.floor(math.log10(raw))
    return next(m * k for m in (1, 2, 5, 10) if m * k >= raw)


def draw(trace: Trace, path: str | Path, title: str = "", every: float | None = None) -> Path:
    """Write the replay figure (SIZE_IN at DPI) to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    every = arrow_every(trace.pose) if every is None else every
    fig = plt.figure(figsize=SIZE_IN)
    gs = fig.add_gridspec(2, 2, width_ratios=(1, 1.3))
    ax_p = fig.add_subplot(gs[:, 0])
    ax_w = fig.add_subplot(gs[0, 1])
    ax_c = fig.add_subplot(gs[1, 1])
    pose = np.asarray(trace.pose, dtype=float)
    if len(pose):
        ax_p.plot(pose[:, 0], pose[:, 1], lw=1.2, label="estimate")
        ax_p.plot(pose[0, 0], pose[0, 1], "go", label="start")
        ax_p.plot(pose[-1, 0], pose[-1, 1], "rs", label="end")
        idx = arrow_indices(pose, every)
        if idx:
            p = pose[idx]
            ax_p.quiver(p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2]), angles="xy", width=0.004,
                        color="k", label=f"heading every {every:g} m")
    ax_p.set_xlabel("x [m]"); ax_p.set_ylabel("y [m]"); ax_p.axis("equal"); ax_p.grid(True, alpha=0.4)
    ax_p.legend(fontsize=8, loc="best"); ax_p.set_title("estimated path", fontsize=10)
    tw, w = trace.wheel_speeds()
    for k, name in enumerate(trace.wheels):
        ax_w.plot(tw, w[:, k], lw=1, label=name)
    ax_w.set_xlabel("sensor time [s]"); ax_w.set_ylabel("wheel speed [rad/s]"); ax_w.grid(True, alpha=0.4)
    ax_w.set_title("wheel speeds from the ticks", fontsize=10)
    if trace.wheels:
        ax_w.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    styles = {"accepted": "-", "rejected": "--", "stale": ":", "flagged": "-."}
    for group, names in counter_groups(trace.counters).items():
        for n in names:
            ax_c.step(trace.counter_t, trace.counters[n], where="post", linestyle=styles[group], label=f"{n} ({group})")
    ax_c.set_yscale("symlog", linthresh=1.0)
    ax_c.set_xlabel("log time [s]"); ax_c.set_ylabel("count [1]"); ax_c.grid(True, alpha=0.4)
    ax_c.set_title("frames accepted and faults, cumulative", fontsize=10)
    if ax_c.lines:
        ax_c.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if title:
        fig.suptitle(title, fontsize=11)
    fig.subplots_adjust(left=0.06, right=0.83, wspace=0.25, hspace=0.35)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


class TraceRecorder:
    """Collects a :class:`Trace` from a bridge while frames go through it: call it with each
    frame after the bridge (``recorder(msg)``). Poses and wheel counts at every estimator update
    (sensor time), counter snapshots every ``every`` seconds of log time and at the end."""

    def __init__(self, bridge, every: float = 0.05):
        self.bridge, self.every = bridge, float(every)
        self._updates = -1
        self._t_c = -math.inf
        self.t, self.pose, self.ticks = [], [], []
        self.counter_t, self.snaps = [], []
        self.names = list(bridge.counters.as_dict())
        self.t0 = None

    def __call__(self, msg) -> None:
        self.snap(msg.timestamp)

    on_message_received = __call__

    def snap(self, t_log: float, force: bool = False) -> None:
        b = self.bridge
        if self.t0 is None:
            self.t0 = t_log
        c = b.counters
        if c.updates != self._updates and b.estimator.pose is not None:
            self._updates = c.updates
            self.t.append(b.last_sample_time)
            self.pose.append(np.asarray(b.pose, dtype=float).ravel()[:3].copy())
            self.ticks.append(np.asarray(b.estimator.total_counts, dtype=float).ravel().copy())
        if force or t_log - self._t_c >= self.every:
            self._t_c = t_log
            self.counter_t.append(t_log - self.t0)
            self.snaps.append(list(c.as_dict().values()))

    def trace(self) -> Trace:
        if self.t0 is not None and self.counter_t and self.counter_t[-1] != self._t_c - self.t0:
            self.snap(self._t_c, force=True)
        est = self.bridge.estimator
        wheels = [w.name for w in self.bridge.map.wheels]
        snaps = np.array(self.snaps, dtype=float).reshape(len(self.snaps), len(self.names))
        t = np.array(self.t, dtype=float)
        return Trace(t, np.array(self.pose, dtype=float).reshape(len(self.pose), 3), wheels, t,
                     np.array(self.ticks, dtype=float).reshape(len(self.ticks), len(wheels)),
                     float(getattr(est, "cpr", 1.0)), np.array(self.counter_t, dtype=float),
                     {n: snaps[:, k] for k, n in enumerate(self.names)})
