"""A simulated robot on a bus: `python -m can_bridge.sim --interface udp_multicast --channel GROUP`.

A differential drive (r, L of the built-in ``diffdrive`` mapping) follows a wheel
speed profile; its wheel angles go through the docs/models.md §11 encoder
(``WheelEncoder``, 16-bit) and out as WMR_ENC_01 frames, paced in real time at
``--rate``. The true pose (exact arc per step, ``DiffDrive.step``) and the counts of
every frame go to ``--truth`` (JSON) so another process can check its estimate.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.sensors import WheelEncoder

from . import mapping
from .codec import EncoderFrames


def wheel_speeds(t):
    """(omega_L, omega_R) [rad/s] at time t: a gentle S-curve."""
    return 8.0 + 2.0 * np.sin(1.1 * t), 8.0 - 2.0 * np.sin(1.1 * t) + 1.5


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m can_bridge.sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--interface", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--port", type=int)
    p.add_argument("--rate", type=float, default=100.0, help="frames per second (default: %(default)s)")
    p.add_argument("--duration", type=float, default=2.0, help="[s] (default: %(default)s)")
    p.add_argument("--substeps", type=int, default=10, help="plant steps per frame")
    p.add_argument("--truth", required=True, help="JSON file for the true poses and sent counts")
    a = p.parse_args(argv)
    import can

    bm = mapping.load(mapping.builtin("diffdrive"))
    prm = bm.params
    drive, enc = DiffDrive(prm["r"], prm["L"]), WheelEncoder(prm["cpr"], prm["bits"])
    frames = EncoderFrames(bm)
    kw = {"interface": a.interface, "channel": a.channel}
    if a.port:
        kw["port"] = a.port
    T = 1.0 / a.rate
    h = T / a.substeps
    q, theta = np.zeros(3), np.array([0.0, 0.0])
    rows = []
    with can.Bus(**kw) as bus:
        t0 = time.perf_counter()
        for k in range(int(round(a.duration * a.rate)) + 1):
            t = k * T
            c = enc.count(theta)
            while time.perf_counter() < t0 + t:
                time.sleep(0.0005)
            bus.send(frames.frames((int(c[0]), int(c[1])), t, timestamp=time.time())[0])
            rows.append([t, *q.tolist(), int(c[0]), int(c[1])])
            for j in range(a.substeps):
                wL, wR = wheel_speeds(t + (j + 0.5) * h)
                q = drive.step(q, wL, wR, T=h)
                theta = theta + h * np.array([wL, wR])
    with open(a.truth, "w") as f:
        json.dump({"columns": ["t", "x", "y", "phi", "count_L", "count_R"], "rows": rows}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
