"""Real-time pacing of co_sim's Python stepping loops (the compiled kernel paces in C)."""

from __future__ import annotations

import time as _time


def pace(wall0: float, k: int, h: float, rt_factor: float, misses: int, late_max: float):
    """Real-time pacing of step k (0-based) of a loop started at perf_counter() = wall0: wait
    until the step's wall-clock deadline wall0 + (k + 1) h / rt_factor [s], or count it missed.
    Returns (misses, late_max [s]) updated."""
    target = wall0 + (k + 1) * h / rt_factor
    now = _time.perf_counter()
    if now > target:
        return misses + 1, max(late_max, now - target)
    while (now := _time.perf_counter()) < target:
        _time.sleep(min(target - now, 1e-3) if target - now > 2e-4 else 0)
    return misses, late_max
