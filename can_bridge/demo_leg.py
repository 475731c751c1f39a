"""The demo's CAN leg: encoder counts as frames over a python-can virtual bus into the estimator.

``run(t, count_L, count_R, r=..., L=..., cpr=..., bits=...)`` sends one WMR_ENC_01
frame per sample (sensor time t) on a fresh virtual channel; the bridge listens
through a ``can.Notifier`` and updates DiffDriveOdometry once per sample. The same
counts also go straight into a DiffDriveOdometry without CAN. Returns both pose
series, their largest difference, the frame-to-pose latency and the counters.
"""

from __future__ import annotations

import time
import uuid

import can
import numpy as np

from wmr_fmu.models.odometry import DiffDriveOdometry

from . import mapping
from .bridge import OdometryBridge, stats
from .codec import EncoderFrames


def run(t, count_L, count_R, *, r, L, cpr, bits=16, method="exact", k=1e-4, period: float = 0.0,
        timeout: float = 60.0) -> dict:
    """Estimate over CAN and without CAN from the same counts; see the module docstring.

    t: sample times [s] (increasing); count_L/count_R: encoder readings (signed or
    unsigned, ``bits`` wide, at most 16); period: wall-clock spacing of the frames
    [s] (0: as fast as possible).
    """
    t = np.asarray(t, dtype=float)
    cL, cR = np.asarray(count_L), np.asarray(count_R)
    if t.ndim != 1 or cL.shape != t.shape or cR.shape != t.shape:
        raise ValueError(f"t, count_L and count_R must be 1-D of one length, got shapes "
                         f"{t.shape}, {cL.shape}, {cR.shape}")
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    raw = mapping.from_dict({
        "dbc": str(mapping.DEFAULT_DBC),
        "drive": {"odometry": "DiffDriveOdometry",
                  "params": dict(r=r, L=L, cpr=cpr, bits=bits, method=method, k=k)},
        "wheel": [{"name": "L", "message": "WMR_ENC_01", "signal": "Ticks0"},
                  {"name": "R", "message": "WMR_ENC_01", "signal": "Ticks1"}],
        "message": {"WMR_ENC_01": {"counter": "Counter", "checksum": "CRC", "timestamp": "SensorTime"}},
    })
    enc = EncoderFrames(raw)
    ch = f"demo-leg-{uuid.uuid4().hex}"
    rx = can.Bus(interface="virtual", channel=ch)
    tx = can.Bus(interface="virtual", channel=ch)
    bridge = OdometryBridge(raw, keep_poses=True)
    notifier = can.Notifier(rx, [bridge], timeout=0.05)
    t0 = time.perf_counter()
    try:
        for i in range(t.size):
            if period:
                while time.perf_counter() < t0 + i * period:
                    time.sleep(min(0.001, period))
            tx.send(enc.frames((int(cL[i]), int(cR[i])), float(t[i]), timestamp=time.time())[0])
        end = time.monotonic() + timeout
        while bridge.counters.frames_rx < t.size and time.monotonic() < end:
            time.sleep(0.002)
    finally:
        notifier.stop()
        tx.shutdown()
        rx.shutdown()
    direct = DiffDriveOdometry(r, L, cpr, bits, method=method, k=k)
    pose_direct = np.array([direct.update((int(a), int(b))) for a, b in zip(cL, cR)]).reshape(-1, 3)
    pose_can = np.array([p[1:] for p in bridge.poses]).reshape(-1, 3)
    n = min(len(pose_can), len(pose_direct))
    diff = float(np.max(np.abs(pose_can[:n] - pose_direct[:n]))) if n else float("nan")
    return {"t": np.array([p[0] for p in bridge.poses]), "pose_can": pose_can, "pose_direct": pose_direct,
            "max_abs_diff": diff if len(pose_can) == len(pose_direct) else float("inf"),
            "latency": stats(bridge.latencies), "counters": bridge.counters.as_dict(),
            "distance_can": bridge.distance, "distance_direct": direct.distance}
