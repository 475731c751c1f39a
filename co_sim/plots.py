"""What a run's figures show, decided on the data (``signal_panels``), then drawn (``draw_signals``).

Signals plot: one panel per instance and unit group, at most two units per panel (the second
on a twin axis), each axis labelled with its unit from the modelDescription, legends outside
the axes. A signal that is constant over the whole run is not drawn: it is listed in its
instance's panel title (with its value), and an instance with nothing but constants gets no
panel. ``pattern`` (comma-separated shell patterns on ``instance.variable``) chooses the
signals; chosen signals are drawn even when constant.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

WIDTH_IN, PANEL_IN, EXTRA_IN, DPI = 10.0, 2.0, 0.9, 100  # a panel is 200 px high at 100 % zoom
TITLE_CONSTANTS = 6  # constants named in a title; the rest are counted


@dataclass
class Panel:
    """One axes: ``left`` signals on the ``left_unit`` axis, ``right`` on a twin axis."""

    instance: str
    left_unit: str
    left: list[str]
    right_unit: str | None = None
    right: list[str] = field(default_factory=list)
    constants: dict[str, float] = field(default_factory=dict)

    @property
    def title(self) -> str:
        if not self.constants:
            return self.instance
        items = [f"{n.split('.', 1)[1]}={_num(v)}" for n, v in self.constants.items()]
        more = len(items) - TITLE_CONSTANTS
        text = ", ".join(items[:TITLE_CONSTANTS]) + (f" (+{more} more)" if more > 0 else "")
        return f"{self.instance} — constant: {text}"


def _num(v: float) -> str:
    return f"{v:.6g}"


def _unit(u: str | None) -> str:
    return u if u else "1"


def select(names, pattern: str | None):
    """The names matching ``pattern`` (comma-separated shell patterns); all for None."""
    if not pattern:
        return list(names)
    pats = [p.strip() for p in pattern.split(",") if p.strip()]
    chosen = [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in pats)]
    if not chosen:
        raise ValueError(f"no recorded signal matches {pattern!r}")
    return chosen


def is_constant(values: np.ndarray, rtol: float = 1e-12) -> bool:
    """True if the signal never moves by more than rounding (``rtol`` of its size, or 1e-300)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0 or bool(np.all(np.isnan(v))):
        return True
    if not np.all(np.isfinite(v)):
        return False
    return float(np.ptp(v)) <= rtol * max(float(np.max(np.abs(v))), 1e-300)


def signal_panels(names, units, column, pattern: str | None = None) -> list[Panel]:
    """The panels of the signals plot, in recording order (see the module docstring).

    ``column(name)`` returns a signal's recorded values."""
    unit_of = dict(zip(names, units))
    chosen = select(names, pattern)
    by_inst: dict[str, list[str]] = {}
    for n in chosen:
        by_inst.setdefault(n.split(".", 1)[0], []).append(n)
    panels = []
    for inst, sigs in by_inst.items():
        groups: dict[str, list[str]] = {}
        constants = {}
        for n in sigs:
            vals = column(n)
            if pattern is None and is_constant(vals):
                constants[n] = float(vals[0]) if len(vals) else float("nan")
                continue
            groups.setdefault(_unit(unit_of[n]), []).append(n)
        items = list(groups.items())
        for k in range(0, len(items), 2):
            (lu, left), right = items[k], items[k + 1] if k + 1 < len(items) else (None, [])
            panels.append(Panel(inst, lu, left, right[0] if right else None, list(right[1]) if right else [],
                                constants if k == 0 else {}))
    return panels


def figure_size(n_panels: int) -> tuple[float, float]:
    """(width, height) in inches of a signals figure with ``n_panels`` panels."""
    return WIDTH_IN, PANEL_IN * max(n_panels, 1) + EXTRA_IN


def draw_signals(panels: list[Panel], time, column, path: str | Path) -> Path:
    """Write the signals figure of ``panels`` to ``path`` (PNG, DPI dots per inch)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(panels), 1)
    fig, axes = plt.subplots(n, 1, figsize=figure_size(n), sharex=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, p in zip(axes[:, 0], panels):
        lines = []
        for k, name in enumerate(p.left):
            lines += ax.plot(time, column(name), color=colours[k % len(colours)], label=name.split(".", 1)[1])
        ax.set_ylabel(f"[{p.left_unit}]")
        if p.right:
            tw = ax.twinx()
            for k, name in enumerate(p.right, len(p.left)):
                lines += tw.plot(time, column(name), color=colours[k % len(colours)], linestyle="--",
                                 label=f"{name.split('.', 1)[1]} (right)")
            tw.set_ylabel(f"[{p.right_unit}]")
        ax.set_title(p.title, fontsize=9, loc="left")
        ax.grid(True, alpha=0.4)
        ax.legend(handles=lines, fontsize=8, loc="upper left", bbox_to_anchor=(1.08, 1.0), borderaxespad=0.0)
    if not panels:
        axes[0, 0].text(0.5, 0.5, "every recorded signal is constant", ha="center", va="center",
                        transform=axes[0, 0].transAxes)
    axes[-1, 0].set_xlabel("time [s]")
    fig.subplots_adjust(left=0.08, right=0.72, top=1 - 0.35 / figure_size(n)[1],
                        bottom=0.55 / figure_size(n)[1], hspace=0.45)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def draw_paths(pairs, column, path: str | Path, units=("m", "m")) -> Path:
    """x-y paths of ``pairs`` [(x name, y name)], start marked, equal axes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    for xn, yn in pairs:
        x, y = column(xn), column(yn)
        (ln,) = ax.plot(x, y, label=xn.rsplit(".", 1)[0])
        if len(x):
            ax.plot(x[0], y[0], "o", color=ln.get_color(), markersize=5)
    ax.set_xlabel(f"x [{units[0]}]"); ax.set_ylabel(f"y [{units[1]}]")
    ax.axis("equal"); ax.grid(True, alpha=0.4); ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
